"""Training samples for G from affordance clips on disk: first frame -> (contact points, post-grasp waypoints).

Clips are read lazily (the dataset holds only their paths), so memory does not grow with the data set.
Batches are fixed by (seed, step) alone (:class:`StepBatches`): a resumed run, or K torchrun processes
each taking their slice, see exactly the samples a single uninterrupted run would.
"""

from __future__ import annotations

import math

from pathlib import Path
from typing import Iterator

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from swim.affordance.config import AffordanceConfig
from swim.data.clips import AffordanceClip, ClipDataset, read_clip
from swim.data.npz import DataFormatError


def prepare_image(rgb: np.ndarray, size: int) -> Tensor:
    """(H, W, 3) uint8 (or float 0..1) -> (3, size, size) float32 in 0..1 (bilinear, antialiased)."""
    if rgb.ndim != 3 or rgb.shape[-1] != 3:
        raise ValueError(f"image of shape {rgb.shape}: expected (H, W, 3) RGB")
    arr = np.ascontiguousarray(rgb)
    x = torch.from_numpy(arr if arr.flags.writeable else arr.copy())
    if x.dtype == torch.uint8:
        x = x.float() / 255.0
    else:
        x = x.float()
        if not torch.isfinite(x).all():
            raise ValueError("image holds NaN or inf pixels; pass uint8 RGB or finite floats in 0..1")
    x = x.permute(2, 0, 1)[None]
    if x.shape[-2:] != (size, size):
        x = F.interpolate(x, size=(size, size), mode="bilinear", align_corners=False, antialias=True)
    return x[0].clamp(0.0, 1.0)


def resample_waypoints(points: np.ndarray, n: int) -> np.ndarray:
    """(L, 2) waypoints -> (n, 2), linearly interpolated at evenly spaced indices from the first to the last."""
    L = points.shape[0]
    if L == 1:
        return np.repeat(points, n, axis=0).astype(np.float32)
    t = np.linspace(0.0, L - 1.0, n) if n > 1 else np.array([L - 1.0])
    lo = np.floor(t).astype(int).clip(0, L - 2)
    a = (t - lo)[:, None]
    return ((1 - a) * points[lo] + a * points[lo + 1]).astype(np.float32)


