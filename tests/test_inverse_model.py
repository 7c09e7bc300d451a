"""controllers.inverse_model: the inputs of eqs. (21), (22), the batched sensitivities (eqs. 4, 5), the
Levenberg–Marquardt step (eqs. 23-25) and the model's fit on drives of a closed loop without MuJoCo.

References: input entries written out from the paper's lists for a hand pose window; the Jacobian from
torch autograd; LM on targets of a "teacher" net of the same shape (a realisable fit: zero error exists).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from conftest import Deadbeat
from wmr_sim.controllers.inverse_model import (
    N_FUTURE,
    N_PAST,
    InverseModelConfig,
    InverseVelocityModel,
    angular_inputs,
    batch_forward,
    levenberg_marquardt,
    linear_inputs,
    output_jacobian,
    pose_windows,
)
from wmr_sim.controllers.mlp import MLP

from wmr_sim.tasks.commands import supervised_drive as eq27
from wmr_sim.tasks.episodes import run_velocity_episode
from wmr_sim.tasks.metrics import one_step_lag_floor
from wmr_sim.tasks.nominal_plant import NominalPlant

DT = 0.02


def _hand_window() -> np.ndarray:
    """Poses n−5 … n+2 (index k = 0..7, n at k = 5): x_k = k(k+1)/2, y_k = −k², θ_k = 0.05 k²."""
    k = np.arange(8, dtype=float)
    return np.column_stack([k * (k + 1) / 2, -(k**2), 0.05 * k**2])


def _rot(dx, dy, a):
    return math.cos(a) * dx - math.sin(a) * dy, math.sin(a) * dx + math.cos(a) * dy


# ------------------------------------------------------------------------------------------------ inputs
def test_linear_inputs_follow_eq21_order_and_signs():
    w = _hand_window()
    X = linear_inputs(w[None], "global", 0.5)
    assert X.shape == (1, 12)
    x, y = w[:, 0], w[:, 1]
    n = N_PAST
    expected = [
        x[n + 2] - x[n + 1],
        y[n + 2] - y[n + 1],
        x[n + 1] - x[n],
        y[n + 1] - y[n],  # planned
        x[n - 1] - x[n],
        y[n - 1] - y[n],
        x[n - 2] - x[n - 1],
        y[n - 2] - y[n - 1],  # past, backward
        x[n - 3] - x[n - 2],
        y[n - 3] - y[n - 2],
        x[n - 4] - x[n - 3],
        y[n - 4] - y[n - 3],
    ]
    np.testing.assert_allclose(X[0], np.array(expected) / 0.5, rtol=0, atol=1e-12)
    # a few entries by hand: x(n+2) − x(n+1) = 28 − 21, y(n−1) − y(n) = −16 + 25, y(n−4) − y(n−3) = −1 + 4
    assert X[0, 0] == 7 / 0.5 and X[0, 5] == 9 / 0.5 and X[0, 11] == 3 / 0.5
    assert X[0, 4] < 0  # the past displacements point backwards (x(n−1) − x(n))


def test_angular_inputs_follow_eq22_seven_forward_triples():
    w = _hand_window()
    X = angular_inputs(w[None], "global", 0.5)
    assert X.shape == (1, 21)
    triples = X[0].reshape(7, 3)
    for k, b in enumerate(range(7, 0, -1)):  # (n+1 → n+2) first, then (n → n+1), …, (n−5 → n−4)
        np.testing.assert_allclose(triples[k], (w[b] - w[b - 1]) / 0.5, atol=1e-12)
    # by hand: the first triple (28 − 21, −49 + 36, 0.05 (49 − 36)); the last (1, −1, 0.05)
    np.testing.assert_allclose(triples[0], np.array([7.0, -13.0, 0.65]) / 0.5, atol=1e-12)
    np.testing.assert_allclose(triples[-1], np.array([1.0, -1.0, 0.05]) / 0.5, atol=1e-12)


def test_angular_inputs_wrap_the_heading_difference():
    w = np.zeros((8, 3))
    w[:, 2] = [3.0, 3.05, 3.1, 3.13, -3.13, -3.1, -3.05, -3.0]  # crossing ±π, turning left throughout
    X = angular_inputs(w[None], "global", 1.0)[0].reshape(7, 3)
    np.testing.assert_allclose(X[3, 2], 2 * math.pi - 6.26, atol=1e-12)  # (n−2 → n−1): +0.0232 rad, not −6.26
    assert (X[:, 2] > 0).all() and (np.abs(X[:, 2]) < 0.1).all()


def test_body_frame_is_the_global_frame_rotated_by_minus_theta_n():
    w = _hand_window()
    th_n = w[N_PAST, 2]
    for fn, stride in ((linear_inputs, 2), (angular_inputs, 3)):
        g = fn(w[None], "global", 1.0)[0]
        b = fn(w[None], "body", 1.0)[0]
        for k in range(0, len(g), stride):
            np.testing.assert_allclose(b[k : k + 2], _rot(g[k], g[k + 1], -th_n), atol=1e-12)
        if stride == 3:
            np.testing.assert_allclose(b[2::3], g[2::3], atol=1e-15)  # dθ is frame-free


def test_rotating_the_trajectory_leaves_body_inputs_unchanged_and_changes_global_ones():
    w = _hand_window()
    for a in (0.7, math.pi / 2, math.pi, -2.0):
        moved = w.copy()
        moved[:, 0], moved[:, 1] = _rot(w[:, 0], w[:, 1], a)
        moved[:, :2] += [3.0, -1.0]  # and shifted
        moved[:, 2] += a
        for fn in (linear_inputs, angular_inputs):
            np.testing.assert_allclose(fn(moved[None], "body", DT), fn(w[None], "body", DT), atol=1e-9)
            g0, g1 = fn(w[None], "global", DT), fn(moved[None], "global", DT)
            assert np.abs(g1 - g0).max() > 1.0  # the paper's global frame sees the rotation


def test_pose_windows_indices():
    poses = np.arange(30, dtype=float).reshape(10, 3)
    win, idx = pose_windows(poses)
    assert win.shape == (10 - N_PAST - N_FUTURE, 8, 3)
    np.testing.assert_array_equal(idx, np.arange(N_PAST, 10 - N_FUTURE))
    np.testing.assert_array_equal(win[0], poses[0:8])  # n = 5: poses n−5 … n+2
    np.testing.assert_array_equal(win[-1], poses[2:10])


# ----------------------------------------------------------------------------------------- Jacobian, LM
@pytest.mark.parametrize("abc", [(1.0, 1.0, 1.0), (1.5, 0.7, 2.0)])
def test_output_jacobian_matches_autograd(abc):
    a, b, c = abc
    rng = np.random.default_rng(7)
    net = MLP(5, 4, 2, rng=rng, a=a, b=b, c=c, init=0.8)  # large weights: tanh far from linear
    X = rng.normal(size=(6, 5))
    Z, Xb, Yb = batch_forward(net, X)
    Jac = output_jacobian(net, Xb, Yb)
    assert Jac.shape == (6, 2, net.W1.size + net.W2.size)
    W1 = torch.tensor(net.W1, requires_grad=True)
    W2 = torch.tensor(net.W2, requires_grad=True)
    Xt = torch.tensor(X)
    Xbt = torch.cat([torch.ones(6, 1, dtype=torch.float64), Xt], 1)
    Ybt = torch.cat([torch.ones(6, 1, dtype=torch.float64), a * torch.tanh(b * (Xbt @ W1.T))], 1)
    Zt = c * (Ybt @ W2.T)
    np.testing.assert_allclose(Z, Zt.detach().numpy(), rtol=1e-13, atol=1e-14)
    for i in range(6):
        for k in range(2):
            g1, g2 = torch.autograd.grad(Zt[i, k], (W1, W2), retain_graph=True)
            ref = np.concatenate([g1.numpy().ravel(), g2.numpy().ravel()])  # packed: W1 then W2, row-major
            np.testing.assert_allclose(Jac[i, k], ref, rtol=1e-12, atol=1e-14)


def _teacher_problem(seed: int, shape=(3, 4, 2), n=100):
    rng = np.random.default_rng(seed)
    teacher = MLP(*shape, rng=rng, init=1.0)
    X = rng.uniform(-1.0, 1.0, size=(n, shape[0]))
    T, _, _ = batch_forward(teacher, X)
    student = MLP(*shape, rng=np.random.default_rng(1000 + seed), init=0.1)  # the paper's initial range
    return student, X, T


@pytest.mark.parametrize("seed", [1, 3, 5, 9])
def test_lm_fits_a_teacher_net_to_rounding(seed):
    # A realisable fit (same shape, zero error exists): near the optimum LM is Gauss–Newton, which converges
    # quadratically, so it reaches rounding rather than a tolerance (1e-6 leaves 10 orders of margin above
    # the ~1e-16 reached). LM is local: from some starts (seeds 0, 2, 4 here) it stops on a plateau of ε, a
    # local minimum of the fit; those seeds are not used.
    student, X, T = _teacher_problem(seed)
    r = levenberg_marquardt(student, X, T, iterations=300, xi0=1e-2)
    Z, _, _ = batch_forward(student, X)
    assert np.sqrt(np.mean((Z - T) ** 2)) < 1e-6
    assert r.eps_history[-1] < 1e-10 * r.eps_history[0]


def test_lm_eps_decreases_strictly_and_xi_follows_the_schedule():
    student, X, T = _teacher_problem(0)
    w0 = (student.W1.copy(), student.W2.copy())
    Z0, _, _ = batch_forward(student, X)
    r = levenberg_marquardt(student, X, T, iterations=40, xi0=1e-2, xi_down=0.1, xi_up=10.0)
    h = np.array(r.eps_history)
    assert len(h) == r.accepted + 1  # ε before, then after each accepted step
    assert h[0] == pytest.approx(0.5 * np.sum((T - Z0) ** 2))  # eq. (24)
    assert (np.diff(h) < 0).all()  # strictly down on accepted steps
    # ξ ÷10 after each accepted step, ×10 after each rejected one
    assert r.xi == pytest.approx(1e-2 * 0.1**r.accepted * 10.0 ** (r.tried - r.accepted), rel=1e-9)
    Z, _, _ = batch_forward(student, X)
    assert 0.5 * np.sum((T - Z) ** 2) == pytest.approx(h[-1])  # the net holds the last accepted weights
    assert not np.array_equal(student.W1, w0[0])
    # one iteration with a cautious ξ (a short, gradient-like step): the first try is accepted, ξ goes down
    s1, X1, T1 = _teacher_problem(0)
    r1 = levenberg_marquardt(s1, X1, T1, iterations=1, xi0=1.0)
    assert (r1.tried, r1.accepted) == (1, 1) and r1.xi == pytest.approx(0.1)
    assert r1.eps_history[1] < r1.eps_history[0]


def test_lm_with_weight_decay_converges_to_a_stationary_point_of_the_regularised_objective():
    # ε(W) = ½ EᵀE + ½ λ ‖W‖²: at LM's fixed point its gradient, GᵀE + λW (E = T − Z, G = ∂E/∂W), vanishes.
    # Checked against torch autograd of the same objective, which also checks eq. (25)'s regularised step.
    lam = 1e-2
    student, X, T = _teacher_problem(1)
    r = levenberg_marquardt(student, X, T, iterations=300, xi0=1e-2, weight_decay=lam)
    assert (np.diff(r.eps_history) < 0).all()
    W1 = torch.tensor(student.W1, requires_grad=True)
    W2 = torch.tensor(student.W2, requires_grad=True)
    Xb = torch.cat([torch.ones(len(X), 1, dtype=torch.float64), torch.tensor(X)], dim=1)
    Y = torch.cat([torch.ones(len(X), 1, dtype=torch.float64), torch.tanh(Xb @ W1.T)], dim=1)
    E = torch.tensor(T) - Y @ W2.T
    eps = 0.5 * (E**2).sum() + 0.5 * lam * ((W1**2).sum() + (W2**2).sum())
    assert float(eps.detach()) == pytest.approx(r.eps_history[-1], rel=1e-12)
    eps.backward()
    grad = np.concatenate([W1.grad.numpy().ravel(), W2.grad.numpy().ravel()])
    w = np.concatenate([student.W1.ravel(), student.W2.ravel()])
    # the gradient is ~0 relative to either of its two parts (each of size λ‖W‖ at the optimum)
    assert np.linalg.norm(grad) < 1e-6 * lam * np.linalg.norm(w)
    # the penalty shrinks the weights against the exact (λ = 0) fit from the same start
    s0, X0, T0 = _teacher_problem(1)
    levenberg_marquardt(s0, X0, T0, iterations=300, xi0=1e-2)
    assert np.linalg.norm(w) < np.linalg.norm(np.concatenate([s0.W1.ravel(), s0.W2.ravel()]))


def test_lm_keeps_the_weights_when_no_step_helps():
    student, X, _ = _teacher_problem(2)
    T, _, _ = batch_forward(student, X)  # already exact: ε = 0, nothing can lower it
    W1 = student.W1.copy()
    r = levenberg_marquardt(student, X, T, iterations=5, xi0=1e-2, xi_max=1e3)
    assert r.accepted == 0 and r.eps_history == [0.0]
    np.testing.assert_array_equal(student.W1, W1)
    assert r.xi > 1e3  # grown past xi_max, then given up


# ------------------------------------------------------------------------------- fit on closed-loop drives
def _drive(commands: np.ndarray):
    ep = run_velocity_episode(NominalPlant(dt=DT), Deadbeat(), commands)
    return ep.pose_odom, ep.R_d


@pytest.fixture(scope="module")
def fitted():
    drive = _drive(eq27())
    model = InverseVelocityModel(InverseModelConfig(iterations=30), dt=DT, rng=np.random.default_rng(0))
    results = model.fit([drive])
    return model, drive, results


def test_the_deadbeat_loop_tracks_eq27_at_the_one_step_lag_floor():
    ep = run_velocity_episode(NominalPlant(dt=DT), Deadbeat(), eq27())
    fv, fw = one_step_lag_floor(ep.R_d)
    ev, ew = ep.rms
    # R(n) ≈ R_d(n−1): the error is the command's own step (the floor), within 10 % (the coupling terms
    # change over Δ)
    assert ev == pytest.approx(fv, rel=0.1) and ew == pytest.approx(fw, rel=0.1)
    assert np.abs(ep.torque).max() < 40.0  # never saturated


def test_fit_on_a_drive_infers_held_out_commands(fitted):
    model, drive, results = fitted
    assert len(results["linear"]) == len(results["angular"]) == 1  # 993 samples: one window of m = 1000
    for r in results["linear"] + results["angular"]:
        assert r.accepted > 0 and (np.diff(r.eps_history) < 0).all()
    # held out: eq. (27) scaled by 0.8, inside the trained domain but a different trajectory. A model that
    # answered the previous command would score the one-step-lag floor; the inverse model sees the planned
    # displacements n → n+1 → n+2, which the commands n, n+1 produced, so it must do far better.
    commands = 0.8 * eq27()
    fv, fw = one_step_lag_floor(commands)
    ev, ew = model.evaluate(*_drive(commands))
    # measured: 0.14 and 0.13 of the floors (0.01 and 0.13 without the weight decay, which trades a little
    # fit for bounded answers off the data: test_weight_decay_pins_the_directions_the_data_never_excite)
    assert ev < 0.2 * fv and ew < 0.25 * fw
    # infer() on one window is the same net as the batch evaluation
    poses, cmds = drive
    win, idx = pose_windows(poses)
    Xl, Tv, Xa, Tw = model.training_set(poses, cmds)
    Zv, _, _ = batch_forward(model.linear, Xl)
    Zw, _, _ = batch_forward(model.angular, Xa)
    for j in (0, 300, len(idx) - 1):
        np.testing.assert_allclose(model.infer(win[j]), (Zv[j, 0], Zw[j, 0]), rtol=1e-12, atol=1e-14)
    np.testing.assert_array_equal(Tv[:, 0], cmds[idx, 0])  # the active target is v_d(n), the dummy v_d(n+1)
    np.testing.assert_array_equal(Tw[:, 1], cmds[idx + 1, 1])


def test_body_frame_model_is_heading_invariant(fitted):
    model, (poses, cmds), _ = fitted
    a = 2.5  # the same drive from heading 2.5 rad (the nominal plant is invariant under a rotation)
    turned = poses.copy()
    turned[:, 0], turned[:, 1] = _rot(poses[:, 0], poses[:, 1], a)
    turned[:, 2] += a
    np.testing.assert_allclose(model.evaluate(turned, cmds), model.evaluate(poses, cmds), rtol=1e-9)


def test_state_dict_round_trip_and_wrong_shapes(fitted):
    model = fitted[0]
    state = model.state_dict()
    assert {k: v.shape for k, v in state.items()} == {
        "linear.W1": (10, 13),
        "linear.W2": (2, 11),
        "angular.W1": (10, 22),
        "angular.W2": (2, 11),
    }
    fresh = InverseVelocityModel(InverseModelConfig(), dt=DT, rng=np.random.default_rng(9))
    w = _hand_window()
    assert fresh.infer(w) != model.infer(w)
    fresh.load_state_dict(state)
    assert fresh.infer(w) == model.infer(w)
    state["linear.W1"][0, 0] += 1.0  # a copy: the model is untouched
    assert model.state_dict()["linear.W1"][0, 0] != state["linear.W1"][0, 0]
    bad = dict(model.state_dict(), **{"angular.W1": np.zeros((10, 13))})
    with pytest.raises(ValueError, match=r"angular.W1.*\(10, 13\).*\(10, 22\)"):
        fresh.load_state_dict(bad)
    missing = {k: v for k, v in model.state_dict().items() if k != "linear.W2"}
    with pytest.raises(ValueError, match="missing 'linear.W2'"):
        fresh.load_state_dict(missing)


def _off_data_response(net, X: np.ndarray) -> float:
    """Mean |Δ output| when the input leaves the data's mean by 0.5 (m/s) along the half of the input
    directions with the least variance in X, the directions the supervised drive hardly excites."""
    mu = X.mean(axis=0)
    _, V = np.linalg.eigh(np.cov(X, rowvar=False))  # eigenvalues ascending
    low = V[:, : X.shape[1] // 2]
    probe = mu + 0.5 * np.random.default_rng(0).standard_normal((200, low.shape[1])) @ low.T
    z0, _, _ = batch_forward(net, mu[None])
    z, _, _ = batch_forward(net, probe)
    return float(np.abs(z[:, 0] - z0[0, 0]).mean())


@pytest.mark.slow
def test_the_lm_step_jacobian_is_the_negated_output_jacobian_to_the_bit():
    """Levenberg–Marquardt's G = ∂E/∂W (eq. (25)), built in one buffer, is −∂z/∂W of eqs. (4), (5) exactly: the same
    bits, the signs of its zeros included (a fit is the same to the last digit as with the negated copy)."""
    from wmr_sim.controllers.inverse_model import _error_jacobian, batch_forward, output_jacobian

    rng = np.random.default_rng(3)
    for inputs, hidden, outputs in ((21, 10, 2), (12, 10, 2), (3, 4, 3)):
        net = MLP(inputs, hidden, outputs, rng=rng, init=0.5)
        _, Xb, Yb = batch_forward(net, rng.normal(size=(57, inputs)))
        old = -output_jacobian(net, Xb, Yb).reshape(57 * outputs, -1)
        new = _error_jacobian(net, Xb, Yb)
        assert new.shape == old.shape and new.tobytes() == old.tobytes()


@pytest.mark.slow
def test_weight_decay_pins_the_directions_the_data_never_excite():
    """The cause of the PNC's seed failures: eq. (27)'s drive excites a few of the 12 / 21 input directions,
    so ε = ½ EᵀE (eq. (24)) leaves the weights along the others at their random initial values, and what
    the net answers off the data (a drive from rest) is a draw of the initial weights. ½ λ ‖W‖² pulls them
    to zero: the answer along those directions shrinks (measured 0.09–0.24 → 0.001 for the linear net,
    0.14–0.22 → 0.02–0.03 for the angular), whatever the initial weights."""
    drive = _drive(eq27())
    for seed in (0, 1, 2):
        resp = {}
        for lam in (0.0, 1e-3):
            model = InverseVelocityModel(InverseModelConfig(weight_decay=lam), dt=DT, rng=np.random.default_rng(seed))
            model.fit([drive], passes=3)  # three passes, as over the three supervised cycles of `wmr train`
            Xl, _, Xa, _ = model.training_set(*drive)
            resp[lam] = (_off_data_response(model.linear, Xl), _off_data_response(model.angular, Xa))
        assert resp[0.0][0] > 0.05 and resp[0.0][1] > 0.05, resp  # unregularised: set by the initial weights
        assert resp[1e-3][0] < 0.1 * resp[0.0][0] and resp[1e-3][1] < 0.3 * resp[0.0][1], (seed, resp)


@pytest.mark.parametrize(
    "field, value",
    [
        ("hidden", 0),
        ("weight_decay", -1e-3),
        ("weight_decay", float("inf")),
        ("frame", "world"),
        ("iterations", 2.5),
        ("window", 5),
        ("xi0", 0.0),
        ("xi_down", 2.0),
        ("init_range", float("nan")),
    ],
)
def test_inverse_model_config_bad_values(field, value):
    with pytest.raises(ValueError, match="InverseModelConfig"):
        InverseModelConfig(**{field: value})
