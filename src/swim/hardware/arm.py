"""A real arm (or the recording fake) as a :class:`~swim.hardware.robot.Robot`: a driver behind :class:`SafeArm`, an RGB-D camera, calibrated extrinsics.

Hybrid actions run through the simulator's executor (:class:`swim.sim.executor.HybridExecutor`) on
:class:`SafeBody`, which turns each of its moves into driver commands that have passed the safety layer:

* a **grasp** (mode 0, nothing held): the pixel and depth are deprojected with the camera's intrinsics and
  the calibrated ``T_base_cam``; the gripper opens, goes to the pre-grasp point ``approach_distance`` behind
  the target along the approach axis, then to the target, then closes with ``gripper_force``: pre-grasp ->
  grasp -> close, as in simulation. The driver says whether something is held (:meth:`ArmDriver.is_holding`);
* a **post-grasp waypoint** (mode 0, holding) or a **Cartesian delta** (mode 1): a straight line in pieces of
  at most ``SEGMENT_LENGTH`` (while holding) and never longer than the limits' ``max_step``.

Every piece of a move is checked (workspace, joint limits) before the first is sent: a move with any piece
outside the limits is ``unreachable`` and nothing moves. A piece that ends farther than ``block_tolerance``
from its target (contact) ends the move as ``blocked``. Rotations: the action's (roll, pitch) map to a hand
orientation as in the simulator (``franka_rotation`` / the Stretch's roll), sent to the driver as (roll, pitch, yaw).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

import numpy as np

from swim import actions as A
from swim.camera import Extrinsics, Intrinsics
from swim.config import Config
from swim.hardware.camera import Camera, fit_frame, fit_image
from swim.hardware.geometry import matrix_to_rpy, rpy_to_matrix
from swim.hardware.robot import HardwareError, Robot, StepResult
from swim.hardware.safety import Driver, SafeArm, SafetyError, SafetyLimits
from swim.sim.executor import HybridExecutor, segments_for
from swim.sim.robots.base import interpolate_rotation


class ArmDriver(Driver, Protocol):
    """A :class:`~swim.hardware.safety.Driver` that opens and closes a connection and senses a grasp."""

    def connect(self) -> None: ...

    def disconnect(self) -> None: ...

    def is_holding(self) -> bool:
        """After closing: whether the gripper holds something (fingers stopped apart, suction sealed)."""


@dataclass(frozen=True)
class ArmConfig(Config):
    """How an arm moves: its limits, home pose, grasp geometry (base frame; m, rad, N)."""

    limits: SafetyLimits = field(default_factory=SafetyLimits)
    home_position: tuple[float, float, float] = (0.45, 0.0, 0.40)
    home_rotation: tuple[float, float, float] = (math.pi, 0.0, 0.0)  # (roll, pitch, yaw): hand pointing down
    approach_distance: float = 0.08  # pre-grasp point this far behind the target along the approach axis
    block_tolerance: float = 0.03  # a move ending farther than this from its target is ``blocked``
    gripper_force: float = 20.0  # N when closing

    def validate(self) -> None:
        self.check(len(self.home_position) == 3 and all(map(math.isfinite, self.home_position)), "home_position", "needs 3 finite values")
        self.check(len(self.home_rotation) == 3 and all(map(math.isfinite, self.home_rotation)), "home_rotation", "needs 3 finite values")
        lo, hi = np.asarray(self.limits.workspace_low), np.asarray(self.limits.workspace_high)
        self.check(bool(np.all((lo <= self.home_position) & (np.asarray(self.home_position) <= hi))), "home_position",
                   "must lie inside limits.workspace_low/high")
        self.check(0.0 <= self.approach_distance <= 0.3, "approach_distance", "must lie in 0..0.3 m")
        self.check(self.block_tolerance > 0, "block_tolerance", "must be positive")
        self.check(0.0 < self.gripper_force <= self.limits.max_gripper_force, "gripper_force", "must lie in (0, limits.max_gripper_force]")


@dataclass(frozen=True)
class Reach:
    """Whether a pose passes the limits (the executor's IK check); ``reason`` says why not."""

    reachable: bool
    pos_error: float
    reason: str = ""


@dataclass(frozen=True)
class Move:
    """What a move did: ``ok``, ``unreachable`` (nothing sent) or ``blocked``; error to the goal (m)."""

    outcome: str
    pos_error: float
    reason: str = ""


class SafeBody:
    """The executor's :class:`~swim.sim.executor.Body` on a real arm: every motion goes through ``arm`` (a :class:`SafeArm`)."""

    def __init__(self, arm: SafeArm, config: ArmConfig, spec: A.RobotActionSpec, rotation: Callable[[Any], np.ndarray]) -> None:
        self.arm, self.config, self.action_spec, self._rotation = arm, config, spec, rotation
        self.approach_distance = config.approach_distance
        self.short_approach_distance: float | None = None  # one standoff: out of reach is unreachable
        self._holding: str | None = None
        self.rotation_target = self.ee_pose()[1]

    @property
    def holding(self) -> str | None:
        return self._holding

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), rotation (3, 3)) of the end effector in the base frame, as the driver reports it."""
        p, rpy = self.arm.driver.current_pose()
        return np.asarray(p, dtype=np.float64), rpy_to_matrix(rpy)

    def rotation_matrix(self, rotation: Any) -> np.ndarray:
        return self._rotation(rotation)

    def solve_ik(self, pos_base: np.ndarray, R_base: np.ndarray | None) -> Reach:
        try:
            self.arm.check_target(np.asarray(pos_base, dtype=np.float64), matrix_to_rpy(self.rotation_target if R_base is None else R_base))
        except SafetyError as exc:
            return Reach(False, math.inf, str(exc))
        return Reach(True, 0.0)

    def pieces(self, goal: np.ndarray, R: np.ndarray, segments: int = 1) -> list[tuple[np.ndarray, np.ndarray]]:
        """The straight-line pieces (position (3,), rpy (3,)) from the current pose to ``goal`` at ``R``: ``segments``
        of them, more where a piece would be longer than the limits' ``max_step``."""
        start, R_start = self.ee_pose()
        dist = float(np.linalg.norm(goal - start)) if np.all(np.isfinite(goal)) else math.inf
        if not math.isfinite(dist):
            return [(np.asarray(goal, dtype=np.float64), matrix_to_rpy(R))]  # refused by the check
        n = max(int(segments), int(np.ceil(dist / (0.95 * self.arm.limits.max_step))), 1)
        return [(start + (goal - start) * (k / n), matrix_to_rpy(R if k == n else interpolate_rotation(R_start, R, k / n)))
                for k in range(1, n + 1)]

    def move_to(self, pos_base: np.ndarray, R_base: np.ndarray | None = None, segments: int = 1) -> Move:
        R = self.rotation_target if R_base is None else np.asarray(R_base, dtype=np.float64)
        goal = np.asarray(pos_base, dtype=np.float64)
        plan = self.pieces(goal, R, segments)
        for p, rpy in plan:  # all pieces pass before the first is sent
            try:
                self.arm.check_target(p, rpy)
            except SafetyError as exc:
                return Move("unreachable", math.inf, str(exc))
        tol = self.config.block_tolerance
        for p, rpy in plan:
            self.arm.move_to(p, rpy)
            if np.linalg.norm(self.ee_pose()[0] - p) > tol:
                break  # stopped short (contact): send nothing further
        self.rotation_target = R.copy()
        err = float(np.linalg.norm(self.ee_pose()[0] - goal))
        return Move("ok" if err <= tol else "blocked", err)

    def open_gripper(self) -> None:
        self.arm.set_gripper(False, self.config.gripper_force)
        self._holding = None

    def grasp(self) -> str | None:
        self.arm.set_gripper(True, self.config.gripper_force)
        self._holding = "object" if self.arm.driver.is_holding() else None  # type: ignore[attr-defined]
        return self._holding

    def go_home(self) -> Move:
        """Open the gripper, then move to the configured home pose (through the limits, in pieces)."""
        self.open_gripper()
        c = self.config
        return self.move_to(np.asarray(c.home_position, dtype=np.float64), rpy_to_matrix(c.home_rotation),
                            segments=segments_for(self.ee_pose()[0], np.asarray(c.home_position)))


