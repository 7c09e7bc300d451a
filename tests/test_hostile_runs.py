"""Hostile inputs against run directories and episodes (the third reliability round): a resume never deletes what
is not ours, two processes never write one run, a full disk leaves a run resumable or gone, a finished run is left
as it is, a partial or non-finite checkpoint is refused by name, what a controller is handed is read-only, what it
returns is checked, and no controller can hang a command past the wall-clock limit."""

from __future__ import annotations

import contextlib
import json
import multiprocessing as mp
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import quick_only

from wmr_sim.cli.main import main
from wmr_sim.io import runs
from wmr_sim.settings import build, dump_toml, load_toml

TINY = ["--plant", "nominal", "--quiet", "--no-rerun"]


def _tree(d: Path) -> dict[str, bytes]:
    """Every file under `d` (relative name → content): what a refused command must leave byte for byte."""
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """A finished 2-cycle training on the nominal plant (seconds)."""
    d = tmp_path_factory.mktemp("trained") / "run"
    assert main(["train", "--cycles", "2", "--out", str(d), *TINY]) == 0
    return d


def _user_files(d: Path, kind: str) -> None:
    """A user's folder holding a valid config.toml beside files of theirs, of several kinds."""
    if kind == "file":
        (d / "thesis.tex").write_text("years of work")
    elif kind == "folder":
        (d / "data").mkdir()
        (d / "data" / "log.csv").write_text("1,2\n")
    elif kind == "named-like-ours":
        (d / "recording.rrd").write_bytes(b"RRF2 the user's own")
        (d / "checkpoint").mkdir()
        (d / "checkpoint" / "notes.txt").write_text("not a checkpoint")


@pytest.mark.parametrize("kind", ["file", "folder", "named-like-ours", "a-run-copied-without-its-marker"])
def test_resume_of_a_folder_that_is_not_ours_deletes_nothing(tmp_path, trained, kind, capsys):
    import shutil

    d = tmp_path / "users"
    if kind == "a-run-copied-without-its-marker":  # a checkpoint, metrics and all: still not proven ours
        shutil.copytree(trained, d)
        (d / runs.MARKER).unlink()
        _stopped_at_in_place(d, 5)
    else:
        d.mkdir()
        (d / "config.toml").write_bytes((trained / "config.toml").read_bytes())
        _user_files(d, kind)
    before = _tree(d)
    assert main(["train", "--resume", str(d), "--quiet", "--no-rerun"]) == 2
    assert _tree(d) == before
    assert "error" in capsys.readouterr().err


def test_clearing_refuses_a_folder_without_our_marker(tmp_path):
    d = tmp_path / "x"
    d.mkdir()
    (d / "f").write_text("keep")
    with pytest.raises(runs.RunDirError, match=r"\.wmr-run"):
        runs.clear_own_dir(d)
    with pytest.raises(runs.RunDirError, match=r"\.wmr-run"):
        runs.remove_run_files(d)
    assert (d / "f").read_text() == "keep"
    empty = tmp_path / "empty"  # stopped between its mkdir and its marker: nothing to lose
    empty.mkdir()
    runs.clear_own_dir(empty)
    assert not empty.exists()
    ours = runs.prepare_out_dir(tmp_path / "ours")
    runs.write_text(ours / "metrics.json", "{}")
    runs.clear_own_dir(ours)
    assert not ours.exists()


def _hold(path: str, ready, done) -> None:
    runs.lock_run(path)
    ready.set()
    done.wait(60)


@contextlib.contextmanager
def _held(path: Path):
    """`path` locked by another process (as a run being written or resumed holds it) until the block ends."""
    ctx = mp.get_context("spawn")
    ready, done = ctx.Event(), ctx.Event()
    p = ctx.Process(target=_hold, args=(str(path), ready, done))
    p.start()
    try:
        assert ready.wait(60)
        yield
    finally:
        done.set()
        p.join(60)


