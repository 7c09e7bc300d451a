"""The sweep file of `wmr sweep`: its format alone — a TOML file read and checked for shape and value types into a
`SweepSpec` (what the cells are, their settings and keys: `wmr_sim.studies.sweep_plan`).

A sweep file names the axes — each a setting of the plant (`[plant]`, what the real robot does) or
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

Controllers and the posture controller are names of `wmr_sim.registry` (a built-in, an entry point
``"my_pkg.loops:make_smc"``, a file ``"loops.py:make_smc"``, a distribution's entry-point name), with options in
``[controllers."<name>"]`` tables; the plant's mismatches (``[base.plant] mismatches = ["delay"]``) take theirs from
``[mismatches."<name>"]`` tables, as in a settings file.

An axis may also vary one option (its field a TOML dotted key, a name with dots or a colon quoted):

    [[axis]]
    field = "mismatches.delay.steps"             # [mismatches.delay] steps; "delay" must be in plant.mismatches
    values = [0, 1, 2]

    [[axis]]
    field = 'mismatches."my_mismatch.py:make".rate'
    values = [0.1, 0.2]

    [[axis]]
    field = "controllers.pi.kp"                  # [controllers.pi] kp: only pi's cells change
    values = [1.0, 2.0]

and the plant's robot file and mismatches: ``field = "plant.model"`` (MJCF paths, a relative one read from the sweep
file's folder, as ``[base.plant] model`` is) and ``field = "plant.mismatches"`` (lists of names).

`parse_sweep` refuses, with `ConfigError` naming it, what the file itself gets wrong: an unknown table or key, a value
of the wrong type or out of range, an axis that is no setting or option (or one that acts only in training,
`TRAINED_ONCE`), an empty range, a repeated name or value, options (or an option axis) for a controller the sweep does
not run. What needs the registry or
the settings (a controller's name, the sweep's size, an axis no cell acts on) is checked by
`wmr_sim.studies.sweep_plan.plan`, once, before anything runs.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wmr_sim.catalogue import DEFAULT_SWEEP
from wmr_sim.catalogue.learners import CHECKPOINT_VNC
from wmr_sim.io.resources import find_sweep
from wmr_sim.settings import OPTION_TABLES, SECTIONS, TOML_KEYS, ConfigError, read_text, resolve_model_path
from wmr_sim.tasks.rows import DRIVE_EXPERIMENTS, VELOCITY_EXPERIMENTS

SWEEP_FILE = "sweep.toml"
SWEEP_KEYS = {"name", "controllers", "experiments", "seeds", "train_cycles", "mode", "posture", "tuning", "max_cells"}
MAX_CELLS = 20_000
"""The most cells a sweep file may define unless its [sweep] max_cells says more (the atlas has ~600; a cell takes
~1-20 s: 20 000 cells are a day on two cores)."""
OPTIONS_TABLE = "controllers"
"""``[controllers.<name>]`` tables of a sweep file: the options of each controller (its factory's
`wmr_sim.registry.ControllerContext.options`); part of the cell key of that controller's cells only."""
MISMATCHES_TABLE = "mismatches"
"""``[mismatches.<name>]`` tables of a sweep file: each mismatch's options (as in a settings file), part of the cell key
where the mismatch is applied (``plant.mismatches``)."""
ORIGIN_FILE = "sweep_origin.json"
"""Beside the copy of a sweep file in its sweep directory: the folder of the file it was copied from, where its
relative paths (``plant.model``) are read from on ``--resume``."""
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


def field_path(fld) -> tuple[str, ...] | None:
    """The parts of an axis's field, a TOML dotted key (``plant.slope``, ``mismatches."my.py:make".rate``): a
    setting ``(section, key)`` or an option ``(table, name, option)``; None if it is neither."""
    if not isinstance(fld, str) or not fld.strip() or any(ch in fld for ch in "\n\r="):
        return None
    try:
        node = tomllib.loads(f"{fld} = 0")
    except tomllib.TOMLDecodeError:
        return None
    parts: list[str] = []
    while isinstance(node, dict) and len(node) == 1:
        ((k, node),) = node.items()
        parts.append(k)
    if node != 0 or isinstance(node, bool) or not all(parts):
        return None
    if len(parts) == 2 or (len(parts) == 3 and parts[0] in OPTION_TABLES):
        return tuple(parts)
    return None


