"""Sweep backends: cells per second of one sweep on 1 and 2 local workers and on a two-node Ray cluster.

    .venv/bin/python benchmarks/bench_sweep_backends.py [--repeats N]

The sweep: LQR and MPC (nothing to train or tune) on eq. (28) over floor friction, payload and slope, six seeds:
108 cells of well under a second each (enough that a fresh Ray worker's imports, ~1-2 s once per node, do not
decide the ratio). It runs on 1 local worker (this process), 2 local worker processes, and a
cluster of two Ray nodes on this machine (`LocalCluster`: a head and a second raylet, one CPU each, under a token
of their own), in the order 1, 2, cluster, then reversed for each further repeat. Each run is timed whole (the
backend's start included) and over its cells alone (from the first task sent to the last result back); the JSON
printed gives cells/s of both, the ratios 2 workers / 1 and cluster / 2 workers, how many cores the machine's
other processes kept busy meanwhile (a shared machine: what was left for the workers), and whether the rows of
every run are identical (wall seconds aside). The cluster is stopped at the end, whatever happens; nothing asserts.

`LocalCluster` is also the fixture of tests/test_ray_cluster.py.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RAY = str(Path(sys.executable).with_name("ray"))

SWEEP = """
[sweep]
name = "backends"
controllers = ["lqr", "mpc"]
experiments = ["eq28"]
seeds = [0, 1, 2, 3, 4, 5]

[[axis]]
field = "plant.floor_friction"
values = [0.6, 0.8, 1.5]

[[axis]]
field = "plant.payload_mass"
values = [10.0, 20.0, 40.0]

