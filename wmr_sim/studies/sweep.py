"""`wmr sweep`: sim-to-model mismatch studies, run cell by cell (the sweep file: `wmr_sim.studies.sweep_spec`; the
outputs: `wmr_sim.studies.sweep_report`).

What a cell is: one (axis value, controller, experiment, seed). DHP is trained once per seed on the base
settings (the robot the designer had) and then *tested* on the perturbed plant, learning on (``dhp``) or
frozen (``dhp_frozen``); so is each other adaptive-critic design a sweep names as a controller (``hdp``,
``gdhp``, ``adhdp``, ``idhp``; `wmr_sim.studies.sweep_spec.DESIGN_CONTROLLERS`) and DHP with the VNC's options
(``dhp_plus``, ...; `wmr_sim.studies.sweep_spec.VARIANT_CONTROLLERS`);
PI and computed torque are tuned once on eq. (27) of the base plant
(`wmr_sim.studies.classic.tune_velocity_baseline`). Path experiments drive with the sweep's posture controller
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
from typing import Any

from wmr_sim.io import runs
from wmr_sim.io.progress import log
from wmr_sim.settings import ConfigError, build
from wmr_sim.studies.sweep_report import write_outputs
from wmr_sim.studies.sweep_spec import (
    METRICS,
    SWEEP_FILE,
    Cell,
    SweepSpec,
    base_settings,
    cells,
    count_cells,
    trained_dir,
    training_key,
    training_of,
    training_settings,
    tuning_key,
)
from wmr_sim.tasks.rows import DRIVE_EXPERIMENTS, VELOCITY_EXPERIMENTS


# ------------------------------------------------------------------------------------- running work
def read_back(path: Path, valid, what: str):
    """The JSON a sweep wrote to `path` earlier, or None — missing, or unreadable (truncated, empty, not JSON, not
    UTF-8, or `valid(data)` false: a file a crash or a hand cut short): then its work is done again, and a line on
    stderr says so."""
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        if valid(data):
            return data
        why = "not what it should hold"
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        why = f"unreadable: {type(exc).__name__}"
    log("sweep", f"{path} is corrupt ({why}): treated as missing, {what}", True)
    return None


def _number(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def valid_cell(row) -> bool:
    """Whether `row` is a cell's result as `run_cell` writes it (its status and error, numbers for its metrics)."""
    return (
        isinstance(row, dict)
        and row.get("status") in ("ok", "failed")
        and isinstance(row.get("error", ""), str)
        and isinstance(row.get("traceback", ""), str)
        and all(_number(row[k]) for k in (*METRICS, "wall_s") if k in row)
    )


def _valid_gains(g) -> bool:
    return isinstance(g, dict) and _number(g.get("kp")) and _number(g.get("ki")) and isinstance(g.get("tuned_on"), str)


TRAINING_KEY_FILE = "sweep_training.json"
"""In a sweep's training directory: the `wmr_sim.studies.sweep_spec.training_key` it was trained for (its settings and
code); a training whose key differs is trained again."""


def pretrain(settings_dict: dict, out_dir: str, progress: bool = False, key: str = "", fit_pnc: bool = True) -> dict:
    """A design's supervised drive (and, with `fit_pnc`, the PNC's LM fit: for the cells that drive with the PNC)
    on the base settings of one seed (a pool task); one that is done with the same settings and code (`key`), and
    has a PNC where one is asked for, is reused."""
    from wmr_sim.studies.experiments import train

    out = Path(out_dir)
    done = out / "metrics.json"
    if done.is_file() and _training_key(out) == key:  # the key is written once the training is whole
        m = read_back(done, lambda m: isinstance(m, dict) and _number(m.get("train.cycles_done")), "it trains again")
        has_pnc = (out / "checkpoint" / runs.PNC_FILE).is_file()
        if (
            m is not None
            and m.get("train.cycles_done") == settings_dict["train"]["cycles"]
            and (has_pnc or not fit_pnc)
        ):
            if _loads(out, fit_pnc):
                return {"ok": True, "reused": True}
    if out.exists():  # an interrupted training: start it again cleanly (only a directory of ours)
        runs.clear_own_dir(out)
    from wmr_sim.io.recording import RerunSink

    try:
        v = settings_dict["vnc"]
        who = v.get("design", "dhp").upper() + (
            "+options" if v.get("preview") or v.get("memory") or v.get("effort") else ""
        )
        label = f"wmr sweep:   {who} seed {settings_dict['train']['seed']}" if progress else False
        m = train(build(settings_dict), out, progress=label, sink=RerunSink("off"), fit_pnc=fit_pnc)
    except Exception as exc:  # a diverged training fails the cells that need it, not the sweep
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
    runs.write_json(out / TRAINING_KEY_FILE, {"key": key})
    return {"ok": True, "reused": False, "wall_s": m.get("timing.train_wall_s")}