def option_field(path: tuple[str, ...]) -> bool:
    """Whether a field's parts (`field_path`) name an option (``controllers.<name>.<option>``,
    ``mismatches.<name>.<option>``), not a setting."""
    return len(path) == 3


@dataclass(frozen=True)
class Axis:
    """One perturbation: a setting ``section.key`` (or an option ``table.name.option``) and the values it takes (each
    through `template`)."""

    name: str
    field: str
    values: tuple
    template: tuple | None = None
    extra: tuple = ()
    """("section.key", value) pairs set in every cell of this axis (its `with` table), e.g. a payload mass for a
    centre-of-mass axis."""
    folder: str = ""
    """Where a ``plant.model`` axis's relative paths are read from (the sweep file's folder; its values stay as
    written, the labels of its rows)."""

    @property
    def path(self) -> tuple[str, ...]:
        """The field's parts: (section, key) of a setting, (table, name, option) of an option (`field_path`)."""
        return field_path(self.field) or tuple(self.field.split("."))

    @property
    def option(self) -> bool:
        """Whether it varies an option (``[controllers.<name>]``, ``[mismatches.<name>]``), not a setting."""
        return option_field(self.path)

    def setting(self, value) -> Any:
        """The setting's value for one axis value (the template with "$" replaced, or the value itself)."""
        out = value if self.template is None else [value if t == "$" else t for t in self.template]
        if self.folder and self.path == ("plant", "model") and isinstance(out, str) and out:
            return resolve_model_path({"plant": {"model": out}}, Path(self.folder))["plant"]["model"]
        return out


@dataclass(frozen=True)
class SweepSpec:
    """A sweep file as written: names and values, checked for shape (`parse_sweep`), nothing resolved or built."""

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
    max_cells: int = MAX_CELLS
    where: str = "<text>"
    """Where the file came from (its path), as every refusal names it."""
    mismatches: dict = field(default_factory=dict)
    """``[mismatches.<name>]``: each mismatch's options (those of a mismatch ``plant.mismatches`` lists act)."""
    folder: str = ""
    """Where its relative paths (``plant.model``) were read from ("": the working directory's)."""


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


def err(where: str, msg: str) -> ConfigError:
    """A refusal of sweep file `where` (the plan's refusals say it the same way)."""
    return ConfigError(f"sweep file {where}: {msg}")


