"""A Stretch-RE1-like mobile manipulator built from primitives, with closed-form inverse kinematics.

Kinematic structure (Hello Robot's published layout). The robot base frame ``stretch/base`` has x
forward, y left, z up, its origin on the floor under the base centre at reset::

    stretch/base_x  prismatic along x, the base's forward axis  -0.4 .. 0.4 m (stands in for driving)
    stretch/lift    prismatic along z, the carriage on the mast  0 .. 1.1 m
    stretch/arm     prismatic along -y, the telescoping arm      0 .. 0.52 m (extends to the robot's right)
    stretch/roll    hinge about the arm axis (-y)                -pi/2 .. 0 (actions use {0, -pi/4, -pi/2})
    tool            two fingertip suction cups 4 cm apart, across the arm axis at roll 0

The tool point ``stretch/ee`` (between the two cup faces) lies on the roll axis, so the roll never
moves it and the inverse kinematics is closed form (:func:`stretch_ik`):
``base_x = x - X0``, ``lift = z - Z0``, ``arm = Y0 - y``; the roll is read off the requested rotation.
The ee site's local +z is the approach direction (base -y) and its +y the axis across the two cups
(base +x at roll 0), as :mod:`swim.sim.robots.base` asks.

Frames and camera (modelling choice). ``stretch/base`` is the odometry frame: where the base stood at
reset. It does not move; the driven chassis is its child. The RGB-D camera sits where the head camera
is at reset (on top of the mast, panned towards the arm, tilted down) but is fixed in that frame, so
``T_base_cam`` is one calibration per episode (as the episode format stores, and as with the paper's
external D415 cameras); targets and Cartesian deltas are all in this frame.

Suction (modelling choice). :meth:`Stretch.grasp` turns the suction on. A cup seals when the surface
straight ahead of its centre (a ray along the approach axis) is within ``SUCTION_REACH`` of the cup
face and faces the cup (within ``SUCTION_MAX_TILT``): a small handle seen edge-on, or a cup half off
it, does not seal. The sealed body (if graspable) is attached by :meth:`Robot.attach`; the tasks
declare their parts ``Graspable(..., rigid=False)``, a position-only weld anchored at the tool point
(a rubber cup holds the point but lets the surface turn, so a door swings about its hinge while held).
Suction on nothing, or on the fixed kitchen, is a failed grasp (None).

Approach (modelling choice). A grasp starts ``STRETCH_APPROACH`` (20 cm) behind its target along the
approach axis (8 cm, the arms' default, where the retracted arm cannot reach that point), then drives
the cups straight in until they reach the target or are stopped by what is in front of them (a
guarded move, as the telescoping arm extends until contact), and turns the suction on there. A
target that a camera pixel puts on the top of a part, behind the face the cups can seal on (the
can's lid behind its tab), is thus reached through that face; from 8 cm the pre-grasp point of such
a target already lay inside the part, behind the face, and the grasp failed (replayed from 20 cm,
the recorded actions of quick seed 0's 25 can trials held their first grasp 21 times instead of 9).

Motion. Moves ramp the servo set-points at most ``MAX_SPEED`` per joint (m/s, rad/s), then settle
until the joints are within ``pos_tolerance`` of them or at rest (at most ``max_settle_steps``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import mujoco
import numpy as np

from swim.actions import STRETCH
from swim.sim import mjcf as mj
from swim.sim.robots.base import Graspable, IKResult, Robot

#: joint limits (m, rad); lift and arm as on the real robot
LIFT_RANGE = (0.0, 1.1)
ARM_RANGE = (0.0, 0.52)
ROLL_RANGE = (-math.pi / 2, 0.0)
BASE_RANGE = (-0.4, 0.4)  # drive around the reset pose

# geometry (m), in the base frame
BASE_HALF = (0.17, 0.165, 0.09)  # 34 x 33 cm footprint
BASE_Z = 0.1  # centre height of the base box
MAST_XY = (-0.08, 0.08)
MAST_HALF = (0.03, 0.045, 0.56)
MAST_BOTTOM = BASE_Z + BASE_HALF[2]
LIFT_Z0 = 0.17  # height of the arm axis at lift = 0
ARM_Y0 = -0.02  # where the arm sleeve starts on the carriage
ARM_X = MAST_XY[0] + 0.075  # the arm runs along -y in front of the mast
ARM_SEG_LEN = 0.30  # the fixed sleeve; at arm = 0 the wrist sits at its end
#: the sliding inner segment: longer than the arm's travel, so it never leaves the sleeve (at arm = 0
#: its back end stands a few cm out of the robot's left side, as the real arm's does)
ARM_INNER_LEN = ARM_RANGE[1] + 0.03
WRIST_LEN = 0.05
FINGER_LEN = 0.085
CUP_RADIUS = 0.013
CUP_HALF = 0.006
CUP_OFFSET = 0.02  # each cup sits this far from the roll axis
#: the tool point at zero joint values
TOOL_X0 = ARM_X
TOOL_Y0 = ARM_Y0 - ARM_SEG_LEN - WRIST_LEN - FINGER_LEN - 2 * CUP_HALF
TOOL_Z0 = LIFT_Z0
HEAD_POS = (MAST_XY[0] + 0.02, MAST_XY[1] - 0.02, MAST_BOTTOM + 2 * MAST_HALF[2] + 0.08)
#: where the head camera sits (base frame) and how it looks: panned to -y, tilted down
CAMERA_POS = (HEAD_POS[0], HEAD_POS[1] - 0.05, HEAD_POS[2] + 0.02)
CAMERA_TILT = math.radians(40.0)
CAMERA_FOVY = 55.0

#: a cup face within this distance (m) of a surface facing it seals when suction turns on
SUCTION_REACH = 0.01
SUCTION_MAX_TILT = math.radians(35.0)
#: a grasp's pre-grasp point lies this far behind its target along the approach axis (m; the module docstring)
STRETCH_APPROACH = 0.20
#: servo set-point speed limits of base_x, lift, arm (m/s) and roll (rad/s)
MAX_SPEED = np.array([0.8, 0.8, 0.8, 4.0])
#: joints slower than this (m/s, rad/s) count as at rest when a move settles
SETTLED_SPEED = 0.01
#: geom group of the robot parts the head camera never sees (MuJoCo renders groups 0-2 by default)
HIDDEN_GROUP = 3
#: joint order of ``arm_joints`` / IK solutions
JOINTS = ("base_x", "lift", "arm", "roll")
Q_LO = np.array([BASE_RANGE[0], LIFT_RANGE[0], ARM_RANGE[0], ROLL_RANGE[0]])
Q_HI = np.array([BASE_RANGE[1], LIFT_RANGE[1], ARM_RANGE[1], ROLL_RANGE[1]])
HOME = np.array([0.0, 0.45, 0.0, 0.0])  # arm retracted, cups level at 0.62 m (their tips in view)
#: the ee-site orientation at roll 0 (columns: site x, y, z in the base frame)
R_ROLL0 = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
ROLL_AXIS = np.array([0.0, -1.0, 0.0])


@dataclass(frozen=True)
class StretchIK:
    """Closed-form IK of one tool point: joint values (clipped to limits) and what was out of range."""

    qpos: np.ndarray  # (4,) base_x, lift, arm, roll
    reachable: bool
    reason: str  # "" when reachable, else e.g. "arm +0.610 outside [0.000, 0.520]"


def forward_kinematics(qpos: Sequence[float]) -> np.ndarray:
    """(3,) tool point in the base frame for joints (base_x, lift, arm, roll); the roll does not move it."""
    base_x, lift, arm = float(qpos[0]), float(qpos[1]), float(qpos[2])
    return np.array([TOOL_X0 + base_x, TOOL_Y0 - arm, TOOL_Z0 + lift])


def stretch_ik(target: Sequence[float], roll: float, tol: float = 1e-6) -> StretchIK:
    """Joint values that put the tool point at ``target`` (3,) (base frame) at ``roll`` rad."""
    x, y, z = (float(v) for v in np.asarray(target, dtype=np.float64).reshape(3))
    q = np.array([x - TOOL_X0, z - TOOL_Z0, TOOL_Y0 - y, float(roll)])
    if not np.all(np.isfinite(q)):
        return StretchIK(HOME.copy(), False, f"target {[x, y, z]} / roll {roll} not finite")
    bad = (q < Q_LO - tol) | (q > Q_HI + tol)
    if not bad.any():
        return StretchIK(q, True, "")
    reason = "; ".join(f"{JOINTS[i]} {q[i]:+.3f} outside [{Q_LO[i]:.3f}, {Q_HI[i]:.3f}]" for i in np.flatnonzero(bad))
    return StretchIK(np.minimum(np.maximum(q, Q_LO), Q_HI), False, reason)


def roll_rotation(roll: float) -> np.ndarray:
    """(3, 3) ee-site orientation (base frame) at wrist roll ``roll`` rad."""
    return _axis_rotation(ROLL_AXIS, roll) @ R_ROLL0


def nearest_roll(R: np.ndarray) -> tuple[float, float]:
    """The roll whose orientation is closest to ``R`` (3, 3), and the angle (rad) between the two."""
    M = np.asarray(R, dtype=np.float64) @ R_ROLL0.T
    a = ROLL_AXIS
    s = 0.5 * np.dot(np.array([M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]]), a)
    c = 0.5 * (np.trace(M) - a @ M @ a)
    roll = math.atan2(s, c)
    diff = roll_rotation(roll).T @ np.asarray(R, dtype=np.float64)
    return roll, math.acos(float(np.clip((np.trace(diff) - 1.0) / 2.0, -1.0, 1.0)))


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    a = np.asarray(axis, dtype=np.float64)
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def show_whole_robot(option: mujoco.MjvOption) -> mujoco.MjvOption:
    """Make ``option`` render the robot's :data:`HIDDEN_GROUP` too (for views other than the head camera)."""
    option.geomgroup[HIDDEN_GROUP] = 1
    return option


