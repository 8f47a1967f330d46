"""``swim affordance train | evaluate | overlay``: the affordance model G."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from swim.cli.common import add_config_args, config_from_args, print_json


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
    p.add_argument("--precision", choices=("fp32", "bf16"), default="fp32")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.set_defaults(func=_evaluate)

    p = sub.add_parser("overlay", help="draw G's proposals on an image")
    p.add_argument("--model", required=True)
    p.add_argument("--image", required=True, help="RGB image (PNG/JPEG)")
    p.add_argument("--depth", help="optional depth .npy (H, W) metres; default a flat 1 m")
    p.add_argument("--out", required=True, help="output PNG")
    p.add_argument("-n", "--proposals", type=int, default=20)
    p.add_argument("--box", help="crop box u0,v0,u1,v1 (normalised) to restrict proposals to")
    p.add_argument("--robot", default="franka", choices=("franka", "stretch"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.set_defaults(func=_overlay)


def _train(args: argparse.Namespace) -> int:
    from swim.affordance.config import AffordanceConfig
    from swim.affordance.train import train
    from swim.training import distributed

    config = config_from_args(AffordanceConfig, args)
    try:
        last = train(args.clips, args.out, config)
    finally:
        distributed.shutdown()
    if last:
        print(" ".join(f"{k}={v:.4g}" for k, v in sorted(last.items())))
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from swim.affordance.evaluate import evaluate
    from swim.affordance.model import load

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
    parts = [float(x) for x in text.split(",")]
    if len(parts) != 4:
        raise ValueError(f"--box {text!r}: expected four numbers u0,v0,u1,v1")
    return tuple(parts)  # type: ignore[return-value]


def _overlay(args: argparse.Namespace) -> int:
    from PIL import Image

    from swim.actions import spec_for
    from swim.affordance.model import load
    from swim.affordance.overlay import draw_proposals
    from swim.affordance.sample import predict, propose
    from swim.data.atomic import write_with

    model, config = load(args.model)
    path = Path(args.image)
    if not path.is_file():
        raise FileNotFoundError(f"--image {path}: no such file")
    rgb = np.asarray(Image.open(path).convert("RGB"))
    if args.depth:
        depth = np.load(args.depth, allow_pickle=False).astype(np.float32)
    else:
        depth = np.ones(rgb.shape[:2], np.float32)
    box = _parse_box(args.box)
    rng = np.random.default_rng(args.seed)
    acts = propose(model, rgb, depth, spec_for(args.robot), args.proposals, rng, config=config.sample, box=box, greedy_first=True)
    picture = draw_proposals(rgb, acts, predict(model, rgb, box=box), box=box)
    write_with(args.out, lambda tmp: picture.save(tmp, format="PNG"))
    print(f"wrote {args.out} ({len(acts)} proposals)")
    return 0
