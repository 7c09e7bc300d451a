"""`wmr sweep` and `wmr report` against hostile or broken input: names that would become paths outside their folder,
axes a controller cannot act on, workers that die, files truncated on disk, runaway sizes. Each is refused with exit
status 2 naming what is wrong, or recovered from, never a traceback, never a write outside the folder asked for."""

from __future__ import annotations

import json
import re
import time

import numpy as np
import pytest
from conftest import one_of_each, quick_only

from wmr_sim.cli.main import main
from wmr_sim.io.provenance import record_run, run_info
from wmr_sim.settings import ConfigError
from wmr_sim.studies import report, sweep_plan, sweep_spec

HOSTILE_NAMES = [
    "x/../../victim",
    "../victim",
    "..",
    ".",
    ".hidden",
    "a\\b",
    "with space",
    "tab\there",
    "nul\x00byte",
    "é",
    "",
    "x" * (sweep_spec.NAME_MAX + 1),
]

SWEEP = """
[sweep]
name = {name}
controllers = ["pi"]
experiments = ["eq28"]
tuning = "quick"

[[axis]]
field = "plant.wheel_damping"
values = [0.02, 0.5]
"""


def _sweep_text(name) -> str:
    return SWEEP.format(name=json.dumps(name))


@pytest.mark.parametrize("name", [*HOSTILE_NAMES, 3, ["a"]])
def test_a_sweep_name_that_is_not_one_safe_path_component_is_refused(tmp_path, capsys, monkeypatch, name):
    with pytest.raises(ConfigError, match=r"\[sweep\] name"):
        sweep_spec.parse_sweep(SWEEP.format(name=json.dumps(name)))
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    (work / "bad.toml").write_text(SWEEP.format(name=json.dumps(name)))
    assert main(["sweep", "--config", "bad.toml", "--quiet"]) == 2  # without --out: runs/sweep-<name>
    err = capsys.readouterr().err
    assert "[sweep] name" in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["work"]  # nothing beside the working directory
    assert not (work / "runs").exists() or not any((work / "runs").iterdir())


@pytest.mark.parametrize("stem", ["my sweep", ".hidden", "é-tude", "a..b"])
def test_the_default_name_of_a_sweep_file_is_made_a_safe_component(tmp_path, stem):
    f = tmp_path / f"{stem}.toml"
    f.write_text(_sweep_text("x").replace('name = "x"\n', ""))
    name = sweep_spec.load_sweep(f).name
    assert sweep_spec.safe_component(name), name


def _run(tmp_path, name: str, argv: list[str], sweep_name=None, figures=("a.png",)):
    d = tmp_path / name
    d.mkdir()
    (d / "report.md").write_text(f"# {name}\n\nsee `figures/a.png`.\n")
    (d / "figures").mkdir()
    for f in figures:
        (d / "figures" / f).write_bytes(b"\x89PNG\r\n\x1a\n")
    if sweep_name is not None:
        (d / "sweep.toml").write_text(f"[sweep]\nname = {json.dumps(sweep_name)}\n")
    t = time.time()
    record_run(d, run_info(argv, t, t + 1.0, {"git": None, "code": "0" * 12}))
    return d


def _tree(root):
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.mark.parametrize("name", [n for n in HOSTILE_NAMES if n])
@pytest.mark.parametrize("where", ["sweep name", "command"])
def test_report_never_deletes_or_writes_outside_into(tmp_path, capsys, name, where):
    """A run directory is data: its sweep.toml's name or its run.json's command, whatever they say, names a page only
    when it is one safe component; else exit 2 naming the file, and nothing is written or removed."""
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "keep.txt").write_text("mine")
    runs_dir = tmp_path / "r"
    runs_dir.mkdir()
    if where == "sweep name":
        run = _run(runs_dir, "run", ["sweep", "--config", "s.toml"], sweep_name=name)
    else:
        run = _run(runs_dir, "run", [name, "--x"])
    into = tmp_path / "docs" / "results"
    into.mkdir(parents=True)
    before = _tree(tmp_path)
    assert main(["report", "--into", str(into), str(run)]) == 2
    err = capsys.readouterr().err
    assert ("sweep.toml" if where == "sweep name" else "run.json") in err and "Traceback" not in err
    assert _tree(tmp_path) == before and (victim / "keep.txt").read_text() == "mine"


