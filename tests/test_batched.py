"""N robots in one process (wmr_sim/tasks/batched.py) against N single VNCs run one after another.

A batch member runs the single compiled VNC step on the same plant arithmetic (NominalPlant's RK4,
Plant's mj_step calls), so the weights are equal bit for bit; against the reference VNC to 1e-12.
"""

import dataclasses

import numpy as np
import pytest
from wmr_sim.controllers.nominal import NominalModel
from wmr_sim.controllers.vnc import VNC, VNCConfig
from wmr_sim.controllers.vnc_batch import BatchedVNC

from wmr_sim.tasks.batched import MujocoBatch, NominalBatch, supervised_drive_batch
from wmr_sim.tasks.commands import supervised_drive as eq27
from wmr_sim.tasks.episodes import TrainingDiverged, supervised_drive
from wmr_sim.tasks.nominal_plant import NominalPlant


def _single(config, seed, plant, commands, cycles):
    vnc = VNC(config, model=NominalModel(b_convention=config.model_b), rng=np.random.default_rng(seed))
    rv, rw = supervised_drive(plant, vnc, commands, cycles=cycles)
    return vnc, rv, rw


def _assert_equal_states(a, b, tol=0.0):
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_allclose(a[k], b[k], rtol=0, atol=tol, err_msg=k)


CONFIGS = [
    VNCConfig(),
    VNCConfig(alpha=0.4, beta=0.02),
    VNCConfig(input_scale=(2.5, 2.5, 1.0, 1.0), critic_sync_every=3),
    VNCConfig(critic_input="predicted", model_b="paper"),
]


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_batch_on_nominal_plants_equals_single_runs(backend):
    seeds = [0, 1, 2, 3]
    batch = BatchedVNC(CONFIGS, seeds=seeds)
    res = supervised_drive_batch(NominalBatch(4, backend=backend), batch, eq27(), cycles=3)
    assert not res.failures
    for i, (cfg, seed) in enumerate(zip(CONFIGS, seeds, strict=True)):
        vnc, rv, rw = _single(cfg, seed, NominalPlant(), eq27(), 3)
        _assert_equal_states(batch.state_dict(i), vnc.state_dict())
        np.testing.assert_array_equal(res.rms_v[:, i], rv)
        np.testing.assert_array_equal(res.rms_w[:, i], rw)
        sig = batch.last_signals(i)
        for k, v in sig.items():
            np.testing.assert_array_equal(v, getattr(vnc, k), err_msg=k)
        if backend == "numba" and i < 2:  # and the reference implementation, to rounding
            ref, _, _ = _single(dataclasses.replace(cfg, kernel="reference"), seed, NominalPlant(), eq27(), 3)
            _assert_equal_states(batch.state_dict(i), ref.state_dict(), tol=1e-12)


def test_nominal_batch_integrates_like_nominal_plant():
    rng = np.random.default_rng(0)
    torques = rng.uniform(-50, 50, size=(200, 3, 2))  # beyond the limit too
    batches = [NominalBatch(3, backend=b) for b in ("numba", "numpy")]
    singles = [NominalPlant() for _ in range(3)]
    for u in torques:
        for b in batches:
            b.step(u)
        for i, p in enumerate(singles):
            p.step(u[i])
    for b in batches:
        for i, p in enumerate(singles):
            np.testing.assert_array_equal(b.encoder_velocity()[i], p.encoder_velocity())
            np.testing.assert_allclose(b.s[i, 2:], p.true_pose(), rtol=0, atol=1e-12)
            np.testing.assert_array_equal(b.applied[i], p.applied_torques)


