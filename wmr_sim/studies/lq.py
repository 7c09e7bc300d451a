"""The linear-quadratic check of every adaptive-critic design: where the optimum is known, does each learn it?

Near an operating point R₀ = (v₀, 0) the nominal model of eqs. (7)-(11) is linear — x = R − R₀,

    x(n+1) = Ā x(n) + B̄ u(n),     Ā, B̄ the Jacobians of eq. (11) at R₀ (ω₀ = 0: no torque holds R₀)

— and with the control weight (`VNCConfig.control_weight` ρ_c) the VNC's utility is quadratic,

    U(n) = xᵀ Q x + uᵀ R u,       Q = ¼ diag(q_v, q_ω) (eq. (12)),  R = ρ_c I,

so the cost-to-go J = Σ η^k U(n+k) of the best policy is xᵀ P x with P the discounted Riccati solution

    P = Q + η Āᵀ P Ā − η² Āᵀ P B̄ (R + η B̄ᵀ P B̄)⁻¹ B̄ᵀ P Ā,     u* = −K x,  K = η (R + η B̄ᵀ P B̄)⁻¹ B̄ᵀ P Ā

(the DARE of (√η Ā, √η B̄, Q, R)). Value iteration converges to it (Al-Tamimi, Lewis & Abu-Khalaf 2008), and so must
every design here within what its networks allow: DHP's and IDHP's λ → 2 P x, HDP's Ĵ → xᵀ P x, GDHP both, ADHDP's
Q̂ → the LQ Q-function Q*(x, u) = U(x, u) + η (Ā x + B̄ u)ᵀ P (Ā x + B̄ u), and every action → −K x.

The VNC learns online, as on the robot, on episodes from random initial errors; the plant is the linear model above,
which the VNC is told (`VNC.use_linear_model`; IDHP identifies it). What `check` measures, after training, on a grid
of errors inside the training box (the networks frozen, without excitation):

- ``gain_error``: ‖K̂ − K‖ / ‖K‖ with K̂ = −∂u/∂x at x = 0 (central differences of the action);
- ``action_error``: RMS ‖u(x) + K x‖ / RMS ‖K x‖ over the grid;
- ``critic_error``: the critic against its optimum over the grid, RMS of the difference / RMS of the optimum —
  λ against 2 P x, Ĵ(x) − Ĵ(0) against xᵀ P x, Q̂(x, u) − Q̂(0, 0) against Q*(x, u) at u = −K x + δ;
- ``cost_ratio``: the discounted cost of the learned policy from the grid's corners over x₀ᵀ P x₀ (≥ 1: P is the
  optimum; 1 + ε² for a gain wrong by ε, since the cost is flat at the optimum).

docs/results.md states what each design reaches and why the tolerances of tests/test_lq.py are what they are.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from wmr_sim.controllers.nominal import NominalModel
from wmr_sim.controllers.vnc import DESIGNS, VNC, VNCConfig
from wmr_sim.io.progress import log
from wmr_sim.params import TABLE1


@dataclass(frozen=True)
class LQSettings:
    """The linear-quadratic task and how long each design learns it."""

    v0: float = 0.5
    """The operating point's speed v₀ [m/s] (ω₀ = 0)."""
    control_weight: float = 1.0e-4
    """ρ_c of U's ρ_c ‖u‖² [1/(N m)²]: R of the LQ problem. At 1e-4 the optimal gains are ~20 N m per m/s and per
    rad/s, so the box's errors ask for at most ~18 N m (no saturation: the problem stays linear) and the v channel
    settles in ~20 steps (pole 0.95)."""
    box: tuple[float, float] = (0.3, 0.6)
    """Initial errors are drawn uniformly in ±box = (v [m/s], ω [rad/s]); the check's grid spans the same box."""
    episodes: int = 2000
    """Training episodes, each from a fresh random error."""
    steps: int = 40
    """Steps per episode (Δ each)."""
    dt: float = 0.02
    """Δ [s]."""
    seed: int = 0

    def __post_init__(self) -> None:
        for name, lo in (("episodes", 1), ("steps", 2), ("seed", 0)):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, int) or val < lo:
                raise ValueError(f"LQSettings.{name} must be an integer >= {lo}, got {val!r}")
        for name in ("v0", "control_weight", "dt"):
            val = getattr(self, name)
            if not (isinstance(val, int | float) and math.isfinite(val)):
                raise ValueError(f"LQSettings.{name} must be a finite number, got {val!r}")
        if self.control_weight <= 0 or self.dt <= 0:
            raise ValueError("LQSettings.control_weight and dt must be > 0")
        if len(self.box) != 2 or not all(b > 0 for b in self.box):
            raise ValueError(f"LQSettings.box must be two positive numbers (v, ω), got {self.box!r}")


