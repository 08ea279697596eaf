"""What the live loop shows, as plain data (RViz markers in the ROS adapter).

:func:`detection_markers` turns a :class:`gdil.grasp.DetectionResult` into
markers: every object's points, the boxes of every K the K loop tried, drawn
as outlines above the object (one layer per K) and coloured by criterion as
in ``detection.png`` and the rerun view (:func:`gdil.viz.criterion_colour`:
green both criteria hold, orange Criterion 1 fails, red only Criterion 2),
the chosen grasp g_opt (gold) labelled with its rank and D_max.
:func:`path_markers` draws the planned and the executed TCP paths. A
:class:`Marker` maps one to one onto ``visualization_msgs/Marker``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from ..grasp.detector import DetectionResult
from ..viz import EXECUTED, GRASP, PALETTE, PLANNED, criterion_colour

__all__ = ["BASE_FRAME", "Marker", "clear", "detection_markers", "path_markers"]

#: The frame every marker is in (franka_ros's base).
BASE_FRAME = "panda_link0"

Kind = Literal["points", "line_strip", "line_list", "cube", "text", "clear"]


@dataclass(frozen=True)
class Marker:
    """One marker (``visualization_msgs/Marker``): ``ns``/``id`` name it, ``kind`` its shape.

    Attributes:
        points: array, shape (n, 3): the points of points and lines (m).
        position, yaw: where a cube or text stands (m, rad about z).
        scale: (x, y, z): the cube's size; a line's width (x); a point's size (x, y).
        color: RGBA in 0..1.
        colors: one RGBA per point instead (or None).
        text: a text marker's text.
    """

    ns: str
    id: int
    kind: Kind
    color: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    points: np.ndarray | None = None
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0
    scale: tuple[float, float, float] = (0.002, 0.002, 0.002)
    text: str = ""
    frame: str = BASE_FRAME
    colors: tuple[tuple[float, float, float, float], ...] | None = None


def _rgba(rgb: tuple[int, int, int], alpha: float = 1.0) -> tuple[float, float, float, float]:
    return (rgb[0] / 255.0, rgb[1] / 255.0, rgb[2] / 255.0, alpha)


def _outline(box, z: float) -> np.ndarray:
    """The four edges of a grasp box at height ``z`` as line-list pairs (8, 3)."""
    c, s = np.cos(box.theta), np.sin(box.theta)
    u, v = np.array([c, s]) * box.W / 2, np.array([-s, c]) * box.H / 2
    corners = [np.array([box.x, box.y]) + a * u + b * v for a, b in ((1, 1), (-1, 1), (-1, -1))]
    corners.append(np.array([box.x, box.y]) + u - v)
    out = []
    for i in range(4):
        for p in (corners[i], corners[(i + 1) % 4]):
            out.append([p[0], p[1], z])
    return np.asarray(out, dtype=float)


def clear() -> Marker:
    """A marker that deletes every earlier one (``DELETEALL``)."""
    return Marker("", 0, "clear")


def detection_markers(det: DetectionResult, *, layer: float = 0.006) -> list[Marker]:
    """Markers of one look's detection (see the module docstring), after a :func:`clear`.

    ``layer``: the height (m) between the outlines of successive K.
    """
    out = [clear()]
    rank = {int(i): r for r, i in enumerate(det.order)}
    for i, o in enumerate(det.objects):
        pts = np.asarray(o.points, dtype=float)
        if not len(pts):
            continue
        colour = _rgba(PALETTE[i % len(PALETTE)])
        out.append(Marker("points", i, "points", colour, pts, scale=(0.003, 0.003, 0.003)))
        top = float(np.max(pts[:, 2]))
        kl = o.kloop
        lines, colours = [], []
        for j, step in enumerate(kl.steps if kl is not None else ()):
            for box, fits in zip(step.boxes, step.s_w, strict=False):
                seg = _outline(box, top + layer * (j + 1))
                lines.append(seg)
                colours += [_rgba(criterion_colour(fits, step.s_o))] * len(seg)
        if lines:
            pts_k = np.vstack(lines)
            out.append(
                Marker(
                    "kloop",
                    i,
                    "line_list",
                    points=pts_k,
                    scale=(0.0015, 0, 0),
                    colors=tuple(colours),
                )
            )
        g = o.grasp
        if g is not None:
            out.append(
                Marker(
                    "grasp",
                    i,
                    "cube",
                    _rgba(GRASP, 0.8),
                    position=(g.x, g.y, g.z),
                    yaw=g.theta,
                    scale=(g.W, g.H, 0.008),
                )
            )
            label = f"#{rank.get(i, -1) + 1} D={o.d_max:.3f} K={g.K}"
            out.append(
                Marker(
                    "label",
                    i,
                    "text",
                    position=(g.x, g.y, top + 0.06),
                    scale=(0.0, 0.0, 0.025),
                    text=label,
                )
            )
        elif o.reason:
            out.append(
                Marker(
                    "label",
                    i,
                    "text",
                    _rgba((220, 40, 40)),
                    position=(*np.mean(pts[:, :2], axis=0), top + 0.06),
                    scale=(0.0, 0.0, 0.02),
                    text=o.reason,
                )
            )
    return out


def path_markers(
    key: int, planned: np.ndarray | None = None, executed: np.ndarray | None = None
) -> list[Marker]:
    """The planned (blue) and executed (orange) TCP paths (n, 3) of pick ``key``."""
    out = []
    if planned is not None and len(planned) > 1:
        p = np.asarray(planned, dtype=float)
        out.append(Marker("planned", key, "line_strip", _rgba(PLANNED), p, scale=(0.004, 0, 0)))
    if executed is not None and len(executed) > 1:
        e = np.asarray(executed, dtype=float)
        out.append(Marker("executed", key, "line_strip", _rgba(EXECUTED), e, scale=(0.004, 0, 0)))
    return out
