"""`wmr sweep`: sim-to-model mismatch studies (issue 7).

A sweep file (TOML) names the axes — each a setting of the plant (`[plant]`, what the real robot does) or
of the controllers' model (`[model]`, `[vnc] model_b`) with its values — the controllers, the experiments
and the seeds:

    [sweep]
    name = "friction"
    controllers = ["dhp", "dhp_frozen", "pi", "computed_torque"]
    experiments = ["eq28", "decaying_sine"]
    seeds = [0, 1, 2, 3, 4]
    train_cycles = 500          # DHP's supervised drive per seed, on the unperturbed base plant
    mode = "separate"           # each axis alone around the base ("product": every combination)

    [base.plant]                # settings every cell starts from (tables as in a settings file)
    wheel_damping = 0.02

    [[axis]]
    field = "plant.floor_friction"
    values = [0.6, 0.8, 1.0, 1.5]

    [[axis]]
    name = "lateral_push_N"     # a label (default: the field)
    field = "plant.push"
    template = [2.0, 0.2, 0.0, "$", 0.0]   # "$" takes each value
    range = [0.0, 150.0]        # or values = [...]
    count = 4

What a cell is: one (axis value, controller, experiment, seed). DHP is trained once per seed on the base
settings (the robot the designer had) and then *tested* on the perturbed plant, learning on (``dhp``) or
frozen (``dhp_frozen``); PI and computed torque are tuned once on eq. (27) of the base plant
(`wmr_sim.experiments.tune_velocity_baseline`). Path experiments drive with the PNC of the same seed's
training run in front of each velocity loop. Model perturbations (``model.mass_scale``, ``vnc.model_b``)
change what the controllers assume, at test time; the plant keeps the truth.

Each finished cell is written at once to ``cells/<key>.json`` (atomically); a sweep that is interrupted
resumes with ``wmr sweep --resume DIR`` and recomputes nothing already done. Cells with identical
resolved settings (the base value of each axis) are computed once. A cell that fails (an unstable
plant, a divergence, a drive that does not reach the end) is recorded with ``status = "failed"`` and
its error; the sweep goes on.

Outputs: ``results.parquet`` and ``results.csv`` (one row per cell: its axis and value, controller,
experiment, seed, every resolved setting, every metric, status, error, wall seconds),
``figures/<axis>__<experiment>.png`` (the tracking error against the perturbation, a line per
controller with a band over seeds) and ``report.md``.

Backends: local processes (``--workers N``, default one per core) or Ray tasks (``--backend ray``,
``--ray-address``; a local Ray when none is given). Both run the same `run_cell`, so the rows are
identical for the same seeds (wall seconds aside).
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import os
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controllers import POSTURES
from wmr_sim import runs
from wmr_sim.compare import DRIVE_EXPERIMENTS, DRIVE_METRICS, VELOCITY_EXPERIMENTS, VELOCITY_METRICS
from wmr_sim.settings import _SECTIONS, ConfigError, Settings, build

CONTROLLERS = ("dhp", "dhp_frozen", "pi", "computed_torque")
SWEEP_FILE = "sweep.toml"
SWEEP_KEYS = {"name", "controllers", "experiments", "seeds", "train_cycles", "mode", "posture", "tuning"}
AXIS_KEYS = {"name", "field", "values", "range", "count", "template", "with"}
METRICS = tuple(dict.fromkeys(VELOCITY_METRICS + DRIVE_METRICS))
"""Every metric column of a row (NaN where it does not apply: cross-track on a velocity test, ...)."""
MAIN_METRIC = {"velocity": ("rms_v_settled", "rms_w_settled", "rms_v", "rms_w"), "drive": ("rms_cross_track_m",)}
"""What the figures and report show; the first one in the overview. Settled errors first: eq. (28)'s total RMS
is dominated by its saturated jumps, which no controller can shorten."""


# ----------------------------------------------------------------------------------------- the file
@dataclass(frozen=True)
class Axis:
    """One perturbation: a setting ``section.key`` and the values it takes (each through `template`)."""

    name: str
    field: str
    values: tuple
    template: tuple | None = None
    extra: tuple = ()
    """("section.key", value) pairs set in every cell of this axis (its `with` table), e.g. a payload mass for a
    centre-of-mass axis."""

    def setting(self, value) -> Any:
        """The setting's value for one axis value (the template with "$" replaced, or the value itself)."""
        if self.template is None:
            return value
        return [value if t == "$" else t for t in self.template]


