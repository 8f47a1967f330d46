"""W's optimiser step at a preset's batch, in micro-batches (``train.micro_batch``), as ``swim.worldmodel.train`` takes
it: time per optimiser step and the step's peak resident memory, against one micro-batch's step alone (the peer).

    PYTHONPATH=src python benchmarks/bench_micro_batch.py [--preset paper] [--micro 8] [--reps 2] [--json out.json]

The paper's W (the NVAE pair at 128 px) at its batch of 80 sequences x 10 frames needs more than 24 GiB at once on
a CPU; ten micro-batches of 8 accumulate the same gradient (``tests/test_worldmodel_train.py``). Random weights
and frames with reward labels and goal images, the preset's loss terms: the times do not depend on training. Peak memory is the
process's high-water mark over each step (``swim.machine.PeakMemory``, Linux: the step's own).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from swim import actions as A, machine
from swim.training.distributed import DistInfo
from swim.worldmodel.config import TrainConfig, WorldModelConfig
from swim.worldmodel.data import SequenceItem
from swim.worldmodel.model import WorldModel
from swim.worldmodel.train import _accumulate


def items(n: int, frames: int, size: int, seed: int = 0) -> list[SequenceItem]:
    """``n`` random sequences of ``frames`` frames (size x size) with reward labels and goal images."""
    rng = np.random.default_rng(seed)
    return [SequenceItem(rng.integers(0, 256, (frames, size, size, 3), dtype=np.uint8),
                         rng.random((frames - 1, A.DIM), np.float32), rng.random(frames).astype(np.float32),
                         np.ones(frames, bool), goal=rng.integers(0, 256, (size, size, 3), dtype=np.uint8))
            for _ in range(n)]


def timed_step(model: WorldModel, batch: list[SequenceItem], cfg: TrainConfig, opt: torch.optim.Optimizer,
               reps: int) -> dict[str, float]:
    """Best seconds and the largest peak memory (bytes) of ``reps`` optimiser steps on ``batch`` after a warm-up."""
    info = DistInfo(rank=0, world_size=1, local_rank=0, device=torch.device("cpu"))
    gen = torch.Generator().manual_seed(1)
    noise = [model.rssm.draw_noise((1, len(it.frames)), gen)[0] for it in batch]
    best, peak = float("inf"), 0
    for rep in range(reps + 1):
        with machine.PeakMemory() as memory:
            start = time.perf_counter()
            _accumulate(model, batch, noise, cfg, info, opt)
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            opt.step()
            seconds = time.perf_counter() - start
        if rep:  # the first is the warm-up
            best, peak = min(best, seconds), max(peak, memory.peak)
    return {"seconds": best, "peak_memory_gib": peak / 2**30}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="paper", choices=("debug", "quick", "paper"))
    ap.add_argument("--micro", type=int, default=8, help="sequences a pass")
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    cfg, tc = WorldModelConfig.preset(args.preset), TrainConfig.preset(args.preset)
    tc = tc.with_overrides({"precision": "float32", "micro_batch": str(args.micro)})  # auto is float32 on AVX2 CPUs
    torch.manual_seed(0)
    model = WorldModel(cfg).train()
    opt = torch.optim.Adam(model.parameters(), lr=tc.lr, eps=tc.eps)
    batch = items(tc.batch_size, tc.seq_len, cfg.image_size)
    whole = timed_step(model, batch, tc, opt, args.reps)
    alone = timed_step(model, batch[: args.micro], tc.with_overrides({"micro_batch": "0"}), opt, args.reps)
    passes = -(-tc.batch_size // args.micro)
    out = {"machine": machine.describe(), "preset": args.preset, "encoder": cfg.encoder, "image_size": cfg.image_size,
           "batch": [tc.batch_size, tc.seq_len], "micro_batch": args.micro, "step": whole, "one_micro_batch": alone,
           "overhead": whole["seconds"] / (passes * alone["seconds"])}
    print(json.dumps(out, indent=2))
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return out


if __name__ == "__main__":
    main()
