"""Every number of the README's reproduction table is what the command it names gives.

The table between the README's ``<!-- wmr report: reproduce -->`` markers is generated (`wmr report --readme`)
from a run of ``make run``'s command, and says so ("Made by `wmr reproduce`"). Here: that it names that command;
tests/test_reproduce.py runs it afresh (its one run for the module) and checks every number of the table against
the new run (`test_every_number_of_the_readme_table_is_what_its_command_gives`, with the helpers of this file)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

from wmr_sim.studies import report

REPO = Path(__file__).resolve().parent.parent
README = REPO / "README.md"
NUMBER = re.compile(r"-?\d+(?:\.\d+)?")  # after "−" → "-"


def _block() -> list[str]:
    text = README.read_text(encoding="utf-8")
    a, b = text.find(report.README_BEGIN), text.find(report.README_END)
    assert 0 <= a < b, "the README has no generated reproduction table"
    return text[a + len(report.README_BEGIN) : b].strip("\n").splitlines()


def _command(block: list[str]) -> list[str]:
    m = re.match(r"Made by `wmr ([^`]+)`", block[0])
    assert m, f"the README's table does not name the command that made it: {block[0]!r}"
    # --out and --quiet say where and how quietly, not what is computed
    return report.what_it_computes(shlex.split(m.group(1)))


def _numbers(line: str) -> list[str]:
    return NUMBER.findall(line.replace("−", "-"))


def _close(a: str, b: str) -> bool:
    if a == b:
        return True
    decimals = len(a.split(".")[1]) if "." in a else 0
    return decimals == (len(b.split(".")[1]) if "." in b else 0) and abs(float(a) - float(b)) <= 1.01 * 10**-decimals


def test_the_readme_names_make_runs_command():
    block = _block()
    assert _command(block) == ["reproduce"], "the README's table must come from `make run` (wmr reproduce)"
    assert "$(VENV)/bin/wmr reproduce\n" in (REPO / "Makefile").read_text()
    table = [ln for ln in block if ln.startswith("|")]
    assert len(table) == 2 + 8  # header, rule, the eight claims of section 4
