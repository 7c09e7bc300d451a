"""What a sweep's workers run (`wmr_sim.io.backends`, a task a plain dict): one cell (`run_cell`, the experiment its
task names: `velocity_cell` or `drive_cell`), one training (`pretrain`), one tuning (`tune_classic`); and reading
back what an earlier run wrote (`read_back`). Their code is what a cell's key versions
(`wmr_sim.studies.sweep_plan.CELL_ROOTS`)."""

from __future__ import annotations

import importlib
import json
import time
import traceback
from pathlib import Path
from typing import Any

import threadpoolctl

from wmr_sim import registry
from wmr_sim.catalogue.build import make_plant, tune_velocity_baseline
from wmr_sim.controllers.protocols import DivergenceError
from wmr_sim.io import runs
from wmr_sim.io.progress import log
from wmr_sim.io.recording import RerunSink
from wmr_sim.settings import build
from wmr_sim.studies.compare import QUICK_GRIDS
from wmr_sim.studies.experiments import run_drive, train
from wmr_sim.tasks.episodes import EpisodeFailed
from wmr_sim.tasks.rows import (
    DRIVE_EXPERIMENTS,
    DRIVE_METRICS,
    VELOCITY_EXPERIMENTS,
    VELOCITY_METRICS,
    drive_row,
    velocity_row,
)

METRICS = tuple(dict.fromkeys(VELOCITY_METRICS + DRIVE_METRICS))
"""Every metric column of a row (NaN where it does not apply: cross-track on a velocity test, ...)."""
TRAINING_KEY_FILE = "sweep_training.json"
"""In a sweep's training directory: the key it was trained for (`wmr_sim.studies.sweep_plan.Training.key`: its
settings and code); a training whose key differs is trained again."""


def read_back(path: Path, valid, what: str):
    """The JSON a sweep wrote to `path` earlier, or None — missing, or unreadable (truncated, empty, not JSON, not
    UTF-8, or `valid(data)` false: a file a crash or a hand cut short): then its work is done again, and a line on
    stderr says so."""
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        if valid(data):
            return data
        why = "not what it should hold"
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        why = f"unreadable: {type(exc).__name__}"
    log("sweep", f"{path} is corrupt ({why}): treated as missing, {what}", True)
    return None


def number(x) -> bool:
    """Whether `x` is a number (not a bool)."""
    return isinstance(x, int | float) and not isinstance(x, bool)


def valid_cell(row) -> bool:
    """Whether `row` is a cell's result as `run_cell` writes it (its status and error, numbers for its metrics)."""
    return (
        isinstance(row, dict)
        and row.get("status") in ("ok", "failed")
        and isinstance(row.get("error", ""), str)
        and isinstance(row.get("traceback", ""), str)
        and all(number(row[k]) for k in (*METRICS, "wall_s") if k in row)
    )


# ------------------------------------------------------------------------------- trainings and tunings
def pretrain(settings_dict: dict, out_dir: str, progress: bool = False, key: str = "", fit_pnc: bool = True) -> dict:
    """A design's supervised drive (and, with `fit_pnc`, the PNC's LM fit of eqs. (23)-(25): for the cells that drive
    with the PNC) on the base settings of one seed (a pool task); one that is done with the same settings and code
    (`key`), and has a PNC where one is asked for, is reused."""
    out = Path(out_dir)
    done = out / "metrics.json"
    if done.is_file() and _training_key(out) == key:  # the key is written once the training is whole
        m = read_back(done, lambda m: isinstance(m, dict) and number(m.get("train.cycles_done")), "it trains again")
        has_pnc = (out / "checkpoint" / runs.PNC_FILE).is_file()
        if (
            m is not None
            and m.get("train.cycles_done") == settings_dict["train"]["cycles"]
            and (has_pnc or not fit_pnc)
        ):
            if _loads(out, fit_pnc):
                return {"ok": True, "reused": True}
    if out.exists():  # an interrupted training: start it again cleanly (only a directory of ours)
        runs.clear_own_dir(out)
    try:
        v = settings_dict["vnc"]
        who = v.get("design", "dhp").upper() + (
            "+options" if v.get("preview") or v.get("memory") or v.get("effort") else ""
        )
        label = f"wmr sweep:   {who} seed {settings_dict['train']['seed']}" if progress else False
        m = train(build(settings_dict), out, progress=label, sink=RerunSink("off"), fit_pnc=fit_pnc)
    except Exception as exc:  # a diverged training fails the cells that need it, not the sweep
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
    runs.write_json(out / TRAINING_KEY_FILE, {"key": key})
    return {"ok": True, "reused": False, "wall_s": m.get("timing.train_wall_s")}


def _loads(out: Path, fit_pnc: bool) -> bool:
    """Whether a finished training's checkpoints (the VNC's, and the PNC's when one is needed) load whole; one cut
    short is said on stderr, and the training runs again."""
    for name in (runs.CHECKPOINT_FILE, *([runs.PNC_FILE] if fit_pnc else [])):
        try:
            runs.load_checkpoint(out, name=name)
        except runs.CheckpointError as exc:
            log("sweep", f"{exc}: the training runs again", True)
            return False
    return True


