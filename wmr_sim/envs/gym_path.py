"""A Gymnasium environment for the posture layer: ``WMR-Path-v0`` — follow a path by choosing velocity commands.

The loop of the paper's Fig. 2 with the posture controller replaced by the agent: the planner (arc-line and
eq. (26)) gives the planned positions for n+1 and n+2, the agent answers with (v_d, ω_d), and a velocity loop
(a computed-torque loop through the nominal model by default; any object with ``reset()`` / ``act(R, R_d)``,
e.g. a trained VNC) drives the MuJoCo plant.

- observation (9): the planned displacements (n → n+1), (n+1 → n+2) and the last driven one (n−1 → n), each
  (dx, dy, dθ) in the robot's frame at n and divided by Δ — what the PNC's inputs (eqs. (21), (22)) are made
  of, so the learned posture controller sees what the PNC sees (`PathObservation`);
- action: (v_d, ω_d) = (a₀ · V_SCALE, a₁ · W_SCALE) for a ∈ [−1, 1]², the eq. (27) domain (a finite (2,)
  array, values beyond ±1 clipped; any other is a ValueError; a step after the end or before `reset`, a
  RuntimeError); with ``action="residual"`` (`ACTIONS`), a is added to the planned step's command
  (`planned_command`) first;
- reward: the progress along the path in units of the planner's step (≈ 1 at v_ref), minus the squared
  cross-track error in units of CT_SCALE (capped at 1), so each term is O(1); or another of `REWARDS`
  (the observation's and the reward's choices are the rungs of `benchmarks/path_rl_ladder.py`);
- an episode ends when the path's end is reached (terminated), the robot tips or the simulator warns
  (terminated), or after the drive's time limit (truncated).

Paths: a built-in name or an (N, 2) array; by default (`path=None`) each reset draws a random path from
`random_path` — polylines with corners and smooth bends that none of the paper's tests uses, so a policy
learned here can be tested on eqs. (29), (30) and the right turn like every posture controller.

Ground truth in ``info`` (score a rollout with ``wmr_sim.envs.evaluate.evaluate(infos, kind="drive", path=…)``): the
step that takes the plant from control instant n to n+1 returns the row n of the testbed's
`wmr_sim.tasks.episodes.run_drive_episode`:

- ``"step"``: n;  ``"dt"``: Δ [s];
- ``"pose_odom"`` (3,): the odometry pose at n (what the planner and the observation saw); ``"planned"`` (2, 3)
  and ``"target"`` (2,): the planner's poses for n+1, n+2 and its target point, planned from it;
- ``"R_d"`` (2,): the agent's command (v_d, ω_d) of this step; ``"R_meas"`` (2,): the encoder (v, ω) at n, what
  the velocity loop was given;
- ``"R_true"`` (2,), ``"pose"`` (3,): ground-truth (v, ω) and pose (x, y, θ) at n, before the step;
- ``"torque"`` (2,): the wheel torques applied during n → n+1, after saturation [N m]; ``"torque_requested"``
  (2,): those the velocity loop asked for;
- after the step, at n+1: ``"tilt"`` [rad], ``"cross_track"`` (the true position's distance to the path, as in
  the reward [m]), ``"reached_end"`` (the planner's end test on the new plan);
- ``"failure"``: why the drive failed at this step, in the words of `run_drive_episode` (a simulator warning,
  tipping over, the time limit), '' otherwise; ``"plant_warning"``: True when the simulator warned (the state
  after is unsound; the drive episode keeps no row for that step).

The reset's info describes instant 0 the same way, with NaN for the command and the torques (none yet), and
carries the episode's reference path, ``"path"`` (M, 2) (drawn anew each reset by default).

Needs the optional extra ``rl`` (gymnasium).
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from wmr_sim.controllers.baselines import ComputedTorqueLoop, PIGains
from wmr_sim.controllers.planner import Planner, PlannerConfig, Polyline
from wmr_sim.envs.gym_env import NOT_RESET, PlantSource, check_action, check_running, episode_end, new_plant
from wmr_sim.io.camera import ChaseCamera
from wmr_sim.plant.config import TIP_ANGLE
from wmr_sim.plant.mujoco_plant import PlantWarning
from wmr_sim.tasks import paths
from wmr_sim.tasks.episodes import judged_on_truth

V_SCALE = 1.0
"""v_d of an action a₀ = 1 [m/s] (eq. (27) commands reach 1 m/s)."""
W_SCALE = 2.0
"""ω_d of an action a₁ = 1 [rad/s] (eq. (27) commands reach 2 rad/s)."""
CT_SCALE = 0.1
"""Cross-track error [m] that costs as much reward as one step of progress earns."""
OBS_BOUND = 20.0


class PathObservation:
    """The agent's observation from the fed-back poses and the planner's planned poses (`reset`, `__call__`)."""

    def __init__(self, dt: float) -> None:
        self.dt = dt
        self._prev = None

    def reset(self, pose) -> None:
        self._prev = np.asarray(pose, dtype=float)

    def __call__(self, pose, planned: np.ndarray) -> np.ndarray:
        pose = np.asarray(pose, dtype=float)
        pts = np.vstack([self._prev, pose, planned])  # n−1, n, n+1, n+2
        self._prev = pose
        d = np.diff(pts, axis=0)  # (n−1 → n), (n → n+1), (n+1 → n+2)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        body = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]])
        body[:, 2] = (body[:, 2] + np.pi) % (2 * np.pi) - np.pi
        return np.clip(body[[1, 2, 0]].ravel() / self.dt, -OBS_BOUND, OBS_BOUND)


OBSERVATIONS = ("displacements", "path")
"""`WMRPathEnv`'s observations, the rungs of the path task's ladder (docs/results.md): the PNC's planned displacements
(9), or those and the robot's place in the path's frame (`path_features`, 14)."""
REWARDS = ("progress", "plan", "plan_track", "plan_near")
"""`WMRPathEnv`'s rewards: progress along the path less the cross-track error ("progress"), how near the robot
came to the pose the planner had planned for it ("plan", `plan_reward`), or that and the cross-track error d —
the plan reward is flat once the robot is a few mm off its planned pose, so alone it does not say that 10 cm off
the path is worse than 1 cm: "plan_track" subtracts |d| / CT_SCALE capped at 1 (a step can cost, so ending an
episode early can pay), "plan_near" adds 1 − that (never negative)."""
ACTIONS = ("command", "residual")
"""What `WMRPathEnv`'s action is: the command (v_d, ω_d) itself, or a correction added to the planned step's command
(`planned_command`; residual policy learning): the policy then starts from the planner's answer and learns what it
misses."""
LOOKAHEAD = (0.1, 0.25, 0.5)
"""Arc lengths ahead of the robot's projection [m] at which `path_features` gives the path's mean curvature."""
PLAN_SCALE = (0.002, 0.02)
"""The position [m] and heading [rad] errors from the planned pose at n+1 that halve the "plan" reward (one step at
the planner's speed is v_ref Δ = 10 mm)."""


def path_features(polyline, s: float, pose) -> np.ndarray:
    """The robot's place in the frame of the path (a `controllers.planner.Polyline`, the robot's projection at arc
    length s): the signed lateral offset (left positive) in units of CT_SCALE, the heading error [rad], and the mean
    curvature over each `LOOKAHEAD` distance ahead [1/m] (5 values)."""
    h = polyline.heading_at(s)
    q = polyline.point_at(s)
    lateral = (-math.sin(h) * (pose[0] - q[0]) + math.cos(h) * (pose[1] - q[1])) / CT_SCALE
    heading = (pose[2] - h + np.pi) % (2 * np.pi) - np.pi
    curv = [((polyline.heading_at(s + d) - h + np.pi) % (2 * np.pi) - np.pi) / d for d in LOOKAHEAD]
    return np.clip(np.array([lateral, heading, *curv]), -OBS_BOUND, OBS_BOUND)


def plan_reward(pose, planned_pose) -> float:
    """The "plan" reward of a step: 1 when the robot reached the pose planned for it (eq. (26)), falling with the
    position and heading errors in units of `PLAN_SCALE`: ½ (2^{−(e_p/σ_p)²} + 2^{−(e_θ/σ_θ)²})."""
    ep = math.hypot(pose[0] - planned_pose[0], pose[1] - planned_pose[1]) / PLAN_SCALE[0]
    eth = ((pose[2] - planned_pose[2] + math.pi) % (2 * math.pi) - math.pi) / PLAN_SCALE[1]
    return 0.5 * (2.0 ** (-ep * ep) + 2.0 ** (-eth * eth))


def planned_command(obs) -> np.ndarray:
    """The action that commands the planned step's speed and turn: the observation's displacement n → n+1 (÷ Δ
    already), as (v_d / V_SCALE, ω_d / W_SCALE). No learning; the base of the "residual" action."""
    return np.array([math.hypot(obs[0], obs[1]) / V_SCALE, obs[2] / W_SCALE])


def random_path(rng: np.random.Generator) -> np.ndarray:
    """A path for training: half the time a polyline of 2–4 legs (1.5–3 m) with corners of ±20–100°, half the
    time a sampled bend y = A sin(2π x / λ) e^{−x/L} (A ≤ 1 m, λ 4–10 m, 6–9 m long)."""
    if rng.random() < 0.5:
        pts, heading = [np.zeros(2)], 0.0
        for k in range(int(rng.integers(2, 5))):
            if k:
                heading += math.radians(rng.uniform(20.0, 100.0)) * rng.choice((-1.0, 1.0))
            leg = rng.uniform(1.5, 3.0)
            pts.append(pts[-1] + leg * np.array([math.cos(heading), math.sin(heading)]))
        return np.array(pts)
    x = np.arange(0.0, rng.uniform(6.0, 9.0), 0.01)
    amp, lam, decay = rng.uniform(0.2, 1.0), rng.uniform(4.0, 10.0), rng.uniform(3.0, 20.0)
    return np.column_stack([x, amp * np.sin(2 * np.pi * x / lam) * np.exp(-x / decay)])


def default_velocity_loop(dt: float):
    """Computed torque through the nominal model with the gains `wmr compare` tunes (Kp 50/s, Ki 500/s²)."""
    return ComputedTorqueLoop(PIGains(50.0, 500.0), dt=dt)


class WMRPathEnv(gym.Env):
    """Path following as an RL task (module docstring).

    Args: path (a built-in name, an (N, 2) array, or None for a random path per episode), plant_config,
    planner (`PlannerConfig`, e.g. arc_gamma), velocity_loop (default `default_velocity_loop`),
    time_limit_factor (the drive gives up after this × length / v_ref), render_mode ("rgb_array"), and the task's
    rungs: observation (`OBSERVATIONS`), reward (`REWARDS`), action (`ACTIONS`).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        path: str | np.ndarray | None = None,
        *,
        plant_config: PlantSource = None,
        planner: PlannerConfig | None = None,
        velocity_loop=None,
        time_limit_factor: float = 2.0,
        render_mode: str | None = None,
        observation: str = "displacements",
        reward: str = "progress",
        action: str = "command",
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if observation not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {OBSERVATIONS}, got {observation!r}")
        if reward not in REWARDS:
            raise ValueError(f"reward must be one of {REWARDS}, got {reward!r}")
        if action not in ACTIONS:
            raise ValueError(f"action must be one of {ACTIONS}, got {action!r}")
        self.observation, self.reward, self.action = observation, reward, action
        # an array is checked as a path file is (shape, finite, within the bounds, long enough to drive)
        self.fixed_path = (
            paths.get(path)
            if isinstance(path, str)
            else (None if path is None else paths.check_points(path, source="WMR-Path-v0 path"))
        )
        self.plant = new_plant(plant_config)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.plant.dt)}
        self.planner_config = planner or PlannerConfig()
        self.loop = velocity_loop if velocity_loop is not None else default_velocity_loop(self.plant.dt)
        self.time_limit_factor = float(time_limit_factor)
        self.observe = PathObservation(self.plant.dt)
        n_obs = 9 + (5 if observation == "path" else 0)
        self.observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(n_obs,), dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.render_mode = render_mode
        self._ended = NOT_RESET
        self._camera = None
        if render_mode:
            self._camera = ChaseCamera(self.plant)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        path = self.fixed_path if self.fixed_path is not None else random_path(self.np_random)
        self.path = path
        self.planner = Planner(path, self.planner_config, dt=self.plant.dt)
        start = paths.start_pose(path)
        self.plant.reset(start, seed=int(self.np_random.integers(2**63)))
        self.loop.reset()
        self.observe.reset(start)
        self._n, self._s = 0, 0.0
        self._ended = ""
        self._time_limit_s = self.time_limit_factor * self.planner.smoothed.length / self.planner_config.v_ref
        self._n_max = int(round(self._time_limit_s / self.plant.dt))
        self._pose = self.plant.odometry_pose()
        self._plan = self.planner.plan(self._pose)
        self._measure()
        obs = self._obs = self._observation()
        d, _, _ = self.planner.reference.project(self._truth[1][:2])
        nan = (float("nan"), float("nan"))
        info = self._info(0, self._pose, self._plan, nan, self._meas, self._truth, nan, nan)
        info.update(cross_track=d, reached_end=False, path=np.array(path, dtype=np.float64))
        return obs, info

    def _measure(self) -> None:
        """The encoder reading and the ground truth of the current instant, for the next step (one encoder read
        per instant, as in `run_drive_episode`)."""
        p = self.plant
        self._meas = p.encoder_velocity()
        self._truth = (p.true_velocity(), p.true_pose())

    def _info(self, n, pose_odom, plan, R_d, meas, truth, torque, requested, failure="", warned=False) -> dict:
        f64 = np.float64
        return {
            "step": n,
            "dt": self.plant.dt,
            "R_d": np.array(R_d, dtype=f64),
            "R_meas": np.array(meas, dtype=f64),
            "R_true": np.array(truth[0], dtype=f64),
            "pose": np.array(truth[1], dtype=f64),
            "pose_odom": np.array(pose_odom, dtype=f64),
            "planned": np.array(plan.planned, dtype=f64),
            "target": np.array(plan.target, dtype=f64),
            "torque": np.array(torque, dtype=f64),
            "torque_requested": np.array(requested, dtype=f64),
            "tilt": self.plant.tilt(),
            "failure": failure,
            "plant_warning": warned,
        }

    def step(self, action):
        """One control step n → n+1 with the command (v_d, ω_d) = (a₀ · V_SCALE, a₁ · W_SCALE) of `action` a.

        `action`: anything ``np.asarray(action, float)`` makes a finite array of shape (2,) (a list, a tuple, a
        float32 or float64 array); finite values outside [−1, 1] are clipped to it. Any other shape, NaN or inf
        is a ValueError (`wmr_sim.envs.gym_env.check_action`); a step before `reset` or after the episode ended
        (terminated or truncated) a RuntimeError."""
        check_running(self._ended)
        a = np.clip(check_action(action), -1.0, 1.0)
        if self.action == "residual":
            a = np.clip(a + planned_command(self._obs), -1.0, 1.0)
        R_d = (float(a[0]) * V_SCALE, float(a[1]) * W_SCALE)
        n, pose_n, plan_n, meas, truth = self._n, self._pose, self._plan, self._meas, self._truth  # instant n
        failure, warned = "", False
        u = self.loop.act(meas, R_d)
        try:
            self.plant.step(u)
        except PlantWarning as exc:
            failure, warned = str(exc), True
        self._n += 1
        pose = self._pose = self.plant.odometry_pose()
        self._plan = self.planner.plan(pose)
        self._measure()
        step_len = self.planner.d_p_max
        progress = (self._plan.s_robot - self._s) / step_len
        self._s = self._plan.s_robot
        d, _, _ = self.planner.reference.project(self._truth[1][:2])
        if self.reward == "progress":
            reward = float(progress - min(1.0, (d / CT_SCALE) ** 2))
        else:
            reward = plan_reward(pose, plan_n.planned[0])
            if self.reward == "plan_track":
                reward -= min(1.0, abs(d) / CT_SCALE)
            elif self.reward == "plan_near":
                reward = reward + 1.0 - min(1.0, abs(d) / CT_SCALE)  # the order of the sums as the ladder ran it
        reached = self._plan.remaining < self.planner_config.goal_tolerance and (
            self._plan.s_robot > self.planner.smoothed.length - 2 * self.planner_config.target_distance
        )
        reached_true = False
        if reached:  # the robot's end test (on odometry) ends the episode; the truth says whether it got there
            end = self.planner.smoothed.point_at(self.planner.smoothed.length)
            true_pose = np.asarray(self._truth[1], dtype=float)
            off = float(np.hypot(*(true_pose[:2] - end)))
            goal = self.planner_config.goal_tolerance
            reached_true, why = judged_on_truth(goal, off, true_pose, np.asarray(pose, dtype=float))
            failure = failure or why
        tilt = self.plant.tilt()
        if not failure and tilt > TIP_ANGLE:
            failure = f"the robot tipped over at step {n + 1} (tilt {tilt:.2f} rad)"
        terminated = bool(failure) or reached
        truncated = not terminated and self._n >= self._n_max
        if truncated:
            failure = f"did not reach the end of the path within {self._time_limit_s:.1f} s"
        self._ended = episode_end(self._n, terminated, truncated)
        info = self._info(n, pose_n, plan_n, R_d, meas, truth, self.plant.applied_torques, u, failure, warned)
        info.update(cross_track=d, reached_end=bool(reached_true))
        self._obs = self._observation()
        return self._obs, reward, terminated, truncated, info

    def _observation(self) -> np.ndarray:
        obs = self.observe(self._pose, self._plan.planned)
        if self.observation == "path":
            obs = np.concatenate([obs, path_features(self.planner.smoothed, self._plan.s_robot, self._pose)])
        return obs

    def render(self):
        return self._camera.frame() if self._camera is not None else None

    def close(self) -> None:
        if self._camera is not None:
            self._camera.close()
            self._camera = None


class PolicyPostureController:
    """A learned policy for `WMR-Path-v0` as a posture controller (``reset(pose)``, ``command(pose, planned)``),
    so it drives the same episodes and metrics as the PNC and the baselines. `policy(obs) -> action`."""

    name = "sac"

    def __init__(self, policy, *, dt: float, observation: str = "displacements", action: str = "command") -> None:
        if observation not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {OBSERVATIONS}, got {observation!r}")
        if action not in ACTIONS:
            raise ValueError(f"action must be one of {ACTIONS}, got {action!r}")
        self.policy = policy
        self.observation, self.action = observation, action
        self.observe = PathObservation(dt)
        self._smoothed = None

    def reset(self, pose) -> None:
        self.observe.reset(pose)
        self._smoothed = None

    def command(self, pose, planned: np.ndarray, context=None) -> tuple[float, float]:
        """(v_d, ω_d) of the policy. With the "path" observation the drive's `context`
        (`controllers.protocols.DriveContext`: its smoothed path and the robot's arc length on it) gives the path
        frame, as the environment's planner does."""
        obs = self.observe(pose, planned)
        if self.observation == "path":
            if context is None:
                raise ValueError("the 'path' observation needs the drive's context (the smoothed path)")
            if self._smoothed is None:
                self._smoothed = Polyline(context.smoothed)
            obs = np.concatenate([obs, path_features(self._smoothed, context.s_robot, pose)])
        a = np.clip(np.asarray(self.policy(obs), dtype=float), -1.0, 1.0)
        if self.action == "residual":
            a = np.clip(a + planned_command(obs), -1.0, 1.0)
        return float(a[0]) * V_SCALE, float(a[1]) * W_SCALE
