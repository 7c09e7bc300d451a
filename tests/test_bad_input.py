"""Bad input across the commands: exit status 2, a message naming the field, no traceback, nothing written."""

import json
import math
import shutil

import numpy as np
import pytest
from conftest import cli

from wmr_sim.cli.main import main
from wmr_sim.io import runs


def _run(args, capsys):
    code, _, err = cli(args, capsys)
    return code, err


def _snapshot(path):
    return sorted((p.relative_to(path).as_posix(), p.stat().st_size, p.stat().st_mtime_ns) for p in path.rglob("*"))


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("good") / "train"
    assert main(["train", "--plant", "nominal", "--cycles", "2", "--out", str(out), "--quiet", "--no-rerun"]) == 0
    return out


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_bytes(text) if isinstance(text, bytes) else p.write_text(text)
    return str(p)


def _bad_checkpoint(tmp_path, run_dir, how):
    bad = tmp_path / f"ck_{how}"
    shutil.copytree(run_dir, bad)
    ck = bad / "checkpoint" / runs.CHECKPOINT_FILE
    if how == "truncated":
        ck.write_bytes(ck.read_bytes()[:100])
    elif how == "garbage":
        ck.write_bytes(b"not a zip file at all")
    elif how == "version":
        state, meta = runs.load_checkpoint(bad)
        meta["format"] = 99
        arrays = dict(state)
        arrays["__meta__"] = np.array(json.dumps(meta))
        runs.save_npz(ck, arrays)
    elif how == "shape":
        state, meta = runs.load_checkpoint(bad)
        state["action.W1"] = np.zeros((3, 5))
        runs.save_checkpoint(bad, state, {k: v for k, v in meta.items() if k != "format"})
    elif how == "missing":
        ck.unlink()
    return str(bad)


