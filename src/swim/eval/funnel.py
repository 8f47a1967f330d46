"""Where success is lost: the success funnel of a finished ``swim run`` for one task (``swim diagnose``).

For each of the first ``trials`` deployment worlds of the run (the same world seeds as its trials), the
SWIM agent builds and scores its initial CEM population exactly as it does when deploying; then a part
of that population is *executed* in copies of the trial's world (the simulator replays each sequence
from the same initial state, without rendering), which tells what no learned score can:

* ``random GMM`` / ``random G``: success, contact (the gripper held the task's object) and progress of
  ``random`` proposals drawn uniformly from each source: what the proposals are worth on their own;
* ``any``: whether any executed proposal succeeds, the ceiling that selection could reach;
* per scoring variant (``default``: the agent's objective; ``no_head``: reward head off; more can be
  given as config overrides): success of W's top-1 and of its ``top`` best-scored proposals, the AUC
  of its score against success over the random proposals (0.5 = chance), its Spearman correlation with
  progress, and the success of the plan the agent actually executes after CEM;
* ``real``: the same AUC when the score sees the *true* final frame of each random proposal instead of
  W's imagination: W's goal cosine of that frame (``w_features``) and the goal distance in the pretrained
  feature space of the reward labels (``label_space``). They separate what the goal space can tell apart
  from what W's imagination loses.

Before that, the task's collected episodes R_D are replayed to measure collection's contact and
success rates. Everything uses the run's own stages (G, the fine-tuned W of the task's robot, R_D) and
config; nothing here trains.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import torch
from scipy.stats import spearmanr

from swim.affordance import load
from swim.agents.deploy import task_episodes, trial_seed
from swim.agents.kinds import KINDS
from swim.agents.swim_agent import SwimAgent
from swim.agents.view import WorldModelView
from swim.config import Config
from swim.detection.learned import LearnedDetector
from swim.errors import UserError
from swim.eval import stage_names as names
from swim.eval.run_config import RunConfig, robots_of
from swim.features import make_backend
from swim.hardware.detecting import detect_in
from swim.planning import GoalObjective
from swim.sim.env import SwimEnv
from swim.sim.executor import Executor
from swim.sim.tasks.base import get_task
from swim.sim.world import World
from swim.worldmodel.train import load as load_w

#: proposal sources: R_D's GMM, GMM samples re-anchored on G's grasps, G's own proposals
SOURCES = ("gmm", "anchored", "affordance")
#: scoring variants measured by default: name -> overrides of the run's AgentConfig
DEFAULT_VARIANTS: dict[str, dict[str, str]] = {"default": {}, "no_head": {"planning.reward_head_weight": "0"}}


@dataclass(frozen=True)
class FunnelConfig(Config):
    """How much of each trial's population the funnel executes."""

    trials: int = 4  # deployment worlds per task (the run's first trials)
    top: int = 20  # best-scored proposals executed per variant and trial
    random: int = 30  # proposals drawn at random per source (GMM, G) and executed per trial
    seed: int = 0  # which proposals are drawn at random

    PRESETS = {"debug": {"trials": 1, "top": 3, "random": 3}, "quick": {}, "paper": {}}

    def validate(self) -> None:
        self.check(self.trials >= 1, "trials", "must be >= 1")
        self.check(self.top >= 1, "top", "must be >= 1")
        self.check(self.random >= 1, "random", "must be >= 1")


@dataclass(frozen=True)
class Outcome:
    """What executing one action sequence did: success, progress (1 = the success threshold), and
    whether the gripper held the task's object at some step (contact)."""

    success: bool
    progress: float
    contact: bool
    frame: np.ndarray | None = None  # (H, W, 3) uint8 final view, when asked for


class Replayer:
    """Executes action sequences in fresh copies of one task's worlds (no rendering)."""

    def __init__(self, task: str, image_size: int) -> None:
        self.task = get_task(task)
        self.world = World(self.task, image_size)
        self.executor = Executor(self.world)
        self.targets = set(self.task.targets())

    def __call__(self, seed: int, actions: np.ndarray, render: bool = False) -> Outcome:
        """Reset to world ``seed`` and execute ``actions`` (T, 9); ``render``: keep the final camera image."""
        self.world.reset(int(seed))
        contact = False
        for a in np.asarray(actions, np.float32):
            contact |= self.executor.execute(a).holding in self.targets
        frame = self.world.observe()["rgb"] if render else None
        return Outcome(bool(self.task.success(self.world)), float(self.task.progress(self.world)), contact, frame)

    def close(self) -> None:
        self.world.close()


