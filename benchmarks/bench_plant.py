"""Plant speed and nominal-model fidelity.

Run: .venv/bin/python benchmarks/bench_plant.py [--steps N] [--repeats K] [--page FILE.md]

Prints two JSON lines:
1. timing: control steps per second of `Plant.step` at Δ = 0.02 s (10 physics steps each) with constant
   torques, the median of K repeats of N steps (each from a fresh reset), and for comparison a bare
   `mujoco.mj_step` loop on the same model;
2. fidelity: the nominal model's one-step prediction error against the plant's encoders (RMS, and as a
   fraction of the RMS step change), friction off and on, physical and paper B, and with friction off under
   MuJoCo's default soft contact and each half of ours (`CONTACTS`: models/scene.xml's solref, models/wmr.xml's
   impratio).
With ``--page FILE.md`` the fidelity tables are written there as markdown (runs/bench-plant/summary.json beside).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import mujoco
from _pages import finish, header

from wmr_sim.plant.mujoco_plant import DEFAULT_SCENE, Plant, PlantConfig
from wmr_sim.studies import fidelity

FRICTION_OFF = dict(wheel_damping=0.0, wheel_frictionloss=0.0, caster_swivel_damping=0.0, caster_wheel_damping=0.0)


def time_control_steps(steps: int, repeats: int, torques=(0.5, 0.5)) -> dict:
    """Constant torques 0.5 N m a wheel: 2000 steps (40 s) end at ~2.7 m/s, four wheels on the floor."""
    plant = Plant()
    per_step = []
    for _ in range(repeats):
        plant.reset()
        t0 = time.perf_counter()
        for _ in range(steps):
            plant.step(torques)
        per_step.append((time.perf_counter() - t0) / steps)
    assert plant.warnings() == {}, plant.warnings()
    us = statistics.median(per_step) * 1e6
    # the same number of bare physics steps, no Python per-control-step work
    m, d = plant.model, plant.data
    bare = []
    for _ in range(repeats):
        plant.reset()
        d.ctrl[:] = torques
        t0 = time.perf_counter()
        mujoco.mj_step(m, d, nstep=steps * plant.n_substeps)
        bare.append((time.perf_counter() - t0) / (steps * plant.n_substeps))
    return {
        "control_steps_per_s": round(1e6 / us, 1),
        "us_per_control_step": round(us, 2),
        "mj_steps_per_s": round(1e6 / us * plant.n_substeps, 1),
        "bare_mj_steps_per_s": round(1.0 / statistics.median(bare), 1),
        "substeps_per_control_step": plant.n_substeps,
        "steps": steps,
        "repeats": repeats,
        "mujoco": mujoco.__version__,
        "python": platform.python_version(),
        "machine": platform.machine(),
    }


CONTACTS = {
    "default": ("MuJoCo's default soft contact (solref 0.02, impratio 1)", "0.02 1", "1"),
    "impratio": ("impratio 10 alone", "0.02 1", "10"),
    "solref": ("solref 0.004 alone", "0.004 1", "1"),
    "ours": ("both: solref 0.004, impratio 10 (models/, the plant)", "0.004 1", "10"),
}
"""Contact settings the fidelity is measured under (friction off): name → (what it is, solref, impratio)."""


def _scene(where: Path, solref: str, impratio: str) -> Path:
    """A copy of the package's MJCF scene in `where` with the floor's and the caster patch's solref and the
    option impratio replaced (the copy must keep every other byte: checked by the counts)."""
    swaps = {
        "scene.xml": ('solref="0.004 1"', f'solref="{solref}"', 2),
        "wmr.xml": ('impratio="10"', f'impratio="{impratio}"', 1),
    }
    for f in DEFAULT_SCENE.parent.glob("*.xml"):
        text = f.read_text()
        if f.name in swaps:
            old, new, count = swaps[f.name]
            if text.count(old) != count:
                raise ValueError(f"models/{f.name}: expected {old} {count} time(s), found {text.count(old)}")
            text = text.replace(old, new)
        (where / f.name).write_text(text)
    return where / DEFAULT_SCENE.name


def one_step_errors(config: PlantConfig, model_path=None) -> dict:
    """The random-torque drive of tests/test_nominal.py (`wmr_sim.studies.fidelity`), as JSON-ready numbers."""
    res = fidelity.one_step_errors(config, model_path=model_path)
    step = res["physical"][1]
    out = {"rms_step_v": float(step[0]), "rms_step_w": float(step[1])}
    for c, (e, _) in res.items():
        out[c] = {
            "rms_err_v": float(e[0]),
            "rms_err_w": float(e[1]),
            "err_over_step_v": round(float(e[0] / step[0]), 4),
            "err_over_step_w": round(float(e[1] / step[1]), 4),
        }
    return out


def fidelity_all() -> dict:
    """Every fidelity measurement of the page: friction off and on at this plant's contact, and each of `CONTACTS`
    with friction off."""
    out = {
        "friction_off": one_step_errors(PlantConfig(**FRICTION_OFF)),
        "friction_on": one_step_errors(PlantConfig()),
        "contact": {},
    }
    with tempfile.TemporaryDirectory() as tmp:
        for name, (_, solref, impratio) in CONTACTS.items():
            where = Path(tmp) / name
            where.mkdir()
            out["contact"][name] = one_step_errors(PlantConfig(**FRICTION_OFF), _scene(where, solref, impratio))
    return out


def _pct(r: dict, convention: str = "physical") -> str:
    e = r[convention]
    return f"{100 * e['err_over_step_v']:.1f} % | {100 * e['err_over_step_w']:.1f} %"


def page(summ: dict, command: str, info: dict) -> str:
    f = summ["one_step_prediction"]
    lines = [
        *header("The nominal model against MuJoCo, one step ahead (`benchmarks/bench_plant.py`)", command, info),
        "",
        "The random-torque drive of tests/test_nominal.py (`wmr_sim.studies.fidelity.one_step_errors`: seeds 0–3,",
        "500 control steps each, pooled): the nominal model of eqs. (7), (10) predicts the encoder (v, ω) at n+1",
        "from R(n) and the torques applied; each cell is its RMS error over the RMS step change |R(n+1) − R(n)|.",
        "Friction off: the plant's F of eq. (1) (wheel and caster damping and friction losses) set to 0.",
        "",
        "## The contact (friction off, physical B)",
        "",
        "| contact | v | ω |",
        "| --- | --- | --- |",
        *(f"| {CONTACTS[k][0]} | {_pct(r)} |" for k, r in f["contact"].items()),
        "",
        "## Friction and the paper's B (this plant's contact)",
        "",
        "| plant | B | v | ω |",
        "| --- | --- | --- | --- |",
    ]
    conventions = (("physical", "physical (1/r)[[1, 1], [−b, b]]"), ("paper", "the paper's (2/r)[[1, 1], [−b, b]]"))
    for key, what in (("friction_off", "friction off"), ("friction_on", "default friction")):
        for conv, b in conventions:
            lines.append(f"| {what} | {b} | {_pct(f[key], conv)} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    from wmr_sim.io.provenance import source_state

    started, source = time.time(), source_state()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--page", default=None, help="write the fidelity tables here (markdown)")
    args = ap.parse_args()
    if args.steps < 1 or args.repeats < 1:
        ap.error("--steps and --repeats must be at least 1")
    print(json.dumps(time_control_steps(args.steps, args.repeats)))
    summ = {"one_step_prediction": fidelity_all()}
    print(json.dumps(summ))
    if args.page:
        finish(Path("runs/bench-plant"), summ, sys.argv[1:], started, source, "bench_plant.py", page, args.page)


if __name__ == "__main__":
    main()
