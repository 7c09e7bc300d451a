"""wmr_sim: the MuJoCo plant, experiments, run directories and the `wmr` command.

Kept light: importing it does not import MuJoCo (controllers import `wmr_sim.params`).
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
