"""The goal-distance feature interface: ``encode(images uint8 (N, H, W, 3)) -> (N, F)``, ``distance(a, b)``.

Backends (:mod:`swim.features.efficientnet`, :mod:`swim.features.r3m`, :class:`CallableFeatures` for the
world model's own features) share image checking, batching, ``torch.inference_mode`` and the cosine
distance 1 - cos(a, b), which lies in [0, 2] (0 = same direction).
"""

from __future__ import annotations

import abc
from typing import Callable

import numpy as np
import torch
from torch import Tensor, nn

from swim.errors import SwimError
from swim.nn.precision import autocast, canonical


class FeatureError(SwimError, ValueError):
    """Bad images or weights for a feature backend; the message names the input and the fix."""


#: ImageNet channel statistics (for models trained on ImageNet-normalised inputs, R3M included)
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def as_image_batch(images: np.ndarray | Tensor, name: str = "images") -> Tensor:
    """Check uint8 (N, H, W, 3) images (a single (H, W, 3) image becomes N = 1); returns a uint8 tensor."""
    if isinstance(images, np.ndarray):
        images = np.ascontiguousarray(images)
        t = torch.from_numpy(images if images.flags.writeable else images.copy())
    else:
        t = images
    if t.ndim == 3:
        t = t[None]
    if t.dtype != torch.uint8 or t.ndim != 4 or t.shape[-1] != 3 or t.shape[0] < 1:
        raise FeatureError(
            f"{name}: got shape {tuple(t.shape)} dtype {t.dtype}; expected uint8 RGB images (N, H, W, 3) "
            "(convert with np.asarray(image, dtype=np.uint8))"
        )
    return t


def cosine_distance(a: Tensor, b: Tensor) -> Tensor:
    """1 - cos(a, b) over the last dimension, broadcast: (..., F), (..., F) -> (...), float32, in [0, 2]
    (clamped: rounding makes cos of equal vectors exceed 1 by an ulp with some thread counts)."""
    return (1.0 - torch.nn.functional.cosine_similarity(a.float(), b.float(), dim=-1, eps=1e-8)).clamp(0.0, 2.0)


class FeatureBackend(abc.ABC):
    """Base of the feature backends. Subclasses set ``name`` and ``dim`` and implement :meth:`_features`."""

    name: str = "features"
    dim: int = 0

    def __init__(self, batch_size: int = 64, precision: str = "auto") -> None:
        try:
            self.precision = canonical(precision)  # auto is resolved where the backbone runs
        except ValueError as exc:
            raise FeatureError(str(exc)) from exc
        self.batch_size = batch_size

    @abc.abstractmethod
    def _features(self, images: Tensor) -> Tensor:
        """uint8 (B, H, W, 3) -> (B, F)."""

    def encode(self, images: np.ndarray | Tensor) -> Tensor:
        """Features (N, F) float32 of uint8 images (N, H, W, 3)."""
        batch = as_image_batch(images)
        out = []
        with torch.inference_mode(), autocast(self.precision, batch.device):
            for i in range(0, batch.shape[0], self.batch_size):
                out.append(self._features(batch[i : i + self.batch_size]).float())
        return torch.cat(out)

    def distance(self, a: Tensor, b: Tensor) -> Tensor:
        """Cosine distance between features, broadcast over leading dimensions."""
        return cosine_distance(a, b)

    def goal_distance(self, goal_image: np.ndarray | Tensor, images: np.ndarray | Tensor) -> Tensor:
        """Distance (N,) of each image to the goal image."""
        return self.distance(self.encode(images), self.encode(goal_image))


class ModuleBackend(FeatureBackend):
    """A backend around an ``nn.Module`` taking normalised float images (B, 3, S, S) at ``input_size``."""

    def __init__(self, net: nn.Module, mean: tuple[float, ...], std: tuple[float, ...], input_size: int = 224, **kw) -> None:
        super().__init__(**kw)
        self.net = net.eval()
        self.input_size = int(input_size)
        self.mean = torch.tensor(mean).view(1, 3, 1, 1)
        self.std = torch.tensor(std).view(1, 3, 1, 1)

    def preprocess(self, images: Tensor) -> Tensor:
        """uint8 (B, H, W, 3) -> float (B, 3, S, S): 0..1, resized (bilinear, antialiased), normalised."""
        x = images.permute(0, 3, 1, 2).float() / 255.0
        if x.shape[-2:] != (self.input_size, self.input_size):
            x = torch.nn.functional.interpolate(x, size=(self.input_size, self.input_size), mode="bilinear",
                                                align_corners=False, antialias=True)
        return (x - self.mean) / self.std

    def _features(self, images: Tensor) -> Tensor:
        return self.net(self.preprocess(images))


class CallableFeatures(FeatureBackend):
    """Any callable ``uint8 (N, H, W, 3) tensor -> (N, F)`` as a backend, e.g. the world model's ``features``."""

    def __init__(self, fn: Callable[[Tensor], Tensor], name: str = "worldmodel", **kw) -> None:
        super().__init__(**kw)
        self.fn, self.name = fn, name

    def _features(self, images: Tensor) -> Tensor:
        out = self.fn(images)
        if not isinstance(out, Tensor) or out.ndim != 2 or out.shape[0] != images.shape[0]:
            got = tuple(out.shape) if isinstance(out, Tensor) else type(out).__name__
            raise FeatureError(f"feature function {self.name!r} returned {got} for {images.shape[0]} images; expected (N, F)")
        self.dim = int(out.shape[1])
        return out
