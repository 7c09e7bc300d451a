"""What the benchmarks that make a results page share: the summary, the page under its command, printed and written."""

from __future__ import annotations

import time
from pathlib import Path


def finish(out: Path, summ: dict, argv: list[str], started: float, source: dict, script: str, page, to) -> str:
    """Write `summ` to `out`/summary.json and `page(summ, command, run_info)` to `to` (if given); print the page."""
    from wmr_sim.io import runs
    from wmr_sim.io.provenance import run_info

    runs.write_json(out / "summary.json", summ)
    info = run_info(argv, started, time.time(), source)
    text = page(summ, " ".join([f".venv/bin/python benchmarks/{script}", *argv]), info)
    print(text)
    if to:
        runs.write_text(Path(to), text)
    return text
