"""Closed loops: a velocity controller driving a plant through a command sequence (paper section 4).

- `run_velocity_episode`: one pass of a command pattern (eq. (27) or (28)) from rest;
- `supervised_drive`: the eq. (27) pattern for many cycles, the plant reset to rest at the origin at
  the start of each cycle, the controller's weights kept across cycles.

A velocity controller is anything with ``reset()`` and ``act(R, R_d) -> (τ_l, τ_r)``; a plant is
`wmr_sim.plant.mujoco_plant.Plant` or `wmr_sim.tasks.nominal_plant.NominalPlant`. The loop emits plain arrays.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wmr_sim.controllers.protocols import DivergenceError, DriveContext
from wmr_sim.plant.config import TIP_ANGLE
from wmr_sim.plant.mujoco_plant import PlantWarning
from wmr_sim.tasks.metrics import TRUE_END_TOLERANCE, rms_tracking


class EpisodeFailed(RuntimeError):
    """An episode that could not go on: the row it would have given fails with this message (a study records it
    and runs the rest). The subclasses say why."""


class PlantFault(EpisodeFailed):
    """The simulator raised a warning (instability) or the robot tipped over."""


class EpisodeTimedOut(EpisodeFailed):
    """The episode ran past its wall-clock limit (`[limits] episode_s`): a controller that sleeps or loops for
    ever fails its own row instead of blocking the command."""


class ControllerOutputError(EpisodeFailed):
    """A controller returned something other than what its protocol asks for (two finite numbers)."""


class TrainingDiverged(RuntimeError):
    """Learning diverged; names the cycle, the step and the quantity."""

    def __init__(self, cycle: int, step: int, quantity: str, value) -> None:
        self.cycle, self.step, self.quantity, self.value = cycle, step, quantity, value
        super().__init__(f"training diverged in cycle {cycle}, step {step}: {quantity} = {value!r}")


def read_only(a) -> np.ndarray:
    """A read-only copy of `a` as floats: what a controller is handed, so that it cannot write into the testbed's
    own arrays (a loop that overwrote the R_d it was given would score its own error as zero)."""
    out = np.array(a, dtype=float)
    out.flags.writeable = False
    return out


def checked_pair(out, who: str, what: str, n: int) -> tuple[float, float]:
    """A controller's output at step `n` as two finite floats, or ControllerOutputError naming `who` and what it
    returned (None, a string, a short tuple, NaN, inf...). `what` names the pair, e.g. "torques (τ_l, τ_r)"."""
    try:
        if isinstance(out, str | bytes):
            raise TypeError
        a, b = out
        a, b = float(a), float(b)
    except (TypeError, ValueError):
        raise ControllerOutputError(
            f"{who} returned {_short(out)} at step {n + 1}; it must return two finite {what}"
        ) from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ControllerOutputError(f"{who} returned {_short(out)} at step {n + 1}; it must return two finite {what}")
    return a, b


def _short(x) -> str:
    r = repr(x)
    return r if len(r) <= 80 else r[:77] + "..."


class WallClock:
    """The wall-clock limit of one episode (`[limits] episode_s`): `check()` after each step raises EpisodeTimedOut
    once the time is up, and in the main thread an alarm (SIGALRM) raises it inside a call that never returns (a
    controller that sleeps), again every second; a controller that catches every one of `GRACE_RINGS` more ends the
    process (exit 124, said on stderr), the one thing that still stops it. None or 0: no limit."""

    GRACE_RINGS = 10
    """Rings (one a second, past the deadline) a controller may swallow before the process is stopped."""

    def __init__(self, seconds: float | None, what: str = "the episode") -> None:
        self.seconds = seconds if seconds and math.isfinite(seconds) and seconds > 0 else None
        self.what = what
        self.deadline = math.inf if self.seconds is None else time.monotonic() + self.seconds

    def message(self) -> str:
        return f"timed out: {self.what} ran past its wall-clock limit of {self.seconds:g} s (limits.episode_s)"

    def check(self) -> None:
        if time.monotonic() > self.deadline:
            raise EpisodeTimedOut(self.message())

    @contextlib.contextmanager
    def alarm(self) -> Iterator[WallClock]:
        """Within the block, an alarm at the deadline (main thread, no alarm already set); elsewhere only `check`."""
        use = (
            self.seconds is not None
            and hasattr(signal, "setitimer")
            and threading.current_thread() is threading.main_thread()
            and signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)
        )
        if not use:
            yield self
            return

        rings = [0]

        def ring(signum, frame):  # again every second past the deadline: a controller may swallow one
            rings[0] += 1
            if rings[0] > self.GRACE_RINGS:  # it swallows every one: nothing but the process's end stops it
                sys.stderr.write(
                    f"wmr: {self.message()}, and the controller caught every timeout for {self.GRACE_RINGS} s more: "
                    "the process is stopped (exit 124)\n"
                )
                sys.stderr.flush()
                os._exit(124)
            raise EpisodeTimedOut(self.message())

        old = signal.signal(signal.SIGALRM, ring)
        signal.setitimer(signal.ITIMER_REAL, self.seconds, 1.0)
        try:
            yield self
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, old)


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
    wall_limit_s: float | None = None,
) -> VelocityEpisode:
    """Drive `plant` with `controller` through `commands` (N, 2) from rest at the origin.

    `detail=True` also records, per step, the bodies' poses and the controller's learning signals (for
    the Rerun recording; `VelocityEpisode.detail`). `on_step(n)` is called after each plant step (a camera,
    `wmr_sim.io.camera.EpisodeCamera`). Raises DivergenceError (from the controller), PlantFault (simulator
    warning, tipping over), ControllerOutputError (the controller returned no two finite torques) or
    EpisodeTimedOut (past `wall_limit_s` seconds of wall-clock time, `WallClock`). The controller is handed
    read-only copies: the episode's `commands` are the testbed's own.
    """
    if feedback not in ("encoder", "truth"):
        raise ValueError(f"feedback must be 'encoder' or 'truth', got {feedback!r}")
    commands = read_only(commands)
    if commands.ndim != 2 or commands.shape[1] != 2 or not np.isfinite(commands).all():
        raise ValueError(f"commands must be a finite (N, 2) array of (v_d, ω_d), got shape {commands.shape}")
    clock = WallClock(wall_limit_s, "the velocity episode")
    with clock.alarm():
        return _velocity_steps(plant, controller, commands, feedback, detail, on_step, clock)


def _velocity_steps(plant, controller, commands, feedback, detail, on_step, clock: WallClock) -> VelocityEpisode:
    """The steps of `run_velocity_episode`."""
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
        u = checked_pair(controller.act(R, commands[n]), "the velocity loop", "torques (τ_l, τ_r) [N m]", n)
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
        clock.check()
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
    """Whether the TRUE position of P reached the end of the path: the robot's own end test (on odometry) stopped
    the drive with the true position within `TRUE_END_TOLERANCE` goal tolerances of the path's end (docs/design.md
    §4)."""
    completion_s: float
    """Time to reach the end [s] (NaN if it did not)."""
    failure: str
    """Why the drive failed ('' when it reached the end)."""
    detail: dict = field(default_factory=dict)
    """Per-step extras when recorded in detail (`Detail`)."""
    torque_requested: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    """(N, 2) the torques the velocity loop asked for, before the motors saturate [N m]."""
    R_meas: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    """(N, 2) the (v, ω) the velocity loop was handed at n (encoders by default; `feedback`)."""
    end_pose: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    """(3,) ground-truth pose of P where the drive ended (after its last step; the rows stop one step before)."""
    end_pose_odom: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    """(3,) odometry pose where the drive ended."""
    end_error_m: float = float("nan")
    """Distance of the true position of P from the path's end where the drive ended [m] (what `reached_end` judged)."""
    odometry_reached_end: bool = False
    """Whether the robot's own end test (the planner's, on odometry) stopped the drive: what the robot believed.
    `reached_end` is the truth; the two differ when odometry drifted off by more than the goal tolerance."""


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
    wall_limit_s: float | None = None,
) -> DriveEpisode:
    """Drive from `start` along the planner's path until its end (within the planner's goal tolerance),
    the time limit, or a fault (tipping over, a simulator warning, divergence, a controller's output that is not
    two finite numbers, `wall_limit_s` seconds of wall-clock time): those end the episode with `failure` set
    instead of raising, so a study can record them. The controllers are handed read-only copies of the poses and
    plans; what the episode records is the testbed's own.

    `shadow`, another posture controller, sees the same poses and plans at every step; its commands are
    recorded (`R_d_shadow`) but not used (the paper's Fig. 10 compares PNC with the fuzzy controller).

    The controllers see what the robot measures (odometry, encoders), so the drive stops where the robot's own end
    test, the planner's on the odometry pose, says the path ends (`odometry_reached_end`); whether it got there is
    judged on the truth: `reached_end` only if the true position of P is then within `TRUE_END_TOLERANCE` goal
    tolerances of the path's end, else `failure` says how far off it was (docs/design.md §4).
    """
    plant.reset(start)
    vnc.reset()
    posture.reset(start)
    planner.reset()
    if shadow is not None:
        shadow.reset(start)
    dt = plant.dt
    n_max = int(round(time_limit_s / dt))
    rows: dict[str, list] = {k: [] for k in DRIVE_ROWS}
    rec = Detail(plant, vnc, n_max) if detail else None
    ctx = DriveContext(
        planner.reference.points, planner.smoothed.points, dt=dt, v_ref=planner.config.v_ref, time_limit_s=time_limit_s
    )
    loop = _DriveLoop(plant, vnc, posture, planner, shadow, feedback, rows, rec, on_step)
    clock = WallClock(wall_limit_s, "the drive")
    try:
        with clock.alarm():
            stopped, failure = loop.run(ctx, n_max, clock)
    except EpisodeFailed as exc:  # a controller's output, or the wall clock within a call that never returned
        stopped, failure = False, str(exc)
    end_pose, end_odom = np.array(plant.true_pose(), dtype=float), np.array(plant.odometry_pose(), dtype=float)
    end = planner.smoothed.point_at(planner.smoothed.length)
    end_error = math.hypot(end_pose[0] - end[0], end_pose[1] - end[1])
    reached = False
    if stopped:  # the robot's end test, on odometry: did the truth get there too?
        reached, failure = judged_on_truth(planner.config.goal_tolerance, end_error, end_pose, end_odom)
    if not stopped and not failure:
        failure = f"did not reach the end of the path within {time_limit_s:.1f} s"
    k = len(rows["torque"])
    arr = {key: np.array(val[:k]) if k else np.zeros((0, *DRIVE_ROWS[key])) for key, val in rows.items()}
    extras = _trim(rec.arrays(), k) if rec is not None else {}
    return DriveEpisode(
        **arr,
        reached_end=reached,
        completion_s=k * dt if reached else float("nan"),
        failure=failure,
        detail=extras,
        end_pose=end_pose,
        end_pose_odom=end_odom,
        end_error_m=end_error,
        odometry_reached_end=stopped,
    )


