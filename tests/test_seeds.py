"""`wmr reproduce --seeds`: every seed's reproduction in parallel processes, each claim over the seeds.

A 3-cycle run of two seeds checks the contracts (the `seeds.*` keys, the report table, the figures, one
run directory per seed, resume, bad input); the claims themselves need 500 cycles (README).
"""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest

from wmr_sim.cli.main import main
from wmr_sim.settings import ConfigError
from wmr_sim.studies import seeds
from wmr_sim.studies.reproduce import CLAIMS

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "text, expected",
    [("0-9", list(range(10))), ("3", [3]), ("0,2,5", [0, 2, 5]), ("0-2,7", [0, 1, 2, 7]), (" 4 - 5 ", [4, 5])],
)
def test_parse_seeds(text, expected):
    assert seeds.parse_seeds(text) == expected


@pytest.mark.parametrize("text", ["", "a", "3-1", "-1", "1,,2", "0-x", "1.5", "0-2,7,1", "3,3"])
def test_parse_seeds_rejects_bad_lists(text):
    with pytest.raises(ConfigError, match="--seeds"):
        seeds.parse_seeds(text)


def test_t_confidence_interval_hand_case():
    # n = 10, sd 1: half-width t(0.975, 9) / √10 = 2.2622 / 3.1623 = 0.7154
    x = np.arange(10.0)
    x = (x - x.mean()) / x.std(ddof=1) + 5.0
    mean, lo, hi = seeds.t_ci95(x)
    assert (
        mean == pytest.approx(5.0)
        and hi - mean == pytest.approx(0.7154, abs=1e-4)
        and mean - lo == pytest.approx(0.7154, abs=1e-4)
    )
    m1, lo1, hi1 = seeds.t_ci95([2.0])
    assert m1 == 2.0 and math.isnan(lo1) and math.isnan(hi1)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("seeds") / "r"
    rc = main(
        ["reproduce", "--seeds", "0,1", "--cycles", "3", "--workers", "2", "--out", str(out), "--quiet", "--no-rerun"]
    )
    return rc, out


@pytest.mark.slow
def test_multi_seed_run_writes_every_claim_over_the_seeds(run):
    rc, out = run
    assert rc == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["seeds.list"] == [0, 1]
    keys = [meas.key for c in CLAIMS for meas in c.measures] + ["drives.reached_end"]
    for key in keys:
        a = m[f"seeds.{key}"]
        assert set(a) >= {"values", "mean", "ci95_low", "ci95_high", "holds", "n"}, key
        assert a["n"] == 2 and 0 <= a["holds"] <= 2 and len(a["values"]) == 2, key
        vals = [v for v in a["values"] if v is not None]
        if len(vals) == 2:
            assert a["mean"] == pytest.approx(np.mean(vals)), key
            assert a["ci95_low"] <= a["mean"] <= a["ci95_high"], key
    # each seed is a whole single-seed run directory whose numbers the aggregate repeats
    for k, s in enumerate((0, 1)):
        d = out / "seeds" / f"seed{s}"
        for name in ("config.toml", "metrics.json", "report.md", "trajectories.npz", "checkpoint"):
            assert (d / name).exists(), (s, name)
        ms = json.loads((d / "metrics.json").read_text())
        assert m["seeds.fig9.rms_v_settled"]["values"][k] == ms["velocity_test.rms_v_settled"]
        assert f"seed = {s}" in (d / "config.toml").read_text()
    # different seeds, different initial weights, different results
    assert m["seeds.fig9.rms_v_settled"]["values"][0] != m["seeds.fig9.rms_v_settled"]["values"][1]
    for name in ("learning_curve_seeds.png", "fig11_right_turn_seeds.png", "fig12_decaying_sine_seeds.png"):
        assert (out / "figures" / name).read_bytes()[:8] == PNG_MAGIC, name


@pytest.mark.slow
def test_multi_seed_report_has_a_row_per_measure_and_the_verdicts(run):
    _, out = run
    report = (out / "report.md").read_text()
    assert "over 2 seeds" in report
    header = [ln for ln in report.splitlines() if ln.startswith("| the paper's claim")]
    assert header == ["| the paper's claim | measure (test) | seed 0 | seed 1 | mean [95 % CI] | holds |"]
    for c in CLAIMS:
        for meas in c.measures:
            (row,) = [ln for ln in report.splitlines() if f"`{meas.key}`" in ln]
            assert row.rstrip().endswith("/2 |"), row
    assert report.count("**the claim holds**") == len(CLAIMS)


@pytest.mark.slow
def test_resume_reruns_only_the_unfinished_seed(run, capsys):
    rc, out = run
    before = json.loads((out / "metrics.json").read_text())
    shutil.rmtree(out / "seeds" / "seed1")
    capsys.readouterr()
    assert main(["reproduce", "--resume", str(out), "--no-rerun"]) == 0
    err = capsys.readouterr().err
    assert "seed 0 read back" in err and "seed 1 done" in err
    after = json.loads((out / "metrics.json").read_text())
    # the rerun seed is bit-identical: one seed reproduces a run bit for bit
    for key in ("seeds.fig9.rms_v_settled", "seeds.fig12.eq30_rms_cross_track_m"):
        assert after[key]["values"] == before[key]["values"], key


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--seeds", "3-1"], "--seeds must be"),
        (["--seeds", "0,1", "--seed", "2"], "--seed or --seeds"),
        (["--workers", "2"], "--workers runs seeds in parallel"),
        (["--seeds", "0,1", "--workers", "0"], "--workers must be"),
        (["--seeds", "0,1", "--rerun-serve"], "one recording per seed"),
    ],
)
def test_bad_seed_options_exit_2_before_any_work(tmp_path, capsys, args, needle):
    out = tmp_path / "o"
    assert main(["reproduce", *args, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err, err
    assert not out.exists()


def test_resume_of_a_directory_that_is_not_a_multi_seed_run(tmp_path, capsys):
    assert main(["reproduce", "--resume", str(tmp_path)]) == 2
    assert "not a `wmr reproduce --seeds` run directory" in capsys.readouterr().err
