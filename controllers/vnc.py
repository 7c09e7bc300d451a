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

Departures from the paper (DESIGN.md section 2 and below):
- the updates descend (w ← w − α ∂J/∂w): minimising J is the stated goal; the paper writes "+".
- R(n+1) fed to the critic is, by default, the *measured* state after the plant has stepped
  (`critic_input="measured"`); the model's one-step prediction is the option `"predicted"`. With the
  measured state, learning sees the real plant (friction, slope) and acts as integral action.
- the action net's outputs are torques in units of `torque_scale` N m (DESIGN.md: ~3× faster learning);
- the VNC knows its motors saturate at ±`torque_limit`: it clips its request, and an output already at
  the limit is not pushed further by eq. (14) (no wind-up of the weights against a saturated motor).

The controller sees measurements and returns torques; it never imports MuJoCo.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Literal

import numpy as np

from controllers.mlp import MLP
from controllers.nominal import NominalModel

_WEIGHT_CHECK_EVERY = 25
"""Learning steps between full weight checks (the torques and λ are checked every step)."""


class DivergenceError(RuntimeError):
    """Learning produced a non-finite or exploding quantity; `quantity` names it."""

    def __init__(self, quantity: str, value) -> None:
        self.quantity = quantity
        self.value = value
        super().__init__(f"VNC learning diverged: {quantity} = {value!r}")


@dataclass(frozen=True)
class VNCConfig:
    """Settings of the DHP velocity neuro-controller; the defaults are the tested ones (see README)."""

    hidden_action: int = 10
    """Hidden units J of the action network ("chosen by experience" in the paper)."""
    hidden_critic: int = 10
    """Hidden units J of the critic and shadow critic."""
    alpha: float = 0.6
    """Learning rate α of the action network, eq. (14). Measured on MuJoCo (seed 0, cycle 150): α = 0.3 reached
    RMS v 0.0173, α = 0.6 0.0143; α = 1.0 still learned for seeds 0-4 but seed 0 lagged (README)."""
    beta: float = 0.01
    """Learning rate β of the shadow critic, eq. (20)."""
    eta: float = 0.9
    """Discount factor η of eq. (13), 0 < η ≤ 1."""
    critic_sync_every: int = 5
    """K: the critic copies the shadow critic every K learning steps (the paper: "typically five")."""
    torque_scale: float = 20.0
    """N m per unit of the action network's outputs. Measured on MuJoCo (seed 0, cycle 150, RMS v): 10 → 0.0143,
    20 → 0.0120; the v channel needs a gain ten times the ω channel's (M11 r / 2Δ ≈ 376 N m per m/s per
    wheel), which a larger output scale reaches with smaller weights (README)."""
    input_scale: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    """Each network sees [v, ω, v_d, ω_d] multiplied by these (the paper: unscaled, our default). Scaling
    the speeds by 2.5 sped up training (cycle-150 RMS v 0.0081) but made the eq. (28) jump ring in ω
    (RMS ω 0.0256 for seed 0), so it stays an option (README)."""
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

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))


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


