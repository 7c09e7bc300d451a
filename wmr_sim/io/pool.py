"""Independent jobs on worker processes (spawn: a fresh interpreter each, so numba, MuJoCo and torch start clean),
each result handed back as it finishes; Ctrl-C, SIGTERM or a failure stops the workers at once (a job half done
is given up: what it wrote is atomic, and a resumed run redoes it), and workers whose parent died (kill -9) end
themselves within a second."""

from __future__ import annotations

import os
import sys
import time

PARENT_POLL_S = 0.5
"""How often a worker checks that the process that started it is alive."""


def _die_with_parent(parent: int) -> None:
    """A worker's initializer: a daemon thread ends the worker when its parent is gone (no orphans)."""
    import threading

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="wmr-parent-watch").start()


def spawn_pool(workers: int):
    """A process pool of `workers` spawned interpreters that die with this process."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(
        workers, mp_context=mp.get_context("spawn"), initializer=_die_with_parent, initargs=(os.getpid(),)
    )


def stop_pool(ex) -> None:
    """Stop `ex` now: pending jobs cancelled, running workers terminated (not waited for)."""
    procs = list((getattr(ex, "_processes", None) or {}).values())
    ex.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=10)


def run_tasks(fn, tasks: list, workers: int, on_done, *, tag: str | None = None) -> int:
    """`on_done(fn(task))` for every task, on up to `workers` processes (1: in this process, in order); returns
    the number of processes used. `fn` must be a module-level function (it is pickled by name). With `tag`,
    what `on_done` returns is printed to stderr as ``[tag] <it> (k/n, E s elapsed, ~L s left)``."""
    t0, n_done = time.perf_counter(), 0

    def finish(result) -> None:
        nonlocal n_done
        said = on_done(result)
        n_done += 1
        if tag is not None:
            el = time.perf_counter() - t0
            left = el / n_done * (len(tasks) - n_done)
            print(
                f"[{tag}] {said} ({n_done}/{len(tasks)}, {el:.0f} s elapsed, ~{left:.0f} s left)",
                file=sys.stderr,
                flush=True,
            )

    workers = max(1, min(workers, len(tasks)))
    if workers == 1:
        for t in tasks:
            finish(fn(t))
        return workers
    from concurrent.futures import as_completed

    ex = spawn_pool(workers)
    futures = [ex.submit(fn, t) for t in tasks]
    try:
        for f in as_completed(futures):
            finish(f.result())
    except BaseException:
        stop_pool(ex)
        raise
    ex.shutdown(wait=True)
    return workers


_FORKED = None
"""The function of the running `fork_map`, inherited by its forked workers (closures cannot be pickled)."""


def _call_forked(job):
    return _FORKED(job)


def fork_map(fn, jobs: list, workers: int = 0) -> list:
    """``[fn(j) for j in jobs]`` on up to `workers` (0: one per core) forked processes, in order. Forked, not spawned:
    the workers inherit what this process holds (trained controllers, closures), so `fn` may be any callable; the
    results must pickle. For jobs that do not depend on one another's order (each an episode that resets its
    plant). Where fork is not available, or for one job or one worker, in this process. An interrupt or an
    exception stops the workers (the exception is raised here); workers end when this process dies."""
    import multiprocessing as mp

    workers = min(workers or (os.cpu_count() or 1), len(jobs))
    if workers <= 1 or "fork" not in mp.get_all_start_methods():
        return [fn(j) for j in jobs]
    global _FORKED
    from concurrent.futures import ProcessPoolExecutor

    _FORKED = fn
    ex = ProcessPoolExecutor(
        workers, mp_context=mp.get_context("fork"), initializer=_die_with_parent, initargs=(os.getpid(),)
    )
    try:
        out = list(ex.map(_call_forked, jobs))
    except BaseException:
        stop_pool(ex)
        raise
    finally:
        _FORKED = None
    ex.shutdown()
    return out
