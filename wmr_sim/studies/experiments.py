"""Experiments that wire a plant and the VNC together and write run directories.

- `train`: the supervised drive (eq. (27), 500 cycles) → config.toml, metrics.json, checkpoint/, trajectories.npz
- `velocity_test`: eq. (28) with a trained VNC, learning on or frozen → metrics.json, trajectories.npz
- each writes its figures into ``figures/`` after its episode (`wmr_sim.studies.run_figures`)
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from wmr_sim import registry
from wmr_sim.catalogue.build import (  # the first three re-exported: studies and tests load a training from here
    clone_vnc,  # noqa: F401
    load_inverse_model,  # noqa: F401
    load_trained,  # noqa: F401
    make_inverse_model,
    make_plant,
    make_vnc,
)
from wmr_sim.controllers.inverse_model import InverseVelocityModel
from wmr_sim.controllers.planner import Planner, arc_line
from wmr_sim.controllers.protocols import DivergenceError
from wmr_sim.controllers.vnc import VNC
from wmr_sim.io import runs
from wmr_sim.io.progress import Progress
from wmr_sim.io.recording import RECORDING_FILE, Recording, RerunSink
from wmr_sim.plant.config import MismatchFailed, PlantConfig
from wmr_sim.settings import ConfigError, Settings, build, dump_toml
from wmr_sim.studies import model_record
from wmr_sim.tasks import commands as cmd
from wmr_sim.tasks import paths
from wmr_sim.tasks.episodes import (
    EpisodeFailed,
    TrainingDiverged,
    VelocityEpisode,
    run_drive_episode,
    run_velocity_episode,
    supervised_drive,
)
from wmr_sim.tasks.metrics import (
    cross_track,
    drive_metrics,
    fault_metrics,
    one_step_lag_floor,
    prefixed,
    velocity_metrics,
)


def open_recording(out: Path, sink: RerunSink | None, name: str) -> Recording:
    return Recording(out, sink if sink is not None else RerunSink(), name=name)


def train(
    settings: Settings,
    out: str | Path,
    *,
    progress: bool | str = True,
    sink: RerunSink | None = None,
    recording: Recording | None = None,
    resume: bool = False,
    fit_pnc: bool = True,
    restart: bool = False,
) -> dict:
    """Run the supervised drive and write the run directory `out`. Returns the metrics.

    `resume`: continue the run in `out` from its checkpoint. `restart`: train `out` from cycle 1 again, in place
    (a run stopped before its first checkpoint, whose files `runs.remove_run_files` has removed).

    `fit_pnc`: fit the PNC's inverse velocity model on the last cycles (eqs. (23)-(25)), as the paper's protocol
    does; False for a training whose caller tests only the velocity loop (a designs comparison's job, a compare
    variant): the fit draws from a stream of its own, so the VNC is the same either way, and the run directory
    then says that it has no PNC (`load_inverse_model`).

    `progress`: True for a progress line on stderr, a string for labelled plain lines (`Progress`), False for none.

    On divergence the last good checkpoint stays in place, metrics.json records the failure, and
    TrainingDiverged is raised. The Rerun recording (cycles 1, 50, the middle and the last in full, the
    per-cycle RMS) goes to `recording` if given, else to a new one on `sink` that is closed on return.
    """
    own = recording is None  # a caller that passes its recording has prepared `out` already
    out = Path(out) if (resume or restart or not own) else runs.prepare_out_dir(out)
    if restart:
        runs.lock_run(out)
    if resume and (out / RECORDING_FILE).exists():  # keep the first part's recording beside the new one
        done = runs.load_checkpoint(out)[1].get("cycles_done", 0)
        os.replace(out / RECORDING_FILE, out / f"recording-until-cycle{done}.rrd")
    rec = open_recording(out, sink, "train") if own else recording
    try:
        attempt = 0
        while True:
            try:
                metrics = _train(settings, out, progress, rec, resume=resume, fit_pnc=fit_pnc)
                if attempt:
                    metrics["train.retries_used"] = attempt
                    runs.write_json(out / "metrics.json", metrics)
                return metrics
            except TrainingDiverged as exc:
                if attempt >= settings.train.retries:
                    raise
                attempt += 1
                vnc_cfg = dataclasses.replace(settings.vnc, alpha=settings.vnc.alpha / 2, beta=settings.vnc.beta / 2)
                settings = dataclasses.replace(settings, vnc=vnc_cfg)
                resume = (out / "checkpoint" / runs.CHECKPOINT_FILE).is_file()
                where = f"cycle {runs.load_checkpoint(out)[1]['cycles_done'] + 1}" if resume else "the start"
                print(
                    f"wmr train: {exc}; retry {attempt}/{settings.train.retries} from {where} with "
                    f"alpha = {vnc_cfg.alpha:g}, beta = {vnc_cfg.beta:g}",
                    file=sys.stderr,
                    flush=True,
                )
                runs.write_text(out / "config.toml", dump_toml(settings.to_dict()))
    finally:
        if own:
            rec.close_after(sys.exc_info()[1])
            _training_figures(out)


def _training_figures(out: Path) -> None:
    """A training run's own figures (`wmr_sim.studies.run_figures.train`), however it ended; one that cannot be
    drawn is a warning, never the run's failure. A training whose caller passes its recording (`wmr reproduce`)
    draws none: that study draws its own."""
    if not (out / "metrics.json").is_file():
        return
    try:
        from wmr_sim.studies import run_figures

        run_figures.train(out)
    except Exception as exc:  # a figure is a picture of the run, never a reason to lose it
        print(f"wmr train: warning: the figures were not drawn ({type(exc).__name__}: {exc})", file=sys.stderr)


def training_progress(out: str | Path, cycles: int | None) -> tuple[int | None, bool]:
    """How far the training run in `out` got: (the cycles its checkpoint holds, or None without one; whether it is
    finished — all `cycles` checkpointed (None: as many as its metrics say) and metrics.json telling of no error and
    no interrupt)."""
    out = Path(out)
    if not (out / "checkpoint" / runs.CHECKPOINT_FILE).exists() and not (out / "metrics.json").exists():
        return None, False
    done = int(runs.load_checkpoint(out)[1].get("cycles_done", 0))  # refuses a missing or corrupt checkpoint
    try:
        m = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return done, False
    ended = isinstance(m, dict) and not {"error", "interrupted_after_cycle", "write_error"} & set(m)
    return done, bool(ended and (cycles is None or done >= cycles) and m.get("train.cycles_done") == done)


class RunWriteError(RuntimeError):
    """A run could not write its files (a full disk, a file-size limit, a folder made read-only): the run holds its
    last whole checkpoint and nothing that claims more."""


class TrainingInterrupted(RuntimeError):
    """SIGINT or SIGTERM during training; the checkpoint holds the last completed cycle."""

    def __init__(self, cycles_done: int, out: Path) -> None:
        self.cycles_done, self.out = cycles_done, out
        super().__init__(f"interrupted after cycle {cycles_done}; continue with: wmr train --resume {out}")


def _train(
    settings: Settings, out: Path, progress: bool | str, rec: Recording, resume: bool = False, fit_pnc: bool = True
) -> dict:
    plant = make_plant(settings)
    vnc = make_vnc(settings)
    commands = cmd.supervised_drive()
    cycles = settings.train.cycles
    keep = {1, min(50, cycles), cycles}  # Fig. 8a (cycle 50) and 8b (the last) in full
    inv_from = max(1, cycles - settings.train.inverse_cycles)  # these cycles feed the inverse model
    rms_v, rms_w, kept, drives, start = _start_training(settings, out, vnc, resume)
    bar = Progress(cycles, enabled=bool(progress), label=progress if isinstance(progress, str) else "")
    floor_v, floor_w = one_step_lag_floor(commands)
    snapshot = {"cycle": start - 1, "state": vnc.state_dict()}

    saved = {"cycle": start - 1}  # the last cycle a checkpoint holds

    def checkpoint(cycle: int, state: dict) -> None:
        runs.save_checkpoint(
            out,
            {**state, **runs.progress_arrays(rms_v[:cycle], rms_w[:cycle], kept, drives)},
            runs.checkpoint_meta(settings, cycle),
        )
        saved["cycle"] = cycle

    def on_cycle(cycle: int, ep: VelocityEpisode) -> None:
        ev, ew = ep.rms
        rms_v.append(ev)
        rms_w.append(ew)
        if cycle in keep:
            kept.update(ep.arrays(prefix=f"cycle{cycle}."))
        if ep.detail:
            rec.velocity_episode(ep, f"train/cycle{cycle}", dt=plant.dt, model=getattr(plant, "model", None))
        if cycle >= inv_from:
            drives.append((ep.pose_odom if settings.train.feedback == "encoder" else ep.pose, ep.R_d))
        snapshot["cycle"], snapshot["state"] = cycle, vnc.state_dict()
        if cycle % settings.train.checkpoint_every == 0 or cycle == cycles:
            checkpoint(cycle, snapshot["state"])
        bar.update(cycle, f"cycle RMS v {ev:.4f} m/s, w {ew:.4f} rad/s")

    t0 = time.perf_counter()
    metrics: dict = {}
    write_failed = False
    try:
        detail = frozenset({1, min(50, cycles), max(1, cycles // 2), cycles}) if rec.enabled else frozenset()
        if start <= cycles:
            supervised_drive(
                plant,
                vnc,
                commands,
                cycles=cycles - start + 1,
                start_cycle=start,
                feedback=settings.train.feedback,
                on_cycle=on_cycle,
                detail_cycles=detail,
            )
        if fit_pnc:
            metrics.update(fit_inverse_model(settings, out, drives))
        else:
            metrics["pnc.fitted"] = False
    except TrainingDiverged as exc:
        metrics["error"] = str(exc)
        raise
    except KeyboardInterrupt:
        done = snapshot["cycle"]
        if done >= start:  # keep what finished: the state at the end of the last whole cycle
            checkpoint(done, snapshot["state"])
        metrics["interrupted_after_cycle"] = done
        raise TrainingInterrupted(done, out) from None
    except OSError as exc:  # nothing more is written: the run keeps its last whole checkpoint, and claims no more
        write_failed = True
        raise RunWriteError(_write_error(out, exc, saved["cycle"])) from None
    finally:
        if not write_failed:
            done = snapshot["cycle"]
            steps = (done - start + 1) * len(commands)
            metrics.update(_curve_metrics(rms_v, rms_w, done, (floor_v, floor_w), time.perf_counter() - t0, steps))
            _write_training(out, metrics, kept, rec, rms_v, rms_w, start if resume else None)
    return metrics


def _curve_metrics(rms_v: list, rms_w: list, done: int, floors: tuple, wall: float, steps: int) -> dict:
    """A training's learning curve and timing as its metrics.json holds them: the per-cycle RMS v and ω up to cycle
    `done`, the one-step-lag floors of eq. (27) (docs/design.md §4), the wall time and the µs per control step."""
    return {
        "train.rms_v_by_cycle": rms_v[:done],
        "train.rms_w_by_cycle": rms_w[:done],
        "train.floor_rms_v": floors[0],
        "train.floor_rms_w": floors[1],
        "train.cycles_done": done,
        "timing.train_wall_s": wall,
        "timing.us_per_step": wall / max(1, steps) * 1e6,
    }


def _start_training(settings: Settings, out: Path, vnc: VNC, resume: bool):
    """Where a training starts: (rms_v, rms_w, kept, drives, first cycle) from the checkpoint into `vnc` when it
    resumes, else nothing done and its config.toml written."""
    if not resume:
        runs.write_text(out / "config.toml", dump_toml(settings.to_dict()))
        model_record.record(out, settings)
        return [], [], {}, [], 1
    state, meta = runs.load_checkpoint(out)
    vnc.load_state_dict(state)
    rms_v, rms_w, kept, drives = runs.restore_progress(state)
    start = int(meta["cycles_done"]) + 1
    if len(rms_v) != start - 1:
        raise runs.CheckpointError(
            f"checkpoint in {str(out)!r} holds {len(rms_v)} cycles of metrics but says {start - 1} were done"
        )
    return rms_v, rms_w, kept, drives, start


def _write_training(out: Path, metrics: dict, kept: dict, rec: Recording, rms_v, rms_w, resumed_at) -> None:
    """What a training that ended or stopped writes last: metrics.json, trajectories.npz, the training curve."""
    if resumed_at is not None:
        metrics["train.resumed_at_cycle"] = resumed_at
    runs.write_json(out / "metrics.json", metrics)
    if kept:
        runs.save_npz(out / "trajectories.npz", kept)
    rec.training_curve(rms_v, rms_w)


def _write_error(out: Path, exc: OSError, saved: int) -> str:
    """What a training stopped by a failed write says: the cause, and what to do with the run."""
    cause = f"{exc.strerror or exc}" + (f" ({exc.filename})" if exc.filename else "")
    if saved <= 0:
        return f"could not write into {out}: {cause}; no checkpoint was written"
    return (
        f"could not write into {out}: {cause}; its checkpoint holds cycle {saved}: once there is room, continue "
        f"with: wmr train --resume {out}"
    )


def fit_inverse_model(settings: Settings, out: Path, drives: list[tuple[np.ndarray, np.ndarray]]) -> dict:
    """Levenberg–Marquardt on the last supervised cycles (eqs. (23)-(25)); the final cycle is held out.

    Writes checkpoint/pnc.npz (the PNC copies these weights) and returns the fit metrics.
    """
    model = make_inverse_model(settings)
    train_drives = drives[:-1] if len(drives) > 1 else drives
    t0 = time.perf_counter()
    results = model.fit(train_drives)
    lm_wall = time.perf_counter() - t0
    tv, tw = model.evaluate(*train_drives[-1])
    hv, hw = model.evaluate(*drives[-1])
    runs.save_checkpoint(
        out, model.state_dict(), {"inverse": settings.inverse.to_dict(), "dt": settings.plant.dt}, name=runs.PNC_FILE
    )
    return {
        "pnc.fit_rms_v": tv,
        "pnc.fit_rms_w": tw,
        "pnc.heldout_rms_v": hv,
        "pnc.heldout_rms_w": hw,
        "pnc.frame": settings.inverse.frame,
        "pnc.lm_steps_accepted": int(sum(r.accepted for rs in results.values() for r in rs)),
        "timing.lm_fit_s": lm_wall,
    }


def episode_camera(plant, rec: Recording, prefix: str, video: str | Path | None, rerun_camera: int | None):
    """The chase camera an episode was asked for (`wmr_sim.io.camera.EpisodeCamera`): frames to `video` (.mp4)
    and/or into the recording every `rerun_camera` steps; None when neither (nothing is rendered then)."""
    if video is None and rerun_camera is None:
        return None
    if getattr(plant, "model", None) is None:
        raise ValueError("a camera (--video, --rerun-camera) needs the MuJoCo plant, not --plant nominal")
    from wmr_sim.io.camera import VIDEO_EVERY, EpisodeCamera

    every = rerun_camera if rerun_camera is not None else VIDEO_EVERY
    return EpisodeCamera(
        plant, video=video, rerun=rec if rerun_camera is not None else None, prefix=prefix, every=every
    )


def velocity_test(
    settings: Settings,
    checkpoint: str | Path | None,
    out: str | Path,
    *,
    pattern: str | np.ndarray = "eq28",
    loop: str = "dhp",
    sink: RerunSink | None = None,
    video: str | Path | None = None,
    rerun_camera: int | None = None,
) -> dict:
    """Eq. (28) (or another pattern, or an (N, 2) command array) with the velocity loop `loop` (`wmr_sim.registry`:
    a built-in or yours); "dhp" is the trained VNC of `checkpoint`, `settings.vnc.learning` saying learning on or
    frozen. `video` (.mp4) and `rerun_camera` (every k-th step into the recording) add the chase camera."""
    loop = vnc_loop_name(loop, settings)
    commands = pattern_commands(pattern)
    controller = registry.make(loop, registry.ControllerContext(settings=settings, trained=checkpoint), kind="velocity")
    out = runs.prepare_out_dir(out)
    name = pattern if isinstance(pattern, str) else f"array ({len(commands)} steps)"
    run_table = {"checkpoint": str(checkpoint or ""), "pattern": name, "loop": loop}
    runs.write_text(out / "config.toml", dump_toml({**settings.to_dict(), "velocity_test": run_table}))
    model_record.record(out, settings)
    plant = make_plant(settings)
    t0 = time.perf_counter()
    with open_recording(out, sink, "velocity_test") as rec:
        cam = episode_camera(plant, rec, "velocity_test", video, rerun_camera)
        try:
            with controller_faults(out, f"the velocity loop {loop!r}"):
                ep = run_velocity_episode(
                    plant,
                    controller,
                    commands,
                    feedback=settings.train.feedback,
                    detail=rec.enabled,
                    on_step=cam,
                    wall_limit_s=settings.limits.episode_s,
                )
        except BaseException:
            if cam is not None:
                cam.close(finished=False)  # an interrupted video is dropped; a file already there is kept
            raise
        if cam is not None:
            cam.close()
        rec.velocity_episode(ep, "velocity_test", dt=plant.dt, model=getattr(plant, "model", None))
    metrics = prefixed("velocity_test", velocity_metrics(ep))
    metrics.update(prefixed("velocity_test", fault_metrics(ep, settings.plant, settings.plant.dt)))
    metrics["velocity_test.learning"] = bool(getattr(controller, "learning", False))
    metrics["velocity_test.loop"] = loop
    metrics["timing.velocity_test_wall_s"] = time.perf_counter() - t0
    runs.write_json(out / "metrics.json", metrics)
    runs.save_npz(out / "trajectories.npz", ep.arrays())
    from wmr_sim.studies import run_figures  # matplotlib: after the episode, never in its loop

    mode = "learning" if metrics["velocity_test.learning"] else "frozen"
    run_figures.velocity_test(out / "figures", ep.arrays(), plant.dt, title=f"velocity test {name} ({loop}, {mode})")
    if loop == "dhp" and settings.vnc.learning:
        runs.save_checkpoint(out, controller.state_dict(), runs.checkpoint_meta(settings, -1))
    return metrics


class ControllerRaised(EpisodeFailed):
    """A controller raised an exception of its own during a velocity test or a drive; its traceback is in the run's
    errors.log."""


@contextlib.contextmanager
def controller_faults(out: Path, who: str):
    """Within the block, an exception that is not the testbed's own verdict (a divergence, a fault, the wall clock,
    an interrupt) is the controller's: its traceback goes to `out`/errors.log and ControllerRaised names it."""
    try:
        yield
    except (EpisodeFailed, DivergenceError, runs.CheckpointError):
        raise
    except (Exception, SystemExit) as exc:  # sys.exit in a controller ends its episode, not the command, unsaid
        import traceback

        runs.write_text(out / "errors.log", "".join(traceback.format_exception(exc)))
        what = str(exc) if isinstance(exc, MismatchFailed) else f"{who} raised {type(exc).__name__}: {exc}"
        raise ControllerRaised(f"{what} (the traceback is in {out / 'errors.log'})") from None