# (arguments, a piece of the message). {tmp} is the test's folder, {run} a good training run.
CASES = [
    (["train", "--cycles", "0"], "train.cycles"),
    (["train", "--cycles", "-3"], "train.cycles"),
    (["train", "--cycles", "abc"], "--cycles"),
    (["train", "--seed", "-1"], "train.seed"),
    (["train", "--checkpoint-every", "0"], "train.checkpoint_every"),
    (["train", "--plant", "moon"], "--plant"),
    (["train", "--model-b", "triple"], "--model-b"),
    (["train", "--feedback", "gps"], "--feedback"),
    (["train", "--config", "{tmp}/nope.toml"], "not found"),
    (["train", "--config", "@notoml"], "not valid TOML"),
    (["train", "--config", "@unknown_key"], "vnc.alpah"),
    (["train", "--config", "@unknown_table"], "unknown settings table"),
    (["train", "--config", "@dt_not_multiple"], "not a whole multiple"),
    (["train", "--config", "@nan_friction"], "floor_friction"),
    (["train", "--config", "@negative_damping"], "wheel_damping"),
    (["train", "--config", "@eta_range"], "VNCConfig.eta"),
    (["train", "--config", "@hidden_float"], "vnc.hidden_action"),
    (["train", "--config", "@string_for_float"], "vnc.alpha"),
    (["train", "--config", "@bool_for_int"], "train.cycles"),
    (["train", "--config", "@bad_frame"], "inverse.frame"),
    (["train", "--config", "@planner_range"], "PlannerConfig.d_max"),
    (["train", "--config", "@input_scale_len"], "input_scale"),
    (["train", "--out", "{run}"], "not empty"),
    (["velocity-test", "--checkpoint", "{tmp}/none"], "--checkpoint"),
    (["velocity-test", "--checkpoint", "!truncated"], "corrupt or truncated"),
    (["velocity-test", "--checkpoint", "!garbage"], "corrupt or truncated"),
    (["velocity-test", "--checkpoint", "!version"], "format version 99"),
    (["velocity-test", "--checkpoint", "!shape"], "action.W1"),
    (["velocity-test", "--checkpoint", "!missing"], "no checkpoint"),
    (["velocity-test", "--checkpoint", "{run}", "--pattern", "eq99"], "--pattern"),
    (["drive", "--checkpoint", "{run}", "--path", "nosuchpath"], "unknown path"),
    (["drive", "--checkpoint", "{run}", "--path", "{tmp}/missing.csv"], "not found"),
    (["drive", "--checkpoint", "{run}", "--start-offset", "1,2"], "--start-offset"),
    (["drive", "--checkpoint", "{run}", "--start-offset", "1e308,0,0"], "--start-offset: dx = 1e+308 m is outside"),
    (["drive", "--checkpoint", "{run}", "--start-offset", "0,-inf,0"], "--start-offset: dy = -inf is not finite"),
    (["drive", "--checkpoint", "{run}", "--start-offset", "0,0,nan"], "--start-offset: dtheta = nan is not finite"),
    (["drive", "--checkpoint", "{run}", "--start-offset", "-0.5,0,7"], "dtheta = 7 rad is outside the allowed range"),
    (["drive", "--checkpoint", "{run}", "--config", "@offset_far"], "drive.start_offset: dy = -20000 m is outside"),
    (["drive", "--checkpoint", "{run}", "--config", "@offset_nan"], "drive.start_offset entries must be finite"),
    (["drive", "--checkpoint", "{run}", "--config", "@offset_angle"], "drive.start_offset: dtheta = -4 rad"),
    (["drive", "--checkpoint", "{run}", "--config", "@offset_four"], "drive.start_offset must be three numbers"),
    (["drive", "--checkpoint", "{run}", "--arc-line", "-1"], "arc_gamma"),
    (["drive", "--checkpoint", "{run}", "--posture", "joystick"], "--posture"),
    (["train", "--resume", "{run}", "--cycles", "9"], "--cycles"),
    (["reproduce", "--cycles", "0"], "train.cycles"),
    (["reproduce", "--seeds", "9-1"], "--seeds"),
    (["reproduce", "--config", "@eta_range"], "VNCConfig.eta"),
    (["compare", "--checkpoint", "{tmp}/none"], "--checkpoint"),
    (["compare", "--sac-setup", "best"], "--sac-setup"),
    (["compare", "--ppo-setup", "best"], "--ppo-setup"),
    (["compare", "--ppo-steps", "-1"], "compare.ppo_steps"),
    (["compare", "--ppo-path-steps", "-1"], "compare.ppo_path_steps"),
    (["compare", "--designs", "dhp,qdhp"], "qdhp"),
    (["compare", "--designs", "--design-rates", "best"], "--design-rates"),
    (["compare", "--seeds", "0-2"], "--designs"),
    (["sweep", "--config", "{tmp}/nope.toml"], "sweep file not found"),
    (["sweep", "--config", "@notoml"], "not valid TOML"),
    (["view", "{tmp}/none"], "no recording at"),
    (["lq-check", "--designs", "dhp,xdhp"], "unknown ['xdhp']"),
    (["lq-check", "--episodes", "0"], "LQSettings.episodes must be an integer >= 1"),
    (["lq-check", "--seed", "-1"], "LQSettings.seed must be an integer >= 0"),
    (["report", "--into", "{tmp}/d"], "give the run directories"),
    (["report", "{tmp}/none", "--into", "{tmp}/d"], "is not a run directory"),
    (["report", "{tmp}", "--into", "{tmp}/d"], "is not a finished run directory (no report.md, no metrics.json)"),
    (["report", "{run}", "--into", "{tmp}/d", "--readme", "{tmp}/none.md"], "none.md"),
    (["plot", "{run}", "{tmp}/none", "--out", "{tmp}/x.png"], "is not a run directory"),
    (["plot", "{run}", "--out", "{tmp}/x.png"], "give two or more run directories"),
    (["train", "--config", "@latin1"], "not UTF-8 text (byte 13"),
    (["sweep", "--config", "@latin1"], "not UTF-8 text"),
    (["sweep", "--config", "@sweep_training_axis"], "'vnc.hidden_action' cannot be an axis"),
    (["sweep", "--config", "@sweep_cycles_axis"], "[sweep] train_cycles"),
    (["sweep", "--config", "@sweep_too_many"], "max_cells = 20000"),
    (["sweep", "--config", "@sweep_repeat"], "controllers repeat"),
    (["compare", "--designs", "dhp,dhp"], "--designs repeats 'dhp'"),
    (["compare", "--designs", "dhp", "--seeds", "0,1,0"], "repeats 0"),
    (["compare", "--dhp-variants", "plus,plus"], "compare.dhp_variants repeats 'plus'"),
    (["compare", "--controllers", "lqr,lqr"], "'lqr' is given twice"),
    (["compare", "--controllers", "stanley"], "unknown controller 'stanley'"),
    (["compare", "--controllers", "lqr", "--add", "pi"], "not both"),
    (["compare", "--controllers", "lqr,kanayama", "--drive-loops", "mpc"], "--drive-loops"),
    (["compare", "--merge", "{tmp}"], "holds no table.csv"),
    (["velocity-test", "--loop", "kanayama"], "not a velocity loop"),
    (["velocity-test", "--loop", "no_such_mod:f"], "cannot import"),
    (["velocity-test"], "give --checkpoint"),
    (["velocity-test", "--loop", "lqr", "--frozen"], "--frozen"),
    (["velocity-test", "--loop", "lqr", "--pattern", "{tmp}/none.csv"], "no such file"),
    (["velocity-test", "--loop", "lqr", "--pattern", "@nan.csv"], "line 3, column w_d: nan is not finite"),
    (["velocity-test", "--loop", "lqr", "--pattern", "@huge.csv"], "line 2, column v_d: 1e+308 m/s is outside"),
    (["velocity-test", "--loop", "lqr", "--pattern", "@times.csv"], "line 3, column t: 0 s is not after line 2's"),
    (["velocity-test", "--loop", "lqr", "--video", "/proc/wmr-test.mp4"], "cannot write into '/proc'"),
    (["drive", "--loop", "lqr", "--posture", "pnc"], "give --checkpoint"),
    (["view", "@notrrd.rrd"], "not a Rerun recording"),
    (["model-card", "--config", "@robot_missing"], "no_such_robot.xml"),
    (["model-card", "--config", "@model_mass"], "model.mc must be a number in [0.1, 10000] kg"),
]

