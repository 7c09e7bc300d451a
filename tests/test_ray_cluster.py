"""`wmr sweep --backend ray --ray-address` on a Ray cluster of two nodes (two raylets on this machine, one CPU each,
under a token of their own: `LocalCluster` of benchmarks/bench_sweep_backends.py): rows identical to local
processes', cells run on both nodes; an address with no cluster, no token and the wrong one each exit 2 with one
line saying what to do. The cluster is stopped whatever happens, its processes each by its id."""

from __future__ import annotations

import csv
import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import free_port

from wmr_sim.cli.main import main

pytest.importorskip("ray")
pytestmark = pytest.mark.slow

_BENCH = Path(__file__).resolve().parent.parent / "benchmarks" / "bench_sweep_backends.py"

TINY = """
[sweep]
name = "cluster"
controllers = ["lqr"]
experiments = ["eq28"]
seeds = [0]

[[axis]]
field = "plant.floor_friction"
values = [0.6, 1.5]
"""


def _bench():
    spec = importlib.util.spec_from_file_location("bench_sweep_backends", _BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def cluster():
    c = _bench().LocalCluster(nodes=2, cpus=1)
    try:
        c.start()
        yield c
    finally:
        c.stop()
        assert not c.processes(), "a process of the cluster outlived its stop"


def _wmr(args: list[str], env: dict) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "wmr_sim", *args], env=env, capture_output=True, text=True, timeout=300
    )


def _rows(out: Path) -> list[dict]:
    with open(out / "results.csv", newline="") as fh:
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(fh)]


def _nodes_that_ran(cluster, task: str) -> set[str]:
    """The nodes whose workers ran `task` (Ray 2.61's logs: worker-*-<pid>.out names the task, the core worker's
    log of that pid its node)."""
    logs = next(Path(cluster.root, "r").glob("session_2*")) / "logs"
    nodes = set()
    for f in logs.glob("worker-*.out"):
        if f":task_name:{task}" in f.read_text(errors="replace"):
            pid = f.stem.rsplit("-", 1)[1]
            for core in logs.glob(f"python-core-worker-*_{pid}.log"):
                nodes.update(re.findall(r"node_id=([0-9a-f]{8,})", core.read_text(errors="replace"))[:1])
    return nodes


def test_a_sweep_on_a_two_node_cluster_gives_the_local_rows(cluster, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    f = tmp_path / "tiny.toml"
    f.write_text(TINY)
    assert cluster.alive_nodes() == 2
    assert main(["sweep", "--config", str(f), "--out", str(tmp_path / "local"), "--workers", "2", "--quiet"]) == 0
    args = ["sweep", "--config", str(f), "--out", str(tmp_path / "ray"), "--backend", "ray"]
    r = _wmr([*args, "--ray-address", cluster.address, "--quiet"], cluster.env)
    assert r.returncode == 0, r.stderr[-3000:]
    a, b = _rows(tmp_path / "local"), _rows(tmp_path / "ray")
    assert len(a) == 2 and a == b
    assert {x["status"] for x in a} == {"ok"}
    assert len(_nodes_that_ran(cluster, "run_cell")) == 2  # one cell on each node: 1 CPU each


def _one_line_exit_2(r: subprocess.CompletedProcess, says: str) -> None:
    assert r.returncode == 2, (r.returncode, r.stderr[-3000:])
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("wmr sweep: error: --ray-address"), r.stderr
    assert says in lines[0]


def test_no_cluster_no_token_and_a_wrong_token_each_exit_2_saying_what_to_do(cluster, tmp_path):
    f = tmp_path / "tiny.toml"
    f.write_text(TINY)
    base = ["sweep", "--config", str(f), "--backend", "ray", "--quiet"]
    nowhere = f"127.0.0.1:{free_port()}"
    r = _wmr([*base, "--out", str(tmp_path / "a"), "--ray-address", nowhere], cluster.env)
    _one_line_exit_2(r, "no Ray cluster answers there")
    assert "ray start --head" in r.stderr
    assert not (tmp_path / "a").exists()  # nothing was run: the same command runs once the cluster is up
    wrong = tmp_path / "wrong_token"
    wrong.write_text("0" * 64)
    r = _wmr(
        [*base, "--out", str(tmp_path / "b"), "--ray-address", cluster.address],
        cluster.env | {"RAY_AUTH_TOKEN_PATH": str(wrong)},
    )
    _one_line_exit_2(r, "refused this machine's Ray authentication token")
    (tmp_path / "home").mkdir()
    none = {k: v for k, v in cluster.env.items() if k != "RAY_AUTH_TOKEN_PATH"} | {"HOME": str(tmp_path / "home")}
    r = _wmr([*base, "--out", str(tmp_path / "c"), "--ray-address", cluster.address], none)
    _one_line_exit_2(r, "there is none here")
    assert "ray get-auth-token" in r.stderr
    assert not any((tmp_path / d).exists() for d in "abc")
