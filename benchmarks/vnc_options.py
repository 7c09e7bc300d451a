"""How the VNC's options (preview, memory, effort, utility weights; `controllers.vnc`) were chosen for
configs/dhp-plus.toml and configs/dhp-smooth.toml, and each design's rates with them (`controllers.adp.PLUS_TUNED`):
.venv/bin/python benchmarks/vnc_options.py [CYCLES] [SEED,...] [VARIANT,...] [WORKERS]

Each variant trains every seed for CYCLES (500) eq. (27) cycles on MuJoCo as `wmr train` does, then is tested as
`wmr compare` tests DHP (learning on): eq. (27) RMS v, ω of the last training cycle, eq. (28) total and settled RMS
and torque rate, and eq. (28) with the 256-count encoder of the atlas' sensing axis. Prints a line per variant
and seed and the means; writes runs/vnc_options_<variants>.json. The targets it was run against: eq. (27) RMS v
≤ 0.002 m/s and ω ≤ 0.007 rad/s; eq. (28) settled v, ω ≤ 0.001 with a torque rate no higher than PI's.

A VARIANT may also name a table of `TABLES` (options, weights, designs, shipped, defaults, idhp): its variants.
Each finished (variant, seed) is kept as it ends (runs/vnc_options/points/, with the hash of the code it ran: a run
after an edit trains it again), so a stopped screen, run again, trains only what it had not finished. With
``--page FILE.md``, the tables of `TABLES` the command names (or, naming none, those holding its variants), and
every other table whose variants have all finished for these seeds and cycles, generated from the kept points (what
has not run is named).
"""

import json
import sys
import time
from pathlib import Path

import numpy as np
from _pages import finish, header, pop_page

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
# the paper's VNC about its defaults (docs/results.md's defaults table): the action's rate, its output scale (N m
# per unit), the speeds seen scaled
for _a in (0.3, 0.6, 1.6):
    VARIANTS[f"a{_a:g}"] = {"alpha": _a}
VARIANTS["ts20"] = {"torque_scale": 20.0}
VARIANTS["xs2.5"] = {"input_scale": (2.5, 1.0, 2.5, 1.0)}


TABLES: dict[str, tuple[str, list[tuple[str, str]]]] = {
    "options": (
        "The options one by one and together",
        [
            ("dhp", "DHP (the paper's)"),
            ("preview", "preview"),
            ("preview_a1.6", "preview, α 1.6"),
            ("memory", "memory"),
            ("preview_memory", "preview + memory (`plus`)"),
            ("preview_memory_effort", "preview + memory + effort 1e-5"),
            ("pm_e3e-5", "preview + memory + effort 3e-5"),
            ("pm_e1e-4", "preview + memory + effort 1e-4"),
            ("preview_memory_a1.6", "preview + memory, α 1.6"),
            ("pm_xs2.5", "preview + memory, v seen × 2.5 (`fast`)"),
            ("pm_xs2.5_a0.5", "the same, α 0.5"),
            ("p_xs2.5", "preview, v seen × 2.5"),
        ],
    ),
    "weights": (
        "The v error weighed more in U, and u(n−1) as a state",
        [
            ("pm_qv2", "preview + memory, q_v 2"),
            ("pm_qv3", "preview + memory, q_v 3"),
            ("pm_qv3_a0.4", "preview + memory, q_v 3, α 0.4"),
            ("pm_qw0.5", "preview + memory, q_ω 0.5"),
            ("pm_qw2", "preview + memory, q_ω 2"),
            ("pm_qw2_qv2", "preview + memory, q_v 2, q_ω 2"),
            ("pm_es1e-6", "preview + memory + u(n−1) state, ρ_u 1e-6"),
            ("pm_es1e-5", "the same, ρ_u 1e-5"),
            ("pm_es3e-5", "the same, ρ_u 3e-5"),
            ("pm_es1e-4", "the same, ρ_u 1e-4"),
            ("pm_es1e-3", "the same, ρ_u 1e-3"),
            ("es_xs2.5", "u(n−1) state, v seen × 2.5"),
            ("es_xs2.5_a0.4", "the same, α 0.4"),
            ("es_xs2.5_a0.2", "the same, α 0.2"),
            ("es_xs2.5_b0.001", "the same, β 0.001"),
            ("p_es", "preview + u(n−1) state (no memory)"),
            ("p_es_qv3", "preview + u(n−1) state, q_v 3 (`smooth`)"),
            ("es_qv3", "preview + memory + u(n−1) state, q_v 3"),
            ("es_only", "u(n−1) state only (no preview)"),
        ],
    ),
    "designs": (
        "Every design with preview + memory (`controllers.adp.PLUS_TUNED`)",
        [
            ("gdhp", "GDHP (its tuned rates, no options)"),
            ("gdhp_plus", "GDHP-plus at GDHP's tuned rates"),
            ("gdhp_plus_b0.01", "GDHP-plus, β 0.01"),
            ("gdhp_plus_b0.02", "GDHP-plus, β 0.02"),
            ("gdhp_plus_w0.2", "GDHP-plus, β 0.01, J weight 0.2 — the shipped `gdhp_plus`"),
            ("hdp", "HDP (its tuned rates, no options)"),
            ("hdp_plus", "HDP-plus at HDP's tuned rates — the shipped `hdp_plus`"),
            ("hdp_plus_b0.01", "HDP-plus, β 0.01 (shipped until this screen chose β 0.1)"),
            ("adhdp", "ADHDP (its tuned rates, no options)"),
            ("adhdp_plus", "ADHDP-plus at ADHDP's tuned rates — the shipped `adhdp_plus`"),
            ("adhdp_plus_b0.001", "ADHDP-plus, β 0.001"),
        ],
    ),
    "shipped": (
        "The shipped option sets",
        [
            ("preview_memory", "DHP-plus (configs/dhp-plus.toml)"),
            ("p_es_qv3", "DHP-smooth (configs/dhp-smooth.toml)"),
        ],
    ),
    "defaults": (
        "The paper's VNC about its defaults",
        [
            ("dhp", "DHP at the defaults: α 0.8, 10 N m per unit, inputs unscaled"),
            ("a0.3", "α 0.3"),
            ("a0.6", "α 0.6"),
            ("a1.6", "α 1.6"),
            ("ts20", "20 N m per unit (`torque_scale`)"),
            ("xs2.5", "v and v_d seen × 2.5 (`input_scale`)"),
        ],
    ),
    "idhp": (
        "IDHP with the options (tested without the excitation)",
        [("idhp", "IDHP (its tuned rates)"), ("idhp_plus", "IDHP with preview + memory")],
    ),
}
"""The screening tables docs/results.md links: (title, [(variant, what it is)]) each, in the page's order."""


