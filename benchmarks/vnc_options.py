"""How the VNC's options (preview, memory, effort, utility weights; `controllers.vnc`) were chosen for
configs/dhp-plus.toml and configs/dhp-smooth.toml, and each design's rates with them (`controllers.adp.PLUS_TUNED`):
.venv/bin/python benchmarks/vnc_options.py [CYCLES] [SEED,...] [VARIANT,...] [WORKERS]

Each variant trains every seed for CYCLES (500) eq. (27) cycles on MuJoCo as `wmr train` does, then is tested as
`wmr compare` tests DHP (learning on): eq. (27) RMS v, ω of the last training cycle, eq. (28) total and settled RMS
and torque rate, and eq. (28) with the 256-count encoder of the atlas' sensing axis. Prints a line per variant
and seed and the means; writes runs/vnc_options_<variants>.json. The targets it was run against: eq. (27) RMS v
≤ 0.002 m/s and ω ≤ 0.007 rad/s; eq. (28) settled v, ω ≤ 0.001 with a torque rate no higher than PI's.
"""

import json
import sys
import time
from pathlib import Path

import numpy as np

VARIANTS: dict[str, dict] = {
    "dhp": {},
    "preview": {"preview": True},
    "preview_a1.6": {"preview": True, "alpha": 1.6},
    "memory": {"memory": True},
    "effort": {"effort": 1e-5, "effort_state": False},
    "preview_memory": {"preview": True, "memory": True},
    "preview_memory_a1.6": {"preview": True, "memory": True, "alpha": 1.6},
    "preview_memory_effort": {"preview": True, "memory": True, "effort": 1e-5, "effort_state": False},
    "pm_a1.6": {"preview": True, "memory": True, "alpha": 1.6},
    "pm_xs2.5": {"preview": True, "memory": True, "input_scale": (2.5, 1.0, 2.5, 1.0)},
    "pm_e3e-5": {"preview": True, "memory": True, "effort": 3e-5, "effort_state": False},
    "pm_e1e-4": {"preview": True, "memory": True, "effort": 1e-4, "effort_state": False},
    "pm_a1.6_e3e-5": {"preview": True, "memory": True, "alpha": 1.6, "effort": 3e-5, "effort_state": False},
    "pm_xs2.5_a0.5": {"preview": True, "memory": True, "input_scale": (2.5, 1.0, 2.5, 1.0), "alpha": 0.5},
    "pm_xs2_a0.6": {"preview": True, "memory": True, "input_scale": (2.0, 1.0, 2.0, 1.0), "alpha": 0.6},
    "pm_xs2.5_b0.1": {"preview": True, "memory": True, "input_scale": (2.5, 1.0, 2.5, 1.0), "beta": 0.1},
    "p_xs2.5": {"preview": True, "input_scale": (2.5, 1.0, 2.5, 1.0)},
    # effort with u(n−1) as a state (`effort_state`); the effort rows above treat it as exogenous
    "pm_es1e-5": {"preview": True, "memory": True, "effort": 1e-5, "effort_state": True},
    "pm_es1e-6": {"preview": True, "memory": True, "effort": 1e-6, "effort_state": True},
    "pm_es3e-5": {"preview": True, "memory": True, "effort": 3e-5, "effort_state": True},
    "pm_es1e-4": {"preview": True, "memory": True, "effort": 1e-4, "effort_state": True},
    "pm_es1e-3": {"preview": True, "memory": True, "effort": 1e-3, "effort_state": True},
    "fast_es1e-5": {
        "preview": True,
        "memory": True,
        "effort": 1e-5,
        "effort_state": True,
        "input_scale": (2.5, 1.0, 2.5, 1.0),
    },
}


def _designs() -> None:
    """Every design at its tuned rates (`controllers.adp.TUNED`), without and with preview + memory (<design>_plus)."""
    from wmr_sim.controllers.adp import TUNED

    for design in ("idhp", "gdhp", "hdp", "adhdp"):
        VARIANTS[design] = {"design": design, **TUNED[design]}
        VARIANTS[f"{design}_plus"] = {**VARIANTS[design], "preview": True, "memory": True}

    # with the options at DHP-plus's critic rate β 0.01 (the designs' tuned β diverged with them: GDHP's J target
    # passed max_weight in the first cycle for 2 of 3 seeds at β 0.1)
    VARIANTS["gdhp_plus_b0.01"] = {**VARIANTS["gdhp_plus"], "beta": 0.01}
    VARIANTS["hdp_plus_b0.01"] = {**VARIANTS["hdp_plus"], "beta": 0.01}
    VARIANTS["adhdp_plus_b0.001"] = {**VARIANTS["adhdp_plus"], "beta": 0.001}


