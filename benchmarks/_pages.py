"""What the benchmarks that make a results page share: the summary, the page under its command, printed and written."""

from __future__ import annotations

import sys
import time
from pathlib import Path


def header(title: str, command: str, info: dict, note: str = "") -> list[str]:
    """A page's first lines: its title, the do-not-edit mark, and the command, version, commit, machine and wall that
    made it (`note` after the wall, e.g. what was reused)."""
    git = info.get("git") or {}
    at = f"commit `{git['commit'][:10]}`{' with local changes' if git.get('dirty') else ''}" if git else "a wheel"
    from wmr_sim.studies.report import SCRIPT_GENERATED

    return [
        f"# {title}",
        "",
        SCRIPT_GENERATED,
        "",
        f"Made by `{command}` — wmr {info.get('version')} at {at}, Python {info.get('python')}, "
        f"{info['machine']['cpus']} CPUs; {info['finished']}, {info['wall_s']:.0f} s{note}.",
    ]


def pop_page(argv: list[str]) -> tuple[list[str], str | None]:
    """`argv` without its ``--page FILE`` (for the benchmarks that read positional arguments), and FILE (None when
    absent); exits with a message when --page has no file name."""
    if "--page" not in argv:
        return argv, None
    i = argv.index("--page")
    if i + 1 >= len(argv):
        sys.exit("--page needs a file name")
    return [*argv[:i], *argv[i + 2 :]], argv[i + 1]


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


def from_run(run_dir: str | Path) -> str:
    """The sentence naming the command that made `run_dir` (its run.json), for a page made from a run's files; exits
    with a message when the directory records none."""
    from wmr_sim.io.provenance import read_run_info
    from wmr_sim.studies.report import statement

    info = read_run_info(Path(run_dir))
    if info is None:
        sys.exit(f"{run_dir}: not a run directory that records the command that made it (no run.json)")
    return f"The run `{run_dir}`: {statement(info)}"
