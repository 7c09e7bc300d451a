"""numba's cache of our compiled functions is stamped with a hash of every source with compiled code
(`wmr_sim.controllers.jit`): numba itself keys a function on its own file, so an edit of a compiled helper in another
module (the nominal model's ZOH, inlined in the VNC's kernels) would otherwise load stale machine code."""

from __future__ import annotations

import pickle
import shutil
from pathlib import Path

import pytest
from conftest import fresh_python
from wmr_sim.controllers import jit

PKG, CTL = jit.folders()
CROSS_TRACK = """
import numpy as np
from wmr_sim.controllers import jit
from wmr_sim.tasks import metrics as m
{edit}
m.cross_track(np.zeros((2, 2)), np.array([[0.0, 1.0], [1.0, 1.0]]))
print(m._cross_track._cache.cache_path, sum(m._cross_track.stats.cache_hits.values()))
"""


def test_an_edit_of_a_compiled_helper_changes_the_tag(tmp_path):
    pkg, ctl = tmp_path / "wmr_sim", tmp_path / "controllers"
    pkg.mkdir()
    for name in jit.NUMBA_SOURCES:
        if name != "controllers":
            (pkg / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(PKG / name, pkg / name)
    shutil.copytree(CTL, ctl, ignore=shutil.ignore_patterns("__pycache__"))
    before = jit.numba_sources_tag(pkg, ctl)
    assert before == jit.numba_sources_tag(PKG, CTL)  # the copy is the package
    f = ctl / "nominal.py"
    f.write_text(f.read_text() + "\n# an edit of the helper the kernels inline\n")
    assert jit.numba_sources_tag(pkg, ctl) != before
    f = pkg / "tasks" / "metrics.py"
    f.write_text(f.read_text() + "\n")
    assert len({before, jit.numba_sources_tag(pkg, ctl)}) == 2


@pytest.mark.slow
def test_a_compiled_function_is_cached_under_the_hash_of_every_compiled_source(tmp_path):
    """Its first call hashes the sources and saves the machine code stamped with that hash; the next process loads
    it; a process that sees other sources (a changed hash) compiles afresh."""
    xdg = {"XDG_CACHE_HOME": str(tmp_path / "xdg"), "NUMBA_CACHE_DIR": None}
    first = fresh_python(CROSS_TRACK.format(edit=""), **xdg).split()
    folder = Path(first[0])
    assert folder.parent == tmp_path / "xdg" / "wmr-dhp" / "numba" and first[1] == "0"
    (index,) = folder.glob("*_cross_track*.nbi")
    with index.open("rb") as f:
        pickle.load(f)  # numba's version
        assert pickle.loads(f.read())[0] == jit.numba_sources_tag(PKG, CTL)
    assert fresh_python(CROSS_TRACK.format(edit=""), **xdg).split() == [str(folder), "1"]  # loaded, not compiled
    edited = CROSS_TRACK.format(edit="jit.sources_tag = lambda: 'an edited source'")
    assert fresh_python(edited, **xdg).split() == [str(folder), "0"]  # other sources: compiled afresh


def test_a_users_numba_cache_dir_is_the_base_and_a_child_keeps_it(tmp_path):
    code = "from wmr_sim.tasks import metrics as m; print(m._cross_track._cache.cache_path)"
    mine = {"NUMBA_CACHE_DIR": str(tmp_path / "mine")}
    assert Path(fresh_python(code, **mine).strip()).parent == tmp_path / "mine" / "wmr-dhp"
    # a child of such a process (a spawned worker) gets the same folder
    nested = "import subprocess, sys; subprocess.run([sys.executable, '-c', " + repr(code) + "])"
    assert Path(fresh_python("import wmr_sim; " + nested, **mine).strip()).parent == tmp_path / "mine" / "wmr-dhp"


def test_an_unwritable_cache_folder_leaves_numba_its_own_choice(tmp_path):
    blocker = tmp_path / "xdg"
    blocker.write_text("a file where the cache folder would go")
    code = "from wmr_sim.tasks import metrics as m; print(m._cross_track._cache.cache_path)"
    where = fresh_python(code, XDG_CACHE_HOME=str(blocker), NUMBA_CACHE_DIR=None).strip()
    assert str(tmp_path) not in where and Path(where).name == "__pycache__"
