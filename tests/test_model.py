"""The compiled MJCF (models/scene.xml + models/wmr.xml) against Table 1 (wmr_sim.params.TABLE1).

Every Table 1 quantity is checked to within 1 % (REL), the tolerance the model's design promises
(models/README.md). Mass properties are read from the compiled model and the data after `mj_forward` at
rest (the pose `Plant.reset` puts the robot in), so they include whatever the compiler did with the
<inertial> elements.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from wmr_sim.params import TABLE1
from wmr_sim.plant.mujoco_plant import DEFAULT_SCENE, Plant, PlantConfig

REL = 0.01  # 1 %: the promise of models/README.md for every Table 1 number

REAR_WHEELS = ("left_wheel", "right_wheel")


@pytest.fixture(scope="module")
def plant() -> Plant:
    return Plant()


@pytest.fixture(scope="module")
def mjcf() -> mujoco.MjModel:
    """The model exactly as compiled from the XML (Plant overwrites friction and limits from PlantConfig)."""
    return mujoco.MjModel.from_xml_path(str(DEFAULT_SCENE))


def _id(model, kind, name: str) -> int:
    i = mujoco.mj_name2id(model, kind, name)
    assert i >= 0, f"the model has no {kind.name} named {name!r}"
    return i


def _body_inertia_world(data, model, body: int) -> np.ndarray:
    """Inertia tensor of one body about its own CoM, in world axes: R diag(I) Rᵀ with R = ximat."""
    R = data.ximat[body].reshape(3, 3)
    return R @ np.diag(model.body_inertia[body]) @ R.T


def _combined(model, data, bodies):
    """Mass, CoM (world) and inertia tensor about that CoM (world axes) of a set of bodies."""
    masses = np.array([model.body_mass[i] for i in bodies])
    pos = np.array([data.xipos[i] for i in bodies])
    mass = masses.sum()
    com = (masses[:, None] * pos).sum(axis=0) / mass
    inertia = np.zeros((3, 3))
    for i, mi, p in zip(bodies, masses, pos, strict=True):
        rr = p - com
        inertia += _body_inertia_world(data, model, i) + mi * (rr @ rr * np.eye(3) - np.outer(rr, rr))
    return mass, com, inertia


def _chassis_frame(plant: Plant):
    """(origin P in world, rotation chassis->world) at the current state."""
    m, d = plant.model, plant.data
    site = _id(m, mujoco.mjtObj.mjOBJ_SITE, "P")
    chassis = _id(m, mujoco.mjtObj.mjOBJ_BODY, "chassis")
    return d.site_xpos[site].copy(), d.xmat[chassis].reshape(3, 3).copy()


# ---------------------------------------------------------------------------------------------- names
def test_named_elements_that_code_relies_on(mjcf):
    m = mjcf
    J = mujoco.mjtObj.mjOBJ_JOINT
    chassis = _id(m, mujoco.mjtObj.mjOBJ_BODY, "chassis")
    root = _id(m, J, "root")
    assert m.jnt_type[root] == mujoco.mjtJoint.mjJNT_FREE
    assert m.jnt_bodyid[root] == chassis
    assert m.body_parentid[chassis] == 0  # the chassis hangs from the world
    _id(m, mujoco.mjtObj.mjOBJ_SITE, "P")
    _id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    _id(m, mujoco.mjtObj.mjOBJ_BODY, "payload")

    for joint, motor in zip(REAR_WHEELS, ("left_motor", "right_motor"), strict=True):
        j = _id(m, J, joint)
        assert m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
        a = _id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, motor)
        assert m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
        assert m.actuator_trnid[a, 0] == j
        assert m.actuator_gear[a, 0] == 1.0  # ctrl is the wheel torque in N m
        assert m.actuator_ctrllimited[a]
        np.testing.assert_array_equal(m.actuator_ctrlrange[a], (-40.0, 40.0))
        assert m.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE  # a pure torque source, no filter
    assert m.nu == 2

    # two passive casters: a vertical swivel hinge carrying a horizontal wheel hinge, on the chassis
    for side in ("left", "right"):
        sw = _id(m, J, f"{side}_caster_swivel")
        wh = _id(m, J, f"{side}_caster_wheel")
        for j in (sw, wh):
            assert m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
        np.testing.assert_allclose(m.jnt_axis[sw], (0, 0, 1))
        np.testing.assert_allclose(m.jnt_axis[wh], (0, 1, 0))
        assert m.body_parentid[m.jnt_bodyid[sw]] == chassis
        assert m.body_parentid[m.jnt_bodyid[wh]] == m.jnt_bodyid[sw]
    # free joint (7) + 2 rear wheels + 2 x (swivel + wheel)
    assert m.njnt == 7 and m.nq == 13 and m.nv == 12


def test_xml_friction_and_limits_are_the_plant_config_defaults(mjcf):
    """PlantConfig's defaults describe the nominal robot, so they must equal what the XML says."""
    m, c = mjcf, PlantConfig()

    def dof(name):
        return m.jnt_dofadr[_id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]

    for side in ("left", "right"):
        assert m.dof_damping[dof(f"{side}_wheel")] == c.wheel_damping
        assert m.dof_frictionloss[dof(f"{side}_wheel")] == c.wheel_frictionloss
        assert m.dof_damping[dof(f"{side}_caster_swivel")] == c.caster_swivel_damping
        assert m.dof_damping[dof(f"{side}_caster_wheel")] == c.caster_wheel_damping
        assert m.dof_frictionloss[dof(f"{side}_caster_swivel")] == 0.0
    floor = _id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    assert m.geom_friction[floor, 0] == c.floor_friction
    assert m.geom_priority[floor] == 1 and m.geom_condim[floor] == 3
    np.testing.assert_array_equal(m.actuator_ctrlrange, [(-c.torque_limit, c.torque_limit)] * 2)
    payload = _id(m, mujoco.mjtObj.mjOBJ_BODY, "payload")
    assert m.body_mass[payload] == c.payload_mass
    np.testing.assert_allclose(m.body_pos[payload], c.payload_pos)
    assert m.opt.timestep == 0.002
    assert c.dt / m.opt.timestep == pytest.approx(10)


