"""Robots and cameras behind one interface: the MuJoCo world, a recording fake, a Franka, a Stretch; RealSense and replay cameras.

Modules: :mod:`~swim.hardware.robot` (the interface), :mod:`~swim.hardware.safety` (the limits every
driver command passes), :mod:`~swim.hardware.geometry` (rotations and poses). Real backends import their
libraries only when selected.
"""
