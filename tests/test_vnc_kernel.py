"""The compiled VNC step (controllers/vnc_kernel.py) against the reference `VNC._learn` beyond the design × option
set harness of tests/test_vnc_core.py (`vnc_helpers.lockstep`, its tolerance): saturated torques, MuJoCo, a frozen
controller, the detail recording, state moved between the two, the same divergences, pickling."""

import numpy as np
import pytest
from vnc_helpers import lockstep, pair
from wmr_sim.controllers import vnc_kernel as K
from wmr_sim.controllers.vnc import DivergenceError, VNCConfig

from wmr_sim.tasks.commands import supervised_drive as eq27
from wmr_sim.tasks.commands import velocity_test as eq28
from wmr_sim.tasks.episodes import run_velocity_episode
from wmr_sim.tasks.nominal_plant import NominalPlant


def _pair(seed=0, **kw):
    return pair(VNCConfig(**kw), seed=seed)


def _assert_same_state(fast, ref, tol):
    a, b = fast.state_dict(), ref.state_dict()
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_allclose(a[k], b[k], rtol=0, atol=tol, err_msg=k)
    assert fast.n_updates == ref.n_updates


def test_compiled_step_matches_reference_with_saturated_torques():
    """A small torque limit keeps the motors saturated often: the clip and the no-push rule of eq. (14)."""
    fast, ref = _pair(seed=1, torque_limit=1.5, alpha=2.0)
    out = lockstep(fast, ref, (NominalPlant(torque_limit=1.5), NominalPlant(torque_limit=1.5)), eq27()[:500], cycles=3)
    assert out["saturated"] > 100, out


def test_compiled_step_matches_reference_on_mujoco():
    from wmr_sim.plant.mujoco_plant import Plant

    fast, ref = _pair(seed=5)
    lockstep(fast, ref, (Plant(), Plant()), eq27()[:300], cycles=1)


def test_frozen_compiled_vnc_acts_like_the_reference_and_keeps_its_weights():
    fast, ref = _pair(seed=2, learning=False)
    before = fast.state_dict()
    lockstep(fast, ref, (NominalPlant(), NominalPlant()), eq28()[:200], cycles=1)
    after = fast.state_dict()
    assert all(np.array_equal(before[k], after[k]) for k in before)


def test_detail_recording_sees_the_same_learning_signals():
    fast, ref = _pair(seed=4)
    a = run_velocity_episode(NominalPlant(), fast, eq27()[:200], detail=True).detail
    b = run_velocity_episode(NominalPlant(), ref, eq27()[:200], detail=True).detail
    for k in ("U", "lam", "lam_target", "weight_norm_action", "weight_norm_shadow_critic"):
        np.testing.assert_allclose(a[k], b[k], rtol=0, atol=1e-11, err_msg=k)
    assert np.isfinite(a["lam"][:-1]).all() and np.isnan(a["lam"][-1]).all()


def test_state_moves_between_the_two_paths():
    fast, ref = _pair(seed=6)
    lockstep(fast, ref, (NominalPlant(), NominalPlant()), eq27()[:300], cycles=1)
    swapped_fast, swapped_ref = _pair(seed=99)
    swapped_fast.load_state_dict(ref.state_dict())
    swapped_ref.load_state_dict(fast.state_dict())
    lockstep(swapped_fast, swapped_ref, (NominalPlant(), NominalPlant()), eq27()[:300], cycles=1)
    lockstep(fast, ref, (NominalPlant(), NominalPlant()), eq27()[:300], cycles=1)
    _assert_same_state(fast, swapped_fast, tol=1e-12)


def _divergence(vnc, script):
    """Run `script(vnc)`; return (quantity, value, n_updates) of the DivergenceError it must raise."""
    with pytest.raises(DivergenceError) as info:
        script(vnc)
    return info.value.quantity, info.value.value, vnc.n_updates


