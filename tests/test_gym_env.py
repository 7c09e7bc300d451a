"""The Gymnasium environment WMR-Velocity-v0 (the optional `rl` extra, installed by `make test`)."""

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env

import wmr_sim.gym_env  # noqa: F401  (registers the id)
from wmr_sim.commands import supervised_drive


def test_passes_gymnasiums_env_checker():
    env = gym.make("WMR-Velocity-v0").unwrapped
    check_env(env, skip_render_check=True)


def test_episode_follows_eq27_and_the_reward_is_minus_u():
    env = gym.make("WMR-Velocity-v0")
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs, [0.0, 0.0, *supervised_drive()[0]])
    rng = np.random.default_rng(0)
    steps, total = 0, 0.0
    while True:
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-0.05, 0.05, 2).astype(np.float32))
        steps += 1
        total += reward
        assert reward == -info["utility"] and reward <= 0.0
        if terminated or truncated:
            break
    assert steps == 1000 and truncated and not terminated
    assert np.isfinite(total)


def test_actions_are_scaled_torques():
    env = gym.make("WMR-Velocity-v0", action_scale=20.0).unwrapped
    env.reset(seed=0)
    env.step(np.array([0.5, 1.0], dtype=np.float32))
    assert env.plant.applied_torques == (10.0, 20.0)
