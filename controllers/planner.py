"""The path planner of paper section 3.3: arc-line smoothing (Fig. 6) and feasible planned positions (eq. (26), Fig. 7).

- **Arc-line** (Nelson 1989): each corner of the path whose turn angle φ_d exceeds `min_corner` is
  replaced by a circular arc of radius γ tangent to both lines; the arc starts at the transition point
  T, γ·tan(φ_d/2) before the intersection I, and ends as far past it. (If a leg is too short for
  that, γ is reduced at that corner so the arc fits.) Corners are found from the path's geometry
  (`find_corners`), so a corner given by three vertices and the same corner sampled every centimetre,
  irregularly or with millimetre noise get the same arc, and smooth stretches whose curvature stays
  below 1/γ (eqs. (29), (30)) are left as given.
- **Look-ahead window**: the "stereovision" reveals the path only within `lookahead` metres (along the
  path) ahead of the robot's projection onto it; the planner works on that visible part.
- **Planned positions** (eq. (26)): a target point `target_distance` ahead of the robot's projection on
  the (smoothed) visible path; the displacement d_p = min(distance to target, d_max, v_ref·Δ) and the
  steering angle φ_p of the arc from the present pose through the target over d_p, clipped to ±φ_max:

      x_p(n+1) = x_p(n) + d_p cos(φ_p + θ_p),  y_p(n+1) = y_p(n) + d_p sin(φ_p + θ_p),  θ_p(n+1) = θ_p(n) + φ_p.

  Applied twice (from the planned n+1) for the planned position at n+2. v_ref keeps the requested speed
  inside the domain the supervised drive (eq. (27): v ≤ 1 m/s) trained.

Everything here is plain geometry on numpy arrays; it never imports MuJoCo.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of the planner; d_max and φ_max are the paper's (section 4.3)."""

    d_max: float = 0.035
    """Largest displacement per sampling period [m] (the paper: 0.035)."""
    phi_max: float = 0.03
    """Largest steering angle per sampling period [rad] (the paper: 0.03)."""
    v_ref: float = 0.5
    """Reference speed [m/s]: d_p ≤ v_ref·Δ, inside the eq. (27) training domain."""
    target_distance: float = 0.5
    """How far ahead along the path the target point lies [m]."""
    lookahead: float = 1.5
    """How much path the "stereovision" reveals ahead of the robot [m]."""
    arc_gamma: float = 0.0
    """Arc-line radius γ [m]; 0 turns arc-line smoothing off (the paper's Fig. 11 uses 1.1)."""
    min_corner: float = math.radians(5.0)
    """Corners that turn less than this [rad] (or less than `CORNER_SCALE`/γ, a turn no sharper than the arc)
    are left alone by arc-line; corners are found from the path's geometry, however it is sampled."""
    goal_tolerance: float = 0.05
    """The path's end counts as reached within this distance [m]."""

    def __post_init__(self) -> None:
        for name, lo, hi in (
            ("d_max", 1e-6, 1.0),
            ("phi_max", 1e-6, math.pi),
            ("v_ref", 1e-3, 5.0),
            ("target_distance", 1e-3, 100.0),
            ("lookahead", 1e-3, 1000.0),
            ("arc_gamma", 0.0, 100.0),
            ("min_corner", 0.0, math.pi),
            ("goal_tolerance", 1e-4, 10.0),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not lo <= v <= hi:
                raise ValueError(f"PlannerConfig.{name} must be a finite number in [{lo}, {hi}], got {v!r}")
        if self.lookahead < self.target_distance:
            raise ValueError(
                f"PlannerConfig.lookahead ({self.lookahead}) must be >= target_distance "
                f"({self.target_distance}): the target must lie in the visible path"
            )

    def to_dict(self) -> dict:
        return asdict(self)


# --------------------------------------------------------------------------------------- geometry
def wrap_angle(a: float) -> float:
    """An angle wrapped to [−π, π) [rad]."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


ARC_GAMMA_FIG11 = 1.1
"""The arc-line radius γ [m] of the paper's Fig. 11 (section 4.3, Case 1)."""

CORNER_SCALE = 0.2
"""The length scale h [m] at which a path's corners are found (`find_corners`): tangents are chords of
this length, so waypoint noise of a millimetre turns them by ~0.01 rad, and corners closer than about
2h merge into one."""


@dataclass(frozen=True)
class Corner:
    """A corner of a path, found from its geometry (`find_corners`), not from one vertex of its sampling."""

    point: np.ndarray
    """(2,) the intersection I of the incoming and outgoing legs (Fig. 6)."""
    turn: float
    """Signed turn angle φ_d from the incoming to the outgoing leg [rad] (left > 0)."""
    u_in: np.ndarray
    """(2,) unit direction of the incoming leg."""
    u_out: np.ndarray
    """(2,) unit direction of the outgoing leg."""
    s_start: float
    """Arc length along the given path where its turning at the corner begins [m]."""
    s_end: float
    """... and where it ends [m]."""


def _fit_line(pl: Polyline, s0: float, s1: float) -> tuple[np.ndarray, np.ndarray]:
    """Total-least-squares line through the path between arc lengths s0 < s1: (a point, unit direction along s)."""
    pts = pl.sub(s0, s1)
    centre = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - centre, full_matrices=False)
    u = vt[0]
    if float(u @ (pts[-1] - pts[0])) < 0.0:
        u = -u
    return centre, u / float(np.hypot(*u))


