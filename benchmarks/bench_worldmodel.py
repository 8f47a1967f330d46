"""Speed of W on this machine: training throughput and MFU (64x64, batch 16 x 10), and the planner's
inner loop (imagine 2000 sequences x 12 steps from one state) against GEMM ceilings measured in the
same run, in float32 and bfloat16, with the accuracy cost of bf16 (features, rewards, top-200 elites).

    PYTHONPATH=src python benchmarks/bench_worldmodel.py [--threads 2] [--reps 5] [--curve-steps 50] [--json out.json]

The machine is shared: compare the ratios within one run, not absolute figures across runs.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import time
from typing import Callable

import torch
import torch.nn.functional as F
from torch.utils.flop_counter import FlopCounterMode

from swim.nn.memory import retain_freed_memory
from swim.nn.precision import choice
from swim.planning.objective import cosine_similarity
from swim.worldmodel.config import TrainConfig, WorldModelConfig
from swim.worldmodel.model import WorldModel
from swim.worldmodel.rssm import RSSMState


def compare(fns: dict[str, Callable[[], object]], reps: int, warmup: int = 1) -> dict[str, dict[str, float]]:
    """Time every function of ``fns`` with their repetitions interleaved (so the others' load drifts over
    all alike): per name, this process's CPU seconds divided by the thread count (best and median; on a
    shared machine they count only the cycles this process got) and the median wall seconds."""
    for fn in fns.values():
        for _ in range(warmup):
            fn()
    cpu: dict[str, list[float]] = {k: [] for k in fns}
    wall: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(reps):
        for k, fn in fns.items():
            t, c = time.perf_counter(), time.process_time()
            fn()
            wall[k].append(time.perf_counter() - t)
            cpu[k].append((time.process_time() - c) / torch.get_num_threads())
    return {k: {"cpu_s": min(cpu[k]), "cpu_s_median": statistics.median(cpu[k]), "wall_s_median": statistics.median(wall[k])}
            for k in fns}


def timeit(fn: Callable[[], object], reps: int, warmup: int = 1) -> float:
    """Best CPU seconds per thread of one function (see :func:`compare`)."""
    return compare({"f": fn}, reps, warmup)["f"]["cpu_s"]


def _linear_pointwise_flops(x_shape, w_shape, *args, **kwargs) -> int:  # type: ignore[no-untyped-def]
    """oneDNN's linear (swim.nn.linear): 2 (rows) (in) (out)."""
    return 2 * math.prod(x_shape[:-1]) * x_shape[-1] * w_shape[0]


def flops(fn: Callable[[], object]) -> int:
    """FLOPs of ``fn()``: torch's counts, and oneDNN's linear (which torch does not count) as a GEMM."""
    mapping = {torch.ops.mkldnn._linear_pointwise: _linear_pointwise_flops}
    with FlopCounterMode(display=False, custom_mapping=mapping) as counter:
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
    return (cosine_similarity(goal, feats) + model.reward(feats, goal)).sum(-1)


def train_batch(B: int, T: int, size: int = 64) -> dict[str, torch.Tensor]:
    """A random batch for W's training step: B sequences of T uint8 frames (size x size), every frame valid
    and labelled with a reward."""
    return {"images": torch.randint(0, 256, (B, T, 3, size, size), dtype=torch.uint8),
            "actions": torch.rand(B, T - 1, 9), "mask": torch.ones(B, T, dtype=torch.bool),
            "reward": torch.rand(B, T), "reward_mask": torch.ones(B, T, dtype=torch.bool),
            "goal": torch.randint(0, 256, (B, 3, size, size), dtype=torch.uint8)}


