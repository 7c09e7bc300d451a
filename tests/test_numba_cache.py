"""numba's cache is keyed on a hash of every source with compiled code (`wmr_sim._numba_cache_dir`): numba itself
keys a function on its own file's stamp, so an edit of a compiled helper in another module (the nominal model's
ZOH, inlined in the VNC's kernels) would otherwise load stale machine code."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import wmr_sim

PKG = Path(wmr_sim.__file__).resolve().parent
CTL = PKG / "controllers" if (PKG / "controllers").is_dir() else PKG.parent / "controllers"


def test_an_edit_of_a_compiled_helper_changes_the_cache_folder(tmp_path):
    pkg, ctl = tmp_path / "wmr_sim", tmp_path / "controllers"
    pkg.mkdir()
    for name in wmr_sim.NUMBA_SOURCES:
        if name != "controllers":
            (pkg / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(PKG / name, pkg / name)
    shutil.copytree(CTL, ctl, ignore=shutil.ignore_patterns("__pycache__"))
    before = wmr_sim.numba_sources_tag(pkg, ctl)
    assert before == wmr_sim.numba_sources_tag(PKG, CTL)  # the copy is the package
    f = ctl / "nominal.py"
    f.write_text(f.read_text() + "\n# an edit of the helper the kernels inline\n")
    assert wmr_sim.numba_sources_tag(pkg, ctl) != before
    f = pkg / "tasks" / "metrics.py"
    f.write_text(f.read_text() + "\n")
    assert len({before, wmr_sim.numba_sources_tag(pkg, ctl)}) == 2


def test_numba_uses_the_folder_and_a_users_choice_is_kept_as_its_base(tmp_path):
    code = "import wmr_sim, numba, os; print(numba.config.CACHE_DIR); print(os.environ['NUMBA_CACHE_DIR'])"
    tag = wmr_sim.numba_sources_tag(PKG, CTL)
    env = {k: v for k, v in os.environ.items() if not k.endswith("NUMBA_CACHE_DIR") and not k.startswith("WMR_NUMBA")}
    env["XDG_CACHE_HOME"] = str(tmp_path / "xdg")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    assert out.split() == [str(tmp_path / "xdg" / "wmr-dhp" / "numba" / tag)] * 2
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "mine")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    assert out.split() == [str(tmp_path / "mine" / f"wmr-{tag}")] * 2
    # a child of such a process (a spawned worker) inherits the folder, not one nested in it
    nested = "import subprocess, sys; subprocess.run([sys.executable, '-c', " + repr(code) + "])"
    out = subprocess.run(
        [sys.executable, "-c", "import wmr_sim; " + nested], env=env, capture_output=True, text=True, check=True
    ).stdout
    assert out.split() == [str(tmp_path / "mine" / f"wmr-{tag}")] * 2


def test_an_unwritable_cache_folder_leaves_numba_its_own_choice(tmp_path):
    blocker = tmp_path / "xdg"
    blocker.write_text("a file where the cache folder would go")
    env = {k: v for k, v in os.environ.items() if not k.endswith("NUMBA_CACHE_DIR") and not k.startswith("WMR_NUMBA")}
    env["XDG_CACHE_HOME"] = str(blocker)
    code = "import wmr_sim, os; print(os.environ.get('NUMBA_CACHE_DIR', 'unset'))"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    assert out.split() == ["unset"]
