"""`wmr view RUN_A RUN_B ...`: the runs' recordings merged into one (each under its run's name, on the shared
timelines) and served; the served stream, read back by rerun-sdk's own client, holds both runs."""

from __future__ import annotations

import os
import signal
import subprocess
import warnings

import numpy as np
import pytest
import rerun.chunk as rrc
from conftest import free_port, serving, stop, view_command, wait_for

from wmr_sim.cli.main import main
from wmr_sim.io.recording import RECORDING_FILE, rerun_binary
from wmr_sim.io.recording_merge import merge_recordings, run_labels

pytestmark = pytest.mark.slow
V = "velocity_test/signals/velocity/v"


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("view")
    for name, loop in (("pi_run", "pi"), ("lqr_run", "lqr")):
        assert main(["velocity-test", "--loop", loop, "--pattern", "eq27", "--out", str(d / name), "--quiet"]) == 0
    return d / "pi_run", d / "lqr_run"


def _series(chunks, entity: str) -> dict[int, float]:
    """step → value of the scalar entity `entity` among `chunks`."""
    out: dict[int, float] = {}
    for ch in chunks:
        if str(ch.entity_path) == entity and not ch.is_static:
            b = ch.to_record_batch().to_pydict()
            out.update(zip(b["step"], (x[0] for x in b["Scalars:scalars"]), strict=True))
    return out


def test_labels_are_the_run_names_made_distinct(tmp_path):
    rrds = [tmp_path / "a b" / RECORDING_FILE, tmp_path / "x" / "a b" / RECORDING_FILE, tmp_path / "mine.rrd"]
    assert run_labels(rrds) == ["a_b", "a_b_2", "mine"]


def test_merged_recording_holds_each_run_under_its_name_on_one_timeline(two_runs, tmp_path):
    rrds = [r / RECORDING_FILE for r in two_runs]
    merged = merge_recordings(rrds, tmp_path)
    reader = rrc.RrdReader(str(merged))
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1  # one recording, its layout
    chunks = reader.stream().to_chunks()
    for run, rrd in zip(("pi_run", "lqr_run"), rrds, strict=True):
        want = _series(rrc.RrdReader(str(rrd)).stream().to_chunks(), f"/{V}")
        got = _series(chunks, f"/{run}/{V}")
        assert got == want and min(got) == 0  # the same steps and values, from step 0: aligned
    paths = {str(c.entity_path) for c in chunks}
    assert "/pi_run/velocity_test/world/robot/chassis" in paths and "/lqr_run/velocity_test/world/floor" in paths


def _saved_entities(path) -> set[str]:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a stream being saved has no footer yet
            return {str(c.entity_path) for c in rrc.RrdReader(str(path)).stream().to_chunks()}
    except Exception:  # caught mid-write
        return set()


def test_view_of_two_runs_serves_both(two_runs, tmp_path):
    a, b = two_runs
    web, grpc = free_port(), free_port()
    cmd = view_command(a, web, grpc, seconds=120)
    cmd.insert(cmd.index(str(a)) + 1, str(b))
    p, lines = serving(cmd, "127.0.0.1", web)
    saved, client = tmp_path / "served.rrd", None
    try:
        assert "2 recordings as one" in lines[0] and "pi_run/" in lines[0] and "lqr_run/" in lines[0], lines
        url = f"rerun+http://127.0.0.1:{grpc}/proxy"
        client = subprocess.Popen(  # rerun-sdk's client, saving what the server serves
            [rerun_binary()[0], url, "--save", str(saved), "--port", str(free_port())],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env={**os.environ, "RERUN_ANALYTICS": "0"},
        )
        want = {f"/pi_run/{V}", f"/lqr_run/{V}"}
        assert wait_for(lambda: want <= _saved_entities(saved), 60), sorted(_saved_entities(saved))[:20]
    finally:
        if client is not None:
            client.send_signal(signal.SIGINT)
            try:
                client.wait(timeout=10)
            except subprocess.TimeoutExpired:
                client.kill()
                client.wait()
        stop(p, signal.SIGTERM)
    v = {run: _series(rrc.RrdReader(str(saved)).stream().to_chunks(), f"/{run}/{V}") for run in ("pi_run", "lqr_run")}
    assert len(v["pi_run"]) == len(v["lqr_run"]) > 0 and not np.allclose(
        [v["pi_run"][k] for k in sorted(v["pi_run"])], [v["lqr_run"][k] for k in sorted(v["lqr_run"])]
    )  # both runs, each its own
