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
# one LM fit hundreds of times slower (docs/results.md, "Speed"). Set before numpy is first imported;
# an explicit setting in the environment wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

# MuJoCo's offscreen renderer (Gymnasium's render_mode="rgb_array") without a display: EGL. Read by mujoco
# when it is first imported; an explicit setting wins.
if not (_os.environ.get("DISPLAY") or _os.environ.get("WAYLAND_DISPLAY")):
    _os.environ.setdefault("MUJOCO_GL", "egl")


NUMBA_SOURCES = (
    "controllers",
    "tasks/metrics.py",
    "tasks/batched.py",
    "tasks/nominal_plant.py",
    "io/pool.py",
    "studies/bench.py",
)
"""The files (and the folder of controllers) whose compiled functions numba caches (`cache=True`)."""


def numba_sources_tag(package, controllers) -> str:
    """A hash of the `NUMBA_SOURCES` under `package` (wmr_sim's folder) and `controllers` (its controllers')."""
    import hashlib
    from pathlib import Path

    h = hashlib.sha1()
    for name in NUMBA_SOURCES:
        for f in sorted(Path(controllers).glob("*.py")) if name == "controllers" else [Path(package) / name]:
            if f.is_file():
                h.update(f.name.encode() + b"\0" + f.read_bytes())
    return h.hexdigest()[:12]


def _numba_cache_dir() -> None:
    """Put numba's cache in a folder named by a hash of every source file with compiled code.

    numba keys a cached function on its own file's time stamp only: a kernel that inlines a compiled helper of
    another module (the nominal model's ZOH of `wmr_sim.controllers.nominal` in the VNC's kernels) would load the
    old machine code after the helper is edited. One folder per version of the sources cannot: an edit anywhere
    compiles afresh (the last few versions are kept). The folder: ``$NUMBA_CACHE_DIR/wmr-<hash>`` when you set
    NUMBA_CACHE_DIR, else ``<user cache>/wmr-dhp/numba/<hash>`` ($XDG_CACHE_HOME or ~/.cache)."""
    import sys
    from pathlib import Path

    here = Path(__file__).resolve().parent
    tag = numba_sources_tag(
        here, here / "controllers" if (here / "controllers").is_dir() else here.parent / "controllers"
    )
    env = _os.environ
    given = env.get("NUMBA_CACHE_DIR")
    if given and given == env.get("WMR_NUMBA_CACHE_DIR"):  # set by us in a parent process: its base, not a choice
        given = env.get("WMR_NUMBA_CACHE_USER") or None
    if given:
        base, where = Path(given), Path(given) / f"wmr-{tag}"
    else:
        base = Path(env.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "wmr-dhp" / "numba"
        where = base / tag
    try:  # a folder numba cannot write to would make every cached function fail: then numba's own choice
        where.mkdir(parents=True, exist_ok=True)
        if not _os.access(where, _os.W_OK):
            return
    except OSError:
        return
    env["NUMBA_CACHE_DIR"] = env["WMR_NUMBA_CACHE_DIR"] = str(where)
    env["WMR_NUMBA_CACHE_USER"] = given or ""
    if "numba" in sys.modules:  # imported before us: its config was read already
        sys.modules["numba"].config.CACHE_DIR = str(where)
    if not given:  # keep the newest few versions, and any used in the last day (another checkout may be running)
        try:
            import time

            old = sorted((d for d in base.iterdir() if d.is_dir() and d != where), key=lambda d: d.stat().st_mtime)
            for d in [d for d in old[:-3] if time.time() - d.stat().st_mtime > 86400]:
                import shutil

                shutil.rmtree(d, ignore_errors=True)
        except OSError:
            pass


_numba_cache_dir()


def _register_gym_envs() -> None:
    """`gymnasium.make("WMR-Velocity-v0")` and `("WMR-Path-v0")` after `import wmr_sim`, when the `rl` extra is
    installed. The entry
    point is a string: nothing of the simulator is imported until an environment is made."""
    import importlib.util

    if importlib.util.find_spec("gymnasium") is None:
        return
    import gymnasium

    if "WMR-Velocity-v0" not in gymnasium.registry:
        gymnasium.register(
            id="WMR-Velocity-v0", entry_point="wmr_sim.envs.gym_env:WMRVelocityEnv", max_episode_steps=1000
        )
    if "WMR-Path-v0" not in gymnasium.registry:
        gymnasium.register(id="WMR-Path-v0", entry_point="wmr_sim.envs.gym_path:WMRPathEnv")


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
    "velocity_row": "wmr_sim.tasks.rows",
    "drive_row": "wmr_sim.tasks.rows",
    "evaluate": "wmr_sim.envs.evaluate",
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
