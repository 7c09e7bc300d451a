"""The `wmr` command (also `python -m wmr_sim`).

    wmr train            supervised drive (eq. 27) → a run directory with the trained VNC and PNC
    wmr velocity-test    eq. (28) with any velocity loop (--loop; default the trained VNC, learning on or --frozen)
    wmr drive            autonomous drive: planner → posture controller (--posture) → loop (--loop) → plant
    wmr reproduce        every experiment of the paper's section 4 → metrics, figures, report.md
    wmr compare          every velocity loop and posture controller on the same tests → table, figures
    wmr sweep            a mismatch study: every cell of a sweep file → results.parquet, figures, report.md
    wmr bench            the per-control-step cost of the loops (plant, VNC acting/learning, drive)
    wmr report           results pages (docs/results) and the README's table, generated from run directories

Settings: defaults reproduce the paper; `--config FILE.toml` overrides them ([train], [plant], [vnc]);
command-line options override the file. Bad input exits with status 2 and a message naming the field.
"""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path

from wmr_sim.cli.args import build_parser

EXIT_BAD_INPUT = 2
EXIT_FAILED = 1


def _from_checkpoint(args):
    """The training run named by --checkpoint and the settings it ran with (overridden by the options)."""
    from wmr_sim.settings import ConfigError

    ckpt = Path(args.checkpoint)
    if not ckpt.is_dir():
        raise ConfigError(f"--checkpoint {str(ckpt)!r} is not a run directory")
    _refuse_partial(ckpt, getattr(args, "partial", False))
    return ckpt, _settings(args, base_file=ckpt / "config.toml")


def _refuse_partial(ckpt: Path, partial: bool) -> None:
    """A training that stopped before its last cycle (interrupted, diverged, a full disk) is refused as
    --checkpoint unless `partial` (--partial) asks for it; then it is used, and said so."""
    from wmr_sim.settings import build, load_toml
    from wmr_sim.studies.experiments import training_progress

    cycles = None  # without its settings, its metrics alone say whether it stopped early
    if (ckpt / "config.toml").is_file():
        cycles = build({k: v for k, v in load_toml(ckpt / "config.toml").items() if k == "train"}).train.cycles
    done, finished = training_progress(ckpt, cycles)
    if finished or done is None:
        return
    what = f"its training stopped after cycle {done}" + (f" of {cycles}" if cycles is not None else "")
    if not partial:
        raise _Fail(
            EXIT_BAD_INPUT,
            f"--checkpoint {str(ckpt)!r}: {what}; finish it with `wmr train --resume {ckpt}`, or give --partial to "
            "use it as it is",
        )
    print(f"wmr: --partial: using {ckpt} although {what}", file=sys.stderr)


def _new_out(args, command: str) -> Path:
    """--out, or runs/<command>-<UTC time>; refused if it exists and is not empty. Remembered in `args`, so a
    run that fails before it has a result leaves nothing behind (`_discard_unfinished`)."""
    from wmr_sim.io import runs

    out = Path(args.out) if args.out else runs.default_out(command)
    runs.check_out_dir(out)
    args.new_outs = [*getattr(args, "new_outs", []), out]
    return out


NO_RESULT = {"config.toml", "recording.rrd", ".recording.rrd.tmp", ".wmr-run"}
"""What a run directory holds before it has any result: its marker, its settings and the start of its recording
(and folders with nothing in them, `_holds_no_result`)."""


def _holds_no_result(out: Path) -> bool:
    """Whether the directory `out` holds nothing but `NO_RESULT` (a recording's temporary file among them) and
    empty folders (a checkpoint/ that a full disk left empty)."""
    for p in out.iterdir():
        if p.is_dir() and not p.is_symlink():
            if any(p.iterdir()):
                return False
        elif p.name not in NO_RESULT and not (p.name.startswith(".recording.rrd.") and p.name.endswith(".tmp")):
            return False
    return True


def _discard_unfinished(args) -> list[Path]:
    """Remove the output directories this command created that hold no result yet (no metrics, no checkpoint,
    no finished seed), so the same command can run again once the cause of the failure is fixed; returns them."""
    import shutil

    from wmr_sim.io import runs

    gone = []
    for out in getattr(args, "new_outs", []):
        # only a directory this process claimed: a run that lost the claim to another leaves the winner's alone
        if runs.claimed_by_this_process(out) and out.is_dir() and _holds_no_result(out):
            shutil.rmtree(out, ignore_errors=True)
            gone.append(out)
    return gone


def _refuse_with_resume(args, options: tuple[str, ...]) -> None:
    """--resume continues with the run's own settings: any of `options` given beside it is refused, named."""
    given = [f"--{k.replace('_', '-')}" for k in options if getattr(args, k, None) is not None]
    if given:
        raise _Fail(EXIT_BAD_INPUT, f"--resume continues with the run's own settings; drop {', '.join(given)}")


def _interrupted(args, out: Path, kept: str, resume: str) -> _Fail:
    """The exit of a resumable command stopped by Ctrl-C or SIGTERM: how to finish it, or — stopped before anything
    was finished, its directory removed — that the same command can simply run again."""
    if out in _discard_unfinished(args) or not out.exists():
        return _Fail(130, _nothing_finished(f"{out} is removed"))
    return _Fail(130, f"interrupted; {kept}: {resume}")


