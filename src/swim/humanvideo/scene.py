"""One kitchen with a hand in MuJoCo: set the hand, the fingers, the objects and the head camera, read contacts.

Everything is kinematic: poses are set through joint positions and ``mj_forward`` computes the body poses
and the contacts (MuJoCo's collision detector), which are the ground truth of who touches what.
"""

from __future__ import annotations

import copy
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import swim.sim.rendering  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
import mujoco
import numpy as np

from swim.humanvideo import geometry as geo
from swim.humanvideo.hand import HandStyle, add_hand, curl_angles, finger_joints, finger_names
from swim.humanvideo.kitchen import Manipulable, Kitchen

CAMERA = "head"


@dataclass(frozen=True)
class Pose:
    """A rigid pose: position (3,) and rotation matrix (3, 3) in the world."""

    pos: np.ndarray
    rot: np.ndarray

    def apply(self, p: np.ndarray) -> np.ndarray:
        """World coordinates of a point (3,) given in this frame."""
        return self.rot @ np.asarray(p) + self.pos

    def inverse_apply(self, p: np.ndarray) -> np.ndarray:
        return self.rot.T @ (np.asarray(p) - self.pos)

    def compose(self, other: "Pose") -> "Pose":
        """self * other."""
        return Pose(self.rot @ other.pos + self.pos, self.rot @ other.rot)

    def inverse(self) -> "Pose":
        return Pose(-self.rot.T @ self.pos, self.rot.T)


def scene_mjcf(kitchen: Kitchen, style: HandStyle) -> str:
    """The MJCF of ``kitchen`` with a hand of ``style`` (added to a copy: a kitchen can take more than one hand)."""
    document = copy.deepcopy(kitchen.document)
    add_hand(document.find("asset"), document.find("worldbody"), style)
    return ET.tostring(document, encoding="unicode")