def vnc_loop_name(loop: str, settings: Settings) -> str:
    """ "dhp" or "dhp_frozen" as ``vnc.learning`` says (``--frozen``: the checkpoint's VNC, weights fixed); any other
    loop as given."""
    if loop in ("dhp", "dhp_frozen"):
        return "dhp" if settings.vnc.learning else "dhp_frozen"
    return loop


def pattern_commands(pattern: str | Path | np.ndarray, *, dt: float | None = None) -> np.ndarray:
    """A command pattern by name (`wmr_sim.tasks.commands.PATTERNS`), a pattern file (.csv or .npy,
    `wmr_sim.tasks.commands.load_pattern`: a time column is held onto the control period `dt`, default
    `PlantConfig.dt`) or an (N, 2) array of (v_d, ω_d), checked (`wmr_sim.tasks.commands.check_commands`); anything
    else is a ConfigError naming the file, row and column and what is allowed."""
    if isinstance(pattern, str) and pattern in cmd.PATTERNS:
        return cmd.PATTERNS[pattern]()
    is_file = isinstance(pattern, str | Path)
    if is_file and Path(pattern).suffix.lower() not in (".csv", ".npy"):
        allowed = f"one of {list(cmd.PATTERNS)}, a .csv/.npy file or an (N, 2) array"
        raise ConfigError(f"pattern must be {allowed}, got {str(pattern)!r}")
    try:
        if is_file:
            return cmd.load_pattern(pattern, dt=PlantConfig().dt if dt is None else dt)
        return cmd.check_commands(pattern)
    except (ValueError, FileNotFoundError) as exc:
        raise ConfigError(str(exc)) from None


