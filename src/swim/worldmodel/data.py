"""Training sequences for W, streamed from the on-disk formats, and their batching.

* :class:`ClipSequences`: affordance clips -> (I0, a^g, I_t1[, a^pg, I_t2]) with m = 0; depth and
  rotation of each action are sampled at load time, as the paper does.
* :class:`EpisodeSequences`: robot episodes -> windows of ``seq_len`` frames with their actions, and an
  optional per-frame reward and the goal image it measures (``reward_fn``) for the reward head.

A source keeps only file paths: one sequence is read from disk when asked for, so memory does not
grow with the number of clips or episodes. Randomness (window offsets, sampled depth/rotation) comes
from the generator the caller passes, so a batch is a pure function of (seed, step, position).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol, Sequence

import cv2
import numpy as np
import torch

from swim import actions as A
from swim.data.clips import ClipDataset
from swim.data.episodes import Episode, EpisodeDataset, is_unstable
from swim.data.npz import DataFormatError


@dataclass
class SequenceItem:
    """One sequence: frames (T, S, S, 3) uint8, actions (T-1, 9) float32, optional reward/reward_mask (T,)
    and the goal image (S, S, 3) uint8 the reward measures progress to."""

    frames: np.ndarray
    actions: np.ndarray
    reward: np.ndarray | None = None
    reward_mask: np.ndarray | None = None
    source: str = ""
    goal: np.ndarray | None = None


class SequenceSource(Protocol):
    max_frames: int

    def __len__(self) -> int: ...

    def load(self, index: int, rng: np.random.Generator) -> SequenceItem: ...

    def check(self) -> None:
        """Read every item once; raises the reader's error (naming the file) on bad data."""
        ...


def resize_frames(frames: np.ndarray, size: int) -> np.ndarray:
    """(T, H, W, 3) uint8 -> (T, size, size, 3) uint8 (area interpolation when shrinking)."""
    if frames.shape[1:3] == (size, size):
        return frames
    interp = cv2.INTER_AREA if frames.shape[1] > size else cv2.INTER_LINEAR
    return np.stack([cv2.resize(f, (size, size), interpolation=interp) for f in frames])


def to_model_images(frames: np.ndarray, size: int) -> torch.Tensor:
    """HWC uint8 frames (..., H, W, 3) -> the model's channels-first uint8 tensor (..., 3, size, size)."""
    frames = np.asarray(frames)
    if frames.dtype != np.uint8 or frames.ndim < 3 or frames.shape[-1] != 3:
        raise DataFormatError(f"frames: shape {frames.shape} dtype {frames.dtype}, expected (..., H, W, 3) uint8")
    lead = frames.shape[:-3]
    flat = resize_frames(frames.reshape(-1, *frames.shape[-3:]), size)
    return torch.from_numpy(np.ascontiguousarray(flat.transpose(0, 3, 1, 2))).reshape(*lead, 3, size, size)


class ClipSequences:
    """Human affordance clips as world-model sequences of 2-3 frames, all actions mode 0."""

    max_frames = 3

    def __init__(self, root: str, image_size: int, depth_range: tuple[float, float] = (0.3, 1.2)) -> None:
        self.data = ClipDataset(root).require_nonempty()
        self.image_size = image_size
        self.depth_range = depth_range

    def __len__(self) -> int:
        return len(self.data)

    def check(self) -> None:
        """Read and validate every clip, so that bad data stops a run before it writes anything."""
        self.data.check()

    def load(self, index: int, rng: np.random.Generator) -> SequenceItem:
        clip = self.data[index]
        n = clip.action_pixels.shape[0]
        depth = rng.uniform(*self.depth_range, size=n).astype(np.float32)
        rotation = A.sample_rotation(rng, n, A.HUMAN)
        acts = A.affordance(np.clip(clip.action_pixels, 0.0, 1.0), depth, rotation)
        return SequenceItem(resize_frames(clip.frames, self.image_size), acts, source=str(self.data.paths[index]))


RewardFn = Callable[[int, Episode], "tuple[np.ndarray, np.ndarray, np.ndarray | None] | None"]