def _nothing_finished(what: str) -> str:
    """The words of an interrupt that left nothing to finish (`what`: what became of the run directory)."""
    return f"interrupted before anything finished: {what}, so the same command can run again"


def _sink(args):
    from wmr_sim.io.recording import RerunSink

    if args.no_rerun:
        return RerunSink("off")
    if args.rerun_connect is not None:
        return RerunSink("connect", args.rerun_connect or None)
    if args.rerun_serve is not None:
        try:
            return RerunSink("serve", port=args.rerun_serve)
        except ValueError as exc:
            raise _Fail(EXIT_BAD_INPUT, str(exc)) from None
    return RerunSink("file")


def _camera_args(args, settings) -> tuple[Path | None, int | None]:
    """--video and --rerun-camera, checked before any work (the video extra, the file, the interval)."""
    video, every = args.video, args.rerun_camera
    if every is not None:
        if every < 1:
            raise _Fail(EXIT_BAD_INPUT, f"--rerun-camera K must be an integer >= 1 step, got {every}")
        if args.no_rerun:
            raise _Fail(EXIT_BAD_INPUT, "--rerun-camera streams into the recording: drop --no-rerun")
    if settings.train.plant == "nominal" and (video is not None or every is not None):
        raise _Fail(EXIT_BAD_INPUT, "a camera (--video, --rerun-camera) needs the MuJoCo plant, not --plant nominal")
    if video is not None:
        from wmr_sim.io.camera import check_video_extra

        video = Path(video)
        if video.suffix.lower() != ".mp4":
            raise _Fail(EXIT_BAD_INPUT, f"--video must name an .mp4 file, got {str(video)!r}")
        if not video.parent.is_dir():
            raise _Fail(EXIT_BAD_INPUT, f"--video: folder {str(video.parent)!r} does not exist")
        if video.exists() and not args.force:
            raise _Fail(EXIT_BAD_INPUT, f"--video {str(video)!r} exists: give --force to replace it, or another name")
        if video.is_dir():
            raise _Fail(EXIT_BAD_INPUT, f"--video {str(video)!r} is a directory")
        import tempfile

        try:  # a folder that cannot be written is refused now, not after the episode ran
            tempfile.NamedTemporaryFile(dir=video.parent, prefix=".wmr-write-check-").close()
        except OSError as exc:
            raise _Fail(EXIT_BAD_INPUT, f"--video: cannot write into {str(video.parent)!r}: {exc.strerror}") from None
        try:
            check_video_extra()
        except ValueError as exc:
            raise _Fail(EXIT_BAD_INPUT, str(exc)) from None
    return video, every


def _parse_offset(text: str):
    """--start-offset DX,DY,DTHETA: three numbers, checked as ``drive.start_offset`` is (`check_start_offset`)."""
    from wmr_sim.settings import check_start_offset

    try:
        vals = [float(p) for p in text.split(",")]
    except ValueError:
        vals = None
    return list(check_start_offset(vals if vals is not None and len(vals) == 3 else text, "--start-offset"))


def _settings(args, *, base_file: Path | None = None):
    from wmr_sim.settings import build, load_toml

    overrides: dict[str, dict] = {}
    if base_file is not None and base_file.is_file():
        from wmr_sim.settings import SECTIONS

        for k, v in load_toml(base_file).items():
            if k in SECTIONS:  # the settings; a run's own tables (its checkpoint, pattern, ...) are not
                overrides[k] = dict(v)
    if args.config:
        for k, v in load_toml(args.config).items():
            overrides.setdefault(k, {}).update(v)
    cli_train = {
        "seed": args.seed,
        "plant": args.plant,
        "feedback": args.feedback,
        "cycles": getattr(args, "cycles", None),
        "checkpoint_every": getattr(args, "checkpoint_every", None),
        "retries": getattr(args, "retries", None),
    }
    cli_vnc = {"model_b": args.model_b}
    cli_drive = {"path": getattr(args, "path", None), "posture": getattr(args, "posture", None)}
    if getattr(args, "start_offset", None) is not None:
        cli_drive["start_offset"] = _parse_offset(args.start_offset)
    cli_planner = {"arc_gamma": getattr(args, "arc_line", None)}
    if getattr(args, "frozen", False):
        cli_vnc["learning"] = False
    cli_compare = {
        k: getattr(args, k, None)
        for k in (
            "sac_steps",
            "sac_seeds",
            "sac_setup",
            "workers",
            "sac_path_steps",
            "ppo_path_steps",
            "ppo_steps",
            "ppo_seeds",
            "ppo_setup",
        )
    }
    if getattr(args, "dhp_variants", None) is not None:  # "preview,memory" → a list; "" → none
        cli_compare["dhp_variants"] = [v for v in args.dhp_variants.split(",") if v]
    sections = (
        ("train", cli_train),
        ("vnc", cli_vnc),
        ("drive", cli_drive),
        ("planner", cli_planner),
        ("compare", cli_compare),
    )
    for section, vals in sections:
        for k, v in vals.items():
            if v is not None:
                overrides.setdefault(section, {})[k] = v
    if getattr(args, "command", None) in ("velocity-test", "drive") and not getattr(args, "frozen", False):
        overrides.setdefault("vnc", {})["learning"] = True
    return build(overrides)


