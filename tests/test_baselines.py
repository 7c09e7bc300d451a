"""Classic velocity loops: PI through B⁻¹ and computed torque, tuned on eq. (27) only."""

import dataclasses

import numpy as np
import pytest
from conftest import Deadbeat
from wmr_sim.controllers.baselines import KI_RATIO_GRID, KP_GRID, ComputedTorqueLoop, PIGains, PIVelocityLoop

from wmr_sim.catalogue.build import tune_velocity_baseline
from wmr_sim.params import TABLE1
from wmr_sim.settings import Settings
from wmr_sim.tasks import commands as cmd
from wmr_sim.tasks.episodes import run_velocity_episode
from wmr_sim.tasks.metrics import one_step_lag_floor
from wmr_sim.tasks.nominal_plant import NominalPlant


def test_pi_maps_force_and_yaw_torque_through_the_inverse_of_b():
    loop = PIVelocityLoop(PIGains(kp=10.0, ki=0.0))
    tl, tr = loop.act((0.0, 0.0), (0.1, 0.0))  # pure v error → equal torques r F / 2
    F = TABLE1.M11 * 10.0 * 0.1
    assert tl == pytest.approx(tr) and tl == pytest.approx(TABLE1.r * F / 2)
    tl, tr = loop.act((0.0, 0.0), (0.0, 0.2))  # pure ω error → opposite torques ± r T / (2b)
    T = TABLE1.M22 * 10.0 * 0.2
    assert tl == pytest.approx(-tr) and tr == pytest.approx(TABLE1.r * T / (2 * TABLE1.b))


def test_anti_windup_stops_the_integral_while_a_motor_saturates():
    loop = PIVelocityLoop(PIGains(kp=50.0, ki=500.0), torque_limit=5.0)
    for _ in range(50):
        tl, tr = loop.act((0.0, 0.0), (1.0, 0.0))  # far beyond what 5 N m can fix in one step
        assert max(abs(tl), abs(tr)) <= 5.0
    assert loop._iv == 0.0  # never integrated while saturated
    unsat = PIVelocityLoop(PIGains(kp=1.0, ki=1.0))
    unsat.act((0.0, 0.0), (0.01, 0.0))
    assert unsat._iv == pytest.approx(0.01 * 0.02)


def test_tuning_uses_eq27_only_and_picks_the_best_of_the_grid():
    st = dataclasses.replace(Settings(), train=dataclasses.replace(Settings().train, plant="nominal"))
    best, tried = tune_velocity_baseline(st, "pi", NominalPlant())
    assert len(tried) == len(KP_GRID) * len(KI_RATIO_GRID)
    scores = [s for _, s in tried]
    assert min(scores) == dict((g, s) for g, s in tried)[best]
    assert np.isfinite(min(scores))


def test_computed_torque_on_the_exact_model_beats_the_one_step_floor():
    """With the nominal plant = the model, inverse dynamics plus the command's change as feedforward
    extrapolates R_d(n+1): the error is the command's second difference, far below the one-step-lag floor
    R_d(n) − R_d(n−1) that a memoryless controller (like the VNC) cannot beat."""
    commands = cmd.supervised_drive()
    ep = run_velocity_episode(NominalPlant(), ComputedTorqueLoop(PIGains(kp=50.0, ki=0.0)), commands)
    fv, fw = one_step_lag_floor(commands)
    ev, ew = ep.rms
    assert ev < 0.1 * fv and ew < 0.1 * fw, (ev, ew, fv, fw)


# ---- posture baselines in the closed loop of tests/test_pnc_fuzzy.py (nominal plant, deadbeat velocity loop)
from wmr_sim.controllers.baselines import Kanayama, PurePursuit  # noqa: E402
from wmr_sim.controllers.planner import Planner, PlannerConfig  # noqa: E402