CONFIGS = {
    "notoml": "this is = = not toml [",
    "unknown_key": "[vnc]\nalpah = 0.3\n",
    "unknown_table": "[vcn]\nalpha = 0.3\n",
    "dt_not_multiple": "[plant]\ndt = 0.015\n",
    "nan_friction": "[plant]\nfloor_friction = nan\n",
    "negative_damping": "[plant]\nwheel_damping = -0.5\n",
    "eta_range": "[vnc]\neta = 1.5\n",
    "hidden_float": "[vnc]\nhidden_action = 10.5\n",
    "string_for_float": '[vnc]\nalpha = "fast"\n',
    "bool_for_int": "[train]\ncycles = true\n",
    "bad_frame": '[inverse]\nframe = "polar"\n',
    "planner_range": "[planner]\nd_max = 5.0\n",
    "input_scale_len": "[vnc]\ninput_scale = [1.0, 2.0]\n",
    "latin1": b"[plant]\n# fri\xe7tion\nfloor_friction = 0.8\n",  # saved as Latin-1, not UTF-8
    "sweep_training_axis": '[sweep]\ncontrollers = ["dhp"]\n[[axis]]\nfield = "vnc.hidden_action"\nvalues = [5, 20]\n',
    "sweep_cycles_axis": '[sweep]\ncontrollers = ["dhp"]\n[[axis]]\nfield = "train.cycles"\nvalues = [5, 20]\n',
    "sweep_too_many": '[sweep]\ncontrollers = ["lqr"]\n[[axis]]\nfield = "plant.slope"\nrange = [0.0, 0.1]\n'
    "count = 30000\n",
    "sweep_repeat": '[sweep]\ncontrollers = ["lqr", "lqr"]\n',
    "notrrd.rrd": "this is not a recording",
    "offset_far": "[drive]\nstart_offset = [0.0, -20000.0, 0.0]\n",
    "offset_nan": "[drive]\nstart_offset = [0.0, nan, 0.0]\n",
    "offset_angle": "[drive]\nstart_offset = [0.0, 0.0, -4.0]\n",
    "offset_four": "[drive]\nstart_offset = [0.0, 0.0, 0.0, 0.0]\n",
    "nan.csv": "v_d,w_d\n0.1,0\n0.1,nan\n",
    "huge.csv": "0.1,0\n1e308,0\n",
    "times.csv": "t,v_d,w_d\n0,0.1,0\n0,0.2,0\n",
    "robot_missing": '[plant]\nmodel = "no_such_robot.xml"\n',
    "model_mass": "[model]\nmc = -1.0\n",
}


