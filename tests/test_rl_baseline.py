"""SAC and PPO on WMR-Velocity-v0: train (briefly), act through the velocity-loop interface, save without pickle."""

import numpy as np
import pytest

from wmr_sim.envs.gym_env import WMRVelocityEnv
from wmr_sim.envs.rl_baseline import (
    PPO_TUNED,
    PPOSetup,
    RLVelocityLoop,
    load_actor,
    make_model,
    make_sac,
    save_actor,
    train_ppo,
    train_sac,
)
from wmr_sim.plant.mujoco_plant import Plant
from wmr_sim.tasks.commands import velocity_test
from wmr_sim.tasks.episodes import run_velocity_episode


@pytest.mark.slow
def test_sac_trains_acts_and_round_trips_its_actor(tmp_path):
    model = train_sac(300, seed=0, learning_starts=100, batch_size=64, buffer_size=1000)
    loop = RLVelocityLoop(model)
    ep = run_velocity_episode(Plant(), loop, velocity_test()[:60])
    assert np.isfinite(ep.torque).all() and np.abs(ep.torque).max() <= 40.0

    path = tmp_path / "sac_actor.npz"
    save_actor(model, path, action_scale=40.0)
    fresh = make_sac(WMRVelocityEnv(), seed=1)
    assert load_actor(fresh, path) == 40.0
    for R, Rd in [((0.0, 0.0), (0.3, 0.1)), ((0.5, -0.2), (0.6, -0.3))]:
        assert loop.act(R, Rd) == RLVelocityLoop(fresh).act(R, Rd)
    with np.load(path, allow_pickle=False) as npz:  # plain arrays only
        assert all(npz[k].dtype != object for k in npz.files)


@pytest.mark.slow
def test_ppo_trains_acts_and_round_trips_its_policy(tmp_path):
    setup = PPO_TUNED.small_budget(256)
    assert setup.n_steps == 128  # a tiny budget still makes two rollouts (two updates)
    model = train_ppo(256, setup=setup, seed=0, eval_every=128)
    assert [h[0] for h in model.wmr_history] == [128, 256]
    loop = RLVelocityLoop(model)
    assert loop.name == "ppo"
    ep = run_velocity_episode(Plant(), loop, velocity_test()[:60])
    assert np.isfinite(ep.torque).all() and np.abs(ep.torque).max() <= PPO_TUNED.action_scale + 1e-9

    path = tmp_path / "ppo_policy.npz"
    save_actor(model, path)
    fresh = make_model("ppo", PPO_TUNED.env(), seed=1, **PPO_TUNED.kwargs())
    assert load_actor(fresh, path) == PPO_TUNED.action_scale
    for R, Rd in [((0.0, 0.0), (0.3, 0.1)), ((0.5, -0.2), (0.6, -0.3))]:
        assert loop.act(R, Rd) == RLVelocityLoop(fresh, setup=PPO_TUNED).act(R, Rd)


def test_rl_setups_refuse_bad_values():
    with pytest.raises(ValueError, match="PPOSetup.n_steps"):
        PPOSetup(n_steps=1)
    with pytest.raises(ValueError, match="PPOSetup.gamma"):
        PPOSetup(gamma=0.0)


def test_a_saved_actor_runs_through_the_registry_as_the_trained_model_does(tmp_path):
    """`[controllers.sac] actor = FILE`: the registry's SAC acts exactly as the model that was trained."""
    from wmr_sim import registry
    from wmr_sim.envs.rl_baseline import TUNED, train

    setup = TUNED.small_budget(200)
    model = train(200, setup=setup, seed=0, eval_every=200)
    path = tmp_path / "actor.npz"
    save_actor(model, path, setup=setup)
    loop = registry.make("sac", registry.ControllerContext(options={"actor": str(path), "setup": "tuned"}))
    commands = velocity_test()[:60]
    a = run_velocity_episode(Plant(), RLVelocityLoop(model, setup=setup), commands).torque
    b = run_velocity_episode(Plant(), loop, commands).torque
    assert np.array_equal(a, b)
    with pytest.raises(Exception, match="give its actor"):
        registry.make("sac", registry.ControllerContext())


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_a_path_agent_trains_on_its_rung_and_drives_as_a_posture_controller(algo):
    """`train_path` builds WMR-Path-v0 with the setup's observation and reward (the path frame: 14 inputs), and
    `path_posture_controller` observes as it learnt: the trained policy drives a test path through `run_drive`."""
    from wmr_sim.controllers.planner import Planner, PlannerConfig

    from wmr_sim.envs.gym_path import default_velocity_loop
    from wmr_sim.envs.rl_baseline import PATH_SETUPS, path_posture_controller, train_path
    from wmr_sim.tasks import paths
    from wmr_sim.tasks.episodes import run_drive_episode

    setup = PATH_SETUPS[algo]
    assert (setup.observation, setup.reward) == ("path", "plan")
    extra = {"n_steps": 64, "batch_size": 64} if algo == "ppo" else {"learning_starts": 50, "batch_size": 32}
    model = train_path(128, setup=setup, seed=0, **extra)
    assert model.observation_space.shape == (14,) and model.wmr_setup is setup and model.wmr_train_wall_s > 0
    plant = Plant()
    post = path_posture_controller(model, dt=plant.dt)
    assert post.name == algo and post.observation == "path"
    path = paths.right_turn()
    planner = Planner(path, PlannerConfig(), dt=plant.dt)
    loop = default_velocity_loop(plant.dt)
    ep = run_drive_episode(plant, loop, post, planner, start=paths.start_pose(path), time_limit_s=100 * plant.dt)
    assert len(ep.pose) == 100 and np.isfinite(ep.pose).all()


def test_path_setups_refuse_bad_values():
    from wmr_sim.envs.rl_baseline import PathSetup

    for kw, field in [
        ({"algo": "ddpg"}, "algo"),
        ({"observation": "pixels"}, "observation"),
        ({"reward": "speed"}, "reward"),
        ({"net": 0}, "net"),
        ({"gamma": 1.5}, "gamma"),
        ({"validate_every": -1}, "validate_every"),
        ({"validation_paths": 0}, "validation_paths"),
        ({"validation_paths": 2.5}, "validation_paths"),
    ]:
        with pytest.raises(ValueError, match=f"PathSetup.{field}"):
            PathSetup(**kw)


@pytest.mark.slow
def test_a_path_agent_keeps_the_policy_that_drives_the_validation_paths_best():
    """validate_every: the policy is scored on the validation paths during and after training, and the model
    returned carries the best-scoring one's weights (its score is the validation's on those weights)."""
    import dataclasses

    from wmr_sim.envs.rl_baseline import PATH_SETUPS, train_path, validate_path_policy

    setup = dataclasses.replace(PATH_SETUPS["ppo"], validate_every=64, validation_paths=2)
    model = train_path(192, setup=setup, seed=0, n_steps=64, batch_size=64)
    steps = [n for n, _ in model.wmr_validation]
    assert steps == [64, 128, 192]
    best_steps, best = min(model.wmr_validation, key=lambda x: x[1])
    assert model.wmr_chosen_at == best_steps
    assert validate_path_policy(model, setup) == pytest.approx(best)
