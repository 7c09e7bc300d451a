"""Sweep scaling: the same sweep with 1 and with 2 local workers, from scratch, in one run.

    .venv/bin/python benchmarks/bench_sweep.py [SWEEP.toml]

Default sweep: sweeps/slope.toml cut to 2 seeds and 20 training cycles (pretraining included, as a user
would run it). Prints JSON with both wall times and the speed-up; nothing asserts.
"""

import json
import sys
import tempfile
import time
from pathlib import Path

from wmr_sim import sweep

ROOT = Path(__file__).resolve().parent.parent

if __name__ == "__main__":
    if len(sys.argv) > 1:
        text = Path(sys.argv[1]).read_text()
    else:
        text = (ROOT / "sweeps" / "slope.toml").read_text()
        text = text.replace("seeds = [0, 1, 2]", "seeds = [0, 1]").replace("train_cycles = 500", "train_cycles = 20")
    spec = sweep.parse_sweep(text)
    out = {"cells": len(sweep.cells(spec))}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            t0 = time.perf_counter()
            sweep.run_sweep(spec, Path(tmp) / f"w{workers}", workers=workers, progress=False)
            out[f"wall_s_{workers}_worker"] = time.perf_counter() - t0
    out["speedup_2_over_1"] = out["wall_s_1_worker"] / out["wall_s_2_worker"]
    print(json.dumps(out, indent=1))
