"""The golden runs of the paper's DHP (however the adaptive-critic core is rewritten, DHP stays bit for bit).

Four runs, each the torques of every step and the weights at the end:
- ``nominal_eq27``: 4 cycles of eq. (27) on the nominal plant (seed 0, learning on);
- ``mujoco``: 300 steps of eq. (27) on the MuJoCo plant with encoder feedback (seed 1);
- ``saturated``: eq. (28) with the motors limited to 6 N m, so the request saturates and the no-push-past-the-limit
  rule of eq. (14) acts (nominal plant, seed 2);
- ``batch``: `wmr_sim.controllers.vnc_batch.BatchedVNC` of seeds 0, 1, 2 on `NominalBatch`, 2 cycles of eq. (27).

``python benchmarks/golden_dhp.py --write`` stores them in ``tests/golden/dhp.npz`` (with the machine's CPU, so the
test compares bit for bit on the same kind of machine and to 1e-9 elsewhere: BLAS kernels differ between CPUs);
``tests/test_golden_dhp.py`` recomputes them and compares.
"""

from __future__ import annotations

import json
import platform
import sys
from pathlib import Path

import numpy as np

GOLDEN = Path(__file__).resolve().parent.parent / "tests" / "golden" / "dhp.npz"


def cpu() -> str:
    """What decides the last bits here: the CPU model and the NumPy/MuJoCo versions."""
    import mujoco

    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model} | numpy {np.__version__} | mujoco {mujoco.__version__}"


def _vnc(seed: int, **config):
    from wmr_sim.controllers.nominal import NominalModel
    from wmr_sim.controllers.vnc import VNC, VNCConfig

    cfg = VNCConfig(**config)
    return VNC(cfg, model=NominalModel(dt=0.02), rng=np.random.default_rng(seed))


def _weights(vnc) -> np.ndarray:
    return np.concatenate([np.ravel(v) for _, v in sorted(vnc.state_dict().items())]).astype(float)


def runs() -> dict[str, np.ndarray]:
    """Every golden run's arrays (``<run>.torque``, ``<run>.weights``)."""
    from wmr_sim.controllers.vnc import VNCConfig
    from wmr_sim.controllers.vnc_batch import BatchedVNC

    from wmr_sim.plant.mujoco_plant import Plant, PlantConfig
    from wmr_sim.tasks import commands as cmd
    from wmr_sim.tasks.batched import NominalBatch, supervised_drive_batch
    from wmr_sim.tasks.episodes import run_velocity_episode
    from wmr_sim.tasks.nominal_plant import NominalPlant

    out: dict[str, np.ndarray] = {}
    eq27, eq28 = cmd.supervised_drive(), cmd.velocity_test()

    vnc, plant = _vnc(0), NominalPlant(dt=0.02)
    torques = []
    for _ in range(4):
        torques.append(run_velocity_episode(plant, vnc, eq27, feedback="encoder").torque)
        vnc.check_weights()
    out["nominal_eq27.torque"], out["nominal_eq27.weights"] = np.concatenate(torques), _weights(vnc)

    vnc, plant = _vnc(1), Plant(PlantConfig())
    ep = run_velocity_episode(plant, vnc, eq27[:300], feedback="encoder")
    out["mujoco.torque"], out["mujoco.weights"] = ep.torque, _weights(vnc)

    vnc, plant = _vnc(2, torque_limit=6.0), NominalPlant(dt=0.02, torque_limit=6.0)
    ep = run_velocity_episode(plant, vnc, eq28, feedback="truth")
    assert (np.abs(ep.torque) >= 6.0 - 1e-12).any(), "the saturated run never saturates"
    out["saturated.torque"], out["saturated.weights"] = ep.torque, _weights(vnc)

    batch = BatchedVNC(VNCConfig(), seeds=[0, 1, 2], dt=0.02)
    res = supervised_drive_batch(NominalBatch(3, dt=0.02), batch, eq27, cycles=2)
    out["batch.rms_v"] = np.asarray(res.rms_v, dtype=float)
    out["batch.rms_w"] = np.asarray(res.rms_w, dtype=float)
    out["batch.weights"] = np.concatenate(
        [np.ravel(v) for i in range(3) for _, v in sorted(batch.state_dict(i).items())]
    ).astype(float)
    return out


def main(argv: list[str]) -> int:
    got = runs()
    if "--write" in argv:
        GOLDEN.parent.mkdir(parents=True, exist_ok=True)
        np.savez(GOLDEN, **got, _cpu=np.array(cpu()))
        print(f"wrote {GOLDEN} ({len(got)} arrays) on {cpu()}")
        return 0
    with np.load(GOLDEN) as ref:
        diffs = {k: float(np.max(np.abs(got[k] - ref[k]))) if got[k].shape == ref[k].shape else "shape" for k in got}
    print(json.dumps(diffs, indent=1))
    return 0 if all(d == 0.0 for d in diffs.values()) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
