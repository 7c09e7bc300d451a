"""The outputs of `wmr compare`: its run directory's metrics.json, details.json, table.csv, report.md and
figures (`write_outputs`), what a stopped comparison keeps (`keep_finished`), the table read back, refused when
damaged (`read_table_csv`), and `--merge` of finished comparisons into one report (`merge`)."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

from wmr_sim.controllers.planner import ARC_GAMMA_FIG11 as ARC_GAMMA
from wmr_sim.io import runs
from wmr_sim.registry import canonical
from wmr_sim.settings import ConfigError, Settings
from wmr_sim.tasks.rows import DRIVE_EXPERIMENTS, DRIVE_METRICS, VELOCITY_EXPERIMENTS, VELOCITY_METRICS

LEARNED_METRICS = ("training_steps", "training_wall_s")


def failure_summary(failures: list[dict], most: int = 5) -> str:
    """`_Errors.failures` in a line: each distinct error once, with the first row it failed and how many more."""
    by_error: dict[str, list[str]] = {}
    for f in failures:
        by_error.setdefault(f["error"], []).append(f["row"])
    said = [
        f"{rows[0]}{f' and {len(rows) - 1} more row(s)' if len(rows) > 1 else ''}: {error}"
        for error, rows in list(by_error.items())[:most]
    ]
    more = len(by_error) - most
    return "; ".join(said) + (f"; {more} other error(s)" if more > 0 else "")


INCOMPLETE = "comparison.incomplete"
"""The metrics.json key of a comparison that stopped before its end: why (its table holds the rows that finished)."""


def keep_finished(out: Path, partial: dict, exc: BaseException) -> int:
    """A stopped comparison's finished rows (`run_comparison`'s `partial`) written to table.csv, metrics.json and
    report.md, which say it stopped and why (``comparison.incomplete``); returns the number of rows (0: nothing
    written). Writes the table first: a second interrupt while writing still leaves it."""
    table = {e: rows for e, rows in partial.get("table", {}).items() if rows}
    n = sum(len(rows) for rows in table.values())
    if not n:
        return 0
    why = "interrupted by Ctrl-C or SIGTERM" if isinstance(exc, KeyboardInterrupt) else f"{type(exc).__name__}: {exc}"
    write_table_csv(table, out / TABLE_FILE)
    errors = partial.get("errors")
    metrics = {**flat_metrics(table), INCOMPLETE: why}
    if errors is not None:
        metrics["comparison.controller_errors"] = errors.count
        metrics["comparison.controller_failures"] = list(errors.failures)
    runs.write_json(out / "metrics.json", metrics)
    note = f"**Incomplete**: the comparison stopped, {why}; the {n} row(s) below are those that finished.\n"
    runs.write_text(out / "report.md", "# Controller comparison (`wmr compare`)\n\n" + note + tables_md(table) + "\n")
    return n


def write_outputs(out: Path, metrics: dict, details: dict, settings: Settings | None) -> None:
    """metrics.json, details.json, table.csv, figures/ and report.md of a comparison."""
    runs.write_json(out / "metrics.json", metrics)
    runs.write_json(out / "details.json", {k: v for k, v in details.items() if k != "table"})
    write_table_csv(details["table"], out / TABLE_FILE)
    figures(details["table"], out / "figures")
    head = "# Controller comparison (`wmr compare`)\n\n"
    runs.write_text(out / "report.md", head + (report(details, settings) if settings else tables_md(details["table"])))


def flat_metrics(table: dict) -> dict:
    """{experiment: {controller: row}} as metrics.json keys ``comparison.<experiment>.<controller>.<metric>``."""
    return {
        f"comparison.{e}.{c}.{k}": v for e, rows in table.items() for c, row in rows.items() for k, v in row.items()
    }


TABLE_FILE = "table.csv"
"""The comparison as one machine-readable table: a row per (experiment, controller), a column per metric."""


def write_table_csv(table: dict, path: Path) -> None:
    """`table` ({experiment: {controller: row}}) as `TABLE_FILE`: a row per (experiment, controller), a column per
    metric any row has, every float's digits (`read_table_csv` reads it back exactly)."""
    cols: list[str] = []
    for rows in table.values():
        for r in rows.values():
            cols += [k for k in r if k not in cols]
    buf = io.StringIO()
    w = csv.DictWriter(buf, ["experiment", "controller", *cols], lineterminator="\n")
    w.writeheader()
    for exp, rows in table.items():
        for name, r in rows.items():
            w.writerow({"experiment": exp, "controller": name, **{k: _csv(r.get(k)) for k in cols}})
    runs.write_text(path, buf.getvalue())


