"""Tracking and path metrics (docs/design.md §4): RMS error, the one-step-lag floor, settled RMS, cross-track,
corners and overshoot, and the metrics of a whole episode as plain dicts."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from wmr_sim.controllers.planner import Polyline, find_corners


def t_ci95(values) -> tuple[float, float, float]:
    """(mean, low, high): Student's t 95 % confidence interval of the mean (NaN bounds for one value)."""
    from scipy.special import stdtrit  # t's quantile function (scipy.stats' t.ppf, without importing scipy.stats)

    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return float("nan"), float("nan"), float("nan")
    mean = float(x.mean())
    if len(x) < 2:
        return mean, float("nan"), float("nan")
    half = float(stdtrit(len(x) - 1, 0.975) * x.std(ddof=1) / math.sqrt(len(x)))
    return mean, mean - half, mean + half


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
    return find_corners(path, min_turn=float(min_angle))


def overshoot(xy: np.ndarray, path: np.ndarray, *, min_angle: float = np.radians(30.0), found=None) -> float:
    """The largest excursion to the outside of a corner after it [m] (docs/design.md §4; 0 if none).

    Measured on the path's geometry: for each corner (`corners`), the points that lie along its outgoing
    leg — the line from I in the outgoing direction, up to the next corner or the path's end — are measured
    by their signed offset from that line; the outside of a right turn is the left of the outgoing
    direction, of a left turn the right. `found`: the path's `corners`, when the caller has them already.
    """
    p = np.asarray(path, dtype=float)
    xy = np.asarray(xy, dtype=float)
    found = corners(p, min_angle=min_angle) if found is None else found
    worst = 0.0
    if not found or not len(xy):
        return worst
    # where along the path each point was driven (followed in time, as the planner does): a point is measured
    # against a corner only near that corner's stretch of the path, so a leg that comes back close to an earlier
    # one does not count the earlier leg against the later corner
    s, s_c = progress(xy, p), _corner_arc_lengths(p, found)
    for k, c in enumerate(found):
        a, u = c.point, c.u_out
        end = found[k + 1].point if k + 1 < len(found) else p[-1]
        L = float((end - a) @ u)
        n_left = np.array([-u[1], u[0]])
        rel = xy - a
        along = rel @ u
        s_next = s_c[k + 1] if k + 1 < len(found) else np.inf
        near = (s > s_c[k] - PROGRESS_MARGIN) & (s < s_next + PROGRESS_MARGIN)
        past = (along > 0.0) & (along < L) & near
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


# ------------------------------------------------------------------------------------ episode metrics
SETTLE_SKIP = 20
"""Steps left out after each jump of eq. (28) for the settled RMS (docs/design.md §4)."""


def prefixed(prefix: str, metrics: dict) -> dict:
    """`metrics` with keys `<prefix>.<key>` (how metrics.json names an experiment's numbers)."""
    return {f"{prefix}.{k}": v for k, v in metrics.items()}


def torque_rate_rms(torque: np.ndarray) -> float:
    """RMS of the per-step torque change over both wheels [N m per step] (how hard a loop works the motors)."""
    if len(torque) < 2:
        return float("nan")
    return rms(np.diff(torque, axis=0))


def velocity_metrics(ep) -> dict:
    """RMS, settled RMS (SETTLE_SKIP steps after each jump left out), the one-step-lag floors, the peak torque
    and the largest tilt of a velocity episode (`wmr_sim.tasks.episodes.VelocityEpisode`)."""
    ev, ew = ep.rms
    mask = settled_mask(ep.R_d, skip=SETTLE_SKIP)
    sv, sw = rms_tracking(ep.R_true[mask], ep.R_d[mask])
    fv, fw = one_step_lag_floor(ep.R_d)
    return {
        "rms_v": ev,
        "rms_w": ew,
        "rms_v_settled": sv,
        "rms_w_settled": sw,
        "floor_rms_v": fv,
        "floor_rms_w": fw,
        "peak_torque_nm": float(np.abs(ep.torque).max()),
        "max_tilt_rad": ep.max_tilt,
    }