def test_report_refuses_a_figure_folder_that_is_a_link_out_of_into(tmp_path, capsys):
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "keep.txt").write_text("mine")
    run = _run(tmp_path, "run", ["compare"])
    into = tmp_path / "docs"
    into.mkdir()
    (into / report.kind(run)).symlink_to(victim)  # the page's figure folder, a link elsewhere
    assert main(["report", "--into", str(into), str(run)]) == 2
    assert "outside --into" in capsys.readouterr().err
    assert _tree(victim) == ["keep.txt"] and not (into / "compare.md").exists()


# ------------------------------------------------------------------- axes a controller cannot act on
def _velocity_builtins() -> list[str]:
    from wmr_sim import registry

    return [n for n in registry.names("velocity") if registry.entry(n).builtin and n not in ("sac", "ppo")]


QUICK_CONTROLLERS = ("dhp", "dhp_frozen", "hdp_plus", "pi", "lqr")
"""The controllers the quick loop audits (learning, frozen, another design with options, a classic loop and a
model-based one); the whole suite audits every built-in."""


def _candidates(section: str, name: str, base) -> list:
    """Other valid values of setting ``section.name`` than its value in `base` (a `Settings`): from its type, some
    small, some large, so that a threshold or a clip is crossed."""
    import dataclasses
    import typing

    from wmr_sim.settings import SECTIONS

    cls = SECTIONS[section]
    now = getattr(getattr(base, section), name)
    hint = typing.get_type_hints(cls)[name]
    if isinstance(now, bool):
        raw = [not now]
    elif typing.get_origin(hint) is typing.Literal:
        raw = [a for a in typing.get_args(hint)]
    elif isinstance(now, int):
        raw = [1, 2, 50, now * 10, now + 1]
    elif isinstance(now, float):
        raw = [now * 1e-4, now * 3, 0.5] if now else [0.5, 0.05, 20.0]
    elif isinstance(now, tuple) and all(isinstance(x, float) for x in now):
        raw = [tuple(x * 2.5 + 0.1 for x in now)]
    else:
        return []
    out = []
    for v in raw:
        if v == now or v in out:
            continue
        try:
            dataclasses.replace(getattr(base, section), **{name: v})
        except (ConfigError, ValueError, TypeError):
            continue
        out.append(v)
    return out


def _one_axis_sweep(controller: str, field: str, values: list, base_vnc: dict | None = None) -> str:
    base = "".join(f"{k} = {json.dumps(v)}\n" for k, v in (base_vnc or {}).items())
    values = [list(v) if isinstance(v, tuple) else v for v in values]
    return (
        f'[sweep]\nname = "audit"\ncontrollers = [{json.dumps(controller)}]\nexperiments = ["eq28"]\nseeds = [0]\n'
        f'train_cycles = 4\ntuning = "quick"\n' + (f"[base.vnc]\n{base}" if base else "") + f"[[axis]]\n"
        f"field = {json.dumps(field)}\nvalues = {json.dumps(values)}\n"
    )


@pytest.mark.parametrize("controller", quick_only(_velocity_builtins(), QUICK_CONTROLLERS))
def test_every_setting_acts_on_the_cells_of_every_builtin_controller_or_is_refused_naming_both(controller):
    """Every field of every settings table, as the one axis of a sweep of each built-in velocity loop: refused at
    parse time (naming the axis, and the controller where it is the controller that ignores it), or its two values
    give two cells of different keys (each computed)."""
    import dataclasses

    from wmr_sim.settings import SECTIONS, TOML_KEYS, Settings

    base = Settings()
    n_refused = n_acting = 0
    for section, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            field = f"{section}.{TOML_KEYS.get((section, f.name), f.name)}"  # as a sweep file spells it
            values = _candidates(section, f.name, base)[:1]
            if not values:
                continue
            now = getattr(getattr(base, section), f.name)
            try:
                spec = sweep_plan.parse(_one_axis_sweep(controller, field, [now, values[0]]))
            except ConfigError as exc:
                msg = str(exc)
                assert field in msg, msg
                assert field in sweep_spec.TRAINED_ONCE or controller in msg, msg
                n_refused += 1
                continue
            assert len({cell.key for cell in spec.cells}) == 2, field
            n_acting += 1
    assert n_refused and n_acting  # both kinds exist (the enumeration ran)