def _turns(pl: Polyline, s: np.ndarray, h: float) -> np.ndarray:
    """The heading change between the chords (s − h → s) and (s → s + h) at each arc length s."""
    back = np.array([pl.point_at(x - h) for x in s])
    here = np.array([pl.point_at(x) for x in s])
    ahead = np.array([pl.point_at(x + h) for x in s])
    a_in = np.arctan2(here[:, 1] - back[:, 1], here[:, 0] - back[:, 0])
    a_out = np.arctan2(ahead[:, 1] - here[:, 1], ahead[:, 0] - here[:, 0])
    return (a_out - a_in + np.pi) % (2.0 * np.pi) - np.pi


def find_corners(
    points: np.ndarray, *, min_turn: float, scale: float = CORNER_SCALE, max_curvature: float = 0.0
) -> list[Corner]:
    """The corners of a path however it is sampled (three vertices, a waypoint every centimetre, noisy).

    At every vertex and every `scale`/10 of arc length, the heading change between the chords of length
    h = `scale` before and after the point is measured; a corner is a run of points (no gap wider than h)
    where it exceeds max(`min_turn`, h·`max_curvature`) with one sign (a turn within h of an end of the path
    is not a corner). A smooth curve of curvature κ turns
    its chords by κh, so one whose curvature stays below `max_curvature` has no corners. Each corner's
    legs are straight lines fitted (total least squares) to the path over 2h before and after the run
    (or up to the neighbouring corner or the path's end); I is their intersection and φ_d the angle
    between them. Returns the corners in path order.
    """
    pl = Polyline(points)
    h = float(scale)
    if pl.length < 2.0 * h:
        return []
    grid = np.unique(np.concatenate([pl.s[1:-1], np.arange(h / 10.0, pl.length, h / 10.0)]))
    grid = grid[(grid >= h - 1e-9) & (grid <= pl.length - h + 1e-9)]  # both chords whole: a turn nearer an
    # end than h is measured on a chord too short to tell the path's direction from its waypoints' noise
    if len(grid) == 0:
        return []
    turn = _turns(pl, grid, h)
    threshold = max(float(min_turn), h * float(max_curvature))
    hot = np.flatnonzero(np.abs(turn) >= threshold)
    runs: list[list[int]] = []
    for i in hot:
        if runs and grid[i] - grid[runs[-1][-1]] <= h and np.sign(turn[i]) == np.sign(turn[runs[-1][-1]]):
            runs[-1].append(i)
        else:
            runs.append([i])
    bounds = [(float(grid[r[0]]), float(grid[r[-1]])) for r in runs]
    corners = []
    for k, (sa, sb) in enumerate(bounds):
        lo = bounds[k - 1][1] if k else 0.0
        hi = bounds[k + 1][0] if k + 1 < len(bounds) else pl.length
        s_in0, s_out1 = max(lo, sa - 2.0 * h), min(hi, sb + 2.0 * h)
        if sa - s_in0 < 1e-9 or s_out1 - sb < 1e-9:
            continue  # a turn at the path's very end has no leg to fit
        p_in, u_in = _fit_line(pl, s_in0, sa)
        p_out, u_out = _fit_line(pl, sb, s_out1)
        cross = float(u_in[0] * u_out[1] - u_in[1] * u_out[0])
        phi = math.atan2(cross, float(u_in @ u_out))
        if abs(phi) < threshold or abs(cross) < 1e-9:
            continue
        d = p_out - p_in
        t = float(d[0] * u_out[1] - d[1] * u_out[0]) / cross  # p_in + t u_in lies on the outgoing line
        corners.append(Corner(p_in + t * u_in, phi, u_in, u_out, sa, sb))
    return corners


