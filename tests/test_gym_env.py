"""The Gymnasium environment WMR-Velocity-v0 (the optional `rl` extra, installed by `make test`)."""

import gymnasium as gym
import numpy as np
import pytest
from conftest import fresh_python
from gymnasium.utils.env_checker import check_env

import wmr_sim.envs.gym_env  # noqa: F401  (imports gymnasium: the ids are registered then)
from wmr_sim.tasks.commands import supervised_drive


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


# ------------------------------------------------------------------------------ Gymnasium conventions
def test_make_after_import_wmr_sim_alone():
    """Nothing imports wmr_sim.envs.gym_env: `import wmr_sim`, before or after gymnasium, registers the ids."""
    for order in ("gymnasium, wmr_sim", "wmr_sim, gymnasium"):
        code = f"import {order}\nfor i in ('WMR-Velocity-v0', 'WMR-Path-v0'): print(gymnasium.make(i).spec.id)"
        code += "\nprint(gymnasium.spec('WMR-Velocity-v0').max_episode_steps)"
        assert fresh_python(code).split() == ["WMR-Velocity-v0", "WMR-Path-v0", "1000"], order


def test_rgb_array_render_shows_the_robot_from_the_chase_camera():
    env = gym.make("WMR-Velocity-v0", render_mode="rgb_array", width=160, height=120)
    assert env.metadata["render_fps"] == 50  # 1 / Δ
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    # the chassis (rgba 0.2 0.45 0.75, lit: bright blue, unlike the dark checkered floor) fills the middle
    body = (img[..., 2] > 170) & (img[..., 0] < 90)
    assert body[30:90, 30:130].sum() > 200 and body[:15].sum() == 0, body.sum()
    a = img.copy()
    for _ in range(25):
        env.step(np.array([1.0, 1.0], dtype=np.float32))
    assert env.render().shape == a.shape
    env.close()


def test_bad_render_modes_are_refused():
    import os

    with pytest.raises(ValueError, match="render_mode must be None or one of"):
        gym.make("WMR-Velocity-v0", render_mode="ascii")
    if not os.environ.get("DISPLAY"):
        with pytest.raises(ValueError, match="needs a display"):
            gym.make("WMR-Velocity-v0", render_mode="human")


def test_reset_seed_seeds_the_plants_faults():
    from wmr_sim.plant.mujoco_plant import PlantConfig

    def obs(seed, episodes=1):
        env = gym.make("WMR-Velocity-v0", plant_config=PlantConfig(encoder_noise=0.05, encoder_dropout=0.1))
        out = []
        for k in range(episodes):
            o, _ = env.reset(seed=seed if k == 0 else None)
            out.append(o)
            for _ in range(10):
                out.append(env.step(np.zeros(2, dtype=np.float32))[0])
        return np.array(out)

    np.testing.assert_array_equal(obs(3), obs(3))  # the same seed, the same noise
    assert not np.array_equal(obs(3), obs(4))
    two = obs(3, episodes=2)
    assert not np.array_equal(two[:11], two[11:])  # a reset without a seed draws new faults ...
    np.testing.assert_array_equal(two, obs(3, episodes=2))  # ... from the seeded stream


# ------------------------------------------------------------------------------------------ WMR-Path-v0
def test_path_env_passes_the_checkers():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make("WMR-Path-v0")
    check_env(env.unwrapped)
    sb3_check_env(env.unwrapped)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (9,) and env.action_space.shape == (2,)


def _steer(obs):
    """A scripted policy from the observation alone: the planned step's speed and heading change (what the
    planner asks for, as a command) — a crude posture controller, enough to show the task is well posed."""
    v = float(np.hypot(obs[0], obs[1]))
    return np.array([v / 1.0, obs[2] / 2.0], dtype=np.float32)  # (V_SCALE, W_SCALE)


