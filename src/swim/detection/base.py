"""The one interface of every detector: an RGB image and object names in, boxes, scores and names out.

A :class:`Detector` has ``detect(rgb, names) -> Detections``: ``rgb`` (H, W, 3) uint8 at any size (a camera's full
frame, 640x480 on a real robot), ``names`` the objects to find as a person names them (``("drawer unit",)``,
``("carrot", "eggplant")``). It returns one box per name, in the order asked, each with the detector's score for it
(0..1). Boxes are normalised (u0, v0, u1, v1): u along the image's width, v along its height, 0..1. A detector
sees the pixels and nothing else. Backends: :mod:`swim.detection.learned` (a detector learned from labelled
simulator renders, the simulator's default) and :mod:`swim.detection.open_vocab` (OWLv2 or Grounding DINO from
local weights, for real robots).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence, runtime_checkable

import numpy as np

from swim.errors import SwimError


class DetectionError(SwimError, ValueError):
    """An image or a name a detector cannot take, or weights it cannot load; the message says the fix."""


@dataclass(frozen=True)
class Detections:
    """``boxes`` (K, 4) float64 normalised (u0, v0, u1, v1), ``scores`` (K,) in 0..1, ``names`` (K,): one per name asked."""

    boxes: np.ndarray
    scores: np.ndarray
    names: tuple[str, ...]

    def __post_init__(self) -> None:
        boxes = np.asarray(self.boxes, np.float64).reshape(-1, 4)
        scores = np.asarray(self.scores, np.float64).reshape(-1)
        if not (len(boxes) == len(scores) == len(self.names)):
            raise DetectionError(f"detections: {len(boxes)} boxes, {len(scores)} scores and {len(self.names)} names; "
                                 "a detector returns one of each per name asked")
        if not (np.isfinite(boxes).all() and np.isfinite(scores).all()):
            raise DetectionError(f"detections of {list(self.names)}: a box or score is NaN or infinite; the detector's "
                                 "weights are damaged or its input was not an image")
        if len(boxes) and ((boxes[:, 2] <= boxes[:, 0]) | (boxes[:, 3] <= boxes[:, 1])).any():
            raise DetectionError(f"detections of {list(self.names)}: an empty box (u1 <= u0 or v1 <= v0) in "
                                 f"{np.round(boxes, 3).tolist()}")
        object.__setattr__(self, "boxes", np.clip(boxes, 0.0, 1.0))
        object.__setattr__(self, "scores", scores)
        object.__setattr__(self, "names", tuple(self.names))


@runtime_checkable
class Detector(Protocol):
    """What every backend provides (``input_size``: the square side it wants, 0 for any; callers may render at it)."""

    input_size: int

    def detect(self, rgb: np.ndarray, names: Sequence[str]) -> Detections:
        """One box per name in ``rgb`` (H, W, 3) uint8."""
        ...


def check_image(rgb: np.ndarray, what: str = "detector input") -> np.ndarray:
    """``rgb`` as an (H, W, 3) uint8 array, or a :class:`DetectionError` saying what it was instead."""
    arr = np.asarray(rgb)
    if arr.ndim != 3 or arr.shape[-1] != 3 or arr.shape[0] < 8 or arr.shape[1] < 8:
        raise DetectionError(f"{what}: shape {arr.shape}; expected an (H, W, 3) RGB image of at least 8x8 pixels")
    if arr.dtype != np.uint8:
        if not np.issubdtype(arr.dtype, np.number) or not np.isfinite(arr).all():
            raise DetectionError(f"{what}: dtype {arr.dtype} with NaN or infinite values; expected uint8 RGB")
        raise DetectionError(f"{what}: dtype {arr.dtype}; expected uint8 RGB (0..255): convert with "
                             "(np.clip(x, 0, 1) * 255).astype(np.uint8) for float images in 0..1")
    return arr


def check_names(names: Sequence[str]) -> tuple[str, ...]:
    """The object names as a tuple of non-empty strings, or a :class:`DetectionError`."""
    if isinstance(names, str):
        names = (names,)
    out = tuple(names)
    if not out or not all(isinstance(n, str) and n.strip() for n in out):
        raise DetectionError(f"object names {list(out)!r}: give one or more non-empty names, e.g. ('drawer unit',)")
    return out


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Intersection over union of boxes a (..., 4) and b (..., 4), normalised (u0, v0, u1, v1) -> (...)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    iw = np.clip(np.minimum(a[..., 2], b[..., 2]) - np.maximum(a[..., 0], b[..., 0]), 0, None)
    ih = np.clip(np.minimum(a[..., 3], b[..., 3]) - np.maximum(a[..., 1], b[..., 1]), 0, None)
    inter = iw * ih
    area = lambda x: (x[..., 2] - x[..., 0]) * (x[..., 3] - x[..., 1])  # noqa: E731
    return inter / np.maximum(area(a) + area(b) - inter, 1e-12)
