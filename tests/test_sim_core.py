"""swim.sim core: MJCF helpers, camera conventions, executor validation and outcomes, env, rollout determinism."""

from __future__ import annotations

import math

import swim.sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from swim import actions as A
from swim.camera import deproject, project
from swim.sim import mjcf
from swim.sim.env import SwimEnv
from swim.sim.rendering import Renderer
from swim.hardware.episode import record_episode
from swim.hardware.sim import SimRobot
from swim.sim.rollout import make_policy
from swim.sim.tasks.base import get_task, task_names


@pytest.fixture(scope="module")
def env() -> SwimEnv:
    e = SwimEnv("veggies", image_size=64)
    yield e
    e.close()


@pytest.fixture(scope="module")
def robot() -> SimRobot:
    with SimRobot("veggies", image_size=64) as r:
        yield r


def test_mjcf_scene_compiles_with_joints_cameras_and_lights() -> None:
    sc = mjcf.MJCFScene("t")
    mjcf.light(sc.worldbody, "l", pos=(0, 0, 2))
    b = mjcf.body(sc.worldbody, "door", pos=(0.5, 0, 0.3))
    mjcf.hinge(b, "h", axis=(0, 0, 1), range_=(0, 1.5))
    mjcf.box(b, "panel", (0.01, 0.2, 0.2), rgba=(1, 0, 0, 1))
    s = mjcf.body(sc.worldbody, "drawer", pos=(0.5, 0.5, 0.3))
    mjcf.slide(s, "sl", axis=(1, 0, 0), range_=(0, 0.3))
    mjcf.capsule(s, None, 0.02, fromto=(0, 0, 0, 0.1, 0, 0))
    eye, target = np.array([0.0, -1.0, 1.0]), np.array([0.5, 0.0, 0.3])
    mjcf.camera(sc.worldbody, "cam", pos=eye, xyaxes=mjcf.look_at_xyaxes(eye, target), fovy=50)
    m = mujoco.MjModel.from_xml_string(sc.to_xml())
    assert m.njnt == 2 and m.ncam == 1 and m.nlight == 1
    assert tuple(m.jnt_range[m.joint("h").id]) == (0.0, 1.5)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    # the camera looks down its -z at the target
    forward = -d.cam_xmat[0].reshape(3, 3)[:, 2]
    assert np.allclose(forward, (target - eye) / np.linalg.norm(target - eye), atol=1e-6)


def test_fmt_formats_numbers_and_sequences() -> None:
    assert mjcf.fmt((1, 2.5, 1e-7)) == "1 2.5 1e-07"
    assert mjcf.fmt(True) == "true"
    q = mjcf.euler_quat(0, 0, math.pi / 2)
    assert np.allclose(q, [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)])


def test_rounded_and_full_precision_keep_a_scenes_number_text() -> None:
    """``rounded`` writes what fixed-point formatting writes; ``full_precision`` keeps every digit."""
    values = np.random.default_rng(0).uniform(-20, 20, 200)
    assert mjcf.fmt(mjcf.rounded(values, 4)).split() == [f"{v:.4f}".rstrip("0").rstrip(".") for v in values]
    assert mjcf.rounded(0.123456, 3) == 0.123
    assert [float(t) for t in mjcf.full_precision(values).split()] == values.tolist()


def test_mjcf_textures_meshes_and_ball_joints_compile() -> None:
    sc = mjcf.MJCFScene("t")
    mjcf.texture(sc.asset, "tex", "checker", (1, 1, 1), (0, 0, 0), mark="edge", markrgb=(0.5, 0.5, 0.5))
    mjcf.material(sc.asset, "checked", texture="tex", texrepeat=mjcf.full_precision((2.5, 2.5)), texuniform=True,
                  shininess=None)
    mjcf.mesh(sc.asset, "quad", (0, 0, 0, 1, 0, 0, 1, 0, 1, 0, 0, 1), (0, 1, 2, 0, 2, 3),
              texcoord=(0, 0, 1, 0, 1, 1, 0, 1), inertia="shell")
    b = mjcf.body(sc.worldbody, "b", pos=(0, 0, 1))
    mjcf.ball(b, "wrist")
    mjcf.ellipsoid(b, "egg", (0.03, 0.02, 0.04), material="checked")
    mjcf.geom(b, "face", "mesh", mesh="quad", material="checked", contype=0, conaffinity=0)  # a flat mesh has no hull
    m = mujoco.MjModel.from_xml_string(sc.to_xml())
    assert m.ntex == 1 and m.nmesh == 1 and m.jnt_type[0] == mujoco.mjtJoint.mjJNT_BALL
    assert tuple(m.mat_texrepeat[0]) == (2.5, 2.5) and m.mat_shininess[0] == 0.5  # MuJoCo's default kept
    assert np.allclose(m.geom_size[m.geom("egg").id], (0.03, 0.02, 0.04))


