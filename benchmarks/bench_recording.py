"""Cost of Rerun recording: an eq. (28) velocity-test episode (1000 steps, VNC learning) with recording
off and on (detail per step + send_columns + file), alternating, median of K repeats, in one process.

Run: .venv/bin/python benchmarks/bench_recording.py [--repeats K]
Prints JSON: wall seconds off/on, the ratio on/off, and the recording's size in bytes.
"""

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from wmr_sim.controllers.nominal import NominalModel
from wmr_sim.controllers.vnc import VNC, VNCConfig

from wmr_sim.io.recording import RECORDING_FILE, Recording
from wmr_sim.plant.mujoco_plant import Plant
from wmr_sim.tasks.commands import velocity_test
from wmr_sim.tasks.episodes import run_velocity_episode


def once(plant: Plant, record: bool, folder: Path) -> tuple[float, int]:
    vnc = VNC(VNCConfig(), model=NominalModel(), rng=np.random.default_rng(0))
    t0 = time.perf_counter()
    if record:
        with Recording(folder) as rec:
            ep = run_velocity_episode(plant, vnc, velocity_test(), detail=True)
            rec.velocity_episode(ep, "velocity_test", dt=plant.dt, model=plant.model)
    else:
        run_velocity_episode(plant, vnc, velocity_test())
    wall = time.perf_counter() - t0
    size = (folder / RECORDING_FILE).stat().st_size if record else 0
    return wall, size


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    plant = Plant()
    off, on, size = [], [], 0
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeats):
            off.append(once(plant, False, Path(tmp))[0])
            folder = Path(tmp) / f"r{k}"
            wall, size = once(plant, True, folder)
            on.append(wall)
    m_off, m_on = statistics.median(off), statistics.median(on)
    print(
        json.dumps(
            {
                "steps": 1000,
                "wall_s_off": m_off,
                "wall_s_on": m_on,
                "ratio_on_off": m_on / m_off,
                "recording_bytes": size,
            }
        )
    )


if __name__ == "__main__":
    main()
