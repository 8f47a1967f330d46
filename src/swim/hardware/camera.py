"""RGB-D cameras for real robots: the interface, a replay camera over recorded frames, and frame fitting.

A :class:`Camera` gives frames at its native resolution (a RealSense: 640x480) with its own intrinsics;
:func:`fit_frame` turns them into what swim's models see: the centred square crop resized to the robot's
``image_size``, with the intrinsics moved and scaled to match (so a normalised pixel of an action deprojects
to the same 3-D point as in the native frame).

A recorded frame folder (format ``swim.rgbd_frames``, version 1), what :class:`ReplayCamera` plays and
:func:`write_frames` writes::

    camera.json          {"format": "swim.rgbd_frames", "version": 1, "intrinsics": [fx, fy, cx, cy, W, H],
                          "depth_unit": 0.001, "frames": N, "extrinsics": [[4x4]] (optional: T_base_cam)}
    rgb_000000.png       (H, W, 3) 8-bit colour
    depth_000000.png     (H, W) 16-bit depth in ``depth_unit`` metres (RealSense's z16 convention; 0 = unknown)

A RealSense ``.bag`` recording plays through :class:`swim.hardware.realsense.RealSenseCamera` (needs ``swim[realsense]``).
"""

from __future__ import annotations

import json
from abc import ABC, abstractmethod
from pathlib import Path
from types import TracebackType
from typing import Iterable

import cv2
import numpy as np

from swim.camera import Extrinsics, Intrinsics
from swim.atomic import atomic_write_bytes, atomic_write_text
from swim.data.npz import read_format_file
from swim.hardware.robot import HardwareError, NotConnectedError

FORMAT = "swim.rgbd_frames"
VERSION = 1
DEPTH_UNIT = 0.001  # m per depth count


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
            from swim.hardware.realsense import RealSenseCamera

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
