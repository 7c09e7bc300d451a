"""`wmr plot RUN_A RUN_B … --out FILE.png`: runs of one kind drawn over each other, each labelled by what differs
between their settings.

- ``velocity-test`` runs: v and ω over time, each distinct reference in black (`wmr_sim.io.figures.overlay_velocity`);
- ``drive`` runs: the driven paths of P (ground truth) with the reference path (`overlay_paths`);
- ``train`` runs: the learning curves, RMS v and ω per cycle (`overlay_curves`).

A run's kind is the command that made it (``run.json``'s ``made_by.argv[0]``; without one, the tables of its
config.toml). A label is every setting whose value is not the same in all the runs (their config.toml tables
flattened to ``table.key``: ``plant.mismatches=['delay']`` beside ``plant.mismatches=[]``), the run folder's name
where nothing differs (or two runs' labels would be the same).
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np

from wmr_sim.settings import ConfigError

KINDS = ("velocity-test", "drive", "train")
"""The run kinds `plot` overlays."""
RUN_TABLES = {"velocity_test": "velocity-test", "drive_run": "drive"}
"""A config.toml table only a run of that kind writes (its checkpoint, loop, pattern or posture)."""
MAX_KEYS = 3
"""The most settings one label names (the rest: "+k more")."""


def flat_config(run_dir: str | Path) -> dict[str, object]:
    """A run's config.toml as ``{"table.key": value}`` (nested tables joined with dots); {} where it has none."""
    f = Path(run_dir) / "config.toml"
    try:
        raw = tomllib.loads(f.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return {}
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{str(f)!r} cannot be read as TOML: {exc}") from None
    return flat_config_of(raw)


def flat_config_of(raw: dict) -> dict[str, object]:
    """Settings tables as ``{"table.key": value}`` (`flat_config`)."""
    out: dict[str, object] = {}

    def walk(prefix: str, table: dict) -> None:
        for k, v in table.items():
            if isinstance(v, dict):
                walk(f"{prefix}{k}.", v)
            else:
                out[f"{prefix}{k}"] = v

    walk("", raw)
    return out


def show(value: object) -> str:
    """A setting's value in a label: a string as it is, anything else as Python writes it (``['delay']``)."""
    if value is None:
        return "unset"
    return value if isinstance(value, str) and value else repr(value)


def differing(configs: list[dict[str, object]]) -> list[str]:
    """The keys whose value is not the same in every config (a key one of them lacks counts), in first-seen order."""
    keys = list(dict.fromkeys(k for c in configs for k in c))
    missing = object()
    return [k for k in keys if len({repr(c.get(k, missing)) for c in configs}) > 1]


def labels(configs: list[dict[str, object]], names: list[str]) -> list[str]:
    """Each run's label: ``key=value`` for every key of `differing` (at most `MAX_KEYS`, then "+k more"), or its name
    (`names`: the run folders) where none differs; a name is added to labels that would otherwise repeat."""
    keys = differing(configs)
    out = []
    for c, name in zip(configs, names, strict=True):
        parts = [f"{k}={show(c.get(k))}" for k in keys[:MAX_KEYS]]
        if len(keys) > MAX_KEYS:
            parts.append(f"+{len(keys) - MAX_KEYS} more")
        out.append(", ".join(parts) or name)
    out = [f"{lab} ({n})" if out.count(lab) > 1 and lab != n else lab for lab, n in zip(out, names, strict=True)]
    return [f"{lab} [{i + 1}]" if out.count(lab) > 1 else lab for i, lab in enumerate(out)]  # one run given twice


def run_kind(run_dir: str | Path) -> str:
    """The command that made a run (``run.json``), or what its config.toml's own tables say; "" where neither does."""
    run_dir = Path(run_dir)
    try:
        argv = json.loads((run_dir / "run.json").read_text(encoding="utf-8"))["made_by"]["argv"]
        if argv and isinstance(argv[0], str):
            return argv[0]
    except (OSError, ValueError, KeyError, TypeError, IndexError):
        pass
    tables = {k.split(".", 1)[0] for k in flat_config(run_dir)}
    found = [kind for table, kind in RUN_TABLES.items() if table in tables]
    if found:
        return found[0]
    return "train" if (run_dir / "checkpoint").is_dir() and "train" in tables else ""


def check_runs(run_dirs: list[str | Path]) -> str:
    """The one kind of `run_dirs` (at least two, each a directory), refused (ConfigError, one line) otherwise."""
    if len(run_dirs) < 2:
        raise ConfigError("give two or more run directories to overlay (wmr plot RUN_A RUN_B ... --out FILE.png)")
    for d in run_dirs:
        if not Path(d).is_dir():
            raise ConfigError(f"{str(d)!r} is not a run directory")
    kinds = [run_kind(d) for d in run_dirs]
    if len(set(kinds)) > 1:
        each = ", ".join(f"{Path(d).name}: {k or 'unknown'}" for d, k in zip(run_dirs, kinds, strict=True))
        raise ConfigError(f"the runs are of different kinds ({each}): overlay runs of one kind")
    if kinds[0] not in KINDS:
        raise ConfigError(f"wmr plot overlays {', '.join(KINDS)} runs; {str(run_dirs[0])!r} is {kinds[0] or 'neither'}")
    return kinds[0]


def _arrays(run_dir: Path, keys: tuple[str, ...]) -> dict[str, np.ndarray]:
    f = run_dir / "trajectories.npz"
    try:
        with np.load(f, allow_pickle=False) as z:
            return {k: np.asarray(z[k]) for k in keys}
    except (OSError, ValueError, KeyError) as exc:
        raise ConfigError(f"{str(f)!r} holds no {', '.join(keys)} ({type(exc).__name__}: {exc})") from None


def _curves(run_dir: Path) -> tuple[list[float], list[float]]:
    f = run_dir / "metrics.json"
    try:
        m = json.loads(f.read_text(encoding="utf-8"))
        return list(m["train.rms_v_by_cycle"]), list(m["train.rms_w_by_cycle"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"{str(f)!r} holds no learning curve ({type(exc).__name__}: {exc})") from None


def plot(run_dirs: list[str | Path], out: str | Path) -> tuple[Path, list[str]]:
    """Overlay `run_dirs` (one kind, `check_runs`) into the PNG `out`; returns it and the labels."""
    from wmr_sim.io import figures
    from wmr_sim.studies.run_figures import run_dt

    kind = check_runs(run_dirs)
    out = Path(out)
    if out.suffix.lower() != ".png":
        raise ConfigError(f"--out {str(out)!r}: the overlay is a PNG (FILE.png)")
    dirs = [Path(d) for d in run_dirs]
    labs = labels([flat_config(d) for d in dirs], [d.resolve().name for d in dirs])
    title = f"{kind}: {len(dirs)} runs"
    if kind == "velocity-test":
        traces = {}
        for d, lab in zip(dirs, labs, strict=True):
            a = _arrays(d, ("R_d", "R_true"))
            traces[lab] = (np.arange(len(a["R_d"])) * run_dt(d), a["R_d"], a["R_true"])
        figures.overlay_velocity(traces, out, title=title)
    elif kind == "drive":
        drives = {}
        for d, lab in zip(dirs, labs, strict=True):
            a = _arrays(d, ("path", "pose"))
            drives[lab] = (a["path"], a["pose"])
        figures.overlay_paths(drives, out, title=title)
    else:
        figures.overlay_curves({lab: _curves(d) for d, lab in zip(dirs, labs, strict=True)}, out, title=title)
    return out, labs
