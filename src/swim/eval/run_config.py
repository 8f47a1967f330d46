"""What one ``swim run`` is: its config (:class:`RunConfig`, composed of the parts' configs, with presets) and the
worlds it collects in (:func:`collection_seed`; it evaluates in :func:`swim.agents.deploy.trial_seed`'s), its tasks
grouped by robot."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

from swim.affordance.config import AffordanceConfig
from swim.agents.kinds import AGENTS, AgentKind
from swim.agents.swim_agent import AgentConfig
from swim.config import Config
from swim.detection.config import DetectorConfig
from swim.extraction.extract import ExtractionConfig
from swim.humanvideo.config import HumanVideoConfig
from swim.sim.tasks.base import TASKS, task_names
from swim.worldmodel.config import TrainConfig, WorldModelJobConfig
from swim.worldmodel.head import HeadConfig


@dataclass(frozen=True)
class RunConfig(Config):
    """Everything ``swim run`` does, composed of the parts' configs. Presets: debug (tests), quick, paper."""

    seed: int = 0
    tasks: tuple[str, ...] = ("cabinet", "veggies", "knife", "drawer", "dishwasher", "can")
    human_clips: int = 2000  # annotated segments of synthetic human video
    humanvideo: HumanVideoConfig = HumanVideoConfig()
    extraction: ExtractionConfig = ExtractionConfig()
    affordance: AffordanceConfig = AffordanceConfig()
    #: the detector that boxes the task's object for G's crop (agent.region.source = learned): trained on labelled
    #: renders of worlds no collection, practice or trial uses
    detector: DetectorConfig = DetectorConfig()
    pretrain: WorldModelJobConfig = WorldModelJobConfig()
    finetune: TrainConfig = TrainConfig(batch_size=24, iterations=200)  # a single-task W: 200 iterations, batch 24
    #: a joint W (one per robot, trained on all its tasks' episodes) trains ``finetune.iterations`` x this: the paper's
    #: 300 against 200; 3.0 gives each task's episodes as many passes as a single W gives its own (three tasks a robot)
    joint_finetune_scale: float = 1.5
    episodes_per_task: int = 50
    image_size: int = 64  # camera size of the simulated robots
    features: str = "efficientnet_lite0"  # goal-distance space of the reward labels (and BC): or "r3m"
    r3m_weights: str = ""
    feature_input_size: int = 224
    #: robots whose joint W plans each task with its reward head refitted to that task's episodes, the rest of W frozen
    #: (:mod:`swim.worldmodel.head`). The Stretch's joint head carries the dishwasher's rule over to the can's lid; the
    #: Franka's tasks share one scene and plan better with the joint head (validation worlds, docs/run-log.md)
    task_heads: tuple[str, ...] = ("stretch",)
    head: HeadConfig = HeadConfig()
    agent: AgentConfig = AgentConfig()
    agents: tuple[str, ...] = ("swim", "mbrl_affordance", "bc_affordance")  # all of Table 1: `swim run --table1`
    trials: int = 25
    continual_rounds: int = 1
    continual_iterations: int = 50

    PRESETS: ClassVar = {
        "debug": {"tasks": ("cabinet", "drawer"), "human_clips": 10, "episodes_per_task": 4, "trials": 2,
                  "feature_input_size": 64, "agents": ("swim", "bc_affordance"), "continual_iterations": 1,
                  "joint_finetune_scale": 1.0},
        # quick leaves out the continual rounds (medium's two), whose practice trials would double its deployment time
        "quick": {"human_clips": 60, "episodes_per_task": 25, "feature_input_size": 128, "agents": ("swim", "bc_affordance"),
                  "continual_rounds": 0, "continual_iterations": 2, "joint_finetune_scale": 1.0},
        "paper": {},
    }
    #: preset values of nested fields (Config.PRESETS holds only this class's own fields)
    NESTED: ClassVar[Mapping[str, Mapping[str, Any]]] = {
        "debug": {"humanvideo.width": "160", "humanvideo.height": "120", "extraction.compensate_camera": "false",
                  "finetune.iterations": "2", "finetune.batches_per_iteration": "3", "finetune.batch_size": "4",
                  "finetune.seq_len": "6", "finetune.free_nats": "0", "head.steps": "20", "head.batch_size": "32", "finetune.pictures": "false", "finetune.precision": "float32",
                  "pretrain.train.pictures": "false"},
        "quick": {"humanvideo.width": "160", "humanvideo.height": "128", "extraction.compensate_camera": "false",
                  "extraction.image_size": "64", "affordance.train.steps": "60", "affordance.train.batch_size": "16",
                  "affordance.train.checkpoint_every": "20",
                  "pretrain.train.iterations": "4", "pretrain.train.batches_per_iteration": "25",
                  "finetune.iterations": "6", "finetune.batches_per_iteration": "25", "finetune.batch_size": "12",
                  "finetune.seq_len": "10", "finetune.pictures": "false", "pretrain.train.pictures": "false"},
        "paper": {"finetune.seq_len": "10", "finetune.iterations": "200", "finetune.batch_size": "24", "finetune.micro_batch": "auto"},
    }

    #: saved before the fields: a joint W trained as long as a single one; planned with W's own reward head
    LEGACY: ClassVar = {"joint_finetune_scale": 1.0, "task_heads": ()}

    #: ``medium``: quick's W trained longer on more data, the joint W as many passes over each task's episodes as a single
    #: W (3 x 20 iterations: SWIM 0.52 -> 0.56 over three seeds), two continual rounds of 1 iteration each, each from
    #: the round before's W (medium Table 1, three seeds, the same worlds: round 2 after 1 iteration a round against 4,
    #: 64 trials gained, 27 lost, 0.89 against 0.81; in validation worlds 0.88 against 0.85; 12 a round had been worse
    #: than 4 too), for success in about 20 minutes a seed on 2 cores (docs/run-log.md). G keeps quick's 60 steps: a 600-step G made success worse (seed 0: 0.44 against 0.49); 100 episodes a task instead of 40 too
    #: (0.59 against 0.65 over three seeds, the same training length)
    DERIVED_PRESETS: ClassVar = {
        "medium": ("quick", {"human_clips": "200", "episodes_per_task": "40", "pretrain.train.iterations": "24",
                             "finetune.iterations": "20", "joint_finetune_scale": "3", "continual_iterations": "1",
                             "continual_rounds": "2"}),
    }

    @classmethod
    def preset(cls, name: str) -> "RunConfig":
        if name in cls.DERIVED_PRESETS:
            return super().preset(name)
        return super().preset(name).with_overrides(dict(cls.NESTED.get(name, {})))

    def validate(self) -> None:
        known = task_names()
        self.check(len(self.tasks) >= 1 and all(t in known for t in self.tasks), "tasks", f"choose among {', '.join(known)}")
        self.check(self.human_clips >= 1, "human_clips", "must be >= 1")
        self.check(1 <= self.episodes_per_task <= COLLECTION_STRIDE, "episodes_per_task",
                   f"must lie in 1..{COLLECTION_STRIDE} (each task's collection worlds span {COLLECTION_STRIDE} seeds)")
        self.check(1 <= self.trials and (self.continual_rounds + 1) * self.trials <= 1000, "trials",
                   "(continual_rounds + 1) x trials must be <= 1000 (the evaluation and each practice in worlds 100000 + 1000 s + ...)")
        self.check(self.continual_rounds >= 0, "continual_rounds", "must be >= 0")
        self.check(self.continual_iterations >= 1, "continual_iterations", "must be >= 1")
        self.check(self.joint_finetune_scale > 0, "joint_finetune_scale", "must be > 0 (1.0: a joint W trains as long as a single one)")
        self.check(all(a in AGENTS for a in self.agents) and "swim" in self.agents, "agents",
                   f"choose among {', '.join(AGENTS)}, swim included")
        robots = {TASKS[t].robot_name for t in known}
        self.check(set(self.task_heads) <= robots, "task_heads", f"name robots among {', '.join(sorted(robots))} (or none)")
        self.check(self.features in ("efficientnet_lite0", "r3m"), "features", "efficientnet_lite0 or r3m")
        self.check(self.features != "r3m" or bool(self.r3m_weights), "r3m_weights",
                   "features = r3m needs the R3M ResNet18 file: --set r3m_weights=PATH")

    def seeded(self) -> "RunConfig":
        """The config the stages run: ``seed`` added to the training seeds of G, W's pre-training and fine-tuning
        and the task heads,
        so that one seed changes every random draw of the run (human videos, initial weights, batches, robot
        data, trials). Seed 0 leaves the parts' seeds as they are."""
        if self.seed == 0:
            return self
        return self.with_overrides({"affordance.train.seed": str(self.affordance.train.seed + self.seed),
                                    "pretrain.train.seed": str(self.pretrain.train.seed + self.seed),
                                    "finetune.seed": str(self.finetune.seed + self.seed),
                                    "head.seed": str(self.head.seed + self.seed)})

    def joint_iterations(self) -> int:
        """Round 0's fine-tuning iterations of a joint W: ``finetune.iterations`` x ``joint_finetune_scale``, at least 1."""
        return max(1, round(self.finetune.iterations * self.joint_finetune_scale))

    def task_head(self, kind: AgentKind, key: str) -> bool:
        """Whether agent ``kind``'s W for ``key`` (a robot or a task) plans each task with a task head: a joint W of a
        robot in ``task_heads``."""
        return kind.world_model == "joint" and key in self.task_heads

    def finetune_job(self, iterations: int | None = None) -> WorldModelJobConfig:
        """The fine-tuning job: the pre-trained model's architecture with the fine-tuning schedule."""
        train = self.finetune if iterations is None else self.finetune.with_overrides({"iterations": str(iterations)})
        return WorldModelJobConfig(model=self.pretrain.model, train=train)


#: collection worlds of task k (in ``task_names()`` order) start at ``k * COLLECTION_STRIDE + seed``, so the tasks
#: that share a scene (the play kitchen's three) collect in different worlds; all stay below swim.agents.deploy.DEPLOY_SEED
COLLECTION_STRIDE = 1000


def collection_seed(task: str, seed: int) -> int:
    """World seed of episode 0 of ``task``'s collection in a run of ``seed`` (episode i: this + i)."""
    return task_names().index(task) * COLLECTION_STRIDE + seed


def robots_of(tasks: tuple[str, ...]) -> dict[str, list[str]]:
    """Tasks grouped by robot (one joint model per robot), in the given order."""
    task_names()  # registers the tasks in TASKS
    out: dict[str, list[str]] = {}
    for t in tasks:
        out.setdefault(TASKS[t].robot_name, []).append(t)
    return out
