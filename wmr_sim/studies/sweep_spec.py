"""Sweep files of `wmr sweep`: parsing, validation and the cells a sweep file defines.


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
frozen (``dhp_frozen``); so is each other adaptive-critic design named as a controller (``hdp``, ``gdhp``,
``adhdp``, ``idhp``: at its tuned rates, `controllers.adp.TUNED`, tested learning on; ``<design>_plus`` with
preview and memory, `controllers.adp.design_config`), and DHP with the VNC's
options (``dhp_preview``, ``dhp_memory``, ``dhp_effort``, ``dhp_plus``: `controllers.adp.VARIANTS`);
PI and computed torque are tuned once on eq. (27) of the base plant
(`wmr_sim.studies.classic.tune_velocity_baseline`). Path experiments drive with the PNC of the same seed's
training run in front of each velocity loop. Model perturbations (``model.mass_scale``, ``vnc.model_b``)
change what the controllers assume, at test time; the plant keeps the truth.

Controllers and the posture controller may also be yours, by any name of `wmr_sim.registry` (an entry point
``"my_pkg.loops:make_smc"``, a file ``"loops.py:make_smc"``, a distribution's entry-point name), with options in
``[controllers."<name>"]`` tables; such a loop copies no training and is made for every cell from the cell's
settings (its perturbed ``[model]`` in ``ctx.model_params``). Its cells' keys hold its identity
(`wmr_sim.registry.identity`: entry point, options, declared ``version``).

A sweep file is checked whole before any cell runs: an unknown key, axis, controller or experiment, an
empty range or an out-of-range value raises `ConfigError` naming it; so does an axis that no cell acts on — one no
cell reads, or one every controller reading it ignores (`inert_settings`: a frozen VNC's learning rates, the rates a
design takes from its tuning, a setting from the checkpoint), naming each controller and why. A cell's key hashes
only what its controller acts on, so the cells of a controller that ignores an axis are computed once.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wmr_sim import registry
from wmr_sim.controllers.adp import VARIANTS
from wmr_sim.settings import SECTIONS, ConfigError, Settings, build
from wmr_sim.studies.builtins import CHECKPOINT_VNC, inert_vnc
from wmr_sim.tasks.rows import DRIVE_EXPERIMENTS, DRIVE_METRICS, VELOCITY_EXPERIMENTS, VELOCITY_METRICS

VELOCITY_LOOPS = ("dhp", "dhp_frozen", "pi", "computed_torque", "lqr", "mpc")
"""The paper's VNC and the baselines (lqr, mpc: `controllers.model_based`, on the cell's `[model]`)."""
DESIGN_CONTROLLERS = ("hdp", "gdhp", "adhdp", "idhp", "hdp_plus", "gdhp_plus", "adhdp_plus", "idhp_plus")
"""The other adaptive-critic designs (`controllers.adp`), each trained once per seed on the base settings at its
tuned rates (`controllers.adp.TUNED`) and tested learning on, without the training's excitation; ``<design>_plus``
with preview and memory (`controllers.adp.design_config`; DHP's is ``dhp_plus``)."""
VARIANT_CONTROLLERS = tuple(f"dhp_{v}" for v in VARIANTS)
"""DHP with the VNC's options (`controllers.adp.VARIANTS`, "dhp_plus": configs/dhp-plus.toml), each trained
once per seed on the base settings and tested learning on."""
CONTROLLERS = VELOCITY_LOOPS + DESIGN_CONTROLLERS + VARIANT_CONTROLLERS
"""Every velocity loop a sweep can test."""
TRAINED = ("dhp", "dhp_frozen", *DESIGN_CONTROLLERS, *VARIANT_CONTROLLERS)
"""The controllers a sweep trains (once per seed) before it tests them."""
DEFAULT_CONTROLLERS = ("dhp", "dhp_frozen", "pi", "computed_torque")
"""The controllers of a sweep file that names none."""
SWEEP_FILE = "sweep.toml"
SWEEP_KEYS = {"name", "controllers", "experiments", "seeds", "train_cycles", "mode", "posture", "tuning", "max_cells"}
MAX_CELLS = 20_000
"""The most cells a sweep file may define unless its [sweep] max_cells says more (the atlas has ~600; a cell takes
~1-20 s: 20 000 cells are a day on two cores)."""
OPTIONS_TABLE = "controllers"
"""``[controllers.<name>]`` tables of a sweep file: the options of each controller (its factory's
`wmr_sim.registry.ControllerContext.options`); part of the cell key of that controller's cells only."""
AXIS_KEYS = {"name", "field", "values", "range", "count", "template", "with"}
_FROM_CHECKPOINT = (
    "the cells load the seed's trained weights, and this comes from the checkpoint; set it in [base.vnc] to train "
    "every seed with it"
)
_TRAINING_ONLY = "it acts only while training (once per seed, on the base settings); set it in [base.*] instead"
TRAINED_ONCE = {
    "vnc.design": 'name the designs as controllers instead (controllers = ["dhp", "idhp", ...]: each is '
    "trained once per seed), or compare them with `wmr compare --designs`",
    "train.cycles": "the trainings' length is [sweep] train_cycles",
    "train.seed": "the seeds are [sweep] seeds",
    **{f"train.{k}": _TRAINING_ONLY for k in ("checkpoint_every", "retries", "inverse_cycles")},
    **{f"vnc.{k}": _FROM_CHECKPOINT for k in CHECKPOINT_VNC},
    "vnc.critic_features": "it shapes the critics' inputs, which the seed's trained weights fix: " + _TRAINING_ONLY,
    "vnc.excitation": "every cell tests without excitation: " + _TRAINING_ONLY,
    **{
        f"inverse.{k}": "the PNC copies the seed's trained inverse model: " + _TRAINING_ONLY
        for k in ("hidden", "frame", "xi0", "xi_down", "xi_up", "iterations", "window", "init_range", "weight_decay")
    },
}
"""Settings that act only in training (or that a trained controller takes from its checkpoint), refused as axes:
every cell would test the same weights and record the setting as if it had been used."""
METRICS = tuple(dict.fromkeys(VELOCITY_METRICS + DRIVE_METRICS))
"""Every metric column of a row (NaN where it does not apply: cross-track on a velocity test, ...)."""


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
    options: dict = field(default_factory=dict)
    """``[controllers.<name>]``: each controller's (or posture controller's) options."""


NAME_MAX = 100
"""The longest name that becomes a file or directory name (a sweep's, a page's)."""


def safe_component(name) -> bool:
    """Whether `name` may become one path component: 1-`NAME_MAX` ASCII letters, digits, ``.``, ``_`` or ``-``, not
    starting with ``.`` (so never ``.``, ``..``, a hidden file or anything with a separator)."""
    return (
        isinstance(name, str)
        and 0 < len(name) <= NAME_MAX
        and not name.startswith(".")
        and all(ch.isascii() and (ch.isalnum() or ch in "._-") for ch in name)
    )


def _default_name(where: str) -> str:
    """A sweep's name when its file names none: the file's stem, made a safe path component."""
    stem = "".join(ch if ch.isascii() and (ch.isalnum() or ch in "._-") else "_" for ch in Path(where).stem)
    return stem.lstrip(".")[:NAME_MAX] or "sweep"


def _err(where: str, msg: str) -> ConfigError:
    return ConfigError(f"sweep file {where}: {msg}")


def _axis(i: int, raw: dict, where: str, max_cells: int = MAX_CELLS) -> Axis:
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
    if section not in SECTIONS:
        raise _err(label, f"unknown axis {fld!r}: no settings table [{section}]; allowed: {sorted(SECTIONS)}")
    names = {f.name for f in dataclasses.fields(SECTIONS[section])}
    if key not in names:
        raise _err(label, f"unknown axis {fld!r}: [{section}] has no setting {key!r}; allowed: {sorted(names)}")
    if fld in TRAINED_ONCE:
        raise _err(
            label,
            f"{fld!r} cannot be an axis: DHP is trained once per seed on the base settings and only tested on each "
            f"cell; {TRAINED_ONCE[fld]}",
        )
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
        if len(values) > max_cells:
            raise _err(label, f"axis {name!r} has {len(values)} values, more than max_cells = {max_cells}")
    else:
        rng, count = raw["range"], raw.get("count")
        if (
            not isinstance(rng, list)
            or len(rng) != 2
            or not all(isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) for x in rng)
            or rng[0] > rng[1]
        ):
            raise _err(label, f"axis {name!r}: range must be [low, high] with low <= high, got {rng!r}")
        if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= max_cells:
            raise _err(  # counted before a value is made: each value is a cell at least
                label, f"axis {name!r}: count must be an integer in [1, max_cells = {max_cells}], got {count!r}"
            )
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
        if sec not in SECTIONS or sk not in {f.name for f in dataclasses.fields(SECTIONS[sec])}:
            raise _err(label, f"axis {name!r}: unknown setting {k!r} in 'with'")
        if k in TRAINED_ONCE:
            raise _err(label, f"axis {name!r}: {k!r} in 'with' changes nothing a cell runs: {TRAINED_ONCE[k]}")
    template = raw.get("template")
    if template is not None:
        if not isinstance(template, list) or sum(1 for t in template if t == "$") != 1:
            raise _err(label, f'axis {name!r}: template must be a list with exactly one "$", got {template!r}')
        template = tuple(template)
    return Axis(name=name, field=fld, values=tuple(values), template=template, extra=tuple(sorted(extra.items())))


