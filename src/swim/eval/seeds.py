"""``swim run --seeds``: the whole run once per seed, each in its own folder, and one report over the seeds.

One seed's trials share one G, one W and one R_D, so its 95% intervals say nothing of how much another seed
(other human videos, initial weights, batches, robot data, trials) would move the result; at the quick sizes a
task's success moves by up to 0.4 between seeds. Agents are compared over several seeds: each runs in
``OUT/seed-<s>`` (its own stage cache and report; a rerun resumes), the aggregate goes to ``OUT/report``:
per agent and task the success pooled over all trials, its Wilson interval, every seed's rate and their spread.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from swim.data.lock import claim
from swim.detection.evaluate import describe_quality, pooled_over_seeds
from swim.errors import UserError
from swim.eval.benchmark import run
from swim.eval.run_config import RunConfig
from swim.eval.plotting import pyplot, save_figure
from swim.eval.report import write_report
from swim.eval.results import load_results
from swim.eval.summary import terminal_summary
from swim.stats import sign_test, wilson_interval


def folder_of(seed: int) -> str:
    return f"seed-{seed}"


def _pool(entries: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """One agent's results on one task over the seeds -> pooled rate, interval, per-seed rates and their spread."""
    trials = int(sum(e["trials"] for e in entries))
    successes = int(sum(e["successes"] for e in entries))
    rates = [float(e["success_rate"]) for e in entries]
    plan_s = [e["plan_seconds_median"] for e in entries if e.get("plan_seconds_median") is not None]
    return {"robot": entries[0].get("robot", ""), "trials": trials, "successes": successes, "success_rate": successes / trials,
            "ci95": list(wilson_interval(successes, trials)), "per_seed": rates,
            "seed_std": float(np.std(rates, ddof=1)) if len(rates) > 1 else 0.0,
            "plan_seconds_median": float(np.median(plan_s)) if plan_s else None,
            "unstable": int(sum(e.get("unstable", 0) for e in entries))}


def aggregate(per_seed: Mapping[int, Mapping[str, Any]]) -> dict[str, Any]:
    """The report of several runs' ``results.json`` (keyed by seed); the same tasks and agents in each."""
    if not per_seed:
        raise ValueError("aggregate: no run to aggregate; give at least one seed")
    seeds = list(per_seed)
    runs = [per_seed[s] for s in seeds]
    agents = {"swim": [r["tasks"] for r in runs]}
    for name in runs[0].get("baselines", {}):
        agents[name] = [r["baselines"][name] for r in runs]
    pooled = {}
    for name, per_run in agents.items():
        tasks = list(per_run[0])
        missing = [(s, t) for s, r in zip(seeds, per_run) for t in tasks if t not in r]
        if missing:
            raise ValueError(f"aggregate: seed {missing[0][0]} has no {name} result for task {missing[0][1]!r}; "
                             "the runs must cover the same tasks (same config apart from the seed)")
        pooled[name] = {t: _pool([r[t] for r in per_run]) for t in tasks}
    means = {name: [float(np.mean([r[t]["success_rate"] for t in r])) for r in per_run] for name, per_run in agents.items()}
    rounds = []
    for k in range(min(len(r.get("continual", [])) for r in runs)):
        entries = [r["continual"][k] for r in runs]
        rounds.append({"round": entries[0]["round"], "success_rate": float(np.mean([e["success_rate"] for e in entries])),
                       "per_seed": [e["success_rate"] for e in entries],
                       "per_task": {t: float(np.mean([e["per_task"][t] for e in entries])) for t in entries[0]["per_task"]}})
        if all("paired" in e for e in entries):  # round k against round 0, trial by trial in the same worlds
            gained = sum(p["gained"] for e in entries for p in e["paired"].values())
            lost = sum(p["lost"] for e in entries for p in e["paired"].values())
            rounds[-1]["paired"] = {"gained": gained, "lost": lost, "sign_test_p": sign_test(gained, lost)}
        if all("practice" in e for e in entries):
            rounds[-1]["practice"] = {"success_rate": float(np.mean([e["practice"]["success_rate"] for e in entries])),
                                      "per_seed": [e["practice"]["success_rate"] for e in entries]}

    detector = pooled_over_seeds({str(s): r.get("detector") or {} for s, r in zip(seeds, runs)})

    def line(name: str) -> str:
        return f"{name} {np.mean(means[name]):.2f} (per seed {', '.join(f'{m:.2f}' for m in means[name])})"

    return {
        "title": f"swim run over {len(seeds)} seeds: SWIM on the simulated benchmark",
        "summary": (f"Mean success over {len(pooled['swim'])} tasks and seeds {', '.join(map(str, seeds))} "
                    f"({runs[0]['tasks'][next(iter(runs[0]['tasks']))]['trials']} trials per task and seed): "
                    + "; ".join(line(n) for n in agents) + ". Intervals are pooled over the seeds' trials; "
                    "the spread between seeds is in per_seed and seed_std."
                    + (f" G's crop: {runs[0]['stand_ins']['region']['what']}." if "stand_ins" in runs[0] else "")
                    + (f" The detector: {describe_quality(detector)}, pooled over the seeds." if detector else "")),
        "tasks": pooled["swim"],
        "baselines": {k: v for k, v in pooled.items() if k != "swim"},
        "mean_per_seed": means,
        "continual": rounds,
        "seeds": {"runs": seeds, "folders": [folder_of(s) for s in seeds]},
        "settings": {k: v for k, v in runs[0].get("settings", {}).items() if k != "seed"},
        "precision": runs[0].get("precision"),
        "stand_ins": runs[0].get("stand_ins"),
        "detector": detector,
        "timings": {str(s): r.get("timings", {}).get("total_this_invocation") for s, r in zip(seeds, runs)},
        "machine": {str(s): r.get("machine") for s, r in zip(seeds, runs)},
    }


