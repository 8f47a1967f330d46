"""A simulator blow-up is a recorded outcome, never data: the action's outcome is ``unstable``, the episode ends there
marked and failed, W's training and the planners' R_D leave it out, collection and trials count it."""

from __future__ import annotations

import dataclasses

import numpy as np

import swim.sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)

from swim.agents.policy import collect_episodes
from swim.data.episodes import EpisodeDataset, stable
from swim.hardware.episode import record_episode
from swim.hardware.sim import SimRobot
from swim.sim.env import SwimEnv
from swim.sim.rollout import make_policy
from swim.worldmodel.data import EpisodeSequences


class BlowUpAt:
    """Wraps a world's executor: before action ``k`` of an episode the state gets a velocity MuJoCo cannot step."""

    def __init__(self, robot: SimRobot, k: int) -> None:
        self.executor, self.k, self.n = robot.env.executor, k, 0
        self.world = robot.env.world

    def execute(self, action):
        if self.n == self.k:
            self.world.data.qvel[:] = 1e30
        self.n += 1
        return self.executor.execute(action)


def _episode(tmp_path, k: int, seed: int = 3):
    with SimRobot("cabinet") as robot:
        robot.env.executor = BlowUpAt(robot, k)
        return record_episode(robot, make_policy("random"), seed)


def test_a_blow_up_ends_the_episode_marked_and_failed(tmp_path):
    ep = _episode(tmp_path, k=1)
    assert ep.step_outcomes[-1] == "unstable" and len(ep.step_outcomes) == 2  # nothing ran after it
    assert ep.info["unstable"]["step"] == 1 and "BADQ" in ep.info["unstable"]["why"] and ep.success is False
    calm = _episode(tmp_path, k=99)
    assert "unstable" not in calm.info and "unstable" not in calm.step_outcomes
    assert stable([ep, calm]) == [calm]


def test_training_data_leave_unstable_episodes_out_and_collection_counts_them(tmp_path, monkeypatch):
    import swim.hardware.episode as he

    real = he.record_episode

    def blow_up_second(robot, policy, seed, task=None):
        if seed == 11:
            robot.env.executor = BlowUpAt(robot, 0)
        try:
            return real(robot, policy, seed, task)
        finally:
            robot.env.executor = getattr(robot.env.executor, "executor", robot.env.executor)

    monkeypatch.setattr("swim.agents.policy.record_episode", blow_up_second)
    s = collect_episodes("cabinet", make_policy("random"), 3, tmp_path / "rd", seed=10)
    assert s["episodes"] == 3 and s["unstable"] == 1
    data = EpisodeDataset(tmp_path / "rd")
    assert [bool(data[i].info.get("unstable")) for i in range(3)] == [False, True, False]
    seqs = EpisodeSequences([str(tmp_path / "rd")], 64, 10)
    assert len(seqs) == 2 and seqs.keep == [0, 2]
    assert seqs.whole(1).source.endswith("episode_000002.npz")  # the second stable episode is the third recorded


# G's actions in knife world 700065 (benchmarks/blowups.py): a grasp that fails, a grasp of the knife, two lifts,
# then a 2.6 cm Cartesian nudge whose IK fell back to another arm configuration. Driving there swung the held
# knife at ~1e5 rad/s and MuJoCo reset the state (BADQACC on the knife's free joint).
KNIFE_700065 = np.array([
    [0.0, 0.0, -1.5707963705062866, 0.43237701058387756, 0.4736144542694092, 1.147387146949768, 0.0, 0.0, 0.0],
    [0.0, 0.0, -1.5707963705062866, 0.4449838101863861, 0.46167802810668945, 1.056893229484558, 0.0, 0.0, 0.0],
    [0.0, 0.0, -1.5707963705062866, 0.43077874183654785, 0.4753556549549103, 0.9950902462005615, 0.0, 0.0, 0.0],
    [0.0, 0.0, -1.5707963705062866, 0.4228743612766266, 0.47784489393234253, 0.8959526419639587, 0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, -0.021028384566307068, 0.009814164601266384, -0.013943280093371868],
], dtype=np.float32)


def test_a_held_move_that_needs_another_arm_configuration_is_unreachable_not_a_blow_up():
    env = SwimEnv("knife", image_size=16)
    env.reset(seed=700065)
    outcomes = [env.step(a)[4]["outcome"] for a in KNIFE_700065[:4]]
    assert outcomes == ["grasp_failed", "ok", "ok", "ok"] and env.world.robot.holding == "knife"
    q = env.world.robot.arm_qpos.copy()
    info = env.step(KNIFE_700065[4])[4]
    assert info["outcome"] == "unreachable" and not info.get("unstable")
    assert np.abs(env.world.robot.arm_qpos - q).max() < 0.05  # the arm stayed on its branch
    env.close()


def test_the_joint_step_limit_binds_only_while_holding(monkeypatch):
    """The same IK solution 1.5 rad away on the wrist: refused while the knife is held, driven to with an empty hand."""
    env = SwimEnv("knife", image_size=16)
    env.reset(seed=700065)
    robot = env.world.robot
    here, R = robot.ee_pose()
    far = robot.arm_qpos + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.5])
    real = robot.solve_ik
    monkeypatch.setattr(robot, "solve_ik", lambda p, Rk, q_init=None: dataclasses.replace(real(p, Rk, q_init=q_init), qpos=far, reachable=True))
    robot.attach("knife")
    ctrl = env.world.data.ctrl.copy()
    assert robot.move_to(here + [0.0, 0.0, 0.01], R).outcome == "unreachable"
    assert np.array_equal(env.world.data.ctrl, ctrl)  # nothing was driven
    robot.release()
    assert robot.move_to(here + [0.0, 0.0, 0.01], R).outcome != "unreachable"
    assert abs(robot.arm_qpos[6] - far[6]) < 0.1
    env.close()
