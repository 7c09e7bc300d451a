"""The run-directory and resume guards of the `wmr` commands: the clean failure (`Fail`, its exit codes), what a
command's new directory may hold before it has a result and its removal when the command fails or is stopped before
it, what --resume and --checkpoint accept, and the provenance each finished run records (`record_runs`)."""

from __future__ import annotations

import shutil
import sys
import time
from pathlib import Path

from wmr_sim.controllers.adp import DESIGN_NAMES
from wmr_sim.io import provenance, runs
from wmr_sim.settings import build, load_toml
from wmr_sim.studies.experiments import training_progress

EXIT_BAD_INPUT = 2
EXIT_FAILED = 1


class Fail(Exception):
    """A command's clean failure: exit `code` with `msg` on stderr (no traceback)."""

    def __init__(self, code: int, msg: str) -> None:
        super().__init__(msg)
        self.code = code


NO_RESULT = {
    "config.toml",
    "recording.rrd",
    ".recording.rrd.tmp",
    ".wmr-run",
    "model_card.json",
    "model_files.json",
    "model",
}
"""What a run directory holds before it has any result: its marker, its settings, its robot's record
(`wmr_sim.studies.model_record`: the model card, the files read and their copies in model/) and the start of its
recording (and folders with nothing in them, `holds_no_result`)."""


def holds_no_result(out: Path) -> bool:
    """Whether the directory `out` holds nothing but `NO_RESULT` (a recording's temporary file among them) and
    empty folders (a checkpoint/ that a full disk left empty)."""
    for p in out.iterdir():
        if p.name in NO_RESULT:
            continue
        if p.is_dir() and not p.is_symlink():
            if any(p.iterdir()):
                return False
        elif p.name not in NO_RESULT and not (p.name.startswith(".recording.rrd.") and p.name.endswith(".tmp")):
            return False
    return True


def discard_unfinished(args) -> list[Path]:
    """Remove the output directories this command created that hold no result yet (no metrics, no checkpoint,
    no finished seed), so the same command can run again once the cause of the failure is fixed; returns them."""
    gone = []
    for out in getattr(args, "new_outs", []):
        # only a directory this process claimed: a run that lost the claim to another leaves the winner's alone
        if runs.claimed_by_this_process(out) and out.is_dir() and holds_no_result(out):
            shutil.rmtree(out, ignore_errors=True)
            gone.append(out)
    return gone


def refuse_with_resume(args, options: tuple[str, ...]) -> None:
    """--resume continues with the run's own settings: any of `options` given beside it is refused, named."""
    given = [f"--{k.replace('_', '-')}" for k in options if getattr(args, k, None) is not None]
    if given:
        raise Fail(EXIT_BAD_INPUT, f"--resume continues with the run's own settings; drop {', '.join(given)}")


def interrupted(args, out: Path, kept: str, resume: str) -> Fail:
    """The exit of a resumable command stopped by Ctrl-C or SIGTERM: how to finish it, or — stopped before anything
    was finished, its directory removed — that the same command can simply run again."""
    if out in discard_unfinished(args) or not out.exists():
        return Fail(130, nothing_finished(f"{out} is removed"))
    return Fail(130, f"interrupted; {kept}: {resume}")


def nothing_finished(what: str) -> str:
    """The words of an interrupt that left nothing to finish (`what`: what became of the run directory)."""
    return f"interrupted before anything finished: {what}, so the same command can run again"


def refuse_partial(ckpt: Path, partial: bool) -> None:
    """A training that stopped before its last cycle (interrupted, diverged, a full disk) is refused as
    --checkpoint unless `partial` (--partial) asks for it; then it is used, and said so."""
    cycles = None  # without its settings, its metrics alone say whether it stopped early
    if (ckpt / "config.toml").is_file():
        cycles = build({k: v for k, v in load_toml(ckpt / "config.toml").items() if k == "train"}).train.cycles
    done, finished = training_progress(ckpt, cycles)
    if finished or done is None:
        return
    what = f"its training stopped after cycle {done}" + (f" of {cycles}" if cycles is not None else "")
    if not partial:
        raise Fail(
            EXIT_BAD_INPUT,
            f"--checkpoint {str(ckpt)!r}: {what}; finish it with `wmr train --resume {ckpt}`, or give --partial to "
            "use it as it is",
        )
    print(f"wmr: --partial: using {ckpt} although {what}", file=sys.stderr)


