"""A recording fake driver: ``--robot fake`` (deployment and collection without hardware) and the tests' witness.

:class:`FakeDriver` follows every command at once (kinematically: the pose becomes the target) and appends it
to :attr:`FakeDriver.log`, so a test sees exactly what would have reached a real driver. A grasp holds something when the gripper closes below ``holds_below`` (m, base z): a
stand-in for a table top with objects on it. :class:`FakeJointDriver` adds joint kinematics and limits, so the
safety layer checks its joint solutions as it does a Stretch's.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np


class FakeDriver:
    """Records ``("move", position, rpy, duration)``, ``("gripper", closed, force)``, ``("stop",)`` in :attr:`log`."""

    def __init__(self, position: tuple[float, float, float] = (0.45, 0.0, 0.40),
                 rotation: tuple[float, float, float] = (np.pi, 0.0, 0.0), holds_below: float = 0.10) -> None:
        self.position = np.asarray(position, dtype=np.float64)
        self.rotation = np.asarray(rotation, dtype=np.float64)
        self.holds_below = float(holds_below)
        self.log: list[tuple[Any, ...]] = []
        self.connected = False
        self.closed = False

    def connect(self) -> None:
        self.connected = True

    def disconnect(self) -> None:
        self.connected = False

    def current_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.position.copy(), self.rotation.copy()

    def move_to(self, position: np.ndarray, rotation: np.ndarray, duration: float) -> None:
        position, rotation = np.asarray(position, dtype=np.float64), np.asarray(rotation, dtype=np.float64)
        self.log.append(("move", position.copy(), rotation.copy(), float(duration)))
        self.position, self.rotation = position.copy(), rotation.copy()

    def set_gripper(self, closed: bool, force: float) -> None:
        self.log.append(("gripper", bool(closed), float(force)))
        self.closed = bool(closed)

    def is_holding(self) -> bool:
        return self.closed and float(self.position[2]) < self.holds_below

    def stop(self) -> None:
        self.log.append(("stop",))

    def moves(self) -> list[tuple[np.ndarray, np.ndarray, float]]:
        """The (position, rpy, duration) of every move sent, in order."""
        return [(e[1], e[2], e[3]) for e in self.log if e[0] == "move"]


class FakeJointDriver(FakeDriver):
    """A :class:`FakeDriver` with ``kinematics(position, rpy) -> joints (n,) | None`` and limits ``(low (n,), high (n,))``;
    :attr:`joints` records the joint values of every move sent."""

    def __init__(self, kinematics: Callable[[np.ndarray, np.ndarray], np.ndarray | None],
                 limits: tuple[Sequence[float], Sequence[float]], **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.kinematics = kinematics
        self.limits = (np.asarray(limits[0], dtype=np.float64), np.asarray(limits[1], dtype=np.float64))
        self.joints: list[np.ndarray] = []

    def joint_targets(self, position: np.ndarray, rotation: np.ndarray) -> np.ndarray | None:
        return self.kinematics(np.asarray(position, dtype=np.float64), np.asarray(rotation, dtype=np.float64))

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        return self.limits

    def move_to(self, position: np.ndarray, rotation: np.ndarray, duration: float) -> None:
        q = self.joint_targets(position, rotation)
        self.joints.append(np.full(len(self.limits[0]), np.nan) if q is None else np.asarray(q, dtype=np.float64))
        super().move_to(position, rotation, duration)
