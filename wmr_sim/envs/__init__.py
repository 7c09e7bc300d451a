"""Model-free RL: the Gymnasium environments and the baselines trained on them.

- `gym_env`: WMR-Velocity-v0 (the velocity task); `gym_path`: WMR-Path-v0 (the path task);
- `rl_baseline`: SAC and PPO (stable-baselines3, the ``rl`` extra), their setups, saved actors, and the trained
  actor as a velocity loop;
- `evaluate`: a recorded Gymnasium rollout → the testbed's metrics (the rows of `wmr_sim.tasks.rows`).

Builds on the tasks and the plant; never imports a study, the settings or the CLI.
"""
