"""Pinhole cameras: intrinsics, extrinsics (hand-eye calibration), pixel + depth <-> 3-D point in the robot frame.

Conventions (those of OpenCV and of RealSense depth images):

* camera frame: x right, y down, z forward along the optical axis; depth d is the z coordinate;
* pixel coordinates (x, y) are continuous, (0, 0) the top-left corner of the top-left pixel, so the
  centre of pixel (col, row) is (col + 0.5, row + 0.5); normalised pixels are (u, v) = (x / W, y / H);
* extrinsics are the pose of the camera in the robot base frame, ``T_base_cam`` (4x4): a point
  ``X_cam`` maps to ``X_base = R @ X_cam + t`` (what a hand-eye calibration returns).

All functions are batched over leading dimensions and accept numpy arrays (float64 inside).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swim.errors import SwimError


class CameraError(SwimError, ValueError):
    """Invalid camera parameters or points behind the camera."""


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels for an image of ``width`` x ``height``."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        if not (self.fx > 0 and self.fy > 0):
            raise CameraError(f"Intrinsics: focal lengths must be positive, got fx={self.fx}, fy={self.fy}")
        if not (self.width > 0 and self.height > 0):
            raise CameraError(f"Intrinsics: image size must be positive, got {self.width}x{self.height}")

    @classmethod
    def from_fovy(cls, fovy_deg: float, width: int, height: int) -> "Intrinsics":
        """Square pixels with vertical field of view ``fovy_deg`` and the principal point at the centre."""
        f = 0.5 * height / np.tan(np.deg2rad(fovy_deg) / 2.0)
        return cls(float(f), float(f), width / 2.0, height / 2.0, int(width), int(height))

    @property
    def matrix(self) -> np.ndarray:
        """(3, 3) K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def to_array(self) -> np.ndarray:
        """(6,) float64 [fx, fy, cx, cy, width, height], the on-disk form."""
        return np.array([self.fx, self.fy, self.cx, self.cy, self.width, self.height], dtype=np.float64)

    @classmethod
    def from_array(cls, a: np.ndarray) -> "Intrinsics":
        try:
            a = np.asarray(a, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise CameraError(f"intrinsics array is not numeric ({exc})") from None
        if a.shape != (6,):
            raise CameraError(f"intrinsics array has shape {a.shape}, expected (6,) [fx, fy, cx, cy, width, height]")
        if not np.all(np.isfinite(a)) or a[4] < 1 or a[5] < 1:
            raise CameraError(f"intrinsics {a.tolist()}: need finite values and an image size of at least 1x1")
        return cls(float(a[0]), float(a[1]), float(a[2]), float(a[3]), int(a[4]), int(a[5]))

    def scaled(self, width: int, height: int) -> "Intrinsics":
        """The same camera seen at another resolution."""
        sx, sy = width / self.width, height / self.height
        return Intrinsics(self.fx * sx, self.fy * sy, self.cx * sx, self.cy * sy, width, height)


@dataclass(frozen=True)
class Extrinsics:
    """Camera pose in the robot base frame: ``T_base_cam`` (4, 4)."""

    T_base_cam: np.ndarray

    def __post_init__(self) -> None:
        T = np.asarray(self.T_base_cam, dtype=np.float64)
        if T.shape != (4, 4):
            raise CameraError(f"Extrinsics: T_base_cam has shape {T.shape}, expected (4, 4)")
        R = T[:3, :3]
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-5) or not np.isclose(np.linalg.det(R), 1.0, atol=1e-5):
            raise CameraError("Extrinsics: the rotation part of T_base_cam is not a rotation matrix")
        if not np.allclose(T[3], [0, 0, 0, 1]):
            raise CameraError("Extrinsics: the last row of T_base_cam must be [0, 0, 0, 1]")
        object.__setattr__(self, "T_base_cam", T)

    @classmethod
    def from_rt(cls, R: np.ndarray, t: np.ndarray) -> "Extrinsics":
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = np.asarray(t).reshape(3)
        return cls(T)

    @property
    def rotation(self) -> np.ndarray:
        return self.T_base_cam[:3, :3]

    @property
    def translation(self) -> np.ndarray:
        return self.T_base_cam[:3, 3]

    @property
    def T_cam_base(self) -> np.ndarray:
        """The inverse transform (base -> camera)."""
        R, t = self.rotation, self.translation
        T = np.eye(4)
        T[:3, :3] = R.T
        T[:3, 3] = -R.T @ t
        return T


def normalize_pixels(xy: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Continuous pixel coordinates (..., 2) -> normalised (u, v) in 0..1."""
    xy = np.asarray(xy, dtype=np.float64)
    return xy / np.array([intr.width, intr.height], dtype=np.float64)


def denormalize_pixels(uv: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Normalised (u, v) (..., 2) -> continuous pixel coordinates."""
    uv = np.asarray(uv, dtype=np.float64)
    return uv * np.array([intr.width, intr.height], dtype=np.float64)


def pixel_index(uv: np.ndarray, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Integer (row, col) of the pixel that contains normalised ``uv`` (..., 2), clipped to the image."""
    xy = denormalize_pixels(uv, intr)
    col = np.clip(np.floor(xy[..., 0]).astype(np.int64), 0, intr.width - 1)
    row = np.clip(np.floor(xy[..., 1]).astype(np.int64), 0, intr.height - 1)
    return row, col


def deproject(uv: np.ndarray, depth: np.ndarray, intr: Intrinsics, extr: Extrinsics | None = None) -> np.ndarray:
    """Normalised pixels (..., 2) and depths (...,) -> 3-D points (..., 3) in the base frame (camera frame if no extrinsics)."""
    uv = np.asarray(uv, dtype=np.float64)
    depth = np.asarray(depth, dtype=np.float64)
    if uv.shape[-1] != 2:
        raise CameraError(f"deproject: pixels have shape {uv.shape}, expected (..., 2)")
    xy = denormalize_pixels(uv, intr)
    x = (xy[..., 0] - intr.cx) / intr.fx * depth
    y = (xy[..., 1] - intr.cy) / intr.fy * depth
    p_cam = np.stack([x, y, depth], axis=-1)
    if extr is None:
        return p_cam
    return p_cam @ extr.rotation.T + extr.translation


def project(points: np.ndarray, intr: Intrinsics, extr: Extrinsics | None = None) -> tuple[np.ndarray, np.ndarray]:
    """3-D points (..., 3) in the base frame -> (normalised pixels (..., 2), depths (...,)).

    Raises :class:`CameraError` for points on or behind the camera plane (depth <= 0).
    """
    points = np.asarray(points, dtype=np.float64)
    if points.shape[-1] != 3:
        raise CameraError(f"project: points have shape {points.shape}, expected (..., 3)")
    if extr is not None:
        T = extr.T_cam_base
        points = points @ T[:3, :3].T + T[:3, 3]
    depth = points[..., 2]
    if np.any(depth <= 0):
        raise CameraError(f"project: {int(np.sum(depth <= 0))} point(s) lie behind the camera (depth <= 0)")
    x = points[..., 0] / depth * intr.fx + intr.cx
    y = points[..., 1] / depth * intr.fy + intr.cy
    return normalize_pixels(np.stack([x, y], axis=-1), intr), depth


def in_image(uv: np.ndarray) -> np.ndarray:
    """(...,) bool: normalised pixels inside the image."""
    uv = np.asarray(uv)
    return np.all((uv >= 0.0) & (uv <= 1.0), axis=-1)
