"""The paper's Table 1 from a run's results: a row per agent, a column per task, the mean, beside the paper's figures.

Works on one run's ``results.json`` and on the pooled report of ``swim run --seeds`` (then each cell also has
the spread of the seeds' rates). Agents that did not run are listed as such, so a partial run still gives the
whole table's shape.
"""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from swim.agents.kinds import KINDS
from swim.eval.plotting import pyplot, save_figure
from swim.stats import wilson_interval

TASKS = ("cabinet", "veggies", "knife", "drawer", "dishwasher", "can")
#: Table 1 of the paper (25 real-robot trials per task); rows in its order, by the paper's names
PAPER: dict[str, tuple[float, ...]] = {
    "BC-Affordance": (0.32, 0.48, 0.16, 0.56, 0.20, 0.44),
    "BC-Pix": (0.16, 0.40, 0.00, 0.24, 0.08, 0.12),
    "MBRL-single": (0.00, 0.28, 0.20, 0.00, 0.04, 0.00),
    "MBRL-Pix-single": (0.52, 0.36, 0.16, 0.00, 0.04, 0.04),
    "MBRL-Affordance-single": (0.68, 0.16, 0.40, 0.84, 0.20, 0.36),
    "MBRL-Affordance-joint": (0.12, 0.36, 0.36, 0.08, 0.20, 0.04),
    "SWIM": (0.84, 0.76, 0.72, 0.92, 0.84, 0.68),
    "SWIM-single": (0.88, 0.80, 0.60, 0.96, 0.68, 0.56),
}
#: the paper's row names -> swim's agent names
ROWS: dict[str, str] = {k.paper: k.name for k in KINDS.values()}


def agents_of(results: Mapping[str, Any]) -> dict[str, Mapping[str, Any]]:
    """{agent: {task: entry}} of a results dict (SWIM under ``tasks``, the others under ``baselines``)."""
    return {"swim": results.get("tasks") or {}, **(results.get("baselines") or {})}


def _cell(entry: Mapping[str, Any] | None) -> str:
    if entry is None:
        return "-"
    text = f"{entry['success_rate']:.2f} ({entry['ci95'][0]:.2f}-{entry['ci95'][1]:.2f})"
    return text + (f" ±{entry['seed_std']:.2f}" if entry.get("per_seed") and len(entry["per_seed"]) > 1 else "")


def rows(results: Mapping[str, Any]) -> list[dict[str, Any]]:
    """One dict per row of the paper's table: ``paper`` name, ``agent``, per-task ``entries`` (None where not
    measured), the measured ``mean`` (None unless every task ran) and the paper's figures."""
    agents = agents_of(results)
    out = []
    for paper, agent in ROWS.items():
        per_task = agents.get(agent)
        entries = [per_task.get(t) if per_task else None for t in TASKS]
        measured = [e["success_rate"] for e in entries if e is not None]
        out.append({"paper": paper, "agent": agent, "entries": entries,
                    "mean": float(np.mean(measured)) if per_task and len(measured) == len(TASKS) else None,
                    "paper_rates": PAPER[paper], "paper_mean": float(np.mean(PAPER[paper]))})
    return out


def markdown(results: Mapping[str, Any], title: str = "Table 1") -> str:
    """The measured table (rate, 95% Wilson interval, ± the seeds' spread) and the paper's, as Markdown."""
    head = "| agent | " + " | ".join(TASKS) + " | mean |\n|---|" + "---|" * (len(TASKS) + 1) + "\n"
    measured, paper = head, head
    table = rows(results)
    for r in table:
        ran = any(e is not None for e in r["entries"])
        mean = f"**{r['mean']:.2f}**" if r["mean"] is not None else ("-" if not ran else "incomplete")
        measured += f"| {r['paper']} | " + " | ".join(_cell(e) for e in r["entries"]) + f" | {mean} |\n"
        paper += f"| {r['paper']} | " + " | ".join(f"{v:.2f}" for v in r["paper_rates"]) + f" | {r['paper_mean']:.2f} |\n"
    trials = next((e["trials"] for r in table for e in r["entries"] if e is not None), None)
    seeds = (results.get("seeds") or {}).get("runs")
    scope = f"{trials} trials per task" + (f", pooled over seeds {', '.join(map(str, seeds))}" if seeds else "")
    return (f"# {title}\n\nMeasured ({scope}; success rate, 95% Wilson interval"
            + (", ± the standard deviation of the seeds' rates" if seeds and len(seeds) > 1 else "") + "; - = not run):\n\n"
            + measured + "\nThe paper (real robots, 25 trials per task):\n\n" + paper
            + "\nThe paper's findings on these figures (pooled means over every task's trials, 95% Wilson intervals; "
              "apart = reproduced or reversed):\n\n" + findings_markdown(results))


#: the paper's findings drawn from Table 1: (what it claims, the better agent, the worse agent, the ratio of their
#: means the claim names: 1 = only the order)
FINDINGS = (
    ("a joint world model beats single-task ones", "swim", "swim_single", 1.0),
    ("human-video pre-training makes the joint model work (without it, joint is worse than single)",
     "mbrl_affordance_single", "mbrl_affordance", 1.0),
    ("the affordance action space beats pixels in the crop, with a world model", "mbrl_affordance_single", "mbrl_pix_single", 1.0),
    ("the affordance action space beats pixels in the crop, in filtered BC", "bc_affordance", "bc_pix", 1.0),
    ("the affordance action space beats Cartesian actions by more than 5x, with a world model",
     "mbrl_affordance_single", "mbrl_single", 5.0),
    ("a world model beats filtered BC by more than 2x", "swim", "bc_affordance", 2.0),
)


