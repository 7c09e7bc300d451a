"""`wmr sweep` and `wmr report` against hostile or broken input: names that would become paths outside their folder,
axes a controller cannot act on, workers that die, files truncated on disk, runaway sizes. Each is refused with exit
status 2 naming what is wrong, or recovered from, never a traceback, never a write outside the folder asked for."""

from __future__ import annotations

import json
import time

import pytest

from wmr_sim.cli.main import main
from wmr_sim.io.provenance import record_run, run_info
from wmr_sim.settings import ConfigError
from wmr_sim.studies import report, sweep_spec

HOSTILE_NAMES = [
    "x/../../victim",
    "../victim",
    "..",
    ".",
    ".hidden",
    "a\\b",
    "with space",
    "tab\there",
    "nul\x00byte",
    "é",
    "",
    "x" * (sweep_spec.NAME_MAX + 1),
]

SWEEP = """
[sweep]
name = {name}
controllers = ["pi"]
experiments = ["eq28"]
tuning = "quick"

[[axis]]
field = "plant.wheel_damping"
values = [0.02, 0.5]
"""


def _sweep_text(name) -> str:
    return SWEEP.format(name=json.dumps(name))


@pytest.mark.parametrize("name", [*HOSTILE_NAMES, 3, ["a"]])
def test_a_sweep_name_that_is_not_one_safe_path_component_is_refused(tmp_path, capsys, monkeypatch, name):
    with pytest.raises(ConfigError, match=r"\[sweep\] name"):
        sweep_spec.parse_sweep(SWEEP.format(name=json.dumps(name)))
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    (work / "bad.toml").write_text(SWEEP.format(name=json.dumps(name)))
    assert main(["sweep", "--config", "bad.toml", "--quiet"]) == 2  # without --out: runs/sweep-<name>
    err = capsys.readouterr().err
    assert "[sweep] name" in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["work"]  # nothing beside the working directory
    assert not (work / "runs").exists() or not any((work / "runs").iterdir())


@pytest.mark.parametrize("stem", ["my sweep", ".hidden", "é-tude", "a..b"])
def test_the_default_name_of_a_sweep_file_is_made_a_safe_component(tmp_path, stem):
    f = tmp_path / f"{stem}.toml"
    f.write_text(_sweep_text("x").replace('name = "x"\n', ""))
    name = sweep_spec.load_sweep(f).name
    assert sweep_spec.safe_component(name), name


def _run(tmp_path, name: str, argv: list[str], sweep_name=None, figures=("a.png",)):
    d = tmp_path / name
    d.mkdir()
    (d / "report.md").write_text(f"# {name}\n\nsee `figures/a.png`.\n")
    (d / "figures").mkdir()
    for f in figures:
        (d / "figures" / f).write_bytes(b"\x89PNG\r\n\x1a\n")
    if sweep_name is not None:
        (d / "sweep.toml").write_text(f"[sweep]\nname = {json.dumps(sweep_name)}\n")
    t = time.time()
    record_run(d, run_info(argv, t, t + 1.0, {"git": None, "code": "0" * 12}))
    return d


def _tree(root):
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.mark.parametrize("name", [n for n in HOSTILE_NAMES if n])
@pytest.mark.parametrize("where", ["sweep name", "command"])
def test_report_never_deletes_or_writes_outside_into(tmp_path, capsys, name, where):
    """A run directory is data: its sweep.toml's name or its run.json's command, whatever they say, names a page only
    when it is one safe component; else exit 2 naming the file, and nothing is written or removed."""
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "keep.txt").write_text("mine")
    runs_dir = tmp_path / "r"
    runs_dir.mkdir()
    if where == "sweep name":
        run = _run(runs_dir, "run", ["sweep", "--config", "s.toml"], sweep_name=name)
    else:
        run = _run(runs_dir, "run", [name, "--x"])
    into = tmp_path / "docs" / "results"
    into.mkdir(parents=True)
    before = _tree(tmp_path)
    assert main(["report", "--into", str(into), str(run)]) == 2
    err = capsys.readouterr().err
    assert ("sweep.toml" if where == "sweep name" else "run.json") in err and "Traceback" not in err
    assert _tree(tmp_path) == before and (victim / "keep.txt").read_text() == "mine"


def test_report_refuses_a_figure_folder_that_is_a_link_out_of_into(tmp_path, capsys):
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "keep.txt").write_text("mine")
    run = _run(tmp_path, "run", ["compare"])
    into = tmp_path / "docs"
    into.mkdir()
    (into / report.kind(run)).symlink_to(victim)  # the page's figure folder, a link elsewhere
    assert main(["report", "--into", str(into), str(run)]) == 2
    assert "outside --into" in capsys.readouterr().err
    assert _tree(victim) == ["keep.txt"] and not (into / "compare.md").exists()
