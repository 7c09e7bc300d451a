"""The adaptive-critic family (`controllers.vnc.DESIGN_TABLE`): each design's learning step against finite
differences of the objective it descends, the IDHP's least squares against a known incremental system, and the
designs' plumbing (checkpoints, DHP unchanged, refusals)."""

import copy

import numpy as np
import pytest
from conftest import quick_only
from vnc_helpers import fd, primed
from wmr_sim.controllers.nominal import NominalModel
from wmr_sim.controllers.vnc import DESIGN_TABLE, VNCConfig, make_vnc

R, RD, R1 = (0.31, -0.12), (0.36, -0.05), (0.33, -0.10)


def _primed(design: str, **kw):
    """A controller of `design` with a stored transition (R(n), u(n)) at R, R_d, not saturated
    (`vnc_helpers.primed`)."""
    return primed([R], [RD], seed=3, design=design, **kw)


def _step(vnc):
    """The weight changes of one learning step for the transition to R1 (on a copy)."""
    after = copy.deepcopy(vnc)
    after._learn(*R1, *RD, RD)
    return after


def _u(vnc, W1, W2):
    """The action network's torques at R, R_d for weights (W1, W2) (unclipped: the test keeps them inside)."""
    net = copy.copy(vnc.action)
    net.W1, net.W2 = W1, W2
    z, _, _ = net.forward(np.array((*R, *RD)))
    return vnc.config.torque_scale * z


def test_hdp_descends_eta_J_of_the_next_state_through_the_model():
    vnc = _primed("hdp")
    after = _step(vnc)
    (b11, b12, b21, b22) = vnc.model.jacobians_floats(*R)[1]
    B = np.array([[b11, b12], [b21, b22]])
    u0 = np.array(vnc._prev.u)
    W1, W2 = vnc.action.W1.copy(), vnc.action.W2.copy()

    def objective():  # U(n) does not depend on u; η Ĵ(R(n+1) + B̄ (u − u(n)), R_d(n)) with the critic held
        r1 = np.array(R1) + B @ (_u(vnc, W1, W2) - u0)
        return vnc.config.eta * float(vnc.critic.forward(np.array((*r1, *RD)))[0][0])

    for W, new in ((W1, after.action.W1), (W2, after.action.W2)):
        np.testing.assert_allclose((W - new) / vnc.config.alpha, fd(objective, W), rtol=1e-5, atol=1e-10)
    # the critic: −β ∂/∂w ½ (Ĵ(x) − J°)², J° = U(n) + η Ĵ(x⁺) held
    U = 0.25 * ((R[0] - RD[0]) ** 2 + (R[1] - RD[1]) ** 2)
    target = U + vnc.config.eta * float(vnc.critic.forward(np.array((*R1, *RD)))[0][0])
    sc = vnc.shadow_critic
    for W, new in ((sc.W1, after.shadow_critic.W1), (sc.W2, after.shadow_critic.W2)):
        g = fd(lambda: 0.5 * (float(sc.forward(np.array((*R, *RD)))[0][0]) - target) ** 2, W)
        np.testing.assert_allclose((W - new) / vnc.config.beta, g, rtol=1e-5, atol=1e-10)


def test_adhdp_descends_its_critics_q_in_u_with_no_model():
    vnc = _primed("adhdp")
    after = _step(vnc)
    W1, W2 = vnc.action.W1.copy(), vnc.action.W2.copy()
    ts = vnc.config.torque_scale

    def objective():  # Q̂(x, u/τ_s) of the shadow critic (before its update)
        u = _u(vnc, W1, W2)
        return float(vnc.shadow_critic.forward(np.array((*R, *RD, *(u / ts))))[0][0])

    for W, new in ((W1, after.action.W1), (W2, after.action.W2)):
        np.testing.assert_allclose((W - new) / vnc.config.alpha, fd(objective, W), rtol=1e-5, atol=1e-10)
    # the λ it reports (Rerun's λ panel) is ∂Q̂/∂u in physical units, as ADHDP with the options reports it
    u = np.array(vnc._prev.u)  # u(n) of the transition

    def q_of(uu):
        return float(vnc.shadow_critic.forward(np.array((*R, *RD, *(uu / ts))))[0][0])

    h = 1e-6
    dq = [(q_of(u + h * e) - q_of(u - h * e)) / (2 * h) for e in np.eye(2)]
    np.testing.assert_allclose(after.last_lam, dq, rtol=1e-5, atol=1e-12)
    # nothing of the model is used: the same step with a model twice as heavy moves the weights identically
    heavy = copy.deepcopy(vnc)
    heavy.model = NominalModel(params=__import__("dataclasses").replace(vnc.model.params, mc=2 * vnc.model.params.mc))
    np.testing.assert_array_equal(_step(heavy).action.W1, after.action.W1)


