"""The robot file the plant loads (``[plant] model``): read, checked part by part, completed, edited, compiled.

- **Checked**: every part of `wmr_sim.plant.config.PARTS` the plant needs, under our name or the one ``[plant.names]``
  maps it to, of the right kind (a free joint ``root``, hinges ``left_wheel``/``right_wheel``, motors, the chassis
  body, the rear wheels' collision geoms); a missing one is a `ModelFileError` naming it and the file.
- **Completed**: a robot file without the shipped scene's ``floor``, ``payload`` or ``slip_patch`` gets them, as
  `models/scene.xml` and `models/wmr.xml` define them, so every ``[plant]`` setting acts on any robot.
- **Edited**: a mismatch's ``edit(spec)`` (`wmr_sim.plant.mismatches`) changes the `mujoco.MjSpec` before it is
  compiled. A file that needs neither is loaded as it is (`MjModel.from_xml_path`): the shipped robot gives the
  numbers it always gave, bit for bit.
- **Recorded**: `files_read` lists the file and every file it includes, each with its sha256 (what a run records
  and copies, and what a sweep cell's key hashes).
"""

from __future__ import annotations

import hashlib
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

import mujoco

from wmr_sim.io.resources import models_dir
from wmr_sim.plant.config import PARTS, MismatchFailed

DEFAULT_SCENE = models_dir() / "scene.xml"
REQUIRED = ("root", "left_wheel", "right_wheel", "left_motor", "right_motor", "chassis")
"""The parts a robot file must have (under our name or its ``[plant.names]`` one)."""
_OBJ = {
    "joint": mujoco.mjtObj.mjOBJ_JOINT,
    "actuator": mujoco.mjtObj.mjOBJ_ACTUATOR,
    "body": mujoco.mjtObj.mjOBJ_BODY,
    "geom": mujoco.mjtObj.mjOBJ_GEOM,
}
_FLOOR_CONTACT = {"condim": 3, "priority": 1, "contype": 1, "conaffinity": 1}


class ModelFileError(ValueError):
    """The robot file is missing, is not MJCF MuJoCo compiles, or lacks a part the plant needs (exit 2)."""


def model_path(model: str | Path | None) -> Path:
    """The file ``[plant] model`` names (``""`` or None: the shipped scene), refused if it is not there."""
    path = Path(model).expanduser() if model else DEFAULT_SCENE
    if not path.is_file():
        raise ModelFileError(f"plant.model: MJCF file not found: {str(path)!r}")
    return path


def files_read(model: str | Path | None) -> list[tuple[Path, str]]:
    """(path, sha256) of the robot file and of every file it includes (recursively), the file first."""
    out: list[tuple[Path, str]] = []
    seen: set[Path] = set()

    def walk(p: Path) -> None:
        p = p.resolve()
        if p in seen or not p.is_file():
            return
        seen.add(p)
        data = p.read_bytes()
        out.append((p, hashlib.sha256(data).hexdigest()))
        try:
            root = ET.fromstring(data)
        except ET.ParseError:
            return
        for inc in root.iter("include"):
            f = inc.get("file")
            if f:
                walk(p.parent / f)

    walk(model_path(model))
    return out


def content_hash(model: str | Path | None) -> str:
    """One sha256 over the robot file and its includes (their contents, not where they are)."""
    h = hashlib.sha256()
    for _, sha in files_read(model):
        h.update(sha.encode())
    return h.hexdigest()


