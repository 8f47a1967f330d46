"""One CEM plan (2000 proposals, 3 iterations, plan length 12) through an RSSM of the paper's sizes.

Reports seconds per plan in float32 and under bf16 autocast, the FLOPs of the three rollouts, the achieved
GFLOP/s as a fraction of GEMM ceilings measured in the same run, and whether the bf16 plan matches the
float32 one (same best proposal, or a near-equal float32 score of the chosen plan; overlap of the first
iteration's elites).

The stand-in world model is a Dreamer RSSM at the paper's sizes: GRU 600 (Dreamer's GRU: one linear map of
[input, h] to three gates), stochastic 50 (Gaussian, the prior mean is used when imagining), an input layer
and a prior MLP of 600, features [deter, stoch] = 650, and a reward head of 2 x 400. Random weights: the
timing and the precision agreement do not depend on training. ``--world-model random`` or
``--world-model DIR`` times the real :class:`swim.worldmodel.WorldModel` instead (once merged), and
``--factory module:function`` any model, returning ``(model, state, goal_features)`` for :class:`GoalObjective`.

    PYTHONPATH=src python benchmarks/bench_planning.py [--repeats 3] [--json out.json]
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import time

import numpy as np
import torch
from torch import Tensor, nn

from swim import actions as A
from swim.nn.precision import autocast, choice
from swim.planning import ActionBounds, GoalObjective, PlanningConfig, plan

DETER, STOCH, HIDDEN, REWARD_HIDDEN = 600, 50, 600, 400


class StandInRSSM(nn.Module):
    """The imagination path of a Dreamer RSSM (paper sizes) behind the planner's world-model verbs.

    Written for speed: linear maps of concatenations are split into sums (no ``cat`` per step), the action
    projection of all steps is one GEMM, and under bf16 autocast the recurrent state is kept in bf16.
    """

    def __init__(self, action_dim: int = A.DIM) -> None:
        super().__init__()
        self.inp_stoch = nn.Linear(STOCH, HIDDEN, bias=False)
        self.inp_action = nn.Linear(action_dim, HIDDEN)
        self.gru_x = nn.Linear(HIDDEN, 3 * DETER)
        self.gru_h = nn.Linear(DETER, 3 * DETER, bias=False)
        self.prior = nn.Sequential(nn.Linear(DETER, HIDDEN), nn.ELU(), nn.Linear(HIDDEN, 2 * STOCH))
        self.head = nn.Sequential(nn.Linear(DETER + STOCH, REWARD_HIDDEN), nn.ELU(),
                                  nn.Linear(REWARD_HIDDEN, REWARD_HIDDEN), nn.ELU(), nn.Linear(REWARD_HIDDEN, 1))

    def observe(self, images: Tensor, actions: Tensor) -> tuple[Tensor, Tensor]:
        g = torch.Generator().manual_seed(int(images.float().sum()) % 1000)
        return torch.randn(1, DETER, generator=g).tanh(), torch.randn(1, STOCH, generator=g)

    def imagine(self, state: tuple[Tensor, Tensor], seqs: Tensor) -> Tensor:
        n, length, _ = seqs.shape
        dtype = torch.get_autocast_dtype("cpu") if torch.is_autocast_enabled("cpu") else torch.float32
        deter, stoch = (s.to(dtype).expand(n, -1) for s in state)
        act = self.inp_action(seqs)  # (n, L, HIDDEN), all steps at once
        out = torch.empty(n, length, DETER + STOCH, dtype=dtype)
        for t in range(length):
            x = nn.functional.elu(self.inp_stoch(stoch) + act[:, t])
            reset, cand, update = (self.gru_x(x) + self.gru_h(deter)).chunk(3, -1)
            reset, update = torch.sigmoid(reset), torch.sigmoid(update - 1.0)
            deter = update * torch.tanh(reset * cand) + (1 - update) * deter
            stoch = self.prior(deter)[:, :STOCH]  # the prior mean
            out[:, t, :DETER], out[:, t, DETER:] = deter, stoch
        return out

    def features(self, images: Tensor) -> Tensor:
        deter, stoch = self.observe(images[:, None], torch.zeros(images.shape[0], 0, A.DIM))
        return torch.cat([deter, stoch], -1)

    def reward(self, features: Tensor) -> Tensor:
        return self.head(features)[..., 0]


def step_flops(deter: int = DETER, stoch: int = STOCH, hidden: int = HIDDEN, reward_hidden: int = REWARD_HIDDEN,
               action_dim: int = A.DIM) -> int:
    """Multiply-add FLOPs (2 per MAC) of one imagined step of one sequence, reward head included."""
    macs = (stoch + action_dim) * hidden + (hidden + deter) * 3 * deter + deter * hidden + hidden * 2 * stoch
    macs += (deter + stoch) * reward_hidden + reward_hidden * reward_hidden + reward_hidden
    return 2 * macs


def gemm_ceiling(dtype: torch.dtype, m: int = 2000, k: int = 1200, n: int = 1800, repeats: int = 20) -> tuple[float, float]:
    """Best GFLOP/s of an (m, k) @ (k, n) GEMM (the GRU's gate GEMM at 2000 sequences): by wall time, and by
    CPU time per thread (what idle cores would give; the machine is shared)."""
    a, b = torch.randn(m, k).to(dtype), torch.randn(k, n).to(dtype)
    for _ in range(3):
        a @ b
    wall = cpu = float("inf")
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        a @ b
        wall, cpu = min(wall, time.perf_counter() - t), min(cpu, time.process_time() - c)
    flop = 2 * m * k * n
    return flop / wall / 1e9, flop / max(cpu / torch.get_num_threads(), 1e-9) / 1e9


def proposals(n: int, length: int, seed: int) -> Tensor:
    """Valid hybrid sequences like the paper's: 3-4 affordance actions, then Cartesian ones."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        k = 3 + i % 2
        aff = A.affordance(rng.uniform(0, 1, (k, 2)), rng.uniform(0.3, 1.2, k), A.sample_rotation(rng, k, A.FRANKA))
        out.append(np.concatenate([aff, A.sample_cartesian(rng, length - k)]))
    return torch.from_numpy(np.stack(out))


class InPrecision:
    """``model``'s rollouts and reward head under ``precision``'s autocast: what :class:`swim.agents.view.WorldModelView`
    does for a W, for any model with the two verbs (the stand-in, a factory's)."""

    def __init__(self, model, precision: str) -> None:
        self.model, self.precision = model, precision

    def imagine(self, state, action_seqs: Tensor) -> Tensor:
        with autocast(self.precision):
            return self.model.imagine(state, action_seqs)

    def reward(self, features: Tensor, goal: Tensor) -> Tensor:
        with autocast(self.precision):
            return self.model.reward(features, goal)


def build(args: argparse.Namespace):
    """(model, start state, goal features, FLOPs per imagined step) of the model to time."""
    if args.factory:
        module, _, fn = args.factory.partition(":")
        model, state, goal = getattr(importlib.import_module(module), fn)()
        return model, state, goal, step_flops()
    torch.manual_seed(0)
    if args.world_model == "standin":
        model, flops, size = StandInRSSM().eval(), step_flops(), 64
    else:  # the real world model (swim.worldmodel, merged from its branch): random weights or a trained one
        from swim.worldmodel import WorldModel, WorldModelConfig, load

        model = WorldModel(WorldModelConfig()).eval() if args.world_model == "random" else load(args.world_model)[0]
        c = model.cfg
        flops, size = step_flops(c.deter, c.stoch, c.hidden, c.reward_hidden), c.image_size
    img = torch.zeros(1, 1, 3, size, size, dtype=torch.uint8)  # channels-first, as the world model takes them
    state = model.observe(img, torch.zeros(1, 0, A.DIM))
    goal = model.features(torch.full((1, 3, size, size), 7, dtype=torch.uint8))[0]
    return model, state, goal, flops


def run(args: argparse.Namespace, threads: int) -> dict:
    """All figures at one intra-op thread count."""
    torch.set_num_threads(threads)
    cfg = PlanningConfig.preset("paper")
    model, state, goal, per_step = build(args)
    props = proposals(cfg.population, args.length, seed=1)
    bounds = ActionBounds.for_robot(A.FRANKA)
    measured = {"float32": gemm_ceiling(torch.float32), "bf16": gemm_ceiling(torch.bfloat16)}
    ceilings = {p: wall for p, (wall, _) in measured.items()}
    cpu_ceilings = {p: cpu for p, (_, cpu) in measured.items()}
    flops = cfg.iterations * cfg.population * args.length * per_step

    def objective(precision: str) -> GoalObjective:
        return GoalObjective(InPrecision(model, precision), state, goal, aggregate=cfg.aggregate,
                             reward_head_weight=cfg.reward_head_weight)

    # the planner's own cost: CEM with an objective that costs nothing (wall and CPU seconds)
    overhead, overhead_cpu = float("inf"), float("inf")
    for _ in range(args.repeats):
        c0 = time.process_time()
        overhead = min(overhead, plan(lambda s: -(s ** 2).sum(dim=(1, 2)), props, bounds, cfg).seconds)
        overhead_cpu = min(overhead_cpu, time.process_time() - c0)
    results, figures = {}, {}
    for precision in ("float32", "bf16"):
        small = cfg.with_overrides({"gmm_proposals": "140", "affordance_proposals": "60"})
        plan(objective(precision), props[:200], bounds, small)  # warm-up
        times, cpu = [], []
        for _ in range(args.repeats):
            c0 = time.process_time()
            res = plan(objective(precision), props, bounds, cfg)
            cpu.append(time.process_time() - c0)
            times.append(res.seconds)
        results[precision] = res
        best = min(times)
        figures[precision] = {
            "seconds_per_plan": best,
            "seconds_all": times,
            # CPU seconds of this process per plan: on a shared machine, wall time includes waiting for the
            # cores; CPU time / threads estimates the wall time on idle cores
            "cpu_seconds_per_plan": min(cpu),
            "cpu_seconds_per_thread": min(cpu) / threads,
            "gflops_per_s": flops / best / 1e9,
            "fraction_of_own_ceiling": flops / best / 1e9 / ceilings[precision],
            "fraction_of_own_ceiling_cpu_time": flops / (min(cpu) / threads) / 1e9 / cpu_ceilings[precision],
            "iteration_best_scores": res.best_per_iteration,
        }
    f32 = objective("float32")
    with torch.inference_mode():
        s32 = f32(results["float32"].plan[None])[0].item()
        s16 = f32(results["bf16"].plan[None])[0].item()
        first = f32(props)
        first16 = objective("bf16")(props)
    k = cfg.num_elites
    top32, top16 = set(first.topk(k).indices.tolist()), set(first16.topk(k).indices.tolist())
    return {
        "threads": threads,
        "gflop_per_plan": flops / 1e9,
        "gemm_ceiling_gflops": ceilings,
        "gemm_ceiling_gflops_cpu_time": cpu_ceilings,
        "planner_overhead_seconds": overhead,
        "planner_overhead_cpu_seconds": overhead_cpu,
        "load_average_1min": os.getloadavg()[0],
        "precision": figures,
        "bf16_speedup": figures["float32"]["seconds_per_plan"] / figures["bf16"]["seconds_per_plan"],
        "agreement": {
            "same_best_proposal": results["float32"].origin == results["bf16"].origin,
            "float32_score_of_float32_plan": s32,
            "float32_score_of_bf16_plan": s16,
            "relative_score_gap": abs(s32 - s16) / max(abs(s32), 1e-9),
            "first_iteration_elite_overlap": len(top32 & top16) / k,
            "first_iteration_same_best": int(first.argmax()) == int(first16.argmax()),
            "max_abs_score_error_bf16_first_iteration": float((first16 - first).abs().max()),
        },
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--length", type=int, default=12)
    parser.add_argument("--repeats", type=int, default=2, help="plans timed per precision (the best is reported)")
    parser.add_argument("--threads", default=str(torch.get_num_threads()), help="comma-separated intra-op thread counts, e.g. 1,2")
    parser.add_argument("--world-model", default="standin",
                        help="standin (default), random (swim.worldmodel.WorldModel, default config, random weights) "
                             "or a trained model directory (swim.worldmodel.load)")
    parser.add_argument("--factory", help="module:function returning (model, state, goal_features)")
    parser.add_argument("--json", help="also write the figures here")
    args = parser.parse_args()
    cfg = PlanningConfig.preset("paper")
    report = {
        "plan": {"proposals": cfg.population, "iterations": cfg.iterations, "length": args.length, "elites": cfg.num_elites},
        "world_model": args.factory or args.world_model,
        "auto_precision": choice("auto"),  # which of the two precisions swim's default (auto) plans in on this CPU
        "runs": [run(args, int(t)) for t in args.threads.split(",")],
    }
    print(json.dumps(report, indent=2))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2)


if __name__ == "__main__":
    main()
