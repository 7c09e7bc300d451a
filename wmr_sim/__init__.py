"""wmr_sim: the MuJoCo plant, experiments, run directories and the `wmr` command — and a small public API
(`__all__`) for running your own controllers beside the built-ins:

- controllers: `register`, `make_controller`, `controller_names`, `ControllerContext` (what a factory receives),
- mismatches: `register_mismatch`, `mismatch_names`, `MismatchContext` (`wmr_sim.plant.mismatches`: the protocol),
  the protocols `VelocityLoop`, `PostureController` and the drive's `DriveContext` (`wmr_sim.registry`,
  `wmr_sim.controllers.protocols`);
- episodes: `make_plant`, `velocity` (one velocity episode and its table row), `drive` (one drive, its path and
  row) (`wmr_sim.api`); scoring episodes you ran yourself: `velocity_row` (runs and scores), `drive_row`,
  `evaluate` (a recorded Gymnasium rollout);
- recording: `record` (episodes into a Rerun .rrd file);
- settings: `Settings`, `build_settings` (a dict of tables, as a settings file holds), `ConfigError`.

Kept light: importing it imports nothing of the simulator, no MuJoCo, Gymnasium or numba (controllers import
`wmr_sim.params`), and reads no file; each name is imported when first used. Two hooks wait for imports instead:
numba's gets our cache locator (`wmr_sim.controllers.jit`), Gymnasium's the ids of `wmr_sim.envs.GYM_ENVS`.
"""

import importlib as _importlib
import os as _os
import sys as _sys

# Every matrix here is small (at most a few hundred columns, in the LM step of eq. (25)); a BLAS
# thread pool only adds overhead, and with other processes on the cores its busy-waiting threads made
# one LM fit hundreds of times slower (docs/results.md, "Speed"). Set before numpy is first imported;
# an explicit setting in the environment wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

# MuJoCo's offscreen renderer (Gymnasium's render_mode="rgb_array") without a display: EGL. Read by mujoco
# when it is first imported; an explicit setting wins.
if not (_os.environ.get("DISPLAY") or _os.environ.get("WAYLAND_DISPLAY")):
    _os.environ.setdefault("MUJOCO_GL", "egl")


def _after_import(name: str, then) -> None:
    """Call `then()` once module `name` is imported: now if it is, else right after its first import (a finder at
    the head of `sys.meta_path` that runs `then` when the module's own code has run). Nothing is imported here."""
    if name in _sys.modules:
        then()
    else:
        _sys.meta_path.insert(0, _AfterImport(name, then))


class _AfterImport:
    """The finder of `_after_import`: finds `name` with the other finders and wraps its loader's `exec_module`."""

    def __init__(self, name: str, then) -> None:
        self.name, self.then = name, then

    def find_spec(self, name, path=None, target=None):
        if name != self.name:
            return None
        for finder in _sys.meta_path:
            spec = None if finder is self or not hasattr(finder, "find_spec") else finder.find_spec(name, path, target)
            if spec is not None:
                break
        else:
            return None
        loader, hook = spec.loader, self
        run = getattr(loader, "exec_module", None)
        if run is None:
            return spec

        def exec_module(module):
            run(module)
            if hook in _sys.meta_path:
                _sys.meta_path.remove(hook)
                hook.then()

        loader.exec_module = exec_module
        return spec


def _numba_locator() -> None:
    """numba's cache for our compiled functions keyed on all their sources (`wmr_sim.controllers.jit`), registered
    before any of them is decorated (the module installs it at import, also when it is the one importing numba);
    nothing is hashed until numba first needs a stamp."""
    _importlib.import_module("wmr_sim.controllers.jit")


def _gym_envs() -> None:
    """`gymnasium.make("WMR-Velocity-v0")` and `("WMR-Path-v0")` after `import wmr_sim` (`wmr_sim.envs`): the
    entry points are strings, so nothing of the simulator is imported until an environment is made."""
    _importlib.import_module("wmr_sim.envs").register_gym_envs()


_after_import("numba", _numba_locator)
_after_import("gymnasium", _gym_envs)


_API = {
    "register": "wmr_sim.registry",
    "ControllerContext": "wmr_sim.registry",
    "register_mismatch": "wmr_sim.registry",
    "MismatchContext": "wmr_sim.registry",
    "make_controller": "wmr_sim.api",
    "VelocityLoop": "wmr_sim.controllers.protocols",
    "PostureController": "wmr_sim.controllers.protocols",
    "DriveContext": "wmr_sim.controllers.protocols",
    "make_plant": "wmr_sim.api",
    "velocity": "wmr_sim.api",
    "drive": "wmr_sim.api",
    "record": "wmr_sim.api",
    "velocity_row": "wmr_sim.tasks.rows",
    "drive_row": "wmr_sim.tasks.rows",
    "evaluate": "wmr_sim.envs.evaluate",
    "Settings": "wmr_sim.settings",
    "ConfigError": "wmr_sim.settings",
}
_RENAMED = {
    "controller_names": ("wmr_sim.registry", "names"),
    "mismatch_names": ("wmr_sim.registry", "mismatch_names"),
    "build_settings": ("wmr_sim.settings", "build"),
}
__all__ = sorted([*_API, *_RENAMED])


def __getattr__(name: str):
    if name in _API:
        return getattr(_importlib.import_module(_API[name]), name)
    if name in _RENAMED:
        mod, attr = _RENAMED[name]
        return getattr(_importlib.import_module(mod), attr)
    raise AttributeError(f"module 'wmr_sim' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
