"""Mismatches (`wmr_sim.plant.mismatches`): each built-in does what its docstring says, measured on the MuJoCo plant;
yours enter by name as controllers do; bad options and bad hooks are refused naming themselves."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from wmr_sim import registry
from wmr_sim.catalogue.build import make_plant
from wmr_sim.params import TABLE1
from wmr_sim.plant.config import MismatchFailed
from wmr_sim.plant.mujoco_plant import Plant, read_wheel_rates
from wmr_sim.settings import ConfigError, build


def plant_with(name: str, **opts) -> Plant:
    return make_plant(build({"plant": {"mismatches": [name]}, "mismatches": {name: opts}}))


def torques(n: int) -> np.ndarray:
    """A command that changes every step (so a delay or a lag shows), within the motors' limit."""
    k = np.arange(n)
    return np.stack([3.0 * np.sin(0.3 * k) + 1.0, 2.0 * np.cos(0.2 * k)], axis=1)


def applied(plant: Plant, cmds: np.ndarray) -> np.ndarray:
    out = []
    for t in cmds:
        plant.step(t)
        out.append(plant.applied_torques)
    return np.array(out)


def test_delay_applies_each_command_k_steps_late():
    cmds = torques(30)
    got = applied(plant_with("delay", steps=3), cmds)
    np.testing.assert_array_equal(got[:3], 0.0)
    np.testing.assert_allclose(got[3:], cmds[:-3], rtol=0, atol=1e-12)


def test_deadband_takes_its_width_off_each_torque():
    cmds = torques(30)
    got = applied(plant_with("deadband", torque=[0.5, 1.5]), cmds)
    want = np.sign(cmds) * np.maximum(np.abs(cmds) - [0.5, 1.5], 0.0)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_motor_lag_is_the_sampled_first_order_step_response():
    got = applied(plant_with("motor_lag", tau=0.1), np.full((20, 2), 4.0))
    n = np.arange(1, 21)
    want = 4.0 * (1.0 - np.exp(-0.02 * n / 0.1))  # T dτ/dt = u − τ from rest, sampled at Δ = 0.02 s
    np.testing.assert_allclose(got[:, 0], want, rtol=1e-12)


def test_torque_gain_scales_each_wheel():
    cmds = torques(10)
    np.testing.assert_allclose(applied(plant_with("torque_gain", left=0.8, right=1.1), cmds), cmds * [0.8, 1.1])


def test_saturation_acts_after_the_mismatch():
    got = applied(plant_with("torque_gain", left=2.0), np.full((2, 2), 30.0))
    assert tuple(got[-1]) == (40.0, 30.0)  # 60 N m asked of the left motor: it gives its 40 N m limit


def test_encoder_delay_reports_the_rates_of_k_steps_before():
    plant = plant_with("encoder_delay", steps=2)
    truth, seen = [], []
    for t in torques(20):
        plant.step(t)
        truth.append(read_wheel_rates(plant.data, plant.ids))
        seen.append(plant.wheel_rates())
    np.testing.assert_array_equal(seen[:2], 0.0)
    np.testing.assert_allclose(seen[2:], truth[:-2], rtol=0, atol=1e-12)


def test_unequal_wheels_turn_the_robot_as_their_radii_say():
    """Left tyre 5 % small: the true yaw rate is (r_r φ̇_r − r_l φ̇_l)/(2b), not the encoders' r(φ̇_r − φ̇_l)/(2b)."""
    plant = plant_with("wheel_radius", left=-0.05)
    gid = plant._wheel_geoms
    np.testing.assert_allclose(plant.model.geom_size[gid, 0], [0.95 * TABLE1.r, TABLE1.r], rtol=1e-12)
    for _ in range(100):
        plant.step((5.0, 5.0))
    wl, wr = read_wheel_rates(plant.data, plant.ids)
    r, b = TABLE1.r, TABLE1.b
    _, w_true = plant.true_velocity()
    # the rolling wheels barely slip (models/README.md: a stiff contact), so within 5 % of the kinematic rate
    assert w_true == pytest.approx((r * wr - 0.95 * r * wl) / (2 * b), rel=0.05)
    _, w_enc = plant.encoder_velocity()
    # equal torques push the small wheel harder (τ/r), so it spins faster: the encoders, with their one r, read a
    # right turn (φ̇_l > φ̇_r) while the robot turns left; the gap is r φ̇_l 0.05/(2b), ~0.13 rad/s here
    assert w_true > 0 > w_enc
    assert w_true - w_enc == pytest.approx(r * wl * 0.05 / (2 * b), rel=0.05)


def test_wheel_base_moves_the_wheels_and_the_encoders_keep_b():
    plant = plant_with("wheel_base", error=0.1)
    m = plant.model
    ys = [m.body_pos[m.jnt_bodyid[m.dof_jntid[d]], 1] for d in plant.ids.wheel_dof]
    np.testing.assert_allclose(ys, [1.1 * TABLE1.b, -1.1 * TABLE1.b], rtol=1e-12)
    for _ in range(60):
        plant.step((-4.0, 4.0))
    _, w_true = plant.true_velocity()
    _, w_enc = plant.encoder_velocity()
    assert w_enc == pytest.approx(1.1 * w_true, rel=0.05)  # the encoders divide by b, the wheels sit at 1.1 b


