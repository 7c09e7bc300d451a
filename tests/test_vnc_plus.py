"""The VNC's options preview, memory and effort (`controllers.vnc`): the learning step against finite differences of
the objectives it descends (eqs. (14) and (17) with the options) for each design, and the
plumbing (the paper's VNC when every option is off, checkpoints, the drive's preview, bad settings)."""

import copy

import numpy as np
import pytest
from vnc_helpers import fd, primed
from wmr_sim.controllers.nominal import NominalModel
from wmr_sim.controllers.vnc import VNC, IdentifiedModel, VNCConfig, make_vnc

CMDS = np.array([(0.30, -0.10), (0.34, -0.06), (0.37, -0.02), (0.39, 0.01), (0.40, 0.03)])
MEAS = np.array([(0.28, -0.12), (0.31, -0.09), (0.33, -0.04), (0.36, -0.01)])
ALL = dict(
    preview=True, memory=True, effort=2e-3, effort_state=True, memory_weight=0.02, memory_scale=0.5, memory_leak=0.9
)


def _primed(**kw) -> VNC:
    """A controller with the options `ALL` (`kw` over them) that has acted three times (so u(n−1) and z(n) exist),
    holding the third transition (`vnc_helpers.primed`)."""
    vnc = primed(MEAS[:3], CMDS, seed=5, **{**ALL, **kw})
    assert vnc.config.has_options and vnc._prev.u_prev is not None
    return vnc


def _parts(vnc: VNC):
    p = vnc._prev
    (v, w), (vd, wd), z, (u0, u1), u_prev = p.R, p.Rd, p.z, p.u, p.u_prev
    A, B = (np.array(m).reshape(2, 2) for m in vnc.model.jacobians_floats(v, w))
    return np.array((v, w)), np.array((vd, wd)), z.copy(), np.array((u0, u1)), np.array(u_prev), A, B


def _utility(vnc, R, Rd, z, u, u_prev) -> float:
    c = vnc.config
    e = R - Rd
    return (
        0.25 * e @ (np.array(c.utility_weights) * e)
        + 0.5 * c.memory_weight * z @ z * c.memory
        + c.effort * (u - u_prev) @ (u - u_prev)
    )


OPTION_SETS = [
    {},
    {"memory": False},
    {"preview": False},
    {"effort": 0.0},
    {"effort_state": False},
    {"utility_weights": (3.0, 0.5)},
]


def _next_inputs(vnc, v1, w1, nxt, s1=None):
    """The critic's inputs at n+1 (`_primed`'s transition, R(n+1) = (v1, ω1), R_d(n+2) = nxt): the state
    s(n+1) = [R(n+1), z(n+1), u(n)] (or `s1`), R_d(n+1) = CMDS[3] with preview, else R_d(n)."""
    R, Rd, z, u, _, _, _ = _parts(vnc)
    if s1 is None:
        s1 = np.concatenate([(v1, w1), vnc.config.memory_leak * z + (R - Rd), u])
    if vnc.config.preview:
        return vnc._inputs(s1[0], s1[1], *CMDS[3], nxt, s1[2:4], s1[4:6])
    return vnc._inputs(s1[0], s1[1], Rd[0], Rd[1], None, s1[2:4], s1[4:6])


def _lam_p(vnc, lam_next):
    """λ_p°(n+1), the critic's outputs for u(n) as the state p(n+1) (zeros when u(n−1) is not a state)."""
    if not vnc._eff:
        return np.zeros(2)
    k = vnc._plam
    return lam_next[k : k + 2]


