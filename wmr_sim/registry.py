"""One registry of controllers: every velocity loop and posture controller, built-in or yours, by name.

A name is one of

- a built-in (``wmr_sim.registry.names()``, listed once in `wmr_sim.catalogue`): the VNC and every adaptive-critic
  design and variant (``dhp``, ``dhp_frozen``, ``hdp`` … ``idhp_plus``, ``dhp_plus`` …), ``pi``, ``computed_torque``,
  ``lqr``, ``mpc``, ``mpc_preview``, ``sac``, ``ppo``; the posture controllers ``pnc``, ``fuzzy``, ``pure_pursuit``,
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
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

from wmr_sim import catalogue
from wmr_sim.controllers import POSTURES
from wmr_sim.controllers.nominal import NominalModel
from wmr_sim.io import provenance
from wmr_sim.params import RobotParams
from wmr_sim.plant.protocol import HOOKS
from wmr_sim.settings import CONTROLLERS, MISMATCHES, SECTIONS, ConfigError, Settings

ENTRY_POINT_GROUP = "wmr_sim.controllers"
MISMATCH_GROUP = "wmr_sim.mismatches"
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
    def model_params(self) -> RobotParams:
        """The controllers' a-priori model parameters (`wmr_sim.params.WMRParams`: Table 1 scaled by ``[model]``;
        a sweep's model axes perturb these, while the plant keeps the truth)."""
        return self.settings.model_params()

    def nominal_model(self) -> NominalModel:
        """The nominal Lagrange model (eq. (7), `wmr_sim.controllers.nominal.NominalModel`) on `model_params`."""
        s = self.settings
        return NominalModel(params=self.model_params, dt=s.plant.dt, b_convention=s.vnc.model_b)

    def with_(self, **changes: Any) -> ControllerContext:
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class Entry:
    """A registered controller: its factory and what it needs before it can be made."""

    name: str
    kind: str | None
    """"velocity", "posture", or None (an entry point that did not say: found out from what it makes)."""
    factory: Callable[[Any], Any]
    """Called with a `ControllerContext` (a controller) or a `MismatchContext` (a mismatch)."""
    summary: str = ""
    training: str | None = None
    """The supervised-drive training it copies its weights from ("dhp", a design, "dhp_<variant>"); None: none."""
    source: str = "builtin"
    """"builtin", "register", or the entry point ("pkg.mod:factory", "file.py:factory", "dist: pkg.mod:f")."""
    reads: tuple[str, ...] | None = None
    """The settings its factory and the controller read ("section" or "section.key"; the plant, the constraints and
    the seed are every cell's anyway): a sweep cell's key hashes only these. None: every section (but ``compare``)."""
    code: tuple[str, ...] = ()
    """A built-in's code (`wmr_sim.io.provenance` targets): its factory's target, ``"wmr_sim.catalogue.<mod>:<fn>"``;
    a sweep cell's key carries its hash."""
    needs: tuple[str, ...] = ()
    """The options it cannot be made without (a built-in's `wmr_sim.catalogue.Builtin.needs`: sac's and ppo's
    ``actor``)."""
    options: tuple[str, ...] | None = None
    """The options it takes (a built-in's `wmr_sim.catalogue.Builtin.options`); None: not declared (a controller
    of yours, whose factory checks its own)."""
    all_or_none: bool = False
    """Its `options` are given all together or not at all (`wmr_sim.catalogue.Builtin.all_or_none`)."""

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


def _check_reads(reads: Any, where: str) -> tuple[str, ...]:
    if isinstance(reads, str) or not all(isinstance(r, str) for r in reads):
        raise ConfigError(f"{where} must be a tuple of setting names ('section' or 'section.key'), got {reads!r}")
    for r in reads:
        section, _, key = r.partition(".")
        cls = SECTIONS.get(section)
        if section == CONTROLLERS or cls is None or (key and key not in {f.name for f in dataclasses.fields(cls)}):
            raise ConfigError(f"{where}: {r!r} is not a setting (sections: {sorted(SECTIONS)})")
    return tuple(reads)


