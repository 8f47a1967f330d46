"""``swim run --robot-episodes 5,10,20,40``: success against the amount of robot data, with and without human-video
pre-training (the paper's central claim: human videos let a robot learn from little robot data).

Each size N runs the whole benchmark with ``episodes_per_task = N`` over the given seeds, in ``OUT/episodes-N``
(:func:`swim.eval.seeds.run_seeds`: ``OUT/episodes-N/seed-S``, a pooled report in ``OUT/episodes-N/report``).
The sizes share what does not depend on N: a size's run links the first size's human video, clips, G, pre-trained
W and detector (:data:`SHARED`), and starts its collections from the previous size's episodes, which collection
resumes (episode i is in world ``collection_seed + i`` whatever N, so N episodes are the first N of a larger
collection). Every size's trials run in the same worlds (:func:`swim.agents.deploy.trial_seed` of the seed).

``OUT/report`` gets the curve: per agent, success against N (mean over tasks and per task) with 95% Wilson
intervals pooled over the seeds' trials, SWIM's ratio to MBRL-Affordance (the same W from scratch) at each N, and W's
own measure beside it: its prediction of held-out robot episodes (:mod:`swim.worldmodel.evaluate`; the episodes of
the largest size's BC-Affordance trials, or SWIM's where BC did not run, in trial worlds no W trains on),
pre-trained against from scratch, N = 0 being W before fine-tuning (the pre-trained W, and a freshly initialised one).
"""

from __future__ import annotations

import html
import json
import os
import shutil
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from swim.agents.kinds import KINDS
from swim.atomic import atomic_write_text
from swim.data.lock import claim
from swim.errors import UserError
from swim.eval import stage_names as names
from swim.eval.plotting import pyplot, save_figure
from swim.eval.results import load_results
from swim.eval.run_config import RunConfig, robots_of
from swim.eval.benchmark import model_groups
from swim.eval.seeds import folder_of, run_seeds
from swim.eval.stages import StageCache
from swim.stats import wilson_interval

#: W's held-out measures (swim.worldmodel.evaluate), per pixel or nats
METRICS = ("recon_mse", "open_loop_mse", "kl_transition")
#: the stages every size shares (none depends on the number of robot episodes)
SHARED = (names.HUMANVIDEO, names.CLIPS, names.AFFORDANCE, names.PRETRAIN, names.DETECTOR)


def size_folder(n: int) -> str:
    return f"episodes-{n}"


def run_curve(config: RunConfig, sizes: Sequence[int], seeds: Sequence[int], out: str | Path,
              log: Callable[[str], None] = print) -> Path:
    """Run ``config`` at every robot-data size of ``sizes`` (episodes a task) over ``seeds`` in ``out`` (resuming
    what is finished) and write the curve's report to ``out/report``; returns its page."""
    sizes = [int(n) for n in sizes]
    if not sizes or sorted(set(sizes)) != sizes or sizes[0] < 1:
        raise UserError(f"--robot-episodes {','.join(map(str, sizes))}: give distinct sizes >= 1 in increasing order, "
                        "e.g. --robot-episodes 5,10,20,40")
    out = Path(out)
    with claim(out, "swim run --robot-episodes"):
        for i, n in enumerate(sizes):
            log(f"=== {n} robot episodes a task ({i + 1} of {len(sizes)} sizes): {out / size_folder(n)}")
            if i:
                for s in seeds:
                    _share(out / size_folder(sizes[0]) / folder_of(s), out / size_folder(n) / folder_of(s),
                           out / size_folder(sizes[i - 1]) / folder_of(s))
            run_seeds(config.with_overrides({"episodes_per_task": str(n)}), seeds, out / size_folder(n), log)
        results = curve_results(out, config, sizes, list(seeds), log)
        return write_curve_report(out / "report", results)


def _share(first: Path, run: Path, previous: Path) -> None:
    """Prepare ``run``'s stages: link the stages of :data:`SHARED` to ``first``'s, and start each collection not yet
    begun from ``previous``'s episodes (hard links; collection resumes after them)."""
    stages = run / "stages"
    stages.mkdir(parents=True, exist_ok=True)
    for name in SHARED:
        if (first / "stages" / name).is_dir() and not os.path.lexists(stages / name):
            os.symlink(os.path.relpath(first / "stages" / name, stages), stages / name)
    for src in sorted((previous / "stages").glob("collect-*")):
        dst = stages / src.name
        if dst.exists() or not (src / "stage.json").exists():
            continue
        tmp = stages / f".{src.name}.linking"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        for f in sorted(src.glob("episode_*.npz")) + [src / "format.json"]:
            try:
                os.link(f, tmp / f.name)
            except OSError:  # another file system, or one without hard links
                shutil.copyfile(f, tmp / f.name)
        tmp.rename(dst)  # the folder appears whole: a kill while linking leaves only the temporary