def test_bumps_stand_their_height_above_the_floor_and_rock_the_robot():
    plant = plant_with("terrain", kind="bumps", height=0.02, count=400, area=[0.3, 3.0, -0.6, 0.6])
    m = plant.model
    bumps = [i for i in range(m.ngeom) if (m.geom(i).name or "").startswith("terrain_bump_")]
    assert len(bumps) == 400
    tops = m.geom_pos[bumps, 2] + m.geom_size[bumps, 0]
    np.testing.assert_allclose(tops, 0.02, atol=1e-12)
    flat = Plant()
    tilt, tilt_flat = [], []
    for _ in range(150):
        for p, out in ((plant, tilt), (flat, tilt_flat)):
            p.step((6.0, 6.0))
            out.append(p.tilt())
    assert max(tilt_flat) < 1e-3 < max(tilt)  # bumps of 2 cm under 0.8 m of wheelbase: ~ 0.02/0.5 rad


def test_a_ramp_lifts_the_robot_by_its_rise():
    a, start, length = 0.1, 0.3, 1.0
    plant = plant_with("terrain", kind="ramp", angle=a, start=start, length=length)
    z0 = plant.data.qpos[plant.ids.root_qpos + 2]
    for _ in range(400):
        x = plant.true_pose()[0]
        on_top = start + length * math.cos(a) + 0.6 < x < start + length * math.cos(a) + length - 0.1
        if on_top:
            break
        plant.step((8.0, 8.0))
    assert on_top, plant.true_pose()
    rise = plant.data.qpos[plant.ids.root_qpos + 2] - z0
    assert rise == pytest.approx(length * math.sin(a), abs=0.01)  # the whole robot on the plateau


def test_a_heightfield_from_an_array(tmp_path):
    z = np.zeros((21, 21))
    z[10, :] = 1.0  # one ridge across x = center
    np.save(tmp_path / "ridge.npy", z)
    plant = plant_with("terrain", kind="heightfield", file=str(tmp_path / "ridge.npy"), height=0.03, center=[1.0, 0])
    assert plant.model.nhfield == 1 and plant.model.hfield_size[0][2] == 0.03
    with pytest.raises(ConfigError, match="mismatches.terrain.file"):
        plant_with("terrain", kind="heightfield", file=str(tmp_path / "none.npy"))


@pytest.mark.parametrize(
    ("name", "opts", "match"),
    [
        ("delay", {"steps": 11}, r"mismatches.delay.steps = 11 is outside the allowed range \[0, 10\]"),
        ("delay", {"steps": 1.5}, "mismatches.delay.steps must be an integer"),
        ("delay", {"step": 1}, r"mismatches.delay: unknown option\(s\) \['step'\]"),
        ("deadband", {"torque": [1, 2, 3]}, "mismatches.deadband.torque must be a number or a list of 2"),
        ("terrain", {"kind": "lava"}, "mismatches.terrain.kind must be one of"),
        ("nonesuch", {}, "unknown mismatch 'nonesuch'; known: delay, deadband"),
    ],
)
def test_bad_options_are_refused_naming_them(name, opts, match):
    with pytest.raises(ConfigError, match=match):
        registry.check_settings(build({"plant": {"mismatches": [name]}, "mismatches": {name: opts}}))


USER = """
import numpy as np

class Scale:
    def __init__(self, k):
        self.k = k
        self.resets = []

    def reset(self, rng):
        self.resets.append(rng.random())

    def actuate(self, t):
        return self.k * t

def make(ctx):
    return Scale(float(ctx.options.get("k", 0.5)))

class Wrong:
    def sense(self, rates):
        return rates[:1]

def wrong(ctx):
    return Wrong()

def boom(ctx):
    class Boom:
        def actuate(self, t):
            raise RuntimeError("my bug")
    return Boom()
"""


def test_a_mismatch_of_yours_by_file_name_with_its_options(tmp_path):
    f = tmp_path / "mine.py"
    f.write_text(USER)
    name = f"{f}:make"
    plant = make_plant(build({"plant": {"mismatches": [name, "delay"]}, "mismatches": {name: {"k": 0.25}}}))
    (_, mine), (_, late) = plant.mismatches
    got = applied(plant, np.full((3, 2), 4.0))
    np.testing.assert_allclose(got, [[0, 0], [1, 1], [1, 1]])  # scaled first, then a step late: list order
    plant.reset(seed=7)
    again = make_plant(build({"plant": {"mismatches": [name]}}))
    again.reset(seed=7)
    assert mine.resets[-1] == again.mismatches[0][1].resets[-1]  # its stream from the reset seed


