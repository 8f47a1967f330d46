"""The MuJoCo world as a :class:`~swim.hardware.robot.Robot`: ``--robot sim`` (``--camera sim``: the world's own camera).

:class:`SimRobot` wraps :class:`swim.sim.env.SwimEnv` and adds nothing to what the simulator does: the episodes of
``swim collect``, ``swim sim`` and ``swim run`` are recorded through it (:func:`swim.hardware.episode.record_episode`),
and ``success`` is the task's predicate. Policies get the env itself (the oracle reads privileged
state through it, the goal image comes from it).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from swim.hardware.geometry import matrix_to_rpy
from swim.hardware.robot import Feature, Robot, StepResult
from swim.sim.tasks.base import get_task


class SimRobot(Robot):
    """One task's simulated world (``image_size`` square frames; ``truth_boxes``: add the privileged stand-in's boxes
    of the part the task moves, :func:`swim.sim.truth.detect`, an ablation)."""

    backend = "sim"

    def __init__(self, task: str, image_size: int = 64, truth_boxes: bool = False) -> None:
        self.task = get_task(task)
        self.image_size, self.truth_boxes = int(image_size), bool(truth_boxes)
        robot = self.task.make_robot()  # not bound to a model: cheap, for the name and spec
        self.name, self.action_spec = robot.name, robot.action_spec
        self.env: Any = None
        self._obs: dict[str, np.ndarray] | None = None
        self._info: dict[str, Any] = {}
        self._contact = False

    @property
    def features(self) -> dict[str, Feature]:
        out = dict(super().features)
        if self.truth_boxes:
            out["detection"] = Feature((len(self.task.targets()), 4), "float64",
                                       "privileged stand-in boxes of the parts the task moves (u0, v0, u1, v1)")
        return out

    @property
    def is_connected(self) -> bool:
        return self.env is not None

    def connect(self) -> None:
        from swim.sim.env import SwimEnv

        if self.env is None:
            self.env = SwimEnv(self.task, image_size=self.image_size, truth_boxes=self.truth_boxes)

    def disconnect(self) -> None:
        if self.env is not None:
            self.env.close()
        self.env, self._obs = None, None

    @property
    def seed(self) -> int | None:
        return None if self.env is None else self.env.world.seed

    def reset(self, seed: int) -> dict[str, np.ndarray]:
        self.require_connected()
        obs, self._info = self.env.reset(seed=seed)
        self._obs, self._contact = obs, False
        return self.observe()

    def observe(self) -> dict[str, np.ndarray]:
        self.require_connected()
        if self._obs is None:
            raise RuntimeError("SimRobot.observe called before reset(seed)")
        robot = self.env.world.robot
        p, R = robot.ee_pose()
        proprio = np.concatenate([p, matrix_to_rpy(R), [1.0 if robot.holding else 0.0]])
        return {**self._obs, "proprioception": proprio}

    def execute(self, action: Any) -> StepResult:
        self.require_connected()
        self._obs, _, _, _, self._info = self.env.step(action)
        self._contact |= self._info["holding"] in set(self.task.targets())
        return self.env.last_result

    def home(self) -> None:
        self.require_connected()
        self.env.world.robot.home()
        self._obs = self.env.observe()

    def stop(self) -> None:
        """Nothing moves between actions in the simulator."""

    def outcome(self) -> tuple[bool, dict[str, Any]]:
        """The task's predicate, and the episode's ``info``: ``target_moved``, ``holding``, ``contact`` (the gripper
        held the task's object at some step), ``final`` (the privileged state at the end, as lists) and
        ``image_size``: nothing that varies between runs, so a seed's episode is reproducible bit for bit."""
        info = self._info
        return bool(info["success"]), {
            "target_moved": bool(info["target_moved"]),
            "holding": info["holding"],
            "contact": self._contact,
            "final": {k: np.asarray(v).tolist() for k, v in info["privileged"].items()},
            "image_size": self.image_size,
        }

    def policy_env(self) -> Any:
        return self.env

    def goal_image(self) -> np.ndarray:
        self.require_connected()
        return self.env.goal_image()

    def detector_frame(self, size: int) -> np.ndarray:
        self.require_connected()
        return self.env.world.camera_rgb(size)