def _controllers(sw: dict, where: str) -> list[str]:
    """[sweep] controllers: velocity loops a sweep can test (not the RL baselines `wmr compare` trains), each once."""
    controllers = sw.get("controllers", list(DEFAULT_CONTROLLERS))
    if not isinstance(controllers, list) or not controllers:
        raise _err(where, f"[sweep] controllers must be a non-empty list, got {controllers!r}")
    for c in controllers:
        if not isinstance(c, str):
            raise _err(where, f"[sweep] controllers must be names, got {c!r}")
        try:
            registry.entry(c, "velocity")
        except ConfigError as exc:
            raise _err(where, f"[sweep] controllers: {exc}") from None
        if c in ("sac", "ppo"):
            raise _err(
                where,
                f"[sweep] controllers: {c!r} is trained by `wmr compare`, not by a sweep; allowed built-ins: "
                f"{list(CONTROLLERS)}, or your own (an entry point)",
            )
    if len(set(controllers)) != len(controllers):
        raise _err(where, f"[sweep] controllers repeat a name: {controllers!r}")
    return controllers


def _experiments_and_seeds(sw: dict, where: str) -> tuple[list[str], list[int]]:
    if isinstance(sw.get("experiments"), list) and len(set(map(str, sw["experiments"]))) != len(sw["experiments"]):
        raise _err(where, f"[sweep] experiments repeat a name: {sw['experiments']!r}")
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
    return experiments, seeds