def _reproduce_seeds(args) -> int:
    """`wmr reproduce --seeds LIST [--workers N]` or `--resume RUN_DIR` (`wmr_sim.studies.seeds`)."""
    from wmr_sim.studies import seeds

    if args.seed is not None:
        raise _Fail(EXIT_BAD_INPUT, "give --seed or --seeds, not both")
    if args.rerun_connect is not None or args.rerun_serve is not None:
        raise _Fail(EXIT_BAD_INPUT, "--seeds writes one recording per seed: use the default file or --no-rerun")
    if args.workers is not None and not 1 <= args.workers <= 64:
        raise _Fail(EXIT_BAD_INPUT, f"--workers must be an integer in [1, 64], got {args.workers}")
    if args.resume is not None:
        _refuse_with_resume(args, ("config", "seeds", "out", "plant", "model_b", "feedback", "cycles"))
        out = Path(args.resume)
        settings, seed_list, workers = seeds.resume_settings(out)
    else:
        seed_list = seeds.parse_seeds(args.seeds)
        settings = _settings(args)
        out = _new_out(args, "reproduce")
        workers = 2
    workers = args.workers or workers
    sink_mode = "off" if args.no_rerun else "file"
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        seeds.reproduce_seeds(
            settings,
            out,
            seed_list,
            workers=workers,
            progress=not args.quiet,
            sink_mode=sink_mode,
            resume=args.resume is not None,
        )
    except KeyboardInterrupt:
        raise _interrupted(args, out, "finished seeds are kept", f"wmr reproduce --resume {out}") from None
    print((out / "report.md").read_text())
    return 0


class _Fail(Exception):
    """A command's clean failure: exit `code` with `msg` on stderr (no traceback)."""

    def __init__(self, code: int, msg: str) -> None:
        super().__init__(msg)
        self.code = code


def _cmd_bench(args) -> int:
    if args.steps < 10 or args.repeats < 1:
        raise _Fail(EXIT_BAD_INPUT, f"--steps must be >= 10 and --repeats >= 1, got {args.steps}, {args.repeats}")
    import json

    from wmr_sim.io import runs
    from wmr_sim.studies.bench import report_md, run

    out = runs.prepare_out_dir(_new_out(args, "bench")) if args.out else None
    m = run(steps=args.steps, repeats=args.repeats)
    print(json.dumps(m, indent=1))
    if out is not None:  # a run directory `wmr report` can turn into a page
        runs.write_json(out / "metrics.json", m)
        runs.write_text(out / "report.md", report_md(m))
    return 0


def _cmd_lq_check(args) -> int:
    from wmr_sim.io import runs
    from wmr_sim.studies import lq

    designs = args.designs.split(",") if args.designs else list(lq.LQ_RATES)
    unknown = [d for d in designs if d not in lq.LQ_RATES]
    if unknown:
        raise _Fail(EXIT_BAD_INPUT, f"--designs: unknown {unknown}; choose from {list(lq.LQ_RATES)}")
    kw = {k: v for k, v in (("episodes", args.episodes), ("seed", args.seed)) if v is not None}
    try:
        settings = lq.LQSettings(**kw)
    except ValueError as exc:
        raise _Fail(EXIT_BAD_INPUT, f"--episodes/--seed: {exc}") from None
    out = runs.prepare_out_dir(_new_out(args, "lq-check"))
    m = lq.run(designs, settings, progress=not args.quiet)
    runs.write_json(out / "metrics.json", m)
    runs.write_text(out / "report.md", lq.report_md(m))
    if not args.quiet:
        print((out / "report.md").read_text())
    return 0


def _cmd_sweep(args) -> int:
    from wmr_sim.io import runs
    from wmr_sim.studies import sweep, sweep_spec

    sweep.check_workers(args.workers)  # before a directory is made
    if args.resume:
        if args.out:
            raise _Fail(EXIT_BAD_INPUT, "--resume continues in its own directory; drop --out")
        out = sweep.check_resume_dir(args.resume)
        spec = sweep_spec.load_sweep(out / sweep_spec.SWEEP_FILE)
    else:
        spec = sweep_spec.load_sweep(args.config)
        out = Path(args.out) if args.out else runs.default_out(f"sweep-{spec.name}")
        runs.check_out_dir(out)
        args.new_outs = [out]  # removed if the sweep fails before its first file
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        m = sweep.run_sweep(
            spec,
            out,
            workers=args.workers,
            backend=args.backend,
            ray_address=args.ray_address,
            resume=bool(args.resume),
            progress=not args.quiet,
        )
    except KeyboardInterrupt:
        raise _interrupted(args, out, "finished cells are kept", f"wmr sweep --resume {out}") from None
    print(
        f"sweep {spec.name}: {m['sweep.cells']} cells ({m['sweep.failed_cells']} failed) in "
        f"{m['timing.sweep_wall_s']:.0f} s → {out}/report.md"
    )
    if m.get("sweep.error_cells"):
        shown = "".join(f"\n  {e[:300]}" for e in m.get("sweep.errors", []))
        raise _Fail(
            EXIT_FAILED,
            f"{m['sweep.error_cells']} cell(s) failed with an exception of their controller or killed its worker "
            f"(tracebacks in {out}/errors.log); the other cells are in {out}/results.parquet:{shown}",
        )
    return 0


