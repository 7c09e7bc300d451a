"""The `wmr` command (also `python -m wmr_sim`).

    wmr train            supervised drive (eq. 27) → a run directory with the trained VNC and PNC
    wmr velocity-test    eq. (28) with any velocity loop (--loop; default the trained VNC, learning on or --frozen)
    wmr drive            autonomous drive: planner → posture controller (--posture) → loop (--loop) → plant
    wmr reproduce        every experiment of the paper's section 4 → metrics, figures, report.md
    wmr compare          every velocity loop and posture controller on the same tests → table, figures
    wmr sweep            a mismatch study: every cell of a sweep file → results.parquet, figures, report.md
    wmr model-card       the plant as MuJoCo computes it beside the controllers' nominal model
    wmr bench            the per-control-step cost of the loops (plant, VNC acting/learning, drive)
    wmr report           results pages (docs/results) and the README's table, generated from run directories

Settings: defaults reproduce the paper; `--config FILE.toml` overrides them ([train], [plant], [vnc]);
command-line options override the file. Bad input exits with status 2 and a message naming the field.

This module parses the command line only (`wmr_sim.cli.args`), so that `wmr --help` is instant; the commands
are `wmr_sim.cli.commands`, run by `wmr_sim.cli.dispatch`, their run-directory and resume guards
`wmr_sim.cli.guards`, their own options' checks `wmr_sim.cli.options`.
"""

from __future__ import annotations

import signal
import sys

from wmr_sim.cli.args import build_parser

LIST_OPTIONS = ("--start-offset",)
"""Options whose value may start with a minus (``--start-offset -0.5,0,0``), which argparse would take for an option."""


def _join_negative_values(argv: list[str]) -> list[str]:
    """`argv` with each of `LIST_OPTIONS` joined to a value that starts with a minus (``--start-offset=-0.5,0,0``)."""
    out = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a in LIST_OPTIONS and i + 1 < len(argv) and argv[i + 1].startswith("-") and argv[i + 1][1:2].isdigit():
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    """`wmr ARGS…` (`argv`; default the process's): the command's exit status (`wmr_sim.cli.dispatch.run`)."""
    argv = _join_negative_values(list(sys.argv[1:] if argv is None else argv))
    args = build_parser().parse_args(argv)
    # SIGTERM stops every command as Ctrl-C does: what is finished is kept, the unfinished run directory removed
    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, signal.default_int_handler)
    # the commands and the simulator after parsing (a real need for laziness), so `wmr --help` is instant
    from wmr_sim.cli.dispatch import run

    return run(args, argv)


if __name__ == "__main__":
    sys.exit(main())
