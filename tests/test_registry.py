"""The controller registry (wmr_sim.registry): built-ins satisfy the protocols and are made as before, names from
outside the repo resolve (module:factory, file.py:factory, a distribution's entry point), bad names are refused,
options reach the factory, and the identity a sweep keys cells on changes with options and versions."""

from __future__ import annotations

import dataclasses
import sys
import textwrap

import numpy as np
import pytest
from wmr_sim.controllers.protocols import DriveContext, PostureController, VelocityLoop

import wmr_sim
from wmr_sim import catalogue, registry
from wmr_sim.catalogue.build import make_vnc, model_based_loop
from wmr_sim.catalogue.learners import learner_vnc
from wmr_sim.settings import ConfigError, build
from wmr_sim.tasks import commands as cmd
from wmr_sim.tasks.episodes import run_velocity_episode
from wmr_sim.tasks.nominal_plant import NominalPlant

SMC = """
class Loop:
    def __init__(self, ctx):
        self.gain = float(ctx.options.get("gain", 1.0))
        self.limit = ctx.torque_limit
        self.mass = ctx.model_params.m
    def reset(self):
        self.n = 0
    def act(self, R, R_d):
        self.n += 1
        u = self.gain * self.mass * (R_d[0] - R[0])
        return u, u
    def signals(self):
        return {"n": float(self.n)}

def make(ctx):
    return Loop(ctx)

make.version = "{version}"

class Post:
    def __init__(self, ctx):
        self.path = ctx.path
        self.seen = []
    def reset(self, pose):
        pass
    def command(self, pose, planned, context):
        self.seen.append((context.step, tuple(context.target)))
        return 0.3, 0.0

def make_post(ctx):
    return Post(ctx)

def make_nothing(ctx):
    return object()
"""


@pytest.fixture
def user_dir(tmp_path, monkeypatch):
    """A folder of a user's: their controllers in regmine.py, beside folders named like the project's packages."""
    (tmp_path / "regmine.py").write_text(SMC.replace("{version}", "1"))
    for pkg in ("controllers", "wmr_sim"):  # these must not shadow the project's packages
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("raise ImportError('the user folder shadowed the project')\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", str(tmp_path))])
    for key in list(registry._RESOLVED):
        registry._RESOLVED.pop(key)
    sys.modules.pop("regmine", None)
    yield tmp_path
    sys.modules.pop("regmine", None)
    registry._RESOLVED.clear()


def _ctx(**kw):
    return registry.ControllerContext(settings=build({"train": {"plant": "nominal"}}), **kw)


def test_every_builtin_satisfies_its_protocol():
    s = build({"train": {"plant": "nominal"}})
    for name in registry.names("velocity"):
        if name in ("sac", "ppo"):  # they need a trained actor (tests/test_rl_baseline.py)
            continue
        e = registry.entry(name)
        trained = None
        if e.training is not None:
            trained = make_vnc(dataclasses.replace(s, vnc=learner_vnc(s.vnc, e.training)))
        gains = {"pi": {"kp": 20.0, "ki": 200.0}, "computed_torque": {"kp": 20.0, "ki": 0.0}}
        loop = registry.make(name, registry.ControllerContext(settings=s, trained=trained, gains=gains))
        assert isinstance(loop, VelocityLoop), name
    from wmr_sim.controllers.inverse_model import InverseVelocityModel

    inverse = InverseVelocityModel(s.inverse, dt=s.plant.dt, rng=np.random.default_rng(0))
    for name in registry.names("posture"):
        post = registry.make(name, registry.ControllerContext(settings=s, inverse=inverse))
        assert isinstance(post, PostureController), name


def test_a_registry_made_builtin_drives_exactly_as_its_constructor():
    """The registry adds nothing to a built-in: the same torques, bit for bit, as the loop built directly."""
    s = build({"train": {"plant": "nominal"}})
    commands = cmd.velocity_test()[:200]
    direct = run_velocity_episode(NominalPlant(), model_based_loop(s, "mpc"), commands).torque
    made = run_velocity_episode(NominalPlant(), registry.make("mpc", _ctx()), commands).torque
    assert np.array_equal(direct, made)


