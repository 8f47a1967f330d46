"""SWIM at deployment (paper Alg. 2, "Task Deployment") and the filtered-BC baseline, as small compositions.

:class:`SwimAgent` plans for a goal image from the current observation:

1. rank the episodes of R_D by the W-feature cosine distance of their frames to the goal (best frame);
2. fit a 2-component GMM to the top trajectories' actions and draw M = 1400 sequences from it;
3. draw N = 600 proposals from G on the current RGB-D view (grasp + 2-3 post-grasp waypoints), completed
   to the plan length with mode-1 deltas dy ~ N(0, 0.05) as the robot data was collected;
4. CEM (3 iterations, elites refitted) through W, r_t = cos(f_W(I_g), f_t) - w * head(f_t);
5. return the best sequence, executed open-loop by the caller (or replanned after each step).

MBRL-Affordance is the same agent over a W fine-tuned without human pre-training. :class:`BCAffordanceAgent`
(filtered BC) ranks R_D in a pretrained feature space (:mod:`swim.features`), fits the same GMM and
executes one sample from it, without a model.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any, Literal, Sequence

import numpy as np
import torch
from torch import Tensor

from swim import actions as A
from swim.affordance.sample import reused_passes
from swim.agents.kinds import KINDS
from swim.agents.region import RegionConfig, task_region
from swim.agents.sources import Source, grips, propose_from
from swim.camera import Extrinsics, Intrinsics, deproject
from swim.config import Config
from swim.data.episodes import Episode, stable
from swim.errors import SwimError
from swim.hardware.robot import PROPRIOCEPTION
from swim.nn.precision import choice
from swim.planning import ActionBounds, GoalObjective, PlanningConfig, initial_proposals, plan
from swim.planning.grasps import RotationPrior
from swim.planning.objective import feature_part
from swim.planning.proposals import TrajectoryGMM, View, complete_with_cartesian, fit_length, rank_trajectories


class DeployError(SwimError, ValueError):
    """Deployment inputs that cannot work (empty R_D, a goal image of the wrong size); the message says the fix."""


@dataclass(frozen=True)
class AgentConfig(Config):
    """How the agents plan: the planner's sizes plus the plan length and closed-loop option."""

    planning: PlanningConfig = PlanningConfig()
    region: RegionConfig = RegionConfig()  # where G looks (collection and deployment)
    plan_length: int = 10  # actions per plan (the oracles use 9-10; collection 9-14)
    #: replan from the frames so far (W's state filtered through them): the paper plans once; quick and medium
    #: replan (medium, three seeds: docs/run-log.md)
    closed_loop: bool = False
    #: closed loop: executed steps between two plans (1: after every step). Quick and medium replan every 3 (validation
    #: worlds, medium's W's: every 1 step 0.61, 2 0.62, 3 0.64, 4 0.62, 5 0.60; open loop 0.54)
    replan_every: int = 1
    #: which of R_D's episodes the GMM is fitted to: ``exploration`` (what the collection policy did) or ``all``,
    #: with the agents' own trials that a continual round adds (W trains on all of them either way)
    gmm_data: Literal["exploration", "all"] = "exploration"
    #: closed loop: when a grasp leaves the gripper empty (the robot's ``holding`` proprioception), replan at once,
    #: the new plan starting with a grasp (without it the plan's waypoints run on with nothing held). On in quick and
    #: medium (validation worlds, medium's W's: 0.73 -> 0.81; with regrasp_radius 0.02 0.85: docs/run-log.md)
    regrasp: bool = False
    #: regrasping: proposals whose grasp lies within this distance (m) of a grasp that held nothing in this trial are
    #: left out (0: none are; 0.02 and 0.05 planned alike)
    regrasp_radius: float = 0.0

    PRESETS = {"debug": {"plan_length": 8}, "quick": {"closed_loop": True, "replan_every": 3, "regrasp": True,
                                                     "regrasp_radius": 0.02}, "paper": {}}
    LEGACY = {"gmm_data": "all"}  # saved before the field: the GMM fitted all of R_D

    def validate(self) -> None:
        self.check(self.plan_length >= 2, "plan_length", "must be >= 2 (a grasp and a move)")
        self.check(1 <= self.replan_every <= self.plan_length, "replan_every", "must lie in 1..plan_length")
        self.check(self.gmm_data in ("exploration", "all"), "gmm_data", "choose exploration or all")
        self.check(self.regrasp_radius >= 0, "regrasp_radius", "must be >= 0 (metres)")


@dataclass
class Plan:
    """An agent's plan: ``actions`` (L, 9), wall seconds of planning, and what the planner saw."""

    actions: np.ndarray
    seconds: float
    source: str  # "gmm", "affordance" or "bc": where the chosen sequence came from
    diagnostics: dict[str, Any] = field(default_factory=dict)
    proposals: np.ndarray | None = None  # (P, L, 9) the initial proposals (for pictures)
    scores: np.ndarray | None = None  # (P,) their scores


