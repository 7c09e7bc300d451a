"""The compiled control step of HDP, GDHP and ADHDP (`controllers.adp`): one numba call learns the previous
transition and acts, as `controllers.vnc_kernel` does for DHP (and IDHP, whose step is DHP's on its identified
model).

The Python `_learn` of each design class is the reference; this module repeats it in scalar loops operating in
place on the networks' weights (`controllers.mlp` layout: W1 (J, 1+I) with the bias in column 0, W2 (K, 1+J)),
products and sums in the reference's order but for numpy's matrix products, so the two paths agree to rounding
(tests/test_adp.py: 1e-9 over training cycles), not bit for bit. The buffers are `controllers.vnc_kernel`'s
(`prm`, `prev`, `out`, its status codes); `diag` has three failure values (N_DIAG), as a GDHP critic has three
outputs. Excitation (`VNCConfig.excitation`) is added by the caller after the step, as in the reference. This
module never imports MuJoCo.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from wmr_sim.controllers.nominal import discrete_jacobians, predict_next
from wmr_sim.controllers.vnc_kernel import (
    BAD_LAMBDA_NEXT,
    BAD_TARGET,
    BAD_TORQUE,
    BAD_WEIGHTS,
    OK,
    P_A,
    P_ALPHA,
    P_B,
    P_BETA,
    P_BU,
    P_BW,
    P_C,
    P_CV,
    P_CW,
    P_DT,
    P_ETA,
    P_LIM,
    P_MAXW,
    P_PRED,
    P_TS,
    P_XS,
    PREV_HEAD,
    _hidden,
    _output,
    _sync_critic,
    _weights_bad,
)

HDP, GDHP, ADHDP = 1, 2, 3
"""Design codes of `step`."""
CODES = {"hdp": HDP, "gdhp": GDHP, "adhdp": ADHDP}

D_FAIL = 7
N_DIAG = 10
"""diag: U(n), λ(n), λ°(n), λ°(n+1) as `controllers.vnc_kernel`, then three values of a failure."""


@njit(cache=True)
def _forward(W1, W2, x, a, b, c, ybar, z):
    """Eqs. (2), (3) for any number of inputs: ȳ into `ybar`, z̄ into `z`."""
    ybar[0] = 1.0
    for j in range(W1.shape[0]):
        s = W1[j, 0]
        for i in range(x.shape[0]):
            s += W1[j, i + 1] * x[i]
        ybar[j + 1] = a * math.tanh(b * s)
    for k in range(W2.shape[0]):
        s = 0.0
        for j in range(W2.shape[1]):
            s += W2[k, j] * ybar[j]
        z[k] = c * s


@njit(cache=True)
def _input_jacobian(W1, W2, ybar, a, b, c, k, i):
    """Eq. (6): ∂z̄_k/∂x_i (input i counted from 0, the bias left out)."""
    ba = b / a
    s = 0.0
    for j in range(W1.shape[0]):
        y = ybar[j + 1]
        s += c * W2[k, j + 1] * (ba * (a - y) * (a + y)) * W1[j, i + 1]
    return s


@njit(cache=True)
def _descend(W1, W2, x, ybar, gz, a, b, c, rate):
    """W ← W − rate Σ_k gz_k ∂z̄_k/∂W (eqs. (4), (5)) at the forward pass (x, ȳ); W1's step from W2 before it moves."""
    ba = b / a
    for j in range(W1.shape[0]):
        y = ybar[j + 1]
        s = 0.0
        for k in range(W2.shape[0]):
            s += gz[k] * W2[k, j + 1]
        rb = rate * (c * s * (ba * (a - y) * (a + y)))
        W1[j, 0] -= rb
        for i in range(x.shape[0]):
            W1[j, i + 1] -= rb * x[i]
    for k in range(W2.shape[0]):
        rc = rate * c * gz[k]
        for j in range(W2.shape[1]):
            W2[k, j] -= rc * ybar[j]


@njit(cache=True)
def _unsaturated(dz, u0, u1, lim):
    """No push beyond a saturated motor (descent moves u by −dz), as `controllers.adp._Excited._descend_action`."""
    if (u0 >= lim and dz[0] < 0.0) or (u0 <= -lim and dz[0] > 0.0):
        dz[0] = 0.0
    if (u1 >= lim and dz[1] < 0.0) or (u1 <= -lim and dz[1] > 0.0):
        dz[1] = 0.0


