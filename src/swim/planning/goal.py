"""Alg. 2's task deployment as one call: proposals from R_D and G, CEM through the world model, one plan.

:func:`plan_to_goal` ranks R_D's episodes by goal distance (in the world model's feature space by
default, as the paper does, or any :mod:`swim.features` backend's), draws M proposals from a GMM fitted to
the top ones, completes G's N proposals with Cartesian steps to the plan length, and runs CEM with the
goal objective. The plan is executed open-loop by the caller.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import numpy as np
import torch
from torch import Tensor

from swim.planning.cem import ActionBounds, CEMResult, PlanningError, plan
from swim.planning.config import PlanningConfig
from swim.planning.objective import GoalObjective, WorldModelAPI
from swim.planning.proposals import GMMProposals, View, complete_with_cartesian, episode_frame_features, gmm_proposals


@dataclass
class GoalPlan:
    """A plan and how it was found."""

    result: CEMResult
    proposals: Tensor  # (M + N, L, 9): GMM proposals first, then G's
    num_gmm: int
    gmm: GMMProposals | None

    @property
    def actions(self) -> Tensor:
        """(L, 9) the plan to execute."""
        return self.result.plan

    @property
    def source(self) -> str:
        """Which proposal set the plan descends from: ``gmm`` or ``affordance``."""
        return "gmm" if self.result.origin < self.num_gmm else "affordance"


def plan_to_goal(
    model: WorldModelAPI,
    image: Tensor,
    goal_image: Tensor,
    episodes: Iterable,
    affordance_proposals: Tensor | None,
    config: PlanningConfig,
    bounds: ActionBounds,
    length: int,
    encode: Callable[[np.ndarray], Tensor] | None = None,
    executed: Tensor | None = None,
    view: View | None = None,
) -> GoalPlan:
    """Plan ``length`` actions from ``image`` (H, W, 3) uint8 towards ``goal_image`` (H, W, 3) uint8.

    ``episodes``: R_D (objects with ``rgb`` and ``actions``, e.g. an :class:`~swim.data.episodes.EpisodeDataset`);
    ``affordance_proposals``: G's (N, k, 9) grasp/post-grasp sequences (``config.affordance_proposals`` are used);
    ``encode``: uint8 (N, H, W, 3) -> (N, F) for ranking R_D; default: the world model's ``features``
    (given channels-first frames).
    Closed-loop replanning: ``image`` holds the frames so far (T, H, W, 3), ``executed`` the (T - 1, 9)
    actions between them, and ``length`` the steps still to plan (the paper plans once, open-loop).
    ``view``: the current camera, for a GMM fitted in the base frame (``config.gmm_frame``; each episode's own
    ``intrinsics`` and ``extrinsics`` are its views).
    """
    objective = GoalObjective.from_images(model, image, goal_image, config, executed=executed)
    encode = encode or (lambda imgs: model.features(torch.as_tensor(np.asarray(imgs)).permute(0, 3, 1, 2)))
    feats, acts, goal, views = [], [], None, None
    if config.gmm_proposals > 0:
        episodes = list(episodes)
        with torch.inference_mode():
            feats, acts = episode_frame_features(episodes, encode)
            goal = encode(np.asarray(goal_image)[None])[0]
        views = [View(e.intrinsics, e.extrinsics) for e in episodes] if config.gmm_frame == "base" else None
    g_seqs = None
    if config.affordance_proposals > 0 and affordance_proposals is not None:
        generator = torch.Generator().manual_seed(config.seed)
        g_seqs = complete_with_cartesian(affordance_proposals[: config.affordance_proposals].float(), length, generator,
                                         bounds=bounds)
    proposals, gmm = initial_proposals(goal, feats, acts, g_seqs, config, bounds, length, config.seed, views=views, view=view)
    return GoalPlan(plan(objective, proposals, bounds, config), proposals, config.gmm_proposals, gmm)


def initial_proposals(goal: Tensor | None, frame_features: Sequence[Tensor], actions: Sequence[np.ndarray],
                      affordance_seqs: Tensor | None, config: PlanningConfig, bounds: ActionBounds, length: int,
                      seed: int, *, views: Sequence[View] | None = None, view: View | None = None,
                      anchors: np.ndarray | None = None) -> tuple[Tensor, GMMProposals | None]:
    """CEM's first population (M + N, length, 9): ``config.gmm_proposals`` sequences from the GMM fitted to the
    R_D trajectories nearest ``goal`` (F,) (frame features (T_i + 1, F), actions (T_i, 9) and, in the base frame,
    ``views`` per episode; ``view`` the current camera), the first ``config.num_anchored`` of them re-anchored
    on the base-frame grasp points ``anchors`` (A, 3); then the first ``config.affordance_proposals`` of G's
    ``affordance_seqs`` (n, length, 9)."""
    parts, gmm = [], None
    if config.gmm_proposals > 0:
        if config.gmm_frame == "base" and (views is None or view is None):
            raise PlanningError("planning.gmm_frame = base needs the camera of every R_D episode and the current one; "
                                "pass views and view, or set planning.gmm_frame=pixel")
        k = config.num_anchored
        if k and (anchors is None or len(anchors) < k):
            raise PlanningError(f"planning.anchor_fraction asks for {k} GMM proposals anchored on G's grasps but "
                                f"{0 if anchors is None else len(anchors)} grasp points were given")
        gmm = gmm_proposals(goal, frame_features, actions, config.gmm_proposals, length, bounds, top=config.top_trajectories,
                            components=config.gmm_components, rank_by=config.rank_by, seed=seed,
                            views=views if config.gmm_frame == "base" else None, view=view,
                            anchors=None if not k else np.asarray(anchors)[:k])
        parts.append(gmm.seqs)
    n = config.affordance_proposals
    if n > 0:
        got = 0 if affordance_seqs is None else affordance_seqs.shape[0]
        if got < n:
            raise PlanningError(f"config asks for {n} affordance-model proposals but {got} were given")
        parts.append(affordance_seqs[:n])
    return torch.cat(parts).float(), gmm