def _loads(out: Path, fit_pnc: bool) -> bool:
    """Whether a finished training's checkpoints (the VNC's, and the PNC's when one is needed) load whole; one cut
    short is said on stderr, and the training runs again."""
    for name in (runs.CHECKPOINT_FILE, *([runs.PNC_FILE] if fit_pnc else [])):
        try:
            runs.load_checkpoint(out, name=name)
        except runs.CheckpointError as exc:
            log("sweep", f"{exc}: the training runs again", True)
            return False
    return True


def _training_key(out: Path) -> str | None:
    try:
        return json.loads((out / TRAINING_KEY_FILE).read_text()).get("key")
    except (OSError, ValueError, AttributeError):
        return None


def tune_classic(settings_dict: dict, kind: str, tuning: str = "grid") -> dict:
    """PI or computed-torque gains tuned on eq. (27) of the base plant (a pool task)."""
    from wmr_sim.studies.classic import tune_velocity_baseline
    from wmr_sim.studies.compare import QUICK_GRIDS

    gains, tried = tune_velocity_baseline(build(settings_dict), kind, **(QUICK_GRIDS if tuning == "quick" else {}))
    return {"kp": gains.kp, "ki": gains.ki, "score": min(s for _, s in tried)}


class PretrainFailed(RuntimeError):
    """The training a cell copies its weights from diverged, or the tuning of its loop failed (recorded in the cell;
    not a controller's bug)."""


def run_cell(task: dict) -> dict:
    """One cell: build the plant and controller from the settings, run the experiment, return the metrics.

    Never raises for a failing episode: the row says ``status = "failed"`` and why.
    """
    t0 = time.perf_counter()
    row: dict[str, Any] = {k: float("nan") for k in METRICS}
    row.update(status="ok", error="")
    try:
        row.update(_run_cell(task))
    except KeyboardInterrupt:  # Ctrl-C, SIGTERM: the sweep stops
        raise
    except BaseException as exc:  # an unstable plant, a divergence, a bad checkpoint, a controller's exception (its
        # sys.exit too, in a loop or at import: one cell's failure, not the sweep's end): recorded
        if isinstance(exc, SystemExit):
            row.update(status="failed", error=f"SystemExit({exc.code!r}): the controller called sys.exit")
        else:
            row.update(status="failed", error=f"{type(exc).__name__}: {exc}")
        from wmr_sim.controllers.protocols import DivergenceError
        from wmr_sim.tasks.episodes import EpisodeFailed

        if not isinstance(exc, EpisodeFailed | DivergenceError | PretrainFailed | runs.CheckpointError):
            import traceback  # a controller's (or the testbed's) own exception: the sweep says so at the end

            row["traceback"] = traceback.format_exc()
    row["wall_s"] = time.perf_counter() - t0
    return row


