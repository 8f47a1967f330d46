"""Skin segmentation by colour (YCrCb box, the classic Chai & Ngan ranges) and grasp points from it."""

from __future__ import annotations

import cv2
import numpy as np

from swim.hands.detections import BBox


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
    obj: BBox,
    lo: tuple[int, int, int],
    hi: tuple[int, int, int],
    min_pixels: int,
    tolerance: float = 0.05,
) -> np.ndarray | None:
    """Grasp points of a hand on an object in one frame, as hoi-forecast finds them.

    The skin mask inside the hand box is outlined; the outline pixels that lie inside the object box
    (grown by ``tolerance`` of its size) are where the hand meets the object. Returns (P, 2) float64
    pixel coordinates (x, y) of those outline pixels, or None when fewer than ``min_pixels`` are found.
    """
    H, W = rgb.shape[:2]
    x0, y0, x1, y1 = box_pixels(hand, W, H)
    if x1 - x0 < 2 or y1 - y0 < 2:
        return None
    mask = skin_mask(rgb[y0:y1, x0:x1], lo, hi)
    if int(np.count_nonzero(mask)) < min_pixels:
        return None
    # outline: skin pixels with a non-skin 4-neighbour; the crop border counts as outside only where the
    # object is (an arm leaving the hand box is not a contact)
    inner = cv2.erode(mask, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REPLICATE)
    outline = (mask > 0) & (inner == 0)
    ox0, oy0, ox1, oy1 = box_pixels(obj, W, H, pad=tolerance)
    ys, xs = np.nonzero(outline)
    xs = xs + x0
    ys = ys + y0
    keep = (xs >= ox0) & (xs < ox1) & (ys >= oy0) & (ys < oy1)
    if int(np.count_nonzero(keep)) < min_pixels:
        return None
    return np.stack([xs[keep], ys[keep]], axis=1).astype(np.float64)