class Target:
    """A built-in's factory named by its target (``"wmr_sim.catalogue.<module>:<function>"``, called with the
    context and `args`), imported when first called, as an entry point of yours is; picklable, so spawned workers
    resolve it themselves."""

    def __init__(self, target: str, args: tuple[Any, ...] = ()) -> None:
        self.target, self.args = target, tuple(args)
        self.name = target.rpartition(":")[2]
        self.__doc__ = f"{target}{self.args}"

    def __call__(self, ctx: ControllerContext) -> Any:
        return load_object(self.target)(ctx, *self.args)


def _builtins() -> None:
    """Every row of the catalogue (`wmr_sim.catalogue.BUILTINS`, `MISMATCHES`) as an entry: its code is its
    factory's target."""
    for mm in catalogue.MISMATCHES:
        _MISMATCHES[mm.name] = Entry(mm.name, None, Target(mm.target), mm.models, code=(mm.target,))
    for b in catalogue.BUILTINS:
        factory = Target(b.target, b.args)
        _REGISTRY[b.name] = Entry(
            b.name,
            b.kind,
            factory,
            b.summary,
            b.training,
            reads=b.reads,
            code=(b.target,),
            needs=b.needs,
            options=b.options,
            all_or_none=b.all_or_none,
        )


def names(kind: str | None = None) -> list[str]:
    """The registered names (built-ins and `register`ed), of one kind or all."""
    return [n for n, e in _REGISTRY.items() if kind is None or e.kind == kind]


def _distribution_entry_points(group: str = ENTRY_POINT_GROUP) -> dict[str, Any]:
    from importlib.metadata import entry_points

    return {ep.name: ep for ep in entry_points(group=group)}


def _import_module(modname: str) -> ModuleType:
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


def _load_file(file: str, what: str = "controller") -> ModuleType:
    p = Path(file).expanduser().resolve()
    if not p.is_file():
        raise ConfigError(f"{what} entry point {file!r}: no such file")
    modname = f"wmr_user_{p.stem}_{hashlib.sha1(str(p).encode()).hexdigest()[:8]}"
    if modname in sys.modules:
        return sys.modules[modname]
    spec = importlib.util.spec_from_file_location(modname, p)
    if spec is None or spec.loader is None:
        raise ConfigError(f"{what} entry point {file!r}: not a Python file")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[modname] = mod
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        del sys.modules[modname]
        raise
    return mod


def load_object(spec: str, what: str = "controller") -> Any:
    """``pkg.mod:attr`` or ``file.py:attr`` (``attr`` may be dotted) → the object."""
    mod_part, _, attr = spec.rpartition(":")
    if not mod_part or not attr:
        raise ConfigError(f"{what} entry point must be 'package.module:factory' or 'file.py:factory', got {spec!r}")
    try:
        mod = _load_file(mod_part, what) if mod_part.endswith(".py") else _import_module(mod_part)
    except ConfigError:
        raise
    except ModuleNotFoundError as exc:
        raise ConfigError(f"{what} entry point {spec!r}: cannot import {mod_part!r} ({exc})") from None
    except SystemExit as exc:  # a clear refusal, not the command's silent exit with the module's status
        raise ConfigError(
            f"{what} entry point {spec!r}: importing its module called sys.exit({exc.code!r}); a {what}'s "
            "module must not exit"
        ) from None
    except Exception as exc:
        raise ConfigError(
            f"{what} entry point {spec!r}: importing {mod_part!r} failed: {type(exc).__name__}: {exc}"
        ) from None
    obj = mod
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ConfigError(f"{what} entry point {spec!r}: {mod_part!r} has no {attr!r}") from None
    if not callable(obj):
        ctx = "ControllerContext" if what == "controller" else "MismatchContext"
        raise ConfigError(f"{what} entry point {spec!r} is not callable (a factory taking a {ctx})")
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
        e = _outside(name, ENTRY_POINT_GROUP, "controller")
        if e is None:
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


