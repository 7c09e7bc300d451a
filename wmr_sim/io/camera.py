"""A chase camera on the MuJoCo plant: offscreen frames (MuJoCo's renderer; headless with ``MUJOCO_GL=egl``,
which `import wmr_sim` sets when there is no display) and, where a display exists, MuJoCo's passive viewer.

Nothing here runs unless asked for: a plant without a camera renders nothing and costs nothing.
"""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np

DISTANCE = 3.0
"""Camera distance from the chassis [m]."""
ELEVATION = -25.0
"""Camera elevation [deg] (negative: looking down)."""
AZIMUTH = 200.0
"""Camera azimuth [deg] in the world frame (180: behind a robot heading along +x)."""


class ChaseCamera:
    """Follows the chassis of `plant` (a `wmr_sim.plant.mujoco_plant.Plant`) from behind and above.

    Args:
        plant: the plant to look at (its model and data are read, never written).
        width, height: frame size [pixels] (within the model's offscreen buffer, 640 × 480 by default).
    """

    def __init__(self, plant, *, width: int = 480, height: int = 360) -> None:
        for name, v, hi in (
            ("width", width, plant.model.vis.global_.offwidth),
            ("height", height, plant.model.vis.global_.offheight),
        ):
            if isinstance(v, bool) or not isinstance(v, int) or not 16 <= v <= hi:
                raise ValueError(f"camera {name} must be an integer in [16, {hi}] pixels, got {v!r}")
        self.plant = plant
        self.width, self.height = width, height
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        self.cam.trackbodyid = plant.ids.chassis
        self.cam.distance, self.cam.elevation, self.cam.azimuth = DISTANCE, ELEVATION, AZIMUTH
        self._renderer = None
        self._viewer = None

    def frame(self) -> np.ndarray:
        """The present scene as an (height, width, 3) uint8 RGB image."""
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.plant.model, self.height, self.width)
        self._renderer.update_scene(self.plant.data, camera=self.cam)
        return self._renderer.render()

    def show(self) -> None:
        """Bring MuJoCo's passive viewer window up to date (opened on first use; needs a display)."""
        if self._viewer is None:
            import mujoco.viewer

            self._viewer = mujoco.viewer.launch_passive(self.plant.model, self.plant.data)
            self._viewer.cam.type = self.cam.type
            self._viewer.cam.trackbodyid = self.cam.trackbodyid
            self._viewer.cam.distance = self.cam.distance
        self._viewer.sync()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None


VIDEO_EVERY = 2
"""Frames are taken every this many control steps by default (25 frames/s at Δ = 0.02 s)."""


class EpisodeCamera:
    """The chase camera over an episode, as the `on_step` hook of `wmr_sim.tasks.episodes`: every `every`-th control
    step a frame goes to an MP4 file (`video`, through imageio's ffmpeg; the `video` extra) and/or into the Rerun
    recording (`rerun`: JPEG images under `<prefix>/camera`, on the episode's step and sim_time timelines).

    Args:
        plant: the MuJoCo plant of the episode.
        video: an .mp4 path, or None.
        rerun: a `wmr_sim.io.recording.Recording` to stream frames into, or None.
        prefix: the episode's entity path in the recording.
        every: frame every this many steps (≥ 1).
    """

    def __init__(
        self,
        plant,
        *,
        video=None,
        rerun=None,
        prefix: str = "episode",
        every: int = VIDEO_EVERY,
        width: int = 480,
        height: int = 360,
    ) -> None:
        if isinstance(every, bool) or not isinstance(every, int) or every < 1:
            raise ValueError(f"camera frame interval must be an integer >= 1 step, got {every!r}")
        self.camera = ChaseCamera(plant, width=width, height=height)
        self.every, self.prefix, self.dt = every, prefix, plant.dt
        self.rerun = rerun if rerun is not None and rerun.enabled else None
        self.frames = 0
        self._writer = None
        self.video = None if video is None else Path(video)
        if self.video is not None:  # written beside it, moved into place whole: a finished file is never truncated
            self._partial = self.video.with_name(f".{self.video.stem}.unfinished.mp4")
            self._writer = open_video(self._partial, fps=1.0 / (plant.dt * every))

    def __call__(self, n: int) -> None:
        if n % self.every:
            return
        img = self.camera.frame()
        self.frames += 1
        if self._writer is not None:
            self._writer.append_data(img)
        if self.rerun is not None:
            self.rerun.camera_frame(self.prefix, n, n * self.dt, img)

    def close(self, finished: bool = True) -> None:
        """Close the camera; the video goes into place only when the episode `finished` (else it is dropped and a
        file already at that path stays as it was)."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            try:
                writer.close()
            finally:
                if finished:
                    os.replace(self._partial, self.video)
                else:
                    self._partial.unlink(missing_ok=True)
        self.camera.close()


def check_video_extra() -> None:
    """Refuse, before any work, a video without the `video` extra; say how to install it."""
    import importlib.util

    missing = [m for m in ("imageio", "imageio_ffmpeg") if importlib.util.find_spec(m) is None]
    if missing:
        raise ValueError(
            f"--video needs {', '.join(missing)}: install the video extra, e.g. pip install 'wmr-dhp[video]' "
            "(in a checkout: pip install -e '.[video]')"
        )


def open_video(path, *, fps: float):
    """An MP4 writer (H.264 through imageio-ffmpeg) for frames of one size."""
    import imageio.v2 as imageio

    return imageio.get_writer(str(path), fps=fps, codec="libx264", quality=7, macro_block_size=8)