@dataclass(frozen=True)
class SweepSpec:
    name: str
    controllers: tuple[str, ...]
    experiments: tuple[str, ...]
    seeds: tuple[int, ...]
    train_cycles: int = 500
    mode: str = "separate"
    posture: str = "pnc"
    tuning: str = "grid"
    """The classic loops' tuning: "grid" (6 × 5, `controllers.baselines.tune`) or "quick" (2 × 2, for tests)."""
    base: dict = field(default_factory=dict)
    axes: tuple[Axis, ...] = ()
    source: str = ""
    """The sweep file's text (copied into the sweep directory for --resume)."""


def _err(where: str, msg: str) -> ConfigError:
    return ConfigError(f"sweep file {where}: {msg}")


def _axis(i: int, raw: dict, where: str) -> Axis:
    label = f"{where} [[axis]] #{i + 1}"
    if not isinstance(raw, dict):
        raise _err(label, "must be a table")
    unknown = sorted(set(raw) - AXIS_KEYS)
    if unknown:
        raise _err(label, f"unknown key(s) {unknown}; allowed: {sorted(AXIS_KEYS)}")
    fld = raw.get("field")
    if not isinstance(fld, str) or fld.count(".") != 1:
        raise _err(label, f"field must be 'section.key' (e.g. 'plant.floor_friction'), got {fld!r}")
    section, key = fld.split(".")
    if section not in _SECTIONS:
        raise _err(label, f"unknown axis {fld!r}: no settings table [{section}]; allowed: {sorted(_SECTIONS)}")
    names = {f.name for f in dataclasses.fields(_SECTIONS[section])}
    if key not in names:
        raise _err(label, f"unknown axis {fld!r}: [{section}] has no setting {key!r}; allowed: {sorted(names)}")
    name = raw.get("name", fld)
    if not isinstance(name, str) or not name or "/" in name:
        raise _err(label, f"name must be a non-empty string without '/', got {name!r}")
    has_values, has_range = "values" in raw, "range" in raw
    if has_values == has_range:
        raise _err(label, f"axis {name!r} needs exactly one of 'values' or 'range' + 'count'")
    if has_values:
        values = raw["values"]
        if not isinstance(values, list) or not values:
            raise _err(label, f"axis {name!r} has an empty or invalid 'values' list: {values!r}")
    else:
        rng, count = raw["range"], raw.get("count")
        if (
            not isinstance(rng, list)
            or len(rng) != 2
            or not all(isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) for x in rng)
            or rng[0] > rng[1]
        ):
            raise _err(label, f"axis {name!r}: range must be [low, high] with low <= high, got {rng!r}")
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise _err(label, f"axis {name!r}: count must be an integer >= 1 (empty range), got {count!r}")
        if count > 1 and rng[0] == rng[1]:
            raise _err(label, f"axis {name!r}: an empty range {rng!r} cannot hold {count} values")
        values = [float(x) for x in np.linspace(rng[0], rng[1], count)] if count > 1 else [float(rng[0])]
    if len(set(map(repr, values))) != len(values):
        raise _err(label, f"axis {name!r} repeats a value: {values!r}")
    extra = raw.get("with", {})
    if not isinstance(extra, dict):
        raise _err(label, f"axis {name!r}: 'with' must be a table of \"section.key\" = value, got {extra!r}")
    for k in extra:
        sec, _, sk = k.partition(".")
        if sec not in _SECTIONS or sk not in {f.name for f in dataclasses.fields(_SECTIONS[sec])}:
            raise _err(label, f"axis {name!r}: unknown setting {k!r} in 'with'")
    template = raw.get("template")
    if template is not None:
        if not isinstance(template, list) or sum(1 for t in template if t == "$") != 1:
            raise _err(label, f'axis {name!r}: template must be a list with exactly one "$", got {template!r}')
        template = tuple(template)
    return Axis(name=name, field=fld, values=tuple(values), template=template, extra=tuple(sorted(extra.items())))