def test_path_env_rewards_progress_and_a_sensible_policy_reaches_the_end():
    from wmr_sim.envs.evaluate import evaluate

    env = gym.make("WMR-Path-v0", path="right_turn")
    obs, info = env.reset(seed=0)
    total, infos = 0.0, [info]
    for _ in range(2000):
        obs, r, terminated, truncated, info = env.step(_steer(obs))
        infos.append(info)
        total += r
        if terminated or truncated:
            break
    assert terminated and info["reached_end"] and total > 300  # ~1 per step of progress at v_ref
    row = evaluate(infos, kind="drive")  # the testbed's drive metrics of the rollout
    assert row["reached_end"] and "failure" not in row
    assert row["completion_s"] == pytest.approx((len(infos) - 1) * 0.02)  # the steps it took × Δ
    assert 0 < row["rms_cross_track_m"] <= row["max_cross_track_m"] < 0.5 and row["overshoot_m"] >= 0.0
    # standing still earns nothing and is truncated at the time limit
    obs, _ = env.reset(seed=0)
    rewards = [env.step(np.zeros(2, dtype=np.float32))[1] for _ in range(50)]
    assert abs(sum(rewards)) < 1.0


@pytest.mark.parametrize(
    ("observation", "action"), [("displacements", "command"), ("path", "command"), ("path", "residual")]
)
def test_a_path_policy_drives_the_same_as_a_posture_controller_in_a_drive_episode(observation, action):
    """`PolicyPostureController` sees what the environment's observation shows: the same policy, the same loop
    and plant give the same trajectory in the environment and in `wmr_sim.tasks.episodes.run_drive_episode` (with
    the "path" observation too, the path frame from the drive's context; the policy reads the path features)."""
    from wmr_sim.controllers.planner import Planner, PlannerConfig

    from wmr_sim.envs.gym_path import PolicyPostureController, WMRPathEnv, default_velocity_loop
    from wmr_sim.plant.mujoco_plant import Plant
    from wmr_sim.tasks import paths
    from wmr_sim.tasks.episodes import run_drive_episode

    def policy(obs):  # with the path features: steer back toward the path as well
        a = _steer(obs)
        if observation == "path":
            assert obs.shape == (14,)
            a[1] -= 0.2 * obs[9] + 0.5 * obs[10]
        return a if action == "command" else 0.1 * a  # "residual": a correction of the planned command

    env = WMRPathEnv("right_turn", observation=observation, action=action)
    obs, _ = env.reset(seed=0)
    poses = [env.plant.true_pose()]
    for _ in range(200):
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        poses.append(env.plant.true_pose())
    plant = Plant()
    ep = run_drive_episode(
        plant,
        default_velocity_loop(plant.dt),
        PolicyPostureController(policy, dt=plant.dt, observation=observation, action=action),
        Planner(paths.right_turn(), PlannerConfig(), dt=plant.dt),
        start=paths.start_pose(paths.right_turn()),
        time_limit_s=200 * plant.dt,
    )
    np.testing.assert_allclose(ep.pose[:200], np.array(poses)[:200], atol=1e-12)