def curve_results(out: Path, config: RunConfig, sizes: list[int], seeds: list[int],
                  log: Callable[[str], None] = print) -> dict[str, Any]:
    """The curve of finished sizes' pooled reports, and W's held-out prediction beside it."""
    pooled = {n: load_results(out / size_folder(n)) for n in sizes}
    first = pooled[sizes[0]]
    tasks = list(first["tasks"])
    curve = success_curve([pooled[n] for n in sizes])
    ratios = {}
    for a, b in (("swim", "mbrl_affordance"), ("swim_single", "mbrl_affordance_single")):
        if a in curve and b in curve:
            ratios[f"{a}/{b}"] = [{"ratio": _ratio(pa["success_rate"], pb["success_rate"]),
                                   "intervals_apart": pa["ci95"][0] > pb["ci95"][1]}
                                  for pa, pb in zip(curve[a]["mean"], curve[b]["mean"])]
    world_model = heldout_curve(out, config, sizes, seeds, log)
    timings = {str(n): pooled[n].get("timings") for n in sizes}
    lines = [f"{KINDS[a].paper} " + ", ".join(f"{p['success_rate']:.2f}" for p in c["mean"]) for a, c in curve.items()]
    return {
        "title": f"swim run --robot-episodes {','.join(map(str, sizes))}: success against robot data",
        "summary": (f"Mean success over {len(tasks)} tasks and seeds {', '.join(map(str, seeds))} at "
                    f"{', '.join(map(str, sizes))} robot episodes a task: " + "; ".join(lines) + "."),
        "sizes": sizes, "seeds": seeds, "tasks": tasks, "curve": curve, "ratios": ratios, "world_model": world_model,
        "folders": {str(n): size_folder(n) for n in sizes}, "timings": timings,
        "settings": first.get("settings"), "stand_ins": first.get("stand_ins"), "machine": first.get("machine"),
    }


