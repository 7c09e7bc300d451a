"""One registry of controllers: every velocity loop and posture controller, built-in or yours, by name.

A name is one of

- a built-in (``wmr_sim.registry.names()``): the VNC and every adaptive-critic design and variant (``dhp``,
  ``dhp_frozen``, ``hdp`` … ``idhp_plus``, ``dhp_plus`` …), ``pi``, ``computed_torque``, ``lqr``, ``mpc``,
  ``mpc_preview``, ``sac``, ``ppo``; the posture controllers ``pnc``, ``fuzzy``, ``pure_pursuit``,
  ``kanayama``, ``posture_mpc``;
- a name registered in this process with `register` (a script of yours, before it calls the API);
- a name a distribution declares in the entry-point group ``wmr_sim.controllers``
  (``[project.entry-points."wmr_sim.controllers"] smc = "my_pkg.loops:make_smc"``);
- an entry point written out: ``package.module:factory`` (the module importable, or in the current
  directory), or ``path/to/file.py:factory``.

The last two resolve in any process — spawned sweep workers, Ray workers, ``--resume`` — because the name
is all a task carries. A factory is called with one `ControllerContext` (the resolved settings: Δ, the
torque limit, the cell's perturbed ``[model]`` parameters, the seed; the options of its ``[controllers.<name>]``
table; for posture controllers the reference path and its arc-line smoothing) and returns the controller
(`wmr_sim.controllers.protocols`). A class whose constructor takes the context is a factory too.

Unknown names are refused (`ConfigError`, exit 2) with the list of known ones, never replaced by another.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import importlib.util
import os
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from wmr_sim.settings import ConfigError, Settings

ENTRY_POINT_GROUP = "wmr_sim.controllers"
KINDS = ("velocity", "posture")


@dataclass(frozen=True)
class ControllerContext:
    """What a controller's factory receives (read it, do not keep it: it is rebuilt for every episode).

    ``settings`` are the run's (or the sweep cell's) resolved settings; the properties below name what a
    controller usually needs. ``options`` is the controller's ``[controllers.<name>]`` table (an empty
    mapping without one). Built-ins also read ``trained`` (a training run directory, or a trained VNC to
    copy), ``inverse`` (the PNC's inverse model) and ``gains`` (tuned PI gains by loop name).
    Posture controllers get ``path`` (the reference waypoints, (N, 2)) and ``smoothed`` (its arc-line
    smoothing, (M, 2)); both are None for a velocity loop.
    """

    settings: Settings = field(default_factory=Settings)
    name: str = ""
    options: Mapping[str, Any] = field(default_factory=dict)
    trained: Any = None
    inverse: Any = None
    gains: Mapping[str, Any] | None = None
    path: Any = None
    smoothed: Any = None

    @property
    def seed(self) -> int:
        """The run's seed (``train.seed``): seed your own random streams with it."""
        return self.settings.train.seed

    @property
    def dt(self) -> float:
        """The sampling period Δ [s]."""
        return self.settings.plant.dt

    @property
    def torque_limit(self) -> float:
        """The motors' limit [N m]: the plant clips each wheel torque to ± this."""
        return self.settings.plant.torque_limit

    @property
    def model_params(self):
        """The controllers' a-priori model parameters (`wmr_sim.params.WMRParams`: Table 1 scaled by ``[model]``;
        a sweep's model axes perturb these, while the plant keeps the truth)."""
        return self.settings.model.params()

    def nominal_model(self):
        """The nominal Lagrange model (eq. (7), `wmr_sim.controllers.nominal.NominalModel`) on `model_params`."""
        from wmr_sim.controllers.nominal import NominalModel

        s = self.settings
        return NominalModel(params=self.model_params, dt=s.plant.dt, b_convention=s.vnc.model_b)

    def with_(self, **changes) -> ControllerContext:
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class Entry:
    """A registered controller: its factory and what it needs before it can be made."""

    name: str
    kind: str | None
    """"velocity", "posture", or None (an entry point that did not say: found out from what it makes)."""
    factory: Callable[[ControllerContext], Any]
    summary: str = ""
    training: str | None = None
    """The supervised-drive training it copies its weights from ("dhp", a design, "dhp_<variant>"); None: none."""
    source: str = "builtin"
    """"builtin", "register", or the entry point ("pkg.mod:factory", "file.py:factory", "dist: pkg.mod:f")."""
    reads: tuple[str, ...] | None = None
    """The settings its factory and the controller read ("section" or "section.key"; the plant, the constraints and
    the seed are every cell's anyway): a sweep cell's key hashes only these. None: every section (but ``compare``)."""
    code: tuple[str, ...] = ()
    """A built-in's code (`wmr_sim.io.provenance` targets): a sweep cell's key carries its hash."""

    @property
    def builtin(self) -> bool:
        return self.source == "builtin"

    @property
    def version(self) -> str | None:
        """The factory's (or its module's) declared ``version`` / ``__version__``, if any."""
        v = getattr(self.factory, "version", None)
        if v is None:
            mod = sys.modules.get(getattr(self.factory, "__module__", "") or "")
            v = getattr(mod, "version", None) or getattr(mod, "__version__", None)
        return None if v is None else str(v)


_REGISTRY: dict[str, Entry] = {}
_RESOLVED: dict[str, Entry] = {}


def register(
    name: str,
    factory: Callable[[ControllerContext], Any],
    *,
    kind: str | None = None,
    summary: str = "",
    replace: bool = False,
    reads: tuple[str, ...] | None = None,
) -> Entry:
    """Add `factory` under `name` in this process (a built-in's name is refused unless `replace`).

    `reads`: the settings it reads ("section" or "section.key", e.g. ``("model", "vnc.model_b")``), if you want a
    sweep to reuse its cells when other settings change (default: any setting but ``[compare]`` reruns them).
    Spawned workers do not see it: for sweeps and ``--resume`` use an entry point (``pkg.mod:factory``)."""
    if not isinstance(name, str) or not name or ":" in name or "/" in name:
        raise ConfigError(f"controller name must be a non-empty string without ':' or '/', got {name!r}")
    if kind is not None and kind not in KINDS:
        raise ConfigError(f"controller kind must be one of {list(KINDS)}, got {kind!r}")
    if name in _REGISTRY and not replace:
        raise ConfigError(f"controller {name!r} is already registered ({_REGISTRY[name].source}); pass replace=True")
    if reads is not None:
        reads = _check_reads(reads, f"register({name!r}) reads")
    e = Entry(
        name, kind, factory, summary or (factory.__doc__ or "").strip().split("\n")[0], source="register", reads=reads
    )
    _REGISTRY[name] = e
    _RESOLVED.pop(name, None)
    return e


def _check_reads(reads, where: str) -> tuple[str, ...]:
    from wmr_sim.settings import CONTROLLERS, SECTIONS

    if isinstance(reads, str) or not all(isinstance(r, str) for r in reads):
        raise ConfigError(f"{where} must be a tuple of setting names ('section' or 'section.key'), got {reads!r}")
    for r in reads:
        section, _, key = r.partition(".")
        cls = SECTIONS.get(section)
        if section == CONTROLLERS or cls is None or (key and key not in {f.name for f in dataclasses.fields(cls)}):
            raise ConfigError(f"{where}: {r!r} is not a setting (sections: {sorted(SECTIONS)})")
    return tuple(reads)


def _builtin(
    name: str,
    kind: str,
    summary: str,
    training: str | None = None,
    *,
    reads: tuple[str, ...] = (),
    code: tuple[str, ...] = (),
):
    def deco(fn):
        _REGISTRY[name] = Entry(name, kind, fn, summary, training, reads=reads, code=code)
        return fn

    return deco


def names(kind: str | None = None) -> list[str]:
    """The registered names (built-ins and `register`ed), of one kind or all."""
    return [n for n, e in _REGISTRY.items() if kind is None or e.kind == kind]


def _distribution_entry_points() -> dict:
    from importlib.metadata import entry_points

    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def _import_module(modname: str):
    """Import `modname`; when it is not found, look in the current directory too — appended to the path, so a
    folder of yours named ``controllers`` or ``wmr_sim`` never shadows the project's packages."""
    try:
        return importlib.import_module(modname)
    except ModuleNotFoundError as exc:
        top = modname.split(".")[0]
        cwd = os.getcwd()
        if exc.name != top and not (exc.name or "").startswith(top + "."):
            raise
        if cwd in sys.path or "" in sys.path:
            raise
        sys.path.append(cwd)
        return importlib.import_module(modname)


def _load_file(file: str):
    p = Path(file).expanduser().resolve()
    if not p.is_file():
        raise ConfigError(f"controller entry point {file!r}: no such file")
    modname = f"wmr_user_{p.stem}_{hashlib.sha1(str(p).encode()).hexdigest()[:8]}"
    if modname in sys.modules:
        return sys.modules[modname]
    spec = importlib.util.spec_from_file_location(modname, p)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[modname] = mod
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        del sys.modules[modname]
        raise
    return mod


def load_object(spec: str):
    """``pkg.mod:attr`` or ``file.py:attr`` (``attr`` may be dotted) → the object."""
    mod_part, _, attr = spec.rpartition(":")
    if not mod_part or not attr:
        raise ConfigError(f"controller entry point must be 'package.module:factory' or 'file.py:factory', got {spec!r}")
    try:
        mod = _load_file(mod_part) if mod_part.endswith(".py") else _import_module(mod_part)
    except ConfigError:
        raise
    except ModuleNotFoundError as exc:
        raise ConfigError(f"controller entry point {spec!r}: cannot import {mod_part!r} ({exc})") from None
    except SystemExit as exc:  # a clear refusal, not the command's silent exit with the module's status
        raise ConfigError(
            f"controller entry point {spec!r}: importing its module called sys.exit({exc.code!r}); a controller's "
            "module must not exit"
        ) from None
    except Exception as exc:
        raise ConfigError(
            f"controller entry point {spec!r}: importing {mod_part!r} failed: {type(exc).__name__}: {exc}"
        ) from None
    obj = mod
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ConfigError(f"controller entry point {spec!r}: {mod_part!r} has no {attr!r}") from None
    if not callable(obj):
        raise ConfigError(f"controller entry point {spec!r} is not callable (a factory taking a ControllerContext)")
    return obj


def _unknown(name: str, kind: str | None) -> ConfigError:
    known = names(kind)
    dist = sorted(_distribution_entry_points())
    more = f"; from installed distributions: {', '.join(dist)}" if dist else ""
    what = {"velocity": "velocity loop", "posture": "posture controller"}.get(kind or "", "controller")
    return ConfigError(
        f"unknown {what} {name!r}; known: {', '.join(known)}{more}; or an entry point 'package.module:factory' "
        "or 'file.py:factory'"
    )


def entry(name: str, kind: str | None = None) -> Entry:
    """The registry entry of `name` (built-in, registered, a distribution's entry point, or ``mod:factory``).
    Refuses an unknown name, and a known one of the other `kind`, with `ConfigError`."""
    if not isinstance(name, str) or not name:
        raise ConfigError(f"controller name must be a non-empty string, got {name!r}")
    e = _REGISTRY.get(name) or _RESOLVED.get(name)
    if e is None:
        eps = _distribution_entry_points() if ":" not in name else {}
        if name in eps:
            ep = eps[name]
            try:
                obj = ep.load()
            except (Exception, SystemExit) as exc:
                raise ConfigError(
                    f"controller {name!r} (entry point {ep.value}): {type(exc).__name__}: {exc}"
                ) from None
            dist = getattr(getattr(ep, "dist", None), "name", "?")
            e = Entry(name, getattr(obj, "kind", None), obj, _doc(obj), source=f"{dist}: {ep.value}")
        elif ":" in name:
            obj = load_object(name)
            e = Entry(name, getattr(obj, "kind", None), obj, _doc(obj), source=name)
        else:
            raise _unknown(name, kind)
        if e.kind is not None and e.kind not in KINDS:
            raise ConfigError(f"controller {name!r} declares kind = {e.kind!r}; allowed: {list(KINDS)}")
        _RESOLVED[name] = e
    if kind is not None and e.kind is not None and e.kind != kind:
        raise ConfigError(
            f"{name!r} is a {e.kind} {'loop' if e.kind == 'velocity' else 'controller'}, not a "
            f"{'velocity loop' if kind == 'velocity' else 'posture controller'}"
        )
    return e


def _doc(obj) -> str:
    return (getattr(obj, "__doc__", None) or "").strip().split("\n")[0]


class ControllerError(TypeError):
    """What a factory returned is not a controller of the kind asked for."""


REQUIRED = {"velocity": ("reset", "act"), "posture": ("reset", "command")}


def kind_of(obj) -> str | None:
    """ "velocity" for an object with ``act``, "posture" for one with ``command``, else None."""
    if callable(getattr(obj, "act", None)):
        return "velocity"
    if callable(getattr(obj, "command", None)):
        return "posture"
    return None


def make(name: str, ctx: ControllerContext | None = None, *, kind: str | None = None):
    """A new controller `name` for one episode. `ctx` (default: the paper's settings) gets the name and, unless
    it has them, the options of ``ctx.settings.controllers[name]``."""
    e = entry(name, kind)
    ctx = ctx if ctx is not None else ControllerContext()
    opts = ctx.options or options_of(ctx.settings, name)
    obj = e.factory(ctx.with_(name=name, options=dict(opts)))
    want = kind or e.kind
    if want is not None:
        missing = [m for m in REQUIRED[want] if not callable(getattr(obj, m, None))]
        if missing:
            raise ControllerError(
                f"{name!r} made a {type(obj).__name__} without {', '.join(missing)}(): not a "
                f"{'velocity loop' if want == 'velocity' else 'posture controller'} "
                "(wmr_sim.controllers.protocols)"
            )
    elif kind_of(obj) is None:
        raise ControllerError(f"{name!r} made a {type(obj).__name__}, which has neither act() nor command()")
    return obj


def identity(name: str, options: Mapping | None = None) -> dict:
    """What defines a controller's results beside the settings: its name, source, options and declared version
    (a sweep's cell key includes it: a retuned controller reruns, an unchanged one is reused)."""
    e = entry(name)
    return {"name": name, "source": e.source, "options": dict(options or {}), "version": e.version}


def code_version(name: str) -> str:
    """A hash of the code a controller runs (`wmr_sim.io.provenance`): a built-in's modules, an outside controller's
    module file (a package of several files: declare a ``version`` too)."""
    from wmr_sim.io import provenance

    e = entry(name)
    if e.builtin:
        return provenance.code_hash(e.code)
    mod = sys.modules.get(getattr(e.factory, "__module__", "") or "")
    f = getattr(mod, "__file__", None)
    return provenance.file_hash(f) if f and Path(f).is_file() else "unknown"


def canonical(name: str) -> str:
    """The name that identifies a controller: a file entry point with its path resolved (``ctl/a.py:make``,
    ``./ctl/a.py:make``, ``ctl//a.py:make`` and the absolute path are one controller: one module, one row); any other
    name as it is."""
    mod, sep, attr = name.rpartition(":")
    if not sep or not mod.endswith(".py"):
        return name
    return f"{Path(mod).expanduser().resolve()}:{attr}"


def check_names(values, where: str, kind: str | None = None) -> list[str]:
    """Each name of a user's list resolved (refused with `ConfigError` naming `where`); repeats refused, also a file
    entry point spelt two ways (`canonical`)."""
    seen: dict[str, str] = {}
    for v in values:
        try:
            entry(v, kind)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        first = seen.get(canonical(v))
        if first is not None:
            same = "" if first == v else f" (as {first!r}: the same file)"
            raise ConfigError(f"{where}: {v!r} is given twice{same}")
        seen[canonical(v)] = v
    return list(seen.values())


def options_of(settings: Settings, name: str) -> dict:
    """The ``[controllers.<name>]`` options of `name`: its own table, or the one table whose name spells the same
    file entry point another way (`canonical`); two such tables are refused."""
    table = settings.controllers
    if name in table:
        return dict(table[name])
    key = canonical(name)
    same = [k for k in table if canonical(k) == key]
    if len(same) > 1:
        raise ConfigError(f"[controllers]: {same} name the same controller {key!r}: keep one table")
    return dict(table[same[0]]) if same else {}


def needs_checkpoint(name: str) -> bool:
    """Whether `name` copies a training run's weights (the VNC and the designs; the PNC its inverse model)."""
    e = entry(name)
    return e.training is not None or name == "pnc"


# ------------------------------------------------------------------------------------------ built-ins
def learner_vnc(vnc, training: str):
    """A `VNCConfig` `vnc` as a training's controller learns with: a design's tuned rates (`controllers.adp.TUNED`),
    a variant's options (`controllers.adp.VARIANTS`), DHP's as given."""
    from wmr_sim.controllers.adp import DESIGN_NAMES, VARIANTS, design_config

    if training in DESIGN_NAMES and training not in ("dhp", "dhp_plus"):
        return design_config(vnc, training)
    if training == "dhp_plus":  # the variant over the [vnc] settings' rates (the designs' dhp_plus: PLUS_TUNED's)
        return dataclasses.replace(vnc, **VARIANTS["plus"])
    return vnc


def _no_options(ctx: ControllerContext) -> None:
    if ctx.options:
        raise ConfigError(f"[controllers.{ctx.name}]: {ctx.name} takes no options, got {sorted(ctx.options)}")


def _kwargs(ctx: ControllerContext, allowed: tuple[str, ...]) -> dict:
    bad = sorted(set(ctx.options) - set(allowed))
    if bad:
        raise ConfigError(f"[controllers.{ctx.name}]: unknown option(s) {bad}; allowed: {list(allowed)}")
    return dict(ctx.options)


class _lazy:
    """A built-in's factory that lives above the registry (`wmr_sim.studies.builtins`: it trains, tunes or loads),
    named the way an entry point names yours and imported when first called; picklable, so spawned workers
    resolve it themselves."""

    def __init__(self, name: str, *args):
        self.name, self.args = name, args
        self.__doc__ = f"wmr_sim.studies.builtins:{name}{args}"

    def __call__(self, ctx: ControllerContext):
        return load_object(f"wmr_sim.studies.builtins:{self.name}")(ctx, *self.args)


_LEARNER = {
    "reads": ("vnc", "model"),
    "code": (
        "wmr_sim.controllers.adp",
        "wmr_sim.studies.builtins:trained",
        "wmr_sim.registry:learner_vnc",
        "wmr_sim.studies.experiments:load_trained",
        "wmr_sim.studies.experiments:clone_vnc",
        "wmr_sim.studies.experiments:make_vnc",
    ),
}
"""What the VNC and every design read (beside the training they copy, which a sweep cell's key carries too)."""

_builtin("dhp", "velocity", "the paper's DHP VNC of a training run, learning on", "dhp", **_LEARNER)(
    _lazy("trained", "dhp", True)
)
_builtin("dhp_frozen", "velocity", "the trained DHP VNC, weights frozen", "dhp", **_LEARNER)(
    _lazy("trained", "dhp", False)
)


def _register_learners() -> None:
    from wmr_sim.controllers.adp import PLUS_DESIGNS, TUNED, VARIANTS

    for d in (*TUNED, *PLUS_DESIGNS):
        if d in ("dhp", "dhp_plus"):  # DHP's own and DHP with the options (a variant, below)
            continue
        summary = f"the {d.upper()} design at its tuned rates, trained as DHP, learning on"
        _builtin(d, "velocity", summary, d, **_LEARNER)(_lazy("trained", d, True))
    for v in VARIANTS:
        _builtin(f"dhp_{v}", "velocity", f"DHP with the VNC's option set {v!r}, learning on", f"dhp_{v}", **_LEARNER)(
            _lazy("trained", f"dhp_{v}", True)
        )


_register_learners()


_CLASSIC = {
    "reads": ("model",),
    "code": (
        "wmr_sim.studies.builtins:classic",
        "wmr_sim.studies.classic:classic_loop",
        "wmr_sim.studies.classic:_classic_class",
        "wmr_sim.controllers.baselines",
    ),
}
_builtin("pi", "velocity", "PI through the nominal B⁻¹, gains tuned on eq. (27)", **_CLASSIC)(_lazy("classic", "pi"))
_builtin("computed_torque", "velocity", "computed torque on the nominal model, gains tuned on eq. (27)", **_CLASSIC)(
    _lazy("classic", "computed_torque")
)


_MODEL_BASED = {
    "reads": ("model", "vnc.model_b"),
    "code": (
        "wmr_sim.studies.builtins:model_based",
        "wmr_sim.studies.classic:model_based_loop",
        "wmr_sim.controllers.model_based",
    ),
}
_builtin("lqr", "velocity", "LQR on the nominal model (eq. (9)-(11) linearised)", **_MODEL_BASED)(
    _lazy("model_based", "lqr")
)
_builtin("mpc", "velocity", "constrained MPC (OSQP) on the nominal model", **_MODEL_BASED)(_lazy("model_based", "mpc"))
_builtin("mpc_preview", "velocity", "constrained MPC that knows the coming commands", **_MODEL_BASED)(
    _lazy("model_based", "mpc", True)
)


def _rl(ctx: ControllerContext, algo: str):
    """A trained SAC or PPO actor (`wmr_sim.envs.rl_baseline.save_actor`'s file: ``actor``) as a velocity loop; its
    setup
    (``setup``: "tuned", the default, or "defaults") gives the network's size, the file its action scale and
    observation."""
    opts = _kwargs(ctx, ("actor", "setup"))
    if "actor" not in opts:
        raise ConfigError(
            f"{algo} is trained by `wmr compare` (compare.{algo}_steps); to run a trained one give its actor: "
            f'[controllers.{ctx.name}] actor = "RUN_DIR/{algo}/actor_seed0.npz"'
        )
    import numpy as np

    from wmr_sim.envs import rl_baseline as rl

    setups = rl.ALGOS[algo][1]
    name = opts.get("setup", "tuned")
    if name not in setups:
        raise ConfigError(f"[controllers.{ctx.name}] setup must be one of {list(setups)}, got {name!r}")
    actor = Path(opts["actor"])
    if not actor.is_file():
        raise ConfigError(f"[controllers.{ctx.name}] actor: no such file {str(actor)!r}")
    with np.load(actor, allow_pickle=False) as npz:
        observe_error = bool(npz["observe_error"])
        scale = float(npz["action_scale"])
    setup = dataclasses.replace(setups[name], observe_error=observe_error, action_scale=scale)
    model = rl.make_model(algo, setup.env(ctx.settings.plant), seed=ctx.seed, **setup.kwargs())
    rl.load_actor(model, actor)
    return rl.RLVelocityLoop(model, setup=setup)


_RL = {
    "code": (
        "wmr_sim.registry:_rl",
        "wmr_sim.envs.gym_env",
        *(
            f"wmr_sim.envs.rl_baseline:{d}"
            for d in (
                "EnvSetup",
                "SACSetup",
                "PPOSetup",
                "DEFAULTS",
                "TUNED",
                "PPO_DEFAULTS",
                "PPO_TUNED",
                "make_model",
                "load_actor",
                "_policy_module",
                "RLVelocityLoop",
            )
        ),
    )
}
"""A trained actor's code (its file's content is part of its options' hash in a sweep cell's key)."""
_builtin("sac", "velocity", "stable-baselines3 SAC on WMR-Velocity-v0 (trained by wmr compare)", **_RL)(
    lambda ctx: _rl(ctx, "sac")
)
_builtin("ppo", "velocity", "stable-baselines3 PPO on WMR-Velocity-v0 (trained by wmr compare)", **_RL)(
    lambda ctx: _rl(ctx, "ppo")
)


_builtin(
    "pnc",
    "posture",
    "the paper's posture neuro-controller (the training run's inverse model, frozen)",
    reads=("inverse",),
    code=("wmr_sim.studies.builtins:pnc", "wmr_sim.controllers.pnc", "wmr_sim.studies.experiments:load_inverse_model"),
)(_lazy("pnc"))


@_builtin(
    "fuzzy",
    "posture",
    "the fuzzy posture controller of the paper's comparison",
    code=("wmr_sim.registry:_fuzzy", "wmr_sim.controllers.fuzzy"),
)
def _fuzzy(ctx: ControllerContext):
    from wmr_sim.controllers.fuzzy import FuzzyPostureController

    _no_options(ctx)
    return FuzzyPostureController(dt=ctx.dt)


@_builtin(
    "pure_pursuit",
    "posture",
    "pure pursuit of the planner's target point",
    code=("wmr_sim.registry:_pure_pursuit", "wmr_sim.controllers.baselines"),
)
def _pure_pursuit(ctx: ControllerContext):
    from wmr_sim.controllers.baselines import PurePursuit

    return PurePursuit(**_kwargs(ctx, ("v_ref", "lookahead", "w_max")))


@_builtin(
    "kanayama",
    "posture",
    "Kanayama's tracking law about the planned pose",
    code=("wmr_sim.registry:_kanayama", "wmr_sim.controllers.baselines"),
)
def _kanayama(ctx: ControllerContext):
    from wmr_sim.controllers.baselines import Kanayama

    return Kanayama(dt=ctx.dt, **_kwargs(ctx, ("kx", "ky", "kth", "v_max", "w_max")))


@_builtin(
    "posture_mpc",
    "posture",
    "kinematic posture MPC over the planned poses",
    code=("wmr_sim.registry:_posture_mpc", "wmr_sim.controllers.posture_mpc"),
)
def _posture_mpc(ctx: ControllerContext):
    from wmr_sim.controllers.posture_mpc import PostureMPC

    _no_options(ctx)
    return PostureMPC(dt=ctx.dt, phi_max=ctx.settings.planner.phi_max)
