"""Policies: a policy plans an episode's hybrid actions from its first observation, run open loop.

A policy is anything with a ``name`` and ``plan(env, obs, rng) -> (T, 9) actions``: it sees the
first observation of the episode (and, for the oracle, the privileged simulator state through the
env) and returns every action at once; :func:`swim.hardware.episode.record_episode` executes them one by
one on a robot (the simulator: :class:`swim.hardware.sim.SimRobot`) and records the episode. This is the
paper's protocol: "the robots run open loop trajectories" of 3-4 mode-0 actions then 6-10 mode-1 actions.

Policies are looked up by name in :data:`POLICIES` (``make_policy("random")``); a new one (the
affordance model's) registers a factory with :func:`register_policy` and ``swim collect --policy``
offers it.
"""

from __future__ import annotations

from typing import Any, Callable, Protocol

import numpy as np

from swim import actions as A
from swim.camera import Intrinsics, pixel_index
from swim.errors import UserError
from swim.sim.env import SwimEnv

#: the paper's episode structure
N_AFFORDANCE = (3, 4)
N_CARTESIAN = (6, 10)


class Policy(Protocol):
    name: str

    def plan(self, env: SwimEnv, obs: dict[str, np.ndarray], rng: np.random.Generator) -> np.ndarray:
        """(T, 9) hybrid actions for the episode that starts with observation ``obs``."""
        ...


class RandomPolicy:
    """The paper's data collection with random pixels instead of the affordance model.

    3-4 mode-0 actions: pixels uniform over the image (or over ``pixel_box``), depth read from the depth image at the pixel
    (for the first, the grasp) or that depth moved towards the camera by |N(0, ``lift_std``)| (the
    later, post-grasp ones: "a bias towards moving away from the surface"), clipped to the robot's
    depth range; rotations uniform from the robot's set. Then 6-10 mode-1 actions with dy ~ N(0, 0.05).
    """

    name = "random"

    def __init__(
        self,
        lift_std: float = 0.1,
        delta_std: float = A.DELTA_STD,
        n_affordance: int | None = None,
        n_cartesian: int | None = None,
        pixel_box: tuple[float, float, float, float] = (0.0, 0.0, 1.0, 1.0),
    ) -> None:
        self.pixel_box = tuple(float(x) for x in pixel_box)  # (u0, v0, u1, v1): the paper's "Pix" crop
        A.sample_pixel(np.random.default_rng(0), 1, self.pixel_box)  # validates the box now
        self.lift_std = lift_std
        self.delta_std = delta_std
        self.n_affordance = n_affordance  # None: 3-4 drawn per episode
        self.n_cartesian = n_cartesian  # None: 6-10 drawn per episode

    def plan(self, env: SwimEnv, obs: dict[str, np.ndarray], rng: np.random.Generator) -> np.ndarray:
        spec = env.robot_spec
        n0 = int(rng.integers(N_AFFORDANCE[0], N_AFFORDANCE[1] + 1))
        n1 = int(rng.integers(N_CARTESIAN[0], N_CARTESIAN[1] + 1))
        n0 = n0 if self.n_affordance is None else self.n_affordance
        n1 = n1 if self.n_cartesian is None else self.n_cartesian
        intr = Intrinsics.from_array(obs["intrinsics"])
        uv = A.sample_pixel(rng, n0, self.pixel_box)
        rows, cols = pixel_index(uv, intr)
        depth = obs["depth"][rows, cols].astype(np.float64)
        depth[0] += spec.grasp_depth_offset
        depth[1:] -= np.abs(rng.normal(0.0, self.lift_std, n0 - 1))
        lo, hi = spec.depth_range
        depth = np.clip(depth, lo, hi)
        rot = A.sample_rotation(rng, n0, spec)
        first = A.affordance(uv, depth.astype(np.float32), rot)
        rest = A.sample_cartesian(rng, n1, self.delta_std, spec)
        return np.concatenate([first, rest]).astype(np.float32)


class OraclePolicy:
    """The task's scripted oracle (privileged state), through the same executor."""

    name = "oracle"

    def plan(self, env: SwimEnv, obs: dict[str, np.ndarray], rng: np.random.Generator) -> np.ndarray:
        return env.oracle_actions()


POLICIES: dict[str, Callable[..., Policy]] = {}


def register_policy(name: str, factory: Callable[..., Policy]) -> None:
    """Make ``make_policy(name, **kwargs)`` call ``factory(**kwargs)``."""
    POLICIES[name] = factory


def make_policy(name: str, **kwargs: Any) -> Policy:
    """A policy by name; ``kwargs`` go to its factory (``swim collect --policy-arg KEY=VALUE``)."""
    try:
        factory = POLICIES[name]
    except KeyError:
        raise UserError(f"unknown policy {name!r}; known: {', '.join(sorted(POLICIES))}") from None
    try:
        return factory(**kwargs)
    except TypeError as exc:
        raise UserError(f"policy {name!r}: bad arguments {sorted(kwargs)} ({exc})") from None


register_policy("random", RandomPolicy)
register_policy("oracle", OraclePolicy)


def policy_rng(seed: int, policy: str) -> np.random.Generator:
    """The policy's random stream for episode ``seed`` (independent of the world's)."""
    salt = int.from_bytes(policy.encode()[:8].ljust(8, b"\0"), "little")
    return np.random.default_rng(np.random.SeedSequence([int(seed), salt]))

