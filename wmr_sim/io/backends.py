"""Where a study's independent tasks run: local worker processes (`wmr_sim.io.pool.Pool`) or Ray tasks. A backend
maps a function its caller names over picklable tasks and yields (index, result) as each finishes, a
`wmr_sim.io.pool.WorkerDied` for a task whose worker died; it knows nothing of what the tasks compute."""

from __future__ import annotations

import os
from pathlib import Path

from wmr_sim.io.pool import Pool, WorkerDied


class BackendError(ValueError):
    """A backend that cannot be made (an unknown name, Ray not installed): the caller's input is wrong."""


class Local:
    """A pool of local processes (spawned: a clean interpreter each, no forked MuJoCo or torch state) that survives
    a job killing its worker (`wmr_sim.io.pool.Pool`); one worker: this process, unless `isolate` (a task that could
    end the process it runs in runs in a worker of its own)."""

    def __init__(self, workers: int, isolate: bool = False) -> None:
        self.workers = workers
        # its workers die with this process (kill -9 leaves no orphans)
        self.pool = Pool(workers) if workers > 1 or isolate else None

    def map_unordered(self, fn, items):
        """Yield (item index, result) as each finishes (a `WorkerDied` for a job that killed its worker)."""
        if self.pool is None:
            for i, it in enumerate(items):
                yield i, fn(it)
            return
        yield from self.pool.imap_unordered(fn, list(items))

    def stop(self) -> None:
        if self.pool is not None:
            self.pool.stop()

    def close(self) -> None:
        if self.pool is not None:
            self.pool.close()


class Ray:
    """The same tasks as Ray remote functions (a cluster at `address`, or a local Ray with `workers` CPUs)."""

    def __init__(self, workers: int, address: str | None) -> None:
        try:
            import ray
        except ImportError:
            raise BackendError("--backend ray needs the 'ray' extra: pip install -e '.[ray]'") from None
        self.ray = ray
        self._own = not ray.is_initialized()
        if self._own:
            root = str(Path(__file__).resolve().parents[2])
            # the current directory too: a controller named as an entry point in it resolves on the workers
            env = {"env_vars": {"PYTHONPATH": os.pathsep.join([root, os.getcwd()]), "OMP_NUM_THREADS": "1"}}
            kw = dict(address=address) if address else dict(num_cpus=workers, include_dashboard=False)
            ray.init(runtime_env=env, log_to_driver=False, configure_logging=False, **kw)

    def map_unordered(self, fn, items):
        remote = self.ray.remote(num_cpus=1)(fn)
        refs = {remote.remote(it): i for i, it in enumerate(items)}
        pending = list(refs)
        while pending:
            done, pending = self.ray.wait(pending, num_returns=1)
            for r in done:
                try:
                    yield refs[r], self.ray.get(r)
                except (self.ray.exceptions.WorkerCrashedError, self.ray.exceptions.NodeDiedError) as exc:
                    yield refs[r], WorkerDied(f"its Ray worker died ({type(exc).__name__})")

    def close(self) -> None:
        if self._own:
            self.ray.shutdown()

    stop = close


def make_backend(backend: str, workers: int, ray_address: str | None = None, isolate: bool = False):
    """``"local"`` (`Local`) or ``"ray"`` (`Ray`); anything else is a `BackendError`."""
    if backend == "local":
        return Local(workers, isolate)
    if backend == "ray":
        return Ray(workers, ray_address)
    raise BackendError(f"--backend must be 'local' or 'ray', got {backend!r}")
