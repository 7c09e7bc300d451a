"""Velocity-command pattern files (`wmr velocity-test --pattern FILE`, `wmr_sim.tasks.commands.load_pattern`): read
exactly or refused with one line naming the file, line (row) and column and what is allowed.

A table of CSV contents → the commands read or a fragment of the error; the time column held onto Δ (zero-order
hold); .npy arrays and the API's arrays checked alike; then the command itself: exit 2 with nothing written, or the
commands the episode ran, and a velocity test with non-finite metrics is never reported as a result.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import cli, one_of_each

from wmr_sim.settings import ConfigError
from wmr_sim.studies.experiments import pattern_commands
from wmr_sim.tasks import commands as cmd

BOM = b"\xef\xbb\xbf"
DT = 0.02
VMAX, WMAX = f"{cmd.V_MAX:.4g}", f"{cmd.W_MAX:.4g}"

# file bytes → the exact commands read (a list) or a fragment of the ValueError's message (a str)
CASES = {
    "no_header": (b"0.1,0\n0.2,-0.1\n", [[0.1, 0], [0.2, -0.1]]),
    "header_v_d_w_d": (b"v_d,w_d\n0.1,0\n0.2,-0.1\n", [[0.1, 0], [0.2, -0.1]]),
    "header_omega": (b"v_d,omega_d\n0.1,0\n", [[0.1, 0]]),
    "header_greek": ("v_d,ω_d\n0.1,0\n".encode(), [[0.1, 0]]),
    "header_capitals_spaces_quotes": (b' "V_D" , W_D \n0.1,0\n', [[0.1, 0]]),
    "header_after_bom_and_comment": (BOM + b"# logged\n\nv,w\r\n0.1,0\r\n", [[0.1, 0]]),
    "one_row": (b"0.5,0.25\n", [[0.5, 0.25]]),
    "at_the_bound": (f"{cmd.V_MAX!r},{-cmd.W_MAX!r}\n".encode(), [[cmd.V_MAX, -cmd.W_MAX]]),
    "header_w_first": (b"w_d,v_d\n0,0.1\n", "line 1: header 'w_d,v_d' is not v_d,w_d or t,v_d,w_d"),
    "header_unknown": (b"speed,turn\n0,0.1\n", "line 1: header 'speed,turn' is not v_d,w_d or t,v_d,w_d"),
    "header_time_last": (b"v_d,w_d,t\n0,0.1,0\n", "header 'v_d,w_d,t' is not"),
    "header_only": (b"v_d,w_d\n", "holds no commands"),
    "empty": (b"", "holds no commands"),
    "three_columns_no_header": (b"0,0.1,0\n", "line 1: 3 column(s) in '0,0.1,0'; expected 2, v_d,w_d; a time column"),
    "one_column": (b"v_d,w_d\n0.1,0\n0.2\n", "line 3: 1 column(s) in '0.2'; expected 2"),
    "typo": (b"0.1,0\n0.2,O\n", "line 2: expected numbers v_d,w_d, got '0.2,O'"),
    "header_after_data": (b"0.1,0\nv_d,w_d\n", "line 2: expected numbers v_d,w_d, got 'v_d,w_d'"),
    "latin1": (b"v_d,w_d\n# \xb5\n0.1,0\n", "line 2: not UTF-8 text at byte offset 10"),
}


def _write(tmp_path, data: bytes, name: str = "p.csv"):
    p = tmp_path / name
    p.write_bytes(data)
    return p


@pytest.mark.parametrize("name", list(CASES))
def test_a_pattern_csv_is_read_exactly_or_refused_naming_the_line(name, tmp_path):
    data, expected = CASES[name]
    p = _write(tmp_path, data)
    if isinstance(expected, str):
        with pytest.raises(ValueError) as exc:
            cmd.load_pattern(p, dt=DT)
        assert f"'{p}'" in str(exc.value) and expected in str(exc.value), str(exc.value)
    else:
        got = cmd.load_pattern(p, dt=DT)
        assert got.shape == (len(expected), 2) and (got == np.array(expected, dtype=float)).all()


# a bad cell at (line, column) → the words after "line L, column C: "
BAD_CELLS = [
    ("nan", "v_d", "nan is not finite"),
    ("NaN", "w_d", "nan is not finite"),
    ("inf", "v_d", "inf is not finite"),
    ("-inf", "w_d", "-inf is not finite"),
    ("1e999", "w_d", "inf is not finite"),
    ("1e308", "v_d", f"1e+308 m/s is outside the allowed range [-{VMAX}, {VMAX}] m/s"),
    ("-300", "v_d", f"-300 m/s is outside the allowed range [-{VMAX}, {VMAX}] m/s"),
    ("1000", "w_d", f"1000 rad/s is outside the allowed range [-{WMAX}, {WMAX}] rad/s"),
    ("-1e20", "w_d", f"-1e+20 rad/s is outside the allowed range [-{WMAX}, {WMAX}] rad/s"),
]


@pytest.mark.parametrize("header", [b"", b"v_d,w_d\n", b"t,v_d,w_d\n"])
@pytest.mark.parametrize("value, column, words", BAD_CELLS)
def test_a_non_finite_or_impossible_command_is_refused_naming_line_and_column(header, value, column, words, tmp_path):
    good = [b"0.1,0", b"0.2,0.1", b"0.3,0.2"]
    bad = (f"{value},0" if column == "v_d" else f"0.2,{value}").encode()
    rows = [good[0], bad, good[2]]
    if header.startswith(b"t"):
        rows = [b"%d," % i + r for i, r in enumerate(rows)]
    p = _write(tmp_path, header + b"\n".join(rows) + b"\n")
    line = 2 + (1 if header else 0)
    with pytest.raises(ValueError) as exc:
        cmd.load_pattern(p, dt=DT)
    assert f"'{p}' line {line}, column {column}: {words}" in str(exc.value), str(exc.value)


# times of the rows, Δ → the row each control step holds (zero-order hold)
HOLDS = [
    ([0.0, 0.02, 0.04], DT, [0, 1, 2]),  # already at Δ: the rows as they are
    ([0.0, 0.05, 0.1], DT, [0, 0, 0, 1, 1, 2]),  # coarser: each row held until the next
    ([1.0, 1.04], DT, [0, 0, 1]),  # the first row's time is the start
    ([0.0, 0.01, 0.02, 0.03], DT, [0, 2, 3]),  # finer than Δ: sampled, not averaged
    ([0.0, 0.03], DT, [0, 0, 1]),  # the last row off the grid: still held for a step
    ([0.0, 0.3], 0.1, [0, 0, 0, 1]),  # 0.3 / 0.1 = 2.9999999999999996: no step lost to rounding
    ([0.0], DT, [0]),
]


@pytest.mark.parametrize("times, dt, rows", HOLDS)
def test_a_time_column_is_held_onto_the_control_period(times, dt, rows, tmp_path):
    values = np.column_stack([0.1 * np.arange(1, len(times) + 1), -0.05 * np.arange(1, len(times) + 1)])
    text = "t,v_d,w_d\n" + "".join(f"{t!r},{v!r},{w!r}\n" for t, (v, w) in zip(times, values.tolist(), strict=True))
    got = cmd.load_pattern(_write(tmp_path, text.encode()), dt=dt)
    assert (got == values[rows]).all(), got


BAD_TIMES = [
    (b"0,0,0\n0,0.1,0\n", "line 3, column t: 0 s is not after line 2's 0 s; times must increase"),
    (b"0,0,0\n1,0.1,0\n0.5,0,0\n", "line 4, column t: 0.5 s is not after line 3's 1 s"),
    (b"0,0,0\nnan,0.1,0\n", "line 3, column t: nan is not finite"),
    (b"0,0,0\ninf,0.1,0\n", "line 3, column t: inf is not finite"),
    (b"0,0,0\n1,0.1\n", "line 3: 2 column(s) in '1,0.1'; expected 3, t,v_d,w_d"),
]


@pytest.mark.parametrize("rows, words", BAD_TIMES)
def test_times_that_do_not_increase_or_are_not_finite_are_refused_naming_the_line(rows, words, tmp_path):
    p = _write(tmp_path, b"t,v_d,w_d\n" + rows)
    with pytest.raises(ValueError) as exc:
        cmd.load_pattern(p, dt=DT)
    assert words in str(exc.value), str(exc.value)


BAD_ARRAYS = [
    (np.array([[0.1, 0.0], [np.nan, 0.0]]), "row 1, column 0 (v_d): nan is not finite"),
    (np.array([[0.1, 0.0], [0.1, 0.0], [0.1, -np.inf]]), "row 2, column 1 (w_d): -inf is not finite"),
    (np.array([[1e308, 0.0]]), f"row 0, column 0 (v_d): 1e+308 m/s is outside the allowed range [-{VMAX}, {VMAX}]"),
    (np.array([[0.0, 0.0], [0.0, 2000.0]]), "row 1, column 1 (w_d): 2000 rad/s is outside"),
    (np.zeros((3, 3)), "expected an (N, 2) array of commands v_d,w_d with 1 <= N <= 1000000, got shape (3, 3)"),
    (np.zeros((0, 2)), "got shape (0, 2)"),
    (np.zeros(4), "got shape (4,)"),
    (np.zeros((cmd.MAX_STEPS + 1, 2)), "got shape (1000001, 2)"),
]


@pytest.mark.parametrize("arr, words", BAD_ARRAYS, ids=[w[:30] for _, w in BAD_ARRAYS])
def test_npy_files_and_api_arrays_are_checked_alike(arr, words, tmp_path):
    p = tmp_path / "p.npy"
    np.save(p, arr)
    with pytest.raises(ValueError) as exc:
        cmd.load_pattern(p, dt=DT)
    assert f"'{p}'" in str(exc.value) and words in str(exc.value), str(exc.value)
    with pytest.raises(ConfigError) as exc:  # what wmr.velocity(loop, array) and velocity_test(pattern=array) run
        pattern_commands(arr)
    assert words in str(exc.value), str(exc.value)


def test_an_npy_pattern_is_read_as_it_is(tmp_path):
    arr = np.array([[0.1, 0.0], [cmd.V_MAX, -cmd.W_MAX], [-0.5, 0.25]])
    np.save(tmp_path / "p.npy", arr)
    assert (cmd.load_pattern(tmp_path / "p.npy", dt=DT) == arr).all()
    assert (pattern_commands(str(tmp_path / "p.npy")) == arr).all()


@pytest.mark.parametrize("pattern", ["eq99", "p.txt", 5, [["a", "b"]], {"v": 1.0}])
def test_pattern_commands_refuses_anything_else_as_bad_input(pattern, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError, match="pattern|array"):
        pattern_commands(pattern)


SPAN = f"a pattern may span at most {(cmd.MAX_STEPS - 1) * DT:g} s ({cmd.MAX_STEPS} control steps of {DT:g} s)"
FAR_TIMES = [
    (b"0,0.1,0.1\n1e308,0.1,0.1\n", "line 3, column t: 1e+308 s"),  # rel / dt overflows to inf
    (b"-1e308,0.1,0.1\n1e308,0.1,0.1\n", "line 3, column t: 1e+308 s is inf s after"),  # t - t0 overflows
    (b"0,0,0\n1e9,0.1,0\n", "line 3, column t: 1e+09 s"),
    (b"0,0,0\n1,0.1,0\n20000,0.1,0\n", "line 4, column t: 20000 s"),  # just past the bound
]


@pytest.mark.parametrize("rows, words", FAR_TIMES)
def test_a_time_past_the_longest_pattern_is_refused_naming_its_line(rows, words, tmp_path, capsys):
    p, out = _write(tmp_path, b"t,v_d,w_d\n" + rows), tmp_path / "out"
    with pytest.raises(ValueError) as exc:
        cmd.load_pattern(p, dt=DT)
    assert words in str(exc.value) and SPAN in str(exc.value), str(exc.value)
    code, stdout, err = cli(["velocity-test", "--loop", "lqr", "--pattern", str(p), "--out", str(out)], capsys)
    assert code == 2 and f"--pattern: '{p}' " in err and words in err, err
    assert "Traceback" not in err and not out.exists()


def test_a_pattern_of_the_longest_span_is_held():
    t = [0.0, (cmd.MAX_STEPS - 1) * DT]
    assert len(cmd.hold(t, [[0.1, 0.0], [0.2, 0.0]], DT)) == cmd.MAX_STEPS


@pytest.mark.parametrize(
    "data, words",
    [
        (b"v_d,w_d\n0.1,0\nnan,0\n", "line 3, column v_d: nan is not finite"),
        (b"0.1,0\n1e308,0.1\n", "line 2, column v_d: 1e+308 m/s is outside the allowed range"),
        (b"t,v_d,w_d\n0,0.1,0\n0,0.2,0\n", "line 3, column t: 0 s is not after line 2's 0 s"),
        (b"w_d,v_d\n0,0.1\n", "header 'w_d,v_d'"),
    ],
)
def test_the_command_refuses_a_bad_pattern_file_before_any_work(data, words, tmp_path, capsys):
    p, out = _write(tmp_path, data), tmp_path / "out"
    code, stdout, err = cli(["velocity-test", "--loop", "lqr", "--pattern", str(p), "--out", str(out)], capsys)
    assert code == 2 and f"--pattern: '{p}' " in err and words in err, err
    assert "Traceback" not in err and not out.exists() and not stdout


@pytest.mark.parametrize(
    "data, commands",
    [
        (b"v_d,w_d\n0.1,0\n0.2,0.1\n", [[0.1, 0], [0.2, 0.1]]),
        (b"t,v_d,omega_d\n0,0.1,0\n0.05,0.2,0.1\n", [[0.1, 0]] * 3 + [[0.2, 0.1]]),
    ],
)
def test_the_command_runs_the_commands_of_a_pattern_file(data, commands, tmp_path, capsys):
    p, out = _write(tmp_path, data), tmp_path / "out"
    code, stdout, err = cli(
        ["velocity-test", "--loop", "lqr", "--pattern", str(p), "--out", str(out), "--no-rerun", "--quiet"], capsys
    )
    assert code == 0, err
    assert (np.load(out / "trajectories.npz")["R_d"] == np.array(commands)).all()
    assert "RMS v" in stdout


@pytest.mark.parametrize(
    ("key", "value"),
    one_of_each(
        [
            (k, v)
            for v in (float("inf"), float("nan"), float("-inf"))
            for k in ("rms_v", "rms_w", "rms_v_settled", "rms_w_settled")
        ]
    ),
)
def test_a_velocity_test_with_non_finite_metrics_is_not_reported_as_a_result(key, value, tmp_path, capsys, monkeypatch):
    from wmr_sim.studies import experiments

    real = experiments.velocity_test

    def spoilt(*args, **kwargs):  # a loop or plant whose error overflows (the bound keeps commands from doing it)
        m = real(*args, **kwargs)
        m[f"velocity_test.{key}"] = value
        return m

    monkeypatch.setattr(experiments, "velocity_test", spoilt)
    p, out = _write(tmp_path, b"0.1,0\n0.1,0\n"), tmp_path / "out"
    code, stdout, err = cli(
        ["velocity-test", "--loop", "lqr", "--pattern", str(p), "--out", str(out), "--no-rerun"], capsys
    )
    assert code == 1, err
    assert f"metrics are not finite ({key} = {value})" in err and "RMS v" not in stdout, (stdout, err)
    assert json.loads((out / "metrics.json").read_text())  # what ran is kept to look at


def test_the_api_reads_a_pattern_file_as_the_command_does_and_refuses_a_bad_one(tmp_path):
    from conftest import Deadbeat

    import wmr_sim as wmr

    p = _write(tmp_path, b"t,v_d,w_d\n0,0.1,0\n0.04,0.2,-0.1\n")
    settings = {"train": {"plant": "nominal"}}
    ep, row = wmr.velocity(Deadbeat(), str(p), settings=settings)
    assert (ep.R_d == np.array([[0.1, 0], [0.1, 0], [0.2, -0.1]])).all() and np.isfinite(row["rms_v"])
    for bad in (
        np.array([[0.1, 0.0], [np.nan, 0.0]]),
        np.array([[1e308, 0.0]]),
        str(_write(tmp_path, b"w_d,v_d\n0,0\n")),
    ):
        with pytest.raises(ConfigError):
            wmr.velocity(Deadbeat(), bad, settings=settings)