def load(
    model: str | Path | None = None,
    names: Iterable[tuple[str, str]] | Mapping[str, str] = (),
    edits: Iterable[tuple[str, Callable]] = (),
) -> tuple[mujoco.MjModel, dict[str, str]]:
    """The compiled model of `model` (default the shipped scene) with the missing scene parts added and each
    ``(name, edit)`` of `edits` applied to its spec in order; and the file's name of each of our parts."""
    path = model_path(model)
    mapping = {**{p: p for p in PARTS}, **dict(names)}
    edits = list(edits)
    try:
        m = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise ModelFileError(f"plant.model {str(path)!r}: MuJoCo cannot load it: {_first_line(exc)}") from None
    _check_required(m, mapping, path)
    missing = [p for p in ("floor", "payload", "slip_patch") if _id(m, p, mapping) < 0]
    if not missing and not edits:
        return m, mapping
    spec = mujoco.MjSpec.from_file(str(path))
    _complete(spec, missing, mapping)
    for name, edit in edits:
        try:
            edit(spec)
        except Exception as exc:
            raise MismatchFailed(name, "edit", exc) from exc
    try:
        m = spec.compile()
    except ValueError as exc:
        raise ModelFileError(f"plant.model {str(path)!r} after the mismatches' edits: {_first_line(exc)}") from None
    _check_required(m, mapping, path)
    return m, mapping


def _first_line(exc: BaseException) -> str:
    return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__


def _id(m: mujoco.MjModel, part: str, mapping: Mapping[str, str]) -> int:
    return mujoco.mj_name2id(m, _OBJ[PARTS[part]], mapping[part])


def _check_required(m: mujoco.MjModel, mapping: Mapping[str, str], path: Path) -> None:
    for part in (*REQUIRED, "left_wheel_collision", "right_wheel_collision"):
        i = _id(m, part, mapping)
        named = part if mapping[part] == part else f"{part} (named {mapping[part]!r} by plant.names)"
        if i < 0:
            raise ModelFileError(
                f"plant.model {str(path)!r} has no {PARTS[part]} {mapping[part]!r}: the plant needs {named}; name "
                "it so in the file or map it in [plant.names] (models/README.md, 'Names the code relies on')"
            )
        if PARTS[part] == "joint":
            want = mujoco.mjtJoint.mjJNT_FREE if part == "root" else mujoco.mjtJoint.mjJNT_HINGE
            if m.jnt_type[i] != want:
                kind = "a free joint" if part == "root" else "a hinge"
                raise ModelFileError(f"plant.model {str(path)!r}: joint {mapping[part]!r} ({part}) must be {kind}")
    for side in ("left", "right"):
        a = _id(m, f"{side}_motor", mapping)
        j = _id(m, f"{side}_wheel", mapping)
        if m.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT or m.actuator_trnid[a, 0] != j:
            raise ModelFileError(
                f"plant.model {str(path)!r}: actuator {mapping[f'{side}_motor']!r} must drive joint "
                f"{mapping[f'{side}_wheel']!r} ({side}_wheel)"
            )


def _complete(spec: mujoco.MjSpec, missing: list[str], mapping: Mapping[str, str]) -> None:
    """Add the shipped scene's floor, slip patch and payload where the file has none (models/scene.xml, wmr.xml)."""
    if "floor" in missing:
        spec.worldbody.add_geom(
            name=mapping["floor"],
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[0, 0, 0.05],
            friction=[1.0, 0.005, 0.0001],
            solref=[0.004, 1.0],
            rgba=[0.2, 0.3, 0.4, 1.0],
            **_FLOOR_CONTACT,
        )
    if "slip_patch" in missing:
        spec.worldbody.add_geom(
            name=mapping["slip_patch"],
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[1000, 1000, -0.0495],
            size=[0.01, 0.01, 0.05],
            friction=[0.1, 0.005, 0.0001],
            solref=[0.004, 1.0],
            rgba=[0.8, 0.3, 0.2, 0.5],
            **{**_FLOOR_CONTACT, "priority": 2},
        )
    if "payload" in missing:
        chassis = spec.body(mapping["chassis"])
        chassis.add_body(name=mapping["payload"], pos=[0.1, 0.0, 0.2], mass=0.0, inertia=[0.0, 0.0, 0.0])


def add_floor_geom(spec: mujoco.MjSpec, name: str, friction: float, **geom) -> None:
    """A geom of the floor's contact (its friction, condim 3, priority 1, the stiff solref), for terrain."""
    spec.worldbody.add_geom(
        name=name, friction=[friction, 0.005, 0.0001], solref=[0.004, 1.0], **_FLOOR_CONTACT, **geom
    )
