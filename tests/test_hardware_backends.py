"""The real backends (Franka via panda-python, Stretch via stretch_body, RealSense via pyrealsense2) against small
recording stand-ins of those libraries injected into sys.modules: what the drivers send, in which order, within
which limits. This checks swim's side of the documented APIs only; none of it has run on hardware."""

from __future__ import annotations

import os
import sys
import types

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from swim import actions as A  # noqa: E402
from swim.camera import Extrinsics, Intrinsics, project  # noqa: E402
from swim.hardware.backends import RobotConfig, make_robot  # noqa: E402
from swim.hardware.replay import write_frames  # noqa: E402
from swim.hardware.geometry import matrix_to_quat_xyzw  # noqa: E402
from swim.sim.robots.franka import franka_rotation  # noqa: E402

FRANKA_Q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])


@pytest.fixture
def frames(tmp_path):
    """A replay folder of one 64x64 view of a table 0.5 m below a camera looking straight down at (0.5, 0, 0)."""
    intr = Intrinsics.from_fovy(60.0, 64, 64)
    R = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    extr = Extrinsics.from_rt(R, [0.5, 0.0, 0.6])
    write_frames(tmp_path, [(np.full((64, 64, 3), 128, np.uint8), np.full((64, 64), 0.58, np.float32))], intr, extr)
    return tmp_path, intr, extr


def _grasp_at(point, intr, extr):
    uv, d = project(np.asarray(point, dtype=np.float64), intr, extr)
    return A.affordance(uv, np.float32(d), (0.0, 0.0))


# ---- Franka ----------------------------------------------------------------------------------------------
def _panda_module(calls: list) -> types.ModuleType:
    state = {"p": np.array([0.45, 0.0, 0.40]), "q": matrix_to_quat_xyzw(franka_rotation((0.0, 0.0)))}

    class Context:
        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def ok(self):
            return True

    class Panda:
        def __init__(self, host):
            calls.append(("Panda", host))

        def get_position(self):
            return state["p"].copy()

        def get_orientation(self):
            return state["q"].copy()

        def get_state(self):
            return types.SimpleNamespace(q=FRANKA_Q.copy())

        def start_controller(self, ctrl):
            calls.append(("start_controller",))

        def stop_controller(self):
            calls.append(("stop_controller",))

        def create_context(self, frequency, max_runtime):
            calls.append(("context", frequency, max_runtime))
            return Context()

    class CartesianImpedance:
        def set_control(self, position, orientation):
            state["p"], state["q"] = np.asarray(position, float), np.asarray(orientation, float)
            calls.append(("set_control", state["p"].copy()))

    class Gripper:
        def __init__(self, host):
            self.grasped = False

        def grasp(self, width, speed, force, eps_in, eps_out):
            calls.append(("grasp", force))
            self.grasped = True
            return True

        def move(self, width, speed):
            calls.append(("gripper_move", width))
            self.grasped = False
            return True

        def read_once(self):
            return types.SimpleNamespace(is_grasped=self.grasped, width=0.03)

        def stop(self):
            calls.append(("gripper_stop",))

    def ik(position, orientation, q_init):
        calls.append(("ik", np.asarray(position, float).copy()))
        return FRANKA_Q + 0.01 if np.asarray(position)[2] > 0 else np.full(7, np.nan)

    mod = types.ModuleType("panda_py")
    mod.Panda, mod.ik = Panda, ik
    mod.controllers = types.SimpleNamespace(CartesianImpedance=CartesianImpedance)
    mod.libfranka = types.SimpleNamespace(Gripper=Gripper)
    return mod


@pytest.fixture
def fast_clock(monkeypatch):
    """The Franka driver streams set-points in real time; a clock that advances 50 ms per reading keeps tests fast."""
    import swim.hardware.franka as F

    t = {"now": 0.0}

    def monotonic():
        t["now"] += 0.05
        return t["now"]

    monkeypatch.setattr(F.time, "monotonic", monotonic)