def _scalars(sw: dict, where: str) -> dict:
    """[sweep] train_cycles, mode, posture, tuning, max_cells and name, checked."""
    cycles = sw.get("train_cycles", 500)
    if isinstance(cycles, bool) or not isinstance(cycles, int) or not 4 <= cycles <= 1_000_000:
        raise _err(where, f"[sweep] train_cycles must be an integer in [4, 1000000], got {cycles!r}")
    mode = sw.get("mode", "separate")
    if mode not in ("separate", "product"):
        raise _err(where, f"[sweep] mode must be 'separate' or 'product', got {mode!r}")
    posture = sw.get("posture", "pnc")
    try:
        registry.entry(posture, "posture")
    except ConfigError as exc:
        raise _err(where, f"[sweep] posture: {exc}") from None
    tuning = sw.get("tuning", "grid")
    if tuning not in ("grid", "quick"):
        raise _err(where, f"[sweep] tuning must be 'grid' or 'quick', got {tuning!r}")
    max_cells = sw.get("max_cells", MAX_CELLS)
    if isinstance(max_cells, bool) or not isinstance(max_cells, int) or max_cells < 1:
        raise _err(where, f"[sweep] max_cells must be an integer >= 1, got {max_cells!r}")
    name = sw.get("name", _default_name(where))
    if not safe_component(name):
        raise _err(
            where,
            f"[sweep] name becomes a directory name (runs/sweep-<name>, wmr report's page): it must be 1-{NAME_MAX} "
            f"letters, digits, '.', '_' or '-', not starting with '.', got {name!r}",
        )
    return dict(train_cycles=cycles, mode=mode, posture=posture, tuning=tuning, max_cells=max_cells, name=name)


