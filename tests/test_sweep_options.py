"""A sweep axis on an option (``controllers.<name>.<option>``, ``mismatches.<name>.<option>``), on the robot file
(``plant.model``) and on the mismatches applied (``plant.mismatches``): what each sets, what is refused, and what the
cell keys hash (the robot file's content, not its path; a mismatch's options and code; a controller's options only
in its own cells' keys)."""

from __future__ import annotations

import json
import re
import shutil

import pytest
from conftest import refused_sweep

from wmr_sim.cli.main import main
from wmr_sim.io import provenance, resources
from wmr_sim.settings import ConfigError
from wmr_sim.studies import sweep, sweep_plan, sweep_spec

BASE = """
[sweep]
name = "options"
controllers = {controllers}
experiments = {experiments}
seeds = [0]
train_cycles = 4
tuning = "quick"
"""


def _text(axes: str, controllers='["dhp", "pi", "lqr"]', experiments='["eq28"]', extra: str = "") -> str:
    return BASE.format(controllers=controllers, experiments=experiments) + extra + axes


def _keys(plan) -> dict[str, str]:
    return {c.ident: c.key for c in plan.cells}


@pytest.mark.parametrize(
    ("field", "parts"),
    [
        ("plant.slope", ("plant", "slope")),
        ("mismatches.delay.steps", ("mismatches", "delay", "steps")),
        ('mismatches."my.py:make".rate', ("mismatches", "my.py:make", "rate")),
        ("controllers.pi.kp", ("controllers", "pi", "kp")),
        ('controllers."my_pkg.loops:make".k', ("controllers", "my_pkg.loops:make", "k")),
    ],
)
def test_a_field_is_a_toml_dotted_key(field, parts):
    assert sweep_spec.field_path(field) == parts


@pytest.mark.parametrize(
    ("field", "needle"),
    [
        ("robots.x.y", "robots.x.y"),  # no such table of options
        ("plant", "'plant'"),
        ("controllers.pi", "controllers.<name>.<option>"),
        ("plant.slope = 1", "plant.slope = 1"),
        ("controllers.nosuch.kp", "'nosuch' is no controller of this sweep"),
        ("mismatches.delay", "mismatches.<name>.<option>"),
    ],
)
def test_a_bad_option_axis_is_refused_naming_it(tmp_path, capsys, field, needle):
    said, err = refused_sweep(_text(f"[[axis]]\nfield = '{field}'\nvalues = [1.0, 2.0]\n"), tmp_path, capsys)
    assert needle in said and needle in err, said


def test_a_controller_option_axis_sets_its_table_and_changes_only_its_cells_keys():
    gains = "[controllers.pi]\nkp = 1.0\nki = 0.5\n"
    p = sweep_plan.parse(_text("[[axis]]\nfield = 'controllers.pi.kp'\nvalues = [1.0, 2.0]\n", extra=gains))
    by = {(c.controller, c.value): c for c in p.cells}
    assert by["pi", 2.0].settings["controllers"]["pi"] == {"kp": 2.0, "ki": 0.5}
    assert by["pi", 1.0].settings["controllers"]["pi"] == {"kp": 1.0, "ki": 0.5}
    assert by["pi", 1.0].key != by["pi", 2.0].key
    for other in ("dhp", "lqr"):  # the other controllers' cells: one work, reused across the axis
        assert by[other, 1.0].key == by[other, 2.0].key
    # and the same work as in a sweep without the axis (an option of pi is no part of their keys)
    plain = sweep_plan.parse(_text("[[axis]]\nfield = 'plant.slope'\nvalues = [0.0, 0.01]\n", extra=gains))
    base = {c.controller: c.key for c in plain.cells if c.value == 0.0}
    assert base["dhp"] == by["dhp", 1.0].key and base["lqr"] == by["lqr", 1.0].key
    assert base["pi"] == by["pi", 1.0].key  # kp = 1.0 is the base value


def test_a_posture_option_axis_changes_the_path_cells_only():
    p = sweep_plan.parse(
        _text(
            "[[axis]]\nfield = 'controllers.kanayama.kx'\nvalues = [1.0, 2.0]\n",
            controllers='["lqr"]',
            experiments='["eq28", "cosine"]',
        ).replace('tuning = "quick"', 'tuning = "quick"\nposture = "kanayama"')
    )
    by = {(c.experiment, c.value): c.key for c in p.cells}
    assert by["eq28", 1.0] == by["eq28", 2.0]
    assert by["cosine", 1.0] != by["cosine", 2.0]


