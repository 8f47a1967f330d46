"""A detector's boxes drawn on the image it saw."""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from swim.atomic import atomic_path
from swim.detection.base import Detections

COLOURS = ((255, 64, 64), (64, 200, 255), (255, 210, 0), (120, 255, 120), (255, 120, 255))
CROP_COLOURS = ((255, 255, 255), (255, 140, 0), (160, 255, 160))


def draw_detections(rgb: np.ndarray, detections: Detections, out: str | Path, truth: np.ndarray | None = None,
                    scale: int = 1, crops: Mapping[str, tuple[float, float, float, float]] | None = None,
                    goal: np.ndarray | None = None) -> Path:
    """PNG of ``rgb`` (H, W, 3) uint8 (enlarged ``scale`` x) with each detection's box and ``name score``; ``truth``
    (K, 4): the true boxes, drawn in white; ``crops``: labelled normalised boxes drawn dashed (G's crops); ``goal``
    (H, W, 3): the goal image beside the view, with the same boxes. Written atomically; returns the path."""
    from PIL import Image

    panels = [_panel(rgb, detections, truth, scale, crops)]
    if goal is not None:
        panels.append(_panel(goal, detections, truth, scale, crops))
    img = Image.fromarray(np.concatenate(panels, axis=1))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        img.save(tmp, format="PNG")
    return out


def _panel(rgb: np.ndarray, detections: Detections, truth: np.ndarray | None, scale: int,
           crops: Mapping[str, tuple[float, float, float, float]] | None) -> np.ndarray:
    """(H x scale, W x scale, 3) uint8: ``rgb`` with the boxes of :func:`draw_detections` drawn on it."""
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
    for k, (label, box) in enumerate((crops or {}).items()):
        colour = CROP_COLOURS[k % len(CROP_COLOURS)]
        x0, y0, x1, y1 = rect(np.asarray(box))
        for a in np.arange(x0, x1, 8.0):  # dashed: crops are not detections
            draw.line([(a, y0), (min(a + 4, x1), y0)], fill=colour, width=2)
            draw.line([(a, y1), (min(a + 4, x1), y1)], fill=colour, width=2)
        for a in np.arange(y0, y1, 8.0):
            draw.line([(x0, a), (x0, min(a + 4, y1))], fill=colour, width=2)
            draw.line([(x1, a), (x1, min(a + 4, y1))], fill=colour, width=2)
        draw.text((x0 + 2, min(y1 + 2, H - 11)), label, fill=colour)
    return np.asarray(img)
