"""SAC as a posture controller: train on `WMR-Path-v0` (random paths), then drive the paper's test paths.

Usage: .venv/bin/python benchmarks/sac_path.py [STEPS] [SEED]   (default 30000 steps, seed 0)

The policy drives the same episodes as the PNC and the baselines (`PolicyPostureController` over the
computed-torque loop it was trained with, Kp 50/s, Ki 500/s², MuJoCo); prints one line per path and a JSON
summary. `wmr compare` runs the same as its `sac+…` path rows (`compare.sac_path_steps`).
"""

import json
import sys
import time

from wmr_sim.controllers.baselines import PIGains

from wmr_sim.envs.rl_baseline import sac_posture_controller, train_path_sac
from wmr_sim.settings import Settings
from wmr_sim.studies.classic import classic_loop
from wmr_sim.studies.experiments import make_plant, run_drive
from wmr_sim.tasks.metrics import drive_metrics

PATHS = (("cosine", None), ("right_turn", 0.0), ("right_turn", 1.1), ("decaying_sine", None))


def main(steps: int, seed: int) -> dict:
    st = Settings()
    t0 = time.perf_counter()
    model = train_path_sac(steps, seed=seed, progress=lambda n: print(f"  {n} steps, {time.perf_counter() - t0:.0f} s"))
    out = {"steps": steps, "seed": seed, "train_wall_s": model.wmr_train_wall_s}
    for name, gamma in PATHS:
        loop = classic_loop(st, "computed_torque", PIGains(50.0, 500.0))
        post = sac_posture_controller(model, dt=st.plant.dt)
        ep, path = run_drive(st, loop, None, path_name=name, posture=post, arc_gamma=gamma, plant=make_plant(st))
        m = drive_metrics(ep, path)
        key = name if gamma is None else f"{name}_gamma{gamma:g}"
        out[key] = m
        print(key, {k: round(v, 4) if isinstance(v, float) else v for k, v in m.items()}, flush=True)
    return out


if __name__ == "__main__":
    args = [int(a) for a in sys.argv[1:3]]
    print(json.dumps(main(*(args + [30000, 0][len(args) :]))))
