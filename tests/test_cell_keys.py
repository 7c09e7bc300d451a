"""A sweep cell's key hashes exactly what the cell uses: the settings its experiment and controller read,
the trainings and tunings it copies, and the code it runs (`wmr_sim.io.provenance`). A setting no cell reads reruns
nothing; one that some cells read reruns those; an edit of one controller's code reruns that controller's cells;
``--resume`` says which finished cells run again and why."""

from __future__ import annotations

import json
import shutil

import pytest

from wmr_sim import registry
from wmr_sim.io import provenance
from wmr_sim.settings import ConfigError
from wmr_sim.studies import sweep, sweep_plan

SWEEP = """
[sweep]
name = "keys"
controllers = ["dhp", "pi", "lqr"]
experiments = ["eq28", "cosine"]
seeds = [0, 1]
train_cycles = 4
tuning = "quick"
posture = "pnc"
{base}
[[axis]]
field = "plant.wheel_damping"
values = [0.02, 0.5]
"""


def _keys(base: str = "", **replace) -> dict[str, str]:
    text = SWEEP.format(base=base)
    for a, b in replace.items():
        text = text.replace(a, b)
    return {c.ident: c.key for c in sweep_plan.parse(text).cells}


def _changed(a: dict, b: dict) -> set[tuple[str, str]]:
    """(controller, experiment) of the cells whose key differs."""
    return {tuple(i.split("/")[1:3]) for i in a if a[i] != b[i]}


@pytest.mark.parametrize(
    "base",
    [
        "[base.compare]\nsac_steps = 10\n",  # wmr compare's own
        "[base.train]\ncheckpoint_every = 7\n",  # training bookkeeping
        "[base.compare]\nppo_seeds = 1\n",
    ],
)
def test_a_setting_no_cell_reads_reruns_nothing(base):
    assert _changed(_keys(), _keys(base)) == set()


@pytest.mark.parametrize(
    ("base", "expected"),
    [
        # the plant: every cell
        (
            "[base.plant]\nfloor_friction = 0.7\n",
            {(c, e) for c in ("dhp", "pi", "lqr") for e in ("eq28", "cosine")},
        ),
        # a drive setting: the path cells only
        ("[base.drive]\ntime_limit_factor = 3.0\n", {("dhp", "cosine"), ("pi", "cosine"), ("lqr", "cosine")}),
        ("[base.planner]\nv_ref = 0.25\n", {("dhp", "cosine"), ("pi", "cosine"), ("lqr", "cosine")}),
        # DHP's learning rate: DHP's cells, and the path cells that drive behind the PNC of DHP's training
        ("[base.vnc]\nalpha = 0.01\n", {("dhp", "eq28"), ("dhp", "cosine"), ("pi", "cosine"), ("lqr", "cosine")}),
        # the PNC's inverse model: trained with DHP (every path cell), read by no velocity cell
        ("[base.inverse]\nxi0 = 0.5\n", {("dhp", "cosine"), ("pi", "cosine"), ("lqr", "cosine")}),
    ],
)
def test_a_setting_reruns_exactly_the_cells_that_read_it(base, expected):
    assert _changed(_keys(), _keys(base)) == expected


def test_the_model_b_convention_reruns_the_loops_that_use_it_and_not_pi():
    """PI reads the nominal model's parameters but not its B convention (`wmr_sim.catalogue.build.classic_loop`)."""
    a = _keys()
    b = _keys("[base.vnc]\nmodel_b = 'paper'\n")
    changed = _changed(a, b)
    assert ("lqr", "eq28") in changed and ("dhp", "eq28") in changed
    assert ("pi", "eq28") not in changed


def test_the_tuning_grid_reruns_the_tuned_loops_only():
    assert _changed(_keys(), _keys(**{'tuning = "quick"': 'tuning = "grid"'})) == {("pi", "eq28"), ("pi", "cosine")}


def test_the_training_length_reruns_what_copies_a_training():
    changed = _changed(_keys(), _keys(**{"train_cycles = 4": "train_cycles = 5"}))
    assert changed == {("dhp", "eq28"), ("dhp", "cosine"), ("pi", "cosine"), ("lqr", "cosine")}


