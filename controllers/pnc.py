"""The posture neuro-controller (PNC) of paper section 3.2: a frozen copy of the inverse velocity model.

At the end of supervised drive PNC duplicates the specialised inverse velocity model's weights; in
autonomous drive they stay constant. At step n it maps the planned poses for n+1 and n+2 (eq. (26)) and
the fed-back poses n, n−1, …, n−5 (odometry) to the velocity commands (v_d(n), ω_d(n)): the active outputs
of the linear (eq. (21)) and angular (eq. (22)) nets. Never imports MuJoCo.
"""

from __future__ import annotations

import copy
from collections import deque

import numpy as np
from wmr_sim.controllers.inverse_model import N_PAST, InverseVelocityModel


class PNC:
    """Posture controller interface: ``reset(pose)``, then ``command(pose, planned) -> (v_d, ω_d)`` each step."""

    name = "pnc"

    def __init__(self, model: InverseVelocityModel) -> None:
        self.model = copy.deepcopy(model)  # "PNC duplicates the neural weights"; frozen from here on
        self._history: deque = deque(maxlen=N_PAST + 1)
        self.next_command: tuple[float, float] | None = None
        """The dummy outputs (v_d(n+1), ω_d(n+1)) of the last `command`: the preview a VNC with
        `VNCConfig.preview` is given in autonomous drive."""

    def reset(self, pose) -> None:
        """Start an episode at rest at `pose`: the past poses all equal it (as at a supervised cycle's start)."""
        self.next_command = None
        self._history.clear()
        for _ in range(N_PAST + 1):
            self._history.append(tuple(float(q) for q in pose))

    def command(self, pose, planned: np.ndarray, context=None) -> tuple[float, float]:
        """(v_d(n), ω_d(n)) from the present pose (x, y, θ), and planned (2, 3) poses for n+1, n+2."""
        self._history.append(tuple(float(q) for q in pose))
        window = np.vstack([np.array(self._history), np.asarray(planned, dtype=float)])
        # planned headings continue the fed-back (unwrapped) heading, so dθ stays small
        now, self.next_command = self.model.infer_both(window)
        return now
