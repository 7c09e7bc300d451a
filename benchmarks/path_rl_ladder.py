"""Model-free path agents (SAC, PPO) on `WMR-Path-v0`, rung by rung: train on random paths, drive the paper's paths.

Usage: .venv/bin/python benchmarks/path_rl_ladder.py [--algos ppo,sac] [--rungs first,plan,path] [--steps N]
       [--seeds 0-2] [--out DIR] [--page FILE.md]

The rungs (`RUNGS`): the first is what `wmr compare` trained before (the PNC's planned displacements, progress less
cross-track); "plan" and "path" each add one choice of the environment (`wmr_sim.envs.gym_path`); on "path", the next
three try a shorter horizon (γ 0.9), less initial exploration noise (log σ₀ = −1), and both; "select" keeps, of the
policies every 20k steps, the one that drives three validation paths best (`rl_baseline.train_path`); from "select",
"calm" lowers the learning rate, "track" subtracts the cross-track error from the reward ("plan_track") and "near"
adds its complement instead ("plan_near"), and "choose" picks among twice as many policies (every 10k steps) on eight
validation paths, and "residual" makes the action a correction of the planned step's command (`gym_path.ACTIONS`);
"residual_fine" explores with a smaller correction (log σ₀ −2.5) and "residual_choose" chooses among its policies as
"choose" does.
Every agent,
after `--steps` environment steps on random paths (none of the test paths), drives eq. (29), eq. (30) and the right
turn with and without arc-line smoothing as a posture controller (`PolicyPostureController`) over the computed-torque
loop it trained with (Kp 50/s, Ki 500/s², MuJoCo), as the PNC and the baselines do. Each algorithm × rung × seed is
one job (its JSON in `--out`, reused when the command is run again with the same setup); the table (`--page`,
markdown) is made from the jobs' files: per rung, the seeds whose every drive reached its end, the eq. (30) RMS cross-
track, the right-turn overshoot (the worse of the two smoothings) and eq. (29)'s RMS cross-track (mean [min, max] over
seeds), the training wall time, and for how many seeds the targets hold (every drive ends, eq. (30) ≤ 0.01 m,
overshoot ≤ 0.1 m).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

from _pages import finish, header

_SELECT = {"reward": "plan", "observation": "path", "gamma": 0.9, "log_std_init": -1.0, "validate_every": 20000}
_CHOOSE = {"validate_every": 10000, "validation_paths": 8}
RUNGS = {
    "first": {},
    "plan": {"reward": "plan"},
    "path": {"reward": "plan", "observation": "path"},
    "horizon": {"reward": "plan", "observation": "path", "gamma": 0.9},
    "explore": {"reward": "plan", "observation": "path", "log_std_init": -1.0},
    "both": {"reward": "plan", "observation": "path", "gamma": 0.9, "log_std_init": -1.0},
    "select": _SELECT,
    "calm": {**_SELECT, "learning_rate": 1e-4},
    "track": {**_SELECT, "reward": "plan_track"},
    "choose": {**_SELECT, **_CHOOSE},
    "residual": {**_SELECT, "action": "residual"},
    "residual_fine": {**_SELECT, "action": "residual", "log_std_init": -2.5},
    "residual_choose": {**_SELECT, **_CHOOSE, "action": "residual", "log_std_init": -2.5},
    "near": {**_SELECT, "reward": "plan_near"},
}
"""Rung → the `PathSetup` fields it sets (cumulative up to "select"; "calm", "track", "near", "choose" and "residual"
each change one thing of it; "residual_fine" explores less than "residual", "residual_choose" chooses as "choose")."""
DRIVES = (("eq29", "cosine", None), ("eq30", "decaying_sine", None), ("right_turn", "right_turn", 0.0))
TARGETS = {"eq30_rms_cross_track_m": 0.01, "right_turn_overshoot_m": 0.1}


def plan_policy(obs):
    """No learning: command the planned step's speed and turn (`gym_path.planned_command`) — what a policy that has
    learnt to drive the plan would answer, for scale."""
    from wmr_sim.envs.gym_path import planned_command

    return planned_command(obs)


def drives(model, dt_settings=None) -> dict:
    """The agent's drives of the paper's paths (the right turn with and without arc-line): per drive, whether it
    reached the end, the RMS cross-track and the overshoot [m]. `model` None: `plan_policy`."""
    from wmr_sim.controllers.baselines import PIGains

    from wmr_sim.catalogue.build import classic_loop
    from wmr_sim.envs.gym_path import PolicyPostureController
    from wmr_sim.envs.rl_baseline import path_posture_controller
    from wmr_sim.settings import Settings
    from wmr_sim.studies.experiments import make_plant, run_drive
    from wmr_sim.studies.reproduce import ARC_GAMMA
    from wmr_sim.tasks.rows import drive_row

    st = dt_settings or Settings()
    out = {}
    for key, name, gamma in (*DRIVES, ("right_turn_arc_line", "right_turn", ARC_GAMMA)):
        loop = classic_loop(st, "computed_torque", PIGains(50.0, 500.0))
        if model is None:
            post = PolicyPostureController(plan_policy, dt=st.plant.dt)
        else:
            post = path_posture_controller(model, dt=st.plant.dt)
        ep, path = run_drive(st, loop, None, path_name=name, posture=post, arc_gamma=gamma, plant=make_plant(st))
        row = drive_row(ep, path)
        out[key] = {
            "reached_end": bool(row["reached_end"]),
            "rms_cross_track_m": float(row["rms_cross_track_m"]),
            "overshoot_m": float(row.get("overshoot_m", math.nan)),
            "failure": ep.failure,
        }
    return out


def job(task: dict) -> dict:
    """Train one algorithm × rung × seed and drive the paths (a process-pool task); a finished job is read back."""
    from wmr_sim.envs.rl_baseline import PathSetup, train_path
    from wmr_sim.io import runs

    f = Path(task["file"])
    setup = PathSetup(algo=task["algo"], **RUNGS[task["rung"]])
    if f.is_file():
        done = json.loads(f.read_text())
        if _stored_setup(done) == setup:
            return done  # the same setup: read back (a rung redefined since trains again)
    t0 = time.perf_counter()
    model = train_path(task["steps"], setup=setup, seed=task["seed"])
    result = {
        **{k: task[k] for k in ("algo", "rung", "seed", "steps")},
        "setup": dataclasses.asdict(setup),
        "train_wall_s": model.wmr_train_wall_s,
        "validation": model.wmr_validation,
        "chosen_at": getattr(model, "wmr_chosen_at", task["steps"]),
        "drives": drives(model),
    }
    result["wall_s"] = time.perf_counter() - t0
    runs.write_json(f, result)
    return result


def _stored_setup(done: dict):
    """The `PathSetup` a job ran (a field added since takes its default, which is what the job ran with)."""
    from wmr_sim.envs.rl_baseline import PathSetup

    stored = {k: v for k, v in done.get("setup", {}).items() if k in PathSetup.__dataclass_fields__}
    return PathSetup(**stored)


def _ct(drives_: dict, key: str) -> float:
    return drives_[key]["rms_cross_track_m"] if drives_[key]["reached_end"] else math.nan


def summary(results: list[dict]) -> dict:
    """Per (algo, rung, steps): the seeds, how many ended every drive, and each measure over seeds."""
    groups: dict = {}
    for r in results:
        groups.setdefault((r["algo"], r["rung"], r["steps"]), []).append(r)
    out = {}
    for (algo, rung, steps), rs in groups.items():
        rs = sorted(rs, key=lambda r: r["seed"])
        d = [r["drives"] for r in rs]
        meas = {
            "eq30_rms_cross_track_m": [_ct(x, "eq30") for x in d],
            "right_turn_overshoot_m": [
                max(x["right_turn"]["overshoot_m"], x["right_turn_arc_line"]["overshoot_m"])
                if x["right_turn"]["reached_end"] and x["right_turn_arc_line"]["reached_end"]
                else math.nan
                for x in d
            ],
            "eq29_rms_cross_track_m": [_ct(x, "eq29") for x in d],
            "train_wall_s": [r["train_wall_s"] for r in rs],
        }
        kept = [r.get("chosen_at", r["steps"]) for r in rs]
        all_end = [all(v["reached_end"] for v in x.values()) for x in d]
        met = [e and all(meas[k][i] <= lim for k, lim in TARGETS.items()) for i, e in enumerate(all_end)]
        out[f"{algo}.{rung}.{steps}"] = {
            "algo": algo,
            "rung": rung,
            "steps": rs[0]["steps"],
            "seeds": [r["seed"] for r in rs],
            "all_drives_ended": sum(all_end),
            "targets_met": sum(met),
            "kept_at": kept,
            **meas,
        }
    return out


def _cell(values: list[float], digits: int = 4) -> str:
    ok = [v for v in values if math.isfinite(v)]
    if not ok:
        return "—"
    mean = sum(ok) / len(ok)
    more = f" ({len(ok)} of {len(values)})" if len(ok) < len(values) else ""
    return f"{mean:.{digits}f} [{min(ok):.{digits}f}, {max(ok):.{digits}f}]{more}"


def page(summ: dict, command: str, info: dict) -> str:
    used = [k for k in dict.fromkeys(x["rung"] for x in summ.values()) if k in RUNGS]
    lines = [
        *header("Model-free path agents, rung by rung (`benchmarks/path_rl_ladder.py`)", command, info),
        "",
        "Each agent trains on random paths of `WMR-Path-v0` (none of",
        "the test paths), then drives eq. (29), eq. (30) and the right turn (without and with arc-line smoothing) as a",
        "posture controller over the computed-torque loop it trained with, on MuJoCo. The rungs",
        f"(`RUNGS`: {', '.join(f'{k} {RUNGS[k]}' for k in used)}). Mean [min, max] over the seeds whose drive",
        "ended; targets: every drive ends, eq. (30) RMS cross-track ≤ 0.01 m, right-turn overshoot ≤ 0.1 m (the worse",
        "of the two smoothings). Policy kept at: the steps of the policy that drove (with `validate_every`, the best",
        "on the validation paths; per seed). Training wall: as measured, other jobs sharing the machine at times. The",
        "last row learns nothing: it commands the planned step's speed and turn (`plan_policy`), for scale.",
        "",
        "| agent | rung | steps | seeds | all drives ended | targets met | eq. (30) RMS cross-track [m] "
        "| right-turn overshoot [m] | eq. (29) RMS cross-track [m] | policy kept at | training wall [s] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for s in summ.values():
        n = len(s["seeds"])
        lines.append(
            f"| {s['algo']} | {s['rung']} | {s['steps']} | {n} | {s['all_drives_ended']}/{n} | {s['targets_met']}/{n} "
            f"| {_cell(s['eq30_rms_cross_track_m'])} | {_cell(s['right_turn_overshoot_m'])} "
            f"| {_cell(s['eq29_rms_cross_track_m'])} | {', '.join(f'{k // 1000}k' for k in s['kept_at'])} "
            f"| {_cell(s['train_wall_s'], 0)} |"
        )
    return "\n".join(lines) + "\n"


def _seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


def main(argv: list[str]) -> dict:
    from wmr_sim.io.pool import run_tasks
    from wmr_sim.io.provenance import source_state

    started, source = time.time(), source_state()

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algos", default="ppo,sac")
    ap.add_argument("--rungs", default=",".join(RUNGS))
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--seeds", default="0-2")
    ap.add_argument("--out", default="runs/path-rl-ladder")
    ap.add_argument("--page", default=None, help="write the table here too (markdown)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--include",
        action="append",
        default=[],
        metavar="DIR",
        help="also tabulate the finished jobs of this earlier --out (repeatable; nothing is trained for them)",
    )
    a = ap.parse_args(argv)
    for r in a.rungs.split(","):
        if r not in RUNGS:
            ap.error(f"--rungs: unknown rung {r!r}; choose from {list(RUNGS)}")
    for algo in a.algos.split(","):
        if algo not in ("ppo", "sac"):
            ap.error(f"--algos: unknown algorithm {algo!r}; choose from ppo, sac")
    if not 1 <= a.steps <= 100_000_000:
        ap.error(f"--steps must be in [1, 100000000], got {a.steps}")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    tasks = [
        {
            "algo": algo,
            "rung": rung,
            "seed": seed,
            "steps": a.steps,
            "file": str(out / f"{algo}-{rung}-{a.steps}-seed{seed}.json"),
        }
        for algo in a.algos.split(",")
        for rung in a.rungs.split(",")
        for seed in _seeds(a.seeds)
    ]
    results: list[dict] = []

    def done(r: dict) -> str:
        results.append(r)
        ended = sum(v["reached_end"] for v in r["drives"].values())
        return (
            f"{r['algo']} {r['rung']} seed {r['seed']}: {ended}/4 drives ended, eq30 "
            f"{r['drives']['eq30']['rms_cross_track_m']:.4f} m, right turn overshoot "
            f"{r['drives']['right_turn']['overshoot_m']:.3f} m ({r['train_wall_s']:.0f} s training)"
        )

    run_tasks(job, tasks, a.workers, done, tag="path-rl-ladder")
    mine = {Path(t["file"]).resolve() for t in tasks}
    for d in a.include:
        if not Path(d).is_dir():
            ap.error(f"--include: {d!r} is not a directory")
        for f in sorted(Path(d).glob("*-seed*.json")):
            if f.resolve() not in mine:
                results.append(json.loads(f.read_text()))
    results.sort(key=lambda r: (r["algo"], list(RUNGS).index(r["rung"]) if r["rung"] in RUNGS else 99, r["steps"]))
    scripted = {"algo": "none (plan_policy)", "rung": "—", "seed": 0, "steps": 0, "train_wall_s": 0.0}
    results.append({**scripted, "drives": drives(None)})
    summ = summary(results)
    finish(out, summ, argv, started, source, "path_rl_ladder.py", page, a.page)
    return summ


if __name__ == "__main__":
    main(sys.argv[1:])
