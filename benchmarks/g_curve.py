"""G's side of the human-video question: success against the share of the human clips G trains on
(``affordance.train.clip_fraction``), every other stage as the run's preset has it, from finished ``--seeds`` runs.

    swim run --preset quick --seeds 0,1,2 --set affordance.train.clip_fraction=0.1 --out runs/g0.1   # and 0.3, 1.0
    PYTHONPATH=src python benchmarks/g_curve.py --runs runs/g0.1 runs/g0.3 runs/quick3 --out OUT

writes ``OUT/g_curve.png`` (success against the clips G trained on: the mean over tasks and each task, one line per
agent, 95% Wilson intervals pooled over the seeds' trials), ``OUT/g_curve.md`` and ``OUT/g_curve.json``, the runs
in the order of the clips their G trained on (each run's ``clip_fraction`` of its extraction's clips). The runs may
share their human video, clips, pre-trained W and detector (hard links of one run's stages): only G and what follows
it differ. A run with more human clips (``--set human_clips=N``) is a point too, its W pre-trained on them as well.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from swim.atomic import atomic_write_text
from swim.eval.curve import plot_curve, success_curve
from swim.eval.seeds import load_results


def clips_trained(run: Path, fraction: float) -> int:
    """The clips G trained on, on average over the run's seeds (each seed's G takes its share of its own clips)."""
    kept = [int(json.loads(p.read_text())["summary"]["kept"]) for p in sorted(run.glob("seed-*/stages/clips/stage.json"))]
    return round(sum(math.ceil(fraction * k) for k in kept) / len(kept))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", nargs="+", required=True, type=Path, help="finished --seeds runs")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    points = []
    for d in args.runs:
        r = load_results(d)
        fraction = float(r["settings"]["affordance"]["train"].get("clip_fraction", 1.0))
        points.append((clips_trained(d, fraction), fraction, d, r))
    points.sort(key=lambda p: p[0])
    clips, runs, pooled = [p[0] for p in points], [(p[1], p[2]) for p in points], [p[3] for p in points]
    results = {"sizes": clips, "fractions": [f for f, _ in runs], "tasks": list(pooled[0]["tasks"]),
               "curve": success_curve(pooled), "runs": [str(d) for _, d in runs],
               "seeds": pooled[0]["seeds"]["runs"]}
    args.out.mkdir(parents=True, exist_ok=True)
    plot_curve(results, args.out / "g_curve.png", xlabel="human clips G trained on (mean over seeds)")
    human = [r["settings"]["human_clips"] for r in pooled]
    rows = ["| clips G trained on (clip_fraction, human_clips) | " + " | ".join(f"{n} ({f:.0%}, {h})" for n, f, h in zip(clips, results["fractions"], human)) + " |",
            "|---|" + "---|" * len(clips)]
    for c in results["curve"].values():
        rows.append(f"| {c['paper']} | " + " | ".join(f"{p['success_rate']:.2f} ({p['ci95'][0]:.2f}-{p['ci95'][1]:.2f})"
                                                   for p in c["mean"]) + " |")
    for task in results["tasks"]:
        c = results["curve"]["swim"]
        rows.append(f"| SWIM, {task} | " + " | ".join(f"{p['success_rate']:.2f}" for p in c["tasks"][task]) + " |")
    atomic_write_text(args.out / "g_curve.md", "\n".join(rows) + "\n")
    atomic_write_text(args.out / "g_curve.json", json.dumps(results, indent=2) + "\n")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
