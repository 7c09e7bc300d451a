"""A posture controller by kinematic MPC over the planned poses of eq. (26) — beside the PNC, fuzzy, pure pursuit
and Kanayama, with the same interface (``reset(pose)``, ``command(pose, planned, target=...)`` → (v_d, ω_d)).

The reference over the horizon: the planner's poses for n+1 and n+2 (eq. (26)), continued by eq. (26) itself
(`controllers.planner.plan_step`) toward the planner's target, with the planner's step d_p = |p(n+2) − p(n+1)|
and the heading limit φ_max: q_r(1), q_r(2), …, q_r(N+1); its speeds u_r(k) = (v_r, ω_r) move q_r(k) to q_r(k+1).

The model: the unicycle x⁺ = x + Δ v cos θ, y⁺ = y + Δ v sin θ, θ⁺ = θ + Δ ω, behind a velocity loop with the
one-step lag of eq. (27)'s floor: the command issued at n moves the robot from n+1 on, so the pose at n+1 is
fixed by the previous command, q(1) = f(q(0), u(−1)), and the commands u(0) … u(N−1) place q(2) … q(N+1).
Linearised about the reference (the tracking error e = q − q_r in the world frame, ũ = u − u_r):

    e(k+1) = A(k) e(k) + B(k) ũ(k),   A = [[1, 0, −Δ v_r sin θ_r], [0, 1, Δ v_r cos θ_r], [0, 0, 1]],
                                       B = [[Δ cos θ_r, 0], [Δ sin θ_r, 0], [0, Δ]],

minimise Σ_{k=2}^{N+1} e(k)ᵀ Q e(k) + Σ_k ũ(k)ᵀ R ũ(k) + s Σ_k ‖u(k) − u(k−1)‖² subject to 0 ≤ v ≤ v_max,
|ω| ≤ ω_max (a QP in 2N numbers, solved by OSQP). Never imports MuJoCo.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from wmr_sim.controllers.planner import PlannerConfig, plan_step, wrap_angle


@dataclass(frozen=True)
class PostureMPCSettings:
    """Horizon, weights and limits of `PostureMPC`."""

    horizon: int = 10
    """N: commands optimised (10: 0.2 s at Δ = 0.02 s)."""
    q_pos: float = 1.0e4
    """On the position error [m⁻²]."""
    q_heading: float = 1.0e4
    """On the heading error [rad⁻²]. (q_heading, s): the validation-path grid's choice
    (`benchmarks/posture_mpc_weights.py`)."""
    r_v: float = 1.0
    """On the speed's deviation from the reference [(m/s)⁻²]."""
    r_w: float = 0.1
    """On the turn rate's deviation from the reference [(rad/s)⁻²]."""
    s: float = 1.0
    """On the command's change per step (smooth commands)."""
    v_max: float = 1.0
    w_max: float = 2.0

    def __post_init__(self) -> None:
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int) or not 1 <= self.horizon <= 100:
            raise ValueError(f"PostureMPCSettings.horizon must be an integer in [1, 100], got {self.horizon!r}")
        for name in ("q_pos", "q_heading", "r_v", "r_w", "s", "v_max", "w_max"):
            v = getattr(self, name)
            ok = not isinstance(v, bool) and isinstance(v, int | float) and math.isfinite(v)
            if not ok or v < 0 or (v == 0 and name in ("q_pos", "r_v", "r_w", "v_max", "w_max")):
                raise ValueError(
                    f"PostureMPCSettings.{name} must be a finite number > 0 (s, q_heading: ≥ 0), got {v!r}"
                )


def _unicycle(q: np.ndarray, u, dt: float) -> np.ndarray:
    return np.array([q[0] + dt * u[0] * math.cos(q[2]), q[1] + dt * u[0] * math.sin(q[2]), q[2] + dt * u[1]])


