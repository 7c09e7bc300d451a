"""The MuJoCo plant's settings (`PlantConfig`), in a module that does not import MuJoCo.

The settings files (`wmr_sim.settings`) and anything else that only describes a plant read them from here;
`wmr_sim.plant.mujoco_plant` builds the simulated robot from them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

TIP_ANGLE = 0.5
"""A chassis tilted more than this [rad] from the floor normal has tipped over (every episode ends there)."""
PHYSICS_TIMESTEP = 0.002
"""The MJCF's `<option timestep>` [s]; `Plant` checks Δ against the loaded model's own value as well."""


@dataclass(frozen=True)
class PlantConfig:
    """Settings of the MuJoCo plant. Defaults are the nominal robot of models/README.md.

    The friction terms are what the nominal model of eq. (7) leaves out (F in eq. (1)); slope brings in
    G; payload changes the mass and inertia the controller's model assumes.
    """

    dt: float = 0.02
    """Sampling period Δ [s]; must be a whole multiple of the physics timestep (2 ms, `PHYSICS_TIMESTEP`)."""
    floor_friction: float = 1.0
    """Sliding friction coefficient of every wheel-floor contact (the floor has contact priority)."""
    wheel_damping: float = 0.02
    """Viscous damping of each rear-wheel bearing [N m s/rad]."""
    wheel_frictionloss: float = 0.05
    """Coulomb friction (MuJoCo frictionloss) of each rear-wheel bearing [N m]."""
    caster_swivel_damping: float = 0.01
    """Viscous damping of each caster's swivel hinge [N m s/rad]."""
    caster_wheel_damping: float = 0.001
    """Viscous damping of each caster wheel's axle [N m s/rad]."""
    payload_mass: float = 0.0
    """Extra mass carried on the chassis [kg] (0: none)."""
    payload_pos: tuple[float, float, float] = (0.1, 0.0, 0.2)
    """Payload centre of mass in P's frame (x forward, y left, z up) [m]."""
    slope: float = 0.0
    """Floor slope [rad]: the floor rises toward world +x (gravity tilted, the floor stays the plane z=0)."""
    torque_limit: float = 40.0
    """Saturation of each wheel motor [N m] (actuator ctrlrange)."""
    # ---- faults (all off by default) ----
    encoder_noise: float = 0.0
    """Standard deviation of Gaussian noise on each wheel-rate reading [rad/s]."""
    encoder_dropout: float = 0.0
    """Probability per reading that an encoder repeats its previous value (a missed sample)."""
    fault_seed: int = 0
    """Seed of the encoder faults' random numbers (re-seeded at every reset, so episodes repeat exactly)."""
    slip_patch: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.1)
    """A low-friction floor patch (centre x, centre y, half length x, half width y [m], friction); no patch
    while the half sizes are 0."""
    payload_change: tuple[float, float] = (-1.0, 0.0)
    """(time [s], mass [kg]): the payload mass jumps to `mass` at `time` (off while time < 0)."""
    push: tuple[float, float, float, float, float] = (-1.0, 0.0, 0.0, 0.0, 0.0)
    """(time [s], duration [s], force x, force y [N, world], yaw torque [N m]) on the chassis (off while time < 0)."""
    random_push: tuple[float, float, float, float] = (0.0, 0.1, 0.0, 0.0)
    """Random impulses (τ_d of eq. (1)): (rate [1/s], duration [s], max lateral force [N], max yaw torque [N m]).
    Pushes start at random control steps (probability rate·Δ each), sideways in the chassis frame with a force
    and a yaw torque drawn uniformly from ±max; seeded by `fault_seed`. Off while the rate is 0."""
    # ---- sensing and geometry errors ----
    encoder_resolution: int = 0
    """Encoder counts per wheel revolution (0: ideal). Rates and odometry then come from whole counts over
    each period (quantisation: odometry drifts)."""
    wheel_radius_error: float = 0.0
    """Relative error of the physical rear-wheel radius: the collision spheres have radius r (1 + error) while
    the encoders, odometry and every controller's model assume r of Table 1."""
    # ---- the robot file and the mismatches (wmr_sim.plant.model_file, wmr_sim.plant.mismatches) ----
    model: str = ""
    """The MJCF scene or robot file the plant loads ("": the shipped `models/scene.xml`). A settings file's relative
    path is read from that file's folder; a robot file without a floor gets the shipped scene's floor."""
    names: tuple[tuple[str, str], ...] = ()
    """``[plant.names]``: the file's name of each part the plant looks up by ours (``left_wheel = "wheel_L"``), for a
    file that names them otherwise (`wmr_sim.plant.model_file.PARTS`)."""
    mismatches: tuple[str, ...] = ()
    """The mismatches applied to the plant, in order (`wmr_sim.plant.mismatches`; built-ins ``delay``, ``deadband``,
    ``motor_lag``, ``torque_gain``, ``wheel_radius``, ``wheel_base``, ``encoder_delay``, ``terrain``, or yours:
    ``module:factory``, ``file.py:factory``, a registered or entry-point name); options in ``[mismatches.<name>]``."""

    def __post_init__(self) -> None:
        _check_finite_range("dt", self.dt, 1e-4, 1.0)
        substeps_for(self.dt, PHYSICS_TIMESTEP)  # checked here too, so bad settings fail before any work
        _check_finite_range("floor_friction", self.floor_friction, 0.0, 10.0)
        _check_finite_range("wheel_damping", self.wheel_damping, 0.0, 100.0)
        _check_finite_range("wheel_frictionloss", self.wheel_frictionloss, 0.0, 100.0)
        _check_finite_range("caster_swivel_damping", self.caster_swivel_damping, 0.0, 100.0)
        _check_finite_range("caster_wheel_damping", self.caster_wheel_damping, 0.0, 100.0)
        _check_finite_range("payload_mass", self.payload_mass, 0.0, 1000.0)
        _check_finite_range("slope", self.slope, -0.5, 0.5)
        _check_finite_range("torque_limit", self.torque_limit, 0.0, 1000.0)
        _check_finite_range("encoder_noise", self.encoder_noise, 0.0, 100.0)
        _check_finite_range("encoder_dropout", self.encoder_dropout, 0.0, 1.0)
        _check_finite_range("wheel_radius_error", self.wheel_radius_error, -0.2, 0.2)
        res = self.encoder_resolution
        if isinstance(res, bool) or not isinstance(res, int) or not 0 <= res <= 10_000_000:
            raise ValueError(
                f"PlantConfig.encoder_resolution must be an integer in [0, 10000000] counts/rev, got {res!r}"
            )
        if len(self.random_push) != 4:
            raise ValueError(f"PlantConfig.random_push must have 4 entries, got {self.random_push!r}")
        for i, (v, hi) in enumerate(zip(self.random_push, (1000.0, 100.0, 1e5, 1e5), strict=True)):
            _check_finite_range(f"random_push[{i}]", v, 0.0, hi)
        if isinstance(self.fault_seed, bool) or not isinstance(self.fault_seed, int) or self.fault_seed < 0:
            raise ValueError(f"PlantConfig.fault_seed must be an integer >= 0, got {self.fault_seed!r}")
        for name, n in (("slip_patch", 5), ("payload_change", 2), ("push", 5)):
            vals = getattr(self, name)
            if len(vals) != n:
                raise ValueError(f"PlantConfig.{name} must have {n} entries, got {vals!r}")
            for i, v in enumerate(vals):
                _check_finite_range(f"{name}[{i}]", v, -1e4, 1e4)
        _check_finite_range("slip_patch[4] (friction)", self.slip_patch[4], 0.0, 10.0)
        _check_finite_range("payload_change[1] (mass)", self.payload_change[1], 0.0, 1000.0)
        _check_finite_range("push[1] (duration)", self.push[1], 0.0, 1e4)
        if len(self.payload_pos) != 3:
            raise ValueError(f"PlantConfig.payload_pos must have 3 entries (x, y, z), got {self.payload_pos!r}")
        for i, value in enumerate(self.payload_pos):
            _check_finite_range(f"payload_pos[{i}]", value, -2.0, 2.0)
        if not isinstance(self.model, str):
            raise ValueError(f"PlantConfig.model must be the path of an MJCF file (a string), got {self.model!r}")
        if not all(isinstance(m, str) and m for m in self.mismatches):
            raise ValueError(f"PlantConfig.mismatches must be a list of mismatch names, got {self.mismatches!r}")
        if len(set(self.mismatches)) != len(self.mismatches):
            raise ValueError(f"PlantConfig.mismatches names one twice: {list(self.mismatches)!r}")
        check_names(self.names)

    def to_dict(self) -> dict:
        # numbers, strings and tuples of them (frozen): reading them copies them, as `asdict` would, for less
        d = {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple | list) else v) for f in fields(self)}
        if self.names:
            d["names"] = dict(self.names)
        else:  # no mapping: nothing to write (a table with no keys is no column of a sweep's results)
            del d["names"]
        return d

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))