def fault_metrics(ep, plant_cfg, dt: float) -> dict:
    """The transient and the recovery after a timed fault (push, payload change) of the plant settings:
    `<fault>.peak_error_v`, `<fault>.peak_error_w`, `<fault>.recovery_s` for each fault that is set."""
    out = {}
    t = np.arange(len(ep.R_d)) * dt
    for name, t_fault in (("push", plant_cfg.push[0]), ("payload_change", plant_cfg.payload_change[0])):
        if t_fault >= 0:
            pv, pw, rec = recovery(t, ep.R_true, ep.R_d, t_fault)
            out.update({f"{name}.peak_error_v": pv, f"{name}.peak_error_w": pw, f"{name}.recovery_s": rec})
    return out


PROGRESS_MARGIN = 1.0
"""How far along the path [m] before a corner (and past the next) a point still counts for that corner's
overshoot: generous for a robot cutting or overshooting a corner, far less than a leg that comes back."""


def progress(xy: np.ndarray, path: np.ndarray, *, window: float = 1.0) -> np.ndarray:
    """The arc length along `path` [m] of each point of a trajectory `xy` (N, 2), followed in time: each point is
    projected onto the path only from a little behind the last projection to `window` ahead of it."""
    pl = Polyline(path)
    out = np.empty(len(xy))
    last = 0.0
    for i, q in enumerate(np.asarray(xy, dtype=float)):
        _, s, _ = pl.project(q, s_min=max(0.0, last - 0.2), s_max=min(pl.length, last + window))
        last = max(last, s)
        out[i] = s
    return out


def _corner_arc_lengths(path: np.ndarray, found) -> np.ndarray:
    """Each corner's arc length along `path`, in order (each searched from the previous one on)."""
    pl = Polyline(path)
    out, last = [], 0.0
    for c in found:
        _, s, _ = pl.project(np.asarray(c.point, dtype=float), s_min=last)
        out.append(s)
        last = s
    return np.array(out)


TRUE_END_TOLERANCE = 2.0
"""A drive reached the end (`DriveEpisode.reached_end`) when the robot's own end test stopped it — its odometry
within the planner's goal tolerance of the path's end — and the TRUE position of P was then within this many goal
tolerances of the end: the stop's own tolerance, plus the same tolerance again for the odometry's error (odometry a
millimetre off the truth must not decide a drive that stops at the edge of the goal; odometry far off must fail it)."""

DRIVE_ODOMETRY_METRICS = ("rms_cross_track_odom_m", "odometry_drift_end_m", "odometry_drift_max_m")
"""What `drive_metrics` reports beside the truth's numbers: the cross-track RMS of the odometry poses (the path the
robot believes it drove), and the distance between odometry and truth at the drive's last row and its largest [m]."""


def odometry_drift(ep) -> np.ndarray:
    """Distance between the odometry and the true position of P [m] at each row of a drive (or velocity episode)."""
    true = np.asarray(ep.pose, dtype=float).reshape(-1, 3)[:, :2]
    odom = np.asarray(ep.pose_odom, dtype=float).reshape(-1, 3)[:, :2]
    return np.hypot(true[:, 0] - odom[:, 0], true[:, 1] - odom[:, 1])