class PostureMPC:
    """Kinematic MPC over the planned poses (module docstring)."""

    name = "posture_mpc"

    def __init__(
        self, settings: PostureMPCSettings = PostureMPCSettings(), *, dt: float = 0.02, phi_max: float | None = None
    ) -> None:
        self.cfg, self.dt = settings, float(dt)
        self.phi_max = PlannerConfig().phi_max if phi_max is None else float(phi_max)
        c, n = settings, settings.horizon
        # what does not change from step to step: step k is driven by ū(k) = (u(k−1) + u(k)) / 2, Ū = M U + c;
        # ΔU = D U − [u(−1), 0, …]; the weights; the bounds
        self._M = 0.5 * (np.eye(2 * n) + np.eye(2 * n, k=-2))
        self._D = np.eye(2 * n) - np.eye(2 * n, k=-2)
        self._sDtD = c.s * self._D.T @ self._D
        self._Q = np.kron(np.eye(n), np.diag([c.q_pos, c.q_pos, c.q_heading]))
        self._R = np.kron(np.eye(n), np.diag([c.r_v, c.r_w]))
        self._lo, self._hi = np.tile([0.0, -c.w_max], n), np.tile([c.v_max, c.w_max], n)
        from scipy import sparse

        self._A = sparse.eye(2 * n, format="csc")  # the bounds act on U itself
        self.reset(None)

    def reset(self, pose) -> None:
        self._u_prev = np.zeros(2)

    def reference(self, pose, planned, target) -> np.ndarray:
        """q_r(1) … q_r(N+1): the planned poses n+1, n+2, continued by eq. (26) toward `target`."""
        planned = np.asarray(planned, dtype=float)
        ref = [planned[0], planned[1]]
        d_p = float(np.hypot(*(planned[1][:2] - planned[0][:2])))
        while len(ref) < self.cfg.horizon + 1:
            if d_p < 1e-9 or target is None:
                ref.append(ref[-1].copy())
                continue
            ref.append(np.array(plan_step(tuple(ref[-1]), target, d_p_max=d_p, phi_max=self.phi_max)))
        return np.array(ref[: self.cfg.horizon + 1])

    def command(self, pose, planned, context=None, *, target=None) -> tuple[float, float]:
        """(v_d, ω_d) at `pose`. Its reference continues `planned` (eq. (26)); `target` (a point) only when given
        explicitly: in a drive the planner's target point (`context.target`) is not used, as it never was."""
        import osqp
        from scipy import sparse

        c, dt, n = self.cfg, self.dt, self.cfg.horizon
        q0 = np.asarray(pose, dtype=float)
        ref = np.vstack([q0, self.reference(q0, planned, target)[:n]])  # (n + 1, 3): q_r(0) = q(0) … q_r(n)
        steps = np.diff(ref, axis=0)
        u_r = np.column_stack([np.hypot(steps[:, 0], steps[:, 1]) / dt, [wrap_angle(a) / dt for a in steps[:, 2]]])
        # Ū = M U + c, with u(−1) the command already issued
        M, Q, R, lo, hi = self._M, self._Q, self._R, self._lo, self._hi
        cvec = np.zeros(2 * n)
        cvec[:2] = 0.5 * self._u_prev
        # E = [e(1) … e(n)] = G (Ū − Ū_r)   (e(0) = 0: the reference starts at the robot)
        As = [
            np.array([[1, 0, -dt * v * math.sin(th)], [0, 1, dt * v * math.cos(th)], [0, 0, 1]])
            for th, v in zip(ref[:n, 2], u_r[:, 0], strict=True)
        ]
        Bs = [np.array([[dt * math.cos(th), 0], [dt * math.sin(th), 0], [0, dt]]) for th in ref[:n, 2]]
        G = np.zeros((3 * n, 2 * n))
        for j in range(n):
            blk = Bs[j]
            for i in range(j, n):
                if i > j:
                    blk = As[i] @ blk
                G[3 * i : 3 * i + 3, 2 * j : 2 * j + 2] = blk
        Ur = u_r.ravel()
        GM, off = G @ M, G @ (cvec - Ur)
        prev = np.zeros(2 * n)
        prev[:2] = self._u_prev
        H = GM.T @ Q @ GM + R + self._sDtD
        g = GM.T @ Q @ off - R @ Ur - c.s * self._D.T @ prev
        # a fresh solver each step, as always (its numbers); the algebra named, so OSQP does not look for its CUDA and
        # MKL builds (a failed import each) on every call
        solver = osqp.OSQP(algebra="builtin")
        solver.setup(sparse.csc_matrix(np.triu(H)), g, self._A, lo, hi, verbose=False, polishing=False)
        res = solver.solve(raise_error=False)
        ok = res.x is not None and np.all(np.isfinite(res.x[:2]))
        u = np.clip(res.x[:2] if ok else np.linalg.solve(H, -g)[:2], lo[:2], hi[:2])
        self._u_prev = u
        return float(u[0]), float(u[1])