def test_identical_work_shares_one_key_across_axis_values():
    """Cells whose only difference is a setting their controller does not read are computed once."""
    keys = _keys(**{'field = "plant.wheel_damping"\nvalues = [0.02, 0.5]': 'field = "vnc.alpha"\nvalues = [0.1, 0.2]'})
    pi = {k for i, k in keys.items() if "/pi/eq28/" in i}
    dhp = {k for i, k in keys.items() if "/dhp/eq28/" in i}
    assert len(pi) == 2  # one per seed: PI never reads the VNC's rate
    assert len(dhp) == 4  # per seed and rate


@pytest.fixture
def edited_controllers(tmp_path, monkeypatch):
    """A copy of the controllers package whose files a test may edit; the provenance hashes read the copy."""
    src = provenance._ROOTS["wmr_sim.controllers"]
    copy = tmp_path / "controllers"
    shutil.copytree(src, copy, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setitem(provenance._ROOTS, "wmr_sim.controllers", copy)
    provenance.clear_caches()
    yield copy
    provenance.clear_caches()


@pytest.mark.slow
def test_an_edit_of_one_controllers_code_reruns_its_cells_only(edited_controllers):
    before = _keys()
    f = edited_controllers / "model_based.py"
    f.write_text(f.read_text() + "\n# an edit\n")
    provenance.clear_caches()
    assert _changed(before, _keys()) == {("lqr", "eq28"), ("lqr", "cosine")}


@pytest.mark.slow
def test_an_edit_of_the_posture_controller_reruns_the_path_cells(edited_controllers):
    fuzzy = {'posture = "pnc"': 'posture = "fuzzy"'}
    before = _keys(**fuzzy)
    f = edited_controllers / "fuzzy.py"
    f.write_text(f.read_text() + "\n# an edit\n")
    provenance.clear_caches()
    assert _changed(before, _keys(**fuzzy)) == {(c, "cosine") for c in ("dhp", "pi", "lqr")}


@pytest.mark.slow
def test_an_edit_of_the_adaptive_critic_reruns_its_trainings_and_cells(edited_controllers):
    before = _keys()
    f = edited_controllers / "vnc.py"
    f.write_text(f.read_text() + "\n# an edit\n")
    provenance.clear_caches()
    # DHP's own cells, and every path cell (the PNC comes from DHP's training); PI and LQR's velocity cells stay
    assert _changed(before, _keys()) == {("dhp", "eq28"), ("dhp", "cosine"), ("pi", "cosine"), ("lqr", "cosine")}


def test_the_models_hash_follows_the_mjcf_and_not_its_documentation(tmp_path, monkeypatch):
    from wmr_sim.io import resources

    copy = tmp_path / "models"
    shutil.copytree(resources.models_dir(), copy)
    monkeypatch.setattr(resources, "models_dir", lambda: copy)

    def models_hash():
        provenance.clear_caches()
        return provenance.code_hash(["models"])

    try:
        before = models_hash()
        (copy / "README.md").write_text("an edit of the model's documentation\n")
        assert models_hash() == before
        (copy / "wmr.xml").write_text((copy / "wmr.xml").read_text() + "\n<!-- an edit -->\n")
        assert models_hash() != before
    finally:
        provenance.clear_caches()


def test_the_walk_follows_imports_inside_functions_and_module_attributes():
    """`provenance.reach`: a function-local import is followed (`experiments.make_plant` imports the plant inside
    the function or at the top), a module's attribute leads to its module, and what a definition does not name is
    left out (the VNC's learning step is no part of building the plant, MuJoCo's plant no part of a controller)."""
    plant = provenance.reach(("wmr_sim.studies.experiments:make_plant",))
    assert {"wmr_sim.plant.mujoco_plant", "wmr_sim.plant.config"} <= set(plant)
    assert "wmr_sim.controllers.vnc_kernel" not in plant
    assert "wmr_sim.controllers.vnc_kernel" in provenance.reach(("wmr_sim.controllers.vnc",))
    assert "wmr_sim.plant.mujoco_plant" not in provenance.reach(("wmr_sim.controllers.vnc",))


def test_the_walk_is_conservative_where_it_cannot_tell(tmp_path, monkeypatch):
    """A module passed around whole, a star import, an attribute its module does not define, a function-local
    import, an import-time registration: each reaches what it could run."""
    pkg = tmp_path / "wmr_sim"
    (pkg / "studies").mkdir(parents=True)
    for rel, text in {
        "studies/__init__.py": "",
        "studies/a.py": "def used():\n    return 1\n\n\ndef unused():\n    return 2\n",
        "studies/b.py": "from wmr_sim.studies import a\n\n\ndef f():\n    return a.used()\n\n\ndef g():\n"
        "    return a\n",
        "studies/c.py": "def f():\n    from wmr_sim.studies.d import h\n\n    return h()\n",
        "studies/d.py": "from wmr_sim.studies.e import *\n\n\ndef h():\n    return 0\n",
        "studies/e.py": "X = 1\n",
        "studies/f.py": "from wmr_sim.studies import a\n\nREG = []\nREG.append(a.unused)\n\n\ndef k():\n    return 3\n",
    }.items():
        (pkg / rel).write_text(text)
    monkeypatch.setitem(provenance._ROOTS, "wmr_sim", pkg)
    provenance.clear_caches()
    try:
        assert provenance.reach(("wmr_sim.studies.b:f",)) == (
            "wmr_sim.studies",
            "wmr_sim.studies.a",
            "wmr_sim.studies.b",
        )
        assert "wmr_sim.studies.a" in provenance.reach(("wmr_sim.studies.b:g",))
        assert {"wmr_sim.studies.d", "wmr_sim.studies.e"} <= set(provenance.reach(("wmr_sim.studies.c:f",)))
        assert "wmr_sim.studies.a" in provenance.reach(("wmr_sim.studies.f:k",))  # its import-time registration
    finally:
        provenance.clear_caches()


def test_every_code_root_of_the_sweep_and_the_registry_exists():
    """A renamed function would otherwise drop out of every key silently: each root the plan hashes from (a cell's
    runner, a training's, a tuning's) and each built-in's factory (`registry.Entry.code`) is a definition, and reaches
    the modules it runs."""
    roots = [*sweep_plan.CELL_ROOTS.values(), (sweep_plan.TRAINING_ROOT, "models"), (sweep_plan.TUNING_ROOT, "models")]
    for targets in roots:
        provenance.code_hash(targets)
    assert "wmr_sim.tasks.rows" in provenance.reach((sweep_plan.CELL_RUNNERS["velocity"],))
    assert "wmr_sim.tasks.paths" in provenance.reach((sweep_plan.CELL_RUNNERS["drive"],))
    assert "wmr_sim.controllers.vnc" in provenance.reach((sweep_plan.TRAINING_ROOT,))
    assert "wmr_sim.controllers.baselines" in provenance.reach((sweep_plan.TUNING_ROOT,))
    for name in registry.names():
        e = registry.entry(name)
        if not e.builtin:  # registered by another test
            continue
        assert e.code, name
        registry.code_version(name)
        registry._check_reads(e.reads, name)
    with pytest.raises(ValueError, match="no such definition"):
        provenance.code_hash(["wmr_sim.studies.sweep_cell:no_such_function"])


def test_a_cell_runner_reaches_neither_the_other_experiment_nor_a_controller():
    """What the registry makes by name is its controller's root alone: a velocity cell's runner reaches no controller
    (LQR's, the VNC's learning step, a posture controller), so an edit of one controller reruns only its cells."""
    velocity = set(provenance.reach((sweep_plan.RUN_CELL, sweep_plan.CELL_RUNNERS["velocity"])))
    assert not velocity & {"wmr_sim.controllers.model_based", "wmr_sim.controllers.vnc", "wmr_sim.controllers.fuzzy"}
    assert {"wmr_sim.studies.sweep_cell", "wmr_sim.tasks.rows", "wmr_sim.registry"} <= velocity


def test_register_refuses_reads_that_are_not_settings():
    with pytest.raises(ConfigError, match="'vnc.nope' is not a setting"):
        registry.register("keys_test_bad", lambda ctx: None, reads=("vnc.nope",))
    with pytest.raises(ConfigError, match="tuple of setting names"):
        registry.register("keys_test_bad", lambda ctx: None, reads="model")


def test_an_outside_controller_that_declares_what_it_reads_is_reused_when_other_settings_change():
    registry.register("keys_test_mine", lambda ctx: None, kind="velocity", reads=("model",), replace=True)
    try:
        text = SWEEP.replace('controllers = ["dhp", "pi", "lqr"]', 'controllers = ["keys_test_mine"]')
        spec_a = sweep_plan.parse(text.format(base=""))
        spec_b = sweep_plan.parse(text.format(base="[base.vnc]\nalpha = 0.01\n"))
        spec_c = sweep_plan.parse(text.format(base="[base.model]\nmass_scale = 1.2\n"))
        a, b, c = ([x.key for x in s.cells if x.experiment == "eq28"] for s in (spec_a, spec_b, spec_c))
        assert a == b and not set(a) & set(c)
    finally:
        registry._REGISTRY.pop("keys_test_mine", None)
        registry._RESOLVED.pop("keys_test_mine", None)


def test_resume_says_which_finished_cells_run_again_and_why(tmp_path, capsys):
    out = tmp_path / "sw"
    (out / "cells").mkdir(parents=True)
    spec = sweep_plan.parse(SWEEP.format(base=""))
    cs = spec.cells
    sweep._record_keys(spec, out, progress=True)
    for c in cs:  # every cell finished
        (out / "cells" / f"{c.key}.json").write_text("{}")
    assert "changed" not in capsys.readouterr().err
    edited = sweep_plan.parse(SWEEP.format(base="[base.drive]\ntime_limit_factor = 3.0\n"))
    sweep._record_keys(edited, out, progress=True)
    err = capsys.readouterr().err
    n_path = sum(1 for c in cs if c.experiment == "cosine")
    assert f"{n_path} finished cell(s) changed since the last run" in err
    assert "drive.time_limit_factor 2.0 → 3.0" in err
    recorded = json.loads((out / sweep.KEYS_FILE).read_text())
    assert recorded["settings"]["drive.time_limit_factor"] == 3.0
    # nothing changed since: nothing said
    sweep._record_keys(edited, out, progress=True)
    assert "changed" not in capsys.readouterr().err


@pytest.mark.parametrize(
    ("controllers", "experiments", "field", "values", "refused"),
    [
        ('["dhp", "pi"]', '["eq28"]', "drive.time_limit_factor", "[2.0, 3.0]", True),  # velocity cells drive nothing
        ('["dhp", "pi"]', '["eq28", "cosine"]', "drive.time_limit_factor", "[2.0, 3.0]", False),
        ('["pi", "computed_torque"]', '["eq28"]', "vnc.alpha", "[0.1, 0.2]", True),  # PI reads no VNC setting
        ('["pi", "dhp"]', '["eq28"]', "vnc.alpha", "[0.1, 0.2]", False),
        ('["pi"]', '["eq28"]', "vnc.model_b", '["physical", "paper"]', True),
        ('["lqr"]', '["eq28"]', "vnc.model_b", '["physical", "paper"]', False),
        ('["lqr"]', '["eq28"]', "planner.v_ref", "[0.2, 0.3]", True),
    ],
)
def test_an_axis_no_cell_reads_is_refused(controllers, experiments, field, values, refused):
    text = (
        f"[sweep]\ncontrollers = {controllers}\nexperiments = {experiments}\nseeds = [0]\ntrain_cycles = 4\n"
        f'[[axis]]\nfield = "{field}"\nvalues = {values}\n'
    )
    if refused:
        with pytest.raises(ConfigError, match=f"no cell of this sweep reads '{field}'"):
            sweep_plan.parse(text)
    else:
        sweep_plan.parse(text)


def test_resume_does_not_say_a_cell_runs_again_when_its_new_work_is_done(tmp_path, capsys):
    """A cell whose key changed to one whose file exists (its work now shared with a finished cell: a frozen VNC on a
    model axis, whose cells are the base's) runs nothing again, so nothing is said."""
    out = tmp_path / "sw"
    (out / "cells").mkdir(parents=True)
    spec = sweep_plan.parse(SWEEP.format(base=""))
    edited = sweep_plan.parse(SWEEP.format(base="[base.drive]\ntime_limit_factor = 3.0\n"))
    for s in (spec, edited):  # both runs' cells finished
        for c in s.cells:
            (out / "cells" / f"{c.key}.json").write_text("{}")
    sweep._record_keys(spec, out, progress=True)
    capsys.readouterr()
    sweep._record_keys(edited, out, progress=True)
    assert "changed" not in capsys.readouterr().err
