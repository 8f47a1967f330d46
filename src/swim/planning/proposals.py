"""Initial CEM proposals: a GMM fitted to the robot data's best trajectories for the goal (paper Alg. 2, line 4).

Trajectories of R_D are ranked by the cosine distance of their frames' features to the goal image's
features (the best frame by default, or the last); the action sequences of the top ones, cut or padded to
the plan length, are flattened to (L * 9,) vectors and a Gaussian mixture (2 components, diagonal
covariances: there are far fewer trajectories than dimensions) is fitted to them. Samples are projected
onto valid actions (:func:`swim.planning.cem.project`): modes rounded, rotations snapped, pixels, depth
and deltas clipped.

Sequences shorter than the plan length are padded with zero-delta Cartesian actions (the robot stays
put), so a padded plan does what the recorded one did.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import numpy as np
import torch
from sklearn.mixture import GaussianMixture
from torch import Tensor

from swim import actions as A
from swim.features.base import cosine_distance
from swim.planning.cem import ActionBounds, PlanningError, project


def trajectory_goal_distances(goal: Tensor, frame_features: Sequence[Tensor], rank_by: str = "best") -> Tensor:
    """Goal distance (E,) of each trajectory: the min (``best``) or the last (``last``) cosine distance of its
    frames' features (T_i + 1, F) to the goal features (F,)."""
    if rank_by not in ("best", "last"):
        raise PlanningError(f"rank_by = {rank_by!r}; choose 'best' or 'last'")
    if not frame_features:
        raise PlanningError("no trajectories to rank: R_D is empty; collect episodes first with `swim collect`")
    out = []
    for i, feats in enumerate(frame_features):
        if feats.ndim != 2 or feats.shape[0] < 1 or feats.shape[1] != goal.shape[-1]:
            raise PlanningError(f"trajectory {i}: frame features of shape {tuple(feats.shape)}, expected (T, {goal.shape[-1]})")
        d = cosine_distance(feats, goal.reshape(1, -1))
        out.append(d.min() if rank_by == "best" else d[-1])
    return torch.stack(out)


def rank_trajectories(goal: Tensor, frame_features: Sequence[Tensor], rank_by: str = "best") -> tuple[Tensor, Tensor]:
    """Trajectory indices, closest to the goal first (E,) int64, and their distances (E,)."""
    d = trajectory_goal_distances(goal, frame_features, rank_by)
    order = torch.argsort(d, stable=True)
    return order, d[order]


def fit_length(actions: np.ndarray, length: int) -> np.ndarray:
    """(T, 9) actions cut or padded to (length, 9); padding is zero-delta Cartesian actions."""
    actions = np.asarray(actions, dtype=np.float32)
    if actions.ndim != 2 or actions.shape[1] != A.DIM:
        raise PlanningError(f"actions of shape {actions.shape}; expected (T, {A.DIM})")
    if actions.shape[0] >= length:
        return actions[:length].copy()
    pad = A.cartesian(np.zeros((length - actions.shape[0], 3), dtype=np.float32))
    return np.concatenate([actions, pad], axis=0)


@dataclass
class GMMProposer:
    """A Gaussian mixture over flattened (L, 9) action sequences; :meth:`sample` returns valid sequences."""

    components: int = 2
    reg_covar: float = 1e-6
    seed: int = 0

    def fit(self, seqs: np.ndarray) -> "GMMProposer":
        """Fit to ``seqs`` (K, L, 9); uses min(components, K) components."""
        seqs = np.asarray(seqs, dtype=np.float64)
        if seqs.ndim != 3 or seqs.shape[-1] != A.DIM or seqs.shape[0] < 1:
            raise PlanningError(f"GMM: sequences of shape {seqs.shape}; expected (K >= 1, L, {A.DIM})")
        self.length = seqs.shape[1]
        k = min(self.components, seqs.shape[0])
        if seqs.shape[0] == 1:  # sklearn needs 2 samples: one sequence is a single component at it
            flat = seqs.reshape(1, -1)
            self.weights, self.means, self.stds = np.ones(1), flat, np.full_like(flat, np.sqrt(self.reg_covar))
            return self
        gmm = GaussianMixture(k, covariance_type="diag", reg_covar=self.reg_covar, random_state=self.seed)
        gmm.fit(seqs.reshape(seqs.shape[0], -1))
        self.weights = gmm.weights_
        self.means = gmm.means_
        self.stds = np.sqrt(gmm.covariances_)
        return self

    def sample(self, n: int, rng: np.random.Generator, bounds: ActionBounds) -> Tensor:
        """``n`` valid sequences (n, L, 9) float32."""
        if not hasattr(self, "means"):
            raise PlanningError("GMMProposer.sample before fit")
        comp = rng.choice(len(self.weights), size=n, p=self.weights / self.weights.sum())
        flat = self.means[comp] + self.stds[comp] * rng.standard_normal((n, self.means.shape[1]))
        seqs = torch.from_numpy(flat.astype(np.float32)).reshape(n, self.length, A.DIM)
        return project(seqs, bounds)


