"""``swim affordance train | evaluate | overlay | probe``: the affordance model G."""

from __future__ import annotations

import argparse

import numpy as np

from swim.cli.common import add_config_args, config_from_args, precision_arg, print_json, holding
from swim.errors import UserError, reason


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("affordance", help="the affordance model G: train, evaluate, draw proposals")
    sub = parser.add_subparsers(dest="affordance_command", metavar="ACTION", required=True)

    p = sub.add_parser("train", help="train G on affordance clips (reruns resume; works under torchrun)")
    p.add_argument("--clips", required=True, help="clip directory written by `swim extract`")
    p.add_argument("--out", required=True, help="output directory (checkpoint/, metrics.jsonl, tb/)")
    add_config_args(p)
    p.set_defaults(func=_train)

    p = sub.add_parser("evaluate", help="held-out keypoint and trajectory errors (fractions of the image width)")
    p.add_argument("--model", required=True, help="a trained G (training output or checkpoint directory)")
    p.add_argument("--clips", required=True, help="held-out clip directory")
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--precision", type=precision_arg, default="auto",
                   help="G's autocast: auto (bf16 where it is fast), float32 or bfloat16 (fp32 / bf16 accepted)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.set_defaults(func=_evaluate)

    p = sub.add_parser("overlay", help="draw G's proposals on an image or on a simulated task's view")
    p.add_argument("--model", required=True)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--image", help="RGB image (PNG/JPEG)")
    src.add_argument("--task", help="a simulated task (the robot's view after reset; the box is the probe's crop)")
    p.add_argument("--episode-seed", type=int, default=0, help="reset seed of --task")
    p.add_argument("--crop", type=float, default=0.3, help="with --task: side of the crop around the target (0 = whole image)")
    p.add_argument("--depth", help="optional depth .npy (H, W) metres; default a flat 1 m")
    p.add_argument("--out", required=True, help="output PNG")
    p.add_argument("-n", "--proposals", type=int, default=20)
    p.add_argument("--box", help="crop box u0,v0,u1,v1 (normalised) to restrict proposals to")
    p.add_argument("--robot", default="franka", choices=("franka", "stretch"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.set_defaults(func=_overlay)

    p = sub.add_parser("probe", help="contact rate of G's top proposal vs random pixels in a crop, in a simulated task")
    p.add_argument("--model", required=True)
    p.add_argument("--task", required=True, action="append", help="task name (repeatable; 'all' for the six)")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--crop", type=float, default=0.3, help="side of the crop box around the target (normalised)")
    p.add_argument("--image-size", type=int, default=64)
    p.add_argument("--json", action="store_true")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.set_defaults(func=_probe)


def _train(args: argparse.Namespace) -> int:
    from swim.affordance.config import AffordanceConfig
    from swim.affordance.train import train
    from swim.training import distributed

    config = config_from_args(AffordanceConfig, args)
    try:
        result = train(config, args.clips, args.out)
    finally:
        distributed.shutdown()
    if result.metrics:  # the precision was logged as training began
        print(" ".join(f"{k}={v:.4g}" for k, v in sorted(result.metrics.items())))
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from swim.affordance.evaluate import evaluate
    from swim.affordance.train import load

    model, config = load(args.model)
    result = evaluate(model, args.clips, config, batch_size=args.batch_size, precision=args.precision)
    if args.json:
        print_json(result)
    else:
        for k, v in result.items():
            print(f"{k}: {v:.4f}" if isinstance(v, float) else f"{k}: {v}")
    return 0


def _parse_box(text: str | None) -> tuple[float, float, float, float] | None:
    if not text:
        return None
    try:
        parts = [float(x) for x in text.split(",")]
    except ValueError:
        parts = []
    if len(parts) != 4:
        raise UserError(f"--box {text!r}: expected four numbers u0,v0,u1,v1")
    return tuple(parts)  # type: ignore[return-value]


def _read_depth(path: str, shape: tuple[int, int]) -> np.ndarray:
    """``--depth``: a .npy (H, W) of finite positive metres, the image's size."""
    try:
        depth = np.load(path, allow_pickle=False)
    except Exception as exc:  # missing, not .npy, damaged header, pickled
        raise UserError(f"--depth {path}: not a readable .npy array ({reason(exc)})") from exc
    if not isinstance(depth, np.ndarray) or depth.shape != shape or depth.dtype.kind not in "fiu" \
            or not np.all(np.isfinite(depth)) or np.any(depth <= 0):
        raise UserError(f"--depth {path}: expected finite positive metres of shape {shape} (the image's), "
                        f"got {getattr(depth, 'shape', '?')} {getattr(depth, 'dtype', '')}")
    return depth.astype(np.float32)


@holding(lambda a: a.out, "swim affordance overlay")
def _overlay(args: argparse.Namespace) -> int:
    from swim.actions import spec_for
    from swim.affordance.train import load
    from swim.affordance.overlay import draw_proposals
    from swim.affordance.sample import predict, propose
    from swim.atomic import write_with
    from swim.video.frames import read_image

    model, config = load(args.model)
    box = _parse_box(args.box)
    if args.task:
        from swim.affordance.probe import crop_box
        from swim.sim.env import SwimEnv

        env = SwimEnv(args.task)
        try:
            obs, info = env.reset(seed=args.episode_seed)
        finally:
            env.close()
        rgb, depth = obs["rgb"], obs["depth"]
        if box is None and args.crop > 0:
            box = crop_box(obs, info["privileged"]["target_pos"], args.crop)
        robot = env.robot_spec.name
    else:
        rgb = read_image(args.image, "--image")
        depth = _read_depth(args.depth, rgb.shape[:2]) if args.depth else np.ones(rgb.shape[:2], np.float32)
        robot = args.robot
    rng = np.random.default_rng(args.seed)
    acts = propose(model, rgb, depth, spec_for(robot), args.proposals, rng, config=config.sample, box=box, greedy_first=True)
    picture = draw_proposals(rgb, acts, predict(model, rgb, box=box), box=box)
    write_with(args.out, lambda tmp: picture.save(tmp, format="PNG"))
    print(f"wrote {args.out} ({len(acts)} proposals)")
    return 0


def _probe(args: argparse.Namespace) -> int:
    from swim.affordance.train import load
    from swim.affordance.probe import probe
    from swim.sim.tasks.base import task_names

    tasks = task_names() if "all" in args.task else args.task
    unknown = sorted(set(tasks) - set(task_names()))
    if unknown:
        raise UserError(f"--task {unknown}: unknown; known tasks: {task_names()}")
    model, config = load(args.model)
    per_task = [
        probe(model, config, t, args.episodes, seed=args.seed, crop=args.crop, image_size=args.image_size) for t in tasks
    ]
    result = {
        "episodes": args.episodes,
        "contact_rate_affordance": float(np.mean([r["contact_rate_affordance"] for r in per_task])),
        "contact_rate_random": float(np.mean([r["contact_rate_random"] for r in per_task])),
        "tasks": {r["task"]: {k: v for k, v in r.items() if k != "task"} for r in per_task},
    }
    if args.json:
        print_json(result)
    else:
        for r in per_task:
            print(f"{r['task']}: affordance {r['contact_rate_affordance']:.2f}, random {r['contact_rate_random']:.2f}")
        print(f"mean: affordance {result['contact_rate_affordance']:.2f}, random {result['contact_rate_random']:.2f}")
    return 0
