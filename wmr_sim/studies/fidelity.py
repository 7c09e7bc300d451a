"""How well the VNC's nominal model (eqs. (7), (10)) predicts the MuJoCo plant one step ahead.

Shared by `tests/test_nominal.py` and `benchmarks/bench_plant.py`.
"""

from __future__ import annotations

import numpy as np

from wmr_sim.controllers.nominal import NominalModel
from wmr_sim.params import TABLE1
from wmr_sim.plant.mujoco_plant import Plant, PlantConfig

CONVENTIONS = ("physical", "paper")


def one_step_errors(config: PlantConfig, seeds=(0, 1, 2, 3), n_steps: int = 500, model_path=None) -> dict:
    """Drive the plant with random torques; compare NominalModel.predict(R(n), u(n)) with the encoder R(n+1).

    Torques: u ← 0.9 u + N(0, 2²) − 2 [v − bω, v + bω] (a random walk with a weak speed feedback so the
    speeds stay moderate, |v| ≲ 0.5 m/s, |ω| ≲ 2 rad/s), saturation as applied by the plant (a MuJoCo
    warning raises in `Plant.step`). Returns {convention: (rms_err[v, ω], rms_step[v, ω])}, pooled over
    the seeds. `model_path`: another MJCF scene than the package's (e.g. other contact settings).
    """
    models = {c: NominalModel(dt=config.dt, b_convention=c) for c in CONVENTIONS}
    plant = Plant(config, model_path=model_path)
    b = TABLE1.b
    errs = {c: [] for c in CONVENTIONS}
    steps = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        plant.reset()
        u = np.zeros(2)
        for _ in range(n_steps):
            v, w = plant.encoder_velocity()
            u = 0.9 * u + rng.normal(0.0, 2.0, 2) - 2.0 * np.array([v - b * w, v + b * w])
            plant.step(u)
            R1 = np.array(plant.encoder_velocity())
            applied = plant.applied_torques
            for c, m in models.items():
                errs[c].append(R1 - m.predict((v, w), applied)[0])
            steps.append(R1 - (v, w))

    def rms(a):
        return np.sqrt(np.mean(np.square(a), axis=0))

    return {c: (rms(errs[c]), rms(steps)) for c in CONVENTIONS}
