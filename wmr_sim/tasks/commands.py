"""The velocity-command sequences of the paper's section 4.

- eq. (27): the supervised-drive pattern, 1000 steps, fed to the VNC for 500 training cycles;
- eq. (28): the velocity test after training (ramps, holds and one jump), 1000 steps.

Each function returns an array of shape (1000, 2): column 0 is v_d [m/s], column 1 is ω_d [rad/s];
row i−1 holds step i of the paper (i = 1..1000).

A pattern of your own is an (N, 2) array or a file (`load_pattern`: .npy, or a CSV of v_d,w_d rows, or t,v_d,w_d
rows held onto the control period), checked by `check_commands`: finite, within the robot's top speed (`V_MAX`,
`W_MAX`), at most `MAX_STEPS` steps.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from wmr_sim.params import TABLE1
from wmr_sim.plant.config import PlantConfig
from wmr_sim.tasks.paths import _number, _numeric, _show, text_lines

N_STEPS = 1000


def supervised_drive() -> np.ndarray:
    """Eq. (27): v_d(i) = 0.5[cos(6π(i−1)/1000 + π) + 1] e^{−0.001 i},
    ω_d(i) = [cos(6π(i−1)/1000 + π) + 1] sin((i−1)/40), i = 1..1000."""
    i = np.arange(1, N_STEPS + 1, dtype=float)
    bump = np.cos(6.0 * np.pi * (i - 1.0) / 1000.0 + np.pi) + 1.0
    v = 0.5 * bump * np.exp(-0.001 * i)
    w = bump * np.sin((i - 1.0) / 40.0)
    return np.column_stack((v, w))


def velocity_test() -> np.ndarray:
    """Eq. (28): the piecewise velocity pattern (v_t2, ω_t2), i = 1..1000."""
    i = np.arange(1, N_STEPS + 1, dtype=float)
    v = np.select(
        [i <= 300, i <= 600, i <= 700, i <= 900],
        [0.002 * i, 0.6, 1.0, 3.1 - 0.003 * i],
        default=0.4,
    )
    w = np.select(
        [i <= 300, i <= 600, i <= 700, i <= 900],
        [-0.002 * i, -0.6, -1.0, 0.003 * i - 3.1],
        default=-0.4,
    )
    return np.column_stack((v, w))


PATTERNS = {"eq27": supervised_drive, "eq28": velocity_test}
"""Command patterns by name."""


# ------------------------------------------------------------------------------------ patterns from files
_NOMINAL_PLANT = PlantConfig()
WHEEL_RATE_TOP = (_NOMINAL_PLANT.torque_limit - _NOMINAL_PLANT.wheel_frictionloss) / _NOMINAL_PLANT.wheel_damping
"""The nominal robot's top wheel rate [rad/s], ≈ 2000: where the motor's torque limit (40 N m) is all spent on its
bearing's friction and viscous damping (0.05 N m + 0.02 N m s/rad · φ̇) — the plant models no back-EMF, so this
is the only speed the motors cannot exceed."""
V_MAX = TABLE1.r * WHEEL_RATE_TOP
"""Largest |v_d| a pattern may ask [m/s]: both wheels at the top rate, r · `WHEEL_RATE_TOP` ≈ 250 m/s (eq. (28)
peaks at 1 m/s). A command beyond it asks what the robot cannot do, and its error overflows the metrics."""
W_MAX = V_MAX / TABLE1.b
"""Largest |ω_d| a pattern may ask [rad/s]: the wheels at ± the top rate, r · `WHEEL_RATE_TOP` / b ≈ 942 rad/s."""
MAX_STEPS = 1_000_000
"""Most control steps of a pattern: 1000 × eq. (28), ~5.6 h of simulated time at Δ = 20 ms (hours of wall time and
GBs of per-step arrays); a longer study is several patterns."""

COLUMNS = {"t": ("t", "time"), "v_d": ("v_d", "v"), "w_d": ("w_d", "ω_d", "omega_d", "w", "ω", "omega")}
"""A pattern CSV's columns and the header names each may have (case ignored)."""
LIMITS = {"v_d": (V_MAX, "m/s"), "w_d": (W_MAX, "rad/s")}
"""Each command column's bound (±) and unit."""


