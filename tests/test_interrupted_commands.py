"""A long command (every seed of the reproduction, the designs comparison) stopped at a random point resumes to
the uninterrupted run's every number (its own file: the suite's workers run it beside tests/test_interrupts.py)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest
from test_interrupts import _interrupt_at_a_random_point, _metrics

pytestmark = pytest.mark.slow  # whole commands in subprocesses


@pytest.mark.parametrize(
    ("command", "sig"),
    [
        (["reproduce", "--seeds", "0-1", "--cycles", "6", "--no-rerun", "--workers", "2"], signal.SIGTERM),
        (["compare", "--designs", "dhp,hdp", "--seeds", "0-1", "--cycles", "6"], signal.SIGINT),
    ],
    ids=["reproduce-seeds", "compare-designs"],
)
def test_a_long_command_interrupted_anywhere_resumes_to_the_same_result(tmp_path, command, sig):
    """Stopped at a random point (a share of an uninterrupted run's time), the command exits 130 naming --resume,
    and ``--resume`` ends with every number of the uninterrupted run (wall times aside)."""
    common = [*command, "--plant", "nominal", "--quiet"]
    t0 = time.monotonic()
    ref = subprocess.run(
        [sys.executable, "-m", "wmr_sim", *common, "--out", "ref"], cwd=tmp_path, capture_output=True, text=True
    )
    ref_wall = time.monotonic() - t0
    assert ref.returncode == 0, ref.stderr
    rc, err, delay = _interrupt_at_a_random_point([*common, "--out", "cut"], tmp_path, ref_wall, sig)
    where = f"interrupted after {delay:.1f} s of {ref_wall:.1f} s"
    # It finished first (the reference paid numba's first compile; a slow machine's start-up): nothing to resume.
    # A signal that lands after the work, as the interpreter shuts down, meets the default action (Python restores
    # it at finalisation: -sig) or an uncaught KeyboardInterrupt (-SIGINT), with every file already written.
    finished_first = rc in (0, -sig, -signal.SIGINT) and (tmp_path / "cut" / "metrics.json").is_file()
    if not finished_first:
        # 130, or — seen once under load, after the message was printed, cause not found — the death by SIGINT
        # during the interpreter's shutdown, which a shell reports as the same $? = 130
        assert rc in (130, -signal.SIGINT), f"{where}: {err}"
        if "before anything finished" in err:  # stopped before its first job: removed, so the same command reruns
            assert not (tmp_path / "cut").exists(), where
            again = [*common, "--out", "cut"]
        else:
            assert "--resume" in err, f"{where}: {err}"
            again = [command[0], "--resume", "cut", "--quiet"]
        resumed = subprocess.run(
            [sys.executable, "-m", "wmr_sim", *again], cwd=tmp_path, capture_output=True, text=True
        )
        assert resumed.returncode == 0, f"{where}: {resumed.stderr}"
    assert _metrics(tmp_path / "cut") == _metrics(tmp_path / "ref"), where
    per_job = sorted((tmp_path / "ref").glob("*/**/metrics.json"))  # each seed's, each design × seed's
    assert per_job
    for sub in per_job:
        rel = sub.relative_to(tmp_path / "ref").parent
        assert _metrics(tmp_path / "cut" / rel) == _metrics(sub.parent), f"{where}: {rel}"
