"""Speed of G on the CPU: inference per image (encoder + N proposals) and one training step, float32 vs bf16 autocast.

    PYTHONPATH=src python benchmarks/bench_affordance.py [--preset quick] [--batch 32] [--proposals 600] [--repeats 10]

Also reports the accuracy cost of bf16 against float32 on the same inputs: the largest keypoint and
waypoint differences (fractions of the image side). Timings on a shared machine are contaminated by
other load: compare the ratios of one run, not absolute numbers across runs.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from bench_device import best_seconds
from swim import actions
from swim.affordance import AffordanceConfig, AffordanceModel, propose
from swim.affordance.losses import losses
from swim.affordance.model import parameter_count
from swim.nn.precision import autocast, choice
from swim.synthetic.handles import toy_clip

CPU = torch.device("cpu")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="quick", choices=("debug", "quick", "paper"))
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--proposals", type=int, default=600)
    ap.add_argument("--repeats", type=int, default=10)
    args = ap.parse_args()
    cfg = AffordanceConfig.preset(args.preset)
    S = cfg.model.image_size
    torch.manual_seed(0)
    model = AffordanceModel(cfg.model)
    rng = np.random.default_rng(0)
    rgb = toy_clip(rng, "bench", S).frames[0]
    depth = np.ones((S, S), np.float32)
    images = torch.rand(args.batch, 3, S, S)
    batch = {
        "image": images,
        "grasp": torch.rand(args.batch, 2),
        "contacts": torch.rand(args.batch, cfg.train.max_contacts, 2),
        "contact_mask": torch.ones(args.batch, cfg.train.max_contacts, dtype=torch.bool),
        "trajectory": torch.rand(args.batch, cfg.model.num_waypoints, 2),
    }
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    out: dict[str, object] = {
        "preset": args.preset, "image_size": S, "parameters": parameter_count(model), "threads": torch.get_num_threads(),
        "auto_precision": choice("auto"),  # which of the two columns swim's default (auto) uses on this CPU
        "batch": args.batch, "proposals": args.proposals,
    }
    for precision in ("fp32", "bf16"):
        model.eval()

        def infer() -> None:
            propose(model, rgb, depth, actions.FRANKA, args.proposals, np.random.default_rng(1), precision=precision)

        def encode_one() -> None:
            with torch.no_grad(), autocast(precision, "cpu"):
                model.encode(images[:1])

        model.train()

        def step() -> None:
            with autocast(precision, "cpu"):
                enc, traj = model(batch["image"], batch["grasp"])
            terms = losses(enc, traj, batch, cfg.train)
            opt.zero_grad()
            terms["total"].backward()
            opt.step()

        model.eval()
        out[f"{precision}/encode_one_image_ms"] = 1e3 * best_seconds(encode_one, args.repeats, CPU)
        out[f"{precision}/propose_ms"] = 1e3 * best_seconds(infer, args.repeats, CPU)
        model.train()
        out[f"{precision}/train_step_ms"] = 1e3 * best_seconds(step, max(2, args.repeats // 2), CPU)
        out[f"{precision}/train_clips_per_s"] = args.batch / (out[f"{precision}/train_step_ms"] / 1e3)
    model.eval()
    with torch.no_grad():
        e32, t32 = model(images)
        with autocast("bf16", "cpu"):
            e16, t16 = model(images)
    out["bf16_vs_fp32/max_keypoint_diff"] = float((e32.keypoints - e16.keypoints).abs().max())
    out["bf16_vs_fp32/max_waypoint_diff"] = float((t32 - t16.float()).abs().max())
    out["bf16_vs_fp32/best_keypoint_same_frac"] = float((e32.log_weights.argmax(-1) == e16.log_weights.argmax(-1)).float().mean())
    for key in ("encode_one_image_ms", "propose_ms", "train_step_ms"):
        out[f"speedup_bf16/{key}"] = out[f"fp32/{key}"] / out[f"bf16/{key}"]
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
