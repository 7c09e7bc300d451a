"""`wmr reproduce`: the paper's section 4 in one run directory.

1. supervised drive (eq. (27), 500 cycles): the VNC by DHP, the inverse velocity model by LM → Fig. 8a/8b
2. velocity test (eq. (28)), VNC still learning → Fig. 9a/9b
3. autonomous drive on eq. (29) with PNC, the fuzzy controller shadowing it on the same inputs → Fig. 10a/10b
4. the right turn without and with arc-line (γ = 1.1) → Fig. 11
5. eq. (30) with PNC and with the fuzzy controller → Fig. 12
6. a summary of `wmr compare` with the trained VNC and PNC (every classic velocity loop and posture
   controller; SAC, which needs minutes of training per seed, is left to `wmr compare`)

Each experiment starts from the trained weights (a fresh copy), the VNC learning on, the PNC frozen.
Writes metrics.json (the keys of docs/design.md §5), figures/*.png, trajectories.npz and report.md.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wmr_sim.controllers.planner import ARC_GAMMA_FIG11 as ARC_GAMMA
from wmr_sim.io import figures, runs
from wmr_sim.io.pool import fork_map
from wmr_sim.io.progress import log
from wmr_sim.io.recording import Recording, RerunSink
from wmr_sim.settings import Settings
from wmr_sim.studies import compare, compare_report
from wmr_sim.studies.experiments import (
    clone_vnc,
    load_inverse_model,
    load_trained,
    make_plant,
    record_drive,
    run_drive,
    train,
)
from wmr_sim.tasks import commands as cmd
from wmr_sim.tasks.episodes import run_velocity_episode
from wmr_sim.tasks.metrics import drive_metrics, prefixed, rms, velocity_metrics


def _plant_only_wall(settings: Settings, plant) -> float:
    """Wall time of the supervised drive's plant steps alone (constant torques), one cycle × cycles."""

    class Constant:
        def reset(self):
            pass

        def act(self, R, R_d):
            return (1.0, 1.0)

    t0 = time.perf_counter()
    run_velocity_episode(plant, Constant(), cmd.supervised_drive())
    return (time.perf_counter() - t0) * settings.train.cycles


PAPER_EPISODES: dict[str, dict] = {
    "velocity_test": {},
    "cosine.pnc": {"path_name": "cosine", "posture": "pnc", "shadow": "fuzzy"},
    "right_turn.no_arc_line": {"path_name": "right_turn", "posture": "pnc", "arc_gamma": 0.0},
    "right_turn.arc_line": {"path_name": "right_turn", "posture": "pnc", "arc_gamma": ARC_GAMMA},
    "decaying_sine.pnc": {"path_name": "decaying_sine", "posture": "pnc"},
    "decaying_sine.fuzzy": {"path_name": "decaying_sine", "posture": "fuzzy"},
    "decaying_sine.pnc_heading0": {"path_name": "decaying_sine", "posture": "pnc", "start_heading": 0.0},
}
"""The episodes of section 4 after training: eq. (28) with the VNC learning, and the drives (`run_drive`'s keywords)."""


def _paper_episode(key: str, settings: Settings, trained, inverse, plant, *, detail: bool):
    """One of `PAPER_EPISODES`: the velocity test's episode, or a drive's (episode, reference path)."""
    if key == "velocity_test":
        return run_velocity_episode(
            plant, clone_vnc(trained), cmd.velocity_test(), feedback=settings.train.feedback, detail=detail
        )
    return run_drive(settings, clone_vnc(trained), inverse, plant=plant, detail=detail, **PAPER_EPISODES[key])


def reproduce(
    settings: Settings,
    out: str | Path,
    *,
    progress: bool | str = True,
    sink: RerunSink | None = None,
    comparison: bool = True,
) -> dict:
    """Every experiment of section 4 into `out` (see the module docstring); one Rerun recording for all.

    `progress`: True for progress lines, a string to label them (one seed of several), False for none.
    `comparison`: end with the classic baselines (step 6); a multi-seed run (`wmr_sim.studies.seeds`) leaves it out.
    """
    out = runs.prepare_out_dir(out)
    rec = Recording(out, sink if sink is not None else RerunSink(), name="reproduce")
    try:
        return _reproduce(settings, out, progress, rec, comparison)
    finally:
        rec.close_after(sys.exc_info()[1])


