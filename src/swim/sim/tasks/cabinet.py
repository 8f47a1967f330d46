"""Task ``cabinet`` (Franka, play kitchen): open the hinged cabinet door by its handle."""

from __future__ import annotations

import math

import numpy as np

from swim import actions as A
from swim.sim.tasks.base import register_task
from swim.sim.tasks.kitchen import HANDLE_OFFSET, PlayKitchenTask
from swim.sim.world import World


@register_task
class Cabinet(PlayKitchenTask):
    name = "cabinet"
    description = "open the cabinet door by its handle (success: the hinge opens past 0.6 rad, ~34 deg)"
    open_angle = 0.6
    target_bodies = ("cabinet/door",)
    objects = ("cabinet",)
    #: the oracle's handle waypoints (hinge angles, rad) and its final Cartesian pulls
    waypoint_angles = (0.4, 0.75, 1.05)
    pull_steps = 6
    pull_angle = 0.03  # rad of door per Cartesian pull

    def hinge(self, world: World) -> float:
        return world.joint_qpos("cabinet/hinge")

    def success(self, world: World) -> bool:
        return self.hinge(world) > self.open_angle

    def progress(self, world: World) -> float:
        return self.hinge(world) / self.open_angle

    def privileged(self, world: World) -> dict[str, np.ndarray]:
        angle = np.array([self.hinge(world)])
        return {"target_pos": world.site_pos("cabinet/handle_site"), "target_joint": angle, "hinge_angle": angle}

    def handle_at(self, world: World, angle: float) -> np.ndarray:
        """(3,) base-frame position of the handle's centre with the door at hinge ``angle`` (rad)."""
        d, m = world.data, world.model
        door = m.body("cabinet/door").id
        R_now = d.xmat[door].reshape(3, 3)
        delta = angle - self.hinge(world)
        c, s = math.cos(delta), math.sin(delta)
        R = R_now @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return world.robot.to_base(d.xpos[door] + R @ HANDLE_OFFSET)

    def oracle(self, world: World) -> np.ndarray:
        rot = np.array([0.0, -math.pi / 2])  # horizontal approach, fingers closing across the vertical bar
        acts = [self.point_action(world, self.handle_at(world, 0.0), rot)]
        acts += [self.point_action(world, self.handle_at(world, a), rot) for a in self.waypoint_angles]
        last = self.waypoint_angles[-1]
        prev = self.handle_at(world, last)
        for k in range(1, self.pull_steps + 1):
            nxt = self.handle_at(world, last + k * self.pull_angle)
            acts.append(A.cartesian((nxt - prev).astype(np.float32)))
            prev = nxt
        return np.stack(acts).astype(np.float32)
