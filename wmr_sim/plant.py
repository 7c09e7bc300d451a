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
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import mujoco
import numpy as np

from wmr_sim.params import TABLE1, RobotParams

MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
"""The folder holding `wmr.xml` and `scene.xml`."""

DEFAULT_SCENE = MODELS_DIR / "scene.xml"

_TORQUE_LIMIT_NAME = ("left_motor", "right_motor")

PHYSICS_TIMESTEP = 0.002
"""The MJCF's `<option timestep>` [s]; `Plant` checks Δ against the loaded model's own value as well."""


@dataclass(frozen=True)
class PlantConfig:
    """Settings of the MuJoCo plant. Defaults are the nominal robot of models/README.md.

    The friction terms are what the nominal model of eq. (7) leaves out (F in eq. (1)); slope brings in
    G; payload changes the mass and inertia the controller's model assumes.
    """

    dt: float = 0.02
    """Sampling period Δ [s]; must be a whole multiple of the physics timestep (2 ms, `PHYSICS_TIMESTEP`)."""
    floor_friction: float = 1.0
    """Sliding friction coefficient of every wheel-floor contact (the floor has contact priority)."""
    wheel_damping: float = 0.02
    """Viscous damping of each rear-wheel bearing [N m s/rad]."""
    wheel_frictionloss: float = 0.05
    """Coulomb friction (MuJoCo frictionloss) of each rear-wheel bearing [N m]."""
    caster_swivel_damping: float = 0.01
    """Viscous damping of each caster's swivel hinge [N m s/rad]."""
    caster_wheel_damping: float = 0.001
    """Viscous damping of each caster wheel's axle [N m s/rad]."""
    payload_mass: float = 0.0
    """Extra mass carried on the chassis [kg] (0: none)."""
    payload_pos: tuple[float, float, float] = (0.1, 0.0, 0.2)
    """Payload centre of mass in P's frame (x forward, y left, z up) [m]."""
    slope: float = 0.0
    """Floor slope [rad]: the floor rises toward world +x (gravity tilted, the floor stays the plane z=0)."""
    torque_limit: float = 40.0
    """Saturation of each wheel motor [N m] (actuator ctrlrange)."""
    # ---- faults (issue 9; all off by default) ----
    encoder_noise: float = 0.0
    """Standard deviation of Gaussian noise on each wheel-rate reading [rad/s]."""
    encoder_dropout: float = 0.0
    """Probability per reading that an encoder repeats its previous value (a missed sample)."""
    fault_seed: int = 0
    """Seed of the encoder faults' random numbers (re-seeded at every reset, so episodes repeat exactly)."""
    slip_patch: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.1)
    """A low-friction floor patch (centre x, centre y, half length x, half width y [m], friction); no patch
    while the half sizes are 0."""
    payload_change: tuple[float, float] = (-1.0, 0.0)
    """(time [s], mass [kg]): the payload mass jumps to `mass` at `time` (off while time < 0)."""
    push: tuple[float, float, float, float, float] = (-1.0, 0.0, 0.0, 0.0, 0.0)
    """(time [s], duration [s], force x, force y [N, world], yaw torque [N m]) on the chassis (off while time < 0)."""
    random_push: tuple[float, float, float, float] = (0.0, 0.1, 0.0, 0.0)
    """Random impulses (τ_d of eq. (1)): (rate [1/s], duration [s], max lateral force [N], max yaw torque [N m]).
    Pushes start at random control steps (probability rate·Δ each), sideways in the chassis frame with a force
    and a yaw torque drawn uniformly from ±max; seeded by `fault_seed`. Off while the rate is 0."""
    # ---- sensing and geometry errors (issue 7) ----
    encoder_resolution: int = 0
    """Encoder counts per wheel revolution (0: ideal). Rates and odometry then come from whole counts over
    each period (quantisation: odometry drifts)."""
    wheel_radius_error: float = 0.0
    """Relative error of the physical rear-wheel radius: the collision spheres have radius r (1 + error) while
    the encoders, odometry and every controller's model assume r of Table 1."""

    def __post_init__(self) -> None:
        _check_finite_range("dt", self.dt, 1e-4, 1.0)
        substeps_for(self.dt, PHYSICS_TIMESTEP)  # checked here too, so bad settings fail before any work
        _check_finite_range("floor_friction", self.floor_friction, 0.0, 10.0)
        _check_finite_range("wheel_damping", self.wheel_damping, 0.0, 100.0)
        _check_finite_range("wheel_frictionloss", self.wheel_frictionloss, 0.0, 100.0)
        _check_finite_range("caster_swivel_damping", self.caster_swivel_damping, 0.0, 100.0)
        _check_finite_range("caster_wheel_damping", self.caster_wheel_damping, 0.0, 100.0)
        _check_finite_range("payload_mass", self.payload_mass, 0.0, 1000.0)
        _check_finite_range("slope", self.slope, -0.5, 0.5)
        _check_finite_range("torque_limit", self.torque_limit, 0.0, 1000.0)
        _check_finite_range("encoder_noise", self.encoder_noise, 0.0, 100.0)
        _check_finite_range("encoder_dropout", self.encoder_dropout, 0.0, 1.0)
        _check_finite_range("wheel_radius_error", self.wheel_radius_error, -0.2, 0.2)
        res = self.encoder_resolution
        if isinstance(res, bool) or not isinstance(res, int) or not 0 <= res <= 10_000_000:
            raise ValueError(
                f"PlantConfig.encoder_resolution must be an integer in [0, 10000000] counts/rev, got {res!r}"
            )
        if len(self.random_push) != 4:
            raise ValueError(f"PlantConfig.random_push must have 4 entries, got {self.random_push!r}")
        for i, (v, hi) in enumerate(zip(self.random_push, (1000.0, 100.0, 1e5, 1e5), strict=True)):
            _check_finite_range(f"random_push[{i}]", v, 0.0, hi)
        if isinstance(self.fault_seed, bool) or not isinstance(self.fault_seed, int) or self.fault_seed < 0:
            raise ValueError(f"PlantConfig.fault_seed must be an integer >= 0, got {self.fault_seed!r}")
        for name, n in (("slip_patch", 5), ("payload_change", 2), ("push", 5)):
            vals = getattr(self, name)
            if len(vals) != n:
                raise ValueError(f"PlantConfig.{name} must have {n} entries, got {vals!r}")
            for i, v in enumerate(vals):
                _check_finite_range(f"{name}[{i}]", v, -1e4, 1e4)
        _check_finite_range("slip_patch[4] (friction)", self.slip_patch[4], 0.0, 10.0)
        _check_finite_range("payload_change[1] (mass)", self.payload_change[1], 0.0, 1000.0)
        _check_finite_range("push[1] (duration)", self.push[1], 0.0, 1e4)
        if len(self.payload_pos) != 3:
            raise ValueError(f"PlantConfig.payload_pos must have 3 entries (x, y, z), got {self.payload_pos!r}")
        for i, value in enumerate(self.payload_pos):
            _check_finite_range(f"payload_pos[{i}]", value, -2.0, 2.0)

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))


