"""Task **can** (Stretch): lift the lid of a kitchen garbage can by its small handle.

A rectangular pedal bin stands on the floor in front of the counter. Its lid sits inside the rim,
hinged at the back (``can/lid_hinge``, 0 .. 1.7 rad, the front rising); the only part of it a
suction cup can seal on is a small tab (6 x 1.4 cm face) sticking out over the front rim, so only
the roll that lays both cups along the tab works, and the point's height must be within a few
millimetres of the tab's (its depth along the approach need not: the cups drive in until they meet the tab):
the hardest of the Stretch tasks, as in the paper. Success: the lid is open by more than 0.5 rad.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

from swim.sim import mjcf as mj
from swim.sim.robots.base import Graspable
from swim.sim.tasks.base import register_task
from swim.sim.tasks.kitchen_stretch import STATIC, VISUAL, ArticulatedTask

LID_RANGE = (0.0, 1.7)
BIN_HALF = (0.17, 0.15, 0.26)  # walls: half width, half depth, half height (z 0.04 .. 0.56)
BIN_BACK = 0.05  # gap between the counter front and the bin's back
WALL = 0.005  # half thickness
RIM_Z = 0.56
LID_HALF = (0.16, 0.143, 0.008)
TAB_HALF = (0.03, 0.02, 0.007)
TAB_OVERHANG = 0.03  # how far the tab's face stands in front of the bin's front wall


@register_task
class CanTask(ArticulatedTask):
    name = "can"
    description = "lift the garbage can's lid by its small handle (success: it opens past 0.5 rad, ~29 deg)"
    graspables = (Graspable("can/lid", rigid=False),)
    scene_objects = {"can": "can/bin"}
    objects = ("can",)
    joint = "can/lid_hinge"
    handle_site = "can/handle_grasp"
    threshold = 0.5
    goal_value = 1.0
    front_y = -1.0
    slot_width = 0.0  # the counter run is closed; the can stands in front of it

    def build_object(self, scene: mj.MJCFScene, run: ET.Element) -> None:
        bx, by, bz = BIN_HALF
        back, front = BIN_BACK, BIN_BACK + 2 * by
        cy = (back + front) / 2
        can = mj.body(run, "can/bin", pos=(0, cy, 0))
        wall_z = (RIM_Z + 0.04) / 2
        hz = (RIM_Z - 0.04) / 2
        mj.box(can, self.part("front", "bin"), (bx, WALL, hz), pos=(0, by - WALL, wall_z), rgba=(0.7, 0.7, 0.7, 1), **STATIC)
        mj.box(can, self.part("back", "bin"), (bx, WALL, hz), pos=(0, -by + WALL, wall_z), rgba=(0.7, 0.7, 0.7, 1), **STATIC)
        for side, x in (("l", bx - WALL), ("r", -bx + WALL)):
            mj.box(can, self.part(f"side_{side}", "bin"), (WALL, by - 2 * WALL, hz), pos=(x, 0, wall_z), rgba=(0.7, 0.7, 0.7, 1), **STATIC)
        mj.box(can, self.part("plinth", "interior"), (bx + 0.005, by + 0.005, 0.02), pos=(0, 0, 0.02), rgba=(0.1, 0.1, 0.1, 1), **STATIC)
        mj.box(can, self.part("pedal", "interior"), (0.06, 0.03, 0.012), pos=(0, by + 0.03, 0.03), rgba=(0.1, 0.1, 0.1, 1), **VISUAL)
        mj.box(can, self.part("bag", "bag"), (bx - 2 * WALL, by - 2 * WALL, 0.004), pos=(0, 0, RIM_Z - 0.03), rgba=(0.05, 0.05, 0.05, 1), **VISUAL)

        lid = mj.body(can, "can/lid", pos=(0, -by + 2 * WALL, RIM_Z + 0.002))
        # +x: the front of the lid rises
        mj.hinge(lid, self.joint, axis=(1, 0, 0), range_=LID_RANGE, damping=0.3, armature=0.01)
        lx, ly, lz = LID_HALF
        mj.box(lid, self.part("lid", "lid"), LID_HALF, pos=(0, ly, 0), rgba=(0.8, 0.2, 0.2, 1), mass=0.4, **STATIC)
        # the tab reaches from the lid's front edge over the front wall
        tab_front = 2 * by - 2 * WALL + TAB_OVERHANG
        tx, ty, tz = TAB_HALF
        mj.box(lid, self.part("tab", "lid"), TAB_HALF, pos=(0, tab_front - ty, 0.006), rgba=(0.8, 0.2, 0.2, 1), mass=0.02, **STATIC)
        mj.site(lid, self.handle_site, pos=(0, tab_front, 0.006))
