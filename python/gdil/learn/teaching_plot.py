"""The per-recording plot of ``gdil teach``: TCP path by segment, width, speed, boundaries."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .demos import SEGMENTS
from .recording import Recording
from .segmentation import Segmentation

__all__ = ["plot_recording"]

_COLORS = dict(zip(SEGMENTS, ("C0", "C1", "C2", "C3", "C4", "C5"), strict=True))


def _speed(t: np.ndarray, P: np.ndarray) -> np.ndarray:
    if len(t) < 3 or np.any(np.diff(t) <= 0):
        return np.zeros(len(t))
    return np.linalg.norm(np.gradient(P, t, axis=0), axis=1)


def plot_recording(
    recording: Recording,
    segmentation: Segmentation | None,
    robot: Any,
    path: str | Path,
    refused: str | None = None,
) -> Path:
    """Write a PNG: the 3-D TCP path coloured by segment (grey: pauses and gripper
    actions), the gripper width and the TCP speed over time with the segments shaded
    and their boundaries drawn; a refused recording shows its reason in the title."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = recording.t
    P = recording.tcp_poses(robot)[:, :3, 3]
    bounds = {} if segmentation is None else segmentation.boundaries
    fig = plt.figure(figsize=(13, 6.5))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    axw = fig.add_subplot(2, 2, 2)
    axv = fig.add_subplot(2, 2, 4, sharex=axw)
    ax3.plot(P[:, 0], P[:, 1], P[:, 2], color="0.75", lw=1, label="other")
    for name, (a, b) in bounds.items():
        m = (t >= a) & (t <= b)
        ax3.plot(P[m, 0], P[m, 1], P[m, 2], color=_COLORS.get(name, "k"), lw=2.2, label=name)
    ax3.scatter(*P[0], color="k", s=20)
    ax3.set_box_aspect(np.maximum(np.ptp(P, axis=0), 0.05))  # metres look like metres
    from matplotlib.ticker import MaxNLocator

    for axis in (ax3.xaxis, ax3.yaxis, ax3.zaxis):
        axis.set_major_locator(MaxNLocator(4))
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    ax3.set_title("TCP path (base frame)")
    ax3.legend(fontsize=7, loc="upper left")
    speed = _speed(t, P)
    axw.plot(t, 1e3 * recording.gripper_width, color="k", lw=1)
    axv.plot(t, speed, color="k", lw=0.8)
    for ax in (axw, axv):
        for name, (a, b) in bounds.items():
            ax.axvspan(a, b, color=_COLORS.get(name, "k"), alpha=0.18, lw=0)
            for x in (a, b):
                ax.axvline(x, color=_COLORS.get(name, "k"), lw=0.8, ls="--")
        if segmentation is not None:
            for e in segmentation.events:
                ax.axvspan(e.t0, e.t1, color="0.4", alpha=0.25, lw=0, hatch="//")
    for name, (a, b) in bounds.items():
        axw.text(
            0.5 * (a + b),
            axw.get_ylim()[1],
            name.replace("_", "\n"),
            ha="center",
            va="top",
            fontsize=7,
        )
    axw.set_ylabel("gripper width (mm)")
    axv.set_ylabel("TCP speed (m/s)")
    axv.set_xlabel("t (s)")
    src = (
        "" if segmentation is None else f" — {segmentation.source}, TCP from {recording.tcp_source}"
    )
    title = f"{recording.name}{src}"
    if refused:
        title += f"\nrefused: {refused}"
    fig.suptitle(title, fontsize=10, color="C3" if refused else "k")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
