"""The second robot, models/p3dx/ (a Pioneer 3-DX-class platform: two driven wheels, one caster), with its settings
file configs/p3dx.toml: it loads unchanged, its numbers are models/README.md's, it rests on its three wheels, drives
straight and turns as eq. (7) says, its encoders agree with the ground truth, it does not tip at its torque limit (and
does above the tip torque the README derives), and the PI velocity loop tunes itself for it and tracks eq. (28)."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import encoder_vs_truth

from wmr_sim.catalogue.build import make_plant
from wmr_sim.params import RobotParams
from wmr_sim.plant.mujoco_plant import Plant, PlantConfig
from wmr_sim.settings import build, load_toml

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "p3dx.toml"
SCENE = ROOT / "models" / "p3dx" / "scene.xml"
P3DX = RobotParams(d=0.05, r=0.0975, b=0.1665, l=0.455, mc=8.0, mw=0.5, Ic=0.15, Iw=0.0024, Im=0.0013)
"""models/README.md, "A second robot": sourced r, l, m = mc + 2 mw; derived b; chosen d, the split of m, inertias."""
TORQUE_LIMIT = 1.2
FRICTION = dict(wheel_damping=0.002, wheel_frictionloss=0.01, caster_swivel_damping=0.001, caster_wheel_damping=0.0001)
FRICTIONLESS = dict(wheel_damping=0.0, wheel_frictionloss=0.0, caster_swivel_damping=0.0, caster_wheel_damping=0.0)
G = 9.81
H = 0.02
"""The body's CoM height above the axle [m] (chosen, models/README.md)."""


@pytest.fixture(scope="module")
def settings():
    return build(load_toml(CONFIG))


@pytest.fixture(scope="module")
def plant(settings) -> Plant:
    return make_plant(settings)


def _plant(torque_limit: float = TORQUE_LIMIT, **friction) -> Plant:
    return Plant(PlantConfig(model=str(SCENE), torque_limit=torque_limit, **(friction or FRICTION)), params=P3DX)


def _drive(plant: Plant, torques, n: int) -> None:
    for _ in range(n):
        plant.step(torques)


def _normal_forces(plant: Plant) -> dict[str, float]:
    """Each robot geom's normal contact force on the floor [N]."""
    m, d = plant.model, plant.data
    out: dict[str, float] = {}
    f = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        mujoco.mj_contactForce(m, d, i, f)
        for g in (c.geom1, c.geom2):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)
            if name != "floor":
                out[name] = out.get(name, 0.0) + float(f[0])
    return out


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


# ------------------------------------------------------------------------------------------ the numbers
def test_the_settings_file_loads_the_robot_with_its_own_limits_and_model(settings, plant):
    assert Path(settings.plant.model) == SCENE.resolve()  # read from the settings file's folder
    assert settings.plant.torque_limit == settings.vnc.torque_limit == settings.constraints.torque_limit
    assert settings.plant.torque_limit == TORQUE_LIMIT
    assert plant.model_path == SCENE.resolve()
    # the actuators' ctrlrange as the file states it and as the plant applies it: the same ±1.2 N m
    np.testing.assert_allclose(mujoco.MjModel.from_xml_path(str(SCENE)).actuator_ctrlrange, [[-1.2, 1.2]] * 2)
    np.testing.assert_allclose(plant.model.actuator_ctrlrange, [[-1.2, 1.2]] * 2)
    # one caster: a swivel and a wheel, found by name as on the first robot
    assert len(plant._swivel_dof) == 1 and len(plant._caster_wheel_dof) == 1


def test_the_controllers_model_and_the_encoders_take_the_readme_numbers_from_the_file(settings, plant):
    """[model] from = "plant": the card of the compiled file; within 1e-5 of the README's (its inertial is rounded
    to 6 decimals)."""
    got = settings.model_params()
    for name in ("d", "r", "b", "l", "mc", "mw", "Ic", "Iw", "Im"):
        assert getattr(got, name) == pytest.approx(getattr(P3DX, name), rel=1e-5), name
    assert got.m == pytest.approx(9.0, rel=1e-9)  # the Pioneer 3-DX's 9 kg
    assert plant.params.r == pytest.approx(P3DX.r) and plant.params.b == pytest.approx(P3DX.b)
    assert sum(plant.model.body_mass) == pytest.approx(9.0, rel=1e-9)


# ----------------------------------------------------------------------------------------- at rest
def test_it_rests_on_its_two_wheels_and_its_caster(plant):
    """At rest the caster carries m g x̄ / x_c (x̄ = mc d / m the CoM, x_c = 0.16 m its contact), the wheels the rest."""
    plant.reset()
    assert plant.tilt() < 1e-3
    forces = _normal_forces(plant)
    assert set(forces) == {"left_wheel_collision", "right_wheel_collision", "caster_wheel_collision"}
    weight = P3DX.m * G
    caster = weight * (P3DX.mc * P3DX.d / P3DX.m) / 0.16
    assert forces["caster_wheel_collision"] == pytest.approx(caster, rel=0.01)  # 24.5 N
    assert forces["left_wheel_collision"] == pytest.approx((weight - caster) / 2, rel=0.01)  # 31.9 N
    assert forces["left_wheel_collision"] == pytest.approx(forces["right_wheel_collision"], rel=1e-6)
    _drive(plant, (0.0, 0.0), 50)
    x, y, th = plant.true_pose()
    assert abs(x) < 1e-6 and abs(y) < 1e-6 and abs(th) < 1e-6
    assert plant.warnings() == {}