def auc(scores: np.ndarray, success: np.ndarray) -> float | None:
    """P(score of a success > score of a failure), ties half (None without both outcomes)."""
    pos, neg = scores[success], scores[~success]
    if len(pos) == 0 or len(neg) == 0:
        return None
    diff = pos[:, None] - neg[None, :]
    return float(((diff > 0).sum() + 0.5 * (diff == 0).sum()) / diff.size)


def spearman(x: np.ndarray, y: np.ndarray) -> float | None:
    """Spearman rank correlation (average ranks for ties); None when either side is constant."""
    if len(x) < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return None
    return float(spearmanr(x, y).statistic)


def collection_funnel(episodes: Sequence[Any], replay: Replayer) -> dict[str, Any]:
    """Contact and success of R_D's episodes (replayed; ``replay_mismatches`` counts episodes whose replay
    disagrees with the recorded success, which would mean the simulator is not deterministic)."""
    out = [replay(e.seed, e.actions) for e in episodes]
    n = len(out)
    return {"episodes": n, "success": sum(o.success for o in out) / n, "contact": sum(o.contact for o in out) / n,
            "progress_mean": float(np.mean([o.progress for o in out])),
            "replay_mismatches": sum(o.success != bool(e.success) for o, e in zip(out, episodes))}


def trial_funnel(agents: Mapping[str, Any], replay: Replayer, env: Any, seed: int, config: FunnelConfig,
                 backend: Any = None, detector: Any = None) -> dict[str, Any]:
    """The funnel of one deployment world ``seed``; ``agents``: variant name -> SWIM agent (first = default);
    ``backend``: the reward labels' feature space (:mod:`swim.features`), for the ``real`` AUCs; ``detector``: what
    boxes the task's object from the camera's frame for G's region (None: the env's own boxes, or none)."""
    obs, _ = env.reset(seed=seed)
    if detector is not None:  # as the trials' robot sees it
        obs = {**obs, "detection": detect_in(detector, env.world.camera_rgb, obs["rgb"].shape[0], env.task.objects).boxes}
    goal = env.goal_image()
    spec = env.robot_spec
    first = next(iter(agents.values()))
    length = first.config.plan_length
    props, m = first.proposals(obs, goal, first.view.features(goal[None])[0], spec, length, seed)
    P = props.shape[0]
    k = first.config.planning.num_anchored if first.affordance is not None else 0  # the GMM's first k: on G's grasps
    rng = np.random.default_rng([config.seed, seed])

    def draw(lo: int, hi: int) -> np.ndarray:
        return lo + rng.choice(hi - lo, min(config.random, hi - lo), replace=False) if hi > lo else np.zeros(0, int)

    picks = {"gmm": draw(k, m), "anchored": draw(0, k), "affordance": draw(m, P)}
    scores: dict[str, np.ndarray] = {}
    plans: dict[str, Any] = {}
    for name, agent in agents.items():
        with torch.inference_mode():
            goal_f = agent.view.features(goal[None])[0]
            state = agent.view.observe(obs["rgb"][None, None], torch.zeros(1, 0, props.shape[-1]))
            objective = GoalObjective.from_config(agent.view, state, goal_f, agent.config.planning)
            scores[name] = objective(props).float().numpy()
        plans[name] = agent.plan(obs, goal, spec, seed=seed)
    executed: dict[int, Outcome] = {}

    def run(i: int, render: bool = False) -> Outcome:
        if i not in executed or (render and executed[i].frame is None):
            executed[i] = replay(seed, props[i].numpy(), render)
        return executed[i]

    out: dict[str, Any] = {"seed": seed, "population": P, "gmm_proposals": m}
    for src, idx in picks.items():
        res = [run(int(i), render=True) for i in idx]
        if not res:
            out[src] = {"n": 0, "success": None, "contact": None, "progress_mean": None}
            continue
        out[src] = {"n": len(res), "success": _mean([r.success for r in res]), "contact": _mean([r.contact for r in res]),
                    "progress_mean": _mean([r.progress for r in res])}
    rand = np.concatenate(list(picks.values())).astype(int)
    rand_success = np.array([executed[int(i)].success for i in rand], bool)
    rand_progress = np.array([executed[int(i)].progress for i in rand])
    variants = {}
    for name, s in scores.items():
        order = np.argsort(-s, kind="stable")
        top = [run(int(i)) for i in order[: config.top]]
        plan_out = replay(seed, plans[name].actions)
        variants[name] = {"top1": top[0].success, "top": _mean([r.success for r in top]),
                          "top1_source": "gmm" if order[0] < m else "affordance",
                          "auc": auc(s[rand], rand_success), "spearman_progress": spearman(s[rand], rand_progress),
                          "plan": plan_out.success, "plan_progress": plan_out.progress, "plan_source": plans[name].source}
    frames = np.stack([executed[int(i)].frame for i in rand])
    with torch.inference_mode():
        w_goal = first.view.features(goal[None])[0]
        w_real = torch.nn.functional.cosine_similarity(first.view.features(frames), w_goal[None], dim=-1).numpy()
    out["real"] = {"w_features": auc(w_real, rand_success),
                   "label_space": None if backend is None else auc(-backend.goal_distance(goal, frames).numpy(), rand_success)}
    out["any"] = any(o.success for o in executed.values())
    out["executed"] = len(executed)
    out["variants"] = variants
    return out