def _out_of_range(name: str, value: float) -> str | None:
    """Why a command `value` of column `name` is refused (not finite, beyond ±`LIMITS`), or None."""
    if not math.isfinite(value):
        return f"{value} is not finite"
    hi, unit = LIMITS[name]
    if abs(value) > hi:
        return (
            f"{value:g} {unit} is outside the allowed range [{-hi:.4g}, {hi:.4g}] {unit} (the robot's top speed: "
            "its motors' torque limit against the bearings' damping)"
        )
    return None


def check_commands(commands, *, source: str = "the pattern") -> np.ndarray:
    """`commands` as an (N, 2) float array of (v_d [m/s], ω_d [rad/s]), 1 ≤ N ≤ `MAX_STEPS`, or a ValueError naming
    `source`, the row (from 0) and column of the first value that is not finite or beyond ±`V_MAX` / ±`W_MAX`."""
    try:
        arr = np.asarray(commands, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{source}: expected an (N, 2) array of commands v_d,w_d") from None
    if arr.ndim != 2 or arr.shape[1] != 2 or not 1 <= len(arr) <= MAX_STEPS:
        raise ValueError(
            f"{source}: expected an (N, 2) array of commands v_d,w_d with 1 <= N <= {MAX_STEPS}, got shape {arr.shape}"
        )
    hi = np.array([V_MAX, W_MAX])
    bad = np.argwhere(~(np.abs(arr) <= hi))  # nan compares False: refused with the rest
    if len(bad):
        i, j = bad[0]
        name = ("v_d", "w_d")[j]
        raise ValueError(f"{source} row {i}, column {j} ({name}): {_out_of_range(name, float(arr[i, j]))}")
    return arr


def _header(cells: list[str], src: str, k: int) -> tuple[str, ...]:
    """The columns a header line names: (v_d, w_d) or (t, v_d, w_d), each by any of its `COLUMNS` names."""
    names = [c.strip('"').strip().lower() for c in cells]
    known = {alias: col for col, aliases in COLUMNS.items() for alias in aliases}
    cols = tuple(known.get(n, "?") for n in names)
    if cols not in (("v_d", "w_d"), ("t", "v_d", "w_d")):
        raise ValueError(
            f"{src} line {k}: header {_show(','.join(cells))} is not v_d,w_d or t,v_d,w_d (also read: "
            f"{', '.join(a for a in known if a not in COLUMNS)}); the columns are read in that order"
        )
    return cols


def _row(cells: list[str], cols: tuple[str, ...], src: str, k: int, line: str) -> list[float]:
    """One data line's numbers, each checked (`_out_of_range` for the commands, finite for the time)."""
    if len(cells) != len(cols):
        need = "" if len(cols) == 3 else "; a time column needs the header t,v_d,w_d"
        raise ValueError(
            f"{src} line {k}: {len(cells)} column(s) in {_show(line)}; expected {len(cols)}, {','.join(cols)}{need}"
        )
    values = [_number(c) for c in cells]
    if any(v is None for v in values):
        raise ValueError(f"{src} line {k}: expected numbers {','.join(cols)}, got {_show(line)}")
    for name, v in zip(cols, values, strict=True):
        why = (None if math.isfinite(v) else f"{v} is not finite") if name == "t" else _out_of_range(name, v)
        if why:
            raise ValueError(f"{src} line {k}, column {name}: {why}")
    return values


def _read_csv(p: Path, src: str) -> tuple[tuple[str, ...], np.ndarray, list[int]]:
    """A pattern CSV's columns, its rows (one per data line) and each row's line number."""
    cols: tuple[str, ...] | None = None
    rows: list[list[float]] = []
    line_nos: list[int] = []
    for k, raw in enumerate(text_lines(p, src), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        cells = [c.strip() for c in line.split(",")]
        if cols is None and all(c.strip('"') and not _numeric(c) for c in cells):
            cols = _header(cells, src, k)
            continue
        cols = cols or ("v_d", "w_d")
        rows.append(_row(cells, cols, src, k, line))
        line_nos.append(k)
        if len(rows) > MAX_STEPS:  # refused while reading: a huge file is not read whole first
            raise ValueError(f"{src} holds more than {MAX_STEPS} rows; a pattern may have at most {MAX_STEPS} steps")
    if not rows:
        raise ValueError(f"{src} holds no commands: expected rows v_d,w_d (or t,v_d,w_d under that header)")
    return cols, np.array(rows), line_nos


def hold(times, commands, dt: float, *, source: str = "the pattern", lines=None) -> np.ndarray:
    """Commands given at `times` [s] resampled onto the control period `dt` by zero-order hold: control step n (at
    t_0 + n Δ) takes the last row at or before it, each row holding until the next, as a loop holds R_d(n) over a
    step. The steps run from the first row's time to the first control instant at or after the last row's, so
    the last row is held for one step. Times must be finite and increase (a ValueError names the row, or its line
    of `lines`); rows closer than Δ are sampled, not averaged."""
    t = np.asarray(times, dtype=float)
    if t.ndim != 1 or len(t) < 1 or len(t) != len(commands):
        raise ValueError(f"{source}: expected one time per command row, got {t.shape} times for {len(commands)} rows")
    where = (lambda i: f"line {lines[i]}") if lines is not None else (lambda i: f"row {i}")
    bad = np.flatnonzero(~np.isfinite(t))
    if len(bad):
        raise ValueError(f"{source} {where(bad[0])}, column t: {t[bad[0]]} is not finite")
    with np.errstate(over="ignore"):  # a difference past the largest float is inf: still an increase
        back = np.flatnonzero(~(np.diff(t) > 0))
    if len(back):
        i = back[0] + 1
        raise ValueError(
            f"{source} {where(i)}, column t: {t[i]:g} s is not after {where(i - 1)}'s {t[i - 1]:g} s; times must "
            "increase"
        )
    with np.errstate(over="ignore"):
        rel = t - t[0]
    span = (MAX_STEPS - 1) * dt  # the last control instant a pattern may reach
    far = np.flatnonzero(~(rel <= span))  # an overflow to inf included: refused, not rounded to a step count
    if len(far):
        i = far[0]
        raise ValueError(
            f"{source} {where(i)}, column t: {t[i]:g} s is {rel[i]:g} s after the first row's {t[0]:g} s; a pattern "
            f"may span at most {span:g} s ({MAX_STEPS} control steps of {dt:g} s)"
        )
    n = math.ceil(rel[-1] / dt - 1e-9) + 1
    if n > MAX_STEPS:
        raise ValueError(
            f"{source} spans {rel[-1]:g} s, {n} control steps of {dt:g} s; a pattern may have at most {MAX_STEPS} steps"
        )
    idx = np.searchsorted(rel, np.arange(n) * dt + 1e-9 * dt, side="right") - 1
    return np.asarray(commands, dtype=float)[idx]


def load_pattern(path: str | Path, *, dt: float) -> np.ndarray:
    """(v_d, ω_d) commands, one row per control step of `dt` [s], from a pattern file, read exactly or refused with a
    ValueError naming the file, line (row) and column.

    ``.npy``: an (N, 2) array, one row per step. ``.csv``: UTF-8 (a byte-order mark allowed), blank lines and
    lines starting with ``#`` skipped; an optional header (a first line without numbers) ``v_d,w_d`` — or
    ``t,v_d,w_d``, a time column [s]: the rows are then held onto Δ by `hold` (zero-order hold) —; without one, two
    numbers a line, v_d and ω_d, one per step. Every command lies within ±`V_MAX` m/s, ±`W_MAX` rad/s
    (`check_commands`), at most `MAX_STEPS` steps.
    """
    p = Path(path)
    src = repr(str(p))
    if not p.is_file():
        raise FileNotFoundError(f"pattern file not found: {src}")
    if p.suffix.lower() == ".npy":
        try:
            arr = np.load(p, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise ValueError(f"{src}: not a NumPy .npy array of numbers ({exc})") from None
        return check_commands(arr, source=src)
    if p.suffix.lower() != ".csv":
        raise ValueError(f"{src}: a pattern file is a .csv or .npy file")
    cols, rows, lines = _read_csv(p, src)
    if cols[0] == "t":
        rows = hold(rows[:, 0], rows[:, 1:], dt, source=src, lines=lines)
    return check_commands(rows, source=src)
