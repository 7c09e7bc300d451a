"""What a result was computed with: a hash of the code a piece of work runs.

A sweep cell's key (`wmr_sim.studies.sweep_plan`) and a sweep's training (`wmr_sim.studies.sweep_cell.pretrain`)
carry the version of the code they run, so that ``wmr sweep --resume`` after an edit reruns the cells whose code
changed and reuses the others. The version is read from the source files, never from a number someone must remember
to bump, and never by importing anything (each file is read and parsed once per process). It is the hash of the
whole source of every module of this package (``wmr_sim`` and ``wmr_sim.controllers``) that the work *reaches*
from a few roots (`reach`), a static walk over the syntax trees:

- a root ``"wmr_sim.tasks.rows:velocity_row"`` is one definition (function, class, constant); ``"wmr_sim.tasks.rows"``
  is every definition of the module;
- a definition reaches what its body (decorators, bases, annotations and defaults included) names: a top-level
  name of its module, a name its module imports (at the top or inside the function), a module's attribute
  (``cmd.velocity_test``, ``wmr_sim.tasks.episodes.run``) — each followed through re-exports to where it is
  defined, recursively;
- a module one of whose definitions is reached is hashed whole (a name it only re-exports leads to the module
  that defines it), with its import-time statements (those that are not definitions:
  registrations, environment settings) followed too, and with its parent packages' ``__init__`` (less
  ``wmr_sim/__init__.py``, the lazy public API that names every module);
- when a name cannot be told apart (``from m import *``, a module passed around as a value, an attribute that is
  no definition of its module) the whole module is reached: when unsure, include;
- ``"models"``: the MJCF files the plant loads (every file of models/ but its documentation), and the MuJoCo
  version that simulates them.

What the walk cannot see is what the work looks up by data: a controller made by its registry name
(`wmr_sim.registry.make`) runs the factory its entry names, so the controller's code is a root of its own
(`wmr_sim.registry.Entry.code`); a controller written outside the package is versioned by its module's file
(`wmr_sim.registry.code_version`) and its declared ``version``.
"""

from __future__ import annotations

import ast
import functools
import hashlib
from collections.abc import Iterable
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from wmr_sim.io import resources
from wmr_sim.io.runs import write_json

_PKG = Path(__file__).resolve().parents[1]  # wmr_sim/
_ROOTS = {"wmr_sim.controllers": _PKG / "controllers", "wmr_sim": _PKG}
if not _ROOTS["wmr_sim.controllers"].is_dir():  # the repository: controllers/ beside wmr_sim/ (pyproject package-dir)
    _ROOTS["wmr_sim.controllers"] = _PKG.parent / "controllers"


def module_file(name: str) -> Path | None:
    """The source file of module `name` of this package (None for anything else: numpy, an attribute, ...)."""
    for pkg, root in _ROOTS.items():  # wmr_sim.controllers before wmr_sim
        if name == pkg or name.startswith(pkg + "."):
            rel = name[len(pkg) :].lstrip(".").replace(".", "/")
            for p in ((root / rel).with_suffix(".py") if rel else None, root / rel / "__init__.py"):
                if p is not None and p.is_file():
                    return p
            return None
    return None


@dataclass
class _Module:
    """One module's syntax, indexed for the walk: what each top-level name is defined by, what each imported name
    stands for, and the statements that run at import."""

    defs: dict[str, list[ast.AST]] = field(default_factory=dict)
    binds: dict[str, str] = field(default_factory=dict)
    """A name bound by an import → the dotted name it stands for (``cmd`` → ``wmr_sim.tasks.commands``)."""
    init: list[ast.AST] = field(default_factory=list)
    star: list[str] = field(default_factory=list)
    """Modules imported with ``*``."""


