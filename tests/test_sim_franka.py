"""The Franka-like arm (kinematics against the published DH table, IK, gripper) and its three tasks."""

from __future__ import annotations

import math

import swim.sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)

import mujoco
import numpy as np
import pytest

from swim import actions as A
from swim.sim import mjcf
from swim.sim.env import SwimEnv, render_goal
from swim.sim.robots.base import Graspable
from swim.sim.robots.franka import FLANGE_D, PANDA_DH, TCP_OFFSET, Franka
from swim.hardware.episode import record_episode
from swim.hardware.sim import SimRobot
from swim.sim.rollout import make_policy
from swim.sim.tasks.base import get_task


def dh_forward(q: np.ndarray) -> np.ndarray:
    """(4, 4) TCP pose from the published Panda modified-DH table, independent of the MJCF."""

    def link(a: float, d: float, alpha: float, theta: float) -> np.ndarray:
        ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
        return np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -d * sa], [st * sa, ct * sa, ca, d * ca], [0, 0, 0, 1]])

    T = np.eye(4)
    for (a, d, alpha, _, _), qi in zip(PANDA_DH, q):
        T = T @ link(a, d, alpha, qi)
    return T @ link(0, FLANGE_D + TCP_OFFSET, 0, -math.pi / 4)


@pytest.fixture(scope="module")
def arm() -> tuple[Franka, mujoco.MjModel, mujoco.MjData]:
    sc = mjcf.MJCFScene("arm")
    mjcf.box(sc.worldbody, "table", (0.5, 0.5, 0.02), pos=(0.5, 0, -0.02))
    obj = mjcf.body(sc.worldbody, "cube", pos=(0.5, 0.1, 0.02))
    mjcf.freejoint(obj, "cube_free")
    mjcf.box(obj, "cube_geom", (0.02, 0.02, 0.02), mass=0.05)
    robot = Franka()
    robot.add_to(sc, (0, 0, 0), 0.0, [Graspable("cube")])
    m = mujoco.MjModel.from_xml_string(sc.to_xml())
    d = mujoco.MjData(m)
    robot.bind(m, d)
    robot.home()
    return robot, m, d


def test_mjcf_kinematics_match_the_published_dh_table(arm) -> None:
    robot, m, d = arm
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(robot.qlo, robot.qhi)
        d.qpos[robot.qadr] = q
        mujoco.mj_kinematics(m, d)
        p, R = robot.ee_pose()
        T = dh_forward(q)
        assert np.allclose(p, T[:3, 3], atol=1e-6)
        assert np.allclose(R, T[:3, :3], atol=1e-6)
    robot.home()


def test_rotation_set_maps_to_approach_directions(arm) -> None:
    robot = arm[0]
    assert np.allclose(robot.rotation_matrix((0, 0))[:, 2], [0, 0, -1])
    assert np.allclose(robot.rotation_matrix((0, -math.pi / 2))[:, 2], [1, 0, 0], atol=1e-12)
    diag = robot.rotation_matrix((0, -math.pi / 4))[:, 2]
    assert np.allclose(diag, [math.sqrt(0.5), 0, -math.sqrt(0.5)])
    # roll turns the finger axis about the approach axis
    y0, y1 = robot.rotation_matrix((0, 0))[:, 1], robot.rotation_matrix((-math.pi / 2, 0))[:, 1]
    assert abs(y0 @ y1) < 1e-9


def test_ik_reaches_what_it_claims_and_reports_the_unreachable(arm) -> None:
    robot, m, d = arm
    cases = (((0.0, 0.0), (0.5, -0.1, 0.15)), ((-math.pi / 4, -math.pi / 4), (0.6, -0.1, 0.2)), ((0.0, -math.pi / 2), (0.6, 0.2, 0.2)))
    for rot, point in cases:
        target, R = np.array(point), robot.rotation_matrix(rot)
        ik = robot.solve_ik(target, R)
        assert ik.reachable
        T = dh_forward(ik.qpos)
        assert np.linalg.norm(T[:3, 3] - target) < robot.pos_tolerance
        assert np.all(ik.qpos >= robot.qlo) and np.all(ik.qpos <= robot.qhi)
    far = robot.solve_ik(np.array([1.5, 0.0, 0.2]), robot.rotation_matrix((0, 0)))
    assert not far.reachable and far.pos_error > 0.3


def test_grasp_succeeds_only_with_the_object_between_the_fingers(arm) -> None:
    robot, m, d = arm
    mujoco.mj_resetData(m, d)
    robot.home()
    down = robot.rotation_matrix((0, 0))
    assert robot.move_to(np.array([0.5, -0.1, 0.06]), down).outcome == "ok"
    assert robot.grasp() is None and robot.holding is None  # closed on air
    robot.open_gripper()
    assert robot.move_to(np.array([0.5, 0.1, 0.1]), down, segments=2).outcome == "ok"
    assert robot.move_to(np.array([0.5, 0.1, 0.022]), down).outcome == "ok"
    assert robot.grasp() == "cube" and robot.holding == "cube"
    assert robot.move_to(np.array([0.5, 0.1, 0.2]), segments=3).outcome == "ok"
    assert d.xpos[m.body("cube").id][2] > 0.17


@pytest.mark.parametrize("name", ["cabinet", "veggies", "knife"])
def test_task_reset_step_success_and_oracle(name: str) -> None:
    with SimRobot(name) as robot:
        env = robot.env
        for seed in (0, 1):
            obs, info = env.reset(seed=seed)
            assert not info["success"] and not info["target_moved"]
            assert "target_pos" in info["privileged"]
            ep = record_episode(robot, make_policy("oracle"), seed)
            assert ep.success, (name, seed, ep.step_outcomes)
            assert env.task.target_moved(env.world) and ep.info["target_moved"]
            modes = ep.actions[:, 0]
            assert 3 <= (modes == 0).sum() <= 4 and 6 <= (modes == 1).sum() <= 10


def test_randomisation_changes_poses_colours_and_camera() -> None:
    env = SwimEnv("veggies")
    try:
        _, a = env.reset(seed=0)
        ea = env.world.extrinsics().T_base_cam
        rgba = env.world.model.geom_rgba.copy()
        _, b = env.reset(seed=1)
        assert not np.allclose(a["privileged"]["carrot_pos"], b["privileged"]["carrot_pos"])
        assert not np.allclose(ea, env.world.extrinsics().T_base_cam)
        assert not np.allclose(rgba, env.world.model.geom_rgba)
        # small jitter only: the camera moved by centimetres
        assert np.linalg.norm(ea[:3, 3] - env.world.extrinsics().T_base_cam[:3, 3]) < 0.05
    finally:
        env.close()


def test_goal_image_shows_the_task_achieved() -> None:
    task = get_task("cabinet")
    env = SwimEnv(task)
    try:
        obs, _ = env.reset(seed=4)
        goal = env.goal_image()
        assert goal.shape == obs["rgb"].shape
        assert np.abs(goal.astype(int) - obs["rgb"]).mean() > 2.0
        assert np.array_equal(goal, render_goal(task, 4)["rgb"])
        assert not env.task.success(env.world)  # the env itself is untouched
    finally:
        env.close()


def test_unreachable_grasp_through_the_env_is_recorded() -> None:
    env = SwimEnv("cabinet")
    try:
        env.reset(seed=0)
        _, _, _, _, info = env.step(A.affordance(np.array([0.02, 0.02]), 2.5))
        assert info["outcome"] == "unreachable"
    finally:
        env.close()