def test_unknown_names_are_refused_with_the_known_ones():
    with pytest.raises(ConfigError, match="unknown posture controller 'stanley'.*kanayama"):
        registry.entry("stanley", "posture")
    with pytest.raises(ConfigError, match="'kanayama' is a posture controller, not a velocity loop"):
        registry.entry("kanayama", "velocity")
    with pytest.raises(ConfigError, match="drive.posture.*'stanley'"):  # never the fuzzy controller instead
        registry.check_settings(build({"drive": {"posture": "stanley"}}))
    with pytest.raises(ConfigError, match="cannot import 'no_such_module_xyz'"):
        registry.entry("no_such_module_xyz:make")


def test_an_entry_point_resolves_from_the_current_folder_without_shadowing_the_project(user_dir):
    e = registry.entry("regmine:make")
    assert e.source == "regmine:make" and e.version == "1"
    loop = registry.make("regmine:make", _ctx(options={"gain": 3.0}), kind="velocity")
    assert loop.gain == 3.0 and loop.limit == 40.0
    assert sys.path[-1] == str(user_dir)  # appended: the project's packages come first
    import wmr_sim.controllers.vnc  # noqa: F401  (still the project's, not the user's folder)

    assert "shadowed" not in repr(sys.modules["wmr_sim.controllers"])
    file_loop = registry.make(f"{user_dir / 'regmine.py'}:make", _ctx(), kind="velocity")
    assert type(file_loop).__name__ == "Loop"
    with pytest.raises(registry.ControllerError, match="without reset, act"):
        registry.make("regmine:make_nothing", _ctx(), kind="velocity")
    with pytest.raises(ConfigError, match="has no 'missing'"):
        registry.entry("regmine:missing")


def test_a_distribution_entry_point_resolves_by_its_name(tmp_path, monkeypatch):
    pkg = tmp_path / "site"
    (pkg / "wmr_fake_loops").mkdir(parents=True)
    (pkg / "wmr_fake_loops" / "__init__.py").write_text(SMC.replace("{version}", "7"))
    info = pkg / "wmr_fake_loops-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: wmr-fake-loops\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[wmr_sim.controllers]\nfake_loop = wmr_fake_loops:make\n")
    monkeypatch.syspath_prepend(str(pkg))
    registry._RESOLVED.pop("fake_loop", None)
    e = registry.entry("fake_loop", "velocity")
    assert e.source == "wmr-fake-loops: wmr_fake_loops:make" and e.version == "7"
    assert isinstance(registry.make("fake_loop", _ctx()), VelocityLoop)
    registry._RESOLVED.pop("fake_loop", None)


def test_options_reach_a_builtin_and_unknown_options_are_refused():
    s = build({"controllers": {"kanayama": {"kx": 3.0}}})
    assert registry.make("kanayama", registry.ControllerContext(settings=s)).kx == 3.0
    with pytest.raises(ConfigError, match=r"\[controllers.kanayama\]: unknown option\(s\) \['kz'\]"):
        registry.make("kanayama", registry.ControllerContext(settings=build({"controllers": {"kanayama": {"kz": 1}}})))
    with pytest.raises(ConfigError, match="lqr takes no options"):
        registry.make("lqr", _ctx(options={"q": 1}))
    with pytest.raises(ConfigError, match=r"\[controllers\] must hold one table per controller"):
        build({"controllers": {"kanayama": 3}})


def test_register_adds_a_name_and_refuses_a_builtin():
    registry.register("test_zero_loop", lambda ctx: _Zero(), kind="velocity", replace=True)
    assert "test_zero_loop" in registry.names("velocity")
    assert isinstance(wmr_sim.make_controller("test_zero_loop"), _Zero)
    with pytest.raises(ConfigError, match="already registered"):
        registry.register("lqr", lambda ctx: _Zero())


