"""The adaptive-critic control step compiled with numba: one call learns the previous transition and acts, for every
design (`controllers.vnc.DESIGNS`: DHP, HDP, GDHP, ADHDP; IDHP is DHP's branch on an identified model) and every
option set (preview, memory, effort, utility weights).

`controllers.vnc.VNC._learn` is the reference: the same equations in numpy on the augmented state, kept readable.
This module repeats them in scalar loops that numba compiles (``cache=True``), in place on the networks' weight
arrays (`controllers.mlp` layout: W1 (J, 1+I) with the bias in column 0, W2 (K, 1+J); the perceptron's own loops,
eqs. (2)-(6), are `controllers.mlp_kernel`'s). With every option off and
the design DHP, the arithmetic is the paper's DHP step in the order it was first compiled in, so the golden runs
(tests/test_golden_dhp.py) stay bit for bit; the other branches add their terms after DHP's.

`step` works on one controller; `step_batch` on N controllers stored along a leading axis (one call for N robots,
`wmr_sim.tasks.batched`), through the same `_step_one`, so a batch member gives bit for bit what a single controller
gives.

Two buffers per controller (float64; `controllers.vnc.Buffers` on the Python side): **W**, the six weight matrices
one after another (action W1, W2, shadow critic W1, W2, critic W1, W2: `controllers.mlp`'s arrays are views of it),
and **S**, everything else, in four blocks (`layout`, `_unpack`; these constants name the offsets):

- ``prm``: the settings, the nominal model's constants (eq. (7)), the design's code and the options; with
  ``prm[P_USE_JAC]`` set, Ā and B̄ come from ``prm[P_JAC:P_JAC + 8]`` (IDHP's identified model); the networks'
  shapes and where the other blocks start; the input scales from ``P_XS`` on (one per input);
- ``mem``: the controller's memory — z(n), u(n−1) and whether it exists (`M_*`, kept whether or not it learns) —
  then the held transition (`T_*`: R, R_d, R_d(n+1), u, z, u(n−1), the action network's ȳ);
- ``diag``: U(n), λ(n), λ°(n), λ°(n+1) of the last learning step (two components each), up to seven values of a
  failure, and the torques (`D_OUT`);
- ``work``: scratch rows (`work_shape`).

The return value is a status: `OK` or a failure, which `controllers.vnc.divergence` names. Never imports MuJoCo.
"""

from __future__ import annotations

import math

from numba import njit
from numba.extending import register_jitable
from wmr_sim.controllers.mlp_kernel import copy_weights, descend, forward, input_jacobian, jacobian_pair, weights_bad
from wmr_sim.controllers.nominal import discrete_jacobians, predict_next  # the reference model's eqs. (10), (11)

# ---- status codes
OK = 0
BAD_TORQUE = 1
"""u(n) not finite ("torque u(n)"); the learning step before it, if any, is complete."""
BAD_LAMBDA_NEXT = 2
"""The critic's output at n+1 not finite; nothing was updated."""
BAD_TARGET = 3
"""A critic target beyond max_weight or NaN; the weights were updated, the critic synced."""
BAD_WEIGHTS = 4
"""The periodic weight check failed (a weight non-finite or beyond max_weight); the learning step, if any, is
complete; the transition was not stored."""

# ---- design codes (prm[P_DESIGN])
DHP, HDP, GDHP, ADHDP = 0, 1, 2, 3

# ---- prm layout
P_TS, P_LIM, P_ETA, P_ALPHA, P_BETA, P_MAXW, P_A, P_B, P_C = range(9)
P_PRED = 9
"""1.0: critic_input = "predicted" (eq. (10) instead of the measurement)."""
P_DT, P_CV, P_CW, P_BU, P_BW = 10, 11, 12, 13, 14
P_K = 15
"""critic_sync_every (read by `step_batch`; the single step gets its sync flag from `VNC`)."""
P_USE_JAC = 16
P_JAC = 17
"""a11, a12, a21, a22, b11, b12, b21, b22: 17..24."""
P_DESIGN, P_GDHP_WEIGHT, P_QV, P_QW = 25, 26, 27, 28
P_RHO, P_QZ, P_RHO_U, P_PREVIEW, P_MEMORY, P_EFFORT_STATE, P_CP = 29, 30, 31, 32, 33, 34, 35
"""memory_leak ρ, memory_weight q_z, effort ρ_u, the three options' flags, and λ_p's unit (`VNC._cp`)."""
P_NIN, P_JA, P_CIN, P_JC, P_COUT = 36, 37, 38, 39, 40
"""The networks' shapes: the action's inputs and hidden units, the critics' inputs, hidden units and outputs."""
P_MEM, P_DIAG, P_WORK, P_WIDTH = 41, 42, 43, 44
"""Where `mem`, `diag` and `work` start in S, and the width of a `work` row."""
P_RHO_C = 45
"""control_weight ρ_c of the utility term ρ_c ‖u(n)‖²."""
P_PRECOND = 46
"""The power p of this learning step's preconditioner (`input_gain_preconditioner`; `precondition_power` of P_PBASE,
P_PDECAY, written by whoever counts the learning steps when precondition_decay is on)."""
P_QUAD = 47
"""1.0: the critics also see the tracking error's products e_v², e_ω², e_v e_ω (critic_features "quadratic")."""
P_WARMUP, P_ARATE, P_DECAY = 48, 49, 50
"""action_warmup, the factor of α for this learning step (`action_rate_gain`; 1.0 when both are off) — written by
whoever counts the learning steps (`VNC`, `step_batch`) —, and action_decay."""
P_PBASE, P_PDECAY = 51, 52
"""precondition p and precondition_decay N_p (`precondition_power`)."""
P_STEP_LIMIT, P_STEP_WINDOW, P_STEP_MS = 53, 54, 55
"""action_step_limit k, action_step_window T, and the running mean square of the action's output gradient —
learned state, carried across episodes (`limit_step`; 0 until the first learning step)."""
P_CLIP_JAC = 56
"""1.0: eq. (17)'s ∂u/∂s is the clipped action's — zero in the row of a motor at its limit (clipped_jacobian)."""
P_ERR_LIMIT, P_ERR_REL, P_ERR_WINDOW, P_ERR_MS = 57, 58, 59, 60
"""error_rate_limit e_max, error_rate_relative k, error_rate_window T, and the running mean square of the
transitions' largest tracking error — learned state, carried across episodes (`error_rate_factor`)."""
P_XS = 61
"""The networks' input scales, one per input."""

