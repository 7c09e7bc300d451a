"""Many robots in one process: N independent VNCs trained against N plants, stepped together.

For seeds and sweeps. Each robot is the paper's closed loop of section 4 (the VNC of section 3.1
learning through eqs. (12)-(20) while it drives eq. (27)); the batch only changes how the loops are run:

- `BatchedVNC` (`wmr_sim.controllers.vnc_batch`, a controller): the N VNCs, one compiled call per control step.
- `NominalBatch`: N copies of `wmr_sim.tasks.nominal_plant.NominalPlant` (eq. (7) integrated by RK4 with the
  torques held over Δ), vectorised over the batch: numpy (``backend="numpy"``, `rk4_step_arrays`) or a
  compiled loop (``"numba"``, the default: at N ≤ 64 numpy's per-call cost outweighs the arithmetic; it
  compiles `NominalPlant`'s own `rk4_step`). Both run `NominalPlant`'s arithmetic, so the velocities agree
  with it bit for bit; the pose may differ by the rounding of numpy's cos/sin against the math library's.
- `MujocoBatch`: N MuJoCo robots sharing one `MjModel` (set up by `wmr_sim.plant.mujoco_plant.Plant`, so the same
  physics, friction and slope), one `MjData` each, stepped by `mj_step` in a loop: the same calls as
  `Plant.step`, so a member's trajectory equals a single `Plant`'s bit for bit. (`mujoco.rollout` was
  measured as well: no faster per robot at N = 64 with one thread, slower with two on a shared 2-core
  machine, and it restarts the solver's warm start at every call, which changes the trajectory.)
- `supervised_drive_batch`: the eq. (27) training of `wmr_sim.tasks.episodes.supervised_drive` for all N.

A member that diverges (or whose MuJoCo robot faults) is recorded in `BatchResult.failures` and drops out;
the others go on. The `PlantConfig` settings that act in `Plant`'s Python step (encoder faults and
resolution, timed and random pushes, payload changes) are not supported in a batch.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from wmr_sim.controllers.vnc_batch import BatchedVNC
from wmr_sim.params import TABLE1, RobotParams
from wmr_sim.plant.config import TIP_ANGLE, PlantConfig
from wmr_sim.tasks.metrics import rms_tracking
from wmr_sim.tasks.nominal_plant import rk4_step, rk4_step_arrays


# ------------------------------------------------------------------------------------ nominal plants
@njit(cache=True)
def _rk4_batch(s, tl, tr, active, dt, substeps, cv, cw, bu, bw):
    """`NominalPlant.step` for each active row of s (N, 5) = (v, ω, x, y, θ): its `rk4_step`, compiled."""
    h = dt / substeps
    for i in range(s.shape[0]):
        if not active[i]:
            continue
        v, w, x, y, th = s[i, 0], s[i, 1], s[i, 2], s[i, 3], s[i, 4]
        for _ in range(substeps):
            v, w, x, y, th = rk4_step(v, w, x, y, th, tl[i], tr[i], h, cv, cw, bu, bw)
        s[i, 0], s[i, 1], s[i, 2], s[i, 3], s[i, 4] = v, w, x, y, th


class NominalBatch:
    """N plants that are the simplified Lagrange model, eq. (7) (`NominalPlant`), vectorised over the batch.

    Args: n robots, dt (Δ [s]), params (Table 1), torque_limit [N m], substeps of RK4 per Δ, backend
    "numba" (a compiled loop, default) or "numpy" (array operations over the batch).
    """

    def __init__(
        self,
        n: int,
        *,
        dt: float = 0.02,
        params: RobotParams = TABLE1,
        torque_limit: float = 40.0,
        substeps: int = 4,
        backend: str = "numba",
    ) -> None:
        if backend not in ("numba", "numpy"):
            raise ValueError(f"NominalBatch backend must be 'numba' or 'numpy', got {backend!r}")
        if not (isinstance(substeps, int) and substeps >= 1):
            raise ValueError(f"NominalBatch substeps must be a positive integer, got {substeps!r}")
        self.n, self.dt, self.params, self.backend = n, float(dt), params, backend
        self.torque_limit, self.substeps = float(torque_limit), substeps
        self._c = params.eq7_coefficients()
        self.s = np.zeros((n, 5))
        """The states (N, 5): v, ω, x, y, θ."""
        self.applied = np.zeros((n, 2))
        self._R = np.zeros((n, 2))
        self.reset()

    def reset(self) -> None:
        """Every robot at rest at the origin, heading 0."""
        self.s[:] = 0.0
        self.applied[:] = 0.0
        self._R[:] = 0.0
        self.n_steps = 0

    def step(self, torques: np.ndarray, active: np.ndarray | None = None) -> None:
        """Apply torques (N, 2) (clipped to ±torque_limit) for one Δ; rows with active False stand still."""
        np.clip(torques, -self.torque_limit, self.torque_limit, out=self.applied)
        if not np.isfinite(self.applied).all():
            raise ValueError("wheel torques must be finite")
        if active is None:
            active = np.ones(self.n, dtype=np.bool_)
        cv, cw, bu, bw = self._c
        if self.backend == "numba":
            _rk4_batch(self.s, self.applied[:, 0], self.applied[:, 1], active, self.dt, self.substeps, cv, cw, bu, bw)
        else:
            self._rk4_numpy(active)
        self._R[:] = self.s[:, :2]
        self.n_steps += 1

    def _rk4_numpy(self, active: np.ndarray) -> None:
        cv, cw, bu, bw = self._c
        tl, tr = self.applied[:, 0], self.applied[:, 1]
        h = self.dt / self.substeps
        v, w, x, y, th = self.s.T
        for _ in range(self.substeps):
            v, w, x, y, th = rk4_step_arrays(v, w, x, y, th, tl, tr, h, cv, cw, bu, bw)
        s = np.stack((v, w, x, y, th), axis=1)
        self.s[active] = s[active]

    def encoder_velocity(self) -> np.ndarray:
        """(N, 2) the measured (v, ω): the model's state (no encoder); a buffer, valid until the next step."""
        return self._R

    true_velocity = encoder_velocity

    def faults(self) -> dict[int, str]:
        return {}


