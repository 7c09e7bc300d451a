"""The per-control-step costs of `wmr bench` with more repeats: .venv/bin/python benchmarks/bench_step.py [REPEATS]"""

import json
import sys

from wmr_sim.bench import run

if __name__ == "__main__":
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 15
    print(json.dumps(run(steps=1000, repeats=repeats), indent=1))
