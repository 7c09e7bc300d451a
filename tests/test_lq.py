"""The linear-quadratic check (`wmr_sim.studies.lq`): the problem is the nominal model linearised and its Riccati
solution the optimum; every design learns what its networks allow (its errors at the floor of the same networks
fitted to the known optimum), and the λ designs learn the optimum itself."""

from __future__ import annotations

import numpy as np
import pytest
from wmr_sim.controllers.nominal import NominalModel
from wmr_sim.controllers.vnc import VNC, VNCConfig

from wmr_sim.studies import lq

SETTINGS = lq.LQSettings(episodes=1000)
"""Half the default episodes: the λ designs are at their floor by then (`wmr lq-check` runs the default)."""


@pytest.fixture(scope="module")
def problem():
    return lq.lq_problem(lq.lq_config("dhp", SETTINGS), SETTINGS)


def test_the_problem_is_the_nominal_model_linearised_at_the_operating_point(problem):
    """A, B are ∂R(n+1)/∂R(n), ∂R(n+1)/∂u(n) of the nominal model's one-step prediction at (v₀, 0), u = 0 (central
    differences; the prediction is quadratic in R, so they are exact to rounding), and u = 0 holds R₀."""
    m = NominalModel(dt=SETTINGS.dt)
    v0 = SETTINGS.v0

    def step(v, w, u0, u1):
        return np.array(m.predict_floats(v, w, u0, u1)[0])

    assert np.allclose(step(v0, 0.0, 0.0, 0.0), (v0, 0.0), atol=1e-15)
    h = 1e-4
    A = np.column_stack(
        [(step(v0 + h, 0, 0, 0) - step(v0 - h, 0, 0, 0)) / (2 * h), (step(v0, h, 0, 0) - step(v0, -h, 0, 0)) / (2 * h)]
    )
    B = np.column_stack(
        [(step(v0, 0, h, 0) - step(v0, 0, -h, 0)) / (2 * h), (step(v0, 0, 0, h) - step(v0, 0, 0, -h)) / (2 * h)]
    )
    np.testing.assert_allclose(A, problem.A, rtol=1e-7, atol=1e-10)
    np.testing.assert_allclose(B, problem.B, rtol=1e-7, atol=1e-12)
    assert problem.A[1, 1] < 1.0  # at v₀ > 0 the Coriolis term of eq. (7) damps ω: a real operating point


def test_the_riccati_solution_is_where_value_iteration_converges_and_minimises_q(problem):
    """Value iteration P ← Q + η Aᵀ P A − η² Aᵀ P B (R + η Bᵀ P B)⁻¹ Bᵀ P A from P = 0 ends at the DARE's P; −K x
    minimises Q*(x, ·) (its gradient there is 0, any other torque costs more); the optimal policy's cost is xᵀ P x."""
    A, B, Q, R, eta = problem.A, problem.B, problem.Q, problem.R, problem.eta
    P = np.zeros((2, 2))
    for _ in range(5000):
        G = np.linalg.solve(R + eta * B.T @ P @ B, B.T @ P @ A)
        P = Q + eta * A.T @ P @ A - eta**2 * A.T @ P @ B @ G
    np.testing.assert_allclose(P, problem.P, rtol=1e-9, atol=1e-12)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = rng.uniform(-1, 1, 2) * SETTINGS.box
        u = -problem.K @ x
        grad = np.array(
            [(problem.q_function(x, u + e) - problem.q_function(x, u - e)) / 2e-3 for e in 1e-3 * np.eye(2)]
        )
        assert np.abs(grad).max() < 1e-9
        for _ in range(4):
            assert problem.q_function(x, u + rng.normal(0, 1.0, 2)) > problem.q_function(x, u)
        cost, xx = 0.0, x.copy()
        for k in range(400):
            uu = -problem.K @ xx
            cost += eta**k * (xx @ Q @ xx + uu @ R @ uu)
            xx = A @ xx + B @ uu
        assert cost == pytest.approx(x @ problem.P @ x, rel=1e-12)


class _LinearPolicy:
    """The stand-in `lq.evaluate` reads a VNC through (acting, resetting, its critic's λ): u = −K x, λ = 2 P x."""

    def __init__(self, K, P, R0):
        self.K, self.P, self.R0 = np.asarray(K), np.asarray(P), np.asarray(R0)
        self.config, self.learning = VNCConfig(design="dhp"), True

    def reset(self):
        pass

    def act(self, R, R_d):
        return -self.K @ (np.asarray(R) - np.asarray(R_d))

    def critic_outputs(self, R, R_d):
        return 2.0 * self.P @ (np.asarray(R) - np.asarray(R_d))


