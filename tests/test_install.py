"""wmr as users install it: a built wheel in a fresh environment, run from outside the checkout; package data
(the MJCF, the example sweeps) found through importlib.resources; `--version`; a failed run leaves nothing
that blocks the same command; `wmr compare` says how to get the `rl` extra before any work."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from wmr_sim.cli.main import main
from wmr_sim.io import resources

REPO = Path(__file__).resolve().parent.parent


def test_models_and_sweeps_are_found_as_package_data():
    assert (resources.models_dir() / "scene.xml").is_file() and (resources.models_dir() / "wmr.xml").is_file()
    assert {"atlas", "friction", "payload", "slope", "sensing", "disturbances", "model"} <= set(resources.sweep_names())
    assert resources.find_sweep("atlas") == resources.sweeps_dir() / "atlas.toml"
    assert resources.find_sweep("friction.toml") == resources.sweeps_dir() / "friction.toml"
    with pytest.raises(FileNotFoundError, match="an example sweep: atlas, "):
        resources.find_sweep("nosuchsweep")


def test_sweep_by_name_from_another_directory(tmp_path, monkeypatch):
    from wmr_sim.studies.sweep_spec import load_sweep

    monkeypatch.chdir(tmp_path)
    assert load_sweep("friction").name == "friction"


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    from importlib.metadata import version

    assert capsys.readouterr().out.strip() == f"wmr {version('wmr-dhp')}"


@pytest.mark.parametrize(
    "error", [FileNotFoundError("MJCF model file not found: nowhere/scene.xml"), RuntimeError("a bug of ours")]
)
def test_a_run_that_fails_before_a_result_leaves_nothing_behind(tmp_path, monkeypatch, capsys, error):
    import wmr_sim.cli.commands  # noqa: F401  (every command's modules imported first: none binds the broken one)
    from wmr_sim.studies import experiments

    def broken(*_a, **_k):
        raise error

    monkeypatch.setattr(experiments, "make_plant", broken)
    out = tmp_path / "train"
    argv = ["train", "--cycles", "1", "--out", str(out), "--quiet"]  # the recording was already open
    if isinstance(error, OSError):  # a file it could not read: said in one line, exit 1
        assert main(argv) == 1
        assert "MJCF model file not found" in capsys.readouterr().err
    else:  # a bug of ours: its traceback, for the report
        with pytest.raises(RuntimeError):
            main(argv)
    assert not out.exists()
    monkeypatch.undo()
    # once the cause is fixed, the same command runs
    assert main(["train", "--plant", "nominal", "--cycles", "1", "--out", str(out), "--quiet"]) == 0
    assert (out / "metrics.json").is_file() and (out / "recording.rrd").is_file()


def test_compare_without_the_rl_extra_says_how_to_install_it_before_any_work(tmp_path, monkeypatch, capsys):
    import importlib.util

    real = importlib.util.find_spec

    def without_sb3(name, *a):
        return None if name == "stable_baselines3" else real(name, *a)

    monkeypatch.setattr(importlib.util, "find_spec", without_sb3)
    out = tmp_path / "c"
    assert main(["compare", "--quick", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "stable_baselines3" in err and "pip install" in err and "[rl]" in err and "--sac-steps 0" in err
    assert not out.exists()


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """Build the wheel, install it (no dependencies: those of this environment are put on the path, without its
    editable install of wmr) into a fresh venv; (venv python, wmr, environment, site-packages). This environment's
    pip installs it (``--python``) into a venv made without a pip of its own (ensurepip took ~15 s of the setup)."""
    tmp_path = tmp_path_factory.mktemp("wheel")
    dist = tmp_path / "dist"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist), str(REPO)], check=True, timeout=600
    )
    (wheel,) = dist.glob("wmr_dhp-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    for f in ("wmr_sim/models/scene.xml", "wmr_sim/models/wmr.xml", "wmr_sim/sweeps/atlas.toml"):
        assert f in names, f
    assert "wmr_sim/controllers/vnc.py" in names and not any(n.startswith("controllers/") for n in names)
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    # this environment's packages (mujoco, numpy, numba, ...) as a plain path: its .pth files, among them the
    # editable install that would point back at the checkout, are not processed
    Path(site, "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    pip = [sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "-q", str(wheel)]
    subprocess.run(pip, check=True, timeout=300)
    # an install directory numba cannot write to (a *file* where its __pycache__ would go: as root, permissions
    # would not stop it): the compiled kernel must fall back to the user's cache directory
    for pkg in ("wmr_sim/controllers", "wmr_sim"):
        shutil.rmtree(Path(site, pkg, "__pycache__"), ignore_errors=True)  # pip's byte-compiled files
        Path(site, pkg, "__pycache__").write_text("")
    cache = tmp_path / "user-cache"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "NUMBA_CACHE_DIR")}
    env["XDG_CACHE_HOME"] = str(cache)
    return py, str(venv / "bin" / "wmr"), env, cache


@pytest.mark.slow
def test_the_wheel_runs_every_command_from_outside_the_checkout(tmp_path, installed):
    """train (MuJoCo), velocity-test and drive from the installed wheel, in a folder outside the checkout."""
    py, wmr, env, cache = installed
    work = tmp_path / "elsewhere"
    work.mkdir()

    def run(*args):
        r = subprocess.run([wmr, *args], cwd=work, env=env, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, (args, r.stderr[-2000:])
        return r

    where = subprocess.run(
        [str(py), "-c", "import wmr_sim.plant.mujoco_plant as p; print(p.__file__); print(p.MODELS_DIR)"],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    assert all(str(REPO) not in w for w in where), where  # the wheel's files, not the checkout's
    run("train", "--cycles", "1", "--out", "t", "--quiet")
    assert json.loads((work / "t" / "metrics.json").read_text())["train.cycles_done"] == 1
    assert list(cache.rglob("vnc_kernel.step-*.nbi")), "the kernel was not cached in the user's cache directory"
    run("velocity-test", "--checkpoint", "t", "--out", "v", "--quiet", "--no-rerun")
    r = subprocess.run(
        [wmr, "drive", "--checkpoint", "t", "--path", "right_turn", "--posture", "kanayama", "--out", "d", "--quiet"],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert "Traceback" not in r.stderr, r.stderr[-2000:]
    m = json.loads((work / "d" / "metrics.json").read_text())
    assert r.returncode == (0 if m["drive.reached_end"] else 1), r.stderr[-2000:]  # 1: a 1-cycle VNC may fail
    assert run("--version").stdout.startswith("wmr ")


EXAMPLE_SWEEP = """
[sweep]
name = "mine"
controllers = ["lqr", "my_controllers:make_smc"]
experiments = ["eq28", "decaying_sine"]
seeds = [0]
train_cycles = 4
posture = "my_controllers:make_stanley"