class VNC:
    """The DHP velocity neuro-controller (Fig. 3). Call `act` once per sampling period.

    Args:
        config: the settings.
        model: the nominal plant model (eqs. (7)-(11)) with Δ equal to the plant's sampling period.
        rng: numpy Generator for the initial weights (action, shadow critic, in that order).
    """

    N_IN = 4  # [v, ω, v_d, ω_d]
    N_OUT = 2

    def __init__(self, config: VNCConfig, *, model: NominalModel, rng: np.random.Generator) -> None:
        self.config = config
        self.model = model
        kw = dict(rng=rng, a=config.a, b=config.b, c=config.c, init=config.init_range)
        self.action = MLP(self.N_IN, config.hidden_action, self.N_OUT, **kw)
        self.shadow_critic = MLP(self.N_IN, config.hidden_critic, self.N_OUT, **kw)
        self.critic = MLP(
            self.N_IN, config.hidden_critic, self.N_OUT, rng=rng, a=config.a, b=config.b, c=config.c, init=0.0
        )
        self.critic.copy_weights_from(self.shadow_critic)
        self.learning = config.learning
        self._xs = np.array(config.input_scale, dtype=float)
        self._scaled = bool((self._xs != 1.0).any())
        self.n_updates = 0
        """Learning steps taken so far (the critic syncs when it is a multiple of K)."""
        self.last_utility = 0.0
        """U(n) of the last learning step, eq. (12)."""
        self.last_lam = np.zeros(2)
        """λ(n): the shadow critic's output in the last learning step."""
        self.last_lam_target = np.zeros(2)
        """λ°(n): the critic target of eq. (18) in the last learning step."""
        self.last_lam_next = np.zeros(2)
        """λ°(n+1): the critic's output at R(n+1) in the last learning step."""
        self.reset()

    def reset(self) -> None:
        """Start a new episode: forget the previous transition (the weights are kept)."""
        self._prev = None

    # -------------------------------------------------------------------------------------- acting
    def act(self, R, R_d) -> np.ndarray:
        """Wheel torques (τ_l, τ_r) [N m] for the measured R(n) = (v, ω) and the command R_d(n) = (v_d, ω_d).

        With learning on, first completes the learning step of the previous period (now that R(n) is
        known, it is that step's R(n+1)).
        """
        x = np.array((R[0], R[1], R_d[0], R_d[1]), dtype=float)
        if self._scaled:
            x *= self._xs
        if self.learning and self._prev is not None:
            self._learn(x)
        z, xbar, ybar = self.action.forward(x)
        lim = self.config.torque_limit
        u = np.clip(self.config.torque_scale * z, -lim, lim)
        if not (math.isfinite(u[0]) and math.isfinite(u[1])):
            raise DivergenceError("torque u(n)", u.tolist())
        if self.learning and self.n_updates % _WEIGHT_CHECK_EVERY == 0:
            self.check_weights()
        if self.learning:
            self._prev = (x, xbar, ybar, u)
        return u

    # ------------------------------------------------------------------------------------ learning
    def _learn(self, x_next: np.ndarray) -> None:
        """One DHP step for the transition (R(n), u(n)) → R(n+1) = x_next[:2] (eqs. (12)-(20))."""
        cfg = self.config
        x, xbar_a, ybar_a, u = self._prev
        if self._scaled:  # x and x_next hold scaled inputs; the model and U need physical units
            R, Rd = x[:2] / self._xs[:2], x[2:] / self._xs[2:]
        else:
            R, Rd = x[:2], x[2:]
        R_next_pred, Abar, Bbar = self.model.predict(R, u)  # eq. (10), (11)
        if cfg.critic_input == "measured":
            R_next = x_next[:2] / self._xs[:2] if self._scaled else x_next[:2]
        else:
            R_next = R_next_pred
        e = R - Rd
        self.last_utility = utility(R, Rd)

        # λ°(n+1) from the critic at [R(n+1), R_d(n)], eq. (16)
        x_c = np.array((R_next[0], R_next[1], Rd[0], Rd[1]))
        if self._scaled:
            x_c *= self._xs
        lam_next, _, _ = self.critic.forward(x_c)
        if not np.isfinite(lam_next).all():
            raise DivergenceError("critic output lambda(n+1)", lam_next.tolist())

        # eq. (14): ∂J/∂u = η B̄ᵀ λ°(n+1); through the output scale, ∂J/∂z = torque_scale ∂J/∂u
        dJ_du = action_gradient(lam_next, Bbar, cfg.eta)
        dJ_dz = cfg.torque_scale * dJ_du
        lim = cfg.torque_limit
        for k in range(2):  # no push beyond a saturated motor (descent moves u by −dJ_dz)
            if (u[k] >= lim and dJ_dz[k] < 0.0) or (u[k] <= -lim and dJ_dz[k] > 0.0):
                dJ_dz[k] = 0.0

        # eq. (18), with ∂u/∂R(n) from the action network's Jacobian eq. (6) before its update
        du_dR = cfg.torque_scale * self.action.input_jacobian(ybar_a)[:, :2] * self._xs[:2]  # (K, S)
        lam_target = critic_target(e, lam_next, Abar, Bbar, du_dR, cfg.eta)

        # eq. (14) descent on the action network
        dW1, dW2 = self.action.gradients(dJ_dz, xbar_a, ybar_a)
        self.action.W1 -= cfg.alpha * dW1
        self.action.W2 -= cfg.alpha * dW2

        # eqs. (19), (20): the shadow critic at [R(n), R_d(n)] tracks λ°(n)
        lam, xbar_s, ybar_s = self.shadow_critic.forward(x)
        dW1, dW2 = self.shadow_critic.gradients(lam - lam_target, xbar_s, ybar_s)
        self.shadow_critic.W1 -= cfg.beta * dW1
        self.shadow_critic.W2 -= cfg.beta * dW2

        self.n_updates += 1
        if self.n_updates % cfg.critic_sync_every == 0:
            self.critic.copy_weights_from(self.shadow_critic)
        self.last_lam, self.last_lam_target, self.last_lam_next = lam, lam_target, lam_next
        if not (np.abs(lam_target) < self.config.max_weight).all():  # also catches NaN
            raise DivergenceError(
                f"critic target lambda°(n) (limit max_weight={self.config.max_weight})", lam_target.tolist()
            )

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
