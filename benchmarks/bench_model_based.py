"""The model-based velocity loops (LQR, constrained MPC; controllers/model_based.py) on MuJoCo: eqs. (27), (28) and
the wall per control step, beside the tuned computed-torque loop and the plant alone, in one run.

Usage: .venv/bin/python benchmarks/bench_model_based.py
"""

import time

from wmr_sim.controllers.baselines import PIGains
from wmr_sim.controllers.model_based import LQRVelocityLoop, MPCSettings, MPCVelocityLoop

from wmr_sim.settings import Settings
from wmr_sim.studies.classic import classic_loop
from wmr_sim.studies.experiments import make_plant
from wmr_sim.tasks import commands as cmd
from wmr_sim.tasks.episodes import run_velocity_episode
from wmr_sim.tasks.metrics import torque_rate_rms, velocity_metrics

st = Settings()
plant = make_plant(st)
for name, make in (
    ("ct", lambda: classic_loop(st, "computed_torque", PIGains(50, 500))),
    ("lqr", LQRVelocityLoop),
    ("mpc", MPCVelocityLoop),
    ("mpc_offset_free", lambda: MPCVelocityLoop(MPCSettings(disturbance_filter=1.0))),
    ("mpc_rate2", lambda: MPCVelocityLoop(MPCSettings(torque_rate_limit=2.0))),
    ("mpc_preview", lambda: MPCVelocityLoop(MPCSettings(preview=True))),
):
    for pat in ("eq27", "eq28"):
        t = time.perf_counter()
        ep = run_velocity_episode(plant, make(), cmd.PATTERNS[pat]())
        us = (time.perf_counter() - t) / 1000 * 1e6
        m = velocity_metrics(ep)
        print(
            name,
            pat,
            f"rms v {m['rms_v']:.4f} w {m['rms_w']:.4f} settled v {m['rms_v_settled']:.4f} "
            f"w {m['rms_w_settled']:.4f} torque rate {torque_rate_rms(ep.torque):.2f} {us:.0f} us/step",
            flush=True,
        )
t = time.perf_counter()
run_velocity_episode(
    plant, type("C", (), {"reset": lambda s: None, "act": lambda s, R, Rd: (1.0, 1.0)})(), cmd.velocity_test()
)
print("plant alone", (time.perf_counter() - t) / 1000 * 1e6, "us/step")