def died_row(died: Exception) -> dict:
    """The row of a cell whose worker process died while running it (`wmr_sim.io.pool.WorkerDied`): failed, and
    counted with the cells whose controller raised (the sweep says so at the end)."""
    row: dict[str, Any] = {k: float("nan") for k in METRICS}
    msg = f"WorkerDied: {died} while running this cell (os._exit or a signal in the controller, or out of memory)"
    row.update(status="failed", error=msg, traceback=msg + "\n", wall_s=float("nan"))
    return row


def _run_cell(task: dict) -> dict:
    import threadpoolctl

    from wmr_sim import registry
    from wmr_sim.studies.experiments import make_plant, run_drive
    from wmr_sim.tasks.rows import drive_row, velocity_row

    if task.get("pretrain_error"):
        raise PretrainFailed(task["pretrain_error"])
    settings = build(task["settings"])
    ctrl, exp = task["controller"], task["experiment"]
    options = task.get("options", {})
    ctx = registry.ControllerContext(settings=settings, trained=task["trained"], gains=task["gains"])
    with threadpoolctl.threadpool_limits(1):
        # every loop through the registry: the VNC and the designs load the seed's training (learning on, the
        # designs without their training's excitation), PI the tuned gains, yours its factory with the cell's
        # settings (its perturbed [model]) and its [controllers.<name>] options
        loop = registry.make(ctrl, ctx.with_(options=options.get(ctrl, {})), kind="velocity")
        plant = make_plant(settings)
        if exp in VELOCITY_EXPERIMENTS:
            row = velocity_row(
                plant,
                loop,
                VELOCITY_EXPERIMENTS[exp](),
                settings.train.feedback,
                settings.constraints,
                settings.limits.episode_s,
            )
            if "failure" in row:
                return {**{k: v for k, v in row.items() if k != "failure"}, "status": "failed", "error": row["failure"]}
            return row
        path_name, gamma = DRIVE_EXPERIMENTS[exp]
        posture = task["posture"]
        if options.get(posture):
            settings = build({**task["settings"], "controllers": {posture: options[posture]}})
        ep, ref = run_drive(
            settings,
            loop,
            None,
            path_name=path_name,
            posture=posture,
            arc_gamma=gamma,
            plant=plant,
            trained=task["trained"],
        )
        m = drive_row(ep, ref, settings.constraints)
        row = {k: m[k] for k in METRICS if k in m}
        if ep.failure:
            row.update(status="failed", error=ep.failure)
        return row


class _Local:
    """A pool of local processes (spawned: a clean interpreter each, no forked MuJoCo or torch state) that survives
    a job killing its worker (`wmr_sim.io.pool.Pool`); one worker: this process, unless `isolate` (a controller of
    yours, which could end the process it runs in, runs in a worker of its own)."""

    def __init__(self, workers: int, isolate: bool = False) -> None:
        from wmr_sim.io.pool import Pool

        self.workers = workers
        # its workers die with this process (kill -9 leaves no orphans)
        self.pool = Pool(workers) if workers > 1 or isolate else None

    def map_unordered(self, fn, items):
        """Yield (item index, result) as each finishes (a `wmr_sim.io.pool.WorkerDied` for a job that killed its
        worker)."""
        if self.pool is None:
            for i, it in enumerate(items):
                yield i, fn(it)
            return
        yield from self.pool.imap_unordered(fn, list(items))

    def stop(self) -> None:
        if self.pool is not None:
            self.pool.stop()

    def close(self) -> None:
        if self.pool is not None:
            self.pool.close()


