"""wmr_sim.tasks.paths (eqs. 29, 30, the right turn, CSV waypoints) and the path metrics of wmr_sim.tasks.metrics.

The built-ins are checked against the paper's formulas written out here with x(i) = 0.01 i (docs/design.md §2
section 2); the metrics against hand cases whose answers are plain geometry.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wmr_sim.tasks import metrics, paths

X = 0.01 * np.arange(1, 1001)  # x(i) = 0.01 i [m], i = 1..1000


# ---------------------------------------------------------------------------------------------- built-ins
def test_cosine_is_eq29():
    p = paths.cosine()
    assert p.shape == (1000, 2)
    np.testing.assert_allclose(p[:, 0], X, rtol=0, atol=1e-15)
    assert p[0, 0] == pytest.approx(0.01) and p[-1, 0] == pytest.approx(10.0)
    np.testing.assert_allclose(p[:, 1], np.cos(33 * np.pi / 1000 * X), rtol=0, atol=1e-15)


def test_decaying_sine_is_eq30():
    p = paths.decaying_sine()
    assert p.shape == (1000, 2)
    np.testing.assert_allclose(p[:, 0], X, rtol=0, atol=1e-15)
    y = 1.1 * np.sin(7 * np.pi / 26 * X) * np.exp(-0.35 * X)
    np.testing.assert_allclose(p[:, 1], y, rtol=0, atol=1e-15)


def test_right_turn_is_3m_a_90_degree_right_corner_3m():
    p = paths.right_turn()
    np.testing.assert_array_equal(p, [[0.0, 0.0], [3.0, 0.0], [3.0, -3.0]])
    np.testing.assert_allclose(np.hypot(*np.diff(p, axis=0).T), [3.0, 3.0])
    (c,) = metrics.corners(p)
    np.testing.assert_allclose(c.point, [3.0, 0.0], atol=1e-12)
    assert c.turn == pytest.approx(-math.pi / 2)  # right: clockwise, negative


def test_builtin_names_and_aliases():
    np.testing.assert_array_equal(paths.get("eq29"), paths.get("cosine"))
    np.testing.assert_array_equal(paths.get("eq30"), paths.get("decaying_sine"))
    np.testing.assert_array_equal(paths.get("right_turn"), paths.right_turn())
    with pytest.raises(ValueError, match="unknown path 'nosuchpath'.*right_turn"):
        paths.get("nosuchpath")


def test_start_pose_and_rotate():
    assert paths.start_pose(paths.right_turn()) == (0.0, 0.0, 0.0)
    assert paths.start_pose(np.array([[1.0, 1.0], [1.0, 3.0]]))[2] == pytest.approx(math.pi / 2)
    assert paths.start_pose(paths.right_turn(), heading=0.4)[2] == 0.4
    # a repeated first waypoint does not decide the heading: the first distinct one does
    assert paths.start_pose(np.array([[1.0, 1.0], [1.0, 1.0], [1.0, 3.0]]))[2] == pytest.approx(math.pi / 2)
    r = paths.rotate(paths.right_turn(), math.pi / 2)  # counter-clockwise about the first point
    np.testing.assert_allclose(r, [[0.0, 0.0], [0.0, 3.0], [3.0, 3.0]], atol=1e-12)


# ---------------------------------------------------------------------------------------------------- CSV
def test_load_csv_with_and_without_a_header(tmp_path):
    f = tmp_path / "p.csv"
    f.write_text("x,y\n0,0\n1.5, 2\n# a comment\n\n3,-1e-1\n")
    np.testing.assert_allclose(paths.load_csv(f), [[0, 0], [1.5, 2], [3, -0.1]])
    g = tmp_path / "q.csv"
    g.write_text("0,0\n1,1\n")
    np.testing.assert_allclose(paths.get(str(g)), [[0, 0], [1, 1]])  # get() reads a CSV too


@pytest.mark.parametrize(
    "text, needle",
    [
        ("x,y\n0,0\nfoo,bar\n1,1\n", "line 3: expected two numbers x,y, got 'foo,bar'"),
        ("x,y\n0,0\n1\n", "line 3: 1 column(s) in '1'; expected exactly 2"),
        ("x,y\n0,0\nnan,1\n", "line 3: expected two finite numbers"),
        ("x,y\n0,0\n", "holds 1 waypoint(s) (header 'x,y' skipped); a path needs at least 2"),
        ("x,y\n", "holds 0 waypoint(s)"),
        ("x,y\n2,2\n2,2\n", "the same point"),
    ],
)
def test_load_csv_rejects_bad_files_with_clear_errors(tmp_path, text, needle):
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(ValueError) as exc:
        paths.load_csv(f)
    assert needle in str(exc.value) and "bad.csv" in str(exc.value)


def test_load_csv_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="path file not found"):
        paths.load_csv(tmp_path / "none.csv")
    with pytest.raises(FileNotFoundError):
        paths.get(str(tmp_path / "none.csv"))


# -------------------------------------------------------------------------------------------- metrics
RT = paths.right_turn()


def test_cross_track_hand_cases():
    pts = np.array([[1.5, 0.2], [1.5, -0.3], [3.1, -1.5], [4.0, 1.0], [-1.0, 0.0], [3.0, -3.0]])
    expected = [0.2, 0.3, 0.1, math.sqrt(2), 1.0, 0.0]  # (4, 1) is nearest the corner (3, 0)
    np.testing.assert_allclose(metrics.cross_track(pts, RT), expected, atol=1e-12)
    # the path's own points have zero cross-track; a degenerate repeated vertex is harmless
    np.testing.assert_allclose(metrics.cross_track(RT, np.vstack([RT[:2], RT[1:]])), 0.0, atol=1e-15)


def test_corners_hand_cases():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)  # two left turns of 90°
    found = metrics.corners(square)
    np.testing.assert_allclose([c.point for c in found], [[1, 0], [1, 1]], atol=1e-12)
    np.testing.assert_allclose([c.turn for c in found], [math.pi / 2, math.pi / 2], atol=1e-12)
    bend = np.array([[0, 0], [1, 0], [2, math.tan(math.radians(20))]])  # a 20° bend
    assert metrics.corners(bend) == []  # below the default 30°
    (c,) = metrics.corners(bend, min_angle=math.radians(10))
    np.testing.assert_allclose(c.point, [1, 0], atol=1e-12)
    assert c.turn == pytest.approx(math.radians(20))
    assert metrics.corners(paths.cosine()) == []  # a sampled smooth curve has no corners


def test_overshoot_right_turn_hand_cases():
    assert metrics.overshoot(np.array([[3.1, -1.5]]), RT) == pytest.approx(0.1)  # outside the second leg
    assert metrics.overshoot(np.array([[2.9, -1.5]]), RT) == 0.0  # inside
    assert metrics.overshoot(np.array([[1.5, 0.3]]), RT) == 0.0  # outside, but before the corner
    track = np.array([[0, 0], [2, 0], [3.05, -0.5], [3.2, -1.0], [3.02, -2.0]])
    assert metrics.overshoot(track, RT) == pytest.approx(0.2)  # the largest excursion
    assert metrics.overshoot(RT, RT) == 0.0


def test_overshoot_left_turn_is_mirrored():
    lt = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 3.0]])
    assert metrics.overshoot(np.array([[3.1, 1.5]]), lt) == pytest.approx(0.1)  # right of +y: outside
    assert metrics.overshoot(np.array([[2.9, 1.5]]), lt) == 0.0
    assert metrics.overshoot(np.array([[3.1, 1.5]]), paths.cosine()) == 0.0  # no corners, no overshoot


def test_rms_and_one_step_lag_floor_hand_cases():
    assert metrics.rms([3.0, -4.0]) == pytest.approx(math.sqrt(12.5))
    assert math.isnan(metrics.rms([]))
    R_d = np.array([[0.1, 0.0], [0.3, -0.2], [0.3, -0.2]])
    # steps from rest: (0.1, 0), (0.2, −0.2), (0, 0)
    fv, fw = metrics.one_step_lag_floor(R_d)
    assert fv == pytest.approx(math.sqrt((0.01 + 0.04) / 3)) and fw == pytest.approx(math.sqrt(0.04 / 3))