def _csv(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)  # every digit: a merged report equals the original
    return v


def read_table_csv(path: Path) -> dict:
    """A `write_table_csv` file back as {experiment: {controller: row}} (numbers as floats, exactly). A file that is
    not one — not UTF-8, empty, header only, cut mid-row, a row of another width — is refused (`ConfigError`
    naming it and the line)."""
    try:
        text = Path(path).read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{str(path)!r} is not UTF-8 text (byte {exc.start}): not a `wmr compare` table") from None
    except OSError as exc:
        raise ConfigError(f"{str(path)!r} cannot be read: {exc.strerror or exc}") from None
    try:
        lines = list(csv.reader(io.StringIO(text, newline=""), strict=True))
    except csv.Error as exc:
        raise ConfigError(f"{str(path)!r} is not a well-formed CSV table: {exc}") from None
    if not text.strip():
        raise ConfigError(f"{str(path)!r} is empty: not a `wmr compare` table")
    if lines[0][:2] != ["experiment", "controller"]:
        raise ConfigError(f"{str(path)!r} has no header 'experiment,controller,…': not a `wmr compare` table")
    if len(lines) == 1:
        raise ConfigError(f"{str(path)!r} holds a header and no rows: nothing to merge")
    if not text.endswith("\n"):
        raise ConfigError(f"{str(path)!r} ends mid-row (line {len(lines)} is cut short): the run did not finish it")
    head = lines[0]
    unknown = [c for c in head[2:] if c not in TABLE_COLUMNS]
    if unknown or len(set(head)) != len(head) or not any(c in _NUMBER_COLUMNS for c in head[2:]):
        what = f"unknown column(s) {unknown}" if unknown else "no metric column, or a column twice"
        raise ConfigError(
            f"{str(path)!r} line 1: {what} in the header {head}: not a `wmr compare` table (its columns are "
            f"experiment, controller and metrics of {', '.join(TABLE_COLUMNS)})"
        )
    table: dict = {}
    seen: dict = {}
    for n, cells in enumerate(lines[1:], start=2):
        if len(cells) != len(head):
            raise ConfigError(
                f"{str(path)!r} line {n}: {len(cells)} cells under {len(head)} columns: the table is damaged"
            )
        exp, name = cells[0], cells[1]
        if not exp or not name:
            raise ConfigError(f"{str(path)!r} line {n}: a row without its experiment or controller")
        first = seen.get((exp, _same(name)))
        if first is not None:
            same = "" if first == name else f" (as {first!r}: the same file)"
            raise ConfigError(f"{str(path)!r} line {n}: a second row of {exp} / {name}{same}")
        seen[(exp, _same(name))] = name
        table.setdefault(exp, {})[name] = {
            k: _cell(v, k, f"{str(path)!r} line {n}") for k, v in zip(head[2:], cells[2:], strict=True) if v != ""
        }
    return table


def _same(name: str) -> tuple:
    """What identifies a table's controller: each part of a drive row's ``posture+loop`` by
    `wmr_sim.registry.canonical`, so a controller file spelt two ways (``ctl/a.py:make``, ``./ctl/a.py:make``) is
    one."""
    try:
        return tuple(canonical(part) for part in name.split("+"))
    except (OSError, RuntimeError, ValueError):  # a name no path resolves: only itself
        return (name,)


_TEXT_COLUMNS = ("failure",)


_FLAG_COLUMNS = ("reached_end",)


_NUMBER_COLUMNS = tuple(
    dict.fromkeys(
        (*VELOCITY_METRICS, "rms_v_std", "rms_w_std", "seeds", "failed_seeds", *DRIVE_METRICS, *LEARNED_METRICS)
        + ("us_per_step",)
    )
)


