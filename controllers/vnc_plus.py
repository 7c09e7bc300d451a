"""DHP with preview, memory and effort: the VNC's options beyond the paper (`VNCConfig.preview`, `memory`, `effort`).

The paper's VNC (`controllers.vnc.VNC`) is memoryless and sees R_d(n) only, so it cannot beat the one-step lag of
its plant (u(n) acts on R(n+1)) and has no integral action but what learning supplies. Each option is off by
default (then `make_vnc` builds the paper's `VNC`, bit for bit); `DHPPlus` takes any combination:

- **preview**: the action network and the critics also see the next command R_d(n+1), exogenous like R_d(n):
  it changes the networks' inputs, not the Jacobians of eq. (18). The critic at n+1 then sees the state of the
  augmented system at n+1, [R(n+1), R_d(n+1), R_d(n+2)] (without preview, the paper's [R(n+1), R_d(n)]).
- **memory**: the state gains the leaky tracking-error integral z(n+1) = ρ z(n) + (R(n) − R_d(n)), 0 ≤ ρ ≤ 1
  (`memory_leak`), an extra input of the networks; λ gains its two components, λ = [λ_R, λ_z]. The augmented
  model: ∂[R, z](n+1)/∂[R, z](n) = [[Ā, 0], [I, ρ I]], ∂[R, z](n+1)/∂u(n) = [B̄; 0]; the utility gains
  ½ q_z ‖z(n)‖² (`memory_weight`), or the integral would earn the critic nothing.
- **effort**: U(n) = eq. (12) + ρ_u ‖u(n) − u(n−1)‖² (`effort`). Now ∂U/∂u ≠ 0, so eq. (14) gains 2 ρ_u Δu(n)
  and the critic target is eq. (17), whose (∂u/∂R)ᵀ ∂U/∂u term eq. (18) drops. By default u(n−1) is treated as
  exogenous (the simple choice: no input, no λ_p, no term at an episode's first step). With `effort_state` it is
  a state p(n) (u(−1) = 0): an input of the networks (÷ τ_s) and a λ component λ_p, with p(n+1) = u(n), so
  ∂J/∂u gains η λ_p°(n+1) (what u(n) costs in U(n+1)) and λ_p°(n) = −2 ρ_u Δu(n) + (∂u/∂p(n))ᵀ g; the critic
  outputs λ_p in units of the nominal B̄'s largest entry (or 2 ρ_u τ_s if larger: `DHPPlus._cp`), so its targets are
  of order one (in units of 2 ρ_u τ_s they were ~40 and the critic diverged; docs/results.md has what each variant
  measured).

One learning step, for the transition n → n+1 (s = [R, z], x the networks' inputs at n, g = ∂J/∂u, Q =
diag(`utility_weights`), the identity in eq. (12)):

    U(n)     = ¼ (R − R_d)ᵀ Q (R − R_d) + ½ q_z ‖z(n)‖² + ρ_u ‖u(n) − u(n−1)‖²                (12) + options
    g        = ∂U/∂u + η B̄ᵀ λ_R°(n+1),   ∂U/∂u = 2 ρ_u (u(n) − u(n−1))                      (14) + effort
    λ_R°(n)  = ½ Q (R(n) − R_d(n)) + η Āᵀ λ_R°(n+1) + η λ_z°(n+1) + (∂u/∂R(n))ᵀ g            (17)
    λ_z°(n)  = q_z z(n) + η ρ λ_z°(n+1) + (∂u/∂z(n))ᵀ g                                       (17), memory
    λ_p°(n)  = −2 ρ_u (u(n) − p(n)) + (∂u/∂p(n))ᵀ g,  g += η λ_p°(n+1)                (17), effort as a state
    the action network descends g (no push beyond a saturated motor), the shadow critic eq. (20).

The other designs take the options on the same augmented state and inputs (`PLUS_CLASSES`; the critic's meaning
as in `controllers.adp`): **HDP** (`HDPPlus`) with λ(n+1) = ∂Ĵ/∂s(n+1) through its critic (eq. (6)) in g and
J°(n) = U(n) + η Ĵ(n+1) as its target; **GDHP** (`GDHPPlus`) with outputs [Ĵ, λ], λ used as DHP's, trained on J°
and the λ° above (weights `gdhp_weight`, 1 − it); **ADHDP** (`ADHDPPlus`) with Q̂(x, u/τ_s), g = ∂Q̂/∂u(n) from the
shadow critic, Q°(n) = U(n) + η Q̂(x(n+1), u⁺) (u⁺ the action network's clipped answer at n+1); **IDHP**
(`controllers.adp.IDHPPlus`) as DHP on its identified Ā, B̄. Every design but DHP adds `excitation` while learning.

`_learn` is the reference in numpy; `controllers.vnc_plus_kernel` compiles the same step for every design (the
default, `VNCConfig.kernel`), tested against it. Never imports MuJoCo.
"""