def augment(
    image: np.ndarray, contacts: np.ndarray, trajectory: np.ndarray, rng: np.random.Generator, config: AffordanceConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random crop (keeping every contact inside), horizontal flip and colour jitter; points follow the pixels.

    image (H, W, 3) uint8, contacts (P, 2), trajectory (W, 2) normalised -> same shapes (the crop is resized later).
    """
    t = config.train
    H, W = image.shape[:2]
    s = rng.uniform(t.crop_scale, 1.0)
    ch, cw = max(2, int(round(s * H))), max(2, int(round(s * W)))
    cmin, cmax = contacts.min(axis=0), contacts.max(axis=0)

    def origin(size: int, full: int, lo: float, hi: float) -> int:
        first = max(0, int(np.ceil(hi * full)) - size)
        last = min(full - size, int(np.floor(lo * full)))
        if first > last:  # contacts spread wider than the crop: take all of this axis
            return -1
        return int(rng.integers(first, last + 1))

    y0, x0 = origin(ch, H, cmin[1], cmax[1]), origin(cw, W, cmin[0], cmax[0])
    if y0 < 0:
        y0, ch = 0, H
    if x0 < 0:
        x0, cw = 0, W
    image = image[y0 : y0 + ch, x0 : x0 + cw]
    scale = np.array([W / cw, H / ch], dtype=np.float32)
    shift = np.array([x0 / W, y0 / H], dtype=np.float32)
    contacts = (contacts - shift) * scale
    trajectory = (trajectory - shift) * scale
    if t.flip and rng.random() < 0.5:
        image = image[:, ::-1]
        contacts = contacts * [-1, 1] + [1, 0]
        trajectory = trajectory * [-1, 1] + [1, 0]
    if t.jitter > 0:
        j = t.jitter
        x = image.astype(np.float32)
        x = x * rng.uniform(1 - j, 1 + j)  # brightness
        mean = x.mean()
        x = (x - mean) * rng.uniform(1 - j, 1 + j) + mean  # contrast
        grey = x.mean(axis=-1, keepdims=True)
        x = (x - grey) * rng.uniform(1 - j, 1 + j) + grey  # saturation
        image = np.clip(x, 0, 255).astype(np.uint8)
    return np.ascontiguousarray(image), contacts.astype(np.float32), trajectory.astype(np.float32)


def clip_sample(clip: AffordanceClip, config: AffordanceConfig, rng: np.random.Generator | None) -> dict[str, Tensor]:
    """One training (``rng`` given: augmented) or evaluation (``rng`` None) sample of a clip.

    Returns image (3, S, S), contacts (P_max, 2), contact_mask (P_max,), trajectory (W, 2), grasp (2,)
    (a contact point plus noise, what the trajectory head is conditioned on in training) and
    aspect (H / W of the clip, for errors in fractions of the image width).
    """
    m, t = config.model, config.train
    image = clip.frames[0]
    contacts = clip.contact_points.astype(np.float32)
    traj = resample_waypoints(clip.trajectory.astype(np.float32), m.num_waypoints)
    pick_rng = rng if rng is not None else np.random.default_rng(0)
    if contacts.shape[0] > t.max_contacts:
        contacts = contacts[np.sort(pick_rng.choice(contacts.shape[0], t.max_contacts, replace=False))]
    if rng is not None:
        image, contacts, traj = augment(image, contacts, traj, rng, config)
    P = contacts.shape[0]
    padded = np.zeros((t.max_contacts, 2), np.float32)
    padded[:P] = contacts
    mask = np.zeros(t.max_contacts, bool)
    mask[:P] = True
    grasp = contacts[pick_rng.integers(P)] if rng is not None else contacts.mean(axis=0)
    if rng is not None and t.grasp_noise > 0:
        grasp = grasp + rng.normal(0.0, t.grasp_noise, 2).astype(np.float32)
    H, W = clip.image_size
    return {
        "image": prepare_image(image, m.image_size),
        "contacts": torch.from_numpy(padded),
        "contact_mask": torch.from_numpy(mask),
        "trajectory": torch.from_numpy(traj),
        "grasp": torch.from_numpy(np.asarray(grasp, np.float32)),
        "aspect": torch.tensor(H / W, dtype=torch.float32),
    }


class ClipSamples(torch.utils.data.Dataset):
    """Map-style dataset over a clip directory (its first ``train.clip_fraction`` of clips); an item is
    ``(clip index, augmentation seed or -1)``."""

    def __init__(self, root: str | Path, config: AffordanceConfig) -> None:
        self.clips = ClipDataset(root).require_nonempty()
        n = len(self.clips.paths)
        self.clips.paths = self.clips.paths[: max(1, math.ceil(config.train.clip_fraction * n))]
        self.config = config

    def __len__(self) -> int:
        return len(self.clips)

    def __getitem__(self, key: tuple[int, int]) -> dict[str, Tensor]:
        index, seed = key
        clip = read_clip(self.clips.paths[index])
        return clip_sample(clip, self.config, np.random.default_rng(seed) if seed >= 0 else None)


class StepBatches(torch.utils.data.Sampler):
    """Batches of ``(clip index, seed)`` for steps ``start..steps-1``: epoch-wise permutations fixed by the seed.

    ``part`` selects this process's slice of each global batch (see :func:`swim.training.distributed.shard_batch`).
    """

    def __init__(self, n: int, batch_size: int, seed: int, start: int, steps: int, part: slice = slice(None)) -> None:
        if n < 1:
            raise DataFormatError("no clips to train on")
        self.n, self.batch_size, self.seed, self.start, self.steps, self.part = n, batch_size, seed, start, steps, part
        self._perm: tuple[int, np.ndarray] | None = None

    def _order(self, epoch: int) -> np.ndarray:
        if self._perm is None or self._perm[0] != epoch:
            self._perm = (epoch, np.random.default_rng([self.seed, epoch]).permutation(self.n))
        return self._perm[1]

    def batch(self, step: int) -> list[tuple[int, int]]:
        pos = np.arange(step * self.batch_size, (step + 1) * self.batch_size)[self.part]
        items = []
        for j, p in zip(range(self.batch_size)[self.part], pos):
            idx = int(self._order(int(p // self.n))[p % self.n])
            seed = int(np.random.default_rng([self.seed, step, j, 7]).integers(2**62))
            items.append((idx, seed))
        return items

    def __iter__(self) -> Iterator[list[tuple[int, int]]]:
        for step in range(self.start, self.steps):
            yield self.batch(step)

    def __len__(self) -> int:
        return max(0, self.steps - self.start)
