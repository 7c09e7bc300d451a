"""Score a recorded Gymnasium rollout with the testbed's metrics: `evaluate`.

An agent on ``WMR-Velocity-v0`` or ``WMR-Path-v0`` gets, in every step's ``info``, the row of the testbed's
episode for that step (ground truth, command, measurement, torques: the envs' docstrings say which instant each
key refers to). `evaluate` stacks those rows into a `wmr_sim.tasks.episodes.VelocityEpisode` or `DriveEpisode` and
gives the same metrics `wmr compare` reports for a controller (`wmr_sim.tasks.rows.velocity_row`, `drive_row`):

    infos = []
    obs, info = env.reset(seed=0)
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        infos.append(info)
        if terminated or truncated:
            break
    row = evaluate(infos)                                   # WMR-Velocity-v0
    row = evaluate(infos, kind="drive", path=reset_path)    # WMR-Path-v0 (its reset info's "path")

Needs no gymnasium: a rollout is plain dicts and arrays.
"""

from __future__ import annotations

import math

import numpy as np

from wmr_sim.tasks.episodes import DriveEpisode, VelocityEpisode
from wmr_sim.tasks.metrics import torque_rate_rms, velocity_metrics
from wmr_sim.tasks.rows import VELOCITY_METRICS, _constraints, drive_row

__all__ = ["evaluate", "velocity_episode_row"]

KINDS = ("velocity", "drive")
_SHAPES = {"R_d": 2, "R_meas": 2, "R_true": 2, "torque": 2, "torque_requested": 2, "pose": 3, "pose_odom": 3}
_NEEDED = {  # what the metrics read; the other keys of _SHAPES are NaN when missing
    "velocity": ("R_d", "R_true", "torque", "torque_requested"),
    "drive": ("R_d", "R_true", "torque", "torque_requested", "pose"),
}


def velocity_episode_row(ep: VelocityEpisode, limits=None) -> dict:
    """The row `wmr_sim.tasks.rows.velocity_row` gives for a velocity episode that ran without a fault: the same
    metric functions (`velocity_metrics`, `torque_rate_rms`, the constraints) and the same keys."""
    row = velocity_metrics(ep)
    row["torque_rate_rms"] = torque_rate_rms(ep.torque)
    row.update(_constraints(ep, limits))
    return {k: row[k] for k in VELOCITY_METRICS}


