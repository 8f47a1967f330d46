"""Pictures of G's proposals: the mixture heatmap tinted over the image, grasps as dots, post-grasp moves as lines."""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw

from swim.affordance.sample import Prediction


def draw_proposals(
    rgb: np.ndarray,
    proposals: np.ndarray,
    prediction: Prediction | None = None,
    *,
    scale: int = 4,
    box: tuple[float, float, float, float] | None = None,
) -> Image.Image:
    """rgb (H, W, 3) uint8 and proposals (N, L, 9) -> an RGB image ``scale`` times larger.

    Proposal 0 is drawn last and thicker (with ``greedy_first`` it is G's top proposal). With ``prediction``,
    the heatmap is tinted red and the keypoints are marked as white rings sized by their weight.
    """
    H, W = rgb.shape[:2]
    base = rgb.astype(np.float32)
    if prediction is not None and box is None:
        heat = np.asarray(Image.fromarray((prediction.heatmap / max(prediction.heatmap.max(), 1e-12) * 255).astype(np.uint8)).resize((W, H), Image.BILINEAR), np.float32) / 255.0
        base = base * (1 - 0.5 * heat[..., None]) + np.array([255.0, 0.0, 0.0]) * 0.5 * heat[..., None]
    img = Image.fromarray(base.clip(0, 255).astype(np.uint8)).resize((W * scale, H * scale), Image.NEAREST)
    draw = ImageDraw.Draw(img)
    sx, sy = W * scale, H * scale
    if box is not None:
        draw.rectangle([box[0] * sx, box[1] * sy, box[2] * sx, box[3] * sy], outline=(255, 255, 0), width=1)
    for i in list(range(len(proposals)))[::-1]:
        pts = [(float(a[3]) * sx, float(a[4]) * sy) for a in proposals[i]]
        top = i == 0
        colour = (0, 255, 255) if top else (60, 140, 255)
        if len(pts) > 1:
            draw.line(pts, fill=colour, width=3 if top else 1)
        r = 4 if top else 2
        x, y = pts[0]
        draw.ellipse([x - r, y - r, x + r, y + r], fill=(255, 255, 0) if top else (255, 200, 0))
    if prediction is not None:
        for (u, v), w in zip(prediction.keypoints, prediction.weights):
            r = 2 + 8 * float(w)
            draw.ellipse([u * sx - r, v * sy - r, u * sx + r, v * sy + r], outline=(255, 255, 255), width=1)
    return img
