"""The model-based velocity loops (LQR, constrained MPC; controllers/model_based.py) on MuJoCo: eqs. (27), (28) and
the wall per control step, beside the tuned computed-torque loop and the plant alone, in one run.

Usage: .venv/bin/python benchmarks/bench_model_based.py [--out DIR] [--page FILE.md]

Each loop (`LOOPS`: the tuned computed torque, the LQR with integral action, the MPC at its chosen weights, and three
MPC settings beside them — offset-free with α = 1, the torque rate bounded to 2 N m per step, the commands known
ahead) drives eq. (27) and eq. (28) once on the nominal MuJoCo plant; the wall of each episode over its steps is the
µs per control step of plant and loop together (after a short warm-up episode, which compiles or loads the loop's
kernels), beside the plant alone with a constant torque in the same run. The
summary (`--out`/summary.json) and the table (`--page`, markdown) are made from these episodes.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from _pages import finish, header

LOOPS = {
    "ct": "computed torque (tuned: Kp 50/s, Ki 500/s²)",
    "lqr": "LQR + integral",
    "mpc": "MPC",
    "mpc_offset_free": "MPC, offset-free α = 1",
    "mpc_rate2": "MPC, torque rate ≤ 2 N m/step",
    "mpc_preview": "MPC with preview (the commands known ahead)",
}
"""Loop → its row's label."""
PATTERNS = ("eq27", "eq28")


def _make(name: str, st):
    from wmr_sim.controllers.baselines import PIGains
    from wmr_sim.controllers.model_based import LQRVelocityLoop, MPCSettings, MPCVelocityLoop

    from wmr_sim.catalogue.build import classic_loop

    return {
        "ct": lambda: classic_loop(st, "computed_torque", PIGains(50, 500)),
        "lqr": LQRVelocityLoop,
        "mpc": MPCVelocityLoop,
        "mpc_offset_free": lambda: MPCVelocityLoop(MPCSettings(disturbance_filter=1.0)),
        "mpc_rate2": lambda: MPCVelocityLoop(MPCSettings(torque_rate_limit=2.0)),
        "mpc_preview": lambda: MPCVelocityLoop(MPCSettings(preview=True)),
    }[name]()


class _Constant:
    """A velocity loop that asks 1 N m of each wheel: the plant's own cost per step."""

    def reset(self) -> None:
        pass

    def act(self, R, Rd):
        return (1.0, 1.0)


def measure() -> dict:
    """Every loop on eqs. (27) and (28), and the plant alone: metrics and µs per control step."""
    from wmr_sim.settings import Settings
    from wmr_sim.studies.experiments import make_plant
    from wmr_sim.tasks import commands as cmd
    from wmr_sim.tasks.episodes import run_velocity_episode
    from wmr_sim.tasks.metrics import torque_rate_rms, velocity_metrics

    st = Settings()
    plant = make_plant(st)
    out: dict = {"loops": {}}
    for name in LOOPS:
        out["loops"][name] = {}
        run_velocity_episode(plant, _make(name, st), cmd.velocity_test()[:50])  # compile or load its kernels first
        for pat in PATTERNS:
            commands = cmd.PATTERNS[pat]()
            t = time.perf_counter()
            ep = run_velocity_episode(plant, _make(name, st), commands)
            us = (time.perf_counter() - t) / len(commands) * 1e6
            m = velocity_metrics(ep)
            row = {k: float(m[k]) for k in ("rms_v", "rms_w", "rms_v_settled", "rms_w_settled")}
            out["loops"][name][pat] = {**row, "torque_rate": float(torque_rate_rms(ep.torque)), "us_per_step": us}
            print(name, pat, {k: round(v, 4) for k, v in out["loops"][name][pat].items()}, file=sys.stderr, flush=True)
    commands = cmd.velocity_test()
    t = time.perf_counter()
    run_velocity_episode(plant, _Constant(), commands)
    out["plant_alone_us_per_step"] = (time.perf_counter() - t) / len(commands) * 1e6
    return out


def page(summ: dict, command: str, info: dict) -> str:
    lines = [
        *header("The model-based velocity loops on MuJoCo (`benchmarks/bench_model_based.py`)", command, info),
        "",
        "Each loop drives eq. (27) and eq. (28) once on the nominal MuJoCo plant (settled: eq. (28) without the 20",
        "steps after each jump). µs per step: the episode's wall over its steps, plant and loop together, in one",
        f"run; the plant alone took {summ['plant_alone_us_per_step']:.0f} µs per step in it. Timings are this",
        "machine's at that time: compare them within the page.",
        "",
        "| loop | eq. (27) RMS v / ω | eq. (28) RMS v / ω | eq. (28) settled v / ω | eq. (28) torque rate "
        "[N m/step] | µs per step (eq. (27), eq. (28)) |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for name, label in LOOPS.items():
        a, b = summ["loops"][name]["eq27"], summ["loops"][name]["eq28"]
        lines.append(
            f"| {label} (`{name}`) | {a['rms_v']:.4f} / {a['rms_w']:.4f} | {b['rms_v']:.4f} / {b['rms_w']:.4f} "
            f"| {b['rms_v_settled']:.4f} / {b['rms_w_settled']:.4f} | {b['torque_rate']:.2f} "
            f"| {a['us_per_step']:.0f}, {b['us_per_step']:.0f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str]) -> dict:
    from wmr_sim.io.provenance import source_state

    started, source = time.time(), source_state()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/bench-model-based")
    ap.add_argument("--page", default=None, help="write the table here too (markdown)")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    summ = measure()
    finish(out, summ, argv, started, source, "bench_model_based.py", page, a.page)
    return summ


if __name__ == "__main__":
    main(sys.argv[1:])
