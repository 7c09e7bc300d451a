"""`wmr report`'s pages: named by the command and the options that change what it computes, so runs of one command
with other options never overwrite each other's page; a run's figures beside its page. (On a real reproduction:
tests/test_reproduce.py.)"""

from __future__ import annotations

import json
import time

import pytest

from wmr_sim.io.provenance import record_run, run_info
from wmr_sim.settings import ConfigError
from wmr_sim.studies import report


def _run(tmp_path, name: str, argv: list[str], figures=()):
    d = tmp_path / name
    d.mkdir()
    (d / "report.md").write_text(f"# {name}\n\nsee `figures/a.png`.\n")
    if figures:
        (d / "figures").mkdir()
        for f in figures:
            (d / "figures" / f).write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(2000))
    t = time.time()
    record_run(d, run_info(argv, t, t + 1.0, {"git": None, "code": "0" * 12}))
    return d


@pytest.mark.parametrize(
    ("argv", "page"),
    [
        (["reproduce"], "reproduce"),
        (["reproduce", "--out", "x", "--quiet"], "reproduce"),  # where and how loudly: the same page
        (["reproduce", "--seeds", "0-9", "--workers", "2"], "reproduce-seeds-0-9"),
        (["reproduce", "--cycles=50"], "reproduce-cycles-50"),
        (["compare", "--designs", "--seeds", "0-9"], "compare-designs-seeds-0-9"),
        (["compare", "--dhp-variants", "preview,memory", "--no-rerun"], "compare-dhp-variants-preview-memory"),
        (["bench", "--steps", "200", "--out", "b"], "bench-steps-200"),
    ],
)
def test_a_page_is_named_by_the_command_and_what_changes_its_numbers(tmp_path, argv, page):
    assert report.kind(_run(tmp_path, "r", argv)) == page


def test_a_sweep_fills_the_page_of_its_name(tmp_path):
    named = _run(tmp_path, "named", ["sweep", "--config", "sweeps/designs.toml"])
    (named / "sweep.toml").write_text('[sweep]\nname = "designs"\ncontrollers = ["dhp"]\n')
    unnamed = _run(tmp_path, "unnamed", ["sweep", "--config", "mine.toml"])
    (unnamed / "sweep.toml").write_text('[sweep]\ncontrollers = ["dhp"]\n')
    assert (report.kind(named), report.kind(unnamed)) == ("sweep-designs", "sweep")


def test_a_long_command_line_gets_a_bounded_name_that_still_tells_runs_apart(tmp_path):
    a = report.kind(_run(tmp_path, "a", ["compare", "--controllers", ",".join(f"pkg.mod:f{i}" for i in range(30))]))
    b = report.kind(_run(tmp_path, "b", ["compare", "--controllers", ",".join(f"pkg.mod:g{i}" for i in range(30))]))
    assert a != b and len(a) <= len("compare-") + 60


def test_runs_with_other_options_fill_pages_of_their_own_with_their_figures(tmp_path):
    one = _run(tmp_path, "one", ["compare"], figures=("a.png",))
    two = _run(tmp_path, "two", ["compare", "--dhp-variants", "smooth"])
    docs = tmp_path / "docs"
    pages = report.write_pages([one, two], docs)
    assert [p.name for p in pages] == ["compare.md", "compare-dhp-variants-smooth.md"]
    text = pages[0].read_text()
    assert "Made by `wmr compare` — wmr" in text and "[a.png](compare/a.png)" in text
    assert (docs / "compare" / "a.png").is_file()
    (docs / "screen.md").write_text(
        f"# A screen\n\n{report.SCRIPT_GENERATED}\n\nMade by `python b/s.py --page x` — wmr 0\n"
    )
    (docs / "notes.md").write_text("# Hand-written\n\nMade by `nobody`\n")
    report.write_pages([one, two], docs)
    index = (docs / "README.md").read_text()
    assert "(compare.md) — `wmr compare`" in index and "(compare-dhp-variants-smooth.md)" in index
    # a benchmark script's page is listed under the scripts, a hand-written page not at all
    assert (
        index.index("(compare.md)")
        < index.index("Screens of")
        < index.index("- [A screen](screen.md) — `python b/s.py")
    )
    assert "notes.md" not in index
    with pytest.raises(ConfigError, match="two runs fill the same page"):
        report.write_pages([one, _run(tmp_path, "three", ["compare", "--out", "elsewhere"])], docs)
    # a resumption is stated beside the run that made it
    t = time.time()
    record_run(two, run_info(["compare", "--resume", str(two)], t, t + 2.0, {"git": None, "code": "1" * 12}))
    assert json.loads((two / "run.json").read_text())["resumed"][0]["argv"][1] == "--resume"
    assert "; resumed by `wmr compare --resume" in report.write_pages([two], docs)[0].read_text()
