"""LQR and constrained MPC on the nominal model (controllers/model_based.py): the Riccati gain against an
independent value iteration, the MPC's first move equal to the LQR's when no constraint is active, the
constraints honoured when active, and integral action removing a steady error the model does not know of."""

from __future__ import annotations

import numpy as np
import pytest
from wmr_sim.controllers.model_based import (
    LQRVelocityLoop,
    LQRWeights,
    MPCSettings,
    MPCVelocityLoop,
    feedforward,
    lqr_gain,
)
from wmr_sim.controllers.nominal import NominalModel

from wmr_sim.tasks import commands as cmd
from wmr_sim.tasks.episodes import run_velocity_episode
from wmr_sim.tasks.nominal_plant import NominalPlant

MODEL = NominalModel()


def test_lqr_gain_is_the_riccati_fixed_point():
    A, B, _ = MODEL.discretize((0.6, -0.6), (0.0, 0.0))
    dt = MODEL.dt
    A_aug = np.block([[A, np.zeros((2, 2))], [dt * np.eye(2), np.eye(2)]])
    B_aug = np.vstack([B, np.zeros((2, 2))])
    Q, R = np.diag([1e4, 1e3, 1e4, 1e4]), 1e-2 * np.eye(2)
    K, P = lqr_gain(A_aug, B_aug, Q, R)
    # value iteration of the finite-horizon Riccati recursion, independent of scipy, converges to the same P, K
    Pk = Q.copy()
    for _ in range(20000):
        Kk = np.linalg.solve(R + B_aug.T @ Pk @ B_aug, B_aug.T @ Pk @ A_aug)
        Pn = Q + A_aug.T @ Pk @ (A_aug - B_aug @ Kk)
        if np.allclose(Pn, Pk, rtol=1e-13, atol=0):
            break
        Pk = Pn
    np.testing.assert_allclose(P, Pk, rtol=1e-8)
    np.testing.assert_allclose(K, Kk, rtol=1e-8)
    assert max(abs(np.linalg.eigvals(A_aug - B_aug @ K))) < 1.0  # the closed loop is stable


def _augmented(R):
    A, B, _ = MODEL.discretize(R, (0.0, 0.0))
    A_aug = np.block([[A, np.zeros((2, 2))], [MODEL.dt * np.eye(2), np.eye(2)]])
    return A_aug, np.vstack([B, np.zeros((2, 2))])


@pytest.mark.parametrize(
    ("here", "there"), [((0.0, 0.0), (0.5, 0.8)), ((0.6, -0.6), (0.62, -0.55)), ((1.0, 2.0), (0, 0))]
)
def test_lqr_from_the_last_gain_is_the_schur_solution(here, there):
    """Newton–Kleinman from a neighbouring operating point's gain (what the loop does every step) gives the DARE's
    stabilising solution to a few ulps of the Schur method's."""
    Q, R = np.diag([1e4, 1e3, 1e7, 1e7]), np.eye(2)
    K0, _ = lqr_gain(*_augmented(there), Q, R)
    K, P = lqr_gain(*_augmented(here), Q, R, start=K0)
    Ks, Ps = lqr_gain(*_augmented(here), Q, R)
    np.testing.assert_allclose(K, Ks, rtol=1e-10, atol=1e-10 * np.abs(Ks).max())
    np.testing.assert_allclose(P, Ps, rtol=1e-10, atol=1e-10 * np.abs(Ps).max())


@pytest.mark.parametrize(
    "start", [np.zeros((2, 4)), np.full((2, 4), 1e6), np.full((2, 4), np.nan), -100 * np.ones((2, 4))]
)
def test_lqr_from_a_start_that_does_not_stabilise_falls_back_to_schur(start):
    A, B = _augmented((0.5, 0.8))
    Q, R = np.diag([1e4, 1e3, 1e7, 1e7]), np.eye(2)
    K, _ = lqr_gain(A, B, Q, R, start=start)
    Ks, _ = lqr_gain(A, B, Q, R)
    np.testing.assert_allclose(K, Ks, rtol=1e-10)
    assert max(abs(np.linalg.eigvals(A - B @ K))) < 1.0