def test_rendered_depth_deprojects_onto_the_true_surfaces() -> None:
    """MuJoCo camera -> swim.camera: every pixel of the counter and of the back wall deprojects onto
    that box's surface, and a known point (the door's front centre) projects onto the door's pixels."""
    env = SwimEnv("cabinet", image_size=128)
    try:
        obs, _ = env.reset(seed=3)
        w = env.world
        seg = Renderer(w.model, 128, 128).segmentation(w.data, w.camera_id)[..., 0]
        intr, extr = w.intrinsics(), w.extrinsics()
        rows, cols = np.mgrid[0:128, 0:128]
        uv = np.stack([(cols + 0.5) / 128, (rows + 0.5) / 128], axis=-1)
        points = deproject(uv, obs["depth"], intr, extr)
        counter = seg == w.model.geom("counter").id
        wall = seg == w.model.geom("back_wall").id
        assert counter.sum() > 500 and wall.sum() > 300
        # every pixel of a box deprojects onto the box's surface (axis-aligned, fixed in the world)
        for mask, (centre, half) in ((counter, ((0.56, 0, -0.03), (0.36, 0.62, 0.03))), (wall, ((0.94, 0, 0.4), (0.02, 0.62, 0.4)))):
            dist = np.max(np.abs(points[mask] - np.array(centre)) - np.array(half), axis=-1)
            assert np.abs(dist).max() < 0.004
        top = counter & (points[..., 2] > -0.004)
        assert top.sum() > 0.8 * counter.sum()  # mostly the counter's top, seen from above
        # the centre of the door panel's front face projects onto the panel, at the rendered depth
        door = w.model.geom("cabinet/door_panel").id
        normal = w.robot.T_world_base()[:3, :3].T @ w.data.geom_xmat[door].reshape(3, 3)[:, 0]
        front = w.geom_pos("cabinet/door_panel") - w.model.geom_size[door][0] * normal
        uv_c, depth_c = project(front, intr, extr)
        r, c = int(uv_c[1] * 128), int(uv_c[0] * 128)
        assert seg[r, c] == door
        assert obs["depth"][r, c] == pytest.approx(depth_c, abs=0.02)
    finally:
        env.close()


@pytest.mark.parametrize(
    "action, message",
    [
        (np.full(9, np.nan, dtype=np.float32), "mode"),
        (A.affordance(np.array([np.nan, 0.5]), 0.8), "not finite"),
        (A.affordance(np.array([1.2, 0.5]), 0.8), "off the image"),
        (np.zeros(7, dtype=np.float32), "shape"),
        (np.zeros((2, 9), dtype=np.float32), "one action at a time"),
        (np.array([2, 0, 0, 0.5, 0.5, 0.8, 0, 0, 0], dtype=np.float32), "mode"),
        (A.affordance(np.array([0.5, 0.5]), 0.8, np.array([0.3, 0.0])), "rotations come from"),
    ],
)
def test_bad_actions_raise_clear_errors(env: SwimEnv, action: np.ndarray, message: str) -> None:
    env.reset(seed=0)
    q = env.world.data.qpos.copy()
    with pytest.raises(A.ActionError, match=message):
        env.step(action)
    assert np.array_equal(env.world.data.qpos, q)  # nothing moved


def test_unreachable_target_is_an_outcome_and_the_robot_stays(env: SwimEnv) -> None:
    env.reset(seed=0)
    q = env.world.robot.arm_qpos
    _, _, _, _, info = env.step(A.affordance(np.array([0.5, 0.05]), 2.9))  # far behind the kitchen
    assert info["outcome"] == "unreachable"
    assert np.allclose(env.world.robot.arm_qpos, q, atol=1e-3)


def test_grasp_on_empty_counter_fails_and_holds_nothing(env: SwimEnv) -> None:
    obs, _ = env.reset(seed=0)
    point = np.array([0.45, 0.15, 0.0])  # bare counter between the block and the vegetables
    uv, d = project(point, env.world.intrinsics(), env.world.extrinsics())
    _, _, _, _, info = env.step(A.affordance(uv, d, (0.0, 0.0)))
    assert info["outcome"] in ("grasp_failed", "blocked")
    assert info["outcome"] == "grasp_failed"
    assert info["holding"] is None
    # mode-1 afterwards moves the gripper by the delta
    before = env.world.robot.ee_pose()[0]
    _, _, _, _, info = env.step(A.cartesian(np.array([0.0, 0.0, 0.05])))
    assert info["outcome"] == "ok"
    assert np.allclose(env.world.robot.ee_pose()[0] - before, [0, 0, 0.05], atol=0.01)
    # pushing 15 cm down into the counter: the fingers stop on it, the move is blocked
    _, _, _, _, info = env.step(A.cartesian(np.array([0.0, 0.0, -0.15])))
    assert info["outcome"] == "blocked"
    assert env.world.robot.ee_pose()[0][2] > -0.02


