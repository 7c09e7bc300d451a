"""The adaptive-critic family on one interface: HDP, GDHP, ADHDP and IDHP beside the paper's DHP (`controllers.vnc`).

Every design keeps the VNC's action network [v, ω, v_d, ω_d] → (τ_l, τ_r), its acting (the clip at the torque
limit, the divergence checks), its critic/shadow-critic pair (the critic a copy of the shadow critic every K
steps, eq. (16)), checkpoints and resume; only the critic's meaning and the learning step differ. In the paper's
notation (U of eq. (12), η, B̄ and Ā of eq. (11), x = [R(n), R_d(n)], x⁺ = [R(n+1), R_d(n)]):

- **HDP** (`HDP`): the critic estimates J: Ĵ(x). Action: descend ∂(U(n) + η Ĵ(x⁺))/∂u(n) = η B̄ᵀ ∂Ĵ/∂R(n+1)
  (U does not depend on u); critic target J°(n) = U(n) + η Ĵ(x⁺), shadow-critic error ½ (Ĵ(x) − J°)².
- **GDHP** (`GDHP`): one critic with outputs [Ĵ, λ_v, λ_ω], trained on both targets (Prokhorov & Wunsch 1997):
  J° as HDP's, λ° as DHP's eq. (18) from the critic's λ outputs; error ½ w (Ĵ − J°)² + ½ (1 − w) ‖λ − λ°‖²,
  w = `VNCConfig.gdhp_weight`. Action: DHP's eq. (14) through the λ outputs.
- **ADHDP** (`ADHDP`): the critic is action-dependent, Q̂(x, u/τ_s) (τ_s = `torque_scale`, so its inputs are
  O(1)); action: descend ∂Q̂(x, u(n))/∂u(n) from the shadow critic — no plant model anywhere in the action
  update; target Q°(n) = U(n) + η Q̂(x⁺, u⁺) with u⁺ the action network's (clipped) answer at x⁺.
- **IDHP** (`IDHP`): DHP with Ā, B̄ taken from an incremental model identified online by recursive least squares
  (Zhou, van Kampen & Chu 2018): R(n+1) − R(n) ≈ F (R(n) − R(n−1)) + G (u(n) − u(n−1)), the first-order
  expansion of the plant about the previous step, so Ā ≈ F, B̄ ≈ G. θ = [F G]ᵀ is updated before each learning
  step with forgetting γ (`rls_forgetting`) from P(0) = δ I (`rls_covariance`), θ(0) = [I 0]ᵀ, the trace of P
  capped at 4 δ (bounded covariance against wind-up when the loop settles). It needs no Table-1 parameter at
  all; it needs excitation (`VNCConfig.excitation`) to identify G from a random initial action.

`make_vnc` builds the design a `VNCConfig` names. Every design has a compiled step (`VNCConfig.kernel`, the
default): IDHP runs in DHP's (`controllers.vnc_kernel`, with its identified Ā, B̄), HDP, GDHP and ADHDP in
`controllers.adp_kernel`; each class's `_learn` is the readable reference the kernels are tested against.
Never imports MuJoCo.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from wmr_sim.controllers import adp_kernel
from wmr_sim.controllers import vnc_kernel as _k
from wmr_sim.controllers.nominal import NominalModel
from wmr_sim.controllers.vnc import VNC, DivergenceError, VNCConfig, excite
from wmr_sim.controllers.vnc_plus import PLUS_CLASSES, VARIANTS, DHPPlus


def _finite(*vals: float) -> bool:
    return all(math.isfinite(v) for v in vals)


class _Excited(VNC):
    """A design that adds the white torque `VNCConfig.excitation` to its requests while learning (the
    generator is drawn from the controller's own, after the initial weights: seeds stay reproducible)."""

    def __init__(self, config: VNCConfig, *, model: NominalModel, rng: np.random.Generator) -> None:
        super().__init__(config, model=model, rng=rng)
        self._noise = np.random.default_rng(rng.integers(2**63))

    def _excite(self, u0: float, u1: float) -> tuple[float, float]:
        return excite(self._noise, self.config.excitation, self._lim, u0, u1)

    def _descend_action(self, dz0: float, dz1: float, u0: float, u1: float, xbar_a, ybar_a) -> None:
        """The action network's step −α ∂/∂w for an output gradient dz (no push beyond a saturated motor)."""
        lim = self._lim
        if (u0 >= lim and dz0 < 0.0) or (u0 <= -lim and dz0 > 0.0):
            dz0 = 0.0
        if (u1 >= lim and dz1 < 0.0) or (u1 <= -lim and dz1 > 0.0):
            dz1 = 0.0
        act = self.action
        dW1, dW2 = act.gradients(np.array((dz0, dz1)), xbar_a, ybar_a)
        act.W1 -= self._alpha * dW1
        act.W2 -= self._alpha * dW2

    def _act_compiled(self, v: float, w: float, vd: float, wd: float) -> np.ndarray:
        """The compiled step, then the excitation (stored as the transition's u(n), as the reference does)."""
        out = super()._act_compiled(v, w, vd, wd)
        if self.learning and self.config.excitation > 0.0:
            u0, u1 = self._excite(float(out[0]), float(out[1]))
            self._prev_buf[4], self._prev_buf[5] = u0, u1
            out = np.array((u0, u1))
        return out


class _Compiled(_Excited):
    """The designs whose compiled step is `controllers.adp_kernel.step` (HDP, GDHP, ADHDP); `_FAILS` names each
    failure status as the reference `_learn` does: (quantity, number of values)."""

    HAS_KERNEL = True
    _FAILS: dict[int, tuple[str, int]] = {}

    def __init__(self, config: VNCConfig, *, model: NominalModel, rng: np.random.Generator) -> None:
        super().__init__(config, model=model, rng=rng)
        if self._compiled:
            self._code = adp_kernel.CODES[config.design]
            self._diag = np.zeros(adp_kernel.N_DIAG)
            self._wJ = float(config.gdhp_weight)

    def _kernel_step(self, v, w, vd, wd, learn_prev, learning, sync, check) -> int:
        a, s, c = self.action, self.shadow_critic, self.critic
        return adp_kernel.step(
            self._code,
            a.W1,
            a.W2,
            s.W1,
            s.W2,
            c.W1,
            c.W2,
            self._prm,
            self._wJ,
            self._prev_buf,
            self._diag,
            self._out,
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
        if status in self._FAILS:
            name, n = self._FAILS[status]
            fail = [float(x) for x in self._diag[adp_kernel.D_FAIL : adp_kernel.D_FAIL + n]]
            if status == _k.BAD_TARGET:
                self.n_updates = n1  # the learning step completed
                name = f"{name} (limit max_weight={self._max_weight})"
            raise DivergenceError(name, fail)
        super()._raise(status, n1)


class _ScalarCritic(_Compiled):
    """Shared by the designs whose critic has a scalar output (HDP, ADHDP): the bookkeeping after an update."""

    CRITIC_OUT = 1

    def _finish(self, target: float, estimate, xbar_s, ybar_s, lam) -> None:
        """The shadow critic's step −β (Ĵ − J°) ∂Ĵ/∂w at its last forward pass, the sync, the diagnostics."""
        sc = self.shadow_critic
        dW1, dW2 = sc.gradients(np.array((float(estimate[0]) - target,)), xbar_s, ybar_s)
        sc.W1 -= self._beta * dW1
        sc.W2 -= self._beta * dW2
        estimate = float(estimate[0])
        self.last_lam_next = np.asarray(lam, dtype=float)
        self.n_updates += 1
        if self.n_updates % self._sync_every == 0:
            self.critic.copy_weights_from(self.shadow_critic)
        self.last_lam = np.asarray(lam, dtype=float)
        self.last_lam_target = np.array((target, estimate))
        mw = self._max_weight
        if not abs(target) < mw:
            raise DivergenceError(f"critic target (limit max_weight={mw})", [target])  # as `_FAILS`

    def _predict(self, v, w, v1, w1, u0, u1):
        if self._predicted:
            (v1, w1), _, _ = self.model.predict_floats(v, w, u0, u1)
        return v1, w1


class HDP(_ScalarCritic):
    """Heuristic dynamic programming: the critic estimates J (module docstring)."""

    _FAILS = {_k.BAD_LAMBDA_NEXT: ("critic output J(n+1)", 3), _k.BAD_TARGET: ("critic target", 1)}

    def _learn(self, v1: float, w1: float) -> None:
        (v, w, vd, wd), x, xbar_a, ybar_a, u0, u1 = self._prev
        eta, ts = self._eta, self._ts
        _, (b11, b12, b21, b22) = self.model.jacobians_floats(v, w)  # B̄ of eq. (11)
        v1, w1 = self._predict(v, w, v1, w1, u0, u1)
        ev, ew = v - vd, w - wd
        U = 0.25 * (ev * ev + ew * ew)  # eq. (12)
        self.last_utility = U
        x_c = np.array((v1, w1, vd, wd)) * self._xs
        J1, _, ybar_c = self.critic.forward(x_c)
        J1 = float(J1[0])
        jin = self.critic.input_jacobian(ybar_c)
        g0, g1 = float(jin[0, 0]) * self._xs[0], float(jin[0, 1]) * self._xs[1]  # ∂Ĵ(n+1)/∂R(n+1)
        if not _finite(J1, g0, g1):
            raise DivergenceError("critic output J(n+1)", [J1, g0, g1])
        # ∂(U + η Ĵ(n+1))/∂u = η B̄ᵀ ∂Ĵ/∂R(n+1); through the output scale ∂/∂z = torque_scale ∂/∂u
        dz0 = ts * eta * (b11 * g0 + b21 * g1)
        dz1 = ts * eta * (b12 * g0 + b22 * g1)
        self._descend_action(dz0, dz1, u0, u1, xbar_a, ybar_a)
        Jn, xbar_s, ybar_s = self.shadow_critic.forward(x)
        self._finish(U + eta * J1, Jn, xbar_s, ybar_s, lam=(g0, g1))


class ADHDP(_ScalarCritic):
    """Action-dependent HDP: the critic Q̂(R, R_d, u) (module docstring); no model in the action update."""

    CRITIC_IN = 6
    _FAILS = {_k.BAD_LAMBDA_NEXT: ("critic output Q(n+1)", 1), _k.BAD_TARGET: ("critic target", 1)}

    def _q_input(self, x: np.ndarray, u0: float, u1: float) -> np.ndarray:
        return np.concatenate([x, (u0 / self._ts, u1 / self._ts)])

    def _learn(self, v1: float, w1: float) -> None:
        (v, w, vd, wd), x, xbar_a, ybar_a, u0, u1 = self._prev
        eta, ts, lim = self._eta, self._ts, self._lim
        v1, w1 = self._predict(v, w, v1, w1, u0, u1)
        ev, ew = v - vd, w - wd
        U = 0.25 * (ev * ev + ew * ew)  # eq. (12)
        self.last_utility = U
        x1 = np.array((v1, w1, vd, wd)) * self._xs
        z1, _, _ = self.action.forward(x1)  # u⁺: what the action network would do at R(n+1)
        n0 = min(max(ts * float(z1[0]), -lim), lim)
        n1 = min(max(ts * float(z1[1]), -lim), lim)
        Q1 = float(self.critic.forward(self._q_input(x1, n0, n1))[0][0])
        if not _finite(Q1):
            raise DivergenceError("critic output Q(n+1)", [Q1])
        sc = self.shadow_critic
        Qn, xbar_s, ybar_s = sc.forward(self._q_input(x, u0, u1))
        jin = sc.input_jacobian(ybar_s)  # ∂Q̂/∂(u/τ_s) in columns 4, 5 = ∂Q̂/∂z of the action network
        dz0, dz1 = float(jin[0, 4]), float(jin[0, 5])
        self._descend_action(dz0, dz1, u0, u1, xbar_a, ybar_a)
        self._finish(U + eta * Q1, Qn, xbar_s, ybar_s, lam=(dz0 / ts, dz1 / ts))  # λ shown: ∂Q̂/∂u, as the plus


class GDHP(_Compiled):
    """Globalized DHP: one critic with outputs [Ĵ, λ_v, λ_ω] trained on both targets (module docstring)."""

    CRITIC_OUT = 3
    _FAILS = {
        _k.BAD_LAMBDA_NEXT: ("critic output (J, lambda)(n+1)", 3),
        _k.BAD_TARGET: ("critic target (J, lambda)°(n)", 3),
    }

    def _learn(self, v1: float, w1: float) -> None:
        (v, w, vd, wd), x, xbar_a, ybar_a, u0, u1 = self._prev
        eta, ts, wJ = self._eta, self._ts, self.config.gdhp_weight
        (a11, a12, a21, a22), (b11, b12, b21, b22) = self.model.jacobians_floats(v, w)  # eq. (11)
        if self._predicted:
            (v1, w1), _, _ = self.model.predict_floats(v, w, u0, u1)
        ev, ew = v - vd, w - wd
        U = 0.25 * (ev * ev + ew * ew)  # eq. (12)
        self.last_utility = U
        out1, _, _ = self.critic.forward(np.array((v1, w1, vd, wd)) * self._xs)
        J1, l1, l2 = float(out1[0]), float(out1[1]), float(out1[2])
        if not _finite(J1, l1, l2):
            raise DivergenceError("critic output (J, lambda)(n+1)", [J1, l1, l2])
        bl0, bl1 = b11 * l1 + b21 * l2, b12 * l1 + b22 * l2  # (B̄ᵀ λ°(n+1))_k, eq. (14)
        dz0, dz1 = ts * eta * bl0, ts * eta * bl1
        act = self.action
        jin = act.input_jacobian(ybar_a)  # eq. (6), for ∂u/∂R(n) in eq. (18), before the action's update
        sv, sw = float(self._xs[0]), float(self._xs[1])
        d00, d01 = ts * sv * float(jin[0, 0]), ts * sw * float(jin[0, 1])
        d10, d11 = ts * sv * float(jin[1, 0]), ts * sw * float(jin[1, 1])
        t1 = 0.5 * ev + eta * (a11 * l1 + a21 * l2 + d00 * bl0 + d10 * bl1)  # eq. (18)
        t2 = 0.5 * ew + eta * (a12 * l1 + a22 * l2 + d01 * bl0 + d11 * bl1)
        tJ = U + eta * J1
        self._descend_action(dz0, dz1, u0, u1, xbar_a, ybar_a)
        sc = self.shadow_critic
        out, xbar_s, ybar_s = sc.forward(x)
        err = np.array(
            (wJ * (float(out[0]) - tJ), (1.0 - wJ) * (float(out[1]) - t1), (1.0 - wJ) * (float(out[2]) - t2))
        )
        dW1, dW2 = sc.gradients(err, xbar_s, ybar_s)
        sc.W1 -= self._beta * dW1
        sc.W2 -= self._beta * dW2
        self.n_updates += 1
        if self.n_updates % self._sync_every == 0:
            self.critic.copy_weights_from(sc)
        self.last_lam, self.last_lam_next = out[1:3].copy(), np.array((l1, l2))
        self.last_lam_target = np.array((t1, t2))
        mw = self._max_weight
        if not (abs(t1) < mw and abs(t2) < mw and abs(tJ) < mw):
            raise DivergenceError(f"critic target (J, lambda)°(n) (limit max_weight={mw})", [tJ, t1, t2])


@njit(cache=True)
def _rls_step(theta, P, d0, d1, du0, du1, y0, y1, gam, cap):
    """One least-squares step with forgetting γ, in place: θ (4, 2), P (4, 4), φ = [ΔR; Δu], y = ΔR(n+1); the
    trace of P capped at `cap`. Loops (numba): the numpy form cost ~40 µs a step, more than the DHP step."""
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


class _Identified:
    """The incremental model IDHP identifies online (module docstring), shared by `IDHP` and `IDHPPlus`: θ = [F G]ᵀ,
    P, the least-squares steps so far, the warm-up, checkpoints. Mixed in before a VNC class."""

    WARMUP = 50
    """RLS updates (1 s of excited driving) before the networks learn on the identified model: the first few
    estimates from a random action can have G's signs wrong (measured: seed 1 diverged in its first cycle)."""

    def __init__(self, config: VNCConfig, *, model: NominalModel, rng: np.random.Generator) -> None:
        super().__init__(config, model=model, rng=rng)
        self.theta = np.vstack([np.eye(2), np.zeros((2, 2))])  # [F G]ᵀ: ΔR(n+1)ᵀ ≈ [ΔR(n)ᵀ Δu(n)ᵀ] θ
        self.P = config.rls_covariance * np.eye(4)
        self.rls_steps = 0
        """Least-squares updates so far (the networks learn after `WARMUP` of them)."""

    def reset(self) -> None:
        super().reset()
        self._last = None  # (R(n−1), u(n−1)) of the previous learning step in this episode

    def rls_update(self, dR, du, dR_next) -> None:
        """One recursive-least-squares step with forgetting for ΔR(n+1) ≈ F ΔR(n) + G Δu(n) (`_rls_step`).
        Bounded covariance: with forgetting and a settled loop (ΔR, Δu → 0) P grows without bound ("covariance
        wind-up": measured 1e16 and indefinite after 12 cycles on MuJoCo, then θ is garbage); its trace is
        capped at 4 × the initial covariance."""
        _rls_step(
            self.theta,
            self.P,
            float(dR[0]),
            float(dR[1]),
            float(du[0]),
            float(du[1]),
            float(dR_next[0]),
            float(dR_next[1]),
            self.config.rls_forgetting,
            4.0 * self.config.rls_covariance,
        )

    @property
    def F(self) -> np.ndarray:
        """The identified ∂R(n+1)/∂R(n) (Ā)."""
        return self.theta[:2].T

    @property
    def G(self) -> np.ndarray:
        """The identified ∂R(n+1)/∂u(n) (B̄)."""
        return self.theta[2:].T

    def _jacobians(self, v, w, v1, w1, u0, u1):
        """One least-squares step for the transition (R(n), u(n)) → R(n+1) = (v1, ω1) (after the first of an
        episode); returns the identified Ā ≈ F, B̄ ≈ G as float tuples (eq. (11)'s layout)."""
        if self._last is not None:
            vp, wp, up0, up1 = self._last
            self.rls_update((v - vp, w - wp), (u0 - up0, u1 - up1), (v1 - v, w1 - w))
            self.rls_steps += 1
        self._last = (v, w, u0, u1)
        t = self.theta  # [F G]ᵀ: F[i, j] = t[j, i], G[i, j] = t[2 + j, i]
        out = (t[0, 0], t[1, 0], t[0, 1], t[1, 1]), (t[2, 0], t[3, 0], t[2, 1], t[3, 1])
        if not (math.isfinite(sum(out[0])) and math.isfinite(sum(out[1])) and math.isfinite(self.P[0, 0])):
            raise DivergenceError("IDHP incremental model (RLS)", "non-finite")
        return out

    def state_dict(self) -> dict[str, np.ndarray]:
        out = super().state_dict()
        out["idhp.theta"], out["idhp.P"] = self.theta.copy(), self.P.copy()
        out["idhp.rls_steps"] = np.array(self.rls_steps, dtype=np.int64)
        return out

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        super().load_state_dict(state)
        if "idhp.theta" in state:
            self.theta = np.array(state["idhp.theta"], dtype=float).reshape(4, 2)
            self.P = np.array(state["idhp.P"], dtype=float).reshape(4, 4)
            self.rls_steps = int(state.get("idhp.rls_steps", self.WARMUP))


class IDHP(_Identified, _Excited):
    """DHP on an incremental model identified online by recursive least squares (module docstring). Compiled like
    DHP (`VNCConfig.kernel`): the least squares in `_rls_step`, the DHP step in the kernel with Ā, B̄ = F, G."""

    HAS_KERNEL = True

    def __init__(self, config: VNCConfig, *, model: NominalModel, rng: np.random.Generator) -> None:
        super().__init__(config, model=model, rng=rng)
        if self._compiled:  # the kernel takes Ā, B̄ from prm[P_JAC:], written before each learning step
            self._prm[_k.P_USE_JAC] = 1.0

    def _learn(self, v1: float, w1: float) -> None:
        if self.rls_steps < self.WARMUP:
            (v, w, _, _), _, _, _, u0, u1 = self._prev
            self._jacobians(v, w, v1, w1, u0, u1)  # identify only
            return
        super()._learn(v1, w1)

    def _act_compiled(self, v: float, w: float, vd: float, wd: float) -> np.ndarray:
        """`VNC._act_compiled` with the identified model: the least-squares step for the transition the kernel
        is about to learn, F and G written into its parameters, the excitation added after it acts."""
        held = self._prev
        if self.learning and held is not None:
            pb = self._prev_buf
            warm = self.rls_steps < self.WARMUP
            (a11, a12, a21, a22), (b11, b12, b21, b22) = self._jacobians(pb[0], pb[1], v, w, pb[4], pb[5])
            self._prm[_k.P_JAC : _k.P_JAC + 8] = (a11, a12, a21, a22, b11, b12, b21, b22)
            if warm:  # identify only, as `_learn` during the warm-up
                self._prev = None
        return super()._act_compiled(v, w, vd, wd)  # the excitation added after it acts (`_Excited`)


class IDHPPlus(_Identified, DHPPlus):
    """IDHP with the VNC's options (`controllers.vnc_plus`): DHPPlus's step on the incremental model IDHP identifies
    (the same least squares, warm-up and excitation as `IDHP`), compiled like it (Ā, B̄ written into the step's
    options before each learning step)."""

    def __init__(self, config: VNCConfig, *, model: NominalModel, rng: np.random.Generator) -> None:
        super().__init__(config, model=model, rng=rng)
        self._jac = None

    def _before_learn(self, v: float, w: float) -> None:
        """The least-squares step for the held transition (IDHP's), its F, G for this learning step; during the
        warm-up the step only identifies."""
        if self._plus_compiled:
            pb = self._prev_buf
            v0, w0, u0, u1 = pb[0], pb[1], pb[6], pb[7]
        else:
            (v0, w0, _, _), _, _, _, _, u0, u1, _ = self._prev
        warm = self.rls_steps < self.WARMUP
        self._jac = self._jacobians(v0, w0, v, w, u0, u1)
        if self._plus_compiled:
            self._opt[7] = 1.0
            self._opt[8:16] = (*self._jac[0], *self._jac[1])
        if warm:
            self._prev = None

    def _model_jacobians(self, v: float, w: float):
        return self._jac


CLASSES = {"dhp": VNC, "hdp": HDP, "gdhp": GDHP, "adhdp": ADHDP, "idhp": IDHP}
"""`VNCConfig.design` → the class."""


def make_vnc(config: VNCConfig, *, model: NominalModel, rng: np.random.Generator) -> VNC:
    """The velocity neuro-controller of the design `config.design` names (DHP: `controllers.vnc.VNC` itself; with
    any of the options preview, memory, effort: `controllers.vnc_plus.DHPPlus` or its HDP, GDHP, ADHDP siblings
    (`PLUS_CLASSES`), `IDHPPlus` for IDHP)."""
    if config.has_options:
        cls = IDHPPlus if config.design == "idhp" else PLUS_CLASSES[config.design]
        return cls(config, model=model, rng=rng)
    return CLASSES[config.design](config, model=model, rng=rng)


TUNED: dict[str, dict] = {
    "dhp": {"alpha": 0.8, "beta": 0.1},
    "hdp": {"alpha": 0.001, "beta": 0.1},
    "gdhp": {"alpha": 0.8, "beta": 0.1},
    "adhdp": {"alpha": 0.0001, "beta": 0.01, "excitation": 1.0},
    "idhp": {"alpha": 0.3, "beta": 0.01, "excitation": 1.0},
}
"""Each design's learning rates as `benchmarks/design_grid.py` chose them (α × β, 100 eq. (27) cycles on MuJoCo,
seeds 0–2, the lowest mean score among the points where no seed diverged; scores in docs/results.md), for
`wmr compare --designs` and the designs of a sweep. The same rule for DHP picks β 0.1 over its default 0.01 (mean
score 4.34 against 4.66); `VNCConfig`'s defaults — what `wmr train` uses — stay the paper-tested ones."""


def tuned_config(base: VNCConfig, design: str) -> VNCConfig:
    """`base` with `design` and that design's tuned rates (`TUNED`)."""
    import dataclasses

    if design not in TUNED:
        raise ValueError(f"unknown design {design!r}; choose from {list(TUNED)}")
    return dataclasses.replace(base, design=design, **TUNED[design])


PLUS_TUNED: dict[str, dict] = {
    "dhp": {"beta": 0.01},
    "gdhp": {"beta": 0.01, "gdhp_weight": 0.2},
    "idhp": {},
    "hdp": {"beta": 0.01},
    "adhdp": {},
}
"""Each design's rates with the options preview + memory, over its `TUNED` ones (benchmarks/vnc_options.py, seeds 0–2,
500 cycles on MuJoCo; docs/results.md): DHP learns with the paper-tested β 0.01 ("dhp_plus" is then configs/dhp-
plus.toml exactly); GDHP with β 0.01 and the J error weighed 0.2 (at its β 0.1 the J target passed `max_weight` in the
first cycle for 2 of 3 seeds; β 0.01 at weight 0.5 settled eq. (28) at 0.0070 m/s, at 0.2 0.0010); HDP with β 0.01 (2
of 3 seeds diverged at β 0.1, none at 0.01); ADHDP keeps its rates (with the options its Q target diverged for 2 of 3
seeds, for 3 of 3 at β 0.001); IDHP its own."""

PLUS_DESIGNS = tuple(f"{d}_plus" for d in TUNED)
"""The designs with the options, as `wmr compare --designs` and sweeps name them."""


def design_overrides(name: str) -> dict:
    """The settings the design `name` learns with over `[vnc]` (beside ``design``): a design of `TUNED`, its tuned
    rates; ``<design>_plus``, those with preview and memory (`controllers.vnc_plus.VARIANTS["plus"]`) and its
    `PLUS_TUNED` rates."""
    if name in PLUS_DESIGNS:
        design = name.removesuffix("_plus")
        return {**TUNED[design], **VARIANTS["plus"], **PLUS_TUNED[design]}
    if name not in TUNED:
        raise ValueError(f"unknown design {name!r}; choose from {list(TUNED) + list(PLUS_DESIGNS)}")
    return TUNED[name]


def design_config(base: VNCConfig, name: str) -> VNCConfig:
    """`base` as the design `name` (a design of `TUNED` or ``<design>_plus``) learns: `design_overrides`."""
    import dataclasses

    return dataclasses.replace(base, design=name.removesuffix("_plus"), **design_overrides(name))