# ------------------------------------------------------------------------------------- MuJoCo plants
_MODEL_LEVEL = frozenset(
    (
        "dt",
        "floor_friction",
        "wheel_damping",
        "wheel_frictionloss",
        "caster_swivel_damping",
        "caster_wheel_damping",
        "payload_mass",
        "payload_pos",
        "slope",
        "torque_limit",
        "slip_patch",
        "wheel_radius_error",
        "fault_seed",
    )
)
"""PlantConfig fields that `Plant` writes into the shared MjModel (or that do nothing without faults): a
batch supports these; any other field away from its default acts per step in `Plant`'s Python code."""


class MujocoBatch:
    """N MuJoCo robots of one `PlantConfig`: one shared model, one MjData each, the calls of `Plant.step`.

    The readings are `wmr_sim.plant.mujoco_plant`'s readers (`read_wheel_rates`, `read_true_velocity`, `read_tilt`)
    on each
    MjData, with the ids of the `Plant` that set the model up, so they are `Plant`'s readings.
    """

    def __init__(self, n: int, config=None, *, params: RobotParams = TABLE1, model_path=None) -> None:
        import mujoco  # MuJoCo (and the plant's module, which imports it) only for a batch of MuJoCo robots

        from wmr_sim.plant import mujoco_plant

        config = config if config is not None else PlantConfig()
        default = PlantConfig()
        per_step = [
            f for f in PlantConfig.field_names() if f not in _MODEL_LEVEL and getattr(config, f) != getattr(default, f)
        ]
        if per_step:
            raise ValueError(
                f"MujocoBatch does not support these PlantConfig settings (encoder, timed or random faults, "
                f"which act in Plant's Python step): {', '.join(per_step)}"
            )
        self._mj, self._plant = mujoco, mujoco_plant
        # sets up the model, settles the robot
        self.plant = mujoco_plant.Plant(config, params=params, model_path=model_path)
        self.n, self.config, self.params = n, config, params
        self.model = self.plant.model
        self.dt, self.n_substeps = self.plant.dt, self.plant.n_substeps
        self.datas = [mujoco.MjData(self.model) for _ in range(n)]
        self.ids = self.plant.ids
        self._R = np.zeros((n, 2))
        self._R_true = np.zeros((n, 2))
        self._faults: dict[int, str] = {}
        self.reset()

    def reset(self) -> None:
        """Every robot at rest at the origin (as `Plant.reset()`: same qpos, then mj_forward)."""
        mj, m = self._mj, self.model
        self.plant.reset()
        q0 = self.plant.data.qpos
        for d in self.datas:
            mj.mj_resetData(m, d)
            d.qpos[:] = q0
            d.qvel[:] = 0.0
            mj.mj_forward(m, d)
        self._faults = {}
        self.n_steps = 0
        self._read()

    def _read(self) -> None:
        mp, ids, r, b = self._plant, self.ids, self.params.r, self.params.b
        for i, d in enumerate(self.datas):
            wl, wr = mp.read_wheel_rates(d, ids)
            self._R[i] = mp.wheel_twist(wl, wr, r, b)
            self._R_true[i] = mp.read_true_velocity(d, ids)

    def step(self, torques: np.ndarray, active: np.ndarray | None = None) -> None:
        """Apply torques (N, 2) for one Δ to each active robot; a robot that warns or tips over is recorded in
        `faults()` and stops."""
        mj, m, k = self._mj, self.model, self.n_substeps
        lim = self.config.torque_limit
        ids = self.ids
        al, ar = ids.actuators
        u = np.clip(torques, -lim, lim)
        if not np.isfinite(u).all():
            raise ValueError("wheel torques must be finite")
        for i, d in enumerate(self.datas):
            if (active is not None and not active[i]) or i in self._faults:
                continue
            d.ctrl[al] = u[i, 0]
            d.ctrl[ar] = u[i, 1]
            mj.mj_step(m, d, nstep=k)
            if d.warning.number.any():
                self._faults[i] = f"MuJoCo warning in control step {self.n_steps + 1}"
            elif self._plant.read_tilt(d, ids) > TIP_ANGLE:
                self._faults[i] = f"the robot tipped over at step {self.n_steps + 1}"
        self.n_steps += 1
        self._read()

    def encoder_velocity(self) -> np.ndarray:
        """(N, 2) (v, ω) from the encoders (`Plant.encoder_velocity`)."""
        return self._R

    def true_velocity(self) -> np.ndarray:
        """(N, 2) ground-truth (v, ω) (`Plant.true_velocity`)."""
        return self._R_true

    def faults(self) -> dict[int, str]:
        """Robot → why it stopped (a simulator warning or tipping over) since the last reset."""
        return self._faults


