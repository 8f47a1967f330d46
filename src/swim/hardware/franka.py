"""Franka Emika Panda / FR3 through panda-python (``pip install 'swim[franka]'``). UNTESTED ON HARDWARE.

Written against panda-python's documented API (``panda_py.Panda``: ``get_position``, ``get_orientation``,
``get_state``, ``move_to_start``, ``start_controller``, ``create_context``; ``panda_py.controllers.CartesianImpedance``
with ``set_control(position, orientation)``; ``panda_py.ik``; ``panda_py.libfranka.Gripper``: ``move``,
``grasp``, ``read_once``, ``stop``) and tested only with a recording stand-in module. Polymetis is not
supported: it is unmaintained and its package-index name is a placeholder.

Frames: the base frame is the robot's base (``panda_py``'s), the end effector the one set in Desk, which must
be the Franka Hand's TCP (0.1034 m past the flange, between the finger pads), with z the approach direction
and y the finger axis, as swim's simulated hand. Orientations go to panda-python as quaternions (x, y, z, w).
A move follows the straight line from the current pose to the target in exactly the duration
:class:`~swim.hardware.safety.SafeArm` chose (a Cartesian impedance set-point streamed at 100 Hz), after the
target's inverse kinematics (``panda_py.ik``) passed the joint limits below.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from swim.hardware.geometry import matrix_to_quat_xyzw, matrix_to_rpy, quat_xyzw_to_matrix, rpy_to_matrix
from swim.hardware.robot import HardwareError, require
from swim.sim.robots.base import interpolate_rotation

#: joint limits of the Panda (rad), from Franka's datasheet
JOINT_LOW = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
JOINT_HIGH = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
GRIPPER_OPEN = 0.08  # m
GRIPPER_SPEED = 0.1  # m/s
CONTROL_HZ = 100


class FrankaDriver:
    """A :class:`~swim.hardware.safety.JointDriver` on panda-python; ``host`` is the robot's (control box) address."""

    def __init__(self, host: str) -> None:
        if not host:
            raise HardwareError("--robot franka needs the robot's address: set \"host\" in the robot config file")
        self.host = host
        self.panda: Any = None
        self.gripper: Any = None
        self.controller: Any = None
        self._held = False

    def connect(self) -> None:
        panda_py = require("panda_py", "franka", "--robot franka")
        self._panda_py = panda_py
        self.panda = panda_py.Panda(self.host)
        self.gripper = panda_py.libfranka.Gripper(self.host)
        self.controller = panda_py.controllers.CartesianImpedance()
        self.panda.start_controller(self.controller)
        self._hold_here()

    def disconnect(self) -> None:
        if self.panda is not None:
            self.panda.stop_controller()
        self.panda = self.gripper = self.controller = None

    def _require(self) -> Any:
        if self.panda is None:
            raise HardwareError("FrankaDriver: not connected")
        return self.panda

    def current_pose(self) -> tuple[np.ndarray, np.ndarray]:
        p = self._require()
        return np.asarray(p.get_position(), dtype=np.float64), matrix_to_rpy(quat_xyzw_to_matrix(p.get_orientation()))

    def joint_targets(self, position: np.ndarray, rotation: np.ndarray) -> np.ndarray | None:
        if not (np.all(np.isfinite(position)) and np.all(np.isfinite(rotation))):
            return None
        q_init = np.asarray(self._require().get_state().q, dtype=np.float64)
        q = np.asarray(self._panda_py.ik(np.asarray(position, dtype=np.float64), matrix_to_quat_xyzw(rpy_to_matrix(rotation)), q_init),
                       dtype=np.float64)
        return q if q.shape == (7,) and np.all(np.isfinite(q)) else None

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        return JOINT_LOW, JOINT_HIGH

    def move_to(self, position: np.ndarray, rotation: np.ndarray, duration: float) -> None:
        panda = self._require()
        p0, R0 = np.asarray(panda.get_position(), dtype=np.float64), quat_xyzw_to_matrix(panda.get_orientation())
        p1, R1 = np.asarray(position, dtype=np.float64), rpy_to_matrix(rotation)
        start = time.monotonic()
        with panda.create_context(frequency=CONTROL_HZ, max_runtime=duration + 1.0) as ctx:
            while ctx.ok():
                t = min(1.0, (time.monotonic() - start) / duration)
                self.controller.set_control(p0 + (p1 - p0) * t, matrix_to_quat_xyzw(interpolate_rotation(R0, R1, t)))
                if t >= 1.0:
                    break

    def set_gripper(self, closed: bool, force: float) -> None:
        if closed:
            # grasp anything between 0 and GRIPPER_OPEN wide: success means something is held
            self._held = bool(self.gripper.grasp(0.0, GRIPPER_SPEED, float(force), GRIPPER_OPEN, GRIPPER_OPEN))
        else:
            self.gripper.move(GRIPPER_OPEN, GRIPPER_SPEED)
            self._held = False

    def is_holding(self) -> bool:
        return self._held and bool(self.gripper.read_once().is_grasped)

    def _hold_here(self) -> None:
        panda = self._require()
        self.controller.set_control(np.asarray(panda.get_position(), dtype=np.float64), np.asarray(panda.get_orientation()))

    def stop(self) -> None:
        """Hold still: the impedance set-point becomes the current pose; the gripper stops."""
        if self.panda is None:
            return
        try:
            self._hold_here()
            self.gripper.stop()
        except Exception:  # best effort: the user stop (the enabling device) is the real safety
            pass
