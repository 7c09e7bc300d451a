"""The built-in controllers' factories that train, tune or load (`wmr_sim.registry` names them, with their
summaries, settings read and code, and imports them when first made, as it imports an entry point of yours)."""

from __future__ import annotations

import dataclasses

from wmr_sim.registry import ControllerContext, _kwargs, _no_options, learner_vnc
from wmr_sim.settings import ConfigError


def trained(ctx: ControllerContext, training: str, learning: bool):
    """The VNC of a training: a copy of ``ctx.trained`` (a trained VNC) or loaded from the run directory it names
    (the design's settings, tested without the training's excitation; DHP with its own)."""
    _no_options(ctx)
    from wmr_sim.studies.experiments import clone_vnc, load_trained

    if ctx.trained is None:
        raise ConfigError(f"{ctx.name} copies a trained VNC: give a training run (--checkpoint RUN_DIR)")
    if hasattr(ctx.trained, "state_dict"):
        return clone_vnc(ctx.trained, learning=learning)
    s = ctx.settings
    if training == "dhp":
        vnc_cfg = dataclasses.replace(s.vnc, learning=learning)
    else:
        vnc_cfg = dataclasses.replace(learner_vnc(s.vnc, training), learning=learning, excitation=0.0)
    return load_trained(ctx.trained, dataclasses.replace(s, vnc=vnc_cfg))


def classic(ctx: ControllerContext, kind: str):
    from wmr_sim.controllers.baselines import PIGains
    from wmr_sim.studies.classic import classic_loop, tune_velocity_baseline

    opts = _kwargs(ctx, ("kp", "ki"))
    if opts:
        if set(opts) != {"kp", "ki"}:
            raise ConfigError(f"[controllers.{ctx.name}]: give both kp and ki, got {sorted(opts)}")
        gains = PIGains(float(opts["kp"]), float(opts["ki"]))
    elif ctx.gains and kind in ctx.gains:
        g = ctx.gains[kind]
        gains = g if isinstance(g, PIGains) else PIGains(g["kp"], g["ki"])
    else:  # tuned here, on eq. (27) only, as `wmr compare` tunes it
        gains, _ = tune_velocity_baseline(ctx.settings, kind)
    return classic_loop(ctx.settings, kind, gains)


def model_based(ctx: ControllerContext, kind: str, preview: bool = False):
    from wmr_sim.studies.classic import model_based_loop

    _no_options(ctx)
    return model_based_loop(ctx.settings, kind, preview=preview)


def pnc(ctx: ControllerContext):
    from wmr_sim.controllers.pnc import PNC

    _no_options(ctx)
    inverse = ctx.inverse
    if inverse is None and ctx.trained is not None and not hasattr(ctx.trained, "state_dict"):
        from wmr_sim.studies.experiments import load_inverse_model

        inverse = load_inverse_model(ctx.trained, ctx.settings)
    if inverse is None:
        raise ConfigError("the PNC needs a trained inverse velocity model: give a training run (--checkpoint RUN_DIR)")
    return PNC(inverse)