def drive_metrics(ep, path: np.ndarray) -> dict:
    """Cross-track (RMS, max), overshoot after corners (only for a path with one), completion, peak torque
    and the failure, if any, of a drive (`wmr_sim.tasks.episodes.DriveEpisode`) on the reference `path`.

    Judged on the truth: cross-track and overshoot are measured on the TRUE positions of P (`DriveEpisode.pose`),
    and ``reached_end`` is the episode's, which says whether the true position reached the path's end (the
    controllers, which see odometry, decide where to stop: `TRUE_END_TOLERANCE`). Beside them, what odometry made of
    it (`DRIVE_ODOMETRY_METRICS`): ``rms_cross_track_odom_m``, the cross-track RMS of the odometry poses, and
    ``odometry_drift_end_m``, ``odometry_drift_max_m``, the distance between odometry and truth at the last row and
    its largest (`odometry_drift`). All over the rows, the states the controllers acted on."""
    xy = ep.pose[:, :2]
    ct = cross_track(xy, path) if len(xy) else np.array([np.nan])
    odom = np.asarray(ep.pose_odom, dtype=float).reshape(-1, 3)[:, :2]
    ct_odom = cross_track(odom, path) if len(odom) and np.isfinite(odom).all() else np.array([np.nan])
    drift = odometry_drift(ep) if len(xy) else np.array([np.nan])
    out = {
        "rms_cross_track_m": rms(ct),
        "max_cross_track_m": float(ct.max()),
        "completion_s": ep.completion_s,
        "reached_end": ep.reached_end,
        "peak_torque_nm": float(np.abs(ep.torque).max()) if len(ep.torque) else float("nan"),
        "rms_cross_track_odom_m": rms(ct_odom),
        "odometry_drift_end_m": float(drift[-1]),
        "odometry_drift_max_m": float(drift.max()),
    }
    found = corners(path)
    if found:
        out["overshoot_m"] = overshoot(xy, path, found=found)
    if ep.failure:
        out["failure"] = ep.failure
    return out


CONSTRAINT_METRICS = (
    "torque_limit_violations",
    "torque_limit_fraction",
    "wheel_speed_violations",
    "wheel_speed_fraction",
    "lateral_accel_violations",
    "lateral_accel_fraction",
)
"""What `constraint_metrics` returns: steps that break each limit, and their share of the episode."""


def constraint_metrics(ep, limits, *, r: float, b: float) -> dict:
    """Steps of an episode that break each limit of `limits` (`wmr_sim.settings.ConstraintSettings`): a torque
    requested beyond the limit (before the motors saturate), a rear wheel faster than the wheel-speed limit
    (φ̇ = (v ∓ bω)/r from ground truth), a lateral acceleration |v ω| beyond its limit. Counts and fractions."""
    R = np.asarray(ep.R_true, dtype=float).reshape(-1, 2)
    req = np.asarray(getattr(ep, "torque_requested", np.zeros((0, 2))), dtype=float).reshape(-1, 2)
    n = max(1, len(R))
    v, w = R[:, 0], R[:, 1]
    checks = {
        "torque_limit": np.abs(req).max(axis=1) > limits.torque_limit + 1e-9 if len(req) else np.zeros(0, bool),
        "wheel_speed": np.maximum(np.abs(v - b * w), np.abs(v + b * w)) / r > limits.wheel_speed_limit,
        "lateral_accel": np.abs(v * w) > limits.lateral_accel_limit,
    }
    out = {}
    for name, bad in checks.items():
        out[f"{name}_violations"] = int(np.count_nonzero(bad))
        out[f"{name}_fraction"] = float(np.count_nonzero(bad)) / n
    return out


@dataclass(frozen=True)
class ConstraintSettings:
    """Limits an episode is checked against (`wmr_sim.tasks.metrics.constraint_metrics`): violations are counted, never
    enforced — how often a controller asks for more than the robot should give."""

    torque_limit: float = 40.0
    """|τ| a controller may request per wheel [N m] (the motors' saturation; a request beyond it is a violation)."""
    wheel_speed_limit: float = 12.0
    """|φ̇| per rear wheel [rad/s] (12 rad/s: 1.5 m/s at r = 0.125 m)."""
    lateral_accel_limit: float = 1.0
    """|v ω| [m/s²] (comfort and the tip-over margin in turns)."""

    def __post_init__(self) -> None:
        for name in ("torque_limit", "wheel_speed_limit", "lateral_accel_limit"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not 0 < v <= 1e6:
                raise ValueError(f"constraints.{name} must be a number in (0, 1e6], got {v!r}")
