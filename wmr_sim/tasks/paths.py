"""Reference paths of the paper's section 4 and paths from CSV files.

Sampling (docs/design.md §2: the paper gives i = 1..1000 without units): x(i) = 0.01·i m, so each
sampled path spans 10 m of x in 1000 points.

- ``cosine``  eq. (29): y(i) = cos(33π x(i) / 1000)
- ``decaying_sine``  eq. (30): y(i) = 1.1 sin(7π x(i) / 26) e^{−0.35 x(i)}
- ``right_turn``: 3 m straight along +x, a 90° right corner, 3 m straight along −y (Fig. 11; the paper
  draws it without giving lengths)
- any CSV of ``x,y`` waypoints (`load_csv`: UTF-8, an optional header line; exactly two numbers a row;
  within ±`MAX_COORD` m, `MIN_LENGTH` to `MAX_LENGTH` m long — anything else is refused, never misread)
"""

from __future__ import annotations

import codecs
import math
import re
from pathlib import Path

import numpy as np

N_POINTS = 1000
X_STEP = 0.01
"""x(i) = X_STEP · i [m] for the sampled paths."""
RIGHT_TURN_LEG = 3.0
"""Length of each straight of the right-turn path [m]."""
MAX_COORD = 1e4
"""Largest |x| or |y| of a waypoint [m]: 10 km, generous for this robot (a path beyond it would run for days)."""
MIN_LENGTH = 0.1
"""Shortest path that can be driven [m] (its time limit is proportional to its length)."""
MAX_LENGTH = 1e4
"""Longest path [m]: 10 km, at planner.v_ref 0.3 m/s ~9 h of simulated driving (~1.7 M control steps, hours of wall
time and GBs of per-step arrays); the built-in paths are ~10 m. A longer study is several paths."""
MAX_WAYPOINTS = 200_000
"""Most waypoints of a path (the built-ins have 1000; the planner works on every segment)."""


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


_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
"""A decimal number as `repr(float)` writes it, ASCII only (no ``1_000``, no other scripts' digits)."""


def _show(line: str, limit: int = 80) -> str:
    """`line` quoted on one line, cut to about `limit` characters."""
    return repr(line) if len(line) <= limit else repr(line[:limit]) + "..."


def _numeric(cell: str) -> bool:
    """Whether `cell` (quoted or not) reads as a number of any kind, nan and inf included: no header's name."""
    try:
        float(cell.strip('"'))
    except ValueError:
        return False
    return True


def _number(cell: str) -> float | None:
    """A data cell's number: a decimal (`_NUMBER`), or nan/inf (refused by the caller); None if neither."""
    if _NUMBER.fullmatch(cell):
        return float(cell)
    try:
        v = float(cell)
    except ValueError:
        return None
    return None if math.isfinite(v) else v


def check_points(points, *, source: str = "the path") -> np.ndarray:
    """`points` as an (N, 2) float array of waypoints, or a ValueError naming `source`: at least 2 finite
    points (at most `MAX_WAYPOINTS`), all within ±`MAX_COORD` m, not all the same, and `MIN_LENGTH` to
    `MAX_LENGTH` m long."""
    try:
        pts = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{source}: expected an (N, 2) array of x,y waypoints") from None
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"{source}: expected an (N, 2) array of x,y waypoints, got shape {pts.shape}")
    if len(pts) < 2:
        raise ValueError(f"{source} holds {len(pts)} waypoint(s); a path needs at least 2")
    if len(pts) > MAX_WAYPOINTS:
        raise ValueError(f"{source} holds {len(pts)} waypoints; a path may have at most {MAX_WAYPOINTS}")
    bad = np.flatnonzero(~np.isfinite(pts).all(axis=1))
    if len(bad):
        raise ValueError(f"{source}: waypoint {bad[0]} {tuple(pts[bad[0]].tolist())} is not finite")
    far = np.flatnonzero((np.abs(pts) > MAX_COORD).any(axis=1))
    if len(far):
        raise ValueError(
            f"{source}: waypoint {far[0]} {tuple(pts[far[0]].tolist())} lies beyond ±{MAX_COORD:g} m "
            f"(waypoints must lie within {MAX_COORD:g} m of the origin in x and y)"
        )
    if not (np.abs(pts - pts[0]) > 0).any():
        raise ValueError(f"{source}: all {len(pts)} waypoints are the same point; a path needs at least 2 distinct")
    length = float(np.hypot(*np.diff(pts, axis=0).T).sum())
    if length < MIN_LENGTH:
        raise ValueError(f"{source}: the path is {length:.3g} m long; a path needs at least {MIN_LENGTH:g} m to drive")
    if length > MAX_LENGTH:
        raise ValueError(
            f"{source}: the path is {length:.4g} m long; a path may be at most {MAX_LENGTH:g} m (split a longer study "
            "into several paths)"
        )
    return pts