@dataclass(frozen=True)
class LQProblem:
    """x(n+1) = A x + B u, U = xᵀ Q x + uᵀ R u, discount η; the optimum J* = xᵀ P x, u* = −K x."""

    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    eta: float
    P: np.ndarray
    K: np.ndarray

    def q_function(self, x: np.ndarray, u: np.ndarray) -> float:
        """Q*(x, u) = U(x, u) + η (A x + B u)ᵀ P (A x + B u): the cost of u now and the optimum after."""
        xn = self.A @ x + self.B @ u
        return float(x @ self.Q @ x + u @ self.R @ u + self.eta * xn @ self.P @ xn)


def lq_problem(config: VNCConfig, settings: LQSettings, model: NominalModel | None = None) -> LQProblem:
    """The LQ problem of `config`'s utility (q_v, q_ω, ρ_c = settings.control_weight, η) on the nominal model
    linearised at (v₀, 0), solved by `scipy.linalg.solve_discrete_are`."""
    from scipy.linalg import solve_discrete_are

    model = model or NominalModel(TABLE1, dt=settings.dt)
    a, b = model.jacobians_floats(settings.v0, 0.0)
    A, B = np.array(a).reshape(2, 2), np.array(b).reshape(2, 2)
    Q = 0.25 * np.diag(np.asarray(config.utility_weights, dtype=float))
    R = settings.control_weight * np.eye(2)
    eta = config.eta
    se = math.sqrt(eta)
    P = solve_discrete_are(se * A, se * B, Q, R)
    K = np.linalg.solve(R + eta * B.T @ P @ B, eta * B.T @ P @ A)
    return LQProblem(A, B, Q, R, eta, P, K)


def lq_config(design: str, settings: LQSettings, base: VNCConfig | None = None, **overrides) -> VNCConfig:
    """`base` (the defaults) as `design` at its LQ rates (`LQ_RATES`), with the control weight on."""
    if design not in DESIGNS:
        raise ValueError(f"unknown design {design!r}; choose from {list(DESIGNS)}")
    base = base or VNCConfig()
    kw = {**LQ_RATES[design], "control_weight": settings.control_weight, **overrides}
    return dataclasses.replace(base, design=design, **kw)


LQ_RATES: dict[str, dict] = {
    "dhp": {"alpha": 0.8, "beta": 0.1},
    "idhp": {"alpha": 0.3, "beta": 0.05, "excitation": 1.0},
    "gdhp": {"alpha": 0.8, "beta": 0.1},
    "hdp": {"alpha": 0.8, "beta": 0.1, "excitation": 1.0, "critic_features": "quadratic"},
    "adhdp": {"alpha": 0.01, "beta": 0.1, "excitation": 2.0},
}
"""Each design's rates on the LQ task (its own, not the robot's: the task is smaller and noiseless); HDP with the
critic features it trains with on the robot (`controllers.adp.TUNED`)."""


def train(vnc: VNC, problem: LQProblem, settings: LQSettings, rng: np.random.Generator) -> None:
    """`settings.episodes` episodes of `settings.steps` steps on the linear plant from random errors in ±box, the
    command R₀ throughout, learning as on the robot."""
    R0 = np.array((settings.v0, 0.0))
    box = np.asarray(settings.box, dtype=float)
    A, B = problem.A, problem.B
    for _ in range(settings.episodes):
        x = rng.uniform(-box, box)
        vnc.reset()
        for _ in range(settings.steps):
            u = vnc.act(R0 + x, R0)
            x = A @ x + B @ u