class PlantWarning(RuntimeError):
    """MuJoCo raised a warning (an unstable or invalid simulation) during a control step."""

    def __init__(self, step: int, warnings: dict[str, int]) -> None:
        self.step, self.warnings = step, warnings
        super().__init__(f"MuJoCo warning in control step {step}: {warnings}")


def _check_finite_range(name: str, value: float, lo: float, hi: float) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"PlantConfig.{name} must be a finite number, got {value!r}")
    if not lo <= value <= hi:
        raise ValueError(f"PlantConfig.{name} = {value!r} is outside the allowed range [{lo}, {hi}]")


def substeps_for(dt: float, timestep: float) -> int:
    """Number of physics steps in one sampling period; raises if Δ is not a whole multiple of the timestep."""
    k = round(dt / timestep)
    if k < 1 or abs(k * timestep - dt) > 1e-9 * max(1.0, dt):
        raise ValueError(
            f"sampling period dt = {dt!r} s is not a whole multiple of the physics timestep {timestep!r} s "
            f"(allowed: k x {timestep} s for an integer k >= 1)"
        )
    return k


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
    ) -> None:
        self.config = config if config is not None else PlantConfig()
        self.params = params
        path = Path(model_path) if model_path is not None else DEFAULT_SCENE
        if not path.is_file():
            raise FileNotFoundError(f"MJCF model file not found: {str(path)!r}")
        self.model = mujoco.MjModel.from_xml_path(str(path))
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

        def jid(n: str) -> int:
            i = mujoco.mj_name2id(m, name.mjOBJ_JOINT, n)
            if i < 0:
                raise ValueError(f"the MJCF model has no joint named {n!r}")
            return i

        self._root = jid("root")
        self._root_qpos = int(m.jnt_qposadr[self._root])
        self._root_dof = int(m.jnt_dofadr[self._root])
        self._wheel_joints = (jid("left_wheel"), jid("right_wheel"))
        self._wheel_qpos = np.array([m.jnt_qposadr[j] for j in self._wheel_joints])
        self._wql, self._wqr = (int(i) for i in self._wheel_qpos)
        self._wdl, self._wdr = (int(m.jnt_dofadr[j]) for j in self._wheel_joints)
        self._wheel_dof = np.array([m.jnt_dofadr[j] for j in self._wheel_joints])
        self._swivel_dof = np.array([m.jnt_dofadr[jid(f"{s}_caster_swivel")] for s in ("left", "right")])
        self._caster_wheel_dof = np.array([m.jnt_dofadr[jid(f"{s}_caster_wheel")] for s in ("left", "right")])
        self._actuators = []
        for n in _TORQUE_LIMIT_NAME:
            i = mujoco.mj_name2id(m, name.mjOBJ_ACTUATOR, n)
            if i < 0:
                raise ValueError(f"the MJCF model has no actuator named {n!r}")
            self._actuators.append(i)
        self._floor = mujoco.mj_name2id(m, name.mjOBJ_GEOM, "floor")
        self._patch = mujoco.mj_name2id(m, name.mjOBJ_GEOM, "slip_patch")
        self._payload = mujoco.mj_name2id(m, name.mjOBJ_BODY, "payload")
        self._chassis = mujoco.mj_name2id(m, name.mjOBJ_BODY, "chassis")
        if min(self._floor, self._payload, self._chassis) < 0:
            raise ValueError("the MJCF model must name a geom 'floor' and bodies 'chassis' and 'payload'")
        self._wheel_geoms = [mujoco.mj_name2id(m, name.mjOBJ_GEOM, f"{s}_wheel_collision") for s in ("left", "right")]

    def _apply_config(self) -> None:
        """Write the settings into model fields (no XML editing)."""
        m, c = self.model, self.config
        m.geom_friction[self._floor, 0] = c.floor_friction
        m.dof_damping[self._wheel_dof] = c.wheel_damping
        m.dof_frictionloss[self._wheel_dof] = c.wheel_frictionloss
        m.dof_damping[self._swivel_dof] = c.caster_swivel_damping
        m.dof_damping[self._caster_wheel_dof] = c.caster_wheel_damping
        for a in self._actuators:
            m.actuator_ctrlrange[a] = (-c.torque_limit, c.torque_limit)
        # Payload: a point-like box of 0.2 m side at payload_pos (its own inertia keeps MuJoCo's checks happy).
        mp = c.payload_mass
        m.body_pos[self._payload] = c.payload_pos
        m.body_mass[self._payload] = mp
        m.body_inertia[self._payload] = (mp * 0.04 / 6.0,) * 3
        g = float(np.linalg.norm(m.opt.gravity))
        m.opt.gravity[:] = (-g * math.sin(c.slope), 0.0, -g * math.cos(c.slope))
        if c.wheel_radius_error != 0.0:
            if min(self._wheel_geoms) < 0:
                raise ValueError("PlantConfig.wheel_radius_error needs geoms 'left/right_wheel_collision'")
            radius = self.params.r * (1.0 + c.wheel_radius_error)
            for g_id in self._wheel_geoms:
                m.geom_size[g_id, 0] = radius
                m.geom_rbound[g_id] = radius
        cx, cy, hx, hy, mu = c.slip_patch
        if hx > 0 and hy > 0:
            if self._patch < 0:
                raise ValueError("PlantConfig.slip_patch needs a geom named 'slip_patch' in the scene")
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
        self._rest_z = float(q[self._root_qpos + 2])
        # keep the settled pitch/roll, drop any yaw so reset() can impose its own heading
        w, x, y, z = q[self._root_qpos + 3 : self._root_qpos + 7]
        yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        self._rest_quat = _quat_mul(_yaw_quat(-yaw), (w, x, y, z))
        self._rest_qpos = q

    # ------------------------------------------------------------------------------------- interface
    def reset(self, pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        """Put the robot at rest with P at (x, y) and heading θ [rad]; odometry starts from this pose."""
        x, y, theta = (float(p) for p in pose)
        if not all(math.isfinite(p) for p in (x, y, theta)):
            raise ValueError(f"reset pose must be finite (x, y, theta), got {pose!r}")
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:] = self._rest_qpos
        a = self._root_qpos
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
        self._rng = np.random.default_rng(c.fault_seed)
        self._push_rng = np.random.default_rng([c.fault_seed, 1])  # its own stream: pushes never shift the noise
        self._push_until, self._push_wrench = -1.0, (0.0,) * 6
        self._last_rates = (0.0, 0.0)
        self._count_rates = (0.0, 0.0)
        self._timed_faults = c.payload_change[0] >= 0 or c.push[0] >= 0 or c.random_push[0] > 0
        self._set_payload(c.payload_mass)
        self.n_steps = 0

    def step(self, torques) -> None:
        """Apply wheel torques (τ_l, τ_r) [N m] for one sampling period Δ.

        Torques beyond ±torque_limit saturate (as a real motor does); `applied_torques` tells what was applied.
        """
        tl, tr = float(torques[0]), float(torques[1])
        if not (math.isfinite(tl) and math.isfinite(tr)):
            raise ValueError(f"wheel torques must be finite, got (tau_l, tau_r) = ({tl!r}, {tr!r})")
        lim = self.config.torque_limit
        tl = min(max(tl, -lim), lim)
        tr = min(max(tr, -lim), lim)
        d = self.data
        d.ctrl[self._actuators[0]] = tl
        d.ctrl[self._actuators[1]] = tr
        self._applied = (tl, tr)
        if self._timed_faults:
            self._timed_fault_updates()
        mujoco.mj_step(self.model, d, nstep=self.n_substeps)
        self.n_steps += 1
        if self._warning_counts.any():  # detected within the step: an unstable simulation stops here
            raise PlantWarning(self.n_steps, self.warnings())
        self._update_odometry()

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
                xm = self.data.xmat[self._chassis]  # the chassis y axis in world: column 1 of the rotation
                self._push_until = t + rdur
                self._push_wrench = (f * xm[1], f * xm[4], 0.0, 0.0, 0.0, tq)
            if t < self._push_until - 1e-12:
                wrench = tuple(a + b for a, b in zip(wrench, self._push_wrench, strict=True))
        self.data.xfrc_applied[self._chassis] = wrench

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
        r, b = self.params.r, self.params.b
        ds = 0.5 * r * (dphi_r + dphi_l)
        dth = 0.5 * r * (dphi_r - dphi_l) / b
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
        q = self.data.qvel
        rates = float(q[self._wdl]), float(q[self._wdr])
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
        r, b = self.params.r, self.params.b
        return 0.5 * r * (wr + wl), 0.5 * r * (wr - wl) / b

    def odometry_pose(self) -> tuple[float, float, float]:
        """Pose (x, y, θ) of P dead-reckoned from the encoders since the last reset."""
        return self._odom

    def true_pose(self) -> tuple[float, float, float]:
        """Ground truth (x, y, θ) of P; θ is the yaw of the chassis (unwrapped only within (−π, π])."""
        a = self._root_qpos
        q = self.data.qpos
        w, x, y, z = q[a + 3 : a + 7]
        yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        return float(q[a]), float(q[a + 1]), yaw

    def true_velocity(self) -> tuple[float, float]:
        """Ground truth (v, ω) of P: forward speed along the chassis x axis, yaw rate about its z axis."""
        a = self._root_dof
        qv = self.data.qvel
        xm = self.data.xmat[self._chassis]  # row-major 3x3 body-to-world rotation
        v = xm[0] * qv[a] + xm[3] * qv[a + 1] + xm[6] * qv[a + 2]
        return float(v), float(qv[a + 5])  # free-joint angular velocity is in the body frame

    def tilt(self) -> float:
        """Angle between the chassis z axis and the floor normal (world z) [rad]; tipping over shows here."""
        zz = float(self.data.xmat[self._chassis][8])
        return math.acos(max(-1.0, min(1.0, zz)))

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
