"""The task interface (one per simulated task) and the task registry.

A :class:`Task` is stateless: it describes a scene and judges a :class:`~swim.sim.world.World`.

* ``scene_mjcf(robot)``: the MJCF of the scene (kitchen, objects, lights, the camera named
  :attr:`Task.camera`) with the robot added by ``robot.add_to``; structure fixed per task.
* ``randomize(world, rng)``: the seed's variation, applied to the compiled model and state: object
  poses, colours, lighting, small camera jitter. Change only the model fields listed in
  :data:`swim.sim.world.RANDOMISED_FIELDS` (they are restored before every reset) and the state.
* ``success(world)``: the success predicate on simulator state; ``privileged(world)``: a dict of
  named float arrays of ground-truth state (``target_pos`` (3,) in the base frame at least);
  ``target_moved(world, initial)``: whether the task's target object moved.
* ``progress(world)``: how far the task has come, 1.0 at the success threshold (0 at rest): a
  continuous outcome for diagnostics (:mod:`swim.eval.funnel`); ``target_bodies``: the graspable
  bodies a grasp must hold to count as contact with the task's object.
* ``oracle(world)``: a scripted policy, (T, 9) hybrid actions computed from privileged state at the
  start of the episode, executed open loop by the same :class:`~swim.sim.executor.Executor` that
  learned policies use (the goal image is the world after the oracle ran:
  :func:`swim.sim.env.reach_goal`).

Register a task with ``@register_task`` in a module of this package; every module here is imported
when the registry is first read, so new task modules need no other change.
"""

from __future__ import annotations

import importlib
import pkgutil
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Callable, Sequence

import numpy as np

from swim import actions as A
from swim.camera import project
from swim.errors import UserError
from swim.sim.robots.base import Graspable, Robot, SimError

if TYPE_CHECKING:
    from swim.sim.world import World


class Task(ABC):
    """Base of the six tasks. Subclasses set the class attributes and implement the abstract methods."""

    name: str  # "cabinet", "veggies", "knife", "drawer", "dishwasher", "can"
    robot_name: str  # "franka" or "stretch"
    description: str  # one sentence: what success means
    camera: str = "rgbd"  # MJCF camera name
    graspables: tuple[Graspable, ...] = ()
    #: bodies whose grasp is contact with the task's object (default: every graspable of the task)
    target_bodies: tuple[str, ...] = ()
    #: the whole objects of the scene as a person names them, each with the body whose subtree is the object: the
    #: labels of the detector's training renders (:mod:`swim.sim.truth`); never the part that moves
    scene_objects: dict[str, str] = {}
    #: the names of the task's objects among ``scene_objects``: what a detector is asked to find (its prompts)
    objects: tuple[str, ...] = ()
    #: physics steps after randomisation so loose objects come to rest
    settle_steps: int = 40
    #: a target counts as moved when it moved by more than this (m, or rad for joints)
    move_tolerance: float = 0.01

    @abstractmethod
    def make_robot(self) -> Robot:
        """A fresh, unbound robot of :attr:`robot_name`."""

    @abstractmethod
    def scene_mjcf(self, robot: Robot) -> str:
        """The scene's MJCF string with ``robot`` added (it gets :attr:`graspables` for its grasp welds)."""

    @abstractmethod
    def randomize(self, world: World, rng: np.random.Generator) -> None:
        """Apply the seed's variation (poses, colours, lights, camera jitter) to ``world``."""

    @abstractmethod
    def success(self, world: World) -> bool:
        """Whether the task is achieved in the world's current state."""

    @abstractmethod
    def privileged(self, world: World) -> dict[str, np.ndarray]:
        """Ground-truth state: name -> float array; includes ``target_pos`` (3,) (base frame) and the
        task's progress variable (e.g. ``hinge_angle`` or ``lift_height``)."""

    @abstractmethod
    def progress(self, world: World) -> float:
        """The task's progress variable scaled so that 1.0 is the success threshold (0 at rest)."""

    def targets(self) -> tuple[str, ...]:
        """Bodies a grasp must hold to touch the task's object: ``target_bodies``, else every graspable."""
        return self.target_bodies or tuple(g.body for g in self.graspables)

    @abstractmethod
    def oracle(self, world: World) -> np.ndarray:
        """(T, 9) hybrid actions solving the task from the current (initial) state, open loop."""

    def target_moved(self, world: World, initial: dict[str, np.ndarray] | None = None) -> bool:
        """Did the target move since ``initial`` (default: the privileged state at reset)?
        Compares every privileged entry of the target (``target_pos`` and, when present, ``target_joint``)."""
        initial = world.initial_privileged if initial is None else initial
        now = self.privileged(world)
        for key in ("target_pos", "target_joint"):
            if key in initial and np.max(np.abs(np.asarray(now[key]) - np.asarray(initial[key]))) > self.move_tolerance:
                return True
        return False

    # ---- helpers for oracles ----------------------------------------------------------------------
    @staticmethod
    def point_action(world: World, p_base: np.ndarray, rotation: Sequence[float]) -> np.ndarray:
        """The mode-0 action (9,) whose pixel and depth deproject to base-frame point ``p_base`` (3,)."""
        uv, depth = project(np.asarray(p_base, dtype=np.float64), world.intrinsics(), world.extrinsics())
        if not (0.0 <= uv[0] <= 1.0 and 0.0 <= uv[1] <= 1.0):
            raise SimError(f"task {world.task.name}: oracle point {np.round(p_base, 3).tolist()} is outside the camera view")
        return A.affordance(uv.astype(np.float32), np.float32(depth), np.asarray(rotation, dtype=np.float32))


TASKS: dict[str, type[Task]] = {}
_discovered = False


def register_task(cls: type[Task]) -> type[Task]:
    """Class decorator: add a task class to :data:`TASKS` under ``cls.name``."""
    if cls.name in TASKS and TASKS[cls.name] is not cls:
        raise SimError(f"two tasks are named {cls.name!r}: {TASKS[cls.name].__module__} and {cls.__module__}")
    TASKS[cls.name] = cls
    return cls


def _discover() -> None:
    global _discovered
    if _discovered:
        return
    from swim.sim import tasks

    for info in sorted(pkgutil.iter_modules(tasks.__path__), key=lambda m: m.name):
        if info.name != "base":
            importlib.import_module(f"{tasks.__name__}.{info.name}")
    _discovered = True


def task_names() -> list[str]:
    """Registered task names: the Franka tasks first, then the Stretch ones, each in paper order."""
    _discover()
    order = ["cabinet", "veggies", "knife", "drawer", "dishwasher", "can"]
    return sorted(TASKS, key=lambda n: (order.index(n) if n in order else len(order), n))


def get_task(name: str) -> Task:
    """A task instance by name; unknown names raise a ValueError listing the known ones."""
    _discover()
    try:
        return TASKS[name]()
    except KeyError:
        raise UserError(f"unknown task {name!r}; known tasks: {', '.join(task_names())}") from None


def tasks_for(predicate: Callable[[type[Task]], bool]) -> list[str]:
    """Names of registered tasks whose class satisfies ``predicate`` (e.g. by robot)."""
    return [n for n in task_names() if predicate(TASKS[n])]
