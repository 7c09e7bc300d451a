"""controllers.nominal: eqs. (7), (9)-(11) against independent references, and against the MuJoCo plant.

References written here from the paper, not from the module: f of eq. (7) from Table 1, the exact
zero-order hold of eq. (10) from `scipy.linalg.expm` of the augmented matrix, Jacobians from central
finite differences.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy.linalg import expm
from wmr_sim.controllers.nominal import NominalModel, zoh_2x2

from wmr_sim.params import TABLE1, RobotParams

DTS = (0.02, 0.05, 0.5, 1.0)
CONVENTIONS = ("physical", "paper")
TOL = 1e-9  # the brief's bound; the Taylor/scaling-and-squaring ZOH is good to ~1e-14


def _k(convention: str) -> float:
    return 1.0 if convention == "physical" else 2.0


def f_ref(R, u, convention="physical", p: RobotParams = TABLE1) -> np.ndarray:
    """Eq. (7) written out: Ṙ = −M⁻¹ C R + M⁻¹ B u with C = [[0, −ω m_c d], [ω m_c d, 0]]."""
    v, w = R
    tl, tr = u
    k = _k(convention)
    return np.array(
        [
            (p.mc * p.d * w * w + k * (tl + tr) / p.r) / p.M11,
            (-p.mc * p.d * w * v + k * p.b * (tr - tl) / p.r) / p.M22,
        ]
    )


def _fd_jacobian(fun, x, h):
    x = np.asarray(x, dtype=float)
    cols = []
    for j in range(x.size):
        e = np.zeros_like(x)
        e[j] = h
        cols.append((fun(x + e) - fun(x - e)) / (2 * h))
    return np.column_stack(cols)


def _operating_points(seed: int, n: int):
    """Random (R, u) over the working range and beyond: |v| <= 2 m/s, |ω| <= 3 rad/s, |τ| <= 40 N m."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (
            np.array([rng.uniform(-2.0, 2.0), rng.uniform(-3.0, 3.0)]),
            rng.uniform(-40.0, 40.0, 2),
        )


def _augmented_zoh(A, Bn, D, dt):
    """expm([[A, B, D], [0, 0, 0]] Δ) = [[Ā, ΓB, ΓD], [0, I, 0], [0, 0, 1]] (eq. (10))."""
    M = np.zeros((5, 5))
    M[:2, :2] = A
    M[:2, 2:4] = Bn
    M[:2, 4] = D
    E = expm(M * dt)
    # sanity of the reference itself: scipy's own round-off is ~1e-14 of the largest entry
    np.testing.assert_allclose(E[2:, 2:], np.eye(3), atol=1e-12 * max(1.0, np.abs(E).max()))
    return E[:2, :2], E[:2, 2:4], E[:2, 4]


def _close(actual, desired, tol=TOL):
    """Absolute tol for entries of order 1, relative tol for large ones."""
    np.testing.assert_allclose(actual, desired, rtol=tol, atol=tol)


# ------------------------------------------------------------------------------------ continuous time
@pytest.mark.parametrize("convention", CONVENTIONS)
def test_f_is_eq7(convention):
    model = NominalModel(b_convention=convention)
    for R, u in _operating_points(1, 50):
        _close(model.f(R, u), f_ref(R, u, convention), 1e-12)


@pytest.mark.parametrize("convention", CONVENTIONS)
def test_jacobians_match_central_finite_differences_of_f(convention):
    """f is quadratic in R and linear in u, so central differences are exact up to round-off (~1e-10)."""
    model = NominalModel(b_convention=convention)
    for R, u in _operating_points(2, 50):
        A, Bn = model.jacobians(R)
        _close(A, _fd_jacobian(lambda x, u=u: f_ref(x, u, convention), R, 1e-5), 1e-8)
        _close(Bn, _fd_jacobian(lambda x, R=R: f_ref(R, x, convention), u, 1e-3), 1e-8)