@pytest.mark.parametrize(
    "controller", quick_only([c for c in sweep_plan.sweepable() if sweep_plan.tested_as(c)], QUICK_CONTROLLERS)
)
def test_settings_a_trained_controller_takes_from_elsewhere_are_refused_as_its_axes(tmp_path, controller):
    """For every trained built-in and every [vnc] setting: where the VNC the cell builds does not carry the axis's
    value (the design's rates, the checkpoint's shape, learning as the name says, no excitation at test), a sweep of
    that controller refuses the axis."""
    import dataclasses

    from wmr_sim import registry
    from wmr_sim.io import runs
    from wmr_sim.settings import Settings, build
    from wmr_sim.studies.experiments import make_vnc

    training, _ = sweep_plan.tested_as(controller)
    plain = sweep_spec.parse_sweep(_one_axis_sweep(controller, "plant.slope", [0.0, 0.01]))
    st = sweep_plan.training_settings(plain, training, 0)
    runs.save_checkpoint(tmp_path, make_vnc(st).state_dict(), runs.checkpoint_meta(st, 0))
    base = Settings()
    for f in dataclasses.fields(base.vnc):
        for v in _candidates("vnc", f.name, base):
            cell = build({"vnc": {f.name: list(v) if isinstance(v, tuple) else v}})
            ctx = registry.ControllerContext(settings=cell, trained=str(tmp_path))
            try:
                carried = getattr(registry.make(controller, ctx, kind="velocity").config, f.name) == v
            except (runs.CheckpointError, ValueError):  # a shape the weights lack, a design refusing it
                carried = False
            text = _one_axis_sweep(controller, f"vnc.{f.name}", [getattr(base.vnc, f.name), v])
            if not carried:
                with pytest.raises(ConfigError, match=f"vnc.{f.name}"):
                    sweep_plan.parse(text)


def _make_probe(wander: int = 40, track: int = 30, jump: int = 10) -> np.ndarray:
    rng = np.random.default_rng(1)
    wandering = rng.uniform(-0.5, 0.5, size=(wander, 4))  # measured and commanded speeds apart
    commands = rng.uniform(-0.5, 0.5, size=(track + jump, 2))
    measured = commands + rng.normal(0.0, 0.02, size=commands.shape)  # then tracking within a few cm/s
    commands[track:] += 2.0  # and a jump of the command: an error far beyond the running ones
    return np.vstack([wandering, np.hstack([measured, commands])])


_PROBE = _make_probe()
"""Measured (v, ω) and commanded (v_d, ω_d) of a probe, what a loop is fed (the same for every loop): large errors,
then errors of a few cm/s, then a jump of the command."""
PROBE_CONTEXTS = (
    {},
    {"precondition": 0.5},
    *({"action_step_limit": k} for k in (0.5, 2.0)),
    {"error_rate_relative": 1.0},
    *({"torque_limit": lim} for lim in (0.5, 1.0)),
    {"critic_input": "predicted"},
)
"""[vnc] settings a probe runs under beside the defaults: each turns on what some other setting acts through (a
preconditioner to decay, a step limit's window, a clip for the clipped Jacobian, a model the critic predicts with)."""


def _probe(controller: str, settings, trained):
    """The torques `controller` (made as a sweep cell makes it) answers `_PROBE` with, or the exception it raises."""
    from wmr_sim import registry

    gains = {k: {"kp": 1.0, "ki": 0.1} for k in ("pi", "computed_torque")}
    try:
        loop = registry.make(
            controller, registry.ControllerContext(settings=settings, trained=trained, gains=gains), kind="velocity"
        )
        loop.reset()
        out = []
        for r in _PROBE:
            if getattr(loop, "wants_preview", False):
                loop.set_preview([r[2:]])
            out.append(np.asarray(loop.act(r[:2], r[2:]), dtype=float))
        return np.array(out)
    except Exception as exc:  # noqa: BLE001 - a divergence is an answer too
        return type(exc).__name__


