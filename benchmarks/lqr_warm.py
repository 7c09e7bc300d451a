"""LQR per-step cost: the DARE solved from scratch (Schur, `scipy.linalg.solve_discrete_are`) against Newton–Kleinman
from the previous step's gain (`controllers.model_based.lqr_gain(start=...)`), interleaved in one run, on an eq. (28)
episode of the nominal plant; and the largest difference of the torques. `python benchmarks/lqr_warm.py`."""

import time

import numpy as np
from wmr_sim.controllers import model_based

from wmr_sim.tasks import commands as cmd
from wmr_sim.tasks.episodes import run_velocity_episode
from wmr_sim.tasks.nominal_plant import NominalPlant


class _Cold(model_based.LQRVelocityLoop):
    def gain(self, R, *, linearised=None):
        self._K = None  # every step from scratch, as before
        return super().gain(R, linearised=linearised)


def episode(loop):
    t0 = time.perf_counter()
    ep = run_velocity_episode(NominalPlant(), loop, cmd.velocity_test(), feedback="truth")
    return (time.perf_counter() - t0) / len(ep.torque), ep.torque


episode(model_based.LQRVelocityLoop())  # compile
times = {"cold": [], "warm": []}
for _ in range(3):
    for name, cls in (("cold", _Cold), ("warm", model_based.LQRVelocityLoop)):
        dt, tq = episode(cls())
        times[name].append(dt)
        torques = {**locals().get("torques", {}), name: tq}
cold, warm = np.median(times["cold"]), np.median(times["warm"])
print(f"per step (episode, plant included): cold {cold * 1e6:.0f} µs, warm {warm * 1e6:.0f} µs: {cold / warm:.1f}×")
print(f"max |torque difference| {np.max(np.abs(torques['cold'] - torques['warm'])):.2e} N m")

# the metrics `wmr compare` reports for the LQR, on the MuJoCo plant
from wmr_sim.settings import build  # noqa: E402
from wmr_sim.studies.experiments import make_plant  # noqa: E402
from wmr_sim.tasks.rows import velocity_row  # noqa: E402

s = build({})
for pattern in ("eq27", "eq28"):
    rows = {
        name: velocity_row(make_plant(s), cls(), cmd.PATTERNS[pattern](), "encoder")
        for name, cls in (("cold", _Cold), ("warm", model_based.LQRVelocityLoop))
    }
    worst = max(abs(rows["cold"][k] - rows["warm"][k]) / max(abs(rows["cold"][k]), 1e-300) for k in rows["cold"])
    print(f"{pattern} (MuJoCo): rms_v {rows['warm']['rms_v']:.6g}, largest relative metric difference {worst:.1e}")


# the MPC's terminal weight (the Riccati P at each operating point) the same way
class _ColdMPC(model_based.MPCVelocityLoop):
    def qp(self, R, R_d):
        self._K = None
        return super().qp(R, R_d)


for pattern in ("eq27", "eq28"):
    rows, walls = {}, {}
    for name, cls in (("cold", _ColdMPC), ("warm", model_based.MPCVelocityLoop)):
        t0 = time.perf_counter()
        rows[name] = velocity_row(make_plant(s), cls(), cmd.PATTERNS[pattern](), "encoder")
        walls[name] = time.perf_counter() - t0
    worst = max(abs(rows["cold"][k] - rows["warm"][k]) / max(abs(rows["cold"][k]), 1e-300) for k in rows["cold"])
    print(
        f"MPC {pattern} (MuJoCo): rms_v {rows['warm']['rms_v']:.6g}, largest relative metric difference {worst:.1e}; "
        f"episode {walls['cold']:.2f} s → {walls['warm']:.2f} s"
    )
