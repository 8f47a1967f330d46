"""Camera-to-base calibration: a ChArUco board held by the arm, seen at several arm poses, solved by OpenCV's hand-eye.

The camera is fixed and the board rigidly attached to the hand (eye-to-hand). At each pose i the robot reports
its end effector ``T_base_ee[i]`` and the camera sees the board at ``T_cam_board[i]`` (:func:`board_pose`); the
board's pose in the hand, ``inv(T_base_ee[i]) @ T_base_cam @ T_cam_board[i]``, is the same at every pose, which
fixes ``T_base_cam`` (:func:`solve_hand_eye`: ``cv2.calibrateHandEye`` given base->hand transforms returns
camera->base). The spread of that board-in-hand pose over the poses is the residual reported.

The result is a small versioned JSON file beside the robot config (format ``swim.extrinsics``, version 1)::

    {"format": "swim.extrinsics", "version": 1, "T_base_cam": [[4x4]], "method": "...", "poses": N,
     "residual_m": ..., "residual_deg": ..., "created": "..."}

:func:`simulate_views` renders the board in MuJoCo at known poses so all of this is tested without a robot.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import cv2
import numpy as np

from swim.camera import Extrinsics, Intrinsics
from swim.atomic import atomic_write_text
from swim.data.npz import read_format_file
from swim.errors import UserError
from swim.hardware.geometry import invert_pose, matrix_to_rpy, pose_matrix, rotation_angle, rpy_to_matrix
from swim.hardware.robot import HardwareError

FORMAT = "swim.extrinsics"
VERSION = 1
MIN_CORNERS = 6
MIN_POSES = 4


class CalibrationError(HardwareError):
    """Too few usable views to calibrate (an unreadable file raises :class:`swim.data.npz.DataFormatError`)."""


# ---- the file --------------------------------------------------------------------------------------------
def save_extrinsics(path: str | Path, extrinsics: Extrinsics, **meta: Any) -> Path:
    """Write ``extrinsics`` (and ``meta``: method, residuals, ...) as a ``swim.extrinsics`` file, atomically."""
    path = Path(path)
    doc = {"format": FORMAT, "version": VERSION, "T_base_cam": extrinsics.T_base_cam.tolist(),
           "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), **meta}
    atomic_write_text(path, json.dumps(doc, indent=1, default=float))
    return path


def load_extrinsics(path: str | Path) -> Extrinsics:
    """The ``T_base_cam`` in a ``swim.extrinsics`` file; errors name the file and the fix."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no calibration file; run `swim calibrate --out {path}`")
    doc = read_format_file(path, FORMAT, VERSION)
    return Extrinsics(np.asarray(doc["T_base_cam"], dtype=np.float64))


# ---- the board -------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BoardSpec:
    """A ChArUco board: squares across and down, square and marker sides (m), the ArUco dictionary."""

    squares_x: int = 5
    squares_y: int = 7
    square: float = 0.04
    marker: float = 0.03
    dictionary: str = "DICT_4X4_50"

    @classmethod
    def parse(cls, text: str) -> "BoardSpec":
        """``"5x7:0.04:0.03:DICT_4X4_50"`` (the last two parts optional)."""
        try:
            parts = text.split(":")
            sx, sy = (int(v) for v in parts[0].lower().split("x"))
            square = float(parts[1]) if len(parts) > 1 else cls.square
            marker = float(parts[2]) if len(parts) > 2 else 0.75 * square
            dictionary = parts[3] if len(parts) > 3 else cls.dictionary
        except (ValueError, IndexError) as exc:
            raise UserError(f"--board {text!r}: expected SXxSY:SQUARE_M:MARKER_M[:DICT], e.g. 5x7:0.04:0.03:DICT_4X4_50") from exc
        spec = cls(sx, sy, square, marker, dictionary)
        spec.board()  # validates
        return spec

    def board(self) -> Any:
        if not hasattr(cv2.aruco, self.dictionary):
            raise UserError(f"ArUco dictionary {self.dictionary!r} unknown to OpenCV (e.g. DICT_4X4_50, DICT_5X5_100)")
        if not (0 < self.marker < self.square) or min(self.squares_x, self.squares_y) < 3:
            raise UserError(f"board {self}: needs >= 3x3 squares and 0 < marker < square")
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), self.square, self.marker, d)

    def image(self, pixels_per_square: int = 80) -> np.ndarray:
        """(H, W) uint8: the board to print (or to render), one ``pixels_per_square`` per square, no margin."""
        size = (self.squares_x * pixels_per_square, self.squares_y * pixels_per_square)
        return self.board().generateImage(size, marginSize=0, borderBits=1)

    @property
    def size(self) -> tuple[float, float]:
        """(width, height) of the board (m)."""
        return self.squares_x * self.square, self.squares_y * self.square


def opencv_camera_matrix(intr: Intrinsics) -> np.ndarray:
    """(3, 3) K in OpenCV's pixel convention (integer coordinates at pixel centres; swim's are at corners)."""
    K = intr.matrix.copy()
    K[0, 2] -= 0.5
    K[1, 2] -= 0.5
    return K


