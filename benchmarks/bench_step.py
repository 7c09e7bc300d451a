"""The per-control-step costs of `wmr bench` with more repeats, and where the time goes.

    .venv/bin/python benchmarks/bench_step.py [REPEATS] [--profile] [--no-batched]

Prints `wmr_sim.studies.bench.run` as JSON (1000 steps per measurement, REPEATS repeats, default 15). With
--profile, also cProfile of loops (a) (the plant alone) and (c) (plant + VNC learning, the compiled step)
over 5000 control steps: the functions by their own time, in µs per control step.
"""

import cProfile
import json
import pstats
import sys

import numpy as np
from wmr_sim.controllers.nominal import NominalModel
from wmr_sim.controllers.vnc import VNC, VNCConfig

from wmr_sim.plant.mujoco_plant import Plant
from wmr_sim.studies import bench
from wmr_sim.tasks.commands import supervised_drive


def profile(steps: int = 5000, top: int = 10) -> None:
    plant = Plant()
    commands = supervised_drive()
    vnc = VNC(VNCConfig(), model=NominalModel(dt=plant.dt), rng=np.random.default_rng(0))
    loops = {
        "a_plant": lambda: bench._loop_plant(plant, steps),
        "c_plant_vnc_learning": lambda: bench._loop_vnc(plant, vnc, commands, steps),
    }
    for name, fn in loops.items():
        fn()  # warm-up
        prof = cProfile.Profile()
        prof.enable()
        fn()
        prof.disable()
        stats = pstats.Stats(prof).stats  # {(file, line, fn): (cc, nc, tottime, cumtime, callers)}
        rows = sorted(stats.items(), key=lambda kv: -kv[1][2])[:top]
        total = sum(v[2] for v in stats.values())
        print(f"\n{name}: {total / steps * 1e6:.1f} µs per control step under cProfile (which inflates Python calls)")
        for (file, line, fn_name), (_, ncalls, tottime, _, _) in rows:
            where = f"{file.split('/')[-1]}:{line}({fn_name})" if line else fn_name
            us, share = tottime / steps * 1e6, 100 * tottime / total
            print(f"  {us:8.2f} µs  {share:5.1f} %  {ncalls / steps:4.1f}/step  {where}")


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    repeats = int(args[0]) if args else 15
    print(json.dumps(bench.run(steps=1000, repeats=repeats, batched="--no-batched" not in sys.argv), indent=1))
    if "--profile" in sys.argv:
        profile()