def success_curve(pooled: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Per agent, success at each point of a curve from the points' pooled results (``swim.eval.seeds``): ``paper``
    (the agent's name in the paper), ``mean`` (over tasks) and ``tasks``, each point its successes, trials, rate and
    Wilson 95% interval, the mean's with each seed's rate (``per_seed``)."""
    tasks = list(pooled[0]["tasks"])
    curve: dict[str, Any] = {}
    for name in ["swim", *pooled[0].get("baselines", {})]:
        per_point = [r["tasks"] if name == "swim" else r["baselines"][name] for r in pooled]
        per_task = {t: [_point(p[t]["successes"], p[t]["trials"]) for p in per_point] for t in tasks}
        mean = []
        for r, p in zip(pooled, per_point):
            point = _point(sum(p[t]["successes"] for t in tasks), sum(p[t]["trials"] for t in tasks))
            point["per_seed"] = r["mean_per_seed"][name]
            mean.append(point)
        curve[name] = {"paper": KINDS[name].paper, "mean": mean, "tasks": per_task}
    return curve


def _point(successes: int, trials: int) -> dict[str, Any]:
    return {"successes": int(successes), "trials": int(trials), "success_rate": successes / trials,
            "ci95": list(wilson_interval(successes, trials))}


def _ratio(a: float, b: float) -> float | None:
    return a / b if b > 0 else None


def heldout_curve(out: Path, config: RunConfig, sizes: list[int], seeds: list[int],
                  log: Callable[[str], None] = print) -> dict[str, Any]:
    """Per W agent of the run and per robot (a single agent's task W's pooled over the robot's tasks), W's held-out
    prediction (:func:`swim.worldmodel.evaluate.heldout_metrics`) at N = 0 (before fine-tuning) and each size: the
    mean over seeds, each seed's ``open_loop_mse`` in ``per_seed``. Each evaluation is a stage of ``out/stages``."""
    cache = StageCache(out / "stages", log)
    heldout_agent = heldout_source(config)
    result: dict[str, Any] = {"heldout": f"the {KINDS[heldout_agent].paper} trials of {sizes[-1]} episodes a task",
                              "sizes": [0, *sizes], "agents": {}}
    for kind in (KINDS[a] for a in config.agents if KINDS[a].uses_world_model):
        per_robot: dict[str, Any] = {}
        for robot, tasks in robots_of(config.tasks).items():
            rows = []
            for s in seeds:
                runs = [out / size_folder(n) / folder_of(s) / "stages" for n in sizes]
                heldout = {t: runs[-1] / names.deploy(heldout_agent, t) / "episodes" for t in tasks}
                init = runs[0] / names.PRETRAIN if kind.pretrained else None
                row = [_evaluate(cache, f"heldout-seed{s}-{kind.name}-{robot}-0", {t: init for t in tasks}, heldout,
                                 config, s)]
                for n, stages in zip(sizes, runs):
                    models = {t: stages / names.model(kind, key) for key, ts in model_groups(kind, tuple(tasks)).items()
                              for t in ts}
                    row.append(_evaluate(cache, f"heldout-seed{s}-{kind.name}-{robot}-{n}", models, heldout, config, s))
                rows.append(row)
            per_robot[robot] = [{**{m: float(np.mean([r[j][m] for r in rows])) for m in rows[0][j]},
                                 "per_seed": [r[j]["open_loop_mse"] for r in rows]} for j in range(len(sizes) + 1)]
        result["agents"][kind.name] = per_robot
    return result


def heldout_source(config: RunConfig) -> str:
    """The agent whose trials are W's held-out robot episodes: BC-Affordance (it plans without a W), else SWIM."""
    return "bc_affordance" if "bc_affordance" in config.agents else "swim"


def _evaluate(cache: StageCache, name: str, models: Mapping[str, Path | None], heldout: Mapping[str, Path],
              config: RunConfig, seed: int) -> dict[str, float]:
    """Stage ``name``: the held-out metrics of each task's W in ``models`` (None: one initialised as fine-tuning from
    scratch initialises it) on that task's episodes in ``heldout``, pooled over the tasks weighted by their episodes."""
    from swim.worldmodel.data import EpisodeSequences
    from swim.worldmodel.evaluate import heldout_metrics

    job = config.with_overrides({"seed": str(seed)}).seeded().finetune_job()
    rel = lambda p: None if p is None else os.path.relpath(p, cache.root)  # noqa: E731
    key = {"models": {t: rel(m) for t, m in models.items()}, "heldout": {t: rel(h) for t, h in heldout.items()},
           "model_seed": job.train.seed}

    def work(folder: Path) -> dict[str, float]:
        totals: dict[str, float] = {}
        count = 0
        loaded = {path: _model(path, job) for path in set(models.values())}  # a joint W serves all its tasks
        for t, path in models.items():
            m = heldout_metrics(loaded[path], EpisodeSequences([str(heldout[t])], job.model.image_size, job.train.seq_len))
            for k in METRICS:
                totals[k] = totals.get(k, 0.0) + m[k] * m["episodes"]
            count += int(m["episodes"])
        return {k: v / count for k, v in totals.items()}

    return cache.run(name, key, work)


def _model(path: Path | None, job: Any) -> Any:
    """The W in ``path``, or (None) a W initialised as fine-tuning from scratch initialises it."""
    import torch

    from swim.worldmodel.model import WorldModel
    from swim.worldmodel.train import load

    if path is not None:
        return load(path)[0]
    with torch.random.fork_rng():
        torch.manual_seed(job.train.seed)  # as seed_everything seeds torch before training builds W
        return WorldModel(job.model).eval()


def plot_curve(results: Mapping[str, Any], path: Path, xlabel: str = "robot episodes a task") -> Path:
    """Success against ``results["sizes"]`` (robot episodes a task, or what ``xlabel`` names): the mean over tasks,
    then one panel per task, one line per agent with its 95% interval."""
    plt = pyplot()
    sizes, tasks, curve = results["sizes"], results["tasks"], results["curve"]
    panels = [("mean over tasks", {a: c["mean"] for a, c in curve.items()})]
    panels += [(t, {a: c["tasks"][t] for a, c in curve.items()}) for t in tasks]
    cols = min(4, len(panels))
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.7 * rows), dpi=100, squeeze=False)
    for ax, (title, lines) in zip(axes.flat, panels):
        for a, points in lines.items():
            y = np.array([p["success_rate"] for p in points])
            lo, hi = np.array([p["ci95"][0] for p in points]), np.array([p["ci95"][1] for p in points])
            ax.errorbar(sizes, y, yerr=[y - lo, hi - y], marker="o", ms=3, capsize=2, label=curve[a]["paper"])
        ax.set_xscale("log", base=2)
        ax.set_xticks(sizes, [str(n) for n in sizes])
        ax.set_ylim(0, 1.05)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(xlabel, fontsize=8)
    for ax in axes.flat[len(panels):]:
        ax.axis("off")
    axes.flat[0].set_ylabel("success rate")
    axes.flat[0].legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_world_model(results: Mapping[str, Any], path: Path) -> Path:
    """W's open-loop prediction error on held-out robot episodes against robot episodes a task (0: before
    fine-tuning), one panel per robot, one line per W agent."""
    plt = pyplot()
    wm = results["world_model"]
    robots = sorted({r for per in wm["agents"].values() for r in per})
    fig, axes = plt.subplots(1, len(robots), figsize=(3.6 * len(robots), 2.8), dpi=100, squeeze=False)
    x = np.arange(len(wm["sizes"]))
    for ax, robot in zip(axes.flat, robots):
        for a, per in wm["agents"].items():
            ax.plot(x, [p["open_loop_mse"] for p in per[robot]], marker="o", ms=3, label=KINDS[a].paper)
        ax.set_xticks(x, [str(n) for n in wm["sizes"]])
        ax.set_title(f"{robot}: W's open-loop error on held-out episodes", fontsize=8)
        ax.set_xlabel("robot episodes a task (0: before fine-tuning)", fontsize=8)
    axes.flat[0].set_ylabel("MSE per pixel (W's image space)")
    axes.flat[0].legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path)


