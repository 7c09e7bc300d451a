"""Tracking metrics (DESIGN.md section 4): RMS error, the one-step-lag floor, settled RMS."""

from __future__ import annotations

import numba
import numpy as np


def rms(x) -> float:
    """Root mean square of an array (over all entries)."""
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


def rms_tracking(R: np.ndarray, R_d: np.ndarray) -> tuple[float, float]:
    """RMS of v − v_d and of ω − ω_d over a sequence; R, R_d of shape (N, 2)."""
    e = np.asarray(R, dtype=float) - np.asarray(R_d, dtype=float)
    return rms(e[:, 0]), rms(e[:, 1])


def one_step_lag_floor(R_d: np.ndarray) -> tuple[float, float]:
    """RMS of R_d(n) − R_d(n−1) over the sequence (the first step compares with rest, R_d(0) = 0).

    A controller that sees only R_d(n) cannot in general do better: its torque at n first shows at n+1.
    """
    R_d = np.asarray(R_d, dtype=float)
    prev = np.vstack((np.zeros((1, 2)), R_d[:-1]))
    return rms_tracking(R_d, prev)


def jump_steps(R_d: np.ndarray, *, factor: float = 10.0) -> np.ndarray:
    """Indices n where the command jumps: |ΔR_d(n)| above `factor` × the median nonzero step, per channel."""
    d = np.abs(np.diff(np.asarray(R_d, dtype=float), axis=0))
    jumps = np.zeros(len(R_d), dtype=bool)
    for ch in range(d.shape[1]):
        nz = d[:, ch][d[:, ch] > 0]
        if nz.size == 0:
            continue
        jumps[1:] |= d[:, ch] > factor * np.median(nz)
    return np.flatnonzero(jumps)


def settled_mask(R_d: np.ndarray, *, skip: int = 20) -> np.ndarray:
    """True for steps that are not within `skip` steps after a jump of the command (eq. (28) settled RMS)."""
    mask = np.ones(len(R_d), dtype=bool)
    for n in jump_steps(R_d):
        mask[n : n + skip] = False
    return mask


def _segments(path: np.ndarray):
    a = np.asarray(path, dtype=float)[:-1]
    d = np.diff(np.asarray(path, dtype=float), axis=0)
    return a, d, np.einsum("ij,ij->i", d, d)


def cross_track(xy: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Distance from each point (N, 2) to the nearest point of the polyline `path` (M, 2) [m]."""
    a, d, L2 = _segments(path)
    pts = np.ascontiguousarray(np.asarray(xy, dtype=float).reshape(-1, 2))
    return _cross_track(pts, np.ascontiguousarray(a), np.ascontiguousarray(d), L2)


@numba.njit(cache=True)
def _cross_track(pts, a, d, L2):  # every point against every segment, compiled: a drive is ~1e6 pairs
    out = np.empty(len(pts))
    for k in range(len(pts)):
        px, py = pts[k, 0], pts[k, 1]
        best = np.inf
        for i in range(len(a)):
            ex, ey = px - a[i, 0], py - a[i, 1]
            t = (ex * d[i, 0] + ey * d[i, 1]) / L2[i] if L2[i] > 0 else 0.0
            t = min(max(t, 0.0), 1.0)
            qx, qy = ex - t * d[i, 0], ey - t * d[i, 1]
            s = qx * qx + qy * qy
            if s < best:
                best = s
        out[k] = np.sqrt(best)
    return out


def corners(path: np.ndarray, *, min_angle: float = np.radians(30.0)):
    """The path's corners turning at least `min_angle` (`controllers.planner.Corner`: I, signed turn (left > 0),
    the legs' directions), found from its geometry, so a corner sampled every centimetre is the same corner
    as one given by three vertices (`controllers.planner.find_corners`)."""
    from controllers.planner import find_corners

    return find_corners(path, min_turn=float(min_angle))


def overshoot(xy: np.ndarray, path: np.ndarray, *, min_angle: float = np.radians(30.0)) -> float:
    """The largest excursion to the outside of a corner after it [m] (DESIGN.md section 4; 0 if none).

    Measured on the path's geometry: for each corner (`corners`), the points that lie along its outgoing
    leg — the line from I in the outgoing direction, up to the next corner or the path's end — are measured
    by their signed offset from that line; the outside of a right turn is the left of the outgoing
    direction, of a left turn the right.
    """
    p = np.asarray(path, dtype=float)
    xy = np.asarray(xy, dtype=float)
    found = corners(p, min_angle=min_angle)
    worst = 0.0
    for k, c in enumerate(found):
        a, u = c.point, c.u_out
        end = found[k + 1].point if k + 1 < len(found) else p[-1]
        L = float((end - a) @ u)
        n_left = np.array([-u[1], u[0]])
        rel = xy - a
        along = rel @ u
        past = (along > 0.0) & (along < L)
        if not past.any():
            continue
        offset = rel[past] @ n_left
        outside = offset if c.turn < 0 else -offset
        worst = max(worst, float(outside.max()))
    return worst


RECOVERY_BAND = (0.02, 0.05)
"""|v − v_d| [m/s] and |ω − ω_d| [rad/s] within which tracking counts as recovered after a fault."""
RECOVERY_HOLD_S = 0.5
"""...and must stay for this long [s]."""


def recovery(t: np.ndarray, R: np.ndarray, R_d: np.ndarray, t_fault: float) -> tuple[float, float, float]:
    """After a fault at `t_fault`: (peak |v error|, peak |ω error|, seconds until both errors stay inside
    `RECOVERY_BAND` for `RECOVERY_HOLD_S`; NaN if they never do)."""
    t = np.asarray(t, dtype=float)
    e = np.abs(np.asarray(R, dtype=float) - np.asarray(R_d, dtype=float))
    after = t >= t_fault - 1e-12
    if not after.any():
        return float("nan"), float("nan"), float("nan")
    ta, ea = t[after], e[after]
    inside = (ea[:, 0] <= RECOVERY_BAND[0]) & (ea[:, 1] <= RECOVERY_BAND[1])
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    hold = max(1, int(round(RECOVERY_HOLD_S / dt)))
    rec = float("nan")
    for k in range(len(ta) - hold + 1):
        if inside[k : k + hold].all():
            rec = float(ta[k] - t_fault)
            break
    return float(ea[:, 0].max()), float(ea[:, 1].max()), rec