# ------------------------------------------------------------------------------------ autonomous drive
def make_posture(kind: str, inverse: InverseVelocityModel | None, dt: float, phi_max: float | None = None):
    """A built-in posture controller by name with the paper's settings (`wmr_sim.registry`; any registered or
    entry-point name works too). Prefer `wmr_sim.registry.make` with a context."""
    over = {"plant": {"dt": dt}} | ({"planner": {"phi_max": phi_max}} if phi_max is not None else {})
    ctx = registry.ControllerContext(settings=build(over), inverse=inverse)
    return registry.make(kind, ctx, kind="posture")


def record_drive(
    rec: Recording, ep, path: np.ndarray, settings: Settings, prefix: str, plant, arc_gamma: float | None = None
) -> None:
    """A drive into the Rerun recording, with its smoothed path and cross-track error."""
    if not rec.enabled:
        return
    gamma = settings.planner.arc_gamma if arc_gamma is None else arc_gamma
    smoothed = arc_line(path, gamma, min_corner=settings.planner.min_corner) if gamma > 0 else None
    rec.drive_episode(
        ep,
        prefix,
        dt=plant.dt,
        reference=path,
        smoothed=smoothed,
        cross_track=cross_track(ep.pose[:, :2], path),
        cross_track_odom=cross_track(ep.pose_odom[:, :2], path) if len(ep.pose_odom) else None,
        model=getattr(plant, "model", None),
    )