def _reproduce(settings: Settings, out: Path, progress: bool | str, rec: Recording, comparison: bool) -> dict:
    """Steps 1-6 of the module docstring into `out`, in the paper's order (the metrics' keys in it too)."""
    out = Path(out)
    t_start = time.perf_counter()
    metrics, traj = _supervised_drive(settings, out, progress, rec)
    trained = load_trained(out, settings)
    inverse = load_inverse_model(out, settings)
    plant = make_plant(settings)
    metrics["timing.plant_only_wall_s"] = _plant_only_wall(settings, plant)
    # the section's seven episodes are independent (each resets the plant and starts from the trained VNC): they run
    # on forked workers, then are recorded and reported here in the paper's order, as one after another would be
    keys = list(PAPER_EPISODES)
    episodes = dict(
        zip(
            keys,
            fork_map(
                lambda key: _paper_episode(key, settings, trained, inverse, plant, detail=rec.enabled),
                keys,
                settings.compare.workers,
            ),
            strict=True,
        )
    )
    sec = _Section(settings, out / "figures", rec, plant, episodes, metrics, traj, progress)
    _velocity_test(sec)
    _fig10(sec)
    _figs11_12(sec)
    details = None
    if comparison:
        log("reproduce", "the baselines: wmr compare without SAC", progress)
        cm, details = compare.run_comparison(
            settings, trained, inverse, train_metrics=metrics, out=out, sac_steps=0, progress=bool(progress)
        )
        metrics.update(cm)
        compare_report.figures(details["table"], sec.figs)
    metrics["timing.reproduce_wall_s"] = time.perf_counter() - t_start
    runs.write_json(out / "metrics.json", metrics)
    runs.save_npz(out / "trajectories.npz", traj)
    runs.write_text(out / "report.md", report(metrics, settings, comparison=details))
    log("reproduce", f"done in {metrics['timing.reproduce_wall_s']:.0f} s → {out}/report.md", progress)
    return metrics


def _supervised_drive(settings: Settings, out: Path, progress: bool | str, rec: Recording) -> tuple[dict, dict]:
    """Step 1: the supervised drive of eq. (27) (DHP's VNC and the LM fit of eqs. (23)-(25)) and Fig. 8a/8b and the
    learning curve; its metrics and trajectories."""
    log(
        "reproduce",
        f"supervised drive: {settings.train.cycles} cycles of eq. (27) on the {settings.train.plant} plant",
        progress,
    )
    metrics = dict(train(settings, out, progress=progress, recording=rec))
    figs = out / "figures"
    traj = dict(np.load(out / "trajectories.npz", allow_pickle=False))
    last = settings.train.cycles
    c50 = min(50, last)
    for c, name in ((c50, "fig8a_cycle50_v.png"), (last, "fig8b_last_cycle_v.png")):
        figures.velocity_figure(
            traj[f"cycle{c}.R_d"],
            traj[f"cycle{c}.R_true"],
            figs / name,
            title=f"linear velocity tracking, cycle {c} (Fig. 8{'a' if c == c50 else 'b'})",
        )
    figures.learning_curve(
        metrics["train.rms_v_by_cycle"],
        metrics["train.rms_w_by_cycle"],
        (metrics["train.floor_rms_v"], metrics["train.floor_rms_w"]),
        figs / "learning_curve.png",
    )
    metrics["train.rms_v_cycle50"] = metrics["train.rms_v_by_cycle"][c50 - 1]
    metrics["train.rms_v_last"] = metrics["train.rms_v_by_cycle"][-1]
    return metrics, traj


