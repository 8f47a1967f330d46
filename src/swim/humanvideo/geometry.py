"""Small rotation and interpolation helpers (quaternions are MuJoCo's [w, x, y, z])."""

from __future__ import annotations

import mujoco
import numpy as np


def mat2quat(r: np.ndarray) -> np.ndarray:
    """(3, 3) rotation -> (4,) unit quaternion [w, x, y, z]."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r, dtype=np.float64).reshape(9))
    return q


def quat2mat(q: np.ndarray) -> np.ndarray:
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, dtype=np.float64))
    return m.reshape(3, 3)


def axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """(3, 3) rotation of ``angle`` rad about ``axis``."""
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def rotation_between(a: np.ndarray, b: np.ndarray, max_angle: float = np.pi) -> np.ndarray:
    """The smallest rotation taking direction ``a`` towards ``b``, by at most ``max_angle`` rad."""
    a = np.asarray(a, float) / np.linalg.norm(a)
    b = np.asarray(b, float) / np.linalg.norm(b)
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(np.dot(a, b))
    angle = float(np.arctan2(s, c))
    if s < 1e-9:
        if c > 0:
            return np.eye(3)
        axis = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    return axis_angle(axis, min(angle, max_angle))


def slerp(r0: np.ndarray, r1: np.ndarray, t: float) -> np.ndarray:
    """Rotation matrices interpolated along the geodesic, t in [0, 1]."""
    q0, q1 = mat2quat(r0), mat2quat(r1)
    if np.dot(q0, q1) < 0:
        q1 = -q1
    dot = float(np.clip(np.dot(q0, q1), -1.0, 1.0))
    theta = np.arccos(dot)
    if theta < 1e-6:
        q = q0
    else:
        q = (np.sin((1 - t) * theta) * q0 + np.sin(t * theta) * q1) / np.sin(theta)
    return quat2mat(q / np.linalg.norm(q))


def min_jerk(t: np.ndarray | float) -> np.ndarray | float:
    """Minimum-jerk profile 0 -> 1 for t in [0, 1] (clipped), the shape of human reaching."""
    t = np.clip(t, 0.0, 1.0)
    return 10 * t**3 - 15 * t**4 + 6 * t**5


def look_at(eye: np.ndarray, target: np.ndarray, roll: float = 0.0) -> np.ndarray:
    """(3, 3) OpenCV camera axes (columns x right, y down, z forward) looking from ``eye`` at ``target``."""
    f = np.asarray(target, float) - np.asarray(eye, float)
    f /= np.linalg.norm(f)
    right = np.cross(f, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(f, right)
    r = np.stack([right, down, f], axis=1)
    return r @ axis_angle([0.0, 0.0, 1.0], roll) if roll else r
