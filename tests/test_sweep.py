"""`wmr sweep`: local and Ray backends agree, resume recomputes nothing, bad files are refused."""

from __future__ import annotations

import math

import pyarrow.parquet as pq
import pytest
from conftest import refused_sweep

from wmr_sim.cli.main import main
from wmr_sim.studies import sweep, sweep_plan, sweep_spec

TINY = """
[sweep]
name = "tiny"
controllers = ["dhp", "pi"]
experiments = ["eq28"]
seeds = [0, 1]
train_cycles = 4
tuning = "quick"

[[axis]]
field = "plant.wheel_damping"
values = [0.02, 0.5]
"""


def _rows(out):
    return pq.read_table(out / "results.parquet").to_pylist()


def _same(a, b) -> list[str]:
    def eq(x, y):
        return x == y or (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))

    return [k for k in a if k != "wall_s" and not eq(a[k], b[k])]


def test_cells_dedupe_identical_settings_and_cover_every_combination():
    spec = sweep_plan.parse(TINY)
    cs = spec.cells
    assert len(cs) == 2 * 2 * 2  # values × controllers × seeds
    assert len({c.key for c in cs}) == 8
    two = sweep_plan.parse(TINY + '\n[[axis]]\nfield = "plant.slope"\nvalues = [0.0, 0.05]\n')
    cs2 = two.cells
    assert len(cs2) == 16 and len({c.key for c in cs2}) == 12  # slope 0.0 is the base: same work as damping 0.02
    prod = sweep_plan.parse(
        TINY.replace('tuning = "quick"', 'tuning = "quick"\nmode = "product"')
        + '\n[[axis]]\nfield = "plant.slope"\nvalues = [0.0, 0.05]\n'
    )
    assert len(prod.cells) == 2 * 2 * 2 * 2


OUTSIDE_LOOP = """
class Loop:
    def __init__(self, ctx):
        self.k = ctx.options["k"] * ctx.model_params.m
    def reset(self):
        pass
    def act(self, R, R_d):
        return self.k * (R_d[0] - R[0]), self.k * (R_d[0] - R[0])

def make(ctx):
    return Loop(ctx)
"""