@dataclass
class _Section:
    """What steps 2-5 share: the settings, the figures' folder, the recording, the plant, the `PAPER_EPISODES` run,
    and the metrics and trajectories they add to."""

    settings: Settings
    figs: Path
    rec: Recording
    plant: object
    episodes: dict
    metrics: dict
    traj: dict
    progress: bool | str


def _velocity_test(sec: _Section) -> None:
    """Step 2: the velocity test of eq. (28), the VNC learning on → Fig. 9a/9b."""
    log("reproduce", "velocity test (eq. 28), learning on", sec.progress)
    ep = sec.episodes["velocity_test"]
    sec.rec.velocity_episode(ep, "velocity_test", dt=sec.plant.dt, model=getattr(sec.plant, "model", None))
    sec.metrics.update(prefixed("velocity_test", velocity_metrics(ep)))
    sec.traj.update(ep.arrays(prefix="velocity_test."))
    figures.velocity_figure(
        ep.R_d, ep.R_true, sec.figs / "fig9a_eq28_v.png", title="linear velocity tracking, eq. (28) (Fig. 9a)"
    )
    figures.velocity_figure(
        ep.R_d,
        ep.R_true,
        sec.figs / "fig9b_eq28_w.png",
        title="angular velocity tracking, eq. (28) (Fig. 9b)",
        channel=1,
    )


def _drive(sec: _Section, key: str):
    """One drive of `PAPER_EPISODES` recorded, its metrics and trajectories kept: (episode, reference path)."""
    e, path = sec.episodes[key]
    record_drive(sec.rec, e, path, sec.settings, key, sec.plant, arc_gamma=PAPER_EPISODES[key].get("arc_gamma"))
    sec.metrics.update(prefixed(key, drive_metrics(e, path)))
    for name, arr in vars(e).items():
        if isinstance(arr, np.ndarray):
            sec.traj[f"{key}.{name}"] = arr
    sec.traj[f"{key}.reference"] = path
    status = "reached the end" if e.reached_end else f"FAILED: {e.failure}"
    rms_ct = sec.metrics[key + ".rms_cross_track_m"]
    log("reproduce", f"  {key}: RMS cross-track {rms_ct:.4f} m, {status}", sec.progress)
    return e, path


def _fig10(sec: _Section) -> None:
    """Step 3: eq. (29) with the PNC (eqs. (21), (22)), the fuzzy controller shadowing it on the same inputs →
    Fig. 10a/10b."""
    log("reproduce", "eq. (29) with PNC, the fuzzy controller shadowing (Fig. 10)", sec.progress)
    e29, _ = _drive(sec, "cosine.pnc")
    d = e29.R_d - e29.R_d_shadow
    sec.metrics["pnc_vs_fuzzy.rms_dv"] = rms(d[:, 0])
    sec.metrics["pnc_vs_fuzzy.rms_dw"] = rms(d[:, 1])
    sec.metrics["pnc_vs_fuzzy.rms_v_d"] = rms(e29.R_d[:, 0])
    sec.metrics["pnc_vs_fuzzy.rms_w_d"] = rms(e29.R_d[:, 1])
    t = np.arange(len(e29.R_d)) * sec.settings.plant.dt
    for channel, (name, what) in enumerate(
        (("fig10a_pnc_vs_fuzzy_v.png", "linear"), ("fig10b_pnc_vs_fuzzy_w.png", "angular"))
    ):
        figures.commands_figure(
            t,
            e29.R_d,
            e29.R_d_shadow,
            sec.figs / name,
            title=f"{what} PNC output vs fuzzy posture controller, eq. (29) (Fig. 10{'ab'[channel]})",
            channel=channel,
        )


