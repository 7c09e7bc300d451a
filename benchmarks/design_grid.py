"""How each adaptive-critic design's learning rates were chosen:
.venv/bin/python benchmarks/design_grid.py [CYCLES] [DESIGN,...] [SEED,...] [WORKERS] [--page FILE.md]

For each design of `controllers.adp` (DHP included, by the same rule), a grid of the action rate
α ∈ {1e-4, 1e-3, 0.01, 0.1, 0.3, 0.8} × the critic rate β ∈ {0.001, 0.01, 0.1}, everything else at the defaults
(ADHDP and IDHP with a 1 N m excitation, `VNCConfig.excitation`: without it IDHP cannot identify G from a random
initial action). Each point trains every seed (default 0, 1, 2) for CYCLES (100) eq. (27) cycles on MuJoCo, as
`wmr train` does; a seed's score is the mean eq. (27) RMS v/floor + RMS ω/floor of its last 10 cycles.

The rule: the point with the lowest mean score among those where **no seed diverged**; if every point lost a
seed, the fewest divergences, then the lowest mean over the seeds that survived. (One seed was the first rule,
and it chose rates at which DHP and IDHP lost seeds in their first cycle over ten seeds: a point must survive
several initial weight draws to be chosen.) The choice per design is `controllers.adp.TUNED` (HDP's and ADHDP's
entries there now add the quadratic critic features and, for ADHDP, a warm-up: the grid is of the plain critics).
Prints a line per point and keeps each finished one (runs/design_grid_<designs>/points/: a stopped grid, run again,
trains only the points it had not finished); writes runs/design_grid_<designs>.json (and
runs/design_grid_<designs>/summary.json); with --page, the table per design (the choice, its score, the score at
DHP's defaults, the points that lost a seed) as markdown, generated from the points.
"""

import json
import sys
import time
from pathlib import Path

import numpy as np
from _pages import finish, header, pop_page

ALPHA = (1e-4, 1e-3, 0.01, 0.1, 0.3, 0.8)
BETA = (0.001, 0.01, 0.1)
EXCITATION = {"adhdp": 1.0, "idhp": 1.0}


def run_point(task: dict) -> dict:
    """Train one (design, α, β, seed) for `cycles` cycles; its score (inf: diverged)."""
    from wmr_sim.controllers.nominal import NominalModel
    from wmr_sim.controllers.vnc import DivergenceError, VNCConfig, make_vnc

    from wmr_sim.settings import Settings
    from wmr_sim.studies.experiments import make_plant
    from wmr_sim.tasks import commands as cmd
    from wmr_sim.tasks.episodes import PlantFault, run_velocity_episode
    from wmr_sim.tasks.metrics import one_step_lag_floor

    eq27 = cmd.supervised_drive()
    fv, fw = one_step_lag_floor(eq27)
    d = task["design"]
    cfg = VNCConfig(design=d, alpha=task["alpha"], beta=task["beta"], excitation=EXCITATION.get(d, 0.0))
    plant = make_plant(Settings())
    vnc = make_vnc(cfg, model=NominalModel(dt=plant.dt), rng=np.random.default_rng(task["seed"]))
    scores, t0 = [], time.perf_counter()
    try:
        for _ in range(task["cycles"]):
            ev, ew = run_velocity_episode(plant, vnc, eq27).rms
            scores.append(ev / fv + ew / fw if np.isfinite(ev + ew) else float("inf"))
        score = float(np.mean(scores[-10:]))
    except (DivergenceError, PlantFault):
        score = float("inf")
    return dict(task, score=score, cycles_run=len(scores), wall_s=time.perf_counter() - t0)


def choose(points: list[dict]) -> dict:
    """The rule of the module docstring over one design's points (each with `scores` per seed)."""

    def key(p):
        fin = [s for s in p["scores"] if np.isfinite(s)]
        return (len(p["scores"]) - len(fin), float(np.mean(fin)) if fin else float("inf"))

    return min(points, key=key)


