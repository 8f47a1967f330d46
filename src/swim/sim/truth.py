"""Boxes from the simulator's truth: the labels of the detector's training renders, and the privileged stand-in.

* :func:`object_boxes`: the extent of each whole object's visible pixels in a segmentation (the body named in the
  task's ``scene_objects`` and every body under it: the cabinet with its door, the drawer unit with its drawer),
  as a person names and an open-vocabulary detector boxes them. They label :func:`render_labelled`'s images,
  which train :mod:`swim.detection.learned` in worlds that no collection, practice or trial uses.
* :func:`detect`: the **privileged** stand-in (``region.source = truth``, an ablation): the boxes of the task's
  :meth:`~swim.sim.tasks.base.Task.targets` bodies, the very part the task moves (the cabinet's door, the drawer's
  front), with a detector's error. It reads the simulator's state; results that use it say so.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import numpy as np

from swim.camera import project

if TYPE_CHECKING:
    from swim.sim.world import World

Box = tuple[float, float, float, float]

#: world seeds of the detector's training renders and of its held-out check: below the trials' (100_000 and up,
#: swim.agents.deploy.DEPLOY_SEED) and above every collection's (task k: k * 1000 + seed + i)
RENDER_SEED = 50_000
HELDOUT_SEED = 70_000


def object_vocabulary() -> tuple[str, ...]:
    """Every whole object's name over the registered tasks' scenes, sorted: the learned detector's classes."""
    from swim.sim.tasks.base import TASKS, task_names

    task_names()
    return tuple(sorted({n for t in TASKS.values() for n in t.scene_objects}))


def _subtree(world: World, root: str) -> np.ndarray:
    """Ids of the geoms of body ``root`` and of every body under it."""
    m = world.model
    rid = m.body(root).id
    bodies = []
    for b in range(m.nbody):
        x = b
        while x not in (0, rid):
            x = int(m.body_parentid[x])
        if x == rid:
            bodies.append(b)
    return np.flatnonzero(np.isin(m.geom_bodyid, bodies))


def object_boxes(world: World, seg: np.ndarray, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """(K, 4) normalised boxes of the visible pixels of each named whole object (:attr:`Task.scene_objects`) in
    the geom segmentation ``seg`` (H, W), and (K,) bool: visible (boxes of hidden objects are zeros)."""
    H, W = seg.shape
    objects = world.task.scene_objects
    boxes, visible = np.zeros((len(names), 4)), np.zeros(len(names), bool)
    for k, name in enumerate(names):
        if name not in objects:
            continue
        rows, cols = np.nonzero(np.isin(seg, _subtree(world, objects[name])))
        if len(rows):
            boxes[k] = (cols.min() / W, rows.min() / H, (cols.max() + 1) / W, (rows.max() + 1) / H)
            visible[k] = True
    return boxes, visible


def render_labelled(task: str, seeds: Sequence[int], size: int, names: Sequence[str]) -> dict[str, np.ndarray]:
    """The first view of each world seed of ``task`` at ``size`` x ``size`` pixels with its whole-object labels:
    ``images`` (N, size, size, 3) uint8, ``boxes`` (N, K, 4), ``visible`` (N, K) bool for the K ``names``."""
    from swim.sim.tasks.base import get_task
    from swim.sim.world import World

    world = World(get_task(task), size)
    try:
        images, boxes, visible = [], [], []
        for seed in seeds:
            world.reset(int(seed))
            images.append(world.observe()["rgb"])
            b, v = object_boxes(world, world.renderer.segment(world.data, world.camera_id), names)
            boxes.append(b)
            visible.append(v)
    finally:
        world.close()
    return {"images": np.stack(images), "boxes": np.stack(boxes), "visible": np.stack(visible)}


def part_boxes(world: World) -> list[Box]:
    """(u0, v0, u1, v1) normalised extent of the visible pixels of each visible target body (the part the task
    moves), in the task's order; a task whose targets are all hidden gives the extent of their geometry's projection."""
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
    """The privileged stand-in: (K, 4) boxes of the visible target parts with a detector's error: each centre moved
    by N(0, ``centre_noise`` * size) per axis, each size scaled by exp(N(0, ``scale_noise``)); clipped to the image."""
    out = []
    for u0, v0, u1, v1 in part_boxes(world):
        size = np.array([u1 - u0, v1 - v0])
        centre = np.array([u0 + u1, v0 + v1]) / 2 + rng.normal(0.0, centre_noise, 2) * size
        half = size / 2 * np.exp(rng.normal(0.0, scale_noise))
        out.append(np.concatenate([np.clip(centre - half, 0.0, 1.0), np.clip(centre + half, 0.0, 1.0)]))
    return np.stack(out)