def test_franka_grasp_through_panda_python(frames, monkeypatch, fast_clock) -> None:
    calls: list = []
    monkeypatch.setitem(sys.modules, "panda_py", _panda_module(calls))
    folder, intr, extr = frames
    robot = make_robot("franka", config=RobotConfig.for_robot("franka", host="172.16.0.2", frames=str(folder)))
    target = np.array([0.5, 0.05, 0.04])
    with robot:
        assert calls[:2] == [("Panda", "172.16.0.2"), ("start_controller",)]
        robot.reset(0)
        calls.clear()
        result = robot.execute(_grasp_at(target, intr, extr))
        assert result.outcome == "ok" and result.holding == "object"
        kinds = [c[0] for c in calls]
        # every move's joint solution is checked before it is streamed; open, pre-grasp, grasp, close
        assert kinds[0] == "ik" and kinds.index("gripper_move") < kinds.index("grasp") and kinds[-1] == "grasp"
        set_points = [c[1] for c in calls if c[0] == "set_control"]
        pre = target - 0.08 * franka_rotation((0.0, 0.0))[:, 2]
        assert np.allclose(set_points[-1], target) and any(np.allclose(p, pre) for p in set_points)
        assert max(c[1] for c in calls if c[0] == "grasp") <= robot.config.limits.max_gripper_force
        # steps between streamed set-points stay under the speed limit (50 ms clock ticks)
        steps = np.linalg.norm(np.diff(np.stack(set_points), axis=0), axis=1)
        assert steps.max() <= robot.config.limits.max_linear_speed * 0.05 * 1.0001
        n = len(calls)
        with pytest.raises(A.ActionError):
            robot.execute(np.full(A.DIM, np.nan, np.float32))
        assert [c[0] for c in calls[n:]] == ["set_control", "gripper_stop"]  # stop: hold the current pose
    assert calls[-1] == ("stop_controller",)


def test_franka_ik_failure_is_unreachable(frames, monkeypatch, fast_clock) -> None:
    calls: list = []
    monkeypatch.setitem(sys.modules, "panda_py", _panda_module(calls))
    folder, intr, extr = frames
    limits = {"workspace_low": (0.25, -0.45, -0.1), "workspace_high": (0.8, 0.45, 0.7)}
    cfg = RobotConfig.for_robot("franka", host="h", frames=str(folder))
    cfg = cfg.with_overrides({f"arm.limits.{k}": ",".join(map(str, v)) for k, v in limits.items()})
    with make_robot("franka", config=cfg) as robot:
        robot.reset(0)
        n = len(calls)
        assert robot.execute(_grasp_at([0.5, 0.0, -0.05], intr, extr)).outcome == "unreachable"  # ik gives NaN
        assert not any(c[0] in ("set_control", "grasp") for c in calls[n:])


# ---- Stretch ---------------------------------------------------------------------------------------------
def _stretch_module(calls: list) -> types.ModuleType:
    class Joint:
        def __init__(self, name, pos):
            self.name, self.status = name, {"pos": pos}

        def move_to(self, x, v_m=None):
            calls.append((self.name, float(x), v_m))
            self.status["pos"] = float(x)

    class Base:
        def translate_by(self, dx, v_m=None):
            calls.append(("base", float(dx), v_m))

    class EndOfArm:
        def __init__(self):
            self.joints = {"stretch_gripper": Joint("stretch_gripper", 0.0), "wrist_roll": Joint("wrist_roll", 0.0)}

        def move_to(self, name, x):
            calls.append((name, float(x)))
            # the fingers stop on an object half way when closing
            self.joints[name].status["pos"] = float(x) if name != "stretch_gripper" or x > 0 else -20.0

        def get_joint(self, name):
            return self.joints[name]

    class Robot:
        def __init__(self):
            self.lift, self.arm = Joint("lift", 0.3), Joint("arm", 0.1)
            self.base, self.end_of_arm = Base(), EndOfArm()

        def startup(self):
            calls.append(("startup",))
            return True

        def push_command(self):
            calls.append(("push",))

        def wait_command(self, timeout):
            pass

        def stop(self):
            calls.append(("robot_stop",))

    pkg, sub = types.ModuleType("stretch_body"), types.ModuleType("stretch_body.robot")
    sub.Robot = Robot
    pkg.robot = sub
    return pkg, sub


