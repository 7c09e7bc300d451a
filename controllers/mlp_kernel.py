"""The perceptron of `controllers.mlp` (eqs. (2)-(6)) in the scalar loops numba compiles (``cache=True``), on the
arrays of its layout (W1 (J, 1+I) with the bias in column 0, W2 (K, 1+J)): the forward pass, the input Jacobian,
the descent of eqs. (4), (5), the copy of one network into another and the weight check. The compiled VNC step
(`controllers.vnc_kernel`) runs its three networks through these. Never imports MuJoCo."""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def forward(W1, W2, x, a, b, c, ybar, z):
    """Eqs. (2), (3): ȳ = [1, a tanh(b W1 x̄)] into `ybar`, z̄ = c W2 ȳ into `z`."""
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
def input_jacobian(W1, W2, ybar, a, b, c, k, i):
    """Eq. (6): ∂z̄_k/∂x_i (input i counted from 0, the bias left out)."""
    ba = b / a
    s = 0.0
    for j in range(W1.shape[0]):
        y = ybar[j + 1]
        s += c * W2[k, j + 1] * (ba * (a - y) * (a + y)) * W1[j, i + 1]
    return s


@njit(cache=True)
def jacobian_pair(W1, W2, ybar, a, b, c, i):
    """Eq. (6) of a two-output network for the inputs i, i + 1: (∂z̄_0/∂x_i, ∂z̄_0/∂x_i+1, ∂z̄_1/∂x_i, ∂z̄_1/∂x_i+1)."""
    ba = b / a
    j00, j01, j10, j11 = 0.0, 0.0, 0.0, 0.0
    for j in range(W1.shape[0]):
        y = ybar[j + 1]
        slope = ba * (a - y) * (a + y)
        g0 = c * W2[0, j + 1] * slope
        g1 = c * W2[1, j + 1] * slope
        j00 += g0 * W1[j, i + 1]
        j01 += g0 * W1[j, i + 2]
        j10 += g1 * W1[j, i + 1]
        j11 += g1 * W1[j, i + 2]
    return j00, j01, j10, j11


@njit(cache=True)
def descend(W1, W2, x, ybar, g, a, b, c, rate, critic):
    """W ← W − rate Σ_k g_k ∂z̄_k/∂W (eqs. (4), (5)) at the forward pass (x, ȳ); W1's step from W2 before it moves.
    The action network (eq. (14)) and the shadow critic (eq. (20)) sum over their outputs in the orders the paper's
    DHP kernel first had (`critic`), which the golden runs hold to the bit."""
    ba = b / a
    for j in range(W1.shape[0]):
        y = ybar[j + 1]
        slope = ba * (a - y) * (a + y)
        s = 0.0
        if critic:
            for k in range(W2.shape[0]):
                s += g[k] * W2[k, j + 1]
            step = rate * (c * s * slope)
        else:
            for k in range(W2.shape[0]):
                s += g[k] * (c * W2[k, j + 1] * slope)
            step = rate * s
        W1[j, 0] -= step
        for i in range(x.shape[0]):
            W1[j, i + 1] -= step * x[i]
    rc = rate * c
    for k in range(W2.shape[0]):
        for j in range(W2.shape[1]):
            W2[k, j] -= rc * g[k] * ybar[j]


@njit(cache=True)
def weights_bad(W1, W2, mw):
    """True if a weight is non-finite or its magnitude exceeds mw (`VNC.check_weights` on one network)."""
    m = 0.0
    for W in (W1, W2):
        for x in W.flat:
            if not math.isfinite(x):
                return True
            m = max(m, abs(x))
    return m > mw


@njit(cache=True)
def copy_weights(Ws1, Ws2, Wc1, Wc2):
    """One network's weights into another's of the same shapes — the critic ← the shadow critic every K steps, eq.
    (16); loops: slice assignment costs seconds to compile."""
    for j in range(Ws1.shape[0]):
        for i in range(Ws1.shape[1]):
            Wc1[j, i] = Ws1[j, i]
    for k in range(Ws2.shape[0]):
        for j in range(Ws2.shape[1]):
            Wc2[k, j] = Ws2[k, j]
