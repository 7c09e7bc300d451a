"""A plant that *is* the simplified Lagrange model: eq. (7) integrated in continuous time (`--plant nominal`).

The paper allows training against the model itself; it is fast and free of friction, contact and
caster effects, so it isolates the learning algorithm from sim-to-model mismatch. It integrates

    v̇ = ( m_c d ω²  + (τ_l + τ_r)/r ) / M11,    ω̇ = (−m_c d ω v + b (τ_r − τ_l)/r ) / M22,
    ẋ = v cos θ,  ẏ = v sin θ,  θ̇ = ω

with classical Runge-Kutta (RK4) over `substeps` sub-intervals of Δ, the torques held constant (a
zero-order hold, as a motor driver does). It offers the same reading interface as `wmr_sim.plant.Plant`.
It does not import the controllers' copy of the model: the two are independent implementations.
"""

from __future__ import annotations

import math

from wmr_sim.params import TABLE1, RobotParams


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
        p = params
        self._cv = p.mc * p.d / p.M11
        self._cw = p.mc * p.d / p.M22
        self._bu = 1.0 / (p.r * p.M11)
        self._bw = p.b / (p.r * p.M22)
        self.reset()

    def reset(self, pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        x, y, th = (float(q) for q in pose)
        if not all(math.isfinite(q) for q in (x, y, th)):
            raise ValueError(f"reset pose must be finite (x, y, theta), got {pose!r}")
        self._s = [0.0, 0.0, x, y, th]  # v, ω, x, y, θ
        self._applied = (0.0, 0.0)
        self.n_steps = 0
        self.time = 0.0

    def _deriv(self, s, tl: float, tr: float):
        v, w, _, _, th = s
        return (
            self._cv * w * w + self._bu * (tl + tr),
            -self._cw * w * v + self._bw * (tr - tl),
            v * math.cos(th),
            v * math.sin(th),
            w,
        )

    def step(self, torques) -> None:
        tl, tr = float(torques[0]), float(torques[1])
        if not (math.isfinite(tl) and math.isfinite(tr)):
            raise ValueError(f"wheel torques must be finite, got (tau_l, tau_r) = ({tl!r}, {tr!r})")
        lim = self.torque_limit
        tl, tr = min(max(tl, -lim), lim), min(max(tr, -lim), lim)
        self._applied = (tl, tr)
        h = self.dt / self.substeps
        s = self._s
        for _ in range(self.substeps):
            k1 = self._deriv(s, tl, tr)
            k2 = self._deriv([a + 0.5 * h * b for a, b in zip(s, k1, strict=True)], tl, tr)
            k3 = self._deriv([a + 0.5 * h * b for a, b in zip(s, k2, strict=True)], tl, tr)
            k4 = self._deriv([a + h * b for a, b in zip(s, k3, strict=True)], tl, tr)
            s = [
                a + (h / 6.0) * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4, strict=True)
            ]
        self._s = s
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
        import numpy as np

        x, y, th = self._s[2], self._s[3], self._s[4]
        return (np.array([[x, y, self.params.r]]), np.array([[math.cos(0.5 * th), 0.0, 0.0, math.sin(0.5 * th)]]))

    def warnings(self) -> dict[str, int]:
        return {}
