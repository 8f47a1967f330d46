"""The world model W (RSSM with hybrid actions): model, data, training.

Planners use :class:`WorldModel` alone: ``observe``, ``imagine``, ``features``, ``reward`` (and
``decode`` for pictures); load a trained one with :func:`load` (:mod:`swim.worldmodel.train`: ``train`` and
``load``, the contract every trained part shares, :mod:`swim.training.contract`).
"""

from swim.worldmodel.config import TrainConfig, WorldModelConfig, WorldModelJobConfig
from swim.worldmodel.model import WorldModel, WorldModelInputError
from swim.worldmodel.rssm import RSSMState
from swim.worldmodel.train import TrainingError, load

__all__ = [
    "RSSMState", "TrainConfig", "TrainingError", "WorldModel", "WorldModelConfig", "WorldModelInputError",
    "WorldModelJobConfig", "load",
]
