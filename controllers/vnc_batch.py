"""N VNCs stepped together: the controllers' arrays in (N, ...) arrays, one compiled call
(`wmr_sim.controllers.vnc_kernel.step_batch`) per control step for all of them, for every design and option set.

Each member runs the same compiled `_step_one` as a single `VNC` (kernel "compiled"), so a member's weights and
torques equal that VNC's bit for bit; members may differ in seed and in any setting but the networks' shapes. The
plants it drives and the episode loop are `wmr_sim.tasks.batched`'s.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Sequence

import numpy as np
from wmr_sim.controllers import vnc_kernel as K
from wmr_sim.controllers.nominal import NominalModel
from wmr_sim.controllers.vnc import _WEIGHT_CHECK_EVERY, VNC, Buffers, DivergenceError, VNCConfig, make_vnc

from wmr_sim.params import TABLE1, RobotParams


class BatchedVNC:
    """N velocity neuro-controllers (Fig. 3) stepped in one call; member i is `make_vnc(configs[i])` seeded
    `seeds[i]`, of any design and option set (`controllers.vnc.DESIGN_TABLE`).

    The members are `VNC`s whose arrays are rows of the batch's (`VNC._bind`): the kernel steps them together, and
    what runs in Python for one controller runs for each member alike (IDHP's least squares before the step, the
    excitation after it), so a member's weights and torques equal a single compiled `VNC`'s bit for bit.

    Args:
        configs: one `VNCConfig` for all members or one per member (equal network shapes and `learning`).
        seeds: the members' seeds (their initial weights are those of `VNC(..., rng=default_rng(seed))`).
        dt, params: Δ [s] and the Table 1 parameters of each member's nominal model (eqs. (7)-(11)), whose B
            follows its config's model_b.
    """

    def __init__(
        self,
        configs: VNCConfig | Sequence[VNCConfig],
        *,
        seeds: Sequence[int],
        dt: float = 0.02,
        params: RobotParams = TABLE1,
    ) -> None:
        seeds = [int(s) for s in seeds]
        if not seeds:
            raise ValueError("BatchedVNC needs at least one seed")
        if isinstance(configs, VNCConfig):
            configs = [configs] * len(seeds)
        configs = list(configs)
        if len(configs) != len(seeds):
            raise ValueError(f"BatchedVNC got {len(configs)} configs for {len(seeds)} seeds")
        vncs = []
        for c, s in zip(configs, seeds, strict=True):
            model = NominalModel(params=params, dt=dt, b_convention=c.model_b)
            vncs.append(make_vnc(dataclasses.replace(c, kernel="compiled"), model=model, rng=np.random.default_rng(s)))
        self._init_from(vncs)
        self.configs, self.seeds = configs, seeds

    @classmethod
    def from_vncs(cls, vncs: Sequence[VNC]) -> BatchedVNC:
        """A batch holding copies of existing (compiled) controllers' weights and learning-step counts."""
        if any(not v._compiled for v in vncs):
            raise ValueError("BatchedVNC.from_vncs takes compiled VNCs (VNCConfig.kernel = 'compiled')")
        self = cls.__new__(cls)
        self._init_from([copy.deepcopy(v) for v in vncs])
        self.configs, self.seeds = [v.config for v in vncs], [None] * len(vncs)
        return self

    def _init_from(self, vncs: list[VNC]) -> None:
        shapes = {tuple(b.shape for b in v._buf) for v in vncs}
        learning = {v.learning for v in vncs}
        if len(shapes) != 1 or len(learning) != 1:
            raise ValueError(
                "BatchedVNC members must share their networks' shapes (hidden_action, hidden_critic, the design's "
                f"critic, the options' inputs) and learning; got {len(shapes)} shapes, learning {sorted(learning)}"
            )
        self.n = n = len(vncs)
        self.members = vncs
        """The members (their arrays are views of the batch's)."""
        self.learning = vncs[0].learning
        self._buf = Buffers(np.stack([v._buf.W for v in vncs]), np.stack([v._buf.S for v in vncs]))
        for i, v in enumerate(vncs):
            v._bind(Buffers(self._buf.W[i], self._buf.S[i]))
        d = int(self._buf.S[0, K.P_DIAG]) + K.D_OUT  # every member's torques: the same place in its S row
        self._out = self._buf.S[:, d : d + 2]
        self.n_updates = np.array([v.n_updates for v in vncs], dtype=np.int64)
        """Learning steps taken by each member."""
        self._status = np.zeros(n, dtype=np.int64)
        self._learn = np.zeros(n, dtype=np.bool_)
        self.active = np.ones(n, dtype=np.bool_)
        """Members still running (False once a member has diverged)."""
        self.failures: dict[int, tuple[str, object]] = {}
        """Member → (quantity, value) of its DivergenceError, named as `VNC` names them."""
        self._identifying = [i for i, v in enumerate(vncs) if v.identified is not None]
        self._exciting = [i for i, v in enumerate(vncs) if v.excites]
        self.wants_preview = any(v.wants_preview for v in vncs)
        """Whether `act` should be given R_d(n+1)."""
        self._held = np.zeros(n, dtype=np.bool_)

    def reset(self) -> None:
        """Start a new episode for every member (weights kept)."""
        for v in self.members:
            v.reset()
        self._held[:] = False

    def act(self, R: np.ndarray, R_d: np.ndarray, R_next: np.ndarray | None = None) -> np.ndarray:
        """Torques (N, 2) [N m] for measurements R (N, 2), commands R_d (N, 2) and, for members with preview, the
        next commands R_d(n+1) (N, 2; R_d held when None): `VNC.act` for each member.

        A member that fails here is recorded in `failures`, set inactive, and gets zero torques.
        Returns an internal buffer, valid until the next call.
        """
        learning = self.learning
        learn = self._learn
        np.logical_and(self._held, self.active, out=learn)
        learn &= learning
        for i in self._identifying:
            if learn[i]:
                try:
                    learn[i] = self.members[i]._identify(float(R[i, 0]), float(R[i, 1]))
                except DivergenceError as exc:
                    self._fail(i, exc)
                    learn[i] = False
        n_fail = K.step_batch(
            self._buf.W,
            self._buf.S,
            R,
            R_d,
            R_d if R_next is None else R_next,
            self.active,
            learn,
            learning,
            _WEIGHT_CHECK_EVERY,
            self._status,
            self.n_updates,
        )
        if n_fail:
            for i in np.flatnonzero(self.active & (self._status != K.OK)):
                self._fail(int(i), self.members[i].divergence(int(self._status[i])))
        if learning:
            self._held |= self.active
            for i in self._exciting:
                if self.active[i]:
                    self.members[i]._excite()
        return self._out

    def _fail(self, i: int, exc: DivergenceError) -> None:
        self.failures[i] = (exc.quantity, exc.value)
        self.active[i] = False
        self._out[i] = 0.0

    def check_weights(self) -> list[int]:
        """`VNC.check_weights` for every active member; those that fail are recorded and stopped (returned)."""
        out = []
        for i in np.flatnonzero(self.active):
            try:
                self.members[i].check_weights()
            except DivergenceError as exc:
                self._fail(int(i), exc)
                out.append(int(i))
        return out

    # ---------------------------------------------------------------------------------- members
    def state_dict(self, i: int) -> dict[str, np.ndarray]:
        """Member i's `VNC.state_dict`."""
        out = self.members[i].state_dict()
        out["n_updates"] = np.array(self.n_updates[i], dtype=np.int64)
        return out

    def member(self, i: int) -> VNC:
        """A `VNC` holding a copy of member i's state (to save, test or keep training alone)."""
        vnc = make_vnc(self.members[i].config, model=self.members[i].model, rng=np.random.default_rng(0))
        vnc.load_state_dict(self.state_dict(i))
        return vnc

    def last_signals(self, i: int) -> dict[str, object]:
        """Member i's U(n), λ(n), λ°(n), λ°(n+1) of its last learning step (`VNC.last_*`)."""
        v = self.members[i]
        return {
            "last_utility": v.last_utility,
            "last_lam": v.last_lam,
            "last_lam_target": v.last_lam_target,
            "last_lam_next": v.last_lam_next,
        }
