"""The `wmr` commands' own options, checked before any work: the recording's sink, the camera (--video,
--rerun-camera), --start-offset, --pattern, the controller lists of `wmr compare`, and the velocity test's
printed metrics (`Fail` with exit 2, or 1 for a result that is not finite)."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

from wmr_sim.cli.guards import EXIT_BAD_INPUT, EXIT_FAILED, Fail
from wmr_sim.io.camera import check_video_extra
from wmr_sim.io.recording import RerunSink
from wmr_sim.settings import ConfigError, check_start_offset
from wmr_sim.studies.experiments import pattern_commands
from wmr_sim.tasks import commands as cmd


def sink(args) -> RerunSink:
    """Where the run's Rerun recording goes: --no-rerun, --rerun-connect [URL], --rerun-serve [PORT] or the run
    directory's recording.rrd (a port in use is refused now)."""
    if args.no_rerun:
        return RerunSink("off")
    if args.rerun_connect is not None:
        return RerunSink("connect", args.rerun_connect or None)
    if args.rerun_serve is not None:
        try:
            return RerunSink("serve", port=args.rerun_serve)
        except ValueError as exc:
            raise Fail(EXIT_BAD_INPUT, str(exc)) from None
    return RerunSink("file")


def camera_args(args, settings) -> tuple[Path | None, int | None]:
    """--video and --rerun-camera, checked before any work (the video extra, the file, the interval)."""
    video, every = args.video, args.rerun_camera
    if every is not None:
        if every < 1:
            raise Fail(EXIT_BAD_INPUT, f"--rerun-camera K must be an integer >= 1 step, got {every}")
        if args.no_rerun:
            raise Fail(EXIT_BAD_INPUT, "--rerun-camera streams into the recording: drop --no-rerun")
    if settings.train.plant == "nominal" and (video is not None or every is not None):
        raise Fail(EXIT_BAD_INPUT, "a camera (--video, --rerun-camera) needs the MuJoCo plant, not --plant nominal")
    if video is not None:
        video = Path(video)
        if video.suffix.lower() != ".mp4":
            raise Fail(EXIT_BAD_INPUT, f"--video must name an .mp4 file, got {str(video)!r}")
        if not video.parent.is_dir():
            raise Fail(EXIT_BAD_INPUT, f"--video: folder {str(video.parent)!r} does not exist")
        if video.exists() and not args.force:
            raise Fail(EXIT_BAD_INPUT, f"--video {str(video)!r} exists: give --force to replace it, or another name")
        if video.is_dir():
            raise Fail(EXIT_BAD_INPUT, f"--video {str(video)!r} is a directory")

        try:  # a folder that cannot be written is refused now, not after the episode ran
            tempfile.NamedTemporaryFile(dir=video.parent, prefix=".wmr-write-check-").close()
        except OSError as exc:
            raise Fail(EXIT_BAD_INPUT, f"--video: cannot write into {str(video.parent)!r}: {exc.strerror}") from None
        try:
            check_video_extra()
        except ValueError as exc:
            raise Fail(EXIT_BAD_INPUT, str(exc)) from None
    return video, every


def parse_offset(text: str):
    """--start-offset DX,DY,DTHETA: three numbers, checked as ``drive.start_offset`` is (`check_start_offset`)."""
    try:
        vals = [float(p) for p in text.split(",")]
    except ValueError:
        vals = None
    return list(check_start_offset(vals if vals is not None and len(vals) == 3 else text, "--start-offset"))


def pattern_arg(text: str, dt: float):
    """--pattern: a pattern's name, or a CSV / .npy file of (v_d, ω_d) rows (a CSV may have a header v_d,w_d, or
    t,v_d,w_d with times held onto the control period `dt`: `wmr_sim.tasks.commands.load_pattern`)."""
    if text in cmd.PATTERNS:
        return text
    p = Path(text)
    if p.suffix.lower() not in (".csv", ".npy"):
        raise Fail(EXIT_BAD_INPUT, f"--pattern must be one of {list(cmd.PATTERNS)} or a .csv/.npy file, got {text!r}")
    if not p.is_file():
        raise Fail(EXIT_BAD_INPUT, f"--pattern: no such file {text!r}")
    try:
        return pattern_commands(p, dt=dt)
    except ConfigError as exc:
        raise Fail(EXIT_BAD_INPUT, f"--pattern: {exc}") from None


def list_arg(text: str | None, flag: str) -> list[str] | None:
    """A comma-separated list of controller names (`flag`: --controllers, --add, --drive-loops); None when not given."""
    if text is None:
        return None
    names = [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise Fail(EXIT_BAD_INPUT, f"{flag} needs at least one controller name, got {text!r}")
    return names


PRINTED_METRICS = ("rms_v", "rms_w", "rms_v_settled", "rms_w_settled")
"""The velocity test's metrics its summary line prints."""


def finite_metrics(m: dict, out: Path) -> None:
    """A velocity test whose printed metrics are not all finite failed (exit 1): never reported as a result."""
    bad = [f"{k} = {m[f'velocity_test.{k}']}" for k in PRINTED_METRICS if not math.isfinite(m[f"velocity_test.{k}"])]
    if bad:
        raise Fail(EXIT_FAILED, f"the velocity test's metrics are not finite ({', '.join(bad)}); see {out}")
