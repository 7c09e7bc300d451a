"""The figures a single run writes into its ``figures/`` after its episode (never inside the loop):

- ``wmr velocity-test``: ``velocity_test.png`` — v and ω against the reference over time, the wheel torques, the
  steps the settled RMS leaves out (`wmr_sim.tasks.metrics.settled_mask`: `SETTLE_SKIP` steps after each jump of the
  command) shaded;
- ``wmr train``: ``learning_curve.png`` — the per-cycle eq. (27) RMS v and ω with the one-step-lag floors as lines,
  and ``last_cycle.png`` — the last cycle kept in full (``trajectories.npz``) as the velocity test's figure;
- ``wmr drive``: ``drive.png`` (`wmr_sim.studies.experiments.drive`).

Each is drawn from what the run wrote (``metrics.json``, ``trajectories.npz``, ``config.toml``), so `wmr report` can
draw them for a run made before they existed. matplotlib is imported only where a figure is drawn.
"""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import numpy as np

from wmr_sim.plant.config import PlantConfig
from wmr_sim.tasks.metrics import SETTLE_SKIP, settled_mask


def run_dt(run_dir: str | Path) -> float:
    """The control period of a run (its config.toml's ``[plant] dt``; the default where it says none)."""
    try:
        cfg = tomllib.loads((Path(run_dir) / "config.toml").read_text(encoding="utf-8"))
        return float(cfg["plant"]["dt"])
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, KeyError, TypeError, ValueError):
        return PlantConfig().dt


def velocity_test(into: Path, arrays: dict, dt: float, *, title: str, name: str = "velocity_test.png") -> Path:
    """`into`/`name`: one velocity episode's arrays (``R_d``, ``R_true``, ``torque``) over time, the transients after
    each jump of the command shaded (what ``rms_*_settled`` leaves out)."""
    from wmr_sim.io import figures

    R_d = np.asarray(arrays["R_d"], dtype=float)
    t = np.arange(len(R_d)) * dt
    unsettled = ~settled_mask(R_d, skip=SETTLE_SKIP)
    R, torque = np.asarray(arrays["R_true"]), np.asarray(arrays["torque"])
    return figures.tracking_figure(t, R_d, R, torque, into / name, title=title, unsettled=unsettled)


def train(run_dir: str | Path, into: Path | None = None) -> list[Path]:
    """A training's learning curve and its last cycle kept in full, from its metrics.json and trajectories.npz, into
    `into` (default RUN/figures); nothing for a training that finished no cycle."""
    from wmr_sim.io import figures

    run_dir = Path(run_dir)
    into = run_dir / "figures" if into is None else into
    m = json.loads((run_dir / "metrics.json").read_text(encoding="utf-8"))
    rv, rw = m.get("train.rms_v_by_cycle") or [], m.get("train.rms_w_by_cycle") or []
    made = []
    if rv and len(rv) == len(rw):
        floor = (float(m.get("train.floor_rms_v", np.nan)), float(m.get("train.floor_rms_w", np.nan)))
        made.append(figures.learning_curve(rv, rw, floor, into / "learning_curve.png"))
    traj = run_dir / "trajectories.npz"
    if traj.is_file():
        with np.load(traj, allow_pickle=False) as z:
            found = (re.fullmatch(r"cycle(\d+)\.R_d", k) for k in z.files)
            cycles = sorted(int(f.group(1)) for f in found if f)
            if cycles:
                last = cycles[-1]
                arrays = {k: z[f"cycle{last}.{k}"] for k in ("R_d", "R_true", "torque")}
                title = f"supervised drive (eq. 27), cycle {last}"
                made.append(velocity_test(into, arrays, run_dt(run_dir), title=title, name="last_cycle.png"))
    return made


def missing(run_dir: str | Path, command: str, into: Path) -> list[Path]:
    """The figures of a `command` run (train, velocity-test) that has no ``figures/`` (made before runs wrote them),
    drawn into `into` from its files; [] for any other run, or where its files do not hold them."""
    run_dir = Path(run_dir)
    try:
        if command == "train":
            return train(run_dir, into)
        if command == "velocity-test" and (run_dir / "trajectories.npz").is_file():
            with np.load(run_dir / "trajectories.npz", allow_pickle=False) as z:
                arrays = {k: z[k] for k in ("R_d", "R_true", "torque")}
            return [velocity_test(into, arrays, run_dt(run_dir), title=f"velocity test ({run_dir.name})")]
    except (OSError, ValueError, KeyError, AttributeError):
        return []
    return []
