"""Robots and cameras by name (``--robot sim|fake|franka|stretch``, ``--camera sim|replay|realsense``) and the robot config file.

A real robot's settings live in a small JSON file (:class:`RobotConfig`, e.g. ``cell/robot.json``) with its
calibration beside it (``cell/extrinsics.json``, :mod:`swim.hardware.calibration`). The real backends import
their libraries only when built here, and say which extra to install when a library is missing.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np

from swim import actions as A
from swim.camera import Extrinsics
from swim.config import Config
from swim.errors import UserError
from swim.hardware.arm import ArmConfig, ArmRobot
from swim.hardware.camera import Camera
from swim.hardware.realsense import RealSenseCamera
from swim.hardware.replay import ReplayCamera
from swim.hardware.robot import Robot
from swim.hardware.safety import SafetyLimits

ROBOTS = ("sim", "fake", "franka", "stretch")
CAMERAS = ("sim", "replay", "realsense")


def stretch_arm_config() -> ArmConfig:
    """Limits and home of a Stretch (:mod:`swim.hardware.stretch`): the box its joint ranges span."""
    from swim.hardware.stretch import default_limits_box, home_pose

    lo, hi = default_limits_box()
    position, rotation = home_pose()
    return ArmConfig(limits=SafetyLimits(workspace_low=lo, workspace_high=hi, max_linear_speed=0.1), home_position=position,
                     home_rotation=rotation)


@dataclass(frozen=True)
class RobotConfig(Config):
    """A robot cell: which robot and camera, where to reach them, the arm's limits; paths relative to this file."""

    robot: str = "fake"
    host: str = ""  # franka: the robot's network address
    camera: str = "replay"
    frames: str = ""  # replay: a swim.rgbd_frames folder or a RealSense .bag
    serial: str = ""  # realsense: the device's serial number ("" = the first found)
    width: int = 640
    height: int = 480
    fps: int = 30
    image_size: int = 64
    extrinsics: str = "extrinsics.json"  # the calibration file (`swim calibrate --out`)
    arm: ArmConfig = field(default_factory=ArmConfig)

    def validate(self) -> None:
        self.check(self.robot in ROBOTS[1:], "robot", f"choose one of {', '.join(ROBOTS[1:])} (the simulator needs no config file)")
        self.check(self.camera in CAMERAS[1:], "camera", f"choose one of {', '.join(CAMERAS[1:])}")
        self.check(8 <= self.image_size <= 512, "image_size", "expected 8..512 pixels (the models' input size)")

    @classmethod
    def for_robot(cls, robot: str, **fields: object) -> "RobotConfig":
        """The defaults of ``robot`` (a Stretch's limits and home differ from an arm's), then ``fields``."""
        arm = stretch_arm_config() if robot == "stretch" else ArmConfig()
        return cls(**{"robot": robot, "arm": arm, **fields})  # type: ignore[arg-type]


def load_robot_config(path: str | Path) -> tuple[RobotConfig, Path]:
    """The config in ``path`` and the folder its relative paths start from."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"--robot-config {path}: no such file; write one with `swim robot config --robot NAME --out {path}`")
    return RobotConfig.load(path), path.parent


def make_camera(kind: str, *, frames: str | Path | None = None, serial: str = "", width: int = 640, height: int = 480,
                fps: int = 30) -> Camera:
    """``replay`` (``frames``: a frame folder or .bag) or ``realsense``; ``sim`` cameras belong to ``--robot sim``."""
    if kind == "replay":
        if not frames:
            raise UserError("--camera replay needs --frames DIR (a folder of RGB-D frames: `swim robot frames`) or a .bag file")
        return ReplayCamera(frames)
    if kind == "realsense":
        return RealSenseCamera(serial=serial, width=width, height=height, fps=fps)
    if kind == "sim":
        raise UserError("--camera sim is the simulator's own camera: it goes with --robot sim only")
    raise UserError(f"unknown camera {kind!r}; choose one of {', '.join(CAMERAS)}")


def make_robot(kind: str, *, task: str | None = None, camera: str | None = None, frames: str | Path | None = None,
               config: RobotConfig | None = None, config_dir: Path | None = None, extrinsics: Extrinsics | None = None,
               image_size: int = 64, truth_boxes: bool = False,
               judge: Callable[[dict[str, np.ndarray]], bool | None] | None = None) -> Robot:
    """A robot by name, not yet connected. ``sim``: ``task``'s world (``camera`` must be ``sim`` or None). Others:
    ``config`` (default :meth:`RobotConfig.for_robot`) with ``camera``/``frames`` overriding its own; ``extrinsics``
    None reads the config's calibration file when it exists, else the camera's recording (a replay folder's)."""
    if kind not in ROBOTS:
        raise UserError(f"unknown robot {kind!r}; choose one of {', '.join(ROBOTS)}")
    if kind == "sim":
        if camera not in (None, "sim"):
            raise UserError(f"--robot sim renders its own camera; --camera {camera} goes with a real or fake robot")
        if not task:
            raise UserError("--robot sim needs --task (see `swim tasks`)")
        from swim.hardware.sim import SimRobot

        return SimRobot(task, image_size=image_size, truth_boxes=truth_boxes)
    if camera == "sim":
        raise UserError(f"--robot {kind} cannot use --camera sim (the simulator's own camera); use replay or realsense")
    cfg = config if config is not None else RobotConfig.for_robot(kind, image_size=image_size)
    if cfg.robot != kind:
        raise UserError(f"--robot {kind} but the robot config is for {cfg.robot!r}")
    cfg = replace(cfg, camera=camera or cfg.camera, frames=str(frames) if frames else cfg.frames)
    base = config_dir if config_dir is not None else Path(".")
    frames_path = (base / cfg.frames) if cfg.frames else None
    cam = make_camera(cfg.camera, frames=frames_path, serial=cfg.serial, width=cfg.width, height=cfg.height, fps=cfg.fps)
    if extrinsics is None and config_dir is not None and (config_dir / cfg.extrinsics).is_file():
        from swim.hardware.calibration import load_extrinsics

        extrinsics = load_extrinsics(config_dir / cfg.extrinsics)
    a = cfg.arm
    if kind == "fake":
        from swim.hardware.fake import FakeDriver
        from swim.sim.robots.franka import franka_rotation

        driver = FakeDriver(position=a.home_position, rotation=a.home_rotation)
        return ArmRobot("franka", "fake", driver, cam, A.FRANKA, franka_rotation, a, extrinsics, cfg.image_size, judge)
    if kind == "franka":
        from swim.hardware.franka import FrankaDriver
        from swim.sim.robots.franka import franka_rotation

        return ArmRobot("franka", "franka", FrankaDriver(cfg.host), cam, A.FRANKA, franka_rotation, a, extrinsics, cfg.image_size, judge)
    from swim.hardware.stretch import StretchDriver
    from swim.sim.robots.stretch import roll_rotation

    return ArmRobot("stretch", "stretch", StretchDriver(), cam, A.STRETCH, lambda rot: roll_rotation(float(rot[0])), a,
                    extrinsics, cfg.image_size, judge)


__all__ = ["ROBOTS", "CAMERAS", "RobotConfig", "load_robot_config", "make_camera", "make_robot", "stretch_arm_config"]