# ---------------------------------------------------------------------------------------- driving
def test_equal_torques_drive_straight_at_the_rate_eq7_predicts():
    """From rest with ω = 0, v̇ = (τ_l + τ_r) / (r M11). 1.5 %: the caster wheel's spin inertia 0.000105 / 0.0375²
    = 0.075 kg of M11 = 9.53 kg that eq. (7) leaves out (0.8 %; measured 0.8 % slow), and contact creep."""
    p = _plant(**FRICTIONLESS)
    x0, y0, th0 = 1.0, -2.0, 0.7
    p.reset((x0, y0, th0))
    tau, t = 0.5, 1.0
    _drive(p, (tau, tau), int(round(t / p.dt)))
    v, w = p.true_velocity()
    assert v == pytest.approx(2 * tau / (P3DX.r * P3DX.M11) * t, rel=0.015)
    x, y, th = p.true_pose()
    lateral = -(x - x0) * math.sin(th0) + (y - y0) * math.cos(th0)
    assert abs(_wrap(th - th0)) < 1e-3 and abs(lateral) < 1e-3 and abs(w) < 1e-3


def test_opposite_torques_turn_toward_the_slower_wheel(plant):
    n = int(round(0.5 / plant.dt))
    plant.reset()
    _drive(plant, (-0.3, 0.3), n)
    v_left, w_left = plant.true_velocity()
    assert w_left > 0.5 and plant.true_pose()[2] > 0
    plant.reset()
    _drive(plant, (0.3, -0.3), n)
    v_right, w_right = plant.true_velocity()
    assert w_right < -0.5 and plant.true_pose()[2] < 0
    assert w_right == pytest.approx(-w_left, rel=1e-6)  # mirror-symmetric (one caster on the centre line)
    assert v_right == pytest.approx(v_left, rel=1e-6, abs=1e-9)
    assert v_left > 0  # the CoM d ahead of P pulls it forward (m_c d ω² of eq. (7))


def test_encoder_velocity_matches_ground_truth(plant):
    """The tolerances of tests/test_plant.py: 5e-4 m/s of rim-speed difference per wheel, so 5e-4 m/s in v and 5e-4 / b
    = 3e-3 rad/s in ω (measured over this drive: 5e-5 m/s, 3.3e-4 rad/s). The random drive of test_plant.py
    (`conftest.encoder_vs_truth`) with its torques scaled by r M11 (0.93 vs 15.1 kg m: 2 N m → 0.12 N m)."""
    err_v, err_w, speed_v, speed_w = encoder_vs_truth(plant, b=P3DX.b, torque=0.12)
    assert speed_v > 0.1 and speed_w > 0.5  # it really drove and turned
    assert err_v < 5e-4
    assert err_w < 3e-3


# ------------------------------------------------------------------------------------------ tipping
def _min_caster_load(tau: float) -> tuple[float, float]:
    """Full forward torque τ on both wheels from rest for 1 s: the least caster load [N] and the largest tilt [rad]."""
    p = _plant(torque_limit=tau)
    least, tilt = math.inf, 0.0
    for _ in range(50):
        p.step((tau, tau))
        least = min(least, _normal_forces(p).get("caster_wheel_collision", 0.0))
        tilt = max(tilt, p.tilt())
    return least, tilt


def test_it_does_not_tip_at_its_torque_limit_and_does_above_the_tip_torque():
    """models/README.md: the caster lifts when 2τ + m_c a h > m_c g d, a = 2τ / (r M11): τ_tip = 1.67 N m. At the
    limit 1.2 N m the caster keeps (m_c g d − 2τ(1 + m_c h / (r M11))) / x_c = 6.9 N (measured 7.1 N: the bearing
    friction takes some of the torque); at 1.8 N m it lifts. Half the predicted load is asked for at the limit."""
    k = 1.0 + P3DX.mc * H / (P3DX.r * P3DX.M11)
    tau_tip = P3DX.mc * G * P3DX.d / (2.0 * k)
    assert tau_tip == pytest.approx(1.67, abs=0.01)
    load, tilt = _min_caster_load(TORQUE_LIMIT)
    assert load > 0.5 * (P3DX.mc * G * P3DX.d - 2 * TORQUE_LIMIT * k) / 0.16 and tilt < 1e-3
    load, tilt = _min_caster_load(1.8)
    assert load == 0.0 and tilt > 0.05


# ------------------------------------------------------------------------------------ a velocity loop
@pytest.mark.slow
def test_the_pi_loop_tunes_itself_for_the_robot_and_tracks_eq28(settings):
    """``wmr velocity-test --config configs/p3dx.toml --loop pi`` (measured: RMS v 0.023 m/s, ω 0.041 rad/s)."""
    import wmr_sim as wmr

    ep, _ = wmr.velocity("pi", "eq28", settings=settings)
    rms_v, rms_w = ep.rms
    assert rms_v < 0.05 and rms_w < 0.08
    assert np.abs(ep.torque).max() <= TORQUE_LIMIT + 1e-12 and ep.max_tilt < 1e-3
