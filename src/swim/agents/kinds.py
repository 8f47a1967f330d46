"""The agents of the paper's Table 1, as what each is made of: where its mode-0 pixels come from (in collection
and in planning), whether it plans through a world model, trained on which data, from which start.

The names are the paper's ("Baselines and Ablations"): SWIM is the joint W per robot pre-trained on human video;
``-single`` agents fine-tune one W per task on that task's episodes only; MBRL agents start W from scratch;
``pix`` agents draw their grasp and post-grasp pixels uniformly in the task's crop instead of from G, collection
included; the ``cartesian`` agent (the paper's MBRL) acts with Cartesian actions only, from a start near the crop's
centre, closing the gripper with a Cartesian action's grip command (:class:`swim.agents.sources.CartesianSource`); BC agents rank R_D in a pretrained feature space and execute a GMM sample, without a model.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class AgentKind:
    name: str  # as ``swim run --set agents=...`` and ``swim deploy --agent`` name it
    paper: str  # the row of the paper's Table 1
    actions: Literal["affordance", "pix", "cartesian"]  # G's pixels, uniform in the crop, or Cartesian deltas
    world_model: Literal["joint", "single"] | None  # one W per robot, one per task, or none (filtered BC)
    pretrained: bool = False  # W fine-tuned from the human-video pre-training (else trained from scratch)

    @property
    def uses_world_model(self) -> bool:
        return self.world_model is not None


KINDS: dict[str, AgentKind] = {k.name: k for k in (
    AgentKind("swim", "SWIM", "affordance", "joint", pretrained=True),
    AgentKind("swim_single", "SWIM-single", "affordance", "single", pretrained=True),
    AgentKind("mbrl_affordance", "MBRL-Affordance-joint", "affordance", "joint"),
    AgentKind("mbrl_affordance_single", "MBRL-Affordance-single", "affordance", "single"),
    AgentKind("mbrl_single", "MBRL-single", "cartesian", "single"),
    AgentKind("mbrl_pix_single", "MBRL-Pix-single", "pix", "single"),
    AgentKind("bc_affordance", "BC-Affordance", "affordance", None),
    AgentKind("bc_pix", "BC-Pix", "pix", None),
)}
AGENTS = tuple(KINDS)
