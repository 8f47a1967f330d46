"""A human forearm and hand in MJCF: forearm capsules, a palm, five fingers of capsule phalanges, skin colour.

Hand frame (the root body ``hand``, placed through its free joint): origin at the palm centre,
x towards the fingers, z out of the palm (the side that grasps), y = z x x. A right hand has its thumb
on -y, a left hand on +y. Each finger has three hinge joints that curl it towards +z; the forearm hangs
from a ball joint at the wrist so that it can point back to the body whatever the palm does.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from swim.sim import mjcf
from swim.sim.mjcf import rounded

# (name, base x, base y for a right hand, phalanx lengths, radius)
_FINGERS = (
    ("index", 0.046, 0.026, (0.044, 0.026, 0.020), 0.0092),
    ("middle", 0.048, 0.008, (0.048, 0.029, 0.021), 0.0095),
    ("ring", 0.046, -0.010, (0.045, 0.027, 0.020), 0.0090),
    ("little", 0.042, -0.027, (0.035, 0.021, 0.018), 0.0080),
)
PALM_HALF = (0.047, 0.040, 0.0135)  # half sizes of the palm box (m)
# curl per joint as a fraction of the finger's closing scalar c in [0, 1]
_CURL = (1.45, 1.7, 1.2)
_THUMB_CURL = (0.9, 1.0, 0.9)
# hand geoms collide with the scene only (contype 1 / conaffinity 2; scene geoms are 2 / 1)
_COLLIDES = {"contype": 1, "conaffinity": 2, "condim": 1, "material": "skin"}

SKIN_TONES = (
    (0.96, 0.80, 0.69),
    (0.92, 0.72, 0.58),
    (0.85, 0.64, 0.50),
    (0.76, 0.55, 0.41),
    (0.63, 0.44, 0.32),
    (0.48, 0.33, 0.24),
    (0.36, 0.25, 0.18),
)


@dataclass(frozen=True)
class HandStyle:
    """Appearance of one person's hand."""

    side: str  # "right" or "left"
    skin: tuple[float, float, float]
    scale: float = 1.0
    sleeve: tuple[float, float, float] | None = None  # colour of a sleeve on the forearm, or bare

    @classmethod
    def sample(cls, rng: np.random.Generator, left_fraction: float) -> "HandStyle":
        base = np.array(SKIN_TONES[int(rng.integers(len(SKIN_TONES)))])
        skin = np.clip(base * rng.uniform(0.94, 1.06) + rng.normal(0, 0.015, 3), 0, 1)
        sleeve = tuple(float(c) for c in rng.uniform(0.1, 0.8, 3)) if rng.random() < 0.5 else None
        side = "left" if rng.random() < left_fraction else "right"
        return cls(side, tuple(float(c) for c in skin), float(rng.uniform(0.92, 1.08)), sleeve)


def finger_names() -> list[str]:
    return [f[0] for f in _FINGERS] + ["thumb"]


def finger_joints(finger: str) -> list[str]:
    """Joint names of one finger, proximal first."""
    return [f"hand_{finger}_j{i}" for i in range(3)]


def curl_angles(finger: str, c: float) -> np.ndarray:
    """(3,) joint angles (rad) of ``finger`` at closing scalar ``c`` (0 open, 1 fully closed)."""
    return np.asarray(_THUMB_CURL if finger == "thumb" else _CURL) * float(c)


