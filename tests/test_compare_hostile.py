"""`wmr compare` against hostile controllers and inputs: a controller file spelt two ways is one controller, a
bad --merge table is refused naming its file, a controller that exits, kills its process or is interrupted keeps
the finished rows on disk and names the cause."""

from __future__ import annotations

import pytest

from wmr_sim.cli.main import main
from wmr_sim.settings import build
from wmr_sim.studies import compare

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