def _figs11_12(sec: _Section) -> None:
    """Steps 4 and 5: the right turn without and with arc-line (Fig. 11); eq. (30) with the PNC and with the fuzzy
    controller, and the PNC from heading 0 (Fig. 12)."""
    log("reproduce", "right turn without and with arc-line (Fig. 11)", sec.progress)
    e_no, p_rt = _drive(sec, "right_turn.no_arc_line")
    e_arc, _ = _drive(sec, "right_turn.arc_line")
    figures.drive_figure(
        {"without arc-line": e_no, f"arc-line γ = {ARC_GAMMA}": e_arc},
        p_rt,
        sec.figs / "fig11_right_turn.png",
        title="right turn (Fig. 11)",
    )
    log("reproduce", "eq. (30) with PNC and with the fuzzy controller (Fig. 12)", sec.progress)
    e30, p30 = _drive(sec, "decaying_sine.pnc")
    e30f, _ = _drive(sec, "decaying_sine.fuzzy")
    _drive(sec, "decaying_sine.pnc_heading0")
    figures.drive_figure(
        {"PNC": e30, "fuzzy": e30f},
        p30,
        sec.figs / "fig12_decaying_sine.png",
        title="decaying sinusoidal path, eq. (30) (Fig. 12)",
    )


@dataclass(frozen=True)
class Measure:
    """One number that decides a claim: `value(m)` from a run's metrics, and whether it `holds(m)`."""

    key: str
    """Its name under ``seeds.`` in a multi-seed metrics.json."""
    value: Callable[[dict], float]
    holds: Callable[[dict], bool]
    rule: str
    """The test it must pass, as text (the report shows it)."""


@dataclass(frozen=True)
class Claim:
    """A claim of the paper's section 4, our measurement as text, and the measures that decide it."""

    claim: str
    ours: Callable[[dict], str]
    measures: tuple[Measure, ...]

    def holds(self, m: dict) -> bool:
        return all(x.holds(m) for x in self.measures)


def _reached(m: dict, *keys: str) -> bool:
    return all(bool(m[f"{k}.reached_end"]) for k in keys)


