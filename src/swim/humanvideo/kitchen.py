"""Random MuJoCo kitchens: walls, floor, counters, cabinets with hinged doors and drawers, pots with lids,
free objects (cups, bottles, vegetables, knives), colours with speckle textures, and lights.

World frame: x to the person's right along the counter, y away from the person (the back wall is at +y),
z up. The person stands at y < 0 facing +y. Every object a hand can manipulate is a :class:`Manipulable`.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from swim.sim import mjcf
from swim.sim.mjcf import rounded

COUNTER_TOP = 0.90  # height of the worktop surface (m)
FRONT_Y = 0.05  # front face of the lower cabinet carcasses


@dataclass(frozen=True)
class Manipulable:
    """An object the hand can grasp, and how (all vectors in the object body's frame).

    ``kind``: ``door`` (hinge joint), ``drawer`` (slide joint), ``lid`` and ``free`` (free joint).
    The grasp target is a cylinder-like handle of radius ``radius`` centred at ``point`` with its long axis
    ``axis``; the hand comes in along ``approach`` (pointing into the object).
    """

    body: str
    noun: str
    kind: str
    joint: str
    point: tuple[float, float, float]
    axis: tuple[float, float, float]
    approach: tuple[float, float, float]
    radius: float
    travel: float  # how far the object can move: rad for doors, m for drawers


@dataclass
class Kitchen:
    document: ET.Element  # the <mujoco> element, without a hand (a Scene compiles a copy with one added)
    graspables: list[Manipulable]
    x_range: tuple[float, float]  # extent of the counter along x


def _metres(value: float | mjcf.Vec) -> float | list[float]:
    """Lengths on the 0.1 mm grid the kitchens have always been written on, so that their models stay bit-identical."""
    return rounded(value, 4)


def _colour(rgb: mjcf.Vec) -> list[float]:
    """Colour components clipped to [0, 1], at the 3 decimals kitchens are written with."""
    return rounded(np.clip(rgb, 0, 1), 3)


class _Builder:
    """A kitchen's MJCF document under construction, the graspables in it, and the random draws that shape it."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.document = mjcf.element(None, "mujoco", model="humanvideo_kitchen")
        mjcf.element(self.document, "compiler", angle="radian")
        mjcf.element(self.document, "option", gravity=(0, 0, 0))
        self.visual = mjcf.element(self.document, "visual")  # the head light's draws come last (see _lights)
        mjcf.element(self.visual, "quality", shadowsize=0, offsamples=0, numslices=14, numstacks=8, numquads=1)
        mjcf.element(self.visual, "map", znear=0.01)
        mjcf.element(mjcf.element(self.document, "default"), "geom", contype=2, conaffinity=1, condim=1)
        self.asset = mjcf.element(self.document, "asset")
        self.worldbody = mjcf.element(self.document, "worldbody")
        self.graspables: list[Manipulable] = []
        self.n_mat = 0
        self.front_face: str | None = None  # material of the textured quads on cupboard fronts

    def material(self, rgb: np.ndarray, speckle: float = 0.0, checker: np.ndarray | None = None, repeat: float = 1.0,
                 specular: float = 0.2) -> str:
        """A material of colour ``rgb``; ``speckle`` adds random colour variation, ``checker`` tiles two colours;
        ``repeat`` is texture periods per metre (a checker period holds two tiles)."""
        name = self._next_material()
        if checker is not None:
            mjcf.texture(self.asset, f"t{name}", "checker", _colour(rgb), _colour(checker), mark="edge",
                         markrgb=_colour(checker))
        elif speckle > 0:
            self._speckle(f"t{name}", rgb, speckle)
        else:
            mjcf.material(self.asset, name, rgba=_colour(np.append(rgb, 1.0)), specular=specular, shininess=None)
            return name
        mjcf.material(self.asset, name, texture=f"t{name}", texrepeat=mjcf.full_precision((repeat, repeat)),
                      texuniform=True, specular=specular, shininess=None)
        return name

    def skin_material(self, rgb: np.ndarray, speckle: float) -> str:
        """A speckled material for :meth:`face` quads (texture coordinates carry the scale, so not uniform)."""
        name = self._next_material()
        self._speckle(f"t{name}", rgb, speckle)
        mjcf.material(self.asset, name, texture=f"t{name}", specular=0.2, shininess=None)
        return name

    def _next_material(self) -> str:
        """A new material name (its texture, if it has one, is named t + that name)."""
        self.n_mat += 1
        return f"m{self.n_mat - 1}"

    def _speckle(self, name: str, rgb: np.ndarray, speckle: float) -> None:
        """A texture of colour ``rgb`` with random darker texels, more of them and darker with ``speckle``."""
        mjcf.texture(self.asset, name, "flat", _colour(rgb), mark="random", random=rounded(0.25 * speckle + 0.02, 3),
                     markrgb=_colour(rgb * (1 - 2 * speckle)))

    def face(self, parent: ET.Element, name: str, centre: Sequence[float], hx: float, hz: float, mat: str,
             per_metre: float = 2.0) -> None:
        """A textured quad in the x-z plane facing -y (a door or drawer front), as a mesh: MuJoCo allows planes
        only in static bodies and smears 2-D textures over box faces."""
        cx, cy, cz = centre
        vert = [(cx - hx, cy, cz - hz), (cx + hx, cy, cz - hz), (cx + hx, cy, cz + hz), (cx - hx, cy, cz + hz)]
        u, v = 2 * hx * per_metre, 2 * hz * per_metre
        mjcf.mesh(self.asset, f"{name}_quad", _metres(vert), (0, 1, 2, 0, 2, 3),
                  texcoord=rounded((0, 0, u, 0, u, v, 0, v), 3), inertia="shell")
        mjcf.geom(parent, name, "mesh", mesh=f"{name}_quad", material=mat, contype=0, conaffinity=0, mass=0.001)

    def color(self, lo: float = 0.0, hi: float = 1.0) -> np.ndarray:
        return self.rng.uniform(lo, hi, 3)


def _box(parent: ET.Element, name: str, pos: Sequence[float], size: Sequence[float], mat: str) -> None:
    mjcf.box(parent, name, _metres(size), pos=_metres(pos), material=mat)


def _plane(parent: ET.Element, name: str, pos: Sequence[float], half: Sequence[float], euler: Sequence[float],
           mat: str) -> None:
    """A finite textured rectangle (normal along its local +z), for walls and worktop surfaces; not collidable."""
    mjcf.geom(parent, name, "plane", _metres((half[0], half[1], 0.5)), pos=_metres(pos), euler=euler, material=mat,
              contype=0, conaffinity=0)


def _bar(parent: ET.Element, name: str, centre: Sequence[float], axis: Sequence[float], length: float, radius: float,
         standoff_dir: Sequence[float], standoff: float, mat: str) -> None:
    """A bar handle (capsule) with two posts back to the surface it stands off."""
    c = np.asarray(centre, float)
    a = np.asarray(axis, float)
    s = np.asarray(standoff_dir, float)
    p0, p1 = c - a * length / 2, c + a * length / 2
    mjcf.capsule(parent, name, _metres(radius), fromto=_metres(np.concatenate([p0, p1])), material=mat)
    for k, end in enumerate((p0 + a * radius, p1 - a * radius)):
        post = np.concatenate([end, end + s * standoff])
        mjcf.capsule(parent, f"{name}_post{k}", _metres(radius * 0.7), fromto=_metres(post), material=mat)


def sample_kitchen(rng: np.random.Generator) -> Kitchen:
    """A random kitchen: a run of lower cabinets under a worktop, maybe wall cabinets, and items on the worktop."""
    b = _Builder(rng)
    wall = b.material(b.color(0.55, 0.95), speckle=0.06, repeat=2)
    floor = b.material(b.color(0.2, 0.8), checker=b.color(0.2, 0.8), repeat=float(rng.uniform(1.2, 2.5)))
    splash = b.material(b.color(0.5, 1.0), checker=b.color(0.4, 1.0), repeat=float(rng.uniform(3.0, 7.0)), specular=0.4)
    carcass_rgb = b.color(0.15, 0.95) if rng.random() < 0.5 else np.array([0.62, 0.45, 0.28]) * rng.uniform(0.6, 1.3)
    front = b.material(carcass_rgb)
    b.front_face = b.skin_material(carcass_rgb, float(rng.uniform(0.04, 0.12)))  # speckle on door and drawer fronts
    carcass = b.material(carcass_rgb * 0.85, speckle=0.05)
    top_rgb = b.color(0.1, 0.95)
    top = b.material(top_rgb, speckle=0.15, repeat=3, specular=0.4)
    top_edge = b.material(top_rgb * 0.9, specular=0.4)
    metal = b.material(np.full(3, rng.uniform(0.25, 0.85)) * np.array([1.0, rng.uniform(0.9, 1.0), rng.uniform(0.7, 1.0)]),
                       specular=0.8)
    n_units = int(rng.integers(4, 7))
    widths = rng.uniform(0.40, 0.60, n_units)
    x0 = -float(widths.sum()) / 2 + rng.uniform(-0.3, 0.3)
    x1 = x0 + float(widths.sum())
    depth = 0.60
    wb = b.worldbody
    mjcf.geom(wb, "floor", "plane", (6, 6, 1.0), material=floor)
    # large flat surfaces are planes: MuJoCo stretches 2-D textures across big box faces
    _plane(wb, "wall_back", (0, depth + 0.05, 1.4), (4, 1.4), (1.5708, 0, 0), wall)
    _plane(wb, "wall_left", (x0 - 0.35, -0.5, 1.4), (1.2, 1.4), (0, 1.5708, 0), wall)
    _plane(wb, "splash", (0.5 * (x0 + x1), depth + 0.045, 1.17), (0.5 * (x1 - x0) + 0.02, 0.27), (1.5708, 0, 0), splash)
    _box(wb, "carcass", (0.5 * (x0 + x1), FRONT_Y + depth / 2, 0.48), (0.5 * (x1 - x0), depth / 2, 0.38), carcass)
    _box(wb, "plinth", (0.5 * (x0 + x1), FRONT_Y + 0.06 + depth / 2, 0.05), (0.5 * (x1 - x0), depth / 2 - 0.05, 0.05), carcass)
    _box(wb, "worktop", (0.5 * (x0 + x1), FRONT_Y - 0.03 + (depth + 0.04) / 2, COUNTER_TOP - 0.02),
         (0.5 * (x1 - x0) + 0.02, (depth + 0.04) / 2, 0.02), top_edge)
    _plane(wb, "worktop_surface", (0.5 * (x0 + x1), FRONT_Y - 0.03 + (depth + 0.04) / 2, COUNTER_TOP + 0.0005),
           (0.5 * (x1 - x0) + 0.02, (depth + 0.04) / 2), (0, 0, 0), top)
    if rng.random() < 0.5:  # a window: a bright pane in the wall above the worktop
        glass = b.material(np.array([0.85, 0.92, 1.0]) * rng.uniform(0.8, 1.0))
        wx = rng.uniform(x0 + 0.4, x1 - 0.4)
        _box(wb, "window", (wx, depth + 0.04, 1.75), (rng.uniform(0.3, 0.5), 0.01, 0.3), glass)
    x = x0
    for i, w in enumerate(widths):
        kind = rng.choice(["door", "door", "drawers", "drawer_door"])
        _lower_unit(b, f"u{i}", kind, x, w, front, metal)
        x += w
    if rng.random() < 0.6:
        _wall_cabinets(b, x0, x1, front, carcass, metal)
    right = x1
    if rng.random() < 0.4:  # a tall fridge at the end of the run
        right = _fridge(b, x1, metal)
    _worktop_items(b, x0, x1, metal)
    _plane(wb, "wall_right", (right + 0.35, -0.5, 1.4), (1.2, 1.4), (0, -1.5708, 0), wall)
    _lights(b, x0, x1)
    mjcf.camera(wb, "head", pos=(0, -0.6, 1.6), fovy=60)
    return Kitchen(b.document, b.graspables, (x0, x1))


def _lights(b: _Builder, x0: float, x1: float) -> None:
    """One to three directional lights above the counter, and the head light, of random brightness and warmth."""
    rng = b.rng
    for k in range(int(rng.integers(1, 4))):
        d = rng.uniform(0.25, 0.6)
        colour = np.clip(d * np.array([1.0, rng.uniform(0.85, 1.0), rng.uniform(0.7, 1.0)]), 0, 1)
        pos = (rng.uniform(x0, x1), rng.uniform(-1.2, 0.3), rng.uniform(2.0, 2.6))
        direction = (rng.uniform(-0.5, 0.5), rng.uniform(0.2, 0.9))
        mjcf.light(b.worldbody, f"light{k}", rounded(pos, 3), dir_=rounded((*direction, -1), 3),
                   diffuse=rounded(colour, 4), directional=True, specular=(0.1, 0.1, 0.1))
    ambient, head = rng.uniform(0.15, 0.35), rng.uniform(0.2, 0.45)
    mjcf.element(b.visual, "headlight", ambient=rounded((ambient,) * 3, 3), diffuse=rounded((head,) * 3, 3),
                 specular=(0, 0, 0))


def _lower_unit(b: _Builder, name: str, kind: str, x: float, w: float, front: str, metal: str) -> None:
    rng = b.rng
    z_lo, z_hi = 0.11, COUNTER_TOP - 0.045
    if kind == "door":
        _door(b, name, x, w, z_lo, z_hi, front, metal, handle_high=True)
    elif kind == "drawers":
        n = int(rng.integers(2, 4))
        edges = np.linspace(z_lo, z_hi, n + 1)
        for k in range(n):
            _drawer(b, f"{name}d{k}", x, w, edges[k], edges[k + 1], front, metal)
    else:  # a drawer on top of a door
        split = z_hi - rng.uniform(0.16, 0.22)
        _drawer(b, f"{name}d0", x, w, split, z_hi, front, metal)
        _door(b, name, x, w, z_lo, split, front, metal, handle_high=True)


def _door(b: _Builder, name: str, x: float, w: float, z_lo: float, z_hi: float, front: str, metal: str,
          handle_high: bool, y_face: float = FRONT_Y, noun: str = "cupboard", handle_z: float | None = None,
          length: float | None = None, travel: tuple[float, float] = (0.7, 1.4)) -> None:
    """A hinged door in the plane y = y_face spanning [x, x + w] x [z_lo, z_hi], opening towards -y."""
    rng = b.rng
    hinge_left = bool(rng.random() < 0.5)
    t = 0.018
    hx = x + 0.003 if hinge_left else x + w - 0.003
    sign = 1.0 if hinge_left else -1.0  # +x points from the hinge to the free edge when hinge_left
    zc = 0.5 * (z_lo + z_hi)
    half_w = 0.5 * w - 0.006
    r = rng.uniform(0.006, 0.011)
    standoff = rng.uniform(0.035, 0.05)
    length = length or min(rng.uniform(0.10, 0.16), 0.8 * (z_hi - z_lo))
    hz = (z_hi - z_lo) / 2 - length / 2 - 0.04
    hz = hz if handle_high else -hz
    if handle_z is not None:
        hz = handle_z - zc
    # handle: vertical bar near the free edge, in the door body's frame (origin on the hinge axis)
    hpos = (sign * (2 * half_w - 0.045), -t - standoff, hz)
    body = f"{name}_door"
    door = mjcf.body(b.worldbody, body, pos=_metres((hx, y_face, zc)))
    mjcf.hinge(door, f"{body}_hinge", axis=(0, 0, -1) if hinge_left else (0, 0, 1), range_=(0, 2.0))
    _box(door, f"{body}_panel", (sign * half_w, -t / 2, 0), (half_w, t / 2, (z_hi - z_lo) / 2 - 0.004), front)
    if b.front_face and noun == "cupboard":
        b.face(door, f"{body}_face", (sign * half_w, -t - 0.0008, 0), half_w - 0.002, (z_hi - z_lo) / 2 - 0.006, b.front_face)
    _bar(door, f"{body}_handle", hpos, (0, 0, 1), length, r, (0, 1, 0), standoff, metal)
    b.graspables.append(Manipulable(body, noun, "door", f"{body}_hinge", hpos, (0.0, 0.0, 1.0), (0.0, 1.0, 0.0), r,
                                  float(rng.uniform(*travel))))


def _fridge(b: _Builder, x: float, metal: str) -> float:
    """A tall fridge from ``x`` (its door opens like a cupboard's); returns its right edge."""
    rng = b.rng
    w, depth, top = rng.uniform(0.55, 0.7), 0.66, rng.uniform(1.7, 1.9)
    body = b.material(np.full(3, rng.uniform(0.75, 0.97)) if rng.random() < 0.7 else b.color(0.1, 0.9), specular=0.5)
    y_face = FRONT_Y - 0.04
    _box(b.worldbody, "fridge_box", (x + w / 2 + 0.01, y_face + depth / 2, top / 2), (w / 2, depth / 2, top / 2), body)
    _door(b, "fridge", x + 0.01, w, 0.04, top - 0.01, body, metal, handle_high=True, y_face=y_face, noun="fridge",
          handle_z=float(rng.uniform(1.0, 1.2)), length=float(rng.uniform(0.25, 0.4)), travel=(0.6, 1.0))
    return x + w + 0.02


def _drawer(b: _Builder, name: str, x: float, w: float, z_lo: float, z_hi: float, front: str, metal: str) -> None:
    rng = b.rng
    t = 0.018
    zc = 0.5 * (z_lo + z_hi)
    hh = 0.5 * (z_hi - z_lo) - 0.004
    r = rng.uniform(0.006, 0.011)
    standoff = rng.uniform(0.035, 0.05)
    length = min(rng.uniform(0.10, 0.2), 0.7 * w)
    hpos = (0.0, -t - standoff, min(0.3 * hh, hh - 0.03))
    body = f"{name}_drawer"
    inner = b.material(np.array([0.55, 0.45, 0.35]) * rng.uniform(0.7, 1.3), speckle=0.05, repeat=4)
    depth, side_h = 0.38, max(hh - 0.03, 0.03)
    drawer = mjcf.body(b.worldbody, body, pos=_metres((x + w / 2, FRONT_Y, zc)))
    mjcf.slide(drawer, f"{body}_slide", axis=(0, -1, 0), range_=(0, 0.45))
    _box(drawer, f"{body}_front", (0, -t / 2, 0), (w / 2 - 0.004, t / 2, hh), front)
    if b.front_face:
        b.face(drawer, f"{body}_face", (0, -t - 0.0008, 0), w / 2 - 0.006, hh - 0.002, b.front_face)
    _bar(drawer, f"{body}_handle", hpos, (1, 0, 0), length, r, (0, 1, 0), standoff, metal)
    _box(drawer, f"{body}_sidel", (-w / 2 + 0.03, depth / 2, -hh + side_h), (0.006, depth / 2, side_h), inner)
    _box(drawer, f"{body}_sider", (w / 2 - 0.03, depth / 2, -hh + side_h), (0.006, depth / 2, side_h), inner)
    _box(drawer, f"{body}_bottom", (0, depth / 2, -hh + 0.01), (w / 2 - 0.03, depth / 2, 0.006), inner)
    b.graspables.append(Manipulable(body, "drawer", "drawer", f"{body}_slide", hpos, (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), r,
                                  float(rng.uniform(0.15, 0.3))))


def _wall_cabinets(b: _Builder, x0: float, x1: float, front: str, carcass: str, metal: str) -> None:
    rng = b.rng
    z_lo, z_hi, y_face = 1.42, 2.1, 0.32
    _box(b.worldbody, "wall_cab", (0.5 * (x0 + x1), 0.5 * (y_face + 0.66), 0.5 * (z_lo + z_hi)),
         (0.5 * (x1 - x0), 0.5 * (0.66 - y_face), 0.5 * (z_hi - z_lo)), carcass)
    n = int(rng.integers(3, 6))
    edges = np.linspace(x0, x1, n + 1)
    for k in range(n):
        _door(b, f"w{k}", edges[k], edges[k + 1] - edges[k], z_lo + 0.005, z_hi - 0.005, front, metal, handle_high=False,
              y_face=y_face)


def _worktop_items(b: _Builder, x0: float, x1: float, metal: str) -> None:
    """Free objects and pots with lids at random non-overlapping places on the worktop."""
    rng = b.rng
    placed: list[tuple[float, float, float]] = []

    def place(radius: float) -> tuple[float, float] | None:
        for _ in range(40):
            px, py = rng.uniform(x0 + 0.12, x1 - 0.12), rng.uniform(FRONT_Y + 0.08, FRONT_Y + 0.45)
            if all((px - qx) ** 2 + (py - qy) ** 2 > (radius + qr + 0.04) ** 2 for qx, qy, qr in placed):
                placed.append((px, py, radius))
                return px, py
        return None

    if rng.random() < 0.6:  # a chopping board or a plate: flat decor
        spot = place(0.16)
        if spot:
            mat = b.material(np.array([0.7, 0.55, 0.35]) * rng.uniform(0.8, 1.2), speckle=0.1, repeat=6)
            size = (rng.uniform(0.12, 0.18), rng.uniform(0.09, 0.12), 0.008)
            yaw = rng.uniform(-0.5, 0.5)
            mjcf.box(b.worldbody, "board", rounded(size, 3), pos=rounded((*spot, COUNTER_TOP + 0.008), 3),
                     euler=rounded((0, 0, yaw), 3), material=mat)
    makers = [_cup, _bottle, _vegetable, _vegetable, _knife, _pot_with_lid]
    n_items = int(rng.integers(4, 8))
    for k in range(n_items):
        make = makers[int(rng.integers(len(makers)))]
        make(b, f"item{k}", place, metal)


def _yaw_quat(yaw: float) -> list[float]:
    return rounded((np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)), 5)