def _same_divergence(fast, ref, script):
    qf, vf, nf = _divergence(fast, script)
    qr, vr, nr = _divergence(ref, script)
    assert qf == qr and nf == nr, (qf, qr, nf, nr)
    if isinstance(vr, list):
        np.testing.assert_allclose(vf, vr, rtol=1e-9, atol=1e-12)
    elif isinstance(vr, str):
        assert vf == vr
    else:
        assert vf == pytest.approx(vr, rel=1e-9)
    _assert_same_state(fast, ref, tol=1e-9)
    return qf


def test_nan_measurement_raises_the_same_errors():
    def lam_next(vnc):  # the critic sees NaN in R(n+1): λ°(n+1) is not finite, nothing is updated
        vnc.act((0.0, 0.0), (0.1, 0.0))
        vnc.act((float("nan"), 0.0), (0.1, 0.0))

    assert _same_divergence(*_pair(seed=0), lam_next) == "critic output lambda(n+1)"

    def torque(vnc):  # no learning step before it: the first act of an episode
        vnc.act((float("nan"), 0.0), (0.1, 0.0))

    assert _same_divergence(*_pair(seed=0), torque) == "torque u(n)"


def test_exploding_learning_raises_the_same_error_at_the_same_step():
    def drive(vnc):
        plant = NominalPlant()
        for _ in range(5):
            plant.reset()
            vnc.reset()
            for cmd in eq27():
                plant.step(vnc.act(plant.encoder_velocity(), cmd))

    q = _same_divergence(*_pair(seed=0, alpha=80.0, beta=5.0, max_weight=20.0), drive)
    assert "weight" in q or "lambda" in q, q


@pytest.mark.parametrize(
    ("net", "value", "quantity"),
    [
        ("shadow_critic", float("nan"), "shadow critic weights"),
        ("action", 5000.0, "action weight magnitude (limit max_weight=1000.0)"),
    ],
)
def test_weight_check_raises_the_same_error(net, value, quantity):
    fast, ref = _pair(seed=0)
    for vnc in (fast, ref):
        getattr(vnc, net).W2[1, 3] = value

    def first_act(vnc):  # n_updates = 0: the weight check runs at the first act
        vnc.act((0.1, 0.0), (0.2, 0.0))

    assert _same_divergence(fast, ref, first_act) == quantity


def test_shadow_critic_weight_check_after_25_updates():
    fast, ref = _pair(seed=0)

    def drive(vnc):
        vnc.act((0.0, 0.0), (0.3, 0.1))
        vnc.shadow_critic.W1[2, 2] = 2000.0
        for n in range(1, 30):
            vnc.act((0.01 * n, 0.0), (0.3, 0.1))

    assert _same_divergence(fast, ref, drive).startswith("shadow critic weight magnitude")
    assert fast.n_updates == 25


def test_kernel_setting_is_validated():
    with pytest.raises(ValueError, match="VNCConfig.kernel"):
        VNCConfig(kernel="gpu")


def test_a_compiled_vnc_pickles_and_deep_copies():
    import copy
    import pickle

    fast, _ = _pair(seed=2)
    lockstep(fast, _pair(seed=2)[1], (NominalPlant(), NominalPlant()), eq27()[:50], cycles=1)
    for how in (copy.deepcopy, lambda v: pickle.loads(pickle.dumps(v))):
        clone = how(fast)
        _assert_same_state(clone, fast, tol=0.0)
        np.testing.assert_array_equal(clone.act((0.1, 0.0), (0.2, 0.0)), fast.act((0.1, 0.0), (0.2, 0.0)))
        _assert_same_state(clone, fast, tol=0.0)


def test_the_learning_step_compiles_without_reference_counts_on_this_numba():
    """`_learn` allocates nothing, so it is compiled without numba's reference counts (its pieces cost ~3 % with
    them); the option is private: a numba that drops it falls back to the counts, and this test says so."""
    assert K._without_refcounts() == {"_nrt": False}