VT = "velocity_test"
CLAIMS = (
    Claim(
        "Fig. 8: the velocity error in the last cycle is significantly smaller than in cycle 50",
        lambda m: (
            f"RMS v {m['train.rms_v_cycle50']:.4f} → {m['train.rms_v_last']:.4f} m/s (ratio "
            f"{m['train.rms_v_last'] / m['train.rms_v_cycle50']:.2f}); floor {m['train.floor_rms_v']:.4f}"
        ),
        (
            Measure(
                "fig8.rms_v_last_over_cycle50",
                lambda m: m["train.rms_v_last"] / m["train.rms_v_cycle50"],
                lambda m: m["train.rms_v_last"] <= 0.6 * m["train.rms_v_cycle50"],
                "≤ 0.6",
            ),
        ),
    ),
    Claim(
        "Fig. 8 (text): the angular velocity result is similar",
        lambda m: (
            f"RMS ω cycle {min(50, len(m['train.rms_w_by_cycle']))} "
            f"{m['train.rms_w_by_cycle'][min(50, len(m['train.rms_w_by_cycle'])) - 1]:.4f} → "
            f"{m['train.rms_w_by_cycle'][-1]:.4f} rad/s; floor {m['train.floor_rms_w']:.4f}"
        ),
        (
            Measure(
                "fig8.rms_w_last_over_floor",
                lambda m: m["train.rms_w_by_cycle"][-1] / m["train.floor_rms_w"],
                lambda m: m["train.rms_w_by_cycle"][-1] <= 1.1 * m["train.floor_rms_w"],
                "≤ 1.1",
            ),
        ),
    ),
    Claim(
        "Fig. 9: linear and angular velocity tracking of eq. (28) are accurate",
        lambda m: (
            f"RMS v {m[VT + '.rms_v']:.4f} m/s, ω {m[VT + '.rms_w']:.4f} rad/s (floor "
            f"{m[VT + '.floor_rms_v']:.4f}); settled v {m[VT + '.rms_v_settled']:.4f}, ω {m[VT + '.rms_w_settled']:.4f}"
        ),
        (
            Measure(
                "fig9.rms_v_settled",
                lambda m: m[VT + ".rms_v_settled"],
                lambda m: m[VT + ".rms_v_settled"] <= 0.004,
                "≤ 0.004 m/s",
            ),
            Measure(
                "fig9.rms_w_settled",
                lambda m: m[VT + ".rms_w_settled"],
                lambda m: m[VT + ".rms_w_settled"] <= 0.0025,
                "≤ 0.0025 rad/s",
            ),
        ),
    ),
    Claim(
        "Fig. 10: PNC performs as well as the fuzzy posture controller (eq. 29)",
        lambda m: (
            f"PNC − fuzzy commands: RMS Δv {m['pnc_vs_fuzzy.rms_dv']:.4f} m/s (of {m['pnc_vs_fuzzy.rms_v_d']:.3f}), "
            f"Δω {m['pnc_vs_fuzzy.rms_dw']:.4f} rad/s; PNC cross-track {m['cosine.pnc.rms_cross_track_m']:.4f} m"
        ),
        (
            Measure(
                "fig10.rms_dv_over_rms_v_d",
                lambda m: m["pnc_vs_fuzzy.rms_dv"] / m["pnc_vs_fuzzy.rms_v_d"],
                lambda m: m["pnc_vs_fuzzy.rms_dv"] <= 0.1 * m["pnc_vs_fuzzy.rms_v_d"],
                "≤ 0.1",
            ),
            Measure(
                "fig10.eq29_rms_cross_track_m",
                lambda m: m["cosine.pnc.rms_cross_track_m"],
                lambda m: _reached(m, "cosine.pnc") and m["cosine.pnc.rms_cross_track_m"] <= 0.005,
                "≤ 0.005 m, reaches the end",
            ),
        ),
    ),
    Claim(
        "Fig. 11: without arc-line, a large overshoot around the right turn",
        lambda m: f"overshoot {m['right_turn.no_arc_line.overshoot_m']:.3f} m",
        (
            Measure(
                "fig11.no_arc_line_overshoot_m",
                lambda m: m["right_turn.no_arc_line.overshoot_m"],
                lambda m: _reached(m, "right_turn.no_arc_line") and m["right_turn.no_arc_line.overshoot_m"] >= 0.05,
                "≥ 0.05 m, reaches the end",
            ),
        ),
    ),
    Claim(
        f"Fig. 11: with arc-line (γ = {ARC_GAMMA}) the overshoot disappears",
        lambda m: f"overshoot {m['right_turn.arc_line.overshoot_m']:.3f} m",
        (
            Measure(
                "fig11.arc_line_overshoot_m",
                lambda m: m["right_turn.arc_line.overshoot_m"],
                lambda m: (
                    _reached(m, "right_turn.arc_line")
                    and m["right_turn.arc_line.overshoot_m"] <= 0.03
                    and m["right_turn.arc_line.overshoot_m"] < m["right_turn.no_arc_line.overshoot_m"]
                ),
                "≤ 0.03 m and below the overshoot without arc-line, reaches the end",
            ),
        ),
    ),
    Claim(
        "Fig. 12: tracking the decaying sinusoidal path (eq. 30) is accurate",
        lambda m: (
            f"PNC RMS cross-track {m['decaying_sine.pnc.rms_cross_track_m']:.4f} m "
            f"(from heading 0: {m['decaying_sine.pnc_heading0.rms_cross_track_m']:.4f} m)"
        ),
        (
            Measure(
                "fig12.eq30_rms_cross_track_m",
                lambda m: m["decaying_sine.pnc.rms_cross_track_m"],
                lambda m: _reached(m, "decaying_sine.pnc") and m["decaying_sine.pnc.rms_cross_track_m"] <= 0.01,
                "≤ 0.01 m, reaches the end",
            ),
            Measure(
                "fig12.eq30_heading0_rms_cross_track_m",
                lambda m: m["decaying_sine.pnc_heading0.rms_cross_track_m"],
                lambda m: _reached(m, "decaying_sine.pnc_heading0"),
                "reaches the end",
            ),
        ),
    ),
    Claim(
        "Fig. 12: the DHP design performs better than the fuzzy controller",
        lambda m: (
            f"RMS cross-track PNC {m['decaying_sine.pnc.rms_cross_track_m']:.4f} m, fuzzy "
            f"{m['decaying_sine.fuzzy.rms_cross_track_m']:.4f} m"
        ),
        (
            Measure(
                "fig12.pnc_minus_fuzzy_rms_cross_track_m",
                lambda m: m["decaying_sine.pnc.rms_cross_track_m"] - m["decaying_sine.fuzzy.rms_cross_track_m"],
                lambda m: m["decaying_sine.pnc.rms_cross_track_m"] < m["decaying_sine.fuzzy.rms_cross_track_m"],
                "< 0",
            ),
        ),
    ),
)
"""The claims of section 4 that `report` sets against our numbers, one row each (the multi-seed report,
`wmr_sim.studies.seeds`, aggregates each measure over seeds)."""

