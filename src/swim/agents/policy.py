"""Reward-free robot data collection with the affordance model G (paper, appendix "Data Collection").

An episode is 3-4 mode-0 actions from one G proposal on the first observation (the grasp and its
post-grasp waypoints, :func:`swim.affordance.sample.propose`), G looking at the task's region
(:mod:`swim.agents.region`: the detector's box, or where the task's goal image differs from the view),
then 6-10 mode-1 actions with dy ~ N(0, 0.05). No reward is used; the goal image, with
``region.source = goal``, only says where to look. Registered as the ``affordance`` policy of
:mod:`swim.sim.rollout`, so ``swim collect --policy affordance --affordance DIR`` runs it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from swim import actions as A
from swim.affordance.config import SampleConfig
from swim.affordance.train import load
from swim.agents.region import RegionConfig, task_region
from swim.agents.sources import CartesianSource, CropSource, Source, propose_from
from swim.data.episodes import EpisodeDataset, EpisodeWriter
from swim.errors import UserError
from swim.hardware.episode import record_episode
from swim.agents.perception import robot_for
from swim.nn.precision import canonical
from swim.sim.rollout import N_AFFORDANCE, N_CARTESIAN, register_policy


class AffordancePolicy:
    """Executes G: ``plan(env, obs, rng) -> (T, 9)``, T = (3..4) + (6..10)."""

    name = "affordance"

    def __init__(self, affordance: str | Path | Any, delta_std: float = A.DELTA_STD, precision: str = "auto",
                 region: RegionConfig | str | None = None) -> None:
        if isinstance(affordance, (str, Path)):
            path = Path(affordance)
            if not path.exists():
                raise UserError(f"--affordance {path}: no such directory; train G first with `swim affordance train --out DIR`")
            self.source: Source = load(path)
        else:  # an already loaded (model, config) pair, a CropSource (CropPolicy) or a CartesianSource
            self.source = affordance
        self.delta_std = float(delta_std)
        self.precision = canonical(precision, "AffordancePolicy precision")
        # a string is a region source (``swim collect --policy-arg region=goal``)
        self.region = RegionConfig(source=region) if isinstance(region, str) else region if region is not None else RegionConfig()

    @property
    def needs_detector(self) -> bool:
        """Whether the observations must carry boxes (``detection``) for the region."""
        return self.region.uses_boxes

    def plan(self, env: Any, obs: dict[str, np.ndarray], rng: np.random.Generator) -> np.ndarray:
        spec = env.robot_spec
        n0 = int(rng.integers(N_AFFORDANCE[0], N_AFFORDANCE[1] + 1))
        n1 = int(rng.integers(N_CARTESIAN[0], N_CARTESIAN[1] + 1))
        # the goal image only says where to look: the goal region, or which of several detections is the task's
        several = self.region.uses_boxes and len(np.asarray(obs.get("detection", np.zeros((1, 4)))).reshape(-1, 4)) > 1
        goal = env.goal_image() if self.region.source == "goal" or several or self.region.part == "goal" else None
        box = task_region(obs, goal, self.region)
        first = propose_from(self.source, obs, spec, 1, rng, waypoints=n0 - 1, box=box, precision=self.precision)[0]
        rest = A.sample_cartesian(rng, n1, self.delta_std, spec)
        return np.concatenate([first, rest]).astype(np.float32)


class CropPolicy(AffordancePolicy):
    """The same episodes' shape with the grasp and post-grasp pixels uniform in the task's crop instead of from G
    (collection of the paper's MBRL-Pix and BC-Pix)."""

    name = "pix"

    def __init__(self, sample: SampleConfig | None = None, delta_std: float = A.DELTA_STD,
                 region: RegionConfig | str | None = None) -> None:
        super().__init__(CropSource(sample or SampleConfig()), delta_std, region=region)


class CartesianPolicy(AffordancePolicy):
    """The same episodes' length in Cartesian actions only: the start near the crop's centre, then deltas that
    sometimes close the gripper (collection of the paper's MBRL, :class:`~swim.agents.sources.CartesianSource`)."""

    name = "cartesian"

    def __init__(self, sample: SampleConfig | None = None, delta_std: float = A.DELTA_STD,
                 region: RegionConfig | str | None = None) -> None:
        super().__init__(CartesianSource(sample or SampleConfig(), delta_std), delta_std, region=region)


register_policy("affordance", AffordancePolicy)
register_policy("pix", CropPolicy)
register_policy("cartesian", CartesianPolicy)


def collect_episodes(task: str, policy: Any, episodes: int, out: str | Path, *, seed: int = 0, image_size: int = 64,
                     detector: Any = None) -> dict:
    """Record ``episodes`` episodes of ``policy`` in ``task`` into ``out`` (episode i: seed ``seed + i``).

    Each episode is written atomically as it finishes; a rerun after a kill keeps them and continues at the
    next index, giving the episodes an uninterrupted run gives. ``detector`` (:mod:`swim.detection`) boxes the task's
    object from the camera's pixels where the policy's region asks for one (:func:`~swim.agents.perception.robot_for`). Returns ``new`` (episodes recorded now) and
    the outcomes of all of them (:meth:`~swim.data.episodes.EpisodeDataset.outcomes`)."""
    writer = EpisodeWriter(out)
    done = len(writer)
    if done:
        meta = EpisodeDataset(out).meta(done - 1)
        if (meta.get("task"), meta.get("policy"), meta.get("seed")) != (task, policy.name, seed + done - 1):
            raise UserError(f"{out}: holds episodes of another run (task {meta.get('task')!r}, policy {meta.get('policy')!r}, "
                             f"last seed {meta.get('seed')}); use another folder")
    if done < episodes:
        with robot_for(task, image_size, getattr(policy, "region", None) if getattr(policy, "needs_detector", False) else None,
                       detector) as robot:
            for i in range(done, episodes):
                writer.append(record_episode(robot, policy, seed + i))
    return {"new": max(0, episodes - done), **EpisodeDataset(out).outcomes()}
