"""The `wmr` command line: every command's options (argparse), one function per command. Imports nothing heavy, so
`wmr --help` is instant; `wmr_sim.cli.commands` runs the commands."""

from __future__ import annotations

import argparse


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
        metavar="PORT",
        dest="rerun_serve",
        nargs="?",
        type=int,
        const=9876,
        help="serve the recording over gRPC on PORT (default 9876) for a remote viewer instead of a file; "
        "a port in use is refused before any work",
    )


def _add_camera(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--video",
        metavar="FILE.mp4",
        help="render the episode from a chase camera into an MP4 file (written whole at the end; an existing file is "
        "refused unless --force)",
    )
    p.add_argument(
        "--force", action="store_true", help="with --video: replace an existing file (kept until the new one is whole)"
    )
    p.add_argument(
        "--rerun-camera",
        metavar="K",
        dest="rerun_camera",
        nargs="?",
        type=int,
        const=2,
        help="stream the chase camera into the recording every K-th step (default 2); off unless given",
    )


def _version() -> str:
    """The installed wmr-dhp's version (package metadata), or the source tree's when not installed."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("wmr-dhp")
    except PackageNotFoundError:
        return "0+unknown (not installed)"


def _add_partial(p) -> None:
    p.add_argument(
        "--partial",
        action="store_true",
        help="use a --checkpoint whose training stopped before its last cycle (refused without this)",
    )


def _train(sub) -> None:
    """`wmr train`: supervised drive (eq. 27) into a run directory, or --resume one."""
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


def _velocity_test(sub) -> None:
    """`wmr velocity-test`: the eq. (28) test (or another pattern) with any velocity loop."""
    v = sub.add_parser(
        "velocity-test",
        help="eq. (28) with a trained VNC (learning on, or --frozen)",
        description="Run the eq. (28) velocity test with the VNC of a training run.",
    )
    _add_common(v)
    _add_camera(v)
    v.add_argument(
        "--checkpoint", metavar="RUN_DIR", help="a `wmr train` run directory (needed by the VNC and the designs)"
    )
    _add_partial(v)
    v.add_argument(
        "--loop",
        metavar="NAME",
        help="the velocity loop (default dhp: the checkpoint's VNC): a built-in (pi, computed_torque, lqr, mpc, "
        "mpc_preview, hdp, ...), a registered name or an entry point package.module:factory / file.py:factory; "
        "options from the --config file's [controllers.NAME] table",
    )
    v.add_argument("--frozen", action="store_true", help="keep the VNC's weights fixed (default: learning on)")
    v.add_argument(
        "--pattern",
        default="eq28",
        metavar="PATTERN",
        help="eq28 (default), eq27, FILE.npy of (N, 2) v_d,w_d rows (one per step), or FILE.csv: rows v_d,w_d "
        "(one per step; optional header v_d,w_d) or, under the header t,v_d,w_d, rows at times t [s] held onto "
        "the control period (zero-order hold); commands finite and within the robot's top speed",
    )


def _drive(sub) -> None:
    """`wmr drive`: planner → posture controller → velocity loop → plant along a path."""
    d = sub.add_parser(
        "drive",
        help="autonomous drive along a path: planner -> PNC/fuzzy -> VNC -> plant",
        description="Drive a trained robot along a path (VNC learning on, PNC frozen).",
    )
    _add_common(d)
    _add_camera(d)
    d.add_argument(
        "--checkpoint", metavar="RUN_DIR", help="a `wmr train` run directory (needed by the VNC and the PNC)"
    )
    _add_partial(d)
    d.add_argument(
        "--loop",
        metavar="NAME",
        help="the velocity loop (default dhp: the checkpoint's VNC), any name as for velocity-test",
    )
    d.add_argument("--path", help="cosine|eq29, decaying_sine|eq30, right_turn, or FILE.csv of x,y waypoints")
    d.add_argument(
        "--posture",
        metavar="NAME",
        help="posture controller (default pnc): pnc, fuzzy, pure_pursuit, kanayama, posture_mpc, a registered name "
        "or an entry point package.module:factory / file.py:factory",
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


def _reproduce(sub) -> None:
    """`wmr reproduce`: the paper's section 4 into one run directory, or over seeds."""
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
    r.add_argument("--resume", metavar="RUN_DIR", help="with --seeds: finish an interrupted multi-seed run in RUN_DIR")


