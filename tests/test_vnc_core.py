"""One adaptive-critic core (`controllers.vnc`): for every design × option set, the compiled step
(`controllers.vnc_kernel`) against the numpy reference (`VNC._learn`), one harness (`vnc_helpers.lockstep`) and one
tolerance; the same divergence from both; and the batch (`controllers.vnc_batch.BatchedVNC`) equal to single
controllers bit for bit."""

import dataclasses

import numpy as np
import pytest
from conftest import one_of_each
from vnc_helpers import lockstep, pair
from wmr_sim.controllers.adp import PLUS_TUNED, TUNED, VARIANTS
from wmr_sim.controllers.nominal import NominalModel
from wmr_sim.controllers.vnc import DESIGNS, DivergenceError, VNCConfig, make_vnc

from wmr_sim.tasks import commands as cmd
from wmr_sim.tasks.episodes import run_velocity_episode
from wmr_sim.tasks.nominal_plant import NominalPlant

BRANCHES = {
    "effort_state": {"memory": True, "effort": 1e-5, "effort_state": True},
    "effort_strong": {"effort": 1e-4},
    "control": {"control_weight": 1e-4},
    "precondition": {"precondition": 0.5},
    "precondition_decay": {"precondition": 0.75, "precondition_decay": 400},
    "step_limit": {"preview": True, "memory": True, "action_step_limit": 1.5, "action_step_window": 50},
    "clipped_jacobian": {
        "memory": True,
        "effort": 1e-5,
        "effort_state": True,
        "clipped_jacobian": True,
        "torque_limit": 6.0,
    },
    "control_effort_state": {"control_weight": 1e-4, "effort": 1e-5, "effort_state": True},
    "predicted": {"preview": True, "critic_input": "predicted", "input_scale": (2.0, 1.5, 2.0, 1.5)},
    "weights": {"utility_weights": (4.0, 1.0), "critic_sync_every": 3, "eta": 0.8},
    "warmup": {"action_warmup": 1500, "action_decay": 700},
    "error_rate_limit": {"preview": True, "memory": True, "error_rate_limit": 0.03},
    "error_rate_limit_predicted": {"critic_input": "predicted", "error_rate_limit": 0.03},
    "error_rate_relative": {"preview": True, "memory": True, "error_rate_relative": 2.0, "error_rate_window": 50},
}
"""Option sets beyond the named ones that reach the kernel's other branches."""
OPTION_SETS = {"paper": {}, **VARIANTS, **BRANCHES}
"""The paper's VNC, the named option sets (`controllers.adp.VARIANTS`) and `BRANCHES`."""
SETTINGS = {
    "input_scale": {"input_scale": (2.5, 2.5, 1.0, 1.0)},
    "predicted_plain": {"critic_input": "predicted"},
    "paper_B_K3_sizes": {"model_b": "paper", "critic_sync_every": 3, "hidden_action": 7, "hidden_critic": 12},
    "abc": {"a": 1.3, "b": 0.7, "c": 1.1, "eta": 0.8},
}
"""The paper's DHP at other settings than the defaults (the networks' sizes and constants, B̄'s convention, K)."""
CASES = [
    (d, o)
    for d in DESIGNS
    for o in OPTION_SETS
    if not (d == "idhp" and "critic_input" in OPTION_SETS[o])  # IDHP has no model to predict with
    # GDHP driven into its 6 N m limit, or at the balanced set's rates, is chaotic: a rounding difference grows
    and not (d == "gdhp" and o in ("clipped_jacobian", "balanced"))
] + [("dhp", s) for s in SETTINGS]


