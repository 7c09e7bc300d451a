"""Tracking metrics (DESIGN.md section 4): RMS error, the one-step-lag floor, settled RMS."""

from __future__ import annotations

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
