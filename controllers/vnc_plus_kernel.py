"""The compiled control step of the designs with preview, memory and effort (`controllers.vnc_plus.DHPPlus` and its
HDP, GDHP, ADHDP siblings, whose `_learn` is the reference: the same equations, tested against this to rounding).

Buffers (float64), beside `controllers.vnc_kernel`'s ``prm`` (the settings and the nominal model's constants):

- ``opt`` (`N_OPT`): ρ (memory_leak), q_z (memory_weight), ρ_u (effort), preview, memory, u(n−1) as a state
  (1.0/0.0), the unit of the critic's λ_p outputs (`DHPPlus._cp`: the nominal B̄'s largest entry, or 2 ρ_u τ_s
  if larger); [7] 1.0: Ā, B̄ from [8:16] (a11, a12, a21, a22, b11,
  … b22: IDHP's identified model); [16] the design's code (`CODES`), [17] GDHP's J weight, [18:20] (q_v, q_ω) of U;
- ``xs`` (N_IN): the networks' input scales;
- ``state`` (`N_STATE`): z(n) (2), u(n−1) (2, 0 at an episode's start), whether u(n−1) exists — the
  controller's own memory, which runs whether or not it learns;
- ``prev`` (`PREV_HEAD` + 1 + J_action): the transition: v, ω, v_d, ω_d, R_d(n+1) (2), u (2), z(n) (2),
  u(n−1) (2), whether u(n−1) exists; then the action network's ȳ at n;
- ``diag`` (`N_DIAG`): U(n), λ(n), λ°(n), λ°(n+1) (two components each) and up to seven values of a failure.

Status codes are `controllers.vnc_kernel`'s. Never imports MuJoCo.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from wmr_sim.controllers.adp_kernel import _descend, _forward, _input_jacobian, _unsaturated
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
    _sync_critic,
    _weights_bad,
)

N_STATE = 5
PREV_HEAD = 13
D_FAIL = 7
N_DIAG = 14
"""diag: U(n), λ(n), λ°(n), λ°(n+1) (two components each), then up to seven values of a failure (GDHP's 1 + 6
outputs)."""
DHP, HDP, GDHP, ADHDP = 0, 1, 2, 3
"""Design codes (``opt[O_DESIGN]``): IDHP's is DHP's (on its identified model)."""
CODES = {"dhp": DHP, "idhp": DHP, "hdp": HDP, "gdhp": GDHP, "adhdp": ADHDP}
O_DESIGN, O_GDHP_WEIGHT, O_Q = 16, 17, 18
N_OPT = 20


@njit(cache=True)
def _inputs(x, xs, v, w, vd, wd, nv, nw, z0, z1, p0, p1, pv, mem, eff):
    """The networks' input vector [v, ω, v_d, ω_d, (R_d(n+1)), (z), (u(n−1))] × the scales, into `x`."""
    x[0], x[1], x[2], x[3] = v * xs[0], w * xs[1], vd * xs[2], wd * xs[3]
    i = 4
    if pv:
        x[4], x[5] = nv * xs[4], nw * xs[5]
        i = 6
    if mem:
        x[i], x[i + 1] = z0 * xs[i], z1 * xs[i + 1]
        i += 2
    if eff:
        x[i], x[i + 1] = p0 * xs[i], p1 * xs[i + 1]