TABLE_COLUMNS = (*_NUMBER_COLUMNS, *_FLAG_COLUMNS, *_TEXT_COLUMNS)
"""The metric columns a `write_table_csv` table may hold (after experiment, controller); `read_table_csv` refuses
any other."""


def _cell(v: str, column: str, where: str):
    """One cell of `column` as written: a number (int or float, NaN and ±inf included), True/False of a flag, the
    text of a failure; anything else a ConfigError naming `where` and the column."""
    if column in _TEXT_COLUMNS:
        return v
    if column in _FLAG_COLUMNS and v in ("True", "False"):
        return v == "True"
    try:
        return int(v) if v.lstrip("-").isdigit() else float(v)
    except ValueError:
        raise ConfigError(f"{where}, column {column}: {v!r} is not a number") from None


def merge(run_dirs: list[str | Path], out: str | Path) -> dict:
    """`wmr compare --merge RUN_DIR…`: the tables of earlier comparisons joined into one report in `out`. A
    controller in several runs keeps the first run's name and gets ``@<run folder>`` in the others."""
    dirs = [Path(d) for d in run_dirs]
    for d in dirs:
        if not (d / TABLE_FILE).is_file():
            raise ConfigError(f"--merge {str(d)!r} holds no {TABLE_FILE} (not a `wmr compare` run directory)")
    if len({d.resolve() for d in dirs}) != len(dirs):
        raise ConfigError("--merge: a run directory is given twice")
    tables = []
    for d in dirs:  # every table read (a damaged one refused) before anything is written
        try:
            tables.append(read_table_csv(d / TABLE_FILE))
        except ConfigError as exc:
            raise ConfigError(f"--merge {str(d)!r}: {exc}") from None
    out = runs.prepare_out_dir(out)
    table: dict = {}
    for d, source in zip(dirs, tables, strict=True):
        for exp, rows in source.items():
            merged = table.setdefault(exp, {})
            spelt = {_same(k): k for k in merged}  # a controller file spelt two ways is one controller
            for name, row in rows.items():
                first = spelt.get(_same(name))
                merged[name if first is None else f"{first}@{d.name}"] = row
    order = [*VELOCITY_EXPERIMENTS, *DRIVE_EXPERIMENTS]
    table = {e: table[e] for e in sorted(table, key=lambda e: order.index(e) if e in order else len(order))}
    metrics = flat_metrics(table)
    metrics["comparison.merged_from"] = [str(d) for d in dirs]
    write_outputs(out, metrics, {"table": table, "merged_from": [str(d) for d in dirs]}, None)
    return metrics


def figures(table: dict, figs: Path) -> list[Path]:
    """A bar chart per experiment: RMS v and ω (velocity tests) or RMS and max cross-track (drives)."""
    from wmr_sim.io.figures import comparison_figure  # matplotlib: only where a figure is drawn

    made = []
    for exp, rows in table.items():
        if exp in VELOCITY_EXPERIMENTS:
            metrics = ("rms_v", "rms_w", "rms_v_settled", "rms_w_settled")
            ylabel = "RMS error [m/s, rad/s]"
        else:
            metrics = ("rms_cross_track_m", "max_cross_track_m") + (("overshoot_m",) if "right_turn" in exp else ())
            ylabel = "cross-track error [m]"
        made.append(comparison_figure(rows, metrics, figs / f"compare_{exp}.png", title=exp, ylabel=ylabel))
    return made


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "—"
        return f"{v:.4f}" if abs(v) < 100 else f"{v:.0f}"
    return str(v)


_TITLES = {
    "eq27": "Eq. (27), the training pattern (DHP: one more cycle after training; classic loops: their tuning run)",
    "eq28": "Eq. (28), the velocity test",
    "cosine": "Eq. (29) cosine path",
    "right_turn": "Right turn, no arc-line",
    "right_turn_arc_line": f"Right turn, arc-line γ = {ARC_GAMMA}",
    "decaying_sine": "Eq. (30) decaying sinusoid",
}


