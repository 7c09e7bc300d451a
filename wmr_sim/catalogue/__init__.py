"""The built-in controllers, listed once: `BUILTINS`, one `Builtin` row per name, which `wmr_sim.registry` reads.

This package is the registry's layer (below the studies, above the settings): a row names its factory as a target
string ``"wmr_sim.catalogue.<module>:<function>"`` (with the arguments it is called with after the
`wmr_sim.registry.ControllerContext`), and the registry imports that module when the controller is first made, so
``import wmr_sim.registry`` stays cheap and a spawned worker resolves the factory as it resolves an entry point of
yours. The factories live here by family, with what they build from:

- `learners`: the VNC (``dhp``, ``dhp_frozen``) and every adaptive-critic design and variant, copied from a training;
- `classic`: PI through B⁻¹ and computed torque (gains tuned on eq. (27)); `model_based`: LQR, MPC, MPC with preview;
- `rl`: a trained SAC or PPO actor; `posture`: the PNC and the posture baselines;
- `build`: where settings meet the plant and the controllers (the plant, the VNC, a training's checkpoint, the
  inverse model, the classic and model-based loops), shared with `wmr_sim.studies.experiments`;
- `options`: checking a ``[controllers.<name>]`` table.

Nothing here imports a study, the API or the command line.
"""

from __future__ import annotations

from dataclasses import dataclass

from wmr_sim.controllers.adp import PLUS_DESIGNS, TUNED, VARIANTS


@dataclass(frozen=True)
class Builtin:
    """One built-in controller: what the registry's `wmr_sim.registry.Entry` of it says."""

    name: str
    kind: str
    """"velocity" or "posture"."""
    summary: str
    target: str
    """Its factory, ``"wmr_sim.catalogue.<module>:<function>"``: called as ``function(ctx, *args)``; also the code a
    sweep cell's key hashes (`wmr_sim.registry.Entry.code`)."""
    args: tuple = ()
    training: str | None = None
    """The supervised-drive training it copies its weights from ("dhp", a design, "dhp_<variant>"); None: none."""
    reads: tuple[str, ...] = ()
    """The settings its factory and the controller read ("section" or "section.key"), beside every cell's."""
    needs: tuple[str, ...] = ()
    """The options it cannot be made without (``("actor",)``: a trained actor's file, which `wmr compare` trains)."""
    options: tuple[str, ...] = ()
    """The options its ``[controllers.<name>]`` table may hold (none: it takes none), checked by
    `wmr_sim.catalogue.options.check` when it is made and when a sweep is planned."""
    all_or_none: bool = False
    """Its `options` are given all together or not at all (a PI's two gains)."""


_LEARNER = "wmr_sim.catalogue.learners:trained"
_LEARNER_READS = ("vnc", "model")
"""What the VNC and every design read (beside the training they copy, which a sweep cell's key carries too)."""


def _learners() -> list[Builtin]:
    """The VNC, every design (``<design>_plus``: with preview and memory) and every variant of DHP, each copying the
    training of its name (DHP's for ``dhp`` and ``dhp_frozen``)."""
    rows = [
        Builtin(
            "dhp", "velocity", "the paper's DHP VNC of a training run, learning on", _LEARNER, ("dhp", True), "dhp"
        ),
        Builtin("dhp_frozen", "velocity", "the trained DHP VNC, weights frozen", _LEARNER, ("dhp", False), "dhp"),
    ]
    for d in (*TUNED, *PLUS_DESIGNS):
        if d not in ("dhp", "dhp_plus"):  # DHP's own, and DHP with the options (a variant, below)
            summary = f"the {d.upper()} design at its tuned rates, trained as DHP, learning on"
            rows.append(Builtin(d, "velocity", summary, _LEARNER, (d, True), d))
    for v in VARIANTS:
        summary = f"DHP with the VNC's option set {v!r}, learning on"
        rows.append(Builtin(f"dhp_{v}", "velocity", summary, _LEARNER, (f"dhp_{v}", True), f"dhp_{v}"))
    return [Builtin(**{**vars(r), "reads": _LEARNER_READS}) for r in rows]


_CLASSIC = "wmr_sim.catalogue.classic:classic"
_MODEL_BASED = "wmr_sim.catalogue.model_based:model_based"
_RL = "wmr_sim.catalogue.rl:trained_actor"
_MB_READS = ("model", "vnc.model_b")
_GAINS = ("kp", "ki")
"""A PI's or computed torque's gains (else tuned on eq. (27))."""
_ACTOR = ("actor", "setup")
"""A trained SAC or PPO actor's file, and its setup ("tuned" or "defaults")."""