def _axis(i: int, raw: dict, where: str, max_cells: int = MAX_CELLS) -> Axis:
    label = f"{where} [[axis]] #{i + 1}"
    if not isinstance(raw, dict):
        raise err(label, "must be a table")
    unknown = sorted(set(raw) - AXIS_KEYS)
    if unknown:
        raise err(label, f"unknown key(s) {unknown}; allowed: {sorted(AXIS_KEYS)}")
    fld = raw.get("field")
    path = field_path(fld)
    if path is None:
        raise err(
            label,
            "field must be a setting 'section.key' (e.g. 'plant.floor_friction') or an option "
            "'controllers.<name>.<option>' / 'mismatches.<name>.<option>' (a TOML dotted key: quote a name with dots, "
            f"'mismatches.\"my.py:make\".rate'), got {fld!r}",
        )
    _check_field(label, fld, path, "unknown axis")
    if ".".join(path) in TRAINED_ONCE:
        raise err(
            label,
            f"{fld!r} cannot be an axis: DHP is trained once per seed on the base settings and only tested on each "
            f"cell; {TRAINED_ONCE['.'.join(path)]}",
        )
    name = raw.get("name", fld)
    if not isinstance(name, str) or not name or "/" in name:
        raise err(label, f"name must be a non-empty string without '/', got {name!r}")
    has_values, has_range = "values" in raw, "range" in raw
    if has_values == has_range:
        raise err(label, f"axis {name!r} needs exactly one of 'values' or 'range' + 'count'")
    if has_values:
        values = raw["values"]
        if not isinstance(values, list) or not values:
            raise err(label, f"axis {name!r} has an empty or invalid 'values' list: {values!r}")
        if len(values) > max_cells:
            raise err(label, f"axis {name!r} has {len(values)} values, more than max_cells = {max_cells}")
    else:
        rng, count = raw["range"], raw.get("count")
        if (
            not isinstance(rng, list)
            or len(rng) != 2
            or not all(isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) for x in rng)
            or rng[0] > rng[1]
        ):
            raise err(label, f"axis {name!r}: range must be [low, high] with low <= high, got {rng!r}")
        if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= max_cells:
            raise err(  # counted before a value is made: each value is a cell at least
                label, f"axis {name!r}: count must be an integer in [1, max_cells = {max_cells}], got {count!r}"
            )
        if count > 1 and rng[0] == rng[1]:
            raise err(label, f"axis {name!r}: an empty range {rng!r} cannot hold {count} values")
        values = [float(x) for x in np.linspace(rng[0], rng[1], count)] if count > 1 else [float(rng[0])]
    if len(set(map(repr, values))) != len(values):
        raise err(label, f"axis {name!r} repeats a value: {values!r}")
    extra = raw.get("with", {})
    if not isinstance(extra, dict):
        raise err(label, f"axis {name!r}: 'with' must be a table of \"section.key\" = value, got {extra!r}")
    for k in extra:
        p = field_path(k)
        if p is None:
            raise err(label, f"axis {name!r}: unknown setting {k!r} in 'with'")
        _check_field(label, k, p, f"axis {name!r}: unknown setting in 'with'")
        if ".".join(p) in TRAINED_ONCE:
            why = TRAINED_ONCE[".".join(p)]
            raise err(label, f"axis {name!r}: {k!r} in 'with' changes nothing a cell runs: {why}")
    template = raw.get("template")
    if template is not None:
        if not isinstance(template, list) or sum(1 for t in template if t == "$") != 1:
            raise err(label, f'axis {name!r}: template must be a list with exactly one "$", got {template!r}')
        template = tuple(template)
    return Axis(name=name, field=fld, values=tuple(values), template=template, extra=tuple(sorted(extra.items())))


def _check_field(label: str, fld: str, path: tuple[str, ...], what: str) -> None:
    """A field's parts name a setting of a settings table, or an option of ``[controllers.<name>]`` /
    ``[mismatches.<name>]`` (which controllers and mismatches: `parse_sweep`, the plan)."""
    if option_field(path):
        return
    section, key = path
    if section in OPTION_TABLES:
        raise err(label, f"{what} {fld!r}: an option is '{section}.<name>.<option>', e.g. '{section}.pi.kp'")
    if section not in SECTIONS:
        allowed = sorted(SECTIONS) + [f"{t}.<name>" for t in OPTION_TABLES]
        raise err(label, f"{what} {fld!r}: no settings table [{section}]; allowed: {allowed}")
    names = {TOML_KEYS.get((section, f.name), f.name) for f in dataclasses.fields(SECTIONS[section])}  # as in TOML
    if key not in names:
        raise err(label, f"{what} {fld!r}: [{section}] has no setting {key!r}; allowed: {sorted(names)}")


def _resolve_models(axes: tuple[Axis, ...], base: dict, folder: Path | None) -> tuple[tuple[Axis, ...], dict]:
    """Relative MJCF paths (``[base.plant] model``, a ``plant.model`` axis's values and `with`) read from `folder`
    (the sweep file's; None: the working directory), as a settings file's are
    (`wmr_sim.settings.resolve_model_path`)."""
    folder = Path.cwd() if folder is None else folder

    def one(value):
        if not isinstance(value, str) or not value:
            return value
        return resolve_model_path({"plant": {"model": value}}, folder)["plant"]["model"]

    base = resolve_model_path(base, folder) if isinstance(base.get("plant"), dict) else base
    out = []
    for a in axes:
        if a.path == ("plant", "model"):
            a = dataclasses.replace(a, folder=str(folder))
        if any(k == "plant.model" for k, _ in a.extra):
            a = dataclasses.replace(a, extra=tuple((k, one(v) if k == "plant.model" else v) for k, v in a.extra))
        out.append(a)
    return tuple(out), base


