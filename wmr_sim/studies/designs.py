"""`wmr compare --designs`: the adaptive-critic family (`controllers.adp`) side by side, over seeds.

Every design × seed trains on the supervised drive (eq. (27), `train.cycles` cycles, the design's tuned rates
`controllers.adp.TUNED`) as `wmr train` does — its own run directory ``designs/<design>/seed<k>/`` with
checkpoints — then runs eq. (27), eq. (28) and the eq. (30) path (Kanayama in front) with learning on (and
without the training's excitation). Per design and seed: the steps until the training cycle's RMS v first
reaches each `compare.levels` level, the last training cycle's RMS (with the excitation), the eq. (27) test's
(without), the eq. (28) total and settled RMS, the torque
rate, the eq. (30) RMS cross-track, and whether training diverged. Per design: the mean over seeds with a
Student t 95 % confidence interval (NaN-free seeds only; a diverged seed counts in ``diverged``, a drive that
never reached the end in ``drives_failed``).

Outputs: metrics.json ``designs.<design>.<measure>.{values, mean, ci95_low, ci95_high}`` and
``designs.<design>.diverged``; report.md (the designs × measures table); figures/designs_learning.png (the
median learning curve of each design over seeds, band min–max). ``--resume DIR`` reruns only unfinished jobs.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np

from wmr_sim.controllers.adp import design_config
from wmr_sim.controllers.vnc import DivergenceError
from wmr_sim.io import runs
from wmr_sim.io.pool import run_tasks
from wmr_sim.io.recording import RerunSink
from wmr_sim.settings import Settings, build, dump_toml, trained_with
from wmr_sim.studies import model_record
from wmr_sim.studies.experiments import clone_vnc, load_trained, make_plant, run_drive, train
from wmr_sim.tasks import commands as cmd
from wmr_sim.tasks.episodes import PlantFault, TrainingDiverged
from wmr_sim.tasks.metrics import t_ci95
from wmr_sim.tasks.rows import drive_row, velocity_row

MEASURES = (
    "final_rms_v",
    "final_rms_w",
    "eq27_rms_v",
    "eq27_rms_w",
    "eq28_rms_v",
    "eq28_rms_w",
    "eq28_rms_v_settled",
    "eq28_rms_w_settled",
    "eq28_torque_rate",
    "eq30_rms_cross_track_m",
)
JOB_FILE = "design_job.json"
DRIVE = "eq30_kanayama"
"""The job's drive: eq. (30) with Kanayama in front (one posture controller for every design)."""


def job_dir(out: Path, design: str, seed: int) -> Path:
    return Path(out) / "designs" / design / f"seed{seed}"


def _quiet(settings: Settings) -> Settings:
    """The settings for a job's tests: the training's excitation off (learning stays on, as in the paper's tests)."""
    return dataclasses.replace(settings, vnc=dataclasses.replace(settings.vnc, excitation=0.0))


def _run_job(task: dict) -> dict:
    """Train one design for one seed and test it (a process-pool task); a finished job is read back."""
    d = Path(task["dir"])
    settings = build(task["settings"])
    if (d / JOB_FILE).is_file() and trained_with(d, task["settings"]):  # settings changed: train again
        done = json.loads((d / JOB_FILE).read_text())
        if not done.get("diverged") and DRIVE not in done:  # a job from before the drive was measured: add it
            done[DRIVE] = _drive(load_trained(d, _quiet(settings)), _quiet(settings), make_plant(settings))
            runs.write_json(d / JOB_FILE, done)
        return {**done, "reused": True}
    if d.exists():  # an interrupted job, or one made with other settings: train it again (a directory of ours)
        runs.clear_own_dir(d)
    result = {"design": task["design"], "seed": task["seed"]}
    try:
        m = train(settings, d, progress=False, sink=RerunSink("off"), fit_pnc=False)  # its tests drive no PNC
        result["rms_v_by_cycle"] = m["train.rms_v_by_cycle"]
        result["rms_w_by_cycle"] = m["train.rms_w_by_cycle"]
        result["train_wall_s"] = m.get("timing.train_wall_s", float("nan"))
        quiet = _quiet(settings)
        vnc = load_trained(d, quiet)
        plant = make_plant(settings)
        for exp in ("eq27", "eq28"):
            row = velocity_row(
                plant,
                clone_vnc(vnc, learning=True),
                cmd.PATTERNS[exp](),
                settings.train.feedback,
                wall_limit_s=settings.limits.episode_s,
            )
            result[exp] = row
        result[DRIVE] = _drive(vnc, quiet, plant)
        result["diverged"] = False
    except (TrainingDiverged, DivergenceError) as exc:
        result.update(diverged=True, error=str(exc))
        mfile = d / "metrics.json"
        if mfile.is_file():
            m = json.loads(mfile.read_text())
            result["rms_v_by_cycle"] = m.get("train.rms_v_by_cycle", [])
            result["rms_w_by_cycle"] = m.get("train.rms_w_by_cycle", [])
    runs.write_json(d / JOB_FILE, result)
    return {**result, "reused": False}