from __future__ import annotations

import numpy as np
from wmr_sim.controllers import vnc_kernel as k
from wmr_sim.controllers import vnc_plus_kernel as pk
from wmr_sim.controllers.nominal import NominalModel
from wmr_sim.controllers.vnc import _WEIGHT_CHECK_EVERY, VNC, DivergenceError, VNCConfig, excite

VARIANTS: dict[str, dict] = {
    "preview": {"preview": True},
    "memory": {"memory": True},
    "effort": {"effort": 1e-5, "effort_state": False},
    "plus": {"preview": True, "memory": True},
    "fast": {"preview": True, "memory": True, "input_scale": (2.5, 1.0, 2.5, 1.0)},
    "smooth": {"preview": True, "effort": 1e-6, "effort_state": True, "utility_weights": (3.0, 1.0)},
}
"""Named option sets (`wmr compare` rows ``dhp_<name>``, `compare.dhp_variants`), from benchmarks/vnc_options.py
(docs/results.md): "plus" (configs/dhp-plus.toml) came closest to the classic loops' targets with the torque rate kept
below PI's; "fast" (v and v_d seen × 2.5: the v channel learns ~(b̄_v/b̄_ω)² ≈ 1/120 as fast as ω through B̄ᵀλ)
tracks eq. (27) below 0.002 m/s at a higher torque rate; "smooth" (configs/dhp-smooth.toml: preview, u(n−1) as a
state, the v error weighed 3 in U) tracks eq. (27) below 0.002 m/s with smooth torques and a coarse encoder's
jitter halved, but settles eq. (28) 2–3× worse than "plus" while it learns."""


