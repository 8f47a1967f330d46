"""Small helpers that build MJCF (MuJoCo XML) from primitives with :mod:`xml.etree.ElementTree`.

Nothing here reads or downloads asset files: scenes are boxes, capsules, cylinders, spheres, ellipsoids,
planes and inline meshes with rgba or procedural-texture materials. Numbers and tuples become
space-separated attribute strings (:func:`fmt`; :func:`rounded` and :func:`full_precision` where a scene
must keep its numbers' exact text); ``None`` attributes are left out. A scene is assembled in an
:class:`MJCFScene` whose sections (``worldbody``, ``asset``, ``actuator``, ``equality``, ``contact``,
``default``) robots and tasks add to; :meth:`MJCFScene.to_xml` returns the string for
``mujoco.MjModel.from_xml_string``.

Example::

    scene = MJCFScene("demo")
    table = body(scene.worldbody, "table", pos=(0.5, 0, 0.4))
    box(table, "top", size=(0.3, 0.4, 0.02), rgba=(0.6, 0.4, 0.2, 1))
    door = body(table, "door", pos=(0, 0, 0.2))
    hinge(door, "door_hinge", axis=(0, 0, 1), range=(0, 1.6))
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import Any, Sequence, overload

import numpy as np

Vec = Sequence[float] | np.ndarray


def fmt(value: Any) -> str:
    """An attribute value as MJCF text: numbers with 6 significant digits, sequences space-separated."""
    if isinstance(value, str):
        return value
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.6g}"
    return " ".join(fmt(v) for v in np.asarray(value).reshape(-1).tolist())


@overload
def rounded(value: float, decimals: int) -> float: ...
@overload
def rounded(value: Vec, decimals: int) -> list[float]: ...
def rounded(value: float | Vec, decimals: int) -> float | list[float]:
    """``value`` (a number, or a flat list of a sequence's numbers) rounded to ``decimals`` places.

    :func:`fmt` then writes it on that fixed grid (the text ``f"{v:.4f}"`` gives, for |v| < 100 at 4 places)
    instead of at 6 significant digits.
    """
    if np.ndim(value) == 0:
        return round(float(value), decimals)
    return [round(v, decimals) for v in np.asarray(value, dtype=np.float64).reshape(-1).tolist()]


def full_precision(value: float | Vec) -> str:
    """``value`` as MJCF text with every digit kept (shortest round trip), where :func:`fmt` would round."""
    return " ".join(repr(float(v)) for v in np.asarray(value, dtype=np.float64).reshape(-1).tolist())


def element(parent: ET.Element | None, tag: str, **attrs: Any) -> ET.Element:
    """A child element of ``parent`` (or a root when None) with formatted attributes (None skipped).

    Python keywords can be passed with a trailing underscore (``class_="x"``).
    """
    clean = {k.rstrip("_"): fmt(v) for k, v in attrs.items() if v is not None}
    return ET.Element(tag, clean) if parent is None else ET.SubElement(parent, tag, clean)


def euler_quat(roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0) -> np.ndarray:
    """(4,) MuJoCo quaternion (w, x, y, z) of extrinsic x-y-z rotations (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


def axis_angle_quat(axis: Vec, angle: float) -> np.ndarray:
    """(4,) quaternion (w, x, y, z) of a rotation by ``angle`` about ``axis``."""
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])


def body(parent: ET.Element, name: str, pos: Vec = (0, 0, 0), quat: Vec | None = None, **attrs: Any) -> ET.Element:
    """A ``<body>`` (a rigid frame) under ``parent``."""
    return element(parent, "body", name=name, pos=pos, quat=quat, **attrs)


def geom(parent: ET.Element, name: str | None, type_: str, size: Vec | None = None, **attrs: Any) -> ET.Element:
    """A ``<geom>`` of any type; ``rgba``, ``material``, ``pos``, ``quat``, ``fromto``, ``mass``... pass through.

    ``size`` may be left out where the geom takes it from elsewhere (a ``mesh`` geom from its mesh).
    """
    return element(parent, "geom", name=name, type=type_, size=size, **attrs)


def box(parent: ET.Element, name: str | None, size: Vec, **attrs: Any) -> ET.Element:
    """A box of half-sizes ``size`` (3,)."""
    return geom(parent, name, "box", size, **attrs)


