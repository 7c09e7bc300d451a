"""Path CSV files are read exactly or refused with a one-line ValueError (wmr_sim.tasks.paths.load_csv, check_points).

A table of file contents → the points read, or a fragment of the error; then property-based tests (hypothesis):
any valid path written with repr floats reads back bit for bit, and arbitrary text never raises anything but
ValueError.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wmr_sim.tasks import paths

BOM = b"\xef\xbb\xbf"

# file bytes → the exact points read (a list) or a fragment of the ValueError's message (a str)
CASES = {
    "plain": (b"0,0\n1,0\n1,2\n", [[0, 0], [1, 0], [1, 2]]),
    "header": (b"x,y\n0,0\n1.5,2\n", [[0, 0], [1.5, 2]]),
    "header_named_otherwise": (b'"X [m]","Y [m]"\n0,0\n1,1\n', [[0, 0], [1, 1]]),
    "comments_and_blank_lines_before_the_header": (b"# made by hand\n\nx,y\n0,0\n1,1\n", [[0, 0], [1, 1]]),
    "bom": (BOM + b"0,0\n1,1\n", [[0, 0], [1, 1]]),  # the first waypoint is not lost
    "bom_and_header": (BOM + b"x,y\n0,0\n1,1\n", [[0, 0], [1, 1]]),
    "trailing_blank_lines": (b"0,0\n1,1\n\n\n  \n", [[0, 0], [1, 1]]),
    "spaces_around_numbers": (b"  0 ,\t0  \n 1.5 , -2e-1\n", [[0, 0], [1.5, -0.2]]),
    "windows_line_endings": (b"x,y\r\n0,0\r\n1,1\r\n", [[0, 0], [1, 1]]),
    "old_mac_line_endings": (b"0,0\r1,1\r", [[0, 0], [1, 1]]),
    "no_final_newline": (b"0,0\n1,1", [[0, 0], [1, 1]]),
    "at_the_bound": (b"-10000,0\n-10000,10000\n", [[-1e4, 0], [-1e4, 1e4]]),
    "too_long": (b"-10000,0\n10000,10000\n", "the path is 2.236e+04 m long; a path may be at most 10000 m"),
    "typo_in_the_first_line": (b"0,0o\n1,1\n2,2\n", "line 1: expected two numbers x,y, got '0,0o' (only a first"),
    "typo_later": (b"x,y\n0,0\n1,l\n2,2\n", "line 3: expected two numbers x,y, got '1,l'"),
    "header_after_data": (b"0,0\nx,y\n1,1\n", "line 2: expected two numbers x,y, got 'x,y'"),
    "quoted_numbers_are_no_header": (b'"0","0"\n1,1\n2,2\n', "line 1: expected two numbers x,y"),
    "bom_in_the_middle": (b"0,0\n" + BOM + b"1,1\n", "line 2: expected two numbers x,y, got '\\ufeff1,1'"),
    "header_y_x": (b"y,x\n0,0\n1,1\n", "line 1: header 'y,x' names y first"),
    "three_columns": (b"x,y\n0,0,0\n1,1,1.57\n", "line 2: 3 column(s) in '0,0,0'; expected exactly 2, x,y"),
    "three_column_header": (b"x,y,heading\n0,0,0\n1,1,1.57\n", "line 1: 3 column(s) in 'x,y,heading'"),
    "trailing_comma": (b"0,0,\n1,1,\n", "line 1: 3 column(s)"),
    "one_column": (b"0,0\n1\n", "line 2: 1 column(s) in '1'"),
    "semicolons": (b"0;0\n1;1\n", "line 1: 1 column(s) in '0;0'"),
    "decimal_commas": (b"0,5,1,5\n2,0,3,0\n", "line 1: 4 column(s)"),
    "empty_cell": (b"0,0\n1,\n", "line 2: expected two numbers x,y, got '1,'"),
    "underscore_digits": (b"0,0\n1_000,1\n", "line 2: expected two numbers x,y"),
    "empty_file": (b"", "holds 0 waypoint(s); a path needs at least 2"),
    "only_blank_lines": (b"\n\r\n  \n", "holds 0 waypoint(s)"),
    "header_only": (b"x,y\n", "holds 0 waypoint(s) (header 'x,y' skipped); a path needs at least 2"),
    "one_point": (b"x,y\n1,2\n", "holds 1 waypoint(s) (header 'x,y' skipped); a path needs at least 2"),
    "one_point_repeated": (b"1,2\n1,2\n1,2\n", "all 3 waypoints are the same point; a path needs at least 2 distinct"),
    "nan": (b"0,0\nnan,1\n", "line 2: expected two finite numbers x,y, got 'nan,1'"),
    "inf": (b"0,0\n1,-inf\n", "line 2: expected two finite numbers x,y"),
    "overflow": (b"0,0\n1e999,1\n", "line 2: expected two finite numbers x,y"),
    "1e12": (b"0,0\n1e12,0\n", "line 2: '1e12,0' lies beyond \u00b110000 m"),
    "just_beyond_the_bound": (b"0,0\n0,-10000.000001\n", "line 2: '0,-10000.000001' lies beyond"),
    "1mm": (b"0,0\n0.001,0\n", "the path is 0.001 m long; a path needs at least 0.1 m to drive"),
    "non_utf8": (b"x,y\n0,0\n1,\xb5\n", "line 3: not UTF-8 text at byte offset 10 (b'\\xb5'); save the file as UTF-8"),
    "non_utf8_after_bom": (BOM + b"\xff0,0\n", "line 1: not UTF-8 text at byte offset 3 (b'\\xff')"),
    "utf16": ("x,y\n0,0\n1,1\n".encode("utf-16"), "line 1: not UTF-8 text at byte offset 0"),
    "latin1_header": ("x [µm],y\n0,0\n1,1\n".encode("latin-1"), "line 1: not UTF-8 text at byte offset 3"),
}


@pytest.mark.parametrize("content, expected", CASES.values(), ids=CASES.keys())
def test_path_file_table(tmp_path, content, expected):
    f = tmp_path / "p.csv"
    f.write_bytes(content)
    if isinstance(expected, list):
        got = paths.load_csv(f)
        assert got.dtype == np.float64 and got.shape == (len(expected), 2)
        np.testing.assert_array_equal(got, expected)
        np.testing.assert_array_equal(paths.get(str(f)), expected)
        return
    for read in (paths.load_csv, lambda f: paths.get(str(f))):
        with pytest.raises(ValueError) as exc:
            read(f)
        msg = str(exc.value)
        assert expected in msg and repr(str(f)) in msg, msg
        assert "\n" not in msg  # one line: the CLI prints it as `--path: <message>`


def test_a_long_bad_line_is_cut_in_the_message(tmp_path):
    f = tmp_path / "p.csv"
    f.write_text("0,0\n1," + "9" * 10_000 + "x\n")
    with pytest.raises(ValueError, match=r"line 2: expected two numbers") as exc:
        paths.load_csv(f)
    assert len(str(exc.value)) < 300


def test_check_points_refuses_arrays_as_files_are():
    good = np.array([[0.0, 0.0], [1.0, 0.5]])
    assert paths.check_points(good) is good  # a float array is returned as it is
    np.testing.assert_array_equal(paths.check_points([[0, 0], [1, 0.5]]), good)
    for name in paths.BUILTIN:  # the built-in paths pass
        paths.check_points(paths.get(name))
    bad = {
        "expected an (N, 2) array": [[0, 0, 0], [1, 1, 1]],
        "got shape (4,)": [0, 0, 1, 1],
        "holds 1 waypoint(s); a path needs at least 2": [[0, 0]],
        "waypoint 1 (nan, 1.0) is not finite": [[0, 0], [math.nan, 1]],
        "waypoint 1 (1000000000000.0, 0.0) lies beyond \u00b110000 m": [[0, 0], [1e12, 0]],
        "all 2 waypoints are the same point": [[3, 3], [3, 3]],
        "the path is 0.001 m long; a path needs at least 0.1 m": [[0, 0], [0, 0.001]],
        "the path is 2e+04 m long; a path may be at most 10000 m": [[-1e4, 0], [1e4, 0]],
        "holds 200001 waypoints; a path may have at most 200000": np.c_[np.arange(200_001) * 1e-3, np.zeros(200_001)],
    }
    for needle, pts in bad.items():
        with pytest.raises(ValueError) as exc:
            paths.check_points(pts, source="my path")
        assert str(exc.value).startswith("my path") and needle in str(exc.value), str(exc.value)
    with pytest.raises(ValueError, match="expected an"):
        paths.check_points([[0, 0], [1]])  # ragged
    with pytest.raises(ValueError, match="expected an"):
        paths.check_points([["a", "b"], ["c", "d"]])


def test_the_bounds_are_module_constants():
    assert paths.MAX_COORD == 1e4 and paths.MIN_LENGTH == 0.1 and paths.MAX_LENGTH == 1e4
    # a path just at the maximum length is read; one just over it is refused
    paths.check_points([[0, 0], [1e4, 0]])
    with pytest.raises(ValueError, match="at most 10000 m"):
        paths.check_points([[0, 0], [1e4, 0], [1e4, 1e-3]])
    # a path just at the minimum length is read; one just under it is refused
    np.testing.assert_array_equal(paths.check_points([[0, 0], [0.1, 0]]), [[0, 0], [0.1, 0]])
    with pytest.raises(ValueError, match="m long"):
        paths.check_points([[0, 0], [0.0999, 0]])


# ------------------------------------------------------------------------------------------ property-based
hypothesis = pytest.importorskip("hypothesis")
st = pytest.importorskip("hypothesis.strategies")
given, settings, assume = hypothesis.given, hypothesis.settings, hypothesis.assume

COORD = st.floats(-paths.MAX_COORD, paths.MAX_COORD, allow_nan=False, allow_infinity=False)


def _within_length(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Points drawn over ±MAX_COORD are mostly longer than MAX_LENGTH (filtering them out starves hypothesis):
    such a path is shrunk towards its first point until it is not (a convex combination stays within ±MAX_COORD)."""
    pts = np.array(points, dtype=float)
    length = _length(pts)
    if length > paths.MAX_LENGTH:
        pts = pts[0] + (pts - pts[0]) * (0.99 * paths.MAX_LENGTH / length)
        pts = np.clip(pts, -paths.MAX_COORD, paths.MAX_COORD)
    return [tuple(map(float, p)) for p in pts]


