"""`wmr compare`: every controller × experiment key, the report's tables, the figures."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import drive_keys_missing

from wmr_sim.cli.main import main
from wmr_sim.studies.compare import LEARNED_METRICS, POSTURES, drive_pairs, levels_reached
from wmr_sim.tasks.metrics import torque_rate_rms
from wmr_sim.tasks.rows import DRIVE_EXPERIMENTS, VELOCITY_EXPERIMENTS, VELOCITY_METRICS

pytestmark = pytest.mark.slow  # a whole command per module (tens of seconds)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare") / "c"
    rc = main(["compare", "--quick", "--out", str(out), "--quiet", "--no-rerun"])
    return rc, out


def test_quick_compare_writes_every_key(run):
    rc, out = run
    assert rc == 0
    m = json.loads((out / "metrics.json").read_text())
    best = m["comparison.best_classic_velocity_loop"]
    assert best in ("pi", "computed_torque")
    missing = []
    for exp in VELOCITY_EXPERIMENTS:
        for ctrl in (
            "dhp",
            "dhp_frozen",
            "dhp_plus",
            "pi",
            "computed_torque",
            "lqr",
            "mpc",
            "mpc_preview",
            "sac",
            "ppo",
        ):
            learned = ctrl in ("dhp", "dhp_frozen", "dhp_plus", "sac", "ppo")
            keys = list(VELOCITY_METRICS) + (list(LEARNED_METRICS) if learned else [])
            missing += [f"comparison.{exp}.{ctrl}.{k}" for k in keys if f"comparison.{exp}.{ctrl}.{k}" not in m]
    # --quick drives the cross of the drive matrix (every posture behind DHP, the PNC in front of every loop); the
    # whole product is checked on the reproduction (tests/test_reproduce.py)
    postures = (*POSTURES, "sac", "ppo")  # SAC and PPO on WMR-Path-v0 as posture controllers
    loops = ("dhp", best, "lqr", "mpc")
    pairs = [(p, "dhp") for p in postures] + [("pnc", lp) for lp in loops[1:]]
    assert drive_pairs(list(postures), list(loops), quick=True) == pairs
    missing += drive_keys_missing(m, pairs)
    assert not missing, missing
    assert not any(f"comparison.cosine.{p}+{lp}.rms_cross_track_m" in m for p in postures[1:] for lp in loops[1:])
    # the classic loops track the training pattern far below the one-step-lag floor (they see R_d's change)
    assert m["comparison.eq27.computed_torque.rms_v"] < 0.0044
    assert m["comparison.eq28.sac.training_steps"] == 300
    assert m["comparison.eq28.ppo.training_steps"] == 300
    assert m["comparison.eq28.dhp.training_steps"] == 5 * 1000
    assert m["comparison.eq28.dhp_plus.training_steps"] == 5 * 1000  # the VNC's options, trained as DHP
    for ctrl in ("pi", "computed_torque"):
        assert math.isfinite(m[f"comparison.eq28.{ctrl}.rms_v"])
        assert m[f"comparison.eq28.{ctrl}.peak_torque_nm"] <= 40.0 + 1e-9


def test_quick_compare_writes_the_report_and_a_figure_per_experiment(run):
    _, out = run
    text = (out / "report.md").read_text()
    for title in ("Eq. (27)", "Eq. (28)", "Eq. (29)", "Right turn, no arc-line", "arc-line γ", "Eq. (30)"):
        assert title in text, title
    assert (
        "| sac |" in text
        and "| ppo |" in text
        and "| kanayama+dhp |" in text
        and "| pnc+mpc " in text  # quick mode's PNC may fail a row (judged on the truth): its note follows the name
        and "| posture_mpc+dhp |" in text
        and "Steps (and training wall seconds)" in text
    )
    for exp in (*VELOCITY_EXPERIMENTS, *DRIVE_EXPERIMENTS):
        assert (out / "figures" / f"compare_{exp}.png").read_bytes()[:8] == PNG_MAGIC
    assert (out / "sac" / "actor_seed0.npz").is_file()
    assert (out / "ppo" / "actor_seed0.npz").is_file()
    assert (out / "dhp" / "checkpoint" / "vnc.npz").is_file()
    assert (out / "dhp_plus" / "checkpoint" / "vnc.npz").is_file() and "| dhp_plus |" in text


def test_drive_pairs_are_the_product_or_its_cross():
    assert drive_pairs(["a", "b"], ["x", "y", "z"]) == [
        ("a", "x"),
        ("a", "y"),
        ("a", "z"),
        ("b", "x"),
        ("b", "y"),
        ("b", "z"),
    ]
    assert drive_pairs(["a", "b"], ["x", "y", "z"], quick=True) == [("a", "x"), ("b", "x"), ("a", "y"), ("a", "z")]
    assert drive_pairs([], ["x"], quick=True) == [] and drive_pairs(["a"], [], quick=True) == []


def test_levels_and_torque_rate():
    hist = [(1000, 1.0, 0.2), (2000, 2.0, 0.04), (3000, 3.0, 0.015)]
    got = levels_reached(hist, (0.05, 0.02, 0.01))
    assert [g["steps"] for g in got] == [2000, 3000, None]
    assert got[0]["wall_s"] == 2.0 and got[2]["wall_s"] is None
    tau = np.array([[0.0, 0.0], [1.0, -1.0], [1.0, -1.0]])
    assert torque_rate_rms(tau) == pytest.approx(math.sqrt(0.5))


def test_bad_compare_settings_exit_2(tmp_path, capsys):
    assert main(["compare", "--sac-steps", "-1", "--out", str(tmp_path / "x"), "--quiet"]) == 2
    assert "compare.sac_steps" in capsys.readouterr().err
    assert main(["compare", "--workers", "-3", "--out", str(tmp_path / "y"), "--quiet"]) == 2
    assert main(["compare", "--dhp-variants", "preview,foresight", "--out", str(tmp_path / "z"), "--quiet"]) == 2
    assert "compare.dhp_variants" in capsys.readouterr().err and not (tmp_path / "z").exists()
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()
