"""Each `wmr` command: parsed arguments in, exit status out (`COMMANDS`); a clean failure raises `Fail`
(`wmr_sim.cli.guards`). A command's settings are built by `_settings` (the defaults, --config, a checkpoint's or a
run's own settings, the options), its new run directory claimed by `_new_out`."""

from __future__ import annotations

import dataclasses
import json
import signal
import sys
import time
from pathlib import Path

from wmr_sim import registry
from wmr_sim.cli.guards import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    Fail,
    designs_meta,
    interrupted,
    refuse_partial,
    refuse_with_resume,
)
from wmr_sim.cli.options import camera_args, finite_metrics, list_arg, parse_offset, pattern_arg, sink
from wmr_sim.controllers.adp import DESIGN_NAMES
from wmr_sim.controllers.vnc import DESIGNS
from wmr_sim.io import runs
from wmr_sim.io.recording import RECORDING_FILE, check_recording, every_interface, serve_web, stop_server
from wmr_sim.settings import SECTIONS, ConfigError, build, load_toml, repeated
from wmr_sim.studies import (
    bench,
    compare,
    compare_report,
    designs,
    experiments,
    lq,
    model_record,
    report,
    sweep,
    sweep_spec,
)
from wmr_sim.studies.experiments import training_progress
from wmr_sim.tasks import paths


def _new_out(args, command: str) -> Path:
    """--out, or runs/<command>-<UTC time>; refused if it exists and is not empty. Remembered in `args`, so a
    run that fails before it has a result leaves nothing behind (`discard_unfinished`)."""
    out = Path(args.out) if args.out else runs.default_out(command)
    runs.check_out_dir(out)
    args.new_outs = [*getattr(args, "new_outs", []), out]
    return out


def _settings(args, *, base_file: Path | None = None):
    """A command's `Settings`: the defaults, overridden by `base_file` (a checkpoint's run's own settings), then
    --config, then the options given."""
    overrides: dict[str, dict] = {}
    if base_file is not None and base_file.is_file():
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
        cli_drive["start_offset"] = parse_offset(args.start_offset)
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
    return registry.check_settings(build(overrides))  # the names in them resolved: where settings meet the registry


def _from_checkpoint(args):
    """The training run named by --checkpoint and the settings it ran with (overridden by the options). A robot file
    (``[plant] model``) that is gone since is read from the run's copy (``RUN/model/``, `model_record.fallback`)."""
    ckpt = Path(args.checkpoint)
    if not ckpt.is_dir():
        raise ConfigError(f"--checkpoint {str(ckpt)!r} is not a run directory")
    refuse_partial(ckpt, getattr(args, "partial", False))
    settings = _settings(args, base_file=ckpt / "config.toml")
    copy = model_record.fallback(ckpt, settings.plant.model)
    if copy is not None:
        print(
            f"wmr {args.command}: plant.model {settings.plant.model!r} is gone; using the run's copy {str(copy)!r}",
            file=sys.stderr,
        )
        settings = dataclasses.replace(settings, plant=dataclasses.replace(settings.plant, model=str(copy.resolve())))
    return ckpt, settings


def _loop_and_checkpoint(args, default_posture_needs: bool = False):
    """--loop (default dhp) and --checkpoint: the settings from the checkpoint's run when one is given (else the
    defaults, --config and the options); a loop or posture that copies a training's weights needs one."""
    loop = args.loop or "dhp"
    if getattr(args, "frozen", False) and loop not in ("dhp", "dhp_frozen"):
        raise Fail(EXIT_BAD_INPUT, f"--frozen freezes the VNC's weights; --loop {loop} is not the VNC")
    try:
        registry.entry(loop, "velocity")
    except Exception as exc:
        raise Fail(EXIT_BAD_INPUT, f"--loop: {exc}") from None
    if getattr(args, "posture", None):
        try:
            registry.entry(args.posture, "posture")
        except Exception as exc:
            raise Fail(EXIT_BAD_INPUT, f"--posture: {exc}") from None
    if args.checkpoint:
        ckpt, settings = _from_checkpoint(args)
    else:
        ckpt, settings = None, _settings(args)
    needs = [n for n in (loop, settings.drive.posture if default_posture_needs else None) if n]
    missing = [n for n in needs if registry.needs_checkpoint(n)]
    if missing and ckpt is None:
        raise Fail(
            EXIT_BAD_INPUT,
            f"{' and '.join(missing)} copies a trained run's weights: give --checkpoint RUN_DIR (a `wmr train` run)",
        )
    return loop, ckpt, settings