# ---- mem layout
M_Z, M_UP, M_HAS_UP = 0, 2, 4
"""z(n), u(n−1) (0 at an episode's start), 1.0 once u(n−1) exists."""
T_R, T_RD, T_RN, T_U, T_Z, T_UP, T_HAS_UP, T_YBAR = 5, 7, 9, 11, 13, 15, 17, 18
"""The held transition: R(n), R_d(n), R_d(n+1), u(n), z(n), u(n−1), whether it existed, ȳ of the action network."""

# ---- diag layout
D_U, D_LAM, D_TARGET, D_LAM_NEXT, D_FAIL, D_OUT = 0, 1, 3, 5, 7, 14
N_DIAG = 16

# ---- work rows
W_X, W_XC, W_YA, W_YC, W_YS, W_OUT1, W_ZS, W_ERR, W_LAM, W_T, W_YA1, W_ZA1, W_DZ = range(13)
N_WORK = 13

# ---- the flags of `step`
LEARN_PREV, LEARNING = 1, 2
"""Learn the held transition; store this step's."""
WEIGHT_CHECK_EVERY = 25
"""Learning steps between full weight checks (`schedule`; the torques and the critic's targets are checked every
step)."""


def layout(n_in: int, ja: int, cin: int, jc: int, cout: int) -> dict[str, int]:
    """The sizes of W and S, and where each block of S starts, for networks of these shapes (`_unpack`)."""
    n_w = ja * (n_in + 1) + 2 * (ja + 1) + 2 * (jc * (cin + 1) + cout * (jc + 1))
    mem = P_XS + n_in
    diag = mem + T_YBAR + ja + 1
    work = diag + N_DIAG
    width = max(cin, ja + 1, jc + 1, cout, 2)
    return {"W": n_w, "mem": mem, "diag": diag, "work": work, "width": width, "S": work + N_WORK * width}


@njit(cache=True)
def _unpack(W, S):
    """The views of one controller's two buffers: its six weight matrices (`controllers.mlp` layout) from W, its
    `prm`, `mem`, `diag` and `work` from S (the shapes and offsets in `prm`, `layout`)."""
    n_in, ja, cin = int(S[P_NIN]), int(S[P_JA]), int(S[P_CIN])
    jc, cout = int(S[P_JC]), int(S[P_COUT])
    o1 = ja * (n_in + 1)
    o2 = o1 + 2 * (ja + 1)
    o3 = o2 + jc * (cin + 1)
    o4 = o3 + cout * (jc + 1)
    o5 = o4 + jc * (cin + 1)
    o6 = o5 + cout * (jc + 1)
    m, d, wk, width = int(S[P_MEM]), int(S[P_DIAG]), int(S[P_WORK]), int(S[P_WIDTH])
    return (
        W[:o1].reshape((ja, n_in + 1)),
        W[o1:o2].reshape((2, ja + 1)),
        W[o2:o3].reshape((jc, cin + 1)),
        W[o3:o4].reshape((cout, jc + 1)),
        W[o4:o5].reshape((jc, cin + 1)),
        W[o5:o6].reshape((cout, jc + 1)),
        S[:m],
        S[m:d],
        S[d:wk],
        S[wk : wk + N_WORK * width].reshape((N_WORK, width)),
    )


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
def _u_products(x, k, e0, e1, a0, a1):
    """ADHDP's quadratic features in u (a = u/τ_s) from column k: a₀², a₁², a₀a₁, e_v a₀, e_v a₁, e_ω a₀, e_ω a₁."""
    x[k], x[k + 1], x[k + 2] = a0 * a0, a1 * a1, a0 * a1
    x[k + 3], x[k + 4], x[k + 5], x[k + 6] = e0 * a0, e0 * a1, e1 * a0, e1 * a1


@njit(cache=True)
def _unsaturated(dz, u0, u1, lim):
    """No push beyond a saturated motor (descent moves u by −dz): eq. (14)'s gradient zeroed where it would."""
    if (u0 >= lim and dz[0] < 0.0) or (u0 <= -lim and dz[0] > 0.0):
        dz[0] = 0.0
    if (u1 >= lim and dz[1] < 0.0) or (u1 <= -lim and dz[1] > 0.0):
        dz[1] = 0.0


@register_jitable
def action_rate_gain(n: float, warmup: float, decay: float) -> float:
    """The factor of the action's rate α at the n-th learning step: the warm-up's linear ramp n / warmup until it
    reaches 1 (`VNCConfig.action_warmup`), times decay / (decay + n) (`VNCConfig.action_decay`); 1 with both 0."""
    g = 1.0
    if warmup > 0.0 and n < warmup:
        g = n / warmup
    if decay > 0.0:
        g *= decay / (decay + n)
    return g


@register_jitable
def error_rate_factor(ev: float, ew: float, ec0: float, ec1: float, prm) -> float:
    """The factor of this learning step's rates α and β: 1, or less where the transition's largest tracking error
    e = max(|R(n) − R_d(n)|, |R(n+1) − R_d|), R_d that of the state the critic sees at n+1, is an outlier —
    e_max / e beyond e_max = prm[P_ERR_LIMIT] (`VNCConfig.error_rate_limit`), k √m / e beyond k times its running
    RMS (k = prm[P_ERR_REL], `VNCConfig.error_rate_relative`): m ← m + (e² − m)/T over the errors as cut
    (T = prm[P_ERR_WINDOW], m = prm[P_ERR_MS], the first error's e² at the start), so a lasting error is followed by
    up to (k² − 1)/T a step. Gradients grow with the error, so the step after a jump of the command would kick the
    weights by the jump's size; scaled, no step moves them further than a step at the cap. 1 with both off."""
    e_max, k = prm[P_ERR_LIMIT], prm[P_ERR_REL]
    if e_max <= 0.0 and k <= 0.0:  # both off: nothing to compute in the control step
        return 1.0
    e = max(max(abs(ev), abs(ew)), max(abs(ec0), abs(ec1)))
    f = 1.0
    if e_max > 0.0 and e > e_max:
        f = e_max / e
    if k > 0.0:
        m = prm[P_ERR_MS]
        if m > 0.0:
            cap = k * math.sqrt(m)
            if e > cap:
                f = min(f, cap / e)
                e = cap
            prm[P_ERR_MS] = m + (e * e - m) / prm[P_ERR_WINDOW]
        else:
            prm[P_ERR_MS] = e * e
    return f


