"""Reference paths of the paper's section 4 and paths from CSV files.

Sampling (docs/design.md §2: the paper gives i = 1..1000 without units): x(i) = 0.01·i m, so each
sampled path spans 10 m of x in 1000 points.

- ``cosine``  eq. (29): y(i) = cos(33π x(i) / 1000)
- ``decaying_sine``  eq. (30): y(i) = 1.1 sin(7π x(i) / 26) e^{−0.35 x(i)}
- ``right_turn``: 3 m straight along +x, a 90° right corner, 3 m straight along −y (Fig. 11; the paper
  draws it without giving lengths)
- any CSV of ``x,y`` waypoints (a header line is allowed)
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

N_POINTS = 1000
X_STEP = 0.01
"""x(i) = X_STEP · i [m] for the sampled paths."""
RIGHT_TURN_LEG = 3.0
"""Length of each straight of the right-turn path [m]."""


def cosine() -> np.ndarray:
    """Eq. (29): y = cos(33π x / 1000), x(i) = 0.01 i, i = 1..1000."""
    x = X_STEP * np.arange(1, N_POINTS + 1)
    return np.column_stack([x, np.cos(33.0 * np.pi * x / 1000.0)])


def decaying_sine() -> np.ndarray:
    """Eq. (30): y = 1.1 sin(7π x / 26) e^{−0.35 x}, x(i) = 0.01 i, i = 1..1000."""
    x = X_STEP * np.arange(1, N_POINTS + 1)
    return np.column_stack([x, 1.1 * np.sin(7.0 * np.pi * x / 26.0) * np.exp(-0.35 * x)])


def right_turn(leg: float = RIGHT_TURN_LEG) -> np.ndarray:
    """Straight along +x, a 90° right corner, straight along −y: three waypoints."""
    return np.array([[0.0, 0.0], [leg, 0.0], [leg, -leg]])


BUILTIN = {
    "cosine": cosine,
    "eq29": cosine,
    "decaying_sine": decaying_sine,
    "eq30": decaying_sine,
    "right_turn": right_turn,
}
"""Built-in paths by name."""


def load_csv(path: str | Path) -> np.ndarray:
    """x,y waypoints from a CSV file (an optional header line; at least two finite points)."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"path file not found: {str(p)!r}")
    rows = []
    for k, line in enumerate(p.read_text().splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = [c.strip() for c in line.split(",")]
        try:
            vals = [float(c) for c in parts[:2]]
        except ValueError:
            if not rows:  # a header
                continue
            raise ValueError(f"{str(p)!r} line {k}: expected 'x,y' numbers, got {line!r}") from None
        if len(parts) < 2 or not all(math.isfinite(v) for v in vals):
            raise ValueError(f"{str(p)!r} line {k}: expected two finite numbers 'x,y', got {line!r}")
        rows.append(vals)
    if len(rows) < 2:
        raise ValueError(f"{str(p)!r} holds {len(rows)} waypoint(s); a path needs at least 2")
    pts = np.array(rows)
    if not (np.abs(pts - pts[0]) > 0).any():
        raise ValueError(f"{str(p)!r}: all {len(rows)} waypoints are the same point; a path needs at least 2 distinct")
    return pts


def get(name_or_file: str) -> np.ndarray:
    """A built-in path by name, or the waypoints of a CSV file."""
    if name_or_file in BUILTIN:
        return BUILTIN[name_or_file]()
    if name_or_file.endswith(".csv") or Path(name_or_file).exists():
        return load_csv(name_or_file)
    raise ValueError(f"unknown path {name_or_file!r}: use one of {sorted(BUILTIN)} or a .csv file of x,y waypoints")


def start_pose(points: np.ndarray, *, heading: float | None = None) -> tuple[float, float, float]:
    """The pose at the path's first point, facing along its first segment (or `heading` if given)."""
    p0 = points[0]
    moved = np.flatnonzero((np.asarray(points) != p0).any(axis=1))  # the first point that differs from p0
    p1 = points[moved[0]] if len(moved) else p0
    th = math.atan2(p1[1] - p0[1], p1[0] - p0[0]) if heading is None else heading
    return float(p0[0]), float(p0[1]), th


def rotate(points: np.ndarray, angle: float) -> np.ndarray:
    """The path rotated by `angle` [rad] about its first point."""
    c, s = math.cos(angle), math.sin(angle)
    d = points - points[0]
    return points[0] + d @ np.array([[c, s], [-s, c]])
