"""Configs of the affordance model G: the network, its training, and how proposals are sampled.

Presets: ``paper`` as published (ResNet18 at full width, 224x224 input as VRB's ResNet18 U-Net, a
6-layer / 8-head transformer trajectory head); ``quick`` trains on a 2-core CPU in minutes (64x64,
narrow widths, the same 6 x 8 transformer); ``debug`` is tiny, for tests (fewer transformer layers).
"""

from __future__ import annotations

from dataclasses import dataclass

from swim.config import Config
from swim.nn.precision import ALIASES as PRECISION_ALIASES, CHOOSE, PRECISIONS, Precision


@dataclass(frozen=True)
class AffordanceModelConfig(Config):
    """The network G: ResNet18 U-Net -> K heatmaps -> spatial softmax keypoints; transformer -> W waypoints."""

    image_size: int = 224
    widths: tuple[int, int, int, int] = (64, 128, 256, 512)  # ResNet18 stage widths; only the standard ones load torchvision weights
    decoder_width: int = 64  # channels of the last (stride-2) decoder block; doubled per coarser block
    num_keypoints: int = 5  # K heatmaps / grasp keypoints
    num_waypoints: int = 4  # W post-grasp waypoints of the hand
    d_model: int = 256
    heads: int = 8
    layers: int = 6
    ff_mult: int = 4
    dropout: float = 0.0
    softmax_temperature: float = 1.0  # divides the heatmap logits before the spatial softmax
    pretrained: str = ""  # optional local torchvision-layout ResNet18 weights (.pth / .safetensors) for the encoder

    PRESETS = {
        "paper": {},
        "quick": {"image_size": 64, "widths": (16, 32, 64, 128), "decoder_width": 16, "d_model": 64, "heads": 8, "layers": 6},
        "debug": {"image_size": 32, "widths": (8, 8, 16, 16), "decoder_width": 8, "num_keypoints": 3, "num_waypoints": 3,
                  "d_model": 16, "heads": 4, "layers": 2, "ff_mult": 2},
    }

    def validate(self) -> None:
        self.check(self.image_size >= 32 and self.image_size % 32 == 0, "image_size", "must be a multiple of 32 (the encoder's stride), >= 32")
        self.check(len(self.widths) == 4 and min(self.widths) > 0, "widths", "four positive ResNet stage widths")
        self.check(self.decoder_width > 0, "decoder_width", "must be positive")
        self.check(self.num_keypoints >= 1, "num_keypoints", "must be >= 1")
        self.check(self.num_waypoints >= 1, "num_waypoints", "must be >= 1")
        self.check(self.heads >= 1 and self.d_model % self.heads == 0, "d_model", f"must be divisible by heads={self.heads}")
        self.check(self.layers >= 1, "layers", "must be >= 1")
        self.check(self.ff_mult >= 1, "ff_mult", "must be >= 1")
        self.check(0.0 <= self.dropout < 1.0, "dropout", "must lie in [0, 1)")
        self.check(self.softmax_temperature > 0, "softmax_temperature", "must be positive")


