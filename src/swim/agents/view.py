"""The world model W behind the planner's verbs (:class:`swim.planning.WorldModelAPI`).

The planner speaks camera images, uint8 (..., H, W, 3) at the camera's size; W wants channels-first
images at its own ``image_size``. This view converts (area resize), runs the rollouts and the reward head in
the planner's precision (``planning.precision``; ``auto`` resolved for the model's device once, here:
:mod:`swim.nn.precision`), and returns the state after the last observed frame.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from swim.nn.precision import autocast, choice
from swim.worldmodel.data import to_model_images
from swim.worldmodel.model import WorldModel
from swim.worldmodel.rssm import RSSMState


class WorldModelView:
    """``observe``, ``imagine``, ``features``, ``reward`` of ``model`` on camera-sized HWC uint8 images."""

    def __init__(self, model: WorldModel, precision: str = "auto", compile: bool = False) -> None:
        self.choice = choice(precision, model.device)  # the record of what precision resolved to, and why
        self.precision = self.choice["resolved"]
        self.model = model.compile_imagine() if compile else model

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

    def feature_part(self, name: str) -> slice:
        """Entries of a feature [deter, stoch]: ``deter`` (the GRU state h) or ``stoch`` (the latent z)."""
        D = self.model.cfg.deter
        parts = {"deter": slice(0, D), "stoch": slice(D, self.model.cfg.feature_size)}
        if name not in parts:
            raise ValueError(f"feature part {name!r}: choose deter or stoch")
        return parts[name]

    def reward(self, features: Tensor, goal: Tensor | None = None) -> Tensor:
        """features (..., F), goal features (F,) -> rewards (...)."""
        with autocast(self.precision, self.model.device):
            return self.model.reward(features, goal)
