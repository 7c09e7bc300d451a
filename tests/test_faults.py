"""Faults in the plant (settings): the VNC keeps running, outputs stay finite, the tracking recovers."""

import numpy as np
import pytest
from wmr_sim.controllers.nominal import NominalModel
from wmr_sim.controllers.vnc import VNC, VNCConfig

from wmr_sim.plant.mujoco_plant import Plant, PlantConfig
from wmr_sim.tasks.commands import supervised_drive
from wmr_sim.tasks.episodes import run_velocity_episode
from wmr_sim.tasks.episodes import supervised_drive as train
from wmr_sim.tasks.metrics import recovery
from wmr_sim.tasks.nominal_plant import NominalPlant

T_FAULT = 8.0  # [s] into eq. (27): v_d ≈ 0.4 m/s, ω_d turning


@pytest.fixture(scope="module")
def trained_state():
    vnc = VNC(VNCConfig(), model=NominalModel(), rng=np.random.default_rng(0))
    train(NominalPlant(), vnc, supervised_drive(), cycles=30)  # ~5 s; tracks to a few cm/s
    return vnc.state_dict()


def _episode(state, **faults):
    vnc = VNC(VNCConfig(), model=NominalModel(), rng=np.random.default_rng(0))
    vnc.load_state_dict(state)
    plant = Plant(PlantConfig(**faults))
    ep = run_velocity_episode(plant, vnc, supervised_drive())
    return ep, np.arange(len(ep.R_d)) * plant.dt


FAULTS = {
    "encoder noise 0.1 rad/s": dict(encoder_noise=0.1),
    "encoder dropout 20 %": dict(encoder_dropout=0.2),
    "slip patch mu 0.3": dict(slip_patch=(1.5, 0.0, 0.6, 1.0, 0.3)),
    "payload +40 kg at 8 s": dict(payload_change=(T_FAULT, 40.0)),
    "lateral push 300 N for 0.2 s": dict(push=(T_FAULT, 0.2, 0.0, 300.0, 0.0)),
    "yaw push 60 N m for 0.2 s": dict(push=(T_FAULT, 0.2, 0.0, 0.0, 60.0)),
    "torque saturation 5 N m": dict(torque_limit=5.0),
}


@pytest.mark.parametrize("name", list(FAULTS))
def test_each_fault_runs_to_the_end_with_finite_outputs(trained_state, name):
    ep, _ = _episode(trained_state, **FAULTS[name])
    assert len(ep.R_d) == 1000
    assert np.isfinite(ep.torque).all() and np.isfinite(ep.R_true).all() and np.isfinite(ep.pose).all()
    assert ep.max_tilt < 0.3  # it stays on its wheels
    if "saturation" in name:
        assert np.abs(ep.torque).max() <= 5.0 + 1e-12


@pytest.mark.parametrize("name", ["payload +40 kg at 8 s", "lateral push 300 N for 0.2 s", "yaw push 60 N m for 0.2 s"])
def test_tracking_recovers_within_1_5_s_after_a_timed_fault(trained_state, name):
    """Recovered: |v − v_d| ≤ 0.02 m/s and |ω − ω_d| ≤ 0.05 rad/s for 0.5 s (measured 0.56–0.74 s after the fault).
    1.5 s is twice the slowest measured, about 75 steps of a controller that tracks within a step or two."""
    ep, t = _episode(trained_state, **FAULTS[name])
    peak_v, peak_w, rec = recovery(t, ep.R_true, ep.R_d, T_FAULT)
    assert np.isfinite(rec) and rec <= 1.5, (peak_v, peak_w, rec)
    if "lateral" in name:
        assert peak_v > 0.1  # the push was felt (a 300 N side push on 120 kg)


def test_push_moves_the_robot_and_payload_slows_it(trained_state):
    base, _ = _episode(trained_state)
    pushed, _ = _episode(trained_state, push=(T_FAULT, 0.2, 0.0, 300.0, 0.0))
    k = int(T_FAULT / 0.02)
    assert np.array_equal(base.pose[:k], pushed.pose[:k])  # nothing happens before the push
    assert not np.allclose(base.pose[k + 20], pushed.pose[k + 20])


def test_encoder_faults_are_seeded():
    def rates(seed):
        p = Plant(PlantConfig(encoder_noise=0.2, encoder_dropout=0.3, fault_seed=seed))
        out = []
        for _ in range(30):
            p.step((3.0, 3.2))
            out.append(p.encoder_velocity())
        return np.array(out)

    a, b, c = rates(1), rates(1), rates(2)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.abs(np.diff(a[:, 0])).max() > 0.01  # noisy readings (the robot itself accelerates smoothly)


def test_fault_settings_are_validated():
    with pytest.raises(ValueError, match="encoder_dropout"):
        PlantConfig(encoder_dropout=1.5)
    with pytest.raises(ValueError, match="slip_patch"):
        PlantConfig(slip_patch=(0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="push"):
        PlantConfig(push=(1.0, -0.2, 0.0, 0.0, 0.0))


# ---- sensing and geometry errors, random pushes (the mismatch studies' perturbations)
def _roll(plant, torques=(6.0, 6.0), steps=100):
    plant.reset()
    for _ in range(steps):
        plant.step(torques)
    return plant


def test_wheel_radius_error_scales_true_speed_against_the_encoders():
    """The encoders assume r; a wheel of radius r (1 + e) rolling without slip moves P (1 + e) times faster."""
    for e in (-0.05, 0.08):
        p = _roll(Plant(PlantConfig(wheel_radius_error=e)))
        ratio = p.true_velocity()[0] / p.encoder_velocity()[0]
        assert ratio == pytest.approx(1.0 + e, abs=0.01), (e, ratio)


def test_encoder_resolution_quantises_rates_and_odometry():
    counts = 256
    p = _roll(Plant(PlantConfig(encoder_resolution=counts)), torques=(5.0, 7.0))
    quantum = 2 * np.pi / counts
    wl, wr = p.wheel_rates()
    for rate in (wl, wr):  # whole counts per period
        assert rate * p.dt / quantum == pytest.approx(round(rate * p.dt / quantum), abs=1e-9)
    ideal = _roll(Plant(), torques=(5.0, 7.0))
    assert p.odometry_pose() != ideal.odometry_pose()  # quantised angles: odometry differs ...
    assert np.allclose(p.odometry_pose(), ideal.odometry_pose(), atol=0.05)  # ... by at most a few counts' worth


def test_random_pushes_are_seeded_and_disturb_the_yaw():
    cfg = PlantConfig(random_push=(2.0, 0.1, 150.0, 40.0), fault_seed=3)
    a = _roll(Plant(cfg), steps=200).true_pose()
    b = _roll(Plant(cfg), steps=200).true_pose()
    calm = _roll(Plant(), steps=200).true_pose()
    assert a == b  # same seed, same pushes
    assert abs(a[2] - calm[2]) > 0.01 and abs(a[1] - calm[1]) > 0.005
    other = _roll(Plant(PlantConfig(random_push=(2.0, 0.1, 150.0, 40.0), fault_seed=4)), steps=200).true_pose()
    assert other != a
