"""The stages of ``swim run``, one function per kind of stage. Each takes the run's context (:class:`RunContext`) and
its inputs' folders, names its stage (:mod:`swim.eval.stage_names`) and the key that caches it, and returns the
finished stage (:class:`Done`: folder and summary). The work runs in a module-level body ``_<stage>(..., folder)``
only when the stage is not cached; :func:`swim.eval.benchmark.run_stages` calls them in order."""

from __future__ import annotations

import shutil
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from swim.affordance.train import train as train_g
from swim.agents.deploy import build_agent, run_trials, trial_seed
from swim.agents.kinds import AgentKind
from swim.agents.policy import collect_episodes
from swim.agents.rewards import compute_labels, load_labels, reward_fn
from swim.agents.sources import source_for
from swim.data.episodes import EpisodeDataset, EpisodeWriter
from swim.eval import stage_names as names
from swim.eval.detector import make_detector
from swim.eval.run_config import collection_seed
from swim.eval.run_state import Done, RunContext
from swim.eval.stages import StageError
from swim.extraction.pipeline import run_extraction
from swim.humanvideo.generate import generate
from swim.machine import usable_cores
from swim.sim.rollout import make_policy
from swim.worldmodel.data import ClipSequences, EpisodeSequences
from swim.worldmodel.head import train as train_head
from swim.worldmodel.train import train as train_w


def human_video(ctx: RunContext) -> Done:
    """Synthetic egocentric human videos in the EPIC-KITCHENS layout."""
    c = ctx.config
    return ctx.stage(names.HUMANVIDEO, {"clips": c.human_clips, "cfg": c.humanvideo}, partial(_human_video, ctx))


def _human_video(ctx: RunContext, folder: Path) -> dict[str, Any]:
    c = ctx.config
    s = generate(folder, c.human_clips, c.seed, c.humanvideo, workers=usable_cores())
    return {k: s[k] for k in s if isinstance(s[k], (int, float, str))}


def extract_clips(ctx: RunContext, videos: Path) -> Done:
    """The affordance clips extracted from the human videos in ``videos``."""
    return ctx.stage(names.CLIPS, {"cfg": ctx.config.extraction}, partial(_extract_clips, ctx, videos))


def _extract_clips(ctx: RunContext, videos: Path, folder: Path) -> dict[str, Any]:
    s = run_extraction(videos, folder, ctx.config.extraction)
    if s["kept"] == 0:
        raise StageError(f"extraction kept no clip of {s['clips']} ({s['rejected']}); generate more human video")
    return {"kept": s["kept"], "clips": s["clips"], "rejected": s["rejected"]}


def train_affordance(ctx: RunContext, clips: Path) -> Done:
    """G trained on the clips."""
    return ctx.stage(names.AFFORDANCE, {"cfg": ctx.config.affordance}, partial(_train_affordance, ctx, clips))


def _train_affordance(ctx: RunContext, clips: Path, folder: Path) -> dict[str, Any]:
    r = train_g(ctx.config.affordance, clips, folder, log=ctx.log)
    return {**r.metrics, "precision": r.precision}


def train_detector(ctx: RunContext) -> Done:
    """The detector learned from labelled renders of worlds no other stage uses, with its held-out box quality."""
    c = ctx.config
    return ctx.stage(names.DETECTOR, {"cfg": c.detector, "tasks": c.tasks}, partial(_train_detector, ctx))


def _train_detector(ctx: RunContext, folder: Path) -> dict[str, Any]:
    return make_detector(ctx.config.detector, ctx.config.tasks, folder, log=ctx.log)


def pretrain(ctx: RunContext, clips: Path) -> Done:
    """W pre-trained on the clips (mode 0)."""
    return ctx.stage(names.PRETRAIN, {"cfg": ctx.config.pretrain}, partial(_pretrain, ctx, clips))