def _bind(node, binds: dict[str, str], star: list[str]) -> None:
    """The names an import statement binds (``import a.b`` binds ``a``; ``from a import b as c`` binds ``c``)."""
    if isinstance(node, ast.Import):
        for a in node.names:
            if a.asname:
                binds[a.asname] = a.name
            else:
                top = a.name.split(".")[0]
                binds[top] = top
    elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
        for a in node.names:
            if a.name == "*":
                star.append(node.module)
            else:
                binds[a.asname or a.name] = f"{node.module}.{a.name}"


def _targets(node) -> list[str]:
    """The top-level names an assignment defines."""
    if isinstance(node, ast.Assign):
        return [n.id for t in node.targets for n in ast.walk(t) if isinstance(n, ast.Name)]
    if isinstance(node, ast.AnnAssign | ast.AugAssign) and isinstance(node.target, ast.Name):
        return [node.target.id]
    return []


def _index(stmts: list, mod: _Module) -> None:
    for node in stmts:
        if isinstance(node, ast.Import | ast.ImportFrom):
            _bind(node, mod.binds, mod.star)
        elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            mod.defs.setdefault(node.name, []).append(node)
            mod.init.extend(node.decorator_list)  # a decorator runs at import (a registration)
        elif _targets(node):
            for name in _targets(node):
                mod.defs.setdefault(name, []).append(node)
        elif isinstance(node, ast.If | ast.Try | ast.With | ast.For | ast.While):
            mod.init.append(node)  # its test runs at import; what its blocks define is indexed too
            for block in ("body", "orelse", "finalbody"):
                _index(getattr(node, block, []), mod)
            for h in getattr(node, "handlers", []):
                _index(h.body, mod)
        elif not (isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)):  # not a docstring
            mod.init.append(node)


@functools.cache
def _module(name: str) -> _Module:
    mod = _Module()
    _index(ast.parse(module_file(name).read_text(encoding="utf-8")).body, mod)
    return mod


def _ours(dotted: str) -> tuple[str, str | None] | None:
    """(module, attribute or None) of a dotted name: its longest prefix that is a module of ours (None: none is,
    or only ``wmr_sim`` itself, the lazy public API)."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        mod = ".".join(parts[:i])
        if module_file(mod) is not None:
            return None if mod == "wmr_sim" else (mod, parts[i] if i < len(parts) else None)
    return None


def _chain(node) -> str | None:
    """``a.b.c`` of an attribute chain on a name (None for one on anything else: a call, a subscript)."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    return ".".join([node.id, *reversed(parts)]) if isinstance(node, ast.Name) else None


def _uses(module: str, node) -> set[tuple[str, str | None]]:
    """What one definition or statement of `module` names: (module, attribute) pairs, attribute None for a whole
    module."""
    mod = _module(module)
    local: dict[str, str] = {}
    star = list(mod.star)
    for sub in ast.walk(node):  # function-local imports
        _bind(sub, local, star)
    out: set[tuple[str, str | None]] = {(m, None) for m in star if module_file(m) is not None}

    def resolve(dotted: str) -> None:
        head, _, rest = dotted.partition(".")
        if head in local or head in mod.binds:
            full = (local.get(head) or mod.binds[head]) + ("." + rest if rest else "")
            hit = _ours(full)
            if hit is not None:
                out.add(hit)
        elif head in mod.defs:
            out.add((module, head))

    todo = [node]
    while todo:
        n = todo.pop()
        dotted = _chain(n) if isinstance(n, ast.Attribute | ast.Name) else None
        if dotted is not None:
            resolve(dotted)
            continue
        todo.extend(ast.iter_child_nodes(n))
    return out


def _parents(module: str) -> list[str]:
    parts = module.split(".")
    return [p for p in (".".join(parts[:i]) for i in range(2, len(parts))) if module_file(p) is not None]


def _start(target: str) -> tuple[str, str | None]:
    module, _, attr = target.partition(":")
    if module_file(module) is None:
        raise ValueError(f"{module!r} is not a module of wmr_sim")
    if attr and attr.split(".")[0] not in _module(module).defs and attr.split(".")[0] not in _module(module).binds:
        raise ValueError(f"{target}: no such definition")
    return module, (attr.split(".")[0] or None)


