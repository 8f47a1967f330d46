"""Reward labels for fine-tuning: each frame's goal distance to its task's goal image (paper, "Reward Model").

The reward head of W regresses d_t = 1 - cos(phi(I_t), phi(I_g)) for every frame I_t of an episode, where
phi is a pretrained visual feature space (:mod:`swim.features`: EfficientNet-Lite0 by default, R3M when a
weights file is given) and I_g is the goal image of the episode's task in the episode's own world (the
same seed: :func:`swim.sim.env.render_goal`), so the label measures task progress in that scene. The
planner then adds ``- w * head(f_t)`` to its cosine reward (:class:`swim.planning.GoalObjective`).

Labels are computed once into ``rewards.npz`` (per-episode arrays in :class:`~swim.data.episodes.EpisodeDataset`
order: ``r{i}`` the distances, ``g{i}`` the goal image they were measured to, with the episode paths to check
alignment) and fed to :class:`swim.worldmodel.data.EpisodeSequences` through :func:`reward_fn`; a goal-conditioned
reward head (``WorldModelConfig.reward_goal``) sees each episode's goal beside its features.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, NamedTuple, Sequence

import numpy as np

from swim.atomic import atomic_path
from swim.data.episodes import Episode, EpisodeDataset
from swim.data.npz import DataFormatError
from swim.errors import reason

LABELS = "rewards.npz"


class EpisodeLabels(NamedTuple):
    """One episode's labels: ``distance`` (T+1,) float32 per frame, to ``goal`` (H, W, 3) uint8."""

    distance: np.ndarray
    goal: np.ndarray


class GoalCache:
    """Goal images per (task, seed, size), rendered once: the oracle run in a fresh world."""

    def __init__(self) -> None:
        self._cache: dict[tuple[str, int, int], np.ndarray] = {}

    def __call__(self, task: str, seed: int, size: int) -> np.ndarray:
        key = (task, int(seed), int(size))
        if key not in self._cache:
            from swim.sim.env import render_goal
            from swim.sim.tasks.base import get_task

            self._cache[key] = render_goal(get_task(task), int(seed), int(size))["rgb"]
        return self._cache[key]


def episode_labels(ep: Episode, backend, goals: GoalCache) -> EpisodeLabels:
    """The goal distance of each frame of ``ep`` (``backend``: a :mod:`swim.features` backend) and its goal image."""
    goal = goals(ep.task, ep.seed, ep.rgb.shape[1])
    return EpisodeLabels(backend.goal_distance(goal, ep.rgb).numpy().astype(np.float32), goal)


def compute_labels(roots: Sequence[str | Path], backend, out: str | Path, goals: GoalCache | None = None,
                   log: Callable[[str], None] = lambda s: None) -> Path:
    """Write ``out/rewards.npz``: the goal-distance labels of every episode under ``roots``; returns its path."""
    data = EpisodeDataset(*roots).require_nonempty()
    goals = goals or GoalCache()
    arrays: dict[str, np.ndarray] = {"paths": np.array([str(p) for p in data.paths]), "backend": np.array(backend.name)}
    from swim.sim.tasks.base import task_names

    known = task_names()
    for i in range(len(data)):
        ep = data[i]
        if ep.task not in known:
            raise DataFormatError(f"{data.paths[i]}: task {ep.task!r} is no simulated task ({', '.join(known)}), so it has "
                                  "no goal image for reward labels; label episodes of the simulated tasks only, or train "
                                  "without a reward head (--rewards none)")
        arrays[f"r{i}"], arrays[f"g{i}"] = episode_labels(ep, backend, goals)
        if (i + 1) % 25 == 0:
            log(f"reward labels: {i + 1}/{len(data)} episodes")
    path = Path(out) / LABELS
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
    return path


def load_labels(path: str | Path, roots: Sequence[str | Path]) -> list[EpisodeLabels]:
    """The labels of ``path`` (a ``rewards.npz``), checked against the episodes under ``roots``."""
    path = Path(path)
    if path.is_dir():
        path = path / LABELS
    if not path.is_file():
        raise DataFormatError(f"{path}: no reward labels; compute them with swim.agents.rewards.compute_labels")
    data = EpisodeDataset(*roots)
    try:
        with np.load(path, allow_pickle=False) as z:
            paths = [str(p) for p in np.atleast_1d(z["paths"])]
            if paths and "g0" not in z.files:
                raise DataFormatError(f"{path}: reward labels without their goal images (written by an older swim); "
                                      "delete the file to recompute them")
            labels = [EpisodeLabels(np.asarray(z[f"r{i}"], np.float32), np.asarray(z[f"g{i}"])) for i in range(len(paths))]
    except DataFormatError:
        raise
    except Exception as exc:  # numpy and zipfile raise many types for a damaged file
        raise DataFormatError(f"{path}: not readable reward labels ({reason(exc)}); delete it to recompute them") from exc
    bad = [i for i, r in enumerate(labels) if r.distance.ndim != 1 or not np.all(np.isfinite(r.distance))]
    if bad:
        raise DataFormatError(f"{path}: labels of episode {bad[0]} are not a finite vector; delete the file to recompute them")
    bad = [i for i, r in enumerate(labels) if r.goal.dtype != np.uint8 or r.goal.ndim != 3 or r.goal.shape[-1] != 3]
    if bad:
        raise DataFormatError(f"{path}: the goal image of episode {bad[0]} is not (H, W, 3) uint8; delete the file to "
                              "recompute the labels")
    if [_tail(p) for p in paths] != [_tail(p) for p in data.paths]:  # by folder and file name: the run may have moved
        raise DataFormatError(
            f"{path}: labels were computed for {len(paths)} episodes that are not the {len(data)} under "
            f"{[str(r) for r in roots]}; recompute them for these episode directories"
        )
    return labels


def _tail(path: str | Path) -> tuple[str, str]:
    p = Path(path)
    return p.parent.name, p.name


def reward_fn(labels: Sequence[EpisodeLabels]):
    """``reward_fn(index, episode) -> (reward (T+1,), mask (T+1,), goal (H, W, 3))`` for
    :class:`~swim.worldmodel.data.EpisodeSequences`."""

    def fn(index: int, ep: Episode) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r, goal = labels[index]
        if r.shape != (ep.rgb.shape[0],):
            raise DataFormatError(f"episode {index}: {r.size} reward labels for {ep.rgb.shape[0]} frames; recompute the labels")
        return r, np.ones(r.shape, bool), goal

    return fn
