"""What a mismatch costs the plant's control step, and what the mismatch route costs a plant without one.

    .venv/bin/python benchmarks/bench_mismatch.py [--repeats N] [--base CHECKOUT]

Side by side in one run (interleaved repeats, medians; ratios, as machine speed drifts 2-3x): `Plant.step` with
no mismatch, then with each built-in mismatch of `wmr_sim.catalogue.MISMATCHES`, each as a ratio to the first.
``--base CHECKOUT`` (a `git worktree` of an earlier commit, with its own `wmr_sim` importable from it) also times
that checkout's plant without mismatches in a child process between each of our repeats: the ratio new / base is
what the mismatch route costs a default run (it should stay within 3 %).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

STEPS = 2000
CHILD = """
import sys, time
from wmr_sim.plant.mujoco_plant import Plant
p = Plant()
for _ in range(200):
    p.step((1.0, 0.8))
t = time.perf_counter()
for i in range({steps}):
    p.step((1.0 + 0.001 * (i % 7), 0.8))
print((time.perf_counter() - t) / {steps} * 1e6)
"""


def _time(plant, steps: int = STEPS) -> float:
    """µs per control step over `steps` steps of a gently varying command (after 200 to warm up)."""
    for _ in range(200):
        plant.step((1.0, 0.8))
    t = time.perf_counter()
    for i in range(steps):
        plant.step((1.0 + 0.001 * (i % 7), 0.8))
    return (time.perf_counter() - t) / steps * 1e6


def _child(root: Path) -> float:
    env = {**os.environ, "PYTHONPATH": str(root)}
    out = subprocess.run(
        [sys.executable, "-c", CHILD.format(steps=STEPS)], cwd=root, env=env, capture_output=True, text=True, check=True
    )
    return float(out.stdout.strip().splitlines()[-1])


def run(repeats: int = 5, base: Path | None = None) -> dict:
    from wmr_sim.catalogue import MISMATCHES
    from wmr_sim.catalogue.build import make_plant
    from wmr_sim.plant.mujoco_plant import Plant
    from wmr_sim.settings import build

    opts = {"delay": {"steps": 1}, "terrain": {"kind": "bumps"}}
    plants = {"none": Plant()}
    for m in MISMATCHES:
        plants[m.name] = make_plant(
            build({"plant": {"mismatches": [m.name]}, "mismatches": {m.name: opts.get(m.name, {})}})
        )
    times: dict[str, list[float]] = {k: [] for k in plants}
    own, theirs = [], []
    for _ in range(repeats):
        for name, p in plants.items():
            p.reset()
            times[name].append(_time(p))
        if base is not None:
            own.append(_child(Path.cwd()))
            theirs.append(_child(base))
    med = {k: statistics.median(v) for k, v in times.items()}
    out = {
        "us_per_step_no_mismatch": round(med["none"], 2),
        "ratio_to_no_mismatch": {k: round(v / med["none"], 3) for k, v in med.items() if k != "none"},
        "repeats": repeats,
        "steps": STEPS,
    }
    if base is not None:
        out["base"] = str(base)
        out["us_per_step_new_vs_base"] = [round(statistics.median(own), 2), round(statistics.median(theirs), 2)]
        out["ratio_new_over_base"] = round(statistics.median([a / b for a, b in zip(own, theirs, strict=True)]), 4)
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--base", type=Path, default=None, help="a checkout of an earlier commit to compare against")
    a = ap.parse_args()
    print(json.dumps(run(a.repeats, a.base), indent=1))