def _config(design: str, options: str, **kw) -> VNCConfig:
    """`design` at its tuned rates (with options, `PLUS_TUNED`'s: at DHP's β 0.1 learning with them is chaotic, and
    rounding grows past any tolerance), excited unless it is the paper's DHP, with the option set `options` (a named
    set's rates for DHP only); or the paper's DHP at the `SETTINGS` of that name."""
    if options in SETTINGS:  # at VNCConfig's defaults otherwise (β 0.01: at the tuned 0.1 rounding grows faster)
        return VNCConfig(**{**SETTINGS[options], **kw})
    opts = OPTION_SETS[options]
    if design != "dhp":  # a named set's own rates are DHP's (`dhp_<variant>`); the others keep theirs
        opts = {k: v for k, v in opts.items() if k not in ("alpha", "beta")}
    base = {**TUNED[design], **(PLUS_TUNED[design] if opts else {})}
    base.update({"excitation": 1.0} if design != "dhp" else {})
    # the options' paths on HDP's and ADHDP's plain critics, at the rates they had with them (their quadratic
    # features have a test of their own: learning with them is chaotic on the nominal plant, and rounding grows)
    if design == "hdp":
        base.update(alpha=0.001, critic_features="plain", **({"beta": 0.01} if opts else {}))
    if design == "adhdp":
        base.update(
            alpha=0.0001, beta=0.01, critic_features="plain", action_warmup=0, critic_sync_every=5, excitation=1.0
        )
    if opts.get("precondition"):  # v learns at ω's rate: at the tuned α chaotic (rounding grows)
        base["alpha"] = 0.1 * base["alpha"]
    return VNCConfig(design=design, **{**base, **opts, **kw})


def _vnc(cfg: VNCConfig, seed: int = 2):
    return make_vnc(cfg, model=NominalModel(), rng=np.random.default_rng(seed))


def _train(vnc, cycles: int = 2):
    plant = NominalPlant()
    return [run_velocity_episode(plant, vnc, cmd.supervised_drive()).torque for _ in range(cycles)]


@pytest.mark.parametrize(("design", "options"), one_of_each(CASES, [f"{d}-{o}" for d, o in CASES]))
def test_the_compiled_step_is_the_reference_for_every_design_and_option_set(design, options):
    """Two eq. (27) cycles on the nominal plant, step by step (`lockstep`): the same torques, learning-step count and
    learning signals every step, then the same learned state; the networks over the inputs the options make (IDHP:
    the identification warm-up included)."""
    cfg = _config(design, options)
    fast, ref = pair(cfg, seed=2, model=NominalModel(b_convention=cfg.model_b))
    for vnc in (fast, ref):
        c = vnc.config
        eff = c.effort > 0 and c.effort_state
        n_in = 4 + 2 * c.preview + 2 * c.memory + 2 * eff
        n_state = 2 + 2 * c.memory + 2 * eff
        cin = n_in + (3 + 7 * (design == "adhdp")) * (c.critic_features == "quadratic")  # the critics' products
        want = {"hdp": (cin, 1), "gdhp": (cin, 1 + n_state), "adhdp": (cin + 2, 1)}.get(design, (cin, n_state))
        assert vnc.action.W1.shape[1] == 1 + n_in
        assert (vnc.critic.W1.shape[1] - 1, vnc.critic.W2.shape[0]) == want
    lockstep(fast, ref, (NominalPlant(), NominalPlant()), cmd.supervised_drive(), cycles=2)
    assert fast.n_updates == ref.n_updates > (1500 if design == "idhp" else 1990)
    assert np.abs(fast.action.W2).max() > 0.01


DIVERGING = [
    ("dhp", "paper", {"alpha": 80.0, "beta": 5.0, "max_weight": 20.0}),
    ("dhp", "plus", {"beta": 5.0}),
    ("hdp", "paper", {"beta": 3.0}),
    ("gdhp", "paper", {"beta": 5.0}),
    ("adhdp", "paper", {"alpha": 0.01}),
    *((d, "plus", {"alpha": 5.0, "beta": 5.0, "max_weight": 50.0}) for d in ("hdp", "gdhp", "adhdp")),
]


