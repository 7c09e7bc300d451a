"""`wmr compare` against hostile controllers and inputs: a controller file spelt two ways is one controller, a
bad --merge table is refused naming its file, a controller that exits, kills its process or is interrupted keeps
the finished rows on disk and names the cause."""

from __future__ import annotations

import pytest

from wmr_sim.cli.main import main
from wmr_sim.settings import build
from wmr_sim.studies import compare, compare_pool

LOOP = """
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

make.kind = "velocity"
"""
QUICK = ["--quick", "--plant", "nominal", "--sac-steps", "0", "--ppo-steps", "0"]
QUICK += ["--sac-path-steps", "0", "--ppo-path-steps", "0", "--quiet", "--no-rerun"]
SPELLINGS = ["./ctl/one.py:make", "ctl//one.py:make", "ctl/../ctl/one.py:make", "{abs}/ctl/one.py:make"]


@pytest.fixture
def ctl(tmp_path, monkeypatch):
    """A user's folder with ctl/one.py (a velocity loop), the current directory."""
    (tmp_path / "ctl").mkdir()
    (tmp_path / "ctl" / "one.py").write_text(LOOP)
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.mark.parametrize("other", SPELLINGS)
@pytest.mark.parametrize("flag", ["--controllers", "--add"])
def test_one_controller_file_spelt_two_ways_is_refused_as_a_repeat(ctl, capsys, other, flag):
    other = other.replace("{abs}", str(ctl))
    rc = main(["compare", *QUICK, flag, f"ctl/one.py:make,{other}", "--out", str(ctl / "x")])
    assert rc == 2 and not (ctl / "x").exists()
    assert "is given twice (as 'ctl/one.py:make': the same file)" in capsys.readouterr().err


@pytest.mark.parametrize("other", SPELLINGS)
def test_drive_loops_finds_the_loop_spelt_another_way(ctl, other):
    other = other.replace("{abs}", str(ctl))
    s = build({"train": {"plant": "nominal"}})
    sel = compare.select(s, ["lqr", "ctl/one.py:make", "kanayama"], drive_loops=[other])
    assert sel.loops == ["lqr", "ctl/one.py:make"] and sel.drive_loops == ["ctl/one.py:make"]


# ------------------------------------------------------------------------------------ --merge of bad tables
ROWS = {
    "eq27": {"lqr": {"rms_v": 0.012, "rms_w": 0.03, "failure": ""}, "mine": {"rms_v": 0.5, "rms_w": 0.25}},
    "eq28": {"lqr": {"rms_v": 0.011, "rms_w": 0.02}},
}


def _good(tmp_path, name="good"):
    d = tmp_path / name
    d.mkdir()
    compare.write_table_csv(ROWS, d / compare.TABLE_FILE)
    return d


def _damage(text: str, how: str) -> bytes:
    head, *rows = text.splitlines(keepends=True)
    return {
        "empty": b"",
        "blank": b"\n\n",
        "header_only": head.encode(),
        "cut_mid_row": text.encode()[:-7],
        "cut_in_header": head.encode()[:15],
        "a_cell_too_many": (head + rows[0].rstrip("\n") + ",9.9\n" + "".join(rows[1:])).encode(),
        "a_cell_too_few": (head + rows[0].rsplit(",", 1)[0] + "\n" + "".join(rows[1:])).encode(),
        "not_utf8": text.encode("utf-16"),
        "latin1_byte": text.encode().replace(b"mine", b"m\xefne"),
        "not_a_table": b"a,b,c\n1,2,3\n",
        "bad_quoting": (head + '"eq27"x,lqr' + "," * (head.count(",") - 1) + "\n").encode(),
        "no_controller": (head + "eq27," + "," * (head.count(",") - 1) + "\n").encode(),
        "a_row_twice": (head + rows[0] + rows[0]).encode(),
    }[how]


DAMAGE = [
    "empty",
    "blank",
    "header_only",
    "cut_mid_row",
    "cut_in_header",
    "a_cell_too_many",
    "a_cell_too_few",
    "not_utf8",
    "latin1_byte",
    "not_a_table",
    "bad_quoting",
    "no_controller",
    "a_row_twice",
]


