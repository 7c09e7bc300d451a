"""Mismatches: what makes the "real" robot differ from the one its controllers assume, as objects of one protocol.

A mismatch is any object with some of these four hooks (all optional; the plant calls what it finds):

- ``edit(spec)``: change the robot before it is compiled (`mujoco.MjSpec`: a wheel's radius, a body's mass,
  terrain geoms). Called once, when the plant is built, after the robot file is read and completed.
- ``reset(rng)``: start an episode (`numpy.random.Generator`, seeded from the plant's reset seed, one stream per
  mismatch: adding one never shifts another's numbers).
- ``actuate(torques) -> torques``: each control step, between the controller and the motors: the wheel torques
  (τ_l, τ_r) [N m], an array of shape (2,), in, the torques the motors get out (the plant then saturates them at
  ``[plant] torque_limit``, as a real motor does).
- ``sense(wheel_rates) -> wheel_rates``: each control step, between the wheels and the encoders: the wheel rates
  (φ̇_l, φ̇_r) [rad/s] as simulated, shape (2,), in, what the encoders report out (the velocity feedback
  (v, ω) = r(φ̇_r ± φ̇_l)/(2, 2b) is computed from them; odometry integrates the wheels' angles).

Left is the wheel at +y of the chassis (x forward, z up). A hook that raises, or returns anything but two finite
numbers, fails the episode with a `wmr_sim.plant.model_file.MismatchFailed` naming the mismatch and the hook.

A factory ``f(ctx)`` makes one (ctx.name, ctx.options — its ``[mismatches.<name>]`` table —, ctx.settings, ctx.dt,
ctx.seed: `wmr_sim.registry.MismatchContext`); it is named as a controller is (a built-in below, ``module:factory``,
``file.py:factory``, the entry-point group ``wmr_sim.mismatches``, `wmr_sim.register_mismatch`) in
``[plant] mismatches``. The built-ins are the factories of this module, listed in `wmr_sim.catalogue.MISMATCHES`.
Each checks its options (unknown or out of range: ValueError naming ``mismatches.<name>.<option>`` and the range).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from wmr_sim.plant.model_file import add_floor_geom

_NUMBER = (int, float)


def options(ctx: Any, allowed: Mapping[str, tuple[Any, float, float]]) -> dict[str, Any]:
    """`ctx.options` checked against `allowed` (option → (default, low, high)); a default of a list takes a number
    (both wheels) or a list of two; an int default takes only integers."""
    where = f"mismatches.{ctx.name}"
    given = dict(ctx.options or {})
    unknown = sorted(set(given) - set(allowed))
    if unknown:
        raise ValueError(f"{where}: unknown option(s) {unknown}; allowed: {sorted(allowed)}")
    out = {}
    for key, (default, lo, hi) in allowed.items():
        v = given.get(key, default)
        name = f"{where}.{key}"
        if isinstance(default, str):
            if not isinstance(v, str):
                raise ValueError(f"{name} must be a string, got {v!r}")
            out[key] = v
            continue
        if isinstance(default, list | tuple):
            vals = [v, v] if isinstance(v, _NUMBER) and not isinstance(v, bool) else v
            if not isinstance(vals, list | tuple) or len(vals) != len(default):
                raise ValueError(f"{name} must be a number or a list of {len(default)}, got {v!r}")
            out[key] = tuple(_number(f"{name}[{i}]", x, lo, hi, False) for i, x in enumerate(vals))
            continue
        out[key] = _number(name, v, lo, hi, isinstance(default, int) and not isinstance(default, bool))
    return out


def _number(name: str, v: Any, lo: float, hi: float, integer: bool) -> Any:
    if (
        isinstance(v, bool)
        or not isinstance(v, _NUMBER)
        or not math.isfinite(v)
        or (integer and not isinstance(v, int))
    ):
        raise ValueError(f"{name} must be {'an integer' if integer else 'a finite number'}, got {v!r}")
    if not lo <= v <= hi:
        raise ValueError(f"{name} = {v!r} is outside the allowed range [{lo:g}, {hi:g}]")
    return v if integer else float(v)


# ------------------------------------------------------------------------------------------ between controller, motors
class Delay:
    """The motors apply the torques commanded `steps` control steps ago (zero torque at first): a late actuator
    command (bus latency, a controller that computes on the last sample)."""

    def __init__(self, steps: int) -> None:
        self.steps = steps
        self.reset()

    def reset(self, rng=None) -> None:
        self._queue = deque([np.zeros(2)] * self.steps)

    def actuate(self, torques: np.ndarray) -> np.ndarray:
        if not self.steps:
            return torques
        self._queue.append(np.array(torques, dtype=float))
        return self._queue.popleft()


def delay(ctx) -> Delay:
    """Actuation delay: ``steps`` (integer, 0-10) control steps between command and torque."""
    return Delay(options(ctx, {"steps": (1, 0, 10)})["steps"])


class Deadband:
    """Static friction in the drive train: a torque within ±`width` moves nothing; beyond it, the motor's torque
    less `width` reaches the wheel (τ → sign(τ) max(|τ| − w, 0), per wheel)."""

    def __init__(self, width: tuple[float, float]) -> None:
        self.width = np.asarray(width)

    def actuate(self, torques: np.ndarray) -> np.ndarray:
        return np.sign(torques) * np.maximum(np.abs(torques) - self.width, 0.0)


def deadband(ctx) -> Deadband:
    """Torque deadband: ``torque`` [N m] (0-20; one number, or [left, right])."""
    return Deadband(options(ctx, {"torque": ([1.0, 1.0], 0.0, 20.0)})["torque"])


class MotorLag:
    """First-order motor (current loop and inductance): τ_k = a τ_{k−1} + (1 − a) u_k with a = exp(−Δ/T), the
    exact step response of T dτ/dt = u − τ sampled at Δ with u held over the period."""

    def __init__(self, tau: float, dt: float) -> None:
        self.a = math.exp(-dt / tau) if tau > 0 else 0.0
        self.reset()

    def reset(self, rng=None) -> None:
        self._y = np.zeros(2)

    def actuate(self, torques: np.ndarray) -> np.ndarray:
        self._y = self.a * self._y + (1.0 - self.a) * np.asarray(torques, dtype=float)
        return self._y


def motor_lag(ctx) -> MotorLag:
    """Motor lag: time constant ``tau`` [s] (0-1; 0: none) of a first-order response to the torque command."""
    return MotorLag(options(ctx, {"tau": (0.05, 0.0, 1.0)})["tau"], float(ctx.dt))


class TorqueGain:
    """Each motor's torque constant off by a factor (τ → g τ, per wheel): unequal motors or amplifiers."""

    def __init__(self, gain: tuple[float, float]) -> None:
        self.gain = np.asarray(gain)

    def actuate(self, torques: np.ndarray) -> np.ndarray:
        return self.gain * torques