def _drive(trained, quiet: Settings, plant) -> dict:
    """The eq. (30) drive with Kanayama in front of (a copy of) the trained loop, learning on, no excitation."""
    try:
        ep, ref = run_drive(
            quiet,
            clone_vnc(trained, learning=True),
            None,
            path_name="decaying_sine",
            posture="kanayama",
            arc_gamma=None,
            start_heading=None,
            plant=plant,
        )
    except (DivergenceError, PlantFault) as exc:
        return {"reached_end": False, "failure": str(exc)}
    row = drive_row(ep, ref)
    return {"reached_end": not ep.failure, "rms_cross_track_m": row["rms_cross_track_m"], "failure": ep.failure}


def _measures(r: dict, levels, steps_per_cycle: int) -> dict:
    nan = float("nan")
    by = r.get("rms_v_by_cycle", [])
    out = {}
    for lv in levels:
        hit = next((i for i, v in enumerate(by) if v <= lv), None)
        out[f"steps_to_{lv:g}"] = (hit + 1) * steps_per_cycle if hit is not None else nan
    if r.get("diverged"):
        return {**out, **{k: nan for k in MEASURES}}
    e28 = r["eq28"]
    out.update(
        final_rms_v=by[-1] if by else nan,
        final_rms_w=r["rms_w_by_cycle"][-1] if by else nan,
        eq27_rms_v=r["eq27"]["rms_v"],
        eq27_rms_w=r["eq27"]["rms_w"],
        eq28_rms_v=e28["rms_v"],
        eq28_rms_w=e28["rms_w"],
        eq28_rms_v_settled=e28["rms_v_settled"],
        eq28_rms_w_settled=e28["rms_w_settled"],
        eq28_torque_rate=e28["torque_rate_rms"],
    )
    drive = r.get(DRIVE, {})
    out["eq30_rms_cross_track_m"] = drive.get("rms_cross_track_m", nan) if drive.get("reached_end") else nan
    return out


def aggregate(results: list[dict], designs: list[str], levels, steps_per_cycle: int) -> dict:
    """metrics.json's ``designs.*`` keys: each measure's values over seeds, mean and t 95 % CI."""

    agg: dict = {}
    for design in designs:
        mine = sorted((r for r in results if r["design"] == design), key=lambda r: r["seed"])
        per = [_measures(r, levels, steps_per_cycle) for r in mine]
        for key in per[0] if per else ():
            values = [p[key] for p in per]
            mean, lo, hi = t_ci95(values)
            agg[f"designs.{design}.{key}"] = {
                "values": [None if not math.isfinite(v) else v for v in values],
                "mean": mean,
                "ci95_low": lo,
                "ci95_high": hi,
                "n": int(np.isfinite(values).sum()),
            }
        agg[f"designs.{design}.diverged"] = sum(1 for r in mine if r.get("diverged"))
        agg[f"designs.{design}.drives_failed"] = sum(
            1 for r in mine if not r.get("diverged") and not r.get(DRIVE, {}).get("reached_end", False)
        )
        agg[f"designs.{design}.seeds"] = [r["seed"] for r in mine]
    return agg


def _cell(a: dict) -> str:
    if a["n"] == 0:
        return "—"
    m, lo, hi = a["mean"], a["ci95_low"], a["ci95_high"]
    f = (lambda v: f"{v:.0f}") if abs(m) >= 100 else (lambda v: f"{v:.4f}")
    ci = f" [{f(lo)}, {f(hi)}]" if math.isfinite(lo) else ""
    miss = f" ({a['n']} seeds)" if a["n"] < len(a["values"]) else ""
    return f"{f(m)}{ci}{miss}"


