"""Recorded RGB-D frames: :class:`ReplayCamera` plays them, :func:`write_frames` writes them.

A recorded frame folder (format ``swim.rgbd_frames``, version 1)::

    camera.json          {"format": "swim.rgbd_frames", "version": 1, "intrinsics": [fx, fy, cx, cy, W, H],
                          "depth_unit": 0.001, "frames": N, "extrinsics": [[4x4]] (optional: T_base_cam)}
    rgb_000000.png       (H, W, 3) 8-bit colour
    depth_000000.png     (H, W) 16-bit depth in ``depth_unit`` metres (RealSense's z16 convention; 0 = unknown)

A RealSense ``.bag`` recording plays through :class:`swim.hardware.realsense.RealSenseCamera` (needs ``swim[realsense]``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Iterable

import cv2
import numpy as np

from swim.camera import Extrinsics, Intrinsics
from swim.atomic import atomic_write_bytes, atomic_write_text
from swim.data.npz import read_format_file
from swim.hardware.camera import Camera
from swim.hardware.realsense import RealSenseCamera
from swim.hardware.robot import HardwareError, NotConnectedError

FORMAT = "swim.rgbd_frames"
VERSION = 1
DEPTH_UNIT = 0.001  # m per depth count


def write_frames(folder: str | Path, frames: Iterable[tuple[np.ndarray, np.ndarray]], intrinsics: Intrinsics,
                 extrinsics: Extrinsics | None = None, depth_unit: float = DEPTH_UNIT) -> Path:
    """Write (rgb, depth) frames as a ``swim.rgbd_frames`` folder (module docstring); returns the folder."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    n = 0
    for n, (rgb, depth) in enumerate(frames, start=1):
        rgb, depth = np.asarray(rgb), np.asarray(depth, dtype=np.float64)
        if rgb.dtype != np.uint8 or rgb.shape != (intrinsics.height, intrinsics.width, 3) or depth.shape != rgb.shape[:2]:
            raise HardwareError(f"frame {n - 1}: rgb {rgb.shape} {rgb.dtype} / depth {depth.shape} do not match the "
                                f"{intrinsics.width}x{intrinsics.height} intrinsics")
        counts = np.clip(np.round(np.nan_to_num(depth, nan=0.0, posinf=0.0) / depth_unit), 0, 65535).astype(np.uint16)
        for name, image in ((f"rgb_{n - 1:06d}.png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)), (f"depth_{n - 1:06d}.png", counts)):
            ok, png = cv2.imencode(".png", image)
            if not ok:
                raise HardwareError(f"{folder / name}: cannot encode the image")
            atomic_write_bytes(folder / name, png.tobytes())
    meta = {"format": FORMAT, "version": VERSION, "intrinsics": intrinsics.to_array().tolist(), "depth_unit": depth_unit,
            "frames": n}
    if extrinsics is not None:
        meta["extrinsics"] = extrinsics.T_base_cam.tolist()
    atomic_write_text(folder / "camera.json", json.dumps(meta, indent=1))
    return folder


class ReplayCamera(Camera):
    """Plays a ``swim.rgbd_frames`` folder (or, through ``swim[realsense]``, a RealSense ``.bag``) frame by frame.

    After the last frame it keeps giving the last one (``loop=False``) or starts again (``loop=True``)."""

    def __init__(self, path: str | Path, loop: bool = False) -> None:
        self.path, self.loop = Path(path), bool(loop)
        self._meta: dict | None = None
        self._bag = None
        self._next = 0

    @property
    def is_connected(self) -> bool:
        return self._meta is not None or self._bag is not None

    def connect(self) -> None:
        if self.path.suffix == ".bag":
            self._bag = RealSenseCamera(bag=str(self.path))
            self._bag.connect()
            return
        meta_path = self.path / "camera.json"
        if not meta_path.is_file():
            raise HardwareError(f"--frames {self.path}: no camera.json; expected a folder of RGB-D frames "
                                f"(format {FORMAT}: `swim robot frames --out DIR` records one) or a RealSense .bag file")
        meta = read_format_file(meta_path, FORMAT, VERSION)
        if int(meta.get("frames", 0)) < 1:
            raise HardwareError(f"{self.path}: holds no frames")
        self._meta, self._next = meta, 0

    def disconnect(self) -> None:
        if self._bag is not None:
            self._bag.disconnect()
        self._meta, self._bag = None, None

    def _require(self) -> dict:
        if self._meta is None:
            raise NotConnectedError(f"replay camera {self.path}: call connect() first")
        return self._meta

    def intrinsics(self) -> Intrinsics:
        if self._bag is not None:
            return self._bag.intrinsics()
        return Intrinsics.from_array(np.asarray(self._require()["intrinsics"]))

    def extrinsics(self) -> Extrinsics | None:
        if self._bag is not None:
            return None
        T = self._require().get("extrinsics")
        return None if T is None else Extrinsics(np.asarray(T, dtype=np.float64))

    @property
    def frames(self) -> int:
        return int(self._require()["frames"])

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        if self._bag is not None:
            return self._bag.read()
        meta = self._require()
        i = self._next % self.frames if self.loop else min(self._next, self.frames - 1)
        self._next += 1
        bgr = cv2.imread(str(self.path / f"rgb_{i:06d}.png"), cv2.IMREAD_COLOR)
        counts = cv2.imread(str(self.path / f"depth_{i:06d}.png"), cv2.IMREAD_UNCHANGED)
        if bgr is None or counts is None:
            raise HardwareError(f"{self.path}: frame {i} is missing or unreadable (rgb_{i:06d}.png, depth_{i:06d}.png)")
        depth = (counts.astype(np.float64) * float(meta.get("depth_unit", DEPTH_UNIT))).astype(np.float32)
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), depth
