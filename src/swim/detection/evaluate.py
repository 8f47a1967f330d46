"""Box quality of a detector on labelled images: hit rate at IoU >= 0.5 and centre error, per object name; pooled
over tasks or seeds, and in words."""

from __future__ import annotations

from typing import Any, Iterable, Mapping, Sequence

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


def pooled_quality(qualities: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """``hit_rate``, ``centre_error`` (and ``mean_iou`` where every part has it) over several qualities (of tasks, or of
    seeds' runs), each weighted by its ``objects``; the parts without objects are left out."""
    parts = [q for q in qualities if q.get("objects")]
    n = sum(int(q["objects"]) for q in parts)
    if not n:
        return {"hit_rate": float("nan"), "centre_error": float("nan"), "objects": 0}
    keys = ["hit_rate", "centre_error"] + (["mean_iou"] if all("mean_iou" in q for q in parts) else [])
    return {**{k: sum(float(q[k]) * int(q["objects"]) for q in parts) / n for k in keys}, "objects": n}


def pooled_over_seeds(per_seed: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """Several runs' held-out qualities (``swim.eval.detector.heldout_quality``: overall and ``per_task``), keyed by
    seed, as one: pooled overall and per task, each seed's overall in ``per_seed``; empty when a run trained none."""
    qualities = list(per_seed.values())
    if not qualities or not all(qualities):
        return {}
    tasks = [t for t in qualities[0].get("per_task", {}) if all(t in q.get("per_task", {}) for q in qualities)]
    return {**pooled_quality(qualities), "per_task": {t: pooled_quality([q["per_task"][t] for q in qualities]) for t in tasks},
            "per_seed": {s: pooled_quality([q]) for s, q in per_seed.items()}}


def describe_quality(quality: Mapping[str, Any]) -> str:
    """One line of a held-out quality: hit rate at IoU >= 0.5, centre error and the objects it counts."""
    return (f"held-out hit rate {quality['hit_rate']:.2f} at IoU >= 0.5, centre error {quality['centre_error']:.3f} "
            f"of the image side ({quality['objects']} objects)")