def test_input_matrix_conventions():
    r, b = TABLE1.r, TABLE1.b
    np.testing.assert_allclose(NominalModel().B, np.array([[1, 1], [-b, b]]) / r)
    np.testing.assert_allclose(NominalModel(b_convention="paper").B, 2 * np.array([[1, 1], [-b, b]]) / r)
    M = np.diag([TABLE1.M11, TABLE1.M22])
    np.testing.assert_allclose(NominalModel().M_inv_B, np.linalg.solve(M, NominalModel().B), rtol=1e-14)
    np.testing.assert_allclose(NominalModel(b_convention="paper").M_inv_B, 2 * NominalModel().M_inv_B, rtol=1e-14)


# -------------------------------------------------------------------------------------- discretisation
@pytest.mark.parametrize("dt", DTS)
@pytest.mark.parametrize("convention", CONVENTIONS)
def test_discretize_and_predict_match_expm_of_the_augmented_matrix(dt, convention):
    model = NominalModel(dt=dt, b_convention=convention)
    for R, u in _operating_points(3, 15):
        A, Bn = model.jacobians(R)
        D = f_ref(R, u, convention) - A @ R - Bn @ u  # eq. (9): D(n) = f(R_n, u_n) − A R_n − B u_n
        Abar_ref, Bbar_ref, Dbar_ref = _augmented_zoh(A, Bn, D, dt)
        Abar, Bbar, Dbar = model.discretize(R, u)
        _close(Abar, Abar_ref)
        _close(Bbar, Bbar_ref)
        _close(Dbar, Dbar_ref)
        R_next_ref = Abar_ref @ R + Bbar_ref @ u + Dbar_ref  # eq. (10)
        R_next, Abar_p, Bbar_p = model.predict(R, u)
        _close(R_next, R_next_ref)
        _close(Abar_p, Abar_ref)
        _close(Bbar_p, Bbar_ref)
        rn, ab, bb = model.predict_floats(float(R[0]), float(R[1]), float(u[0]), float(u[1]))
        assert all(isinstance(x, float) for x in (*rn, *ab, *bb))
        _close(rn, R_next_ref)
        _close(np.reshape(ab, (2, 2)), Abar_ref)
        _close(np.reshape(bb, (2, 2)), Bbar_ref)


@pytest.mark.parametrize("scale", [0.1, 1.0, 5.0, 20.0])
def test_zoh_2x2_matches_expm_for_general_matrices(scale):
    """Including ‖AΔ‖ >> 0.5, which takes the scaling-and-squaring branch."""
    rng = np.random.default_rng(4)
    for _ in range(15):
        A = rng.normal(0.0, scale, (2, 2))
        dt = float(rng.choice(DTS))
        E, G = zoh_2x2(*A.ravel(), dt)
        M = np.zeros((4, 4))
        M[:2, :2] = A
        M[:2, 2:] = np.eye(2)
        ref = expm(M * dt)  # [[e^{AΔ}, Γ], [0, I]]
        for got, want in ((E, ref[:2, :2]), (G, ref[:2, 2:])):
            # relative to the matrix's size: e^{AΔ} can reach e^{±30}; only norm-relative error is meaningful
            np.testing.assert_allclose(np.reshape(got, (2, 2)), want, rtol=0, atol=TOL * max(1.0, np.abs(want).max()))


def test_zoh_2x2_of_zero_is_identity_and_dt():
    E, G = zoh_2x2(0.0, 0.0, 0.0, 0.0, 0.02)
    assert E == (1.0, 0.0, 0.0, 1.0)
    np.testing.assert_allclose(G, (0.02, 0.0, 0.0, 0.02), rtol=1e-15)