@pytest.mark.parametrize(
    "argv",
    [
        ["train", "--resume", "{d}"],
        ["reproduce", "--resume", "{d}"],
        ["compare", "--resume", "{d}"],
        ["sweep", "--resume", "{d}"],
    ],
    ids=lambda a: a[0],
)
def test_a_run_another_process_writes_is_refused_at_once(tmp_path, trained, argv, capsys):
    import shutil

    d = tmp_path / "run"
    shutil.copytree(trained, d)
    before = _tree(d)
    with _held(d):
        t0 = time.monotonic()
        code = main([a.format(d=d) for a in argv] + ["--quiet"])
        took = time.monotonic() - t0
    assert code == 2 and took < 10
    assert "in use by another wmr process" in capsys.readouterr().err
    assert _tree(d) == before


def test_a_finished_run_resumed_is_left_as_it_is(tmp_path, trained, capsys):
    import shutil

    d = tmp_path / "run"
    shutil.copytree(trained, d)
    before = _tree(d)
    assert main(["train", "--resume", str(d), "--quiet"]) == 0  # the default sink: a recording would be replaced
    assert _tree(d) == before
    assert "left as it is" in capsys.readouterr().err


def _stopped_at(trained: Path, d: Path, cycles: int) -> None:
    """A copy of `trained` whose config asks for `cycles`: a training stopped before its end, as an interrupted one
    is (its metrics say so)."""
    import shutil

    shutil.copytree(trained, d)
    _stopped_at_in_place(d, cycles)


def _stopped_at_in_place(d: Path, cycles: int) -> None:
    raw = load_toml(d / "config.toml")
    raw["train"]["cycles"] = cycles
    (d / "config.toml").write_text(dump_toml(raw))
    m = json.loads((d / "metrics.json").read_text())
    m["interrupted_after_cycle"] = m["train.cycles_done"]
    (d / "metrics.json").write_text(json.dumps(m))