def test_gdhp_trains_both_outputs_on_their_targets_and_acts_through_lambda():
    vnc = _primed("gdhp", gdhp_weight=0.3)
    after = _step(vnc)
    sc = vnc.shadow_critic
    t_lam = after.last_lam_target  # eq. (18) from the critic's λ outputs
    out1 = vnc.critic.forward(np.array((*R1, *RD)))[0]
    U = 0.25 * ((R[0] - RD[0]) ** 2 + (R[1] - RD[1]) ** 2)
    tJ = U + vnc.config.eta * float(out1[0])

    def err():
        o = sc.forward(np.array((*R, *RD)))[0]
        return 0.5 * 0.3 * (o[0] - tJ) ** 2 + 0.5 * 0.7 * ((o[1] - t_lam[0]) ** 2 + (o[2] - t_lam[1]) ** 2)

    for W, new in ((sc.W1, after.shadow_critic.W1), (sc.W2, after.shadow_critic.W2)):
        np.testing.assert_allclose((W - new) / vnc.config.beta, fd(err, W), rtol=1e-5, atol=1e-10)
    # the action update is DHP's eq. (14) with λ°(n+1) = the critic's λ outputs: η λᵀ B̄ u, λ held
    (b11, b12, b21, b22) = vnc.model.jacobians_floats(*R)[1]
    B = np.array([[b11, b12], [b21, b22]])
    W1, W2 = vnc.action.W1.copy(), vnc.action.W2.copy()
    lam = np.array(out1[1:3])
    for W, new in ((W1, after.action.W1), (W2, after.action.W2)):
        g = fd(lambda: vnc.config.eta * float(lam @ B @ _u(vnc, W1, W2)), W)
        np.testing.assert_allclose((W - new) / vnc.config.alpha, g, rtol=1e-5, atol=1e-10)


def test_idhp_least_squares_recovers_a_known_incremental_model():
    # a nearly flat prior (P(0) = 1e8 I): least squares of the data alone
    cfg = VNCConfig(design="idhp", rls_forgetting=1.0, rls_covariance=1e8)
    vnc = make_vnc(cfg, model=NominalModel(), rng=np.random.default_rng(0))
    F = np.array([[0.9, 0.05], [-0.02, 0.8]])
    G = np.array([[0.002, 0.002], [-0.01, 0.01]])
    rng = np.random.default_rng(1)
    for _ in range(40):
        dR, du = rng.normal(0, 0.05, 2), rng.normal(0, 5.0, 2)
        vnc.identified.update(dR, du, F @ dR + G @ du)
    np.testing.assert_allclose(vnc.identified.F, F, atol=1e-6)
    np.testing.assert_allclose(vnc.identified.G, G, atol=1e-8)


def test_idhp_identifies_the_nominal_models_input_matrix_on_the_nominal_plant():
    """On the eq. (7) plant the identified G approaches the model's B̄ (what DHP is given), without Table 1, in the
    directions eq. (27) excites: both torques together (v) and against each other (ω). The wheels' torques move
    together through most of eq. (27), so G's columns one by one are poorly excited; their sum and difference
    are what the data show (within 30 %)."""
    from wmr_sim.tasks import commands as cmd
    from wmr_sim.tasks.episodes import run_velocity_episode
    from wmr_sim.tasks.nominal_plant import NominalPlant

    vnc = make_vnc(VNCConfig(design="idhp"), model=NominalModel(), rng=np.random.default_rng(0))
    run_velocity_episode(NominalPlant(), vnc, cmd.supervised_drive())
    B = np.array(vnc.model.jacobians_floats(0.5, 0.0)[1]).reshape(2, 2)
    common, differential = np.array([1.0, 1.0]), np.array([-1.0, 1.0])
    G = vnc.identified.G
    assert (G @ common)[0] == pytest.approx((B @ common)[0], rel=0.3)  # v per common torque
    assert (G @ differential)[1] == pytest.approx((B @ differential)[1], rel=0.3)  # ω per differential torque


