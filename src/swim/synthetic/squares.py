"""Small synthetic clip and episode sets where actions determine what the next frame shows.

A coloured square on a coloured background: a mode-0 action moves the square to the action's pixel
(its size shrinks with depth), a mode-1 action shifts it by the Cartesian delta (dx, dy) (2 image
widths per metre). Human clips and robot episodes share the square world, but their colours only partly overlap and
only the episodes hold Cartesian (mode-1) actions, so a model pre-trained on the clips has learnt the
affordance dynamics but not the robot scene: the fine-tuning test of the paper in miniature. For tests, benchmarks and docs; the real sets come from ``swim extract``
and ``swim collect``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from swim import actions as A
from swim.camera import Extrinsics, Intrinsics
from swim.data.clips import AffordanceClip, ClipWriter
from swim.data.episodes import Episode, EpisodeWriter


def render(pos: np.ndarray, depth: float, size: int, fg: np.ndarray, bg: np.ndarray) -> np.ndarray:
    """(size, size, 3) uint8: a square centred at normalised ``pos`` (u, v), side ~ 0.25 / depth of the image."""
    img = np.empty((size, size, 3), np.uint8)
    img[:] = bg
    half = max(1, int(round(size * 0.12 / max(depth, 0.3))))
    cx, cy = int(round(pos[0] * (size - 1))), int(round(pos[1] * (size - 1)))
    img[max(0, cy - half) : cy + half + 1, max(0, cx - half) : cx + half + 1] = fg
    return img


def write_clips(root: str | Path, n: int, size: int = 64, seed: int = 0) -> Path:
    """``n`` clips of 3 keyframes (a^g, a^pg move the square; depth fixed at 0.8 m since clips hold none)."""
    rng = np.random.default_rng(seed)
    writer = ClipWriter(root)
    for i in range(n):
        fg, bg = rng.integers(128, 256, 3), rng.integers(0, 96, 3)
        pts = rng.uniform(0.15, 0.85, (3, 2)).astype(np.float32)
        frames = np.stack([render(p, 0.8, size, fg, bg) for p in pts])
        writer.write(AffordanceClip(f"clip_{i:05d}", frames, pts[1:2], pts[2:3], pts[1:], np.arange(3) * 10,
                                    {"source": "swim.synthetic.squares"}))
    return Path(root)


def write_episodes(root: str | Path, n: int, size: int = 64, steps: tuple[int, int] = (2, 7), seed: int = 1,
                   robot: str = "franka") -> Path:
    """``n`` episodes of ``steps[0]`` mode-0 then ``steps[1]`` mode-1 actions (T = sum(steps))."""
    rng = np.random.default_rng(seed)
    writer = EpisodeWriter(root)
    spec = A.spec_for(robot)
    for i in range(n):
        # the robot scene: the same kind of square on a table, in colours that only partly overlap the clips'
        fg, bg = rng.integers(96, 256, 3), rng.integers(32, 144, 3)
        pos, depth = rng.uniform(0.2, 0.8, 2), 0.8
        frames, acts = [render(pos, depth, size, fg, bg)], []
        for k in range(sum(steps)):
            if k < steps[0]:
                pix = rng.uniform(0.15, 0.85, 2).astype(np.float32)
                depth = float(rng.uniform(0.5, 1.1))
                acts.append(A.affordance(pix, depth, A.sample_rotation(rng, 1, spec)[0]))
                pos = pix.astype(np.float64)
            else:
                delta = A.sample_delta(rng, 1, spec=spec)[0]
                acts.append(A.cartesian(delta))
                pos = np.clip(pos + 2.0 * delta[:2], 0.05, 0.95)
            frames.append(render(pos, depth, size, fg, bg))
        rgb = np.stack(frames)
        writer.append(Episode(rgb, np.full(rgb.shape[:3], depth, np.float32), np.stack(acts),
                              Intrinsics.from_fovy(60, size, size), Extrinsics(np.eye(4)), robot, "synthetic",
                              seed * 1000 + i, False, ["ok"] * len(acts), policy="synthetic"))
    return Path(root)
