"""The `wmr train` and `wmr velocity-test` commands: run directories, metrics, checkpoints, bad input."""

import json
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from wmr_sim.cli.main import main
from wmr_sim.io import runs


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "train"
    rc = main(
        [
            "train",
            "--plant",
            "nominal",
            "--cycles",
            "4",
            "--checkpoint-every",
            "2",
            "--seed",
            "3",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert rc == 0
    return out


def test_train_writes_the_run_directory(trained):
    m = json.loads((trained / "metrics.json").read_text())
    assert len(m["train.rms_v_by_cycle"]) == 4 and len(m["train.rms_w_by_cycle"]) == 4
    assert m["train.rms_v_by_cycle"][-1] < m["train.rms_v_by_cycle"][0]
    np.testing.assert_allclose([m["train.floor_rms_v"], m["train.floor_rms_w"]], [0.00435, 0.02361], rtol=2e-3)
    assert m["timing.train_wall_s"] > 0
    cfg = tomllib.loads((trained / "config.toml").read_text())
    assert cfg["train"]["cycles"] == 4 and cfg["train"]["seed"] == 3 and cfg["train"]["plant"] == "nominal"
    assert cfg["vnc"]["alpha"] == 0.8 and cfg["plant"]["dt"] == 0.02
    state, meta = runs.load_checkpoint(trained)
    assert meta["format"] == runs.CHECKPOINT_FORMAT and meta["cycles_done"] == 4
    assert state["action.W1"].shape == (10, 5)
    traj = np.load(trained / "trajectories.npz", allow_pickle=False)
    assert traj["cycle4.R_true"].shape == (1000, 2)


def test_velocity_test_learning_and_frozen(trained, tmp_path):
    out_l, out_f = tmp_path / "learn", tmp_path / "frozen"
    assert main(["velocity-test", "--checkpoint", str(trained), "--out", str(out_l), "--quiet"]) == 0
    assert main(["velocity-test", "--checkpoint", str(trained), "--frozen", "--out", str(out_f), "--quiet"]) == 0
    ml = json.loads((out_l / "metrics.json").read_text())
    mf = json.loads((out_f / "metrics.json").read_text())
    for key in ("rms_v", "rms_w", "rms_v_settled", "rms_w_settled", "floor_rms_v", "floor_rms_w"):
        assert np.isfinite(ml[f"velocity_test.{key}"]) and np.isfinite(mf[f"velocity_test.{key}"])
    assert ml["velocity_test.learning"] is True and mf["velocity_test.learning"] is False
    assert ml["velocity_test.rms_v"] != mf["velocity_test.rms_v"]
    # eq. (28) floor: the one jump (0.6 → 1.0 at i = 601) dominates
    assert 0.01 < ml["velocity_test.floor_rms_v"] < 0.02
    assert ml["velocity_test.rms_v_settled"] <= ml["velocity_test.rms_v"]


def _run_cli(*args):
    return subprocess.run([sys.executable, "-m", "wmr_sim", *args], capture_output=True, text=True, timeout=120)


def test_bad_input_exits_2_from_the_process(tmp_path):
    """The process's own exit status and message (`python -m wmr_sim`): every other bad-input case runs in-process,
    through the same `main`, in tests/test_bad_input.py (unknown TOML keys, a non-empty --out left untouched, a
    corrupt checkpoint, argparse's refusals)."""
    r = _run_cli("train", "--cycles", "0", "--out", str(tmp_path / "o"))
    assert r.returncode == 2, r.stderr
    assert "train.cycles" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "o").exists()


def test_help_lists_exactly_the_commands_and_each_has_help(capsys):
    from wmr_sim.cli.commands import COMMANDS

    r = _run_cli("--help")
    assert r.returncode == 0
    # argparse lists each command at the start of an indented line under "COMMAND"
    section = r.stdout.split("COMMAND\n", 1)[1]
    listed = [ln.split()[0] for ln in section.splitlines() if ln.startswith("    ") and not ln.startswith("     ")]
    assert sorted(listed) == sorted(COMMANDS)
    for name in COMMANDS:  # in-process: the same parser
        with pytest.raises(SystemExit) as exc:
            main([name, "--help"])
        assert exc.value.code == 0 and f"usage: wmr {name}" in capsys.readouterr().out, name


def test_bench_prints_the_four_costs_and_ratios(capsys, tmp_path):
    run = tmp_path / "bench"
    assert main(["bench", "--steps", "20", "--repeats", "1", "--out", str(run)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert json.loads((run / "metrics.json").read_text()) == out  # --out: the same numbers, and a report
    report = (run / "report.md").read_text()
    assert report.startswith("# Control-step cost")
    row = out["batched"]["mujoco"]["batched"]["64"]  # the batched table is the run's numbers
    assert f"| {row['per_core_ratio']:.2f}× ({row['steps_per_s']:.0f}) |" in report.split("MuJoCo (one MjData each)")[1]
    assert json.loads((run / "run.json").read_text())["made_by"]["argv"][0] == "bench"
    assert main(["report", str(run), "--into", str(tmp_path / "docs")]) == 0
    assert "Made by `wmr bench --steps 20" in (tmp_path / "docs" / "bench-steps-20-repeats-1.md").read_text()
    assert set(out["us_per_step"]) == {"a_plant", "b_plant_vnc_acting", "c_plant_vnc_learning", "d_autonomous_drive"}
    assert all(v > 0 for v in out["us_per_step"].values())
    assert out["ratio_c_over_a"] > 0 and out["supervised_drive_500_cycles_s"] > 0
    assert main(["bench", "--steps", "0"]) == 2


@pytest.mark.slow
def test_train_with_the_dhp_plus_settings_then_velocity_test_shows_it(tmp_path):
    """`wmr train --config configs/dhp-plus.toml` then `wmr velocity-test --checkpoint RUN`: the run trains DHP with
    preview and memory, and the test, with no settings file, runs that controller (its options from the
    checkpoint; the preview fed from the commands known ahead)."""
    from pathlib import Path

    cfg = Path(__file__).resolve().parent.parent / "configs" / "dhp-plus.toml"
    run = tmp_path / "plus"
    args = ["train", "--config", str(cfg), "--plant", "nominal", "--cycles", "4", "--out", str(run), "--quiet"]
    assert main(args) == 0
    _, meta = runs.load_checkpoint(run)
    assert meta["vnc"]["preview"] and meta["vnc"]["memory"]
    state, _ = runs.load_checkpoint(run)
    assert state["action.W1"].shape == (10, 1 + 8) and state["critic.W2"].shape == (4, 11)
    out = tmp_path / "vt"
    assert main(["velocity-test", "--checkpoint", str(run), "--plant", "nominal", "--out", str(out), "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert np.isfinite(m["velocity_test.rms_v"]) and m["velocity_test.rms_v"] < 0.2


def test_bench_times_a_learner_that_diverges_on_the_replay_to_the_end():
    """The learning-alone replay does not answer the torques, so a fast learner can diverge in it (`wmr bench` at
    its defaults stopped there): the loop puts it back to its first state and still times every step."""
    import numpy as np
    from wmr_sim.controllers.protocols import DivergenceError

    from wmr_sim.studies.bench import _loop_vnc_alone

    class Diverging:
        def __init__(self):
            self.acts, self.loads = 0, []

        def load_state_dict(self, state):
            self.loads.append(state)

        def act(self, R, Rd):
            self.acts += 1
            if self.acts % 4 == 0:
                raise DivergenceError("critic target", 1.0e4)
            return (0.0, 0.0)

    vnc = Diverging()
    _loop_vnc_alone(vnc, {"first": True}, np.zeros((3, 2)), np.zeros((5, 2)), 10)
    assert vnc.acts == 10 and vnc.loads == [{"first": True}] * 3  # the call's start, then after steps 4 and 8