@pytest.mark.parametrize(("design", "options", "kw"), DIVERGING, ids=[f"{d}-{o}" for d, o, _ in DIVERGING])
def test_both_steps_report_a_divergence_alike(design, options, kw):
    """Rates that diverge on the nominal plant: both steps stop at the same step, naming the same quantity with the
    same values (to rounding), with the same count of completed learning steps."""
    errs = {}
    for kernel in ("compiled", "reference"):
        vnc = _vnc(_config(design, options, kernel=kernel, **kw))
        with pytest.raises(DivergenceError) as exc:
            _train(vnc, cycles=20)
        errs[kernel] = (exc.value.quantity, exc.value.value, vnc.n_updates)
    (qc, vc, nc), (qr, vr, nr) = errs["compiled"], errs["reference"]
    assert (qc, nc) == (qr, nr)
    if isinstance(vr, str):
        assert vc == vr
    else:
        np.testing.assert_allclose(vc, vr, rtol=1e-6)


BATCHED = [(d, o) for d in DESIGNS for o in ("paper", "effort_state")] + [("dhp", "warmup"), ("adhdp", "warmup")]


@pytest.mark.parametrize(("design", "options"), BATCHED, ids=[f"{d}-{o}" for d, o in BATCHED])
def test_a_batch_of_any_design_is_its_members_run_alone(design, options):
    """`BatchedVNC` of seeds 0, 1 (different rates too) on `NominalBatch`: every member's weights and learning-step
    count equal a single compiled controller's bit for bit after two eq. (27) cycles (IDHP's least squares and the
    excitation run per member as they do alone)."""
    from wmr_sim.controllers.vnc_batch import BatchedVNC

    from wmr_sim.tasks.batched import NominalBatch, supervised_drive_batch

    configs = [_config(design, options), dataclasses.replace(_config(design, options), beta=0.02)]
    batch = BatchedVNC(configs, seeds=[0, 1], dt=0.02)
    res = supervised_drive_batch(NominalBatch(2, dt=0.02), batch, cmd.supervised_drive(), cycles=2)
    assert not res.failures
    for i, (c, seed) in enumerate(zip(configs, [0, 1], strict=True)):
        alone = _vnc(c, seed)
        _train(alone)
        a, b = alone.state_dict(), batch.state_dict(i)
        assert a.keys() == b.keys()
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=f"member {i}: {key}")
        assert batch.n_updates[i] == alone.n_updates > 1000
        assert batch.last_signals(i)["last_utility"] == alone.last_utility


def _hold_the_same_transition(dst, src) -> None:
    """`dst` holds `src`'s transition and learning-step count, its own parameters kept."""
    prm = dst._prm.copy()
    dst._buf.S[:] = src._buf.S
    dst._prm[:] = prm
    dst._prev, dst._u_prev = src._prev, src._u_prev
    dst.n_updates = src.n_updates


@pytest.mark.parametrize("kernel", ["compiled", "reference"])
@pytest.mark.parametrize("decay", [0, 3])
def test_the_action_warmup_ramps_the_actions_rate_from_zero(kernel, decay):
    """action_warmup N (and action_decay D): at the n-th learning step the action moves min(1, n/N) D/(D + n) as far
    as it would without (from the same weights, the same step), the critic as far."""
    n_warm = 4
    plain = _vnc(_config("dhp", "paper", kernel=kernel))
    warm = _vnc(_config("dhp", "paper", kernel=kernel, action_warmup=n_warm, action_decay=decay))
    R, Rd = np.array((0.1, 0.0)), np.array((0.3, 0.1))
    for n in range(1, n_warm + 3):
        before = warm.state_dict()
        plain.load_state_dict(before)
        plain._held = warm._held = n > 1
        if n > 1:
            _hold_the_same_transition(plain, warm)
        plain.act(R + 0.01 * n, Rd)
        warm.act(R + 0.01 * n, Rd)
        if n == 1:
            continue  # nothing held yet: no learning step
        k = warm.n_updates
        assert k == n - 1
        gain = min(1.0, k / n_warm) * (decay / (decay + k) if decay else 1.0)
        a_plain, a_warm = plain.state_dict(), warm.state_dict()
        for layer in ("W1", "W2"):
            key = f"action.{layer}"
            step_plain, step_warm = a_plain[key] - before[key], a_warm[key] - before[key]
            assert np.abs(step_plain).max() > 0.0
            np.testing.assert_allclose(step_warm, gain * step_plain, rtol=1e-9, atol=1e-15)
            key = f"shadow_critic.{layer}"
            np.testing.assert_allclose(a_warm[key], a_plain[key], rtol=1e-12, atol=1e-15)
    with pytest.raises(ValueError, match="action_warmup"):
        VNCConfig(action_warmup=-1)
    with pytest.raises(ValueError, match="action_warmup"):
        VNCConfig(action_warmup=2.5)
    with pytest.raises(ValueError, match="action_decay"):
        VNCConfig(action_decay=-3)


