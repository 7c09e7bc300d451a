"""How the RL baselines' TUNED setups were chosen: .venv/bin/python benchmarks/rl_tuning.py ALGO [STEPS] [SEED]

ALGO is sac or ppo. One cumulative ladder of the changes a fair model-free baseline needs (docs/results.md), the
same for both algorithms, each rung trained for STEPS environment steps (SAC 15000, PPO 100000 by default: PPO is
on-policy and ~5× cheaper per step, so it gets ~7× the steps for a similar wall) on eq. (27) with one seed, scored
like the classic loops (`tune_velocity_baseline`) on eq. (27) only: RMS v / floor v + RMS ω / floor ω, the
mean of the last two evaluations (every STEPS/6 steps). The lowest score is `wmr_sim.envs.rl_baseline.TUNED`
(SAC) / `PPO_TUNED`. Prints a line per rung and JSON (and writes runs/<algo>_tuning.json).
"""

import dataclasses
import json
import sys
import time
from pathlib import Path

from wmr_sim.envs.rl_baseline import ALGOS, train
from wmr_sim.tasks.commands import supervised_drive
from wmr_sim.tasks.metrics import one_step_lag_floor

RUNGS = [
    ("defaults", {}),
    ("+ error observed", dict(observe_error=True)),
    ("+ bounded reward", dict(observe_error=True, reward="bounded")),
    ("+ ±20 N m", dict(observe_error=True, reward="bounded", action_scale=20.0)),
    ("+ 64x64, γ 0.9", dict(observe_error=True, reward="bounded", action_scale=20.0, net=64, gamma=0.9)),
    ("+ ±10 N m", dict(observe_error=True, reward="bounded", action_scale=10.0, net=64, gamma=0.9)),
]
ALGO_EXTRA = {"sac": {"+ 64x64, γ 0.9": dict(learning_starts=1000), "+ ±10 N m": dict(learning_starts=1000)}}
"""What a rung changes besides the shared fields, per algorithm (SAC: more random steps before learning)."""
STEPS = {"sac": 15000, "ppo": 100000}


def ladder(algo: str):
    for name, change in RUNGS:
        yield name, {**change, **ALGO_EXTRA.get(algo, {}).get(name, {})}


if __name__ == "__main__":
    if len(sys.argv) < 2 or sys.argv[1] not in ALGOS:
        sys.exit(f"usage: rl_tuning.py {{{'|'.join(ALGOS)}}} [STEPS] [SEED]")
    algo = sys.argv[1]
    steps = int(sys.argv[2]) if len(sys.argv) > 2 else STEPS[algo]
    seed = int(sys.argv[3]) if len(sys.argv) > 3 else 0
    base = ALGOS[algo][1]["defaults"]
    fv, fw = one_step_lag_floor(supervised_drive())
    rows = []
    for name, change in ladder(algo):
        setup = dataclasses.replace(base, **change)
        t0 = time.perf_counter()
        model = train(steps, setup=setup, seed=seed, eval_every=steps // 6)
        hist = model.wmr_history
        score = sum(ev / fv + ew / fw for _, _, ev, ew in hist[-2:]) / 2
        rows.append(
            dict(name=name, setup=dataclasses.asdict(setup), score=score, history=hist, wall_s=time.perf_counter() - t0)
        )
        print(
            f"{name:20s} score {score:8.2f}  last eq27 RMS v {hist[-1][2]:.4f} ω {hist[-1][3]:.4f}  "
            f"{rows[-1]['wall_s']:.0f} s",
            flush=True,
        )
    best = min(rows, key=lambda r: r["score"])
    out = {"algo": algo, "steps": steps, "seed": seed, "floors": [fv, fw], "best": best["name"], "ladder": rows}
    Path("runs").mkdir(exist_ok=True)
    Path(f"runs/{algo}_tuning.json").write_text(json.dumps(out, indent=1))
    print(json.dumps({"best": best["name"], "setup": best["setup"]}, indent=1))
