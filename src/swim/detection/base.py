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

from swim.errors import SwimError, reason


#: how far past the image's edge (normalised) a box coordinate may lie: float rounding, clipped away
EDGE = 1e-6


class DetectionError(SwimError, ValueError):
    """An image or a name a detector cannot take, or weights it cannot load; the message says the fix."""


@dataclass(frozen=True)
class Detections:
    """``boxes`` (K, 4) float64 normalised (u0, v0, u1, v1), ``scores`` (K,) in 0..1, ``names`` (K,): one per name asked.

    Refused with a :class:`DetectionError`: counts that differ, NaN or inf, an empty box (u1 <= u0 or v1 <= v0) and
    a box outside the image's 0..1 (pixel coordinates, say); a detector clips its boxes to the image itself."""

    boxes: np.ndarray
    scores: np.ndarray
    names: tuple[str, ...]

    def __post_init__(self) -> None:
        try:
            boxes, scores = np.asarray(self.boxes, np.float64), np.asarray(self.scores, np.float64).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise DetectionError(f"detections of {list(self.names)}: boxes and scores must be numbers "
                                 f"({reason(exc)})") from exc
        if boxes.shape == (4,):
            boxes = boxes[None]
        if boxes.ndim != 2 or boxes.shape[1] != 4:
            raise DetectionError(f"detections of {list(self.names)}: boxes of shape {boxes.shape}; expected (K, 4), "
                                 "one (u0, v0, u1, v1) per name asked")
        if not (len(boxes) == len(scores) == len(self.names)):
            raise DetectionError(f"detections: {len(boxes)} boxes, {len(scores)} scores and {len(self.names)} names; "
                                 "a detector returns one of each per name asked")
        if not (np.isfinite(boxes).all() and np.isfinite(scores).all()):
            raise DetectionError(f"detections of {list(self.names)}: a box or score is NaN or infinite; the detector's "
                                 "weights are damaged or its input was not an image")
        if len(boxes) and ((boxes[:, 2] <= boxes[:, 0]) | (boxes[:, 3] <= boxes[:, 1])).any():
            raise DetectionError(f"detections of {list(self.names)}: an empty box (u1 <= u0 or v1 <= v0) in "
                                 f"{np.round(boxes, 3).tolist()}")
        if ((boxes < -EDGE) | (boxes > 1 + EDGE)).any():
            raise DetectionError(f"detections of {list(self.names)}: a box outside the image's 0..1 in "
                                 f"{np.round(boxes, 3).tolist()}; boxes are normalised (u0, v0, u1, v1): divide pixel "
                                 "coordinates by the image's width and height, and clip a box to the image")
        if ((scores < 0) | (scores > 1)).any():
            raise DetectionError(f"detections of {list(self.names)}: scores {np.round(scores, 3).tolist()} outside "
                                 "0..1; give probabilities (a sigmoid of logits)")
        clipped = np.clip(boxes, 0.0, 1.0)  # float rounding past an edge
        if len(boxes) and ((clipped[:, 2] <= clipped[:, 0]) | (clipped[:, 3] <= clipped[:, 1])).any():
            raise DetectionError(f"detections of {list(self.names)}: a box on the image's edge with nothing inside "
                                 f"it in {boxes.tolist()}")
        object.__setattr__(self, "boxes", clipped)
        object.__setattr__(self, "scores", scores)
        object.__setattr__(self, "names", tuple(self.names))


@runtime_checkable
class Detector(Protocol):
    """What every backend provides (``input_size``: the square side it wants, 0 for any; callers may render at it).

    A backend that finds only some names may also have ``check_names(names) -> tuple[str, ...]`` refusing the others
    (:meth:`swim.detection.learned.LearnedDetector.check_names`): a robot wrapped with it asks before an episode."""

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


#: what a detector's ``detect`` returns, as the fix of an error about its answer
CONTRACT = ("a detector's detect(rgb, names) returns swim.detection.Detections: per name asked, in that order, one box "
            "(u0, v0, u1, v1) normalised to the image, 0 <= u0 < u1 <= 1, 0 <= v0 < v1 <= 1, and a score in 0..1 "
            "(docs/detection.md)")


def detector_name(detector: object) -> str:
    """How an error names a detector: its class, with its module (a plug-in's is the user's own)."""
    cls = type(detector)
    return f"{cls.__module__}.{cls.__qualname__}"


def checked_detections(detections: object, names: Sequence[str], detector: object) -> Detections:
    """``detector``'s answer to ``detect(rgb, names)``, checked where its boxes enter a robot's observations: a
    :class:`Detections` (checked anew: a look-alike object is not, and a frozen dataclass can be forced) of the names
    asked, in that order; otherwise a :class:`DetectionError` naming the detector and :data:`CONTRACT`."""
    who = f"detector {detector_name(detector)}"
    if not all(hasattr(detections, field) for field in ("boxes", "scores", "names")):
        raise DetectionError(f"{who}: returned a {type(detections).__name__}, not Detections; {CONTRACT}")
    try:
        out = Detections(detections.boxes, detections.scores, tuple(detections.names))  # type: ignore[attr-defined]
    except TypeError as exc:  # names that are not a sequence
        raise DetectionError(f"{who}: its detections' names are not a sequence ({reason(exc)}); {CONTRACT}") from exc
    except DetectionError as exc:
        raise DetectionError(f"{who}: {exc}; {CONTRACT}") from exc
    if out.names != tuple(names):
        raise DetectionError(f"{who}: returned boxes of {list(out.names)} when asked for {list(names)}; {CONTRACT}")
    return out


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Intersection over union of boxes a (..., 4) and b (..., 4), normalised (u0, v0, u1, v1) -> (...)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    iw = np.clip(np.minimum(a[..., 2], b[..., 2]) - np.maximum(a[..., 0], b[..., 0]), 0, None)
    ih = np.clip(np.minimum(a[..., 3], b[..., 3]) - np.maximum(a[..., 1], b[..., 1]), 0, None)
    inter = iw * ih
    area = lambda x: (x[..., 2] - x[..., 0]) * (x[..., 3] - x[..., 1])  # noqa: E731
    return inter / np.maximum(area(a) + area(b) - inter, 1e-12)
