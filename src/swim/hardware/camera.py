"""RGB-D cameras for real robots: the interface and frame fitting.

A :class:`Camera` gives frames at its native resolution (a RealSense: 640x480) with its own intrinsics;
:func:`fit_frame` turns them into what swim's models see: the centred square crop resized to the robot's
``image_size``, with the intrinsics moved and scaled to match (so a normalised pixel of an action deprojects
to the same 3-D point as in the native frame).

Backends: :class:`swim.hardware.replay.ReplayCamera` (recorded frames) and
:class:`swim.hardware.realsense.RealSenseCamera` (needs ``swim[realsense]``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from types import TracebackType

import cv2
import numpy as np

from swim.camera import Extrinsics, Intrinsics
from swim.hardware.robot import HardwareError


class Camera(ABC):
    """An RGB-D camera: ``connect``, then ``read() -> (rgb (H, W, 3) uint8, depth (H, W) float32 m)``."""

    @property
    @abstractmethod
    def is_connected(self) -> bool: ...

    @abstractmethod
    def connect(self) -> None: ...

    @abstractmethod
    def disconnect(self) -> None: ...

    @abstractmethod
    def intrinsics(self) -> Intrinsics:
        """Intrinsics of the frames :meth:`read` returns."""

    @abstractmethod
    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """The next frame: rgb (H, W, 3) uint8 and depth (H, W) float32 metres, aligned to the colour image."""

    def extrinsics(self) -> Extrinsics | None:
        """The camera pose the recording carries (a replay folder may), else None."""
        return None

    def __enter__(self) -> "Camera":
        self.connect()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.disconnect()


def fit_frame(rgb: np.ndarray, depth: np.ndarray, intr: Intrinsics, size: int) -> tuple[np.ndarray, np.ndarray, Intrinsics]:
    """The centred square crop of (rgb (H, W, 3), depth (H, W)) resized to (size, size), and its intrinsics.

    Colour is area-averaged; depth takes the nearest sample (averaging across an edge would invent surfaces)."""
    H, W = depth.shape
    if rgb.shape[:2] != (H, W) or (intr.height, intr.width) != (H, W):
        raise HardwareError(f"frame: rgb {rgb.shape[:2]}, depth {(H, W)} and intrinsics {intr.width}x{intr.height} disagree")
    side, r0, c0 = _square(H, W)
    depth_c = depth[r0:r0 + side, c0:c0 + side].astype(np.float32)
    cropped = Intrinsics(intr.fx, intr.fy, intr.cx - c0, intr.cy - r0, side, side)
    depth_s = depth_c if side == size else cv2.resize(depth_c, (size, size), interpolation=cv2.INTER_NEAREST)
    return fit_image(rgb, size), np.ascontiguousarray(depth_s), cropped if side == size else cropped.scaled(size, size)


def _square(H: int, W: int) -> tuple[int, int, int]:
    """Side, first row and first column of the centred square crop of an H x W image."""
    side = min(H, W)
    return side, (H - side) // 2, (W - side) // 2


def fit_image(rgb: np.ndarray, size: int) -> np.ndarray:
    """The centred square crop of ``rgb`` (H, W, 3) uint8 resized (area-averaged) to (size, size, 3): a goal photo
    taken with the robot's camera at full resolution becomes what the models compare with."""
    side, r0, c0 = _square(*rgb.shape[:2])
    rgb_c = np.ascontiguousarray(rgb[r0:r0 + side, c0:c0 + side])
    return rgb_c if side == size else cv2.resize(rgb_c, (size, size), interpolation=cv2.INTER_AREA)
