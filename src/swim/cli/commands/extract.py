"""``swim extract``: human videos + hand-object detections -> affordance clips; ``overlay`` and ``evaluate``."""

from __future__ import annotations

import argparse
from pathlib import Path

from swim.cli.common import add_config_args, config_from_args, print_json, holding
from swim.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "extract",
        help="extract affordance clips (contact points, post-grasp waypoints) from EPIC-KITCHENS-layout videos",
        description="Extract affordance clips from an EPIC-KITCHENS-100 root (annotation CSV + PXX/rgb_frames or "
        "PXX/videos) with 100DoH hand-object detections. Resumable: a rerun skips clips already written. "
        "Subcommands: overlay, evaluate.",
    )
    p.add_argument("--epic", type=Path, help="EPIC-KITCHENS root: EPIC_100_*.csv and PXX/rgb_frames/PXX_YY/frame_*.jpg")
    p.add_argument("--out", type=Path, help="output clip directory (swim.clips format)")
    p.add_argument("--detections", type=Path, help="hand-object detections root, PXX/PXX_YY.pkl (default EPIC/hand-objects)")
    p.add_argument("--annotations", type=Path, action="append", help="annotation CSV(s) to use instead of EPIC/EPIC_100_*.csv")
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--shard", default="0/1", help="i/n: process every n-th clip starting at i (job arrays); default 0/1")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_config_args(p, default_preset="paper")
    p.set_defaults(func=_extract)
    verbs = p.add_subparsers(dest="extract_command", metavar="SUBCOMMAND")

    o = verbs.add_parser("overlay", help="draw grasp points and trajectories on first frames (PNG grid)")
    o.add_argument("--clips", type=Path, required=True)
    o.add_argument("--out", type=Path, required=True, dest="png", help="PNG file to write")
    o.add_argument("--max-clips", type=int, default=36)
    o.add_argument("--columns", type=int, default=6)
    o.add_argument("--debug", action="store_true")
    o.set_defaults(func=_overlay)

    e = verbs.add_parser("evaluate", help="compare extracted clips with the synthetic set's ground truth")
    e.add_argument("--clips", type=Path, required=True)
    e.add_argument("--truth", type=Path, required=True, help="the folder `swim humanvideo generate` wrote (holds truth/)")
    e.add_argument("--json", action="store_true", help="print one JSON object (the default output is also JSON)")
    e.add_argument("--debug", action="store_true")
    e.set_defaults(func=_evaluate)


def _extract(args: argparse.Namespace) -> int:
    from swim.extraction.extract import ExtractionConfig
    from swim.extraction.pipeline import run_extraction
    from swim.video.sampling import parse_shard

    if args.epic is None or args.out is None:
        raise UserError("swim extract needs --epic DIR and --out CLIPS (or a subcommand: overlay, evaluate)")
    if args.workers < 1:
        raise UserError(f"--workers {args.workers}: must be >= 1")
    cfg = config_from_args(ExtractionConfig, args)
    summary = run_extraction(
        args.epic, args.out, cfg, detections=args.detections, annotations=args.annotations,
        workers=args.workers, shard=parse_shard(args.shard),
    )
    if args.json:
        print_json(summary)
    else:
        rej = ", ".join(f"{k} {v}" for k, v in summary["rejected"].items()) or "none"
        print(
            f"clips {summary['clips']}: kept {summary['kept']} ({summary['written']} new, {summary['existing']} existing), "
            f"rejected {summary['rejected_total']} ({rej}); {summary['frames_per_second']} frames/s -> {summary['out']}"
        )
        for msg in summary["errors"][:5]:
            print(f"  {msg}")
    return 0


@holding(lambda a: a.png, "swim extract overlay")
def _overlay(args: argparse.Namespace) -> int:
    from swim.extraction.overlay import write_overlay

    n = write_overlay(args.clips, args.png, max_clips=args.max_clips, columns=args.columns)
    print(f"drew {n} clips -> {args.png}")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from swim.extraction.evaluate import evaluate

    print_json(evaluate(args.clips, args.truth))
    return 0
