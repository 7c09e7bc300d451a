"""`wmr compare --controllers / --add / --merge`: only the named controllers (built-in or from outside the repo),
a controller's exception fails its rows and not the comparison, table.csv holds every number, merged reports
equal their sources."""

from __future__ import annotations

import csv
import json
import math

import pytest

from wmr_sim.cli.main import main
from wmr_sim.studies.compare_report import read_table_csv
from wmr_sim.tasks.rows import DRIVE_EXPERIMENTS, VELOCITY_EXPERIMENTS

pytestmark = pytest.mark.slow  # two quick comparisons on the nominal plant (~20 s)

MINE = """
class Loop:
    def __init__(self, ctx):
        self.k = float(ctx.options.get("k", 30.0))
    def reset(self):
        pass
    def act(self, R, R_d):
        u = self.k * (R_d[0] - R[0])
        d = self.k * (R_d[1] - R[1])
        return u - d, u + d

def make(ctx):
    return Loop(ctx)

class Broken(Loop):
    def act(self, R, R_d):
        raise ValueError("my loop's bug")

def make_broken(ctx):
    return Broken(ctx)

make_broken.kind = "velocity"
"""
QUICK = ["--quick", "--plant", "nominal", "--sac-steps", "0", "--ppo-steps", "0"]
QUICK += ["--sac-path-steps", "0", "--ppo-path-steps", "0"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("select")
    (d / "selmine.py").write_text(MINE)
    (d / "opts.toml").write_text('[controllers."selmine:make"]\nk = 20.0\n')
    import os
    import sys

    cwd, path = os.getcwd(), list(sys.path)
    os.chdir(d)
    try:
        rc_a = main(
            [
                "compare",
                *QUICK,
                "--controllers",
                "lqr,selmine:make,selmine:make_broken,kanayama",
                "--out",
                "a",
                "--config",
                "opts.toml",
                "--quiet",
                "--no-rerun",
            ]
        )
        rc_b = main(
            [
                "compare",
                *QUICK,
                "--controllers",
                "mpc,selmine:make,pure_pursuit",
                "--out",
                "b",
                "--quiet",
                "--no-rerun",
                "--drive-loops",
                "mpc",
            ]
        )
        rc_m = main(["compare", "--merge", "a", "b", "--out", "m", "--quiet"])
        bad = main(["compare", *QUICK, "--controllers", "lqr,stanley", "--out", "x", "--quiet"])
        twice = main(["compare", *QUICK, "--controllers", "lqr,lqr", "--out", "y", "--quiet"])
    finally:
        os.chdir(cwd)
        sys.path[:] = path  # the registry appended this folder to find selmine.py
        sys.modules.pop("selmine", None)
    return d, (rc_a, rc_b, rc_m, bad, twice)


def test_only_the_named_controllers_run_and_a_raising_one_fails_its_rows_only(runs):
    d, (rc_a, rc_b, *_) = runs
    assert rc_a == 1 and rc_b == 0  # a: some rows failed with the controller's exception
    table = read_table_csv(d / "a" / "table.csv")
    assert set(table) == {*VELOCITY_EXPERIMENTS, *DRIVE_EXPERIMENTS}
    assert set(table["eq28"]) == {"lqr", "selmine:make", "selmine:make_broken", "dhp"} - {"dhp"}
    broken = table["eq28"]["selmine:make_broken"]
    assert "ValueError: my loop's bug" in broken["failure"] and math.isnan(broken["rms_v"])
    assert math.isfinite(table["eq28"]["selmine:make"]["rms_v"]) and math.isfinite(table["eq28"]["lqr"]["rms_v"])
    # the drive matrix: the one posture controller in front of the listed loops
    assert set(table["decaying_sine"]) == {"kanayama+lqr", "kanayama+selmine:make", "kanayama+selmine:make_broken"}
    assert "my loop's bug" in (d / "a" / "errors.log").read_text()
    assert not (d / "a" / "dhp").exists()  # no controller of this comparison copies DHP's training: none ran
    m = json.loads((d / "a" / "metrics.json").read_text())
    assert m["comparison.controller_errors"] == 2 + 4  # the velocity tests and the drives
    assert "failed with an exception" in (d / "a" / "report.md").read_text()


def test_options_reach_the_outside_controller(runs):
    d, _ = runs
    a = read_table_csv(d / "a" / "table.csv")["eq28"]["selmine:make"]  # k = 20 from [controllers."selmine:make"]
    b = read_table_csv(d / "b" / "table.csv")["eq28"]["selmine:make"]  # its default k = 30
    assert a["rms_v"] != b["rms_v"]


def test_table_csv_holds_every_number_of_metrics_json(runs):
    d, _ = runs
    m = json.loads((d / "b" / "metrics.json").read_text())
    with open(d / "b" / "table.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            for k, v in row.items():
                key = f"comparison.{row['experiment']}.{row['controller']}.{k}"
                if key in m and isinstance(m[key], float) and not math.isnan(m[key]):
                    assert float(v) == m[key], key


def test_merge_joins_the_runs_with_their_numbers(runs):
    d, (_, _, rc_m, *_) = runs
    assert rc_m == 0
    merged = read_table_csv(d / "m" / "table.csv")
    a, b = read_table_csv(d / "a" / "table.csv"), read_table_csv(d / "b" / "table.csv")
    assert merged["eq28"]["lqr"] == a["eq28"]["lqr"] and merged["eq28"]["mpc"] == b["eq28"]["mpc"]
    assert merged["eq28"]["selmine:make@b"] == b["eq28"]["selmine:make"]  # the same name from the second run
    assert "pure_pursuit+mpc" in merged["cosine"] and "kanayama+lqr" in merged["cosine"]
    assert "pure_pursuit+selmine:make" not in merged["cosine"]  # b: --drive-loops mpc
    assert "selmine:make@b" in (d / "m" / "report.md").read_text()


def test_unknown_and_repeated_names_are_refused_before_any_work(runs):
    d, (*_, bad, twice) = runs
    assert bad == 2 and twice == 2
    assert not (d / "x").exists() and not (d / "y").exists()