@pytest.mark.parametrize("dt", DTS)
def test_eq10_affine_map_at_a_fixed_operating_point(dt):
    """With (R_n, u_n) fixed, eq. (10) is the affine map L(R, u) = Ā R + B̄ u + D̄.

    Its Jacobians are Ā and B̄ everywhere (checked at a point away from the operating point), and at the
    operating point it is the one-step prediction R_n + Γ f(R_n, u_n) that `predict` returns.
    """
    model = NominalModel(dt=dt)
    for Rn, un in _operating_points(5, 20):
        Abar, Bbar, Dbar = model.discretize(Rn, un)

        def L(R, u, Abar=Abar, Bbar=Bbar, Dbar=Dbar):
            return Abar @ R + Bbar @ u + Dbar

        _close(L(Rn, un), model.predict(Rn, un)[0], 1e-12)
        R1, u1 = Rn + (0.3, -0.5), un + (4.0, -7.0)
        _close(_fd_jacobian(lambda x, u1=u1, L=L: L(x, u1), R1, 1e-3), Abar, 1e-8)
        _close(_fd_jacobian(lambda x, R1=R1, L=L: L(R1, x), u1, 1e-3), Bbar, 1e-8)


@pytest.mark.parametrize("dt", DTS)
def test_bbar_is_exactly_the_derivative_of_the_prediction_with_respect_to_u(dt):
    """Γ depends on R only (A(n) does), so R(n+1) = R + Γ f(R, u) is affine in u with slope Γ M⁻¹B = B̄."""
    model = NominalModel(dt=dt)
    for R, u in _operating_points(6, 20):
        J = _fd_jacobian(lambda x, R=R: model.predict(R, x)[0], u, 1e-2)
        _close(J, model.predict(R, u)[2], 1e-9)


def test_abar_is_the_derivative_of_the_prediction_with_respect_to_R_only_to_first_order():
    """Eq. (11) says ∂R(n+1)/∂R(n) = Ā; the prediction R + Γ(R) f(R, u) is nonlinear in R through Γ(R).

    Exactly: ∂/∂R_j [R + Γ f] = (I + Γ A) e_j + (∂Γ/∂R_j) f, and I + Γ A = e^{AΔ} = Ā, so
        ∂R(n+1)/∂R_j(n) = Ā e_j + (∂Γ/∂R_j) f(R, u).
    With Γ = ΔI + AΔ²/2 + O(Δ³), the extra term is (Δ²/2)(∂A/∂R_j) f + O(Δ³): Ā is the derivative
    to first order in Δ, not exactly. Checked: (a) the exact identity, with ∂Γ/∂R_j from finite
    differences of Γ; (b) the Δ² leading term, the remainder bounded by Δ³ ‖A‖ ‖∂A‖ ‖f‖ (three times
    the O(Δ³) coefficient (Δ³/6)‖A∂A + ∂A A‖‖f‖); (c) the gap scales as Δ² (ratio ~4 on halving Δ).
    """
    cv, cw = TABLE1.mc * TABLE1.d / TABLE1.M11, TABLE1.mc * TABLE1.d / TABLE1.M22
    dA = (np.array([[0.0, 0.0], [0.0, -cw]]), np.array([[0.0, 2 * cv], [-cw, 0.0]]))  # ∂A/∂v, ∂A/∂ω
    h = 1e-5
    gaps = {}
    for dt in (0.01, 0.02, 0.05):
        model = NominalModel(dt=dt)
        gaps[dt] = []
        for R, u in _operating_points(7, 20):
            J = _fd_jacobian(lambda x, u=u, model=model: model.predict(x, u)[0], R, h)
            Abar = model.predict(R, u)[1]
            f = f_ref(R, u)
            A = model.jacobians(R)[0]

            def gamma(x, model=model):
                return np.reshape(zoh_2x2(*model.jacobians(x)[0].ravel(), model.dt)[1], (2, 2))

            dGamma_f = np.column_stack([(gamma(R + h * e) - gamma(R - h * e)) @ f / (2 * h) for e in np.eye(2)])
            _close(J, Abar + dGamma_f, 1e-7)  # (a)  central differences: O(h²) + round-off
            lead = 0.5 * dt**2 * np.column_stack([dA[j] @ f for j in range(2)])
            bound = dt**3 * np.abs(A).sum(1).max() * max(np.abs(d).sum(1).max() for d in dA) * np.abs(f).max()
            assert np.abs(J - Abar - lead).max() <= bound + 1e-7  # (b)
            gaps[dt].append(np.abs(J - Abar).max())
    g = {dt: np.array(v) for dt, v in gaps.items()}
    assert g[0.02].max() > 1e-4  # the gap is real: Ā is not the exact derivative of `predict`
    ratio = g[0.02] / g[0.01]
    assert np.all((ratio > 3.0) & (ratio < 5.0))  # (c) Δ² scaling (4 up to O(Δ‖A‖) corrections)


