"""IDHP's plant model (Zhou, van Kampen & Chu 2018): the incremental model ΔR(n+1) ≈ F ΔR(n) + G Δu(n) identified
online by recursive least squares, so that DHP's learning step (`controllers.vnc`, eqs. (14), (17)) runs on Ā ≈ F,
B̄ ≈ G instead of the nominal model's eq. (11). Never imports MuJoCo."""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from wmr_sim.controllers.protocols import DivergenceError


@njit(cache=True)
def _rls_step(theta, P, d0, d1, du0, du1, y0, y1, gam, cap):
    """One least-squares step with forgetting γ, in place: θ (4, 2), P (4, 4), φ = [ΔR; Δu], y = ΔR(n+1); the
    trace of P capped at `cap`. Loops (numba): the numpy form cost more than the DHP step."""
    phi = np.empty(4)
    phi[0], phi[1], phi[2], phi[3] = d0, d1, du0, du1
    Pphi = P @ phi
    den = gam + phi @ Pphi
    e0, e1 = y0, y1
    for i in range(4):
        e0 -= theta[i, 0] * phi[i]
        e1 -= theta[i, 1] * phi[i]
    for i in range(4):
        ki = Pphi[i] / den
        theta[i, 0] += ki * e0
        theta[i, 1] += ki * e1
    tr = 0.0
    for i in range(4):
        for j in range(4):
            P[i, j] = (P[i, j] - Pphi[i] * Pphi[j] / den) / gam
    for i in range(4):
        for j in range(i + 1, 4):
            m = 0.5 * (P[i, j] + P[j, i])
            P[i, j], P[j, i] = m, m
        tr += P[i, i]
    if tr > cap:
        f = cap / tr
        for i in range(4):
            for j in range(4):
                P[i, j] *= f


class IdentifiedModel:
    """IDHP's plant model: ΔR(n+1) ≈ F ΔR(n) + G Δu(n), the first-order expansion of the plant about the previous
    step, so Ā ≈ F, B̄ ≈ G. θ = [F G]ᵀ by recursive least squares with forgetting γ (`rls_forgetting`) from P(0) =
    δ I (`rls_covariance`), θ(0) = [I 0]ᵀ, the trace of P capped at 4 δ: with forgetting and a settled loop (ΔR,
    Δu → 0) P grows without bound (covariance wind-up; then θ is garbage)."""

    WARMUP = 50
    """Least-squares updates (1 s of excited driving) before the networks learn on the identified model: the first
    estimates from a random action can have G's signs wrong."""

    def __init__(self, forgetting: float, covariance: float) -> None:
        self.forgetting, self.covariance = float(forgetting), float(covariance)
        self.theta = np.vstack([np.eye(2), np.zeros((2, 2))])  # [F G]ᵀ: ΔR(n+1)ᵀ ≈ [ΔR(n)ᵀ Δu(n)ᵀ] θ
        self.P = self.covariance * np.eye(4)
        self.steps = 0
        """Least-squares updates so far (the networks learn after `WARMUP` of them)."""
        self.reset()

    def reset(self) -> None:
        """A new episode: the previous step's (R, u) is forgotten (θ, P kept)."""
        self._last: tuple[float, float, float, float] | None = None

    @property
    def ready(self) -> bool:
        """Whether the warm-up is over."""
        return self.steps >= self.WARMUP

    def update(self, dR, du, dR_next) -> None:
        """One least-squares step for ΔR(n+1) ≈ F ΔR(n) + G Δu(n) (`_rls_step`)."""
        _rls_step(
            self.theta,
            self.P,
            float(dR[0]),
            float(dR[1]),
            float(du[0]),
            float(du[1]),
            float(dR_next[0]),
            float(dR_next[1]),
            self.forgetting,
            4.0 * self.covariance,
        )

    def observe(self, v: float, w: float, u0: float, u1: float, v1: float, w1: float):
        """The transition (R(n), u(n)) → R(n+1) = (v1, ω1): one least-squares step (after the first of an episode);
        returns Ā ≈ F, B̄ ≈ G as float tuples (eq. (11)'s layout)."""
        if self._last is not None:
            vp, wp, up0, up1 = self._last
            self.update((v - vp, w - wp), (u0 - up0, u1 - up1), (v1 - v, w1 - w))
            self.steps += 1
        self._last = (v, w, u0, u1)
        t = self.theta  # F[i, j] = t[j, i], G[i, j] = t[2 + j, i]
        out = (t[0, 0], t[1, 0], t[0, 1], t[1, 1]), (t[2, 0], t[3, 0], t[2, 1], t[3, 1])
        if not (math.isfinite(sum(out[0])) and math.isfinite(sum(out[1])) and math.isfinite(self.P[0, 0])):
            raise DivergenceError("IDHP incremental model (RLS)", "non-finite")
        return out

    @property
    def F(self) -> np.ndarray:
        """The identified ∂R(n+1)/∂R(n) (Ā)."""
        return self.theta[:2].T

    @property
    def G(self) -> np.ndarray:
        """The identified ∂R(n+1)/∂u(n) (B̄)."""
        return self.theta[2:].T

    def state_dict(self) -> dict[str, np.ndarray]:
        return {
            "idhp.theta": self.theta.copy(),
            "idhp.P": self.P.copy(),
            "idhp.rls_steps": np.array(self.steps, dtype=np.int64),
        }

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        if "idhp.theta" in state:
            self.theta = np.array(state["idhp.theta"], dtype=float).reshape(4, 2)
            self.P = np.array(state["idhp.P"], dtype=float).reshape(4, 4)
            self.steps = int(state.get("idhp.rls_steps", self.WARMUP))
        self.reset()