def torque_gain(ctx) -> TorqueGain:
    """Torque gain per wheel: ``left``, ``right`` (0-2, default 1)."""
    o = options(ctx, {"left": (1.0, 0.0, 2.0), "right": (1.0, 0.0, 2.0)})
    return TorqueGain((o["left"], o["right"]))


# --------------------------------------------------------------------------------------------- between wheels, encoders
class EncoderDelay:
    """The encoders report the wheel rates of `steps` control steps ago (zero at first): a filtered or late reading."""

    def __init__(self, steps: int) -> None:
        self.steps = steps
        self.reset()

    def reset(self, rng=None) -> None:
        self._queue = deque([np.zeros(2)] * self.steps)

    def sense(self, rates: np.ndarray) -> np.ndarray:
        if not self.steps:
            return rates
        self._queue.append(np.array(rates, dtype=float))
        return self._queue.popleft()


def encoder_delay(ctx) -> EncoderDelay:
    """Encoder delay: ``steps`` (integer, 0-10) control steps between the wheels' rate and its reading."""
    return EncoderDelay(options(ctx, {"steps": (1, 0, 10)})["steps"])


# ---------------------------------------------------------------------------------------------------- the robot itself
class WheelRadius:
    """The rear wheels' true radii r (1 + e_l), r (1 + e_r), while the encoders and every controller's model keep r:
    worn or unequal tyres (unequal ones make the robot curve when it is told to go straight)."""

    def __init__(self, errors: tuple[float, float], names: Mapping[str, str]) -> None:
        self.errors, self.names = errors, names

    def edit(self, spec) -> None:
        for side, e in zip(("left", "right"), self.errors, strict=True):
            geom = spec.geom(self.names.get(f"{side}_wheel_collision", f"{side}_wheel_collision"))
            geom.size[0] = geom.size[0] * (1.0 + e)
            for g in geom.parent.geoms:  # the wheel's look follows (a cylinder's radius is its size[0] too)
                if g is not geom and g.type == mujoco.mjtGeom.mjGEOM_CYLINDER:
                    g.size[0] = g.size[0] * (1.0 + e)


