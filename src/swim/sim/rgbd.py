"""RGB and depth from one MuJoCo render pass (half the cost of rendering each separately).

Uses MuJoCo's low-level API: one offscreen GL context (EGL/OSMesa, as chosen by ``MUJOCO_GL`` through
:mod:`swim.sim.rendering`), ``mjr_render`` once, ``mjr_readPixels`` of both buffers. The (reversed-Z) OpenGL
depth buffer is turned into metres along the optical axis with the model's clip planes, with the
same projection maths as ``mujoco.Renderer``. Shadows and reflections are off (:func:`swim.sim.rendering.disable_shadows`).
"""

from __future__ import annotations

import os

import mujoco
import numpy as np

from swim.sim.rendering import RenderingError, disable_shadows


def _gl_context_class() -> type:
    """The GL context class of the backend ``MUJOCO_GL`` names, imported now: so rendering works even
    when ``mujoco`` was imported before :mod:`swim.sim` set the variable."""
    backend = os.environ.get("MUJOCO_GL", "egl").lower()
    if backend == "egl":
        from mujoco.egl import GLContext
    elif backend == "osmesa":
        from mujoco.osmesa import GLContext
    elif backend == "glfw":
        from mujoco.glfw import GLContext
    else:
        raise RenderingError(f"MUJOCO_GL={backend!r}: swim renders offscreen with 'egl' (default) or 'osmesa'")
    return GLContext


class RGBDRenderer:
    """Renders (rgb (H, W, 3) uint8, depth (H, W) float32 m) from a camera of ``model``."""

    def __init__(self, model: mujoco.MjModel, height: int, width: int) -> None:
        disable_shadows(model)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        self.model, self.height, self.width = model, int(height), int(width)
        try:
            self._gl = _gl_context_class()(width, height)
            self._gl.make_current()
            self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        except Exception as exc:  # mujoco raises plain Exceptions for GL failures
            raise RenderingError(
                f"cannot create an offscreen OpenGL context with MUJOCO_GL={os.environ.get('MUJOCO_GL')} ({exc}). "
                "Import swim.sim before mujoco, install Mesa's EGL (apt-get install -y libegl1 libegl-mesa0) "
                "or use OSMesa (apt-get install -y libosmesa6 and set MUJOCO_GL=osmesa)."
            ) from exc
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        # reversed-Z depth read back as 0 at the far plane (as mujoco.Renderer sets it up)
        self._ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._scene = mujoco.MjvScene(model, maxgeom=max(1000, 2 * model.ngeom))
        self._option = mujoco.MjvOption()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._rgb = np.zeros((self.height, self.width, 3), dtype=np.uint8)
        self._depth = np.zeros((self.height, self.width), dtype=np.float32)

    def render(self, data: mujoco.MjData, camera_id: int) -> tuple[np.ndarray, np.ndarray]:
        """(rgb (H, W, 3) uint8, depth (H, W) float32 metres along the optical axis), new arrays."""
        self._gl.make_current()
        self._cam.fixedcamid = int(camera_id)
        mujoco.mjv_updateScene(self.model, data, self._option, None, self._cam, mujoco.mjtCatBit.mjCAT_ALL, self._scene)
        mujoco.mjr_render(self._rect, self._scene, self._ctx)
        mujoco.mjr_readPixels(self._rgb, self._depth, self._rect, self._ctx)
        # OpenGL's origin is bottom-left; images are top-down
        rgb = np.flipud(self._rgb).copy()
        z = np.flipud(self._depth).astype(np.float64)
        return rgb, self._metric_depth(z)

    def segment(self, data: mujoco.MjData, camera_id: int) -> np.ndarray:
        """(H, W) int64: the geom id seen at each pixel, -1 where no geom is (one segmentation render pass)."""
        self._gl.make_current()
        self._cam.fixedcamid = int(camera_id)
        mujoco.mjv_updateScene(self.model, data, self._option, None, self._cam, mujoco.mjtCatBit.mjCAT_ALL, self._scene)
        flags = (mujoco.mjtRndFlag.mjRND_SEGMENT, mujoco.mjtRndFlag.mjRND_IDCOLOR)
        for f in flags:
            self._scene.flags[f] = 1
        try:
            mujoco.mjr_render(self._rect, self._scene, self._ctx)
            seg = np.zeros((self.height, self.width, 3), dtype=np.uint8)
            mujoco.mjr_readPixels(seg, None, self._rect, self._ctx)
        finally:
            for f in flags:
                self._scene.flags[f] = 0
        ids = np.flipud(seg).astype(np.int64)
        index = ids[..., 0] + ids[..., 1] * 256 + ids[..., 2] * 65536 - 1  # scene geom index, -1 = background
        geom_of = np.array([g.objid if g.objtype == mujoco.mjtObj.mjOBJ_GEOM else -1
                            for g in self._scene.geoms[: self._scene.ngeom]] + [-1], dtype=np.int64)
        return geom_of[np.where((index >= 0) & (index < self._scene.ngeom), index, -1)]

    def _metric_depth(self, z: np.ndarray) -> np.ndarray:
        """Reversed-Z window depth (H, W) -> metres, inverting MuJoCo's perspective projection."""
        extent = self.model.stat.extent
        far = np.float32(self.model.vis.map.zfar * extent)
        near = np.float32(self.model.vis.map.znear * extent)
        c = -(far + near) / (far - near)
        d = -(np.float32(2) * far * near) / (far - near)
        c = np.float32(-0.5) * c - np.float32(0.5)
        d = np.float32(-0.5) * d
        return (float(d) / (z + float(c))).astype(np.float32)

    def close(self) -> None:
        if getattr(self, "_gl", None) is not None:
            self._ctx.free()
            self._gl.free()
            self._gl = None
