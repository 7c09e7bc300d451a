"""The testbed from Python: run a velocity episode or a drive with any controller, score it with the rows
`wmr compare` writes, and record it for Rerun. The `wmr` commands are built on the same functions, so a result
from here equals the command's to the last digit (tests/test_install.py checks it; tests/test_doc_examples.py runs
this example).

    import wmr_sim as wmr

    ep, row = wmr.velocity("my_controllers:make_smc")                   # eq. (28) on MuJoCo: episode, row
    ep_d, ref, row_d = wmr.drive("lqr", "kanayama", path="decaying_sine")  # eq. (30): episode, path, row
    wmr.record("runs/mine.rrd", velocity={"smc": ep}, drives={"decaying_sine": (ep_d, ref)})  # wmr view runs/mine.rrd

(``my_controllers:make_smc`` is examples/my_controllers.py, run from that folder.)

Controllers are names of `wmr_sim.registry` (built-in, registered, entry points) or objects with the protocol's
methods (`wmr_sim.controllers.protocols`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from wmr_sim import registry
from wmr_sim.catalogue.build import make_plant as _make_plant
from wmr_sim.controllers.protocols import PostureController, VelocityLoop
from wmr_sim.envs.evaluate import velocity_episode_row
from wmr_sim.io.recording import Recording, RerunSink
from wmr_sim.registry import check_settings
from wmr_sim.settings import Settings, build
from wmr_sim.studies.experiments import pattern_commands, record_drive, run_drive
from wmr_sim.tasks.episodes import DriveEpisode, VelocityEpisode, run_velocity_episode
from wmr_sim.tasks.rows import drive_row

SettingsLike = Settings | Mapping[str, Any] | None
"""Settings as the API takes them: `Settings`, a dict of tables as a settings file holds, or None (the paper's)."""


def _settings(settings: SettingsLike) -> Settings:
    """`settings` as `Settings` (None: the defaults), the controller names in them resolved."""
    if settings is None:
        return Settings()
    if isinstance(settings, Settings):
        return check_settings(settings)  # the names in them resolved: where settings meet the registry
    return check_settings(build(dict(settings)))  # a dict of tables, as a settings file holds


def make_plant(settings: SettingsLike = None) -> Any:
    """The plant a run drives (`wmr_sim.plant.mujoco_plant.Plant`, MuJoCo; ``train.plant = "nominal"``: the nominal
    model)."""
    return _make_plant(_settings(settings))


def make_controller(
    name: str,
    *,
    settings: SettingsLike = None,
    checkpoint: str | Path | None = None,
    kind: str | None = None,
    **context: Any,
) -> Any:
    """A controller by name (`wmr_sim.registry.make`) with the context of `settings` and a training run
    `checkpoint` (the VNC's and the PNC's weights); more context fields (``path``, ``smoothed``, ...) as keywords."""
    ctx = registry.ControllerContext(settings=_settings(settings), trained=checkpoint, **context)
    return registry.make(name, ctx, kind=kind)


def _velocity_loop(loop: str | VelocityLoop, settings: Settings, checkpoint: str | Path | None) -> Any:
    """`loop` itself, or the loop its name makes."""
    return (
        make_controller(loop, settings=settings, checkpoint=checkpoint, kind="velocity")
        if isinstance(loop, str)
        else loop
    )


def velocity(
    loop: str | VelocityLoop,
    pattern: str | Path | np.ndarray = "eq28",
    *,
    settings: SettingsLike = None,
    checkpoint: str | Path | None = None,
    plant: Any = None,
    detail: bool = False,
) -> tuple[VelocityEpisode, dict[str, Any]]:
    """One velocity episode of `loop` (a name or a `VelocityLoop`) on `pattern` ("eq28", "eq27", an (N, 2) command
    array or a .csv/.npy pattern file as ``wmr velocity-test --pattern`` reads it, a time column held onto
    ``plant.dt``): (`wmr_sim.tasks.episodes.VelocityEpisode`, its row as `wmr compare` writes it). A bad pattern is a
    `ConfigError`; raises the plant's `PlantFault` and the loop's exceptions (a table records them as a failed row
    instead)."""
    s = _settings(settings)
    commands = pattern_commands(pattern, dt=s.plant.dt)  # a bad pattern is refused before anything is built
    ctl = _velocity_loop(loop, s, checkpoint)
    plant = plant if plant is not None else make_plant(s)
    ep = run_velocity_episode(plant, ctl, commands, feedback=s.train.feedback, detail=detail)
    return ep, velocity_episode_row(ep, s.constraints)


def drive(
    loop: str | VelocityLoop,
    posture: str | PostureController,
    *,
    path: str | None = None,
    arc_gamma: float | None = None,
    settings: SettingsLike = None,
    checkpoint: str | Path | None = None,
    plant: Any = None,
    detail: bool = False,
) -> tuple[DriveEpisode, np.ndarray, dict[str, Any]]:
    """One autonomous drive of `posture` (a name or a `PostureController`) in front of `loop` along `path` (a
    built-in path or a CSV file; default ``drive.path``) with arc-line radius `arc_gamma` (default
    ``planner.arc_gamma``): (`wmr_sim.tasks.episodes.DriveEpisode`, the reference path, its row as `wmr compare` writes
    it). A drive that fails (time limit, tip-over) returns with ``episode.failure`` set."""
    s = _settings(settings)
    ctl = _velocity_loop(loop, s, checkpoint)
    ep, ref = run_drive(  # the PNC loads its inverse model from `checkpoint`
        s,
        ctl,
        None,
        path_name=path,
        posture=posture,
        arc_gamma=arc_gamma,
        plant=plant,
        detail=detail,
        trained=checkpoint,
    )
    return ep, ref, drive_row(ep, ref, s.constraints)


def record(
    file: str | Path,
    *,
    velocity: Mapping[str, VelocityEpisode] | None = None,
    drives: Mapping[str, tuple[DriveEpisode, np.ndarray]] | None = None,
    settings: SettingsLike = None,
) -> Path:
    """Write episodes into a Rerun recording `file` (.rrd): `velocity` {name: VelocityEpisode}, `drives`
    {name: (DriveEpisode, reference path)}; each becomes a tab (episodes run with ``detail=True`` also show the
    robot's bodies and the loop's ``signals()``). Returns the file."""
    s = _settings(settings)
    file = Path(file)
    if file.suffix != ".rrd":
        raise ValueError(f"record: the file must end in .rrd, got {str(file)!r}")
    file.parent.mkdir(parents=True, exist_ok=True)
    plant = make_plant(s)
    with Recording(file.parent, RerunSink(), name=file.stem, file_name=file.name) as rec:
        for name, ep in (velocity or {}).items():
            rec.velocity_episode(ep, name, dt=s.plant.dt, model=getattr(plant, "model", None))
        for name, (dep, ref) in (drives or {}).items():
            record_drive(rec, dep, np.asarray(ref), s, name, plant)
    return file
