"""Synthetic object point clouds for the grasp-detection tests (base frame, table z = 0)."""

from __future__ import annotations

import math

import numpy as np


def _rot(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def box_cloud(
    rng: np.random.Generator,
    center: tuple[float, float],
    size: tuple[float, float, float],
    yaw: float = 0.0,
    spacing: float = 0.002,
    walls: bool = True,
    noise: float = 0.0,
) -> np.ndarray:
    """Points of the top face (and optionally one visible side wall) of a box."""
    lx, ly, lz = size
    nx, ny = max(int(lx / spacing), 2), max(int(ly / spacing), 2)
    u, v = np.meshgrid(np.linspace(-lx / 2, lx / 2, nx), np.linspace(-ly / 2, ly / 2, ny))
    top = np.column_stack([u.ravel(), v.ravel(), np.full(u.size, lz)])
    parts = [top]
    if walls:  # the +x wall, seen obliquely
        nz = max(int(lz / spacing), 2)
        a, h = np.meshgrid(np.linspace(-ly / 2, ly / 2, ny), np.linspace(0, lz, nz))
        parts.append(np.column_stack([np.full(a.size, lx / 2), a.ravel(), h.ravel()]))
    p = np.vstack(parts)
    p[:, :2] = p[:, :2] @ _rot(yaw).T + np.asarray(center)
    if noise:
        p += rng.normal(0, noise, p.shape)
    return p


def disk_cloud(
    rng: np.random.Generator, center: tuple[float, float], radius: float, height: float, n=800
) -> np.ndarray:
    r = radius * np.sqrt(rng.uniform(0, 1, n))
    t = rng.uniform(0, 2 * math.pi, n)
    return np.column_stack(
        [center[0] + r * np.cos(t), center[1] + r * np.sin(t), np.full(n, height)]
    )


def composite_cloud(
    rng: np.random.Generator,
    kind: str,
    center: tuple[float, float],
    yaw: float = 0.0,
    arm: float = 0.14,
    width: float = 0.03,
    height: float = 0.03,
) -> np.ndarray:
    """L-, T- or U-shaped part made of boxes (in the part frame, then rotated)."""
    w, a = width, arm
    if kind == "L":
        rects = [((a / 2, w / 2), (a, w)), ((w / 2, a / 2 + w / 2), (w, a - w))]
    elif kind == "T":
        rects = [((0, 0), (a, w)), ((0, -a / 2), (w, a - w))]
    elif kind == "U":
        rects = [
            ((0, 0), (a, w)),
            ((-a / 2 + w / 2, a / 2), (w, a - w)),
            ((a / 2 - w / 2, a / 2), (w, a - w)),
        ]
    else:
        raise ValueError(kind)
    parts = [box_cloud(rng, c, (sx, sy, height), walls=False) for c, (sx, sy) in rects]
    p = np.vstack(parts)
    p[:, :2] = p[:, :2] @ _rot(yaw).T + np.asarray(center)
    return p


def spec_cloud(obj, spacing: float = 0.002, table_z: float = 0.0) -> np.ndarray:
    """Top-face points of a :class:`gdil.scene.objects.ObjectSpec` made of boxes.

    One regular ``spacing`` grid in the object frame, kept where it falls on a
    geom's footprint (so joints of composite parts are not sampled twice), then
    put at the object's pose (x, y, yaw) on the table.
    """
    half = [(np.asarray(g.pos[:2], float), np.asarray(g.size[:2], float) / 2) for g in obj.geoms]
    lo = np.min([c - h for c, h in half], axis=0)
    hi = np.max([c + h for c, h in half], axis=0)
    u, v = np.meshgrid(
        np.arange(lo[0] + spacing / 2, hi[0], spacing),
        np.arange(lo[1] + spacing / 2, hi[1], spacing),
    )
    uv = np.column_stack([u.ravel(), v.ravel()])
    keep = np.zeros(len(uv), bool)
    for c, h in half:
        keep |= np.all(np.abs(uv - c) <= h, axis=1)
    xy = uv[keep] @ _rot(obj.yaw).T + np.array([obj.x, obj.y])
    z = table_z + max(float(g.size[2]) for g in obj.geoms)
    return np.column_stack([xy, np.full(len(xy), z)])
