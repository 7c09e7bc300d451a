"""Rerun recordings: written, read back, blueprint present, poses equal to the episode's, closed cleanly."""

import json
import os
import shutil
import signal
import subprocess
import sys
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import rerun.chunk as rrc
from conftest import free_port, serving, stop, view_command, wait_for
from wmr_sim.controllers.nominal import NominalModel
from wmr_sim.controllers.vnc import VNC, VNCConfig

from wmr_sim.cli.main import main
from wmr_sim.io.recording import RECORDING_FILE, TEMPORARY_PATTERN, Recording, RerunSink, check_port_free
from wmr_sim.plant.mujoco_plant import Plant
from wmr_sim.tasks.commands import supervised_drive
from wmr_sim.tasks.episodes import run_velocity_episode

N = 120  # steps of the short episode


def _rerun_cli() -> str:
    exe = Path(sys.executable).with_name("rerun")
    return str(exe) if exe.exists() else shutil.which("rerun")


def _verify(path: Path) -> None:
    r = subprocess.run(
        [_rerun_cli(), "rrd", "verify", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "RERUN_ANALYTICS": "0"},
    )
    assert r.returncode == 0, r.stderr


def _chunks(path: Path) -> dict[str, list]:
    out: dict[str, list] = {}
    for ch in rrc.RrdReader(str(path)).store().stream():
        out.setdefault(str(ch.entity_path).strip("/"), []).append(ch)
    return out


@pytest.fixture(scope="module")
def episode_recording(tmp_path_factory):
    d = tmp_path_factory.mktemp("rec")
    plant = Plant()
    vnc = VNC(VNCConfig(), model=NominalModel(), rng=np.random.default_rng(0))
    ep = run_velocity_episode(plant, vnc, supervised_drive()[:N], detail=True)
    with Recording(d) as rec:
        rec.velocity_episode(ep, "ep", dt=plant.dt, model=plant.model)
        rec.training_curve([0.5, 0.2, 0.1], [0.4, 0.1, 0.05])
    return d / RECORDING_FILE, ep


def test_recording_verifies_and_has_the_entities(episode_recording):
    path, ep = episode_recording
    _verify(path)
    chunks = _chunks(path)
    for entity in (
        "ep/world/robot/chassis",
        "ep/world/robot/left_wheel",
        "ep/world/robot/right_caster_wheel",
        "ep/world/robot/chassis/chassis_visual",
        "ep/world/floor",
        "ep/world/trajectory/true",
        "ep/world/trajectory/odometry",
        "ep/signals/velocity/v",
        "ep/signals/velocity/encoder/v",
        "ep/signals/velocity/encoder/w",
        "ep/signals/velocity/v_d",
        "ep/signals/velocity/w",
        "ep/signals/velocity/w_d",
        "ep/signals/torque/tau_l",
        "ep/signals/torque/tau_r",
        "ep/signals/dhp/U",
        "ep/signals/dhp/lambda1",
        "ep/signals/dhp/lambda2_target",
        "ep/signals/dhp/weight_norm/action",
        "training/rms_v",
    ):
        assert entity in chunks, entity


def test_each_time_series_has_one_row_per_step(episode_recording):
    path, ep = episode_recording
    chunks = _chunks(path)
    for entity in (
        "ep/signals/velocity/v",
        "ep/signals/velocity/encoder/w",
        "ep/signals/torque/tau_r",
        "ep/signals/dhp/lambda1",
    ):
        rows = sum(ch.num_rows for ch in chunks[entity])
        assert rows == N, entity
        rb = chunks[entity][0].to_record_batch()
        assert list(rb.column("step").to_pylist()) == list(range(N))
    v = np.concatenate(
        [
            np.asarray(ch.to_record_batch().column("Scalars:scalars").to_pylist()).ravel()
            for ch in chunks["ep/signals/velocity/v"]
        ]
    )
    np.testing.assert_allclose(v, ep.R_true[:, 0], rtol=0, atol=1e-12)
    w_enc = np.concatenate(  # what the loop was handed (the encoders), beside the truth
        [
            np.asarray(ch.to_record_batch().column("Scalars:scalars").to_pylist()).ravel()
            for ch in chunks["ep/signals/velocity/encoder/w"]
        ]
    )
    np.testing.assert_allclose(w_enc, ep.R_meas[:, 1], rtol=0, atol=1e-12)