POINTS = st.lists(st.tuples(COORD, COORD), min_size=2, max_size=50).map(_within_length)
FAST = settings(max_examples=100, deadline=None)


def _length(pts: np.ndarray) -> float:
    return float(np.hypot(*np.diff(pts, axis=0).T).sum())


@FAST
@given(points=POINTS, header=st.booleans(), bom=st.booleans(), eol=st.sampled_from(["\n", "\r\n"]))
def test_any_valid_path_reads_back_bit_for_bit(tmp_path_factory, points, header, bom, eol):
    expected = np.array(points, dtype=float)
    assume(paths.MIN_LENGTH <= _length(expected) <= paths.MAX_LENGTH)
    lines = (["x,y"] if header else []) + [f"{x!r},{y!r}" for x, y in points]
    f = tmp_path_factory.mktemp("roundtrip") / "p.csv"
    f.write_bytes((BOM if bom else b"") + (eol.join(lines) + eol).encode())
    got = paths.load_csv(f)
    assert got.shape == expected.shape and got.tobytes() == expected.tobytes()  # -0.0 and subnormals too


NUMBERISH = st.one_of(
    st.floats().map(repr), st.integers(-20_000, 20_000).map(str), st.sampled_from(["", " ", "x", "y", "nan", "1e999"])
)
LINE = st.one_of(
    st.text(max_size=30),
    st.lists(NUMBERISH, min_size=1, max_size=3).map(",".join),
    st.tuples(COORD, COORD).map(lambda p: f"{p[0]!r},{p[1]!r}"),
)