def test_path_features_are_the_robots_place_in_the_path_frame():
    """Signed lateral offset (left positive, in CT_SCALE), heading error and the curvature ahead: on a straight line
    and on a circle of radius 2 m turning left (κ = 0.5 /m; a polyline of 1 mm chords, so to 1e-3)."""
    from wmr_sim.controllers.planner import Polyline

    from wmr_sim.envs.gym_path import CT_SCALE, path_features

    line = Polyline(np.array([[0.0, 0.0], [5.0, 0.0]]))
    f = path_features(line, 1.0, (1.0, 0.05, 0.1))
    np.testing.assert_allclose(f, [0.05 / CT_SCALE, 0.1, 0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(path_features(line, 1.0, (1.0, -0.02, -0.3))[:2], [-0.02 / CT_SCALE, -0.3])
    t = np.arange(0.0, 3.0, 0.0005)  # angle: arc length 2 t
    circle = Polyline(np.column_stack([2.0 * np.sin(t), 2.0 - 2.0 * np.cos(t)]))
    s = 1.0  # at angle 0.5, heading 0.5 rad
    p = circle.point_at(s)
    f = path_features(circle, s, (p[0], p[1], 0.5))
    np.testing.assert_allclose(f[:2], [0.0, 0.0], atol=1e-3)
    np.testing.assert_allclose(f[2:], [0.5, 0.5, 0.5], atol=1e-2)


def test_the_plan_reward_is_one_at_the_planned_pose_and_halves_at_its_scales():
    from wmr_sim.envs.gym_path import CT_SCALE, PLAN_SCALE, WMRPathEnv, plan_reward

    planned = (1.0, 2.0, 0.3)
    assert plan_reward(planned, planned) == 1.0
    assert plan_reward((1.0 + PLAN_SCALE[0], 2.0, 0.3), planned) == pytest.approx(0.75)
    assert plan_reward((1.0, 2.0, 0.3 - PLAN_SCALE[1]), planned) == pytest.approx(0.75)
    assert plan_reward((1.5, 2.5, 0.3 + np.pi), planned) < 1e-6
    env = WMRPathEnv("right_turn", reward="plan")
    obs, _ = env.reset(seed=0)
    rewards = []
    for _ in range(100):
        obs, r, *_ = env.step(_steer(obs))
        rewards.append(r)
    assert 0.0 < min(rewards) and max(rewards) <= 1.0
    # "plan_track": the same plan reward, less the cross-track error in units of CT_SCALE (capped at 1); the same
    # actions give the same drive, so the difference is that term alone
    # ("plan_near": plus 1 − it instead)
    track = WMRPathEnv("right_turn", reward="plan_track")
    obs, _ = track.reset(seed=0)
    off, near = WMRPathEnv("right_turn", reward="plan"), WMRPathEnv("right_turn", reward="plan_near")
    off.reset(seed=0)
    near.reset(seed=0)
    for k in range(100):
        a = _steer(obs) + np.array([0.0, 0.5 if k < 30 else 0.0])  # turned off the path at first
        obs, r, *_, info = track.step(a)
        r_plan, r_near = off.step(a)[1], near.step(a)[1]
        assert r == pytest.approx(r_plan - min(1.0, info["cross_track"] / CT_SCALE), abs=1e-12)
        assert r_near == pytest.approx(r + 1.0, abs=1e-12) and r_near >= 0.0
    assert info["cross_track"] > 0.01  # the term was felt
    with pytest.raises(ValueError, match="reward must be one of"):
        WMRPathEnv("right_turn", reward="speed")
    with pytest.raises(ValueError, match="observation must be one of"):
        WMRPathEnv("right_turn", observation="pixels")


def test_a_residual_action_corrects_the_planned_command():
    """action "residual": a zero action drives the planned step's command (`planned_command`), step for step as the
    plain action that commands it; an action is added to it, clipped; bad names are refused."""
    from wmr_sim.envs.gym_path import V_SCALE, W_SCALE, WMRPathEnv, planned_command

    res, plain = WMRPathEnv("right_turn", action="residual"), WMRPathEnv("right_turn")
    obs_r, _ = res.reset(seed=0)
    obs_p, _ = plain.reset(seed=0)
    for _ in range(60):
        obs_r, _, _, _, info_r = res.step(np.zeros(2))
        obs_p, _, _, _, info_p = plain.step(planned_command(obs_p))
        np.testing.assert_array_equal(info_r["R_d"], info_p["R_d"])
        np.testing.assert_array_equal(obs_r, obs_p)
    base = planned_command(obs_r)
    _, _, _, _, info = res.step(np.array([0.1, -0.2]))
    np.testing.assert_allclose(info["R_d"], np.clip(base + [0.1, -0.2], -1, 1) * [V_SCALE, W_SCALE], rtol=1e-12)
    with pytest.raises(ValueError, match="action must be one of"):
        WMRPathEnv("right_turn", action="torque")


# ---------------------------------------------------------------------------- ground truth in `info`
STATE_KEYS = {"R_d": (2,), "R_meas": (2,), "R_true": (2,), "pose": (3,), "pose_odom": (3,)}
TORQUE_KEYS = {"torque": (2,), "torque_requested": (2,)}


def test_velocity_info_carries_the_ground_truth_of_the_row():
    from wmr_sim.envs.gym_env import WMRVelocityEnv

    env = WMRVelocityEnv(action_scale=80.0)  # action 1 asks for 80 N m: beyond the motors' 40 N m
    obs, info = env.reset(seed=0)
    for key, shape in {**STATE_KEYS, **TORQUE_KEYS}.items():
        assert info[key].shape == shape and info[key].dtype == np.float64, key
    assert info["step"] == 0 and np.isnan(info["torque"]).all()  # nothing applied yet
    np.testing.assert_array_equal(info["R_d"], supervised_drive()[0])
    np.testing.assert_array_equal(info["R_meas"], obs[:2])  # the reading the first action answers
    np.testing.assert_allclose(info["pose"], [0.0, 0.0, 0.0], atol=1e-12)  # at rest at the origin
    prev_obs = obs
    for n in range(3):
        obs, _, _, _, info = env.step(np.array([1.0, -0.25], dtype=np.float32))
        assert info["step"] == n and info["dt"] == env.plant.dt
        np.testing.assert_array_equal(info["R_d"], supervised_drive()[n])
        np.testing.assert_array_equal(info["R_meas"], prev_obs[:2])  # measured at n, before the step
        np.testing.assert_array_equal(info["torque_requested"], [80.0, -20.0])
        np.testing.assert_array_equal(info["torque"], [40.0, -20.0])  # saturated at the limit
        assert info["failure"] == "" and info["plant_warning"] is False and "utility" in info
        prev_obs = obs
    # R_true and pose of row n are the state before step n: the next row's are the state after it
    v_after, pose_after = env.plant.true_velocity(), env.plant.true_pose()
    _, _, _, _, nxt = env.step(np.zeros(2, dtype=np.float32))
    np.testing.assert_array_equal(nxt["R_true"], v_after)
    np.testing.assert_array_equal(nxt["pose"], pose_after)
    assert nxt["pose"][0] > 0.0  # 3 steps of a forward torque moved P forward


def test_path_info_carries_the_ground_truth_of_the_row():
    from wmr_sim.envs.gym_path import WMRPathEnv

    env = WMRPathEnv("right_turn")
    obs, info = env.reset(seed=0)
    assert info["step"] == 0 and np.isnan(info["R_d"]).all() and np.isnan(info["torque"]).all()
    np.testing.assert_array_equal(info["path"], paths_right_turn())
    pose0 = info["pose_odom"]
    for n in range(3):
        obs, _, _, _, info = env.step(np.array([0.4, 0.1], dtype=np.float32))
        for key, shape in {**STATE_KEYS, **TORQUE_KEYS, "planned": (2, 3), "target": (2,)}.items():
            assert info[key].shape == shape and info[key].dtype == np.float64, key
        assert info["step"] == n and info["failure"] == ""
        np.testing.assert_allclose(info["R_d"], [0.4, 0.2], rtol=1e-7)  # (a₀ V_SCALE, a₁ W_SCALE), float32 actions
        assert np.isfinite(info["torque"]).all() and np.abs(info["torque"]).max() <= 40.0
    np.testing.assert_array_equal(pose0, [0.0, 0.0, 0.0])


def paths_right_turn():
    from wmr_sim.tasks import paths

    return paths.right_turn()


def test_a_custom_pattern_array_drives_its_commands():
    cmds = np.column_stack([np.linspace(0.0, 0.3, 20), np.full(20, -0.5)])
    env = gym.make("WMR-Velocity-v0", pattern=cmds)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs[2:], cmds[0])
    for n in range(20):
        obs, _, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        np.testing.assert_array_equal(info["R_d"], cmds[n])
        assert truncated == (n == 19) and not terminated
    cmds[:] = 9.0  # the environment keeps its own copy
    assert env.unwrapped.commands[0, 0] == 0.0
    # a list of rows is an array too
    assert gym.make("WMR-Velocity-v0", pattern=[[0.1, 0.0]] * 3).unwrapped.commands.shape == (3, 2)


@pytest.mark.parametrize(
    "bad",
    [
        "eq99",
        np.zeros((10, 3)),
        np.zeros(10),
        np.zeros((0, 2)),
        np.array([[0.1, 0.0], [np.nan, 0.0]]),
        np.array([[0.1, np.inf]]),
        [["a", "b"]],
        {"v": 1.0},
    ],
)
def test_a_bad_pattern_is_refused_naming_the_allowed_forms(bad):
    from wmr_sim.envs.gym_env import WMRVelocityEnv

    with pytest.raises(ValueError, match=r"pattern must be one of \['eq27', 'eq28'\] or a finite \(N, 2\) array"):
        WMRVelocityEnv(pattern=bad)


# ------------------------------------------------------------------------------- bad input to `step`
def _short_env(kind):
    """A fresh, short environment: WMR-Velocity-v0 over 3 commands, or WMR-Path-v0 with a 6-step time limit."""
    from wmr_sim.envs.gym_env import WMRVelocityEnv
    from wmr_sim.envs.gym_path import WMRPathEnv

    if kind == "velocity":
        return WMRVelocityEnv(pattern=np.full((3, 2), 0.1))
    return WMRPathEnv("right_turn", time_limit_factor=0.01)


ENV_KINDS = ("velocity", "path")
ALLOWED = r"action must be a finite array of shape \(2,\) \(the action space: values in \[-1, 1\]"


@pytest.mark.parametrize("kind", ENV_KINDS)
@pytest.mark.parametrize(
    ("bad", "got"),
    [
        (np.zeros(3), r"got shape \(3,\): \[0.0, 0.0, 0.0\]"),  # no longer a silently ignored third entry
        (np.zeros(1), r"got shape \(1,\)"),
        (np.zeros((2, 2)), r"got shape \(2, 2\)"),
        (0.5, r"got shape \(\): 0.5"),
        ([np.nan, 0.0], r"got non-finite values \[nan, 0.0\]"),
        ((0.0, -np.inf), r"got non-finite values \[0.0, -inf\]"),
        ("ab", r"got str 'ab'"),
    ],
    ids=["shape3", "shape1", "shape2x2", "scalar", "nan", "inf", "str"],
)
def test_a_bad_action_is_refused_naming_the_allowed_shape_and_range(kind, bad, got):
    env = _short_env(kind)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=f"{ALLOWED}.*, {got}"):
        env.step(bad)
    assert env.step(np.zeros(2))[4]["step"] == 0  # the refused action took no step