def test_poses_match_the_episode_and_quaternions_are_xyzw(episode_recording):
    path, ep = episode_recording
    rb = _chunks(path)["ep/world/robot/chassis"][0].to_record_batch()
    trans = np.array([row[0] for row in rb.column("Transform3D:translation").to_pylist()])
    quat = np.array([row[0] for row in rb.column("Transform3D:quaternion").to_pylist()])
    assert trans.shape == (N, 3)
    np.testing.assert_allclose(trans[:, :2], ep.pose[:, :2], atol=1e-6)  # P is the chassis origin
    yaw = np.arctan2(
        2 * (quat[:, 3] * quat[:, 2] + quat[:, 0] * quat[:, 1]), 1 - 2 * (quat[:, 1] ** 2 + quat[:, 2] ** 2)
    )
    np.testing.assert_allclose(yaw, ep.pose[:, 2], atol=1e-6)  # x, y, z, w order (w last)


def test_blueprint_is_sent(episode_recording):
    path, _ = episode_recording
    assert len(rrc.RrdReader(str(path)).blueprints()) >= 1


def test_a_failed_run_leaves_a_complete_recording(tmp_path):
    plant = Plant()
    vnc = VNC(VNCConfig(), model=NominalModel(), rng=np.random.default_rng(0))
    with pytest.raises(RuntimeError, match="boom"):
        with Recording(tmp_path) as rec:
            ep = run_velocity_episode(plant, vnc, supervised_drive()[:20], detail=True)
            rec.velocity_episode(ep, "ep", dt=plant.dt)
            raise RuntimeError("boom")
    _verify(tmp_path / RECORDING_FILE)
    assert not list(tmp_path.glob(".*.tmp"))  # no temporary left behind


