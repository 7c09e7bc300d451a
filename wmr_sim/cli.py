"""The `wmr` command (also `python -m wmr_sim`).

    wmr train            supervised drive (eq. 27) → a run directory with the trained VNC and PNC
    wmr velocity-test    eq. (28) with a trained VNC, learning on or --frozen
    wmr drive            autonomous drive: planner → PNC (or fuzzy) → VNC → plant along a path
    wmr reproduce        every experiment of the paper's section 4 → metrics, figures, report.md
    wmr compare          every velocity loop and posture controller on the same tests → table, figures
    wmr sweep            a mismatch study: every cell of a sweep file → results.parquet, figures, report.md
    wmr bench            the per-control-step cost of the loops (plant, VNC acting/learning, drive)

Settings: defaults reproduce the paper; `--config FILE.toml` overrides them ([train], [plant], [vnc]);
command-line options override the file. Bad input exits with status 2 and a message naming the field.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from controllers import POSTURES

EXIT_BAD_INPUT = 2
EXIT_FAILED = 1


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE.toml", help="settings file ([train], [plant], [vnc] tables)")
    p.add_argument("--seed", type=int, help="seed of the initial weights (default 0)")
    p.add_argument(
        "--out", metavar="DIR", help="run directory (default runs/<command>-<UTC time>); must be new or empty"
    )
    p.add_argument("--plant", choices=("mujoco", "nominal"), help="plant: MuJoCo (default) or the nominal model itself")
    p.add_argument(
        "--model-b",
        choices=("physical", "paper"),
        dest="model_b",
        help="input matrix B of the VNC's model: physical 1/r (default) or the paper's literal 2/r",
    )
    p.add_argument("--feedback", choices=("encoder", "truth"), help="what the VNC measures (default: encoder)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--no-rerun",
        action="store_true",
        dest="no_rerun",
        help="write no Rerun recording (default: recording.rrd in the run directory)",
    )
    g.add_argument(
        "--rerun-connect",
        metavar="URL",
        dest="rerun_connect",
        nargs="?",
        const="",
        help="stream to a running Rerun viewer (default URL: the local viewer) instead of a file",
    )
    g.add_argument(
        "--rerun-serve",
        action="store_true",
        dest="rerun_serve",
        help="serve the recording over gRPC for a remote viewer instead of a file",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="wmr",
        description="DHP adaptive-critic motion control of a wheeled mobile robot (Lin & Yang 2008) on MuJoCo.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    t = sub.add_parser(
        "train",
        help="supervised drive (eq. 27): train the VNC, write a run directory",
        description="Train the DHP velocity neuro-controller by supervised drive (eq. 27).",
    )
    _add_common(t)
    t.add_argument("--cycles", type=int, help="training cycles (default 500)")
    t.add_argument(
        "--resume",
        metavar="RUN_DIR",
        help="continue an interrupted `wmr train` run in RUN_DIR with its own settings; the result is "
        "bit-identical to an uninterrupted run",
    )
    t.add_argument(
        "--checkpoint-every", type=int, dest="checkpoint_every", help="cycles between checkpoints (default 50)"
    )
    t.add_argument(
        "--retries",
        type=int,
        help="after a divergence, retry from the last good checkpoint with "
        "halved learning rates, at most this many times (default 0)",
    )

    v = sub.add_parser(
        "velocity-test",
        help="eq. (28) with a trained VNC (learning on, or --frozen)",
        description="Run the eq. (28) velocity test with the VNC of a training run.",
    )
    _add_common(v)
    v.add_argument("--checkpoint", required=True, metavar="RUN_DIR", help="a `wmr train` run directory")
    v.add_argument("--frozen", action="store_true", help="keep the weights fixed (default: learning on)")
    v.add_argument("--pattern", choices=("eq28", "eq27"), default="eq28", help="command pattern (default eq28)")
    d = sub.add_parser(
        "drive",
        help="autonomous drive along a path: planner -> PNC/fuzzy -> VNC -> plant",
        description="Drive a trained robot along a path (VNC learning on, PNC frozen).",
    )
    _add_common(d)
    d.add_argument("--checkpoint", required=True, metavar="RUN_DIR", help="a `wmr train` run directory")
    d.add_argument("--path", help="cosine|eq29, decaying_sine|eq30, right_turn, or FILE.csv of x,y waypoints")
    d.add_argument(
        "--posture", choices=POSTURES, help="posture controller (default pnc)"
    )
    d.add_argument(
        "--arc-line",
        type=float,
        dest="arc_line",
        metavar="GAMMA",
        help="arc-line smoothing radius γ [m] (default 0: off; the paper uses 1.1)",
    )
    d.add_argument(
        "--start-offset",
        dest="start_offset",
        metavar="DX,DY,DTHETA",
        help="start pose offset from the path's start [m, m, rad]",
    )

    r = sub.add_parser(
        "reproduce",
        help="the paper's section 4: train, then every experiment; report.md",
        description="Supervised drive, then every experiment of section 4, into one run directory.",
    )
    _add_common(r)
    r.add_argument("--cycles", type=int, help="training cycles (default 500; fewer for a quick look)")
    r.add_argument(
        "--seeds",
        metavar="LIST",
        help="reproduce for every seed of LIST ('0-9', '0,2,5'), each claim over the seeds: value per seed, mean, "
        "95%% CI, holds for k/n (the baselines' comparison is left out; each seed under seeds/seed<k>/)",
    )
    r.add_argument("--workers", type=int, help="with --seeds: processes running seeds at once (default: 2)")
    r.add_argument(
        "--resume", metavar="RUN_DIR", help="with --seeds: finish an interrupted multi-seed run in RUN_DIR"
    )
    c = sub.add_parser(
        "compare",
        help="DHP against PI, computed torque, SAC, pure pursuit, Kanayama, fuzzy: one table",
        description="Every velocity loop × eqs. (27)/(28) and every posture controller (with the DHP loop and "
        "the best classic loop) × every path, same seed and plant; metrics.json, report.md, figures.",
    )
    _add_common(c)
    c.add_argument("--checkpoint", metavar="RUN_DIR", help="use this `wmr train` run's DHP (default: train one)")
    c.add_argument("--cycles", type=int, help="DHP training cycles when no --checkpoint (default 500)")
    c.add_argument("--sac-steps", type=int, dest="sac_steps", help="SAC steps per seed (default 30000; 0: no SAC)")
    c.add_argument("--sac-seeds", type=int, dest="sac_seeds", help="SAC seeds (default 3)")
    c.add_argument("--sac-setup", choices=("tuned", "defaults"), dest="sac_setup", help="SAC setup (default tuned)")
    c.add_argument("--workers", type=int, help="processes for the SAC seeds (default: one per core)")
    c.add_argument(
        "--quick",
        action="store_true",
        help="a smoke run: 5 DHP cycles, a 2x2 tuning grid, one SAC seed of 300 steps (checks the plumbing)",
    )
    s = sub.add_parser(
        "sweep",
        help="sim-to-model mismatch study: every cell of a sweep file (sweeps/*.toml)",
        description="Run a sweep file's cells (axis value × controller × experiment × seed) on local processes "
        "or Ray; results.parquet/.csv, per-effect figures, report.md. Interrupted sweeps resume with --resume.",
    )
    g = s.add_mutually_exclusive_group(required=True)
    g.add_argument("--config", metavar="SWEEP.toml", help="the sweep file (see sweeps/)")
    g.add_argument("--resume", metavar="SWEEP_DIR", help="finish an interrupted sweep; finished cells are kept")
    s.add_argument("--out", metavar="DIR", help="sweep directory (default runs/sweep-<name>-<UTC time>)")
    s.add_argument("--workers", type=int, help="parallel workers (default: one per core)")
    s.add_argument("--backend", choices=("local", "ray"), default="local", help="local processes or Ray tasks")
    s.add_argument("--ray-address", dest="ray_address", help="a Ray cluster to join (default: start a local Ray)")
    s.add_argument("--quiet", action="store_true", help="no progress output")
    b = sub.add_parser(
        "bench",
        help="per-control-step cost: plant, +VNC acting, +VNC learning, autonomous drive",
        description="Time the control loops in one process; prints JSON with the ratios.",
    )
    b.add_argument("--steps", type=int, default=1000, help="control steps per measurement (default 1000)")
    b.add_argument("--repeats", type=int, default=5, help="repeats; the median is reported (default 5)")
    return parser


def _from_checkpoint(args):
    """The training run named by --checkpoint and the settings it ran with (overridden by the options)."""
    from wmr_sim.settings import ConfigError

    ckpt = Path(args.checkpoint)
    if not ckpt.is_dir():
        raise ConfigError(f"--checkpoint {str(ckpt)!r} is not a run directory")
    return ckpt, _settings(args, base_file=ckpt / "config.toml")


def _new_out(args, command: str) -> Path:
    """--out, or runs/<command>-<UTC time>; refused if it exists and is not empty."""
    from wmr_sim import runs

    out = Path(args.out) if args.out else runs.default_out(command)
    runs.check_out_dir(out)
    return out


def _sink(args):
    from wmr_sim.recording import RerunSink

    if args.no_rerun:
        return RerunSink("off")
    if args.rerun_connect is not None:
        return RerunSink("connect", args.rerun_connect or None)
    if args.rerun_serve:
        return RerunSink("serve")
    return RerunSink("file")


def _parse_offset(text: str):
    parts = text.split(",")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        vals = []
    if len(vals) != 3:
        from wmr_sim.settings import ConfigError

        raise ConfigError(f"--start-offset must be three numbers DX,DY,DTHETA, got {text!r}")
    return vals


def _settings(args, *, base_file: Path | None = None):
    from wmr_sim.settings import build, load_toml

    overrides: dict[str, dict] = {}
    if base_file is not None and base_file.is_file():
        for k, v in load_toml(base_file).items():
            if k not in ("velocity_test", "drive_run", "compare_run"):  # what the run itself added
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
    cli_compare = {k: getattr(args, k, None) for k in ("sac_steps", "sac_seeds", "sac_setup", "workers")}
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


def _reproduce_seeds(args, fail) -> int:
    """`wmr reproduce --seeds LIST [--workers N]` or `--resume RUN_DIR` (`wmr_sim.seeds`)."""
    from wmr_sim import seeds

    if args.seed is not None:
        return fail(EXIT_BAD_INPUT, "give --seed or --seeds, not both")
    if args.rerun_connect is not None or args.rerun_serve:
        return fail(EXIT_BAD_INPUT, "--seeds writes one recording per seed: use the default file or --no-rerun")
    if args.workers is not None and not 1 <= args.workers <= 64:
        return fail(EXIT_BAD_INPUT, f"--workers must be an integer in [1, 64], got {args.workers}")
    if args.resume is not None:
        given = [f"--{k}" for k in ("config", "seeds", "out", "plant", "model_b", "feedback", "cycles")
                 if getattr(args, k) is not None]
        if given:
            return fail(EXIT_BAD_INPUT, f"--resume continues with the run's own settings; drop {', '.join(given)}")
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
            settings, out, seed_list, workers=workers, progress=not args.quiet, sink_mode=sink_mode,
            resume=args.resume is not None,
        )
    except KeyboardInterrupt:
        return fail(130, f"interrupted; finished seeds are kept: wmr reproduce --resume {out}")
    print((out / "report.md").read_text())
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    # heavy imports after parsing, so `wmr --help` is instant
    from wmr_sim import runs
    from wmr_sim.episodes import PlantFault, TrainingDiverged
    from wmr_sim.experiments import TrainingInterrupted
    from wmr_sim.settings import ConfigError

    def fail(code: int, msg: str) -> int:
        print(f"wmr {args.command}: error: {msg}", file=sys.stderr)
        return code

    try:
        if args.command == "bench":
            if args.steps < 10 or args.repeats < 1:
                return fail(
                    EXIT_BAD_INPUT, f"--steps must be >= 10 and --repeats >= 1, got {args.steps}, {args.repeats}"
                )
            import json

            from wmr_sim.bench import run

            print(json.dumps(run(steps=args.steps, repeats=args.repeats), indent=1))
            return 0
        if args.command == "sweep":
            from wmr_sim import sweep, sweep_spec

            if args.workers is not None and args.workers < 1:
                return fail(EXIT_BAD_INPUT, f"--workers must be >= 1, got {args.workers}")
            if args.resume:
                if args.out:
                    return fail(EXIT_BAD_INPUT, "--resume continues in its own directory; drop --out")
                out = Path(args.resume)
                f = out / sweep_spec.SWEEP_FILE
                if not f.is_file():
                    return fail(EXIT_BAD_INPUT, f"--resume {str(out)!r} is not a sweep directory (no sweep.toml)")
                spec = sweep_spec.load_sweep(f)
            else:
                spec = sweep_spec.load_sweep(args.config)
                out = Path(args.out) if args.out else runs.default_out(f"sweep-{spec.name}")
                runs.check_out_dir(out)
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
                return fail(130, f"interrupted; finished cells are kept: wmr sweep --resume {out}")
            print(
                f"sweep {spec.name}: {m['sweep.cells']} cells ({m['sweep.failed_cells']} failed) in "
                f"{m['timing.sweep_wall_s']:.0f} s → {out}/report.md"
            )
            return 0
        if args.command == "train":
            from wmr_sim.experiments import train

            signal.signal(signal.SIGTERM, signal.default_int_handler)  # SIGTERM stops like Ctrl-C: checkpoint first
            if args.resume:
                out = Path(args.resume)
                given = [
                    f"--{k.replace('_', '-')}"
                    for k in (
                        "config",
                        "seed",
                        "out",
                        "plant",
                        "model_b",
                        "feedback",
                        "cycles",
                        "checkpoint_every",
                        "retries",
                    )
                    if getattr(args, k) is not None
                ]
                if given:
                    return fail(
                        EXIT_BAD_INPUT, f"--resume continues with the run's own settings; drop {', '.join(given)}"
                    )
                if not (out / "config.toml").is_file():
                    return fail(EXIT_BAD_INPUT, f"--resume {str(out)!r} is not a `wmr train` run directory")
                from wmr_sim.settings import build, load_toml

                settings = build(load_toml(out / "config.toml"))
                runs.load_checkpoint(out)  # refuse a missing or corrupt checkpoint before anything runs
            else:
                settings = _settings(args)
                out = _new_out(args, "train")
            metrics = train(settings, out, progress=not args.quiet, sink=_sink(args), resume=bool(args.resume))
            n = metrics["train.cycles_done"]
            print(
                f"trained {n} cycles in {metrics['timing.train_wall_s']:.1f} s; last cycle RMS "
                f"v {metrics['train.rms_v_by_cycle'][-1]:.4f} m/s, w {metrics['train.rms_w_by_cycle'][-1]:.4f} rad/s "
                f"(floor {metrics['train.floor_rms_v']:.4f}, {metrics['train.floor_rms_w']:.4f}) → {out}"
            )
        elif args.command == "velocity-test":
            ckpt, settings = _from_checkpoint(args)
            out = _new_out(args, "velocity-test")
            from wmr_sim.experiments import velocity_test

            m = velocity_test(settings, ckpt, out, pattern=args.pattern, sink=_sink(args))
            mode = "learning on" if settings.vnc.learning else "frozen"
            print(
                f"velocity test {args.pattern} ({mode}): RMS v {m['velocity_test.rms_v']:.4f} m/s, "
                f"w {m['velocity_test.rms_w']:.4f} rad/s; settled v {m['velocity_test.rms_v_settled']:.4f}, "
                f"w {m['velocity_test.rms_w_settled']:.4f} → {out}"
            )
        elif args.command == "drive":
            ckpt, settings = _from_checkpoint(args)
            from wmr_sim import paths

            try:
                paths.get(settings.drive.path)
            except (ValueError, FileNotFoundError) as exc:
                return fail(EXIT_BAD_INPUT, f"--path: {exc}")
            out = _new_out(args, "drive")
            from wmr_sim.experiments import drive

            m = drive(settings, ckpt, out, sink=_sink(args))
            if not m["drive.reached_end"]:
                return fail(
                    EXIT_FAILED,
                    f"the drive failed: {m.get('drive.failure', 'did not reach the end')} "
                    f"(metrics and trajectories are in {out})",
                )
            extra = f", overshoot {m['drive.overshoot_m']:.3f} m" if "drive.overshoot_m" in m else ""
            print(
                f"drive {settings.drive.path} ({settings.drive.posture}): reached the end in "
                f"{m['drive.completion_s']:.1f} s; RMS cross-track {m['drive.rms_cross_track_m']:.4f} m, "
                f"max {m['drive.max_cross_track_m']:.4f} m{extra} → {out}"
            )
        elif args.command == "reproduce":
            if args.seeds is not None or args.resume is not None:
                return _reproduce_seeds(args, fail)
            if args.workers is not None:
                return fail(EXIT_BAD_INPUT, "--workers runs seeds in parallel: it needs --seeds")
            settings = _settings(args)
            out = _new_out(args, "reproduce")
            from wmr_sim.reproduce import reproduce

            reproduce(settings, out, progress=not args.quiet, sink=_sink(args))
            print((out / "report.md").read_text())
        elif args.command == "compare":
            if args.checkpoint:
                ckpt, settings = _from_checkpoint(args)
            else:
                ckpt, settings = None, _settings(args)
            out = _new_out(args, "compare")
            from wmr_sim.compare import compare

            compare(settings, out, checkpoint=ckpt, quick=args.quick, progress=not args.quiet, sink=_sink(args))
            print((out / "report.md").read_text())
    except (ConfigError, runs.RunDirError, runs.CheckpointError) as exc:
        return fail(EXIT_BAD_INPUT, str(exc))
    except (TrainingDiverged, PlantFault) as exc:
        return fail(EXIT_FAILED, f"{exc} (the last good checkpoint is kept)")
    except TrainingInterrupted as exc:
        return fail(130, str(exc))
    except KeyboardInterrupt:
        return fail(130, "interrupted (finished files are intact; the checkpoint is the last one written)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
