"""A sweep's plan: what a `wmr_sim.studies.sweep_spec.SweepSpec` means, resolved and checked once, before anything
runs — every controller's registry entry, every cell's settings, the trainings and tunings the cells copy, each with
its folder and key. The runner (`wmr_sim.studies.sweep`) and the report (`wmr_sim.studies.sweep_report`) only read it.

What a cell is: one (axis value, controller, experiment, seed). A controller that copies a training (the registry
entry's ``training``: DHP, ``dhp_frozen``, every other adaptive-critic design at its tuned rates, DHP with the VNC's
options) is trained once per seed on the base settings (the robot the designer had) and then *tested* on the
perturbed plant, learning on or frozen as its name says (`wmr_sim.catalogue.learners.tested_vnc`); PI and computed
torque are tuned once on eq. (27) of the base plant (`wmr_sim.catalogue.build.tune_velocity_baseline`) unless their
``[controllers.<name>]`` table gives the gains. Path experiments drive with the sweep's posture controller (the PNC
of the same seed's DHP training by default) in front of each velocity loop. Model perturbations (``model.mass_scale``,
``vnc.model_b``) change what the controllers assume, at test time; the plant keeps the truth. A controller of yours
copies no training and is made for every cell from the cell's settings (its perturbed ``[model]``); its cells' keys
hold its identity (`wmr_sim.registry.identity`: entry point, options, declared ``version``).

`plan` refuses (`ConfigError`, naming the sweep file) an unknown controller or posture controller, one that needs
an artefact a sweep cannot make (SAC's and PPO's actor, trained by `wmr compare`), settings a controller cannot take,
more cells than ``max_cells``, and an axis that no cell acts on — one no cell reads, or one every controller reading
it ignores (`inert_settings`: a frozen VNC's learning rates, the rates a design takes from its tuning, a setting from
the checkpoint), naming each controller and why.

A cell's key hashes exactly its work: the settings its experiment and controller read (`EVERY_CELL_READS`,
`wmr_sim.registry.Entry.reads`) less those its controller ignores, the keys of the training and tuning it copies,
the controller's identity (with its cell's ``[controllers.<name>]`` options: an option axis of one controller changes
no other's keys), and the version of the code it runs — the modules reached from the cell's runner (`CELL_ROOTS`,
and the built-in mismatches, `MISMATCHES_MODULE`), its controller's factory (`wmr_sim.registry.Entry.code`) and the
shipped MJCF (`wmr_sim.io.provenance`). The plant's robot file (``plant.model``) counts by its content and its
includes' (`wmr_sim.plant.model_file.content_hash`), not by where it is; each mismatch the cell applies
(``plant.mismatches``) by its ``[mismatches.<name>]`` options and its code (`wmr_sim.registry.mismatch_code_version`:
a file of yours by its content). Cells with the same key are computed once, and ``--resume`` reruns exactly the
cells whose key changed.

An option axis (``controllers.<name>.<option>``, ``mismatches.<name>.<option>``) sets that key of the cell's
``[controllers.<name>]`` / ``[mismatches.<name>]`` table; one of a mismatch the cell does not apply is refused (add it
to ``[base.plant] mismatches``), as is a robot file MuJoCo cannot load or that lacks a part the plant needs
(`wmr_sim.plant.model_file.load`), and a mismatch name the registry does not know.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wmr_sim import registry
from wmr_sim.catalogue.learners import inert_vnc, learner_vnc
from wmr_sim.io.provenance import code_hash, file_hash, module_file
from wmr_sim.settings import MISMATCHES, OPTION_TABLES, ConfigError, Settings, build
from wmr_sim.studies.sweep_spec import OPTIONS_TABLE, Axis, SweepSpec, err, field_path, option_field, parse_sweep
from wmr_sim.tasks.rows import VELOCITY_EXPERIMENTS

EVERY_CELL_READS = ("plant", "constraints", "train.seed", "train.plant", "train.feedback")
"""The settings every cell reads: the plant it runs on (and which: MuJoCo or nominal), what the loop feeds back, the
limits its metrics count, the seed. A cell's key hashes these, what its experiment and controller read
(`wmr_sim.registry.Entry.reads`), its trainings' and tunings' keys and the code it runs — nothing else: a setting no
cell reads (``[compare]``, ``train.checkpoint_every``, ``[drive]`` in a velocity cell) reruns nothing."""
DRIVE_READS = ("drive.time_limit_factor", "drive.start_offset", "planner")
"""What a path cell reads beside (its path is the experiment's, its posture controller [sweep] posture's)."""
TRAINING_READS = ("train", "plant", "vnc", "inverse", "model")
"""What a training reads (`wmr_sim.studies.experiments.train`: the supervised drive on the plant, the VNC on the
nominal model, the PNC's LM fit), less ``train.checkpoint_every`` (when it saves, not what it learns)."""
_NOT_READ = ("compare", "controllers", "mismatches")
"""Never part of a cell's settings as tables: `wmr compare`'s, and the options (a controller's own are in its
identity, those of the mismatches its plant applies in its ``plant``: `plant_work`)."""

RUN_CELL = "wmr_sim.studies.sweep_cell:run_cell"
"""What a worker runs for every cell (`wmr_sim.io.backends`): the row and its failures."""
CELL_RUNNERS = {
    "velocity": "wmr_sim.studies.sweep_cell:velocity_cell",
    "drive": "wmr_sim.studies.sweep_cell:drive_cell",
}
"""The experiment of a cell by its kind: `RUN_CELL` calls the one its task names."""
TRAINING_ROOT = "wmr_sim.studies.sweep_cell:pretrain"
TUNING_ROOT = "wmr_sim.studies.sweep_cell:tune_classic"
CELL_ROOTS = {kind: (RUN_CELL, runner, "models") for kind, runner in CELL_RUNNERS.items()}
"""The roots of the code a cell runs beside its controller's (`wmr_sim.io.provenance.code_hash`)."""
MISMATCHES_MODULE = "wmr_sim.plant.mismatches"
"""The built-in mismatches, hashed with every cell's, training's and tuning's code (`code_roots`): the plant finds
them by their names in the settings (`wmr_sim.registry.mismatch_entry`), which the walk does not follow."""
LEARNER = "wmr_sim.catalogue.learners:trained"
"""The factory of the controllers that load a training's VNC (its arguments: the training, learning on or off)."""
TUNED_BY = "wmr_sim.catalogue.classic:classic"
"""The factory of the loops whose gains are tuned on eq. (27) unless given (its argument: the loop's kind)."""


@dataclass(frozen=True)
class Cell:
    """One row of the results: its point, controller, experiment, seed, the key of its work and what it copies."""

    axis: str
    value: Any
    point: tuple
    controller: str
    experiment: str
    seed: int
    settings: dict
    key: str
    kind: str = "velocity"
    """"velocity" or "drive" (`CELL_RUNNERS`)."""
    trained: str = ""
    """The folder (in the sweep directory) of the training whose VNC or PNC it copies."""
    training: tuple | None = None
    """(training, seed) it needs done first, None: none."""
    fit_pnc: bool = False
    """Whether it drives behind the PNC of that training (its LM fit is needed too)."""

    @property
    def ident(self) -> str:
        """The cell's place in the sweep (its axis value, controller, experiment and seed), whatever its work."""
        label = self.value if isinstance(self.value, str) else json.dumps(self.value)
        return f"{self.axis}={label}/{self.controller}/{self.experiment}/seed{self.seed}"


@dataclass(frozen=True)
class Training:
    """One supervised drive (`wmr_sim.studies.sweep_cell.pretrain`) of one seed: its settings, folder and key."""

    name: str
    seed: int
    settings: dict
    folder: str
    key: str


@dataclass(frozen=True)
class Tuning:
    """One classic loop's gains, tuned on eq. (27) of the first seed's base settings (`[sweep] tuning`'s grid)."""

    kind: str
    settings: dict
    grid: str
    key: str


@dataclass(frozen=True)
class Plan:
    """Everything a sweep runs, resolved once (`plan`)."""

    spec: SweepSpec
    entries: dict
    """Every controller's and the posture controller's `wmr_sim.registry.Entry`, by name."""
    cells: list[Cell]
    trainings: dict
    """(training, seed) → `Training`."""
    tunings: dict
    """Loop name → `Tuning`, for the loops tuned here."""
    tested: dict
    """Controller → (training, learning) for those that load a training's VNC."""
    code: dict
    """The code versions the keys are made of, by what they version (``"controller dhp"``, ...)."""
    settings: dict
    """The sweep-wide settings the keys are made of, flat (the first seed's base, [sweep] train_cycles and tuning,
    the controllers' options)."""
    isolate: bool = False
    """Whether a controller is an entry point of yours, run in a worker of its own (it could end its process)."""

    @property
    def name(self) -> str:
        return self.spec.name


# ------------------------------------------------------------------------------------------- expansion
def count_cells(spec: SweepSpec) -> int:
    """How many cells `spec` defines, counted without building one."""
    if spec.mode == "product":
        points = math.prod(len(a.values) for a in spec.axes)
    else:
        points = max(1, sum(len(a.values) for a in spec.axes))
    return points * len(spec.seeds) * len(spec.controllers) * len(spec.experiments)


def points(spec: SweepSpec) -> list[tuple[tuple[Axis, Any], ...]]:
    """The perturbation points: each axis value alone ("separate"), or every combination ("product")."""
    if not spec.axes:
        return [()]
    if spec.mode == "product":
        return [tuple(zip(spec.axes, vals, strict=True)) for vals in itertools.product(*(a.values for a in spec.axes))]
    return [((a, v),) for a in spec.axes for v in a.values]


def overrides(spec: SweepSpec, seed: int, point=(), skip: str | None = None) -> dict:
    """The settings overrides of one cell: the base, the options (``[controllers.<name>]``,
    ``[mismatches.<name>]``), the seed, each axis's value and `with` settings (but `skip`)."""
    ov = {k: ({n: dict(o) for n, o in v.items()} if k in OPTION_TABLES else dict(v)) for k, v in spec.base.items()}
    for table, given in ((OPTIONS_TABLE, spec.options), (MISMATCHES, spec.mismatches)):
        for name, opts in given.items():
            ov.setdefault(table, {}).setdefault(name, {}).update(opts)
    ov.setdefault("train", {}).update(seed=seed, cycles=spec.train_cycles)
    ov.setdefault("plant", {}).setdefault("fault_seed", seed)
    for axis, value in point:
        for k, v in axis.extra:
            if k != skip:
                _set(ov, field_path(k), v)
        _set(ov, axis.path, axis.setting(value))
    return ov


def _set(ov: dict, path: tuple[str, ...], value) -> None:
    """Set a setting (section, key) or an option (table, name, option) in overrides `ov`."""
    table = ov.setdefault(path[0], {})
    if len(path) == 3:
        table = table.setdefault(path[1], {})
    table[path[-1]] = value


def base_settings(spec: SweepSpec, seed: int) -> Settings:
    """The unperturbed settings of one seed: what the trainings learn on and the classic loops are tuned on."""
    return build(overrides(spec, seed))


def training_settings(spec: SweepSpec, training: str, seed: int) -> Settings:
    """What a training learns on for one seed: the base settings, with a design's tuned rates or a variant's options
    (`wmr_sim.catalogue.learners.learner_vnc`; DHP keeps the sweep's `[vnc]`)."""
    base = base_settings(spec, seed)
    return dataclasses.replace(base, vnc=learner_vnc(base.vnc, training))


def trained_dir(training: str, seed: int) -> str:
    """Where a sweep keeps one training for one seed, in its directory (DHP's where it always was)."""
    return f"trained/seed{seed}" if training == "dhp" else f"trained/{training}/seed{seed}"


def flat_settings(st: dict) -> dict:
    """A settings dict (`Settings.to_dict`) as "section.key" columns (lists as JSON)."""
    out = {}
    for section, table in st.items():
        if section in OPTION_TABLES:  # [controllers.<name>], [mismatches.<name>]: "controllers.pi.kp" (as JSON)
            out.update({f"{section}.{n}.{k}": json.dumps(v) for n, opts in table.items() for k, v in opts.items()})
            continue
        for k, v in table.items():
            out[f"{section}.{k}"] = json.dumps(v, sort_keys=True) if isinstance(v, list | tuple | dict) else v
    return out


def _key(payload: dict) -> str:
    return hashlib.sha1(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:16]


# ------------------------------------------------------------------------------------ what a cell uses
def select(settings: dict, reads) -> dict:
    """The part of a settings dict (`Settings.to_dict`) that `reads` names ("section" or "section.key"); None: every
    section but `wmr compare`'s and the controllers' options."""
    if reads is None:
        out = {k: v for k, v in settings.items() if k not in _NOT_READ}
    else:
        out = {}
        for r in reads:
            section, _, key = r.partition(".")
            if key:
                out.setdefault(section, {})[key] = settings[section][key]
            else:
                out[section] = settings[section]
    if out.get("plant") is settings.get("plant") and "plant" in out:
        out["plant"] = plant_work(settings)
    return out


_FILES: dict = {}
"""The robot files' content hashes and the mismatches' code versions, read once per plan (`plan` clears it)."""


def plant_work(settings: dict) -> dict:
    """The ``[plant]`` table of a settings dict as a key hashes it: the robot file by its content (and its includes'),
    not its path; each mismatch applied with its ``[mismatches.<name>]`` options and its code."""
    plant = dict(settings["plant"])
    if plant.get("model"):
        plant["model"] = "sha256:" + _content(plant["model"])
    names = plant.get("mismatches") or ()
    if names:
        options = settings.get(MISMATCHES, {})
        plant["mismatch_work"] = [
            {"name": n, "options": _options_of(options, n), "code": _mismatch_code(n)} for n in names
        ]
    return plant


def _options_of(table: dict, name: str) -> dict:
    """The ``[mismatches.<name>]`` options of `name` in `table`: its own, or the table of the same file spelt
    otherwise (`wmr_sim.registry.canonical`, as the plant finds them)."""
    if name in table:
        return dict(table[name])
    same = [k for k in table if registry.canonical(k) == registry.canonical(name)]
    return dict(table[same[0]]) if same else {}


def _content(model: str) -> str:
    if ("model", model) not in _FILES:
        from wmr_sim.plant import model_file  # MuJoCo: only for a sweep of a robot file

        _FILES["model", model] = model_file.content_hash(model)
    return _FILES["model", model]


def _mismatch_code(name: str) -> str:
    if ("mismatch", name) not in _FILES:
        _FILES["mismatch", name] = registry.mismatch_code_version(name)
    return _FILES["mismatch", name]


def tested_as(controller) -> tuple[str, bool] | None:
    """(training, learning) of a built-in (a name or its `wmr_sim.registry.Entry`) that loads a training's VNC
    (`wmr_sim.catalogue.learners.trained`: the VNC, the designs, the variants), None for any other controller."""
    e = registry.entry(controller) if isinstance(controller, str) else controller
    if not e.builtin or e.training is None or LEARNER not in e.code:
        return None
    training, learning = e.factory.args
    return training, learning


def training_of(e) -> str:
    """The training a controller's cells use: its entry's (the VNC, a design, a variant), else DHP's (whose PNC the
    path cells of every other loop drive behind)."""
    return e.training if e.training is not None else "dhp"


def inert_settings(how: tuple[str, bool] | None, settings: Settings, controller: str = "") -> dict[str, str]:
    """The settings ("vnc.key", or "model" for the whole table) that a controller loading a training (`how`:
    `tested_as`) reads but does not act on in a cell of `settings`, each with why (`inert_vnc`); none for a
    controller that loads no training (it acts on what it reads)."""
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


def acting(inert: dict[str, str], selected: dict) -> dict:
    """`selected` (`select` of the settings a cell reads) with every setting its controller does not act on
    (`inert`: `inert_settings`) at its default: what its cell's key hashes, so that cells whose controller acts
    alike share one key (and an axis no cell acts on is refused)."""
    if not inert:
        return selected
    out = dict(selected)
    defaults = _defaults()
    if "model" in inert and "model" in out:
        out["model"] = defaults["model"]
    if "vnc" in out:
        out["vnc"] = {k: defaults["vnc"][k] if f"vnc.{k}" in inert else v for k, v in out["vnc"].items()}
    return out


def _cell_reads(entries: dict, posture: str, controller: str, experiment: str):
    """The settings one (controller, experiment) cell reads (None: every section but `_NOT_READ`)."""
    own = entries[controller].reads
    used = None if own is None else (*EVERY_CELL_READS, *own)
    if experiment in VELOCITY_EXPERIMENTS or used is None:
        return used
    reads = entries[posture].reads
    return None if reads is None else (*used, *DRIVE_READS, *reads)


def _is_read(fld: str, reads, own: tuple[str, ...] = ()) -> bool:
    """Whether a cell reading `reads` (`_cell_reads`) of controllers `own` (its loop and, on a path, its posture
    controller) reads setting or option `fld`: a mismatch's option with the plant, a controller's its own."""
    path = field_path(fld) or tuple(fld.split("."))
    if option_field(path):
        if path[0] == OPTIONS_TABLE:
            return path[1] in own
        fld, path = "plant", ("plant",)  # a mismatch's: part of the plant
    section = path[0]
    if reads is None:
        return section not in _NOT_READ
    return ".".join(path) in reads or section in reads


# ------------------------------------------------------------------------------------------- the checks
def sweepable() -> list[str]:
    """The built-in velocity loops a sweep can test: every one but those that need an artefact a sweep cannot make
    (`wmr_sim.registry.Entry.needs`: SAC's and PPO's actor, trained by `wmr compare`)."""
    return [n for n in registry.names("velocity") if registry.entry(n).builtin and not registry.entry(n).needs]


def _resolve(spec: SweepSpec) -> dict:
    """Every controller's and the posture controller's registry entry, each looked up once; a name the registry does
    not know, one of the other kind, or one that needs what a sweep cannot make (an actor `wmr compare` trains) is
    refused."""
    entries = {}
    for c in spec.controllers:
        try:
            entries[c] = registry.entry(c, "velocity")
        except ConfigError as exc:
            raise err(spec.where, f"[sweep] controllers: {exc}") from None
        if entries[c].needs:
            raise err(
                spec.where,
                f"[sweep] controllers: {c!r} is trained by `wmr compare`, not by a sweep; allowed built-ins: "
                f"{sweepable()}, or your own (an entry point)",
            )
    try:
        entries.setdefault(spec.posture, registry.entry(spec.posture, "posture"))
    except ConfigError as exc:
        raise err(spec.where, f"[sweep] posture: {exc}") from None
    return entries


def _check_size(spec: SweepSpec) -> None:
    """The sweep's size, counted before a single cell is built: a typo in a range must not run for hours."""
    n_cells = count_cells(spec)
    per_point = len(spec.seeds) * len(spec.controllers) * len(spec.experiments)
    if n_cells > spec.max_cells:
        raise err(
            spec.where,
            f"defines {n_cells} cells ({n_cells // per_point} points × {len(spec.seeds)} seeds × "
            f"{len(spec.controllers)} controllers × {len(spec.experiments)} experiments), more than max_cells = "
            f"{spec.max_cells}; set [sweep] max_cells to run it",
        )


def _check_plant(settings: Settings, point: tuple, checked: set) -> None:
    """The plant of one cell's settings, checked once per robot file and mismatch: the file loads with every part
    the plant needs, each mismatch is one the registry knows, and an option axis of a mismatch is one it applies."""
    plant = settings.plant
    if (plant.model, plant.names) not in checked:
        from wmr_sim.plant import model_file  # MuJoCo: only for a sweep of a robot file

        checked.add((plant.model, plant.names))
        if plant.model:
            try:
                model_file.load(plant.model, plant.names)
            except model_file.ModelFileError as exc:
                raise ConfigError(str(exc)) from None
    for name in plant.mismatches:
        if ("mismatch", name) not in checked:
            try:
                registry.mismatch_entry(name)
            except ConfigError as exc:
                raise ConfigError(f"plant.mismatches: {exc}") from None
            checked.add(("mismatch", name))
    make = getattr(registry, "make_mismatches", None)  # each factory takes its options (a bad one: refused now)
    made = ("made", plant.mismatches, json.dumps(plant_work(settings.to_dict()), sort_keys=True, default=str))
    if plant.mismatches and make is not None and made not in checked:
        try:
            make(settings)
        except TypeError as exc:  # a factory that made no mismatch (registry.ControllerError)
            raise ConfigError(f"plant.mismatches: {exc}") from None
        checked.add(made)
    applied = {registry.canonical(n) for n in plant.mismatches}
    for axis, _ in point:
        for path in [axis.path] + [field_path(k) for k, _ in axis.extra]:
            if option_field(path) and path[0] == MISMATCHES and registry.canonical(path[1]) not in applied:
                raise ConfigError(
                    f"axis {axis.name!r} sets an option of mismatch {path[1]!r}, which this cell does not apply "
                    f"(plant.mismatches = {list(plant.mismatches)!r}): add it to [base.plant] mismatches"
                )


def _check_base(spec: SweepSpec, entries: dict, tested: dict) -> Settings:
    """The first seed's base settings, what every training learns with and every trained controller is tested
    with."""
    try:
        base = registry.check_settings(base_settings(spec, spec.seeds[0]))
        _check_plant(base, (), set())
        _check_options(spec, base)
        for c in spec.controllers:
            if entries[c].training is not None:
                training_settings(spec, training_of(entries[c]), spec.seeds[0])
            inert_settings(tested.get(c), base, c)
    except ValueError as exc:  # ConfigError, or a design's VNCConfig refusing the [vnc] settings
        raise err(spec.where, f"[base]: {exc}") from None
    return base


def _check_options(spec: SweepSpec, settings: Settings) -> None:
    """Refuse an option a built-in the sweep makes does not take (`wmr_sim.registry.check_options`): before any
    training or tuning, not in every cell after them."""
    made = (x for c in spec.controllers for e in spec.experiments for x in _own(spec, c, e))
    for name in dict.fromkeys(made):
        registry.check_options(settings, name)


def _build_points(spec: SweepSpec, tested: dict) -> list[tuple[tuple, Settings]]:
    """Every point and its settings (first seed), each checked with what every controller is tested with."""
    built = []
    checked: set = set()
    for point in points(spec):
        try:
            built.append((point, build(overrides(spec, spec.seeds[0], point))))
            _check_plant(built[-1][1], point, checked)
            _check_options(spec, built[-1][1])
            for c in spec.controllers:
                inert_settings(tested.get(c), built[-1][1], c)
        except ConfigError as exc:
            label = ", ".join(f"{a.name} = {v!r}" for a, v in point)
            raise err(spec.where, f"axis value {label}: {exc}") from None
    return built


def _why_not(entries: dict, spec: SweepSpec, tested: dict, ce: tuple, fld: str, settings: Settings) -> str:
    """Why no cell of (controller, experiment) `ce` acts on `fld`: it does not read it, or it ignores it."""
    controller = ce[0]
    if not _is_read(fld, _cell_reads(entries, spec.posture, *ce), _own(spec, *ce)):
        return f"{controller} does not read it"
    inert = inert_settings(tested.get(controller), settings, controller)
    why = inert.get(fld) or inert.get(fld.split(".", 1)[0])
    return f"{controller} ignores it ({why})" if why else f"{controller} acts alike at every value"


def _check_axes_act(spec: SweepSpec, entries: dict, tested: dict, built: list[tuple[tuple, Settings]]) -> None:
    """Refuse an axis (or an axis's `with` setting) that no cell of the sweep acts on: one no cell reads (a drive
    setting in a sweep of velocity experiments, ...), or one that every controller reading it ignores (a learning rate
    of a frozen VNC, a rate a design takes from its tuning, ...): every row would be the same and record the value as
    if it had been used. `built`: each point and its settings (first seed); a point's cells are compared with those
    of the points that differ from it in this axis alone."""
    pairs = [(c, e) for c in spec.controllers for e in spec.experiments]
    reads = {ce: _cell_reads(entries, spec.posture, *ce) for ce in pairs}

    def work(settings: Settings, ce) -> str:
        selected = acting(inert_settings(tested.get(ce[0]), settings), select(settings.to_dict(), reads[ce]))
        options = {c: registry.options_of(settings, c) for c in _own(spec, *ce)}  # its own [controllers.<name>]
        return json.dumps({"settings": selected, "options": options}, sort_keys=True, default=str)

    for axis in spec.axes:
        groups: dict[tuple, list[Settings]] = {}
        for point, settings in built:
            if any(a is axis for a, _ in point):
                groups.setdefault(tuple((a.name, repr(v)) for a, v in point if a is not axis), []).append(settings)
        checks = [(axis.field, list(groups.values()))]
        one = ((axis, axis.values[0]),)
        for k, _ in axis.extra:  # a `with` setting: the axis's first value with it and without it
            with_it = build(overrides(spec, spec.seeds[0], one))
            checks.append((k, [[with_it, build(overrides(spec, spec.seeds[0], one, skip=k))]]))
        for fld, sets in checks:
            if any(len({work(st, ce) for st in group}) > 1 for group in sets for ce in pairs):
                continue
            kinds = sorted({"velocity" if e in VELOCITY_EXPERIMENTS else "path" for e in spec.experiments})
            why = "; ".join(dict.fromkeys(_why_not(entries, spec, tested, ce, fld, sets[0][0]) for ce in pairs))
            raise err(
                spec.where,
                f"axis {axis.name!r}: no cell of this sweep reads {fld!r} where it acts ({why}; with "
                f"{' and '.join(kinds)} experiments {list(spec.experiments)}); every row would be the same",
            )


def _own(spec: SweepSpec, controller: str, experiment: str) -> tuple[str, ...]:
    """The controllers a (controller, experiment) cell makes: its loop and, on a path, the posture controller."""
    return (controller,) if experiment in VELOCITY_EXPERIMENTS else (controller, spec.posture)


# ------------------------------------------------------------------------------------------- the keys
def _identity(name: str, options: dict | None) -> dict:
    """A controller's identity (`wmr_sim.registry.identity`) and, for an option naming a file (an actor), the file's
    content: retraining it in place reruns its cells."""
    ident = registry.identity(name, options)
    files = {
        k: file_hash(v)
        for k, v in (options or {}).items()
        if isinstance(v, str) and len(v) < 4096 and Path(v).is_file()
    }
    return {**ident, "files": files} if files else ident


def code_roots(roots: tuple[str, ...]) -> tuple[str, ...]:
    """`roots` and the built-in mismatches' module (`MISMATCHES_MODULE`, where there is one): what the plant a piece
    of work builds may run."""
    return (*roots, MISMATCHES_MODULE) if module_file(MISMATCHES_MODULE) is not None else roots


def _code(entries: dict, mismatches=()) -> dict:
    """The code versions the keys are made of (`wmr_sim.io.provenance.code_hash` of each root's modules; each
    mismatch a cell applies, `wmr_sim.registry.mismatch_code_version`)."""
    code = {"every cell": code_hash(code_roots((RUN_CELL, "models")))}  # a part of each kind's: what a reader sees
    code.update({f"{kind} experiments": code_hash(code_roots(roots)) for kind, roots in CELL_ROOTS.items()})
    code["training"] = code_hash(code_roots((TRAINING_ROOT, "models")))
    code["tuning"] = code_hash(code_roots((TUNING_ROOT, "models")))
    code.update({f"controller {name}": registry.code_version(name) for name in entries})
    code.update({f"mismatch {name}": _mismatch_code(name) for name in mismatches})
    return code


def _tunings(spec: SweepSpec, entries: dict, base: Settings, code: str) -> dict:
    """The loops tuned here (PI and computed torque, `TUNED_BY`, without gains of their own): what each is tuned on,
    the grid, and the code (`TUNING_ROOT`)."""
    out = {}
    for c in spec.controllers:
        e = entries[c]
        if e.builtin and TUNED_BY in e.code and not spec.options.get(c):
            reads = None if e.reads is None else (*EVERY_CELL_READS, *e.reads)
            key = _key({"settings": select(base.to_dict(), reads), "tuning": spec.tuning, "code": code})
            out[c] = Tuning(e.factory.args[0], base.to_dict(), spec.tuning, key)
    return out


class _Trainings:
    """The trainings the cells copy, each made once: its settings (`training_settings`) and keys — ``"whole"``, what
    `wmr_sim.studies.sweep_cell.pretrain` trains again when it changes; ``"vnc"``, what its VNC's weights depend on
    (not the PNC's LM fit that follows the drive), the key a velocity cell that copies the VNC carries."""

    def __init__(self, spec: SweepSpec, code: str) -> None:
        self.spec, self.code = spec, code
        self.settings: dict[tuple[str, int], dict] = {}
        self.keys: dict[tuple[str, int, str], str] = {}

    def key(self, name: str, seed: int, part: str) -> str:
        if (name, seed, part) not in self.keys:
            if (name, seed) not in self.settings:
                self.settings[name, seed] = training_settings(self.spec, name, seed).to_dict()
            st = select(self.settings[name, seed], TRAINING_READS)
            skip = {"checkpoint_every"} | ({"inverse_cycles"} if part == "vnc" else set())  # when it saves; the PNC's
            st["train"] = {k: v for k, v in st["train"].items() if k not in skip}
            if part == "vnc":
                st.pop("inverse")
            self.keys[name, seed, part] = _key({"settings": st, "code": self.code, "part": part})
        return self.keys[name, seed, part]

    def training(self, name: str, seed: int) -> Training:
        key = self.key(name, seed, "whole")
        return Training(name, seed, self.settings[name, seed], trained_dir(name, seed), key)


def _controller_work(entries: dict, code: dict, tunings: dict, name: str, options: dict) -> dict:
    """What a controller adds to the keys of its cells with `options` (the cell's ``[controllers.<name>]``): its
    code, its identity and options (an entry point's, or a built-in's given options), the key of its tuning (used
    where it is given no options)."""
    work = {"controller_code": code[f"controller {name}"]}
    if not entries[name].builtin or options:
        work["controller_identity"] = _identity(name, options)
    if name in tunings and not options:
        work["tuned_on"] = tunings[name].key
    return work


def _row_label(point: tuple) -> tuple[str, Any]:
    """A point's axis label ("a+b" for a product) and value (the value, a JSON list for a product, "" for none)."""
    axis = "+".join(a.name for a, _ in point) or "base"
    return axis, point[0][1] if len(point) == 1 else (json.dumps([v for _, v in point]) if point else "")


def _cells(spec: SweepSpec, entries: dict, tested: dict, built: list, code: dict, tunings: dict, on_progress=None):
    """Every cell, each with the key of its work, and the trainings they copy ((training, seed) → `Training`)."""
    own: dict[tuple[str, str], dict] = {}  # (controller, its options as JSON) → what it adds to a key

    def controller_work(name: str, settings: Settings) -> dict:
        options = registry.options_of(settings, name)
        k = (name, json.dumps(options, sort_keys=True, default=str))
        if k not in own:
            own[k] = _controller_work(entries, code, tunings, name, options)
        return own[k]

    def posture_work(settings: Settings) -> dict:
        options = registry.options_of(settings, spec.posture)
        work = {"posture": spec.posture, "posture_code": code[f"controller {spec.posture}"]}
        if not entries[spec.posture].builtin or options:
            work["posture_identity"] = _identity(spec.posture, options)
        return work

    reads = {(c, e): _cell_reads(entries, spec.posture, c, e) for c in spec.controllers for e in spec.experiments}
    trainings, needed = _Trainings(spec, code["training"]), {}
    out: list[Cell] = []
    total = count_cells(spec) if on_progress is not None else 0
    for point, first in built:
        axis, value = _row_label(point)
        named = tuple((a.name, v) for a, v in point)
        for seed in spec.seeds:
            settings = first if seed == spec.seeds[0] else build(overrides(spec, seed, point))
            st = settings.to_dict()
            for ctrl in spec.controllers:
                e, inert = entries[ctrl], inert_settings(tested.get(ctrl), settings, ctrl)
                for exp in spec.experiments:
                    kind = "velocity" if exp in VELOCITY_EXPERIMENTS else "drive"
                    fit_pnc = kind == "drive" and spec.posture == "pnc"
                    work = {
                        "controller": ctrl,
                        "experiment": exp,
                        "settings": acting(inert, select(st, reads[ctrl, exp])),
                        "code": code[f"{kind} experiments"],
                        **controller_work(ctrl, settings),
                    }
                    needs = fit_pnc or e.training is not None
                    if needs:  # the VNC's weights (if it copies them), the PNC's
                        work["training"] = trainings.key(training_of(e), seed, "whole" if fit_pnc else "vnc")
                        needed[training_of(e), seed] = True
                    if kind == "drive":
                        work.update(posture_work(settings))
                    out.append(
                        Cell(
                            axis,
                            value,
                            named,
                            ctrl,
                            exp,
                            seed,
                            st,
                            _key(work),
                            kind,
                            trained_dir(training_of(e), seed),
                            (training_of(e), seed) if needs else None,
                            fit_pnc,
                        )
                    )
            if on_progress is not None:
                on_progress(len(out), total)
    return out, {k: trainings.training(*k) for k in needed}


def plan(spec: SweepSpec, on_progress=None) -> Plan:
    """What `spec` runs, resolved and checked once (see the module docstring); `on_progress(done, total)` is called
    as cells are made (~5 000 a second)."""
    _FILES.clear()  # a robot file or a mismatch of yours edited since the last plan
    entries = _resolve(spec)
    tested = {c: how for c in spec.controllers if (how := tested_as(entries[c])) is not None}
    base = _check_base(spec, entries, tested)
    _check_size(spec)
    built = _build_points(spec, tested)
    _check_axes_act(spec, entries, tested, built)
    code = _code(entries, dict.fromkeys(n for st in (base, *(b for _, b in built)) for n in st.plant.mismatches))
    tunings = _tunings(spec, entries, base, code["tuning"])
    cells, trainings = _cells(spec, entries, tested, built, code, tunings, on_progress)
    settings = flat_settings(base.to_dict())  # with the controllers' and mismatches' options
    settings.update({"sweep.train_cycles": spec.train_cycles, "sweep.tuning": spec.tuning})
    # an entry point of yours (not one `registry.register`ed in this process, which a worker would not know)
    isolate = any(e.source not in ("builtin", "register") for e in entries.values())
    return Plan(spec, entries, cells, trainings, tunings, tested, code, settings, isolate)


def parse(text: str, where: str = "<text>", on_progress=None) -> Plan:
    """The plan of a sweep file's text (`wmr_sim.studies.sweep_spec.parse_sweep`, then `plan`)."""
    return plan(parse_sweep(text, where), on_progress)