@functools.cache
def reach(targets: tuple[str, ...]) -> tuple[str, ...]:
    """The modules of this package the roots `targets` (``"module:attr"`` or ``"module"``) reach, sorted (see the
    module docstring)."""
    todo = [_start(t) for t in targets]
    seen: set[tuple[str, str | None]] = set()
    modules: set[str] = set()
    while todo:
        module, attr = todo.pop()
        if (module, attr) in seen:
            continue
        seen.add((module, attr))
        mod = _module(module)
        if attr is not None and attr not in mod.defs:
            if attr in mod.binds:  # a re-export: where it is defined
                hit = _ours(mod.binds[attr])
                todo += [hit] if hit is not None else []
            else:  # a submodule (`from wmr_sim.tasks import commands`), or a name made at run time: the whole module
                sub = f"{module}.{attr}"
                todo.append((sub, None) if module_file(sub) is not None else (module, None))
            continue
        if module not in modules:  # its import-time statements, its packages
            modules.add(module)
            todo += [u for node in mod.init for u in _uses(module, node)]
            todo += [(p, None) for p in _parents(module)]
        names = list(mod.defs) if attr is None else [attr]
        todo += [u for name in names for node in mod.defs[name] for u in _uses(module, node)]
    return tuple(sorted(modules))


_DOCS = (".md", ".txt", ".rst")
"""Files of models/ that document the model and that the plant never loads: an edit of them changes no result."""


@functools.cache
def _models_hash() -> str:
    h = hashlib.sha1()
    try:
        h.update(version("mujoco").encode())
    except PackageNotFoundError:  # pragma: no cover - mujoco is a dependency
        pass
    for f in sorted(p for p in resources.models_dir().rglob("*") if p.is_file() and p.suffix.lower() not in _DOCS):
        h.update(f.name.encode() + b"\0" + f.read_bytes())
    return h.hexdigest()[:12]


@functools.cache
def _file_hash(module: str) -> str:
    return hashlib.sha1(module_file(module).read_bytes()).hexdigest()[:12]


def code_hash(targets: Iterable[str] | str) -> str:
    """One hash of the code the roots `targets` run: every module they reach (`reach`), and ``"models"`` (the MJCF
    and MuJoCo's version) where named; the order of `targets` does not matter."""
    targets = (targets,) if isinstance(targets, str) else tuple(targets)
    roots = tuple(sorted({t for t in targets if t != "models"}))
    h = hashlib.sha1()
    if "models" in targets:
        h.update(b"models=" + _models_hash().encode() + b";")
    for m in reach(roots):
        h.update(m.encode() + b"=" + _file_hash(m).encode() + b";")
    return h.hexdigest()[:12]


def clear_caches() -> None:
    """Forget every file read (a test that edits a copy of the sources, or points `_ROOTS` at one)."""
    for f in (_module, reach, _models_hash, _file_hash):
        f.cache_clear()


def file_hash(path: str | Path) -> str:
    """The hash of one file's bytes (a controller's module written outside this package, an actor file)."""
    return hashlib.sha1(Path(path).read_bytes()).hexdigest()[:12]


RUN_INFO = "run.json"
"""The file of a run directory that says which command made it, with which version of the code, where and when."""


def _git(root: Path) -> dict | None:
    """The checkout's commit and whether tracked files differ from it (None outside a git checkout)."""
    import subprocess

    if not (root / ".git").exists():
        return None
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    if head.returncode != 0:
        return None
    return {"commit": head.stdout.strip(), "dirty": bool(dirty.stdout.strip())}