class _Zero:
    def reset(self):
        pass

    def act(self, R, R_d):
        return 0.0, 0.0


def test_identity_changes_with_options_and_version(user_dir):
    a = registry.identity("regmine:make", {"gain": 1.0})
    assert a != registry.identity("regmine:make", {"gain": 2.0})
    (user_dir / "regmine.py").write_text(SMC.replace("{version}", "2"))
    sys.modules.pop("regmine", None)
    registry._RESOLVED.pop("regmine:make", None)
    assert registry.identity("regmine:make", {"gain": 1.0})["version"] == "2"


def test_a_posture_controller_gets_the_planners_context(user_dir):
    from wmr_sim.studies.experiments import run_drive

    s = build({"train": {"plant": "nominal"}, "drive": {"time_limit_factor": 1.0}})
    post = registry.make("regmine:make_post", _ctx(path=np.zeros((2, 2))), kind="posture")
    ep, path = run_drive(s, _Zero(), None, path_name="cosine", posture=post, plant=NominalPlant())
    assert len(post.seen) == len(ep.target) > 0
    assert [n for n, _ in post.seen] == list(range(len(post.seen)))
    assert np.array_equal(np.array([t for _, t in post.seen]), ep.target)  # the planner's target, every step
    ctx = DriveContext(path, path, dt=0.02, v_ref=0.5, time_limit_s=10.0)
    assert ctx.smoothed.shape == path.shape


def test_a_loops_signals_are_recorded():
    from wmr_sim.tasks.episodes import Detail

    class Sig(_Zero):
        k = 0

        def act(self, R, R_d):
            self.k += 1
            return 0.0, 0.0

        def signals(self):
            return {"k": float(self.k)}

    ep = run_velocity_episode(NominalPlant(), Sig(), cmd.velocity_test()[:5], detail=True)
    assert np.array_equal(ep.detail["signals"]["k"], [1.0, 2.0, 3.0, 4.0, 5.0])
    assert Detail  # the class that records them


def test_the_public_api_is_lazy_and_listed():
    import subprocess

    code = "import sys, wmr_sim; print(len(wmr_sim.__all__), 'mujoco' in sys.modules, 'velocity' in dir(wmr_sim))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out[1:] == ["False", "True"] and int(out[0]) >= 15
    for name in wmr_sim.__all__:
        assert getattr(wmr_sim, name) is not None


@pytest.mark.slow
def test_a_sweep_runs_an_outside_loop_on_each_cells_model_and_keys_it_by_identity(user_dir):
    """A sweep names `regmine:make`: its factory sees each cell's perturbed [model]; options and version are in the
    cell key (a retuned loop reruns, an unchanged one is reused)."""
    from wmr_sim.studies import sweep, sweep_plan

    text = textwrap.dedent(
        """
        [sweep]
        controllers = ["regmine:make", "lqr"]
        experiments = ["eq28"]
        train_cycles = 4
        [base.train]
        plant = "nominal"
        [controllers."regmine:make"]
        gain = 0.05
        [[axis]]
        field = "model.mass_scale"
        values = [0.5, 1.0]
        """
    )
    spec = sweep_plan.parse(text)
    summary = sweep.run_sweep(spec, user_dir / "s", workers=1, progress=False)
    assert summary["sweep.failed_cells"] == 0 and summary["sweep.error_cells"] == 0
    rows = {(r["controller"], r["value"]): r for r in sweep.collect(spec, user_dir / "s")}
    mine = [rows[("regmine:make", v)]["rms_v"] for v in (0.5, 1.0)]
    assert mine[0] != mine[1]  # the loop's torques scale with the cell's model mass
    from wmr_sim import api

    s = build(
        {"train": {"plant": "nominal"}, "model": {"mass_scale": 0.5}, "controllers": {"regmine:make": {"gain": 0.05}}}
    )
    assert api.velocity("regmine:make", settings=s)[1]["rms_v"] == mine[0]  # the API's number, every digit
    keys = {c.key for c in spec.cells if c.controller == "regmine:make"}
    retuned = sweep_plan.parse(text.replace("gain = 0.05", "gain = 0.06"))
    assert not keys & {c.key for c in retuned.cells if c.controller == "regmine:make"}
    lqr = {c.key for c in spec.cells if c.controller == "lqr"}
    assert lqr == {c.key for c in retuned.cells if c.controller == "lqr"}  # the others are reused


