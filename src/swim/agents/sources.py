"""Where an agent's proposals come from, by its action space (:class:`swim.agents.kinds.AgentKind`'s ``actions``):

* ``affordance``: G (SWIM, MBRL-Affordance, BC-Affordance's data);
* ``pix``: the grasp and post-grasp pixels drawn uniformly in the task's crop (the paper's MBRL-Pix and BC-Pix,
  "grasp and post-grasp locations randomly sampled from an image crop around the object");
* ``cartesian``: Cartesian end-effector deltas only after a grasp at the crop's centre (the paper's MBRL, m_t = 1,
  "we initialize the robot each episode near the center of the detected object").

Collection and planning both draw through :func:`propose_from`, from the source :func:`source_for` makes.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Union

import numpy as np

from swim import actions as A
from swim.actions import RobotActionSpec
from swim.affordance.config import SampleConfig
from swim.affordance.sample import Box, grasp_at_centre, propose, propose_in_crop

ACTION_SPACES = ("affordance", "pix", "cartesian")


@dataclass(frozen=True)
class CropSource:
    """Grasp and post-grasp pixels uniform in the crop; depths and rotations as G's proposals get them (``sample``)."""

    sample: SampleConfig = SampleConfig()


@dataclass(frozen=True)
class CartesianSource:
    """The paper's MBRL: a grasp at the centre of the crop, then Cartesian deltas ~ N(0, ``delta_std``) per axis.

    The paper starts its MBRL robot near the detected object's centre; swim's Cartesian actions carry no gripper
    command (:mod:`swim.sim.executor`), so the start is a grasp there (depth read at the pixel plus the robot's
    offset, a rotation from the robot's set) and every later action is Cartesian (m_t = 1)."""

    sample: SampleConfig = SampleConfig()
    delta_std: float = A.DELTA_STD


#: G as its (model, AffordanceConfig) pair, the uniform crop, or the Cartesian deltas
Source = Union[tuple[Any, Any], CropSource, CartesianSource]


def source_for(actions: str, affordance: Any, sample: SampleConfig) -> Source:
    """The source of an action space (:data:`ACTION_SPACES`): ``affordance`` (G's (model, config) pair) itself, or
    the crop's / Cartesian source with the sample settings ``sample`` (depth offsets, rotations)."""
    if actions == "affordance":
        return affordance
    if actions == "pix":
        return CropSource(sample)
    if actions == "cartesian":
        return CartesianSource(sample)
    raise ValueError(f"action space {actions!r}: choose one of {', '.join(ACTION_SPACES)}")


def propose_from(source: Source, obs: dict[str, np.ndarray], spec: RobotActionSpec, n: int, rng: np.random.Generator, *,
                 waypoints: int, box: Box | None, precision: str = "auto") -> np.ndarray:
    """(n, 1 + waypoints, 9) proposals on the view ``obs`` (rgb, depth), inside ``box`` when given: a grasp and
    ``waypoints`` mode-0 waypoints (G, the crop), or a grasp and ``waypoints`` Cartesian deltas (Cartesian)."""
    if isinstance(source, CartesianSource):
        grasp = grasp_at_centre(obs["rgb"], obs["depth"], spec, n, rng, config=source.sample, box=box)
        deltas = A.sample_cartesian(rng, n * waypoints, source.delta_std, spec).reshape(n, waypoints, A.DIM)
        return np.concatenate([grasp, deltas], axis=1).astype(np.float32)
    if isinstance(source, CropSource):
        return propose_in_crop(obs["rgb"], obs["depth"], spec, n, rng, config=replace(source.sample, waypoints=waypoints), box=box)
    model, gcfg = source
    return propose(model, obs["rgb"], obs["depth"], spec, n, rng, config=replace(gcfg.sample, waypoints=waypoints), box=box,
                   precision=precision)
