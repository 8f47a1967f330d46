"""``swim data import-lerobot``: LeRobot datasets (v2.x, v3.0) -> swim robot episodes; ``export-lerobot``: the reverse (v3.0)."""

from __future__ import annotations

import argparse

from swim.cli.common import add_config_args, config_from_args, print_json
from swim.errors import UserError


def register(subparsers: argparse._SubParsersAction) -> None:
    data = subparsers.add_parser("data", help="import and inspect data sets")
    sub = data.add_subparsers(dest="data_command", metavar="SUBCOMMAND")
    imp = sub.add_parser(
        "import-lerobot",
        help="import a LeRobot dataset (v2.x or v3.0) as robot episodes",
        description="Convert a local LeRobot dataset (meta/info.json, parquet, mp4) into swim episodes for fine-tuning. "
        "Depth and camera intrinsics are placeholders (flagged in each episode's info). Resumes if interrupted.",
    )
    imp.add_argument("--root", required=True, help="dataset root (holds meta/info.json)")
    imp.add_argument("--out", required=True, help="episode directory to write (swim.episodes)")
    imp.add_argument("--image-key", help="image/video feature, e.g. observation.images.image")
    imp.add_argument("--action-key", help="action column (default structured_action)")
    imp.add_argument("--action-map", help="ours=source pairs, default 'mode=0,roll=1,u=2,v=3,depth=4,dx=5,dy=6,dz=7'")
    imp.add_argument("--robot", help="robot of the data (franka, stretch)")
    imp.add_argument("--task", help="task name for all episodes (default: the dataset's task strings)")
    imp.add_argument("--image-size", type=int, help="resize images to this square size")
    imp.add_argument("--max-episodes", type=int, help="import at most this many episodes")
    imp.add_argument("--json", action="store_true", help="print a JSON summary")
    add_config_args(imp, default_preset="paper")
    imp.set_defaults(func=_import_lerobot)
    exp = sub.add_parser("export-lerobot", help="write robot episodes as a LeRobot v3.0 dataset (images in parquet)",
                         description="Episodes (simulated, or recorded on a robot) as a LeRobot v3.0 dataset that the lerobot "
                         "library reads: RGB, depth (16-bit PNG, mm), the camera's intrinsics and extrinsics, the 9-d "
                         "hybrid action, timestamps, task names. Step outcomes stay in the swim episodes.")
    exp.add_argument("--episodes", required=True, nargs="+", help="episode directories (swim.episodes)")
    exp.add_argument("--out", required=True, help="dataset directory to create")
    exp.add_argument("--fps", type=float, default=10.0, help="frame rate recorded in the dataset (one frame per action)")
    exp.add_argument("--task", help="export only the episodes of this task")
    exp.add_argument("--json", action="store_true", help="print a JSON summary")
    exp.add_argument("--debug", action="store_true", help="show tracebacks")
    exp.set_defaults(func=_export_lerobot)
    data.set_defaults(func=lambda args: data.print_help() or 2)


_FLAGS = {
    "image_key": "image_key",
    "action_key": "action_key",
    "action_map": "action_map",
    "robot": "robot",
    "task": "task",
    "image_size": "image_size",
    "max_episodes": "max_episodes",
}


def _import_lerobot(args: argparse.Namespace) -> int:
    from swim.data.episodes import episode_paths
    from swim.data.lerobot import LeRobotImportConfig, iter_import
    from swim.progress import track

    cfg = config_from_args(LeRobotImportConfig, args)
    flags = {field: getattr(args, attr) for attr, field in _FLAGS.items() if getattr(args, attr) is not None}
    cfg = cfg.with_overrides(flags)
    written = [p for p in track(iter_import(args.root, args.out, cfg), description="importing episodes")]
    summary = {"root": args.root, "out": args.out, "written": len(written), "total": len(episode_paths(args.out)),
               "config": cfg.to_dict()}
    if args.json:
        print_json(summary)
    else:
        print(f"imported {len(written)} episodes into {args.out} ({summary['total']} in all)")
    return 0


def _export_lerobot(args: argparse.Namespace) -> int:
    from pathlib import Path

    from swim.data.episodes import EpisodeDataset
    from swim.data.lerobot import export_lerobot

    data = EpisodeDataset(*args.episodes).require_nonempty()
    keep = [i for i in range(len(data)) if args.task is None or data.meta(i).get("task") == args.task]
    if not keep:
        raise UserError(f"--task {args.task}: none of the {len(data)} episodes is of that task")
    out = export_lerobot([data[i] for i in keep], args.out, fps=args.fps, name=Path(args.out).name)
    summary = {"out": str(out), "episodes": len(keep)}
    if args.json:
        print_json(summary)
    else:
        print(f"{out}: LeRobot v3.0 dataset of {len(keep)} episodes")
    return 0