def _training_key(out: Path) -> str | None:
    try:
        return json.loads((out / TRAINING_KEY_FILE).read_text()).get("key")
    except (OSError, ValueError, AttributeError):
        return None


def tune_classic(settings_dict: dict, kind: str, tuning: str = "grid") -> dict:
    """PI or computed-torque gains tuned on eq. (27) of the base plant (a pool task)."""
    gains, tried = tune_velocity_baseline(build(settings_dict), kind, **(QUICK_GRIDS if tuning == "quick" else {}))
    return {"kp": gains.kp, "ki": gains.ki, "score": min(s for _, s in tried)}


# ---------------------------------------------------------------------------------------------- cells
class PretrainFailed(RuntimeError):
    """The training a cell copies its weights from diverged, or the tuning of its loop failed (recorded in the cell;
    not a controller's bug)."""


def run_cell(task: dict) -> dict:
    """One cell: build the plant and controller from the settings, run the experiment (the task's ``runner``,
    ``"module:function"``), return the metrics.

    Never raises for a failing episode: the row says ``status = "failed"`` and why.
    """
    t0 = time.perf_counter()
    row: dict[str, Any] = {k: float("nan") for k in METRICS}
    row.update(status="ok", error="")
    try:
        if task.get("pretrain_error"):
            raise PretrainFailed(task["pretrain_error"])
        module, _, name = task["runner"].partition(":")
        runner = getattr(importlib.import_module(module), name)
        with threadpoolctl.threadpool_limits(1):
            row.update(runner(task))
    except KeyboardInterrupt:  # Ctrl-C, SIGTERM: the sweep stops
        raise
    except BaseException as exc:  # an unstable plant, a divergence, a bad checkpoint, a controller's exception (its
        # sys.exit too, in a loop or at import: one cell's failure, not the sweep's end): recorded
        if isinstance(exc, SystemExit):
            row.update(status="failed", error=f"SystemExit({exc.code!r}): the controller called sys.exit")
        else:
            row.update(status="failed", error=f"{type(exc).__name__}: {exc}")
        if not isinstance(exc, EpisodeFailed | DivergenceError | PretrainFailed | runs.CheckpointError):
            row["traceback"] = traceback.format_exc()  # a controller's (or the testbed's) own: said at the end
    row["wall_s"] = time.perf_counter() - t0
    return row


def died_row(died: Exception) -> dict:
    """The row of a cell whose worker process died while running it (`wmr_sim.io.pool.WorkerDied`): failed, and
    counted with the cells whose controller raised (the sweep says so at the end)."""
    row: dict[str, Any] = {k: float("nan") for k in METRICS}
    msg = f"WorkerDied: {died} while running this cell (os._exit or a signal in the controller, or out of memory)"
    row.update(status="failed", error=msg, traceback=msg + "\n", wall_s=float("nan"))
    return row


def _loop_and_plant(task: dict):
    """The cell's settings, velocity loop and plant. Every loop through the registry: the VNC and the designs load the
    seed's training (learning on, the designs without their training's excitation), PI the tuned gains, yours its
    factory with the cell's settings (its perturbed [model]) and its [controllers.<name>] options."""
    settings = build(task["settings"])
    ctrl, options = task["controller"], task.get("options", {})
    ctx = registry.ControllerContext(settings=settings, trained=task["trained"], gains=task["gains"])
    loop = registry.make(ctrl, ctx.with_(options=options.get(ctrl, {})), kind="velocity")
    return settings, loop, make_plant(settings)


def velocity_cell(task: dict) -> dict:
    """A velocity experiment (eq. (28), ...) of one cell: its row (`wmr_sim.tasks.rows.velocity_row`)."""
    settings, loop, plant = _loop_and_plant(task)
    row = velocity_row(
        plant,
        loop,
        VELOCITY_EXPERIMENTS[task["experiment"]](),
        settings.train.feedback,
        settings.constraints,
        settings.limits.episode_s,
    )
    if "failure" in row:
        return {**{k: v for k, v in row.items() if k != "failure"}, "status": "failed", "error": row["failure"]}
    return row


def drive_cell(task: dict) -> dict:
    """A path experiment (eqs. (29), (30), ...) of one cell, the task's posture controller in front of its loop."""
    settings, loop, plant = _loop_and_plant(task)
    path_name, gamma = DRIVE_EXPERIMENTS[task["experiment"]]
    posture, options = task["posture"], task.get("options", {})
    if options.get(posture):
        settings = build({**task["settings"], "controllers": {posture: options[posture]}})
    ep, ref = run_drive(
        settings,
        loop,
        None,
        path_name=path_name,
        posture=posture,
        arc_gamma=gamma,
        plant=plant,
        trained=task["trained"],
    )
    m = drive_row(ep, ref, settings.constraints)
    row = {k: m[k] for k in METRICS if k in m}
    if ep.failure:
        row.update(status="failed", error=ep.failure)
    return row
