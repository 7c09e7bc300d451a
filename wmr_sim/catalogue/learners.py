"""The VNC and every adaptive-critic design and variant as built-in velocity loops: each copies the VNC a training
of its name learnt (`wmr_sim.studies.experiments.train`), and this module says with which `VNCConfig` that training
learns (`learner_vnc`, over `controllers.adp.learner_config`), with which it is tested (`tested_vnc`) and which
``[vnc]`` settings the tested controller does not act on (`inert_vnc`: a sweep leaves them out of a cell's key)."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

from wmr_sim.catalogue.build import clone_vnc, load_trained
from wmr_sim.catalogue.options import kwargs
from wmr_sim.controllers.adp import VARIANTS, design_overrides, learner_config
from wmr_sim.controllers.vnc import DESIGN_TABLE
from wmr_sim.settings import ConfigError

if TYPE_CHECKING:
    from wmr_sim.registry import ControllerContext


def trained(ctx: ControllerContext, training: str, learning: bool):
    """The VNC of a training: a copy of ``ctx.trained`` (a trained VNC) or loaded from the run directory it names
    (the design's settings, tested without the training's excitation; DHP with its own)."""
    kwargs(ctx)  # none
    if ctx.trained is None:
        raise ConfigError(f"{ctx.name} copies a trained VNC: give a training run (--checkpoint RUN_DIR)")
    if hasattr(ctx.trained, "state_dict"):
        return clone_vnc(ctx.trained, learning=learning)
    s = ctx.settings
    return load_trained(ctx.trained, dataclasses.replace(s, vnc=tested_vnc(s.vnc, training, learning)))


def learner_vnc(vnc, training: str):
    """A `VNCConfig` `vnc` as the training `training` learns with (`controllers.adp.learner_config`): a design's
    tuned rates (`controllers.adp.TUNED`), a variant's options over `vnc` (`controllers.adp.VARIANTS`), DHP's as
    given."""
    return learner_config(vnc, training)


def tested_vnc(vnc, training: str, learning: bool):
    """The `VNCConfig` a training's controller is tested with, before the checkpoint's shape goes over it
    (`wmr_sim.catalogue.build.load_trained`): DHP's `[vnc]`; a design's or variant's rates and options over it
    (`learner_vnc`), without the training's excitation; learning on or off as the controller's name says."""
    if training == "dhp":
        return dataclasses.replace(vnc, learning=learning)
    return dataclasses.replace(learner_vnc(vnc, training), learning=learning, excitation=0.0)


def learner_overrides(training: str) -> tuple[str, ...]:
    """The `[vnc]` settings a training's controller takes from its design or variant, whatever `[vnc]` says (the
    keys `learner_vnc` replaces)."""
    if training == "dhp":
        return ()
    if training == "dhp_plus":
        return tuple(VARIANTS["plus"])
    return ("design", *design_overrides(training))


CHECKPOINT_VNC = (
    "hidden_action",
    "hidden_critic",
    "torque_scale",
    "input_scale",
    "a",
    "b",
    "c",
    "init_range",
    "critic_init_range",
    "preview",
    "memory",
    "memory_leak",
    "memory_scale",
    "memory_weight",
    "effort",
    "effort_state",
    "utility_weights",
)
"""The `[vnc]` settings a loaded VNC takes from its checkpoint (`load_trained`; the initial weights' ranges, which
loaded weights replace), whatever a cell's settings say."""
FROZEN_ACTS = ("torque_limit", "kernel")
"""What a frozen VNC reads of `[vnc]` beside its checkpoint's shape: the clip and the implementation (every other
setting is its learning step's, or its model's)."""


def inert_vnc(vnc, training: str, learning: bool) -> dict[str, str]:
    """The `[vnc]` settings (and ``"model"``, the `[model]` table) a training's controller does not act on when a cell
    gives it `vnc`, each with why: taken from the checkpoint or the design, read only while learning, or of another
    design or an option that is off."""
    cfg = tested_vnc(vnc, training, learning)
    out = dict.fromkeys((*CHECKPOINT_VNC, "design", "critic_features"), "it comes from the training's checkpoint")
    out.update(
        excitation="it acts only while training",
        learning="the controller's name says it: dhp learns, dhp_frozen does not",
    )
    out.update(dict.fromkeys(learner_overrides(training), f"{training} takes it from its design or variant"))
    design = DESIGN_TABLE[cfg.design]
    if not learning:
        frozen = "it does not learn at test (frozen weights)"
        out.update({f.name: frozen for f in dataclasses.fields(cfg) if f.name not in (*out, *FROZEN_ACTS)})
        out["model"] = out["model_b"] = frozen
        return out
    conditional = {
        "gdhp_weight": (cfg.design != "gdhp", "only GDHP reads it"),
        "rls_forgetting": (design.model != "identified", "only IDHP identifies a model"),
        "rls_covariance": (design.model != "identified", "only IDHP identifies a model"),
        "precondition": (cfg.design == "adhdp", "ADHDP has no model in its action step"),
        "precondition_decay": (cfg.design == "adhdp" or cfg.precondition == 0.0, "it decays a precondition of 0"),
        "clipped_jacobian": (cfg.design in ("hdp", "adhdp"), "it shapes the λ° target, which HDP and ADHDP lack"),
        "action_step_window": (cfg.action_step_limit == 0.0, "action_step_limit is 0"),
        "error_rate_window": (cfg.error_rate_relative == 0.0, "error_rate_relative is 0"),
    }
    out.update({k: why for k, (inert, why) in conditional.items() if inert and k not in out})
    if design.model == "identified" or (design.model == "none" and cfg.critic_input != "predicted"):
        out["model"] = out["model_b"] = f"{cfg.design.upper()} learns without the nominal model"
    return out