def parse_sweep(text: str, where: str = "<text>") -> SweepSpec:
    """Parse and validate a sweep file; every cell's settings are built here, before anything runs."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise _err(where, f"is not valid TOML: {exc}") from None
    unknown = sorted(set(data) - {"sweep", "base", "axis", OPTIONS_TABLE})
    if unknown:
        raise _err(where, f"unknown table(s) {unknown}; allowed: [sweep], [base.*], [[axis]], [controllers.<name>]")
    sw = data.get("sweep")
    if not isinstance(sw, dict):
        raise _err(where, "needs a [sweep] table (name, controllers, experiments, seeds)")
    bad = sorted(set(sw) - SWEEP_KEYS)
    if bad:
        raise _err(where, f"unknown [sweep] key(s) {bad}; allowed: {sorted(SWEEP_KEYS)}")
    controllers = _controllers(sw, where)
    experiments, seeds = _experiments_and_seeds(sw, where)
    scalars = _scalars(sw, where)
    max_cells = scalars.pop("max_cells")
    options = data.get(OPTIONS_TABLE, {})
    if not isinstance(options, dict) or not all(isinstance(v, dict) for v in options.values()):
        raise _err(where, "[controllers] must hold one table per controller: [controllers.<name>] with its options")
    stray = sorted(set(options) - set(controllers) - {scalars["posture"]})
    if stray:
        raise _err(where, f"[controllers.<name>] for {stray}, which the sweep does not run (controllers, posture)")
    base = data.get("base", {})
    if not isinstance(base, dict) or not all(isinstance(v, dict) for v in base.values()):
        raise _err(where, "[base] must hold settings tables like [base.plant]")
    raw_axes = data.get("axis", [])
    if not isinstance(raw_axes, list):
        raise _err(where, "axes are written [[axis]] (an array of tables)")
    axes = tuple(_axis(i, a, where, max_cells) for i, a in enumerate(raw_axes))
    if len({a.name for a in axes}) != len(axes):
        raise _err(where, f"axis names repeat: {[a.name for a in axes]}")
    spec = SweepSpec(
        controllers=tuple(controllers),
        experiments=tuple(experiments),
        seeds=tuple(seeds),
        base=base,
        axes=axes,
        source=text,
        options={k: dict(v) for k, v in options.items()},
        **scalars,
    )
    _check_cells(spec, where, max_cells)
    return spec


def _check_cells(spec: SweepSpec, where: str, max_cells: int) -> None:
    """The sweep's size (counted before a single cell is built: a typo in a range must not run for hours), then
    every cell's settings (first seed), what every controller is trained and tested with, and that each axis acts."""
    try:
        base = base_settings(spec, spec.seeds[0])
        for c in spec.controllers:  # what each training learns with, and each trained controller is tested with
            if registry.entry(c).training is not None:
                training_settings(spec, training_of(c), spec.seeds[0])
            inert_settings(c, base)
    except ValueError as exc:  # ConfigError, or a design's VNCConfig refusing the [vnc] settings
        raise _err(where, f"[base]: {exc}") from None
    n_cells = count_cells(spec)
    per_point = len(spec.seeds) * len(spec.controllers) * len(spec.experiments)
    if n_cells > max_cells:
        raise _err(
            where,
            f"defines {n_cells} cells ({n_cells // per_point} points × {len(spec.seeds)} seeds × "
            f"{len(spec.controllers)} controllers × {len(spec.experiments)} experiments), more than max_cells = "
            f"{max_cells}; set [sweep] max_cells to run it",
        )
    built = []
    for point in _points(spec):  # every cell's settings, checked now
        try:
            built.append((point, _cell_settings(spec, point, spec.seeds[0])))
            for c in spec.controllers:
                inert_settings(c, built[-1][1])
        except ConfigError as exc:
            label = ", ".join(f"{a.name} = {v!r}" for a, v in point)
            raise _err(where, f"axis value {label}: {exc}") from None
    _check_axes_act(spec, where, built)


def load_sweep(path: str | Path) -> SweepSpec:
    """A sweep file by path, or one of the example sweeps by name (`wmr_sim.io.resources.find_sweep`)."""
    from wmr_sim.io.resources import find_sweep

    try:
        p = find_sweep(path)
    except FileNotFoundError as exc:
        raise ConfigError(str(exc)) from None
    from wmr_sim.settings import read_text

    return parse_sweep(read_text(p, "sweep file"), str(p))


# ---------------------------------------------------------------------------------------- the cells
def count_cells(spec: SweepSpec) -> int:
    """How many cells `spec` defines, counted without building one."""
    if spec.mode == "product":
        points = math.prod(len(a.values) for a in spec.axes)
    else:
        points = max(1, sum(len(a.values) for a in spec.axes))
    return points * len(spec.seeds) * len(spec.controllers) * len(spec.experiments)


def _points(spec: SweepSpec) -> list[tuple[tuple[Axis, Any], ...]]:
    """The perturbation points: each axis value alone ("separate"), or every combination ("product")."""
    if not spec.axes:
        return [()]
    if spec.mode == "product":
        return [tuple(zip(spec.axes, vals, strict=True)) for vals in itertools.product(*(a.values for a in spec.axes))]
    return [((a, v),) for a in spec.axes for v in a.values]


