"""The overshoot metric on paths that come back near an earlier leg: each corner is measured on its own stretch."""

import numpy as np
from wmr_sim.controllers.planner import Polyline

from wmr_sim.tasks import metrics

CROSSING = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 2.0], [2.0, 2.0], [2.0, -1.5]])
"""Three left turns; the last leg crosses the first 2 m after the start."""


def _driven(path, offset=0.0, n=3000):
    pl = Polyline(path)
    return np.array([pl.point_at(s) for s in np.linspace(0.0, pl.length, n)]) + offset


def test_tracking_a_self_crossing_path_exactly_has_no_overshoot():
    assert len(metrics.corners(CROSSING)) == 3
    # measured on the outgoing leg's line alone, the first leg (2 m behind the last corner) counted as an
    # excursion of 2.0 m; followed along the path, there is none
    assert metrics.overshoot(_driven(CROSSING), CROSSING) == 0.0


def test_an_excursion_after_the_last_corner_is_still_found():
    xy = _driven(CROSSING)
    s = metrics.progress(xy, CROSSING)
    last = metrics._corner_arc_lengths(CROSSING, metrics.corners(CROSSING))[-1]
    bump = (s > last + 0.2) & (s < last + 0.6)
    xy[bump, 0] -= 0.05  # 5 cm to the outside of the last (left) turn: the right of the southward leg, -x
    assert abs(metrics.overshoot(xy, CROSSING) - 0.05) < 1e-9
