"""Independent jobs on worker processes (spawn: a fresh interpreter each, so numba, MuJoCo and torch start clean),
each result handed back as it finishes; Ctrl-C or a failure cancels the jobs not yet started."""

from __future__ import annotations


def run_tasks(fn, tasks: list, workers: int, on_done) -> None:
    """`on_done(fn(task))` for every task, on `workers` processes (1: in this process, in order). `fn` must be a
    module-level function (it is pickled by name)."""
    if workers <= 1:
        for t in tasks:
            on_done(fn(t))
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as ex:
        futures = [ex.submit(fn, t) for t in tasks]
        try:
            for f in as_completed(futures):
                on_done(f.result())
        except BaseException:
            for f in futures:
                f.cancel()
            raise
