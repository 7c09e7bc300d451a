"""Why the PNC fails for some seeds, and the weight decay λ of its LM fit that cures it (docs/results.md "Departures").

Usage: .venv/bin/python benchmarks/pnc_weight_decay.py RUN_DIR [RUN_DIR ...] [--lams 0,1e-4,...] [--workers 2]
       [--out DIR] [--page FILE.md]
(RUN_DIRs: `wmr train` runs on MuJoCo, one per seed; the supervised drives the inverse model learns from
are in each run's checkpoint.)

For each run and each λ the inverse velocity model is refitted by LM on the run's own supervised-drive
data (the cycles `wmr train` used, the last held out), and measured:
- the diagnosis: how many principal components hold 99.8 % of the training inputs' variance (of 12 and
  21), how far (Mahalanobis, on the training inputs' principal axes) the first input of a drive from
  rest lies from the data, the first command (v_d, ω_d) the PNC gives there, and the median norm of the
  angular net's input Jacobian (eq. (6)) on the training data;
- the fit: held-out supervised cycle RMS v, ω;
- **selection** (λ is chosen on these, never on the paper's test paths): closed-loop drives from rest
  on validation paths that no test or report uses — a 45° left bend, a lane change, a 2.5 m-radius arc
  of 120° to the left, a zigzag of ±30° corners — each scored by reaching the end and RMS cross-track;
- **test** (reported, not used for the choice): eq. (29), the right turn without and with arc-line
  (γ = 1.1), eq. (30) from its start and from heading 0.

Prints a line per run and λ, then a summary per λ; writes the results and the summary to `--out`/summary.json and,
with --page, the table per λ (validation and test drives good, the worst held-out fit, the first command from rest
over the seeds) as markdown, generated from them.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from _pages import finish, header

GOOD_CROSS_TRACK = 0.05
"""A drive is good when it reaches the end with RMS cross-track below this [m]..."""
GOOD_OVERSHOOT = 0.15
"""... or, on the right turn, with an overshoot below this [m]."""


def validation_paths() -> dict[str, np.ndarray]:
    """Paths for choosing λ: shapes the paper's tests do not use (left turns, a lane change, an arc, a zigzag)."""
    c45 = math.cos(math.pi / 4)
    x = np.arange(0.0, 8.0 + 1e-9, 0.01)
    lane = np.column_stack([x, 0.75 * (1.0 + np.tanh((x - 4.0) / 0.8))])
    th = np.linspace(0.0, math.radians(120.0), 420)
    arc = np.vstack([[[-2.0, 0.0]], np.column_stack([2.5 * np.sin(th), 2.5 * (1.0 - np.cos(th))])])
    zz = [[0.0, 0.0]]
    for k in range(4):
        ang = math.radians(30.0) * (1 if k % 2 == 0 else -1)
        zz.append([zz[-1][0] + 2.0 * math.cos(ang), zz[-1][1] + 2.0 * math.sin(ang)])
    return {
        "left_bend_45": np.array([[0.0, 0.0], [3.0, 0.0], [3.0 + 3.0 * c45, 3.0 * c45]]),
        "lane_change": lane,
        "arc_120": arc,
        "zigzag_30": np.array(zz),
    }


def _drive(st, vnc, model, path, *, gamma: float = 0.0, heading=None) -> tuple[bool, float, float]:
    from wmr_sim.controllers.planner import Planner
    from wmr_sim.controllers.pnc import PNC

    from wmr_sim.studies.experiments import clone_vnc, make_plant
    from wmr_sim.tasks import paths
    from wmr_sim.tasks.episodes import run_drive_episode
    from wmr_sim.tasks.metrics import cross_track, overshoot

    planner = Planner(path, dataclasses.replace(st.planner, arc_gamma=gamma), dt=st.plant.dt)
    ep = run_drive_episode(
        make_plant(st),
        clone_vnc(vnc),
        PNC(model),
        planner,
        start=paths.start_pose(path, heading=heading),
        time_limit_s=st.drive.time_limit_factor * planner.smoothed.length / st.planner.v_ref,
    )
    xy = ep.pose[:, :2]
    ct = float(np.sqrt(np.mean(cross_track(xy, path) ** 2))) if len(xy) else float("inf")
    return bool(ep.reached_end), ct, overshoot(xy, path) if len(xy) else float("nan")


def _first_window(start) -> np.ndarray:
    """The PNC's pose window at the first step of a drive from rest at `start` (planner at v_ref)."""
    from wmr_sim.controllers.planner import plan_step

    x, y, th = start
    rest = np.tile([x, y, th], (6, 1))
    target = (x + 0.5 * math.cos(th), y + 0.5 * math.sin(th))
    p1 = plan_step((x, y, th), target, d_p_max=0.01, phi_max=0.03)
    p2 = plan_step(p1, target, d_p_max=0.01, phi_max=0.03)
    return np.vstack([rest, p1, p2])


