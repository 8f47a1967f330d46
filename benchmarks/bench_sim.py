"""Simulation speed: wall time of one episode per task at 64x64 and 128x128 RGB-D.

Episodes are 14 steps (4 mode-0 + 10 mode-1 random actions, the longest the paper's collection
makes; one RGB-D observation per action plus the first) and the task's oracle episode. Reported:
median wall seconds per episode, median CPU seconds of this process (software-GL threads included:
on a shared machine the CPU time is what an unloaded one would take, roughly), and the wall time
spent rendering (one render pass per observation).

    PYTHONPATH=src MUJOCO_GL=egl python benchmarks/bench_sim.py [--tasks all] [--episodes 5] [--json]

The machine is shared: compare numbers from one run (ratios), not across runs.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import swim.sim  # noqa: F401  (MUJOCO_GL before mujoco)

from swim.hardware.episode import record_episode
from swim.hardware.sim import SimRobot
from swim.sim.rollout import OraclePolicy, RandomPolicy
from swim.sim.tasks.base import task_names


def time_episodes(robot: SimRobot, policy, seeds: list[int]) -> tuple[float, float, float, int]:
    """(median wall s/episode, median CPU s/episode (this process, GL threads included), median wall
    s rendering/episode, steps of the last episode)."""
    world = robot.env.world
    render = world.renderer.render
    spent = [0.0]

    def timed(*a, **k):
        t = time.perf_counter()
        out = render(*a, **k)
        spent[0] += time.perf_counter() - t
        return out

    world.renderer.render = timed  # type: ignore[method-assign]
    totals, cpus, renders, steps = [], [], [], 0
    try:
        for seed in seeds:
            spent[0] = 0.0
            t, c = time.perf_counter(), time.process_time()
            ep = record_episode(robot, policy, seed)
            totals.append(time.perf_counter() - t)
            cpus.append(time.process_time() - c)
            renders.append(spent[0])
            steps = ep.length
    finally:
        world.renderer.render = render  # type: ignore[method-assign]
    return statistics.median(totals), statistics.median(cpus), statistics.median(renders), steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", default="all")
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--sizes", default="64,128")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    tasks = task_names() if args.tasks == "all" else args.tasks.split(",")
    sizes = [int(s) for s in args.sizes.split(",")]
    rows = []
    for task in tasks:
        for size in sizes:
            with SimRobot(task, image_size=size) as robot:
                record_episode(robot, OraclePolicy(), 999)  # warm-up: GL context, caches
                seeds = list(range(args.episodes))
                r_total, r_cpu, r_render, r_steps = time_episodes(robot, RandomPolicy(n_affordance=4, n_cartesian=10), seeds)
                o_total, o_cpu, o_render, o_steps = time_episodes(robot, OraclePolicy(), seeds)
            rows.append(
                {
                    "task": task,
                    "image_size": size,
                    "random14_s": r_total,
                    "random14_cpu_s": r_cpu,
                    "random14_render_s": r_render,
                    "random_steps": r_steps,
                    "oracle_s": o_total,
                    "oracle_cpu_s": o_cpu,
                    "oracle_render_s": o_render,
                    "oracle_steps": o_steps,
                }
            )
            if not args.json:
                print(
                    f"{task:<11} {size:>3}px  14-step random {r_total:.3f} s wall, {r_cpu:.3f} s CPU (render {r_render:.3f} wall)   "
                    f"oracle {o_steps:>2} steps {o_total:.3f} s wall, {o_cpu:.3f} s CPU (render {o_render:.3f})",
                    flush=True,
                )
    if args.json:
        print(json.dumps({"rows": rows, "load_average": os.getloadavg(), "cpus": os.cpu_count()}, indent=2))
    else:
        print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs (a shared machine inflates these times)")


if __name__ == "__main__":
    main()