class DHPPlus(VNC):
    """DHP with the options `VNCConfig.preview`, `memory`, `effort` (module docstring); the base of the other designs'
    classes with them (`PLUS_CLASSES`), which differ by `VNCConfig.design` only."""

    HAS_KERNEL = True

    def __init__(self, config: VNCConfig, *, model: NominalModel, rng: np.random.Generator) -> None:
        self._pv, self._mem = bool(config.preview), bool(config.memory)
        self._eff = config.effort > 0.0 and config.effort_state  # u(n−1) a state: an input and a λ component
        self._code = pk.CODES[config.design]
        self.N_IN = 4 + 2 * self._pv + 2 * self._mem + 2 * self._eff
        self._nst = 2 + 2 * self._mem + 2 * self._eff
        """The state's size, s = [R, z, p]."""
        self.CRITIC_IN = self.N_IN + 2 * (self._code == pk.ADHDP)  # ADHDP's critic also sees u(n)/τ_s
        self.CRITIC_OUT = {pk.DHP: self._nst, pk.HDP: 1, pk.GDHP: 1 + self._nst, pk.ADHDP: 1}[self._code]
        self._rho, self._qz, self._rho_u = config.memory_leak, config.memory_weight, config.effort
        self._q = np.array(config.utility_weights, dtype=float)
        n = self._nst
        self._failures = {
            pk.DHP: ("critic output lambda(n+1)", "critic target lambda°(n)", n, n),
            pk.HDP: ("critic output J(n+1)", "critic target", 1 + n, 1),
            pk.GDHP: ("critic output (J, lambda)(n+1)", "critic target (J, lambda)°(n)", 1 + n, 1 + n),
            pk.ADHDP: ("critic output Q(n+1)", "critic target", 1, 1),
        }[self._code]
        """The design's names of a non-finite critic output and of a critic target beyond `max_weight`, and how many
        values each failure reports (the reference and the compiled step alike)."""
        self._plus_compiled = config.kernel == "compiled"
        super().__init__(dataclasses_replace_kernel(config), model=model, rng=rng)
        self.config = config
        xs = np.array(config.input_scale, dtype=float)
        scales = [xs[0], xs[1], xs[2], xs[3]]
        if self._pv:
            scales += [xs[2], xs[3]]
        if self._mem:
            scales += [config.memory_scale, config.memory_scale]
        if self._eff:
            scales += [1.0 / config.torque_scale, 1.0 / config.torque_scale]
        self._xs_all = np.array(scales)
        """The networks' input scales: R and R_d as `input_scale`, R_d(n+1) as R_d, z × `memory_scale`, u(n−1) in
        units of `torque_scale`."""
        self._zcol = 4 + 2 * self._pv
        self._pcol = self._zcol + 2 * self._mem
        self._states = np.array(
            [0, 1] + [self._zcol, self._zcol + 1] * self._mem + [self._pcol, self._pcol + 1] * self._eff
        )
        """The inputs that are the state s (the others, R_d(n) and R_d(n+1), are exogenous)."""
        self._plam = 2 + 2 * self._mem  # λ_p's place in λ
        _, b = model.jacobians_floats(0.0, 0.0)
        self._cp = max(2.0 * config.effort * config.torque_scale, max(abs(x) for x in b))
        """λ_p's unit: the critic outputs λ_p / this. λ_p°(n) = ∂U/∂p + (∂u/∂p)ᵀ g is of the size of g = ∂J/∂u ~
        η B̄ᵀλ_R, so the unit is the nominal B̄'s largest entry (the torque's effect on R in one step, ~0.015 per N m;
        a scale only: IDHP's learning never uses it), or ∂U/∂p's 2 ρ_u τ_s if larger. In units of 1 the critic's
        random initial outputs (~0.1) would swamp ηB̄ᵀλ_R ~ 1e-3 in ∂J/∂u (measured: bang-bang and divergence); in
        units of 2 ρ_u τ_s (2e-4 at ρ_u 1e-5) the targets were ~40 and the critic's weights passed max_weight
        within two cycles on MuJoCo."""
        self._lam_scale = np.ones(self._nst)
        if self._eff and self._code in (pk.DHP, pk.GDHP):
            self._lam_scale[self._plam : self._plam + 2] = self._cp
        self._excited = config.design != "dhp"
        """Every design but the paper's adds `excitation` while learning (as `controllers.adp`)."""
        if self._excited:  # drawn after the initial weights, as `controllers.adp._Excited`: seeds stay reproducible
            self._noise = np.random.default_rng(rng.integers(2**63))
        if self._plus_compiled:
            self._prm = k.pack_params(config, model)
            self._opt = np.zeros(pk.N_OPT)
            self._opt[:6] = (self._rho, self._qz, self._rho_u, float(self._pv), float(self._mem), float(self._eff))
            self._opt[6] = self._cp
            self._opt[pk.O_DESIGN], self._opt[pk.O_GDHP_WEIGHT] = self._code, config.gdhp_weight
            self._opt[pk.O_Q : pk.O_Q + 2] = self._q
            # [7]: 1.0 to take Ā, B̄ from [8:16] (IDHP's identified model)
            self._state = np.zeros(pk.N_STATE)
            self._prev_buf = np.zeros(pk.PREV_HEAD + self.action.W2.shape[1])
            self._diag = np.zeros(pk.N_DIAG)
            self._out = np.zeros(2)
        else:
            self._diag = np.zeros(pk.N_DIAG)
        self.reset()

    # the options' extra diagnostics: λ has four components with memory
    @property
    def wants_preview(self) -> bool:
        """Whether the episode should pass the coming commands (`set_preview`) before each `act`."""
        return self._pv

    def set_preview(self, commands) -> None:
        """The commands known ahead, R_d(n+1), … (only the first is used); none: R_d(n) is held."""
        c = np.asarray(commands, dtype=float).reshape(-1, 2)
        self._next = (float(c[0, 0]), float(c[0, 1])) if len(c) else None

    def reset(self) -> None:
        super().reset()
        self._next = None
        self._z = np.zeros(2)
        """z(n), the error integral (memory)."""
        self._u_prev = (0.0, 0.0) if self._eff else None
        """u(n−1), the torque of the previous step in this episode (effort); at an episode's start 0 as a state
        (`effort_state`), None (no term) when exogenous."""
        if getattr(self, "_plus_compiled", False) and hasattr(self, "_state"):
            self._state[:] = 0.0

    @property
    def z(self) -> np.ndarray:
        """The present error integral z(n) (memory)."""
        if self._plus_compiled:
            return self._state[0:2].copy()
        return self._z.copy()

    # -------------------------------------------------------------------------------------- acting
    def _inputs(self, v, w, vd, wd, nxt, z, up=None) -> np.ndarray:
        x = [v, w, vd, wd]
        if self._pv:
            x += [nxt[0], nxt[1]]
        if self._mem:
            x += [float(z[0]), float(z[1])]
        if self._eff:
            x += [float(up[0]), float(up[1])]
        return np.array(x) * self._xs_all

    def act(self, R, R_d) -> np.ndarray:
        """Wheel torques for R(n), R_d(n) (and R_d(n+1) from `set_preview` with preview); learns the previous
        transition first, as `VNC.act`. While learning, every design but DHP adds `excitation` (stored as the
        transition's u(n) and as u(n−1))."""
        out = self._act_plus(R, R_d)
        if not (self._excited and self.learning and self.config.excitation > 0.0):
            return out
        u0, u1 = self._excite(float(out[0]), float(out[1]))
        if self._plus_compiled:
            self._prev_buf[6], self._prev_buf[7] = u0, u1
            self._state[2], self._state[3] = u0, u1
        else:
            p = self._prev
            self._prev = (*p[:5], u0, u1, p[7])
            self._u_prev = (u0, u1)
        return np.array((u0, u1))

    def _excite(self, u0: float, u1: float) -> tuple[float, float]:
        return excite(self._noise, self.config.excitation, self._lim, u0, u1)

    def _act_plus(self, R, R_d) -> np.ndarray:
        v, w, vd, wd = float(R[0]), float(R[1]), float(R_d[0]), float(R_d[1])
        nxt = self._next if (self._pv and self._next is not None) else (vd, wd)
        self._next = None
        if self.learning and self._prev is not None:
            self._before_learn(v, w)
        if self._plus_compiled:
            return self._act_plus_compiled(v, w, vd, wd, nxt)
        if self.learning and self._prev is not None:
            self._learn(v, w, vd, wd, nxt)
        x = self._inputs(v, w, vd, wd, nxt, self._z, self._u_prev)
        zo, xbar, ybar = self.action.forward(x)
        u0, u1 = self._torques(zo)
        if self.learning:
            if self.n_updates % _WEIGHT_CHECK_EVERY == 0:
                self.check_weights()
            self._prev = ((v, w, vd, wd), self._z.copy(), x, xbar, ybar, u0, u1, self._u_prev)
        if self._mem:  # z(n+1) = ρ z(n) + (R(n) − R_d(n))
            self._z = self._rho * self._z + np.array((v - vd, w - wd))
        self._u_prev = (u0, u1)
        return np.array((u0, u1))

    def _before_learn(self, v: float, w: float) -> None:
        """Called before the learning step of the held transition, R(n+1) = (v, ω) measured (IDHP identifies here)."""

    def _model_jacobians(self, v: float, w: float):
        """Ā(n), B̄(n) of eq. (11) as float tuples: the nominal model's at R(n) (IDHP: identified online)."""
        return self.model.jacobians_floats(v, w)

    def _act_plus_compiled(self, v, w, vd, wd, nxt) -> np.ndarray:
        self._nxt = nxt  # R_d(n+1) for `_kernel_step`, which `VNC._act_compiled` calls
        return self._act_compiled(v, w, vd, wd)

    def _kernel_step(self, v, w, vd, wd, learn_prev, learning, sync, check) -> int:
        a, s, c = self.action, self.shadow_critic, self.critic
        return pk.step(
            a.W1,
            a.W2,
            s.W1,
            s.W2,
            c.W1,
            c.W2,
            self._prm,
            self._opt,
            self._xs_all,
            self._state,
            self._prev_buf,
            self._diag,
            self._out,
            v,
            w,
            vd,
            wd,
            self._nxt[0],
            self._nxt[1],
            learn_prev,
            learning,
            sync,
            check,
        )

    def _raise(self, status: int, n1: int) -> None:
        name_out, name_target, n_out, n_target = self._failures
        if status == k.BAD_LAMBDA_NEXT:
            raise DivergenceError(name_out, [float(x) for x in self._diag[pk.D_FAIL : pk.D_FAIL + n_out]])
        self.n_updates = n1
        if status == k.BAD_TARGET:
            raise DivergenceError(
                f"{name_target} (limit max_weight={self._max_weight})",
                [float(x) for x in self._diag[pk.D_FAIL : pk.D_FAIL + n_target]],
            )
        if status == k.BAD_TORQUE:
            raise DivergenceError("torque u(n)", [float(x) for x in self._diag[pk.D_FAIL : pk.D_FAIL + 2]])
        self.check_weights()
        raise AssertionError(f"the compiled step returned status {status} but the weights check passes")

    # ------------------------------------------------------------------------------------ learning
    def learning_signals(self, v1: float, w1: float, vd1: float, wd1: float, nxt1):
        """For the transition held in `_prev` and R(n+1) = (v1, ω1): U(n), λ(n+1) (in physical units: DHP's critic
        outputs, GDHP's λ outputs, HDP's ∂Ĵ/∂s(n+1); ADHDP: ∂Q̂/∂u(n)), g = ∂J/∂u (eq. (14) + effort; ADHDP's
        ∂Q̂/∂u) and the critic's target: DHP [λ_R°(n), λ_z°(n), λ_p°(n)] (eq. (17), the blocks its options have),
        HDP and ADHDP [J°(n)] = [U(n) + η Ĵ(n+1)], GDHP [J°(n), λ°(n)]; nothing is updated."""
        (v, w, vd, wd), z, x, _, ybar_a, u0, u1, u_prev = self._prev
        eta, ts, code = self._eta, self._ts, self._code
        (a11, a12, a21, a22), (b11, b12, b21, b22) = self._model_jacobians(v, w)  # eq. (11)
        A = np.array(((a11, a12), (a21, a22)))
        B = np.array(((b11, b12), (b21, b22)))
        if self._predicted:
            (v1, w1), _, _ = self.model.predict_floats(v, w, u0, u1)
        e = np.array((v - vd, w - wd))
        du = np.zeros(2) if u_prev is None else np.array((u0 - u_prev[0], u1 - u_prev[1]))
        qe = self._q * e  # ∂U/∂R × 2: eq. (12) with `utility_weights`
        U = 0.25 * float(e @ qe) + 0.5 * self._qz * float(z @ z) * self._mem + self._rho_u * float(du @ du)
        z1 = self._rho * z + e  # z(n+1)
        if self._pv:  # the critic at the augmented state of n+1 (u(n) is u(n+1 − 1))
            x_c = self._inputs(v1, w1, vd1, wd1, nxt1, z1, (u0, u1))
        else:
            x_c = self._inputs(v1, w1, vd, wd, None, z1, (u0, u1))
        name_out = self._failures[0]
        if code == pk.ADHDP:  # Q̂(n+1) at u⁺, the action network's (clipped) answer there; g from the shadow critic
            za1, _, _ = self.action.forward(x_c)
            up = np.clip(ts * za1, -self._lim, self._lim)
            Q1 = float(self.critic.forward(np.concatenate([x_c, up / ts]))[0][0])
            if not np.isfinite(Q1):
                raise DivergenceError(name_out, [Q1])
            _, _, ybar_s = self.shadow_critic.forward(np.concatenate([x, (u0 / ts, u1 / ts)]))
            jin = self.shadow_critic.input_jacobian(ybar_s)  # ∂Q̂/∂(u/τ_s) in the last two columns
            g = np.array((float(jin[0, self.N_IN]) / ts, float(jin[0, self.N_IN + 1]) / ts))
            return U, g, g, np.array((U + eta * Q1,))
        out1, _, ybar_c = self.critic.forward(x_c)
        J1 = float(out1[0])
        if code == pk.HDP:  # λ(n+1) = ∂Ĵ/∂s(n+1) through the critic (eq. (6)), per unscaled input
            lam_next = self.critic.input_jacobian(ybar_c)[0, self._states] * self._xs_all[self._states]
            if not (np.isfinite(J1) and np.isfinite(lam_next).all()):
                raise DivergenceError(name_out, [J1, *(float(q) for q in lam_next)])
        else:
            if not np.isfinite(out1).all():
                raise DivergenceError(name_out, [float(q) for q in out1])
            lam_next = out1[1:] if code == pk.GDHP else out1
            if self._eff:  # the critic's λ_p outputs are in units of `_cp` (`_lam_scale`)
                lam_next = lam_next * self._lam_scale
        lR = lam_next[:2]
        g = 2.0 * self._rho_u * du + eta * (B.T @ lR)  # ∂J/∂u, eq. (14) + effort
        if self._eff:  # u(n) is the state p(n+1): ∂p(n+1)/∂u(n) = I
            g = g + eta * lam_next[self._plam : self._plam + 2]
        tJ = U + eta * J1  # HDP's and GDHP's J°(n)
        if code == pk.HDP:
            return U, lam_next, g, np.array((tJ,))
        D = ts * self.action.input_jacobian(ybar_a) * self._xs_all[None, :]  # ∂u/∂(unscaled inputs), eq. (6)
        target = 0.5 * qe + eta * (A.T @ lR) + D[:, 0:2].T @ g  # eq. (17)
        if self._mem:
            lz = lam_next[2:4]
            target = target + eta * lz
            tz = self._qz * z + eta * self._rho * lz + D[:, self._zcol : self._zcol + 2].T @ g
            target = np.concatenate([target, tz])
        if self._eff:  # λ_p°(n) = ∂U/∂p(n) + (∂u/∂p(n))ᵀ g, ∂U/∂p = −2 ρ_u (u(n) − p(n))
            tp = -2.0 * self._rho_u * du + D[:, self._pcol : self._pcol + 2].T @ g
            target = np.concatenate([target, tp])
        if code == pk.GDHP:
            target = np.concatenate([(tJ,), target])
        return U, lam_next, g, target

    def _learn(self, v1: float, w1: float, vd1: float, wd1: float, nxt1) -> None:
        """One learning step for the transition held in `_prev` (module docstring), R(n+1) = (v1, ω1) measured,
        R_d(n+1) = (vd1, wd1) and R_d(n+2) = nxt1 known now."""
        _, _, x, xbar_a, ybar_a, u0, u1, _ = self._prev
        U, lam_next, g, target = self.learning_signals(v1, w1, vd1, wd1, nxt1)
        self.last_utility = U
        dz = self._ts * g
        lim = self._lim
        if (u0 >= lim and dz[0] < 0.0) or (u0 <= -lim and dz[0] > 0.0):
            dz[0] = 0.0
        if (u1 >= lim and dz[1] < 0.0) or (u1 <= -lim and dz[1] > 0.0):
            dz[1] = 0.0
        act = self.action
        dW1, dW2 = act.gradients(dz, xbar_a, ybar_a)
        act.W1 -= self._alpha * dW1
        act.W2 -= self._alpha * dW2
        sc = self.shadow_critic
        code = self._code
        if code == pk.ADHDP:
            x = np.concatenate([x, (u0 / self._ts, u1 / self._ts)])
        out, xbar_s, ybar_s = sc.forward(x)
        if code == pk.DHP:  # eq. (20), in output units
            err = out - target / self._lam_scale
        elif code == pk.GDHP:
            wJ = self.config.gdhp_weight
            err = np.concatenate([(wJ * (out[0] - target[0]),), (1.0 - wJ) * (out[1:] - target[1:] / self._lam_scale)])
        else:
            err = out - target
        dW1, dW2 = sc.gradients(err, xbar_s, ybar_s)
        sc.W1 -= self._beta * dW1
        sc.W2 -= self._beta * dW2
        self.n_updates += 1
        if self.n_updates % self._sync_every == 0:
            self.critic.copy_weights_from(sc)
        if code == pk.DHP:
            self.last_lam, self.last_lam_next, self.last_lam_target = out[:2], lam_next[:2], target[:2]
        elif code == pk.GDHP:
            self.last_lam, self.last_lam_next, self.last_lam_target = out[1:3], lam_next[:2], target[1:3]
        else:  # the scalar critics: λ(n) = λ(n+1) = the action's gradient signal, "target" = (J°, Ĵ)
            self.last_lam, self.last_lam_next = lam_next[:2], lam_next[:2]
            self.last_lam_target = np.array((float(target[0]), float(out[0])))
        mw = self._max_weight
        if not (np.abs(target) < mw).all():
            raise DivergenceError(f"{self._failures[1]} (limit max_weight={mw})", [float(t) for t in target])


