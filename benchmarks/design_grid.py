"""How each adaptive-critic design's learning rates were chosen: .venv/bin/python benchmarks/design_grid.py [CYCLES]

For each design of `controllers.adp` (DHP included, for reference), a grid of the action rate α ∈ {0.01, 0.1, 0.3, 0.8}
× the critic rate β ∈ {0.001, 0.01, 0.1}, everything else at the defaults (ADHDP and IDHP with a 1 N m
excitation, `VNCConfig.excitation`: without it IDHP cannot identify G from a random initial action, and
diverged within the first cycle on MuJoCo); each point trains one seed (0) for CYCLES (100) eq. (27) cycles
on MuJoCo, as `wmr train` does, and is scored by the mean eq. (27) RMS v/floor + RMS ω/floor of its last 10
cycles (a divergence: inf). The lowest score per design is `controllers.adp.TUNED`. Prints a line per point;
writes runs/design_grid_<designs>.json. Usage: design_grid.py [CYCLES] [DESIGN,DESIGN,...] [ALPHA,ALPHA,...].
"""

import json
import sys
import time
from pathlib import Path

import numpy as np

from controllers.adp import make_vnc
from controllers.nominal import NominalModel
from controllers.vnc import DESIGNS, DivergenceError, VNCConfig
from wmr_sim import commands as cmd
from wmr_sim.episodes import PlantFault, run_velocity_episode
from wmr_sim.experiments import make_plant
from wmr_sim.metrics import one_step_lag_floor
from wmr_sim.settings import Settings

ALPHA = (0.01, 0.1, 0.3, 0.8)
BETA = (0.001, 0.01, 0.1)
EXCITATION = {"adhdp": 1.0, "idhp": 1.0}

cycles = int(sys.argv[1]) if len(sys.argv) > 1 else 100
designs = sys.argv[2].split(",") if len(sys.argv) > 2 else DESIGNS
if len(sys.argv) > 3:  # other action rates, e.g. 0.001,0.01 for the designs that diverge at every default one
    ALPHA = tuple(float(a) for a in sys.argv[3].split(","))
eq27 = cmd.supervised_drive()
fv, fw = one_step_lag_floor(eq27)
rows = []
for design in designs:
    for alpha in ALPHA:
        for beta in BETA:
            cfg = VNCConfig(design=design, alpha=alpha, beta=beta, excitation=EXCITATION.get(design, 0.0))
            vnc = make_vnc(cfg, model=NominalModel(), rng=np.random.default_rng(0))
            plant, scores, t0 = make_plant(Settings()), [], time.perf_counter()
            try:
                for _ in range(cycles):
                    ev, ew = run_velocity_episode(plant, vnc, eq27).rms
                    scores.append(ev / fv + ew / fw if np.isfinite(ev + ew) else float("inf"))
                score = float(np.mean(scores[-10:]))
            except (DivergenceError, PlantFault):
                score = float("inf")
            rows.append(dict(design=design, alpha=alpha, beta=beta, score=score, wall_s=time.perf_counter() - t0))
            print(f"{design:6s} α {alpha:<4g} β {beta:<6g} score {score:9.2f}", flush=True)
best = {d: min((r for r in rows if r["design"] == d), key=lambda r: r["score"]) for d in designs}
Path("runs").mkdir(exist_ok=True)
out = Path(f"runs/design_grid_{'_'.join(designs)}.json")
out.write_text(json.dumps({"cycles": cycles, "rows": rows, "best": best}, indent=1))
for d, b in best.items():
    print(f"best {d}: α {b['alpha']:g}, β {b['beta']:g}, score {b['score']:.2f}")
