"""What the stages of ``swim run`` share: the run's context (:class:`RunContext`: its config, stage cache and folder,
and what is built once for many stages) and its state (:class:`RunState`: what the stages made, read by the next
stages and the report)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

from swim.affordance import AffordanceConfig, AffordanceModel, load
from swim.agents.rewards import GoalCache
from swim.eval.run_config import RunConfig
from swim.detection.learned import LearnedDetector
from swim.eval.stages import StageCache, StageError
from swim.features import FeatureBackend, FeatureError, make_backend
from swim.features.r3m import missing_weights_message


@dataclass(frozen=True)
class Done:
    """A finished stage: its folder and its summary."""

    path: Path
    summary: dict[str, Any]


@dataclass
class Round:
    """One evaluation. Round 0 trains every agent's W and deploys every agent; continual round k >= 1 fine-tunes
    SWIM's W on R_D grown by the earlier rounds' practice trials and deploys SWIM again, in round 0's worlds."""

    index: int
    rd: dict[str, dict[str, list[Path]]]  # R_D per action space ("affordance", "pix", "cartesian") and task: episode folders
    models: dict[str, dict[str, Path]] = field(default_factory=dict)  # W per agent and robot (joint) or task (single)
    trials: dict[str, dict[str, Done]] = field(default_factory=dict)  # the evaluation's deploy stage per agent and task
    practice: dict[str, Done] = field(default_factory=dict)  # SWIM's practice trials per task (R_D of the next round)


@dataclass
class RunState:
    """What the stages of one run made, in the order they make it."""

    human_video: Path
    clips: Path  # the affordance clips extracted from the human video
    affordance: Path  # G
    pretrain: Path  # W pre-trained on the clips
    detector: Path | None  # the learned detector (its renders, weights, held-out quality); None: the region uses none
    collections: dict[str, dict[str, Done]] = field(default_factory=dict)  # reward-free episodes per action space, task
    rounds: list[Round] = field(default_factory=list)


class RunContext:
    """One run's config (``spec`` as given, ``config`` with the seed applied: :meth:`RunConfig.seeded`), its folder
    ``out``, its stage cache in ``out/stages``, and the things several stages use, built on first use (the
    goal-distance feature backend, the goal images, G's model)."""

    def __init__(self, config: RunConfig, out: str | Path, log: Callable[[str], None] = print,
                 fail_at: str | None = None) -> None:
        if config.features == "r3m" and not Path(config.r3m_weights).is_file():
            raise FeatureError(missing_weights_message(config.r3m_weights) + " (RunConfig.r3m_weights: --set r3m_weights=PATH)")
        self.spec, self.config, self.out, self.log = config, config.seeded(), Path(out), log
        self.cache = StageCache(self.out / "stages", log)
        self.fail_at = fail_at  # tests: raise inside this stage, after its work, before it is marked done
        self._backend: FeatureBackend | None = None
        self._goals: GoalCache | None = None
        self._affordance: dict[Path, tuple[AffordanceModel, AffordanceConfig]] = {}
        self._detector: dict[Path, Any] = {}

    def stage(self, name: str, key: Mapping[str, Any], fn: Callable[[Path], Mapping[str, Any] | None]) -> Done:
        """Run stage ``name`` (``fn(folder)``) unless it finished with this ``key`` (the run's seed added)."""
        def run(folder: Path) -> Mapping[str, Any] | None:
            summary = fn(folder)
            if self.fail_at == name:
                raise RuntimeError(f"injected failure in stage {name}")
            return summary
        return Done(self.cache.path(name), self.cache.run(name, {"seed": self.config.seed, **key}, run))

    def rel(self, path: Path | None) -> str:
        """A stage's input folder as the stage keys name it: relative to the run's stages (a run folder can move)."""
        if path is None:
            return "None"
        try:
            return str(Path(path).relative_to(self.cache.root))
        except ValueError:
            return str(path)

    def backend(self) -> FeatureBackend:
        """The goal-distance feature space of the reward labels and of BC."""
        if self._backend is None:
            c = self.config
            self._backend = make_backend(c.features, c.r3m_weights or None, input_size=c.feature_input_size)
        return self._backend

    def goals(self) -> GoalCache:
        """Goal images, each rendered once."""
        if self._goals is None:
            self._goals = GoalCache()
        return self._goals

    def detector(self, path: Path | None) -> Any:
        """The detector G's region asks for (``agent.region.source``): the learned one in its stage folder ``path``,
        loaded once; None where the region uses none (the stand-in, the goal difference, the whole image)."""
        source = self.config.agent.region.source
        if source == "open_vocab":
            raise StageError("swim run trains and uses the learned detector; agent.region.source = open_vocab is for a "
                             "real robot (swim collect / swim deploy --detector DIR)")
        if source != "learned" or path is None:
            return None
        if path not in self._detector:
            self._detector[path] = LearnedDetector.load(path)
        return self._detector[path]

    def affordance(self, path: Path) -> tuple[AffordanceModel, AffordanceConfig]:
        """G, loaded from its stage folder ``path`` once."""
        if path not in self._affordance:
            self._affordance[path] = load(path)
        return self._affordance[path]
