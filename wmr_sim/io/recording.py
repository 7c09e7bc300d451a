"""Rerun recordings of episodes: a room of its own (the control loops emit plain arrays; this turns them into Rerun).

Every entity of an episode lives under ``episodes/<name>/``:

- ``world/robot/<body>``: the MuJoCo bodies posed every step (Transform3D, quaternion x, y, z, w), each
  with its visual geoms from the MJCF as static children (boxes, cylinders, spheres);
- ``world/floor``, ``world/terrain/<name>`` (the plant's terrain mismatch: ``bumps``, ``ramp_up``, ``ramp_top``,
  ``ramp_down``, ``heightfield``; static, `wmr_sim.io.recording_scene`); for drives ``world/path/reference`` and
  ``world/path/smoothed`` (static), ``world/planned`` (the planned positions n+1, n+2), ``world/trajectory/true``
  and ``.../odometry``;
- ``signals/velocity/{v, v_d, w, w_d}`` (v, ω the ground truth), ``signals/velocity/encoder/{v, w}`` (what the
  velocity loop was handed: the encoders' (v, ω), or the truth with ``feedback = "truth"``),
  ``signals/torque/{tau_l, tau_r}``, ``signals/dhp/{U, lambda1, lambda2, lambda1_target, lambda2_target}``,
  ``signals/dhp/weight_norm/{action, shadow_critic}``; for drives ``signals/path/cross_track`` (of the true
  position), ``signals/path/cross_track_odom`` (of the odometry pose) and ``signals/path/odometry_drift`` (the
  distance between the two) — on the timelines ``step`` and ``sim_time``;
- training: ``training/rms_v``, ``training/rms_w`` on the timeline ``cycle``.

Everything is buffered and sent whole with `send_columns` (per-step `log` calls cost more than a control
step). A blueprint (3D view beside grouped time series, one tab per episode) goes with the recording.
Files are written to a temporary name of the writer's own (``.recording.rrd.<pid>-<8 hex>.tmp``) and renamed
once closed with their footer, so a crash never leaves a truncated `recording.rrd`, and a failure to write the file
(a full disk) leaves no temporary either.

`wmr view` serves a recording with rerun-sdk's own server (`serve_web`), on 127.0.0.1 unless told otherwise; the
server dies with the process that started it.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np


class _Deferred:
    """A module imported when first used: a run without a recording (``--no-rerun``, a sweep's or a pool's worker)
    never loads rerun-sdk, the heaviest import of a command."""

    def __init__(self, name: str) -> None:
        self._name = name

    def __getattr__(self, attr: str):
        import importlib

        return getattr(importlib.import_module(self._name), attr)


rr = _Deferred("rerun")
rrb = _Deferred("rerun.blueprint")

RECORDING_FILE = "recording.rrd"
TEMPORARY_PATTERN = ".recording.rrd.*.tmp"
"""The names of recordings being written (`temporary_name`), as a glob: a run directory's start, not a result."""


def temporary_name(file_name: str = RECORDING_FILE) -> str:
    """The name a recording `file_name` is written under until it is complete: ``.<file_name>.<pid>-<8 hex>.tmp``,
    of this writer alone (the process and a random part, so neither two processes nor two writers in one collide)."""
    import secrets

    return f".{file_name}.{os.getpid()}-{secrets.token_hex(4)}.tmp"


DEFAULT_GRPC_PORT = 9876
"""Rerun's usual gRPC port."""
DEFAULT_WEB_PORT = 9090
"""Rerun's usual web-viewer port."""


DEFAULT_BIND = "127.0.0.1"
"""The address `wmr view` serves on unless told otherwise (--bind): this host only."""


def parse_bind(addr: str, *, what: str = "--bind") -> str:
    """`addr` as a normalised IP address, or ValueError naming `what` (a host name is not taken: Rerun binds IPs)."""
    import ipaddress

    try:
        return str(ipaddress.ip_address(str(addr).strip("[]")))
    except ValueError:
        raise ValueError(
            f"{what} must be an IP address (e.g. 127.0.0.1, or 0.0.0.0 for every interface), got {addr!r}"
        ) from None


