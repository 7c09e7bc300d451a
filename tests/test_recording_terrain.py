"""The recording draws the ground the plant ran on: the terrain mismatch's bumps, ramp and heightfield, read back
from the .rrd as the model has them (`wmr_sim.io.recording_scene`)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import rerun.chunk as rrc

from wmr_sim.catalogue.build import make_plant
from wmr_sim.cli.main import main
from wmr_sim.io.recording import RECORDING_FILE, Recording
from wmr_sim.io.recording_scene import heightfield_mesh, terrain_geoms
from wmr_sim.settings import build


def plant_with_terrain(**opts):
    return make_plant(build({"plant": {"mismatches": ["terrain"]}, "mismatches": {"terrain": opts}}))


def terrain_of(tmp_path, model) -> dict[str, dict]:
    """What a recording of `model`'s terrain holds: entity (below ``ep/world/terrain/``) → its columns."""
    with Recording(tmp_path) as rec:
        rec.terrain(model, "ep")
    out: dict[str, dict] = {}
    for ch in rrc.RrdReader(str(tmp_path / RECORDING_FILE)).stream().filter(content="/ep/world/terrain/**"):
        assert ch.is_static
        name = str(ch.entity_path).strip("/").removeprefix("ep/world/terrain/")
        out.setdefault(name, {}).update(ch.to_record_batch().to_pydict())
    return out


def col(columns: dict, suffix: str) -> np.ndarray:
    """The one column named ``<archetype>:<suffix>`` of a static row, as an array."""
    (name,) = [k for k in columns if k.endswith(":" + suffix)]
    return np.asarray(columns[name][0], dtype=float)


def test_bumps_are_spheres_where_the_model_has_them(tmp_path):
    plant = plant_with_terrain(kind="bumps", height=0.02, count=30, area=[0.3, 3.0, -0.6, 0.6])
    m = plant.model
    got = terrain_of(tmp_path, m)
    assert set(got) == {"bumps"}
    g = terrain_geoms(m)
    assert len(g) == 30
    np.testing.assert_allclose(col(got["bumps"], "centers"), m.geom_pos[g], atol=1e-6)
    np.testing.assert_allclose(col(got["bumps"], "half_sizes"), np.repeat(m.geom_size[g, :1], 3, axis=1), atol=1e-6)
    tops = col(got["bumps"], "centers")[:, 2] + col(got["bumps"], "half_sizes")[:, 2]
    np.testing.assert_allclose(tops, 0.02, atol=1e-6)  # a cap of the bumps' height above the floor


def test_a_ramp_is_three_boxes_rotated_as_the_model(tmp_path):
    a = 0.2
    m = plant_with_terrain(kind="ramp", angle=a, start=0.5, length=1.0).model
    got = terrain_of(tmp_path, m)
    assert set(got) == {"ramp_up", "ramp_top", "ramp_down"}
    for name in got:
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"terrain_{name}")
        np.testing.assert_allclose(col(got[name], "centers").ravel(), m.geom_pos[g], atol=1e-6)
        np.testing.assert_allclose(col(got[name], "half_sizes").ravel(), m.geom_size[g], atol=1e-6)
        w, x, y, z = m.geom_quat[g]
        np.testing.assert_allclose(col(got[name], "quaternions").ravel(), [x, y, z, w], atol=1e-6)  # x, y, z, w
    tilt = 2 * math.asin(abs(col(got["ramp_up"], "quaternions").ravel()[1]))  # about y
    assert tilt == pytest.approx(a, abs=1e-6)


def test_a_heightfield_is_a_mesh_on_the_surface_mujoco_collides_with(tmp_path):
    yy, xx = np.mgrid[0:15, 0:21]
    z = np.sin(xx / 3.0) + 0.5 * np.cos(yy / 2.0) + 0.1 * xx  # asymmetric in x and y: a swapped axis would show
    np.save(tmp_path / "hills.npy", z)
    plant = plant_with_terrain(kind="heightfield", file=str(tmp_path / "hills.npy"), height=0.04, size=[2.0, 1.5])
    m = plant.model
    got = terrain_of(tmp_path, m)
    assert set(got) == {"heightfield"}
    verts = col(got["heightfield"], "vertex_positions")
    tris = np.asarray(got["heightfield"][next(k for k in got["heightfield"] if "triangle_indices" in k)][0])
    assert verts.shape == (15 * 21, 3) and tris.shape == (2 * 14 * 20, 3) and tris.max() == len(verts) - 1
    assert verts[:, 2].min() == pytest.approx(0.0, abs=1e-6) and verts[:, 2].max() == pytest.approx(0.04, abs=1e-6)
    data = mujoco.MjData(m)
    mujoco.mj_forward(m, data)
    (g,) = terrain_geoms(m)
    geomid = np.zeros(1, dtype=np.int32)
    for k in range(0, len(verts), 17):  # the mesh's vertices lie on the heightfield MuJoCo collides with
        x, y, top = verts[k]
        if abs(x - m.geom_pos[g][0]) > 1.99 or abs(y - m.geom_pos[g][1]) > 1.49:
            continue  # the edges: a ray may graze past them
        dist = mujoco.mj_ray(m, data, np.array([x, y, 1.0]), np.array([0, 0, -1.0]), None, 1, -1, geomid)
        assert geomid[0] == g and 1.0 - dist == pytest.approx(top, abs=1e-6), (k, x, y)
    small = heightfield_mesh(m, g, max_side=6)[0]  # a fine field is drawn subsampled, its corners kept
    assert len(small) < len(verts)
    np.testing.assert_allclose(small[[0, -1]], verts[[0, -1]], atol=1e-6)


def test_a_velocity_test_on_bumps_records_them_and_a_flat_run_no_terrain(tmp_path):
    cfg = tmp_path / "bumps.toml"
    cfg.write_text('[plant]\nmismatches = ["terrain"]\n[mismatches.terrain]\nkind = "bumps"\ncount = 12\n')
    pattern = tmp_path / "short.csv"
    pattern.write_text("t,v_d,w_d\n0,0.3,0.1\n0.5,0.5,-0.2\n")
    for name, extra in (("bumpy", ["--config", str(cfg)]), ("flat", [])):
        args = ["velocity-test", "--loop", "lqr", "--pattern", str(pattern), "--out", str(tmp_path / name), "--quiet"]
        assert main([*args, *extra]) == 0
    entities = {
        name: {str(ch.entity_path) for ch in rrc.RrdReader(str(tmp_path / name / RECORDING_FILE)).stream()}
        for name in ("bumpy", "flat")
    }
    assert "/velocity_test/world/terrain/bumps" in entities["bumpy"]
    assert not any("/terrain" in e for e in entities["flat"])
