"""``swim collect``: record robot episodes (``swim.episodes`` format) in a simulated task or on a robot (``--robot``).

Episode ``i`` of a run uses seed ``SEED + i``; episodes are appended one at a time (each written
atomically), so a killed run keeps what it finished and the same command resumes where it stopped,
producing exactly the episodes an uninterrupted run would. Policies come from
:data:`swim.sim.rollout.POLICIES` (``random``, ``oracle``; later stages register more). Episodes run on a robot of
:mod:`swim.hardware` (``--robot sim`` by default: the task's MuJoCo world, as before); ``--dry-run`` plans the first
episode and draws it on the camera image without moving.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from swim.cli.common import print_json
from swim.cli.robot import add_robot_args
from swim.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    import swim.agents.policy  # noqa: F401  (registers `--policy affordance` (G), `pix` (uniform in the crop), `cartesian`)

    p = sub.add_parser("collect", help="record episodes of a policy in a simulated task or on a robot (--robot)")
    p.add_argument("--task", required=True, help="task name (see `swim tasks`); on a real robot, the episodes' task label")
    p.add_argument("--policy", required=True, help="random, oracle, affordance (G), pix (pixels uniform in the task's crop), cartesian (a grasp at the crop's "
                   "centre, then Cartesian deltas only), or any policy registered in swim.sim.rollout.POLICIES")
    p.add_argument(
        "--policy-arg",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="keyword argument for the policy's factory (repeatable), e.g. --policy-arg lift_std=0.05",
    )
    p.add_argument("--affordance", help="trained affordance model G for --policy affordance (= --policy-arg affordance=DIR)")
    p.add_argument("--episodes", type=int, help="total episodes wanted in --out (resumes if some exist); required but with --dry-run")
    p.add_argument("--out", help="episode directory (created; appended to); required but with --dry-run")
    p.add_argument("--seed", type=int, default=0, help="episode i uses seed SEED + i")
    p.add_argument("--image-size", type=int, default=64)
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    add_robot_args(p)
    p.set_defaults(func=run)


def parse_policy_args(items: list[str]) -> dict[str, object]:
    """``["a=1", "b=x"]`` -> ``{"a": 1, "b": "x"}`` (values parsed as JSON when they are JSON)."""
    out: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise UserError(f"--policy-arg {item!r}: expected KEY=VALUE")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def check_resumable(out: Path, task: str, policy: str, seed: int, image_size: int) -> int:
    """Number of episodes already in ``out``; raises ValueError if they come from another run."""
    from swim.data.episodes import EpisodeDataset, episode_paths

    if not episode_paths(out):
        return 0
    ds = EpisodeDataset(out)
    first, last = ds.meta(0), ds.meta(len(ds) - 1)
    expected = {"task": task, "policy": policy, "seed": seed}
    for key, want in expected.items():
        if first.get(key) != want:
            raise UserError(
                f"{out}: its episodes were recorded with {key} = {first.get(key)!r}, this run asks for {want!r}; "
                "use another --out or the same --task/--policy/--seed to resume"
            )
    size = first.get("info", {}).get("image_size")
    if size is not None and size != image_size:
        raise UserError(f"{out}: its episodes have --image-size {size}, this run asks for {image_size}; use another --out")
    if last.get("seed") != seed + len(ds) - 1:
        raise UserError(f"{out}: episode {len(ds) - 1} has seed {last.get('seed')}, expected {seed + len(ds) - 1}; the directory was not written by one run")
    return len(ds)


def run(args: argparse.Namespace) -> int:
    from swim.cli.robot import dry_run, robot_from_args
    from swim.data.episodes import EpisodeDataset, EpisodeWriter
    from swim.data.lock import claim
    from swim.hardware.episode import plan_actions
    from swim.sim.rollout import make_policy
    from swim.sim.tasks.base import get_task

    if not args.dry_run and (args.episodes is None or args.out is None):
        raise UserError("--episodes N and --out DIR are required (only a --dry-run goes without)")
    if args.episodes is not None and args.episodes < 1:
        raise UserError(f"--episodes = {args.episodes}: collect at least one episode")
    if args.robot == "sim":
        get_task(args.task)
    policy_args = parse_policy_args(args.policy_arg)
    if args.affordance:
        if args.policy != "affordance":
            raise UserError("--affordance DIR goes with --policy affordance (and only with it): the trained G to execute")
        policy_args["affordance"] = args.affordance
    if args.policy == "affordance" and "affordance" not in policy_args:
        raise UserError("--policy affordance needs --affordance DIR: the trained G (`swim affordance train --out DIR`)")
    policy = make_policy(args.policy, **policy_args)
    robot = robot_from_args(args, args.task, region=policy.region if getattr(policy, "needs_detector", False) else None)
    if args.dry_run:
        with robot:
            s = dry_run(robot, lambda obs: (plan_actions(robot, policy, args.seed, obs), None), args.seed, args.dry_run)
        if args.json:
            print_json(s)
        else:
            print(f"dry run: {len(s['actions'])} actions planned, drawn in {s['dry_run']}; nothing moved")
        return 0
    out = Path(args.out)
    done = check_resumable(out, args.task, args.policy, args.seed, args.image_size)
    with claim(out, "swim collect"):
        successes = _record(args, robot, policy, EpisodeWriter(out), done)
    summary = {"out": str(out), "task": args.task, "policy": args.policy, "new": args.episodes - done if done < args.episodes else 0,
               "new_successes": successes, **EpisodeDataset(out).outcomes()}
    if args.json:
        print_json(summary)
    else:
        print(f"{out}: {summary['episodes']} episodes ({summary['new']} new, {successes} of them successful; "
              f"{summary['successes']} successful in all)")
    return 0


def _record(args: argparse.Namespace, robot, policy, writer, done: int) -> int:  # type: ignore[no-untyped-def]
    """Record episodes ``done .. args.episodes - 1`` on ``robot`` with ``writer``; returns how many succeeded."""
    from swim.cli.robot import wait_for_scene
    from swim.hardware.episode import record_episode
    from swim.progress import progress_bar

    successes = 0
    if done < args.episodes:
        with robot, progress_bar() as bar:
            job = bar.add_task(f"{args.task}/{args.policy}", total=args.episodes, completed=done, status="")
            for i in range(done, args.episodes):
                wait_for_scene(robot, i)
                ep = record_episode(robot, policy, args.seed + i, args.task)
                writer.append(ep)
                successes += ep.success
                bar.update(job, advance=1, status=f"success {successes}/{i + 1 - done}")
    return successes