[controllers."my_controllers:make_smc"]
rate = 6.0

[[axis]]
field = "model.mass_scale"
values = [0.8, 1.2]
"""

API_CHECK = """
import json, sys
import wmr_sim as wmr
assert "/elsewhere/" not in wmr.__file__, wmr.__file__   # the wheel's, not the folder named wmr_sim beside us
ep, row = wmr.velocity("my_controllers:make_smc")
_, _, drow = wmr.drive("my_controllers:make_smc", "my_controllers:make_stanley", path="decaying_sine")
_, _, krow = wmr.drive("my_controllers:make_smc", "kanayama", path="decaying_sine")
ep28, lrow = wmr.velocity("lqr")
print(json.dumps({"velocity": row, "drive": drow, "kanayama": krow, "lqr": lrow}))
"""


def _same_cell(cell: str, v) -> bool:
    """A table.csv cell is the API's value `v` to the last digit (a flag as True/False, NaN as nan)."""
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return cell == ("" if v is None else str(v))
    return float(cell) == v or (math.isnan(v) and cell == "nan")


@pytest.mark.slow
def test_the_example_controllers_run_through_every_command_from_the_wheel(tmp_path, installed):
    """examples/my_controllers.py, outside the checkout and the packages, beside a package of the user's named
    `controllers` and a folder named `wmr_sim`: velocity-test, drive, compare --quick --controllers, a 2-worker
    sweep that resumes; the CLI's numbers equal the API's to the last digit."""
    import csv

    py, wmr, env, _ = installed
    work = tmp_path / "elsewhere"
    work.mkdir()
    shutil.copy(REPO / "examples" / "my_controllers.py", work)
    (work / "controllers").mkdir()  # the user's own package of that name
    (work / "controllers" / "__init__.py").write_text("MINE = True\n")
    (work / "wmr_sim").mkdir()  # and a folder (of outputs, say) named like ours
    (work / "sweep.toml").write_text(EXAMPLE_SWEEP)

    def run(*args, rc=0):
        r = subprocess.run([wmr, *args], cwd=work, env=env, capture_output=True, text=True, timeout=900)
        assert r.returncode == rc, (args, r.stderr[-3000:])
        return r

    run("velocity-test", "--loop", "my_controllers:make_smc", "--out", "v", "--quiet", "--no-rerun")
    run(
        "drive",
        "--loop",
        "my_controllers:make_smc",
        "--posture",
        "my_controllers:make_stanley",
        "--path",
        "decaying_sine",
        "--out",
        "d",
        "--quiet",
        "--no-rerun",
    )
    names = "dhp,lqr,my_controllers:make_smc,kanayama,my_controllers:make_stanley"
    run(
        "compare",
        "--quick",
        "--controllers",
        names,
        "--sac-steps",
        "0",
        "--ppo-steps",
        "0",
        "--sac-path-steps",
        "0",
        "--ppo-path-steps",
        "0",
        "--out",
        "c",
        "--quiet",
        "--no-rerun",
    )
    # DHP was trained for its rows; no PNC drives here, so its inverse model was not fit
    assert (work / "c" / "dhp" / "checkpoint" / "vnc.npz").is_file()
    assert not (work / "c" / "dhp" / "checkpoint" / "pnc.npz").exists()
    run("sweep", "--config", "sweep.toml", "--workers", "2", "--out", "s", "--quiet")
    first = (work / "s" / "results.csv").read_text()
    cells = sorted((work / "s" / "cells").glob("*.json"))
    assert len(cells) == 8
    for c in cells[:3]:  # as if interrupted: these cells were not finished
        c.unlink()
    run("sweep", "--resume", "s", "--workers", "2", "--quiet")
    rows = list(csv.DictReader(open(work / "s" / "results.csv")))
    assert {r["status"] for r in rows} == {"ok"}, [r["error"] for r in rows]
    assert {r["controller"] for r in rows} == {"lqr", "my_controllers:make_smc"}
    strip = [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(first.splitlines())]
    assert strip == [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]  # the resumed cells, identical

    api = json.loads(
        subprocess.run(
            [str(py), "-c", API_CHECK], cwd=work, env=env, capture_output=True, text=True, check=True, timeout=600
        ).stdout
    )
    vt = json.loads((work / "v" / "metrics.json").read_text())
    assert (
        vt["velocity_test.rms_v"] == api["velocity"]["rms_v"] and vt["velocity_test.rms_w"] == api["velocity"]["rms_w"]
    )
    dr = json.loads((work / "d" / "metrics.json").read_text())
    assert dr["drive.rms_cross_track_m"] == api["drive"]["rms_cross_track_m"]
    table = {(r["experiment"], r["controller"]): r for r in csv.DictReader(open(work / "c" / "table.csv"))}
    for ctrl, key in (("my_controllers:make_smc", "velocity"), ("lqr", "lqr")):
        row = table[("eq28", ctrl)]
        for k, v in api[key].items():  # every metric, every digit
            assert _same_cell(row[k], v), (ctrl, k, row[k], v)
    # --quick drives the cross: the user's posture controller behind DHP, Kanayama (the first) before every loop
    drive_row = table[("decaying_sine", "kanayama+my_controllers:make_smc")]
    for k, v in api["kanayama"].items():
        assert _same_cell(drive_row[k], v), (k, drive_row[k], v)
    assert ("eq28", "dhp") in table and ("decaying_sine", "my_controllers:make_stanley+dhp") in table
