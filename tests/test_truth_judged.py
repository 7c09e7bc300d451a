"""A drive is judged on the truth (docs/design.md §4): a left rear wheel 2 % smaller than the one odometry
assumes keeps the odometry on the path while the true robot turns off it; cross-track, the end of the path and the
odometry's drift say so. The controllers still see odometry and encoders only."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from wmr_sim.controllers.baselines import PIGains

from wmr_sim import api
from wmr_sim.catalogue.build import classic_loop
from wmr_sim.params import TABLE1
from wmr_sim.plant.mujoco_plant import Plant, PlantConfig
from wmr_sim.settings import build
from wmr_sim.tasks.metrics import DRIVE_ODOMETRY_METRICS, TRUE_END_TOLERANCE, cross_track

ROOT = Path(__file__).resolve().parents[1]
SHRINK = 0.02  # the left wheel's collision sphere 2 % smaller than r
GOAL = 0.05  # PlannerConfig().goal_tolerance


def _asymmetric_model(tmp_path: Path) -> Path:
    """models/wmr.xml with the left rear wheel's collision sphere (the one that rolls) 2 % smaller."""
    src = (ROOT / "models" / "wmr.xml").read_text()
    tag = '<geom name="left_wheel_collision" class="rear_wheel_collision"/>'
    assert src.count(tag) == 1
    edited = src.replace(tag, tag[:-2] + f' size="{TABLE1.r * (1.0 - SHRINK):.6f}"/>')
    out = tmp_path / "wmr_small_left_wheel.xml"
    out.write_text(edited)
    return out


def _drive(plant):
    """Pure pursuit in front of a PI loop on eq. (30) (neither needs training)."""
    s = build({})
    loop = classic_loop(s, "pi", PIGains(20.0, 100.0))
    return api.drive(loop, "pure_pursuit", path="decaying_sine", settings=s, plant=plant)


def _length(path: np.ndarray) -> float:
    return float(np.sum(np.hypot(*np.diff(path, axis=0).T)))


@pytest.fixture(scope="module")
def asymmetric_drive(tmp_path_factory):
    return _drive(Plant(PlantConfig(model=str(_asymmetric_model(tmp_path_factory.mktemp("model"))))))


def test_a_smaller_left_wheel_keeps_odometry_on_the_path_and_takes_the_truth_off_it(asymmetric_drive):
    """Odometry takes the left wheel's travel as r φ_l; it is (1 − 0.02) r φ_l. With the odometry held on the path
    (the left wheel turning ≈ as far as the right, φ_l ≈ s / r), the true heading drifts from the odometry's at
    k = 0.02 / (2b) per metre driven, so after s metres the truth is off sideways by (1 − cos ks) / k ≈ k s² / 2:
    ≈ 1.96 m at the end of eq. (30)'s L ≈ 10.3 m, and its cross-track RMS over the drive ≈ k L² / (2√5) ≈ 0.9 m.
    The small-angle forms, the path's waves (the left wheel's travel is not exactly s) and the robot's own pace
    along the path are within a quarter; the assertions leave half."""
    ep, ref, row = asymmetric_drive
    k, L = SHRINK / (2.0 * TABLE1.b), _length(ref)
    drift_end = (1.0 - math.cos(k * L)) / k
    rms_truth = k * L**2 / (2.0 * math.sqrt(5.0))
    for name in DRIVE_ODOMETRY_METRICS:
        assert math.isfinite(row[name]), name
    # what the robot measures: on the path (pure pursuit's 3 cm on smooth curves, tests/test_baselines.py)
    assert row["rms_cross_track_odom_m"] < 0.03, row
    assert ep.odometry_reached_end  # the robot believes it reached the end ...
    assert not ep.reached_end and not row["reached_end"]  # ... the truth did not
    assert math.isnan(row["completion_s"])
    assert row["failure"].startswith("stopped where its odometry put the end of the path"), row["failure"]
    assert ep.end_error_m > TRUE_END_TOLERANCE * GOAL
    # the truth: far off the path
    assert row["rms_cross_track_m"] - row["rms_cross_track_odom_m"] > 0.5 * rms_truth, (row, rms_truth)
    assert row["odometry_drift_end_m"] == pytest.approx(drift_end, rel=0.25), (row, drift_end)
    assert row["odometry_drift_max_m"] >= row["odometry_drift_end_m"]
    # the numbers are the truth's and the odometry's rows
    assert row["rms_cross_track_m"] == pytest.approx(np.sqrt(np.mean(cross_track(ep.pose[:, :2], ref) ** 2)))
    drift = np.hypot(*(ep.pose[:, :2] - ep.pose_odom[:, :2]).T)
    assert row["odometry_drift_end_m"] == pytest.approx(drift[-1]) and row["odometry_drift_max_m"] == drift.max()
    # the velocity loop saw the encoders: ω from the wheels says straight on average, the truth turned k v
    assert ep.R_meas.shape == ep.R_true.shape
    dw = np.mean(ep.R_true[:, 1] - ep.R_meas[:, 1])
    assert dw == pytest.approx(k * np.mean(ep.R_meas[:, 0]), rel=0.25), dw


