"""The play kitchen of the Franka tasks (cabinet, veggies, knife), one scene for all three.

As in the paper's toy kitchen, every task sees the whole kitchen; the tasks differ in their target,
success predicate and oracle. Base frame = world frame: the Franka stands at the origin facing +x on
the counter, whose top is z = 0. Layout (metres, base frame, before per-seed jitter):

* counter x 0.2..0.9, y -0.6..0.6; a back wall at x = 0.92;
* a wall cabinet-on-the-counter (22 x 30 x 28 cm) at (0.73, 0.27): its door faces the robot, hinged
  about z on the side nearer the robot's centre line, with a vertical bar handle at the far edge;
* a knife block (wooden, 12 cm tall) at (0.52, 0.0) holding one knife upright, handle up;
* two toy vegetables lying on the counter in front on the left: a carrot and an eggplant.

Per seed: the cabinet (x, y, yaw), the block (x, y, yaw) and both vegetables (x, y, yaw) move; the
counter, wall, door and vegetable colours vary; the lights move and dim; the camera jitters by
about 1.5 cm, 1.5 degrees and 1.5 degrees of field of view.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from swim.actions import ROTATION_VALUES
from swim.sim import mjcf
from swim.sim.robots.base import Graspable, Robot
from swim.sim.robots.franka import Franka
from swim.sim.tasks.base import Task
from swim.sim.world import World

COUNTER_TOP = 0.0
CABINET_POS = np.array([0.73, 0.27])
CAB_HALF = np.array([0.1, 0.15, 0.14])  # carcass half sizes (x depth, y width, z height)
DOOR_HALF = np.array([0.008, 0.15, 0.135])
HANDLE_OFFSET = np.array([-0.045, 0.27, 0.0])  # handle axis from the hinge, door frame
HANDLE_HALF_LENGTH = 0.05
HINGE_RANGE = (0.0, 1.9)
BLOCK_POS = np.array([0.52, 0.0])
BLOCK_HALF = np.array([0.045, 0.04, 0.06])
SLOT_HALF = np.array([0.008, 0.026])  # the slot the blade sits in (x, y)
BLADE_HALF = np.array([0.0015, 0.018, 0.055])
KNIFE_HANDLE_HALF = np.array([0.009, 0.012, 0.045])
VEGGIES = {
    # name: (radius, half length of the cylinder part, colour, cap colour)
    "carrot": (0.02, 0.055, (0.95, 0.45, 0.08, 1.0), (0.2, 0.65, 0.15, 1.0)),
    "eggplant": (0.028, 0.035, (0.42, 0.16, 0.5, 1.0), (0.25, 0.55, 0.2, 1.0)),
}
VEGGIE_REGION = ((0.36, 0.54), (-0.42, -0.14))  # x, y ranges of their centres
# beside the robot's left shoulder, about 1 m from the counter's middle: the door's face, the block and the
# vegetables fill the view (the paper's cameras were close to the workspace), the arm enters it when it works
CAMERA_EYE = np.array([0.0, -0.70, 0.80])
CAMERA_TARGET = np.array([0.56, -0.03, 0.08])
CAMERA_FOVY = 50.0

WOODS = ((0.74, 0.56, 0.38), (0.62, 0.45, 0.3), (0.8, 0.66, 0.48))
PASTELS = ((0.85, 0.9, 0.95), (0.95, 0.9, 0.8), (0.88, 0.95, 0.86), (0.93, 0.86, 0.9))
DOORS = ((0.2, 0.45, 0.8), (0.85, 0.3, 0.3), (0.25, 0.65, 0.6), (0.95, 0.75, 0.2))


def colour_jitter(rng: np.random.Generator, rgb: tuple[float, ...], amount: float = 0.06) -> np.ndarray:
    """``rgb`` (3 or 4 values) with each channel moved by up to ``amount``, clipped to 0..1."""
    c = np.asarray(rgb[:3], dtype=np.float64) + rng.uniform(-amount, amount, 3)
    return np.clip(c, 0.0, 1.0)


class PlayKitchenTask(Task):
    """Scene, randomisation and shared helpers of the three Franka tasks."""

    robot_name = "franka"
    graspables = (
        Graspable("cabinet/door", rigid=False),
        Graspable("knife"),
        Graspable("carrot"),
        Graspable("eggplant"),
    )
    scene_objects = {"cabinet": "cabinet", "knife": "knife", "carrot": "carrot", "eggplant": "eggplant"}

    def make_robot(self) -> Robot:
        return Franka()

    # ---- scene ----------------------------------------------------------------------------------
    def scene_mjcf(self, robot: Robot) -> str:
        sc = mjcf.MJCFScene(f"play_kitchen_{self.name}")
        wb = sc.worldbody
        mjcf.light(wb, "key", pos=(0.3, -0.6, 1.6), dir_=(0.2, 0.4, -1.0), diffuse=(0.6, 0.6, 0.6))
        mjcf.light(wb, "fill", pos=(0.9, 0.5, 1.4), dir_=(-0.3, -0.3, -1.0), diffuse=(0.3, 0.3, 0.3))
        mjcf.box(wb, "floor", (2.0, 2.0, 0.01), pos=(0.4, 0, -0.81), rgba=(0.5, 0.5, 0.52, 1))
        # a closed room, so every pixel has a finite depth of a few metres
        room = (0.55, 0.55, 0.52, 1)
        mjcf.box(wb, "room_left", (2.0, 0.01, 1.5), pos=(0.4, -2.0, 0.7), rgba=room, contype=0, conaffinity=0)
        mjcf.box(wb, "room_right", (2.0, 0.01, 1.5), pos=(0.4, 2.0, 0.7), rgba=room, contype=0, conaffinity=0)
        mjcf.box(wb, "room_back", (0.01, 2.0, 1.5), pos=(-1.6, 0, 0.7), rgba=room, contype=0, conaffinity=0)
        mjcf.box(wb, "room_front", (0.01, 2.0, 1.5), pos=(2.4, 0, 0.7), rgba=room, contype=0, conaffinity=0)
        mjcf.box(wb, "room_ceiling", (2.0, 2.0, 0.01), pos=(0.4, 0, 2.2), rgba=room, contype=0, conaffinity=0)
        mjcf.box(wb, "counter", (0.36, 0.62, 0.03), pos=(0.56, 0, COUNTER_TOP - 0.03), rgba=(0.9, 0.88, 0.84, 1), friction=(0.8, 0.01, 0.001))
        mjcf.box(wb, "counter_front", (0.36, 0.62, 0.37), pos=(0.56, 0, -0.43), rgba=(0.7, 0.55, 0.4, 1), contype=0, conaffinity=0)
        mjcf.box(wb, "back_wall", (0.02, 0.62, 0.4), pos=(0.94, 0, 0.4), rgba=(0.85, 0.9, 0.95, 1))
        mjcf.box(wb, "pedestal", (0.12, 0.12, 0.4), pos=(0.0, 0, -0.4), rgba=(0.3, 0.3, 0.32, 1), contype=0, conaffinity=0)
        self._cabinet(wb)
        self._knife_block(wb)
        for name, (r, hl, rgba, cap) in VEGGIES.items():
            b = mjcf.body(wb, name, pos=(0.45, -0.3, COUNTER_TOP + r))
            mjcf.freejoint(b, f"{name}_free")
            # lying along the body's x axis
            mjcf.capsule(b, f"{name}_geom", r, fromto=(-hl, 0, 0, hl, 0, 0), rgba=rgba, mass=0.06, friction=(1.2, 0.02, 0.002), condim=4)
            mjcf.cylinder(b, f"{name}_cap", r * 0.55, fromto=(hl + r * 0.6, 0, 0, hl + r * 1.3, 0, 0), rgba=cap, mass=0.004, contype=0, conaffinity=0)
        xy = mjcf.look_at_xyaxes(CAMERA_EYE, CAMERA_TARGET)
        mjcf.camera(wb, self.camera, pos=CAMERA_EYE, xyaxes=xy, fovy=CAMERA_FOVY)
        robot.add_to(sc, (0.0, 0.0, COUNTER_TOP), 0.0, self.graspables)
        return sc.to_xml()

    def _cabinet(self, wb) -> None:
        cab = mjcf.body(wb, "cabinet", pos=(*CABINET_POS, COUNTER_TOP))
        hx, hy, hz = CAB_HALF
        t = 0.01
        wood = (0.93, 0.93, 0.9, 1)
        mjcf.box(cab, "cabinet_back", (t, hy, hz), pos=(hx - t, 0, hz), rgba=wood)
        mjcf.box(cab, "cabinet_left", (hx, t, hz), pos=(0, -hy + t, hz), rgba=wood)
        mjcf.box(cab, "cabinet_right", (hx, t, hz), pos=(0, hy - t, hz), rgba=wood)
        mjcf.box(cab, "cabinet_top", (hx, hy, t), pos=(0, 0, 2 * hz - t), rgba=wood)
        mjcf.box(cab, "cabinet_bottom", (hx, hy, t), pos=(0, 0, t), rgba=wood)
        mjcf.box(cab, "cabinet_inside", (t * 0.5, hy - 2 * t, hz - 2 * t), pos=(hx - 2.5 * t, 0, hz), rgba=(0.35, 0.3, 0.28, 1), contype=0, conaffinity=0)
        door = mjcf.body(cab, "cabinet/door", pos=(-hx - DOOR_HALF[0] - 0.002, -hy, hz))
        mjcf.hinge(door, "cabinet/hinge", axis=(0, 0, 1), range_=HINGE_RANGE, damping=0.3, frictionloss=0.02)
        mjcf.box(door, "cabinet/door_panel", DOOR_HALF, pos=(0, DOOR_HALF[1], 0), rgba=(0.2, 0.45, 0.8, 1), mass=0.4)
        hx_, hy_, _ = HANDLE_OFFSET
        metal = (0.75, 0.75, 0.78, 1)
        mjcf.capsule(door, "cabinet/handle", 0.009, fromto=(hx_, hy_, -HANDLE_HALF_LENGTH, hx_, hy_, HANDLE_HALF_LENGTH), rgba=metal, mass=0.05, friction=(1.5, 0.02, 0.002), condim=4)
        for z in (-HANDLE_HALF_LENGTH + 0.008, HANDLE_HALF_LENGTH - 0.008):
            mjcf.box(door, None, (abs(hx_) / 2, 0.005, 0.005), pos=(hx_ / 2, hy_, z), rgba=metal, mass=0.005)
        mjcf.site(door, "cabinet/handle_site", pos=(hx_, hy_, 0.0))

    def _knife_block(self, wb) -> None:
        blk = mjcf.body(wb, "knife_block", pos=(*BLOCK_POS, COUNTER_TOP))
        bx, by, bz = BLOCK_HALF
        sx, sy = SLOT_HALF
        wood = (0.62, 0.42, 0.25, 1)
        mjcf.box(blk, "block_front", ((bx - sx) / 2, by, bz), pos=(-(bx + sx) / 2, 0, bz), rgba=wood)
        mjcf.box(blk, "block_back", ((bx - sx) / 2, by, bz), pos=((bx + sx) / 2, 0, bz), rgba=wood)
        mjcf.box(blk, "block_left", (sx, (by - sy) / 2, bz), pos=(0, -(by + sy) / 2, bz), rgba=wood)
        mjcf.box(blk, "block_right", (sx, (by - sy) / 2, bz), pos=(0, (by + sy) / 2, bz), rgba=wood)
        mjcf.box(blk, "block_floor", (sx, sy, 0.005), pos=(0, 0, 0.005), rgba=wood)
        knife = mjcf.body(wb, "knife", pos=(*BLOCK_POS, self.knife_rest_z()))
        mjcf.freejoint(knife, "knife_free")
        mjcf.box(knife, "knife_blade", BLADE_HALF, pos=(0, 0, -BLADE_HALF[2]), rgba=(0.8, 0.82, 0.86, 1), mass=0.06)
        mjcf.box(knife, "knife_handle", KNIFE_HANDLE_HALF, pos=(0, 0, KNIFE_HANDLE_HALF[2] + 0.003), rgba=(0.12, 0.1, 0.1, 1), mass=0.05, friction=(1.5, 0.02, 0.002), condim=4)

    @staticmethod
    def knife_rest_z() -> float:
        """z of the knife's origin (blade/handle junction) when the blade stands on the slot floor."""
        return COUNTER_TOP + 0.01 + 2 * BLADE_HALF[2] + 0.0002

    # ---- randomisation ----------------------------------------------------------------------------
    def randomize(self, world: World, rng: np.random.Generator) -> None:
        m = world.model
        # cabinet
        cab = m.body("cabinet").id
        m.body_pos[cab, :2] = CABINET_POS + rng.uniform([-0.02, -0.04], [0.02, 0.04])
        m.body_quat[cab] = mjcf.axis_angle_quat((0, 0, 1), rng.uniform(-0.12, 0.12))
        m.geom_rgba[m.geom("cabinet/door_panel").id, :3] = colour_jitter(rng, DOORS[rng.integers(len(DOORS))])
        # knife block and knife
        blk = m.body("knife_block").id
        bxy = BLOCK_POS + rng.uniform([-0.03, -0.03], [0.03, 0.03])
        yaw = rng.uniform(-0.5, 0.5)
        m.body_pos[blk, :2] = bxy
        m.body_quat[blk] = mjcf.axis_angle_quat((0, 0, 1), yaw)
        world.set_free_pose("knife_free", np.array([*bxy, self.knife_rest_z()]), mjcf.axis_angle_quat((0, 0, 1), yaw))
        # vegetables: rejection-sample two non-overlapping centres
        (x0, x1), (y0, y1) = VEGGIE_REGION
        while True:
            xy = rng.uniform([x0, y0], [x1, y1], size=(2, 2))
            if np.linalg.norm(xy[0] - xy[1]) > 0.16:
                break
        for k, (name, (r, _, rgba, _)) in enumerate(VEGGIES.items()):
            world.set_free_pose(f"{name}_free", np.array([*xy[k], COUNTER_TOP + r]), mjcf.axis_angle_quat((0, 0, 1), rng.uniform(-math.pi, math.pi)))
            m.geom_rgba[m.geom(f"{name}_geom").id, :3] = colour_jitter(rng, rgba, 0.05)
        # surroundings and light
        m.geom_rgba[m.geom("counter").id, :3] = colour_jitter(rng, PASTELS[rng.integers(len(PASTELS))], 0.04) * 0.95
        m.geom_rgba[m.geom("back_wall").id, :3] = colour_jitter(rng, PASTELS[rng.integers(len(PASTELS))], 0.05)
        m.geom_rgba[m.geom("counter_front").id, :3] = colour_jitter(rng, WOODS[rng.integers(len(WOODS))], 0.04)
        for light in ("key", "fill"):
            lid = m.light(light).id
            m.light_pos[lid] += rng.uniform(-0.25, 0.25, 3)
            m.light_diffuse[lid] *= rng.uniform(0.75, 1.2)
        self.jitter_camera(world, rng)

    @staticmethod
    def jitter_camera(world: World, rng: np.random.Generator, pos: float = 0.015, angle_deg: float = 1.5, fovy_deg: float = 1.5) -> None:
        """Move the task camera by up to ``pos`` m, turn it by up to ``angle_deg`` about a random axis,
        change its field of view by up to ``fovy_deg``."""
        m, c = world.model, world.camera_id
        m.cam_pos[c] += rng.uniform(-pos, pos, 3)
        axis = rng.normal(size=3)
        dq = mjcf.axis_angle_quat(axis, math.radians(rng.uniform(-angle_deg, angle_deg)))
        q = np.zeros(4)
        mujoco.mju_mulQuat(q, dq, m.cam_quat[c].copy())
        m.cam_quat[c] = q / np.linalg.norm(q)
        m.cam_fovy[c] += rng.uniform(-fovy_deg, fovy_deg)

    # ---- helpers ----------------------------------------------------------------------------------
    def best_rotation(self, world: World, pitch: float, finger_axis_base: np.ndarray | None, across: bool) -> np.ndarray:
        """(roll, pitch) with roll from the rotation set that best aligns the finger closing axis with
        ``finger_axis_base`` (``across=False``) or makes it perpendicular to it (``across=True``)."""
        if finger_axis_base is None:
            return np.array([0.0, pitch])
        axis = np.asarray(finger_axis_base, dtype=np.float64)
        axis = axis / np.linalg.norm(axis)
        scores = []
        for roll in ROTATION_VALUES:
            y = world.robot.rotation_matrix((roll, pitch))[:, 1]
            c = abs(float(y @ axis))
            scores.append(-c if across else c)
        return np.array([ROTATION_VALUES[int(np.argmax(scores))], pitch])