def _overrides(spec: SweepSpec, seed: int, point=(), skip: str | None = None) -> dict:
    """The settings overrides of one cell: the base, the seed, each axis's value and `with` settings (but `skip`)."""
    ov = {k: dict(v) for k, v in spec.base.items()}
    ov.setdefault("train", {}).update(seed=seed, cycles=spec.train_cycles)
    ov.setdefault("plant", {}).setdefault("fault_seed", seed)
    for axis, value in point:
        for k, v in axis.extra:
            if k == skip:
                continue
            sec, sk = k.split(".", 1)
            ov.setdefault(sec, {})[sk] = v
        section, key = axis.field.split(".")
        ov.setdefault(section, {})[key] = axis.setting(value)
    return ov


def base_settings(spec: SweepSpec, seed: int) -> Settings:
    """The unperturbed settings of one seed: what DHP is trained on and the classic loops are tuned on."""
    return build(_overrides(spec, seed))


def training_of(controller: str) -> str:
    """The training a controller's cells use: "dhp" for DHP and the loops that copy no weights (whose path cells
    drive behind DHP's PNC), the design's name for the other designs, the controller's for DHP with options."""
    training = registry.entry(controller).training
    return training if training is not None else "dhp"


def learner_vnc(vnc, training: str):
    """A `VNCConfig` as a training's controller learns with (`wmr_sim.registry.learner_vnc`)."""
    return registry.learner_vnc(vnc, training)


def training_settings(spec: SweepSpec, training: str, seed: int) -> Settings:
    """What a training (`training_of`) learns on for one seed: the base settings, with a design's tuned rates or a
    variant's options (DHP keeps the sweep's `[vnc]`, the paper-tested defaults unless the file sets them)."""
    base = base_settings(spec, seed)
    return dataclasses.replace(base, vnc=learner_vnc(base.vnc, training))


def trained_dir(out: Path, training: str, seed: int) -> Path:
    """Where a sweep keeps one training for one seed (DHP's where it always was)."""
    return Path(out) / "trained" / (f"seed{seed}" if training == "dhp" else f"{training}/seed{seed}")


def _cell_settings(spec: SweepSpec, point, seed: int) -> Settings:
    return build(_overrides(spec, seed, point))


def _key(payload: dict) -> str:
    return hashlib.sha1(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:16]


# ------------------------------------------------------------------------------------ what a cell uses
EVERY_CELL_READS = ("plant", "constraints", "train.seed", "train.plant", "train.feedback")
"""The settings every cell reads: the plant it runs on (and which: MuJoCo or nominal), what the loop feeds back, the
limits its metrics count, the seed. A cell's key hashes these, what its experiment and controller read
(`wmr_sim.registry.Entry.reads`), its trainings' and tunings' keys and the code it runs — nothing else: a setting no
cell reads (``[compare]``, ``train.checkpoint_every``, ``[drive]`` in a velocity cell) reruns nothing."""
DRIVE_READS = ("drive.time_limit_factor", "drive.start_offset", "planner")
"""What a path cell reads beside (its path is the experiment's, its posture controller [sweep] posture's)."""
CELL_CODE = (
    "models",
    "wmr_sim.plant.mujoco_plant",
    "wmr_sim.tasks.nominal_plant",
    "wmr_sim.tasks.episodes",
    "wmr_sim.tasks.metrics",
    "wmr_sim.studies.experiments:make_plant",
    "wmr_sim.studies.sweep:run_cell",
    "wmr_sim.studies.sweep:_run_cell",
    "wmr_sim.tasks.rows:_constraints",
)
"""The code every cell runs (`wmr_sim.io.provenance` targets): a change reruns every cell on ``--resume``."""
EXPERIMENT_CODE = {
    "velocity": (
        "wmr_sim.tasks.commands",
        "wmr_sim.tasks.rows:velocity_row",
        "wmr_sim.tasks.rows:VELOCITY_METRICS",
    ),
    "drive": (
        "wmr_sim.tasks.paths",
        "wmr_sim.controllers.planner",
        "wmr_sim.studies.experiments:run_drive",
        "wmr_sim.tasks.rows:drive_row",
        "wmr_sim.tasks.rows:DRIVE_EXPERIMENTS",
    ),
}
TRAINING_CODE = (
    "models",
    "wmr_sim.plant.mujoco_plant",
    "wmr_sim.tasks.nominal_plant",
    "wmr_sim.tasks.episodes",
    "wmr_sim.tasks.commands",
    "wmr_sim.controllers.adp",
    "wmr_sim.controllers.inverse_model",
    "wmr_sim.studies.experiments:make_plant",
    "wmr_sim.studies.experiments:make_vnc",
    "wmr_sim.studies.experiments:train",
    "wmr_sim.studies.experiments:_train",
    "wmr_sim.studies.experiments:make_inverse_model",
    "wmr_sim.studies.experiments:fit_inverse_model",
    "wmr_sim.registry:learner_vnc",
    "wmr_sim.studies.sweep:pretrain",
)
"""The code of a sweep's training (a change trains again and reruns the cells that copy it)."""
TRAINING_READS = ("train", "plant", "vnc", "inverse", "model")
"""What a training reads (`wmr_sim.studies.experiments.train`: the supervised drive on the plant, the VNC on the nominal
model, the PNC's LM fit), less ``train.checkpoint_every`` (when it saves, not what it learns)."""
TUNING_CODE = (
    *CELL_CODE,
    "wmr_sim.tasks.commands",
    "wmr_sim.studies.classic:tune_velocity_baseline",
    "wmr_sim.studies.classic:classic_loop",
    "wmr_sim.studies.classic:_classic_class",
    "wmr_sim.controllers.baselines",
    "wmr_sim.studies.compare:QUICK_GRIDS",
    "wmr_sim.studies.sweep:tune_classic",
)
_NOT_READ = ("compare", "controllers")
"""Never part of a cell's settings: `wmr compare`'s, and the options (a controller's own are in its identity)."""