class EpisodeSequences:
    """Robot episodes as windows of at most ``seq_len`` frames (a random window of longer episodes).

    ``reward_fn(index, episode)`` may return (reward (T+1,), mask (T+1,) bool, goal (H, W, 3) uint8 or None):
    a label per frame, e.g. the goal distance of each frame, and the goal image it was measured to (what a
    goal-conditioned reward head sees beside the features); None trains no reward there."""

    def __init__(self, roots: Sequence[str], image_size: int, seq_len: int, reward_fn: RewardFn | None = None) -> None:
        self.data = EpisodeDataset(*roots).require_nonempty()
        # an episode that ended in a simulator blow-up is no data: its last frame shows the state MuJoCo reset to
        self.keep = [i for i in range(len(self.data)) if not is_unstable(self.data.meta(i))]
        if not self.keep:
            raise DataFormatError(f"{', '.join(map(str, roots))}: every episode ended in a simulator blow-up "
                                  "(info['unstable']); collect again")
        self.image_size = image_size
        self.max_frames = seq_len
        self.reward_fn = reward_fn

    def __len__(self) -> int:
        return len(self.keep)

    def check(self) -> None:
        """Read and validate every episode (NaN actions, truncated files, ...) before a run writes anything."""
        self.data.check()

    def load(self, index: int, rng: np.random.Generator) -> SequenceItem:
        i = self.keep[index]
        ep = self.data[i]
        frames = ep.rgb.shape[0]
        start = int(rng.integers(0, frames - self.max_frames + 1)) if frames > self.max_frames else 0
        return self._item(i, ep, start, min(frames, start + self.max_frames))

    def whole(self, index: int) -> SequenceItem:
        """Episode ``index`` (of the stable ones) from its first frame to its last, whatever ``seq_len``."""
        i = self.keep[index]
        ep = self.data[i]
        return self._item(i, ep, 0, ep.rgb.shape[0])

    def _item(self, index: int, ep: Episode, start: int, stop: int) -> SequenceItem:
        frames = ep.rgb.shape[0]
        reward = rmask = goal = None
        if self.reward_fn is not None:
            out = self.reward_fn(index, ep)
            if out is not None:
                r, m, g = np.asarray(out[0]), np.asarray(out[1]), out[2]
                if r.shape != (frames,) or m.shape != (frames,):
                    raise DataFormatError(
                        f"{self.data.paths[index]}: reward_fn gave shapes {r.shape}, {m.shape}; expected ({frames},) each"
                    )
                reward, rmask = r[start:stop].astype(np.float32), m[start:stop].astype(bool)
                if g is not None:
                    g = np.asarray(g)
                    if g.dtype != np.uint8 or g.ndim != 3 or g.shape[-1] != 3:
                        raise DataFormatError(f"{self.data.paths[index]}: reward_fn gave a goal image of shape {g.shape} "
                                              f"dtype {g.dtype}; expected (H, W, 3) uint8")
                    goal = resize_frames(g[None], self.image_size)[0]
        return SequenceItem(resize_frames(ep.rgb[start:stop], self.image_size), ep.actions[start:stop - 1].astype(np.float32),
                            reward, rmask, source=str(self.data.paths[index]), goal=goal)


def collate(items: Sequence[SequenceItem]) -> dict[str, torch.Tensor]:
    """Pad sequences to the longest: images (B, T, 3, S, S) uint8, actions (B, T-1, 9), mask (B, T),
    reward / reward_mask (B, T) when any item has a reward, and goal (B, 3, S, S) uint8 when any has a goal
    (every item with a reward must then have one)."""
    if not items:
        raise DataFormatError("collate: no sequences")
    T = max(it.frames.shape[0] for it in items)
    B, S = len(items), items[0].frames.shape[1]
    images = np.zeros((B, T, S, S, 3), np.uint8)
    acts = np.zeros((B, T - 1, A.DIM), np.float32)
    mask = np.zeros((B, T), bool)
    reward = np.zeros((B, T), np.float32)
    rmask = np.zeros((B, T), bool)
    for b, it in enumerate(items):
        n = it.frames.shape[0]
        if it.frames.shape[1:] != (S, S, 3) or it.actions.shape != (n - 1, A.DIM):
            raise DataFormatError(f"{it.source}: frames {it.frames.shape} / actions {it.actions.shape} do not match")
        images[b, :n], acts[b, : n - 1], mask[b, :n] = it.frames, it.actions, True
        if it.reward is not None:
            reward[b, :n], rmask[b, :n] = it.reward, it.reward_mask
    batch = {
        "images": torch.from_numpy(images).permute(0, 1, 4, 2, 3).contiguous(),
        "actions": torch.from_numpy(acts),
        "mask": torch.from_numpy(mask),
    }
    if any(it.reward is not None for it in items):
        batch["reward"], batch["reward_mask"] = torch.from_numpy(reward), torch.from_numpy(rmask)
    if any(it.goal is not None for it in items):
        lacking = [it.source for it in items if it.reward is not None and it.goal is None]
        if lacking:
            raise DataFormatError(f"{lacking[0]}: reward labels without a goal image beside sequences that have one; "
                                  "label every episode with its goal (recompute the reward labels)")
        goals = np.zeros((B, S, S, 3), np.uint8)
        for b, it in enumerate(items):
            if it.goal is not None:
                goals[b] = it.goal
        batch["goal"] = torch.from_numpy(goals).permute(0, 3, 1, 2).contiguous()
    return batch


def batch_positions(n: int, batch_size: int, step: int, seed: int) -> np.ndarray:
    """Dataset indices of global batch ``step``: consecutive slices of per-epoch permutations (seeded),
    so every sequence is seen once per epoch and the order depends only on (seed, step)."""
    if n == 0:
        raise DataFormatError("empty data set: nothing to train on")
    pos = np.arange(step * batch_size, (step + 1) * batch_size)
    out = np.empty(batch_size, np.int64)
    for epoch in np.unique(pos // n):
        perm = np.random.default_rng([seed, int(epoch)]).permutation(n)
        sel = pos // n == epoch
        out[sel] = perm[pos[sel] % n]
    return out


def sample_rng(seed: int, step: int, position: int) -> np.random.Generator:
    """The generator of the sequence at ``position`` of global batch ``step`` (rank-independent)."""
    return np.random.default_rng([seed, step, position, 1])


def sample_noise(seed: int, step: int, position: int, frames: int, width: int, kind: str) -> torch.Tensor:
    """Posterior sampling noise (frames, width) of one sequence, a function of (seed, step, position)."""
    g = torch.Generator().manual_seed(int(np.random.default_rng([seed, step, position, 2]).integers(2**62)))
    return torch.randn(frames, width, generator=g) if kind == "gaussian" else torch.rand(frames, width, generator=g)
