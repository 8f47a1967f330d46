"""``swim run``: the whole paper on the built-in simulated benchmark, every stage cached on disk.

Stages (each a folder of ``OUT/stages/`` with a ``stage.json`` when finished, :class:`~swim.eval.stages.StageCache`;
one function of :mod:`swim.eval.run_stages` per kind, named by :mod:`swim.eval.stage_names`):

1. ``humanvideo``: synthetic egocentric human videos (EPIC-KITCHENS layout, :mod:`swim.humanvideo`);
2. ``clips``: affordance clips extracted from them (:mod:`swim.extraction`);
3. ``affordance``: G trained on the clips; 4. ``pretrain``: W pre-trained on the clips (mode 0); ``detector``: the
   detector that boxes each task's whole object from pixels for G's crop, trained on labelled renders of worlds no
   other stage uses, with its held-out box quality (:mod:`swim.eval.detector`);
5. ``collect-<task>``: reward-free robot episodes in each of the six tasks, executing G (``collect-pix-<task>``:
   the same worlds with pixels uniform in the crop, for the pix agents);
6. round 0 (:func:`run_round`), for each agent of ``agents`` (``--table1`` runs all of :mod:`swim.agents.kinds`):
   ``rewards-<episode folder>``: goal-distance labels of every frame (:mod:`swim.agents.rewards`);
   ``finetune-<robot>``: SWIM's joint W per robot (Franka tasks, Stretch tasks) from the pre-trained W; the other
   agents' W (:func:`swim.eval.stage_names.model`): ``mbrl-<robot>`` without human pre-training
   (MBRL-Affordance-joint), ``finetune-<task>`` / ``mbrl-<task>`` / ``mbrl-pix-<task>`` one per task;
   ``<W>-head-<task>``: a joint W of a robot in ``task_heads`` with its reward head refitted to one task's
   episodes (:mod:`swim.worldmodel.head`), the W that task's trials plan with;
   ``deploy-<agent>-<task>``: ``trials`` trials per task and agent;
7. continual rounds k = 1.. ``continual_rounds``, by the same function: before each, ``[round<k-1>-]practice-swim-<task>``
   runs SWIM's trials in worlds of their own (never evaluated in) and they join R_D; ``round<k>-finetune-<robot>``
   trains SWIM's W ``continual_iterations`` more (its task heads refitted on the grown R_D),
   ``round<k>-deploy-swim-<task>`` evaluates it in round 0's worlds, so the rounds' W's meet the same worlds;
8. the report (``OUT/report``, :mod:`swim.eval.results`): results.json, table1.md (every agent beside the paper's
   Table 1), plots, imagined-vs-real rollouts, CEM proposals, index.html.
   results.json records the versions of the key packages (``settings.versions``) and what each part's
   precision resolved to (``precision``, from the stages' summaries; :mod:`swim.nn.precision`).

A rerun of the same command skips finished stages and resumes the unfinished one inside its folder
(checkpoints, episode-by-episode collection and trials).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable

from swim.agents.kinds import KINDS, AgentKind
from swim.data.lock import claim
from swim.eval.export import export_agent
from swim.eval.report import write_report
from swim.eval.results import run_pictures, run_results
from swim.eval.run_config import RunConfig, robots_of
from swim.eval.run_stages import (collect, deploy, extract_clips, finetune, human_video, label, pretrain, task_head,
                                  train_affordance, train_detector)
from swim.eval.run_state import Round, RunContext, RunState
from swim.eval.summary import terminal_summary

#: the agent that the continual rounds improve
CONTINUAL = KINDS["swim"]


#: the folder of a run that holds SWIM's agent of the last round (:mod:`swim.agent`), ready for ``swim deploy --agent-dir``
AGENT_FOLDER = "agent"


def run(config: RunConfig, out: str | Path, log: Callable[[str], None] = print, fail_at: str | None = None) -> Path:
    """Run (or resume) every stage of ``config`` in ``out``, held against a second run there; returns the report's
    page. ``fail_at`` (tests): raise inside that stage, after its work, before it is marked done."""
    ctx = RunContext(config, out, log, fail_at)
    with claim(ctx.out, "swim run"):
        config.save(ctx.out / "config.json")
        start = time.perf_counter()
        state = run_stages(ctx)
        results = run_results(ctx, state, time.perf_counter() - start)
        page = write_report(ctx.out / "report", results, run_pictures(ctx, state))
        agent = export_agent(ctx.out, ctx.out / AGENT_FOLDER, replace=True) if "swim" in config.agents else None
    log(terminal_summary(results, page, agent))
    return page


def run_stages(ctx: RunContext) -> RunState:
    """Every stage in order: human video, clips, G, W's pre-training, the collections, then round 0 and the
    continual rounds."""
    videos = human_video(ctx).path
    clips = extract_clips(ctx, videos).path
    state = RunState(human_video=videos, clips=clips, affordance=train_affordance(ctx, clips).path,
                     pretrain=pretrain(ctx, clips).path,
                     detector=train_detector(ctx).path if ctx.config.agent.region.source == "learned" else None)
    for actions in dict.fromkeys(["affordance"] + [KINDS[a].actions for a in ctx.config.agents]):
        state.collections[actions] = collect(ctx, state.affordance, state.detector, actions)
    for k in range(ctx.config.continual_rounds + 1):
        state.rounds.append(run_round(ctx, state, k))
    return state


def run_round(ctx: RunContext, state: RunState, k: int) -> Round:
    """Round ``k`` on R_D of :func:`round_data`: the W of each agent of :func:`round_agents` (round 0: from the
    pre-trained W or from scratch, the fine-tuning schedule, a joint W's scaled by ``joint_finetune_scale``; round k:
    from round k-1's W, ``continual_iterations``),
    then every such agent's trials in every task (the same worlds every round), and before a further round SWIM's
    practice trials, in worlds of their own, that join R_D of the next."""
    c = ctx.config
    agents = round_agents(c, k)
    rnd = Round(k, round_data(state, k))
    for kind in (a for a in agents if a.uses_world_model):
        for key, tasks in model_groups(kind, c.tasks).items():
            roots = [r for t in tasks for r in rnd.rd[kind.actions][t]]
            labels = [label(ctx, root).path for root in roots]
            if k == 0:
                init = state.pretrain if kind.pretrained else None
                iterations = c.joint_iterations() if kind.world_model == "joint" else None
            else:
                init, iterations = state.rounds[k - 1].models[kind.name][key], c.continual_iterations
            rnd.models.setdefault(kind.name, {})[key] = finetune(ctx, kind, key, k, roots, labels, init, iterations).path
    for kind in agents:
        key_of = {t: key for key, tasks in model_groups(kind, c.tasks).items() for t in tasks}
        for t in c.tasks:
            model = rnd.models[kind.name][key_of[t]] if kind.uses_world_model else None
            if model is not None and c.task_head(kind, key_of[t]):
                roots = rnd.rd[kind.actions][t]
                model = task_head(ctx, kind, key_of[t], t, k, model, roots, [label(ctx, r).path for r in roots]).path
            rnd.trials.setdefault(kind.name, {})[t] = deploy(ctx, kind, t, k, model, rnd.rd[kind.actions][t], state.affordance,
                                                             state.detector)
            if kind == CONTINUAL and k < c.continual_rounds:  # the next round's data, from worlds never evaluated in
                rnd.practice[t] = deploy(ctx, kind, t, k, model, rnd.rd[kind.actions][t], state.affordance, state.detector,
                                         practice=True)
    return rnd


def round_agents(config: RunConfig, k: int) -> list[AgentKind]:
    """The agents round ``k`` trains and deploys: round 0 every agent of the run, a continual round SWIM alone."""
    return [KINDS[a] for a in config.agents] if k == 0 else [CONTINUAL]


def round_data(state: RunState, k: int) -> dict[str, dict[str, list[Path]]]:
    """R_D of round ``k`` per action space and task: the task's collection, then SWIM's practice trials of rounds
    0..k-1."""
    rd = {actions: {t: [done.path] for t, done in per_task.items()} for actions, per_task in state.collections.items()}
    for earlier in state.rounds[:k]:
        for t, done in earlier.practice.items():
            rd[CONTINUAL.actions][t].append(done.path / "episodes")
    return rd


def model_groups(kind: AgentKind, tasks: tuple[str, ...]) -> dict[str, list[str]]:
    """The tasks each W of agent ``kind`` is trained on, by its key: one per robot (joint) or one per task (single)."""
    return robots_of(tasks) if kind.world_model == "joint" else {t: [t] for t in tasks}
