"""Closed loops: a velocity controller driving a plant through a command sequence (paper section 4).

- `run_velocity_episode`: one pass of a command pattern (eq. (27) or (28)) from rest;
- `supervised_drive`: the eq. (27) pattern for many cycles, the plant reset to rest at the origin at
  the start of each cycle, the controller's weights kept across cycles.

A velocity controller is anything with ``reset()`` and ``act(R, R_d) -> (τ_l, τ_r)``; a plant is
`wmr_sim.plant.Plant` or `wmr_sim.nominal_plant.NominalPlant`. The loop emits plain arrays.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from controllers.vnc import DivergenceError
from wmr_sim.metrics import rms_tracking


class PlantFault(RuntimeError):
    """The simulator raised a warning (instability) or the robot tipped over."""


class TrainingDiverged(RuntimeError):
    """Learning diverged; names the cycle, the step and the quantity."""

    def __init__(self, cycle: int, step: int, quantity: str, value) -> None:
        self.cycle, self.step, self.quantity, self.value = cycle, step, quantity, value
        super().__init__(f"training diverged in cycle {cycle}, step {step}: {quantity} = {value!r}")


TIP_ANGLE = 0.5
"""A chassis tilted more than this [rad] from the floor normal has tipped over."""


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

    @property
    def rms(self) -> tuple[float, float]:
        """RMS tracking error of v and ω against ground truth (DESIGN.md section 4)."""
        return rms_tracking(self.R_true, self.R_d)

    @property
    def utility(self) -> np.ndarray:
        """U(n) of eq. (12) from ground truth."""
        e = self.R_true - self.R_d
        return 0.25 * (e[:, 0] ** 2 + e[:, 1] ** 2)

    def arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        return {
            f"{prefix}R_d": self.R_d,
            f"{prefix}R_meas": self.R_meas,
            f"{prefix}R_true": self.R_true,
            f"{prefix}torque": self.torque,
            f"{prefix}pose": self.pose,
            f"{prefix}pose_odom": self.pose_odom,
        }


def run_velocity_episode(plant, controller, commands: np.ndarray, *, feedback: str = "encoder") -> VelocityEpisode:
    """Drive `plant` with `controller` through `commands` (N, 2) from rest at the origin.

    Raises DivergenceError (from the controller) or PlantFault (simulator warning, tipping over).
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
    R_meas = np.empty((n_steps, 2))
    R_true = np.empty((n_steps, 2))
    torque = np.empty((n_steps, 2))
    pose = np.empty((n_steps, 3))
    pose_odom = np.empty((n_steps, 3))
    max_tilt = 0.0
    for n in range(n_steps):
        R = measure()
        R_meas[n] = R
        R_true[n] = plant.true_velocity()
        pose[n] = plant.true_pose()
        pose_odom[n] = plant.odometry_pose()
        u = controller.act(R, commands[n])
        plant.step(u)
        torque[n] = plant.applied_torques
        tilt = plant.tilt()
        if tilt > max_tilt:
            max_tilt = tilt
            if tilt > TIP_ANGLE:
                raise PlantFault(f"the robot tipped over at step {n + 1} (tilt {tilt:.2f} rad)")
    warnings = plant.warnings()
    if warnings:
        raise PlantFault(f"MuJoCo warnings during the episode: {warnings}")
    return VelocityEpisode(commands, R_meas, R_true, torque, pose, pose_odom, max_tilt)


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
) -> tuple[list[float], list[float]]:
    """The paper's supervised drive: `cycles` passes of `commands` (eq. (27)), weights kept across cycles.

    Returns the per-cycle RMS errors (v, ω) from ground truth. `on_cycle(cycle, episode)` is called after
    each cycle (progress, checkpoints). Cycles are numbered from `start_cycle`.
    """
    rms_v: list[float] = []
    rms_w: list[float] = []
    for cycle in range(start_cycle, start_cycle + cycles):
        try:
            ep = run_velocity_episode(plant, vnc, commands, feedback=feedback)
            vnc.check_weights()
        except DivergenceError as exc:
            raise TrainingDiverged(cycle, plant.n_steps + 1, exc.quantity, exc.value) from None
        ev, ew = ep.rms
        rms_v.append(ev)
        rms_w.append(ew)
        if on_cycle is not None:
            on_cycle(cycle, ep)
    return rms_v, rms_w
