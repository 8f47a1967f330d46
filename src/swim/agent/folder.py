"""A trained agent as one folder (format ``swim.agent``, version 1): everything deployment needs for each task, in
safetensors and JSON only, with a manifest of sha256 sums that :func:`load` checks before it reads anything.

```
AGENT/
  agent.json            format, version, agent kind, camera size, the agent config, the parts of each task
  README.md             the model card: the run's figures and the CPU they were measured on
  affordance/           G (config.json, model.safetensors)
  detector/             the learned detector that boxes the task's object for G's crop (where the region uses one)
  world_models/<name>/  W, one per robot (joint) or task (single); a task-head copy per Stretch task
  episodes/<task>.*     R_D: the episodes the proposal distribution is fitted from at each plan
  manifest.json         size and sha256 of every file above
```
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swim.agent.episodes import read_episodes
from swim.data.episodes import Episode
from swim.errors import SwimError
from swim.manifest import check_manifest

FORMAT = "swim.agent"
VERSION = 1
SPEC = "agent.json"
CARD = "README.md"


class AgentFolderError(SwimError, ValueError):
    """A folder that is no swim agent folder, or of another version."""


@dataclass(frozen=True)
class TaskParts:
    """What one task of an agent folder plans with: its robot, its W's folder and its R_D's file stem."""

    robot: str
    world_model: Path
    episodes: Path


@dataclass(frozen=True)
class TrainedAgent:
    """An agent folder, checked against its manifest: :meth:`planner` builds the agent of one task."""

    path: Path
    kind: str  # swim.agents.kinds name
    config: Any  # swim.agents.swim_agent.AgentConfig
    image_size: int  # the camera size W and G were trained at
    affordance: Path
    detector: Path | None
    tasks: dict[str, TaskParts]
    source: dict[str, Any]  # the run, round and stages it was exported from

    @property
    def card(self) -> str:
        """The model card (README.md)."""
        return (self.path / CARD).read_text()

    def parts(self, task: str) -> TaskParts:
        if task not in self.tasks:
            raise AgentFolderError(f"{self.path}: the agent was exported for {', '.join(self.tasks)}, not {task!r}; "
                                   "export it from a run that trained that task")
        return self.tasks[task]

    def episodes(self, task: str) -> list[Episode]:
        """R_D of ``task``."""
        return read_episodes(self.parts(task).episodes)

    def planner(self, task: str) -> Any:
        """The agent of ``task`` (:func:`swim.agents.deploy.build_agent`): W, R_D, G and the saved config."""
        from swim.affordance import load as load_affordance
        from swim.agents.deploy import build_agent

        return build_agent(self.kind, self.episodes(task), self.config, world_model=str(self.parts(task).world_model),
                           affordance=load_affordance(self.affordance))


def load(path: str | Path) -> TrainedAgent:
    """The agent folder ``path`` (``swim agent export``, or a run's ``agent/``); every file is checked against the
    manifest first, so a missing, truncated or changed file is refused in one line naming it."""
    from swim.agents.swim_agent import AgentConfig

    path = Path(path)
    spec_path = path / SPEC
    if not spec_path.is_file():
        raise AgentFolderError(f"{path}: no {SPEC}; not a swim agent folder: make one with `swim agent export --run DIR "
                               "--out AGENT` (swim run writes one in RUN/agent)")
    check_manifest(path)
    spec = json.loads(spec_path.read_text())
    if spec.get("format") != FORMAT or spec.get("version") != VERSION:
        raise AgentFolderError(f"{spec_path}: format {spec.get('format')!r} version {spec.get('version')!r}; this swim "
                               f"reads {FORMAT!r} version {VERSION}: export the agent again with this version")
    return TrainedAgent(
        path=path, kind=spec["agent"], config=AgentConfig.from_dict(spec["config"]), image_size=int(spec["image_size"]),
        affordance=path / spec["affordance"], detector=path / spec["detector"] if spec.get("detector") else None,
        tasks={t: TaskParts(p["robot"], path / p["world_model"], path / p["episodes"]) for t, p in spec["tasks"].items()},
        source=spec.get("source", {}))
