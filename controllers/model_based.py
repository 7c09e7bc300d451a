"""Model-based velocity loops on the VNC's own a-priori model: LQR with integral action, and constrained MPC.

Both use what a control engineer would: the nominal Lagrange model of eq. (7), linearised and discretised at
the present operating point exactly as the VNC's plant model is (eqs. (9)-(11), `controllers.nominal`):

    R(n+1) = Ā R(n) + B̄ u(n) + D̄,     Ā, B̄, D̄ at (R(n), ·)  (B̄ = Γ M⁻¹B does not depend on u)

and the same velocity-loop interface as the VNC and the classic loops (``reset()``, ``act(R, R_d) -> (τ_l, τ_r)``).

- **LQR** (`LQRVelocityLoop`): the feedforward torque u_ff that holds R_d at the operating point,
  Ā R_d + B̄ u_ff + D̄ = R_d, plus the discrete LQR feedback on the augmented state x = [R − R_d, z], z the
  integral of the error (integral action: a constant disturbance — friction, a slope — leaves no steady
  error): u = u_ff − K x, K from the discrete algebraic Riccati equation of (A_aug, B_aug, Q, R) solved again at
  each operating point (from the last one's K, `lqr_gain`). The integral is frozen while a motor saturates.
- **MPC** (`MPCVelocityLoop`): over a horizon of N steps with R_d held (by default no preview: the loop sees
  R_d(n) only, like the VNC; `MPCSettings.preview` uses the commands known ahead), minimise
  Σ_{k=1}^{N} (R(k) − R_d)ᵀ Q (R(k) − R_d) + Σ_{k=0}^{N−1} δu(k)ᵀ R_u δu(k) + Σ Δu(k)ᵀ S Δu(k)
  (δu = u − u_ff, Δu the change from the previous torque), with the torque limits
  |u| ≤ u_max as constraints and optionally |Δu| ≤ du_max; the terminal weight is the Riccati solution P of
  (Ā, B̄, Q, R_u), so with no constraint active and S = 0 the first move is the LQR's. Solved by OSQP
  (a well-kept QP solver) on the condensed problem in 2N torques, warm-started from the previous solution.
  Offset-free (`MPCSettings.disturbance_filter` α > 0): the model's one-step prediction error
  d(n) = R(n) − (Ā R(n−1) + B̄ u(n−1) + D̄) is low-pass filtered, d̂ ← (1 − α) d̂ + α d, and added to D̄ over the
  horizon and in the feedforward — the standard disturbance-model way to give an MPC integral action, so a
  constant friction or slope leaves no steady error.

Never imports MuJoCo.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from scipy.linalg import solve_discrete_are
from wmr_sim.controllers.nominal import NominalModel


def _check_positive(cls: str, **values) -> None:
    for name, v in values.items():
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
            raise ValueError(f"{cls}.{name} must be a finite number > 0, got {v!r}")


@dataclass(frozen=True)
class LQRWeights:
    """Weights of the LQR cost Σ xᵀQx + δuᵀRδu (x = [e_v, e_ω, z_v, z_ω]); per unit of the states' units."""

    q_v: float = 1.0e4
    """On the v error [(m/s)⁻²]."""
    q_w: float = 1.0e3
    """On the ω error [(rad/s)⁻²]."""
    q_int: float = 1.0e7
    """On the error integrals [(m)⁻², (rad)⁻²] (integral action; 0 is refused — use `integral=False`). The
    defaults (r, q_int) are the eq. (27) tuning grid's choice (`benchmarks/model_based_weights.py`)."""
    r: float = 1.0
    """On the torque deviation from the feedforward [(N m)⁻²]."""

    def __post_init__(self) -> None:
        _check_positive("LQRWeights", q_v=self.q_v, q_w=self.q_w, q_int=self.q_int, r=self.r)


def feedforward(model: NominalModel, R, R_d, *, linearised=None) -> np.ndarray:
    """u_ff with Ā R_d + B̄ u_ff + D̄ = R_d at the operating point R (eq. (10) held at R_d); `linearised`: the
    (Ā, B̄, D̄) of `model.discretize` at R, when the caller has them already."""
    A, B, D = linearised if linearised is not None else model.discretize(R, (0.0, 0.0))
    R_d = np.asarray(R_d, dtype=float)
    return np.linalg.solve(B, R_d - A @ R_d - D)