def capsule(parent: ET.Element, name: str | None, radius: float, fromto: Vec | None = None, half_length: float | None = None, **attrs: Any) -> ET.Element:
    """A capsule given by its end points ``fromto`` (6,) or by ``half_length`` along the local z axis."""
    size = (radius,) if fromto is not None else (radius, half_length)
    return geom(parent, name, "capsule", size, fromto=fromto, **attrs)


def cylinder(parent: ET.Element, name: str | None, radius: float, half_length: float | None = None, fromto: Vec | None = None, **attrs: Any) -> ET.Element:
    """A cylinder given by its end points ``fromto`` (6,) or by ``half_length`` along the local z axis."""
    size = (radius,) if fromto is not None else (radius, half_length)
    return geom(parent, name, "cylinder", size, fromto=fromto, **attrs)


def sphere(parent: ET.Element, name: str | None, radius: float, **attrs: Any) -> ET.Element:
    return geom(parent, name, "sphere", (radius,), **attrs)


def ellipsoid(parent: ET.Element, name: str | None, radii: Vec, **attrs: Any) -> ET.Element:
    """An ellipsoid of semi-axes ``radii`` (3,) along the local x, y, z."""
    return geom(parent, name, "ellipsoid", radii, **attrs)


def hinge(parent: ET.Element, name: str, axis: Vec = (0, 0, 1), range_: Vec | None = None, **attrs: Any) -> ET.Element:
    """A hinge joint (rad) about ``axis`` through the body origin (or ``pos``)."""
    limited = None if range_ is None else True
    return element(parent, "joint", name=name, type="hinge", axis=axis, range=range_, limited=limited, **attrs)


def slide(parent: ET.Element, name: str, axis: Vec = (1, 0, 0), range_: Vec | None = None, **attrs: Any) -> ET.Element:
    """A prismatic joint (m) along ``axis``."""
    limited = None if range_ is None else True
    return element(parent, "joint", name=name, type="slide", axis=axis, range=range_, limited=limited, **attrs)


def ball(parent: ET.Element, name: str, **attrs: Any) -> ET.Element:
    """A 3-DoF ball joint (any rotation about the body origin, or ``pos``)."""
    return element(parent, "joint", name=name, type="ball", **attrs)


def freejoint(parent: ET.Element, name: str) -> ET.Element:
    """A 6-DoF free joint (a loose object)."""
    return element(parent, "freejoint", name=name)


def site(parent: ET.Element, name: str, pos: Vec = (0, 0, 0), **attrs: Any) -> ET.Element:
    """A ``<site>``: a named frame (end effectors, grasp points); invisible unless ``rgba`` is given."""
    attrs.setdefault("rgba", (0, 0, 0, 0))
    attrs.setdefault("size", (0.005,))
    return element(parent, "site", name=name, pos=pos, **attrs)


def camera(parent: ET.Element, name: str, pos: Vec, xyaxes: Vec | None = None, quat: Vec | None = None, fovy: float = 60.0) -> ET.Element:
    """A fixed camera. MuJoCo cameras look down their local -z with +y up (see :mod:`swim.sim.world`)."""
    return element(parent, "camera", name=name, pos=pos, xyaxes=xyaxes, quat=quat, fovy=fovy, mode="fixed")


def look_at_xyaxes(eye: Vec, target: Vec, up: Vec = (0, 0, 1)) -> np.ndarray:
    """(6,) MJCF ``xyaxes`` of a camera at ``eye`` looking at ``target`` (x right, y up in the image)."""
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    forward = target - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    cam_up = np.cross(right, forward)
    return np.concatenate([right, cam_up])


def material(asset: ET.Element, name: str, rgba: Vec | None = None, specular: float = 0.2, shininess: float | None = 0.2,
             **attrs: Any) -> ET.Element:
    """A ``<material>`` of colour ``rgba`` or of a ``texture`` (``texrepeat``, ``texuniform``... pass through).

    ``rgba`` or ``shininess`` None keeps MuJoCo's default (white, 0.5).
    """
    return element(asset, "material", name=name, rgba=rgba, specular=specular, shininess=shininess, **attrs)


