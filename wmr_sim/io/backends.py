"""Where a study's independent tasks run: local worker processes (`wmr_sim.io.pool.Pool`) or Ray tasks. A backend
maps a function its caller names over picklable tasks and yields (index, result) as each finishes, a
`wmr_sim.io.pool.WorkerDied` for a task whose worker died; it knows nothing of what the tasks compute."""

from __future__ import annotations

import contextlib
import os
import socket
import sys
import tempfile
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
    """The same tasks as Ray remote functions: on a cluster at `address` (``host:port`` of its head, ``auto``: the
    one started on this machine), or a local Ray with `workers` CPUs.

    A cluster's every node needs this checkout (or the installed package) and the Python environment at the same
    path as here, and so the files the sweep names (your controllers and mismatches, robot files) and, for a sweep
    that trains, its run directory: a shared filesystem, or the same clone on each machine. Each worker starts in
    this process's directory where its node has it (so relative paths and your modules resolve as in a local
    worker). One that cannot connect — no cluster at the address, no token or the wrong one (Ray's token
    authentication: ``RAY_AUTH_TOKEN``, ``RAY_AUTH_TOKEN_PATH`` or ``~/.ray/auth_token``) — is a `BackendError`
    saying what to do, as is a node that cannot import this package."""

    CONNECT_TIMEOUT_S = 5.0

    def __init__(self, workers: int, address: str | None) -> None:
        try:
            import ray
        except ImportError:
            raise BackendError("--backend ray needs the 'ray' extra: pip install -e '.[ray]'") from None
        self.ray = ray
        self._own = not ray.is_initialized()
        self.root = str(Path(__file__).resolve().parents[2])
        self.cwd = os.getcwd()
        if self._own:
            # the current directory too: a controller named as an entry point in it resolves on the workers
            env = {"env_vars": {"PYTHONPATH": os.pathsep.join([self.root, self.cwd]), "OMP_NUM_THREADS": "1"}}
            if address:
                _reachable(address, self.CONNECT_TIMEOUT_S)
                kw = dict(address=address)
            else:
                kw = dict(num_cpus=workers, include_dashboard=False)
            if not address:
                ray.init(runtime_env=env, log_to_driver=False, configure_logging=False, **kw)
            else:
                with _stderr_held() as held:  # Ray's C++ warnings of a refused connection: our one line instead
                    try:
                        ray.init(runtime_env=env, log_to_driver=False, configure_logging=False, **kw)
                    except Exception as exc:
                        held.drop = True
                        raise BackendError(_connect_error(address, exc)) from None
            if address:
                self._check_nodes(address)

    def _check_nodes(self, address: str) -> None:
        """Refuse a cluster with a node that cannot import this package (each node answers a task pinned to it)."""
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        def imports_wmr():  # nested: sent by value, so it runs on a node without the package
            import socket

            try:
                import wmr_sim  # noqa: F401
            except Exception as exc:
                return socket.gethostname(), f"{type(exc).__name__}: {exc}"
            return socket.gethostname(), ""

        probe = self.ray.remote(num_cpus=0)(imports_wmr)
        nodes = [n for n in self.ray.nodes() if n.get("Alive")]
        refs = [
            probe.options(scheduling_strategy=NodeAffinitySchedulingStrategy(n["NodeID"], soft=False)).remote()
            for n in nodes
        ]
        lacking = [
            f"{host} ({n.get('NodeManagerAddress', '?')}: {why})"
            for n, (host, why) in zip(nodes, self.ray.get(refs), strict=True)
            if why
        ]
        if lacking:
            self.ray.shutdown()
            raise BackendError(
                f"--ray-address {address}: node(s) {', '.join(lacking)} cannot import wmr_sim: every node of the "
                f"cluster needs this checkout ({self.root}) and its Python environment at the same path as here "
                "(a shared filesystem or the same clone)"
            )

    def map_unordered(self, fn, items):
        cwd = self.cwd

        def in_dir(item):  # nested: sent by value (`fn` by reference), each task in the driver's directory
            if os.path.isdir(cwd) and os.getcwd() != cwd:
                os.chdir(cwd)
            return fn(item)

        remote = self.ray.remote(num_cpus=1)(in_dir).options(name=getattr(fn, "__name__", "task"))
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


class _Held:
    drop = False


@contextlib.contextmanager
def _stderr_held():
    """File descriptor 2 into a temporary file for the block, written to stderr after it unless ``.drop`` is set
    (only while this process starts nothing that inherits it: joining a cluster, not starting a local Ray)."""
    held = _Held()
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no real stderr (a test's capture): nothing to hold
        yield held
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield held
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            if not held.drop:
                tmp.seek(0)
                sys.stderr.write(tmp.read().decode("utf-8", "replace"))


def _reachable(address: str, timeout: float) -> None:
    """A `BackendError` unless something listens at `address` (``host:port``; other forms, ``auto`` or
    ``ray://...``, are left to Ray): Ray itself waits minutes for a head that is not there."""
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or "://" in address:
        return
    try:
        socket.create_connection((host.strip("[]") or "127.0.0.1", int(port)), timeout=timeout).close()
    except OSError as exc:
        raise BackendError(
            f"--ray-address {address}: no Ray cluster answers there ({exc.strerror or exc}); start its head with "
            f"`ray start --head --port {port}` on that machine, or give the address `ray start --head` printed"
        ) from None


def _connect_error(address: str, exc: Exception) -> str:
    """One line for a failed `ray.init(address=...)`: what to do."""
    msg = str(exc)
    fix = (
        "copy the head's token (`ray get-auth-token` on the head) to ~/.ray/auth_token here, or export "
        "RAY_AUTH_TOKEN=<token> (or RAY_AUTH_TOKEN_PATH=<file>)"
    )
    if "InvalidAuthToken" in msg or "missing or incorrect" in msg or "invalid or incorrect" in msg:
        return f"--ray-address {address}: the cluster refused this machine's Ray authentication token; {fix}"
    if "has no token" in msg:
        return f"--ray-address {address}: the cluster wants a Ray authentication token and there is none here; {fix}"
    if "RAY_AUTH_TOKEN_PATH" in msg:
        return f"--ray-address {address}: RAY_AUTH_TOKEN_PATH names no readable token file; {fix}"
    first = msg.strip().splitlines()[0] if msg.strip() else ""
    return f"--ray-address {address}: Ray could not connect ({type(exc).__name__}: {first[:300]})"


def make_backend(backend: str, workers: int, ray_address: str | None = None, isolate: bool = False):
    """``"local"`` (`Local`) or ``"ray"`` (`Ray`); anything else is a `BackendError`."""
    if backend == "local":
        return Local(workers, isolate)
    if backend == "ray":
        return Ray(workers, ray_address)
    raise BackendError(f"--backend must be 'local' or 'ray', got {backend!r}")