def _code() -> str:
    """The hash of the code a variant runs (`wmr_sim.io.provenance.code_hash`): the trainer, the rows, the MJCF."""
    from wmr_sim.io.provenance import code_hash

    return code_hash(["wmr_sim.studies.experiments", "wmr_sim.tasks.rows", "models"])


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
    out, cycle = dict(task), 0
    try:
        while cycle < task["cycles"]:
            cycle += 1
            ep = run_velocity_episode(plant, vnc, eq27)
        out["eq27_rms_v"], out["eq27_rms_w"] = (float(x) for x in ep.rms)
    except (DivergenceError, PlantFault) as exc:
        return {**out, "diverged": str(exc)[:200], "diverged_cycle": cycle, "wall_s": time.perf_counter() - t0}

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


POINTS = Path("runs/vnc_options/points")


def _point_file(t: dict) -> Path:
    return POINTS / f"{t['variant']}_s{t['seed']}_c{t['cycles']}.json"


def _kept(t: dict, code: str) -> dict | None:
    """A finished (variant, seed) of an earlier run, if it ran these settings on this code."""
    f = _point_file(t)
    if not f.is_file():
        return None
    r = json.loads(f.read_text())
    same = r.get("code") == code and r.get("settings") == json.loads(json.dumps(VARIANTS[t["variant"]]))
    return r if same else None


def _cell(s: dict, a: str, b: str | None = None, digits: int = 4) -> str:
    """Mean(s) of measure `a` (and `b`), with how many seeds gave a number where one did not (a test that failed)."""
    xs = [s.get(k, np.nan) for k in (a, b) if k]
    if not all(np.isfinite(x) for x in xs):
        return "—"
    n, of = s.get(f"{a}_n"), s.get("tested")
    some = f" ({n} of {of} seeds)" if n is not None and of is not None and n < of else ""
    return " / ".join(f"{x:.{digits}f}" for x in xs) + some


def _lost(s: dict, n: int) -> str:
    """Seeds diverged of `n`, with the training cycles they diverged in where the points say."""
    cycles = s.get("diverged_cycles") or []
    return f"{s['diverged']}/{n}" + (f" (cycle {', '.join(map(str, cycles))})" if cycles else "")