def _cmd_train(args) -> int:
    """`wmr train`: a new training, or --resume of one stopped (finished: left as it is; no checkpoint: over)."""
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # SIGTERM stops like Ctrl-C: checkpoint first
    if not args.resume:
        settings = _settings(args)
        out = _new_out(args, "train")
        return _trained_line(experiments.train(settings, out, progress=not args.quiet, sink=sink(args)), out)
    out = Path(args.resume)
    refuse_with_resume(args, TRAIN_OPTIONS)
    if not (out / "config.toml").is_file():
        raise Fail(EXIT_BAD_INPUT, f"--resume {str(out)!r} is not a `wmr train` run directory")
    runs.lock_run(out)  # a second resume of this run (or the run still training) is refused at once
    settings = build(load_toml(out / "config.toml"))
    done, finished = training_progress(out, settings.train.cycles)
    if finished:  # nothing to continue: the run, its timings and its recording are left as they are
        args.left_as_is = True
        print(f"wmr train: {out} finished all {done} cycles already; it is left as it is", file=sys.stderr)
        return 0
    if done is None:  # stopped (kill -9) before its first checkpoint: it starts over, same settings
        if not runs.is_ours(out):
            raise Fail(
                EXIT_BAD_INPUT,
                f"--resume {str(out)!r} holds no checkpoint, and it is not a directory wmr made (no {runs.MARKER}): "
                "nothing in it is touched; train into a new --out instead",
            )
        print(f"wmr train: {out} holds no checkpoint yet: training starts over with its settings", file=sys.stderr)
        runs.remove_run_files(out)
        metrics = experiments.train(settings, out, progress=not args.quiet, sink=sink(args), restart=True)
        return _trained_line(metrics, out)
    metrics = experiments.train(settings, out, progress=not args.quiet, sink=sink(args), resume=True)
    return _trained_line(metrics, out)


TRAIN_OPTIONS = ("config", "seed", "out", "plant", "model_b", "feedback", "cycles", "checkpoint_every", "retries")
"""The `wmr train` options that --resume refuses (the run continues with its own settings)."""


def _trained_line(metrics: dict, out: Path) -> int:
    """The line `wmr train` ends with."""
    n = metrics["train.cycles_done"]
    print(
        f"trained {n} cycles in {metrics['timing.train_wall_s']:.1f} s; last cycle RMS "
        f"v {metrics['train.rms_v_by_cycle'][-1]:.4f} m/s, w {metrics['train.rms_w_by_cycle'][-1]:.4f} rad/s "
        f"(floor {metrics['train.floor_rms_v']:.4f}, {metrics['train.floor_rms_w']:.4f}) → {out}"
    )
    return 0


def _cmd_velocity_test(args) -> int:
    """`wmr velocity-test`: one velocity episode of --loop on --pattern into a new run directory."""
    loop, ckpt, settings = _loop_and_checkpoint(args)
    pattern = pattern_arg(args.pattern, settings.plant.dt)
    out = _new_out(args, "velocity-test")
    video, every = camera_args(args, settings)
    m = experiments.velocity_test(
        settings, ckpt, out, pattern=pattern, loop=loop, sink=sink(args), video=video, rerun_camera=every
    )
    finite_metrics(m, out)
    mode = "learning on" if m["velocity_test.learning"] else "frozen"
    print(
        f"velocity test {args.pattern} ({m['velocity_test.loop']}, {mode}): RMS v {m['velocity_test.rms_v']:.4f} m/s, "
        f"w {m['velocity_test.rms_w']:.4f} rad/s; settled v {m['velocity_test.rms_v_settled']:.4f}, "
        f"w {m['velocity_test.rms_w_settled']:.4f} → {out}"
    )
    return 0


