"""The hybrid action a_t = [m_t, theta_t, u_t = (p_t, d_t), dy_t] of the paper (eq. 1), as one fixed vector.

Layout of the 9-d action vector (float32), the same for every robot and for human clips::

    index  name      meaning
    0      mode      m: 0 = affordance (pixel + depth), 1 = Cartesian end-effector delta
    1      roll      theta[0]: gripper roll (rad), from the robot's rotation set; in mode 1 ``grip``
    2      pitch     theta[1]: gripper pitch (rad); Franka only, 0 and unused for Stretch
    3      u         p[0]: pixel column, normalised to 0..1 (0 = left edge, 1 = right edge)
    4      v         p[1]: pixel row, normalised to 0..1 (0 = top edge, 1 = bottom edge)
    5      depth     d: depth (m) along the camera's optical axis at p
    6..8   dx dy dz  dy: end-effector translation (m) in the robot base frame

Mode 0 uses ``mode, roll, pitch, u, v, depth``; mode 1 uses ``mode, dx, dy, dz`` (the gripper keeps
its rotation) and a gripper command ``grip`` in index 1, the roll entry that mode 1 has no use for: 0 keeps the
gripper as it is, 1 grasps where the move ends, -1 releases (:data:`GRIP_VALUES`; the Cartesian agent, the
paper's MBRL, acts with mode 1 only and closes the gripper this way). Unused entries are zero in a canonical
action (:func:`canonicalize`), so that models see one vector per action; every mode-1 action of G's
collection keeps the gripper (grip 0). A mode-0 action is a *grasp* when the robot holds nothing and a *post-grasp
waypoint* (move what is held to the point) when it holds something; human clips give one grasp and
one or two waypoints, robot episodes 3-4 mode-0 actions then 6-10 mode-1 actions.

Every function works on batches: arrays of shape ``(..., 9)``; numpy arrays and torch tensors both
work for the slicing helpers, the samplers and validation use numpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from swim.errors import SwimError

DIM = 9
MODE = slice(0, 1)
ROTATION = slice(1, 3)
PIXEL = slice(3, 5)
DEPTH = slice(5, 6)
DELTA = slice(6, 9)
#: pixel and depth together, (u, v, d): what deprojects to a 3-D point (u = (p, d) in the paper's eq. 1)
PIXEL_DEPTH = slice(PIXEL.start, DEPTH.stop)
#: the columns of the scalar entries, for indexing that drops the last axis (``actions[..., MODE_COLUMN]``)
MODE_COLUMN = MODE.start
DEPTH_COLUMN = DEPTH.start
#: mode 1's gripper command (mode 0's roll entry): :data:`GRIP_KEEP`, :data:`GRIP_CLOSE` or :data:`GRIP_OPEN`
GRIP_COLUMN = ROTATION.start
GRIP_KEEP, GRIP_CLOSE, GRIP_OPEN = 0.0, 1.0, -1.0
GRIP_VALUES = (GRIP_OPEN, GRIP_KEEP, GRIP_CLOSE)

MODE_AFFORDANCE = 0
MODE_CARTESIAN = 1
MODES = (MODE_AFFORDANCE, MODE_CARTESIAN)

#: gripper rotations the paper samples from (rad), for every rotation axis a robot has
ROTATION_VALUES = (0.0, -math.pi / 4, -math.pi / 2)
#: std (m) of Cartesian deltas during data collection, dy ~ N(0, 0.05)
DELTA_STD = 0.05

NAMES = ("mode", "roll", "pitch", "u", "v", "depth", "dx", "dy", "dz")


class ActionError(SwimError, ValueError):
    """An invalid action; the message names the entry, the batch index and the fix."""


@dataclass(frozen=True)
class RobotActionSpec:
    """What part of the action vector a robot uses and the bounds it accepts."""

    name: str
    rotation_axes: tuple[str, ...]  # ("roll", "pitch") for the Franka, ("roll",) for the Stretch
    depth_range: tuple[float, float] = (0.05, 3.0)  # metres
    max_delta: float = 0.25  # metres per Cartesian action, per axis
    #: how far behind the visible surface a grasp read from a depth image aims (m): a parallel gripper closes
    #: around what it sees the front of, suction cups seal on the surface itself
    grasp_depth_offset: float = 0.0

    @property
    def rotation_mask(self) -> np.ndarray:
        """(2,) bool: which of (roll, pitch) this robot uses."""
        return np.array([axis in self.rotation_axes for axis in ("roll", "pitch")])


FRANKA = RobotActionSpec("franka", ("roll", "pitch"), grasp_depth_offset=0.01)
STRETCH = RobotActionSpec("stretch", ("roll",))
#: human clips: rotation is sampled at random as for the Franka (both axes), as the paper does
HUMAN = RobotActionSpec("human", ("roll", "pitch"))
SPECS = {spec.name: spec for spec in (FRANKA, STRETCH, HUMAN)}


def spec_for(robot: str) -> RobotActionSpec:
    try:
        return SPECS[robot]
    except KeyError:
        raise ActionError(f"unknown robot {robot!r}; known: {sorted(SPECS)}") from None


class HybridAction(NamedTuple):
    """Decoded actions, batched. Shapes: mode (...,), rotation (..., 2), pixel (..., 2), depth (...,), delta (..., 3)."""

    mode: Any
    rotation: Any
    pixel: Any
    depth: Any
    delta: Any


def encode(mode: Any, rotation: Any = 0.0, pixel: Any = 0.0, depth: Any = 0.0, delta: Any = 0.0) -> np.ndarray:
    """Build canonical action vectors (..., 9) from parts; scalars broadcast. Unused parts are zeroed."""
    mode = np.asarray(mode, dtype=np.float32)
    rotation = np.asarray(rotation, dtype=np.float32)
    pixel = np.asarray(pixel, dtype=np.float32)
    depth = np.asarray(depth, dtype=np.float32)
    delta = np.asarray(delta, dtype=np.float32)
    batch = np.broadcast_shapes(
        mode.shape,
        rotation.shape[:-1] if rotation.ndim else (),
        pixel.shape[:-1] if pixel.ndim else (),
        depth.shape,
        delta.shape[:-1] if delta.ndim else (),
    )
    out = np.zeros(batch + (DIM,), dtype=np.float32)
    out[..., MODE_COLUMN] = mode
    out[..., ROTATION] = rotation
    out[..., PIXEL] = pixel
    out[..., DEPTH_COLUMN] = depth
    out[..., DELTA] = delta
    return canonicalize(out)


def affordance(pixel: Any, depth: Any, rotation: Any = 0.0) -> np.ndarray:
    """Mode-0 actions (..., 9): move to the 3-D point under ``pixel`` at ``depth`` with ``rotation``."""
    return encode(MODE_AFFORDANCE, rotation=rotation, pixel=pixel, depth=depth)


def cartesian(delta: Any, grip: Any = GRIP_KEEP) -> np.ndarray:
    """Mode-1 actions (..., 9): translate the end effector by ``delta`` (..., 3) metres, then apply ``grip`` (...,)
    (:data:`GRIP_VALUES`: 0 keep, 1 grasp, -1 release)."""
    out = encode(MODE_CARTESIAN, delta=delta)
    out[..., GRIP_COLUMN] = np.asarray(grip, dtype=np.float32)
    return out


def decode(actions: Any) -> HybridAction:
    """Split (..., 9) actions into their parts (views for numpy and torch)."""
    if actions.shape[-1] != DIM:
        raise ActionError(f"actions have shape {tuple(actions.shape)}; the last dimension must be {DIM} ({', '.join(NAMES)})")
    return HybridAction(
        mode=actions[..., MODE_COLUMN],
        rotation=actions[..., ROTATION],
        pixel=actions[..., PIXEL],
        depth=actions[..., DEPTH_COLUMN],
        delta=actions[..., DELTA],
    )


def mode_columns(rotation_mask: Any = (True, True), grip: bool = True) -> np.ndarray:
    """(2, 9) bool: row m holds the entries an action of mode m uses (the mode entry included); ``rotation_mask``
    (2,) restricts the rotation axes of mode 0 to a robot's; ``grip`` False leaves mode 1's grip entry out (a planner
    that keeps the gripper)."""
    cols = np.zeros((2, DIM), dtype=bool)
    cols[:, MODE] = True
    cols[MODE_AFFORDANCE, ROTATION] = rotation_mask
    cols[MODE_AFFORDANCE, PIXEL_DEPTH] = True
    cols[MODE_CARTESIAN, DELTA] = True
    cols[MODE_CARTESIAN, GRIP_COLUMN] = grip
    return cols


def mode_mask(modes: Any, spec: RobotActionSpec | None = None) -> np.ndarray:
    """(..., 9) bool mask of the entries an action of each mode uses (``spec`` restricts rotation axes)."""
    modes = np.asarray(modes)
    m0, m1 = mode_columns(spec.rotation_mask if spec is not None else (True, True))
    return np.where((modes == MODE_AFFORDANCE)[..., None], m0, m1)


def canonicalize(actions: np.ndarray, spec: RobotActionSpec | None = None) -> np.ndarray:
    """Zero the entries each action's mode does not use (returns a new array)."""
    actions = np.asarray(actions, dtype=np.float32)
    modes = np.rint(actions[..., MODE_COLUMN])
    return np.where(mode_mask(modes, spec), actions, np.float32(0.0)).astype(np.float32)