def _names(ctx) -> dict[str, str]:
    return dict(getattr(getattr(ctx.settings, "plant", None), "names", ()) or ())


def wheel_radius(ctx) -> WheelRadius:
    """Rear-wheel radius errors: ``left``, ``right`` relative (−0.2-0.2; 0.01 = 1 % larger than the model's r)."""
    o = options(ctx, {"left": (0.0, -0.2, 0.2), "right": (0.0, -0.2, 0.2)})
    return WheelRadius((o["left"], o["right"]), _names(ctx))


class WheelBase:
    """The rear wheels (1 + e) b from P instead of the model's b: a track width measured wrong."""

    def __init__(self, error: float, names: Mapping[str, str]) -> None:
        self.error, self.names = error, names

    def edit(self, spec) -> None:
        for side in ("left", "right"):
            body = spec.joint(self.names.get(f"{side}_wheel", f"{side}_wheel")).parent
            body.pos[1] = body.pos[1] * (1.0 + self.error)


def wheel_base(ctx) -> WheelBase:
    """Track width error: ``error`` relative (−0.3-0.3) of each rear wheel's distance b from P."""
    return WheelBase(options(ctx, {"error": (0.05, -0.3, 0.3)})["error"], _names(ctx))


# ------------------------------------------------------------------------------------------------------------- terrain
TERRAIN_KINDS = ("bumps", "ramp", "heightfield")


class Terrain:
    """Ground that is not the flat floor: seeded ``bumps`` (spherical caps of `height` over an area), a ``ramp``
    (up at `angle`, a plateau of `length`, down again), or a ``heightfield`` (a PNG or NPY image of heights). Every
    piece contacts the wheels as the floor does (its friction ``[plant] floor_friction``, condim 3, priority 1)."""

    def __init__(self, o: dict[str, Any], friction: float) -> None:
        self.o, self.friction = o, friction

    def edit(self, spec) -> None:
        getattr(self, "_" + self.o["kind"])(spec)

    def _geom(self, spec, name: str, **geom) -> None:
        add_floor_geom(spec, name, self.friction, rgba=[0.45, 0.4, 0.3, 1.0], **geom)

    def _bumps(self, spec) -> None:
        o = self.o
        x0, x1, y0, y1 = o["area"]
        rng = np.random.default_rng(o["seed"])
        R, h = o["radius"], o["height"]
        for i in range(o["count"]):  # a sphere sunk so its cap stands h above the floor
            x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
            self._geom(spec, f"terrain_bump_{i}", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[R, 0, 0], pos=[x, y, h - R])

    def _ramp(self, spec) -> None:
        o = self.o
        a, x0, L, W, t = o["angle"], o["start"], o["length"], o["width"], 0.1
        rise = L * math.sin(a)
        run = L * math.cos(a)
        for name, sign, x_low in (("up", 1.0, x0), ("down", -1.0, x0 + 2 * run + L)):
            # a box rotated about y, its top face through (x_low, 0, 0) and rising by `rise` over `run`
            beta = -sign * a
            n = np.array([math.sin(beta), 0.0, math.cos(beta)])  # the top face's normal
            top = np.array([x_low + sign * 0.5 * run, 0.0, 0.5 * rise])
            c = top - 0.5 * t * n
            q = [math.cos(0.5 * beta), 0.0, math.sin(0.5 * beta), 0.0]
            self._geom(
                spec,
                f"terrain_ramp_{name}",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[0.5 * L, 0.5 * W, 0.5 * t],
                pos=c.tolist(),
                quat=q,
            )
        self._geom(
            spec,
            "terrain_ramp_top",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.5 * L, 0.5 * W, 0.5 * rise],
            pos=[x0 + run + 0.5 * L, 0.0, 0.5 * rise],
        )

    def _heightfield(self, spec) -> None:
        o = self.o
        path = Path(o["file"])
        rx, ry = o["size"]
        hf = spec.add_hfield(name="terrain", size=[rx, ry, o["height"], 0.05])
        if path.suffix.lower() == ".npy":
            z = np.asarray(np.load(path, allow_pickle=False), dtype=float)
            if z.ndim != 2 or min(z.shape) < 2 or not np.isfinite(z).all():
                raise ValueError(f"mismatches.terrain.file {str(path)!r}: a 2-D array of finite heights, got {z.shape}")
            span = float(z.max() - z.min())
            z = (z - z.min()) / span if span > 0 else np.zeros_like(z)
            hf.nrow, hf.ncol = z.shape
            hf.userdata = z.ravel().tolist()
        else:
            hf.file = str(path.resolve())
        cx, cy = o["center"]
        self._geom(
            spec, "terrain_heightfield", type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="terrain", pos=[cx, cy, 0.0]
        )


