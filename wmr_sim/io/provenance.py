"""What a result was computed with: a hash of the code a piece of work runs.

A sweep cell's key (`wmr_sim.studies.sweep_spec.cells`) and a sweep's training (`wmr_sim.studies.sweep.pretrain`)
carry the
version of the code they run, so that ``wmr sweep --resume`` after an edit reruns the cells whose code changed
and reuses the others. The version is read from the source files, never from a number someone must remember to
bump, and never by importing anything (the files are read and parsed once per process):

- ``"wmr_sim.tasks.episodes"``: a module and every module of this package it imports (anywhere in its body, also
  inside functions: the closure of ``import`` statements over ``wmr_sim`` and ``wmr_sim.controllers``, less
  ``wmr_sim/__init__.py``, the lazy public API that names every module);
- ``"wmr_sim.tasks.rows:velocity_row"``: one function's (class's, constant's) source alone, for glue that lives
in a large
  module whose other contents a cell does not run;
- ``"models"``: the MJCF files the plant loads (every file of models/ but its documentation), and the MuJoCo
  version that simulates them.

A controller written outside the repo is versioned by its module's file (`wmr_sim.registry.code_version`) and
its declared ``version``.
"""

from __future__ import annotations

import ast
import functools
import hashlib
from collections.abc import Iterable
from pathlib import Path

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


def _statements(nodes: list):
    """Every statement of `nodes` and of the blocks nested in them (an import is a statement: the expressions,
    most of a module's nodes, are never visited)."""
    for node in nodes:
        yield node
        for field in ("body", "orelse", "finalbody", "handlers", "cases"):
            block = getattr(node, field, None)
            if isinstance(block, list):
                yield from _statements(block)


def _imports(name: str) -> set[str]:
    out: set[str] = set()
    tree = ast.parse(module_file(name).read_text(encoding="utf-8"))
    for node in _statements(tree.body):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names)  # `from wmr_sim import runs`
    # not the package's own __init__: its lazy public API names every module, and its code computes nothing
    return {m for m in out if m != "wmr_sim" and module_file(m) is not None}


@functools.cache
def closure(name: str) -> tuple[str, ...]:
    """Module `name` and every module of this package it imports, transitively (sorted)."""
    if module_file(name) is None:
        raise ValueError(f"{name!r} is not a module of wmr_sim")
    seen: set[str] = set()
    todo = [name]
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo.extend(_imports(m) - seen)
    return tuple(sorted(seen))


def _names(node) -> tuple[str, ...]:
    if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
        return (node.name,)
    if isinstance(node, ast.Assign):
        return tuple(t.id for t in node.targets if isinstance(t, ast.Name))
    if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
        return (node.target.id,)
    return ()


def _definition(module: str, qualname: str) -> str:
    """The source of a top-level function, class or assignment (``Class.method`` for a method) of `module`."""
    p = module_file(module)
    if p is None:
        raise ValueError(f"{module!r} is not a module of wmr_sim")
    text = p.read_text(encoding="utf-8")
    body = ast.parse(text).body
    node = None
    for part in qualname.split("."):
        node = next((n for n in body if part in _names(n)), None)
        if node is None:
            raise ValueError(f"{module}:{qualname}: no such definition")
        body = getattr(node, "body", [])
    return ast.get_source_segment(text, node)


_DOCS = (".md", ".txt", ".rst")
"""Files of models/ that document the model and that the plant never loads: an edit of them changes no result."""


@functools.cache
def _target_hash(target: str) -> str:
    h = hashlib.sha1()
    if target == "models":
        from importlib.metadata import PackageNotFoundError, version

        from wmr_sim.io.resources import models_dir

        try:
            h.update(version("mujoco").encode())
        except PackageNotFoundError:  # pragma: no cover - mujoco is a dependency
            pass
        for f in sorted(p for p in models_dir().rglob("*") if p.is_file() and p.suffix.lower() not in _DOCS):
            h.update(f.name.encode() + b"\0" + f.read_bytes())
    elif ":" in target:
        module, qualname = target.split(":", 1)
        h.update(_definition(module, qualname).encode())
    else:
        for m in closure(target):
            h.update(m.encode() + b"\0" + module_file(m).read_bytes())
    return h.hexdigest()[:12]


def code_hash(targets: Iterable[str]) -> str:
    """One hash of the code `targets` name (see the module docstring); the order of `targets` does not matter."""
    h = hashlib.sha1()
    for t in sorted(set(targets)):
        h.update(t.encode() + b"=" + _target_hash(t).encode() + b";")
    return h.hexdigest()[:12]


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
    commit of the checkout (None for an installed wheel) and a hash of every module of the command."""
    return {"git": _git(_PKG.parent), "code": code_hash(["wmr_sim.cli.main", "models"])}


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
    from wmr_sim.io.runs import write_json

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