@pytest.mark.parametrize("how", DAMAGE)
def test_merge_refuses_a_damaged_table_naming_its_file(tmp_path, capsys, how):
    good = _good(tmp_path)
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / compare.TABLE_FILE).write_bytes(_damage((good / compare.TABLE_FILE).read_text(), how))
    rc = main(["compare", "--merge", str(good), str(bad), "--out", str(tmp_path / "m"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert str(bad / compare.TABLE_FILE) in err and "Traceback" not in err
    assert not (tmp_path / "m").exists()  # nothing written


@pytest.mark.parametrize("what", ["no_file", "a_folder", "no_dir"])
def test_merge_refuses_a_run_without_a_table(tmp_path, capsys, what):
    good = _good(tmp_path)
    bad = tmp_path / "bad"
    if what != "no_dir":
        bad.mkdir()
    if what == "a_folder":
        (bad / compare.TABLE_FILE).mkdir()
    rc = main(["compare", "--merge", str(good), str(bad), "--out", str(tmp_path / "m"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and str(bad) in err and "holds no table.csv" in err
    assert not (tmp_path / "m").exists()


def test_a_written_table_reads_back_exactly(tmp_path):
    got = compare.read_table_csv(_good(tmp_path) / compare.TABLE_FILE)
    assert got["eq27"]["lqr"] == {"rms_v": 0.012, "rms_w": 0.03} and got["eq27"]["mine"] == ROWS["eq27"]["mine"]
    assert got["eq28"] == ROWS["eq28"]


def _table(tmp_path, name: str, table: dict):
    d = tmp_path / name
    d.mkdir()
    compare.write_table_csv(table, d / compare.TABLE_FILE)
    return d


@pytest.mark.parametrize("row", ["{s}", "lqr+{s}"])  # a velocity loop, a drive row's loop
@pytest.mark.parametrize("other", SPELLINGS)
def test_merge_joins_a_controller_file_spelt_two_ways_as_one_controller(ctl, capsys, other, row):
    other = other.replace("{abs}", str(ctl))
    first, second = row.format(s="ctl/one.py:make"), row.format(s=other)
    c2 = _table(ctl, "c2", {"eq27": {"lqr": {"rms_v": 0.1}, first: {"rms_v": 0.2}}})
    c3 = _table(ctl, "c3", {"eq27": {second: {"rms_v": 0.3}}})
    rc = main(["compare", "--merge", str(c2), str(c3), "--out", str(ctl / "m"), "--quiet"])
    assert rc == 0, capsys.readouterr().err
    got = compare.read_table_csv(ctl / "m" / compare.TABLE_FILE)["eq27"]
    assert got == {"lqr": {"rms_v": 0.1}, first: {"rms_v": 0.2}, f"{first}@c3": {"rms_v": 0.3}}


@pytest.mark.parametrize("other", SPELLINGS)
def test_merge_refuses_one_table_with_a_controller_file_spelt_two_ways(ctl, capsys, other):
    other = other.replace("{abs}", str(ctl))
    good = _table(ctl, "good", ROWS)
    bad = _table(ctl, "bad", {"eq27": {"ctl/one.py:make": {"rms_v": 0.2}, other: {"rms_v": 0.3}}})
    rc = main(["compare", "--merge", str(good), str(bad), "--out", str(ctl / "m"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and str(bad / compare.TABLE_FILE) in err and "line 3: a second row of eq27" in err, err
    assert "(as 'ctl/one.py:make': the same file)" in err and not (ctl / "m").exists()


@pytest.mark.parametrize(
    "cell, column",
    [("abc", "rms_v"), ("0.1.2", "rms_w"), ("True", "rms_v"), ("1e", "rms_w"), ("--1", "rms_v"), (" ", "rms_w")],
)
def test_merge_refuses_a_cell_that_is_not_a_number_naming_its_line_and_column(tmp_path, capsys, cell, column):
    good = _good(tmp_path)
    bad = _table(tmp_path, "bad", {"eq27": {"lqr": {"rms_v": 0.1, "rms_w": 0.2}, "mine": {"rms_v": 0.3, "rms_w": 0.4}}})
    text = (bad / compare.TABLE_FILE).read_text()
    (bad / compare.TABLE_FILE).write_text(text.replace("0.3" if column == "rms_v" else "0.4", cell))
    rc = main(["compare", "--merge", str(good), str(bad), "--out", str(tmp_path / "m"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and f"'{bad / compare.TABLE_FILE}' line 3, column {column}: {cell!r} is not a number" in err, err
    assert "Traceback" not in err and not (tmp_path / "m").exists()


def test_a_table_reads_back_its_numbers_flags_and_failures(tmp_path):
    rows = {"cosine": {"lqr+lqr": {"rms_cross_track_m": float("nan"), "reached_end": False, "failure": "tipped, 3"}}}
    rows["cosine"]["a+b"] = {"rms_cross_track_m": float("inf"), "reached_end": True, "torque_limit_violations": 4}
    got = compare.read_table_csv(_table(tmp_path, "c", rows) / compare.TABLE_FILE)["cosine"]
    assert got["a+b"] == rows["cosine"]["a+b"] and got["lqr+lqr"]["failure"] == "tipped, 3"
    assert got["lqr+lqr"]["reached_end"] is False and got["lqr+lqr"]["rms_cross_track_m"] != 0


@pytest.mark.parametrize(
    "header, words",
    [
        ("experiment,controller,rmsX,rms_w,failure", "unknown column(s) ['rmsX']"),
        ("experiment,controller,rms_v,rms_w,notes", "unknown column(s) ['notes']"),
        ("experiment,controller,failure,x,y", "unknown column(s) ['x', 'y']"),
        ("experiment,controller,rms_v,rms_v,failure", "no metric column, or a column twice"),
        ("experiment,controller,failure", "no metric column, or a column twice"),
    ],
)
def test_merge_refuses_a_header_that_is_not_a_compare_tables_naming_the_columns(tmp_path, capsys, header, words):
    good = _good(tmp_path)
    bad = tmp_path / "bad"
    bad.mkdir()
    width = header.count(",") + 1
    (bad / compare.TABLE_FILE).write_text(header + "\neq27,lqr" + ",0.5" * (width - 2) + "\n")
    rc = main(["compare", "--merge", str(good), str(bad), "--out", str(tmp_path / "m"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and f"'{bad / compare.TABLE_FILE}' line 1: {words}" in err, err
    assert "Traceback" not in err and not (tmp_path / "m").exists()


# ------------------------------------------------------------- --resume of a designs run with a bad [designs]
@pytest.mark.parametrize(
    "body, words",
    [
        ("seeds = [0]", "list must be a non-empty list of design names, got None"),
        ('list = "dhp"\nseeds = [0]', "list must be a non-empty list of design names, got 'dhp'"),
        ("list = []\nseeds = [0]", "list must be a non-empty list"),
        ("list = [1]\nseeds = [0]", "list must be a non-empty list"),
        ('list = ["../../../victim"]\nseeds = [0]', "list: unknown design(s) ['../../../victim']"),
        ('list = ["dhp", "dhp"]\nseeds = [0]', "list: a design is given twice"),
        ('list = ["dhp"]\nseeds = 3', "seeds must be a non-empty list of integers >= 0, got 3"),
        ('list = ["dhp"]', "seeds must be a non-empty list of integers >= 0, got None"),
        ('list = ["dhp"]\nseeds = []', "seeds must be a non-empty list"),
        ('list = ["dhp"]\nseeds = [-1]', "seeds must be a non-empty list"),
        ('list = ["dhp"]\nseeds = [true]', "seeds must be a non-empty list"),
        ('list = ["dhp"]\nseeds = [0.5]', "seeds must be a non-empty list"),
        ('list = ["dhp"]\nseeds = [1, 1]', "seeds: a seed is given twice"),
        ('list = ["dhp"]\nseeds = [0]\nrates = "fast"', "rates must be 'tuned' or 'settings', got 'fast'"),
        ('list = ["dhp"]\nseeds = [0]\nrates = 1', "rates must be 'tuned' or 'settings', got 1"),
    ],
)
def test_resume_refuses_a_bad_designs_table_naming_the_file_and_field(tmp_path, capsys, body, words):
    from wmr_sim.io import runs

    d = tmp_path / "run"
    d.mkdir()
    (d / "config.toml").write_text("[designs]\n" + body + "\n")
    if getattr(runs, "MARKER", None):
        (d / runs.MARKER).touch()
    rc = main(["compare", "--resume", str(d), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and f"'{d / 'config.toml'}' [designs] {words}" in err, err
    assert "Traceback" not in err and not (d / "report.md").exists()


# ------------------------------------------------------------- controllers that exit, kill or interrupt
def _hostile(how: str, job: int):
    """Job 2 ends the way `how` says; the others return job × 10."""
    import os
    import pickle
    import signal
    import sys

    if job != 2:
        return job * 10
    if how == "raise":
        raise ValueError("my loop's bug")
    if how == "sys_exit":
        sys.exit(3)
    if how == "sys_exit_text":
        sys.exit("bye")
    if how == "keyboard_interrupt":
        raise KeyboardInterrupt
    if how == "unpicklable":
        return lambda: None
    if how == "pickle_error":
        raise pickle.PicklingError("no")
    if how.startswith("os_exit"):
        os._exit(int(how[-1]))
    import faulthandler

    faulthandler.disable()  # pytest's would print this worker's stack first (a real crash's, too)
    os.kill(os.getpid(), getattr(signal, how))
    return None


ENDINGS = {
    "raise": ("ValueError", "my loop's bug"),
    "sys_exit": ("SystemExit", "the controller called sys.exit(3)"),
    "sys_exit_text": ("SystemExit", "the controller called sys.exit('bye')"),
    "keyboard_interrupt": ("KeyboardInterrupt", ""),
    "unpicklable": ("", ""),  # pickle's own error, whatever its type
    "pickle_error": ("PicklingError", "no"),
    "os_exit3": ("WorkerDied", "its process exited with status 3 (os._exit or a crash in native code)"),
    "os_exit0": ("WorkerDied", "its process exited with status 0"),
    "SIGKILL": ("WorkerDied", "its process was killed by SIGKILL"),
    "SIGSEGV": ("WorkerDied", "its process was killed by SIGSEGV"),
    "SIGTERM": ("WorkerDied", "its process was killed by SIGTERM"),
}


@pytest.mark.parametrize("workers", [1, 2])
@pytest.mark.parametrize("how", list(ENDINGS))
def test_a_job_that_ends_its_worker_fails_alone_and_the_others_finish(how, workers):
    import functools
    import multiprocessing as mp

    got: dict = {}
    compare_pool.guarded_map(
        functools.partial(_hostile, how),
        list(range(6)),
        workers,
        got.__setitem__,
        lambda job, cause: ("died", job, cause),
    )
    assert {k: v for k, v in got.items() if k != 2} == {k: k * 10 for k in (0, 1, 3, 4, 5)}
    tag, job, cause = got[2]
    kind, text = ENDINGS[how]
    assert tag == "died" and job == 2 and isinstance(cause, compare_pool.RemoteError)
    assert cause.remote_type == kind or not kind
    assert text in str(cause) and cause.remote_traceback
    assert not mp.active_children()  # every worker ended


def _starts_a_process(job):
    import multiprocessing as mp

    child = mp.get_context("fork").Process(target=int)
    child.start()
    child.join()
    return job, child.exitcode


def test_a_job_may_start_processes_of_its_own():
    got: dict = {}
    compare_pool.guarded_map(_starts_a_process, [0, 1], 2, got.__setitem__, lambda job, cause: cause)
    assert got == {0: (0, 0), 1: (1, 0)}


def test_without_fork_the_jobs_run_here(monkeypatch):
    import multiprocessing as mp
    import os

    monkeypatch.setattr(mp, "get_all_start_methods", lambda: ["spawn"])
    got: dict = {}
    compare_pool.guarded_map(lambda job: (job, os.getpid()), [0, 1, 2], 2, got.__setitem__, lambda job, cause: cause)
    assert got == {k: (k, os.getpid()) for k in range(3)}


def test_an_interrupt_stops_every_worker_and_is_raised():
    import multiprocessing as mp
    import time

    def slow(job):
        time.sleep(0.05 if job == 0 else 30)
        return job

    def stop(k, result):
        raise KeyboardInterrupt

    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        compare_pool.guarded_map(slow, [0, 1, 2], 3, stop, lambda job, cause: None)
    assert time.perf_counter() - t0 < 10 and not mp.active_children()


EXITS_AT_IMPORT = {
    "sys_exit": "import sys\nsys.exit(4)\n",
    "sys_exit_text": "import sys\nsys.exit('no thanks')\n",
    "raise_system_exit": "raise SystemExit\n",
}


@pytest.mark.parametrize("spec", ["exits.py:make", "exits:make", "ctl/../exits.py:make"])
@pytest.mark.parametrize("how", list(EXITS_AT_IMPORT))
def test_a_module_that_exits_as_it_is_imported_is_refused_by_name(ctl, capsys, how, spec):
    (ctl / "exits.py").write_text(EXITS_AT_IMPORT[how] + LOOP)
    import sys

    try:
        rc = main(["compare", *QUICK, "--controllers", f"lqr,{spec}", "--out", str(ctl / "x")])
    finally:
        sys.modules.pop("exits", None)
    err = capsys.readouterr().err
    assert rc == 2 and "--controllers" in err and f"{spec!r}: importing its module called sys.exit(" in err
    assert "Traceback" not in err and not (ctl / "x").exists()


@pytest.mark.parametrize("code", ["sys.exit(6)", "sys.exit('x')", "raise SystemExit"])
def test_a_factory_that_exits_when_asked_what_it_makes_is_refused_by_name(ctl, capsys, code):
    (ctl / "ctl" / "fx.py").write_text(f"import sys\ndef make(ctx):\n    {code}\n")
    rc = main(["compare", *QUICK, "--controllers", "lqr,ctl/fx.py:make", "--out", str(ctl / "x")])
    err = capsys.readouterr().err
    assert rc == 2 and "'ctl/fx.py:make': its factory raised SystemExit" in err and "Traceback" not in err
    assert not (ctl / "x").exists()


def test_keep_finished_writes_the_rows_that_finished_and_says_why(tmp_path):
    errors = compare._Errors(tmp_path)
    errors("eq27 / bad", ValueError("oops"))
    partial = {"table": {"eq27": {**ROWS["eq27"]}, "eq28": {}}, "errors": errors}
    assert compare.keep_finished(tmp_path, partial, KeyboardInterrupt()) == 2
    assert compare.read_table_csv(tmp_path / compare.TABLE_FILE) == {
        "eq27": compare.read_table_csv(_good(tmp_path) / compare.TABLE_FILE)["eq27"]
    }
    import json

    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m[compare.INCOMPLETE] == "interrupted by Ctrl-C or SIGTERM" and m["comparison.controller_errors"] == 1
    assert m["comparison.controller_failures"] == [{"row": "eq27 / bad", "error": "ValueError: oops"}]
    report = (tmp_path / "report.md").read_text()
    assert "**Incomplete**" in report and "| mine |" in report
    assert compare.keep_finished(tmp_path / "none", {"table": {"eq27": {}}}, KeyboardInterrupt()) == 0
    assert not (tmp_path / "none").exists()


def test_the_failure_summary_names_each_error_once():
    f = [{"row": f"{e} / bad", "error": "SystemExit: x"} for e in ("eq27", "eq28")]
    f += [{"row": f"r{k}", "error": f"E{k}: m"} for k in range(4)]
    said = compare.failure_summary(f, most=3)
    assert said == "eq27 / bad and 1 more row(s): SystemExit: x; r0: E0: m; r1: E1: m; 2 other error(s)"
    assert compare.failure_summary(f).endswith("r3: E3: m") and compare.failure_summary([]) == ""


HOSTILE = (
    LOOP
    + """
import os, signal, sys, time

MAIN = os.getpid()  # imported by the comparison's own process, before any worker forks


class Hostile(Loop):
    def __init__(self, ctx, how):
        super().__init__(ctx)
        self.how = how
    def act(self, R, R_d):
        self.n = getattr(self, "n", 0) + 1
        if self.n == 20:
            if self.how == "raise":
                raise ValueError("my loop's bug")
            if self.how == "exit":
                sys.exit(3)
            if self.how == "os_exit":
                os._exit(3)
            if self.how in ("SIGKILL", "SIGTERM", "SIGINT"):
                os.kill(os.getpid() if self.how == "SIGKILL" else MAIN, getattr(signal, self.how))
                time.sleep(30)
        return super().act(R, R_d)
    def reset(self):
        self.n = 0


def _maker(how):
    def make(ctx):
        return Hostile(ctx, how)
    make.kind = "velocity"
    return make


for _how in ("raise", "exit", "os_exit", "SIGKILL", "SIGTERM", "SIGINT"):
    globals()[_how] = _maker(_how)


def factory_exit(ctx):
    sys.exit(5)


factory_exit.kind = "velocity"


class Posture:
    def reset(self, start):
        pass
    def command(self, pose, planned, ctx):
        sys.exit(7)


def posture_exit(ctx):
    return Posture()


posture_exit.kind = "posture"
"""
)
CAUSES = {
    "raise": "ValueError: my loop's bug",
    "exit": "SystemExit: the controller called sys.exit(3)",
    "os_exit": "WorkerDied: its process exited with status 3",
    "SIGKILL": "WorkerDied: its process was killed by SIGKILL",
    "factory_exit": "SystemExit: the controller called sys.exit(5)",
}


@pytest.mark.slow  # one quick comparison on the nominal plant: 2 loops' velocity tests and 4 drives (~15 s)
def test_controllers_that_raise_exit_or_kill_their_process_fail_their_rows_and_the_rest_is_kept(ctl, capsys):
    import json
    import math

    (ctl / "ctl" / "bad.py").write_text(HOSTILE)
    names = ["ctl/one.py:make", *(f"ctl/bad.py:{h}" for h in CAUSES), "kanayama", "ctl/bad.py:posture_exit"]
    rc = main(["compare", *QUICK, "--workers", "2", "--controllers", ",".join(names), "--out", str(ctl / "c")])
    err = capsys.readouterr().err
    assert rc == 1 and "Traceback" not in err
    table = compare.read_table_csv(ctl / "c" / compare.TABLE_FILE)
    log = (ctl / "c" / "errors.log").read_text()
    for exp in ("eq27", "eq28", "cosine", "decaying_sine"):
        rows = table[exp]
        good = rows["ctl/one.py:make" if exp.startswith("eq") else "kanayama+ctl/one.py:make"]
        assert math.isfinite(good.get("rms_v", good.get("rms_cross_track_m")))
        for how, cause in CAUSES.items():
            name = f"ctl/bad.py:{how}" if exp.startswith("eq") else f"kanayama+ctl/bad.py:{how}"
            assert rows[name]["failure"].startswith(cause), (exp, how)
            assert f"--- {exp} / {name}\n" in log
        if not exp.startswith("eq"):  # a posture controller that exits (behind the first loop, --quick)
            assert rows["ctl/bad.py:posture_exit+ctl/one.py:make"]["failure"] == (
                "SystemExit: the controller called sys.exit(7)"
            )
    for how, cause in CAUSES.items():  # each named in the command's message
        assert f"eq27 / ctl/bad.py:{how} and 5 more row(s): {cause}" in err
    m = json.loads((ctl / "c" / "metrics.json").read_text())
    assert m["comparison.controller_errors"] == len(CAUSES) * (2 + 4) + 4 and compare.INCOMPLETE not in m
    assert "failed with an exception" in (ctl / "c" / "report.md").read_text()


@pytest.mark.slow  # a `wmr compare` process, stopped after its first row (~5 s)
@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_a_stopped_comparison_keeps_the_rows_that_finished_and_says_where(ctl, sig):
    import json
    import subprocess
    import sys

    (ctl / "ctl" / "bad.py").write_text(HOSTILE)
    cmd = [sys.executable, "-m", "wmr_sim", "compare", *QUICK, "--workers", "1", "--out", "c"]
    done = subprocess.run(
        [*cmd, "--controllers", f"ctl/one.py:make,ctl/bad.py:{sig},kanayama"],
        cwd=ctl,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 130, done.stderr
    assert "interrupted; the rows that finished are kept in c/table.csv" in done.stderr
    assert "Traceback" not in done.stderr
    table = compare.read_table_csv(ctl / "c" / compare.TABLE_FILE)
    assert list(table) == ["eq27"] and list(table["eq27"]) == ["ctl/one.py:make"]  # the one row before the signal
    m = json.loads((ctl / "c" / "metrics.json").read_text())
    assert m[compare.INCOMPLETE] == "interrupted by Ctrl-C or SIGTERM"
    assert "**Incomplete**" in (ctl / "c" / "report.md").read_text()