@pytest.mark.slow
def test_a_sweep_records_a_raising_controller_and_goes_on(user_dir):
    from wmr_sim.studies import sweep, sweep_plan

    (user_dir / "bad.py").write_text("def make(ctx):\n    raise RuntimeError('my bug')\n")
    text = '[sweep]\ncontrollers = ["bad:make", "lqr"]\nexperiments = ["eq28"]\ntrain_cycles = 4\n'
    text += '[base.train]\nplant = "nominal"\n'
    with pytest.raises(ConfigError, match="'bad' has no 'nothing'"):  # refused before any cell runs
        sweep_plan.parse(text.replace('"bad:make"', '"bad:nothing"'))
    summary = sweep.run_sweep(sweep_plan.parse(text), user_dir / "s", workers=1, progress=False)
    assert summary["sweep.error_cells"] == 1 and summary["sweep.failed_cells"] == 1
    log = (user_dir / "s" / "errors.log").read_text()
    assert "RuntimeError: my bug" in log and "Traceback" in log


def test_a_drive_in_detail_keeps_its_bodies_and_signals_for_the_recording():
    """A drive's per-step extras (the bodies' poses, the loop's signals) come back with the episode, one row per
    step driven (they were dropped before: a drive's recording showed no robot moving)."""
    from wmr_sim.studies.experiments import run_drive

    class Sig(_Zero):
        def act(self, R, R_d):
            return 5.0, 5.0

        def signals(self):
            return {"one": 1.0}

    s = build({"train": {"plant": "nominal"}, "drive": {"time_limit_factor": 1.0}})
    ep, _ = run_drive(s, Sig(), None, path_name="cosine", posture="kanayama", plant=NominalPlant(), detail=True)
    n = len(ep.torque)
    assert n > 0 and ep.detail["body_pos"].shape[:2] == (n, 1) and np.isfinite(ep.detail["body_pos"]).all()
    assert np.array_equal(ep.detail["signals"]["one"], np.ones(n))


SPELLINGS = [
    "ctl/one.py:make",
    "./ctl/one.py:make",
    "ctl//one.py:make",
    "ctl/../ctl/one.py:make",
    "{abs}/ctl/one.py:make",
    "link.py:make",  # a symbolic link to the same file
]


@pytest.mark.parametrize("other", SPELLINGS[1:])
def test_a_controller_file_spelt_two_ways_is_one_controller(user_dir, other):
    """A file entry point's path is resolved: another spelling of the same file is a repeat, and finds its options."""
    (user_dir / "ctl").mkdir()
    (user_dir / "ctl" / "one.py").write_text(SMC.replace("{version}", "1"))
    (user_dir / "link.py").symlink_to(user_dir / "ctl" / "one.py")
    other = other.replace("{abs}", str(user_dir))
    assert registry.canonical(other) == registry.canonical("ctl/one.py:make") == f"{user_dir}/ctl/one.py:make"
    with pytest.raises(ConfigError, match=r"--controllers: .* is given twice \(as 'ctl/one.py:make': the same file\)"):
        registry.check_names(["ctl/one.py:make", other], "--controllers")
    assert registry.entry(other).factory is registry.entry("ctl/one.py:make").factory  # one module
    s = build({"train": {"plant": "nominal"}, "controllers": {"ctl/one.py:make": {"gain": 4.0}}})
    assert registry.options_of(s, other) == {"gain": 4.0}
    assert registry.make(other, registry.ControllerContext(settings=s)).gain == 4.0