def _diagnosis(model, train_drives, heldout) -> dict:
    from wmr_sim.controllers.inverse_model import _displacements, angular_inputs, batch_forward, linear_inputs

    Xl, _, Xa, _ = (np.vstack(a) for a in zip(*[model.training_set(*d) for d in train_drives], strict=True))
    w = _first_window((0.0, 0.0, 0.0))[None]
    d = _displacements(w, model.config.frame)
    first = {"linear": linear_inputs(w, model.config.frame, model.dt, d=d), "angular": None}
    first["angular"] = angular_inputs(w, model.config.frame, model.dt, d=d)
    out: dict = {}
    for name, X in (("linear", Xl), ("angular", Xa)):
        mu = X.mean(axis=0)
        evals, evecs = np.linalg.eigh(np.cov(X - mu, rowvar=False))
        evals = np.clip(evals[::-1], 0.0, None)
        evecs = evecs[:, ::-1]
        share = np.cumsum(evals) / evals.sum()
        out[f"{name}.components_99.8pct"] = int(np.searchsorted(share, 0.998) + 1)
        keep = evals > 1e-12 * evals[0]

        def maha(x, evecs=evecs, keep=keep, evals=evals, mu=mu):
            z = (x - mu) @ evecs[:, keep]
            return np.sqrt(np.sum(z**2 / evals[keep], axis=-1))

        out[f"{name}.mahalanobis_first_input"] = float(maha(first[name])[0])
        out[f"{name}.mahalanobis_training_max"] = float(maha(X).max())
    z_l, _, _ = batch_forward(model.linear, first["linear"])
    z_a, _, _ = batch_forward(model.angular, first["angular"])
    out["first_command"] = [float(z_l[0, 0]), float(z_a[0, 0])]
    jac = []
    for x in Xa[:: max(1, len(Xa) // 300)]:
        _, _, ybar = model.angular.forward(x)
        jac.append(float(np.linalg.norm(model.angular.input_jacobian(ybar)[0])))
    out["angular.median_input_jacobian"] = float(np.median(jac))
    out["heldout_rms_v"], out["heldout_rms_w"] = model.evaluate(*heldout)
    return out


def evaluate(task: tuple[str, float]) -> dict:
    from wmr_sim.io import runs
    from wmr_sim.settings import build, load_toml
    from wmr_sim.studies.experiments import load_trained, make_inverse_model
    from wmr_sim.tasks import paths

    run, lam = task
    st = build(load_toml(f"{run}/config.toml"))
    st = dataclasses.replace(st, inverse=dataclasses.replace(st.inverse, weight_decay=float(lam)))
    vnc = load_trained(run, st)
    drives = runs.restore_progress(runs.load_checkpoint(run)[0])[3]
    model = make_inverse_model(st)
    t0 = time.perf_counter()
    model.fit(drives[:-1])
    res = {"run": run, "seed": st.train.seed, "lam": lam, "lm_fit_s": time.perf_counter() - t0}
    res.update(_diagnosis(model, drives[:-1], drives[-1]))
    res["validation"] = {name: _drive(st, vnc, model, p) for name, p in validation_paths().items()}
    rt = paths.right_turn()
    res["test"] = {
        "cosine": _drive(st, vnc, model, paths.cosine()),
        "right_turn": _drive(st, vnc, model, rt),
        "right_turn_arc_line": _drive(st, vnc, model, rt, gamma=1.1),
        "decaying_sine": _drive(st, vnc, model, paths.decaying_sine()),
        "decaying_sine_heading0": _drive(st, vnc, model, paths.decaying_sine(), heading=0.0),
    }
    return res


def _good(r, corner: bool = False) -> bool:
    """Reached the end, and RMS cross-track below GOOD_CROSS_TRACK (a path with a corner: overshoot below
    GOOD_OVERSHOOT; arc-line cuts the corner, so its cross-track to the unsmoothed path is large by design)."""
    return r[0] and (r[2] < GOOD_OVERSHOOT if corner else r[1] < GOOD_CROSS_TRACK)


def summary(results: list[dict]) -> dict:
    by_lam: dict[float, list[dict]] = {}
    for r in results:
        by_lam.setdefault(r["lam"], []).append(r)
    out = {}
    for lam, rs in sorted(by_lam.items()):
        val = [v for r in rs for v in r["validation"].values()]
        test = [_good(v, "right" in k) for r in rs for k, v in r["test"].items()]
        out[lam] = {
            "validation_good": f"{sum(map(_good, val))}/{len(val)}",
            "validation_mean_rms_ct": float(np.mean([v[1] if _good(v) else GOOD_CROSS_TRACK for v in val])),
            "test_good": f"{sum(test)}/{len(test)}",
            "heldout_rms_v_max": float(max(r["heldout_rms_v"] for r in rs)),
            "heldout_rms_w_max": float(max(r["heldout_rms_w"] for r in rs)),
            "first_command_range": [
                [float(min(r["first_command"][i] for r in rs)), float(max(r["first_command"][i] for r in rs))]
                for i in (0, 1)
            ],
        }
    return out


def _cell(key: str, res) -> str:
    ok, ct, ov = res
    text = f"{key}={ct:.4f}" if ok else f"{key}=FAIL"
    return text + (f"/ov{ov:.3f}" if "right" in key and math.isfinite(ov) else "")


def _line(r: dict) -> str:
    v = " ".join(_cell(k, x) for k, x in r["validation"].items())
    t = " ".join(_cell(k, x) for k, x in r["test"].items())
    return (
        f"λ={r['lam']:g} seed {r['seed']}: first cmd ({r['first_command'][0]:.2f}, {r['first_command'][1]:.2f}) "
        f"maha {r['linear.mahalanobis_first_input']:.0f}/{r['angular.mahalanobis_first_input']:.0f} "
        f"|J| {r['angular.median_input_jacobian']:.2f} heldout {r['heldout_rms_v']:.4f}/{r['heldout_rms_w']:.4f}"
        f"\n   validation: {v}\n   test: {t}"
    )


def page(summ: dict, command: str, info: dict) -> str:
    """The table per λ of `summary`, over the runs' seeds."""
    seeds = sorted({r["seed"] for r in summ["results"]})
    lines = [
        *header("The PNC's weight decay, screened (`benchmarks/pnc_weight_decay.py`)", command, info),
        "",
        f"Seeds {', '.join(map(str, seeds))}: each run's inverse velocity model refitted by LM with "
        "ε = ½ EᵀE + ½ λ ‖W‖² on the run's own supervised drives (the last held out), then driven from rest on "
        "four validation paths no test uses (a 45° left bend, a lane change, a 120° arc of radius 2.5 m, "
        "a ±30° zigzag) and on the test paths "
        "(eq. (29), the right turn without and with arc-line, eq. (30) from its start and from heading 0). Good: "
        f"reaches the end with RMS cross-track below {GOOD_CROSS_TRACK} m, or on the right turn an overshoot below "
        f"{GOOD_OVERSHOOT} m. λ is chosen on the validation drives; the test drives are reported, never used.",
        "",
        "| λ | validation drives good | test drives good | held-out RMS v (worst seed) [m/s] "
        "| first command from rest (v [m/s], ω [rad/s]) over seeds |",
        "| --- | --- | --- | --- | --- |",
    ]
    for lam, row in summ["summary"].items():
        (v0, v1), (w0, w1) = row["first_command_range"]
        lines.append(
            f"| {float(lam):g} | {row['validation_good']} | {row['test_good']} | {row['heldout_rms_v_max']:.4f} "
            f"| {v0:.2f}–{v1:.2f}, {w0:+.2f}…{w1:+.2f} |"
        )
    lam0 = min(float(lam) for lam in summ["summary"])
    lines += [
        "",
        f"The diagnosis per seed at λ = {lam0:g}: principal components holding 99.8 % of the training inputs' "
        "variance (linear net of 12 inputs / angular of 21), the first input of a drive from rest in Mahalanobis "
        "units on the training inputs' principal axes, the first command it gives, the median norm of the angular "
        "net's input Jacobian on the training data, the held-out cycle's RMS v, and the validation drives good.",
        "",
        "| seed | components | first input, Mahalanobis | first command (v, ω) | median ‖∂/∂x‖ angular "
        "| held-out RMS v | validation good |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in sorted((r for r in summ["results"] if r["lam"] == lam0), key=lambda r: r["seed"]):
        good = sum(_good(v) for v in r["validation"].values())
        lines.append(
            f"| {r['seed']} | {r['linear.components_99.8pct']} / {r['angular.components_99.8pct']} "
            f"| {r['linear.mahalanobis_first_input']:.0f} / {r['angular.mahalanobis_first_input']:.0f} "
            f"| ({r['first_command'][0]:.2f}, {r['first_command'][1]:+.2f}) "
            f"| {r['angular.median_input_jacobian']:.1f} | {r['heldout_rms_v']:.4f} "
            f"| {good}/{len(r['validation'])} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    from wmr_sim.io.provenance import source_state

    started, source = time.time(), source_state()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--lams", default="0,1e-5,1e-4,1e-3,1e-2,1e-1")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="runs/pnc-weight-decay")
    ap.add_argument("--page", default=None, help="write the table here too (markdown)")
    args = ap.parse_args()
    lams = [float(x) for x in args.lams.split(",")]
    tasks = [(run, lam) for lam in lams for run in args.runs]
    results = []
    with ProcessPoolExecutor(args.workers) as ex:
        for r in ex.map(evaluate, tasks):
            results.append(r)
            print(_line(r), flush=True)
    s = summary(results)
    for lam, row in s.items():
        print(f"λ={lam:g}: {row}")
    summ = {"results": results, "summary": {str(k): v for k, v in s.items()}}
    print(json.dumps(summ))
    finish(Path(args.out), summ, sys.argv[1:], started, source, "pnc_weight_decay.py", page, args.page)


if __name__ == "__main__":
    main()