def _controllers(sw: dict, where: str) -> list[str]:
    """[sweep] controllers: a non-empty list of distinct names (resolved by the plan)."""
    controllers = sw.get("controllers", list(DEFAULT_SWEEP))
    if not isinstance(controllers, list) or not controllers:
        raise err(where, f"[sweep] controllers must be a non-empty list, got {controllers!r}")
    for c in controllers:
        if not isinstance(c, str):
            raise err(where, f"[sweep] controllers must be names, got {c!r}")
    if len(set(controllers)) != len(controllers):
        raise err(where, f"[sweep] controllers repeat a name: {controllers!r}")
    return controllers


def _experiments_and_seeds(sw: dict, where: str) -> tuple[list[str], list[int]]:
    if isinstance(sw.get("experiments"), list) and len(set(map(str, sw["experiments"]))) != len(sw["experiments"]):
        raise err(where, f"[sweep] experiments repeat a name: {sw['experiments']!r}")
    experiments = sw.get("experiments", ["eq28"])
    allowed = [*VELOCITY_EXPERIMENTS, *DRIVE_EXPERIMENTS]
    if not isinstance(experiments, list) or not experiments:
        raise err(where, f"[sweep] experiments must be a non-empty list, got {experiments!r}")
    for e in experiments:
        if e not in allowed:
            raise err(where, f"unknown experiment {e!r}; allowed: {allowed}")
    seeds = sw.get("seeds", [0])
    if (
        not isinstance(seeds, list)
        or not seeds
        or not all(isinstance(s, int) and not isinstance(s, bool) and 0 <= s < 2**31 for s in seeds)
        or len(set(seeds)) != len(seeds)
    ):
        raise err(where, f"[sweep] seeds must be a non-empty list of distinct integers >= 0, got {seeds!r}")
    return experiments, seeds


def _scalars(sw: dict, where: str) -> dict:
    """[sweep] train_cycles, mode, posture, tuning, max_cells and name, checked."""
    cycles = sw.get("train_cycles", 500)
    if isinstance(cycles, bool) or not isinstance(cycles, int) or not 4 <= cycles <= 1_000_000:
        raise err(where, f"[sweep] train_cycles must be an integer in [4, 1000000], got {cycles!r}")
    mode = sw.get("mode", "separate")
    if mode not in ("separate", "product"):
        raise err(where, f"[sweep] mode must be 'separate' or 'product', got {mode!r}")
    posture = sw.get("posture", "pnc")
    if not isinstance(posture, str) or not posture:  # the name is resolved by the plan
        raise err(where, f"[sweep] posture: controller name must be a non-empty string, got {posture!r}")
    tuning = sw.get("tuning", "grid")
    if tuning not in ("grid", "quick"):
        raise err(where, f"[sweep] tuning must be 'grid' or 'quick', got {tuning!r}")
    max_cells = sw.get("max_cells", MAX_CELLS)
    if isinstance(max_cells, bool) or not isinstance(max_cells, int) or max_cells < 1:
        raise err(where, f"[sweep] max_cells must be an integer >= 1, got {max_cells!r}")
    name = sw.get("name", _default_name(where))
    if not safe_component(name):
        raise err(
            where,
            f"[sweep] name becomes a directory name (runs/sweep-<name>, wmr report's page): it must be 1-{NAME_MAX} "
            f"letters, digits, '.', '_' or '-', not starting with '.', got {name!r}",
        )
    return dict(train_cycles=cycles, mode=mode, posture=posture, tuning=tuning, max_cells=max_cells, name=name)


def _tables(data: dict, where: str, names: set[str]) -> tuple[dict, dict, list, dict]:
    """[controllers.<name>] (only of the controllers and posture in `names`), [base.*], [[axis]] and
    [mismatches.<name>], checked for shape."""
    options = data.get(OPTIONS_TABLE, {})
    if not isinstance(options, dict) or not all(isinstance(v, dict) for v in options.values()):
        raise err(where, "[controllers] must hold one table per controller: [controllers.<name>] with its options")
    stray = sorted(set(options) - names)
    if stray:
        raise err(where, f"[controllers.<name>] for {stray}, which the sweep does not run (controllers, posture)")
    mismatches = data.get(MISMATCHES_TABLE, {})
    if not isinstance(mismatches, dict) or not all(isinstance(v, dict) and k for k, v in mismatches.items()):
        raise err(where, "[mismatches] must hold one table per mismatch: [mismatches.<name>] with its options")
    base = data.get("base", {})
    if not isinstance(base, dict) or not all(isinstance(v, dict) for v in base.values()):
        raise err(where, "[base] must hold settings tables like [base.plant]")
    raw_axes = data.get("axis", [])
    if not isinstance(raw_axes, list):
        raise err(where, "axes are written [[axis]] (an array of tables)")
    return options, base, raw_axes, mismatches


