"""wmr_sim.plant.mujoco_plant.Plant: drive directions, sensors, determinism, settings and input checking."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import encoder_vs_truth

from wmr_sim.params import TABLE1
from wmr_sim.plant.model_file import ModelFileError
from wmr_sim.plant.mujoco_plant import Plant, PlantConfig

FRICTIONLESS = dict(wheel_damping=0.0, wheel_frictionloss=0.0, caster_swivel_damping=0.0, caster_wheel_damping=0.0)
G = 9.81


@pytest.fixture(scope="module")
def plant() -> Plant:
    return Plant()


def _drive(plant: Plant, torques, n: int) -> None:
    for _ in range(n):
        plant.step(torques)


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


# ----------------------------------------------------------------------------------- drive direction
def test_equal_torques_drive_straight_from_any_pose(plant):
    x0, y0, th0 = 1.0, -2.0, 0.7
    plant.reset((x0, y0, th0))
    assert plant.true_pose() == pytest.approx((x0, y0, th0), abs=1e-9)
    _drive(plant, (5.0, 5.0), int(round(3.0 / plant.dt)))
    x, y, th = plant.true_pose()
    along = (x - x0) * math.cos(th0) + (y - y0) * math.sin(th0)
    lateral = -(x - x0) * math.sin(th0) + (y - y0) * math.cos(th0)
    assert along > 2.0  # ~2.9 m in 3 s at a = 2τ/(r M11) = 0.66 m/s^2
    assert abs(_wrap(th - th0)) < 1e-3
    assert abs(lateral) < 1e-3
    v, w = plant.true_velocity()
    assert v > 0 and abs(w) < 1e-3


def test_positive_torques_drive_forward_at_the_rate_eq7_predicts():
    """From rest with ω = 0, eq. (7) gives v̇ = (τ_l + τ_r) / (r M11): no friction, no C term."""
    p = Plant(PlantConfig(**FRICTIONLESS))
    tau, t = 5.0, 1.0
    _drive(p, (tau, tau), int(round(t / p.dt)))
    v, w = p.true_velocity()
    # 1 %: what eq. (7) leaves out here is the caster wheels' spin inertia, 2 x 0.000375 / 0.05² = 0.3 kg
    # of 120.5 kg (0.25 %, measured 0.25 % slow), and contact creep (~1e-4)
    assert v == pytest.approx(2 * tau / (TABLE1.r * TABLE1.M11) * t, rel=0.01)
    assert p.true_pose()[0] > 0
    p.reset()
    _drive(p, (-tau, -tau), 10)
    assert p.true_velocity()[0] < 0


def test_opposite_torques_turn_left_when_the_right_wheel_drives_forward(plant):
    n = int(round(0.5 / plant.dt))
    plant.reset()
    _drive(plant, (-5.0, 5.0), n)
    v_left, w_left = plant.true_velocity()
    th_left = plant.true_pose()[2]
    plant.reset()
    _drive(plant, (5.0, -5.0), n)
    v_right, w_right = plant.true_velocity()
    assert w_left > 0.1 and th_left > 0
    assert w_right < -0.1 and plant.true_pose()[2] < 0
    # the robot is mirror-symmetric: the two turns are mirror images (to round-off of the solver)
    assert w_right == pytest.approx(-w_left, rel=1e-6)
    assert v_right == pytest.approx(v_left, rel=1e-6, abs=1e-9)
    # and P does not spin in place: the CoM d ahead of P pulls it forward (m_c d ω² term of eq. (7))
    assert v_left > 0


# -------------------------------------------------------------------------------------------- sensors
def test_encoder_velocity_matches_ground_truth(plant):
    """Encoders see r φ̇; the ground rolls under the contact point at (r − δ) φ̇ plus creep.

    δ, the contact penetration, is ~3e-6 m at rest (δ/r ~ 3e-5); the stiff contact (solref 0.004,
    impratio 10) keeps traction creep to ~1e-4 m/s of rim speed at these torques (measured over this
    drive: max 9e-5 m/s in v, 2.4e-4 rad/s in ω). Tolerance: 5e-4 m/s of rim-speed difference per
    wheel, i.e. 5e-4 m/s in v and ~2e-3 rad/s in ω (5e-4 / b, doubled for the two wheels slipping in
    opposite senses), 5-8x the measured worst case and 0.2 % of the speeds reached.
    """
    err_v, err_w, speed_v, speed_w = encoder_vs_truth(plant, b=TABLE1.b, torque=2.0)
    assert speed_v > 0.1 and speed_w > 0.5  # it really drove and turned
    assert err_v < 5e-4
    assert err_w < 2e-3


def test_encoder_velocity_formula(plant):
    plant.reset()
    _drive(plant, (3.0, 6.0), 10)
    wl, wr = plant.wheel_rates()
    v, w = plant.encoder_velocity()
    r, b = TABLE1.r, TABLE1.b
    assert v == pytest.approx(r * (wr + wl) / 2, rel=1e-12)
    assert w == pytest.approx(r * (wr - wl) / (2 * b), rel=1e-12)
    assert wr > wl > 0


def test_odometry_tracks_the_true_pose_over_a_short_drive(plant):
    """Dead reckoning from the encoders: exact for constant-curvature arcs, so only slip separates it."""
    pose0 = (0.5, -0.3, 2.0)
    plant.reset(pose0)
    assert plant.odometry_pose() == pytest.approx(pose0)
    n = int(round(2.0 / plant.dt))
    for k in range(n):  # accelerate, then curve left, then curve right
        plant.step((8.0, 8.0) if k < n // 3 else (2.0, 6.0) if k < 2 * n // 3 else (6.0, 1.0))
    x, y, th = plant.true_pose()
    xo, yo, tho = plant.odometry_pose()
    travelled = math.hypot(x - pose0[0], y - pose0[1])
    assert travelled > 0.5
    assert math.hypot(x - xo, y - yo) < 0.01  # 1 cm after 2 s (measured ~1e-4 m)
    assert abs(_wrap(th - tho)) < 0.01


# ---------------------------------------------------------------------------------------- determinism
def _qpos_trajectory(plant: Plant, torques) -> np.ndarray:
    plant.reset((0.2, 0.1, 0.3))
    out = []
    for u in torques:
        plant.step(u)
        out.append(plant.data.qpos.copy())
    return np.array(out)


def test_reset_is_deterministic_within_and_across_instances(plant):
    torques = np.random.default_rng(7).uniform(-20.0, 20.0, size=(100, 2))
    first = _qpos_trajectory(plant, torques)
    _drive(plant, (30.0, -10.0), 20)  # disturb the state in between
    second = _qpos_trajectory(plant, torques)
    third = _qpos_trajectory(Plant(), torques)
    np.testing.assert_array_equal(first, second)  # bit-identical, not merely close
    np.testing.assert_array_equal(first, third)
    assert plant.n_steps == 100 and plant.time == pytest.approx(100 * plant.dt)


def test_reset_clears_time_odometry_and_applied_torques(plant):
    _drive(plant, (10.0, 12.0), 5)
    plant.reset((1.0, 2.0, 3.0))
    assert plant.time == 0.0 and plant.n_steps == 0
    np.testing.assert_array_equal(plant.applied_torques, (0.0, 0.0))
    assert plant.odometry_pose() == (1.0, 2.0, 3.0)
    assert plant.true_velocity() == (0.0, 0.0) and plant.wheel_rates() == (0.0, 0.0)


def test_robot_at_rest_stays_at_rest(plant):
    """Reset starts at a settled equilibrium: with zero torque nothing moves (beyond round-off)."""
    plant.reset()
    _drive(plant, (0.0, 0.0), 50)
    x, y, th = plant.true_pose()
    assert abs(x) < 1e-6 and abs(y) < 1e-6 and abs(th) < 1e-6
    assert plant.warnings() == {}


# ------------------------------------------------------------------------------------ PlantConfig
def test_wheel_damping_lowers_the_speed_reached():
    """Viscous bearing damping c per wheel: v → v∞ (1 − e^{−t/T}), v∞ = (τ − τ_f) r / c, T = M11 r² / (2c)."""
    tau, t, c, tau_f = 5.0, 2.0, 2.0, PlantConfig().wheel_frictionloss
    n = int(round(t / 0.02))
    speeds = {}
    for damping in (0.0, c):
        p = Plant(PlantConfig(wheel_damping=damping))
        _drive(p, (tau, tau), n)
        speeds[damping] = p.true_velocity()[0]
    r, M11 = TABLE1.r, TABLE1.M11
    v_inf, T = (tau - tau_f) * r / c, M11 * r**2 / (2 * c)
    assert speeds[0.0] > 1.2  # undamped: ~1.3 m/s, still accelerating
    # 2 %: caster rolling losses and contact creep are ~1e-3; measured 0.3 % off
    assert speeds[c] == pytest.approx(v_inf * (1 - math.exp(-t / T)), rel=0.02)


def test_slope_makes_a_robot_at_rest_roll_downhill_toward_minus_x():
    """Floor rising toward +x: gravity along the floor is −g sin(s) x̂; eq. (1) gives a = m g sin(s) / M11."""
    s, t = 0.1, 1.0
    n = int(round(t / 0.02))
    for slope, sign in ((s, -1.0), (-s, +1.0)):
        p = Plant(PlantConfig(slope=slope, **FRICTIONLESS))
        _drive(p, (0.0, 0.0), n)
        v, w = p.true_velocity()
        x, y, _ = p.true_pose()
        assert sign * x > 0.3 and sign * v > 0
        assert abs(y) < 1e-3
        # 3 %: the caster wheels' unmodelled spin inertia makes it 0.25 % slow (measured), creep ~1e-4
        assert v == pytest.approx(sign * TABLE1.m * G * math.sin(s) / TABLE1.M11 * t, rel=0.03)
    np.testing.assert_allclose(p.model.opt.gravity, (G * math.sin(s), 0.0, -G * math.cos(s)))


def test_payload_mass_raises_total_mass_and_slows_acceleration():
    mp = 20.0
    light = Plant(PlantConfig(**FRICTIONLESS))
    heavy = Plant(PlantConfig(payload_mass=mp, payload_pos=(0.1, 0.0, 0.0), **FRICTIONLESS))
    chassis = mujoco.mj_name2id(heavy.model, mujoco.mjtObj.mjOBJ_BODY, "chassis")
    assert heavy.model.body_subtreemass[chassis] == pytest.approx(TABLE1.m + mp, rel=1e-9)
    assert mujoco.mj_getTotalmass(heavy.model) == pytest.approx(TABLE1.m + mp, rel=1e-9)
    assert mujoco.mj_getTotalmass(light.model) == pytest.approx(TABLE1.m, rel=1e-9)
    # the payload sits where asked (P frame): its CoM pulls the robot's CoM toward it
    payload = mujoco.mj_name2id(heavy.model, mujoco.mjtObj.mjOBJ_BODY, "payload")
    np.testing.assert_allclose(heavy.data.xipos[payload] - heavy.data.site_xpos[0], (0.1, 0.0, 0.0), atol=1e-3)
    for p in (light, heavy):
        _drive(p, (5.0, 5.0), 25)
    # same torque, more mass: v ∝ 1 / M11 (M11 grows by mp)
    ratio = heavy.true_velocity()[0] / light.true_velocity()[0]
    assert ratio == pytest.approx(TABLE1.M11 / (TABLE1.M11 + mp), rel=0.01)


def test_floor_friction_sets_the_contact_friction_and_limits_traction():
    """μ = 0.3: traction ≤ μ N ≈ 0.3 x 1000 N < the 320 N that 2 x 20 N m ask for, so the wheels spin."""
    tau, n = 20.0, 10
    grippy, slippery = Plant(), Plant(PlantConfig(floor_friction=0.3))
    for p in (grippy, slippery):
        _drive(p, (tau, tau), n)
    assert all(slippery.data.contact[i].friction[0] == 0.3 for i in range(slippery.data.ncon))
    assert all(grippy.data.contact[i].friction[0] == 1.0 for i in range(grippy.data.ncon))
    v_true, v_enc = slippery.true_velocity()[0], slippery.encoder_velocity()[0]
    assert v_enc > 3 * v_true > 0  # the encoders see the spin
    assert v_true / (n * 0.02) < 0.3 * G  # traction-limited acceleration
    assert grippy.encoder_velocity()[0] == pytest.approx(grippy.true_velocity()[0], rel=1e-3)


def test_torque_limit_saturates_the_applied_torque():
    p = Plant(PlantConfig(torque_limit=10.0))
    p.step((40.0, -25.0))
    np.testing.assert_array_equal(p.applied_torques, (10.0, -10.0))
    np.testing.assert_array_equal(p.data.ctrl, (10.0, -10.0))
    np.testing.assert_array_equal(p.model.actuator_ctrlrange, [(-10.0, 10.0), (-10.0, 10.0)])
    default = Plant()
    default.step((55.0, 3.0))
    np.testing.assert_array_equal(default.applied_torques, (40.0, 3.0))


def test_dt_sets_the_number_of_physics_steps():
    p = Plant(PlantConfig(dt=0.04))
    assert p.n_substeps == 20 and p.dt == pytest.approx(0.04)
    _drive(p, (1.0, 1.0), 3)
    assert p.time == pytest.approx(0.12)


def test_bearing_and_caster_damping_are_written_into_the_model():
    cfg = PlantConfig(wheel_damping=0.3, wheel_frictionloss=0.4, caster_swivel_damping=0.5, caster_wheel_damping=0.6)
    m = Plant(cfg).model
    dof = {
        n: m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)]
        for n in (
            "left_wheel",
            "right_wheel",
            "left_caster_swivel",
            "right_caster_swivel",
            "left_caster_wheel",
            "right_caster_wheel",
        )
    }
    for side in ("left", "right"):
        assert m.dof_damping[dof[f"{side}_wheel"]] == 0.3
        assert m.dof_frictionloss[dof[f"{side}_wheel"]] == 0.4
        assert m.dof_damping[dof[f"{side}_caster_swivel"]] == 0.5
        assert m.dof_damping[dof[f"{side}_caster_wheel"]] == 0.6


# ------------------------------------------------------------------------------------------ bad input
@pytest.mark.parametrize("dt", [0.021, 0.001, 0.0203])
def test_dt_not_a_multiple_of_the_timestep_is_refused(dt):
    with pytest.raises(ValueError, match=str(dt)):
        Plant(PlantConfig(dt=dt))


def test_missing_model_file_is_named(tmp_path):
    missing = tmp_path / "no_such_scene.xml"
    with pytest.raises(ModelFileError, match="no_such_scene.xml") as info:
        Plant(model_path=missing)
    assert str(missing) in str(info.value)
    with pytest.raises(ModelFileError):
        Plant(model_path=Path(tmp_path))  # a folder is not a model file


@pytest.mark.parametrize("bad", [(math.nan, 0.0), (0.0, math.inf), (-math.inf, 1.0)])
def test_non_finite_torque_is_refused_and_named(plant, bad):
    plant.reset()
    before = plant.data.qpos.copy()
    with pytest.raises(ValueError, match=r"nan|inf") as info:
        plant.step(bad)
    bad_value = next(b for b in bad if not math.isfinite(b))
    assert repr(bad_value) in str(info.value)
    np.testing.assert_array_equal(plant.data.qpos, before)  # nothing was stepped
    assert plant.n_steps == 0


def test_non_finite_reset_pose_is_refused(plant):
    with pytest.raises(ValueError, match="nan"):
        plant.reset((0.0, math.nan, 0.0))


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("dt", 0.0),
        ("dt", 2.0),
        ("floor_friction", -0.1),
        ("wheel_damping", -1.0),
        ("wheel_frictionloss", math.nan),
        ("caster_swivel_damping", 1e3),
        ("caster_wheel_damping", -1e-3),
        ("payload_mass", -5.0),
        ("slope", 0.6),
        ("torque_limit", math.inf),
        ("torque_limit", True),
        ("wheel_damping", "0.1"),
    ],
)
def test_plant_config_out_of_range_names_the_field(field, value):
    with pytest.raises(ValueError, match=f"PlantConfig.{field}"):
        PlantConfig(**{field: value})


def test_plant_config_payload_pos_is_checked():
    with pytest.raises(ValueError, match="payload_pos"):
        PlantConfig(payload_pos=(0.0, 0.0))
    with pytest.raises(ValueError, match=r"payload_pos\[2\]"):
        PlantConfig(payload_pos=(0.0, 0.0, 5.0))
