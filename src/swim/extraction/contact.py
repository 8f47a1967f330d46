"""Contact from detections: which hand holds which object in each frame, and when a grasp starts.

A frame is *in contact* when a hand (score >= threshold) reports contact with a portable or stationary
object and its box overlaps the box of the object its offset vector points at, or when no object is
detected at all (a held object is often hidden by the hand; a detected object that does not touch the hand
box vetoes the contact). A grasp starts at the first frame of a run of at least ``min_frames`` such frames
(gaps of up to ``max_gap`` frames tolerated, for missed detections) in which at least one frame has the
object box, or of a longer run without it, so a false contact flagged on a few frames does not count. The
hand is then followed by box overlap from frame to frame, whatever side the detector says it is.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from swim.video.detections import BBox, FrameDetections, HandDetection, ObjectDetection


@dataclass(frozen=True)
class Contact:
    """A hand in contact with an object in one frame."""

    frame: int
    hand: HandDetection
    obj: ObjectDetection | None  # None: contact reported but no object detected in the frame
    overlap: float  # intersection area / hand box area (0 without an object)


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
    any_object = any(o.score >= object_score for o in det.objects)
    best: Contact | None = None
    for h in det.hands:
        if h.score < hand_score or not h.state.is_object_contact:
            continue
        o = matched_object(h, det.objects, object_score)
        overlap = 0.0
        if o is not None:
            inter = h.bbox.intersection(o.bbox)
            overlap = inter.area / max(h.bbox.area, 1e-12) if inter is not None else 0.0
            if overlap < min_overlap:
                continue
        elif any_object:
            continue
        if best is None or (h.score, overlap) > (best.hand.score, best.overlap):
            best = Contact(det.frame_number, h, o, overlap)
    return best


def _runs(
    detections: Mapping[int, FrameDetections], frames: Sequence[int], hand_score: float, object_score: float,
    min_overlap: float, max_gap: int,
) -> list[list[Contact]]:
    """Every contact run in ``frames``: consecutive contacts (up to ``max_gap`` frames missing) of one hand."""
    runs: list[list[Contact]] = []
    run: list[Contact] = []
    gap = 0
    for f in frames:
        c = frame_contact(detections.get(f), hand_score, object_score, min_overlap)
        if c is not None and run and iou(c.hand.bbox, run[-1].hand.bbox) <= 0.1:
            runs.append(run)  # another hand: a new run
            run, gap = [], 0
        if c is None:
            if run:
                gap += 1
                if gap > max_gap:
                    runs.append(run)
                    run, gap = [], 0
            continue
        run.append(c)
        gap = 0
    if run:
        runs.append(run)
    return runs


def find_grasp(
    detections: Mapping[int, FrameDetections],
    frames: Sequence[int],
    hand_score: float,
    object_score: float,
    min_overlap: float,
    min_frames: int,
    max_gap: int,
    min_frames_without_object: int | None = None,
) -> list[Contact] | None:
    """The first sustained contact run in ``frames`` (sorted), as the list of its contacts; None if there is none.

    Sustained: at least ``min_frames`` contacts with the object box in one of them, or at least
    ``min_frames_without_object`` contacts (default: never) when the object was never seen (hidden in the hand).
    """
    for run in _runs(detections, frames, hand_score, object_score, min_overlap, max_gap):
        if len(run) >= min_frames and any(c.obj is not None for c in run):
            return run
        if min_frames_without_object is not None and len(run) >= min_frames_without_object:
            return run
    return None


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