@pytest.mark.parametrize(
    "argv",
    [
        ["velocity-test", "--checkpoint", "{d}", "--frozen", "--pattern", "eq27"],
        ["drive", "--checkpoint", "{d}", "--path", "cosine", "--posture", "kanayama", "--loop", "dhp_frozen"],
    ],
    ids=lambda a: a[0],
)
@pytest.mark.parametrize("settings", ["with", "without"])
def test_a_partial_checkpoint_is_refused_unless_asked_for(tmp_path, trained, argv, settings, capsys):
    d = tmp_path / "partial"
    _stopped_at(trained, d, 7)
    if settings == "without":  # its config.toml lost: its metrics still tell that it stopped
        (d / "config.toml").unlink()
    args = [a.format(d=d) for a in argv] + TINY
    assert main([*args, "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "stopped after cycle 2" in err and "--partial" in err
    assert not (tmp_path / "a").exists()
    main([*args, "--out", str(tmp_path / "b"), "--partial"])
    assert "--partial: using" in capsys.readouterr().err
    assert (tmp_path / "b" / "metrics.json").is_file()


@pytest.mark.parametrize("value", [np.inf, -np.inf, np.nan])
@pytest.mark.parametrize("array", ["action.W1", "critic.W2", "shadow_critic.W1", "linear.W1"])
def test_a_non_finite_checkpoint_array_is_refused_naming_file_and_array(tmp_path, trained, array, value, capsys):
    import shutil

    d = tmp_path / "bad"
    shutil.copytree(trained, d)
    name = runs.PNC_FILE if array.startswith("linear") else runs.CHECKPOINT_FILE
    state, meta = runs.load_checkpoint(d, name=name)
    state[array] = state[array].copy()
    state[array].flat[3] = value
    runs.save_checkpoint(d, state, {k: v for k, v in meta.items() if k != "format"}, name=name)
    with pytest.raises(runs.CheckpointError, match=rf"{name}.*{array!r}.*non-finite"):
        runs.load_checkpoint(d, name=name)
    argv = ["drive", "--checkpoint", str(d), "--path", "cosine", "--out", str(tmp_path / "o"), *TINY]
    assert main(argv) == 2  # the default posture is the PNC, the default loop the VNC: both files are read
    err = capsys.readouterr().err
    assert array in err and name in err and "Traceback" not in err


@pytest.mark.parametrize(
    "text", ["two\nlines", 'quote " and back\\slash', "tab\tbell\x07nul-less \x1f", "ünïcødé ✓", "'''", "[x]\n"]
)
def test_a_string_setting_with_control_characters_reads_back_as_itself(tmp_path, text):
    s = build({"controllers": {"pkg.mod:make": {"label": text, "list": [text, "x"]}}})
    (tmp_path / "config.toml").write_text(dump_toml(s.to_dict()), encoding="utf-8")
    assert build(load_toml(tmp_path / "config.toml")) == s


def test_a_run_whose_settings_hold_a_newline_can_be_resumed(tmp_path, capsys):
    cfg = tmp_path / "s.toml"
    cfg.write_text('[train]\ncycles = 2\n[controllers."mine:make"]\nnote = "line one\\nline two\\u0001"\n')
    d = tmp_path / "run"
    assert main(["train", "--config", str(cfg), "--out", str(d), *TINY]) == 0
    assert build(load_toml(d / "config.toml")).controllers["mine:make"]["note"] == "line one\nline two\x01"
    assert main(["train", "--resume", str(d), "--quiet", "--no-rerun"]) == 0


LOOPS = '''
import time
import numpy as np

class Writes:
    """Writes into what it is handed: the R_d it is to track, and its measurement."""
    def reset(self): pass
    def act(self, R, R_d):
        R_d[0] = R[0]
        R_d[1] = R[1]
        return (0.0, 0.0)

class Returns:
    def __init__(self, out): self.out = out
    def reset(self): pass
    def act(self, R, R_d): return self.out

class Sleeps:
    def reset(self): pass
    def act(self, R, R_d):
        time.sleep(3600)

class SwallowsAndSleeps:
    """Catches everything, the alarm too, and goes on sleeping a little each step."""
    def reset(self): pass
    def act(self, R, R_d):
        try:
            time.sleep(0.05)
        except BaseException:
            pass
        return (0.0, 0.0)

class Raises:
    def reset(self): pass
    def act(self, R, R_d): raise ZeroDivisionError("my bug")

class Exits:
    def reset(self): pass
    def act(self, R, R_d):
        import sys
        sys.exit(3)

class Diverges:
    def reset(self): pass
    def act(self, R, R_d):
        from wmr_sim.controllers.protocols import DivergenceError
        raise DivergenceError("my weights", float("inf"))

class PostureReturns:
    def __init__(self, out): self.out = out
    def reset(self, start): pass
    def command(self, pose, planned, ctx): return self.out

class PostureWrites:
    def reset(self, start): pass
    def command(self, pose, planned, ctx):
        planned[...] = 0.0
        return (0.1, 0.0)

OUTS = {"none": None, "string": "ab", "digits": "12", "short": (1.0,), "long": [1.0, 2.0, 3.0],
        "nan": (float("nan"), 0.0), "inf": np.array([0.0, np.inf]), "object": object()}

def make_writes(ctx): return Writes()
def make_sleeps(ctx): return Sleeps()
def make_swallows(ctx): return SwallowsAndSleeps()
def make_raises(ctx): return Raises()
def make_exits(ctx): return Exits()
def make_diverges(ctx): return Diverges()
def make_returns(ctx): return Returns(OUTS[ctx.options["out"]])
def make_posture_returns(ctx): return PostureReturns(OUTS[ctx.options["out"]])
make_posture_returns.kind = "posture"
def make_posture_writes(ctx): return PostureWrites()
make_posture_writes.kind = "posture"
'''


@pytest.fixture
def loops(tmp_path) -> Path:
    f = tmp_path / "hostile_loops.py"
    f.write_text(LOOPS)
    return f


def _settings_file(tmp_path: Path, body: str) -> Path:
    f = tmp_path / "s.toml"
    f.write_text(body)
    return f


def test_a_loop_that_writes_into_what_it_is_handed_cannot_score_itself(tmp_path, loops, capsys):
    code = main(["velocity-test", "--loop", f"{loops}:make_writes", "--out", str(tmp_path / "o"), *TINY])
    err = capsys.readouterr().err
    assert code == 1 and "read-only" in err and "Traceback" not in err
    assert "ZeroDivision" not in err and (tmp_path / "o" / "errors.log").is_file()
    assert not (tmp_path / "o" / "metrics.json").exists()  # no score at all, least of all 0.0000


def test_a_posture_controller_that_writes_into_the_plan_cannot_change_the_record(tmp_path, loops, capsys):
    argv = ["drive", "--loop", "pi", "--posture", f"{loops}:make_posture_writes", "--path", "cosine"]
    assert main([*argv, "--out", str(tmp_path / "o"), *TINY]) == 1
    assert "read-only" in capsys.readouterr().err


@pytest.mark.parametrize("out", ["none", "string", "digits", "short", "long", "nan", "inf", "object"])
def test_a_loop_returning_no_two_finite_torques_fails_cleanly(tmp_path, loops, out, capsys):
    cfg = _settings_file(tmp_path, f'[controllers."{loops}:make_returns"]\nout = "{out}"\n')
    argv = ["velocity-test", "--loop", f"{loops}:make_returns", "--config", str(cfg), "--out", str(tmp_path / "o")]
    assert main([*argv, *TINY]) == 1
    err = capsys.readouterr().err
    assert "the velocity loop returned" in err and "at step 1" in err and "two finite torques" in err
    assert "Traceback" not in err


@pytest.mark.parametrize("out", quick_only(["none", "string", "short", "nan", "inf"], ("nan",)))
def test_a_posture_controller_returning_no_two_finite_commands_fails_the_drive(tmp_path, loops, out, capsys):
    cfg = _settings_file(tmp_path, f'[controllers."{loops}:make_posture_returns"]\nout = "{out}"\n')
    argv = ["drive", "--loop", "pi", "--posture", f"{loops}:make_posture_returns", "--path", "cosine"]
    assert main([*argv, "--config", str(cfg), "--out", str(tmp_path / "o"), *TINY]) == 1
    err = capsys.readouterr().err
    assert "the posture controller returned" in err and "Traceback" not in err
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert m["drive.reached_end"] is False and "posture controller returned" in m["drive.failure"]


@pytest.mark.parametrize(
    "factory,says",
    [
        ("make_raises", "raised ZeroDivisionError: my bug"),
        ("make_exits", "raised SystemExit: 3"),
        ("make_diverges", "my weights"),
    ],
)
def test_a_loop_that_raises_or_diverges_fails_cleanly(tmp_path, loops, factory, says, capsys):
    argv = ["velocity-test", "--loop", f"{loops}:{factory}", "--out", str(tmp_path / "o"), *TINY]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert says in err and "Traceback" not in err


@pytest.mark.parametrize("body", ["import sys\nsys.exit(3)\n", "raise SystemExit\n", "import os\n1/0\n"])
@pytest.mark.parametrize("command", ["velocity-test", "drive"])
def test_a_module_that_exits_or_fails_as_it_is_imported_is_refused_by_name(tmp_path, body, command, capsys):
    f = tmp_path / "exits_at_import.py"
    f.write_text(body)
    argv = [command, "--loop", f"{f}:make", "--out", str(tmp_path / "o"), *TINY]
    assert main([*argv, *(["--posture", "kanayama", "--path", "cosine"] if command == "drive" else [])]) == 2
    err = capsys.readouterr().err
    assert "importing" in err and ("failed" in err or "called sys.exit" in err) and "Traceback" not in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("factory", quick_only(["make_sleeps", "make_swallows"], ("make_swallows",)))
def test_a_loop_that_hangs_times_out_at_the_limit(tmp_path, loops, factory, capsys):
    cfg = _settings_file(tmp_path, "[limits]\nepisode_s = 1.5\n")
    argv = ["velocity-test", "--loop", f"{loops}:{factory}", "--config", str(cfg), "--out", str(tmp_path / "o")]
    t0 = time.monotonic()
    assert main([*argv, *TINY]) == 1
    assert time.monotonic() - t0 < 20
    err = capsys.readouterr().err
    assert "timed out" in err and "1.5 s" in err and "limits.episode_s" in err


@pytest.mark.slow
def test_a_loop_that_catches_every_timeout_ends_its_process(tmp_path):
    f = tmp_path / "forever.py"
    f.write_text(
        "import time\nclass L:\n    def reset(self): pass\n    def act(self, R, R_d):\n        while True:\n"
        "            try:\n                time.sleep(1000)\n            except BaseException:\n                pass\n"
        "def make(ctx): return L()\n"
    )
    cfg = _settings_file(tmp_path, "[limits]\nepisode_s = 0.5\n")
    argv = ["velocity-test", "--loop", f"{f}:make", "--config", str(cfg), "--out", str(tmp_path / "o"), *TINY]
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "wmr_sim", *argv], capture_output=True, text=True, timeout=120)
    assert r.returncode == 124 and time.monotonic() - t0 < 60, r.stderr
    assert "caught every timeout" in r.stderr