def _cup(b: _Builder, name: str, place, metal: str) -> None:
    rng = b.rng
    r, h = rng.uniform(0.035, 0.045), rng.uniform(0.08, 0.11)
    spot = place(r + 0.03)
    if spot is None:
        return
    mat = b.material(b.color(0.1, 1.0), speckle=0.03, repeat=12, specular=0.5)
    yaw = rng.uniform(-np.pi, np.pi)
    hy = r + 0.012
    cup = _free_body(b, name, (*spot, COUNTER_TOP + h / 2), _yaw_quat(yaw))
    mjcf.cylinder(cup, f"{name}_body", _metres(r), _metres(h / 2), material=mat)
    mjcf.capsule(cup, f"{name}_ear", 0.007, fromto=_metres((hy, 0, h * 0.25, hy, 0, -h * 0.25)), material=mat)
    for k, z in enumerate((h * 0.3, -h * 0.3)):  # the handle's two arms
        mjcf.capsule(cup, f"{name}_ear{k}", 0.006, fromto=_metres((r - 0.004, 0, z, hy, 0, z)), material=mat)
    _free_graspable(b, name, "cup", (0.0, 0.0, 0.0), r, yaw)


def _free_body(b: _Builder, name: str, pos: Sequence[float], quat: mjcf.Vec | None = None) -> ET.Element:
    """A loose object's body in the world (free joint ``<name>_free``), for its geoms to go into."""
    body = mjcf.body(b.worldbody, name, pos=_metres(pos), quat=quat)
    mjcf.freejoint(body, f"{name}_free")
    return body


