"""Claiming a run directory (wmr_sim/io/runs.py): of two runs started at the same moment with the same --out, or
with default names from the same timestamp, exactly one gets each directory; the other is refused (--out) or
takes the next name (`default_out`). The races here are real: separate processes released by one barrier."""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

import pytest

from wmr_sim.io import runs

ROUNDS = 50
FROZEN = datetime(2026, 12, 14, 17, 30, 0, 123456, tzinfo=UTC)


class _Frozen(datetime):
    """A clock stopped at FROZEN: every default_out gets the same timestamp."""

    @classmethod
    def now(cls, tz=None):
        return FROZEN


def _claimer(paths: list[str], barrier, results) -> None:
    """One claimer process: for each path, wait for the other, then claim it at the same moment."""
    for p in paths:
        barrier.wait()
        try:
            runs.prepare_out_dir(p)
            results.put((p, "won"))
        except runs.RunDirError as exc:
            results.put((p, str(exc)))


def _default_claimer(root: str, barrier, results) -> None:
    runs.datetime = _Frozen
    barrier.wait()
    results.put(str(runs.default_out("train", root)))


def _holder(path: str, ready, done) -> None:
    """Claim `path` and keep it (empty, as a run that has not written yet) until told to stop."""
    runs.prepare_out_dir(path)
    ready.set()
    done.wait(60)


def _race(target, args_for, n: int, expected: int) -> list:
    """Start `n` processes of `target`, released together by one barrier; the `expected` results they report."""
    ctx = mp.get_context("spawn")  # no fork of a process that may hold torch's or numba's threads
    barrier, results = ctx.Barrier(n), ctx.Queue()
    procs = [ctx.Process(target=target, args=(*args_for(i), barrier, results)) for i in range(n)]
    for p in procs:
        p.start()
    try:
        out = [results.get(timeout=120) for _ in range(expected)]
        for p in procs:
            p.join(60)
    finally:
        for p in procs:
            if p.is_alive():
                p.kill()
    assert [p.exitcode for p in procs] == [0] * n
    return out


def _one_winner_each(paths: list[Path], results: list) -> None:
    by_path: dict[str, list[str]] = {}
    for p, outcome in results:
        by_path.setdefault(p, []).append(outcome)
    assert sorted(by_path) == sorted(str(p) for p in paths)
    for p, outcomes in by_path.items():
        assert len(outcomes) == 2, (p, outcomes)
        assert outcomes.count("won") == 1, (p, outcomes)
        (lost,) = [o for o in outcomes if o != "won"]
        assert repr(p) in lost and "claimed by another run" in lost, lost
        assert Path(p).is_dir()


def test_two_processes_claiming_a_new_directory_exactly_one_wins(tmp_path):
    paths = [tmp_path / f"r{i}" / "out" for i in range(ROUNDS)]  # its parent is missing too
    _one_winner_each(paths, _race(_claimer, lambda i: ([str(p) for p in paths],), 2, 2 * ROUNDS))


def test_two_processes_claiming_an_existing_empty_directory_exactly_one_wins(tmp_path):
    paths = [tmp_path / f"r{i}" for i in range(ROUNDS)]
    for p in paths:
        p.mkdir()
    _one_winner_each(paths, _race(_claimer, lambda i: ([str(p) for p in paths],), 2, 2 * ROUNDS))
    assert all([e.name for e in p.iterdir()] == [runs.MARKER] for p in paths)  # a claim leaves only its marker


def test_a_claim_is_held_until_the_run_writes_and_leaves_only_its_marker(tmp_path):
    d = tmp_path / "out"
    assert runs.prepare_out_dir(d) == d and runs.claimed_by_this_process(d)
    assert [e.name for e in d.iterdir()] == [runs.MARKER] and runs.is_ours(d)
    assert runs.prepare_out_dir(d) == d  # this process's own claim, still empty: as before, no refusal
    runs.write_text(d / "config.toml", "")
    with pytest.raises(runs.RunDirError, match="not empty"):
        runs.prepare_out_dir(d)
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(runs.RunDirError, match="not a directory"):
        runs.prepare_out_dir(f)