@pytest.mark.parametrize("design", ["dhp", "hdp", "gdhp", "adhdp", "idhp"])
def test_every_design_round_trips_its_state(design):
    from wmr_sim.tasks import commands as cmd
    from wmr_sim.tasks.episodes import run_velocity_episode
    from wmr_sim.tasks.nominal_plant import NominalPlant

    cfg = VNCConfig(design=design, alpha=0.01)
    vnc = make_vnc(cfg, model=NominalModel(), rng=np.random.default_rng(0))
    assert vnc.design is DESIGN_TABLE[design]
    run_velocity_episode(NominalPlant(), vnc, cmd.supervised_drive()[:200])
    fresh = make_vnc(cfg, model=NominalModel(), rng=np.random.default_rng(5))
    fresh.load_state_dict(vnc.state_dict())
    for k, v in vnc.state_dict().items():
        np.testing.assert_array_equal(fresh.state_dict()[k], v, err_msg=k)
    probe = [((0.2, 0.1), (0.3, 0.0)), ((0.6, -0.3), (0.5, -0.2))]
    vnc.learning = fresh.learning = False
    for r, rd in probe:
        np.testing.assert_array_equal(vnc.act(r, rd), fresh.act(r, rd))


def test_bad_design_settings_name_the_field():
    with pytest.raises(ValueError, match="VNCConfig.design"):
        VNCConfig(design="qdhp")
    with pytest.raises(ValueError, match="gdhp_weight"):
        VNCConfig(gdhp_weight=1.5)
    with pytest.raises(ValueError, match="rls_forgetting"):
        VNCConfig(rls_forgetting=0.0)
    with pytest.raises(ValueError, match="critic_input"):
        VNCConfig(design="idhp", critic_input="predicted")


