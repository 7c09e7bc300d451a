"""The model card (`wmr_sim.plant.card`, `wmr model-card`), ``[model]`` (`ModelSettings`: Table 1's parameters and
``from = "plant"``), and what every run directory keeps of its robot file (`wmr_sim.studies.model_record`)."""

from __future__ import annotations

import json
import shutil

import pytest
from conftest import cli

from wmr_sim import registry
from wmr_sim.params import TABLE1
from wmr_sim.plant import card
from wmr_sim.plant.config import PlantConfig
from wmr_sim.plant.mujoco_plant import MODELS_DIR
from wmr_sim.settings import ConfigError, Settings, build, load_toml

REL = 0.01
"""models/README.md's promise: every Table 1 number of the compiled model within 1 %."""
CHASSIS_MASS = 109.0
"""wmr.xml's chassis <inertial> mass (models/README.md: mc less the casters' 2 × 0.5 kg)."""
CHASSIS_X = 0.096092
"""Its CoM ahead of P (models/README.md, "Chassis inertial")."""
EXACT = 1e-9
"""Masses and positions come out of MuJoCo's compiler as the XML's numbers summed: exact to rounding."""


@pytest.fixture(scope="module")
def shipped() -> card.ModelCard:
    return card.card()


def test_the_shipped_robots_card_is_table_1_within_1_percent(shipped):
    c = shipped.to_dict()
    for sym in ("mc", "mw", "d", "Ic", "Iw", "Im", "r", "r_left", "r_right", "b", "l"):
        want = getattr(TABLE1, sym.split("_")[0])
        assert c[sym] == pytest.approx(want, rel=REL), sym
    # m and I are eq. (7)'s sums of those: within 1 % as well (each term is)
    for sym in ("m", "I", "M11", "M22"):
        assert c[sym] == pytest.approx(getattr(TABLE1, sym), rel=REL), sym
    assert not any(k.endswith(("_left", "_right")) and not k.startswith("r_") for k in c)  # symmetric wheels
    assert c["casters"] == 2 and c["caster_trail"] == pytest.approx(0.04, rel=EXACT)
    assert c["caster_radius"] == pytest.approx(0.05, rel=EXACT)
    cfg = PlantConfig()
    assert c["caster_swivel_damping"] == cfg.caster_swivel_damping
    assert c["caster_wheel_damping"] == cfg.caster_wheel_damping
    assert c["floor_friction"] == cfg.floor_friction and c["wheel_damping"] == cfg.wheel_damping
    assert c["wheel_frictionloss"] == cfg.wheel_frictionloss and c["torque_limit"] == cfg.torque_limit
    assert c["timestep"] == 0.002 and c["dt"] == pytest.approx(cfg.dt)
    # the card's I is eq. (7)'s formula on the card's own values
    p = shipped.params()
    assert c["I"] == pytest.approx(p.Ic + p.mc * p.d**2 + 2 * p.mw * p.b**2 + 2 * p.Im, rel=1e-12)


def test_the_card_follows_the_plant_settings():
    heavy = card.card(PlantConfig(payload_mass=10.0, torque_limit=20.0, floor_friction=0.7)).to_dict()
    assert heavy["mc"] == pytest.approx(TABLE1.mc + 10.0, rel=EXACT)  # the payload rides on the body
    assert heavy["torque_limit"] == 20.0 and heavy["floor_friction"] == 0.7


def _heavier_copy(tmp_path, factor: float = 1.2):
    """models/ copied with the chassis <inertial> mass × factor (the XML's text edited)."""
    folder = tmp_path / "models"
    shutil.copytree(MODELS_DIR, folder, ignore=shutil.ignore_patterns("*.md", "__pycache__"))
    xml = folder / "wmr.xml"
    text = xml.read_text()
    old = f'mass="{CHASSIS_MASS:g}"'
    assert text.count(old) == 1
    xml.write_text(text.replace(old, f'mass="{CHASSIS_MASS * factor:g}"'))
    return folder / "scene.xml"


def test_a_heavier_chassis_shows_in_the_card(tmp_path, shipped):
    scene = _heavier_copy(tmp_path)
    c = card.card(PlantConfig(model=str(scene)))
    # the body gains 20 % of the chassis's 109 kg (not of mc = 110: the casters keep theirs): +19.8 % of mc
    added = 0.2 * CHASSIS_MASS
    assert c.mc == pytest.approx(shipped.mc + added, rel=EXACT)
    assert (c.mc - shipped.mc) / shipped.mc == pytest.approx(added / TABLE1.mc, rel=EXACT)
    # its CoM moves toward the chassis's own (x0 < d): the mass-weighted mean
    assert c.d == pytest.approx((shipped.mc * shipped.d + added * CHASSIS_X) / c.mc, rel=1e-6)
    for sym in ("mw", "Iw", "Im", "b", "r"):  # the wheels are as they were (the rest pose tilts by ~1e-5 rad)
        assert getattr(c, sym) == pytest.approx(getattr(shipped, sym), rel=1e-9), sym


def test_from_plant_gives_the_files_parameters_to_the_controllers(tmp_path):
    scene = _heavier_copy(tmp_path)
    settings = build({"plant": {"model": str(scene)}, "model": {"from": "plant"}})
    got = registry.ControllerContext(settings=settings).model_params
    want = card.card(PlantConfig(model=str(scene))).params()
    assert got == want and got.mc == pytest.approx(TABLE1.mc + 0.2 * CHASSIS_MASS, rel=EXACT)
    # the scales act on top of the file's values
    scaled = build({"plant": {"model": str(scene)}, "model": {"from": "plant", "mass_scale": 2.0}})
    assert scaled.model_params().mc == pytest.approx(2 * want.mc, rel=1e-12)
    # cached per content: an edit of the file is read again
    text = (scene.parent / "wmr.xml").read_text().replace(f'mass="{CHASSIS_MASS * 1.2:g}"', 'mass="109"')
    (scene.parent / "wmr.xml").write_text(text)
    assert settings.model_params().mc == pytest.approx(TABLE1.mc, rel=EXACT)