def _free_graspable(b: _Builder, name: str, noun: str, point, radius: float, yaw: float, axis=(0.0, 0.0, 1.0),
                    from_above: bool = False) -> None:
    """Register a free object; side grasps come from the person's side (-y in the world), seen in the body frame."""
    if from_above:
        approach = (0.0, 0.0, -1.0)
    else:
        c, s = np.cos(-yaw), np.sin(-yaw)  # world +y rotated into the body frame
        approach = (float(-s), float(c), 0.0)
    b.graspables.append(Manipulable(name, noun, "free", f"{name}_free", tuple(point), tuple(axis), approach, radius,
                                  float(b.rng.uniform(0.12, 0.22))))


def _bottle(b: _Builder, name: str, place, metal: str) -> None:
    rng = b.rng
    r, h = rng.uniform(0.028, 0.038), rng.uniform(0.18, 0.26)
    spot = place(r)
    if spot is None:
        return
    glassy = b.material(b.color(0.05, 0.9), specular=0.7)
    cap = b.material(b.color(0.0, 1.0))
    bottle = _free_body(b, name, (*spot, COUNTER_TOP + h / 2))
    mjcf.cylinder(bottle, f"{name}_body", _metres(r), _metres(h * 0.35), pos=_metres((0, 0, -h * 0.15)), material=glassy)
    mjcf.ellipsoid(bottle, f"{name}_shoulder", _metres((r, r, h * 0.12)), pos=_metres((0, 0, h * 0.2)), material=glassy)
    mjcf.cylinder(bottle, f"{name}_neck", _metres(r * 0.4), _metres(h * 0.1), pos=_metres((0, 0, h * 0.35)),
                  material=glassy)
    mjcf.cylinder(bottle, f"{name}_cap", _metres(r * 0.45), _metres(h * 0.03), pos=_metres((0, 0, h * 0.47)),
                  material=cap)
    _free_graspable(b, name, "bottle", (0.0, 0.0, -h * 0.15), r, 0.0)


