"""How the SAC baseline's TUNED setup was chosen: .venv/bin/python benchmarks/sac_tuning.py [STEPS] [SEED]

A cumulative ladder of the changes a fair model-free baseline needs (README), each trained for STEPS (15000) environment
steps on eq. (27) with one seed, scored like the classic loops (`tune_velocity_baseline`) on eq. (27)
only: RMS v / floor v + RMS ω / floor ω, the mean of the last two evaluations (every 2500 steps). The
lowest score is `wmr_sim.rl_baseline.TUNED`. Prints JSON (and writes runs/sac_tuning.json).
"""

import dataclasses
import json
import sys
import time
from pathlib import Path

from wmr_sim.commands import supervised_drive
from wmr_sim.metrics import one_step_lag_floor
from wmr_sim.rl_baseline import DEFAULTS, train_sac

LADDER = [
    ("defaults", {}),
    ("+ error observed", dict(observe_error=True)),
    ("+ bounded reward", dict(observe_error=True, reward="bounded")),
    ("+ ±20 N m", dict(observe_error=True, reward="bounded", action_scale=20.0)),
    (
        "+ 64x64, γ 0.9",
        dict(observe_error=True, reward="bounded", action_scale=20.0, net=64, gamma=0.9, learning_starts=1000),
    ),
    (
        "+ ±10 N m",
        dict(observe_error=True, reward="bounded", action_scale=10.0, net=64, gamma=0.9, learning_starts=1000),
    ),
]

if __name__ == "__main__":
    steps = int(sys.argv[1]) if len(sys.argv) > 1 else 15000
    seed = int(sys.argv[2]) if len(sys.argv) > 2 else 0
    fv, fw = one_step_lag_floor(supervised_drive())
    rows = []
    for name, change in LADDER:
        setup = dataclasses.replace(DEFAULTS, **change)
        t0 = time.perf_counter()
        model = train_sac(steps, seed=seed, setup=setup, eval_every=2500)
        hist = model.wmr_history
        score = sum(ev / fv + ew / fw for _, _, ev, ew in hist[-2:]) / 2
        rows.append(
            dict(name=name, setup=dataclasses.asdict(setup), score=score, history=hist, wall_s=time.perf_counter() - t0)
        )
        print(f"{name:20s} score {score:8.2f}  last eq27 RMS v {hist[-1][2]:.4f} ω {hist[-1][3]:.4f}", flush=True)
    best = min(rows, key=lambda r: r["score"])
    out = {"steps": steps, "seed": seed, "floors": [fv, fw], "best": best["name"], "ladder": rows}
    Path("runs").mkdir(exist_ok=True)
    Path("runs/sac_tuning.json").write_text(json.dumps(out, indent=1))
    print(json.dumps({"best": best["name"], "setup": best["setup"]}, indent=1))