def validate(actions: Any, spec: RobotActionSpec | None = None, *, name: str = "action") -> np.ndarray:
    """Check (..., 9) actions; return them as float32 numpy or raise :class:`ActionError`.

    Checks: the shape, finiteness of used entries, the mode is 0 or 1, pixels inside the image
    (0..1), depth positive (and inside ``spec.depth_range``), rotations from :data:`ROTATION_VALUES`
    on the robot's axes, grip commands from :data:`GRIP_VALUES`, deltas within ``spec.max_delta``.
    """
    try:
        arr = np.asarray(actions, dtype=np.float32)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ActionError(f"{name}: not an array of numbers ({exc})") from None
    if arr.ndim == 0 or arr.shape[-1] != DIM:
        raise ActionError(
            f"{name}: shape {arr.shape}, expected (..., {DIM}) laid out as [{', '.join(NAMES)}]; "
            "build actions with swim.actions.affordance(...) or swim.actions.cartesian(...)"
        )
    flat = arr.reshape(-1, DIM)

    def where(i: int) -> str:
        return f"{name}[{i}]" if flat.shape[0] > 1 else name

    def first(bad: np.ndarray) -> int | None:
        idx = np.flatnonzero(bad)
        return int(idx[0]) if idx.size else None

    # vectorised checks (proposal batches of thousands pass through here); the first offender is reported
    mode = flat[:, MODE_COLUMN]
    i = first(~np.isin(mode, MODES))
    if i is not None:
        raise ActionError(f"{where(i)}: mode = {mode[i]!r}; the mode must be 0 (affordance) or 1 (Cartesian)")
    used = mode_mask(mode, spec)
    i = first(np.any(used & ~np.isfinite(flat), axis=1))
    if i is not None:
        bad = [NAMES[j] for j in np.flatnonzero(used[i] & ~np.isfinite(flat[i]))]
        raise ActionError(f"{where(i)}: {', '.join(bad)} not finite ({flat[i][used[i]].tolist()}); NaN or inf in an action")
    aff = mode == MODE_AFFORDANCE
    uv = flat[:, PIXEL]
    i = first(aff & ~np.all((uv >= 0.0) & (uv <= 1.0), axis=1))
    if i is not None:
        u, v = uv[i]
        raise ActionError(f"{where(i)}: pixel (u, v) = ({u:.4f}, {v:.4f}) is off the image; normalised pixels lie in 0..1")
    lo, hi = spec.depth_range if spec is not None else (0.0, math.inf)
    depth = flat[:, DEPTH_COLUMN]
    i = first(aff & ~((depth > 0.0) & (depth >= lo) & (depth <= hi)))
    if i is not None:
        raise ActionError(f"{where(i)}: depth = {depth[i]:.4f} m outside ({lo}, {hi}) m")
    rot_used = spec.rotation_mask if spec is not None else np.ones(2, dtype=bool)
    allowed = np.asarray(ROTATION_VALUES, dtype=np.float32)
    off_set = np.min(np.abs(flat[:, ROTATION, None] - allowed), axis=-1) >= 1e-4  # (n, 2)
    bad_rot = aff[:, None] & off_set & rot_used
    i = first(np.any(bad_rot, axis=1))
    if i is not None:
        axis = int(np.flatnonzero(bad_rot[i])[0])
        raise ActionError(
            f"{where(i)}: {('roll', 'pitch')[axis]} = {flat[i, 1 + axis]:.4f} rad; rotations come from {{0, -pi/4, -pi/2}}"
        )
    grip = flat[:, GRIP_COLUMN]
    i = first(~aff & ~np.isin(grip, GRIP_VALUES))
    if i is not None:
        raise ActionError(f"{where(i)}: grip = {grip[i]:g}; a Cartesian action's grip is 0 (keep), 1 (grasp) or -1 (release)")
    if spec is not None:
        i = first(~aff & np.any(np.abs(flat[:, DELTA]) > spec.max_delta + 1e-6, axis=1))
        if i is not None:
            raise ActionError(
                f"{where(i)}: delta = {flat[i, DELTA].round(4).tolist()} m exceeds the {spec.name} limit of "
                f"{spec.max_delta} m per axis"
            )
    return arr


