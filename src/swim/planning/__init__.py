"""Goal-image planning (paper Alg. 2): GMM + affordance proposals, CEM through a world-model objective.

* :func:`swim.planning.cem.cem` / :func:`~swim.planning.cem.plan`: CEM over hybrid action sequences of a
  black-box objective ``(N, L, 9) -> (N,)``;
* :mod:`swim.planning.proposals`: rank R_D by goal distance, fit a 2-component GMM, sample proposals, and
  :func:`~swim.planning.proposals.initial_proposals`, CEM's first population (GMM's, then G's);
* :mod:`swim.planning.objective`: the goal objective over the world model's API (duck-typed);
* :mod:`swim.planning.grasps`: the grasp-rotation filter from R_D's gripper outcomes;
* :class:`~swim.planning.config.PlanningConfig`: the sizes (paper: 1400 + 600 proposals, 3 iterations).

One deployment step composed of these (proposals, objective, CEM) is :meth:`swim.agents.SwimAgent.plan`.
"""

from swim.planning.cem import ActionBounds, CEMResult, PlanningError, cem, plan, project
from swim.planning.config import PlanningConfig
from swim.planning.objective import GoalObjective, WorldModelAPI
from swim.planning.proposals import TrajectoryGMM, View, gmm_proposals, initial_proposals, rank_trajectories

__all__ = [
    "ActionBounds",
    "CEMResult",
    "TrajectoryGMM",
    "View",
    "GoalObjective",
    "PlanningConfig",
    "PlanningError",
    "WorldModelAPI",
    "cem",
    "gmm_proposals",
    "initial_proposals",
    "plan",
    "project",
    "rank_trajectories",
]
