"""The script of one video: a head that looks around, a hand that reaches, grasps and moves objects.

:func:`perform` walks the timeline frame by frame, sets the scene (hand, fingers, objects, camera),
runs MuJoCo's forward pass and yields a :class:`FrameState`; the truth of each annotated segment
(:class:`SegmentTruth`) is filled in as the frames go by. A segment is
``[idle][reach][close][move][hold]``; between segments the hand puts the object back, lets go and
returns to rest while the head turns to the next object (unannotated frames).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterator

import numpy as np

from swim.humanvideo import geometry as geo
from swim.humanvideo.config import HumanVideoConfig
from swim.humanvideo.hand import PALM_HALF, finger_names
from swim.humanvideo.kitchen import FRONT_Y, Manipulable
from swim.humanvideo.scene import Pose, Scene

_OPEN = 0.08  # finger closing scalar of a relaxed open hand
_KIND_WEIGHTS = {"door": 0.3, "drawer": 0.25, "lid": 0.15, "free": 0.3}
_VERB = {"door": "open", "drawer": "open", "lid": "take", "free": "take"}


@dataclass
class SegmentTruth:
    """What really happened in one annotated segment (frames are 1-indexed video frame numbers)."""

    index: int
    graspable: Manipulable
    intends_grasp: bool
    start_frame: int = 0
    stop_frame: int = 0
    contact_frame: int | None = None
    grasped: bool = False
    contact_world: list[np.ndarray] = field(default_factory=list)  # (3,) points on the object surface
    grasp_in_hand: np.ndarray | None = None  # (3,) grasp point in the hand frame
    camera_start: Pose | None = None
    camera_contact: Pose | None = None
    hand_poses: dict[int, Pose] = field(default_factory=dict)  # palm pose of every frame of the segment

    def hand_path_world(self) -> list[tuple[int, np.ndarray]]:
        """(frame, (3,) grasp point) from the contact frame to the stop frame; empty without a grasp."""
        if self.grasp_in_hand is None or self.contact_frame is None:
            return []
        return [(f, self.hand_poses[f].apply(self.grasp_in_hand)) for f in range(self.contact_frame, self.stop_frame + 1)]

    @property
    def verb(self) -> str:
        return _VERB[self.graspable.kind]

    @property
    def noun(self) -> str:
        return self.graspable.noun


@dataclass(frozen=True)
class FrameState:
    frame: int  # 1-indexed
    camera: Pose  # OpenCV axes in the world
    active: str | None  # body of the object the hand is after (or holds)
    contact: bool  # the hand touches the active object (simulated contacts)
    near: bool  # the hand is within the noise model's near distance of the active object
    segment: int | None  # index of the annotated segment this frame belongs to


class _Head:
    """Head (camera) motion: a standing pose per segment, smooth transitions, random sway, gaze to the hand."""

    def __init__(self, rng: np.random.Generator, cfg: HumanVideoConfig) -> None:
        self.cfg = cfg
        # per channel (pan, tilt, roll, x, y, z): three sinusoids of random frequency and phase
        self.freq = rng.uniform(0.15, 1.2, (6, 3))
        self.phase = rng.uniform(0, 2 * np.pi, (6, 3))
        self.weight = rng.dirichlet(np.ones(3), 6)
        self.eye = np.zeros(3)
        self.target = np.zeros(3)
        self._from: tuple[np.ndarray, np.ndarray] | None = None
        self._to: tuple[np.ndarray, np.ndarray] | None = None

    def stand_for(self, rng: np.random.Generator, point: np.ndarray, tall: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Where the person stands to act on ``point``: crouching for low cupboards, close for the worktop, back from
        ``tall`` doors (a fridge) so that the door swings clear of the head."""
        if tall:
            back, height = rng.uniform(0.62, 0.78), rng.uniform(1.55, 1.7)
        elif point[2] < 0.8:
            back, height = rng.uniform(0.42, 0.56), point[2] + rng.uniform(0.55, 0.75)
        elif point[2] < 1.3:
            back, height = rng.uniform(0.22, 0.36), point[2] + rng.uniform(0.55, 0.75)
        else:
            back, height = rng.uniform(0.35, 0.5), rng.uniform(1.55, 1.7)
        eye = np.array([point[0] + rng.normal(0, 0.08), FRONT_Y - back, min(height, 1.72)])
        target = point + np.array([rng.normal(0, 0.05), rng.normal(0, 0.04), rng.uniform(-0.06, 0.04)])
        return eye, target

    def go(self, stand: tuple[np.ndarray, np.ndarray]) -> None:
        self._from = (self.eye.copy(), self.target.copy())
        self._to = stand

    def place(self, stand: tuple[np.ndarray, np.ndarray]) -> None:
        self.eye, self.target = stand[0].copy(), stand[1].copy()
        self._from = self._to = None

    def step_transition(self, s: float) -> None:
        if self._from is None or self._to is None:
            return
        a = geo.min_jerk(s)
        self.eye = (1 - a) * self._from[0] + a * self._to[0]
        self.target = (1 - a) * self._from[1] + a * self._to[1]

    def yaw_frame(self) -> np.ndarray:
        """(3, 3) columns: the person's right, forward, up (forward is the horizontal gaze)."""
        f = self.target - self.eye
        f = np.array([f[0], f[1], 0.0])
        f /= np.linalg.norm(f)
        right = np.array([f[1], -f[0], 0.0])
        return np.stack([right, f, [0.0, 0.0, 1.0]], axis=1)

    def camera(self, t: float, gaze: np.ndarray | None) -> Pose:
        c = self.cfg
        sway = (self.weight * np.sin(2 * np.pi * self.freq * t + self.phase)).sum(axis=1)  # (6,) in [-1, 1]
        target = self.target if gaze is None else 0.8 * self.target + 0.2 * gaze
        rot = geo.look_at(self.eye, target, np.deg2rad(c.head_roll_deg) * sway[2])
        rot = rot @ geo.axis_angle([0, 1, 0], np.deg2rad(c.head_pan_deg) * sway[0])
        rot = rot @ geo.axis_angle([1, 0, 0], np.deg2rad(c.head_tilt_deg) * sway[1])
        return Pose(self.eye + c.head_shift_m * sway[3:], rot)