class HDPPlus(DHPPlus):
    """HDP (`controllers.adp.HDP`) with the options: the critic estimates J over the augmented inputs; the action
    descends ∂U/∂u + η (B̄ᵀ ∂Ĵ/∂R(n+1) + ∂Ĵ/∂p(n+1)), ∂Ĵ/∂s through the critic; target J° = U(n) + η Ĵ(n+1)."""


class GDHPPlus(DHPPlus):
    """GDHP (`controllers.adp.GDHP`) with the options: the critic's outputs are [Ĵ, λ] over the augmented state,
    trained on J° as `HDPPlus` and λ° as `DHPPlus` (eq. (17)), weighted by `gdhp_weight`; the action as DHP's."""


class ADHDPPlus(DHPPlus):
    """ADHDP (`controllers.adp.ADHDP`) with the options: Q̂(x, u/τ_s) over the augmented inputs x; the action descends
    ∂Q̂/∂u from the shadow critic; target Q° = U(n) + η Q̂(x(n+1), u⁺). No model anywhere."""


PLUS_CLASSES: dict[str, type[DHPPlus]] = {"dhp": DHPPlus, "hdp": HDPPlus, "gdhp": GDHPPlus, "adhdp": ADHDPPlus}
"""`VNCConfig.design` → its class with the options (IDHP's is `controllers.adp.IDHPPlus`, which identifies Ā, B̄)."""


def dataclasses_replace_kernel(config: VNCConfig) -> VNCConfig:
    """`config` for `VNC.__init__`: the DHP kernel's buffers are not this class's (it has its own compiled step)."""
    import dataclasses

    return dataclasses.replace(config, kernel="reference")
