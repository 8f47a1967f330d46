"""What the report of one ``swim run`` shows, from the run's state (:class:`RunState`): ``results.json``'s content
(:func:`run_results`) and the pictures of deployment (:func:`run_pictures`); :func:`load_results` reads it back."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from swim.agents.kinds import AGENTS
from swim.data.episodes import EpisodeDataset
from swim.detection.evaluate import describe_quality
from swim.errors import library_errors
from swim.eval.pictures import imagined_vs_real, proposals_on_frame
from swim.eval.run_config import RunConfig, collection_seed, robots_of
from swim.eval.run_state import Done, Round, RunContext, RunState
from swim.eval.stages import StageError
from swim.code import code_fingerprint
from swim.machine import describe as describe_machine, package_versions
from swim.worldmodel.train import load


def run_results(ctx: RunContext, state: RunState, seconds: float) -> dict[str, Any]:
    """results.json of a finished run: every agent's round-0 success per task, the continual rounds, the collections,
    the settings and seeds, what each part's precision resolved to, the stages' times (``seconds``: this invocation's)."""
    c = ctx.config
    robot_of = {t: r for r, ts in robots_of(c.tasks).items() for t in ts}
    results = {agent: {t: {"robot": robot_of[t], **done.summary} for t, done in per_task.items()}
               for agent, per_task in state.rounds[0].trials.items()}
    swim = results["swim"]
    quality = _detector_quality(state)
    return {
        "title": f"swim run ({_preset_name(ctx.spec)}): SWIM on the simulated benchmark",
        "summary": (f"SWIM mean success over {len(swim)} tasks: {np.mean([r['success_rate'] for r in swim.values()]):.2f} "
                    f"({c.trials} trials each); baselines: " + ", ".join(
                        f"{k} {np.mean([r['success_rate'] for r in v.values()]):.2f}" for k, v in results.items() if k != "swim")
                    + f". G's crop: {c.agent.region.describe()['what']}."
                    + (f" The detector: {describe_quality(quality)}." if quality else "")),
        "tasks": swim,
        "baselines": {k: v for k, v in results.items() if k != "swim"},
        "continual": [_round_summary(r, state.rounds[0]) for r in state.rounds],
        "collection": {t: done.summary for t, done in state.collections["affordance"].items()},
        **{f"collection_{space}": {t: done.summary for t, done in per_task.items()}
           for space, per_task in state.collections.items() if space != "affordance"},
        "settings": {**ctx.spec.to_dict(), "versions": package_versions()},
        "precision": _precisions(ctx, state),
        "machine": describe_machine(),
        "stand_ins": {"region": c.agent.region.describe()},
        "detector": quality,
        "seeds": {"run": c.seed, "collection": {t: f"{collection_seed(t, c.seed)} + i" for t in c.tasks}, "deployment": "100000 + 1000 * seed + i (every round's evaluation)",
                  "practice": f"100000 + 1000 * seed + (round + 1) * {c.trials} + i",
                  "training": {"affordance": c.affordance.train.seed, "pretrain": c.pretrain.train.seed,
                               "finetune": c.finetune.seed}},
        "timings": {**ctx.cache.timings, "total_this_invocation": seconds},
        "peak_memory": dict(ctx.cache.memory),  # bytes per stage (swim.machine.PeakMemory; none for older stages)
        # the code that ran this invocation, and the cached stages other code made (None: before fingerprints)
        "code": {"fingerprint": code_fingerprint(), "stages_made_by_other_code": dict(ctx.cache.other_code)},
    }


def _detector_quality(state: RunState) -> dict[str, Any]:
    """The learned detector's held-out box quality (hit rate at IoU >= 0.5, centre error), from its stage; empty
    where the run trained none (G's region reads no detector)."""
    if state.detector is None:
        return {}
    summary = json.loads((state.detector / "stage.json").read_text()).get("summary", {})
    return summary.get("heldout", {})


def run_pictures(ctx: RunContext, state: RunState) -> dict[str, tuple[Path, str]]:
    """Per robot, on its first task: W's imagination beside the real trials, and the first plan's CEM proposals
    (file name -> (PNG, caption)), written to ``OUT/pictures``."""
    c, first = ctx.config, state.rounds[0]
    pics_dir = ctx.out / "pictures"
    pictures = {}
    for robot, tasks in robots_of(c.tasks).items():
        t = tasks[0]
        trials = first.trials["swim"][t].path
        eps = list(EpisodeDataset(trials / "episodes"))[:3]
        goals = [ctx.goals()(t, e.seed, c.image_size) for e in eps]
        path = imagined_vs_real(load(first.models["swim"][robot])[0], eps, goals, pics_dir / f"rollouts_{robot}.png")
        pictures[path.name] = (path, f"{robot} / {t}: real frames of 3 trials with the goal image last (odd rows) and W's "
                                     "open-loop imagination of the executed plan from the first frame, then W's "
                                     "reconstruction of the goal (even rows).")
        fp = trials / "first_plan.npz"
        if fp.exists():
            with np.load(fp, allow_pickle=False) as z:
                path = proposals_on_frame(z["frame"], z["proposals"], z["scores"], z["plan"], pics_dir / f"proposals_{t}.png",
                                          title=f"{t}: first mode-0 pixel of each CEM proposal (colour = score), chosen plan in white")
                count = len(z["proposals"])
            pictures[path.name] = (path, f"{t}: the {count} initial CEM proposals (GMM + G) on the first frame of "
                                         "trial 0, coloured by their score through W; the executed plan's mode-0 pixels in white.")
    return pictures


def load_results(out: str | Path) -> dict:
    """``OUT/report/results.json`` of a finished run."""
    path = Path(out) / "report" / "results.json"
    with library_errors(StageError, path, f"rerun `swim run` on {out} to rewrite it"):
        return json.loads(path.read_text())


def _outcomes(done: Done) -> dict[int, bool]:
    """World seed -> success of a deploy stage's trials, from the episodes' metadata."""
    ds = EpisodeDataset(done.path / "episodes")
    return {int(m["seed"]): bool(m["success"]) for m in (ds.meta(i) for i in range(len(ds)))}


def _round_summary(r: Round, first: Round) -> dict[str, Any]:
    """A round's SWIM evaluation (the same worlds every round), trial by trial against round 0's (``paired``:
    worlds it won and lost, per task), and, before a further round, its practice trials."""
    trials = r.trials["swim"]
    out = {"round": r.index, "success_rate": float(np.mean([d.summary["success_rate"] for d in trials.values()])),
           "per_task": {t: d.summary["success_rate"] for t, d in trials.items()}}
    if r.index > 0:
        paired = {}
        for t, d in trials.items():
            before, now = _outcomes(first.trials["swim"][t]), _outcomes(d)
            paired[t] = {"gained": sum(now[s] and not before[s] for s in now if s in before),
                         "lost": sum(before[s] and not now[s] for s in now if s in before)}
        out["paired"] = paired
    if r.practice:
        out["practice"] = {"success_rate": float(np.mean([d.summary["success_rate"] for d in r.practice.values()])),
                           "per_task": {t: d.summary["success_rate"] for t, d in r.practice.items()}}
    return out


def _precisions(ctx: RunContext, state: RunState) -> dict[str, Any]:
    """What each part's precision resolved to, as the stage records (``stage.json``) of the stages that ran it hold
    it (None: a stage made before precisions were recorded)."""
    first, task = state.rounds[0], ctx.config.tasks[0]
    stages = {"affordance_training": state.affordance, "worldmodel_pretraining": state.pretrain,
              "worldmodel_finetuning": next(iter(first.models["swim"].values())),
              "planning": first.trials["swim"][task].path}
    if "bc_affordance" in first.trials:
        stages["bc_features"] = first.trials["bc_affordance"][task].path
    return {part: (ctx.cache.done(path.name) or {}).get("summary", {}).get("precision") for part, path in stages.items()}


def _preset_name(spec: RunConfig) -> str:
    for name in RunConfig.preset_names():
        preset = RunConfig.preset(name).with_overrides({"seed": str(spec.seed)})  # --seeds 1 is still the preset
        if preset == spec:
            return name
        if preset.with_overrides({"agents": ",".join(AGENTS)}) == spec:
            return f"{name}, --table1"
    return "custom"