def test_batch_on_mujoco_equals_single_plant_runs():
    from wmr_sim.plant.mujoco_plant import Plant

    seeds = [0, 5]
    cmd = eq27()[:250]
    batch = BatchedVNC(VNCConfig(), seeds=seeds)
    res = supervised_drive_batch(MujocoBatch(2), batch, cmd, cycles=2)
    assert not res.failures
    plant = Plant()
    for i, seed in enumerate(seeds):
        vnc, rv, rw = _single(VNCConfig(), seed, plant, cmd, 2)
        _assert_equal_states(batch.state_dict(i), vnc.state_dict())
        np.testing.assert_array_equal(res.rms_v[:, i], rv)
        np.testing.assert_array_equal(res.rms_w[:, i], rw)


def test_a_diverging_member_stops_as_its_single_run_does_and_the_others_go_on():
    bad = VNCConfig(alpha=80.0, beta=5.0, max_weight=20.0)
    configs = [VNCConfig(), bad]
    batch = BatchedVNC(configs, seeds=[0, 0])
    res = supervised_drive_batch(NominalBatch(2), batch, eq27(), cycles=4)
    with pytest.raises(TrainingDiverged) as info:
        _single(bad, 0, NominalPlant(), eq27(), 4)
    cycle, step, quantity, value = res.failures[1]
    assert (cycle, step, quantity) == (info.value.cycle, info.value.step, info.value.quantity)
    assert not batch.active[1] and batch.active[0] and 0 not in res.failures
    assert np.isnan(res.rms_v[cycle - 1 :, 1]).all()
    good, rv, _ = _single(VNCConfig(), 0, NominalPlant(), eq27(), 4)
    _assert_equal_states(batch.state_dict(0), good.state_dict())
    np.testing.assert_array_equal(res.rms_v[:, 0], rv)


def test_member_is_a_vnc_that_goes_on_alone():
    batch = BatchedVNC(VNCConfig(), seeds=[3, 4])
    supervised_drive_batch(NominalBatch(2), batch, eq27()[:300], cycles=1)
    alone = batch.member(1)
    single, _, _ = _single(VNCConfig(), 4, NominalPlant(), eq27()[:300], 1)
    supervised_drive(NominalPlant(), alone, eq27()[:300], cycles=1)
    supervised_drive(NominalPlant(), single, eq27()[:300], cycles=1)
    _assert_equal_states(alone.state_dict(), single.state_dict())
    again = BatchedVNC.from_vncs([alone, single])
    _assert_equal_states(again.state_dict(0), again.state_dict(1))


def test_batch_settings_are_checked():
    with pytest.raises(ValueError, match="hidden_action"):
        BatchedVNC([VNCConfig(), VNCConfig(hidden_action=5)], seeds=[0, 1])
    with pytest.raises(ValueError, match="configs"):
        BatchedVNC([VNCConfig()] * 3, seeds=[0, 1])
    with pytest.raises(ValueError, match="backend"):
        NominalBatch(2, backend="torch")
    from wmr_sim.plant.mujoco_plant import PlantConfig

    with pytest.raises(ValueError, match="encoder_noise"):
        MujocoBatch(2, PlantConfig(encoder_noise=0.01))
    with pytest.raises(ValueError, match="encoder_resolution"):
        MujocoBatch(2, PlantConfig(encoder_resolution=1024))


def test_mujoco_batch_with_model_level_settings_equals_plant():
    """Friction, slope, payload and wheel-radius error live in the shared MjModel: supported, same physics."""
    from wmr_sim.plant.mujoco_plant import Plant, PlantConfig

    cfg = PlantConfig(floor_friction=0.6, slope=0.05, payload_mass=2.0, wheel_radius_error=0.02)
    cmd = eq27()[:150]
    batch = BatchedVNC(VNCConfig(), seeds=[1])
    res = supervised_drive_batch(MujocoBatch(1, cfg), batch, cmd, cycles=1)
    vnc, rv, _ = _single(VNCConfig(), 1, Plant(cfg), cmd, 1)
    _assert_equal_states(batch.state_dict(0), vnc.state_dict())
    np.testing.assert_array_equal(res.rms_v[:, 0], rv)