@pytest.mark.slow  # trains and resumes whole runs (seconds each)
def test_compare_designs_writes_the_table_with_cis_and_resumes(tmp_path, capsys):
    """`wmr compare --designs` (2 cycles, 2 seeds): every design's row and keys; --resume recomputes nothing."""
    import json

    from wmr_sim.cli.main import main

    out = tmp_path / "d"
    args = ["compare", "--designs", "dhp,idhp,gdhp_plus", "--seeds", "0,1", "--cycles", "2", "--out", str(out)]
    assert main([*args, "--quiet", "--no-rerun", "--workers", "1"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    from wmr_sim.settings import load_toml

    plus = load_toml(out / "designs" / "gdhp_plus" / "seed1" / "config.toml")["vnc"]  # GDHP with the options
    assert (plus["design"], plus["preview"], plus["memory"], plus["beta"]) == ("gdhp", True, True, 0.01)
    assert m["designs.gdhp_plus.seeds"] == [0, 1] and "| gdhp_plus |" in (out / "report.md").read_text()
    a = m["designs.dhp.eq28_rms_v"]
    assert len(a["values"]) == 2 and a["ci95_low"] <= a["mean"] <= a["ci95_high"]
    assert m["designs.dhp.diverged"] == 0 and m["designs.idhp.seeds"] == [0, 1]
    assert 0 <= m["designs.dhp.drives_failed"] <= 2  # the eq. (30) drive ran for every trained seed
    assert all(
        "reached_end"
        in json.loads((out / "designs" / "dhp" / f"seed{s}" / "design_job.json").read_text())["eq30_kanayama"]
        for s in (0, 1)
    )
    # a design's divergences are a result, counted from its jobs, its other measures over the rest
    jobs = [json.loads((out / "designs" / "idhp" / f"seed{s}" / "design_job.json").read_text()) for s in (0, 1)]
    k = sum(j["diverged"] for j in jobs)
    assert m["designs.idhp.diverged"] == k and m["designs.idhp.eq28_rms_v"]["n"] == 2 - k
    assert f"| idhp | {k}/2 |" in (out / "report.md").read_text()
    assert (out / "figures" / "designs_learning.png").is_file()
    assert (out / "designs" / "dhp" / "seed1" / "checkpoint" / "vnc.npz").is_file()
    # a job tests the velocity loop only: it fits no PNC, and a drive with the PNC from it says so
    assert not (out / "designs" / "dhp" / "seed1" / "checkpoint" / "pnc.npz").exists()
    job = out / "designs" / "dhp" / "seed1"
    args = ["drive", "--checkpoint", str(job), "--path", "cosine", "--out", str(tmp_path / "dr"), "--quiet"]
    assert main([*args, "--no-rerun"]) == 2
    assert "velocity loop only" in capsys.readouterr().err
    before = (out / "designs" / "dhp" / "seed0" / "design_job.json").stat().st_mtime_ns
    (out / "designs" / "dhp" / "seed1" / "design_job.json").unlink()  # as if interrupted in its tests
    assert main(["compare", "--resume", str(out), "--quiet", "--workers", "1"]) == 0
    assert (out / "designs" / "dhp" / "seed0" / "design_job.json").stat().st_mtime_ns == before
    assert (out / "designs" / "dhp" / "seed1" / "design_job.json").is_file()  # retrained


def test_compare_designs_refuses_an_unknown_design(tmp_path, capsys):
    from wmr_sim.cli.main import main

    assert main(["compare", "--designs", "dhp,qdhp", "--out", str(tmp_path / "x"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "qdhp" in err and "gdhp_plus" in err  # the designs with the options are named too


def test_each_design_with_the_options_learns_at_its_plus_rates():
    """`design_config`: a design's tuned rates; ``<design>_plus`` that design with preview + memory at its
    `PLUS_TUNED` rates — ``dhp_plus`` is configs/dhp-plus.toml's VNC exactly."""
    import dataclasses
    import tomllib
    from pathlib import Path

    from wmr_sim.controllers.adp import PLUS_DESIGNS, PLUS_TUNED, TUNED, design_config
    from wmr_sim.controllers.nominal import NominalModel

    from wmr_sim.settings import Settings, build

    base = Settings().vnc
    text = (Path(__file__).resolve().parent.parent / "configs" / "dhp-plus.toml").read_text()
    assert design_config(base, "dhp_plus") == build(tomllib.loads(text)).vnc
    for name in PLUS_DESIGNS:
        d = name.removesuffix("_plus")
        cfg = design_config(base, name)
        assert cfg.design == d and cfg.preview and cfg.memory
        assert cfg == dataclasses.replace(base, design=d, preview=True, memory=True, **{**TUNED[d], **PLUS_TUNED[d]})
        vnc = make_vnc(cfg, model=NominalModel(), rng=np.random.default_rng(0))
        assert vnc.design is DESIGN_TABLE[d] and vnc.N_IN == 8  # [R, R_d, R_d(n+1), z]
    assert design_config(base, "gdhp") == dataclasses.replace(base, design="gdhp", **TUNED["gdhp"])
    with pytest.raises(ValueError, match="gdhp_plus"):
        design_config(base, "qdhp")


def test_dhp_with_each_option_set_is_a_design_as_it_is_a_compare_row():
    """``dhp_<variant>`` in `wmr compare --designs` is the `[vnc]` settings with the variant's options — the VNC the
    compare row and the sweep controller of that name train (`wmr_sim.catalogue.learners.learner_vnc`) — and
    configs/dhp-quick.toml's VNC for "quick"."""
    import dataclasses
    import tomllib
    from pathlib import Path

    from wmr_sim.controllers.adp import VARIANT_DESIGNS, VARIANTS, design_config

    from wmr_sim.catalogue.learners import learner_vnc
    from wmr_sim.settings import Settings, build
    from wmr_sim.studies.sweep_plan import sweepable

    base = Settings().vnc
    assert set(VARIANT_DESIGNS) == {f"dhp_{v}" for v in VARIANTS} - {"dhp_plus"}
    assert {c for c in sweepable() if c.startswith("dhp_") and c != "dhp_frozen"} == {f"dhp_{v}" for v in VARIANTS}
    for name in VARIANT_DESIGNS:
        cfg = design_config(base, name)
        assert cfg == dataclasses.replace(base, **VARIANTS[name.removeprefix("dhp_")]) == learner_vnc(base, name)
    hdp_base = dataclasses.replace(base, design="hdp")
    assert design_config(hdp_base, "dhp_quick").design == "dhp"  # the name says DHP
    text = (Path(__file__).resolve().parent.parent / "configs" / "dhp-quick.toml").read_text()
    assert design_config(base, "dhp_quick") == build(tomllib.loads(text)).vnc


@pytest.mark.parametrize("design", quick_only(["hdp", "adhdp", "idhp"], ("idhp",)))
def test_a_design_named_in_a_settings_file_trains_at_its_tuned_rates(tmp_path, design):
    """`[vnc] design = "hdp"` alone: that design's tuned α, β (and excitation), not DHP's (at which it diverged in
    cycle 1); explicit rates still win; DHP keeps the paper-tested defaults; and `wmr train --config` with only that
    line trains."""
    from wmr_sim.controllers.adp import TUNED

    from wmr_sim.cli.main import main
    from wmr_sim.settings import Settings, build

    got = build({"vnc": {"design": design}}).vnc
    for k, v in TUNED[design].items():
        assert getattr(got, k) == v, k
    assert build({"vnc": {"design": design, "alpha": 0.05}}).vnc.alpha == 0.05
    assert build({"vnc": {"design": "dhp"}}).vnc == Settings().vnc
    cfg = tmp_path / "d.toml"
    cfg.write_text(f'[vnc]\ndesign = "{design}"\n')
    out = tmp_path / "t"
    assert (
        main(["train", "--config", str(cfg), "--plant", "nominal", "--cycles", "2", "--out", str(out), "--quiet"]) == 0
    )
