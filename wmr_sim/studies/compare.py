"""`wmr compare`: every controller on the same plant, commands, paths, seed and metrics.

Velocity loops (measurements and (v_d, ω_d) in, wheel torques out) × the velocity tests:

- ``dhp``: the trained VNC, learning on (as in the paper's tests); ``dhp_frozen``: its weights frozen;
- ``dhp_<variant>``: the VNC with its options (`controllers.adp.VARIANTS`, `compare.dhp_variants`), each
  trained as DHP is, learning on;
- ``pi`` and ``computed_torque`` (`controllers.baselines`), each tuned automatically on eq. (27) only
  (`wmr_sim.catalogue.build.tune_velocity_baseline`);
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
import importlib.util
import json
import os
import time
import traceback
from pathlib import Path

import numpy as np

from wmr_sim import registry
from wmr_sim.catalogue.build import tune_velocity_baseline
from wmr_sim.catalogue.learners import learner_vnc
from wmr_sim.controllers import POSTURES
from wmr_sim.io import runs
from wmr_sim.io.pool import fork_map, run_tasks
from wmr_sim.io.progress import log
from wmr_sim.settings import ConfigError, Settings, dump_toml
from wmr_sim.studies import model_record
from wmr_sim.studies.compare_pool import carry_fault, guarded_map
from wmr_sim.studies.compare_report import (  # noqa: F401 - the outputs' names that callers and tests read here
    INCOMPLETE,
    LEARNED_METRICS,
    TABLE_FILE,
    failure_summary,
    flat_metrics,
    keep_finished,
    read_table_csv,
    write_outputs,
    write_table_csv,
)
from wmr_sim.studies.experiments import load_inverse_model, load_trained, make_plant, run_drive, train
from wmr_sim.tasks import commands as cmd
from wmr_sim.tasks import paths
from wmr_sim.tasks.episodes import EpisodeFailed
from wmr_sim.tasks.rows import (
    DRIVE_EXPERIMENTS,
    DRIVE_METRICS,
    VELOCITY_EXPERIMENTS,
    VELOCITY_METRICS,
    drive_row,
    velocity_row,
)

CLASSIC = ("pi", "computed_torque")


QUICK_GRIDS = dict(kp_grid=(20.0, 50.0), ratio_grid=(0.0, 10.0))
"""`--quick`: a 2 × 2 tuning grid instead of 6 × 5 (checks the plumbing, not the gains; the drives: `drive_pairs`)."""


QUICK_SAC_STEPS = 300


def _rl_job(job: tuple) -> dict:
    """Train one seed of an RL baseline (SAC or PPO) and test it (a process-pool task: imports torch/SB3 only
    here). `job`: (algo, seed, steps, setup name, settings, eval every, feedback, actor file, progress); it trains and
    tests on the settings' MuJoCo plant, its robot file and mismatches (`make_plant`)."""
    import torch

    from wmr_sim.envs import rl_baseline as rl

    algo, seed, steps, setup_name, settings, eval_every, feedback, actor, progress = job
    plant_source = functools.partial(make_plant, settings, "mujoco")
    torch.set_num_threads(1)
    setup = rl.ALGOS[algo][1][setup_name].small_budget(steps)  # a tiny budget (tests, --quick) still updates
    label = algo.upper()

    def tell(n: int, ev: float, ew: float) -> None:
        log("compare", f"  {label} seed {seed}: {n}/{steps} steps, eq. (27) RMS v {ev:.4f} ω {ew:.4f}", progress)

    model = rl.train(steps, setup=setup, seed=seed, plant_config=plant_source, eval_every=eval_every, progress=tell)
    rl.save_actor(model, actor, setup=setup)
    plant = plant_source()
    # the saved actor through the registry, as any run names it ([controllers.sac] actor = ...)
    ctx = registry.ControllerContext(settings=settings, options={"actor": actor, "setup": setup_name})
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
            settings,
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


def _drive_matrix(fn, jobs: list, workers: int = 0, *, on_row=None, where=str) -> list:
    """`fn(job)` → (row, fault) for every job, in order, on forked workers (`guarded_map`: they inherit the trained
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

    guarded_map(
        lambda job: carry_fault(fn(job)),
        [jobs[i] for i in order],
        workers,
        done,
        lambda job, cause: (None, (where(job), cause)),
    )
    return out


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
        return carry_fault((row, fault)), (time.perf_counter() - t0) / len(commands) * 1e6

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

    guarded_map(one, jobs, s.compare.workers, put, died)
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
        plant_source = functools.partial(make_plant, settings, "mujoco")
        model = train_path(steps, setup=PATH_SETUPS[algo], seed=settings.train.seed, plant_config=plant_source)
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
    model_record.record(out, settings)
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


def _train_learners(settings: Settings, sel: Selection, out: Path, *, progress: bool, sink) -> dict:
    """The selected learners other than DHP (the VNC's options, the designs), each trained as DHP was into
    ``out/<name>``: name → (its trained VNC, its training's metrics)."""
    trained = {}
    for name in sel.loops:
        training = registry.entry(name).training
        if training in (None, "dhp"):
            continue
        vs = dataclasses.replace(settings, vnc=learner_vnc(settings.vnc, training))
        log("compare", f"training {name} → {out / name}", progress)
        vm = train(vs, out / name, progress=progress, sink=sink, fit_pnc=False)  # the PNC in front is DHP's
        if not name.startswith("dhp_"):  # a design is tested without its training's excitation
            vs = dataclasses.replace(vs, vnc=dataclasses.replace(vs.vnc, excitation=0.0))
        trained[name] = (load_trained(out / name, vs), vm)
    return trained
