"""The mismatch protocol, as types: what `wmr_sim.plant.mujoco_plant.Plant` calls on a mismatch (every hook optional;
`wmr_sim.plant.mismatches` says when each runs, and the built-ins).

Units and frames: torques (τ_l, τ_r) [N m] and wheel rates (φ̇_l, φ̇_r) [rad/s] are float arrays of shape (2,), left
first (the wheel at +y of the chassis: x forward, z up), positive rolling the robot forward. A hook returns a new
array (or the one it got); anything else than two finite numbers fails the episode naming the mismatch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from collections.abc import Mapping

Pair = NDArray[np.float64]
"""(left, right), shape (2,)."""


@runtime_checkable
class Edits(Protocol):
    def edit(self, spec: Any) -> None:
        """Change the `mujoco.MjSpec` of the robot and its scene before it is compiled (once, as the plant is built)."""


@runtime_checkable
class Resets(Protocol):
    def reset(self, rng: np.random.Generator) -> None:
        """Start an episode; `rng` is this mismatch's own stream, seeded from the plant's reset seed."""


@runtime_checkable
class Actuates(Protocol):
    def actuate(self, torques: Pair) -> Pair:
        """The torques the motors get, from the controller's (each control step, before the motors saturate)."""


@runtime_checkable
class Senses(Protocol):
    def sense(self, wheel_rates: Pair) -> Pair:
        """The rates the encoders report, from the wheels' simulated ones (each control step, once)."""


class MismatchContext(Protocol):
    """What a factory receives (`wmr_sim.registry.MismatchContext`)."""

    @property
    def name(self) -> str: ...
    @property
    def options(self) -> Mapping[str, Any]: ...
    @property
    def settings(self) -> Any: ...
    @property
    def dt(self) -> float: ...
    @property
    def seed(self) -> int: ...


HOOKS = ("edit", "reset", "actuate", "sense")
"""The hooks a mismatch may have (at least one)."""
