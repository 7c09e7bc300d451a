"""Importing the package or any controller has no side effects beyond itself: no Gymnasium, MuJoCo, torch, Rerun
or study is loaded, no source is hashed for numba's cache (ours or numba's own) and no cache folder is made; the
Gymnasium ids and numba's cache locator still arrive when gymnasium or numba is imported (`wmr_sim/__init__.py`).
That the cache still follows the sources: tests/test_numba_cache.py; the ids: tests/test_gym_env.py."""

from __future__ import annotations

import json

import pytest
from conftest import fresh_python
from wmr_sim.controllers import jit

HEAVY = ("gymnasium", "mujoco", "torch", "rerun")
CONTROLLERS = ",".join(f"wmr_sim.controllers.{f.stem}" for f in sorted(jit.folders()[1].glob("*.py")))
PROBE = """
import json, sys
import {modules}
from numba.core import caching
from wmr_sim.controllers import jit
print(json.dumps({{
    "loaded": sorted(m for m in sys.modules if m.split(".")[0] in {heavy!r} or m.startswith("wmr_sim.studies")),
    "hashed": jit.sources_tag.cache_info().currsize + caching._hash_source_file.cache_info().currsize,
}}))
"""


@pytest.mark.parametrize("modules", ["wmr_sim", CONTROLLERS], ids=["wmr_sim", "every controller"])
def test_importing_the_package_or_every_controller_loads_nothing_heavy_and_hashes_nothing(modules, tmp_path):
    out = fresh_python(PROBE.format(modules=modules, heavy=HEAVY), XDG_CACHE_HOME=str(tmp_path), NUMBA_CACHE_DIR=None)
    assert json.loads(out) == {"loaded": [], "hashed": 0}
    assert not any(tmp_path.iterdir())  # no cache folder until a compiled function runs


def test_a_look_up_that_does_not_import_leaves_the_hook_to_the_import():
    """`importlib.util.find_spec` (an availability check) does not use up the hook that registers the ids."""
    code = (
        "import importlib.util, wmr_sim\nassert importlib.util.find_spec('gymnasium')\n"
        "import gymnasium\nprint('WMR-Velocity-v0' in gymnasium.registry)"
    )
    assert fresh_python(code).split() == ["True"]


def test_numba_imported_first_or_by_our_locator_itself_still_gets_the_locator():
    for first in ("import numba, wmr_sim", "import wmr_sim.controllers.jit", "import wmr_sim, numba"):
        code = f"{first}\nfrom numba.core import caching\nprint(caching.CompileResultCacheImpl._locator_classes[0])"
        assert "SourcesLocator" in fresh_python(code), first