def _compare(sub) -> None:
    """`wmr compare`: every controller on the same tests; its learners, its selection and its other modes (--merge,
    --designs) in helpers of their own."""
    c = sub.add_parser(
        "compare",
        help="DHP against PI, computed torque, LQR, MPC, SAC, PPO, pure pursuit, Kanayama, fuzzy: one table",
        description="Every velocity loop × eqs. (27)/(28) and every posture controller (with the DHP loop, "
        "the best classic loop, LQR and MPC) × every path, same seed and plant; metrics.json, report.md, figures.",
    )
    _add_common(c)
    c.add_argument("--checkpoint", metavar="RUN_DIR", help="use this `wmr train` run's DHP (default: train one)")
    _add_partial(c)
    c.add_argument("--cycles", type=int, help="DHP training cycles when no --checkpoint (default 500)")
    _compare_learners(c)
    _compare_selection(c)
    _compare_modes(c)
    c.add_argument(
        "--quick",
        action="store_true",
        help="a smoke run: 5 DHP cycles, a 2x2 tuning grid, one SAC and one PPO seed of 300 steps, and on each "
        "path every posture controller behind the first loop and the first posture controller in front of every "
        "loop rather than every pair (checks the plumbing)",
    )


def _compare_learners(c) -> None:
    """`wmr compare`: the learners trained beside DHP (SAC, PPO, the VNC's option sets) and their processes."""
    c.add_argument("--sac-steps", type=int, dest="sac_steps", help="SAC steps per seed (default 30000; 0: no SAC)")
    c.add_argument(
        "--sac-path-steps",
        type=int,
        dest="sac_path_steps",
        help="SAC steps on WMR-Path-v0 as a posture controller (default 30000; 0: leave it out)",
    )
    c.add_argument(
        "--ppo-path-steps",
        type=int,
        dest="ppo_path_steps",
        help="PPO steps on WMR-Path-v0 as a posture controller (default 200000; 0: leave it out)",
    )
    c.add_argument("--sac-seeds", type=int, dest="sac_seeds", help="SAC seeds (default 3)")
    c.add_argument("--sac-setup", choices=("tuned", "defaults"), dest="sac_setup", help="SAC setup (default tuned)")
    c.add_argument("--ppo-steps", type=int, dest="ppo_steps", help="PPO steps per seed (default 150000; 0: no PPO)")
    c.add_argument("--ppo-seeds", type=int, dest="ppo_seeds", help="PPO seeds (default 3)")
    c.add_argument("--ppo-setup", choices=("tuned", "defaults"), dest="ppo_setup", help="PPO setup (default tuned)")
    c.add_argument(
        "--dhp-variants",
        dest="dhp_variants",
        metavar="LIST",
        help="the VNC's option sets trained beside DHP, rows dhp_<name> (preview,memory,effort,plus,fast; "
        "default plus; '' none)",
    )
    c.add_argument("--workers", type=int, help="processes for the SAC and PPO seeds (default: one per core)")


def _compare_selection(c) -> None:
    """`wmr compare`: which controllers it runs (--controllers, --add) and which loops drive the paths."""
    c.add_argument(
        "--controllers",
        metavar="LIST",
        help="only these controllers (velocity loops and posture controllers, comma-separated; built-in names, "
        "registered names or entry points package.module:factory): the drive tables pair each posture controller "
        "with the listed loops among dhp, the best classic, lqr, mpc and every loop not built in",
    )
    c.add_argument(
        "--add",
        metavar="LIST",
        help="the default controllers plus these (e.g. --add my_pkg.loops:make_smc,my_pkg.paths:make_stanley); an "
        "added velocity loop also drives behind every posture controller",
    )
    c.add_argument(
        "--drive-loops",
        dest="drive_loops",
        metavar="LIST",
        help="the velocity loops behind the posture controllers in the drive tables (default: dhp, the best classic "
        "loop, lqr, mpc among the comparison's loops, and every loop not built in); each must be one of its loops",
    )