def test_discretize_agrees_with_predict():
    model = NominalModel()
    for R, u in _operating_points(8, 20):
        Abar, Bbar, _ = model.discretize(R, u)
        _, Abar_p, Bbar_p = model.predict(R, u)
        _close(Abar, Abar_p, 1e-14)
        _close(Bbar, Bbar_p, 1e-14)


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="dt"):
        NominalModel(dt=0.0)
    with pytest.raises(ValueError, match="dt"):
        NominalModel(dt=float("nan"))
    with pytest.raises(ValueError, match="b_convention"):
        NominalModel(b_convention="double")


def test_controllers_never_import_mujoco():
    code = "import sys, wmr_sim.controllers.nominal; sys.exit('mujoco' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


# -------------------------------------------------------------------------- against the MuJoCo plant
FRICTION_OFF = dict(wheel_damping=0.0, wheel_frictionloss=0.0, caster_swivel_damping=0.0, caster_wheel_damping=0.0)
SEEDS = (0, 1, 2, 3)


def one_step_errors(config, seeds=SEEDS, n_steps=500):
    """The random-torque drive of `wmr_sim.studies.fidelity.one_step_errors` (the MuJoCo user of this file)."""
    from wmr_sim.studies.fidelity import one_step_errors as drive

    return drive(config, seeds, n_steps)


def test_nominal_model_predicts_the_frictionless_plant_one_step_ahead():
    """With the friction terms F of eq. (1) off, eq. (7)+(10) predicts MuJoCo's next encoder (v, ω).

    Physical B = (1/r)[[1, 1], [−b, b]]: RMS one-step error < 5 % of the RMS step change |R(n+1) − R(n)|
    in each of v and ω (the measured fractions: docs/results/model-fidelity.md). What remains is what eq. (7)
    leaves out even here: the casters (their wheels' spin inertia, the scrub while a swivel realigns), contact
    creep, and the chassis' small pitch and roll.

    The paper's literal B = (2/r)[[1, 1], [−b, b]] has a factor 2 that MuJoCo contradicts: with it the
    model predicts twice the torque-driven change, so its error is about as large as the step change
    itself (the same page). A torque τ on a wheel of radius r pushes the ground with τ/r,
    not 2τ/r, and the yaw moment of the two wheels is b(τ_r − τ_l)/r.
    """
    from wmr_sim.plant.mujoco_plant import PlantConfig

    res = one_step_errors(PlantConfig(**FRICTION_OFF))
    err, step = res["physical"]
    err_paper, _ = res["paper"]
    assert step[0] > 3e-3 and step[1] > 3e-2  # the drive really excited both velocities
    assert np.all(err < 0.05 * step)
    assert np.all(err_paper > 0.5 * step)  # the literal B: no better than predicting "no change" / 2


def test_nominal_model_with_default_friction_stays_well_below_the_step_and_the_papers_b():
    """Default friction on (F of eq. (1), unmodelled): the one-step error stays under a quarter of the step
    change (the caster swivel damping resists turning, so ω's is the larger: docs/results/model-fidelity.md) and
    under half of the paper's literal B's error — friction is a small term next to the factor 2 of that B.
    """
    from wmr_sim.plant.mujoco_plant import PlantConfig

    res = one_step_errors(PlantConfig())
    err, step = res["physical"]
    err_paper, _ = res["paper"]
    assert np.all(err < 0.25 * step)
    assert np.all(err < 0.5 * err_paper)