def check_goal(goal: np.ndarray, rgb: np.ndarray) -> None:
    """A goal image must be an (H, W, 3) uint8 image of the camera's size."""
    goal = np.asarray(goal)
    if goal.dtype != np.uint8 or goal.ndim != 3 or goal.shape[-1] != 3:
        raise DeployError(f"goal image: shape {goal.shape} dtype {goal.dtype}; expected an (H, W, 3) uint8 RGB image")
    if goal.shape != rgb.shape:
        raise DeployError(
            f"goal image of size {goal.shape[1]}x{goal.shape[0]} but the camera gives {rgb.shape[1]}x{rgb.shape[0]}; "
            f"give a goal image of the camera's size (resize it to {rgb.shape[1]}x{rgb.shape[0]}, or run the env with "
            f"--image-size {goal.shape[0]})"
        )


def episode_arrays(episodes: Sequence[Episode]) -> tuple[list[np.ndarray], list[np.ndarray], list[View]]:
    """(frames (T_i+1, H, W, 3), actions (T_i, 9), camera) of each episode of R_D; raises for an empty R_D."""
    eps = list(episodes)
    if not eps:
        raise DeployError("R_D is empty: no robot episodes to rank; collect some with `swim collect --policy affordance`")
    return [e.rgb for e in eps], [np.asarray(e.actions, np.float32) for e in eps], [View(e.intrinsics, e.extrinsics) for e in eps]


def holding(obs: dict[str, np.ndarray]) -> bool:
    """Whether the robot holds something, from the observation's ``proprioception`` (:data:`PROPRIOCEPTION`)."""
    if "proprioception" not in obs:
        raise DeployError("the observation has no 'proprioception': regrasping (agent.regrasp) needs the robot's "
                          "holding flag; use a robot of swim.hardware, or set agent.regrasp=false")
    return bool(obs["proprioception"][PROPRIOCEPTION.index("holding")] > 0.5)


def needs_grasp(obs: dict[str, np.ndarray], done: Sequence[np.ndarray]) -> bool:
    """After ``done`` actions, whether the next plan must start with a grasp: a grasp was tried and nothing is held."""
    tried = any(int(a[A.MODE_COLUMN]) == A.MODE_AFFORDANCE for a in done)
    return tried and not holding(obs)


def away_from(grasps: np.ndarray, missed: np.ndarray, view: View, radius: float) -> np.ndarray:
    """(P,) bool: which grasp actions (P, 9) lie farther than ``radius`` (m) from every missed grasp (K, 9), both
    deprojected in ``view``'s camera; all True where none would be left."""
    def points(a: np.ndarray) -> np.ndarray:
        return deproject(a[:, A.PIXEL], a[:, A.DEPTH_COLUMN], view.intrinsics)
    far = (np.linalg.norm(points(grasps)[:, None] - points(missed)[None], axis=-1) > radius).all(1)
    return far if far.any() else np.ones(len(grasps), bool)


def obs_view(obs: dict[str, np.ndarray]) -> View:
    """The camera of an observation (its ``intrinsics`` and ``extrinsics``)."""
    return View(Intrinsics.from_array(obs["intrinsics"]), Extrinsics(np.asarray(obs["extrinsics"])))