class ArmRobot(Robot):
    """A driver, a camera and the camera's calibration, executing hybrid actions.

    ``name`` is the robot the episodes record (``franka``, ``stretch``); ``backend`` what drives it (``fake``,
    ``franka``, ``stretch``). ``extrinsics`` None: taken from the camera's recording (a replay folder may carry
    it), else an error at connect. ``judge(obs) -> bool | None`` decides an episode's success (None: unjudged)."""

    def __init__(self, name: str, backend: str, driver: ArmDriver, camera: Camera, spec: A.RobotActionSpec,
                 rotation: Callable[[Any], np.ndarray], config: ArmConfig | None = None, extrinsics: Extrinsics | None = None,
                 image_size: int = 64, judge: Callable[[dict[str, np.ndarray]], bool | None] | None = None) -> None:
        self.name, self.backend, self.driver, self.camera = name, backend, driver, camera
        self.action_spec, self._rotation = spec, rotation
        self.config = config if config is not None else ArmConfig()
        self.image_size = int(image_size)
        self._extrinsics, self.judge = extrinsics, judge
        self.arm = SafeArm(driver, self.config.limits)
        self.body: SafeBody | None = None
        self.executor: HybridExecutor | None = None
        self.seed: int | None = None
        self._view: tuple[Intrinsics, Extrinsics] | None = None
        self._last: dict[str, np.ndarray] | None = None

    @property
    def is_connected(self) -> bool:
        return self.body is not None

    def connect(self) -> None:
        if self.body is not None:
            return
        self.camera.connect()
        try:
            if self._extrinsics is None:
                self._extrinsics = self.camera.extrinsics()
            self.driver.connect()
        except BaseException:
            self.camera.disconnect()
            raise
        self.body = SafeBody(self.arm, self.config, self.action_spec, self._rotation)
        self.executor = HybridExecutor(self.body, self._current_view)

    def disconnect(self) -> None:
        if self.body is None:
            return
        self.body = self.executor = None
        try:
            self.driver.disconnect()
        finally:
            self.camera.disconnect()

    def _current_view(self) -> tuple[Intrinsics, Extrinsics]:
        if self._view is None:
            self.observe()
        assert self._view is not None
        return self._view

    def observe(self) -> dict[str, np.ndarray]:
        self.require_connected()
        rgb, depth = self.camera.read()
        self._frame = fit_image(rgb, min(rgb.shape[:2]))  # the square the models see, at the camera's resolution
        rgb, depth, intr = fit_frame(rgb, depth, self.camera.intrinsics(), self.image_size)
        depth = np.where(np.isfinite(depth), depth, 0.0).astype(np.float32)
        if self._extrinsics is None:
            raise HardwareError(f"robot {self.backend}: no camera extrinsics; calibrate with `swim calibrate --out "
                                "extrinsics.json` (beside the robot config) or pass --extrinsics FILE")
        assert self.body is not None
        self._view = (intr, self._extrinsics)
        p, rpy = self.driver.current_pose()
        proprio = np.concatenate([np.asarray(p, np.float64), np.asarray(rpy, np.float64), [1.0 if self.body.holding else 0.0]])
        self._last = {"rgb": rgb, "depth": depth, "intrinsics": intr.to_array(), "extrinsics": self._extrinsics.T_base_cam.copy(),
                      "proprioception": proprio}
        return self._last

    def execute(self, action: Any) -> StepResult:
        self.require_connected()
        assert self.executor is not None
        try:
            return self.executor.execute(action)
        except BaseException:
            self.stop()
            raise

    def home(self) -> None:
        self.require_connected()
        assert self.body is not None
        move = self.body.go_home()
        if move.outcome == "unreachable":
            raise HardwareError(f"robot {self.backend}: the home pose is refused by the limits ({move.reason}); "
                                "fix ArmConfig.home_position / limits")

    def reset(self, seed: int) -> dict[str, np.ndarray]:
        """Go home and observe (the scene is the operator's to reset)."""
        self.require_connected()
        self.seed = int(seed)
        self.home()
        return self.observe()

    def stop(self) -> None:
        self.arm.stop()

    def detector_frame(self, size: int) -> np.ndarray:
        """The last observation's colour frame at the camera's resolution (``size`` is the simulator's business)."""
        if getattr(self, "_frame", None) is None:
            self.observe()
        return self._frame

    def preview(self, actions: np.ndarray) -> list[str]:
        """The outcome of each action (T, 9) on a kinematic twin of this arm (same limits, camera view and joint
        kinematics, grasps assumed to hold); nothing reaches the driver. ``invalid: ...`` for a malformed action."""
        from swim.hardware.fake import FakeDriver, FakeJointDriver
        from swim.hardware.safety import JointDriver

        self.require_connected()
        p, rpy = self.driver.current_pose()
        twin: FakeDriver
        if isinstance(self.driver, JointDriver):
            twin = FakeJointDriver(self.driver.joint_targets, self.driver.joint_limits(), position=p, rotation=rpy, holds_below=math.inf)
        else:
            twin = FakeDriver(position=p, rotation=rpy, holds_below=math.inf)
        body = SafeBody(SafeArm(twin, self.config.limits), self.config, self.action_spec, self._rotation)
        executor = HybridExecutor(body, self._current_view)
        out = []
        for a in np.asarray(actions):
            try:
                out.append(executor.execute(a).outcome)
            except (A.ActionError, SafetyError) as exc:
                out.append(f"invalid: {exc}")
        return out

    def outcome(self) -> tuple[bool, dict[str, Any]]:
        verdict = None if self.judge is None or self._last is None else self.judge(self._last)
        return bool(verdict), {"judged": verdict is not None, "holding": self.body.holding if self.body else None,
                               "image_size": self.image_size}

