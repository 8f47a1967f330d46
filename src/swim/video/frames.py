"""EPIC-KITCHENS frame folders: ``ROOT/PXX/rgb_frames/PXX_YY/frame_0000000001.jpg`` (1-indexed, 10 digits).

Frames are returned RGB uint8 (H, W, 3); the real release is 456x256. A missing, corrupt or truncated
JPEG raises :class:`FrameError` naming the file (OpenCV alone decodes a truncated JPEG silently into a
grey-padded image, so the end-of-image marker is checked first).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Protocol, Sequence

import cv2
import numpy as np

from swim.errors import SwimError, reason

cv2.setNumThreads(1)  # extraction parallelises over processes; OpenCV's own threads only contend


class FrameError(SwimError, ValueError):
    """A frame that does not decode (the message names the file)."""


class MissingFrameError(FrameError):
    """A frame (or a whole video) that is not there."""


class FrameSource(Protocol):
    """Anything that yields the frames of one video by 1-indexed frame number."""

    video_id: str

    def read_many(self, frames: Sequence[int]) -> dict[int, np.ndarray]:
        """The given frames, each (H, W, 3) uint8 RGB, all of one size; raises FrameError naming the file."""
        ...


def frame_path(root: str | Path, video_id: str, frame: int) -> Path:
    participant = video_id.split("_")[0]
    return Path(root) / participant / "rgb_frames" / video_id / f"frame_{frame:010d}.jpg"


def decode_jpeg(data: bytes, source: str | Path) -> np.ndarray:
    """Decode JPEG bytes to (H, W, 3) uint8 RGB; raises FrameError naming ``source`` when corrupt or truncated."""
    if len(data) < 4 or data[:2] != b"\xff\xd8":
        raise FrameError(f"{source}: not a JPEG (no start-of-image marker); the frame file is corrupt, re-extract it")
    # a complete JPEG ends with the EOI marker; some writers pad a few bytes after it
    if b"\xff\xd9" not in data[-64:]:
        raise FrameError(f"{source}: truncated JPEG (no end-of-image marker); the frame file is incomplete, re-extract it")
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if img is None or img.ndim != 3:
        raise FrameError(f"{source}: corrupt JPEG (does not decode); re-extract the frame")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def read_jpeg(path: str | Path) -> np.ndarray:
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise MissingFrameError(f"{path}: missing frame") from None
    except OSError as e:
        raise FrameError(f"{path}: cannot read frame ({e.strerror})") from None
    return decode_jpeg(data, path)


def read_image(path: str | Path, flag: str = "image") -> np.ndarray:
    """An RGB image file (PNG, JPEG, ...) as (H, W, 3) uint8; any failure raises FrameError naming ``flag`` and the file."""
    from PIL import Image

    path = Path(path)
    if not path.is_file():
        raise MissingFrameError(f"{flag} {path}: no such image file")
    try:
        with Image.open(path) as img:
            return np.asarray(img.convert("RGB"), dtype=np.uint8)
    except Exception as exc:  # PIL raises OSError, ValueError, SyntaxError, DecompressionBombError, ... for bad files
        raise FrameError(f"{flag} {path}: cannot read the image ({reason(exc)}); give a PNG or JPEG") from exc


class FrameFolder:
    """The JPEG frames of one EPIC video."""

    def __init__(self, root: str | Path, video_id: str) -> None:
        self.root = Path(root)
        self.video_id = video_id
        self.dir = frame_path(root, video_id, 1).parent

    def exists(self) -> bool:
        return self.dir.is_dir()

    def path(self, frame: int) -> Path:
        return frame_path(self.root, self.video_id, frame)

    def read(self, frame: int) -> np.ndarray:
        if frame < 1:
            raise MissingFrameError(f"{self.dir}: frame number {frame}; EPIC frames are 1-indexed")
        return read_jpeg(self.path(frame))

    def read_many(self, frames: Sequence[int]) -> dict[int, np.ndarray]:
        out = {f: self.read(f) for f in frames}
        check_same_size(out, self.path)
        return out

    def read_range(self, start: int, stop: int) -> list[np.ndarray]:
        got = self.read_many(range(start, stop + 1))
        return [got[f] for f in range(start, stop + 1)]


def check_same_size(frames: dict[int, np.ndarray], where: "Callable[[int], object]") -> None:
    """All frames of one video must share one size (a frame of another size is a mixed-up folder)."""
    shape = None
    first = None
    for f, img in sorted(frames.items()):
        if shape is None:
            shape, first = img.shape, f
        elif img.shape != shape:
            raise FrameError(f"{where(f)}: size {img.shape[1]}x{img.shape[0]} differs from frame {first} ({shape[1]}x{shape[0]})")
