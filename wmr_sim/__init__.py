"""wmr_sim: the MuJoCo plant, experiments, run directories and the `wmr` command — and a small public API
(`__all__`) for running your own controllers beside the built-ins:

- controllers: `register`, `make_controller`, `controller_names`, `ControllerContext` (what a factory receives),
  the protocols `VelocityLoop`, `PostureController` and the drive's `DriveContext` (`wmr_sim.registry`,
  `wmr_sim.controllers.protocols`);
- episodes: `make_plant`, `velocity` (one velocity episode and its table row), `drive` (one drive, its path and
  row) (`wmr_sim.api`); scoring episodes you ran yourself: `velocity_row` (runs and scores), `drive_row`,
  `evaluate` (a recorded Gymnasium rollout);
- recording: `record` (episodes into a Rerun .rrd file);
- settings: `Settings`, `build_settings` (a dict of tables, as a settings file holds), `ConfigError`.

Kept light: importing it does not import MuJoCo (controllers import `wmr_sim.params`); each name is imported
when first used.
"""

import os as _os

# Every matrix here is small (at most a few hundred columns, in the LM step of eq. (25)); a BLAS
# thread pool only adds overhead, and with other processes on the cores its busy-waiting threads made
# one LM fit ~500x slower (measured: 113 s against 0.2 s). Set before numpy is first imported;
# an explicit setting in the environment wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

# MuJoCo's offscreen renderer (Gymnasium's render_mode="rgb_array") without a display: EGL. Read by mujoco
# when it is first imported; an explicit setting wins.
if not (_os.environ.get("DISPLAY") or _os.environ.get("WAYLAND_DISPLAY")):
    _os.environ.setdefault("MUJOCO_GL", "egl")


def _register_gym_envs() -> None:
    """`gymnasium.make("WMR-Velocity-v0")` and `("WMR-Path-v0")` after `import wmr_sim`, when the `rl` extra is
    installed. The entry
    point is a string: nothing of the simulator is imported until an environment is made."""
    import importlib.util

    if importlib.util.find_spec("gymnasium") is None:
        return
    import gymnasium

    if "WMR-Velocity-v0" not in gymnasium.registry:
        gymnasium.register(id="WMR-Velocity-v0", entry_point="wmr_sim.gym_env:WMRVelocityEnv", max_episode_steps=1000)
    if "WMR-Path-v0" not in gymnasium.registry:
        gymnasium.register(id="WMR-Path-v0", entry_point="wmr_sim.gym_path:WMRPathEnv")


_register_gym_envs()


_API = {
    "register": "wmr_sim.registry",
    "ControllerContext": "wmr_sim.registry",
    "make_controller": "wmr_sim.api",
    "VelocityLoop": "wmr_sim.controllers.protocols",
    "PostureController": "wmr_sim.controllers.protocols",
    "DriveContext": "wmr_sim.controllers.protocols",
    "make_plant": "wmr_sim.api",
    "velocity": "wmr_sim.api",
    "drive": "wmr_sim.api",
    "record": "wmr_sim.api",
    "velocity_row": "wmr_sim.compare",
    "drive_row": "wmr_sim.compare",
    "evaluate": "wmr_sim.evaluate",
    "Settings": "wmr_sim.settings",
    "ConfigError": "wmr_sim.settings",
}
_RENAMED = {"controller_names": ("wmr_sim.registry", "names"), "build_settings": ("wmr_sim.settings", "build")}
__all__ = sorted([*_API, *_RENAMED])


def __getattr__(name: str):
    import importlib

    if name in _API:
        return getattr(importlib.import_module(_API[name]), name)
    if name in _RENAMED:
        mod, attr = _RENAMED[name]
        return getattr(importlib.import_module(mod), attr)
    raise AttributeError(f"module 'wmr_sim' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
