"""`wmr view` against what a user or the system can do to it: the address it listens on (127.0.0.1 unless --bind
says otherwise, a bad --bind refused), a `kill -9` of it (its Rerun server must not outlive it, by prctl or by the
watchdog where prctl is missing) and a recording cut short (refused, or served with a warning)."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from conftest import free_port, serving, stop, view_command, wait_for

from wmr_sim.cli.main import main
from wmr_sim.io import recording
from wmr_sim.io.recording import RECORDING_FILE, Recording, check_port_free, check_recording

LINUX = Path("/proc/net/tcp").exists()
needs_proc = pytest.mark.skipif(not LINUX, reason="reads listening sockets and processes from /proc")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A run directory with a real (small) recording: a training curve and a few thousand steps of signals."""
    d = tmp_path_factory.mktemp("view")
    with Recording(d) as rec:
        rec.training_curve(list(np.linspace(1, 0.1, 50)), list(np.linspace(0.8, 0.05, 50)))
        t = rec._times(4000, 0.02)
        for k in range(6):
            rec._scalars(f"ep/signals/s{k}", np.sin(np.arange(4000) / (k + 5.0)), t)
    return d


# --------------------------------------------------------------------------------------------------- helpers
def _hex_addr(h: str) -> str:
    """An address of /proc/net/tcp{,6}: 32-bit words in host (little-endian) order."""
    raw = b"".join(bytes.fromhex(h[i : i + 8])[::-1] for i in range(0, len(h), 8))
    return socket.inet_ntop(socket.AF_INET if len(raw) == 4 else socket.AF_INET6, raw)


def _listening(port: int) -> set[str]:
    """The local addresses that something listens on at TCP `port` (IPv4 and IPv6)."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not Path(table).exists():
            continue
        for line in Path(table).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            addr, p = local.rsplit(":", 1)
            if state == "0A" and int(p, 16) == port:  # 0A: LISTEN
                found.add(_hex_addr(addr))
    return found


def _alive(pid: int) -> bool:
    """Whether `pid` runs (a zombie, dead but not yet reaped by init, does not)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError):
        return False


def _descendants(pid: int) -> list[int]:
    """Every process below `pid` (children, theirs, ...), from /proc."""
    parents = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            parents[int(stat.parent.name)] = int(stat.read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            pass
    out, todo = [], [pid]
    while todo:
        parent = todo.pop()
        kids = [c for c, p in parents.items() if p == parent]
        out += kids
        todo += kids
    return out


def _kill_all(pids: list[int]) -> None:
    for pid in pids:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)


def _serving(cmd: list[str], web_host: str, web: int, grpc: int) -> tuple[subprocess.Popen, str]:
    """`conftest.serving` that also waits for the gRPC port to listen; the process and its URL."""
    p, lines = serving(cmd, web_host, web, ready=lambda: bool(_listening(grpc)) if LINUX else True)
    return p, lines[1].split()[1]


# ----------------------------------------------------------------------------------------- the bound address
@needs_proc
def test_view_listens_on_loopback_only_by_default(run_dir):
    web, grpc = free_port(), free_port()
    p, url = _serving(view_command(run_dir, web, grpc), "127.0.0.1", web, grpc)
    try:
        assert _listening(web) == {"127.0.0.1"} and _listening(grpc) == {"127.0.0.1"}
        assert url.startswith(f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}"), url
    finally:
        stop(p)


@needs_proc
def test_bind_chooses_the_address_and_the_urls_name_it(run_dir):
    web, grpc = free_port(), free_port()
    p, url = _serving(view_command(run_dir, web, grpc, "--bind", "127.0.0.2"), "127.0.0.2", web, grpc)
    try:
        assert _listening(web) == {"127.0.0.2"} and _listening(grpc) == {"127.0.0.2"}
        assert url.startswith(f"http://127.0.0.2:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.2%3A{grpc}"), url
        with pytest.raises(OSError):  # not on another address of this host
            urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=2)
        # the viewer's page (its origin) may read the gRPC port: a CORS preflight from it is allowed
        req = urllib.request.Request(
            f"http://127.0.0.2:{grpc}/rerun.sdk_comms.v1alpha1.MessageProxyService/ReadMessages",
            method="OPTIONS",
            headers={"Origin": f"http://127.0.0.2:{web}", "Access-Control-Request-Method": "POST"},
        )
        allowed = urllib.request.urlopen(req, timeout=5).headers.get("access-control-allow-origin")
        assert allowed == f"http://127.0.0.2:{web}"
    finally:
        stop(p)


@pytest.mark.parametrize(
    "addr, says",
    [
        ("nope", "must be an IP address"),
        ("localhost", "must be an IP address"),
        ("300.1.2.3", "must be an IP address"),
        ("192.0.2.1", "not an address of this machine"),  # TEST-NET-1: never this host's
    ],
)
def test_a_bad_bind_exits_2_naming_it(run_dir, capsys, addr, says):
    assert main(["view", str(run_dir), "--bind", addr, "--port", str(free_port()), "--seconds", "1"]) == 2
    err = capsys.readouterr().err
    assert "--bind" in err and says in err and "Traceback" not in err, err


