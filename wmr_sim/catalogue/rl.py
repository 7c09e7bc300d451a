"""A trained SAC or PPO actor (stable-baselines3, `wmr_sim.envs.rl_baseline`) as a built-in velocity loop."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from wmr_sim.catalogue.options import kwargs
from wmr_sim.settings import ConfigError

if TYPE_CHECKING:
    from wmr_sim.registry import ControllerContext


def trained_actor(ctx: ControllerContext, algo: str):
    """A trained SAC or PPO actor (`wmr_sim.envs.rl_baseline.save_actor`'s file: option ``actor``) as a velocity
    loop; its setup (option ``setup``: "tuned", the default, or "defaults") gives the network's size, the file its
    action scale and observation."""
    opts = kwargs(ctx)
    if "actor" not in opts:
        raise ConfigError(
            f"{algo} is trained by `wmr compare` (compare.{algo}_steps); to run a trained one give its actor: "
            f'[controllers.{ctx.name}] actor = "RUN_DIR/{algo}/actor_seed0.npz"'
        )
    from wmr_sim.envs import rl_baseline as rl  # torch and stable-baselines3: only once an actor is given

    setups = rl.ALGOS[algo][1]
    name = opts.get("setup", "tuned")
    if name not in setups:
        raise ConfigError(f"[controllers.{ctx.name}] setup must be one of {list(setups)}, got {name!r}")
    actor = Path(opts["actor"])
    if not actor.is_file():
        raise ConfigError(f"[controllers.{ctx.name}] actor: no such file {str(actor)!r}")
    with np.load(actor, allow_pickle=False) as npz:
        observe_error = bool(npz["observe_error"])
        scale = float(npz["action_scale"])
    setup = dataclasses.replace(setups[name], observe_error=observe_error, action_scale=scale)
    model = rl.make_model(algo, setup.env(ctx.settings.plant), seed=ctx.seed, **setup.kwargs())
    rl.load_actor(model, actor)
    return rl.RLVelocityLoop(model, setup=setup)
