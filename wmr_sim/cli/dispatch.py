"""One `wmr` command run from its parsed arguments (`run`): its function of `wmr_sim.cli.commands.COMMANDS`, the
--resume lock, the provenance of what it wrote, and every way it can end turned into an exit status and a message —
bad input 2, a failed run 1, an interrupt 130 — with what it left (a checkpoint kept, an unfinished directory
removed)."""

from __future__ import annotations

import multiprocessing as mp
import sys
import time
from pathlib import Path

from wmr_sim.cli.commands import COMMANDS
from wmr_sim.cli.guards import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    Fail,
    discard_unfinished,
    kept,
    nothing_finished,
    record_runs,
    refuse_not_ours,
)
from wmr_sim.controllers.protocols import DivergenceError
from wmr_sim.io import runs
from wmr_sim.io.provenance import source_state
from wmr_sim.plant.model_file import ModelFileError
from wmr_sim.registry import ControllerError
from wmr_sim.settings import ConfigError
from wmr_sim.studies.experiments import RunWriteError, TrainingInterrupted
from wmr_sim.tasks.episodes import EpisodeFailed, TrainingDiverged

ONE_EPISODE = ("velocity-test", "drive")
"""The commands whose run is one episode: one that could not write all its files is removed (run it again), as
there is nothing to resume."""


def run(args, argv: list[str]) -> int:
    """Run the command `args` were parsed for (`argv`: the command line, recorded in each run directory it writes);
    returns its exit status, a failure's message on stderr."""

    def fail(code: int, msg: str) -> int:
        print(f"wmr {args.command}: error: {msg}", file=sys.stderr)
        return code

    gone: list[Path] = []
    started = time.time()
    source = None
    if args.command not in ("view", "report", "plot", "model-card"):  # the commands that write run directories
        source = source_state()
    try:
        try:
            if getattr(args, "resume", None) and Path(args.resume).is_dir():
                refuse_not_ours(Path(args.resume))
                runs.lock_run(args.resume)  # one process at a time resumes a run; a second is refused at once
            code = COMMANDS[args.command](args)
            if code == 0:
                record_runs(args, argv, started, source)
            return code
        except BaseException as exc:
            if isinstance(exc, OSError) and args.command in ONE_EPISODE:  # a full disk: no half result is kept
                for out in getattr(args, "new_outs", []):
                    if runs.claimed_by_this_process(out) and out.is_dir():
                        runs.remove_run_files(out)
            gone = discard_unfinished(args)
            raise
        finally:
            runs.release_locks()
            _end_children()
    except Fail as exc:
        return fail(exc.code, str(exc))
    except (ConfigError, runs.RunDirError, runs.CheckpointError, ControllerError, ModelFileError) as exc:
        return fail(EXIT_BAD_INPUT, str(exc))
    except (TrainingDiverged, EpisodeFailed, DivergenceError, RunWriteError) as exc:
        return fail(EXIT_FAILED, f"{exc} ({kept(args, gone)})")
    except OSError as exc:  # a file the command could not read or write: a full disk, a read-only folder
        where = f" ({exc.filename})" if exc.filename else ""
        return fail(EXIT_FAILED, f"could not read or write a file{where}: {exc.strerror or exc} ({kept(args, gone)})")
    except TrainingInterrupted as exc:
        return fail(130, str(exc))
    except KeyboardInterrupt:
        # stopped before the command's own handler could say so (while it started up): the same words as it would
        if gone:
            return fail(130, nothing_finished(f"{gone[0]} is removed"))
        if not getattr(args, "resume", None) and not any(o.exists() for o in getattr(args, "new_outs", [])):
            return fail(130, nothing_finished("nothing was written"))
        return fail(130, f"interrupted ({kept(args, gone)})")


def _end_children() -> None:
    """Kill any worker process the command leaves behind (one forked as an interrupt came, say): the interpreter
    would otherwise wait for it at exit, and the command never end."""
    for proc in mp.active_children():
        if proc.name.startswith("wmr-"):  # ours (`compare_pool.fork_worker`); a caller's own processes are its own
            proc.kill()
            proc.join(10)