def report(details: dict, settings: Settings) -> str:
    """The comparison as Markdown: tuned gains, a table per experiment, tracking levels reached."""
    table = details["table"]
    lines = []
    t = details["tuning"]
    if t:
        lines.append(
            "Classic loops tuned on eq. (27) only (grid of Kp × Ki/Kp, score RMS v/floor + RMS ω/floor): "
            + "; ".join(f"{k} Kp {v['kp']:g}/s, Ki {v['ki']:g}/s² (score {v['score']:.2f})" for k, v in t.items())
            + f". Best classic loop (used under the posture controllers): **{details['best_classic']}**."
        )
    sel = details.get("selection")
    if sel:
        behind = ", ".join(details.get("drive_loops", [])) or "—"
        lines.append(
            f"\nVelocity loops: {', '.join(sel['loops']) or 'none'}; posture controllers: "
            f"{', '.join(sel['postures']) or 'none'}, each in front of {behind}."
        )
    for algo in ("sac", "ppo"):
        label = algo.upper()
        if algo in details:
            seeds = ", ".join(
                f"seed {r['seed']}: eq28 v {r['eq28.rms_v']:.4f} ω {r['eq28.rms_w']:.4f} ({r['wall_s']:.0f} s)"
                for r in details[algo]
            )
            lines.append(
                f"\n{label}: setup `{details[f'{algo}_setup']}` (`wmr_sim.envs.rl_baseline`), "
                f"{details[f'{algo}_steps']} "
                f"steps per seed; the row is the mean over {len(details[algo])} seed(s) ({seeds})."
            )
        elif f"{algo}_skipped" in details:
            lines.append(f"\n{label} left out: {details[f'{algo}_skipped']}.")
        else:
            lines.append(f"\n{label} left out (compare.{algo}_steps = 0; `wmr compare` trains it).")
    for algo in ("sac", "ppo"):
        if f"{algo}_path" in details:
            sp = details[f"{algo}_path"]
            lines.append(
                f"\n{algo.upper()} as a posture controller (rows `{algo}+…` of the path tables): {sp['steps']} "
                f"steps on `WMR-Path-v0` with random paths (none of the test paths) over the computed-torque loop, "
                f'{sp["train_wall_s"]:.0f} s (`rl_baseline.PATH_SETUPS["{algo}"]`).'
            )
    lines.append(tables_md(table))
    if details.get("errors"):
        lines.append(f"\n{details['errors']} row(s) failed with an exception of their controller (errors.log).")
    lv = details.get("levels", {})
    if lv:
        lines.append(_levels_md(lv, settings))
    return "\n".join(lines) + "\n"


def tables_md(table: dict) -> str:
    """A Markdown table per experiment."""
    lines = []
    for exp, rows in table.items():
        cols = VELOCITY_METRICS if exp in VELOCITY_EXPERIMENTS else DRIVE_METRICS
        # the constraint counts stay in metrics.json; the report shows their time fractions
        cols = [c for c in cols if any(c in r for r in rows.values()) and not c.endswith("_violations")]
        extra = [c for c in (*LEARNED_METRICS, "us_per_step") if any(c in r for r in rows.values())]
        lines += ["", f"### {_TITLES.get(exp, exp)}", "", "| controller | " + " | ".join(cols + extra) + " |"]
        lines.append("|" + " --- |" * (1 + len(cols) + len(extra)))
        for name, r in rows.items():
            cells = [_fmt(r.get(c, float("nan"))) for c in cols + extra]
            note = f" ({r['failure']})" if r.get("failure") else ""
            lines.append(f"| {name}{note} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _levels_md(lv: dict, settings: Settings) -> str:
    lines = []
    if lv:
        levels = [x["level"] for x in next(iter(lv.values()))]
        lines += ["", "### Steps (and training wall seconds) to reach an eq. (27) RMS v level", ""]
        lines.append(
            "DHP: the RMS of each training cycle (learning on); SAC, PPO: a deterministic eq. (27) episode every "
            f"{settings.compare.sac_eval_every} / {settings.compare.ppo_eval_every} steps. — : not reached within "
            "the budget."
        )
        lines += ["", "| controller | " + " | ".join(f"≤ {x:g} m/s" for x in levels) + " |"]
        lines.append("|" + " --- |" * (1 + len(levels)))
        for name, rows in lv.items():
            cells = [f"{r['steps']} ({r['wall_s']:.0f} s)" if r["steps"] is not None else "—" for r in rows]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