def _same(a, b) -> bool:
    return type(a) is type(b) and (a == b if isinstance(a, str) else bool(np.array_equal(a, b)))


def _probe_params():
    """Every built-in velocity loop; seconds each (a parse and a probe per setting, value and context): dhp_frozen,
    whose learning-only settings a sweep once took as axes, in the quick suite, the others in the slow one."""
    return [c if c == "dhp_frozen" else pytest.param(c, marks=pytest.mark.slow) for c in _velocity_builtins()]


@pytest.mark.parametrize("controller", _probe_params())
def test_an_axis_a_sweep_accepts_changes_what_the_controller_does_and_one_it_refuses_does_not(tmp_path, controller):
    """The controller as a cell makes it (its trained weights loaded as a sweep loads them), fed one fixed probe,
    for every [vnc] and [model] setting and several contexts: an axis the sweep refuses as one this controller ignores
    leaves its torques bit for bit the same (no refusal of a setting that acts; cells that share a key act alike), and
    one it accepts changes them in some context (none is ignored silently: a frozen VNC's rates, a design's own)."""
    import dataclasses

    from wmr_sim.io import runs
    from wmr_sim.settings import TOML_KEYS, build
    from wmr_sim.studies.experiments import make_vnc

    trained = None
    if sweep_plan.tested_as(controller):
        plain = sweep_spec.parse_sweep(_one_axis_sweep(controller, "plant.slope", [0.0, 0.01]))
        st = sweep_plan.training_settings(plain, sweep_plan.tested_as(controller)[0], 0)
        runs.save_checkpoint(tmp_path, make_vnc(st).state_dict(), runs.checkpoint_meta(st, 0))
        trained = str(tmp_path)
    accepted, acted, wrongly_refused = set(), set(), []
    # the [vnc] contexts matter to a VNC only; a loop that is none (PI, LQR, MPC, ...) is probed in the first alone
    for context in PROBE_CONTEXTS if sweep_plan.tested_as(controller) else PROBE_CONTEXTS[:1]:
        base = build({"vnc": context})
        ref = _probe(controller, base, trained)
        if isinstance(ref, str):
            continue  # a context this controller cannot be made in (IDHP has no model to predict with)
        for section in ("vnc", "model"):
            for f in dataclasses.fields(getattr(base, section)):
                key = TOML_KEYS.get((section, f.name), f.name)  # as a sweep file spells it
                field = f"{section}.{key}"
                if field in sweep_spec.TRAINED_ONCE:
                    continue  # refused for every controller: a training's setting (tests/test_sweep.py)
                now = getattr(getattr(base, section), f.name)
                for v in _candidates(section, f.name, base):
                    cell = build({**base.to_dict(), section: {**base.to_dict()[section], key: v}})
                    try:
                        sweep_plan.parse(_one_axis_sweep(controller, field, [now, v], context))
                        accepted.add(field)
                        acted.update({field} if not _same(_probe(controller, cell, trained), ref) else set())
                    except ConfigError:
                        answer = _probe(controller, cell, trained)
                        if not isinstance(answer, str) and not _same(answer, ref):  # made, and acts otherwise
                            wrongly_refused.append((field, v, context))
    assert not wrongly_refused, f"refused, yet {controller} acts on them: {wrongly_refused}"
    assert accepted <= acted, f"accepted, yet {controller} ignores them: {sorted(accepted - acted)}"


