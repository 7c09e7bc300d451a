"""The settings of the adaptive-critic velocity neuro-controller (`controllers.vnc`): `VNCConfig`, its validation,
and the designs it names (`DESIGN_TABLE`: DHP, HDP, GDHP, ADHDP, IDHP, each a row, not a class). The equations the
settings enter are in `controllers.vnc`'s docstring (eqs. (12)-(20) and the options). Never imports MuJoCo."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Literal, NamedTuple, get_args

from wmr_sim.controllers import vnc_kernel as K

DesignName = Literal["dhp", "hdp", "gdhp", "adhdp", "idhp"]
DESIGNS: tuple[str, ...] = get_args(DesignName)
"""The adaptive-critic designs `VNCConfig.design` names (`DESIGN_TABLE`)."""


@dataclass(frozen=True)
class VNCConfig:
    """Settings of the DHP velocity neuro-controller; the defaults are the tested ones (see docs/results.md)."""

    hidden_action: int = 10
    """Hidden units J of the action network ("chosen by experience" in the paper)."""
    hidden_critic: int = 10
    """Hidden units J of the critic and shadow critic."""
    alpha: float = 0.8
    """Learning rate α of the action network, eq. (14): chosen on MuJoCo as the fastest rate that learned without
    divergence over ten seeds with torque_scale 10 (docs/results/vnc-defaults.md)."""
    beta: float = 0.01
    """Learning rate β of the shadow critic, eq. (20)."""
    eta: float = 0.9
    """Discount factor η of eq. (13), 0 < η ≤ 1."""
    critic_sync_every: int = 5
    """K: the critic copies the shadow critic every K learning steps (the paper: "typically five")."""
    torque_scale: float = 10.0
    """N m per unit of the action network's outputs (docs/design.md §2: without a scale learning was slower; a larger
    one learned v faster but diverged for some seeds: docs/results/vnc-defaults.md)."""
    input_scale: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    """Each network sees [v, ω, v_d, ω_d] multiplied by these (the paper: unscaled, our default). Scaling the speeds
    up sped up training but raised eq. (28)'s ω error and torque rate, so it stays an option
    (docs/results/vnc-defaults.md)."""
    torque_limit: float = 40.0
    """The motors' saturation [N m]; the VNC clips its request to ±torque_limit."""
    a: float = 1.0
    """Hidden-unit amplitude a of eq. (2) (the paper: 1)."""
    b: float = 1.0
    """Hidden-unit slope b of eq. (2) (the paper: 1)."""
    c: float = 1.0
    """Output gain c of eq. (3) (the paper: 1)."""
    init_range: float = 0.1
    """The action network's initial weights are drawn from U[−init_range, init_range] (the paper: 0.1)."""
    critic_init_range: float = 0.1
    """The critics' initial weights from U[−this, this] (the paper: 0.1, as the action's). A critic that estimates a
    cost (HDP's Ĵ, ADHDP's Q̂) must be curved where the cost is: from weights of ±0.1 a tanh perceptron is nearly
    linear, and gradient steps grow its curvature only at second order (docs/results.md, the LQ check)."""
    critic_input: Literal["measured", "predicted"] = "measured"
    """R(n+1) given to the critic: the measured state ("measured") or the model's prediction."""
    model_b: Literal["physical", "paper"] = "physical"
    """Input matrix B of the plant model: physical 1/r (default) or the paper's literal 2/r."""
    learning: bool = True
    """Whether the networks learn (False: frozen weights, the controller only acts)."""
    max_weight: float = 1.0e3
    """A weight whose magnitude exceeds this stops learning with a DivergenceError."""
    design: DesignName = "dhp"
    """The adaptive-critic design (`DESIGN_TABLE`): "dhp" (the paper's), "hdp" (the critic estimates
    J), "gdhp" (J and λ), "adhdp" (the action-dependent critic Q(R, R_d, u): no model in the action update) or
    "idhp" (DHP with the model identified online by recursive least squares: no Table-1 parameters)."""
    gdhp_weight: float = 0.5
    """GDHP: the weight of the J error in the critic's training, 1 − it that of the λ error (0: DHP-like, 1:
    HDP-like)."""
    rls_forgetting: float = 0.995
    """IDHP: the forgetting factor of the recursive least squares (1: none)."""
    rls_covariance: float = 1.0e3
    """IDHP: the initial covariance P(0) = this × I of the recursive least squares."""
    excitation: float = 0.0
    """HDP, GDHP, ADHDP, IDHP: the standard deviation [N m] of a white torque added to each request while learning
    (persistent excitation: what lets IDHP identify G and ADHDP learn Q's dependence on u); seeded from the
    controller's generator. DHP ignores it (its step is the paper's)."""
    preview: bool = False
    """Preview (module docstring): the action network and the critics also see the next command R_d(n+1) (the
    supervised drive knows it; in the autonomous drive the PNC's dummy output, or R_d(n) held). Every design takes
    the options."""
    memory: bool = False
    """Memory (module docstring): the leaky tracking-error integral z(n+1) = ρ z(n) + (R(n) − R_d(n)) is an
    extra input of the networks and an extra state of the critic's λ (integral action for the learned loop)."""
    memory_leak: float = 0.98
    """Memory: the leak ρ of the error integral, 0 ≤ ρ ≤ 1 (1: a pure sum)."""
    memory_weight: float = 1.0e-4
    """Memory: q_z of the utility term ½ q_z ‖z‖² (without it the integral earns the critic nothing). z sums
    ~1/(1 − ρ) errors, so ½ q_z ‖z‖² ≈ ½ q_z/(1 − ρ)² ‖e‖²: 1e-4 at ρ 0.98 weighs the integral ~0.05 × eq. (12)."""
    memory_scale: float = 0.02
    """Memory: the networks see z × this (0.02 ≈ 1 − ρ: the leaky mean error, of the size of R − R_d)."""
    effort: float = 0.0
    """Effort (module docstring): ρ_u [1/(N m)²] of the utility term ρ_u ‖u(n) − u(n−1)‖², for smooth
    torques (0: off, the paper's eq. (12))."""
    utility_weights: tuple[float, float] = (1.0, 1.0)
    """(q_v, q_ω) of U(n) = ¼ (q_v (v − v_d)² + q_ω (ω − ω_d)²) ((1, 1): eq. (12)). The v
    channel learns slowly through B̄ᵀλ (B̄'s common direction is the weaker one); q_v > 1 scales λ_v and with it the
    action's v gradient."""
    control_weight: float = 0.0
    """ρ_c [1/(N m)²] of the utility term ρ_c ‖u(n)‖² (0: off, the paper's eq. (12)): a penalty on the torque itself,
    which makes the tracking task a linear-quadratic regulator near an operating point (`wmr_sim.studies.lq`)."""
    critic_features: Literal["plain", "quadratic"] = "plain"
    """What the critics see: the networks' inputs ("plain", the paper's), or those and the tracking error's products
    e_v², e_ω², e_v e_ω ("quadratic"; e = R − R_d, the command the critic sees). A cost-to-go is quadratic in e,
    which a small tanh perceptron of the plain inputs cannot learn to be (docs/results.md, the LQ check); of the
    products it is linear. HDP's ∂Ĵ/∂R then runs through them too."""
    precondition: float = 0.0
    """p: the action descends M ∂J/∂u, M = (σ_max² (B̄ᵀ B̄)⁻¹)^p of the model's input gain
    (`controllers.vnc_kernel.input_gain_preconditioner`), instead of eq. (14)'s ∂J/∂u (0: off, the paper's). Through
    B̄ᵀ λ the robot's v channel (B̄'s weak, common direction) learns ~1/120 as fast as ω; p = 1 brings it to ω's
    rate, p = ½ halfway (×11). Not for ADHDP (no model in its action step)."""
    precondition_decay: int = 0
    """N_p: the preconditioner's power decays as p N_p / (N_p + n) at the n-th learning step (0: off, a constant p;
    `controllers.vnc_kernel.precondition_power`) — v raised toward ω's rate while the action first learns, the
    paper's step ∂J/∂u once it has."""
    action_step_limit: float = 0.0
    """k: the action's output gradient τ_s M ∂J/∂u (after any preconditioner) is cut to k times its running RMS
    where it is longer (0: no limit, the paper's step; `controllers.vnc_kernel.limit_step`). Learning on, the step
    after a jump of the command kicks the action's weights far harder than tracking does, and the torque rings; a
    fixed limit slowed the first learning, whose gradients are large too (docs/results.md)."""
    action_step_window: int = 1000
    """T: the learning steps over which action_step_limit's running mean square averages."""
    clipped_jacobian: bool = False
    """Eq. (17)'s ∂u/∂s(n) as the clipped action's: zero in the row of a motor at torque_limit, whose torque no
    longer follows the state (false: the action network's Jacobian, the paper's, which ignores the clip)."""
    action_warmup: int = 0
    """N: the action's rate ramps linearly from 0 to α over the first N learning steps (α n/N at the n-th), while
    the critic learns at β from the first (0: off, the paper's). A critic that has not yet learnt the cost's shape
    gives the action a gradient of the wrong sign and size; ADHDP's, which must learn Q's dependence on u from the
    excitation alone, drove the robot away in the first cycles at the rates at which it learns (docs/results.md)."""
    action_decay: int = 0
    """N_d: the action's rate decays as α N_d / (N_d + n) at the n-th learning step, after any warm-up (0: off, the
    paper's constant α) — a fast start and a small late step; on a learning-on test after a long training the
    action barely moves (`controllers.vnc_kernel.action_rate_gain`)."""
    error_rate_limit: float = 0.0
    """e_max [m/s, rad/s]: a learning step whose largest tracking error e (|R(n) − R_d(n)|, or that of the state the
    critic sees at n+1) is beyond e_max learns at e_max / e times α and β (0: off, the paper's rates;
    `controllers.vnc_kernel.error_rate_factor`). Every gradient grows with the error, so learning on, the step after a
    jump of the command kicks the weights by the jump's size and the loop rings while they come back; a fixed cap
    also slows the first learning, whose errors are large too (docs/results/vnc-floor.md)."""
    error_rate_relative: float = 0.0
    """k: as error_rate_limit, with the cap k times the running RMS of those errors over error_rate_window steps (0:
    off): an outlier against the errors of the moment, whatever their size while the controller learns."""
    error_rate_window: int = 1000
    """T: the learning steps over which error_rate_relative's running mean square averages."""
    effort_state: bool = False
    """Effort: u(n−1) exogenous, the simple choice, with no term at an episode's first step (false), or a state — an
    input of the networks (÷ torque_scale) and a λ component, u(−1) = 0 — (true). Exogenous, the memoryless action
    cannot represent "stay near u(n−1)" and the penalty fights the tracking gradient; as a state the action learns
    smooth torques, at a cost in settling while it learns (configs/dhp-smooth.toml; docs/results.md)."""
    kernel: Literal["compiled", "reference"] = "compiled"
    """The implementation of the control step: "compiled" (`controllers.vnc_kernel`, numba, the default) or
    "reference" (`VNC._learn` in Python and numpy, the readable one). They agree to rounding over training runs
    (tests/test_vnc_core.py); the compiled one is what makes learning cheap beside the plant (`wmr bench`)."""

    def __post_init__(self) -> None:
        _positive_int("hidden_action", self.hidden_action, 1, 1000)
        _positive_int("hidden_critic", self.hidden_critic, 1, 1000)
        _positive_int("critic_sync_every", self.critic_sync_every, 1, 100000)
        _positive_int("action_warmup", self.action_warmup, 0, 100_000_000)
        _positive_int("action_decay", self.action_decay, 0, 100_000_000)
        _positive_int("precondition_decay", self.precondition_decay, 0, 100_000_000)
        _in_range("action_step_limit", self.action_step_limit, 0.0, 1.0e6)
        _in_range("error_rate_limit", self.error_rate_limit, 0.0, 1.0e6)
        _in_range("error_rate_relative", self.error_rate_relative, 0.0, 1.0e6)
        _positive_int("error_rate_window", self.error_rate_window, 1, 100_000_000)
        _positive_int("action_step_window", self.action_step_window, 1, 100_000_000)
        _in_range("alpha", self.alpha, 0.0, 100.0)
        _in_range("beta", self.beta, 0.0, 100.0)
        _in_range("eta", self.eta, 0.0, 1.0, lo_open=True)
        _in_range("torque_scale", self.torque_scale, 0.0, 1000.0, lo_open=True)
        _in_range("torque_limit", self.torque_limit, 0.0, 1000.0, lo_open=True)
        _in_range("a", self.a, 0.0, 100.0, lo_open=True)
        _in_range("b", self.b, 0.0, 100.0, lo_open=True)
        _in_range("c", self.c, 0.0, 100.0, lo_open=True)
        _in_range("init_range", self.init_range, 0.0, 10.0)
        _in_range("critic_init_range", self.critic_init_range, 0.0, 10.0)
        _in_range("max_weight", self.max_weight, 0.0, 1e12, lo_open=True)
        if len(self.input_scale) != 4:
            raise ValueError(f"VNCConfig.input_scale must have 4 entries (v, ω, v_d, ω_d), got {self.input_scale!r}")
        for i, val in enumerate(self.input_scale):
            _in_range(f"input_scale[{i}]", val, 0.0, 1e6, lo_open=True)
        if self.critic_input not in ("measured", "predicted"):
            raise ValueError(f"VNCConfig.critic_input must be 'measured' or 'predicted', got {self.critic_input!r}")
        if self.model_b not in ("physical", "paper"):
            raise ValueError(f"VNCConfig.model_b must be 'physical' or 'paper', got {self.model_b!r}")
        if not isinstance(self.learning, bool):
            raise ValueError(f"VNCConfig.learning must be true or false, got {self.learning!r}")
        if self.design not in DESIGNS:
            raise ValueError(f"VNCConfig.design must be one of {list(DESIGNS)}, got {self.design!r}")
        _in_range("gdhp_weight", self.gdhp_weight, 0.0, 1.0)
        _in_range("rls_forgetting", self.rls_forgetting, 0.0, 1.0, lo_open=True)
        _in_range("rls_covariance", self.rls_covariance, 0.0, 1e12, lo_open=True)
        _in_range("excitation", self.excitation, 0.0, 1000.0)
        if self.design == "idhp" and self.critic_input != "measured":
            raise ValueError(
                "VNCConfig.critic_input must be 'measured' for design 'idhp' (it has no model to predict with)"
            )
        for name in ("preview", "memory", "effort_state"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"VNCConfig.{name} must be true or false, got {getattr(self, name)!r}")
        _in_range("memory_leak", self.memory_leak, 0.0, 1.0)
        _in_range("memory_weight", self.memory_weight, 0.0, 1e6)
        _in_range("memory_scale", self.memory_scale, 0.0, 1e6, lo_open=True)
        _in_range("effort", self.effort, 0.0, 1e6)
        _in_range("control_weight", self.control_weight, 0.0, 1e6)
        _in_range("precondition", self.precondition, 0.0, 1.0)
        if len(self.utility_weights) != 2:
            raise ValueError(f"VNCConfig.utility_weights must have 2 entries (q_v, q_ω), got {self.utility_weights!r}")
        for i, val in enumerate(self.utility_weights):
            _in_range(f"utility_weights[{i}]", val, 0.0, 1e6, lo_open=True)
        if self.critic_features not in ("plain", "quadratic"):
            raise ValueError(f"VNCConfig.critic_features must be 'plain' or 'quadratic', got {self.critic_features!r}")
        if self.kernel not in ("compiled", "reference"):
            raise ValueError(f"VNCConfig.kernel must be 'compiled' or 'reference', got {self.kernel!r}")

    @property
    def has_options(self) -> bool:
        """Whether any option beyond the paper's VNC is on (preview, memory, effort, control_weight, precondition,
        critic_features, the action's rate schedules and step limit, the clipped Jacobian, the error rate limits,
        utility_weights)."""
        return (
            self.preview
            or self.memory
            or self.effort > 0.0
            or self.control_weight > 0.0
            or self.precondition > 0.0
            or self.critic_features != "plain"
            or self.action_warmup > 0
            or self.action_decay > 0
            or self.action_step_limit > 0.0
            or self.clipped_jacobian
            or self.error_rate_limit > 0.0
            or self.error_rate_relative > 0.0
            or tuple(self.utility_weights) != (1.0, 1.0)
        )

    def to_dict(self) -> dict:
        return asdict(self)


