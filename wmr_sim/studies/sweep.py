"""`wmr sweep`: sim-to-model mismatch studies, run cell by cell — a sweep file (`wmr_sim.studies.sweep_spec`) made
a plan (`wmr_sim.studies.sweep_plan`), whose trainings, tunings and cells this module runs on a backend
(`wmr_sim.io.backends`; what a worker runs: `wmr_sim.studies.sweep_cell`), then the outputs
(`wmr_sim.studies.sweep_report`).

What a cell is: one (axis value, controller, experiment, seed). DHP is trained once per seed on the base
settings (the robot the designer had) and then *tested* on the perturbed plant, learning on (``dhp``) or
frozen (``dhp_frozen``); so is each other adaptive-critic design a sweep names as a controller (``hdp``,
``gdhp``, ``adhdp``, ``idhp``; `wmr_sim.studies.sweep_spec.DESIGN_CONTROLLERS`) and DHP with the VNC's options
(``dhp_plus``, ...; `wmr_sim.studies.sweep_spec.VARIANT_CONTROLLERS`);
PI and computed torque are tuned once on eq. (27) of the base plant
(`wmr_sim.catalogue.build.tune_velocity_baseline`). Path experiments drive with the sweep's posture controller
(the PNC of the same seed's training run by default) in front of each velocity loop. Model perturbations
(``model.mass_scale``, ``vnc.model_b``) change what the controllers assume, at test time; the plant keeps
the truth.

Each finished cell is written at once to ``cells/<key>.json`` (atomically); a sweep that is interrupted
resumes with ``wmr sweep --resume DIR`` and recomputes nothing already done. Cells with identical
resolved settings (the base value of each axis) are computed once. A cell that fails (an unstable
plant, a divergence, a drive that does not reach the end) is recorded with ``status = "failed"`` and
its error; the sweep goes on. So is a cell whose controller raised, called ``sys.exit`` or killed the worker
process it ran in (``os._exit``, a signal: `wmr_sim.io.pool.Pool` starts the workers again); the sweep then
ends with exit status 1, naming those cells. A file of an earlier run that is cut short or corrupt (a cell's,
the tuned gains, a training's) is treated as missing on ``--resume``: its work is done again, and said.

Outputs: ``results.parquet`` and ``results.csv`` (one row per cell: its axis and value, controller,
experiment, seed, every resolved setting, every metric, status, error, wall seconds),
``figures/<axis>__<experiment>.png`` (the tracking error against the perturbation, a line per
controller with a band over seeds) and ``report.md``.

Backends: local processes (``--workers N``, default one per core) or Ray tasks (``--backend ray``,
``--ray-address``; a local Ray when none is given). Both run the same `run_cell`, so the rows are
identical for the same seeds (wall seconds aside).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from wmr_sim.io import runs
from wmr_sim.io.backends import BackendError, make_backend
from wmr_sim.io.pool import WorkerDied
from wmr_sim.io.progress import log
from wmr_sim.settings import ConfigError
from wmr_sim.studies.sweep_cell import (  # noqa: F401 - valid_cell, TRAINING_KEY_FILE: what callers and tests read here
    METRICS,
    TRAINING_KEY_FILE,
    died_row,
    number,
    pretrain,
    read_back,
    run_cell,
    tune_classic,
    valid_cell,
)
from wmr_sim.studies.sweep_plan import CELL_RUNNERS, Cell, Plan, count_cells, flat_settings, plan
from wmr_sim.studies.sweep_report import write_outputs
from wmr_sim.studies.sweep_spec import ORIGIN_FILE, SWEEP_FILE, SweepSpec

MAX_WORKERS = 64
"""The most worker processes a sweep starts (each a Python with MuJoCo and the networks: ~200 MB)."""
KEYS_FILE = "keys.json"
"""Each cell's key (by `Cell.ident`), the base settings and the code versions of the last run: what ``--resume``
compares with, to say which finished cells run again and why."""


def check_workers(workers: int | None) -> int:
    """`--workers`, checked: an integer in [1, `MAX_WORKERS`]; None: one per core (at most `MAX_WORKERS`)."""
    if workers is None:
        return max(1, min(os.cpu_count() or 1, MAX_WORKERS))
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
        raise ConfigError(f"--workers must be an integer in [1, {MAX_WORKERS}], got {workers!r}")
    return workers


def check_resume_dir(out: str | Path) -> Path:
    """`--resume`'s directory, checked: one a sweep made (it holds the sweep file)."""
    out = Path(out)
    if not (out / SWEEP_FILE).is_file():
        raise runs.RunDirError(f"--resume {str(out)!r} is not a sweep directory (no {SWEEP_FILE})")
    return out


