"""`wmr_sim.envs.evaluate`: a Gym rollout scored with the testbed's metrics, equal to the testbed's own episodes."""

import math

import numpy as np
import pytest

pytest.importorskip("gymnasium")

from wmr_sim.envs.evaluate import evaluate  # noqa: E402
from wmr_sim.envs.gym_env import WMRVelocityEnv  # noqa: E402
from wmr_sim.envs.gym_path import PolicyPostureController, WMRPathEnv, default_velocity_loop  # noqa: E402
from wmr_sim.plant.mujoco_plant import Plant  # noqa: E402
from wmr_sim.tasks import paths  # noqa: E402
from wmr_sim.tasks.episodes import run_drive_episode, run_velocity_episode  # noqa: E402
from wmr_sim.tasks.rows import VELOCITY_METRICS, drive_row, velocity_row  # noqa: E402

N = 150
ACTION_SCALE = 40.0


def _commands() -> np.ndarray:
    k = np.arange(N)
    return np.column_stack([0.3 * (1 - np.cos(k / 30.0)), 0.5 * np.sin(k / 25.0)])


def _actions() -> np.ndarray:
    """A fixed open-loop sequence in [−1, 1] (a few N m: the robot drives off and turns, it does not tip)."""
    k = np.arange(N)
    return np.column_stack([0.08 * np.sin(k / 20.0) + 0.05, 0.08 * np.sin(k / 20.0 + 1.0) + 0.04])


class Replay:
    """A velocity loop that returns the fixed torques, whatever it measures."""

    def __init__(self, torques: np.ndarray) -> None:
        self.torques, self.k = torques, 0

    def reset(self) -> None:
        self.k = 0

    def act(self, R, R_d):
        u = self.torques[self.k]
        self.k += 1
        return u


def _velocity_rollout(env, actions) -> list[dict]:
    _, info = env.reset(seed=0)
    infos = [info]
    for a in actions:
        _, _, terminated, truncated, info = env.step(a)
        infos.append(info)
        if terminated or truncated:
            break
    return infos


def test_a_gym_velocity_episode_is_the_testbeds_episode_and_scores_the_same():
    cmds, actions = _commands(), _actions()
    infos = _velocity_rollout(WMRVelocityEnv(pattern=cmds, action_scale=ACTION_SCALE), actions)
    assert len(infos) == N + 1 and infos[-1]["step"] == N - 1  # the reset's info, then one per step
    torques = np.clip(actions, -1.0, 1.0) * ACTION_SCALE  # what the env passes to the plant
    ep = run_velocity_episode(Plant(), Replay(torques), cmds)
    steps = infos[1:]
    for key in ("R_true", "R_meas", "torque", "torque_requested", "pose", "pose_odom", "R_d"):
        np.testing.assert_allclose(np.array([i[key] for i in steps]), getattr(ep, key), rtol=0, atol=1e-12, err_msg=key)
    assert np.ptp(ep.pose[:, 0]) > 0.01 and np.ptp(ep.R_true[:, 1]) > 0.01  # it moved and turned: a real check
    row = evaluate(infos)
    assert list(row) == list(VELOCITY_METRICS)
    assert row == velocity_row(Plant(), Replay(torques), cmds, "encoder")  # exactly
    assert all(math.isfinite(v) for v in row.values())
    # the stacked-array form, without the reset's info, gives the same row
    stacked = {k: np.array([i[k] for i in steps]) for k in steps[0]}
    assert evaluate(stacked) == row


def test_a_failed_rollout_scores_as_the_testbed_scores_a_failed_episode():
    infos = _velocity_rollout(WMRVelocityEnv(pattern=_commands()[:5]), _actions()[:5])[1:]
    infos[-1] = {**infos[-1], "failure": "the robot tipped over at step 5 (tilt 0.60 rad)"}
    row = evaluate(infos)
    assert row["failure"] == "the robot tipped over at step 5 (tilt 0.60 rad)"
    assert all(math.isnan(row[k]) for k in VELOCITY_METRICS)


def test_evaluate_refuses_what_is_not_one_rollout():
    infos = _velocity_rollout(WMRVelocityEnv(pattern=_commands()[:5]), _actions()[:5])
    with pytest.raises(ValueError, match="kind must be one of"):
        evaluate(infos, kind="posture")
    with pytest.raises(ValueError, match="'step' must run 0, 1"):
        evaluate(infos[1:] + infos[1:])  # two episodes run together
    with pytest.raises(ValueError, match="lacks \\['torque'"):
        evaluate([{k: v for k, v in i.items() if k != "torque"} for i in infos[1:]])
    with pytest.raises(ValueError, match="no steps"):
        evaluate(infos[:1])
    with pytest.raises(ValueError, match="needs the reference path"):
        evaluate(infos[1:], kind="drive")


def _steer(obs):
    """The planned step's speed and heading change as a command (tests/test_gym_env.py)."""
    return np.array([float(np.hypot(obs[0], obs[1])) / 1.0, obs[2] / 2.0], dtype=np.float32)


def test_a_path_rollout_scores_as_the_testbeds_drive():
    """WMR-Path-v0 cut at N steps by its time limit is `run_drive_episode` with that limit: the same drive row
    (cross-track, overshoot after the corner, torques, constraints, the failure's words)."""
    path = paths.right_turn()
    dt, v_ref, length = Plant().dt, 0.5, 6.0  # PlannerConfig().v_ref; the right turn's length (no arc-line)
    env = WMRPathEnv("right_turn", time_limit_factor=N * dt * v_ref / length)
    obs, info = env.reset(seed=0)
    infos = [info]
    while True:
        obs, _, terminated, truncated, info = env.step(_steer(obs))
        infos.append(info)
        if terminated or truncated:
            break
    assert truncated and len(infos) == N + 1
    row = evaluate(infos, kind="drive")  # the path from the reset's info
    assert math.isfinite(row["rms_cross_track_m"]) and row["max_cross_track_m"] >= row["rms_cross_track_m"] > 0
    assert row["max_cross_track_m"] < 0.5 and not row["reached_end"]  # on its way along the first leg
    assert row["failure"].startswith("did not reach the end of the path within")

    from wmr_sim.controllers.planner import Planner, PlannerConfig

    plant = Plant()
    ep = run_drive_episode(
        plant,
        default_velocity_loop(dt),
        PolicyPostureController(_steer, dt=dt),
        Planner(path, PlannerConfig(), dt=dt),
        start=paths.start_pose(path),
        time_limit_s=env._time_limit_s,
    )
    assert len(ep.pose) == N
    np.testing.assert_allclose(np.array([i["pose"] for i in infos[1:]]), ep.pose, rtol=0, atol=1e-12)
    expected = drive_row(ep, path)
    assert row.keys() == expected.keys()
    for k, v in expected.items():
        if isinstance(v, float):
            assert row[k] == pytest.approx(v, rel=1e-12, abs=1e-12, nan_ok=True), k
        else:
            assert row[k] == v, k