class _Ray:
    """The same tasks as Ray remote functions (a cluster at `address`, or a local Ray with `workers` CPUs)."""

    def __init__(self, workers: int, address: str | None) -> None:
        try:
            import ray
        except ImportError:
            raise ConfigError("--backend ray needs the 'ray' extra: pip install -e '.[ray]'") from None
        self.ray = ray
        self._own = not ray.is_initialized()
        if self._own:
            root = str(Path(__file__).resolve().parents[2])
            # the current directory too: a controller named as an entry point in it resolves on the workers
            env = {"env_vars": {"PYTHONPATH": os.pathsep.join([root, os.getcwd()]), "OMP_NUM_THREADS": "1"}}
            kw = dict(address=address) if address else dict(num_cpus=workers, include_dashboard=False)
            ray.init(runtime_env=env, log_to_driver=False, configure_logging=False, **kw)

    def map_unordered(self, fn, items):
        remote = self.ray.remote(num_cpus=1)(fn)
        refs = {remote.remote(it): i for i, it in enumerate(items)}
        pending = list(refs)
        from wmr_sim.io.pool import WorkerDied

        while pending:
            done, pending = self.ray.wait(pending, num_returns=1)
            for r in done:
                try:
                    yield refs[r], self.ray.get(r)
                except (self.ray.exceptions.WorkerCrashedError, self.ray.exceptions.NodeDiedError) as exc:
                    yield refs[r], WorkerDied(f"its Ray worker died ({type(exc).__name__})")

    def close(self) -> None:
        if self._own:
            self.ray.shutdown()

    stop = close


def make_backend(backend: str, workers: int, ray_address: str | None = None, isolate: bool = False):
    if backend == "local":
        return _Local(workers, isolate)
    if backend == "ray":
        return _Ray(workers, ray_address)
    raise ConfigError(f"--backend must be 'local' or 'ray', got {backend!r}")


MAX_WORKERS = 64
"""The most worker processes a sweep starts (each a Python with MuJoCo and the networks: ~200 MB)."""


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


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    resume: bool = False,
    progress: bool = True,
) -> dict:
    """Run every cell of `spec` into `out` (new, or an earlier run of the same sweep with `resume`) on `workers`
    processes (`check_workers`; default one per core)."""
    workers = check_workers(workers)
    out = check_resume_dir(out) if resume else runs.prepare_out_dir(out)
    if not resume:
        runs.write_text(out / SWEEP_FILE, spec.source)
    all_cells = cells(spec, _preparing(spec, progress))
    _record_keys(spec, out, all_cells, progress)
    todo_keys: dict[str, Cell] = {}
    checked: set[str] = set()
    for c in all_cells:  # a cell is done when its file is whole (one cut short runs again)
        if c.key not in checked and read_back(_cell_file(out, c), valid_cell, "its cell runs again") is None:
            todo_keys[c.key] = c
        checked.add(c.key)
    n_unique = len({c.key for c in all_cells})
    log(
        "sweep",
        f"{spec.name}: {len(all_cells)} cells ({n_unique} distinct), {len(todo_keys)} to run, "
        f"{backend} backend, {workers} worker(s)",
        progress,
    )
    t0 = time.perf_counter()
    from wmr_sim import registry

    # an entry point of yours (not one `registry.register`ed in this process, which a worker would not know)
    yours = any(registry.entry(c).source not in ("builtin", "register") for c in (*spec.controllers, spec.posture))
    ex = make_backend(backend, workers, ray_address, isolate=yours)
    try:
        prereq = _prerequisites(spec, out, ex, todo_keys.values(), progress)
        _run_cells(spec, out, ex, todo_keys, prereq, progress)
    except BaseException:  # an interrupt, a failure: the workers stop now
        ex.stop()
        raise
    ex.close()
    rows = collect(spec, out, all_cells)
    summary = write_outputs(spec, out, rows)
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
    """`cells`' progress callback for a large sweep (building and hashing each cell's settings takes ~0.2 ms: say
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


def _run_cells(spec: SweepSpec, out: Path, ex, todo_keys: dict[str, Cell], prereq: dict, progress: bool) -> None:
    """Run the cells still to do on backend `ex`, each written to ``cells/<key>.json`` as it finishes; a cell whose
    controller raised (or killed its worker) is written failed, with its traceback in errors.log."""
    from wmr_sim.io.pool import WorkerDied

    tasks = [
        {
            "settings": c.settings,
            "controller": c.controller,
            "experiment": c.experiment,
            "posture": spec.posture,
            "trained": str(trained_dir(out, training_of(c.controller), c.seed)),
            "pretrain_error": _prereq_of(spec, c, prereq["errors"]),
            "gains": prereq["gains"],
            "options": spec.options,
        }
        for c in todo_keys.values()
    ]
    keys = list(todo_keys)
    done = 0
    t_cells = time.perf_counter()
    for i, row in ex.map_unordered(run_cell, tasks):
        c = todo_keys[keys[i]]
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


KEYS_FILE = "keys.json"
"""Each cell's key (by `Cell.ident`), the base settings and the code versions of the last run: what ``--resume``
compares with, to say which finished cells run again and why."""


def _what_defines(spec: SweepSpec) -> tuple[dict, dict]:
    """The sweep-wide settings (the first seed's base, [sweep] train_cycles and tuning, the controllers' options) and
    code versions (`wmr_sim.io.provenance`) that cells' keys are made of, flat, for a reader."""
    from wmr_sim.io import provenance
    from wmr_sim.studies.sweep_spec import CELL_CODE, EXPERIMENT_CODE, TRAINING_CODE, TUNING_CODE, code_version

    settings = _flat_settings(base_settings(spec, spec.seeds[0]).to_dict())
    settings.update({"sweep.train_cycles": spec.train_cycles, "sweep.tuning": spec.tuning})
    settings.update(
        {f"controllers.{n}.{k}": json.dumps(v) for n, opts in spec.options.items() for k, v in dict(opts).items()}
    )
    code = {"every cell": provenance.code_hash(CELL_CODE), "training": provenance.code_hash(TRAINING_CODE)}
    code["tuning"] = provenance.code_hash(TUNING_CODE)
    code.update({f"{kind} experiments": provenance.code_hash(c) for kind, c in EXPERIMENT_CODE.items()})
    code.update({f"controller {c}": code_version(c) for c in (*spec.controllers, spec.posture)})
    return settings, code


