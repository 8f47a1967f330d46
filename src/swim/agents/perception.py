"""What the agents see of the task's object: the simulated robot with the boxes its region reads, and detectors by name.

:func:`robot_for` is the simulated robot of every stage that acts (collection, practice, deployment, the funnel):
for ``region.source`` ``learned`` or ``open_vocab`` its observations carry a detector's boxes of the task's whole
objects, found from the camera's frame alone (:func:`swim.hardware.detecting.with_detector`); for ``truth`` the
privileged stand-in's (an ablation); otherwise none. :func:`load_detector` loads a detector folder by its source.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from swim.agents.region import DETECTORS, RegionConfig, RegionError
from swim.hardware.detecting import with_detector
from swim.hardware.robot import Robot
from swim.hardware.sim import SimRobot
from swim.sim.tasks.base import get_task


def robot_for(task: str, image_size: int, region: RegionConfig | None, detector: Any = None) -> Robot:
    """The simulated robot of ``task`` whose observations carry what ``region`` reads (None: no boxes)."""
    robot = SimRobot(task, image_size=image_size, truth_boxes=region is not None and region.source == "truth")
    if region is None or region.source not in DETECTORS:
        return robot
    if detector is None:
        raise RegionError(f"region.source = {region.source} needs a detector: pass --detector DIR (train one with "
                          "`swim detector train --out DIR`; swim run trains it as its `detector` stage), or choose "
                          "region.source = goal")
    return with_detector(robot, detector, get_task(task).objects)


def load_detector(source: str, path: str | Path) -> Any:
    """The detector of region source ``source`` from its folder: ``learned`` (:class:`~swim.detection.learned.
    LearnedDetector`) or ``open_vocab`` (:class:`~swim.detection.open_vocab.OpenVocabDetector`, local weights)."""
    if source == "learned":
        from swim.detection.learned import LearnedDetector

        return LearnedDetector.load(path)
    if source == "open_vocab":
        from swim.detection.open_vocab import OpenVocabDetector

        return OpenVocabDetector.from_folder(path)
    raise RegionError(f"region.source = {source} uses no detector folder; --detector goes with {' or '.join(DETECTORS)}")
