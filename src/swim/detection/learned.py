"""The detector learned from labelled simulator renders, behind :class:`~swim.detection.base.Detector`.

It sees the RGB image and nothing else: the image is resized to the network's ``input_size`` (128 px by default,
so a 64 px model frame is upsampled and a camera's 640x480 frame downsampled) and each asked name's box is the peak
of that name's heatmap. It knows the names it was trained on (:attr:`LearnedDetector.names`); others are refused.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from swim.detection.base import DetectionError, Detections, check_image, check_names
from swim.detection.data import to_input
from swim.detection.model import BoxNet, decode
from swim.detection.train import load


class LearnedDetector:
    """``detect(rgb, names)`` with a trained :class:`~swim.detection.model.BoxNet`."""

    def __init__(self, model: BoxNet) -> None:
        self.model = model.eval()
        self.names = model.names
        self.input_size = model.config.input_size

    @classmethod
    def load(cls, path: str | Path) -> "LearnedDetector":
        """The detector trained into ``path`` (``swim detector train --out``, or a run's ``stages/detector``)."""
        return cls(load(path)[0])

    def detect(self, rgb: np.ndarray, names: Sequence[str]) -> Detections:
        return self.detect_batch(check_image(rgb)[None], names)[0]

    def check_names(self, names: Sequence[str]) -> tuple[str, ...]:
        """``names`` as a tuple, refused unless each is one the detector was trained on (a robot asks this when it is
        wrapped, before an episode starts: :func:`swim.hardware.detecting.with_detector`)."""
        names = check_names(names)
        unknown = [n for n in names if n not in self.names]
        if unknown:
            raise DetectionError(f"the learned detector does not know {unknown}: it was trained on {list(self.names)}; "
                                 "ask for one of those, or use an open-vocabulary detector (region.source = open_vocab)")
        return names

    def detect_batch(self, images: np.ndarray, names: Sequence[str]) -> list[Detections]:
        """One :class:`Detections` per image of ``images`` (B, H, W, 3) uint8."""
        names = self.check_names(names)
        classes = torch.tensor([self.names.index(n) for n in names])
        with torch.inference_mode():
            boxes, scores = decode(self.model(to_input(images, self.input_size)), classes)
        return [Detections(b.double().numpy(), s.double().numpy(), names) for b, s in zip(boxes, scores)]
