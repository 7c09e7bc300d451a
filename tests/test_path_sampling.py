"""Paths as users give them: the planner's arc-line smoothing and every path metric do not depend on how a
path is sampled (three vertices, a waypoint every 0.5 m, 5 cm or 1 cm, irregular spacing with 1 mm of
noise on each waypoint, rotated), and smooth sampled curves (eqs. (29), (30)) are not distorted by arc-line.

Tolerances: arc-line within 1 cm of the vertex form's (its corner is found from the geometry, legs fitted
over 0.4 m: 1 mm of waypoint noise moves them by well under 1 mm); closed-loop cross-track and overshoot
within 5 mm, completion within 0.1 s (5 control steps) of the vertex form's.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from wmr_sim.controllers.baselines import ComputedTorqueLoop, Kanayama, PIGains
from wmr_sim.controllers.planner import Planner, PlannerConfig, Polyline, arc_line, find_corners

from wmr_sim.tasks import metrics, paths
from wmr_sim.tasks.episodes import run_drive_episode
from wmr_sim.tasks.nominal_plant import NominalPlant

DT = 0.02
GAMMA = 1.1  # the paper's Fig. 11


def resample(points: np.ndarray, spacing: float, *, irregular: bool = False, noise: float = 0.0, seed: int = 0):
    """The polyline through `points` as waypoints about `spacing` metres apart: evenly along each segment (its
    vertices kept), or at uniformly random arc lengths over the whole path (`irregular`: a corner is cut by
    the gap around it), each interior waypoint then moved by U[−noise, noise] in x and y."""
    rng = np.random.default_rng(seed)
    pl = Polyline(points)
    if irregular:
        s = np.sort(rng.uniform(0.0, pl.length, max(1, int(round(pl.length / spacing))) - 1))
    else:
        pieces = [
            np.linspace(a, b, max(1, int(round((b - a) / spacing))) + 1)[1:]
            for a, b in zip(pl.s[:-1], pl.s[1:], strict=True)
        ]
        s = np.concatenate(pieces)[:-1]
    out = np.array([pl.point_at(x) for x in np.concatenate([[0.0], s, [pl.length]])])
    if noise:
        out[1:-1] += rng.uniform(-noise, noise, size=out[1:-1].shape)
    return out


def hausdorff(a: np.ndarray, b: np.ndarray) -> float:
    """The largest distance from a point of either polyline to the other polyline [m]."""
    return max(float(metrics.cross_track(a, b).max()), float(metrics.cross_track(b, a).max()))


SAMPLINGS = {
    "0.5 m": dict(spacing=0.5),
    "5 cm": dict(spacing=0.05),
    "1 cm": dict(spacing=0.01),
    "irregular 1 cm": dict(spacing=0.01, irregular=True),
    "irregular 1 cm, 1 mm noise": dict(spacing=0.01, irregular=True, noise=0.001),
}


@pytest.mark.parametrize("rotation", [0.0, 1.0])
@pytest.mark.parametrize("sampling", list(SAMPLINGS))
def test_arc_line_of_a_sampled_right_turn_is_the_vertex_forms(sampling, rotation):
    vertices = paths.rotate(paths.right_turn(), rotation)
    dense = resample(vertices, **SAMPLINGS[sampling])
    ref = arc_line(vertices, GAMMA)
    out = arc_line(dense, GAMMA)
    assert hausdorff(out, ref) < 0.01
    # one corner, at the vertex, turning −90° (1 mm of noise on 0.4 m legs: < 0.5° and < 2 mm)
    (c,) = find_corners(dense, min_turn=math.radians(30.0))
    np.testing.assert_allclose(c.point, vertices[1], atol=0.002)
    assert c.turn == pytest.approx(-math.pi / 2, abs=math.radians(0.5))
    # the arc really cuts the corner: the smoothed path passes γ (√2 − 1) = 0.456 m inside the vertex
    assert metrics.cross_track(vertices[1:2], out)[0] == pytest.approx(GAMMA * (math.sqrt(2) - 1), abs=0.01)


def test_arc_line_of_a_sampled_zigzag_keeps_every_corner():
    zz = np.array([[0.0, 0.0], [2.0, 1.0], [4.0, 0.0], [6.0, 1.0]])  # ±53° corners, 2.24 m legs
    ref = arc_line(zz, GAMMA)
    for spec in SAMPLINGS.values():
        dense = resample(zz, **spec)
        assert len(find_corners(dense, min_turn=math.radians(30.0))) == 2
        assert hausdorff(arc_line(dense, GAMMA), ref) < 0.01


@pytest.mark.parametrize("name", ["cosine", "decaying_sine"])
def test_smooth_sampled_curves_are_not_distorted_by_arc_line(name):
    # eq. (29) curves with radius ≥ 93 m, eq. (30) with radius ≥ 1.27 m > γ: nothing sharper than the arc
    p = paths.get(name)
    np.testing.assert_array_equal(arc_line(p, GAMMA), p)
    assert find_corners(p, min_turn=math.radians(30.0)) == []
    noisy = p.copy()
    noisy[1:-1] += np.random.default_rng(1).uniform(-0.001, 0.001, size=noisy[1:-1].shape)
    assert hausdorff(arc_line(noisy, GAMMA), noisy) < 0.001
    assert metrics.overshoot(p + [0.0, 0.2], p) == 0.0  # no corner, no overshoot


def test_overshoot_is_measured_on_the_geometry_not_on_one_segment_of_the_sampling():
    rt = paths.right_turn()
    track = np.array([[0.0, 0.0], [2.0, 0.0], [3.05, -0.5], [3.066, -1.0], [3.02, -2.0], [3.0, -2.9]])
    assert metrics.overshoot(track, rt) == pytest.approx(0.066)
    for spec in SAMPLINGS.values():
        dense = resample(rt, **spec)
        assert metrics.overshoot(track, dense) == pytest.approx(0.066, abs=0.002)  # the noise of the leg fit


def _drive(path: np.ndarray, gamma: float):
    """Kanayama posture control over a deadbeat computed-torque loop on the nominal plant (no learning, so the
    only difference between two samplings is the path itself)."""
    planner = Planner(path, PlannerConfig(arc_gamma=gamma), dt=DT)
    loop = ComputedTorqueLoop(PIGains(1.0 / DT, 0.0), dt=DT)
    ep = run_drive_episode(
        NominalPlant(dt=DT),
        loop,
        Kanayama(dt=DT),
        planner,
        start=paths.start_pose(paths.right_turn()),
        time_limit_s=2.0 * planner.smoothed.length / planner.config.v_ref,
    )
    assert ep.reached_end, ep.failure
    xy = ep.pose[:, :2]
    rt = paths.right_turn()
    ct = metrics.cross_track(xy, path)
    return float(np.sqrt(np.mean(ct**2))), metrics.overshoot(xy, path), ep.completion_s, metrics.overshoot(xy, rt)


@pytest.mark.parametrize("gamma", [0.0, GAMMA])
def test_drive_metrics_of_a_sampled_right_turn_match_the_vertex_forms(gamma):
    ref_ct, ref_ov, ref_t, _ = _drive(paths.right_turn(), gamma)
    if gamma:
        assert ref_ov < _drive(paths.right_turn(), 0.0)[1]  # arc-line lowers the overshoot (Fig. 11)
    for name in ("5 cm", "1 cm", "irregular 1 cm, 1 mm noise"):
        ct, ov, t, ov_vertices = _drive(resample(paths.right_turn(), **SAMPLINGS[name]), gamma)
        assert abs(ct - ref_ct) < 0.005, name
        assert abs(ov - ref_ov) < 0.005, name
        assert abs(t - ref_t) <= 0.1 + 1e-9, name
        assert abs(ov_vertices - ref_ov) < 0.005, name  # the same drive measured on the vertex form