def _grid(box, n: int = 5) -> np.ndarray:
    g0, g1 = np.linspace(-box[0], box[0], n), np.linspace(-box[1], box[1], n)
    return np.array([(a, b) for a in g0 for b in g1])


def _relative(err: np.ndarray, ref: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(err))) / np.sqrt(np.mean(np.square(ref))))


def evaluate(vnc: VNC, problem: LQProblem, settings: LQSettings) -> dict:
    """`gain_error`, `action_error`, `critic_error` (and for GDHP `critic_error_J`), `cost_ratio` (module
    docstring) of the frozen controller."""
    frozen = copy.deepcopy(vnc)
    frozen.learning = False
    R0 = np.array((settings.v0, 0.0))
    box = np.asarray(settings.box, dtype=float)
    P, K = problem.P, problem.K

    def u_of(x):
        frozen.reset()
        return np.asarray(frozen.act(R0 + x, R0), dtype=float)

    h = 1e-4 * box
    Kh = np.empty((2, 2))
    for j in range(2):
        e = np.zeros(2)
        e[j] = h[j]
        Kh[:, j] = -(u_of(e) - u_of(-e)) / (2 * h[j])
    grid = _grid(box)
    u = np.array([u_of(x) for x in grid])
    ustar = -grid @ K.T
    out = {
        "gain_error": float(np.linalg.norm(Kh - K) / np.linalg.norm(K)),
        "action_error": _relative(u - ustar, ustar),
        "gain": Kh.tolist(),
    }
    design = vnc.config.design
    if design in ("dhp", "idhp", "gdhp"):
        lam = np.array([vnc.critic_outputs(R0 + x, R0)[-2:] for x in grid])
        out["critic_error"] = _relative(lam - 2.0 * grid @ P, 2.0 * grid @ P)
    if design in ("hdp", "gdhp"):
        J = np.array([vnc.critic_outputs(R0 + x, R0)[0] for x in grid]) - vnc.critic_outputs(R0, R0)[0]
        Jstar = np.einsum("ni,ij,nj->n", grid, P, grid)
        out["critic_error" if design == "hdp" else "critic_error_J"] = _relative(J - Jstar, Jstar)
    if design == "adhdp":
        du = np.abs(ustar).max(axis=0) + 1e-9
        q0 = vnc.critic_outputs(R0, R0, (0.0, 0.0))[0]
        got, want = [], []
        for x, us in zip(grid, ustar, strict=True):
            for s in (-0.5, 0.0, 0.5):
                uu = us + s * du
                got.append(vnc.critic_outputs(R0 + x, R0, uu)[0] - q0)
                want.append(problem.q_function(x, uu))
        out["critic_error"] = _relative(np.array(got) - np.array(want), np.array(want))
    corners = np.array([(sx * box[0], sy * box[1]) for sx in (-1, 1) for sy in (-1, 1)])
    ratios = []
    horizon = int(math.ceil(math.log(1e-6) / math.log(problem.eta)))  # η^N < 1e-6
    for x0 in corners:
        x, cost, disc = x0.copy(), 0.0, 1.0
        frozen.reset()
        for _ in range(horizon):
            uu = np.asarray(frozen.act(R0 + x, R0), dtype=float)
            cost += disc * float(x @ problem.Q @ x + uu @ problem.R @ uu)
            disc *= problem.eta
            x = problem.A @ x + problem.B @ uu
        ratios.append(cost / float(x0 @ P @ x0))
    out["cost_ratio"] = float(max(ratios))
    return out


def _optimal_states(problem: LQProblem, settings: LQSettings, rng: np.random.Generator) -> np.ndarray:
    """The errors x(n) of `settings`' episodes under the optimal policy u = −K x (the states a converged design
    visits), one row per learning step."""
    box = np.asarray(settings.box, dtype=float)
    closed = problem.A - problem.B @ problem.K
    xs = np.empty((settings.episodes, settings.steps - 1, 2))
    x = rng.uniform(-box, box, size=(settings.episodes, 2))
    for n in range(settings.steps - 1):
        xs[:, n] = x
        x = x @ closed.T
    return xs.reshape(-1, 2)


