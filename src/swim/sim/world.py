"""A live simulated world: one task's compiled scene, its robot, its RGB-D camera.

The scene structure of a task is compiled once per :class:`World` (compiling is cheap, but an
offscreen renderer costs ~0.1 s to create); :meth:`World.reset` then restores the pristine model
fields the tasks randomise and lets the task apply the seed's variation (object poses, colours,
lights, camera jitter) to the model and the state. So ``reset(seed)`` gives the same world whatever
happened before, and a seeded scene is ``Task.scene_mjcf`` + ``Task.randomize(world, rng)``.

Camera convention. A MuJoCo camera looks down its local -z with +y up and +x right; swim (OpenCV)
cameras look down +z with y down. So ``R_cv = R_mujoco @ diag(1, -1, -1)``. Extrinsics are
``T_base_cam = inv(T_world_base) @ T_world_cam_cv``; intrinsics come from the camera's vertical
``fovy`` with the principal point at the image centre (square pixels), which is how MuJoCo renders.
Depth images are metres along the optical axis (the z of the OpenCV camera frame).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np

from swim.camera import Extrinsics, Intrinsics
from swim.errors import UserError
from swim.sim.rgbd import RGBDRenderer

if TYPE_CHECKING:
    from swim.sim.tasks.base import Task

#: model arrays a task may change in ``randomize``; restored from the pristine model on every reset
RANDOMISED_FIELDS = (
    "body_pos",
    "body_quat",
    "geom_rgba",
    "geom_pos",
    "geom_quat",
    "mat_rgba",
    "light_pos",
    "light_dir",
    "light_diffuse",
    "light_ambient",
    "cam_pos",
    "cam_quat",
    "cam_fovy",
    "eq_data",
    "qpos0",
    "jnt_range",
)

_CV_FROM_MJ = np.diag([1.0, -1.0, -1.0])
#: MuJoCo's warnings after which it resets the simulation mid-step (mj_checkPos, mj_checkVel, mj_checkAcc)
UNSTABLE_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC)


class World:
    """``task`` compiled with its robot; ``image_size`` (square) for the task's RGB-D camera."""

    def __init__(self, task: Task, image_size: int = 64) -> None:
        if image_size < 8 or image_size > 512:
            raise UserError(f"image_size = {image_size}: expected 8..512 pixels (64 default, 128 as in the paper)")
        self.task = task
        self.robot = task.make_robot()
        self.xml = task.scene_mjcf(self.robot)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        self._pristine = {f: getattr(self.model, f).copy() for f in RANDOMISED_FIELDS}
        self.robot.bind(self.model, self.data)
        self.image_size = int(image_size)
        self.camera_name = task.camera
        try:
            self.camera_id = self.model.camera(task.camera).id
        except KeyError as exc:
            raise ValueError(f"task {task.name}: its scene has no camera named {task.camera!r}") from exc
        self._renderer: RGBDRenderer | None = None
        self._frame_renderers: dict[int, RGBDRenderer] = {}  # camera_rgb's, per size
        self.seed: int | None = None
        #: the task's privileged state right after the last reset (None while resetting)
        self.initial_privileged: dict[str, np.ndarray] | None = None

    # ---- reset ----------------------------------------------------------------------------------
    def reset(self, seed: int) -> None:
        """Pristine model, zero state, the robot at home, the seed's randomisation, objects settled."""
        self.initial_privileged = None
        for f, v in self._pristine.items():
            getattr(self.model, f)[...] = v
        mujoco.mj_resetData(self.model, self.data)
        self.robot.home()
        rng = np.random.default_rng(seed)
        self.task.randomize(self, rng)
        mujoco.mj_forward(self.model, self.data)
        self.robot.home()  # randomisation may move the base; servos and set-points follow
        mujoco.mj_step(self.model, self.data, nstep=self.task.settle_steps)
        self.seed = int(seed)
        self.initial_privileged = self.task.privileged(self)

    def instability(self) -> str | None:
        """Why the simulation blew up since :meth:`reset`, or None: MuJoCo's bad-position, -velocity or -acceleration
        warning (after which MuJoCo has reset the state to the model's defaults: the world is no longer the
        episode's), or a NaN in the state."""
        for warning in UNSTABLE_WARNINGS:
            stat = self.data.warning[warning]
            if stat.number > 0:
                return f"{warning.name} at DOF {int(stat.lastinfo)} ({int(stat.number)} x)"
        if not (np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel))):
            return "NaN or inf in the state"
        return None

    # ---- camera ---------------------------------------------------------------------------------
    def intrinsics(self) -> Intrinsics:
        return Intrinsics.from_fovy(float(self.model.cam_fovy[self.camera_id]), self.image_size, self.image_size)

    def extrinsics(self) -> Extrinsics:
        """``T_base_cam`` of the task camera (OpenCV axes) in the robot base frame."""
        d = self.data
        T_wc = np.eye(4)
        T_wc[:3, :3] = d.cam_xmat[self.camera_id].reshape(3, 3) @ _CV_FROM_MJ
        T_wc[:3, 3] = d.cam_xpos[self.camera_id]
        T_wb = self.robot.T_world_base()
        Rb, tb = T_wb[:3, :3], T_wb[:3, 3]
        T = np.eye(4)
        T[:3, :3] = Rb.T @ T_wc[:3, :3]
        T[:3, 3] = Rb.T @ (T_wc[:3, 3] - tb)
        # re-orthonormalise: float noise from MuJoCo's xmat would trip Extrinsics' rotation check
        u, _, vt = np.linalg.svd(T[:3, :3])
        T[:3, :3] = u @ vt
        return Extrinsics(T)

    @property
    def renderer(self) -> RGBDRenderer:
        if self._renderer is None:
            self._renderer = RGBDRenderer(self.model, self.image_size, self.image_size)
        return self._renderer

    def observe(self) -> dict[str, np.ndarray]:
        """``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 m, ``intrinsics`` (6,), ``extrinsics`` (4, 4)."""
        rgb, depth = self.renderer.render(self.data, self.camera_id)
        return {
            "rgb": rgb,
            "depth": depth,
            "intrinsics": self.intrinsics().to_array(),
            "extrinsics": self.extrinsics().T_base_cam.copy(),
        }

    def camera_rgb(self, size: int) -> np.ndarray:
        """(size, size, 3) uint8: the camera's view now at ``size`` pixels (a camera's full frame, for a detector)."""
        if size == self.image_size:
            return self.renderer.render(self.data, self.camera_id)[0]
        if size not in self._frame_renderers:
            self._frame_renderers[size] = RGBDRenderer(self.model, size, size)
        return self._frame_renderers[size].render(self.data, self.camera_id)[0]

    # ---- state helpers for tasks ------------------------------------------------------------------
    def body_pos(self, name: str) -> np.ndarray:
        """(3,) position of body ``name`` in the robot base frame."""
        return self.robot.to_base(self.data.xpos[self.model.body(name).id])

    def site_pos(self, name: str) -> np.ndarray:
        """(3,) position of site ``name`` in the robot base frame."""
        return self.robot.to_base(self.data.site_xpos[self.model.site(name).id])

    def geom_pos(self, name: str) -> np.ndarray:
        """(3,) position of geom ``name`` in the robot base frame."""
        return self.robot.to_base(self.data.geom_xpos[self.model.geom(name).id])

    def joint_qpos(self, name: str) -> float:
        return float(self.data.qpos[self.model.joint(name).qposadr[0]])

    def set_free_pose(self, joint: str, pos_world: np.ndarray, quat: np.ndarray) -> None:
        """Place a free-joint body (world position (3,), quaternion (4,) w-first) at rest."""
        j = self.model.joint(joint)
        a, v = j.qposadr[0], j.dofadr[0]
        self.data.qpos[a : a + 3] = pos_world
        self.data.qpos[a + 3 : a + 7] = quat
        self.data.qvel[v : v + 6] = 0.0

    def close(self) -> None:
        for r in [self._renderer, *self._frame_renderers.values()]:
            if r is not None:
                r.close()
        self._renderer, self._frame_renderers = None, {}
