"""A simulated 100DoH hand-object detector: boxes from the renderer's segmentation, contact from the simulator,
and detector-like noise (box jitter, missed hands and objects, wrong side, missed and false contacts,
spurious objects), written in the EPIC-KITCHENS-100 detection schema of :mod:`swim.video.detections`.
"""

from __future__ import annotations

import mujoco
import numpy as np

from swim.video.detections import BBox, FloatVector, FrameDetections, HandDetection, HandSide, HandState, ObjectDetection
from swim.humanvideo.config import NoiseConfig
from swim.humanvideo.motion import FrameState
from swim.humanvideo.scene import Scene

_BACKGROUND, _HAND, _ARM = 0, 1, 2


class SegmentationLabels:
    """Maps the renderer's (geom id, type) segmentation to labels: 0 background, 1 hand, 2 arm, 3 + k object k."""

    def __init__(self, scene: Scene) -> None:
        self.bodies = [g.body for g in scene.kitchen.graspables]
        self.kinds = {g.body: g.kind for g in scene.kitchen.graspables}
        lut = np.zeros(scene.model.ngeom + 1, dtype=np.int32)  # index 0 is "not a geom"
        lut[scene.hand_geoms + 1] = _HAND
        lut[scene.arm_geoms + 1] = _ARM
        for k, body in enumerate(self.bodies):
            lut[scene.object_geoms[body] + 1] = 3 + k
        self.lut = lut

    def labels(self, seg: np.ndarray) -> np.ndarray:
        """(H, W, 2) int32 segmentation -> (H, W) int32 labels."""
        ids = np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0] + 1, 0)
        return self.lut[np.clip(ids, 0, len(self.lut) - 1)]

    def label_of(self, body: str) -> int:
        return 3 + self.bodies.index(body)


def boxes(labels: np.ndarray, min_pixels: int) -> dict[int, tuple[BBox, int]]:
    """Normalised bounding box and pixel count of every label with at least ``min_pixels`` pixels."""
    h, w = labels.shape
    out: dict[int, tuple[BBox, int]] = {}
    counts = np.bincount(labels.ravel())
    for lab in np.nonzero(counts >= min_pixels)[0]:
        if lab in (_BACKGROUND, _ARM):
            continue
        rows = np.nonzero((labels == lab).any(axis=1))[0]
        cols = np.nonzero((labels == lab).any(axis=0))[0]
        out[int(lab)] = (BBox(cols[0] / w, rows[0] / h, (cols[-1] + 1) / w, (rows[-1] + 1) / h), int(counts[lab]))
    return out


class NoisyDetector:
    """Turns per-frame truth into 100DoH-like detections; all randomness from the ``rng`` it is given."""

    def __init__(self, labels: SegmentationLabels, noise: NoiseConfig, side: str, rng: np.random.Generator) -> None:
        self.map, self.noise, self.rng = labels, noise, rng
        self.side = HandSide.RIGHT if side == "right" else HandSide.LEFT

    def _jitter(self, b: BBox, z: np.ndarray) -> BBox:
        """``b`` with each edge moved by ``z`` (4 standard normals) times the jitter and the box size."""
        s = self.noise.box_jitter
        w, h = b.right - b.left, b.bottom - b.top
        l, t, r, bt = (b.left + z[0] * s * w, b.top + z[1] * s * h, b.right + z[2] * s * w, b.bottom + z[3] * s * h)
        l, r = sorted((float(np.clip(l, 0, 1)), float(np.clip(r, 0, 1))))
        t, bt = sorted((float(np.clip(t, 0, 1)), float(np.clip(bt, 0, 1))))
        return BBox(l, t, r, bt)

    def detect(self, video_id: str, state: FrameState, labels: np.ndarray) -> FrameDetections:
        n, rng = self.noise, self.rng
        det = FrameDetections(video_id, state.frame)
        found = boxes(labels, max(1, int(round(n.min_area * labels.size))))
        # draw every random number every frame, whatever is visible, so one frame's noise never shifts another's
        u = rng.random(8)
        scores = rng.uniform(0.0, 1.0, 3)
        z = rng.standard_normal((3, 4))
        spurious_pick = int(rng.integers(1 << 30))
        active_label = self.map.label_of(state.active) if state.active is not None else None
        stationary = state.active is not None and self.map.kinds[state.active] != "free"
        contact_state = HandState.STATIONARY_OBJECT if stationary else HandState.PORTABLE_OBJECT
        reported_contact = False
        if _HAND in found and u[0] >= n.hand_miss:
            if state.contact:
                reported_contact = u[1] >= n.contact_miss
            else:
                reported_contact = u[1] < (n.false_contact_near if state.near else n.false_contact)
            hand_box = self._jitter(found[_HAND][0], z[0])
            obj = None
            if reported_contact and active_label in found and u[2] >= n.object_miss:
                obj = self._jitter(found[active_label][0], z[1])
                det.objects.append(ObjectDetection(obj, float(0.55 + 0.4 * scores[1])))
            if obj is not None:
                hc, oc = hand_box.center, obj.center
                offset = FloatVector(float(np.clip(oc[0] - hc[0], -1, 1)), float(np.clip(oc[1] - hc[1], -1, 1)))
            else:
                offset = FloatVector(0.0, 0.0)
            side = self.side if u[3] >= n.wrong_side else HandSide(1 - int(self.side))
            det.hands.append(HandDetection(hand_box, float(0.8 + 0.19 * scores[0]),
                                           contact_state if reported_contact else HandState.NO_CONTACT, offset, side))
        others = [lab for lab in found if lab >= 3 and lab != active_label]
        if others and u[4] < n.spurious_object:
            lab = others[spurious_pick % len(others)]
            det.objects.append(ObjectDetection(self._jitter(found[lab][0], z[2]), float(0.3 + 0.4 * scores[2])))
        return det
