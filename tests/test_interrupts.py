"""Interrupts and faults of whole commands, as a user meets them: SIGTERM stops every command like Ctrl-C and says
what it kept; an interrupted video never truncates a finished file; a sweep's workers stop with it (SIGTERM) and
die with it (kill -9); a training killed before its first checkpoint resumes (starts over) instead of blocking."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from wmr_sim.cli.main import main
from wmr_sim.io import runs

pytestmark = pytest.mark.slow  # whole commands in subprocesses


def _wmr(*args, cwd):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(
        [sys.executable, "-m", "wmr_sim", *args],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _children(pid: int) -> set[int]:
    out = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        f = task / "children"
        if f.is_file():
            out |= {int(x) for x in f.read_text().split()}
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.split(")")[-1].split()[0] != "Z"  # a zombie has ended


def _wait_for(cond, timeout: float) -> bool:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if cond():
            return True
        time.sleep(0.1)
    return cond()


def test_sigterm_during_a_video_keeps_the_finished_file_and_blocks_nothing(tmp_path):
    video = tmp_path / "smc.mp4"
    video.write_bytes(b"a finished video")
    p = _wmr("velocity-test", "--loop", "lqr", "--out", "v", "--quiet", "--video", str(video), "--force", cwd=tmp_path)
    assert _wait_for(lambda: any(tmp_path.glob(".smc.unfinished.mp4")), 60), p.communicate()
    time.sleep(1.0)  # frames are being written
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "interrupted" in err and "removed, so the same command can run again" in err
    assert video.read_bytes() == b"a finished video"  # untouched
    assert not list(tmp_path.glob(".smc.unfinished*")) and not (tmp_path / "v").exists()


def test_a_finished_video_is_refused_without_force(tmp_path, capsys):
    video = tmp_path / "x.mp4"
    video.write_bytes(b"keep me")
    assert main(["velocity-test", "--loop", "lqr", "--out", str(tmp_path / "v"), "--video", str(video), "--quiet"]) == 2
    assert "--force" in capsys.readouterr().err and video.read_bytes() == b"keep me"


SLOW_SWEEP = """
[sweep]
name = "slow"
controllers = ["dhp"]
experiments = ["eq28"]
seeds = [0, 1]
train_cycles = 2000
[base.train]
plant = "nominal"
"""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_sweeps_workers_stop_with_it(tmp_path, sig):
    """SIGTERM: the sweep stops its trainings now (not after them) and says how to resume; kill -9: its workers end
    themselves (no orphans)."""
    (tmp_path / "slow.toml").write_text(SLOW_SWEEP)
    p = _wmr("sweep", "--config", "slow.toml", "--out", "s", "--workers", "2", cwd=tmp_path)
    assert _wait_for(lambda: len(_children(p.pid)) >= 2 and (tmp_path / "s" / "trained").is_dir(), 120)
    time.sleep(2.0)  # the workers are training
    workers = _children(p.pid)
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert _wait_for(lambda: not any(_alive(w) for w in workers), 10), "worker processes outlived the sweep"
    if sig == signal.SIGTERM:
        assert p.returncode == 130 and "wmr sweep --resume" in err, err
    else:
        assert p.returncode == -9


def test_a_training_killed_before_its_first_checkpoint_resumes(tmp_path):
    """kill -9 before the first checkpoint leaves the settings only: --resume starts over with them."""
    good = tmp_path / "good"
    assert main(["train", "--plant", "nominal", "--cycles", "2", "--out", str(good), "--quiet", "--no-rerun"]) == 0
    killed = tmp_path / "killed"
    killed.mkdir()
    shutil.copy(good / runs.MARKER, killed / runs.MARKER)  # what its claim wrote
    shutil.copy(good / "config.toml", killed / "config.toml")
    (killed / ".recording.rrd.tmp").write_bytes(b"RRF2")  # a recording cut short
    (killed / "notes.txt").write_text("mine")  # a file of the user's, beside the run's
    assert main(["train", "--resume", str(killed), "--quiet", "--no-rerun"]) == 0
    assert (killed / "checkpoint").is_dir() and (killed / "metrics.json").is_file()
    assert (killed / "notes.txt").read_text() == "mine"  # starting over removes the run's own files only
    assert not (killed / ".recording.rrd.tmp").exists()
    import json

    a, b = (json.loads((d / "metrics.json").read_text())["train.rms_v_by_cycle"] for d in (good, killed))
    assert a == b  # the same training, bit for bit


def _without_timing(d: dict) -> dict:
    return {k: v for k, v in d.items() if not k.startswith("timing.") and "wall" not in k}


def _metrics(d: Path) -> dict:
    import json

    return _without_timing(json.loads((d / "metrics.json").read_text()))


def _interrupt_at_a_random_point(args, cwd, ref_wall: float, sig) -> tuple[int, str, float]:
    import random

    seed = time.time_ns() % 10_000
    delay = random.Random(seed).uniform(0.2, 0.8) * ref_wall
    p = _wmr(*args, cwd=cwd)
    time.sleep(delay)
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    return p.returncode, err, delay


RESUMABLE_SWEEP = """
[sweep]
name = "cut"
controllers = ["dhp", "pi", "lqr"]
experiments = ["eq28", "cosine"]
seeds = [0]
train_cycles = 6
tuning = "quick"
[base.train]
plant = "nominal"
[[axis]]
field = "plant.wheel_damping"
values = [0.02, 0.5]
"""


def _rows(d: Path) -> list[dict]:
    import csv

    with open(d / "results.csv", newline="") as fh:
        return sorted(({k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(fh)), key=str)


def test_a_sweep_interrupted_anywhere_resumes_to_the_same_rows(tmp_path):
    (tmp_path / "cut.toml").write_text(RESUMABLE_SWEEP)
    common = ["sweep", "--config", "cut.toml", "--workers", "2", "--quiet"]
    t0 = time.monotonic()
    ref = subprocess.run([sys.executable, "-m", "wmr_sim", *common, "--out", "ref"], cwd=tmp_path, capture_output=True)
    ref_wall = time.monotonic() - t0
    assert ref.returncode == 0, ref.stderr
    rc, err, delay = _interrupt_at_a_random_point([*common, "--out", "cut"], tmp_path, ref_wall, signal.SIGTERM)
    where = f"interrupted after {delay:.1f} s of {ref_wall:.1f} s"
    if rc not in (0, -signal.SIGTERM, -signal.SIGINT):  # else it finished first (see above): every row is there
        assert rc == 130 and "wmr sweep --resume" in err, f"{where}: {err}"
        resumed = subprocess.run(
            [sys.executable, "-m", "wmr_sim", "sweep", "--resume", "cut", "--quiet"], cwd=tmp_path, capture_output=True
        )
        assert resumed.returncode == 0, f"{where}: {resumed.stderr}"
    assert _rows(tmp_path / "cut") == _rows(tmp_path / "ref"), where


@pytest.mark.parametrize("where", ["_settings", "_new_out"])
def test_an_interrupt_while_a_command_starts_up_says_it_can_simply_run_again(tmp_path, monkeypatch, capsys, where):
    """Ctrl-C before the command's own handler is in place (reading its settings, claiming its directory): exit 130,
    nothing left behind, and the words that say the same command can run again (not a checkpoint it never wrote)."""
    import wmr_sim.cli.commands as cli

    real = getattr(cli, where)

    def interrupted(*a, **k):
        if where == "_new_out":
            real(*a, **k)  # the directory is claimed, then the interrupt lands
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, where, interrupted)
    out = tmp_path / "d"
    args = ["compare", "--designs", "dhp", "--seeds", "0", "--cycles", "1", "--out", str(out), "--quiet"]
    assert main(args) == 130
    err = capsys.readouterr().err
    assert "before anything finished" in err and "same command can run again" in err, err
    assert not out.exists()
