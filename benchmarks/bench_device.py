"""The device check: a preset's G and W training steps and one plan of its size, timed on one device.

    PYTHONPATH=src:benchmarks python benchmarks/bench_device.py [--device auto|cpu|cuda] [--preset paper]
        [--reps 3] [--parts g,w,plan] [--json out.json]

What it times, each the best of ``--reps`` after a warm-up (CUDA synchronised around each), at ``auto``
precision resolved for the device (bf16 where it is supported, as the defaults run):

* G's training step as ``swim.affordance.train`` takes it (``AffordanceConfig.preset``'s model at its image size,
  a batch of its ``train.batch_size``, autocast forward, the losses, backward, clipping, AdamW);
* W's training step as ``swim.worldmodel.train`` takes it (``WorldModelConfig`` and ``TrainConfig`` presets:
  for ``paper`` the NVAE pair at 128 px, batch 80 of 10 frames; forward with posterior noise, backward,
  clipping, fused Adam), through ``bench_worldmodel.trainer``;
* one CEM plan as the SWIM agent makes it: ``GoalObjective.from_images`` through ``WorldModelView`` (W on the
  device) and ``swim.planning.plan`` with ``PlanningConfig.preset``'s population and iterations, the proposals
  on the CPU as the agent keeps them.

Random weights and random images: the times do not depend on training. ``--preset debug`` runs in seconds on a
CPU (the test of this script does that). Peak memory per part: CUDA's allocator's peak on a GPU, the process's
resident peak over the part on a CPU (``swim.machine.PeakMemory``). On a CPU the ``paper`` W step at its batch of 80 x 10 frames needs more
than 24 GiB (killed for memory on a 24 GiB machine); ``--w-batch 8`` times a tenth of it.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from bench_planning import proposals
from bench_worldmodel import train_batch, trainer
from swim import actions as A, machine
from swim.affordance import AffordanceConfig, AffordanceModel
from swim.affordance.losses import losses
from swim.affordance.train import make_optimizer
from swim.agents.view import WorldModelView
from swim.nn import precision as P
from swim.planning import ActionBounds, GoalObjective, PlanningConfig, plan
from swim.training.distributed import resolve_device
from swim.worldmodel.config import TrainConfig, WorldModelConfig
from swim.worldmodel.model import WorldModel

PARTS = ("g", "w", "plan")


def best_seconds(fn: Callable[[], object], reps: int, device: torch.device) -> float:
    """Best wall seconds of ``fn()`` over ``reps`` after one warm-up call, synchronising CUDA around each."""
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    fn()
    best = float("inf")
    for _ in range(reps):
        sync()
        start = time.perf_counter()
        fn()
        sync()
        best = min(best, time.perf_counter() - start)
    return best


def g_step(preset: str, device: torch.device, precision: str) -> tuple[Callable[[], None], dict[str, Any]]:
    """G's training step on a random batch (as ``swim.affordance.train`` steps), and what it was sized by."""
    cfg = AffordanceConfig.preset(preset)
    t, S, B = cfg.train, cfg.model.image_size, cfg.train.batch_size
    model = AffordanceModel(cfg.model).to(device).train()
    opt = make_optimizer(model, t)
    g = torch.Generator().manual_seed(0)
    batch = {"image": torch.rand(B, 3, S, S, generator=g), "grasp": torch.rand(B, 2, generator=g),
             "contacts": torch.rand(B, t.max_contacts, 2, generator=g),
             "contact_mask": torch.ones(B, t.max_contacts, dtype=torch.bool),
             "trajectory": torch.rand(B, cfg.model.num_waypoints, 2, generator=g)}
    batch = {k: v.to(device) for k, v in batch.items()}

    def step() -> None:
        with P.autocast(precision, device):
            enc, traj = model(batch["image"], batch["grasp"])
        terms = losses(enc, traj, batch, t)
        opt.zero_grad(set_to_none=True)
        terms["total"].backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), t.grad_clip)
        opt.step()
    return step, {"image_size": S, "batch": B}


