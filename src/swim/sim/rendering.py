"""Offscreen MuJoCo rendering: EGL by default, OSMesa as fallback, shadows off.

Import this module before ``mujoco`` is first imported anywhere, so ``MUJOCO_GL`` takes effect.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from swim.errors import SwimError


class RenderingError(SwimError, RuntimeError):
    """No offscreen OpenGL context could be made."""


def disable_shadows(model: mujoco.MjModel) -> None:
    """Shadows off (10-100x faster software rendering) and no reflections."""
    model.vis.quality.shadowsize = 0
    for i in range(model.nlight):
        model.light_castshadow[i] = 0
    model.mat_reflectance[:] = 0


class Renderer:
    """RGB, depth (m along the optical axis) and segmentation from one MuJoCo camera."""

    def __init__(self, model: mujoco.MjModel, height: int, width: int) -> None:
        disable_shadows(model)
        if model.vis.global_.offwidth < width or model.vis.global_.offheight < height:
            model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
            model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        try:
            self._r = mujoco.Renderer(model, height, width)
        except Exception as exc:  # mujoco raises plain Exceptions for GL failures
            raise RenderingError(
                f"cannot create an offscreen OpenGL context with MUJOCO_GL={os.environ.get('MUJOCO_GL')} ({exc}). "
                "Install Mesa's EGL (apt-get install -y libegl1 libegl-mesa0) or use OSMesa "
                "(apt-get install -y libosmesa6 and set MUJOCO_GL=osmesa)."
            ) from exc
        self.height, self.width = height, width

    def rgb(self, data: mujoco.MjData, camera: str | int) -> np.ndarray:
        """(H, W, 3) uint8."""
        self._r.update_scene(data, camera)
        return self._r.render().copy()

    def depth(self, data: mujoco.MjData, camera: str | int) -> np.ndarray:
        """(H, W) float32 metres along the optical axis."""
        self._r.enable_depth_rendering()
        try:
            self._r.update_scene(data, camera)
            return self._r.render().astype(np.float32)
        finally:
            self._r.disable_depth_rendering()

    def segmentation(self, data: mujoco.MjData, camera: str | int) -> np.ndarray:
        """(H, W, 2) int32: (object id, object type) per pixel, -1 for background."""
        self._r.enable_segmentation_rendering()
        try:
            self._r.update_scene(data, camera)
            return self._r.render().copy()
        finally:
            self._r.disable_segmentation_rendering()

    def close(self) -> None:
        self._r.close()