def test_the_port_check_looks_at_the_bound_address():
    with socket.socket() as busy:
        busy.bind(("127.0.0.2", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(ValueError, match=f"port {port} is already in use"):
            check_port_free(port, what="--port", host="127.0.0.2")
        check_port_free(port, what="--port", host="127.0.0.1")  # another address: free there
    with socket.socket() as every:  # a listener on every interface takes the port on each address
        every.bind(("0.0.0.0", 0))
        every.listen()
        port = every.getsockname()[1]
        with pytest.raises(ValueError, match="already in use"):
            check_port_free(port, what="--grpc-port", host="127.0.0.1")


# ------------------------------------------------------------------------------------- kill -9 of `wmr view`
def _killed_leaves_nothing(p: subprocess.Popen, web: int, grpc: int) -> None:
    below: list[int] = []
    try:
        below = _descendants(p.pid)
        assert below and all(_alive(pid) for pid in below), below
        p.kill()  # SIGKILL: no handler of `wmr view` runs
        p.communicate(timeout=30)
        assert wait_for(lambda: not any(_alive(pid) for pid in below), 5), (
            f"processes outlived the killed `wmr view`: {[pid for pid in below if _alive(pid)]}"
        )
    finally:  # whatever failed, this test leaves no process of its own behind
        p.kill()
        _kill_all(below)
    assert wait_for(lambda: not _listening(web) and not _listening(grpc), 5), "the ports are still held"
    check_port_free(web, what="--port", host="127.0.0.1")
    check_port_free(grpc, what="--grpc-port", host="127.0.0.1")


@needs_proc
def test_a_killed_view_takes_its_server_along(run_dir):
    web, grpc = free_port(), free_port()
    p, _ = _serving(view_command(run_dir, web, grpc), "127.0.0.1", web, grpc)
    _killed_leaves_nothing(p, web, grpc)


WITHOUT_PRCTL = """
import sys, time
from pathlib import Path
from wmr_sim.io import recording
recording._pdeathsig = lambda: None  # as where prctl is not to be had: the watchdog must do it
url, _, server = recording.serve_web(Path(sys.argv[1]), web_port=int(sys.argv[2]), grpc_port=int(sys.argv[3]))
assert server.watchdog is not None
print("serving", flush=True)
print("open", url, flush=True)
time.sleep(120)
"""


@pytest.mark.slow
@needs_proc
def test_without_prctl_the_watchdog_stops_the_server(run_dir):
    web, grpc = free_port(), free_port()
    cmd = [sys.executable, "-c", WITHOUT_PRCTL, str(run_dir / RECORDING_FILE), str(web), str(grpc)]
    p, _ = _serving(cmd, "127.0.0.1", web, grpc)
    _killed_leaves_nothing(p, web, grpc)  # the server and the watchdog both


def test_the_server_dies_with_its_parent_by_prctl_on_linux():
    if not sys.platform.startswith("linux"):
        pytest.skip("PR_SET_PDEATHSIG is Linux's")
    assert recording._pdeathsig() is not None
    exe, direct = recording.rerun_binary()
    assert direct and Path(exe).name.startswith("rerun"), exe  # the binary itself, not the Python wrapper


# ------------------------------------------------------------------------------------ a recording cut short
def test_a_recording_cut_in_half_is_refused_unless_allowed(run_dir, tmp_path, capsys):
    full = (run_dir / RECORDING_FILE).read_bytes()
    half = tmp_path / "half.rrd"
    half.write_bytes(full[: len(full) // 2])
    assert check_recording(run_dir / RECORDING_FILE) is None  # the complete one passes
    assert main(["view", str(half), "--port", str(free_port()), "--seconds", "0.5"]) == 2
    err = capsys.readouterr().err
    assert "truncated or damaged" in err and "--allow-damaged" in err and "Traceback" not in err, err
    web, grpc = free_port(), free_port()
    args = ["view", str(half), "--port", str(web), "--grpc-port", str(grpc), "--seconds", "0.5", "--allow-damaged"]
    assert main(args) == 0
    out, err = capsys.readouterr()
    assert "warning" in err and "truncated or damaged" in err and f"open http://127.0.0.1:{web}/" in out, err


@pytest.mark.parametrize("keep", [4, 8, 12, 16, 32, 100, 1000, -100, -9, -2, -1])
def test_a_recording_cut_at_any_length_is_found_out(run_dir, tmp_path, keep):
    """`rerun rrd verify` passes a file cut to its header, or within its footer: the footer check does not."""
    full = (run_dir / RECORDING_FILE).read_bytes()
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(full[:keep])
    assert check_recording(cut)


def test_a_recording_damaged_inside_is_detected(run_dir, tmp_path):
    data = bytearray((run_dir / RECORDING_FILE).read_bytes())
    for i in range(len(data) // 3, len(data) // 3 + 2000):
        data[i] ^= 0x55
    bad = tmp_path / "bad.rrd"
    bad.write_bytes(bytes(data))
    assert check_recording(bad)
