"""Constraint metrics (`wmr_sim.tasks.metrics.constraint_metrics`): hand cases, and what the episodes record."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from wmr_sim.params import TABLE1
from wmr_sim.settings import ConfigError, ConstraintSettings, build
from wmr_sim.tasks import commands as cmd
from wmr_sim.tasks.episodes import run_velocity_episode
from wmr_sim.tasks.metrics import CONSTRAINT_METRICS, constraint_metrics
from wmr_sim.tasks.nominal_plant import NominalPlant

R_, B_ = TABLE1.r, TABLE1.b


def test_hand_cases():
    limits = ConstraintSettings(torque_limit=40.0, wheel_speed_limit=10.0, lateral_accel_limit=1.0)
    ep = SimpleNamespace(
        # v = 1.0, ω = 2.0: |vω| = 2 > 1; wheels (1 ∓ 0.53)/0.125 = 3.76 and 12.24 rad/s: the right one > 10
        R_true=np.array([[1.0, 2.0], [0.5, 0.0], [0.5, 1.0], [0.0, 0.0]]),
        torque_requested=np.array([[10.0, -41.0], [40.0, 40.0], [0.0, 0.0], [-50.0, 0.0]]),
    )
    m = constraint_metrics(ep, limits, r=R_, b=B_)
    assert set(m) == set(CONSTRAINT_METRICS)
    assert m["torque_limit_violations"] == 2 and m["torque_limit_fraction"] == pytest.approx(0.5)  # ±40 is allowed
    assert m["wheel_speed_violations"] == 1 and m["lateral_accel_violations"] == 1
    assert m["lateral_accel_fraction"] == pytest.approx(0.25)


def test_episodes_record_the_requested_torque_before_saturation():
    class Greedy:  # asks for far more than the motors give
        def reset(self):
            pass

        def act(self, R, R_d):
            return 100.0, 100.0

    ep = run_velocity_episode(NominalPlant(), Greedy(), cmd.velocity_test()[:20])
    assert np.all(ep.torque_requested == 100.0) and np.all(np.abs(ep.torque) <= 40.0)
    m = constraint_metrics(ep, ConstraintSettings(), r=R_, b=B_)
    assert m["torque_limit_fraction"] == 1.0


def test_constraint_settings_are_validated_and_read_from_toml():
    assert build({"constraints": {"wheel_speed_limit": 8.0}}).constraints.wheel_speed_limit == 8.0
    with pytest.raises(ConfigError, match="constraints.lateral_accel_limit"):
        build({"constraints": {"lateral_accel_limit": -1.0}})
