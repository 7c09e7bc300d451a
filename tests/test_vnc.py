"""The DHP VNC: eq. (14) and eq. (18) against finite differences, the update rule, learning, determinism."""

import dataclasses

import numpy as np
import pytest
from wmr_sim.controllers.nominal import NominalModel
from wmr_sim.controllers.vnc import VNC, DivergenceError, VNCConfig, action_gradient, critic_target, utility

from wmr_sim.tasks.commands import supervised_drive as eq27
from wmr_sim.tasks.episodes import TrainingDiverged, run_velocity_episode, supervised_drive
from wmr_sim.tasks.nominal_plant import NominalPlant


def _vnc(seed=0, **kw):
    return VNC(VNCConfig(**kw), model=NominalModel(), rng=np.random.default_rng(seed))


def _hand_case():
    """A small, fixed operating point: moving forward and turning, with a non-trivial critic output."""
    model = NominalModel()
    R = np.array([0.6, -0.8])
    Rd = np.array([0.65, -0.7])
    u = np.array([3.0, -2.0])
    lam_next = np.array([0.04, -0.02])
    return model, R, Rd, u, lam_next


def test_action_gradient_eq14_matches_finite_differences_of_J():
    """J(n) = U(n) + η J(n+1) and, to first order, J(n+1) = λ°(n+1)·R(n+1): ∂J/∂u = η B̄ᵀλ° (eq. 14)."""
    model, R, Rd, u, lam = _hand_case()
    eta = 0.9
    _, _, Bbar = model.predict(R, u)

    def J(u_):
        R_next, _, _ = model.predict(R, u_)
        return utility(R, Rd) + eta * lam @ R_next

    h = 1e-4  # J is linear in u (f is affine in u): central differences are exact up to rounding
    fd = np.array([(J(u + h * e) - J(u - h * e)) / (2 * h) for e in np.eye(2)])
    np.testing.assert_allclose(action_gradient(lam, Bbar, eta), fd, rtol=1e-7, atol=1e-12)


def test_critic_target_eq18_matches_finite_differences_through_model_and_action():
    """λ°(n) = d/dR(n) [U(n) + η λ°(n+1)·R(n+1)(R(n), u(R(n)))] with the model linearised at n (eq. 18)."""
    model, R, Rd, _, lam = _hand_case()
    eta = 0.9
    vnc = _vnc(seed=4, init_range=0.6)  # a non-trivial action network
    scale = vnc.config.torque_scale

    xs = np.array(vnc.config.input_scale)

    def u_of(R_):
        z, _, _ = vnc.action.forward(np.concatenate([R_, Rd]) * xs)
        return scale * z

    u0 = u_of(R)
    Abar, Bbar, Dbar = model.discretize(R, u0)  # the operating point stays fixed, as in eq. (11)

    def h_of(R_):
        return utility(R_, Rd) + eta * lam @ (Abar @ R_ + Bbar @ u_of(R_) + Dbar)

    h = 1e-6
    fd = np.array([(h_of(R + h * e) - h_of(R - h * e)) / (2 * h) for e in np.eye(2)])
    _, _, ybar = vnc.action.forward(np.concatenate([R, Rd]) * xs)
    du_dR = scale * vnc.action.input_jacobian(ybar)[:, :2] * xs[:2]
    np.testing.assert_allclose(critic_target(R - Rd, lam, Abar, Bbar, du_dR, eta), fd, rtol=1e-6, atol=1e-10)


def test_one_learning_step_applies_eqs_14_and_20_by_descent():
    vnc = _vnc(seed=1)
    cfg = vnc.config
    R0, Rd0, R1 = np.array([0.2, 0.1]), np.array([0.3, 0.0]), np.array([0.25, 0.05])
    u0 = vnc.act(R0, Rd0)
    A1, A2 = vnc.action.W1.copy(), vnc.action.W2.copy()
    S1, S2 = vnc.shadow_critic.W1.copy(), vnc.shadow_critic.W2.copy()
    xs = np.array(cfg.input_scale)  # every network sees scaled inputs
    x0 = np.concatenate([R0, Rd0]) * xs
    _, xa, ya = vnc.action.forward(x0)
    lam_next, _, _ = vnc.critic.forward(np.concatenate([R1, Rd0]) * xs)  # the measured R(n+1)
    _, Abar, Bbar = vnc.model.predict(R0, u0)
    dz = cfg.torque_scale * action_gradient(lam_next, Bbar, cfg.eta)
    gA1, gA2 = vnc.action.gradients(dz, xa, ya)
    du_dR = cfg.torque_scale * vnc.action.input_jacobian(ya)[:, :2] * xs[:2]  # chain rule through the scale
    target = critic_target(R0 - Rd0, lam_next, Abar, Bbar, du_dR, cfg.eta)
    lam, xs, ys = vnc.shadow_critic.forward(x0)
    gS1, gS2 = vnc.shadow_critic.gradients(lam - target, xs, ys)

    vnc.act(R1, np.array([0.31, 0.0]))  # completes the learning step of (R0, u0) → R1

    np.testing.assert_allclose(vnc.action.W1, A1 - cfg.alpha * gA1, rtol=0, atol=1e-15)
    np.testing.assert_allclose(vnc.action.W2, A2 - cfg.alpha * gA2, rtol=0, atol=1e-15)
    np.testing.assert_allclose(vnc.shadow_critic.W1, S1 - cfg.beta * gS1, rtol=0, atol=1e-15)
    np.testing.assert_allclose(vnc.shadow_critic.W2, S2 - cfg.beta * gS2, rtol=0, atol=1e-15)
    # descending on E(n) (eq. 19) lowers it for a small enough step
    lam_after, _, _ = vnc.shadow_critic.forward(x0)
    assert np.sum((lam_after - target) ** 2) < np.sum((lam - target) ** 2)


