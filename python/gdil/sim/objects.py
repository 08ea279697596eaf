"""Tabletop objects: boxes, cylinders, spheres, long bars, composite parts and meshes.

Every object is one rigid body with a free joint and one or more geoms.
Its body frame is the *object frame*: origin at the centre of the bounding box
of its geoms, z up, yaw ``yaw`` about the table normal (then ``pitch`` about the
turned y axis for a leaning object). Composite parts (L-, T-
and U-shapes) are several boxes in one body, so they move as one piece but the
grasp detector sees an irregular footprint (needs K >= 2 GMM components).
Household objects (:mod:`gdil.sim.household`: mugs, bottles, bowls, cans,
cereal boxes, books) use procedural triangle meshes (:mod:`gdil.sim.meshes`).

All sizes are in metres and are *full* extents (not MuJoCo half-sizes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial import ConvexHull

from .meshes import Mesh

#: Object kinds understood by :func:`make_object` and :func:`gdil.scene.random_scene`.
KINDS = ("box", "cylinder", "sphere", "bar", "L", "T", "U")

#: Largest object width that still fits the gripper comfortably (m). The Panda
#: opens 0.08 m; every object has at least one axis (or sub-part) no wider.
GRASPABLE_WIDTH = 0.07


@dataclass(frozen=True)
class GeomSpec:
    """One primitive of an object, in the object frame.

    Attributes:
        type: ``"box"``, ``"cylinder"``, ``"sphere"`` or ``"mesh"``.
        size: full extents: box (sx, sy, sz); cylinder (2r, 2r, h) with its axis
            along z; sphere (2r, 2r, 2r); mesh: its bounding box.
        pos: centre in the object frame (m) (a mesh: its bounding box's centre).
        mesh: the triangle mesh of a ``"mesh"`` geom, its vertices relative to ``pos``.
    """

    type: str
    size: tuple[float, float, float]
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mesh: Mesh | None = field(default=None, compare=False, repr=False)

    @classmethod
    def from_mesh(cls, mesh: Mesh, offset=(0.0, 0.0, 0.0)) -> GeomSpec:
        """A mesh geom; ``offset`` moves the mesh's own frame in the object frame."""
        lo, hi = mesh.lower, mesh.upper
        c = (lo + hi) / 2
        pos = tuple(float(v) for v in c + np.asarray(offset, dtype=float))
        return cls("mesh", tuple(float(v) for v in hi - lo), pos, mesh.translated(-c))

    def corners(self, n_circle: int = 16) -> np.ndarray:
        """Points (k, 3) in the object frame whose convex hull holds the geom
        (round sides by circumscribed ``n_circle``-gons)."""
        sx, sy, sz = self.size
        if self.type == "mesh" and self.mesh is not None:
            local = self.mesh.vertices
        elif self.type == "box":
            local = (
                np.array([[x, y, z] for x in (-sx, sx) for y in (-sy, sy) for z in (-sz, sz)]) / 2
            )
        else:
            r = sx / 2 / math.cos(math.pi / n_circle)
            a = np.arange(n_circle) * 2 * math.pi / n_circle
            ring = r * np.c_[np.cos(a), np.sin(a)]
            if self.type == "sphere":  # circles about every axis
                z0 = np.zeros(n_circle)
                local = np.vstack(
                    [np.c_[ring, z0], np.c_[ring[:, :1], z0, ring[:, 1:]], np.c_[z0, ring]]
                )
            else:
                local = np.vstack([np.c_[ring, np.full(n_circle, h)] for h in (-sz / 2, sz / 2)])
        return local + np.asarray(self.pos)

    def outline(self) -> np.ndarray:
        """The upright geom's footprint (k, 2) in the object frame (a mesh: its hull)."""
        if self.mesh is None:
            return convex_hull(self.corners()[:, :2])
        if "_outline" not in self.__dict__:  # cached: the hull of a mesh is slow to redo
            object.__setattr__(self, "_outline", convex_hull(self.corners()[:, :2]))
        return self.__dict__["_outline"]

    @property
    def volume(self) -> float:
        sx, sy, sz = self.size
        if self.type == "mesh" and self.mesh is not None:
            return self.mesh.volume
        if self.type == "box":
            return sx * sy * sz
        if self.type == "cylinder":
            return math.pi * (sx / 2) ** 2 * sz
        return 4.0 / 3.0 * math.pi * (sx / 2) ** 3

    def mujoco_size(self) -> tuple[float, float, float]:
        sx, sy, sz = self.size
        if self.type == "box":
            return (sx / 2, sy / 2, sz / 2)
        if self.type == "cylinder":
            return (sx / 2, sz / 2, 0.0)
        return (sx / 2, 0.0, 0.0)


def _wrap_half_turn(a: float) -> float:
    """Angle wrapped to [-pi/2, pi/2) (an axis direction, sign-free)."""
    return (a + math.pi / 2) % math.pi - math.pi / 2


@dataclass(frozen=True)
class Part:
    """One geom of an object in the base frame (see :meth:`ObjectSpec.parts`).

    Attributes:
        type: geom type. center: (3,) centre (m). major_yaw, minor_yaw: axis
        directions in [-pi/2, pi/2) (rad). length, width: longer / shorter
        horizontal extent (m). height: vertical extent (m).
    """

    type: str
    center: np.ndarray
    major_yaw: float
    minor_yaw: float
    length: float
    width: float
    height: float

    @property
    def aspect_ratio(self) -> float:
        return self.length / self.width


@dataclass(frozen=True)
class ObjectSpec:
    """An object to place on the table.

    Attributes:
        name: body name in the MuJoCo model (unique per scene).
        kind: one of :data:`KINDS` (informative; ``geoms`` define the shape).
        geoms: primitives in the object frame (see :class:`GeomSpec`).
        x, y: position of the object-frame origin on the table (base frame, m).
        yaw: rotation about z (rad).
        mass: total mass (kg), split over the geoms by volume.
        rgba: colour.
        z: height of the object-frame origin; ``None`` = resting on the table
            (half the object's height above the table top).
        pitch: tilt (rad) about the object's y axis after the yaw (a leaning
            object); 0 = upright.
    """

    name: str
    kind: str
    geoms: tuple[GeomSpec, ...]
    x: float = 0.5
    y: float = 0.0
    yaw: float = 0.0
    mass: float = 0.1
    rgba: tuple[float, float, float, float] = (0.8, 0.3, 0.2, 1.0)
    z: float | None = None
    pitch: float = 0.0

    def rotation(self) -> np.ndarray:
        """Orientation (3, 3) of the object frame: Rz(yaw) Ry(pitch)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        if self.pitch:
            cp, sp = math.cos(self.pitch), math.sin(self.pitch)
            R = R @ np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
        return R

    def _z_range(self) -> tuple[float, float]:
        """Lowest and highest z of the geoms in the object frame turned by the pitch."""
        if not self.pitch:
            lo = min(g.pos[2] - g.size[2] / 2 for g in self.geoms)
            hi = max(g.pos[2] + g.size[2] / 2 for g in self.geoms)
            return lo, hi
        z = np.concatenate([g.corners() @ self.rotation()[2] for g in self.geoms])
        return float(z.min()), float(z.max())

    @property
    def height(self) -> float:
        """Full height of the object (m), as it stands (leaning: its tilted extent)."""
        lo, hi = self._z_range()
        return hi - lo

    def resting_z(self, table_height: float = 0.0) -> float:
        """z of the object-frame origin when resting on a table at ``table_height``."""
        return table_height - self._z_range()[0]

    def pose(self, table_height: float = 0.0) -> np.ndarray:
        """The 4x4 pose of the object frame in the base frame as specified."""
        z = self.resting_z(table_height) if self.z is None else self.z
        T = np.eye(4)
        T[:3, :3] = self.rotation()
        T[:3, 3] = (self.x, self.y, z)
        return T

    def at(self, x: float, y: float, yaw: float | None = None) -> ObjectSpec:
        """A copy placed at (x, y) (and yaw, if given)."""
        return replace(self, x=x, y=y, yaw=self.yaw if yaw is None else yaw)

    def footprint(self, n_circle: int = 16) -> list[np.ndarray]:
        """Convex footprint polygons (one per geom) in the base frame, (k, 2) each.

        Circles are approximated by circumscribed ``n_circle``-gons.
        """
        T = self.pose()
        R, t = T[:2, :2], T[:2, 3]
        polys = []
        for g in self.geoms:
            if self.pitch:  # the hull of the turned geom's corners
                pts = g.corners(n_circle) @ T[:3, :3].T
                polys.append(convex_hull(pts[:, :2]) + t)
                continue
            if g.type == "mesh":
                polys.append(g.outline() @ R.T + t)
                continue
            if g.type == "box":
                hx, hy = g.size[0] / 2, g.size[1] / 2
                local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
            else:
                r = g.size[0] / 2 / math.cos(math.pi / n_circle)
                a = np.arange(n_circle) * 2 * math.pi / n_circle
                local = r * np.c_[np.cos(a), np.sin(a)]
            local = local + np.asarray(g.pos[:2])
            polys.append(local @ R.T + t)
        return polys

    def radius(self) -> float:
        """Radius of the footprint's bounding circle about the object origin (m)."""
        pts = np.vstack(self.footprint()) - np.array([self.x, self.y])
        return float(np.linalg.norm(pts, axis=1).max())

    def parts(self, table_height: float = 0.0) -> list[Part]:
        """Each geom as a :class:`Part` in the base frame (ground truth for tests).

        For a box part, ``major_yaw`` is the direction of its longer horizontal side
        and ``minor_yaw`` the direction across it (the one a gripper closes along);
        for round parts both equal the object yaw (any direction is a minor axis).
        """
        T = self.pose(table_height)
        out = []
        for g in self.geoms:
            c = T[:3, :3] @ np.asarray(g.pos) + T[:3, 3]
            long_x = g.size[0] >= g.size[1]
            major = self.yaw if long_x else self.yaw + math.pi / 2
            minor = major + math.pi / 2
            w, length = sorted(g.size[:2])
            out.append(
                Part(
                    g.type, c, _wrap_half_turn(major), _wrap_half_turn(minor), length, w, g.size[2]
                )
            )
        return out

    def graspable_width(self) -> float:
        """Smallest full width across one axis of any geom (m)."""
        return min(min(g.size[0], g.size[1]) for g in self.geoms)


PALETTE = (
    (0.85, 0.25, 0.2, 1.0),
    (0.2, 0.55, 0.85, 1.0),
    (0.25, 0.7, 0.3, 1.0),
    (0.9, 0.7, 0.15, 1.0),
    (0.6, 0.3, 0.75, 1.0),
    (0.95, 0.5, 0.1, 1.0),
)


def box(name: str, size=(0.04, 0.04, 0.04), **kw) -> ObjectSpec:
    """A box of full extents ``size`` (m)."""
    return ObjectSpec(name, "box", (GeomSpec("box", tuple(map(float, size))),), **kw)


def cylinder(name: str, radius: float = 0.02, height: float = 0.07, **kw) -> ObjectSpec:
    """An upright cylinder."""
    d = 2.0 * radius
    return ObjectSpec(name, "cylinder", (GeomSpec("cylinder", (d, d, float(height))),), **kw)


def sphere(name: str, radius: float = 0.025, **kw) -> ObjectSpec:
    """A sphere."""
    d = 2.0 * radius
    return ObjectSpec(name, "sphere", (GeomSpec("sphere", (d, d, d)),), **kw)


def bar(name: str, length: float = 0.16, width: float = 0.03, height: float = 0.03, **kw):
    """A long bar along its x axis, longer than the gripper's maximum opening."""
    return ObjectSpec(name, "bar", (GeomSpec("box", (length, width, height)),), **kw)


def _centred(parts: list[GeomSpec]) -> tuple[GeomSpec, ...]:
    lo = np.min([np.subtract(p.pos, np.divide(p.size, 2)) for p in parts], axis=0)
    hi = np.max([np.add(p.pos, np.divide(p.size, 2)) for p in parts], axis=0)
    c = (lo + hi) / 2
    return tuple(replace(p, pos=tuple(float(v) for v in np.subtract(p.pos, c))) for p in parts)


def l_shape(name: str, arm: float = 0.12, width: float = 0.03, height: float = 0.03, **kw):
    """An L: two bars of length ``arm`` and width ``width`` meeting at a corner."""
    a, w, h = float(arm), float(width), float(height)
    parts = [
        GeomSpec("box", (a, w, h), (a / 2, w / 2, h / 2)),
        GeomSpec("box", (w, a - w, h), (w / 2, w + (a - w) / 2, h / 2)),
    ]
    return ObjectSpec(name, "L", _centred(parts), **kw)


def t_shape(
    name: str,
    arm: float = 0.12,
    stem: float = 0.09,
    width: float = 0.03,
    height: float = 0.03,
    **kw,
):
    """A T: a cross bar of length ``arm`` and a stem of length ``stem``."""
    a, s, w, h = float(arm), float(stem), float(width), float(height)
    parts = [
        GeomSpec("box", (a, w, h), (0.0, s - w / 2, h / 2)),
        GeomSpec("box", (w, s - w, h), (0.0, (s - w) / 2, h / 2)),
    ]
    return ObjectSpec(name, "T", _centred(parts), **kw)


def u_shape(
    name: str,
    span: float = 0.12,
    depth: float = 0.08,
    width: float = 0.03,
    height: float = 0.03,
    **kw,
):
    """A U: a base of length ``span`` and two arms of length ``depth``."""
    a, d, w, h = float(span), float(depth), float(width), float(height)
    parts = [
        GeomSpec("box", (a, w, h), (0.0, w / 2, h / 2)),
        GeomSpec("box", (w, d - w, h), (-(a - w) / 2, w + (d - w) / 2, h / 2)),
        GeomSpec("box", (w, d - w, h), ((a - w) / 2, w + (d - w) / 2, h / 2)),
    ]
    return ObjectSpec(name, "U", _centred(parts), **kw)


def make_object(kind: str, name: str, rng: np.random.Generator, **kw) -> ObjectSpec:
    """A random object of ``kind`` with graspable dimensions, sampled from ``rng``.

    Every sampled object has a part no wider than :data:`GRASPABLE_WIDTH` and a
    mass in [0.05, 0.2] kg.
    """
    u = rng.uniform
    mass = float(u(0.05, 0.2))
    kw = {"mass": mass, **kw}
    if kind == "box":
        return box(name, (u(0.03, 0.06), u(0.03, 0.06), u(0.03, 0.06)), **kw)
    if kind == "cylinder":
        return cylinder(name, u(0.015, 0.03), u(0.04, 0.08), **kw)
    if kind == "sphere":
        return sphere(name, u(0.02, 0.03), **kw)
    if kind == "bar":
        return bar(name, u(0.11, 0.18), u(0.025, 0.04), u(0.025, 0.04), **kw)
    if kind == "L":
        return l_shape(name, u(0.09, 0.13), u(0.025, 0.035), u(0.025, 0.035), **kw)
    if kind == "T":
        return t_shape(name, u(0.09, 0.13), u(0.07, 0.1), u(0.025, 0.035), u(0.025, 0.035), **kw)
    if kind == "U":
        return u_shape(name, u(0.1, 0.13), u(0.07, 0.09), u(0.025, 0.035), u(0.025, 0.035), **kw)
    raise ValueError(f"unknown object kind {kind!r}; expected one of {KINDS}")


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull (k, 2) of 2-D points, counter-clockwise (scipy's Qhull)."""
    p = np.asarray(points, dtype=float)
    return p[ConvexHull(p).vertices]


def polygon_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Distance between two convex polygons (0 when they overlap)."""
    if _overlap(a, b):
        return 0.0
    return min(_points_to_polygon(a, b), _points_to_polygon(b, a))


def footprint_distance(o1: ObjectSpec, o2: ObjectSpec) -> float:
    """Smallest distance between the footprints of two objects (m)."""
    return min(polygon_distance(p, q) for p in o1.footprint() for q in o2.footprint())


def _overlap(a: np.ndarray, b: np.ndarray) -> bool:
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.c_[-edges[:, 1], edges[:, 0]]
        pa, pb = a @ normals.T, b @ normals.T
        if np.any((pa.max(0) < pb.min(0)) | (pb.max(0) < pa.min(0))):
            return False
    return True


def _points_to_polygon(pts: np.ndarray, poly: np.ndarray) -> float:
    s0 = poly
    s1 = np.roll(poly, -1, axis=0)
    d = s1 - s0
    rel = pts[:, None, :] - s0[None]
    t = np.clip((rel * d).sum(-1) / (d * d).sum(-1), 0.0, 1.0)
    closest = s0[None] + t[..., None] * d[None]
    return float(np.linalg.norm(pts[:, None, :] - closest, axis=-1).min())


__all__ = [
    "GRASPABLE_WIDTH",
    "KINDS",
    "PALETTE",
    "GeomSpec",
    "ObjectSpec",
    "Part",
    "bar",
    "box",
    "convex_hull",
    "cylinder",
    "footprint_distance",
    "l_shape",
    "make_object",
    "sphere",
    "t_shape",
    "u_shape",
]
