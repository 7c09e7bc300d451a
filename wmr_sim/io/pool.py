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

DEATH_WAIT_S = 5.0
"""How long a broken pool's workers are waited for, to say how the dead one ended."""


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


class WorkerDied(RuntimeError):
    """A worker process ended while it ran a job (``os._exit``, a signal such as SIGKILL or the OOM killer's, a crash
    in native code): the answer `Pool.imap_unordered` gives for that job."""


def _death(procs) -> str:
    """How the worker processes `procs` of a broken pool ended, in words (the first that did not end by the
    SIGTERM the broken pool sent the others)."""
    import signal

    procs, deadline = list(procs), time.monotonic() + DEATH_WAIT_S
    for p in procs:  # a broken pool's workers end now (the dead one, the others terminated): their status, once reaped
        # The pool's own thread reaps them too: a join that loses that race sees no status yet (waitpid: ECHILD), so
        # ask again until that thread has recorded it.
        p.join(timeout=max(0.0, deadline - time.monotonic()))
        while p.exitcode is None and time.monotonic() < deadline:
            p.join(timeout=0.05)
    codes = [p.exitcode for p in procs if p.exitcode not in (None, 0)]
    code = next((c for c in codes if c != -signal.SIGTERM), codes[0] if codes else None)
    if code is None:
        return "its worker process ended without an answer"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"its worker process was killed by {name}"
    return f"its worker process exited with status {code} (os._exit or a crash)"


class Pool:
    """`workers` spawned processes (`spawn_pool`) that survive a job killing its worker: the pool is started again,
    and the job is told apart from the others that were running (each run again alone) and answered with a
    `WorkerDied`; kept between calls of `imap_unordered` (one start of the workers for a whole study)."""

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self._ex = None
        self._procs: dict = {}

    def _submit(self, fn, item):
        if self._ex is None:
            self._ex = spawn_pool(self.workers)
        f = self._ex.submit(fn, item)
        self._procs.update(getattr(self._ex, "_processes", None) or {})  # kept: a broken pool forgets them
        return f

    def imap_unordered(self, fn, items: list):
        """Yield (index, fn(item)) as each job finishes, at most `workers` at a time; (index, `WorkerDied`) for a
        job whose worker died. An exception `fn` raises is raised here, the workers stopped."""
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        todo, running, alone = list(range(len(items)))[::-1], {}, []
        try:
            while todo or running or alone:
                if alone:  # one of several jobs that were running when a worker died: run alone, it tells
                    yield from self._alone(fn, items, alone.pop())
                    continue
                while todo and len(running) < self.workers:
                    try:
                        running[self._submit(fn, items[todo[-1]])] = todo[-1]
                    except BrokenProcessPool:  # broke between two jobs: the running ones tell, or start again
                        if not running:
                            self.stop()
                        break
                    todo.pop()
                if not running:
                    continue
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                broken = []
                for f in done:
                    i = running.pop(f)
                    if isinstance(f.exception(), BrokenProcessPool):
                        broken.append(i)
                    else:
                        yield i, f.result()
                if broken:  # the pool is unusable: each job that was running is a suspect
                    suspects, why = broken + list(running.values()), _death(self._procs.values())
                    running.clear()
                    self.stop()
                    if len(suspects) == 1:
                        yield suspects[0], WorkerDied(why)
                    else:
                        alone.extend(suspects)
        except BaseException:  # Ctrl-C, SIGTERM, fn's exception: the workers stop now, not after their jobs
            self.stop()
            raise

    def _alone(self, fn, items: list, i: int):
        from concurrent.futures.process import BrokenProcessPool

        solo = Pool(1)
        try:
            f = solo._submit(fn, items[i])
            try:
                yield i, f.result()
            except BrokenProcessPool:
                yield i, WorkerDied(_death(solo._procs.values()))
        finally:
            solo.stop()

    def stop(self) -> None:
        """Stop now: pending jobs cancelled, running workers terminated (not waited for)."""
        if self._ex is not None:
            stop_pool(self._ex)
        self._ex, self._procs = None, {}

    def close(self) -> None:
        """Shut down once every job is done (the workers end cleanly)."""
        if self._ex is not None:
            self._ex.shutdown(wait=True, cancel_futures=True)
        self._ex, self._procs = None, {}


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
