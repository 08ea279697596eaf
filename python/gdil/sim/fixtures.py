"""Fixtures: static structures on or beside the table that are never objects.

A bin (floor and four walls) that objects stand in, a wall that objects stand
against, and a raised mount (a block) at the table's edge. Each is one static
body of the scene (no joint), so a segmentation render tells its pixels from
the objects' and the table's (the ground truth of "no fixture reported as an
object"). The basket the loop places into is built by the same open-box code
(:func:`add_open_box`).

Sizes are full extents in metres; every fixture stands on the table top.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from . import panda as _panda

#: Colour of the fixtures (grey-white, like melamine and painted metal).
FIXTURE_RGBA = (0.82, 0.82, 0.8, 1.0)


def _rect(center, size, yaw: float = 0.0) -> np.ndarray:
    """Corners (4, 2) of a rectangle of full ``size`` turned by ``yaw`` about ``center``."""
    hx, hy = size[0] / 2, size[1] / 2
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    return local @ np.array([[c, s], [-s, c]]) + np.asarray(center, dtype=float)


@dataclass(frozen=True)
class Bin:
    """An open box on the table that objects stand in.

    Attributes:
        center: (x, y) of the bin's centre (m).
        inner_size: inner (x, y) extents (m).
        wall_height: wall height above the table (m).
        wall_thickness, floor_thickness: (m).
        name: body name.
    """

    center: tuple[float, float] = (0.55, 0.1)
    inner_size: tuple[float, float] = (0.3, 0.22)
    wall_height: float = 0.1
    wall_thickness: float = 0.008
    floor_thickness: float = 0.01
    name: str = "bin"

    def floor_z(self, table_height: float = 0.0) -> float:
        """z of the floor's top face (m)."""
        return table_height + self.floor_thickness

    def walls(self) -> list[np.ndarray]:
        """Footprints (4, 2) of the four walls, base frame."""
        t = self.wall_thickness
        ix, iy = self.inner_size[0] / 2, self.inner_size[1] / 2
        cx, cy = self.center
        return [
            _rect((cx - ix - t / 2, cy), (t, 2 * iy + 2 * t)),
            _rect((cx + ix + t / 2, cy), (t, 2 * iy + 2 * t)),
            _rect((cx, cy - iy - t / 2), (2 * ix, t)),
            _rect((cx, cy + iy + t / 2), (2 * ix, t)),
        ]

    def footprint(self) -> np.ndarray:
        """Outer footprint (4, 2)."""
        t = self.wall_thickness
        return _rect(self.center, (self.inner_size[0] + 2 * t, self.inner_size[1] + 2 * t))

    def inner(self, margin: float = 0.0) -> tuple[tuple[float, float], tuple[float, float]]:
        """The inner region ((x range), (y range)) shrunk by ``margin``."""
        ix, iy = self.inner_size[0] / 2 - margin, self.inner_size[1] / 2 - margin
        cx, cy = self.center
        return (cx - ix, cx + ix), (cy - iy, cy + iy)


@dataclass(frozen=True)
class Wall:
    """A vertical board standing on the table (a shelf's side, a partition).

    Attributes:
        center: (x, y) of its footprint's centre (m).
        length, thickness, height: full extents (m) along its yaw, across it, up.
        yaw: direction of its length (rad).
        name: body name.
    """

    center: tuple[float, float] = (0.55, 0.27)
    length: float = 0.45
    thickness: float = 0.015
    height: float = 0.25
    yaw: float = 0.0
    name: str = "wall"

    def footprint(self) -> np.ndarray:
        return _rect(self.center, (self.length, self.thickness), self.yaw)


