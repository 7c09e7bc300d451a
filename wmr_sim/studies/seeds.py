"""`wmr reproduce --seeds 0-9`: the paper's section 4 for every seed, and each claim over the seeds.

Every seed is a whole single-seed reproduction (`wmr_sim.studies.reproduce`, without the comparison with the
baselines, which `wmr compare` and the single-seed `wmr reproduce` give) in ``seeds/seed<k>/`` of the
run directory, run in parallel processes. The run directory then gets:

- ``metrics.json``: ``seeds.<measure key>.{values, mean, ci95_low, ci95_high, holds, n}`` for every measure
  of every claim (`reproduce.CLAIMS`), plus ``seeds.<claim>.holds`` for each claim (all its measures),
  ``seeds.drives.reached_end`` (the fraction of the PNC's drives that reached the end) and
  ``seeds.list``; the 95 % confidence interval is Student's t over the seeds;
- ``report.md``: for each claim, the value per seed, the mean with its 95 % confidence interval and
  "holds for k/n seeds";
- ``figures/``: Fig. 8's learning curve as a band over the seeds, and the right turn (Fig. 11) and
  eq. (30) (Fig. 12) driven by every seed.

A seed that is already complete in ``seeds/seed<k>/`` (its report.md written) is read back, not rerun, so
an interrupted multi-seed run continues with ``--resume``.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from wmr_sim.io import figures, runs
from wmr_sim.io.pool import run_tasks
from wmr_sim.io.recording import RerunSink
from wmr_sim.settings import ConfigError, Settings, build, dump_toml, load_toml, repeated
from wmr_sim.studies import model_record
from wmr_sim.studies.reproduce import CLAIMS, PNC_DRIVES, reproduce
from wmr_sim.tasks.metrics import t_ci95

MAX_SEEDS = 1000


def parse_seeds(text: str) -> list[int]:
    """'0-9', '0,2,5', '3' or a mix ('0-4,7') → the sorted distinct seeds; a clear error otherwise."""
    seeds: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        try:
            if "-" in part.lstrip("-"):
                lo, hi = (int(x) for x in part.split("-", 1))
                if hi < lo:
                    raise ValueError
                seeds.extend(range(lo, hi + 1))
            else:
                seeds.append(int(part))
        except ValueError:
            raise ConfigError(
                f"--seeds must be seeds or ranges like '0-9' or '0,2,5' (non-negative integers), got {text!r}"
            ) from None
    if not seeds or min(seeds) < 0:
        raise ConfigError(f"--seeds must be non-negative integers like '0-9' or '0,2,5', got {text!r}")
    if len(seeds) > MAX_SEEDS:
        raise ConfigError(f"--seeds gives {len(seeds)} seeds; at most {MAX_SEEDS}")
    repeated(seeds, f"--seeds {text!r}")  # a seed counted twice would narrow every confidence interval
    return sorted(seeds)


def seed_dir(out: Path, seed: int) -> Path:
    return Path(out) / "seeds" / f"seed{seed}"


def _run_seed(task: dict) -> dict:
    """One seed's reproduction in a worker process; returns its metrics (read back if already complete)."""
    d = Path(task["dir"])
    if (d / "report.md").is_file() and (d / "metrics.json").is_file():
        return {"seed": task["seed"], "metrics": json.loads((d / "metrics.json").read_text()), "reused": True}
    if d.exists():  # an interrupted seed: start it again from scratch (only a directory of ours)
        runs.clear_own_dir(d)
    settings = build(task["settings"])
    label = f"seed {task['seed']}" if task["progress"] else False
    m = reproduce(settings, d, progress=label, sink=RerunSink(task["sink"]), comparison=False)
    return {"seed": task["seed"], "metrics": m, "reused": False}


def _finite(v) -> float:
    v = float(v)
    return v if math.isfinite(v) else float("nan")