def trainer(cfg: WorldModelConfig, init: dict[str, torch.Tensor], precision: str,
            data: dict[str, torch.Tensor], device: torch.device | str = "cpu") -> Callable[[], float]:
    """One training step of a fresh W (weights ``init``) on ``data`` as swim's trainer runs it: forward with
    sampled posterior noise, backward, clip at 100, fused Adam, on ``device``. Returns the step, which returns
    the loss. ``data`` is read at each call (update it in place to feed new batches of the same shape)."""
    net = WorldModel(cfg).to(device)
    net.load_state_dict(init)
    opt = torch.optim.Adam(net.parameters(), lr=3e-4, eps=1e-5, fused=True)  # as the trainer
    tc = TrainConfig(precision=precision)
    gen = torch.Generator().manual_seed(1)
    B, T = data["images"].shape[:2]

    def step() -> float:
        batch = {k: v.to(device) for k, v in data.items()}  # as the trainer moves each batch
        loss, metrics = net(batch, net.rssm.draw_noise((B, T), gen).to(device), tc)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 100.0)
        opt.step()
        return float(metrics["loss/total"])
    return step


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--proposals", type=int, default=2000)
    ap.add_argument("--horizon", type=int, default=12)
    ap.add_argument("--threads", type=int, default=0, help="torch threads (default: torch's choice)")
    ap.add_argument("--curve-steps", type=int, default=50, help="training steps per precision for the loss curves (0: none)")
    ap.add_argument("--json", help="write the results here too")
    ap.add_argument("--system-malloc", action="store_true",
                    help="keep glibc's default malloc thresholds (swim's commands retain freed memory: swim.nn.memory)")
    args = ap.parse_args()
    retained = False if args.system_malloc else retain_freed_memory()
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    load0 = os.getloadavg()
    out: dict[str, object] = {"threads": torch.get_num_threads(), "malloc_retains_freed_memory": retained,
                              "auto_precision": choice("auto"),  # which precision swim's default (auto) uses here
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
    compiled = WorldModel(cfg).eval()
    compiled.load_state_dict(model.state_dict())
    compiled.compile_imagine()
    compile_s = {}
    for p in ("float32", "bfloat16"):  # first calls compile (or load inductor's on-disk cache)
        t0 = time.perf_counter()
        compiled.imagine(start, acts, precision=p)
        compile_s[p] = time.perf_counter() - t0
    times = compare({
        "naive_float32": lambda: naive_imagine(model, start, acts),
        "float32": lambda: model.imagine(start, acts, precision="float32"),
        "bfloat16": lambda: model.imagine(start, acts, precision="bfloat16"),
        "compiled_float32": lambda: compiled.imagine(start, acts, precision="float32"),
        "compiled_bfloat16": lambda: compiled.imagine(start, acts, precision="bfloat16"),
    }, args.reps)
    f32 = model.imagine(start, acts, precision="float32")
    r32, s32 = model.reward(f32, goal), objective(model, f32, goal)
    k = min(200, args.proposals)
    elite32 = set(s32.topk(k).indices.tolist())

    def accuracy(f: torch.Tensor) -> dict[str, object]:
        r, s_ = model.reward(f, goal), objective(model, f, goal)
        rank = torch.corrcoef(torch.stack([s32.argsort().argsort().float(), s_.argsort().argsort().float()]))[0, 1]
        return {"feature_rel_err": float((f - f32).norm() / f32.norm()), "feature_max_abs_err": float((f - f32).abs().max()),
                "reward_max_abs_err": float((r - r32).abs().max()), "reward_std": float(r32.std()),
                "objective_rank_corr": float(rank), f"top{k}_elite_overlap": len(elite32 & set(s_.topk(k).indices.tolist())) / k,
                "best_plan_same": int(s32.argmax()) == int(s_.argmax())}

    ceil = {"float32": ceil32, "bfloat16": ceil16}
    out["rollout"] = {
        "shape": [args.proposals, args.horizon], "gflop": roll_flops / 1e9, "times": times,
        "compile_or_cache_load_s": compile_s,
        "gflops_per_s": {k_: roll_flops / v["cpu_s"] / 1e9 for k_, v in times.items()},
        "fraction_of_ceiling": {k_: roll_flops / v["cpu_s"] / 1e9 / ceil["bfloat16" if "bfloat16" in k_ else "float32"]
                                for k_, v in times.items()},
        "gemm_floor_s": {p: roll_flops / 1e9 / c for p, c in ceil.items()},
        "speedup_vs_naive": {k_: times["naive_float32"]["cpu_s"] / v["cpu_s"] for k_, v in times.items()},
        "accuracy_vs_float32": {"bfloat16": accuracy(model.imagine(start, acts, precision="bfloat16")),
                                "compiled_float32": accuracy(compiled.imagine(start, acts, precision="float32")),
                                "compiled_bfloat16": accuracy(compiled.imagine(start, acts, precision="bfloat16"))},
    }

    # --- training step, batch 16 x 10 at 64x64: both precisions on copies of one model, interleaved ---
    B, T = 16, 10
    batch = train_batch(B, T, cfg.image_size)
    init = WorldModel(cfg).state_dict()
    steps = {p: trainer(cfg, init, p, batch) for p in ("float32", "bfloat16")}
    step_flops = flops(steps["float32"])
    ttimes = compare(steps, args.reps)
    results = {}
    for p, v in ttimes.items():
        t = v["cpu_s"]
        ceil_p = ceil32 if p == "float32" else ceil16
        results[p] = {**v, "sequences_per_s": B / t, "gflop": step_flops / 1e9, "gflops_per_s": step_flops / t / 1e9,
                      "mfu": step_flops / t / 1e9 / ceil_p, "mfu_vs_float32_ceiling": step_flops / t / 1e9 / ceil32}
    out["train_step"] = {"batch": [B, T], "image": 64, **results}
    if args.curve_steps:
        # the accuracy cost of bf16 training: loss curves from the same weights on the same data stream
        # (a fixed pool of 4 batches of structured images: random frames cannot be learnt)
        g = torch.Generator().manual_seed(2)
        pool = []
        for _ in range(4):
            base = torch.rand(B, 1, 3, 8, 8, generator=g)
            imgs = F.interpolate(base.flatten(0, 1), size=64, mode="bilinear").unflatten(0, (B, 1)).expand(B, T, 3, 64, 64)
            imgs = (imgs + 0.1 * torch.rand(B, T, 3, 64, 64, generator=g)).clamp(0, 1)
            pool.append({**batch, "images": (imgs * 255).to(torch.uint8)})
        curves = {}
        for p in ("float32", "bfloat16"):
            data = dict(pool[0])
            step = trainer(cfg, init, p, data)
            curve = []
            for i in range(args.curve_steps):
                data.update(pool[i % len(pool)])
                curve.append(step())
            curves[p] = curve
        d = [abs(a_ - b_) / abs(a_) for a_, b_ in zip(curves["float32"], curves["bfloat16"])]
        out["train_curves"] = {"steps": args.curve_steps, "loss_total": curves, "max_rel_diff": max(d),
                               "last10_mean": {p: statistics.mean(c[-10:]) for p, c in curves.items()}}
    out["load_average"] = {"start": load0, "end": os.getloadavg()}
    print(json.dumps(out, indent=2))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