def terrain(ctx) -> Terrain:
    """Terrain: ``kind`` "bumps" (``height`` [m] 0-0.05, ``radius`` [m], ``count``, ``area`` [x0, x1, y0, y1] [m],
    ``seed``), "ramp" (``angle`` [rad] 0-0.3, ``start`` x [m], ``length`` [m] of each face and the plateau,
    ``width`` [m]) or "heightfield" (``file`` a PNG or NPY, ``size`` [half x, half y] [m], ``height`` [m] of the
    highest point, ``center`` [x, y] [m])."""
    kind = (ctx.options or {}).get("kind", "bumps")
    if kind not in TERRAIN_KINDS:
        raise ValueError(f"mismatches.{ctx.name}.kind must be one of {list(TERRAIN_KINDS)}, got {kind!r}")
    common = {"kind": ("bumps", 0, 0)}
    allowed = {
        "bumps": {
            "height": (0.01, 0.0, 0.05),
            "radius": (0.1, 0.01, 1.0),
            "count": (150, 0, 5000),
            "area": ([-1.0, 11.0, -5.0, 5.0], -1e3, 1e3),
            "seed": (0, 0, 2**31 - 1),
        },
        "ramp": {
            "angle": (0.1, 0.0, 0.3),
            "start": (1.0, -1e3, 1e3),
            "length": (1.0, 0.05, 100.0),
            "width": (4.0, 0.1, 100.0),
        },
        "heightfield": {
            "file": ("", 0, 0),
            "size": ([5.0, 5.0], 0.1, 1e3),
            "height": (0.05, 0.0, 1.0),
            "center": ([5.0, 0.0], -1e3, 1e3),
        },
    }[kind]
    o = options(ctx, {**common, **allowed})
    if kind == "bumps" and not (o["area"][0] < o["area"][1] and o["area"][2] < o["area"][3]):
        raise ValueError(f"mismatches.{ctx.name}.area must be [x0, x1, y0, y1] with x0 < x1, y0 < y1, got {o['area']}")
    if kind == "heightfield":
        if not o["file"]:
            raise ValueError(
                f"mismatches.{ctx.name}.file: a heightfield needs an image (PNG) or array (NPY) of heights"
            )
        path = Path(o["file"]).expanduser().resolve()  # relative: from the folder the command runs in
        if not path.is_file() or path.suffix.lower() not in (".png", ".npy"):
            raise ValueError(f"mismatches.{ctx.name}.file: no PNG or NPY file {str(path)!r}")
        o["file"] = str(path)
    plant = getattr(ctx.settings, "plant", None)
    return Terrain(o, float(getattr(plant, "floor_friction", 1.0)))