def _record_keys(spec: SweepSpec, out: Path, all_cells: list[Cell], progress: bool) -> None:
    """Say which finished cells of an earlier run of this directory run again, and why (the settings or code that
    changed since); then record this run's keys (`KEYS_FILE`)."""
    f = out / KEYS_FILE
    old = read_back(
        f,
        lambda d: isinstance(d, dict) and all(isinstance(d.get(k, {}), dict) for k in ("cells", "settings", "code")),
        "which finished cells changed since the last run is not said",
    )
    settings, code = _what_defines(spec)
    new = {"cells": {c.ident: c.key for c in all_cells}, "settings": settings, "code": code}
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


def _prerequisites(spec: SweepSpec, out: Path, ex, todo, progress: bool) -> dict:
    """Train each design per seed and tune the classic loops, as needed by the cells still to run (kept on disk).
    Returns the gains and, by training (training, seed) or tuned loop, why it failed: its cells fail with it."""
    from wmr_sim.io.pool import WorkerDied

    items, gains, tuned_on = _prereq_items(spec, out, list(todo), progress)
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
            gains[which] = {k: res[k] for k in ("kp", "ki", "score")} | {"tuned_on": tuned_on[which]}
            log("sweep", f"  {which} tuned: Kp {res['kp']:g}, Ki {res['ki']:g}", progress)
    if any(what == "tune" for what, _, _ in items):
        runs.write_json(out / "tuned_gains.json", gains)
    return {"errors": errors, "gains": gains}


