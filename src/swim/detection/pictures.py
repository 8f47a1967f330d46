"""A detector's boxes drawn on the image it saw."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from swim.atomic import atomic_path
from swim.detection.base import Detections

COLOURS = ((255, 64, 64), (64, 200, 255), (255, 210, 0), (120, 255, 120), (255, 120, 255))


def draw_detections(rgb: np.ndarray, detections: Detections, out: str | Path, truth: np.ndarray | None = None,
                    scale: int = 1) -> Path:
    """PNG of ``rgb`` (H, W, 3) uint8 (enlarged ``scale`` x) with each detection's box and ``name score``; ``truth``
    (K, 4): the true boxes, drawn in white. Written atomically; returns the path."""
    from PIL import Image, ImageDraw

    img = Image.fromarray(np.asarray(rgb, np.uint8))
    if scale > 1:
        img = img.resize((img.width * scale, img.height * scale), Image.NEAREST)
    draw = ImageDraw.Draw(img)
    W, H = img.size

    def rect(box: np.ndarray) -> list[float]:
        return [box[0] * W, box[1] * H, box[2] * W - 1, box[3] * H - 1]

    if truth is not None:
        for box in np.asarray(truth).reshape(-1, 4):
            draw.rectangle(rect(box), outline=(255, 255, 255), width=1)
    for k, (box, score, name) in enumerate(zip(detections.boxes, detections.scores, detections.names)):
        colour = COLOURS[k % len(COLOURS)]
        draw.rectangle(rect(box), outline=colour, width=2)
        draw.text((box[0] * W + 2, max(0.0, box[1] * H - 11)), f"{name} {score:.2f}", fill=colour)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        img.save(tmp, format="PNG")
    return out