class SwimAgent:
    """SWIM: GMM (R_D) + G proposals, CEM through W. ``affordance`` is (G, its config), a
    :class:`~swim.agents.sources.CropSource` (MBRL-Pix: uniform pixels in the crop instead of G) or None (GMM only)."""

    name = "swim"
    replans = True  # plan() takes the history of a closed-loop trial

    def __init__(self, view: Any, episodes: Sequence[Episode], config: AgentConfig, affordance: Source | None = None,
                 name: str = "swim") -> None:
        episodes = stable(list(episodes))
        # agents' own trials (continual rounds add them to R_D) went where W expected success: as GMM data they bring
        # back W's mistakes (its failed plans rank near the goal in its own features; medium's continual round 0.52
        # against 0.54 without them), and their grasps tried only the rotations the filter let through, so they are
        # no estimate of how often a rotation holds. The filter's rates always, the GMM by default, use exploration only
        explore = [e for e in episodes if e.policy not in KINDS] or episodes
        frames, self.actions, self.views = episode_arrays(explore if config.gmm_data == "exploration" else episodes)
        self.grasps = ([np.asarray(e.actions, np.float32) for e in explore], [list(e.step_outcomes) for e in explore])
        self._rotation_priors: dict[str, RotationPrior] = {}  # per robot, measured once
        self.view, self.config, self.affordance, self.name = view, config, affordance, name
        start = time.perf_counter()
        with torch.inference_mode():
            self.frame_features = [view.features(f).float() for f in frames]
        self.prepare_seconds = time.perf_counter() - start

    @property
    def precision(self) -> dict[str, Any] | None:
        """The record of the rollouts' precision (:func:`swim.nn.precision.choice`), where the view keeps one."""
        return getattr(self.view, "choice", None)

    def proposals(self, obs: dict[str, np.ndarray], goal: np.ndarray, goal_features: Tensor, spec: A.RobotActionSpec,
                  length: int, seed: int) -> tuple[Tensor, int]:
        """(P, length, 9) initial proposals: M from the GMM first (the first ``num_anchored`` of them on G's grasp
        points), then N from G, G looking at the task's region (:mod:`swim.agents.region`); returns them and M."""
        cfg = self.config.planning
        if self.affordance is None:  # GMM only: the whole population from R_D
            cfg = replace(cfg, gmm_proposals=cfg.population, affordance_proposals=0, anchor_fraction=0.0)
        elif grips(self.affordance):  # Cartesian sequences have no grasp point to anchor the GMM's samples on
            cfg = replace(cfg, anchor_fraction=0.0)
        view = obs_view(obs)
        box = task_region(obs, goal, self.config.region) if self.affordance is not None else None
        with reused_passes():  # three draws on one view: one pass of G
            g_seqs = (affordance_proposals(self.affordance, obs, spec, cfg.affordance_proposals, length, seed, box)
                      if cfg.affordance_proposals > 0 else None)
            anchors = (affordance_grasps(self.affordance, obs, spec, cfg.num_anchored, seed, box, view)
                       if cfg.num_anchored > 0 else None)
        part = feature_part(self.view, cfg.goal_feature) or slice(None)  # R_D is ranked in the objective's goal space
        props, _ = initial_proposals(goal_features[part], [f[:, part] for f in self.frame_features], self.actions, g_seqs, cfg,
                                     self.bounds(spec), length, seed, views=self.views, view=view, anchors=anchors)
        if cfg.rotation_floor > 0:
            if spec.name not in self._rotation_priors:
                self._rotation_priors[spec.name] = RotationPrior.from_episodes(*self.grasps, spec)
            props = self._rotation_priors[spec.name].apply(props, cfg.rotation_floor, np.random.default_rng([seed, 17]))
        return props, cfg.gmm_proposals

    def plan(self, obs: dict[str, np.ndarray], goal: np.ndarray, spec: A.RobotActionSpec, seed: int,
             history: tuple[list[np.ndarray], list[np.ndarray]] | None = None, missed: Sequence[np.ndarray] = ()) -> Plan:
        """Plan from ``obs`` (rgb, depth) towards ``goal`` (H, W, 3) uint8.

        ``history`` (frames, actions) so far for closed-loop replanning: the state is filtered through
        them and the plan covers the remaining ``plan_length - len(actions)`` steps. ``missed``: the trial's grasp
        actions (9,) that held nothing (``agent.regrasp_radius``)."""
        check_goal(goal, obs["rgb"])
        start = time.perf_counter()
        cfg = self.config.planning
        frames, done = (history[0], history[1]) if history else ([obs["rgb"]], [])
        length = self.config.plan_length - len(done)
        if length < 1:
            raise DeployError(f"closed-loop plan after {len(done)} steps: nothing left of plan_length {self.config.plan_length}")
        with torch.inference_mode():
            goal_f = self.view.features(goal[None])[0]
            state = self.view.observe(np.stack(frames)[None], torch.from_numpy(np.asarray(done, np.float32).reshape(1, len(done), A.DIM)))
        full, m = self.proposals(obs, goal, goal_f, spec, self.config.plan_length, seed)
        # the steps left of whole proposals; after a grasp that left the gripper empty, whole proposals from their grasp
        first = 0 if self.config.regrasp and needs_grasp(obs, done) else len(done)
        props = full[:, first:first + length]
        if first == 0 and missed and self.config.regrasp_radius > 0:
            keep = away_from(props[:, 0].numpy(), np.stack(missed), obs_view(obs), self.config.regrasp_radius)
            props, m = props[torch.from_numpy(keep)], int(keep[:m].sum())
        objective = GoalObjective.from_config(self.view, state, goal_f, cfg)
        groups = (torch.arange(props.shape[0]) >= m).long()  # 0: from R_D's GMM, 1: from G
        result = plan(objective, props, self.bounds(spec), replace(cfg, seed=cfg.seed + seed), groups)
        seconds = time.perf_counter() - start
        with torch.inference_mode():
            scores = objective(props[: cfg.population]) if self._keep_pictures else None
        return Plan(actions=result.plan.cpu().numpy().astype(np.float32), seconds=seconds,
                    source="gmm" if result.origin < m else "affordance", diagnostics=result.diagnostics(),
                    proposals=props.numpy() if self._keep_pictures else None,
                    scores=None if scores is None else scores.numpy())

    def bounds(self, spec: A.RobotActionSpec) -> ActionBounds:
        """The valid actions of ``spec``'s robot for this agent (grip commands where its source makes them)."""
        return ActionBounds.for_robot(spec, grip=grips(self.affordance))

    @property
    def needs_detector(self) -> bool:
        """Whether the observations must carry boxes (``detection``) for G's region."""
        return self.affordance is not None and self.config.region.uses_boxes

    _keep_pictures = False

    def keep_pictures(self, on: bool = True) -> "SwimAgent":
        """Also return the proposals and their scores with each plan (for the report's pictures)."""
        self._keep_pictures = on
        return self


