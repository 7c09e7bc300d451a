"""Compare the PNC's input frames (paper: global; ours: body) on held-out drives and rotated paths.

Usage: .venv/bin/python benchmarks/pnc_frames.py RUN_DIR [--page FILE.md]   (a `wmr train` run directory on MuJoCo)

For each frame: fit the inverse velocity model by LM on 3 fresh eq. (27) cycles driven by the run's
VNC, evaluate it on a 4th (held-out) and on an eq. (27) drive started at heading 90° (headings the
supervised drive rarely visits), then drive the right turn rotated by 0°, 90°, 180° and 270°.
Prints one JSON object; with ``--page`` also writes it as a markdown page (runs/pnc-frames/summary.json beside).
"""

import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from _pages import finish, from_run, header, pop_page
from wmr_sim.controllers.inverse_model import InverseVelocityModel
from wmr_sim.controllers.planner import Planner
from wmr_sim.controllers.pnc import PNC

from wmr_sim.settings import build, load_toml
from wmr_sim.studies.experiments import load_trained, make_plant
from wmr_sim.tasks import paths
from wmr_sim.tasks.commands import supervised_drive
from wmr_sim.tasks.episodes import run_drive_episode, run_velocity_episode
from wmr_sim.tasks.metrics import cross_track, overshoot


def main(run: str) -> dict:
    st = build(load_toml(f"{run}/config.toml"))
    vnc = load_trained(run, st)
    plant = make_plant(st)
    eps = [run_velocity_episode(plant, vnc, supervised_drive()) for _ in range(4)]
    # the same commands from a start at heading 90°: rotate the driven poses' frame by re-running from a turned start
    plant.reset((0.0, 0.0, math.pi / 2))
    turned = []
    vnc.reset()
    for rd in supervised_drive():
        turned.append(plant.odometry_pose())
        plant.step(vnc.act(plant.encoder_velocity(), rd))
    turned = (np.array(turned), supervised_drive())
    out = {
        "heading_coverage_deg": [
            float(np.degrees(eps[3].pose_odom[:, 2].min())),
            float(np.degrees(eps[3].pose_odom[:, 2].max())),
        ]
    }
    for frame in ("body", "global"):
        model = InverseVelocityModel(
            dataclasses.replace(st.inverse, frame=frame), dt=st.plant.dt, rng=np.random.default_rng(0)
        )
        t0 = time.perf_counter()
        model.fit([(e.pose_odom, e.R_d) for e in eps[:3]])
        res = {
            "lm_fit_s": time.perf_counter() - t0,
            "heldout_rms_v_w": model.evaluate(eps[3].pose_odom, eps[3].R_d),
            "heading90_rms_v_w": model.evaluate(*turned),
        }
        for deg in (0, 90, 180, 270):
            path = paths.rotate(paths.right_turn(), math.radians(deg))
            planner = Planner(path, dataclasses.replace(st.planner, arc_gamma=1.1), dt=st.plant.dt)
            ep = run_drive_episode(
                plant,
                vnc,
                PNC(model),
                planner,
                start=paths.start_pose(path),
                time_limit_s=2 * planner.smoothed.length / st.planner.v_ref,
            )
            ct = cross_track(ep.pose[:, :2], path)
            res[f"right_turn_{deg}"] = {
                "reached_end": ep.reached_end,
                "completion_s": ep.completion_s,
                "rms_cross_track_m": float(np.sqrt(np.mean(ct**2))),
                "overshoot_m": overshoot(ep.pose[:, :2], path),
                "failure": ep.failure,
            }
        out[frame] = res
    return out


def page(summ: dict, command: str, info: dict) -> str:
    lo, hi = summ["heading_coverage_deg"]
    lines = [
        *header("The PNC's input frames (`benchmarks/pnc_frames.py`)", command, info),
        "",
        from_run(summ["run"]),
        "",
        "Each frame's inverse velocity model is fitted by LM on three fresh eq. (27) cycles driven by the run's VNC,",
        f"evaluated on a fourth (held out; its headings span {lo:.0f}° to {hi:.0f}°) and on the same commands from a",
        "start at heading 90°, then drives the right turn (arc-line, γ 1.1) rotated by 0°, 90°, 180° and 270°.",
        "",
        "| frame | LM fit [s] | held-out RMS v / ω | from heading 90°: RMS v / ω | right turn 0° | 90° | 180° | 270° |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]

    def turn(r: dict) -> str:
        if not r["reached_end"]:
            return f"never ends ({r['failure'] or 'time limit'})"
        return f"{r['rms_cross_track_m']:.4f} m, overshoot {r['overshoot_m']:.3f} m"

    for frame, what in (("body", 'body (`inverse.frame = "body"`, ours)'), ("global", "global (the paper's)")):
        r = summ[frame]
        (hv, hw), (tv, tw) = r["heldout_rms_v_w"], r["heading90_rms_v_w"]
        turns = " | ".join(turn(r[f"right_turn_{d}"]) for d in (0, 90, 180, 270))
        lines.append(f"| {what} | {r['lm_fit_s']:.1f} | {hv:.4f} / {hw:.4f} | {tv:.4f} / {tw:.4f} | {turns} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    from wmr_sim.io.provenance import source_state

    started, source = time.time(), source_state()
    pos, to = pop_page(sys.argv[1:])
    if len(pos) != 1:
        sys.exit("usage: benchmarks/pnc_frames.py RUN_DIR [--page FILE.md]")
    result = {"run": pos[0], **main(pos[0])}
    print(json.dumps(result, indent=1))
    if to:
        finish(Path("runs/pnc-frames"), result, sys.argv[1:], started, source, "pnc_frames.py", page, to)