def report(agg: dict, designs: list[str], settings: Settings, *, wall_s: float, rates: str = "tuned") -> str:
    keys = [k for k in next((list(_keys(agg, d)) for d in designs), [])]
    lines = [
        "# The adaptive-critic designs (`wmr compare --designs`)",
        "",
        f"{settings.train.cycles} eq. (27) cycles per design and seed on the {settings.train.plant} plant, "
        + (
            "each design with its tuned rates (`controllers.adp.TUNED`)"
            if rates == "tuned"
            else f"every design at the settings' rates α {settings.vnc.alpha:g}, β {settings.vnc.beta:g}"
        )
        + "; then eq. (27), eq. (28) and the eq. (30) path (Kanayama in front) with learning on. Mean over the "
        f"seeds that did not diverge [Student t 95 % CI]. Wall {wall_s:.0f} s.",
        "",
        "| design | diverged | drives failed | " + " | ".join(keys) + " |",
        "|" + " --- |" * (3 + len(keys)),
    ]
    for d in designs:
        n = len(agg.get(f"designs.{d}.seeds", []))
        cells = [_cell(agg[f"designs.{d}.{k}"]) if f"designs.{d}.{k}" in agg else "—" for k in keys]
        failed = agg.get(f"designs.{d}.drives_failed", 0)
        lines.append(f"| {d} | {agg.get(f'designs.{d}.diverged', 0)}/{n} | {failed} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _keys(agg: dict, design: str):
    pre = f"designs.{design}."
    for k, v in agg.items():
        if k.startswith(pre) and isinstance(v, dict):
            yield k[len(pre) :]


def figure(results: list[dict], designs: list[str], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from wmr_sim.io.figures import save  # matplotlib

    fig, ax = plt.subplots(figsize=(7, 3.4))
    for k, d in enumerate(designs):
        curves = [r["rms_v_by_cycle"] for r in results if r["design"] == d and r.get("rms_v_by_cycle")]
        if not curves:
            continue
        n = max(len(c) for c in curves)  # a diverged seed's curve ends where it diverged
        a = np.full((len(curves), n), np.nan)
        for i, c in enumerate(curves):
            a[i, : len(c)] = c
        x = np.arange(1, n + 1)
        color = f"C{k}"
        ax.fill_between(x, np.nanmin(a, axis=0), np.nanmax(a, axis=0), color=color, alpha=0.2, lw=0)
        alive = np.isfinite(a).sum(axis=0)
        label = f"{d} (median of the seeds still learning; {int(alive[-1])} of {len(a)} at the end)"
        ax.plot(x, np.nanmedian(a, axis=0), color=color, lw=1.2, label=label)
    ax.set_yscale("log")
    ax.set_xlabel("eq. (27) cycle")
    ax.set_ylabel("RMS v [m/s]")
    ax.set_title("the adaptive-critic designs learning eq. (27) (band: min–max over seeds)", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, which="both")
    return save(fig, path)


def compare_designs(
    settings: Settings,
    out: str | Path,
    designs: list[str],
    seeds: list[int],
    *,
    workers: int = 2,
    progress: bool = True,
    resume: bool = False,
    rates: str = "tuned",
) -> dict:
    """Train and test every design × seed (module docstring); writes the run directory, returns the metrics.
    `designs`: names of `controllers.adp.TUNED` or ``<design>_plus`` (that design with preview and memory,
    `controllers.adp.design_config`). `rates`: "tuned" (each design's `controllers.adp.TUNED`, `PLUS_TUNED` with the
    options) or "settings" (the `[vnc]` settings' α and β for every design; each design's tuned excitation kept) —
    how much a result owes to its tuning."""
    out = Path(out) if resume else runs.prepare_out_dir(out)
    t0 = time.perf_counter()
    base = settings.to_dict()
    if rates not in ("tuned", "settings"):
        raise ValueError(f"rates must be 'tuned' or 'settings', got {rates!r}")
    if not resume:
        meta = {"list": designs, "seeds": seeds, "rates": rates}
        runs.write_text(out / "config.toml", dump_toml({**base, "designs": meta}))
        model_record.record(out, settings)
    tasks = []
    for design in designs:
        cfg = design_config(settings.vnc, design)
        if rates == "settings":
            cfg = dataclasses.replace(cfg, alpha=settings.vnc.alpha, beta=settings.vnc.beta)
        vnc = dataclasses.asdict(cfg)
        for s in seeds:
            d = {**base, "vnc": vnc, "train": {**base["train"], "seed": s}}
            tasks.append({"design": design, "seed": s, "settings": d, "dir": str(job_dir(out, design, s))})
    results: list[dict] = []

    def done(r: dict) -> str:
        results.append(r)
        what = "read back" if r["reused"] else ("diverged" if r.get("diverged") else "done")
        return f"{r['design']} seed {r['seed']} {what}"

    run_tasks(_run_job, tasks, workers, done, tag="designs" if progress else None)
    wall = time.perf_counter() - t0
    agg = aggregate(results, designs, settings.compare.levels, len(cmd.supervised_drive()))
    agg["timing.designs_wall_s"] = wall
    figure(results, designs, out / "figures" / "designs_learning.png")
    runs.write_json(out / "metrics.json", agg)
    runs.write_text(out / "report.md", report(agg, designs, settings, wall_s=wall, rates=rates))
    return agg