def add_hand(asset: ET.Element, worldbody: ET.Element, style: HandStyle) -> None:
    """The hand's materials into ``asset`` and the hand with its forearm into ``worldbody``; geoms are named
    ``hand_*`` (palm and fingers) and ``arm_*``.

    Numbers are rounded as the hand has always been written (0.1 mm, the fingers 0.01 mm), so that its models
    stay bit-identical.
    """
    s = style.scale
    mirror = -1.0 if style.side == "left" else 1.0
    mjcf.material(asset, "skin", rgba=rounded((*style.skin, 1), 4), specular=0.15, shininess=0.25)
    if style.sleeve:
        mjcf.material(asset, "sleeve", rgba=rounded((*style.sleeve, 1), 4), specular=0.05, shininess=None)
    px, py, pz = (v * s for v in PALM_HALF)
    hand = mjcf.body(worldbody, "hand", pos=(0, 0, -3))
    mjcf.freejoint(hand, "hand_root")
    mjcf.ellipsoid(hand, "hand_palm", rounded((px * 1.08, py * 1.1, pz * 1.25), 4), mass=0.3, **_COLLIDES)
    # knuckle ridge and heel round the box off so that it reads as a palm: capsules across it at x, from -y to y
    for part, x, y, radius in (("knuckles", px * 0.95, py * 0.95, pz * 1.05), ("heel", -px * 0.9, py * 0.8, pz * 1.1)):
        mjcf.capsule(hand, f"hand_{part}", rounded(radius, 4), fromto=rounded((x, -y, 0, x, y, 0), 4), **_COLLIDES)
    for name, bx, by, lengths, radius in _FINGERS:
        _finger(hand, name, (bx * s, mirror * by * s, 0.0), (1.0, 0.0, 0.0), [l * s for l in lengths], radius * s, mirror)
    # thumb: from the side of the palm near the wrist, pointing forward, sideways and towards the palm side
    tdir = np.array([0.70, -0.62 * mirror, 0.25])
    _finger(hand, "thumb", (-0.012 * s, -mirror * 0.038 * s, 0.004 * s), tuple(tdir / np.linalg.norm(tdir)),
            [0.036 * s, 0.030 * s, 0.024 * s], 0.0105 * s, mirror)
    arm = mjcf.body(hand, "arm", pos=rounded((-px, 0, 0), 4))
    mjcf.ball(arm, "hand_wrist")
    sleeve = "sleeve" if style.sleeve else "skin"
    arm_parts = (  # name, from and to along -x, radius, material
        ("wrist", 0.0, 0.12, 0.025, "skin"),
        ("fore", 0.10, 0.30, 0.032, sleeve),
        ("upper", 0.30, 0.80, 0.036, sleeve),
    )
    for part, start, stop, radius, mat in arm_parts:
        mjcf.capsule(arm, f"arm_{part}", rounded(radius * s, 4), fromto=rounded((-start * s, 0, 0, -stop * s, 0, 0), 4),
                     contype=0, conaffinity=0, material=mat)


def _finger(parent: ET.Element, name: str, base: tuple[float, float, float], direction: tuple[float, float, float],
            lengths: list[float], radius: float, mirror: float) -> None:
    """A chain of three phalanx bodies under ``parent``, each a capsule on a hinge that curls it towards the palm."""
    d = np.asarray(direction, dtype=float)
    # local frame of the finger: x along the finger, curl axis chosen so that positive angles bend towards +z (palm side)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, d)
    axis = -axis / np.linalg.norm(axis) if np.linalg.norm(axis) > 1e-6 else np.array([0.0, -1.0, 0.0])
    if name == "thumb":
        # the thumb curls across the palm, about an axis between the palm normal and the finger direction
        axis = np.cross(d, np.array([0.0, mirror * 1.0, 0.0]))
        axis = axis / np.linalg.norm(axis)
    pos = np.asarray(base, dtype=float)
    for i, length in enumerate(lengths):
        r = radius * (1.0 - 0.08 * i)
        tip = d * length
        rel = pos if i == 0 else d * lengths[i - 1]
        parent = mjcf.body(parent, f"hand_{name}_{i}", pos=rounded(rel, 5))
        mjcf.hinge(parent, f"hand_{name}_j{i}", axis=rounded(axis, 5), range_=(-0.1, 2.0))
        mjcf.capsule(parent, f"hand_{name}_g{i}", rounded(r, 5), fromto=rounded((0, 0, 0, *tip), 5), **_COLLIDES)
