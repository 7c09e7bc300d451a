"""What the VNC's tests share: the compiled-vs-reference harness (`lockstep`), a controller primed to hold one
transition (`primed`), and central differences (`fd`)."""

from __future__ import annotations

import numpy as np
from wmr_sim.controllers import vnc_kernel as K
from wmr_sim.controllers.nominal import NominalModel
from wmr_sim.controllers.vnc import VNC, VNCConfig, make_vnc

H = 1e-6
"""The step of `fd`."""

RTOL, ATOL = 1e-9, 1e-10
"""The compiled step against the reference (`lockstep`): ``|compiled − reference| ≤ ATOL + RTOL |reference|`` for
every torque, learning signal and weight. The two order a few sums differently (numpy's matrix products and the
reference's array forms of eqs. (14), (17) against the kernel's scalar loops), so a step differs in the last bits,
and learning carries that round-off into the weights, where it grows with them; where a torque meets its limit
or the effort term weighs Δu, a difference in the torque grows fastest. Over two eq. (27) cycles of every design ×
option set (tests/test_vnc_core.py) the worst case is ~3e-10 relative in a torque (DHP with effort 1e-4) and
~2e-12 in a weight: 1e-9 / 1e-10 holds with a margin of ~3, a decade tighter than it would (1e-8) and above that
worst case (1e-10 would not)."""


def fd(f, x: np.ndarray) -> np.ndarray:
    """Central differences of the scalar f() with respect to every entry of x (moved in place and put back)."""
    g = np.zeros_like(x)
    for idx in np.ndindex(x.shape):
        x0 = x[idx]
        x[idx] = x0 + H
        fp = f()
        x[idx] = x0 - H
        fm = f()
        x[idx] = x0
        g[idx] = (fp - fm) / (2 * H)
    return g


def primed(meas, cmds, *, seed: int, **kw) -> VNC:
    """A reference-step controller (`init_range` 0.5, `kw` its other settings) that has acted at each R = meas[n],
    R_d = cmds[n] (with preview, cmds[n + 1:] ahead), learning only at the last: it holds that transition, and with
    more than one step u(n−1) and z(n) exist. Its torques there are inside the limit (unclipped)."""
    cfg = VNCConfig(kernel="reference", init_range=0.5, **kw)
    vnc = make_vnc(cfg, model=NominalModel(), rng=np.random.default_rng(seed))
    vnc.learning = False
    for n in range(len(meas)):
        if n == len(meas) - 1:
            vnc.learning = cfg.learning
        if vnc.wants_preview:
            vnc.set_preview(cmds[n + 1 :])
        u = vnc.act(meas[n], cmds[n])
    assert np.abs(u).max() < cfg.torque_limit
    return vnc


def pair(config: VNCConfig, *, seed: int, model: NominalModel | None = None) -> tuple[VNC, VNC]:
    """The compiled and the reference controller of `config` from the same seed."""
    model = model or NominalModel(dt=0.02, b_convention=config.model_b)
    out = []
    for kernel in ("compiled", "reference"):
        cfg = VNCConfig(**{**config.to_dict(), "kernel": kernel})
        out.append(make_vnc(cfg, model=model, rng=np.random.default_rng(seed)))
    return out[0], out[1]


def _differ(a, b) -> float:
    """How far a is beyond the bound of b: max |a − b| / (ATOL + RTOL |b|) (≤ 1 within it)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float((np.abs(a - b) / (ATOL + RTOL * np.abs(b))).max(initial=0.0))


def _signals(vnc: VNC) -> np.ndarray:
    """The last learning step's U(n), λ(n), λ°(n), λ(n+1) (`VNC.last_utility` …, one slice of its diagnostics) and z."""
    return np.concatenate([vnc._diag[K.D_U : K.D_LAM_NEXT + 2], vnc.z])


def lockstep(fast: VNC, ref: VNC, plants, commands, cycles: int, *, check: bool = True) -> dict:
    """The compiled controller `fast` and the reference `ref` through `cycles` passes of `commands`, each against its
    own plant (`plants`, a pair), compared at every step: the torques, the learning-step count, the last learning
    signals (U, λ, λ°, λ(n+1), z); then every array of the learned state (`state_dict`). With `check`, asserts that
    all are within the bound (`RTOL`, `ATOL`). Returns the worst ratio to the bound per quantity ("torque", "signals",
    "state") and "saturated", the steps with a torque at the limit (so a test can see it exercised the clip)."""
    pf, pr = plants
    u, sig = ([], []), ([], [])
    for _ in range(cycles):
        for x in (pf, pr, fast, ref):
            x.reset()
        for n in range(len(commands)):
            uf = fast.act(pf.encoder_velocity(), commands[n])
            ur = ref.act(pr.encoder_velocity(), commands[n])
            assert fast.n_updates == ref.n_updates
            u[0].append(uf)
            u[1].append(ur)
            if n > 0 and fast.learning:
                sig[0].append(_signals(fast))
                sig[1].append(_signals(ref))
            pf.step(uf)
            pr.step(ur)
    a, b = fast.state_dict(), ref.state_dict()
    assert a.keys() == b.keys()
    worst = {
        "torque": _differ(u[0], u[1]),
        "signals": _differ(sig[0], sig[1]) if sig[0] else 0.0,
        "state": max((_differ(a[key], b[key]) for key in a), default=0.0),
    }
    if check:
        assert max(worst.values()) <= 1.0, worst
    n_sat = int((np.abs(np.array(u[1])) >= ref.config.torque_limit).any(axis=1).sum())
    return {**worst, "saturated": n_sat}