def test_critic_copies_shadow_every_k_steps():
    vnc = _vnc(seed=2, critic_sync_every=3)
    R = np.array([0.1, 0.0])
    for n in range(1, 8):
        vnc.act(R + 0.01 * n, np.array([0.5, 0.2]))
        same = np.array_equal(vnc.critic.W1, vnc.shadow_critic.W1)
        assert same == (vnc.n_updates % 3 == 0), n  # equal at the start, then after every 3rd update


def test_frozen_vnc_does_not_change_weights():
    vnc = _vnc(seed=0, learning=False)
    before = vnc.state_dict()
    for n in range(20):
        vnc.act((0.1 * n, 0.0), (0.5, 0.1))
    after = vnc.state_dict()
    assert all(np.array_equal(before[k], after[k]) for k in before)


def test_training_on_the_nominal_plant_cuts_rms_fivefold_in_20_cycles():
    plant = NominalPlant()
    vnc = _vnc(seed=0)
    rv, rw = supervised_drive(plant, vnc, eq27(), cycles=20)
    assert rv[-1] <= rv[0] / 5 and rw[-1] <= rw[0] / 5, (rv[0], rv[-1], rw[0], rw[-1])
    assert np.isfinite(rv).all()


def test_seeded_training_is_bit_identical():
    def run():
        vnc = _vnc(seed=7)
        supervised_drive(NominalPlant(), vnc, eq27()[:300], cycles=3)
        return vnc.state_dict()

    a, b = run(), run()
    assert all(np.array_equal(a[k], b[k]) for k in a)
    c = _vnc(seed=8).state_dict()
    assert not np.array_equal(a["action.W1"], c["action.W1"])


def test_state_dict_roundtrip_gives_same_torques():
    vnc = _vnc(seed=3)
    supervised_drive(NominalPlant(), vnc, eq27()[:200], cycles=2)
    clone = _vnc(seed=99)
    clone.load_state_dict(vnc.state_dict())
    vnc.reset()  # both start a new episode (load_state_dict resets the clone)
    for R in [(0.0, 0.0), (0.5, -0.3), (1.0, 1.5)]:
        np.testing.assert_array_equal(vnc.act(R, (0.4, 0.2)), clone.act(R, (0.4, 0.2)))
    wrong = VNC(VNCConfig(hidden_action=5), model=NominalModel(), rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="action.W1"):
        wrong.load_state_dict(vnc.state_dict())


def test_nan_measurement_stops_with_divergence_error():
    vnc = _vnc(seed=0)
    vnc.act((0.0, 0.0), (0.1, 0.0))
    with pytest.raises(DivergenceError, match="lambda|torque"):
        vnc.act((float("nan"), 0.0), (0.1, 0.0))


def test_exploding_weights_stop_training_naming_cycle_and_quantity():
    vnc = _vnc(seed=0, alpha=80.0, beta=5.0, max_weight=20.0)
    with pytest.raises(TrainingDiverged) as info:
        supervised_drive(NominalPlant(), vnc, eq27(), cycles=5)
    assert info.value.cycle >= 1
    assert any(word in info.value.quantity for word in ("weight", "lambda", "torque")), info.value.quantity
    assert "cycle" in str(info.value)


def test_config_validation_names_the_field():
    with pytest.raises(ValueError, match="VNCConfig.eta"):
        VNCConfig(eta=1.5)
    with pytest.raises(ValueError, match="VNCConfig.hidden_action"):
        VNCConfig(hidden_action=0)
    with pytest.raises(ValueError, match="VNCConfig.critic_input"):
        VNCConfig(critic_input="future")
    assert dataclasses.replace(VNCConfig(), alpha=0.1).alpha == 0.1


def test_velocity_episode_records_one_row_per_step():
    ep = run_velocity_episode(NominalPlant(), _vnc(seed=0), eq27()[:50])
    assert ep.R_true.shape == (50, 2) and ep.torque.shape == (50, 2) and ep.pose.shape == (50, 3)
    assert np.abs(ep.torque).max() <= 40.0


@pytest.mark.slow
def test_defaults_survive_the_first_mujoco_cycles_for_ten_seeds():
    """Divergence strikes in cycle 1, when a random policy meets an untrained critic (with torque_scale 20,
    2 of 20 seeds diverged there). The defaults must learn through it for seeds 0-9, every seed."""
    from wmr_sim.plant.mujoco_plant import Plant

    plant = Plant()
    for seed in range(10):
        vnc = _vnc(seed=seed)
        rv, rw = supervised_drive(plant, vnc, eq27(), cycles=2)
        assert rv[1] < rv[0] and np.isfinite(rw).all(), (seed, rv, rw)
