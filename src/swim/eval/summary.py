"""What ``swim run`` prints when it ends: success per task with 95% intervals for SWIM and every baseline, the
continual rounds, where G's crop came from, and the report's path, as plain text for a terminal or an ssh session."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np

from swim.agents.kinds import AGENTS
from swim.detection.evaluate import describe_quality


#: with more agents than this (``--table1``) the cells leave the interval out so that a row fits a terminal
WITH_INTERVALS = 3


def _cell(t: Mapping[str, Any], interval: bool) -> str:
    return f"{t['success_rate']:.2f}" + (f" ({t['ci95'][0]:.2f}-{t['ci95'][1]:.2f})" if interval else "")


def _paired(paired: Mapping[str, Any] | None) -> str:
    """`` (+gained -lost, p = ...)`` from a round's ``paired``: pooled over seeds, or per task in one seed's run."""
    if not paired:
        return ""
    if "gained" not in paired:  # one seed: per task
        paired = {k: sum(p[k] for p in paired.values()) for k in ("gained", "lost")}
    p = f", p = {paired['sign_test_p']:.2g}" if "sign_test_p" in paired else ""
    return f" (+{paired['gained']} -{paired['lost']}{p})"


def terminal_summary(results: Mapping[str, Any], page: str | Path, agent: str | Path | None = None) -> str:
    """A fixed-width table of ``results`` (``results.json`` of one run or of ``--seeds``): one row per task, one
    column per agent (round 0's success with its Wilson 95% interval), a mean row (per seed too where there are
    several), SWIM after each continual round, the source of G's crop, the report's path and the agent folder's."""
    baselines = results.get("baselines", {})
    agents = {"swim": results["tasks"], **{a: baselines[a] for a in AGENTS if a in baselines}}
    # the run's own task order (a results.json read back from disk has its keys sorted)
    order = [t for t in (results.get("settings") or {}).get("tasks", []) if t in results["tasks"]]
    tasks = order + [t for t in results["tasks"] if t not in order]
    interval = len(agents) <= WITH_INTERVALS
    header = ["task", *agents]
    rows = [[t, *(_cell(per_task[t], interval) if t in per_task else "-" for per_task in agents.values())] for t in tasks]
    means = []
    for name, per_task in agents.items():
        mean = float(np.mean([per_task[t]["success_rate"] for t in tasks if t in per_task]))
        per_seed = results.get("mean_per_seed", {}).get(name)
        means.append(f"{mean:.2f}" + (f" (seeds {', '.join(f'{m:.2f}' for m in per_seed)})" if per_seed else ""))
    rows.append(["mean", *means])
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]

    def line(cells: list[str]) -> str:
        return "  ".join(str(c).ljust(w) if i == 0 else str(c).rjust(w) for i, (c, w) in enumerate(zip(cells, widths)))

    n = sum(results["tasks"][t]["trials"] for t in tasks)
    out = [f"success, round 0 ({n} SWIM trials in worlds never used for collection or training; "
           + ("95% Wilson intervals" if interval else "the intervals are in the report") + "):", line(header), line(["-" * w for w in widths]), *map(line, rows)]
    continual = results.get("continual", [])
    if len(continual) > 1:
        out.append("SWIM after each continual round (same worlds; trials gained and lost against round 0): " + ", ".join(
            f"round {r['round']} {r['success_rate']:.2f}" + _paired(r.get("paired")) for r in continual))
    blown = {name: sum(per_task[t].get("unstable", 0) for t in tasks if t in per_task) for name, per_task in agents.items()}
    collected = sum(c.get("unstable", 0) for c in results.get("collection", {}).values())
    if any(blown.values()) or collected:
        out.append("simulator blow-ups (episodes ended and marked, failures in trials, left out of training): "
                   + ", ".join(f"{name} {n}" for name, n in blown.items() if n) + (f", collection {collected}" if collected else ""))
    region = results.get("stand_ins", {}).get("region")
    if region:
        out.append(f"G's crop: {region['what']}" + (" [PRIVILEGED: simulator truth]" if region.get("privileged") else ""))
    if results.get("detector"):
        out.append(f"detector: {describe_quality(results['detector'])}")
    if agent is not None:
        out.append(f"agent: {agent} (its last round; deploy it with `swim deploy --agent-dir {agent} --task TASK`)")
    out.append(f"report: {page}")
    return "\n".join(out)