def _compare_modes(c) -> None:
    """`wmr compare`'s other modes: --merge finished comparisons, or the adaptive-critic designs × seeds."""
    c.add_argument(
        "--merge",
        nargs="+",
        metavar="RUN_DIR",
        help="instead: join earlier comparisons (their table.csv) into one report in --out",
    )
    c.add_argument(
        "--designs",
        nargs="?",
        const="all",
        metavar="LIST",
        help="instead: the adaptive-critic designs (dhp,hdp,gdhp,adhdp,idhp; default all; <design>_plus: with "
        "preview and memory; dhp_<variant>: DHP with a named option set, e.g. dhp_quick) × --seeds, each with its "
        "tuned rates: steps to each level, RMS and settled errors, "
        "torque rate, divergences, 95%% CIs",
    )
    c.add_argument("--seeds", metavar="LIST", help="with --designs: the seeds ('0-9', '0,2,5'; default 0-9)")
    c.add_argument(
        "--design-rates",
        choices=("tuned", "settings"),
        dest="design_rates",
        help="with --designs: each design's tuned α, β (default) or the [vnc] settings' for all",
    )
    c.add_argument("--resume", metavar="RUN_DIR", help="with --designs: finish an interrupted designs comparison")


def _sweep(sub) -> None:
    """`wmr sweep`: a mismatch study's cells, locally or on Ray."""
    s = sub.add_parser(
        "sweep",
        help="sim-to-model mismatch study: every cell of a sweep file (sweeps/*.toml)",
        description="Run a sweep file's cells (axis value × controller × experiment × seed) on local processes "
        "or Ray; results.parquet/.csv, per-effect figures, report.md. Interrupted sweeps resume with --resume.",
    )
    g = s.add_mutually_exclusive_group(required=True)
    g.add_argument(
        "--config", metavar="SWEEP", help="a sweep file, or an example sweep by name (atlas, friction, payload, ...)"
    )
    g.add_argument("--resume", metavar="SWEEP_DIR", help="finish an interrupted sweep; finished cells are kept")
    s.add_argument("--out", metavar="DIR", help="sweep directory (default runs/sweep-<name>-<UTC time>)")
    s.add_argument("--workers", type=int, help="parallel workers (default: one per core)")
    s.add_argument("--backend", choices=("local", "ray"), default="local", help="local processes or Ray tasks")
    s.add_argument("--ray-address", dest="ray_address", help="a Ray cluster to join (default: start a local Ray)")
    s.add_argument("--quiet", action="store_true", help="no progress output")


def _view(sub) -> None:
    """`wmr view`: serve runs' recordings to the Rerun web viewer."""
    w = sub.add_parser(
        "view",
        help="serve runs' recordings in the Rerun web viewer and print the URL to open",
        description="Serve RUN_DIR/recording.rrd (or an .rrd file) to Rerun's web viewer over HTTP, with a gRPC "
        "server holding the recording; prints the URL to open in a browser. Several runs are served as one "
        "recording, each under its run directory's name, on the shared timelines (step, sim_time), with a first "
        "tab that overlays them. Both listen on 127.0.0.1 (this host "
        "only) unless --bind says otherwise; ports in use are refused. The recording is verified first: one cut "
        "short (a run killed while writing it, a partial copy) or otherwise damaged is refused with exit 2 unless "
        "--allow-damaged. The server stops with `wmr view`, however that ends (Ctrl-C, SIGTERM, kill -9).",
    )
    w.add_argument("run", metavar="RUN_DIR", nargs="+", help="run directories (their recording.rrd) or .rrd files")
    w.add_argument("--port", type=int, default=9090, help="the web viewer's HTTP port (default 9090)")
    w.add_argument("--grpc-port", type=int, default=9876, dest="grpc_port", help="the gRPC port (default 9876)")
    w.add_argument(
        "--bind",
        metavar="ADDR",
        default="127.0.0.1",
        help="the IP address both ports listen on (default 127.0.0.1: this host only; 0.0.0.0 or :: for every "
        "interface, which lets anyone who can reach this host read the recording)",
    )
    w.add_argument(
        "--allow-damaged",
        action="store_true",
        dest="allow_damaged",
        help="serve a recording that fails verification (truncated or damaged) anyway, with a warning: the viewer "
        "shows what can be read of it",
    )
    w.add_argument("--seconds", type=float, help="serve this long, then exit (default: until Ctrl-C)")


