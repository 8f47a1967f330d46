"""Robot episodes on disk (format ``swim.episodes``, version 1).

A directory ``EPISODES/`` holds ``format.json`` and one record per episode, ``episode_000000.npz``,
``episode_000001.npz``, ... appended one at a time and each written atomically, so a collection killed
half way keeps every finished episode and resumes at the next index. Fields of a record:

=============  ======================  ===================================================
field          shape, dtype            meaning
=============  ======================  ===================================================
rgb            (T+1, H, W, 3) uint8    observation before each action and after the last
depth          (T+1, H, W) float32     depth (m) along the optical axis, same frames
actions        (T, 9) float32          hybrid actions (layout in :mod:`swim.actions`)
intrinsics     (6,) float64            fx, fy, cx, cy, width, height (:class:`~swim.camera.Intrinsics`)
extrinsics     (4, 4) float64          camera pose in the robot base frame
step_outcomes  (T,) str                per action: ``ok``, ``unreachable``, ``grasp_failed``, ...
meta           JSON str                robot, task, seed, policy, success, info (free-form)
=============  ======================  ===================================================

Read lazily: :class:`EpisodeDataset` opens a record when an episode is asked for.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swim import actions as A
from swim.camera import Extrinsics, Intrinsics
from swim.data.npz import DataFormatError, Record, RecordDataset, check_format, write_format, write_record
from swim.errors import reason

FORMAT = "swim.episodes"
VERSION = 1
_NAME = re.compile(r"^episode_(\d{6})\.npz$")
_FIELDS = ("rgb", "depth", "actions", "intrinsics", "extrinsics", "step_outcomes")


@dataclass
class Episode:
    """One robot episode (shapes in the module docstring)."""

    rgb: np.ndarray
    depth: np.ndarray
    actions: np.ndarray
    intrinsics: Intrinsics
    extrinsics: Extrinsics
    robot: str
    task: str
    seed: int
    success: bool
    step_outcomes: list[str]
    policy: str = "unknown"
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.validate()

    @property
    def length(self) -> int:
        """Number of actions T."""
        return int(self.actions.shape[0])

    def validate(self, source: str = "episode") -> None:
        """Raise :class:`DataFormatError` naming the field if shapes, dtypes or values are wrong."""
        T = self.actions.shape[0] if self.actions.ndim == 2 else -1
        if self.actions.ndim != 2 or self.actions.shape[1] != A.DIM or self.actions.dtype.kind != "f":
            raise DataFormatError(f"{source}: field 'actions' has shape {self.actions.shape} dtype {self.actions.dtype}, "
                                  f"expected (T, {A.DIM}) float")
        if self.rgb.dtype != np.uint8 or self.rgb.ndim != 4 or self.rgb.shape[-1] != 3 or self.rgb.shape[0] != T + 1:
            raise DataFormatError(
                f"{source}: field 'rgb' has shape {self.rgb.shape} dtype {self.rgb.dtype}, expected ({T + 1}, H, W, 3) uint8"
            )
        if self.depth.shape != self.rgb.shape[:3] or self.depth.dtype.kind != "f":
            raise DataFormatError(f"{source}: field 'depth' has shape {self.depth.shape} dtype {self.depth.dtype}, "
                                  f"expected {self.rgb.shape[:3]} float")
        if not np.all(np.isfinite(self.depth)):
            raise DataFormatError(f"{source}: field 'depth' holds NaN or inf")
        if len(self.step_outcomes) != T:
            raise DataFormatError(f"{source}: field 'step_outcomes' has {len(self.step_outcomes)} entries, expected {T}")
        H, W = self.rgb.shape[1:3]
        if (self.intrinsics.height, self.intrinsics.width) != (H, W):
            raise DataFormatError(
                f"{source}: intrinsics are for {self.intrinsics.width}x{self.intrinsics.height} images, rgb is {W}x{H}"
            )
        try:
            A.validate(self.actions, name=f"{source}: actions")
        except A.ActionError as exc:
            raise DataFormatError(str(exc)) from exc


class EpisodeWriter:
    """Appends episodes to ``root`` one record at a time; ``len(writer)`` counts finished ones."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        write_format(self.root, FORMAT, VERSION)

    def __len__(self) -> int:
        return len(episode_paths(self.root))

    def append(self, episode: Episode) -> Path:
        """Write ``episode`` as the next record; returns its path."""
        path = self.root / f"episode_{len(self):06d}.npz"
        write_record(path, *episode_fields(episode))
        return path


def episode_fields(episode: Episode) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """(arrays, meta) of ``episode`` (validated first) as a record holds them: the fields of the module docstring."""
    episode.validate()
    arrays = {
        "rgb": episode.rgb,
        "depth": episode.depth.astype(np.float32),
        "actions": episode.actions.astype(np.float32),
        "intrinsics": episode.intrinsics.to_array(),
        "extrinsics": episode.extrinsics.T_base_cam,
        "step_outcomes": np.array(episode.step_outcomes, dtype=np.str_),
    }
    meta = {"robot": episode.robot, "task": episode.task, "seed": int(episode.seed), "success": bool(episode.success),
            "policy": episode.policy, "info": episode.info}
    return arrays, meta