def _setup(design: str, settings: LQSettings, overrides: dict):
    """The design's config, its LQ problem, a fresh VNC (its initial weights from the seed) and the generator after
    them."""
    config = lq_config(design, settings, **overrides)
    problem = lq_problem(config, settings)
    rng = np.random.default_rng(settings.seed)
    vnc = VNC(config, model=NominalModel(TABLE1, dt=settings.dt), rng=np.random.default_rng(rng.integers(2**63)))
    return config, problem, vnc, rng


def approximator_floor(design: str, settings: LQSettings | None = None, **overrides) -> dict:
    """What the design's networks allow: the same networks (the same initial weights) fitted by the same gradient
    steps (rates α, β), one per learning step the design takes, on the states of optimal episodes, but with the
    known optimum in place of the critic — the action descending the exact ∂J/∂u = ∂Q*(x, u)/∂u (eq. (14) with the
    optimal critic), the critic regressed on 2 P x, xᵀ P x or Q*(x, u) (u = −K x plus the design's excitation) —
    measured as `evaluate` measures the design. A design whose errors reach this floor
    learns what its approximator can; one far above it has a fault of its own."""
    settings = settings or LQSettings()
    config, problem, vnc, rng = _setup(design, settings, overrides)
    R0 = np.array((settings.v0, 0.0))
    P, K, ts = problem.P, problem.K, config.torque_scale
    xs = np.array(config.input_scale, dtype=float)
    act, critic = vnc.action, vnc.shadow_critic
    noise = np.random.default_rng(rng.integers(2**63))
    for x in _optimal_states(problem, settings, rng):
        inp = np.array((R0[0] + x[0], x[1], R0[0], 0.0)) * xs
        z, xbar, ybar = act.forward(inp)
        u = ts * z  # the action's step on the exact ∂J/∂u = ∂Q*(x, u)/∂u, eq. (14) with the optimal critic
        g = 2.0 * problem.R @ u + 2.0 * problem.eta * problem.B.T @ P @ (problem.A @ x + problem.B @ u)
        dW1, dW2 = act.gradients(ts * g, xbar, ybar)
        act.W1 -= config.alpha * dW1
        act.W2 -= config.alpha * dW2
        if design in ("dhp", "idhp"):
            target = 2.0 * P @ x
        elif design == "gdhp":
            target = np.concatenate([(x @ P @ x,), 2.0 * P @ x])
        elif design == "hdp":
            target = np.array((x @ P @ x,))
        else:  # ADHDP: Q*(x, u) at the torques it would apply
            u = -K @ x + noise.normal(0.0, config.excitation, 2)
            target = np.array((problem.q_function(x, u),))
        out, xbar, ybar = critic.forward(vnc.critic_inputs(inp, x, u))
        err = out - target
        if design == "gdhp":
            w = config.gdhp_weight
            err = np.concatenate([(w * err[0],), (1.0 - w) * err[1:]])
        dW1, dW2 = critic.gradients(err, xbar, ybar)
        critic.W1 -= config.beta * dW1
        critic.W2 -= config.beta * dW2
    out = evaluate(vnc, problem, settings)
    out.update(design=design, K=problem.K.tolist(), P=problem.P.tolist())
    return out


def check(design: str, settings: LQSettings | None = None, **overrides) -> dict:
    """Train `design` on the LQ task (`settings`, its `LQ_RATES` and `overrides` of its VNCConfig) and `evaluate` it;
    the problem's K and P come along."""
    settings = settings or LQSettings()
    _, problem, vnc, rng = _setup(design, settings, overrides)
    if design != "idhp":
        vnc.use_linear_model(problem.A, problem.B)
    train(vnc, problem, settings, rng)
    out = evaluate(vnc, problem, settings)
    out.update(design=design, K=problem.K.tolist(), P=problem.P.tolist())
    return out


