"""`wmr reproduce` as `make run` runs it (the command the README's table names: the whole reproduction, seed 0),
its contracts (docs/design.md §5: the metrics.json keys other programs read, the figures, report.md's claims
table, run.json, exit codes), `wmr report` on it, every number of the README's table against it, and `wmr drive`
from its run directory. One run for the module: a few minutes on 2 cores, the cost of checking the paper's numbers
rather than a smoke run's."""

from __future__ import annotations

import json
import math
import re

import pytest
from conftest import drive_keys_missing
from test_readme import NUMBER, _block, _close, _command, _numbers
from wmr_sim.controllers import POSTURES

from wmr_sim.cli.main import main
from wmr_sim.settings import TrainSettings
from wmr_sim.studies.compare import drive_pairs
from wmr_sim.studies.reproduce import claims_table
from wmr_sim.tasks.rows import VELOCITY_EXPERIMENTS, VELOCITY_METRICS

CYCLES = TrainSettings().cycles  # the paper's 500
REPRODUCE_KEYS = [
    "train.rms_v_by_cycle",
    "train.rms_w_by_cycle",
    "train.floor_rms_v",
    "train.floor_rms_w",
    "velocity_test.rms_v",
    "velocity_test.rms_w",
    "velocity_test.rms_v_settled",
    "velocity_test.rms_w_settled",
    "velocity_test.floor_rms_v",
    "velocity_test.floor_rms_w",
    "pnc_vs_fuzzy.rms_dv",
    "pnc_vs_fuzzy.rms_dw",
    "right_turn.no_arc_line.overshoot_m",
    "right_turn.arc_line.overshoot_m",
    "decaying_sine.pnc.rms_cross_track_m",
    "decaying_sine.fuzzy.rms_cross_track_m",
    "timing.train_wall_s",
    "timing.plant_only_wall_s",
]
pytestmark = pytest.mark.slow  # a whole command per module (tens of seconds)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "r"
    rc = main([*README_COMMAND, "--out", str(out), "--quiet"])
    return rc, out


README_COMMAND = _command(_block())


def _metrics(out):
    return json.loads((out / "metrics.json").read_text())


def test_reproduce_exits_0_and_writes_every_contract_key(run):
    rc, out = run
    assert rc == 0
    m = _metrics(out)
    missing = [k for k in REPRODUCE_KEYS if k not in m]
    assert not missing, missing
    for key in REPRODUCE_KEYS:
        v = m[key]
        if key.endswith("_by_cycle"):
            assert isinstance(v, list) and len(v) == CYCLES, key
            assert all(isinstance(x, float) and math.isfinite(x) and x >= 0 for x in v), key
        else:
            assert isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v), (key, v)
            assert v >= 0, (key, v)  # RMS errors, overshoots and wall times are all non-negative
    # the eq. (27) floor does not depend on the plant (the same numbers as the nominal-plant CLI test)
    assert m["train.floor_rms_v"] == pytest.approx(0.00435, rel=2e-3)
    assert m["train.floor_rms_w"] == pytest.approx(0.02361, rel=2e-3)
    assert m["timing.train_wall_s"] > 0 and m["timing.plant_only_wall_s"] > 0
    for name in ("config.toml", "trajectories.npz", "report.md", "checkpoint"):
        assert (out / name).exists(), name


def test_the_comparison_drives_every_pair_on_every_path(run):
    """The baselines' comparison inside the reproduction (`wmr compare` without SAC): the whole drive matrix —
    every posture controller over DHP, the best classic loop, LQR and MPC — where `--quick` drives only its cross."""
    _, out = run
    m = _metrics(out)
    best = m["comparison.best_classic_velocity_loop"]
    pairs = drive_pairs(list(POSTURES), ["dhp", best, "lqr", "mpc"])
    assert len(pairs) == len(POSTURES) * 4
    missing = drive_keys_missing(m, pairs)
    for exp in VELOCITY_EXPERIMENTS:
        for ctrl in ("dhp", "dhp_frozen", "pi", "computed_torque", "lqr", "mpc", "mpc_preview"):
            missing += [
                f"comparison.{exp}.{ctrl}.{k}" for k in VELOCITY_METRICS if f"comparison.{exp}.{ctrl}.{k}" not in m
            ]
    assert not missing, missing