TRAIN_OPTIONS = ("config", "seed", "out", "plant", "model_b", "feedback", "cycles", "checkpoint_every", "retries")
"""The `wmr train` options that --resume refuses (the run continues with its own settings)."""


def _cmd_train(args) -> int:
    from wmr_sim.io import runs
    from wmr_sim.studies.experiments import train

    signal.signal(signal.SIGTERM, signal.default_int_handler)  # SIGTERM stops like Ctrl-C: checkpoint first
    if not args.resume:
        settings = _settings(args)
        out = _new_out(args, "train")
        return _trained_line(train(settings, out, progress=not args.quiet, sink=_sink(args)), out)
    out = Path(args.resume)
    _refuse_with_resume(args, TRAIN_OPTIONS)
    if not (out / "config.toml").is_file():
        raise _Fail(EXIT_BAD_INPUT, f"--resume {str(out)!r} is not a `wmr train` run directory")
    runs.lock_run(out)  # a second resume of this run (or the run still training) is refused at once
    from wmr_sim.settings import build, load_toml
    from wmr_sim.studies.experiments import training_progress

    settings = build(load_toml(out / "config.toml"))
    done, finished = training_progress(out, settings.train.cycles)
    if finished:  # nothing to continue: the run, its timings and its recording are left as they are
        args.left_as_is = True
        print(f"wmr train: {out} finished all {done} cycles already; it is left as it is", file=sys.stderr)
        return 0
    if done is None:  # stopped (kill -9) before its first checkpoint: it starts over, same settings
        if not runs.is_ours(out):
            raise _Fail(
                EXIT_BAD_INPUT,
                f"--resume {str(out)!r} holds no checkpoint, and it is not a directory wmr made (no {runs.MARKER}): "
                "nothing in it is touched; train into a new --out instead",
            )
        print(f"wmr train: {out} holds no checkpoint yet: training starts over with its settings", file=sys.stderr)
        runs.remove_run_files(out)
        metrics = train(settings, out, progress=not args.quiet, sink=_sink(args), restart=True)
        return _trained_line(metrics, out)
    metrics = train(settings, out, progress=not args.quiet, sink=_sink(args), resume=True)
    return _trained_line(metrics, out)


def _trained_line(metrics: dict, out: Path) -> int:
    """The line `wmr train` ends with."""
    n = metrics["train.cycles_done"]
    print(
        f"trained {n} cycles in {metrics['timing.train_wall_s']:.1f} s; last cycle RMS "
        f"v {metrics['train.rms_v_by_cycle'][-1]:.4f} m/s, w {metrics['train.rms_w_by_cycle'][-1]:.4f} rad/s "
        f"(floor {metrics['train.floor_rms_v']:.4f}, {metrics['train.floor_rms_w']:.4f}) → {out}"
    )
    return 0


def _loop_and_checkpoint(args, default_posture_needs: bool = False):
    """--loop (default dhp) and --checkpoint: the settings from the checkpoint's run when one is given (else the
    defaults, --config and the options); a loop or posture that copies a training's weights needs one."""
    from wmr_sim import registry

    loop = args.loop or "dhp"
    if getattr(args, "frozen", False) and loop not in ("dhp", "dhp_frozen"):
        raise _Fail(EXIT_BAD_INPUT, f"--frozen freezes the VNC's weights; --loop {loop} is not the VNC")
    try:
        registry.entry(loop, "velocity")
    except Exception as exc:
        raise _Fail(EXIT_BAD_INPUT, f"--loop: {exc}") from None
    if getattr(args, "posture", None):
        try:
            registry.entry(args.posture, "posture")
        except Exception as exc:
            raise _Fail(EXIT_BAD_INPUT, f"--posture: {exc}") from None
    if args.checkpoint:
        ckpt, settings = _from_checkpoint(args)
    else:
        ckpt, settings = None, _settings(args)
    needs = [n for n in (loop, settings.drive.posture if default_posture_needs else None) if n]
    missing = [n for n in needs if registry.needs_checkpoint(n)]
    if missing and ckpt is None:
        raise _Fail(
            EXIT_BAD_INPUT,
            f"{' and '.join(missing)} copies a trained run's weights: give --checkpoint RUN_DIR (a `wmr train` run)",
        )
    return loop, ckpt, settings


def _pattern_arg(text: str, dt: float):
    """--pattern: a pattern's name, or a CSV / .npy file of (v_d, ω_d) rows (a CSV may have a header v_d,w_d, or
    t,v_d,w_d with times held onto the control period `dt`: `wmr_sim.tasks.commands.load_pattern`)."""
    from wmr_sim.settings import ConfigError
    from wmr_sim.studies.experiments import pattern_commands
    from wmr_sim.tasks import commands as cmd

    if text in cmd.PATTERNS:
        return text
    p = Path(text)
    if p.suffix.lower() not in (".csv", ".npy"):
        raise _Fail(EXIT_BAD_INPUT, f"--pattern must be one of {list(cmd.PATTERNS)} or a .csv/.npy file, got {text!r}")
    if not p.is_file():
        raise _Fail(EXIT_BAD_INPUT, f"--pattern: no such file {text!r}")
    try:
        return pattern_commands(p, dt=dt)
    except ConfigError as exc:
        raise _Fail(EXIT_BAD_INPUT, f"--pattern: {exc}") from None