def test_the_input_gain_preconditioner_is_the_power_of_the_gain_ratio():
    """M = (σ_max² (B̄ᵀB̄)⁻¹)^p against numpy's eigendecomposition of the nominal B̄ and of a skewed one: the strong
    direction keeps its rate (eigenvalue 1), the weak one is raised by (λ₊/λ₋)^p; the identity for p = 0 or a
    singular B̄."""
    from wmr_sim.controllers.vnc_kernel import input_gain_preconditioner

    _, b = NominalModel().jacobians_floats(0.3, 0.1)
    for B in (np.array(b).reshape(2, 2), np.array([[0.3, -0.1], [0.05, 0.02]])):
        w, V = np.linalg.eigh(B.T @ B)
        for p in (0.0, 0.5, 0.75, 1.0):
            M = np.array(input_gain_preconditioner(*B.ravel(), p)).reshape(2, 2)
            np.testing.assert_allclose(M, V @ np.diag((w.max() / w) ** p) @ V.T, rtol=1e-9, atol=1e-12)
    assert input_gain_preconditioner(1.0, 1.0, 1.0, 1.0, 1.0) == (1.0, 0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="precondition"):
        VNCConfig(precondition=1.5)


@pytest.mark.parametrize("kernel", ["compiled", "reference"])
def test_the_preconditioners_power_decays_with_the_learning_steps(kernel):
    """precondition_decay N_p: the n-th learning step descends M(p N_p/(N_p + n)) ∂J/∂u — the same step as a
    controller whose constant power is that value, from the same weights and held transition."""
    from wmr_sim.controllers.vnc_kernel import precondition_power

    p, n_p = 0.75, 3
    assert precondition_power(0.0, p, n_p) == p and precondition_power(5.0, p, 0.0) == p
    assert precondition_power(3.0, p, n_p) == pytest.approx(p / 2)
    decaying = _vnc(_config("dhp", "paper", kernel=kernel, precondition=p, precondition_decay=n_p))
    R, Rd = np.array((0.1, 0.0)), np.array((0.3, 0.1))
    for n in range(1, 6):
        before = decaying.state_dict()
        if n > 1:  # a controller at the decayed power, holding the same transition
            k = decaying.n_updates + 1
            fixed = _vnc(_config("dhp", "paper", kernel=kernel, precondition=precondition_power(k, p, n_p)))
            fixed.load_state_dict(before)
            fixed._held = True
            _hold_the_same_transition(fixed, decaying)
            fixed.act(R + 0.01 * n, Rd)
        decaying.act(R + 0.01 * n, Rd)
        if n == 1:
            continue
        got, want = decaying.state_dict(), fixed.state_dict()
        for key in ("action.W1", "action.W2"):
            assert np.abs(got[key] - before[key]).max() > 0.0
            np.testing.assert_allclose(got[key], want[key], rtol=1e-12, atol=1e-15, err_msg=f"step {n}: {key}")
    with pytest.raises(ValueError, match="precondition_decay"):
        VNCConfig(precondition_decay=-1)


def _check_the_limits_state(key: str, **limit) -> None:
    """Two eq. (27) cycles of DHP-plus with and without a limit that keeps a running mean square (`limit`): the limit
    bound on some steps, its mean square is in the state (`key`) only with it, and a clone restores it."""
    free, limited = _vnc(_config("dhp", "plus")), _vnc(_config("dhp", "plus", **limit))
    _train(free), _train(limited)
    a, b = free.state_dict(), limited.state_dict()
    assert key not in a and b[key] > 0.0
    assert np.abs(a["action.W2"] - b["action.W2"]).max() > 1e-6  # the limit bound on some steps
    again = _vnc(_config("dhp", "plus", **limit), seed=5)
    again.load_state_dict(b)
    assert again.state_dict()[key] == b[key]


