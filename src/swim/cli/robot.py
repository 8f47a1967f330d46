"""Robot and camera flags shared by ``swim collect``, ``swim deploy`` and ``swim calibrate``, and the dry run's picture."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Callable

import numpy as np

from swim.errors import UserError
from swim.hardware.backends import CAMERAS, ROBOTS


def add_robot_args(p: argparse.ArgumentParser, dry_run: bool = True) -> None:
    """``--robot``, ``--camera``, ``--frames``, ``--robot-config``, ``--extrinsics`` (and ``--dry-run [PNG]``)."""
    g = p.add_argument_group("robot (docs/real-robot.md)")
    g.add_argument("--robot", choices=ROBOTS, default="sim",
                   help="sim (default: the MuJoCo world of --task), fake (records commands, moves nothing), franka, stretch")
    g.add_argument("--camera", choices=CAMERAS, help="sim (with --robot sim), replay (--frames), realsense; default: the robot config's")
    g.add_argument("--frames", help="--camera replay: a folder of RGB-D frames (`swim robot frames`) or a RealSense .bag")
    g.add_argument("--robot-config", help="robot.json of the cell (`swim robot config`); extrinsics.json beside it is read")
    g.add_argument("--extrinsics", help="camera calibration file (`swim calibrate --out`), overriding the config's")
    g.add_argument("--detector", help="the detector that boxes the task's object for G's crop: a folder of `swim detector "
                   "train` (region.source = learned, the default) or OWLv2 / Grounding DINO weights (region.source = open_vocab)")
    g.add_argument("--objects", help="comma-separated names of the objects the detector is asked for (default: the "
                   "simulated task's, e.g. 'drawer unit'); on a real robot, what a person would call them")
    if dry_run:
        g.add_argument("--dry-run", nargs="?", const="dry_run.png", metavar="PNG",
                       help="plan from the first observation, draw the plan on the camera image (PNG), move nothing")


def interactive() -> bool:
    return sys.stdin is not None and sys.stdin.isatty()


def ask_success(obs: dict[str, np.ndarray]) -> bool | None:
    """The operator's verdict on a real trial (None when nobody is at a terminal)."""
    if not interactive():
        return None
    return input("did the robot reach the goal? [y/N] ").strip().lower() in ("y", "yes")


def robot_from_args(args: argparse.Namespace, task: str, *, region: Any = None,
                    judge: Callable[[dict], bool | None] | None = None) -> Any:
    """The robot the flags name (not connected), its observations carrying the boxes ``region`` reads
    (:class:`swim.agents.region.RegionConfig`; None: none): ``--detector``'s from the camera's frames, or in the
    simulator the privileged stand-in's (``truth``)."""
    from swim.hardware.backends import load_robot_config, make_robot
    from swim.hardware.calibration import load_extrinsics

    config, config_dir = (None, None)
    if args.robot_config:
        if args.robot == "sim":
            raise UserError("--robot-config describes a real or fake robot; add --robot fake|franka|stretch")
        config, config_dir = load_robot_config(args.robot_config)
    extrinsics = load_extrinsics(args.extrinsics) if args.extrinsics else None
    truth = region is not None and region.source == "truth"
    if truth and args.robot != "sim":
        raise UserError(f"region.source = truth reads the simulator's segmentation; --robot {args.robot} has none: use "
                        "--set region.source=open_vocab --detector WEIGHTS (docs/real-robot.md), or region.source=goal")
    robot = make_robot(args.robot, task=task, camera=args.camera, frames=args.frames, config=config, config_dir=config_dir,
                       extrinsics=extrinsics, image_size=args.image_size, truth_boxes=truth, judge=judge)
    if region is None or not region.uses_boxes or truth:
        return robot
    from swim.agents.perception import load_detector
    from swim.hardware.detecting import with_detector

    if not args.detector:
        raise UserError(f"region.source = {region.source} needs --detector DIR: a detector trained with `swim detector "
                        "train --out DIR` (or a run's stages/detector), or OWLv2 weights with --set region.source=open_vocab")
    return with_detector(robot, load_detector(region.source, args.detector), object_names(args, task))


def object_names(args: argparse.Namespace, task: str) -> tuple[str, ...]:
    """The names the detector is asked for: ``--objects``, else the simulated task's (:attr:`Task.objects`)."""
    from swim.sim.tasks.base import TASKS, task_names

    if args.objects:
        return tuple(n.strip() for n in args.objects.split(",") if n.strip())
    task_names()
    if task not in TASKS:
        raise UserError(f"--task {task!r} is no simulated task: say what the detector should find with --objects NAME")
    return TASKS[task].objects


def wait_for_scene(robot: Any, episode: int) -> None:
    """Before each episode on real hardware: the operator resets the scene (when someone is at the terminal)."""
    if robot.backend in ("franka", "stretch") and interactive():
        input(f"episode {episode}: reset the scene, keep clear of the robot, press Enter to start (Ctrl-C stops) ")


def dry_run(robot: Any, plan: Callable[[dict[str, np.ndarray]], tuple[np.ndarray, Any]], seed: int, path: str | Path) -> dict[str, Any]:
    """Reset ``robot`` (a real one goes home), plan with ``plan(obs) -> (actions (T, 9), proposals (P, L, 9) | None)``,
    write the proposals' and the plan's pixels on the first frame to ``path`` (PNG) and, on an arm, what the safety
    layer would make of each step (a kinematic preview); nothing else moves. A summary dict."""
    from swim import actions as A
    from swim.camera import Extrinsics, Intrinsics, deproject
    from swim.eval.pictures import proposals_on_frame

    obs = robot.reset(seed)
    actions, proposals = plan(obs)
    actions = np.asarray(actions, dtype=np.float32)
    props = actions[None] if proposals is None else np.asarray(proposals)
    out = proposals_on_frame(obs["rgb"], props, None, actions, path, title=f"dry run: {robot.backend} plan ({len(actions)} actions)")
    a = A.decode(actions.astype(np.float64))
    m0 = np.flatnonzero(a.mode == A.MODE_AFFORDANCE)
    points = deproject(a.pixel[m0], a.depth[m0], Intrinsics.from_array(obs["intrinsics"]), Extrinsics(np.asarray(obs["extrinsics"])))
    summary: dict[str, Any] = {"dry_run": str(out), "robot": robot.backend, "actions": actions.tolist(),
                               "affordance_targets_base": points.tolist()}
    if hasattr(robot, "preview"):
        summary["preview_outcomes"] = robot.preview(actions)
    return summary
