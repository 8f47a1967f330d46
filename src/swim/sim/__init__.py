"""MuJoCo worlds: the two robots, their kitchens, the six tasks, the human hand, rendering, oracles, gym envs."""

# MUJOCO_GL must be set before mujoco is first imported: every swim.sim module goes through here
from swim.sim import rendering as _rendering  # noqa: F401
