"""Compare the PNC's input frames (paper: global; ours: body) on held-out drives and rotated paths.

Usage: .venv/bin/python benchmarks/pnc_frames.py RUN_DIR   (a `wmr train` run directory on MuJoCo)

For each frame: fit the inverse velocity model by LM on 3 fresh eq. (27) cycles driven by the run's
VNC, evaluate it on a 4th (held-out) and on an eq. (27) drive started at heading 90° (headings the
supervised drive rarely visits), then drive the right turn rotated by 0°, 90°, 180° and 270°.
Prints one JSON object.
"""

import dataclasses
import json
import math
import sys
import time

import numpy as np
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


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1]), indent=1))
