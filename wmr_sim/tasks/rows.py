"""One episode → the row of metrics a comparison table, a sweep and `wmr_sim.evaluate` write.

`velocity_row` runs a velocity episode and scores it (a fault gives NaNs and ``failure``), `drive_row` scores a
drive; the experiments by name (`VELOCITY_EXPERIMENTS`, `DRIVE_EXPERIMENTS`) and the metrics of each row
(`VELOCITY_METRICS`, `DRIVE_METRICS`) are the columns every study shares.
"""

from __future__ import annotations

import numpy as np

from wmr_sim.controllers.planner import ARC_GAMMA_FIG11 as ARC_GAMMA
from wmr_sim.controllers.protocols import DivergenceError
from wmr_sim.params import TABLE1
from wmr_sim.tasks import commands as cmd
from wmr_sim.tasks.episodes import EpisodeFailed, run_velocity_episode
from wmr_sim.tasks.metrics import (
    CONSTRAINT_METRICS,
    DRIVE_ODOMETRY_METRICS,
    ConstraintSettings,
    constraint_metrics,
    drive_metrics,
    torque_rate_rms,
    velocity_metrics,
)

VELOCITY_EXPERIMENTS = cmd.PATTERNS
"""The velocity-loop experiments: the command patterns by name."""
"""The arc-line radius of the paper's Fig. 11 (as `wmr reproduce`)."""
DRIVE_EXPERIMENTS = {  # experiment → (path, arc-line γ; None: the planner settings')
    "cosine": ("cosine", None),
    "right_turn": ("right_turn", 0.0),
    "right_turn_arc_line": ("right_turn", ARC_GAMMA),
    "decaying_sine": ("decaying_sine", None),
}
VELOCITY_METRICS = (
    "rms_v",
    "rms_w",
    "rms_v_settled",
    "rms_w_settled",
    "peak_torque_nm",
    "torque_rate_rms",
    *CONSTRAINT_METRICS,
)
DRIVE_METRICS = (
    "rms_cross_track_m",
    "max_cross_track_m",
    "overshoot_m",
    "completion_s",
    "peak_torque_nm",
    "torque_rate_rms",
    *DRIVE_ODOMETRY_METRICS,
    *CONSTRAINT_METRICS,
)


def velocity_row(plant, loop, commands: np.ndarray, feedback: str, limits=None, wall_limit_s=None) -> dict:
    """The velocity metrics of one episode; a fault (divergence, tip-over, a controller's output that is not two
    finite torques, `wall_limit_s` seconds of wall-clock time) gives NaNs and `failure`."""
    try:
        ep = run_velocity_episode(plant, loop, commands, feedback=feedback, wall_limit_s=wall_limit_s)
    except (EpisodeFailed, DivergenceError) as exc:
        return {**{k: float("nan") for k in VELOCITY_METRICS}, "failure": str(exc)}
    row = velocity_metrics(ep)
    row["torque_rate_rms"] = torque_rate_rms(ep.torque)
    row.update(_constraints(ep, limits))
    return {k: row[k] for k in VELOCITY_METRICS}


def _constraints(ep, limits) -> dict:
    return constraint_metrics(ep, limits or ConstraintSettings(), r=TABLE1.r, b=TABLE1.b)


def drive_row(ep, path: np.ndarray, limits=None) -> dict:
    """The drive metrics of one episode (`wmr_sim.tasks.metrics.drive_metrics`) and its torque rate."""
    row = drive_metrics(ep, path)
    row["torque_rate_rms"] = torque_rate_rms(ep.torque)
    row.update(_constraints(ep, limits))
    return row