@njit(cache=True)
def _learn(Wa1, Wa2, Ws1, Ws2, Wc1, Wc2, prm, opt, xs, prev, diag, v, w, vd, wd, nv, nw, sync):
    ts, lim, eta = prm[P_TS], prm[P_LIM], prm[P_ETA]
    a, b, c = prm[P_A], prm[P_B], prm[P_C]
    rho, qz, rho_u = opt[0], opt[1], opt[2]
    pv, mem, eff = opt[3] != 0.0, opt[4] != 0.0, opt[5] != 0.0
    design, wJ = int(opt[O_DESIGN]), opt[O_GDHP_WEIGHT]
    v0, w0, vd0, wd0, nv0, nw0 = prev[0], prev[1], prev[2], prev[3], prev[4], prev[5]
    u0, u1, z0, z1, up0, up1, hasup = prev[6], prev[7], prev[8], prev[9], prev[10], prev[11], prev[12]
    ybar_a = prev[PREV_HEAD:]
    cv, cw, bu, bw = prm[P_CV], prm[P_CW], prm[P_BU], prm[P_BW]
    (a11, a12, a21, a22), gamma, (b11, b12, b21, b22) = discrete_jacobians(v0, w0, prm[P_DT], cv, cw, bu, bw)
    if opt[7] != 0.0:  # an identified model (IDHP with options, `controllers.adp.IDHPPlus`)
        a11, a12, a21, a22 = opt[8], opt[9], opt[10], opt[11]
        b11, b12, b21, b22 = opt[12], opt[13], opt[14], opt[15]
    v1, w1 = v, w
    if prm[P_PRED] != 0.0:
        v1, w1 = predict_next(v0, w0, u0, u1, gamma, cv, cw, bu, bw)
    ev, ew = v0 - vd0, w0 - wd0
    du0, du1 = 0.0, 0.0
    if hasup != 0.0 or eff:  # as a state, u(−1) = 0
        du0, du1 = u0 - up0, u1 - up1
    qv, qw = opt[O_Q], opt[O_Q + 1]
    U = 0.25 * (ev * (qv * ev) + ew * (qw * ew)) + rho_u * (du0 * du0 + du1 * du1)
    if mem:
        U += 0.5 * qz * (z0 * z0 + z1 * z1)
    diag[0] = U
    n_in = xs.shape[0]
    zc = 6 if pv else 4  # z's and p's columns among the inputs
    pc = zc + (2 if mem else 0)
    pl = 4 if mem else 2  # λ_p's place in λ
    nst = pl + (2 if eff else 0)  # the state's size, [R, z, p]
    cp = opt[6]  # λ_p's unit among the critic's outputs
    x_c = np.empty(Wc1.shape[1] - 1)  # the critic's input at n+1 (ADHDP: and u⁺/τ_s)
    zn0, zn1 = rho * z0 + ev, rho * z1 + ew  # z(n+1)
    if pv:  # the augmented state at n+1 (its u(n+1 − 1) is u(n))
        _inputs(x_c, xs, v1, w1, vd, wd, nv, nw, zn0, zn1, u0, u1, pv, mem, eff)
    else:
        _inputs(x_c, xs, v1, w1, vd0, wd0, 0.0, 0.0, zn0, zn1, u0, u1, pv, mem, eff)
    x = np.empty(Ws1.shape[1] - 1)  # the inputs at n (ADHDP: and u(n)/τ_s)
    _inputs(x, xs, v0, w0, vd0, wd0, nv0, nw0, z0, z1, up0, up1, pv, mem, eff)
    if design == ADHDP:
        ya1 = np.empty(Wa2.shape[1])
        za1 = np.empty(2)
        _forward(Wa1, Wa2, x_c[:n_in], a, b, c, ya1, za1)  # u⁺: what the action network would do at n+1
        x_c[n_in] = min(max(ts * za1[0], -lim), lim) / ts
        x_c[n_in + 1] = min(max(ts * za1[1], -lim), lim) / ts
        x[n_in], x[n_in + 1] = u0 / ts, u1 / ts
    ko = Wc2.shape[0]
    yc = np.empty(Wc2.shape[1])
    out1 = np.empty(ko)
    _forward(Wc1, Wc2, x_c, a, b, c, yc, out1)
    lam_next = np.empty(nst)  # λ(n+1) (physical units): DHP's outputs, GDHP's last ones, ∂Ĵ/∂s for HDP
    J1 = out1[0]
    if design == HDP:
        lam_next[0] = _input_jacobian(Wc1, Wc2, yc, a, b, c, 0, 0) * xs[0]
        lam_next[1] = _input_jacobian(Wc1, Wc2, yc, a, b, c, 0, 1) * xs[1]
        if mem:
            lam_next[2] = _input_jacobian(Wc1, Wc2, yc, a, b, c, 0, zc) * xs[zc]
            lam_next[3] = _input_jacobian(Wc1, Wc2, yc, a, b, c, 0, zc + 1) * xs[zc + 1]
        if eff:
            lam_next[pl] = _input_jacobian(Wc1, Wc2, yc, a, b, c, 0, pc) * xs[pc]
            lam_next[pl + 1] = _input_jacobian(Wc1, Wc2, yc, a, b, c, 0, pc + 1) * xs[pc + 1]
        ok = math.isfinite(J1)
        for k in range(nst):
            ok = ok and math.isfinite(lam_next[k])
        if not ok:
            diag[D_FAIL] = J1
            for q in range(nst):
                diag[D_FAIL + 1 + q] = lam_next[q]
            return BAD_LAMBDA_NEXT
    else:
        for k in range(ko):
            if not math.isfinite(out1[k]):
                for q in range(ko):
                    diag[D_FAIL + q] = out1[q]
                return BAD_LAMBDA_NEXT
        if design != ADHDP:
            o = 1 if design == GDHP else 0
            for k in range(nst):
                lam_next[k] = out1[o + k]
    ys = np.empty(Ws2.shape[1])
    zs = np.empty(Ws2.shape[0])
    err = np.empty(Ws2.shape[0])
    dz = np.empty(2)
    mw = prm[P_MAXW]
    if design == ADHDP:  # g = ∂Q̂(n)/∂u(n) from the shadow critic, Q° = U + η Q̂(n+1)
        _forward(Ws1, Ws2, x, a, b, c, ys, zs)
        g0 = _input_jacobian(Ws1, Ws2, ys, a, b, c, 0, n_in) / ts
        g1 = _input_jacobian(Ws1, Ws2, ys, a, b, c, 0, n_in + 1) / ts
        dz[0], dz[1] = ts * g0, ts * g1
        _unsaturated(dz, u0, u1, lim)
        _descend(Wa1, Wa2, x[:n_in], ybar_a, dz, a, b, c, prm[P_ALPHA])
        tJ = U + eta * J1
        err[0] = zs[0] - tJ
        _descend(Ws1, Ws2, x, ys, err, a, b, c, prm[P_BETA])
        if sync:
            _sync_critic(Ws1, Ws2, Wc1, Wc2)
        diag[1], diag[2], diag[3], diag[4], diag[5], diag[6] = g0, g1, tJ, zs[0], g0, g1
        if not abs(tJ) < mw:
            diag[D_FAIL] = tJ
            return BAD_TARGET
        return OK
    l0, l1 = lam_next[0], lam_next[1]
    g0 = 2.0 * rho_u * du0 + eta * (b11 * l0 + b21 * l1)  # eq. (14) + effort
    g1 = 2.0 * rho_u * du1 + eta * (b12 * l0 + b22 * l1)
    if eff:  # u(n) is the state p(n+1)
        if design != HDP:
            lam_next[pl] *= cp
            lam_next[pl + 1] *= cp
        g0 += eta * lam_next[pl]
        g1 += eta * lam_next[pl + 1]
    dz[0], dz[1] = ts * g0, ts * g1
    _unsaturated(dz, u0, u1, lim)
    t = np.empty(nst)
    if design != HDP:
        # eq. (17): ∂u/∂(inputs) from eq. (6) before the action's update, in torque units per unscaled input
        t[0] = 0.5 * (qv * ev) + eta * (a11 * l0 + a21 * l1)
        t[1] = 0.5 * (qw * ew) + eta * (a12 * l0 + a22 * l1)
        for i in range(2):
            t[i] += (
                ts
                * xs[i]
                * (
                    _input_jacobian(Wa1, Wa2, ybar_a, a, b, c, 0, i) * g0
                    + _input_jacobian(Wa1, Wa2, ybar_a, a, b, c, 1, i) * g1
                )
            )
        if mem:
            t[0] += eta * lam_next[2]
            t[1] += eta * lam_next[3]
            t[2] = qz * z0 + eta * rho * lam_next[2]
            t[3] = qz * z1 + eta * rho * lam_next[3]
            for i in range(2):
                j = zc + i
                t[2 + i] += (
                    ts
                    * xs[j]
                    * (
                        _input_jacobian(Wa1, Wa2, ybar_a, a, b, c, 0, j) * g0
                        + _input_jacobian(Wa1, Wa2, ybar_a, a, b, c, 1, j) * g1
                    )
                )
        if eff:  # λ_p°(n) = −2 ρ_u (u(n) − p(n)) + (∂u/∂p(n))ᵀ g
            for i in range(2):
                j = pc + i
                t[pl + i] = -2.0 * rho_u * (du0 if i == 0 else du1) + ts * xs[j] * (
                    _input_jacobian(Wa1, Wa2, ybar_a, a, b, c, 0, j) * g0
                    + _input_jacobian(Wa1, Wa2, ybar_a, a, b, c, 1, j) * g1
                )
    tJ = U + eta * J1  # HDP's and GDHP's J°(n)
    _descend(Wa1, Wa2, x, ybar_a, dz, a, b, c, prm[P_ALPHA])
    _forward(Ws1, Ws2, x, a, b, c, ys, zs)
    if design == DHP:
        for k in range(nst):
            err[k] = zs[k] - t[k]
        if eff:  # eq. (20) in the critic's output units
            err[pl] = zs[pl] - t[pl] / cp
            err[pl + 1] = zs[pl + 1] - t[pl + 1] / cp
    elif design == GDHP:
        err[0] = wJ * (zs[0] - tJ)
        for k in range(nst):
            err[1 + k] = (1.0 - wJ) * (zs[1 + k] - t[k])
        if eff:
            err[1 + pl] = (1.0 - wJ) * (zs[1 + pl] - t[pl] / cp)
            err[2 + pl] = (1.0 - wJ) * (zs[2 + pl] - t[pl + 1] / cp)
    else:
        err[0] = zs[0] - tJ
    _descend(Ws1, Ws2, x, ys, err, a, b, c, prm[P_BETA])
    if sync:
        _sync_critic(Ws1, Ws2, Wc1, Wc2)
    if design == DHP:
        diag[1], diag[2], diag[3], diag[4], diag[5], diag[6] = zs[0], zs[1], t[0], t[1], l0, l1
        for k in range(nst):
            if not abs(t[k]) < mw:
                for q in range(nst):
                    diag[D_FAIL + q] = t[q]
                return BAD_TARGET
    elif design == GDHP:
        diag[1], diag[2], diag[3], diag[4], diag[5], diag[6] = zs[1], zs[2], t[0], t[1], l0, l1
        bad = not abs(tJ) < mw
        for k in range(nst):
            bad = bad or not abs(t[k]) < mw
        if bad:
            diag[D_FAIL] = tJ
            for q in range(nst):
                diag[D_FAIL + 1 + q] = t[q]
            return BAD_TARGET
    else:
        diag[1], diag[2], diag[3], diag[4], diag[5], diag[6] = l0, l1, tJ, zs[0], l0, l1
        if not abs(tJ) < mw:
            diag[D_FAIL] = tJ
            return BAD_TARGET
    return OK


