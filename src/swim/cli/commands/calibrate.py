"""``swim calibrate``: camera-to-base extrinsics from a ChArUco board held by the arm (hand-eye, :mod:`swim.hardware.calibration`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from swim.cli.common import holding, print_json
from swim.cli.robot import add_robot_args
from swim.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="estimate the camera pose in the robot base frame from a ChArUco board at several arm poses")
    p.add_argument("--out", help="extrinsics file to write (default: extrinsics.json beside --robot-config)")
    p.add_argument("--board", default="5x7:0.04:0.03:DICT_4X4_50", help="ChArUco board SXxSY:SQUARE_M:MARKER_M:DICT (as printed)")
    p.add_argument("--poses", type=int, default=12, help="arm poses around the home pose (--robot sim: simulated views)")
    p.add_argument("--radius", type=float, default=0.08, help="poses lie within this distance (m) of the home position")
    p.add_argument("--tilt", type=float, default=20.0, help="and tilt the hand up to this many degrees about each axis")
    p.add_argument("--poses-file", help="JSON list of [x, y, z, roll, pitch, yaw] poses instead (base frame, m, rad)")
    p.add_argument("--method", default="PARK", choices=("TSAI", "PARK", "HORAUD", "ANDREFF", "DANIILIDIS"))
    p.add_argument("--image-size", type=int, default=64, help=argparse.SUPPRESS)
    p.add_argument("--json", action="store_true")
    p.add_argument("--debug", action="store_true")
    add_robot_args(p, dry_run=False)
    p.set_defaults(func=_calibrate)


def _extrinsics_file(args: argparse.Namespace) -> str:
    return args.out or (str(Path(args.robot_config).parent / "extrinsics.json") if args.robot_config else "extrinsics.json")


@holding(_extrinsics_file, "swim calibrate")
def _calibrate(args: argparse.Namespace) -> int:
    import numpy as np

    from swim.cli.robot import robot_from_args
    from swim.hardware import calibration as C

    board = C.BoardSpec.parse(args.board)
    truth = None
    if args.robot == "sim":
        result, truth = C.simulated_calibration(board, n=args.poses)
    else:
        robot = robot_from_args(args, "calibration")
        if args.poses_file:
            raw = np.asarray(json.loads(Path(args.poses_file).read_text()), dtype=np.float64)
            if raw.ndim != 2 or raw.shape[1] != 6:
                raise UserError(f"--poses-file {args.poses_file}: expected a list of [x, y, z, roll, pitch, yaw]")
            poses = [(r[:3], r[3:]) for r in raw]
        else:
            a = robot.config  # the arm's ArmConfig: poses around its home
            poses = C.calibration_poses(a.home_position, a.home_rotation, n=args.poses, radius=args.radius, tilt_deg=args.tilt)
        with robot:
            robot.home()
            result = C.calibrate_robot(robot, poses, board, args.method)
            robot.home()
    out = _extrinsics_file(args)
    meta = {"method": result.method, "poses": result.poses, "residual_m": result.residual_m, "residual_deg": result.residual_deg,
            "board": args.board, "robot": args.robot}
    C.save_extrinsics(out, result.extrinsics, **meta)
    summary = {"out": out, **meta, "T_base_cam": result.extrinsics.T_base_cam.tolist()}
    if truth is not None:
        err_m, err_deg = C.pose_error(result.extrinsics, truth)
        summary.update({"error_m": err_m, "error_deg": err_deg})
    if args.json:
        print_json(summary)
    else:
        extra = f"; against the simulated truth: {summary['error_m'] * 100:.2f} cm, {summary['error_deg']:.2f} deg" if truth is not None else ""
        print(f"{out}: T_base_cam from {result.poses} views (residual {result.residual_m * 1000:.1f} mm, "
              f"{result.residual_deg:.2f} deg){extra}")
    return 0
