"""Configuration of goal-image planning: proposals, CEM and the goal objective (paper: Alg. 2, appendix)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from swim.config import Config
from swim.nn.precision import ALIASES as PRECISION_ALIASES, CHOOSE, PRECISIONS, Precision


@dataclass(frozen=True)
class PlanningConfig(Config):
    """CEM over hybrid action sequences, started from GMM and affordance-model proposals.

    Defaults are the paper's: 2000 proposals (M = 1400 from a 2-component GMM fitted to the top
    trajectories of R_D, N = 600 from G), 3 CEM iterations, one plan executed open-loop.
    """

    #: M, proposals drawn from the GMM fitted to the best trajectories of R_D
    gmm_proposals: int = 1400
    #: N, proposals drawn from the affordance model G
    affordance_proposals: int = 600
    #: CEM iterations; each evaluates one population of ``population`` sequences
    iterations: int = 3
    #: fraction of the evaluated sequences kept as elites (0.1 of 2000 = 200)
    elite_fraction: float = 0.1
    #: floor on the refitted std of continuous entries (pixels, depth, deltas), so CEM keeps exploring
    min_std: float = 1e-3
    #: weight of the previous iteration's mean/std in the refit (0 = plain CEM)
    momentum: float = 0.0
    #: ``per_source``: one set of Gaussians per proposal source (GMM, G), a sample follows its parent's source;
    #: ``joint``: one set fitted to all elites (hybrids of G's and R_D's sequences)
    refit: Literal["joint", "per_source"] = "joint"
    #: probability that a refitted sample's rotation entry is redrawn uniformly instead of inherited
    rotation_explore: float = 0.0
    #: proposals whose grasp rotation held something in R_D under this fraction as often as the best rotation's
    #: get one of the others (:mod:`swim.planning.grasps`: the gripper's outcomes, no reward); 0 = off
    rotation_floor: float = 0.0
    #: how many trajectories of R_D (ranked by goal distance) the GMM is fitted to
    top_trajectories: int = 10
    gmm_components: int = 2
    #: where R_D's affordance actions are fitted: ``base`` (deprojected with each episode's camera into the robot's
    #: base frame, sampled into the current camera) or ``pixel`` (the raw (u, v, depth) numbers)
    gmm_frame: Literal["base", "pixel"] = "base"
    #: fraction of the GMM's proposals whose grasp is moved onto one of G's grasp points in the current view
    #: (their later waypoints follow): R_D's rotation and motion, G's contact point (needs G)
    anchor_fraction: float = 0.0
    #: how a trajectory's frames are ranked against the goal: the best frame or the last frame
    rank_by: Literal["best", "last"] = "best"
    #: what the goal term's cosine compares: the ``full`` feature [h, z] (the paper), or its ``stoch`` part z only
    #: (the goal image's h is the initial state's, the same for every goal)
    goal_feature: Literal["full", "stoch"] = "full"
    #: per-step rewards combined over the horizon: ``sum`` (dense: reach the goal early and stay) or ``last``
    aggregate: Literal["sum", "last"] = "sum"
    #: weight of the reward head's term next to the cosine term (0 = the paper's "world-model features only" ablation)
    reward_head_weight: float = 1.0
    #: the reward head regresses a goal *distance* (lower is better), so it enters with a minus sign
    reward_head_is_distance: bool = True
    #: precision of the world-model rollouts: ``auto`` = bf16 where it is fast (AMX CPUs, bf16 GPUs), else float32
    precision: Precision = "auto"
    #: fuse the rollout's per-step elementwise work with torch.compile (``WorldModel.compile_imagine``): the
    #: first plan compiles for tens of seconds (cached on disk after), so only worth it for many long plans
    compile: bool = True
    #: sequences scored per objective call (bounds memory); 0 = the whole population at once
    chunk: int = 0
    #: torch intra-op threads while planning (0 = leave torch's setting). On a loaded 2-core machine 1 thread
    #: is 2-3x faster than 2: CEM's many small ops pay for thread synchronisation (benchmarks/bench_planning.py)
    threads: int = 0
    seed: int = 0

    PRESETS = {
        "debug": {"gmm_proposals": 28, "affordance_proposals": 12, "iterations": 2, "top_trajectories": 4, "precision": "float32",
                  "compile": False, "rotation_floor": 0.5},
        # one CEM iteration and half the GMM's grasps on G's points: with quick- and medium-sized W's, refitting to W's
        # elites exploits its errors (plan successes over 60 trials: 3 iterations 17, 1 iteration 22, + anchoring 25; docs/run-log.md).
        # Grasp rotations that R_D's gripper rarely held with are swapped (W does not learn that they fail: medium
        # SWIM-single, three seeds, knife 0.40 -> 0.56; docs/run-log.md)
        # 150 of 500 proposals from R_D's GMM, 350 from G: with the learned detector W's GMM plans succeeded less often
        # than G's (validation worlds: medium 382 against 372 of 450 with 350 + 150, quick 334 against 322; docs/run-log.md)
        "quick": {"gmm_proposals": 150, "affordance_proposals": 350, "iterations": 1, "anchor_fraction": 0.5,
                  "top_trajectories": 6, "compile": False, "rotation_floor": 0.5},
        "paper": {},
    }
    ALIASES = {"precision": PRECISION_ALIASES}

    def validate(self) -> None:
        self.check(self.precision in PRECISIONS, "precision", CHOOSE)
        self.check(self.gmm_proposals >= 0, "gmm_proposals", "must be >= 0")
        self.check(self.affordance_proposals >= 0, "affordance_proposals", "must be >= 0")
        self.check(self.population >= 2, "gmm_proposals", "gmm_proposals + affordance_proposals must be >= 2")
        self.check(self.iterations >= 1, "iterations", "must be >= 1")
        self.check(0.0 < self.elite_fraction <= 1.0, "elite_fraction", "must lie in (0, 1]")
        self.check(self.min_std >= 0.0, "min_std", "must be >= 0")
        self.check(0.0 <= self.momentum < 1.0, "momentum", "must lie in [0, 1)")
        self.check(self.refit in ("joint", "per_source"), "refit", "choose joint or per_source")
        self.check(self.goal_feature in ("full", "stoch"), "goal_feature", "choose full or stoch")
        self.check(0.0 <= self.rotation_explore <= 1.0, "rotation_explore", "must lie in [0, 1]")
        self.check(0.0 <= self.rotation_floor <= 1.0, "rotation_floor", "must lie in [0, 1] (0 = off)")
        self.check(self.top_trajectories >= 1, "top_trajectories", "must be >= 1")
        self.check(self.gmm_frame in ("base", "pixel"), "gmm_frame", "choose base or pixel")
        self.check(0.0 <= self.anchor_fraction <= 1.0, "anchor_fraction", "must lie in [0, 1]")
        self.check(self.gmm_components >= 1, "gmm_components", "must be >= 1")
        self.check(self.chunk >= 0, "chunk", "must be >= 0 (0 = no chunking)")
        self.check(self.threads >= 0, "threads", "must be >= 0 (0 = torch's setting)")

    @property
    def population(self) -> int:
        """Sequences evaluated per CEM iteration (M + N; 2000 in the paper)."""
        return self.gmm_proposals + self.affordance_proposals

    @property
    def num_anchored(self) -> int:
        """GMM proposals re-anchored on G's grasp points."""
        return round(self.anchor_fraction * self.gmm_proposals)

    @property
    def num_elites(self) -> int:
        return max(1, round(self.elite_fraction * self.population))
