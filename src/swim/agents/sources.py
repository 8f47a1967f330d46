"""Where an agent's proposals come from, by its action space (:class:`swim.agents.kinds.AgentKind`'s ``actions``):

* ``affordance``: G (SWIM, MBRL-Affordance, BC-Affordance's data);
* ``pix``: the grasp and post-grasp pixels drawn uniformly in the task's crop (the paper's MBRL-Pix and BC-Pix,
  "grasp and post-grasp locations randomly sampled from an image crop around the object");
* ``cartesian``: Cartesian end-effector actions only (the paper's MBRL, m_t = 1 at every step): first a move to
  near the crop's centre ("we initialize the robot each episode near the center of the detected object"), then
  random deltas, some of which close the gripper where they end (:data:`swim.actions.GRIP_CLOSE`).

Collection and planning both draw through :func:`propose_from`, from the source :func:`source_for` makes.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Union

import numpy as np

from swim import actions as A
from swim.actions import RobotActionSpec
from swim.affordance.config import SampleConfig
from swim.affordance.sample import Box, crop_centre, propose, propose_in_crop
from swim.camera import Extrinsics, Intrinsics, deproject
from swim.errors import UserError

ACTION_SPACES = ("affordance", "pix", "cartesian")


@dataclass(frozen=True)
class CropSource:
    """Grasp and post-grasp pixels uniform in the crop; depths and rotations as G's proposals get them (``sample``)."""

    sample: SampleConfig = SampleConfig()


@dataclass(frozen=True)
class CartesianSource:
    """The paper's MBRL: Cartesian actions only (m_t = 1), no affordance action.

    A sequence starts with the moves (at most two, each within the robot's per-axis limit) that bring the gripper,
    open and in its current rotation, to ``standoff`` m in front of the surface seen at the crop's centre (the
    detector's box, :func:`swim.affordance.sample.crop_centre`), along the camera ray: the paper's start near the
    detected object, from pixels, depth, calibration and the gripper's position (proprioception). Its other actions
    are deltas ~ N(0, ``delta_std``) per axis, each closing the gripper where it ends with probability
    ``grasp_probability`` (a grasp of whatever is then between the fingers, :mod:`swim.sim.executor`)."""

    sample: SampleConfig = SampleConfig()
    delta_std: float = A.DELTA_STD
    standoff: float = 0.05
    grasp_probability: float = 0.3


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
    ``waypoints`` mode-0 waypoints (G, the crop), or 1 + ``waypoints`` Cartesian actions, the start moves first
    (Cartesian)."""
    if isinstance(source, CartesianSource):
        return cartesian_proposals(source, obs, spec, n, rng, steps=1 + waypoints, box=box)
    if isinstance(source, CropSource):
        return propose_in_crop(obs["rgb"], obs["depth"], spec, n, rng, config=replace(source.sample, waypoints=waypoints), box=box)
    model, gcfg = source
    return propose(model, obs["rgb"], obs["depth"], spec, n, rng, config=replace(gcfg.sample, waypoints=waypoints), box=box,
                   precision=precision)


def grips(source: Source | None) -> bool:
    """Whether ``source``'s Cartesian steps command the gripper (:class:`CartesianSource`'s): the planner then keeps
    their grip entries (:class:`swim.planning.ActionBounds`)."""
    return isinstance(source, CartesianSource)


#: most moves the Cartesian start takes (each within the robot's per-axis limit)
START_MOVES = 2


def cartesian_start(source: CartesianSource, obs: dict[str, np.ndarray], spec: RobotActionSpec, box: Box | None) -> np.ndarray:
    """(K, 9) Cartesian moves, K <= :data:`START_MOVES`, from the gripper's position (``proprioception``) to
    ``source.standoff`` m in front of the crop's centre; the last one stops short where the point is farther."""
    if "proprioception" not in obs:
        raise UserError("the Cartesian agent starts from the gripper's position: the observation has no "
                        "'proprioception'; use a robot of swim.hardware (swim.hardware.sim.SimRobot in simulation)")
    pixel, d = crop_centre(obs["rgb"], obs["depth"], box, source.sample)
    target = deproject(pixel, np.float64(d - source.standoff), Intrinsics.from_array(obs["intrinsics"]),
                       Extrinsics(np.asarray(obs["extrinsics"])))
    diff = target - np.asarray(obs["proprioception"][:3], dtype=np.float64)
    k = int(np.clip(np.ceil(np.abs(diff).max() / spec.max_delta), 1, START_MOVES))
    step = np.clip(diff / k, -spec.max_delta, spec.max_delta).astype(np.float32)
    return A.cartesian(np.repeat(step[None], k, axis=0))


def cartesian_proposals(source: CartesianSource, obs: dict[str, np.ndarray], spec: RobotActionSpec, n: int,
                        rng: np.random.Generator, *, steps: int, box: Box | None) -> np.ndarray:
    """(n, steps, 9) Cartesian sequences: :func:`cartesian_start`'s moves, then random deltas that close the gripper
    with probability ``source.grasp_probability`` each."""
    start = cartesian_start(source, obs, spec, box)[: steps - 1]
    m = steps - len(start)
    delta = A.sample_delta(rng, n * m, source.delta_std, spec)
    grip = np.where(rng.random(n * m) < source.grasp_probability, A.GRIP_CLOSE, A.GRIP_KEEP)
    rest = A.cartesian(delta, grip).reshape(n, m, A.DIM)
    return np.concatenate([np.repeat(start[None], n, axis=0), rest], axis=1).astype(np.float32)