PRINTED_METRICS = ("rms_v", "rms_w", "rms_v_settled", "rms_w_settled")
"""The velocity test's metrics its summary line prints."""


def _finite_metrics(m: dict, out: Path) -> None:
    """A velocity test whose printed metrics are not all finite failed (exit 1): never reported as a result."""
    import math

    bad = [f"{k} = {m[f'velocity_test.{k}']}" for k in PRINTED_METRICS if not math.isfinite(m[f"velocity_test.{k}"])]
    if bad:
        raise _Fail(EXIT_FAILED, f"the velocity test's metrics are not finite ({', '.join(bad)}); see {out}")


def _cmd_velocity_test(args) -> int:
    loop, ckpt, settings = _loop_and_checkpoint(args)
    pattern = _pattern_arg(args.pattern, settings.plant.dt)
    out = _new_out(args, "velocity-test")
    from wmr_sim.studies.experiments import velocity_test

    video, every = _camera_args(args, settings)
    m = velocity_test(
        settings, ckpt, out, pattern=pattern, loop=loop, sink=_sink(args), video=video, rerun_camera=every
    )
    _finite_metrics(m, out)
    mode = "learning on" if m["velocity_test.learning"] else "frozen"
    print(
        f"velocity test {args.pattern} ({m['velocity_test.loop']}, {mode}): RMS v {m['velocity_test.rms_v']:.4f} m/s, "
        f"w {m['velocity_test.rms_w']:.4f} rad/s; settled v {m['velocity_test.rms_v_settled']:.4f}, "
        f"w {m['velocity_test.rms_w_settled']:.4f} → {out}"
    )
    return 0


def _cmd_drive(args) -> int:
    loop, ckpt, settings = _loop_and_checkpoint(args, default_posture_needs=True)
    from wmr_sim.tasks import paths

    try:
        paths.get(settings.drive.path)
    except (ValueError, FileNotFoundError) as exc:
        raise _Fail(EXIT_BAD_INPUT, f"--path: {exc}") from None
    out = _new_out(args, "drive")
    from wmr_sim.studies.experiments import drive

    video, every = _camera_args(args, settings)
    m = drive(settings, ckpt, out, loop=loop, sink=_sink(args), video=video, rerun_camera=every)
    if not m["drive.reached_end"]:
        raise _Fail(
            EXIT_FAILED,
            f"the drive failed: {m.get('drive.failure', 'did not reach the end')} "
            f"(metrics and trajectories are in {out})",
        )
    extra = f", overshoot {m['drive.overshoot_m']:.3f} m" if "drive.overshoot_m" in m else ""
    print(
        f"drive {settings.drive.path} ({settings.drive.posture} + {loop}): reached the end in "
        f"{m['drive.completion_s']:.1f} s; RMS cross-track {m['drive.rms_cross_track_m']:.4f} m, "
        f"max {m['drive.max_cross_track_m']:.4f} m{extra} → {out}"
    )
    return 0


def _cmd_reproduce(args) -> int:
    if args.seeds is not None or args.resume is not None:
        return _reproduce_seeds(args)
    if args.workers is not None:
        raise _Fail(EXIT_BAD_INPUT, "--workers runs seeds in parallel: it needs --seeds")
    settings = _settings(args)
    out = _new_out(args, "reproduce")
    from wmr_sim.studies.reproduce import reproduce

    reproduce(settings, out, progress=not args.quiet, sink=_sink(args))
    print((out / "report.md").read_text())
    return 0


def _designs_meta(meta, cfg: Path) -> tuple[list[str], list[int], str]:
    """The ``[designs]`` table of a designs comparison's config.toml (`cfg`) as (designs, seeds, rates), or a
    `_Fail` naming the file and the field: list, non-empty known design names, each once; seeds, non-empty
    integers >= 0, each once; rates, "tuned" or "settings"."""
    from wmr_sim.controllers.adp import DESIGN_NAMES

    where = f"--resume: {str(cfg)!r} [designs]"
    if not isinstance(meta, dict):
        raise _Fail(EXIT_BAD_INPUT, f"{where} must be a table, got {type(meta).__name__}")
    names, seed_list, rates = meta.get("list"), meta.get("seeds"), meta.get("rates", "tuned")
    if not isinstance(names, list) or not names or not all(isinstance(d, str) for d in names):
        raise _Fail(EXIT_BAD_INPUT, f"{where} list must be a non-empty list of design names, got {names!r}")
    bad = [d for d in names if d not in DESIGN_NAMES]
    if bad:
        raise _Fail(EXIT_BAD_INPUT, f"{where} list: unknown design(s) {bad}; choose from {', '.join(DESIGN_NAMES)}")
    if len(set(names)) != len(names):
        raise _Fail(EXIT_BAD_INPUT, f"{where} list: a design is given twice in {names!r}")
    ok = isinstance(seed_list, list) and seed_list
    if not ok or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seed_list):
        raise _Fail(EXIT_BAD_INPUT, f"{where} seeds must be a non-empty list of integers >= 0, got {seed_list!r}")
    if len(set(seed_list)) != len(seed_list):
        raise _Fail(EXIT_BAD_INPUT, f"{where} seeds: a seed is given twice in {seed_list!r}")
    if rates not in ("tuned", "settings"):
        raise _Fail(EXIT_BAD_INPUT, f"{where} rates must be 'tuned' or 'settings', got {rates!r}")
    return list(names), list(seed_list), rates


