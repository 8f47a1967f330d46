"""Task ``veggies`` (Franka, play kitchen): pick up one of the two toy vegetables and hold it in the air."""

from __future__ import annotations

import numpy as np

from swim import actions as A
from swim.sim.tasks.base import register_task
from swim.sim.tasks.kitchen import COUNTER_TOP, VEGGIES, PlayKitchenTask
from swim.sim.world import World


@register_task
class Veggies(PlayKitchenTask):
    name = "veggies"
    description = "pick up one of the two vegetables and hold it in the air (success: one is 10 cm above the counter)"
    lift_height = 0.10
    target_bodies = tuple(VEGGIES)
    objects = tuple(VEGGIES)
    hold_z = 0.22  # the oracle's carrying height (m above the counter)

    def heights(self, world: World) -> dict[str, float]:
        return {v: float(world.body_pos(v)[2] - COUNTER_TOP) for v in VEGGIES}

    def success(self, world: World) -> bool:
        return max(self.heights(world).values()) > self.lift_height

    def progress(self, world: World) -> float:
        # per vegetable: 0 lying on the counter (centre at its radius), 1 at the success height
        return max((h - VEGGIES[v][0]) / (self.lift_height - VEGGIES[v][0]) for v, h in self.heights(world).items())

    def target_name(self, world: World) -> str:
        """The vegetable the oracle picks: the one that started nearer the middle of the vegetable
        region (decided on the state at reset, so moving one does not switch the target)."""
        init = world.initial_privileged
        pos = {v: (init[f"{v}_pos"] if init is not None else world.body_pos(v)) for v in VEGGIES}
        dist = {v: float(np.linalg.norm(p[:2] - np.array([0.45, -0.28]))) for v, p in pos.items()}
        return min(dist, key=dist.get)

    def privileged(self, world: World) -> dict[str, np.ndarray]:
        out = {f"{v}_pos": world.body_pos(v) for v in VEGGIES}
        out["target_pos"] = out[f"{self.target_name(world)}_pos"]
        out["lift_height"] = np.array([max(self.heights(world).values())])
        return out

    def target_moved(self, world: World, initial: dict[str, np.ndarray] | None = None) -> bool:
        """Either vegetable moved (both are targets of the task)."""
        initial = world.initial_privileged if initial is None else initial
        now = self.privileged(world)
        return any(np.max(np.abs(now[f"{v}_pos"] - initial[f"{v}_pos"])) > self.move_tolerance for v in VEGGIES)

    def oracle(self, world: World) -> np.ndarray:
        name = self.target_name(world)
        pos = world.body_pos(name)
        axis = world.robot.T_world_base()[:3, :3].T @ world.data.xmat[world.model.body(name).id].reshape(3, 3)[:, 0]
        rot = self.best_rotation(world, 0.0, axis, across=True)
        grasp = pos + np.array([0.0, 0.0, 0.006])
        up = np.array([pos[0], pos[1], COUNTER_TOP + self.hold_z])
        acts = [
            self.point_action(world, grasp, rot),
            self.point_action(world, up, rot),
            self.point_action(world, up + np.array([-0.04, 0.03, 0.02]), rot),
        ]
        acts += [A.cartesian(np.array([0.0, 0.0, 0.01], dtype=np.float32)) for _ in range(6)]
        return np.stack(acts).astype(np.float32)