# ----------------------------------------------------------------------------------------- masses
def test_total_mass_is_mc_plus_two_mw(plant):
    m = plant.model
    chassis = _id(m, mujoco.mjtObj.mjOBJ_BODY, "chassis")
    assert mujoco.mj_getTotalmass(m) == pytest.approx(TABLE1.m, rel=REL)
    assert TABLE1.m == pytest.approx(120.0)
    assert m.body_subtreemass[chassis] == pytest.approx(TABLE1.mc + 2 * TABLE1.mw, rel=REL)


def test_body_without_rear_wheels_has_mass_mc_com_d_ahead_of_P_and_yaw_inertia_Ic(plant):
    """The Table 1 'body': chassis + caster bodies + payload, i.e. everything except the rear wheels."""
    m, d = plant.model, plant.data
    plant.reset()
    wheels = {_id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in REAR_WHEELS}
    body = [i for i in range(1, m.nbody) if i not in wheels]
    assert len(body) == m.nbody - 3  # world and the two wheels left out
    mass, com, inertia = _combined(m, d, body)
    p, R = _chassis_frame(plant)
    com_c = R.T @ (com - p)  # the CoM in the chassis frame, relative to P
    assert mass == pytest.approx(TABLE1.mc, rel=REL)
    assert com_c[0] == pytest.approx(TABLE1.d, rel=REL)
    assert abs(com_c[1]) < REL * TABLE1.d  # the left/right symmetric body: no lateral offset
    # models/README.md: the CoM sits at axle height (within a few mm), so full torque cannot tip it
    assert abs(com_c[2]) < 0.005
    zc = R[:, 2]  # the chassis z axis (vertical at rest, to within the ~2e-5 rad settle tilt)
    assert zc @ inertia @ zc == pytest.approx(TABLE1.Ic, rel=REL)


def test_body_length_is_l(plant):
    m = plant.model
    g = _id(m, mujoco.mjtObj.mjOBJ_GEOM, "chassis_collision")
    assert m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
    assert 2 * m.geom_size[g, 0] == pytest.approx(TABLE1.l, rel=REL)