def page(summ: dict, command: str, info: dict) -> str:
    """The table of the docstring, per design, from the points of one run."""

    def cell(p: dict) -> str:
        n = len(p["seeds"])
        if p["diverged"] == n:
            return "diverged"
        lost = f", {p['diverged']} of {n} seeds diverged" if p["diverged"] else ""
        return f"{p['mean_score']:.2f}{lost}"

    lines = [
        *header("How each design's rates were chosen (`benchmarks/design_grid.py`)", command, info),
        "",
        f"α ∈ {{{', '.join(f'{a:g}' for a in ALPHA)}}} × β ∈ {{{', '.join(f'{b:g}' for b in BETA)}}}, "
        f"{summ['cycles']} eq. (27) cycles on MuJoCo per point and seed (seeds {', '.join(map(str, summ['seeds']))}); "
        "score: RMS v/floor + RMS ω/floor over the last 10 cycles, mean over the seeds that did not diverge. Chosen:",
        "the lowest mean score among the points where no seed diverged (else the fewest divergences). ADHDP and IDHP",
        "with a 1 N m excitation; every design with the plain critic (HDP's and ADHDP's `TUNED` entries add features).",
        "",
        "| design | chosen α, β | mean score | at DHP's defaults (α 0.8, β 0.01) | grid points that lost a seed |",
        "| --- | --- | --- | --- | --- |",
    ]
    for d, b in summ["best"].items():
        pts = [p for p in summ["points"] if p["design"] == d]
        default = next((p for p in pts if (p["alpha"], p["beta"]) == (0.8, 0.01)), None)
        lost = sum(p["diverged"] > 0 for p in pts)
        lines.append(
            f"| {d} | {b['alpha']:g}, {b['beta']:g} | {cell(b)} | {cell(default) if default else '—'} "
            f"| {lost} / {len(pts)} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    from wmr_sim.controllers.vnc import DESIGNS

    from wmr_sim.io.pool import run_tasks
    from wmr_sim.io.provenance import source_state

    started, source = time.time(), source_state()
    argv = sys.argv[1:]
    pos, to = pop_page(argv)
    sys.argv = [sys.argv[0], *pos]
    cycles = int(sys.argv[1]) if len(sys.argv) > 1 else 100
    designs = sys.argv[2].split(",") if len(sys.argv) > 2 else DESIGNS
    seeds = [int(s) for s in sys.argv[3].split(",")] if len(sys.argv) > 3 else [0, 1, 2]
    workers = int(sys.argv[4]) if len(sys.argv) > 4 else 2
    tasks = [
        dict(design=d, alpha=a, beta=b, seed=s, cycles=cycles)
        for d in designs
        for a in ALPHA
        for b in BETA
        for s in seeds
    ]
    # each finished point is kept as it ends, so a stopped grid reruns only what it had not finished
    kept = Path(f"runs/design_grid_{'_'.join(designs)}") / "points"
    kept.mkdir(parents=True, exist_ok=True)

    def point_file(t: dict) -> Path:
        return kept / f"{t['design']}_a{t['alpha']:g}_b{t['beta']:g}_s{t['seed']}_c{t['cycles']}.json"

    results: list[dict] = [json.loads(point_file(t).read_text()) for t in tasks if point_file(t).is_file()]
    todo = [t for t in tasks if not point_file(t).is_file()]
    if results:
        print(f"grid: {len(results)} of {len(tasks)} points kept from an earlier run", file=sys.stderr)

    def done(r: dict) -> str:
        results.append(r)
        tmp = point_file(r).with_suffix(".tmp")
        tmp.write_text(json.dumps(r))
        tmp.replace(point_file(r))
        return f"{r['design']:6s} α {r['alpha']:<6g} β {r['beta']:<6g} seed {r['seed']} score {r['score']:9.2f}"

    if todo:
        run_tasks(run_point, todo, workers, done, tag="grid")
    points = []
    for d in designs:
        for a in ALPHA:
            for b in BETA:
                rs = sorted(
                    (r for r in results if (r["design"], r["alpha"], r["beta"]) == (d, a, b)), key=lambda r: r["seed"]
                )
                fin = [r["score"] for r in rs if np.isfinite(r["score"])]
                points.append(
                    dict(
                        design=d,
                        alpha=a,
                        beta=b,
                        seeds=[r["seed"] for r in rs],
                        scores=[r["score"] for r in rs],
                        diverged=len(rs) - len(fin),
                        mean_score=float(np.mean(fin)) if fin else float("inf"),
                    )
                )
    best = {d: choose([p for p in points if p["design"] == d]) for d in designs}
    Path("runs").mkdir(exist_ok=True)
    out = Path(f"runs/design_grid_{'_'.join(designs)}.json")
    out.write_text(json.dumps({"cycles": cycles, "seeds": seeds, "points": points, "best": best}, indent=1))
    for p in points:
        print(
            f"{p['design']:6s} α {p['alpha']:<6g} β {p['beta']:<6g} diverged {p['diverged']}/{len(p['seeds'])} "
            f"mean score {p['mean_score']:9.2f}"
        )
    for d, b in best.items():
        print(
            f"best {d}: α {b['alpha']:g}, β {b['beta']:g}, diverged {b['diverged']}/{len(b['seeds'])}, "
            f"mean score {b['mean_score']:.2f}"
        )
    print(f"wrote {out}")
    summ = {"cycles": cycles, "seeds": seeds, "points": points, "best": best}
    finish(out.with_suffix(""), summ, argv, started, source, "design_grid.py", page, to)


if __name__ == "__main__":
    main()
