import numpy as np
import pytest

from swim.config import ConfigError
from swim.hardware.safety import SafeArm, SafetyError, SafetyLimits


class RecordingDriver:
    def __init__(self):
        self.pose = (np.array([0.5, 0.0, 0.3]), np.zeros(3))
        self.sent = []

    def current_pose(self):
        return self.pose

    def move_to(self, position, rotation, duration):
        self.sent.append((position, rotation, duration))
        self.pose = (position, rotation)

    def set_gripper(self, closed):
        self.sent.append(("grip", closed))


def test_moves_inside_limits_are_slowed_to_the_speed_limit():
    drv = RecordingDriver()
    arm = SafeArm(drv, SafetyLimits())
    used = arm.move_to(np.array([0.5, 0.3, 0.3]), np.zeros(3), duration=0.1)
    assert used == pytest.approx(0.3 / 0.15)
    used = arm.move_to(np.array([0.5, 0.3, 0.3]), np.array([0.0, 0.0, -np.pi / 2]))
    assert used == pytest.approx((np.pi / 2) / 0.8)
    assert len(drv.sent) == 2


@pytest.mark.parametrize(
    "target, message",
    [((0.5, 0.0, -0.2), "z=-0.200"), ((np.nan, 0.0, 0.3), "not finite"), ((0.79, 0.44, 0.69), "max_step")],
)
def test_unsafe_commands_never_reach_the_driver(target, message):
    drv = RecordingDriver()
    drv.pose = (np.array([0.3, -0.4, 0.05]), np.zeros(3))
    with pytest.raises(SafetyError, match=message):
        SafeArm(drv, SafetyLimits()).move_to(np.array(target), np.zeros(3))
    assert drv.sent == []


def test_limits_validate():
    with pytest.raises(ConfigError, match="workspace_high"):
        SafetyLimits(workspace_low=(0, 0, 0), workspace_high=(1, 1, 0))
