"""Shared test helpers: a deadbeat velocity loop on the nominal model, a free TCP port, the drive keys a
comparison must hold, a fresh interpreter's output, a served `wmr view` (import with `from conftest import ...`)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Callable
from pathlib import Path

import pytest

from wmr_sim.params import TABLE1
from wmr_sim.tasks.rows import DRIVE_EXPERIMENTS, DRIVE_METRICS


class Deadbeat:
    """Inverts the nominal model (Table 1, eq. (7)) over one Δ: the torques that take (v, ω) to R_d in one step,

    M11 (v_d − v)/Δ − m_c d ω² = (τ_l + τ_r)/r,   M22 (ω_d − ω)/Δ + m_c d ω v = b (τ_r − τ_l)/r,

    clipped to ±`limit` N m. On the nominal plant it tracks at the one-step-lag floor (R(n) ≈ R_d(n−1)).
    """

    def __init__(self, dt: float = 0.02, limit: float = 40.0) -> None:
        self.dt, self.limit = dt, limit

    def reset(self) -> None:
        pass

    def act(self, R, R_d):
        p = TABLE1
        v, w = R
        s = p.r * (p.M11 * (R_d[0] - v) / self.dt - p.mc * p.d * w * w)  # τ_l + τ_r
        d = p.r / p.b * (p.M22 * (R_d[1] - w) / self.dt + p.mc * p.d * w * v)  # τ_r − τ_l
        lim = self.limit
        return min(max(0.5 * (s - d), -lim), lim), min(max(0.5 * (s + d), -lim), lim)


def free_port() -> int:
    """A TCP port nothing listens on right now (the OS picks it)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def fresh_python(code: str, **env: str | None) -> str:
    """The output of `code` run by a fresh interpreter, its environment changed by `env` (None removes a variable);
    fails the test, with its stderr, when it fails."""
    full = {k: v for k, v in os.environ.items() if k not in env}
    full.update({k: v for k, v in env.items() if v is not None})
    r = subprocess.run([sys.executable, "-c", code], env=full, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return r.stdout


def wait_for(cond: Callable[[], bool], seconds: float) -> bool:
    """Whether `cond()` comes true within `seconds` (polled every 0.1 s)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.1)
    return cond()


def view_command(run: Path, web: int, grpc: int, *extra: str, seconds: float = 60) -> list[str]:
    """`wmr view RUN` on web port `web` and gRPC port `grpc` for `seconds`, in a fresh interpreter."""
    cmd = [sys.executable, "-m", "wmr_sim", "view", str(run), "--port", str(web), "--grpc-port", str(grpc)]
    return [*cmd, "--seconds", str(seconds), *extra]


def serving(
    cmd: list[str], host: str, web: int, ready: Callable[[], bool] = lambda: True
) -> tuple[subprocess.Popen, list[str]]:
    """Start `cmd` (a `wmr view`, or a script that prints as it does: a line, then "open URL") and wait until its
    web viewer answers on `host`:`web` and `ready()`; the process and its two lines. One that does not serve in
    30 s is stopped and fails the test."""
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines = [p.stdout.readline() for _ in range(2)]

    def answers() -> bool:
        try:
            urllib.request.urlopen(f"http://{host}:{web}/", timeout=2).read()
        except OSError:
            return False
        return ready()

    if not lines[1].startswith("open ") or not wait_for(answers, 30):
        stop(p)
        raise AssertionError(f"`wmr view` did not serve: {lines}")
    return p, lines


def stop(p: subprocess.Popen, sig: int = signal.SIGINT) -> tuple[str, str]:
    """Stop a `serving` process by `sig` (Ctrl-C's; killed if it does not end in 30 s); its remaining output."""
    if p.poll() is None:
        p.send_signal(sig)
    try:
        return p.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        p.kill()
        return p.communicate()


def encoder_vs_truth(plant, *, b: float, torque: float, seed: int = 3, n: int = 250) -> tuple[float, ...]:
    """A torque random walk of `n` steps (noise and speed feedback of `torque` N m; speeds stay ~1 m/s on the
    Table 1 robot at 2 N m) from the plant's reset: the largest |encoder − true| v and ω, and the largest |true| v
    and ω reached."""
    import numpy as np

    plant.reset()
    rng = np.random.default_rng(seed)
    u = np.zeros(2)
    err, speed = [], []
    for _ in range(n):
        v, w = plant.encoder_velocity()
        u = 0.9 * u + rng.normal(0.0, torque, 2) - torque * np.array([v - b * w, v + b * w])
        plant.step(u)
        truth = np.asarray(plant.true_velocity())
        err.append(np.asarray(plant.encoder_velocity()) - truth)
        speed.append(truth)
    e, sp = np.abs(err).max(axis=0), np.abs(speed).max(axis=0)
    return float(e[0]), float(e[1]), float(sp[0]), float(sp[1])


def cli(args: list[str], capsys) -> tuple[int | str | None, str, str]:
    """``wmr ARGS`` run in this process: its exit code (argparse's own errors, a SystemExit, too), stdout, stderr."""
    from wmr_sim.cli.main import main

    try:
        code = main(args)
    except SystemExit as exc:  # argparse's own errors (an unknown choice, a missing value)
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def refused_sweep(text: str, tmp_path: Path, capsys) -> tuple[str, str]:
    """A sweep file's `text` that the plan refuses: (the plan's `ConfigError` message, what ``wmr sweep --config``
    printed), the command having exited 2 and left no out folder."""
    from wmr_sim.cli.main import main
    from wmr_sim.settings import ConfigError
    from wmr_sim.studies import sweep_plan

    try:
        sweep_plan.parse(text)
    except ConfigError as exc:
        said = str(exc)
    else:
        raise AssertionError("the plan took the sweep file")
    f, out = tmp_path / "bad.toml", tmp_path / "out"
    f.write_text(text)
    assert main(["sweep", "--config", str(f), "--out", str(out), "--quiet"]) == 2
    assert not out.exists()
    return said, capsys.readouterr().err


def one_of_each(cases: list[tuple], ids: list[str] | None = None) -> list:
    """`cases` (tuples of parameters) as `pytest.param`s: the first case with each value at each position runs in the
    quick loop (``-m "not slow"``), the others are marked slow; the whole suite runs the whole product."""
    seen: set[tuple[int, str]] = set()
    out = []
    for k, case in enumerate(cases):
        new = {(i, repr(v)) for i, v in enumerate(case)} - seen
        seen |= new
        out.append(pytest.param(*case, marks=() if new else (pytest.mark.slow,), id=ids[k] if ids else None))
    return out


def quick_only(values: list, quick: tuple) -> list:
    """`values` as `pytest.param`s, those not in `quick` marked slow: a family the quick loop samples and the whole
    suite runs whole."""
    return [v if v in quick else pytest.param(v, marks=pytest.mark.slow) for v in values]


def drive_keys_missing(m: dict, pairs) -> list[str]:
    """The ``comparison.<path>.<posture>+<loop>.<metric>`` keys of `pairs` on every drive path not in `m`."""
    return [
        f"comparison.{exp}.{posture}+{loop}.{k}"
        for exp in DRIVE_EXPERIMENTS
        for posture, loop in pairs
        for k in DRIVE_METRICS
        if (k != "overshoot_m" or "right_turn" in exp)  # only paths with a corner have an overshoot
        and f"comparison.{exp}.{posture}+{loop}.{k}" not in m
    ]


LONGEST_FIRST = (
    "test_reproduce.py",
    "test_install.py",
    "test_interrupted_commands.py",
    "test_interrupts.py",
    "test_compare.py",
    "test_sweep.py",
    "test_web_viewer.py",
    "test_vnc_core.py",
    "test_seeds.py",
    "test_lq.py",
    "test_rl_baseline.py",
    "test_resume.py",
    "test_adp.py",
    "test_cli.py",
)
"""The files that take longest (``--durations``), longest first; then the other files with whole commands
(``slow``), then the rest."""


def pytest_collection_modifyitems(config, items):
    """The longest files first: the workers take one file each (pytest-xdist's loadfile, with its reordering by
    the number of tests turned off in pyproject.toml), so a long file that starts last leaves the other worker idle
    at the end. A stable sort by file: each file's own order is kept."""
    slow = {item.path.name for item in items if item.get_closest_marker("slow")}

    def rank(item):
        name = item.path.name
        return (LONGEST_FIRST.index(name), 0) if name in LONGEST_FIRST else (len(LONGEST_FIRST), name not in slow)

    items.sort(key=rank)