[[axis]]
field = "plant.slope"
values = [0.05, 0.1, 0.15]
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LocalCluster:
    """A Ray cluster of `nodes` raylets on this machine, `cpus` CPUs each, as a user starts one on several machines:
    ``ray get-auth-token --generate`` (into a home of its own, so ``~/.ray/auth_token`` is left alone), then
    ``ray start --head`` and ``ray start --address HEAD`` for each further node, every port and the temp dir its own
    (no clash with another Ray on the machine). `env` is what a driver needs to join it (``RAY_AUTH_TOKEN_PATH``);
    `address` the head's. `stop` ends exactly the processes it started (``ray stop`` would end every Ray of the
    machine), and is called on leaving the ``with`` block whatever happens."""

    def __init__(self, nodes: int = 2, cpus: int = 1) -> None:
        self.nodes, self.cpus = nodes, cpus
        self.root = tempfile.mkdtemp(prefix="wmrray", dir="/tmp")  # short: Ray's unix sockets live under it
        self.env = {k: v for k, v in os.environ.items() if k not in ("RAY_AUTH_TOKEN", "RAY_ADDRESS")}
        self.env.update(RAY_AUTH_MODE="token", RAY_USAGE_STATS_ENABLED="0")
        self.address = ""
        self.token_file = ""

    def __enter__(self) -> LocalCluster:
        try:
            self.start()
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def _ray(self, *args: str, env: dict | None = None, timeout: float = 120) -> str:
        r = subprocess.run([RAY, *args], env=env or self.env, capture_output=True, text=True, timeout=timeout)
        if r.returncode != 0:
            raise RuntimeError(f"ray {' '.join(args)} failed ({r.returncode}):\n{r.stdout[-2000:]}\n{r.stderr[-4000:]}")
        return r.stdout

    def start(self) -> None:
        home = Path(self.root, "home")
        home.mkdir()
        self._ray("get-auth-token", "--generate", env=self.env | {"HOME": str(home)})  # the token step
        self.token_file = str(home / ".ray" / "auth_token")
        self.env["RAY_AUTH_TOKEN_PATH"] = self.token_file
        temp = str(Path(self.root, "r"))
        port = _free_port()
        common = ["--num-cpus", str(self.cpus), "--temp-dir", temp, "--disable-usage-stats"]
        common += ["--object-store-memory", str(200 * 2**20)]

        def ports() -> list[str]:
            return [
                a
                for flag in (
                    "--node-manager-port",
                    "--object-manager-port",
                    "--dashboard-agent-listen-port",
                    "--dashboard-agent-grpc-port",
                    "--runtime-env-agent-port",
                    "--metrics-export-port",
                )
                for a in (flag, str(_free_port()))
            ]

        head = ["start", "--head", "--port", str(port), "--include-dashboard", "false"]
        self._ray(*head, "--dashboard-port", str(_free_port()), *common, *ports())
        self.address = Path(temp, "ray_current_cluster").read_text().strip()  # host:port, the node's own IP
        for _ in range(self.nodes - 1):
            self._ray("start", "--address", self.address, *common, *ports())
        deadline = time.monotonic() + 60
        while self.alive_nodes() < self.nodes:
            if time.monotonic() > deadline:
                raise RuntimeError(f"the cluster at {self.address} has {self.alive_nodes()} of {self.nodes} nodes")
            time.sleep(0.5)

    def alive_nodes(self) -> int:
        """The nodes `ray status` lists as active."""
        out = self._ray("status", "--address", self.address, timeout=60)
        active = out.split("Active:", 1)[1].split("Pending:", 1)[0] if "Active:" in out else ""
        return sum(1 for line in active.splitlines() if line.strip().startswith("1 node_"))

    def processes(self) -> list:
        """This cluster's processes: those naming its temp dir on their command line (GCS, raylets, monitors) and
        all their descendants (agents and workers, which rename themselves ``ray::...``)."""
        import psutil

        found = {}
        for p in psutil.process_iter(["pid", "cmdline"]):
            try:
                if any(self.root in a for a in p.info["cmdline"] or ()):
                    found[p.pid] = p
                    found.update({c.pid: c for c in p.children(recursive=True)})
            except (psutil.NoSuchProcess, psutil.AccessDenied):
                continue
        return list(found.values())

    def stop(self) -> None:
        """End this cluster's processes (SIGTERM, then SIGKILL after 5 s), each by its id; remove its files."""
        import psutil

        for _ in range(3):  # a process started while the first ones stop is found the next time
            procs = self.processes()
            if not procs:
                break
            for p in procs:
                try:
                    p.send_signal(signal.SIGTERM)
                except psutil.NoSuchProcess:
                    pass
            _, alive = psutil.wait_procs(procs, timeout=5)
            for p in alive:
                try:
                    p.kill()
                except psutil.NoSuchProcess:
                    pass
            psutil.wait_procs(alive, timeout=5)
        shutil.rmtree(self.root, ignore_errors=True)


def _busy_s() -> float:
    """CPU seconds the machine has spent busy (every process), since boot."""
    import psutil

    t = psutil.cpu_times()
    return sum(getattr(t, k, 0.0) for k in ("user", "nice", "system", "irq", "softirq", "steal"))


def _ours() -> dict[int, float]:
    """CPU seconds of each process of this benchmark: this one, its descendants (the local workers) and the
    cluster's (`CLUSTER`), by id."""
    import psutil

    me = psutil.Process()
    procs = [me, *me.children(recursive=True), *(CLUSTER.processes() if CLUSTER else ())]
    out = {}
    for p in procs:
        try:
            t = p.cpu_times()
            out[p.pid] = t.user + t.system
        except psutil.Error:
            continue
    return out


CLUSTER: LocalCluster | None = None


class _Timed:
    """A backend whose cell phase is timed: from the first task of a non-empty map to its last result; with the CPU
    seconds the rest of the machine (other users' processes) took meanwhile."""

    def __init__(self, inner) -> None:
        self.inner, self.cells_s, self.n, self.others_cpu_s = inner, 0.0, 0, 0.0

    def map_unordered(self, fn, items):
        items = list(items)
        t0, busy0, ours0 = time.perf_counter(), _busy_s(), _ours()
        yield from self.inner.map_unordered(fn, items)
        if items:
            self.cells_s += time.perf_counter() - t0
            self.n += len(items)
            ours = sum(v - ours0.get(pid, 0.0) for pid, v in _ours().items())
            self.others_cpu_s += max(0.0, _busy_s() - busy0 - ours)

    def stop(self) -> None:
        self.inner.stop()

    def close(self) -> None:
        self.inner.close()


