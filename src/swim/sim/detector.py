"""A stand-in for an object detector (the paper crops G's input around the object Detic or 100DoH finds).

:func:`detect` returns the boxes of the task's objects in the camera image as a detector would: for each
of the task's :meth:`~swim.sim.tasks.base.Task.targets` bodies that is visible (the two vegetables are two
detections), the extent of its pixels, moved and resized by a detector's error (centre noise and a
log-normal scale error, as a fraction of the box size).
It reads the simulator's state, so it is **privileged**: results that use it say so, and a variant that
needs no simulator state (:func:`swim.agents.region.goal_region`) is measured beside it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from swim.camera import project

if TYPE_CHECKING:
    from swim.sim.world import World

Box = tuple[float, float, float, float]

def object_boxes(world: World) -> list[Box]:
    """(u0, v0, u1, v1) normalised extent of the visible pixels of each visible target body, in the task's
    order; a task whose targets are all hidden gives the extent of their geometry's projection instead."""
    m = world.model
    seg = world.renderer.segment(world.data, world.camera_id)
    H, W = seg.shape
    boxes = []
    for name in world.task.targets():
        body = m.body(name).id
        rows, cols = np.nonzero(np.isin(seg, np.flatnonzero(m.geom_bodyid == body)))
        if len(rows):
            boxes.append((cols.min() / W, rows.min() / H, (cols.max() + 1) / W, (rows.max() + 1) / H))
    return boxes or [_projected_box(world)]


_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)


def _projected_box(world: World) -> Box:
    """The image extent of the target bodies' geoms (their bounding boxes' corners projected), clipped."""
    m, d = world.model, world.data
    bodies = {m.body(name).id for name in world.task.targets()}
    points = []
    for g in range(m.ngeom):
        if m.geom_bodyid[g] not in bodies or m.geom_rgba[g, 3] == 0:
            continue
        centre, half = m.geom_aabb[g, :3], m.geom_aabb[g, 3:]
        local = centre + _CORNERS * half
        points.append(d.geom_xpos[g] + local @ d.geom_xmat[g].reshape(3, 3).T)
    if not points:
        raise ValueError(f"task {world.task.name}: its target bodies {world.task.targets()} have no visible geometry")
    base = np.stack([world.robot.to_base(p) for p in np.concatenate(points)])
    uv, _ = project(base, world.intrinsics(), world.extrinsics())
    lo, hi = np.clip(uv.min(0), 0.0, 1.0), np.clip(uv.max(0), 0.0, 1.0)
    return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


def detect(world: World, rng: np.random.Generator, centre_noise: float = 0.1, scale_noise: float = 0.15) -> np.ndarray:
    """(K, 4) boxes of the visible targets with a detector's error: each centre moved by N(0, ``centre_noise``
    * size) per axis, each size scaled by exp(N(0, ``scale_noise``)); clipped to the image."""
    out = []
    for u0, v0, u1, v1 in object_boxes(world):
        size = np.array([u1 - u0, v1 - v0])
        centre = np.array([u0 + u1, v0 + v1]) / 2 + rng.normal(0.0, centre_noise, 2) * size
        half = size / 2 * np.exp(rng.normal(0.0, scale_noise))
        out.append(np.concatenate([np.clip(centre - half, 0.0, 1.0), np.clip(centre + half, 0.0, 1.0)]))
    return np.stack(out)