_designs()
# the v error weighed q_v in U (`utility_weights`): the v channel learns ~1/120 as fast as ω through B̄ᵀλ
for _qv in (2.0, 3.0, 10.0, 30.0):
    VARIANTS[f"pm_qv{_qv:g}"] = {"preview": True, "memory": True, "utility_weights": (_qv, 1.0)}
VARIANTS["pm_qv3_a0.4"] = {**VARIANTS["pm_qv3"], "alpha": 0.4}
VARIANTS["pm_qw0.5"] = {"preview": True, "memory": True, "utility_weights": (1.0, 0.5)}
VARIANTS["pm_qw2"] = {"preview": True, "memory": True, "utility_weights": (1.0, 2.0)}
# u(n−1) as a state (the λ_p unit of B̄'s size), with the v channel helped
_ES = {"preview": True, "memory": True, "effort": 1e-6, "effort_state": True}
VARIANTS["pm_es1e-7"] = {**_ES, "effort": 1e-7}
VARIANTS["es_qv3"] = {**_ES, "utility_weights": (3.0, 1.0)}
VARIANTS["es_qv10"] = {**_ES, "utility_weights": (10.0, 1.0)}
VARIANTS["es_xs2.5"] = {**_ES, "input_scale": (2.5, 1.0, 2.5, 1.0)}
VARIANTS["es_qz1e-3"] = {**_ES, "memory_weight": 1e-3}
VARIANTS["es_a1.6"] = {**_ES, "alpha": 1.6}
# v seen × 2.5 with u(n−1) a state: eq. (27) below 0.002, but eq. (28) rings in v while it learns: slower rates
_ESX = {**_ES, "input_scale": (2.5, 1.0, 2.5, 1.0)}
VARIANTS["es_xs2.5_a0.4"] = {**_ESX, "alpha": 0.4}
VARIANTS["es_xs2.5_a0.2"] = {**_ESX, "alpha": 0.2}
VARIANTS["es_xs2.5_b0.001"] = {**_ESX, "beta": 0.001}
VARIANTS["es_xs2.5_e1e-5"] = {**_ESX, "effort": 1e-5}
VARIANTS["es_a0.4"] = {**_ES, "alpha": 0.4}
VARIANTS["es_xs2.5_qz0"] = {**_ESX, "memory_weight": 0.0}
# u(n−1) a state without the error integral (a second integrator beside the one u(n) ≈ u(n−1) + … makes)
_PES = {"preview": True, "effort": 1e-6, "effort_state": True}
VARIANTS["p_es"] = _PES
VARIANTS["p_es_xs2.5"] = {**_PES, "input_scale": (2.5, 1.0, 2.5, 1.0)}
VARIANTS["p_es1e-5_xs2.5"] = {**_PES, "effort": 1e-5, "input_scale": (2.5, 1.0, 2.5, 1.0)}
VARIANTS["p_es_qv3"] = {**_PES, "utility_weights": (3.0, 1.0)}
VARIANTS["es_only"] = {"effort": 1e-6, "effort_state": True}
VARIANTS["p_es_q32"] = {**_PES, "utility_weights": (3.0, 2.0)}
VARIANTS["p_es_q22"] = {**_PES, "utility_weights": (2.0, 2.0)}
VARIANTS["pm_qw2_qv2"] = {"preview": True, "memory": True, "utility_weights": (2.0, 2.0)}
VARIANTS["pm_qv3_qw0.5"] = {"preview": True, "memory": True, "utility_weights": (3.0, 0.5)}
VARIANTS["gdhp_plus_b0.02"] = {**VARIANTS["gdhp_plus"], "beta": 0.02}
VARIANTS["gdhp_plus_w0.2"] = {**VARIANTS["gdhp_plus"], "beta": 0.01, "gdhp_weight": 0.2}


