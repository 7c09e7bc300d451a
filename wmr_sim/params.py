"""Table 1 of the paper and the quantities derived from it.

This module imports nothing heavy (no mujoco, no numpy) so that both the simulator (`wmr_sim`) and the
controllers (`controllers`, which must never import MuJoCo) can share one source for each number.

Symbols follow the paper (Lin & Yang, Automatica 2008, Table 1 and eq. (1)); the yaw inertia ``I``
that eq. (1) uses but never defines is settled in docs/design.md §2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class RobotParams:
    """Geometry, masses and inertias of the experimental WMR (paper Table 1).

    All units SI. The defaults are the values of Table 1.
    """

    d: float = 0.1
    """Displacement from point P (rear-axle midpoint) along X_c to the body's centre of mass [m] (Table 1)."""
    r: float = 0.125
    """Radius of the motorised (rear) wheels [m] (Table 1)."""
    b: float = 0.265
    """Half length of the rear axle: P to each rear wheel's mid-plane [m] (Table 1)."""
    l: float = 0.8  # noqa: E741  (the paper's symbol)
    """Length of the WMR [m] (Table 1)."""
    mc: float = 110.0
    """Mass of the body, excluding motorised wheels and rotors [kg] (Table 1)."""
    mw: float = 5.0
    """Mass of one motorised wheel and rotor set [kg] (Table 1)."""
    Ic: float = 1.057
    """Yaw inertia of the body without motorised wheels, about its own centre of mass [kg m^2] (Table 1)."""
    Iw: float = 0.004
    """Spin inertia of one motorised wheel and rotor set about its axle [kg m^2] (Table 1)."""
    Im: float = 0.002
    """Inertia of one motorised wheel and rotor set about a diameter [kg m^2] (Table 1)."""

    def __post_init__(self) -> None:
        for name in ("d", "r", "b", "l", "mc", "mw", "Ic", "Iw", "Im"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"RobotParams.{name} must be a finite number, got {value!r}")
            if name != "d" and value <= 0:
                raise ValueError(f"RobotParams.{name} must be > 0, got {value!r}")

    @property
    def m(self) -> float:
        """Total mass m = mc + 2 mw [kg] (below eq. (1))."""
        return self.mc + 2.0 * self.mw

    @property
    def I(self) -> float:  # noqa: E743  (the paper's symbol)
        """Total yaw inertia about P used in M22: I = Ic + mc d^2 + 2 mw b^2 + 2 Im [kg m^2].

        The paper uses ``I`` in M(q) of eq. (1) without defining it; docs/design.md §2 settles it by the
        convention of Yun & Yamamoto (1993).
        """
        return self.Ic + self.mc * self.d**2 + 2.0 * self.mw * self.b**2 + 2.0 * self.Im

    @property
    def M11(self) -> float:
        """M11 = m + 2 Iw / r^2 [kg], the (1,1) entry of the inertia matrix M of eq. (1)."""
        return self.m + 2.0 * self.Iw / self.r**2

    @property
    def M22(self) -> float:
        """M22 = I + 2 b^2 Iw / r^2 [kg m^2], the (2,2) entry of M of eq. (1)."""
        return self.I + 2.0 * self.b**2 * self.Iw / self.r**2

    def eq7_coefficients(self, b_scale: float = 1.0) -> tuple[float, float, float, float]:
        """The four constants of eq. (7), Ṙ = −M⁻¹C R + M⁻¹B u, for B = (b_scale/r)[[1, 1], [−b, b]].

        Returns (cv, cw, bu, bw) = (m_c d / M11, m_c d / M22, b_scale / (r M11), b_scale b / (r M22)), so that
        v̇ = cv ω² + bu (τ_l + τ_r) and ω̇ = −cw ω v + bw (τ_r − τ_l). b_scale is 1 for the physical input
        matrix and 2 for the paper's literal one (docs/design.md §2). The nominal plant and the controllers'
        model both take their constants from here.
        """
        return (
            self.mc * self.d / self.M11,
            self.mc * self.d / self.M22,
            b_scale / (self.r * self.M11),
            b_scale * self.b / (self.r * self.M22),
        )


TABLE1 = RobotParams()
"""The experimental WMR of Table 1."""