def judged_on_truth(goal: float, off: float, end_pose: np.ndarray, end_odom: np.ndarray) -> tuple[bool, str]:
    """(reached the end, why not) of a drive the robot's end test stopped `off` metres from the path's end: the true
    position of P within `TRUE_END_TOLERANCE` goal tolerances `goal` of the end (docs/design.md §4)."""
    if off < TRUE_END_TOLERANCE * goal:
        return True, ""
    drift = math.hypot(end_pose[0] - end_odom[0], end_pose[1] - end_odom[1])
    return False, (
        f"stopped where its odometry put the end of the path, but the true position was {off:.3f} m from it "
        f"(more than {TRUE_END_TOLERANCE:g} × the goal tolerance of {goal:g} m; odometry off the truth by "
        f"{drift:.3f} m)"
    )


DRIVE_ROWS = {
    "pose": (3,),
    "pose_odom": (3,),
    "R_d": (2,),
    "R_true": (2,),
    "R_meas": (2,),
    "torque": (2,),
    "torque_requested": (2,),
    "planned": (2, 3),
    "target": (2,),
    "R_d_shadow": (2,),
}
"""The per-step rows of a drive (`DriveEpisode`) and the shape of each."""


@dataclass
class _DriveLoop:
    """The steps of `run_drive_episode`: planner → posture controller → velocity loop → plant, into `rows`."""

    plant: Any
    vnc: Any
    posture: Any
    planner: Any
    shadow: Any
    feedback: str
    rows: dict
    rec: Detail | None
    on_step: Callable[[int], None] | None

    def run(self, ctx: DriveContext, n_max: int, clock: WallClock) -> tuple[bool, str]:
        """(the robot's end test stopped it, why it failed or ''). The end test is the planner's on the odometry
        pose, what the robot knows; `run_drive_episode` then judges the truth."""
        plant, vnc, planner, rows, rec = self.plant, self.vnc, self.planner, self.rows, self.rec
        measure = plant.encoder_velocity if self.feedback == "encoder" else plant.true_velocity
        preview = bool(getattr(vnc, "wants_preview", False))
        goal = planner.config.goal_tolerance
        for n in range(n_max):
            pose = read_only(plant.odometry_pose())
            plan = planner.plan(pose)
            true_pose = plant.true_pose()  # recorded and judged, never shown to a controller
            if plan.remaining < goal and plan.s_robot > planner.smoothed.length - 2 * planner.config.target_distance:
                return True, ""
            ctx.update(n, plan)
            planned = read_only(plan.planned)
            Rd = checked_pair(self.posture.command(pose, planned, ctx), "the posture controller", "(v_d, ω_d)", n)
            shadow = self.shadow.command(pose, planned, ctx) if self.shadow is not None else (np.nan, np.nan)
            rows["R_d_shadow"].append(shadow)
            rows["pose"].append(true_pose)
            rows["pose_odom"].append(pose)
            rows["R_d"].append(Rd)
            rows["R_true"].append(plant.true_velocity())
            rows["planned"].append(planned)
            rows["target"].append(plan.target)
            if rec is not None:
                rec.bodies(n)
            if preview:  # R_d(n+1) for a VNC with preview: the PNC's dummy output; other posture controllers: none
                nxt = getattr(self.posture, "next_command", None)
                vnc.set_preview(np.array([nxt]) if nxt is not None else np.zeros((0, 2)))
            R = measure()
            rows["R_meas"].append(R)
            try:
                u = checked_pair(vnc.act(R, read_only(Rd)), "the velocity loop", "torques (τ_l, τ_r)", n)
            except DivergenceError as exc:
                return False, f"VNC diverged at step {n + 1}: {exc}"
            if rec is not None:
                rec.learning(n)
            try:
                plant.step(u)
            except PlantWarning as exc:
                return False, str(exc)
            rows["torque"].append(plant.applied_torques)
            rows["torque_requested"].append(u)
            if self.on_step is not None:
                self.on_step(n)
            if plant.tilt() > TIP_ANGLE:
                return False, f"the robot tipped over at step {n + 1} (tilt {plant.tilt():.2f} rad)"
            clock.check()
        return False, ""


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
