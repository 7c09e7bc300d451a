"""numba's cache for the package's compiled functions, kept fresh across modules and read lazily.

numba keys a cached function (``@njit(cache=True)``) on its own file only: a kernel that inlines a compiled helper
of another module (the nominal model's ZOH of eq. (8), `controllers.nominal`, in the VNC's kernels) would load
the old machine code after the helper is edited. `SourcesLocator` stamps every compiled function of the
`NUMBA_SOURCES` with one hash of all of them, so an edit anywhere compiles afresh.

Nothing is read or created at import: numba picks a locator when a function is decorated, and the stamp is
hashed (`sources_tag`, once per process) and the folder made when numba first compares or saves a cache entry,
at the function's first call. `install` puts the locator first in numba's list, at this module's import, which
``wmr_sim/__init__.py`` brings about as soon as numba is imported, before any of our functions is decorated. The folder:
``$NUMBA_CACHE_DIR/wmr-dhp/<source folder>_<hash of its path>`` when numba has a cache directory
(``NUMBA_CACHE_DIR``), else ``<user cache>/wmr-dhp/numba/...`` ($XDG_CACHE_HOME or ~/.cache); where neither can
be created, numba's own choice (``__pycache__`` beside the source).
"""

from __future__ import annotations

import functools
import hashlib
import os
import sys
from pathlib import Path

from numba.core import caching, config

NUMBA_SOURCES = (
    "controllers",
    "tasks/metrics.py",
    "tasks/batched.py",
    "tasks/nominal_plant.py",
    "io/pool.py",
    "studies/bench.py",
)
"""The files (and the folder of controllers) whose compiled functions numba caches (`cache=True`), relative to
wmr_sim's folder."""


def numba_sources_tag(package: str | Path, controllers: str | Path) -> str:
    """A hash of the `NUMBA_SOURCES` under `package` (wmr_sim's folder) and `controllers` (its controllers')."""
    h = hashlib.sha1()
    for name in NUMBA_SOURCES:
        for f in sorted(Path(controllers).glob("*.py")) if name == "controllers" else [Path(package) / name]:
            if f.is_file():
                h.update(f.name.encode() + b"\0" + f.read_bytes())
    return h.hexdigest()[:12]


def folders() -> tuple[Path, Path]:
    """wmr_sim's folder and the controllers' (``controllers/`` beside it in a checkout, inside it when installed).
    wmr_sim is imported already (this module is `wmr_sim.controllers.jit`): read, not imported."""
    return Path(sys.modules["wmr_sim"].__file__).resolve().parent, Path(__file__).resolve().parent


@functools.cache
def sources_tag() -> str:
    """`numba_sources_tag` of this installation, computed once, when numba first needs a stamp."""
    return numba_sources_tag(*folders())


def is_compiled_source(py_file: str) -> bool:
    """Whether `py_file` is one of the `NUMBA_SOURCES` (by its path; nothing is read)."""
    f = Path(py_file).resolve()
    package, controllers = folders()
    if f.parent == controllers:
        return True
    try:
        return f.relative_to(package).as_posix() in NUMBA_SOURCES
    except ValueError:
        return False


def cache_base() -> Path:
    """Where our functions' caches go: under numba's cache directory when one is set, else the user cache."""
    if config.CACHE_DIR:
        return Path(config.CACHE_DIR) / "wmr-dhp"
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "wmr-dhp" / "numba"


def can_create(folder: Path) -> bool:
    """Whether `folder` exists writable or could be made: its nearest existing ancestor is a writable folder."""
    for d in (folder, *folder.parents):
        if d.exists():
            return d.is_dir() and os.access(d, os.W_OK | os.X_OK)
    return False


class SourcesStamp:
    """numba's freshness stamp of our compiled functions: `sources_tag`, hashed only when numba compares it with a
    cache index or saves one (pickled as the plain string)."""

    __slots__ = ()

    def __eq__(self, other: object) -> bool:
        return isinstance(other, str) and other == sources_tag()

    def __ne__(self, other: object) -> bool:
        return not self.__eq__(other)

    def __hash__(self) -> int:
        return hash(sources_tag())

    def __reduce__(self) -> tuple[type[str], tuple[str]]:
        return str, (sources_tag(),)

    def __repr__(self) -> str:
        return "SourcesStamp()"


STAMP = SourcesStamp()


class SourcesLocator(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):
    """A numba cache locator for the functions of the `NUMBA_SOURCES`: our folder, one stamp for all of them."""

    def __init__(self, py_func, py_file: str) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        self._cache_path = str(cache_base() / self.get_suitable_cache_subpath(py_file))

    def get_cache_path(self) -> str:
        return self._cache_path

    def get_source_stamp(self) -> SourcesStamp:
        return STAMP

    @classmethod
    def from_function(cls, py_func, py_file: str) -> SourcesLocator | None:
        """The locator of a function of ours whose cache folder can be made; None leaves numba its own choice."""
        if not is_compiled_source(py_file):
            return None
        self = cls(py_func, py_file)
        return self if can_create(Path(self._cache_path)) else None


def install() -> None:
    """Put `SourcesLocator` first among numba's cache locators (once); a function decorated later uses it."""
    classes = caching.CompileResultCacheImpl._locator_classes
    if SourcesLocator not in classes:
        classes.insert(0, SourcesLocator)


install()