@register_jitable
def limit_step(d0: float, d1: float, prm):
    """The action's output gradient (d0, d1) cut to k times its running RMS where it is longer
    (`VNCConfig.action_step_limit` k = prm[P_STEP_LIMIT]; unchanged with k 0): m ← m + (‖d‖² − m)/T over the
    gradients as cut (T = prm[P_STEP_WINDOW]; m = prm[P_STEP_MS], the first gradient's ‖d‖² at the start), so an
    outlier — the step after a jump of the command — moves the action no more than k typical steps, while a scale
    that changes steadily is followed (by up to (k² − 1)/T a step)."""
    k = prm[P_STEP_LIMIT]
    if k <= 0.0:
        return d0, d1
    n2 = d0 * d0 + d1 * d1
    m = prm[P_STEP_MS]
    if m > 0.0:
        cap2 = k * k * m
        if n2 > cap2:
            f = math.sqrt(cap2 / n2)
            d0, d1, n2 = d0 * f, d1 * f, cap2
        prm[P_STEP_MS] = m + (n2 - m) / prm[P_STEP_WINDOW]
    else:
        prm[P_STEP_MS] = n2
    return d0, d1


@register_jitable
def precondition_power(n: float, p: float, decay: float) -> float:
    """The preconditioner's power at the n-th learning step: p N_p / (N_p + n) (`VNCConfig.precondition_decay` N_p;
    p with it 0) — B̄'s weak direction raised early, the paper's step ∂J/∂u late."""
    if decay > 0.0:
        return p * decay / (decay + n)
    return p


@register_jitable  # plain Python for `controllers.vnc.VNC`, compiled into `step_batch`
def schedule(prm, n_updates, learn_prev, learning, every):
    """The learning-step schedule, for one controller that has taken `n_updates` learning steps and now takes one
    (`learn_prev`) or not: the count after this step n₁, whether the critic syncs after it (every K =
    prm[P_K] learning steps, eq. (16)) and whether the weights are checked (`learning`, every `every`). For the
    n₁-th learning step it writes the action's rate factor (`action_rate_gain`, only when a warm-up or decay is on)
    and the preconditioner's power (`precondition_power`, only with precondition_decay) into `prm`, where the
    compiled and the reference step read them. Returns (n₁, sync, check)."""
    n1 = n_updates + 1 if learn_prev else n_updates
    if learn_prev:
        if prm[P_WARMUP] > 0.0 or prm[P_DECAY] > 0.0:
            prm[P_ARATE] = action_rate_gain(n1, prm[P_WARMUP], prm[P_DECAY])
        if prm[P_PDECAY] > 0.0:
            prm[P_PRECOND] = precondition_power(n1, prm[P_PBASE], prm[P_PDECAY])
    return n1, learn_prev and n1 % int(prm[P_K]) == 0, learning and n1 % every == 0


@register_jitable  # plain Python from `controllers.vnc`'s reference step, compiled into this kernel's
def input_gain_preconditioner(b11: float, b12: float, b21: float, b22: float, p: float):
    """M = (σ_max² (B̄ᵀ B̄)⁻¹)^p as a row-major 4-tuple (σ_max B̄'s largest singular value, 0 ≤ p ≤ 1); the identity
    when B̄ is singular. With G = B̄ᵀ B̄ = λ₊ P₊ + λ₋ P₋ (eigenvalues, projectors), M = P₊ + (λ₊/λ₋)^p P₋: descending
    M ∂J/∂u instead of ∂J/∂u leaves B̄'s strongest direction at its rate and raises the weak one's (the robot's
    common, v, direction, ~11× weaker than the differential one, learns ~λ₋/λ₊ ≈ 1/120 as fast through B̄ᵀ λ) by
    (λ₊/λ₋)^p: p = 1 equalises them, p = ½ meets them halfway."""
    g11 = b11 * b11 + b21 * b21
    g12 = b11 * b12 + b21 * b22
    g22 = b12 * b12 + b22 * b22
    tr = g11 + g22
    half = math.sqrt(0.25 * (g11 - g22) * (g11 - g22) + g12 * g12)
    lp, lm = 0.5 * tr + half, 0.5 * tr - half
    if not lm > 1e-12 * lp:
        return 1.0, 0.0, 0.0, 1.0
    k = (lp / lm) ** p
    # P₊ = (G − λ₋ I)/(λ₊ − λ₋); M = P₊ + k (I − P₊) = k I + (1 − k) P₊
    f = (1.0 - k) / (lp - lm)
    return k + f * (g11 - lm), f * g12, f * g12, k + f * (g22 - lm)


def _without_refcounts() -> dict:
    """numba's ``_nrt=False`` (no reference counts in the function it compiles) where this numba has the option: it
    is private, so a numba without it compiles `_learn` with the counts (~3 % slower) instead of failing."""
    try:
        from numba.core.options import DefaultOptions
    except ImportError:
        return {}
    return {"_nrt": False} if hasattr(DefaultOptions, "_nrt") else {}