def run_drive(
    settings: Settings,
    vnc,
    inverse: InverseVelocityModel | None,
    *,
    path_name: str | None = None,
    posture=None,
    arc_gamma: float | None = None,
    start_heading: float | None = None,
    shadow: str | None = None,
    plant=None,
    detail: bool = False,
    on_step=None,
    trained=None,
):
    """One autonomous drive of the velocity loop `vnc` (any `VelocityLoop`) behind `posture` — a posture controller,
    or a name (`wmr_sim.registry`: built-in, registered or an entry point; default ``drive.posture``) made here with
    the planner's context (the path, its smoothing) and `inverse` / `trained` (the PNC's). Returns (episode,
    reference path). `detail` records per-step extras for Rerun; `on_step(n)` runs after each plant step (a camera).
    The time limit is ``drive.time_limit_factor`` × the smoothed path's length / ``planner.v_ref``."""
    drive = settings.drive
    path = paths.get(path_name or drive.path)
    pcfg = settings.planner if arc_gamma is None else dataclasses.replace(settings.planner, arc_gamma=arc_gamma)
    planner = Planner(path, pcfg, dt=settings.plant.dt)
    x0, y0, th0 = paths.start_pose(path, heading=start_heading)
    dx, dy, dth = drive.start_offset
    start = (x0 + dx, y0 + dy, th0 + dth)
    ctx = registry.ControllerContext(
        settings=settings, inverse=inverse, trained=trained, path=path, smoothed=planner.smoothed.points
    )
    post = posture if hasattr(posture, "command") else registry.make(posture or drive.posture, ctx, kind="posture")
    shadow_ctl = registry.make(shadow, ctx, kind="posture") if shadow else None
    limit = drive.time_limit_factor * planner.smoothed.length / pcfg.v_ref
    plant = plant if plant is not None else make_plant(settings)
    ep = run_drive_episode(
        plant,
        vnc,
        post,
        planner,
        start=start,
        time_limit_s=limit,
        feedback=settings.train.feedback,
        shadow=shadow_ctl,
        detail=detail,
        on_step=on_step,
        wall_limit_s=settings.limits.episode_s,
    )
    return ep, path