@pytest.mark.parametrize(
    ("axis", "posture", "says"),
    [
        ("controllers.pi.kp", "pnc", r"\[controllers.pi\]: give all of \['kp', 'ki'\] or none, got \['kp'\]"),
        ("controllers.pi.kpp", "pnc", r"\[controllers.pi\]: unknown option\(s\) \['kpp'\]; allowed: \['kp', 'ki'\]"),
        ("controllers.dhp.eta", "pnc", r"\[controllers.dhp\]: dhp takes no options"),
        ("controllers.fuzzy.k", "fuzzy", r"\[controllers.fuzzy\]: fuzzy takes no options"),
        ("controllers.kanayama.kz", "kanayama", r"\[controllers.kanayama\]: unknown option\(s\) \['kz'\]"),
    ],
)
def test_an_option_a_builtin_does_not_take_is_refused_before_anything_runs(tmp_path, capsys, axis, posture, says):
    """An option axis a built-in refuses (a typo, one gain of two, any option of one that takes none; a posture
    controller's too): the plan refuses it naming the axis value and the option, so the command exits 2 before it
    trains or tunes anything (it used to run every training, then fail every cell)."""
    text = _text(
        f"[[axis]]\nfield = '{axis}'\nvalues = [1.0, 2.0]\n",
        controllers='["dhp", "pi"]',
        experiments='["eq28", "cosine"]',
    ).replace('tuning = "quick"', f'tuning = "quick"\nposture = "{posture}"')
    said, err = refused_sweep(text, tmp_path, capsys)
    assert re.search(f"axis value {axis} = 1.0: {says}", said) and re.search(says, err), said


def _robot(folder, comment: str = ""):
    """A copy of the shipped robot (scene.xml and the wmr.xml it includes) in `folder`."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in ("scene.xml", "wmr.xml"):
        shutil.copy(resources.models_dir() / name, folder / name)
    if comment:
        f = folder / "wmr.xml"
        f.write_text(f.read_text() + f"\n<!-- {comment} -->\n")
    return folder / "scene.xml"


def _model_keys(sweep_file, model: str) -> set[str]:
    text = _text("", controllers='["lqr"]') + f'[base.plant]\nmodel = "{model}"\n'
    sweep_file.write_text(text)
    return {c.key for c in sweep_plan.plan(sweep_spec.load_sweep(sweep_file)).cells}


def test_the_key_hashes_the_robot_files_content_not_where_it_is(tmp_path):
    _robot(tmp_path / "a")
    f = tmp_path / "s.toml"
    first = _model_keys(f, "a/scene.xml")  # relative to the sweep file's folder
    assert next(iter(sweep_plan.plan(sweep_spec.load_sweep(f)).cells)).settings["plant"]["model"] == str(
        (tmp_path / "a" / "scene.xml").resolve()
    )
    shutil.move(tmp_path / "a", tmp_path / "b")  # moved, the same content
    assert _model_keys(f, "b/scene.xml") == first
    _robot(tmp_path / "b", "an edit of the included robot")  # the include's content changed
    assert _model_keys(f, "b/scene.xml") != first
    shipped = _model_keys(f, str(resources.models_dir() / "scene.xml"))
    assert shipped == first  # the shipped scene named by its path: the copy's content, the same work


def test_a_plant_model_axis_reads_its_paths_from_the_sweep_files_folder_and_resume_too(tmp_path):
    _robot(tmp_path / "robots" / "one")
    _robot(tmp_path / "robots" / "two", "another robot")
    f = tmp_path / "sweeps" / "models.toml"
    f.parent.mkdir()
    f.write_text(
        _text(
            "[[axis]]\nfield = 'plant.model'\nvalues = ['../robots/one/scene.xml', '../robots/two/scene.xml']\n",
            controllers='["lqr"]',
        )
    )
    spec = sweep_spec.load_sweep(f)
    cells = sweep_plan.plan(spec).cells
    assert [c.value for c in cells] == ["../robots/one/scene.xml", "../robots/two/scene.xml"]  # as written
    assert [c.settings["plant"]["model"] for c in cells] == [
        str((tmp_path / "robots" / r / "scene.xml").resolve()) for r in ("one", "two")
    ]
    keys = _keys(sweep_plan.plan(spec))
    assert len(set(keys.values())) == 2
    # the copy in a sweep directory, with the folder it came from (what run_sweep writes): the same cells
    out = tmp_path / "out"
    out.mkdir()
    (out / sweep_spec.SWEEP_FILE).write_text(spec.source)
    (out / sweep_spec.ORIGIN_FILE).write_text(json.dumps({"folder": spec.folder}))
    assert _keys(sweep_plan.plan(sweep_spec.load_sweep(out / sweep_spec.SWEEP_FILE))) == keys


def test_a_robot_file_that_is_not_there_is_refused_naming_the_axis_value(tmp_path):
    text = _text("[[axis]]\nfield = 'plant.model'\nvalues = ['nowhere.xml']\n", controllers='["lqr"]')
    with pytest.raises(ConfigError, match="nowhere.xml"):
        sweep_plan.parse(text)


def test_a_mismatch_option_axis_sets_its_table_and_needs_the_mismatch_applied(tmp_path, capsys):
    axis = "[[axis]]\nfield = 'mismatches.delay.steps'\nvalues = [0, 2]\n"
    applied = "[base.plant]\nmismatches = ['delay']\n"
    p = sweep_plan.parse(_text(axis, controllers='["lqr", "pi"]', extra=applied))
    by = {(c.controller, c.value): c for c in p.cells}
    assert by["lqr", 2].settings["mismatches"]["delay"] == {"steps": 2}
    assert by["lqr", 0].key != by["lqr", 2].key and by["pi", 0].key != by["pi", 2].key
    text = _text(axis, controllers='["lqr"]')  # not applied: refused, naming the axis and what to do
    with pytest.raises(ConfigError) as info:
        sweep_plan.parse(text)
    msg = str(info.value)
    assert "'mismatches.delay.steps'" in msg and "add it to [base.plant] mismatches" in msg, msg
    f = tmp_path / "bad.toml"
    f.write_text(text)
    assert main(["sweep", "--config", str(f), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert "add it to [base.plant] mismatches" in capsys.readouterr().err


def test_a_plant_mismatches_axis_and_its_options(tmp_path):
    text = _text(
        "[[axis]]\nfield = 'plant.mismatches'\nvalues = [[], ['delay'], ['delay', 'deadband']]\n",
        controllers='["lqr"]',
        extra="[mismatches.delay]\nsteps = 2\n",
    )
    p = sweep_plan.parse(text)
    keys = [c.key for c in p.cells]
    assert len(set(keys)) == 3
    # the options of a mismatch no cell applies are no part of any key
    p2 = sweep_plan.parse(text.replace("steps = 2", "steps = 2\n[mismatches.deadband]\ntorque = 0.5"))
    assert [c.key for c in p2.cells][:2] == keys[:2] and [c.key for c in p2.cells][2] != keys[2]
    with pytest.raises(ConfigError, match="nosuch"):
        sweep_plan.parse(text.replace("'deadband'", "'nosuch'"))
    with pytest.raises(ConfigError, match="mismatches.delay.steps"):  # the factory refuses its options
        sweep_plan.parse(text.replace("steps = 2", "steps = 99"))


MY_MISMATCH = """
class Gain:
    def __init__(self, gain):
        self.gain = gain

    def actuate(self, torques):
        return torques * self.gain