def parse_sweep(text: str, where: str = "<text>") -> SweepSpec:
    """Parse and validate a sweep file; every cell's settings are built here, before anything runs."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise _err(where, f"is not valid TOML: {exc}") from None
    unknown = sorted(set(data) - {"sweep", "base", "axis"})
    if unknown:
        raise _err(where, f"unknown table(s) {unknown}; allowed: [sweep], [base.*], [[axis]]")
    sw = data.get("sweep")
    if not isinstance(sw, dict):
        raise _err(where, "needs a [sweep] table (name, controllers, experiments, seeds)")
    bad = sorted(set(sw) - SWEEP_KEYS)
    if bad:
        raise _err(where, f"unknown [sweep] key(s) {bad}; allowed: {sorted(SWEEP_KEYS)}")
    controllers = sw.get("controllers", list(CONTROLLERS))
    if not isinstance(controllers, list) or not controllers:
        raise _err(where, f"[sweep] controllers must be a non-empty list, got {controllers!r}")
    for c in controllers:
        if c not in CONTROLLERS:
            raise _err(where, f"unknown controller {c!r}; allowed: {list(CONTROLLERS)}")
    experiments = sw.get("experiments", ["eq28"])
    allowed = [*VELOCITY_EXPERIMENTS, *DRIVE_EXPERIMENTS]
    if not isinstance(experiments, list) or not experiments:
        raise _err(where, f"[sweep] experiments must be a non-empty list, got {experiments!r}")
    for e in experiments:
        if e not in allowed:
            raise _err(where, f"unknown experiment {e!r}; allowed: {allowed}")
    seeds = sw.get("seeds", [0])
    if (
        not isinstance(seeds, list)
        or not seeds
        or not all(isinstance(s, int) and not isinstance(s, bool) and 0 <= s < 2**31 for s in seeds)
        or len(set(seeds)) != len(seeds)
    ):
        raise _err(where, f"[sweep] seeds must be a non-empty list of distinct integers >= 0, got {seeds!r}")
    cycles = sw.get("train_cycles", 500)
    if isinstance(cycles, bool) or not isinstance(cycles, int) or not 4 <= cycles <= 1_000_000:
        raise _err(where, f"[sweep] train_cycles must be an integer in [4, 1000000], got {cycles!r}")
    mode = sw.get("mode", "separate")
    if mode not in ("separate", "product"):
        raise _err(where, f"[sweep] mode must be 'separate' or 'product', got {mode!r}")
    posture = sw.get("posture", "pnc")
    if posture not in POSTURES:
        raise _err(where, f"[sweep] posture must be one of {', '.join(POSTURES)}, got {posture!r}")
    tuning = sw.get("tuning", "grid")
    if tuning not in ("grid", "quick"):
        raise _err(where, f"[sweep] tuning must be 'grid' or 'quick', got {tuning!r}")
    name = sw.get("name", Path(where).stem)
    if not isinstance(name, str) or not name:
        raise _err(where, f"[sweep] name must be a non-empty string, got {name!r}")
    base = data.get("base", {})
    if not isinstance(base, dict) or not all(isinstance(v, dict) for v in base.values()):
        raise _err(where, "[base] must hold settings tables like [base.plant]")
    raw_axes = data.get("axis", [])
    if not isinstance(raw_axes, list):
        raise _err(where, "axes are written [[axis]] (an array of tables)")
    axes = tuple(_axis(i, a, where) for i, a in enumerate(raw_axes))
    if len({a.name for a in axes}) != len(axes):
        raise _err(where, f"axis names repeat: {[a.name for a in axes]}")
    spec = SweepSpec(
        name=name,
        controllers=tuple(controllers),
        experiments=tuple(experiments),
        seeds=tuple(seeds),
        train_cycles=cycles,
        mode=mode,
        posture=posture,
        tuning=tuning,
        base=base,
        axes=axes,
        source=text,
    )
    try:
        base_settings(spec, spec.seeds[0])
    except ConfigError as exc:
        raise _err(where, f"[base]: {exc}") from None
    for point in _points(spec):  # every cell's settings, checked now
        try:
            _cell_settings(spec, point, spec.seeds[0])
        except ConfigError as exc:
            label = ", ".join(f"{a.name} = {v!r}" for a, v in point)
            raise _err(where, f"axis value {label}: {exc}") from None
    return spec


def load_sweep(path: str | Path) -> SweepSpec:
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"sweep file not found: {str(p)!r}")
    return parse_sweep(p.read_text(), str(p))


# ---------------------------------------------------------------------------------------- the cells
def _points(spec: SweepSpec) -> list[tuple[tuple[Axis, Any], ...]]:
    """The perturbation points: each axis value alone ("separate"), or every combination ("product")."""
    if not spec.axes:
        return [()]
    if spec.mode == "product":
        return [tuple(zip(spec.axes, vals, strict=True)) for vals in itertools.product(*(a.values for a in spec.axes))]
    return [((a, v),) for a in spec.axes for v in a.values]


def _overrides(spec: SweepSpec, seed: int, point=()) -> dict:
    ov = {k: dict(v) for k, v in spec.base.items()}
    ov.setdefault("train", {}).update(seed=seed, cycles=spec.train_cycles)
    ov.setdefault("plant", {}).setdefault("fault_seed", seed)
    for axis, value in point:
        for k, v in axis.extra:
            sec, sk = k.split(".", 1)
            ov.setdefault(sec, {})[sk] = v
        section, key = axis.field.split(".")
        ov.setdefault(section, {})[key] = axis.setting(value)
    return ov


def base_settings(spec: SweepSpec, seed: int) -> Settings:
    """The unperturbed settings of one seed: what DHP is trained on and the classic loops are tuned on."""
    return build(_overrides(spec, seed))


def _cell_settings(spec: SweepSpec, point, seed: int) -> Settings:
    return build(_overrides(spec, seed, point))


def _key(payload: dict) -> str:
    return hashlib.sha1(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Cell:
    """One row of the results: its point, controller, experiment, seed and the key of its work."""

    axis: str
    value: Any
    point: tuple
    controller: str
    experiment: str
    seed: int
    settings: dict
    key: str


def cells(spec: SweepSpec) -> list[Cell]:
    out = []
    for point in _points(spec):
        axis = "+".join(a.name for a, _ in point) or "base"
        value = point[0][1] if len(point) == 1 else (json.dumps([v for _, v in point]) if point else "")
        for seed in spec.seeds:
            st = _cell_settings(spec, point, seed).to_dict()
            for ctrl in spec.controllers:
                for exp in spec.experiments:
                    work = {"settings": st, "controller": ctrl, "experiment": exp}
                    if exp not in VELOCITY_EXPERIMENTS:  # the posture controller only matters on a path
                        work["posture"] = spec.posture
                    key = _key(work)
                    out.append(Cell(axis, value, tuple((a.name, v) for a, v in point), ctrl, exp, seed, st, key))
    return out


# ------------------------------------------------------------------------------------- running work
def pretrain(settings_dict: dict, out_dir: str, progress: bool = False) -> dict:
    """DHP's supervised drive (and the PNC's LM fit) on the base settings of one seed (a pool task)."""
    from wmr_sim.experiments import train

    out = Path(out_dir)
    done = out / "metrics.json"
    if done.is_file():
        m = json.loads(done.read_text())
        if m.get("train.cycles_done") == settings_dict["train"]["cycles"]:
            return {"ok": True, "reused": True}
    if out.exists():  # an interrupted training: start it again cleanly
        import shutil

        shutil.rmtree(out)
    from wmr_sim.recording import RerunSink

    try:
        label = f"wmr sweep:   DHP seed {settings_dict['train']['seed']}" if progress else False
        m = train(build(settings_dict), out, progress=label, sink=RerunSink("off"))
    except Exception as exc:  # a diverged training fails the cells that need it, not the sweep
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
    return {"ok": True, "reused": False, "wall_s": m.get("timing.train_wall_s")}


def tune_classic(settings_dict: dict, kind: str, tuning: str = "grid") -> dict:
    """PI or computed-torque gains tuned on eq. (27) of the base plant (a pool task)."""
    from wmr_sim.compare import QUICK_GRIDS
    from wmr_sim.experiments import tune_velocity_baseline

    gains, tried = tune_velocity_baseline(build(settings_dict), kind, **(QUICK_GRIDS if tuning == "quick" else {}))
    return {"kp": gains.kp, "ki": gains.ki, "score": min(s for _, s in tried)}


def run_cell(task: dict) -> dict:
    """One cell: build the plant and controller from the settings, run the experiment, return the metrics.

    Never raises for a failing episode: the row says ``status = "failed"`` and why.
    """
    t0 = time.perf_counter()
    row: dict[str, Any] = {k: float("nan") for k in METRICS}
    row.update(status="ok", error="")
    try:
        row.update(_run_cell(task))
    except Exception as exc:  # an unstable plant, a divergence, a bad checkpoint: recorded, the sweep goes on
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}")
    row["wall_s"] = time.perf_counter() - t0
    return row


def _run_cell(task: dict) -> dict:
    import threadpoolctl

    from controllers.baselines import PIGains
    from wmr_sim.compare import drive_row, velocity_row
    from wmr_sim.experiments import classic_loop, load_inverse_model, load_trained, make_plant, run_drive

    if task.get("pretrain_error"):
        raise RuntimeError(f"DHP pretraining for this seed failed: {task['pretrain_error']}")
    settings = build(task["settings"])
    ctrl, exp = task["controller"], task["experiment"]
    with threadpoolctl.threadpool_limits(1):
        if ctrl in ("dhp", "dhp_frozen"):
            vnc_cfg = dataclasses.replace(settings.vnc, learning=ctrl == "dhp")
            loop = load_trained(task["trained"], dataclasses.replace(settings, vnc=vnc_cfg))
        else:
            g = task["gains"][ctrl]
            loop = classic_loop(settings, ctrl, PIGains(g["kp"], g["ki"]))
        plant = make_plant(settings)
        if exp in VELOCITY_EXPERIMENTS:
            row = velocity_row(plant, loop, VELOCITY_EXPERIMENTS[exp](), settings.train.feedback)
            if "failure" in row:
                return {**{k: v for k, v in row.items() if k != "failure"}, "status": "failed", "error": row["failure"]}
            return row
        path_name, gamma = DRIVE_EXPERIMENTS[exp]
        posture = task["posture"]
        inverse = load_inverse_model(task["trained"], settings) if posture == "pnc" else None
        ep, ref = run_drive(settings, loop, inverse, path_name=path_name, posture=posture, arc_gamma=gamma, plant=plant)
        m = drive_row(ep, ref)
        row = {k: m[k] for k in METRICS if k in m}
        if ep.failure:
            row.update(status="failed", error=ep.failure)
        return row


class _Local:
    """A pool of local processes (spawned: a clean interpreter each, no forked MuJoCo or torch state)."""

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self.pool = None
        if workers > 1:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            self.pool = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"))

    def map_unordered(self, fn, items):
        """Yield (item index, result) as each finishes."""
        if self.pool is None:
            for i, it in enumerate(items):
                yield i, fn(it)
            return
        from concurrent.futures import as_completed

        futures = {self.pool.submit(fn, it): i for i, it in enumerate(items)}
        try:
            for f in as_completed(futures):
                yield futures[f], f.result()
        except BaseException:
            for f in futures:
                f.cancel()
            raise

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)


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
            root = str(Path(__file__).resolve().parent.parent)
            env = {"env_vars": {"PYTHONPATH": root, "OMP_NUM_THREADS": "1"}}
            kw = dict(address=address) if address else dict(num_cpus=workers, include_dashboard=False)
            ray.init(runtime_env=env, log_to_driver=False, configure_logging=False, **kw)

    def map_unordered(self, fn, items):
        remote = self.ray.remote(num_cpus=1)(fn)
        refs = {remote.remote(it): i for i, it in enumerate(items)}
        pending = list(refs)
        while pending:
            done, pending = self.ray.wait(pending, num_returns=1)
            for r in done:
                yield refs[r], self.ray.get(r)

    def close(self) -> None:
        if self._own:
            self.ray.shutdown()


def make_backend(backend: str, workers: int, ray_address: str | None = None):
    if backend == "local":
        return _Local(workers)
    if backend == "ray":
        return _Ray(workers, ray_address)
    raise ConfigError(f"--backend must be 'local' or 'ray', got {backend!r}")


def _log(msg: str, enabled: bool) -> None:
    if enabled:
        print(f"wmr sweep: {msg}", file=sys.stderr, flush=True)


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
    """Run every cell of `spec` into `out` (new, or an earlier run of the same sweep with `resume`)."""
    out = Path(out)
    if resume:
        if not (out / SWEEP_FILE).is_file():
            raise runs.RunDirError(f"--resume {str(out)!r} holds no {SWEEP_FILE} (not a sweep directory)")
    else:
        out = runs.prepare_out_dir(out)
        runs.write_text(out / SWEEP_FILE, spec.source)
    workers = workers or (os.cpu_count() or 1)
    if not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"--workers must be an integer >= 1, got {workers!r}")
    all_cells = cells(spec)
    todo_keys: dict[str, Cell] = {}
    for c in all_cells:
        if not (out / "cells" / f"{c.key}.json").is_file():
            todo_keys.setdefault(c.key, c)
    n_unique = len({c.key for c in all_cells})
    _log(
        f"{spec.name}: {len(all_cells)} cells ({n_unique} distinct), {len(todo_keys)} to run, "
        f"{backend} backend, {workers} worker(s)",
        progress,
    )
    t0 = time.perf_counter()
    ex = make_backend(backend, workers, ray_address)
    try:
        prereq = _prerequisites(spec, out, ex, todo_keys.values(), progress)
        tasks = [
            {
                "settings": c.settings,
                "controller": c.controller,
                "experiment": c.experiment,
                "posture": spec.posture,
                "trained": str(out / "trained" / f"seed{c.seed}"),
                "pretrain_error": prereq["pretrain_errors"].get(c.seed, ""),
                "gains": prereq["gains"],
            }
            for c in todo_keys.values()
        ]
        keys = list(todo_keys)
        done = 0
        t_cells = time.perf_counter()
        for i, row in ex.map_unordered(run_cell, tasks):
            runs.write_json(out / "cells" / f"{keys[i]}.json", row)
            done += 1
            if progress and (done == len(tasks) or done % max(1, len(tasks) // 20) == 0):
                el = time.perf_counter() - t_cells
                _log(
                    f"{done}/{len(tasks)} cells ({el:.0f} s elapsed, ~{el / done * (len(tasks) - done):.0f} s left)",
                    True,
                )
    finally:
        ex.close()
    rows = collect(spec, out, all_cells)
    summary = write_outputs(spec, out, rows)
    summary["timing.sweep_wall_s"] = time.perf_counter() - t0
    summary["sweep.workers"], summary["sweep.backend"] = workers, backend
    runs.write_json(out / "metrics.json", summary)
    _log(f"done in {summary['timing.sweep_wall_s']:.0f} s → {out}/report.md", progress)
    return summary


def _prerequisites(spec: SweepSpec, out: Path, ex, todo, progress: bool) -> dict:
    """Train DHP per seed and tune the classic loops, as needed by the cells still to run (kept on disk)."""
    todo = list(todo)
    seeds = sorted({c.seed for c in todo if c.controller.startswith("dhp") or _needs_pnc(spec, c)})
    gains_file = out / "tuned_gains.json"
    gains = json.loads(gains_file.read_text()) if gains_file.is_file() else {}
    kinds = sorted({c.controller for c in todo if c.controller in ("pi", "computed_torque")} - set(gains))
    items = [
        ("pretrain", s, (base_settings(spec, s).to_dict(), str(out / "trained" / f"seed{s}"), progress)) for s in seeds
    ]
    items += [("tune", k, (base_settings(spec, spec.seeds[0]).to_dict(), k, spec.tuning)) for k in kinds]
    errors: dict[int, str] = {}
    if items:
        _log(f"prerequisites: DHP training for seed(s) {seeds} ({spec.train_cycles} cycles), tuning {kinds}", progress)
    for i, res in ex.map_unordered(_prereq_item, items):
        what, which, _ = items[i]
        if what == "pretrain":
            seed = which
            if not res["ok"]:
                errors[seed] = res["error"]
                _log(f"  DHP training for seed {seed} FAILED: {res['error']}", progress)
            else:
                _log(f"  DHP seed {seed} trained" + (" (reused)" if res.get("reused") else ""), progress)
        else:
            gains[which] = res
            _log(f"  {which} tuned: Kp {res['kp']:g}, Ki {res['ki']:g}", progress)
    if kinds:
        runs.write_json(gains_file, gains)
    return {"pretrain_errors": errors, "gains": gains}


def _prereq_item(item):
    what, _, args = item
    return pretrain(*args) if what == "pretrain" else tune_classic(*args)


def _needs_pnc(spec: SweepSpec, c: Cell) -> bool:
    return c.experiment not in VELOCITY_EXPERIMENTS and spec.posture == "pnc"


# ------------------------------------------------------------------------------------------ outputs
def _flat_settings(st: dict) -> dict:
    out = {}
    for section, table in st.items():
        for k, v in table.items():
            out[f"{section}.{k}"] = json.dumps(v) if isinstance(v, list | tuple) else v
    return out


def collect(spec: SweepSpec, out: Path, cells_: list[Cell] | None = None) -> list[dict]:
    """One row per cell (finished ones): its identity, settings and the metrics of its work."""
    rows, results = [], {}
    for c in cells_ if cells_ is not None else cells(spec):
        if c.key not in results:  # cells with the same work share one file
            f = out / "cells" / f"{c.key}.json"
            results[c.key] = json.loads(f.read_text()) if f.is_file() else None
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
            "error": res.get("error", ""),
            "wall_s": res.get("wall_s", float("nan")),
            **_flat_settings(c.settings),
        }
        rows.append(row)
    return rows


def write_outputs(spec: SweepSpec, out: Path, rows: list[dict]) -> dict:
    """results.parquet + results.csv, the per-effect figures and report.md; returns a summary."""
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist(rows) if rows else pa.table({"sweep": pa.array([], pa.string())})
    runs.atomic_write(out / "results.parquet", lambda fh: pq.write_table(table, fh))
    runs.atomic_write(out / "results.csv", lambda fh: pacsv.write_csv(table, fh))
    made = figures(spec, rows, out / "figures")
    runs.write_text(out / "report.md", report(spec, rows, made))
    failed = [r for r in rows if r["status"] != "ok"]
    return {
        "sweep.name": spec.name,
        "sweep.cells": len(rows),
        "sweep.failed_cells": len(failed),
        "sweep.figures": [str(p.relative_to(out)) for p in made],
    }


def _groups(spec: SweepSpec, rows: list[dict]):
    """(axis, experiment) → controller → value label → list of rows (over seeds), in the file's order."""
    out: dict[tuple[str, str], dict[str, dict[str, list]]] = {}
    for r in rows:
        g = out.setdefault((r["axis"], r["experiment"]), {})
        g.setdefault(r["controller"], {}).setdefault(r["value_label"], []).append(r)
    return out


