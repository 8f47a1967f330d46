"""``swim deploy``: goal-image trials of SWIM (or a baseline) in a simulated task or on a robot (paper Alg. 2, "Task Deployment").

``--robot sim`` (default) runs the task's MuJoCo world as before; ``--robot fake|franka|stretch`` with ``--camera
replay|realsense`` runs the same planner and executor on :mod:`swim.hardware` (a goal image is then required, and
the operator judges success). ``--dry-run`` plans the first trial, draws proposals and plan on the camera image
and moves nothing."""

from __future__ import annotations

import argparse
import contextlib
from typing import Any

from swim.cli.common import add_config_args, config_from_args, print_json
from swim.cli.robot import add_robot_args


def register(sub: argparse._SubParsersAction) -> None:
    from swim.agents.kinds import AGENTS

    p = sub.add_parser("deploy", help="plan for the task's goal image through W (GMM + G proposals, CEM), execute, score")
    p.add_argument("--task", required=True, help="task name (see `swim tasks`); on a real robot, the R_D episodes' task label")
    p.add_argument("--world-model", help="fine-tuned W (output dir of `swim worldmodel finetune`); not for the bc_* agents")
    p.add_argument("--affordance", help="trained G (output dir of `swim affordance train`) for the N affordance proposals")
    p.add_argument("--episodes", nargs="+", help="robot episode directories R_D (episodes of --task are used)")
    p.add_argument("--agent-dir", metavar="AGENT",
                   help="an agent folder (`swim agent export`, or a run's RUN/agent): W, G, R_D, the detector and the "
                        "config of --task from it, checked against its sha256 manifest, instead of --world-model, "
                        "--affordance, --episodes, --detector and --preset / --config (--set still applies)")
    p.add_argument("--trials", type=int, default=25)
    p.add_argument("--seed", type=int, default=0,
                   help="trial i runs in world seed 100000 + 1000 * SEED + i: the evaluation worlds of every round of "
                        "`swim run --set seed=SEED` (with --practice K: + (K + 1) * TRIALS)")
    p.add_argument("--practice", type=int, default=None,
                   help="the worlds of the practice trials of continual round K of `swim run --set seed=SEED` instead "
                        "(those whose episodes join R_D of round K + 1)")
    p.add_argument("--agent", choices=AGENTS,
                   help="swim (default); the baselines of the paper's Table 1 (swim.agents.kinds): mbrl_* = swim over a W "
                        "fine-tuned without --init (on one task's episodes for *_single), *_pix = grasp and post-grasp pixels "
                        "uniform in the task's crop instead of G, bc_* = filtered BC without a world model")
    p.add_argument("--closed-loop", action="store_true",
                   help="replan from the frames so far after every agent.replan_every executed steps (the quick and medium presets' "
                        "agents with a W do, every 3; the paper plans once)")
    p.add_argument("--goal", help="goal image (PNG/JPEG of the camera's size) for every trial instead of each world's own; "
                   "on a real robot a photo from its camera at any size (centre-cropped and resized as the frames are)")
    p.add_argument("--image-size", type=int, help="camera size of the simulated robot (default 64; an --agent-dir's own)")
    p.add_argument("--features", default="efficientnet_lite0", choices=("efficientnet_lite0", "r3m"),
                   help="goal-distance features of the bc_* agents")
    p.add_argument("--r3m-weights", help="R3M ResNet18 checkpoint file (with --features r3m)")
    p.add_argument("--out", help="also write the trials as episodes here (they can join R_D)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_config_args(p, default_preset="paper")
    add_robot_args(p)
    p.set_defaults(func=_deploy)


def _deploy(args: argparse.Namespace) -> int:
    from swim.agents.deploy import build_agent, run_trials, task_episodes, trial_seed
    from swim.agents.kinds import KINDS
    from swim.agents.swim_agent import AgentConfig
    from swim.cli.robot import ask_success, dry_run, robot_from_args
    from swim.data.episodes import EpisodeWriter
    from swim.data.lock import claim
    from swim.errors import UserError
    from swim.sim.tasks.base import get_task
    from swim.video.frames import read_image

    if args.robot == "sim":
        get_task(args.task)
    elif not args.goal:
        raise UserError(f"--robot {args.robot} needs --goal IMAGE: a real scene has no goal image of its own")
    if args.agent_dir:
        config, episodes = _from_agent_dir(args)
    else:
        if not args.episodes:
            raise UserError("give R_D with --episodes DIR [DIR ...] (or an agent folder with --agent-dir AGENT)")
        config, episodes = config_from_args(AgentConfig, args), task_episodes(args.episodes, args.task)
        args.agent, args.image_size = args.agent or "swim", args.image_size or 64
    features = None
    kind = KINDS[args.agent]
    if not kind.uses_world_model or args.features == "r3m":
        from swim.features import make_backend

        features = make_backend(args.features, args.r3m_weights)
    goal = read_image(args.goal, "--goal") if args.goal else None
    g = None
    if args.affordance and kind.uses_world_model:
        from swim.affordance import load

        g = load(args.affordance)
    agent = build_agent(args.agent, episodes, config, world_model=args.world_model, affordance=g, features=features)
    robot = robot_from_args(args, args.task, region=config.region if getattr(agent, "needs_detector", False) else None,
                            judge=None if args.robot == "sim" else ask_success)
    if args.practice is not None and args.practice < 0:
        raise UserError(f"--practice {args.practice}: rounds count from 0 (the first evaluation's round)")
    seed = trial_seed(args.seed, args.practice, args.trials)
    if goal is not None and args.robot != "sim" and goal.shape[:2] != (robot.image_size, robot.image_size):
        from swim.hardware.camera import fit_image

        goal = fit_image(goal, robot.image_size)  # a photo from the robot's camera, cropped and sized as its frames are
    if args.dry_run:
        if hasattr(agent, "keep_pictures"):
            agent.keep_pictures()

        def plan(obs):
            p = agent.plan(obs, robot.goal_image() if goal is None else goal, robot.robot_spec, seed=seed)
            return p.actions, p.proposals

        with robot:
            s = dry_run(robot, plan, seed, args.dry_run)
        if args.json:
            print_json(s)
        else:
            print(f"dry run: {len(s['actions'])} actions planned, proposals and plan drawn in {s['dry_run']}; nothing moved")
        return 0
    with claim(args.out, "swim deploy") if args.out else contextlib.nullcontext():
        writer = EpisodeWriter(args.out) if args.out else None
        # the preset's closed loop for the agents that replan, as in `swim run`; --closed-loop asks it of any agent
        res = run_trials(agent, args.task, args.trials, seed=seed, image_size=args.image_size,
                         closed_loop=True if args.closed_loop else None, goal=goal,
                         on_trial=(lambda i, ep: writer.append(ep)) if writer is not None else None, robot=robot)
    s = res.summary()
    s["rd_episodes"] = len(episodes)
    s["prepare_seconds"] = agent.prepare_seconds
    s["robot"] = args.robot
    if args.json:
        print_json(s)
    else:
        print(f"task {s['task']} agent {s['agent']}: trials {s['trials']}, success_rate {s['success_rate']:.2f} "
              f"(95% {s['ci95'][0]:.2f}-{s['ci95'][1]:.2f}), plan_seconds_median {s['plan_seconds_median']:.3f}")
    return 0


def _from_agent_dir(args: argparse.Namespace) -> tuple[Any, list[Any]]:
    """The config and R_D of ``--task`` in ``--agent-dir``; points the flags of W, G and the detector at its parts."""
    from swim.agent import load
    from swim.cli.common import parse_overrides
    from swim.errors import UserError

    clash = [f"--{f.replace('_', '-')}" for f in ("world_model", "affordance", "episodes", "detector", "config") if getattr(args, f)]
    if clash:
        raise UserError(f"--agent-dir brings its own W, G, R_D, detector and config: leave out {', '.join(clash)}")
    trained = load(args.agent_dir)
    if args.agent not in (None, trained.kind):
        raise UserError(f"--agent {args.agent}: {args.agent_dir} holds a {trained.kind} agent; leave --agent out")
    if args.image_size not in (None, trained.image_size):
        raise UserError(f"--image-size {args.image_size}: {args.agent_dir}'s W and G were trained at {trained.image_size} px")
    parts = trained.parts(args.task)
    args.agent, args.image_size = trained.kind, trained.image_size
    args.world_model, args.affordance = str(parts.world_model), str(trained.affordance)
    args.detector = str(trained.detector) if trained.detector else None
    return trained.config.with_overrides(parse_overrides(args.set)), trained.episodes(args.task)
