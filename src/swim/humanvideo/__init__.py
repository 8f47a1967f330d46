"""Synthetic egocentric human videos in the EPIC-KITCHENS-100 layout (docs/humanvideo.md).

Public API: :func:`swim.humanvideo.generate.generate` (``generate(out, clips, seed, config, workers)``) and
:class:`swim.humanvideo.config.HumanVideoConfig`.
"""

import swim.sim.rendering  # noqa: F401  (MUJOCO_GL must be set before any submodule imports mujoco)
