"""A plant that *is* the simplified Lagrange model: eq. (7) integrated in continuous time (`--plant nominal`).

The paper allows training against the model itself; it is fast and free of friction, contact and
caster effects, so it isolates the learning algorithm from sim-to-model mismatch. It integrates

    v̇ = cv ω² + bu (τ_l + τ_r),    ω̇ = −cw ω v + bw (τ_r − τ_l),    (eq. (7), `eq7_rates`)
    ẋ = v cos θ,  ẏ = v sin θ,  θ̇ = ω

with the constants of `RobotParams.eq7_coefficients`, by classical Runge-Kutta (RK4, `rk4_step`) over
`substeps` sub-intervals of Δ, the torques held constant (a zero-order hold, as a motor driver does). It
offers the same reading interface as `wmr_sim.plant.mujoco_plant.Plant`.

Eq. (7) itself is the controllers' `controllers.nominal.model_rates` (one copy of the formula: this plant is
the model the VNC assumes, integrated in continuous time instead of linearised and discretised); `rk4_step`
is the one copy of the integration: plain Python here, compiled by numba into `wmr_sim.tasks.batched`'s loop over
N robots, and `rk4_step_arrays` (the same source with numpy's cos and sin) steps N robots as arrays.
"""

from __future__ import annotations

import math

import numpy as np
from numba.extending import register_jitable

from wmr_sim.controllers.nominal import model_rates as eq7_rates
from wmr_sim.params import TABLE1, RobotParams


def _rk4_with(cos, sin):
    """`rk4_step` written once for any cos and sin: math's for floats (and numba), numpy's for arrays."""

    def rk4_step(v, w, x, y, th, tl, tr, h, cv, cw, bu, bw):
        """One classical RK4 step of length h of eq. (7) and the pose (ẋ, ẏ, θ̇) = (v cos θ, v sin θ, ω).

        The torques (τ_l, τ_r) are held over the step. Returns the new (v, ω, x, y, θ).
        """
        hh = 0.5 * h
        dv1, dw1 = eq7_rates(v, w, tl, tr, cv, cw, bu, bw)
        dx1, dy1 = v * cos(th), v * sin(th)
        v2, w2, th2 = v + hh * dv1, w + hh * dw1, th + hh * w
        dv2, dw2 = eq7_rates(v2, w2, tl, tr, cv, cw, bu, bw)
        dx2, dy2 = v2 * cos(th2), v2 * sin(th2)
        v3, w3, th3 = v + hh * dv2, w + hh * dw2, th + hh * w2
        dv3, dw3 = eq7_rates(v3, w3, tl, tr, cv, cw, bu, bw)
        dx3, dy3 = v3 * cos(th3), v3 * sin(th3)
        v4, w4, th4 = v + h * dv3, w + h * dw3, th + h * w3
        dv4, dw4 = eq7_rates(v4, w4, tl, tr, cv, cw, bu, bw)
        dx4, dy4 = v4 * cos(th4), v4 * sin(th4)
        h6 = h / 6.0
        return (
            v + h6 * (dv1 + 2.0 * dv2 + 2.0 * dv3 + dv4),
            w + h6 * (dw1 + 2.0 * dw2 + 2.0 * dw3 + dw4),
            x + h6 * (dx1 + 2.0 * dx2 + 2.0 * dx3 + dx4),
            y + h6 * (dy1 + 2.0 * dy2 + 2.0 * dy3 + dy4),
            th + h6 * (w + 2.0 * w2 + 2.0 * w3 + w4),
        )

    return rk4_step


rk4_step = register_jitable(_rk4_with(math.cos, math.sin))
"""`_rk4_with`'s step on floats: called from Python by `NominalPlant`, compiled by numba into `wmr_sim.tasks.batched`
(numba's cache of that loop is stamped with this file too: `wmr_sim.controllers.jit`)."""

rk4_step_arrays = _rk4_with(np.cos, np.sin)
"""The same step on numpy arrays of N robots (elementwise; cos and sin from numpy)."""


class NominalPlant:
    """Eq. (7) as the plant. Args: dt (Δ [s]), params (Table 1), torque_limit [N m], substeps per Δ."""

    def __init__(
        self,
        *,
        dt: float = 0.02,
        params: RobotParams = TABLE1,
        torque_limit: float = 40.0,
        substeps: int = 4,
    ) -> None:
        if not (isinstance(dt, int | float) and math.isfinite(dt) and 0.0 < dt <= 1.0):
            raise ValueError(f"NominalPlant dt must be a finite number in (0, 1] s, got {dt!r}")
        if not (isinstance(substeps, int) and substeps >= 1):
            raise ValueError(f"NominalPlant substeps must be a positive integer, got {substeps!r}")
        self.dt = float(dt)
        self.params = params
        self.torque_limit = float(torque_limit)
        self.substeps = substeps
        self._coefficients = params.eq7_coefficients()
        self.reset()

    def reset(self, pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        x, y, th = (float(q) for q in pose)
        if not all(math.isfinite(q) for q in (x, y, th)):
            raise ValueError(f"reset pose must be finite (x, y, theta), got {pose!r}")
        self._s = [0.0, 0.0, x, y, th]  # v, ω, x, y, θ
        self._applied = (0.0, 0.0)
        self.n_steps = 0
        self.time = 0.0

    def step(self, torques) -> None:
        tl, tr = float(torques[0]), float(torques[1])
        if not (math.isfinite(tl) and math.isfinite(tr)):
            raise ValueError(f"wheel torques must be finite, got (tau_l, tau_r) = ({tl!r}, {tr!r})")
        lim = self.torque_limit
        tl, tr = min(max(tl, -lim), lim), min(max(tr, -lim), lim)
        self._applied = (tl, tr)
        h = self.dt / self.substeps
        cv, cw, bu, bw = self._coefficients
        v, w, x, y, th = self._s
        for _ in range(self.substeps):
            v, w, x, y, th = rk4_step(v, w, x, y, th, tl, tr, h, cv, cw, bu, bw)
        self._s = [v, w, x, y, th]
        self.n_steps += 1
        self.time = self.n_steps * self.dt

    @property
    def applied_torques(self):
        return self._applied

    def encoder_velocity(self) -> tuple[float, float]:
        return self._s[0], self._s[1]

    true_velocity = encoder_velocity

    def true_pose(self) -> tuple[float, float, float]:
        return self._s[2], self._s[3], self._s[4]

    odometry_pose = true_pose

    def tilt(self) -> float:
        return 0.0

    body_names = ["chassis"]

    def body_poses(self):
        """The chassis frame (P at axle height r, heading θ) as the only body: positions (1, 3), quaternions (1, 4)."""
        x, y, th = self._s[2], self._s[3], self._s[4]
        return (np.array([[x, y, self.params.r]]), np.array([[math.cos(0.5 * th), 0.0, 0.0, math.sin(0.5 * th)]]))

    def warnings(self) -> dict[str, int]:
        return {}
