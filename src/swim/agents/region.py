"""Where in the image G should look: the task's region, as a crop box for :func:`swim.affordance.propose`.

The paper (after VRB) runs G on a crop around the object a detector finds. Sources of the region:

* ``learned`` (the default) and ``open_vocab``: a detector's boxes of the task's whole objects, found from the
  camera's pixels alone (:mod:`swim.detection`: the detector learned from labelled simulator renders, or OWLv2 /
  Grounding DINO from local weights on a real robot), ``obs["detection"]`` (K, 4), put there by
  :func:`swim.hardware.detecting.with_detector`;
* ``truth``: the **privileged** stand-in's boxes of the very part the task moves, read from the simulator's
  segmentation (:func:`swim.sim.truth.detect`, ``SwimEnv(truth_boxes=True)``): an ablation, named as such in results;
* ``goal``: where the goal image differs from the current image (no simulator state: what a robot given
  a goal image can compute itself);
* ``none``: the whole image (G without a detector).

Of several boxes (K > 1: the two vegetables) G looks at the one where the goal image differs most when a goal is
given (which vegetable the goal shows lifted), else the first.

The box is grown to a square crop with context around it (G was trained on whole kitchen scenes, not on
tight object boxes) and kept inside the image.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from swim.config import Config
from swim.errors import SwimError

Box = tuple[float, float, float, float]
SOURCES = ("learned", "open_vocab", "truth", "goal", "none")
#: the sources whose boxes come from a detector that sees pixels (and needs one: :mod:`swim.agents.perception`)
DETECTORS = ("learned", "open_vocab")


class RegionError(SwimError, ValueError):
    """A region that cannot be computed (a detector region without detections)."""


@dataclass(frozen=True)
class RegionConfig(Config):
    """How G's crop is chosen."""

    source: Literal["learned", "open_vocab", "truth", "goal", "none"] = "learned"
    context: float = 1.5  # crop side = context x the region's longer side
    min_size: float = 0.3  # smallest crop side (fraction of the image side)
    threshold: int = 24  # goal: a pixel differs when a colour channel differs by more than this (of 255)
    #: where in a detector's box the crop is centred: ``object``, on the whole box (the paper's crop around the
    #: detected object); ``goal``, on the part of it where the goal image differs most from the view (of 3 x 3
    #: overlapping tiles, each half the box's width and height): which part of the object the goal shows moved
    part: Literal["object", "goal"] = "object"

    #: debug, quick and medium centre the crop on the goal's part of the object: quick, seeds 0-2 (Zen 3), SWIM 0.65 ->
    #: 0.70, the drawer 0.00 -> 0.65, the cabinet 0.57 -> 0.36 (docs/run-log.md); paper keeps the paper's whole-object crop
    PRESETS = {"debug": {"part": "goal"}, "quick": {"part": "goal"}, "paper": {}}

    def validate(self) -> None:
        self.check(self.source != "detector", "source", "'detector' was the simulator-truth stand-in and is now called "
                   "'truth' (privileged, an ablation); the default 'learned' is a detector that sees pixels only")
        self.check(self.source in SOURCES, "source", f"choose one of {', '.join(SOURCES)}")
        self.check(self.context >= 1.0, "context", "must be >= 1 (the crop holds the whole region)")
        self.check(0.0 < self.min_size <= 1.0, "min_size", "must lie in (0, 1]")
        self.check(0 <= self.threshold < 255, "threshold", "must lie in 0..254")
        self.check(self.part in ("object", "goal"), "part", "choose object or goal")

    @property
    def privileged(self) -> bool:
        """Whether the region reads simulator state (the simulator-truth stand-in)."""
        return self.source == "truth"

    @property
    def uses_boxes(self) -> bool:
        """Whether the region reads ``obs["detection"]`` (a detector's, or the stand-in's)."""
        return self.source in DETECTORS + ("truth",)

    def describe(self) -> dict[str, object]:
        """What results record about G's crop: the source, the part of its box, whether it is privileged, in words."""
        words = {"learned": "a detector learned from labelled simulator renders boxes the task's whole object from "
                            "the camera's pixels (no simulator state)",
                 "open_vocab": "an open-vocabulary detector (OWLv2 / Grounding DINO) boxes the task's whole object "
                               "from the camera's pixels (no simulator state)",
                 "truth": "simulator truth: boxes of the part the task moves, from the simulator's segmentation "
                          "(privileged, an ablation)",
                 "goal": "where the goal image differs from the view (no simulator state)",
                 "none": "the whole image (no detector)"}[self.source]
        if self.uses_boxes and self.part == "goal":
            words += ", the crop centred on the part of the box where the goal image differs most"
        return {"source": self.source, "part": self.part, "privileged": self.privileged, "what": words}


def goal_difference(rgb: np.ndarray, goal: np.ndarray, threshold: int) -> np.ndarray:
    """(H, W) bool: where ``goal`` (H, W, 3) differs from ``rgb`` by more than ``threshold`` in a channel, isolated
    pixels ignored (a pixel counts when a 4-neighbour differs too: single-pixel flicker is not a change)."""
    diff = np.abs(goal.astype(np.int16) - rgb.astype(np.int16)).max(-1) > threshold
    p = np.pad(diff, 1)
    return diff & (p[:-2, 1:-1] | p[2:, 1:-1] | p[1:-1, :-2] | p[1:-1, 2:])


