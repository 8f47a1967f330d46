"""MuJoCo worlds: the two robots, their kitchens, the six tasks, the human hand, rendering, oracles, gym envs."""

import os as _os

# Mesa's software rasteriser (llvmpipe) splits each frame over threads; for 64-128 px frames the
# synchronisation costs more than it saves (one thread: ~half the wall time on a busy 2-core machine).
# Set before any GL library loads; an explicit LP_NUM_THREADS wins.
_os.environ.setdefault("LP_NUM_THREADS", "1")

# MUJOCO_GL must be set before mujoco is first imported: every swim.sim module goes through here
from swim.sim import rendering as _rendering  # noqa: E402,F401