def _metric_names(experiment: str) -> tuple[str, ...]:
    return MAIN_METRIC["velocity" if experiment in VELOCITY_EXPERIMENTS else "drive"]


def _panel(ax, by_ctrl: dict, metric: str, axis: str, *, small: bool = False) -> None:
    """One axis's effect on `metric`: a line per controller (mean over seeds), a min-max band, × at a failure."""
    labels = list(next(iter(by_ctrl.values())).keys())
    numeric = all(not math.isnan(by_ctrl[c][lab][0]["value"]) for c in by_ctrl for lab in by_ctrl[c])
    for ctrl, by_val in by_ctrl.items():
        labs = list(by_val)
        xs = [by_val[lab][0]["value"] for lab in labs] if numeric else list(range(len(labs)))
        vals = [np.array([r[metric] if r["status"] == "ok" else np.nan for r in by_val[lab]]) for lab in labs]
        ok = [np.isfinite(v).any() for v in vals]
        mean = [np.nanmean(v) if k else np.nan for v, k in zip(vals, ok, strict=True)]
        lo = [np.nanmin(v) if k else np.nan for v, k in zip(vals, ok, strict=True)]
        hi = [np.nanmax(v) if k else np.nan for v, k in zip(vals, ok, strict=True)]
        (line,) = ax.plot(xs, mean, "o-", ms=2.5 if small else 3, lw=1.0 if small else 1.2, label=ctrl)
        ax.fill_between(xs, lo, hi, color=line.get_color(), alpha=0.2, lw=0)
        bad = [x for x, v in zip(xs, vals, strict=True) if not np.isfinite(v).all()]
        if bad:  # some seed's cell failed at this value
            top = np.nanmax(np.array(hi, dtype=float)) if np.isfinite(hi).any() else 1.0
            ax.plot(bad, [top] * len(bad), "x", color=line.get_color(), ms=6 if small else 7)
    if not numeric:
        ax.set_xticks(range(len(labels)), labels, fontsize=7 if small else 8)
    ax.set_xlabel(axis, fontsize=7 if small else None)
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    if small:
        ax.tick_params(labelsize=6)


