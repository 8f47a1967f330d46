"""Goal-image planning (paper Alg. 2): GMM + affordance proposals, CEM through a world-model objective.

* :func:`swim.planning.cem.cem` / :func:`~swim.planning.cem.plan`: CEM over hybrid action sequences of a
  black-box objective ``(N, L, 9) -> (N,)``;
* :mod:`swim.planning.proposals`: rank R_D by goal distance, fit a 2-component GMM, sample proposals;
* :mod:`swim.planning.objective`: the goal objective over the world model's API (duck-typed);
* :func:`~swim.planning.goal.plan_to_goal`: Alg. 2's deployment step in one call, and
  :func:`~swim.planning.goal.initial_proposals`, its first population (what agents that cache R_D's features use);
* :class:`~swim.planning.config.PlanningConfig`: the sizes (paper: 1400 + 600 proposals, 3 iterations).
"""

from swim.planning.cem import ActionBounds, CEMResult, PlanningError, cem, plan, project
from swim.planning.config import PlanningConfig
from swim.planning.goal import GoalPlan, initial_proposals, plan_to_goal
from swim.planning.objective import GoalObjective, WorldModelAPI
from swim.planning.proposals import TrajectoryGMM, View, gmm_proposals, rank_trajectories

__all__ = [
    "ActionBounds",
    "CEMResult",
    "TrajectoryGMM",
    "View",
    "GoalObjective",
    "GoalPlan",
    "PlanningConfig",
    "PlanningError",
    "WorldModelAPI",
    "cem",
    "gmm_proposals",
    "initial_proposals",
    "plan",
    "plan_to_goal",
    "project",
    "rank_trajectories",
]