class MismatchFailed(RuntimeError):
    """A mismatch's hook raised or returned what the plant cannot use; the message names the mismatch and the hook."""

    def __init__(self, name: str, hook: str, exc: BaseException | str) -> None:
        self.name, self.hook = name, hook
        why = exc if isinstance(exc, str) else f"raised {type(exc).__name__}: {exc}"
        super().__init__(f"mismatch {name!r}: {hook}() {why}")


PARTS = {
    "root": "joint",
    "left_wheel": "joint",
    "right_wheel": "joint",
    "left_motor": "actuator",
    "right_motor": "actuator",
    "chassis": "body",
    "left_wheel_collision": "geom",
    "right_wheel_collision": "geom",
    "floor": "geom",
    "payload": "body",
    "slip_patch": "geom",
}
"""The parts the plant looks up by name (ours → what MuJoCo object they are). The first eight must be in the file
(under their name or the one ``[plant.names]`` gives); ``floor``, ``payload`` and ``slip_patch`` are added as the
shipped scene has them when the file has none. Casters are every hinge whose name has ``caster`` in it."""


def check_names(names) -> None:
    """``[plant.names]``: pairs (our part, the file's name), each part of `PARTS` at most once."""
    seen = set()
    for pair in names:
        if len(pair) != 2 or not all(isinstance(x, str) and x for x in pair):
            raise ValueError(f"PlantConfig.names must map part names to the file's names (strings), got {pair!r}")
        if pair[0] not in PARTS:
            raise ValueError(f"plant.names: {pair[0]!r} is not a part the plant looks up; parts: {sorted(PARTS)}")
        if pair[0] in seen:
            raise ValueError(f"plant.names: {pair[0]!r} is given twice")
        seen.add(pair[0])


def _check_finite_range(name: str, value: float, lo: float, hi: float) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"PlantConfig.{name} must be a finite number, got {value!r}")
    if not lo <= value <= hi:
        raise ValueError(f"PlantConfig.{name} = {value!r} is outside the allowed range [{lo}, {hi}]")


def substeps_for(dt: float, timestep: float) -> int:
    """Number of physics steps in one sampling period; raises if Δ is not a whole multiple of the timestep."""
    k = round(dt / timestep)
    if k < 1 or abs(k * timestep - dt) > 1e-9 * max(1.0, dt):
        raise ValueError(
            f"sampling period dt = {dt!r} s is not a whole multiple of the physics timestep {timestep!r} s "
            f"(allowed: k x {timestep} s for an integer k >= 1)"
        )
    return k