def _outside(name: str, group: str, what: str) -> Entry | None:
    """The entry of a name from outside the process's tables: a distribution's entry point of `group`, or a written
    out ``mod:factory`` / ``file.py:factory``; None for any other name. `what` ("controller", "mismatch") names it in
    errors."""
    eps = _distribution_entry_points(group) if ":" not in name else {}
    if name in eps:
        ep = eps[name]
        try:
            obj = ep.load()
        except (Exception, SystemExit) as exc:
            raise ConfigError(f"{what} {name!r} (entry point {ep.value}): {type(exc).__name__}: {exc}") from None
        dist = getattr(getattr(ep, "dist", None), "name", "?")
        return Entry(name, getattr(obj, "kind", None), obj, _doc(obj), source=f"{dist}: {ep.value}")
    if ":" in name:
        obj = load_object(name, what)
        return Entry(name, getattr(obj, "kind", None), obj, _doc(obj), source=name)
    return None


def _doc(obj: object) -> str:
    return (getattr(obj, "__doc__", None) or "").strip().split("\n")[0]


class ControllerError(TypeError):
    """What a factory returned is not a controller of the kind asked for."""


REQUIRED = {"velocity": ("reset", "act"), "posture": ("reset", "command")}


def kind_of(obj: object) -> str | None:
    """ "velocity" for an object with ``act``, "posture" for one with ``command``, else None."""
    if callable(getattr(obj, "act", None)):
        return "velocity"
    if callable(getattr(obj, "command", None)):
        return "posture"
    return None


def make(name: str, ctx: ControllerContext | None = None, *, kind: str | None = None) -> Any:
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