def _cmd_drive(args) -> int:
    """`wmr drive`: one drive of --posture in front of --loop along --path; a drive that fails exits 1."""
    loop, ckpt, settings = _loop_and_checkpoint(args, default_posture_needs=True)
    try:
        paths.get(settings.drive.path)
    except (ValueError, FileNotFoundError) as exc:
        raise Fail(EXIT_BAD_INPUT, f"--path: {exc}") from None
    out = _new_out(args, "drive")
    video, every = camera_args(args, settings)
    m = experiments.drive(settings, ckpt, out, loop=loop, sink=sink(args), video=video, rerun_camera=every)
    if not m["drive.reached_end"]:
        raise Fail(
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
    """`wmr reproduce`: section 4 of the paper into one run directory (--seeds, --resume: `_reproduce_seeds`)."""
    if args.seeds is not None or args.resume is not None:
        return _reproduce_seeds(args)
    if args.workers is not None:
        raise Fail(EXIT_BAD_INPUT, "--workers runs seeds in parallel: it needs --seeds")
    settings = _settings(args)
    out = _new_out(args, "reproduce")
    from wmr_sim.studies.reproduce import reproduce  # matplotlib, which no other command needs at its start

    reproduce(settings, out, progress=not args.quiet, sink=sink(args))
    print((out / "report.md").read_text())
    return 0


def _reproduce_seeds(args) -> int:
    """`wmr reproduce --seeds LIST [--workers N]` or `--resume RUN_DIR` (`wmr_sim.studies.seeds`)."""
    from wmr_sim.studies import seeds  # matplotlib (`reproduce`)

    if args.seed is not None:
        raise Fail(EXIT_BAD_INPUT, "give --seed or --seeds, not both")
    if args.rerun_connect is not None or args.rerun_serve is not None:
        raise Fail(EXIT_BAD_INPUT, "--seeds writes one recording per seed: use the default file or --no-rerun")
    if args.workers is not None and not 1 <= args.workers <= 64:
        raise Fail(EXIT_BAD_INPUT, f"--workers must be an integer in [1, 64], got {args.workers}")
    if args.resume is not None:
        refuse_with_resume(args, ("config", "seeds", "out", "plant", "model_b", "feedback", "cycles"))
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
        raise interrupted(args, out, "finished seeds are kept", f"wmr reproduce --resume {out}") from None
    print((out / "report.md").read_text())
    return 0


def _cmd_compare(args) -> int:
    """`wmr compare`: one comparison (the selection refused before any work), --merge of finished ones, or the
    designs (`_compare_designs`); a row whose controller failed exits 1 after the report."""
    if args.merge:
        keys = ("controllers", "add", "drive_loops", "checkpoint", "designs", "resume")
        given = [f"--{k.replace('_', '-')}" for k in keys if getattr(args, k)]
        if given:
            raise Fail(EXIT_BAD_INPUT, f"--merge joins finished comparisons; drop {', '.join(given)}")
        out = _new_out(args, "compare-merged")
        compare_report.merge(args.merge, out)
        print((out / "report.md").read_text())
        return 0
    if args.designs is not None or args.resume is not None:
        if args.controllers or args.add or args.drive_loops:
            raise Fail(
                EXIT_BAD_INPUT, "--controllers / --add / --drive-loops select a comparison's controllers; not --designs"
            )
        return _compare_designs(args)
    if args.seeds is not None:
        raise Fail(EXIT_BAD_INPUT, "--seeds goes with --designs")
    if args.controllers is not None and args.add is not None:
        raise Fail(EXIT_BAD_INPUT, "give --controllers (only these) or --add (the defaults plus these), not both")
    controllers, add = list_arg(args.controllers, "--controllers"), list_arg(args.add, "--add") or []
    drive_loops = list_arg(args.drive_loops, "--drive-loops")
    if args.checkpoint:
        ckpt, settings = _from_checkpoint(args)
    else:
        ckpt, settings = None, _settings(args)
    c = settings.compare
    # refuse bad names before any work
    compare.select(settings, controllers, add, sac=c.sac_steps > 0, ppo=c.ppo_steps > 0, drive_loops=drive_loops)
    out = _new_out(args, "compare")
    try:
        m = compare.compare(
            settings,
            out,
            checkpoint=ckpt,
            quick=args.quick,
            progress=not args.quiet,
            sink=sink(args),
            controllers=controllers,
            add=add,
            drive_loops=drive_loops,
        )
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM: compare wrote the rows that finished
        if not (out / "table.csv").is_file():
            raise
        raise Fail(
            130, f"interrupted; the rows that finished are kept in {out}/table.csv (and report.md, metrics.json)"
        ) from None
    print((out / "report.md").read_text())
    if m.get("comparison.controller_errors"):
        failed = compare_report.failure_summary(m.get("comparison.controller_failures", []))
        raise Fail(
            EXIT_FAILED,
            f"{m['comparison.controller_errors']} row(s) failed with an exception of their controller or the death "
            f"of its process ({failed}); the other rows are in {out}/report.md, the tracebacks in {out}/errors.log",
        )
    return 0


def _compare_designs(args) -> int:
    """`wmr compare --designs [LIST] [--seeds LIST] [--workers N]` or `--resume RUN_DIR` (`wmr_sim.studies.designs`)."""
    from wmr_sim.studies import seeds  # matplotlib (`reproduce`), as the designs' figure needs

    if args.checkpoint or args.quick:
        raise Fail(EXIT_BAD_INPUT, "--designs trains every design itself: drop --checkpoint / --quick")
    if args.workers is not None and not 1 <= args.workers <= 64:
        raise Fail(EXIT_BAD_INPUT, f"--workers must be an integer in [1, 64], got {args.workers}")
    if args.resume is not None:
        refuse_with_resume(
            args, ("config", "designs", "seeds", "out", "plant", "model_b", "feedback", "cycles", "design_rates")
        )
        out = Path(args.resume)
        cfg = out / "config.toml"
        if not cfg.is_file():
            raise Fail(EXIT_BAD_INPUT, f"--resume {str(out)!r} holds no config.toml of a designs comparison")
        raw = load_toml(cfg)
        meta = raw.pop("designs", None)
        if meta is None:
            raise Fail(EXIT_BAD_INPUT, f"--resume {str(out)!r} is not a designs comparison (no [designs] table)")
        names, seed_list, rates = designs_meta(meta, cfg)
        settings = build(raw)
    else:
        names = list(DESIGNS) if args.designs in (None, "all") else [d.strip() for d in args.designs.split(",")]
        repeated(names, "--designs")  # one design twice would count its seeds twice and train into one directory
        known = DESIGN_NAMES
        bad = [d for d in names if d not in known]
        if bad or not names:
            raise Fail(EXIT_BAD_INPUT, f"--designs: unknown design(s) {bad}; choose from {', '.join(known)}")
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
        raise interrupted(args, out, "finished design × seed jobs are kept", f"wmr compare --resume {out}") from None
    print((out / "report.md").read_text())
    return 0


def _cmd_sweep(args) -> int:
    """`wmr sweep`: a sweep file's cells into a new directory, or --resume of one. --workers, the --resume directory
    and the plan are the sweep's to check (`sweep.prepare`, `run_sweep`), before any directory is made or any cell
    runs."""
    if args.resume:
        if args.out:
            raise Fail(EXIT_BAD_INPUT, "--resume continues in its own directory; drop --out")
        out = Path(args.resume)
        spec_file = out / sweep_spec.SWEEP_FILE
        # without its sweep file the directory is not a sweep's: `run_sweep` refuses it before it reads the spec
        spec = sweep_spec.load_sweep(spec_file) if spec_file.is_file() else None
        todo = spec
    else:
        spec = sweep_spec.load_sweep(args.config)
        todo = sweep.prepare(spec, workers=args.workers)  # before runs/sweep-<name>-<stamp> is claimed
        out = Path(args.out) if args.out else runs.default_out(f"sweep-{spec.name}")
        runs.check_out_dir(out)
        args.new_outs = [out]  # removed if the sweep fails before its first file
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        m = sweep.run_sweep(
            todo,
            out,
            workers=args.workers,
            backend=args.backend,
            ray_address=args.ray_address,
            resume=bool(args.resume),
            progress=not args.quiet,
        )
    except KeyboardInterrupt:
        raise interrupted(args, out, "finished cells are kept", f"wmr sweep --resume {out}") from None
    print(
        f"sweep {spec.name}: {m['sweep.cells']} cells ({m['sweep.failed_cells']} failed) in "
        f"{m['timing.sweep_wall_s']:.0f} s → {out}/report.md"
    )
    if m.get("sweep.error_cells"):
        shown = "".join(f"\n  {e[:300]}" for e in m.get("sweep.errors", []))
        raise Fail(
            EXIT_FAILED,
            f"{m['sweep.error_cells']} cell(s) failed with an exception of their controller or killed its worker "
            f"(tracebacks in {out}/errors.log); the other cells are in {out}/results.parquet:{shown}",
        )
    return 0


def _cmd_bench(args) -> int:
    """`wmr bench`: the loops' per-step cost as JSON, and with --out a run directory `wmr report` reads."""
    if args.steps < 10 or args.repeats < 1:
        raise Fail(EXIT_BAD_INPUT, f"--steps must be >= 10 and --repeats >= 1, got {args.steps}, {args.repeats}")
    out = runs.prepare_out_dir(_new_out(args, "bench")) if args.out else None
    m = bench.run(steps=args.steps, repeats=args.repeats)
    print(json.dumps(m, indent=1))
    if out is not None:  # a run directory `wmr report` can turn into a page
        runs.write_json(out / "metrics.json", m)
        runs.write_text(out / "report.md", bench.report_md(m))
    return 0


def _cmd_lq_check(args) -> int:
    """`wmr lq-check`: each design of --designs on the linear-quadratic task, against its Riccati solution."""
    names = args.designs.split(",") if args.designs else list(lq.LQ_RATES)
    unknown = [d for d in names if d not in lq.LQ_RATES]
    if unknown:
        raise Fail(EXIT_BAD_INPUT, f"--designs: unknown {unknown}; choose from {list(lq.LQ_RATES)}")
    kw = {k: v for k, v in (("episodes", args.episodes), ("seed", args.seed)) if v is not None}
    try:
        settings = lq.LQSettings(**kw)
    except ValueError as exc:
        raise Fail(EXIT_BAD_INPUT, f"--episodes/--seed: {exc}") from None
    out = runs.prepare_out_dir(_new_out(args, "lq-check"))
    m = lq.run(names, settings, progress=not args.quiet)
    runs.write_json(out / "metrics.json", m)
    runs.write_text(out / "report.md", lq.report_md(m))
    if not args.quiet:
        print((out / "report.md").read_text())
    return 0


def _view_rrd(run: str, allow_damaged: bool) -> tuple[Path, str | None]:
    """The recording `run` names (a run directory's or an .rrd file), verified: (its path, what is wrong with it,
    or None). One that is missing, no recording, or damaged without `allow_damaged` is refused (exit 2)."""
    path = Path(run)
    rrd = path if path.suffix == ".rrd" else path / RECORDING_FILE
    if not rrd.is_file():
        raise Fail(EXIT_BAD_INPUT, f"no recording at {str(rrd)!r} (a run directory with {RECORDING_FILE}, or an .rrd)")
    try:
        problem = check_recording(rrd)  # a recording cut short is refused (exit 2), or served with a warning
    except ValueError as exc:  # not a recording at all
        raise Fail(EXIT_BAD_INPUT, str(exc)) from None
    if problem and not allow_damaged:
        raise Fail(EXIT_BAD_INPUT, f"{rrd} is truncated or damaged ({problem}); --allow-damaged serves it anyway")
    return rrd, problem


def _view_merged(rrds: list[Path], tmp: str) -> tuple[Path, str]:
    """Several recordings as one in `tmp` (each run under its name: `wmr_sim.io.recording_merge`): (the file, what
    to say of it)."""
    from wmr_sim.io.recording_merge import merge_recordings, run_labels

    labels = run_labels(rrds)
    try:
        merged = merge_recordings(rrds, Path(tmp), labels)
    except Exception as exc:  # a damaged recording (--allow-damaged) that cannot be read whole
        raise Fail(EXIT_BAD_INPUT, f"the recordings could not be merged: {exc}") from None
    named = ", ".join(f"{r} as {label}/" for r, label in zip(rrds, labels, strict=True))
    return merged, f"{len(rrds)} recordings as one ({named})"


def _cmd_view(args) -> int:
    """`wmr view`: serve runs' recordings (verified first; several merged into one, each run under its name) to the
    Rerun web viewer until Ctrl-C or --seconds."""
    import tempfile

    if args.seconds is not None and not args.seconds > 0:
        raise Fail(EXIT_BAD_INPUT, f"--seconds must be > 0, got {args.seconds}")
    found = [_view_rrd(run, args.allow_damaged) for run in args.run]
    with tempfile.TemporaryDirectory(prefix="wmr-view-") as tmp:
        rrd, what = (found[0][0], str(found[0][0])) if len(found) == 1 else _view_merged([r for r, _ in found], tmp)
        try:
            url, grpc_url, server = serve_web(rrd, web_port=args.port, grpc_port=args.grpc_port, bind=args.bind)
        except ValueError as exc:
            raise Fail(EXIT_BAD_INPUT, str(exc)) from None
        for bad, problem in [(r, p) for r, p in found if p]:
            print(
                f"wmr view: warning: {bad} is truncated or damaged ({problem}); serving what can be read",
                file=sys.stderr,
                flush=True,
            )
        if every_interface(args.bind):
            print(
                f"wmr view: warning: --bind {args.bind} serves the recording to every network this host is on; "
                f"open the URL with this host's address in place of {args.bind}",
                file=sys.stderr,
                flush=True,
            )
        print(f"serving {what}\nopen {url}\n(gRPC {grpc_url}; Ctrl-C stops)", flush=True)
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
        raise Fail(EXIT_FAILED, f"the Rerun server stopped (exit {server.returncode})")
    return 0


def _cmd_report(args) -> int:
    """`wmr report`: a results page per run directory (and --readme's reproduction table from one reproduction)."""
    if not args.runs:
        raise Fail(EXIT_BAD_INPUT, "give the run directories to report (wmr report RUN_DIR ... [--into DIR])")
    if args.readme and not Path(args.readme).is_file():
        raise Fail(EXIT_BAD_INPUT, f"--readme {args.readme!r}: no such file")
    for r in args.runs:
        if not Path(r).is_dir():
            raise Fail(EXIT_BAD_INPUT, f"{r!r} is not a run directory")
    if args.readme:
        repro = [r for r in args.runs if report.kind(r) == "reproduce"]
        if len(repro) != 1:
            raise Fail(
                EXIT_BAD_INPUT, f"--readme needs exactly one `wmr reproduce` run among the runs, got {len(repro)}"
            )
        report.fill_readme(args.readme, repro[0])
        print(f"{args.readme}: the reproduction table of {repro[0]}")
    for p in report.write_pages(args.runs, args.into):
        print(p)
    return 0


def _cmd_plot(args) -> int:
    """`wmr plot`: runs of one kind overlaid in one PNG (`wmr_sim.studies.plot`); runs of different kinds exit 2."""
    from wmr_sim.studies import plot  # matplotlib, which no other command needs at its start

    out, labels = plot.plot(args.runs, args.out)
    print(f"{out}: " + "; ".join(labels))
    return 0


def _cmd_model_card(args) -> int:
    """`wmr model-card`: the model card of --config's plant (default the shipped robot) beside the controllers' model;
    writes no run directory."""
    from wmr_sim.plant.card import card_text

    settings = registry.check_settings(build(load_toml(args.config) if args.config else {}))
    card_json, plant_card = model_record.model_card(settings)
    print(json.dumps(card_json, indent=1) if args.json else card_text(plant_card, settings.model_params()))
    return 0


COMMANDS = {
    "model-card": _cmd_model_card,
    "report": _cmd_report,
    "plot": _cmd_plot,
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
"""Each `wmr` command's function: parsed arguments in, exit status out (a clean failure raises `Fail`)."""
