"""The Stretch-like robot and its kitchen tasks (drawer, dishwasher, can)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import swim.sim.rendering  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
from swim import actions as A
from swim.sim.env import SwimEnv
from swim.sim.executor import Executor
from swim.sim.robots import stretch as S
from swim.sim.tasks.base import get_task, task_names
from swim.sim.world import World

TASKS = ("drawer", "dishwasher", "can")


@pytest.fixture(scope="module", params=TASKS)
def world(request) -> World:
    w = World(get_task(request.param), 64)
    yield w
    w.close()


# ---- kinematics ----------------------------------------------------------------------------------


def test_ik_round_trip_inside_the_workspace():
    rng = np.random.default_rng(0)
    for _ in range(200):
        q = rng.uniform(S.Q_LO, S.Q_HI)
        p = S.forward_kinematics(q)
        sol = S.stretch_ik(p, q[3])
        assert sol.reachable, sol.reason
        np.testing.assert_allclose(sol.qpos, q, atol=1e-12)
        np.testing.assert_allclose(S.forward_kinematics(sol.qpos), p, atol=1e-12)


@pytest.mark.parametrize(
    "offset, joint",
    [((0, -(S.ARM_RANGE[1] + 0.05), 0), "arm"), ((0, 0.05, 0), "arm"), ((0, -0.2, S.LIFT_RANGE[1] + 0.1), "lift"), ((0.5, -0.2, 0.3), "base_x")],
)
def test_ik_reports_unreachable_points(offset, joint):
    p = S.forward_kinematics(np.zeros(4)) + np.asarray(offset)
    sol = S.stretch_ik(p, 0.0)
    assert not sol.reachable
    assert sol.reason.startswith(joint)
    assert np.all(sol.qpos >= S.Q_LO) and np.all(sol.qpos <= S.Q_HI)


def test_roll_outside_its_range_and_non_roll_rotations_are_unreachable():
    assert not S.stretch_ik(S.forward_kinematics(S.HOME), 0.5).reachable
    for roll in A.ROTATION_VALUES:
        r, err = S.nearest_roll(S.roll_rotation(roll))
        assert abs(r - roll) < 1e-9 and err < 1e-9
    # a pitch (about base x) cannot be made by the roll joint
    pitched = S.roll_rotation(0.0) @ np.array([[1, 0, 0], [0, math.cos(0.4), -math.sin(0.4)], [0, math.sin(0.4), math.cos(0.4)]])
    assert S.nearest_roll(pitched)[1] > 0.3


def test_robot_reaches_ik_targets_physically(world):
    world.reset(0)
    robot = world.robot
    start = robot.ee_pose()[0]
    for target, roll in ((start + [0.1, -0.1, 0.1], -math.pi / 4), (start + [-0.05, -0.2, -0.05], -math.pi / 2)):
        move = robot.move_to(target, robot.rotation_matrix((roll, 0.0)))
        assert move.outcome == "ok"
        p, R = robot.ee_pose()
        assert np.linalg.norm(p - target) < 0.01
        assert S.nearest_roll(R)[0] == pytest.approx(roll, abs=0.03)
    far = start + [0.0, -0.8, 0.0]  # beyond the arm's 0.52 m
    before = robot.arm_qpos
    assert robot.move_to(far).outcome == "unreachable"
    np.testing.assert_array_equal(robot.arm_qpos, before)


def test_camera_stays_calibrated_when_the_base_drives():
    w = World(get_task("drawer"), 64)
    try:
        w.reset(1)
        T0 = w.extrinsics().T_base_cam
        base_x0 = w.joint_qpos("stretch/base_x")
        Executor(w).execute(A.cartesian(np.array([0.1, 0.0, 0.0], dtype=np.float32)))
        assert w.joint_qpos("stretch/base_x") - base_x0 == pytest.approx(0.1, abs=0.01)
        np.testing.assert_allclose(w.extrinsics().T_base_cam, T0, atol=1e-9)
    finally:
        w.close()


# ---- tasks ----------------------------------------------------------------------------------------


def test_tasks_are_registered_with_the_stretch():
    names = task_names()
    for name in TASKS:
        assert name in names
        assert get_task(name).robot_name == "stretch"


def test_reset_observation_and_privileged_state(world):
    task = world.task
    world.reset(3)
    obs = world.observe()
    assert obs["rgb"].shape == (64, 64, 3) and obs["rgb"].dtype == np.uint8
    assert obs["depth"].shape == (64, 64) and np.all(np.isfinite(obs["depth"])) and obs["depth"].min() > 0.1
    priv = task.privileged(world)
    assert priv["target_pos"].shape == (3,) and priv["target_joint"].shape == (1,)
    assert not task.success(world) and not task.target_moved(world)
    # the handle is in view and the depth image sees it at its distance
    from swim.camera import pixel_index, project

    uv, depth = project(priv["target_pos"], world.intrinsics(), world.extrinsics())
    assert np.all((uv > 0.05) & (uv < 0.95))
    row, col = pixel_index(uv, world.intrinsics())
    assert abs(obs["depth"][row, col] - depth) < 0.05


def test_closed_parts_stay_closed_when_left_alone(world):
    import mujoco

    world.reset(6)
    mujoco.mj_step(world.model, world.data, nstep=200)  # one second, nobody touching anything
    assert abs(world.task.joint_value(world)) < 0.005
    assert not world.task.target_moved(world)


def test_oracle_succeeds_through_the_executor(world):
    task = world.task
    for seed in (0, 1, 2):
        world.reset(seed)
        actions = task.oracle(world)
        modes = actions[:, 0].astype(int).tolist()
        n0 = modes.count(0)
        assert 3 <= n0 <= 4 and modes == [0] * n0 + [1] * (len(modes) - n0)
        A.validate(actions, A.STRETCH)
        ex = Executor(world)
        outcomes = [ex.execute(a).outcome for a in actions]
        assert outcomes[0] == "ok" and world.robot.holding is not None
        assert task.success(world), (seed, outcomes, task.privileged(world))
        assert task.target_moved(world)


def test_a_few_mode0_grasp_steps_alone_do_not_open_it(world):
    """The success predicate needs the part opened: a grasp alone leaves it closed."""
    task = world.task
    world.reset(4)
    ex = Executor(world)
    assert ex.execute(task.oracle(world)[0]).outcome == "ok"
    assert not task.success(world)


def test_same_seed_same_episode_other_seed_other_scene():
    runs = []
    for seed in (7, 7, 8):
        w = World(get_task("can"), 64)
        try:
            w.reset(seed)
            frames = [w.observe()["rgb"]]
            ex = Executor(w)
            for a in w.task.oracle(w):
                ex.execute(a)
            frames.append(w.observe()["rgb"])
            runs.append((np.stack(frames), w.data.qpos.copy()))
        finally:
            w.close()
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert np.abs(runs[0][0][0].astype(int) - runs[2][0][0].astype(int)).mean() > 2.0


def test_reset_restores_the_scene_after_an_episode(world):
    world.reset(5)
    first = world.observe()["rgb"]
    ex = Executor(world)
    for a in world.task.oracle(world):
        ex.execute(a)
    world.reset(5)
    np.testing.assert_array_equal(world.observe()["rgb"], first)


# ---- suction ----------------------------------------------------------------------------------------


def _grasp_at(world: World, point: np.ndarray, roll: float) -> str:
    ex = Executor(world)
    return ex.execute(world.task.point_action(world, point, (roll, 0.0))).outcome


def _on_body(world: World, body: str, local: np.ndarray) -> np.ndarray:
    """A point given in ``body``'s frame, in the robot base frame."""
    b = world.model.body(body).id
    p = world.data.xpos[b] + world.data.xmat[b].reshape(3, 3) @ np.asarray(local, dtype=np.float64)
    return world.robot.to_base(p)


