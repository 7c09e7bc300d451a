"""Pictures of runs: each run kind draws its figures (`wmr_sim.studies.run_figures`), `wmr report` makes a page of a
run without a report.md (`wmr_sim.studies.run_page`), `wmr plot` overlays runs of one kind labelled by what differs
between their settings (`wmr_sim.studies.plot`)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from wmr_sim.cli.main import main
from wmr_sim.studies import plot

QUICK = ["--no-rerun", "--quiet"]


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """A short run of each kind: two velocity tests (PI on eq. (27), one with the delay mismatch), a drive (PI behind
    pure pursuit on the right turn), a 3-cycle training."""
    root = tmp_path_factory.mktemp("runs")
    delay = root / "delay.toml"
    delay.write_text('[plant]\nmismatches = ["delay"]\n')
    runs = {
        "plain": ["velocity-test", "--loop", "pi", "--pattern", "eq27"],
        "delay": ["velocity-test", "--loop", "pi", "--pattern", "eq27", "--config", str(delay)],
        "drive": ["drive", "--loop", "pi", "--posture", "pure_pursuit", "--path", "right_turn"],
        "train": ["train", "--cycles", "3"],
    }
    for name, argv in runs.items():
        assert main([*argv, "--out", str(root / name), *QUICK]) == 0, name
    return root


def _picture(f) -> None:
    """`f` is a PNG with something drawn in it (not one flat colour, not a few pixels)."""
    import matplotlib.image

    assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f
    img = matplotlib.image.imread(f)
    assert img.shape[0] > 200 and img.shape[1] > 300 and float(np.std(img[..., :3])) > 0.01, f


@pytest.mark.slow  # whole commands (seconds each)
def test_every_run_kind_draws_its_figures(made):
    for run, figs in (
        ("plain", ["velocity_test.png"]),
        ("delay", ["velocity_test.png"]),
        ("drive", ["drive.png"]),
        ("train", ["last_cycle.png", "learning_curve.png"]),
    ):
        assert sorted(f.name for f in (made / run / "figures").iterdir()) == figs, run
        for f in figs:
            _picture(made / run / "figures" / f)


@pytest.mark.slow
def test_report_makes_a_page_of_a_velocity_test_a_drive_and_a_training(made, tmp_path, capsys):
    docs = tmp_path / "docs"
    assert main(["report", str(made / "plain"), str(made / "drive"), str(made / "train"), "--into", str(docs)]) == 0
    pages = {p.stem: p.read_text() for p in docs.glob("*.md") if p.name != "README.md"}
    assert set(pages) == {
        "velocity-test-loop-pi-pattern-eq27",
        "drive-loop-pi-posture-pure-pursuit-path-right-turn",
        "train-cycles-3",
    }
    for name, text in pages.items():
        command = name.split("-loop")[0].split("-cycles")[0]
        assert f"Made by `wmr {command} " in text, text  # the command that made it (run.json)
        assert "## Metrics" in text and "## Model card" in text and "model card of" in text
        figs = sorted((docs / name).glob("*.png"))
        assert figs, name
        for f in figs:  # each figure beside the page, embedded in it
            assert f"]({name}/{f.name})" in text
            _picture(f)
    assert "`velocity_test.rms_v_settled` |" in pages["velocity-test-loop-pi-pattern-eq27"]
    assert "`velocity_test.loop = pi`" in pages["velocity-test-loop-pi-pattern-eq27"]
    assert "`train.rms_v_by_cycle` | 3 values: first" in pages["train-cycles-3"]
    index = (docs / "README.md").read_text()
    assert "(train-cycles-3.md) — `wmr train --cycles 3" in index


@pytest.mark.slow
def test_report_draws_the_figures_of_a_run_made_before_runs_drew_them(made, tmp_path):
    old = tmp_path / "old"
    shutil.copytree(made / "plain", old)
    shutil.rmtree(old / "figures")
    docs = tmp_path / "docs"
    assert main(["report", str(old), "--into", str(docs)]) == 0
    text = (docs / "velocity-test-loop-pi-pattern-eq27.md").read_text()
    assert "](velocity-test-loop-pi-pattern-eq27/velocity_test.png)" in text
    _picture(docs / "velocity-test-loop-pi-pattern-eq27" / "velocity_test.png")
    assert not (old / "figures").exists()  # drawn for the page, never into the run


@pytest.mark.slow
def test_plot_overlays_two_velocity_tests_labelled_by_their_mismatches(made, tmp_path, capsys):
    out = tmp_path / "overlay.png"
    assert main(["plot", str(made / "plain"), str(made / "delay"), "--out", str(out)]) == 0
    said = capsys.readouterr().out
    assert "plant.mismatches=[]" in said and "plant.mismatches=['delay']" in said, said
    _picture(out)
    for kind in ("drive", "train"):  # one run twice: nothing differs, so the folder names (numbered)
        f = tmp_path / f"{kind}.png"
        assert main(["plot", str(made / kind), str(made / kind), "--out", str(f)]) == 0
        assert f"{kind} [1]; {kind} [2]" in capsys.readouterr().out
        _picture(f)


@pytest.mark.slow
def test_plot_refuses_runs_of_different_kinds(made, tmp_path, capsys):
    out = tmp_path / "mixed.png"
    assert main(["plot", str(made / "plain"), str(made / "drive"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "different kinds" in err and "plain: velocity-test" in err, err
    assert not out.exists()
    assert main(["plot", str(made / "plain"), str(made / "delay"), "--out", str(tmp_path / "x.svg")]) == 2


def test_a_label_is_what_differs_between_the_runs_settings():
    a = {"plant.mismatches": ["delay"], "plant.dt": 0.02, "velocity_test.loop": "pi"}
    b = {"plant.mismatches": [], "plant.dt": 0.02, "velocity_test.loop": "pi"}
    assert plot.labels([a, b], ["A", "B"]) == ["plant.mismatches=['delay']", "plant.mismatches=[]"]
    assert plot.labels([a, dict(a)], ["A", "B"]) == ["A", "B"]  # nothing differs: the folder names
    c = {**b, "velocity_test.loop": "lqr"}
    assert plot.labels([b, c], ["B", "C"]) == ["velocity_test.loop=pi", "velocity_test.loop=lqr"]
    d = {k: v for k, v in b.items() if k != "plant.mismatches"}  # a key one run lacks
    assert plot.labels([b, d], ["B", "D"]) == ["plant.mismatches=[]", "plant.mismatches=unset"]
    many = [{f"k{i}": j for i in range(5)} for j in range(2)]
    assert plot.labels(many, ["x", "y"])[0] == "k0=0, k1=0, k2=0, +2 more"


def test_flat_config_joins_nested_tables(tmp_path):
    text = '[plant]\ndt = 0.02\n[controllers.pi]\nkp = 20.0\n[velocity_test]\nloop = "pi"\n'
    (tmp_path / "config.toml").write_text(text)
    assert plot.flat_config(tmp_path) == {"plant.dt": 0.02, "controllers.pi.kp": 20.0, "velocity_test.loop": "pi"}
    assert plot.run_kind(tmp_path) == "velocity-test"  # no run.json: its config's own table says
