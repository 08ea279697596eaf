"""The per-recording plot of ``gdil teach``: where the segmenter found, or looked for, each
segment.

Left, the 3-D TCP path coloured by segment; right, over time, the gripper width with the
close and open (hatched, from start to end; events set aside in grey), the TCP height
and the TCP speed with every stroke marked in its segment's colour (grey: no segment),
the segment boundaries, and for a refused recording the stretch of time where the
missing segment was searched (red) and the reason in the title.
"""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from .demos import SEGMENTS
from .recording import Recording
from .segmentation import Segmentation, SegmentationConfig, _savgol

__all__ = ["plot_recording"]

_COLORS = dict(zip(SEGMENTS, ("C0", "C1", "C2", "C3", "C4", "C5"), strict=True))


def _speed(t: np.ndarray, P: np.ndarray, window: float) -> np.ndarray:
    """The TCP speed as the segmenter sees it (smoothed), zeros for broken stamps."""
    if len(t) < 5 or np.any(np.diff(t) <= 0):
        return np.zeros(len(t))
    dt = float(np.median(np.diff(t)))
    return np.linalg.norm(_savgol(P, dt, window, 1), axis=1)


def plot_recording(
    recording: Recording,
    segmentation: Segmentation | None,
    robot: Any,
    path: str | Path,
    refused: str | None = None,
    config: SegmentationConfig | None = None,
) -> Path:
    """Write a PNG of one recording's segmentation (see the module docs).

    Args:
        recording: the recording.
        segmentation: what :func:`~gdil.learn.segmentation.segment` found, or for a
            refused recording the partial result of its error (``None``: nothing).
        robot: the robot model (TCP by FK when the recording has no tf).
        path: the PNG to write.
        refused: the reason of a refusal (shown in the title).
        config: the segmentation settings (the still-speed line).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    cfg = config or SegmentationConfig()
    t = recording.t
    P = recording.tcp_poses(robot)[:, :3, 3]
    seg = segmentation or Segmentation({})
    bounds = seg.boundaries
    fig = plt.figure(figsize=(14, 7.5))
    grid = fig.add_gridspec(3, 2, width_ratios=(1.0, 1.25))
    ax3 = fig.add_subplot(grid[:, 0], projection="3d")
    axw = fig.add_subplot(grid[0, 1])
    axz = fig.add_subplot(grid[1, 1], sharex=axw)
    axv = fig.add_subplot(grid[2, 1], sharex=axw)

    # 3-D path by segment
    ax3.plot(P[:, 0], P[:, 1], P[:, 2], color="0.75", lw=1, label="no segment")
    for name, (a, b) in bounds.items():
        m = (t >= a) & (t <= b)
        ax3.plot(P[m, 0], P[m, 1], P[m, 2], color=_COLORS.get(name, "k"), lw=2.2, label=name)
    ax3.scatter(*P[0], color="k", s=20, label="start")
    ax3.set_box_aspect(np.maximum(np.ptp(P, axis=0), 0.05))  # metres look like metres
    for axis in (ax3.xaxis, ax3.yaxis, ax3.zaxis):
        axis.set_major_locator(MaxNLocator(4))
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    ax3.set_title("TCP path (base frame)")
    ax3.legend(fontsize=7, loc="upper left")

    speed = _speed(t, P, cfg.smooth_window)
    axw.plot(t, 1e3 * recording.gripper_width, color="k", lw=1)
    axz.plot(t, P[:, 2], color="k", lw=1)
    axv.plot(t, speed, color="k", lw=0.8)
    axv.axhline(cfg.still_speed, color="0.5", lw=0.8, ls=":", label="still below")

    # the strokes, in their segment's colour, on the height and the speed
    for s in seg.strokes:
        color = _COLORS.get(s.segment, "0.55")
        ls = ":" if s.segment == "ignored" else "-"
        m = (t >= s.t0) & (t <= s.t1)
        axz.plot(t[m], P[m, 2], color=color, lw=3.0, ls=ls, alpha=0.8, solid_capstyle="butt")
        for ax in (axz, axv):
            ax.axvline(s.t0, color=color, lw=0.5, alpha=0.6)
        axv.axvspan(s.t0, s.t1, ymin=0.0, ymax=0.04, color=color, lw=0)
    # the boundaries and the events
    for ax in (axw, axz, axv):
        for name, (a, b) in bounds.items():
            ax.axvspan(a, b, color=_COLORS.get(name, "k"), alpha=0.12, lw=0)
            for x in (a, b):
                ax.axvline(x, color=_COLORS.get(name, "k"), lw=0.8, ls="--")
        for e in seg.events:
            ax.axvspan(e.t0, e.t1, facecolor="none", edgecolor="0.3", hatch="//", lw=0)
        for e in seg.ignored_events:
            ax.axvspan(e.t0, e.t1, facecolor="none", edgecolor="0.7", hatch="..", lw=0)
        for a, b in seg.looked.values():
            ax.axvspan(a, b, color="C3", alpha=0.10, lw=0)
    top = axw.get_ylim()[1]
    for e in seg.events:
        axw.text(e.t1, top, f" {e.action}\n {e.t0:.2f}–{e.t1:.2f} s", fontsize=7, va="top")
    for e in seg.ignored_events:
        axw.text(e.t1, top, f" {e.action}\n (set aside)", fontsize=7, va="top", color="0.5")
    ztop = axz.get_ylim()[1]
    for name, (a, b) in bounds.items():
        axz.text(0.5 * (a + b), ztop, name.replace("_", "\n"), ha="center", va="top", fontsize=7)
    for what, (a, b) in seg.looked.items():
        axz.text(
            0.5 * (a + b),
            axz.get_ylim()[0],
            f"searched for\n{what}",
            ha="center",
            va="bottom",
            fontsize=8,
            color="C3",
        )
    axw.set_ylabel("gripper width (mm)")
    axz.set_ylabel("TCP height z (m)")
    axv.set_ylabel("TCP speed (m/s)")
    axv.set_xlabel("t (s)")
    axv.legend(fontsize=7, loc="upper right")
    src = "" if segmentation is None or refused else f" — {seg.source}"
    title = f"{recording.name}{src}, TCP from {recording.tcp_source}"
    if refused:
        title += "\n" + "\n".join(textwrap.wrap(f"refused: {refused}", 150))
    fig.suptitle(title, fontsize=10, color="C3" if refused else "k")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
