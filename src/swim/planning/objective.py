"""The goal objective CEM maximises: a small function of the world model's API (paper, "Task Deployment").

Per imagined step t, r_t = cos(f_W(I_g), f_t) + w * head(f_t, f_W(I_g)), where f_t is the world model's
predicted feature, f_W(I_g) its feature of the goal image, and head the reward head (goal-conditioned by
default, so that tasks sharing a scene can be told apart; the paper's head sees f_t alone). The head regresses
the goal *distance* in a pretrained feature space (R3M in the paper), so by default it enters as ``- w * head``
(``reward_head_is_distance``); ``w = 0`` is the paper's ablation with world-model features only.

Over the horizon the rewards are summed (``aggregate="sum"``, the default): the plan is executed
open-loop and success is judged on the final state, but a dense sum prefers plans that reach the goal
early and stay there, which is more robust to model error on the last steps than the last step alone
(``aggregate="last"``, also offered).

The world model is duck-typed (:class:`WorldModelAPI`): this module never imports :mod:`swim.worldmodel`.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import torch
from torch import Tensor

from swim import actions as A
from swim.planning.cem import PlanningError
from swim.planning.config import PlanningConfig


@runtime_checkable
class WorldModelAPI(Protocol):
    """The verbs of the world model the planner uses; its images are camera frames, uint8 channels-last, and it
    runs its rollouts in its own precision (:class:`swim.agents.view.WorldModelView` puts a W behind them).

    * ``observe(images (B, T, H, W, 3) uint8, actions (B, T - 1, 9)) -> state``: posterior after the frames;
    * ``imagine(state, action_seqs (N, L, 9)) -> features (N, L, F)``: open-loop prior rollout from ``state``
      (a state of batch 1 is broadcast to the N sequences);
    * ``features(images (N, H, W, 3) uint8) -> (N, F)``: features of single frames (goal features);
    * ``reward(features (..., F), goal (F,)) -> (...)``: the reward head, given the goal features (a head
      without goal conditioning ignores them).
    """

    def observe(self, images: Tensor, actions: Tensor) -> Any: ...

    def imagine(self, state: Any, action_seqs: Tensor) -> Tensor: ...

    def features(self, images: Tensor) -> Tensor: ...

    def reward(self, features: Tensor, goal: Tensor) -> Tensor: ...


def cosine_similarity(goal: Tensor, features: Tensor) -> Tensor:
    """cos(goal (F,), features (..., F)) -> (...), in float32 (norms clamped at 1e-8, as torch's)."""
    # a matrix-vector product and one norm: F.cosine_similarity on an expanded goal costs 20x more here
    goal, features = goal.float(), features.float()
    dots = features @ goal
    return dots / (torch.linalg.vector_norm(features, dim=-1).clamp_min(1e-8) * goal.norm().clamp_min(1e-8))


def feature_part(model: Any, name: str) -> slice | None:
    """The feature entries the goal term compares: None for ``full``; a part the model names otherwise
    (``model.feature_part(name)``, e.g. the stochastic half of an RSSM feature)."""
    if name == "full":
        return None
    get = getattr(model, "feature_part", None)
    if get is None:
        raise PlanningError(f"planning.goal_feature = {name}: the world model does not name its feature parts "
                            "(no feature_part method); use goal_feature = full")
    return get(name)


class GoalObjective:
    """``objective(action_seqs (N, L, 9)) -> scores (N,)`` on the sequences' device, for :func:`swim.planning.cem.cem`."""

    def __init__(
        self,
        model: WorldModelAPI,
        state: Any,
        goal_features: Tensor,
        *,
        aggregate: str = "sum",
        reward_head_weight: float = 1.0,
        reward_head_is_distance: bool = True,
        goal_part: slice | None = None,
    ) -> None:
        if aggregate not in ("sum", "last"):
            raise PlanningError(f"aggregate = {aggregate!r}; choose 'sum' or 'last'")
        goal_features = goal_features.reshape(-1) if goal_features.ndim == 2 and goal_features.shape[0] == 1 else goal_features
        if goal_features.ndim != 1:
            raise PlanningError(f"goal features have shape {tuple(goal_features.shape)}; expected (F,)")
        self.model, self.state, self.goal = model, state, goal_features.float()
        self.aggregate = aggregate
        self.weight = float(reward_head_weight)
        self.sign = -1.0 if reward_head_is_distance else 1.0
        self.part = goal_part if goal_part is not None else slice(None)  # the feature entries the cosine compares

    @classmethod
    def from_images(cls, model: WorldModelAPI, image: Tensor, goal_image: Tensor, config: PlanningConfig,
                    executed: Tensor | None = None) -> "GoalObjective":
        """Objective for planning from the current ``image`` (H, W, 3) uint8 towards ``goal_image`` (H, W, 3).

        Closed-loop replanning: pass the frames so far as ``image`` (T, H, W, 3) and the ``executed`` actions
        (T - 1, 9) between them; the world model filters them and plans from the last frame's state."""
        frames, goal_image = torch.as_tensor(image), torch.as_tensor(goal_image)
        frames = frames[None] if frames.ndim == 3 else frames
        executed = torch.zeros(0, A.DIM) if executed is None else torch.as_tensor(executed, dtype=torch.float32)
        if frames.ndim != 4 or frames.shape[1:] != goal_image.shape:
            raise PlanningError(
                f"goal image has shape {tuple(goal_image.shape)} but the observation has {tuple(frames.shape[1:])}; "
                "give a goal image of the camera's size (resize it to the observation's width x height)"
            )
        if executed.shape != (frames.shape[0] - 1, A.DIM):
            raise PlanningError(
                f"executed actions have shape {tuple(executed.shape)}; expected ({frames.shape[0] - 1}, {A.DIM}) "
                f"for {frames.shape[0]} frames"
            )
        with torch.inference_mode():
            state = model.observe(frames[None], executed[None])
            goal = model.features(goal_image[None])[0]
        return cls.from_config(model, state, goal, config)

    @classmethod
    def from_config(cls, model: WorldModelAPI, state: Any, goal_features: Tensor, config: PlanningConfig) -> "GoalObjective":
        """Objective from a start ``state`` and goal features (F,), with the objective settings of ``config``."""
        return cls(model, state, goal_features, aggregate=config.aggregate, reward_head_weight=config.reward_head_weight,
                   reward_head_is_distance=config.reward_head_is_distance,
                   goal_part=feature_part(model, config.goal_feature))

    def step_rewards(self, features: Tensor) -> Tensor:
        """r_t (N, L) float32 from predicted features (N, L, F)."""
        r = cosine_similarity(self.goal[self.part].to(features.device), features[..., self.part])
        if self.weight != 0.0:
            head = self.model.reward(features, self.goal.to(features.device)).float()
            if head.shape == r.shape + (1,):
                head = head[..., 0]
            if head.shape != r.shape:
                raise PlanningError(f"reward head returned {tuple(head.shape)} for features {tuple(features.shape)}; expected {tuple(r.shape)}")
            r = r + self.sign * self.weight * head
        return r

    def __call__(self, action_seqs: Tensor) -> Tensor:
        feats = self.model.imagine(self.state, action_seqs)
        if feats.ndim != 3 or feats.shape[:2] != action_seqs.shape[:2]:
            raise PlanningError(f"imagine returned {tuple(feats.shape)} for actions {tuple(action_seqs.shape)}; expected (N, L, F)")
        r = self.step_rewards(feats)
        scores = r.sum(dim=1) if self.aggregate == "sum" else r[:, -1]
        return scores.to(action_seqs.device)  # W may run on a GPU while CEM keeps its samples on the CPU
