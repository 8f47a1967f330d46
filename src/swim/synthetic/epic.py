"""A tiny planar EPIC-KITCHENS-layout data set with exact truth, for tests and benchmarks of extraction.

Everything lies on one textured plane seen by a camera that pans, rolls and zooms, so the true camera
motion is a known homography per frame and perfect compensation recovers the truth exactly. A skin-coloured
hand (ellipse and forearm) reaches a box-shaped object, overlaps its lower edge, and carries it away;
``grasp=False`` segments stop short of the object. Written like the real release and like
``swim humanvideo generate``: ``EPIC_100_train.csv``, ``PXX/rgb_frames/PXX_YY/frame_*.jpg``,
``hand-objects/PXX/PXX_YY.pkl`` (with detector-like noise: box jitter, misses, false contacts), and
``truth/<narration_id>.json`` (see docs/humanvideo.md).
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from swim.video.detections import (
    BBox,
    FloatVector,
    FrameDetections,
    HandDetection,
    HandSide,
    HandState,
    ObjectDetection,
    detections_path,
    write_video_detections,
)
from swim.video.annotations import COLUMNS
from swim.video.frames import frame_path

SKIN_RGB = (224, 170, 140)


@dataclass(frozen=True)
class ToySegment:
    grasp: bool = True
    frames: int = 60
    contact_at: int = 24  # frame offset (0-based within the segment) of the first contact
    camera_motion: float = 1.0  # scale of the pan / roll / zoom
    box_jitter: float = 1.5  # std of detected box edges, pixels
    miss_rate: float = 0.05  # hands not detected
    false_contact_rate: float = 0.05  # non-contact frames reported as contact


def _texture(rng: np.random.Generator, w: int, h: int) -> np.ndarray:
    """A cluttered, skin-free background: blurred noise at several scales plus boxes and lines (RGB uint8)."""
    img = np.zeros((h, w, 3), np.float32)
    for scale in (4, 16, 48):
        n = rng.random((h // scale + 2, w // scale + 2, 3)).astype(np.float32)
        img += cv2.resize(n, (w, h), interpolation=cv2.INTER_CUBIC) * (80.0 / len((4, 16, 48)))
    img = img + 40
    for _ in range(60):
        c = rng.integers(0, 3)
        colour = [40.0, 40.0, 40.0]
        colour[c] = float(rng.integers(120, 220))  # pure-ish red/green/blue or dark: far from skin in Cr/Cb
        colour = colour[::-1] if c == 0 else colour
        x, y = int(rng.integers(0, w)), int(rng.integers(0, h))
        if rng.random() < 0.5:
            cv2.rectangle(img, (x, y), (x + int(rng.integers(8, 60)), y + int(rng.integers(8, 60))), colour, -1)
        else:
            cv2.line(img, (x, y), (x + int(rng.integers(-80, 80)), y + int(rng.integers(-80, 80))), colour, int(rng.integers(1, 4)))
    return np.clip(img, 0, 255).astype(np.uint8)


def _camera(t: int, n: int, W: int, H: int, sw: int, sh: int, amount: float, phase: float) -> np.ndarray:
    """H (3, 3): scene plane pixels -> frame t pixels."""
    s = t / max(n - 1, 1)
    theta = amount * 0.06 * np.sin(2 * np.pi * s + phase)
    zoom = 1.0 + amount * 0.08 * np.sin(np.pi * s + phase)
    shift = amount * np.array([40.0 * np.sin(1.5 * np.pi * s + phase), 20.0 * np.sin(np.pi * s)])
    c, si = np.cos(theta) * zoom, np.sin(theta) * zoom
    to_centre = np.array([[1, 0, -(sw / 2 + shift[0])], [0, 1, -(sh / 2 + shift[1])], [0, 0, 1]])
    rot = np.array([[c, -si, 0], [si, c, 0], [0, 0, 1]])
    to_frame = np.array([[1, 0, W / 2], [0, 1, H / 2], [0, 0, 1]])
    return to_frame @ rot @ to_centre


def _project(Hm: np.ndarray, pts: np.ndarray) -> np.ndarray:
    q = np.concatenate([pts, np.ones((len(pts), 1))], axis=1) @ Hm.T
    return q[:, :2] / q[:, 2:3]


def _bbox(pts: np.ndarray, W: int, H: int, jitter: np.ndarray) -> BBox:
    x0, y0 = pts.min(axis=0) + jitter[:2]
    x1, y1 = pts.max(axis=0) + jitter[2:]
    return BBox(float(np.clip(x0 / W, 0, 1)), float(np.clip(y0 / H, 0, 1)), float(np.clip(x1 / W, 0, 1)), float(np.clip(y1 / H, 0, 1)))


def write_toy_epic(
    root: str | Path,
    segments: list[ToySegment],
    seed: int = 0,
    size: tuple[int, int] = (456, 256),
    video_id: str = "P01_01",
) -> list[str]:
    """Write one video holding ``segments`` back to back; returns the narration ids."""
    root = Path(root)
    rng = np.random.default_rng(seed)
    W, H = size
    sw, sh = int(W * 2), int(H * 2)
    participant = video_id.split("_")[0]
    rows, dets, ids = [], [], []
    frame_no = 0
    for k, seg in enumerate(segments):
        scene = _texture(rng, sw, sh)
        phase = float(rng.uniform(0, 2 * np.pi))
        ow, oh = int(rng.integers(50, 80)), int(rng.integers(34, 50))
        ox, oy = sw / 2 + rng.uniform(-60, 60), sh / 2 + rng.uniform(-40, 10)
        obj0 = np.array([[ox - ow / 2, oy - oh / 2], [ox + ow / 2, oy + oh / 2]])
        colour = (30, 60, 200) if k % 2 == 0 else (40, 170, 60)
        ax, ay = 13.0, 17.0  # hand ellipse half-axes (scene pixels)
        grip = np.array([ox + rng.uniform(-ow / 4, ow / 4), obj0[1, 1] + ay - 12])  # hand centre at contact
        rest = grip + np.array([rng.uniform(-60, 60), 120.0])
        carry = np.array([rng.uniform(-70, 70), rng.uniform(-60, -20)])
        stop_short = np.array([0.0, 30.0]) if not seg.grasp else np.zeros(2)
        n, tc = seg.frames, seg.contact_at
        # truth contact: centroid of hand ellipse pixels inside the object at contact
        yy, xx = np.mgrid[0:sh, 0:sw]
        inside = (((xx - grip[0]) / ax) ** 2 + ((yy - grip[1]) / ay) ** 2 <= 1) & (xx >= obj0[0, 0]) & (xx <= obj0[1, 0]) & (yy >= obj0[0, 1]) & (yy <= obj0[1, 1])
        contact_scene = np.array([xx[inside].mean(), yy[inside].mean()])
        cam = [_camera(t, n, W, H, sw, sh, seg.camera_motion, phase) for t in range(n)]
        start = frame_no + 1
        hand_path = []
        nid = f"{video_id}_{k}"
        for t in range(n):
            frame_no += 1
            if t < tc:
                a = t / tc
                a = a * a * (3 - 2 * a)
                hand = rest + (grip + stop_short - rest) * a
                shift = np.zeros(2)
            else:
                hand = grip + stop_short
                a = (t - tc) / max(n - 1 - tc, 1)
                shift = carry * a if seg.grasp else np.zeros(2)
                hand = hand + shift
            obj = obj0 + shift
            img = scene.copy()
            cv2.rectangle(img, tuple(np.round(obj[0]).astype(int)), tuple(np.round(obj[1]).astype(int)), colour, -1)
            cv2.rectangle(img, tuple(np.round(obj[0]).astype(int)), tuple(np.round(obj[1]).astype(int)), (20, 20, 20), 2)
            arm_end = hand + np.array([25.0, 200.0])
            cv2.line(img, tuple(np.round(hand).astype(int)), tuple(np.round(arm_end).astype(int)), SKIN_RGB, 22)
            cv2.ellipse(img, (int(round(hand[0])), int(round(hand[1]))), (int(ax), int(ay)), 0, 0, 360, SKIN_RGB, -1)
            frame = cv2.warpPerspective(img, cam[t], (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
            path = frame_path(root, video_id, frame_no)
            path.parent.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(path), cv2.cvtColor(frame, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 92])
            # detections in frame t, normalised
            ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
            ell = hand + np.stack([ax * np.cos(ang), ay * np.sin(ang)], axis=1)
            hb = _bbox(_project(cam[t], ell), W, H, rng.normal(0, seg.box_jitter, 4))
            corners = np.array([[obj[0, 0], obj[0, 1]], [obj[1, 0], obj[0, 1]], [obj[1, 0], obj[1, 1]], [obj[0, 0], obj[1, 1]]])
            ob = _bbox(_project(cam[t], corners), W, H, rng.normal(0, seg.box_jitter, 4))
            touching = seg.grasp and t >= tc
            state = HandState.PORTABLE_OBJECT if touching else HandState.NO_CONTACT
            if not touching and rng.random() < seg.false_contact_rate:
                state = HandState.PORTABLE_OBJECT
            hands = []
            if rng.random() >= seg.miss_rate:
                off = FloatVector(ob.center[0] - hb.center[0], ob.center[1] - hb.center[1])
                hands.append(HandDetection(hb, float(rng.uniform(0.8, 0.99)), state, off, HandSide.RIGHT))
            dets.append(FrameDetections(video_id, frame_no, hands, [ObjectDetection(ob, float(rng.uniform(0.7, 0.95)))]))
            if seg.grasp and t >= tc:
                p0 = _project(cam[0], (contact_scene + shift)[None])[0]
                hand_path.append([frame_no, float(p0[0] / W), float(p0[1] / H)])
        stop = frame_no
        fps = 30.0
        ts = lambda f: f"{int(f / fps // 3600):02d}:{int(f / fps // 60 % 60):02d}:{f / fps % 60:05.2f}"  # noqa: E731
        rows.append({
            "narration_id": nid, "participant_id": participant, "video_id": video_id,
            "narration_timestamp": ts(start), "start_timestamp": ts(start), "stop_timestamp": ts(stop),
            "start_frame": start, "stop_frame": stop, "narration": "take box", "verb": "take", "verb_class": 0,
            "noun": "box", "noun_class": 99, "all_nouns": "['box']", "all_noun_classes": "[99]",
        })
        cp = _project(cam[0], contact_scene[None])[0] / np.array([W, H])
        truth = {
            "narration_id": nid, "video_id": video_id, "start_frame": start, "stop_frame": stop, "grasp": seg.grasp,
            "contact_frame": start + tc if seg.grasp else None,
            "contact_points": [[float(cp[0]), float(cp[1])]] if seg.grasp else [],
            "grasp_point": [float(cp[0]), float(cp[1])] if seg.grasp else None,
            "hand_path": hand_path, "object": "box", "image_size": [W, H],
            # toy-only extra: the true homography frame t -> start_frame (pixels), keyed by frame number
            "true_to_first": {str(start + t): (cam[0] @ np.linalg.inv(cam[t])).tolist() for t in range(n)},
        }
        (root / "truth").mkdir(parents=True, exist_ok=True)
        (root / "truth" / f"{nid}.json").write_text(json.dumps(truth))
        ids.append(nid)
    with open(root / "EPIC_100_train.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(COLUMNS))
        w.writeheader()
        w.writerows(rows)
    write_video_detections(detections_path(root / "hand-objects", video_id), video_id, dets)
    return ids