def test_suction_on_the_small_can_tab_needs_the_cups_along_it():
    w = World(get_task("can"), 64)
    try:
        outcomes = {}
        for roll in A.ROTATION_VALUES:
            w.reset(2)
            outcomes[roll] = _grasp_at(w, w.task.privileged(w)["target_pos"], roll)
        assert outcomes[0.0] == "ok"
        assert outcomes[-math.pi / 4] == "grasp_failed" and outcomes[-math.pi / 2] == "grasp_failed"
    finally:
        w.close()



def test_a_target_on_the_lid_behind_the_can_tab_is_reached_through_the_tab():
    """A pixel on the lid's top at the tab's height deprojects behind the tab's face: the cups start far enough
    back (``STRETCH_APPROACH``) to drive in, meet the face and seal; from the arms' 8 cm the pre-grasp point lies
    over the lid already and the grasp fails."""
    w = World(get_task("can"), 64)
    try:
        outcomes = {}
        for distance in (S.STRETCH_APPROACH, 0.08):
            w.reset(2)
            w.robot.approach_distance = distance
            tab = w.task.privileged(w)["target_pos"]
            outcomes[distance] = _grasp_at(w, tab + [0.0, -0.15, 0.0], 0.0)
            held = w.robot.holding
            if distance == S.STRETCH_APPROACH:
                assert held == "can/lid"
        assert outcomes == {S.STRETCH_APPROACH: "ok", 0.08: "grasp_failed"}
    finally:
        w.close()