def arc_line(
    points: np.ndarray,
    gamma: float,
    *,
    min_corner: float = math.radians(5.0),
    arc_step: float = 0.01,
    scale: float = CORNER_SCALE,
) -> np.ndarray:
    """Fig. 6: replace each corner of the path `points` (N, 2) by a tangent arc of radius γ.

    The corners are found from the path's geometry (`find_corners` at length scale `scale`), so the same
    corner given as three vertices or as a waypoint every centimetre gets the same arc: turns sharper than
    the arc itself (heading change over h above max(`min_corner`, h/γ)) are corners; a smooth stretch whose
    curvature stays below 1/γ is left as given. For the corner at I between the incoming direction θ_i
    and the outgoing θ_e, φ_d = θ_e − θ_i (wrapped); the transition point T lies γ·tan(|φ_d|/2) before I on
    the first line, the arc's centre C at distance γ from T perpendicular to the first line (on the inside
    of the turn), and the arc ends the same distance past I on the second line. (If the legs are too short
    for that, γ is reduced at that corner so the arc fits: at most half of a leg shared with another corner,
    all of an end leg.) The given points before T and after the arc's end are kept; the arc is sampled
    every `arc_step` metres. A corner left alone (below the threshold) differs from its arc by at most
    γ(1/cos(φ_d/2) − 1) ≈ h²/(8γ): 4.5 mm at h = 0.2 m, γ = 1.1 m.
    """
    pts = np.asarray(points, dtype=float)
    if gamma <= 0.0 or len(pts) < 3:
        return pts.copy()
    corners = [
        c
        for c in find_corners(pts, min_turn=min_corner, scale=scale, max_curvature=1.0 / gamma)
        if abs(abs(c.turn) - math.pi) > 1e-9
    ]
    if not corners:
        return pts.copy()
    pl = Polyline(pts)
    out = [pl.points[:1]]
    s_done = 0.0
    for k, c in enumerate(corners):
        prev_i = corners[k - 1].point if k else pl.points[0]
        next_i = corners[k + 1].point if k + 1 < len(corners) else pl.points[-1]
        l_in, l_out = float(np.hypot(*(c.point - prev_i))), float(np.hypot(*(next_i - c.point)))
        limit = min(l_in if k == 0 else 0.5 * l_in, l_out if k == len(corners) - 1 else 0.5 * l_out)
        half = abs(c.turn) / 2.0
        t_len = gamma * math.tan(half)
        g = gamma
        if t_len > limit:
            t_len = limit
            g = t_len / math.tan(half)
        T = c.point - t_len * c.u_in
        E = c.point + t_len * c.u_out
        s_hi = corners[k + 1].s_start if k + 1 < len(corners) else pl.length
        _, s_T, _ = pl.project(T, s_min=s_done, s_max=c.s_end)
        _, s_E, _ = pl.project(E, s_min=c.s_start, s_max=s_hi)
        out.append(pl.points[(pl.s > s_done) & (pl.s < s_T)])
        side = 1.0 if c.turn > 0 else -1.0  # +1: left turn (centre to the left of the first line)
        C = T + g * np.array([-c.u_in[1], c.u_in[0]]) * side
        n_arc = max(2, int(math.ceil(g * abs(c.turn) / arc_step)) + 1)
        start = math.atan2(T[1] - C[1], T[0] - C[0])
        s_arc = np.linspace(0.0, c.turn, n_arc)
        out.append(C + g * np.column_stack([np.cos(start + s_arc), np.sin(start + s_arc)]))
        s_done = max(s_done, s_E)
    out.append(pl.points[pl.s > s_done])
    if not np.array_equal(out[-1][-1:] if len(out[-1]) else out[-2][-1:], pl.points[-1:]):
        out.append(pl.points[-1:])
    res = np.vstack(out)
    keep = np.ones(len(res), dtype=bool)
    keep[1:] = np.hypot(*(res[1:] - res[:-1]).T) > 1e-9
    return res[keep]


