"""controllers.planner: arc-line geometry (Fig. 6), eq. (26) feasible steps (Fig. 7), the planner loop.

References are the paper's construction written out by hand for each case: the transition point T lies
γ·tan(φ_d/2) before the corner I, the centre C at distance γ from T perpendicular to the first line on
the inside of the turn, the arc ends as far past I on the second line. Everything is plain geometry, so
exact cases are checked to rounding (1e-12 m) and sampled arcs to the sampling bound.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from wmr_sim.controllers.planner import CORNER_SCALE, Planner, PlannerConfig, Polyline, arc_line, plan_step

GAMMA = 1.1  # the paper's Fig. 11
ARC_STEP = 0.01  # arc_line's default sampling [m]
EXACT = 1e-12  # [m] rounding only: T, the arc ends and radii are closed-form


def _angle(u, v) -> float:
    """Unsigned angle between two 2-D vectors [rad]."""
    return abs(math.atan2(u[0] * v[1] - u[1] * v[0], u[0] * v[0] + u[1] * v[1]))


def _check_arc(out: np.ndarray, T, end, C, radius, d_in, d_out):
    """The arc (all points but the polyline's ends) starts at T, ends at `end`, keeps |p − C| = radius and
    leaves/joins the lines tangentially. A chord of length ≤ arc_step on a circle of radius g deviates from
    the tangent at its end by half the angle it subtends, ≤ arc_step / (2 g): the bound used."""
    arc = out[1:-1]
    np.testing.assert_allclose(arc[0], T, atol=EXACT)
    np.testing.assert_allclose(arc[-1], end, atol=EXACT)
    np.testing.assert_allclose(np.hypot(*(arc - np.asarray(C)).T), radius, atol=EXACT)
    chords = np.diff(arc, axis=0)
    assert np.hypot(*chords.T).max() <= ARC_STEP + EXACT
    tol = ARC_STEP / (2 * radius) + 1e-9
    assert _angle(chords[0], d_in) <= tol
    assert _angle(chords[-1], d_out) <= tol
    # and the straight pieces before/after the arc lie along the original lines
    assert _angle(arc[0] - out[0], d_in) < 1e-9
    assert _angle(out[-1] - arc[-1], d_out) < 1e-9


# ---------------------------------------------------------------------------------------------- arc-line
def test_arc_line_right_turn_hand_case():
    pts = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, -3.0]])
    out = arc_line(pts, GAMMA)
    # φ_d = −90°: T = I − γ tan(45°) (1, 0) = (1.9, 0); C on the inside (right of +x) at (1.9, −1.1)
    _check_arc(out, T=(1.9, 0.0), end=(3.0, -1.1), C=(1.9, -1.1), radius=GAMMA, d_in=(1, 0), d_out=(0, -1))
    np.testing.assert_allclose(out[0], pts[0])
    np.testing.assert_allclose(out[-1], pts[-1])
    # the arc cuts the corner: every arc point is inside the corner's quadrant, none beyond the lines
    arc = out[1:-1]
    assert (arc[:, 0] <= 3.0 + EXACT).all() and (arc[:, 1] <= EXACT).all()
    # the arc's length is γ |φ_d|
    assert np.hypot(*np.diff(arc, axis=0).T).sum() == pytest.approx(GAMMA * math.pi / 2, rel=1e-4)


def test_arc_line_left_turn_mirrors_the_right_turn():
    pts = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 3.0]])
    out = arc_line(pts, GAMMA)
    _check_arc(out, T=(1.9, 0.0), end=(3.0, 1.1), C=(1.9, 1.1), radius=GAMMA, d_in=(1, 0), d_out=(0, 1))
    mirrored = arc_line(pts * [1.0, -1.0], GAMMA)
    np.testing.assert_allclose(mirrored * [1.0, -1.0], out, atol=EXACT)


def test_arc_line_45_degree_corner():
    c45 = math.cos(math.pi / 4)
    pts = np.array([[0.0, 0.0], [3.0, 0.0], [3.0 + 3.0 * c45, 3.0 * c45]])
    out = arc_line(pts, GAMMA)
    t = GAMMA * math.tan(math.pi / 8)  # γ tan(φ_d / 2) ≈ 0.4556 m
    _check_arc(
        out,
        T=(3.0 - t, 0.0),
        end=(3.0 + t * c45, t * c45),
        C=(3.0 - t, GAMMA),
        radius=GAMMA,
        d_in=(1, 0),
        d_out=(c45, c45),
    )


def test_arc_line_rotated_and_shifted_corner_is_the_same_arc():
    pts = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, -3.0]])
    a = 0.7
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    moved = pts @ rot.T + [5.0, -2.0]
    np.testing.assert_allclose(arc_line(moved, GAMMA), arc_line(pts, GAMMA) @ rot.T + [5.0, -2.0], atol=1e-9)


def test_arc_line_gamma_zero_and_small_corners_leave_the_polyline_alone():
    pts = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, -3.0]])
    out = arc_line(pts, 0.0)
    np.testing.assert_array_equal(out, pts)
    assert out is not pts  # a copy
    # a 3° corner is below min_corner = 5°: kept as a corner even with γ > 0 (γ = 5 m: h/γ = 2.3° < 3°)
    shallow = np.array([[0.0, 0.0], [3.0, 0.0], [6.0, 3.0 * math.tan(math.radians(3.0))]])
    np.testing.assert_array_equal(arc_line(shallow, 5.0, min_corner=math.radians(5.0)), shallow)
    # ... and smoothed when min_corner is lowered below it
    assert len(arc_line(shallow, 5.0, min_corner=math.radians(1.0))) > 3
    # at γ = 1.1 m a turn below h/γ = 10.4° (h = CORNER_SCALE) is not sharper than the arc: left alone,
    # which moves the path by at most γ (1/cos(φ/2) − 1) = 1.1 (1/cos(1.5°) − 1) = 0.4 mm
    np.testing.assert_array_equal(arc_line(shallow, GAMMA, min_corner=math.radians(1.0)), shallow)
    assert CORNER_SCALE / GAMMA == pytest.approx(math.radians(10.42), rel=1e-3)
    # a sampled smooth curve (1.8° per vertex) of radius 2 m > γ passes through unchanged
    th = np.linspace(0.0, math.pi, 101)
    curve = 2.0 * np.column_stack([np.cos(th), np.sin(th)])
    np.testing.assert_array_equal(arc_line(curve, GAMMA), curve)


def test_arc_line_reduces_gamma_when_a_segment_is_too_short():
    # end segment of 0.5 m < γ tan 45° = 1.1 m: the arc may use all of it, so γ → 0.5 and T = the start
    pts = np.array([[0.0, 0.0], [0.5, 0.0], [0.5, -3.0]])
    out = arc_line(pts, GAMMA)
    np.testing.assert_allclose(out[0], (0.0, 0.0), atol=EXACT)
    arc = out
    np.testing.assert_allclose(np.hypot(*(arc[:-1] - [0.0, -0.5]).T), 0.5, atol=EXACT)
    assert np.allclose(out[-2], (0.5, -0.5), atol=EXACT)
    # a middle segment (0.6 m) is shared by two corners: each arc gets half of it, γ → 0.3 at both
    pts = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, -0.6], [6.0, -0.6]])
    out = arc_line(pts, GAMMA)
    first = out[(out[:, 1] > -0.3 - EXACT) & (out[:, 0] > 2.7 - EXACT) & (out[:, 0] < 3.0 + EXACT)]
    second = out[(out[:, 1] < -0.3 + EXACT) & (out[:, 0] > 3.0 - EXACT) & (out[:, 0] < 3.3 + EXACT)]
    np.testing.assert_allclose(np.hypot(*(first - [2.7, -0.3]).T), 0.3, atol=EXACT)
    np.testing.assert_allclose(np.hypot(*(second - [3.3, -0.3]).T), 0.3, atol=EXACT)
    # the two arcs meet at the middle of the short segment, on it
    assert np.isclose(np.hypot(*(out - [3.0, -0.3]).T), 0.0, atol=EXACT).sum() == 1
    # every transition point stays on the original polyline
    assert Polyline(pts).project(first[0])[0] < EXACT and Polyline(pts).project(second[-1])[0] < EXACT


# ------------------------------------------------------------------------------------------ eq. (26) step
D_MAX, PHI_MAX = 0.035, 0.03  # the paper's section 4.3


def _eq26(pose, d, phi):
    x, y, th = pose
    return x + d * math.cos(phi + th), y + d * math.sin(phi + th), th + phi


def test_plan_step_target_straight_ahead():
    pose = (1.0, 2.0, 0.3)
    far = (1.0 + 5.0 * math.cos(0.3), 2.0 + 5.0 * math.sin(0.3))
    np.testing.assert_allclose(
        plan_step(pose, far, d_p_max=D_MAX, phi_max=PHI_MAX), _eq26(pose, D_MAX, 0.0), atol=EXACT
    )
    near = (1.0 + 0.02 * math.cos(0.3), 2.0 + 0.02 * math.sin(0.3))  # closer than d_max: lands on it
    out = plan_step(pose, near, d_p_max=D_MAX, phi_max=PHI_MAX)
    np.testing.assert_allclose(out[:2], near, atol=EXACT)
    assert out[2] == pytest.approx(0.3, abs=1e-12)
    assert plan_step(pose, pose[:2], d_p_max=D_MAX, phi_max=PHI_MAX) == pose  # at the target: stay


def test_plan_step_large_bearing_is_clipped_to_phi_max():
    pose = (0.5, -1.0, 0.2)
    for alpha, sign in ((1.0, 1.0), (-1.0, -1.0)):
        L = 0.5  # 2 sin(1)/0.5 · 0.035 = 0.118 rad > φ_max: clipped
        target = (0.5 + L * math.cos(0.2 + alpha), -1.0 + L * math.sin(0.2 + alpha))
        out = plan_step(pose, target, d_p_max=D_MAX, phi_max=PHI_MAX)
        assert out[2] - pose[2] == sign * PHI_MAX  # exactly the limit
        np.testing.assert_allclose(out, _eq26(pose, D_MAX, sign * PHI_MAX), atol=EXACT)


def test_plan_step_small_bearing_follows_the_arc_through_the_target():
    pose = (0.0, 0.0, 0.0)
    alpha, L = 0.05, 2.0
    target = (L * math.cos(alpha), L * math.sin(alpha))
    out = plan_step(pose, target, d_p_max=D_MAX, phi_max=PHI_MAX)
    phi = 2.0 * math.sin(alpha) / L * D_MAX  # the circle tangent to θ through the target: κ = 2 sin α / L
    assert abs(phi) < PHI_MAX
    np.testing.assert_allclose(out, _eq26(pose, D_MAX, phi), atol=EXACT)


def test_plan_step_target_behind_turns_as_hard_as_allowed():
    pose = (0.0, 0.0, 0.0)
    for alpha, sign in ((2.5, 1.0), (-2.5, -1.0)):
        target = (1.0 * math.cos(alpha), 1.0 * math.sin(alpha))
        out = plan_step(pose, target, d_p_max=D_MAX, phi_max=PHI_MAX)
        np.testing.assert_allclose(out, _eq26(pose, D_MAX, sign * PHI_MAX), atol=EXACT)


def test_plan_step_displacement_is_clipped_at_d_max():
    pose = (0.0, 0.0, 1.2)
    rng = np.random.default_rng(0)
    for _ in range(50):
        target = rng.uniform(-3, 3, size=2)
        L = float(np.hypot(*target))
        out = plan_step(pose, target, d_p_max=D_MAX, phi_max=PHI_MAX)
        assert math.hypot(out[0], out[1]) == pytest.approx(min(L, D_MAX), abs=EXACT)
        assert abs(out[2] - pose[2]) <= PHI_MAX + EXACT


# --------------------------------------------------------------------------------------------- planner
def _follow(planner: Planner, start, steps: int):
    """A kinematic robot that lands on the planned pose n+1 each step; returns the plans and poses."""
    pose = tuple(start)
    plans, poses = [], []
    for _ in range(steps):
        plan = planner.plan(pose)
        plans.append(plan)
        poses.append(pose)
        if (
            plan.remaining < planner.config.goal_tolerance
            and plan.s_robot > planner.smoothed.length - 2 * planner.config.target_distance
        ):
            break
        pose = tuple(plan.planned[0])
    return plans, poses


@pytest.mark.parametrize("v_ref", [0.5, 5.0])  # d_p limited by v_ref·Δ = 0.01 m, then by d_max = 0.035 m
def test_planned_poses_are_feasible_and_the_target_is_on_the_path_ahead(v_ref):
    cfg = PlannerConfig(v_ref=v_ref, arc_gamma=GAMMA)
    dt = 0.02
    planner = Planner(np.array([[0.0, 0.0], [3.0, 0.0], [3.0, -3.0]]), cfg, dt=dt)
    step = min(cfg.d_max, v_ref * dt)
    assert planner.d_p_max == step
    plans, poses = _follow(planner, (0.0, 0.0, 0.0), 5000)
    assert plans[-1].remaining < cfg.goal_tolerance  # reached the end
    s_prev = -1.0
    for plan, pose in zip(plans, poses, strict=True):
        p1, p2 = plan.planned
        for a, b in ((pose, p1), (p1, p2)):
            assert math.hypot(b[0] - a[0], b[1] - a[1]) <= step + EXACT
            assert abs(b[2] - a[2]) <= cfg.phi_max + EXACT
        dist, s_t, _ = planner.smoothed.project(plan.target)
        assert dist < 1e-9  # on the smoothed path
        assert s_t >= plan.s_robot - 1e-9 and s_t <= plan.s_robot + cfg.target_distance + 1e-9
        assert plan.s_robot >= s_prev  # the projection never runs backwards
        s_prev = plan.s_robot
    # the kinematic follower hugs the smoothed path: steering toward a point l = 0.5 m of arc ahead it cuts
    # the γ = 1.1 arc by at most about that chord's sagitta, γ (1 − cos(l / 2γ)) ≈ 0.028 m
    # (only where the arc is feasible: the tightest radius eq. (26) allows is d_p / φ_max — 0.33 m at
    # 0.01 m per step, but 1.17 m > γ at d_max = 0.035 m, where the robot cannot follow the arc at all)
    xy = np.array([p[:2] for p in poses])
    dev = max(planner.smoothed.project(p)[0] for p in xy)
    if step / cfg.phi_max < GAMMA:
        assert dev < GAMMA * (1.0 - math.cos(cfg.target_distance / (2.0 * GAMMA)))
    else:  # it swings wide of the arc; a loose bound (measured 0.049 m), still well inside γ
        assert dev < 0.1


def test_planner_on_a_closed_circle_does_not_skip_to_the_end():
    # a full circle ends where it starts: the windowed projection must not jump to s = L at the start
    th = np.linspace(0.0, 2 * math.pi, 200)
    circle = np.column_stack([1.5 * np.sin(th), 1.5 * (1 - np.cos(th))])
    planner = Planner(circle, PlannerConfig(), dt=0.02)
    plans, poses = _follow(planner, (0.0, 0.0, 0.0), 3000)
    assert plans[0].s_robot < 1e-9
    # it went all the way round: ≈ 2π·1.5 m at 0.01 m per step
    assert plans[-1].s_robot > planner.smoothed.length - 2 * planner.config.target_distance
    assert len(poses) * planner.d_p_max == pytest.approx(2 * math.pi * 1.5, rel=0.02)


def test_polyline_project_and_point_at_are_consistent():
    pts = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [4.0, 3.0]])
    pl = Polyline(pts)
    assert pl.length == pytest.approx(2.0 + 1.0 + math.hypot(2, 2))
    for s in np.linspace(0.0, pl.length, 37):
        q = pl.point_at(s)
        d, s_back, q_back = pl.project(q)
        assert d < 1e-12 and s_back == pytest.approx(s, abs=1e-12)
        np.testing.assert_allclose(q_back, q, atol=1e-12)
    np.testing.assert_allclose(pl.point_at(-1.0), pts[0])
    np.testing.assert_allclose(pl.point_at(99.0), pts[-1])
    assert pl.heading_at(0.5) == pytest.approx(0.0) and pl.heading_at(2.5) == pytest.approx(math.pi / 2)
    # a point off the path: its nearest point, and a search restricted to a window of arc length
    d, s, q = pl.project((1.0, 0.4))
    assert d == pytest.approx(0.4) and s == pytest.approx(1.0)
    d, s, q = pl.project((1.0, 0.4), s_min=2.0)  # only from the corner on: the nearest is (2, 0.4)
    assert d == pytest.approx(1.0) and s == pytest.approx(2.4)
    # a window that starts at the very end still finds the end point
    d, s, q = pl.project((5.0, 3.0), s_min=pl.length)
    assert s == pytest.approx(pl.length) and d == pytest.approx(1.0)
    sub = pl.sub(1.0, 2.5)
    np.testing.assert_allclose(sub, [[1.0, 0.0], [2.0, 0.0], [2.0, 0.5]])


def test_polyline_refuses_degenerate_paths():
    for bad in (
        np.zeros((1, 2)),
        np.zeros((3, 3)),
        np.array([[0.0, 0.0], [np.nan, 1.0]]),
        np.array([[1.0, 1.0], [1.0, 1.0]]),
    ):  # the last: two points, but no length
        with pytest.raises(ValueError, match="path"):
            Polyline(bad)
    # repeated points inside a path are dropped
    pl = Polyline(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 1.0]]))
    assert len(pl.points) == 3 and pl.length == pytest.approx(2.0)


@pytest.mark.parametrize(
    "field, value",
    [
        ("d_max", 0.0),
        ("phi_max", -0.1),
        ("v_ref", float("nan")),
        ("target_distance", True),
        ("lookahead", 0.0),
        ("arc_gamma", -1.0),
        ("min_corner", 4.0),
        ("goal_tolerance", "0.05"),
        ("d_max", float("inf")),
    ],
)
def test_planner_config_bad_values_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"PlannerConfig.{field}"):
        PlannerConfig(**{field: value})


def test_planner_config_lookahead_must_cover_the_target():
    with pytest.raises(ValueError, match="lookahead"):
        PlannerConfig(lookahead=0.3, target_distance=0.5)
    assert PlannerConfig().to_dict()["d_max"] == 0.035 and PlannerConfig().phi_max == 0.03