from wmr_sim.tasks import paths  # noqa: E402
from wmr_sim.tasks.episodes import run_drive_episode  # noqa: E402
from wmr_sim.tasks.metrics import cross_track, overshoot  # noqa: E402


@pytest.mark.parametrize("posture", [PurePursuit(), Kanayama()], ids=["pure_pursuit", "kanayama"])
@pytest.mark.parametrize("name", ["cosine", "decaying_sine", "right_turn"])
def test_posture_baselines_reach_the_end_of_every_built_in_path(posture, name):
    path = paths.get(name)
    planner = Planner(path, PlannerConfig(), dt=0.02)
    ep = run_drive_episode(
        NominalPlant(),
        Deadbeat(),
        posture,
        planner,
        start=paths.start_pose(path),
        time_limit_s=2.0 * planner.smoothed.length / 0.5,
    )
    assert ep.reached_end, ep.failure
    ct = cross_track(ep.pose[:, :2], path)
    # smooth curves: within 3 cm; the right turn is cut by the 0.5 m look-ahead (sagitta-sized excursions)
    assert ct.max() < (0.03 if name != "right_turn" else 0.5), ct.max()
    if name == "right_turn":
        assert overshoot(ep.pose[:, :2], path) < 0.2


def test_pi_removes_a_constant_velocity_error_that_p_alone_leaves():
    """Unmodelled wheel damping b on MuJoCo: a P loop settles where its force balances the damping,
    F = 2 b v / r² (both wheels, ω = 0), i.e. e = 2 b v / (r² M11 Kp); the integral removes it."""
    from wmr_sim.plant.mujoco_plant import Plant, PlantConfig

    b, v, kp = 0.5, 0.4, 20.0
    plant = Plant(PlantConfig(wheel_damping=b))
    commands = np.tile([v, 0.0], (150, 1))
    e_p = v - run_velocity_episode(plant, PIVelocityLoop(PIGains(kp, 0.0)), commands).R_true[-1, 0]
    e_pi = v - run_velocity_episode(plant, PIVelocityLoop(PIGains(kp, 5.0 * kp)), commands).R_true[-1, 0]
    expected = 2 * b * v / (TABLE1.r**2 * TABLE1.M11 * kp)
    assert e_p == pytest.approx(expected, rel=0.3), (e_p, expected)  # rolling and caster losses add a little
    assert abs(e_pi) < 0.05 * expected, (e_pi, expected)


def _circle(radius: float = 2.0, n: int = 200) -> np.ndarray:
    t = np.linspace(0.0, 2.0 * np.pi, n)
    return np.column_stack([radius * np.sin(t), radius * (1.0 - np.cos(t))])  # starts at 0, heading +x


@pytest.mark.parametrize("posture", [PurePursuit, Kanayama], ids=["pure_pursuit", "kanayama"])
@pytest.mark.parametrize("shape", ["line", "circle"])
def test_posture_baselines_reach_the_end_from_offset_starts(posture, shape):
    """A straight line and a circle (radius 2 m), from every start offset of a grid: ±0.3 m sideways and
    ±0.5 rad in heading. The planner steers back; each drive must end within 5 cm of the path."""
    path = np.array([[0.0, 0.0], [6.0, 0.0]]) if shape == "line" else _circle()
    for dy in (-0.3, 0.0, 0.3):
        for dth in (-0.5, 0.0, 0.5):
            planner = Planner(path, PlannerConfig(), dt=0.02)
            ctl = posture() if posture is PurePursuit else posture(dt=0.02)
            ep = run_drive_episode(
                NominalPlant(),
                Deadbeat(),
                ctl,
                planner,
                start=(0.0, dy, dth),
                time_limit_s=3.0 * planner.smoothed.length / 0.5,
            )
            assert ep.reached_end, (dy, dth, ep.failure)
            ct = cross_track(ep.pose[:, :2], path)
            assert ct[-20:].max() < 0.05, (dy, dth, ct[-20:].max())