def test_the_action_step_limit_cuts_outliers_to_k_times_the_running_rms():
    """action_step_limit k: a gradient longer than k times the running RMS keeps its direction at that norm, and the
    mean square follows the gradients as cut (window T); the first sets it; k 0 leaves everything alone. The running
    mean square is learned state: saved, restored, and carried into a clone."""
    from wmr_sim.controllers.vnc_kernel import P_STEP_LIMIT, P_STEP_MS, P_STEP_WINDOW, limit_step

    prm = np.zeros(60)
    prm[P_STEP_LIMIT], prm[P_STEP_WINDOW] = 2.0, 4.0
    assert limit_step(3.0, 4.0, prm) == (3.0, 4.0) and prm[P_STEP_MS] == 25.0  # the first: no history to cut by
    assert limit_step(0.3, 0.4, prm) == (0.3, 0.4) and prm[P_STEP_MS] == pytest.approx(25.0 + (0.25 - 25.0) / 4)
    m = prm[P_STEP_MS]
    d = limit_step(30.0, -40.0, prm)  # 50 > 2 √m: cut to 2 √m along (3, −4)
    assert np.hypot(*d) == pytest.approx(2.0 * np.sqrt(m)) and d[0] / d[1] == pytest.approx(-0.75)
    assert prm[P_STEP_MS] == pytest.approx(m + (4.0 * m - m) / 4)
    prm[P_STEP_LIMIT] = 0.0
    assert limit_step(30.0, -40.0, prm) == (30.0, -40.0)

    _check_the_limits_state("action.step_ms", action_step_limit=1.5, action_step_window=50)
    with pytest.raises(ValueError, match="action_step_limit"):
        VNCConfig(action_step_limit=-1.0)
    with pytest.raises(ValueError, match="action_step_window"):
        VNCConfig(action_step_window=0)


@pytest.mark.parametrize("kernel", ["compiled", "reference"])
@pytest.mark.parametrize("critic_input", ["measured", "predicted"])
def test_the_error_rate_limit_scales_the_steps_rates_by_e_max_over_the_largest_error(kernel, critic_input):
    """error_rate_limit e_max: a learning step whose largest tracking error, |R(n) − R_d(n)| or that of the state the
    critic sees at n+1, is beyond e_max moves the action's and the shadow critic's weights e_max / that error as far
    as without the limit (every gradient is linear in its rate), from the same weights and transition; a step within
    e_max is the step without, bit for bit."""
    e_max = 0.05
    for R1, Rd1 in (((0.1, 0.05), (0.3, 0.1)), ((0.29, 0.09), (0.3, 0.1))):  # beyond e_max, then within
        steps = {}
        for name, kw in (("free", {}), ("limited", {"error_rate_limit": e_max})):
            vnc = _vnc(_config("dhp", "plus", kernel=kernel, critic_input=critic_input, **kw))
            R0, Rd0 = (R1[0] - 0.01, R1[1]), (0.3, 0.1)
            vnc.set_preview([Rd1])
            u0 = vnc.act(R0, Rd0)  # holds the transition
            before = vnc.state_dict()
            vnc.set_preview([Rd1])
            vnc.act(R1, Rd1)  # learns it: R(n+1) = R1
            after = vnc.state_dict()
            steps[name] = {k: after[k] - before[k] for k in ("action.W1", "action.W2", "shadow_critic.W1")}
        v1, w1 = vnc.model.predict_floats(*R0, *u0)[0] if critic_input == "predicted" else R1
        rg = min(1.0, e_max / np.abs([R0[0] - Rd0[0], R0[1] - Rd0[1], v1 - Rd1[0], w1 - Rd1[1]]).max())
        for key, free in steps["free"].items():
            assert np.abs(free).max() > 1e-9, key
            if rg == 1.0:
                np.testing.assert_array_equal(steps["limited"][key], free, err_msg=key)
            else:
                np.testing.assert_allclose(steps["limited"][key], rg * free, rtol=1e-10, atol=1e-16, err_msg=key)
    assert rg == 1.0  # the second transition's errors are within e_max
    with pytest.raises(ValueError, match="error_rate_limit"):
        VNCConfig(error_rate_limit=-0.1)


