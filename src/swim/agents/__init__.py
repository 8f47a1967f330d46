"""SWIM and its baselines as small compositions of the parts (paper Alg. 2), and their robot data.

* :mod:`swim.agents.policy`: reward-free collection with G (the ``affordance`` policy of ``swim collect``);
* :mod:`swim.agents.rewards`: goal-distance labels of episode frames for the world model's reward head;
* :mod:`swim.agents.view`: the world model behind the planner's verbs (HWC uint8 images, any size);
* :mod:`swim.agents.swim_agent`: :class:`~swim.agents.swim_agent.SwimAgent` (GMM + G proposals, CEM through W) and
  :class:`~swim.agents.swim_agent.BCAffordanceAgent` (filtered BC, no model);
* :mod:`swim.agents.deploy`: trials of an agent in a simulated task, open- or closed-loop.

Submodules are imported on use (``swim collect`` imports only the policy).
"""
