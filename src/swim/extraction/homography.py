"""Camera-motion removal: homographies between frames from ORB features (moving things masked), RANSAC, chained.

``H[a->b]`` maps pixel coordinates of frame a to frame b. Chaining ``H[t->0] = H[r->0] @ H[t->r]``
expresses any point of frame t in the first frame's coordinates, which is exact for the dominant plane
(and for pure camera rotation) and suffers parallax elsewhere. Each link's error adds up along the chain,
so a frame is matched to the current *reference* frame r (at first the start frame) as long as that match
keeps ``keep_inliers`` inliers; only then does the previous frame become the reference. With little
camera motion the chain has one link; with fast motion it degrades to frame-to-frame chaining.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import cv2
import numpy as np

from swim.errors import SwimError


class HomographyError(SwimError, ValueError):
    """Too few reliable feature matches between two frames (the message names the frames)."""


@dataclass(frozen=True)
class HomographySettings:
    features: int = 500
    fast_threshold: int = 10  # FAST corner contrast; lower finds corners in dim, bare scenes
    scale: float = 1.0  # < 1: features on a downscaled grey image (faster, but each link is less exact)
    ransac_threshold: float = 3.0  # pixels at full resolution
    min_inliers: int = 15
    min_similarity_inliers: int = 8  # fallback to a similarity transform when a homography is not supported
    max_scale_change: float = 1.6  # between two consecutive chain frames
    keep_inliers: int = 80  # keep matching to the reference frame while it yields this many inliers


class FeatureCache:
    """ORB keypoints and descriptors per frame, each computed once, with a mask of what moves."""

    def __init__(self, settings: HomographySettings) -> None:
        self.settings = settings
        self._orb: dict[int, cv2.ORB] = {}
        self.matcher = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
        self._cache: dict[int, tuple[np.ndarray, np.ndarray | None]] = {}

    def _detector(self, side: int) -> cv2.ORB:
        # ORB ignores a border as wide as its patch (31 px): on small frames that is most of the view
        patch = int(max(9, min(31, side // 8)))
        if patch not in self._orb:
            self._orb[patch] = cv2.ORB_create(
                nfeatures=self.settings.features, fastThreshold=self.settings.fast_threshold, edgeThreshold=patch, patchSize=patch,
                nlevels=8 if patch == 31 else 4,
            )
        return self._orb[patch]

    def features(self, key: int, rgb: np.ndarray, moving: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
        """(K, 2) float32 keypoints in full-resolution pixels and (K, 32) descriptors of frame ``key``.

        ``moving``: (H, W) uint8, non-zero where hands and the active object are (excluded).
        """
        if key in self._cache:
            return self._cache[key]
        s = self.settings.scale
        grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        mask = None
        if s != 1.0:
            grey = cv2.resize(grey, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)
        if moving is not None:
            small = cv2.resize(moving, (grey.shape[1], grey.shape[0]), interpolation=cv2.INTER_NEAREST) if s != 1.0 else moving
            mask = np.where(small > 0, 0, 255).astype(np.uint8)
        kps, desc = self._detector(min(grey.shape)).detectAndCompute(grey, mask)
        pts = np.array([k.pt for k in kps], np.float32).reshape(-1, 2) / s
        self._cache[key] = (pts, desc)
        return pts, desc

    def homography(self, a: int, b: int) -> tuple[np.ndarray, int]:
        """(H (3, 3) float64 mapping frame ``a``'s pixels to frame ``b``'s, RANSAC inlier count); both in the cache."""
        pa, da = self._cache[a]
        pb, db = self._cache[b]
        st = self.settings
        if da is None or db is None or min(len(pa), len(pb)) < st.min_similarity_inliers:
            raise HomographyError(f"frames {a} and {b}: too few features ({len(pa)}, {len(pb)}); textureless or blurred view")
        matches = self.matcher.match(da, db)
        if len(matches) < st.min_similarity_inliers:
            raise HomographyError(f"frames {a} and {b}: {len(matches)} feature matches, need {st.min_inliers}")
        src = pa[[m.queryIdx for m in matches]]
        dst = pb[[m.trainIdx for m in matches]]
        problem = ""
        if len(matches) >= st.min_inliers:
            H, inl = cv2.findHomography(src, dst, cv2.RANSAC, st.ransac_threshold, maxIters=500, confidence=0.995)
            n_in = int(inl.sum()) if inl is not None else 0
            if H is not None and n_in >= st.min_inliers:
                try:
                    check_homography(H, st.max_scale_change, f"frames {a} and {b}")
                    return H, n_in
                except HomographyError as e:
                    problem = str(e)
            else:
                problem = f"frames {a} and {b}: {n_in} RANSAC inliers, need {st.min_inliers}"
        else:
            problem = f"frames {a} and {b}: {len(matches)} feature matches, need {st.min_inliers}"
        # few features (a bare wall, a blurred frame): a similarity (4 parameters) needs fewer, steadier matches;
        # between nearby frames head motion is close to one
        M, inl = cv2.estimateAffinePartial2D(src, dst, method=cv2.RANSAC, ransacReprojThreshold=st.ransac_threshold)
        n_in = int(inl.sum()) if inl is not None else 0
        if M is None or n_in < st.min_similarity_inliers:
            raise HomographyError(f"{problem}; a similarity fit has {n_in} inliers, need {st.min_similarity_inliers}")
        H = np.vstack([M, [0.0, 0.0, 1.0]])
        check_homography(H, st.max_scale_change, f"frames {a} and {b}")
        return H, n_in


def check_homography(H: np.ndarray, max_scale_change: float, what: str) -> None:
    """Reject degenerate or implausible H (a flip, a collapse, a strong projective warp)."""
    det = float(np.linalg.det(H[:2, :2]) / (H[2, 2] ** 2))
    if not np.isfinite(det) or det <= 0 or not (1 / max_scale_change**2 <= det <= max_scale_change**2):
        raise HomographyError(f"{what}: implausible homography (area scale {det:.3g})")
    if np.abs(H[2, :2]).max() / abs(H[2, 2]) > 5e-3:
        raise HomographyError(f"{what}: implausible homography (projective terms {H[2, :2]})")


def apply(H: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Map (N, 2) pixel points through H (3, 3): (N, 2) float64."""
    p = np.asarray(points, np.float64).reshape(-1, 2)
    q = np.concatenate([p, np.ones((len(p), 1))], axis=1) @ H.T
    return q[:, :2] / q[:, 2:3]