@pytest.mark.parametrize("kind", ENV_KINDS)
def test_an_action_of_any_array_like_form_steps_as_a_float64_array(kind):
    def rollout(form, actions):
        env = _short_env(kind)
        out = [env.reset(seed=0)]
        out += [env.step(form(a)) for a in actions]
        return out

    actions = [[0.5, -0.25], [0.75, 0.125], [-1.0, 1.0]]  # exact in float32
    ref = rollout(lambda a: np.array(a, dtype=np.float64), actions)
    for form in (list, tuple, lambda a: np.array(a, dtype=np.float32)):
        np.testing.assert_equal(rollout(form, actions), ref)
    # finite values beyond ±1 are clipped to it, as before
    np.testing.assert_equal(
        rollout(np.array, [[1.5, -3.0], [0.75, 0.125], [-7.0, 2.0]]), rollout(np.array, [[1.0, -1.0], *actions[1:]])
    )


@pytest.mark.parametrize("kind", ENV_KINDS)
def test_a_step_after_the_episode_ended_or_before_reset_is_refused(kind):
    env = _short_env(kind)
    with pytest.raises(RuntimeError, match=r"step\(\) was called before reset\(\): call reset\(\) before step\(\)"):
        env.step(np.zeros(2))
    env.reset(seed=0)
    n = 3 if kind == "velocity" else 6
    for k in range(n):
        _, _, terminated, truncated, _ = env.step(np.zeros(2))
        assert truncated == (k == n - 1) and not terminated
    msg = rf"the episode ended \(truncated\) at step {n}: call reset\(\) before step\(\)"
    with pytest.raises(RuntimeError, match=msg):
        env.step(np.zeros(2))
    # a terminated episode (tipped over) too; a reset starts a new one
    env.reset(seed=0)
    env.plant.tilt = lambda: 1.0  # past TIP_ANGLE
    assert env.step(np.zeros(2))[2]
    with pytest.raises(RuntimeError, match=r"the episode ended \(terminated\) at step 1: call reset\(\)"):
        env.step(np.zeros(2))
    del env.plant.tilt
    env.reset(seed=0)
    assert env.step(np.zeros(2))[4]["step"] == 0


def test_a_path_array_is_checked_as_a_path_file_is():
    from wmr_sim.envs.gym_path import WMRPathEnv

    for bad, needle in (
        ([[0.0, 0.0], [1e12, 0.0]], "10000 m"),
        ([[0.0, 0.0], [0.001, 0.0]], "0.1 m"),
        ([[0.0]], r"\(N, 2\) array .* shape \(1, 1\)"),  # the message names the shape it needs and got
    ):
        with pytest.raises(ValueError, match=needle):
            WMRPathEnv(path=np.array(bad))
