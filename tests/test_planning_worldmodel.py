"""The planner through the real world model (debug size, random weights): the API fits, bf16 agrees."""

from __future__ import annotations

import numpy as np
import torch

from swim import actions as A
from swim.planning import ActionBounds, GoalObjective, PlanningConfig, WorldModelAPI, plan_to_goal
from swim.worldmodel import WorldModel, WorldModelConfig


class Ep:
    def __init__(self, rng: np.random.Generator, size: int) -> None:
        self.rgb = rng.integers(0, 256, (8, size, size, 3), dtype=np.uint8)
        self.actions = np.concatenate([A.affordance(rng.uniform(0, 1, (3, 2)), rng.uniform(0.3, 1.0, 3)),
                                       A.sample_cartesian(rng, 4)])


def test_plan_to_goal_through_the_world_model():
    torch.manual_seed(0)
    cfg = WorldModelConfig.preset("debug")
    model = WorldModel(cfg).eval()
    assert isinstance(model, WorldModelAPI)
    s, rng = cfg.image_size, np.random.default_rng(0)
    image, goal = (torch.from_numpy(rng.integers(0, 256, (s, s, 3), dtype=np.uint8)) for _ in range(2))
    episodes = [Ep(rng, s) for _ in range(6)]
    pc = PlanningConfig.preset("debug").with_overrides({"gmm_frame": "pixel"})  # the fake episodes have no cameras
    g = torch.from_numpy(A.affordance(rng.uniform(0, 1, (pc.affordance_proposals, 2, 2)),
                                      rng.uniform(0.3, 1.0, (pc.affordance_proposals, 2))))
    bounds = ActionBounds.for_robot("franka")
    plans = {p: plan_to_goal(model, image, goal, episodes, g, pc.with_overrides({"precision": p}), bounds, length=10)
             for p in ("float32", "bf16")}
    for out in plans.values():
        assert out.actions.shape == (10, 9)
        A.validate(out.actions.numpy(), A.FRANKA)
        assert out.result.best_per_iteration[-1] >= out.result.best_per_iteration[0]
    # the bf16 plan scores (in float32) nearly as well as the float32 plan
    obj = GoalObjective.from_images(model, image, goal, pc.with_overrides({"precision": "float32"}))
    s32, s16 = (obj(plans[p].actions[None])[0].item() for p in ("float32", "bf16"))
    assert abs(s32 - s16) <= 0.02 * abs(s32) + 1e-3, (s32, s16)