def chain_to_first(
    frames: list[int], cache: FeatureCache, ensure: Callable[[int], None] | None = None
) -> dict[int, np.ndarray]:
    """H[t -> frames[0]] (3, 3) for every frame t of ``frames`` (sorted; their features in ``cache``).

    When a link fails and ``ensure`` is given, the frame halfway between is added to the chain
    (``ensure(frame)`` puts its features in the cache) and the link is retried in two shorter steps.
    Raises HomographyError when a link between consecutive frames still fails.
    """
    frames = list(frames)
    out = {frames[0]: np.eye(3)}
    ref = prev = frames[0]
    i = 1
    while i < len(frames):
        f = frames[i]
        H = None
        if ref != prev:
            try:
                H, n = cache.homography(f, ref)
                if n < cache.settings.keep_inliers:
                    H = None
            except HomographyError:
                H = None
        if H is not None:
            out[f] = out[ref] @ H
        else:
            try:
                H, n = cache.homography(f, prev)
            except HomographyError:
                if ensure is None or f - prev < 2:
                    raise
                mid = (prev + f) // 2
                ensure(mid)
                frames.insert(i, mid)
                continue
            if n >= cache.settings.keep_inliers:
                ref = prev
            # else: a weak link; keep it, but the reference stays (f is not a good reference)
            out[f] = out[prev] @ H
        prev = f
        i += 1
    return out
