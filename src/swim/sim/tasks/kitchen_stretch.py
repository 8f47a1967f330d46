"""The in-the-wild kitchen of the Stretch tasks, and the base they share (an articulated part to open).

Layout (world frame = the Stretch's base frame at reset, x forward, y left, z up). The robot stands
with its arm side (-y) towards a run of kitchen cabinets: the counter's front lies at ``y = front_y``
(task-specific, jittered per seed), the wall behind it. The task object sits in the run at x = 0
(the drawer cabinet, the dishwasher) or on the floor in front of it (the garbage can); plain
cabinets with doors and knobs stand left and right of it. The whole run moves per seed (x, y, yaw).

Randomised per seed (:meth:`StretchKitchenTask.randomize`): the run's pose, colours of every named
colour group (wall, floor, counter top, cabinet fronts, metal, the object's own), the two lights'
positions and brightness, and a small head-camera jitter (about 1 cm, 1.5 degrees).

Colour groups are a naming convention: a geom named ``"<task>/<part>#<group>"`` takes the seed's
colour of ``<group>`` (a palette per group, :data:`PALETTES`), so randomisation needs no state.

An :class:`ArticulatedTask` opens one joint (a slide or a hinge) by a handle: ``handle_site`` marks
the grasp point on the handle's front face, success is the joint past ``threshold``, and the oracle
(privileged state, the shared executor) grasps the handle at roll 0, carries it along the joint's path
with mode-0 waypoints, and finishes with mode-1 Cartesian deltas along the same path.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from abc import abstractmethod
from typing import Sequence

import mujoco
import numpy as np

from swim import actions as A
from swim.sim import mjcf as mj
from swim.sim.robots.base import Robot, SimError
from swim.sim.robots.stretch import CAMERA_POS, Stretch, show_whole_robot
from swim.sim.tasks.base import Task
from swim.sim.world import World

#: base colours (rgb) per colour group; each seed picks one and jitters it
PALETTES: dict[str, tuple[tuple[float, float, float], ...]] = {
    "wall": ((0.92, 0.9, 0.85), (0.82, 0.86, 0.9), (0.9, 0.84, 0.74), (0.78, 0.84, 0.78)),
    "floor": ((0.55, 0.42, 0.3), (0.68, 0.68, 0.66), (0.42, 0.38, 0.36), (0.8, 0.77, 0.7)),
    "counter": ((0.18, 0.18, 0.2), (0.88, 0.88, 0.86), (0.55, 0.5, 0.45), (0.32, 0.28, 0.26)),
    "cabinet": ((0.93, 0.93, 0.9), (0.58, 0.4, 0.24), (0.32, 0.42, 0.52), (0.42, 0.52, 0.42), (0.7, 0.55, 0.36)),
    "carcass": ((0.3, 0.22, 0.15), (0.85, 0.83, 0.8), (0.25, 0.25, 0.27)),
    "metal": ((0.78, 0.78, 0.8), (0.2, 0.2, 0.22), (0.7, 0.6, 0.35)),
    "interior": ((0.12, 0.12, 0.13), (0.22, 0.2, 0.18)),
    "appliance": ((0.76, 0.77, 0.79), (0.92, 0.92, 0.93), (0.14, 0.14, 0.16)),
    "bin": ((0.7, 0.72, 0.74), (0.2, 0.5, 0.3), (0.16, 0.32, 0.62), (0.26, 0.26, 0.28), (0.9, 0.9, 0.88)),
    "lid": ((0.85, 0.2, 0.15), (0.95, 0.75, 0.1), (0.1, 0.1, 0.1), (0.8, 0.8, 0.82)),
    "bag": ((0.05, 0.05, 0.06), (0.2, 0.35, 0.2)),
    "tub": ((0.62, 0.64, 0.66), (0.5, 0.52, 0.55)),
    "plates": ((0.95, 0.95, 0.93), (0.9, 0.88, 0.8), (0.7, 0.8, 0.9)),
}
COLOUR_JITTER = 0.03
#: only the suction cups collide; every kitchen geom is a passive collider (contype 0, conaffinity 1)
STATIC = {"contype": 0, "conaffinity": 1}
VISUAL = {"contype": 0, "conaffinity": 0}
COUNTER_HEIGHT = 0.9
COUNTER_DEPTH = 0.6
CAMERA_JITTER_POS = 0.01  # m
CAMERA_JITTER_ROT = math.radians(1.5)
#: a world camera that sees the robot and the task object from the side (pictures only)
OVERVIEW_CAMERA = "kitchen/overview"


def geom_name(task: str, part: str, group: str | None = None) -> str:
    """``"<task>/<part>#<group>"`` (see the module docstring)."""
    return f"{task}/{part}" + (f"#{group}" if group else "")


class StretchKitchenTask(Task):
    """A Stretch task in the kitchen: the shared scene, randomisation and camera; subclasses add the object."""

    robot_name = "stretch"
    camera = "stretch/head_camera"
    #: nominal y of the counter front (m); the seed adds up to +-front_jitter
    front_y: float = -0.9
    front_jitter: float = 0.03
    #: width of the gap the task object fills in the cabinet run (0: none, the object stands in front)
    slot_width: float = 0.6
    #: the run's x offset and yaw jitter per seed
    x_jitter: float = 0.12
    yaw_jitter: float = 0.06

    def make_robot(self) -> Robot:
        return Stretch()

    def part(self, part: str, group: str | None = None) -> str:
        return geom_name(self.name, part, group)

    # ---- scene ----------------------------------------------------------------------------------
    def scene_mjcf(self, robot: Robot) -> str:
        scene = mj.MJCFScene(self.name)
        world = scene.worldbody
        mj.light(world, "kitchen/light_main", pos=(0.3, -0.5, 2.6), dir_=(0, 0.1, -1), diffuse=(0.55, 0.55, 0.55))
        mj.light(world, "kitchen/light_fill", pos=(1.8, 1.2, 2.0), dir_=(-0.6, -0.6, -0.5), diffuse=(0.3, 0.3, 0.3))
        mj.geom(world, self.part("floor", "floor"), "plane", (4, 4, 0.5), rgba=(0.6, 0.5, 0.4, 1), **STATIC)
        eye, target = np.array([1.0, 1.1, 1.65]), np.array([-0.05, -0.5, 0.5])
        mj.camera(world, OVERVIEW_CAMERA, pos=eye, xyaxes=mj.look_at_xyaxes(eye, target), fovy=60)
        run = mj.body(world, "kitchen/run", pos=(0, self.front_y, 0))
        self._build_run(run)
        self.build_object(scene, run)
        robot.add_to(scene, (0.0, 0.0, 0.0), 0.0, self.graspables)
        return scene.to_xml()

    def _build_run(self, run: ET.Element) -> None:
        """Wall, counter top and plain cabinets around the slot (run frame: front at y = 0, +y to the robot)."""
        d, h = COUNTER_DEPTH, COUNTER_HEIGHT
        mj.box(run, self.part("wall", "wall"), (4.0, 0.02, 1.2), pos=(0, -d - 0.02, 1.2), rgba=(0.9, 0.9, 0.9, 1), **STATIC)
        mj.box(run, self.part("backsplash", "wall"), (2.5, 0.005, 0.25), pos=(0, -d + 0.005, h + 0.27), rgba=(0.9, 0.9, 0.9, 1), **STATIC)
        mj.box(run, self.part("countertop", "counter"), (2.5, d / 2 + 0.015, 0.02), pos=(0, -d / 2 + 0.015, h - 0.02), rgba=(0.2, 0.2, 0.2, 1), **STATIC)
        mj.box(run, self.part("toe_kick", "interior"), (2.5, 0.01, 0.05), pos=(0, -0.06, 0.05), rgba=(0.1, 0.1, 0.1, 1), **STATIC)
        half = self.slot_width / 2
        width = 0.6
        for side, sign in (("l", 1.0), ("r", -1.0)):
            # one cabinet each side fills the head camera's view; a plain carcass runs on beyond it
            self._plain_cabinet(run, f"cab_{side}", sign * (half + width / 2), width, with_drawer=(side == "l"))
            rest = 2.5 - half - width
            mj.box(run, self.part(f"run_{side}", "cabinet"), (rest / 2, d / 2 - 0.01, h / 2 - 0.07), pos=(sign * (2.5 - rest / 2), -d / 2 + 0.01, h / 2 + 0.03), rgba=(0.9, 0.9, 0.9, 1), **STATIC)

    def _plain_cabinet(self, run: ET.Element, name: str, cx: float, width: float, with_drawer: bool) -> None:
        """A closed base cabinet: a door (and a drawer front above it) with small knobs."""
        h = COUNTER_HEIGHT - 0.04
        w = width / 2 - 0.004
        mj.box(run, self.part(f"{name}_carcass", "carcass"), (width / 2, COUNTER_DEPTH / 2 - 0.01, h / 2 - 0.05), pos=(cx, -COUNTER_DEPTH / 2, h / 2 + 0.05), rgba=(0.3, 0.3, 0.3, 1), **STATIC)
        top = h
        if with_drawer:
            mj.box(run, self.part(f"{name}_drawer", "cabinet"), (w, 0.01, 0.075), pos=(cx, 0.01, top - 0.08), rgba=(0.9, 0.9, 0.9, 1), **STATIC)
            mj.box(run, self.part(f"{name}_dknob", "metal"), (0.05, 0.008, 0.008), pos=(cx, 0.03, top - 0.08), rgba=(0.8, 0.8, 0.8, 1), **STATIC)
            top -= 0.165
        mj.box(run, self.part(f"{name}_door", "cabinet"), (w, 0.01, (top - 0.11) / 2), pos=(cx, 0.01, (top + 0.11) / 2), rgba=(0.9, 0.9, 0.9, 1), **STATIC)
        knob_x = cx - np.sign(cx) * (w - 0.05)
        mj.box(run, self.part(f"{name}_knob", "metal"), (0.008, 0.008, 0.04), pos=(knob_x, 0.03, top - 0.1), rgba=(0.8, 0.8, 0.8, 1), **STATIC)

    @abstractmethod
    def build_object(self, scene: mj.MJCFScene, run: ET.Element) -> None:
        """Add the task object to ``run`` (run frame: counter front at y = 0, +y towards the robot)."""

    # ---- randomisation --------------------------------------------------------------------------
    def randomize(self, world: World, rng: np.random.Generator) -> None:
        m = world.model
        run = m.body("kitchen/run").id
        dx = rng.uniform(-self.x_jitter, self.x_jitter)
        dy = rng.uniform(-self.front_jitter, self.front_jitter)
        yaw = rng.uniform(-self.yaw_jitter, self.yaw_jitter)
        m.body_pos[run] = (dx, self.front_y + dy, 0.0)
        m.body_quat[run] = mj.euler_quat(yaw=yaw)
        self._randomize_colours(m, rng)
        for name, base in (("kitchen/light_main", 0.55), ("kitchen/light_fill", 0.3)):
            lid = m.light(name).id
            m.light_pos[lid] += rng.uniform(-0.3, 0.3, 3)
            m.light_diffuse[lid] = base * rng.uniform(0.75, 1.3)
        cam = m.camera(self.camera).id
        m.cam_pos[cam] = np.asarray(CAMERA_POS) + rng.uniform(-CAMERA_JITTER_POS, CAMERA_JITTER_POS, 3)
        axis = rng.normal(size=3)
        turn = mj.axis_angle_quat(axis, rng.uniform(0.0, CAMERA_JITTER_ROT))
        q = np.zeros(4)
        mujoco.mju_mulQuat(q, turn, m.cam_quat[cam].copy())
        m.cam_quat[cam] = q
        self.randomize_object(world, rng)

    def _randomize_colours(self, m: mujoco.MjModel, rng: np.random.Generator) -> None:
        picks: dict[str, np.ndarray] = {}
        for group in sorted(PALETTES):  # fixed order: same seed, same colours
            palette = PALETTES[group]
            picks[group] = np.asarray(palette[int(rng.integers(len(palette)))])
        prefix = f"{self.name}/"
        for g in range(m.ngeom):
            name = m.geom(g).name
            if not name.startswith(prefix) or "#" not in name:
                continue
            group = name.rsplit("#", 1)[1]
            if group not in picks:
                raise SimError(f"task {self.name}: geom {name!r} names colour group {group!r}, which has no palette in PALETTES")
            shade = rng.uniform(-COLOUR_JITTER, COLOUR_JITTER)
            m.geom_rgba[g, :3] = np.clip(picks[group] + shade, 0.0, 1.0)

    def randomize_object(self, world: World, rng: np.random.Generator) -> None:
        """Per-seed variation of the task object itself (default: none beyond the run's pose and colours)."""


class ArticulatedTask(StretchKitchenTask):
    """Open one joint by a handle. Subclasses set the names, the threshold and build the object."""

    joint: str  # MJCF joint name (slide: m, hinge: rad)
    handle_site: str  # site on the handle's front face where the suction cups go
    threshold: float  # success: joint value > threshold
    goal_value: float  # where the oracle takes the joint
    #: the oracle's grasp roll and how it splits the opening: mode-0 waypoints, then mode-1 steps
    oracle_roll: float = 0.0
    waypoint_fractions: tuple[float, ...] = (0.25, 0.5, 0.7)
    cartesian_steps: int = 6

    def bar_handle(self, body: ET.Element, front: float, z: float, half: tuple[float, float, float], standoff: float,
                   post: float, inset: float) -> None:
        """A bar of half size ``half`` on two posts (half side ``post``, ``inset`` in from the bar's ends) standing
        ``standoff`` off the face at y = ``front`` of ``body``, at height ``z``; :attr:`handle_site` on its front face."""
        hx, hy, _ = half
        bar_y = front + standoff + hy
        mj.box(body, self.part("handle", "metal"), half, pos=(0, bar_y, z), rgba=(0.8, 0.8, 0.8, 1), mass=0.1, **STATIC)
        for side, x in (("l", hx - inset), ("r", -hx + inset)):
            mj.box(body, self.part(f"post_{side}", "metal"), (post, standoff / 2, post), pos=(x, front + standoff / 2, z), rgba=(0.8, 0.8, 0.8, 1), mass=0.01, **VISUAL)
        mj.site(body, self.handle_site, pos=(0, bar_y + hy, z))

    def joint_value(self, world: World) -> float:
        return world.joint_qpos(self.joint)

    def success(self, world: World) -> bool:
        return self.joint_value(world) > self.threshold

    def progress(self, world: World) -> float:
        return self.joint_value(world) / self.threshold

    def privileged(self, world: World) -> dict[str, np.ndarray]:
        """``target_pos`` (handle grasp point, base frame), ``target_joint`` (1,), the joint's axis and
        anchor (base frame) and ``progress`` (joint value / threshold)."""
        q = self.joint_value(world)
        axis, anchor = self._joint_axis(world)
        return {
            "target_pos": world.site_pos(self.handle_site),
            "target_joint": np.array([q]),
            "joint_axis": axis,
            "joint_anchor": anchor,
            "progress": np.array([self.progress(world)]),
        }

    def _joint_axis(self, world: World) -> tuple[np.ndarray, np.ndarray]:
        jid = world.model.joint(self.joint).id
        d = world.data
        R = world.robot.T_world_base()[:3, :3]
        return d.xaxis[jid] @ R, world.robot.to_base(d.xanchor[jid])

    def path(self, world: World, values: Sequence[float]) -> np.ndarray:
        """(len(values), 3) base-frame positions of the handle grasp point at joint ``values``."""
        m = world.model
        jid = m.joint(self.joint).id
        axis, anchor = self._joint_axis(world)
        p0 = world.site_pos(self.handle_site)
        q0 = self.joint_value(world)
        out = []
        for v in values:
            dq = float(v) - q0
            if m.jnt_type[jid] == mujoco.mjtJoint.mjJNT_SLIDE:
                out.append(p0 + dq * axis)
            elif m.jnt_type[jid] == mujoco.mjtJoint.mjJNT_HINGE:
                out.append(anchor + _rotate(p0 - anchor, axis, dq))
            else:
                raise SimError(f"task {self.name}: joint {self.joint} is neither a slide nor a hinge")
        return np.asarray(out)

    def oracle(self, world: World) -> np.ndarray:
        """Grasp the handle (roll 0), mode-0 waypoints along the opening path, then mode-1 deltas along it."""
        q0 = self.joint_value(world)
        span = self.goal_value - q0
        fracs = list(self.waypoint_fractions)
        last = fracs[-1]
        fracs += [last + (1.0 - last) * (k + 1) / self.cartesian_steps for k in range(self.cartesian_steps)]
        points = self.path(world, [q0] + [q0 + f * span for f in fracs])
        rot = (self.oracle_roll, 0.0)
        actions = [self.point_action(world, points[0], rot)]
        n_way = len(self.waypoint_fractions)
        actions += [self.point_action(world, p, rot) for p in points[1 : n_way + 1]]
        deltas = np.diff(points[n_way:], axis=0)
        actions += [A.cartesian(d.astype(np.float32)) for d in deltas]
        return np.stack(actions).astype(np.float32)


def render_overview(world: World, size: int = 128) -> np.ndarray:
    """(size, size, 3) uint8: the scene from the kitchen's overview camera, the whole robot shown
    (the head camera's view hides the base and mast, which it cannot see). For pictures, not observations."""
    renderer = mujoco.Renderer(world.model, size, size)
    try:
        renderer.update_scene(world.data, OVERVIEW_CAMERA, scene_option=show_whole_robot(mujoco.MjvOption()))
        return renderer.render().copy()
    finally:
        renderer.close()


def _rotate(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues: ``v`` (3,) turned by ``angle`` about unit ``axis`` (3,)."""
    k = axis / np.linalg.norm(axis)
    return v * math.cos(angle) + np.cross(k, v) * math.sin(angle) + k * np.dot(k, v) * (1.0 - math.cos(angle))
