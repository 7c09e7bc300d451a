"""The simplified Lagrange model of the WMR inside the VNC: eqs. (7), (9)-(11) of the paper.

Eq. (1) without the unknown friction, gravity and disturbance terms (F, G, τ_d) gives eq. (7):

    Ṙ = −M⁻¹ C(q, q̇) R + M⁻¹ B u,   R = [v, ω],  u = [τ_l, τ_r],

with M = diag(M11, M22), C = [[0, −ω m_c d], [ω m_c d, 0]], so

    f₁(R, u) = ( m_c d ω²   + k (τ_l + τ_r) / r ) / M11
    f₂(R, u) = (−m_c d ω v  + k b (τ_r − τ_l) / r ) / M22

where k = 1 for the physical input matrix B = (1/r)[[1, 1], [−b, b]] (our default) and k = 2 for the
paper's literal B = (2/r)[[1, 1], [−b, b]] (docs/design.md §2: with friction off MuJoCo agrees with 1/r).

Eq. (9) linearises f at (R_n, u_n); eq. (10) discretises it exactly with a zero-order hold over Δ:
Ā = e^{AΔ}, B̄ = Γ B, D̄ = Γ D with Γ = ∫₀^Δ e^{At} dt. Because D = f(R_n, u_n) − A R_n − B u_n, the
one-step prediction at the operating point is simply R(n+1) = R_n + Γ f(R_n, u_n). Eq. (11): the
Jacobians ∂R(n+1)/∂R(n) = Ā and ∂R(n+1)/∂u(n) = B̄.

The 2x2 exponential and Γ are computed in closed arithmetic (a Taylor series after scaling, then
squaring), in plain floats: it agrees with `scipy.linalg.expm` of the augmented matrix to rounding
(`tests/test_nominal.py`) at a fraction of its cost. This module never imports MuJoCo.

Each formula is written once, as a scalar function marked ``register_jitable``: plain Python when
`NominalModel` calls it, compiled into `controllers.vnc_kernel`'s step by numba. numba's cache does not follow
an edit here by itself; the cache folder is named by a hash of every file with compiled code (this one included:
`wmr_sim.NUMBA_SOURCES`), so an edit compiles afresh.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numba.extending import register_jitable

from wmr_sim.params import TABLE1, RobotParams

BConvention = Literal["physical", "paper"]

_B_SCALE = {"physical": 1.0, "paper": 2.0}
"""k of B = (k/r)[[1, 1], [−b, b]] for each input-matrix convention."""

_TAYLOR_TERMS = 14
"""Most Taylor terms: ||AΔ|| <= 0.5 after scaling, and 0.5**15/15! ~ 2e-17."""


@register_jitable  # plain Python when called from Python; compiled into `controllers.vnc_kernel`'s step
def _taylor_terms(norm: float) -> int:
    """Fewest terms N with norm**(N+1)/(N+1)! < 1e-17 (the series' truncation error, relative)."""
    term, n = 1.0, 0
    while n < _TAYLOR_TERMS:
        n += 1
        term *= norm / n
        if term * norm / (n + 1) < 1e-17:
            break
    return max(n, 2)


@register_jitable
def zoh_2x2(a11: float, a12: float, a21: float, a22: float, dt: float):
    """Exact zero-order hold of a 2x2 system matrix A over dt (eq. (10)).

    Returns (Ā, Γ) as two 4-tuples in row-major order: Ā = e^{A dt}, Γ = ∫₀^dt e^{At} dt.
    A Taylor series of e^{X} and of φ₁(X) = Σ X^k/(k+1)! on X = A dt / 2^s, with s chosen so that
    ||X||_∞ <= 0.5, summed in scalars by Cayley–Hamilton, then s doublings: e^{2X} = (e^X)²,
    Γ(2h) = (I + e^{Ah}) Γ(h).
    """
    x11, x12, x21, x22 = a11 * dt, a12 * dt, a21 * dt, a22 * dt
    norm = max(abs(x11) + abs(x12), abs(x21) + abs(x22))
    s = 0
    h = dt
    if norm > 0.5:
        s = int(math.ceil(math.log2(norm / 0.5)))
        scale = 0.5**s
        x11, x12, x21, x22 = x11 * scale, x12 * scale, x21 * scale, x22 * scale
        h = dt * scale
    # Cayley–Hamilton: X² = t X − d I, so X^k = p_k I + q_k X with (p, q) ← (−d q, p + t q); the series
    # of e^X (coefficients 1/k!) and φ₁(X) (1/(k+1)!) then need only scalar sums.
    t = x11 + x22
    d = x11 * x22 - x12 * x21
    pk, qk = 1.0, 0.0
    c = 1.0  # 1/k!
    ep, eq = 1.0, 0.0  # e^X = ep I + eq X
    fp, fq = 1.0, 0.0  # φ₁(X) = fp I + fq X
    for k in range(1, _taylor_terms(min(norm, 0.5)) + 1):
        pk, qk = -d * qk, pk + t * qk
        c /= k
        ep += c * pk
        eq += c * qk
        c1 = c / (k + 1)
        fp += c1 * pk
        fq += c1 * qk
    e11, e12, e21, e22 = ep + eq * x11, eq * x12, eq * x21, ep + eq * x22
    p11, p12, p21, p22 = fp + fq * x11, fq * x12, fq * x21, fp + fq * x22
    g11, g12, g21, g22 = h * p11, h * p12, h * p21, h * p22
    for _ in range(s):
        # Γ <- (I + E) Γ, then E <- E E
        g11, g12, g21, g22 = (
            g11 + e11 * g11 + e12 * g21,
            g12 + e11 * g12 + e12 * g22,
            g21 + e21 * g11 + e22 * g21,
            g22 + e21 * g12 + e22 * g22,
        )
        e11, e12, e21, e22 = (
            e11 * e11 + e12 * e21,
            e11 * e12 + e12 * e22,
            e21 * e11 + e22 * e21,
            e21 * e12 + e22 * e22,
        )
    return (e11, e12, e21, e22), (g11, g12, g21, g22)


@register_jitable
def model_rates(v: float, w: float, tl: float, tr: float, cv: float, cw: float, bu: float, bw: float):
    """Eq. (7): f(R, u) = (v̇, ω̇) at R = (v, ω), u = (τ_l, τ_r), with the constants (cv, cw, bu, bw) of
    `NominalModel.coefficients`."""
    return cv * w * w + bu * (tl + tr), -cw * w * v + bw * (tr - tl)


@register_jitable
def state_jacobian(v: float, w: float, cv: float, cw: float):
    """Eq. (9): A = ∂f/∂R at R = (v, ω), as a row-major 4-tuple."""
    return 0.0, 2.0 * cv * w, -cw * w, -cw * v


@register_jitable
def input_jacobian(gamma, bu: float, bw: float):
    """Eqs. (10), (11): B̄ = Γ M⁻¹B, with M⁻¹B = [[bu, bu], [−bw, bw]]; Γ and B̄ as row-major 4-tuples."""
    g11, g12, g21, g22 = gamma
    return g11 * bu - g12 * bw, g11 * bu + g12 * bw, g21 * bu - g22 * bw, g21 * bu + g22 * bw


@register_jitable
def discrete_jacobians(v: float, w: float, dt: float, cv: float, cw: float, bu: float, bw: float):
    """Eq. (11) at R = (v, ω): (Ā, Γ, B̄) as row-major 4-tuples, Ā = e^{AΔ} and B̄ = Γ M⁻¹B (they do not
    depend on u)."""
    a11, a12, a21, a22 = state_jacobian(v, w, cv, cw)
    abar, gamma = zoh_2x2(a11, a12, a21, a22, dt)
    return abar, gamma, input_jacobian(gamma, bu, bw)


@register_jitable
def predict_next(v: float, w: float, tl: float, tr: float, gamma, cv: float, cw: float, bu: float, bw: float):
    """Eq. (10) at its own operating point: R(n+1) = R(n) + Γ f(R(n), u(n)), Γ a row-major 4-tuple."""
    f1, f2 = model_rates(v, w, tl, tr, cv, cw, bu, bw)
    g11, g12, g21, g22 = gamma
    return v + g11 * f1 + g12 * f2, w + g21 * f1 + g22 * f2


@dataclass(frozen=True)
class NominalModel:
    """The VNC's plant model: eq. (7) linearised (eq. (9)) and discretised (eqs. (10), (11)).

    Args:
        params: Table 1 parameters the model assumes (they may differ from the plant's: a mismatch study).
        dt: sampling period Δ [s].
        b_convention: "physical" (B = (1/r)[[1, 1], [−b, b]], default) or "paper" (the literal 2/r).
    """

    params: RobotParams = TABLE1
    dt: float = 0.02
    b_convention: BConvention = "physical"

    def __post_init__(self) -> None:
        if not (isinstance(self.dt, int | float) and math.isfinite(self.dt) and 0 < self.dt <= 1.0):
            raise ValueError(f"NominalModel.dt must be a finite number in (0, 1] s, got {self.dt!r}")
        if self.b_convention not in ("physical", "paper"):
            raise ValueError(f"NominalModel.b_convention must be 'physical' or 'paper', got {self.b_convention!r}")
        # plain floats, computed once: the control step reads them every call
        object.__setattr__(self, "_coefficients", self.params.eq7_coefficients(_B_SCALE[self.b_convention]))

    @property
    def coefficients(self) -> tuple[float, float, float, float]:
        """(cv, cw, bu, bw) = (m_c d / M11, m_c d / M22, k / (r M11), k b / (r M22)): the constants of eq. (7)
        for this model's B (`RobotParams.eq7_coefficients`), as `model_rates` and the compiled step take them."""
        return self._coefficients

    # ------------------------------------------------------------------------------- continuous time
    @property
    def B(self) -> np.ndarray:
        """The input matrix B of eq. (1) (2x2), physical or the paper's literal one."""
        p = self.params
        return (_B_SCALE[self.b_convention] / p.r) * np.array([[1.0, 1.0], [-p.b, p.b]])

    @property
    def M_inv_B(self) -> np.ndarray:
        """M⁻¹ B: the (constant) ∂f/∂u of eq. (9)."""
        _, _, bu, bw = self._coefficients
        return np.array([[bu, bu], [-bw, bw]])

    def f(self, R, u) -> np.ndarray:
        """Eq. (7): Ṙ = f(R, u) = −M⁻¹ C R + M⁻¹ B u, for R = (v, ω) [m/s, rad/s], u = (τ_l, τ_r) [N m]."""
        return np.array(model_rates(float(R[0]), float(R[1]), float(u[0]), float(u[1]), *self._coefficients))

    def jacobians(self, R) -> tuple[np.ndarray, np.ndarray]:
        """Eq. (9): A = ∂f/∂R and B(n) = ∂f/∂u at R (B(n) = M⁻¹B does not depend on the operating point)."""
        cv, cw, _, _ = self._coefficients
        A = np.array(state_jacobian(float(R[0]), float(R[1]), cv, cw)).reshape(2, 2)
        return A, self.M_inv_B

    # --------------------------------------------------------------------------------- discrete time
    def discretize(self, R, u) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Eq. (10): (Ā, B̄, D̄) at the operating point (R, u), with Ā = e^{AΔ}, B̄ = ΓB, D̄ = ΓD.

        The array form: B̄ = Γ M⁻¹B and D̄ are numpy matrix products, which may round differently (in the last
        bit) from the scalar `input_jacobian` that `predict_floats` and the compiled step use.
        """
        v, w = float(R[0]), float(R[1])
        tl, tr = float(u[0]), float(u[1])
        cv, cw, bu, bw = self._coefficients
        a11, a12, a21, a22 = state_jacobian(v, w, cv, cw)
        abar, gamma = zoh_2x2(a11, a12, a21, a22, self.dt)
        f1, f2 = model_rates(v, w, tl, tr, cv, cw, bu, bw)
        M_inv_B = self.M_inv_B
        D = np.array([f1 - a12 * w, f2 - a21 * v - a22 * w]) - M_inv_B @ np.array([tl, tr])
        G = np.array(gamma).reshape(2, 2)
        return np.array(abar).reshape(2, 2), G @ M_inv_B, G @ D

    def predict(self, R, u) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One-step prediction R(n+1) of eq. (10) and the Jacobians of eq. (11).

        Returns (R_next, Ā = ∂R(n+1)/∂R(n), B̄ = ∂R(n+1)/∂u(n)). Uses R(n+1) = R(n) + Γ f(R(n), u(n)),
        which equals Ā R + B̄ u + D̄ exactly.
        """
        v, w = float(R[0]), float(R[1])
        rn, abar, bbar = self.predict_floats(v, w, float(u[0]), float(u[1]))
        return np.array(rn), np.array(abar).reshape(2, 2), np.array(bbar).reshape(2, 2)

    def jacobians_floats(self, v: float, w: float):
        """Eq. (11) alone, in plain floats: (Ā, B̄) as row-major 4-tuples at R = (v, ω) (they do not depend on u)."""
        abar, _, bbar = discrete_jacobians(v, w, self.dt, *self._coefficients)
        return abar, bbar

    def predict_floats(self, v: float, w: float, tl: float, tr: float):
        """`predict` in plain floats: ((v', ω'), Ā row-major 4-tuple, B̄ row-major 4-tuple)."""
        cv, cw, bu, bw = self._coefficients
        abar, gamma, bbar = discrete_jacobians(v, w, self.dt, cv, cw, bu, bw)
        return predict_next(v, w, tl, tr, gamma, cv, cw, bu, bw), abar, bbar