class _Performer:
    def __init__(self, scene: Scene, rng: np.random.Generator, cfg: HumanVideoConfig) -> None:
        self.scene, self.rng, self.cfg = scene, rng, cfg
        self.head = _Head(rng, cfg)
        self.side = 1.0 if scene.style.side == "right" else -1.0
        self.frame = 0
        self.active: str | None = None
        self.segment: SegmentTruth | None = None
        self.hand = Pose(np.zeros(3), np.eye(3))  # placed by perform() once the head stands
        self._travel = 0.0  # joint travel of the door or drawer being moved (rad or m)
        self._lift = np.zeros(3)  # displacement of the lid or free object being moved (m)

    # ---- body model ----------------------------------------------------------------------------------
    def shoulder(self) -> np.ndarray:
        y = self.head.yaw_frame()
        return self.head.eye + y @ np.array([self.side * 0.19, 0.02, -0.24])

    def elbow(self) -> np.ndarray:
        y = self.head.yaw_frame()
        return self.shoulder() + y @ np.array([self.side * 0.12, 0.05, -0.30])

    def rest_pose(self) -> Pose:
        y = self.head.yaw_frame()
        pos = self.head.eye + y @ np.array([self.side * 0.16, 0.22, -0.44])
        x = y @ np.array([-self.side * 0.15, 1.0, -0.35])
        x /= np.linalg.norm(x)
        z = np.array([0.0, 0.0, -1.0]) - x * (-x[2])
        z /= np.linalg.norm(z)
        return Pose(pos, np.stack([x, np.cross(z, x), z], axis=1))

    def grasp_pose(self, g: Manipulable) -> tuple[Pose, np.ndarray]:
        """Palm pose that puts the handle between palm and fingers, and the approach direction (world)."""
        body = self.scene.body_pose(g.body)
        point = body.apply(g.point)
        axis = body.rot @ np.asarray(g.axis)
        approach = body.rot @ np.asarray(g.approach)
        if g.kind == "free" and abs(approach[2]) < 0.5:  # side grasp of a round object: come from the shoulder
            d = point - self.shoulder()
            approach = np.array([d[0], d[1], 0.0]) / np.linalg.norm(d[:2])
            axis = np.array([0.0, 0.0, 1.0])
        x = np.cross(axis, approach)
        x /= np.linalg.norm(x)
        if np.dot(-x, self.elbow() - point) < 0:  # the forearm points back to the body
            x = -x
        z = approach
        rot = np.stack([x, np.cross(z, x), z], axis=1)
        s = self.scene.style.scale
        # thin handles sit over the proximal phalanges, so that the fingers hook round them; round objects in the palm
        along = 0.046 * s + max(0.0, 0.022 - 0.5 * g.radius) * s
        offset = np.array([along, 0.0, PALM_HALF[2] * 1.25 * s + g.radius + 0.003])
        return Pose(point - rot @ offset, rot), approach

    def apply_hand(self, pose: Pose) -> None:
        self.hand = pose
        self.scene.set_hand(pose)
        wrist = pose.apply([-PALM_HALF[0], 0.0, 0.0])
        local = pose.rot.T @ (self.elbow() - wrist)
        self.scene.set_wrist(geo.mat2quat(geo.rotation_between([-1.0, 0.0, 0.0], local, max_angle=1.1)))

    # ---- frames --------------------------------------------------------------------------------------
    def emit(self) -> FrameState:
        self.frame += 1
        t = (self.frame - 1) / self.cfg.fps
        gaze = self.hand.pos if self.segment is not None else None
        cam = self.head.camera(t, gaze)
        self.scene.set_camera(cam)
        self.scene.forward()
        contact = near = False
        if self.active is not None:
            geoms = self.scene.object_geoms[self.active]
            contact = bool(self.scene.contacts(geoms=geoms))
            near = contact or self.scene.hand_distance(geoms) < self.cfg.noise.near_distance
        seg = self.segment
        if seg is not None:
            if self.frame == seg.start_frame:
                seg.camera_start = cam
            if contact and seg.contact_frame is None:
                seg.contact_frame = self.frame
                seg.camera_contact = cam
            seg.hand_poses[self.frame] = self.hand
        return FrameState(self.frame, cam, self.active, contact, near, None if seg is None else seg.index)

    def move_hand(self, target: Pose, n: int, then=None) -> Iterator[FrameState]:
        start = self.hand
        for k in range(1, n + 1):
            a = float(geo.min_jerk(k / n))
            self.apply_hand(Pose((1 - a) * start.pos + a * target.pos, geo.slerp(start.rot, target.rot, a)))
            if then is not None:
                then(a)
            yield self.emit()

    def rest(self, n: int, transition: bool = False) -> Iterator[FrameState]:
        start = self.hand
        for k in range(1, n + 1):
            if transition:
                self.head.step_transition(k / n)
            a = float(geo.min_jerk(k / n))
            rest = self.rest_pose()
            self.apply_hand(Pose((1 - a) * start.pos + a * rest.pos, geo.slerp(start.rot, rest.rot, a)))
            yield self.emit()

    def set_fingers(self, c0: dict[str, np.ndarray], c1: dict[str, np.ndarray], a: float) -> None:
        for f in finger_names():
            self.scene.set_finger(f, (1 - a) * c0[f] + a * c1[f])

    def segment_frames(self, seg: SegmentTruth, next_stand) -> Iterator[FrameState]:
        rng, fps, sc = self.rng, self.cfg.fps, self.scene
        g = seg.graspable
        n = lambda lo, hi: max(2, int(round(rng.uniform(lo, hi) * fps)))  # noqa: E731
        n_idle, n_reach, n_close, n_move, n_hold = n(0.1, 0.3), n(0.9, 1.3), n(0.2, 0.3), n(0.9, 1.3), n(0.2, 0.45)
        self.active = g.body
        self.segment = seg
        seg.start_frame = self.frame + 1
        seg.stop_frame = self.frame + n_idle + n_reach + n_close + n_move + n_hold
        yield from self.rest(n_idle)
        grasp, approach = self.grasp_pose(g)
        open_fingers = {f: sc.finger_angles(f) for f in finger_names()}
        if not seg.intends_grasp:  # reach near, hover, withdraw: the hand never touches
            hover = Pose(grasp.pos - approach * rng.uniform(0.04, 0.07), grasp.rot)
            pre = Pose(hover.pos - approach * rng.uniform(0.05, 0.08), grasp.rot)
            yield from self.move_hand(pre, int(n_reach * 0.7))
            yield from self.move_hand(hover, n_reach - int(n_reach * 0.7))
            yield from self.move_hand(hover, n_close)
            yield from self.move_hand(pre, n_move)
            yield from self.rest(n_hold)
        else:
            pre = Pose(grasp.pos - approach * rng.uniform(0.08, 0.12), grasp.rot)
            yield from self.move_hand(pre, int(n_reach * 0.7))
            yield from self.move_hand(grasp, n_reach - int(n_reach * 0.7))
            # close on the object in the simulator (joint by joint until touching), then play that closing
            contacts = sc.close_fingers(sc.object_geoms[g.body], _OPEN)
            closed = {f: sc.finger_angles(f) for f in finger_names()}
            self.set_fingers(open_fingers, open_fingers, 0.0)
            seg.grasped = bool(contacts)
            if seg.grasped:
                seg.contact_world = contacts
                seg.grasp_in_hand = grasp.inverse_apply(np.mean(contacts, axis=0))
            for k in range(1, n_close + 1):
                self.set_fingers(open_fingers, closed, k / n_close)
                yield self.emit()
            if seg.grasped:
                yield from self.move_object(g, n_move, forward=True)
                for _ in range(n_hold):
                    yield self.emit()
            else:  # the fingers found no purchase on the object: let go and withdraw
                yield from self.move_hand(pre, n_move)
                yield from self.rest(n_hold)
        self.segment = None
        # unannotated: put the object back, open the hand, return to rest while the head turns
        if seg.grasped:
            yield from self.move_object(g, max(2, int(0.8 * n_move)), forward=False)
            closed = {f: sc.finger_angles(f) for f in finger_names()}
            for k in range(1, n_close + 1):
                self.set_fingers(closed, open_fingers, k / n_close)
                yield self.emit()
            sc.reset_objects()
        self.active = None
        if next_stand is not None:
            self.head.go(next_stand)
        yield from self.rest(n(0.6, 0.9), transition=next_stand is not None)

    def move_object(self, g: Manipulable, n: int, forward: bool) -> Iterator[FrameState]:
        sc, rng = self.scene, self.rng
        body0 = sc.body_pose(g.body)
        hand_in_body = body0.inverse().compose(self.hand)
        if g.kind in ("door", "drawer"):
            if forward:
                self._travel = g.travel * rng.uniform(0.6, 1.0)
            for k in range(1, n + 1):
                a = float(geo.min_jerk(k / n))
                sc.set_joint(g.joint, self._travel * (a if forward else 1 - a))
                sc.forward()
                self.apply_hand(sc.body_pose(g.body).compose(hand_in_body))
                yield self.emit()
        else:
            if forward:
                y = self.head.yaw_frame()
                self._lift = np.array([0.0, 0.0, g.travel]) + y @ np.array([rng.normal(0, 0.04), -rng.uniform(0.02, 0.08), 0])
            start = self.hand
            for k in range(1, n + 1):
                a = float(geo.min_jerk(k / n))
                shift = self._lift * (a if forward else 1 - a) - (self._lift if not forward else 0)
                hand = Pose(start.pos + shift, start.rot)
                self.apply_hand(hand)
                sc.set_free(g.joint, hand.compose(hand_in_body.inverse()))
                yield self.emit()


