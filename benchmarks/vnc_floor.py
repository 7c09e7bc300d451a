"""DHP's option sets against the floor targets, rung by rung: steps to 0.01 m/s, eqs. (27), (28), torque rate.

Usage: .venv/bin/python benchmarks/vnc_floor.py [--rungs quick,memory,...] [--seeds 0-4] [--out DIR] [--page FILE.md]
       [--workers 2]

Each rung (`RUNGS`) is the paper's VNC with the `[vnc]` settings it names, trained and tested as `wmr compare
--designs dhp --design-rates settings` does (`wmr_sim.studies.designs`): 500 eq. (27) cycles on MuJoCo per seed, then
eq. (27), eq. (28) and the eq. (30) path with learning on, no excitation. Each rung is one designs run in
`--out/<rung>`, reused when the command runs again with the same settings and seeds. The table (`--page`, markdown) is
made from the runs' files: per rung, how many seeds meet each target and the mean [min, max] over the seeds that did
not diverge. Targets (`TARGETS`): eq. (27) RMS v ≤ 0.01 m/s within 30k learning steps; after training eq. (27)
RMS v ≤ 0.002 m/s and ω ≤ 0.007 rad/s; eq. (28) settled RMS v and ω ≤ 0.001; eq. (28) torque rate ≤ PI's (1.60 N m per
step on the comparison page, docs/results/compare.md).

The rungs: "quick" is `controllers.adp.VARIANTS["quick"]` (preview, the preconditioned action step p 0.75, α 0.3,
β 0.03, α decaying over N_d 150k); "plus" and "smooth" are `VARIANTS["plus"]` and `VARIANTS["smooth"]` (the shipped
configs/dhp-plus.toml and configs/dhp-smooth.toml) at the VNC's rates (α 0.8, β 0.01). From "quick",
"memory" adds the error integral; each rung after it changes "memory" as its name says (`RUNGS`): the action's rate
(a: α, decay), the critic's (b: β), the preconditioner's power (p), the integral's weight q_z (qz), ω's weight in U
(qw2), an effort term, a limit on the action's step (`action_step_limit`), the clipped action's Jacobian
(`clipped_jacobian`), a decaying preconditioner (`precondition_decay`). Then from "fast" (`VARIANTS["fast"]`: plus
with v seen × 2.5): quick's decaying rate, a mild preconditioner (p 0.3) with and without it; and from "balanced"
(`VARIANTS["balanced"]`, the rung memory_a05_b02_p065): fast's scaling, the relative step limit over a long window
(k 2 or 3 over 5k or 20k steps), the critics' quadratic features (and on plus), more integral action (the
integral seen × 5; a slower leak), its preconditioner decaying (over N_p 100k or 30k: strong while the action
first learns, weak by the learning-on tests, whose jumps it would amplify), and the learning step's rates cut where
the tracking error is an outlier (`error_rate_limit` e_max 0.05 or 0.1 m/s; `error_rate_relative` k 10 or 20 times
its running RMS, "err"), which the last rungs also give fast (v seen × 2.5), fast with p 0.3, and balanced with v
seen × 1.5, 1.75 or 2 (balanced_xs1.5 without the limit, the control of the shipped "steady",
balanced_xs1.5_err20), and around "steady" k 15 or 30, a window T of 5k steps, v seen × 1.25.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import tomllib
from pathlib import Path

from _pages import finish, header

_QUICK = {"preview": True, "precondition": 0.75, "alpha": 0.3, "beta": 0.03, "action_decay": 150000}
_MEMORY = {**_QUICK, "memory": True}
_QZ = {**_MEMORY, "memory_weight": 3e-4}
_FAST = {"preview": True, "memory": True, "input_scale": [2.5, 1.0, 2.5, 1.0]}
_BALANCED = {**_MEMORY, "alpha": 0.5, "beta": 0.02, "precondition": 0.65}
RUNGS = {
    "plus": {"preview": True, "memory": True},
    "smooth": {"preview": True, "effort": 1e-6, "effort_state": True, "utility_weights": [3.0, 1.0]},
    "quick": _QUICK,
    "memory": _MEMORY,
    "memory_decay50k": {**_MEMORY, "action_decay": 50000},
    "memory_nodecay": {**_MEMORY, "action_decay": 0},
    "memory_decay500k_a05": {**_MEMORY, "alpha": 0.5, "action_decay": 500000},
    "memory_effort": {**_MEMORY, "action_decay": 0, "effort": 1e-5},
    "memory_qw2": {**_MEMORY, "utility_weights": [1.0, 2.0]},
    "memory_qz": _QZ,
    "memory_qz1e-3": {**_MEMORY, "memory_weight": 1e-3},
    "memory_nodecay_limit3": {**_MEMORY, "action_decay": 0, "action_step_limit": 3.0},
    "memory_nodecay_clipped": {**_MEMORY, "action_decay": 0, "clipped_jacobian": True},
    "memory_a05_b02_p065": _BALANCED,
    "memory_a08_p05": {**_MEMORY, "alpha": 0.8, "precondition": 0.5},
    "memory_a08_p05_qz": {**_MEMORY, "alpha": 0.8, "precondition": 0.5, "memory_weight": 3e-4},
    "memory_a08_p06": {**_MEMORY, "alpha": 0.8, "precondition": 0.6},
    "memory_a08_p06_nodecay": {**_MEMORY, "alpha": 0.8, "precondition": 0.6, "action_decay": 0},
    "memory_a08_b01": {**_MEMORY, "alpha": 0.8, "beta": 0.01},
    "memory_a08_b01_p06": {**_MEMORY, "alpha": 0.8, "beta": 0.01, "precondition": 0.6},
    "memory_a08_b01_p05": {**_MEMORY, "alpha": 0.8, "beta": 0.01, "precondition": 0.5},
    "memory_pdecay": {**_MEMORY, "alpha": 0.8, "beta": 0.01, "action_decay": 0, "precondition_decay": 20000},
    "fast_decay": {**_FAST, "action_decay": 150000},
    "balanced_fast": {**_BALANCED, "input_scale": [2.5, 1.0, 2.5, 1.0]},
    "balanced_limit3_T20k": {**_BALANCED, "action_step_limit": 3.0, "action_step_window": 20000},
    "balanced_limit2_T20k": {**_BALANCED, "action_step_limit": 2.0, "action_step_window": 20000},
    "balanced_limit3_T5k": {**_BALANCED, "action_step_limit": 3.0, "action_step_window": 5000},
    "balanced_quadratic": {**_BALANCED, "critic_features": "quadratic"},
    "plus_quadratic": {"preview": True, "memory": True, "critic_features": "quadratic"},
    "fast_p03": {**_FAST, "precondition": 0.3},
    "fast_p03_decay": {**_FAST, "precondition": 0.3, "action_decay": 150000},
    "balanced_zscale0.1": {**_BALANCED, "memory_scale": 0.1},
    "balanced_leak0.995": {**_BALANCED, "memory_leak": 0.995, "memory_scale": 0.005},
    "balanced_pdecay100k": {**_BALANCED, "precondition_decay": 100000},
    "balanced_pdecay30k": {**_BALANCED, "precondition_decay": 30000},
    "balanced_erl0.05": {**_BALANCED, "error_rate_limit": 0.05},
    "balanced_erl0.1": {**_BALANCED, "error_rate_limit": 0.1},
    "balanced_err10": {**_BALANCED, "error_rate_relative": 10.0},
    "balanced_err20": {**_BALANCED, "error_rate_relative": 20.0},
    "balanced_fast_err10": {**_BALANCED, "input_scale": [2.5, 1.0, 2.5, 1.0], "error_rate_relative": 10.0},
    "fast_p03_err10": {**_FAST, "precondition": 0.3, "error_rate_relative": 10.0},
    "balanced_fast_err20": {**_BALANCED, "input_scale": [2.5, 1.0, 2.5, 1.0], "error_rate_relative": 20.0},
    "balanced_err20_nodecay": {**_BALANCED, "action_decay": 0, "error_rate_relative": 20.0},
    "balanced_err20_decay500k": {**_BALANCED, "action_decay": 500000, "error_rate_relative": 20.0},
    "balanced_err20_qz": {**_BALANCED, "memory_weight": 3e-4, "error_rate_relative": 20.0},
    "balanced_xs1.5": {**_BALANCED, "input_scale": [1.5, 1.0, 1.5, 1.0]},
    "balanced_xs1.5_err20": {**_BALANCED, "input_scale": [1.5, 1.0, 1.5, 1.0], "error_rate_relative": 20.0},
    "balanced_xs2_err20": {**_BALANCED, "input_scale": [2.0, 1.0, 2.0, 1.0], "error_rate_relative": 20.0},
    "balanced_xs1.5_err10": {**_BALANCED, "input_scale": [1.5, 1.0, 1.5, 1.0], "error_rate_relative": 10.0},
    "balanced_xs1.5_err20_qz": {
        **_BALANCED,
        "input_scale": [1.5, 1.0, 1.5, 1.0],
        "memory_weight": 3e-4,
        "error_rate_relative": 20.0,
    },
    "balanced_xs1.75_err20": {**_BALANCED, "input_scale": [1.75, 1.0, 1.75, 1.0], "error_rate_relative": 20.0},
    "balanced_xs1.5_err15": {**_BALANCED, "input_scale": [1.5, 1.0, 1.5, 1.0], "error_rate_relative": 15.0},
    "balanced_xs1.5_err30": {**_BALANCED, "input_scale": [1.5, 1.0, 1.5, 1.0], "error_rate_relative": 30.0},
    "balanced_xs1.5_err20_T5k": {
        **_BALANCED,
        "input_scale": [1.5, 1.0, 1.5, 1.0],
        "error_rate_relative": 20.0,
        "error_rate_window": 5000,
    },
    "balanced_xs1.25_err20": {**_BALANCED, "input_scale": [1.25, 1.0, 1.25, 1.0], "error_rate_relative": 20.0},
}
"""Rung → the `[vnc]` settings it trains with (over `VNCConfig`'s defaults)."""
TARGETS = {
    "steps_to_0.01": 30000,
    "eq27_rms_v": 0.002,
    "eq27_rms_w": 0.007,
    "eq28_rms_v_settled": 0.001,
    "eq28_rms_w_settled": 0.001,
    "eq28_torque_rate": 1.60,
}
"""Measure → the most it may be (every seed's)."""
STEPS_PER_CYCLE = 1000


def _measures(job: dict) -> dict:
    """One seed's measures from its `design_job.json`."""
    curve = job["rms_v_by_cycle"]
    reached = next((i + 1 for i, v in enumerate(curve) if v <= 0.01), None)
    return {
        "steps_to_0.01": math.inf if reached is None else reached * STEPS_PER_CYCLE,
        "eq27_rms_v": job["eq27"]["rms_v"],
        "eq27_rms_w": job["eq27"]["rms_w"],
        "eq28_rms_v_settled": job["eq28"]["rms_v_settled"],
        "eq28_rms_w_settled": job["eq28"]["rms_w_settled"],
        "eq28_torque_rate": job["eq28"]["torque_rate_rms"],
        "eq30_rms_cross_track_m": job["eq30_kanayama"]["rms_cross_track_m"],
    }


def summary(run_dir: Path) -> dict:
    """Per measure, the values of the seeds that did not diverge and how many meet the target; seeds, divergences,
    the commit the rung ran at."""
    from wmr_sim.io.provenance import read_run_info

    jobs = [json.loads(f.read_text()) for f in sorted(run_dir.glob("designs/dhp/seed*/design_job.json"))]
    ok = [j for j in jobs if not j.get("diverged")]
    per = [_measures(j) for j in ok]
    out = {"seeds": [j["seed"] for j in jobs], "diverged": len(jobs) - len(ok), "measures": {}}
    for key in (*TARGETS, "eq30_rms_cross_track_m"):
        vals = [p[key] for p in per]
        met = sum(v <= TARGETS[key] for v in vals) if key in TARGETS else None
        out["measures"][key] = {"values": vals, "met": met}
    out["all_met"] = sum(all(p[k] <= t for k, t in TARGETS.items()) for p in per)
    git = ((read_run_info(run_dir) or {}).get("made_by") or {}).get("git") or {}
    out["commit"] = f"`{git['commit'][:7]}`{'+' if git.get('dirty') else ''}" if git.get("commit") else "—"
    return out


def _cell(m: dict, digits: int) -> str:
    vals = [v for v in m["values"] if math.isfinite(v)]
    if not vals:
        return "—"
    text = f"{sum(vals) / len(vals):.{digits}f} [{min(vals):.{digits}f}, {max(vals):.{digits}f}]"
    if len(vals) < len(m["values"]):
        text += f" ({len(m['values']) - len(vals)} never)"
    return text


def page(summ: dict, command: str, info: dict) -> str:
    cols = [
        ("steps_to_0.01", "steps to 0.01 m/s", 0),
        ("eq27_rms_v", "eq. (27) v", 4),
        ("eq27_rms_w", "eq. (27) ω", 4),
        ("eq28_rms_v_settled", "eq. (28) settled v", 4),
        ("eq28_rms_w_settled", "eq. (28) settled ω", 4),
        ("eq28_torque_rate", "eq. (28) torque rate", 2),
    ]
    lines = [
        *header(
            "DHP's option sets against the floor targets (`benchmarks/vnc_floor.py`)",
            command,
            info,
            " (runs reused are not rerun)",
        ),
        "",
        "Each rung: 500 eq. (27) cycles on MuJoCo per seed, then eq. (27), eq. (28) and eq. (30) with learning on",
        "(`wmr compare --designs dhp --design-rates settings` with the rung's `[vnc]`). Each cell: seeds meeting the",
        'target / seeds, then mean [min, max] over the seeds that did not diverge (steps to 0.01: "never" for a',
        "seed that did not get there in 500 cycles). The last column: seeds meeting every target at once. Rungs run",
        "at an earlier commit are read back, not rerun: the commit column is each rung's own (its run.json).",
        "",
        "| rung | `[vnc]` | diverged | "
        + " | ".join(f"{name} (≤ {TARGETS[k]})" for k, name, _ in cols)
        + " | eq. (30) cross-track [m] | every target | commit |",
        "| --- | --- | --- | " + " | ".join("---" for _ in cols) + " | --- | --- | --- |",
    ]
    for rung, s in summ.items():
        n = len(s["seeds"]) - s["diverged"]
        cells = [f"{s['measures'][k]['met']}/{n}: {_cell(s['measures'][k], d)}" for k, _, d in cols]
        setting = ", ".join(f"{k} {v}" for k, v in RUNGS[rung].items())
        lines.append(
            f"| {rung} | {setting} | {s['diverged']}/{len(s['seeds'])} | "
            + " | ".join(cells)
            + f" | {_cell(s['measures']['eq30_rms_cross_track_m'], 4)} | {s['all_met']}/{n} | {s['commit']} |"
        )
    return "\n".join(lines) + "\n"


def _done(run_dir: Path, vnc: dict, seeds: list[int]) -> bool:
    """Whether `run_dir` is a finished designs run of DHP over `seeds` with these `[vnc]` settings."""
    if not (run_dir / "metrics.json").is_file() or not (run_dir / "config.toml").is_file():
        return False
    stored = tomllib.loads((run_dir / "config.toml").read_text())
    meta = stored.get("designs", {})
    if meta.get("list") != ["dhp"] or meta.get("seeds") != seeds or meta.get("rates") != "settings":
        return False
    return all(stored["vnc"].get(k) == v for k, v in vnc.items())


def main(argv: list[str]) -> dict:
    from wmr_sim.io.provenance import record_run, run_info, source_state
    from wmr_sim.settings import build
    from wmr_sim.studies import designs
    from wmr_sim.studies.seeds import parse_seeds

    started, source = time.time(), source_state()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rungs", default=",".join(RUNGS))
    ap.add_argument("--seeds", default="0-4")
    ap.add_argument("--out", default="runs/vnc-floor")
    ap.add_argument("--page", default=None, help="write the table here too (markdown)")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)
    rungs = a.rungs.split(",")
    for r in rungs:
        if r not in RUNGS:
            ap.error(f"--rungs: unknown rung {r!r}; choose from {list(RUNGS)}")
    seeds = parse_seeds(a.seeds)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    summ = {}
    for rung in rungs:
        vnc = RUNGS[rung]
        run_dir = out / rung
        if not _done(run_dir, vnc, seeds):
            if run_dir.exists():
                ap.error(f"{run_dir} holds another run (other settings or seeds, or unfinished): move it away")
            print(f"vnc-floor: {rung}: training seeds {a.seeds}", file=sys.stderr, flush=True)
            t0 = time.time()
            designs.compare_designs(
                build({"vnc": vnc}), run_dir, ["dhp"], seeds, workers=a.workers, progress=False, rates="settings"
            )
            record_run(run_dir, run_info([*argv, f"(rung {rung})"], t0, time.time(), source))
        summ[rung] = summary(run_dir)
    finish(out, summ, argv, started, source, "vnc_floor.py", page, a.page)
    return summ


if __name__ == "__main__":
    main(sys.argv[1:])
