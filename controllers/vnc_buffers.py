"""The compiled step's two buffers on the Python side (`controllers.vnc_kernel` documents their blocks): `Buffers`,
the numpy `views` of them that `VNC`'s networks and blocks are, and `pack_params`, the kernel's settings block for a
`VNCConfig` (eq. (7)'s constants of the nominal model, the design's code, the options). Never imports MuJoCo."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from wmr_sim.controllers import vnc_kernel as K
from wmr_sim.controllers.nominal import NominalModel
from wmr_sim.controllers.vnc_config import VNCConfig


class Buffers(NamedTuple):
    """A controller's two arrays, which the compiled step works on (`controllers.vnc_kernel` documents their blocks):
    the networks' weights and everything else; the networks' matrices and `VNC`'s `_prm`, `_mem_buf`, `_diag` are
    views of them."""

    W: np.ndarray
    S: np.ndarray


def views(W: np.ndarray, S: np.ndarray) -> tuple[np.ndarray, ...]:
    """The views `controllers.vnc_kernel._unpack` makes, in numpy: (Wa1, Wa2, Ws1, Ws2, Wc1, Wc2, prm, mem, diag,
    work)."""
    n_in, ja, cin, jc, cout = (int(S[i]) for i in (K.P_NIN, K.P_JA, K.P_CIN, K.P_JC, K.P_COUT))
    shapes = [(ja, n_in + 1), (2, ja + 1), (jc, cin + 1), (cout, jc + 1), (jc, cin + 1), (cout, jc + 1)]
    out, o = [], 0
    for shape in shapes:
        n = shape[0] * shape[1]
        out.append(W[o : o + n].reshape(shape))
        o += n
    m, d, wk, width = (int(S[i]) for i in (K.P_MEM, K.P_DIAG, K.P_WORK, K.P_WIDTH))
    return (*out, S[:m], S[m:d], S[d:wk], S[wk : wk + K.N_WORK * width].reshape(K.N_WORK, width))


def pack_params(config: VNCConfig, model: NominalModel, *, code: int, xs: np.ndarray, cp: float, shapes) -> np.ndarray:
    """The kernel's S for a `VNCConfig`, its nominal model (eq. (7)'s constants and Δ), its design's code, the
    networks' input scales, λ_p's unit and the networks' shapes (n_in, J_action, critic inputs, J_critic, critic
    outputs): `prm` filled in, `mem`, `diag` and `work` zero."""
    lay = K.layout(*shapes)
    p = np.zeros(lay["S"])
    p[K.P_TS], p[K.P_LIM], p[K.P_ETA] = config.torque_scale, config.torque_limit, config.eta
    p[K.P_ALPHA], p[K.P_BETA], p[K.P_MAXW] = config.alpha, config.beta, config.max_weight
    p[K.P_A], p[K.P_B], p[K.P_C] = config.a, config.b, config.c
    p[K.P_PRED] = 1.0 if config.critic_input == "predicted" else 0.0
    p[K.P_DT] = model.dt
    p[K.P_CV], p[K.P_CW], p[K.P_BU], p[K.P_BW] = model.coefficients
    p[K.P_K] = config.critic_sync_every
    p[K.P_DESIGN], p[K.P_GDHP_WEIGHT] = code, config.gdhp_weight
    p[K.P_QV], p[K.P_QW] = config.utility_weights
    p[K.P_RHO], p[K.P_QZ], p[K.P_RHO_U] = config.memory_leak, config.memory_weight, config.effort
    p[K.P_PREVIEW], p[K.P_MEMORY] = float(config.preview), float(config.memory)
    p[K.P_EFFORT_STATE] = float(config.effort > 0.0 and config.effort_state)
    p[K.P_CP] = cp
    p[K.P_RHO_C] = config.control_weight
    p[K.P_PRECOND] = config.precondition if config.design != "adhdp" else 0.0
    p[K.P_PBASE], p[K.P_PDECAY] = p[K.P_PRECOND], config.precondition_decay
    p[K.P_STEP_LIMIT], p[K.P_STEP_WINDOW] = config.action_step_limit, config.action_step_window
    p[K.P_CLIP_JAC] = float(config.clipped_jacobian)
    p[K.P_ERR_LIMIT], p[K.P_ERR_REL] = config.error_rate_limit, config.error_rate_relative
    p[K.P_ERR_WINDOW] = config.error_rate_window
    p[K.P_QUAD] = float(config.critic_features == "quadratic")
    p[K.P_WARMUP], p[K.P_ARATE], p[K.P_DECAY] = config.action_warmup, 1.0, config.action_decay
    p[K.P_NIN], p[K.P_JA], p[K.P_CIN], p[K.P_JC], p[K.P_COUT] = shapes
    p[K.P_MEM], p[K.P_DIAG], p[K.P_WORK], p[K.P_WIDTH] = lay["mem"], lay["diag"], lay["work"], lay["width"]
    p[K.P_XS : K.P_XS + len(xs)] = xs
    return p