def aggregate(per_seed: dict[int, dict]) -> dict:
    """metrics.json's ``seeds.*`` keys from each seed's reproduction metrics."""
    seeds = sorted(per_seed)
    out: dict = {"seeds.list": seeds}

    def put(key: str, values: list[float], holds: list[bool]) -> None:
        mean, lo, hi = t_ci95(values)
        out[f"seeds.{key}"] = {
            "values": [None if not math.isfinite(v) else v for v in values],
            "mean": mean,
            "ci95_low": lo,
            "ci95_high": hi,
            "holds": int(sum(holds)),
            "n": len(values),
            "holds_per_seed": [bool(h) for h in holds],
        }

    for claim in CLAIMS:
        for meas in claim.measures:
            put(meas.key, [_finite(meas.value(per_seed[s])) for s in seeds], [meas.holds(per_seed[s]) for s in seeds])
    for i, claim in enumerate(CLAIMS):
        hs = [claim.holds(per_seed[s]) for s in seeds]
        out[f"seeds.claim{i + 1}.holds"] = {"claim": claim.claim, "holds": int(sum(hs)), "n": len(hs)}
    reached = [float(np.mean([bool(per_seed[s][f"{k}.reached_end"]) for k in PNC_DRIVES])) for s in seeds]
    put("drives.reached_end", reached, [r == 1.0 for r in reached])
    walls = [per_seed[s].get("timing.reproduce_wall_s", float("nan")) for s in seeds]
    out["seeds.timing.reproduce_wall_s"] = walls
    return out


def _fmt(v) -> str:
    if v is None or not math.isfinite(v):
        return "—"
    return f"{v:.4f}" if abs(v) < 10 else f"{v:.1f}"


def report(agg: dict, settings: Settings, *, wall_s: float, workers: int) -> str:
    seeds = agg["seeds.list"]
    n = len(seeds)
    lines = [
        f"# Reproduction of Lin & Yang (Automatica 2008), section 4, over {n} seeds",
        "",
        f"Plant: {settings.train.plant} (Δ = {settings.plant.dt} s), {settings.train.cycles} supervised-drive cycles "
        f"per seed, seeds {_seed_text(seeds)}, feedback: {settings.train.feedback}. Wall time {wall_s:.0f} s with "
        f"{workers} worker process(es). Each seed's own run directory, report and figures: `seeds/seed<k>/`.",
        "",
        "Each claim of the paper's section 4 with the measures that decide it (the test each must pass), the "
        "value per seed, the mean with Student's t 95 % confidence interval, and for how many seeds it holds.",
        "",
        "| the paper's claim | measure (test) | "
        + " | ".join(f"seed {s}" for s in seeds)
        + " | mean [95 % CI] | holds |",
        "| --- | --- | " + " | ".join("---" for _ in seeds) + " | --- | --- |",
    ]
    for i, claim in enumerate(CLAIMS):
        for j, meas in enumerate(claim.measures):
            a = agg[f"seeds.{meas.key}"]
            vals = " | ".join(
                (_fmt(v) if h else f"**{_fmt(v)}**") for v, h in zip(a["values"], a["holds_per_seed"], strict=True)
            )
            ci = f"{_fmt(a['mean'])} [{_fmt(a['ci95_low'])}, {_fmt(a['ci95_high'])}]"
            head = claim.claim if j == 0 else ""
            lines.append(f"| {head} | `{meas.key}` ({meas.rule}) | {vals} | {ci} | {a['holds']}/{a['n']} |")
        c = agg[f"seeds.claim{i + 1}.holds"]
        lines.append("| | **the claim holds** | " + " | ".join("" for _ in seeds) + f" | | **{c['holds']}/{c['n']}** |")
    a = agg["seeds.drives.reached_end"]
    lines += [
        "",
        f"The PNC's drives that reached the end of their path ({', '.join(PNC_DRIVES)}): "
        + ", ".join(f"seed {s}: {v:.0%}" for s, v in zip(seeds, a["values"], strict=True))
        + f" — every drive for {a['holds']}/{a['n']} seeds.",
        "",
        "Bold values fail their test. Figures: `figures/learning_curve_seeds.png` (Fig. 8 as a band over the "
        "seeds), `figures/fig11_right_turn_seeds.png`, `figures/fig12_decaying_sine_seeds.png`.",
    ]
    return "\n".join(lines) + "\n"


