"""Workspace, speed, step, force and joint limits between swim and a real robot's driver.

A driver (panda-python for a Franka, ``stretch_body`` for a Stretch, the recording fake of the tests) is
wrapped in :class:`SafeArm`; executors, homing and calibration only ever talk to the wrapper. Before a driver
is called, a command is refused with :class:`SafetyError` when

* a value is not finite (position, rotation, duration, force);
* the target lies outside the workspace box (base frame);
* the move from the current pose is longer than ``max_step`` (callers split long moves);
* the driver's joint solution for the target (a :class:`JointDriver`) is missing, not finite, or within
  ``joint_margin`` of a joint limit;
* the gripper force is not in (0, ``max_gripper_force``];

and durations are stretched so that no move exceeds the linear and angular speed limits. ``stop`` is never
refused. Rotations are (roll, pitch, yaw) in the base frame (:mod:`swim.hardware.geometry`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from swim.config import Config
from swim.errors import SwimError
from swim.hardware.geometry import rotation_angle, rpy_to_matrix


class SafetyError(SwimError, RuntimeError):
    """A command refused by the safety layer (nothing was sent to the robot)."""


@dataclass(frozen=True)
class SafetyLimits(Config):
    """Limits in the robot base frame (metres, radians, seconds, newtons). Set them for the cell before a first run."""

    workspace_low: tuple[float, float, float] = (0.25, -0.45, 0.02)
    workspace_high: tuple[float, float, float] = (0.80, 0.45, 0.70)
    max_linear_speed: float = 0.15  # m/s
    max_angular_speed: float = 0.8  # rad/s
    max_step: float = 0.6  # m per command
    min_duration: float = 0.5  # s
    max_gripper_force: float = 40.0  # N (the Franka Hand takes up to 70 N continuous)
    joint_margin: float = 0.02  # rad or m kept clear of every joint limit the driver reports

    def validate(self) -> None:
        lo, hi = np.asarray(self.workspace_low), np.asarray(self.workspace_high)
        self.check(lo.shape == (3,) and hi.shape == (3,), "workspace_low", "needs 3 values (x, y, z)")
        self.check(bool(np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))), "workspace_low", "must be finite")
        self.check(bool(np.all(lo < hi)), "workspace_high", "must exceed workspace_low on every axis")
        for name in ("max_linear_speed", "max_angular_speed", "max_step", "min_duration", "max_gripper_force"):
            value = getattr(self, name)
            self.check(bool(np.isfinite(value)) and value > 0, name, "must be positive and finite")
        self.check(bool(np.isfinite(self.joint_margin)) and self.joint_margin >= 0, "joint_margin", "must be >= 0")


class Driver(Protocol):
    """What a robot driver offers (implemented per robot in :mod:`swim.hardware`)."""

    def current_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), rotation (roll, pitch, yaw) (3,)) of the end effector in the base frame."""

    def move_to(self, position: np.ndarray, rotation: np.ndarray, duration: float) -> None:
        """Move the end effector there in ``duration`` s (blocking)."""

    def set_gripper(self, closed: bool, force: float) -> None:
        """Close (gripping with at most ``force`` N, or suction on) or open the gripper (blocking)."""

    def stop(self) -> None:
        """Stop every motion now and hold still."""


@runtime_checkable
class JointDriver(Protocol):
    """A driver whose Cartesian targets become joint targets: its solution is checked against its limits first."""

    def joint_targets(self, position: np.ndarray, rotation: np.ndarray) -> np.ndarray | None:
        """(n,) the joint values the driver would command for the pose, None if it has no solution."""

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """((n,), (n,)) lower and upper joint limits."""


class SafeArm:
    """The only path from swim to a :class:`Driver`: checks and slows every command."""

    def __init__(self, driver: Driver, limits: SafetyLimits) -> None:
        self.driver = driver
        self.limits = limits

    def check_target(self, position: np.ndarray, rotation: np.ndarray) -> None:
        """Raise :class:`SafetyError` unless the pose is finite, inside the workspace and within the joint limits."""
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
        if isinstance(self.driver, JointDriver):
            self.check_joints(self.driver.joint_targets(p, r))

    def check_joints(self, q: np.ndarray | None) -> None:
        """Raise :class:`SafetyError` unless ``q`` (n,) is finite and ``joint_margin`` inside the driver's limits."""
        if q is None:
            raise SafetyError("no joint solution for the target; refused")
        q = np.asarray(q, dtype=float)
        jlo, jhi = (np.asarray(v, dtype=float) for v in self.driver.joint_limits())  # type: ignore[attr-defined]
        if q.shape != jlo.shape or not np.all(np.isfinite(q)):
            raise SafetyError(f"joint solution {q.tolist()} is not {jlo.shape[0]} finite values; refused")
        m = self.limits.joint_margin
        bad = [f"joint {i}={v:.3f} not in [{a + m:.3f}, {b - m:.3f}]" for i, (v, a, b) in enumerate(zip(q, jlo, jhi))
               if not a + m <= v <= b - m]
        if bad:
            raise SafetyError(f"target needs joints outside their limits ({'; '.join(bad)}); refused")

    def duration_for(self, position: np.ndarray, rotation: np.ndarray, requested: float = 0.0) -> float:
        """The shortest duration that keeps the move within the speed limits (at least ``requested``)."""
        if not np.isfinite(requested):
            raise SafetyError(f"duration {requested} is not finite; refused")
        p0, r0 = (np.asarray(v, dtype=float) for v in self.driver.current_pose())
        if not (np.all(np.isfinite(p0)) and np.all(np.isfinite(r0))):
            raise SafetyError(f"the driver reports a non-finite pose {p0.tolist()} / {r0.tolist()}; refused to move")
        dist = float(np.linalg.norm(np.asarray(position) - p0))
        if dist > self.limits.max_step:
            raise SafetyError(f"move of {dist:.3f} m exceeds max_step {self.limits.max_step} m per command; refused")
        wrapped = float(np.max(np.abs(np.angle(np.exp(1j * (np.asarray(rotation) - r0))))))
        turn = max(wrapped, rotation_angle(rpy_to_matrix(r0), rpy_to_matrix(rotation)))
        return max(requested, self.limits.min_duration, dist / self.limits.max_linear_speed, turn / self.limits.max_angular_speed)

    def move_to(self, position: np.ndarray, rotation: np.ndarray, duration: float = 0.0) -> float:
        """Check, slow down and send a move; returns the duration used."""
        self.check_target(position, rotation)
        used = self.duration_for(position, rotation, duration)
        self.driver.move_to(np.asarray(position, dtype=float), np.asarray(rotation, dtype=float), used)
        return used

    def set_gripper(self, closed: bool, force: float | None = None) -> None:
        """Close (with ``force`` N, default ``max_gripper_force``) or open the gripper."""
        force = self.limits.max_gripper_force if force is None else float(force)
        if not (np.isfinite(force) and 0.0 < force <= self.limits.max_gripper_force):
            raise SafetyError(f"gripper force {force} N not in (0, {self.limits.max_gripper_force}]; refused")
        self.driver.set_gripper(bool(closed), force)

    def stop(self) -> None:
        """Stop now and hold still (never refused)."""
        self.driver.stop()