@pytest.mark.parametrize(
    "kw",
    [
        *OPTION_SETS,
        {"design": "hdp"},
        {"design": "hdp", "effort": 0.0},
        {"design": "gdhp"},
        {"design": "gdhp", "memory": False, "utility_weights": (3.0, 0.5)},
    ],
)
def test_action_step_descends_utility_plus_eta_lambda_B_u(kw):
    """g = ∂/∂u [U(n) + η λ_R(n+1)ᵀ B̄ u + η λ_p(n+1)ᵀ u] (effort makes U depend on u; with u(n−1) a state, u(n)
    is the next state's p), and the action's weight change is −α ∂/∂w of that objective through the network; λ(n+1)
    is DHP's and GDHP's critic output, HDP's ∂Ĵ/∂s(n+1) (checked in its own test)."""
    vnc = _primed(**kw)
    R, Rd, z, u, u_prev, A, B = _parts(vnc)
    nxt = (0.41, 0.04)
    U, lam_next, g, _ = vnc.learning_signals(0.38, 0.0, *CMDS[3], nxt)
    lR, lp = lam_next[:2], _lam_p(vnc, lam_next)
    eta = vnc.config.eta

    def objective(uu):
        return _utility(vnc, R, Rd, z, uu, u_prev) + eta * lR @ (B @ uu) + eta * lp @ uu

    uu = u.copy()
    np.testing.assert_allclose(g, fd(lambda: objective(uu), uu), rtol=1e-6, atol=1e-10)
    assert U == pytest.approx(_utility(vnc, R, Rd, z, u, u_prev), rel=1e-12)

    after = copy.deepcopy(vnc)
    after._learn(0.38, 0.0, *CMDS[3], nxt)
    x = vnc._prev.x
    net = copy.deepcopy(vnc.action)

    def through_weights():
        zz, _, _ = net.forward(x)
        return objective(vnc.config.torque_scale * zz)

    for layer in ("W1", "W2"):
        grad = fd(through_weights, getattr(net, layer))
        step = getattr(after.action, layer) - getattr(vnc.action, layer)
        np.testing.assert_allclose(step, -vnc.config.alpha * grad, rtol=1e-5, atol=1e-10, err_msg=layer)


@pytest.mark.parametrize(
    "kw", [*OPTION_SETS, {"preview": False, "memory_leak": 1.0}, {"design": "gdhp"}, {"design": "gdhp", "effort": 0.0}]
)
def test_critic_target_is_the_gradient_of_the_one_step_objective_in_the_augmented_state(kw):
    """Eq. (17) with the options: λ°(n) = ∂/∂s [U(s, u(s)) + η λ°(n+1)ᵀ s(n+1)] over s = [R, z, p] (p = u(n−1) when
    it is a state), with s(n+1) = [Ā R + B̄ u(s), ρ z + (R − R_d), u(s)] (Ā, B̄ at the linearisation point) and u(s)
    the action network."""
    vnc = _primed(**kw)
    R, Rd, z, u, u_prev, A, B = _parts(vnc)
    c = vnc.config
    nxt_n = vnc._prev.x[4:6] / np.array(c.input_scale[2:4]) if c.preview else None
    U, lam_next, _, target = vnc.learning_signals(0.38, 0.0, *CMDS[3], (0.41, 0.04))
    lp = _lam_p(vnc, lam_next)
    if c.design == "gdhp":  # [J°(n), λ°(n)]: J° = U(n) + η Ĵ(n+1) beside DHP's λ°
        J1 = vnc.critic.forward(_next_inputs(vnc, 0.38, 0.0, (0.41, 0.04)))[0][0]
        assert target[0] == pytest.approx(U + c.eta * J1, rel=1e-12)
        np.testing.assert_allclose(
            lam_next, vnc.critic.forward(_next_inputs(vnc, 0.38, 0.0, (0.41, 0.04)))[0][1:] * vnc._lam_scale, rtol=1e-12
        )
        target = target[1:]

    def objective(s):
        RR, zz, pp = s[:2], s[2:4], s[4:6]
        x = vnc._inputs(RR[0], RR[1], Rd[0], Rd[1], nxt_n, zz, pp)
        uu = c.torque_scale * vnc.action.forward(x)[0]
        nxt_state = A @ RR + B @ uu
        val = _utility(vnc, RR, Rd, zz, uu, pp) + c.eta * lam_next[:2] @ nxt_state + c.eta * lp @ uu
        if c.memory:
            val += c.eta * lam_next[2:4] @ (c.memory_leak * zz + (RR - Rd))
        return val

    s = np.concatenate([R, z, u_prev])
    grad = fd(lambda: objective(s), s)
    want = np.concatenate([grad[:2], grad[2:4] if c.memory else [], grad[4:6] if vnc._eff else []])
    np.testing.assert_allclose(target, want, rtol=1e-6, atol=1e-10)
    assert len(target) == 2 + 2 * c.memory + 2 * vnc._eff