def select(settings: dict, reads) -> dict:
    """The part of a settings dict (`Settings.to_dict`) that `reads` names ("section" or "section.key"); None: every
    section but `wmr compare`'s and the controllers' options."""
    if reads is None:
        return {k: v for k, v in settings.items() if k not in _NOT_READ}
    out: dict = {}
    for r in reads:
        section, _, key = r.partition(".")
        if key:
            out.setdefault(section, {})[key] = settings[section][key]
        else:
            out[section] = settings[section]
    return out


def controller_reads(name: str):
    """What controller `name` reads beside `EVERY_CELL_READS` (None: everything)."""
    reads = registry.entry(name).reads
    return None if reads is None else (*EVERY_CELL_READS, *reads)


def tested_as(controller: str) -> tuple[str, bool] | None:
    """(training, learning) of a built-in that loads a training's VNC (`wmr_sim.studies.builtins.trained`: the VNC,
    the designs, the variants), None for any other controller."""
    e = registry.entry(controller)
    factory = e.factory
    if not e.builtin or e.training is None or getattr(factory, "name", None) != "trained":
        return None
    training, learning = factory.args
    return training, learning


def inert_settings(controller: str, settings: Settings) -> dict[str, str]:
    """The settings ("vnc.key", or "model" for the whole table) that `controller` reads but does not act on in a
    cell of `settings`, each with why (`wmr_sim.studies.builtins.inert_vnc`); none for a controller that loads no
    training (it acts on what it reads)."""
    how = tested_as(controller)
    if how is None:
        return {}
    try:
        return _inert(settings.vnc, *how)
    except ValueError as exc:  # a design that cannot take the cell's [vnc] (IDHP with a predicted critic input)
        raise ConfigError(f"controller {controller!r}: {exc}") from None


@functools.lru_cache(maxsize=4096)
def _inert(vnc, training: str, learning: bool) -> dict[str, str]:
    return {(k if k == "model" else f"vnc.{k}"): why for k, why in inert_vnc(vnc, training, learning).items()}


@functools.cache
def _defaults() -> dict:
    return Settings().to_dict()


def acting(controller: str, settings: Settings, selected: dict) -> dict:
    """`selected` (`select` of the settings a cell reads) with every setting `controller` does not act on
    (`inert_settings`) at its default: what its cell's key hashes, so that cells whose controller acts alike share
    one key (and an axis no cell acts on is refused)."""
    inert = inert_settings(controller, settings)
    if not inert:
        return selected
    out = dict(selected)
    defaults = _defaults()
    if "model" in inert and "model" in out:
        out["model"] = defaults["model"]
    if "vnc" in out:
        out["vnc"] = {k: defaults["vnc"][k] if f"vnc.{k}" in inert else v for k, v in out["vnc"].items()}
    return out