def test_same_seed_same_episode_bitwise_and_reset_forgets_history() -> None:
    with SimRobot("knife") as r1, SimRobot("knife") as r2:
        policy = make_policy("random")
        record_episode(r1, policy, 11)  # some history in r1
        a, b = record_episode(r1, policy, 5), record_episode(r2, policy, 5)
        for field in ("rgb", "depth", "actions"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), field
        assert a.step_outcomes == b.step_outcomes and a.info == b.info
        c = record_episode(r2, policy, 6)
        assert not np.array_equal(a.rgb[0], c.rgb[0])


def test_random_policy_follows_the_paper_structure(robot: SimRobot) -> None:
    ep = record_episode(robot, make_policy("random"), 2)
    modes = ep.actions[:, 0]
    n0 = int((modes == 0).sum())
    assert 3 <= n0 <= 4 and np.all(modes[:n0] == 0) and np.all(modes[n0:] == 1)
    assert 6 <= len(modes) - n0 <= 10
    assert ep.rgb.shape == (len(modes) + 1, 64, 64, 3) and ep.depth.shape == (len(modes) + 1, 64, 64)
    # the grasp's depth is the depth image's value at its pixel, plus the robot's grasp offset behind the surface
    row, col = int(ep.actions[0, 4] * 64), int(ep.actions[0, 3] * 64)
    want = ep.depth[0, row, col] + robot.action_spec.grasp_depth_offset
    assert ep.actions[0, 5] == pytest.approx(float(np.clip(want, 0.05, 3.0)), abs=1e-5)
    assert set(ep.step_outcomes) <= {"ok", "unreachable", "blocked", "grasp_failed"}


def test_random_policy_pixel_box(robot: SimRobot) -> None:
    ep = record_episode(robot, make_policy("random", pixel_box=(0.4, 0.5, 0.6, 0.7)), 4)
    first = ep.actions[ep.actions[:, 0] == 0]
    assert np.all((first[:, 3] >= 0.4) & (first[:, 3] <= 0.6) & (first[:, 4] >= 0.5) & (first[:, 4] <= 0.7))
    with pytest.raises(A.ActionError, match="pixel box"):
        make_policy("random", pixel_box=(0.6, 0.0, 0.4, 1.0))


def test_gym_registration_and_observation_layout() -> None:
    e = gym.make("swim/Knife-v0")
    try:
        obs, info = e.reset(seed=1)
        assert obs["rgb"].shape == (64, 64, 3) and obs["rgb"].dtype == np.uint8
        assert obs["depth"].shape == (64, 64) and obs["depth"].dtype == np.float32
        assert obs["intrinsics"].shape == (6,) and obs["extrinsics"].shape == (4, 4)
        assert {"success", "privileged", "outcome", "holding", "target_moved"} <= set(info)
        assert info["success"] is False and info["target_moved"] is False
    finally:
        e.close()


def test_registry_lists_franka_tasks_and_rejects_unknown() -> None:
    names = task_names()
    assert names[:3] == ["cabinet", "veggies", "knife"]
    with pytest.raises(ValueError, match="known tasks"):
        get_task("fridge")


def test_cartesian_grip_commands_release_and_grasp_where_the_gripper_is() -> None:
    env = SwimEnv("cabinet", image_size=64)
    try:
        env.reset(seed=0)
        grasp = env.oracle_actions()[0]
        _, _, _, _, info = env.step(grasp)
        held = info["holding"]
        assert info["outcome"] == "ok" and held is not None
        still = np.zeros(3, np.float32)
        _, _, _, _, info = env.step(A.cartesian(still))  # grip 0: the gripper keeps what it holds
        assert info["holding"] == held
        _, _, _, _, info = env.step(A.cartesian(still, A.GRIP_OPEN))
        assert info["outcome"] == "ok" and info["holding"] is None and env.world.robot.holding is None
        _, _, _, _, info = env.step(A.cartesian(still, A.GRIP_CLOSE))  # the handle is still between the fingers
        assert info["outcome"] == "ok" and info["holding"] == held
        env.step(A.cartesian(still, A.GRIP_OPEN))
        _, _, _, _, info = env.step(A.cartesian(np.array([0.0, 0.0, 0.2], np.float32), A.GRIP_CLOSE))  # above it: air
        assert info["outcome"] == "grasp_failed" and info["holding"] is None
    finally:
        env.close()
