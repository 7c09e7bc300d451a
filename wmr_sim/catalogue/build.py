"""Where the settings meet the plant and the controllers: the plant a run drives, the VNC on the nominal model, a
training's checkpoint loaded back, the PNC's inverse model, and the classic and model-based velocity loops (tuned on
eq. (27)). The built-ins' factories make their controllers with these, and the studies
(`wmr_sim.studies.experiments`, which re-exports them) train and test with the same ones."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from wmr_sim import registry
from wmr_sim.controllers.baselines import ComputedTorqueLoop, PIVelocityLoop, tune
from wmr_sim.controllers.inverse_model import InverseVelocityModel
from wmr_sim.controllers.model_based import LQRVelocityLoop, MPCSettings, MPCVelocityLoop
from wmr_sim.controllers.nominal import NominalModel
from wmr_sim.controllers.vnc import VNC
from wmr_sim.controllers.vnc import make_vnc as make_design
from wmr_sim.io import runs
from wmr_sim.settings import ConfigError, Settings
from wmr_sim.tasks import commands as cmd
from wmr_sim.tasks.metrics import one_step_lag_floor
from wmr_sim.tasks.nominal_plant import NominalPlant


def make_plant(settings: Settings, kind: str | None = None):
    """The plant a run drives: MuJoCo (default: ``[plant] model``, with ``[plant] mismatches`` made by their factories,
    `wmr_sim.registry.make_mismatches`) or the nominal model itself (eq. (7), ``train.plant = "nominal"``: it takes
    no robot file and no mismatch, refused with a `ConfigError` when some are set)."""
    kind = kind or settings.train.plant
    if kind == "nominal":
        if settings.plant.mismatches:
            raise ConfigError(
                f"plant.mismatches {list(settings.plant.mismatches)} act on the MuJoCo plant; train.plant = "
                "'nominal' has none (use train.plant = 'mujoco')"
            )
        return NominalPlant(
            dt=settings.plant.dt, params=settings.model_params(), torque_limit=settings.plant.torque_limit
        )
    from wmr_sim.plant.mujoco_plant import Plant  # MuJoCo: only for a run on it

    return Plant(settings.plant, params=settings.model_params(), mismatches=registry.make_mismatches(settings))


def make_vnc(settings: Settings, *, seed: int | None = None) -> VNC:
    """A new VNC (`settings.vnc`'s design, eqs. (12)-(20)) on the controllers' nominal model (eq. (7), `[model]`),
    its initial weights drawn from `seed` (default ``train.seed``)."""
    seed = settings.train.seed if seed is None else seed
    model = NominalModel(params=settings.model_params(), dt=settings.plant.dt, b_convention=settings.vnc.model_b)
    return make_design(settings.vnc, model=model, rng=np.random.default_rng(seed))


def clone_vnc(vnc: VNC, *, learning: bool | None = None) -> VNC:
    """A new VNC with `vnc`'s settings, model and learned state (each experiment starts from the trained weights)."""
    new = type(vnc)(vnc.config, model=vnc.model, rng=np.random.default_rng(0))
    new.load_state_dict(vnc.state_dict())
    new.learning = vnc.learning if learning is None else learning
    return new


def load_trained(run_dir: str | Path, settings: Settings) -> VNC:
    """A VNC with the weights of a training run's checkpoint (its network shape from the checkpoint)."""
    state, meta = runs.load_checkpoint(run_dir)
    try:
        # what defines the networks' meaning comes from the checkpoint, whatever the settings say
        shape = {k: meta["vnc"][k] for k in ("hidden_action", "hidden_critic", "torque_scale", "a", "b", "c")}
        shape["design"] = meta["vnc"].get("design", "dhp")  # checkpoints from before the designs are DHP
        # the options that shape the inputs, and those that define U (what the critic's outputs estimate)
        for key in ("preview", "memory", "memory_leak", "memory_scale", "effort", "effort_state", "memory_weight"):
            if key in meta["vnc"]:
                shape[key] = meta["vnc"][key]
        if "utility_weights" in meta["vnc"]:
            shape["utility_weights"] = tuple(float(x) for x in meta["vnc"]["utility_weights"])
        shape["input_scale"] = tuple(float(x) for x in meta["vnc"]["input_scale"])
        vnc_settings = dataclasses.replace(settings.vnc, **shape)
    except (KeyError, TypeError) as exc:
        raise runs.CheckpointError(f"checkpoint metadata lacks VNC settings: {exc}") from None
    if abs(float(meta.get("dt", settings.plant.dt)) - settings.plant.dt) > 1e-12:
        raise runs.CheckpointError(
            f"checkpoint was trained with dt = {meta.get('dt')!r} s but this run uses plant.dt = {settings.plant.dt!r}"
        )
    vnc = make_vnc(dataclasses.replace(settings, vnc=vnc_settings))
    try:
        vnc.load_state_dict(state)
    except ValueError as exc:
        raise runs.CheckpointError(str(exc)) from None
    return vnc


def make_inverse_model(settings: Settings) -> InverseVelocityModel:
    """A new inverse velocity model (the PNC's, eqs. (21)-(22)), drawn from a stream of its own, so the VNC's initial
    weights do not depend on the inverse model's settings."""
    rng = np.random.default_rng([settings.train.seed, 1])
    return InverseVelocityModel(settings.inverse, dt=settings.plant.dt, rng=rng)


def load_inverse_model(run_dir: str | Path, settings: Settings) -> InverseVelocityModel:
    """The inverse velocity model a training run fitted (the PNC copies it)."""
    if not (Path(run_dir) / "checkpoint" / runs.PNC_FILE).is_file():
        try:
            skipped = json.loads((Path(run_dir) / "metrics.json").read_text()).get("pnc.fitted") is False
        except (OSError, ValueError):
            skipped = False
        if skipped:
            raise runs.CheckpointError(
                f"{str(run_dir)!r} trained the velocity loop only (a designs comparison's or a compare variant's "
                "training fits no PNC); a posture drive with the PNC needs a run of `wmr train`"
            )
    arrays, meta = runs.load_checkpoint(run_dir, name=runs.PNC_FILE)
    try:
        shape = {"hidden": int(meta["inverse"]["hidden"]), "frame": meta["inverse"]["frame"]}
        dt = float(meta["dt"])
    except (KeyError, TypeError, ValueError) as exc:
        raise runs.CheckpointError(f"PNC checkpoint metadata lacks the inverse model's settings: {exc}") from None
    model = InverseVelocityModel(dataclasses.replace(settings.inverse, **shape), dt=dt, rng=np.random.default_rng(0))
    try:
        model.load_state_dict(arrays)
    except ValueError as exc:
        raise runs.CheckpointError(str(exc)) from None
    return model


# ------------------------------------------------------------------------------------ classic and model-based loops
def tune_velocity_baseline(settings: Settings, kind: str, plant=None, **grids):
    """Tune PI or computed torque on the eq. (27) pattern only (`controllers.baselines.tune`).

    Score: RMS v / floor v + RMS ω / floor ω on one eq. (27) pass (the floors of docs/design.md §4).
    Returns (best gains, [(gains, score), ...]).
    """
    from wmr_sim.tasks.episodes import run_velocity_episode  # imports the MuJoCo plant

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
    return {"pi": PIVelocityLoop, "computed_torque": ComputedTorqueLoop}[kind]


def classic_loop(settings: Settings, kind: str, gains):
    """A PI ("pi") or computed-torque ("computed_torque") loop with `gains` (`PIGains`) for this plant's Δ and
    torque limit, through the controllers' nominal model (`settings.model`)."""
    return _classic_class(kind)(
        gains, dt=settings.plant.dt, torque_limit=settings.plant.torque_limit, params=settings.model_params()
    )


def model_based_loop(settings: Settings, kind: str, *, preview: bool = False):
    """An LQR ("lqr") or constrained MPC ("mpc") loop (`controllers.model_based`) on the controllers' nominal
    model as the settings define it (`settings.model`: a wrong mass or inertia is theirs too), with its
    documented default weights. `preview`: the MPC uses the commands known ahead."""
    model = NominalModel(params=settings.model_params(), dt=settings.plant.dt, b_convention=settings.vnc.model_b)
    lim = settings.plant.torque_limit
    if kind == "lqr":
        return LQRVelocityLoop(model=model, torque_limit=lim)
    if kind == "mpc":
        return MPCVelocityLoop(MPCSettings(torque_limit=lim, preview=preview), model=model)
    raise ValueError(f"model-based loop must be 'lqr' or 'mpc', got {kind!r}")