@njit(cache=True, **_without_refcounts())
def _learn(Wa1, Wa2, Ws1, Ws2, Wc1, Wc2, prm, mem, diag, work, v, w, vd, wd, nv, nw, sync):
    """One learning step for the transition held in `mem`, R(n+1) = (v, ω) measured, R_d(n+1) = (v_d, ω_d) and
    R_d(n+2) = (nv, nw) known now (module docstring; `controllers.vnc` for the equations, where the reference step
    reads them one helper per equation). Returns a status.

    The model and the utility, eqs. (10)-(12), here; then the critics' inputs (`_critic_inputs`), the critic at n+1,
    eq. (16) (`_critic_next`), and ADHDP's step (`_learn_adhdp`) or the action's, eqs. (14), (17), (18)
    (`_action_step`), and the shadow critic's, eqs. (19), (20) (`_critic_step`): the operations and their order of
    the one function this was, so the golden runs stay bit for bit. The pieces are inlined (``inline="always"``)
    and `_learn` keeps no reference counts (`_without_refcounts`: it allocates nothing — numba refuses to compile an
    allocation here — and every array it sees is a view of the caller's, which outlives it): numba counts each
    array a function takes or slices with an atomic incref/decref pair, so as plain calls these pieces made the step
    ~9 % slower, inlined ~3 %; without the counts the split costs nothing beside the one function (six designs and
    option sets interleaved in one process, bits equal)."""
    eta, eff = prm[P_ETA], prm[P_EFFORT_STATE] != 0.0
    rho_u, rho_c = prm[P_RHO_U], prm[P_RHO_C]
    v0, w0, vd0, wd0 = mem[T_R], mem[T_R + 1], mem[T_RD], mem[T_RD + 1]
    u0, u1 = mem[T_U], mem[T_U + 1]
    z0, z1, up0, up1, hasup = mem[T_Z], mem[T_Z + 1], mem[T_UP], mem[T_UP + 1], mem[T_HAS_UP]
    # eq. (11): Ā = e^{AΔ}, B̄ = Γ M⁻¹B at R(n), A = ∂f/∂R of eq. (9)
    cv, cw, bu, bw = prm[P_CV], prm[P_CW], prm[P_BU], prm[P_BW]
    A, gamma, B = discrete_jacobians(v0, w0, prm[P_DT], cv, cw, bu, bw)
    if prm[P_USE_JAC] != 0.0:  # an identified model (IDHP): Ā ≈ F, B̄ ≈ G
        A = (prm[P_JAC], prm[P_JAC + 1], prm[P_JAC + 2], prm[P_JAC + 3])
        B = (prm[P_JAC + 4], prm[P_JAC + 5], prm[P_JAC + 6], prm[P_JAC + 7])
    v1, w1 = v, w
    if prm[P_PRED] != 0.0:  # eq. (10): R(n+1) = R(n) + Γ f(R(n), u(n)) instead of the measurement
        v1, w1 = predict_next(v0, w0, u0, u1, gamma, cv, cw, bu, bw)
    ev, ew = v0 - vd0, w0 - wd0
    du0, du1 = 0.0, 0.0
    if hasup != 0.0 or eff:  # as a state, u(−1) = 0
        du0, du1 = u0 - up0, u1 - up1
    qv, qw = prm[P_QV], prm[P_QW]
    U = 0.25 * (ev * (qv * ev) + ew * (qw * ew)) + rho_u * (du0 * du0 + du1 * du1)  # eq. (12) + options
    if rho_c != 0.0:
        U += rho_c * (u0 * u0 + u1 * u1)
    if prm[P_MEMORY] != 0.0:
        U += 0.5 * prm[P_QZ] * (z0 * z0 + z1 * z1)
    diag[D_U] = U

    xs, cin = prm[P_XS:], Ws1.shape[1] - 1
    nst = (4 if prm[P_MEMORY] != 0.0 else 2) + (2 if eff else 0)  # the state's size, [R, z, p]
    x, xc, lam, t = work[W_X, :cin], work[W_XC, :cin], work[W_LAM, :nst], work[W_T, :nst]
    ec0, ec1, rg = _critic_inputs(Wa1, Wa2, prm, mem, work, x, xc, xs, v1, w1, vd, wd, nv, nw)
    J1, st = _critic_next(Wc1, Wc2, prm, diag, work, xc, lam, xs, ec0, ec1)
    if st != OK:
        return st
    dz = work[W_DZ, :2]
    if int(prm[P_DESIGN]) == ADHDP:
        return _learn_adhdp(Wa1, Wa2, Ws1, Ws2, Wc1, Wc2, prm, mem, diag, work, x, dz, U, J1, rg, sync)
    _action_step(Wa1, Wa2, prm, mem, x, lam, t, dz, xs, A, B, du0, du1, rg)
    return _critic_step(Ws1, Ws2, Wc1, Wc2, prm, diag, work, x, lam, t, U + eta * J1, rg, sync)


