"""``swim sim oracle`` (the scripted oracles' success through the executor) and ``swim sim render``."""

from __future__ import annotations

import argparse
import io
import time
from pathlib import Path

import numpy as np

from swim.cli.common import holding, print_json
from swim.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sim", help="simulated worlds: run the oracles, render pictures")
    ss = p.add_subparsers(dest="sim_command", metavar="SUBCOMMAND", required=True)
    o = ss.add_parser("oracle", help="run each task's scripted oracle through the executor and report its success rate")
    o.add_argument("--task", required=True, help="a task name (see `swim tasks`), several separated by commas, or 'all'")
    o.add_argument("--episodes", type=int, default=10, help="episodes per task (seeds SEED .. SEED+N-1)")
    o.add_argument("--seed", type=int, default=0)
    o.add_argument("--image-size", type=int, default=64)
    o.add_argument("--json", action="store_true", help="print one JSON object (a list of them for --task all)")
    o.add_argument("--debug", action="store_true", help="show tracebacks")
    o.set_defaults(func=run_oracle)
    r = ss.add_parser("render", help="write the first observation (RGB, depth) and the goal image as PNG")
    r.add_argument("--task", required=True)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--out", required=True, help="directory for rgb.png, depth.png, goal.png")
    r.add_argument("--image-size", type=int, default=128)
    r.add_argument("--debug", action="store_true", help="show tracebacks")
    r.set_defaults(func=run_render)


def resolve_tasks(name: str) -> list[str]:
    from swim.sim.tasks.base import get_task, task_names

    if name == "all":
        return task_names()
    names = [n.strip() for n in name.split(",") if n.strip()]
    for n in names:
        get_task(n)  # raises a ValueError listing the known tasks
    return names


def oracle_stats(task: str, episodes: int, seed: int, image_size: int = 64) -> dict:
    """Run the oracle of ``task`` on seeds ``seed .. seed+episodes-1``; success rate and timing."""
    from swim.hardware.episode import record_episode
    from swim.hardware.sim import SimRobot
    from swim.sim.rollout import OraclePolicy

    if episodes < 1:
        raise UserError(f"--episodes = {episodes}: run at least one episode")
    policy = OraclePolicy()
    successes, failed, seconds = 0, [], 0.0
    with SimRobot(task, image_size=image_size) as robot:
        for i in range(episodes):
            t0 = time.perf_counter()
            ep = record_episode(robot, policy, seed + i)
            seconds += time.perf_counter() - t0
            successes += ep.success
            if not ep.success:
                failed.append(seed + i)
    return {
        "task": task,
        "robot": robot.name,
        "episodes": episodes,
        "seed": seed,
        "successes": successes,
        "success_rate": successes / episodes,
        "failed_seeds": failed,
        "seconds_per_episode": seconds / episodes,
        "image_size": image_size,
    }


def run_oracle(args: argparse.Namespace) -> int:
    results = [oracle_stats(t, args.episodes, args.seed, args.image_size) for t in resolve_tasks(args.task)]
    if args.json:
        print_json(results[0] if len(results) == 1 else results)
    else:
        for r in results:
            print(
                f"{r['task']:<11} {r['robot']:<8} success {r['successes']}/{r['episodes']} = {r['success_rate']:.0%}  "
                f"{r['seconds_per_episode']:.3f} s/episode" + (f"  failed seeds {r['failed_seeds']}" if r["failed_seeds"] else "")
            )
    return 0


def depth_picture(depth: np.ndarray) -> np.ndarray:
    """(H, W) metres -> (H, W) uint8, near bright, scaled between the 1st and 85th percentile
    (so the far room does not flatten the contrast of the workspace)."""
    lo, hi = np.percentile(depth, [1, 85])
    scaled = 1.0 - np.clip((depth - lo) / max(hi - lo, 1e-6), 0.0, 1.0)
    return (scaled * 255).astype(np.uint8)


@holding(lambda a: a.out, "swim sim render", folder=True)
def run_render(args: argparse.Namespace) -> int:
    from PIL import Image

    from swim.atomic import atomic_write_bytes
    from swim.sim.env import SwimEnv, render_goal

    tasks = resolve_tasks(args.task)
    if len(tasks) != 1:
        raise UserError(f"--task {args.task!r}: render takes one task")
    task = tasks[0]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env = SwimEnv(task, image_size=args.image_size)
    try:
        obs, _ = env.reset(seed=args.seed)
    finally:
        env.close()
    goal = render_goal(env.task, args.seed, args.image_size)
    pictures = {"rgb.png": obs["rgb"], "depth.png": depth_picture(obs["depth"]), "goal.png": goal["rgb"]}
    for name, img in pictures.items():
        buf = io.BytesIO()
        Image.fromarray(img).save(buf, format="PNG")
        atomic_write_bytes(out / name, buf.getvalue())
        print(out / name)
    return 0