def texture(asset: ET.Element, name: str, builtin: str, rgb1: Vec, rgb2: Vec | None = None, width: int = 64, height: int = 64,
            type_: str = "2d", **attrs: Any) -> ET.Element:
    """A procedural ``<texture>`` (``builtin``: checker, gradient or flat) of ``width`` x ``height`` texels.

    Marks pass through: ``mark`` (edge, cross, random), ``markrgb``, ``random`` (the fraction of marked texels).
    """
    return element(asset, "texture", name=name, type=type_, builtin=builtin, width=width, height=height, rgb1=rgb1, rgb2=rgb2,
                   **attrs)


def mesh(asset: ET.Element, name: str, vertex: Vec, face: Sequence[int], **attrs: Any) -> ET.Element:
    """An inline ``<mesh>`` of ``vertex`` (3 numbers a vertex) and ``face`` (3 vertex indices a triangle).

    ``texcoord`` (2 numbers a vertex), ``inertia``... pass through.
    """
    return element(asset, "mesh", name=name, vertex=vertex, face=face, **attrs)


def light(parent: ET.Element, name: str, pos: Vec, dir_: Vec = (0, 0, -1), diffuse: Vec = (0.7, 0.7, 0.7), directional: bool = False,
          **attrs: Any) -> ET.Element:
    """A light without shadows; ``specular``, ``ambient``... pass through."""
    return element(parent, "light", name=name, pos=pos, dir=dir_, diffuse=diffuse, directional=directional, castshadow=False,
                   **attrs)


def position_actuator(actuator: ET.Element, name: str, joint: str, kp: float, ctrlrange: Vec, forcerange: Vec | None = None, kv: float | None = None) -> ET.Element:
    """A joint position servo (PD: force = kp (ctrl - q) - kv qdot), clamped to ``forcerange``."""
    return element(
        actuator,
        "position",
        name=name,
        joint=joint,
        kp=kp,
        kv=kv,
        ctrlrange=ctrlrange,
        ctrllimited=True,
        forcerange=forcerange,
        forcelimited=None if forcerange is None else True,
    )


def weld(equality: ET.Element, name: str, body1: str, body2: str, active: bool = False, torquescale: float = 1.0, solref: Vec = (0.01, 1.0)) -> ET.Element:
    """A weld constraint between two bodies, inactive by default (grasp attachments are switched at run time)."""
    return element(equality, "weld", name=name, body1=body1, body2=body2, active=active, torquescale=torquescale, solref=solref)


class MJCFScene:
    """An MJCF document under construction: sections robots and tasks append to.

    ``timestep`` (s) and the integrator are fixed here for every swim world (``implicitfast``: stable
    with stiff position servos at a 5 ms step, so each action needs few physics steps; pyramidal
    friction cones, the cheaper kind: grasps are held by welds, not by friction alone).
    """

    def __init__(self, name: str, timestep: float = 0.005, offscreen: int = 256) -> None:
        self.root = element(None, "mujoco", model=name)
        element(self.root, "compiler", angle="radian", autolimits=True)
        element(self.root, "option", timestep=timestep, integrator="implicitfast", cone="pyramidal")
        visual = element(self.root, "visual")
        element(visual, "global", offwidth=offscreen, offheight=offscreen)
        # no multisampling and coarse tessellation: software GL renders 64-128 px frames ~5x faster
        element(visual, "quality", shadowsize=0, offsamples=0, numslices=12, numstacks=6)
        element(visual, "headlight", ambient=(0.25, 0.25, 0.25), diffuse=(0.35, 0.35, 0.35), specular=(0.05, 0.05, 0.05))
        element(visual, "map", znear=0.01, zfar=20)
        self.default = element(self.root, "default")
        self.asset = element(self.root, "asset")
        self.worldbody = element(self.root, "worldbody")
        self.contact = element(self.root, "contact")
        self.equality = element(self.root, "equality")
        self.actuator = element(self.root, "actuator")

    def to_xml(self) -> str:
        """The document as a string (empty sections dropped)."""
        root = ET.fromstring(ET.tostring(self.root))
        for child in list(root):
            if child.tag in ("default", "asset", "contact", "equality", "actuator") and len(child) == 0:
                root.remove(child)
        ET.indent(root)
        return ET.tostring(root, encoding="unicode")
