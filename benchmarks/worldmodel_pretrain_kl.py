"""Which losses fall while W pre-trains on human clips: reconstruction, and the KL split into its two parts.

The KL of the first frame of a clip is taken against the fixed prior of the zero state, so it is the
information the posterior draws from that image: it grows while the reconstruction improves (a rate that
buys distortion). The KL of the later frames is against the prior predicted from the previous state and
the affordance action: it falls when the prior learns to predict. This script pre-trains with the ``swim``
CLI (resumable; skipped when the run is finished) and plots and summarises the three curves.

    PYTHONPATH=src python benchmarks/worldmodel_pretrain_kl.py --clips CLIPS --out /tmp/kl --preset quick \\
        --set train.iterations=20 --set train.batches_per_iteration=100 --set train.log_every=20 \\
        --png docs/img/worldmodel_pretrain_kl.png --json docs/img/worldmodel_pretrain_kl.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from worldmodel_transfer_sim import trailing_mean  # noqa: E402

from swim.training.metrics import read_metrics  # noqa: E402

KEYS = {"train/loss/image": "image NLL", "train/kl_first": "KL, first frame (rate vs. fixed prior)",
        "train/kl_transition": "KL, later frames (prior's prediction error)"}


def summary(lines: list[dict[str, float]], window: int) -> dict[str, dict[str, object]]:
    """Per key, the trailing mean's peak (value and step) and its values at 0, 25, 50, 75 and 100% of the way
    from the peak to the end, and whether those fall monotonically (a steady fall after the peak)."""
    out: dict[str, dict[str, object]] = {}
    for key in KEYS:
        smooth = trailing_mean([m[key] for m in lines], window)
        peak = max(range(len(smooth)), key=smooth.__getitem__)
        marks = [peak + round(f * (len(smooth) - 1 - peak)) for f in (0.0, 0.25, 0.5, 0.75, 1.0)]
        values = [smooth[i] for i in marks]
        out[key] = {"first": smooth[0], "peak": smooth[peak], "peak_step": lines[peak]["step"],
                    "after_peak": {str(lines[i]["step"]): v for i, v in zip(marks, values)}, "end": smooth[-1],
                    "falls_steadily_after_peak": all(b < a for a, b in zip(values, values[1:]))}
    return out


def plot(lines: list[dict[str, float]], window: int, png: Path, title: str) -> None:
    from swim.eval.report import _pyplot

    plt = _pyplot()
    steps = [m["step"] for m in lines]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    key = "train/loss/image"
    axes[0].plot(steps, [m[key] for m in lines], color="C0", alpha=0.3)
    axes[0].plot(steps, trailing_mean([m[key] for m in lines], window), color="C0", label=KEYS[key])
    axes[0].set_ylabel("per frame, summed over pixels")
    for key, colour in (("train/kl_first", "C1"), ("train/kl_transition", "C2")):
        axes[1].plot(steps, [m[key] for m in lines], color=colour, alpha=0.3)
        axes[1].plot(steps, trailing_mean([m[key] for m in lines], window), color=colour, label=KEYS[key])
    axes[1].set_ylabel("nats per frame (before free nats)")
    for ax in axes:
        ax.set_xlabel("step (batch)")
        ax.legend()
    fig.suptitle(title)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=80)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--clips", required=True, help="affordance clips (swim extract)")
    ap.add_argument("--out", required=True, help="pre-training output folder (resumed if it exists)")
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--window", type=int, default=5, help="trailing mean over this many logged points")
    ap.add_argument("--png", default="worldmodel_pretrain_kl.png")
    ap.add_argument("--json")
    args = ap.parse_args()
    cmd = ["worldmodel", "pretrain", "--clips", args.clips, "--out", args.out, "--preset", args.preset]
    for s in args.set:
        cmd += ["--set", s]
    subprocess.run([sys.executable, "-m", "swim", *cmd], check=True)
    lines = [m for m in read_metrics(args.out) if "train/kl_first" in m]
    if not lines:
        raise SystemExit(f"{args.out}/metrics.jsonl: no train/kl_first metrics (a run from before they were logged?)")
    result = {"command": "swim " + " ".join(cmd), "steps": lines[-1]["step"], "window": args.window,
              "curves": summary(lines, args.window)}
    plot(lines, args.window, Path(args.png), f"pre-training W on {args.clips}")
    print(json.dumps(result, indent=2))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