@njit(cache=True)
def _learn(design, Wa1, Wa2, Ws1, Ws2, Wc1, Wc2, prm, wJ, prev, diag, v, w, sync):
    """One learning step of `design` for the transition held in `prev`, R(n+1) = (v, ω) measured. Returns a status."""
    ts, lim, eta = prm[P_TS], prm[P_LIM], prm[P_ETA]
    a, b, c = prm[P_A], prm[P_B], prm[P_C]
    xs = prm[P_XS : P_XS + 4]
    v0, w0, vd0, wd0, u0, u1 = prev[0], prev[1], prev[2], prev[3], prev[4], prev[5]
    ybar_a = prev[PREV_HEAD:]
    cv, cw, bu, bw = prm[P_CV], prm[P_CW], prm[P_BU], prm[P_BW]
    (a11, a12, a21, a22), gamma, (b11, b12, b21, b22) = discrete_jacobians(v0, w0, prm[P_DT], cv, cw, bu, bw)
    v1, w1 = v, w
    if prm[P_PRED] != 0.0:  # eq. (10) instead of the measurement
        v1, w1 = predict_next(v0, w0, u0, u1, gamma, cv, cw, bu, bw)
    ev, ew = v0 - vd0, w0 - wd0
    U = 0.25 * (ev * ev + ew * ew)  # eq. (12)
    diag[0] = U
    ni = Ws1.shape[1] - 1
    x = np.empty(ni)  # the shadow critic's input at n: [R(n), R_d(n)] scaled (ADHDP: and u(n)/τ_s)
    x[0], x[1], x[2], x[3] = v0 * xs[0], w0 * xs[1], vd0 * xs[2], wd0 * xs[3]
    xa = x[:4]  # the action network's input at n
    x1 = np.empty(ni)  # the critic's input at n+1
    x1[0], x1[1], x1[2], x1[3] = v1 * xs[0], w1 * xs[1], vd0 * xs[2], wd0 * xs[3]
    ko = Ws2.shape[0]
    yc = np.empty(Wc2.shape[1])
    ys = np.empty(Ws2.shape[1])
    zc = np.empty(ko)
    zs = np.empty(ko)
    dz = np.empty(2)
    err = np.empty(ko)
    if design == ADHDP:
        ya1 = np.empty(Wa2.shape[1])
        za1 = np.empty(2)
        _forward(Wa1, Wa2, x1[:4], a, b, c, ya1, za1)  # u⁺: what the action network would do at R(n+1)
        x1[4] = min(max(ts * za1[0], -lim), lim) / ts
        x1[5] = min(max(ts * za1[1], -lim), lim) / ts
        x[4], x[5] = u0 / ts, u1 / ts
    _forward(Wc1, Wc2, x1, a, b, c, yc, zc)
    if design == HDP:
        J1 = zc[0]
        g0 = _input_jacobian(Wc1, Wc2, yc, a, b, c, 0, 0) * xs[0]  # ∂Ĵ(n+1)/∂R(n+1)
        g1 = _input_jacobian(Wc1, Wc2, yc, a, b, c, 0, 1) * xs[1]
        if not (math.isfinite(J1) and math.isfinite(g0) and math.isfinite(g1)):
            diag[D_FAIL], diag[D_FAIL + 1], diag[D_FAIL + 2] = J1, g0, g1
            return BAD_LAMBDA_NEXT
        dz[0] = ts * eta * (b11 * g0 + b21 * g1)  # η B̄ᵀ ∂Ĵ/∂R(n+1), through the output scale
        dz[1] = ts * eta * (b12 * g0 + b22 * g1)
        _unsaturated(dz, u0, u1, lim)
        _descend(Wa1, Wa2, xa, ybar_a, dz, a, b, c, prm[P_ALPHA])
        _forward(Ws1, Ws2, x, a, b, c, ys, zs)
        target = U + eta * J1
        err[0] = zs[0] - target
        _descend(Ws1, Ws2, x, ys, err, a, b, c, prm[P_BETA])
        diag[1], diag[2], diag[3], diag[4], diag[5], diag[6] = g0, g1, target, zs[0], g0, g1
        bad = not abs(target) < prm[P_MAXW]
        diag[D_FAIL] = target
    elif design == ADHDP:
        Q1 = zc[0]
        if not math.isfinite(Q1):
            diag[D_FAIL] = Q1
            return BAD_LAMBDA_NEXT
        _forward(Ws1, Ws2, x, a, b, c, ys, zs)
        dz[0] = _input_jacobian(Ws1, Ws2, ys, a, b, c, 0, 4)  # ∂Q̂/∂(u/τ_s) = ∂Q̂/∂z of the action network
        dz[1] = _input_jacobian(Ws1, Ws2, ys, a, b, c, 0, 5)
        l0, l1 = dz[0] / ts, dz[1] / ts  # the λ shown: ∂Q̂/∂u (as `controllers.vnc_plus`'s ADHDP)
        _unsaturated(dz, u0, u1, lim)
        _descend(Wa1, Wa2, xa, ybar_a, dz, a, b, c, prm[P_ALPHA])
        target = U + eta * Q1
        err[0] = zs[0] - target
        _descend(Ws1, Ws2, x, ys, err, a, b, c, prm[P_BETA])
        diag[1], diag[2], diag[3], diag[4], diag[5], diag[6] = l0, l1, target, zs[0], l0, l1
        bad = not abs(target) < prm[P_MAXW]
        diag[D_FAIL] = target
    else:  # GDHP
        J1, l1, l2 = zc[0], zc[1], zc[2]
        if not (math.isfinite(J1) and math.isfinite(l1) and math.isfinite(l2)):
            diag[D_FAIL], diag[D_FAIL + 1], diag[D_FAIL + 2] = J1, l1, l2
            return BAD_LAMBDA_NEXT
        bl0, bl1 = b11 * l1 + b21 * l2, b12 * l1 + b22 * l2  # (B̄ᵀ λ°(n+1))_k, eq. (14)
        dz[0], dz[1] = ts * eta * bl0, ts * eta * bl1
        # eq. (18), ∂u/∂R(n) from eq. (6) before the action's update
        d00 = ts * xs[0] * _input_jacobian(Wa1, Wa2, ybar_a, a, b, c, 0, 0)
        d01 = ts * xs[1] * _input_jacobian(Wa1, Wa2, ybar_a, a, b, c, 0, 1)
        d10 = ts * xs[0] * _input_jacobian(Wa1, Wa2, ybar_a, a, b, c, 1, 0)
        d11 = ts * xs[1] * _input_jacobian(Wa1, Wa2, ybar_a, a, b, c, 1, 1)
        t1 = 0.5 * ev + eta * (a11 * l1 + a21 * l2 + d00 * bl0 + d10 * bl1)
        t2 = 0.5 * ew + eta * (a12 * l1 + a22 * l2 + d01 * bl0 + d11 * bl1)
        tJ = U + eta * J1
        _unsaturated(dz, u0, u1, lim)
        _descend(Wa1, Wa2, xa, ybar_a, dz, a, b, c, prm[P_ALPHA])
        _forward(Ws1, Ws2, x, a, b, c, ys, zs)
        err[0] = wJ * (zs[0] - tJ)
        err[1] = (1.0 - wJ) * (zs[1] - t1)
        err[2] = (1.0 - wJ) * (zs[2] - t2)
        _descend(Ws1, Ws2, x, ys, err, a, b, c, prm[P_BETA])
        diag[1], diag[2], diag[3], diag[4], diag[5], diag[6] = zs[1], zs[2], t1, t2, l1, l2
        mw = prm[P_MAXW]
        bad = not (abs(t1) < mw and abs(t2) < mw and abs(tJ) < mw)
        diag[D_FAIL], diag[D_FAIL + 1], diag[D_FAIL + 2] = tJ, t1, t2
    if sync:
        _sync_critic(Ws1, Ws2, Wc1, Wc2)
    return BAD_TARGET if bad else OK


@njit(cache=True)
def step(
    design, Wa1, Wa2, Ws1, Ws2, Wc1, Wc2, prm, wJ, prev, diag, out, v, w, vd, wd, learn_prev, learning, sync, check
):
    """One control step of `design` (HDP, GDHP, ADHDP), in place: the learning step of the transition in `prev`
    if `learn_prev` (`_learn`), then the action network acts at [R(n), R_d(n)] (eqs. (2), (3), the clip); with
    `learning`, the transition is stored (before the caller's excitation) after the periodic weight check.
    Flags and status codes as `controllers.vnc_kernel.step`."""
    if learn_prev:
        st = _learn(design, Wa1, Wa2, Ws1, Ws2, Wc1, Wc2, prm, wJ, prev, diag, v, w, sync)
        if st != OK:
            return st
    ts, lim = prm[P_TS], prm[P_LIM]
    a, b, c = prm[P_A], prm[P_B], prm[P_C]
    yb = np.empty(Wa2.shape[1])
    _hidden(Wa1, v * prm[P_XS], w * prm[P_XS + 1], vd * prm[P_XS + 2], wd * prm[P_XS + 3], a, b, yb)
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