def markdown(results: Mapping[str, Any]) -> str:
    """The curve as tables: mean success per agent and size, SWIM's ratios to W from scratch, W's held-out error."""
    sizes = results["sizes"]
    head = "| agent | " + " | ".join(f"{n} episodes" for n in sizes) + " |\n|---|" + "---|" * len(sizes)
    rows = [f"| {c['paper']} | " + " | ".join(f"{p['success_rate']:.2f} ({p['ci95'][0]:.2f}-{p['ci95'][1]:.2f})"
                                              for p in c["mean"]) + " |" for c in results["curve"].values()]
    out = [f"# {results['title']}", "", results["summary"], "", "Mean success over the tasks (95% interval pooled over "
           "the seeds' trials):", "", head, *rows]
    for pair, points in results["ratios"].items():
        out += ["", f"{pair}: " + ", ".join(("-" if p["ratio"] is None else f"{p['ratio']:.2f}x")
                                             + (" (intervals apart)" if p["intervals_apart"] else "") for p in points)]
    wm = results["world_model"]
    out += ["", f"W on held-out robot episodes ({wm['heldout']}), mean over seeds, by robot episodes a task "
            "(0 = before fine-tuning): open_loop_mse and recon_mse per pixel in W's image space, kl_transition in nats "
            "(swim.worldmodel.evaluate):", "",
            "| measure | W | robot | " + " | ".join(str(n) for n in wm["sizes"]) + " |",
            "|---|---|---|" + "---|" * len(wm["sizes"])]
    for metric in METRICS:
        for a, per in wm["agents"].items():
            out += [f"| {metric} | {KINDS[a].paper} | {r} | " + " | ".join(f"{p[metric]:.4g}" for p in points) + " |"
                    for r, points in per.items()]
    return "\n".join(out) + "\n"


_PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>body {{ font-family: sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }}
img {{ max-width: 100%; }} pre {{ background: #f7f7f7; padding: 1em; overflow-x: auto; }}</style></head>
<body><h1>{title}</h1>
<figure><img src="curve.png" alt="success against robot episodes"><figcaption>Success against robot episodes a task,
95% Wilson intervals pooled over the seeds' trials; every size's trials in the same worlds.</figcaption></figure>
<figure><img src="world_model.png" alt="W's held-out error"><figcaption>W's open-loop prediction error on held-out
robot episodes, pre-trained on human video against from scratch.</figcaption></figure>
<pre>{tables}</pre>
<p>Every size's own report: {folders}.</p></body></html>
"""


def write_curve_report(out: Path, results: Mapping[str, Any]) -> Path:
    """``out``: results.json, curve.md, curve.png, world_model.png and index.html; returns the page."""
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "results.json", json.dumps(results, indent=2, sort_keys=True, default=float) + "\n")
    tables = markdown(results)
    atomic_write_text(out / "curve.md", tables)
    plot_curve(results, out / "curve.png")
    plot_world_model(results, out / "world_model.png")
    folders = ", ".join(f"{f}/report" for f in results["folders"].values())
    atomic_write_text(out / "index.html", _PAGE.format(title=html.escape(results["title"]), tables=html.escape(tables),
                                                       folders=html.escape(folders)))
    return out / "index.html"