def affordance_proposals(affordance: Source, obs: dict[str, np.ndarray], spec: A.RobotActionSpec, n: int,
                         length: int, seed: int, box: tuple[float, float, float, float] | None = None) -> Tensor:
    """``n`` sequences (n, length, 9) from G (or the uniform crop, or the Cartesian source) on the view, inside ``box``
    when given: half with 3, half with 4 actions of the source (grasp + 2 or 3 waypoints; the Cartesian start and its
    grasping deltas), each completed with Cartesian deltas dy ~ N(0, 0.05) to ``length``."""
    rng = np.random.default_rng([seed, 7])
    gen = torch.Generator().manual_seed(int(rng.integers(2**62)))
    bounds = ActionBounds.for_robot(spec, grip=grips(affordance))
    out = []
    for k, count in ((2, n - n // 2), (3, n // 2)):
        if count == 0:
            continue
        seqs = torch.from_numpy(propose_from(affordance, obs, spec, count, rng, waypoints=k, box=box))
        out.append(complete_with_cartesian(seqs, length, gen, bounds=bounds))
    return torch.cat(out)


def affordance_grasps(affordance: Source, obs: dict[str, np.ndarray], spec: A.RobotActionSpec, n: int, seed: int,
                      box: tuple[float, float, float, float] | None, view: View) -> np.ndarray:
    """(n, 3) base-frame points of ``n`` grasps G (or the uniform crop) proposes on the view (in ``box``), deprojected
    with ``view``."""
    grasps = propose_from(affordance, obs, spec, n, np.random.default_rng([seed, 13]), waypoints=0, box=box)[:, 0]
    return deproject(grasps[:, A.PIXEL], grasps[:, A.DEPTH_COLUMN], view.intrinsics, view.extrinsics)


class BCAffordanceAgent:
    """Filtered BC (BC-Affordance): rank R_D by a pretrained feature distance to the goal, fit a 2-component GMM
    to the top trajectories' actions, execute one sample. ``backend``: a :mod:`swim.features` backend."""

    needs_detector = False
    replans = False  # executes one GMM sample: the paper's filtered BC plans once

    def __init__(self, backend: Any, episodes: Sequence[Episode], config: AgentConfig, name: str = "bc_affordance") -> None:
        frames, self.actions, self.views = episode_arrays(stable(list(episodes)))
        self.backend, self.config, self.name = backend, config, name
        start = time.perf_counter()
        self.frame_features = [backend.encode(f) for f in frames]
        self.prepare_seconds = time.perf_counter() - start

    @property
    def precision(self) -> dict[str, Any]:
        """The record of the feature backbone's precision (:func:`swim.nn.precision.choice`; it runs on the CPU)."""
        return choice(self.backend.precision, "cpu")

    def plan(self, obs: dict[str, np.ndarray], goal: np.ndarray, spec: A.RobotActionSpec, seed: int) -> Plan:
        check_goal(goal, obs["rgb"])
        start = time.perf_counter()
        cfg = self.config.planning
        goal_f = self.backend.encode(goal)[0]
        length = self.config.plan_length
        order, dist = rank_trajectories(goal_f, self.frame_features, cfg.rank_by, horizon=length)
        top = order[: cfg.top_trajectories]
        seqs = np.stack([fit_length(self.actions[int(i)], length) for i in top])
        base = cfg.gmm_frame == "base"
        gmm = TrajectoryGMM(components=cfg.gmm_components, seed=seed).fit(seqs, [self.views[int(i)] for i in top] if base else None)
        actions = gmm.sample(1, np.random.default_rng([seed, 11]), ActionBounds.for_robot(spec), obs_view(obs) if base else None)[0]
        return Plan(actions=actions.numpy().astype(np.float32), seconds=time.perf_counter() - start, source="bc",
                    diagnostics={"bc/top_distance": float(dist[0])})