def w_step(preset: str, device: torch.device, precision: str, batch: int = 0) -> tuple[Callable[[], float], dict[str, Any]]:
    """W's training step on a random batch (as ``swim.worldmodel.train`` steps) of ``batch`` sequences (0: the
    preset's), and what it was sized by."""
    cfg, tc = WorldModelConfig.preset(preset), TrainConfig.preset(preset)
    torch.manual_seed(0)
    B = batch or tc.batch_size
    step = trainer(cfg, WorldModel(cfg).state_dict(), precision, train_batch(B, tc.seq_len, cfg.image_size), device=device)
    return step, {"encoder": cfg.encoder, "image_size": cfg.image_size, "batch": [B, tc.seq_len]}


def one_plan(preset: str, device: torch.device, length: int) -> tuple[Callable[[], object], dict[str, Any]]:
    """One CEM plan through a random W on ``device`` (as the SWIM agent plans), and what it was sized by."""
    cfg, pcfg = WorldModelConfig.preset(preset), PlanningConfig.preset(preset)
    torch.manual_seed(0)
    view = WorldModelView(WorldModel(cfg).to(device).eval(), "auto")
    rng = np.random.default_rng(0)
    image, goal = (torch.from_numpy(rng.integers(0, 256, (cfg.image_size, cfg.image_size, 3), dtype=np.uint8))
                   for _ in range(2))
    props = proposals(pcfg.population, length, seed=1)
    bounds = ActionBounds.for_robot(A.FRANKA)

    def run() -> object:
        return plan(GoalObjective.from_images(view, image, goal, pcfg), props, bounds, pcfg)
    return run, {"population": pcfg.population, "iterations": pcfg.iterations, "length": length,
                 "precision": view.choice["resolved"]}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="auto", help="auto (CUDA where present), cpu or cuda[:N]")
    ap.add_argument("--preset", default="paper", choices=("debug", "quick", "paper"))
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--parts", default=",".join(PARTS), help=f"which of {', '.join(PARTS)} to time")
    ap.add_argument("--length", type=int, default=12, help="plan length (actions per proposal)")
    ap.add_argument("--w-batch", type=int, default=0, help="W's sequences per step (default: the preset's; the "
                    "paper's 80 x 10 frames at 128 px need more than 24 GiB on a CPU)")
    ap.add_argument("--json", help="write the results here too")
    args = ap.parse_args(argv)
    parts = [p for p in args.parts.split(",") if p]
    if not parts or set(parts) - set(PARTS):
        raise SystemExit(f"bench_device: --parts {args.parts!r}: choose from {', '.join(PARTS)}")
    device = resolve_device(args.device)
    precision = P.choice("auto", device)
    name = torch.cuda.get_device_name(device) if device.type == "cuda" else machine.cpu_name()
    out: dict[str, Any] = {"device": str(device), "device_name": name, "torch": torch.__version__,
                           "threads": torch.get_num_threads(), "preset": args.preset, "precision": precision,
                           "reps": args.reps, "seconds": {}, "sizes": {}}
    builders = {"g": lambda: g_step(args.preset, device, precision["resolved"]),
                "w": lambda: w_step(args.preset, device, precision["resolved"], args.w_batch),
                "plan": lambda: one_plan(args.preset, device, args.length)}
    for part in parts:
        with machine.PeakMemory(device) as memory:  # CUDA's allocator's peak, or the process's resident peak
            fn, sizes = builders[part]()
            out["seconds"][part] = best_seconds(fn, args.reps, device)
        out["sizes"][part] = sizes
        out.setdefault("peak_memory_gib", {})[part] = memory.peak / 2**30
    print(f"{name} ({out['device']}), torch {out['torch']}, precision {precision['resolved']} ({precision['reason']}), "
          f"preset {args.preset}, best of {args.reps}")
    labels = {"g": "G training step", "w": "W training step", "plan": "one plan"}
    for part, seconds in out["seconds"].items():
        print(f"  {labels[part]}: {seconds:.3f} s, peak {out['peak_memory_gib'][part]:.2f} GiB  {json.dumps(out['sizes'][part])}")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
