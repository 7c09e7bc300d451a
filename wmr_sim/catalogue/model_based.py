"""LQR and constrained MPC on the nominal model (`wmr_sim.controllers.model_based`) as built-in velocity loops."""

from __future__ import annotations

from typing import TYPE_CHECKING

from wmr_sim.catalogue.build import model_based_loop
from wmr_sim.catalogue.options import kwargs

if TYPE_CHECKING:
    from wmr_sim.registry import ControllerContext


def model_based(ctx: ControllerContext, kind: str, preview: bool = False):
    """An LQR ("lqr") or MPC ("mpc"; `preview`: knowing the coming commands) loop on the context's nominal model."""
    kwargs(ctx)  # none
    return model_based_loop(ctx.settings, kind, preview=preview)
