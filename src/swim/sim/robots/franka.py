"""A Franka-Emika-Panda-like 7-DoF arm with a parallel two-finger gripper, from primitives.

Kinematics are the published Panda ones (Craig's modified DH parameters from Franka's documentation;
link offsets in metres, joint limits in rad)::

    joint   a        d       alpha    limits
    1       0        0.333   0        [-2.8973, 2.8973]
    2       0        0       -pi/2    [-1.7628, 1.7628]
    3       0        0.316   pi/2     [-2.8973, 2.8973]
    4       0.0825   0       pi/2     [-3.0718, -0.0698]
    5       -0.0825  0.384   -pi/2    [-2.8973, 2.8973]
    6       0        0       pi/2     [-0.0175, 3.7525]
    7       0.088    0       pi/2     [-2.8973, 2.8973]
    flange  0        0.107   0

The hand sits on the flange turned by -pi/4 about its axis, as on the real robot; the fingers slide
0..40 mm each along the hand's y axis, and the end-effector site ``franka/ee`` lies between the
finger pads, 0.1034 m beyond the flange (the Panda's TCP). Links are capsules (visual only: the arm
does not collide, so planning needs no collision checks); the hand, fingers and pads collide with
the world. The links have gravity compensation, like the real arm's controller, and each joint is a
stiff position servo (the role of the real robot's impedance controller).

Rotations: ``R(roll, pitch) = Ry(pi + pitch) @ Rz(pi + roll)`` in the base frame (x forward, z up).
(0, 0) is a top-down gripper (approach -z, fingers closing along base y); pitch -pi/2 approaches
horizontally along +x; roll turns the gripper about its approach axis.
"""

from __future__ import annotations

import math
from typing import Sequence

import mujoco
import numpy as np

from swim.actions import FRANKA
from swim.sim import mjcf
from swim.sim.robots.base import Graspable, Robot

#: (a, d, alpha, lower, upper) per joint, Panda modified DH
PANDA_DH = (
    (0.0, 0.333, 0.0, -2.8973, 2.8973),
    (0.0, 0.0, -math.pi / 2, -1.7628, 1.7628),
    (0.0, 0.316, math.pi / 2, -2.8973, 2.8973),
    (0.0825, 0.0, math.pi / 2, -3.0718, -0.0698),
    (-0.0825, 0.384, -math.pi / 2, -2.8973, 2.8973),
    (0.0, 0.0, math.pi / 2, -0.0175, 3.7525),
    (0.088, 0.0, math.pi / 2, -2.8973, 2.8973),
)
FLANGE_D = 0.107
TCP_OFFSET = 0.1034  # flange -> between the finger pads
FINGER_TRAVEL = 0.04  # m per finger
LINK_RADII = (0.065, 0.06, 0.06, 0.055, 0.055, 0.05, 0.045)

#: shoulder -> TCP distance bound (upper arm + forearm with their offsets, wrist, flange, TCP), m
MAX_REACH = 0.316 + 0.384 + 2 * 0.0825 + 0.088 + FLANGE_D + TCP_OFFSET

#: last-resort IK seeds: fixed (seeded) joint configurations inside the limits
N_FIXED_SEEDS = 4
_FIXED_SEEDS = [
    np.array([lo + (hi - lo) * f for (_, _, _, lo, hi), f in zip(PANDA_DH, row)])
    for row in np.random.default_rng(7).uniform(0.2, 0.8, size=(N_FIXED_SEEDS, 7))
]

WHITE = (0.93, 0.93, 0.92, 1.0)
DARK = (0.18, 0.18, 0.2, 1.0)
PAD = (0.25, 0.25, 0.28, 1.0)
#: collision classes: the world is contype 1 / conaffinity 1; gripper parts touch the world, not each other
GRIPPER_COLLISION = {"contype": 2, "conaffinity": 1}
NO_COLLISION = {"contype": 0, "conaffinity": 0}


