"""The names of ``swim run``'s stages, each a folder of ``OUT/stages/``: written here once for the runner, the report
and the tools that read a finished run (``swim diagnose``). Round 0, the first evaluation, names its stages without a
prefix (``finetune-franka``, ``deploy-swim-cabinet``, ``practice-swim-cabinet``); continual round k >= 1 prefixes
``round<k>-`` (``round1-finetune-franka``, ``round1-deploy-swim-cabinet``)."""

from __future__ import annotations

from pathlib import Path

from swim.agents.kinds import AgentKind

HUMANVIDEO = "humanvideo"  # synthetic egocentric human videos
CLIPS = "clips"  # the affordance clips extracted from them
AFFORDANCE = "affordance"  # G
PRETRAIN = "pretrain"  # W pre-trained on the clips
DETECTOR = "detector"  # the detector learned from labelled simulator renders


def _round(round_: int) -> str:
    return "" if round_ == 0 else f"round{round_}-"


def collection(task: str, actions: str) -> str:
    """The reward-free episodes of ``task`` in an action space: ``collect-cabinet`` (G), ``collect-pix-cabinet``,
    ``collect-cartesian-cabinet``."""
    return f"collect-{task}" if actions == "affordance" else f"collect-{actions}-{task}"


def labels(root: Path) -> str:
    """The reward labels of the episode folder ``root`` (relative to the stages): ``rewards-collect-cabinet``,
    ``rewards-deploy-swim-cabinet-episodes``."""
    return "rewards-" + "-".join(root.parts)


def model(kind: AgentKind, key: str, round_: int = 0) -> str:
    """The W of an agent: ``finetune-`` (pre-trained) or ``mbrl-`` (from scratch), ``pix-`` / ``cartesian-`` for those
    action spaces, then the robot (joint) or the task (single): finetune-franka, mbrl-pix-can, round1-finetune-franka."""
    space = "" if kind.actions == "affordance" else f"-{kind.actions}"
    return _round(round_) + ("finetune" if kind.pretrained else "mbrl") + space + f"-{key}"


def head(kind: AgentKind, key: str, task: str, round_: int = 0) -> str:
    """The W of an agent with its reward head fitted to one task (:mod:`swim.worldmodel.head`): the W's name, then
    ``-head-<task>``: finetune-stretch-head-can, round1-finetune-stretch-head-can."""
    return f"{model(kind, key, round_)}-head-{task}"


def planner(kind: AgentKind, key: str, task: str, task_heads: bool, round_: int = 0) -> str:
    """The W that the agent plans ``task`` with: its task head's (``task_heads``: :meth:`RunConfig.task_head`) or
    the W itself."""
    return head(kind, key, task, round_) if task_heads else model(kind, key, round_)


def deploy(agent: str, task: str, round_: int = 0) -> str:
    """The evaluation trials of ``agent`` in ``task``: deploy-swim-cabinet, round1-deploy-swim-cabinet."""
    return f"{_round(round_)}deploy-{agent}-{task}"


def practice(agent: str, task: str, round_: int = 0) -> str:
    """The practice trials of ``agent`` in ``task`` (data for the next round): practice-swim-cabinet,
    round1-practice-swim-cabinet."""
    return f"{_round(round_)}practice-{agent}-{task}"