def _positive_int(name: str, value, lo: int, hi: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ValueError(f"VNCConfig.{name} must be an integer in [{lo}, {hi}], got {value!r}")


def _in_range(name: str, value, lo: float, hi: float, *, lo_open: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"VNCConfig.{name} must be a finite number, got {value!r}")
    if value < lo or value > hi or (lo_open and value == lo):
        bracket = "(" if lo_open else "["
        raise ValueError(f"VNCConfig.{name} = {value!r} is outside the allowed range {bracket}{lo}, {hi}]")


# --------------------------------------------------------------------------------------- the designs
class Design(NamedTuple):
    """One adaptive-critic design: a row of `DESIGN_TABLE`."""

    code: int
    """The kernel's branch (`controllers.vnc_kernel.DHP` …)."""
    critic: str
    """What the critic estimates."""
    gradient: str
    """Where the action's ∂J/∂u comes from."""
    target: str
    """The shadow critic's target."""
    model: Literal["nominal", "identified", "none"]
    """The plant model in the learning step: eqs. (7)-(11), identified online (`IdentifiedModel`), or none."""
    excited: bool
    """Whether it adds `VNCConfig.excitation` to its torques while learning."""
    output_failure: str
    """The quantity a non-finite critic output at n+1 is named by."""
    target_failure: str
    """The quantity a critic target beyond `max_weight` is named by."""


DESIGN_TABLE: dict[str, Design] = {
    "dhp": Design(
        K.DHP,
        "λ(s) = ∂J/∂s",
        "∂U/∂u + η B̄ᵀ λ(n+1), eq. (14)",
        "λ°(n), eq. (17) (eq. (18) when ∂U/∂u = 0)",
        "nominal",
        False,
        "critic output lambda(n+1)",
        "critic target lambda°(n)",
    ),
    "hdp": Design(
        K.HDP,
        "Ĵ(x)",
        "∂U/∂u + η B̄ᵀ ∂Ĵ/∂R(n+1), through the critic (eq. (6))",
        "J°(n) = U(n) + η Ĵ(x(n+1))",
        "nominal",
        True,
        "critic output J(n+1)",
        "critic target",
    ),
    "gdhp": Design(
        K.GDHP,
        "[Ĵ(x), λ(s)]",
        "as DHP's, through the λ outputs",
        "J° (weight gdhp_weight) and λ° (1 − it)",
        "nominal",
        True,
        "critic output (J, lambda)(n+1)",
        "critic target (J, lambda)°(n)",
    ),
    "adhdp": Design(
        K.ADHDP,
        "Q̂(x, u/τ_s)",
        "∂Q̂(x(n), u(n))/∂u(n) from the shadow critic",
        "Q°(n) = U(n) + η Q̂(x(n+1), u⁺)",
        "none",
        True,
        "critic output Q(n+1)",
        "critic target",
    ),
    "idhp": Design(
        K.DHP,
        "λ(s) = ∂J/∂s",
        "as DHP's, on the identified B̄ ≈ G",
        "as DHP's, on the identified Ā ≈ F",
        "identified",
        True,
        "critic output lambda(n+1)",
        "critic target lambda°(n)",
    ),
}
"""`VNCConfig.design` → its row. The kernel's branch is `code`; IDHP is DHP's branch on an identified model."""
