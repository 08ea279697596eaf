"""Procedural triangle meshes of household objects (no files, no downloads).

Every builder returns a :class:`Mesh` (vertices (n, 3) in metres, faces (m, 3)
vertex indices, counter-clockwise seen from outside) in the object frame: z up,
the footprint centred on the origin, the bottom at z = 0 (the object frame of
:mod:`gdil.sim.objects` moves it to the bounding-box centre).

Shapes are surfaces of revolution of a profile (:func:`revolve`: mugs, bottles,
bowls, cans) plus a swept tube for a mug's handle (:func:`tube`). MuJoCo
collides with a mesh's convex hull (a mug is a solid cylinder to the fingers),
but the depth camera and the segmentation render see the mesh itself: the
mug's cavity, the bowl's hollow, the bottle's shoulder and neck.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Mesh:
    """A closed triangle mesh.

    Attributes:
        vertices: (n, 3) float, metres.
        faces: (m, 3) int, counter-clockwise seen from outside.
    """

    vertices: np.ndarray
    faces: np.ndarray

    @property
    def lower(self) -> np.ndarray:
        return self.vertices.min(axis=0)

    @property
    def upper(self) -> np.ndarray:
        return self.vertices.max(axis=0)

    @property
    def volume(self) -> float:
        """Enclosed volume (m^3, divergence theorem over the faces)."""
        return abs(self.signed_volume)

    @property
    def signed_volume(self) -> float:
        """Volume with sign: positive when the faces are wound outward."""
        a, b, c = (self.vertices[self.faces[:, k]] for k in range(3))
        return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)

    def translated(self, offset) -> Mesh:
        return Mesh(self.vertices + np.asarray(offset, dtype=float), self.faces)


def revolve(r, z, segments: int = 32) -> Mesh:
    """The surface of revolution of the profile (r_i, z_i) about the z axis.

    The profile runs from the axis (r = 0) at the bottom round the outside
    and back to the axis (for a closed solid; a shell's profile goes up the
    outside and down the inside). Points on the axis become one vertex, so the
    mesh is closed.
    """
    r = np.asarray(r, dtype=float)
    z = np.asarray(z, dtype=float)
    a = np.arange(segments) * 2.0 * math.pi / segments
    ca, sa = np.cos(a), np.sin(a)
    verts: list[np.ndarray] = []
    rings: list[np.ndarray | int] = []  # per profile point: vertex ids of its ring, or the pole
    n = 0
    for ri, zi in zip(r, z, strict=True):
        if ri <= 1e-9:
            verts.append(np.array([[0.0, 0.0, zi]]))
            rings.append(n)
            n += 1
        else:
            verts.append(np.c_[ri * ca, ri * sa, np.full(segments, zi)])
            rings.append(np.arange(n, n + segments))
            n += segments
    faces: list[np.ndarray] = []
    k = np.arange(segments)
    k1 = (k + 1) % segments
    for lo, hi in zip(rings[:-1], rings[1:], strict=True):
        # the profile goes "up" from lo to hi; outward normals need (lo_k, lo_k1, hi_k) order
        if isinstance(lo, int) and isinstance(hi, int):
            continue
        if isinstance(lo, int):
            faces.append(np.c_[np.full(segments, lo), hi[k1], hi[k]])
        elif isinstance(hi, int):
            faces.append(np.c_[lo[k], lo[k1], np.full(segments, hi)])
        else:
            faces.append(np.c_[lo[k], lo[k1], hi[k1]])
            faces.append(np.c_[lo[k], hi[k1], hi[k]])
    return Mesh(np.vstack(verts), np.vstack(faces).astype(np.int64))


def tube(path: np.ndarray, radius: float, segments: int = 12) -> Mesh:
    """A closed tube of ``radius`` along the polyline ``path`` (k, 3), capped at both ends."""
    p = np.asarray(path, dtype=float)
    t = np.gradient(p, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    ref = np.array([0.0, 1.0, 0.0]) if abs(t[0, 1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    a = np.arange(segments) * 2.0 * math.pi / segments
    verts = []
    for pi, ti in zip(p, t, strict=True):
        u = np.cross(ti, ref)
        u /= np.linalg.norm(u)
        v = np.cross(ti, u)
        verts.append(pi + radius * (np.outer(np.cos(a), u) + np.outer(np.sin(a), v)))
    V = np.vstack(verts + [p[:1], p[-1:]])
    k = np.arange(segments)
    k1 = (k + 1) % segments
    faces = []
    for i in range(len(p) - 1):
        lo, hi = i * segments, (i + 1) * segments
        faces.append(np.c_[lo + k, hi + k1, lo + k1])
        faces.append(np.c_[lo + k, hi + k, hi + k1])
    start, end = len(V) - 2, len(V) - 1
    last = (len(p) - 1) * segments
    faces.append(np.c_[np.full(segments, start), k, k1])
    faces.append(np.c_[np.full(segments, end), last + k1, last + k])
    return Mesh(V, np.vstack(faces)[:, ::-1].astype(np.int64))  # outward winding


def cup(
    radius: float,
    height: float,
    wall: float = 0.004,
    base: float = 0.006,
    taper: float = 0.0,
    segments: int = 32,
) -> Mesh:
    """An open cup (a mug's body, a glass): outer radius ``radius`` at the rim,
    ``taper`` less at the foot; wall and base thickness in metres."""
    rb = radius - taper
    r = [0.0, rb, radius, radius - wall, rb - wall, 0.0]
    z = [0.0, 0.0, height, height, base, base]
    return revolve(r, z, segments)


def mug_handle(radius: float, height: float, span: float = 0.035, thickness: float = 0.006) -> Mesh:
    """The C-shaped handle on the +x side of a mug of outer ``radius`` and ``height``."""
    s = np.linspace(-math.pi / 2, math.pi / 2, 13)
    reach = span / 2
    zc = 0.55 * height
    x = radius - thickness + reach * 1.3 * np.cos(s)
    z = zc + reach * np.sin(s)
    return tube(np.c_[x, np.zeros_like(x), z], thickness, 10)


def bottle(radius: float, height: float, neck_radius: float = 0.012, segments: int = 32) -> Mesh:
    """A closed bottle: body up to 60 % of the height, a shoulder, a neck and a cap."""
    body = 0.6 * height
    shoulder = 0.78 * height
    r = [
        0.0,
        radius * 0.95,
        radius,
        radius,
        0.5 * (radius + neck_radius),
        neck_radius,
        neck_radius,
        neck_radius * 1.1,
        neck_radius * 1.1,
        0.0,
    ]
    z = [
        0.0,
        0.0,
        0.01,
        body,
        0.5 * (body + shoulder) + 0.01,
        shoulder,
        height - 0.015,
        height - 0.015,
        height,
        height,
    ]
    return revolve(r, z, segments)


def bowl(
    radius: float, height: float, wall: float = 0.005, foot: float = 0.5, segments: int = 40
) -> Mesh:
    """An open bowl: rim ``radius``, foot ``foot`` x radius, a rounded outside."""
    t = np.linspace(0.0, 1.0, 7)
    rf = foot * radius
    ro = rf + (radius - rf) * np.sin(t * math.pi / 2)
    zo = height * (1 - np.cos(t * math.pi / 2))
    ri = np.maximum(ro - wall, 0.0)[::-1]
    zi = np.maximum(zo + wall, wall)[::-1]
    zi[0] = height
    r = np.r_[0.0, ro, ri, 0.0]
    z = np.r_[0.0, zo, zi, wall]
    return revolve(r, z, segments)


def can(radius: float, height: float, rim: float = 0.002, segments: int = 32) -> Mesh:
    """A closed food can with a slightly recessed lid."""
    r = [0.0, radius - rim, radius, radius, radius - rim, radius - 2 * rim, 0.0]
    z = [0.0, 0.0, 0.004, height, height, height - 0.003, height - 0.003]
    return revolve(r, z, segments)


__all__ = ["Mesh", "bottle", "bowl", "can", "cup", "mug_handle", "revolve", "tube"]
