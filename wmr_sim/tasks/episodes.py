"""Closed loops: a velocity controller driving a plant through a command sequence (paper section 4).

- `run_velocity_episode`: one pass of a command pattern (eq. (27) or (28)) from rest;
- `supervised_drive`: the eq. (27) pattern for many cycles, the plant reset to rest at the origin at
  the start of each cycle, the controller's weights kept across cycles.

A velocity controller is anything with ``reset()`` and ``act(R, R_d) -> (τ_l, τ_r)``; a plant is
`wmr_sim.plant.mujoco_plant.Plant` or `wmr_sim.tasks.nominal_plant.NominalPlant`. The loop emits plain arrays.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from wmr_sim.controllers.protocols import DivergenceError, DriveContext
from wmr_sim.plant.config import TIP_ANGLE
from wmr_sim.plant.mujoco_plant import PlantWarning
from wmr_sim.tasks.metrics import rms_tracking


class PlantFault(RuntimeError):
    """The simulator raised a warning (instability) or the robot tipped over."""


class TrainingDiverged(RuntimeError):
    """Learning diverged; names the cycle, the step and the quantity."""

    def __init__(self, cycle: int, step: int, quantity: str, value) -> None:
        self.cycle, self.step, self.quantity, self.value = cycle, step, quantity, value
        super().__init__(f"training diverged in cycle {cycle}, step {step}: {quantity} = {value!r}")


class Detail:
    """Per-step extras for the Rerun recording: the plant's body poses and the VNC's learning signals.

    λ(n) and λ°(n) become known one step late (the learning step for n runs at n+1), so `learning(n)`,
    called right after `act` at step n, stores them at row n−1.
    """

    def __init__(self, plant, controller, n: int) -> None:
        self.plant, self.controller = plant, controller
        nb = len(plant.body_names)
        self.body_names = list(plant.body_names)
        self.body_pos = np.full((n, nb, 3), np.nan)
        self.body_quat = np.full((n, nb, 4), np.nan)
        self.has_vnc = hasattr(controller, "last_lam") and hasattr(controller, "action")
        self.U = np.full(n, np.nan)
        self.lam = np.full((n, 2), np.nan)
        self.lam_target = np.full((n, 2), np.nan)
        self.w_action = np.full(n, np.nan)
        self.w_critic = np.full(n, np.nan)
        self._updates = getattr(controller, "n_updates", 0)
        self._signals = controller.signals if callable(getattr(controller, "signals", None)) else None
        self.signals: dict[str, np.ndarray] = {}
        self._n = n

    def bodies(self, n: int) -> None:
        self.body_pos[n], self.body_quat[n] = self.plant.body_poses()

    def learning(self, n: int) -> None:
        c = self.controller
        if self._signals is not None:  # a loop's own signals (`controllers.protocols.VelocityLoop.signals`)
            for k, v in self._signals().items():
                if k not in self.signals:
                    self.signals[k] = np.full(self._n, np.nan)
                self.signals[k][n] = v
        if not self.has_vnc:
            return
        a, s = c.action, c.shadow_critic
        self.w_action[n] = math.sqrt(np.vdot(a.W1, a.W1) + np.vdot(a.W2, a.W2))
        self.w_critic[n] = math.sqrt(np.vdot(s.W1, s.W1) + np.vdot(s.W2, s.W2))
        if n > 0 and c.n_updates != self._updates:  # a learning step for n−1 just ran
            self.U[n - 1] = c.last_utility
            self.lam[n - 1] = c.last_lam
            self.lam_target[n - 1] = c.last_lam_target
        self._updates = c.n_updates

    def arrays(self) -> dict:
        out = {"body_names": np.array(self.body_names), "body_pos": self.body_pos, "body_quat": self.body_quat}
        if self.signals:
            out["signals"] = dict(self.signals)
        if self.has_vnc:
            out.update(
                U=self.U,
                lam=self.lam,
                lam_target=self.lam_target,
                weight_norm_action=self.w_action,
                weight_norm_shadow_critic=self.w_critic,
            )
        return out


@dataclass
class VelocityEpisode:
    """What one pass of a command pattern recorded; arrays have one row per control step n."""

    R_d: np.ndarray
    """(N, 2) commands (v_d, ω_d)."""
    R_meas: np.ndarray
    """(N, 2) what the controller measured at n (encoders by default)."""
    R_true: np.ndarray
    """(N, 2) ground-truth (v, ω) of P at n."""
    torque: np.ndarray
    """(N, 2) applied wheel torques (after saturation) during step n → n+1 [N m]."""
    pose: np.ndarray
    """(N, 3) ground-truth pose (x, y, θ) of P at n."""
    pose_odom: np.ndarray
    """(N, 3) odometry pose at n."""
    max_tilt: float
    """Largest chassis tilt over the episode [rad]."""
    detail: dict = field(default_factory=dict)
    """Per-step extras when recorded in detail (`Detail`): body poses, U, λ, λ°, weight norms."""
    torque_requested: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    """(N, 2) the torques the controller asked for at n, before the motors saturate [N m]."""

    @property
    def rms(self) -> tuple[float, float]:
        """RMS tracking error of v and ω against ground truth (docs/design.md §4)."""
        return rms_tracking(self.R_true, self.R_d)

    def arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        return {
            f"{prefix}R_d": self.R_d,
            f"{prefix}R_meas": self.R_meas,
            f"{prefix}R_true": self.R_true,
            f"{prefix}torque": self.torque,
            f"{prefix}torque_requested": self.torque_requested,
            f"{prefix}pose": self.pose,
            f"{prefix}pose_odom": self.pose_odom,
        }


def run_velocity_episode(
    plant,
    controller,
    commands: np.ndarray,
    *,
    feedback: str = "encoder",
    detail: bool = False,
    on_step: Callable[[int], None] | None = None,
) -> VelocityEpisode:
    """Drive `plant` with `controller` through `commands` (N, 2) from rest at the origin.

    `detail=True` also records, per step, the bodies' poses and the controller's learning signals (for
    the Rerun recording; `VelocityEpisode.detail`). `on_step(n)` is called after each plant step (a camera,
    `wmr_sim.io.camera.EpisodeCamera`). Raises DivergenceError (from the controller) or PlantFault (simulator
    warning, tipping over).
    """
    if feedback not in ("encoder", "truth"):
        raise ValueError(f"feedback must be 'encoder' or 'truth', got {feedback!r}")
    commands = np.asarray(commands, dtype=float)
    if commands.ndim != 2 or commands.shape[1] != 2 or not np.isfinite(commands).all():
        raise ValueError(f"commands must be a finite (N, 2) array of (v_d, ω_d), got shape {commands.shape}")
    n_steps = len(commands)
    plant.reset()
    controller.reset()
    measure = plant.encoder_velocity if feedback == "encoder" else plant.true_velocity
    preview = bool(getattr(controller, "wants_preview", False))
    R_meas = np.empty((n_steps, 2))
    R_true = np.empty((n_steps, 2))
    torque = np.empty((n_steps, 2))
    torque_req = np.empty((n_steps, 2))
    pose = np.empty((n_steps, 3))
    pose_odom = np.empty((n_steps, 3))
    max_tilt = 0.0
    rec = Detail(plant, controller, n_steps) if detail else None
    for n in range(n_steps):
        R = measure()
        R_meas[n] = R
        R_true[n] = plant.true_velocity()
        pose[n] = plant.true_pose()
        pose_odom[n] = plant.odometry_pose()
        if rec is not None:
            rec.bodies(n)
        if preview:  # a loop that uses the commands known ahead (`controllers.model_based.MPCVelocityLoop`)
            controller.set_preview(commands[n + 1 :])
        u = controller.act(R, commands[n])
        if rec is not None:
            rec.learning(n)
        try:
            plant.step(u)
        except PlantWarning as exc:
            raise PlantFault(str(exc)) from None
        torque[n] = plant.applied_torques
        torque_req[n] = u
        if on_step is not None:
            on_step(n)
        tilt = plant.tilt()
        if tilt > max_tilt:
            max_tilt = tilt
            if tilt > TIP_ANGLE:
                raise PlantFault(f"the robot tipped over at step {n + 1} (tilt {tilt:.2f} rad)")
    warnings = plant.warnings()
    if warnings:
        raise PlantFault(f"MuJoCo warnings during the episode: {warnings}")
    return VelocityEpisode(
        commands,
        R_meas,
        R_true,
        torque,
        pose,
        pose_odom,
        max_tilt,
        rec.arrays() if rec is not None else {},
        torque_requested=torque_req,
    )


CycleCallback = Callable[[int, VelocityEpisode], None]


def supervised_drive(
    plant,
    vnc,
    commands: np.ndarray,
    *,
    cycles: int,
    start_cycle: int = 1,
    feedback: str = "encoder",
    on_cycle: CycleCallback | None = None,
    detail_cycles: frozenset[int] = frozenset(),
) -> tuple[list[float], list[float]]:
    """The paper's supervised drive: `cycles` passes of `commands` (eq. (27)), weights kept across cycles.

    Returns the per-cycle RMS errors (v, ω) from ground truth. `on_cycle(cycle, episode)` is called after
    each cycle (progress, checkpoints). Cycles are numbered from `start_cycle`; those in `detail_cycles`
    are recorded in detail (for Rerun).
    """
    rms_v: list[float] = []
    rms_w: list[float] = []
    for cycle in range(start_cycle, start_cycle + cycles):
        try:
            ep = run_velocity_episode(plant, vnc, commands, feedback=feedback, detail=cycle in detail_cycles)
            vnc.check_weights()
        except DivergenceError as exc:
            raise TrainingDiverged(cycle, plant.n_steps + 1, exc.quantity, exc.value) from None
        except PlantFault as exc:
            raise TrainingDiverged(cycle, plant.n_steps, "plant", str(exc)) from None
        ev, ew = ep.rms
        rms_v.append(ev)
        rms_w.append(ew)
        if on_cycle is not None:
            on_cycle(cycle, ep)
    return rms_v, rms_w


@dataclass
class DriveEpisode:
    """An autonomous drive (planner → posture controller → VNC → plant); one row per control step."""

    pose: np.ndarray
    """(N, 3) ground-truth pose of P."""
    pose_odom: np.ndarray
    """(N, 3) odometry pose (what the planner and posture controller saw)."""
    R_d: np.ndarray
    """(N, 2) the posture controller's commands (v_d, ω_d)."""
    R_true: np.ndarray
    """(N, 2) ground-truth (v, ω)."""
    torque: np.ndarray
    """(N, 2) applied wheel torques."""
    planned: np.ndarray
    """(N, 2, 3) planned poses for n+1 and n+2 (eq. (26))."""
    target: np.ndarray
    """(N, 2) the planner's target point."""
    R_d_shadow: np.ndarray
    """(N, 2) a shadow posture controller's commands for the same inputs (NaN without one)."""
    reached_end: bool
    completion_s: float
    """Time to reach the end [s] (NaN if it did not)."""
    failure: str
    """Why the drive failed ('' when it reached the end)."""
    detail: dict = field(default_factory=dict)
    """Per-step extras when recorded in detail (`Detail`)."""
    torque_requested: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    """(N, 2) the torques the velocity loop asked for, before the motors saturate [N m]."""


