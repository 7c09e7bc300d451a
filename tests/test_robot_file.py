"""`[plant] model`: a robot file of yours, read by every command, checked part by part (`wmr_sim.plant.model_file`)."""

from __future__ import annotations

import shutil
import subprocess
import sys

import numpy as np
import pytest

from wmr_sim.catalogue.build import make_plant
from wmr_sim.plant.config import PlantConfig
from wmr_sim.plant.model_file import DEFAULT_SCENE, ModelFileError, files_read
from wmr_sim.plant.mujoco_plant import Plant
from wmr_sim.settings import build, load_toml


def drive(plant: Plant, n: int = 100) -> np.ndarray:
    k = np.arange(n)
    for t in np.stack([4 * np.sin(0.1 * k) + 2, 3 * np.cos(0.07 * k)], axis=1):
        plant.step(t)
    return plant.data.qpos.copy()


@pytest.fixture
def models(tmp_path):
    """A copy of the shipped models/ folder elsewhere."""
    dst = tmp_path / "robot"
    shutil.copytree(DEFAULT_SCENE.parent, dst)
    return dst


def test_a_copy_of_our_robot_gives_our_numbers_bit_for_bit(models):
    np.testing.assert_array_equal(drive(Plant(PlantConfig(model=str(models / "scene.xml")))), drive(Plant()))
    assert [sha for _, sha in files_read(str(models / "scene.xml"))] == [sha for _, sha in files_read("")]


def test_parts_named_otherwise_are_found_through_plant_names(models):
    xml = (models / "wmr.xml").read_text()
    xml = xml.replace('joint name="left_wheel"', 'joint name="wheel_L"').replace(
        'joint="left_wheel"', 'joint="wheel_L"'
    )
    (models / "wmr.xml").write_text(xml.replace('motor name="left_motor"', 'motor name="motor_L"'))
    model = str(models / "scene.xml")
    with pytest.raises(ModelFileError, match="has no joint 'left_wheel'.*plant.names"):
        Plant(PlantConfig(model=model))
    mapped = PlantConfig(model=model, names=(("left_motor", "motor_L"), ("left_wheel", "wheel_L")))
    np.testing.assert_array_equal(drive(Plant(mapped)), drive(Plant()))


def test_a_robot_file_without_a_floor_gets_the_scenes(models):
    """wmr.xml alone (no floor, no slip patch): the plant adds them, and the robot rests on its wheels as in the
    scene (P at axle height r above the floor)."""
    plant = Plant(PlantConfig(model=str(models / "wmr.xml")))
    z = plant.data.qpos[plant.ids.root_qpos + 2]
    assert z == pytest.approx(0.125, abs=2e-3)
    assert plant.model.geom("floor").priority == 1 and plant.model.geom("slip_patch") is not None


def test_a_settings_file_reads_its_robot_from_its_own_folder(models, tmp_path, monkeypatch):
    (models / "robot.toml").write_text('[plant]\nmodel = "scene.xml"\n')
    monkeypatch.chdir(tmp_path)
    s = build(load_toml(models / "robot.toml"))
    assert s.plant.model == str((models / "scene.xml").resolve())
    assert make_plant(s).model_path == models / "scene.xml"


def test_a_robot_without_a_motor_stops_the_command_naming_it_and_writes_nothing(models, tmp_path):
    xml = (models / "wmr.xml").read_text()
    (models / "wmr.xml").write_text(xml.replace('<motor name="right_motor" class="motor" joint="right_wheel"/>', ""))
    (tmp_path / "cfg.toml").write_text(f'[plant]\nmodel = "{models / "scene.xml"}"\n')
    out = subprocess.run(
        [sys.executable, "-m", "wmr_sim", "velocity-test", "--loop", "pi", "--config", "cfg.toml", "--out", "run"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 2, out.stderr
    assert "has no actuator 'right_motor'" in out.stderr and str(models / "scene.xml") in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()


def test_a_file_mujoco_cannot_read_is_named(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><geom type='nonesuch'/></worldbody></mujoco>")
    with pytest.raises(ModelFileError, match="bad.xml.*MuJoCo cannot load it"):
        Plant(PlantConfig(model=str(bad)))