# ------------------------------------------------------------------- a controller that ends its process
DYING_LOOP = """
import os, signal, sys, multiprocessing

if os.environ.get("WMR_TEST_EXIT_AT_IMPORT") and multiprocessing.parent_process() is not None:
    sys.exit(4)  # in a worker only: the parent imported it fine


class Loop:
    def __init__(self, ctx):
        self.how = ctx.options["die"] if ctx.settings.plant.wheel_damping == 0.5 else ""
        self.n = 0

    def reset(self):
        pass

    def act(self, R, R_d):
        self.n += 1
        if self.how and self.n == 10:
            if self.how == "exit":
                os._exit(3)
            if self.how == "kill":
                os.kill(os.getpid(), signal.SIGKILL)
            if self.how == "sysexit":
                sys.exit(5)
            if self.how == "interrupt":
                raise KeyboardInterrupt
        return 0.5 * (R_d[0] - R[0]), 0.5 * (R_d[0] - R[0])


def make(ctx):
    return Loop(ctx)
"""

DYING_SWEEP = """
[sweep]
name = "dying"
controllers = ["loops.py:make"]
experiments = ["eq28"]
seeds = [0]
train_cycles = 4

[base.train]
plant = "nominal"

[controllers."loops.py:make"]
die = "{how}"

[[axis]]
field = "plant.wheel_damping"
values = [0.02, 0.5, 0.1]
"""


def _dying(tmp_path, monkeypatch, how: str):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "loops.py").write_text(DYING_LOOP)
    (tmp_path / "dying.toml").write_text(DYING_SWEEP.format(how=how))
    return tmp_path / "out"


def _cells_on_disk(out) -> dict:
    return {p.stem: json.loads(p.read_text()) for p in (out / "cells").glob("*.json")}


@pytest.mark.parametrize(
    ("how", "workers", "says"),
    [
        ("sysexit", 1, r"SystemExit\(5\)"),
        # a controller of yours runs in a worker even with --workers 1
        pytest.param("exit", 1, "exited with status 3", marks=pytest.mark.slow),
        pytest.param("sysexit", 2, r"SystemExit\(5\)", marks=pytest.mark.slow),
        pytest.param("exit", 2, "exited with status 3", marks=pytest.mark.slow),
        pytest.param("kill", 2, "killed by SIGKILL", marks=pytest.mark.slow),
        pytest.param("import", 2, r"SystemExit: 4|sys\.exit\(4\)", marks=pytest.mark.slow),
    ],
)
def test_a_controller_that_ends_its_process_fails_its_own_cell_and_the_sweep_says_which(
    tmp_path, monkeypatch, capsys, how, workers, says
):
    """sys.exit in a loop or at the import of a controller (in a worker), os._exit, SIGKILL: the sweep finishes every
    other cell (written, kept on --resume), records the culprit cell failed with what happened, and exits 1 naming
    it — no traceback, nothing lost."""
    out = _dying(tmp_path, monkeypatch, how)
    if how == "import":
        monkeypatch.setenv("WMR_TEST_EXIT_AT_IMPORT", "1")
    argv = ["sweep", "--config", "dying.toml", "--out", str(out), "--workers", str(workers), "--quiet"]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert re.search(says, err) and "Traceback" not in err, err
    cells = list(_cells_on_disk(out).values())
    assert len(cells) == 3  # every cell written
    bad = [c for c in cells if c["status"] == "failed"]
    if how == "import":  # every cell of the controller the workers cannot import
        assert len(bad) == 3
    else:
        assert len(bad) == 1 and re.search(says, bad[0]["error"])
        assert "plant.wheel_damping = 0.5" in err  # the cell, named
        assert all(c["status"] == "ok" for c in cells if c not in bad)
    assert (out / "errors.log").read_text().count("--- cell") == len(bad)
    # resumed: nothing to run again (the culprit's cell is kept, failed, like any cell whose controller raised)
    before = {p.name: p.stat().st_mtime_ns for p in (out / "cells").iterdir()}
    assert main(["sweep", "--resume", str(out), "--workers", str(workers), "--quiet"]) == 1
    assert {p.name: p.stat().st_mtime_ns for p in (out / "cells").iterdir()} == before


@pytest.mark.slow
def test_an_interrupt_in_a_worker_still_stops_the_sweep(tmp_path, monkeypatch, capsys):
    out = _dying(tmp_path, monkeypatch, "interrupt")
    assert main(["sweep", "--config", "dying.toml", "--out", str(out), "--workers", "2", "--quiet"]) == 130
    assert "interrupted" in capsys.readouterr().err


