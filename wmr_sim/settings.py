"""Typed settings of the `wmr` commands, read from TOML and overridden by the CLI.

A settings file has one table per part: ``[plant]`` (`PlantConfig`), ``[vnc]`` (`VNCConfig`),
``[train]`` (`TrainSettings`), ``[inverse]``, ``[planner]``, ``[drive]``, ``[compare]`` and ``[model]``. Unknown tables
or keys are an error that names them.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args, get_origin, get_type_hints

from wmr_sim.controllers.adp import TUNED, VARIANTS
from wmr_sim.controllers.inverse_model import InverseModelConfig
from wmr_sim.controllers.planner import PlannerConfig
from wmr_sim.controllers.vnc import VNCConfig
from wmr_sim.params import TABLE1, RobotParams
from wmr_sim.plant.config import PlantConfig
from wmr_sim.tasks.metrics import ConstraintSettings
from wmr_sim.tasks.paths import MAX_COORD


class ConfigError(ValueError):
    """A setting is unknown, of the wrong type or out of range; the message names it."""


@dataclass(frozen=True)
class TrainSettings:
    """Settings of the supervised drive (paper section 4, eq. (27))."""

    cycles: int = 500
    """Training cycles ("trials"); the paper: 500."""
    seed: int = 0
    """Seed of the networks' initial weights; one seed reproduces a run bit for bit."""
    plant: Literal["mujoco", "nominal"] = "mujoco"
    """The plant trained against: MuJoCo (the "real" robot) or the nominal model itself (fast)."""
    feedback: Literal["encoder", "truth"] = "encoder"
    """What the VNC measures: (v, ω) from the wheel encoders (the paper's robot) or MuJoCo ground truth."""
    checkpoint_every: int = 50
    """Write the checkpoint every this many cycles (and at the end)."""
    retries: int = 0
    """After a divergence, retry from the last good checkpoint with α and β halved, at most this many times."""
    inverse_cycles: int = 3
    """The inverse velocity model learns (LM) from the drives of this many cycles before the last; the last
    cycle is held out to measure its fit."""

    def __post_init__(self) -> None:
        _int_range("train.cycles", self.cycles, 1, 1_000_000)
        _int_range("train.seed", self.seed, 0, 2**63 - 1)
        _int_range("train.checkpoint_every", self.checkpoint_every, 1, 1_000_000)
        _int_range("train.inverse_cycles", self.inverse_cycles, 1, 1000)
        _int_range("train.retries", self.retries, 0, 20)
        if self.plant not in ("mujoco", "nominal"):
            raise ConfigError(f"train.plant must be 'mujoco' or 'nominal', got {self.plant!r}")
        if self.feedback not in ("encoder", "truth"):
            raise ConfigError(f"train.feedback must be 'encoder' or 'truth', got {self.feedback!r}")


def repeated(values, where: str) -> None:
    """Refuse a user's list that names an item twice (a design, a variant, a seed, a controller): every list is
    refused alike rather than silently de-duplicated."""
    seen, twice = set(), []
    for v in values:
        if v in seen and v not in twice:
            twice.append(v)
        seen.add(v)
    if twice:
        raise ConfigError(f"{where} repeats {', '.join(map(repr, twice))}: give each once")


