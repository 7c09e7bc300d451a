"""Throughput of N robots trained in one process (wmr_sim/tasks/batched.py) against the single-robot path.

    .venv/bin/python benchmarks/bench_batched.py [REPEATS] [--mujoco-steps S] [--no-numpy]

Robot control steps per second for N = 1, 4, 16, 64 on the nominal plant (1000 steps of eq. (27); the
compiled RK4 and, unless --no-numpy, the numpy one) and on MuJoCo (S steps, default 100), and the ratio
to one VNC driving one plant (`supervised_drive`), all measured in one run, one thread: a per-core
ratio. Prints a table, then the JSON of `wmr_sim.studies.bench.run_batched`.
"""

import json
import sys

from wmr_sim.studies.bench import run_batched


def _arg(name: str, default: int) -> int:
    return int(sys.argv[sys.argv.index(name) + 1]) if name in sys.argv else default


if __name__ == "__main__":
    pos = [a for i, a in enumerate(sys.argv[1:], 1) if not a.startswith("--") and sys.argv[i - 1] != "--mujoco-steps"]
    repeats = int(pos[0]) if pos else 3
    res = run_batched(
        steps_mujoco=_arg("--mujoco-steps", 100), repeats=repeats, numpy_backend="--no-numpy" not in sys.argv
    )
    print(f"{'plant':8s} {'path':14s} {'N':>3s} {'steps/s':>12s} {'per core vs single':>19s}")
    for plant in ("nominal", "mujoco"):
        single = res[plant]["single_steps_per_s"]
        print(f"{plant:8s} {'single':14s} {1:3d} {single:12.0f} {1.0:19.2f}")
        for tag in ("batched", "batched_numpy"):
            for n, row in res[plant].get(tag, {}).items():
                print(f"{plant:8s} {tag:14s} {int(n):3d} {row['steps_per_s']:12.0f} {row['per_core_ratio']:19.2f}")
    print(json.dumps(res, indent=1))