def test_the_shipped_robot_reaches_the_end_on_the_truth_too():
    """Equal wheels: the odometry drifts only by slip (under a millimetre here), so truth and odometry agree and the
    drive that stopped on odometry reached the end on the truth as well (within `TRUE_END_TOLERANCE` goals)."""
    ep, ref, row = _drive(Plant())
    assert ep.odometry_reached_end and ep.reached_end and row["reached_end"], row.get("failure")
    assert "failure" not in row and math.isfinite(row["completion_s"])
    assert ep.end_error_m < TRUE_END_TOLERANCE * GOAL
    assert row["odometry_drift_max_m"] < 0.2 * GOAL, row
    assert abs(row["rms_cross_track_m"] - row["rms_cross_track_odom_m"]) < 0.2 * GOAL, row


def test_a_nominal_plant_has_no_drift():
    """`NominalPlant`: its odometry is its truth."""
    from wmr_sim.tasks.nominal_plant import NominalPlant

    ep, ref, row = _drive(NominalPlant())
    assert ep.reached_end and row["odometry_drift_max_m"] == 0.0
    assert row["rms_cross_track_odom_m"] == row["rms_cross_track_m"]


def test_the_recording_has_the_encoders_and_the_odometry_beside_the_truth(asymmetric_drive, tmp_path):
    import rerun.chunk as rrc

    from wmr_sim.io.recording import RECORDING_FILE, Recording

    ep, ref, _ = asymmetric_drive
    with Recording(tmp_path) as rec:
        rec.drive_episode(
            ep,
            "drive",
            dt=0.02,
            reference=ref,
            cross_track=cross_track(ep.pose[:, :2], ref),
            cross_track_odom=cross_track(ep.pose_odom[:, :2], ref),
        )
    chunks: dict[str, list] = {}
    for ch in rrc.RrdReader(str(tmp_path / RECORDING_FILE)).store().stream():
        chunks.setdefault(str(ch.entity_path).strip("/"), []).append(ch)
    for entity in (
        "drive/signals/velocity/encoder/v",
        "drive/signals/velocity/encoder/w",
        "drive/signals/velocity/v",
        "drive/signals/path/cross_track",
        "drive/signals/path/cross_track_odom",
        "drive/signals/path/odometry_drift",
        "drive/world/trajectory/true",
        "drive/world/trajectory/odometry",
    ):
        assert entity in chunks, (entity, sorted(chunks))
    for entity in ("drive/signals/velocity/encoder/w", "drive/signals/path/odometry_drift"):
        assert sum(c.num_rows for c in chunks[entity]) == len(ep.R_d), entity