def figures(spec: SweepSpec, rows: list[dict], figs: Path) -> list[Path]:
    """Tracking error against each perturbation (`_panel`), a figure per axis and experiment; with several
    axes also ``overview__<experiment>.png``, every axis in one grid (the atlas figure)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from wmr_sim.figures import _save

    made = []
    groups = _groups(spec, rows)
    for (axis, exp), by_ctrl in groups.items():
        metrics = _metric_names(exp)
        fig, axes = plt.subplots(1, len(metrics), figsize=(4.4 * len(metrics), 3.2), squeeze=False)
        for ax, metric in zip(axes[0], metrics, strict=True):
            _panel(ax, by_ctrl, metric, axis)
            ax.set_ylabel(metric)
        axes[0][0].set_title(f"{spec.name}: {exp} (band: min-max over seeds; x: a failed cell)", fontsize=9)
        axes[0][-1].legend(fontsize=7)
        safe = "".join(ch if ch.isalnum() or ch in "._-" else "_" for ch in f"{axis}__{exp}")
        made.append(_save(fig, figs / f"{safe}.png"))
    for exp in spec.experiments:
        panels = [(axis, by_ctrl) for (axis, e), by_ctrl in groups.items() if e == exp]
        if len(panels) < 2:
            continue
        metric = _metric_names(exp)[0]
        cols = min(4, len(panels))
        nrows = math.ceil(len(panels) / cols)
        fig, axes = plt.subplots(nrows, cols, figsize=(3.3 * cols, 2.5 * nrows), squeeze=False)
        for ax, (axis, by_ctrl) in zip(axes.flat, panels, strict=False):
            _panel(ax, by_ctrl, metric, axis, small=True)
        for ax in list(axes.flat)[len(panels) :]:
            ax.set_visible(False)
        axes[0][0].legend(fontsize=6)
        fig.suptitle(f"{spec.name}: {exp}, {metric} (mean over seeds, band min-max, x failed)", fontsize=10)
        fig.tight_layout()
        made.append(_save(fig, figs / f"overview__{exp}.png"))
    return made


def overview_table(spec: SweepSpec, rows: list[dict], experiment: str, metric: str) -> list[str]:
    """Markdown: per axis and controller, the range of the seed-mean `metric` over the axis's values."""
    by = {axis: g for (axis, e), g in _groups(spec, rows).items() if e == experiment}
    if not by:
        return []
    ctrls = list(spec.controllers)
    out = [f"| effect ({experiment}: {metric}, lowest – highest mean over seeds) | " + " | ".join(ctrls) + " |"]
    out.append("|" + " --- |" * (1 + len(ctrls)))
    for axis, g in by.items():
        cells_ = []
        for c in ctrls:
            means, fails = [], 0
            for rs in g.get(c, {}).values():
                v = np.array([r[metric] for r in rs if r["status"] == "ok"], dtype=float)
                fails += sum(1 for r in rs if r["status"] != "ok")
                if np.isfinite(v).any():
                    means.append(float(np.nanmean(v)))
            txt = f"{min(means):.4f} – {max(means):.4f}" if means else "—"
            cells_.append(txt + (f" ({fails} failed)" if fails else ""))
        out.append(f"| {axis} | " + " | ".join(cells_) + " |")
    return out