@njit(cache=True, inline="always")
def _critic_inputs(Wa1, Wa2, prm, mem, work, x, xc, xs, v1, w1, vd, wd, nv, nw):
    """The inputs of the critics' eqs. (16), (19): the shadow critic's at n into x (ADHDP: and u(n)/τ_s), the
    critic's at n+1 into xc — the augmented state [R(n+1), R_d(n+1), R_d(n+2)] with preview, the paper's
    [R(n+1), R_d(n)] without (ADHDP: and u⁺/τ_s, the action network's clipped answer there, eqs. (2), (3)) —, each
    with the tracking error's products (critic_features "quadratic"). Returns (the error the critic at n+1 sees,
    the factor of this step's α and β: `error_rate_factor`)."""
    ts, lim, a, b, c = prm[P_TS], prm[P_LIM], prm[P_A], prm[P_B], prm[P_C]
    design = int(prm[P_DESIGN])
    pv, memo, eff = prm[P_PREVIEW] != 0.0, prm[P_MEMORY] != 0.0, prm[P_EFFORT_STATE] != 0.0
    rho = prm[P_RHO]
    v0, w0, vd0, wd0 = mem[T_R], mem[T_R + 1], mem[T_RD], mem[T_RD + 1]
    u0, u1, z0, z1 = mem[T_U], mem[T_U + 1], mem[T_Z], mem[T_Z + 1]
    ev, ew = v0 - vd0, w0 - wd0
    n_in = Wa1.shape[1] - 1
    _inputs(x, xs, v0, w0, vd0, wd0, mem[T_RN], mem[T_RN + 1], z0, z1, mem[T_UP], mem[T_UP + 1], pv, memo, eff)
    zn0, zn1 = rho * z0 + ev, rho * z1 + ew  # z(n+1)
    if pv:  # the augmented state at n+1, [R(n+1), R_d(n+1), R_d(n+2)] (its u(n+1 − 1) is u(n))
        _inputs(xc, xs, v1, w1, vd, wd, nv, nw, zn0, zn1, u0, u1, pv, memo, eff)
    else:  # the paper's [R(n+1), R_d(n)]
        _inputs(xc, xs, v1, w1, vd0, wd0, 0.0, 0.0, zn0, zn1, u0, u1, pv, memo, eff)
    if design == ADHDP:
        ya1 = work[W_YA1, : Wa2.shape[1]]
        za1 = work[W_ZA1, :2]
        forward(Wa1, Wa2, xc[:n_in], a, b, c, ya1, za1)  # u⁺: what the action network would do at n+1
        xc[n_in] = min(max(ts * za1[0], -lim), lim) / ts
        xc[n_in + 1] = min(max(ts * za1[1], -lim), lim) / ts
        x[n_in], x[n_in + 1] = u0 / ts, u1 / ts
    f0 = n_in + (2 if design == ADHDP else 0)  # the quadratic features' columns among the critics' inputs
    ec0, ec1 = (v1 - vd, w1 - wd) if pv else (v1 - vd0, w1 - wd0)  # the error the critic at n+1 sees
    rg = error_rate_factor(ev, ew, ec0, ec1, prm)  # the factor of this step's α and β
    if prm[P_QUAD] != 0.0:
        x[f0], x[f0 + 1], x[f0 + 2] = ev * ev, ew * ew, ev * ew
        xc[f0], xc[f0 + 1], xc[f0 + 2] = ec0 * ec0, ec1 * ec1, ec0 * ec1
        if design == ADHDP:  # and the products with u/τ_s: Q is quadratic in (e, u)
            _u_products(x, f0 + 3, ev, ew, x[n_in], x[n_in + 1])
            _u_products(xc, f0 + 3, ec0, ec1, xc[n_in], xc[n_in + 1])
    return ec0, ec1, rg


@njit(cache=True, inline="always")
def _critic_next(Wc1, Wc2, prm, diag, work, xc, lam, xs, ec0, ec1):
    """The critic at n+1, eq. (16), at xc: λ°(n+1) (DHP), Ĵ(n+1) (HDP), both (GDHP), Q̂(n+1) (ADHDP); λ(n+1) into
    `lam` in physical units — DHP's outputs, GDHP's last ones, HDP's ∂Ĵ/∂s(n+1) through the critic (eq.
    (6), and through the quadratic features). Returns (Ĵ(n+1), status): BAD_LAMBDA_NEXT (the values in diag) if
    not finite."""
    a, b, c = prm[P_A], prm[P_B], prm[P_C]
    design = int(prm[P_DESIGN])
    pv, memo, eff = prm[P_PREVIEW] != 0.0, prm[P_MEMORY] != 0.0, prm[P_EFFORT_STATE] != 0.0
    zc = 6 if pv else 4  # z's and p's columns among the inputs
    pc = zc + (2 if memo else 0)
    pl = 4 if memo else 2  # λ_p's place in λ
    nst = pl + (2 if eff else 0)  # the state's size, [R, z, p]
    f0 = int(prm[P_NIN]) + (2 if design == ADHDP else 0)  # the quadratic features' first column
    ko = Wc2.shape[0]
    yc = work[W_YC, : Wc2.shape[1]]
    out1 = work[W_OUT1, :ko]
    forward(Wc1, Wc2, xc, a, b, c, yc, out1)
    J1 = out1[0]
    if design == HDP:
        for q in range(nst):
            col = q if q < 2 else (zc + q - 2 if q < pl else pc + q - pl)
            lam[q] = input_jacobian(Wc1, Wc2, yc, a, b, c, 0, col) * xs[col]
        if prm[P_QUAD] != 0.0:  # and through the features: ∂(e_v², e_ω², e_v e_ω)/∂R
            j0 = input_jacobian(Wc1, Wc2, yc, a, b, c, 0, f0)
            j1 = input_jacobian(Wc1, Wc2, yc, a, b, c, 0, f0 + 1)
            j2 = input_jacobian(Wc1, Wc2, yc, a, b, c, 0, f0 + 2)
            lam[0] += 2.0 * ec0 * j0 + ec1 * j2
            lam[1] += 2.0 * ec1 * j1 + ec0 * j2
        ok = math.isfinite(J1)
        for q in range(nst):
            ok = ok and math.isfinite(lam[q])
        if not ok:
            diag[D_FAIL] = J1
            for q in range(nst):
                diag[D_FAIL + 1 + q] = lam[q]
            return J1, BAD_LAMBDA_NEXT
        return J1, OK
    for q in range(ko):
        if not math.isfinite(out1[q]):
            for r in range(ko):
                diag[D_FAIL + r] = out1[r]
            return J1, BAD_LAMBDA_NEXT
    if design != ADHDP:
        o = 1 if design == GDHP else 0
        for q in range(nst):
            lam[q] = out1[o + q]
        if eff:  # the critic's λ_p outputs are in units of `VNC._cp`
            lam[pl] *= prm[P_CP]
            lam[pl + 1] *= prm[P_CP]
    return J1, OK


