"""Robots and cameras behind one interface: the MuJoCo world, a recording fake, a Franka, a Stretch; RealSense and replay cameras.

=================  ==========================================================================================
module             what it holds
=================  ==========================================================================================
``robot``          the :class:`~swim.hardware.robot.Robot` interface (connect / observe / execute / home / stop)
``sim``            the simulator as a robot (``--robot sim``: the benchmark's code path)
``arm``            a driver + camera + calibration as a robot; real arms run the simulator's executor
``safety``         :class:`~swim.hardware.safety.SafeArm`: the limits every driver command passes
``fake``           the recording fake driver (``--robot fake``, the tests' witness)
``franka``         Franka through panda-python (``swim[franka]``; untested on hardware)
``stretch``        Stretch through stretch_body (``swim[stretch]``; untested on hardware)
``camera``         the camera interface, frame fitting, the replay camera and its frame folders
``realsense``      RealSense through pyrealsense2, live or ``.bag`` (``swim[realsense]``; untested on hardware)
``calibration``    ChArUco hand-eye calibration and the versioned extrinsics file
``episode``        episodes on any robot, in the simulator's episode format
``backends``       robots and cameras by name, the robot config file
``geometry``       rotations and poses
=================  ==========================================================================================

Real backends import their libraries only when a robot of theirs connects. Guide: docs/real-robot.md.
"""