@dataclass
class GMMProposals:
    """What :func:`gmm_proposals` returns: the sequences and how they were chosen."""

    seqs: Tensor  # (M, L, 9)
    ranked: Tensor  # (E,) trajectory indices, closest to the goal first
    distances: Tensor  # (E,) their goal distances
    top: Tensor  # indices of the trajectories the GMM was fitted to


def gmm_proposals(
    goal: Tensor,
    frame_features: Sequence[Tensor],
    trajectory_actions: Sequence[np.ndarray],
    n: int,
    length: int,
    bounds: ActionBounds,
    *,
    top: int = 10,
    components: int = 2,
    rank_by: str = "best",
    seed: int = 0,
) -> GMMProposals:
    """Rank trajectories by goal distance, fit a GMM to the ``top`` best ones' actions, draw ``n`` sequences.

    ``frame_features[i]`` (T_i + 1, F) are trajectory i's frame features in the space of ``goal`` (F,),
    ``trajectory_actions[i]`` (T_i, 9) its actions.
    """
    if len(frame_features) != len(trajectory_actions):
        raise PlanningError(f"{len(frame_features)} feature arrays for {len(trajectory_actions)} action arrays")
    ranked, dist = rank_trajectories(goal, frame_features, rank_by)
    chosen = ranked[: min(top, len(ranked))]
    seqs = np.stack([fit_length(trajectory_actions[int(i)], length) for i in chosen])
    proposer = GMMProposer(components=components, seed=seed).fit(seqs)
    out = proposer.sample(n, np.random.default_rng(seed), bounds) if n > 0 else torch.zeros(0, length, A.DIM)
    return GMMProposals(seqs=out, ranked=ranked, distances=dist, top=chosen)


def episode_frame_features(
    episodes: Iterable, encode: Callable[[np.ndarray], Tensor]
) -> tuple[list[Tensor], list[np.ndarray]]:
    """Frame features and actions of every episode (objects with ``rgb`` (T+1, H, W, 3) and ``actions``).

    ``encode`` maps uint8 images (N, H, W, 3) to features (N, F) (a :mod:`swim.features` backend's
    ``encode``, or the world model's ``features``). Episodes are read one at a time.
    """
    feats, acts = [], []
    for ep in episodes:
        feats.append(encode(ep.rgb).float())
        acts.append(np.asarray(ep.actions, dtype=np.float32))
    if not feats:
        raise PlanningError("no episodes in R_D: collect some first with `swim collect` (or import with `swim data import-lerobot`)")
    return feats, acts


def complete_with_cartesian(seqs: Tensor, length: int, generator: torch.Generator, std: float = A.DELTA_STD,
                            bounds: ActionBounds | None = None) -> Tensor:
    """Extend (N, k, 9) sequences (e.g. G's grasp + post-grasp actions) to (N, length, 9) with random
    Cartesian actions dy ~ N(0, std), as the robot data was collected; longer ones are cut."""
    n, k, _ = seqs.shape
    if k >= length:
        out = seqs[:, :length].clone()
    else:
        tail = torch.zeros(n, length - k, A.DIM, dtype=seqs.dtype, device=seqs.device)
        tail[..., 0] = float(A.MODE_CARTESIAN)
        tail[..., 6:9] = std * torch.randn(n, length - k, 3, generator=generator, dtype=seqs.dtype, device=seqs.device)
        out = torch.cat([seqs, tail], dim=1)
    return project(out, bounds or ActionBounds())
