"""Classic velocity loops to measure the VNC against: PI through the inverse of B, and computed torque.

Both have the VNC's interface: ``reset()`` and ``act(R, R_d) -> (τ_l, τ_r)``, measured (v, ω) and the
command in, wheel torques out. Both go through the nominal model's input matrix (physical B, eq. (1)):
a "force" F along x and a yaw torque T become wheel torques by u = B⁻¹ [F, T], i.e.
τ_l = r (F/2 − T/(2b)), τ_r = r (F/2 + T/(2b)).

- **PI** (a practitioner's first choice): F = M11 (Kp e_v + Ki ∫e_v), T = M22 (Kp e_ω + Ki ∫e_ω), with
  the gains per unit of inertia so that one (Kp, Ki) pair serves both channels; anti-windup by
  conditional integration (the integral stops growing while a motor saturates in the error's direction).
- **Computed torque**: the nominal inverse dynamics of eq. (7), F = M11 a_v − m_c d ω², T = M22 a_ω +
  m_c d ω v, with the desired accelerations a = (R_d(n) − R_d(n−1))/Δ (feedforward) + Kp e + Ki ∫e.

Gains are tuned automatically on the eq. (27) pattern only (`tune`), never on the test patterns.
Never imports MuJoCo.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from wmr_sim.controllers.planner import wrap_angle

from wmr_sim.params import TABLE1, RobotParams


@dataclass(frozen=True)
class PIGains:
    """Gains per unit of inertia [1/s] and [1/s²]; the same pair for v and ω."""

    kp: float
    ki: float

    def __post_init__(self) -> None:
        for name in ("kp", "ki"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                raise ValueError(f"PIGains.{name} must be a finite number >= 0, got {v!r}")


class _WheelMap:
    def __init__(self, params: RobotParams, torque_limit: float) -> None:
        self.p, self.lim = params, float(torque_limit)

    def torques(self, F: float, T: float) -> tuple[float, float, bool]:
        """u = B⁻¹ [F, T], clipped to the motors' limit; also whether a motor saturated."""
        r, b, lim = self.p.r, self.p.b, self.lim
        tl, tr = r * (0.5 * F - 0.5 * T / b), r * (0.5 * F + 0.5 * T / b)
        sat = abs(tl) > lim or abs(tr) > lim
        return min(max(tl, -lim), lim), min(max(tr, -lim), lim), sat


class PIVelocityLoop:
    """PI on (v, ω) through the inverse of the nominal B, with conditional-integration anti-windup."""

    name = "pi"

    def __init__(
        self, gains: PIGains, *, dt: float = 0.02, params: RobotParams = TABLE1, torque_limit: float = 40.0
    ) -> None:
        self.gains, self.dt, self.p = gains, float(dt), params
        self._map = _WheelMap(params, torque_limit)
        self.reset()

    def reset(self) -> None:
        self._iv = self._iw = 0.0

    def _forces(self, ev: float, ew: float, iv: float, iw: float, v: float, w: float, R_d) -> tuple[float, float]:
        g, p = self.gains, self.p
        return p.M11 * (g.kp * ev + g.ki * iv), p.M22 * (g.kp * ew + g.ki * iw)

    def act(self, R, R_d):
        v, w = float(R[0]), float(R[1])
        ev, ew = float(R_d[0]) - v, float(R_d[1]) - w
        iv, iw = self._iv + ev * self.dt, self._iw + ew * self.dt
        F, T = self._forces(ev, ew, iv, iw, v, w, R_d)
        tl, tr, sat = self._map.torques(F, T)
        if not sat:  # anti-windup: integrate only while the motors can follow
            self._iv, self._iw = iv, iw
        return tl, tr


class ComputedTorqueLoop(PIVelocityLoop):
    """The nominal model's inverse dynamics (eq. (7)) with feedforward of the command's change, plus PI."""

    name = "computed_torque"

    def reset(self) -> None:
        super().reset()
        self._prev_d: tuple[float, float] | None = None

    def _forces(self, ev, ew, iv, iw, v, w, R_d):
        g, p = self.gains, self.p
        vd, wd = float(R_d[0]), float(R_d[1])
        pv, pw = self._prev_d if self._prev_d is not None else (vd, wd)
        self._prev_d = (vd, wd)
        av = (vd - pv) / self.dt + g.kp * ev + g.ki * iv
        aw = (wd - pw) / self.dt + g.kp * ew + g.ki * iw
        mcd = p.mc * p.d
        return p.M11 * av - mcd * w * w, p.M22 * aw + mcd * w * v


