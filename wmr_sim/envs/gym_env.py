"""A Gymnasium environment over the plant, for model-free RL baselines: ``WMR-Velocity-v0``.

- observation: [v, ω, v_d, ω_d] — the encoder (v, ω) and the command the next action should reach;
- action: the two wheel torques scaled to [−1, 1] (× `action_scale` N m, default the ±40 N m limit): a finite
  (2,) array (or list, tuple), values beyond ±1 clipped; any other is a ValueError (`check_action`);
- reward: −U of eq. (12), 0.25 (v − v_d)² + 0.25 (ω − ω_d)², of the state the action produced against
  the command it was given (what the VNC minimises);
- an episode follows a command pattern (eq. (27) by default) from rest, 1000 steps; it terminates early
  if the robot tips over or the simulator warns.

Options for a fair model-free baseline (at the defaults above SAC tracked several times worse, docs/results.md:
the ±40 N m range is far wider than tracking needs and the unbounded quadratic reward lets runaways
dominate): ``observe_error=True`` appends the tracking errors (v_d − v, ω_d − ω) to the observation,
``reward="bounded"`` gives −(1 − exp(−U/U_REF)) ∈ (−1, 0] instead of −U, and a smaller ``action_scale``.
The registered id keeps the plain defaults (observation [v, ω, v_d, ω_d], reward −U, ±40 N m).

Gymnasium conventions: ``gymnasium.make("WMR-Velocity-v0")`` after ``import wmr_sim`` (the ids of
`wmr_sim.envs.GYM_ENVS` are registered when gymnasium is imported); ``render_mode="rgb_array"`` gives chase-camera
frames (`wmr_sim.io.camera`, headless through EGL), ``"human"`` MuJoCo's viewer where a display exists;
``metadata["render_fps"]`` is 1/Δ; ``reset(seed=…)`` seeds everything random in the episode (encoder noise and
dropout, random pushes); a ``step`` before the first ``reset`` or after the episode ended (terminated or truncated)
is a RuntimeError.

Ground truth in ``info`` (every step's and reset's; score a rollout with `wmr_sim.envs.evaluate.evaluate`). The step
that takes the plant from control instant n to n+1 (n = 0, 1, …) returns the row n of the testbed's
`wmr_sim.tasks.episodes.run_velocity_episode`:

- ``"step"``: n, the row;  ``"dt"``: Δ [s] (instant n is at n·Δ);
- ``"R_d"`` (2,): the command (v_d, ω_d) of row n, the one this action was given (and the reward scored);
- ``"R_meas"`` (2,): the encoder (v, ω) at instant n — the reading in the observation the action answered;
- ``"R_true"`` (2,), ``"pose"`` (3,) (x, y, θ), ``"pose_odom"`` (3,): ground-truth (v, ω), ground-truth pose and
  the odometry pose at instant n, before this step (the state the action was chosen in);
- ``"torque"`` (2,): the wheel torques (τ_l, τ_r) applied during n → n+1, after the motors saturate [N m];
  ``"torque_requested"`` (2,): those asked for, the action (clipped to [−1, 1]) × `action_scale`;
- ``"tilt"``: the chassis tilt after the step, at n+1 [rad] (what ends the episode past TIP_ANGLE);
- ``"failure"``: why the episode failed at this step, as the testbed's episode would say (a simulator warning,
  tipping over), '' otherwise; ``"plant_warning"``: True when the simulator warned (the state after is unsound);
- ``"utility"``: U of the state after the step (n+1) against R_d(n), what the reward is made of.

So a rollout's rows 0…N−1 are the episode's rows: the state after the last step appears in no row (as in
`run_velocity_episode`). The reset's info describes instant 0 (step 0, R_d the first command, R_meas the
reading in the first observation) with NaN torques (nothing applied yet; `evaluate` drops it).

`pattern` is a name ("eq27", "eq28") or a custom (N, 2) array of commands (v_d, ω_d); the episode truncates
after its N steps (the registered id also stops at 1000: ``gymnasium.make(…, max_episode_steps=N)`` for more).

Needs the optional extra ``rl`` (gymnasium); the core never imports this module.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from wmr_sim.io.camera import ChaseCamera
from wmr_sim.plant.config import TIP_ANGLE
from wmr_sim.plant.mujoco_plant import Plant, PlantConfig, PlantWarning
from wmr_sim.tasks import commands as cmd

PlantSource = PlantConfig | Callable[[], Plant] | None
"""What an environment drives: ``[plant]`` settings (the robot file they name, no mismatch), or a function making a
plant (``functools.partial(wmr_sim.catalogue.build.make_plant, settings)``: with the settings' mismatches and model)."""


def new_plant(source: PlantSource) -> Plant:
    """The plant `source` describes (`PlantSource`)."""
    if callable(source):
        plant = source()
        if not isinstance(plant, Plant):
            raise TypeError(f"plant_config: a function must make a MuJoCo Plant, it made a {type(plant).__name__}")
        return plant
    return Plant(source)


OBS_BOUND = 20.0
"""Observations are clipped to ±20 (m/s, rad/s): far beyond anything the robot reaches on its wheels."""
U_REF = 0.01
"""Scale of the bounded reward: U = 0.01 is a 0.2 m/s (or rad/s) error in one channel, eq. (12)."""
REWARDS = ("utility", "bounded")
ACTION_ALLOWED = "a finite array of shape (2,) (the action space: values in [-1, 1]; finite values beyond are clipped)"
"""What `step` accepts as an action (`check_action`), in its ValueError."""
NOT_RESET = "step() was called before reset()"


class WMRVelocityEnv(gym.Env):
    """The velocity loop as an RL task.

    Args: plant_config, pattern ("eq27", "eq28" or an (N, 2) array of (v_d, ω_d)), action_scale [N m] (the
    torque of action ±1), observe_error (append v_d − v, ω_d − ω to the observation), reward ("utility": −U of
    eq. (12); "bounded": −(1 − exp(−U/U_REF))). `info`: the module docstring.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 50}

    def __init__(
        self,
        plant_config: PlantSource = None,
        *,
        pattern: str | np.ndarray = "eq27",
        action_scale: float = 40.0,
        observe_error: bool = False,
        reward: str = "utility",
        render_mode: str | None = None,
        width: int = 480,
        height: int = 360,
    ) -> None:
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        if render_mode == "human" and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise ValueError("render_mode='human' needs a display (DISPLAY is not set); use 'rgb_array'")
        if not (np.isfinite(action_scale) and 0 < action_scale <= 1000):
            raise ValueError(f"action_scale must be in (0, 1000] N m, got {action_scale!r}")
        if reward not in REWARDS:
            raise ValueError(f"reward must be one of {REWARDS}, got {reward!r}")
        commands = command_pattern(pattern)
        self.plant = new_plant(plant_config)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.plant.dt)}
        self.render_mode = render_mode
        self._camera = ChaseCamera(self.plant, width=width, height=height) if render_mode else None
        self.commands = commands
        self.action_scale = float(action_scale)
        self.observe_error = bool(observe_error)
        self.reward_kind = reward
        n_obs = 6 if self.observe_error else 4
        self.observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(n_obs,), dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._n = 0
        self._meas = (0.0, 0.0)
        self._truth = ((0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self._ended = NOT_RESET

    def _obs(self) -> np.ndarray:
        """The observation at the current instant; it also keeps the encoder reading and the ground truth of
        this instant for the next step's info (one encoder read per instant, as the testbed's episode)."""
        v, w = self._meas = self.plant.encoder_velocity()
        p = self.plant
        self._truth = (p.true_velocity(), p.true_pose(), p.odometry_pose())
        vd, wd = self.commands[min(self._n, len(self.commands) - 1)]
        return observation(v, w, vd, wd, self.observe_error)

    def _info(self, n: int, meas, truth, torque, requested, failure: str = "", warned: bool = False) -> dict:
        R_true, pose, pose_odom = truth
        return {
            "step": n,
            "dt": self.plant.dt,
            "R_d": np.array(self.commands[min(n, len(self.commands) - 1)], dtype=np.float64),
            "R_meas": np.array(meas, dtype=np.float64),
            "R_true": np.array(R_true, dtype=np.float64),
            "pose": np.array(pose, dtype=np.float64),
            "pose_odom": np.array(pose_odom, dtype=np.float64),
            "torque": np.array(torque, dtype=np.float64),
            "torque_requested": np.array(requested, dtype=np.float64),
            "tilt": self.plant.tilt(),
            "failure": failure,
            "plant_warning": warned,
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """A new episode from rest. `seed` seeds everything random in it (the plant's encoder noise and dropout,
        random pushes) through Gymnasium's `np_random`: the same seed, the same episode; later resets without a
        seed draw new faults from that stream."""
        super().reset(seed=seed)
        self.plant.reset(seed=int(self.np_random.integers(2**63)))
        self._n = 0
        self._ended = ""
        obs = self._obs()
        if self.render_mode == "human":
            self._camera.show()
        nan = (float("nan"), float("nan"))
        return obs, self._info(0, self._meas, self._truth, nan, nan)

    def render(self):
        """The robot from a chase camera: an (height, width, 3) uint8 image ("rgb_array"), or the viewer window
        brought up to date ("human")."""
        if self._camera is None:
            return None
        if self.render_mode == "human":
            self._camera.show()
            return None
        return self._camera.frame()

    def close(self) -> None:
        if self._camera is not None:
            self._camera.close()
            self._camera = None

    def step(self, action):
        """One control step n → n+1 with the wheel torques `action` × `action_scale`.

        `action`: anything ``np.asarray(action, float)`` makes a finite array of shape (2,) (a list, a tuple, a
        float32 or float64 array); finite values outside [−1, 1] are clipped to it. Any other shape, NaN or inf
        is a ValueError (`check_action`); a step before `reset` or after the episode ended (terminated or
        truncated) a RuntimeError."""
        check_running(self._ended)
        a = np.clip(check_action(action), -1.0, 1.0)
        n, meas, truth = self._n, self._meas, self._truth  # instant n, before the step
        target = self.commands[n]
        requested = a * self.action_scale
        failure, warned = "", False
        try:
            self.plant.step(requested)
        except PlantWarning as exc:
            failure, warned = str(exc), True  # the message of the testbed's PlantFault
        self._n += 1
        obs = self._obs()
        v, w = self._truth[0]
        U = 0.25 * ((v - target[0]) ** 2 + (w - target[1]) ** 2)  # eq. (12)
        reward = -float(U) if self.reward_kind == "utility" else -float(-np.expm1(-U / U_REF))
        tilt = self.plant.tilt()
        if not failure and tilt > TIP_ANGLE:
            failure = f"the robot tipped over at step {n + 1} (tilt {tilt:.2f} rad)"
        terminated = bool(failure)
        truncated = self._n >= len(self.commands)
        self._ended = episode_end(self._n, terminated, truncated)
        if self.render_mode == "human":
            self._camera.show()
        info = self._info(n, meas, truth, self.plant.applied_torques, requested, failure, warned)
        info["utility"] = U
        return obs, reward, terminated, truncated, info


def check_action(action) -> np.ndarray:
    """`action` as a float64 array of shape (2,): whatever ``np.asarray(action, float)`` makes a finite (2,) array
    of (a list, a tuple, a float32 array, …); anything else is a ValueError that names the shape or values it got
    and the allowed ones. Out-of-range values pass (the environments clip them to [−1, 1])."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"action must be {ACTION_ALLOWED}, got {type(action).__name__} {action!r:.80}") from None
    if a.shape != (2,):
        raise ValueError(f"action must be {ACTION_ALLOWED}, got shape {a.shape}: {a.tolist()!r:.80}")
    if not np.isfinite(a).all():
        raise ValueError(f"action must be {ACTION_ALLOWED}, got non-finite values {a.tolist()}")
    return a


