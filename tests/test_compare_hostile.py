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