def test_every_command_and_every_settings_table_has_bad_input_cases():
    from wmr_sim.cli.commands import COMMANDS
    from wmr_sim.settings import SECTIONS

    assert {args[0] for args, _ in CASES} == set(COMMANDS) - {"bench"}  # bench's: tests/test_cli.py
    texts = [t for t in CONFIGS.values() if isinstance(t, str) and t.startswith("[")]
    tables = {text.split("]")[0].lstrip("[") for text in texts}
    assert {"train", "plant", "vnc", "inverse", "planner"} <= tables & set(SECTIONS)
    assert tables - set(SECTIONS) == {"vcn", "sweep"}  # the one misspelt table, refused by name; sweep files


@pytest.mark.parametrize("args, needle", CASES, ids=[" ".join(a)[:60] for a, _ in CASES])
def test_bad_input_is_refused_cleanly(args, needle, tmp_path, run_dir, capsys):
    before = _snapshot(run_dir)
    resolved = []
    for a in args:
        if a.startswith("@"):
            name = a[1:] if a.endswith((".rrd", ".csv")) else "bad.toml"
            a = _write(tmp_path, name, CONFIGS[a[1:]])
        elif a.startswith("!"):
            a = _bad_checkpoint(tmp_path, run_dir, a[1:])
        resolved.append(a.replace("{tmp}", str(tmp_path)).replace("{run}", str(run_dir)))
    out = tmp_path / "out"
    writes = resolved[0] not in ("view", "report", "plot", "model-card")  # no run directory, no --out or --quiet
    if writes and "--out" not in resolved and "--resume" not in resolved:
        resolved += ["--out", str(out)]
    listing = sorted(p.name for p in tmp_path.iterdir())
    code, err = _run(resolved + (["--quiet"] if writes else []), capsys)
    assert code == 2, err
    assert needle in err, err
    assert "Traceback" not in err
    assert not out.exists()  # nothing written
    assert sorted(p.name for p in tmp_path.iterdir()) == listing
    assert _snapshot(run_dir) == before  # the good run is untouched


def test_injected_nan_mid_training_stops_cleanly_keeping_the_last_checkpoint(tmp_path, capsys, monkeypatch):
    from wmr_sim.tasks.nominal_plant import NominalPlant

    real = NominalPlant.encoder_velocity
    calls = {"n": 0}

    def faulty(self):
        calls["n"] += 1
        v, w = real(self)
        return (float("nan"), w) if calls["n"] == 2500 else (v, w)  # cycle 3, step 500

    monkeypatch.setattr(NominalPlant, "encoder_velocity", faulty)
    out = tmp_path / "nan"
    code, err = _run(
        [
            "train",
            "--plant",
            "nominal",
            "--cycles",
            "5",
            "--checkpoint-every",
            "2",
            "--out",
            str(out),
            "--quiet",
            "--no-rerun",
        ],
        capsys,
    )
    assert code == 1, err
    assert "cycle 3" in err and "step 50" in err and "Traceback" not in err
    state, meta = runs.load_checkpoint(out)  # the cycle-2 checkpoint, whole
    assert meta["cycles_done"] == 2 and np.isfinite(state["action.W1"]).all()
    m = json.loads((out / "metrics.json").read_text())
    assert "diverged" in m["error"] and m["train.cycles_done"] == 2


