"""Bring your own controller: a sliding-mode velocity loop and a Stanley path tracker, written outside the
testbed's packages. Nothing here imports MuJoCo or the testbed's internals: a factory takes the context the
testbed hands it (`wmr_sim.registry.ControllerContext`) and returns an object with the protocol's methods
(`wmr_sim.controllers.protocols`).

Run them (from this folder, or give the file's path: ``examples/my_controllers.py:make_smc``):

    wmr velocity-test --loop my_controllers:make_smc
    wmr drive --loop my_controllers:make_smc --posture my_controllers:make_stanley --path cosine
    wmr compare --quick --controllers dhp,my_controllers:make_smc,kanayama,my_controllers:make_stanley

Options come from a settings file's ``[controllers."my_controllers:make_smc"]`` table (``gain``, ``boundary``).
"""

from __future__ import annotations

import math

import numpy as np


class SlidingModeLoop:
    """Sliding-mode control of (v, ω) on the nominal model (eq. (7)): the surface s = R_d − R, the accelerations
    λ s + k sat(s / φ), turned into wheel torques through the model's inertia; the plant clips the torques."""

    def __init__(self, params, *, torque_limit: float, rate: float = 8.0, gain=(0.6, 1.2), boundary=(0.05, 0.1)):
        self.p, self.limit, self.rate = params, float(torque_limit), float(rate)
        self.gain, self.boundary = tuple(map(float, gain)), tuple(map(float, boundary))
        self.s = (0.0, 0.0)

    def reset(self) -> None:
        self.s = (0.0, 0.0)

    def act(self, R, R_d):
        p = self.p
        v, w = float(R[0]), float(R[1])
        s = (float(R_d[0]) - v, float(R_d[1]) - w)
        sat = [max(-1.0, min(1.0, si / phi)) for si, phi in zip(s, self.boundary, strict=True)]
        a = [self.rate * si + k * q for si, k, q in zip(s, self.gain, sat, strict=True)]
        total = p.r * (p.M11 * a[0] - p.mc * p.d * w * w)  # τ_l + τ_r
        diff = p.r / p.b * (p.M22 * a[1] + p.mc * p.d * w * v)  # τ_r − τ_l
        self.s = s
        return 0.5 * (total - diff), 0.5 * (total + diff)

    def signals(self) -> dict[str, float]:
        """Shown in the Rerun recording under signals/loop."""
        return {"s_v": self.s[0], "s_w": self.s[1]}


def make_smc(ctx):
    """A sliding-mode velocity loop on the controllers' model (a sweep's [model] axes perturb it)."""
    opts = dict(ctx.options)
    return SlidingModeLoop(ctx.model_params, torque_limit=ctx.torque_limit, **opts)


make_smc.version = "1"  # change it when the loop changes: a sweep then reruns its cells


class Stanley:
    """Stanley's steering law on the arc-line smoothed path: heading error + atan(k e / v), turned into ω_d."""

    def __init__(self, smoothed, *, v_ref: float, k: float = 2.0, turn_gain: float = 3.0, w_max: float = 2.0):
        self.pts = np.asarray(smoothed, dtype=float)
        seg = np.diff(self.pts, axis=0)
        self.s = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
        self.v_ref, self.k, self.turn_gain, self.w_max = float(v_ref), float(k), float(turn_gain), float(w_max)

    def reset(self, pose) -> None:
        """Stateless: the segment comes from the planner's projection (context.s_robot)."""

    def command(self, pose, planned, context):
        x, y, th = (float(q) for q in pose)
        j = int(np.clip(np.searchsorted(self.s, context.s_robot, side="right") - 1, 0, len(self.pts) - 2))
        (ax, ay), (bx, by) = self.pts[j], self.pts[j + 1]
        dx, dy = bx - ax, by - ay
        e = ((x - ax) * -dy + (y - ay) * dx) / math.hypot(dx, dy)  # > 0: left of the path
        v = min(self.v_ref, max(0.05, context.remaining))
        delta = _wrap(math.atan2(dy, dx) - th) - math.atan2(self.k * e, v)
        return v, max(-self.w_max, min(self.w_max, self.turn_gain * delta))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def make_stanley(ctx):
    """A Stanley path tracker on the planner's smoothed path."""
    return Stanley(ctx.smoothed, v_ref=ctx.settings.planner.v_ref, **dict(ctx.options))


make_stanley.kind = "posture"