def _compare_designs(args) -> int:
    """`wmr compare --designs [LIST] [--seeds LIST] [--workers N]` or `--resume RUN_DIR` (`wmr_sim.studies.designs`)."""
    from wmr_sim.controllers.vnc import DESIGNS
    from wmr_sim.studies import designs, seeds

    if args.checkpoint or args.quick:
        raise _Fail(EXIT_BAD_INPUT, "--designs trains every design itself: drop --checkpoint / --quick")
    if args.workers is not None and not 1 <= args.workers <= 64:
        raise _Fail(EXIT_BAD_INPUT, f"--workers must be an integer in [1, 64], got {args.workers}")
    if args.resume is not None:
        _refuse_with_resume(
            args, ("config", "designs", "seeds", "out", "plant", "model_b", "feedback", "cycles", "design_rates")
        )
        out = Path(args.resume)
        cfg = out / "config.toml"
        if not cfg.is_file():
            raise _Fail(EXIT_BAD_INPUT, f"--resume {str(out)!r} holds no config.toml of a designs comparison")
        from wmr_sim.settings import build, load_toml

        raw = load_toml(cfg)
        meta = raw.pop("designs", None)
        if meta is None:
            raise _Fail(EXIT_BAD_INPUT, f"--resume {str(out)!r} is not a designs comparison (no [designs] table)")
        names, seed_list, rates = _designs_meta(meta, cfg)
        settings = build(raw)
    else:
        from wmr_sim.controllers.adp import DESIGN_NAMES

        names = list(DESIGNS) if args.designs in (None, "all") else [d.strip() for d in args.designs.split(",")]
        from wmr_sim.settings import repeated

        repeated(names, "--designs")  # one design twice would count its seeds twice and train into one directory
        known = DESIGN_NAMES
        bad = [d for d in names if d not in known]
        if bad or not names:
            raise _Fail(EXIT_BAD_INPUT, f"--designs: unknown design(s) {bad}; choose from {', '.join(known)}")
        seed_list = seeds.parse_seeds(args.seeds or "0-9")
        settings = _settings(args)
        out = _new_out(args, "designs")
        rates = args.design_rates or "tuned"
    try:  # SIGTERM stops it as Ctrl-C does (`main`)
        designs.compare_designs(
            settings,
            out,
            names,
            seed_list,
            workers=args.workers or 2,
            progress=not args.quiet,
            resume=args.resume is not None,
            rates=rates,
        )
    except KeyboardInterrupt:
        raise _interrupted(args, out, "finished design × seed jobs are kept", f"wmr compare --resume {out}") from None
    print((out / "report.md").read_text())
    return 0