def test_rear_wheels_radius_track_and_inertias(plant):
    m, d = plant.model, plant.data
    plant.reset()
    p, R = _chassis_frame(plant)
    for name, side in zip(REAR_WHEELS, (+1, -1), strict=True):
        body = _id(m, mujoco.mjtObj.mjOBJ_BODY, name)
        joint = _id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        geom = _id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{name}_collision")
        # collision: a sphere of radius r (docs/design.md §3: a cylinder scrubs when turning)
        assert m.geom_type[geom] == mujoco.mjtGeom.mjGEOM_SPHERE
        assert m.geom_bodyid[geom] == body
        assert m.geom_size[geom, 0] == pytest.approx(TABLE1.r, rel=REL)
        assert m.body_mass[body] == pytest.approx(TABLE1.mw, rel=REL)
        # hinge anchor and wheel CoM on the axle through P, at y = +b (left) / -b (right)
        for point in (d.xanchor[joint], d.xipos[body]):
            local = R.T @ (point - p)
            assert local[1] == pytest.approx(side * TABLE1.b, rel=REL)
            assert abs(local[0]) < REL * TABLE1.b and abs(local[2]) < REL * TABLE1.b
        axis = d.xaxis[joint]
        np.testing.assert_allclose(R.T @ axis, (0, 1, 0), atol=1e-9)  # spins about the chassis y axis
        Iwheel = _body_inertia_world(d, m, body)
        assert axis @ Iwheel @ axis == pytest.approx(TABLE1.Iw, rel=REL)
        for diameter in (R[:, 0], R[:, 2]):  # two diameters: chassis x and z
            assert diameter @ Iwheel @ diameter == pytest.approx(TABLE1.Im, rel=REL)
    # the robot rests on its wheels with P at axle height r (contact penetration is micrometres)
    assert p[2] == pytest.approx(TABLE1.r, abs=1e-4)


def test_physics_timestep_and_gravity(mjcf):
    assert mjcf.opt.timestep == 0.002
    np.testing.assert_allclose(mjcf.opt.gravity, (0.0, 0.0, -9.81))


# ------------------------------------------------------------------------------------- robustness
def test_twenty_seconds_of_pseudorandom_torques_raise_no_warning_and_do_not_tip(plant):
    """Menagerie model_test style: a seeded, smooth random walk of torques inside ±40 N m.

    The robot is an (almost) undamped integrator of torque, and eq. (7) makes its yaw open-loop
    unstable in reverse (ω̇ = +m_c d |v| ω / M22 for v < 0), so unbounded random torques would drive it
    to any speed. A weak 'driver' term −K r φ̇ per wheel (K = 25 N m per m/s, time constant ~0.3 s)
    keeps speeds in the paper's working range (|v| ~ 1 m/s, |ω| ~ 5 rad/s) while the noise still
    pushes the motors into saturation.
    """
    rng = np.random.default_rng(20080101)
    lim = plant.config.torque_limit
    plant.reset()
    noise = np.zeros(2)
    max_tilt, saturated, max_v, max_w = 0.0, 0, 0.0, 0.0
    n_steps = int(round(20.0 / plant.dt))
    for _ in range(n_steps):
        noise = np.clip(0.95 * noise + rng.normal(0.0, 8.0, 2), -lim, lim)
        wl, wr = plant.wheel_rates()
        u = np.clip(noise - 25.0 * TABLE1.r * np.array([wl, wr]), -lim, lim)
        plant.step(u)
        saturated += int(np.sum(np.abs(plant.applied_torques) >= lim))
        max_tilt = max(max_tilt, plant.tilt())
        v, w = plant.true_velocity()
        max_v, max_w = max(max_v, abs(v)), max(max_w, abs(w))
    assert plant.time == pytest.approx(20.0)
    assert plant.warnings() == {}
    assert np.all(np.isfinite(plant.data.qpos)) and np.all(np.isfinite(plant.data.qvel))
    assert max_tilt < 0.3
    assert saturated > 0  # the limits were reached at least once
    assert 0.3 < max_v < 3.0 and 1.0 < max_w < 10.0  # it did drive, and within reason


def test_full_torque_acceleration_and_braking_do_not_tip(plant):
    """±40 N m on both wheels: the CoM height choice of models/README.md (CoM at axle height).

    Moments about the rear axle on the body: the motors' reaction 2τ (nose up) plus the inertial m_c a h
    must stay below the restoring m_c g d; with h = 0 that is 80 < 108 N m at τ = 40 N m.
    """
    plant.reset()
    max_tilt = 0.0
    for tau in (40.0, -40.0):  # 1 s flat out forward, then 1 s braking at full reverse torque
        for _ in range(50):
            plant.step((tau, tau))
            max_tilt = max(max_tilt, plant.tilt())
    # from rest, reverse at full torque (0.4 s: the open-loop reverse yaw instability of eq. (7)
    # needs longer to grow from round-off), then brake
    plant.reset()
    for tau in (-40.0, 40.0):
        for _ in range(20):
            plant.step((tau, tau))
            max_tilt = max(max_tilt, plant.tilt())
    assert plant.warnings() == {}
    assert max_tilt < 0.01  # measured ~5e-5 rad: it stays on all four wheels, not merely upright
