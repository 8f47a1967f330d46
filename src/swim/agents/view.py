"""The world model W behind the planner's verbs (:class:`swim.planning.WorldModelAPI`).

The planner speaks camera images, uint8 (..., H, W, 3) at the camera's size; W wants channels-first
images at its own ``image_size``. This view converts (area resize), keeps the planner's precision name
(``bf16`` / ``float32``), and returns the state after the last observed frame.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from swim.worldmodel.data import to_model_images
from swim.worldmodel.model import WorldModel
from swim.worldmodel.rssm import RSSMState

_PRECISION = {"bf16": "bfloat16", "float32": "float32"}


class WorldModelView:
    """``observe``, ``imagine``, ``features``, ``reward`` of ``model`` on camera-sized HWC uint8 images."""

    def __init__(self, model: WorldModel, precision: str = "bf16", compile: bool = False) -> None:
        if precision not in _PRECISION:
            raise ValueError(f"precision {precision!r}: choose bf16 or float32")
        self.model = model.compile_imagine() if compile else model
        self.precision = _PRECISION[precision]

    def _images(self, images: Tensor | np.ndarray) -> Tensor:
        arr = images.cpu().numpy() if isinstance(images, Tensor) else np.asarray(images)
        return to_model_images(arr, self.model.cfg.image_size)

    def observe(self, images: Tensor | np.ndarray, actions: Tensor) -> RSSMState:
        """images (1, T, H, W, 3) uint8, actions (1, T-1, 9) -> the posterior state after frame T, shape (1,)."""
        x = self._images(images)
        states = self.model.observe(x, torch.as_tensor(actions, dtype=torch.float32))
        return states[:, -1]

    def imagine(self, state: RSSMState, action_seqs: Tensor) -> Tensor:
        """(N, L, 9) -> features (N, L, F) from ``state``."""
        return self.model.imagine(state, action_seqs, precision=self.precision)

    def features(self, images: Tensor | np.ndarray) -> Tensor:
        """(N, H, W, 3) uint8 -> (N, F); batched so that long episodes stay cheap in memory."""
        x = self._images(images)
        return torch.cat([self.model.features(x[i:i + 256]) for i in range(0, x.shape[0], 256)])

    def reward(self, features: Tensor) -> Tensor:
        return self.model.reward(features)
