"""The whole VNC control step compiled with numba: one call learns the previous transition and acts.

`controllers.vnc.VNC._learn` is the reference: the same equations in Python and numpy, kept readable and
checked against the array forms `action_gradient` (eq. (14)) and `critic_target` (eq. (18)). This module
repeats them in scalar loops that numba compiles (``cache=True``: compiled once per machine and Python,
then loaded from ``__pycache__``), operating in place on the networks' weight arrays (`controllers.mlp`
layout: W1 (J, 1+I) with the bias in column 0, W2 (K, 1+J)). Products and sums run in the reference's
order; only numpy's matrix products (BLAS) may order their sums differently, so the two paths agree to
rounding (tests/test_vnc_kernel.py: 1e-12 over training runs), not bit for bit.

`step` works on one controller; `step_batch` on N controllers stored along a leading axis (one call for
N robots, `wmr_sim.batched`), through the same `_step_one`, so a batch member gives bit for bit what a
single compiled VNC gives.

Layouts (float64 arrays):

- ``prm`` (`N_PRM`): the settings and the nominal model's constants, `pack_params`; with ``prm[P_USE_JAC]``
  set, Ā and B̄ come from ``prm[P_JAC:P_JAC + 8]`` instead (IDHP's identified model, `controllers.adp.IDHP`);
- ``prev`` (6 + 1 + J_action): the previous transition: v, ω, v_d, ω_d, u_l, u_r (after the clip) and the
  action network's ȳ (eq. (2)) at that step;
- ``diag`` (`N_DIAG`): U(n), λ(n), λ°(n), λ°(n+1) of the last learning step and two values of a failure;
- ``out`` (2): the torques.

The return value is a status: `OK` or one of the failures, which `VNC` turns into the same
`DivergenceError` the reference raises. This module never imports MuJoCo.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from wmr_sim.controllers.nominal import discrete_jacobians, predict_next  # the reference model's eqs. (10), (11)

# ---- status codes returned by the kernels
OK = 0
BAD_TORQUE = 1
"""u(n) not finite (the reference: "torque u(n)"); the learning step before it, if any, is complete."""
BAD_LAMBDA_NEXT = 2
"""λ°(n+1) not finite ("critic output lambda(n+1)"); nothing was updated."""
BAD_TARGET = 3
"""|λ°(n)| ≥ max_weight or NaN ("critic target lambda°(n)"); the weights were updated, the critic synced."""
BAD_WEIGHTS = 4
"""The periodic weight check failed (a weight non-finite or beyond max_weight); `VNC.check_weights` names it.
The learning step, if any, is complete; the transition was not stored (as the reference)."""

# ---- prm layout
P_TS, P_LIM, P_ETA, P_ALPHA, P_BETA, P_MAXW, P_A, P_B, P_C = range(9)
P_XS = 9  # four input scales, 9..12
P_PRED = 13  # 1.0: critic_input = "predicted"
P_DT, P_CV, P_CW, P_BU, P_BW = 14, 15, 16, 17, 18
P_K = 19  # critic_sync_every (read by step_batch; the single step gets its sync flag from VNC)
P_USE_JAC = 20  # 1.0: take Ā, B̄ from P_JAC instead of the nominal model (IDHP writes its identified F, G there)
P_JAC = 21  # a11, a12, a21, a22, b11, b12, b21, b22: 21..28
N_PRM = 29

# ---- diag layout
D_U, D_LAM, D_TARGET, D_LAM_NEXT, D_FAIL = 0, 1, 3, 5, 7
N_DIAG = 9

PREV_HEAD = 6
"""prev[0:6] = v, ω, v_d, ω_d, u_l, u_r; prev[6:] = ȳ of the action network."""


def pack_params(config, model) -> np.ndarray:
    """The `prm` vector of a `VNCConfig` and a `NominalModel` (its constants of eq. (7) and Δ)."""
    p = np.zeros(N_PRM)
    p[P_TS], p[P_LIM], p[P_ETA] = config.torque_scale, config.torque_limit, config.eta
    p[P_ALPHA], p[P_BETA], p[P_MAXW] = config.alpha, config.beta, config.max_weight
    p[P_A], p[P_B], p[P_C] = config.a, config.b, config.c
    p[P_XS : P_XS + 4] = config.input_scale
    p[P_PRED] = 1.0 if config.critic_input == "predicted" else 0.0
    p[P_DT] = model.dt
    p[P_CV], p[P_CW], p[P_BU], p[P_BW] = model.coefficients
    p[P_K] = config.critic_sync_every
    return p


@njit(cache=True)
def _hidden(W1, x0, x1, x2, x3, a, b, ybar):
    """Eq. (2): ȳ = [1, a tanh(b W1 x̄)] with x̄ = [1, x0..x3], written into `ybar`."""
    ybar[0] = 1.0
    for j in range(W1.shape[0]):
        s = W1[j, 0] + W1[j, 1] * x0 + W1[j, 2] * x1 + W1[j, 3] * x2 + W1[j, 4] * x3
        ybar[j + 1] = a * math.tanh(b * s)


@njit(cache=True)
def _output(W2, ybar, c, k):
    """Eq. (3): z̄_k = c Σ_j w_kj ȳ_j."""
    s = 0.0
    for j in range(W2.shape[1]):
        s += W2[k, j] * ybar[j]
    return c * s


@njit(cache=True)
def _weights_bad(W1, W2, mw):
    """True if a weight is non-finite or its magnitude exceeds mw (`VNC.check_weights` on one network)."""
    m = 0.0
    for W in (W1, W2):
        for x in W.flat:
            if not math.isfinite(x):
                return True
            m = max(m, abs(x))
    return m > mw


@njit(cache=True)
def _sync_critic(Ws1, Ws2, Wc1, Wc2):
    """Critic ← shadow critic (every K steps, eq. (16)); loops: slice assignment costs seconds to compile."""
    for j in range(Ws1.shape[0]):
        for i in range(Ws1.shape[1]):
            Wc1[j, i] = Ws1[j, i]
    for k in range(Ws2.shape[0]):
        for j in range(Ws2.shape[1]):
            Wc2[k, j] = Ws2[k, j]


@njit(cache=True)
def _step_one(
    Wa1, Wa2, Ws1, Ws2, Wc1, Wc2, prm, prev, diag, out, yb, ys, v, w, vd, wd, learn_prev, learning, sync, check
):
    """One VNC control step (`VNC.act` with `VNC._learn`), in place. `yb`, `ys`: scratch of length 1 + J.

    learn_prev: complete the learning step of the transition held in `prev`, R(n+1) = (v, ω) measured;
    learning: store this step's transition in `prev`; sync: copy the shadow critic into the critic after
    this learning step; check: run the weight check (the Python side counts n_updates and decides both).
    Returns a status code.
    """
    ts, lim, eta = prm[P_TS], prm[P_LIM], prm[P_ETA]
    a, b, c = prm[P_A], prm[P_B], prm[P_C]
    xs0, xs1, xs2, xs3 = prm[P_XS], prm[P_XS + 1], prm[P_XS + 2], prm[P_XS + 3]
    if learn_prev:
        v0, w0, vd0, wd0, u0, u1 = prev[0], prev[1], prev[2], prev[3], prev[4], prev[5]
        ybar_a = prev[PREV_HEAD:]
        # eq. (11): Ā = e^{AΔ}, B̄ = Γ M⁻¹B at R(n), A = ∂f/∂R of eq. (9)
        cv, cw, bu, bw = prm[P_CV], prm[P_CW], prm[P_BU], prm[P_BW]
        (a11, a12, a21, a22), gamma, (b11, b12, b21, b22) = discrete_jacobians(v0, w0, prm[P_DT], cv, cw, bu, bw)
        if prm[P_USE_JAC] != 0.0:  # an identified model (IDHP, `controllers.adp`): Ā ≈ F, B̄ ≈ G
            a11, a12, a21, a22 = prm[P_JAC], prm[P_JAC + 1], prm[P_JAC + 2], prm[P_JAC + 3]
            b11, b12, b21, b22 = prm[P_JAC + 4], prm[P_JAC + 5], prm[P_JAC + 6], prm[P_JAC + 7]
        v1, w1 = v, w
        if prm[P_PRED] != 0.0:  # eq. (10): R(n+1) = R(n) + Γ f(R(n), u(n)) instead of the measurement
            v1, w1 = predict_next(v0, w0, u0, u1, gamma, cv, cw, bu, bw)
        ev, ew = v0 - vd0, w0 - wd0
        diag[D_U] = 0.25 * (ev * ev + ew * ew)  # eq. (12)

        # λ°(n+1) from the critic at [R(n+1), R_d(n)], eq. (16)
        _hidden(Wc1, v1 * xs0, w1 * xs1, vd0 * xs2, wd0 * xs3, a, b, ys)
        l1, l2 = _output(Wc2, ys, c, 0), _output(Wc2, ys, c, 1)
        if not (math.isfinite(l1) and math.isfinite(l2)):
            diag[D_FAIL], diag[D_FAIL + 1] = l1, l2
            return BAD_LAMBDA_NEXT

        # eq. (14): ∂J/∂u = η B̄ᵀ λ°(n+1); ∂J/∂z = torque_scale ∂J/∂u; no push beyond a saturated motor
        bl0, bl1 = b11 * l1 + b21 * l2, b12 * l1 + b22 * l2
        dz0, dz1 = ts * eta * bl0, ts * eta * bl1
        if (u0 >= lim and dz0 < 0.0) or (u0 <= -lim and dz0 > 0.0):
            dz0 = 0.0
        if (u1 >= lim and dz1 < 0.0) or (u1 <= -lim and dz1 > 0.0):
            dz1 = 0.0

        # eq. (18) with ∂u/∂R(n) from the action network's Jacobian, eq. (6), before its update
        J = Wa1.shape[0]
        ba = b / a
        j00, j01, j10, j11 = 0.0, 0.0, 0.0, 0.0
        for j in range(J):
            y = ybar_a[j + 1]
            slope = ba * (a - y) * (a + y)
            g0 = c * Wa2[0, j + 1] * slope
            g1 = c * Wa2[1, j + 1] * slope
            j00 += g0 * Wa1[j, 1]
            j01 += g0 * Wa1[j, 2]
            j10 += g1 * Wa1[j, 1]
            j11 += g1 * Wa1[j, 2]
        d00, d01 = ts * xs0 * j00, ts * xs1 * j01  # ∂u_0/∂v, ∂u_0/∂ω
        d10, d11 = ts * xs0 * j10, ts * xs1 * j11
        t1 = 0.5 * ev + eta * (a11 * l1 + a21 * l2 + d00 * bl0 + d10 * bl1)
        t2 = 0.5 * ew + eta * (a12 * l1 + a22 * l2 + d01 * bl0 + d11 * bl1)

        # the action network descends on eq. (14) through eqs. (4), (5); x̄ = [1, scaled R(n), R_d(n)]
        x0, x1, x2, x3 = v0 * xs0, w0 * xs1, vd0 * xs2, wd0 * xs3
        alpha = prm[P_ALPHA]
        for j in range(J):
            y = ybar_a[j + 1]
            slope = ba * (a - y) * (a + y)
            back = dz0 * (c * Wa2[0, j + 1] * slope) + dz1 * (c * Wa2[1, j + 1] * slope)
            ab = alpha * back
            Wa1[j, 0] -= ab
            Wa1[j, 1] -= ab * x0
            Wa1[j, 2] -= ab * x1
            Wa1[j, 3] -= ab * x2
            Wa1[j, 4] -= ab * x3
        ac = alpha * c
        for j in range(J + 1):
            Wa2[0, j] -= ac * dz0 * ybar_a[j]
            Wa2[1, j] -= ac * dz1 * ybar_a[j]

        # eqs. (19), (20): the shadow critic at [R(n), R_d(n)] descends on E(n) toward λ°(n)
        _hidden(Ws1, x0, x1, x2, x3, a, b, ys)
        lam0, lam1 = _output(Ws2, ys, c, 0), _output(Ws2, ys, c, 1)
        e0, e1 = lam0 - t1, lam1 - t2
        beta = prm[P_BETA]
        for j in range(Ws1.shape[0]):
            y = ys[j + 1]
            back = c * (e0 * Ws2[0, j + 1] + e1 * Ws2[1, j + 1]) * (ba * (a - y) * (a + y))
            bb = beta * back
            Ws1[j, 0] -= bb
            Ws1[j, 1] -= bb * x0
            Ws1[j, 2] -= bb * x1
            Ws1[j, 3] -= bb * x2
            Ws1[j, 4] -= bb * x3
        bc = beta * c
        for j in range(Ws1.shape[0] + 1):
            Ws2[0, j] -= bc * e0 * ys[j]
            Ws2[1, j] -= bc * e1 * ys[j]
        if sync:  # every K steps: critic ← shadow critic
            _sync_critic(Ws1, Ws2, Wc1, Wc2)
        diag[D_LAM], diag[D_LAM + 1] = lam0, lam1
        diag[D_TARGET], diag[D_TARGET + 1] = t1, t2
        diag[D_LAM_NEXT], diag[D_LAM_NEXT + 1] = l1, l2
        mw = prm[P_MAXW]
        if not (abs(t1) < mw and abs(t2) < mw):  # also catches NaN
            diag[D_FAIL], diag[D_FAIL + 1] = t1, t2
            return BAD_TARGET

    # the action network at [R(n), R_d(n)], eqs. (2), (3); torques in units of torque_scale, clipped
    _hidden(Wa1, v * xs0, w * xs1, vd * xs2, wd * xs3, a, b, yb)
    u0 = ts * _output(Wa2, yb, c, 0)
    u1 = ts * _output(Wa2, yb, c, 1)
    if not (math.isfinite(u0) and math.isfinite(u1)):
        diag[D_FAIL], diag[D_FAIL + 1] = u0, u1
        return BAD_TORQUE
    u0, u1 = min(max(u0, -lim), lim), min(max(u1, -lim), lim)
    out[0], out[1] = u0, u1
    if learning:
        if check and (_weights_bad(Wa1, Wa2, prm[P_MAXW]) or _weights_bad(Ws1, Ws2, prm[P_MAXW])):
            return BAD_WEIGHTS
        prev[0], prev[1], prev[2], prev[3], prev[4], prev[5] = v, w, vd, wd, u0, u1
        for j in range(yb.shape[0]):
            prev[PREV_HEAD + j] = yb[j]
    return OK


@njit(cache=True)
def step(Wa1, Wa2, Ws1, Ws2, Wc1, Wc2, prm, prev, diag, out, scratch, v, w, vd, wd, learn_prev, learning, sync, check):
    """One controller's step (see `_step_one`); `scratch` (2, 1 + max J)."""
    return _step_one(
        Wa1,
        Wa2,
        Ws1,
        Ws2,
        Wc1,
        Wc2,
        prm,
        prev,
        diag,
        out,
        scratch[0, : Wa2.shape[1]],
        scratch[1, : Ws2.shape[1]],
        v,
        w,
        vd,
        wd,
        learn_prev,
        learning,
        sync,
        check,
    )


