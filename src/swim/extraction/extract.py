"""Extraction of one affordance clip from one annotated action segment (paper Alg. 1, lines 2-3).

Steps, for the segment's frames ``start..stop`` (1-indexed):

1. contact: the first sustained run of hand-object contact in the detections (:mod:`swim.extraction.contact`);
   its first frame is ``t1``;
2. camera motion: ORB homographies between chain frames (hands, skin and the active object masked out),
   chained back to ``start`` (:mod:`swim.extraction.homography`); off with ``compensate_camera = false``;
3. grasp points: outline of the skin inside the hand box that lies in the object box, in the first
   ``grasp_frames`` frames of the contact run, each mapped to the first frame; their median is p^g;
4. post-grasp: the hand is followed by box overlap to its last frame ``t2``; the grasp point, held at its
   place in the hand box, gives waypoints p^pg at up to ``max_waypoints`` frames in (t1, t2];
5. keyframes I0 = start, I_t1, I_t2, resized to ``image_size`` squared.

All points are normalised (u = x / W, v = y / H) in the first frame's coordinates. A clip that cannot be
extracted raises :class:`Rejected` with a reason from :data:`REASONS`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import cv2
import numpy as np

from swim.config import Config
from swim.data.clips import AffordanceClip
from swim.extraction.contact import find_grasp, track_hand
from swim.video.detections import BBox, FrameDetections
from swim.extraction.homography import FeatureCache, HomographyError, HomographySettings, apply, chain_to_first
from swim.extraction.skin import box_pixels, contact_points, skin_mask
from swim.video.annotations import EpicAction
from swim.video.frames import FrameSource
from swim.video.sampling import clip_window

REASONS = {
    "no_contact": "no sustained hand-object contact in the segment",
    "no_skin": "no skin outline of the grasping hand inside the object box",
    "hand_lost": "the grasping hand is not detected after contact",
    "homography_failed": "camera motion could not be estimated (too few feature matches, or points leave the view)",
    "missing_frame": "a frame of the segment is missing",
    "corrupt_frame": "a frame of the segment is a corrupt or truncated JPEG / undecodable video",
    "missing_detections": "no hand-object detections file for the video",
    "bad_detections": "the detections file is malformed or belongs to another video",
}


class Rejected(Exception):
    """A clip that extraction skips; ``reason`` is a key of :data:`REASONS`, ``message`` names file and field."""

    def __init__(self, reason: str, message: str) -> None:
        assert reason in REASONS, reason
        super().__init__(f"{reason}: {message}")
        self.reason = reason
        self.message = message


@dataclass(frozen=True)
class ExtractionConfig(Config):
    """Settings of ``swim extract`` (defaults = ``paper``)."""

    image_size: int = 128  # stored keyframes are image_size x image_size; G and W resize on read
    max_clip_frames: int = 0  # 0: the whole annotated segment
    hand_score: float = 0.5  # the release authors' suggested thresholds
    object_score: float = 0.5
    min_overlap: float = 0.02  # hand-object box intersection, as a fraction of the hand box
    contact_min_frames: int = 4  # a contact must last this many frames (filters false contacts)
    contact_max_gap: int = 1  # missed detections tolerated inside a contact run
    contact_min_frames_without_object: int = 8  # ... if the object is never detected in it (0: such runs never count)
    grasp_frames: int = 3  # first frames of the contact run whose grasp points are pooled
    track_max_gap: int = 5
    max_waypoints: int = 8
    max_contact_points: int = 16
    skin_lo: tuple[int, int, int] = (0, 135, 80)  # YCrCb lower bound
    skin_hi: tuple[int, int, int] = (255, 175, 130)
    min_skin_pixels: int = 6
    object_tolerance: float = 0.05  # the object box is grown by this fraction when testing skin pixels
    grasp_points: str = "region"  # "region": skin of the hand box inside the object box; "outline": its outline (hoi-forecast)
    compensate_camera: bool = True
    homography_stride: int = 4  # chain frames every this many frames (plus t1 and t2); only they are decoded
    orb_features: int = 500
    orb_fast_threshold: int = 10
    homography_scale: float = 1.0
    ransac_threshold: float = 3.0
    min_inliers: int = 15
    keep_inliers: int = 80  # match to the chain's reference frame while it gives this many inliers
    max_arm_fraction: float = 0.25  # skin connected to a hand covering more of the view is not an arm
    view_margin: float = 0.5  # points further than this outside 0..1 mean the camera chain drifted

    PRESETS = {"debug": {"image_size": 64}, "quick": {}, "paper": {}}

    def validate(self) -> None:
        self.check(self.image_size >= 8, "image_size", "must be >= 8 pixels")
        self.check(self.max_clip_frames >= 0, "max_clip_frames", "must be >= 0 (0: the whole segment)")
        self.check(0 <= self.hand_score <= 1, "hand_score", "must be in 0..1")
        self.check(0 <= self.object_score <= 1, "object_score", "must be in 0..1")
        self.check(0 <= self.min_overlap <= 1, "min_overlap", "must be in 0..1")
        self.check(self.contact_min_frames >= 1, "contact_min_frames", "must be >= 1")
        self.check(self.contact_min_frames_without_object >= 0, "contact_min_frames_without_object", "must be >= 0 (0: off)")
        self.check(self.contact_max_gap >= 0, "contact_max_gap", "must be >= 0")
        self.check(self.grasp_frames >= 1, "grasp_frames", "must be >= 1")
        self.check(self.track_max_gap >= 0, "track_max_gap", "must be >= 0")
        self.check(self.max_waypoints >= 1, "max_waypoints", "must be >= 1")
        self.check(self.max_contact_points >= 1, "max_contact_points", "must be >= 1")
        self.check(len(self.skin_lo) == 3 and len(self.skin_hi) == 3, "skin_lo", "skin_lo and skin_hi are YCrCb triples")
        self.check(all(0 <= a <= b <= 255 for a, b in zip(self.skin_lo, self.skin_hi)), "skin_hi", "need 0 <= skin_lo <= skin_hi <= 255")
        self.check(self.grasp_points in ("outline", "region"), "grasp_points", "choose 'outline' or 'region'")
        self.check(self.min_skin_pixels >= 1, "min_skin_pixels", "must be >= 1")
        self.check(self.homography_stride >= 1, "homography_stride", "must be >= 1")
        self.check(self.orb_features >= 50, "orb_features", "must be >= 50")
        self.check(1 <= self.orb_fast_threshold <= 100, "orb_fast_threshold", "must be in 1..100")
        self.check(0.1 <= self.homography_scale <= 1.0, "homography_scale", "must be in 0.1..1")
        self.check(self.ransac_threshold > 0, "ransac_threshold", "must be > 0")
        self.check(self.min_inliers >= 4, "min_inliers", "must be >= 4 (a homography needs 4 points)")
        self.check(self.keep_inliers >= self.min_inliers, "keep_inliers", "must be >= min_inliers")
        self.check(0 < self.max_arm_fraction <= 1, "max_arm_fraction", "must be in (0, 1]")
        self.check(self.view_margin >= 0, "view_margin", "must be >= 0")

    @property
    def homography(self) -> HomographySettings:
        return HomographySettings(
            self.orb_features, self.orb_fast_threshold, self.homography_scale, self.ransac_threshold, self.min_inliers,
            keep_inliers=self.keep_inliers,
        )


def _moving_mask(rgb: np.ndarray, det: FrameDetections | None, cfg: ExtractionConfig) -> np.ndarray:
    """(H, W) uint8, 255 where things may move on their own: excluded from the camera-motion features.

    Hand boxes grown by half their size (fingers and the wrist stray out of a jittery box), objects touching
    a hand box (the one held moves with it), and the forearm: the skin-coloured regions connected to a hand
    box. Where skin colour is not separable from the scene (wooden or red surfaces, which skin ranges include)
    those regions would blank much of the view; then the forearm is left to RANSAC.
    """
    H, W = rgb.shape[:2]
    mask = np.zeros((H, W), np.uint8)
    hands = [h.bbox for h in det.hands if h.score >= 0.1] if det is not None else []
    if not hands:
        return mask
    for b in hands:
        x0, y0, x1, y1 = box_pixels(b, W, H, pad=0.5)
        mask[y0:y1, x0:x1] = 255
    for o in det.objects if det is not None else ():
        if o.score >= cfg.object_score and any(o.bbox.intersection(h) is not None for h in hands):
            x0, y0, x1, y1 = box_pixels(o.bbox, W, H, pad=0.1)
            mask[y0:y1, x0:x1] = 255
    # forearm, found on a half-size image (cheap; the mask is dilated anyway)
    small = cv2.resize(rgb, (W // 2, H // 2), interpolation=cv2.INTER_AREA)
    skin = skin_mask(small, cfg.skin_lo, cfg.skin_hi)
    n, lab = cv2.connectedComponents(skin, connectivity=8)
    if n > 1:
        touch = np.unique(lab[cv2.resize(mask, (W // 2, H // 2), interpolation=cv2.INTER_NEAREST) > 0])
        arm = np.isin(lab, touch[touch > 0])
        if arm.mean() < cfg.max_arm_fraction:
            arm = cv2.dilate(arm.astype(np.uint8) * 255, np.ones((5, 5), np.uint8))
            mask |= cv2.resize(arm, (W, H), interpolation=cv2.INTER_NEAREST)
    return mask


def _smooth_centres(boxes: dict[int, BBox], width: int, height: int) -> dict[int, tuple[float, float, float, float]]:
    """Per tracked frame (cx, cy, w, h) in pixels, a running median over 5 tracked frames (box jitter)."""
    frames = sorted(boxes)
    raw = np.array(
        [[(b.left + b.right) / 2 * width, (b.top + b.bottom) / 2 * height, (b.right - b.left) * width, (b.bottom - b.top) * height]
         for b in (boxes[f] for f in frames)]
    )
    out = {}
    for i, f in enumerate(frames):
        lo, hi = max(0, i - 2), min(len(frames), i + 3)
        out[f] = tuple(np.median(raw[lo:hi], axis=0))
    return out


def _spread(points: np.ndarray, k: int) -> np.ndarray:
    """At most ``k`` of (N, 2) points, evenly spaced by angle around their centroid (deterministic)."""
    if len(points) <= k:
        return points
    c = points.mean(axis=0)
    order = np.argsort(np.arctan2(points[:, 1] - c[1], points[:, 0] - c[0]), kind="stable")
    return points[order[np.linspace(0, len(points) - 1, k).round().astype(int)]]


def _pick(frames: list[int], k: int) -> list[int]:
    """Up to ``k`` of ``frames`` evenly spaced, always keeping the last."""
    if len(frames) <= k:
        return frames
    idx = np.linspace(0, len(frames) - 1, k + 1)[1:].round().astype(int)
    return [frames[i] for i in idx]


def extract_clip(
    action: EpicAction,
    source: FrameSource,
    detections: Mapping[int, FrameDetections],
    cfg: ExtractionConfig,
) -> AffordanceClip:
    """The affordance clip of one action segment; raises :class:`Rejected` (reason, message) otherwise.

    ``source`` gives the video's frames, ``detections`` maps 1-indexed frame numbers to detections.
    Frame errors (missing, corrupt) propagate as :class:`swim.video.frames.FrameError`.
    """
    window = clip_window(action, cfg.max_clip_frames)
    frames = list(window.frames)
    start = window.start
    run = find_grasp(
        detections, frames, cfg.hand_score, cfg.object_score, cfg.min_overlap, cfg.contact_min_frames, cfg.contact_max_gap,
        cfg.contact_min_frames_without_object or None,
    )
    if run is None:
        raise Rejected("no_contact", f"{action.narration_id}: no hand in contact for {cfg.contact_min_frames} frames in {start}..{window.stop}")
    t1 = run[0].frame
    boxes = track_hand(detections, run[0], frames, cfg.hand_score, cfg.track_max_gap)
    after = [f for f in sorted(boxes) if f > t1]
    if not after:
        raise Rejected("hand_lost", f"{action.narration_id}: the hand in contact at frame {t1} is not detected afterwards")
    t2 = after[-1]
    # only chain frames are decoded: waypoints are taken among them; the grasp frames (the first of the
    # contact run, before the object moves) are added
    stride = cfg.homography_stride if cfg.compensate_camera else 1
    grid = set(range(start, t2 + 1, stride)) | {start, t1, t2}
    grasp = run[: cfg.grasp_frames]
    way_frames = _pick([f for f in after if f in grid], cfg.max_waypoints)
    chain = sorted({start, *(c.frame for c in grasp), *way_frames} | (grid if cfg.compensate_camera else set()))
    images = source.read_many(chain)
    Himg, Wimg = images[start].shape[:2]
    to_first = _chain_homographies(action, source, chain, images, detections, cfg)

    def to_uv(points_px: np.ndarray, frame: int) -> np.ndarray:
        p = apply(to_first[frame], points_px)
        return p / np.array([Wimg, Himg], np.float64)

    # grasp points, pooled over the first frames of the contact run
    centres = _smooth_centres(boxes, Wimg, Himg)
    per_frame, first_pts, rel = [], None, None
    for c in grasp:
        pts = contact_points(
            images[c.frame], c.hand.bbox, c.obj.bbox if c.obj is not None else None,
            cfg.skin_lo, cfg.skin_hi, cfg.min_skin_pixels, cfg.object_tolerance, cfg.grasp_points,
        )
        if pts is None:
            continue
        g = pts.mean(axis=0)
        per_frame.append(to_uv(g[None], c.frame)[0])
        if first_pts is None:
            first_pts = to_uv(pts, c.frame)
            if c.frame in centres:
                cx, cy, bw, bh = centres[c.frame]
                rel = ((g[0] - cx) / max(bw, 1.0), (g[1] - cy) / max(bh, 1.0))
    if not per_frame or first_pts is None:
        raise Rejected("no_skin", f"{action.narration_id}: no skin outline inside the object box in frames {[c.frame for c in grasp]}")
    grasp_uv = np.median(np.array(per_frame), axis=0)
    if rel is None:  # the first frame with skin was not tracked (a gap): hold the grasp at the hand centre
        rel = (0.0, 0.0)

    waypoints = []
    for f in way_frames:
        cx, cy, bw, bh = centres[f]
        p = np.array([[cx + rel[0] * bw, cy + rel[1] * bh]])
        waypoints.append(to_uv(p, f)[0])
    trajectory = np.array(waypoints)
    allpts = np.concatenate([first_pts, trajectory, grasp_uv[None]])
    m = cfg.view_margin
    if np.any(allpts < -m) or np.any(allpts > 1 + m):
        raise Rejected("homography_failed", f"{action.narration_id}: points map {allpts.min():.2f}..{allpts.max():.2f}, far outside the first frame")

    s = cfg.image_size
    keyframes = np.stack([cv2.resize(images[f], (s, s), interpolation=cv2.INTER_AREA) for f in (start, t1, t2)])
    return AffordanceClip(
        clip_id=action.narration_id,
        frames=keyframes,
        contact_points=_spread(first_pts, cfg.max_contact_points).astype(np.float32),
        trajectory=trajectory.astype(np.float32),
        action_pixels=np.stack([grasp_uv, trajectory[-1]]).astype(np.float32),
        keyframe_index=np.array([start, t1, t2], np.int64),
        meta={
            "video_id": action.video_id,
            "participant_id": action.participant_id,
            "narration": action.narration,
            "verb": action.verb,
            "noun": action.noun,
            "source": "epic-kitchens",
            "start_frame": action.start_frame,
            "stop_frame": action.stop_frame,
            "contact_frame": t1,
            "post_grasp_frame": t2,
            "trajectory_frames": [int(f) for f in way_frames],
            "grasp_frames": [int(c.frame) for c in grasp],
            "source_size": [int(Wimg), int(Himg)],
            "camera_compensated": bool(cfg.compensate_camera),
        },
    )


def _chain_homographies(
    action: EpicAction,
    source: FrameSource,
    chain: list[int],
    images: dict[int, np.ndarray],
    detections: Mapping[int, FrameDetections],
    cfg: ExtractionConfig,
) -> dict[int, np.ndarray]:
    """H[t -> start] (3, 3) for every chain frame t."""
    eye = np.eye(3)
    if not cfg.compensate_camera:
        return {f: eye for f in chain}
    cache = FeatureCache(cfg.homography)
    for f in chain:
        cache.features(f, images[f], _moving_mask(images[f], detections.get(f), cfg))

    def ensure(f: int) -> None:  # a frame between two that do not match: decoded only now
        img = source.read_many([f])[f]
        cache.features(f, img, _moving_mask(img, detections.get(f), cfg))

    try:
        return chain_to_first(chain, cache, ensure)
    except HomographyError as e:
        raise Rejected("homography_failed", f"{action.narration_id}: {e}") from None
