"""The ground a plant ran on, for a recording: the compiled model's terrain geoms (those named ``terrain_*``, which
the `terrain` mismatch adds: `wmr_sim.plant.mismatches.Terrain`) as Rerun archetypes, to be logged static under
``<episode>/world/terrain/``:

- every sphere (the bumps, sunk so a cap of their height shows) in one ``bumps`` entity (`rr.Ellipsoids3D`);
- each box (the ramp's ``up``, ``top`` and ``down``) as ``<name>`` (`rr.Boxes3D`, rotated by the geom's quaternion,
  MuJoCo's w, x, y, z turned into Rerun's x, y, z, w);
- each heightfield as ``<name>`` (`rr.Mesh3D` of the elevation grid, in world coordinates, at most
  `MAX_HFIELD_SIDE` vertices a side: a finer field is drawn every k-th sample).

Names are the geom's less ``terrain_`` (``terrain_ramp_up`` → ``ramp_up``). Geoms of other types are left out.
"""

from __future__ import annotations

import numpy as np

TERRAIN_PREFIX = "terrain_"
MAX_HFIELD_SIDE = 256
"""The most vertices a side of a heightfield's mesh in a recording (a finer field is subsampled for display)."""


def _rgba(model, g: int) -> np.ndarray:
    return (np.clip(np.asarray(model.geom_rgba[g], dtype=float), 0, 1) * 255).astype(np.uint8)


def _xyzw(wxyz) -> list[float]:
    w, x, y, z = (float(a) for a in wxyz)
    return [x, y, z, w]


def terrain_geoms(model) -> list[int]:
    """The ids of the model's geoms named ``terrain_*``."""
    import mujoco

    names = (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(model.ngeom))
    return [g for g, name in enumerate(names) if name.startswith(TERRAIN_PREFIX)]


def heightfield_mesh(model, g: int, max_side: int = MAX_HFIELD_SIDE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The surface of heightfield geom `g` in world coordinates: (vertices (K, 3), triangles (T, 3), normals (K, 3)).

    MuJoCo's grid: hfield_size (rx, ry, z_top, z_base); sample (row i, column j) of the nrow × ncol data stands at
    x = −rx + 2 rx j/(ncol − 1), y = −ry + 2 ry i/(nrow − 1), z = z_top · data, in the geom's frame."""
    import mujoco

    h = int(model.geom_dataid[g])
    nrow, ncol = int(model.hfield_nrow[h]), int(model.hfield_ncol[h])
    adr = int(model.hfield_adr[h])
    rx, ry, z_top, _ = (float(a) for a in model.hfield_size[h])
    z = np.asarray(model.hfield_data[adr : adr + nrow * ncol], dtype=float).reshape(nrow, ncol) * z_top
    step = max(1, -(-max(nrow, ncol) // max_side))
    rows = np.unique(np.r_[np.arange(0, nrow, step), nrow - 1])
    cols = np.unique(np.r_[np.arange(0, ncol, step), ncol - 1])
    z = z[np.ix_(rows, cols)]
    y = -ry + 2 * ry * rows / (nrow - 1)
    x = -rx + 2 * rx * cols / (ncol - 1)
    X, Y = np.meshgrid(x, y)  # (rows, cols)
    local = np.column_stack([X.ravel(), Y.ravel(), z.ravel()])
    dz_dy, dz_dx = np.gradient(z, y, x)
    n = np.column_stack([-dz_dx.ravel(), -dz_dy.ravel(), np.ones(z.size)])
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, np.asarray(model.geom_quat[g], dtype=float))
    rot = rot.reshape(3, 3)
    verts = local @ rot.T + np.asarray(model.geom_pos[g], dtype=float)
    normals = n @ rot.T
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    nr, nc = z.shape
    i = (np.arange(nr - 1)[:, None] * nc + np.arange(nc - 1)[None, :]).ravel()  # each cell's corner (row, col)
    tris = np.concatenate([np.column_stack([i, i + 1, i + nc]), np.column_stack([i + 1, i + nc + 1, i + nc])])
    return verts, tris.astype(np.uint32), normals


def terrain_archetypes(model) -> list[tuple[str, object]]:
    """(entity name under ``world/terrain``, archetype) for the model's terrain geoms (none: an empty list)."""
    import mujoco
    import rerun as rr

    spheres, out = [], []
    for g in terrain_geoms(model):
        kind = int(model.geom_type[g])
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)[len(TERRAIN_PREFIX) :] or f"geom{g}"
        pos, size = np.asarray(model.geom_pos[g], dtype=float), np.asarray(model.geom_size[g], dtype=float)
        if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            spheres.append((pos, size[0], _rgba(model, g)))
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            box = rr.Boxes3D(
                centers=[pos],
                half_sizes=[size],
                quaternions=[_xyzw(model.geom_quat[g])],
                colors=[_rgba(model, g)],
                fill_mode=rr.components.FillMode.Solid,
            )
            out.append((name, box))
        elif kind == mujoco.mjtGeom.mjGEOM_HFIELD:
            verts, tris, normals = heightfield_mesh(model, g)
            mesh = rr.Mesh3D(
                vertex_positions=verts, triangle_indices=tris, vertex_normals=normals, albedo_factor=_rgba(model, g)
            )
            out.append((name, mesh))
    if spheres:
        bumps = rr.Ellipsoids3D(
            centers=[c for c, _, _ in spheres],
            half_sizes=[[r, r, r] for _, r, _ in spheres],
            colors=[rgba for _, _, rgba in spheres],
            fill_mode=rr.components.FillMode.Solid,
        )
        out.insert(0, ("bumps", bumps))
    return out