def cell_reads(spec: SweepSpec, controller: str, experiment: str):
    """The settings one (controller, experiment) cell of `spec` reads (None: every section but `_NOT_READ`)."""
    used = controller_reads(controller)
    if experiment in VELOCITY_EXPERIMENTS or used is None:
        return used
    posture = registry.entry(spec.posture).reads
    return None if posture is None else (*used, *DRIVE_READS, *posture)


def _is_read(field: str, reads) -> bool:
    section = field.split(".", 1)[0]
    if reads is None:
        return section not in _NOT_READ
    return field in reads or section in reads


def _why_not(spec: SweepSpec, controller: str, experiment: str, fld: str, settings: Settings) -> str:
    """Why no cell of (`controller`, `experiment`) acts on `fld`: it does not read it, or it ignores it
    (`inert_settings`)."""
    if not _is_read(fld, cell_reads(spec, controller, experiment)):
        return f"{controller} does not read it"
    inert = inert_settings(controller, settings)
    why = inert.get(fld) or inert.get(fld.split(".", 1)[0])
    return f"{controller} ignores it ({why})" if why else f"{controller} acts alike at every value"


def _check_axes_act(spec: SweepSpec, where: str, built: list[tuple[tuple, Settings]]) -> None:
    """Refuse an axis (or an axis's `with` setting) that no cell of the sweep acts on: one no cell reads (a drive
    setting in a sweep of velocity experiments, ...), or one that every controller reading it ignores (a learning rate
    of a frozen VNC, a rate a design takes from its tuning, ...): every row would be the same and record the value as
    if it had been used. `built`: each point and its settings (first seed); a point's cells are compared with those
    of the points that differ from it in this axis alone."""
    pairs = [(c, e) for c in spec.controllers for e in spec.experiments]
    reads = {ce: cell_reads(spec, *ce) for ce in pairs}

    def work(settings: Settings, ce) -> str:
        return json.dumps(acting(ce[0], settings, select(settings.to_dict(), reads[ce])), sort_keys=True, default=str)

    for axis in spec.axes:
        groups: dict[tuple, list[Settings]] = {}
        for point, settings in built:
            if any(a is axis for a, _ in point):
                groups.setdefault(tuple((a.name, repr(v)) for a, v in point if a is not axis), []).append(settings)
        checks = [(axis.field, list(groups.values()))]
        one = ((axis, axis.values[0]),)
        for k, _ in axis.extra:  # a `with` setting: the axis's first value with it and without it
            without = build(_overrides(spec, spec.seeds[0], one, skip=k))
            checks.append((k, [[_cell_settings(spec, one, spec.seeds[0]), without]]))
        for fld, sets in checks:
            if any(len({work(st, ce) for st in group}) > 1 for group in sets for ce in pairs):
                continue
            kinds = sorted({"velocity" if e in VELOCITY_EXPERIMENTS else "path" for e in spec.experiments})
            why = "; ".join(dict.fromkeys(_why_not(spec, c, e, fld, sets[0][0]) for c, e in pairs))
            raise _err(
                where,
                f"axis {axis.name!r}: no cell of this sweep reads {fld!r} where it acts ({why}; with "
                f"{' and '.join(kinds)} experiments {list(spec.experiments)}); every row would be the same",
            )


def code_version(name: str) -> str:
    return registry.code_version(name)


def training_key(spec: SweepSpec, training: str, seed: int, part: str = "whole") -> str:
    """What one training (`training_of`) is: its settings (`TRAINING_READS`) and its code (`TRAINING_CODE`);
    `wmr_sim.studies.sweep.pretrain` trains again when the whole key changes. ``part="vnc"``: what its VNC's weights
    depend
    on (not the PNC's LM fit that follows the drive), the key a velocity cell that copies the VNC carries."""
    from wmr_sim.io.provenance import code_hash

    st = select(training_settings(spec, training, seed).to_dict(), TRAINING_READS)
    skip = {"checkpoint_every"} | ({"inverse_cycles"} if part == "vnc" else set())  # when it saves; the PNC's
    st["train"] = {k: v for k, v in st["train"].items() if k not in skip}
    if part == "vnc":
        st.pop("inverse")
    return _key({"settings": st, "code": code_hash(TRAINING_CODE), "part": part})


def tuning_key(spec: SweepSpec, kind: str) -> str:
    """What the gains of a classic loop (`kind`) are tuned on: the base settings of the first seed that the tuning
    reads, the grid (`[sweep] tuning`) and the code (`TUNING_CODE`)."""
    from wmr_sim.io.provenance import code_hash

    st = base_settings(spec, spec.seeds[0]).to_dict()
    return _key({"settings": select(st, controller_reads(kind)), "tuning": spec.tuning, "code": code_hash(TUNING_CODE)})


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

    @property
    def ident(self) -> str:
        """The cell's place in the sweep (its axis value, controller, experiment and seed), whatever its work."""
        label = self.value if isinstance(self.value, str) else json.dumps(self.value)
        return f"{self.axis}={label}/{self.controller}/{self.experiment}/seed{self.seed}"


