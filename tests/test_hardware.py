"""swim.hardware: the robot interface, the simulator behind it (bitwise as before), the recording fake, replay frames,
the safety layer under arbitrary action sequences (hypothesis), stop on errors, calibration in simulation."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

os.environ.setdefault("MUJOCO_GL", "egl")

from swim import actions as A  # noqa: E402
from swim.camera import Extrinsics, Intrinsics, deproject  # noqa: E402
from swim.hardware.arm import ArmConfig, ArmRobot  # noqa: E402
from swim.hardware.backends import RobotConfig, make_robot  # noqa: E402
from swim.hardware.camera import fit_frame  # noqa: E402
from swim.hardware.replay import ReplayCamera, write_frames  # noqa: E402
from swim.hardware.episode import record_episode  # noqa: E402
from swim.hardware.fake import FakeDriver, FakeJointDriver  # noqa: E402
from swim.hardware.geometry import rotation_angle, rpy_to_matrix  # noqa: E402
from swim.hardware.robot import HardwareError, NotConnectedError  # noqa: E402
from swim.hardware.safety import SafetyLimits  # noqa: E402
from swim.hardware.sim import SimRobot  # noqa: E402
from swim.sim.robots.franka import franka_rotation  # noqa: E402


@pytest.mark.parametrize("task", ["veggies", "drawer"])
def test_sim_backend_records_the_simulators_episode_bit_for_bit(task: str) -> None:
    from swim.sim.env import SwimEnv
    from swim.sim.rollout import make_policy, policy_rng

    def direct(env: SwimEnv, policy, seed: int) -> tuple[np.ndarray, np.ndarray, list[str], bool]:
        """The simulator stepped by hand: frames, actions, outcomes, success."""
        obs, _ = env.reset(seed=seed)
        actions = policy.plan(env, obs, policy_rng(seed, policy.name))
        rgb, outcomes = [obs["rgb"]], []
        for a in actions:
            obs, _, _, _, info = env.step(a)
            rgb.append(obs["rgb"])
            outcomes.append(info["outcome"])
        return np.stack(rgb), np.asarray(actions, np.float32), outcomes, bool(info["success"])

    env = SwimEnv(task)
    try:
        expected = [direct(env, make_policy(p), s) for p, s in (("random", 3), ("oracle", 4))]
    finally:
        env.close()
    robot = SimRobot(task)
    assert not robot.is_connected and set(robot.features) >= {"rgb", "depth", "intrinsics", "extrinsics", "proprioception"}
    with pytest.raises(NotConnectedError):
        robot.observe()
    with robot:
        got = [record_episode(robot, make_policy(p), s) for p, s in (("random", 3), ("oracle", 4))]
        obs = robot.observe()
        assert obs["proprioception"].shape == robot.features["proprioception"].shape
    assert not robot.is_connected
    for (rgb, actions, outcomes, success), ep in zip(expected, got):
        assert np.array_equal(rgb, ep.rgb) and np.array_equal(actions, ep.actions)
        assert (outcomes, success) == (ep.step_outcomes, ep.success)
    assert got[1].success  # the oracle through the interface still solves the task


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    """One replay folder: the first view of veggies (a Franka task) with its extrinsics."""
    out = tmp_path_factory.mktemp("frames")
    with SimRobot("veggies") as robot:
        obs = robot.reset(0)
    write_frames(out, [(obs["rgb"], obs["depth"])], Intrinsics.from_array(obs["intrinsics"]), Extrinsics(obs["extrinsics"]))
    return out, obs


def test_replay_folder_round_trip(frames) -> None:
    folder, obs = frames
    with ReplayCamera(folder) as cam:
        rgb, depth = cam.read()
        again, _ = cam.read()  # past the end: the last frame again
        assert cam.intrinsics() == Intrinsics.from_array(obs["intrinsics"])
        assert np.allclose(cam.extrinsics().T_base_cam, obs["extrinsics"])
    assert np.array_equal(rgb, obs["rgb"]) and np.array_equal(again, rgb)
    assert np.max(np.abs(depth - obs["depth"])) <= 0.0005 + 1e-6  # stored in millimetres
    with pytest.raises(HardwareError, match="no camera.json"):
        ReplayCamera(folder / "missing").connect()


def test_fit_frame_keeps_deprojection() -> None:
    """A normalised pixel of the fitted (cropped, resized) frame deprojects to the point it shows in the native frame."""
    intr = Intrinsics(600.0, 610.0, 322.0, 238.0, 640, 480)
    rgb, depth = np.zeros((480, 640, 3), np.uint8), np.full((480, 640), 0.8, np.float32)
    _, d2, small = fit_frame(rgb, depth, intr, 64)
    assert d2.shape == (64, 64) and (small.width, small.height) == (64, 64)
    uv_small = np.array([[0.25, 0.75], [0.5, 0.5]])
    x_native = (80 + uv_small[:, 0] * 480) / 640  # the crop is columns 80..560
    uv_native = np.stack([x_native, uv_small[:, 1]], axis=1)
    assert np.allclose(deproject(uv_small, np.full(2, 0.8), small), deproject(uv_native, np.full(2, 0.8), intr))


def _fake(frames, limits: SafetyLimits | None = None, driver: FakeDriver | None = None) -> ArmRobot:
    folder, _ = frames
    config = ArmConfig() if limits is None else ArmConfig(limits=limits, home_position=tuple(
        np.clip(ArmConfig().home_position, limits.workspace_low, limits.workspace_high)))
    driver = driver if driver is not None else FakeDriver(position=config.home_position, rotation=config.home_rotation)
    return ArmRobot("franka", "fake", driver, ReplayCamera(folder), A.FRANKA, franka_rotation, config)


def _grasp_action(obs, point_base: np.ndarray) -> np.ndarray:
    from swim.camera import project

    uv, d = project(point_base, Intrinsics.from_array(obs["intrinsics"]), Extrinsics(obs["extrinsics"]))
    return A.affordance(uv, np.float32(d), (0.0, 0.0))


def test_fake_grasp_is_pre_grasp_then_grasp_then_close(frames) -> None:
    robot = _fake(frames)
    target = np.array([0.5, 0.05, 0.05])
    with robot:
        obs = robot.reset(0)
        log = robot.driver.log
        start = len(log)
        result = robot.execute(_grasp_action(obs, target))
    assert result.outcome == "ok" and result.holding == "object"
    steps = log[start:]
    assert steps[0][:2] == ("gripper", False)  # open first
    moves = [e for e in steps if e[0] == "move"]
    R = franka_rotation((0.0, 0.0))
    pre = target - ArmConfig().approach_distance * R[:, 2]
    assert np.allclose(moves[-2][1], pre, atol=1e-6) and np.allclose(moves[-1][1], target, atol=1e-5)
    assert steps[-1][:2] == ("gripper", True) and steps[-1][2] <= SafetyLimits().max_gripper_force
    assert rotation_angle(rpy_to_matrix(moves[-1][2]), R) < 1e-6


def test_out_of_workspace_is_unreachable_and_nothing_moves(frames) -> None:
    robot = _fake(frames)
    with robot:
        obs = robot.reset(0)
        n = len(robot.driver.log)
        far = robot.execute(_grasp_action(obs, np.array([0.5, 0.05, -0.3])))  # below the table: outside the box
        assert far.outcome == "unreachable" and robot.driver.log[n:] == []
        assert robot.execute(A.cartesian((0.0, 0.0, 0.25))).outcome == "ok"  # up to z = 0.65
        n = len(robot.driver.log)
        delta = robot.execute(A.cartesian((0.0, 0.0, 0.25)))  # 0.90 > 0.70: above the box
        assert delta.outcome == "unreachable" and robot.driver.log[n:] == []


def test_cartesian_grip_commands_reach_the_gripper_through_the_limits(frames) -> None:
    robot = _fake(frames)
    with robot:
        robot.reset(0)
        n = len(robot.driver.log)
        high = robot.execute(A.cartesian((0.0, 0.0, 0.05), A.GRIP_CLOSE))  # move, then open and close there
        steps = robot.driver.log[n:]
        assert [e[0] for e in steps][-2:] == ["gripper", "gripper"] and steps[-2][1] is False and steps[-1][1] is True
        assert steps[-1][2] <= SafetyLimits().max_gripper_force and high.outcome == "grasp_failed"  # air up there
        low = robot.driver.holds_below - robot.observe()["proprioception"][2] - 0.01
        for dz in np.full(int(np.ceil(-low / 0.2)), low / np.ceil(-low / 0.2)):
            result = robot.execute(A.cartesian((0.0, 0.0, dz), A.GRIP_CLOSE))
        assert result.outcome == "ok" and result.holding == "object"  # closed low enough to hold the fake's object
        n = len(robot.driver.log)
        assert robot.execute(A.cartesian((0.0, 0.0, 0.0), A.GRIP_OPEN)).holding is None
        assert robot.driver.log[n:][-1][:2] == ("gripper", False)
        for _ in range(5):  # up until the workspace's top refuses the move
            n = len(robot.driver.log)
            far = robot.execute(A.cartesian((0.0, 0.0, 0.25), A.GRIP_CLOSE))
            if far.outcome == "unreachable":
                break
        assert far.outcome == "unreachable" and robot.driver.log[n:] == []  # nothing moved, the gripper untouched


def test_a_bad_action_or_an_exception_stops_the_robot(frames) -> None:
    robot = _fake(frames)
    with robot:
        robot.reset(0)
        n = len(robot.driver.log)
        with pytest.raises(A.ActionError):
            robot.execute(np.full(A.DIM, np.nan, np.float32))
        assert robot.driver.log[n:] == [("stop",)]
    driver = robot.driver
    with pytest.raises(KeyboardInterrupt):
        with robot:
            robot.reset(0)
            raise KeyboardInterrupt  # Ctrl-C mid-episode
    assert driver.log[-1] == ("stop",) and not robot.is_connected


def test_fake_robot_records_episodes_with_the_hardware_mark(frames) -> None:
    from swim.sim.rollout import make_policy

    folder, obs = frames
    robot = make_robot("fake", camera="replay", frames=folder)
    with robot:
        ep = record_episode(robot, make_policy("random"), 7, "veggies")
    assert ep.robot == "franka" and ep.info["hardware"] == "fake" and ep.task == "veggies" and not ep.success
    assert len(ep.step_outcomes) == ep.length and set(ep.step_outcomes) <= {"ok", "unreachable", "blocked", "grasp_failed"}
    assert ep.rgb.shape[1:] == obs["rgb"].shape


def test_backend_selection_errors_and_missing_extras(frames, monkeypatch) -> None:
    import sys

    from swim.hardware.robot import MissingExtraError

    with pytest.raises(ValueError, match="renders its own camera"):
        make_robot("sim", task="veggies", camera="replay")
    with pytest.raises(ValueError, match="--camera replay needs --frames"):
        make_robot("fake", camera="replay")
    with pytest.raises(ValueError, match="cannot use --camera sim"):
        make_robot("fake", camera="sim")
    for module, kind, extra in (("panda_py", "franka", "franka"), ("stretch_body.robot", "stretch", "stretch")):
        monkeypatch.setitem(sys.modules, module.split(".")[0], None)  # as if not installed
        cfg = RobotConfig.for_robot(kind, host="10.0.0.2", frames=str(frames[0]))
        robot = make_robot(kind, config=cfg)  # building imports nothing
        with pytest.raises(MissingExtraError, match=rf"pip install 'swim\[{extra}\]'"):
            robot.connect()
        assert not robot.is_connected and not robot.camera.is_connected
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)
    with pytest.raises(MissingExtraError, match=r"swim\[realsense\]"):
        make_robot("fake", camera="realsense").connect()


# ---- the safety property ------------------------------------------------------------------------------------
FINITE = st.floats(-2.0, 2.0, allow_nan=False)
ANY = st.one_of(FINITE, st.sampled_from([math.nan, math.inf, -math.inf, 1e9, -1e9]))
ACTION = st.one_of(
    st.tuples(st.just(0.0), st.sampled_from(A.ROTATION_VALUES), st.sampled_from(A.ROTATION_VALUES),
              st.floats(0, 1), st.floats(0, 1), st.floats(0.05, 3.0), st.just(0.0), st.just(0.0), st.just(0.0)),
    st.tuples(st.just(1.0), st.just(0.0), st.just(0.0), st.just(0.0), st.just(0.0), st.just(0.0),
              st.floats(-0.25, 0.25), st.floats(-0.25, 0.25), st.floats(-0.25, 0.25)),
    st.tuples(*[ANY] * A.DIM),  # anything at all
)
LIMITS = SafetyLimits(workspace_low=(0.3, -0.3, 0.05), workspace_high=(0.7, 0.3, 0.6), max_linear_speed=0.1,
                      max_angular_speed=0.5, max_step=0.2, max_gripper_force=30.0)


def _assert_commands_within(driver: FakeDriver, limits: SafetyLimits, start: tuple[np.ndarray, np.ndarray]) -> None:
    lo, hi = np.asarray(limits.workspace_low), np.asarray(limits.workspace_high)
    p0, r0 = start
    for e in driver.log:
        if e[0] == "move":
            _, p, r, dur = e
            assert np.all(np.isfinite(p)) and np.all(np.isfinite(r)) and math.isfinite(dur)
            assert np.all(p >= lo - 1e-9) and np.all(p <= hi + 1e-9)
            dist = float(np.linalg.norm(p - p0))
            assert dist <= limits.max_step + 1e-9
            assert dur >= limits.min_duration and dist / dur <= limits.max_linear_speed + 1e-9
            assert rotation_angle(rpy_to_matrix(r0), rpy_to_matrix(r)) / dur <= limits.max_angular_speed + 1e-9
            p0, r0 = p, r
        elif e[0] == "gripper":
            assert 0.0 < e[2] <= limits.max_gripper_force
    if isinstance(driver, FakeJointDriver):
        jlo, jhi = driver.joint_limits()
        for q in driver.joints:
            assert np.all(np.isfinite(q)) and np.all(q >= jlo + limits.joint_margin - 1e-9) and np.all(q <= jhi - limits.joint_margin + 1e-9)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(actions=st.lists(ACTION, min_size=1, max_size=12))
def test_no_action_sequence_sends_a_command_outside_the_limits(frames, actions) -> None:
    robot = _fake(frames, LIMITS)
    with robot:
        robot.reset(0)
        start = robot.driver.current_pose()
        robot.driver.log.clear()
        for a in actions:
            try:
                robot.execute(np.asarray(a, dtype=np.float32))
            except A.ActionError:
                assert robot.driver.log[-1] == ("stop",)
    _assert_commands_within(robot.driver, LIMITS, start)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(actions=st.lists(ACTION, min_size=1, max_size=10))
def test_joint_solutions_stay_inside_the_joint_limits(frames, actions) -> None:
    """A Stretch-like joint driver: the safety layer refuses what would take a joint past its limit."""
    from swim.hardware.backends import stretch_arm_config
    from swim.hardware.stretch import StretchGeometry
    from swim.sim.robots.stretch import roll_rotation

    g = StretchGeometry()
    cfg = stretch_arm_config()
    driver = FakeJointDriver(g.joints, g.limits(), position=cfg.home_position, rotation=cfg.home_rotation, holds_below=10.0)
    folder, _ = frames
    robot = ArmRobot("stretch", "fake", driver, ReplayCamera(folder), A.STRETCH, lambda r: roll_rotation(float(r[0])), cfg)
    with robot:
        robot.reset(0)
        start = driver.current_pose()
        driver.log.clear()
        driver.joints.clear()
        for a in actions:
            try:
                robot.execute(np.asarray(a, dtype=np.float32))
            except A.ActionError:
                pass
    _assert_commands_within(driver, cfg.limits, start)


# ---- calibration -----------------------------------------------------------------------------------------
def test_calibration_recovers_a_simulated_camera_within_1cm_and_1deg(tmp_path) -> None:
    from swim.data.npz import DataFormatError
    from swim.hardware.calibration import load_extrinsics, pose_error, save_extrinsics, simulated_calibration

    result, truth = simulated_calibration(n=10)
    err_m, err_deg = pose_error(result.extrinsics, truth)
    assert result.poses >= 8 and err_m < 0.01 and err_deg < 1.0
    path = save_extrinsics(tmp_path / "extrinsics.json", result.extrinsics, method=result.method)
    assert np.allclose(load_extrinsics(path).T_base_cam, result.extrinsics.T_base_cam)
    path.write_text('{"format": "swim.extrinsics", "version": 99}')
    with pytest.raises(DataFormatError, match="version 99"):
        load_extrinsics(path)


def test_calibrate_robot_moves_through_the_limits_and_recovers_the_camera() -> None:
    """`swim calibrate` on an arm: the fake arm visits the poses (each move through SafeArm), a camera renders the
    board held in its hand at wherever the driver says the hand is, and hand-eye gives the camera pose back."""
    from swim.hardware.calibration import (BoardSpec, calibrate_robot, calibration_poses, ee_matrix, pose_error,
                                           simulate_views)
    from swim.hardware.camera import Camera
    from swim.hardware.geometry import pose_matrix

    board = BoardSpec()
    cam_pos, look_at = np.array([1.2, -0.2, 0.7]), np.array([0.5, 0.0, 0.35])
    z = (look_at - cam_pos) / np.linalg.norm(look_at - cam_pos)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    T_base_cam = pose_matrix(np.stack([x, np.cross(z, x), z], axis=1), cam_pos)
    T_ee_board = pose_matrix(np.eye(3), [-0.1, -0.14, 0.03])

    class BoardCamera(Camera):
        def __init__(self, driver):
            self.driver, self.on = driver, False

        is_connected = property(lambda self: self.on)

        def connect(self):
            self.on = True

        def disconnect(self):
            self.on = False

        def intrinsics(self):
            return Intrinsics.from_fovy(50.0, 640, 480)

        def read(self):
            rgb = simulate_views(board, T_base_cam, T_ee_board, [ee_matrix(*self.driver.current_pose())])[0][0]
            return rgb, np.ones(rgb.shape[:2], np.float32)

    home = ((0.5, 0.0, 0.35), (0.0, -math.pi / 2, math.pi))  # the hand's +z (and the board) towards the camera
    config = ArmConfig(home_position=home[0], home_rotation=home[1])
    driver = FakeDriver(*home)
    robot = ArmRobot("franka", "fake", driver, BoardCamera(driver), A.FRANKA, franka_rotation, config)
    with robot:
        robot.home()
        result = calibrate_robot(robot, calibration_poses(*home, n=8, seed=1), board)
    err_m, err_deg = pose_error(result.extrinsics, Extrinsics(T_base_cam))
    assert result.poses >= 6 and err_m < 0.01 and err_deg < 1.0
    _assert_commands_within(driver, config.limits, home)
