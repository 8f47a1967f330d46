"""Task ``knife`` (Franka, play kitchen): lift the knife out of its block."""

from __future__ import annotations

import numpy as np

from swim import actions as A
from swim.sim.tasks.base import register_task
from swim.sim.tasks.kitchen import BLADE_HALF, BLOCK_HALF, COUNTER_TOP, KNIFE_HANDLE_HALF, PlayKitchenTask
from swim.sim.world import World


@register_task
class Knife(PlayKitchenTask):
    name = "knife"
    description = "lift the knife out of the knife block (success: the blade's tip clears the block's top)"
    clearance = 0.01  # m between the blade tip and the block top
    target_bodies = ("knife",)
    objects = ("knife",)

    def blade_tip_z(self, world: World) -> float:
        """Lowest point of the blade (base frame z), for an upright knife."""
        return float(world.geom_pos("knife_blade")[2] - BLADE_HALF[2])

    def success(self, world: World) -> bool:
        return self.blade_tip_z(world) > COUNTER_TOP + 2 * BLOCK_HALF[2] + self.clearance

    def progress(self, world: World) -> float:
        rest = self.knife_rest_z() - 2 * BLADE_HALF[2]  # the tip on the slot floor
        return (self.blade_tip_z(world) - rest) / (COUNTER_TOP + 2 * BLOCK_HALF[2] + self.clearance - rest)

    def privileged(self, world: World) -> dict[str, np.ndarray]:
        pos = world.body_pos("knife")
        return {"target_pos": pos, "lift_height": np.array([pos[2] - self.knife_rest_z()]), "blade_tip_z": np.array([self.blade_tip_z(world)])}

    def oracle(self, world: World) -> np.ndarray:
        pos = world.body_pos("knife")
        R_knife = world.robot.T_world_base()[:3, :3].T @ world.data.xmat[world.model.body("knife").id].reshape(3, 3)
        rot = self.best_rotation(world, 0.0, R_knife[:, 0], across=False)  # fingers across the handle's thin side
        grasp = pos + np.array([0.0, 0.0, KNIFE_HANDLE_HALF[2] + 0.012])
        acts = [
            self.point_action(world, grasp, rot),
            self.point_action(world, grasp + np.array([0.0, 0.0, 0.08]), rot),
            self.point_action(world, grasp + np.array([-0.03, 0.0, 0.16]), rot),
        ]
        acts += [A.cartesian(np.array([0.0, 0.0, 0.01], dtype=np.float32)) for _ in range(6)]
        return np.stack(acts).astype(np.float32)
