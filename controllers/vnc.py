"""The adaptive-critic velocity neuro-controller (VNC) of the paper, section 3.1 and Fig. 3, and its family: one
implementation for every design (DHP, HDP, GDHP, ADHDP, IDHP) and every option set (preview, memory, effort).

Three perceptrons (eqs. (2)-(6), `controllers.mlp`):

- the **action network** x(n) → [τ_l(n), τ_r(n)] (outputs × `torque_scale`), x(n) = [v, ω, v_d, ω_d] in the paper;
- the **shadow critic** at x(n), trained toward a target each step (eqs. (19), (20));
- the **critic**, a copy of the shadow critic refreshed every K steps, evaluated at x(n+1) (eq. (16));

and the **plant model**, ∂R(n+1)/∂R(n) = Ā(n) and ∂R(n+1)/∂u(n) = B̄(n): the nominal Lagrange model of eqs.
(7)-(11) (`controllers.nominal`), or for IDHP one identified online (`IdentifiedModel`).

**A design is a row of `DESIGN_TABLE`**, not a class: what the critic estimates, where ∂J/∂u comes from, its target,
its model, whether it excites. The paper's DHP, one learning step done when R(n+1) is known (at the next `act`):

    U(n)      = 0.25 (v − v_d)² + 0.25 (ω − ω_d)²                                         (12)
    ∂J/∂u(n)  = ∂U(n)/∂u(n) + η B̄ᵀ λ°(n+1) = η B̄ᵀ λ°(n+1)       (U does not depend on u)   (14)
    w_action ← w_action − α ∂J/∂u · ∂u/∂w_action
    λ°(n)     = ∂U/∂R(n) + η [Āᵀ λ°(n+1) + (∂u/∂R(n))ᵀ B̄ᵀ λ°(n+1)]                         (18)
    E(n)      = 0.5 Σ_s (λ_s(n) − λ°_s(n))²                                                  (19)
    w_shadow ← w_shadow − β (λ − λ°) ∂λ/∂w_shadow                                           (20)
    every K steps: critic ← shadow critic

The other designs (Prokhorov & Wunsch 1997; Zhou, van Kampen & Chu 2018 for IDHP), in the same notation:

- **HDP**: the critic estimates J, Ĵ(x). ∂J/∂u = ∂U/∂u + η B̄ᵀ ∂Ĵ/∂R(n+1) (∂Ĵ/∂s through the critic, eq. (6));
  target J°(n) = U(n) + η Ĵ(x(n+1)), error ½ (Ĵ(x(n)) − J°)².
- **GDHP**: one critic with outputs [Ĵ, λ], trained on J° and DHP's λ°, error ½ w (Ĵ − J°)² + ½ (1 − w) ‖λ − λ°‖²
  (w = `gdhp_weight`); ∂J/∂u as DHP's through the λ outputs.
- **ADHDP**: the critic is action-dependent, Q̂(x, u/τ_s); ∂J/∂u = ∂Q̂(x(n), u(n))/∂u(n) from the shadow critic —
  no plant model in the action update; target Q°(n) = U(n) + η Q̂(x(n+1), u⁺), u⁺ the action network's clipped
  answer at x(n+1).
- **IDHP**: DHP on Ā ≈ F, B̄ ≈ G of the incremental model R(n+1) − R(n) ≈ F (R(n) − R(n−1)) + G (u(n) − u(n−1)),
  identified by recursive least squares (`IdentifiedModel`): no Table-1 parameter at all.

Every design but DHP adds the white torque `excitation` while learning (persistent excitation).

**Options** (each off by default; then the step is the paper's, bit for bit):

- **preview**: the networks also see R_d(n+1), exogenous like R_d(n); the critic at n+1 sees the augmented
  state of n+1, [R(n+1), R_d(n+1), R_d(n+2)] (without preview, the paper's [R(n+1), R_d(n)]).
- **memory**: the state gains the leaky error integral z(n+1) = ρ z(n) + (R(n) − R_d(n)), an input of the networks
  and a λ component: ∂[R, z](n+1)/∂[R, z](n) = [[Ā, 0], [I, ρ I]], ∂[R, z](n+1)/∂u(n) = [B̄; 0]; U gains ½ q_z ‖z‖².
- **effort**: U gains ρ_u ‖u(n) − u(n−1)‖², so ∂U/∂u ≠ 0: ∂J/∂u gains 2 ρ_u Δu(n) and the target is eq. (17), whose
  (∂u/∂R)ᵀ ∂U/∂u term eq. (18) drops. u(n−1) exogenous by default (no term at an episode's first step); with
  `effort_state` a state p(n) (u(−1) = 0): an input (÷ τ_s) and a λ component λ_p, p(n+1) = u(n), so ∂J/∂u gains
  η λ_p(n+1); the critic outputs λ_p in units of `VNC._cp`.
- **utility_weights** (q_v, q_ω): U = ¼ (q_v (v − v_d)² + q_ω (ω − ω_d)²).
- **control_weight** ρ_c: U gains ρ_c ‖u(n)‖² (∂J/∂u gains 2 ρ_c u(n); eq. (17)'s (∂u/∂R)ᵀ ∂U/∂u term with it): near
  an operating point the task is then a linear-quadratic regulator with a torque penalty (`wmr_sim.studies.lq`).
- **error_rate_limit** e_max, **error_rate_relative** k: a learning step whose largest tracking error
  e = max(|R(n) − R_d(n)|, |R(n+1) − R_d|) is an outlier learns at f α and f β, f = min(1, e_max/e, k √m/e), m the
  running mean square of e as cut (`controllers.vnc_kernel.error_rate_factor`): the step after a jump of the command
  moves the weights no further than a step at the cap. The objective is eq. (12)'s; only the steps' sizes change.

With s = [R, z, p], g = ∂J/∂u, Q = diag(q_v, q_ω):

    U(n)     = ¼ (R − R_d)ᵀ Q (R − R_d) + ½ q_z ‖z(n)‖² + ρ_u ‖u(n) − u(n−1)‖² + ρ_c ‖u(n)‖²  (12) + options
    g        = ∂U/∂u + η B̄ᵀ λ_R(n+1) [+ η λ_p(n+1)]                                          (14) + options
    λ_R°(n)  = ½ Q (R(n) − R_d(n)) + η Āᵀ λ_R(n+1) + η λ_z(n+1) + (∂u/∂R(n))ᵀ g               (17)
    λ_z°(n)  = q_z z(n) + η ρ λ_z(n+1) + (∂u/∂z(n))ᵀ g                                         (17), memory
    λ_p°(n)  = −2 ρ_u (u(n) − p(n)) + (∂u/∂p(n))ᵀ g                                            (17), effort state

Departures from the paper (docs/design.md §2 and §6): the updates descend (w ← w − α ∂J/∂w: minimising J is the
stated goal; the paper writes "+"); R(n+1) fed to the critic is by default the *measured* state
(`critic_input="measured"`; the model's prediction is "predicted"); the action's outputs are torques in units of
`torque_scale`; the VNC clips its request at ±`torque_limit` and does not push an output already at the limit
further (no wind-up against a saturated motor).

Two implementations of the step (`VNCConfig.kernel`): by default one call of the numba kernel
`controllers.vnc_kernel` (the learning step, the forward pass, the clip, the weight check); `VNC._learn` is the
reference in numpy, which tests/test_vnc_core.py holds the kernel to for every design and option set. The
controller sees measurements and returns torques; it never imports MuJoCo.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from wmr_sim.controllers import vnc_kernel as K
from wmr_sim.controllers.identified import IdentifiedModel
from wmr_sim.controllers.mlp import MLP
from wmr_sim.controllers.nominal import NominalModel
from wmr_sim.controllers.protocols import DivergenceError
from wmr_sim.controllers.vnc_buffers import Buffers, pack_params, views
from wmr_sim.controllers.vnc_config import DESIGN_TABLE, DESIGNS, Design, DesignName, VNCConfig

__all__ = [
    "DESIGN_TABLE",
    "DESIGNS",
    "Buffers",
    "Design",
    "DesignName",
    "DivergenceError",
    "IdentifiedModel",
    "VNC",
    "VNCConfig",
    "action_gradient",
    "critic_target",
    "excite",
    "make_vnc",
    "pack_params",
    "utility",
    "views",
]

_WEIGHT_CHECK_EVERY = K.WEIGHT_CHECK_EVERY


# ------------------------------------------------------------------------- the paper's equations on arrays
def utility(R, R_d, q=(1.0, 1.0)) -> float:
    """Eq. (12): U(n) = 0.25 (v − v_d)² + 0.25 (ω − ω_d)²; with `VNCConfig.utility_weights` q = (q_v, q_ω),
    ¼ (q_v (v − v_d)² + q_ω (ω − ω_d)²)."""
    e0, e1 = R[0] - R_d[0], R[1] - R_d[1]
    return float(0.25 * (e0 * (q[0] * e0) + e1 * (q[1] * e1)))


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
        e: R(n) − R_d(n), so that ∂U/∂R = 0.5 e (eq. (12)); with utility weights Q (R(n) − R_d(n)).
        lam_next: λ°(n+1), the critic's output.
        Abar, Bbar: the model Jacobians of eq. (11).
        du_dR: (K, S) ∂u_k(n)/∂R_s(n), the action network's Jacobian (eq. (6)) in torque units.
    """
    return 0.5 * e + eta * (Abar.T @ lam_next + du_dR.T @ (Bbar.T @ lam_next))


