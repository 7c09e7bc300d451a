"""The comparison's drive matrix on forked workers (`wmr_sim.studies.compare._drive_matrix`): the same rows as in one
process,
bit for bit, in the jobs' order; a controller's exception comes back as a failed row with its traceback."""

from __future__ import annotations

import math

import pytest

from wmr_sim.catalogue.build import model_based_loop
from wmr_sim.settings import build
from wmr_sim.studies import compare
from wmr_sim.studies.experiments import make_plant, run_drive
from wmr_sim.tasks import rows

SETTINGS = build({"train": {"plant": "nominal"}, "drive": {"time_limit_factor": 1.5}})
JOBS = [(path, posture) for path in ("right_turn", "cosine") for posture in ("kanayama", "pure_pursuit", "fuzzy")]


class _Boom(RuntimeError):
    pass


def _drive(job):
    path, posture = job
    if posture == "boom":
        try:
            raise _Boom("the user's controller failed")
        except _Boom as exc:
            return None, (f"{path} / {posture}", exc)
    plant = make_plant(SETTINGS)
    ep, ref = run_drive(SETTINGS, model_based_loop(SETTINGS, "lqr"), None, path_name=path, posture=posture, plant=plant)
    return rows.drive_row(ep, ref, SETTINGS.constraints), None


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))
        for x, y in zip(a.values(), b.values(), strict=True)
    )


@pytest.mark.slow  # six drives, twice (seconds)
def test_forked_drives_give_the_rows_of_one_process_in_order():
    one = compare._drive_matrix(_drive, JOBS, workers=1)
    two = compare._drive_matrix(_drive, JOBS, workers=2)
    assert len(one) == len(two) == len(JOBS)
    for (r1, f1), (r2, f2) in zip(one, two, strict=True):
        assert f1 is None and f2 is None
        assert _same(r1, r2)


def test_an_exception_in_a_forked_worker_fails_its_row_with_the_traceback(tmp_path):
    jobs = [("right_turn", "boom"), ("cosine", "boom")]
    out = compare._drive_matrix(_drive, jobs, workers=2)
    errors = compare._Errors(tmp_path)
    for row, fault in out:
        assert row is None and fault is not None
        assert errors(*fault) == "_Boom: the user's controller failed"
    log = (tmp_path / "errors.log").read_text()
    assert log.count("--- ") == 2 and "in _drive" in log and "_Boom: the user's controller failed" in log


def test_the_dearest_drives_run_first_and_the_rows_come_back_in_the_jobs_order():
    jobs = [
        (exp, "p", 0.0, posture, loop)
        for exp in ("cosine", "right_turn")
        for posture in ("pnc", "posture_mpc")
        for loop in ("dhp", "lqr", "mpc")
    ]
    order = sorted(range(len(jobs)), key=lambda i: -compare._drive_cost(jobs[i]))
    assert jobs[order[0]][3:] == ("posture_mpc", "mpc") and jobs[order[-1]][3:] == ("pnc", "dhp")
    out = compare._drive_matrix(lambda job: ({"job": job}, None), jobs, workers=2)
    assert [row["job"] for row, _ in out] == jobs
