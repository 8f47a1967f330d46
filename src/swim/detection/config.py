"""Configs of the learned detector: the network, its labelled renders and its training.

Presets: ``quick`` trains on 2 CPU cores in minutes on 128 px renders, ``paper`` longer on more worlds (the
simulator's detector needs no more); ``debug`` is tiny, for tests.
"""

from __future__ import annotations

from dataclasses import dataclass

from swim.config import Config


@dataclass(frozen=True)
class DetectorModelConfig(Config):
    """The network: a small convolutional encoder to stride 16, upsampled to stride 4, where each class has a centre
    heatmap and every cell a box size and a sub-cell offset (CenterNet's heads)."""

    input_size: int = 128  # images are resized to this square side (the camera's frame, not the models' 64 px)
    widths: tuple[int, int, int, int] = (16, 32, 64, 96)  # channels at strides 2, 4, 8, 16
    head_width: int = 32  # channels of the stride-4 map the heads read

    PRESETS = {"debug": {"input_size": 64, "widths": (8, 8, 16, 16), "head_width": 8}, "quick": {}, "paper": {}}

    def validate(self) -> None:
        self.check(self.input_size >= 32 and self.input_size % 16 == 0, "input_size", "must be a multiple of 16, >= 32")
        self.check(len(self.widths) == 4 and min(self.widths) > 0, "widths", "four positive widths")
        self.check(self.head_width > 0, "head_width", "must be positive")

    @property
    def output_size(self) -> int:
        """The side of the heatmaps (stride 4)."""
        return self.input_size // 4


@dataclass(frozen=True)
class DetectorTrainConfig(Config):
    """The labelled renders (worlds no collection, practice or trial uses) and the optimisation."""

    worlds_per_task: int = 150  # training renders of each task's scene
    heldout_per_task: int = 25  # renders of other worlds for the held-out box quality
    steps: int = 1500
    batch_size: int = 32
    lr: float = 2e-3
    weight_decay: float = 1e-4
    seed: int = 0
    # augmentation (labels move with the pixels)
    flip: bool = True  # horizontal flips
    crop_scale: float = 0.85  # smallest side of a random crop, as a fraction of the image
    jitter: float = 0.2  # brightness / contrast jitter
    heatmap_sigma: float = 0.25  # Gaussian radius of a centre, as a fraction of the box's size
    scale_size: float = 1.0  # weight of the box-size L1 against the heatmap's focal loss
    log_every: int = 50
    checkpoint_every: int = 500

    PRESETS = {"debug": {"worlds_per_task": 6, "heldout_per_task": 3, "steps": 20, "batch_size": 8,
                         "log_every": 5, "checkpoint_every": 10},
               # 600 steps on 100 worlds a task: held-out hit rate 1.00 at IoU 0.5 (docs/detection.md), in about a
               # minute on 2 cores
               "quick": {"worlds_per_task": 100, "steps": 600}, "paper": {}}

    def validate(self) -> None:
        self.check(self.worlds_per_task >= 1, "worlds_per_task", "must be >= 1")
        self.check(self.heldout_per_task >= 1, "heldout_per_task", "must be >= 1")
        self.check(self.steps >= 1, "steps", "must be >= 1")
        self.check(self.batch_size >= 1, "batch_size", "must be >= 1")
        self.check(self.lr > 0, "lr", "must be positive")
        self.check(0.3 <= self.crop_scale <= 1.0, "crop_scale", "must lie in [0.3, 1]")
        self.check(0.0 <= self.jitter < 1.0, "jitter", "must lie in [0, 1)")
        self.check(self.heatmap_sigma > 0, "heatmap_sigma", "must be positive")


@dataclass(frozen=True)
class DetectorConfig(Config):
    """``swim detector train``: the network and its training."""

    model: DetectorModelConfig = DetectorModelConfig()
    train: DetectorTrainConfig = DetectorTrainConfig()

    PRESETS = {"debug": {}, "quick": {}, "paper": {}}
