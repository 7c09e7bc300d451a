"""What a controller must do to run in the testbed: a velocity loop and a posture controller, as
`typing.Protocol`s a controller author can read (and `isinstance` can check: they are runtime-checkable).

Every built-in satisfies them (tests/test_registry.py checks each); a controller written outside this repo
needs nothing from it — a class with these methods is enough. How to hand one to every command, table and
sweep: `wmr_sim.registry` (docs/guide.md, "Bring your own controller").

Units and frames used throughout:

- velocities R = (v, ω) [m/s, rad/s] of the midpoint P between the rear wheels, v forward, ω counter-clockwise;
- wheel torques (τ_l, τ_r) [N m] on the left and right rear wheels, positive drives forward;
- poses (x, y, θ) [m, m, rad] of P in the world frame, θ from the x axis, counter-clockwise, unwrapped
  (it keeps counting past ±π);
- one control step is the sampling period Δ = ``settings.plant.dt`` (0.02 s by default); ``act`` and
  ``command`` are called once per step, in that order (posture, then velocity loop).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray


class DivergenceError(RuntimeError):
    """Learning produced a non-finite or exploding quantity; `quantity` names it (the adaptive critics raise it; an
    episode stops on it and reports a failure). Here, beside the protocols, so that the episode loops need not
    import any controller to catch it; `wmr_sim.controllers.vnc.DivergenceError` is this class."""

    def __init__(self, quantity: str, value: object) -> None:
        self.quantity = quantity
        self.value = value
        super().__init__(f"VNC learning diverged: {quantity} = {value!r}")


@runtime_checkable
class VelocityLoop(Protocol):
    """Measurements and commands in, wheel torques out — the paper's VNC, PI, LQR, MPC, an RL policy, yours.

    Required:

    - ``reset()``: the start of an episode, the robot at rest (v = ω = 0). Learned state (weights) is kept;
      per-episode state (integrators, the previous step's values) starts again.
    - ``act(R, R_d) -> (τ_l, τ_r)``: one control step n. ``R`` = (v, ω) as measured at n — the wheel encoders
      by default (``train.feedback = "encoder"``: the mean wheel speed over the last step, a one-step-lag
      measurement), the simulator's truth with ``--feedback truth``. ``R_d`` = (v_d, ω_d), the command for n.
      Returns the torques held during n → n + 1.

    Saturation: return what you want; the plant clips each torque to ±``settings.plant.torque_limit`` (40 N m)
    and applies that. Episodes record both (``torque_requested`` and ``torque``); the constraint metrics
    (``torque_saturated_frac`` ...) count the applied torques at the limit and the wheel speed and lateral
    acceleration limits of ``[constraints]``. A loop that must know the limit gets it from its factory's
    context (`wmr_sim.registry.ControllerContext.torque_limit`).

    Exceptions: an exception raised by ``act`` (or by the factory) ends that episode; in ``wmr compare`` and
    ``wmr sweep`` its row or cell is marked failed with the message (the traceback goes to the run's
    ``errors.log``) and the rest goes on; the command's exit status is then 1. Raise
    `wmr_sim.controllers.vnc.DivergenceError` for a learning divergence to have it reported as such.

    Optional (looked up with ``getattr``; leave them out if you do not need them):

    - ``wants_preview: bool`` and ``set_preview(future)``: called before ``act`` with the commands known
      ahead, an (M, 2) array of R_d(n+1), R_d(n+2), … (the rest of the pattern in a velocity test; in a drive
      one row, the PNC's dummy output, or none);
    - ``signals() -> dict[str, float]``: called after each ``act``; each value is logged to the Rerun
      recording under ``<episode>/signals/loop/<name>`` (plots beside v, ω and the torques);
    - ``learning: bool``: whether it adapts online (reported, not enforced);
    - ``version``: on the factory — a string that changes when the controller does, so a sweep reruns its
      cells (`wmr_sim.registry.identity`).
    """

    def reset(self) -> None: ...

    def act(self, R: ArrayLike, R_d: ArrayLike) -> tuple[float, float]: ...


class PlanView(Protocol):
    """What `DriveContext.update` reads of the planner's output (`wmr_sim.controllers.planner.Plan`)."""

    target: NDArray[np.float64]
    s_robot: float
    remaining: float


class DriveContext:
    """What the drive loop knows at step n besides the pose and the planned poses: the third argument of
    `PostureController.command`. One object per drive, updated in place every step (copy what you keep).

    ``path``: the reference path, (N, 2) waypoints [m]; ``smoothed``: its arc-line smoothing, (M, 2) points
    (equal to ``path`` with γ = 0); ``target``: the planner's target point (2,) on the visible smoothed path,
    ``planner.target_distance`` ahead of the robot's projection; ``s_robot``: the arc length of that projection
    on the smoothed path [m]; ``remaining``: the straight distance to the path's end [m]; ``step``: n; ``t``:
    n Δ [s]; ``dt``: Δ [s]; ``v_ref``: the planner's reference speed [m/s]; ``time_limit_s``: when the drive
    is stopped as failed (``drive.time_limit_factor`` × the smoothed length / v_ref).
    """

    __slots__ = ("path", "smoothed", "target", "s_robot", "remaining", "step", "t", "dt", "v_ref", "time_limit_s")

    def __init__(self, path: ArrayLike, smoothed: ArrayLike, *, dt: float, v_ref: float, time_limit_s: float) -> None:
        self.path, self.smoothed = np.asarray(path, float), np.asarray(smoothed, float)
        self.dt, self.v_ref, self.time_limit_s = float(dt), float(v_ref), float(time_limit_s)
        self.target: NDArray[np.float64] = np.full(2, np.nan)
        self.s_robot = self.remaining = 0.0
        self.step, self.t = 0, 0.0

    def update(self, step: int, plan: PlanView) -> None:
        """The planner's output at `step` (a `wmr_sim.controllers.planner.Plan`)."""
        self.step, self.t = step, step * self.dt
        self.target, self.s_robot, self.remaining = plan.target, plan.s_robot, plan.remaining


@runtime_checkable
class PostureController(Protocol):
    """Pose and plan in, velocity commands out — the paper's PNC, fuzzy, pure pursuit, Kanayama, yours.

    - ``reset(pose)``: the start of a drive at ``pose`` (x, y, θ), at rest.
    - ``command(pose, planned, context) -> (v_d, ω_d)``: one step n. ``pose`` is the **odometry** pose (the
      integrated wheel encoders: what the robot knows; it drifts from the truth with slip), not the
      simulator's truth. ``planned`` is a (2, 3) array, the feasible planned poses for n+1 and n+2 (eq. (26):
      at most d_max and φ_max from the last one). ``context`` is a `DriveContext` (the path, its smoothing,
      the target point, time). Returns the command the velocity loop tracks during n.

    The drive ends when the robot is within ``planner.goal_tolerance`` of the path's end, at the time limit
    (``DriveContext.time_limit_s``; failed), or at a fault. Commands are not clipped; d_max and φ_max bound
    the plan, not your output. Exceptions: as for `VelocityLoop` (the drive's row or cell fails, the rest
    goes on).

    Optional: ``next_command`` (R_d(n+1), given to a velocity loop with ``wants_preview``).
    """

    def reset(self, pose: ArrayLike) -> None: ...

    def command(self, pose: ArrayLike, planned: NDArray[np.float64], context: DriveContext) -> tuple[float, float]: ...