def test_the_relative_error_rate_limit_cuts_outliers_against_the_running_rms():
    """error_rate_relative k: an error beyond k times the running RMS of the transitions' largest errors scales the
    rates by k √m / e, and the mean square follows the errors as cut (window T); the first sets it; an absolute
    error_rate_limit beside it, the smaller factor; both 0, factor 1 and no state. The mean square is learned
    state: saved, restored, and carried into a clone."""
    from wmr_sim.controllers.vnc_kernel import P_ERR_LIMIT, P_ERR_MS, P_ERR_REL, P_ERR_WINDOW, error_rate_factor

    prm = np.zeros(70)
    assert error_rate_factor(-0.2, 0.1, 0.05, -0.4, prm) == 1.0 and prm[P_ERR_MS] == 0.0  # off
    prm[P_ERR_LIMIT] = 0.1
    assert error_rate_factor(-0.2, 0.1, 0.05, -0.4, prm) == pytest.approx(0.25)  # e_max / the largest, 0.4
    prm[P_ERR_LIMIT], prm[P_ERR_REL], prm[P_ERR_WINDOW] = 0.0, 3.0, 4.0
    assert error_rate_factor(0.02, -0.01, 0.0, 0.0, prm) == 1.0 and prm[P_ERR_MS] == pytest.approx(4e-4)  # the first
    assert error_rate_factor(0.01, 0.0, 0.0, 0.0, prm) == 1.0
    m = 4e-4 + (1e-4 - 4e-4) / 4
    assert prm[P_ERR_MS] == pytest.approx(m)
    assert error_rate_factor(0.0, 0.0, 0.0, -0.6, prm) == pytest.approx(3.0 * np.sqrt(m) / 0.6)  # an outlier
    assert prm[P_ERR_MS] == pytest.approx(m + (9.0 * m - m) / 4)  # followed as cut, not by its 0.36
    m = prm[P_ERR_MS]
    prm[P_ERR_LIMIT] = 0.01
    assert error_rate_factor(0.0, 0.0, 0.0, -0.6, prm) == pytest.approx(min(0.01, 3.0 * np.sqrt(m)) / 0.6)

    _check_the_limits_state("error_ms", error_rate_relative=2.0, error_rate_window=50)
    with pytest.raises(ValueError, match="error_rate_relative"):
        VNCConfig(error_rate_relative=-1.0)
    with pytest.raises(ValueError, match="error_rate_window"):
        VNCConfig(error_rate_window=0)


@pytest.mark.parametrize("design", DESIGNS)
@pytest.mark.parametrize("extra", [{}, {"preview": True, "memory": True}], ids=["quadratic", "quadratic-plus"])
def test_the_critics_quadratic_features_in_both_steps(design, extra):
    """critic_features "quadratic" (the error's products as critic inputs, ADHDP's also those with u; HDP's ∂Ĵ/∂R and
    ADHDP's ∂Q̂/∂u through them): the
    compiled step is the reference over the first 150 steps of eq. (27) — learning with the features is chaotic at
    these rates, so the rounding grows past any tolerance later in the cycle — and the critics have 3 more inputs."""
    out = {}
    for kernel in ("compiled", "reference"):
        cfg = _config(design, "paper", kernel=kernel, critic_features="quadratic", beta=0.01, **extra)
        vnc = _vnc(cfg)
        assert vnc.critic.W1.shape[1] - 1 == vnc.N_IN + 2 * (design == "adhdp") + 3 + 7 * (design == "adhdp")
        plant = NominalPlant()
        out[kernel] = run_velocity_episode(plant, vnc, cmd.supervised_drive()[:150]).torque
    np.testing.assert_allclose(out["compiled"], out["reference"], rtol=1e-9, atol=1e-10)
    assert np.abs(out["compiled"]).max() > 0.01
