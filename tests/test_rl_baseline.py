"""SAC on WMR-Velocity-v0: trains (briefly), acts through the velocity-loop interface, saves without pickle."""

import numpy as np

from wmr_sim.commands import velocity_test
from wmr_sim.episodes import run_velocity_episode
from wmr_sim.gym_env import WMRVelocityEnv
from wmr_sim.plant import Plant
from wmr_sim.rl_baseline import SACVelocityLoop, load_actor, make_sac, save_actor, train_sac


def test_sac_trains_acts_and_round_trips_its_actor(tmp_path):
    model = train_sac(300, seed=0, learning_starts=100, batch_size=64, buffer_size=1000)
    loop = SACVelocityLoop(model)
    ep = run_velocity_episode(Plant(), loop, velocity_test()[:60])
    assert np.isfinite(ep.torque).all() and np.abs(ep.torque).max() <= 40.0

    path = tmp_path / "sac_actor.npz"
    save_actor(model, path, action_scale=40.0)
    fresh = make_sac(WMRVelocityEnv(), seed=1)
    assert load_actor(fresh, path) == 40.0
    for R, Rd in [((0.0, 0.0), (0.3, 0.1)), ((0.5, -0.2), (0.6, -0.3))]:
        assert loop.act(R, Rd) == SACVelocityLoop(fresh).act(R, Rd)
    with np.load(path, allow_pickle=False) as npz:  # plain arrays only
        assert all(npz[k].dtype != object for k in npz.files)