def read_text(path: str | Path, what: str) -> str:
    """A text file a user gives (settings, sweep, path): UTF-8, with or without a byte-order mark; anything else is
    refused with the offset of the first bad byte."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{what} not found: {str(p)!r}") from None
    except IsADirectoryError:
        raise ConfigError(f"{what} {str(p)!r} is a directory, not a file") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{what} {str(p)!r} is not UTF-8 text (byte {exc.start}: {data[exc.start : exc.start + 1]!r}); save it "
            "as UTF-8"
        ) from None


def _int_range(name: str, value, lo: int, hi: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ConfigError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")


def check_start_offset(value, name: str) -> tuple[float, float, float]:
    """A start offset (dx, dy [m], dθ [rad]) as three floats, or a ConfigError naming `name` (``drive.start_offset``,
    ``--start-offset``) and the allowed range: dx, dy within ± `wmr_sim.tasks.paths.MAX_COORD` (10 km, the extent a
    path's waypoints may have: beyond it MuJoCo's positions lose their precision, and at 1e308 it is unstable),
    dθ within [−π, π]."""
    form = f"three numbers dx,dy,dtheta (finite; dx, dy within ±{MAX_COORD:g} m, dtheta within [-pi, pi] rad)"
    try:
        vals = tuple(value)
    except TypeError:
        vals = ()
    if len(vals) != 3 or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in vals):
        raise ConfigError(f"{name} must be {form}, got {value!r}")
    bounds = (("dx", MAX_COORD, "m"), ("dy", MAX_COORD, "m"), ("dtheta", math.pi, "rad"))
    for x, (what, hi, unit) in zip(vals, bounds, strict=True):
        if not math.isfinite(x):
            raise ConfigError(f"{name}: {what} = {x} is not finite; it must be {form}")
        if abs(x) > hi:
            wrapped = f" ({x:g} rad is {math.remainder(x, 2 * math.pi):.6g} rad)" if what == "dtheta" else ""
            raise ConfigError(
                f"{name}: {what} = {x:g} {unit} is outside the allowed range [{-hi:g}, {hi:g}] {unit}{wrapped}"
            )
    return tuple(float(x) for x in vals)


@dataclass(frozen=True)
class DriveSettings:
    """Settings of an autonomous drive (paper sections 4.2, 4.3)."""

    path: str = "right_turn"
    """A built-in path (cosine/eq29, decaying_sine/eq30, right_turn) or a CSV file of x,y waypoints."""
    posture: str = "pnc"
    """The posture controller (`wmr_sim.registry`): the PNC (learned), a baseline (fuzzy, pure_pursuit, kanayama,
    posture_mpc), or yours (a registered name or an entry point ``package.module:factory``); the name is resolved
    where the settings meet the registry (`wmr_sim.registry.check_settings`), not here."""
    time_limit_factor: float = 2.0
    """The drive gives up after this × (path length / v_ref) seconds."""
    start_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Start pose offset (dx, dy [m], dθ [rad]) from the path's first point and direction."""

    def __post_init__(self) -> None:
        if not isinstance(self.path, str) or not self.path:
            raise ConfigError(f"drive.path must be a path name or a CSV file, got {self.path!r}")
        v = self.time_limit_factor
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not 1.0 <= v <= 100.0:
            raise ConfigError(f"drive.time_limit_factor must be a number in [1, 100], got {v!r}")
        check_start_offset(self.start_offset, "drive.start_offset")


MODEL_RANGES = {
    "d": (-2.0, 2.0, "m"),
    "r": (0.01, 2.0, "m"),
    "b": (0.01, 5.0, "m"),
    "mc": (0.1, 1e4, "kg"),
    "mw": (0.01, 1e3, "kg"),
    "Ic": (1e-4, 1e4, "kg m^2"),
    "Iw": (1e-7, 1e3, "kg m^2"),
    "Im": (1e-7, 1e3, "kg m^2"),
}
"""Each ``[model]`` parameter's allowed range (lo, hi, unit): a robot from a toy to a cart, every value physical."""