def text_lines(p: Path, src: str) -> list[str]:
    """The lines of a UTF-8 text file (a byte-order mark allowed; LF, CRLF or CR), or a ValueError naming the line
    of the first byte that is not UTF-8 (`src`: the file as a message names it). Path and pattern files alike."""
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise ValueError(f"{src}: cannot read the file: {exc.strerror or exc}") from None
    bom = len(codecs.BOM_UTF8) if data.startswith(codecs.BOM_UTF8) else 0
    try:
        text = data[bom:].decode("utf-8")
    except UnicodeDecodeError as exc:
        at = bom + exc.start
        line_no = data[:at].count(b"\n") + 1
        raise ValueError(
            f"{src} line {line_no}: not UTF-8 text at byte offset {at} ({data[at : at + 1]!r}); save the file as UTF-8"
        ) from None
    return text.replace("\r\n", "\n").replace("\r", "\n").split("\n")


def load_csv(path: str | Path) -> np.ndarray:
    """x,y waypoints from a CSV file, read exactly or refused with a ValueError naming the file and line.

    The file is UTF-8 (a byte-order mark is allowed); LF, CRLF or CR line endings; blank lines and lines
    starting with ``#`` are skipped. The first other line is a header, and skipped, if none of its cells is a
    number (e.g. ``x,y``; a header ``y,x`` is refused: the columns are read as x, y). Every other line holds
    exactly two comma-separated numbers, x and y [m] (spaces around them allowed); the points then pass
    `check_points` (2 to `MAX_WAYPOINTS`, finite, within ±`MAX_COORD` m, not all the same, `MIN_LENGTH` to
    `MAX_LENGTH` m long).
    """
    p = Path(path)
    src = repr(str(p))
    if not p.is_file():
        raise FileNotFoundError(f"path file not found: {src}")
    rows: list[list[float]] = []
    header = None
    first = True
    for k, raw in enumerate(text_lines(p, src), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        cells = [c.strip() for c in line.split(",")]
        if len(cells) != 2:
            raise ValueError(
                f"{src} line {k}: {len(cells)} column(s) in {_show(line)}; "
                "expected exactly 2, x,y (nothing else is read)"
            )
        if first and all(c.strip('"') and not _numeric(c) for c in cells):
            names = [c.strip('"').strip().lower() for c in cells]
            if names == ["y", "x"]:
                raise ValueError(f"{src} line {k}: header {_show(line)} names y first; the columns are read as x,y")
            header, first = line, False
            continue
        x, y = (_number(c) for c in cells)
        if x is None or y is None:
            hint = " (only a first line with no numbers, a header, is skipped)" if first else ""
            raise ValueError(f"{src} line {k}: expected two numbers x,y, got {_show(line)}{hint}")
        if not (math.isfinite(x) and math.isfinite(y)):  # nan, inf, 1e999
            raise ValueError(f"{src} line {k}: expected two finite numbers x,y, got {_show(line)}")
        if abs(x) > MAX_COORD or abs(y) > MAX_COORD:
            raise ValueError(
                f"{src} line {k}: {_show(line)} lies beyond ±{MAX_COORD:g} m "
                f"(waypoints must lie within {MAX_COORD:g} m of the origin in x and y)"
            )
        rows.append([x, y])
        first = False
        if len(rows) > MAX_WAYPOINTS:  # refused while reading: a huge file is not read whole first
            raise ValueError(
                f"{src} holds more than {MAX_WAYPOINTS} waypoints; a path may have at most {MAX_WAYPOINTS}"
            )
    if len(rows) < 2:
        skipped = f" (header {_show(header)} skipped)" if header is not None else ""
        raise ValueError(f"{src} holds {len(rows)} waypoint(s){skipped}; a path needs at least 2")
    return check_points(np.array(rows), source=src)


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
