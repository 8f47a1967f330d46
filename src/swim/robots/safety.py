"""Workspace and speed limits between swim and a real robot's driver.

A driver (Polymetis for a Franka, the Stretch body API, ...) is wrapped in :class:`SafeArm`; planners
and executors only ever talk to the wrapper. A target outside the workspace box, a non-finite value
or a jump beyond the per-command step limit is refused with :class:`SafetyError` before the driver
is called; durations are stretched so no motion exceeds the linear and angular speed limits.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from swim.config import Config
from swim.errors import SwimError


class SafetyError(SwimError, RuntimeError):
    """A command refused by the safety layer (nothing was sent to the robot)."""


@dataclass(frozen=True)
class SafetyLimits(Config):
    """Limits in the robot base frame (metres, radians, seconds)."""

    workspace_low: tuple[float, float, float] = (0.25, -0.45, 0.02)
    workspace_high: tuple[float, float, float] = (0.80, 0.45, 0.70)
    max_linear_speed: float = 0.15  # m/s
    max_angular_speed: float = 0.8  # rad/s
    max_step: float = 0.6  # m per command
    min_duration: float = 0.5  # s

    def validate(self) -> None:
        lo, hi = np.asarray(self.workspace_low), np.asarray(self.workspace_high)
        self.check(lo.shape == (3,) and hi.shape == (3,), "workspace_low", "needs 3 values (x, y, z)")
        self.check(bool(np.all(lo < hi)), "workspace_high", "must exceed workspace_low on every axis")
        for name in ("max_linear_speed", "max_angular_speed", "max_step", "min_duration"):
            self.check(getattr(self, name) > 0, name, "must be positive")


class Driver(Protocol):
    """What a robot driver offers (implemented per robot, outside this module)."""

    def current_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), rotation (roll, pitch, yaw) (3,)) of the end effector in the base frame."""

    def move_to(self, position: np.ndarray, rotation: np.ndarray, duration: float) -> None: ...

    def set_gripper(self, closed: bool) -> None: ...


class SafeArm:
    """The only path from swim to a :class:`Driver`: checks and slows every command."""

    def __init__(self, driver: Driver, limits: SafetyLimits) -> None:
        self.driver = driver
        self.limits = limits

    def check_target(self, position: np.ndarray, rotation: np.ndarray) -> None:
        try:
            p, r = np.asarray(position, dtype=float), np.asarray(rotation, dtype=float)
        except (TypeError, ValueError) as exc:
            raise SafetyError(f"target {position!r} / {rotation!r} is not numeric ({exc}); refused") from None
        if p.shape != (3,) or r.shape != (3,):
            raise SafetyError(f"target position {p.shape} / rotation {r.shape}: expected (3,) each")
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(r))):
            raise SafetyError(f"target {p.tolist()} / {r.tolist()} is not finite; refused")
        lo, hi = np.asarray(self.limits.workspace_low), np.asarray(self.limits.workspace_high)
        outside = [f"{axis}={v:.3f} not in [{a:.3f}, {b:.3f}]" for axis, v, a, b in zip("xyz", p, lo, hi) if not a <= v <= b]
        if outside:
            raise SafetyError(f"target outside the workspace ({'; '.join(outside)}); refused. Widen SafetyLimits.workspace_* only after checking the cell")

    def duration_for(self, position: np.ndarray, rotation: np.ndarray, requested: float = 0.0) -> float:
        """The shortest duration that keeps the move within the speed limits (at least ``requested``)."""
        p0, r0 = self.driver.current_pose()
        dist = float(np.linalg.norm(np.asarray(position) - p0))
        if dist > self.limits.max_step:
            raise SafetyError(f"move of {dist:.3f} m exceeds max_step {self.limits.max_step} m per command; refused")
        turn = float(np.max(np.abs(np.angle(np.exp(1j * (np.asarray(rotation) - r0))))))
        return max(requested, self.limits.min_duration, dist / self.limits.max_linear_speed, turn / self.limits.max_angular_speed)

    def move_to(self, position: np.ndarray, rotation: np.ndarray, duration: float = 0.0) -> float:
        """Check, slow down and send a move; returns the duration used."""
        self.check_target(position, rotation)
        used = self.duration_for(position, rotation, duration)
        self.driver.move_to(np.asarray(position, dtype=float), np.asarray(rotation, dtype=float), used)
        return used

    def set_gripper(self, closed: bool) -> None:
        self.driver.set_gripper(bool(closed))