def summarise(trials: list[dict[str, Any]]) -> dict[str, Any]:
    """Per-task means over the trials' funnels (AUC and Spearman over the trials where they are defined)."""
    s: dict[str, Any] = {"trials": len(trials), "any": sum(t["any"] for t in trials)}
    for src in SOURCES:
        vals = [t[src] for t in trials if src in t and t[src]["n"]]
        s[src] = {k: _mean([v[k] for v in vals]) for k in ("success", "contact", "progress_mean")} if vals else None
    s["real"] = {k: _mean([t["real"][k] for t in trials if t["real"][k] is not None]) for k in ("w_features", "label_space")}
    s["variants"] = {}
    for name in trials[0]["variants"]:
        vs = [t["variants"][name] for t in trials]
        s["variants"][name] = {
            "top1": sum(v["top1"] for v in vs), "top": _mean([v["top"] for v in vs]),
            "auc": _mean([v["auc"] for v in vs if v["auc"] is not None]),
            "spearman_progress": _mean([v["spearman_progress"] for v in vs if v["spearman_progress"] is not None]),
            "plan": sum(v["plan"] for v in vs), "plan_from_g": sum(v["plan_source"] == "affordance" for v in vs)}
    return s


def task_funnel(run: str | Path, task: str, config: FunnelConfig = FunnelConfig(),
                variants: Mapping[str, Mapping[str, str]] = DEFAULT_VARIANTS,
                log: Callable[[str], None] = print, base: Mapping[str, str] | None = None,
                agent: str = "swim") -> dict[str, Any]:
    """The funnel of ``task`` for the finished ``swim run`` folder ``run`` (one seed's folder); ``base``:
    overrides of the run's agent config under every variant (e.g. another proposal mix to measure); ``agent``: whose
    W scores the proposals (an agent of :mod:`swim.agents.kinds` that plans through G's proposals and a W, e.g.
    ``mbrl_affordance``: the same W from scratch)."""

    run = Path(run)
    if not (run / "config.json").is_file():
        raise FileNotFoundError(f"--run {run}: no config.json; give the folder of a finished `swim run` (or one of its seed-<s> folders)")
    cfg = RunConfig.load(run / "config.json").seeded()
    robot = next((r for r, ts in robots_of(cfg.tasks).items() if task in ts), None)
    if robot is None:
        raise UserError(f"task {task!r} is not one of the run's tasks ({', '.join(cfg.tasks)})")
    kind = KINDS.get(agent)
    if kind is None or not kind.uses_world_model or kind.actions != "affordance":
        raise UserError(f"--agent {agent}: the funnel scores G's proposals with an agent's W; choose among "
                        + ", ".join(k.name for k in KINDS.values() if k.uses_world_model and k.actions == "affordance"))
    stages = run / "stages"
    key = robot if kind.world_model == "joint" else task
    collection = names.collection(task, "affordance")
    model = names.planner(kind, key, task, cfg.task_head(kind, key))
    needs = (names.AFFORDANCE, model, collection) + ((names.DETECTOR,) if cfg.agent.region.source == "learned" else ())
    for need in needs:
        if not (stages / need / "stage.json").is_file():
            raise FileNotFoundError(f"{stages / need}: stage not finished; run `swim run` on {run} to the end first")
    episodes = task_episodes([str(stages / collection)], task)
    g = load(stages / names.AFFORDANCE)
    view = WorldModelView(load_w(stages / model)[0], cfg.agent.planning.precision, compile=cfg.agent.planning.compile)
    agents = {}  # the agent `swim run` deploys, once per scoring variant, all over one view of W
    for name, over in variants.items():
        agent_cfg = cfg.agent.with_overrides(dict(base or {})).with_overrides(dict(over))
        agents[name] = SwimAgent(view, episodes, agent_cfg, affordance=g, name=f"swim-{name}")
    backend = make_backend(cfg.features, cfg.r3m_weights or None, input_size=cfg.feature_input_size)
    replay = Replayer(task, cfg.image_size)
    region = cfg.agent.region
    env = SwimEnv(task, image_size=cfg.image_size, truth_boxes=region.source == "truth")
    detector = LearnedDetector.load(stages / names.DETECTOR) if region.source == "learned" else None
    try:
        collection = collection_funnel(episodes, replay)
        log(f"[funnel] {run.name} {task}: collection success {collection['success']:.2f}, contact {collection['contact']:.2f}")
        trials = []
        for i in range(config.trials):
            seed = trial_seed(cfg.seed) + i
            trials.append(trial_funnel(agents, replay, env, seed, config, backend, detector))
            t = trials[-1]
            log(f"[funnel] {task} trial {i} (seed {seed}): any {t['any']}, random G {t['affordance']['success']}, "
                f"random GMM {t['gmm']['success']}, plan {t['variants']['default']['plan'] if 'default' in t['variants'] else '-'}")
    finally:
        env.close()
        replay.close()
    return {"run": str(run), "task": task, "robot": robot, "seed": cfg.seed, "agent": agent, "config": config.to_dict(), "base": dict(base or {}),
            "variants": {k: dict(v) for k, v in variants.items()}, "collection": collection,
            "trials": trials, "summary": summarise(trials)}