@njit(cache=True, inline="always")
def _learn_adhdp(Wa1, Wa2, Ws1, Ws2, Wc1, Wc2, prm, mem, diag, work, x, dz, U, Q1, rg, sync):
    """ADHDP's step after the critic at n+1 (no model): ∂J/∂u = ∂Q̂(n)/∂u(n) from the shadow critic at x (through
    the products with u/τ_s too), the action's descent on it (eq. (14)'s step, through eqs. (4), (5)), the
    shadow critic's toward Q°(n) = U(n) + η Q̂(n+1) (eqs. (19), (20)). Returns a status."""
    ts, lim, eta, a, b, c = prm[P_TS], prm[P_LIM], prm[P_ETA], prm[P_A], prm[P_B], prm[P_C]
    ev, ew = mem[T_R] - mem[T_RD], mem[T_R + 1] - mem[T_RD + 1]
    n_in = Wa1.shape[1] - 1
    f0 = n_in + 2  # the quadratic features' first column
    ys = work[W_YS, : Ws2.shape[1]]
    zs = work[W_ZS, : Ws2.shape[0]]
    err = work[W_ERR, : Ws2.shape[0]]
    forward(Ws1, Ws2, x, a, b, c, ys, zs)
    dz[0] = input_jacobian(Ws1, Ws2, ys, a, b, c, 0, n_in)  # ∂Q̂/∂(u/τ_s) = ∂Q̂/∂z of the action network
    dz[1] = input_jacobian(Ws1, Ws2, ys, a, b, c, 0, n_in + 1)
    if prm[P_QUAD] != 0.0:  # and through the products with u/τ_s
        k = f0 + 3
        a0, a1 = x[n_in], x[n_in + 1]
        j = work[W_T, :7]
        for q in range(7):
            j[q] = input_jacobian(Ws1, Ws2, ys, a, b, c, 0, k + q)
        dz[0] += 2.0 * a0 * j[0] + a1 * j[2] + ev * j[3] + ew * j[5]
        dz[1] += 2.0 * a1 * j[1] + a0 * j[2] + ev * j[4] + ew * j[6]
    g0, g1 = dz[0] / ts, dz[1] / ts  # the λ shown: ∂Q̂/∂u
    dz[0], dz[1] = limit_step(dz[0], dz[1], prm)
    _unsaturated(dz, mem[T_U], mem[T_U + 1], lim)
    ybar_a = mem[T_YBAR : T_YBAR + Wa2.shape[1]]
    descend(Wa1, Wa2, x[:n_in], ybar_a, dz, a, b, c, prm[P_ALPHA] * prm[P_ARATE] * rg, False)
    tJ = U + eta * Q1
    err[0] = zs[0] - tJ
    descend(Ws1, Ws2, x, ys, err, a, b, c, prm[P_BETA] * rg, True)
    if sync:
        copy_weights(Ws1, Ws2, Wc1, Wc2)
    diag[D_LAM], diag[D_LAM + 1], diag[D_TARGET], diag[D_TARGET + 1] = g0, g1, tJ, zs[0]
    diag[D_LAM_NEXT], diag[D_LAM_NEXT + 1] = g0, g1
    if not abs(tJ) < prm[P_MAXW]:
        diag[D_FAIL] = tJ
        return BAD_TARGET
    return OK


@njit(cache=True, inline="always")
def _action_step(Wa1, Wa2, prm, mem, x, lam, t, dz, xs, A, B, du0, du1, rg):
    """The action's step: eq. (14)'s ∂J/∂u = ∂U/∂u + η B̄ᵀ λ_R(n+1) (+ η λ_p(n+1): u(n) is the state p(n+1)) from
    λ(n+1) in `lam`, into dz as ∂J/∂z = τ_s ∂J/∂u (preconditioned, limited, no push beyond a
    saturated motor); the critic's target λ°(n), eq. (17) (eq. (18) when ∂U/∂u = 0), into t with ∂u/∂s(n)
    from the action network's Jacobian, eq. (6), before its update; then the action's descent, eqs. (4), (5)."""
    ts, lim, eta, a, b, c = prm[P_TS], prm[P_LIM], prm[P_ETA], prm[P_A], prm[P_B], prm[P_C]
    design = int(prm[P_DESIGN])
    pv, memo, eff = prm[P_PREVIEW] != 0.0, prm[P_MEMORY] != 0.0, prm[P_EFFORT_STATE] != 0.0
    rho, qz, rho_u, rho_c = prm[P_RHO], prm[P_QZ], prm[P_RHO_U], prm[P_RHO_C]
    (a11, a12, a21, a22), (b11, b12, b21, b22) = A, B
    ev, ew = mem[T_R] - mem[T_RD], mem[T_R + 1] - mem[T_RD + 1]
    u0, u1, z0, z1 = mem[T_U], mem[T_U + 1], mem[T_Z], mem[T_Z + 1]
    ybar_a = mem[T_YBAR : T_YBAR + Wa2.shape[1]]
    zc = 6 if pv else 4  # z's and p's columns among the inputs
    pc = zc + (2 if memo else 0)
    pl = 4 if memo else 2  # λ_p's place in λ
    # eq. (14): ∂J/∂u = ∂U/∂u + η B̄ᵀ λ_R(n+1) (+ η λ_p(n+1): u(n) is the state p(n+1)); ∂J/∂z = τ_s ∂J/∂u
    l0, l1 = lam[0], lam[1]
    bl0, bl1 = b11 * l0 + b21 * l1, b12 * l0 + b22 * l1
    if eff:
        bl0 += lam[pl]
        bl1 += lam[pl + 1]
    dz[0], dz[1] = ts * eta * bl0, ts * eta * bl1
    ge0, ge1 = 2.0 * rho_u * du0, 2.0 * rho_u * du1  # the effort's ∂U/∂u (= −∂U/∂p)
    gu0, gu1 = ge0, ge1  # ∂U/∂u (effort, control weight)
    dU_du = rho_u != 0.0 or rho_c != 0.0
    if rho_c != 0.0:
        gu0 += 2.0 * rho_c * u0
        gu1 += 2.0 * rho_c * u1
    if dU_du:
        dz[0] += ts * gu0
        dz[1] += ts * gu1
    if prm[P_PRECOND] != 0.0:  # M ∂J/∂u: B̄'s weak direction raised toward the rate of its strongest
        m11, m12, m21, m22 = input_gain_preconditioner(b11, b12, b21, b22, prm[P_PRECOND])
        dz[0], dz[1] = m11 * dz[0] + m12 * dz[1], m21 * dz[0] + m22 * dz[1]
    dz[0], dz[1] = limit_step(dz[0], dz[1], prm)
    _unsaturated(dz, u0, u1, lim)
    # eq. (17) (eq. (18) when ∂U/∂u = 0), ∂u/∂s(n) in torque units per unscaled input
    if design != HDP:
        s0, s1 = ts, ts  # torque units; 0 for a motor at its limit with clipped_jacobian
        if prm[P_CLIP_JAC] != 0.0:
            if u0 >= lim or u0 <= -lim:
                s0 = 0.0
            if u1 >= lim or u1 <= -lim:
                s1 = 0.0
        j00, j01, j10, j11 = jacobian_pair(Wa1, Wa2, ybar_a, a, b, c, 0)
        d00, d01 = s0 * xs[0] * j00, s0 * xs[1] * j01  # ∂u_0/∂v, ∂u_0/∂ω
        d10, d11 = s1 * xs[0] * j10, s1 * xs[1] * j11
        t[0] = 0.5 * (prm[P_QV] * ev) + eta * (a11 * l0 + a21 * l1 + d00 * bl0 + d10 * bl1)
        t[1] = 0.5 * (prm[P_QW] * ew) + eta * (a12 * l0 + a22 * l1 + d01 * bl0 + d11 * bl1)
        if dU_du:
            t[0] += d00 * gu0 + d10 * gu1
            t[1] += d01 * gu0 + d11 * gu1
        if memo:  # λ_z°(n) = q_z z(n) + η ρ λ_z(n+1) + (∂u/∂z)ᵀ ∂J/∂u; λ_R° gains η λ_z(n+1)
            t[0] += eta * lam[2]
            t[1] += eta * lam[3]
            j00, j01, j10, j11 = jacobian_pair(Wa1, Wa2, ybar_a, a, b, c, zc)
            d00, d01 = s0 * xs[zc] * j00, s0 * xs[zc + 1] * j01
            d10, d11 = s1 * xs[zc] * j10, s1 * xs[zc + 1] * j11
            t[2] = qz * z0 + eta * (rho * lam[2] + d00 * bl0 + d10 * bl1) + (d00 * gu0 + d10 * gu1)
            t[3] = qz * z1 + eta * (rho * lam[3] + d01 * bl0 + d11 * bl1) + (d01 * gu0 + d11 * gu1)
        if eff:  # λ_p°(n) = −2 ρ_u (u(n) − p(n)) + (∂u/∂p(n))ᵀ ∂J/∂u
            j00, j01, j10, j11 = jacobian_pair(Wa1, Wa2, ybar_a, a, b, c, pc)
            d00, d01 = s0 * xs[pc] * j00, s0 * xs[pc + 1] * j01
            d10, d11 = s1 * xs[pc] * j10, s1 * xs[pc + 1] * j11
            t[pl] = -ge0 + eta * (d00 * bl0 + d10 * bl1) + (d00 * gu0 + d10 * gu1)
            t[pl + 1] = -ge1 + eta * (d01 * bl0 + d11 * bl1) + (d01 * gu0 + d11 * gu1)
    # the action network descends on eq. (14) through eqs. (4), (5)
    descend(Wa1, Wa2, x[: Wa1.shape[1] - 1], ybar_a, dz, a, b, c, prm[P_ALPHA] * prm[P_ARATE] * rg, False)


