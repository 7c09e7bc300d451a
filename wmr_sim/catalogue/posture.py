"""The built-in posture controllers: the paper's PNC (eqs. (21), (22)), our fuzzy reconstruction, pure pursuit,
Kanayama's law and the kinematic posture MPC."""

from __future__ import annotations

from typing import TYPE_CHECKING

from wmr_sim.catalogue.build import load_inverse_model
from wmr_sim.catalogue.options import kwargs
from wmr_sim.controllers.baselines import Kanayama, PurePursuit
from wmr_sim.controllers.fuzzy import FuzzyPostureController
from wmr_sim.controllers.pnc import PNC
from wmr_sim.controllers.posture_mpc import PostureMPC
from wmr_sim.settings import ConfigError

if TYPE_CHECKING:
    from wmr_sim.registry import ControllerContext


def pnc(ctx: ControllerContext):
    """The PNC: a frozen copy of ``ctx.inverse``, or of the inverse model the training run ``ctx.trained`` fitted."""
    kwargs(ctx)  # none
    inverse = ctx.inverse
    if inverse is None and ctx.trained is not None and not hasattr(ctx.trained, "state_dict"):
        inverse = load_inverse_model(ctx.trained, ctx.settings)
    if inverse is None:
        raise ConfigError("the PNC needs a trained inverse velocity model: give a training run (--checkpoint RUN_DIR)")
    return PNC(inverse)


def fuzzy(ctx: ControllerContext):
    """The fuzzy posture controller of the paper's comparison (our reconstruction, `controllers.fuzzy`)."""
    kwargs(ctx)  # none
    return FuzzyPostureController(dt=ctx.dt)


def pure_pursuit(ctx: ControllerContext):
    """Pure pursuit of the planner's target point (options ``v_ref``, ``lookahead``, ``w_max``)."""
    return PurePursuit(**kwargs(ctx))


def kanayama(ctx: ControllerContext):
    """Kanayama's tracking law about the planned pose (options ``kx``, ``ky``, ``kth``, ``v_max``, ``w_max``)."""
    return Kanayama(dt=ctx.dt, **kwargs(ctx))


def posture_mpc(ctx: ControllerContext):
    """The kinematic posture MPC over the planned poses of eq. (26)."""
    kwargs(ctx)  # none
    return PostureMPC(dt=ctx.dt, phi_max=ctx.settings.planner.phi_max)