def _cell_text(rs: list[dict], metric: str) -> str:
    vals = np.array([r[metric] for r in rs if r["status"] == "ok"], dtype=float)
    vals = vals[np.isfinite(vals)]
    nfail = sum(1 for r in rs if r["status"] != "ok")
    if len(vals) == 0:
        return f"failed ({nfail})"
    txt = f"{vals.mean():.4f}" + (f" ± {vals.std():.4f}" if len(vals) > 1 else "")
    return txt + (f" ({nfail} failed)" if nfail else "")


def report(spec: SweepSpec, rows: list[dict], figs: list[Path]) -> str:
    """report.md: per effect and experiment, the mean ± std over seeds of the main metric per controller."""
    lines = [
        f"# Sweep `{spec.name}`",
        "",
        f"{len(rows)} cells: controllers {', '.join(spec.controllers)}; experiments {', '.join(spec.experiments)}; "
        f"seeds {list(spec.seeds)}; DHP trained {spec.train_cycles} cycles per seed on the base plant, then "
        "tested on each perturbed plant (dhp: learning on, dhp_frozen: weights fixed); PI and computed torque "
        "tuned on eq. (27) of the base plant. Entries: mean ± std over seeds.",
    ]
    if len(spec.axes) > 1:
        for exp in spec.experiments:
            lines += ["", f"## Overview: {exp}", "", *overview_table(spec, rows, exp, _metric_names(exp)[0])]
    lines += ["", "## Per effect"]
    for (axis, exp), by_ctrl in _groups(spec, rows).items():
        for metric in _metric_names(exp):
            labels = list(next(iter(by_ctrl.values())).keys())
            lines += ["", f"### {axis} — {exp}: {metric}", ""]
            lines.append("| " + axis + " | " + " | ".join(by_ctrl) + " |")
            lines.append("|" + " --- |" * (1 + len(by_ctrl)))
            for lab in labels:
                cells_ = [_cell_text(by_ctrl[c].get(lab, []), metric) for c in by_ctrl]
                lines.append(f"| {lab} | " + " | ".join(cells_) + " |")
    failed = [r for r in rows if r["status"] != "ok"]
    if failed:
        lines += ["", f"### Failed cells ({len(failed)})", ""]
        seen = set()
        for r in failed:
            k = (r["axis"], r["value_label"], r["controller"], r["experiment"])
            if k in seen:
                continue
            seen.add(k)
            lines.append(
                f"- {r['axis']} = {r['value_label']}, {r['controller']}, {r['experiment']}: {r['error'][:200]}"
            )
    if figs:
        lines += ["", "Figures: " + ", ".join(f"`figures/{p.name}`" for p in figs)]
    return "\n".join(lines) + "\n"