def prepare(spec: SweepSpec | Plan, *, workers: int | None = None, resume: str | Path | None = None) -> Plan:
    """Everything `run_sweep` checks before it makes a file, for a caller that makes the directory itself (the
    command line's default ``runs/sweep-<name>-<stamp>``): `--workers` (`check_workers`), the `--resume` directory
    (`check_resume_dir`) and the sweep's plan (`wmr_sim.studies.sweep_plan.plan`: names, size, axes)."""
    check_workers(workers)
    if resume is not None:
        check_resume_dir(resume)
    return spec if isinstance(spec, Plan) else plan(spec)


def _valid_gains(g) -> bool:
    return isinstance(g, dict) and number(g.get("kp")) and number(g.get("ki")) and isinstance(g.get("tuned_on"), str)


def _cell_file(out: Path, c: Cell) -> Path:
    return out / "cells" / f"{c.key}.json"


def run_sweep(
    spec: SweepSpec | Plan,
    out: str | Path,
    *,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    resume: bool = False,
    progress: bool = True,
) -> dict:
    """Run every cell of `spec` (a sweep file's, planned here, or its `Plan`) into `out` (new, or an earlier run of
    the same sweep with `resume`) on `workers` processes (`check_workers`; default one per core)."""
    workers = check_workers(workers)
    out = check_resume_dir(out) if resume else Path(out)
    p = spec if isinstance(spec, Plan) else plan(spec, _preparing(spec, progress))  # refused before a file is made
    if not resume:
        out = runs.prepare_out_dir(out)
        runs.write_text(out / SWEEP_FILE, p.spec.source)
        if p.spec.folder:  # where --resume reads the copy's relative paths (plant.model) from
            runs.write_json(out / ORIGIN_FILE, {"folder": p.spec.folder})
    _record_keys(p, out, progress)
    todo: dict[str, Cell] = {}
    checked: set[str] = set()
    for c in p.cells:  # a cell is done when its file is whole (one cut short runs again)
        if c.key not in checked and read_back(_cell_file(out, c), valid_cell, "its cell runs again") is None:
            todo[c.key] = c
        checked.add(c.key)
    log(
        "sweep",
        f"{p.name}: {len(p.cells)} cells ({len(checked)} distinct), {len(todo)} to run, "
        f"{backend} backend, {workers} worker(s)",
        progress,
    )
    t0 = time.perf_counter()
    try:
        ex = make_backend(backend, workers, ray_address, isolate=p.isolate)
    except BackendError as exc:
        if not resume:  # nothing ran: the new folder holds no result (the command removes it), so the same command
            for f in (SWEEP_FILE, ORIGIN_FILE, KEYS_FILE):  # runs again once the cluster is up
                (out / f).unlink(missing_ok=True)
        raise ConfigError(str(exc)) from None
    try:
        prereq = _prerequisites(p, out, ex, list(todo.values()), progress)
        _run_cells(p, out, ex, todo, prereq, progress)
    except BaseException:  # an interrupt, a failure: the workers stop now
        ex.stop()
        raise
    ex.close()
    rows = collect(p, out)
    summary = write_outputs(p, out, rows)
    summary["timing.sweep_wall_s"] = time.perf_counter() - t0
    summary["sweep.workers"], summary["sweep.backend"] = workers, backend
    raised = [r for r in rows if r.get("raised")]
    summary["sweep.error_cells"] = len(raised)
    summary["sweep.errors"] = list(
        dict.fromkeys(
            f"{r['axis']} = {r['value_label']}, {r['controller']}, {r['experiment']}: {r['error']}" for r in raised
        )
    )[:5]
    runs.write_json(out / "metrics.json", summary)
    log("sweep", f"done in {summary['timing.sweep_wall_s']:.0f} s → {out}/report.md", progress)
    return summary


