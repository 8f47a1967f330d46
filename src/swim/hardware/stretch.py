"""Hello Robot Stretch through ``stretch_body`` (``pip install 'swim[stretch]'``). UNTESTED ON HARDWARE.

Written against stretch_body's documented Python API (``stretch_body.robot.Robot``: ``startup``, ``stop``,
``lift.move_to``, ``arm.move_to``, ``base.translate_by``, ``end_of_arm.move_to``, ``push_command``,
``wait_command``, ``status``) and tested only with a recording stand-in module. Check every sign and offset
below on the robot, at low speed, before trusting it.

Kinematics (as the simulated Stretch of :mod:`swim.sim.robots.stretch`, in the odometry frame at reset:
x forward, y left, z up, the arm extending along -y): joints (base_x, lift, arm, roll) with
``base_x = x - x0``, ``lift = z - z0``, ``arm = y0 - y`` for the tool point at zero joints ``(x0, y0, z0)``
(measure it on your robot: :class:`StretchGeometry`), and ``roll`` the wrist roll about the arm axis (the paper's
Stretch turns its suction cups about the arm; here a Dex Wrist's ``wrist_roll``). The base moves only along
its forward axis, relative to where it stood at connect. ``SafeArm`` checks these joint values against
:meth:`StretchDriver.joint_limits` before any command.

Gripping: the standard gripper (``stretch_gripper``: closed -> ``gripper_closed``, open -> ``gripper_open``,
holding when the closed fingers stop short of ``gripper_closed``); a suction tool is not part of stretch_body
and needs a driver subclass overriding :meth:`StretchDriver.set_gripper` / :meth:`StretchDriver.is_holding`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from swim.hardware.geometry import matrix_to_rpy, rpy_to_matrix
from swim.hardware.robot import HardwareError, require
from swim.sim.robots import stretch as sim_stretch


@dataclass(frozen=True)
class StretchGeometry:
    """The tool point at zero joints (m, odometry frame) and the joint limits (m, rad) of the real robot."""

    x0: float = sim_stretch.TOOL_X0
    y0: float = sim_stretch.TOOL_Y0
    z0: float = sim_stretch.TOOL_Z0
    base_range: tuple[float, float] = (-0.3, 0.3)  # how far the base may drive from its pose at connect
    lift_range: tuple[float, float] = (0.0, 1.1)
    arm_range: tuple[float, float] = (0.0, 0.52)
    roll_range: tuple[float, float] = (-2.9, 2.9)  # Dex Wrist roll
    gripper_open: float = 50.0  # stretch_gripper position units (stretch_body's "pct"-like scale)
    gripper_closed: float = -50.0
    holding_margin: float = 10.0  # closed fingers stopped this far (or more) short of gripper_closed: holding

    def joints(self, position: np.ndarray, rotation: np.ndarray) -> np.ndarray | None:
        """(4,) base_x, lift, arm, roll for a tool pose (position (3,), rpy (3,)); None if not finite."""
        p = np.asarray(position, dtype=np.float64)
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(rotation))):
            return None
        roll, _ = sim_stretch.nearest_roll(rpy_to_matrix(rotation))
        return np.array([p[0] - self.x0, p[2] - self.z0, self.y0 - p[1], roll])

    def limits(self) -> tuple[np.ndarray, np.ndarray]:
        ranges = (self.base_range, self.lift_range, self.arm_range, self.roll_range)
        return np.array([r[0] for r in ranges]), np.array([r[1] for r in ranges])

    def tool_point(self, q: np.ndarray) -> np.ndarray:
        """(3,) the tool point for joints (base_x, lift, arm, ...)."""
        return np.array([self.x0 + q[0], self.y0 - q[2], self.z0 + q[1]])


class StretchDriver:
    """A :class:`~swim.hardware.safety.JointDriver` on ``stretch_body``; every call blocks until the motion ends."""

    def __init__(self, geometry: StretchGeometry | None = None) -> None:
        self.geometry = geometry if geometry is not None else StretchGeometry()
        self.robot: Any = None
        self._base_x = 0.0  # base translation since connect (m)
        self._roll = 0.0
        self._closed = False

    def connect(self) -> None:
        robot_mod = require("stretch_body.robot", "stretch", "--robot stretch")
        robot = robot_mod.Robot()
        if not robot.startup():
            raise HardwareError("stretch_body: Robot.startup() failed (is the robot on, homed with stretch_robot_home.py, "
                                "and no other process holding it?)")
        self.robot, self._base_x = robot, 0.0

    def disconnect(self) -> None:
        if self.robot is not None:
            self.robot.stop()
        self.robot = None

    def _robot(self) -> Any:
        if self.robot is None:
            raise HardwareError("StretchDriver: not connected")
        return self.robot

    def joint_targets(self, position: np.ndarray, rotation: np.ndarray) -> np.ndarray | None:
        return self.geometry.joints(position, rotation)

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        return self.geometry.limits()

    def current_pose(self) -> tuple[np.ndarray, np.ndarray]:
        r = self._robot()
        lift = float(r.lift.status["pos"])
        arm = float(r.arm.status["pos"])
        q = np.array([self._base_x, lift, arm, self._roll])
        return self.geometry.tool_point(q), matrix_to_rpy(sim_stretch.roll_rotation(self._roll))

    def move_to(self, position: np.ndarray, rotation: np.ndarray, duration: float) -> None:
        q = self.geometry.joints(position, rotation)
        if q is None:
            raise HardwareError("StretchDriver.move_to: target not finite (SafeArm should have refused it)")
        r = self._robot()
        dx = float(q[0] - self._base_x)
        # speeds that finish together in `duration` (SafeArm already stretched it to the limits)
        v = max(abs(dx), abs(q[1] - r.lift.status["pos"]), abs(q[2] - r.arm.status["pos"])) / max(duration, 1e-3)
        v = max(v, 0.01)
        r.lift.move_to(float(q[1]), v_m=v)
        r.arm.move_to(float(q[2]), v_m=v)
        if abs(dx) > 1e-4:
            r.base.translate_by(dx, v_m=v)
        r.end_of_arm.move_to("wrist_roll", float(q[3]))
        r.push_command()
        self._wait(duration)
        self._base_x, self._roll = float(q[0]), float(q[3])

    def _wait(self, duration: float) -> None:
        r = self._robot()
        if hasattr(r, "wait_command"):
            r.wait_command(timeout=duration + 5.0)
        else:
            time.sleep(duration)

    def set_gripper(self, closed: bool, force: float) -> None:
        # stretch_body's gripper has no force setting: its contact thresholds (robot params) bound the effort;
        # SafeArm still refuses a force above the limit before this is called
        g = self.geometry
        self._robot().end_of_arm.move_to("stretch_gripper", g.gripper_closed if closed else g.gripper_open)
        self._robot().push_command()
        self._wait(1.5)
        self._closed = bool(closed)

    def is_holding(self) -> bool:
        if not self._closed:
            return False
        pos = float(self._robot().end_of_arm.get_joint("stretch_gripper").status["pos"])
        return pos - self.geometry.gripper_closed >= self.geometry.holding_margin

    def stop(self) -> None:
        """Hold still: stop the base, re-command every joint to where it is now."""
        r = self.robot
        if r is None:
            return
        try:
            r.base.translate_by(0.0)
            r.lift.move_to(float(r.lift.status["pos"]))
            r.arm.move_to(float(r.arm.status["pos"]))
            r.push_command()
        except Exception:  # a failing bus must not hide the original error; stop is best effort on top of the runstop
            pass


def home_pose(geometry: StretchGeometry | None = None, lift: float = 0.45, arm: float = 0.05) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(position, rpy) of a Stretch home: base where it stood, lift ``lift``, arm ``arm``, roll 0."""
    g = geometry if geometry is not None else StretchGeometry()
    p = g.tool_point(np.array([0.0, lift, arm, 0.0]))
    return tuple(float(v) for v in p), tuple(float(v) for v in matrix_to_rpy(sim_stretch.roll_rotation(0.0)))


def default_limits_box(geometry: StretchGeometry | None = None, margin: float = 0.03) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The workspace box the joint ranges span (less ``margin``), for :class:`~swim.hardware.safety.SafetyLimits`."""
    g = geometry if geometry is not None else StretchGeometry()
    lo, hi = g.limits()
    a, b = g.tool_point(lo), g.tool_point(hi)
    box_lo, box_hi = np.minimum(a, b) + margin, np.maximum(a, b) - margin
    return tuple(float(v) for v in box_lo), tuple(float(v) for v in box_hi)