def _pretrain(ctx: RunContext, clips: Path, folder: Path) -> dict[str, Any]:
    job = ctx.config.pretrain
    r = train_w(job, ClipSequences(str(clips), job.model.image_size, job.train.clip_depth_range), folder)
    return {"step": r.step, **r.metrics, "precision": r.precision}


def collect(ctx: RunContext, affordance: Path, detector: Path | None, actions: str = "affordance") -> dict[str, Done]:
    """Each task's reward-free episodes with G's proposals (``actions`` "affordance"; G in ``affordance``) or, for the
    ``pix`` agents, with pixels uniform in the crop (``cartesian``: Cartesian deltas after a grasp at its centre), in
    the same worlds, G's region from the detector in ``detector``: one stage per task."""
    c = ctx.config
    out = {}
    for task in c.tasks:
        key = {"episodes": c.episodes_per_task, "image_size": c.image_size, "seed0": collection_seed(task, c.seed),
               "region": c.agent.region, **_detector_key(ctx, detector)}
        if actions != "affordance":
            key.update(policy=actions, sample=c.affordance.sample)
        out[task] = ctx.stage(names.collection(task, actions), key, partial(_collect, ctx, task, actions, affordance, detector))
    return out


def _detector_key(ctx: RunContext, detector: Path | None) -> dict[str, str]:
    """What a stage that acts adds to its key for the detector it sees through (nothing where the region uses none)."""
    return {"detector": ctx.rel(detector)} if detector is not None else {}


def _collect(ctx: RunContext, task: str, actions: str, affordance: Path, detector: Path | None, folder: Path) -> dict[str, Any]:
    c = ctx.config
    # the collection policies are registered by their action space's name (swim.agents.policy)
    source = {"affordance": ctx.affordance(affordance)} if actions == "affordance" else {"sample": c.affordance.sample}
    policy = make_policy(actions, region=c.agent.region, **source)
    s = collect_episodes(task, policy, c.episodes_per_task, folder, seed=collection_seed(task, c.seed), image_size=c.image_size,
                         detector=ctx.detector(detector))
    return {k: v for k, v in s.items() if k != "new"}  # "new" counts one invocation's episodes: a resumed
    # stage would report fewer, and results.json would differ from an uninterrupted run's


def label(ctx: RunContext, root: Path) -> Done:
    """Reward labels of the episodes in ``root``: one stage per episode folder, so that a later round reuses them."""
    c = ctx.config
    key = {"root": ctx.rel(root), "features": c.features, "input": c.feature_input_size, "goals": True}
    return ctx.stage(names.labels(root.relative_to(ctx.cache.root)), key, partial(_label, ctx, root))


def _label(ctx: RunContext, root: Path, folder: Path) -> dict[str, Any]:
    compute_labels([root], ctx.backend(), folder, ctx.goals(), ctx.log)
    return {"episodes": len(list(root.glob("episode_*.npz")))}


def finetune(ctx: RunContext, kind: AgentKind, key: str, round_: int, roots: list[Path], labels: list[Path],
             init: Path | None, iterations: int | None = None) -> Done:
    """The W of agent ``kind`` for ``key`` (a robot or a task) in round ``round_``: trained from ``init`` (None:
    from scratch) on the episodes in ``roots``, labelled in ``labels`` (one per root), for ``iterations`` (None:
    the fine-tuning schedule's)."""
    job = ctx.config.finetune_job(iterations)
    return ctx.stage(names.model(kind, key, round_), {"cfg": job, "roots": [ctx.rel(r) for r in roots], "init": ctx.rel(init)},
                     partial(_finetune, ctx, roots, labels, init, iterations))


def _labelled(ctx: RunContext, roots: list[Path], labels: list[Path]) -> EpisodeSequences:
    """The episodes in ``roots`` with their reward labels from ``labels`` (one per root), at fine-tuning's sizes."""
    job = ctx.config.finetune_job()
    rewards = [r for root, lab in zip(roots, labels) for r in load_labels(lab, [root])]
    return EpisodeSequences([str(r) for r in roots], job.model.image_size, job.train.seq_len, reward_fn(rewards))