class Polyline:
    """A path as a polyline with cumulative arc length; nearest-point projection and point at arc length."""

    def __init__(self, points: np.ndarray) -> None:
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2 or not np.isfinite(pts).all():
            raise ValueError(f"a path needs at least 2 finite (x, y) points, got shape {pts.shape}")
        seg = np.diff(pts, axis=0)
        seg_len = np.hypot(seg[:, 0], seg[:, 1])
        if (seg_len <= 0).any():
            keep = np.concatenate([[True], seg_len > 0])
            pts = pts[keep]
            seg = np.diff(pts, axis=0)
            seg_len = np.hypot(seg[:, 0], seg[:, 1])
        if len(pts) < 2:
            raise ValueError(f"a path needs at least 2 distinct (x, y) points, got {len(pts)} distinct")
        self.points = pts
        self.seg = seg
        self.seg_len = seg_len
        self.s = np.concatenate([[0.0], np.cumsum(seg_len)])
        self.length = float(self.s[-1])

    def project(self, p, *, s_min: float = 0.0, s_max: float | None = None) -> tuple[float, float, np.ndarray]:
        """Nearest point of the path to p, searched on arc lengths [s_min, s_max]: (distance, s, point)."""
        s_max = self.length if s_max is None else s_max
        i0 = min(max(0, int(np.searchsorted(self.s, s_min, side="right")) - 1), len(self.seg) - 1)
        i1 = max(min(len(self.seg), int(np.searchsorted(self.s, s_max, side="right"))), i0 + 1)
        seg, a = self.seg[i0:i1], self.points[i0:i1]
        L2 = self.seg_len[i0:i1] ** 2
        t = np.clip(((p[0] - a[:, 0]) * seg[:, 0] + (p[1] - a[:, 1]) * seg[:, 1]) / L2, 0.0, 1.0)
        q = a + t[:, None] * seg
        d = np.hypot(q[:, 0] - p[0], q[:, 1] - p[1])
        j = int(np.argmin(d))
        return float(d[j]), float(self.s[i0 + j] + t[j] * self.seg_len[i0 + j]), q[j]

    def point_at(self, s: float) -> np.ndarray:
        s = min(max(s, 0.0), self.length)
        i = min(int(np.searchsorted(self.s, s, side="right")) - 1, len(self.seg) - 1)
        t = (s - self.s[i]) / self.seg_len[i]
        return self.points[i] + t * self.seg[i]

    def heading_at(self, s: float) -> float:
        s = min(max(s, 0.0), self.length)
        i = min(int(np.searchsorted(self.s, s, side="right")) - 1, len(self.seg) - 1)
        return math.atan2(self.seg[i, 1], self.seg[i, 0])

    def sub(self, s0: float, s1: float) -> np.ndarray:
        """The points of the path between arc lengths s0 and s1 (ends interpolated)."""
        inside = self.points[(self.s > s0) & (self.s < s1)]
        return np.vstack([self.point_at(s0), inside, self.point_at(s1)])


