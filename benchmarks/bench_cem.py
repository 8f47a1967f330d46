"""One CEM plan through the REAL world model (swim.worldmodel.WorldModel) as SWIM deploys it.

2000 proposals (the paper's M = 1400 + N = 600), 3 iterations, the task's plan length (10), the goal
objective cos(f_W(I_g), f_t) - head(f_t) through :class:`swim.agents.view.WorldModelView`, at the
``quick`` and ``paper`` RSSM sizes (deter 200 / 600, stoch 30 / 50; random weights: neither the timing
nor the float32/bf16 agreement depends on training). Reports seconds per plan in float32 and bf16, the
FLOPs of the rollouts and reward head, the fraction of the GEMM ceiling measured in the same run, and
whether the bf16 plan matches the float32 plan. GEMM ceilings and the proposal generator are those of
``benchmarks/bench_planning.py`` (imported, not copied).

    PYTHONPATH=src python benchmarks/bench_cem.py [--repeats 3] [--sizes quick,paper] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_planning import gemm_ceiling, proposals  # noqa: E402

from swim import actions as A  # noqa: E402
from swim.agents.view import WorldModelView  # noqa: E402
from swim.planning import ActionBounds, GoalObjective, PlanningConfig, plan  # noqa: E402
from swim.nn.memory import retain_freed_memory  # noqa: E402
from swim.nn.precision import choice  # noqa: E402
from swim.worldmodel import WorldModel, WorldModelConfig  # noqa: E402


def step_flops(model: WorldModel) -> int:
    """FLOPs (2 per multiply-add) of one imagined step of one sequence plus its reward head, from the weights
    :meth:`WorldModel.imagine` multiplies (so they follow the config)."""
    r = model.rssm
    mats = [m.weight for m in (r.in_action, r.in_stoch, r.gru.linear, r.prior_hidden, r.prior_out)]
    mats += [m.weight for m in model.reward_head if isinstance(m, torch.nn.Linear)]
    return 2 * sum(int(w.shape[0] * w.shape[1]) for w in mats)


def bench(size: str, length: int, repeats: int, threads: int) -> dict:
    torch.manual_seed(0)
    model = WorldModel(WorldModelConfig.preset(size)).eval()
    cfg = PlanningConfig.preset("paper")
    props = proposals(cfg.population, length, seed=1)
    bounds = ActionBounds.for_robot(A.FRANKA)
    obs = torch.randint(0, 255, (1, 1, 64, 64, 3), dtype=torch.uint8)
    goal_img = torch.randint(0, 255, (1, 64, 64, 3), dtype=torch.uint8)
    flops = cfg.iterations * cfg.population * length * step_flops(model)
    out, plans, objectives = {"gflop_per_plan": flops / 1e9}, {}, {}
    for precision in ("float32", "bf16"):
        view = WorldModelView(model, precision, compile=cfg.compile)
        with torch.inference_mode():
            state = view.observe(obs, torch.zeros(1, 0, A.DIM))
            goal = view.features(goal_img)[0]
        objective = GoalObjective(view, state, goal)
        c = cfg.with_overrides({"precision": precision, "threads": str(threads)})
        t0 = time.perf_counter()
        plan(objective, props, bounds, c)  # warm-up; compiles the rollout step for this population (or loads it)
        out.setdefault("first_plan_s", {})[precision] = time.perf_counter() - t0
        times, cpu = [], []
        for _ in range(repeats):
            c0 = time.process_time()
            res = plan(objective, props, bounds, c)
            times.append(res.seconds)
            cpu.append((time.process_time() - c0) / max(1, c.threads or torch.get_num_threads()))
        best = min(times)
        from swim.planning.cem import torch_threads

        with torch_threads(threads):
            wall_ceiling, cpu_ceiling = gemm_ceiling(torch.float32 if precision == "float32" else torch.bfloat16)
        out[precision] = {"seconds_per_plan": best, "seconds_all": times, "cpu_seconds_per_thread": min(cpu),
                          "fraction_of_cpu_ceiling": flops / min(cpu) / 1e9 / cpu_ceiling, "gflops_per_s": flops / best / 1e9,
                          "gemm_ceiling_gflops_wall": wall_ceiling, "gemm_ceiling_gflops_cpu": cpu_ceiling,
                          "fraction_of_wall_ceiling": flops / best / 1e9 / wall_ceiling}
        plans[precision], objectives[precision] = res, objective
    exact = objectives["float32"]
    with torch.inference_mode():
        s32 = float(exact(plans["float32"].plan[None])[0])
        s16 = float(exact(plans["bf16"].plan[None])[0])
        first32, first16 = exact(props), objectives["bf16"](props)
    k = cfg.num_elites
    out["bf16_speedup"] = out["float32"]["seconds_per_plan"] / out["bf16"]["seconds_per_plan"]
    out["agreement"] = {
        "same_best_proposal": plans["float32"].origin == plans["bf16"].origin,
        "float32_score_of_float32_plan": s32,
        "float32_score_of_bf16_plan": s16,
        "relative_score_gap": abs(s32 - s16) / max(abs(s32), 1e-9),
        "first_iteration_elite_overlap": len(set(first32.topk(k).indices.tolist()) & set(first16.topk(k).indices.tolist())) / k,
    }
    out["model"] = {"deter": model.cfg.deter, "stoch": model.cfg.stoch, "hidden": model.cfg.hidden,
                    "reward_hidden": model.cfg.reward_hidden}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--length", type=int, default=10, help="plan length (AgentConfig.plan_length; 10)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sizes", default="quick,paper")
    ap.add_argument("--threads", type=int, default=1, help="torch threads while planning (PlanningConfig.threads)")
    ap.add_argument("--json", help="also write the figures here")
    ap.add_argument("--system-malloc", action="store_true",
                    help="keep glibc's default malloc thresholds (swim's commands retain freed memory: swim.nn.memory)")
    args = ap.parse_args()
    retained = False if args.system_malloc else retain_freed_memory()
    report = {"threads": args.threads, "malloc_retains_freed_memory": retained, "auto_precision": choice("auto"), "proposals": 2000, "iterations": 3, "length": args.length,
              "sizes": {s: bench(s, args.length, args.repeats, args.threads) for s in args.sizes.split(",")}}
    print(json.dumps(report, indent=2))
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