@pytest.mark.slow
def test_local_and_ray_backends_give_identical_rows(tmp_path, monkeypatch):
    """...with a controller from outside the repo among them: spawned and Ray workers resolve it by its name."""
    (tmp_path / "outside_loop.py").write_text(OUTSIDE_LOOP)
    monkeypatch.chdir(tmp_path)
    f = tmp_path / "tiny.toml"
    text = TINY.replace('controllers = ["dhp", "pi"]', 'controllers = ["dhp", "pi", "outside_loop:make"]')
    text = text.replace("seeds = [0, 1]", "seeds = [0]")  # one seed: what differs between backends is per cell
    f.write_text(text + '\n[controllers."outside_loop:make"]\nk = 0.5\n')
    assert main(["sweep", "--config", str(f), "--out", str(tmp_path / "local"), "--workers", "2", "--quiet"]) == 0
    assert (
        main(
            [
                "sweep",
                "--config",
                str(f),
                "--out",
                str(tmp_path / "ray"),
                "--workers",
                "2",
                "--backend",
                "ray",
                "--quiet",
            ]
        )
        == 0
    )
    a, b = _rows(tmp_path / "local"), _rows(tmp_path / "ray")
    assert len(a) == len(b) == 6
    assert {r["controller"] for r in a} == {"dhp", "pi", "outside_loop:make"}
    for x, y in zip(a, b, strict=True):
        assert not _same(x, y), _same(x, y)
        assert x["status"] == "ok" and 0 < x["rms_v"] < 1.0
    # the damping is felt: PI tracks eq. (28) worse on the heavily damped wheels (same gains, more load)
    pi = {r["value"]: r["rms_w"] for r in a if r["controller"] == "pi" and r["seed"] == 0}
    assert pi[0.5] > pi[0.02]
    out = tmp_path / "local"
    assert (out / "results.csv").is_file() and (out / "report.md").read_text().startswith("# Sweep `tiny`")
    assert (out / "figures" / "plant.wheel_damping__eq28.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_interrupt_and_resume_recompute_nothing_done(tmp_path, monkeypatch):
    spec = sweep_spec.parse_sweep(TINY)
    out = tmp_path / "s"
    real = sweep.run_cell
    calls = []

    def interrupted(task):
        if len(calls) == 3:
            raise KeyboardInterrupt
        calls.append(task)
        return real(task)

    monkeypatch.setattr(sweep, "run_cell", interrupted)
    with pytest.raises(KeyboardInterrupt):
        sweep.run_sweep(spec, out, workers=1, progress=False)
    assert len(list((out / "cells").glob("*.json"))) == 3  # the finished cells are on disk

    again = []

    def counting(task):
        again.append(task)
        if task["controller"] == "pi" and task["settings"]["plant"]["wheel_damping"] == 0.5:
            raise RuntimeError("the unlucky cell")  # raised inside the worker: recorded, the sweep goes on
        return real(task)

    monkeypatch.setattr(sweep, "run_cell", lambda task: _recording_errors(counting, task))
    summary = sweep.run_sweep(spec, out, workers=1, resume=True, progress=False)
    assert len(again) == 8 - 3  # only the cells not finished before the interrupt
    rows = _rows(out)
    assert len(rows) == 8 and summary["sweep.cells"] == 8
    failed = [r for r in rows if r["status"] == "failed"]
    assert failed and all("the unlucky cell" in r["error"] for r in failed)
    assert all(r["status"] == "ok" for r in rows if r not in failed)
    # a third run has nothing left to do
    monkeypatch.setattr(sweep, "run_cell", lambda task: pytest.fail("recomputed a finished cell"))
    sweep.run_sweep(spec, out, workers=1, resume=True, progress=False)


def _recording_errors(fn, task):
    try:
        return fn(task)
    except RuntimeError as exc:
        return {"status": "failed", "error": str(exc), "wall_s": 0.0}


@pytest.mark.parametrize(
    "change, needle",
    [
        (('field = "plant.wheel_damping"', 'field = "plant.wheel_dampin"'), "plant.wheel_dampin"),
        (('field = "plant.wheel_damping"', 'field = "robot.mass"'), "robot.mass"),
        (("values = [0.02, 0.5]", "values = []"), "empty"),
        (("values = [0.02, 0.5]", "range = [0.1, 0.1]\ncount = 3"), "empty range"),
        (("values = [0.02, 0.5]", "range = [0.5, 0.1]\ncount = 3"), "low <= high"),
        (('controllers = ["dhp", "pi"]', 'controllers = ["dhp", "ilqr"]'), "'ilqr'"),
        (('experiments = ["eq28"]', 'experiments = ["eq31"]'), "'eq31'"),
        (("values = [0.02, 0.5]", "values = [0.02, -1.0]"), "wheel_damping"),
        (("seeds = [0, 1]", "seeds = []"), "seeds"),
        (("train_cycles = 4", "train_cycle = 4"), "train_cycle"),
        (
            ('field = "plant.wheel_damping"\nvalues = [0.02, 0.5]', 'field = "vnc.design"\nvalues = ["dhp", "hdp"]'),
            "compare --designs",
        ),
        (("values = [0.02, 0.5]", 'values = [0.02, 0.5]\n\n[base.drive]\nposture = "nosuch"'), "drive.posture"),
    ],
)
def test_malformed_sweep_files_are_refused_before_any_cell_runs(tmp_path, capsys, change, needle):
    text = TINY.replace(*change)
    assert text != TINY
    said, err = refused_sweep(text, tmp_path, capsys)
    assert needle in said and needle in err, said


def test_resume_needs_a_sweep_directory(tmp_path, capsys):
    assert main(["sweep", "--resume", str(tmp_path)]) == 2
    assert "not a sweep directory" in capsys.readouterr().err


def test_every_sweep_file_in_the_repo_is_valid_and_the_atlas_covers_every_effect():
    from pathlib import Path

    files = sorted((Path(__file__).resolve().parent.parent / "sweeps").glob("*.toml"))
    assert len(files) >= 7
    for f in files:
        spec = sweep_spec.load_sweep(f)
        assert sweep_plan.plan(spec).cells, f
    atlas = sweep_spec.load_sweep(files[0].parent / "atlas.toml")
    fields = {a.field for a in atlas.axes}
    for needed in (
        "plant.floor_friction",
        "plant.wheel_damping",
        "plant.wheel_frictionloss",
        "plant.caster_swivel_damping",
        "plant.payload_mass",
        "plant.payload_pos",
        "plant.slope",
        "plant.push",
        "plant.random_push",
        "plant.wheel_radius_error",
        "plant.encoder_noise",
        "plant.encoder_resolution",
        "vnc.model_b",
        "model.mass_scale",
        "model.inertia_scale",
    ):
        assert needed in fields, needed
    assert (
        set(atlas.controllers) == {"dhp", "dhp_frozen", "pi", "computed_torque", "lqr", "mpc", "dhp_plus", "dhp_smooth"}
        and len(atlas.seeds) == 5
    )
    designs = sweep_spec.load_sweep("designs")  # the adaptive-critic family on the model-error axes
    assert {"dhp", "hdp", "gdhp", "adhdp", "idhp", "hdp_plus", "gdhp_plus", "adhdp_plus", "idhp_plus"} <= set(
        designs.controllers
    )
    assert {"vnc.model_b", "model.mass_scale", "model.inertia_scale", "plant.floor_friction", "plant.slope"} <= {
        a.field for a in designs.axes
    }
    assert set(atlas.experiments) == {"eq28", "decaying_sine"}


@pytest.mark.slow
def test_model_based_loops_run_in_a_sweep_on_the_cells_model(tmp_path):
    """lqr and mpc cells need no training and no tuning; they use the cell's [model] (here a model 30 % too
    heavy), which is where a model-based loop and a learning one should differ."""
    text = """
[sweep]
name = "mb"
controllers = ["lqr", "mpc"]
experiments = ["eq28"]
seeds = [0]
train_cycles = 4

[[axis]]
field = "model.mass_scale"
values = [1.0, 1.3]
"""
    summary = sweep.run_sweep(sweep_spec.parse_sweep(text), tmp_path / "s", workers=1, progress=False)
    rows = _rows(tmp_path / "s")
    assert summary["sweep.cells"] == 4 and summary["sweep.failed_cells"] == 0
    by = {(r["controller"], r["value"]): r for r in rows}
    for ctrl in ("lqr", "mpc"):
        assert by[(ctrl, 1.0)]["rms_v_settled"] < 0.01 and by[(ctrl, 1.3)]["rms_v_settled"] < 0.05
        assert by[(ctrl, 1.0)]["rms_v_settled"] != by[(ctrl, 1.3)]["rms_v_settled"]  # the model did change
        assert by[(ctrl, 1.0)]["torque_limit_violations"] == 0  # both clip their requests to the limits


@pytest.mark.slow  # trains and resumes whole runs (seconds each)
def test_designs_are_controllers_of_a_sweep_trained_once_per_seed(tmp_path):
    """The adaptive-critic designs in a sweep: each trained once per seed at its tuned rates in its own directory,
    tested learning on (``idhp_plus``: IDHP with preview and memory). IDHP identifies its model, so a wrong [model]
    in the controllers changes nothing of its cells (bit for bit), where DHP's learning runs through that model;
    resume retrains nothing."""
    text = """
[sweep]
name = "designs"
controllers = ["dhp", "idhp", "gdhp", "dhp_plus", "idhp_plus"]
experiments = ["eq28"]
seeds = [0]
train_cycles = 4

[[axis]]
field = "model.mass_scale"
values = [1.0, 1.3]
"""
    from wmr_sim.controllers.adp import TUNED

    from wmr_sim.io import runs

    spec = sweep_spec.parse_sweep(text)
    summary = sweep.run_sweep(spec, tmp_path / "s", workers=1, progress=False)
    assert summary["sweep.cells"] == 10 and summary["sweep.failed_cells"] == 0
    assert not list((tmp_path / "s" / "trained").rglob("pnc.npz"))  # no cell drives with the PNC: none was fit
    for design in ("idhp", "gdhp"):
        _, meta = runs.load_checkpoint(tmp_path / "s" / "trained" / design / "seed0")
        assert meta["vnc"]["design"] == design and meta["vnc"]["alpha"] == TUNED[design]["alpha"]
    _, meta = runs.load_checkpoint(tmp_path / "s" / "trained" / "seed0")
    assert meta["vnc"]["design"] == "dhp" and not meta["vnc"]["preview"]
    _, meta = runs.load_checkpoint(tmp_path / "s" / "trained" / "dhp_plus" / "seed0")  # configs/dhp-plus.toml's
    assert meta["vnc"]["preview"] and meta["vnc"]["memory"]
    _, meta = runs.load_checkpoint(tmp_path / "s" / "trained" / "idhp_plus" / "seed0")  # IDHP with the options
    assert meta["vnc"]["design"] == "idhp" and meta["vnc"]["preview"] and meta["vnc"]["memory"]
    by = {(r["controller"], r["value"]): r for r in _rows(tmp_path / "s")}
    assert by[("idhp", 1.0)]["rms_v"] == by[("idhp", 1.3)]["rms_v"]  # no Table-1 parameter inside IDHP
    assert by[("idhp_plus", 1.0)]["rms_v"] == by[("idhp_plus", 1.3)]["rms_v"]
    assert by[("idhp_plus", 1.0)]["rms_v"] != by[("idhp", 1.0)]["rms_v"]
    assert by[("dhp", 1.0)]["rms_v"] != by[("dhp", 1.3)]["rms_v"]
    assert by[("gdhp", 1.0)]["rms_v"] != by[("gdhp", 1.3)]["rms_v"]
    for r in by.values():
        assert r["rms_v_settled"] < 0.2, r  # four training cycles: tracking, not yet learned
    trained = sorted(p.stat().st_mtime_ns for p in (tmp_path / "s" / "trained").rglob("checkpoint*"))
    sweep.run_sweep(spec, tmp_path / "s", workers=1, progress=False, resume=True)
    assert sorted(p.stat().st_mtime_ns for p in (tmp_path / "s" / "trained").rglob("checkpoint*")) == trained


@pytest.mark.slow
def test_resume_after_the_base_changed_tunes_again_and_reruns_the_changed_cells(tmp_path):
    text = '[sweep]\nname = "pi"\ncontrollers = ["pi"]\nexperiments = ["eq28"]\ntuning = "quick"\n'
    text += '[base.train]\nplant = "nominal"\n[base.plant]\nwheel_damping = 0.02\n'
    out = tmp_path / "s"
    sweep.run_sweep(sweep_spec.parse_sweep(text), out, workers=1, progress=False)
    import json

    first = json.loads((out / "tuned_gains.json").read_text())["pi"]
    changed = text.replace("wheel_damping = 0.02", "wheel_damping = 2.0")
    (out / "sweep.toml").write_text(changed)  # the base edited in place, then resumed
    sweep.run_sweep(sweep_spec.parse_sweep(changed), out, workers=1, resume=True, progress=False)
    second = json.loads((out / "tuned_gains.json").read_text())["pi"]
    assert second["tuned_on"] != first["tuned_on"]  # tuned again, on the new base
    assert len(list((out / "cells").glob("*.json"))) == 2  # the cell of the new base ran; the old one is kept


def _only(controllers: list[str], experiments=("eq28",), options: str = "", posture="pnc") -> sweep_plan.Plan:
    import json

    text = (
        f'[sweep]\nname = "what"\ncontrollers = {json.dumps(controllers)}\nposture = "{posture}"\n'
        f'experiments = {json.dumps(list(experiments))}\nseeds = [0]\ntrain_cycles = 4\ntuning = "quick"\n{options}'
        '[[axis]]\nfield = "plant.slope"\nvalues = [0.0, 0.01]\n'
    )
    return sweep_plan.parse(text)


@pytest.mark.parametrize("controller", sweep_plan.sweepable())
def test_the_report_says_only_what_the_sweep_did_to_each_controller(controller):
    """Every built-in alone, on a velocity experiment: the report claims a training exactly when the controller
    copies one (`sweep.run_sweep` trains exactly those: `_prerequisites`), a tuning exactly for the tuned loops, and
    frozen or learning as the controller is tested."""
    from wmr_sim import registry
    from wmr_sim.studies.sweep_report import method

    text = method(_only([controller]))
    trains = registry.entry(controller).training is not None
    assert ("Trained" in text) == trains, text
    assert ("DHP" in text) == (sweep_plan.training_of(registry.entry(controller)) == "dhp" and trains), text
    assert ("tuned" in text) == (controller in ("pi", "computed_torque")), text
    assert ("frozen" in text) == (controller == "dhp_frozen"), text
    assert ("learning on" in text) == (trains and controller != "dhp_frozen"), text
    # with path experiments behind the PNC, DHP is trained for its inverse model, whatever the velocity loop
    assert "DHP" in method(_only([controller], ("eq28", "cosine")))
    behind_fuzzy = method(_only([controller], ("eq28", "cosine"), posture="fuzzy"))
    assert ("DHP" in behind_fuzzy) == ("DHP" in text) and "the `fuzzy` controller" in behind_fuzzy


def test_a_sweep_of_a_model_based_loop_trains_nothing_and_says_so(tmp_path):
    spec = _only(["lqr"])
    sweep.run_sweep(spec, tmp_path / "s", workers=1, progress=False)
    text = (tmp_path / "s" / "report.md").read_text()
    assert not (tmp_path / "s" / "trained").exists() and not (tmp_path / "s" / "tuned_gains.json").exists()
    assert "Trained" not in text and "tuned" not in text and "DHP" not in text
    assert "`lqr` made from each cell's settings" in text


def test_given_gains_are_not_tuned_and_the_report_says_they_were_given(tmp_path, monkeypatch):
    monkeypatch.setattr(sweep, "tune_classic", lambda *a: pytest.fail("tuned gains it was given"))
    spec = _only(["pi"], options="[controllers.pi]\nkp = 2.0\nki = 0.5\n")
    sweep.run_sweep(spec, tmp_path / "s", workers=1, progress=False)
    text = (tmp_path / "s" / "report.md").read_text()
    assert "`pi` with the gains of its [controllers.pi] table" in text and "tuned" not in text