def page(summ: dict, command: str, info: dict) -> str:
    """Every table of `TABLES` whose variants all finished (means over the seeds that did not diverge)."""
    n = len(summ["seeds"])
    seeds = ", ".join(map(str, summ["seeds"]))
    lines = [
        *header(
            "How the VNC's options were chosen (`benchmarks/vnc_options.py`)",
            command,
            info,
            f"; the tables from every kept training of these seeds and cycles ({summ.get('trainings', 0)}, "
            f"{summ.get('trained_now', 0)} trained by this command, the others by earlier runs of it at the same code)",
        ),
        "",
        f"Each variant trains seeds {seeds} for {summ['cycles']} eq. (27) cycles on MuJoCo as `wmr train` does, then:",
        "eq. (27)'s last training cycle; eq. (28) learning on (total, settled, torque rate); eq. (28) with the atlas'",
        "256-count encoder. Means over the seeds that did not diverge and whose test gave a number (a test that",
        "failed, e.g. a plant fault, is left out, and the cell says over how many seeds). The settings of each",
        "variant are `VARIANTS` in the script, over the VNC's defaults.",
    ]
    # a table the command asked for (`_tables`) is shown, with what of it has not run; another only when every
    # variant of it has, at these seeds and cycles
    asked = summ.get("tables", list(TABLES))
    unrun = [t for t, (_, rows) in TABLES.items() if t not in asked and not all(v in summ["summary"] for v, _ in rows)]
    for name, (title, rows) in TABLES.items():
        if name in unrun:
            continue
        lines += ["", f"## {title}", ""]
        missing = [v for v, _ in rows if v not in summ["summary"]]
        if missing:
            lines.append(f"Not run with these seeds and cycles: {', '.join(f'`{v}`' for v in missing)}.")
            continue
        lines += [
            "| variant | diverged | eq. (27) RMS v / ω | eq. (28) RMS v / ω | eq. (28) settled v / ω "
            "| eq. (28) torque rate | 256-count settled v / ω |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for v, what in rows:
            s = summ["summary"][v]
            lines.append(
                f"| {what} (`{v}`) | {_lost(s, n)} | {_cell(s, 'eq27_rms_v', 'eq27_rms_w')} "
                f"| {_cell(s, 'eq28_rms_v', 'eq28_rms_w')} | {_cell(s, 'eq28_rms_v_settled', 'eq28_rms_w_settled')} "
                f"| {_cell(s, 'eq28_torque_rate_rms', digits=2)} "
                f"| {_cell(s, 'eq28_256_rms_v_settled', 'eq28_256_rms_w_settled', 3)} |"
            )
    if unrun:
        lines += ["", f"Not shown (not asked for, and not all run at these seeds and cycles): {', '.join(unrun)}."]
    return "\n".join(lines) + "\n"


def _names(arg: str) -> list[str]:
    """Variants and table names (`TABLES`), each table as its variants; a name of neither exits with a message."""
    out: list[str] = []
    for name in arg.split(","):
        if name in TABLES:
            out += [v for v, _ in TABLES[name][1]]
        elif name in VARIANTS:
            out.append(name)
        else:
            sys.exit(f"unknown variant or table {name!r}: tables {', '.join(TABLES)}; variants {', '.join(VARIANTS)}")
    return list(dict.fromkeys(out))


def _tables(arg: str) -> list[str]:
    """The tables a command's VARIANT list asks for: those it names; when it names none, those holding a variant it
    names (a screen of single variants)."""
    named = [t for t in arg.split(",") if t in TABLES]
    if named:
        return named
    wanted = set(arg.split(","))
    return [t for t, (_, rows) in TABLES.items() if any(v in wanted for v, _ in rows)]


def main() -> None:
    from wmr_sim.io.pool import run_tasks
    from wmr_sim.io.provenance import source_state

    started, source = time.time(), source_state()
    argv = sys.argv[1:]
    pos, to = pop_page(argv)
    cycles = int(pos[0]) if len(pos) > 0 else 500
    seeds = [int(x) for x in pos[1].split(",")] if len(pos) > 1 else [0, 1, 2]
    names = _names(pos[2]) if len(pos) > 2 else list(VARIANTS)
    workers = int(pos[3]) if len(pos) > 3 else 2
    tasks = [dict(variant=v, seed=s, cycles=cycles) for v in names for s in seeds]
    code = _code()
    POINTS.mkdir(parents=True, exist_ok=True)
    found = [(t, _kept(t, code)) for t in tasks]  # each kept file read once
    rows: list[dict] = [r for _, r in found if r is not None]
    todo = [t for t, r in found if r is None]
    if rows:
        print(f"options: {len(rows)} of {len(tasks)} trainings kept from an earlier run", file=sys.stderr)

    def done(r):
        r = {**r, "code": code, "settings": json.loads(json.dumps(VARIANTS[r["variant"]]))}
        rows.append(r)
        tmp = _point_file(r).with_suffix(".tmp")
        tmp.write_text(json.dumps(r))
        tmp.replace(_point_file(r))
        if "diverged" in r:
            return f"{r['variant']} seed {r['seed']}: DIVERGED {r['diverged'][:80]}"
        return (
            f"{r['variant']} seed {r['seed']}: eq27 {r['eq27_rms_v']:.4f}/{r['eq27_rms_w']:.4f} eq28 settled "
            f"{r['eq28_rms_v_settled']:.4f}/{r['eq28_rms_w_settled']:.4f} rate {r['eq28_torque_rate_rms']:.2f} "
            f"256: {r['eq28_256_rms_v_settled']:.4f}/{r['eq28_256_rms_w_settled']:.4f}"
        )

    if todo:
        run_tasks(run, todo, workers, done, tag="options")
    summary = _summary(rows, names, seeds)
    out = Path(f"runs/vnc_options_{'_'.join(names)}.json")
    if len(out.name) > 200:  # many variants: a name the file system takes
        out = Path(f"runs/vnc_options_{len(names)}_variants_{code[:8]}.json")
    out.write_text(json.dumps({"cycles": cycles, "seeds": seeds, "rows": rows, "summary": summary}, indent=1))
    if to:  # the tables: every kept point of these seeds and cycles, not only this run's variants
        mine = {(r["variant"], r["seed"]): r for r in rows}  # this run's points, kept or just trained: not read again
        everything = [
            r for t in _all_tasks(cycles, seeds) if (r := mine.get((t["variant"], t["seed"])) or _kept(t, code))
        ]
        kept = {r["variant"] for r in everything}
        complete = [v for v in VARIANTS if v in kept and sum(r["variant"] == v for r in everything) == len(seeds)]
        summ = {"cycles": cycles, "seeds": seeds, "summary": _summary(everything, complete, seeds)}
        asked = _tables(pos[2]) if len(pos) > 2 else list(TABLES)
        summ.update(trainings=len(everything), trained_now=len(todo), tables=asked)
        finish(Path("runs/vnc_options"), summ, argv, started, source, "vnc_options.py", page, to)


def _all_tasks(cycles: int, seeds: list[int]) -> list[dict]:
    return [dict(variant=v, seed=s, cycles=cycles) for v in VARIANTS for s in seeds]


def _summary(rows: list[dict], names: list[str], seeds: list[int]) -> dict:
    """Per variant: the seeds that diverged, and the mean of every measure over the others (printed as a line)."""
    keys = sorted({k for r in rows for k in r if k.startswith("eq")})
    summary = {}
    for v in names:
        ok = [r for r in rows if r["variant"] == v and "diverged" not in r]
        lost = [r for r in rows if r["variant"] == v and "diverged" in r]
        summary[v] = {"diverged": len(lost), "tested": len(ok)}
        summary[v]["diverged_cycles"] = sorted(r["diverged_cycle"] for r in lost if "diverged_cycle" in r)
        for k in keys:
            vals = [r[k] for r in ok if k in r and np.isfinite(r[k])]
            summary[v][k] = float(np.mean(vals)) if vals else float("nan")
            summary[v][f"{k}_n"] = len(vals)
        s = summary[v]
        g = lambda k: s.get(k, np.nan)  # noqa: E731
        print(
            f"{v:24s} diverged {s['diverged']}/{len(seeds)}  eq27 {g('eq27_rms_v'):.4f}/{g('eq27_rms_w'):.4f}  "
            f"eq28 {g('eq28_rms_v'):.4f}/{g('eq28_rms_w'):.4f} settled {g('eq28_rms_v_settled'):.4f}/"
            f"{g('eq28_rms_w_settled'):.4f}  rate {g('eq28_torque_rate_rms'):.2f}  256-count settled "
            f"{g('eq28_256_rms_v_settled'):.4f}/{g('eq28_256_rms_w_settled'):.4f}"
        )
    return summary


if __name__ == "__main__":
    main()