def test_a_drive_that_hangs_fails_timed_out_and_keeps_its_row(tmp_path, loops, capsys):
    cfg = _settings_file(tmp_path, "[limits]\nepisode_s = 1.0\n")
    argv = ["drive", "--loop", f"{loops}:make_sleeps", "--posture", "kanayama", "--path", "cosine"]
    assert main([*argv, "--config", str(cfg), "--out", str(tmp_path / "o"), *TINY]) == 1
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert m["drive.reached_end"] is False and m["drive.failure"].startswith("timed out")


def test_the_wall_limit_is_checked_by_name():
    from wmr_sim.settings import ConfigError

    for bad in (-1.0, float("inf"), 2e6, True, "10"):
        with pytest.raises(ConfigError, match=r"limits\.episode_s"):
            build({"limits": {"episode_s": bad}})
    assert build({"limits": {"episode_s": 0}}).limits.episode_s == 0  # no limit


def test_an_out_that_cannot_be_made_is_refused_by_name(tmp_path, capsys, monkeypatch):
    (tmp_path / "afile").write_text("x")
    assert main(["train", "--cycles", "1", "--out", str(tmp_path / "afile" / "run"), *TINY]) == 2
    assert "cannot be made" in capsys.readouterr().err

    def denied(path, *a, **k):
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr(os, "mkdir", denied)
    assert main(["train", "--cycles", "1", "--out", str(tmp_path / "ro" / "run"), *TINY]) == 2
    assert "Permission denied" in capsys.readouterr().err