def _finetune(ctx: RunContext, roots: list[Path], labels: list[Path], init: Path | None, iterations: int | None,
              folder: Path) -> dict[str, Any]:
    r = train_w(ctx.config.finetune_job(iterations), _labelled(ctx, roots, labels), folder, init=init)
    return {"step": r.step, **r.metrics, "precision": r.precision}


def task_head(ctx: RunContext, kind: AgentKind, key: str, task: str, round_: int, model: Path, roots: list[Path],
              labels: list[Path]) -> Done:
    """The W in ``model`` (agent ``kind``'s for ``key`` in round ``round_``) with its reward head fitted to ``task``'s
    episodes in ``roots``, labelled in ``labels`` (one per root)."""
    key_ = {"cfg": ctx.config.head, "model": ctx.rel(model), "roots": [ctx.rel(r) for r in roots]}
    return ctx.stage(names.head(kind, key, task, round_), key_, partial(_task_head, ctx, model, roots, labels))


def _task_head(ctx: RunContext, model: Path, roots: list[Path], labels: list[Path], folder: Path) -> dict[str, Any]:
    r = train_head(ctx.config.head, model, _labelled(ctx, roots, labels), folder)
    return {"step": r.step, **r.metrics}


def deploy(ctx: RunContext, kind: AgentKind, task: str, round_: int, model: Path | None, rd: list[Path],
           affordance: Path, detector: Path | None, practice: bool = False) -> Done:
    """The trials of agent ``kind`` in ``task`` in round ``round_``, planning through the W in ``model`` (None: a BC
    agent) over the episodes in ``rd``, with G from ``affordance`` looking where the detector in ``detector`` boxes the task's object: its evaluation (every round in the same worlds) or,
    with ``practice``, its practice trials in the round's own fresh worlds (:func:`~swim.agents.deploy.trial_seed`)."""
    c = ctx.config
    seed0 = trial_seed(c.seed, round_ if practice else None, c.trials)
    key = {"kind": kind.name, "task": task, "model": ctx.rel(model), "rd": [ctx.rel(r) for r in rd], "trials": c.trials,
           "agent": c.agent, "seed0": seed0, **_detector_key(ctx, detector)}
    name = (names.practice if practice else names.deploy)(kind.name, task, round_)
    return ctx.stage(name, key, partial(_deploy, ctx, kind, task, seed0, model, rd, affordance, detector))


def _deploy(ctx: RunContext, kind: AgentKind, task: str, seed0: int, model: Path | None, rd: list[Path],
            affordance: Path, detector: Path | None, folder: Path) -> dict[str, Any]:
    c = ctx.config
    episodes = list(EpisodeDataset(*rd))
    shutil.rmtree(folder / "episodes", ignore_errors=True)  # trials of an interrupted attempt are redone
    source = source_for(kind.actions, ctx.affordance(affordance) if kind.actions == "affordance" else None, c.affordance.sample)
    agent = build_agent(kind.name, episodes, c.agent, world_model=None if model is None else str(model), affordance=source,
                        features=None if kind.uses_world_model else ctx.backend())
    if kind.uses_world_model:
        agent = agent.keep_pictures()
    writer = EpisodeWriter(folder / "episodes")
    res = run_trials(agent, task, c.trials, seed=seed0, image_size=c.image_size, on_trial=lambda i, ep: writer.append(ep),
                     detector=ctx.detector(detector))
    s = res.summary()
    s["prepare_seconds"] = agent.prepare_seconds
    p = res.first_plan
    if p is not None and p.proposals is not None:
        np.savez(folder / "first_plan.npz", proposals=p.proposals, scores=p.scores, plan=p.actions,
                 frame=res.episodes[0].rgb[0], goal=ctx.goals()(task, res.episodes[0].seed, c.image_size))
    return s
