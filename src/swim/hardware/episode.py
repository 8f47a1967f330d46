"""Episodes on any :class:`~swim.hardware.robot.Robot`, recorded in the simulator's episode format (:mod:`swim.data.episodes`).

:func:`record_episode` runs a policy (:mod:`swim.sim.rollout`) on any robot, the simulator included
(:class:`swim.hardware.sim.SimRobot`): reset, plan every action from the first observation (the policy's
``plan(env, obs, rng)``, with ``env = robot.policy_env()``), execute them open loop, one observation before each
action and one after the last. :class:`EpisodeRecorder` is the loop's bookkeeping, shared with closed-loop
deployment; an exception or Ctrl-C while a step runs stops the robot (holding still) before it
propagates. Episodes of real robots carry ``info["hardware"]`` (the backend) so they are never mistaken for
simulated ones.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from swim import actions as A
from swim.camera import Extrinsics, Intrinsics
from swim.data.episodes import Episode
from swim.errors import UserError
from swim.hardware.robot import Robot, StepResult
from swim.sim.executor import UNSTABLE
from swim.sim.rollout import Policy, policy_rng


class EpisodeRecorder:
    """Frames, actions and outcomes of one episode on ``robot`` (world seed ``seed``, task label ``task``)."""

    def __init__(self, robot: Robot, seed: int, task: str) -> None:
        self.robot, self.seed, self.task = robot, int(seed), task
        self.rgb: list[np.ndarray] = []
        self.depth: list[np.ndarray] = []
        self.actions: list[np.ndarray] = []
        self.outcomes: list[str] = []
        self.obs: dict[str, np.ndarray] | None = None
        self.unstable: dict[str, Any] | None = None

    def start(self) -> dict[str, np.ndarray]:
        """Reset the robot; the first observation (recorded)."""
        self.obs = self.robot.reset(self.seed)
        self._keep(self.obs)
        return self.obs

    def _keep(self, obs: dict[str, np.ndarray]) -> None:
        self.rgb.append(obs["rgb"])
        self.depth.append(obs["depth"])

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], StepResult]:
        """Execute one action and observe; the robot stops (holds still) if anything raises meanwhile."""
        try:
            result = self.robot.execute(action)
            self.obs = self.robot.observe()
        except BaseException:
            self.robot.stop()
            raise
        self.actions.append(np.asarray(action, dtype=np.float32))
        self.outcomes.append(result.outcome)
        self._keep(self.obs)
        if result.outcome == UNSTABLE:
            self.unstable = {"step": len(self.actions) - 1, "why": result.info.get("unstable", "")}
        return self.obs, result

    @property
    def over(self) -> bool:
        """Whether the episode must end: the simulation blew up (its last frame shows the state MuJoCo reset to)."""
        return self.unstable is not None

    def finish(self, policy: str) -> Episode:
        """The recorded :class:`Episode`, with the robot's outcome and info (:meth:`Robot.outcome`)."""
        if self.obs is None or not self.actions:
            raise A.ActionError(f"episode of policy {policy!r}: no action was executed; an episode needs T >= 1 actions")
        success, info = self.robot.outcome()
        info = dict(info)
        if self.unstable is not None:  # a failure whatever the reset world shows; R_D's readers leave it out
            success, info["unstable"] = False, self.unstable
        if self.robot.backend != "sim":
            info = {"hardware": self.robot.backend, **info}
        return Episode(
            rgb=np.stack(self.rgb),
            depth=np.stack(self.depth).astype(np.float32),
            actions=np.stack(self.actions).astype(np.float32),
            intrinsics=Intrinsics.from_array(self.obs["intrinsics"]),
            extrinsics=Extrinsics(np.asarray(self.obs["extrinsics"])),
            robot=self.robot.name,
            task=self.task,
            seed=self.seed,
            success=bool(success),
            step_outcomes=list(self.outcomes),
            policy=policy,
            info=info,
        )


def task_label(robot: Robot, task: str | None) -> str:
    """The episode's task: the simulator's own task, else ``task`` (a real robot's label for what it is doing)."""
    own = getattr(getattr(robot, "task", None), "name", None)
    if own is not None:
        return own
    if not task:
        raise UserError(f"robot {robot.backend}: name the task the episodes are of (--task NAME)")
    return task


def plan_actions(robot: Robot, policy: Policy, seed: int, obs: dict[str, np.ndarray]) -> np.ndarray:
    """(T, 9) float32: the policy's open-loop plan from ``obs`` (its random stream: :func:`swim.sim.rollout.policy_rng`)."""
    actions = np.asarray(policy.plan(robot.policy_env(), obs, policy_rng(seed, policy.name)), dtype=np.float32)
    if actions.ndim != 2 or actions.shape[1] != A.DIM or len(actions) == 0:
        raise A.ActionError(f"policy {policy.name!r} planned actions of shape {actions.shape}; expected (T >= 1, {A.DIM})")
    return actions


def record_episode(robot: Robot, policy: Policy, seed: int, task: str | None = None) -> Episode:
    """Reset ``robot`` with ``seed``, plan with ``policy``, execute open loop; the recorded :class:`Episode`."""
    rec = EpisodeRecorder(robot, seed, task_label(robot, task))
    obs = rec.start()
    for a in plan_actions(robot, policy, seed, obs):
        rec.step(a)
        if rec.over:
            break
    return rec.finish(policy.name)