def board_pose(rgb: np.ndarray, intr: Intrinsics, board: BoardSpec) -> np.ndarray | None:
    """(4, 4) ``T_cam_board`` of the board seen in ``rgb`` (H, W, 3) uint8, None when fewer than 6 corners are found.

    The board frame is OpenCV's: origin at a board corner, x along the squares' rows, z out of the board's back."""
    gray = cv2.cvtColor(np.asarray(rgb, dtype=np.uint8), cv2.COLOR_RGB2GRAY)
    b = board.board()
    corners, ids, _, _ = cv2.aruco.CharucoDetector(b).detectBoard(gray)
    if ids is None or len(ids) < MIN_CORNERS:
        return None
    obj, img = b.matchImagePoints(corners, ids)
    ok, rvec, tvec = cv2.solvePnP(obj, img, opencv_camera_matrix(intr), None, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        return None
    return pose_matrix(cv2.Rodrigues(rvec)[0], tvec.reshape(3))


@dataclass(frozen=True)
class HandEyeResult:
    """``extrinsics`` and how well the views agree: spread of the board-in-hand pose (m, degrees) over ``poses``."""

    extrinsics: Extrinsics
    poses: int
    residual_m: float
    residual_deg: float
    method: str


def solve_hand_eye(T_base_ee: Sequence[np.ndarray], T_cam_board: Sequence[np.ndarray], method: str = "PARK") -> HandEyeResult:
    """``T_base_cam`` from paired hand poses (4, 4) and board poses (4, 4) of a fixed camera (eye-to-hand)."""
    if len(T_base_ee) != len(T_cam_board):
        raise CalibrationError(f"{len(T_base_ee)} hand poses but {len(T_cam_board)} board poses")
    if len(T_base_ee) < MIN_POSES:
        raise CalibrationError(f"{len(T_base_ee)} usable views; hand-eye calibration needs at least {MIN_POSES} "
                               "(10-20 with the board tilted differently in each is better)")
    inv = [invert_pose(T) for T in T_base_ee]  # base -> hand: calibrateHandEye then returns camera -> base
    flag = getattr(cv2, f"CALIB_HAND_EYE_{method}")
    R, t = cv2.calibrateHandEye([T[:3, :3] for T in inv], [T[:3, 3] for T in inv],
                                [T[:3, :3] for T in T_cam_board], [T[:3, 3] for T in T_cam_board], method=flag)
    U, _, Vt = np.linalg.svd(R)
    T_base_cam = pose_matrix(U @ Vt, np.asarray(t).reshape(3))
    in_hand = [Ti @ T_base_cam @ Tb for Ti, Tb in zip(inv, T_cam_board)]
    mean_t = np.mean([X[:3, 3] for X in in_hand], axis=0)
    res_m = float(np.max([np.linalg.norm(X[:3, 3] - mean_t) for X in in_hand]))
    res_deg = float(np.degrees(np.max([rotation_angle(in_hand[0][:3, :3], X[:3, :3]) for X in in_hand])))
    return HandEyeResult(Extrinsics(T_base_cam), len(in_hand), res_m, res_deg, f"cv2.calibrateHandEye {method}, eye-to-hand")


def calibrate_views(views: Sequence[tuple[np.ndarray, np.ndarray]], intr: Intrinsics, board: BoardSpec,
                    method: str = "PARK") -> HandEyeResult:
    """Hand-eye from ``views``: (rgb (H, W, 3) at ``intr``, ``T_base_ee`` (4, 4)) pairs; views without the board are skipped."""
    hands, boards = [], []
    for rgb, T in views:
        Tb = board_pose(rgb, intr, board)
        if Tb is not None:
            hands.append(np.asarray(T, dtype=np.float64))
            boards.append(Tb)
    return solve_hand_eye(hands, boards, method)


def ee_matrix(position: np.ndarray, rpy: np.ndarray) -> np.ndarray:
    """(4, 4) ``T_base_ee`` of a driver's pose (position (3,), roll-pitch-yaw (3,))."""
    return pose_matrix(rpy_to_matrix(rpy), position)


def calibration_poses(center: Sequence[float], rotation: Sequence[float], n: int = 12, radius: float = 0.08,
                      tilt_deg: float = 20.0, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` (position (3,), rpy (3,)) poses around ``center``/``rotation``: positions within ``radius``, the hand
    tilted up to ``tilt_deg`` about each axis (hand-eye needs rotations about different axes)."""
    rng = np.random.default_rng(seed)
    R0 = rpy_to_matrix(rotation)
    out = []
    for _ in range(n):
        d = rng.uniform(-1, 1, 3)
        tilt = np.radians(tilt_deg) * rng.uniform(-1, 1, 3)
        out.append((np.asarray(center, dtype=np.float64) + radius * d / max(1.0, np.linalg.norm(d)),
                    matrix_to_rpy(R0 @ rpy_to_matrix(tilt))))
    return out


# ---- the simulated check ---------------------------------------------------------------------------------
def simulate_views(board: BoardSpec, T_base_cam: np.ndarray, T_ee_board: np.ndarray, hand_poses: Sequence[np.ndarray],
                   width: int = 640, height: int = 480, fovy: float = 50.0) -> tuple[list[np.ndarray], Intrinsics]:
    """Render ``board`` (printed on a plate) in MuJoCo at each hand pose ``T_base_ee`` (4, 4) with the board at
    ``T_ee_board`` in the hand, from a camera at ``T_base_cam`` (OpenCV axes); the (H, W, 3) frames and intrinsics."""
    import mujoco

    from swim.sim.rgbd import RGBDRenderer

    ok, png = cv2.imencode(".png", cv2.cvtColor(board.image(), cv2.COLOR_GRAY2BGR))
    if not ok:
        raise CalibrationError("cannot encode the board image")
    bw, bh = board.size
    R_cam_mj = np.asarray(T_base_cam)[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # MuJoCo cameras look down -z, y up
    xyaxes = " ".join(f"{v:.9f}" for v in np.concatenate([R_cam_mj[:, 0], R_cam_mj[:, 1]]))
    pos = " ".join(f"{v:.9f}" for v in np.asarray(T_base_cam)[:3, 3])
    # the plate shows the board on its local +z face; the plane's origin is its centre, the body's a board corner
    xml = f"""<mujoco><asset><texture name="board" type="2d" file="board.png"/>
      <material name="board" texture="board" texrepeat="1 1" texuniform="false" emission="1" specular="0"/></asset>
      <visual><headlight ambient="0.9 0.9 0.9" diffuse="0.1 0.1 0.1" specular="0 0 0"/></visual>
      <worldbody><camera name="cam" pos="{pos}" xyaxes="{xyaxes}" fovy="{fovy}"/>
        <body name="board" mocap="true"><geom type="plane" size="{bw / 2} {bh / 2} 0.01" material="board"
          pos="{bw / 2} {bh / 2} 0"/></body></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml, {"board.png": png.tobytes()})
    data = mujoco.MjData(model)
    renderer = RGBDRenderer(model, height, width)
    frames = []
    try:
        for T in hand_poses:
            Tb = np.asarray(T) @ np.asarray(T_ee_board)
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, Tb[:3, :3].reshape(-1))
            data.mocap_pos[0], data.mocap_quat[0] = Tb[:3, 3], quat
            mujoco.mj_forward(model, data)
            frames.append(renderer.render(data, model.camera("cam").id)[0])
    finally:
        renderer.close()
    return frames, Intrinsics.from_fovy(fovy, width, height)


def simulated_calibration(board: BoardSpec | None = None, n: int = 12, seed: int = 0) -> tuple[HandEyeResult, Extrinsics]:
    """Calibrate a simulated cell (a camera looking at a Franka-like workspace, the board 4 cm off the hand):
    the estimate and the true extrinsics. ``swim calibrate --robot sim`` prints how far apart they are."""
    board = board if board is not None else BoardSpec()
    cam_pos = np.array([1.25, 0.15, 0.75])
    look = np.array([0.5, 0.0, 0.3]) - cam_pos
    z = look / np.linalg.norm(look)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    T_base_cam = pose_matrix(np.stack([x, np.cross(z, x), z], axis=1), cam_pos)
    # the hand points down-ish towards the camera side; the board faces the camera
    center, rot = np.array([0.5, 0.0, 0.35]), np.array([0.0, -math.pi / 2, math.pi])
    T_ee_board = pose_matrix(rpy_to_matrix([0.0, 0.0, 0.0]), [-board.size[0] / 2, -board.size[1] / 2, 0.04])
    hands = [ee_matrix(p, r) for p, r in calibration_poses(center, rot, n=n, seed=seed)]
    frames, intr = simulate_views(board, T_base_cam, T_ee_board, hands)
    return calibrate_views(list(zip(frames, hands)), intr, board), Extrinsics(T_base_cam)


def calibrate_robot(robot: Any, poses: Sequence[tuple[np.ndarray, np.ndarray]], board: BoardSpec,
                    method: str = "PARK") -> HandEyeResult:
    """Move a connected :class:`~swim.hardware.arm.ArmRobot` (holding the board) through ``poses`` (position, rpy),
    every move through its safety layer, grab a full-resolution frame at each and solve; refused poses are skipped."""
    views = []
    for p, rpy in poses:
        move = robot.body.move_to(np.asarray(p, dtype=np.float64), rpy_to_matrix(rpy), segments=3)
        if move.outcome == "unreachable":
            continue
        rgb, _ = robot.camera.read()
        views.append((rgb, ee_matrix(*robot.driver.current_pose())))
    return calibrate_views(views, robot.camera.intrinsics(), board, method)


def pose_error(a: Extrinsics, b: Extrinsics) -> tuple[float, float]:
    """(metres, degrees) between two camera poses."""
    return (float(np.linalg.norm(a.translation - b.translation)),
            float(np.degrees(rotation_angle(a.rotation, b.rotation))))
