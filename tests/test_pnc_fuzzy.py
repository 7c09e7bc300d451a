"""PNC and the fuzzy posture controller in a closed loop without MuJoCo and without DHP training.

The loop: path → Planner (eq. 26) → posture controller → a deadbeat velocity loop → NominalPlant (eq. 7).
The deadbeat loop inverts the nominal model over one Δ, so R(n+1) ≈ R_d(n) and the posture level is tested
on its own. The PNC is the inverse velocity model (default body frame) fitted by LM on the odometry of two
cycles of the eq. (27) supervised drive driven by that loop.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import Deadbeat
from wmr_sim.controllers.fuzzy import FuzzyPostureController, memberships, rule_table
from wmr_sim.controllers.inverse_model import InverseModelConfig, InverseVelocityModel
from wmr_sim.controllers.planner import Planner, PlannerConfig
from wmr_sim.controllers.pnc import PNC

from wmr_sim.tasks import paths
from wmr_sim.tasks.commands import supervised_drive as eq27
from wmr_sim.tasks.episodes import run_drive_episode, run_velocity_episode
from wmr_sim.tasks.metrics import cross_track
from wmr_sim.tasks.nominal_plant import NominalPlant

DT = 0.02
STEP = 0.5 * DT  # the planner's d_p = min(d_max, v_ref Δ) = 0.01 m with the defaults
# Cross-track tolerances [m]. PNC: half a planned step d_p (the resolution the posture level works at;
# measured ~3e-4 m). Fuzzy: our reconstruction steers on the planned pose n+2 with a two-step horizon and
# lags on curves (measured ~9e-3 m on the circle); 0.02 m is about the sagitta of the planner's 0.5 m
# target chord on the R = 1.5 m circle, 1.5 (1 − cos(0.5 / 3)) = 0.021 m, i.e. no worse than cutting straight
# to the target.
TOL_PNC = 0.5 * STEP
TOL_FUZZY = 0.02


@pytest.fixture(scope="module")
def pnc_model():
    drives = []
    for _ in range(2):  # two supervised cycles (identical here: the deadbeat loop does not learn)
        ep = run_velocity_episode(NominalPlant(dt=DT), Deadbeat(), eq27())
        drives.append((ep.pose_odom, ep.R_d))
    model = InverseVelocityModel(InverseModelConfig(iterations=30), dt=DT, rng=np.random.default_rng(0))
    model.fit(drives)
    return model


def _drive(path: np.ndarray, posture, *, shadow=None):
    planner = Planner(path, PlannerConfig(), dt=DT)
    ep = run_drive_episode(
        NominalPlant(dt=DT),
        Deadbeat(),
        posture,
        planner,
        start=paths.start_pose(path),
        time_limit_s=2.0 * planner.smoothed.length / planner.config.v_ref,
        shadow=shadow,
    )
    ct = cross_track(ep.pose[:, :2], path)
    return ep, float(np.sqrt(np.mean(ct**2)))


LINE = np.array([[0.0, 0.0], [4.0, 0.0]])
_th = np.linspace(0.0, 2.0 * math.pi, 200)
CIRCLE = np.column_stack([1.5 * np.sin(_th), 1.5 * (1.0 - np.cos(_th))])  # R = 1.5 m, anticlockwise, closed


def _check_reached(ep, path):
    assert ep.reached_end, ep.failure
    assert ep.failure == ""
    end = path[-1]
    assert math.hypot(ep.pose[-1, 0] - end[0], ep.pose[-1, 1] - end[1]) < 0.05 + STEP  # goal tolerance
    length = float(np.hypot(*np.diff(path, axis=0).T).sum())
    # at 0.5 m/s the drive takes the path's length / v_ref, plus the start from rest (a few steps)
    assert ep.completion_s == pytest.approx(length / 0.5, rel=0.05)


@pytest.mark.parametrize("name, path", [("line", LINE), ("circle", CIRCLE)])
def test_pnc_tracks_a_line_and_a_circle(pnc_model, name, path):
    ep, rms_ct = _drive(path, PNC(pnc_model))
    _check_reached(ep, path)
    assert rms_ct < TOL_PNC
    # the commands stay in the eq. (27) domain the model was trained on (v ≤ 1 m/s, |ω| ≤ 2 rad/s)
    assert ep.R_d[:, 0].max() < 1.0 and np.abs(ep.R_d[:, 1]).max() < 2.0
    if name == "circle":  # in steady state ω_d = v / R = 0.5 / 1.5 rad/s
        np.testing.assert_allclose(np.median(ep.R_d[100:-50, 1]), 0.5 / 1.5, rtol=0.02)


def test_pnc_works_at_other_headings(pnc_model):
    # The same line rotated by 90°, 180°, 270°: headings the eq. (27) drive visited little or not at all.
    # The nominal plant, the planner and the body-frame inputs are all invariant under a rotation, so the
    # drive is the same one, rotated (up to rounding).
    ep0, ct0 = _drive(LINE, PNC(pnc_model))
    for k in (1, 2, 3):
        a = k * math.pi / 2
        path = paths.rotate(LINE, a)
        ep, ct = _drive(path, PNC(pnc_model))
        _check_reached(ep, path)
        assert ct < TOL_PNC
        assert len(ep.pose) == len(ep0.pose) and ct == pytest.approx(ct0, abs=1e-9)
        np.testing.assert_allclose(ep.R_d, ep0.R_d, atol=1e-9)


def test_pnc_commands_do_not_chatter_on_the_straight_line(pnc_model):
    ep, _ = _drive(LINE, PNC(pnc_model))
    dw = np.diff(ep.R_d[:, 1])
    dv = np.diff(ep.R_d[:, 0])
    # a straight line needs ω = 0. The largest per-step heading rate the planner allows is φ_max/Δ =
    # 1.5 rad/s, so a sign-flipping command would show Δω of that order; allow 1/150 of it (measured 0.002)
    assert np.sqrt(np.mean(dw**2)) < 0.01
    # the first steps start from a pose history at rest (as each supervised cycle did) and carry a small
    # transient (|ω_d| ≤ 0.07 rad/s); after them ω_d stays near zero (measured RMS 0.001 rad/s)
    assert np.sqrt(np.mean(ep.R_d[20:, 1] ** 2)) < 0.005
    # and the speed holds v_ref = 0.5 m/s: steps of v_d stay below 1 % of it
    assert np.abs(dv[20:]).max() < 0.005
    np.testing.assert_allclose(np.median(ep.R_d[:, 0]), 0.5, rtol=0.01)


@pytest.mark.parametrize("name, path", [("line", LINE), ("circle", CIRCLE), ("line_180", paths.rotate(LINE, math.pi))])
def test_fuzzy_controller_reaches_the_end(name, path):
    ep, rms_ct = _drive(path, FuzzyPostureController(dt=DT))
    _check_reached(ep, path)
    assert rms_ct < TOL_FUZZY
    assert np.sqrt(np.mean(np.diff(ep.R_d[:, 1]) ** 2)) < 0.01  # no chatter either


def test_pnc_and_fuzzy_commands_on_the_same_inputs(pnc_model):
    # The paper's Fig. 10: the fuzzy controller shadows the PNC drive. On the circle (R = 1.5 m) the planner
    # turns φ = d_p / R per step, so the planned pose n+2 has heading change e_h = 2φ and bearing e_b = 1.5φ
    # (the mean direction of two equal steps at φ and 2φ). The PNC asks for the planned motion, ω = v / R;
    # our fuzzy reconstruction steers by the mean of the two errors, φ_s = 1.75φ, i.e. ω = 0.875 v / R
    # (it under-steers on curves by 1/8 and makes that up from the growing bearing error), and slows to
    # v_p (1 − 0.3 φ_s / 0.15) by its linear-velocity table.
    ep, _ = _drive(CIRCLE, PNC(pnc_model), shadow=FuzzyPostureController(dt=DT))
    steady = slice(100, -50)
    phi = STEP / 1.5
    np.testing.assert_allclose(np.median(ep.R_d[steady, 1]), 0.5 / 1.5, rtol=0.01)
    np.testing.assert_allclose(np.median(ep.R_d_shadow[steady, 1]), 1.75 * phi / (2 * DT), rtol=0.01)
    v_fuzzy = 0.5 * (1 - 0.3 * 1.75 * phi / 0.15)
    np.testing.assert_allclose(np.median(ep.R_d_shadow[steady, 0]), v_fuzzy, rtol=0.01)
    d = (ep.R_d - ep.R_d_shadow)[steady]
    assert np.sqrt(np.mean(d[:, 0] ** 2)) < 0.1 * 0.5  # the reproduce criterion: within 10 % of v_d


# --------------------------------------------------------------------------------------- fuzzy pieces
_F = FuzzyPostureController


@pytest.mark.parametrize("peaks", [_F.ERR_PEAKS, _F.SPEED_PEAKS, _F.STEER_ABS_PEAKS, _F.MOVING_PEAKS])
def test_memberships_form_a_partition_of_unity(peaks):
    lo, hi = peaks[0], peaks[-1]
    span = hi - lo
    for x in np.concatenate([np.linspace(lo - span, hi + span, 401), peaks]):
        mu = memberships(float(x), peaks)
        assert mu.sum() == pytest.approx(1.0, abs=1e-12)
        assert (mu >= 0).all() and np.count_nonzero(mu) <= 2  # at most two neighbouring sets
        nz = np.flatnonzero(mu)
        assert len(nz) == 1 or nz[1] == nz[0] + 1
    for k, p in enumerate(peaks):  # each set's peak: full membership there, none elsewhere
        np.testing.assert_array_equal(memberships(float(p), peaks), np.eye(len(peaks))[k])
    # between two peaks the memberships interpolate linearly: the weighted peaks give back x
    x = 0.3 * peaks[0] + 0.7 * peaks[1]
    assert memberships(x, peaks) @ np.array(peaks) == pytest.approx(x)


def test_rule_table_hand_case():
    table = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    mu_a = np.array([0.25, 0.75, 0.0])
    mu_b = np.array([0.5, 0.5])
    # Σ μ_a,i μ_b,j t_ij / Σ μ_a,i μ_b,j = 0.25·0.5·(1+2) + 0.75·0.5·(3+4) = 0.375 + 2.625 = 3.0
    assert rule_table(mu_a, mu_b, table) == pytest.approx(3.0)
    # unnormalised memberships are normalised
    assert rule_table(2 * mu_a, mu_b, table) == pytest.approx(3.0)
    assert rule_table(np.array([0, 0, 1.0]), np.array([0, 1.0]), table) == 6.0  # one rule fires


def test_fuzzy_command_hand_cases():
    f = FuzzyPostureController(dt=DT)
    # straight ahead, planned pose n+2 at 0.02 m: no steering, v_p = 0.02 / 2Δ = 0.5 m/s (a peak, no slowing)
    v, w = f.command((0.0, 0.0, 0.0), np.array([[0.01, 0.0, 0.0], [0.02, 0.0, 0.0]]))
    assert v == pytest.approx(0.5) and w == pytest.approx(0.0, abs=1e-15)
    # planned heading +0.03 rad and bearing +0.03 rad at n+2: φ_s = 0.03 (the PS peak), ω_d = φ_s / 2Δ
    th = 0.03
    left = np.array([[0.01, 0.0, 0.015], [0.02 * math.cos(th), 0.02 * math.sin(th), th]])
    v, w = f.command((0.0, 0.0, 0.0), left)
    assert w == pytest.approx(th / (2 * DT), rel=1e-9)
    # |φ_s| = 0.03 sits between the small (0) and medium (0.15) sets: v_d = 0.5 (0.8 · 1 + 0.2 · 0.7)
    assert v == pytest.approx(0.5 * (0.8 + 0.2 * 0.7), rel=1e-9)
    # mirrored: ω_d flips sign, v_d stays
    v2, w2 = f.command((0.0, 0.0, 0.0), left * [1.0, -1.0, -1.0])
    assert v2 == pytest.approx(v) and w2 == pytest.approx(-w)
    # at the same pose (nothing planned ahead): stop, and never spin on the spot backwards
    v, w = f.command((1.0, 1.0, 0.5), np.array([[1.0, 1.0, 0.5], [1.0, 1.0, 0.5]]))
    assert v == 0.0 and w == 0.0


@pytest.mark.parametrize(
    "name, gamma", [("cosine", 0.0), ("decaying_sine", 0.0), ("right_turn", 0.0), ("right_turn", 1.1)]
)
def test_pnc_reaches_the_end_of_every_built_in_path(pnc_model, name, gamma):
    """Each built-in path of section 4 (eqs. 29, 30, the right turn with and without arc-line) is completed
    within 1.1 × length / v_ref (10 % over the planner's reference speed), from a start on the path facing along it."""
    path = paths.get(name)
    planner = Planner(path, PlannerConfig(arc_gamma=gamma), dt=DT)
    ep = run_drive_episode(
        NominalPlant(dt=DT),
        Deadbeat(),
        PNC(pnc_model),
        planner,
        start=paths.start_pose(path),
        time_limit_s=2.0 * planner.smoothed.length / planner.config.v_ref,
    )
    assert ep.reached_end, ep.failure
    assert ep.completion_s <= 1.1 * planner.reference.length / planner.config.v_ref
    ct = cross_track(ep.pose[:, :2], path)
    # sampled curves: within a planned step of the path; the right turn cuts or overshoots its corner (the
    # paper's Fig. 11), bounded by the arc's sagitta γ(1/cos(45°) − 1) ≈ 0.46 m at γ = 1.1
    assert ct.max() < (0.02 if name != "right_turn" else 0.5)