def test_every_option_off_is_the_papers_vnc():
    vnc = make_vnc(VNCConfig(), model=NominalModel(), rng=np.random.default_rng(0))
    assert type(vnc) is VNC and not VNCConfig().has_options
    plus = make_vnc(VNCConfig(preview=True, memory=True), model=NominalModel(), rng=np.random.default_rng(0))
    assert plus.action.W1.shape == (10, 1 + 8) and plus.critic.W2.shape == (4, 11)
    every = make_vnc(
        VNCConfig(preview=True, memory=True, effort=1e-5, effort_state=True),
        model=NominalModel(),
        rng=np.random.default_rng(0),
    )
    assert every.action.W1.shape == (10, 1 + 10) and every.critic.W2.shape == (6, 11)  # u(n−1): input and state


def test_memory_integrates_the_error_whether_or_not_it_learns():
    vnc = make_vnc(
        VNCConfig(memory=True, memory_leak=0.5, learning=False), model=NominalModel(), rng=np.random.default_rng(0)
    )
    vnc.act((0.1, 0.0), (0.3, 0.2))
    vnc.act((0.2, 0.1), (0.3, 0.2))
    np.testing.assert_allclose(vnc.z, 0.5 * np.array((-0.2, -0.2)) + np.array((-0.1, -0.1)))
    vnc.reset()
    np.testing.assert_array_equal(vnc.z, 0.0)


@pytest.mark.parametrize(
    "kw, needle",
    [
        ({"memory": "yes"}, "VNCConfig.memory"),
        ({"memory_leak": 1.5}, "memory_leak"),
        ({"effort": -1.0}, "effort"),
        ({"memory_scale": 0.0}, "memory_scale"),
        ({"utility_weights": (1.0, 0.0)}, r"utility_weights\[1\]"),
        ({"utility_weights": (1.0,)}, "utility_weights must have 2 entries"),
    ],
)
def test_bad_option_settings_name_the_field(kw, needle):
    with pytest.raises(ValueError, match=needle):
        VNCConfig(**kw)


@pytest.mark.slow
def test_a_checkpoint_brings_its_options_and_the_drive_passes_the_pncs_preview(tmp_path):
    """A run trained with preview and memory loads as such whatever the settings say (its networks' inputs depend on
    them), and in autonomous drive the VNC is given the PNC's dummy output R_d(n+1) before each step."""
    import dataclasses

    from wmr_sim.io.recording import RerunSink
    from wmr_sim.settings import Settings, build
    from wmr_sim.studies.experiments import load_trained, train

    s = build({"train": {"cycles": 4, "plant": "nominal"}, "vnc": {"preview": True, "memory": True}})
    train(s, tmp_path / "r", progress=False, sink=RerunSink("off"))
    vnc = load_trained(tmp_path / "r", dataclasses.replace(Settings(), train=s.train))
    assert vnc.config.preview and vnc.config.memory and vnc.wants_preview

    from wmr_sim.controllers.planner import Planner, PlannerConfig
    from wmr_sim.controllers.pnc import PNC

    from wmr_sim.studies.experiments import load_inverse_model, make_plant
    from wmr_sim.tasks.episodes import run_drive_episode

    seen = []
    orig = vnc.set_preview

    def spy(c):
        seen.append(np.array(c, dtype=float).reshape(-1, 2))
        orig(c)

    vnc.set_preview = spy
    pnc = PNC(load_inverse_model(tmp_path / "r", s))
    plant = make_plant(s)
    planner = Planner(np.array([[0.0, 0.0], [3.0, 0.0]]), PlannerConfig(), dt=plant.dt)
    ep = run_drive_episode(plant, vnc, pnc, planner, start=(0.0, 0.0, 0.0), time_limit_s=1.0)
    assert len(seen) == len(ep.R_d) > 10
    assert all(p.shape == (1, 2) and np.isfinite(p).all() for p in seen)
    assert not all(np.allclose(p[0], rd) for p, rd in zip(seen, ep.R_d, strict=True))  # not R_d(n) held


