"""Does pre-training on human clips speed up fine-tuning on robot episodes? (paper Fig. "reconstruction in
early training", in miniature, on the synthetic sets of :mod:`swim.synthetic.squares`).

Pre-trains W on clips, then fine-tunes on episodes twice, from the pre-trained weights and from scratch
(MBRL-Affordance), and reports the loss curves, the steps each needs to reach a reconstruction loss, and
their ratio.

    PYTHONPATH=src python benchmarks/worldmodel_transfer.py --out /tmp/wm_transfer [--set model.image_size=32]
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from swim.config import parse_overrides
from swim.training.metrics import read_metrics
from swim.worldmodel.config import WorldModelJobConfig
from swim.worldmodel.data import ClipSequences, EpisodeSequences
from swim.synthetic.squares import write_clips, write_episodes
from swim.worldmodel.train import train


def steps_to_reach(curve: list[tuple[int, float]], level: float) -> int | None:
    """First step whose trailing 3-point mean loss is <= level."""
    vals = [v for _, v in curve]
    for i, (step, _) in enumerate(curve):
        if np.mean(vals[max(0, i - 2) : i + 1]) <= level:
            return step
    return None


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--clips", type=int, default=400)
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--pretrain-steps", type=int, default=300)
    ap.add_argument("--finetune-steps", type=int, default=150)
    ap.add_argument("--log-every", type=int, default=5)
    ap.add_argument("--set", action="append", default=[])
    args = ap.parse_args()
    os.environ.setdefault("SWIM_PROGRESS", "0")
    out = Path(args.out)
    base = WorldModelJobConfig.preset("quick").with_overrides(parse_overrides(args.set))
    size = base.model.image_size
    clips = write_clips(out / "clips", args.clips, size=size, seed=0) if not (out / "clips").exists() else out / "clips"
    eps = write_episodes(out / "episodes", args.episodes, size=size, seed=1) if not (out / "episodes").exists() else out / "episodes"

    def job(steps: int):  # type: ignore[no-untyped-def]
        return base.with_overrides({"train.iterations": "1", "train.batches_per_iteration": str(steps),
                                    "train.log_every": str(args.log_every), "train.pictures": "true"})

    pretrained = train(job(args.pretrain_steps), ClipSequences(str(clips), size, base.train.clip_depth_range), out / "pretrain")
    robot = EpisodeSequences([str(eps)], size, base.train.seq_len)
    train(job(args.finetune_steps), robot, out / "finetune_pretrained", init=out / "pretrain")
    train(job(args.finetune_steps), robot, out / "finetune_scratch")

    curves = {name: [(m["step"], m["train/loss/image"], m["train/loss/kl"], m["train/kl_raw"]) for m in read_metrics(out / name)]
              for name in ("pretrain", "finetune_pretrained", "finetune_scratch")}
    scratch = [(s, v) for s, v, _, _ in curves["finetune_scratch"]]
    pre = [(s, v) for s, v, _, _ in curves["finetune_pretrained"]]
    final_scratch = float(np.mean([v for _, v in scratch[-3:]]))
    result = {"config": base.to_dict(), "precision": pretrained.precision, "final_scratch_image_loss": final_scratch, "levels": {}}
    first = scratch[0][1]
    for frac in (0.5, 0.25, 0.0):  # levels between the first loss and the scratch run's final loss
        level = final_scratch + frac * (first - final_scratch)
        s_pre, s_scr = steps_to_reach(pre, level), steps_to_reach(scratch, level)
        result["levels"][f"{level:.1f}"] = {"pretrained_steps": s_pre, "scratch_steps": s_scr,
                                             "ratio_scratch_over_pretrained": (s_scr / s_pre) if s_pre and s_scr else None}
    p = curves["pretrain"]
    result["pretrain"] = {"image_first": p[0][1], "image_last": p[-1][1], "kl_raw_first": p[0][3], "kl_raw_last": p[-1][3]}
    (out / "transfer.json").write_text(json.dumps(result, indent=2))

    from swim.eval.report import _pyplot

    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    axes[0].plot([c[0] for c in p], [c[1] for c in p], label="image")
    axes[0].set_title("pre-training on clips: image loss")
    axes[1].plot([c[0] for c in p], [c[3] for c in p], color="C1")
    axes[1].set_title("pre-training: KL (before free nats)")
    for name, label in (("finetune_pretrained", "from pre-trained (SWIM)"), ("finetune_scratch", "from scratch (MBRL-Affordance)")):
        axes[2].plot([c[0] for c in curves[name]], [c[1] for c in curves[name]], label=label)
    axes[2].set_title("fine-tuning on robot episodes: image loss")
    axes[2].legend()
    for ax in axes:
        ax.set_xlabel("step")
    fig.tight_layout()
    fig.savefig(out / "transfer.png", dpi=90)
    print(json.dumps(result["levels"], indent=2), json.dumps(result["pretrain"], indent=2))


if __name__ == "__main__":
    main()