@njit(cache=True, inline="always")
def _critic_step(Ws1, Ws2, Wc1, Wc2, prm, diag, work, x, lam, t, tJ, rg, sync):
    """Eqs. (19), (20): the shadow critic at x descends toward its target — λ°(n) in t (λ_p in its output
    units), J°(n) = tJ (HDP, GDHP); the critic copies it when `sync` (every K steps, eq. (16)); the signals
    into diag. Returns BAD_TARGET if a target is beyond max_weight or NaN, else OK."""
    a, b, c, mw = prm[P_A], prm[P_B], prm[P_C], prm[P_MAXW]
    design = int(prm[P_DESIGN])
    pl = 4 if prm[P_MEMORY] != 0.0 else 2  # λ_p's place in λ
    eff = prm[P_EFFORT_STATE] != 0.0
    nst = t.shape[0]
    ys = work[W_YS, : Ws2.shape[1]]
    zs = work[W_ZS, : Ws2.shape[0]]
    err = work[W_ERR, : Ws2.shape[0]]
    forward(Ws1, Ws2, x, a, b, c, ys, zs)
    if design == DHP:
        for q in range(nst):
            err[q] = zs[q] - t[q]
        if eff:
            err[pl] = zs[pl] - t[pl] / prm[P_CP]
            err[pl + 1] = zs[pl + 1] - t[pl + 1] / prm[P_CP]
    elif design == GDHP:  # ½ w (Ĵ − J°)² + ½ (1 − w) ‖λ − λ°‖²
        wJ = prm[P_GDHP_WEIGHT]
        err[0] = wJ * (zs[0] - tJ)
        for q in range(nst):
            err[1 + q] = (1.0 - wJ) * (zs[1 + q] - t[q])
        if eff:
            err[1 + pl] = (1.0 - wJ) * (zs[1 + pl] - t[pl] / prm[P_CP])
            err[2 + pl] = (1.0 - wJ) * (zs[2 + pl] - t[pl + 1] / prm[P_CP])
    else:  # HDP: ½ (Ĵ − J°)²
        err[0] = zs[0] - tJ
    descend(Ws1, Ws2, x, ys, err, a, b, c, prm[P_BETA] * rg, True)
    if sync:  # every K steps: critic ← shadow critic
        copy_weights(Ws1, Ws2, Wc1, Wc2)
    bad = False
    l0, l1 = lam[0], lam[1]
    if design == DHP:
        diag[D_LAM], diag[D_LAM + 1], diag[D_TARGET], diag[D_TARGET + 1] = zs[0], zs[1], t[0], t[1]
        for q in range(nst):
            bad = bad or not abs(t[q]) < mw  # also catches NaN
        if bad:
            for q in range(nst):
                diag[D_FAIL + q] = t[q]
    elif design == GDHP:
        diag[D_LAM], diag[D_LAM + 1], diag[D_TARGET], diag[D_TARGET + 1] = zs[1], zs[2], t[0], t[1]
        bad = not abs(tJ) < mw
        for q in range(nst):
            bad = bad or not abs(t[q]) < mw
        if bad:
            diag[D_FAIL] = tJ
            for q in range(nst):
                diag[D_FAIL + 1 + q] = t[q]
    else:
        diag[D_LAM], diag[D_LAM + 1], diag[D_TARGET], diag[D_TARGET + 1] = l0, l1, tJ, zs[0]
        bad = not abs(tJ) < mw
        if bad:
            diag[D_FAIL] = tJ
    diag[D_LAM_NEXT], diag[D_LAM_NEXT + 1] = l0, l1
    return BAD_TARGET if bad else OK