METRICS = ("critic_error", "critic_error_J", "gain_error", "action_error", "cost_ratio")
"""What `check` and `approximator_floor` report for each design (GDHP also its J output's error)."""


def run(designs=None, settings: LQSettings | None = None, *, progress: bool = True) -> dict:
    """`check` and `approximator_floor` for each design (default: every one): metrics.json's
    ``lq.<design>.<metric>`` and ``lq.<design>.floor.<metric>``, and the problem's P and K."""
    settings = settings or LQSettings()
    designs = list(designs or LQ_RATES)
    out: dict = {"lq.settings": dataclasses.asdict(settings)}
    for d in designs:
        t0 = time.perf_counter()
        got, floor = check(d, settings), approximator_floor(d, settings)
        for k in METRICS:
            if k in got:
                out[f"lq.{d}.{k}"] = got[k]
                out[f"lq.{d}.floor.{k}"] = floor[k]
        out[f"lq.{d}.gain"] = got["gain"]
        out[f"lq.{d}.rates"] = LQ_RATES[d]
        out["lq.K"], out["lq.P"], out["lq.eta"] = got["K"], got["P"], lq_config(d, settings).eta
        log(
            "lq-check",
            f"{d}: critic {got['critic_error']:.4f} (floor {floor['critic_error']:.4f}), gain "
            f"{got['gain_error']:.4f} (floor {floor['gain_error']:.4f}), cost × {got['cost_ratio']:.4f} "
            f"({time.perf_counter() - t0:.1f} s)",
            progress,
        )
    return out


def report_md(m: dict) -> str:
    """The LQ check's page: the problem, then one row per design, each error beside its approximator's floor."""
    s = m["lq.settings"]
    K, P = np.array(m["lq.K"]), np.array(m["lq.P"])
    designs = [k.split(".")[1] for k in m if k.endswith(".gain") and k.count(".") == 2]
    lines = [
        "# The linear-quadratic check (`wmr lq-check`)",
        "",
        f"The nominal model linearised at v₀ = {s['v0']} m/s, ω₀ = 0 (Δ = {s['dt']} s), U = ¼ ‖x‖² + "
        f"{s['control_weight']:g} ‖u‖², η = {m['lq.eta']}; {s['episodes']} episodes of {s['steps']} steps from errors "
        f"uniform in ±{tuple(s['box'])} (m/s, rad/s), seed {s['seed']}. The Riccati solution: "
        f"K = {np.round(K, 2).tolist()} N m per (m/s, rad/s), P = {np.round(P, 4).tolist()}.",
        "",
        "Each design's error after learning, and in brackets its **floor**: the same networks, from the same "
        "initial weights, taking the same gradient steps toward the known optimum (the critic regressed on "
        "2 P x, xᵀ P x or Q*(x, u); the action descending the exact ∂Q*/∂u). A design at its floor learns what "
        "its networks allow; far above it, its updates are at fault. Errors: RMS over a 5 × 5 grid of the box, "
        "relative to the optimum's; gain: ‖K̂ − K‖/‖K‖ at x = 0; cost: the learned policy's discounted cost "
        "from the box's corners over x₀ᵀ P x₀ (the worst corner; ≥ 1).",
        "",
        "| design | rates | critic error | gain error | action error | cost ratio |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for d in designs:

        def cell(k, d=d):
            v, f = m.get(f"lq.{d}.{k}"), m.get(f"lq.{d}.floor.{k}")
            return "—" if v is None else f"{v:.4f} ({f:.4f})"

        critic = cell("critic_error")
        if f"lq.{d}.critic_error_J" in m:
            critic += f"; Ĵ {cell('critic_error_J')}"
        rates = ", ".join(f"{k} {v:g}" if not isinstance(v, str) else f"{k} {v}" for k, v in m[f"lq.{d}.rates"].items())
        lines.append(
            f"| {d} | {rates} | {critic} | {cell('gain_error')} | {cell('action_error')} | "
            f"{m[f'lq.{d}.cost_ratio']:.4f} |"
        )
    return "\n".join(lines) + "\n"
