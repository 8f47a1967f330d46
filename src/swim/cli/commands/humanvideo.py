"""``swim humanvideo generate``: the synthetic EPIC-KITCHENS-layout human-video set; ``montage`` to look at a clip."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from swim.cli.common import add_config_args, config_from_args, print_json, holding
from swim.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("humanvideo", help="synthetic egocentric human videos in the EPIC-KITCHENS-100 layout")
    verbs = p.add_subparsers(dest="humanvideo_command", metavar="SUBCOMMAND")

    g = verbs.add_parser(
        "generate",
        help="render a synthetic set: frames, EPIC_100_train.csv, 100DoH-schema detections, ground truth",
        description="Render MuJoCo kitchens with a human hand that reaches, grasps and moves objects, seen by a moving "
        "head camera; written as EPIC-KITCHENS-100 (see docs/humanvideo.md). Deterministic per seed; resumable.",
    )
    g.add_argument("--out", type=Path, required=True, help="output root (becomes an EPIC-KITCHENS-style folder)")
    g.add_argument("--clips", type=int, required=True, help="number of annotated action segments")
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--fps", type=float, help="frames per second (overrides the preset's fps)")
    g.add_argument("--size", help="WxH frame size, e.g. 456x256 (overrides the preset's width and height)")
    g.add_argument("--workers", type=int, default=1, help="render videos in this many processes (default 1)")
    add_config_args(g, default_preset="quick")
    g.set_defaults(func=_generate)

    m = verbs.add_parser("montage", help="a PNG of frames of one segment with the detection boxes and true contacts")
    m.add_argument("--root", type=Path, required=True, help="the folder `generate` wrote")
    m.add_argument("--narration-id", required=True, help="e.g. P01_01_0")
    m.add_argument("--out", type=Path, required=True, help="PNG to write")
    m.add_argument("--frames", type=int, default=6)
    m.add_argument("--scale", type=float, default=0.5)
    m.add_argument("--debug", action="store_true")
    m.set_defaults(func=_montage)
    p.set_defaults(func=lambda args: p.print_help() or 2)


def _generate(args: argparse.Namespace) -> int:
    from swim.humanvideo.config import HumanVideoConfig
    from swim.humanvideo.generate import generate

    if args.size is not None:  # WxH into the config fields, before any --set so that --set wins
        match = re.fullmatch(r"(\d+)x(\d+)", args.size.strip())
        if not match:
            raise UserError(f"--size {args.size!r}: expected WxH, e.g. 456x256")
        args.set = [f"width={match.group(1)}", f"height={match.group(2)}"] + list(args.set)
    if args.fps is not None:
        args.set = [f"fps={args.fps}"] + list(args.set)
    cfg = config_from_args(HumanVideoConfig, args)
    print_json(generate(args.out, args.clips, args.seed, cfg, workers=args.workers))
    return 0


@holding(lambda a: a.out, "swim humanvideo montage")
def _montage(args: argparse.Namespace) -> int:
    from swim.humanvideo.montage import montage

    path = montage(args.root, args.narration_id, args.out, n=args.frames, scale=args.scale)
    print(path)
    return 0