_VEG = {  # noun: (colour, radii (x, y, z) ranges as scale of r, base radius range)
    "onion": ((0.75, 0.55, 0.3), (1.0, 1.0, 0.9), (0.032, 0.042)),
    "tomato": ((0.85, 0.12, 0.08), (1.0, 1.0, 0.85), (0.028, 0.038)),
    "potato": ((0.7, 0.55, 0.35), (1.4, 1.0, 0.8), (0.028, 0.036)),
    "carrot": ((0.95, 0.45, 0.08), (4.2, 0.75, 0.75), (0.018, 0.022)),
}


def _vegetable(b: _Builder, name: str, place, metal: str) -> None:
    rng = b.rng
    noun = list(_VEG)[int(rng.integers(len(_VEG)))]
    colour, shape, r_range = _VEG[noun]
    r = rng.uniform(*r_range)
    size = np.asarray(shape) * r
    spot = place(float(size.max()))
    if spot is None:
        return
    mat = b.material(np.asarray(colour) * rng.uniform(0.8, 1.15), speckle=0.08, repeat=15, specular=0.35)
    yaw = rng.uniform(-np.pi, np.pi)
    veg = _free_body(b, name, (*spot, COUNTER_TOP + size[2]), _yaw_quat(yaw))
    mjcf.ellipsoid(veg, f"{name}_body", _metres(size), material=mat)
    _free_graspable(b, name, noun, (0.0, 0.0, 0.0), float(size[1]), yaw, axis=(1.0, 0.0, 0.0), from_above=True)


