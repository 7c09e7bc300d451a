"""The specialised inverse velocity model (paper section 3.2, Fig. 5), learned by Levenberg–Marquardt.

Two perceptrons (eqs. (2)-(6)):

- the **linear** net, 12 inputs of eq. (21): the planned displacements (n+1 → n+2), (n → n+1) and the
  past displacements (n → n−1), (n−1 → n−2), (n−2 → n−3), (n−3 → n−4) in x and y, in that order and with
  the paper's signs; outputs v_d(n) (active) and v_d(n+1) (dummy);
- the **angular** net, the 21 inputs listed in eq. (22) (the text says eighteen, the list has seven
  (x, y, θ) triples; docs/design.md §2): the forward displacements (n+1 → n+2), (n → n+1), ...,
  (n−5 → n−4); outputs ω_d(n) (active) and ω_d(n+1) (dummy).

Input frame (departure, measured; docs/results.md): the paper's displacements are in the global frame, so the
linear net cannot infer speed at headings the supervised drive never visited. ``frame="body"`` (the
default) rotates every (dx, dy) by −θ(n), the robot's heading at n, which makes the inputs independent
of the heading; ``frame="global"`` is the paper's. Displacements are divided by Δ (units of m/s, rad/s).

Training (eqs. (23)-(25)): from a drive's poses and commands, sample n has the inputs built around n
and the targets (v_d(n), v_d(n+1)) (resp. ω_d); in the paper's indexing the window ends two steps in the
past, e(n) = [v_d(n−1) − v_infer(n−1), v_d(n−2) − v_infer(n−2), ...] (eq. 23). Over m samples the residual
vector E gives ε(W) = ½ EᵀE (eq. 24) and the step W ← W − (GᵀG + ξI)⁻¹ GᵀE (eq. 25) with G = ∂E/∂W, the
Jacobian of the residual vector (docs/design.md §2), ξ ÷10 after an accepted step and ×10 after a rejected one.
This module never imports MuJoCo.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Literal

import numpy as np
from threadpoolctl import threadpool_limits
from wmr_sim.controllers.mlp import MLP

N_PAST = 5
"""Poses before n that the inputs need (eq. (22) reaches back to n−5)."""
N_FUTURE = 2
"""Planned poses after n that the inputs need (n+1, n+2)."""


@dataclass(frozen=True)
class InverseModelConfig:
    """Settings of the specialised inverse velocity model and its Levenberg–Marquardt training."""

    hidden: int = 10
    """Hidden units of each net."""
    frame: Literal["body", "global"] = "body"
    """Displacements in the robot's frame at n ("body", default) or the paper's global frame."""
    xi0: float = 1e-2
    """Initial LM damping ξ of eq. (25)."""
    xi_down: float = 0.1
    """ξ is multiplied by this after an accepted step."""
    xi_up: float = 10.0
    """ξ is multiplied by this after a rejected step."""
    iterations: int = 60
    """LM iterations per window."""
    window: int = 1000
    """m: samples per LM window (eq. (24))."""
    init_range: float = 0.1
    """Initial weights U[−init_range, init_range]."""
    weight_decay: float = 1e-3
    """λ of the regularised LM objective ε(W) = ½ EᵀE + ½ λ ‖W‖² per window of m samples (0: the paper's
    eq. (24)). A departure (docs/results.md "Departures"): without it the fit leaves the weights along the input
    directions the supervised drive never excites at their random initial values, and the PNC fails from
    rest for half the seeds. 1e-3 is the geometric middle of the range (1e-4 to 1e-2) where every seed 0–9
    drives every validation path and the held-out error stays within 2× of the unregularised fit's
    (`benchmarks/pnc_weight_decay.py`)."""

    def __post_init__(self) -> None:
        if self.frame not in ("body", "global"):
            raise ValueError(f"InverseModelConfig.frame must be 'body' or 'global', got {self.frame!r}")
        for name, lo in (("hidden", 1), ("iterations", 1), ("window", 10)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ValueError(f"InverseModelConfig.{name} must be an integer >= {lo}, got {v!r}")
        for name in ("xi0", "xi_down", "xi_up", "init_range"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"InverseModelConfig.{name} must be a finite number > 0, got {v!r}")
        v = self.weight_decay
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not 0 <= v <= 1e3:
            raise ValueError(f"InverseModelConfig.weight_decay must be a finite number in [0, 1000], got {v!r}")
        if not self.xi_down < 1.0 < self.xi_up:
            raise ValueError(
                f"InverseModelConfig needs xi_down < 1 < xi_up (got xi_down={self.xi_down!r}, xi_up={self.xi_up!r})"
            )

    def to_dict(self) -> dict:
        return asdict(self)


# --------------------------------------------------------------------------------------------- inputs
def _displacements(poses: np.ndarray, frame: str) -> np.ndarray:
    """Forward displacements d[:, j] = pose(j+1) − pose(j) of each window (N, 8, 3) → (N, 7, 3), index 5 = n.

    (dx, dy) rotated by −θ(n) in the body frame; dθ wrapped to (−π, π].
    """
    d = poses[:, 1:, :] - poses[:, :-1, :]
    if frame == "body":
        theta = poses[:, N_PAST, 2][:, None]
        c, s = np.cos(theta), np.sin(theta)
        dx, dy = d[:, :, 0].copy(), d[:, :, 1].copy()
        d[:, :, 0] = c * dx + s * dy
        d[:, :, 1] = -s * dx + c * dy
    d[:, :, 2] = np.mod(d[:, :, 2] + np.pi, 2 * np.pi) - np.pi
    return d


def linear_inputs(poses: np.ndarray, frame: str, dt: float, *, d: np.ndarray | None = None) -> np.ndarray:
    """Eq. (21) for each n: `poses` (N, 8, 3) holds the poses n−5 … n+2 (index 5 is n). Returns (N, 12).

    In the paper's order and signs: the planned (n+1 → n+2), (n → n+1), then the backward (n → n−1),
    (n−1 → n−2), (n−2 → n−3), (n−3 → n−4), each (dx, dy), divided by Δ.
    """
    d = _displacements(poses, frame) if d is None else d
    n = N_PAST
    cols = np.concatenate([d[:, n + 1 : n - 1 : -1, :2], -d[:, n - 1 : n - 5 : -1, :2]], axis=1)  # (N, 6, 2)
    return cols.reshape(len(d), 12) / dt


def angular_inputs(poses: np.ndarray, frame: str, dt: float, *, d: np.ndarray | None = None) -> np.ndarray:
    """Eq. (22) for each n: seven (dx, dy, dθ) forward displacements, (n+1 → n+2) first. Returns (N, 21)."""
    d = _displacements(poses, frame) if d is None else d
    return d[:, ::-1, :].reshape(len(d), 21) / dt


def pose_windows(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All (n−5 … n+2) windows of a pose sequence (T, 3): returns (windows (N, 8, 3), the indices n)."""
    poses = np.asarray(poses, dtype=float)
    T = len(poses)
    idx = np.arange(N_PAST, T - N_FUTURE)
    offsets = np.arange(-N_PAST, N_FUTURE + 1)
    return poses[idx[:, None] + offsets[None, :]], idx