def test_resume_of_a_run_that_cannot_be_written_is_refused(tmp_path, trained, capsys, monkeypatch):
    import shutil

    d = tmp_path / "run"
    shutil.copytree(trained, d)
    _stopped_at(trained, tmp_path / "partial", 4)
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, mode, **k: False if Path(p) == tmp_path / "partial" else real(p, mode))
    before = _tree(tmp_path / "partial")
    assert main(["train", "--resume", str(tmp_path / "partial"), "--quiet", "--no-rerun"]) == 2
    assert "cannot be written" in capsys.readouterr().err
    assert _tree(tmp_path / "partial") == before


FULL_DISK = """
import resource, sys
from wmr_sim.cli.main import main
resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))
sys.exit(main(sys.argv[1:]))
"""


def _train_with_file_limit(limit: int, argv: list[str]) -> subprocess.CompletedProcess:
    """`wmr ARGV` with every file it writes limited to `limit` bytes (`ulimit -f`): a disk that fills up."""
    return subprocess.run(
        [sys.executable, "-c", FULL_DISK.format(limit=limit), *argv], capture_output=True, text=True, timeout=300
    )


@pytest.mark.slow
def test_a_full_disk_before_the_first_checkpoint_leaves_nothing(tmp_path):
    d = tmp_path / "run"
    r = _train_with_file_limit(16_000, ["train", "--cycles", "2", "--out", str(d), "--plant", "nominal", "--quiet"])
    assert r.returncode == 1, r.stderr
    assert "could not write" in r.stderr and "Traceback" not in r.stderr
    assert not d.exists()  # nothing finished: removed, so the same command runs again