def choose_targets(scene: Scene, rng: np.random.Generator, n: int) -> list[Manipulable]:
    """``n`` objects to act on, by kind weights (wall cabinets rarely: they are above the gaze)."""
    gs = [g for g in scene.kitchen.graspables if not (g.kind == "door" and g.body.startswith("w") and rng.random() < 0.85)]
    kinds = [k for k in _KIND_WEIGHTS if any(g.kind == k for g in gs)]
    w = np.array([_KIND_WEIGHTS[k] for k in kinds])
    out = []
    for _ in range(n):
        kind = kinds[int(rng.choice(len(kinds), p=w / w.sum()))]
        pool = [g for g in gs if g.kind == kind]
        out.append(pool[int(rng.integers(len(pool)))])
    return out


def perform(scene: Scene, rng: np.random.Generator, cfg: HumanVideoConfig, segments: list[SegmentTruth]) -> Iterator[FrameState]:
    """Yield every frame of a video acting out ``segments`` in order (their truth is filled in on the way)."""
    p = _Performer(scene, rng, cfg)
    scene.reset_objects()
    scene.open_hand(_OPEN)
    stands = []
    for seg in segments:
        scene.forward()
        point = scene.body_pose(seg.graspable.body).apply(seg.graspable.point)
        stands.append(p.head.stand_for(rng, point, tall=seg.graspable.noun == "fridge"))
    p.head.place(stands[0])
    p.apply_hand(p.rest_pose())
    yield from p.rest(max(2, int(0.4 * cfg.fps)))
    for i, seg in enumerate(segments):
        yield from p.segment_frames(seg, stands[i + 1] if i + 1 < len(segments) else None)
