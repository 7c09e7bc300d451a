"""The sweep's page: each cell's mean with its 95 % interval over seeds, failures per cell, and each effect's ranking
of the controllers computed from those numbers (`wmr_sim.studies.sweep_report`)."""

from __future__ import annotations

import math

import pytest

from wmr_sim.studies.sweep_report import _cell_text, figure_name, ranking


def rows(values, failed: int = 0, metric: str = "m") -> list[dict]:
    ok = [{"status": "ok", metric: v} for v in values]
    return ok + [{"status": "failed", metric: math.nan}] * failed


def test_a_cell_is_its_mean_and_students_interval():
    # 5 seeds of mean 2 and sample std sqrt(2.5): the half width is t(0.975, 4) = 2.776 × sqrt(2.5 / 5) = 1.963
    assert _cell_text(rows([0.0, 1.0, 2.0, 3.0, 4.0]), "m") == "2.0000 [0.0368, 3.9632]"
    assert _cell_text(rows([1.0], failed=2), "m") == "1.0000 (2 failed)"
    assert _cell_text(rows([], failed=3), "m") == "failed (3)"


def test_the_ranking_puts_fewer_failures_first_then_the_lower_mean():
    by_ctrl = {
        "steady": {"0": rows([1.0, 1.0]), "1": rows([3.0, 3.0])},  # mean over values 2.0
        "sharp": {"0": rows([0.1, 0.1]), "1": rows([0.3], failed=1)},  # lower, but one failed cell
        "good": {"0": rows([0.5, 0.5]), "1": rows([1.5, 1.5])},  # 1.0
        "dead": {"0": rows([], failed=2), "1": rows([], failed=2)},
    }
    got = ranking(by_ctrl, "m")
    assert [c for c, _, _ in got] == ["good", "steady", "sharp", "dead"]
    assert got[0][2] == pytest.approx(1.0) and got[2][1] == 1 and got[3][2] == math.inf


def test_a_figure_name_is_a_plain_file_name():
    assert figure_name('mismatches."my.py:make".rate', "eq28") == "mismatches._my.py_make_.rate__eq28.png"
