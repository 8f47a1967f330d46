"""Clip sampling: which frames of an annotated segment extraction looks at, and which segments a shard owns."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence, TypeVar

from swim.errors import UserError
from swim.video.annotations import EpicAction

T = TypeVar("T")


@dataclass(frozen=True)
class ClipWindow:
    """Frames ``start..stop`` inclusive of one segment (1-indexed), cut to at most ``max_frames``."""

    start: int
    stop: int

    @property
    def frames(self) -> range:
        return range(self.start, self.stop + 1)


def clip_window(action: EpicAction, max_frames: int = 0) -> ClipWindow:
    """The clip of ``action``: its whole segment, or its first ``max_frames`` frames when ``max_frames`` > 0."""
    stop = action.stop_frame if max_frames <= 0 else min(action.stop_frame, action.start_frame + max_frames - 1)
    return ClipWindow(action.start_frame, stop)


def parse_shard(spec: str) -> tuple[int, int]:
    """``"i/n"`` -> (i, n) with 0 <= i < n."""
    try:
        i_s, n_s = spec.split("/")
        i, n = int(i_s), int(n_s)
    except ValueError:
        raise UserError(f"--shard {spec!r}: expected i/n, e.g. 0/4") from None
    if n < 1 or not 0 <= i < n:
        raise UserError(f"--shard {spec!r}: need n >= 1 and 0 <= i < n")
    return i, n


def shard_items(items: Sequence[T], shard: int, num_shards: int) -> list[T]:
    """Every ``num_shards``-th item starting at ``shard``: shards are disjoint and cover ``items``."""
    return [x for k, x in enumerate(items) if k % num_shards == shard]