def _list_arg(text: str | None, flag: str) -> list[str] | None:
    if text is None:
        return None
    names = [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise _Fail(EXIT_BAD_INPUT, f"{flag} needs at least one controller name, got {text!r}")
    return names


def _cmd_compare(args) -> int:
    if args.merge:
        keys = ("controllers", "add", "drive_loops", "checkpoint", "designs", "resume")
        given = [f"--{k.replace('_', '-')}" for k in keys if getattr(args, k)]
        if given:
            raise _Fail(EXIT_BAD_INPUT, f"--merge joins finished comparisons; drop {', '.join(given)}")
        from wmr_sim.studies import compare as cmp

        out = _new_out(args, "compare-merged")
        cmp.merge(args.merge, out)
        print((out / "report.md").read_text())
        return 0
    if args.designs is not None or args.resume is not None:
        if args.controllers or args.add or args.drive_loops:
            raise _Fail(
                EXIT_BAD_INPUT, "--controllers / --add / --drive-loops select a comparison's controllers; not --designs"
            )
        return _compare_designs(args)
    if args.seeds is not None:
        raise _Fail(EXIT_BAD_INPUT, "--seeds goes with --designs")
    if args.controllers is not None and args.add is not None:
        raise _Fail(EXIT_BAD_INPUT, "give --controllers (only these) or --add (the defaults plus these), not both")
    controllers, add = _list_arg(args.controllers, "--controllers"), _list_arg(args.add, "--add") or []
    drive_loops = _list_arg(args.drive_loops, "--drive-loops")
    if args.checkpoint:
        ckpt, settings = _from_checkpoint(args)
    else:
        ckpt, settings = None, _settings(args)
    from wmr_sim.studies.compare import compare, select

    c = settings.compare
    # refuse bad names before any work
    select(settings, controllers, add, sac=c.sac_steps > 0, ppo=c.ppo_steps > 0, drive_loops=drive_loops)
    out = _new_out(args, "compare")
    try:
        m = compare(
            settings,
            out,
            checkpoint=ckpt,
            quick=args.quick,
            progress=not args.quiet,
            sink=_sink(args),
            controllers=controllers,
            add=add,
            drive_loops=drive_loops,
        )
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM: compare wrote the rows that finished
        if not (out / "table.csv").is_file():
            raise
        raise _Fail(
            130, f"interrupted; the rows that finished are kept in {out}/table.csv (and report.md, metrics.json)"
        ) from None
    print((out / "report.md").read_text())
    if m.get("comparison.controller_errors"):
        from wmr_sim.studies.compare import failure_summary

        raise _Fail(
            EXIT_FAILED,
            f"{m['comparison.controller_errors']} row(s) failed with an exception of their controller or the death "
            f"of its process ({failure_summary(m.get('comparison.controller_failures', []))}); the other rows are in "
            f"{out}/report.md, the tracebacks in {out}/errors.log",
        )
    return 0


def _cmd_view(args) -> int:
    import time

    from wmr_sim.io.recording import RECORDING_FILE, check_recording, every_interface, serve_web, stop_server

    path = Path(args.run)
    rrd = path if path.suffix == ".rrd" else path / RECORDING_FILE
    if not rrd.is_file():
        raise _Fail(EXIT_BAD_INPUT, f"no recording at {str(rrd)!r} (a run directory with {RECORDING_FILE}, or an .rrd)")
    if args.seconds is not None and not args.seconds > 0:
        raise _Fail(EXIT_BAD_INPUT, f"--seconds must be > 0, got {args.seconds}")
    try:
        problem = check_recording(rrd)  # a recording cut short is refused (exit 2), or served with a warning
    except ValueError as exc:  # not a recording at all
        raise _Fail(EXIT_BAD_INPUT, str(exc)) from None
    if problem and not args.allow_damaged:
        raise _Fail(EXIT_BAD_INPUT, f"{rrd} is truncated or damaged ({problem}); --allow-damaged serves it anyway")
    try:
        url, grpc_url, server = serve_web(rrd, web_port=args.port, grpc_port=args.grpc_port, bind=args.bind)
    except ValueError as exc:
        raise _Fail(EXIT_BAD_INPUT, str(exc)) from None
    for warning in [f"{rrd} is truncated or damaged ({problem}); serving what can be read"] if problem else []:
        print(f"wmr view: warning: {warning}", file=sys.stderr, flush=True)
    if every_interface(args.bind):
        print(
            f"wmr view: warning: --bind {args.bind} serves the recording to every network this host is on; "
            f"open the URL with this host's address in place of {args.bind}",
            file=sys.stderr,
            flush=True,
        )
    print(f"serving {rrd}\nopen {url}\n(gRPC {grpc_url}; Ctrl-C stops)", flush=True)
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # SIGTERM stops like Ctrl-C: the server too
    t_end = time.monotonic() + args.seconds if args.seconds else float("inf")
    try:
        while time.monotonic() < t_end and server.poll() is None:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        stop_server(server)  # its whole process group; were `wmr view` killed outright, it dies with it
    if server.returncode not in (0, -15) and time.monotonic() < t_end:
        raise _Fail(EXIT_FAILED, f"the Rerun server stopped (exit {server.returncode})")
    return 0


def _cmd_report(args) -> int:
    from wmr_sim.studies import report

    if not args.runs:
        raise _Fail(EXIT_BAD_INPUT, "give the run directories to report (wmr report RUN_DIR ... [--into DIR])")
    if args.readme and not Path(args.readme).is_file():
        raise _Fail(EXIT_BAD_INPUT, f"--readme {args.readme!r}: no such file")
    for r in args.runs:
        if not Path(r).is_dir():
            raise _Fail(EXIT_BAD_INPUT, f"{r!r} is not a run directory")
    if args.readme:
        repro = [r for r in args.runs if report.kind(r) == "reproduce"]
        if len(repro) != 1:
            raise _Fail(
                EXIT_BAD_INPUT, f"--readme needs exactly one `wmr reproduce` run among the runs, got {len(repro)}"
            )
        report.fill_readme(args.readme, repro[0])
        print(f"{args.readme}: the reproduction table of {repro[0]}")
    for p in report.write_pages(args.runs, args.into):
        print(p)
    return 0


COMMANDS = {
    "report": _cmd_report,
    "bench": _cmd_bench,
    "lq-check": _cmd_lq_check,
    "sweep": _cmd_sweep,
    "train": _cmd_train,
    "velocity-test": _cmd_velocity_test,
    "drive": _cmd_drive,
    "reproduce": _cmd_reproduce,
    "compare": _cmd_compare,
    "view": _cmd_view,
}
"""Each `wmr` command's function: parsed arguments in, exit status out (a clean failure raises `_Fail`)."""


LIST_OPTIONS = ("--start-offset",)
"""Options whose value may start with a minus (``--start-offset -0.5,0,0``), which argparse would take for an option."""


def _join_negative_values(argv: list[str]) -> list[str]:
    out = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a in LIST_OPTIONS and i + 1 < len(argv) and argv[i + 1].startswith("-") and argv[i + 1][1:2].isdigit():
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    argv = _join_negative_values(list(sys.argv[1:] if argv is None else argv))
    args = build_parser().parse_args(argv)
    # SIGTERM stops every command as Ctrl-C does: what is finished is kept, the unfinished run directory removed
    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, signal.default_int_handler)
    # heavy imports after parsing, so `wmr --help` is instant
    from wmr_sim.controllers.protocols import DivergenceError
    from wmr_sim.io import runs
    from wmr_sim.registry import ControllerError
    from wmr_sim.settings import ConfigError
    from wmr_sim.studies.experiments import RunWriteError, TrainingInterrupted
    from wmr_sim.tasks.episodes import EpisodeFailed, TrainingDiverged

    def fail(code: int, msg: str) -> int:
        print(f"wmr {args.command}: error: {msg}", file=sys.stderr)
        return code

    gone: list[Path] = []
    started = time.time()
    source = None
    if args.command not in ("view", "report"):  # the commands that write run directories
        from wmr_sim.io.provenance import source_state

        source = source_state()
    try:
        try:
            if getattr(args, "resume", None) and Path(args.resume).is_dir():
                _refuse_not_ours(Path(args.resume))
                runs.lock_run(args.resume)  # one process at a time resumes a run; a second is refused at once
            code = COMMANDS[args.command](args)
            if code == 0:
                _record_runs(args, argv, started, source)
            return code
        except BaseException as exc:
            if isinstance(exc, OSError) and args.command in ONE_EPISODE:  # a full disk: no half result is kept
                for out in getattr(args, "new_outs", []):
                    if runs.claimed_by_this_process(out) and out.is_dir():
                        runs.remove_run_files(out)
            gone = _discard_unfinished(args)
            raise
        finally:
            runs.release_locks()
            _end_children()
    except _Fail as exc:
        return fail(exc.code, str(exc))
    except (ConfigError, runs.RunDirError, runs.CheckpointError, ControllerError) as exc:
        return fail(EXIT_BAD_INPUT, str(exc))
    except (TrainingDiverged, EpisodeFailed, DivergenceError, RunWriteError) as exc:
        return fail(EXIT_FAILED, f"{exc} ({_kept(args, gone)})")
    except OSError as exc:  # a file the command could not read or write: a full disk, a read-only folder
        where = f" ({exc.filename})" if exc.filename else ""
        return fail(EXIT_FAILED, f"could not read or write a file{where}: {exc.strerror or exc} ({_kept(args, gone)})")
    except TrainingInterrupted as exc:
        return fail(130, str(exc))
    except KeyboardInterrupt:
        # stopped before the command's own handler could say so (while it started up): the same words as it would
        if gone:
            return fail(130, _nothing_finished(f"{gone[0]} is removed"))
        if not getattr(args, "resume", None) and not any(o.exists() for o in getattr(args, "new_outs", [])):
            return fail(130, _nothing_finished("nothing was written"))
        return fail(130, f"interrupted ({_kept(args, gone)})")