def _run(plan, out: Path, **kw) -> dict:
    """One sweep from scratch: its rows, the whole wall time and the cell phase's."""
    from wmr_sim.studies import sweep

    made = []
    real = sweep.make_backend

    def timed(*a, **k):
        made.append(_Timed(real(*a, **k)))
        return made[-1]

    sweep.make_backend = timed
    try:
        t0 = time.perf_counter()
        sweep.run_sweep(plan, out, progress=False, **kw)
        wall = time.perf_counter() - t0
    finally:
        sweep.make_backend = real
    rows = sweep.collect(plan, out)
    t = made[0]
    return {"rows": rows, "wall_s": wall, "cells_s": t.cells_s, "cells": t.n, "others_cpu_s": t.others_cpu_s}


def _same(a: list[dict], b: list[dict]) -> bool:
    def eq(x, y):
        return x == y or (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))

    return len(a) == len(b) and all(
        all(eq(x[k], y.get(k)) for k in x if k != "wall_s") for x, y in zip(a, b, strict=True)
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=1, help="runs of each setup (the order reversed each time)")
    args = ap.parse_args()
    from wmr_sim.studies import sweep_plan

    plan = sweep_plan.parse(SWEEP)
    setups = ["local_1", "local_2", "cluster_2x1"]
    runs: dict[str, list[dict]] = {s: [] for s in setups}
    with tempfile.TemporaryDirectory() as tmp, LocalCluster(nodes=2, cpus=1) as cluster:
        global CLUSTER
        CLUSTER = cluster
        os.environ["RAY_AUTH_TOKEN_PATH"] = cluster.token_file  # this process is the cluster's driver
        warm = SWEEP.replace("seeds = [0, 1]", "seeds = [0]").split("[[axis]]")[:2]
        # imports and MuJoCo's first compile out of the timings: 6 cells in this process
        _run(sweep_plan.parse("[[axis]]".join(warm)), Path(tmp, "warm"), workers=1)
        for r in range(args.repeats):
            for s in setups if r % 2 == 0 else setups[::-1]:
                kw = {
                    "local_1": dict(workers=1),
                    "local_2": dict(workers=2),
                    "cluster_2x1": dict(workers=2, backend="ray", ray_address=cluster.address),
                }[s]
                runs[s].append(_run(plan, Path(tmp, f"{s}-{r}"), **kw))
    out: dict = {"cells": len(plan.cells), "distinct_cells": runs["local_1"][0]["cells"], "cpus": os.cpu_count()}
    for s in setups:
        n = sum(x["cells"] for x in runs[s])
        out[s] = {
            "cells_per_s": n / sum(x["cells_s"] for x in runs[s]),
            "cells_per_s_whole": n / sum(x["wall_s"] for x in runs[s]),
            "cells_s": [round(x["cells_s"], 2) for x in runs[s]],
            "wall_s": [round(x["wall_s"], 2) for x in runs[s]],
            # cores the machine's other processes kept busy during the cells (0: it was all this benchmark's)
            "other_cores_busy": sum(x["others_cpu_s"] for x in runs[s]) / sum(x["cells_s"] for x in runs[s]),
        }
    for k in ("cells_per_s", "cells_per_s_whole"):
        out[f"ratio_local_2_over_1.{k}"] = out["local_2"][k] / out["local_1"][k]
        out[f"ratio_cluster_over_local_2.{k}"] = out["cluster_2x1"][k] / out["local_2"][k]
    ref = runs["local_1"][0]["rows"]
    out["rows_identical"] = all(_same(ref, x["rows"]) for s in setups for x in runs[s])
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