@dataclass(frozen=True)
class AffordanceTrainConfig(Config):
    """Optimisation, augmentation, loss scales, checkpoints and precision of ``swim affordance train``."""

    steps: int = 20000
    batch_size: int = 64
    lr: float = 3e-4
    weight_decay: float = 1e-4
    grad_clip: float = 10.0
    seed: int = 0
    workers: int = 0  # DataLoader worker processes (0 = load in the training process)
    precision: Precision = "auto"  # autocast of the forward pass (auto: bf16 where it is fast, swim.nn.precision); losses in float32
    device: str = "auto"
    log_every: int = 50
    checkpoint_every: int = 1000
    max_contacts: int = 16  # contact labels kept per clip (padded / subsampled to this)
    clip_fraction: float = 1.0  # G trains on the first ceil(fraction x n) clips, in the folder's order (whole videos first)
    # augmentation: labels move with the pixels
    crop_scale: float = 0.8  # smallest side of a random crop, as a fraction of the image
    flip: bool = True  # horizontal flips (u -> 1 - u)
    jitter: float = 0.3  # colour jitter strength (brightness, contrast, saturation)
    grasp_noise: float = 0.02  # std of the noise on the teacher-forced grasp point the trajectory head sees
    # loss scales
    scale_keypoint: float = 1.0  # chamfer distance keypoints <-> contact points
    scale_heatmap: float = 0.1  # cross-entropy of the keypoint mixture heatmap against blurred contact labels
    scale_trajectory: float = 1.0  # L1 between predicted and label waypoints
    heatmap_sigma: float = 0.03  # blur of the heatmap target (fraction of the image side)

    PRESETS = {
        "paper": {},
        "quick": {"steps": 1500, "batch_size": 32, "lr": 1e-3, "log_every": 25, "checkpoint_every": 250},
        "debug": {"steps": 20, "batch_size": 8, "lr": 2e-3, "log_every": 5, "checkpoint_every": 10, "precision": "float32"},
    }
    ALIASES = {"precision": PRECISION_ALIASES}

    def validate(self) -> None:
        self.check(self.steps >= 1, "steps", "must be >= 1")
        self.check(self.batch_size >= 1, "batch_size", "must be >= 1")
        self.check(self.lr > 0, "lr", "must be positive")
        self.check(self.weight_decay >= 0, "weight_decay", "must be >= 0")
        self.check(self.grad_clip > 0, "grad_clip", "must be positive")
        self.check(self.workers >= 0, "workers", "must be >= 0")
        self.check(self.precision in PRECISIONS, "precision", CHOOSE)
        self.check(self.log_every >= 1, "log_every", "must be >= 1")
        self.check(self.checkpoint_every >= 1, "checkpoint_every", "must be >= 1")
        self.check(self.max_contacts >= 1, "max_contacts", "must be >= 1")
        self.check(0.0 < self.clip_fraction <= 1.0, "clip_fraction", "must lie in (0, 1]")
        self.check(0.3 <= self.crop_scale <= 1.0, "crop_scale", "must lie in [0.3, 1]")
        self.check(0.0 <= self.jitter <= 1.0, "jitter", "must lie in [0, 1]")
        self.check(self.grasp_noise >= 0, "grasp_noise", "must be >= 0")
        for name in ("scale_keypoint", "scale_heatmap", "scale_trajectory"):
            self.check(getattr(self, name) >= 0, name, "loss scales must be >= 0")
        self.check(self.heatmap_sigma > 0, "heatmap_sigma", "must be positive")


@dataclass(frozen=True)
class SampleConfig(Config):
    """How :func:`swim.affordance.sample.propose` turns G's outputs into hybrid actions (eq. 1)."""

    pixel_noise: float = 0.02  # std of the noise on grasp pixels (fraction of the image side)
    waypoint_noise: float = 0.03  # std of the noise on post-grasp pixels
    waypoints: int = 1  # post-grasp mode-0 actions per proposal (the paper's 3-4 mode-0 actions: 2-3)
    # post-grasp depths follow a path that keeps moving towards the camera (away from the surface): waypoint k is
    # the grasp depth minus the sum of k steps |N(depth_bias, depth_std)| (m)
    depth_bias: float = 0.05
    depth_std: float = 0.05
    depth_window: int = 2  # half-size (pixels) of the window searched for the nearest valid depth where the grasp pixel has none
    # False: the trajectory head runs once per keypoint and each proposal's trajectory is shifted by its grasp
    # noise (K sequences instead of N; the head predicts offsets from the grasp, so this is its first-order
    # behaviour). True: the head runs on every noisy grasp.
    trajectory_per_proposal: bool = False

    PRESETS = {"paper": {}, "quick": {}, "debug": {}}

    def validate(self) -> None:
        self.check(self.pixel_noise >= 0, "pixel_noise", "must be >= 0")
        self.check(self.waypoint_noise >= 0, "waypoint_noise", "must be >= 0")
        self.check(self.waypoints >= 0, "waypoints", "must be >= 0")
        self.check(self.depth_std >= 0, "depth_std", "must be >= 0")
        self.check(self.depth_window >= 0, "depth_window", "must be >= 0")


@dataclass(frozen=True)
class AffordanceConfig(Config):
    """Everything a trained G carries: ``config.json`` of its checkpoint."""

    model: AffordanceModelConfig = AffordanceModelConfig()
    train: AffordanceTrainConfig = AffordanceTrainConfig()
    sample: SampleConfig = SampleConfig()