def excite(noise: np.random.Generator, sd: float, lim: float, u0: float, u1: float) -> tuple[float, float]:
    """The torques (u0, u1) with white noise of standard deviation `sd` added (`VNCConfig.excitation`), clipped at
    ±`lim`; the request itself when `sd` is 0 (no draw)."""
    if sd <= 0.0:
        return u0, u1
    n0, n1 = noise.normal(0.0, sd, 2)
    return min(max(u0 + n0, -lim), lim), min(max(u1 + n1, -lim), lim)


# ------------------------------------------------------------------------------------- the controller
class Transition(NamedTuple):
    """The reference step's held transition n → n+1: what was seen and done at n."""

    R: tuple[float, float]
    Rd: tuple[float, float]
    Rn: tuple[float, float]
    """R_d(n+1) (preview; R_d(n) held without it)."""
    z: np.ndarray
    u: tuple[float, float]
    """u(n) as applied (after the clip and any excitation)."""
    u_prev: tuple[float, float] | None
    """u(n−1); None at an episode's first step when it is exogenous."""
    x: np.ndarray
    """The networks' inputs at n (scaled)."""
    xbar: np.ndarray
    ybar: np.ndarray
    """The action network's x̄, ȳ at n (eq. (2))."""


class VNC:
    """The adaptive-critic velocity neuro-controller (Fig. 3) of the design and options `config` names (module
    docstring). Call `act` once per sampling period.

    Args:
        config: the settings.
        model: the nominal plant model (eqs. (7)-(11)) with Δ equal to the plant's sampling period.
        rng: numpy Generator for the initial weights (action, shadow critic, in that order), then the excitation's
            generator (every design but DHP).
    """

    N_OUT = 2

    def __init__(self, config: VNCConfig, *, model: NominalModel, rng: np.random.Generator) -> None:
        self.config, self.model = config, model
        self.design = d = DESIGN_TABLE[config.design]
        self._pv, self._mem = bool(config.preview), bool(config.memory)
        self._eff = config.effort > 0.0 and config.effort_state  # u(n−1) a state: an input and a λ component
        self.N_IN = 4 + 2 * self._pv + 2 * self._mem + 2 * self._eff
        self._nst = 2 + 2 * self._mem + 2 * self._eff
        """The state's size, s = [R, z, p]."""
        self._quad = config.critic_features == "quadratic"
        self.CRITIC_IN = self.N_IN + 2 * (d.code == K.ADHDP) + (3 + 7 * (d.code == K.ADHDP)) * self._quad
        self.CRITIC_OUT = {K.DHP: self._nst, K.HDP: 1, K.GDHP: 1 + self._nst, K.ADHDP: 1}[d.code]
        kw = dict(rng=rng, a=config.a, b=config.b, c=config.c, init=config.init_range)
        self.action = MLP(self.N_IN, config.hidden_action, self.N_OUT, **kw)
        ci = config.critic_init_range
        self.shadow_critic = MLP(self.CRITIC_IN, config.hidden_critic, self.CRITIC_OUT, **{**kw, "init": ci})
        self.critic = MLP(self.CRITIC_IN, config.hidden_critic, self.CRITIC_OUT, **{**kw, "init": 0.0})
        self.critic.copy_weights_from(self.shadow_critic)
        self._noise = np.random.default_rng(rng.integers(2**63)) if d.excited else None
        """The excitation's generator, drawn after the initial weights (seeds stay reproducible)."""
        self.identified = (
            IdentifiedModel(config.rls_forgetting, config.rls_covariance) if d.model == "identified" else None
        )
        """IDHP's `IdentifiedModel` (None for the other designs)."""
        self.learning = config.learning
        self.n_updates = 0
        """Learning steps taken so far (the critic syncs when it is a multiple of K)."""
        # plain-float copies of the settings the reference step reads
        self._ts, self._lim, self._eta = config.torque_scale, config.torque_limit, config.eta
        self._alpha, self._beta = config.alpha, config.beta
        self._max_weight, self._predicted = config.max_weight, config.critic_input == "predicted"
        self._rho, self._qz, self._rho_u = config.memory_leak, config.memory_weight, config.effort
        self._rho_c = config.control_weight
        self._precondition = config.precondition if config.design != "adhdp" else 0.0
        self._q = np.array(config.utility_weights, dtype=float)
        self._err_limit = config.error_rate_limit > 0.0 or config.error_rate_relative > 0.0
        xs = np.array(config.input_scale, dtype=float)
        scales = [*xs]
        if self._pv:
            scales += [xs[2], xs[3]]
        if self._mem:
            scales += [config.memory_scale] * 2
        if self._eff:
            scales += [1.0 / config.torque_scale] * 2
        self._xs = np.array(scales)
        """The networks' input scales: R and R_d as `input_scale`, R_d(n+1) as R_d, z × `memory_scale`, u(n−1) in
        units of `torque_scale`."""
        self._zcol = 4 + 2 * self._pv
        self._pcol = self._zcol + 2 * self._mem
        self._states = np.array(
            [0, 1] + [self._zcol, self._zcol + 1] * self._mem + [self._pcol, self._pcol + 1] * self._eff
        )
        """The inputs that are the state s (the others, R_d(n) and R_d(n+1), are exogenous)."""
        self._plam = 2 + 2 * self._mem  # λ_p's place in λ
        _, b = model.jacobians_floats(0.0, 0.0)
        self._cp = max(2.0 * config.effort * config.torque_scale, max(abs(x) for x in b))
        """λ_p's unit: the critic outputs λ_p / this. λ_p°(n) = ∂U/∂p + (∂u/∂p)ᵀ g is of the size of g = ∂J/∂u ~
        η B̄ᵀλ_R, so the unit is the nominal B̄'s largest entry (the torque's effect on R in one step; a scale only:
        IDHP's learning never uses it), or ∂U/∂p's 2 ρ_u τ_s if larger. In units of 1 the critic's random initial
        outputs would swamp η B̄ᵀλ_R in ∂J/∂u; in units of 2 ρ_u τ_s its targets were large and it diverged."""
        self._lam_scale = np.ones(self._nst)
        if self._eff and d.code in (K.DHP, K.GDHP):
            self._lam_scale[self._plam : self._plam + 2] = self._cp
        self._compiled = config.kernel == "compiled"
        self._jac: tuple | None = None
        """The reference step's fixed Ā, B̄ (IDHP's identified ones, or `use_linear_model`'s); None: the nominal
        model's at R(n)."""
        self._plain = self._compiled and not self._pv and self.identified is None and self._noise is None
        """The compiled step needs nothing of Python around it (no preview, identification or excitation)."""
        shapes = (self.N_IN, config.hidden_action, self.CRITIC_IN, config.hidden_critic, self.CRITIC_OUT)
        S = pack_params(config, model, code=d.code, xs=self._xs, cp=self._cp, shapes=shapes)
        nets = (self.action, self.shadow_critic, self.critic)
        W = np.concatenate([m.ravel() for net in nets for m in (net.W1, net.W2)])
        self._bind(Buffers(W, S))
        self.reset()

    def _bind(self, buf: Buffers) -> None:
        """Work on these arrays from now on: the networks' matrices and the step's blocks become views of them (a
        batch binds its members to rows of its own, `wmr_sim.tasks.batched`)."""
        self._buf = buf
        Wa1, Wa2, Ws1, Ws2, Wc1, Wc2, self._prm, self._mem_buf, self._diag, _ = views(*buf)
        self.action.W1, self.action.W2 = Wa1, Wa2
        self.shadow_critic.W1, self.shadow_critic.W2 = Ws1, Ws2
        self.critic.W1, self.critic.W2 = Wc1, Wc2
        self._out = self._diag[K.D_OUT : K.D_OUT + 2]
        """The torques of the last step (a view of `diag`)."""

    def __setstate__(self, state: dict) -> None:
        """Unpickled or deep-copied: the views made again on the copied arrays (numpy copies a view on its own)."""
        self.__dict__.update(state)
        self._bind(self._buf)

    def reset(self) -> None:
        """Start a new episode: forget the previous transition and the controller's memory (the weights are kept)."""
        self._held = False
        """Whether a transition waits for its learning step."""
        self._prev: Transition | None = None
        self._next: tuple[float, float] | None = None
        self._mem_buf[: K.T_R] = 0.0
        self._z = np.zeros(2)
        """z(n), the error integral (memory), of the reference step."""
        self._u_prev = (0.0, 0.0) if self._eff else None
        """u(n−1) of the reference step: 0 at an episode's start as a state, None (no term) when exogenous."""
        if self.identified is not None:
            self.identified.reset()

    # the last learning step's signals (the Rerun recording reads them): views of one buffer, which the compiled
    # step writes in place; reading one returns a copy, so a stored value never changes
    @property
    def last_utility(self) -> float:
        """U(n) of the last learning step, eq. (12)."""
        return float(self._diag[K.D_U])

    @property
    def last_lam(self) -> np.ndarray:
        """λ(n): the shadow critic's λ output in the last learning step (HDP: ∂Ĵ/∂R(n+1); ADHDP: ∂Q̂/∂u(n))."""
        return self._diag[K.D_LAM : K.D_LAM + 2].copy()

    @property
    def last_lam_target(self) -> np.ndarray:
        """λ°(n): the critic target of eq. (17) in the last learning step (HDP, ADHDP: (J°, Ĵ))."""
        return self._diag[K.D_TARGET : K.D_TARGET + 2].copy()

    @property
    def last_lam_next(self) -> np.ndarray:
        """λ°(n+1): the critic's λ at the next state in the last learning step."""
        return self._diag[K.D_LAM_NEXT : K.D_LAM_NEXT + 2].copy()

    @property
    def wants_preview(self) -> bool:
        """Whether the episode should pass the coming commands (`set_preview`) before each `act`."""
        return self._pv

    def set_preview(self, commands) -> None:
        """The commands known ahead, R_d(n+1), … (only the first is used); none: R_d(n) is held."""
        c = np.asarray(commands, dtype=float).reshape(-1, 2)
        self._next = (float(c[0, 0]), float(c[0, 1])) if len(c) else None

    @property
    def z(self) -> np.ndarray:
        """The present error integral z(n) (memory)."""
        if self._compiled:
            return self._mem_buf[K.M_Z : K.M_Z + 2].copy()
        return self._z.copy()

    @property
    def rls_steps(self) -> int:
        """IDHP: the least-squares updates so far."""
        return self.identified.steps if self.identified is not None else 0

    # -------------------------------------------------------------------------------------- acting
    def act(self, R, R_d) -> np.ndarray:
        """Wheel torques (τ_l, τ_r) [N m] for the measured R(n) = (v, ω) and the command R_d(n) = (v_d, ω_d) (and
        R_d(n+1) from `set_preview` with preview).

        With learning on, first completes the learning step of the previous period (now that R(n) is known, it is
        that step's R(n+1)); every design but DHP then adds `excitation` (stored as the transition's u(n)).
        """
        v, w, vd, wd = float(R[0]), float(R[1]), float(R_d[0]), float(R_d[1])
        if self._plain:  # the paper's DHP, compiled: the kernel alone (the control step runs millions of times)
            self._act_compiled(v, w, vd, wd, vd, wd, self.learning and self._held)
            return self._out.copy()
        nv, nw = self._next if (self._pv and self._next is not None) else (vd, wd)
        self._next = None
        learn_prev = self.learning and self._held
        if learn_prev and self.identified is not None:
            learn_prev = self._identify(v, w)
        if self._compiled:
            self._act_compiled(v, w, vd, wd, nv, nw, learn_prev)
        else:
            self._act_reference(v, w, vd, wd, (nv, nw), learn_prev)
        if self.learning and self.excites:
            self._excite()
        return self._out.copy()

    @property
    def excites(self) -> bool:
        """Whether it adds `VNCConfig.excitation` to its torques while learning (its design excites, and the
        excitation is not 0)."""
        return self._noise is not None and self.config.excitation > 0.0

    def _identify(self, v: float, w: float) -> bool:
        """IDHP: the least-squares step for the held transition, R(n+1) = (v, ω), and its F, G for this learning
        step; returns whether the networks learn now (not during the warm-up, when the step only identifies)."""
        warm = not self.identified.ready
        if self._compiled:
            m = self._mem_buf
            jac = self.identified.observe(m[K.T_R], m[K.T_R + 1], m[K.T_U], m[K.T_U + 1], v, w)
            self._prm[K.P_USE_JAC] = 1.0
            self._prm[K.P_JAC : K.P_JAC + 8] = (*jac[0], *jac[1])
        else:
            p = self._prev
            self._jac = self.identified.observe(p.R[0], p.R[1], p.u[0], p.u[1], v, w)
        return not warm

    def _excite(self) -> None:
        """The excitation added to the torques just computed, stored as the held transition's u(n) and as u(n−1)."""
        d = self._diag
        u0, u1 = excite(self._noise, self.config.excitation, self._lim, float(d[K.D_OUT]), float(d[K.D_OUT + 1]))
        d[K.D_OUT], d[K.D_OUT + 1] = u0, u1
        if self._compiled:
            m = self._mem_buf
            m[K.T_U], m[K.T_U + 1] = u0, u1
            m[K.M_UP], m[K.M_UP + 1] = u0, u1
        else:
            self._prev = self._prev._replace(u=(u0, u1))
            self._u_prev = (u0, u1)

    def _act_compiled(self, v, w, vd, wd, nv, nw, learn_prev: bool) -> None:
        """`act` (with the learning step) as one call of `controllers.vnc_kernel.step`."""
        learning, n = self.learning, self.n_updates
        buf = self._buf
        st = K.step(buf.W, buf.S, v, w, vd, wd, nv, nw, learn_prev | (learning << 1), n)  # LEARN_PREV | LEARNING
        n1 = n + 1 if learn_prev else n
        if st:
            self._raise(st, n1)
        self.n_updates = n1
        if learning:
            self._held = True

    def divergence(self, status: int) -> DivergenceError:
        """The `DivergenceError` a kernel status stands for (the failure's values from `diag`), as the reference
        raises it; a failed weight check names the network and the quantity (`check_weights`)."""
        d, fail = self.design, self._diag[K.D_FAIL :]
        if status == K.BAD_LAMBDA_NEXT:
            n = 1 + self._nst if d.code == K.HDP else self.CRITIC_OUT
            return DivergenceError(d.output_failure, [float(x) for x in fail[:n]])
        if status == K.BAD_TARGET:
            name = f"{d.target_failure} (limit max_weight={self._max_weight})"
            return DivergenceError(name, [float(x) for x in fail[: self.CRITIC_OUT]])
        if status == K.BAD_TORQUE:
            return DivergenceError("torque u(n)", [float(x) for x in fail[:2]])
        try:
            self.check_weights()
        except DivergenceError as exc:
            return exc
        raise AssertionError(f"the compiled step returned status {status} but the weights check passes")

    def _raise(self, status: int, n1: int) -> None:
        """Raise the kernel status's `DivergenceError`, n_updates as the reference leaves it."""
        if status != K.BAD_LAMBDA_NEXT:
            self.n_updates = n1  # the learning step completed before the other failures
        raise self.divergence(status)

    def _torques(self, z) -> tuple[float, float]:
        """The action network's outputs z as the torques requested: × torque_scale, checked, clipped at the limit."""
        ts, lim = self._ts, self._lim
        u0, u1 = ts * float(z[0]), ts * float(z[1])
        if not (math.isfinite(u0) and math.isfinite(u1)):
            raise DivergenceError("torque u(n)", [u0, u1])
        return min(max(u0, -lim), lim), min(max(u1, -lim), lim)

    # ---------------------------------------------------------------------------- the reference step
    def _inputs(self, v, w, vd, wd, nxt, z, up=None) -> np.ndarray:
        """The networks' inputs [v, ω, v_d, ω_d, (R_d(n+1)), (z), (u(n−1))], scaled."""
        x = [v, w, vd, wd]
        if self._pv:
            x += [nxt[0], nxt[1]]
        if self._mem:
            x += [float(z[0]), float(z[1])]
        if self._eff:
            x += [float(up[0]), float(up[1])]
        return np.array(x) * self._xs

    def critic_inputs(self, x: np.ndarray, e, u=None) -> np.ndarray:
        """The critics' inputs: the networks' `x`, ADHDP's u/τ_s, then the error e's products e_v², e_ω², e_v e_ω
        (`critic_features` "quadratic")."""
        parts = [x]
        adhdp = self.design.code == K.ADHDP
        if adhdp:
            a = np.asarray(u, dtype=float) / self._ts
            parts.append(a)
        if self._quad:
            parts.append(np.array((e[0] * e[0], e[1] * e[1], e[0] * e[1])))
            if adhdp:  # and the products with u/τ_s: Q is quadratic in (e, u)
                parts.append(
                    np.array((a[0] ** 2, a[1] ** 2, a[0] * a[1], e[0] * a[0], e[0] * a[1], e[1] * a[0], e[1] * a[1]))
                )
        return np.concatenate(parts) if len(parts) > 1 else x

    def _act_reference(self, v, w, vd, wd, nxt, learn_prev: bool) -> None:
        """`act` in numpy: the learning step (`_learn`), the forward pass, the clip, the periodic weight check."""
        _, sync, check = K.schedule(self._prm, self.n_updates, learn_prev, self.learning, _WEIGHT_CHECK_EVERY)
        if learn_prev:
            self._learn(v, w, vd, wd, nxt, sync)
        x = self._inputs(v, w, vd, wd, nxt, self._z, self._u_prev)
        zo, xbar, ybar = self.action.forward(x)
        u0, u1 = self._torques(zo)
        if self.learning:
            if check:
                self.check_weights()
            self._prev = Transition((v, w), (vd, wd), nxt, self._z.copy(), (u0, u1), self._u_prev, x, xbar, ybar)
            self._held = True
        if self._mem:  # z(n+1) = ρ z(n) + (R(n) − R_d(n))
            self._z = self._rho * self._z + np.array((v - vd, w - wd))
        self._u_prev = (u0, u1)
        self._diag[K.D_OUT], self._diag[K.D_OUT + 1] = u0, u1

    def _model_jacobians(self, v: float, w: float):
        """Ā(n), B̄(n) of eq. (11) as float tuples: the nominal model's at R(n), IDHP's identified ones, or the
        fixed ones of `use_linear_model`."""
        if self._jac is not None:
            return self._jac
        return self.model.jacobians_floats(v, w)

    def critic_outputs(self, R, R_d, u=None) -> np.ndarray:
        """The shadow critic at the state R = (v, ω) and command R_d, in physical units: DHP's and IDHP's λ = ∂J/∂R,
        HDP's [Ĵ], GDHP's [Ĵ, λ], ADHDP's [Q̂(R, R_d, u)] (`u` the torques, N m: ADHDP only). For a controller
        without preview, memory or the effort state (their inputs are the controller's memory)."""
        if self._pv or self._mem or self._eff:
            raise ValueError("critic_outputs: only without preview, memory or the effort state")
        x = np.array((R[0], R[1], R_d[0], R_d[1]), dtype=float) * self._xs
        code = self.design.code
        if code == K.ADHDP and u is None:
            raise ValueError("critic_outputs: ADHDP's critic Q̂(R, R_d, u) needs the torques u")
        x = self.critic_inputs(x, (R[0] - R_d[0], R[1] - R_d[1]), u)
        out = self.shadow_critic.forward(x)[0].copy()
        if code == K.DHP:
            out = out * self._lam_scale
        elif code == K.GDHP:
            out[1:] = out[1:] * self._lam_scale
        return out

    def use_linear_model(self, Abar, Bbar) -> None:
        """Learn on the fixed linear model R(n+1) = Ā R(n) + B̄ u(n) (+ const) from now on — Ā, B̄ (2 × 2) in place of
        eq. (11)'s Jacobians at R(n) — as when the plant is the nominal model linearised at one operating point
        (the linear-quadratic check, `wmr_sim.studies.lq`). Not for IDHP, which identifies its own."""
        if self.identified is not None:
            raise ValueError("use_linear_model: IDHP identifies its model; give its plant instead")
        A, B = np.asarray(Abar, dtype=float), np.asarray(Bbar, dtype=float)
        if A.shape != (2, 2) or B.shape != (2, 2) or not (np.isfinite(A).all() and np.isfinite(B).all()):
            raise ValueError(f"use_linear_model: Ā and B̄ must be finite 2 × 2 arrays, got {A!r}, {B!r}")
        self._jac = (tuple(float(x) for x in A.ravel()), tuple(float(x) for x in B.ravel()))
        self._prm[K.P_USE_JAC] = 1.0
        self._prm[K.P_JAC : K.P_JAC + 8] = (*self._jac[0], *self._jac[1])

    def _next_and_its_error(self, v1: float, w1: float, vd1: float, wd1: float):
        """For the held transition and R(n+1) = (v1, ω1) measured: the R(n+1) the critic sees (eq. (10)'s prediction
        with critic_input "predicted") and its tracking error against the command the critic at n+1 sees (R_d(n+1)
        with preview, R_d(n) without)."""
        p = self._prev
        if self._predicted:  # eq. (10) instead of the measurement
            (v1, w1), _, _ = self.model.predict_floats(p.R[0], p.R[1], p.u[0], p.u[1])
        vd, wd = (vd1, wd1) if self._pv else p.Rd
        return v1, w1, (v1 - vd, w1 - wd)

    def learning_signals(self, v1: float, w1: float, vd1: float, wd1: float, nxt1):
        """For the held transition and R(n+1) = (v1, ω1), R_d(n+1), R_d(n+2): U(n), λ(n+1) (physical units: DHP's
        critic outputs, GDHP's λ outputs, HDP's ∂Ĵ/∂s(n+1); ADHDP: ∂Q̂/∂u(n)), g = ∂J/∂u and the critic's target:
        DHP [λ_R°, λ_z°, λ_p°] (eq. (17), the blocks its options have), HDP and ADHDP [J°(n)], GDHP [J°, λ°].
        Nothing is updated.

        DHP reads top to bottom as the paper's step: eq. (12), the critic at n+1 (eq. (16)), eq. (14), eq. (18)
        (eq. (17) when ∂U/∂u ≠ 0); the options' terms and the other designs' exits are helpers."""
        p, eta, code = self._prev, self._eta, self.design.code
        v1, w1, ec = self._next_and_its_error(v1, w1, vd1, wd1)
        e = np.array((p.R[0] - p.Rd[0], p.R[1] - p.Rd[1]))
        du = np.zeros(2) if p.u_prev is None else np.array((p.u[0] - p.u_prev[0], p.u[1] - p.u_prev[1]))
        U = self._utility(du)  # eq. (12) (+ the options' terms)
        x_c = self._next_inputs(v1, w1, vd1, wd1, nxt1, e)  # x(n+1)
        if code == K.ADHDP:  # no model: g = ∂Q̂(n)/∂u(n), target Q°(n)
            return self._adhdp_signals(U, x_c, ec, e)
        A, B = (np.array(m).reshape(2, 2) for m in self._model_jacobians(*p.R))  # Ā(n), B̄(n), eq. (11)
        J1, lam_next = self._critic_at_next(x_c, ec)  # λ(n+1), eq. (16) (HDP, GDHP: and Ĵ(n+1))
        lR = lam_next[:2]
        g_opt = self._option_gradient(du, lam_next)  # ∂U/∂u (+ η λ_p(n+1)); None without those options
        g = action_gradient(lR, B, eta)  # eq. (14)
        if g_opt is not None:
            g = g + g_opt
        tJ = U + eta * J1  # HDP's and GDHP's J°(n)
        if code == K.HDP:
            return U, lam_next, g, np.array((tJ,))
        D = self._action_jacobian()  # ∂u(n)/∂(unscaled inputs), eq. (6)
        target = critic_target(self._q * e, lR, A, B, D[:, 0:2], eta)  # eq. (18)
        if g_opt is not None:  # eq. (17): + (∂u/∂R)ᵀ (∂U/∂u + η λ_p(n+1))
            target = target + D[:, 0:2].T @ g_opt
        target = self._state_targets(target, lam_next, g, D, du)  # memory's λ_z°, the effort state's λ_p°
        if code == K.GDHP:
            target = np.concatenate([(tJ,), target])
        return U, lam_next, g, target

    def _utility(self, du: np.ndarray) -> float:
        """U(n) of the held transition, eq. (12) with `utility_weights`, and the options' terms: + ρ_u ‖u(n) − u(n−1)‖²
        (Δu = `du`) + ρ_c ‖u(n)‖² + ½ q_z ‖z(n)‖² (module docstring)."""
        p = self._prev
        U = utility(p.R, p.Rd, self._q) + self._rho_u * float(du @ du)
        if self._rho_c:
            U += self._rho_c * (p.u[0] * p.u[0] + p.u[1] * p.u[1])
        if self._mem:
            U += 0.5 * self._qz * float(p.z @ p.z)
        return U

    def _next_inputs(self, v1: float, w1: float, vd1: float, wd1: float, nxt1, e: np.ndarray) -> np.ndarray:
        """x(n+1), the networks' inputs at n+1 (the critic's, before `critic_inputs`): the augmented state [R(n+1),
        R_d(n+1), R_d(n+2)] with preview, the paper's [R(n+1), R_d(n)] without; z(n+1) = ρ z(n) + e(n); u(n) is
        the next step's u(n+1 − 1)."""
        p = self._prev
        z1 = self._rho * p.z + e
        if self._pv:
            return self._inputs(v1, w1, vd1, wd1, nxt1, z1, p.u)
        return self._inputs(v1, w1, p.Rd[0], p.Rd[1], None, z1, p.u)

    def _critic_at_next(self, x_c: np.ndarray, ec) -> tuple[float, np.ndarray]:
        """The critic at n+1, eq. (16): (Ĵ(n+1), λ(n+1)) with λ in physical units — DHP's outputs, GDHP's last ones
        (its first is Ĵ), HDP's ∂Ĵ/∂s(n+1) (`_hdp_lambda`); a non-finite one raises DivergenceError."""
        code, name = self.design.code, self.design.output_failure
        out1, _, ybar_c = self.critic.forward(self.critic_inputs(x_c, ec))
        J1 = float(out1[0])
        if code == K.HDP:
            lam_next = self._hdp_lambda(ybar_c, ec)
            if not (np.isfinite(J1) and np.isfinite(lam_next).all()):
                raise DivergenceError(name, [J1, *(float(q) for q in lam_next)])
            return J1, lam_next
        if not np.isfinite(out1).all():
            raise DivergenceError(name, [float(q) for q in out1])
        return J1, (out1[1:] if code == K.GDHP else out1) * self._lam_scale

    def _hdp_lambda(self, ybar_c: np.ndarray, ec) -> np.ndarray:
        """HDP's λ(n+1) = ∂Ĵ/∂s(n+1) through the critic (eq. (6)) at its ȳ, per unscaled input, and through the
        quadratic features ∂(e_v², e_ω², e_v e_ω)/∂R (`critic_features`)."""
        jin = self.critic.input_jacobian(ybar_c)[0]
        lam_next = jin[self._states] * self._xs[self._states]
        if self._quad:
            f = self.N_IN
            lam_next[0] += 2.0 * ec[0] * jin[f] + ec[1] * jin[f + 2]
            lam_next[1] += 2.0 * ec[1] * jin[f + 1] + ec[0] * jin[f + 2]
        return lam_next

    def _adhdp_signals(self, U: float, x_c: np.ndarray, ec, e: np.ndarray):
        """ADHDP's `learning_signals`: Q̂(n+1) at u⁺, the action network's (clipped) answer at n+1; g = ∂Q̂(x(n),
        u(n))/∂u(n) from the shadow critic (no model; through the products with u/τ_s too); target Q°(n) = U(n) +
        η Q̂(n+1)."""
        p, ts = self._prev, self._ts
        za1, _, _ = self.action.forward(x_c)
        up = np.clip(ts * za1, -self._lim, self._lim)
        Q1 = float(self.critic.forward(self.critic_inputs(x_c, ec, up))[0][0])
        if not np.isfinite(Q1):
            raise DivergenceError(self.design.output_failure, [Q1])
        _, _, ybar_s = self.shadow_critic.forward(self.critic_inputs(p.x, e, p.u))
        jin = self.shadow_critic.input_jacobian(ybar_s)[0]  # ∂Q̂/∂(u/τ_s) in columns N_IN, N_IN + 1
        dq = np.array((float(jin[self.N_IN]), float(jin[self.N_IN + 1])))
        if self._quad:  # and through the products with u/τ_s
            j, a0, a1 = jin[self.N_IN + 5 :], p.u[0] / ts, p.u[1] / ts
            dq = dq + np.array(
                (
                    2.0 * a0 * j[0] + a1 * j[2] + e[0] * j[3] + e[1] * j[5],
                    2.0 * a1 * j[1] + a0 * j[2] + e[0] * j[4] + e[1] * j[6],
                )
            )
        g = dq / ts
        return U, g, g, np.array((U + self._eta * Q1,))

    def _option_gradient(self, du: np.ndarray, lam_next: np.ndarray) -> np.ndarray | None:
        """The options' terms of eq. (14)'s ∂J/∂u: ∂U/∂u = 2 ρ_u Δu(n) + 2 ρ_c u(n) (effort, control weight) and,
        with the effort state, η λ_p(n+1) (u(n) is the state p(n+1)); None when no option adds one."""
        if not (self._rho_u or self._rho_c or self._eff):
            return None
        out = 2.0 * self._rho_u * du + 2.0 * self._rho_c * np.array(self._prev.u)
        if self._eff:
            out = out + self._eta * lam_next[self._plam : self._plam + 2]
        return out

    def _action_jacobian(self) -> np.ndarray:
        """∂u(n)/∂(unscaled inputs), eq. (6) at the held ȳ, in torque units; with clipped_jacobian zero in the row of
        a motor at its limit (its torque does not follow the state)."""
        p = self._prev
        D = self._ts * self.action.input_jacobian(p.ybar) * self._xs[None, :]
        if self.config.clipped_jacobian:
            D = D * (np.abs(np.asarray(p.u)) < self._lim)[:, None]
        return D

    def _state_targets(self, target: np.ndarray, lam_next: np.ndarray, g: np.ndarray, D: np.ndarray, du) -> np.ndarray:
        """The options' blocks of eq. (17) after λ_R°: with memory λ_R° gains η λ_z(n+1) and λ_z°(n) = q_z z(n) +
        η ρ λ_z(n+1) + (∂u/∂z)ᵀ g; with the effort state λ_p°(n) = −2 ρ_u (u(n) − p(n)) + (∂u/∂p)ᵀ g."""
        eta = self._eta
        if self._mem:
            lz = lam_next[2:4]
            target = target + eta * lz
            tz = self._qz * self._prev.z + eta * self._rho * lz + D[:, self._zcol : self._zcol + 2].T @ g
            target = np.concatenate([target, tz])
        if self._eff:
            tp = -2.0 * self._rho_u * du + D[:, self._pcol : self._pcol + 2].T @ g
            target = np.concatenate([target, tp])
        return target

    def _learn(self, v1: float, w1: float, vd1: float, wd1: float, nxt1, sync: bool = False) -> None:
        """One learning step for the held transition (module docstring), R(n+1) = (v1, ω1) measured, R_d(n+1) =
        (vd1, wd1) and R_d(n+2) = nxt1 known now: the action descends g through eqs. (4), (5) (`_action_step`), the
        shadow critic its error (eqs. (19), (20)), and the critic copies it when `sync` (every K steps,
        `controllers.vnc_kernel.schedule`)."""
        p = self._prev
        U, lam_next, g, target = self.learning_signals(v1, w1, vd1, wd1, nxt1)
        dz = self._action_step(g)
        act = self.action
        dW1, dW2 = act.gradients(dz, p.xbar, p.ybar)
        rg = 1.0  # the factor of this step's α and β (the error rate limits)
        if self._err_limit:
            _, _, ec = self._next_and_its_error(v1, w1, vd1, wd1)
            rg = K.error_rate_factor(p.R[0] - p.Rd[0], p.R[1] - p.Rd[1], *ec, self._prm)
        alpha = rg * self._alpha * self._prm[K.P_ARATE]  # `controllers.vnc_kernel.schedule` wrote its factor
        act.W1 -= alpha * dW1
        act.W2 -= alpha * dW2
        sc = self.shadow_critic
        x = self.critic_inputs(p.x, (p.R[0] - p.Rd[0], p.R[1] - p.Rd[1]), p.u)
        out, xbar_s, ybar_s = sc.forward(x)
        dW1, dW2 = sc.gradients(self._critic_error(out, target), xbar_s, ybar_s)  # eq. (20)
        sc.W1 -= rg * self._beta * dW1
        sc.W2 -= rg * self._beta * dW2
        self.n_updates += 1
        if sync:  # critic ← shadow critic
            self.critic.copy_weights_from(sc)
        self._record(U, out, target, lam_next)
        mw = self._max_weight
        if not (np.abs(target) < mw).all():
            raise DivergenceError(f"{self.design.target_failure} (limit max_weight={mw})", [float(t) for t in target])

    def _action_step(self, g: np.ndarray) -> np.ndarray:
        """The action network's output gradient τ_s g of eq. (14), with the options: the preconditioner M
        (`precondition`, its power as `controllers.vnc_kernel.schedule` wrote it), the step limit
        (`action_step_limit`); then no push beyond a saturated motor."""
        p, dz = self._prev, self._ts * g
        if self._precondition:  # M ∂J/∂u (VNCConfig.precondition)
            (_, _, _, _), (b11, b12, b21, b22) = self._model_jacobians(*p.R)
            m11, m12, m21, m22 = K.input_gain_preconditioner(b11, b12, b21, b22, self._prm[K.P_PRECOND])
            dz = np.array((m11 * dz[0] + m12 * dz[1], m21 * dz[0] + m22 * dz[1]))
        if self.config.action_step_limit:
            dz = np.array(K.limit_step(float(dz[0]), float(dz[1]), self._prm))
        (u0, u1), lim = p.u, self._lim
        if (u0 >= lim and dz[0] < 0.0) or (u0 <= -lim and dz[0] > 0.0):
            dz[0] = 0.0
        if (u1 >= lim and dz[1] < 0.0) or (u1 <= -lim and dz[1] > 0.0):
            dz[1] = 0.0
        return dz

    def _critic_error(self, out: np.ndarray, target: np.ndarray) -> np.ndarray:
        """∂E/∂(outputs) of eq. (19) at the shadow critic's outputs `out`, in output units (λ_p in units of `_cp`):
        DHP's λ − λ°, GDHP's w (Ĵ − J°) and (1 − w) (λ − λ°), the scalar critics' Ĵ − J°."""
        code = self.design.code
        if code == K.DHP:
            return out - target / self._lam_scale
        if code == K.GDHP:
            wJ = self.config.gdhp_weight
            return np.concatenate([(wJ * (out[0] - target[0]),), (1.0 - wJ) * (out[1:] - target[1:] / self._lam_scale)])
        return out - target

    def _record(self, U: float, out: np.ndarray, target: np.ndarray, lam_next: np.ndarray) -> None:
        """The learning step's signals into `diag` (`last_utility`, `last_lam`, …): U(n), λ(n), λ°(n), λ(n+1); the
        scalar critics show the action's gradient signal as λ(n) and λ(n+1), and (J°, Ĵ) as the "target"."""
        d, code = self._diag, self.design.code
        d[K.D_U] = U
        if code == K.DHP:
            d[K.D_LAM : K.D_LAM + 2], d[K.D_TARGET : K.D_TARGET + 2] = out[:2], target[:2]
        elif code == K.GDHP:
            d[K.D_LAM : K.D_LAM + 2], d[K.D_TARGET : K.D_TARGET + 2] = out[1:3], target[1:3]
        else:
            d[K.D_LAM : K.D_LAM + 2], d[K.D_TARGET : K.D_TARGET + 2] = lam_next[:2], (float(target[0]), float(out[0]))
        d[K.D_LAM_NEXT : K.D_LAM_NEXT + 2] = lam_next[:2]

    # ------------------------------------------------------------------------------------- checks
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
        """Every array that defines the controller's learned state (weights, the sync phase, IDHP's model)."""
        out = {}
        for name, net in (("action", self.action), ("shadow_critic", self.shadow_critic), ("critic", self.critic)):
            out[f"{name}.W1"] = net.W1.copy()
            out[f"{name}.W2"] = net.W2.copy()
        out["n_updates"] = np.array(self.n_updates, dtype=np.int64)
        if self.config.action_step_limit:
            out["action.step_ms"] = np.array(self._prm[K.P_STEP_MS])
        if self.config.error_rate_relative:
            out["error_ms"] = np.array(self._prm[K.P_ERR_MS])
        if self.identified is not None:
            out.update(self.identified.state_dict())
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
                        f"(hidden sizes or options differ?)"
                    )
                np.copyto(cur, arr)
        self.n_updates = int(state.get("n_updates", 0))
        self._prm[K.P_STEP_MS] = float(state.get("action.step_ms", 0.0))  # 0: measured afresh
        self._prm[K.P_ERR_MS] = float(state.get("error_ms", 0.0))
        if self.identified is not None:
            self.identified.load_state_dict(state)
        self.reset()


def make_vnc(config: VNCConfig, *, model: NominalModel, rng: np.random.Generator) -> VNC:
    """The velocity neuro-controller of the design and options `config` names."""
    return VNC(config, model=model, rng=rng)
