"""The velocity-command sequences of the paper's section 4.

- eq. (27): the supervised-drive pattern, 1000 steps, fed to the VNC for 500 training cycles;
- eq. (28): the velocity test after training (ramps, holds and one jump), 1000 steps.

Each function returns an array of shape (1000, 2): column 0 is v_d [m/s], column 1 is ω_d [rad/s];
row i−1 holds step i of the paper (i = 1..1000).
"""

from __future__ import annotations

import numpy as np

N_STEPS = 1000


def supervised_drive() -> np.ndarray:
    """Eq. (27): v_d(i) = 0.5[cos(6π(i−1)/1000 + π) + 1] e^{−0.001 i},
    ω_d(i) = [cos(6π(i−1)/1000 + π) + 1] sin((i−1)/40), i = 1..1000."""
    i = np.arange(1, N_STEPS + 1, dtype=float)
    bump = np.cos(6.0 * np.pi * (i - 1.0) / 1000.0 + np.pi) + 1.0
    v = 0.5 * bump * np.exp(-0.001 * i)
    w = bump * np.sin((i - 1.0) / 40.0)
    return np.column_stack((v, w))


def velocity_test() -> np.ndarray:
    """Eq. (28): the piecewise velocity pattern (v_t2, ω_t2), i = 1..1000."""
    i = np.arange(1, N_STEPS + 1, dtype=float)
    v = np.select(
        [i <= 300, i <= 600, i <= 700, i <= 900],
        [0.002 * i, 0.6, 1.0, 3.1 - 0.003 * i],
        default=0.4,
    )
    w = np.select(
        [i <= 300, i <= 600, i <= 700, i <= 900],
        [-0.002 * i, -0.6, -1.0, 0.003 * i - 3.1],
        default=-0.4,
    )
    return np.column_stack((v, w))


PATTERNS = {"eq27": supervised_drive, "eq28": velocity_test}
"""Command patterns by name."""