def source_state() -> dict:
    """The code a command runs, read when it starts (an edit while it runs does not change what it ran): the git
    commit of the checkout (None for an installed wheel) and a hash of every module of the package (and the MJCF):
    this layer names no module above it, and a command reaches most of them."""
    h = hashlib.sha1(b"models=" + _models_hash().encode())
    for pkg, root in _ROOTS.items():
        for f in sorted(root.rglob("*.py")):
            if pkg == "wmr_sim" and f.is_relative_to(_ROOTS["wmr_sim.controllers"]):
                continue  # wmr_sim/controllers/ of an installed wheel: hashed once, as wmr_sim.controllers
            h.update(f"{pkg}/{f.relative_to(root).as_posix()}".encode() + b"=" + file_hash(f).encode() + b";")
    return {"git": _git(_PKG.parent), "code": h.hexdigest()[:12]}


def run_info(argv: list[str], started: float, finished: float, source: dict | None = None) -> dict:
    """What a run directory records of the command that wrote it (`RUN_INFO`): the command line, the package's
    version, its git commit where it runs from a checkout and a hash of its code (`source_state`, as it was at
    the start), the versions of the libraries that compute, the machine, and the start, end and wall time."""
    import os
    import platform
    import shlex
    import sys
    from datetime import UTC, datetime
    from importlib import metadata

    def version(dist: str) -> str | None:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            return None

    def stamp(t: float) -> str:
        return datetime.fromtimestamp(t, UTC).isoformat(timespec="seconds")

    return {
        "command": shlex.join(["wmr", *argv]),
        "argv": list(argv),
        "version": version("wmr-dhp"),
        **(source or source_state()),
        "python": platform.python_version(),
        "libraries": {d: version(d) for d in ("numpy", "scipy", "mujoco", "numba", "torch", "osqp")},
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "executable": sys.executable},
        "started": stamp(started),
        "finished": stamp(finished),
        "wall_s": round(finished - started, 3),
    }


def record_run(out: str | Path, info: dict) -> None:
    """Write `info` into `out`/run.json: the run's maker the first time, a resumption's after it (``resumed``)."""
    p = Path(out) / RUN_INFO
    old = read_run_info(out)
    data = {"made_by": info, "resumed": []} if old is None else {**old, "resumed": [*old["resumed"], info]}
    write_json(p, data)


def read_run_info(out: str | Path, *, strict: bool = False) -> dict | None:
    """`out`/run.json: None when there is none (a run made before wmr recorded it). One that cannot be what
    `run_info` wrote (truncated, not JSON or not UTF-8, a field of the wrong type) is None too, or with `strict` a
    ValueError saying what is wrong with it."""
    import json

    p = Path(out) / RUN_INFO

    def wrong(entry, where: str) -> str | None:
        if not isinstance(entry, dict):
            return f"{where} is not a table"
        kinds = {"command": str, "argv": list, "version": (str, type(None)), "code": str, "python": str}
        kinds |= {"git": (dict, type(None)), "libraries": dict, "machine": dict, "started": str, "finished": str}
        for key, kind in kinds.items():
            if (key in entry and not isinstance(entry[key], kind)) or (key in ("command", "argv") and key not in entry):
                name = " or ".join(k.__name__ for k in kind) if isinstance(kind, tuple) else kind.__name__
                return f"{where}.{key} is missing or not a {name}"
        if not all(isinstance(a, str) for a in entry["argv"]):
            return f"{where}.argv holds something other than strings"
        if not isinstance((entry.get("git") or {}).get("commit", ""), str | type(None)):
            return f"{where}.git.commit is not a string"
        if "wall_s" in entry and (isinstance(entry["wall_s"], bool) or not isinstance(entry["wall_s"], int | float)):
            return f"{where}.wall_s is not a number"
        return None

    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        problem = f"unreadable ({type(exc).__name__}: {exc})"
    else:
        if not isinstance(data, dict):
            problem = "not a table"
        elif not isinstance(data.setdefault("resumed", []), list):
            problem = "resumed is not a list"
        else:
            problem = wrong(data.get("made_by"), "made_by") or next(
                (w for i, e in enumerate(data["resumed"]) if (w := wrong(e, f"resumed[{i}]"))), None
            )
    if problem is None:
        return data
    if strict:
        raise ValueError(f"{str(p)!r} is corrupt: {problem}")
    return None