def pool(funnels: list[dict[str, Any]]) -> dict[str, Any]:
    """One task's funnels over several seeds: the trials pooled, collection rates averaged."""
    trials = [t for f in funnels for t in f["trials"]]
    coll = {k: _mean([f["collection"][k] for f in funnels]) for k in ("success", "contact", "progress_mean")}
    return {"task": funnels[0]["task"], "seeds": [f["seed"] for f in funnels], "collection": coll, "summary": summarise(trials)}


def table(rows: Mapping[str, Mapping[str, Any]], variant_names: Sequence[str]) -> str:
    """Markdown: one row per task of pooled funnels (``pool`` or a task funnel's fields)."""
    head = ["task", "collection success", "collection contact", "random G success (contact)", "random GMM success (contact)",
            "random anchored GMM success (contact)",
            "trials with any success", "AUC, W features of the real outcome", "AUC, label space of the real outcome"]
    for v in variant_names:
        head += [f"{v}: top-1", f"{v}: top-k", f"{v}: AUC", f"{v}: plan"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for task, f in rows.items():
        s = f["summary"]
        n = s["trials"]
        c = f["collection"]
        cells = [task, _fmt(c["success"]), _fmt(c["contact"]), _src(s["affordance"]), _src(s["gmm"]), _src(s["anchored"]),
                 f"{s['any']} of {n}",
                 _fmt(s["real"]["w_features"]), _fmt(s["real"]["label_space"])]
        for v in variant_names:
            vs = s["variants"][v]
            cells += [f"{vs['top1']} of {n}", _fmt(vs["top"]), _fmt(vs["auc"]), f"{vs['plan']} of {n}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _src(s: Mapping[str, float] | None) -> str:
    return "-" if s is None else f"{_fmt(s['success'])} ({_fmt(s['contact'])})"


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}"


def _mean(xs: Sequence[float | bool]) -> float | None:
    return float(np.mean(xs)) if len(xs) else None


def seed_folders(run: str | Path) -> list[Path]:
    """The single-seed run folders of ``run``: itself, or its ``seed-<s>`` folders (a ``--seeds`` run)."""
    run = Path(run)
    if (run / "stages").is_dir():
        return [run]
    seeds = sorted((p for p in run.glob("seed-*") if (p / "stages").is_dir()), key=lambda p: int(p.name.split("-", 1)[1]))
    if not seeds:
        raise FileNotFoundError(f"--run {run}: neither a run folder (stages/) nor a --seeds run (seed-<s>/stages)")
    return seeds

