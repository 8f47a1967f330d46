"""The executor: hybrid actions (:mod:`swim.actions`) -> robot motion, one action at a time.

:class:`HybridExecutor` holds the semantics below over any :class:`Body`; :class:`Executor` runs it on a
simulated world, :class:`swim.hardware.arm.ArmRobot` on a real arm behind :class:`swim.hardware.safety.SafeArm`.

Semantics of one action ``a`` (9,), checked first with ``swim.actions.validate(a, robot.action_spec)``
(a NaN, an off-image pixel, a bad mode or a wrong shape raises :class:`~swim.actions.ActionError`):

* **mode 0, nothing held (grasp)**: the pixel (u, v) and depth d are deprojected through the
  world's camera into the robot base frame, giving p. The gripper rotation R comes from the action's
  (roll, pitch). The robot opens its gripper, goes to the pre-grasp point
  ``p - approach_distance * approach_axis`` at R (``short_approach_distance`` instead, where the robot has one,
  when that point is out of reach), then straight to p, then closes
  (:meth:`Robot.grasp`). If it grips a graspable body, that body is held from now on.
* **mode 0, something held (post-grasp waypoint)**: the gripper carries what it holds along the
  straight line to p at R.
* **mode 1 (Cartesian)**: the gripper moves by ``(dx, dy, dz)`` in the base frame, keeping its rotation.
  Then, unless the move was unreachable (nothing moved), its ``grip`` command (:data:`swim.actions.GRIP_VALUES`):
  0 keeps the gripper as it is; 1 with nothing held opens and closes the gripper where the move ended
  (:meth:`Robot.grasp`: what it grips is held from now on, else ``grasp_failed``), with something held it keeps
  holding; -1 opens the gripper, releasing what it held. The Cartesian agent (the paper's MBRL) grasps this way,
  with no affordance action.

Outcomes (one string per step, recorded in episodes; never exceptions):

============== ==========================================================================
``ok``         the motion was done (and for a grasp: something is now held)
``unreachable`` no IK solution within tolerance for a required pose: the robot did not move
``blocked``    the robot moved but ended > ``Robot.block_tolerance`` from the target (contact)
``grasp_failed`` the gripper reached the point and closed on nothing graspable
``unstable``   the simulation blew up during the action (MuJoCo's bad position, velocity or acceleration
               warning, or NaN): MuJoCo reset the state, so the episode ends here and is marked, never data
============== ==========================================================================
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

import mujoco
import numpy as np

from swim import actions as A
from swim.camera import Extrinsics, Intrinsics, deproject
from swim.sim.world import World

OUTCOMES = ("ok", "unreachable", "blocked", "grasp_failed", "unstable")
UNSTABLE = "unstable"
#: a move while holding something, or to a pre-grasp pose, follows the straight line in pieces of
#: at most this length (m), and at most MAX_SEGMENTS of them
SEGMENT_LENGTH = 0.05
MAX_SEGMENTS = 6


def segments_for(start: np.ndarray, goal: np.ndarray) -> int:
    """Straight-line pieces for a move from ``start`` to ``goal`` (3,) (1 for a short move)."""
    dist = float(np.linalg.norm(np.asarray(goal) - np.asarray(start)))
    return int(min(MAX_SEGMENTS, max(1, np.ceil(dist / SEGMENT_LENGTH))))


@dataclass(frozen=True)
class StepResult:
    """What one action did. ``target`` (3,) is the commanded base-frame point (None if none)."""

    outcome: str
    mode: int
    target: np.ndarray | None
    holding: str | None
    info: dict[str, Any] = field(default_factory=dict)


class Body(Protocol):
    """What :class:`HybridExecutor` moves: a simulated :class:`~swim.sim.robots.base.Robot`, or a real arm behind
    the safety layer (:class:`swim.hardware.arm.SafeBody`). Poses are in the robot base frame."""

    action_spec: A.RobotActionSpec
    approach_distance: float
    short_approach_distance: float | None

    @property
    def holding(self) -> str | None: ...

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]: ...

    def rotation_matrix(self, rotation: Any) -> np.ndarray: ...

    def solve_ik(self, pos_base: np.ndarray, R_base: np.ndarray | None) -> Any: ...  # .reachable, .pos_error

    def move_to(self, pos_base: np.ndarray, R_base: np.ndarray | None = None, segments: int = 1) -> Any: ...  # .outcome, .pos_error

    def open_gripper(self) -> None: ...

    def grasp(self) -> str | None: ...


class HybridExecutor:
    """Executes hybrid actions on ``robot`` (a :class:`Body`), deprojecting pixels with ``view() -> (intrinsics,
    extrinsics)``: the one executor of the simulator and of the real robots (:mod:`swim.hardware.arm`)."""

    def __init__(self, robot: Body, view: Callable[[], tuple[Intrinsics, Extrinsics]]) -> None:
        self.robot = robot
        self.view = view

    def target_point(self, action: np.ndarray) -> np.ndarray:
        """(3,) base-frame point of a mode-0 action's pixel and depth."""
        a = A.decode(np.asarray(action, dtype=np.float64))
        return deproject(a.pixel, a.depth, *self.view())

    def execute(self, action: Any) -> StepResult:
        """Validate and run one action (9,); returns its :class:`StepResult`."""
        return self._execute(action)

    def _execute(self, action: Any) -> StepResult:
        arr = np.asarray(action, dtype=np.float32)
        if arr.shape != (A.DIM,):
            raise A.ActionError(
                f"action: shape {arr.shape}, expected ({A.DIM},) laid out as [{', '.join(A.NAMES)}]; the executor takes one action at a time"
            )
        A.validate(arr, self.robot.action_spec)
        a = A.decode(arr.astype(np.float64))
        mode = int(a.mode)
        robot = self.robot
        if mode == A.MODE_CARTESIAN:
            here = robot.ee_pose()[0]
            target = here + a.delta
            move = robot.move_to(target, None, segments=segments_for(here, target) if robot.holding else 1)
            outcome = move.outcome
            if outcome != "unreachable":
                outcome = self._grip(float(arr[A.GRIP_COLUMN]), outcome)
            return StepResult(outcome, mode, target, robot.holding, {"pos_error": move.pos_error})
        target = self.target_point(arr)
        R = robot.rotation_matrix(a.rotation)
        if robot.holding is not None:
            move = robot.move_to(target, R, segments=segments_for(robot.ee_pose()[0], target))
            return StepResult(move.outcome, mode, target, robot.holding, {"pos_error": move.pos_error})
        return self._grasp_at(target, R)

    def _grip(self, grip: float, outcome: str) -> str:
        """Apply a Cartesian action's grip command where its move ended; the step's outcome."""
        robot = self.robot
        if grip == A.GRIP_OPEN:
            robot.open_gripper()
        elif grip == A.GRIP_CLOSE and robot.holding is None:
            robot.open_gripper()
            if robot.grasp() is None:
                return "grasp_failed"
        return outcome

    def _grasp_at(self, target: np.ndarray, R: np.ndarray) -> StepResult:
        robot = self.robot
        approach = R[:, 2]
        pre = target - robot.approach_distance * approach
        if robot.short_approach_distance is not None and not robot.solve_ik(pre, R).reachable:
            pre = target - robot.short_approach_distance * approach
        # the grasp pose must be reachable before anything moves (move_to checks the pre-grasp path)
        ik = robot.solve_ik(target, R)
        if not ik.reachable:
            return StepResult("unreachable", 0, target, None, {"pos_error": ik.pos_error})
        robot.open_gripper()
        first = robot.move_to(pre, R, segments=segments_for(robot.ee_pose()[0], pre))
        if first.outcome == "unreachable":
            return StepResult("unreachable", 0, target, None, {"pos_error": first.pos_error})
        reach = robot.move_to(target, R)
        held = robot.grasp()
        info = {"pos_error": reach.pos_error, "reach": reach.outcome}
        if held is None:
            return StepResult("grasp_failed", 0, target, None, info)
        return StepResult("ok", 0, target, held, info)


class Executor(HybridExecutor):
    """Executes hybrid actions on ``world``'s robot with the world's current camera."""

    def __init__(self, world: World) -> None:
        super().__init__(world.robot, lambda: (world.intrinsics(), world.extrinsics()))
        self.world = world

    def execute(self, action: Any) -> StepResult:
        """Validate and run one action (9,); returns its :class:`StepResult`. Afterwards the world's
        derived quantities (body poses, contacts) match its state, for observing and judging it."""
        result = self._execute(action)
        mujoco.mj_forward(self.world.model, self.world.data)
        why = self.world.instability()
        if why is not None:
            return StepResult(UNSTABLE, result.mode, result.target, None, {**result.info, "unstable": why})
        return result