def plan_step(pose, target, *, d_p_max: float, phi_max: float) -> tuple[float, float, float]:
    """Eq. (26) once: the feasible next pose toward `target` from `pose` = (x, y, θ).

    d_p = min(|target − p|, d_p_max); φ_p is the heading change along the circular arc that leaves p
    tangent to θ and passes through the target, over the arc length d_p (2 α d_p / L for a target at
    distance L and bearing α), clipped to ±φ_max. The paper: "when they violate the physical limitations,
    the maximum allowable values are used".
    """
    x, y, th = pose
    dx, dy = target[0] - x, target[1] - y
    L = math.hypot(dx, dy)
    if L < 1e-12:
        return x, y, th
    alpha = wrap_angle(math.atan2(dy, dx) - th)
    d_p = min(L, d_p_max)
    if abs(alpha) > math.pi / 2:  # target behind: turn as hard as allowed while moving d_p
        phi_p = math.copysign(phi_max, alpha)
    else:
        kappa = 2.0 * math.sin(alpha) / L
        phi_p = max(-phi_max, min(phi_max, kappa * d_p))
    return x + d_p * math.cos(phi_p + th), y + d_p * math.sin(phi_p + th), th + phi_p


@dataclass
class Plan:
    """What the planner produced at step n."""

    planned: np.ndarray
    """(2, 3): planned poses for n+1 and n+2 (eq. (26))."""
    target: np.ndarray
    """(2,) the target point on the visible, smoothed path."""
    s_robot: float
    """Arc length of the robot's projection onto the smoothed path."""
    remaining: float
    """Distance from the robot to the end of the path [m]."""


class Planner:
    """Arc-line smoothing over the visible path window, then eq. (26) twice.

    Args:
        path: the reference path (N, 2) as the stereovision would find it.
        config: planner settings.
        dt: sampling period Δ [s] (d_p ≤ min(d_max, v_ref Δ)).
    """

    def __init__(self, path: np.ndarray, config: PlannerConfig, *, dt: float) -> None:
        self.config = config
        self.dt = dt
        self.reference = Polyline(path)
        # arc-line is local to each corner, so smoothing the whole path equals smoothing each window
        self.smoothed = Polyline(arc_line(self.reference.points, config.arc_gamma, min_corner=config.min_corner))
        self._s = 0.0
        self.d_p_max = min(config.d_max, config.v_ref * dt)

    def reset(self) -> None:
        self._s = 0.0

    def plan(self, pose) -> Plan:
        cfg = self.config
        path = self.smoothed
        # the robot's projection, searched only a little behind the last one and within the window
        _, s, _ = path.project(pose[:2], s_min=max(0.0, self._s - 0.2), s_max=min(path.length, self._s + cfg.lookahead))
        self._s = max(self._s, s)
        s_visible = min(path.length, self._s + cfg.lookahead)
        target = path.point_at(min(self._s + cfg.target_distance, s_visible))
        end = path.point_at(path.length)
        remaining = math.hypot(end[0] - pose[0], end[1] - pose[1])
        p1 = plan_step(pose, target, d_p_max=self.d_p_max, phi_max=cfg.phi_max)
        p2 = plan_step(p1, target, d_p_max=self.d_p_max, phi_max=cfg.phi_max)
        return Plan(np.array([p1, p2]), target, self._s, remaining)