def _check_option_axes(axes: tuple[Axis, ...], where: str, names: set[str]) -> None:
    """A controller-option axis names a controller the sweep runs (`names`: controllers, posture)."""
    for i, a in enumerate(axes):
        for path in [a.path] + [field_path(k) for k, _ in a.extra]:
            if path is not None and option_field(path) and path[0] == OPTIONS_TABLE and path[1] not in names:
                raise err(
                    f"{where} [[axis]] #{i + 1}",
                    f"axis {a.name!r}: {path[1]!r} is no controller of this sweep (controllers, posture: "
                    f"{sorted(names)}); its option cannot be an axis",
                )


def parse_sweep(text: str, where: str = "<text>", folder: str | Path | None = None) -> SweepSpec:
    """Read and check a sweep file's text (its format: see the module docstring); nothing is resolved or built but
    relative MJCF paths, read from `folder` (default: the folder of the file `where` names, else the working
    directory)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise err(where, f"is not valid TOML: {exc}") from None
    unknown = sorted(set(data) - {"sweep", "base", "axis", OPTIONS_TABLE, MISMATCHES_TABLE})
    if unknown:
        raise err(
            where,
            f"unknown table(s) {unknown}; allowed: [sweep], [base.*], [[axis]], [controllers.<name>], "
            "[mismatches.<name>]",
        )
    sw = data.get("sweep")
    if not isinstance(sw, dict):
        raise err(where, "needs a [sweep] table (name, controllers, experiments, seeds)")
    bad = sorted(set(sw) - SWEEP_KEYS)
    if bad:
        raise err(where, f"unknown [sweep] key(s) {bad}; allowed: {sorted(SWEEP_KEYS)}")
    controllers = _controllers(sw, where)
    experiments, seeds = _experiments_and_seeds(sw, where)
    scalars = _scalars(sw, where)
    names = {*controllers, scalars["posture"]}
    options, base, raw_axes, mismatches = _tables(data, where, names)
    axes = tuple(_axis(i, a, where, scalars["max_cells"]) for i, a in enumerate(raw_axes))
    if len({a.name for a in axes}) != len(axes):
        raise err(where, f"axis names repeat: {[a.name for a in axes]}")
    _check_option_axes(axes, where, names)
    if folder is None and Path(where).is_file():
        folder = Path(where).resolve().parent
    axes, base = _resolve_models(axes, base, None if folder is None else Path(folder))
    scalars["folder"] = "" if folder is None else str(folder)
    return SweepSpec(
        controllers=tuple(controllers),
        experiments=tuple(experiments),
        seeds=tuple(seeds),
        base=base,
        axes=axes,
        source=text,
        options={k: dict(v) for k, v in options.items()},
        mismatches={k: dict(v) for k, v in mismatches.items()},
        where=where,
        **scalars,
    )


def load_sweep(path: str | Path) -> SweepSpec:
    """A sweep file by path, or one of the example sweeps by name (`wmr_sim.io.resources.find_sweep`); the copy in a
    sweep directory reads its relative paths from the folder of the file it was copied from (`ORIGIN_FILE`)."""
    try:
        p = find_sweep(path)
    except FileNotFoundError as exc:
        raise ConfigError(str(exc)) from None
    return parse_sweep(read_text(p, "sweep file"), str(p), origin(p.parent))


def origin(directory: str | Path) -> Path | None:
    """The folder a sweep directory's copy of its sweep file was copied from (`ORIGIN_FILE`), None if it says none."""
    try:
        folder = json.loads((Path(directory) / ORIGIN_FILE).read_text(encoding="utf-8")).get("folder")
    except (OSError, ValueError, AttributeError):
        return None
    return Path(folder) if isinstance(folder, str) and folder else None