def test_ctrl_c_keeps_the_recording_until_then(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with Recording(tmp_path) as rec:
            rec.training_curve([0.5, 0.2], [0.4, 0.1])
            raise KeyboardInterrupt
    _verify(tmp_path / RECORDING_FILE)
    assert "training/rms_v" in _chunks(tmp_path / RECORDING_FILE)
    assert not list(tmp_path.glob(TEMPORARY_PATTERN))


def test_two_writers_of_one_run_write_files_of_their_own(tmp_path):
    """Two recordings of one run directory at once (two processes on one run): each has its temporary file, so
    neither writes into the other's; each closes into a complete recording."""
    a, b = Recording(tmp_path, name="a"), Recording(tmp_path, name="b")
    assert a._tmp != b._tmp and a._tmp.parent == b._tmp.parent == tmp_path
    assert {p.name for p in tmp_path.glob(TEMPORARY_PATTERN)} == {a._tmp.name, b._tmp.name}
    assert all(p.name.startswith(".recording.rrd.") and p.name.endswith(".tmp") for p in (a._tmp, b._tmp))
    a.training_curve([0.5, 0.2], [0.4, 0.1])
    b.training_curve([0.9, 0.8, 0.7], [0.6, 0.5, 0.4])
    assert a.close() == tmp_path / RECORDING_FILE
    _verify(tmp_path / RECORDING_FILE)
    assert b.close() == tmp_path / RECORDING_FILE  # the later one replaces it, whole
    _verify(tmp_path / RECORDING_FILE)
    rows = sum(len(c.to_record_batch()) for c in _chunks(tmp_path / RECORDING_FILE)["training/rms_v"])
    assert rows == 3  # b's, not a mixture of both
    assert not list(tmp_path.glob(TEMPORARY_PATTERN))


FULL_DISK = """
import resource, signal, sys
import numpy as np
from wmr_sim.io.recording import Recording
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails (EFBIG), as on a full disk
resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))
with Recording(sys.argv[1]) as rec:
    t = rec._times(20_000, 0.02)
    for k in range(20):
        rec._scalars(f"s{k}", np.random.default_rng(k).random(20_000), t)
"""


@pytest.mark.skipif(sys.platform == "win32", reason="RLIMIT_FSIZE is POSIX's")
def test_a_recording_that_cannot_be_written_leaves_no_temporary(tmp_path):
    r = subprocess.run(
        [sys.executable, "-c", FULL_DISK, str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "RERUN_ANALYTICS": "0"},
    )
    assert r.returncode != 0 and "File-writer thread" in r.stderr, r.stderr[-2000:]  # the failure is not hidden
    assert not list(tmp_path.glob(TEMPORARY_PATTERN)) and not (tmp_path / RECORDING_FILE).exists()


def test_off_sink_writes_nothing(tmp_path):
    with Recording(tmp_path, RerunSink("off")) as rec:
        assert not rec.enabled
        rec.training_curve([0.1], [0.1])
    assert not (tmp_path / RECORDING_FILE).exists()
    with pytest.raises(ValueError, match="rerun sink"):
        RerunSink("printer")


@pytest.mark.slow
def test_commands_leave_a_recording_and_no_rerun_turns_it_off(tmp_path):
    run = tmp_path / "train"
    assert main(["train", "--plant", "nominal", "--cycles", "2", "--out", str(run), "--quiet"]) == 0
    _verify(run / RECORDING_FILE)
    assert "train/cycle2/signals/velocity/v" in _chunks(run / RECORDING_FILE)
    vt = tmp_path / "vt"
    assert main(["velocity-test", "--checkpoint", str(run), "--out", str(vt), "--quiet"]) == 0
    _verify(vt / RECORDING_FILE)
    dr = tmp_path / "drive"
    rc = main(["drive", "--checkpoint", str(run), "--path", "right_turn", "--out", str(dr), "--quiet"])
    # a 2-cycle model may fail the drive (exit 1, the metrics say why); the recording must be whole either way
    assert rc == (0 if json.loads((dr / "metrics.json").read_text())["drive.reached_end"] else 1)
    _verify(dr / RECORDING_FILE)
    assert "drive/world/path/reference" in _chunks(dr / RECORDING_FILE)
    off = tmp_path / "off"
    assert main(["velocity-test", "--checkpoint", str(run), "--out", str(off), "--no-rerun", "--quiet"]) == 0
    assert not (off / RECORDING_FILE).exists()
    assert json.loads((off / "metrics.json").read_text())["velocity_test.rms_v"] > 0


@pytest.mark.slow
def test_a_run_without_a_recording_never_imports_rerun(tmp_path):
    """rerun-sdk is the heaviest import of a command: a run with --no-rerun (and a sweep's or a pool's worker,
    which records nothing) does not load it."""
    code = (
        "import sys; from wmr_sim.cli.main import main; "
        f"assert main(['train', '--plant', 'nominal', '--cycles', '1', '--out', {str(tmp_path / 't')!r}, "
        "'--quiet', '--no-rerun']) == 0; "
        "print(sorted(m for m in sys.modules if m == 'rerun' or m.startswith('rerun.')))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip().splitlines()[-1] == "[]", r.stdout  # after the one-line summary
    assert not (tmp_path / "t" / RECORDING_FILE).exists()


def test_recording_in_detail_does_not_change_the_simulation():
    def run(detail):
        plant = Plant()
        vnc = VNC(VNCConfig(), model=NominalModel(), rng=np.random.default_rng(1))
        return run_velocity_episode(plant, vnc, supervised_drive()[:60], detail=detail)

    a, b = run(False), run(True)
    assert np.array_equal(a.R_true, b.R_true) and np.array_equal(a.torque, b.torque)


def test_serve_sink_serves_and_closes(tmp_path):
    rec = Recording(tmp_path, RerunSink("serve"), keep_serving=False)
    assert rec.serve_url and rec.serve_url.startswith("rerun")
    rec.training_curve([0.2, 0.1], [0.3, 0.2])
    assert rec.close() is None  # served, not written: no file to return
    assert rec.rec is None and rec.close() is None  # disconnected; a second close is harmless
    assert not (tmp_path / RECORDING_FILE).exists() and not any(tmp_path.iterdir())


# ---------------------------------------------------------------------------------- serving, the web viewer
def test_a_serve_port_in_use_is_refused_before_any_work(tmp_path, capsys):
    import socket

    with socket.socket() as busy:
        busy.bind(("0.0.0.0", 0))
        busy.listen()
        port = busy.getsockname()[1]
        out = tmp_path / "t"
        rc = main(["train", "--plant", "nominal", "--cycles", "1", "--out", str(out), "--rerun-serve", str(port)])
    err = capsys.readouterr().err
    assert rc == 2 and f"port {port} is already in use" in err and "Traceback" not in err
    assert not out.exists()  # refused before the run directory was made


@pytest.mark.slow
def test_view_serves_the_recording_to_the_web_viewer(tmp_path):
    run = tmp_path / "r"  # a run directory with a small recording (commands write theirs: tests above)
    run.mkdir()
    with Recording(run) as rec:
        rec.training_curve([0.2, 0.1], [0.3, 0.2])
    web, grpc = free_port(), free_port()
    p, lines = serving(view_command(run, web, grpc, seconds=30), "127.0.0.1", web)
    try:
        assert lines[1].startswith(f"open http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}"), lines
        html = urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=2).read().decode()
        assert "Rerun" in html and "<html" in html
        # the same ports again: a clear error, exit 2
        again = subprocess.run(
            [sys.executable, "-m", "wmr_sim", "view", str(run), "--port", str(web), "--seconds", "1"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert again.returncode == 2 and f"port {web} is already in use" in again.stderr
    finally:
        stop(p, signal.SIGTERM)
    # stopping `wmr view` stops the Rerun server it started: both ports are free again

    def free() -> bool:
        try:
            check_port_free(web, what="--port")
            check_port_free(grpc, what="--grpc-port")
        except ValueError:
            return False
        return True

    assert wait_for(free, 10), "the Rerun server outlived `wmr view`"
    assert main(["view", str(tmp_path / "nothing")]) == 2


# --------------------------------------------------------------------------------------------- the camera
@pytest.fixture(scope="module")
def mujoco_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("cam") / "train"
    assert main(["train", "--cycles", "2", "--out", str(run), "--quiet", "--no-rerun"]) == 0
    return run


@pytest.mark.slow
def test_video_and_rerun_camera_of_a_velocity_test(mujoco_run, tmp_path):
    import imageio.v2 as imageio

    video, out = tmp_path / "vt.mp4", tmp_path / "vt"
    rc = main(
        [
            "velocity-test",
            "--checkpoint",
            str(mujoco_run),
            "--out",
            str(out),
            "--quiet",
            "--video",
            str(video),
            "--rerun-camera",
            "50",
        ]
    )
    assert rc == 0
    reader = imageio.get_reader(str(video))
    assert reader.count_frames() == 1000 // 50 and reader.get_meta_data()["fps"] == pytest.approx(1.0)  # 1/(50 Δ)
    frame = reader.get_data(0)
    assert frame.shape == (360, 480, 3) and frame.std() > 10  # a scene, not a blank frame
    _verify(out / RECORDING_FILE)
    assert len(_chunks(out / RECORDING_FILE).get("velocity_test/camera", [])) >= 1


def test_camera_options_are_checked_before_any_work(mujoco_run, tmp_path, capsys):
    cases = [
        (["--video", str(tmp_path / "v.avi")], "must name an .mp4 file"),
        (["--video", str(tmp_path / "no" / "v.mp4")], "does not exist"),
        (["--rerun-camera", "5", "--no-rerun"], "drop --no-rerun"),
        (["--rerun-camera", "0"], "must be an integer >= 1"),
    ]
    for args, needle in cases:
        out = tmp_path / "o"
        assert main(["velocity-test", "--checkpoint", str(mujoco_run), "--out", str(out), "--quiet", *args]) == 2
        err = capsys.readouterr().err
        assert needle in err and "Traceback" not in err, (args, err)
        assert not out.exists()


LOOP_WITH_SIGNALS = """
class Loop:
    def reset(self):
        self.n = 0
    def act(self, R, R_d):
        self.n += 1
        e = 30.0 * (R_d[0] - R[0])
        return e, e
    def signals(self):
        return {"steps": float(self.n), "half": self.n / 2.0}

def make(ctx):
    return Loop()
"""


@pytest.mark.slow
def test_an_outside_loop_has_its_signals_video_and_camera_in_the_recording(tmp_path):
    """--video and --rerun-camera for any loop, and its signals() as panels of the recording."""
    (tmp_path / "sig.py").write_text(LOOP_WITH_SIGNALS)
    video, out = tmp_path / "vt.mp4", tmp_path / "vt"
    loop = f"{tmp_path / 'sig.py'}:make"
    rc = main(
        ["velocity-test", "--loop", loop, "--out", str(out), "--quiet", "--video", str(video), "--rerun-camera", "100"]
    )
    assert rc == 0 and video.stat().st_size > 0
    _verify(out / RECORDING_FILE)
    chunks = _chunks(out / RECORDING_FILE)
    assert len(chunks.get("velocity_test/camera", [])) >= 1
    for name in ("steps", "half"):
        assert sum(ch.num_rows for ch in chunks[f"velocity_test/signals/loop/{name}"]) == 1000
    m = json.loads((out / "metrics.json").read_text())
    assert m["velocity_test.loop"] == loop and m["velocity_test.learning"] is False