def identity(name: str, options: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """What defines a controller's results beside the settings: its name, source, options and declared version
    (a sweep's cell key includes it: a retuned controller reruns, an unchanged one is reused)."""
    e = entry(name)
    return {"name": name, "source": e.source, "options": dict(options or {}), "version": e.version}


def code_version(name: str) -> str:
    """A hash of the code a controller runs (`wmr_sim.io.provenance`): a built-in's modules, an outside controller's
    module file (a package of several files: declare a ``version`` too)."""
    return _code_version(entry(name))


def _code_version(e: Entry) -> str:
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


def check_names(values: Iterable[str], where: str, kind: str | None = None) -> list[str]:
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


def check_options(settings: Settings, name: str) -> None:
    """Refuse the ``[controllers.<name>]`` options of `settings` that the built-in `name` does not take
    (`ConfigError`, as making it would), before anything is made; a controller of yours checks its own options when
    it is made."""
    e = entry(name)
    if e.options is not None:
        from wmr_sim.catalogue.options import check

        check(name, options_of(settings, name), e.options, e.all_or_none)


def options_of(settings: Settings, name: str) -> dict[str, Any]:
    """The ``[controllers.<name>]`` options of `name`: its own table, or the one table whose name spells the same
    file entry point another way (`canonical`); two such tables are refused."""
    return _own_table(settings.controllers, name, CONTROLLERS)


def _own_table(tables: Mapping[str, Mapping[str, Any]], name: str, where: str) -> dict[str, Any]:
    """`name`'s table of `tables` (``[controllers]``, ``[mismatches]``), matched however a file entry point is spelt."""
    if name in tables:
        return dict(tables[name])
    key = canonical(name)
    same = [k for k in tables if canonical(k) == key]
    if len(same) > 1:
        noun = {CONTROLLERS: "controller", MISMATCHES: "mismatch"}[where]
        raise ConfigError(f"[{where}]: {same} name the same {noun} {key!r}: keep one table")
    return dict(tables[same[0]]) if same else {}


def needs_checkpoint(name: str) -> bool:
    """Whether `name` copies a training run's weights (the VNC and the designs; the PNC its inverse model)."""
    e = entry(name)
    return e.training is not None or name == "pnc"


# ---------------------------------------------------------------------------------------------------------- mismatches
@dataclass(frozen=True)
class MismatchContext:
    """What a mismatch's factory receives (`wmr_sim.plant.mismatches`): its name, its ``[mismatches.<name>]``
    options, and the run's settings (Δ, the seed)."""

    settings: Settings = field(default_factory=Settings)
    name: str = ""
    options: Mapping[str, Any] = field(default_factory=dict)

    @property
    def dt(self) -> float:
        """The sampling period Δ [s] (each ``actuate`` and ``sense`` call is one)."""
        return self.settings.plant.dt

    @property
    def seed(self) -> int:
        """The run's seed (``train.seed``); a mismatch's own random numbers come from ``reset(rng)``."""
        return self.settings.train.seed


_MISMATCHES: dict[str, Entry] = {}
_RESOLVED_MISMATCHES: dict[str, Entry] = {}


def register_mismatch(
    name: str, factory: Callable[[MismatchContext], Any], *, summary: str = "", replace: bool = False
) -> Entry:
    """Add a mismatch `factory` under `name` in this process (a built-in's name is refused unless `replace`).
    Spawned workers do not see it: for sweeps and ``--resume`` use an entry point (``pkg.mod:factory``)."""
    if not isinstance(name, str) or not name or ":" in name or "/" in name:
        raise ConfigError(f"mismatch name must be a non-empty string without ':' or '/', got {name!r}")
    if name in _MISMATCHES and not replace:
        raise ConfigError(f"mismatch {name!r} is already registered ({_MISMATCHES[name].source}); pass replace=True")
    e = Entry(name, None, factory, summary or _doc(factory), source="register")
    _MISMATCHES[name] = e
    _RESOLVED_MISMATCHES.pop(name, None)
    return e


def mismatch_names() -> list[str]:
    """The built-in and registered mismatches."""
    return list(_MISMATCHES)


def mismatch_entry(name: str) -> Entry:
    """The entry of mismatch `name` (built-in, registered, a distribution's ``wmr_sim.mismatches`` entry point,
    ``mod:factory`` or ``file.py:factory``); an unknown name is a `ConfigError` listing the known ones."""
    if not isinstance(name, str) or not name:
        raise ConfigError(f"mismatch name must be a non-empty string, got {name!r}")
    e = _MISMATCHES.get(name) or _RESOLVED_MISMATCHES.get(name) or _outside(name, MISMATCH_GROUP, "mismatch")
    if e is None:
        dist = sorted(_distribution_entry_points(MISMATCH_GROUP))
        more = f"; from installed distributions: {', '.join(dist)}" if dist else ""
        raise ConfigError(
            f"unknown mismatch {name!r}; known: {', '.join(_MISMATCHES)}{more}; or an entry point "
            "'package.module:factory' or 'file.py:factory'"
        )
    _RESOLVED_MISMATCHES[name] = e
    return e


def mismatch_options(settings: Settings, name: str) -> dict[str, Any]:
    """The ``[mismatches.<name>]`` options of `name` (a file entry point matched however it is spelt)."""
    return _own_table(settings.mismatches, name, MISMATCHES)


def make_mismatches(settings: Settings) -> list[tuple[str, Any]]:
    """(name, object) of each mismatch of ``[plant] mismatches``, made by its factory with its options; a factory
    that refuses its options (ValueError) or fails is a `ConfigError` naming it."""
    out = []
    for name in settings.plant.mismatches:
        e = mismatch_entry(name)
        ctx = MismatchContext(settings, name, mismatch_options(settings, name))
        try:
            obj = e.factory(ctx)
        except ConfigError:
            raise
        except Exception as exc:
            why = str(exc) if isinstance(exc, ValueError) else f"{type(exc).__name__}: {exc}"
            raise ConfigError(f"plant.mismatches: {name!r}: {why}") from None
        if not any(callable(getattr(obj, h, None)) for h in HOOKS):
            raise ControllerError(
                f"mismatch {name!r} made a {type(obj).__name__} with none of edit(), reset(), actuate(), sense() "
                "(wmr_sim.plant.mismatches)"
            )
        out.append((name, obj))
    return out


def mismatch_code_version(name: str) -> str:
    """A hash of a mismatch's code: a built-in's module, an outside one's module file (`code_version`'s rule)."""
    return _code_version(mismatch_entry(name))


def check_settings(settings: Settings) -> Settings:
    """`settings` with the controller names they hold resolved (``[drive] posture``: a built-in, registered or an
    entry point; a bad name refused with `ConfigError` naming ``drive.posture``), so a bad name stops before any work.
    Called where settings meet the registry: the command line, the API, the studies that make controllers from them."""
    posture = settings.drive.posture
    if posture not in POSTURES:
        try:
            entry(posture, "posture")
        except ConfigError as exc:
            raise ConfigError(f"drive.posture: {exc}") from None
    make_mismatches(settings)  # each name resolved and its options checked (no MuJoCo: the hooks run in the plant)
    return settings


_builtins()