def _options_identity(name: str, options: dict | None) -> dict:
    """A controller's identity (`wmr_sim.registry.identity`) and, for an option naming a file (an actor), the file's
    content: retraining it in place reruns its cells."""
    from wmr_sim.io.provenance import file_hash

    ident = registry.identity(name, options)
    files = {
        k: file_hash(v)
        for k, v in (options or {}).items()
        if isinstance(v, str) and len(v) < 4096 and Path(v).is_file()
    }
    return {**ident, "files": files} if files else ident


def _controller_work(spec: SweepSpec, ctrl: str) -> dict:
    """What a controller adds to its cells' keys (the same for every cell of it): its code, its identity and
    options, a design's tuned rates (`controllers.adp.TUNED`), a variant's options."""
    work = {"controller_code": code_version(ctrl)}
    if not registry.entry(ctrl).builtin or spec.options.get(ctrl):
        work["controller_identity"] = _options_identity(ctrl, spec.options.get(ctrl))
    if ctrl in DESIGN_CONTROLLERS:
        from wmr_sim.controllers.adp import design_overrides

        work["design_rates"] = design_overrides(ctrl)
    if ctrl in VARIANT_CONTROLLERS:
        work["variant_options"] = VARIANTS[ctrl.removeprefix("dhp_")]
    if ctrl in ("pi", "computed_torque") and not spec.options.get(ctrl):
        work["tuned_on"] = tuning_key(spec, ctrl)
    return work


def cells(spec: SweepSpec, on_progress=None) -> list[Cell]:
    """Every cell of `spec`, each with the key of its work (what it reads, runs and copies; see `EVERY_CELL_READS`):
    cells with the same key are computed once, and ``--resume`` reruns exactly the cells whose key changed.
    `on_progress(done, total)` is called as cells are made (~5 000 a second)."""
    from wmr_sim.io.provenance import code_hash

    out = []
    per_controller = {ctrl: _controller_work(spec, ctrl) for ctrl in spec.controllers}
    code = {kind: code_hash((*CELL_CODE, *EXPERIMENT_CODE[kind])) for kind in EXPERIMENT_CODE}
    posture = {"posture": spec.posture, "posture_code": code_version(spec.posture)}
    if not registry.entry(spec.posture).builtin or spec.options.get(spec.posture):
        posture["posture_identity"] = _options_identity(spec.posture, spec.options.get(spec.posture))
    reads = {(c, e): cell_reads(spec, c, e) for c in spec.controllers for e in spec.experiments}
    trainings: dict[tuple[str, int, str], str] = {}
    total = count_cells(spec) if on_progress is not None else 0

    def training(name: str, seed: int, part: str) -> str:
        if (name, seed, part) not in trainings:
            trainings[name, seed, part] = training_key(spec, name, seed, part)
        return trainings[name, seed, part]

    for point in _points(spec):
        axis = "+".join(a.name for a, _ in point) or "base"
        value = point[0][1] if len(point) == 1 else (json.dumps([v for _, v in point]) if point else "")
        for seed in spec.seeds:
            settings = _cell_settings(spec, point, seed)
            st = settings.to_dict()
            for ctrl in spec.controllers:
                copies = registry.entry(ctrl).training is not None
                for exp in spec.experiments:
                    is_drive = exp not in VELOCITY_EXPERIMENTS
                    kind = "drive" if is_drive else "velocity"
                    work = {
                        "controller": ctrl,
                        "experiment": exp,
                        "settings": acting(ctrl, settings, select(st, reads[ctrl, exp])),
                        "code": code[kind],
                        **per_controller[ctrl],
                    }
                    if is_drive and spec.posture == "pnc":  # the VNC's weights (if it copies them), the PNC's
                        work["training"] = training(training_of(ctrl), seed, "whole")
                    elif copies:
                        work["training"] = training(training_of(ctrl), seed, "vnc")
                    if is_drive:
                        work.update(posture)
                    out.append(Cell(axis, value, tuple((a.name, v) for a, v in point), ctrl, exp, seed, st, _key(work)))
            if on_progress is not None:
                on_progress(len(out), total)
    return out
