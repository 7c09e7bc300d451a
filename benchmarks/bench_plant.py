"""Plant speed and nominal-model fidelity.

Run: .venv/bin/python benchmarks/bench_plant.py [--steps N] [--repeats K]

Prints two JSON lines:
1. timing: control steps per second of `Plant.step` at Δ = 0.02 s (10 physics steps each) with constant
   torques, the median of K repeats of N steps (each from a fresh reset), and for comparison a bare
   `mujoco.mj_step` loop on the same model;
2. fidelity: the nominal model's one-step prediction error against the plant's encoders (RMS, and as a
   fraction of the RMS step change), friction off and on, physical and paper B.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time

import mujoco

from wmr_sim.plant.mujoco_plant import Plant, PlantConfig
from wmr_sim.studies import fidelity

FRICTION_OFF = dict(wheel_damping=0.0, wheel_frictionloss=0.0, caster_swivel_damping=0.0, caster_wheel_damping=0.0)


def time_control_steps(steps: int, repeats: int, torques=(0.5, 0.5)) -> dict:
    """Constant torques 0.5 N m a wheel: 2000 steps (40 s) end at ~2.7 m/s, four wheels on the floor."""
    plant = Plant()
    per_step = []
    for _ in range(repeats):
        plant.reset()
        t0 = time.perf_counter()
        for _ in range(steps):
            plant.step(torques)
        per_step.append((time.perf_counter() - t0) / steps)
    assert plant.warnings() == {}, plant.warnings()
    us = statistics.median(per_step) * 1e6
    # the same number of bare physics steps, no Python per-control-step work
    m, d = plant.model, plant.data
    bare = []
    for _ in range(repeats):
        plant.reset()
        d.ctrl[:] = torques
        t0 = time.perf_counter()
        mujoco.mj_step(m, d, nstep=steps * plant.n_substeps)
        bare.append((time.perf_counter() - t0) / (steps * plant.n_substeps))
    return {
        "control_steps_per_s": round(1e6 / us, 1),
        "us_per_control_step": round(us, 2),
        "mj_steps_per_s": round(1e6 / us * plant.n_substeps, 1),
        "bare_mj_steps_per_s": round(1.0 / statistics.median(bare), 1),
        "substeps_per_control_step": plant.n_substeps,
        "steps": steps,
        "repeats": repeats,
        "mujoco": mujoco.__version__,
        "python": platform.python_version(),
        "machine": platform.machine(),
    }


def one_step_errors(config: PlantConfig) -> dict:
    """The random-torque drive of tests/test_nominal.py (`wmr_sim.studies.fidelity`), as JSON-ready numbers."""
    res = fidelity.one_step_errors(config)
    step = res["physical"][1]
    out = {"rms_step_v": float(step[0]), "rms_step_w": float(step[1])}
    for c, (e, _) in res.items():
        out[c] = {
            "rms_err_v": float(e[0]),
            "rms_err_w": float(e[1]),
            "err_over_step_v": round(float(e[0] / step[0]), 4),
            "err_over_step_w": round(float(e[1] / step[1]), 4),
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print(json.dumps(time_control_steps(args.steps, args.repeats)))
    print(
        json.dumps(
            {
                "one_step_prediction": {
                    "friction_off": one_step_errors(PlantConfig(**FRICTION_OFF)),
                    "friction_on": one_step_errors(PlantConfig()),
                }
            }
        )
    )


if __name__ == "__main__":
    main()