# ---------------------------------------------------------------------------------------- training
@dataclass
class BatchResult:
    """What `supervised_drive_batch` measured: per cycle and member, RMS errors from ground truth."""

    rms_v: np.ndarray
    """(cycles, N); NaN from a member's failed cycle on."""
    rms_w: np.ndarray
    failures: dict[int, tuple[int, int, str, object]] = field(default_factory=dict)
    """Member → (cycle, step, quantity, value), as `TrainingDiverged` names them."""


def supervised_drive_batch(
    plants, vnc: BatchedVNC, commands: np.ndarray, *, cycles: int, feedback: str = "encoder"
) -> BatchResult:
    """`wmr_sim.tasks.episodes.supervised_drive` for N robots at once: `cycles` passes of `commands` (eq. (27)),
    each member's plant reset to rest at the start of each cycle, weights kept across cycles."""
    if feedback not in ("encoder", "truth"):
        raise ValueError(f"feedback must be 'encoder' or 'truth', got {feedback!r}")
    commands = np.asarray(commands, dtype=float)
    n, T = vnc.n, len(commands)
    if plants.n != n:
        raise ValueError(f"{plants.n} plants for {n} controllers")
    Rd = np.ascontiguousarray(np.broadcast_to(commands[:, None, :], (T, n, 2)))
    Rn = np.concatenate([Rd[1:], Rd[-1:]])  # R_d(n+1) for a member with preview; R_d(n) held at the end
    R_true = np.empty((T, n, 2))
    rms_v = np.full((cycles, n), np.nan)
    rms_w = np.full((cycles, n), np.nan)
    failures: dict[int, tuple[int, int, str, object]] = {}
    measure = plants.encoder_velocity if feedback == "encoder" else plants.true_velocity
    for c in range(1, cycles + 1):
        plants.reset()
        vnc.reset()
        for t in range(T):
            R_true[t] = plants.true_velocity()
            u = vnc.act(measure(), Rd[t], Rn[t])
            if len(vnc.failures) > len(failures):  # diverged in this step (TrainingDiverged's step: t + 1)
                for i, (q, val) in vnc.failures.items():
                    failures.setdefault(i, (c, t + 1, q, val))
            plants.step(u, vnc.active)
            for i, why in plants.faults().items():
                if vnc.active[i]:
                    vnc.active[i] = False
                    vnc.failures[i] = ("plant", why)
                    failures[i] = (c, t + 1, "plant", why)
        for i in vnc.check_weights():  # as supervised_drive checks every weight after each cycle
            failures[i] = (c, T + 1, *vnc.failures[i])
        for i in np.flatnonzero(vnc.active):
            rms_v[c - 1, i], rms_w[c - 1, i] = rms_tracking(R_true[:, i], commands)
        if not vnc.active.any():
            break
    return BatchResult(rms_v, rms_w, failures)