def run(task: dict) -> dict:
    import dataclasses

    from wmr_sim.controllers.vnc import DivergenceError

    from wmr_sim.settings import Settings
    from wmr_sim.studies.experiments import make_plant, make_vnc
    from wmr_sim.tasks import commands as cmd
    from wmr_sim.tasks.episodes import PlantFault, run_velocity_episode
    from wmr_sim.tasks.rows import velocity_row

    s = Settings()
    s = dataclasses.replace(s, vnc=dataclasses.replace(s.vnc, **VARIANTS[task["variant"]]))
    plant = make_plant(s)
    vnc = make_vnc(s, seed=task["seed"])
    eq27 = cmd.supervised_drive()
    t0 = time.perf_counter()
    out = dict(task)
    try:
        for _ in range(task["cycles"]):
            ep = run_velocity_episode(plant, vnc, eq27)
        out["eq27_rms_v"], out["eq27_rms_w"] = (float(x) for x in ep.rms)
    except (DivergenceError, PlantFault) as exc:
        return {**out, "diverged": str(exc)[:200], "wall_s": time.perf_counter() - t0}

    def tester():  # the trained controller, learning on, without the training's excitation (IDHP's)
        import numpy as np

        t = type(vnc)(dataclasses.replace(vnc.config, excitation=0.0), model=vnc.model, rng=np.random.default_rng(0))
        t.load_state_dict(vnc.state_dict())
        return t

    row = velocity_row(plant, tester(), cmd.PATTERNS["eq28"](), "encoder")
    for k in ("rms_v", "rms_w", "rms_v_settled", "rms_w_settled", "torque_rate_rms"):
        out[f"eq28_{k}"] = row[k]
    coarse = make_plant(dataclasses.replace(s, plant=dataclasses.replace(s.plant, encoder_resolution=256)))
    row = velocity_row(coarse, tester(), cmd.PATTERNS["eq28"](), "encoder")
    out["eq28_256_rms_v_settled"], out["eq28_256_rms_w_settled"] = row["rms_v_settled"], row["rms_w_settled"]
    out["wall_s"] = time.perf_counter() - t0
    return out


def main() -> None:
    from wmr_sim.io.pool import run_tasks

    cycles = int(sys.argv[1]) if len(sys.argv) > 1 else 500
    seeds = [int(x) for x in sys.argv[2].split(",")] if len(sys.argv) > 2 else [0, 1, 2]
    names = sys.argv[3].split(",") if len(sys.argv) > 3 else list(VARIANTS)
    workers = int(sys.argv[4]) if len(sys.argv) > 4 else 2
    tasks = [dict(variant=v, seed=s, cycles=cycles) for v in names for s in seeds]
    rows: list[dict] = []

    def done(r):
        rows.append(r)
        if "diverged" in r:
            return f"{r['variant']} seed {r['seed']}: DIVERGED {r['diverged'][:80]}"
        return (
            f"{r['variant']} seed {r['seed']}: eq27 {r['eq27_rms_v']:.4f}/{r['eq27_rms_w']:.4f} eq28 settled "
            f"{r['eq28_rms_v_settled']:.4f}/{r['eq28_rms_w_settled']:.4f} rate {r['eq28_torque_rate_rms']:.2f} "
            f"256: {r['eq28_256_rms_v_settled']:.4f}/{r['eq28_256_rms_w_settled']:.4f}"
        )

    run_tasks(run, tasks, workers, done, tag="options")
    keys = [k for k in rows[0] if k.startswith("eq")] if rows else []
    summary = {}
    for v in names:
        ok = [r for r in rows if r["variant"] == v and "diverged" not in r]
        summary[v] = {"diverged": sum(1 for r in rows if r["variant"] == v and "diverged" in r)}
        for k in keys:
            vals = [r[k] for r in ok if k in r]
            summary[v][k] = float(np.mean(vals)) if vals else float("nan")
        s = summary[v]
        g = lambda k: s.get(k, np.nan)  # noqa: E731
        print(
            f"{v:24s} diverged {s['diverged']}/{len(seeds)}  eq27 {g('eq27_rms_v'):.4f}/{g('eq27_rms_w'):.4f}  "
            f"eq28 {g('eq28_rms_v'):.4f}/{g('eq28_rms_w'):.4f} settled {g('eq28_rms_v_settled'):.4f}/"
            f"{g('eq28_rms_w_settled'):.4f}  rate {g('eq28_torque_rate_rms'):.2f}  256-count settled "
            f"{g('eq28_256_rms_v_settled'):.4f}/{g('eq28_256_rms_w_settled'):.4f}"
        )
    Path("runs").mkdir(exist_ok=True)
    Path(f"runs/vnc_options_{'_'.join(names)}.json").write_text(
        json.dumps({"cycles": cycles, "seeds": seeds, "rows": rows, "summary": summary}, indent=1)
    )


if __name__ == "__main__":
    main()