@FAST
@given(lines=st.lists(LINE, max_size=12), eol=st.sampled_from(["\n", "\r\n", "\r"]), bom=st.booleans())
def test_any_text_is_read_as_valid_points_or_refused_with_a_value_error(tmp_path_factory, lines, eol, bom):
    f = tmp_path_factory.mktemp("text") / "p.csv"
    f.write_bytes((BOM if bom else b"") + eol.join(lines).encode("utf-8", "surrogatepass"))
    _read_or_refuse(f)


@FAST
@given(data=st.binary(max_size=200))
def test_any_bytes_are_read_as_valid_points_or_refused_with_a_value_error(tmp_path_factory, data):
    f = tmp_path_factory.mktemp("bytes") / "p.csv"
    f.write_bytes(data)
    _read_or_refuse(f)


def _read_or_refuse(f):
    try:
        pts = paths.load_csv(f)
    except ValueError as exc:
        assert "\n" not in str(exc) and repr(str(f)) in str(exc)
        return
    assert pts.ndim == 2 and pts.shape[1] == 2 and len(pts) >= 2
    assert np.isfinite(pts).all() and (np.abs(pts) <= paths.MAX_COORD).all()
    assert paths.MIN_LENGTH <= _length(pts) <= paths.MAX_LENGTH