@pytest.mark.parametrize("other", ["ctl/two.py:make", "ctl/one.py:make_nothing", "regmine:make", "lqr"])
def test_other_controllers_stay_apart(user_dir, other):
    (user_dir / "ctl").mkdir()
    for f in ("one", "two"):
        (user_dir / "ctl" / f"{f}.py").write_text(SMC.replace("{version}", "1"))
    assert registry.check_names(["ctl/one.py:make", other], "--add") == ["ctl/one.py:make", other]
    s = build({"controllers": {"ctl/one.py:make": {"gain": 4.0}}})
    assert registry.options_of(s, other) == {}
    assert registry.canonical(other) != registry.canonical("ctl/one.py:make")


def test_two_option_tables_for_one_file_are_refused(user_dir):
    (user_dir / "ctl").mkdir()
    (user_dir / "ctl" / "one.py").write_text(SMC.replace("{version}", "1"))
    s = build({"controllers": {"./ctl/one.py:make": {"gain": 2.0}, "ctl//one.py:make": {"gain": 3.0}}})
    with pytest.raises(ConfigError, match=r"\[controllers\]: .* name the same controller"):
        registry.options_of(s, "ctl/one.py:make")
    assert registry.options_of(s, "./ctl/one.py:make") == {"gain": 2.0}  # its own table first


def test_the_settings_name_controllers_and_the_registry_checks_them_where_they_meet():
    """Settings hold a posture controller's name without resolving it (no settings → registry edge); the registry
    resolves it where settings meet it (`check_settings`: the command line, the API, the studies)."""
    s = build({"drive": {"posture": "stanley"}})  # built: the settings do not know the registry
    assert s.drive.posture == "stanley"
    with pytest.raises(ConfigError, match="drive.posture: unknown posture controller 'stanley'"):
        registry.check_settings(s)
    with pytest.raises(ConfigError, match="drive.posture: 'pi' is a velocity loop"):
        registry.check_settings(build({"drive": {"posture": "pi"}}))
    ok = build({"drive": {"posture": "kanayama"}})
    assert registry.check_settings(ok) is ok


def test_every_builtin_is_listed_once_in_the_catalogue_and_its_code_is_its_factory():
    """One table (`wmr_sim.catalogue.BUILTINS`): each built-in's entry says what its row says; its code is its
    factory's target in the catalogue, which resolves to a function defined in that module (the module a sweep's
    code version starts from)."""
    import importlib

    rows = {b.name: b for b in catalogue.BUILTINS}
    assert len(rows) == len(catalogue.BUILTINS)
    assert [n for n in registry.names() if registry.entry(n).builtin] == list(rows)
    for name, b in rows.items():
        e = registry.entry(name)
        assert (e.kind, e.summary, e.training, e.reads, e.needs) == (b.kind, b.summary, b.training, b.reads, b.needs)
        mod, _, fn = b.target.partition(":")
        assert e.code == (b.target,) and mod.startswith("wmr_sim.catalogue.")
        assert importlib.import_module(mod).__dict__[fn].__module__ == mod, name
    assert set(catalogue.DEFAULT_SWEEP) <= set(rows)
    assert [n for n, b in rows.items() if b.needs] == ["sac", "ppo"]


def test_dhp_plus_means_one_thing_with_the_vnc_defaults():
    """``dhp_plus`` as a training controller learns (`learner_vnc`: the [vnc] settings with preview and memory) and as
    `wmr compare --designs` trains it (`design_config`: every design at its tuned rates) are one VNC at [vnc]'s
    defaults (configs/dhp-plus.toml); they part only where [vnc] sets other rates."""
    from wmr_sim.controllers.adp import design_config, learner_config

    base = build({}).vnc
    assert learner_vnc(base, "dhp_plus") == design_config(base, "dhp_plus") == learner_config(base, "dhp_plus")
    slow = dataclasses.replace(base, alpha=0.5)
    assert learner_vnc(slow, "dhp_plus").alpha == 0.5 and design_config(slow, "dhp_plus").alpha == 0.8
    assert learner_vnc(base, "dhp") is base and design_config(base, "dhp").beta == 0.1
