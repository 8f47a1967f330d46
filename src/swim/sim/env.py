"""Gymnasium-compatible environments, one per task: ``SwimEnv("cabinet")`` or ``gymnasium.make("swim/Cabinet-v0")``.

Observations (a dict): ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 metres along the optical
axis, ``intrinsics`` (6,) float64 [fx, fy, cx, cy, W, H], ``extrinsics`` (4, 4) float64 ``T_base_cam``;
with ``truth_boxes=True`` also ``detection`` (K, 4): the boxes of the K visible parts the task moves in the first
frame, from the privileged stand-in (:func:`swim.sim.truth.detect`, simulator state: an ablation; a detector that
sees pixels is run on the robot's frames instead, :mod:`swim.hardware.detecting`).
Actions: one 9-d hybrid action (:mod:`swim.actions`), executed by :class:`~swim.sim.executor.Executor`.
Rewards are 0: swim's tasks are specified by goal images (:meth:`SwimEnv.goal_image`), success is
reported in ``info["success"]``. Episodes never terminate early (the data collection and planning
horizons are fixed); they are truncated after ``max_steps`` actions.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from swim import actions as A
from swim.sim.executor import UNSTABLE, Executor, StepResult
from swim.sim.robots.base import SimError
from swim.sim.tasks.base import Task, get_task
from swim.sim.world import World


class SwimEnv(gym.Env):
    """One task's world as a gymnasium env. ``image_size`` 64 (default) or 128; ``max_steps`` actions."""

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, task: str | Task, image_size: int = 64, max_steps: int = 14, render_mode: str | None = None,
                 truth_boxes: bool = False) -> None:
        self.task = get_task(task) if isinstance(task, str) else task
        self.truth_boxes = bool(truth_boxes)
        self._detection: np.ndarray | None = None
        self.world = World(self.task, image_size)
        self.executor = Executor(self.world)
        self.max_steps = int(max_steps)
        self.render_mode = render_mode
        H = W = image_size
        self.observation_space = gym.spaces.Dict(
            {
                "rgb": gym.spaces.Box(0, 255, (H, W, 3), np.uint8),
                "depth": gym.spaces.Box(0.0, np.inf, (H, W), np.float32),
                "intrinsics": gym.spaces.Box(-np.inf, np.inf, (6,), np.float64),
                "extrinsics": gym.spaces.Box(-np.inf, np.inf, (4, 4), np.float64),
            }
        )
        if self.truth_boxes:
            self.observation_space["detection"] = gym.spaces.Box(0.0, 1.0, (len(self.task.targets()), 4), np.float64)
        self.action_space = gym.spaces.Box(-np.inf, np.inf, (A.DIM,), np.float32)
        self.steps = 0
        self.last_result: StepResult | None = None  # what the last step's action did
        self._obs: dict[str, np.ndarray] | None = None
        self._goal: tuple[int, np.ndarray] | None = None

    @property
    def robot_spec(self) -> A.RobotActionSpec:
        return self.world.robot.action_spec

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(0, 2**31 - 1))
        self.world.reset(int(seed))
        self.steps = 0
        self.last_result = None
        if self.truth_boxes:
            from swim.sim.truth import detect

            self._detection = np.asarray(detect(self.world, np.random.default_rng([int(seed), 0xDE7EC7])), np.float64)
        self._obs = self._observe()
        return self._obs, self._info(None)

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self._obs is None:
            raise RuntimeError("SwimEnv.step called before reset(seed=...)")
        result = self.executor.execute(action)
        self.last_result = result
        self.steps += 1
        self._obs = self._observe()
        # a blow-up ends the episode: MuJoCo reset the state, the world is no longer this episode's
        return self._obs, 0.0, result.outcome == UNSTABLE, self.steps >= self.max_steps, self._info(result)

    def observe(self) -> dict[str, np.ndarray]:
        """The current observation rendered now (after a change made outside :meth:`step`: the robot sent home)."""
        if self._obs is None:
            raise RuntimeError("SwimEnv.observe called before reset(seed=...)")
        self._obs = self._observe()
        return self._obs

    def _observe(self) -> dict[str, np.ndarray]:
        obs = self.world.observe()
        if self._detection is not None:
            obs["detection"] = self._detection.copy()
        return obs

    def _info(self, result: StepResult | None) -> dict[str, Any]:
        w = self.world
        return {
            "success": bool(self.task.success(w)),
            "privileged": self.task.privileged(w),
            "outcome": None if result is None else result.outcome,
            "holding": w.robot.holding,
            "target_moved": bool(self.task.target_moved(w)),
            "seed": w.seed,
        }

    def oracle_actions(self) -> np.ndarray:
        """(T, 9) the task oracle's actions for the current episode (call right after reset)."""
        return self.task.oracle(self.world)

    def goal_image(self) -> np.ndarray:
        """(H, W, 3) uint8: the view of this seed's world with the task achieved (cached per seed).
        Rendered in a separate world (the oracle run through the executor), so this env is untouched."""
        seed = self.world.seed
        if seed is None:
            raise RuntimeError("SwimEnv.goal_image called before reset(seed=...)")
        if self._goal is None or self._goal[0] != seed:
            self._goal = (seed, render_goal(self.task, seed, self.world.image_size)["rgb"])
        return self._goal[1]

    def render(self) -> np.ndarray | None:
        return None if self._obs is None else self._obs["rgb"]

    def close(self) -> None:
        self.world.close()


def reach_goal(world: World) -> None:
    """Achieve the world's task by running its oracle through the executor; raises :class:`SimError` if it fails."""
    task, ex = world.task, Executor(world)
    for action in task.oracle(world):
        ex.execute(action)
    if not task.success(world):
        raise SimError(f"task {task.name}, seed {world.seed}: the oracle did not reach the goal; no goal image for this seed")


def render_goal(task: Task, seed: int, image_size: int = 64) -> dict[str, np.ndarray]:
    """The goal observation of ``task`` at ``seed`` (a fresh world, :func:`reach_goal`)."""
    world = World(task, image_size)
    try:
        world.reset(seed)
        reach_goal(world)
        return world.observe()
    finally:
        world.close()


def _register() -> None:
    ids = {"cabinet": "Cabinet", "veggies": "Veggies", "knife": "Knife", "drawer": "Drawer", "dishwasher": "Dishwasher", "can": "Can"}
    for name, title in ids.items():
        env_id = f"swim/{title}-v0"
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="swim.sim.env:SwimEnv", kwargs={"task": name})


_register()