def test_report_figures_exist_and_are_png(run):
    _, out = run
    report = (out / "report.md").read_text()
    figures = re.findall(r"`(figures/[\w.-]+\.png)`", report)
    # Figs. 8a, 8b, 9a, 9b, 10a, 10b, 11, 12 and the learning curve
    assert len(figures) == 9 and len(set(figures)) == 9, figures
    for rel in figures:
        f = out / rel
        assert f.is_file(), rel
        data = f.read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 1000, rel


def test_report_has_the_claims_table(run):
    _, out = run
    lines = (out / "report.md").read_text().splitlines()
    header = lines.index("| the paper's claim | our measurement | holds |")
    assert lines[header + 1] == "| --- | --- | --- |"
    rows = []
    for line in lines[header + 2 :]:
        if not line.startswith("|"):
            break
        rows.append(line)
    # one row per claim of section 4: Fig. 8 (two), 9, 10, 11 (two), 12 (two)
    assert len(rows) == 8
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert len(cells) == 3 and cells[0] and cells[1], row
        assert cells[2] in ("yes", "**no**", "—"), row
    for fig in ("Fig. 8", "Fig. 9", "Fig. 10", "Fig. 11", "Fig. 12"):
        assert any(r.startswith(f"| {fig}") for r in rows), fig


