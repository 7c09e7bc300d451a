"""Model-free RL velocity loops: SAC and PPO (stable-baselines3) on `WMR-Velocity-v0`.

`train_sac` / `train_ppo` learn on the eq. (27) pattern; `RLVelocityLoop` wraps the learned policy in the VNC's
interface (``reset()``, ``act(R, R_d)``) so the same episodes and metrics apply. The policy's weights are
saved as a plain `.npz` (`save_actor` / `load_actor`, ``allow_pickle=False``): stable-baselines3's own
`.zip` carries pickled objects, which this project never loads.

Two setups per algorithm (`SACSetup`, `PPOSetup`):
- ``DEFAULTS`` / ``PPO_DEFAULTS``: the plain environment (observation [v, ω, v_d, ω_d], reward −U,
  actions ±40 N m) and the algorithm at stable-baselines3's defaults — what a user gets out of the box;
- ``TUNED`` / ``PPO_TUNED``: what a reasonable user would try next, chosen by the same cumulative ladder
  (`benchmarks/rl_tuning.py`) on eq. (27) evaluations only (never on eq. (28)): the tracking errors in the
  observation, the bounded reward, a smaller action scale, smaller networks and a shorter horizon
  (docs/results.md, "Model-free RL environment").

Needs the optional extra ``rl`` (gymnasium, stable-baselines3).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback

from wmr_sim.envs import gym_path
from wmr_sim.envs.gym_env import REWARDS, PlantSource, WMRVelocityEnv, new_plant, observation
from wmr_sim.io import runs
from wmr_sim.plant.mujoco_plant import Plant
from wmr_sim.tasks import commands as cmd
from wmr_sim.tasks.episodes import run_velocity_episode


def _check_net_gamma(name: str, net, gamma) -> None:
    """A setup's network width and discount, the ranges every setup shares (`EnvSetup`, `PathSetup`)."""
    if not (isinstance(net, int) and 1 <= net <= 4096):
        raise ValueError(f"{name}.net must be an integer in [1, 4096], got {net!r}")
    if not 0 < gamma <= 1:
        raise ValueError(f"{name}.gamma must be in (0, 1], got {gamma!r}")


@dataclass(frozen=True)
class EnvSetup:
    """The environment options and the hyper-parameters both algorithms share (the ladder's rungs)."""

    algo: ClassVar[str] = ""
    action_scale: float = 40.0
    """N m of an action ±1."""
    observe_error: bool = False
    """Append v_d − v, ω_d − ω to the observation."""
    reward: str = "utility"
    """"utility" (−U of eq. (12)) or "bounded" (−(1 − exp(−U/U_REF)))."""
    net: int = 256
    """Hidden units per layer of actor and critics (two layers; SAC's default 256; PPO's 64)."""
    gamma: float = 0.99
    """Discount (stable-baselines3's default 0.99; the VNC's η is 0.9)."""
    learning_rate: float = 3e-4
    batch_size: int = 256

    def __post_init__(self) -> None:
        name = type(self).__name__
        if not (np.isfinite(self.action_scale) and 0 < self.action_scale <= 1000):
            raise ValueError(f"{name}.action_scale must be in (0, 1000] N m, got {self.action_scale!r}")
        if self.reward not in REWARDS:
            raise ValueError(f"{name}.reward must be one of {REWARDS}, got {self.reward!r}")
        _check_net_gamma(name, self.net, self.gamma)

    def env(self, plant_config: PlantSource = None, pattern: str = "eq27") -> WMRVelocityEnv:
        return WMRVelocityEnv(
            plant_config,
            pattern=pattern,
            action_scale=self.action_scale,
            observe_error=self.observe_error,
            reward=self.reward,
        )

    def kwargs(self) -> dict:
        """The stable-baselines3 constructor's hyper-parameters."""
        return dict(
            gamma=self.gamma,
            learning_rate=self.learning_rate,
            batch_size=self.batch_size,
            policy_kwargs=dict(net_arch=[self.net, self.net]),
        )

    def small_budget(self, steps: int) -> EnvSetup:
        """The setup scaled so that a tiny budget (tests, --quick) still does some updates."""
        return self