@njit(cache=True)
def step_batch(
    Wa1, Wa2, Ws1, Ws2, Wc1, Wc2, prm, prev, diag, out, status, n_updates, R, Rd, active, learn_prev, learning, every
):
    """N controllers' steps: every array has a leading batch axis (prm (N, N_PRM), R and R_d (N, 2)).

    Member i is skipped unless `active[i]` (a diverged robot). As `VNC.act` does for one controller, the
    kernel decides each member's critic sync (every K = prm[i, P_K] learning steps) and weight check (every
    `every`), and counts its learning steps in `n_updates[i]`. Writes `status[i]`; returns the number of
    failures in this call.
    """
    n_fail = 0
    ya = np.empty(Wa2.shape[2])
    yc = np.empty(Ws2.shape[2])
    for i in range(Wa1.shape[0]):
        if not active[i]:
            continue
        n1 = n_updates[i] + 1 if learn_prev else n_updates[i]
        st = _step_one(
            Wa1[i],
            Wa2[i],
            Ws1[i],
            Ws2[i],
            Wc1[i],
            Wc2[i],
            prm[i],
            prev[i],
            diag[i],
            out[i],
            ya,
            yc,
            R[i, 0],
            R[i, 1],
            Rd[i, 0],
            Rd[i, 1],
            learn_prev,
            learning,
            learn_prev and n1 % int(prm[i, P_K]) == 0,
            learning and n1 % every == 0,
        )
        status[i] = st
        if st != BAD_LAMBDA_NEXT:  # every other outcome completed the learning step (as VNC._raise counts)
            n_updates[i] = n1
        if st != OK:
            n_fail += 1
    return n_fail