@pytest.mark.parametrize("scale", [1.0, 1.3, 0.7])
def test_the_check_measures_a_wrong_gain_as_wrong_and_the_optimum_as_optimal(problem, scale):
    """The bounds of the designs' test can fail: the Riccati policy scores a cost ratio of 1 (to the horizon's
    η^N < 1e-6) and no gain error; a gain 30 % off scores a 30 % gain error and a cost more than 2 % above the
    optimum (a gain off by ε costs ~0.4 ε² more here: 3–4 %)."""
    R0 = (SETTINGS.v0, 0.0)
    got = lq.evaluate(_LinearPolicy(scale * problem.K, problem.P, R0), problem, SETTINGS)
    assert got["gain_error"] == pytest.approx(abs(scale - 1.0), abs=1e-6)
    if scale == 1.0:
        assert got["cost_ratio"] == pytest.approx(1.0, abs=1e-5) and got["critic_error"] < 1e-12
    else:
        assert got["cost_ratio"] >= 1.02, got


@pytest.fixture(scope="module")
def results():
    """Each design's check and its approximator's floor, at the defaults (one run each)."""
    return {d: (lq.check(d, SETTINGS), lq.approximator_floor(d, SETTINGS)) for d in lq.LQ_RATES}


@pytest.mark.slow  # the module's five trainings and floors: ~20 s
@pytest.mark.parametrize("design", ["dhp", "gdhp", "idhp"])
def test_the_lambda_designs_learn_the_riccati_solution(results, design):
    """λ → 2 P x and u → −K x: within a few per cent — the floor of the same networks fitted to the known optimum
    by the same steps — and a cost within 2 % of the optimum (a gain wrong by ε costs ~0.4 ε² more, so the cost
    bound alone catches ε above ~25 %, the gain bound the rest: the test above)."""
    got, floor = results[design]
    assert got["critic_error"] < 0.05, got
    assert got["gain_error"] < 0.06 and got["action_error"] < 0.1, got
    assert 1.0 - 1e-9 <= got["cost_ratio"] < 1.02, got
    # no worse than what the networks allow: the floor (its own noise) and half of it again
    for k in ("critic_error", "gain_error"):
        assert got[k] <= 1.5 * floor[k] + 0.005, (k, got[k], floor[k])


@pytest.mark.slow
def test_every_design_learns_what_its_critic_allows(results):
    """Each design's critic is at (or below) the floor of the same network fitted directly to its optimum: where a
    design misses the optimum, its function approximator does, not its updates."""
    for design, (got, floor) in results.items():
        assert got["critic_error"] <= 1.5 * floor["critic_error"] + 0.05, (design, got, floor)
        assert got["cost_ratio"] >= 1.0 - 1e-9, design  # nothing beats the Riccati optimum


def test_lq_check_writes_the_table_of_every_design(tmp_path, capsys):
    from wmr_sim.cli.main import main

    out = tmp_path / "lq"
    assert main(["lq-check", "--designs", "dhp,hdp", "--episodes", "20", "--out", str(out), "--quiet"]) == 0
    text = (out / "report.md").read_text()
    assert "| dhp |" in text and "| hdp |" in text and "Riccati" in text
    assert main(["lq-check", "--designs", "dhp,xdhp", "--out", str(tmp_path / "x"), "--quiet"]) == 2
    assert "xdhp" in capsys.readouterr().err and not (tmp_path / "x").exists()
    assert main(["lq-check", "--episodes", "0", "--out", str(tmp_path / "y"), "--quiet"]) == 2


def test_bad_settings_and_misuse_are_refused():
    with pytest.raises(ValueError, match="episodes"):
        lq.LQSettings(episodes=0)
    with pytest.raises(ValueError, match="box"):
        lq.LQSettings(box=(0.3, -1.0))
    with pytest.raises(ValueError, match="unknown design"):
        lq.lq_config("xhdp", SETTINGS)
    idhp = VNC(VNCConfig(design="idhp"), model=NominalModel(), rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="IDHP identifies"):
        idhp.use_linear_model(np.eye(2), np.eye(2))
    dhp = VNC(VNCConfig(), model=NominalModel(), rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="2 × 2"):
        dhp.use_linear_model(np.eye(3), np.eye(2))
    with pytest.raises(ValueError, match="only without preview"):
        VNC(VNCConfig(preview=True), model=NominalModel(), rng=np.random.default_rng(0)).critic_outputs((0, 0), (0, 0))
    with pytest.raises(ValueError, match="control_weight"):
        VNCConfig(control_weight=-1.0)
