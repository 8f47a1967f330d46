"""The robot interface every simulated swim robot implements, and the machinery they share.

A :class:`Robot` contributes its MJCF (body tree under a base body, joint position actuators, an
end-effector site and one inactive grasp weld per graspable body) to an :class:`~swim.sim.mjcf.MJCFScene`,
is bound to the compiled model (:meth:`Robot.bind`) and then moves through *simulated physics*:
targets are solved by inverse kinematics on a scratch ``MjData`` (the world's state is untouched),
then the joint servos' set-points are ramped there while ``mj_step`` runs.

Frames. Every pose a robot takes or returns is in its **base frame** (the body ``<name>/base``), the
frame the camera extrinsics are expressed in. That body must not move during an episode (a mobile
base drives a child of it: ``<name>/base`` is the odometry frame at reset), since targets, the ee
pose and ``T_base_cam`` are all read in it. The end-effector site ``<name>/ee`` sits where the
gripper grasps (between the finger pads, or on the suction cup face); its local +z is the approach
direction (from the wrist towards the object) and its local +y the axis the fingers close along.

Rotations. An action's rotation (roll, pitch) (:data:`swim.actions.ROTATION_VALUES`) maps to a
site orientation by :meth:`Robot.rotation_matrix`; each robot documents its mapping.

Grasping (modelling choice). Contact-only grasps of small objects at a 5 ms step are fragile, so a
grasp is decided physically and then made rigid: the gripper closes (fingers, or the suction cup is
pressed), and *only if* the object's geoms touch the gripper's pad geoms as a real grasp would (both
fingers; the cup face) a weld constraint between the gripper and the object is switched on with the
current relative pose. Nothing between the fingers means no weld: the grasp fails. Articulated parts
(door handles) are held with a position-only weld (``torquescale = 0``): the handle may turn in the
hand, as a pinched handle does.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Sequence

import mujoco
import numpy as np

from swim.actions import RobotActionSpec
from swim.errors import SwimError
from swim.sim import mjcf


class SimError(SwimError, RuntimeError):
    """A simulation set-up error (a model without the expected names, a goal the oracle cannot reach)."""


@dataclass(frozen=True)
class Graspable:
    """A body the robot may hold. ``rigid=False``: held by position only (door handles)."""

    body: str
    rigid: bool = True


@dataclass(frozen=True)
class IKResult:
    """Inverse kinematics of one target. ``qpos`` (n_arm,) are the arm joints (clipped to limits)."""

    qpos: np.ndarray
    reachable: bool  # both errors under the robot's tolerances
    pos_error: float  # m, site position error at ``qpos``
    rot_error: float  # rad, site orientation error at ``qpos``
    iterations: int


@dataclass(frozen=True)
class MoveResult:
    """What a physical move did: ``outcome`` is ``ok``, ``unreachable`` (IK failed; the robot did not
    move) or ``blocked`` (it moved, but ended farther than ``block_tolerance`` from the target)."""

    outcome: str
    pos_error: float  # m, after the move (for ``unreachable``: the IK residual)
    ik: IKResult


def interpolate_rotation(R0: np.ndarray, R1: np.ndarray, t: float) -> np.ndarray:
    """(3, 3) rotation a fraction ``t`` of the way from ``R0`` to ``R1`` (geodesic, like slerp)."""
    q0, q1, w = np.zeros(4), np.zeros(4), np.zeros(3)
    mujoco.mju_mat2Quat(q0, np.asarray(R0, dtype=np.float64).reshape(-1))
    mujoco.mju_mat2Quat(q1, np.asarray(R1, dtype=np.float64).reshape(-1))
    mujoco.mju_subQuat(w, q1, q0)  # q1 = q0 * exp(w), w in q0's frame
    mujoco.mju_quatIntegrate(q0, w, t)
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, q0)
    return out.reshape(3, 3)


class Robot(ABC):
    """Base of the simulated robots. Subclasses set the class attributes and the abstract methods.

    Life cycle: ``add_to(scene, ...)`` -> compile -> ``bind(model, data)`` -> ``home()`` -> moves.
    """

    name: str  # "franka", "stretch"; prefixes every MJCF name of the robot ("franka/base")
    action_spec: RobotActionSpec  # swim.actions.FRANKA / STRETCH
    #: IK tolerances
    pos_tolerance: float = 0.005  # m
    rot_tolerance: float = 0.05  # rad
    ik_iterations: int = 60
    ik_damping: float = 0.05
    #: a grasp first goes to this far behind the target along the approach axis (m)
    approach_distance: float = 0.08
    #: the standoff used instead when the pre-grasp point at ``approach_distance`` is out of reach (None: none)
    short_approach_distance: float | None = None
    #: a move ending farther than this from its target is ``blocked``
    block_tolerance: float = 0.03  # m
    #: physics steps of one move: the set-point ramp, then settling with the final set-point
    move_steps: int = 30
    settle_steps: int = 10
    #: steps per Python-side set-point update (``mj_step(nstep=...)`` in between)
    control_stride: int = 5
    #: while holding something, a piece of a move whose IK solution turns any joint by more than this
    #: (rad) is unreachable: the solver has jumped to another arm configuration, and driving there would
    #: whip the held body around the hand (None: no limit)
    max_held_joint_step: float | None = None

    def __init__(self) -> None:
        self.model: mujoco.MjModel | None = None
        self.data: mujoco.MjData | None = None
        self._holding: str | None = None
        self.rotation_target = np.eye(3)  # base-frame site orientation the robot last moved to

    # ---- MJCF -------------------------------------------------------------------------------------
    @abstractmethod
    def add_to(self, scene: mjcf.MJCFScene, pos: Sequence[float], yaw: float, graspables: Sequence[Graspable]) -> None:
        """Append the robot (base body at world ``pos`` turned by ``yaw`` rad, actuators, ee site) and one
        inactive weld per graspable (:meth:`add_grasp_welds`) to ``scene``."""

    def add_grasp_welds(self, scene: mjcf.MJCFScene, gripper_body: str, graspables: Sequence[Graspable]) -> None:
        """One inactive weld ``<name>/grasp/<body>`` between ``gripper_body`` and each graspable body."""
        for g in graspables:
            mjcf.weld(scene.equality, f"{self.name}/grasp/{g.body}", gripper_body, g.body, active=False, torquescale=1.0 if g.rigid else 0.0)

    def n(self, local: str) -> str:
        """The MJCF name of one of the robot's elements: ``n("ee") == "franka/ee"``."""
        return f"{self.name}/{local}"

    # ---- binding ------------------------------------------------------------------------------------
    @property
    @abstractmethod
    def arm_joints(self) -> tuple[str, ...]:
        """MJCF names of the joints IK moves (each driven by the actuator of the same name)."""

    @property
    @abstractmethod
    def home_qpos(self) -> np.ndarray:
        """(n_arm,) the arm joints at home (gripper open, camera view clear)."""

    def bind(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Resolve ids in the compiled ``model``; ``data`` is the world's state the robot acts on."""
        self.model, self.data = model, data
        try:
            self.base_id = model.body(self.n("base")).id
            self.site_id = model.site(self.n("ee")).id
            joints = [model.joint(j) for j in self.arm_joints]
            self.act_ids = np.array([model.actuator(j).id for j in self.arm_joints])
        except KeyError as exc:
            raise SimError(f"robot {self.name}: the model lacks {exc}; was it built with {type(self).__name__}.add_to?") from exc
        self.qadr = np.array([j.qposadr[0] for j in joints])
        self.dadr = np.array([j.dofadr[0] for j in joints])
        self.qlo = np.array([j.range[0] for j in joints])
        self.qhi = np.array([j.range[1] for j in joints])
        self.welds: dict[str, int] = {}
        prefix = self.n("grasp/")
        for i in range(model.neq):
            name = model.equality(i).name
            if name.startswith(prefix):
                self.welds[name[len(prefix):]] = i
        self._graspable_ids = {model.body(b).id: b for b in self.welds}
        self._scratch = mujoco.MjData(model)
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))

    # ---- state --------------------------------------------------------------------------------------
    def home(self) -> None:
        """Put the arm at :attr:`home_qpos` (positions, servo set-points, zero velocity), gripper open, nothing held."""
        d = self.data
        d.qpos[self.qadr] = self.home_qpos
        d.qvel[self.dadr] = 0.0
        d.ctrl[self.act_ids] = self.home_qpos
        self.release()
        self.open_gripper(set_state=True)
        mujoco.mj_forward(self.model, d)
        self.rotation_target = self.ee_pose()[1]

    @property
    def holding(self) -> str | None:
        """Name of the body held (its grasp weld is on), or None."""
        return self._holding

    @property
    def arm_qpos(self) -> np.ndarray:
        return self.data.qpos[self.qadr].copy()

    def T_world_base(self) -> np.ndarray:
        """(4, 4) pose of the robot base in the world."""
        T = np.eye(4)
        T[:3, :3] = self.data.xmat[self.base_id].reshape(3, 3)
        T[:3, 3] = self.data.xpos[self.base_id]
        return T

    def to_base(self, p_world: np.ndarray) -> np.ndarray:
        """World point(s) (..., 3) -> base frame."""
        R, t = self.data.xmat[self.base_id].reshape(3, 3), self.data.xpos[self.base_id]
        return (np.asarray(p_world) - t) @ R

    def to_world(self, p_base: np.ndarray) -> np.ndarray:
        """Base-frame point(s) (..., 3) -> world."""
        R, t = self.data.xmat[self.base_id].reshape(3, 3), self.data.xpos[self.base_id]
        return np.asarray(p_base) @ R.T + t

    def ee_pose(self, data: mujoco.MjData | None = None) -> tuple[np.ndarray, np.ndarray]:
        """End-effector site pose in the base frame: position (3,), rotation (3, 3)."""
        d = self.data if data is None else data
        Rb = d.xmat[self.base_id].reshape(3, 3)
        p = (d.site_xpos[self.site_id] - d.xpos[self.base_id]) @ Rb
        R = Rb.T @ d.site_xmat[self.site_id].reshape(3, 3)
        return p, R

    # ---- rotations ----------------------------------------------------------------------------------
    @abstractmethod
    def rotation_matrix(self, rotation: Sequence[float]) -> np.ndarray:
        """(3, 3) base-frame ee-site orientation for an action's (roll, pitch) (unused axes ignored)."""

    # ---- inverse kinematics -----------------------------------------------------------------------
    def solve_ik(self, pos_base: np.ndarray, R_base: np.ndarray | None, q_init: np.ndarray | None = None) -> IKResult:
        """Damped least squares on ``mj_jacSite`` for the site at ``pos_base`` (3,) with orientation
        ``R_base`` (3, 3) (None: position only), from ``q_init`` (default: the current arm joints),
        then from each of :meth:`ik_seeds` until one converges (the best attempt is returned if none
        does). Runs on a scratch MjData; the world is untouched."""
        start = self.arm_qpos if q_init is None else np.asarray(q_init, dtype=np.float64)
        if not self.may_reach(np.asarray(pos_base, dtype=np.float64)):
            return IKResult(start.copy(), False, math.inf, math.inf, 0)
        best: IKResult | None = None
        for q0 in [start, *self.ik_seeds(np.asarray(pos_base, dtype=np.float64), R_base)]:
            res = self._solve_ik_from(pos_base, R_base, q0)
            if res.reachable:
                return res
            if best is None or res.pos_error + 0.1 * res.rot_error < best.pos_error + 0.1 * best.rot_error:
                best = res
        assert best is not None
        return best

    def ik_seeds(self, pos_base: np.ndarray, R_base: np.ndarray | None) -> list[np.ndarray]:
        """Further IK starting points (n_arm,) tried in order after the first fails; default: home."""
        return [self.home_qpos]

    def may_reach(self, pos_base: np.ndarray) -> bool:
        """A cheap necessary condition for reachability (False: certainly out of reach); default: True."""
        return True

    def _solve_ik_from(self, pos_base: np.ndarray, R_base: np.ndarray | None, q: np.ndarray) -> IKResult:
        m, s = self.model, self._scratch
        s.qpos[:] = self.data.qpos
        Rb = self.data.xmat[self.base_id].reshape(3, 3)
        tb = self.data.xpos[self.base_id]
        target_p = Rb @ np.asarray(pos_base, dtype=np.float64) + tb
        target_R = None if R_base is None else Rb @ np.asarray(R_base, dtype=np.float64)
        q = np.clip(q, self.qlo, self.qhi)
        n_rows = 3 if target_R is None else 6
        err = np.zeros(n_rows)
        quat_t, quat_c, quat_e = np.zeros(4), np.zeros(4), np.zeros(4)
        if target_R is not None:
            mujoco.mju_mat2Quat(quat_t, target_R.reshape(-1))
        damp = self.ik_damping**2 * np.eye(n_rows)
        jac = np.zeros((n_rows, m.nv))
        sol = np.zeros(n_rows)
        jacp, jacr = jac[:3], (jac[3:] if target_R is not None else self._jacr)
        dadr, qadr, site = self.dadr, self.qadr, self.site_id
        p_tol, r_tol = self.pos_tolerance * 0.5, self.rot_tolerance * 0.5
        pe = re = math.inf
        it = 0
        last = math.inf
        for it in range(1, self.ik_iterations + 1):
            s.qpos[qadr] = q
            mujoco.mj_kinematics(m, s)
            err[:3] = target_p - s.site_xpos[site]
            pe = math.sqrt(err[0] * err[0] + err[1] * err[1] + err[2] * err[2])
            re = 0.0
            if target_R is not None:
                mujoco.mju_mat2Quat(quat_c, s.site_xmat[site])
                mujoco.mju_negQuat(quat_e, quat_c)
                mujoco.mju_mulQuat(quat_e, quat_t, quat_e)
                mujoco.mju_quat2Vel(err[3:], quat_e, 1.0)
                re = math.sqrt(err[3] * err[3] + err[4] * err[4] + err[5] * err[5])
            if pe < p_tol and re < r_tol:
                break
            if it % 10 == 0:  # stalled (a joint limit, out of reach): give this start up
                score = pe + 0.1 * re
                if score > 0.98 * last:
                    break
                last = score
            mujoco.mj_comPos(m, s)
            mujoco.mj_jacSite(m, s, jacp, jacr, site)
            J = jac[:, dadr]
            A_ = J @ J.T + damp
            # Cholesky through MuJoCo: numpy's solve costs more in call overhead than in arithmetic here
            mujoco.mju_cholFactor(A_, 0.0)
            mujoco.mju_cholSolve(sol, A_, err)
            dq = J.T @ sol
            step = np.abs(dq).max()
            if step > 0.5:  # keep linearisation steps small
                dq *= 0.5 / step
            q = np.minimum(np.maximum(q + dq, self.qlo), self.qhi)
        ok = pe < self.pos_tolerance and re < self.rot_tolerance
        return IKResult(q.copy(), bool(ok), pe, re, it)

    # ---- motion -----------------------------------------------------------------------------------
    def drive_to(self, q_target: np.ndarray, steps: int | None = None, settle: int | None = None) -> None:
        """Ramp the arm servos' set-points linearly from the current set-points to ``q_target`` over
        ``steps`` physics steps, then hold for ``settle`` steps (the world simulates meanwhile)."""
        steps = self.move_steps if steps is None else steps
        settle = self.settle_steps if settle is None else settle
        m, d = self.model, self.data
        q0 = d.ctrl[self.act_ids].copy()
        q_target = np.clip(q_target, self.qlo, self.qhi)
        n_chunks = max(1, steps // self.control_stride)
        for k in range(1, n_chunks + 1):
            d.ctrl[self.act_ids] = q0 + (q_target - q0) * (k / n_chunks)
            mujoco.mj_step(m, d, nstep=self.control_stride)
        if settle > 0:
            mujoco.mj_step(m, d, nstep=settle)

    def move_to(self, pos_base: np.ndarray, R_base: np.ndarray | None = None, segments: int = 1, steps: int | None = None, settle: int | None = None) -> MoveResult:
        """Move the ee site to ``pos_base`` (3,) at ``R_base`` (default: keep :attr:`rotation_target`).

        ``segments > 1`` follows the straight line from the current site position (and turns
        from the current orientation) in that many IK-solved pieces: used while holding something,
        so a door handle travels as commanded, and on the way to a pre-grasp pose, so the hand does
        not sweep through the scene as a joint-space move would.
        Every piece is solved before the robot moves: if any is unreachable the robot stays put. While
        holding, so is a piece that needs another arm configuration (:attr:`max_held_joint_step`).
        """
        R = self.rotation_target if R_base is None else np.asarray(R_base, dtype=np.float64)
        start, R_start = self.ee_pose()
        goal = np.asarray(pos_base, dtype=np.float64)
        plan: list[np.ndarray] = []
        q = self.arm_qpos
        ik = None
        for k in range(1, segments + 1):
            t = k / segments
            R_k = R if k == segments else interpolate_rotation(R_start, R, t)
            ik = self.solve_ik(start + (goal - start) * t, R_k, q_init=q)
            if not ik.reachable or self._flips(q, ik.qpos):
                return MoveResult("unreachable", ik.pos_error, ik)
            plan.append(ik.qpos)
            q = ik.qpos
        steps = self.move_steps if steps is None else steps
        settle = self.settle_steps if settle is None else settle
        for k, qk in enumerate(plan):
            last = k == len(plan) - 1
            self.drive_to(qk, max(self.control_stride, steps // len(plan)), settle if last else 0)
        self.rotation_target = R.copy()
        err = float(np.linalg.norm(self.ee_pose()[0] - goal))
        return MoveResult("ok" if err <= self.block_tolerance else "blocked", err, ik)

    def _flips(self, q_from: np.ndarray, q_to: np.ndarray) -> bool:
        """True when holding and some joint turns more than :attr:`max_held_joint_step` from ``q_from`` to ``q_to``."""
        limit = self.max_held_joint_step
        return limit is not None and self.holding is not None and float(np.abs(q_to - q_from).max()) > limit

    # ---- gripping ---------------------------------------------------------------------------------
    @abstractmethod
    def open_gripper(self, set_state: bool = False) -> None:
        """Open the gripper / stop suction (``set_state``: jump there instead of simulating)."""

    @abstractmethod
    def grasp(self) -> str | None:
        """Close the gripper (simulated), and attach what it physically grips (:meth:`attach`).
        Returns the body held, or None for a failed grasp (the gripper stays closed on nothing)."""

    def attach(self, body: str) -> None:
        """Switch on the grasp weld of ``body`` at the current relative pose (gripper body -> object)."""
        eq = self.welds[body]
        m, d = self.model, self.data
        b1, b2 = m.eq_obj1id[eq], m.eq_obj2id[eq]
        # weld data: anchor point in body2's frame (3), the same point in body1's frame (3), the
        # relative orientation body1 -> body2 (4), torquescale. The anchor is the grasp point (the ee
        # site), so a position-only weld pins the handle at the fingers, not the door at its hinge.
        point = d.site_xpos[self.site_id]
        R1, R2 = d.xmat[b1].reshape(3, 3), d.xmat[b2].reshape(3, 3)
        q1_inv, rel_quat = np.zeros(4), np.zeros(4)
        mujoco.mju_negQuat(q1_inv, d.xquat[b1])
        mujoco.mju_mulQuat(rel_quat, q1_inv, d.xquat[b2])
        m.eq_data[eq, 0:3] = R2.T @ (point - d.xpos[b2])
        m.eq_data[eq, 3:6] = R1.T @ (point - d.xpos[b1])
        m.eq_data[eq, 6:10] = rel_quat
        d.eq_active[eq] = 1
        self._holding = body

    def release(self) -> None:
        """Switch every grasp weld off (nothing held)."""
        if self.data is not None:
            for eq in self.welds.values():
                self.data.eq_active[eq] = 0
        self._holding = None

    def graspable_bodies(self) -> tuple[str, ...]:
        return tuple(self.welds)

    def graspable_of(self, body_id: int) -> str | None:
        """The graspable body ``body_id`` belongs to (itself or an ancestor), or None."""
        m = self.model
        while body_id > 0:
            if body_id in self._graspable_ids:
                return self._graspable_ids[body_id]
            body_id = int(m.body_parentid[body_id])
        return None
