"""How the posture MPC's default weights were chosen: .venv/bin/python benchmarks/posture_mpc_weights.py

`controllers.posture_mpc.PostureMPC` over the tuned computed-torque loop (Kp 50/s, Ki 500/s²) on MuJoCo, on the
validation paths that no test or report uses (`benchmarks/pnc_weight_decay.validation_paths`: a 45° left bend, a
lane change, a 120° arc, a ±30° zigzag), a grid of the heading weight q_heading ∈ {1e2, 1e3, 1e4} × the command-
change weight s ∈ {0.01, 0.1, 1}; score: the mean over the paths of the RMS cross-track error (a drive that never
reaches its end: inf). The lowest score is the default (`PostureMPCSettings`). Writes runs/posture_mpc_weights.json.
"""

import dataclasses
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from pnc_weight_decay import validation_paths  # noqa: E402
from wmr_sim.controllers.baselines import PIGains  # noqa: E402
from wmr_sim.controllers.posture_mpc import PostureMPC, PostureMPCSettings  # noqa: E402

from wmr_sim.catalogue.build import classic_loop  # noqa: E402
from wmr_sim.settings import Settings  # noqa: E402
from wmr_sim.studies.experiments import make_plant, run_drive  # noqa: E402
from wmr_sim.tasks.rows import drive_row  # noqa: E402

Q_HEADING = (1e2, 1e3, 1e4)
S = (0.01, 0.1, 1.0)

st = Settings()
plant = make_plant(st)
tmp = Path(tempfile.mkdtemp())
files = {}
for name, pts in validation_paths().items():
    files[name] = tmp / f"{name}.csv"
    np.savetxt(files[name], pts, delimiter=",", header="x,y", comments="")
rows = []
for qh in Q_HEADING:
    for s in S:
        cfg = dataclasses.replace(PostureMPCSettings(), q_heading=qh, s=s)
        per = {}
        for name, f in files.items():
            post = PostureMPC(cfg, dt=st.plant.dt, phi_max=st.planner.phi_max)
            loop = classic_loop(st, "computed_torque", PIGains(50.0, 500.0))
            ep, ref = run_drive(st, loop, None, path_name=str(f), posture=post, arc_gamma=0.0, plant=plant)
            r = drive_row(ep, ref)
            per[name] = r["rms_cross_track_m"] if not ep.failure else float("inf")
        score = float(np.mean(list(per.values())))
        rows.append({"q_heading": qh, "s": s, "score": score, "paths": per})
        print(
            f"q_heading {qh:<7g} s {s:<5g} mean RMS cross-track {score:.4f}  "
            + " ".join(f"{k} {v:.4f}" for k, v in per.items()),
            flush=True,
        )
best = min(rows, key=lambda r: r["score"])
Path("runs").mkdir(exist_ok=True)
Path("runs/posture_mpc_weights.json").write_text(json.dumps({"rows": rows, "best": best}, indent=1))
print(f"best: q_heading {best['q_heading']:g}, s {best['s']:g}, score {best['score']:.4f}")
