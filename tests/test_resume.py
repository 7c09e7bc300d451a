"""Interruption and resume: SIGINT during `wmr train`, then `--resume`, bit for bit against an uninterrupted run."""

import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from wmr_sim.cli.main import main
from wmr_sim.io import runs

CYCLES = 6
ARGS = ["--cycles", str(CYCLES), "--seed", "4", "--checkpoint-every", "100", "--no-rerun"]


def _weights(run) -> dict:
    state, meta = runs.load_checkpoint(run)
    keys = [k for k in state if k.startswith(("action.", "critic.", "shadow_critic.")) or k == "n_updates"]
    with np.load(run / "checkpoint" / "pnc.npz", allow_pickle=False) as npz:
        pnc = {f"pnc.{k}": npz[k] for k in npz.files if k != "__meta__"}
    return {**{k: state[k] for k in keys}, **pnc, "cycles_done": meta["cycles_done"]}


def _interrupted_train(args, out, marker: str, sig=signal.SIGINT, env=None):
    """`wmr train ARGS --out OUT` in a child process, sent `sig` when its progress prints `marker`; returns
    (return code, stderr)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "wmr_sim", "train", *args, "--out", str(out)],
        stderr=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    for line in proc.stderr:  # progress: one line per cycle when stderr is not a terminal
        if marker in line:
            proc.send_signal(sig)
            break
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("r") / "full"
    assert main(["train", *ARGS, "--out", str(out), "--quiet"]) == 0
    return out


@pytest.mark.slow  # trains and resumes whole runs (seconds each)
def test_sigint_then_resume_is_bit_identical(tmp_path, uninterrupted):
    out = tmp_path / "part"
    rc, err = _interrupted_train(ARGS, out, f"2/{CYCLES}")
    assert rc == 130, err
    assert "--resume" in err and "Traceback" not in err
    partial = json.loads((out / "metrics.json").read_text())
    done = partial["train.cycles_done"]
    assert 2 <= done < CYCLES and partial["interrupted_after_cycle"] == done
    assert runs.load_checkpoint(out)[1]["cycles_done"] == done

    assert main(["train", "--resume", str(out), "--quiet", "--no-rerun"]) == 0
    a, b = _weights(uninterrupted), _weights(out)
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    ma = json.loads((uninterrupted / "metrics.json").read_text())
    mb = json.loads((out / "metrics.json").read_text())
    assert ma["train.rms_v_by_cycle"] == mb["train.rms_v_by_cycle"]
    assert ma["train.rms_w_by_cycle"] == mb["train.rms_w_by_cycle"]
    assert ma["pnc.heldout_rms_v"] == mb["pnc.heldout_rms_v"]
    ta = np.load(uninterrupted / "trajectories.npz")
    tb = np.load(out / "trajectories.npz")
    assert sorted(ta.files) == sorted(tb.files)
    assert all(np.array_equal(ta[k], tb[k]) for k in ta.files)


@pytest.mark.slow
def test_resume_refuses_changed_settings_and_non_runs(tmp_path, uninterrupted):
    r = subprocess.run(
        [sys.executable, "-m", "wmr_sim", "train", "--resume", str(uninterrupted), "--seed", "1"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "--seed" in r.stderr
    r = subprocess.run(
        [sys.executable, "-m", "wmr_sim", "train", "--resume", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "not a `wmr train` run directory" in r.stderr


@pytest.mark.slow
def test_sigterm_also_checkpoints(tmp_path):
    out = tmp_path / "term"
    rc, err = _interrupted_train(
        ARGS, out, f"1/{CYCLES}", sig=signal.SIGTERM, env={**os.environ, "PYTHONUNBUFFERED": "1"}
    )
    assert rc == 130, err
    assert runs.load_checkpoint(out)[1]["cycles_done"] >= 1


@pytest.mark.slow  # trains and resumes whole runs (seconds each)
def test_dhp_plus_resumes_bit_identically(tmp_path):
    """The VNC with preview and memory (configs/dhp-plus.toml): interrupted after cycle 2, resumed, the same
    weights as an uninterrupted run (its memory and previous torque start afresh every cycle)."""
    from pathlib import Path

    cfg = str(Path(__file__).resolve().parent.parent / "configs" / "dhp-plus.toml")
    # MuJoCo, 8 cycles: on the nominal plant the run can end before the parent has read "2/8" under load
    args = ["--config", cfg, "--cycles", "8", "--seed", "1", "--checkpoint-every", "100", "--no-rerun"]
    full = tmp_path / "full"
    assert main(["train", *args, "--out", str(full), "--quiet"]) == 0
    out = tmp_path / "part"
    rc, err = _interrupted_train(args, out, "2/8")
    assert rc == 130, err
    assert main(["train", "--resume", str(out), "--quiet", "--no-rerun"]) == 0
    a, b = runs.load_checkpoint(full)[0], runs.load_checkpoint(out)[0]
    assert a["action.W1"].shape == (10, 9)
    for k in ("action.W1", "action.W2", "shadow_critic.W1", "critic.W2", "n_updates"):
        assert np.array_equal(a[k], b[k]), k