@dataclass(frozen=True)
class Mount:
    """A raised block at the table's edge (a robot or camera mount, a clamp).

    It stands on the floor and rises ``height`` above the table top; its
    footprint may straddle the table's edge.

    Attributes:
        center: (x, y) of its footprint's centre (m).
        size: (x, y) footprint extents (m).
        height: top face above the table top (m).
        name: body name.
    """

    center: tuple[float, float] = (0.2, 0.3)
    size: tuple[float, float] = (0.2, 0.16)
    height: float = 0.15
    name: str = "mount"

    def footprint(self) -> np.ndarray:
        return _rect(self.center, self.size)


Fixture = Bin | Wall | Mount


def add_box(body, name, half, pos, rgba, contact: bool = True, quat=None):
    """A box geom of half-extents ``half`` on ``body`` (grasping contact parameters)."""
    g = body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=half, pos=pos, rgba=rgba)
    if quat is not None:
        g.quat = quat
    if contact:
        _panda.apply_contact(g)
    return g


def add_open_box(
    body,
    prefix: str,
    inner_size,
    floor_z: float,
    wall_height: float,
    wall_thickness: float,
    rgba,
    floor_thickness: float = 0.01,
) -> None:
    """Floor and four walls of an open box centred on ``body``'s origin.

    The floor's top face is at ``floor_z`` and the walls rise ``wall_height`` above it
    (geoms ``{prefix}_floor``, ``{prefix}_wall_xn/xp/yn/yp``).
    """
    t = wall_thickness
    ix, iy = inner_size[0] / 2, inner_size[1] / 2
    ft = floor_thickness / 2
    add_box(body, f"{prefix}_floor", (ix + t, iy + t, ft), (0, 0, floor_z - ft), rgba)
    wz = floor_z + wall_height / 2
    hw = wall_height / 2
    add_box(body, f"{prefix}_wall_xn", (t / 2, iy + t, hw), (-ix - t / 2, 0, wz), rgba)
    add_box(body, f"{prefix}_wall_xp", (t / 2, iy + t, hw), (ix + t / 2, 0, wz), rgba)
    add_box(body, f"{prefix}_wall_yn", (ix, t / 2, hw), (0, -iy - t / 2, wz), rgba)
    add_box(body, f"{prefix}_wall_yp", (ix, t / 2, hw), (0, iy + t / 2, wz), rgba)


def add_fixture(world, fixture: Fixture, table_height: float, floor_z: float) -> None:
    """Add ``fixture`` as a static body of ``world`` (an :class:`mujoco.MjsBody`)."""
    f = fixture
    if isinstance(f, Bin):
        body = world.add_body(name=f.name, pos=(f.center[0], f.center[1], 0.0))
        wall = f.wall_height - f.floor_thickness
        add_open_box(
            body,
            f.name,
            f.inner_size,
            f.floor_z(table_height),
            wall,
            f.wall_thickness,
            FIXTURE_RGBA,
            f.floor_thickness,
        )
    elif isinstance(f, Wall):
        body = world.add_body(name=f.name, pos=(f.center[0], f.center[1], 0.0))
        quat = [math.cos(f.yaw / 2), 0.0, 0.0, math.sin(f.yaw / 2)]
        half = (f.length / 2, f.thickness / 2, f.height / 2)
        add_box(
            body,
            f"{f.name}_board",
            half,
            (0, 0, table_height + f.height / 2),
            FIXTURE_RGBA,
            quat=quat,
        )
    elif isinstance(f, Mount):
        body = world.add_body(name=f.name, pos=(f.center[0], f.center[1], 0.0))
        top = table_height + f.height
        half = (f.size[0] / 2, f.size[1] / 2, (top - floor_z) / 2)
        add_box(body, f"{f.name}_block", half, (0, 0, (top + floor_z) / 2), (0.3, 0.3, 0.32, 1.0))
    else:
        raise TypeError(f"not a fixture: {fixture!r}")


__all__ = [
    "FIXTURE_RGBA",
    "Bin",
    "Fixture",
    "Mount",
    "Wall",
    "add_box",
    "add_fixture",
    "add_open_box",
]
