"""The learned detector from nothing, as ``swim run``'s ``detector`` stage and ``swim detector train`` make it:
labelled renders of worlds that no collection, practice or trial uses (:data:`swim.sim.truth.RENDER_SEED`,
:data:`~swim.sim.truth.HELDOUT_SEED`), the detector trained on them, and its box quality on the held-out renders,
each task's image asked for the task's own objects (:attr:`~swim.sim.tasks.base.Task.objects`)."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from swim.atomic import atomic_write_bytes
from swim.detection.config import DetectorConfig
from swim.detection.data import read_split
from swim.detection.evaluate import box_quality, describe_quality, pooled_quality
from swim.detection.learned import LearnedDetector
from swim.detection.train import train
from swim.progress import track
from swim.sim.tasks.base import get_task, task_names
from swim.sim.truth import HELDOUT_SEED, RENDER_SEED, object_vocabulary, render_labelled

#: each task's render worlds span this many seeds above the split's first
STRIDE = 2000


def render_seeds(task: str, split: str, count: int) -> range:
    """World seeds of ``task``'s ``split`` (train or heldout) renders."""
    base = {"train": RENDER_SEED, "heldout": HELDOUT_SEED}[split]
    return range(base + task_names().index(task) * STRIDE, base + task_names().index(task) * STRIDE + count)


def write_renders(folder: str | Path, tasks: Sequence[str], config: DetectorConfig) -> None:
    """``train-<task>.npz`` and ``heldout-<task>.npz`` of every task into ``folder`` (a file already there is kept:
    an interrupted stage resumes), rendered at the detector's ``input_size``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    names = object_vocabulary()
    jobs = [(t, s, n) for t in tasks for s, n in (("train", config.train.worlds_per_task), ("heldout", config.train.heldout_per_task))]
    for task, split, count in track(jobs, "render labelled worlds"):
        path = folder / f"{split}-{task}.npz"
        if path.exists():
            continue
        r = render_labelled(task, render_seeds(task, split, count), config.model.input_size, names)
        buf = io.BytesIO()
        np.savez(buf, images=r["images"], boxes=r["boxes"], visible=r["visible"], names=np.array(names),
                 task=np.array([task] * len(r["images"])))
        atomic_write_bytes(path, buf.getvalue())


def heldout_quality(detector: LearnedDetector, renders: str | Path, tasks: Sequence[str]) -> dict[str, Any]:
    """Box quality on the held-out renders (:func:`~swim.detection.evaluate.box_quality`), overall and per task."""
    out: dict[str, Any] = {}
    for task in tasks:
        d = read_split(renders, "heldout", task)
        asked = [get_task(task).objects] * len(d["images"])
        out[task] = box_quality(detector, d["images"], d["boxes"], d["visible"], list(d["names"]), asked)
    return {**pooled_quality(out.values()), "per_task": out}


def make_detector(config: DetectorConfig, tasks: Sequence[str], out: str | Path, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Renders in ``out/renders``, the detector in ``out`` (resumable), its held-out quality; returns the summary."""
    out = Path(out)
    write_renders(out / "renders", tasks, config)
    r = train(config, out / "renders", out, log=log)
    quality = heldout_quality(LearnedDetector(r.model), out / "renders", tasks)
    log(f"detector: {describe_quality(quality)}")
    return {"step": r.step, **r.metrics, "heldout": quality}
