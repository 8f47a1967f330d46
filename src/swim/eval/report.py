"""The report folder of ``swim run``: ``results.json``, PNG plots and an ``index.html`` that shows them.

``results`` is a plain dict (see :func:`write_report`); pictures made by other stages (imagined vs real
rollouts, CEM proposals) are passed as paths and copied in, so the folder stands alone.
"""

from __future__ import annotations

import html
import json
import shutil
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from swim.atomic import atomic_write_text
from swim.detection.evaluate import describe_quality
from swim.eval import table1
from swim.eval.plotting import pyplot, save_figure


def plot_success(tasks: Mapping[str, Mapping[str, Any]], path: Path, title: str = "Success per task") -> None:
    """Bar chart of success rates with 95% intervals; ``tasks[name] = {"success_rate", "ci95", "trials"}``."""
    plt = pyplot()
    names = list(tasks)
    rates = np.array([tasks[n]["success_rate"] for n in names])
    lo = np.array([tasks[n]["ci95"][0] for n in names])
    hi = np.array([tasks[n]["ci95"][1] for n in names])
    fig, ax = plt.subplots(figsize=(1.2 * len(names) + 2, 3.2), dpi=100)
    ax.bar(names, rates, color="#4c78a8", yerr=[rates - lo, hi - rates], capsize=4)
    for i, n in enumerate(names):
        ax.text(i + 0.3, rates[i] + 0.02, f"{rates[i]:.2f}", ha="center", va="bottom", fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate")
    ax.set_title(f"{title} ({tasks[names[0]]['trials']} trials each, 95% Wilson intervals)" if names else title, fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)


def plot_continual(rounds: list[Mapping[str, Any]], path: Path) -> None:
    """Success per continual-improvement round: mean over tasks and one line per task."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=100)
    xs = [r["round"] for r in rounds]
    tasks = sorted({t for r in rounds for t in r.get("per_task", {})})
    for t in tasks:
        ax.plot(xs, [r["per_task"].get(t, np.nan) for r in rounds], marker=".", alpha=0.5, label=t)
    ax.plot(xs, [r["success_rate"] for r in rounds], marker="o", color="black", linewidth=2, label="mean")
    practice = [(r["round"], r["practice"]["success_rate"]) for r in rounds if "practice" in r]
    if practice:  # the trials that became the next round's data, in worlds of their own
        ax.plot(*zip(*practice), marker="x", color="grey", linestyle="--", label="practice (mean)")
    ax.set_xticks(xs)
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("round (W fine-tuned on R_D + practice; same worlds)")
    ax.set_ylabel("success rate")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    save_figure(fig, path)


_PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ font-family: sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }}
table {{ border-collapse: collapse; margin: 1em 0; }}
td, th {{ border: 1px solid #ccc; padding: 4px 10px; text-align: right; }}
th {{ background: #f3f3f3; }} td:first-child, th:first-child {{ text-align: left; }}
img {{ max-width: 100%; border: 1px solid #ddd; margin: 4px 0; image-rendering: pixelated; }}
figure {{ margin: 1em 0; }} figcaption {{ font-size: 0.9em; color: #555; }}
pre {{ background: #f7f7f7; padding: 1em; overflow-x: auto; font-size: 0.8em; }}
</style></head>
<body data-images-loaded="pending">
<h1>{title}</h1>
<p>{summary}</p>
<h2>Success per task</h2>
<table id="success"><tr><th>task</th><th>robot</th><th>trials</th><th>success rate</th><th>95% interval</th><th>plan s (median)</th>{seed_header}</tr>
{rows}
</table>
{figures}
{detector}
<h2>Every agent (the paper's Table 1; table1.md)</h2>
{table1}
<h2>Settings</h2>
<pre>{settings}</pre>
<script>
window.addEventListener("load", function () {{
  var imgs = document.images, ok = 0;
  for (var i = 0; i < imgs.length; i++) if (imgs[i].complete && imgs[i].naturalWidth > 0) ok++;
  document.body.setAttribute("data-images-loaded", ok + "/" + imgs.length);
}});
</script>
</body></html>
"""


def _detector_section(quality: Mapping[str, Any] | None) -> str:
    """The learned detector's held-out box quality, overall and per task (and per seed when pooled); "" without one."""
    if not quality:
        return ""

    def row(name: str, q: Mapping[str, Any]) -> str:
        iou = f"{q['mean_iou']:.2f}" if "mean_iou" in q else ""
        return (f"<tr><td>{html.escape(name)}</td><td>{q['objects']}</td><td>{q['hit_rate']:.2f}</td><td>{iou}</td>"
                f"<td>{q['centre_error']:.3f}</td></tr>")

    rows = [row(t, q) for t, q in quality.get("per_task", {}).items()]
    rows += [row(f"seed {s}, every task", q) for s, q in quality.get("per_seed", {}).items()]
    return (f"<h2>The detector on held-out worlds</h2>\n<p>{html.escape(describe_quality(quality))}: worlds no collection, "
            "practice or trial uses; a hit is a box of IoU >= 0.5 with the whole object's.</p>\n<table id=\"detector\">"
            "<tr><th>task</th><th>objects</th><th>hit rate</th><th>mean IoU</th><th>centre error</th></tr>\n"
            + "\n".join(rows) + "\n</table>")


def write_report(out: str | Path, results: Mapping[str, Any], pictures: Mapping[str, tuple[Path, str]] | None = None) -> Path:
    """Write ``results.json``, ``table1.md`` (every agent beside the paper), plots and ``index.html`` into ``out``;
    returns the page's path.

    ``results`` holds at least ``tasks`` ({name: {robot, trials, successes, success_rate, ci95,
    plan_seconds_median}}); optional ``continual`` (list of {round, success_rate, per_task}),
    ``settings``, ``precision``, ``stand_ins`` (simulator stand-ins for real components), ``detector`` (its held-out box
    quality), ``seeds``, ``timings``, ``title``,
    ``summary``. ``pictures`` maps a file name to
    (source PNG, caption); they are copied into ``out``.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tasks = results.get("tasks") or {}
    if not tasks:
        raise ValueError("write_report: results['tasks'] is empty; nothing was evaluated")
    atomic_write_text(out / "results.json", json.dumps(results, indent=2, sort_keys=True, default=float) + "\n")
    figures: list[tuple[str, str]] = []
    plot_success(tasks, out / "success_per_task.png")
    figures.append(("success_per_task.png", "Success per task with 95% Wilson intervals."))
    atomic_write_text(out / "table1.md", table1.markdown(results, results.get("title", "swim run")))
    if table1.plot_joint_vs_single(results, out / "joint_vs_single.png") is not None:
        figures.append(("joint_vs_single.png", "Mean success with one W per task (single) or one per robot (joint), "
                                               "with and without human-video pre-training; black: the paper (its Figure 5)."))
    if len(results.get("continual", [])) > 1:  # round 0 alone is no curve
        plot_continual(results["continual"], out / "continual.png")
        figures.append(("continual.png", "Continual improvement: success after each round of fine-tuning on R_D grown by "
                                         "the earlier rounds' practice trials, every round in the same worlds."))
    for name, (src, caption) in (pictures or {}).items():
        if Path(src).resolve() != (out / name).resolve():
            shutil.copyfile(src, out / name)
        figures.append((name, caption))
    per_seed = all("per_seed" in t for t in tasks.values())  # a report over several seeds (swim.eval.seeds)
    rows = "\n".join(
        "<tr><td>{}</td><td>{}</td><td>{}</td><td>{:.2f}</td><td>{:.2f} - {:.2f}</td><td>{}</td>{}</tr>".format(
            html.escape(name), html.escape(str(t.get("robot", ""))), t["trials"], t["success_rate"], t["ci95"][0], t["ci95"][1],
            f"{t['plan_seconds_median']:.2f}" if t.get("plan_seconds_median") is not None else "",
            f"<td>{', '.join(f'{r:.2f}' for r in t['per_seed'])}</td>" if per_seed else "",
        )
        for name, t in tasks.items()
    )
    mean = float(np.mean([t["success_rate"] for t in tasks.values()]))
    figs = "\n".join(
        f'<figure><img src="{html.escape(name)}" alt="{html.escape(caption)}"><figcaption>{html.escape(caption)}</figcaption></figure>'
        for name, caption in figures
    )
    page = _PAGE.format(
        title=html.escape(results.get("title", "swim run")),
        summary=html.escape(results.get("summary", f"Mean success over {len(tasks)} tasks: {mean:.2f}.")),
        rows=rows,
        seed_header="<th>per seed</th>" if per_seed else "",
        figures=figs,
        detector=_detector_section(results.get("detector")),
        table1=table1.html_table(results),
        settings=html.escape(json.dumps({k: results.get(k) for k in ("stand_ins", "settings", "precision", "machine", "seeds", "timings") if k in results}, indent=2, default=float)),
    )
    atomic_write_text(out / "index.html", page)
    return out / "index.html"
