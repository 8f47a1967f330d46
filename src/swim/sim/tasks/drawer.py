"""Task **drawer** (Stretch): pull the top drawer of a kitchen base cabinet out by its handle.

The drawer slides along the cabinet's outward normal (towards the robot) on ``drawer/slide``
(0 .. 0.4 m, damped, with friction). Success: the drawer is out by more than 0.15 m. The handle is a
14 cm bar standing 3 cm off the drawer front; the suction cups also seal on the flat front itself.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

from swim.sim import mjcf as mj
from swim.sim.robots.base import Graspable
from swim.sim.tasks.base import register_task
from swim.sim.tasks.kitchen_stretch import COUNTER_DEPTH, COUNTER_HEIGHT, STATIC, VISUAL, ArticulatedTask

SLIDE_RANGE = (0.0, 0.4)
DRAWER_Z = COUNTER_HEIGHT - 0.12  # centre height of the drawer front
FRONT_HALF = (0.235, 0.01, 0.075)
HANDLE_HALF = (0.07, 0.008, 0.011)
HANDLE_STANDOFF = 0.03  # gap between the drawer front and the bar


@register_task
class DrawerTask(ArticulatedTask):
    name = "drawer"
    description = "pull the kitchen drawer out by its handle (success: it is out by more than 0.15 m)"
    graspables = (Graspable("drawer/drawer", rigid=False),)
    scene_objects = {"drawer unit": "drawer/cabinet"}
    objects = ("drawer unit",)
    joint = "drawer/slide"
    handle_site = "drawer/handle_grasp"
    threshold = 0.15
    goal_value = 0.26
    front_y = -0.88
    slot_width = 0.5

    def build_object(self, scene: mj.MJCFScene, run: ET.Element) -> None:
        w = self.slot_width / 2
        h = COUNTER_HEIGHT - 0.04
        depth = COUNTER_DEPTH - 0.02
        cab = mj.body(run, "drawer/cabinet")
        # carcass: sides, the lower door below the drawer, a dark interior behind the drawer
        for side, x in (("l", w - 0.009), ("r", -w + 0.009)):
            mj.box(cab, self.part(f"side_{side}", "carcass"), (0.009, depth / 2, h / 2 - 0.05), pos=(x, -depth / 2, h / 2 + 0.05), rgba=(0.3, 0.3, 0.3, 1), **STATIC)
        slot_bottom = DRAWER_Z - FRONT_HALF[2] - 0.006
        mj.box(cab, self.part("rail", "carcass"), (w, depth / 2, 0.01), pos=(0, -depth / 2, slot_bottom - 0.01), rgba=(0.3, 0.3, 0.3, 1), **STATIC)
        mj.box(cab, self.part("interior", "interior"), (w - 0.02, 0.01, (h - slot_bottom) / 2), pos=(0, -depth + 0.02, (h + slot_bottom) / 2), rgba=(0.1, 0.1, 0.1, 1), **STATIC)
        door_top = slot_bottom - 0.02
        mj.box(cab, self.part("door", "cabinet"), (w - 0.004, 0.01, (door_top - 0.11) / 2), pos=(0, 0.01, (door_top + 0.11) / 2), rgba=(0.9, 0.9, 0.9, 1), **STATIC)
        mj.box(cab, self.part("door_knob", "metal"), (0.008, 0.008, 0.04), pos=(w - 0.06, 0.03, door_top - 0.1), rgba=(0.8, 0.8, 0.8, 1), **STATIC)

        drawer = mj.body(cab, "drawer/drawer", pos=(0, 0, DRAWER_Z))
        mj.slide(drawer, self.joint, axis=(0, 1, 0), range_=SLIDE_RANGE, damping=8, frictionloss=1.5, armature=0.2)
        fx, fy, fz = FRONT_HALF
        mj.box(drawer, self.part("front", "cabinet"), FRONT_HALF, pos=(0, fy, 0), rgba=(0.9, 0.9, 0.9, 1), mass=1.0, **STATIC)
        # the box behind the front (seen once pulled out): bottom, sides, back
        box_d = depth - 0.06
        inner = {"rgba": (0.7, 0.55, 0.38, 1), "mass": 0.3, **VISUAL}
        mj.box(drawer, self.part("bottom"), (fx - 0.02, box_d / 2, 0.006), pos=(0, -box_d / 2, -fz + 0.02), **inner)
        for side, x in (("l", fx - 0.02), ("r", -fx + 0.02)):
            mj.box(drawer, self.part(f"box_{side}"), (0.006, box_d / 2, fz - 0.02), pos=(x, -box_d / 2, 0), **inner)
        mj.box(drawer, self.part("box_back"), (fx - 0.02, 0.006, fz - 0.02), pos=(0, -box_d, 0), **inner)
        self.bar_handle(drawer, 2 * fy, 0, HANDLE_HALF, HANDLE_STANDOFF, post=0.006, inset=0.01)
