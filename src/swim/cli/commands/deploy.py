"""``swim deploy``: goal-image trials of SWIM (or a baseline) in a simulated task (paper Alg. 2, "Task Deployment")."""

from __future__ import annotations

import argparse
import contextlib

from swim.cli.common import add_config_args, config_from_args, print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("deploy", help="plan for the task's goal image through W (GMM + G proposals, CEM), execute, score")
    p.add_argument("--task", required=True, help="task name (see `swim tasks`)")
    p.add_argument("--world-model", help="fine-tuned W (output dir of `swim worldmodel finetune`); not for bc_affordance")
    p.add_argument("--affordance", help="trained G (output dir of `swim affordance train`) for the N affordance proposals")
    p.add_argument("--episodes", required=True, nargs="+", help="robot episode directories R_D (episodes of --task are used)")
    p.add_argument("--trials", type=int, default=25)
    p.add_argument("--seed", type=int, default=0, help="trial i runs in world seed 100000 + 1000 * SEED + i")
    p.add_argument("--agent", default="swim", choices=("swim", "mbrl_affordance", "bc_affordance"),
                   help="swim (default); mbrl_affordance = swim over a W fine-tuned without --init; bc_affordance = filtered BC")
    p.add_argument("--closed-loop", action="store_true", help="replan after every executed step (the paper plans once)")
    p.add_argument("--goal", help="goal image (PNG/JPEG of the camera's size) for every trial instead of each world's own")
    p.add_argument("--image-size", type=int, default=64, help="camera size of the simulated robot (default 64)")
    p.add_argument("--features", default="efficientnet_lite0", choices=("efficientnet_lite0", "r3m"),
                   help="goal-distance features of bc_affordance")
    p.add_argument("--r3m-weights", help="R3M ResNet18 checkpoint file (with --features r3m)")
    p.add_argument("--out", help="also write the trials as episodes here (they can join R_D)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_config_args(p, default_preset="paper")
    p.set_defaults(func=_deploy)


def _deploy(args: argparse.Namespace) -> int:
    from swim.agents.deploy import DEPLOY_SEED, build_agent, run_trials, task_episodes
    from swim.agents.swim_agent import AgentConfig
    from swim.data.episodes import EpisodeWriter
    from swim.data.lock import claim
    from swim.sim.tasks.base import get_task
    from swim.video.frames import read_image

    get_task(args.task)
    config = config_from_args(AgentConfig, args)
    if args.closed_loop:
        config = config.with_overrides({"closed_loop": "true"})
    features = None
    if args.agent == "bc_affordance" or args.features == "r3m":
        from swim.features import make_backend

        features = make_backend(args.features, args.r3m_weights)
    goal = read_image(args.goal, "--goal") if args.goal else None
    episodes = task_episodes(args.episodes, args.task)
    g = None
    if args.affordance and args.agent != "bc_affordance":
        from swim.affordance import load

        g = load(args.affordance)
    agent = build_agent(args.agent, episodes, config, world_model=args.world_model, affordance=g, features=features)
    with claim(args.out, "swim deploy") if args.out else contextlib.nullcontext():
        writer = EpisodeWriter(args.out) if args.out else None
        res = run_trials(agent, args.task, args.trials, seed=DEPLOY_SEED + 1000 * args.seed, image_size=args.image_size,
                         closed_loop=config.closed_loop, goal=goal,
                         on_trial=(lambda i, ep: writer.append(ep)) if writer is not None else None)
    s = res.summary()
    s["rd_episodes"] = len(episodes)
    s["prepare_seconds"] = agent.prepare_seconds
    if args.json:
        print_json(s)
    else:
        print(f"task {s['task']} agent {s['agent']}: trials {s['trials']}, success_rate {s['success_rate']:.2f} "
              f"(95% {s['ci95'][0]:.2f}-{s['ci95'][1]:.2f}), plan_seconds_median {s['plan_seconds_median']:.3f}")
    return 0