def drive(
    settings: Settings,
    checkpoint: str | Path | None,
    out: str | Path,
    *,
    loop: str = "dhp",
    sink: RerunSink | None = None,
    video: str | Path | None = None,
    rerun_camera: int | None = None,
) -> dict:
    """`wmr drive`: planner → posture controller (``drive.posture``: the frozen PNC, a baseline, yours) → velocity
    loop `loop` (the trained VNC, learning on, by default; any registered or entry-point loop) → plant; `video` and
    `rerun_camera` add the chase camera (`episode_camera`)."""
    loop = vnc_loop_name(loop, settings)
    posture = registry.check_settings(settings).drive.posture  # a bad name stops before the run directory is made
    ctx = registry.ControllerContext(settings=settings, trained=checkpoint)
    controller = registry.make(loop, ctx, kind="velocity")
    out = runs.prepare_out_dir(out)
    run_table = {"checkpoint": str(checkpoint or ""), "loop": loop, "posture": posture}
    runs.write_text(out / "config.toml", dump_toml({**settings.to_dict(), "drive_run": run_table}))
    model_record.record(out, settings)
    t0 = time.perf_counter()
    with open_recording(out, sink, "drive") as rec:
        plant = make_plant(settings)
        cam = episode_camera(plant, rec, "drive", video, rerun_camera)
        try:
            # the PNC, when it is the posture controller, loads its inverse model from the checkpoint
            with controller_faults(out, f"the posture controller {posture!r} or the velocity loop {loop!r}"):
                ep, path = run_drive(
                    settings, controller, None, plant=plant, detail=rec.enabled, on_step=cam, trained=checkpoint
                )
        except BaseException:
            if cam is not None:
                cam.close(finished=False)  # an interrupted video is dropped; a file already there is kept
            raise
        if cam is not None:
            cam.close()
        record_drive(rec, ep, path, settings, "drive", plant)
    metrics = prefixed("drive", drive_metrics(ep, path))
    metrics["drive.loop"], metrics["drive.posture"] = loop, posture
    metrics["timing.drive_wall_s"] = time.perf_counter() - t0
    runs.write_json(out / "metrics.json", metrics)
    runs.save_npz(
        out / "trajectories.npz", {"path": path, **{k: v for k, v in vars(ep).items() if isinstance(v, np.ndarray)}}
    )
    from wmr_sim.io import figures

    figures.drive_figure(
        {posture: ep},
        path,
        out / "figures" / "drive.png",
        title=f"{settings.drive.path} ({posture} + {loop})",
    )
    return metrics
