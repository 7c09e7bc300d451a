"""The packages' dependencies point one way (each package's ``__init__`` says what it owns):

    params → io → controllers → plant → tasks → envs → settings → registry (and its catalogue) → studies → api → cli

A module imports only from its own package or one to its left — anywhere in its body, function-local imports
included, and a string in its code that names a module of ours (``"wmr_sim.pkg.mod"`` or ``"wmr_sim.pkg.mod:attr"``:
an entry point, the import it becomes) —, with three rules more: `io` imports nothing of the simulator, the
controllers nothing but Table 1 (`wmr_sim.params`) and never MuJoCo, and the plant never imports a controller.
``wmr_sim/__init__.py`` (the lazy public API, which names every layer's exports) and ``__main__`` are the top and are
not checked."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

import wmr_sim

PKG = Path(wmr_sim.__file__).resolve().parent
CTL = PKG / "controllers" if (PKG / "controllers").is_dir() else PKG.parent / "controllers"
ORDER = ("params", "io", "controllers", "plant", "tasks", "envs", "settings", "registry", "studies", "api", "cli")
RANK = {layer: i for i, layer in enumerate(ORDER)}
RANK["catalogue"] = RANK["registry"]  # the built-ins the registry lists: one layer with it
ENTRY = re.compile(r"(wmr_sim(?:\.\w+)+)(?::[\w.]+)?")
"""A string that names a module of ours, or an attribute of one (an entry point: ``"wmr_sim.catalogue.rl:f"``)."""
ENTRY_PREFIX = re.compile(r"(wmr_sim(?:\.\w+)+):")
"""The start of an f-string that names an attribute of a module of ours (``f"wmr_sim.pkg.mod:{name}"``)."""


def _modules() -> dict[str, Path]:
    out = {f"wmr_sim.controllers.{f.stem}": f for f in sorted(CTL.glob("*.py"))}
    for f in sorted(PKG.rglob("*.py")):
        rel = f.relative_to(PKG)
        if (
            rel.parts[0] in ("controllers", "models", "sweeps")
            or rel.name == "__main__.py"
            or rel.parts == ("__init__.py",)
        ):
            continue
        parts = rel.with_suffix("").parts
        out[".".join(("wmr_sim", *parts[:-1], *(() if parts[-1] == "__init__" else parts[-1:])))] = f
    return out


MODULES = _modules()


def layer(module: str) -> str | None:
    """The layer of a module of this package (`wmr_sim.tasks.episodes` → "tasks"), None for anything else."""
    parts = module.split(".")
    if parts[0] != "wmr_sim" or len(parts) < 2:
        return None
    return parts[1] if parts[1] in RANK else None


def imports(path: Path) -> set[str]:
    """Every module `path` imports (``from a import b`` counts as ``a.b`` when that is a module of ours), and every
    module of ours a string in its code names (`entry_strings`)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            assert node.level == 0, f"{path}: a relative import"
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names if f"{node.module}.{a.name}" in MODULES)
    return out | entry_strings(tree)


def entry_strings(tree: ast.AST) -> set[str]:
    """The modules of ours that the string constants of `tree`'s code name (``"wmr_sim.pkg.mod"``,
    ``"wmr_sim.pkg.mod:attr"``, an f-string starting ``"wmr_sim.pkg.mod:"``): what the registry or the provenance
    imports or reads by name. A docstring (any string standing alone as a statement) is prose, not code."""
    prose = {id(n.value) for n in ast.walk(tree) if isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant)}
    named = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in prose:
            m = ENTRY.fullmatch(node.value)
        elif isinstance(node, ast.JoinedStr) and node.values and isinstance(node.values[0], ast.Constant):
            m = ENTRY_PREFIX.match(str(node.values[0].value))
        else:
            continue
        if m:
            named.add(m.group(1))
    return {m for m in named if m in MODULES}


def test_every_module_has_a_layer_and_every_package_says_what_it_owns():
    for mod in MODULES:
        assert layer(mod) is not None, f"{mod}: not in a layer of {ORDER}"
    for pkg in ("io", "plant", "tasks", "envs", "catalogue", "studies", "cli"):
        doc = ast.get_docstring(ast.parse((PKG / pkg / "__init__.py").read_text()))
        assert doc and len(doc) > 80, f"wmr_sim/{pkg}/__init__.py: say what the package owns"


@pytest.mark.parametrize("mod", sorted(MODULES))
def test_imports_point_one_way(mod):
    own = layer(mod)
    bad = []
    for target in sorted(imports(MODULES[mod])):
        if target.split(".")[0] == "mujoco" and own == "controllers":
            bad.append(f"{target} (a controller never imports MuJoCo)")
        t = layer(target)
        if t is None or t == own:
            continue
        if RANK[t] > RANK[own]:
            bad.append(f"{target} (the {t} layer is above {own})")
        elif own == "controllers" and t != "params":
            bad.append(f"{target} (a controller reads only Table 1 of the simulator)")
        elif own == "io" and t is not None:
            bad.append(f"{target} (files and output import nothing of the simulator)")
        elif own == "plant" and t == "controllers":
            bad.append(f"{target} (the plant never imports a controller)")
    assert not bad, f"{mod} imports " + "; ".join(bad)


def test_the_checker_sees_function_local_imports(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("def f():\n    from wmr_sim.studies import compare\n    import mujoco\n")
    assert {"wmr_sim.studies.compare", "mujoco"} <= imports(f)


def test_the_checker_sees_entry_strings_but_not_docstrings(tmp_path):
    """A factory named by a string (``load_object("wmr_sim.studies.compare:run_comparison")``) is the import it
    becomes: from the registry it points up a layer and is refused; a docstring that names a module is prose."""
    f = tmp_path / "m.py"
    f.write_text(
        '"""Names wmr_sim.studies.report in prose."""\n'
        'TARGET = "wmr_sim.studies.compare:run_comparison"\n'
        "def f(name):\n"
        '    """As `wmr_sim.studies.seeds` does."""\n'
        '    return ("wmr_sim.tasks.episodes", f"wmr_sim.studies.designs:{name}", "wmr_sim.no_such_module:f")\n'
    )
    found = imports(f)
    assert {"wmr_sim.studies.compare", "wmr_sim.tasks.episodes", "wmr_sim.studies.designs"} <= found
    assert not {"wmr_sim.studies.report", "wmr_sim.studies.seeds", "wmr_sim.no_such_module"} & found
    assert RANK[layer("wmr_sim.studies.compare")] > RANK[layer("wmr_sim.registry")]  # so the registry may not


def test_settings_sit_below_the_registry():
    """The settings name controllers but never resolve them (that is `wmr_sim.registry.check_settings`'s, where the
    settings meet the registry): settings → registry is refused, registry → settings allowed."""
    assert RANK["settings"] < RANK["registry"] == RANK["catalogue"] < RANK["studies"]
    assert not {m for m in imports(MODULES["wmr_sim.settings"]) if layer(m) in ("registry", "catalogue")}