def _prereq_items(spec: SweepSpec, out: Path, todo: list[Cell], progress: bool) -> tuple[list, dict, dict]:
    """The trainings and tunings the cells `todo` need that are not done: (items, the gains already tuned on these
    settings, each classic loop's `tuning_key`)."""
    jobs = sorted({(training_of(c.controller), c.seed) for c in todo if _trained(c.controller) or _needs_pnc(spec, c)})
    # the PNC's LM fit only for a training whose cells drive with the PNC
    with_pnc = {(training_of(c.controller), c.seed) for c in todo if _needs_pnc(spec, c)}
    every = "the loops are tuned again for the cells that need them"
    gains = read_back(out / "tuned_gains.json", lambda g: isinstance(g, dict), every) or {}
    bad = sorted(k for k, g in gains.items() if not _valid_gains(g))
    if bad:
        log("sweep", f"{out / 'tuned_gains.json'} is corrupt for {bad} (not numbers kp, ki): tuning them again", True)
    gains = {k: g for k, g in gains.items() if k not in bad}
    # gains tuned on other base settings, another grid or other code (the sweep file's [base] edited before --resume,
    # the code updated) are tuned again
    tuned_on = {k: tuning_key(spec, k) for k in ("pi", "computed_torque")}
    stale = sorted(k for k, g in gains.items() if g.get("tuned_on") != tuned_on.get(k))
    if stale:
        log("sweep", f"  tuned gains of {stale} were tuned on other settings or code: tuning them again", progress)
    gains = {k: g for k, g in gains.items() if k not in stale}
    # PI and computed torque with gains of their own ([controllers.<name>] kp, ki) are not tuned
    classic = {c.controller for c in todo if c.controller in ("pi", "computed_torque")}
    kinds = sorted({k for k in classic if not spec.options.get(k)} - set(gains))
    items = [
        (
            "pretrain",
            (d, s),
            (
                training_settings(spec, d, s).to_dict(),
                str(trained_dir(out, d, s)),
                progress,
                training_key(spec, d, s),
                (d, s) in with_pnc,
            ),
        )
        for d, s in jobs
    ]
    items += [("tune", k, (base_settings(spec, spec.seeds[0]).to_dict(), k, spec.tuning)) for k in kinds]
    if items:
        what = ", ".join(
            f"{d.upper()} seed(s) {[s for dd, s in jobs if dd == d]}" for d in dict.fromkeys(d for d, _ in jobs)
        )
        log("sweep", f"prerequisites: training {what or 'none'} ({spec.train_cycles} cycles), tuning {kinds}", progress)
    return items, gains, tuned_on


def _prereq_of(spec: SweepSpec, c: Cell, errors: dict) -> str:
    """Why a training or tuning that cell `c` needs failed ("" when none did)."""
    needs = [(training_of(c.controller), c.seed)] if _trained(c.controller) or _needs_pnc(spec, c) else []
    return next((errors[k] for k in (*needs, c.controller) if k in errors), "")


def _trained(controller: str) -> bool:
    from wmr_sim import registry

    return registry.entry(controller).training is not None


def _prereq_item(item):
    what, _, args = item
    if what == "pretrain":
        return pretrain(*args)
    try:
        return {"ok": True, **tune_classic(*args)}
    except Exception as exc:  # a tuning that fails fails the cells of its loop, not the sweep
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}"}


def _needs_pnc(spec: SweepSpec, c: Cell) -> bool:
    return c.experiment not in VELOCITY_EXPERIMENTS and spec.posture == "pnc"


# ------------------------------------------------------------------------------------------ outputs
def _flat_settings(st: dict) -> dict:
    out = {}
    for section, table in st.items():
        for k, v in table.items():
            out[f"{section}.{k}"] = json.dumps(v) if isinstance(v, list | tuple) else v
    return out


def _cell_file(out: Path, c: Cell) -> Path:
    return out / "cells" / f"{c.key}.json"


def collect(spec: SweepSpec, out: Path, cells_: list[Cell] | None = None) -> list[dict]:
    """One row per cell (finished ones): its identity, settings and the metrics of its work."""
    rows, results = [], {}
    for c in cells_ if cells_ is not None else cells(spec):
        if c.key not in results:  # cells with the same work share one file
            results[c.key] = read_back(_cell_file(out, c), valid_cell, "its cell is left out of the tables")
        res = results[c.key]
        if res is None:
            continue
        value = c.value
        row = {
            "sweep": spec.name,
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
            **_flat_settings(c.settings),
        }
        rows.append(row)
    return rows
