"""The packages' dependencies point one way (each package's ``__init__`` says what it owns):

    params → io → controllers → plant → tasks → envs → settings, registry → studies → api → cli

A module imports only from its own package or one to its left — anywhere in its body, function-local imports
included —, with three rules more: `io` imports nothing of the simulator, the controllers nothing but Table 1
(`wmr_sim.params`) and never MuJoCo, and the plant never imports a controller. ``wmr_sim/__init__.py`` (the lazy
public API, which names every layer's exports) and ``__main__`` are the top and are not checked."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import wmr_sim

PKG = Path(wmr_sim.__file__).resolve().parent
CTL = PKG / "controllers" if (PKG / "controllers").is_dir() else PKG.parent / "controllers"
ORDER = ("params", "io", "controllers", "plant", "tasks", "envs", "settings", "registry", "studies", "api", "cli")
RANK = {layer: i for i, layer in enumerate(ORDER)}
RANK["registry"] = RANK["settings"]  # one layer: the settings name controllers, the registry reads settings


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
    """Every module `path` imports (``from a import b`` counts as ``a.b`` when that is a module of ours)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            assert node.level == 0, f"{path}: a relative import"
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names if f"{node.module}.{a.name}" in MODULES)
    return out


def test_every_module_has_a_layer_and_every_package_says_what_it_owns():
    for mod in MODULES:
        assert layer(mod) is not None, f"{mod}: not in a layer of {ORDER}"
    for pkg in ("io", "plant", "tasks", "envs", "studies", "cli"):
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
