"""How the RL baselines' TUNED setups were chosen: .venv/bin/python benchmarks/rl_tuning.py ALGO [STEPS] [SEED]
[--page FILE.md]

ALGO is sac or ppo. One cumulative ladder of the changes a fair model-free baseline needs (docs/results.md), the
same for both algorithms, each rung trained for STEPS environment steps (SAC 15000, PPO 100000 by default: PPO is
on-policy and ~5× cheaper per step, so it gets ~7× the steps for a similar wall) on eq. (27) with one seed, scored
like the classic loops (`tune_velocity_baseline`) on eq. (27) only: RMS v / floor v + RMS ω / floor ω, the
mean of the last two evaluations (every STEPS/6 steps). The lowest score is `wmr_sim.envs.rl_baseline.TUNED`
(SAC) / `PPO_TUNED`. Prints a line per rung and JSON (and writes runs/<algo>_tuning.json); with --page, the ladder's
table (score, eq. (27) RMS v after a third, two thirds and all of the steps, training wall) as markdown, generated
from the rungs' histories.
"""

import dataclasses
import json
import sys
import time
from pathlib import Path

from _pages import finish, header, pop_page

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


def page(summ: dict, command: str, info: dict) -> str:
    """The ladder's table from the rungs' histories (steps, wall, eq. (27) RMS v, ω)."""
    steps = summ["steps"]
    marks = [steps // 3, 2 * steps // 3, steps]

    def at(hist, k):  # RMS v of the last evaluation at or before k steps
        done = [h for h in hist if h[0] <= k]
        return f"{done[-1][2]:.3f}" if done else "—"

    lines = [
        *header(f"The {summ['algo'].upper()} setup's ladder (`benchmarks/rl_tuning.py`)", command, info),
        "",
        f"Each rung adds one change to the one above and trains {steps} environment steps on eq. (27), seed "
        f"{summ['seed']}; score: RMS v/floor + RMS ω/floor on eq. (27), the mean of the last two evaluations (every "
        f"{steps // 6} steps). The lowest score is the tuned setup (**bold**). Training walls: as measured, other jobs "
        "sharing the machine at times.",
        "",
        "| setup | score | eq. (27) RMS v after "
        + " / ".join(f"{k // 1000}k" for k in marks)
        + f" steps | training wall ({steps // 1000}k steps) [s] |",
        "| --- | --- | --- | --- |",
    ]
    for r in summ["ladder"]:
        name = f"**{r['name']}**" if r["name"] == summ["best"] else r["name"]
        cells = " / ".join(at(r["history"], k) for k in marks)
        lines.append(f"| {name} | {r['score']:.2f} | {cells} | {r['wall_s']:.0f} |")
    return "\n".join(lines) + "\n"


def ladder(algo: str):
    for name, change in RUNGS:
        yield name, {**change, **ALGO_EXTRA.get(algo, {}).get(name, {})}


if __name__ == "__main__":
    from wmr_sim.io.provenance import source_state

    started, source, argv = time.time(), source_state(), sys.argv[1:]
    pos, to = pop_page(argv)
    sys.argv = [sys.argv[0], *pos]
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
    finish(Path(f"runs/{algo}_tuning"), out, argv, started, source, "rl_tuning.py", page, to)
