"""Where an agent's mode-0 proposals come from: G (SWIM, MBRL-Affordance, BC-Affordance's data) or pixels drawn
uniformly in the task's crop (the paper's MBRL-Pix and BC-Pix, "grasp and post-grasp locations randomly sampled
from an image crop around the object"). Collection and planning both draw through :func:`propose_from`."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Union

import numpy as np

from swim.actions import RobotActionSpec
from swim.affordance.config import SampleConfig
from swim.affordance.sample import Box, propose, propose_in_crop


@dataclass(frozen=True)
class CropSource:
    """Grasp and post-grasp pixels uniform in the crop; depths and rotations as G's proposals get them (``sample``)."""

    sample: SampleConfig = SampleConfig()


#: G as its (model, AffordanceConfig) pair, or the uniform crop
Source = Union[tuple[Any, Any], CropSource]


def propose_from(source: Source, obs: dict[str, np.ndarray], spec: RobotActionSpec, n: int, rng: np.random.Generator, *,
                 waypoints: int, box: Box | None, precision: str = "auto") -> np.ndarray:
    """(n, 1 + waypoints, 9) mode-0 proposals on the view ``obs`` (rgb, depth), inside ``box`` when given."""
    if isinstance(source, CropSource):
        return propose_in_crop(obs["rgb"], obs["depth"], spec, n, rng, config=replace(source.sample, waypoints=waypoints), box=box)
    model, gcfg = source
    return propose(model, obs["rgb"], obs["depth"], spec, n, rng, config=replace(gcfg.sample, waypoints=waypoints), box=box,
                   precision=precision)
