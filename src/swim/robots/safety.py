"""Alias of :mod:`swim.hardware.safety` (the safety layer moved there with the robot interface)."""

from swim.hardware.safety import Driver, SafeArm, SafetyError, SafetyLimits

__all__ = ["Driver", "SafeArm", "SafetyError", "SafetyLimits"]