def _preparing(spec: SweepSpec, progress: bool):
    """The plan's progress callback for a large sweep (building and hashing each cell's settings takes ~0.2 ms: say
    so before a long wait), None for a small one."""
    n_cells = count_cells(spec)
    if n_cells <= 2000:
        return None
    log("sweep", f"{spec.name}: preparing {n_cells} cells ...", progress)
    shown = [0]

    def on_progress(done: int, total: int) -> None:
        if done - shown[0] >= max(total // 10, 1) and done < total:
            shown[0] = done
            log("sweep", f"  {done}/{total} cells prepared", progress)

    return on_progress


def _run_cells(p: Plan, out: Path, ex, todo: dict[str, Cell], prereq: dict, progress: bool) -> None:
    """Run the cells still to do on backend `ex`, each written to ``cells/<key>.json`` as it finishes; a cell whose
    controller raised (or killed its worker) is written failed, with its traceback in errors.log."""
    tasks = [
        {
            "settings": c.settings,
            "controller": c.controller,
            "experiment": c.experiment,
            "runner": CELL_RUNNERS[c.kind],
            "posture": p.spec.posture,
            "trained": str(out / c.trained),
            "pretrain_error": next(
                (prereq["errors"][k] for k in (c.training, c.controller) if k in prereq["errors"]), ""
            ),
            "gains": prereq["gains"],
            "options": c.settings.get("controllers", {}),  # the cell's own (an option axis sets one of them)
        }
        for c in todo.values()
    ]
    keys = list(todo)
    done = 0
    t_cells = time.perf_counter()
    for i, row in ex.map_unordered(run_cell, tasks):
        c = todo[keys[i]]
        if isinstance(row, WorkerDied):
            row = died_row(row)
            log("sweep", f"  cell {c.ident}: {row['error']}; recorded as failed, the sweep goes on", True)
        runs.write_json(out / "cells" / f"{keys[i]}.json", row)
        if row.get("traceback"):
            with open(out / "errors.log", "a", encoding="utf-8") as fh:
                fh.write(f"--- cell {keys[i]}: {c.ident}\n{row['traceback']}\n")
        done += 1
        if progress and (done == len(tasks) or done % max(1, len(tasks) // 20) == 0):
            el = time.perf_counter() - t_cells
            left = el / done * (len(tasks) - done)
            log("sweep", f"{done}/{len(tasks)} cells ({el:.0f} s elapsed, ~{left:.0f} s left)", True)


def _record_keys(p: Plan, out: Path, progress: bool) -> None:
    """Say which finished cells of an earlier run of this directory run again, and why (the settings or code that
    changed since); then record this run's keys (`KEYS_FILE`)."""
    f = out / KEYS_FILE
    old = read_back(
        f,
        lambda d: isinstance(d, dict) and all(isinstance(d.get(k, {}), dict) for k in ("cells", "settings", "code")),
        "which finished cells changed since the last run is not said",
    )
    settings, code = p.settings, p.code
    new = {"cells": {c.ident: c.key for c in p.cells}, "settings": settings, "code": code}
    if old:
        before = old.get("cells", {})
        changed = [
            i
            for i, k in new["cells"].items()
            if i in before
            and before[i] != k
            and (out / "cells" / f"{before[i]}.json").is_file()
            and not (out / "cells" / f"{k}.json").is_file()  # its new work may be done already (a shared key)
        ]
        if changed:
            was = old.get("settings", {})
            diffs = [f"{k} {was.get(k, '(unset)')} → {v}" for k, v in settings.items() if was.get(k) != v]
            diffs += [f"{k} {v} → (unset)" for k, v in was.items() if k not in settings]
            code_diffs = [k for k, v in code.items() if old.get("code", {}).get(k) != v]
            why = "; ".join(
                ([f"settings: {', '.join(diffs[:8])}" + (f" and {len(diffs) - 8} more" if len(diffs) > 8 else "")])
                * bool(diffs)
                + [f"code of {', '.join(code_diffs)}"] * bool(code_diffs)
            )
            log(
                "sweep",
                f"{len(changed)} finished cell(s) changed since the last run and run again ({why or 'their keys'}); "
                "their earlier results stay in cells/, out of the tables",
                progress,
            )
    runs.write_json(f, new)


def _prerequisites(p: Plan, out: Path, ex, todo: list[Cell], progress: bool) -> dict:
    """Train each design per seed and tune the classic loops, as needed by the cells still to run (kept on disk).
    Returns the gains and, by training (training, seed) or tuned loop, why it failed: its cells fail with it."""
    items, gains = _prereq_items(p, out, todo, progress)
    errors: dict = {}
    for i, res in ex.map_unordered(_prereq_item, items):
        what, which, _ = items[i]
        if isinstance(res, WorkerDied):
            res = {"ok": False, "error": f"WorkerDied: {res}"}
        label = f"{which[0].upper()} training for seed {which[1]}" if what == "pretrain" else f"{which} tuning"
        if not res["ok"]:
            errors[which] = f"{label} failed: {res['error']}"
            log("sweep", f"  {label} FAILED: {res['error']}", progress)
        elif what == "pretrain":
            log("sweep", f"  {label}: trained" + (" (reused)" if res.get("reused") else ""), progress)
        else:
            gains[which] = {k: res[k] for k in ("kp", "ki", "score")} | {"tuned_on": p.tunings[which].key}
            log("sweep", f"  {which} tuned: Kp {res['kp']:g}, Ki {res['ki']:g}", progress)
    if any(what == "tune" for what, _, _ in items):
        runs.write_json(out / "tuned_gains.json", gains)
    return {"errors": errors, "gains": gains}


def _tuned_gains(p: Plan, out: Path, progress: bool) -> dict:
    """The gains an earlier run tuned (tuned_gains.json), less those corrupt or tuned on other base settings, another
    grid or other code (the sweep file's [base] edited before --resume, the code updated): those are tuned again."""
    every = "the loops are tuned again for the cells that need them"
    gains = read_back(out / "tuned_gains.json", lambda g: isinstance(g, dict), every) or {}
    bad = sorted(k for k, g in gains.items() if not _valid_gains(g))
    if bad:
        log("sweep", f"{out / 'tuned_gains.json'} is corrupt for {bad} (not numbers kp, ki): tuning them again", True)
    gains = {k: g for k, g in gains.items() if k not in bad}
    stale = sorted(k for k, g in gains.items() if k in p.tunings and g.get("tuned_on") != p.tunings[k].key)
    if stale:
        log("sweep", f"  tuned gains of {stale} were tuned on other settings or code: tuning them again", progress)
    return {k: g for k, g in gains.items() if k not in stale}


def _prereq_items(p: Plan, out: Path, todo: list[Cell], progress: bool) -> tuple[list, dict]:
    """The trainings and tunings the cells `todo` need that are not done: (items, the gains already tuned on these
    settings)."""
    jobs = sorted({c.training for c in todo if c.training is not None})
    with_pnc = {c.training for c in todo if c.fit_pnc}  # the PNC's LM fit only for a training driven behind
    gains = _tuned_gains(p, out, progress)
    kinds = sorted({c.controller for c in todo if c.controller in p.tunings} - set(gains))
    items = []
    for d, s in jobs:
        t = p.trainings[d, s]
        items.append(("pretrain", (d, s), (t.settings, str(out / t.folder), progress, t.key, (d, s) in with_pnc)))
    items += [("tune", k, (p.tunings[k].settings, p.tunings[k].kind, p.tunings[k].grid)) for k in kinds]
    if items:
        what = ", ".join(
            f"{d.upper()} seed(s) {[s for dd, s in jobs if dd == d]}" for d in dict.fromkeys(d for d, _ in jobs)
        )
        log(
            "sweep",
            f"prerequisites: training {what or 'none'} ({p.spec.train_cycles} cycles), tuning {kinds}",
            progress,
        )
    return items, gains


def _prereq_item(item):
    what, _, args = item
    if what == "pretrain":
        return pretrain(*args)
    try:
        return {"ok": True, **tune_classic(*args)}
    except Exception as exc:  # a tuning that fails fails the cells of its loop, not the sweep
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}"}


def collect(spec: SweepSpec | Plan, out: Path) -> list[dict]:
    """One row per cell (finished ones): its identity, settings and the metrics of its work."""
    p = spec if isinstance(spec, Plan) else plan(spec)
    rows, results = [], {}
    for c in p.cells:
        if c.key not in results:  # cells with the same work share one file
            results[c.key] = read_back(_cell_file(out, c), valid_cell, "its cell is left out of the tables")
        res = results[c.key]
        if res is None:
            continue
        value = c.value
        rows.append(
            {
                "sweep": p.name,
                "axis": c.axis,
                "value": value if isinstance(value, int | float) and not isinstance(value, bool) else float("nan"),
                "value_label": json.dumps(value) if not isinstance(value, str) else value,
                "controller": c.controller,
                "experiment": c.experiment,
                "seed": c.seed,
                "key": c.key,
                **{k: res.get(k, float("nan")) for k in METRICS},
                "status": res.get("status", "failed"),
                "raised": bool(res.get("traceback")),
                "error": res.get("error", ""),
                "wall_s": res.get("wall_s", float("nan")),
                **flat_settings(c.settings),
            }
        )
    columns = dict.fromkeys(k for r in rows for k in r)  # an option one axis sets: a column of every row
    return [r if len(r) == len(columns) else {k: r.get(k) for k in columns} for r in rows]