def _end_children() -> None:
    """Kill any worker process the command leaves behind (one forked as an interrupt came, say): the interpreter
    would otherwise wait for it at exit, and the command never end."""
    import multiprocessing as mp

    for proc in mp.active_children():
        if proc.name.startswith("wmr-"):  # ours (`compare._fork_worker`); a caller's own processes are its own
            proc.kill()
            proc.join(10)


ONE_EPISODE = ("velocity-test", "drive")
"""The commands whose run is one episode: one that could not write all its files is removed (run it again), as
there is nothing to resume."""


def _refuse_not_ours(d: Path) -> None:
    """A --resume writes into its directory: only one a wmr run made (its marker), never a folder of the user's that
    merely holds a run's files. A directory without a run's settings is left to the command to name."""
    from wmr_sim.io import runs

    if runs.is_ours(d) or not any((d / f).is_file() for f in ("config.toml", "sweep.toml")):
        return
    raise _Fail(
        EXIT_BAD_INPUT,
        f"--resume {str(d)!r} is not a run directory wmr made (no {runs.MARKER} in it): nothing in it is touched. "
        f"A run made by a wmr from before the marker can be adopted with: touch {d / runs.MARKER}",
    )


def _record_runs(args, argv: list[str], started: float, source: dict | None) -> None:
    """Each run directory this command wrote (or resumed) records the command, version and machine that made it
    (`wmr_sim.io.provenance.RUN_INFO`): what `wmr report` states above every table it generates."""
    from wmr_sim.io import provenance

    resumed = getattr(args, "resume", None) and not getattr(args, "left_as_is", False)
    outs = [*getattr(args, "new_outs", []), *([Path(args.resume)] if resumed else [])]
    info = None
    for out in dict.fromkeys(outs):
        if out.is_dir() and not _holds_no_result(out):
            info = info or provenance.run_info(argv, started, time.time(), source)
            provenance.record_run(out, info)


def _kept(args, gone: list[Path]) -> str:
    """What a failed or interrupted command left: its checkpoint, its unfinished directory removed, or nothing."""
    from wmr_sim.io import runs

    outs = [o for o in getattr(args, "new_outs", []) if o not in gone and o.is_dir()]
    ckpt = [o for o in outs if (o / "checkpoint" / runs.CHECKPOINT_FILE).is_file()]
    if ckpt:
        return f"the last good checkpoint is kept in {ckpt[0]}; finished files are intact"
    if gone:
        return f"nothing was finished: {gone[0]} is removed, so the same command can run again"
    if outs:
        return f"no checkpoint had been written; what finished is in {outs[0]}"
    return "no checkpoint had been written; finished files are intact"


if __name__ == "__main__":
    sys.exit(main())