def make(ctx):
    return Gain(float(ctx.options.get("gain", 1.0)))
"""


def test_a_mismatch_file_of_yours_is_keyed_by_its_content(tmp_path, monkeypatch):
    (tmp_path / "my.py").write_text(MY_MISMATCH)
    monkeypatch.chdir(tmp_path)
    text = _text(
        "[[axis]]\nfield = 'mismatches.\"my.py:make\".gain'\nvalues = [1.0, 0.5]\n",
        controllers='["lqr"]',
        extra="[base.plant]\nmismatches = ['my.py:make']\n",
    )
    before = _keys(sweep_plan.parse(text))
    assert len(set(before.values())) == 2
    (tmp_path / "my.py").write_text(MY_MISMATCH + "\n# an edit\n")
    assert not set(_keys(sweep_plan.parse(text)).values()) & set(before.values())


@pytest.mark.slow
def test_spawned_workers_find_a_mismatch_of_yours_by_its_name(tmp_path, monkeypatch):
    (tmp_path / "my.py").write_text(MY_MISMATCH)
    monkeypatch.chdir(tmp_path)
    text = _text(
        "[[axis]]\nfield = 'mismatches.\"my.py:make\".gain'\nvalues = [1.0, 0.6]\n",
        controllers='["lqr"]',
        extra="[base.plant]\nmismatches = ['my.py:make']\n",
    )
    summary = sweep.run_sweep(sweep_spec.parse_sweep(text), tmp_path / "s", workers=2, progress=False)
    assert summary["sweep.cells"] == 2 and summary["sweep.failed_cells"] == 0, summary
    rows = sweep.collect(sweep_spec.parse_sweep(text), tmp_path / "s")
    by = {r["value"]: r for r in rows}
    assert by[1.0]["rms_v"] != by[0.6]["rms_v"]  # the weaker motors are felt
    assert by[0.6]["mismatches.my.py:make.gain"] == "0.6"


def test_the_built_in_mismatches_are_part_of_every_cells_code():
    assert provenance.module_file(sweep_plan.MISMATCHES_MODULE) is not None
    for roots in sweep_plan.CELL_ROOTS.values():
        assert sweep_plan.MISMATCHES_MODULE in provenance.reach(
            tuple(r for r in sweep_plan.code_roots(roots) if r != "models")
        )
    assert sweep_plan.MISMATCHES_MODULE in sweep_plan.code_roots((sweep_plan.TRAINING_ROOT, "models"))