def check_port_free(port: int, *, what: str, host: str = "0.0.0.0") -> None:
    """Raise ValueError naming `what` unless `port` is an integer in [1, 65535] that nothing listens on yet at `host`
    (the address the server will bind; a listener on every interface takes it too), so a served run fails before
    any work, not after it. A `host` that is not an address of this machine is refused naming --bind."""
    import errno
    import ipaddress
    import socket

    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise ValueError(f"{what} port must be an integer in [1, 65535], got {port!r}")
    family = socket.AF_INET6 if ipaddress.ip_address(host).version == 6 else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        # SO_REUSEADDR: a port a finished server left in TIME_WAIT is free; one something listens on is not
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as exc:
            if exc.errno == errno.EADDRNOTAVAIL:
                raise ValueError(f"--bind {host}: not an address of this machine ({exc.strerror})") from None
            raise ValueError(
                f"{what}: port {port} is already in use; choose another (e.g. {what} {port + 1})"
            ) from None


def rerun_cli() -> str:
    """The `rerun` executable that comes with rerun-sdk (beside this Python, else on PATH)."""
    import shutil

    exe = Path(sys.executable).with_name("rerun")
    found = str(exe) if exe.exists() else shutil.which("rerun")
    if not found:
        raise FileNotFoundError("the rerun executable of rerun-sdk was not found beside this Python or on PATH")
    return found


def rerun_binary() -> tuple[str, bool]:
    """The Rerun viewer/server binary and whether it is that binary itself: rerun-sdk's `rerun` on PATH is a Python
    wrapper that starts the binary of the `rerun_cli` package as its child (a signal to the wrapper does not reach
    it), so the binary is run directly where it is found; else the wrapper (False)."""
    import importlib.util

    spec = importlib.util.find_spec("rerun_cli")
    for folder in (spec.submodule_search_locations or []) if spec else []:
        exe = Path(folder) / ("rerun.exe" if sys.platform.startswith("win") else "rerun")
        if exe.is_file() and os.access(exe, os.X_OK):
            return str(exe), True
    return rerun_cli(), False


VERIFY_TIMEOUT_S = 60.0
"""How long `check_recording` lets `rerun rrd verify` read a recording before it gives up (and says so)."""


def check_recording(rrd: Path) -> str | None:
    """None if `rrd` is a complete recording (`rerun rrd verify`: every chunk decodes, the footer is in place), else
    what is wrong with it: a file cut short (a run killed while writing, a partial copy) or damaged. A file that is
    no recording at all is a ValueError (`check_magic`)."""
    import subprocess

    check_magic(rrd)
    exe, _ = rerun_binary()
    try:
        r = subprocess.run(
            [exe, "rrd", "verify", str(rrd)],
            capture_output=True,
            text=True,
            errors="replace",
            timeout=VERIFY_TIMEOUT_S,
            env={**os.environ, "RERUN_ANALYTICS": "0"},
        )
    except subprocess.TimeoutExpired:
        return f"`rerun rrd verify` did not finish in {VERIFY_TIMEOUT_S:g} s, so it could not be checked"
    if r.returncode == 0:
        return _footer_problem(rrd)  # `rrd verify` passes a file cut to its first bytes: the footer tells
    said = [ln.strip() for ln in (r.stderr + r.stdout).splitlines() if "rror" in ln or "issing" in ln]
    found = [ln for ln in said if "Verification failed" not in ln] or said  # the errors, else their count
    return "; ".join(found)[:400] or f"`rerun rrd verify` failed (exit {r.returncode})"


def _pdeathsig():
    """Linux: a `preexec_fn` that has the child killed when this process dies (prctl PR_SET_PDEATHSIG, so even a
    `kill -9` of it takes the server along), or None where prctl is not to be had."""
    if not sys.platform.startswith("linux"):
        return None
    import ctypes
    import ctypes.util

    try:
        prctl = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong]
    parent, pr_set_pdeathsig = os.getpid(), 1

    def die_with_parent() -> None:  # runs in the child between fork and exec: no imports, no allocation to speak of
        if prctl(pr_set_pdeathsig, 9, 0, 0, 0) != 0:  # SIGKILL: the server holds nothing to save
            os._exit(126)
        if os.getppid() != parent:  # the parent died before prctl took effect
            os._exit(126)

    return die_with_parent


