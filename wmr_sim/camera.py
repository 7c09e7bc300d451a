"""A chase camera on the MuJoCo plant: offscreen frames (MuJoCo's renderer; headless with ``MUJOCO_GL=egl``,
which `import wmr_sim` sets when there is no display) and, where a display exists, MuJoCo's passive viewer.

Nothing here runs unless asked for: a plant without a camera renders nothing and costs nothing.
"""

from __future__ import annotations

import mujoco
import numpy as np

DISTANCE = 3.0
"""Camera distance from the chassis [m]."""
ELEVATION = -25.0
"""Camera elevation [deg] (negative: looking down)."""
AZIMUTH = 200.0
"""Camera azimuth [deg] in the world frame (180: behind a robot heading along +x)."""


class ChaseCamera:
    """Follows the chassis of `plant` (a `wmr_sim.plant.Plant`) from behind and above.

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