KP_GRID = (5.0, 10.0, 20.0, 30.0, 40.0, 50.0)
"""Proportional gains tried by `tune` [1/s] (50 /s is the deadbeat gain 1/Δ)."""
KI_RATIO_GRID = (0.0, 1.0, 2.0, 5.0, 10.0)
"""Ki / Kp ratios tried by `tune` [1/s]."""


def tune(cls, score, *, kp_grid=KP_GRID, ratio_grid=KI_RATIO_GRID) -> tuple[PIGains, list[tuple[PIGains, float]]]:
    """The documented automatic tuning: every (Kp, Ki = ratio · Kp) of the grids, scored by `score(gains)`
    (the caller runs the eq. (27) pattern and returns RMS v / floor v + RMS ω / floor ω); the lowest wins.

    Returns the best gains and every (gains, score) tried, so a report can show the landscape.
    """
    tried = []
    for kp in kp_grid:
        for ratio in ratio_grid:
            g = PIGains(kp, ratio * kp)
            tried.append((g, float(score(cls, g))))
    best = min(tried, key=lambda t: t[1] if math.isfinite(t[1]) else math.inf)
    return best[0], tried


# ------------------------------------------------------------------------------------ posture controllers
class PurePursuit:
    """Pure pursuit (Coulter 1992): drive the circular arc through the planner's target point.

    The target lies L ahead along the path at bearing α from the heading; the arc's curvature is
    κ = 2 sin α / L, so ω_d = v_d κ with v_d the reference speed (slowed near the path's end, where the
    target is closer than the look-ahead distance). Interface as PNC: ``reset(pose)``,
    ``command(pose, planned, target=...)``.
    """

    name = "pure_pursuit"

    def __init__(self, *, v_ref: float = 0.5, lookahead: float = 0.5, w_max: float = 2.0) -> None:
        self.v_ref, self.lookahead, self.w_max = float(v_ref), float(lookahead), float(w_max)

    def reset(self, pose) -> None:
        """Stateless."""

    def command(self, pose, planned, context=None, *, target=None) -> tuple[float, float]:
        if target is None and context is not None:  # in a drive: the planner's target point
            target = context.target
        x, y, th = (float(q) for q in pose)
        tx, ty = (float(q) for q in (target if target is not None else planned[1][:2]))
        L = math.hypot(tx - x, ty - y)
        if L < 1e-9:
            return 0.0, 0.0
        alpha = wrap_angle(math.atan2(ty - y, tx - x) - th)
        v = self.v_ref * min(1.0, L / self.lookahead) * max(0.0, math.cos(alpha))
        w = max(-self.w_max, min(self.w_max, 2.0 * self.v_ref * math.sin(alpha) / L))
        return v, w


class Kanayama:
    """The Kanayama et al. (1990) tracking law about the planner's reference pose.

    Reference: the planned pose n+2 (eq. (26)) with v_r, ω_r its planned speed and turn rate over the two
    steps. With the error in the robot's frame (e_x, e_y) = R(−θ)(p_r − p), e_θ = θ_r − θ:
        v_d = v_r cos e_θ + K_x e_x,   ω_d = ω_r + v_r (K_y e_y + K_θ sin e_θ).
    Gains K_x = 2, K_y = 16, K_θ = 8 (10/64/16 saturated the wheels from an offset start
    and online DHP learning then diverged on the slip).
    """

    name = "kanayama"

    def __init__(
        self,
        *,
        dt: float = 0.02,
        kx: float = 2.0,
        ky: float = 16.0,
        kth: float = 8.0,
        v_max: float = 1.0,
        w_max: float = 2.0,
    ) -> None:
        self.dt, self.kx, self.ky, self.kth = float(dt), float(kx), float(ky), float(kth)
        self.v_max, self.w_max = float(v_max), float(w_max)

    def reset(self, pose) -> None:
        """Stateless."""

    def command(self, pose, planned, context=None, *, target=None) -> tuple[float, float]:
        x, y, th = (float(q) for q in pose)
        xr, yr, thr = (float(q) for q in planned[1])
        horizon = 2.0 * self.dt
        v_r = math.hypot(xr - x, yr - y) / horizon
        w_r = wrap_angle(thr - th) / horizon
        c, s = math.cos(th), math.sin(th)
        ex, ey = c * (xr - x) + s * (yr - y), -s * (xr - x) + c * (yr - y)
        eth = wrap_angle(thr - th)
        v = v_r * math.cos(eth) + self.kx * ex
        w = w_r + v_r * (self.ky * ey + self.kth * math.sin(eth))
        return max(0.0, min(self.v_max, v)), max(-self.w_max, min(self.w_max, w))
