"""The paper's DHP stays bit for bit: torques and weights of four golden runs (`benchmarks/golden_dhp.py`:
4 nominal eq. (27) cycles, 300 MuJoCo steps, a saturated eq. (28), a batch of three seeds) against the stored ones.

Bit for bit on the kind of machine that stored them (CPU model, NumPy and MuJoCo versions); elsewhere to 1e-9
relative (BLAS kernels, chosen per CPU, may round the last bit differently). Regenerate only for a deliberate
change of DHP's numbers: ``python benchmarks/golden_dhp.py --write``, and say why in the commit."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

_BENCH = Path(__file__).resolve().parent.parent / "benchmarks" / "golden_dhp.py"


def _golden_module():
    spec = importlib.util.spec_from_file_location("golden_dhp", _BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def golden():
    mod = _golden_module()
    with np.load(mod.GOLDEN) as ref:
        stored = {k: ref[k] for k in ref.files}
    return mod, stored, mod.runs()


@pytest.mark.parametrize("run", ["nominal_eq27", "mujoco", "saturated", "batch"])
def test_dhp_is_what_it_was(golden, run):
    mod, stored, got = golden
    same_machine = str(stored["_cpu"]) == mod.cpu()
    keys = [k for k in stored if k.startswith(run + ".")]
    assert keys
    for k in keys:
        assert got[k].shape == stored[k].shape, k
        if same_machine:
            assert got[k].tobytes() == stored[k].tobytes(), f"{k}: max |diff| {np.max(np.abs(got[k] - stored[k]))}"
        else:
            np.testing.assert_allclose(got[k], stored[k], rtol=1e-9, atol=1e-10, err_msg=k)


def test_the_saturated_run_saturates_and_learning_moved_the_weights(golden):
    _, stored, _ = golden
    assert (np.abs(stored["saturated.torque"]) >= 6.0 - 1e-12).mean() > 0.05
    assert stored["batch.rms_v"][1].max() < stored["batch.rms_v"][0].min()  # every member learned in cycle 2
