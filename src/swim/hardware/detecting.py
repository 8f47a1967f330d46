"""A robot whose observations carry a detector's boxes of the task's objects, computed from its camera's pixels.

:func:`with_detector` wraps any :class:`~swim.hardware.robot.Robot` (the simulator's included): at each ``reset``
the detector (:class:`swim.detection.Detector`) looks at the camera's frame at its full resolution
(:meth:`Robot.detector_frame`; the simulator renders it at the detector's ``input_size``) and is asked for the
task's object names; every observation of the episode then carries ``detection`` (K, 4), the K names' boxes, as
G's region reads them (:mod:`swim.agents.region`). Nothing but the frame reaches the detector. Its answer is
checked there (:func:`swim.detection.base.checked_detections`): NaN, a box of another shape, outside the image or
empty, or the boxes of other names are refused naming the detector, before any crop is made of them.
"""

from __future__ import annotations

from types import TracebackType
from typing import Any, Callable, Sequence

import numpy as np

from swim.detection.base import Detections, check_names, checked_detections
from swim.hardware.robot import Feature, Robot


class DetectingRobot:
    """``robot`` with ``detection`` in its observations; every other attribute is the robot's own."""

    def __init__(self, robot: Robot, detector: Any, names: Sequence[str]) -> None:
        # a detector that knows a fixed set of names (the learned one) refuses others now, before any output exists
        known = getattr(detector, "check_names", None)
        self._robot, self.detector = robot, detector
        self.names = tuple(known(names)) if callable(known) else check_names(names)
        self._boxes: np.ndarray | None = None
        self.last_detections: Any = None  # the episode's Detections (boxes, scores, names)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._robot, name)

    def __enter__(self) -> "DetectingRobot":
        self._robot.__enter__()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self._robot.__exit__(exc_type, exc, tb)

    @property
    def features(self) -> dict[str, Feature]:
        return {**self._robot.features,
                "detection": Feature((len(self.names), 4), "float64", f"detector boxes (u0, v0, u1, v1) of {list(self.names)}")}

    def reset(self, seed: int) -> dict[str, np.ndarray]:
        obs = self._robot.reset(seed)
        self.last_detections = detect_in(self.detector, self._robot.detector_frame, obs["rgb"].shape[0], self.names)
        self._boxes = self.last_detections.boxes
        return self._with(obs)

    def observe(self) -> dict[str, np.ndarray]:
        return self._with(self._robot.observe())

    def _with(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        if self._boxes is None:
            raise RuntimeError("DetectingRobot.observe called before reset(seed)")
        return {**obs, "detection": self._boxes.copy()}


def detect_in(detector: Any, frame: Callable[[int], np.ndarray], image_size: int, names: Sequence[str]) -> Detections:
    """``detector``'s checked answer for ``names`` on ``frame(size)``, the camera's frame at the detector's
    ``input_size`` (its own resolution for a detector that takes any: ``image_size``, the models' frame side)."""
    found = detector.detect(frame(int(getattr(detector, "input_size", 0)) or image_size), names)
    return checked_detections(found, names, detector)  # a plug-in's too


def with_detector(robot: Robot, detector: Any, names: Sequence[str]) -> Robot:
    """``robot`` whose observations carry ``detector``'s boxes of ``names`` (the task's objects), found anew at each reset."""
    return DetectingRobot(robot, detector, names)  # type: ignore[return-value]
