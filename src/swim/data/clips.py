"""Affordance clips on disk (format ``swim.clips``, version 1): what extraction writes, G and W read.

A directory ``CLIPS/`` holds ``format.json`` and shard folders ``shard-00000/`` ... (one per
``--shard i/n`` job, so job arrays never write the same folder); each holds one record per clip,
``<clip_id>.npz``, written atomically, so an interrupted extraction resumes by skipping clips whose
record exists. Fields of a record (all pixels normalised 0..1 in the *first* frame's coordinates,
camera motion removed):

==============  ===================  ==========================================================
field           shape, dtype         meaning
==============  ===================  ==========================================================
frames          (K, H, W, 3) uint8   keyframes I0, I_t1 (contact), I_t2 (post-grasp); K = 2 or 3
contact_points  (P, 2) float32       grasp points p^g on the object (P >= 1)
trajectory      (L, 2) float32       post-grasp hand waypoints p^pg after contact (L >= 1)
action_pixels   (K-1, 2) float32     pixel of each action a^g, a^pg between keyframes (eq. 1, m = 0)
keyframe_index  (K,) int64           frame numbers of the keyframes in the source video
meta            JSON str             clip_id, video_id, participant_id, narration, verb, noun, source
==============  ===================  ==========================================================

Depth and rotation of the actions are not stored: they are sampled at training time, as the paper does.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swim.data.npz import DataFormatError, Record, RecordDataset, check_format, write_format, write_record
from swim.errors import reason

FORMAT = "swim.clips"
VERSION = 1
_FIELDS = ("frames", "contact_points", "trajectory", "action_pixels", "keyframe_index")
_SHARD = re.compile(r"^shard-(\d{5})$")
_CLIP_ID = re.compile(r"^[A-Za-z0-9_.-]+$")


@dataclass
class AffordanceClip:
    """One affordance clip (shapes in the module docstring)."""

    clip_id: str
    frames: np.ndarray
    contact_points: np.ndarray
    trajectory: np.ndarray
    action_pixels: np.ndarray
    keyframe_index: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, source: str | None = None) -> None:
        src = source or f"clip {self.clip_id}"
        if not _CLIP_ID.match(self.clip_id):
            raise DataFormatError(f"{src}: clip_id {self.clip_id!r} must match [A-Za-z0-9_.-]+")
        f = self.frames
        if f.dtype != np.uint8 or f.ndim != 4 or f.shape[-1] != 3 or f.shape[0] not in (2, 3):
            raise DataFormatError(f"{src}: field 'frames' has shape {f.shape} dtype {f.dtype}, expected (2|3, H, W, 3) uint8")
        K = f.shape[0]
        for name, arr, rows in (
            ("contact_points", self.contact_points, None),
            ("trajectory", self.trajectory, None),
            ("action_pixels", self.action_pixels, K - 1),
        ):
            if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 1 or (rows is not None and arr.shape[0] != rows) \
                    or arr.dtype.kind not in "fiu":
                want = f"({rows}, 2)" if rows is not None else "(N >= 1, 2)"
                raise DataFormatError(f"{src}: field {name!r} has shape {arr.shape}, expected {want}")
            if not np.all(np.isfinite(arr)):
                raise DataFormatError(f"{src}: field {name!r} holds NaN or inf")
        if self.keyframe_index.shape != (K,):
            raise DataFormatError(f"{src}: field 'keyframe_index' has shape {self.keyframe_index.shape}, expected ({K},)")

    @property
    def image_size(self) -> tuple[int, int]:
        """(H, W) of the stored keyframes."""
        return int(self.frames.shape[1]), int(self.frames.shape[2])


def shard_dir(root: Path, shard: int) -> Path:
    return Path(root) / f"shard-{shard:05d}"


class ClipWriter:
    """Writes clips of one shard; ``writer.exists(clip_id)`` lets a rerun skip finished clips."""

    def __init__(self, root: str | Path, shard: int = 0, **format_info: Any) -> None:
        self.root = Path(root)
        write_format(self.root, FORMAT, VERSION, **format_info)
        self.dir = shard_dir(self.root, shard)
        self.dir.mkdir(parents=True, exist_ok=True)

    def path(self, clip_id: str) -> Path:
        return self.dir / f"{clip_id}.npz"

    def exists(self, clip_id: str) -> bool:
        return self.path(clip_id).exists()

    def write(self, clip: AffordanceClip) -> Path:
        clip.validate()
        path = self.path(clip.clip_id)
        arrays = {
            "frames": clip.frames,
            "contact_points": clip.contact_points.astype(np.float32),
            "trajectory": clip.trajectory.astype(np.float32),
            "action_pixels": clip.action_pixels.astype(np.float32),
            "keyframe_index": clip.keyframe_index.astype(np.int64),
        }
        # frames are already JPEG-decoded pixels; zlib on them costs more time than it saves space
        write_record(path, arrays, {"clip_id": clip.clip_id, **clip.meta}, compress=False)
        return path


def clip_paths(root: str | Path) -> list[Path]:
    """Every finished clip record under ``root``, sorted by shard then clip id."""
    root = Path(root)
    out: list[Path] = []
    if not root.is_dir():
        return out
    for entry in sorted(os.scandir(root), key=lambda e: e.name):
        if entry.is_dir() and _SHARD.match(entry.name):
            out.extend(
                sorted(Path(e.path) for e in os.scandir(entry.path) if e.name.endswith(".npz") and not e.name.startswith("."))
            )
    return out


def read_clip(path: str | Path) -> AffordanceClip:
    """Load one clip record; any damage raises DataFormatError naming the file (and the field where known)."""
    path = Path(path)
    try:
        with Record(path, _FIELDS) as rec:
            meta = rec.meta
            clip = AffordanceClip.__new__(AffordanceClip)
            clip.clip_id = str(meta.pop("clip_id", path.stem))
            clip.frames = rec["frames"]
            clip.contact_points = rec["contact_points"]
            clip.trajectory = rec["trajectory"]
            clip.action_pixels = rec["action_pixels"]
            clip.keyframe_index = rec["keyframe_index"]
            clip.meta = meta
        clip.validate(str(path))
    except DataFormatError:
        raise
    except Exception as exc:  # a field of the wrong type or shape that the checks did not foresee
        raise DataFormatError(f"{path}: not a valid clip record ({reason(exc)})") from exc
    return clip


class ClipDataset(RecordDataset[AffordanceClip]):
    """Lazy read access to a clip directory: the index is a list of paths, a clip is read when asked for."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.info = check_format(self.root, FORMAT, VERSION)
        super().__init__(clip_paths(self.root), read_clip)

    def require_nonempty(self) -> "ClipDataset":
        if not self.paths:
            raise DataFormatError(f"{self.root}: no affordance clips; run `swim extract` first")
        return self