BUILTINS: tuple[Builtin, ...] = (
    *_learners(),
    Builtin(
        "pi",
        "velocity",
        "PI through the nominal B⁻¹, gains tuned on eq. (27)",
        _CLASSIC,
        ("pi",),
        reads=("model",),
        options=_GAINS,
        all_or_none=True,
    ),
    Builtin(
        "computed_torque",
        "velocity",
        "computed torque on the nominal model, gains tuned on eq. (27)",
        _CLASSIC,
        ("computed_torque",),
        reads=("model",),
        options=_GAINS,
        all_or_none=True,
    ),
    Builtin(
        "lqr", "velocity", "LQR on the nominal model (eq. (9)-(11) linearised)", _MODEL_BASED, ("lqr",), reads=_MB_READS
    ),
    Builtin("mpc", "velocity", "constrained MPC (OSQP) on the nominal model", _MODEL_BASED, ("mpc",), reads=_MB_READS),
    Builtin(
        "mpc_preview",
        "velocity",
        "constrained MPC that knows the coming commands",
        _MODEL_BASED,
        ("mpc", True),
        reads=_MB_READS,
    ),
    Builtin(
        "sac",
        "velocity",
        "stable-baselines3 SAC on WMR-Velocity-v0 (trained by wmr compare)",
        _RL,
        ("sac",),
        needs=("actor",),
        options=_ACTOR,
    ),
    Builtin(
        "ppo",
        "velocity",
        "stable-baselines3 PPO on WMR-Velocity-v0 (trained by wmr compare)",
        _RL,
        ("ppo",),
        needs=("actor",),
        options=_ACTOR,
    ),
    Builtin(
        "pnc",
        "posture",
        "the paper's posture neuro-controller (the training run's inverse model, frozen)",
        "wmr_sim.catalogue.posture:pnc",
        reads=("inverse",),
    ),
    Builtin(
        "fuzzy", "posture", "the fuzzy posture controller of the paper's comparison", "wmr_sim.catalogue.posture:fuzzy"
    ),
    Builtin(
        "pure_pursuit",
        "posture",
        "pure pursuit of the planner's target point",
        "wmr_sim.catalogue.posture:pure_pursuit",
        options=("v_ref", "lookahead", "w_max"),
    ),
    Builtin(
        "kanayama",
        "posture",
        "Kanayama's tracking law about the planned pose",
        "wmr_sim.catalogue.posture:kanayama",
        options=("kx", "ky", "kth", "v_max", "w_max"),
    ),
    Builtin(
        "posture_mpc",
        "posture",
        "kinematic posture MPC over the planned poses",
        "wmr_sim.catalogue.posture:posture_mpc",
    ),
)
"""Every built-in controller, in the order `wmr_sim.registry.names` lists them."""

DEFAULT_SWEEP = ("dhp", "dhp_frozen", "pi", "computed_torque")
"""The controllers of a sweep file that names none."""


@dataclass(frozen=True)
class BuiltinMismatch:
    """One built-in mismatch (`wmr_sim.plant.mismatches`): what it models, its options, the real-robot effect."""

    name: str
    target: str
    """Its factory, ``"wmr_sim.plant.mismatches:<function>"``, called with a `wmr_sim.registry.MismatchContext`."""
    models: str
    options: str
    effect: str


_M = "wmr_sim.plant.mismatches:"
MISMATCHES: tuple[BuiltinMismatch, ...] = (
    BuiltinMismatch(
        "delay",
        _M + "delay",
        "torques applied k control steps late",
        "steps: integer 0-10 (default 1)",
        "bus or computation latency between controller and motor driver",
    ),
    BuiltinMismatch(
        "deadband",
        _M + "deadband",
        "|τ| below w does nothing; beyond, τ − sign(τ) w",
        "torque [N m]: 0-20, one number or [left, right] (default 1)",
        "gearbox stiction, a motor's breakaway torque",
    ),
    BuiltinMismatch(
        "motor_lag",
        _M + "motor_lag",
        "first-order response of the torque, time constant T",
        "tau [s]: 0-1 (default 0.05)",
        "motor inductance, a slow current loop",
    ),
    BuiltinMismatch(
        "torque_gain",
        _M + "torque_gain",
        "each wheel's torque × a gain",
        "left, right: 0-2 (default 1)",
        "unequal motor constants or amplifiers",
    ),
    BuiltinMismatch(
        "wheel_radius",
        _M + "wheel_radius",
        "true rear radii r(1 + e_l), r(1 + e_r); encoders keep r",
        "left, right: relative -0.2-0.2 (default 0)",
        "worn or unequal tyres, a load-dependent rolling radius",
    ),
    BuiltinMismatch(
        "wheel_base",
        _M + "wheel_base",
        "rear wheels (1 + e) b from P; encoders keep b",
        "error: relative -0.3-0.3 (default 0.05)",
        "a track width measured wrong, a wide tyre contact patch",
    ),
    BuiltinMismatch(
        "encoder_delay",
        _M + "encoder_delay",
        "wheel rates reported k control steps late",
        "steps: integer 0-10 (default 1)",
        "filtered or buffered encoder readings",
    ),
    BuiltinMismatch(
        "terrain",
        _M + "terrain",
        "ground that is not flat: seeded bumps, a ramp, a heightfield",
        "kind: bumps (height, radius, count, area, seed) | ramp (angle, start, length, width) | heightfield "
        "(file PNG/NPY, size, height, center)",
        "uneven floors, thresholds, cables, slopes",
    ),
)
"""Every built-in mismatch, in the order `wmr_sim.registry.mismatch_names` lists them (the guide's table)."""