def test_suction_on_nothing_or_on_the_fixed_kitchen_fails():
    w = World(get_task("drawer"), 64)
    try:
        w.reset(0)
        handle = w.task.privileged(w)["target_pos"]
        # in mid air in front of the drawer
        assert _grasp_at(w, handle + [0.0, 0.15, 0.0], 0.0) == "grasp_failed"
        assert w.robot.holding is None
        # on the (fixed) cabinet door below the drawer
        w.reset(0)
        door = w.model.geom("drawer/door#cabinet")
        assert _grasp_at(w, _on_body(w, "drawer/cabinet", door.pos + [0.0, door.size[1], 0.0]), 0.0) == "grasp_failed"
        # the flat drawer front beside the handle seals at any roll
        w.reset(0)
        front = w.model.geom("drawer/front#cabinet")
        assert _grasp_at(w, _on_body(w, "drawer/drawer", front.pos + [0.15, front.size[1], 0.0]), -math.pi / 2) == "ok"
        assert w.robot.holding == "drawer/drawer"
    finally:
        w.close()


def test_bad_and_unreachable_actions(world):
    world.reset(0)
    ex = Executor(world)
    with pytest.raises(A.ActionError):
        ex.execute(np.full(9, np.nan, dtype=np.float32))
    with pytest.raises(A.ActionError):
        ex.execute(A.affordance(np.array([1.2, 0.5], dtype=np.float32), np.float32(1.0)))
    before = world.robot.arm_qpos
    far = A.affordance(np.array([0.5, 0.5], dtype=np.float32), np.float32(2.9))  # 3 m away: out of reach
    assert ex.execute(far).outcome == "unreachable"
    np.testing.assert_array_equal(world.robot.arm_qpos, before)


# ---- the gym env ------------------------------------------------------------------------------------


def test_env_at_128_pixels_and_goal_image():
    env = SwimEnv("dishwasher", image_size=128)
    try:
        obs, info = env.reset(seed=11)
        assert obs["rgb"].shape == (128, 128, 3) and obs["intrinsics"][4] == 128
        assert not info["success"]
        for a in env.oracle_actions():
            obs, _, _, _, info = env.step(a)
        assert info["success"] and info["target_moved"] and info["holding"] == "dishwasher/door"
        goal = env.goal_image()
        assert goal.shape == (128, 128, 3)
        # the goal view shows the opened door: close to the oracle's final frame, far from the first
        first, _ = env.reset(seed=11)
        d_goal_final = np.abs(goal.astype(int) - obs["rgb"].astype(int)).mean()
        d_goal_first = np.abs(goal.astype(int) - first["rgb"].astype(int)).mean()
        assert d_goal_final < 0.5 * d_goal_first
    finally:
        env.close()


@pytest.mark.slow
@pytest.mark.parametrize("name", TASKS)
def test_oracle_succeeds_on_95_percent_of_50_seeds(name):
    w = World(get_task(name), 64)
    try:
        wins = 0
        for seed in range(50):
            w.reset(seed)
            ex = Executor(w)
            for a in w.task.oracle(w):
                ex.execute(a)
            wins += w.task.success(w)
        assert wins >= 48, f"{name}: oracle succeeded on {wins}/50 seeds"
    finally:
        w.close()