def goal_region(rgb: np.ndarray, goal: np.ndarray, threshold: int) -> Box | None:
    """(u0, v0, u1, v1) bounding the pixels of :func:`goal_difference`; None when nothing differs."""
    diff = goal_difference(rgb, goal, threshold)
    rows, cols = np.nonzero(diff)
    if len(rows) == 0:
        return None
    H, W = diff.shape
    return (cols.min() / W, rows.min() / H, (cols.max() + 1) / W, (rows.max() + 1) / H)


def square_crop(box: Box, context: float, min_size: float) -> Box:
    """A square (in normalised units of a square image) of side max(context x longer side, min_size),
    centred on ``box`` and shifted to lie inside the image."""
    u0, v0, u1, v1 = box
    side = min(1.0, max(min_size, context * max(u1 - u0, v1 - v0)))
    cu = float(np.clip((u0 + u1) / 2, side / 2, 1 - side / 2))
    cv = float(np.clip((v0 + v1) / 2, side / 2, 1 - side / 2))
    return (cu - side / 2, cv - side / 2, cu + side / 2, cv + side / 2)


def task_region(obs: dict[str, np.ndarray], goal: np.ndarray | None, config: RegionConfig) -> Box | None:
    """G's crop for the view ``obs`` (``rgb``, and ``detection`` for the detector) towards ``goal``; None = whole image."""
    if config.source == "none":
        return None
    if config.uses_boxes:
        if "detection" not in obs:
            raise RegionError(f"region.source = {config.source} but the observation has no 'detection' box; run the "
                              "robot through swim.agents.perception.robot_for (a detector's boxes, or SwimEnv(task, "
                              "truth_boxes=True) for the stand-in), or choose region.source = goal")
        boxes = detection_boxes(obs["detection"], config.source)
        box = tuple(float(x) for x in boxes[_most_changed(boxes, obs["rgb"], goal, config.threshold)])
        if config.part == "goal":
            if goal is None:
                raise RegionError("region.part = goal needs the goal image; give one, or choose region.part = object")
            tiles = _tiles(box)
            box = tuple(float(x) for x in tiles[_most_changed(tiles, obs["rgb"], goal, config.threshold)])
    else:
        if goal is None:
            raise RegionError("region.source = goal needs the goal image; give one, or choose region.source = learned or none")
        box = goal_region(obs["rgb"], goal, config.threshold)
        if box is None:  # the goal looks like the current view: nothing to localise
            return None
    return square_crop(box, config.context, config.min_size)  # type: ignore[arg-type]


def detection_boxes(detection: object, source: str) -> np.ndarray:
    """``obs["detection"]`` as (K >= 1, 4) normalised boxes with 0 <= u0 <= u1 <= 1 and 0 <= v0 <= v1 <= 1, or a
    :class:`RegionError` naming region ``source`` and the fix: a crop is never made of NaN, of pixel coordinates or of
    a box turned inside out."""
    where = f"obs['detection'] (region.source = {source})"
    fix = ("the robot's detector gives one box (u0, v0, u1, v1) normalised to the image per object, 0 <= u0 < u1 <= 1 "
           "and 0 <= v0 < v1 <= 1: wrap the robot with swim.hardware.detecting.with_detector, which checks the "
           "detector's answer, or fix the detector (docs/detection.md)") if source in DETECTORS else \
        "the simulator-truth stand-in (swim.sim.truth.detect) gave it: a bug in swim, please report it"
    try:
        boxes = np.asarray(detection, np.float64)
    except (TypeError, ValueError) as exc:
        raise RegionError(f"{where}: not an array of numbers ({type(detection).__name__}); {fix}") from exc
    boxes = boxes[None] if boxes.shape == (4,) else boxes  # one box
    if boxes.ndim != 2 or boxes.shape[1] != 4 or len(boxes) == 0:
        raise RegionError(f"{where}: shape {boxes.shape}; expected (K >= 1, 4), a box per object; {fix}")
    shown = np.round(boxes, 3).tolist()
    if not np.isfinite(boxes).all():
        raise RegionError(f"{where}: NaN or infinite in {shown}; {fix}")
    if ((boxes < 0) | (boxes > 1)).any():
        raise RegionError(f"{where}: a box outside the image's 0..1 in {shown} (pixel coordinates?); {fix}")
    if ((boxes[:, 2] < boxes[:, 0]) | (boxes[:, 3] < boxes[:, 1])).any():
        raise RegionError(f"{where}: a box with u1 < u0 or v1 < v0 in {shown}; {fix}")
    return boxes


def _tiles(box: Box) -> np.ndarray:
    """(9, 4) the 3 x 3 overlapping tiles of ``box``, each half its width and height, a quarter apart."""
    u0, v0, u1, v1 = box
    w, h = (u1 - u0) / 2, (v1 - v0) / 2
    return np.array([(u0 + i * w / 2, v0 + j * h / 2, u0 + i * w / 2 + w, v0 + j * h / 2 + h) for j in range(3) for i in range(3)])


def _most_changed(boxes: np.ndarray, rgb: np.ndarray, goal: np.ndarray | None, threshold: int) -> int:
    """Index of the box (K, 4) holding the largest fraction of pixels where the goal differs (0 without a goal)."""
    if goal is None or len(boxes) == 1:
        return 0
    diff = goal_difference(rgb, goal, threshold)
    H, W = diff.shape
    share = []
    for u0, v0, u1, v1 in boxes:
        part = diff[int(v0 * H):max(int(v0 * H) + 1, int(np.ceil(v1 * H))), int(u0 * W):max(int(u0 * W) + 1, int(np.ceil(u1 * W)))]
        share.append(part.mean() if part.size else 0.0)
    return int(np.argmax(share))