@contextlib.contextmanager
def _held_by_another_process(d: Path):
    """`d` claimed by a spawned process (`_holder`) until the block ends; yields the process."""
    ctx = mp.get_context("spawn")
    ready, done = ctx.Event(), ctx.Event()
    holder = ctx.Process(target=_holder, args=(str(d), ready, done))
    holder.start()
    try:
        assert ready.wait(60)
        yield holder
    finally:
        done.set()
        holder.join(60)


def test_a_directory_another_process_holds_is_refused_and_is_not_ours(tmp_path):
    d = tmp_path / "held"
    with _held_by_another_process(d) as holder:
        runs.check_out_dir(d)  # empty: the early check passes, as it does for both racers
        assert not runs.claimed_by_this_process(d)
        with pytest.raises(runs.RunDirError, match="claimed by another run") as exc:
            runs.prepare_out_dir(d)
        assert repr(str(d)) in str(exc.value)
    assert holder.exitcode == 0
    # once its claimer has gone (without writing), the empty directory can be claimed again
    assert runs.prepare_out_dir(d) == d and runs.claimed_by_this_process(d)


def test_default_out_in_the_same_timestamp_gives_two_directories(tmp_path, monkeypatch):
    monkeypatch.setattr(runs, "datetime", _Frozen)
    a = runs.default_out("train", tmp_path)
    b = runs.default_out("train", tmp_path)
    assert a != b and a.is_dir() and b.is_dir()
    assert a.name == "train-20261214T173000123456Z" and b.name == f"{a.name}-2"
    assert runs.prepare_out_dir(a) == a  # the command's own claim: prepare_out_dir takes it as it is
    (tmp_path / f"{a.name}-3").write_text("a file where a directory would go")
    assert runs.default_out("train", tmp_path).name == f"{a.name}-4"


def test_default_out_racing_processes_get_distinct_directories(tmp_path):
    n = 4
    got = _race(_default_claimer, lambda i: (str(tmp_path),), n, n)
    base = "train-20261214T173000123456Z"
    assert sorted(Path(p).name for p in got) == sorted([base] + [f"{base}-{k}" for k in range(2, n + 1)])


WMR_TRAIN = ["train", "--plant", "nominal", "--cycles", "1", "--quiet", "--no-rerun", "--out"]
LAUNCH = """
import os, sys, time
import wmr_sim.cli.main, wmr_sim.studies.experiments  # the slow imports before the start, so both race at the claim
ready, start = sys.argv[1:3]
open(ready, "w").close()
while not os.path.exists(start):
    time.sleep(0.0005)
sys.argv = ["wmr", *sys.argv[3:]]
sys.exit(wmr_sim.cli.main.main())
"""


@pytest.mark.slow
def test_two_wmr_train_commands_with_the_same_out_one_runs_one_is_refused(tmp_path):
    out = tmp_path / "run"
    start = tmp_path / "start"
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    ready = [tmp_path / f"ready{i}" for i in range(2)]
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", LAUNCH, str(r), str(start), *WMR_TRAIN, str(out)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        for r in ready
    ]
    deadline = time.monotonic() + 120
    while not all(r.exists() for r in ready) and time.monotonic() < deadline:
        time.sleep(0.01)
    start.touch()
    done = [p.communicate(timeout=300) for p in procs]
    codes = sorted(p.returncode for p in procs)
    assert codes == [0, 2], done
    _, loser_err = done[[p.returncode for p in procs].index(2)]
    assert repr(str(out)) in loser_err and "Traceback" not in loser_err, loser_err
    assert "claimed by another run" in loser_err or "not empty" in loser_err, loser_err
    for name in ("config.toml", "metrics.json", "trajectories.npz", "checkpoint/vnc.npz", "checkpoint/pnc.npz"):
        assert (out / name).is_file(), name


@pytest.mark.slow
def test_the_refused_command_leaves_the_winners_directory_alone(tmp_path):
    from wmr_sim.cli.main import main

    d = tmp_path / "held"
    with _held_by_another_process(d):
        assert main([*WMR_TRAIN, str(d)]) == 2  # refused at the claim, after the early check passed
        assert d.is_dir()  # the winner (the holder) has not written yet: its directory must still be there
