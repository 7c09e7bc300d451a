"""`wmr bench`: the per-control-step cost of the program's loops, measured in one process and one run.

(a) the MuJoCo plant alone, constant torques;
(b) plant + VNC acting, learning off;
(c) plant + VNC learning — the supervised-drive step (eq. (27));
(d) the autonomous-drive step: planner + PNC + VNC (learning) + plant.

Each is the median over `repeats` of `steps` control steps, the four interleaved repeat by repeat so a
machine whose speed drifts affects them alike; the ratios (c)/(a) and (d)/(a) are what to compare
across machines. Interleaved with them (key ``more_us_per_step``): (c) with the reference VNC step
(`VNCConfig.kernel = "reference"`, Python and numpy) instead of the compiled one, and both VNC steps
alone, fed a recorded drive without a plant (what learning itself costs: (a) depends on the state the
robot is driven through, so (c) − (a) mixes the controller's cost with the plant's), and the same for each
other adaptive-critic design (HDP, GDHP, ADHDP, IDHP, each in its compiled step at its tuned rates; and with
preview + memory, `controllers.adp.design_config`: ``ratio_c_design_plus_over_a``, ``…_learning_alone…``); and (c)
with each of the VNC's option sets (`controllers.adp.VARIANTS`, key ``ratio_c_variant_over_a``; their
learning step alone ``ratio_variant_learning_alone_over_a``: (c) also moves with the states the untrained
controller drives the plant through).

``batched`` (`run_batched`): throughput in control steps per second (robot-steps: N robots × steps) of
N robots trained in one process (`wmr_sim.tasks.batched`) for N = 1, 4, 16, 64 against the nominal plant
and MuJoCo, and its ratio to the single-robot path (`wmr_sim.tasks.episodes.supervised_drive`, one VNC, one
plant). Everything runs in one thread, so the ratio is per core. Timings only: nothing here asserts
anything.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from wmr_sim.controllers.adp import VARIANTS, design_config, tuned_config
from wmr_sim.controllers.inverse_model import InverseModelConfig, InverseVelocityModel
from wmr_sim.controllers.nominal import NominalModel
from wmr_sim.controllers.planner import Planner, PlannerConfig
from wmr_sim.controllers.pnc import PNC
from wmr_sim.controllers.protocols import DivergenceError
from wmr_sim.controllers.vnc import VNC, VNCConfig, make_vnc
from wmr_sim.controllers.vnc_batch import BatchedVNC
from wmr_sim.plant.mujoco_plant import Plant
from wmr_sim.tasks import episodes
from wmr_sim.tasks.batched import MujocoBatch, NominalBatch, supervised_drive_batch
from wmr_sim.tasks.commands import supervised_drive
from wmr_sim.tasks.nominal_plant import NominalPlant


def _loop_plant(plant: Plant, steps: int) -> None:
    plant.reset()
    for _ in range(steps):
        plant.encoder_velocity()
        plant.step((1.0, 1.2))


def _loop_vnc(plant: Plant, vnc: VNC, commands: np.ndarray, steps: int) -> None:
    plant.reset()
    vnc.reset()
    preview = getattr(vnc, "wants_preview", False)  # as `run_velocity_episode` feeds a VNC with preview
    for n in range(steps):
        if preview:
            vnc.set_preview(commands[(n + 1) % len(commands) :])
        plant.step(vnc.act(plant.encoder_velocity(), commands[n % len(commands)]))


def _alone(vnc: VNC, measured: np.ndarray, commands: np.ndarray, steps: int):
    """The timed loop `_loop_vnc_alone` of `vnc`, each call from the state it has now."""
    first = vnc.state_dict()
    return lambda: _loop_vnc_alone(vnc, first, measured, commands, steps)


def _loop_drive(plant: Plant, vnc: VNC, pnc: PNC, planner: Planner, steps: int) -> None:
    plant.reset()
    vnc.reset()
    pnc.reset((0.0, 0.0, 0.0))
    planner.reset()
    for _ in range(steps):
        pose = plant.odometry_pose()
        plan = planner.plan(pose)
        Rd = pnc.command(pose, plan.planned)
        plant.step(vnc.act(plant.encoder_velocity(), Rd))


def _loop_vnc_alone(vnc: VNC, first: dict, measured: np.ndarray, commands: np.ndarray, steps: int) -> None:
    """`steps` learning steps fed a recorded drive, each call from the controller's state `first` (open loop, learning
    on and on from one call to the next could diverge, and each repeat would time different work). The replay does not
    answer the controller's torques, so a fast learner can still diverge within one call (the preconditioned
    variants do): it is then put back to `first` and the count goes on — the timing is of the step's arithmetic,
    which a divergence does not change."""
    vnc.load_state_dict(first)
    preview = getattr(vnc, "wants_preview", False)
    for n in range(steps):
        if preview:
            vnc.set_preview(commands[(n + 1) % len(commands) :])
        try:
            vnc.act(measured[n % len(measured)], commands[n % len(commands)])
        except DivergenceError:
            vnc.load_state_dict(first)


def run(*, steps: int = 1000, repeats: int = 5, seed: int = 0, batched: bool = True) -> dict:
    """Measure (a)-(d); returns µs per control step for each, their ratios and a 500-cycle estimate.

    Also the reference VNC step in (c) and both VNC steps alone (``more_us_per_step``), the compiled
    step's first call (numba compiles it once per machine, then loads it from its cache), and, with
    `batched`, `run_batched` with as many nominal steps as `steps` and a tenth of them on MuJoCo.
    """
    plant = Plant()
    commands = supervised_drive()
    model = NominalModel(dt=plant.dt)
    t0 = time.perf_counter()
    learning = VNC(VNCConfig(), model=model, rng=np.random.default_rng(seed))
    learning.act((0.0, 0.0), (0.0, 0.0))
    first_call_s = time.perf_counter() - t0
    learning.reset()
    frozen = VNC(VNCConfig(learning=False), model=model, rng=np.random.default_rng(seed))
    reference = VNC(VNCConfig(kernel="reference"), model=model, rng=np.random.default_rng(seed))
    driving = VNC(VNCConfig(), model=model, rng=np.random.default_rng(seed))
    inverse = InverseVelocityModel(InverseModelConfig(), dt=plant.dt, rng=np.random.default_rng(seed))
    pnc = PNC(inverse)  # untrained weights: the cost is the same
    planner = Planner(np.array([[0.0, 0.0], [1000.0, 0.0]]), PlannerConfig(), dt=plant.dt)
    loops = {
        "a_plant": lambda: _loop_plant(plant, steps),
        "b_plant_vnc_acting": lambda: _loop_vnc(plant, frozen, commands, steps),
        "c_plant_vnc_learning": lambda: _loop_vnc(plant, learning, commands, steps),
        "d_autonomous_drive": lambda: _loop_drive(plant, driving, pnc, planner, steps),
    }
    more = _more_loops(plant, model, reference, commands, steps, seed)
    loops.update(more)
    med = _median_us(loops, steps, repeats)
    out = _ratios({k: med[k] for k in loops if k not in more}, {k: med[k] for k in more}, len(commands))
    out.update(vnc_kernel_first_call_s=first_call_s, steps=steps, repeats=repeats)
    if batched:
        out["batched"] = run_batched(
            steps_nominal=steps, steps_mujoco=max(10, steps // 10), repeats=min(repeats, 3), seed=seed
        )
    return out


def _more_loops(plant, model, reference, commands, steps: int, seed: int) -> dict:
    """The measurements beside (a)-(d): (c) with the `reference` step, both VNC steps alone on the measurements the
    VNCs see in (c) (replayed without a plant), each other design alone and with its plus options, and (c) and alone
    for each of the VNC's named option sets (`controllers.adp.VARIANTS`)."""
    measured = np.empty((steps, 2))
    plant.reset()
    probe = VNC(VNCConfig(), model=model, rng=np.random.default_rng(seed))
    for n in range(steps):
        measured[n] = plant.encoder_velocity()
        plant.step(probe.act(measured[n], commands[n % len(commands)]))
    alone_fast = VNC(VNCConfig(), model=model, rng=np.random.default_rng(seed))
    alone_ref = VNC(VNCConfig(kernel="reference"), model=model, rng=np.random.default_rng(seed))
    more = {
        "c_reference_kernel": lambda: _loop_vnc(plant, reference, commands, steps),
        "vnc_learning_alone": _alone(alone_fast, measured, commands, steps),
        "vnc_learning_alone_reference": _alone(alone_ref, measured, commands, steps),
    }
    for design in DESIGNS_BESIDE_DHP:  # the other adaptive-critic designs (`controllers.adp`)
        other = make_vnc(tuned_config(VNCConfig(), design), model=model, rng=np.random.default_rng(seed))
        more[f"{design}_learning_alone"] = _alone(other, measured, commands, steps)
        cfg = design_config(VNCConfig(), f"{design}_plus")  # with preview + memory, at its plus rates
        plus = make_vnc(cfg, model=model, rng=np.random.default_rng(seed))
        more[f"c_{design}_plus"] = lambda p=plus: _loop_vnc(plant, p, commands, steps)
        alone = make_vnc(cfg, model=model, rng=np.random.default_rng(seed))
        more[f"{design}_plus_learning_alone"] = _alone(alone, measured, commands, steps)
    for name, opts in VARIANTS.items():  # the VNC's options (`controllers.vnc`): (c) with each
        plus = make_vnc(VNCConfig(**opts), model=model, rng=np.random.default_rng(seed))
        more[f"c_dhp_{name}"] = lambda p=plus: _loop_vnc(plant, p, commands, steps)
        alone = make_vnc(VNCConfig(**opts), model=model, rng=np.random.default_rng(seed))
        more[f"dhp_{name}_learning_alone"] = _alone(alone, measured, commands, steps)
    return more


