"""`wmr bench`: the per-control-step cost of the program's loops, measured in one process and one run.

(a) the MuJoCo plant alone, constant torques;
(b) plant + VNC acting, learning off;
(c) plant + VNC learning — the supervised-drive step (eq. (27));
(d) the autonomous-drive step: planner + PNC + VNC (learning) + plant.

Each is the median over `repeats` of `steps` control steps, the four interleaved repeat by repeat so a
machine whose speed drifts affects them alike; the ratios (c)/(a) and (d)/(a) are what to compare
across machines. Timings only: nothing here asserts anything.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from controllers.inverse_model import InverseModelConfig, InverseVelocityModel
from controllers.nominal import NominalModel
from controllers.planner import Planner, PlannerConfig
from controllers.pnc import PNC
from controllers.vnc import VNC, VNCConfig
from wmr_sim.commands import supervised_drive
from wmr_sim.plant import Plant


def _loop_plant(plant: Plant, steps: int) -> None:
    plant.reset()
    for _ in range(steps):
        plant.encoder_velocity()
        plant.step((1.0, 1.2))


def _loop_vnc(plant: Plant, vnc: VNC, commands: np.ndarray, steps: int) -> None:
    plant.reset()
    vnc.reset()
    for n in range(steps):
        plant.step(vnc.act(plant.encoder_velocity(), commands[n % len(commands)]))


def _loop_drive(plant: Plant, vnc: VNC, pnc: PNC, planner: Planner, steps: int) -> None:
    plant.reset()
    vnc.reset()
    pnc.reset((0.0, 0.0, 0.0))
    planner.reset()
    for _ in range(steps):
        pose = plant.odometry_pose()
        plan = planner.plan(pose)
        Rd = pnc.command(pose, plan.planned)
        plant.step(vnc.act(plant.encoder_velocity(), Rd))


def run(*, steps: int = 1000, repeats: int = 5, seed: int = 0) -> dict:
    """Measure (a)-(d); returns µs per control step for each, their ratios and a 500-cycle estimate."""
    plant = Plant()
    commands = supervised_drive()
    model = NominalModel(dt=plant.dt)
    frozen = VNC(VNCConfig(learning=False), model=model, rng=np.random.default_rng(seed))
    learning = VNC(VNCConfig(), model=model, rng=np.random.default_rng(seed))
    driving = VNC(VNCConfig(), model=model, rng=np.random.default_rng(seed))
    inverse = InverseVelocityModel(InverseModelConfig(), dt=plant.dt, rng=np.random.default_rng(seed))
    pnc = PNC(inverse)  # untrained weights: the cost is the same
    planner = Planner(np.array([[0.0, 0.0], [1000.0, 0.0]]), PlannerConfig(), dt=plant.dt)
    loops = {
        "a_plant": lambda: _loop_plant(plant, steps),
        "b_plant_vnc_acting": lambda: _loop_vnc(plant, frozen, commands, steps),
        "c_plant_vnc_learning": lambda: _loop_vnc(plant, learning, commands, steps),
        "d_autonomous_drive": lambda: _loop_drive(plant, driving, pnc, planner, steps),
    }
    for fn in loops.values():  # warm-up
        fn()
    times: dict[str, list[float]] = {k: [] for k in loops}
    for _ in range(repeats):
        for name, fn in loops.items():
            t0 = time.perf_counter()
            fn()
            times[name].append((time.perf_counter() - t0) / steps * 1e6)
    us = {k: statistics.median(v) for k, v in times.items()}
    return {
        "us_per_step": us,
        "ratio_c_over_a": us["c_plant_vnc_learning"] / us["a_plant"],
        "ratio_d_over_a": us["d_autonomous_drive"] / us["a_plant"],
        "supervised_drive_500_cycles_s": us["c_plant_vnc_learning"] * 500 * len(commands) / 1e6,
        "steps": steps,
        "repeats": repeats,
    }