def franka_rotation(rotation: Sequence[float]) -> np.ndarray:
    """(3, 3) base-frame hand orientation (z = approach, y = finger axis) for an action's (roll, pitch): pitch 0 points
    the hand straight down, roll 0 turns it as at home (about its axis, the gripper is symmetric under pi)."""
    roll, pitch = float(rotation[0]) + math.pi, float(rotation[1])
    cp, sp = math.cos(math.pi + pitch), math.sin(math.pi + pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    Rz = np.array([[cr, -sr, 0.0], [sr, cr, 0.0], [0.0, 0.0, 1.0]])
    return Ry @ Rz


def _dh_pose(a: float, d: float, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """Body pos (3,) and quat (4,) of a modified-DH link frame in its parent: RotX(alpha) TransX(a) TransZ(d)."""
    pos = np.array([a, -d * math.sin(alpha), d * math.cos(alpha)])
    return pos, mjcf.axis_angle_quat((1, 0, 0), alpha)


class Franka(Robot):
    """The Franka-like arm (see the module docstring). MJCF names start with ``franka/``."""

    name = "franka"
    action_spec = FRANKA
    close_steps = 20  # physics steps the fingers get to close
    grip_force = 40.0  # N, finger servo force limit
    # a 5 cm piece of a held move turns a joint by < 0.7 rad on its own IK branch, and by 2-5 rad when the
    # solver falls back to another seed: that swing made the held knife blow MuJoCo up (docs/sim.md)
    max_held_joint_step = 1.0
    # home: the Panda "ready" pose, gripper pointing down above the counter, out of the camera's way
    _HOME = np.array([0.0, -0.6, 0.0, -2.4, 0.0, 1.8, math.pi / 4])

    @property
    def arm_joints(self) -> tuple[str, ...]:
        return tuple(self.n(f"joint{i}") for i in range(1, 8))

    @property
    def home_qpos(self) -> np.ndarray:
        return self._HOME.copy()

    def add_to(self, scene: mjcf.MJCFScene, pos: Sequence[float], yaw: float, graspables: Sequence[Graspable]) -> None:
        n = self.n
        base = mjcf.body(scene.worldbody, n("base"), pos=pos, quat=mjcf.axis_angle_quat((0, 0, 1), yaw))
        mjcf.cylinder(base, n("base_plate"), 0.09, half_length=0.02, pos=(0, 0, 0.02), rgba=DARK, **NO_COLLISION)
        mjcf.capsule(base, n("link0"), LINK_RADII[0], fromto=(0, 0, 0.05, 0, 0, 0.2), rgba=WHITE, **NO_COLLISION)
        parent = base
        for i, (a, d, alpha, lo, hi) in enumerate(PANDA_DH, start=1):
            p, q = _dh_pose(a, d, alpha)
            link = mjcf.body(parent, n(f"link{i}"), pos=p, quat=q, gravcomp=1)
            mjcf.hinge(link, n(f"joint{i}"), axis=(0, 0, 1), range_=(lo, hi), damping=2.0, armature=0.1)
            mjcf.cylinder(link, None, LINK_RADII[i - 1] + 0.004, half_length=0.05, rgba=DARK, mass=0.8, **NO_COLLISION)
            if i < 7:
                a_next, d_next, alpha_next = PANDA_DH[i][:3]
                child, _ = _dh_pose(a_next, d_next, alpha_next)
            else:
                child = np.array([0.0, 0.0, FLANGE_D])
            if np.linalg.norm(child) > 1e-6:
                mjcf.capsule(link, None, LINK_RADII[i - 1], fromto=(0, 0, 0, *child), rgba=WHITE, mass=0.5, **NO_COLLISION)
            if i == 1:
                mjcf.capsule(link, None, LINK_RADII[0], fromto=(0, 0, -0.14, 0, 0, 0), rgba=WHITE, mass=0.5, **NO_COLLISION)
            parent = link
        hand = mjcf.body(parent, n("hand"), pos=(0, 0, FLANGE_D), quat=mjcf.axis_angle_quat((0, 0, 1), -math.pi / 4), gravcomp=1)
        mjcf.box(hand, n("hand_box"), (0.025, 0.095, 0.025), pos=(0, 0, 0.03), rgba=WHITE, mass=0.6, **GRIPPER_COLLISION)
        for side, sign in (("left", 1.0), ("right", -1.0)):
            finger = mjcf.body(hand, n(f"{side}_finger"), pos=(0, 0, 0.0584), gravcomp=1)
            mjcf.slide(finger, n(f"finger_{side}"), axis=(0, sign, 0), range_=(0.0, FINGER_TRAVEL), damping=20.0, armature=0.01)
            mjcf.box(finger, None, (0.01, 0.006, 0.02), pos=(0, sign * 0.012, 0.012), rgba=DARK, mass=0.03, **NO_COLLISION)
            mjcf.box(
                finger,
                n(f"{side}_pad"),
                (0.009, 0.006, 0.018),
                pos=(0, sign * 0.006, 0.0450),
                rgba=PAD,
                mass=0.02,
                friction=(1.5, 0.02, 0.002),
                condim=4,
                **GRIPPER_COLLISION,
            )
        mjcf.site(hand, n("ee"), pos=(0, 0, TCP_OFFSET))
        for i, (_, _, _, lo, hi) in enumerate(PANDA_DH, start=1):
            # critically damped servos (kv in the actuator is integrated implicitly: stable at 5 ms)
            big = i <= 4
            mjcf.position_actuator(scene.actuator, n(f"joint{i}"), n(f"joint{i}"), kp=2500.0 if big else 1200.0, kv=80.0 if big else 30.0, ctrlrange=(lo, hi))
        for side in ("left", "right"):
            mjcf.position_actuator(
                scene.actuator, n(f"finger_{side}"), n(f"finger_{side}"), kp=800.0, ctrlrange=(0.0, FINGER_TRAVEL), forcerange=(-self.grip_force, self.grip_force)
            )
        self.add_grasp_welds(scene, n("hand"), graspables)

    def bind(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        super().bind(model, data)
        self.finger_act = np.array([model.actuator(self.n(f"finger_{s}")).id for s in ("left", "right")])
        self.finger_qadr = np.array([model.joint(self.n(f"finger_{s}")).qposadr[0] for s in ("left", "right")])
        self.pad_geoms = {s: model.geom(self.n(f"{s}_pad")).id for s in ("left", "right")}

    def ik_seeds(self, pos_base: np.ndarray, R_base: np.ndarray | None) -> list[np.ndarray]:
        """Home turned towards the target (joint 1 = its azimuth) with the wrist pitched as the target
        asks, home itself, then a few fixed joint configurations spread over the joint ranges (so a
        hard target costs at most :data:`N_FIXED_SEEDS` more tries, the same ones every time)."""
        toward = self.home_qpos
        toward[0] = float(np.clip(math.atan2(pos_base[1], pos_base[0]), -2.8, 2.8))
        seeds = [toward]
        if R_base is not None:
            approach = np.asarray(R_base)[:, 2]
            pitch = -math.atan2(float(np.hypot(approach[0], approach[1])), float(-approach[2]))
            if pitch < -0.3:
                pitched = toward.copy()
                pitched[3] = -2.0
                pitched[5] = float(np.clip(1.8 + pitch + 0.4, self.qlo[5], self.qhi[5]))
                seeds.append(pitched)
        seeds.append(self.home_qpos)
        seeds.extend(_FIXED_SEEDS)
        return seeds

    def may_reach(self, pos_base: np.ndarray) -> bool:
        """False when the point is farther from the shoulder than the arm plus the hand can stretch."""
        shoulder = np.array([0.0, 0.0, PANDA_DH[0][1]])
        return float(np.linalg.norm(pos_base - shoulder)) < MAX_REACH

    def rotation_matrix(self, rotation: Sequence[float]) -> np.ndarray:
        return franka_rotation(rotation)

    def open_gripper(self, set_state: bool = False) -> None:
        self.release()
        self.data.ctrl[self.finger_act] = FINGER_TRAVEL
        if set_state:
            self.data.qpos[self.finger_qadr] = FINGER_TRAVEL
        else:
            mujoco.mj_step(self.model, self.data, nstep=self.close_steps // 2)

    @property
    def finger_opening(self) -> float:
        """m between the pads."""
        return float(np.sum(self.data.qpos[self.finger_qadr]))

    def grasp(self) -> str | None:
        # ramp the fingers shut (~2 mm per step): a step change would let the pads tunnel through thin objects
        start = self.data.ctrl[self.finger_act].copy()
        n = max(1, self.close_steps // self.control_stride)
        for k in range(1, n + 1):
            self.data.ctrl[self.finger_act] = start * (1.0 - k / n)
            mujoco.mj_step(self.model, self.data, nstep=self.control_stride)
        mujoco.mj_step(self.model, self.data, nstep=self.control_stride)
        touched = self.touching()
        both = touched["left"] & touched["right"]
        if not both:
            return None
        body = sorted(both)[0]
        self.attach(body)
        return body

    def touching(self) -> dict[str, set[str]]:
        """Graspable bodies each finger pad is in contact with now: {"left": {...}, "right": {...}}."""
        m, d = self.model, self.data
        out: dict[str, set[str]] = {"left": set(), "right": set()}
        pad_side = {g: s for s, g in self.pad_geoms.items()}
        for g1, g2 in zip(d.contact.geom1[: d.ncon].tolist(), d.contact.geom2[: d.ncon].tolist()):
            for mine, other in ((g1, g2), (g2, g1)):
                side = pad_side.get(int(mine))
                if side is None:
                    continue
                body = self.graspable_of(int(m.geom_bodyid[other]))
                if body is not None:
                    out[side].add(body)
        return out
