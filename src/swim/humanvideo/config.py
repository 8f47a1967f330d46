"""Configs of the synthetic human-video generator: the scenes and clips, and the detector-noise model."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

from swim.config import Config


@dataclass(frozen=True)
class NoiseConfig(Config):
    """How far the simulated 100DoH detections stray from the truth (per frame unless noted).

    Box jitter is Gaussian on each edge, as a fraction of the box size. Probabilities are per frame.
    """

    box_jitter: float = 0.04  # std of each box edge, fraction of the box's width/height
    hand_miss: float = 0.05  # a visible hand is not reported
    object_miss: float = 0.05  # the object in contact is not reported
    wrong_side: float = 0.03  # the hand is reported with the other side
    contact_miss: float = 0.08  # a true contact is reported as no contact
    false_contact: float = 0.01  # no contact reported as contact (anywhere in the video)
    false_contact_near: float = 0.15  # ... while the hand is within near_distance of an object
    near_distance: float = 0.08  # m
    spurious_object: float = 0.03  # a random other object is reported
    min_area: float = 0.0004  # hands and objects covering less than this fraction of the frame are not detected

    PRESETS: ClassVar = {
        "debug": {},
        "quick": {},
        "paper": {},
    }

    def validate(self) -> None:
        for name in ("hand_miss", "object_miss", "wrong_side", "contact_miss", "false_contact", "false_contact_near",
                     "spurious_object"):
            self.check(0.0 <= getattr(self, name) <= 1.0, name, "must be a probability in [0, 1]")
        self.check(0.0 <= self.box_jitter <= 0.5, "box_jitter", "must be in [0, 0.5] (a fraction of the box size)")
        self.check(self.near_distance >= 0, "near_distance", "must be >= 0 (metres)")
        self.check(0.0 < self.min_area < 1.0, "min_area", "must be a fraction of the frame in (0, 1)")

    @classmethod
    def clean(cls) -> "NoiseConfig":
        """No noise at all: detections equal the rendered truth."""
        return cls(box_jitter=0.0, hand_miss=0.0, object_miss=0.0, wrong_side=0.0, contact_miss=0.0, false_contact=0.0,
                   false_contact_near=0.0, spurious_object=0.0)


@dataclass(frozen=True)
class HumanVideoConfig(Config):
    """The synthetic EPIC-KITCHENS-style set: frame size and rate, clips per video, what happens in a clip."""

    width: int = 456  # EPIC-KITCHENS-100 frame size
    height: int = 256
    fps: float = 50.0  # EPIC-KITCHENS-100 is 50-60 fps
    jpeg_quality: int = 90
    clips_per_video: int = 6
    videos_per_participant: int = 4
    no_grasp_fraction: float = 0.1  # clips where the hand reaches near the object but never touches it
    left_hand_fraction: float = 0.2
    fovy: float = 62.0  # vertical field of view of the head camera (deg); GoPro-like wide angle
    head_pan_deg: float = 3.0  # amplitude of the head's smooth random motion
    head_tilt_deg: float = 2.5
    head_roll_deg: float = 1.5
    head_shift_m: float = 0.015
    segmentation_scale: int = 2  # segmentation is rendered at 1/scale of the frame size (detections only)
    noise: NoiseConfig = field(default_factory=NoiseConfig)

    PRESETS: ClassVar = {
        "debug": {"width": 160, "height": 90, "fps": 8.0, "clips_per_video": 2, "videos_per_participant": 2},
        "quick": {"fps": 12.0, "clips_per_video": 5},
        "paper": {},
    }

    def validate(self) -> None:
        self.check(16 <= self.width <= 4096, "width", "must be in [16, 4096] pixels")
        self.check(16 <= self.height <= 4096, "height", "must be in [16, 4096] pixels")
        self.check(4.0 <= self.fps <= 120.0, "fps", "must be in [4, 120] frames per second")
        self.check(1 <= self.jpeg_quality <= 100, "jpeg_quality", "must be in [1, 100]")
        self.check(1 <= self.clips_per_video <= 99, "clips_per_video", "must be in [1, 99]")
        self.check(1 <= self.videos_per_participant <= 99, "videos_per_participant", "must be in [1, 99]")
        self.check(0.0 <= self.no_grasp_fraction <= 1.0, "no_grasp_fraction", "must be in [0, 1]")
        self.check(0.0 <= self.left_hand_fraction <= 1.0, "left_hand_fraction", "must be in [0, 1]")
        self.check(20.0 <= self.fovy <= 120.0, "fovy", "must be in [20, 120] degrees")
        self.check(self.segmentation_scale in (1, 2, 4), "segmentation_scale", "must be 1, 2 or 4")
        for name in ("head_pan_deg", "head_tilt_deg", "head_roll_deg", "head_shift_m"):
            self.check(getattr(self, name) >= 0, name, "must be >= 0")