DESIGNS_BESIDE_DHP = ("hdp", "gdhp", "adhdp", "idhp")
"""The adaptive-critic designs `run` times beside DHP."""


def _median_us(loops: dict, steps: int, repeats: int) -> dict[str, float]:
    """Each loop's median µs per control step over `repeats` (after one warm-up run of each), interleaved."""
    for fn in loops.values():  # warm-up
        fn()
    times: dict[str, list[float]] = {k: [] for k in loops}
    for _ in range(repeats):
        for name, fn in loops.items():
            t0 = time.perf_counter()
            fn()
            times[name].append((time.perf_counter() - t0) / steps * 1e6)
    return {k: statistics.median(v) for k, v in times.items()}


def _ratios(us: dict, extra: dict, cycle_steps: int) -> dict:
    """`run`'s result from the medians of (a)-(d) (`us`) and of the other measurements (`extra`): each over (a)."""
    a = us["a_plant"]
    d = DESIGNS_BESIDE_DHP
    return {
        "us_per_step": us,
        "ratio_c_over_a": us["c_plant_vnc_learning"] / a,
        "ratio_d_over_a": us["d_autonomous_drive"] / a,
        "supervised_drive_500_cycles_s": us["c_plant_vnc_learning"] * 500 * cycle_steps / 1e6,
        "more_us_per_step": extra,
        "ratio_c_reference_kernel_over_a": extra["c_reference_kernel"] / a,
        "ratio_vnc_learning_alone_over_a": extra["vnc_learning_alone"] / a,
        "ratio_design_learning_alone_over_a": {x: extra[f"{x}_learning_alone"] / a for x in d},
        "ratio_c_design_plus_over_a": {x: extra[f"c_{x}_plus"] / a for x in d},
        "ratio_design_plus_learning_alone_over_a": {x: extra[f"{x}_plus_learning_alone"] / a for x in d},
        "ratio_c_variant_over_a": {name: extra[f"c_dhp_{name}"] / a for name in VARIANTS},
        "ratio_variant_learning_alone_over_a": {name: extra[f"dhp_{name}_learning_alone"] / a for name in VARIANTS},
    }


