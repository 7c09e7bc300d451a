"""Sweep scaling: the same sweep with 1 and with 2 local workers, from scratch, in one run.

    .venv/bin/python benchmarks/bench_sweep.py [SWEEP.toml]

Default sweep: sweeps/slope.toml cut to 2 seeds and 20 training cycles (pretraining included, as a user
would run it). Runs 1, 2, 2, 1 workers (so a machine whose speed drifts affects both alike) and prints
JSON with the wall times and the speed-up of the means; nothing asserts.
"""

import json
import sys
import tempfile
import time
from pathlib import Path

from wmr_sim.studies import sweep, sweep_plan

ROOT = Path(__file__).resolve().parent.parent

if __name__ == "__main__":
    if len(sys.argv) > 1:
        text = Path(sys.argv[1]).read_text()
    else:
        text = (ROOT / "sweeps" / "slope.toml").read_text()
        text = text.replace("seeds = [0, 1, 2]", "seeds = [0, 1]").replace("train_cycles = 500", "train_cycles = 20")
    plan = sweep_plan.parse(text)
    out = {"cells": len(plan.cells)}
    with tempfile.TemporaryDirectory() as tmp:
        walls = {1: [], 2: []}
        for k, workers in enumerate((1, 2, 2, 1)):
            t0 = time.perf_counter()
            sweep.run_sweep(plan, Path(tmp) / f"run{k}", workers=workers, progress=False)
            walls[workers].append(time.perf_counter() - t0)
    out["wall_s_1_worker"], out["wall_s_2_workers"] = walls[1], walls[2]
    out["speedup_2_over_1"] = sum(walls[1]) / sum(walls[2])
    print(json.dumps(out, indent=1))
