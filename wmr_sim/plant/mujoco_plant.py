"""The MuJoCo plant: the "real" robot of the paper, eq. (1) with friction F, gravity G and disturbances.

The plant owns MuJoCo. It loads the scene, resets the robot at rest to a planar pose, applies the two
wheel torques, advances one sampling period Δ (a whole number of physics steps), and reads

- the encoders (wheel rates) and the (v, ω) of P they imply (what the paper's robot measures),
- the odometry pose integrated from the encoder angles,
- ground truth: the pose and twist of P from the simulator (for metrics).

State is read by name; ids are looked up once. It never imports a controller.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from wmr_sim.params import TABLE1, RobotParams
from wmr_sim.plant import model_file
from wmr_sim.plant.config import MismatchFailed, PlantConfig, substeps_for
from wmr_sim.plant.model_file import DEFAULT_SCENE

MODELS_DIR = DEFAULT_SCENE.parent
"""The folder holding `wmr.xml` and `scene.xml` (the checkout's `models/`, or the installed package data)."""

_TORQUE_LIMIT_NAME = ("left_motor", "right_motor")


@dataclass(frozen=True)
class RobotIds:
    """Where the robot's state lives in MuJoCo's arrays, looked up by name once (`Plant.ids`)."""

    root_qpos: int
    """qpos address of the free joint "root": P's position (x, y, z), then the quaternion (w, x, y, z)."""
    root_dof: int
    """qvel address of "root": the linear velocity (world frame), then the angular velocity (body frame)."""
    wheel_dof: tuple[int, int]
    """qvel addresses of the left and right rear-wheel hinges."""
    actuators: tuple[int, int]
    """The left and right wheel motors."""
    chassis: int
    """The chassis body."""


# ------------------------------------------------------------------------------ readers of (data, ids)
# One copy of each reading, shared by `Plant` and `wmr_sim.tasks.batched.MujocoBatch` (N MjData of one model).
def read_wheel_rates(data, ids: RobotIds) -> tuple[float, float]:
    """(φ̇_l, φ̇_r) [rad/s] of the rear wheels as simulated: what an ideal encoder reads."""
    qv = data.qvel
    return float(qv[ids.wheel_dof[0]]), float(qv[ids.wheel_dof[1]])


def wheel_twist(phi_l: float, phi_r: float, r: float, b: float) -> tuple[float, float]:
    """(v, ω) of P from the rear wheels: v = r(φ̇_r + φ̇_l)/2, ω = r(φ̇_r − φ̇_l)/(2b).

    The same map turns the wheels' angle increments over a period into P's distance and heading change.
    """
    return 0.5 * r * (phi_r + phi_l), 0.5 * r * (phi_r - phi_l) / b


def read_true_velocity(data, ids: RobotIds) -> tuple[float, float]:
    """Ground truth (v, ω) of P: forward speed along the chassis x axis, yaw rate about its z axis."""
    a = ids.root_dof
    qv = data.qvel
    xm = data.xmat[ids.chassis]  # row-major 3x3 body-to-world rotation
    v = xm[0] * qv[a] + xm[3] * qv[a + 1] + xm[6] * qv[a + 2]
    return float(v), float(qv[a + 5])  # free-joint angular velocity is in the body frame


def read_true_pose(data, ids: RobotIds) -> tuple[float, float, float]:
    """Ground truth (x, y, θ) of P; θ is the yaw of the chassis, in (−π, π]."""
    a = ids.root_qpos
    q = data.qpos
    return float(q[a]), float(q[a + 1]), _yaw(*q[a + 3 : a + 7])


def read_tilt(data, ids: RobotIds) -> float:
    """Angle between the chassis z axis and the floor normal (world z) [rad]; tipping over shows here."""
    zz = float(data.xmat[ids.chassis][8])
    return math.acos(max(-1.0, min(1.0, zz)))


class PlantWarning(RuntimeError):
    """MuJoCo raised a warning (an unstable or invalid simulation) during a control step."""

    def __init__(self, step: int, warnings: dict[str, int]) -> None:
        self.step, self.warnings = step, warnings
        super().__init__(f"MuJoCo warning in control step {step}: {warnings}")


class Plant:
    """The four-wheel WMR simulated by MuJoCo.

    Args:
        config: plant settings (friction, payload, slope, Δ).
        params: the robot's Table 1 parameters that the *encoders* assume (wheel radius r, half-track b).
        model_path: the scene MJCF (default `models/scene.xml`).
    """

    def __init__(
        self,
        config: PlantConfig | None = None,
        *,
        params: RobotParams = TABLE1,
        model_path: str | Path | None = None,
        mismatches: Sequence[tuple[str, Any]] = (),
    ) -> None:
        self.config = config if config is not None else PlantConfig()
        self.params = params
        self.mismatches = tuple(mismatches)
        """(name, object) of each mismatch applied (`wmr_sim.plant.mismatches`), in order."""
        edits = [(n, m.edit) for n, m in self.mismatches if callable(getattr(m, "edit", None))]
        self.model_path = model_file.model_path(model_path if model_path is not None else self.config.model)
        self.model, self.names = model_file.load(self.model_path, self.config.names, edits)
        self._actuate = [(n, m.actuate) for n, m in self.mismatches if callable(getattr(m, "actuate", None))]
        self._sense = [(n, m.sense) for n, m in self.mismatches if callable(getattr(m, "sense", None))]
        self._resets = [(n, m.reset) for n, m in self.mismatches if callable(getattr(m, "reset", None))]
        self.data = mujoco.MjData(self.model)
        self._warning_counts = self.data.warning.number  # a live view: read each step without rebuilding it
        self.n_substeps = substeps_for(self.config.dt, self.model.opt.timestep)
        self.dt = self.n_substeps * self.model.opt.timestep
        self._lookup_ids()
        self._apply_config()
        self._settle()
        self.reset()

    # ----------------------------------------------------------------------------------------- set-up
    def _lookup_ids(self) -> None:
        m = self.model
        name = mujoco.mjtObj
        names = self.names

        def jid(n: str) -> int:
            return mujoco.mj_name2id(m, name.mjOBJ_JOINT, names[n])  # model_file.load checked it is there

        root = jid("root")
        wheel_joints = (jid("left_wheel"), jid("right_wheel"))
        self._wheel_qpos = np.array([m.jnt_qposadr[j] for j in wheel_joints])
        self._wql, self._wqr = (int(i) for i in self._wheel_qpos)
        self._wheel_dof = np.array([m.jnt_dofadr[j] for j in wheel_joints])
        casters = [
            j
            for j in range(m.njnt)
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
            and "caster" in (mujoco.mj_id2name(m, name.mjOBJ_JOINT, j) or "")
        ]
        swivel = [j for j in casters if "swivel" in mujoco.mj_id2name(m, name.mjOBJ_JOINT, j)]
        self._swivel_dof = np.array([m.jnt_dofadr[j] for j in swivel], dtype=int)
        self._caster_wheel_dof = np.array([m.jnt_dofadr[j] for j in casters if j not in swivel], dtype=int)
        actuators = [mujoco.mj_name2id(m, name.mjOBJ_ACTUATOR, names[n]) for n in _TORQUE_LIMIT_NAME]
        self._floor = mujoco.mj_name2id(m, name.mjOBJ_GEOM, names["floor"])
        self._patch = mujoco.mj_name2id(m, name.mjOBJ_GEOM, names["slip_patch"])
        self._payload = mujoco.mj_name2id(m, name.mjOBJ_BODY, names["payload"])
        chassis = mujoco.mj_name2id(m, name.mjOBJ_BODY, names["chassis"])
        self.ids = RobotIds(
            root_qpos=int(m.jnt_qposadr[root]),
            root_dof=int(m.jnt_dofadr[root]),
            wheel_dof=(int(m.jnt_dofadr[wheel_joints[0]]), int(m.jnt_dofadr[wheel_joints[1]])),
            actuators=(actuators[0], actuators[1]),
            chassis=chassis,
        )
        """The ids the readers (`read_true_velocity`, ...) and `wmr_sim.tasks.batched.MujocoBatch` use."""
        self._wheel_geoms = [
            mujoco.mj_name2id(m, name.mjOBJ_GEOM, names[f"{s}_wheel_collision"]) for s in ("left", "right")
        ]

    def _apply_config(self) -> None:
        """Write the settings into model fields (no XML editing)."""
        m, c = self.model, self.config
        m.geom_friction[self._floor, 0] = c.floor_friction
        m.dof_damping[self._wheel_dof] = c.wheel_damping
        m.dof_frictionloss[self._wheel_dof] = c.wheel_frictionloss
        m.dof_damping[self._swivel_dof] = c.caster_swivel_damping
        m.dof_damping[self._caster_wheel_dof] = c.caster_wheel_damping
        for a in self.ids.actuators:
            m.actuator_ctrlrange[a] = (-c.torque_limit, c.torque_limit)
        # Payload: a point-like box of 0.2 m side at payload_pos (its own inertia keeps MuJoCo's checks happy).
        mp = c.payload_mass
        m.body_pos[self._payload] = c.payload_pos
        m.body_mass[self._payload] = mp
        m.body_inertia[self._payload] = (mp * 0.04 / 6.0,) * 3
        g = float(np.linalg.norm(m.opt.gravity))
        m.opt.gravity[:] = (-g * math.sin(c.slope), 0.0, -g * math.cos(c.slope))
        if c.wheel_radius_error != 0.0:
            radius = self.params.r * (1.0 + c.wheel_radius_error)
            for g_id in self._wheel_geoms:
                m.geom_size[g_id, 0] = radius
                m.geom_rbound[g_id] = radius
        cx, cy, hx, hy, mu = c.slip_patch
        if hx > 0 and hy > 0:
            half_h = float(m.geom_size[self._patch, 2])
            m.geom_pos[self._patch] = (cx, cy, 0.0005 - half_h)  # top 0.5 mm above the floor
            m.geom_size[self._patch, :2] = (hx, hy)
            m.geom_friction[self._patch, 0] = mu
        mujoco.mj_setConst(m, self.data)

    def _settle(self) -> None:
        """Let the robot come to rest on its wheels once, so every reset starts at a true equilibrium."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        g = m.opt.gravity.copy()
        m.opt.gravity[:] = (0.0, 0.0, -float(np.linalg.norm(g)))  # settle on a level floor
        mujoco.mj_step(m, d, nstep=int(round(0.5 / m.opt.timestep)))
        m.opt.gravity[:] = g
        q = d.qpos.copy()
        a = self.ids.root_qpos
        self._rest_z = float(q[a + 2])
        # keep the settled pitch/roll, drop any yaw so reset() can impose its own heading
        w, x, y, z = q[a + 3 : a + 7]
        self._rest_quat = _quat_mul(_yaw_quat(-_yaw(w, x, y, z)), (w, x, y, z))
        self._rest_qpos = q

    # ------------------------------------------------------------------------------------- interface
    def reset(self, pose: tuple[float, float, float] = (0.0, 0.0, 0.0), *, seed: int | None = None) -> None:
        """Put the robot at rest with P at (x, y) and heading θ [rad]; odometry starts from this pose.

        The faults' random numbers (encoder noise and dropout, random pushes) restart from `seed`, or from
        `PlantConfig.fault_seed` when none is given (so episodes repeat exactly)."""
        x, y, theta = (float(p) for p in pose)
        if not all(math.isfinite(p) for p in (x, y, theta)):
            raise ValueError(f"reset pose must be finite (x, y, theta), got {pose!r}")
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:] = self._rest_qpos
        a = self.ids.root_qpos
        d.qpos[a : a + 3] = (x, y, self._rest_z)
        d.qpos[a + 3 : a + 7] = _quat_mul(_yaw_quat(theta), self._rest_quat)
        d.qpos[self._wheel_qpos] = 0.0
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        self._odom = (x, y, theta)
        self._last_wheel_angle = (0.0, 0.0)
        self._applied = (0.0, 0.0)
        c = self.config
        self._faulty_encoders = c.encoder_noise > 0 or c.encoder_dropout > 0 or c.encoder_resolution > 0
        s = c.fault_seed if seed is None else int(seed)
        self._rng = np.random.default_rng(s)
        self._push_rng = np.random.default_rng([s, 1])  # its own stream: pushes never shift the noise
        self._push_until, self._push_wrench = -1.0, (0.0,) * 6
        self._last_rates = (0.0, 0.0)
        self._count_rates = (0.0, 0.0)
        self._timed_faults = c.payload_change[0] >= 0 or c.push[0] >= 0 or c.random_push[0] > 0
        self._set_payload(c.payload_mass)
        self.n_steps = 0
        for i, (n, hook) in enumerate(self._resets):  # each its own stream: adding one never shifts another
            _call(n, "reset", hook, np.random.default_rng([s, 2, i]))
        if self._sense:
            self._sensed = self._sensed_rates()

    def step(self, torques) -> None:
        """Apply wheel torques (τ_l, τ_r) [N m] for one sampling period Δ.

        Torques beyond ±torque_limit saturate (as a real motor does); `applied_torques` tells what was applied.
        """
        tl, tr = float(torques[0]), float(torques[1])
        if not (math.isfinite(tl) and math.isfinite(tr)):
            raise ValueError(f"wheel torques must be finite, got (tau_l, tau_r) = ({tl!r}, {tr!r})")
        if self._actuate:  # the mismatches between the controller's torques and the motors' (before saturation)
            tl, tr = self._actuated(tl, tr)
        lim = self.config.torque_limit
        tl = min(max(tl, -lim), lim)
        tr = min(max(tr, -lim), lim)
        d = self.data
        al, ar = self.ids.actuators
        d.ctrl[al] = tl
        d.ctrl[ar] = tr
        self._applied = (tl, tr)
        if self._timed_faults:
            self._timed_fault_updates()
        mujoco.mj_step(self.model, d, nstep=self.n_substeps)
        self.n_steps += 1
        if self._warning_counts.any():  # detected within the step: an unstable simulation stops here
            raise PlantWarning(self.n_steps, self.warnings())
        self._update_odometry()
        if self._sense:
            self._sensed = self._sensed_rates()

    def _actuated(self, tl: float, tr: float) -> tuple[float, float]:
        t = np.array((tl, tr))
        for n, hook in self._actuate:
            t = _pair(n, "actuate", _call(n, "actuate", hook, t))
        return float(t[0]), float(t[1])

    def _sensed_rates(self) -> tuple[float, float]:
        """The encoders' rates after each ``sense`` mismatch, once per control step (a delay line advances once)."""
        r = np.array(read_wheel_rates(self.data, self.ids))
        for n, hook in self._sense:
            r = _pair(n, "sense", _call(n, "sense", hook, r))
        return float(r[0]), float(r[1])

    def _set_payload(self, mass: float) -> None:
        m = self.model
        m.body_mass[self._payload] = mass
        m.body_inertia[self._payload] = (mass * 0.04 / 6.0,) * 3  # a 0.2 m cube

    def _timed_fault_updates(self) -> None:
        """Faults that start at a time: the payload change (a step in mass) and the push (a force pulse)."""
        c, t = self.config, float(self.data.time)
        tc, mass = c.payload_change
        if 0 <= tc <= t + 1e-12 and self.model.body_mass[self._payload] != mass:
            self._set_payload(mass)
        t0, dur, fx, fy, tz = c.push
        on = 0 <= t0 <= t + 1e-12 and t < t0 + dur - 1e-12
        wrench = (fx, fy, 0.0, 0.0, 0.0, tz) if on else (0.0,) * 6
        rate, rdur, fmax, tmax = c.random_push
        if rate > 0:
            if t >= self._push_until - 1e-12 and self._push_rng.random() < rate * self.dt:
                f, tq = self._push_rng.uniform(-1.0, 1.0, 2) * (fmax, tmax)
                xm = self.data.xmat[self.ids.chassis]  # the chassis y axis in world: column 1 of the rotation
                self._push_until = t + rdur
                self._push_wrench = (f * xm[1], f * xm[4], 0.0, 0.0, 0.0, tq)
            if t < self._push_until - 1e-12:
                wrench = tuple(a + b for a, b in zip(wrench, self._push_wrench, strict=True))
        self.data.xfrc_applied[self.ids.chassis] = wrench

    def _update_odometry(self) -> None:
        """Dead reckoning from the encoder angles over one period (exact for a constant-curvature arc)."""
        q = self.data.qpos
        al, ar = float(q[self._wql]), float(q[self._wqr])
        counts = self.config.encoder_resolution
        if counts > 0:  # whole encoder counts: the angle the encoder reports
            quantum = 2.0 * math.pi / counts
            al, ar = math.floor(al / quantum) * quantum, math.floor(ar / quantum) * quantum
        dphi_l, dphi_r = al - self._last_wheel_angle[0], ar - self._last_wheel_angle[1]
        self._last_wheel_angle = (al, ar)
        if counts > 0:  # the rates such an encoder reports: counts over the last period
            self._count_rates = (dphi_l / self.dt, dphi_r / self.dt)
        ds, dth = wheel_twist(dphi_l, dphi_r, self.params.r, self.params.b)
        x, y, th = self._odom
        mid = th + 0.5 * dth
        self._odom = (x + ds * math.cos(mid), y + ds * math.sin(mid), th + dth)

    # --------------------------------------------------------------------------------------- reading
    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def applied_torques(self) -> tuple[float, float]:
        """The torques (τ_l, τ_r) applied in the last step, after saturation [N m]."""
        return self._applied

    def wheel_rates(self) -> tuple[float, float]:
        """Encoder reading: (φ̇_l, φ̇_r) [rad/s], positive forward (with the configured encoder faults)."""
        rates = self._sensed if self._sense else read_wheel_rates(self.data, self.ids)
        if self._faulty_encoders:
            c = self.config
            if c.encoder_resolution > 0:  # counts over the last period instead of the instantaneous rate
                rates = self._count_rates
            noise = self._rng.normal(0.0, c.encoder_noise, 2) if c.encoder_noise > 0 else (0.0, 0.0)
            drop = self._rng.random(2) < c.encoder_dropout if c.encoder_dropout > 0 else (False, False)
            rates = tuple(self._last_rates[i] if drop[i] else rates[i] + float(noise[i]) for i in range(2))
            self._last_rates = rates
        return rates

    def encoder_velocity(self) -> tuple[float, float]:
        """(v, ω) of P implied by the encoders: v = r(φ̇_r + φ̇_l)/2, ω = r(φ̇_r − φ̇_l)/(2b)."""
        wl, wr = self.wheel_rates()
        return wheel_twist(wl, wr, self.params.r, self.params.b)

    def odometry_pose(self) -> tuple[float, float, float]:
        """Pose (x, y, θ) of P dead-reckoned from the encoders since the last reset."""
        return self._odom

    def true_pose(self) -> tuple[float, float, float]:
        """Ground truth (x, y, θ) of P; θ is the yaw of the chassis (unwrapped only within (−π, π])."""
        return read_true_pose(self.data, self.ids)

    def true_velocity(self) -> tuple[float, float]:
        """Ground truth (v, ω) of P: forward speed along the chassis x axis, yaw rate about its z axis."""
        return read_true_velocity(self.data, self.ids)

    def tilt(self) -> float:
        """Angle between the chassis z axis and the floor normal (world z) [rad]; tipping over shows here."""
        return read_tilt(self.data, self.ids)

    @property
    def body_names(self) -> list[str]:
        """The robot's bodies (everything but the world), in `body_poses` order."""
        m = self.model
        return [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(1, m.nbody)]

    def body_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """World positions (nbody−1, 3) and quaternions (nbody−1, 4; MuJoCo's w, x, y, z) of the robot's bodies.

        After `mj_step`, xpos/xquat still describe the state one physics step back; `mj_kinematics` brings
        them to the current qpos (it writes only position-derived fields, so the simulation is unchanged).
        """
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.xpos[1:].copy(), self.data.xquat[1:].copy()

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised since the last reset, by name (empty when all is well)."""
        out = {}
        for i, w in enumerate(self.data.warning):
            if w.number:
                out[mujoco.mjtWarning(i).name] = int(w.number)
        return out


def _call(name: str, hook: str, fn, arg):
    try:
        return fn(arg)
    except MismatchFailed:
        raise
    except Exception as exc:
        raise MismatchFailed(name, hook, exc) from exc


def _pair(name: str, hook: str, value) -> np.ndarray:
    """A hook's (left, right) pair as floats, or `MismatchFailed` naming the mismatch and what it returned."""
    try:
        out = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        out = None
    if out is None or out.shape != (2,) or not np.isfinite(out).all():
        raise MismatchFailed(name, hook, f"must return two finite numbers (left, right), got {value!r}")
    return out


def _yaw(w: float, x: float, y: float, z: float) -> float:
    """Yaw [rad] of the unit quaternion (w, x, y, z): the heading of its x axis in the world x-y plane."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _yaw_quat(theta: float) -> tuple[float, float, float, float]:
    return (math.cos(0.5 * theta), 0.0, 0.0, math.sin(0.5 * theta))


def _quat_mul(p, q) -> tuple[float, float, float, float]:
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    )