PNC_DRIVES = (
    "cosine.pnc",
    "right_turn.no_arc_line",
    "right_turn.arc_line",
    "decaying_sine.pnc",
    "decaying_sine.pnc_heading0",
)
"""The PNC drives of a reproduction: each built-in path (eq. (30) also from heading 0)."""


def _row(claim: str, ours: str, holds: bool | None) -> str:
    verdict = {True: "yes", False: "**no**", None: "—"}[holds]
    return f"| {claim} | {ours} | {verdict} |"


def claims_table(m: dict) -> str:
    """The Markdown table of each claim of the paper's section 4, our measurement of it in `m` (a reproduction's
    metrics.json) and whether it holds: report.md's, and the README's (`wmr report --readme`)."""
    rows = [_row(c.claim, c.ours(m), c.holds(m)) for c in CLAIMS]
    return "\n".join(["| the paper's claim | our measurement | holds |", "| --- | --- | --- |", *rows])


def report(m: dict, settings: Settings, comparison: dict | None = None) -> str:
    """report.md: each claim of the paper's section 4 beside our number, and whether it holds; then the
    comparison with the baselines (`wmr_sim.studies.compare_report.report`) when given."""
    failures = [k for k in m if k.endswith(".failure") and not k.startswith("comparison.")]
    lines = [
        "# Reproduction of Lin & Yang (Automatica 2008), section 4",
        "",
        f"Plant: {settings.train.plant} (Δ = {settings.plant.dt} s), {settings.train.cycles} supervised-drive "
        f"cycles, seed {settings.train.seed}, feedback: {settings.train.feedback}. "
        f"Wall time {m['timing.reproduce_wall_s']:.0f} s (training {m['timing.train_wall_s']:.0f} s; the plant alone "
        f"would take {m['timing.plant_only_wall_s']:.0f} s).",
        "",
        claims_table(m),
        "",
        f"Inverse velocity model ({m['pnc.frame']} frame), LM fit in {m['timing.lm_fit_s']:.1f} s; held-out supervised "
        f"cycle: RMS v {m['pnc.heldout_rms_v']:.4f} m/s, ω {m['pnc.heldout_rms_w']:.4f} rad/s.",
        "",
        "The fuzzy controller is our reconstruction (the paper does not publish its rules; docs/design.md §2).",
        "The fuzzy and PNC commands in Fig. 10 are compared on the same inputs at each step of the PNC drive.",
        "",
        "Figures: "
        + ", ".join(
            f"`figures/{p}`"
            for p in (
                "fig8a_cycle50_v.png",
                "fig8b_last_cycle_v.png",
                "fig9a_eq28_v.png",
                "fig9b_eq28_w.png",
                "fig10a_pnc_vs_fuzzy_v.png",
                "fig10b_pnc_vs_fuzzy_w.png",
                "fig11_right_turn.png",
                "fig12_decaying_sine.png",
                "learning_curve.png",
            )
        ),
    ]
    if failures:
        lines += ["", "Failed episodes:", *[f"- `{k}`: {m[k]}" for k in failures]]
    if comparison is not None:
        lines += [
            "",
            "## The baselines (`wmr compare`, SAC left out; figures `figures/compare_*.png`)",
            "",
            compare_report.report(comparison, settings),
        ]
    return "\n".join(lines) + "\n"
