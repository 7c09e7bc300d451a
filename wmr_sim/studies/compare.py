"""`wmr compare`: every controller on the same plant, commands, paths, seed and metrics.

Velocity loops (measurements and (v_d, ω_d) in, wheel torques out) × the velocity tests:

- ``dhp``: the trained VNC, learning on (as in the paper's tests); ``dhp_frozen``: its weights frozen;
- ``dhp_<variant>``: the VNC with its options (`controllers.adp.VARIANTS`, `compare.dhp_variants`), each
  trained as DHP is, learning on;
- ``pi`` and ``computed_torque`` (`controllers.baselines`), each tuned automatically on eq. (27) only
  (`wmr_sim.studies.classic.tune_velocity_baseline`);
- ``lqr``, ``mpc``, ``mpc_preview``: the model-based loops on the controllers' nominal model
  (`controllers.model_based`, weights from `benchmarks/model_based_weights.py`; ``mpc_preview`` knows the
  coming commands);
- ``sac``, ``ppo``: stable-baselines3 SAC and PPO (`wmr_sim.envs.rl_baseline`), `compare.sac_seeds` (`ppo_seeds`)
  seeds of `compare.sac_steps` (`ppo_steps`) steps each on eq. (27); each row is the mean over seeds.

on ``eq27`` (the training pattern; for DHP one more cycle after training) and ``eq28`` (the test).

Posture controllers (pose, path and planner data in, (v_d, ω_d) out) — ``pnc``, ``fuzzy``,
``pure_pursuit``, ``kanayama`` — each with the DHP velocity loop and with the best classic loop (the
lower eq. (27) tuning score, so the choice never sees a test), × the paths ``cosine`` (eq. (29)),
``right_turn`` (no arc-line), ``right_turn_arc_line`` (γ = 1.1) and ``decaying_sine`` (eq. (30)).
A drive's controller is named ``<posture>+<velocity loop>``.

metrics.json holds ``comparison.<experiment>.<controller>.<metric>``; report.md a table per experiment
and the steps and wall time each learned controller needed to reach eq. (27) tracking levels;
figures/compare_<experiment>.png a bar chart per experiment.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import time
from pathlib import Path

import numpy as np

from wmr_sim.controllers import POSTURES
from wmr_sim.controllers.planner import ARC_GAMMA_FIG11 as ARC_GAMMA
from wmr_sim.io import runs
from wmr_sim.io.pool import run_tasks
from wmr_sim.io.progress import log
from wmr_sim.settings import ConfigError, Settings, dump_toml
from wmr_sim.tasks import commands as cmd
from wmr_sim.tasks.rows import (
    DRIVE_EXPERIMENTS,
    DRIVE_METRICS,
    VELOCITY_EXPERIMENTS,
    VELOCITY_METRICS,
    drive_row,
    velocity_row,
)

CLASSIC = ("pi", "computed_torque")
LEARNED_METRICS = ("training_steps", "training_wall_s")
QUICK_GRIDS = dict(kp_grid=(20.0, 50.0), ratio_grid=(0.0, 10.0))
"""`--quick`: a 2 × 2 tuning grid instead of 6 × 5 (checks the plumbing, not the gains; the drives: `drive_pairs`)."""
QUICK_SAC_STEPS = 300


def _rl_job(job: tuple) -> dict:
    """Train one seed of an RL baseline (SAC or PPO) and test it (a process-pool task: imports torch/SB3 only
    here). `job`: (algo, seed, steps, setup name, plant config, eval every, feedback, actor file, progress)."""
    import torch

    from wmr_sim import registry
    from wmr_sim.envs import rl_baseline as rl
    from wmr_sim.plant.mujoco_plant import Plant

    algo, seed, steps, setup_name, plant_cfg, eval_every, feedback, actor, progress = job
    torch.set_num_threads(1)
    setup = rl.ALGOS[algo][1][setup_name].small_budget(steps)  # a tiny budget (tests, --quick) still updates
    label = algo.upper()

    def tell(n: int, ev: float, ew: float) -> None:
        log("compare", f"  {label} seed {seed}: {n}/{steps} steps, eq. (27) RMS v {ev:.4f} ω {ew:.4f}", progress)

    model = rl.train(steps, setup=setup, seed=seed, plant_config=plant_cfg, eval_every=eval_every, progress=tell)
    rl.save_actor(model, actor, setup=setup)
    plant = Plant(plant_cfg)
    # the saved actor through the registry, as any run names it ([controllers.sac] actor = ...)
    ctx = registry.ControllerContext(settings=Settings(plant=plant_cfg), options={"actor": actor, "setup": setup_name})
    rows = {
        exp: velocity_row(plant, registry.make(algo, ctx, kind="velocity"), pattern(), feedback)
        for exp, pattern in VELOCITY_EXPERIMENTS.items()
    }
    return {"seed": seed, "rows": rows, "history": model.wmr_history, "wall_s": model.wmr_train_wall_s}


def _run_rl(algo: str, settings: Settings, out: Path, *, steps: int, seeds: int, progress: bool) -> list[dict]:
    c = settings.compare
    setup_name, eval_every = getattr(c, f"{algo}_setup"), getattr(c, f"{algo}_eval_every")
    workers = c.workers or (os.cpu_count() or 1)
    workers = max(1, min(workers, seeds))
    (out / algo).mkdir(parents=True, exist_ok=True)
    jobs = [
        (
            algo,
            settings.train.seed + k,
            steps,
            setup_name,
            settings.plant,
            min(eval_every, steps),
            settings.train.feedback,
            str(out / algo / f"actor_seed{settings.train.seed + k}.npz"),
            progress,
        )
        for k in range(seeds)
    ]
    label = algo.upper()
    log("compare", f"{label} ({setup_name}): {seeds} seed(s) × {steps} steps on {workers} process(es)", progress)
    results: list[dict] = []
    run_tasks(_rl_job, jobs, workers, results.append)
    results.sort(key=lambda r: r["seed"])  # they finish in any order
    for r in results:
        e = r["rows"]["eq28"]
        log(
            "compare",
            f"  {label} seed {r['seed']}: {r['wall_s']:.0f} s, eq. (28) RMS v {e['rms_v']:.4f} ω {e['rms_w']:.4f}",
            progress,
        )
    return results


def _mean_rows(rows: list[dict]) -> dict:
    out = {}
    for k in VELOCITY_METRICS:
        vals = np.array([r[k] for r in rows], dtype=float)
        ok = vals[np.isfinite(vals)]
        out[k] = float(ok.mean()) if len(ok) else float("nan")
        if k in ("rms_v", "rms_w"):
            out[k + "_std"] = float(ok.std()) if len(ok) else float("nan")
    out["seeds"] = len(rows)
    out["failed_seeds"] = sum(1 for r in rows if "failure" in r)
    return out


def levels_reached(history: list[tuple[int, float, float]], levels) -> list[dict]:
    """For each RMS v level, the first (steps, wall s) of `history` [(steps, wall_s, rms_v), ...] at or below it."""
    out = []
    for level in levels:
        hit = next(((s, w) for s, w, v in history if v <= level), None)
        out.append({"level": float(level), "steps": hit[0] if hit else None, "wall_s": hit[1] if hit else None})
    return out


def loop_training_wall(train_metrics: dict) -> float:
    """The wall seconds a learned velocity loop's training took: the supervised drive, without the PNC's LM fit
    (which DHP's training runs for the posture controller, and a variant's or a design's does not)."""
    wall = float(train_metrics.get("timing.train_wall_s", float("nan")))
    return wall - float(train_metrics.get("timing.lm_fit_s", 0.0))


def dhp_history(train_metrics: dict, steps_per_cycle: int) -> list[tuple[int, float, float]]:
    """DHP's learning curve as (steps, wall s, eq. (27) RMS v of that cycle); wall spread evenly over cycles."""
    by_cycle = train_metrics.get("train.rms_v_by_cycle", [])
    wall = loop_training_wall(train_metrics)
    n = max(len(by_cycle), 1)
    return [((c + 1) * steps_per_cycle, wall * (c + 1) / n, float(v)) for c, v in enumerate(by_cycle)]


DRIVE_LOOPS = ("dhp", "<best classic>", "lqr", "mpc")
"""The velocity loops behind every posture controller by default: the learned, the best classic, the model-based."""


def default_velocity_loops(settings: Settings, *, sac: bool = False, ppo: bool = False) -> list[str]:
    """The velocity rows of a comparison without --controllers."""
    names = ["dhp", "dhp_frozen", *(f"dhp_{v}" for v in settings.compare.dhp_variants)]
    names += [*CLASSIC, "lqr", "mpc", "mpc_preview"]
    return names + (["sac"] if sac else []) + (["ppo"] if ppo else [])


@dataclasses.dataclass
class Selection:
    """Which controllers a comparison runs: velocity loops (rows of the velocity tables), posture controllers and
    the loops behind them (the drive tables' ``<posture>+<loop>`` rows). `select` builds it from --controllers
    and --add; the default is every built-in (`default_velocity_loops`, `controllers.POSTURES`)."""

    loops: list[str]
    postures: list[str]
    drive_loops: list[str] | None = None
    """None: `DRIVE_LOOPS` (the best classic resolved after tuning) among `loops`, and every loop not built in."""
    sac_path: bool = True
    """SAC and PPO on WMR-Path-v0 as posture controllers (when compare.sac_path_steps, ppo_path_steps > 0)."""

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _kind(name: str, settings: Settings) -> str:
    """A controller's kind: the entry's, or what its factory makes (probed with the eq. (29) path's context)."""
    from wmr_sim import registry
    from wmr_sim.tasks import paths

    e = registry.entry(name)
    if e.kind is not None:
        return e.kind
    path = paths.get("cosine")
    ctx = registry.ControllerContext(settings=settings, path=path, smoothed=path)
    try:
        k = registry.kind_of(e.factory(ctx.with_(name=name, options=registry.options_of(settings, name))))
    except (Exception, SystemExit) as exc:  # sys.exit in a factory is its fault, not the end of the comparison
        raise ConfigError(
            f"{name!r}: its factory raised {type(exc).__name__}: {exc} when asked what it makes; declare "
            "`kind = 'velocity'` or `'posture'` on the factory"
        ) from None
    if k is None:
        raise ConfigError(f"{name!r} makes neither a velocity loop (act) nor a posture controller (command)")
    return k


def select(
    settings: Settings, controllers=None, add=(), *, sac: bool = False, ppo: bool = False, drive_loops=None
) -> Selection:
    """The `Selection` of --controllers LIST (only these) or --add LIST (the defaults plus these), and --drive-loops
    LIST (the loops behind the posture controllers, among the selected loops). Each name is resolved now
    (`wmr_sim.registry`): an unknown one is refused with the known ones, a repeated one too."""
    sel = _select(settings, controllers, add, sac=sac, ppo=ppo)
    if drive_loops is not None:
        from wmr_sim import registry

        registry.check_names(drive_loops, "--drive-loops", "velocity")
        # a loop by the name the comparison gives it (a file entry point may be spelt another way here)
        loops = {registry.canonical(n): n for n in sel.loops if n not in ("sac", "ppo")}
        missing = [n for n in drive_loops if registry.canonical(n) not in loops]
        if missing:
            raise ConfigError(
                f"--drive-loops: {missing} not among the comparison's velocity loops {sel.loops} (sac and ppo are "
                "averaged over seeds and drive no paths)"
            )
        sel.drive_loops = [loops[registry.canonical(n)] for n in drive_loops]
    return sel


def _select(settings: Settings, controllers=None, add=(), *, sac: bool = False, ppo: bool = False) -> Selection:

    if controllers is not None and add:
        raise ConfigError("give --controllers (only these) or --add (the defaults plus these), not both")
    given = list(controllers if controllers is not None else add)
    where = "--controllers" if controllers is not None else "--add"
    from wmr_sim import registry

    registry.check_names(given, where)
    kinds = {n: _kind(n, settings) for n in given}
    mine = [n for n in given if kinds[n] == "velocity"]
    posts = [n for n in given if kinds[n] == "posture"]
    if controllers is not None:
        if "sac" in mine and not sac or "ppo" in mine and not ppo:
            raise ConfigError(f"{where}: sac and ppo are trained here: set --sac-steps / --ppo-steps > 0")
        return Selection(loops=mine, postures=posts, sac_path=False)
    loops = default_velocity_loops(settings, sac=sac, ppo=ppo)
    dup = [n for n in given if n in loops or n in POSTURES]
    if dup:
        raise ConfigError(f"--add: {dup} already among the defaults")
    return Selection(loops=loops + mine, postures=[*POSTURES, *posts])


class _Errors:
    """Controllers' exceptions: each row it spoils is marked failed with the message; the traceback goes to
    ``errors.log`` in the run directory."""

    def __init__(self, out: Path | None) -> None:
        self.out, self.count = out, 0
        self.failures: list[dict] = []
        """{"row": where, "error": "<type>: <message>"} of each failed row, in the order they failed."""

    def __call__(self, where: str, exc: BaseException) -> str:
        import traceback

        self.count += 1
        msg = f"{getattr(exc, 'remote_type', type(exc).__name__)}: {exc}"
        self.failures.append({"row": where, "error": msg})
        if self.out is not None:
            self.out.mkdir(parents=True, exist_ok=True)
            tb = getattr(exc, "remote_traceback", None) or "".join(traceback.format_exception(exc))
            with open(self.out / "errors.log", "a", encoding="utf-8") as fh:
                fh.write(f"--- {where}\n{tb}\n")
        return msg


def _failed_row(metrics, msg: str) -> dict:
    return {**{k: float("nan") for k in metrics}, "failure": msg}


class _RemoteError(Exception):
    """A controller's exception in a forked worker, as its parent writes it (type, message, traceback)."""

    def __init__(self, message: str, remote_type: str, remote_traceback: str) -> None:
        super().__init__(message, remote_type, remote_traceback)  # args: what pickling rebuilds it from
        self.remote_type, self.remote_traceback = remote_type, remote_traceback

    def __str__(self) -> str:
        return self.args[0]


def _remote(exc: BaseException) -> _RemoteError:
    """`exc` as a picklable `_RemoteError`: its type's name, message and traceback as text."""
    import traceback

    if isinstance(exc, _RemoteError):
        return exc
    msg = f"the controller called sys.exit({exc.code!r})" if isinstance(exc, SystemExit) else str(exc)
    return _RemoteError(msg, type(exc).__name__, "".join(traceback.format_exception(exc)))


def _carry_fault(result):
    """A (row, (where, exception)) result made picklable: the exception's traceback as text."""
    row, fault = result
    if fault is not None:
        where, exc = fault
        fault = (where, _remote(exc))
    return row, fault


def _drive_matrix(fn, jobs: list, workers: int = 0, *, on_row=None, where=str) -> list:
    """`fn(job)` → (row, fault) for every job, in order, on forked workers (`_guarded_map`: they inherit the trained
    controllers in memory). Each drive resets the plant and its fault streams (`wmr_sim.plant.mujoco_plant.Plant.reset`)
    and makes its controllers afresh, so the rows are those of one process (tests/test_drive_matrix.py). `on_row(i,
    (row, fault))` as each finishes (a stopped run keeps them); a job whose process died gives (None, (where(job),
    the cause))."""
    # the dearest drives first (the optimising posture controller and loops: a QP each step), so that no worker is
    # left with one of them while the other idles at the end; the rows come back in the jobs' order
    order = sorted(range(len(jobs)), key=lambda i: -_drive_cost(jobs[i]))
    out: list = [None] * len(jobs)

    def done(k: int, result) -> None:
        out[order[k]] = result
        if on_row is not None:
            on_row(order[k], result)

    _guarded_map(
        lambda job: _carry_fault(fn(job)),
        [jobs[i] for i in order],
        workers,
        done,
        lambda job, cause: (None, (where(job), cause)),
    )
    return out


def _guarded_map(fn, jobs: list, workers: int, on_result, on_death) -> None:
    """`on_result(k, fn(jobs[k]))` for every job as it finishes, on up to `workers` (0: one per core) forked processes
    that inherit this one (trained controllers, closures), taking the jobs in their order. A job that ends its
    process (``os._exit``, a signal, a crash in native code) or lets an exception out of `fn` gives
    ``on_result(k, on_death(job, cause))`` (`cause`: a `_RemoteError`) and a fresh process takes the next job, so one
    controller cannot lose the others' rows. An interrupt here stops every worker and is raised. Without fork: in
    this process."""
    import multiprocessing as mp
    from multiprocessing.connection import wait

    if "fork" not in mp.get_all_start_methods():
        for k, job in enumerate(jobs):
            on_result(k, fn(job))
        return
    ctx = mp.get_context("fork")
    todo = list(range(len(jobs)))[::-1]  # popped from the end: the jobs' order
    n = max(1, min(workers or (os.cpu_count() or 1), len(jobs)))
    busy: dict = {}  # connection → (process, job index)
    idle: list = []
    try:
        while todo or busy:
            while todo and len(busy) < n:
                conn, proc = idle.pop() if idle else _fork_worker(ctx, fn, jobs)
                k = todo.pop()
                conn.send(k)
                busy[conn] = (proc, k)
            for conn in wait(list(busy)):
                proc, k = busy.pop(conn)
                try:
                    kind, result = conn.recv()
                except (EOFError, OSError):  # the process is gone: this job's controller ended it
                    conn.close()
                    proc.join()
                    kind, result = "fault", _died(proc.exitcode)
                else:
                    idle.append((conn, proc))
                on_result(k, on_death(jobs[k], result) if kind == "fault" else result)
    finally:
        _stop_workers([*idle, *((c, p) for c, (p, _) in busy.items())], gently=not busy)
        for proc in mp.active_children():  # one forked as an interrupt came, in no list yet: not left to be joined
            if proc.name == "wmr-compare":
                proc.kill()
                proc.join(10)


def _fork_worker(ctx, fn, jobs):
    parent, child = ctx.Pipe()
    # not a daemon: a controller may start processes of its own; `_stop_workers` and `_die_with_parent` end it
    proc = ctx.Process(target=_worker, args=(fn, jobs, child, os.getpid()), name="wmr-compare")
    proc.start()
    child.close()  # the worker's end lives in the worker only: its death is an end of file here
    return parent, proc


def _worker(fn, jobs: list, conn, parent: int) -> None:
    """A forked worker of `_guarded_map`: the index of a job in, ("ok", its result) or ("fault", why) out, until
    told to stop (None). Ctrl-C is the parent's to handle; SIGTERM (the parent stopping it) ends it at once."""
    import signal

    from wmr_sim.io.pool import _die_with_parent

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent(parent)
    try:
        while (k := conn.recv()) is not None:
            try:
                msg = ("ok", fn(jobs[k]))
            except BaseException as exc:  # a controller's KeyboardInterrupt, or the row's own bug: this job fails
                msg = ("fault", _remote(exc))
            try:
                conn.send(msg)
            except Exception as exc:  # a result that does not pickle
                conn.send(("fault", _remote(exc)))
    except (EOFError, OSError):  # the parent is gone
        pass


def _died(code: int | None) -> _RemoteError:
    """Why a worker's process ended without its row, from its exit code."""
    import signal

    if code is not None and code < 0:
        try:
            how = f"was killed by {signal.Signals(-code).name}"
        except ValueError:
            how = f"was killed by signal {-code}"
    else:
        how = f"exited with status {code} (os._exit or a crash in native code)"
    msg = f"its process {how}"
    return _RemoteError(msg, "WorkerDied", f"WorkerDied: {msg} (no traceback: the process is gone)\n")


def _stop_workers(workers: list, *, gently: bool) -> None:
    """End `_guarded_map`'s workers: told to stop when all is done, else terminated (an interrupt, a failure)."""
    for conn, proc in workers:
        try:
            if gently:
                conn.send(None)
            else:
                proc.terminate()
        except OSError:
            pass
    for conn, proc in workers:
        proc.join(timeout=10)
        if proc.is_alive():
            proc.kill()
            proc.join()
        conn.close()


_DEAR = {"posture_mpc": 3.0, "mpc": 3.0, "mpc_preview": 3.0, "lqr": 1.5}
"""Rough per-step costs against a learned or classic controller's 1 (`_drive_matrix`'s order only)."""


def _drive_cost(job) -> float:
    """A drive job's (…, posture, loop) rough cost: its posture's and its loop's, `_DEAR`."""
    *_, posture, loop = job
    return _DEAR.get(posture, 1.0) + _DEAR.get(loop, 1.0)


def drive_pairs(postures: list[str], loops: list[str], *, quick: bool = False) -> list[tuple[str, str]]:
    """The (posture controller, velocity loop) pairs that drive every path: all of them, or with `quick` a cross —
    every posture controller behind the first loop and the first posture controller in front of every loop (by
    default the paper's PNC + DHP at its centre), so that a smoke run still drives each controller on each path
    at a fraction of the product's cost."""
    if not quick:
        return [(p, lp) for p in postures for lp in loops]
    if not postures or not loops:
        return []
    return [(p, loops[0]) for p in postures] + [(postures[0], lp) for lp in loops[1:]]


def run_comparison(
    settings: Settings,
    vnc,
    inverse,
    *,
    train_metrics: dict,
    out: Path,
    sac_steps: int,
    sac_path_steps: int = 0,
    ppo_steps: int = 0,
    ppo_path_steps: int = 0,
    quick: bool = False,
    progress: bool = True,
    variants: dict | None = None,
    selection: Selection | None = None,
    checkpoint: Path | None = None,
    partial: dict | None = None,
) -> tuple[dict, dict]:
    """Run every selected controller × experiment; returns (metrics ``comparison.*``, details for the report).
    Every controller is made through `wmr_sim.registry` (the trained VNC `vnc` and `inverse` in its context).
    `sac_path_steps` (`ppo_path_steps`) > 0 trains SAC (PPO) on `WMR-Path-v0` and adds it as a posture controller
    ("sac", "ppo") to the paths;
    `ppo_steps` > 0 adds PPO beside SAC on the velocity tests; `variants` (name → (trained VNC, its training's
    metrics)) are the trained learners other than DHP (``dhp_<variant>``, the designs), by their loop's name (a
    variant's bare name, as `compare.dhp_variants` gives it, also works). `selection`: which controllers (default:
    every built-in). An exception from a controller fails its rows (``failure``; details["errors"] counts them).
    `partial` (a dict) gets the "table", "details" and "errors" as they fill: what a stopped run finished."""
    from wmr_sim import registry
    from wmr_sim.studies.experiments import make_plant

    variants = {(k if k in registry.names("velocity") else f"dhp_{k}"): v for k, v in (variants or {}).items()}
    sel = selection or Selection(default_velocity_loops(settings, sac=sac_steps > 0, ppo=ppo_steps > 0), list(POSTURES))
    plant = make_plant(settings)
    partial = {} if partial is None else partial
    table: dict[str, dict[str, dict]] = partial.setdefault("table", {})
    details: dict = partial.setdefault("details", {"tuning": {}, "selection": sel.to_dict()})
    errors = partial.setdefault("errors", _Errors(out))
    base = registry.ControllerContext(settings=settings, inverse=inverse, trained=vnc)
    contexts, learned, histories = _contexts(sel, base, variants, train_metrics, details)
    gains, scores = _tune(settings, sel, plant, details, quick=quick, progress=progress)
    contexts = {n: c.with_(gains=gains) for n, c in contexts.items()}
    best = min(scores, key=lambda k: scores[k]) if scores else None
    details["best_classic"] = best

    def make_loop(name: str):
        return registry.make(name, contexts[name], kind="velocity")

    phase = _Phase(settings, plant, make_loop, table, errors, progress)
    _velocity_rows(phase, list(contexts), learned)
    for algo, steps in (("sac", sac_steps), ("ppo", ppo_steps)):
        if steps > 0 and algo in sel.loops:
            _rl_rows(phase, algo, steps, out, details, histories, quick=quick)
    details["levels"] = {name: levels_reached(h, settings.compare.levels) for name, h in histories.items()}
    postures = _path_postures(settings, sel, details, {"sac": sac_path_steps, "ppo": ppo_path_steps}, progress)
    drive_loops = _drive_loops(settings, sel, contexts, best)
    details["drive_loops"] = drive_loops
    _drive_rows(phase, postures, drive_loops, inverse=inverse, checkpoint=checkpoint, quick=quick)

    metrics = flat_metrics(table)
    metrics["comparison.best_classic_velocity_loop"] = best
    for name, rows in details["levels"].items():
        metrics[f"comparison.levels.{name}"] = rows
    details["errors"] = errors.count
    metrics["comparison.controller_errors"] = errors.count
    metrics["comparison.controller_failures"] = list(errors.failures)
    details["table"] = table
    return metrics, details


def _contexts(sel: Selection, base, variants: dict, train_metrics: dict, details: dict):
    """Each selected loop's context (a variant's own trained weights), the learned ones' (steps, wall s) of training
    and their learning curves."""
    from wmr_sim import registry

    steps_per_cycle = len(cmd.supervised_drive())
    dhp = (len(train_metrics.get("train.rms_v_by_cycle", [])) * steps_per_cycle, loop_training_wall(train_metrics))
    learned = {"dhp": dhp, "dhp_frozen": dhp}
    histories = {"dhp": dhp_history(train_metrics, steps_per_cycle)} if "dhp" in sel.loops else {}
    contexts = {}
    for name in sel.loops:
        if name in variants:  # the trained weights of its own training
            vvnc, vmetrics = variants[name]
            contexts[name] = base.with_(trained=vvnc)
            learned[name] = (
                len(vmetrics.get("train.rms_v_by_cycle", [])) * steps_per_cycle,
                loop_training_wall(vmetrics),
            )
            histories[name] = dhp_history(vmetrics, steps_per_cycle)
        elif name in ("sac", "ppo"):  # trained here, per seed (`_rl_rows`)
            continue
        elif registry.entry(name).training not in (None, "dhp"):  # a learner whose training was not given
            details.setdefault("untrained", []).append(name)
        else:
            contexts[name] = base
    return contexts, learned, histories


def _tune(settings: Settings, sel: Selection, plant, details: dict, *, quick: bool, progress: bool):
    """The classic loops' gains tuned on eq. (27) (those without options of their own) and their scores."""
    from wmr_sim.io.pool import fork_map
    from wmr_sim.studies.classic import tune_velocity_baseline

    def tune(kind: str):
        t0 = time.perf_counter()
        g, tried = tune_velocity_baseline(settings, kind, plant=plant, **(QUICK_GRIDS if quick else {}))
        return g, tried, time.perf_counter() - t0

    gains, scores = {}, {}
    kinds = [k for k in CLASSIC if k in sel.loops and not settings.controllers.get(k)]
    for kind, (g, tried, wall) in zip(kinds, fork_map(tune, kinds, settings.compare.workers), strict=True):
        gains[kind], scores[kind] = g, min(s for _, s in tried)
        details["tuning"][kind] = {
            "kp": g.kp,
            "ki": g.ki,
            "score": scores[kind],
            "grid_points": len(tried),
            "wall_s": wall,
        }
        log("compare", f"{kind} tuned on eq. (27): Kp {g.kp:g}/s, Ki {g.ki:g}/s² (score {scores[kind]:.2f})", progress)
    return gains, scores


@dataclasses.dataclass
class _Phase:
    """What the velocity tests and the drives share: the settings, the plant, how a loop is made, the table they fill
    row by row (a stopped run keeps the rows that finished: `compare`) and the controllers' faults."""

    settings: Settings
    plant: object
    make_loop: object
    table: dict
    errors: _Errors
    progress: bool


def _velocity_rows(ph: _Phase, names: list[str], learned: dict) -> None:
    """Every loop of `names` × the velocity tests into the table, each row as it finishes, then in `names`' order.
    A controller's exception (``sys.exit`` too) or the death of its process fails its row only."""
    s = ph.settings

    def one(job):
        exp, name = job
        commands = VELOCITY_EXPERIMENTS[exp]()
        t0 = time.perf_counter()
        try:
            loop = ph.make_loop(name)
            row = velocity_row(ph.plant, loop, commands, s.train.feedback, s.constraints, s.limits.episode_s)
            fault = None
        except (Exception, SystemExit) as exc:  # the controller's own fault: this row fails, the comparison goes on
            row, fault = None, (f"{exp} / {name}", exc)
        # the wall per control step, plant and loop together (the plant alone: `wmr bench`)
        return _carry_fault((row, fault)), (time.perf_counter() - t0) / len(commands) * 1e6

    jobs = [(exp, name) for exp in VELOCITY_EXPERIMENTS for name in names]

    def put(k: int, result) -> None:
        (row, fault), us = result
        exp, name = jobs[k]
        if fault is not None:
            row = _failed_row(VELOCITY_METRICS, ph.errors(*fault))
        row["us_per_step"] = us
        if name in learned:
            row.update(training_steps=learned[name][0], training_wall_s=learned[name][1])
        ph.table.setdefault(exp, {})[name] = row

    def died(job, cause):
        return (None, (f"{job[0]} / {job[1]}", cause)), float("nan")

    _guarded_map(one, jobs, s.compare.workers, put, died)
    for exp in VELOCITY_EXPERIMENTS:  # the experiments' and the loops' order (the rows finish in any)
        got = ph.table.pop(exp, {})
        ph.table[exp] = {n: got[n] for n in names if n in got}
        log("compare", f"{exp}: " + ", ".join(f"{n} v {r['rms_v']:.4f}" for n, r in ph.table[exp].items()), ph.progress)


def _rl_rows(ph: _Phase, algo: str, steps: int, out: Path, details: dict, histories: dict, *, quick: bool) -> None:
    """SAC's or PPO's rows: the mean over its seeds (each trained `steps` steps), its learning curves."""
    s = ph.settings
    if s.train.plant != "mujoco":
        details[f"{algo}_skipped"] = f"{algo.upper()} trains on the MuJoCo plant only (train.plant is not 'mujoco')"
        return
    seeds = 1 if quick else getattr(s.compare, f"{algo}_seeds")
    results = _run_rl(algo, s, out, steps=steps, seeds=seeds, progress=ph.progress)
    details[algo] = [
        {
            "seed": r["seed"],
            "wall_s": r["wall_s"],
            **{f"{e}.{k}": v for e in r["rows"] for k, v in r["rows"][e].items()},
        }
        for r in results
    ]
    for exp in VELOCITY_EXPERIMENTS:
        ph.table[exp][algo] = _mean_rows([r["rows"][exp] for r in results])
        ph.table[exp][algo].update(training_steps=steps, training_wall_s=float(np.mean([r["wall_s"] for r in results])))
    for r in results:
        histories[f"{algo}_seed{r['seed']}"] = [(st, w, v) for st, w, v, _ in r["history"]]
    details[f"{algo}_setup"] = getattr(s.compare, f"{algo}_setup")
    details[f"{algo}_steps"] = steps


def _path_postures(settings: Settings, sel: Selection, details: dict, path_steps: dict, progress: bool) -> dict:
    """The posture controllers of the drives: the selected ones by name, and SAC and PPO trained on WMR-Path-v0
    (`path_steps[algo]` > 0, the MuJoCo plant)."""
    postures: dict = {p: p for p in sel.postures}
    for algo, steps in path_steps.items():
        if steps <= 0 or settings.train.plant != "mujoco" or not sel.sac_path:
            continue
        from wmr_sim.envs.rl_baseline import PATH_SETUPS, path_posture_controller, train_path

        log(
            "compare",
            f"{algo.upper()} on WMR-Path-v0: {steps} steps on random paths (seed {settings.train.seed})",
            progress,
        )
        model = train_path(steps, setup=PATH_SETUPS[algo], seed=settings.train.seed, plant_config=settings.plant)
        postures[algo] = functools.partial(path_posture_controller, model, dt=settings.plant.dt)
        details[f"{algo}_path"] = {"steps": steps, "train_wall_s": model.wmr_train_wall_s}
    return postures


def _drive_loops(settings: Settings, sel: Selection, contexts: dict, best: str | None) -> list[str]:
    """The loops behind the posture controllers: --drive-loops, or `DRIVE_LOOPS` and every loop not built in."""
    if sel.drive_loops is not None:
        return [n for n in sel.drive_loops if n in contexts]
    defaults = set(default_velocity_loops(settings, sac=True, ppo=True))
    loops = [n for n in ("dhp", best, "lqr", "mpc") if n in contexts]
    return loops + [n for n in contexts if n not in defaults and n not in loops]


def _drive_where(job) -> str:
    exp, *_, name, loop_name = job
    return f"{exp} / {name}+{loop_name}"


def _drive_rows(ph: _Phase, postures: dict, loops: list[str], *, inverse, checkpoint, quick: bool) -> None:
    """Every (posture controller, loop) pair (`drive_pairs`) on every path into the table, each row as it finishes,
    then in the pairs' order. An episode that could not go on (`EpisodeFailed`) fails its row; a controller's
    exception (``sys.exit`` too) or the death of its process fails it with its traceback in errors.log."""
    from wmr_sim.studies.experiments import run_drive
    from wmr_sim.tasks.episodes import EpisodeFailed

    s = ph.settings
    pairs = drive_pairs(list(postures), loops, quick=quick)
    jobs = [(exp, path, gamma, name, lp) for exp, (path, gamma) in DRIVE_EXPERIMENTS.items() for name, lp in pairs]

    def one(job) -> tuple[dict | None, tuple | None]:
        exp, path_name, gamma, name, loop_name = job
        posture = postures[name]
        try:
            ep, ref = run_drive(
                s,
                ph.make_loop(loop_name),
                inverse,
                path_name=path_name,
                posture=posture() if callable(posture) else posture,
                arc_gamma=gamma,
                start_heading=None,
                plant=ph.plant,
                trained=checkpoint,
            )
            return drive_row(ep, ref, s.constraints), None
        except EpisodeFailed as exc:  # the plant, the wall-clock limit, a controller's output: this row fails
            return _failed_row(DRIVE_METRICS, str(exc)), None
        except (Exception, SystemExit) as exc:  # the controller's own fault: this row fails, the comparison goes on
            return None, (_drive_where(job), exc)

    def put(k: int, result) -> None:
        row, fault = result
        if fault is not None:
            row = _failed_row(DRIVE_METRICS, ph.errors(*fault))
        exp, *_, name, loop_name = jobs[k]
        ph.table.setdefault(exp, {})[f"{name}+{loop_name}"] = row

    _drive_matrix(one, jobs, s.compare.workers, on_row=put, where=_drive_where)
    for exp in DRIVE_EXPERIMENTS:  # the pairs' order (the rows finish in any)
        if exp in ph.table:
            got = ph.table.pop(exp)
            ph.table[exp] = {f"{n}+{lp}": got[f"{n}+{lp}"] for n, lp in pairs if f"{n}+{lp}" in got}
            rms = ", ".join(f"{n} {r['rms_cross_track_m']:.4f} m" for n, r in ph.table[exp].items())
            log("compare", f"{exp}: {rms}", ph.progress)


RL_PACKAGES = ("gymnasium", "stable_baselines3")
"""What the SAC and PPO baselines need: the `rl` extra."""


def check_rl_extra() -> None:
    """Refuse, before any work, a comparison with SAC when the `rl` extra is not installed; say how to get it."""
    import importlib.util

    missing = [m for m in RL_PACKAGES if importlib.util.find_spec(m) is None]
    if missing:
        raise ConfigError(
            "wmr compare trains SAC and PPO (compare.sac_steps, sac_path_steps, ppo_steps, ppo_path_steps > 0), which "
            f"needs {', '.join(missing)}: install the rl extra with the project's torch pin, e.g. pip install "
            "'wmr-dhp[rl]' (in a checkout: pip install -e '.[rl]'), or pass --sac-steps 0 --sac-path-steps 0 "
            "--ppo-steps 0 --ppo-path-steps 0"
        )


def compare(
    settings: Settings,
    out: str | Path,
    *,
    checkpoint: str | Path | None = None,
    quick: bool = False,
    progress: bool = True,
    sink=None,
    controllers: list[str] | None = None,
    add: list[str] = (),
    drive_loops: list[str] | None = None,
) -> dict:
    """`wmr compare`: train DHP (or load `checkpoint`) and every other learner selected, then `run_comparison`;
    writes the run directory (metrics.json, table.csv, report.md, figures/, errors.log when a controller raised).
    `controllers` (only these) or `add` (the defaults plus these): names of `wmr_sim.registry`."""
    from wmr_sim import registry
    from wmr_sim.studies.experiments import load_inverse_model, load_trained, train

    c = settings.compare
    wants_rl = controllers is None or any(n in ("sac", "ppo") for n in controllers)
    if wants_rl and (c.sac_steps or c.sac_path_steps or c.ppo_steps or c.ppo_path_steps):
        check_rl_extra()
    sel = select(settings, controllers, add, sac=c.sac_steps > 0, ppo=c.ppo_steps > 0, drive_loops=drive_loops)
    out = runs.prepare_out_dir(out)
    if quick:
        settings = dataclasses.replace(settings, train=dataclasses.replace(settings.train, cycles=5))
    sac_steps = QUICK_SAC_STEPS if quick and c.sac_steps else c.sac_steps
    sac_path_steps = QUICK_SAC_STEPS * 4 if quick and c.sac_path_steps else c.sac_path_steps
    ppo_path_steps = QUICK_SAC_STEPS * 4 if quick and c.ppo_path_steps else c.ppo_path_steps
    ppo_steps = QUICK_SAC_STEPS if quick and c.ppo_steps else c.ppo_steps
    run_table = {"checkpoint": str(checkpoint or ""), "quick": quick, "loops": sel.loops, "postures": sel.postures}
    runs.write_text(out / "config.toml", dump_toml({**settings.to_dict(), "compare_run": run_table}))
    t0 = time.perf_counter()
    # DHP's training (its VNC, the PNC's inverse model) only when a selected controller copies it
    drives_pnc = "pnc" in sel.postures  # the PNC needs DHP's training and its inverse model's LM fit
    needs_dhp = any(registry.entry(n).training == "dhp" for n in sel.loops) or drives_pnc
    vnc = inverse = None
    train_metrics: dict = {}
    if needs_dhp and checkpoint is None:
        log("compare", f"training DHP: {settings.train.cycles} cycles of eq. (27) → {out / 'dhp'}", progress)
        train_metrics = train(settings, out / "dhp", progress=progress, sink=sink, fit_pnc=drives_pnc)
        checkpoint = out / "dhp"
    elif checkpoint is not None:
        mfile = Path(checkpoint) / "metrics.json"
        train_metrics = json.loads(mfile.read_text()) if mfile.is_file() else {}
    if checkpoint is not None:
        vnc = load_trained(checkpoint, settings)
        inverse = load_inverse_model(checkpoint, settings) if drives_pnc else None
    trained = _train_learners(settings, sel, out, progress=progress, sink=sink)
    partial: dict = {}
    try:
        metrics, details = run_comparison(
            settings,
            vnc,
            inverse,
            train_metrics=train_metrics,
            out=out,
            sac_steps=sac_steps,
            sac_path_steps=sac_path_steps,
            ppo_path_steps=ppo_path_steps,
            ppo_steps=ppo_steps,
            quick=quick,
            progress=progress,
            variants=trained,
            selection=sel,
            checkpoint=Path(checkpoint) if checkpoint is not None else None,
            partial=partial,
        )
    except BaseException as exc:  # Ctrl-C, SIGTERM, a failure: the rows that finished are kept
        keep_finished(out, partial, exc)
        raise
    metrics["timing.compare_wall_s"] = time.perf_counter() - t0
    write_outputs(out, metrics, details, settings)
    log("compare", f"done in {metrics['timing.compare_wall_s']:.0f} s → {out}/report.md", progress)
    return metrics


def failure_summary(failures: list[dict], most: int = 5) -> str:
    """`_Errors.failures` in a line: each distinct error once, with the first row it failed and how many more."""
    by_error: dict[str, list[str]] = {}
    for f in failures:
        by_error.setdefault(f["error"], []).append(f["row"])
    said = [
        f"{rows[0]}{f' and {len(rows) - 1} more row(s)' if len(rows) > 1 else ''}: {error}"
        for error, rows in list(by_error.items())[:most]
    ]
    more = len(by_error) - most
    return "; ".join(said) + (f"; {more} other error(s)" if more > 0 else "")


INCOMPLETE = "comparison.incomplete"
"""The metrics.json key of a comparison that stopped before its end: why (its table holds the rows that finished)."""


def keep_finished(out: Path, partial: dict, exc: BaseException) -> int:
    """A stopped comparison's finished rows (`run_comparison`'s `partial`) written to table.csv, metrics.json and
    report.md, which say it stopped and why (``comparison.incomplete``); returns the number of rows (0: nothing
    written). Writes the table first: a second interrupt while writing still leaves it."""
    table = {e: rows for e, rows in partial.get("table", {}).items() if rows}
    n = sum(len(rows) for rows in table.values())
    if not n:
        return 0
    why = "interrupted by Ctrl-C or SIGTERM" if isinstance(exc, KeyboardInterrupt) else f"{type(exc).__name__}: {exc}"
    write_table_csv(table, out / TABLE_FILE)
    errors = partial.get("errors")
    metrics = {**flat_metrics(table), INCOMPLETE: why}
    if errors is not None:
        metrics["comparison.controller_errors"] = errors.count
        metrics["comparison.controller_failures"] = list(errors.failures)
    runs.write_json(out / "metrics.json", metrics)
    note = f"**Incomplete**: the comparison stopped, {why}; the {n} row(s) below are those that finished.\n"
    runs.write_text(out / "report.md", "# Controller comparison (`wmr compare`)\n\n" + note + tables_md(table) + "\n")
    return n


def _train_learners(settings: Settings, sel: Selection, out: Path, *, progress: bool, sink) -> dict:
    """The selected learners other than DHP (the VNC's options, the designs), each trained as DHP was into
    ``out/<name>``: name → (its trained VNC, its training's metrics)."""
    from wmr_sim import registry
    from wmr_sim.studies.experiments import load_trained, train

    trained = {}
    for name in sel.loops:
        training = registry.entry(name).training
        if training in (None, "dhp"):
            continue
        vs = dataclasses.replace(settings, vnc=registry.learner_vnc(settings.vnc, training))
        log("compare", f"training {name} → {out / name}", progress)
        vm = train(vs, out / name, progress=progress, sink=sink, fit_pnc=False)  # the PNC in front is DHP's
        if not name.startswith("dhp_"):  # a design is tested without its training's excitation
            vs = dataclasses.replace(vs, vnc=dataclasses.replace(vs.vnc, excitation=0.0))
        trained[name] = (load_trained(out / name, vs), vm)
    return trained


def write_outputs(out: Path, metrics: dict, details: dict, settings: Settings | None) -> None:
    """metrics.json, details.json, table.csv, figures/ and report.md of a comparison."""
    runs.write_json(out / "metrics.json", metrics)
    runs.write_json(out / "details.json", {k: v for k, v in details.items() if k != "table"})
    write_table_csv(details["table"], out / TABLE_FILE)
    figures(details["table"], out / "figures")
    head = "# Controller comparison (`wmr compare`)\n\n"
    runs.write_text(out / "report.md", head + (report(details, settings) if settings else tables_md(details["table"])))


def flat_metrics(table: dict) -> dict:
    """{experiment: {controller: row}} as metrics.json keys ``comparison.<experiment>.<controller>.<metric>``."""
    return {
        f"comparison.{e}.{c}.{k}": v for e, rows in table.items() for c, row in rows.items() for k, v in row.items()
    }


TABLE_FILE = "table.csv"
"""The comparison as one machine-readable table: a row per (experiment, controller), a column per metric."""


def write_table_csv(table: dict, path: Path) -> None:
    import csv
    import io

    cols: list[str] = []
    for rows in table.values():
        for r in rows.values():
            cols += [k for k in r if k not in cols]
    buf = io.StringIO()
    w = csv.DictWriter(buf, ["experiment", "controller", *cols], lineterminator="\n")
    w.writeheader()
    for exp, rows in table.items():
        for name, r in rows.items():
            w.writerow({"experiment": exp, "controller": name, **{k: _csv(r.get(k)) for k in cols}})
    runs.write_text(path, buf.getvalue())


def _csv(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)  # every digit: a merged report equals the original
    return v


def read_table_csv(path: Path) -> dict:
    """A `write_table_csv` file back as {experiment: {controller: row}} (numbers as floats, exactly). A file that is
    not one — not UTF-8, empty, header only, cut mid-row, a row of another width — is refused (`ConfigError`
    naming it and the line)."""
    import csv
    import io

    try:
        text = Path(path).read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{str(path)!r} is not UTF-8 text (byte {exc.start}): not a `wmr compare` table") from None
    except OSError as exc:
        raise ConfigError(f"{str(path)!r} cannot be read: {exc.strerror or exc}") from None
    try:
        lines = list(csv.reader(io.StringIO(text, newline=""), strict=True))
    except csv.Error as exc:
        raise ConfigError(f"{str(path)!r} is not a well-formed CSV table: {exc}") from None
    if not text.strip():
        raise ConfigError(f"{str(path)!r} is empty: not a `wmr compare` table")
    if lines[0][:2] != ["experiment", "controller"]:
        raise ConfigError(f"{str(path)!r} has no header 'experiment,controller,…': not a `wmr compare` table")
    if len(lines) == 1:
        raise ConfigError(f"{str(path)!r} holds a header and no rows: nothing to merge")
    if not text.endswith("\n"):
        raise ConfigError(f"{str(path)!r} ends mid-row (line {len(lines)} is cut short): the run did not finish it")
    head = lines[0]
    unknown = [c for c in head[2:] if c not in TABLE_COLUMNS]
    if unknown or len(set(head)) != len(head) or not any(c in _NUMBER_COLUMNS for c in head[2:]):
        what = f"unknown column(s) {unknown}" if unknown else "no metric column, or a column twice"
        raise ConfigError(
            f"{str(path)!r} line 1: {what} in the header {head}: not a `wmr compare` table (its columns are "
            f"experiment, controller and metrics of {', '.join(TABLE_COLUMNS)})"
        )
    table: dict = {}
    seen: dict = {}
    for n, cells in enumerate(lines[1:], start=2):
        if len(cells) != len(head):
            raise ConfigError(
                f"{str(path)!r} line {n}: {len(cells)} cells under {len(head)} columns: the table is damaged"
            )
        exp, name = cells[0], cells[1]
        if not exp or not name:
            raise ConfigError(f"{str(path)!r} line {n}: a row without its experiment or controller")
        first = seen.get((exp, _same(name)))
        if first is not None:
            same = "" if first == name else f" (as {first!r}: the same file)"
            raise ConfigError(f"{str(path)!r} line {n}: a second row of {exp} / {name}{same}")
        seen[(exp, _same(name))] = name
        table.setdefault(exp, {})[name] = {
            k: _cell(v, k, f"{str(path)!r} line {n}") for k, v in zip(head[2:], cells[2:], strict=True) if v != ""
        }
    return table


def _same(name: str) -> tuple:
    """What identifies a table's controller: each part of a drive row's ``posture+loop`` by
    `wmr_sim.registry.canonical`, so a controller file spelt two ways (``ctl/a.py:make``, ``./ctl/a.py:make``) is
    one."""
    from wmr_sim.registry import canonical

    try:
        return tuple(canonical(part) for part in name.split("+"))
    except (OSError, RuntimeError, ValueError):  # a name no path resolves: only itself
        return (name,)


_TEXT_COLUMNS = ("failure",)
_FLAG_COLUMNS = ("reached_end",)
_NUMBER_COLUMNS = tuple(
    dict.fromkeys(
        (*VELOCITY_METRICS, "rms_v_std", "rms_w_std", "seeds", "failed_seeds", *DRIVE_METRICS, *LEARNED_METRICS)
        + ("us_per_step",)
    )
)
TABLE_COLUMNS = (*_NUMBER_COLUMNS, *_FLAG_COLUMNS, *_TEXT_COLUMNS)
"""The metric columns a `write_table_csv` table may hold (after experiment, controller); `read_table_csv` refuses
any other."""


def _cell(v: str, column: str, where: str):
    """One cell of `column` as written: a number (int or float, NaN and ±inf included), True/False of a flag, the
    text of a failure; anything else a ConfigError naming `where` and the column."""
    if column in _TEXT_COLUMNS:
        return v
    if column in _FLAG_COLUMNS and v in ("True", "False"):
        return v == "True"
    try:
        return int(v) if v.lstrip("-").isdigit() else float(v)
    except ValueError:
        raise ConfigError(f"{where}, column {column}: {v!r} is not a number") from None


def merge(run_dirs: list[str | Path], out: str | Path) -> dict:
    """`wmr compare --merge RUN_DIR…`: the tables of earlier comparisons joined into one report in `out`. A
    controller in several runs keeps the first run's name and gets ``@<run folder>`` in the others."""
    dirs = [Path(d) for d in run_dirs]
    for d in dirs:
        if not (d / TABLE_FILE).is_file():
            raise ConfigError(f"--merge {str(d)!r} holds no {TABLE_FILE} (not a `wmr compare` run directory)")
    if len({d.resolve() for d in dirs}) != len(dirs):
        raise ConfigError("--merge: a run directory is given twice")
    tables = []
    for d in dirs:  # every table read (a damaged one refused) before anything is written
        try:
            tables.append(read_table_csv(d / TABLE_FILE))
        except ConfigError as exc:
            raise ConfigError(f"--merge {str(d)!r}: {exc}") from None
    out = runs.prepare_out_dir(out)
    table: dict = {}
    for d, source in zip(dirs, tables, strict=True):
        for exp, rows in source.items():
            merged = table.setdefault(exp, {})
            spelt = {_same(k): k for k in merged}  # a controller file spelt two ways is one controller
            for name, row in rows.items():
                first = spelt.get(_same(name))
                merged[name if first is None else f"{first}@{d.name}"] = row
    order = [*VELOCITY_EXPERIMENTS, *DRIVE_EXPERIMENTS]
    table = {e: table[e] for e in sorted(table, key=lambda e: order.index(e) if e in order else len(order))}
    metrics = flat_metrics(table)
    metrics["comparison.merged_from"] = [str(d) for d in dirs]
    write_outputs(out, metrics, {"table": table, "merged_from": [str(d) for d in dirs]}, None)
    return metrics


# ------------------------------------------------------------------------------------------- outputs
def figures(table: dict, figs: Path) -> list[Path]:
    """A bar chart per experiment: RMS v and ω (velocity tests) or RMS and max cross-track (drives)."""
    from wmr_sim.io.figures import comparison_figure

    made = []
    for exp, rows in table.items():
        if exp in VELOCITY_EXPERIMENTS:
            metrics = ("rms_v", "rms_w", "rms_v_settled", "rms_w_settled")
            ylabel = "RMS error [m/s, rad/s]"
        else:
            metrics = ("rms_cross_track_m", "max_cross_track_m") + (("overshoot_m",) if "right_turn" in exp else ())
            ylabel = "cross-track error [m]"
        made.append(comparison_figure(rows, metrics, figs / f"compare_{exp}.png", title=exp, ylabel=ylabel))
    return made


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "—"
        return f"{v:.4f}" if abs(v) < 100 else f"{v:.0f}"
    return str(v)


_TITLES = {
    "eq27": "Eq. (27), the training pattern (DHP: one more cycle after training; classic loops: their tuning run)",
    "eq28": "Eq. (28), the velocity test",
    "cosine": "Eq. (29) cosine path",
    "right_turn": "Right turn, no arc-line",
    "right_turn_arc_line": f"Right turn, arc-line γ = {ARC_GAMMA}",
    "decaying_sine": "Eq. (30) decaying sinusoid",
}


def report(details: dict, settings: Settings) -> str:
    """The comparison as Markdown: tuned gains, a table per experiment, tracking levels reached."""
    table = details["table"]
    lines = []
    t = details["tuning"]
    if t:
        lines.append(
            "Classic loops tuned on eq. (27) only (grid of Kp × Ki/Kp, score RMS v/floor + RMS ω/floor): "
            + "; ".join(f"{k} Kp {v['kp']:g}/s, Ki {v['ki']:g}/s² (score {v['score']:.2f})" for k, v in t.items())
            + f". Best classic loop (used under the posture controllers): **{details['best_classic']}**."
        )
    sel = details.get("selection")
    if sel:
        behind = ", ".join(details.get("drive_loops", [])) or "—"
        lines.append(
            f"\nVelocity loops: {', '.join(sel['loops']) or 'none'}; posture controllers: "
            f"{', '.join(sel['postures']) or 'none'}, each in front of {behind}."
        )
    for algo in ("sac", "ppo"):
        label = algo.upper()
        if algo in details:
            seeds = ", ".join(
                f"seed {r['seed']}: eq28 v {r['eq28.rms_v']:.4f} ω {r['eq28.rms_w']:.4f} ({r['wall_s']:.0f} s)"
                for r in details[algo]
            )
            lines.append(
                f"\n{label}: setup `{details[f'{algo}_setup']}` (`wmr_sim.envs.rl_baseline`), "
                f"{details[f'{algo}_steps']} "
                f"steps per seed; the row is the mean over {len(details[algo])} seed(s) ({seeds})."
            )
        elif f"{algo}_skipped" in details:
            lines.append(f"\n{label} left out: {details[f'{algo}_skipped']}.")
        else:
            lines.append(f"\n{label} left out (compare.{algo}_steps = 0; `wmr compare` trains it).")
    for algo in ("sac", "ppo"):
        if f"{algo}_path" in details:
            sp = details[f"{algo}_path"]
            lines.append(
                f"\n{algo.upper()} as a posture controller (rows `{algo}+…` of the path tables): {sp['steps']} "
                f"steps on `WMR-Path-v0` with random paths (none of the test paths) over the computed-torque loop, "
                f'{sp["train_wall_s"]:.0f} s (`rl_baseline.PATH_SETUPS["{algo}"]`).'
            )
    lines.append(tables_md(table))
    if details.get("errors"):
        lines.append(f"\n{details['errors']} row(s) failed with an exception of their controller (errors.log).")
    lv = details.get("levels", {})
    if lv:
        lines.append(_levels_md(lv, settings))
    return "\n".join(lines) + "\n"


def tables_md(table: dict) -> str:
    """A Markdown table per experiment."""
    lines = []
    for exp, rows in table.items():
        cols = VELOCITY_METRICS if exp in VELOCITY_EXPERIMENTS else DRIVE_METRICS
        # the constraint counts stay in metrics.json; the report shows their time fractions
        cols = [c for c in cols if any(c in r for r in rows.values()) and not c.endswith("_violations")]
        extra = [c for c in (*LEARNED_METRICS, "us_per_step") if any(c in r for r in rows.values())]
        lines += ["", f"### {_TITLES.get(exp, exp)}", "", "| controller | " + " | ".join(cols + extra) + " |"]
        lines.append("|" + " --- |" * (1 + len(cols) + len(extra)))
        for name, r in rows.items():
            cells = [_fmt(r.get(c, float("nan"))) for c in cols + extra]
            note = f" ({r['failure']})" if r.get("failure") else ""
            lines.append(f"| {name}{note} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _levels_md(lv: dict, settings: Settings) -> str:
    lines = []
    if lv:
        levels = [x["level"] for x in next(iter(lv.values()))]
        lines += ["", "### Steps (and training wall seconds) to reach an eq. (27) RMS v level", ""]
        lines.append(
            "DHP: the RMS of each training cycle (learning on); SAC, PPO: a deterministic eq. (27) episode every "
            f"{settings.compare.sac_eval_every} / {settings.compare.ppo_eval_every} steps. — : not reached within "
            "the budget."
        )
        lines += ["", "| controller | " + " | ".join(f"≤ {x:g} m/s" for x in levels) + " |"]
        lines.append("|" + " --- |" * (1 + len(levels)))
        for name, rows in lv.items():
            cells = [f"{r['steps']} ({r['wall_s']:.0f} s)" if r["steps"] is not None else "—" for r in rows]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
