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


# --------------------------------------------------------------------------- what a report cannot read or write
def _good_run(tmp_path):
    return _run(tmp_path, "run", ["compare"], figures=("a.png",))


def _corrupt_info(d, how: str) -> None:
    f = d / "run.json"
    info = json.loads(f.read_text())
    made = info["made_by"]
    bad = {
        "truncated": f.read_bytes()[:40],
        "empty": b"",
        "not JSON": b"{made_by: ???",
        "not UTF-8": b'{"made_by": "\xff"}',
        "a list": b"[]",
        "made_by a string": json.dumps({"made_by": "wmr compare"}).encode(),
        "argv of numbers": json.dumps({"made_by": {**made, "argv": [1, 2]}}).encode(),
        "no command": json.dumps({"made_by": {k: v for k, v in made.items() if k != "command"}}).encode(),
        "wall_s a string": json.dumps({"made_by": {**made, "wall_s": "long"}}).encode(),
        "git a string": json.dumps({"made_by": {**made, "git": "abc"}}).encode(),
        "commit a number": json.dumps({"made_by": {**made, "git": {"commit": 7}}}).encode(),
        "resumed a table": json.dumps({"made_by": made, "resumed": {}}).encode(),
        "a resumption of nothing": json.dumps({"made_by": made, "resumed": [None]}).encode(),
    }[how]
    f.write_bytes(bad)


CORRUPTIONS = [
    "truncated",
    "empty",
    "not JSON",
    "not UTF-8",
    "a list",
    "made_by a string",
    "argv of numbers",
    "no command",
    "wall_s a string",
    "git a string",
    "commit a number",
    "resumed a table",
    "a resumption of nothing",
]


@pytest.mark.parametrize("how", CORRUPTIONS)
def test_a_corrupt_run_json_is_named_corrupt_not_missing(tmp_path, capsys, how):
    from wmr_sim.cli.main import main

    run = _good_run(tmp_path)
    _corrupt_info(run, how)
    into = tmp_path / "docs"
    assert main(["report", "--into", str(into), str(run)]) == 2
    err = capsys.readouterr().err
    assert str(run / "run.json") in err and "corrupt" in err and "does not record" not in err, err
    assert "Traceback" not in err and not into.exists()


def test_a_run_without_run_json_is_still_said_to_predate_it(tmp_path, capsys):
    from wmr_sim.cli.main import main

    run = _good_run(tmp_path)
    (run / "run.json").unlink()
    assert main(["report", "--into", str(tmp_path / "docs"), str(run)]) == 2
    assert "does not record the command" in capsys.readouterr().err


