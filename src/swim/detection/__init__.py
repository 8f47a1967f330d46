"""Object boxes from pixels: one interface (:class:`Detector`: an RGB image and names in, :class:`Detections` out)
and its backends, :mod:`swim.detection.learned` (trained on labelled simulator renders) and
:mod:`swim.detection.open_vocab` (OWLv2 / Grounding DINO from local weights). docs/detection.md says what each sees."""

from swim.detection.base import DetectionError, Detections, Detector, box_iou
from swim.detection.config import DetectorConfig, DetectorModelConfig, DetectorTrainConfig

__all__ = ["DetectionError", "Detections", "Detector", "box_iou", "DetectorConfig", "DetectorModelConfig",
           "DetectorTrainConfig"]