def _seed_text(seeds: list[int]) -> str:
    if seeds == list(range(seeds[0], seeds[-1] + 1)) and len(seeds) > 2:
        return f"{seeds[0]}–{seeds[-1]}"
    return ", ".join(map(str, seeds))


def seed_figures(out: Path, per_seed: dict[int, dict]) -> None:

    seeds = sorted(per_seed)
    m0 = per_seed[seeds[0]]
    figures.learning_band(
        {s: per_seed[s]["train.rms_v_by_cycle"] for s in seeds},
        {s: per_seed[s]["train.rms_w_by_cycle"] for s in seeds},
        (m0["train.floor_rms_v"], m0["train.floor_rms_w"]),
        out / "figures" / "learning_curve_seeds.png",
    )
    traj = {}
    for s in seeds:
        with np.load(seed_dir(out, s) / "trajectories.npz", allow_pickle=False) as z:
            traj[s] = {k: z[k] for k in z.files if k.endswith((".pose", ".reference"))}
    for key, title, name in (
        (("right_turn.no_arc_line", "right_turn.arc_line"), "right turn (Fig. 11)", "fig11_right_turn_seeds.png"),
        (("decaying_sine.pnc",), "decaying sinusoidal path, eq. (30) (Fig. 12)", "fig12_decaying_sine_seeds.png"),
    ):
        ref = traj[seeds[0]][f"{key[0]}.reference"]
        figures.seeds_drive_figure(
            {k: {s: traj[s][f"{k}.pose"] for s in seeds} for k in key}, ref, out / "figures" / name, title=title
        )


def reproduce_seeds(
    settings: Settings,
    out: str | Path,
    seeds: list[int],
    *,
    workers: int = 2,
    progress: bool = True,
    sink_mode: str = "file",
    resume: bool = False,
) -> dict:
    """Every seed's reproduction in `workers` processes, then the aggregate metrics, report and figures."""
    out = Path(out) if resume else runs.prepare_out_dir(out)
    t0 = time.perf_counter()
    base = settings.to_dict()
    if not resume:
        runs.write_text(out / "config.toml", dump_toml({**base, "seeds": {"list": seeds, "workers": workers}}))
        model_record.record(out, settings)
    tasks = []
    for s in seeds:
        d = dict(base)
        d["train"] = {**base["train"], "seed": s}
        tasks.append({"seed": s, "settings": d, "dir": str(seed_dir(out, s)), "progress": progress, "sink": sink_mode})
    per_seed: dict[int, dict] = {}

    def done(r: dict) -> str:
        per_seed[r["seed"]] = r["metrics"]
        what = "read back" if r["reused"] else f"done in {r['metrics'].get('timing.reproduce_wall_s', 0):.0f} s"
        return f"seed {r['seed']} {what}"

    workers = run_tasks(_run_seed, tasks, workers, done, tag="seeds" if progress else None)
    wall = time.perf_counter() - t0
    agg = aggregate(per_seed)
    agg["timing.seeds_wall_s"] = wall
    agg["seeds.workers"] = workers
    seed_figures(out, per_seed)
    runs.write_json(out / "metrics.json", agg)
    runs.write_text(out / "report.md", report(agg, settings, wall_s=wall, workers=workers))
    return agg


def resume_settings(out: Path) -> tuple[Settings, list[int], int]:
    """The settings, seeds and workers of an interrupted multi-seed run directory."""
    f = Path(out) / "config.toml"
    if not f.is_file():
        raise ConfigError(f"--resume {str(out)!r} is not a `wmr reproduce --seeds` run directory (no config.toml)")
    raw = load_toml(f)
    extra = raw.pop("seeds", None)
    if not extra or "list" not in extra:
        raise ConfigError(f"--resume {str(out)!r} is not a `wmr reproduce --seeds` run directory (no [seeds] table)")
    return build(raw), [int(s) for s in extra["list"]], int(extra.get("workers", 2))