def test_the_compiled_linear_algebra_is_numpys():
    """The Newton–Kleinman kernel's own loops: the solve against numpy's (and a singular matrix refused), the Stein
    equation against scipy's, and its Lyapunov test of stability against the eigenvalues, on random matrices."""
    from scipy.linalg import solve_discrete_lyapunov
    from wmr_sim.controllers.model_based import _positive_definite, _solve, _stein

    rng = np.random.default_rng(0)
    for n in (2, 4, 16):
        M, b = rng.normal(size=(n, n)), rng.normal(size=(n, 3))
        x, ok = _solve(M, b)
        assert ok
        np.testing.assert_allclose(x, np.linalg.solve(M, b), rtol=1e-9, atol=1e-12)
    M[:, 1] = 0.0
    assert not _solve(M, b)[1]
    stable = 0
    for _ in range(200):
        A = rng.normal(size=(4, 4)) * rng.uniform(0.1, 0.6)
        radius = max(abs(np.linalg.eigvals(A)))
        if abs(radius - 1.0) < 1e-3:
            continue  # too close to the boundary to tell in floating point
        X, ok = _stein(A, np.eye(4))
        assert (ok and _positive_definite(X)) == (radius < 1.0), radius
        stable += radius < 1.0
        if radius < 1.0:
            np.testing.assert_allclose(X, solve_discrete_lyapunov(A.T, np.eye(4)), rtol=1e-8, atol=1e-10)
    assert 20 < stable < 180  # both kinds were tried


def test_feedforward_holds_the_command():
    R, R_d = np.array([0.3, 0.2]), np.array([0.6, -0.5])
    u = feedforward(MODEL, R, R_d)
    A, B, D = MODEL.discretize(R, (0.0, 0.0))
    np.testing.assert_allclose(A @ R_d + B @ u + D, R_d, atol=1e-12)


def test_mpc_first_move_is_the_lqr_move_when_no_constraint_is_active():
    mpc = MPCVelocityLoop(MPCSettings(horizon=8, tolerance=1e-9))
    lqr = LQRVelocityLoop(LQRWeights(q_v=1e4, q_w=1e3, r=mpc.cfg.r), integral=False)
    for R, R_d in (((0.50, -0.40), (0.52, -0.45)), ((0.0, 0.0), (0.02, 0.05)), ((0.9, 0.5), (0.88, 0.55))):
        mpc.reset()
        u_mpc, u_lqr = np.array(mpc.act(R, R_d)), np.array(lqr.act(R, R_d))
        assert np.abs(u_lqr).max() < 40.0  # no constraint active
        np.testing.assert_allclose(u_mpc, u_lqr, atol=1e-4, rtol=1e-6)


@pytest.mark.parametrize("horizon", [1, 4, 10])
def test_the_condensed_qp_is_the_horizon_written_out(horizon):
    """H = GᵀQ̄G + rI and g of the condensed QP, with G's blocks A^{i−j} B (i ≥ j) placed by one index, are the
    one-step predictions stacked by hand: R(k+1) = A R(k) + B u(k) + D over the horizon, the terminal weight the
    Riccati P — to the last digit (the same products)."""
    mpc = MPCVelocityLoop(MPCSettings(horizon=horizon))
    R, R_d = np.array((0.4, -0.2)), np.array((0.45, -0.1))
    H, g = mpc.qp(R, R_d)
    A, B, D = MODEL.discretize(R, (0.0, 0.0))
    n = horizon
    G = np.zeros((2 * n, 2 * n))
    for i in range(n):
        for j in range(i + 1):
            G[2 * i : 2 * i + 2, 2 * j : 2 * j + 2] = np.linalg.matrix_power(A, i - j) @ B
    Qbar = np.kron(np.eye(n), np.diag([mpc.cfg.q_v, mpc.cfg.q_w]))
    _, P = lqr_gain(A, B, np.diag([mpc.cfg.q_v, mpc.cfg.q_w]), mpc.cfg.r * np.eye(2))
    Qbar[-2:, -2:] = P
    np.testing.assert_allclose(H, G.T @ Qbar @ G + mpc.cfg.r * np.eye(2 * n), rtol=1e-12)
    free, acc, Ak = np.zeros((n, 2)), np.zeros(2), np.eye(2)
    for i in range(n):
        acc = acc + Ak @ D
        Ak = A @ Ak
        free[i] = Ak @ R + acc
    uff = np.tile(np.linalg.solve(B, R_d - A @ R_d - D), n)
    np.testing.assert_allclose(g, G.T @ Qbar @ (free - R_d).ravel() - mpc.cfg.r * uff, rtol=1e-10, atol=1e-9)