def refuse_not_ours(d: Path) -> None:
    """A --resume writes into its directory: only one a wmr run made (its marker), never a folder of the user's that
    merely holds a run's files. A directory without a run's settings is left to the command to name."""
    if runs.is_ours(d) or not any((d / f).is_file() for f in ("config.toml", "sweep.toml")):
        return
    raise Fail(
        EXIT_BAD_INPUT,
        f"--resume {str(d)!r} is not a run directory wmr made (no {runs.MARKER} in it): nothing in it is touched. "
        f"A run made by a wmr from before the marker can be adopted with: touch {d / runs.MARKER}",
    )


def designs_meta(meta, cfg: Path) -> tuple[list[str], list[int], str]:
    """The ``[designs]`` table of a designs comparison's config.toml (`cfg`) as (designs, seeds, rates), or a
    `Fail` naming the file and the field: list, non-empty known design names, each once; seeds, non-empty
    integers >= 0, each once; rates, "tuned" or "settings"."""
    where = f"--resume: {str(cfg)!r} [designs]"
    if not isinstance(meta, dict):
        raise Fail(EXIT_BAD_INPUT, f"{where} must be a table, got {type(meta).__name__}")
    names, seed_list, rates = meta.get("list"), meta.get("seeds"), meta.get("rates", "tuned")
    if not isinstance(names, list) or not names or not all(isinstance(d, str) for d in names):
        raise Fail(EXIT_BAD_INPUT, f"{where} list must be a non-empty list of design names, got {names!r}")
    bad = [d for d in names if d not in DESIGN_NAMES]
    if bad:
        raise Fail(EXIT_BAD_INPUT, f"{where} list: unknown design(s) {bad}; choose from {', '.join(DESIGN_NAMES)}")
    if len(set(names)) != len(names):
        raise Fail(EXIT_BAD_INPUT, f"{where} list: a design is given twice in {names!r}")
    ok = isinstance(seed_list, list) and seed_list
    if not ok or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seed_list):
        raise Fail(EXIT_BAD_INPUT, f"{where} seeds must be a non-empty list of integers >= 0, got {seed_list!r}")
    if len(set(seed_list)) != len(seed_list):
        raise Fail(EXIT_BAD_INPUT, f"{where} seeds: a seed is given twice in {seed_list!r}")
    if rates not in ("tuned", "settings"):
        raise Fail(EXIT_BAD_INPUT, f"{where} rates must be 'tuned' or 'settings', got {rates!r}")
    return list(names), list(seed_list), rates


def record_runs(args, argv: list[str], started: float, source: dict | None) -> None:
    """Each run directory this command wrote (or resumed) records the command, version and machine that made it
    (`wmr_sim.io.provenance.RUN_INFO`): what `wmr report` states above every table it generates."""
    resumed = getattr(args, "resume", None) and not getattr(args, "left_as_is", False)
    outs = [*getattr(args, "new_outs", []), *([Path(args.resume)] if resumed else [])]
    info = None
    for out in dict.fromkeys(outs):
        if out.is_dir() and not holds_no_result(out):
            info = info or provenance.run_info(argv, started, time.time(), source)
            provenance.record_run(out, info)


def kept(args, gone: list[Path]) -> str:
    """What a failed or interrupted command left: its checkpoint, its unfinished directory removed, or nothing."""
    outs = [o for o in getattr(args, "new_outs", []) if o not in gone and o.is_dir()]
    ckpt = [o for o in outs if (o / "checkpoint" / runs.CHECKPOINT_FILE).is_file()]
    if ckpt:
        return f"the last good checkpoint is kept in {ckpt[0]}; finished files are intact"
    if gone:
        return f"nothing was finished: {gone[0]} is removed, so the same command can run again"
    if outs:
        return f"no checkpoint had been written; what finished is in {outs[0]}"
    return "no checkpoint had been written; finished files are intact"
