"""A simulator blow-up is a recorded outcome, never data: the action's outcome is ``unstable``, the episode ends there
marked and failed, W's training and the planners' R_D leave it out, collection and trials count it."""

from __future__ import annotations

import swim.sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)

from swim.agents.policy import collect_episodes
from swim.data.episodes import EpisodeDataset, stable
from swim.hardware.episode import record_episode
from swim.hardware.sim import SimRobot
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