def test_mpc_honours_the_torque_and_torque_rate_limits():
    ep = run_velocity_episode(NominalPlant(), MPCVelocityLoop(MPCSettings(torque_rate_limit=2.0)), cmd.velocity_test())
    tau = ep.torque
    assert np.abs(tau).max() <= 40.0 + 1e-9
    assert np.abs(np.diff(np.vstack([np.zeros((1, 2)), tau]), axis=0)).max() <= 2.0 + 1e-4
    # and the torque limit binds on eq. (28)'s jump without a rate limit
    ep = run_velocity_episode(NominalPlant(), MPCVelocityLoop(), cmd.velocity_test())
    assert np.abs(ep.torque).max() == pytest.approx(40.0)


class _Damped(NominalPlant):
    """The nominal plant with an unmodelled viscous wheel-bearing torque 2 N m s/rad · φ̇ on each wheel."""

    def step(self, u):
        v, w = self.true_velocity()
        r, b = 0.125, 0.265
        rates = np.array([(v - b * w) / r, (v + b * w) / r])
        return super().step(np.asarray(u, dtype=float) - 2.0 * rates)


def test_integral_action_removes_the_steady_error_the_model_leaves_out():
    hold = np.tile([0.5, 0.3], (300, 1))
    with_i = run_velocity_episode(_Damped(), LQRVelocityLoop(), hold)
    without = run_velocity_episode(_Damped(), LQRVelocityLoop(integral=False), hold)
    e_i = np.abs(with_i.R_true[-50:] - hold[-50:]).max()
    e_p = np.abs(without.R_true[-50:] - hold[-50:]).max()
    assert e_p > 1e-3 and e_i < 0.05 * e_p, (e_i, e_p)


def test_mpc_with_preview_beats_the_one_step_lag_floor():
    """A loop that sees only R_d(n) cannot beat the floor (its torque at n first shows at n+1); with the coming
    commands known (the supervised drive's) the MPC acts ahead of them."""
    from wmr_sim.tasks.metrics import one_step_lag_floor

    commands = cmd.supervised_drive()
    fv, fw = one_step_lag_floor(commands)
    held = run_velocity_episode(NominalPlant(), MPCVelocityLoop(), commands).rms
    ahead = run_velocity_episode(NominalPlant(), MPCVelocityLoop(MPCSettings(preview=True)), commands).rms
    assert held[0] > 0.5 * fv  # without preview: on the order of the floor
    assert ahead[0] < 0.25 * fv and ahead[1] < 0.25 * fw, (ahead, (fv, fw))


def test_offset_free_mpc_removes_the_steady_error_the_model_leaves_out():
    """The disturbance estimate (MPCSettings.disturbance_filter) is the MPC's integral action: on the damped plant
    the plain MPC keeps the error the model leaves out (≈ 2 N m s/rad · φ̇ over the torque weight), the offset-free
    one removes it."""
    hold = np.tile([0.5, 0.3], (300, 1))
    plain = run_velocity_episode(_Damped(), MPCVelocityLoop(MPCSettings(disturbance_filter=0.0)), hold)
    free = run_velocity_episode(_Damped(), MPCVelocityLoop(MPCSettings(disturbance_filter=0.5)), hold)
    e_f = np.abs(free.R_true[-50:] - hold[-50:]).max()
    e_p = np.abs(plain.R_true[-50:] - hold[-50:]).max()
    assert e_p > 1e-3 and e_f < 0.05 * e_p, (e_f, e_p)


def test_mpc_settings_refuse_a_disturbance_filter_outside_0_1():
    with pytest.raises(ValueError, match="disturbance_filter"):
        MPCSettings(disturbance_filter=1.5)
