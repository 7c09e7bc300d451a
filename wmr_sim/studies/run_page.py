"""The page `wmr report` writes for a run that has no report.md of its own (``wmr train``, ``velocity-test``,
``drive``): its figures, its metrics, the settings it ran with that are not the defaults, and its model card — under
the statement of the command that made it (`wmr_sim.studies.report`).

- **Figures**: ``figures/*.png`` of the run; for a train or velocity-test run made before runs drew them, drawn from
  its files (`wmr_sim.studies.run_figures.missing`) into the page's own figure folder, never into the run.
- **Metrics**: metrics.json, one row per key: a number to 4 significant digits, a per-cycle list as its length,
  first, last and least value.
- **Settings**: every ``table.key`` of its config.toml whose value is not the default's (`wmr_sim.settings.build`),
  and the run's own tables (its checkpoint, loop, pattern, posture).
- **Model card**: ``model_card.json`` as `wmr model-card` prints it (`wmr_sim.plant.card.table_text`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from wmr_sim.settings import build
from wmr_sim.studies import plot, run_figures


def _value(v: object) -> str:
    """A metric's value as a table cell."""
    if isinstance(v, bool):
        text = "yes" if v else "no"
    elif isinstance(v, int):
        text = str(v)
    elif isinstance(v, float):
        text = f"{v:.4g}" if math.isfinite(v) else str(v)
    elif isinstance(v, list) and v and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v):
        text = f"{len(v)} values: first {v[0]:.4g}, last {v[-1]:.4g}, least {min(v):.4g}"
    elif isinstance(v, str):
        text = v
    else:
        text = json.dumps(v)
        text = text if len(text) <= 100 else text[:97] + "..."
    return text.replace("|", "\\|").replace("\n", " ")


def metrics_table(run_dir: Path) -> list[str]:
    """The run's metrics.json as a Markdown table (a line saying so where it cannot be read)."""
    f = run_dir / "metrics.json"
    try:
        m = json.loads(f.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        return [f"metrics.json cannot be read ({type(exc).__name__})."]
    if not isinstance(m, dict) or not m:
        return ["metrics.json holds no metrics."]
    return ["| metric | value |", "| --- | --- |", *(f"| `{k}` | {_value(v)} |" for k, v in m.items())]


def settings_lines(run_dir: Path) -> list[str]:
    """The settings of the run's config.toml that are not the defaults', and its own tables, as a list."""
    run = plot.flat_config(run_dir)
    if not run:
        return ["The run has no config.toml."]
    defaults = plot.flat_config_of(build({}).to_dict())
    keys = plot.differing([defaults, run])
    if not keys:
        return ["Every setting is the default."]
    lines = ["Where the run's settings (config.toml) are not the defaults, and its own tables:", ""]
    for k in keys:
        shown = f"`{k} = {plot.show(run[k])}`" if k in run else f"`{k}` unset (default {plot.show(defaults[k])})"
        lines.append(f"- {shown}")
    return lines


def model_card_lines(run_dir: Path) -> list[str]:
    """The run's model card (model_card.json) as `wmr model-card` prints it, in a code block."""
    from wmr_sim.plant.card import table_text  # MuJoCo: only where a card is shown

    f = run_dir / "model_card.json"
    if not f.is_file():
        return ["The run has no model_card.json (made before runs recorded one)."]
    try:
        card = json.loads(f.read_text(encoding="utf-8"))
        try:
            main = json.loads((run_dir / "model_files.json").read_text(encoding="utf-8"))["files"][0]["path"]
        except (OSError, ValueError, KeyError, IndexError, TypeError):
            main = "the run's robot"
        text = table_text(card["plant"], card["nominal"], main)
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        return [f"model_card.json cannot be read ({type(exc).__name__}: {exc})."]
    return ["```text", text, "```"]


def figures(run_dir: Path, command: str, scratch: Path) -> list[Path]:
    """The run's figures: its ``figures/*.png``, or those `run_figures.missing` draws into `scratch` from its files."""
    own = sorted((run_dir / "figures").glob("*.png")) if (run_dir / "figures").is_dir() else []
    return own or sorted(run_figures.missing(run_dir, command, scratch))


def body(run_dir: Path, argv: list[str], figs: list[Path]) -> str:
    """The page's Markdown below the statement: its title (the command), figures, metrics, settings, model card.
    Figures are linked as ``figures/<name>`` (`wmr_sim.studies.report` points them at the page's folder)."""
    from wmr_sim.studies.report import what_it_computes

    lines = [f"# wmr {' '.join(what_it_computes(argv))}", ""]
    lines += [f"The run `{run_dir.name}`.", "", "## Figures", ""]
    lines += [line for f in figs for line in (f"![{f.stem}](figures/{f.name})", "")] or ["The run has no figures.", ""]
    lines += ["## Metrics", "", *metrics_table(run_dir), "", "## Settings", "", *settings_lines(run_dir)]
    lines += ["", "## Model card", "", *model_card_lines(run_dir), ""]
    return "\n".join(lines)