def pooled(per_task: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """An agent's successes over all its tasks' trials, with the Wilson interval of that mean."""
    k, n = sum(int(e["successes"]) for e in per_task.values()), sum(int(e["trials"]) for e in per_task.values())
    return {"successes": k, "trials": n, "rate": k / n, "ci95": list(wilson_interval(k, n))}


def findings(results: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Each of :data:`FINDINGS` judged on the measured agents: ``reproduced`` (the paper's order, 95% intervals of the
    pooled means apart), ``reversed`` (the other order, apart), ``not reproduced`` (intervals overlap), or ``not run``.
    A finding that names a ratio (2x, 5x) also needs the ratio of the means above it. The continual one: the last
    round's mean above 0.9."""
    agents = agents_of(results)
    tasks = set(results.get("tasks") or {})
    out = []
    for claim, better, worse, ratio in FINDINGS:
        if not all(a in agents and set(agents[a]) == tasks for a in (better, worse)):
            out.append({"claim": claim, "verdict": "not run"})
            continue
        b, w = pooled(agents[better]), pooled(agents[worse])
        apart = b["ci95"][0] > w["ci95"][1] or w["ci95"][0] > b["ci95"][1]
        verdict = "not reproduced" if not apart else "reproduced" if b["rate"] > w["rate"] else "reversed"
        if verdict == "reproduced" and b["rate"] < ratio * w["rate"]:
            verdict = "not reproduced"
        out.append({"claim": claim, "verdict": verdict, "better": {better: b}, "worse": {worse: w}})
    rounds = results.get("continual") or []
    claim = "continual improvement reaches over 0.9"
    if len(rounds) > 1:
        out.append({"claim": claim, "verdict": "reproduced" if rounds[-1]["success_rate"] > 0.9 else "not reproduced",
                    "rounds": [r["success_rate"] for r in rounds]})
    else:
        out.append({"claim": claim, "verdict": "not run"})
    return out


def findings_markdown(results: Mapping[str, Any]) -> str:
    """The findings as a Markdown list with the pooled means and intervals that decide them."""
    lines = []
    for f in findings(results):
        text = f"- **{f['verdict']}**: {f['claim']}"
        if "better" in f:
            (bn, b), (wn, w) = next(iter(f["better"].items())), next(iter(f["worse"].items()))
            text += (f" ({KINDS[bn].paper} {b['rate']:.2f} ({b['ci95'][0]:.2f}-{b['ci95'][1]:.2f}) against {KINDS[wn].paper} "
                     f"{w['rate']:.2f} ({w['ci95'][0]:.2f}-{w['ci95'][1]:.2f}), {b['trials']} trials each)")
        elif "rounds" in f:
            text += " (SWIM's mean per round: " + ", ".join(f"{r:.2f}" for r in f["rounds"]) + ")"
        lines.append(text)
    return "\n".join(lines) + "\n"


def html_table(results: Mapping[str, Any]) -> str:
    """The measured table as an HTML table for the report page (agents that ran only)."""
    body = []
    for r in rows(results):
        if not any(e is not None for e in r["entries"]):
            continue
        cells = "".join(f"<td>{html.escape(_cell(e))}</td>" for e in r["entries"])
        mean = f"{r['mean']:.2f}" if r["mean"] is not None else ""
        body.append(f"<tr><td>{html.escape(r['paper'])}</td>{cells}<td>{mean}</td><td>{r['paper_mean']:.2f}</td></tr>")
    head = "".join(f"<th>{t}</th>" for t in TASKS)
    return (f'<table id="table1"><tr><th>agent</th>{head}<th>mean</th><th>paper mean</th></tr>\n' + "\n".join(body) + "\n</table>")


def plot_joint_vs_single(results: Mapping[str, Any], path: Path) -> Path | None:
    """The paper's Figure 5: mean success of SWIM and MBRL-Affordance with one W per task (single) and one per robot
    (joint), measured beside the paper's; None when neither pair ran."""
    agents = agents_of(results)
    pairs = [("SWIM", "swim_single", "swim"), ("MBRL-Affordance", "mbrl_affordance_single", "mbrl_affordance")]
    pairs = [p for p in pairs if p[1] in agents and p[2] in agents]
    if not pairs:
        return None
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.2), dpi=100)
    for i, (label, single, joint) in enumerate(pairs):
        for j, (name, paper) in enumerate(((single, f"{label}-single"), (joint, label if label == "SWIM" else f"{label}-joint"))):
            per_task = agents[name]
            x = i * 3 + j
            mean = float(np.mean([per_task[t]["success_rate"] for t in per_task]))
            ax.bar(x, mean, 0.8, color="#4c78a8" if j == 0 else "#f58518", label=("single" if j == 0 else "joint") if i == 0 else None)
            ax.text(x, mean + 0.02, f"{mean:.2f}", ha="center", fontsize=8)
            ax.scatter([x], [np.mean(PAPER[paper])], marker="_", s=400, color="black", zorder=3,
                       label="paper" if i == 0 and j == 0 else None)
    ax.set_xticks([i * 3 + 0.5 for i in range(len(pairs))], [p[0] for p in pairs])
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("mean success")
    ax.set_title("One W per task (single) or per robot (joint); black: the paper", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)
