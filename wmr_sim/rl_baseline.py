"""A model-free RL velocity loop: SAC (stable-baselines3) on `WMR-Velocity-v0` (issue 5, part 4).

`train_sac` learns on the eq. (27) pattern; `SACVelocityLoop` wraps the learned actor in the VNC's
interface (``reset()``, ``act(R, R_d)``) so the same episodes and metrics apply. The actor's weights are
saved as a plain `.npz` (`save_actor` / `load_actor`, ``allow_pickle=False``): stable-baselines3's own
`.zip` carries pickled objects, which this project never loads.

Needs the optional extra ``rl`` (gymnasium, stable-baselines3).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import SAC

from wmr_sim import runs
from wmr_sim.gym_env import WMRVelocityEnv
from wmr_sim.plant import PlantConfig


def make_sac(env: WMRVelocityEnv, *, seed: int = 0, **kwargs) -> SAC:
    """SAC at stable-baselines3's defaults (MlpPolicy), CPU, seeded; `kwargs` override them."""
    opts = dict(seed=seed, device="cpu", verbose=0)
    opts.update(kwargs)
    return SAC("MlpPolicy", env, **opts)


def train_sac(
    steps: int, *, seed: int = 0, plant_config: PlantConfig | None = None, action_scale: float = 40.0, **kwargs
) -> SAC:
    """Train SAC for `steps` environment steps on eq. (27) episodes."""
    env = WMRVelocityEnv(plant_config, pattern="eq27", action_scale=action_scale)
    model = make_sac(env, seed=seed, **kwargs)
    model.learn(total_timesteps=int(steps))
    return model


def save_actor(model: SAC, path: str | Path, *, action_scale: float) -> None:
    """The actor's parameters as arrays (no pickle), with the action scale."""
    arrays = {f"actor.{k}": v.detach().cpu().numpy() for k, v in model.policy.actor.state_dict().items()}
    arrays["action_scale"] = np.array(float(action_scale))
    runs.save_npz(path, arrays)


def load_actor(model: SAC, path: str | Path) -> float:
    """Load `save_actor` output into `model`'s actor; returns the action scale."""
    with np.load(path, allow_pickle=False) as npz:
        state = {k[len("actor.") :]: torch.from_numpy(npz[k]) for k in npz.files if k.startswith("actor.")}
        scale = float(npz["action_scale"])
    model.policy.actor.load_state_dict(state)
    return scale


class SACVelocityLoop:
    """The SAC actor as a velocity loop: [v, ω, v_d, ω_d] → deterministic action × action_scale [N m]."""

    name = "sac"

    def __init__(self, model: SAC, *, action_scale: float = 40.0) -> None:
        self.model, self.action_scale = model, float(action_scale)

    def reset(self) -> None:
        """Stateless (the actor is a feed-forward net)."""

    def act(self, R, R_d):
        obs = np.array([R[0], R[1], R_d[0], R_d[1]], dtype=np.float64)
        action, _ = self.model.predict(obs, deterministic=True)
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        return float(a[0] * self.action_scale), float(a[1] * self.action_scale)