def _job(x: int) -> int:
    import os
    import time

    if x == 3:
        os._exit(7)
    time.sleep(0.3)
    return x * x


@pytest.mark.slow
def test_a_pool_tells_the_job_that_killed_its_worker_from_the_others_that_were_running():
    from wmr_sim.io.pool import Pool, WorkerDied

    pool = Pool(2)
    try:
        got = dict(pool.imap_unordered(_job, list(range(6))))
    finally:
        pool.close()
    assert sorted(got) == list(range(6))
    assert isinstance(got[3], WorkerDied) and "status 7" in str(got[3])
    assert all(got[i] == i * i for i in got if i != 3)


# ------------------------------------------------------------------- files cut short on --resume
RESUMED = """
[sweep]
name = "resumed"
controllers = ["dhp", "pi"]
experiments = ["eq28"]
seeds = [0]
train_cycles = 4
tuning = "quick"

[base.train]
plant = "nominal"

[[axis]]
field = "plant.wheel_damping"
values = [0.02, 0.5]
"""


@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory):
    from wmr_sim.studies import sweep

    out = tmp_path_factory.mktemp("finished") / "s"
    sweep.run_sweep(sweep_spec.parse_sweep(RESUMED), out, workers=1, progress=False)
    return out


def _file_of(out, kind: str):
    return {
        "cell": sorted((out / "cells").glob("*.json"))[0],
        "tuned_gains": out / "tuned_gains.json",
        "trained_metrics": out / "trained" / "seed0" / "metrics.json",
        "keys": out / "keys.json",
        "checkpoint": out / "trained" / "seed0" / "checkpoint" / "vnc.npz",
    }[kind]


WRONG_FIELDS = {
    "cell": {"status": 7, "rms_v": "small"},
    "tuned_gains": {"pi": {"kp": "high", "ki": None, "tuned_on": "x"}},
    "trained_metrics": {"train.cycles_done": "four"},
    "keys": {"cells": [1, 2]},
}