@pytest.mark.parametrize(
    "file, variant",
    [
        ("dhp-plus.toml", "plus"),
        ("dhp-smooth.toml", "smooth"),
        ("dhp-quick.toml", "quick"),
        ("dhp-balanced.toml", "balanced"),
        ("dhp-steady.toml", "steady"),
    ],
)
def test_the_settings_files_are_their_variants(file, variant):
    """configs/dhp-plus.toml (what `wmr train --config configs/dhp-plus.toml` trains) and the `wmr compare` row
    dhp_plus are the same option set; so are configs/dhp-smooth.toml and dhp_smooth, configs/dhp-quick.toml and
    dhp_quick, configs/dhp-balanced.toml and dhp_balanced, configs/dhp-steady.toml and dhp_steady."""
    import dataclasses
    import tomllib
    from pathlib import Path

    from wmr_sim.controllers.adp import VARIANTS

    from wmr_sim.settings import Settings, build

    text = (Path(__file__).resolve().parent.parent / "configs" / file).read_text()
    got = build(tomllib.loads(text)).vnc
    assert got == dataclasses.replace(Settings().vnc, **VARIANTS[variant]) and got.has_options


def test_idhp_takes_the_options_on_its_identified_model():
    """IDHP with preview and memory: the options' step on the incremental model it identifies (no Table-1
    parameter), compiled = reference over three cycles with excitation and the identification warm-up; G within
    10 % of the nominal model's B̄ on the nominal plant; its identification state round-trips."""
    from wmr_sim.tasks import commands as cmd
    from wmr_sim.tasks.episodes import run_velocity_episode
    from wmr_sim.tasks.nominal_plant import NominalPlant

    out = {}
    for kernel in ("compiled", "reference"):
        cfg = VNCConfig(kernel=kernel, design="idhp", excitation=1.0, alpha=0.3, preview=True, memory=True)
        vnc = make_vnc(cfg, model=NominalModel(), rng=np.random.default_rng(2))
        assert vnc.identified is not None and vnc.action.W1.shape == (10, 9)
        plant = NominalPlant()
        eps = [run_velocity_episode(plant, vnc, cmd.supervised_drive()).torque for _ in range(3)]
        out[kernel] = (eps, vnc.state_dict(), vnc.n_updates, vnc.rls_steps)
    # 999 transitions a cycle; the least squares need the one before (998 a cycle); the first 51 only identify
    assert out["compiled"][3] == out["reference"][3] == 3 * 998
    assert out["compiled"][2] == out["reference"][2] == 3 * 999 - (IdentifiedModel.WARMUP + 1)
    for a, b in zip(out["compiled"][0], out["reference"][0], strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-8, atol=1e-9)
    for key, val in out["reference"][1].items():
        np.testing.assert_allclose(out["compiled"][1][key], val, rtol=1e-8, atol=1e-9, err_msg=key)
    G = out["compiled"][1]["idhp.theta"][2:].T
    B = np.array(NominalModel().jacobians_floats(0.3, 0.0)[1]).reshape(2, 2)
    np.testing.assert_allclose(G, B, rtol=0.1)
    again = make_vnc(cfg, model=NominalModel(), rng=np.random.default_rng(9))
    again.load_state_dict(out["reference"][1])
    np.testing.assert_array_equal(again.identified.theta, vnc.identified.theta)
    assert again.rls_steps == vnc.rls_steps


@pytest.mark.parametrize("kw", [{}, {"effort": 0.0}, {"memory": False, "effort_state": False}])
def test_hdp_with_the_options_differentiates_its_critic_in_the_augmented_state(kw):
    """HDP: λ(n+1) = ∂Ĵ/∂s(n+1) over s = [R, z, p] (finite differences of the critic at the inputs of n+1), which
    the action step uses as DHP uses its critic's λ (`test_action_step_…`), and the target J° = U(n) + η Ĵ(n+1)."""
    vnc = _primed(design="hdp", **kw)
    c = vnc.config
    nxt = (0.41, 0.04)
    U, lam_next, _, target = vnc.learning_signals(0.38, 0.0, *CMDS[3], nxt)
    R, Rd, z, u, _, _, _ = _parts(vnc)
    s1 = np.concatenate([(0.38, 0.0), c.memory_leak * z + (R - Rd), u])
    grad = fd(lambda: vnc.critic.forward(_next_inputs(vnc, 0, 0, nxt, s1))[0][0], s1)
    want = np.concatenate([grad[:2], grad[2:4] if c.memory else [], grad[4:6] if vnc._eff else []])
    np.testing.assert_allclose(lam_next, want, rtol=1e-6, atol=1e-10)
    J1 = vnc.critic.forward(_next_inputs(vnc, 0.38, 0.0, nxt))[0][0]
    np.testing.assert_allclose(target, [U + c.eta * J1], rtol=1e-12)