def lqr_gain(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, *, start: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Discrete LQR: (K, P) with P the DARE solution and K = (R + BᵀPB)⁻¹ BᵀPA, u = −K x.

    `start`: a stabilising gain near the answer (the previous operating point's): the DARE is then solved by
    Newton–Kleinman iteration (Hewer 1971) from it — each step a Stein equation P = A_clᵀ P A_cl + Q + KᵀRK, 16
    unknowns for the LQR's 4 states, converging quadratically — instead of `scipy.linalg.solve_discrete_are`'s
    Schur method from scratch (cheaper; the same P, `tests/test_model_based.py`). Falls back to the
    Schur method when the iteration does not converge (a start that does not stabilise)."""
    if start is not None:
        warm = _newton_kleinman(A, B, Q, R, start)
        if warm is not None:
            return warm
    P = solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    return K, P


NEWTON_TOL = 1e-13
"""Relative change of K at which `_newton_kleinman` stops (a few ulps of K's entries)."""


def _newton_kleinman(A, B, Q, R, K):
    """(K, P) by Newton–Kleinman from `K`, or None where it does not converge (`lqr_gain` then uses the Schur
    method): a start that does not stabilise makes the Stein equation singular or the iteration wander."""
    c = np.ascontiguousarray
    args = (c(A, dtype=float), c(B, dtype=float), c(Q, dtype=float), c(R, dtype=float), c(K, dtype=float))
    if not np.isfinite(args[-1]).all():
        return None
    K, P, ok = _newton_kleinman_kernel(*args)
    return (K, P) if ok else None


# The kernel is written in scalar loops on purpose: numba's `np.linalg` and `@` compile into LAPACK/BLAS wrappers
# that made this kernel the slowest thing to compile on a cold cache (the first `wmr compare` of a fresh install);
# loops compile several times faster and run as fast on matrices of this size (4 states, 2 inputs).
@numba.njit(cache=True)
def _mm(X, Y):  # pragma: no cover - compiled
    out = np.zeros((X.shape[0], Y.shape[1]))
    for i in range(X.shape[0]):
        for k in range(X.shape[1]):
            x = X[i, k]
            for j in range(Y.shape[1]):
                out[i, j] += x * Y[k, j]
    return out


@numba.njit(cache=True)
def _closed_loop(A, B, K):  # pragma: no cover - compiled
    """A − B K."""
    out = A.copy()
    for i in range(A.shape[0]):
        for k in range(B.shape[1]):
            b = B[i, k]
            for j in range(A.shape[1]):
                out[i, j] -= b * K[k, j]
    return out


@numba.njit(cache=True)
def _solve(M, b):  # pragma: no cover - compiled
    """M x = b (b: n × k) by Gaussian elimination with partial pivoting, on copies; (x, False) where M is singular."""
    M, x = M.copy(), b.copy()
    n = M.shape[0]
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(M[r, c]) > abs(M[p, c]):
                p = r
        if M[p, c] == 0.0 or not np.isfinite(M[p, c]):
            return x, False
        if p != c:
            for j in range(n):
                M[c, j], M[p, j] = M[p, j], M[c, j]
            for j in range(x.shape[1]):
                x[c, j], x[p, j] = x[p, j], x[c, j]
        for r in range(c + 1, n):
            f = M[r, c] / M[c, c]
            if f != 0.0:
                for j in range(c, n):
                    M[r, j] -= f * M[c, j]
                for j in range(x.shape[1]):
                    x[r, j] -= f * x[c, j]
    for c in range(n - 1, -1, -1):
        for j in range(x.shape[1]):
            acc = x[c, j]
            for k in range(c + 1, n):
                acc -= M[c, k] * x[k, j]
            x[c, j] = acc / M[c, c]
    return x, True


@numba.njit(cache=True)
def _stein(Acl, M):  # pragma: no cover - compiled
    """P with P = A_clᵀ P A_cl + M, in row-major vec form: (I − A_clᵀ ⊗ A_clᵀ) vec(P) = vec(M); (P, False) where that
    system is singular."""
    n = Acl.shape[0]
    big = np.empty((n * n, n * n))
    for i in range(n):
        for j in range(n):
            for k in range(n):
                for m in range(n):
                    big[i * n + k, j * n + m] = (1.0 if (i == j and k == m) else 0.0) - Acl[j, i] * Acl[m, k]
    rhs = np.empty((n * n, 1))
    for i in range(n):
        for j in range(n):
            rhs[i * n + j, 0] = M[i, j]
    v, ok = _solve(big, rhs)
    P = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            P[i, j] = 0.5 * (v[i * n + j, 0] + v[j * n + i, 0])
    return P, ok


@numba.njit(cache=True)
def _positive_definite(S):  # pragma: no cover - compiled
    """Cholesky succeeds on the symmetric S."""
    n = S.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        d = S[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return False
        L[j, j] = np.sqrt(d)
        for i in range(j + 1, n):
            a = S[i, j]
            for k in range(j):
                a -= L[i, k] * L[j, k]
            L[i, j] = a / L[j, j]
    return True


@numba.njit(cache=True)
def _newton_kleinman_kernel(A, B, Q, R, K):  # pragma: no cover - compiled
    n, m = B.shape
    P = np.zeros((n, n))
    eye = np.zeros((n, n))
    for i in range(n):
        eye[i, i] = 1.0
    for _ in range(12):
        Acl = _closed_loop(A, B, K)
        M = _mm(K.T, _mm(R, K))
        for i in range(n):
            for j in range(n):
                M[i, j] += Q[i, j]
        P, ok = _stein(Acl, M)
        if not ok:
            return K, P, False
        G = _mm(B.T, _mm(P, B))
        for i in range(m):
            for j in range(m):
                G[i, j] += R[i, j]
        K_new, ok = _solve(G, _mm(B.T, _mm(P, A)))
        if not ok:
            return K, P, False
        step, size = 0.0, 0.0
        for i in range(m):
            for j in range(n):
                if not np.isfinite(K_new[i, j]):
                    return K, P, False
                step = max(step, abs(K_new[i, j] - K[i, j]))
                size = max(size, abs(K_new[i, j]))
        if step <= NEWTON_TOL * (1.0 + size):
            # the stabilising solution only (from a start that does not stabilise, another DARE root can attract):
            # A − BK is stable iff X = (A − BK)ᵀ X (A − BK) + I has a positive definite solution (Lyapunov)
            X, ok = _stein(_closed_loop(A, B, K_new), eye)
            return K_new, P, ok and _positive_definite(X)
        K = K_new
    return K, P, False


class LQRVelocityLoop:
    """LQR on the linearised eq. (9)-(10) model at the present operating point, with integral action."""

    name = "lqr"

    def __init__(
        self,
        weights: LQRWeights = LQRWeights(),
        *,
        model: NominalModel | None = None,
        torque_limit: float = 40.0,
        integral: bool = True,
    ) -> None:
        _check_positive("LQRVelocityLoop", torque_limit=torque_limit)
        self.weights, self.model, self.lim, self.integral = (
            weights,
            model or NominalModel(),
            float(torque_limit),
            integral,
        )
        self.reset()

    def reset(self) -> None:
        self._z = np.zeros(2)
        self._K = None  # the last operating point's gain: where the next DARE solve starts
        w = self.weights
        self._Q = np.diag([w.q_v, w.q_w, w.q_int, w.q_int])

    def gain(self, R, *, linearised=None) -> np.ndarray:
        """K (2 × 4, or 2 × 2 without integral action) at the operating point R (`linearised`: as in
        `feedforward`); solved from the previous call's K (`lqr_gain`'s `start`)."""
        w, dt = self.weights, self.model.dt
        A, B, _ = linearised if linearised is not None else self.model.discretize(R, (0.0, 0.0))
        if not self.integral:
            K = lqr_gain(A, B, np.diag([w.q_v, w.q_w]), w.r * np.eye(2), start=self._K)[0]
        else:
            A_aug = np.eye(4)  # [[A, 0], [Δ I, I]]
            A_aug[:2, :2] = A
            A_aug[2, 0] = A_aug[3, 1] = dt
            B_aug = np.zeros((4, 2))
            B_aug[:2] = B
            K = lqr_gain(A_aug, B_aug, self._Q, w.r * np.eye(2), start=self._K)[0]
        self._K = K
        return K

    def act(self, R, R_d):
        R, R_d = np.asarray(R, dtype=float), np.asarray(R_d, dtype=float)
        e = R - R_d
        x = np.concatenate([e, self._z]) if self.integral else e
        lin = self.model.discretize(R, (0.0, 0.0))  # eqs. (9)-(10) once, for the feedforward and the gain
        u = feedforward(self.model, R, R_d, linearised=lin) - self.gain(R, linearised=lin) @ x
        if np.all(np.abs(u) <= self.lim):  # anti-windup: integrate only while the motors can follow
            self._z = self._z + self.model.dt * e
        u = np.clip(u, -self.lim, self.lim)
        return float(u[0]), float(u[1])


@dataclass(frozen=True)
class MPCSettings:
    """Horizon, weights and constraints of `MPCVelocityLoop`."""

    horizon: int = 10
    """N: steps predicted (10: 0.2 s at Δ = 0.02 s)."""
    q_v: float = 1.0e4
    q_w: float = 1.0e3
    r: float = 1.0e-3
    """On the torque deviation from the feedforward [(N m)⁻²]. The defaults (r, disturbance_filter) are the eq. (27)
    tuning grid's choice (`benchmarks/model_based_weights.py`)."""
    s: float = 0.0
    """On the torque change per step [(N m)⁻²] (smoother torques)."""
    torque_limit: float = 40.0
    """|u| ≤ this [N m], a constraint."""
    torque_rate_limit: float = 0.0
    """|u(k) − u(k−1)| ≤ this [N m per step], a constraint (0: none)."""
    tolerance: float = 1e-6
    """OSQP's absolute and relative tolerance."""
    disturbance_filter: float = 0.0
    """α ∈ [0, 1] of the offset-free disturbance estimate (module docstring; 0: none, the plain MPC — the grid's
    choice: every α > 0 that tracks eq. (27) as well loses the gain margin of 2 the grid asks for)."""
    preview: bool = False
    """Use the commands known ahead (the supervised drive's eq. (27), a velocity test's pattern): R(n+k) is asked
    to meet R_d(n+k) instead of the present R_d(n) held over the horizon."""

    def __post_init__(self) -> None:
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int) or not 1 <= self.horizon <= 200:
            raise ValueError(f"MPCSettings.horizon must be an integer in [1, 200], got {self.horizon!r}")
        _check_positive(
            "MPCSettings",
            q_v=self.q_v,
            q_w=self.q_w,
            r=self.r,
            torque_limit=self.torque_limit,
            tolerance=self.tolerance,
        )
        for name in ("s", "torque_rate_limit"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                raise ValueError(f"MPCSettings.{name} must be a finite number >= 0, got {v!r}")
        a = self.disturbance_filter
        if isinstance(a, bool) or not isinstance(a, int | float) or not 0 <= a <= 1:
            raise ValueError(f"MPCSettings.disturbance_filter must be a number in [0, 1], got {a!r}")


class MPCVelocityLoop:
    """Constrained linear MPC on the linearised eq. (9)-(10) model (module docstring); OSQP, warm-started."""

    name = "mpc"

    def __init__(self, settings: MPCSettings = MPCSettings(), *, model: NominalModel | None = None) -> None:
        import osqp
        from scipy import sparse

        self.cfg, self.model = settings, model or NominalModel()
        n = settings.horizon
        self._n = n
        self._Qbar = np.kron(np.eye(n), np.diag([settings.q_v, settings.q_w]))
        self._rI = settings.r * np.eye(2 * n)
        self._lower_i, self._lower_j = np.tril_indices(n)  # the blocks (i, j ≤ i) of the prediction matrix G
        # Δu(k) = u(k) − u(k−1): U ↦ D U − [u(−1), 0, ...]
        self._D = np.eye(2 * n) - np.eye(2 * n, k=-2)
        rows = [np.eye(2 * n)] + ([self._D] if settings.torque_rate_limit > 0 else [])
        self._A = sparse.csc_matrix(np.vstack(rows))
        rows, cols = np.triu_indices(2 * n)
        order = np.lexsort((rows, cols))  # CSC order: by column, then row — how OSQP takes P's values
        self._px = (rows[order], cols[order])
        self._P_pattern = sparse.csc_matrix((np.ones(len(order)), self._px), shape=(2 * n, 2 * n))
        self._osqp = osqp.OSQP()
        lo, hi = self._bounds(np.zeros(2))
        self._osqp.setup(
            self._P_pattern,
            np.zeros(2 * n),
            self._A,
            lo,
            hi,
            warm_starting=True,
            verbose=False,
            eps_abs=settings.tolerance,
            eps_rel=settings.tolerance,
            polishing=False,
        )
        self.last_status = ""
        self.reset()

    def reset(self) -> None:
        self._u_prev = np.zeros(2)
        self._preview = None
        self._d_hat = np.zeros(2)  # the offset-free disturbance estimate
        self._predicted = None  # what the model predicted for this step's R (Ā R + B̄ u + D̄ of the last step)
        self._lin = None
        self._K = None  # the terminal weight's Riccati gain at the last operating point (`lqr_gain`'s start)

    @property
    def wants_preview(self) -> bool:
        """Whether the episode should pass the coming commands (`set_preview`) before each `act`."""
        return self.cfg.preview

    def set_preview(self, commands: np.ndarray) -> None:
        """The commands R_d(n+1), R_d(n+2), … known ahead (at most the horizon; the last is held beyond)."""
        self._preview = np.asarray(commands, dtype=float).reshape(-1, 2)

    def _targets(self, R_d: np.ndarray) -> np.ndarray:
        n = self._n
        if not self.cfg.preview or self._preview is None or len(self._preview) == 0:
            return np.tile(R_d, (n, 1))
        ahead = self._preview[:n]
        return np.vstack([ahead, np.tile(ahead[-1], (n - len(ahead), 1))])

    def _bounds(self, u_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c, n = self.cfg, self._n
        lo, hi = [np.full(2 * n, -c.torque_limit)], [np.full(2 * n, c.torque_limit)]
        if c.torque_rate_limit > 0:
            shift = np.zeros(2 * n)
            shift[:2] = u_prev
            lo.append(shift - c.torque_rate_limit)
            hi.append(shift + c.torque_rate_limit)
        return np.concatenate(lo), np.concatenate(hi)

    def qp(self, R, R_d) -> tuple[np.ndarray, np.ndarray]:
        """The condensed QP ½ UᵀHU + gᵀU of the horizon at (R, R_d): (H dense, g). `R_d` is the command held over
        the horizon, or with a preview (`set_preview`) the known commands R_d(n+1) … R_d(n+N) that R(n+1) …
        R(n+N) should meet."""
        c, n = self.cfg, self._n
        R = np.asarray(R, dtype=float)
        targets = self._targets(np.asarray(R_d, dtype=float))  # (n, 2): what R(k+1) should be
        A, B, D = self.model.discretize(R, (0.0, 0.0))
        self._lin = (A, B, D)
        D = D + self._d_hat  # offset-free: the estimated unmodelled part (zero unless disturbance_filter > 0)
        powers = [np.eye(2)]
        for _ in range(n):
            powers.append(A @ powers[-1])
        free = np.zeros((n, 2))  # R(k+1) with U = 0: A^{k+1} R + Σ_{j≤k} A^j D
        acc = np.zeros(2)
        for i in range(n):
            acc = acc + powers[i] @ D
            free[i] = powers[i + 1] @ R + acc
        # G's block (i, j) = A^{i−j} B below the diagonal (block Toeplitz): n products placed by one index
        G = np.zeros((n, 2, n, 2))
        blocks = np.stack([powers[k] @ B for k in range(n)])
        G[self._lower_i, :, self._lower_j, :] = blocks[self._lower_i - self._lower_j]
        G = G.reshape(2 * n, 2 * n)
        # the feedforward that holds each target (Ā R_d + B̄ u_ff + D̄ = R_d): what δu = u − u_ff is measured from
        uff = np.linalg.solve(B, (targets - targets @ A.T - D).T).T.ravel()
        Q = np.diag([c.q_v, c.q_w])
        K, P = lqr_gain(A, B, Q, c.r * np.eye(2), start=self._K)  # from the last step's gain
        self._K = K
        Qbar = self._Qbar.copy()
        Qbar[-2:, -2:] = P  # the terminal weight: the infinite-horizon cost-to-go
        H = G.T @ Qbar @ G + self._rI
        g = G.T @ Qbar @ (free - targets).ravel() - c.r * uff
        if c.s > 0:
            prev = np.zeros(2 * n)
            prev[:2] = self._u_prev
            H = H + c.s * self._D.T @ self._D
            g = g - c.s * self._D.T @ prev
        return H, g

    def act(self, R, R_d):
        alpha = self.cfg.disturbance_filter
        if alpha > 0 and self._predicted is not None:
            self._d_hat = (1.0 - alpha) * self._d_hat + alpha * (np.asarray(R, dtype=float) - self._predicted)
        H, g = self.qp(R, R_d)
        lo, hi = self._bounds(self._u_prev)
        self._osqp.update(Px=H[self._px], q=g, l=lo, u=hi)
        res = self._osqp.solve(raise_error=False)
        self.last_status = str(res.info.status)
        ok = res.x is not None and np.all(np.isfinite(res.x[:2])) and "solved" in self.last_status.lower()
        # a failed solve (it should not happen on this small, strictly convex QP): the unconstrained optimum
        u = res.x[:2] if ok else np.linalg.solve(H, -g)[:2]
        u = np.clip(u, -self.cfg.torque_limit, self.cfg.torque_limit)
        self._u_prev = u
        if alpha > 0:
            A, B, D = self._lin
            self._predicted = A @ np.asarray(R, dtype=float) + B @ u + D
        return float(u[0]), float(u[1])