WATCHDOG = """
import os, signal, sys, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
pgid = int(sys.argv[1])
sys.stdin.buffer.read()  # returns at end of file: the parent closed the pipe or died
for sig in (signal.SIGTERM, signal.SIGKILL):
    try:
        os.killpg(pgid, sig)
    except (ProcessLookupError, PermissionError):
        break
    time.sleep(2.0)
"""
"""Where prctl is not to be had: a small process that holds the reading end of a pipe from `wmr view` and stops the
server's process group once the pipe closes, which it does when `wmr view` dies, however it dies."""


def _spawn_server(cmd: list[str], *, direct: bool):
    """Start the server in a process group of its own that dies with this process: by PR_SET_PDEATHSIG where it is
    the binary itself on Linux, else through a watchdog process (`WATCHDOG`). Stop it with `stop_server`."""
    import subprocess

    die_with_parent = _pdeathsig() if direct else None
    proc = subprocess.Popen(
        cmd,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "RERUN_ANALYTICS": "0"},
        start_new_session=True,  # its own process group: Ctrl-C reaches `wmr view`, which stops the whole group
        preexec_fn=die_with_parent,
    )
    proc.watchdog = None
    if die_with_parent is None:
        proc.watchdog = subprocess.Popen(
            [sys.executable, "-c", WATCHDOG, str(proc.pid)],
            stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            start_new_session=True,
        )
    return proc


def stop_server(proc, *, timeout: float = 30.0) -> None:
    """Stop a server `serve_web` started (its whole process group) and its watchdog, if it has one."""
    import signal
    import subprocess

    try:
        os.killpg(proc.pid, signal.SIGTERM)
    except (ProcessLookupError, PermissionError):
        pass
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=timeout)
    dog = getattr(proc, "watchdog", None)
    if dog is not None:
        dog.stdin.close()  # the watchdog finds the group gone and exits
        dog.wait(timeout=timeout)


def _url_host(addr: str) -> str:
    return f"[{addr}]" if ":" in addr else addr


RRD_MAGIC = b"RRF"
"""The first bytes of a Rerun recording file (``RRF2`` for rerun-sdk 0.46)."""


RRD_FOOTER = b"RRF2FOOT"
"""What a whole recording of rerun-sdk 0.46 ends with (before its 4-byte version): the footer written last."""


def _footer_problem(rrd: Path) -> str | None:
    """None if `rrd` ends with `RRD_FOOTER` (and its version), else what is wrong."""
    with open(rrd, "rb") as fh:
        fh.seek(0, os.SEEK_END)
        size = fh.tell()
        fh.seek(max(0, size - 12))
        tail = fh.read()
    if len(tail) < 12 or tail[:8] != RRD_FOOTER:
        return f"no footer at its end ({size} bytes): the file is cut short"
    return None


def check_magic(rrd: Path) -> None:
    """ValueError unless the file `rrd` starts as a Rerun recording does."""
    with open(rrd, "rb") as fh:
        magic = fh.read(4)
    if magic[:3] != RRD_MAGIC:
        raise ValueError(
            f"{str(rrd)!r} is not a Rerun recording (an .rrd file starts with {RRD_MAGIC!r}, got {magic!r})"
        )


def serve_web(
    rrd: Path, *, web_port: int = DEFAULT_WEB_PORT, grpc_port: int = DEFAULT_GRPC_PORT, bind: str = DEFAULT_BIND
):
    """Serve a recording file to Rerun's web viewer: rerun-sdk's own server (`rerun --serve-web`) holds the
    recording on a gRPC port and hosts the viewer over HTTP, both listening on `bind` only (default: this host).
    Returns (the URL to open in a browser, the gRPC URL, the server process): the server dies with this process;
    stop it sooner with `stop_server`."""
    from urllib.parse import quote

    bind = parse_bind(bind)
    if web_port == grpc_port:
        raise ValueError(
            f"--port and --grpc-port must differ (both {web_port}): the viewer and the recording each need one"
        )
    check_magic(rrd)
    check_port_free(web_port, what="--port", host=bind)
    check_port_free(grpc_port, what="--grpc-port", host=bind)
    host = _url_host(bind)
    # the viewer's page must be let to read the gRPC port: Rerun allows localhost origins only, unless told
    origin = f"http://*:{web_port}" if every_interface(bind) else f"http://{host}:{web_port}"
    exe, direct = rerun_binary()
    cmd = [exe, "--serve-web", "--bind", bind, "--web-viewer-port", str(web_port), "--port", str(grpc_port)]
    proc = _spawn_server([*cmd, "--cors-allow-origin", origin, str(rrd)], direct=direct)
    grpc_url = f"rerun+http://{host}:{grpc_port}/proxy"
    return f"http://{host}:{web_port}/?url={quote(grpc_url, safe='')}", grpc_url, proc


