"""The kinematic posture MPC (controllers/posture_mpc.py): no correction on its own reference, the planner's speed
on a straight path from rest, its limits honoured, bad settings refused."""

import math

import numpy as np
import pytest
from wmr_sim.controllers.planner import Planner, PlannerConfig, plan_step
from wmr_sim.controllers.posture_mpc import PostureMPC, PostureMPCSettings, _unicycle

DT = 0.02


def _arc_reference(pose, v, w, n):
    """Poses of the unicycle at (v, ω) for n steps from `pose` (the reference the MPC should ride)."""
    out, q = [], np.asarray(pose, dtype=float)
    for _ in range(n):
        q = _unicycle(q, (v, w), DT)
        out.append(q)
    return np.array(out)


def test_on_its_reference_it_commands_the_reference_speeds():
    """Robot on the planned arc, moving at the arc's (v, ω): every error term is zero, so is the correction."""
    mpc = PostureMPC(PostureMPCSettings(horizon=6), dt=DT)
    v, w = 0.5, 0.4
    mpc._u_prev = np.array([v, w])  # the command already issued: the arc's speeds
    pose = np.array([1.0, 2.0, 0.3])
    planned = _arc_reference(pose, v, w, 2)
    # a target on the same arc far ahead, so that eq. (26) continues the arc (κ = ω / v)
    target = _arc_reference(pose, v, w, 40)[-1]
    ref = mpc.reference(pose, planned, target)
    arc = _arc_reference(pose, v, w, 7)
    # eq. (26) toward a point on the arc follows the arc, up to its chord step against the model's Euler step:
    # d·φ per step (0.01 m × 0.008 rad ≈ 8e-5 m), summed over the horizon
    np.testing.assert_allclose(ref[:, :2], arc[:, :2], atol=7 * 0.01 * 0.008)
    u = mpc.command(pose, planned, target=target)
    assert u == pytest.approx((v, w), abs=0.02)


def test_from_rest_on_a_straight_path_it_reaches_the_planners_speed_and_stays_on_the_line():
    path = np.array([[0.0, 0.0], [5.0, 0.0]])
    cfg = PlannerConfig()
    planner, mpc = Planner(path, cfg, dt=DT), PostureMPC(dt=DT, phi_max=cfg.phi_max)
    q, u_prev = np.zeros(3), np.zeros(2)
    for _ in range(100):  # the ideal one-step-lag velocity loop: the step moves at (u(n−1) + u(n)) / 2
        plan = planner.plan(q)
        u = np.array(mpc.command(q, plan.planned, target=plan.target))
        q, u_prev = _unicycle(q, (u + u_prev) / 2, DT), u
    assert u[0] == pytest.approx(min(cfg.v_ref, cfg.d_max / DT), rel=1e-3)
    assert abs(q[1]) < 1e-9 and abs(q[2]) < 1e-9


def test_its_limits_hold_for_a_target_behind_and_a_sharp_turn():
    s = PostureMPCSettings(v_max=0.6, w_max=1.0)
    mpc = PostureMPC(s, dt=DT)
    pose = (0.0, 0.0, 0.0)
    for target in ((-1.0, 0.2), (0.05, 1.0), (3.0, -0.5)):
        p1 = plan_step(pose, target, d_p_max=0.01, phi_max=0.03)
        p2 = plan_step(p1, target, d_p_max=0.01, phi_max=0.03)
        v, w = mpc.command(pose, np.array([p1, p2]), target=np.array(target))
        assert 0.0 <= v <= 0.6 + 1e-9 and abs(w) <= 1.0 + 1e-9
        assert math.isfinite(v) and math.isfinite(w)


@pytest.mark.parametrize("field,value", [("horizon", 0), ("q_pos", 0.0), ("s", -1.0), ("w_max", float("nan"))])
def test_bad_settings_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"PostureMPCSettings.{field}"):
        PostureMPCSettings(**{field: value})
