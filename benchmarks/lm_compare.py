"""Our Levenberg–Marquardt (eq. 25, adaptive ξ) against scipy.optimize.least_squares(method="lm").

Usage: .venv/bin/python benchmarks/lm_compare.py RUN_DIR [--page FILE.md]   (a `wmr train` run: its last cycle's drive)

Both fit the linear and the angular net of the inverse velocity model from the same initial weights on
the same window (the last supervised cycle), with the same analytic Jacobian (eqs. 4, 5). Prints JSON:
final ε = ½EᵀE, wall time, and Jacobian evaluations for each; with ``--page`` also a markdown page
(runs/lm-compare/summary.json beside).
"""

import json
import sys
import time
from pathlib import Path

import numpy as np
from _pages import finish, from_run, header, pop_page
from scipy.optimize import least_squares
from threadpoolctl import threadpool_limits
from wmr_sim.controllers.inverse_model import (
    InverseModelConfig,
    InverseVelocityModel,
    _pack,
    _unpack,
    batch_forward,
    levenberg_marquardt,
    output_jacobian,
)


def main(run: str) -> dict:
    with open(f"{run}/metrics.json") as fh:
        cycles = len(json.load(fh)["train.rms_v_by_cycle"])
    traj = np.load(f"{run}/trajectories.npz", allow_pickle=False)
    poses, cmds = traj[f"cycle{cycles}.pose_odom"], traj[f"cycle{cycles}.R_d"]
    out = {}
    for name in ("linear", "angular"):
        res = {}
        for method in ("ours", "scipy_lm"):
            model = InverseVelocityModel(InverseModelConfig(), dt=0.02, rng=np.random.default_rng(0))
            Xl, Tv, Xa, Tw = model.training_set(poses, cmds)
            net, X, T = (model.linear, Xl, Tv) if name == "linear" else (model.angular, Xa, Tw)
            t0 = time.perf_counter()
            if method == "ours":
                r = levenberg_marquardt(net, X, T, iterations=60, xi0=1e-2)
                evals = r.tried
            else:

                def fun(w):
                    _unpack(net, w)
                    return (T - batch_forward(net, X)[0]).ravel()

                def jac(w):
                    _unpack(net, w)
                    _, Xb, Yb = batch_forward(net, X)
                    return -output_jacobian(net, Xb, Yb).reshape(len(X) * 2, -1)

                s = least_squares(fun, _pack(net), jac=jac, method="lm", max_nfev=2000)
                _unpack(net, s.x)
                evals = s.nfev
            wall = time.perf_counter() - t0
            E = (T - batch_forward(net, X)[0]).ravel()
            res[method] = {
                "eps": 0.5 * float(E @ E),
                "wall_s": wall,
                "evaluations": int(evals),
                "rms_active": float(np.sqrt(np.mean((T[:, 0] - batch_forward(net, X)[0][:, 0]) ** 2))),
            }
        out[name] = res
    return out


def page(summ: dict, command: str, info: dict) -> str:
    lines = [
        *header("Our Levenberg–Marquardt against scipy's (`benchmarks/lm_compare.py`)", command, info),
        "",
        from_run(summ["run"]),
        "",
        "Each net of the inverse velocity model fitted from the same initial weights on the run's last supervised",
        "cycle, with the same analytic Jacobian (eqs. 4, 5), one BLAS thread: ours is eq. (25) with ξ ÷10 / ×10, 60",
        'iterations; scipy\'s is `least_squares(method="lm")` (MINPACK), at most 2000 evaluations.',
        "",
        "| net | method | final ε = ½EᵀE | RMS error of the net's first output | wall [s] | evaluations |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for name in ("linear", "angular"):
        for method, what in (("ours", "ours (eq. (25))"), ("scipy_lm", "scipy least_squares, lm")):
            r = summ[name][method]
            lines.append(
                f"| {name} | {what} | {r['eps']:.3g} | {r['rms_active']:.2e} | {r['wall_s']:.1f} | {r['evaluations']} |"
            )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    from wmr_sim.io.provenance import source_state

    started, source = time.time(), source_state()
    pos, to = pop_page(sys.argv[1:])
    if len(pos) != 1:
        sys.exit("usage: benchmarks/lm_compare.py RUN_DIR [--page FILE.md]")
    with threadpool_limits(limits=1, user_api="blas"):
        result = {"run": pos[0], **main(pos[0])}
    print(json.dumps(result, indent=1))
    if to:
        finish(Path("runs/lm-compare"), result, sys.argv[1:], started, source, "lm_compare.py", page, to)
