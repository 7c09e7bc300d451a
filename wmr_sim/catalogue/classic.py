"""PI through the nominal B⁻¹ and computed torque (`wmr_sim.controllers.baselines`) as built-in velocity loops."""

from __future__ import annotations

from typing import TYPE_CHECKING

from wmr_sim.catalogue.build import classic_loop, tune_velocity_baseline
from wmr_sim.catalogue.options import kwargs
from wmr_sim.controllers.baselines import PIGains

if TYPE_CHECKING:
    from wmr_sim.registry import ControllerContext


def classic(ctx: ControllerContext, kind: str):
    """A PI ("pi") or computed-torque ("computed_torque") loop: its gains from the options (``kp`` and ``ki``), from
    ``ctx.gains`` (tuned by the study), or else tuned here on eq. (27) only, as `wmr compare` tunes them."""
    opts = kwargs(ctx)  # both or neither (the catalogue row)
    if opts:
        gains = PIGains(float(opts["kp"]), float(opts["ki"]))
    elif ctx.gains and kind in ctx.gains:
        g = ctx.gains[kind]
        gains = g if isinstance(g, PIGains) else PIGains(g["kp"], g["ki"])
    else:  # tuned here, on eq. (27) only, as `wmr compare` tunes it
        gains, _ = tune_velocity_baseline(ctx.settings, kind)
    return classic_loop(ctx.settings, kind, gains)
