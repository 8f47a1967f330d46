"""Contact from detections: which hand holds which object in each frame, and when a grasp starts.

A frame is *in contact* when a hand (score >= threshold) reports contact with a portable or stationary
object and its box overlaps the box of the object its offset vector points at. A grasp starts at the first
frame of a run of at least ``min_frames`` such frames (gaps of up to ``max_gap`` frames tolerated, for
missed detections), so a false contact flagged on a frame or two does not count. The hand is then followed
by box overlap from frame to frame, whatever side the detector says it is.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from swim.hands.detections import BBox, FrameDetections, HandDetection, ObjectDetection


@dataclass(frozen=True)
class Contact:
    """A hand in contact with an object in one frame."""

    frame: int
    hand: HandDetection
    obj: ObjectDetection
    overlap: float  # intersection area / hand box area


def iou(a: BBox, b: BBox) -> float:
    inter = a.intersection(b)
    if inter is None:
        return 0.0
    return inter.area / max(a.area + b.area - inter.area, 1e-12)


def matched_object(hand: HandDetection, objects: Sequence[ObjectDetection], min_score: float) -> ObjectDetection | None:
    """The object whose centre is nearest the point the hand's offset vector points at (as the release does)."""
    cands = [o for o in objects if o.score >= min_score]
    if not cands:
        return None
    cx, cy = hand.bbox.center
    tx, ty = cx + hand.object_offset.x, cy + hand.object_offset.y
    d = [(o.bbox.center[0] - tx) ** 2 + (o.bbox.center[1] - ty) ** 2 for o in cands]
    return cands[int(np.argmin(d))]


def frame_contact(det: FrameDetections | None, hand_score: float, object_score: float, min_overlap: float) -> Contact | None:
    """The strongest hand-object contact of one frame, or None."""
    if det is None:
        return None
    best: Contact | None = None
    for h in det.hands:
        if h.score < hand_score or not h.state.is_object_contact:
            continue
        o = matched_object(h, det.objects, object_score)
        if o is None:
            continue
        inter = h.bbox.intersection(o.bbox)
        if inter is None:
            continue
        overlap = inter.area / max(h.bbox.area, 1e-12)
        if overlap < min_overlap:
            continue
        if best is None or h.score * overlap > best.hand.score * best.overlap:
            best = Contact(det.frame_number, h, o, overlap)
    return best


def find_grasp(
    detections: Mapping[int, FrameDetections],
    frames: Sequence[int],
    hand_score: float,
    object_score: float,
    min_overlap: float,
    min_frames: int,
    max_gap: int,
) -> list[Contact] | None:
    """The first sustained contact run in ``frames`` (sorted), as the list of its contacts; None if there is none.

    Consecutive contacts of a run must belong to the same hand (boxes overlapping, IoU > 0.1).
    """
    run: list[Contact] = []
    gap = 0
    for f in frames:
        c = frame_contact(detections.get(f), hand_score, object_score, min_overlap)
        if c is not None and run and iou(c.hand.bbox, run[-1].hand.bbox) <= 0.1:
            if len(run) >= min_frames:
                return run
            run, gap = [], 0  # another hand: a new run
        if c is None:
            if run:
                gap += 1
                if gap > max_gap:
                    if len(run) >= min_frames:
                        return run
                    run, gap = [], 0
            continue
        run.append(c)
        gap = 0
    return run if len(run) >= min_frames else None


def track_hand(
    detections: Mapping[int, FrameDetections],
    start: Contact,
    frames: Sequence[int],
    hand_score: float,
    max_gap: int,
) -> dict[int, BBox]:
    """The box of the grasping hand in each of ``frames`` (after ``start.frame``), by greatest overlap with its last box.

    Stops when the hand has not been found for more than ``max_gap`` frames.
    """
    out: dict[int, BBox] = {start.frame: start.hand.bbox}
    last = start.hand.bbox
    gap = 0
    for f in frames:
        if f <= start.frame:
            continue
        det = detections.get(f)
        best, best_iou = None, 0.2
        for h in det.hands if det is not None else ():
            if h.score < hand_score:
                continue
            v = iou(h.bbox, last)
            if v > best_iou:
                best, best_iou = h, v
        if best is None:
            gap += 1
            if gap > max_gap:
                break
            continue
        out[f] = best.bbox
        last = best.bbox
        gap = 0
    return out
