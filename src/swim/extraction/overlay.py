"""A PNG grid of first frames with their grasp points and post-grasp trajectories drawn, for a person to check."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from swim.atomic import atomic_write_bytes
from swim.data.clips import ClipDataset


def draw_clip(frame: np.ndarray, contact: np.ndarray, trajectory: np.ndarray, grasp: np.ndarray, scale: int) -> np.ndarray:
    """Frame (H, W, 3) RGB upscaled by ``scale`` with contact points (yellow), p^g (red), trajectory (cyan)."""
    img = cv2.resize(frame, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    h, w = img.shape[:2]
    px = lambda p: (int(round(float(p[0]) * w)), int(round(float(p[1]) * h)))  # noqa: E731
    for p in contact:
        cv2.circle(img, px(p), 2, (255, 230, 0), -1)
    pts = [px(grasp)] + [px(p) for p in trajectory]
    for a, b in zip(pts[:-1], pts[1:]):
        cv2.line(img, a, b, (0, 220, 255), 1, cv2.LINE_AA)
    for p in pts[1:]:
        cv2.circle(img, p, 2, (0, 220, 255), -1)
    cv2.circle(img, px(grasp), 4, (255, 0, 0), -1)
    return img


def write_overlay(clips_dir: str | Path, out: str | Path, max_clips: int = 36, columns: int = 6, scale: int = 2) -> int:
    """Write the grid PNG of the first ``max_clips`` clips; returns how many were drawn."""
    data = ClipDataset(clips_dir).require_nonempty()
    tiles = []
    for i in range(min(max_clips, len(data))):
        c = data[i]
        tile = draw_clip(c.frames[0], c.contact_points, c.trajectory, c.action_pixels[0], scale)
        cv2.putText(tile, c.clip_id[-14:], (3, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(tile)
    h, w = tiles[0].shape[:2]
    tiles = [cv2.resize(t, (w, h)) for t in tiles]
    rows = -(-len(tiles) // columns)
    grid = np.zeros((rows * h, min(columns, len(tiles)) * w, 3), np.uint8)
    for k, t in enumerate(tiles):
        r, c = divmod(k, columns)
        grid[r * h : (r + 1) * h, c * w : (c + 1) * w] = t
    ok, png = cv2.imencode(".png", cv2.cvtColor(grid, cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError(f"{out}: PNG encoding failed")
    atomic_write_bytes(out, png.tobytes())
    return len(tiles)