def camera_xyaxes(tilt: float) -> np.ndarray:
    """(6,) MJCF ``xyaxes`` of a camera looking along base -y, tilted down by ``tilt`` rad."""
    return np.array([-1.0, 0.0, 0.0, 0.0, -math.sin(tilt), math.cos(tilt)])


class Stretch(Robot):
    """The Stretch-like robot (see the module docstring); closed-form IK instead of the generic solver."""

    name = "stretch"
    action_spec = STRETCH
    pos_tolerance = 0.005
    rot_tolerance = 0.05
    block_tolerance = 0.03
    move_steps = 30
    settle_steps = 5
    approach_distance = STRETCH_APPROACH
    short_approach_distance = Robot.approach_distance

    @property
    def arm_joints(self) -> tuple[str, ...]:
        return tuple(self.n(j) for j in JOINTS)

    @property
    def home_qpos(self) -> np.ndarray:
        return HOME.copy()

    @property
    def tool_body(self) -> str:
        return self.n("tool")

    # ---- MJCF ------------------------------------------------------------------------------------
    def add_to(self, scene: mj.MJCFScene, pos: Sequence[float], yaw: float, graspables: Sequence[Graspable]) -> None:
        """The robot with its base frame at world ``pos`` turned by ``yaw``, servos, head camera, welds.

        The camera is ``stretch/head_camera``.
        """
        n = self.n
        black, dark = (0.08, 0.08, 0.09, 1), (0.2, 0.2, 0.22, 1)
        alu, grey, cup = (0.75, 0.76, 0.78, 1), (0.45, 0.46, 0.48, 1), (0.15, 0.35, 0.85, 1)
        ghost = {"contype": 0, "conaffinity": 0}  # only the cups touch the kitchen
        # the base, mast and head lie below / behind the head camera: geom group HIDDEN_GROUP, which
        # default renderers skip (cheaper frames); other views show it with ``show_whole_robot``
        unseen = {**ghost, "group": HIDDEN_GROUP}
        bx, by, bz = BASE_HALF
        mx, my = MAST_XY
        seg = ARM_SEG_LEN / 2

        frame = mj.body(scene.worldbody, n("base"), pos=pos, quat=mj.euler_quat(yaw=yaw))
        mj.camera(frame, n("head_camera"), pos=CAMERA_POS, xyaxes=camera_xyaxes(CAMERA_TILT), fovy=CAMERA_FOVY)
        base = mj.body(frame, n("chassis"))
        mj.slide(base, n("base_x"), axis=(1, 0, 0), range_=BASE_RANGE, damping=200, armature=1)
        mj.box(base, n("base_body"), BASE_HALF, pos=(0, 0, BASE_Z), rgba=black, mass=20, **unseen)
        mj.box(base, n("base_top"), (bx - 0.03, by - 0.02, 0.005), pos=(0.02, 0, BASE_Z + bz + 0.005), rgba=dark, **unseen)
        for side, y in (("l", by + 0.01), ("r", -by - 0.01)):
            mj.cylinder(base, n(f"wheel_{side}"), 0.05, 0.015, pos=(0.03, y, 0.05), zaxis=(0, 1, 0), rgba=dark, **unseen)
        mj.box(base, n("mast"), MAST_HALF, pos=(mx, my, MAST_BOTTOM + MAST_HALF[2]), rgba=alu, **unseen)
        mj.box(base, n("head"), (0.05, 0.06, 0.035), pos=HEAD_POS, rgba=black, **unseen)
        mj.box(base, n("head_eyes"), (0.002, 0.045, 0.012), pos=(HEAD_POS[0] + 0.051, HEAD_POS[1], HEAD_POS[2]), rgba=grey, **unseen)

        lift = mj.body(base, n("lift_carriage"), pos=(mx, my, LIFT_Z0))
        mj.slide(lift, n("lift"), axis=(0, 0, 1), range_=LIFT_RANGE, damping=100, armature=1)
        mj.box(lift, n("carriage"), (0.05, 0.065, 0.06), rgba=black, mass=2, **unseen)
        mj.box(lift, n("sleeve"), (0.022, seg, 0.02), pos=(ARM_X - mx, ARM_Y0 - my - seg, 0), rgba=black, mass=0.5, **ghost)

        arm = mj.body(lift, n("arm_link"), pos=(ARM_X - mx, ARM_Y0 - my, 0))
        mj.slide(arm, n("arm"), axis=(0, -1, 0), range_=ARM_RANGE, damping=20, armature=0.5)
        inner = ARM_INNER_LEN / 2
        mj.box(arm, n("arm_inner"), (0.016, inner, 0.015), pos=(0, -ARM_SEG_LEN + inner, 0), rgba=dark, mass=0.5, **ghost)

        wrist = mj.body(arm, n("wrist"), pos=(0, -ARM_SEG_LEN, 0))
        mj.hinge(wrist, n("roll"), axis=ROLL_AXIS, range_=ROLL_RANGE, damping=0.5, armature=0.05)
        mj.cylinder(wrist, n("wrist_geom"), 0.022, WRIST_LEN / 2, pos=(0, -WRIST_LEN / 2, 0), zaxis=(0, 1, 0), rgba=black, mass=0.2, **ghost)

        tool = mj.body(wrist, n("tool"), pos=(0, -WRIST_LEN, 0))
        mj.box(tool, n("palm"), (0.035, 0.01, 0.012), pos=(0, -0.01, 0), rgba=grey, mass=0.1, **ghost)
        for side, x in (("l", CUP_OFFSET), ("r", -CUP_OFFSET)):
            mj.box(tool, n(f"finger_{side}"), (0.006, FINGER_LEN / 2 - 0.01, 0.008), pos=(x, -0.02 - FINGER_LEN / 2, 0), rgba=grey, mass=0.05, **ghost)
            mj.cylinder(tool, n(f"cup_{side}"), CUP_RADIUS, CUP_HALF, pos=(x, -FINGER_LEN - CUP_HALF, 0), zaxis=(0, 1, 0), rgba=cup, mass=0.02, friction=(1.2, 0.01, 0.001))
        mj.site(tool, n("ee"), pos=(0, -FINGER_LEN - 2 * CUP_HALF, 0), quat=_mat_quat(R_ROLL0))

        # near critical damping (kv + joint damping ~ 2 sqrt(kp m)): settles in ~50 ms, lags ~1 cm at full speed
        for joint, kp, kv, rng, force in (
            ("base_x", 20000, 1200, BASE_RANGE, 1500),
            ("lift", 20000, 500, LIFT_RANGE, 1000),
            ("arm", 8000, 150, ARM_RANGE, 400),
            ("roll", 60, 3, ROLL_RANGE, 20),
        ):
            mj.position_actuator(scene.actuator, n(joint), n(joint), kp=kp, kv=kv, ctrlrange=rng, forcerange=(-force, force))
        self.add_grasp_welds(scene, n("tool"), graspables)

    # ---- binding ------------------------------------------------------------------------------------
    def bind(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        super().bind(model, data)
        self.cup_geoms = tuple(model.geom(self.n(f"cup_{s}")).id for s in ("l", "r"))
        self.tool_id = model.body(self.n("tool")).id

    # ---- rotations and IK ---------------------------------------------------------------------------
    def rotation_matrix(self, rotation: Sequence[float]) -> np.ndarray:
        """Roll only (pitch is unused on the Stretch): a turn of the cups about the arm axis."""
        return roll_rotation(float(rotation[0]))

    def solve_ik(self, pos_base: np.ndarray, R_base: np.ndarray | None, q_init: np.ndarray | None = None) -> IKResult:
        """Closed form (:func:`stretch_ik`); ``R_base`` None keeps the current roll."""
        if R_base is None:
            roll, rot_err = float(self.arm_qpos[3]), 0.0
        else:
            roll, rot_err = nearest_roll(R_base)
        sol = stretch_ik(pos_base, roll)
        pos_err = float(np.linalg.norm(forward_kinematics(sol.qpos) - np.asarray(pos_base, dtype=np.float64)))
        if R_base is not None:
            rot_err = max(rot_err, abs(sol.qpos[3] - roll))
        ok = pos_err < self.pos_tolerance and rot_err < self.rot_tolerance
        return IKResult(sol.qpos, bool(ok), pos_err, float(rot_err), 1)

    # ---- motion -------------------------------------------------------------------------------------
    #: at most this many settling steps after a ramp
    max_settle_steps = 60

    def drive_to(self, q_target: np.ndarray, steps: int | None = None, settle: int | None = None) -> None:
        """Ramp the set-points to ``q_target`` no faster than :data:`MAX_SPEED` (and over at least
        ``steps`` steps), then settle for ``settle`` steps and on until the joints are within
        ``pos_tolerance`` of their set-points or at rest (at most :attr:`max_settle_steps` more)."""
        m, d = self.model, self.data
        q_target = np.clip(np.asarray(q_target, dtype=np.float64), self.qlo, self.qhi)
        dist = np.abs(q_target - d.ctrl[self.act_ids])
        needed = int(math.ceil(float(np.max(dist / MAX_SPEED)) / m.opt.timestep))
        steps = max(self.move_steps if steps is None else steps, needed)
        super().drive_to(q_target, steps, self.settle_steps if settle is None else settle)
        if settle == 0:
            return
        stride = self.control_stride
        for _ in range(self.max_settle_steps // stride):
            # done when at the set-points, or at rest short of them (held by a constraint or a contact)
            if np.max(np.abs(d.qpos[self.qadr] - q_target)) < self.pos_tolerance * 0.5:
                break
            if np.max(np.abs(d.qvel[self.dadr])) < SETTLED_SPEED:
                break
            mujoco.mj_step(m, d, nstep=stride)

    # ---- suction ------------------------------------------------------------------------------------
    def open_gripper(self, set_state: bool = False) -> None:
        """Suction off: let go of what is held (nothing to move: the cups are rigid)."""
        self.release()

    def sealed_body(self) -> str | None:
        """The graspable body a cup seals on (see the module docstring), or None."""
        m, d = self.model, self.data
        approach = d.site_xmat[self.site_id].reshape(3, 3)[:, 2].copy()
        geomid = np.zeros(1, dtype=np.int32)
        normal = np.zeros(3)
        for g in self.cup_geoms:
            # from the cup's centre (half a cup behind its face), so a cup pressed into a surface still sees it
            origin = d.geom_xpos[g].copy()
            dist = mujoco.mj_ray(m, d, origin, approach, None, True, self.tool_id, geomid, normal)
            if dist < 0 or dist - CUP_HALF > SUCTION_REACH:
                continue
            if float(-normal @ approach) < math.cos(SUCTION_MAX_TILT):
                continue
            body = self.graspable_of(int(m.geom_bodyid[geomid[0]]))
            if body is not None:
                return body
        return None

    def grasp(self) -> str | None:
        """Suction on: attach the graspable body a cup touches, else None (a failed grasp)."""
        mujoco.mj_forward(self.model, self.data)
        body = self.sealed_body()
        if body is not None:
            self.attach(body)
        return body


def _mat_quat(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(R, dtype=np.float64).reshape(-1))
    return q
