"""How the model-based loops' default weights were chosen: .venv/bin/python benchmarks/model_based_weights.py

The same rule as the classic loops' automatic tuning (`wmr_sim.catalogue.build.tune_velocity_baseline`): one eq. (27)
pass on MuJoCo per grid point, scored RMS v / floor v + RMS ω / floor ω (never eq. (28)); the lowest score is
the default (`controllers.model_based.LQRWeights`, `MPCSettings`). q_v = 1e4, q_w = 1e3 stay fixed: only the
ratios matter, and the torque weight r sets them against the states.
- LQR: r ∈ {1e-5 … 1} × q_int ∈ {1e3 … 1e9};
- MPC (horizon 10, no preview, no rate limit): r ∈ {1e-5 … 1} × the offset-free disturbance filter
  α ∈ {0, 0.1, 0.3, 1}. (The horizon is not a knob here: with the Riccati terminal weight and no constraint
  active the first move is the infinite-horizon LQR's whatever N; N ∈ {5, 10, 20} gave equal scores.)
Ties: among the points within 5 % of the lowest score, the largest r (the gentlest torques), then the lowest score.
Ties: among the points within 5 % of the lowest score, the largest r (the gentlest torques), then the lowest score.
A gain margin of 2 (6 dB, the usual engineering requirement) is asked of every candidate: the same eq. (27) pass
with the controller's model twice too heavy (`model.mass_scale` = `inertia_scale` = 2: every gain doubled) must
still score ≤ 4 (about the one-step-lag floor on each of v and ω); without it the grid picks its edge (q_int 1e9,
α 1), which tracks eq. (27) best on the nominal plant and runs away on the atlas' inertia ×2, 1024-count
encoder and floor-friction 0.8 paths (measured: RMS cross-track 10.1 m, 8.3 m, 2.5 m for the LQR).
eq. (28) is printed beside each point for information only. Prints a table; writes runs/model_based_weights.json.
"""

import dataclasses
import json
import time
from pathlib import Path

from wmr_sim.controllers.model_based import LQRVelocityLoop, LQRWeights, MPCSettings, MPCVelocityLoop
from wmr_sim.controllers.nominal import NominalModel

from wmr_sim.settings import Settings
from wmr_sim.studies.experiments import make_plant
from wmr_sim.tasks import commands as cmd
from wmr_sim.tasks.episodes import run_velocity_episode
from wmr_sim.tasks.metrics import one_step_lag_floor, velocity_metrics

R_GRID = (1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0)
QINT_GRID = (1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9)
ALPHA_GRID = (0.0, 0.1, 0.3, 1.0)

MARGIN = 4.0
st = Settings()
plant = make_plant(st)
model = NominalModel(params=st.model_params(), dt=st.plant.dt)
heavy = NominalModel(params=dataclasses.replace(st.model, mass_scale=2.0, inertia_scale=2.0).params(), dt=st.plant.dt)
eq27 = cmd.supervised_drive()
fv, fw = one_step_lag_floor(eq27)


def measure(make, make_heavy) -> dict:
    out = {}
    for pat, commands in (("eq27", eq27), ("eq28", cmd.velocity_test())):
        try:
            m = velocity_metrics(run_velocity_episode(plant, make(), commands))
        except Exception as exc:  # a weight that trips the simulator loses
            out[pat] = {"failure": str(exc)}
            continue
        out[pat] = {k: m[k] for k in ("rms_v", "rms_w", "rms_v_settled", "rms_w_settled")}
    e = out["eq27"]
    out["score"] = e["rms_v"] / fv + e["rms_w"] / fw if "rms_v" in e else float("inf")
    try:
        v, w = run_velocity_episode(plant, make_heavy(), eq27).rms
        out["margin_score"] = v / fv + w / fw
    except Exception:
        out["margin_score"] = float("inf")
    return out


rows = []
for r in R_GRID:
    for q_int in QINT_GRID:
        w = LQRWeights(r=r, q_int=q_int)
        t = time.perf_counter()
        res = measure(lambda w=w: LQRVelocityLoop(w, model=model), lambda w=w: LQRVelocityLoop(w, model=heavy))
        rows.append({"loop": "lqr", "r": r, "q_int": q_int, **res, "wall_s": time.perf_counter() - t})
    for alpha in ALPHA_GRID:
        s = MPCSettings(r=r, disturbance_filter=alpha)
        t = time.perf_counter()
        res = measure(lambda s=s: MPCVelocityLoop(s, model=model), lambda s=s: MPCVelocityLoop(s, model=heavy))
        rows.append({"loop": "mpc", "r": r, "alpha": alpha, **res, "wall_s": time.perf_counter() - t})
for row in rows:
    knob = f"q_int {row['q_int']:g}" if row["loop"] == "lqr" else f"α {row['alpha']:g}"
    e27, e28, nan = row["eq27"], row["eq28"], float("nan")
    print(
        f"{row['loop']:4s} r {row['r']:<7g} {knob:12s} score {row['score']:7.2f} margin {row['margin_score']:7.2f}  "
        f"eq27 v {e27.get('rms_v', nan):.4f} ω {e27.get('rms_w', nan):.4f}  "
        f"eq28 settled v {e28.get('rms_v_settled', nan):.4f} ω {e28.get('rms_w_settled', nan):.4f}",
        flush=True,
    )


def pick(loop: str) -> dict:
    mine = [r for r in rows if r["loop"] == loop and r["margin_score"] <= MARGIN]
    low = min(r["score"] for r in mine)
    return min((r for r in mine if r["score"] <= 1.05 * low), key=lambda r: (-r["r"], r["score"]))


best = {"lqr": pick("lqr"), "mpc": pick("mpc")}
Path("runs").mkdir(exist_ok=True)
Path("runs/model_based_weights.json").write_text(json.dumps({"floors": [fv, fw], "rows": rows, "best": best}, indent=1))
for loop, b in best.items():
    knob = f"q_int {b['q_int']:g}" if loop == "lqr" else f"α {b['alpha']:g}"
    print(f"best {loop}: r {b['r']:g}, {knob}, score {b['score']:.3f}")
