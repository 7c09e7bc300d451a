"""`wmr view` in a browser: headless Chromium (Debian's package, driven by playwright, WebGL through the
SwiftShader software rasteriser) opens the served Rerun web viewer, and a screenshot must show the recording —
the robot's driven trajectory (red, rgb 220 60 60) in the 3D view and the time-series panels — not a blank,
loading or welcome page. The viewer's ~43 MB bundle takes tens of seconds to start here, so the test waits for
its canvas and then for the recording to appear, up to a deadline, instead of a fixed moment."""

from __future__ import annotations

import shutil
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import free_port, serving, stop, view_command

from wmr_sim.cli.main import main

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (.ci/run installs it when it can)"),
]
TRAJECTORY_RGB = np.array([220, 60, 60])
"""`world/trajectory/true`'s colour in the recording (wmr_sim/io/recording.py)."""


def _shows_the_recording(png: Path) -> tuple[bool, int, int]:
    from PIL import Image

    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    red = int((np.abs(img - TRAJECTORY_RGB).max(axis=2) < 30).sum())
    colours = len(np.unique(img.reshape(-1, 3) // 16, axis=0))  # plots and 3D shading: many colours
    return red > 300 and colours > 100, red, colours


def test_the_served_viewer_shows_the_recording(tmp_path):
    playwright = pytest.importorskip("playwright.sync_api")
    run = tmp_path / "r"
    assert main(["train", "--plant", "nominal", "--cycles", "2", "--out", str(run), "--quiet"]) == 0
    web, grpc = free_port(), free_port()
    server, lines = serving(view_command(run, web, grpc, seconds=300), "127.0.0.1", web)
    shot = tmp_path / "viewer.png"
    try:
        url = lines[1].split()[1]
        with playwright.sync_playwright() as pw:
            browser = pw.chromium.launch(
                executable_path=CHROMIUM,
                headless=True,
                args=["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox"],
            )
            page = browser.new_page(viewport={"width": 960, "height": 600})  # fewer pixels for the software rasteriser
            page.goto(url)
            page.wait_for_selector("canvas", timeout=180_000)
            deadline, ok, red, colours = time.monotonic() + 180, False, 0, 0
            while not ok and time.monotonic() < deadline:
                time.sleep(1)
                page.screenshot(path=str(shot))
                ok, red, colours = _shows_the_recording(shot)
            browser.close()
    finally:
        stop(server, signal.SIGTERM)
    assert ok, f"the viewer did not show the recording: {red} trajectory pixels, {colours} colours ({shot})"