def test_model_defaults_are_table_1_itself_and_the_fields_round_trip(tmp_path):
    assert Settings().model_params() is TABLE1
    assert build({"model": {"mc": 110.0, "from": "table1"}}).model_params() is TABLE1
    other = build({"model": {"mc": 50, "d": -0.05, "Ic": 0.5}}).model_params()
    assert (other.mc, other.d, other.Ic, other.mw) == (50.0, -0.05, 0.5, TABLE1.mw)
    d = build({"model": {"from": "plant"}}).to_dict()["model"]
    assert d["from"] == "plant" and "source" not in d
    f = tmp_path / "s.toml"
    f.write_text('[model]\nfrom = "plant"\nmass_scale = 1.5\n')
    assert build(load_toml(f)).model.source == "plant"


@pytest.mark.parametrize(
    "table, words",
    [
        ({"mc": -1.0}, "model.mc must be a number in [0.1, 10000] kg"),
        ({"d": 3.0}, "model.d must be a number in [-2, 2] m"),
        ({"Iw": float("nan")}, "model.Iw"),
        ({"from": "urdf"}, "model.from must be one of"),
        ({"source": "plant"}, "unknown setting(s) model.source"),
        ({"from": "plant", "b": 0.3}, "model.b = 0.3 is given, but model.from = 'plant'"),
    ],
)
def test_bad_model_settings_name_the_field(table, words):
    with pytest.raises(ConfigError) as exc:
        build({"model": table})
    assert words in str(exc.value)


# ----------------------------------------------------------------------------------------------- the command


def test_model_card_json_and_text(tmp_path, capsys):
    code, out, _ = cli(["model-card", "--json"], capsys)
    assert code == 0
    data = json.loads(out)
    assert set(data) == {"plant", "nominal"}
    assert set(data["nominal"]) == {"mc", "mw", "d", "Ic", "Iw", "Im", "r", "b", "l", "m", "I", "M11", "M22"}
    assert set(data["nominal"]) <= set(data["plant"])
    assert data["nominal"]["mc"] == TABLE1.mc
    code, out, _ = cli(["model-card"], capsys)
    assert code == 0 and "plant (MuJoCo)" in out and "nominal (controllers)" in out
    row = next(line for line in out.splitlines() if line.startswith("mc "))
    assert "+0.00 %" in row
    assert not list(tmp_path.iterdir())  # nothing written


def test_model_card_bad_input_exits_2_naming_the_file_or_part(tmp_path, capsys):
    cfg = tmp_path / "missing.toml"
    cfg.write_text('[plant]\nmodel = "no_such_robot.xml"\n')
    code, _, err = cli(["model-card", "--config", str(cfg)], capsys)
    assert code == 2 and "no_such_robot.xml" in err and len(err.strip().splitlines()) == 1
    scene = _heavier_copy(tmp_path)
    xml = scene.parent / "wmr.xml"
    xml.write_text(xml.read_text().replace('name="left_motor"', 'name="motor_L"'))
    cfg = tmp_path / "nomotor.toml"
    cfg.write_text(f'[plant]\nmodel = "{scene}"\n')
    code, _, err = cli(["model-card", "--config", str(cfg)], capsys)
    assert code == 2 and "left_motor" in err and len(err.strip().splitlines()) == 1


# ------------------------------------------------------------------------------------------- run directories
def test_a_run_records_its_robot_and_a_checkpoint_falls_back_to_the_copy(tmp_path, capsys):
    scene = _heavier_copy(tmp_path)
    cfg = tmp_path / "robot.toml"
    cfg.write_text(f'[plant]\nmodel = "{scene.name}"\n[model]\nfrom = "plant"\n')
    shutil.move(cfg, scene.parent / cfg.name)
    cfg = scene.parent / cfg.name
    run = tmp_path / "train"
    args = ["train", "--plant", "nominal", "--cycles", "1", "--config", str(cfg), "--out", str(run)]
    code, _, err = cli([*args, "--quiet", "--no-rerun"], capsys)
    assert code == 0, err
    files = json.loads((run / "model_files.json").read_text())
    assert files["main"] == "model/scene.xml"
    assert [f["copy"] for f in files["files"]] == ["model/scene.xml", "model/wmr.xml"]
    for f in files["files"]:
        assert (run / f["copy"]).read_bytes() == (scene.parent / f["copy"].split("/")[-1]).read_bytes()
    card_json = json.loads((run / "model_card.json").read_text())
    assert card_json["plant"]["mc"] == pytest.approx(TABLE1.mc + 0.2 * CHASSIS_MASS, rel=EXACT)
    assert card_json["nominal"]["mc"] == card_json["plant"]["mc"]  # from = "plant"

    shutil.rmtree(scene.parent)  # the robot file is gone: the run's copy stands in
    test = tmp_path / "test"
    code, _, err = cli(
        ["velocity-test", "--checkpoint", str(run), "--frozen", "--out", str(test), "--quiet", "--no-rerun"], capsys
    )
    assert code == 0, err
    assert "is gone; using the run's copy" in err and len(err.strip().splitlines()) == 1
    used = json.loads((test / "model_files.json").read_text())["files"][0]["path"]
    assert used == str((run / "model" / "scene.xml").resolve())
    again = json.loads((test / "model_card.json").read_text())
    assert again == card_json
