"""Box quality of a detector on labelled images: hit rate at IoU >= 0.5 and centre error, per object name."""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from swim.detection.base import Detector, box_iou


def box_quality(detector: Detector, images: np.ndarray, boxes: np.ndarray, visible: np.ndarray,
                names: Sequence[str], asked: Sequence[Sequence[str]]) -> dict[str, Any]:
    """``images`` (N, H, W, 3) uint8 labelled with ``boxes`` (N, K, 4) and ``visible`` (N, K) for the K ``names``;
    image i is asked for the names ``asked[i]`` (the task's objects). Returns ``hit_rate`` (IoU >= 0.5), ``mean_iou``
    and ``centre_error`` (mean distance between centres, a fraction of the image side) over every visible asked
    object, and the same per name under ``per_name``."""
    rows: dict[str, list[tuple[float, float]]] = {}
    for i, want in enumerate(asked):
        want = [n for n in want if visible[i, list(names).index(n)]]
        if not want:
            continue
        det = detector.detect(images[i], want)
        for n, box in zip(want, det.boxes):
            truth = boxes[i, list(names).index(n)]
            centre = np.linalg.norm((box[:2] + box[2:]) / 2 - (truth[:2] + truth[2:]) / 2)
            rows.setdefault(n, []).append((float(box_iou(box, truth)), float(centre)))

    def summary(r: list[tuple[float, float]]) -> dict[str, float]:
        iou, err = np.array(r).T
        return {"hit_rate": float((iou >= 0.5).mean()), "mean_iou": float(iou.mean()), "centre_error": float(err.mean()),
                "objects": len(r)}

    every = [x for r in rows.values() for x in r]
    return {**(summary(every) if every else {"hit_rate": float("nan"), "objects": 0}),
            "per_name": {n: summary(r) for n, r in sorted(rows.items())}}
