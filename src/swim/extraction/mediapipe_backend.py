"""Optional hand boxes from MediaPipe Hands, for videos without 100DoH detections (extra ``swim[mediapipe]``).

Needs ``mediapipe==0.10.21``: that build carries the hand model inside the package (``mp.solutions.hands``),
so nothing is downloaded; the 1.x builds do not. MediaPipe finds hands only: every detection it yields is
``NO_CONTACT`` with no object, so extraction needs contact states and object boxes from elsewhere (a 100DoH
run, :func:`swim.video.detections.from_raw_100doh`) before it can keep a clip from these frames.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from swim.errors import SwimError
from swim.video.detections import BBox, FloatVector, FrameDetections, HandDetection, HandSide, HandState

INSTALL_HINT = "pip install 'swim[mediapipe]' (mediapipe==0.10.21, which carries its hand model)"


class MediaPipeUnavailable(SwimError, RuntimeError):
    """MediaPipe is not installed, or is a build without the bundled hand model."""


def _load() -> Any:
    try:
        import mediapipe as mp  # type: ignore[import-not-found]
    except ImportError:
        raise MediaPipeUnavailable(f"the MediaPipe hand backend needs mediapipe, which is not installed: {INSTALL_HINT}") from None
    hands = getattr(getattr(mp, "solutions", None), "hands", None)
    if hands is None:
        raise MediaPipeUnavailable(
            f"mediapipe {getattr(mp, '__version__', '?')} has no bundled hand model (mp.solutions.hands): {INSTALL_HINT}"
        )
    return hands


class MediaPipeHands:
    """Hand boxes (from the 21 landmarks, grown by ``pad``) and sides for RGB frames."""

    def __init__(self, max_hands: int = 2, min_score: float = 0.5, pad: float = 0.1) -> None:
        hands = _load()
        self.pad = pad
        self._model = hands.Hands(static_image_mode=False, max_num_hands=max_hands, min_detection_confidence=min_score)

    def detect(self, rgb: np.ndarray, video_id: str, frame_number: int) -> FrameDetections:
        """Detections of one (H, W, 3) uint8 RGB frame, in the release schema (normalised boxes)."""
        res = self._model.process(rgb)
        out = FrameDetections(video_id, frame_number)
        for lms, handed in zip(res.multi_hand_landmarks or [], res.multi_handedness or []):
            xy = np.array([[p.x, p.y] for p in lms.landmark])
            lo, hi = xy.min(axis=0), xy.max(axis=0)
            g = (hi - lo) * self.pad
            lo, hi = np.clip(lo - g, 0, 1), np.clip(hi + g, 0, 1)
            c = handed.classification[0]
            # MediaPipe labels sides as if the image were mirrored (selfie view); egocentric frames are not
            side = HandSide.RIGHT if c.label == "Left" else HandSide.LEFT
            out.hands.append(HandDetection(BBox(float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])), float(c.score), HandState.NO_CONTACT, FloatVector(0.0, 0.0), side))
        return out

    def close(self) -> None:
        self._model.close()
