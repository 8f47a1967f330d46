"""Skin segmentation by colour (YCrCb box, the classic Chai & Ngan ranges) and grasp points from it."""

from __future__ import annotations

import cv2
import numpy as np

from swim.video.detections import BBox


def skin_mask(rgb: np.ndarray, lo: tuple[int, int, int], hi: tuple[int, int, int]) -> np.ndarray:
    """(H, W) uint8 mask, 255 where the pixel's YCrCb lies in [lo, hi]; ``rgb`` is (H, W, 3) uint8."""
    ycrcb = cv2.cvtColor(rgb, cv2.COLOR_RGB2YCrCb)
    mask = cv2.inRange(ycrcb, np.array(lo, np.uint8), np.array(hi, np.uint8))
    return cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))


def box_pixels(box: BBox, width: int, height: int, pad: float = 0.0) -> tuple[int, int, int, int]:
    """Integer pixel bounds (x0, y0, x1, y1), exclusive ends, of a normalised box grown by ``pad`` of its size."""
    w, h = box.right - box.left, box.bottom - box.top
    x0 = int(np.floor((box.left - pad * w) * width))
    y0 = int(np.floor((box.top - pad * h) * height))
    x1 = int(np.ceil((box.right + pad * w) * width))
    y1 = int(np.ceil((box.bottom + pad * h) * height))
    return max(0, x0), max(0, y0), min(width, x1), min(height, y1)


def contact_points(
    rgb: np.ndarray,
    hand: BBox,
    obj: BBox | None,
    lo: tuple[int, int, int],
    hi: tuple[int, int, int],
    min_pixels: int,
    tolerance: float = 0.05,
    mode: str = "outline",
) -> np.ndarray | None:
    """Grasp points of a hand on an object in one frame: (P, 2) float64 pixel (x, y), or None if too few.

    ``mode="outline"`` (hoi-forecast): the outline of the skin mask inside the hand box, where it lies inside
    the object box grown by ``tolerance`` of its size: where the visible hand meets the object.
    ``mode="region"``: every skin pixel of the hand box inside the grown object box (the part of the hand
    over the object; its centre lies deeper in the grip than the outline's).
    Without an object box (the object hidden by the hand), the whole hand box is the region.
    """
    H, W = rgb.shape[:2]
    x0, y0, x1, y1 = box_pixels(hand, W, H)
    if x1 - x0 < 2 or y1 - y0 < 2:
        return None
    mask = skin_mask(rgb[y0:y1, x0:x1], lo, hi)
    if int(np.count_nonzero(mask)) < min_pixels:
        return None
    if mode == "outline":
        inner = cv2.erode(mask, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REPLICATE)
        sel = (mask > 0) & (inner == 0)
    elif mode == "region":
        sel = mask > 0
    else:
        raise ValueError(f"contact_points: mode {mode!r}; choose 'outline' or 'region'")
    ys, xs = np.nonzero(sel)
    xs = xs + x0
    ys = ys + y0
    if obj is not None:
        ox0, oy0, ox1, oy1 = box_pixels(obj, W, H, pad=tolerance)
        keep = (xs >= ox0) & (xs < ox1) & (ys >= oy0) & (ys < oy1)
        xs, ys = xs[keep], ys[keep]
    if len(xs) < min_pixels:
        return None
    return np.stack([xs, ys], axis=1).astype(np.float64)