def every_interface(addr: str) -> bool:
    """True for 0.0.0.0 and :: (a server bound there is reachable from the network)."""
    import ipaddress

    return ipaddress.ip_address(parse_bind(addr)).is_unspecified


class RecordingWriteError(OSError):
    """The recording file could not be written (a full disk: Rerun's file writer stopped); its temporary file is
    removed."""


@dataclass(frozen=True)
class RerunSink:
    """Where a recording goes: a file in the run directory (default), a running viewer, a served stream, or nowhere."""

    mode: str = "file"
    """"file", "connect", "serve" or "off"."""
    url: str | None = None
    """For "connect": the viewer's gRPC URL (None: Rerun's default local viewer)."""
    port: int = DEFAULT_GRPC_PORT
    """For "serve": the gRPC port to serve on."""

    def __post_init__(self) -> None:
        if self.mode not in ("file", "connect", "serve", "off"):
            raise ValueError(f"rerun sink must be file, connect, serve or off, got {self.mode!r}")
        if self.mode == "serve":
            check_port_free(self.port, what="--rerun-serve")


class Recording:
    """One Rerun recording for a command; add episodes, then `close()` (or use as a context manager)."""

    def __init__(
        self,
        run_dir: str | Path,
        sink: RerunSink = RerunSink(),
        *,
        name: str = "wmr",
        keep_serving: bool = True,
        file_name: str = RECORDING_FILE,
    ) -> None:
        self.sink = sink
        self.keep_serving = keep_serving
        """With the "serve" sink, `close()` keeps the server up until Ctrl-C so a remote viewer can read it all."""
        self.path = Path(run_dir) / file_name
        self._tmp = self.path.with_name(temporary_name(file_name))
        """The file written until `close()` renames it: a name of this writer's own, so two writers of one run do
        not write into one file."""
        self._tabs: list = []
        self._first_tabs: list = []
        """Tabs of the caller's own, put before the episodes' (`wmr_sim.io.recording_merge`'s overlay of runs)."""
        self._cameras: set[str] = set()
        self._loop_panels: set[str] = set()
        self.rec = None
        self.serve_url: str | None = None
        if sink.mode == "off":
            return
        self.rec = rr.RecordingStream(f"wmr_dhp_{name}")
        if sink.mode == "file":
            self._tmp.parent.mkdir(parents=True, exist_ok=True)
            try:
                self.rec.save(self._tmp)
            except BaseException:
                self._tmp.unlink(missing_ok=True)
                raise
        elif sink.mode == "connect":
            self.rec.connect_grpc(sink.url)
        else:
            self.serve_url = self.rec.serve_grpc(grpc_port=self.sink.port)
            print(
                f"rerun: serving at {self.serve_url} (open it with: rerun --connect {self.serve_url})",
                file=sys.stderr,
                flush=True,
            )

    @property
    def enabled(self) -> bool:
        return self.rec is not None

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc) -> None:
        self.close_after(exc[1])

    def close_after(self, error: BaseException | None) -> None:
        """`close()` at the end of a block that may be ending in `error`: a recording that cannot be written then
        is only said (on stderr), so that the error that ended the block is the one raised."""
        if error is None:
            self.close()
            return
        try:
            self.close()
        except RecordingWriteError as exc:
            print(f"wmr: {exc}", file=sys.stderr, flush=True)

    # ----------------------------------------------------------------------------------------- scene
    def robot_geometry(self, model, prefix: str) -> None:
        """The MJCF's visual geoms (group 2) as static geometry under each body's entity."""
        import mujoco

        if not self.enabled:
            return
        for g in range(model.ngeom):
            body = int(model.geom_bodyid[g])
            if body == 0 or int(model.geom_group[g]) != 2:
                continue
            bname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body)
            gname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
            path = f"{prefix}/world/robot/{bname}/{gname}"
            w, x, y, z = model.geom_quat[g]
            self.rec.log(path, rr.Transform3D(translation=model.geom_pos[g], quaternion=[x, y, z, w]), static=True)
            size, rgba = model.geom_size[g], (np.asarray(model.geom_rgba[g]) * 255).astype(np.uint8)
            kind = int(model.geom_type[g])
            if kind == mujoco.mjtGeom.mjGEOM_BOX:
                self.rec.log(path, rr.Boxes3D(half_sizes=[size], colors=[rgba]), static=True)
            elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:  # MuJoCo: radius, half-length along the geom's z
                self.rec.log(path, rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=[rgba]), static=True)
            elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
                self.rec.log(path, rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=[rgba]), static=True)

    def terrain(self, model, prefix: str) -> None:
        """The ground the plant ran on beyond the floor (the model's ``terrain_*`` geoms: bumps, a ramp, a
        heightfield) as static geometry under ``<prefix>/world/terrain/`` (`wmr_sim.io.recording_scene`)."""
        from wmr_sim.io.recording_scene import terrain_archetypes

        if self.enabled:
            for name, archetype in terrain_archetypes(model):
                self.rec.log(f"{prefix}/world/terrain/{name}", archetype, static=True)

    def floor(self, prefix: str, extent: float = 6.0) -> None:
        if self.enabled:
            floor = rr.Boxes3D(
                centers=[[0, 0, -0.001]], half_sizes=[[extent, extent, 0.001]], colors=[[90, 100, 110, 120]]
            )
            self.rec.log(f"{prefix}/world/floor", floor, static=True)

    # ------------------------------------------------------------------------------------ episodes
    def _times(self, n: int, dt: float, start: int = 0):
        steps = np.arange(start, start + n)
        return [rr.TimeColumn("step", sequence=steps), rr.TimeColumn("sim_time", duration=steps * dt)]

    def _scalars(self, path: str, values: np.ndarray, times) -> None:
        self.rec.send_columns(path, indexes=times, columns=rr.Scalars.columns(scalars=np.asarray(values, float)))

    def _bodies(self, prefix: str, detail: dict, times) -> None:
        if "body_pos" not in detail:
            return
        for k, name in enumerate(detail["body_names"]):
            pos = detail["body_pos"][:, k]
            wxyz = detail["body_quat"][:, k]
            xyzw = np.column_stack([wxyz[:, 1], wxyz[:, 2], wxyz[:, 3], wxyz[:, 0]])  # Rerun: x, y, z, w
            self.rec.send_columns(
                f"{prefix}/world/robot/{name}",
                indexes=times,
                columns=rr.Transform3D.columns(translation=pos, quaternion=xyzw),
            )

    def _episode_start(self, ep, prefix: str, dt: float, model) -> list:
        """The episode's time columns (step, sim_time), after logging the robot's geometry if a model is given."""
        t = self._times(len(ep.R_d), dt)
        if model is not None:
            self.robot_geometry(model, prefix)
            self.terrain(model, prefix)
        return t

    def camera_frame(self, prefix: str, step: int, sim_time: float, image: np.ndarray) -> None:
        """One chase-camera frame (H, W, 3) uint8 at `step` under `<prefix>/camera`, JPEG-compressed."""
        if not self.enabled:
            return
        self.rec.set_time("step", sequence=step)
        self.rec.set_time("sim_time", duration=sim_time)
        self.rec.log(f"{prefix}/camera", rr.Image(image).compress(jpeg_quality=80))
        self.rec.reset_time()
        self._cameras.add(prefix)

    def velocity_episode(self, ep, prefix: str, *, dt: float, model=None) -> None:
        """One velocity-loop episode (eq. (27) or (28)): robot poses, velocities, torques, DHP signals."""
        if not self.enabled:
            return
        t = self._episode_start(ep, prefix, dt, model)
        self.floor(prefix)
        self._bodies(prefix, ep.detail, t)
        sig = f"{prefix}/signals"
        self._tracking(sig, ep, t)
        self._dhp(sig, ep.detail, t)
        self._loop_signals(sig, ep.detail, t, prefix)
        self._trajectories(f"{prefix}/world", ep)
        self._tabs.append((prefix, False))

    def _trajectories(self, w: str, ep) -> None:
        """The true trajectory of P and the odometry's, side by side (static line strips)."""
        self.rec.log(f"{w}/trajectory/true", rr.LineStrips3D([_xyz(ep.pose)], colors=[[220, 60, 60]]), static=True)
        odom = np.asarray(getattr(ep, "pose_odom", np.zeros((0, 3))), dtype=float)
        if len(odom) and np.isfinite(odom).all():
            strip = rr.LineStrips3D([_xyz(odom)], colors=[[240, 170, 40]])
            self.rec.log(f"{w}/trajectory/odometry", strip, static=True)

    def drive_episode(
        self,
        ep,
        prefix: str,
        *,
        dt: float,
        reference: np.ndarray,
        smoothed: np.ndarray | None = None,
        cross_track: np.ndarray | None = None,
        cross_track_odom: np.ndarray | None = None,
        model=None,
    ) -> None:
        """One autonomous drive: the paths, planned positions, the driven and odometry trajectories, signals.

        `cross_track`, `cross_track_odom`: the true position's and the odometry's distance to the path at each step
        (`wmr_sim.tasks.metrics.cross_track`, computed by the caller: io imports no task); the distance between
        odometry and truth is logged beside them."""
        if not self.enabled:
            return
        t = self._episode_start(ep, prefix, dt, model)
        n = len(ep.R_d)
        self.floor(prefix, extent=float(np.abs(reference).max()) + 2.0)
        w = f"{prefix}/world"
        self.rec.log(f"{w}/path/reference", rr.LineStrips3D([_xyz(reference)], colors=[[20, 20, 20]]), static=True)
        if smoothed is not None:
            self.rec.log(f"{w}/path/smoothed", rr.LineStrips3D([_xyz(smoothed)], colors=[[40, 120, 220]]), static=True)
        self._trajectories(w, ep)
        if n:
            planned = np.concatenate([ep.planned[:, :, :2], np.zeros((n, 2, 1))], axis=2).reshape(-1, 3)
            self.rec.send_columns(
                f"{w}/planned", indexes=t, columns=rr.Points3D.columns(positions=planned).partition(np.full(n, 2))
            )
        self._bodies(prefix, ep.detail, t)
        sig = f"{prefix}/signals"
        self._tracking(sig, ep, t)
        if cross_track is not None:
            self._scalars(f"{sig}/path/cross_track", cross_track, t)
        self._odometry(sig, ep, cross_track_odom, t)
        self._dhp(sig, ep.detail, t)
        self._loop_signals(sig, ep.detail, t, prefix)
        self._tabs.append((prefix, True))

    def _odometry(self, sig: str, ep, cross_track_odom: np.ndarray | None, t) -> None:
        """A drive's odometry beside its truth: the odometry pose's cross-track and its distance from the truth."""
        true, odom = (np.asarray(a, dtype=float).reshape(-1, 3) for a in (ep.pose, ep.pose_odom))
        if not len(odom) or len(odom) != len(ep.R_d) or not np.isfinite(odom).all():
            return
        if cross_track_odom is not None:
            self._scalars(f"{sig}/path/cross_track_odom", cross_track_odom, t)
        self._scalars(f"{sig}/path/odometry_drift", np.hypot(*(true[:, :2] - odom[:, :2]).T), t)

    def _tracking(self, sig: str, ep, t) -> None:
        """v, ω (truth) against their commands and beside what the velocity loop measured (the encoders, by default),
        and the applied wheel torques."""
        meas = np.asarray(getattr(ep, "R_meas", np.zeros((0, 2))), dtype=float).reshape(-1, 2)
        for i, ch in enumerate(("v", "w")):
            self._scalars(f"{sig}/velocity/{ch}", ep.R_true[:, i], t)
            self._scalars(f"{sig}/velocity/{ch}_d", ep.R_d[:, i], t)
            if len(meas) == len(ep.R_d) and len(meas):
                self._scalars(f"{sig}/velocity/encoder/{ch}", meas[:, i], t)
        self._scalars(f"{sig}/torque/tau_l", ep.torque[:, 0], t)
        self._scalars(f"{sig}/torque/tau_r", ep.torque[:, 1], t)

    def _loop_signals(self, sig: str, detail: dict, t, prefix: str) -> None:
        """A velocity loop's own signals (its ``signals()``), each under ``<sig>/loop/<name>``."""
        for k, v in detail.get("signals", {}).items():
            self._scalars(f"{sig}/loop/{k}", v, t)
        if detail.get("signals"):
            self._loop_panels.add(prefix)

    def _dhp(self, sig: str, detail: dict, t) -> None:
        if "U" not in detail:
            return
        self._scalars(f"{sig}/dhp/U", detail["U"], t)
        for i in range(2):
            self._scalars(f"{sig}/dhp/lambda{i + 1}", detail["lam"][:, i], t)
            self._scalars(f"{sig}/dhp/lambda{i + 1}_target", detail["lam_target"][:, i], t)
        self._scalars(f"{sig}/dhp/weight_norm/action", detail["weight_norm_action"], t)
        self._scalars(f"{sig}/dhp/weight_norm/shadow_critic", detail["weight_norm_shadow_critic"], t)

    def training_curve(self, rms_v: list[float], rms_w: list[float]) -> None:
        """Per-cycle RMS errors of the supervised drive on the timeline `cycle`."""
        if not self.enabled or not rms_v:
            return
        t = [rr.TimeColumn("cycle", sequence=np.arange(1, len(rms_v) + 1))]
        self._scalars("training/rms_v", rms_v, t)
        self._scalars("training/rms_w", rms_w, t)
        self._tabs.append(("training", None))

    # ------------------------------------------------------------------------------------- closing
    def blueprint(self) -> rrb.Blueprint:
        tabs = list(self._first_tabs)
        for prefix, is_drive in self._tabs:
            if is_drive is None:
                tabs.append(rrb.TimeSeriesView(origin=prefix, name="training: RMS per cycle"))
                continue
            sig = f"{prefix}/signals"
            panels = [
                rrb.TimeSeriesView(origin=f"{sig}/velocity", name="v, ω and commands"),
                rrb.TimeSeriesView(origin=f"{sig}/torque", name="wheel torques"),
            ]
            panels.append(rrb.TimeSeriesView(origin=f"{sig}/dhp", name="DHP: U, λ, λ°, weight norms"))
            if prefix in self._loop_panels:
                panels.append(rrb.TimeSeriesView(origin=f"{sig}/loop", name="the velocity loop's signals"))
            if is_drive:
                panels.append(rrb.TimeSeriesView(origin=f"{sig}/path", name="cross-track, odometry's drift"))
            view = rrb.Spatial3DView(origin=f"{prefix}/world", name="robot")
            if prefix in self._cameras:
                view = rrb.Vertical(view, rrb.Spatial2DView(origin=f"{prefix}/camera", name="chase camera"))
            tabs.append(
                rrb.Horizontal(
                    view,
                    rrb.Vertical(*panels),
                    column_shares=[3, 2],
                    name=prefix,
                )
            )
        return rrb.Blueprint(rrb.Tabs(*tabs) if tabs else rrb.Spatial3DView(origin="/"), collapse_panels=True)

    def close(self) -> Path | None:
        """Send the blueprint, flush, write the footer and move the file into place. Safe to call twice.

        Called after a failure or a Ctrl-C in the run, it keeps what was recorded until then (a complete file). If
        writing the file fails itself (a full disk: Rerun's file writer stops and `flush` raises), the temporary
        file, cut short, is removed and the error raised: no stray temporary, no truncated recording."""
        if self.rec is None:
            return None
        rec, self.rec = self.rec, None
        try:
            try:
                rec.send_blueprint(self.blueprint())
                rec.flush()
                if self.sink.mode == "serve" and self.keep_serving:
                    _serve_until_interrupted(self.serve_url)
            finally:
                rec.disconnect()
            if self.sink.mode == "file" and self._tmp.exists():
                os.replace(self._tmp, self.path)
                return self.path
        except Exception as exc:
            if self.sink.mode == "file":
                self._tmp.unlink(missing_ok=True)
            if isinstance(exc, OSError):
                raise
            raise RecordingWriteError(f"the recording {self.path} could not be written: {exc}") from None
        return None


def _serve_until_interrupted(url: str | None) -> None:
    print(
        f"rerun: the recording is complete; still serving at {url}. Press Ctrl-C to stop.", file=sys.stderr, flush=True
    )
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass


def _xyz(pose: np.ndarray) -> np.ndarray:
    pose = np.asarray(pose, dtype=float)
    if len(pose) == 0:
        return np.zeros((0, 3))
    return np.column_stack([pose[:, 0], pose[:, 1], np.full(len(pose), 0.005)])
