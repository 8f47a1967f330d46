"""MuJoCo worlds: the two robots, their kitchens, the six tasks, the human hand, rendering, oracles, gym envs."""