def run_drive_episode(
    plant,
    vnc,
    posture,
    planner,
    *,
    start: tuple[float, float, float],
    time_limit_s: float,
    feedback: str = "encoder",
    shadow=None,
    detail: bool = False,
    on_step: Callable[[int], None] | None = None,
) -> DriveEpisode:
    """Drive from `start` along the planner's path until its end (within the planner's goal tolerance),
    the time limit, or a fault (tipping over, a simulator warning, divergence): those end the episode
    with `failure` set instead of raising, so a study can record them.

    `shadow`, another posture controller, sees the same poses and plans at every step; its commands are
    recorded (`R_d_shadow`) but not used (the paper's Fig. 10 compares PNC with the fuzzy controller).
    """
    plant.reset(start)
    vnc.reset()
    posture.reset(start)
    planner.reset()
    if shadow is not None:
        shadow.reset(start)
    measure = plant.encoder_velocity if feedback == "encoder" else plant.true_velocity
    preview = bool(getattr(vnc, "wants_preview", False))
    dt = plant.dt
    n_max = int(round(time_limit_s / dt))
    rows: dict[str, list] = {
        k: []
        for k in ("pose", "pose_odom", "R_d", "R_true", "torque", "torque_requested", "planned", "target", "R_d_shadow")
    }
    reached, failure = False, ""
    goal = planner.config.goal_tolerance
    rec = Detail(plant, vnc, n_max) if detail else None
    ctx = DriveContext(
        planner.reference.points, planner.smoothed.points, dt=dt, v_ref=planner.config.v_ref, time_limit_s=time_limit_s
    )
    for n in range(n_max):
        pose = plant.odometry_pose()
        plan = planner.plan(pose)
        true_pose = plant.true_pose()
        if plan.remaining < goal and plan.s_robot > planner.smoothed.length - 2 * planner.config.target_distance:
            reached = True
            break
        ctx.update(n, plan)
        Rd = posture.command(pose, plan.planned, ctx)
        rows["R_d_shadow"].append(shadow.command(pose, plan.planned, ctx) if shadow is not None else (np.nan, np.nan))
        rows["pose"].append(true_pose)
        rows["pose_odom"].append(pose)
        rows["R_d"].append(Rd)
        rows["R_true"].append(plant.true_velocity())
        rows["planned"].append(plan.planned)
        rows["target"].append(plan.target)
        if rec is not None:
            rec.bodies(n)
        if preview:  # R_d(n+1) for a VNC with preview: the PNC's dummy output; other posture controllers: none
            nxt = getattr(posture, "next_command", None)
            vnc.set_preview(np.array([nxt]) if nxt is not None else np.zeros((0, 2)))
        try:
            u = vnc.act(measure(), Rd)
        except DivergenceError as exc:
            failure = f"VNC diverged at step {n + 1}: {exc}"
            break
        if rec is not None:
            rec.learning(n)
        try:
            plant.step(u)
        except PlantWarning as exc:
            failure = str(exc)
            break
        rows["torque"].append(plant.applied_torques)
        rows["torque_requested"].append(u)
        if on_step is not None:
            on_step(n)
        if plant.tilt() > TIP_ANGLE:
            failure = f"the robot tipped over at step {n + 1} (tilt {plant.tilt():.2f} rad)"
            break
    else:
        failure = f"did not reach the end of the path within {time_limit_s:.1f} s"
    k = len(rows["torque"])
    arr = {key: np.array(val[:k]) for key, val in rows.items()}
    if k == 0:
        arr = {
            "pose": np.zeros((0, 3)),
            "pose_odom": np.zeros((0, 3)),
            "R_d": np.zeros((0, 2)),
            "R_true": np.zeros((0, 2)),
            "torque": np.zeros((0, 2)),
            "torque_requested": np.zeros((0, 2)),
            "planned": np.zeros((0, 2, 3)),
            "target": np.zeros((0, 2)),
            "R_d_shadow": np.zeros((0, 2)),
        }
    extras = _trim(rec.arrays(), k) if rec is not None else {}
    return DriveEpisode(
        **arr, reached_end=reached, completion_s=k * dt if reached else float("nan"), failure=failure, detail=extras
    )


def _trim(detail: dict, k: int) -> dict:
    """The per-step extras of the first `k` steps (a drive's are sized for its time limit)."""
    out = {}
    for key, v in detail.items():
        if isinstance(v, dict):
            out[key] = _trim(v, k)
        elif key == "body_names":
            out[key] = v
        else:
            out[key] = v[:k]
    return out
