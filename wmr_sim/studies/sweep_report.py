"""The outputs of a sweep (`wmr_sim.studies.sweep`): results.parquet and results.csv (one row per cell),
per-effect figures (`figures/<axis>__<experiment>.png`) and report.md — read from the rows, with the plan
(`wmr_sim.studies.sweep_plan.Plan`) for the labels and for what was done to each controller."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from wmr_sim.io import runs
from wmr_sim.studies.sweep_plan import TUNED_BY, Plan
from wmr_sim.studies.sweep_spec import SweepSpec
from wmr_sim.tasks.metrics import t_ci95
from wmr_sim.tasks.rows import VELOCITY_EXPERIMENTS

MAIN_METRIC = {"velocity": ("rms_v_settled", "rms_w_settled", "rms_v", "rms_w"), "drive": ("rms_cross_track_m",)}
"""What the figures and report show; the first one in the overview. Settled errors first: eq. (28)'s total RMS
is dominated by its saturated jumps, which no controller can shorten."""


def write_outputs(p: Plan, out: Path, rows: list[dict]) -> dict:
    """results.parquet + results.csv, the per-effect figures and report.md; returns a summary."""
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist(rows) if rows else pa.table({"sweep": pa.array([], pa.string())})
    runs.atomic_write(out / "results.parquet", lambda fh: pq.write_table(table, fh))
    runs.atomic_write(out / "results.csv", lambda fh: pacsv.write_csv(table, fh))
    made = figures(p.spec, rows, out / "figures")
    runs.write_text(out / "report.md", report(p, rows, made))
    failed = [r for r in rows if r["status"] != "ok"]
    return {
        "sweep.name": p.name,
        "sweep.cells": len(rows),
        "sweep.failed_cells": len(failed),
        "sweep.figures": [str(p.relative_to(out)) for p in made],
    }


def _groups(spec: SweepSpec, rows: list[dict]):
    """(axis, experiment) → controller → value label → list of rows (over seeds), in the file's order."""
    out: dict[tuple[str, str], dict[str, dict[str, list]]] = {}
    for r in rows:
        g = out.setdefault((r["axis"], r["experiment"]), {})
        g.setdefault(r["controller"], {}).setdefault(r["value_label"], []).append(r)
    return out


def figure_name(axis: str, experiment: str) -> str:
    """The file of one effect's figure, ``<axis>__<experiment>.png`` in characters any file system takes."""
    return "".join(ch if ch.isalnum() or ch in "._-" else "_" for ch in f"{axis}__{experiment}") + ".png"


def _metric_names(experiment: str) -> tuple[str, ...]:
    return MAIN_METRIC["velocity" if experiment in VELOCITY_EXPERIMENTS else "drive"]


def _panel(ax, by_ctrl: dict, metric: str, axis: str, *, small: bool = False) -> None:
    """One axis's effect on `metric`: a line per controller (mean over seeds), a min-max band, × at a failure."""
    labels = list(next(iter(by_ctrl.values())).keys())
    numeric = all(not math.isnan(by_ctrl[c][lab][0]["value"]) for c in by_ctrl for lab in by_ctrl[c])
    for ctrl, by_val in by_ctrl.items():
        labs = list(by_val)
        xs = [by_val[lab][0]["value"] for lab in labs] if numeric else list(range(len(labs)))
        vals = [np.array([r[metric] if r["status"] == "ok" else np.nan for r in by_val[lab]]) for lab in labs]
        ok = [np.isfinite(v).any() for v in vals]
        mean = [np.nanmean(v) if k else np.nan for v, k in zip(vals, ok, strict=True)]
        lo = [np.nanmin(v) if k else np.nan for v, k in zip(vals, ok, strict=True)]
        hi = [np.nanmax(v) if k else np.nan for v, k in zip(vals, ok, strict=True)]
        (line,) = ax.plot(xs, mean, "o-", ms=2.5 if small else 3, lw=1.0 if small else 1.2, label=ctrl)
        ax.fill_between(xs, lo, hi, color=line.get_color(), alpha=0.2, lw=0)
        bad = [x for x, v in zip(xs, vals, strict=True) if not np.isfinite(v).all()]
        if bad:  # some seed's cell failed at this value
            top = np.nanmax(np.array(hi, dtype=float)) if np.isfinite(hi).any() else 1.0
            ax.plot(bad, [top] * len(bad), "x", color=line.get_color(), ms=6 if small else 7)
    if not numeric:
        ax.set_xticks(range(len(labels)), labels, fontsize=7 if small else 8)
    ax.set_xlabel(axis, fontsize=7 if small else None)
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    if small:
        ax.tick_params(labelsize=6)