def sample_rotation(rng: np.random.Generator, n: int, spec: RobotActionSpec) -> np.ndarray:
    """(n, 2) rotations drawn uniformly from :data:`ROTATION_VALUES` on the robot's axes, 0 elsewhere."""
    rot = rng.choice(np.asarray(ROTATION_VALUES, dtype=np.float32), size=(n, 2))
    return (rot * spec.rotation_mask).astype(np.float32)


def sample_delta(rng: np.random.Generator, n: int, std: float = DELTA_STD, spec: RobotActionSpec | None = None) -> np.ndarray:
    """(n, 3) Cartesian deltas dy ~ N(0, std), clipped to the robot's per-axis limit."""
    delta = rng.normal(0.0, std, size=(n, 3)).astype(np.float32)
    if spec is not None:
        delta = np.clip(delta, -spec.max_delta, spec.max_delta)
    return delta


def sample_cartesian(rng: np.random.Generator, n: int, std: float = DELTA_STD, spec: RobotActionSpec | None = None) -> np.ndarray:
    """(n, 9) mode-1 actions with dy ~ N(0, std), the gripper kept."""
    return cartesian(sample_delta(rng, n, std, spec))


def sample_pixel(rng: np.random.Generator, n: int, box: tuple[float, float, float, float] = (0.0, 0.0, 1.0, 1.0)) -> np.ndarray:
    """(n, 2) normalised pixels uniform in ``box`` = (u0, v0, u1, v1) (the paper's "Pix" crop)."""
    u0, v0, u1, v1 = box
    if not (0.0 <= u0 < u1 <= 1.0 and 0.0 <= v0 < v1 <= 1.0):
        raise ActionError(f"pixel box {box}: expected 0 <= u0 < u1 <= 1 and 0 <= v0 < v1 <= 1")
    return np.stack([rng.uniform(u0, u1, n), rng.uniform(v0, v1, n)], axis=-1).astype(np.float32)