# ------------------------------------------------------------------------------------ Levenberg–Marquardt
def _pack(net: MLP) -> np.ndarray:
    return np.concatenate([net.W1.ravel(), net.W2.ravel()])


def _unpack(net: MLP, w: np.ndarray) -> None:
    n1 = net.W1.size
    net.W1[...] = w[:n1].reshape(net.W1.shape)
    net.W2[...] = w[n1:].reshape(net.W2.shape)


def batch_forward(net: MLP, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eqs. (2), (3) over a batch X (N, I). Returns (Z (N, K), X̄ (N, I+1), Ȳ (N, J+1))."""
    Xb = np.hstack([np.ones((len(X), 1)), X])
    Yb = np.hstack([np.ones((len(X), 1)), net.a * np.tanh(net.b * (Xb @ net.W1.T))])
    return net.c * (Yb @ net.W2.T), Xb, Yb


def output_jacobian(net: MLP, Xb: np.ndarray, Yb: np.ndarray) -> np.ndarray:
    """∂z_k/∂W for every sample and output from eqs. (4), (5): shape (N, K, P), P = W1.size + W2.size."""
    N = len(Xb)
    J, I1 = net.W1.shape
    K = net.W2.shape[0]
    slope = net.hidden_slope(Yb[:, 1:])  # (N, J), the common factor of eqs. (5), (6)
    g = net.c * net.W2[None, :, 1:] * slope[:, None, :]  # (N, K, J)
    d1 = g[:, :, :, None] * Xb[:, None, None, :]  # (N, K, J, I+1), eq. (5)
    d2 = np.zeros((N, K, K, J + 1))
    for k in range(K):
        d2[:, k, k, :] = net.c * Yb  # eq. (4)
    return np.concatenate([d1.reshape(N, K, J * I1), d2.reshape(N, K, K * (J + 1))], axis=2)


def _error_jacobian(net: MLP, Xb: np.ndarray, Yb: np.ndarray) -> np.ndarray:
    """G = ∂E/∂W = −∂z/∂W of eq. (25), shape (N·K, P): `output_jacobian` negated and flattened, written into one
    buffer. The same products with the sign taken into them ((−a)·b = −(a·b) exactly, and the zeros −0.0 as the
    negated ones), so the same numbers to the last bit, without the copies that concatenating and negating make."""
    N = len(Xb)
    J, I1 = net.W1.shape
    K = net.W2.shape[0]
    P = J * I1 + K * (J + 1)
    G = np.full((N, K, P), -0.0)
    slope = net.hidden_slope(Yb[:, 1:])
    g = net.c * net.W2[None, :, 1:] * slope[:, None, :]  # (N, K, J), as in `output_jacobian`
    d1 = G[:, :, : J * I1]
    d1.shape = (N, K, J, I1)  # a view (an error, never a silent copy, if it could not be one)
    np.multiply(-g[:, :, :, None], Xb[:, None, None, :], out=d1)  # eq. (5)
    for k in range(K):
        G[:, k, J * I1 + k * (J + 1) : J * I1 + (k + 1) * (J + 1)] = -(net.c * Yb)  # eq. (4)
    return G.reshape(N * K, P)


@dataclass
class LMResult:
    """What a Levenberg–Marquardt run did: ε after each accepted step, the final ξ, steps tried/accepted."""

    eps_history: list[float]
    xi: float
    tried: int
    accepted: int


def levenberg_marquardt(
    net: MLP,
    X: np.ndarray,
    T: np.ndarray,
    *,
    iterations: int,
    xi0: float,
    xi_down: float = 0.1,
    xi_up: float = 10.0,
    xi_max: float = 1e10,
    weight_decay: float = 0.0,
) -> LMResult:
    """Eq. (25) on one window: W ← W − (GᵀG + ξI)⁻¹ GᵀE with E = T − Z(W) (eq. (23)) and G = ∂E/∂W.

    A tentative step is accepted only if it lowers ε = ½ EᵀE (eq. (24)); ξ then shrinks by `xi_down`,
    otherwise it grows by `xi_up` and the step is retried from the same W.

    With `weight_decay` λ > 0 (a departure, docs/results.md) the objective is ε = ½ EᵀE + ½ λ ‖W‖²: the residual
    vector gains √λ W, so the step becomes W ← W − (GᵀG + λI + ξI)⁻¹ (GᵀE + λW). It pins the weights
    along the input directions the supervised drive never excites, where ½ EᵀE alone leaves them
    wherever the initial weights put them.
    """
    lam = float(weight_decay)
    w = _pack(net)
    Z, Xb, Yb = batch_forward(net, X)
    E = (T - Z).ravel()
    eps = 0.5 * float(E @ E) + 0.5 * lam * float(w @ w)
    history = [eps]
    xi, tried, accepted = xi0, 0, 0
    P = w.size
    for _ in range(iterations):
        G = _error_jacobian(net, Xb, Yb)  # ∂E/∂W = −∂Z/∂W
        GtG = G.T @ G + lam * np.eye(P)
        GtE = G.T @ E + lam * w
        improved = False
        while xi <= xi_max:
            tried += 1
            step = np.linalg.solve(GtG + xi * np.eye(P), GtE)
            w_new = w - step
            _unpack(net, w_new)
            Z_new, Xb_new, Yb_new = batch_forward(net, X)
            E_new = (T - Z_new).ravel()
            eps_new = 0.5 * float(E_new @ E_new) + 0.5 * lam * float(w_new @ w_new)
            if eps_new < eps:
                w, E, eps, Xb, Yb = w_new, E_new, eps_new, Xb_new, Yb_new
                xi *= xi_down
                accepted += 1
                improved = True
                history.append(eps)
                break
            xi *= xi_up
        _unpack(net, w)
        if not improved:
            break
    return LMResult(history, xi, tried, accepted)


# ------------------------------------------------------------------------------------------ the model
class InverseVelocityModel:
    """The specialised inverse velocity model: the linear and angular nets of eqs. (21), (22).

    Args:
        config: settings (hidden units, input frame, LM).
        dt: sampling period Δ [s] (displacements are divided by it).
        rng: numpy Generator for the initial weights (linear net, then angular net).
    """

    def __init__(self, config: InverseModelConfig, *, dt: float, rng: np.random.Generator) -> None:
        self.config = config
        self.dt = float(dt)
        self.linear = MLP(12, config.hidden, 2, rng=rng, init=config.init_range)
        self.angular = MLP(21, config.hidden, 2, rng=rng, init=config.init_range)
        self.xi = {"linear": config.xi0, "angular": config.xi0}

    # ------------------------------------------------------------------------------------ training
    def training_set(self, poses: np.ndarray, commands: np.ndarray):
        """Inputs and targets from one drive: poses (T, 3) at steps 0..T−1 and commands (T, 2) applied at them."""
        windows, idx = pose_windows(poses)
        commands = np.asarray(commands, dtype=float)
        Xl = linear_inputs(windows, self.config.frame, self.dt)
        Xa = angular_inputs(windows, self.config.frame, self.dt)
        Tv = np.column_stack([commands[idx, 0], commands[idx + 1, 0]])  # v_d(n) active, v_d(n+1) dummy
        Tw = np.column_stack([commands[idx, 1], commands[idx + 1, 1]])
        return Xl, Tv, Xa, Tw

    def fit(self, drives: list[tuple[np.ndarray, np.ndarray]], *, passes: int = 1) -> dict[str, list[LMResult]]:
        """Levenberg–Marquardt over windows of m samples from each drive (poses, commands), `passes` times."""
        results: dict[str, list[LMResult]] = {"linear": [], "angular": []}
        # small matrices: one BLAS thread (a pool competing with other processes made a fit ~10x slower)
        with threadpool_limits(limits=1, user_api="blas"):
            self._fit(drives, passes, results)
        return results

    def _fit(self, drives, passes: int, results: dict[str, list[LMResult]]) -> None:
        cfg = self.config
        for _ in range(passes):
            for poses, commands in drives:
                Xl, Tv, Xa, Tw = self.training_set(poses, commands)
                for start in range(0, len(Xl), cfg.window):
                    sl = slice(start, start + cfg.window)
                    if len(Xl[sl]) < 10:
                        continue
                    for name, net, X, T in (("linear", self.linear, Xl, Tv), ("angular", self.angular, Xa, Tw)):
                        r = levenberg_marquardt(
                            net,
                            X[sl],
                            T[sl],
                            iterations=cfg.iterations,
                            xi0=self.xi[name],
                            xi_down=cfg.xi_down,
                            xi_up=cfg.xi_up,
                            weight_decay=cfg.weight_decay,
                        )
                        self.xi[name] = max(r.xi, 1e-12)
                        results[name].append(r)

    def evaluate(self, poses: np.ndarray, commands: np.ndarray) -> tuple[float, float]:
        """RMS error of the active outputs v_infer(n), ω_infer(n) against the commands on a drive."""
        Xl, Tv, Xa, Tw = self.training_set(poses, commands)
        Zv, _, _ = batch_forward(self.linear, Xl)
        Zw, _, _ = batch_forward(self.angular, Xa)
        return float(np.sqrt(np.mean((Zv[:, 0] - Tv[:, 0]) ** 2))), float(np.sqrt(np.mean((Zw[:, 0] - Tw[:, 0]) ** 2)))

    # ------------------------------------------------------------------------------------ inference
    def infer(self, window: np.ndarray) -> tuple[float, float]:
        """(v_d(n), ω_d(n)), the active outputs, for one pose window (8, 3): poses n−5 … n, planned n+1, n+2."""
        return self.infer_both(window)[0]

    def infer_both(self, window: np.ndarray) -> tuple[tuple[float, float], tuple[float, float]]:
        """The active outputs (v_d(n), ω_d(n)) and the dummy ones (v_d(n+1), ω_d(n+1)) for one pose window."""
        w = np.asarray(window, dtype=float)[None]
        d = _displacements(w, self.config.frame)
        zl, _, _ = self.linear.forward(linear_inputs(w, self.config.frame, self.dt, d=d)[0])
        za, _, _ = self.angular.forward(angular_inputs(w, self.config.frame, self.dt, d=d)[0])
        return (float(zl[0]), float(za[0])), (float(zl[1]), float(za[1]))

    def state_dict(self) -> dict[str, np.ndarray]:
        return {
            "linear.W1": self.linear.W1.copy(),
            "linear.W2": self.linear.W2.copy(),
            "angular.W1": self.angular.W1.copy(),
            "angular.W2": self.angular.W2.copy(),
        }

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        for name, net in (("linear", self.linear), ("angular", self.angular)):
            for layer in ("W1", "W2"):
                key = f"{name}.{layer}"
                if key not in state:
                    raise ValueError(f"inverse-model state is missing {key!r}")
                arr = np.asarray(state[key], dtype=float)
                if arr.shape != getattr(net, layer).shape:
                    raise ValueError(
                        f"inverse-model state {key!r} has shape {arr.shape}, expected {getattr(net, layer).shape}"
                    )
                getattr(net, layer)[...] = arr