def _bench(sub) -> None:
    """`wmr bench`: the per-control-step cost of the loops."""
    b = sub.add_parser(
        "bench",
        help="per-control-step cost: plant, +VNC acting, +VNC learning, autonomous drive",
        description="Time the control loops in one process; prints JSON with the ratios.",
    )
    b.add_argument("--steps", type=int, default=1000, help="control steps per measurement (default 1000)")
    b.add_argument("--repeats", type=int, default=5, help="repeats; the median is reported (default 5)")
    b.add_argument("--out", metavar="DIR", help="also write metrics.json and report.md there (for `wmr report`)")


def _lq_check(sub) -> None:
    """`wmr lq-check`: every design on the linear-quadratic task against its Riccati solution."""
    q = sub.add_parser(
        "lq-check",
        help="every adaptive-critic design on the linear-quadratic task, against its Riccati solution",
        description="Train each design on the nominal model linearised at an operating point with a quadratic "
        "utility and a torque penalty, whose optimum (the Riccati solution) is known; report each critic's and "
        "action's error beside its networks' floor (wmr_sim/studies/lq.py).",
    )
    q.add_argument("--designs", help="comma-separated designs (default: dhp,idhp,gdhp,hdp,adhdp)")
    q.add_argument("--episodes", type=int, help="training episodes per design (default 2000)")
    q.add_argument("--seed", type=int, help="seed (default 0)")
    q.add_argument("--out", metavar="DIR", help="the run directory (default runs/lq-check-<time>)")
    q.add_argument("--quiet", action="store_true", help="no progress lines")


def _report(sub) -> None:
    """`wmr report`: results pages from run directories."""
    p = sub.add_parser(
        "report",
        help="results pages from run directories, each stating the command and version that made it",
        description="Write one Markdown page per run directory (its report.md and figures, headed by the command, "
        "wmr version, commit, machine and date of its run.json) into --into, with an index; --readme fills the "
        "README's reproduction table from a `wmr reproduce` run.",
    )
    p.add_argument("runs", nargs="*", metavar="RUN_DIR", help="finished run directories (one per page)")
    p.add_argument("--into", metavar="DIR", default="docs/results", help="the pages' folder (default docs/results)")
    p.add_argument(
        "--readme", metavar="FILE", help="fill FILE's reproduction table from the (one) `wmr reproduce` run given"
    )


def _plot(sub) -> None:
    """`wmr plot`: runs of one kind drawn over each other."""
    p = sub.add_parser(
        "plot",
        help="overlay runs of one kind (velocity-test, drive, train) in one PNG, labelled by what differs",
        description="Draw runs of one kind over each other: velocity-test runs' v and ω with the reference, drive "
        "runs' paths with the reference path, train runs' learning curves. Each run is labelled by the settings that "
        "differ between the runs' config.toml (e.g. plant.mismatches=['delay']), its folder's name where none do. "
        "Runs of different kinds are refused (exit 2) (wmr_sim/studies/plot.py).",
    )
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="two or more run directories of one kind")
    p.add_argument("--out", metavar="FILE.png", required=True, help="the PNG to write (replaced if it exists)")


def _model_card(sub) -> None:
    """`wmr model-card`: the plant as MuJoCo computes it beside the controllers' nominal model."""
    c = sub.add_parser(
        "model-card",
        help="the robot file's Table 1 parameters as MuJoCo computes them, beside the controllers' nominal model",
        description="Compile [plant] model (default the shipped robot) with the [plant] settings and mismatches, and "
        "print its model card: each Table 1 symbol (mc, mw, d, Ic, Iw, Im, r, b, l; m, I, M11, M22), the casters, "
        "friction, torque limit and timestep as MuJoCo computes them, beside what the controllers assume ([model]) "
        "and the difference in %. Writes no run directory (wmr_sim/plant/card.py).",
    )
    c.add_argument("--config", metavar="FILE.toml", help="settings file ([plant] model, [plant.names], [model])")
    c.add_argument("--json", action="store_true", help='one JSON object {"plant": {...}, "nominal": {...}}')


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="wmr",
        description="DHP adaptive-critic motion control of a wheeled mobile robot (Lin & Yang 2008) on MuJoCo.",
    )
    parser.add_argument("--version", action="version", version=f"wmr {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    _train(sub)
    _velocity_test(sub)
    _drive(sub)
    _reproduce(sub)
    _compare(sub)
    _sweep(sub)
    _view(sub)
    _bench(sub)
    _lq_check(sub)
    _report(sub)
    _plot(sub)
    _model_card(sub)
    return parser
