"""A hierarchical fuzzy posture controller: our reconstruction of the paper's baseline (Figs. 10, 12).

The paper compares PNC with the fuzzy posture controller of Lin, Huang & Chuang (2005), whose rules it
does not publish (docs/design.md §2). This is our own zero-order Sugeno reconstruction with the
three subsystems that work names, each a rule table over triangular membership functions that form a
partition of unity (so the output interpolates the table between the sets' peaks):

1. **steering** — inputs: the bearing error e_b of the planned pose n+2 seen from the robot, and the
   planned heading change e_h = θ_p(n+2) − θ(n); output: the steering angle φ_s to remove over the
   two-step horizon (mostly the mean of the two; large errors are capped at ±0.5 rad).
2. **linear velocity** — inputs: the planned speed v_p = |p(n+2) − p(n)| / 2Δ and |φ_s|; output: v_d,
   the planned speed slowed down when the robot must steer hard (factor 1 / 0.7 / 0.35 for a small /
   medium / large |φ_s|).
3. **angular velocity** — inputs: φ_s and v_d; output: ω_d = φ_s / 2Δ when moving, half of it when
   nearly stopped (no spinning on the spot at the path's end).

Same interface as PNC: ``reset(pose)``, ``command(pose, planned) -> (v_d, ω_d)``. Never imports MuJoCo.
"""

from __future__ import annotations

import math

import numpy as np
from wmr_sim.controllers.planner import wrap_angle


def memberships(x: float, peaks: tuple[float, ...]) -> np.ndarray:
    """Triangular memberships of x in sets peaked at `peaks` (ascending), shoulders at both ends.

    Neighbouring triangles meet at the peaks, so the memberships sum to 1 (a partition of unity).
    """
    p = peaks
    mu = np.zeros(len(p))
    if x <= p[0]:
        mu[0] = 1.0
    elif x >= p[-1]:
        mu[-1] = 1.0
    else:
        k = int(np.searchsorted(p, x, side="right")) - 1
        t = (x - p[k]) / (p[k + 1] - p[k])
        mu[k], mu[k + 1] = 1.0 - t, t
    return mu


def rule_table(mu_a: np.ndarray, mu_b: np.ndarray, table: np.ndarray) -> float:
    """Zero-order Sugeno inference: Σ_ij μ_a,i μ_b,j table_ij / Σ_ij μ_a,i μ_b,j (product AND)."""
    w = np.outer(mu_a, mu_b)
    return float((w * table).sum() / w.sum())


class FuzzyPostureController:
    """The baseline posture controller. Args: dt (Δ [s]), v_max [m/s], w_max [rad/s]."""

    name = "fuzzy"

    ERR_PEAKS = (-0.5, -0.15, -0.03, 0.0, 0.03, 0.15, 0.5)
    """Sets NB, NM, NS, Z, PS, PM, PB of the bearing error and the planned heading change [rad]."""
    SPEED_PEAKS = (0.0, 0.25, 0.5, 1.0)
    """Sets zero, slow, medium, fast of the planned speed [m/s]."""
    STEER_ABS_PEAKS = (0.0, 0.15, 0.5)
    """Sets small, medium, large of |φ_s| [rad]."""
    SLOWDOWN = (1.0, 0.7, 0.35)
    """Speed factor for a small, medium, large |φ_s|."""
    MOVING_PEAKS = (0.0, 0.1)
    """Sets stopped, moving of v_d [m/s]."""

    def __init__(self, *, dt: float = 0.02, v_max: float = 1.0, w_max: float = 2.0) -> None:
        self.dt, self.v_max, self.w_max = float(dt), float(v_max), float(w_max)
        e = np.array(self.ERR_PEAKS)
        # steering table: the mean of the two errors (the pose n+2 lies ahead along the planned heading)
        self.steer_table = np.clip(0.5 * (e[:, None] + e[None, :]), -0.5, 0.5)
        self.speed_table = np.outer(self.SPEED_PEAKS, self.SLOWDOWN)
        horizon = 2.0 * self.dt
        self.turn_table = np.outer(e / horizon, (0.5, 1.0))

    def reset(self, pose) -> None:
        """Stateless: nothing to reset."""

    def command(self, pose, planned: np.ndarray, context=None) -> tuple[float, float]:
        x, y, th = (float(q) for q in pose)
        px, py, pth = (float(q) for q in planned[1])
        dist = math.hypot(px - x, py - y)
        e_b = wrap_angle(math.atan2(py - y, px - x) - th) if dist > 1e-9 else 0.0
        e_h = wrap_angle(pth - th)
        peaks = self.ERR_PEAKS
        phi_s = rule_table(memberships(e_b, peaks), memberships(e_h, peaks), self.steer_table)  # 1. steering
        v_p = dist / (2.0 * self.dt)
        v_d = rule_table(
            memberships(v_p, self.SPEED_PEAKS), memberships(abs(phi_s), self.STEER_ABS_PEAKS), self.speed_table
        )  # 2. linear velocity
        w_d = rule_table(memberships(phi_s, peaks), memberships(v_d, self.MOVING_PEAKS), self.turn_table)  # 3.
        return min(self.v_max, max(0.0, v_d)), max(-self.w_max, min(self.w_max, w_d))