def figures(spec: SweepSpec, rows: list[dict], figs: Path) -> list[Path]:
    """Tracking error against each perturbation (`_panel`), a figure per axis and experiment; with several
    axes also ``overview__<experiment>.png``, every axis in one grid (the atlas figure)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from wmr_sim.io.figures import save

    made = []
    groups = _groups(spec, rows)
    for (axis, exp), by_ctrl in groups.items():
        metrics = _metric_names(exp)
        fig, axes = plt.subplots(1, len(metrics), figsize=(4.4 * len(metrics), 3.2), squeeze=False)
        for ax, metric in zip(axes[0], metrics, strict=True):
            _panel(ax, by_ctrl, metric, axis)
            ax.set_ylabel(metric)
        axes[0][0].set_title(f"{spec.name}: {exp} (band: min-max over seeds; x: a failed cell)", fontsize=9)
        axes[0][-1].legend(fontsize=7)
        made.append(save(fig, figs / figure_name(axis, exp)))
    for exp in spec.experiments:
        panels = [(axis, by_ctrl) for (axis, e), by_ctrl in groups.items() if e == exp]
        if len(panels) < 2:
            continue
        metric = _metric_names(exp)[0]
        cols = min(4, len(panels))
        nrows = math.ceil(len(panels) / cols)
        fig, axes = plt.subplots(nrows, cols, figsize=(3.3 * cols, 2.5 * nrows), squeeze=False)
        for ax, (axis, by_ctrl) in zip(axes.flat, panels, strict=False):
            _panel(ax, by_ctrl, metric, axis, small=True)
        for ax in list(axes.flat)[len(panels) :]:
            ax.set_visible(False)
        axes[0][0].legend(fontsize=6)
        fig.suptitle(f"{spec.name}: {exp}, {metric} (mean over seeds, band min-max, x failed)", fontsize=10)
        fig.tight_layout()
        made.append(save(fig, figs / f"overview__{exp}.png"))
    return made


def overview_table(spec: SweepSpec, rows: list[dict], experiment: str, metric: str) -> list[str]:
    """Markdown: per axis and controller, the range of the seed-mean `metric` over the axis's values."""
    by = {axis: g for (axis, e), g in _groups(spec, rows).items() if e == experiment}
    if not by:
        return []
    ctrls = list(spec.controllers)
    out = [f"| effect ({experiment}: {metric}, lowest – highest mean over seeds) | " + " | ".join(ctrls) + " |"]
    out.append("|" + " --- |" * (1 + len(ctrls)))
    for axis, g in by.items():
        cells_ = []
        for c in ctrls:
            means, fails = [], 0
            for rs in g.get(c, {}).values():
                v = np.array([r[metric] for r in rs if r["status"] == "ok"], dtype=float)
                fails += sum(1 for r in rs if r["status"] != "ok")
                if np.isfinite(v).any():
                    means.append(float(np.nanmean(v)))
            txt = f"{min(means):.4f} – {max(means):.4f}" if means else "—"
            cells_.append(txt + (f" ({fails} failed)" if fails else ""))
        out.append(f"| {axis} | " + " | ".join(cells_) + " |")
    return out


def _cell_text(rs: list[dict], metric: str) -> str:
    """The seeds' mean and Student's t 95 % interval of the mean (`t_ci95`), and how many seeds' cells failed."""
    vals = np.array([r[metric] for r in rs if r["status"] == "ok"], dtype=float)
    vals = vals[np.isfinite(vals)]
    nfail = sum(1 for r in rs if r["status"] != "ok")
    if len(vals) == 0:
        return f"failed ({nfail})"
    mean, lo, hi = t_ci95(vals)
    txt = f"{mean:.4f}" + (f" [{lo:.4f}, {hi:.4f}]" if len(vals) > 1 else "")
    return txt + (f" ({nfail} failed)" if nfail else "")


def ranking(by_ctrl: dict[str, dict[str, list[dict]]], metric: str) -> list[tuple[str, int, float]]:
    """The controllers of one effect, best first: (controller, failed cells, mean over the effect's values of the
    seeds' mean `metric`), ordered by fewer failed cells, then the lower mean (a value where every seed failed counts
    only as failures)."""
    out = []
    for ctrl, by_val in by_ctrl.items():
        fails, means = 0, []
        for rs in by_val.values():
            fails += sum(1 for r in rs if r["status"] != "ok")
            v = np.array([r[metric] for r in rs if r["status"] == "ok"], dtype=float)
            if np.isfinite(v).any():
                means.append(float(np.nanmean(v)))
        out.append((ctrl, fails, float(np.mean(means)) if means else math.inf))
    return sorted(out, key=lambda t: (t[1], t[2]))