@pytest.mark.parametrize("kw", [{}, {"effort": 0.0, "preview": False}])
def test_adhdp_with_the_options_descends_its_q_in_u_and_targets_u_plus_eta_q_next(kw):
    """ADHDP: g = ∂Q̂(x(n), u)/∂u at u(n) (finite differences of the shadow critic over the augmented inputs), the
    action's weight change −α ∂Q̂/∂w through the network; target Q° = U(n) + η Q̂(x(n+1), u⁺), u⁺ the action
    network's clipped answer at x(n+1)."""
    vnc = _primed(design="adhdp", **kw)
    c = vnc.config
    ts = c.torque_scale
    nxt = (0.41, 0.04)
    U, _, g, target = vnc.learning_signals(0.38, 0.0, *CMDS[3], nxt)
    x, u = vnc._prev.x, np.array(vnc._prev.u)
    assert vnc.shadow_critic.W1.shape[1] == 1 + len(x) + 2

    def q(uu):
        return vnc.shadow_critic.forward(np.concatenate([x, uu / ts]))[0][0]

    uu = u.copy()
    np.testing.assert_allclose(g, fd(lambda: q(uu), uu), rtol=1e-6, atol=1e-12)
    x1 = _next_inputs(vnc, 0.38, 0.0, nxt)
    up = np.clip(ts * vnc.action.forward(x1)[0], -c.torque_limit, c.torque_limit)
    Q1 = vnc.critic.forward(np.concatenate([x1, up / ts]))[0][0]
    np.testing.assert_allclose(target, [U + c.eta * Q1], rtol=1e-12)

    after = copy.deepcopy(vnc)
    after._learn(0.38, 0.0, *CMDS[3], nxt)
    net = copy.deepcopy(vnc.action)

    def through_weights():
        return q(np.clip(ts * net.forward(x)[0], -c.torque_limit, c.torque_limit))

    for layer in ("W1", "W2"):
        grad = fd(through_weights, getattr(net, layer))
        step = getattr(after.action, layer) - getattr(vnc.action, layer)
        np.testing.assert_allclose(step, -c.alpha * grad, rtol=1e-5, atol=1e-10, err_msg=layer)


def test_a_checkpoint_brings_what_defines_its_critic(tmp_path):
    """u(n−1) as a state shapes the networks' inputs and λ; effort, memory_weight and utility_weights define U, what
    the critic's outputs estimate: a run loads with its own, whatever the settings say, and continues bit for bit."""
    import dataclasses

    from wmr_sim.controllers.adp import VARIANTS

    from wmr_sim.io.recording import RerunSink
    from wmr_sim.settings import Settings, build
    from wmr_sim.studies.experiments import load_trained, make_plant, train
    from wmr_sim.tasks import commands as cmd
    from wmr_sim.tasks.episodes import run_velocity_episode

    opts = {**VARIANTS["smooth"], "memory": True, "memory_weight": 3e-4}
    s = build(
        {
            "train": {"cycles": 2, "plant": "nominal"},
            "vnc": {k: list(v) if isinstance(v, tuple) else v for k, v in opts.items()},
        }
    )
    train(s, tmp_path / "r", progress=False, sink=RerunSink("off"))
    vnc = load_trained(tmp_path / "r", dataclasses.replace(Settings(), train=s.train))
    for key, val in opts.items():
        assert getattr(vnc.config, key) == val, key
    same = load_trained(tmp_path / "r", s)
    pat = cmd.PATTERNS["eq28"]()
    a = run_velocity_episode(make_plant(s), vnc, pat).torque
    b = run_velocity_episode(make_plant(s), same, pat).torque
    np.testing.assert_array_equal(a, b)
