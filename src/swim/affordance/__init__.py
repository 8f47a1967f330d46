"""The affordance model G: ResNet18 U-Net keypoints + transformer trajectory; training, evaluation, proposals.

>>> from swim.affordance import AffordanceConfig, AffordanceModel, load, propose
>>> model, config = load("runs/G")                      # a trained checkpoint directory
>>> acts = propose(model, rgb, depth, FRANKA, 600, rng)  # (600, 2, 9) hybrid actions
"""

from swim.affordance.config import AffordanceConfig, AffordanceModelConfig, AffordanceTrainConfig, SampleConfig
from swim.affordance.model import AffordanceModel, Encoded
from swim.affordance.train import load
from swim.affordance.sample import Prediction, predict, propose

__all__ = [
    "AffordanceConfig", "AffordanceModel", "AffordanceModelConfig", "AffordanceTrainConfig", "Encoded", "Prediction",
    "SampleConfig", "load", "predict", "propose",
]
