"""A built-in's ``[controllers.<name>]`` table checked against its catalogue row (`wmr_sim.catalogue.Builtin.options`):
no options, or only the ones it knows. `check` is what a factory and a sweep's plan both call, so an option a
built-in refuses is refused before a sweep trains anything."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from wmr_sim.settings import ConfigError

if TYPE_CHECKING:
    from wmr_sim.registry import ControllerContext


def check(name: str, options: Mapping[str, Any], allowed: tuple[str, ...], all_or_none: bool = False) -> None:
    """Refuse `options` of the built-in `name` outside `allowed` (none allowed: any), or, `all_or_none`, only some
    of them."""
    if not allowed:
        if options:
            raise ConfigError(f"[controllers.{name}]: {name} takes no options, got {sorted(options)}")
        return
    bad = sorted(set(options) - set(allowed))
    if bad:
        raise ConfigError(f"[controllers.{name}]: unknown option(s) {bad}; allowed: {list(allowed)}")
    if all_or_none and options and set(options) != set(allowed):
        raise ConfigError(f"[controllers.{name}]: give all of {list(allowed)} or none, got {sorted(options)}")


def kwargs(ctx: ControllerContext) -> dict:
    """The options of the built-in ``ctx.name`` as keyword arguments, checked against its catalogue row."""
    from wmr_sim import registry

    e = registry.entry(ctx.name)
    check(ctx.name, ctx.options, e.options or (), e.all_or_none)
    return dict(ctx.options)