def episode_end(n: int, terminated: bool, truncated: bool) -> str:
    """Why a step at `n` steps into the episode was its last ('' if it was not), for `check_running`."""
    if not (terminated or truncated):
        return ""
    return f"the episode ended ({'terminated' if terminated else 'truncated'}) at step {n}"


def check_running(ended: str) -> None:
    """A RuntimeError when the episode cannot step: before the first `reset`, or after it ended."""
    if ended:
        raise RuntimeError(f"{ended}: call reset() before step()")


def command_pattern(pattern) -> np.ndarray:
    """The commands of `pattern`: a name of `wmr_sim.tasks.commands.PATTERNS`, or a finite (N, 2) array of (v_d, ω_d)
    (copied); anything else is a ValueError that names the allowed forms."""
    allowed = f"one of {sorted(cmd.PATTERNS)} or a finite (N, 2) array of commands (v_d, ω_d), N ≥ 1"
    if isinstance(pattern, str):
        if pattern not in cmd.PATTERNS:
            raise ValueError(f"pattern must be {allowed}, got {pattern!r}")
        return cmd.PATTERNS[pattern]()
    try:
        arr = np.array(pattern, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"pattern must be {allowed}, got {type(pattern).__name__} {pattern!r:.80}") from None
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] != 2:
        raise ValueError(f"pattern must be {allowed}, got an array of shape {arr.shape}")
    if not np.isfinite(arr).all():
        bad = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
        raise ValueError(f"pattern must be {allowed}, got a non-finite command at row {bad}: {arr[bad].tolist()}")
    return arr


def observation(v: float, w: float, vd: float, wd: float, observe_error: bool) -> np.ndarray:
    """The environment's observation of (v, ω) measured and the command (v_d, ω_d), clipped to ±OBS_BOUND."""
    obs = [v, w, vd, wd, vd - v, wd - w] if observe_error else [v, w, vd, wd]
    return np.clip(np.array(obs, dtype=np.float64), -OBS_BOUND, OBS_BOUND)