@njit(cache=True)
def step(
    Wa1,
    Wa2,
    Ws1,
    Ws2,
    Wc1,
    Wc2,
    prm,
    opt,
    xs,
    state,
    prev,
    diag,
    out,
    v,
    w,
    vd,
    wd,
    nv,
    nw,
    learn_prev,
    learning,
    sync,
    check,
):
    """One control step (`DHPPlus.act`): the learning step of the transition in `prev` if `learn_prev`, then the
    action network acts at [R(n), R_d(n), R_d(n+1), z(n)]; the transition is stored with `learning`; z and u(n−1)
    move on. Flags and status codes as `controllers.vnc_kernel.step`."""
    if learn_prev:
        st = _learn(Wa1, Wa2, Ws1, Ws2, Wc1, Wc2, prm, opt, xs, prev, diag, v, w, vd, wd, nv, nw, sync)
        if st != OK:
            return st
    ts, lim = prm[P_TS], prm[P_LIM]
    a, b, c = prm[P_A], prm[P_B], prm[P_C]
    pv, mem, eff = opt[3] != 0.0, opt[4] != 0.0, opt[5] != 0.0
    x = np.empty(xs.shape[0])
    _inputs(x, xs, v, w, vd, wd, nv, nw, state[0], state[1], state[2], state[3], pv, mem, eff)
    yb = np.empty(Wa2.shape[1])
    zo = np.empty(2)
    _forward(Wa1, Wa2, x, a, b, c, yb, zo)
    u0, u1 = ts * zo[0], ts * zo[1]
    if not (math.isfinite(u0) and math.isfinite(u1)):
        diag[D_FAIL], diag[D_FAIL + 1] = u0, u1
        return BAD_TORQUE
    u0, u1 = min(max(u0, -lim), lim), min(max(u1, -lim), lim)
    out[0], out[1] = u0, u1
    if learning:
        if check and (_weights_bad(Wa1, Wa2, prm[P_MAXW]) or _weights_bad(Ws1, Ws2, prm[P_MAXW])):
            return BAD_WEIGHTS
        prev[0], prev[1], prev[2], prev[3], prev[4], prev[5] = v, w, vd, wd, nv, nw
        prev[6], prev[7], prev[8], prev[9] = u0, u1, state[0], state[1]
        prev[10], prev[11], prev[12] = state[2], state[3], state[4]
        for j in range(yb.shape[0]):
            prev[PREV_HEAD + j] = yb[j]
    if mem:  # z(n+1) = ρ z(n) + (R(n) − R_d(n))
        rho = opt[0]
        state[0] = rho * state[0] + (v - vd)
        state[1] = rho * state[1] + (w - wd)
    state[2], state[3], state[4] = u0, u1, 1.0
    return OK
