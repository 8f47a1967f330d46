"""The robot interface: one class that ``swim collect`` and ``swim deploy`` drive, whatever moves behind it.

In the spirit of LeRobot's ``Robot``: a robot is built cheaply (nothing opened), describes what it observes
while disconnected (:attr:`Robot.features`), opens its devices in :meth:`Robot.connect`, closes them in
:meth:`Robot.disconnect`, and is a context manager that stops the robot (holding still) when the block ends
in an exception, Ctrl-C included, and disconnects in any case::

    with make_robot("fake", camera=ReplayCamera("frames/")) as robot:
        obs = robot.reset(seed=0)
        result = robot.execute(action)        # one 9-d hybrid action -> StepResult (outcome ok / unreachable / ...)

Observations (a dict, as the simulator's :class:`~swim.sim.env.SwimEnv` gives them): ``rgb`` (H, W, 3) uint8,
``depth`` (H, W) float32 metres along the optical axis, ``intrinsics`` (6,) float64 [fx, fy, cx, cy, W, H],
``extrinsics`` (4, 4) float64 ``T_base_cam``, ``proprioception`` (7,) float64: the end effector's position
(m) and (roll, pitch, yaw) (rad) in the base frame, then 1.0 while the robot holds something, else 0.0.
Backends: :class:`swim.hardware.sim.SimRobot` (the MuJoCo world), :class:`swim.hardware.arm.ArmRobot` over a
driver (the recording fake, a Franka, a Stretch). :func:`make_robot` builds one by name.
"""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from dataclasses import dataclass
from types import ModuleType, TracebackType
from typing import Any

import numpy as np

from swim import actions as A
from swim.errors import SwimError
from swim.sim.executor import OUTCOMES, StepResult

__all__ = ["OUTCOMES", "StepResult", "Feature", "Robot", "HardwareError", "NotConnectedError", "MissingExtraError",
           "require", "camera_features", "PROPRIOCEPTION"]

#: names of the ``proprioception`` entries
PROPRIOCEPTION = ("x", "y", "z", "roll", "pitch", "yaw", "holding")


class HardwareError(SwimError, RuntimeError):
    """A robot or camera that cannot do what was asked (not connected, a missing file, a device error)."""


class NotConnectedError(HardwareError):
    """A robot or camera used before ``connect()`` (or after ``disconnect()``)."""


class MissingExtraError(HardwareError):
    """A backend whose library is not installed; the message names the extra to install."""


def require(module: str, extra: str, what: str) -> ModuleType:
    """Import ``module`` for backend ``what``, or raise :class:`MissingExtraError` naming ``pip install 'swim[extra]'``."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingExtraError(f"{what} needs the Python module {module!r}, which is not installed ({exc}); "
                                f"install it with: pip install 'swim[{extra}]'") from exc


@dataclass(frozen=True)
class Feature:
    """One observation entry: its shape, numpy dtype and meaning."""

    shape: tuple[int, ...]
    dtype: str
    description: str


def camera_features(height: int, width: int) -> dict[str, Feature]:
    """The observation entries every robot has: the RGB-D frame, intrinsics, extrinsics and proprioception."""
    return {
        "rgb": Feature((height, width, 3), "uint8", "colour image"),
        "depth": Feature((height, width), "float32", "metres along the optical axis (0 where unknown)"),
        "intrinsics": Feature((6,), "float64", "fx, fy, cx, cy, width, height (pixels)"),
        "extrinsics": Feature((4, 4), "float64", "T_base_cam: the camera pose in the robot base frame"),
        "proprioception": Feature((len(PROPRIOCEPTION),), "float64", ", ".join(PROPRIOCEPTION) + " (m, rad, 0/1)"),
    }


class Robot(ABC):
    """A robot with an RGB-D camera that executes hybrid actions (:mod:`swim.actions`).

    Subclasses set :attr:`name` (the episodes' ``robot``: ``franka`` or ``stretch``), :attr:`backend` and
    :attr:`action_spec`, and implement the abstract methods.
    """

    name: str
    backend: str
    action_spec: A.RobotActionSpec
    image_size: int = 64

    # ---- described while disconnected ---------------------------------------------------------------
    @property
    def features(self) -> dict[str, Feature]:
        """What :meth:`observe` returns, by key (available before :meth:`connect`)."""
        return camera_features(self.image_size, self.image_size)

    @property
    def robot_spec(self) -> A.RobotActionSpec:
        """The action spec policies plan with (as :attr:`swim.sim.env.SwimEnv.robot_spec`)."""
        return self.action_spec

    # ---- life cycle --------------------------------------------------------------------------------
    @property
    @abstractmethod
    def is_connected(self) -> bool: ...

    @abstractmethod
    def connect(self) -> None:
        """Open the devices (driver, camera); the robot does not move."""

    @abstractmethod
    def disconnect(self) -> None:
        """Close the devices (after :meth:`stop` where a motion may be running)."""

    def __enter__(self) -> "Robot":
        self.connect()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        try:
            if exc_type is not None and self.is_connected:
                self.stop()  # an exception or Ctrl-C: hold still before anything else
        finally:
            self.disconnect()

    def require_connected(self) -> None:
        if not self.is_connected:
            raise NotConnectedError(f"robot {self.backend}: call connect() first (or use it in a `with` block)")

    # ---- episodes ----------------------------------------------------------------------------------
    @abstractmethod
    def reset(self, seed: int) -> dict[str, np.ndarray]:
        """Start an episode and return its first observation: the simulator reseeds its world; a real robot goes
        home (the scene is the operator's to reset)."""

    @abstractmethod
    def observe(self) -> dict[str, np.ndarray]:
        """The current observation (module docstring)."""

    @abstractmethod
    def execute(self, action: Any) -> StepResult:
        """Validate and run one hybrid action (9,); its :class:`StepResult` (outcome one of :data:`OUTCOMES`)."""

    @abstractmethod
    def home(self) -> None:
        """Open the gripper and go to the home pose."""

    @abstractmethod
    def stop(self) -> None:
        """Stop any motion now and hold still (never refused)."""

    @abstractmethod
    def outcome(self) -> tuple[bool, dict[str, Any]]:
        """(success, info) of the episode so far, for its record: the simulator's task predicate; on a real robot
        the operator's judgement where one was asked, else False."""

    def policy_env(self) -> Any:
        """What a policy's ``plan(env, obs, rng)`` gets as ``env``: this robot (``robot_spec``, ``seed``); the
        simulator gives its env (privileged state for the oracle, the goal image)."""
        return self

    def detector_frame(self, size: int) -> np.ndarray:
        """(S, S, 3) uint8: the camera's current colour frame at its own resolution, cropped to the square the models
        see, for a detector (:mod:`swim.hardware.detecting`); a simulator renders it at ``size``. Default: ``rgb``."""
        return self.observe()["rgb"]

    def goal_image(self) -> np.ndarray:
        """A real robot has no goal image of its own."""
        raise HardwareError(f"robot {self.backend} has no goal image of its own: pass one (`--goal IMAGE`)")