def plot_per_seed(results: Mapping[str, Any], path: Path) -> Path:
    """Grouped bars of each agent's pooled success per task, every seed's rate as a dot on its bar."""
    plt = pyplot()
    agents = {"swim": results["tasks"], **results.get("baselines", {})}
    tasks = list(results["tasks"])
    width = 0.8 / len(agents)
    fig, ax = plt.subplots(figsize=(1.4 * len(tasks) + 2, 3.4), dpi=100)
    for i, (name, per_task) in enumerate(agents.items()):
        xs = np.arange(len(tasks)) + (i - (len(agents) - 1) / 2) * width
        ax.bar(xs, [per_task[t]["success_rate"] for t in tasks], width * 0.9, label=name, alpha=0.75)
        for x, t in zip(xs, tasks):
            rates = per_task[t]["per_seed"]
            ax.scatter(np.full(len(rates), x), rates, s=12, color="black", zorder=3)
    ax.set_xticks(np.arange(len(tasks)), tasks)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate")
    ax.set_title(f"Success per task over seeds {', '.join(map(str, results['seeds']['runs']))} (bars: pooled; dots: one seed each)",
                 fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


def run_seeds(config: RunConfig, seeds: Sequence[int], out: str | Path, log: Callable[[str], None] = print) -> Path:
    """Run ``config`` once per seed in ``out/seed-<s>`` (resuming finished stages) and write ``out/report``."""
    seeds = [int(s) for s in seeds]
    if not seeds or len(set(seeds)) != len(seeds):
        raise UserError(f"--seeds {','.join(map(str, seeds))}: give distinct seeds, e.g. --seeds 0,1,2")
    out = Path(out)
    with claim(out, "swim run --seeds"):
        return _run_seeds(config, seeds, out, log)


def _run_seeds(config: RunConfig, seeds: list[int], out: Path, log: Callable[[str], None]) -> Path:
    per_seed = {}
    for s in seeds:
        log(f"=== seed {s} ({seeds.index(s) + 1} of {len(seeds)}): {out / folder_of(s)}")
        run(config.with_overrides({"seed": str(s)}), out / folder_of(s), log)
        per_seed[s] = load_results(out / folder_of(s))
    results = aggregate(per_seed)
    picture = plot_per_seed(results, out / "pictures" / "success_per_seed.png")
    caption = ("Each agent's success per task pooled over the seeds' trials (bars) and each seed's own rate (dots); "
               f"every seed's full report is in {', '.join(folder_of(s) + '/report' for s in seeds)}.")
    page = write_report(out / "report", results, {picture.name: (picture, caption)})
    log(f"=== seeds {', '.join(map(str, seeds))} pooled")
    log(terminal_summary(results, page))
    return page