@dataclass(frozen=True)
class SACSetup(EnvSetup):
    """SAC: off-policy, one gradient step per environment step."""

    algo: ClassVar[str] = "sac"
    learning_starts: int = 100

    def kwargs(self) -> dict:
        return {**super().kwargs(), "learning_starts": self.learning_starts}

    def small_budget(self, steps: int) -> SACSetup:
        if steps >= 4 * self.learning_starts:
            return self
        return dataclasses.replace(self, learning_starts=max(1, steps // 4), batch_size=min(self.batch_size, 64))


@dataclass(frozen=True)
class PPOSetup(EnvSetup):
    """PPO: on-policy, `n_epochs` passes over each rollout of `n_steps` (stable-baselines3's defaults here)."""

    algo: ClassVar[str] = "ppo"
    net: int = 64
    batch_size: int = 64
    n_steps: int = 2048
    """Environment steps per rollout (2048: two eq. (27) episodes)."""
    n_epochs: int = 10
    gae_lambda: float = 0.95
    ent_coef: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (isinstance(self.n_steps, int) and 2 <= self.n_steps <= 1_000_000):
            raise ValueError(f"PPOSetup.n_steps must be an integer in [2, 1000000], got {self.n_steps!r}")

    def kwargs(self) -> dict:
        return {
            **super().kwargs(),
            "n_steps": self.n_steps,
            "n_epochs": self.n_epochs,
            "gae_lambda": self.gae_lambda,
            "ent_coef": self.ent_coef,
        }

    def small_budget(self, steps: int) -> PPOSetup:
        if steps >= 2 * self.n_steps:
            return self
        n = max(8, steps // 2)
        return dataclasses.replace(self, n_steps=n, batch_size=n)  # one minibatch per epoch


DEFAULTS = SACSetup()
TUNED = SACSetup(action_scale=20.0, observe_error=True, reward="bounded", net=64, gamma=0.9, learning_starts=1000)
"""Chosen by benchmarks/rl_tuning.py sac (eq. (27) evaluations; the grid and its scores are in docs/results.md)."""
PPO_DEFAULTS = PPOSetup()
PPO_TUNED = PPOSetup(action_scale=20.0, observe_error=True, reward="bounded", net=64, gamma=0.9)
"""Chosen by benchmarks/rl_tuning.py ppo (the same ladder as SAC's; docs/results.md)."""
SETUPS = {"defaults": DEFAULTS, "tuned": TUNED}
PPO_SETUPS = {"defaults": PPO_DEFAULTS, "tuned": PPO_TUNED}
ALGOS = {"sac": (SAC, SETUPS), "ppo": (PPO, PPO_SETUPS)}
"""algorithm → (stable-baselines3 class, its setups by name)."""


def make_model(algo: str, env, *, seed: int = 0, **kwargs) -> BaseAlgorithm:
    """SAC or PPO (MlpPolicy), CPU, seeded; `kwargs` override stable-baselines3's defaults."""
    from stable_baselines3.common.logger import Logger

    opts = dict(seed=seed, device="cpu", verbose=0)
    opts.update(kwargs)
    model = ALGOS[algo][0]("MlpPolicy", env, **opts)
    if not opts.get("verbose") and opts.get("tensorboard_log") is None:
        # a logger with no outputs: stable-baselines3's default one makes an empty /tmp/SB3-<date> per training
        model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def make_sac(env: WMRVelocityEnv, *, seed: int = 0, **kwargs) -> SAC:
    """`make_model` for SAC."""
    return make_model("sac", env, seed=seed, **kwargs)


class _EvalCallback(BaseCallback):
    """Every `every` steps: one deterministic eq. (27) episode → (steps, training wall s, RMS v, RMS ω)."""

    def __init__(self, setup: EnvSetup, plant_config: PlantSource, every: int, progress=None) -> None:
        super().__init__()
        self.setup, self.every, self.progress = setup, int(every), progress
        self.plant = new_plant(plant_config)
        self.history: list[tuple[int, float, float, float]] = []
        self._t0 = time.perf_counter()
        self._eval_s = 0.0

    def _on_step(self) -> bool:
        if self.every > 0 and self.num_timesteps % self.every == 0:
            t = time.perf_counter()
            loop = RLVelocityLoop(self.model, setup=self.setup)
            ev, ew = evaluate(self.plant, loop, "eq27")
            self._eval_s += time.perf_counter() - t
            self.history.append((self.num_timesteps, self.train_wall_s, ev, ew))
            if self.progress is not None:
                self.progress(self.num_timesteps, ev, ew)
        return True

    @property
    def train_wall_s(self) -> float:
        return time.perf_counter() - self._t0 - self._eval_s


def evaluate(plant: Plant, loop, pattern: str) -> tuple[float, float]:
    """RMS (v, ω) of one episode of `pattern` (inf for an episode the plant ends early)."""
    try:
        return run_velocity_episode(plant, loop, cmd.PATTERNS[pattern]()).rms
    except Exception:  # a runaway (tip-over, simulator warning) scores worst
        return float("inf"), float("inf")


def train(
    steps: int,
    *,
    setup: EnvSetup = DEFAULTS,
    seed: int = 0,
    plant_config: PlantSource = None,
    eval_every: int = 0,
    progress=None,
    **kwargs,
) -> BaseAlgorithm:
    """Train the setup's algorithm (SAC or PPO) for `steps` environment steps on eq. (27) episodes.

    Returns the model; with `eval_every` > 0 also records `model.wmr_history`, a list of
    (steps, training wall s, eq. (27) RMS v, RMS ω) and `model.wmr_train_wall_s`.
    `kwargs` override the setup's hyper-parameters.
    """
    env = setup.env(plant_config)
    opts = setup.kwargs()
    opts.update(kwargs)
    model = make_model(setup.algo, env, seed=seed, **opts)
    cb = _EvalCallback(setup, plant_config, eval_every, progress)
    model.learn(total_timesteps=int(steps), callback=cb)
    model.wmr_history = cb.history
    model.wmr_train_wall_s = cb.train_wall_s
    model.wmr_setup = setup
    return model


def train_sac(steps: int, *, setup: SACSetup = DEFAULTS, **kwargs) -> SAC:
    """`train` with SAC (`setup` a `SACSetup`)."""
    return train(steps, setup=setup, **kwargs)


def train_ppo(steps: int, *, setup: PPOSetup = PPO_DEFAULTS, **kwargs) -> PPO:
    """`train` with PPO (`setup` a `PPOSetup`)."""
    return train(steps, setup=setup, **kwargs)


def _policy_module(model: BaseAlgorithm) -> torch.nn.Module:
    """What acts: SAC's actor, or PPO's whole policy (its action head shares the feature extractor)."""
    return model.policy.actor if isinstance(model, SAC) else model.policy


def save_actor(
    model: BaseAlgorithm, path: str | Path, *, setup: EnvSetup | None = None, action_scale: float | None = None
):
    """The acting network's parameters as arrays (no pickle), with the setup's environment options."""
    setup = setup or getattr(model, "wmr_setup", DEFAULTS)
    if action_scale is not None:
        setup = dataclasses.replace(setup, action_scale=float(action_scale))
    arrays = {f"actor.{k}": v.detach().cpu().numpy() for k, v in _policy_module(model).state_dict().items()}
    arrays["action_scale"] = np.array(float(setup.action_scale))
    arrays["observe_error"] = np.array(bool(setup.observe_error))
    runs.save_npz(path, arrays)


def load_actor(model: BaseAlgorithm, path: str | Path) -> float:
    """Load `save_actor` output into `model`'s actor; returns the action scale."""
    with np.load(path, allow_pickle=False) as npz:
        state = {k[len("actor.") :]: torch.from_numpy(npz[k]) for k in npz.files if k.startswith("actor.")}
        scale = float(npz["action_scale"])
    _policy_module(model).load_state_dict(state)
    return scale


class RLVelocityLoop:
    """A learned policy (SAC or PPO) as a velocity loop: the environment's observation → deterministic action ×
    action_scale."""

    def __init__(
        self, model: BaseAlgorithm, *, action_scale: float | None = None, setup: EnvSetup | None = None
    ) -> None:
        setup = setup or getattr(model, "wmr_setup", DEFAULTS)
        self.model, self.name = model, setup.algo
        self.action_scale = float(setup.action_scale if action_scale is None else action_scale)
        self.observe_error = setup.observe_error

    def reset(self) -> None:
        """Stateless (the actor is a feed-forward net)."""

    def act(self, R, R_d):
        obs = observation(float(R[0]), float(R[1]), float(R_d[0]), float(R_d[1]), self.observe_error)
        action, _ = self.model.predict(obs, deterministic=True)
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        return float(a[0] * self.action_scale), float(a[1] * self.action_scale)


# ------------------------------------------------------------------------------------ the posture layer
PATH_ALGOS = ("sac", "ppo")


@dataclass(frozen=True)
class PathSetup:
    """A path-following agent on `WMR-Path-v0`: the task's rungs (the environment's observation and reward,
    `gym_path.OBSERVATIONS`, `gym_path.REWARDS`) and the algorithm's hyper-parameters. The defaults are the first
    rung: the PNC's planned displacements, progress less cross-track, SAC at a horizon of ~50 steps (1 s)."""

    algo: str = "sac"
    observation: str = "displacements"
    reward: str = "progress"
    action: str = "command"
    """`gym_path.ACTIONS`: the command itself, or a correction of the planned step's command."""
    net: int = 64
    """Hidden units per layer (two layers) of the actor and the critics."""
    gamma: float = 0.98
    learning_rate: float = 3e-4
    batch_size: int = 256
    learning_starts: int = 1000
    """SAC: random steps before learning."""
    n_steps: int = 2048
    """PPO: environment steps per rollout."""
    n_epochs: int = 10
    """PPO: passes over each rollout."""
    ent_coef: float = 0.0
    """PPO: the entropy bonus."""
    log_std_init: float | None = None
    """The policy's initial log standard deviation (None: stable-baselines3's, PPO 0 — actions of ±1 noise at the
    start — and SAC −3)."""
    validate_every: int = 0
    """Steps between scores on the validation paths; > 0 keeps the best-scoring policy (`train_path`)."""
    validation_paths: int = 3
    """How many validation paths score a policy (`validate_path_policy`)."""

    def __post_init__(self) -> None:
        if self.algo not in PATH_ALGOS:
            raise ValueError(f"PathSetup.algo must be one of {PATH_ALGOS}, got {self.algo!r}")
        if self.observation not in gym_path.OBSERVATIONS:
            raise ValueError(f"PathSetup.observation must be one of {gym_path.OBSERVATIONS}, got {self.observation!r}")
        if self.reward not in gym_path.REWARDS:
            raise ValueError(f"PathSetup.reward must be one of {gym_path.REWARDS}, got {self.reward!r}")
        if self.action not in gym_path.ACTIONS:
            raise ValueError(f"PathSetup.action must be one of {gym_path.ACTIONS}, got {self.action!r}")
        _check_net_gamma("PathSetup", self.net, self.gamma)
        if not (isinstance(self.validate_every, int) and 0 <= self.validate_every <= 100_000_000):
            raise ValueError(
                f"PathSetup.validate_every must be an integer in [0, 100000000], got {self.validate_every!r}"
            )
        if not (isinstance(self.validation_paths, int) and 1 <= self.validation_paths <= 1000):
            raise ValueError(
                f"PathSetup.validation_paths must be an integer in [1, 1000], got {self.validation_paths!r}"
            )

    def env(self, plant_config: PlantSource = None):
        """`WMR-Path-v0` on random paths with this setup's observation and reward."""
        return gym_path.WMRPathEnv(
            plant_config=plant_config, observation=self.observation, reward=self.reward, action=self.action
        )

    def kwargs(self) -> dict:
        """The stable-baselines3 constructor's hyper-parameters for `algo`."""
        common = dict(
            gamma=self.gamma,
            learning_rate=self.learning_rate,
            batch_size=self.batch_size,
            policy_kwargs=dict(net_arch=[self.net, self.net]),
        )
        if self.log_std_init is not None:
            common["policy_kwargs"]["log_std_init"] = self.log_std_init
        if self.algo == "sac":
            return {**common, "learning_starts": self.learning_starts}
        return {**common, "n_steps": self.n_steps, "n_epochs": self.n_epochs, "ent_coef": self.ent_coef}


PATH_SETUPS: dict[str, PathSetup] = {
    "first": PathSetup(),
    "sac": PathSetup(algo="sac", observation="path", reward="plan"),
    "ppo": PathSetup(
        algo="ppo",
        observation="path",
        reward="plan",
        action="residual",
        gamma=0.9,
        log_std_init=-2.5,
        validate_every=10000,
        validation_paths=8,
    ),
}
"""The path agents: the first rung (what `wmr compare` trained before the ladder), and SAC's and PPO's tuned setups
(`benchmarks/path_rl_ladder.py`; PPO's is the rung "residual_choose", docs/results/path-rl-ladder-2.md)."""


VALIDATION_SEED = 10_000
"""The generator of the validation paths (`validate_path_policy`): random paths as in training, never the test
paths, and the same for every seed and run."""


def validate_path_policy(
    model: BaseAlgorithm, setup: PathSetup, *, paths: int | None = None, plant_config=None
) -> float:
    """The deterministic policy on `paths` (default `setup.validation_paths`) validation paths
    (`gym_path.random_path` from `VALIDATION_SEED`): the
    score is the number of paths it did not finish plus the mean RMS cross-track over them in units of
    `gym_path.CT_SCALE` (lower is better; finishing every path dominates)."""
    rng = np.random.default_rng(VALIDATION_SEED)
    failed, rms = 0, []
    for k in range(setup.validation_paths if paths is None else paths):
        env = gym_path.WMRPathEnv(
            gym_path.random_path(rng), plant_config=plant_config, observation=setup.observation, action=setup.action
        )
        obs, _ = env.reset(seed=VALIDATION_SEED + k)
        ct, done, info = [], False, {}
        while not done:
            obs, _, terminated, truncated, info = env.step(model.predict(obs, deterministic=True)[0])
            ct.append(info["cross_track"])
            done = terminated or truncated
        failed += not info.get("reached_end", False)
        rms.append(math.sqrt(float(np.mean(np.square(ct)))))
    return failed + float(np.mean(rms)) / gym_path.CT_SCALE


def train_path(
    steps: int,
    *,
    setup: PathSetup = PATH_SETUPS["sac"],
    seed: int = 0,
    plant_config: PlantSource = None,
    progress=None,
    **kwargs,
) -> BaseAlgorithm:
    """`setup`'s algorithm on `WMR-Path-v0` with a random path each episode (`gym_path.random_path`: none of the
    paper's test paths), for `steps` environment steps; `kwargs` override its hyper-parameters. Returns the model,
    with `model.wmr_train_wall_s` and `model.wmr_setup`; `progress(steps_done)` every tenth of the budget.

    `setup.validate_every` > 0 (and below `steps`): every so many steps and at the end the policy is scored on the
    validation paths
    (`validate_path_policy`), and the model returned carries the best-scoring policy's weights — RL's returns are
    not monotone in training, and the policy is chosen on paths no test uses. ``model.wmr_validation`` lists
    (steps, score); ``model.wmr_chosen_at`` the steps of the policy kept."""
    import copy

    env = setup.env(plant_config)
    opts = setup.kwargs()
    opts.update(kwargs)
    model = make_model(setup.algo, env, seed=seed, **opts)
    validate_every = setup.validate_every
    history: list[tuple[int, float]] = []
    best: dict = {}
    eval_s = 0.0

    def validate(n: int) -> None:
        nonlocal eval_s
        t = time.perf_counter()
        score = validate_path_policy(model, setup, plant_config=plant_config)
        history.append((n, score))
        if not best or score < best["score"]:
            best.update(score=score, steps=n, state=copy.deepcopy(model.policy.state_dict()))
        eval_s += time.perf_counter() - t

    class _Progress(BaseCallback):
        def _on_step(self) -> bool:
            n = self.num_timesteps
            if progress is not None and n % max(1, steps // 10) == 0:
                progress(n)
            if validate_every > 0 and n % validate_every == 0 and n < steps:
                validate(n)
            return True

    t0 = time.perf_counter()
    model.learn(total_timesteps=int(steps), callback=_Progress())
    if 0 < validate_every < steps:  # else there is one policy only, nothing to choose from
        validate(int(steps))
        model.policy.load_state_dict(best["state"])
    model.wmr_chosen_at = best.get("steps", int(steps))
    model.wmr_validation = history
    model.wmr_train_wall_s = time.perf_counter() - t0 - eval_s
    model.wmr_setup = setup
    return model


def path_posture_controller(model: BaseAlgorithm, *, dt: float):
    """The deterministic policy of `train_path` as a posture controller (like the PNC), observing as it learnt."""
    setup = getattr(model, "wmr_setup", PATH_SETUPS["first"])
    post = gym_path.PolicyPostureController(
        lambda obs: model.predict(obs, deterministic=True)[0], dt=dt, observation=setup.observation, action=setup.action
    )
    post.name = setup.algo
    return post
