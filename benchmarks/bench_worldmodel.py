"""Speed of W on this machine: training throughput and MFU (64x64, batch 16 x 10), and the planner's
inner loop (imagine 2000 sequences x 12 steps from one state) against GEMM ceilings measured in the
same run, in float32 and bfloat16, with the accuracy cost of bf16 (features, rewards, top-200 elites).

    PYTHONPATH=src python benchmarks/bench_worldmodel.py [--reps 5] [--json out.json]

The machine is shared: compare the ratios within one run, not absolute figures across runs.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from typing import Callable

import torch
import torch.nn.functional as F
from torch.utils.flop_counter import FlopCounterMode

from swim.worldmodel.config import TrainConfig, WorldModelConfig
from swim.worldmodel.model import WorldModel
from swim.worldmodel.rssm import RSSMState


WALL: dict[int, float] = {}


def timeit(fn: Callable[[], object], reps: int, warmup: int = 1) -> float:
    """Seconds per call of ``fn``: the best over ``reps`` of this process's CPU time divided by the
    thread count (on a machine shared with other jobs, wall time measures their load more than this
    code; CPU time counts only the cycles this process got). The median wall time goes to WALL."""
    for _ in range(warmup):
        fn()
    cpu, wall = [], []
    for _ in range(reps):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t)
        cpu.append((time.process_time() - c) / torch.get_num_threads())
    WALL[id(fn)] = statistics.median(wall)
    return min(cpu)


def flops(fn: Callable[[], object]) -> int:
    with FlopCounterMode(display=False) as counter:
        fn()
    return int(counter.get_total_flops())


def gemm_ceiling(dtype: torch.dtype, reps: int, n: int = 2048) -> float:
    """GFLOP/s of an n x n x n matmul (and of the RSSM's GRU GEMM shape), the better of the two."""
    best = 0.0
    for m, k, nn in ((n, n, n), (2000, 1200, 1800)):
        a, b = torch.randn(m, k, dtype=dtype), torch.randn(k, nn, dtype=dtype)
        t = timeit(lambda: a @ b, reps, warmup=2)
        best = max(best, 2 * m * k * nn / t / 1e9)
    return best


def naive_imagine(model: WorldModel, state: RSSMState, acts: torch.Tensor) -> torch.Tensor:
    """The straightforward rollout (module calls per step, autograd on, float32): the in-run baseline."""
    N, H, _ = acts.shape
    s = state.map(lambda x: x.reshape(1, -1).expand(N, -1))
    a = model.normalise_actions(acts)
    out = []
    for t in range(H):
        s = model.rssm.prior_step(s, model.rssm.in_action(a[:, t]))
        out.append(s.feature)
    return torch.stack(out, 1)


def objective(model: WorldModel, feats: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
    """The planner's score of each sequence: summed cosine to the goal feature plus the reward head."""
    return (F.cosine_similarity(feats, goal, dim=-1) + model.reward(feats)).sum(-1)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--proposals", type=int, default=2000)
    ap.add_argument("--horizon", type=int, default=12)
    ap.add_argument("--threads", type=int, default=0, help="torch threads (default: torch's choice)")
    ap.add_argument("--json", help="write the results here too")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    out: dict[str, object] = {"threads": torch.get_num_threads(),
                              "note": "shared machine: seconds are CPU seconds per thread; compare ratios within this run"}

    ceil32, ceil16 = gemm_ceiling(torch.float32, args.reps), gemm_ceiling(torch.bfloat16, args.reps)
    out["gemm_gflops"] = {"float32": ceil32, "bfloat16": ceil16}

    cfg = WorldModelConfig()  # the paper's RSSM (600 + 50, hidden 600) with the 64x64 conv pair
    model = WorldModel(cfg).eval()
    images = torch.randint(0, 256, (1, 1, 3, 64, 64), dtype=torch.uint8)
    start = model.observe(images, torch.zeros(1, 0, 9))[0, 0]
    goal = model.features(torch.randint(0, 256, (1, 3, 64, 64), dtype=torch.uint8))[0]
    acts = torch.rand(args.proposals, args.horizon, 9)

    # --- the planner's inner loop ---
    roll_flops = flops(lambda: model.imagine(start, acts, precision="float32"))
    t_naive = timeit(lambda: naive_imagine(model, start, acts), args.reps)
    t32 = timeit(lambda: model.imagine(start, acts, precision="float32"), args.reps)
    t16 = timeit(lambda: model.imagine(start, acts, precision="bfloat16"), args.reps)
    f32 = model.imagine(start, acts, precision="float32")
    f16 = model.imagine(start, acts, precision="bfloat16")
    r32, r16 = model.reward(f32), model.reward(f16)
    s32, s16 = objective(model, f32, goal), objective(model, f16, goal)
    k = min(200, args.proposals)
    elite32, elite16 = set(s32.topk(k).indices.tolist()), set(s16.topk(k).indices.tolist())
    out["rollout"] = {
        "shape": [args.proposals, args.horizon], "gflop": roll_flops / 1e9,
        "seconds": {"naive_float32": t_naive, "float32": t32, "bfloat16": t16},
        "gflops_per_s": {"float32": roll_flops / t32 / 1e9, "bfloat16": roll_flops / t16 / 1e9},
        "fraction_of_ceiling": {"float32": roll_flops / t32 / 1e9 / ceil32, "bfloat16": roll_flops / t16 / 1e9 / ceil16},
        "speedup_vs_naive": {"float32": t_naive / t32, "bfloat16": t_naive / t16},
        "speedup_vs_dreamerv3_torch_0.59s": {"float32": 0.59 / t32, "bfloat16": 0.59 / t16},
        "bf16_accuracy": {
            "feature_rel_err": float((f16 - f32).norm() / f32.norm()),
            "feature_max_abs_err": float((f16 - f32).abs().max()),
            "reward_max_abs_err": float((r16 - r32).abs().max()),
            "reward_std": float(r32.std()),
            "objective_spearman_proxy": float(torch.corrcoef(torch.stack([s32.argsort().argsort().float(),
                                                                           s16.argsort().argsort().float()]))[0, 1]),
            f"top{k}_elite_overlap": len(elite32 & elite16) / k,
            "best_plan_same": int(s32.argmax()) == int(s16.argmax()),
        },
    }

    # --- training step, batch 16 x 10 at 64x64 ---
    train_model = WorldModel(cfg)
    opt = torch.optim.Adam(train_model.parameters(), lr=3e-4, eps=1e-5)
    B, T = 16, 10
    batch = {"images": torch.randint(0, 256, (B, T, 3, 64, 64), dtype=torch.uint8),
             "actions": torch.rand(B, T - 1, 9), "mask": torch.ones(B, T, dtype=torch.bool),
             "reward": torch.rand(B, T), "reward_mask": torch.ones(B, T, dtype=torch.bool)}
    noise = train_model.rssm.draw_noise((B, T))
    results = {}
    for precision in ("float32", "bfloat16"):
        tc = TrainConfig(precision=precision)

        def step() -> None:
            loss, _ = train_model(batch, noise, tc)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(train_model.parameters(), 100.0)
            opt.step()

        step_flops = flops(step)
        t = timeit(step, args.reps)
        ceil = ceil32 if precision == "float32" else ceil16
        results[precision] = {"seconds": t, "sequences_per_s": B / t, "gflop": step_flops / 1e9,
                              "gflops_per_s": step_flops / t / 1e9, "mfu": step_flops / t / 1e9 / ceil,
                              "speedup_vs_dreamerv3_torch_0.57s": 0.57 / t}
    out["train_step"] = {"batch": [B, T], "image": 64, **results}
    print(json.dumps(out, indent=2))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
