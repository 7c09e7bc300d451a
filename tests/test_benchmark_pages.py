"""The benchmarks that generate docs/results pages: what a page says comes from the points it was given, and the
contact variants of the fidelity page really are the settings they name."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import mujoco
import pytest

_BENCH = Path(__file__).resolve().parent.parent / "benchmarks"


def _load(name: str):
    if str(_BENCH) not in sys.path:  # the scripts import their shared `_pages` as a sibling
        sys.path.insert(0, str(_BENCH))
    spec = importlib.util.spec_from_file_location(f"bench_{name}", _BENCH / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


INFO = {"version": "0", "python": "3", "machine": {"cpus": 2}, "finished": "now", "wall_s": 1.0, "git": None}


def _point(variant: str, seed: int, v: float, **kw) -> dict:
    return {
        "variant": variant,
        "seed": seed,
        "cycles": 5,
        "eq27_rms_v": v,
        "eq27_rms_w": 2 * v,
        "eq28_rms_v": v,
        "eq28_rms_w": v,
        "eq28_rms_v_settled": v,
        "eq28_rms_w_settled": v,
        "eq28_torque_rate_rms": 1.0,
        "eq28_256_rms_v_settled": v,
        "eq28_256_rms_w_settled": v,
        **kw,
    }


def test_the_options_page_means_the_seeds_that_learned_and_names_where_the_others_diverged():
    vo = _load("vnc_options")
    rows = [
        _point("dhp", 0, 0.002),
        _point("dhp", 1, 0.004),
        {"variant": "dhp", "seed": 2, "cycles": 5, "diverged": "x", "diverged_cycle": 3},
        *(_point(v, s, 0.01) for v in ("a0.3", "a0.6", "a1.6", "ts20", "xs2.5") for s in (0, 1, 2)),
    ]
    names = [v for v, _ in vo.TABLES["defaults"][1]]
    summ = {"cycles": 5, "seeds": [0, 1, 2], "summary": vo._summary(rows, names, [0, 1, 2]), "tables": ["defaults"]}
    text = vo.page(summ, "cmd", INFO)
    dhp = next(line for line in text.splitlines() if "(`dhp`)" in line)
    assert "| 1/3 (cycle 3) | 0.0030 / 0.0060 |" in dhp  # the mean of the two that learned, not of three
    assert "## The paper's VNC about its defaults" in text
    # the tables not asked for and not complete (the options' has dhp alone) are named once, not each as "not run"
    assert "## The options one by one" not in text
    assert text.rstrip().endswith("options, weights, designs, shipped, idhp.")
    # asked for, a table is shown with what of it has not run
    summ["tables"] = ["defaults", "options"]
    assert "Not run with these seeds and cycles: `preview`," in vo.page(summ, "cmd", INFO)


def test_a_page_shows_the_tables_the_command_names_and_those_of_its_single_variants():
    vo = _load("vnc_options")
    # "shipped" names variants the options' and the weights' tables hold too: those tables were not asked for
    assert vo._tables("shipped") == ["shipped"]
    assert vo._tables("defaults,pm_qv2") == ["defaults"]
    assert vo._tables("pm_qv2,preview") == ["options", "weights"]


def test_a_test_that_gave_no_number_is_left_out_of_the_mean_and_said():
    vo = _load("vnc_options")
    rows = [_point("a0.3", 0, 0.002), _point("a0.3", 1, 0.004, eq28_rms_v_settled=float("nan"))]
    s = vo._summary(rows, ["a0.3"], [0, 1])["a0.3"]
    assert vo._cell(s, "eq28_rms_v_settled") == "0.0020 (1 of 2 seeds)"
    assert vo._cell(s, "eq27_rms_v") == "0.0030"


@pytest.mark.parametrize("name", ["default", "impratio", "solref", "ours"])
def test_each_contact_of_the_fidelity_page_loads_with_the_settings_it_names(tmp_path, name):
    bp = _load("bench_plant")
    _, solref, impratio = bp.CONTACTS[name]
    scene = bp._scene(tmp_path, solref, impratio)
    m = mujoco.MjModel.from_xml_path(str(scene))
    ours = mujoco.MjModel.from_xml_path(str(bp.DEFAULT_SCENE))
    assert m.opt.impratio == float(impratio)
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    assert tuple(m.geom_solref[floor]) == tuple(float(x) for x in solref.split())
    # nothing else of the robot changed
    assert m.nbody == ours.nbody and m.ngeom == ours.ngeom
    assert (m.body_mass == ours.body_mass).all() and (m.geom_friction == ours.geom_friction).all()
