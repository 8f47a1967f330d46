"""The planner through the real world model (debug size, random weights), behind the view SwimAgent plans through:
the API fits, and the bf16 plan scores as well as the float32 one."""

from __future__ import annotations

import numpy as np
import torch

from swim import actions as A
from swim.agents.view import WorldModelView
from swim.planning import ActionBounds, GoalObjective, PlanningConfig, WorldModelAPI, initial_proposals, plan
from swim.planning.proposals import complete_with_cartesian
from swim.worldmodel import WorldModel, WorldModelConfig


def test_planning_through_the_world_model_view():
    torch.manual_seed(0)
    cfg = WorldModelConfig.preset("debug")
    model = WorldModel(cfg).eval()
    s, rng = 48, np.random.default_rng(0)  # camera frames of another size than W's: the view resizes
    image, goal = (rng.integers(0, 256, (s, s, 3), dtype=np.uint8) for _ in range(2))
    rgb = [rng.integers(0, 256, (8, s, s, 3), dtype=np.uint8) for _ in range(6)]
    actions = [np.concatenate([A.affordance(rng.uniform(0, 1, (3, 2)), rng.uniform(0.3, 1.0, 3)), A.sample_cartesian(rng, 4)])
               for _ in range(6)]
    pc = PlanningConfig.preset("debug").with_overrides({"gmm_frame": "pixel"})  # the fake episodes have no cameras
    bounds = ActionBounds.for_robot("franka")
    g = complete_with_cartesian(torch.from_numpy(A.affordance(rng.uniform(0, 1, (pc.affordance_proposals, 2, 2)),
                                                              rng.uniform(0.3, 1.0, (pc.affordance_proposals, 2)))),
                                10, torch.Generator().manual_seed(0), bounds=bounds)
    plans, views = {}, {}
    for p in ("float32", "bf16"):
        view = views[p] = WorldModelView(model, p)
        assert isinstance(view, WorldModelAPI)
        objective = GoalObjective.from_images(view, torch.from_numpy(image), torch.from_numpy(goal), pc)
        with torch.inference_mode():
            frames = [view.features(f) for f in rgb]
        props, _ = initial_proposals(objective.goal, frames, actions, g, pc, bounds, 10, seed=0)
        plans[p] = out = plan(objective, props, bounds, pc)
        assert out.plan.shape == (10, 9)
        A.validate(out.plan.numpy(), A.FRANKA)
        assert out.best_per_iteration[-1] >= out.best_per_iteration[0]
    # the bf16 plan scores (in float32) nearly as well as the float32 plan
    obj = GoalObjective.from_images(views["float32"], torch.from_numpy(image), torch.from_numpy(goal), pc)
    s32, s16 = (obj(plans[p].plan[None])[0].item() for p in ("float32", "bf16"))
    assert abs(s32 - s16) <= 0.02 * abs(s32) + 1e-3, (s32, s16)
