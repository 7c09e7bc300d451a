"""Model-free RL: the Gymnasium environments and the baselines trained on them.

- `gym_env`: WMR-Velocity-v0 (the velocity task); `gym_path`: WMR-Path-v0 (the path task);
- `rl_baseline`: SAC and PPO (stable-baselines3, the ``rl`` extra), their setups, saved actors, and the trained
  actor as a velocity loop;
- `evaluate`: a recorded Gymnasium rollout → the testbed's metrics (the rows of `wmr_sim.tasks.rows`).

Builds on the tasks and the plant; never imports a study, the settings or the CLI.
"""

GYM_ENVS = {
    "WMR-Velocity-v0": {"entry_point": "wmr_sim.envs.gym_env:WMRVelocityEnv", "max_episode_steps": 1000},
    "WMR-Path-v0": {"entry_point": "wmr_sim.envs.gym_path:WMRPathEnv"},
}
"""The Gymnasium ids and how each is made (entry points as strings: nothing is imported until one is made)."""


def register_gym_envs() -> None:
    """Register the `GYM_ENVS` not yet in Gymnasium's registry (``wmr_sim/__init__.py`` calls it when gymnasium is
    imported, so `gymnasium.make("WMR-Velocity-v0")` works after `import wmr_sim` in either order)."""
    import gymnasium

    for env_id, spec in GYM_ENVS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, **spec)