class Scene:
    """A compiled kitchen with one hand; geoms grouped into hand, arm and per-object sets."""

    def __init__(self, kitchen: Kitchen, style: HandStyle) -> None:
        self.model = mujoco.MjModel.from_xml_string(scene_mjcf(kitchen, style))
        self.data = mujoco.MjData(self.model)
        self.kitchen = kitchen
        self.style = style
        m = self.model
        names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(m.ngeom)]
        self.hand_geoms = np.array([g for g, n in enumerate(names) if n.startswith("hand_")], dtype=np.int64)
        self.arm_geoms = np.array([g for g, n in enumerate(names) if n.startswith("arm_")], dtype=np.int64)
        self._is_hand = np.zeros(m.ngeom, dtype=bool)
        self._is_hand[self.hand_geoms] = True
        self.object_geoms: dict[str, np.ndarray] = {}
        for g in kitchen.graspables:
            bid = m.body(g.body).id
            self.object_geoms[g.body] = np.array([k for k in range(m.ngeom) if m.geom_bodyid[k] == bid], dtype=np.int64)
        self._finger_bodies = {f: [m.body(f"hand_{f}_{i}").id for i in range(3)] for f in finger_names()}
        self._finger_qadr = {f: [int(m.jnt_qposadr[m.joint(j).id]) for j in finger_joints(f)] for f in finger_names()}
        self._hand_qadr = int(m.jnt_qposadr[m.joint("hand_root").id])
        self._wrist_qadr = int(m.jnt_qposadr[m.joint("hand_wrist").id])
        self._cam = m.camera(CAMERA).id
        self._probe_geoms = [m.geom("hand_palm").id] + [m.geom(f"hand_{f}_g2").id for f in finger_names()]
        self.initial_qpos = self.data.qpos.copy()
        self.fovy = float(m.cam_fovy[self._cam])

    # ---- setting state -------------------------------------------------------------------------------
    def reset_objects(self) -> None:
        """Every object back to where the kitchen put it (hand and fingers untouched)."""
        keep = self._hand_slice()
        q = self.initial_qpos.copy()
        q[keep] = self.data.qpos[keep]
        self.data.qpos[:] = q

    def _hand_slice(self) -> np.ndarray:
        idx = [self._hand_qadr + i for i in range(7)] + [self._wrist_qadr + i for i in range(4)]
        for f in finger_names():
            idx += self._finger_qadr[f]
        return np.array(idx)

    def set_hand(self, pose: Pose) -> None:
        self.data.qpos[self._hand_qadr:self._hand_qadr + 3] = pose.pos
        self.data.qpos[self._hand_qadr + 3:self._hand_qadr + 7] = geo.mat2quat(pose.rot)

    def set_finger(self, finger: str, angles: np.ndarray) -> None:
        self.data.qpos[self._finger_qadr[finger]] = angles

    def finger_angles(self, finger: str) -> np.ndarray:
        return self.data.qpos[self._finger_qadr[finger]].copy()

    def open_hand(self, c: float = 0.08) -> None:
        for f in finger_names():
            self.set_finger(f, curl_angles(f, c))

    def set_wrist(self, quat: np.ndarray) -> None:
        self.data.qpos[self._wrist_qadr:self._wrist_qadr + 4] = quat

    def set_joint(self, joint: str, value: float) -> None:
        self.data.qpos[int(self.model.jnt_qposadr[self.model.joint(joint).id])] = value

    def set_free(self, joint: str, pose: Pose) -> None:
        a = int(self.model.jnt_qposadr[self.model.joint(joint).id])
        self.data.qpos[a:a + 3] = pose.pos
        self.data.qpos[a + 3:a + 7] = geo.mat2quat(pose.rot)

    def set_camera(self, pose: Pose) -> None:
        """``pose.rot`` columns are the OpenCV camera axes (x right, y down, z forward) in the world."""
        r = pose.rot
        mj_rot = np.stack([r[:, 0], -r[:, 1], -r[:, 2]], axis=1)  # MuJoCo cameras look along -z with y up
        self.model.cam_pos[self._cam] = pose.pos
        self.model.cam_quat[self._cam] = geo.mat2quat(mj_rot)

    def forward(self) -> None:
        mujoco.mj_forward(self.model, self.data)

    # ---- reading state -------------------------------------------------------------------------------
    def body_pose(self, body: str) -> Pose:
        b = self.model.body(body).id
        return Pose(self.data.xpos[b].copy(), self.data.xmat[b].reshape(3, 3).copy())

    def hand_pose(self) -> Pose:
        return self.body_pose("hand")

    def contacts(self, geoms: np.ndarray | None = None, bodies: list[int] | None = None) -> list[np.ndarray]:
        """World positions (3,) of contacts between hand geoms (of ``bodies`` if given) and ``geoms``
        (any non-hand geom if None). Valid after :meth:`forward`."""
        d = self.data
        out = []
        target = None if geoms is None else set(int(g) for g in geoms)
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            if self._is_hand[g1] == self._is_hand[g2]:
                continue
            hand_g, other = (g1, g2) if self._is_hand[g1] else (g2, g1)
            if bodies is not None and int(self.model.geom_bodyid[hand_g]) not in bodies:
                continue
            if target is not None and other not in target:
                continue
            out.append(np.array(c.pos, dtype=np.float64))
        return out

    def hand_distance(self, geoms: np.ndarray, distmax: float = 0.2) -> float:
        """Smallest distance (m, at most ``distmax``) between the palm or a fingertip and ``geoms``."""
        best = distmax
        for h in self._probe_geoms:
            for g in geoms:
                best = min(best, mujoco.mj_geomDistance(self.model, self.data, int(h), int(g), distmax, None))
        return float(best)

    def close_fingers(self, object_geoms: np.ndarray, c_open: float = 0.08) -> list[np.ndarray]:
        """Close each finger until it touches the scene, like an underactuated hand: all joints curl together
        until any phalanx touches, then the joints distal to the touching phalanx go on curling until they touch.

        Leaves the fingers closed and returns the contacts with ``object_geoms`` (world (3,) points).
        """
        for f in finger_names():
            bodies = self._finger_bodies[f]
            # phase 1: the whole finger curls; the first closing scalar at which it touches
            c = self._sweep(lambda x: self.set_finger(f, curl_angles(f, x)), c_open, 1.0, bodies)
            angles = curl_angles(f, c)
            self.set_finger(f, angles)
            # phase 2: the joints beyond the last touching phalanx keep curling, one after the other
            full = curl_angles(f, 1.0)
            touching = [k for k in range(3) if self._touching(bodies[k:k + 1])]
            for j in range(max(touching, default=2) + 1, 3):

                def set_j(x: float, j: int = j) -> None:
                    angles[j] = x
                    self.set_finger(f, angles)

                angles[j] = self._sweep(set_j, float(angles[j]), float(full[j]), bodies[j:])
                self.set_finger(f, angles)
        self.forward()
        return self.contacts(geoms=object_geoms)

    def _touching(self, bodies: list[int]) -> bool:
        self.forward()
        return bool(self.contacts(bodies=bodies))

    def _sweep(self, setter, lo: float, hi: float, bodies: list[int], steps: int = 12, bisect: int = 6) -> float:
        """The smallest value in [lo, hi] at which ``bodies`` touch the scene after ``setter(value)`` (hi if never).

        Small steps first so that thin handles are not jumped over, then bisection inside the touching step.
        """
        prev = lo
        for x in np.linspace(lo, hi, steps + 1)[1:]:
            setter(float(x))
            if self._touching(bodies):
                a, b = prev, float(x)
                for _ in range(bisect):
                    mid = 0.5 * (a + b)
                    setter(mid)
                    if self._touching(bodies):
                        b = mid
                    else:
                        a = mid
                setter(b)
                return b
            prev = float(x)
        return hi

    def graspable(self, body: str) -> Manipulable:
        for g in self.kitchen.graspables:
            if g.body == body:
                return g
        raise KeyError(body)
