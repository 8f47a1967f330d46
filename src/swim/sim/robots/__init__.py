"""Simulated robots: the shared interface (base) and the Franka-like arm and Stretch-like mobile manipulator."""