def _ranking_line(by_ctrl: dict, metric: str) -> str:
    def text(c: str, f: int, m: float) -> str:
        if not math.isfinite(m):
            return f"`{c}` every cell failed ({f})"
        return f"`{c}` {m:.4f}" + (f" ({f} failed)" if f else "")

    parts = [f"{i}. {text(*r)}" for i, r in enumerate(ranking(by_ctrl, metric), 1)]
    return f"Ranking (fewest failed cells, then the lowest mean of {metric} over the values): " + "; ".join(parts)


def method(p: Plan) -> str:
    """What the sweep did to its controllers before testing them, for its controllers only: which trainings (the
    designs', the variants', DHP's for the PNC of path cells), which tunings, which loops were made from the cells'
    settings alone."""
    spec = p.spec
    drives = any(e not in VELOCITY_EXPERIMENTS for e in spec.experiments)
    behind_pnc = drives and spec.posture == "pnc"
    trainings = {p.entries[c].training for c in spec.controllers} - {None}
    out = []
    if trainings or behind_pnc:
        names = [("DHP" if t == "dhp" else f"`{t}`") for t in sorted(trainings, key=lambda t: (t != "dhp", t))]
        if "dhp" not in trainings and behind_pnc:
            names.append("DHP (for the PNC of the path cells)")
        out.append(f"Trained {spec.train_cycles} cycles per seed on the base plant: {', '.join(names)}.")
    on = [f"`{c}`" for c in spec.controllers if c in p.tested and p.tested[c][1]]
    off = [f"`{c}`" for c in spec.controllers if c in p.tested and not p.tested[c][1]]
    if on or off:
        parts = [f"{', '.join(on)} learning on"] * bool(on) + [f"{', '.join(off)} frozen"] * bool(off)
        out.append(f"Tested on each perturbed plant: {'; '.join(parts)}.")
    for c in spec.controllers:
        if c in p.tunings:
            out.append(f'`{c}` tuned on eq. (27) of the base plant (tuning "{spec.tuning}").')
        elif p.entries[c].training is None and spec.options.get(c) and TUNED_BY in p.entries[c].code:
            out.append(f"`{c}` with the gains of its [controllers.{c}] table.")
        elif p.entries[c].training is None:
            out.append(f"`{c}` made from each cell's settings (its [model]), with no training or tuning.")
    if drives:
        by = "the PNC of each seed's DHP training" if spec.posture == "pnc" else f"the `{spec.posture}` controller"
        out.append(f"Path experiments driven by {by}.")
    return " ".join(out)


def report(p: Plan, rows: list[dict], figs: list[Path]) -> str:
    """report.md: per effect and experiment, the mean and 95 % interval over seeds of the main metrics per controller,
    the failed cells, and each effect's ranking of the controllers (`ranking`), computed from those numbers."""
    spec = p.spec
    lines = [
        f"# Sweep `{spec.name}`",
        "",
        f"{len(rows)} cells: controllers {', '.join(spec.controllers)}; experiments {', '.join(spec.experiments)}; "
        f"seeds {list(spec.seeds)}. {method(p)} Entries: mean over seeds [Student's t 95 % interval of the mean] "
        "(failed cells: how many seeds' cells failed).",
    ]
    if len(spec.axes) > 1:
        for exp in spec.experiments:
            lines += ["", f"## Overview: {exp}", "", *overview_table(spec, rows, exp, _metric_names(exp)[0])]
    lines += ["", "## Per effect"]
    for (axis, exp), by_ctrl in _groups(spec, rows).items():
        for metric in _metric_names(exp):
            labels = list(next(iter(by_ctrl.values())).keys())
            lines += ["", f"### {axis} — {exp}: {metric}", ""]
            lines.append("| " + axis + " | " + " | ".join(by_ctrl) + " |")
            lines.append("|" + " --- |" * (1 + len(by_ctrl)))
            for lab in labels:
                cells_ = [_cell_text(by_ctrl[c].get(lab, []), metric) for c in by_ctrl]
                lines.append(f"| {lab} | " + " | ".join(cells_) + " |")
            if metric == _metric_names(exp)[0]:
                lines += ["", _ranking_line(by_ctrl, metric)]
            fig = figure_name(axis, exp)
            if metric == _metric_names(exp)[0] and any(f.name == fig for f in figs):
                lines += ["", f"![{axis} — {exp}](figures/{fig})"]
    failed = [r for r in rows if r["status"] != "ok"]
    if failed:
        lines += ["", f"### Failed cells ({len(failed)})", ""]
        seen = set()
        for r in failed:
            k = (r["axis"], r["value_label"], r["controller"], r["experiment"])
            if k in seen:
                continue
            seen.add(k)
            lines.append(
                f"- {r['axis']} = {r['value_label']}, {r['controller']}, {r['experiment']}: {r['error'][:200]}"
            )
    if figs:
        lines += ["", "Figures: " + ", ".join(f"`figures/{p.name}`" for p in figs)]
    return "\n".join(lines) + "\n"
