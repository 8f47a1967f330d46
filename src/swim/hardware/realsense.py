"""Intel RealSense cameras through ``pyrealsense2`` (``pip install 'swim[realsense]'``), live or from a ``.bag``. UNTESTED ON HARDWARE.

Written against pyrealsense2's documented API (``pipeline``, ``config.enable_device`` /
``enable_device_from_file`` / ``enable_stream``, ``align(stream.color)``, ``first_depth_sensor().get_depth_scale()``,
``video_stream_profile.get_intrinsics()``) and tested only with a recording stand-in module.

Depth is aligned to the colour image; intrinsics come from the device's colour stream. librealsense puts
integer pixel coordinates at pixel centres, swim at pixel corners (:mod:`swim.camera`), so ``cx = ppx + 0.5``,
``cy = ppy + 0.5``. Depth counts times the device's depth scale are metres; 0 means no reading.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from swim.camera import Intrinsics
from swim.hardware.camera import Camera
from swim.hardware.robot import HardwareError, NotConnectedError, require


class RealSenseCamera(Camera):
    """A RealSense D4xx (``serial`` "" = the first found) at ``width`` x ``height`` and ``fps``, or a ``bag`` recording."""

    def __init__(self, serial: str = "", width: int = 640, height: int = 480, fps: int = 30, bag: str | None = None) -> None:
        self.serial, self.width, self.height, self.fps, self.bag = serial, int(width), int(height), int(fps), bag
        self._pipeline: Any = None
        self._align: Any = None
        self._scale = 0.001
        self._intr: Intrinsics | None = None

    @property
    def is_connected(self) -> bool:
        return self._pipeline is not None

    def connect(self) -> None:
        if self._pipeline is not None:
            return
        rs = require("pyrealsense2", "realsense", "a RealSense camera (--camera realsense, or a .bag replay)")
        pipeline, config = rs.pipeline(), rs.config()
        if self.bag:
            config.enable_device_from_file(self.bag, repeat_playback=False)
            config.enable_stream(rs.stream.depth)
            config.enable_stream(rs.stream.color, rs.format.rgb8)
        else:
            if self.serial:
                config.enable_device(self.serial)
            config.enable_stream(rs.stream.depth, self.width, self.height, rs.format.z16, self.fps)
            config.enable_stream(rs.stream.color, self.width, self.height, rs.format.rgb8, self.fps)
        try:
            profile = pipeline.start(config)
        except RuntimeError as exc:
            raise HardwareError(f"RealSense: cannot start the camera ({exc}); is it plugged into USB 3 and free?") from exc
        if self.bag:
            profile.get_device().as_playback().set_real_time(False)
        self._scale = float(profile.get_device().first_depth_sensor().get_depth_scale())
        i = profile.get_stream(rs.stream.color).as_video_stream_profile().get_intrinsics()
        self._intr = Intrinsics(float(i.fx), float(i.fy), float(i.ppx) + 0.5, float(i.ppy) + 0.5, int(i.width), int(i.height))
        self._pipeline, self._align = pipeline, rs.align(rs.stream.color)

    def disconnect(self) -> None:
        if self._pipeline is not None:
            self._pipeline.stop()
        self._pipeline = self._align = None

    def intrinsics(self) -> Intrinsics:
        if self._intr is None:
            raise NotConnectedError("RealSense camera: call connect() first")
        return self._intr

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        if self._pipeline is None:
            raise NotConnectedError("RealSense camera: call connect() first")
        frames = self._align.process(self._pipeline.wait_for_frames())
        color, depth = frames.get_color_frame(), frames.get_depth_frame()
        if not color or not depth:
            raise HardwareError("RealSense: a frame without colour or depth (end of the .bag?)")
        rgb = np.ascontiguousarray(np.asanyarray(color.get_data()), dtype=np.uint8)
        d = (np.asanyarray(depth.get_data()).astype(np.float64) * self._scale).astype(np.float32)
        return rgb, d
