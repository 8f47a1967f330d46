"""Task **dishwasher** (Stretch): open a built-in dishwasher's door, hinged at its bottom edge.

The door turns towards the robot about a horizontal axis at its bottom edge (``dishwasher/hinge``,
0 .. 1.5 rad); a preloaded spring about balances its weight, as in a real dishwasher, and holds it
shut when closed. The handle is a wide bar under the control strip at the top of the door. Success: the door
is open by more than 0.45 rad (26 degrees). The robot has to follow the handle's arc: towards itself
and down.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

from swim.sim import mjcf as mj
from swim.sim.robots.base import Graspable
from swim.sim.tasks.base import register_task
from swim.sim.tasks.kitchen_stretch import COUNTER_DEPTH, COUNTER_HEIGHT, STATIC, VISUAL, ArticulatedTask

HINGE_RANGE = (0.0, 1.5)
HINGE_Z = 0.1
DOOR_HALF = (0.29, 0.018, 0.37)
HANDLE_HALF = (0.17, 0.01, 0.012)
HANDLE_STANDOFF = 0.025
HANDLE_Z = 0.6  # above the hinge


@register_task
class DishwasherTask(ArticulatedTask):
    name = "dishwasher"
    description = "open the dishwasher door, hinged at its bottom (success: it opens past 0.45 rad, ~26 deg)"
    graspables = (Graspable("dishwasher/door", rigid=False),)
    scene_objects = {"dishwasher": "dishwasher/body"}
    objects = ("dishwasher",)
    joint = "dishwasher/hinge"
    handle_site = "dishwasher/handle_grasp"
    threshold = 0.45
    goal_value = 0.62
    front_y = -0.99
    front_jitter = 0.02
    slot_width = 0.6

    def build_object(self, scene: mj.MJCFScene, run: ET.Element) -> None:
        w = self.slot_width / 2
        depth = COUNTER_DEPTH - 0.02
        top = COUNTER_HEIGHT - 0.04
        dw = mj.body(run, "dishwasher/body")
        # the tub: a dark interior with two racks, framed by the appliance's sides and top strip
        mj.box(dw, self.part("tub", "tub"), (w - 0.03, 0.01, (top - HINGE_Z) / 2), pos=(0, -depth + 0.02, (top + HINGE_Z) / 2), rgba=(0.1, 0.1, 0.1, 1), **STATIC)
        mj.box(dw, self.part("floor_pan", "appliance"), (w - 0.03, depth / 2, 0.01), pos=(0, -depth / 2, HINGE_Z - 0.01), rgba=(0.7, 0.7, 0.7, 1), **VISUAL)
        for side, x in (("l", w - 0.015), ("r", -w + 0.015)):
            mj.box(dw, self.part(f"side_{side}", "appliance"), (0.015, depth / 2, (top - HINGE_Z) / 2), pos=(x, -depth / 2, (top + HINGE_Z) / 2), rgba=(0.7, 0.7, 0.7, 1), **STATIC)
        for k, z in enumerate((0.3, 0.58)):
            mj.box(dw, self.part(f"rack_{k}", "metal"), (w - 0.05, depth / 2 - 0.03, 0.006), pos=(0, -depth / 2 - 0.02, z), rgba=(0.8, 0.8, 0.8, 1), **VISUAL)
            for j, x in enumerate((-0.18, -0.06, 0.06, 0.18)):
                mj.box(dw, self.part(f"plate_{k}{j}", "plates"), (0.006, 0.1, 0.08), pos=(x, -depth / 2, z + 0.085), rgba=(0.9, 0.9, 0.9, 1), **VISUAL)
        mj.box(dw, self.part("kick", "interior"), (w, 0.01, HINGE_Z / 2 - 0.005), pos=(0, -0.03, HINGE_Z / 2), rgba=(0.1, 0.1, 0.1, 1), **STATIC)

        door = mj.body(dw, "dishwasher/door", pos=(0, 0.0, HINGE_Z))
        # -x: the door's top turns towards the robot (+y). A preloaded spring (rest angle -0.15 rad)
        # about balances the door's weight (~9.7 N m/rad) and keeps it shut at 0 like a latch.
        mj.hinge(door, self.joint, axis=(-1, 0, 0), range_=HINGE_RANGE, damping=3, stiffness=10, springref=-0.15, armature=0.05)
        dx, dy, dz = DOOR_HALF
        mj.box(door, self.part("panel", "appliance"), DOOR_HALF, pos=(0, dy, dz), rgba=(0.75, 0.75, 0.77, 1), mass=2.5, **STATIC)
        mj.box(door, self.part("inner", "appliance"), (dx - 0.02, 0.002, dz - 0.02), pos=(0, -0.002, dz), rgba=(0.6, 0.6, 0.62, 1), mass=0.01, **VISUAL)
        mj.box(door, self.part("controls", "interior"), (dx, 0.002, 0.035), pos=(0, 2 * dy + 0.002, 2 * dz - 0.04), rgba=(0.1, 0.1, 0.1, 1), mass=0.01, **VISUAL)
        mj.box(door, self.part("display", "metal"), (0.04, 0.002, 0.012), pos=(0.17, 2 * dy + 0.004, 2 * dz - 0.04), rgba=(0.8, 0.8, 0.8, 1), mass=0.01, **VISUAL)
        self.bar_handle(door, 2 * dy, HANDLE_Z, HANDLE_HALF, HANDLE_STANDOFF, post=0.008, inset=0.015)