@njit(cache=True)
def _step_one(
    Wa1, Wa2, Ws1, Ws2, Wc1, Wc2, prm, mem, diag, work, v, w, vd, wd, nv, nw, learn_prev, learning, sync, check
):
    """One control step (`VNC.act`), in place.

    learn_prev: complete the learning step of the transition held in `mem` (`_learn`), R(n+1) = (v, ω) measured;
    learning: store this step's transition; sync: copy the shadow critic into the critic after the learning step;
    check: run the weight check (the caller counts the learning steps and decides both). Then the action network
    acts at the inputs of n (eqs. (2), (3); torques in units of torque_scale, clipped at the limit) and the
    controller's memory moves on (z(n+1) = ρ z(n) + (R(n) − R_d(n)), u(n−1) ← u(n)). Returns a status code.
    """
    if learn_prev:
        st = _learn(Wa1, Wa2, Ws1, Ws2, Wc1, Wc2, prm, mem, diag, work, v, w, vd, wd, nv, nw, sync)
        if st != OK:
            return st
    ts, lim = prm[P_TS], prm[P_LIM]
    a, b, c = prm[P_A], prm[P_B], prm[P_C]
    pv, memo, eff = prm[P_PREVIEW] != 0.0, prm[P_MEMORY] != 0.0, prm[P_EFFORT_STATE] != 0.0
    x = work[W_X, : Wa1.shape[1] - 1]
    _inputs(x, prm[P_XS:], v, w, vd, wd, nv, nw, mem[M_Z], mem[M_Z + 1], mem[M_UP], mem[M_UP + 1], pv, memo, eff)
    yb = work[W_YA, : Wa2.shape[1]]
    zo = work[W_ZA1, :2]
    forward(Wa1, Wa2, x, a, b, c, yb, zo)
    u0, u1 = ts * zo[0], ts * zo[1]
    if not (math.isfinite(u0) and math.isfinite(u1)):
        diag[D_FAIL], diag[D_FAIL + 1] = u0, u1
        return BAD_TORQUE
    u0, u1 = min(max(u0, -lim), lim), min(max(u1, -lim), lim)
    diag[D_OUT], diag[D_OUT + 1] = u0, u1
    if learning:
        if check and (weights_bad(Wa1, Wa2, prm[P_MAXW]) or weights_bad(Ws1, Ws2, prm[P_MAXW])):
            return BAD_WEIGHTS
        mem[T_R], mem[T_R + 1], mem[T_RD], mem[T_RD + 1], mem[T_RN], mem[T_RN + 1] = v, w, vd, wd, nv, nw
        mem[T_U], mem[T_U + 1], mem[T_Z], mem[T_Z + 1] = u0, u1, mem[M_Z], mem[M_Z + 1]
        mem[T_UP], mem[T_UP + 1], mem[T_HAS_UP] = mem[M_UP], mem[M_UP + 1], mem[M_HAS_UP]
        for j in range(yb.shape[0]):
            mem[T_YBAR + j] = yb[j]
    if memo:
        rho = prm[P_RHO]
        mem[M_Z] = rho * mem[M_Z] + (v - vd)
        mem[M_Z + 1] = rho * mem[M_Z + 1] + (w - wd)
    mem[M_UP], mem[M_UP + 1], mem[M_HAS_UP] = u0, u1, 1.0
    return OK


@njit(cache=True)
def step(W, S, v, w, vd, wd, nv, nw, flags, n_updates):
    """One controller's step (`_step_one`) on its weights W and the rest of its state S (`_unpack`), after
    `n_updates` learning steps; `flags` ORs `LEARN_PREV` and `LEARNING` (two arrays and two ints: numba's call costs
    per argument). The critic's sync and the weight check follow `schedule` (every `WEIGHT_CHECK_EVERY` steps)."""
    Wa1, Wa2, Ws1, Ws2, Wc1, Wc2, prm, mem, diag, work = _unpack(W, S)
    learn_prev, learning = (flags & LEARN_PREV) != 0, (flags & LEARNING) != 0
    _, sync, check = schedule(prm, n_updates, learn_prev, learning, WEIGHT_CHECK_EVERY)
    return _step_one(
        Wa1,
        Wa2,
        Ws1,
        Ws2,
        Wc1,
        Wc2,
        prm,
        mem,
        diag,
        work,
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
    )


@njit(cache=True)
def step_batch(W, S, R, Rd, Rn, active, learn, learning, every, status, n_updates):
    """N controllers' steps: W and S have a leading batch axis (one row per member); R, R_d, R_d(n+1) are (N, 2).

    Member i is skipped unless `active[i]`; it learns its held transition if `learn[i]`. As `VNC.act` does for one
    controller, the kernel decides each member's critic sync (every K = prm[P_K] learning steps) and weight check
    (every `every`), and counts its learning steps in `n_updates[i]`. Writes `status[i]`; returns the number of
    failures in this call.
    """
    n_fail = 0
    for i in range(W.shape[0]):
        if not active[i]:
            continue
        Wa1, Wa2, Ws1, Ws2, Wc1, Wc2, prm, mem, diag, work = _unpack(W[i], S[i])
        n1, sync, check = schedule(prm, n_updates[i], learn[i], learning, every)
        st = _step_one(
            Wa1,
            Wa2,
            Ws1,
            Ws2,
            Wc1,
            Wc2,
            prm,
            mem,
            diag,
            work,
            R[i, 0],
            R[i, 1],
            Rd[i, 0],
            Rd[i, 1],
            Rn[i, 0],
            Rn[i, 1],
            learn[i],
            learning,
            sync,
            check,
        )
        status[i] = st
        if st != BAD_LAMBDA_NEXT:  # every other outcome completed the learning step (as `VNC._raise` counts)
            n_updates[i] = n1
        if st != OK:
            n_fail += 1
    return n_fail
