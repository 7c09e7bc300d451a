"""A built-in's ``[controllers.<name>]`` table checked: no options, or only the ones it knows."""

from __future__ import annotations

from typing import TYPE_CHECKING

from wmr_sim.settings import ConfigError

if TYPE_CHECKING:
    from wmr_sim.registry import ControllerContext


def no_options(ctx: ControllerContext) -> None:
    """Refuse any option for a controller that takes none."""
    if ctx.options:
        raise ConfigError(f"[controllers.{ctx.name}]: {ctx.name} takes no options, got {sorted(ctx.options)}")


def kwargs(ctx: ControllerContext, allowed: tuple[str, ...]) -> dict:
    """The options as keyword arguments, refusing one not in `allowed`."""
    bad = sorted(set(ctx.options) - set(allowed))
    if bad:
        raise ConfigError(f"[controllers.{ctx.name}]: unknown option(s) {bad}; allowed: {list(allowed)}")
    return dict(ctx.options)
