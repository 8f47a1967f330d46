"""``swim robot``: bring-up helpers: write a robot config, describe a robot's observations, record RGB-D frames."""

from __future__ import annotations

import argparse
from pathlib import Path

from swim.cli.common import print_json
from swim.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("robot", help="robot bring-up: config file, observation features, recorded RGB-D frames")
    rs = p.add_subparsers(dest="robot_command", metavar="SUBCOMMAND", required=True)

    c = rs.add_parser("config", help="write a robot config (limits, home, camera) with the robot's defaults, to edit")
    c.add_argument("--robot", required=True, choices=("fake", "franka", "stretch"))
    c.add_argument("--out", required=True, help="robot.json to write (extrinsics.json goes beside it)")
    c.add_argument("--host", default="", help="franka: the robot's network address")
    c.add_argument("--camera", default="realsense", choices=("realsense", "replay"))
    c.add_argument("--frames", default="", help="replay: frame folder or .bag (relative to the config file)")
    c.add_argument("--debug", action="store_true")
    c.set_defaults(func=_config)

    i = rs.add_parser("info", help="the observations a robot gives (shapes, dtypes), without connecting")
    i.add_argument("--robot", required=True, choices=("sim", "fake", "franka", "stretch"))
    i.add_argument("--task", default="cabinet", help="--robot sim: the task")
    i.add_argument("--image-size", type=int, default=64)
    i.add_argument("--debug", action="store_true")
    i.set_defaults(func=_info)

    f = rs.add_parser("frames", help="record RGB-D frames (a replay folder) from a simulated task or a RealSense")
    f.add_argument("--out", required=True, help="folder to write (format swim.rgbd_frames)")
    f.add_argument("--camera", default="sim", choices=("sim", "realsense"))
    f.add_argument("--task", default="veggies", help="--camera sim: the task whose first view is recorded")
    f.add_argument("--seed", type=int, default=0, help="--camera sim: world seed of the first frame (then seed+1, ...)")
    f.add_argument("--count", type=int, default=1, help="frames to record")
    f.add_argument("--image-size", type=int, default=64, help="--camera sim: image size")
    f.add_argument("--serial", default="", help="--camera realsense: device serial")
    f.add_argument("--extrinsics", help="--camera realsense: calibration file whose T_base_cam the folder carries")
    f.add_argument("--debug", action="store_true")
    f.set_defaults(func=_frames)


def _config(args: argparse.Namespace) -> int:
    from swim.hardware.backends import RobotConfig

    cfg = RobotConfig.for_robot(args.robot, host=args.host, camera=args.camera, frames=args.frames)
    cfg.save(args.out)
    print(f"{args.out}: {args.robot} config written; set arm.limits for your cell before the first run (docs/real-robot.md)")
    return 0


def _info(args: argparse.Namespace) -> int:
    from swim.hardware.backends import RobotConfig, make_robot

    kw = {"camera": "replay", "frames": "unused"} if args.robot != "sim" else {}
    cfg = None if args.robot == "sim" else RobotConfig.for_robot(args.robot, image_size=args.image_size)
    robot = make_robot(args.robot, task=args.task, image_size=args.image_size, config=cfg, **kw)
    print_json({"robot": robot.name, "backend": robot.backend, "action_spec": robot.action_spec.name,
                "features": {k: {"shape": list(v.shape), "dtype": v.dtype, "description": v.description} for k, v in robot.features.items()}})
    return 0


def _frames(args: argparse.Namespace) -> int:
    from swim.hardware.replay import write_frames

    if args.count < 1:
        raise UserError(f"--count = {args.count}: record at least one frame")
    if args.camera == "sim":
        from swim.camera import Extrinsics, Intrinsics
        from swim.hardware.sim import SimRobot

        frames = []
        with SimRobot(args.task, image_size=args.image_size) as robot:
            for k in range(args.count):
                obs = robot.reset(args.seed + k)
                frames.append((obs["rgb"], obs["depth"]))
        out = write_frames(args.out, frames, Intrinsics.from_array(obs["intrinsics"]), Extrinsics(obs["extrinsics"]))
    else:
        from swim.hardware.calibration import load_extrinsics
        from swim.hardware.realsense import RealSenseCamera

        with RealSenseCamera(serial=args.serial) as cam:
            frames = [cam.read() for _ in range(args.count)]
            intr = cam.intrinsics()
        out = write_frames(args.out, frames, intr, load_extrinsics(args.extrinsics) if args.extrinsics else None)
    print(f"{Path(out)}: {args.count} RGB-D frame(s) written (replay with --camera replay --frames {out})")
    return 0