def test_stretch_moves_joints_within_limits(frames, monkeypatch) -> None:
    from swim.hardware.stretch import StretchGeometry

    calls: list = []
    pkg, sub = _stretch_module(calls)
    monkeypatch.setitem(sys.modules, "stretch_body", pkg)
    monkeypatch.setitem(sys.modules, "stretch_body.robot", sub)
    folder, _, _ = frames
    robot = make_robot("stretch", config=RobotConfig.for_robot("stretch", frames=str(folder)))
    g = StretchGeometry()
    lo, hi = g.limits()
    with robot:
        robot.reset(0)
        assert calls[0] == ("startup",)
        home = np.asarray(robot.config.home_position)
        assert np.allclose(robot.driver.current_pose()[0], home)
        calls.clear()
        assert robot.execute(A.cartesian((0.0, -0.2, 0.1))).outcome == "ok"  # extend the arm by 0.2, lift by 0.1
        lifts = [c[1] for c in calls if c[0] == "lift"]
        arms = [c[1] for c in calls if c[0] == "arm"]
        assert np.isclose(lifts[-1], 0.55) and np.isclose(arms[-1], 0.25)
        assert all(lo[1] <= v <= hi[1] for v in lifts) and all(lo[2] <= v <= hi[2] for v in arms)
        n = len(calls)
        assert robot.execute(A.cartesian((0.0, -0.2, 0.0))).outcome == "ok"
        assert robot.execute(A.cartesian((0.0, -0.2, 0.0))).outcome == "unreachable"  # the arm would pass 0.52
        assert max(c[1] for c in calls[n:] if c[0] == "arm") <= hi[2] - robot.config.limits.joint_margin
        robot.body.open_gripper()
        assert robot.body.grasp() == "object"  # fingers stopped short of closed
    assert calls[-1] == ("robot_stop",)


# ---- RealSense -------------------------------------------------------------------------------------------
def _realsense_module(calls: list, H: int = 48, W: int = 64) -> types.ModuleType:
    rs = types.ModuleType("pyrealsense2")
    rs.stream = types.SimpleNamespace(depth="depth", color="color")
    rs.format = types.SimpleNamespace(z16="z16", rgb8="rgb8")
    intr = types.SimpleNamespace(fx=50.0, fy=51.0, ppx=31.5, ppy=23.5, width=W, height=H)

    class Frame:
        def __init__(self, data):
            self.data = data

        def __bool__(self):
            return True

        def get_data(self):
            return self.data

    class Frames:
        def get_color_frame(self):
            return Frame(np.full((H, W, 3), 7, np.uint8))

        def get_depth_frame(self):
            return Frame(np.full((H, W), 800, np.uint16))

    class Profile:
        def get_device(self):
            dev = types.SimpleNamespace(first_depth_sensor=lambda: types.SimpleNamespace(get_depth_scale=lambda: 0.001),
                                        as_playback=lambda: types.SimpleNamespace(set_real_time=lambda v: calls.append(("real_time", v))))
            return dev

        def get_stream(self, s):
            return types.SimpleNamespace(as_video_stream_profile=lambda: types.SimpleNamespace(get_intrinsics=lambda: intr))

    class Config:
        def enable_device(self, serial):
            calls.append(("device", serial))

        def enable_device_from_file(self, path, repeat_playback):
            calls.append(("bag", path, repeat_playback))

        def enable_stream(self, *args):
            calls.append(("stream",) + args)

    class Pipeline:
        def start(self, config):
            calls.append(("start",))
            return Profile()

        def wait_for_frames(self):
            return Frames()

        def stop(self):
            calls.append(("stop",))

    class Align:
        def __init__(self, to):
            calls.append(("align", to))

        def process(self, frames):
            return frames

    rs.pipeline, rs.config, rs.align = Pipeline, Config, Align
    return rs


def test_realsense_aligned_frames_and_pixel_convention(monkeypatch, tmp_path) -> None:
    from swim.hardware.replay import ReplayCamera
    from swim.hardware.realsense import RealSenseCamera

    calls: list = []
    monkeypatch.setitem(sys.modules, "pyrealsense2", _realsense_module(calls))
    with RealSenseCamera(serial="123", width=64, height=48, fps=15) as cam:
        rgb, depth = cam.read()
        intr = cam.intrinsics()
    assert ("device", "123") in calls and ("stream", "color", 64, 48, "rgb8", 15) in calls and ("align", "color") in calls
    assert calls[-1] == ("stop",)
    assert rgb.shape == (48, 64, 3) and depth.dtype == np.float32 and np.allclose(depth, 0.8)
    assert (intr.cx, intr.cy) == (32.0, 24.0)  # librealsense's pixel centres -> swim's pixel corners
    calls.clear()
    bag = tmp_path / "take.bag"
    with ReplayCamera(bag) as cam:  # a .bag replays through pyrealsense2
        cam.read()
    assert ("bag", str(bag), False) in calls and ("real_time", False) in calls