def test_retries_halve_the_learning_rates_from_the_last_checkpoint(tmp_path, capsys):
    import tomllib

    cfg = _write(tmp_path, "hot.toml", "[vnc]\nalpha = 80.0\nbeta = 5.0\nmax_weight = 20.0\n")
    out = tmp_path / "hot"
    code, err = _run(
        [
            "train",
            "--plant",
            "nominal",
            "--cycles",
            "3",
            "--config",
            cfg,
            "--retries",
            "2",
            "--out",
            str(out),
            "--quiet",
            "--no-rerun",
        ],
        capsys,
    )
    assert err.count("retry ") == 2, err
    assert "retry 1/2" in err and "alpha = 40" in err and "retry 2/2" in err and "alpha = 20" in err
    vnc = tomllib.loads((out / "config.toml").read_text())["vnc"]
    assert vnc["alpha"] == 20.0 and vnc["beta"] == 1.25  # what the last attempt ran with
    if code == 0:  # the halved rates may have rescued it; then the run is complete
        assert json.loads((out / "metrics.json").read_text())["train.retries_used"] == 2
    else:
        assert code == 1 and "diverged" in err


# a start offset → the piece of the message refusing it (None: accepted)
OFFSETS = [
    ((1e4, -1e4, math.pi), None),  # the bounds themselves
    ((-1e4, 1e4, -math.pi), None),
    ((0.5, 0, 0), None),
    ((1e4 + 0.01, 0, 0), "dx = 10000 m is outside the allowed range [-10000, 10000] m"),
    ((0, -1e308, 0), "dy = -1e+308 m is outside the allowed range [-10000, 10000] m"),
    ((0, 0, math.pi + 1e-9), "dtheta = 3.14159 rad is outside the allowed range [-3.14159, 3.14159] rad"),
    ((0, 0, 2 * math.pi), "(6.28319 rad is 0 rad)"),
    ((math.inf, 0, 0), "dx = inf is not finite"),
    ((0, math.nan, 0), "dy = nan is not finite"),
    ((True, 0, 0), "must be three numbers dx,dy,dtheta"),
    ((0, 0), "must be three numbers dx,dy,dtheta (finite; dx, dy within ±10000 m, dtheta within [-pi, pi] rad)"),
    (5, "must be three numbers"),
    (("a", 0, 0), "must be three numbers"),
]


@pytest.mark.parametrize("offset, needle", OFFSETS, ids=[repr(o)[:40] for o, _ in OFFSETS])
def test_a_start_offset_is_finite_and_within_the_extent_of_a_path(offset, needle):
    """drive.start_offset (settings file, DriveSettings) and --start-offset share one check: finite, dx and dy
    within a path's extent (`wmr_sim.tasks.paths.MAX_COORD`), dtheta within [-pi, pi]."""
    from wmr_sim.settings import ConfigError, DriveSettings, check_start_offset

    if needle is None:
        assert DriveSettings(start_offset=offset).start_offset == offset
        return
    for name, make in (
        ("drive.start_offset", lambda: DriveSettings(start_offset=offset)),
        ("--start-offset", lambda: check_start_offset(offset, "--start-offset")),
    ):
        with pytest.raises(ConfigError) as exc:
            make()
        assert str(exc.value).startswith(name) and needle in str(exc.value), str(exc.value)
