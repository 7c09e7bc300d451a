"""Files that ship with wmr: the MJCF models and the example sweep files.

The sources are the repository's top-level `models/` and `sweeps/`; an installed wheel carries them as the
package data `wmr_sim/models` and `wmr_sim/sweeps` (pyproject.toml). Both are found through
`importlib.resources`, falling back to the checkout's folders, so every command runs from any directory.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

_CHECKOUT = Path(__file__).resolve().parents[2]


def _data_dir(name: str) -> Path:
    """wmr_sim/<name> inside the installed package (importlib.resources), else the checkout's top-level <name>/."""
    installed = resources.files("wmr_sim") / name
    if installed.is_dir():
        return Path(str(installed))
    return _CHECKOUT / name


def models_dir() -> Path:
    """The folder holding `wmr.xml` (the robot) and `scene.xml` (floor, light; includes the robot)."""
    return _data_dir("models")


def sweeps_dir() -> Path:
    """The folder holding the example sweep files (`atlas.toml`, `friction.toml`, ...)."""
    return _data_dir("sweeps")


def sweep_names() -> list[str]:
    """The example sweeps by name (the file stem)."""
    d = sweeps_dir()
    return sorted(p.stem for p in d.glob("*.toml")) if d.is_dir() else []


def find_sweep(name_or_path: str | Path) -> Path:
    """A sweep file given by path, or an example sweep by name (`atlas`, `friction.toml`); FileNotFoundError
    naming the example sweeps otherwise."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    if p.parent == Path(".") and p.suffix in ("", ".toml"):
        q = sweeps_dir() / f"{p.stem}.toml"
        if q.is_file():
            return q
    raise FileNotFoundError(
        f"sweep file not found: {str(name_or_path)!r} (a path, or an example sweep: {', '.join(sweep_names())})"
    )
