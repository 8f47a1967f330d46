"""A human forearm and hand in MJCF: forearm capsules, a palm, five fingers of capsule phalanges, skin colour.

Hand frame (the root body ``hand``, placed through its free joint): origin at the palm centre,
x towards the fingers, z out of the palm (the side that grasps), y = z x x. A right hand has its thumb
on -y, a left hand on +y. Each finger has three hinge joints that curl it towards +z; the forearm hangs
from a ball joint at the wrist so that it can point back to the body whatever the palm does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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


def hand_mjcf(style: HandStyle) -> tuple[str, str]:
    """(asset xml, body xml) of the hand; geoms are named ``hand_*`` (palm and fingers) and ``arm_*``."""
    s = style.scale
    mirror = -1.0 if style.side == "left" else 1.0
    skin = " ".join(f"{c:.4f}" for c in style.skin)
    sleeve = " ".join(f"{c:.4f}" for c in style.sleeve) if style.sleeve else None
    asset = (
        f'<material name="skin" rgba="{skin} 1" specular="0.15" shininess="0.25"/>'
        + (f'<material name="sleeve" rgba="{sleeve} 1" specular="0.05"/>' if sleeve else "")
    )
    # hand geoms collide with the scene only (contype 1 / conaffinity 2; scene geoms are 2 / 1)
    col = 'contype="1" conaffinity="2" condim="1" material="skin"'
    px, py, pz = (v * s for v in PALM_HALF)
    parts = [
        '<body name="hand" pos="0 0 -3">',
        '<freejoint name="hand_root"/>',
        f'<geom name="hand_palm" type="ellipsoid" size="{px * 1.08:.4f} {py * 1.1:.4f} {pz * 1.25:.4f}" {col} mass="0.3"/>',
        # knuckle ridge and heel round the box off so that it reads as a palm
        f'<geom name="hand_knuckles" type="capsule" fromto="{px*0.95:.4f} {-py*0.95:.4f} 0 {px*0.95:.4f} {py*0.95:.4f} 0" size="{pz*1.05:.4f}" {col}/>',
        f'<geom name="hand_heel" type="capsule" fromto="{-px*0.9:.4f} {-py*0.8:.4f} 0 {-px*0.9:.4f} {py*0.8:.4f} 0" size="{pz*1.1:.4f}" {col}/>',
    ]
    for name, bx, by, lengths, radius in _FINGERS:
        parts.append(_finger(name, (bx * s, mirror * by * s, 0.0), (1.0, 0.0, 0.0), [l * s for l in lengths], radius * s, col, mirror))
    # thumb: from the side of the palm near the wrist, pointing forward, sideways and towards the palm side
    tdir = np.array([0.70, -0.62 * mirror, 0.25])
    parts.append(_finger("thumb", (-0.012 * s, -mirror * 0.038 * s, 0.004 * s), tuple(tdir / np.linalg.norm(tdir)),
                         [0.036 * s, 0.030 * s, 0.024 * s], 0.0105 * s, col, mirror))
    arm_mat = 'material="sleeve"' if sleeve else 'material="skin"'
    parts += [
        f'<body name="arm" pos="{-px:.4f} 0 0">',
        '<joint name="hand_wrist" type="ball"/>',
        f'<geom name="arm_wrist" type="capsule" fromto="0 0 0 {-0.12*s:.4f} 0 0" size="{0.025*s:.4f}" contype="0" conaffinity="0" material="skin"/>',
        f'<geom name="arm_fore" type="capsule" fromto="{-0.10*s:.4f} 0 0 {-0.30*s:.4f} 0 0" size="{0.032*s:.4f}" contype="0" conaffinity="0" {arm_mat}/>',
        f'<geom name="arm_upper" type="capsule" fromto="{-0.30*s:.4f} 0 0 {-0.80*s:.4f} 0 0" size="{0.036*s:.4f}" contype="0" conaffinity="0" {arm_mat}/>',
        "</body>",
        "</body>",
    ]
    return asset, "".join(parts)


def _finger(name: str, base: tuple[float, float, float], direction: tuple[float, float, float], lengths: list[float],
            radius: float, col: str, mirror: float) -> str:
    d = np.asarray(direction, dtype=float)
    # local frame of the finger: x along the finger, curl axis chosen so that positive angles bend towards +z (palm side)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, d)
    axis = -axis / np.linalg.norm(axis) if np.linalg.norm(axis) > 1e-6 else np.array([0.0, -1.0, 0.0])
    if name == "thumb":
        # the thumb curls across the palm, about an axis between the palm normal and the finger direction
        axis = np.cross(d, np.array([0.0, mirror * 1.0, 0.0]))
        axis = axis / np.linalg.norm(axis)
    out = []
    pos = np.asarray(base, dtype=float)
    for i, length in enumerate(lengths):
        r = radius * (1.0 - 0.08 * i)
        tip = d * length
        rel = pos if i == 0 else d * lengths[i - 1]
        out.append(
            f'<body name="hand_{name}_{i}" pos="{rel[0]:.5f} {rel[1]:.5f} {rel[2]:.5f}">'
            f'<joint name="hand_{name}_j{i}" type="hinge" axis="{axis[0]:.5f} {axis[1]:.5f} {axis[2]:.5f}" range="-0.1 2.0"/>'
            f'<geom name="hand_{name}_g{i}" type="capsule" fromto="0 0 0 {tip[0]:.5f} {tip[1]:.5f} {tip[2]:.5f}" size="{r:.5f}" {col}/>'
        )
    out.append("</body>" * len(lengths))
    return "".join(out)