@pytest.mark.slow
def test_a_full_disk_later_leaves_a_resumable_run(tmp_path):
    d = tmp_path / "run"
    argv = ["train", "--cycles", "4", "--checkpoint-every", "1", "--out", str(d), *TINY]
    ok = tmp_path / "ok"
    assert main([*argv[: -len(TINY) - 2], "--out", str(ok), *TINY]) == 0
    # the checkpoint grows a drive per cycle: the first ones fit, the last does not
    r = _train_with_file_limit((ok / "checkpoint" / runs.CHECKPOINT_FILE).stat().st_size - 1, argv)
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr and "its checkpoint holds cycle" in r.stderr
    done = runs.load_checkpoint(d)[1]["cycles_done"]
    assert (
        not (d / "metrics.json").exists()
        or json.loads((d / "metrics.json").read_text()).get("train.cycles_done", 0) <= done
    )  # nothing claims a cycle the checkpoint lacks
    assert not [p for p in d.rglob("*.tmp")]
    assert main(["train", "--resume", str(d), "--quiet", "--no-rerun"]) == 0
    a, b = (json.loads((x / "metrics.json").read_text())["train.rms_v_by_cycle"] for x in (ok, d))
    assert a == b  # resumed to the same training, bit for bit


def test_the_file_size_limit_is_an_error_not_a_signal():
    """Python ignores SIGXFSZ, so a write past `ulimit -f` fails with EFBIG (what the tests above rely on)."""
    r = subprocess.run(
        [
            sys.executable,
            "-c",
            "import resource;resource.setrlimit(resource.RLIMIT_FSIZE,(10,10));"
            "open('/dev/null','w');import os,tempfile;f=tempfile.TemporaryFile();\ntry:\n f.write(b'x'*100);f.flush()\n"
            "except OSError as e: print(e.errno)",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.stdout.strip() == "27", (r.stdout, r.stderr)
    assert resource.RLIMIT_FSIZE


@pytest.mark.slow
def test_in_compare_a_hanging_loop_fails_its_rows_timed_out_and_the_rest_run(tmp_path, loops, capsys):
    cfg = _settings_file(tmp_path, "[limits]\nepisode_s = 1.0\n")
    d = tmp_path / "o"
    argv = ["compare", "--quick", "--controllers", f"pi,{loops}:make_sleeps", "--config", str(cfg), "--out", str(d)]
    assert main([*argv, *TINY]) == 0
    import csv

    rows = list(csv.DictReader((d / "table.csv").open(encoding="utf-8")))
    hung = [r for r in rows if r["controller"].endswith("make_sleeps")]
    assert hung and all(r["failure"].startswith("timed out") for r in hung)
    assert all(r["failure"] == "" and float(r["rms_v"]) > 0 for r in rows if r["controller"] == "pi")


@pytest.mark.parametrize("limit", quick_only([4_000, 40_000], (4_000,)))
def test_a_velocity_test_on_a_full_disk_leaves_no_half_run(tmp_path, limit):
    d = tmp_path / "v"
    argv = ["velocity-test", "--loop", "pi", "--out", str(d), "--plant", "nominal", "--quiet", "--no-rerun"]
    r = _train_with_file_limit(limit, argv)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert not d.exists()  # removed: the same command runs again once there is room