def _knife(b: _Builder, name: str, place, metal: str) -> None:
    rng = b.rng
    spot = place(0.12)
    if spot is None:
        return
    handle = b.material(b.color(0.0, 0.5), specular=0.3)
    blade = b.material(np.full(3, rng.uniform(0.6, 0.85)), specular=0.9)
    hl, hr = rng.uniform(0.045, 0.06), rng.uniform(0.010, 0.013)
    yaw = rng.uniform(-np.pi, np.pi)
    knife = _free_body(b, name, (*spot, COUNTER_TOP + hr), _yaw_quat(yaw))
    mjcf.capsule(knife, f"{name}_handle", _metres(hr), fromto=_metres((-hl, 0, 0, hl, 0, 0)), material=handle)
    mjcf.box(knife, f"{name}_blade", _metres((0.075, 0.0015, hr * 1.3)), pos=_metres((hl + 0.075, 0, -hr * 0.4)),
             euler=(1.5708, 0, 0), material=blade)
    _free_graspable(b, name, "knife", (0.0, 0.0, 0.0), hr, yaw, axis=(1.0, 0.0, 0.0), from_above=True)


def _pot_with_lid(b: _Builder, name: str, place, metal: str) -> None:
    rng = b.rng
    r, h = rng.uniform(0.08, 0.11), rng.uniform(0.08, 0.13)
    spot = place(r + 0.02)
    if spot is None:
        return
    pot = b.material(b.color(0.1, 0.9), specular=0.6)
    lid = b.material(b.color(0.1, 0.9) if rng.random() < 0.5 else np.full(3, 0.7), specular=0.7)
    mjcf.cylinder(b.worldbody, f"{name}_pot", _metres(r), _metres(h / 2), pos=_metres((*spot, COUNTER_TOP + h / 2)),
                  material=pot)
    yaw = rng.uniform(-np.pi, np.pi)
    body = f"{name}_lid"
    hr, standoff, length = rng.uniform(0.007, 0.01), rng.uniform(0.028, 0.036), rng.uniform(0.06, 0.09)
    hpos = (0.0, 0.0, 0.006 + standoff)
    lid_body = _free_body(b, body, (*spot, COUNTER_TOP + h + 0.006), _yaw_quat(yaw))
    mjcf.cylinder(lid_body, f"{body}_disc", _metres(r + 0.004), 0.006, material=lid)
    _bar(lid_body, f"{body}_handle", hpos, (1, 0, 0), length, hr, (0, 0, -1), standoff - 0.006, metal)
    b.graspables.append(Manipulable(body, "lid", "lid", f"{body}_free", hpos, (1.0, 0.0, 0.0), (0.0, 0.0, -1.0), hr,
                                  float(rng.uniform(0.12, 0.22))))
