"""The DHP adaptive-critic velocity neuro-controller (VNC) of the paper, section 3.1 and Fig. 3.

Three perceptrons (eqs. (2)-(6), `controllers.mlp`):

- the **action network** [v(n), ω(n), v_d(n), ω_d(n)] → [τ_l(n), τ_r(n)] (outputs × `torque_scale`);
- the **shadow critic** [v(n), ω(n), v_d(n), ω_d(n)] → λ(n) = ∂J(n)/∂R(n)                 (eq. (15));
- the **critic**, a copy of the shadow critic refreshed every K steps, evaluated at
  [v(n+1), ω(n+1), v_d(n), ω_d(n)] → λ°(n+1) = ∂J(n+1)/∂R(n+1)                              (eq. (16));

and the **plant model**, the nominal Lagrange model of eqs. (7)-(11) (`controllers.nominal`), which
supplies ∂R(n+1)/∂R(n) = Ā(n) and ∂R(n+1)/∂u(n) = B̄(n).

One learning step, done when R(n+1) is known (at the next call of `act`):

    U(n)      = 0.25 (v − v_d)² + 0.25 (ω − ω_d)²                                         (12)
    ∂J/∂u(n)  = ∂U(n)/∂u(n) + η B̄ᵀ λ°(n+1) = η B̄ᵀ λ°(n+1)       (U does not depend on u)   (14)
    w_action ← w_action − α ∂J/∂u · ∂u/∂w_action
    λ°(n)     = ∂U/∂R(n) + η [Āᵀ λ°(n+1) + (∂u/∂R(n))ᵀ B̄ᵀ λ°(n+1)]                         (18)
    E(n)      = 0.5 Σ_s (λ_s(n) − λ°_s(n))²                                                  (19)
    w_shadow ← w_shadow − β (λ − λ°) ∂λ/∂w_shadow                                           (20)
    every K steps: critic ← shadow critic

Departures from the paper (docs/design.md §2 and §6):
- the updates descend (w ← w − α ∂J/∂w): minimising J is the stated goal; the paper writes "+".
- R(n+1) fed to the critic is, by default, the *measured* state after the plant has stepped
  (`critic_input="measured"`); the model's one-step prediction is the option `"predicted"`. With the
  measured state, learning sees the real plant (friction, slope) and acts as integral action.
- the action net's outputs are torques in units of `torque_scale` N m (docs/design.md §2: ~3× faster learning);
- the VNC knows its motors saturate at ±`torque_limit`: it clips its request, and an output already at
  the limit is not pushed further by eq. (14) (no wind-up of the weights against a saturated motor).

Two implementations of the step (`VNCConfig.kernel`): by default the whole control step (this learning
step, the action network's forward pass, the clip, the periodic weight check) is one call of a numba
kernel, `controllers.vnc_kernel` (a few µs instead of ~65 µs); `_learn` below is the reference, in
Python and numpy, which tests/test_vnc_kernel.py holds the kernel to (1e-12 over training runs).

The controller sees measurements and returns torques; it never imports MuJoCo.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Literal, get_args

import numpy as np
from wmr_sim.controllers.mlp import MLP
from wmr_sim.controllers.nominal import NominalModel
from wmr_sim.controllers.protocols import DivergenceError

DesignName = Literal["dhp", "hdp", "gdhp", "adhdp", "idhp"]
DESIGNS: tuple[str, ...] = get_args(DesignName)
"""The adaptive-critic designs `VNCConfig.design` names (`controllers.adp`)."""

_WEIGHT_CHECK_EVERY = 25
"""Learning steps between full weight checks (the torques and λ are checked every step)."""


@dataclass(frozen=True)
class VNCConfig:
    """Settings of the DHP velocity neuro-controller; the defaults are the tested ones (see docs/results.md)."""

    hidden_action: int = 10
    """Hidden units J of the action network ("chosen by experience" in the paper)."""
    hidden_critic: int = 10
    """Hidden units J of the critic and shadow critic."""
    alpha: float = 0.8
    """Learning rate α of the action network, eq. (14). Measured on MuJoCo (docs/results.md): cycle-150 RMS v 0.0173 at
    α = 0.3, 0.0143 at 0.6; with torque_scale 10, α = 0.6 and 0.8 learned without divergence for seeds 0-19."""
    beta: float = 0.01
    """Learning rate β of the shadow critic, eq. (20)."""
    eta: float = 0.9
    """Discount factor η of eq. (13), 0 < η ≤ 1."""
    critic_sync_every: int = 5
    """K: the critic copies the shadow critic every K learning steps (the paper: "typically five")."""
    torque_scale: float = 10.0
    """N m per unit of the action network's outputs (docs/design.md §2: without a scale learning was ~3× slower).
    20 learned v faster (cycle-150 RMS v 0.0120 against 0.0143) but diverged in cycle 1 for 2 of 20 seeds."""
    input_scale: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    """Each network sees [v, ω, v_d, ω_d] multiplied by these (the paper: unscaled, our default). Scaling
    the speeds by 2.5 sped up training (cycle-150 RMS v 0.0081) but made the eq. (28) jump ring in ω
    (RMS ω 0.0256 for seed 0), so it stays an option (docs/results.md)."""
    torque_limit: float = 40.0
    """The motors' saturation [N m]; the VNC clips its request to ±torque_limit."""
    a: float = 1.0
    """Hidden-unit amplitude a of eq. (2) (the paper: 1)."""
    b: float = 1.0
    """Hidden-unit slope b of eq. (2) (the paper: 1)."""
    c: float = 1.0
    """Output gain c of eq. (3) (the paper: 1)."""
    init_range: float = 0.1
    """Initial weights are drawn from U[−init_range, init_range] (the paper: 0.1)."""
    critic_input: Literal["measured", "predicted"] = "measured"
    """R(n+1) given to the critic: the measured state ("measured") or the model's prediction."""
    model_b: Literal["physical", "paper"] = "physical"
    """Input matrix B of the plant model: physical 1/r (default) or the paper's literal 2/r."""
    learning: bool = True
    """Whether the networks learn (False: frozen weights, the controller only acts)."""
    max_weight: float = 1.0e3
    """A weight whose magnitude exceeds this stops learning with a DivergenceError."""
    design: DesignName = "dhp"
    """The adaptive-critic design (`controllers.adp`): "dhp" (the paper's, this class), "hdp" (the critic estimates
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
    """Preview (`controllers.vnc_plus`): the action network and the critics also see the next command R_d(n+1) (the
    supervised drive knows it; in the autonomous drive the PNC's dummy output, or R_d(n) held). Every design takes
    the options."""
    memory: bool = False
    """Memory (`controllers.vnc_plus`): the leaky tracking-error integral z(n+1) = ρ z(n) + (R(n) − R_d(n)) is an
    extra input of the networks and an extra state of the critic's λ (integral action for the learned loop)."""
    memory_leak: float = 0.98
    """Memory: the leak ρ of the error integral, 0 ≤ ρ ≤ 1 (1: a pure sum)."""
    memory_weight: float = 1.0e-4
    """Memory: q_z of the utility term ½ q_z ‖z‖² (without it the integral earns the critic nothing). z sums
    ~1/(1 − ρ) errors, so ½ q_z ‖z‖² ≈ ½ q_z/(1 − ρ)² ‖e‖²: 1e-4 at ρ 0.98 weighs the integral ~0.05 × eq. (12)."""
    memory_scale: float = 0.02
    """Memory: the networks see z × this (0.02 ≈ 1 − ρ: the leaky mean error, of the size of R − R_d)."""
    effort: float = 0.0
    """Effort (`controllers.vnc_plus`): ρ_u [1/(N m)²] of the utility term ρ_u ‖u(n) − u(n−1)‖², for smooth
    torques (0: off, the paper's eq. (12))."""
    utility_weights: tuple[float, float] = (1.0, 1.0)
    """(q_v, q_ω) of U(n) = ¼ (q_v (v − v_d)² + q_ω (ω − ω_d)²) (`controllers.vnc_plus`; (1, 1): eq. (12)). The v
    channel learns slowly through B̄ᵀλ (B̄'s common direction is ~11× weaker than its differential one); q_v > 1
    scales λ_v and with it the action's v gradient."""
    effort_state: bool = False
    """Effort: u(n−1) exogenous, the simple choice, with no term at an episode's first step (false), or a state — an
    input of the networks (÷ torque_scale) and a λ component, u(−1) = 0 — (true). Measured (docs/results.md):
    exogenous, the memoryless action cannot represent "stay near u(n−1)" and the penalty fights the tracking gradient;
    as a state the action learns smooth torques (eq. (28) torque rate 0.9–1.1 against 1.5) and halves the coarse
    encoder's jitter, but settles eq. (28) 2–3× worse while learning (configs/dhp-smooth.toml)."""
    kernel: Literal["compiled", "reference"] = "compiled"
    """The implementation of the control step: "compiled" (`controllers.vnc_kernel`, numba, the default) or
    "reference" (`VNC._learn` in Python and numpy, the readable one). They agree to rounding (1e-12 over a
    training run, tests/test_vnc_kernel.py); the compiled one makes learning cost a few µs per step."""

    def __post_init__(self) -> None:
        _positive_int("hidden_action", self.hidden_action, 1, 1000)
        _positive_int("hidden_critic", self.hidden_critic, 1, 1000)
        _positive_int("critic_sync_every", self.critic_sync_every, 1, 100000)
        _in_range("alpha", self.alpha, 0.0, 100.0)
        _in_range("beta", self.beta, 0.0, 100.0)
        _in_range("eta", self.eta, 0.0, 1.0, lo_open=True)
        _in_range("torque_scale", self.torque_scale, 0.0, 1000.0, lo_open=True)
        _in_range("torque_limit", self.torque_limit, 0.0, 1000.0, lo_open=True)
        _in_range("a", self.a, 0.0, 100.0, lo_open=True)
        _in_range("b", self.b, 0.0, 100.0, lo_open=True)
        _in_range("c", self.c, 0.0, 100.0, lo_open=True)
        _in_range("init_range", self.init_range, 0.0, 10.0)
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
        if len(self.utility_weights) != 2:
            raise ValueError(f"VNCConfig.utility_weights must have 2 entries (q_v, q_ω), got {self.utility_weights!r}")
        for i, val in enumerate(self.utility_weights):
            _in_range(f"utility_weights[{i}]", val, 0.0, 1e6, lo_open=True)
        if self.kernel not in ("compiled", "reference"):
            raise ValueError(f"VNCConfig.kernel must be 'compiled' or 'reference', got {self.kernel!r}")

    @property
    def has_options(self) -> bool:
        """Whether any of the options preview, memory, effort, utility_weights is on (`controllers.vnc_plus`)."""
        return self.preview or self.memory or self.effort > 0.0 or tuple(self.utility_weights) != (1.0, 1.0)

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


def utility(R, R_d) -> float:
    """Eq. (12): U(n) = 0.25 (v − v_d)² + 0.25 (ω − ω_d)²."""
    e0, e1 = R[0] - R_d[0], R[1] - R_d[1]
    return 0.25 * (e0 * e0 + e1 * e1)


def action_gradient(lam_next: np.ndarray, Bbar: np.ndarray, eta: float) -> np.ndarray:
    """Eq. (14): ∂J(n)/∂u_k(n) = ∂U(n)/∂u_k(n) + η Σ_s λ°_s(n+1) ∂R_s(n+1)/∂u_k(n) = η (B̄ᵀ λ°(n+1))_k.

    ∂U/∂u = 0 because U of eq. (12) does not depend on u(n).
    """
    return eta * (Bbar.T @ lam_next)


def critic_target(
    e: np.ndarray, lam_next: np.ndarray, Abar: np.ndarray, Bbar: np.ndarray, du_dR: np.ndarray, eta: float
) -> np.ndarray:
    """Eq. (18): λ°_s(n) = ∂U/∂R_s + η Σ_s' λ°_s'(n+1) (Ā_s's + Σ_k B̄_s'k ∂u_k/∂R_s).

    Args:
        e: R(n) − R_d(n), so that ∂U/∂R = 0.5 e (eq. (12)).
        lam_next: λ°(n+1), the critic's output.
        Abar, Bbar: the model Jacobians of eq. (11).
        du_dR: (K, S) ∂u_k(n)/∂R_s(n), the action network's Jacobian (eq. (6)) in torque units.
    """
    return 0.5 * e + eta * (Abar.T @ lam_next + du_dR.T @ (Bbar.T @ lam_next))


_vk = None
"""`controllers.vnc_kernel` once a compiled VNC exists (a module global, not an attribute: a VNC pickles)."""


def _load_kernel():
    """`controllers.vnc_kernel` (imports numba; the step compiles, or loads from numba's cache, on first use)."""
    global _vk
    if _vk is None:
        try:
            from wmr_sim.controllers import vnc_kernel
        except ImportError as exc:  # numba is a dependency; a broken install should say what to do
            raise ImportError(
                f"VNCConfig.kernel = 'compiled' needs numba ({exc}); install it (pip install numba) "
                "or set kernel = 'reference' in the [vnc] settings"
            ) from exc
        _vk = vnc_kernel
    return _vk


def excite(noise: np.random.Generator, sd: float, lim: float, u0: float, u1: float) -> tuple[float, float]:
    """The torques (u0, u1) with white noise of standard deviation `sd` added (`VNCConfig.excitation`), clipped at
    ±`lim`; the request itself when `sd` is 0 (no draw)."""
    if sd <= 0.0:
        return u0, u1
    n0, n1 = noise.normal(0.0, sd, 2)
    return min(max(u0 + n0, -lim), lim), min(max(u1 + n1, -lim), lim)


class VNC:
    """The DHP velocity neuro-controller (Fig. 3). Call `act` once per sampling period.

    Args:
        config: the settings.
        model: the nominal plant model (eqs. (7)-(11)) with Δ equal to the plant's sampling period.
        rng: numpy Generator for the initial weights (action, shadow critic, in that order).
    """

    N_IN = 4  # [v, ω, v_d, ω_d]
    N_OUT = 2
    CRITIC_IN = 4
    """Inputs of the critics (DHP: [R, R_d]; ADHDP also u)."""
    CRITIC_OUT = 2
    """Outputs of the critics (DHP: λ; HDP: J; GDHP: J and λ)."""
    HAS_KERNEL = True
    """Whether `VNCConfig.kernel = "compiled"` has a compiled step for this design (every design has one)."""

    def __init__(self, config: VNCConfig, *, model: NominalModel, rng: np.random.Generator) -> None:
        self.config = config
        self.model = model
        kw = dict(rng=rng, a=config.a, b=config.b, c=config.c, init=config.init_range)
        self.action = MLP(self.N_IN, config.hidden_action, self.N_OUT, **kw)
        self.shadow_critic = MLP(self.CRITIC_IN, config.hidden_critic, self.CRITIC_OUT, **kw)
        self.critic = MLP(
            self.CRITIC_IN, config.hidden_critic, self.CRITIC_OUT, rng=rng, a=config.a, b=config.b, c=config.c, init=0.0
        )
        self.critic.copy_weights_from(self.shadow_critic)
        self.learning = config.learning
        self._xs = np.array(config.input_scale, dtype=float)
        self._scaled = bool((self._xs != 1.0).any())
        # plain-float copies of the settings the control step reads
        self._ts, self._lim, self._eta = config.torque_scale, config.torque_limit, config.eta
        self._alpha, self._beta, self._sync_every = config.alpha, config.beta, config.critic_sync_every
        self._max_weight = config.max_weight
        self._predicted = config.critic_input == "predicted"
        self.n_updates = 0
        """Learning steps taken so far (the critic syncs when it is a multiple of K)."""
        self._compiled = config.kernel == "compiled" and self.HAS_KERNEL
        if self._compiled:
            k = _load_kernel()
            self._prm = k.pack_params(config, model)
            self._prev_buf = np.zeros(k.PREV_HEAD + self.action.W2.shape[1])
            self._diag = np.zeros(k.N_DIAG)
            self._out = np.zeros(2)
            self._scratch = np.zeros((2, 1 + max(config.hidden_action, config.hidden_critic)))
        else:
            self._diag = np.zeros(9)  # the last_* values (the kernel's diag layout: U, λ, λ°(n), λ°(n+1))
        self.reset()

    # the last learning step's signals (the Rerun recording reads them): views of one buffer, which
    # the compiled step writes in place; reading one returns a copy, so a stored value never changes
    @property
    def last_utility(self) -> float:
        """U(n) of the last learning step, eq. (12)."""
        return float(self._diag[0])

    @last_utility.setter
    def last_utility(self, value: float) -> None:
        self._diag[0] = value

    @property
    def last_lam(self) -> np.ndarray:
        """λ(n): the shadow critic's output in the last learning step."""
        return self._diag[1:3].copy()

    @last_lam.setter
    def last_lam(self, value) -> None:
        self._diag[1:3] = value

    @property
    def last_lam_target(self) -> np.ndarray:
        """λ°(n): the critic target of eq. (18) in the last learning step."""
        return self._diag[3:5].copy()

    @last_lam_target.setter
    def last_lam_target(self, value) -> None:
        self._diag[3:5] = value

    @property
    def last_lam_next(self) -> np.ndarray:
        """λ°(n+1): the critic's output at R(n+1) in the last learning step."""
        return self._diag[5:7].copy()

    @last_lam_next.setter
    def last_lam_next(self, value) -> None:
        self._diag[5:7] = value

    def reset(self) -> None:
        """Start a new episode: forget the previous transition (the weights are kept)."""
        self._prev = None

    # -------------------------------------------------------------------------------------- acting
    def act(self, R, R_d) -> np.ndarray:
        """Wheel torques (τ_l, τ_r) [N m] for the measured R(n) = (v, ω) and the command R_d(n) = (v_d, ω_d).

        With learning on, first completes the learning step of the previous period (now that R(n) is
        known, it is that step's R(n+1)).
        """
        if self._compiled:
            return self._act_compiled(float(R[0]), float(R[1]), float(R_d[0]), float(R_d[1]))
        r = (float(R[0]), float(R[1]), float(R_d[0]), float(R_d[1]))
        x = np.array(r)
        if self._scaled:
            x *= self._xs
        if self.learning and self._prev is not None:
            self._learn(r[0], r[1])
        z, xbar, ybar = self.action.forward(x)
        u0, u1 = self._torques(z)
        if self.learning:
            u0, u1 = self._excite(u0, u1)
            if self.n_updates % _WEIGHT_CHECK_EVERY == 0:
                self.check_weights()
            self._prev = (r, x, xbar, ybar, u0, u1)
        return np.array((u0, u1))

    def _torques(self, z) -> tuple[float, float]:
        """The action network's outputs z as the torques requested: × torque_scale, checked, clipped at the limit."""
        ts, lim = self._ts, self._lim
        u0, u1 = ts * float(z[0]), ts * float(z[1])
        if not (math.isfinite(u0) and math.isfinite(u1)):
            raise DivergenceError("torque u(n)", [u0, u1])
        return min(max(u0, -lim), lim), min(max(u1, -lim), lim)

    def _act_compiled(self, v: float, w: float, vd: float, wd: float) -> np.ndarray:
        """`act` (with `_learn`) as one call of the compiled kernel, `controllers.vnc_kernel.step`."""
        learning = self.learning
        learn_prev = learning and self._prev is not None
        n1 = self.n_updates + 1 if learn_prev else self.n_updates
        st = self._kernel_step(
            v,
            w,
            vd,
            wd,
            learn_prev,
            learning,
            learn_prev and n1 % self._sync_every == 0,
            learning and n1 % _WEIGHT_CHECK_EVERY == 0,
        )
        if st:
            self._raise(st, n1)
        self.n_updates = n1
        if learning:
            self._prev = self._prev_buf
        return self._out.copy()

    def _kernel_step(self, v, w, vd, wd, learn_prev, learning, sync, check) -> int:
        """One call of the compiled step (`controllers.vnc_kernel.step`); returns its status."""
        a, s, c = self.action, self.shadow_critic, self.critic
        return _vk.step(
            a.W1,
            a.W2,
            s.W1,
            s.W2,
            c.W1,
            c.W2,
            self._prm,
            self._prev_buf,
            self._diag,
            self._out,
            self._scratch,
            v,
            w,
            vd,
            wd,
            learn_prev,
            learning,
            sync,
            check,
        )

    def _raise(self, status: int, n1: int) -> None:
        """The DivergenceError of the reference path for a kernel status (n_updates as the reference leaves it)."""
        k = _vk
        fail = [float(self._diag[k.D_FAIL]), float(self._diag[k.D_FAIL + 1])]
        if status == k.BAD_LAMBDA_NEXT:
            raise DivergenceError("critic output lambda(n+1)", fail)
        self.n_updates = n1  # the learning step completed before the other failures
        if status == k.BAD_TARGET:
            raise DivergenceError(f"critic target lambda°(n) (limit max_weight={self._max_weight})", fail)
        if status == k.BAD_TORQUE:
            raise DivergenceError("torque u(n)", fail)
        self.check_weights()  # BAD_WEIGHTS: raises, naming the network and the quantity
        raise AssertionError(f"the compiled VNC step returned status {status} but the weights check passes")

    # ------------------------------------------------------------------------------------ learning
    def _learn(self, v1: float, w1: float) -> None:
        """One DHP step for the transition (R(n), u(n)) → R(n+1) = (v1, w1) measured (eqs. (12)-(20)).

        The two-element quantities (R, λ, Ā, B̄, ∂J/∂u) are plain floats: the step runs millions of times
        and numpy's per-call cost dominates at this size. `action_gradient` and `critic_target` are the
        same equations on arrays; tests check this step against them.
        """
        (v, w, vd, wd), x, xbar_a, ybar_a, u0, u1 = self._prev
        eta, ts = self._eta, self._ts
        (a11, a12, a21, a22), (b11, b12, b21, b22) = self._jacobians(v, w, v1, w1, u0, u1)  # eq. (11)
        if self._predicted:  # the model's one-step prediction instead of the measurement (eq. (10))
            (v1, w1), _, _ = self.model.predict_floats(v, w, u0, u1)
        ev, ew = v - vd, w - wd
        self.last_utility = 0.25 * (ev * ev + ew * ew)  # eq. (12)

        # λ°(n+1) from the critic at [R(n+1), R_d(n)], eq. (16)
        x_c = np.array((v1, w1, vd, wd))
        if self._scaled:
            x_c *= self._xs
        lam_next, _, _ = self.critic.forward(x_c)
        l1, l2 = float(lam_next[0]), float(lam_next[1])
        if not (math.isfinite(l1) and math.isfinite(l2)):
            raise DivergenceError("critic output lambda(n+1)", [l1, l2])

        # eq. (14): ∂J/∂u = η B̄ᵀ λ°(n+1); through the output scale, ∂J/∂z = torque_scale ∂J/∂u
        bl0, bl1 = b11 * l1 + b21 * l2, b12 * l1 + b22 * l2  # (B̄ᵀ λ°)_k
        dz0, dz1 = ts * eta * bl0, ts * eta * bl1
        lim = self._lim  # no push beyond a saturated motor (descent moves u by −dz)
        if (u0 >= lim and dz0 < 0.0) or (u0 <= -lim and dz0 > 0.0):
            dz0 = 0.0
        if (u1 >= lim and dz1 < 0.0) or (u1 <= -lim and dz1 > 0.0):
            dz1 = 0.0

        # eq. (18), with ∂u/∂R(n) from the action network's Jacobian eq. (6) before its update
        act = self.action
        jin = act.input_jacobian(ybar_a)  # ∂z_k/∂x_i, eq. (6); the inputs v, ω are its first two columns
        sv, sw = float(self._xs[0]), float(self._xs[1])
        d00, d01 = ts * sv * float(jin[0, 0]), ts * sw * float(jin[0, 1])  # ∂u_0/∂v, ∂u_0/∂ω
        d10, d11 = ts * sv * float(jin[1, 0]), ts * sw * float(jin[1, 1])
        t1 = 0.5 * ev + eta * (a11 * l1 + a21 * l2 + d00 * bl0 + d10 * bl1)
        t2 = 0.5 * ew + eta * (a12 * l1 + a22 * l2 + d01 * bl0 + d11 * bl1)

        # eq. (14) descent on the action network (eqs. (4), (5) weighted by ∂J/∂z)
        dW1, dW2 = act.gradients(np.array((dz0, dz1)), xbar_a, ybar_a)
        act.W1 -= self._alpha * dW1
        act.W2 -= self._alpha * dW2

        # eqs. (19), (20): the shadow critic at [R(n), R_d(n)] tracks λ°(n)
        sc = self.shadow_critic
        lam, xbar_s, ybar_s = sc.forward(x)
        dW1, dW2 = sc.gradients(lam - np.array((t1, t2)), xbar_s, ybar_s)  # eq. (20): (λ − λ°) ∂λ/∂w
        sc.W1 -= self._beta * dW1
        sc.W2 -= self._beta * dW2

        self.n_updates += 1
        if self.n_updates % self._sync_every == 0:
            self.critic.copy_weights_from(sc)
        self.last_lam, self.last_lam_next = lam, lam_next
        self.last_lam_target = np.array((t1, t2))
        mw = self._max_weight
        if not (abs(t1) < mw and abs(t2) < mw):  # also catches NaN
            raise DivergenceError(f"critic target lambda°(n) (limit max_weight={mw})", [t1, t2])

    def _excite(self, u0: float, u1: float) -> tuple[float, float]:
        """The torque applied while learning: the request itself (the other designs add `excitation`)."""
        return u0, u1

    def _jacobians(self, v: float, w: float, v1: float, w1: float, u0: float, u1: float):
        """Ā(n), B̄(n) of eq. (11) as float tuples: the nominal model's at R(n) (IDHP: identified online)."""
        return self.model.jacobians_floats(v, w)

    def check_weights(self) -> None:
        """Raise DivergenceError if any weight is non-finite or larger than `max_weight`."""
        for name, net in (("action", self.action), ("shadow critic", self.shadow_critic)):
            if not net.weights_finite():
                raise DivergenceError(f"{name} weights", "non-finite")
            w = net.max_abs_weight()
            if w > self.config.max_weight:
                raise DivergenceError(f"{name} weight magnitude (limit max_weight={self.config.max_weight})", w)

    # --------------------------------------------------------------------------------- persistence
    def state_dict(self) -> dict[str, np.ndarray]:
        """Every array that defines the controller's learned state (weights and the sync phase)."""
        out = {}
        for name, net in (("action", self.action), ("shadow_critic", self.shadow_critic), ("critic", self.critic)):
            out[f"{name}.W1"] = net.W1.copy()
            out[f"{name}.W2"] = net.W2.copy()
        out["n_updates"] = np.array(self.n_updates, dtype=np.int64)
        return out

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Restore `state_dict` output; shapes must match this controller's networks."""
        for name, net in (("action", self.action), ("shadow_critic", self.shadow_critic), ("critic", self.critic)):
            for layer in ("W1", "W2"):
                key = f"{name}.{layer}"
                if key not in state:
                    raise ValueError(f"VNC state is missing {key!r}")
                arr = np.asarray(state[key], dtype=float)
                cur = getattr(net, layer)
                if arr.shape != cur.shape:
                    raise ValueError(
                        f"VNC state {key!r} has shape {arr.shape}, this controller needs {cur.shape} "
                        f"(hidden sizes differ?)"
                    )
                np.copyto(cur, arr)
        self.n_updates = int(state.get("n_updates", 0))
        self.reset()
