"""The classic velocity loops (PI through B⁻¹, computed torque; `controllers.baselines`) as the experiments use
them: built from the settings, tuned on eq. (27) only."""

from __future__ import annotations

from wmr_sim.settings import Settings
from wmr_sim.studies.experiments import make_plant
from wmr_sim.tasks import commands as cmd
from wmr_sim.tasks.episodes import run_velocity_episode
from wmr_sim.tasks.metrics import one_step_lag_floor


def tune_velocity_baseline(settings: Settings, kind: str, plant=None, **grids):
    """Tune PI or computed torque on the eq. (27) pattern only (`controllers.baselines.tune`).

    Score: RMS v / floor v + RMS ω / floor ω on one eq. (27) pass (the floors of docs/design.md §4).
    Returns (best gains, [(gains, score), ...]).
    """
    from wmr_sim.controllers.baselines import tune

    plant = plant if plant is not None else make_plant(settings)
    commands = cmd.supervised_drive()
    fv, fw = one_step_lag_floor(commands)

    def score(_cls, gains):
        loop = classic_loop(settings, kind, gains)
        try:
            ev, ew = run_velocity_episode(plant, loop, commands, feedback=settings.train.feedback).rms
        except Exception:  # a gain that tips the robot or trips the simulator simply loses
            return float("inf")
        return ev / fv + ew / fw

    return tune(_classic_class(kind), score, **grids)


def _classic_class(kind: str):
    from wmr_sim.controllers.baselines import ComputedTorqueLoop, PIVelocityLoop

    return {"pi": PIVelocityLoop, "computed_torque": ComputedTorqueLoop}[kind]


def classic_loop(settings: Settings, kind: str, gains):
    """A PI ("pi") or computed-torque ("computed_torque") loop with `gains` (`PIGains`) for this plant's Δ and
    torque limit, through the controllers' nominal model (`settings.model`)."""
    return _classic_class(kind)(
        gains, dt=settings.plant.dt, torque_limit=settings.plant.torque_limit, params=settings.model.params()
    )


def model_based_loop(settings: Settings, kind: str, *, preview: bool = False):
    """An LQR ("lqr") or constrained MPC ("mpc") loop (`controllers.model_based`) on the controllers' nominal
    model as the settings define it (`settings.model`: a wrong mass or inertia is theirs too), with its
    documented default weights. `preview`: the MPC uses the commands known ahead."""
    from wmr_sim.controllers.model_based import LQRVelocityLoop, MPCSettings, MPCVelocityLoop
    from wmr_sim.controllers.nominal import NominalModel

    model = NominalModel(params=settings.model.params(), dt=settings.plant.dt, b_convention=settings.vnc.model_b)
    lim = settings.plant.torque_limit
    if kind == "lqr":
        return LQRVelocityLoop(model=model, torque_limit=lim)
    if kind == "mpc":
        return MPCVelocityLoop(MPCSettings(torque_limit=lim, preview=preview), model=model)
    raise ValueError(f"model-based loop must be 'lqr' or 'mpc', got {kind!r}")