def evaluate(rollout, *, kind: str = "velocity", path=None, limits=None) -> dict:
    """The testbed's metrics of a recorded Gym rollout.

    Args:
        rollout: the ``info`` dicts of the steps, in order (a reset's info in front, NaN torques, is dropped), or
            a dict of stacked arrays under the same keys (one row per step; ``failure`` may be one string,
            ``reached_end`` one bool).
        kind: "velocity" (``WMR-Velocity-v0``): the row of `wmr_sim.tasks.rows.velocity_row` — RMS, settled RMS,
            peak torque, torque rate, constraint counts; a rollout that failed (a simulator warning, tipping
            over: a non-empty ``failure``) gives NaNs and ``failure``, as velocity_row does.
            "drive" (``WMR-Path-v0``): `wmr_sim.tasks.rows.drive_row` — cross-track RMS and max, overshoot after
            corners, completion time, peak torque, torque rate, constraints (and ``failure``, if any).
            A rollout stopped before its episode ended is scored over the steps it has.
        path: the reference path (M, 2) of a drive (the ``"path"`` of WMR-Path-v0's reset info; taken from the
            rollout when it has one).
        limits: `wmr_sim.settings.ConstraintSettings` for the constraint metrics (default: its defaults).
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    rows, path_in = _stack(rollout, kind)
    failure = rows["failure"]
    if kind == "velocity":
        if failure:
            return {**{k: float("nan") for k in VELOCITY_METRICS}, "failure": failure}
        return velocity_episode_row(_velocity_episode(rows), limits)
    path = path if path is not None else path_in
    if path is None:
        raise ValueError("kind='drive' needs the reference path: path=… (the 'path' of WMR-Path-v0's reset info)")
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or path.shape[1] != 2 or len(path) < 2 or not np.isfinite(path).all():
        raise ValueError(f"path must be a finite (M, 2) array with M ≥ 2, got shape {path.shape}")
    return drive_row(_drive_episode(rows), path, limits)


def _velocity_episode(rows: dict) -> VelocityEpisode:
    tilt = rows.get("tilt")
    max_tilt = max(0.0, float(np.max(tilt))) if tilt is not None and len(tilt) else float("nan")
    return VelocityEpisode(
        rows["R_d"],
        rows["R_meas"],
        rows["R_true"],
        rows["torque"],
        rows["pose"],
        rows["pose_odom"],
        max_tilt,
        torque_requested=rows["torque_requested"],
    )


def _drive_episode(rows: dict) -> DriveEpisode:
    keep = ~rows["plant_warning"]  # run_drive_episode keeps no row for a step the simulator warned in
    n = int(keep.sum())
    reached = bool(rows["reached_end"]) and not rows["failure"]
    dt = rows.get("dt")
    completion = n * dt if reached and dt is not None else float("nan")
    nan2 = np.full((n, 2), np.nan)
    return DriveEpisode(
        pose=rows["pose"][keep],
        pose_odom=rows["pose_odom"][keep],
        R_d=rows["R_d"][keep],
        R_true=rows["R_true"][keep],
        torque=rows["torque"][keep],
        planned=rows["planned"][keep] if "planned" in rows else np.full((n, 2, 3), np.nan),
        target=rows["target"][keep] if "target" in rows else nan2,
        R_d_shadow=nan2,
        reached_end=reached,
        completion_s=completion,
        failure=rows["failure"],
        torque_requested=rows["torque_requested"][keep],
    )


def _last_str(x) -> str:
    """The last non-empty failure message of a row of them (or the one message)."""
    if x is None:
        return ""
    if isinstance(x, str):
        return x
    msgs = [str(m) for m in np.ravel(np.asarray(x, dtype=object)) if m is not None and str(m)]
    return msgs[-1] if msgs else ""


def _stack(rollout, kind: str) -> tuple[dict, np.ndarray | None]:
    """Rows as arrays (N, …) under the info keys, plus the reference path when the rollout carries one."""
    path = None
    if isinstance(rollout, dict):
        raw = dict(rollout)
        path = raw.pop("path", None)
    else:
        infos = list(rollout)
        if not all(isinstance(i, dict) for i in infos):
            raise ValueError("rollout must be a list of the env's info dicts or a dict of stacked arrays")
        if infos and "path" in infos[0]:
            path = infos[0]["path"]
        if infos and not np.isfinite(np.asarray(infos[0].get("torque", 0.0), dtype=float)).all():
            infos = infos[1:]  # the reset's info: the state at 0, no torque applied yet
        if not infos:
            raise ValueError("rollout has no steps (a list of the info dicts env.step returned)")
        raw = {}
        for key in {k for i in infos for k in i}:
            if key != "path":
                raw[key] = [i.get(key) for i in infos]
    missing = [k for k in _NEEDED[kind] if k not in raw]
    if missing:
        raise ValueError(f"rollout lacks {missing} (the info keys of the env's steps); has {sorted(raw)}")
    rows: dict = {}
    for key, val in raw.items():
        if key in ("failure", "reached_end", "plant_warning", "dt", "utility", "cross_track", "tilt", "step"):
            continue
        try:
            rows[key] = np.asarray(val, dtype=float)
        except (TypeError, ValueError):
            continue  # something of the agent's own: not a metric's input
    n = len(rows["R_true"])
    if n == 0:
        raise ValueError("rollout has no steps")
    for key, width in _SHAPES.items():
        if key not in rows:
            rows[key] = np.full((n, width), np.nan)
        elif rows[key].shape != (n, width):
            raise ValueError(f"rollout {key!r} must have shape ({n}, {width}), got {rows[key].shape}")
    steps = raw.get("step")
    if steps is not None and not np.array_equal(np.asarray(steps, dtype=float), np.arange(n)):
        raise ValueError("rollout 'step' must run 0, 1, …, N−1: one episode's steps, in order, from its reset")
    rows["failure"] = _last_str(raw.get("failure"))
    warned = raw.get("plant_warning")
    rows["plant_warning"] = (
        np.zeros(n, dtype=bool) if warned is None else np.broadcast_to(np.asarray(warned, dtype=bool), (n,))
    )
    reached = raw.get("reached_end")
    rows["reached_end"] = bool(np.ravel(np.asarray(reached, dtype=bool))[-1]) if reached is not None else False
    dt = raw.get("dt")
    if dt is not None:
        dt = float(np.ravel(np.asarray(dt, dtype=float))[0])
        rows["dt"] = dt if math.isfinite(dt) and dt > 0 else None
    if raw.get("tilt") is not None:
        rows["tilt"] = np.ravel(np.asarray(raw["tilt"], dtype=float))
    return rows, path
