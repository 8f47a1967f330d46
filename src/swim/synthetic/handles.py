"""Toy affordance clips for tests, benchmarks and learning curves (NOT the synthetic human set of ``swim extract``).

Each clip: a noisy background, a few distractor boxes, and one object (a box) carrying a handle (a bar
of a bright colour). The contacts lie along the handle; the hand then pulls: a horizontal handle (a
drawer) downwards, a vertical handle (a door) away from the door's middle. The labels are therefore a
function of the image that G can learn, and the handle's place varies, so memorising a mean fails.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from swim.data.clips import AffordanceClip, ClipWriter


def toy_clip(rng: np.random.Generator, clip_id: str, size: int = 64) -> AffordanceClip:
    """One toy clip with (2, size, size, 3) frames (labels in the module docstring)."""
    S = size
    img = (rng.uniform(40, 120, 3)[None, None] + rng.normal(0, 8, (S, S, 3))).clip(0, 255)
    for _ in range(int(rng.integers(1, 4))):  # distractors, no handle
        w, h = rng.integers(S // 8, S // 4, 2)
        x, y = rng.integers(0, S - w), rng.integers(0, S - h)
        img[y : y + h, x : x + w] = rng.uniform(60, 200, 3)
    bw, bh = rng.integers(S // 3, S // 2 + 1, 2)
    bx, by = int(rng.integers(2, S - bw - 2)), int(rng.integers(2, S - bh - 2))
    img[by : by + bh, bx : bx + bw] = rng.uniform(120, 220, 3)
    handle_colour = np.array([230.0, 40.0, 40.0]) if rng.random() < 0.5 else np.array([40.0, 220.0, 60.0])
    drawer = rng.random() < 0.5
    thick = max(2, S // 32)
    if drawer:  # horizontal bar in the upper part of the box
        length = int(bw * 0.6)
        hx, hy = bx + (bw - length) // 2, by + int(bh * rng.uniform(0.2, 0.5))
        img[hy : hy + thick, hx : hx + length] = handle_colour
        ends = np.array([[hx, hy + thick / 2], [hx + length, hy + thick / 2]])
        direction = np.array([0.0, 1.0])
    else:  # vertical bar near the left or right edge; the door opens away from its middle
        length = int(bh * 0.6)
        right = rng.random() < 0.5
        hx = bx + (bw - 2 * thick - 2 if right else thick + 2)
        hy = by + (bh - length) // 2
        img[hy : hy + length, hx : hx + thick] = handle_colour
        ends = np.array([[hx + thick / 2, hy], [hx + thick / 2, hy + length]])
        direction = np.array([1.0 if right else -1.0, 0.0])
    n_contacts = int(rng.integers(3, 7))
    t = np.sort(rng.uniform(0.1, 0.9, n_contacts))[:, None]
    contacts = ((1 - t) * ends[0] + t * ends[1]) / S
    start = contacts.mean(axis=0)
    reach = rng.uniform(0.15, 0.3)
    steps = np.linspace(0.25, 1.0, 4)[:, None]
    trajectory = np.clip(start + steps * reach * direction, 0.0, 1.0)
    frame0 = img.astype(np.uint8)
    frame1 = frame0.copy()  # a dark "hand" over the contact
    cx, cy = (start * S).astype(int)
    frame1[max(0, cy - 3) : cy + 4, max(0, cx - 3) : cx + 4] = (90, 60, 50)
    return AffordanceClip(
        clip_id=clip_id,
        frames=np.stack([frame0, frame1]),
        contact_points=contacts.astype(np.float32),
        trajectory=trajectory.astype(np.float32),
        action_pixels=start[None].astype(np.float32),
        keyframe_index=np.array([0, 10], np.int64),
        meta={"source": "swim.synthetic.handles", "verb": "pull", "noun": "drawer" if drawer else "door"},
    )


def write_toy_clips(root: str | Path, n: int, size: int = 64, seed: int = 0, shard: int = 0) -> list[Path]:
    """Write ``n`` toy clips into the clip directory ``root`` (format ``swim.clips``); returns their paths."""
    rng = np.random.default_rng(seed)
    writer = ClipWriter(root, shard=shard, source="swim.synthetic.handles")
    return [writer.write(toy_clip(rng, f"toy-{seed}-{i:06d}", size)) for i in range(n)]