def test_a_report_md_that_is_not_utf8_is_refused_naming_it(tmp_path, capsys):
    from wmr_sim.cli.main import main

    good, bad = _good_run(tmp_path), _run(tmp_path, "bad", ["reproduce"])
    (bad / "report.md").write_bytes(b"# bad\n\nlatin-1: \xe9t\xe9\n")
    into = tmp_path / "docs"
    assert main(["report", "--into", str(into), str(good), str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad / "report.md") in err and "UTF-8" in err and "Traceback" not in err
    assert not into.exists()  # refused before the good run's page was written


@pytest.mark.parametrize("where", ["mkdir", "page", "figures", "index"])
def test_a_folder_report_cannot_write_into_is_refused_naming_it(tmp_path, capsys, monkeypatch, where):
    """Whichever write fails (the folder, a page, a figure, the index: a read-only folder, a full disk), exit 2
    naming --into; the pages there before are as they were (each page is written whole or not at all)."""
    import shutil
    from pathlib import Path

    from wmr_sim.cli.main import main

    run = _good_run(tmp_path)
    into = tmp_path / "docs"
    if where != "mkdir":
        into.mkdir()
        before = f"# compare\n\n{report.GENERATED}\n\nthe page before\n"  # a page of an earlier report
        (into / "compare.md").write_text(before)

    def denied(*a, **k):
        raise PermissionError(13, "Permission denied", str(into))

    real_write = report.runs.write_text
    if where == "mkdir":
        monkeypatch.setattr(Path, "mkdir", denied)
    elif where == "page":
        monkeypatch.setattr(report.runs, "write_text", denied)
    elif where == "figures":
        monkeypatch.setattr(shutil, "copy2", denied)
    else:
        monkeypatch.setattr(
            report.runs, "write_text", lambda p, t: denied() if Path(p).name == report.INDEX else real_write(p, t)
        )
    assert main(["report", "--into", str(into), str(run)]) == 2
    err = capsys.readouterr().err
    assert f"--into {str(into)!r}" in err and "Permission denied" in err and "Traceback" not in err
    if where in ("page", "figures"):
        assert (into / "compare.md").read_text() == before


def _as_a_user() -> None:
    """Run in a child before its exec: drop CAP_DAC_OVERRIDE and CAP_DAC_READ_SEARCH from the bounding set
    (prctl PR_CAPBSET_DROP), so a root process meets file modes as any user does."""
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    for cap in (1, 2):  # CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH
        if libc.prctl(24, cap, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")


def test_a_read_only_folder_is_refused_naming_it(tmp_path, capsys):
    """A read-only --into: exit 2 naming it. Root writes into any folder, so as root (CI) the command runs in a child
    without the capability that lets it."""
    import os
    import subprocess
    import sys

    from wmr_sim.cli.main import main

    run = _good_run(tmp_path)
    into = tmp_path / "docs"
    into.mkdir()
    into.chmod(0o555)
    argv = ["report", "--into", str(into), str(run)]
    try:
        if os.geteuid() != 0:
            assert main(argv) == 2
            err = capsys.readouterr().err
        else:
            try:
                r = subprocess.run(
                    [sys.executable, "-m", "wmr_sim", *argv],
                    preexec_fn=_as_a_user,
                    capture_output=True,
                    text=True,
                    timeout=300,
                )
            except subprocess.SubprocessError as exc:  # no CAP_SETPCAP to drop the others with
                pytest.skip(f"root cannot give up its file-mode override here: {exc}")
            assert r.returncode == 2, r.stderr
            err = r.stderr
    finally:
        into.chmod(0o755)
    assert f"--into {str(into)!r}" in err and "Traceback" not in err, err
    assert not (into / "compare.md").exists()


# --------------------------------------------------------------------------- what a report must not replace
def _users(into, case: str):
    """A user's file in --into where `wmr report` would write page ``compare`` (the file the refusal names)."""
    into.mkdir()
    if case == "a hand-written README.md":
        (into / "README.md").write_text("my own readme\n")
        return into / "README.md"
    if case == "a hand-written page":
        (into / "compare.md").write_text("# compare\n\nmy own notes\n")
        return into / "compare.md"
    if case == "a benchmark script's page":
        (into / "compare.md").write_text(f"# compare\n\n{report.SCRIPT_GENERATED}\n\nmine\n")
        return into / "compare.md"
    (into / "compare").mkdir()
    (into / "compare" / "a.png").write_bytes(b"an old figure")
    if case == "a user's file among the figures":
        (into / "compare" / "mydata.txt").write_text("my data\n")
        return into / "compare" / "mydata.txt"
    assert case == "a subfolder among the figures"
    (into / "compare" / "sub").mkdir()
    (into / "compare" / "sub" / "keep.png").write_bytes(b"mine")
    return into / "compare" / "sub"


def _snapshot(into):
    return {str(f.relative_to(into)): f.read_bytes() if f.is_file() else None for f in sorted(into.rglob("*"))}


@pytest.mark.parametrize(
    "case",
    [
        "a hand-written README.md",
        "a hand-written page",
        "a benchmark script's page",
        "a user's file among the figures",
        "a subfolder among the figures",
    ],
)
def test_a_file_report_did_not_write_is_refused_naming_it_and_left_as_it_was(tmp_path, capsys, case):
    from wmr_sim.cli.main import main

    run = _good_run(tmp_path)
    into = tmp_path / "docs"
    users = _users(into, case)
    before = _snapshot(into)
    assert main(["report", "--into", str(into), str(run)]) == 2
    err = capsys.readouterr().err
    assert str(users) in err and "not written by `wmr report`" in err and "Traceback" not in err, err
    assert _snapshot(into) == before  # nothing written or removed: no page, no index, no figure


def test_a_report_replaces_its_own_earlier_pages_index_and_figures(tmp_path, capsys):
    from wmr_sim.cli.main import main

    run = _good_run(tmp_path)
    into = tmp_path / "docs"
    assert main(["report", "--into", str(into), str(run)]) == 0
    (into / "compare.md").write_text((into / "compare.md").read_text() + "stale\n")
    (into / "compare" / "old.png").write_bytes(b"a figure of an earlier run")
    assert main(["report", "--into", str(into), str(run)]) == 0, capsys.readouterr().err
    assert "stale" not in (into / "compare.md").read_text()
    assert sorted(f.name for f in (into / "compare").iterdir()) == ["a.png"]
    assert report.GENERATED in (into / "README.md").read_text() and "(compare.md)" in (into / "README.md").read_text()