def test_a_registered_mismatch_and_one_with_no_hook():
    registry.register_mismatch("halve_test", lambda ctx: type("H", (), {"actuate": lambda self, t: t / 2})())
    got = applied(plant_with("halve_test"), np.full((1, 2), 4.0))
    np.testing.assert_allclose(got, [[2.0, 2.0]])
    registry.register_mismatch("nothing_test", lambda ctx: object())
    with pytest.raises(registry.ControllerError, match="none of edit"):
        plant_with("nothing_test")


@pytest.mark.parametrize(
    ("factory", "match"),
    [("wrong", "sense\\(\\) must return two finite numbers"), ("boom", "actuate\\(\\) raised RuntimeError: my bug")],
)
def test_a_bad_hook_fails_naming_the_mismatch_and_the_hook(tmp_path, factory, match):
    f = tmp_path / "mine.py"
    f.write_text(USER)
    with pytest.raises(MismatchFailed, match=f"mismatch '.*mine.py:{factory}': {match}"):
        plant = make_plant(build({"plant": {"mismatches": [f"{f}:{factory}"]}}))
        for _ in range(3):
            plant.step((1.0, 1.0))
            plant.wheel_rates()


@pytest.mark.slow
def test_the_command_line_refuses_bad_options_and_names_a_failing_mismatch(tmp_path):
    (tmp_path / "mine.py").write_text(USER)
    (tmp_path / "bad.toml").write_text('[plant]\nmismatches = ["delay"]\n[mismatches.delay]\nsteps = -1\n')
    (tmp_path / "boom.toml").write_text('[plant]\nmismatches = ["mine.py:boom"]\n')

    def wmr(*args):
        return subprocess.run(
            [sys.executable, "-m", "wmr_sim", "velocity-test", "--loop", "pi", *args],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=300,
        )

    bad = wmr("--config", "bad.toml", "--out", "a")
    assert bad.returncode == 2 and "mismatches.delay.steps = -1 is outside" in bad.stderr
    assert not (tmp_path / "a").exists()
    boom = wmr("--config", "boom.toml", "--out", "b")
    assert boom.returncode == 1
    assert "mismatch 'mine.py:boom': actuate() raised RuntimeError: my bug" in boom.stderr


def test_no_mismatch_is_the_plant_of_before_bit_for_bit():
    plain, routed = Plant(), make_plant(build({}))
    assert routed.mismatches == () and not routed._actuate and not routed._sense
    for t in torques(50):
        plain.step(t)
        routed.step(t)
    np.testing.assert_array_equal(plain.data.qpos, routed.data.qpos)


def test_the_guide_lists_every_built_in_mismatch():
    from pathlib import Path

    from wmr_sim.catalogue import MISMATCHES

    guide = (Path(__file__).resolve().parent.parent / "docs" / "guide.md").read_text(encoding="utf-8")
    for m in MISMATCHES:
        assert f"| `{m.name}` | {m.models} | {m.options} | {m.effect} |" in guide, m.name
    assert set(registry.mismatch_names()) >= {m.name for m in MISMATCHES}


@pytest.mark.slow
def test_in_a_sweep_a_failing_mismatch_fails_its_own_rows_and_the_others_stay(tmp_path):
    import csv

    (tmp_path / "mine.py").write_text(USER)
    (tmp_path / "s.toml").write_text(
        '[sweep]\nname = "boom"\ncontrollers = ["lqr"]\nexperiments = ["eq28"]\nseeds = [0]\n'
        '[[axis]]\nfield = "plant.mismatches"\nvalues = [[], ["mine.py:boom"], ["delay"]]\n'
    )
    out = subprocess.run(
        [sys.executable, "-m", "wmr_sim", "sweep", "--config", "s.toml", "--workers", "1", "--out", "d", "--quiet"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode in (0, 1), out.stderr
    rows = {r["value_label"]: r for r in csv.DictReader((tmp_path / "d" / "results.csv").open())}
    assert rows["[]"]["status"] == rows['["delay"]']["status"] == "ok"
    boom = rows['["mine.py:boom"]']
    assert boom["status"] != "ok" and "mismatch 'mine.py:boom': actuate() raised RuntimeError: my bug" in boom["error"]


def test_the_gym_environments_drive_a_plant_with_its_mismatches():
    import functools

    gym_env = pytest.importorskip("wmr_sim.envs.gym_env")
    settings = build({"plant": {"mismatches": ["delay"]}, "mismatches": {"delay": {"steps": 2}}})
    env = gym_env.WMRVelocityEnv(plant_config=functools.partial(make_plant, settings))
    env.reset(seed=0)
    assert [n for n, _ in env.plant.mismatches] == ["delay"]
    seen = []
    for _ in range(3):
        env.step(np.array([0.5, 0.5], dtype=np.float32))
        seen.append(env.plant.applied_torques)
    assert seen[0] == seen[1] == (0.0, 0.0) and seen[2][0] > 0  # the action reaches the motors two steps late
    with pytest.raises(TypeError, match="must make a MuJoCo Plant"):
        gym_env.WMRVelocityEnv(plant_config=lambda: object())