@pytest.mark.parametrize(
    "args, overshoot", [(["--path", "right_turn"], True), (["--path", "cosine", "--posture", "fuzzy"], False)]
)
def test_drive_from_the_reproduce_run(run, tmp_path, capsys, args, overshoot):
    _, ckpt = run
    out = tmp_path / "drive"
    rc = main(["drive", "--checkpoint", str(ckpt), *args, "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    # a drive that fails to reach the end is exit 1 with a message, never a traceback
    m = _metrics(out)
    assert rc == (0 if m["drive.reached_end"] else 1), err
    assert ("the drive failed" in err) is (rc == 1) and "Traceback" not in err
    for key in (
        "drive.rms_cross_track_m",
        "drive.max_cross_track_m",
        "drive.completion_s",
        "drive.reached_end",
        "drive.peak_torque_nm",
        "timing.drive_wall_s",
    ):
        assert key in m, key
    assert m["drive.reached_end"] is (rc == 0)
    assert ("drive.failure" in m) is (rc == 1)
    assert ("drive.overshoot_m" in m) is overshoot  # only a path with a corner has one
    assert math.isfinite(m["drive.rms_cross_track_m"]) and m["drive.rms_cross_track_m"] >= 0
    assert (out / "trajectories.npz").is_file()
    assert (out / "figures" / "drive.png").read_bytes()[:8] == PNG_MAGIC


def test_drive_bad_input_exits_2(run, tmp_path, capsys):
    _, ckpt = run
    one = tmp_path / "one.csv"
    one.write_text("x,y\n1.0,2.0\n")
    same = tmp_path / "same.csv"
    same.write_text("x,y\n1.0,2.0\n1.0,2.0\n")
    cases = [
        (["--path", "nosuchpath"], "unknown path 'nosuchpath'"),
        (["--path", "right_turn", "--start-offset", "1,2"], "--start-offset must be three numbers"),
        (["--path", str(one)], "a path needs at least 2"),
        (["--path", str(same)], "a path needs at least 2 distinct"),
    ]
    for k, (args, needle) in enumerate(cases):
        out = tmp_path / f"o{k}"
        rc = main(["drive", "--checkpoint", str(ckpt), *args, "--out", str(out), "--quiet"])
        err = capsys.readouterr().err
        assert rc == 2, (args, err)
        assert needle in err and "Traceback" not in err, (args, err)
        assert not out.exists()  # refused before anything is written
    rc = main(["drive", "--checkpoint", str(tmp_path / "nope"), "--path", "right_turn", "--out", str(tmp_path / "x")])
    assert rc == 2 and "--checkpoint" in capsys.readouterr().err


def test_the_run_records_the_command_and_version_that_made_it(run):
    from wmr_sim.io.provenance import read_run_info

    _, out = run
    info = read_run_info(out)
    made = info["made_by"]
    assert made["argv"] == [*README_COMMAND, "--out", str(out), "--quiet"]
    assert made["command"].startswith("wmr reproduce --out ")
    assert made["version"] and made["libraries"]["mujoco"] and made["machine"]["cpus"] >= 1
    assert re.fullmatch(r"[0-9a-f]{12}", made["code"])
    assert made["wall_s"] >= _metrics(out)["timing.reproduce_wall_s"] > 0  # the command's time holds the study's
    assert info["resumed"] == []


def test_report_writes_a_page_that_states_its_run_and_links_its_figures(run, tmp_path, capsys):
    _, out = run
    docs = tmp_path / "docs"
    assert main(["report", str(out), "--into", str(docs)]) == 0
    page = (docs / "reproduce.md").read_text()
    assert page.startswith("# Reproduction of Lin & Yang")
    assert "Made by `wmr reproduce --out " in page and "do not edit" in page
    assert (out / "report.md").read_text().split("\n", 1)[1].split("Figures:")[0].strip() in page  # the run's own
    links = re.findall(r"\]\((reproduce/[\w.-]+\.png)\)", page)
    assert len(links) == 9 and all((docs / rel).read_bytes()[:8] == PNG_MAGIC for rel in links)
    assert "[Reproduction of Lin & Yang" in (docs / "README.md").read_text()  # the index
    # the README's table: the claims of this run, under the statement of what made it
    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- wmr report: reproduce -->\nSTALE-TABLE\n<!-- /wmr report -->\nrest\n")
    assert main(["report", str(out), "--into", str(docs), "--readme", str(readme)]) == 0
    text = readme.read_text()
    assert text.startswith("intro\n<!-- wmr report: reproduce -->\nMade by `wmr reproduce")
    assert "STALE-TABLE" not in text
    assert text.endswith("<!-- /wmr report -->\nrest\n")
    assert claims_table(_metrics(out)) in text
    capsys.readouterr()


def test_report_refuses_what_it_cannot_state(run, tmp_path, capsys):
    _, out = run
    bare = tmp_path / "bare"
    bare.mkdir()
    (bare / "report.md").write_text("# a report\n")
    cases = [
        ([], "give the run directories"),
        ([str(tmp_path / "nope")], "is not a run directory"),
        ([str(bare)], "does not record the command that made it"),
        ([str(out), "--readme", str(tmp_path / "none.md")], "none.md"),
        ([str(out), str(out)], "two runs fill the same page"),
    ]
    for args, needle in cases:
        rc = main(["report", *args, "--into", str(tmp_path / "d")])
        err = capsys.readouterr().err
        assert rc == 2 and needle in err and "Traceback" not in err, (args, err)


def test_every_number_of_the_readme_table_is_what_its_command_gives(run):
    """The README's table is the claims table of a fresh run of the command it names, each number within one unit
    of its last printed digit (a number on a rounding edge may print either way on another CPU)."""
    _, out = run
    fresh = claims_table(_metrics(out)).splitlines()
    shown = [ln for ln in _block() if ln.startswith("|")]
    assert len(shown) == len(fresh)
    for s, f in zip(shown, fresh, strict=True):
        assert NUMBER.sub("#", s.replace("−", "-")) == NUMBER.sub("#", f.replace("−", "-")), (s, f)
        ns, nf = _numbers(s), _numbers(f)
        assert len(ns) == len(nf) and all(_close(a, b) for a, b in zip(ns, nf, strict=True)), (s, f)