def _corrupt(f, how: str, kind: str) -> None:
    data = f.read_bytes()
    f.write_bytes(
        {
            "truncated": data[: len(data) // 2],
            "empty": b"",
            "not JSON": b"\xff\xfe{ not json",
            "wrong type": b"[1, 2, 3]\n",
            "wrong fields": json.dumps(WRONG_FIELDS.get(kind)).encode(),
        }[how]
    )


_BAD = ["truncated", "empty", "not JSON", "wrong type", "wrong fields"]
_BAD_FILES = [
    (kind, how)
    for kind in ("cell", "tuned_gains", "trained_metrics", "keys", "checkpoint")
    for how in _BAD
    if not (kind == "checkpoint" and how in ("wrong type", "wrong fields"))  # an npz archive: no JSON to mistype
]


@pytest.mark.parametrize("kind,how", one_of_each(_BAD_FILES))
def test_a_file_cut_short_is_redone_on_resume_and_said(finished_sweep, tmp_path, capsys, kind, how):
    """Each file `--resume` reads back (a cell's row, the tuned gains, a training's metrics and checkpoint, the keys
    of the last run) in each way a file goes bad: treated as missing, its work done again, said on stderr; never a
    traceback, every row whole at the end."""
    import shutil

    from wmr_sim.studies import sweep

    out = tmp_path / "s"
    shutil.copytree(finished_sweep, out)
    rows_before = pq_rows(out)
    f = _file_of(out, kind)
    _corrupt(f, how, kind)
    if kind != "cell":  # a tuning or training is read back by the cells that need it: they run again
        for c in (out / "cells").glob("*.json"):
            c.unlink()
    capsys.readouterr()
    assert main(["sweep", "--resume", str(out), "--workers", "1", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "Traceback" not in err and str(f) in err and "corrupt" in err, err
    rows = pq_rows(out)
    assert len(rows) == len(rows_before) and all(r["status"] == "ok" for r in rows)
    if kind == "cell":
        assert sweep.valid_cell(json.loads(f.read_text()))  # computed again
    elif kind == "tuned_gains":
        assert sweep._valid_gains(json.loads(f.read_text())["pi"])  # tuned again
    elif kind in ("trained_metrics", "checkpoint"):
        from wmr_sim.io import runs

        runs.load_checkpoint(out / "trained" / "seed0")  # trained again
        assert json.loads((out / "trained" / "seed0" / "metrics.json").read_text())["train.cycles_done"] == 4
    else:
        assert isinstance(json.loads(f.read_text())["cells"], dict)


def pq_rows(out) -> list[dict]:
    import pyarrow.parquet as pq

    return pq.read_table(out / "results.parquet").to_pylist()


# ------------------------------------------------------------------- runaway sizes
@pytest.mark.parametrize(
    ("axes", "needle"),
    [
        ('[[axis]]\nfield = "plant.slope"\nrange = [0.0, 0.1]\ncount = 3_000_000_000\n', "count must be"),
        ('[[axis]]\nfield = "plant.slope"\nrange = [0.0, 0.1]\ncount = 3e9\n', "count must be"),
        ('[[axis]]\nfield = "plant.slope"\nrange = [0.0, 0.1]\ncount = 20_001\n', "max_cells = 20000"),
        (  # each axis small, their product a runaway
            "".join(
                f'[[axis]]\nfield = "plant.{f}"\nrange = [0.0, 0.01]\ncount = 1000\n'
                for f in ("slope", "payload_mass", "encoder_noise", "wheel_radius_error")
            ),
            "more than max_cells",
        ),
    ],
)
def test_a_runaway_size_is_refused_before_anything_is_built(tmp_path, capsys, axes, needle):
    import tracemalloc

    mode = 'mode = "product"\n' if axes.count("[[axis]]") > 1 else ""
    text = f'[sweep]\nname = "big"\ncontrollers = ["pi"]\nexperiments = ["eq28"]\n{mode}{axes}'
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError, match=needle):
            sweep_plan.parse(text)
        assert tracemalloc.get_traced_memory()[1] < 50e6  # nothing of its size was made on the way
    finally:
        tracemalloc.stop()
    (tmp_path / "big.toml").write_text(text)
    assert main(["sweep", "--config", str(tmp_path / "big.toml"), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert needle in capsys.readouterr().err and not (tmp_path / "o").exists()


@pytest.mark.parametrize("workers", ["0", "-3", "65", "1000000"])
def test_workers_beyond_the_range_are_refused_before_anything_is_made(tmp_path, capsys, monkeypatch, workers):
    from wmr_sim.studies import sweep

    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(_sweep_text("w"))
    assert main(["sweep", "--config", "s.toml", "--workers", workers, "--quiet"]) == 2
    assert f"--workers must be an integer in [1, {sweep.MAX_WORKERS}], got {workers}" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()
    with pytest.raises(ConfigError, match="--workers"):  # the API: the same check
        sweep.run_sweep(sweep_spec.parse_sweep(_sweep_text("w")), tmp_path / "api", workers=int(workers))
    assert not (tmp_path / "api").exists()


def test_a_ray_cluster_that_is_not_there_leaves_no_folder_so_the_command_runs_again(tmp_path, capsys):
    pytest.importorskip("ray")
    from conftest import free_port

    from wmr_sim.cli.main import main

    f = tmp_path / "s.toml"
    f.write_text(
        '[sweep]\nname = "r"\ncontrollers = ["lqr"]\nexperiments = ["eq28"]\nseeds = [0]\n'
        '[[axis]]\nfield = "plant.floor_friction"\nvalues = [0.8, 1.0]\n'
    )
    args = ["sweep", "--config", str(f), "--backend", "ray", "--ray-address", f"127.0.0.1:{free_port()}"]
    for _ in range(2):  # the second is refused for the same reason, not because the first left a folder
        assert main([*args, "--out", str(tmp_path / "out"), "--quiet"]) == 2
        assert "no Ray cluster answers there" in capsys.readouterr().err
        assert not (tmp_path / "out").exists()