def _time(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def run_batched(
    *,
    ns: tuple[int, ...] = (1, 4, 16, 64),
    steps_nominal: int = 1000,
    steps_mujoco: int = 100,
    repeats: int = 3,
    seed: int = 0,
    numpy_backend: bool = True,
) -> dict:
    """Throughput (robot control steps per second) of eq. (27) training, N robots at once against one.

    For each plant ("nominal": eq. (7) by RK4; "mujoco"), the single-robot path (`supervised_drive` with
    one compiled VNC and one `NominalPlant` or `Plant`) and `supervised_drive_batch` for each N in `ns`
    run `steps_*` control steps (one cycle of the eq. (27) commands, truncated), interleaved repeat by
    repeat; the median time is reported. ``per_core_ratio`` = batched / single throughput (one thread).
    """

    cfg = VNCConfig()
    model = NominalModel()
    cases: dict[str, tuple[int, int, object]] = {}  # name -> (robots, steps, fn)
    for plant_name, steps in (("nominal", steps_nominal), ("mujoco", steps_mujoco)):
        cmd = supervised_drive()[:steps]
        single_plant = NominalPlant() if plant_name == "nominal" else Plant()
        single_vnc = VNC(cfg, model=model, rng=np.random.default_rng(seed))
        cases[f"{plant_name}/single"] = (
            1,
            steps,
            lambda p=single_plant, v=single_vnc, c=cmd: episodes.supervised_drive(p, v, c, cycles=1),
        )
        backends: tuple = ("numba", "numpy") if numpy_backend else ("numba",)
        if plant_name == "mujoco":
            backends = (None,)
        for backend in backends:
            for n in ns:
                plants = NominalBatch(n, backend=backend) if plant_name == "nominal" else MujocoBatch(n)
                vnc = BatchedVNC(cfg, seeds=range(seed, seed + n))
                tag = f"{plant_name}/batched" if backend in (None, "numba") else f"{plant_name}/batched_numpy"
                cases[f"{tag}/{n}"] = (
                    n,
                    steps,
                    lambda p=plants, v=vnc, c=cmd: supervised_drive_batch(p, v, c, cycles=1),
                )
    for _, _, fn in cases.values():  # warm-up (and compilation, once per machine)
        fn()
    times: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(repeats):
        for k, (_, _, fn) in cases.items():
            times[k].append(_time(fn))
    rate = {k: cases[k][0] * cases[k][1] / statistics.median(v) for k, v in times.items()}
    out: dict = {"steps": {"nominal": steps_nominal, "mujoco": steps_mujoco}, "repeats": repeats}
    for plant_name in ("nominal", "mujoco"):
        single = rate[f"{plant_name}/single"]
        res: dict = {"single_steps_per_s": single}
        for tag in ("batched", "batched_numpy"):
            rows = {
                str(n): {
                    "steps_per_s": rate[f"{plant_name}/{tag}/{n}"],
                    "per_core_ratio": rate[f"{plant_name}/{tag}/{n}"] / single,
                }
                for n in ns
                if f"{plant_name}/{tag}/{n}" in rate
            }
            if rows:
                res[tag] = rows
        out[plant_name] = res
    return out


def report_md(m: dict) -> str:
    """report.md of `wmr bench --out`: µs per control step of (a)–(d), the ratios, and what learning alone costs
    per design and option set (each over (a), the plant alone)."""
    us = m["us_per_step"]
    names = {
        "a_plant": "(a) the MuJoCo plant alone",
        "b_plant_vnc_acting": "(b) + VNC acting",
        "c_plant_vnc_learning": "(c) + VNC learning (supervised drive, eq. (27))",
        "d_autonomous_drive": "(d) the autonomous-drive step (planner, PNC, VNC learning, plant)",
    }
    lines = [
        "# Control-step cost (`wmr bench`)",
        "",
        f"Median of {m['repeats']} repeats of {m['steps']} control steps each, (a)–(d) interleaved; compare ratios, "
        "not microseconds, across machines.",
        "",
        "| loop | µs per control step | over (a) |",
        "| --- | --- | --- |",
        *(f"| {names[k]} | {us[k]:.1f} | {us[k] / us['a_plant']:.2f} |" for k in names),
        "",
        f"500 cycles of supervised drive at (c): {m['supervised_drive_500_cycles_s']:.0f} s; the VNC kernel's first "
        f"call (compile or cache load): {m['vnc_kernel_first_call_s']:.1f} s.",
        "",
        "| learning alone, over (a) | plain | with preview + memory |",
        "| --- | --- | --- |",
        f"| dhp | {m['ratio_vnc_learning_alone_over_a']:.3f} | — |",
        *(
            f"| {d} | {m['ratio_design_learning_alone_over_a'][d]:.3f} | "
            f"{m['ratio_design_plus_learning_alone_over_a'][d]:.3f} |"
            for d in m["ratio_design_learning_alone_over_a"]
        ),
        *(f"| dhp_{v} | {r:.3f} | — |" for v, r in m["ratio_variant_learning_alone_over_a"].items()),
        "",
        f"The reference (numpy) step in (c): {m['ratio_c_reference_kernel_over_a']:.2f} × (a).",
    ]
    if "batched" in m:
        lines += ["", *_batched_md(m["batched"])]
    return "\n".join(lines) + "\n"


def _batched_md(b: dict) -> list[str]:
    """The table of `run_batched`: per plant and path, robot control steps per second per core over one VNC on one
    plant, for each N."""
    ns = sorted(
        {
            int(n)
            for plant in ("nominal", "mujoco")
            for tag in ("batched", "batched_numpy")
            for n in b[plant].get(tag, {})
        }
    )
    paths = {
        ("nominal", "batched"): "nominal model (eq. (7), compiled RK4)",
        ("nominal", "batched_numpy"): "nominal model (numpy RK4)",
        ("mujoco", "batched"): "MuJoCo (one MjData each)",
    }
    lines = [
        f"Many robots in one process (`wmr_sim.tasks.batched`: N VNCs in one compiled call against N plants), eq. (27) "
        f"training, {b['steps']['nominal']} steps on the nominal model and {b['steps']['mujoco']} on MuJoCo, median of "
        f"{b['repeats']} repeats: robot control steps per second, each over one VNC driving one plant of the same kind "
        "(one thread, so a per-core ratio).",
        "",
        "| plant | one robot [steps/s] | " + " | ".join(f"N = {n}" for n in ns) + " |",
        "| --- | --- | " + " | ".join("---" for _ in ns) + " |",
    ]
    for (plant, tag), label in paths.items():
        rows = b[plant].get(tag)
        if not rows:
            continue
        cells = [
            f"{rows[str(n)]['per_core_ratio']:.2f}× ({rows[str(n)]['steps_per_s']:.0f})" if str(n) in rows else "—"
            for n in ns
        ]
        lines.append(f"| {label} | {b[plant]['single_steps_per_s']:.0f} | " + " | ".join(cells) + " |")
    return lines
