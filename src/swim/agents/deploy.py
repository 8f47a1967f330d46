"""Trials of an agent in a simulated task: goal image of the trial's world, plan, execute, success by the predicate.

Trials run on a robot of :mod:`swim.hardware` (default: the simulated world, :class:`~swim.hardware.sim.SimRobot`;
a real or fake robot with ``swim deploy --robot``), so the benchmark measures the code path that moves a real arm.
Trial i uses world seed ``seed + i``; in simulation its goal image is that world with the task achieved
(:meth:`swim.sim.env.SwimEnv.goal_image`). Open-loop trials go through :func:`swim.hardware.episode.record_episode`
(the agent is a policy that plans once from the first observation); closed-loop trials replan every ``agent.config.replan_every`` executed steps from
the frames and actions so far, and with ``agent.config.regrasp`` at once after a grasp that left the gripper empty. Every trial is returned as an :class:`Episode`, so the
evaluation's episodes can join R_D (continual improvement).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from swim import actions as A
from swim.affordance.config import SampleConfig
from swim.agents.kinds import AGENTS, KINDS
from swim.agents.sources import CartesianSource, CropSource, source_for
from swim.agents.swim_agent import BCAffordanceAgent, DeployError, SwimAgent, holding
from swim.agents.view import WorldModelView
from swim.data.episodes import Episode, EpisodeDataset, episode_paths
from swim.errors import UserError
from swim.hardware.episode import EpisodeRecorder, record_episode, task_label
from swim.hardware.robot import Robot
from swim.agents.perception import robot_for
from swim.stats import success_summary
from swim.worldmodel.train import load

#: deployment worlds are seeded away from the collection seeds (0, 1, ...) so no trial replays a training world
DEPLOY_SEED = 100_000


def trial_seed(seed: int, practice: int | None = None, trials: int = 0) -> int:
    """World seed of trial 0 in a run of ``seed`` with ``trials`` trials a round: every round's evaluation (``practice``
    None) in the same worlds, so that the rounds' W's are compared in the same worlds; the practice trials of continual
    round ``practice`` (whose episodes join R_D of the next round) in fresh worlds of their own, never evaluated in
    (``swim run`` and ``swim deploy --seed``/``--practice`` share it)."""
    if practice is not None and trials < 1:
        raise ValueError(f"trial_seed: practice round {practice} needs the round's trials (got {trials})")
    return DEPLOY_SEED + 1000 * seed + (0 if practice is None else (practice + 1) * trials)


class AgentPolicy:
    """An agent as a :class:`swim.sim.rollout.Policy`: plans once from the first observation towards the goal."""

    def __init__(self, agent: Any, goal: np.ndarray | None = None) -> None:
        self.agent, self.goal = agent, goal
        self.name = agent.name
        self.plans: list[Any] = []

    def plan(self, env: Any, obs: dict[str, np.ndarray], rng: np.random.Generator) -> np.ndarray:
        goal = env.goal_image() if self.goal is None else self.goal
        seed = env.world.seed if hasattr(env, "world") else env.seed  # a SwimEnv, or a robot (swim.hardware)
        p = self.agent.plan(obs, goal, env.robot_spec, seed=int(seed))
        self.plans.append(p)
        return p.actions


def closed_loop_episode(robot: Robot, agent: Any, seed: int, goal: np.ndarray | None = None,
                        task: str | None = None) -> tuple[Episode, list[Any]]:
    """One trial on ``robot`` (:mod:`swim.hardware`; ``task`` labels a real robot's episode) replanning after every
    ``agent.config.replan_every`` steps (and, with ``regrasp``, right after a grasp that held nothing, passing the
    trial's missed grasps to the planner); the recorded episode and the plans made."""
    rec = EpisodeRecorder(robot, seed, task_label(robot, task))
    obs = rec.start()
    goal = robot.goal_image() if goal is None else goal
    plans, missed = [], []
    while len(rec.actions) < agent.config.plan_length and not rec.over:
        p = agent.plan(obs, goal, robot.robot_spec, seed=seed, history=(rec.rgb, rec.actions), missed=missed)
        plans.append(p)
        for action in p.actions[: agent.config.replan_every]:
            grasp = agent.config.regrasp and int(action[A.MODE_COLUMN]) == A.MODE_AFFORDANCE and not holding(obs)
            obs, _ = rec.step(action)
            if rec.over:
                break
            if grasp and not holding(obs):
                missed.append(action)
                break  # the grasp left the gripper empty: replan now, from a grasp
    # labelled with the agent's name as an open-loop trial is: a continual round tells trials from exploration by it
    return rec.finish(agent.name), plans


@dataclass
class TrialResults:
    """Outcomes of K trials: ``episodes`` (one per trial), ``plan_seconds`` (one per plan), ``precision`` (the
    agent's record of the precision it planned in, :func:`swim.nn.precision.choice`; None if it keeps none)."""

    task: str
    agent: str
    episodes: list[Episode] = field(default_factory=list)
    plan_seconds: list[float] = field(default_factory=list)
    sources: list[str] = field(default_factory=list)
    first_plan: Any = None  # the first trial's Plan (pictures)
    precision: dict[str, Any] | None = None
    closed_loop: bool = False

    def summary(self) -> dict[str, Any]:
        s = success_summary([e.success for e in self.episodes])
        sec = np.asarray(self.plan_seconds) if self.plan_seconds else np.zeros(1)
        return {"task": self.task, "agent": self.agent, **s, "unstable": sum(bool(e.info.get("unstable")) for e in self.episodes),
                "plan_seconds_median": float(np.median(sec)),
                "plan_seconds_max": float(sec.max()), "seeds": [e.seed for e in self.episodes],
                "closed_loop": self.closed_loop, "plan_sources": {k: self.sources.count(k) for k in sorted(set(self.sources))},
                # did plans from G's proposals succeed as often as those from R_D's GMM? (trial's first plan)
                "success_by_source": {k: {"trials": self.sources.count(k),
                                          "successes": sum(e.success for e, src in zip(self.episodes, self.sources) if src == k)}
                                      for k in sorted(set(self.sources))},
                "precision": self.precision}


def run_trials(agent: Any, task: str, trials: int, *, seed: int = DEPLOY_SEED, image_size: int = 64,
               closed_loop: bool | None = None, goal: np.ndarray | None = None,
               on_trial: Callable[[int, Episode], None] | None = None, robot: Robot | None = None,
               detector: Any = None) -> TrialResults:
    """``trials`` trials of ``agent`` in ``task`` (seeds ``seed .. seed + trials - 1``) on ``robot`` (default: the
    simulated world of ``task``, :class:`swim.hardware.sim.SimRobot`); ``goal`` (H, W, 3) uint8 replaces each trial
    world's own goal image (a real robot needs one). ``detector`` boxes the task's object for G's region in the
    simulated world (:func:`~swim.agents.perception.robot_for`; a given ``robot`` brings its own). The robot is connected for the trials and stopped on any error.
    ``closed_loop`` None: as the agent's config says, for the agents that replan (filtered BC executes one sample);
    True asks it of any agent."""
    if trials < 1:
        raise UserError(f"trials = {trials}: run at least one trial")
    if closed_loop is None:
        closed_loop = bool(agent.config.closed_loop) and getattr(agent, "replans", False)
    if closed_loop and not getattr(agent, "replans", False):
        raise DeployError(f"agent {agent.name!r} plans once and cannot replan from the steps so far; run it open-loop "
                          "(without --closed-loop / agent.closed_loop)")
    res = TrialResults(task=task, agent=agent.name, precision=getattr(agent, "precision", None), closed_loop=closed_loop)
    if robot is None:
        robot = robot_for(task, image_size, agent.config.region if getattr(agent, "needs_detector", False) else None, detector)
    with robot:
        for i in range(trials):
            if closed_loop:
                ep, plans = closed_loop_episode(robot, agent, seed + i, goal, task)
            else:
                policy = AgentPolicy(agent, goal)
                ep = record_episode(robot, policy, seed + i, task)
                plans = policy.plans
            res.episodes.append(ep)
            res.plan_seconds += [p.seconds for p in plans]
            res.sources.append(plans[0].source)
            if res.first_plan is None:
                res.first_plan = plans[0]
            if on_trial is not None:
                on_trial(i, ep)
    return res


def task_episodes(roots: list[str], task: str) -> list[Episode]:
    """The episodes of ``task`` in the episode directories ``roots`` (R_D); a clear error when there are none."""
    for r in roots:
        if not Path(r).is_dir():
            raise DeployError(f"--episodes {r}: no such directory; collect robot data with `swim collect --task {task} "
                              f"--policy affordance --affordance G --episodes 25 --out {r}`")
    if not any(episode_paths(r) for r in roots):
        raise DeployError(f"R_D is empty: no episodes in {', '.join(roots)}; collect some with `swim collect --task {task} "
                          "--policy affordance --affordance G --episodes 25 --out DIR`")
    data = EpisodeDataset(*[r for r in roots if episode_paths(r)])
    keep = [i for i in range(len(data)) if data.meta(i).get("task") == task]
    if not keep:
        tasks = sorted({str(data.meta(i).get("task")) for i in range(len(data))})
        raise DeployError(f"R_D in {', '.join(roots)} holds no episode of task {task!r} (only {', '.join(tasks)}); "
                          f"collect some for {task} or pass that task's episode directory")
    return [data[i] for i in keep]


def build_agent(kind: str, episodes: list[Episode], config: Any, *, world_model: str | None = None,
                affordance: Any = None, features: Any = None) -> Any:
    """An agent of :data:`swim.agents.kinds.KINDS` over the episodes R_D: a planner through W (a W directory;
    ``affordance`` G as (model, config), None for GMM proposals only; ``pix`` and ``cartesian`` agents draw from
    their own source with G's sample settings instead) or filtered BC (``features``: a :mod:`swim.features` backend)."""
    if kind not in KINDS:
        raise DeployError(f"unknown agent {kind!r}; choose one of {', '.join(AGENTS)}")
    spec = KINDS[kind]
    if not spec.uses_world_model:
        if features is None:
            raise DeployError(f"{kind} needs a feature backend (swim.features.make_backend)")
        return BCAffordanceAgent(features, episodes, config, name=kind)
    if world_model is None:
        raise DeployError(f"agent {kind} needs --world-model DIR (a fine-tuned W: `swim worldmodel finetune`)")
    if spec.actions != "affordance" and not isinstance(affordance, (CropSource, CartesianSource)):
        affordance = source_for(spec.actions, None, affordance[1].sample if affordance is not None else SampleConfig())

    view = WorldModelView(load(world_model)[0], config.planning.precision, compile=config.planning.compile)
    return SwimAgent(view, episodes, config, affordance=affordance, name=kind)
