"""Independent jobs on worker processes (spawn: a fresh interpreter each, so numba, MuJoCo and torch start clean),
each result handed back as it finishes; Ctrl-C or a failure cancels the jobs not yet started."""

from __future__ import annotations

import sys
import time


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
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as ex:
        futures = [ex.submit(fn, t) for t in tasks]
        try:
            for f in as_completed(futures):
                finish(f.result())
        except BaseException:
            for f in futures:
                f.cancel()
            raise
    return workers
