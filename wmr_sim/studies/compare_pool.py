"""The comparison's worker pool: jobs on forked processes that inherit the parent (trained controllers in memory,
closures), one controller's fault or the death of its process failing its own job only (`guarded_map`), and a
controller's exception carried back as text (`RemoteError`). `wmr_sim.studies.compare` runs its velocity rows and
its drive matrix on it."""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import traceback
from multiprocessing.connection import wait

from wmr_sim.io.pool import _die_with_parent


class RemoteError(Exception):
    """A controller's exception in a forked worker, as its parent writes it (type, message, traceback)."""

    def __init__(self, message: str, remote_type: str, remote_traceback: str) -> None:
        super().__init__(message, remote_type, remote_traceback)  # args: what pickling rebuilds it from
        self.remote_type, self.remote_traceback = remote_type, remote_traceback

    def __str__(self) -> str:
        return self.args[0]


def remote(exc: BaseException) -> RemoteError:
    """`exc` as a picklable `RemoteError`: its type's name, message and traceback as text."""
    if isinstance(exc, RemoteError):
        return exc
    msg = f"the controller called sys.exit({exc.code!r})" if isinstance(exc, SystemExit) else str(exc)
    return RemoteError(msg, type(exc).__name__, "".join(traceback.format_exception(exc)))


def carry_fault(result):
    """A (row, (where, exception)) result made picklable: the exception's traceback as text."""
    row, fault = result
    if fault is not None:
        where, exc = fault
        fault = (where, remote(exc))
    return row, fault


def guarded_map(fn, jobs: list, workers: int, on_result, on_death) -> None:
    """`on_result(k, fn(jobs[k]))` for every job as it finishes, on up to `workers` (0: one per core) forked processes
    that inherit this one (trained controllers, closures), taking the jobs in their order. A job that ends its
    process (``os._exit``, a signal, a crash in native code) or lets an exception out of `fn` gives
    ``on_result(k, on_death(job, cause))`` (`cause`: a `RemoteError`) and a fresh process takes the next job, so one
    controller cannot lose the others' rows. An interrupt here stops every worker and is raised. Without fork: in
    this process."""
    if "fork" not in mp.get_all_start_methods():
        for k, job in enumerate(jobs):
            on_result(k, fn(job))
        return
    ctx = mp.get_context("fork")
    todo = list(range(len(jobs)))[::-1]  # popped from the end: the jobs' order
    n = max(1, min(workers or (os.cpu_count() or 1), len(jobs)))
    busy: dict = {}  # connection → (process, job index)
    idle: list = []
    try:
        while todo or busy:
            while todo and len(busy) < n:
                conn, proc = idle.pop() if idle else _fork_worker(ctx, fn, jobs)
                k = todo.pop()
                conn.send(k)
                busy[conn] = (proc, k)
            for conn in wait(list(busy)):
                proc, k = busy.pop(conn)
                try:
                    kind, result = conn.recv()
                except (EOFError, OSError):  # the process is gone: this job's controller ended it
                    conn.close()
                    proc.join()
                    kind, result = "fault", _died(proc.exitcode)
                else:
                    idle.append((conn, proc))
                on_result(k, on_death(jobs[k], result) if kind == "fault" else result)
    finally:
        _stop_workers([*idle, *((c, p) for c, (p, _) in busy.items())], gently=not busy)
        for proc in mp.active_children():  # one forked as an interrupt came, in no list yet: not left to be joined
            if proc.name == "wmr-compare":
                proc.kill()
                proc.join(10)


def _fork_worker(ctx, fn, jobs):
    """A new worker process of `guarded_map` (named ``wmr-compare``) and the parent's end of its pipe."""
    parent, child = ctx.Pipe()
    # not a daemon: a controller may start processes of its own; `_stop_workers` and `_die_with_parent` end it
    proc = ctx.Process(target=_worker, args=(fn, jobs, child, os.getpid()), name="wmr-compare")
    proc.start()
    child.close()  # the worker's end lives in the worker only: its death is an end of file here
    return parent, proc


def _worker(fn, jobs: list, conn, parent: int) -> None:
    """A forked worker of `guarded_map`: the index of a job in, ("ok", its result) or ("fault", why) out, until
    told to stop (None). Ctrl-C is the parent's to handle; SIGTERM (the parent stopping it) ends it at once."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent(parent)
    try:
        while (k := conn.recv()) is not None:
            try:
                msg = ("ok", fn(jobs[k]))
            except BaseException as exc:  # a controller's KeyboardInterrupt, or the row's own bug: this job fails
                msg = ("fault", remote(exc))
            try:
                conn.send(msg)
            except Exception as exc:  # a result that does not pickle
                conn.send(("fault", remote(exc)))
    except (EOFError, OSError):  # the parent is gone
        pass


def _died(code: int | None) -> RemoteError:
    """Why a worker's process ended without its row, from its exit code."""
    if code is not None and code < 0:
        try:
            how = f"was killed by {signal.Signals(-code).name}"
        except ValueError:
            how = f"was killed by signal {-code}"
    else:
        how = f"exited with status {code} (os._exit or a crash in native code)"
    msg = f"its process {how}"
    return RemoteError(msg, "WorkerDied", f"WorkerDied: {msg} (no traceback: the process is gone)\n")


TERM_GRACE_S = 2.0
"""How long a terminated worker has to end before it is killed."""


def _stop_workers(workers: list, *, gently: bool) -> None:
    """End `guarded_map`'s workers: told to stop when all is done, else terminated (an interrupt, a failure) and
    killed after `TERM_GRACE_S` (a worker forked from a threaded process can be stuck where its SIGTERM handler
    never runs: Ctrl-C must not wait for it)."""
    for conn, proc in workers:
        try:
            if gently:
                conn.send(None)
            else:
                proc.terminate()
        except OSError:
            pass
    for conn, proc in workers:
        proc.join(timeout=10 if gently else TERM_GRACE_S)
        if proc.is_alive():
            proc.kill()
            proc.join()
        conn.close()
