"""The model card: the plant as MuJoCo computes it, in Table 1's symbols (`wmr model-card`, ``model_card.json``).

A robot file states its bodies' masses and inertias part by part; the controllers' nominal model (eq. (7)) needs them
lumped as the paper's Table 1 does. `card` compiles the file (a `Plant`, so every ``[plant]`` setting is applied:
payload, friction, torque limit), lets it come to rest, and reads MuJoCo's compiled ``body_mass``, ``body_inertia``,
``body_ipos``/``body_iquat`` (as ``xipos``/``ximat`` at rest) body by body:

- **mc**: the body = the chassis's subtree less the two rear-wheel bodies' subtrees (chassis, casters, payload);
  **d**: its CoM ahead of P (the chassis frame's origin, the rear-axle midpoint) along the chassis x axis;
  **Ic**: its yaw inertia (about the chassis z axis) about that CoM.
- **mw**, **Iw**, **Im** per rear wheel (the wheel body's subtree): mass, inertia about its axle (the hinge's axis
  line), about its vertical diameter (the one the yaw inertia I takes, ``2 Im``); `*_left`/`*_right` when they differ.
- **r_left**, **r_right**: the rear collision spheres' radii (a cylinder's radius for a cylinder); **b**: half the
  distance between the wheel bodies; **l**: the chassis collision box's length (left out for another shape).
- **m** = mc + mw_l + mw_r and **I**, **M11**, **M22** from these values by `wmr_sim.params.RobotParams` (the very
  formulas of the controllers' eq. (7), docs/design.md §2).
- The plant's other numbers: casters (count, trail, wheel radius, swivel and wheel damping), the floor's friction,
  the rear bearings' damping and frictionloss, the motors' torque limit, the physics timestep and Δ.

`nominal_params_from_model` turns the card of a robot file into the controllers' `RobotParams` (``[model] from =
"plant"``, `wmr_sim.settings.ModelSettings`). MuJoCo is imported here (the plant's room); never by a controller.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from wmr_sim.params import TABLE1, RobotParams
from wmr_sim.plant import model_file
from wmr_sim.plant.config import PlantConfig

TABLE1_SYMBOLS = ("d", "r", "b", "l", "mc", "mw", "Ic", "Iw", "Im")
"""The Table 1 parameters the nominal model takes (`RobotParams`' fields)."""
DERIVED = ("m", "I", "M11", "M22")
"""What eq. (7) computes from them (`RobotParams`' properties)."""


@dataclass(frozen=True)
class ModelCard:
    """The plant in Table 1's symbols, as MuJoCo computes it at rest (SI units; module docstring)."""

    file: str
    """The robot (scene) file."""
    mc: float
    d: float
    Ic: float
    mw_left: float
    mw_right: float
    Iw_left: float
    Iw_right: float
    Im_left: float
    Im_right: float
    r_left: float
    r_right: float
    b: float
    l: float | None  # noqa: E741  (the paper's symbol)
    """The chassis collision box's length; None where the chassis collides as another shape."""
    casters: int
    caster_trail: float | None
    caster_radius: float | None
    caster_swivel_damping: float | None
    caster_wheel_damping: float | None
    floor_friction: float
    wheel_damping: float
    wheel_frictionloss: float
    torque_limit: float | None
    """The motors' saturation [N m] (ctrlrange × gear); None for an unlimited motor."""
    timestep: float
    dt: float

    @property
    def mw(self) -> float:
        return 0.5 * (self.mw_left + self.mw_right)

    @property
    def Iw(self) -> float:
        return 0.5 * (self.Iw_left + self.Iw_right)

    @property
    def Im(self) -> float:
        return 0.5 * (self.Im_left + self.Im_right)

    @property
    def r(self) -> float:
        return 0.5 * (self.r_left + self.r_right)

    def params(self) -> RobotParams:
        """The card as the controllers' `RobotParams`: each wheel pair's mean; l of Table 1 where the file has no box
        (eq. (7) does not use l)."""
        return RobotParams(
            d=self.d,
            r=self.r,
            b=self.b,
            l=self.l if self.l is not None else TABLE1.l,
            mc=self.mc,
            mw=self.mw,
            Ic=self.Ic,
            Iw=self.Iw,
            Im=self.Im,
        )

    def to_dict(self) -> dict[str, float | int]:
        """The card keyed by symbol (what ``model_card.json``'s "plant" holds): a pair that differs left/right is given
        by side as well; what the file does not have (l, casters' numbers) is left out."""
        p = self.params()  # mw the wheels' mean: m = mc + mw_l + mw_r
        out: dict[str, float | int] = {"mc": self.mc, "mw": self.mw}
        for sym in ("mw", "Iw", "Im"):
            left, right = getattr(self, f"{sym}_left"), getattr(self, f"{sym}_right")
            if left != right:
                out[f"{sym}_left"], out[f"{sym}_right"] = left, right
        out.update(d=self.d, Ic=self.Ic, Iw=self.Iw, Im=self.Im, r=self.r, r_left=self.r_left, r_right=self.r_right)
        out["b"] = self.b
        if self.l is not None:
            out["l"] = self.l
        out.update(m=self.mc + self.mw_left + self.mw_right, I=p.I, M11=p.M11, M22=p.M22, casters=self.casters)
        for k in (
            "caster_trail",
            "caster_radius",
            "caster_swivel_damping",
            "caster_wheel_damping",
            "floor_friction",
            "wheel_damping",
            "wheel_frictionloss",
            "torque_limit",
            "timestep",
            "dt",
        ):
            if getattr(self, k) is not None:
                out[k] = getattr(self, k)
        return out


def nominal_dict(params: RobotParams) -> dict[str, float]:
    """The controllers' parameters keyed by symbol (``model_card.json``'s "nominal"): Table 1's and eq. (7)'s."""
    return {
        **{s: getattr(params, s) for s in ("mc", "mw", "d", "Ic", "Iw", "Im", "r", "b", "l")},
        **{s: getattr(params, s) for s in DERIVED},
    }


def card_json(card_: ModelCard, nominal: RobotParams) -> dict[str, dict]:
    """``{"plant": …, "nominal": …}``: what ``wmr model-card --json`` prints and ``model_card.json`` holds."""
    return {"plant": card_.to_dict(), "nominal": nominal_dict(nominal)}


NOMINAL_OF = {
    "r_left": "r",
    "r_right": "r",
    **{f"{s}_{side}": s for s in ("mw", "Iw", "Im") for side in ("left", "right")},
}
"""The nominal symbol a sided row of the card compares with."""

UNITS = {
    "mc": "kg",
    "mw": "kg",
    "mw_left": "kg",
    "mw_right": "kg",
    "m": "kg",
    "M11": "kg",
    "d": "m",
    "r": "m",
    "r_left": "m",
    "r_right": "m",
    "b": "m",
    "l": "m",
    "caster_trail": "m",
    "caster_radius": "m",
    "Ic": "kg m^2",
    "Iw": "kg m^2",
    "Im": "kg m^2",
    "I": "kg m^2",
    "M22": "kg m^2",
    "caster_swivel_damping": "N m s/rad",
    "caster_wheel_damping": "N m s/rad",
    "wheel_damping": "N m s/rad",
    "wheel_frictionloss": "N m",
    "torque_limit": "N m",
    "timestep": "s",
    "dt": "s",
}


def card_text(card_: ModelCard, nominal: RobotParams) -> str:
    """The card as a table: symbol, the plant's value (MuJoCo), the controllers' (nominal), their difference in % of
    the nominal."""
    return table_text(card_.to_dict(), nominal_dict(nominal), card_.file)


def table_text(plant: Mapping[str, float | int], nom: Mapping[str, float], file: str) -> str:
    """`card_text` from a card's dictionaries (``model_card.json``'s "plant" and "nominal") and its robot file."""
    rows = [("symbol", "unit", "plant (MuJoCo)", "nominal (controllers)", "difference")]
    for sym, value in plant.items():
        n = nom.get(NOMINAL_OF.get(sym, sym))
        unit = UNITS.get(sym, "")
        if sym.startswith(("mw_", "Iw_", "Im_")):
            unit = UNITS[sym[:2]]
        diff = "" if n is None or n == 0 else f"{100.0 * (value - n) / abs(n):+.2f} %".replace("-0.00", "+0.00")
        rows.append((sym, unit, _fmt(value), "" if n is None else _fmt(n), diff))
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    lines = [f"model card of {file}"]
    for i, row in enumerate(rows):
        cells = zip(row, widths, strict=True)
        lines.append("  ".join(c.ljust(w) if j < 2 else c.rjust(w) for j, (c, w) in enumerate(cells)))
        if i == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(line.rstrip() for line in lines)


def _fmt(x: float | int) -> str:
    return str(x) if isinstance(x, int) else f"{x:.6g}"


# ----------------------------------------------------------------------------------------------- the card
def card(config: PlantConfig | None = None, *, plant=None) -> ModelCard:
    """The card of the plant `config` builds (default: the shipped robot), or of a `Plant` already built (at rest:
    it is reset first)."""
    if plant is None:
        from wmr_sim.plant.mujoco_plant import Plant

        plant = Plant(config if config is not None else PlantConfig())
    plant.reset()
    return card_of(plant.model, plant.data, plant.names, file=str(plant.model_path), dt=plant.dt)


def card_of(m: mujoco.MjModel, d: mujoco.MjData, names: Mapping[str, str], *, file: str, dt: float) -> ModelCard:
    """The card of a compiled model `m` whose state `d` is at rest (`mj_forward` done), `names` our part → its name."""
    mujoco.mj_kinematics(m, d)

    def oid(kind, part: str) -> int:
        return mujoco.mj_name2id(m, kind, names.get(part, part))

    J, B, G = mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_GEOM
    chassis = oid(B, "chassis")
    P, R = d.xpos[chassis].copy(), d.xmat[chassis].reshape(3, 3).copy()
    zc = R[:, 2]
    joints = {s: oid(J, f"{s}_wheel") for s in ("left", "right")}
    wheels = {s: int(m.jnt_bodyid[j]) for s, j in joints.items()}
    body = [i for i in _subtree(m, chassis) if not any(_under(m, i, w) for w in wheels.values())]
    mc, com, inertia = _combined(m, d, body)
    com_c = R.T @ (com - P)
    wheel = {}
    for s, w in wheels.items():
        mass, c, Iw_com = _combined(m, d, _subtree(m, w))
        axis = d.xaxis[joints[s]]
        off = np.cross(c - d.xanchor[joints[s]], axis)  # the wheel's CoM off its axle line
        wheel[s] = (mass, float(axis @ Iw_com @ axis + mass * off @ off), float(zc @ Iw_com @ zc))
    radius = {}
    for s in ("left", "right"):
        g = oid(G, f"{s}_wheel_collision")
        radius[s] = float(m.geom_size[g, 0])
    b = 0.5 * float(np.linalg.norm(d.xpos[wheels["left"]] - d.xpos[wheels["right"]]))
    box = mujoco.mj_name2id(m, G, "chassis_collision")
    length = 2.0 * float(m.geom_size[box, 0]) if box >= 0 and m.geom_type[box] == mujoco.mjtGeom.mjGEOM_BOX else None
    casters = _casters(m, d)
    floor = oid(G, "floor")
    dofs = [int(m.jnt_dofadr[j]) for j in joints.values()]
    motor = oid(mujoco.mjtObj.mjOBJ_ACTUATOR, "left_motor")
    limited = bool(m.actuator_ctrllimited[motor])
    return ModelCard(
        file=file,
        mc=float(mc),
        d=float(com_c[0]),
        Ic=float(zc @ inertia @ zc),
        mw_left=float(wheel["left"][0]),
        mw_right=float(wheel["right"][0]),
        Iw_left=wheel["left"][1],
        Iw_right=wheel["right"][1],
        Im_left=wheel["left"][2],
        Im_right=wheel["right"][2],
        r_left=radius["left"],
        r_right=radius["right"],
        b=b,
        l=length,
        casters=casters["count"],
        caster_trail=casters["trail"],
        caster_radius=casters["radius"],
        caster_swivel_damping=casters["swivel_damping"],
        caster_wheel_damping=casters["wheel_damping"],
        floor_friction=float(m.geom_friction[floor, 0]) if floor >= 0 else math.nan,
        wheel_damping=float(np.mean(m.dof_damping[dofs])),
        wheel_frictionloss=float(np.mean(m.dof_frictionloss[dofs])),
        torque_limit=float(m.actuator_ctrlrange[motor, 1] * abs(m.actuator_gear[motor, 0])) if limited else None,
        timestep=float(m.opt.timestep),
        dt=float(dt),
    )


def _under(m: mujoco.MjModel, body: int, root: int) -> bool:
    """Whether `body` is `root` or hangs below it."""
    while body > 0:
        if body == root:
            return True
        body = int(m.body_parentid[body])
    return root == 0


def _subtree(m: mujoco.MjModel, root: int) -> list[int]:
    return [i for i in range(1, m.nbody) if _under(m, i, root)]


def _combined(m: mujoco.MjModel, d: mujoco.MjData, bodies: Iterable[int]):
    """Mass, CoM (world) and inertia tensor about that CoM (world axes) of a set of bodies, from MuJoCo's compiled
    body_mass and body_inertia in each body's inertial frame (ximat at rest: body_iquat composed with the pose)."""
    bodies = list(bodies)
    masses = m.body_mass[bodies]
    pos = d.xipos[bodies]
    mass = float(masses.sum())
    com = (masses[:, None] * pos).sum(axis=0) / mass if mass > 0 else d.xpos[bodies[0]].copy()
    inertia = np.zeros((3, 3))
    for i, mi, p in zip(bodies, masses, pos, strict=True):
        rot = d.ximat[i].reshape(3, 3)
        rr = p - com
        inertia += rot @ np.diag(m.body_inertia[i]) @ rot.T + mi * (rr @ rr * np.eye(3) - np.outer(rr, rr))
    return mass, com, inertia


def _casters(m: mujoco.MjModel, d: mujoco.MjData) -> dict:
    """The casters as the plant finds them (hinges named ``*caster*``, swivels ``*swivel*``): their count, mean trail
    (the caster wheel's axle behind its swivel axis), wheel radius (its collision sphere) and dampings."""
    name = mujoco.mjtObj.mjOBJ_JOINT
    hinges = [
        j
        for j in range(m.njnt)
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE and "caster" in (mujoco.mj_id2name(m, name, j) or "")
    ]
    swivels = [j for j in hinges if "swivel" in mujoco.mj_id2name(m, name, j)]
    wheels = [j for j in hinges if j not in swivels]
    trails, radii = [], []
    for sw in swivels:
        axis, anchor = d.xaxis[sw], d.xanchor[sw]
        for wj in wheels:
            if _under(m, int(m.jnt_bodyid[wj]), int(m.jnt_bodyid[sw])):
                trails.append(float(np.linalg.norm(np.cross(d.xanchor[wj] - anchor, axis))))
    for wj in wheels:
        wb = int(m.jnt_bodyid[wj])
        spheres = [
            float(m.geom_size[g, 0])
            for g in range(m.ngeom)
            if m.geom_bodyid[g] == wb
            and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
            and (m.geom_contype[g] or m.geom_conaffinity[g])
        ]
        radii.extend(spheres[:1])

    def mean(values):
        return float(np.mean(values)) if len(values) else None

    return {
        "count": len(swivels),
        "trail": mean(trails),
        "radius": mean(radii),
        "swivel_damping": mean(m.dof_damping[[int(m.jnt_dofadr[j]) for j in swivels]]),
        "wheel_damping": mean(m.dof_damping[[int(m.jnt_dofadr[j]) for j in wheels]]),
    }


# ------------------------------------------------------------------------------------ the nominal model
def nominal_params_from_model(model: str | Path | None = "", names: Iterable[tuple[str, str]] = ()) -> RobotParams:
    """The nominal eq. (7) parameters derived from the robot file `model` (``""``: the shipped scene), its parts named
    by `names` (``[plant.names]``): its card's `ModelCard.params`, of the robot as the file has it — every other
    ``[plant]`` setting at its default (a payload, a wheel-radius error, a mismatch are what the controllers are not
    told). Cached per (the file's and its includes' content hash, names)."""
    names = tuple(sorted(dict(names).items()))
    return _nominal(model_file.content_hash(model), str(model_file.model_path(model)), names)


@functools.lru_cache(maxsize=64)
def _nominal(content_hash: str, path: str, names: tuple[tuple[str, str], ...]) -> RobotParams:
    del content_hash  # the key: a file edited in place is read again
    return card(PlantConfig(model=path, names=names)).params()