@dataclass(frozen=True)
class ModelSettings:
    """The nominal model the controllers assume (eq. (7)): Table 1, another robot's numbers, or the robot file's own
    (``from = "plant"``), and scale factors on top to study a model that is wrong. Every Table 1 parameter eq. (7)
    uses; not the length l, which no controller reads (a sweep axis on it would change nothing).

    Used by the VNC's plant model (eqs. (9)-(11)) and the classic loops (B⁻¹, M11, M22, inverse dynamics);
    the MuJoCo plant keeps its own values (`wmr model-card` sets the two side by side). The defaults reproduce the
    paper: `params` is then `wmr_sim.params.TABLE1` itself. The TOML key of `source` is ``from`` (a Python keyword):
    `build` reads ``from`` into `source` and `Settings.to_dict` writes it back as ``from``.
    """

    source: Literal["table1", "plant"] = "table1"
    """Where the parameters come from (TOML ``from``): "table1", the fields below (Table 1 by default); "plant", the
    robot file ``[plant] model`` as MuJoCo computes it (`wmr_sim.plant.card.nominal_params_from_model`; the fields
    below must then stay at their defaults)."""
    d: float = TABLE1.d
    """P to the body's CoM along X_c [m] (Table 1: 0.1)."""
    r: float = TABLE1.r
    """Rear-wheel radius [m] (Table 1: 0.125)."""
    b: float = TABLE1.b
    """Half the rear axle [m] (Table 1: 0.265)."""
    mc: float = TABLE1.mc
    """Mass of the body without the rear wheels [kg] (Table 1: 110)."""
    mw: float = TABLE1.mw
    """Mass of one rear wheel and rotor [kg] (Table 1: 5)."""
    Ic: float = TABLE1.Ic
    """Yaw inertia of the body about its CoM [kg m^2] (Table 1: 1.057)."""
    Iw: float = TABLE1.Iw
    """A rear wheel's inertia about its axle [kg m^2] (Table 1: 0.004)."""
    Im: float = TABLE1.Im
    """A rear wheel's inertia about a diameter [kg m^2] (Table 1: 0.002)."""
    mass_scale: float = 1.0
    """The model's masses (m_c, m_w) × this."""
    inertia_scale: float = 1.0
    """The model's inertias (I_c, I_w, I_m) × this."""

    def __post_init__(self) -> None:
        if self.source not in ("table1", "plant"):
            raise ConfigError(f"model.from must be 'table1' or 'plant', got {self.source!r}")
        for name in ("mass_scale", "inertia_scale"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not 0.1 <= v <= 10:
                raise ConfigError(f"model.{name} must be a number in [0.1, 10], got {v!r}")
        for name, (lo, hi, unit) in MODEL_RANGES.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not lo <= v <= hi:
                raise ConfigError(f"model.{name} must be a number in [{lo:g}, {hi:g}] {unit}, got {v!r}")
            if self.source == "plant" and v != getattr(TABLE1, name):
                raise ConfigError(
                    f"model.{name} = {v!r} is given, but model.from = 'plant' derives it from the robot file "
                    "([plant] model); leave it out, or give from = 'table1' with every parameter"
                )

    def params(self, plant: PlantConfig | None = None) -> RobotParams:
        """The parameters (`wmr_sim.params.RobotParams`): the fields, or with ``from = "plant"`` those of `plant`'s
        robot file (default the shipped one; MuJoCo imported only then), with the scales applied. The defaults give
        `TABLE1` itself, so the paper's numbers stay bit for bit."""
        ms, js = self.mass_scale, self.inertia_scale
        if self.source == "plant":
            from wmr_sim.plant.card import nominal_params_from_model  # MuJoCo: only for a model from the file

            plant = plant if plant is not None else PlantConfig()
            base = nominal_params_from_model(plant.model, plant.names)
        else:
            given = {name: getattr(self, name) for name in MODEL_RANGES}
            if ms == 1.0 and js == 1.0 and all(v == getattr(TABLE1, k) for k, v in given.items()):
                return TABLE1
            base = RobotParams(**{k: float(v) for k, v in given.items()})
        if ms == 1.0 and js == 1.0:
            return base
        return dataclasses.replace(
            base, mc=base.mc * ms, mw=base.mw * ms, Ic=base.Ic * js, Iw=base.Iw * js, Im=base.Im * js
        )


TOML_KEYS = {("model", "source"): "from"}
"""A field whose TOML key differs from its name (``from`` is a Python keyword): (section, field) → key."""
FIELD_OF = {(sec, key): name for (sec, name), key in TOML_KEYS.items()}


SAC_SETUPS = ("tuned", "defaults")
"""The setups of each RL baseline (SAC's and PPO's alike)."""


@dataclass(frozen=True)
class CompareSettings:
    """Settings of `wmr compare`: the model-free baseline's budget and the tracking levels."""

    sac_steps: int = 30000
    """Environment steps SAC trains for, per seed (0: leave SAC out)."""
    sac_seeds: int = 3
    """SAC seeds (train.seed, train.seed + 1, ...); the table reports their mean, the report each."""
    sac_setup: Literal["tuned", "defaults"] = "tuned"
    """`wmr_sim.envs.rl_baseline.TUNED` (the documented tuning) or stable-baselines3's defaults."""
    sac_eval_every: int = 2500
    """Steps between SAC's eq. (27) evaluations (steps and wall time to reach each tracking level)."""
    workers: int = 0
    """Processes training SAC (PPO) seeds side by side (0: one per core, at most sac_seeds / ppo_seeds)."""
    levels: tuple[float, ...] = (0.05, 0.03, 0.02, 0.01)
    """Eq. (27) RMS v levels [m/s] for the steps-and-wall-time-to-reach table."""
    sac_path_steps: int = 30000
    """Environment steps SAC trains for on `WMR-Path-v0` (random paths; `rl_baseline.PATH_SETUPS["sac"]`), one
    seed, as a posture controller beside the PNC in the path tables (0: leave it out)."""
    ppo_path_steps: int = 200000
    """The same for PPO (`rl_baseline.PATH_SETUPS["ppo"]`; rows ``ppo+…`` of the path tables; 0: leave it out)."""
    ppo_steps: int = 150000
    """Environment steps PPO trains for, per seed (0: leave PPO out)."""
    ppo_seeds: int = 3
    """PPO seeds (train.seed, train.seed + 1, ...); the table reports their mean, the report each."""
    ppo_setup: Literal["tuned", "defaults"] = "tuned"
    """`wmr_sim.envs.rl_baseline.PPO_TUNED` (the same documented ladder as SAC's) or stable-baselines3's defaults."""
    ppo_eval_every: int = 10000
    """Steps between PPO's eq. (27) evaluations."""
    dhp_variants: tuple[str, ...] = ("plus",)
    """The VNC's options trained and compared beside DHP, rows ``dhp_<name>`` (`controllers.adp.VARIANTS`:
    "preview", "memory", "effort", "plus" — configs/dhp-plus.toml —, "fast"); () leaves them out."""

    def __post_init__(self) -> None:
        _int_range("compare.sac_steps", self.sac_steps, 0, 100_000_000)
        _int_range("compare.sac_path_steps", self.sac_path_steps, 0, 100_000_000)
        _int_range("compare.ppo_path_steps", self.ppo_path_steps, 0, 100_000_000)
        _int_range("compare.sac_seeds", self.sac_seeds, 1, 100)
        _int_range("compare.sac_eval_every", self.sac_eval_every, 1, 100_000_000)
        _int_range("compare.ppo_steps", self.ppo_steps, 0, 100_000_000)
        _int_range("compare.ppo_seeds", self.ppo_seeds, 1, 100)
        _int_range("compare.ppo_eval_every", self.ppo_eval_every, 1, 100_000_000)
        _int_range("compare.workers", self.workers, 0, 1024)
        for name in ("sac_setup", "ppo_setup"):
            if getattr(self, name) not in SAC_SETUPS:
                raise ConfigError(f"compare.{name} must be one of {list(SAC_SETUPS)}, got {getattr(self, name)!r}")
        for name in self.dhp_variants:
            if name not in VARIANTS:
                raise ConfigError(f"compare.dhp_variants: unknown variant {name!r}; choose from {list(VARIANTS)}")
        repeated(self.dhp_variants, "compare.dhp_variants")
        if not self.levels or not all(isinstance(x, int | float) and math.isfinite(x) and x > 0 for x in self.levels):
            raise ConfigError(f"compare.levels must be positive numbers [m/s], got {self.levels!r}")


@dataclass(frozen=True)
class LimitsSettings:
    """Limits that keep a command from hanging on one controller."""

    episode_s: float = 600.0
    """Wall-clock seconds one test episode (a velocity test, a drive: a row of velocity-test, drive, compare or a
    sweep) may take before its row fails "timed out" and the rest run; 0: no limit. An episode of the paper's
    patterns takes a few seconds, so the default leaves a slow controller on a slow machine a wide margin."""

    def __post_init__(self) -> None:
        v = self.episode_s
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not 0 <= v <= 1e6:
            raise ConfigError(f"limits.episode_s must be a number of seconds in [0, 1e6] (0: no limit), got {v!r}")


@dataclass(frozen=True)
class Settings:
    """Everything a run needs; `config.toml` of a run directory holds exactly this."""

    train: TrainSettings = TrainSettings()
    plant: PlantConfig = PlantConfig()
    vnc: VNCConfig = VNCConfig()
    inverse: InverseModelConfig = InverseModelConfig()
    planner: PlannerConfig = PlannerConfig()
    drive: DriveSettings = DriveSettings()
    compare: CompareSettings = CompareSettings()
    model: ModelSettings = ModelSettings()
    constraints: ConstraintSettings = ConstraintSettings()
    limits: LimitsSettings = LimitsSettings()
    controllers: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Each controller's options, ``[controllers.<name>]`` tables (name → options), passed to its factory
    (`wmr_sim.registry.ControllerContext.options`); written to config.toml only when there are some."""
    mismatches: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Each mismatch's options, ``[mismatches.<name>]`` tables (name → options), passed to its factory
    (`wmr_sim.registry.MismatchContext.options`); the mismatches applied are ``[plant] mismatches``."""

    def model_params(self) -> RobotParams:
        """The controllers' nominal model parameters (eq. (7)): ``[model]`` (`ModelSettings.params`), from the robot
        file ``[plant] model`` where ``[model] from = "plant"``."""
        return self.model.params(self.plant)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        d = {name: _as_toml_table(getattr(self, name)) for name in SECTIONS}
        if self.controllers:
            d[CONTROLLERS] = {k: dict(v) for k, v in self.controllers.items()}
        if self.mismatches:
            d[MISMATCHES] = {k: dict(v) for k, v in self.mismatches.items()}
        return d


def _as_toml_table(obj) -> dict[str, Any]:
    """A section as its TOML table. Its fields hold numbers, strings and tuples of them (frozen, and `build` makes a
    list a tuple), so reading them copies them: `dataclasses.asdict`'s deep copy, without its cost (a sweep's plan
    writes thousands of these)."""
    if isinstance(obj, PlantConfig):
        return obj.to_dict()
    return {
        key: (list(v) if isinstance(v := getattr(obj, name), tuple | list) else v) for name, key in _keys(type(obj))
    }


@functools.cache
def _keys(cls: type) -> tuple[tuple[str, str], ...]:
    """(field, TOML key) of each field of the section dataclass `cls`."""
    section = next((k for k, c in SECTIONS.items() if c is cls), "")
    return tuple((f.name, TOML_KEYS.get((section, f.name), f.name)) for f in dataclasses.fields(cls))


CONTROLLERS = "controllers"
"""The table of controller options, ``[controllers.<name>]`` (beside the `SECTIONS`)."""
MISMATCHES = "mismatches"
"""The table of mismatch options, ``[mismatches.<name>]`` (beside the `SECTIONS`)."""
OPTION_TABLES = (CONTROLLERS, MISMATCHES)
SECTIONS = {
    "train": TrainSettings,
    "plant": PlantConfig,
    "vnc": VNCConfig,
    "inverse": InverseModelConfig,
    "planner": PlannerConfig,
    "drive": DriveSettings,
    "compare": CompareSettings,
    "model": ModelSettings,
    "constraints": ConstraintSettings,
    "limits": LimitsSettings,
}


def _options_table(given, base: dict, table: str = CONTROLLERS) -> dict:
    """``[controllers.<name>]`` (``[mismatches.<name>]``) tables over `base`'s: a table of tables, each of TOML
    values."""
    what = table[:-2] if table == MISMATCHES else table[:-1]
    if not isinstance(given, dict) or not all(isinstance(v, dict) for v in given.values()):
        raise ConfigError(f"[{table}] must hold one table per {what}, [{table}.<name>] with its options, got {given!r}")
    out = {k: dict(v) for k, v in base.items()}
    for name, opts in given.items():
        if not name:
            raise ConfigError(f"[{table}.<name>]: the name is empty")
        out.setdefault(name, {}).update(opts)
    return out


@functools.cache
def _hints(cls) -> dict:
    return get_type_hints(cls)  # ~1 ms a call: a sweep builds settings for every cell


def _coerce(section: str, cls, key: str, value):
    """Check a TOML value against the field's annotation (ints stay ints; a float field accepts an int)."""
    hint = _hints(cls)[key]
    where = f"{section}.{TOML_KEYS.get((section, key), key)}"
    if get_origin(hint) is Literal:
        allowed = get_args(hint)
        if value not in allowed:
            raise ConfigError(f"{where} must be one of {list(allowed)}, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where} must be an integer, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where} must be a string, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise ConfigError(f"{where} must be a finite number, got {value!r}")
        return float(value)
    if key == "names" and cls is PlantConfig:  # [plant.names]: a table of the file's names
        if not isinstance(value, dict) or not all(isinstance(v, str) for v in value.values()):
            raise ConfigError(f'{where} must be a table of part = "the file\'s name", got {value!r}')
        return tuple(sorted(value.items()))
    if get_origin(hint) is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where} must be a list, got {value!r}")
        if get_args(hint)[:1] == (str,):
            if not all(isinstance(v, str) for v in value):
                raise ConfigError(f"{where} must be a list of strings, got {value!r}")
            return tuple(value)
        return tuple(_coerce_number(where, v) for v in value)
    return value


def _coerce_number(where: str, v):
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ConfigError(f"{where} entries must be finite numbers, got {v!r}")
    return float(v)


def build(overrides: dict[str, dict[str, Any]] | None = None, base: Settings | None = None) -> Settings:
    """Settings from `base` (default: the paper's defaults) with per-section overrides applied."""
    base = base if base is not None else Settings()
    overrides = overrides or {}
    parts = {}
    for section, cls in SECTIONS.items():
        given = dict(overrides.get(section, {}))
        names = {TOML_KEYS.get((section, f.name), f.name) for f in dataclasses.fields(cls)}  # as TOML spells them
        unknown = sorted(set(given) - names)
        if unknown:
            raise ConfigError(
                f"unknown setting(s) {', '.join(section + '.' + k for k in unknown)}; "
                f"allowed in [{section}]: {', '.join(sorted(names))}"
            )
        given = {FIELD_OF.get((section, k), k): v for k, v in given.items()}
        values = {k: _coerce(section, cls, k, v) for k, v in given.items()}
        if section == "vnc":
            values = _design_rates(values)
        try:
            parts[section] = dataclasses.replace(getattr(base, section), **values)
        except ConfigError:
            raise
        except ValueError as exc:  # the dataclass's own range checks
            raise ConfigError(str(exc)) from None
    tables = {
        t: _options_table(overrides[t], getattr(base, t), t) if t in overrides else getattr(base, t)
        for t in OPTION_TABLES
    }
    extra = sorted(set(overrides) - set(SECTIONS) - set(OPTION_TABLES))
    if extra:
        raise ConfigError(f"unknown settings table(s) {extra}; allowed: {sorted(SECTIONS) + list(OPTION_TABLES)}")
    return Settings(**parts, **tables)


def _design_rates(values: dict) -> dict:
    """A [vnc] table that names a design other than the paper's DHP trains it at that design's tuned settings
    (`controllers.adp.TUNED`: α, β, its excitation and whatever else the design learns with — critic features,
    ADHDP's action warm-up and sync period) unless it gives them itself: at DHP's α and β the others diverge at
    once. DHP keeps the VNC's defaults."""
    design = values.get("design")
    if design in (None, "dhp"):
        return values
    return {**TUNED.get(design, {}), **values}


def load_toml(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a settings file (tomllib: parsing executes nothing)."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"settings file not found: {str(p)!r}")
    text = read_text(p, "settings file")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"settings file {str(p)!r} is not valid TOML: {exc}") from None
    for k, v in data.items():
        if not isinstance(v, dict):
            raise ConfigError(f"settings file {str(p)!r}: top-level key {k!r} must be a table like [{k}]")
    return resolve_model_path(data, p.parent)


def resolve_model_path(tables: dict, folder: Path) -> dict:
    """`tables` with a relative ``[plant] model`` read from `folder` (the settings file's), as an absolute path."""
    model = tables.get("plant", {}).get("model")
    if isinstance(model, str) and model and not Path(model).expanduser().is_absolute():
        tables = {**tables, "plant": {**tables["plant"], "model": str((folder / model).resolve())}}
    elif isinstance(model, str) and model:
        tables = {**tables, "plant": {**tables["plant"], "model": str(Path(model).expanduser())}}
    return tables


def dump_toml(data: dict[str, dict[str, Any]]) -> str:
    """Write nested tables of scalars and lists as TOML (what `config.toml` holds), with tomli-w: every string is
    escaped as TOML requires (a newline or a control character in a setting reads back as itself)."""
    import tomli_w

    try:
        return tomli_w.dumps(data)
    except TypeError as exc:
        raise TypeError(f"cannot write these settings to TOML: {exc}") from None


def trained_with(run_dir: str | Path, settings_dict: dict) -> bool:
    """Whether the training run in `run_dir` was made with these settings (its config.toml, as `wmr train` writes
    it): what a resumed study checks before it reuses a run, since the code's defaults (a design's tuned rates,
    say) may have changed since."""
    try:
        return (
            build(tomllib.loads((Path(run_dir) / "config.toml").read_text())).to_dict()
            == build(settings_dict).to_dict()
        )
    except (OSError, ValueError, ConfigError, tomllib.TOMLDecodeError):
        return False