def episode_from_fields(arrays: Any, meta: dict[str, Any], where: str) -> Episode:
    """The :class:`Episode` of :func:`episode_fields`' ``arrays`` (any mapping from field to array) and ``meta``,
    checked; any problem raises DataFormatError naming ``where`` and the field."""
    missing = [k for k in ("robot", "task", "seed", "success") if k not in meta]
    if missing:
        raise DataFormatError(f"{where}: meta lacks {missing}")
    if not isinstance(meta.get("info", {}), dict):
        raise DataFormatError(f"{where}: meta field 'info' is not a JSON object")
    try:
        intr = Intrinsics.from_array(arrays["intrinsics"])
        extr = Extrinsics(arrays["extrinsics"])
    except ValueError as exc:
        raise DataFormatError(f"{where}: camera fields: {exc}") from exc
    ep = Episode.__new__(Episode)
    ep.rgb, ep.depth, ep.actions = arrays["rgb"], arrays["depth"], arrays["actions"]
    ep.intrinsics, ep.extrinsics = intr, extr
    ep.robot, ep.task, ep.seed, ep.success = str(meta["robot"]), str(meta["task"]), int(meta["seed"]), bool(meta["success"])
    outcomes = np.asarray(arrays["step_outcomes"])
    if outcomes.ndim != 1:
        raise DataFormatError(f"{where}: field 'step_outcomes' has shape {outcomes.shape}, expected (T,)")
    ep.step_outcomes = [str(s) for s in outcomes]
    ep.policy, ep.info = str(meta.get("policy", "unknown")), meta.get("info", {})
    ep.validate(where)
    return ep


def is_unstable(meta: dict[str, Any]) -> bool:
    """Whether an episode's metadata (or ``Episode.info`` wrapped as ``{"info": ...}``) marks a simulator blow-up:
    the episode ended there and its last frame shows the state MuJoCo reset to (:mod:`swim.sim.executor`)."""
    return bool((meta.get("info") or {}).get("unstable"))


def stable(episodes: list[Episode]) -> list[Episode]:
    """The episodes that are data: those without a simulator blow-up."""
    return [e for e in episodes if not e.info.get("unstable")]


def episode_paths(root: str | Path) -> list[Path]:
    """Finished episode records in ``root``, in index order (temporary files are ignored)."""
    root = Path(root)
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir() if _NAME.match(p.name))


def read_episode(path: str | Path) -> Episode:
    """Load one episode record; errors name the file and the field (any damage raises DataFormatError)."""
    path = Path(path)
    try:
        return _read_episode(path)
    except DataFormatError:
        raise
    except Exception as exc:  # a field of the wrong type or shape that the checks did not foresee
        raise DataFormatError(f"{path}: not a valid episode record ({reason(exc)})") from exc


def _read_episode(path: Path) -> Episode:
    with Record(path, _FIELDS) as rec:
        return episode_from_fields(rec, rec.meta, str(path))


class EpisodeDataset(RecordDataset[Episode]):
    """Lazy read access to one or more episode directories (``swim.episodes`` v1)."""

    def __init__(self, *roots: str | Path) -> None:
        if not roots:
            raise DataFormatError("EpisodeDataset: no episode directory given")
        self.roots = [Path(r) for r in roots]
        paths: list[Path] = []
        for root in self.roots:
            check_format(root, FORMAT, VERSION)
            paths.extend(episode_paths(root))
        super().__init__(paths, read_episode)

    def meta(self, i: int) -> dict[str, Any]:
        """The metadata of episode ``i`` without reading its images."""
        with Record(self.paths[i]) as rec:
            return rec.meta

    def outcomes(self) -> dict[str, Any]:
        """``episodes``, ``successes``, ``success_rate`` and ``contact_rate`` (episodes whose gripper held the
        task's object; None for episodes recorded without that field), from the metadata alone."""
        metas = [self.meta(i) for i in range(len(self))]
        n = len(metas)
        k = sum(bool(m.get("success")) for m in metas)
        contact = [m.get("info", {}).get("contact") for m in metas]
        return {"episodes": n, "successes": k, "success_rate": k / n if n else 0.0,
                "contact_rate": sum(map(bool, contact)) / n if n and None not in contact else None,
                "unstable": sum(is_unstable(m) for m in metas)}

    def require_nonempty(self) -> "EpisodeDataset":
        if not self.paths:
            raise DataFormatError(
                f"no episodes in {', '.join(map(str, self.roots))}; collect some first with `swim collect`"
            )
        return self
