"""Plot of a detection: planar points, fitted ellipses, candidate boxes (Figs. 3/6)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .detector import DetectionResult, ObjectDetection
from .kloop import KStep

#: colours of the candidate boxes
COLOURS = {
    "chosen": "tab:blue",
    "ok": "tab:green",  # S_W = 1, S_O = 1, IK succeeded
    "too_wide": "tab:orange",  # S_W = 0
    "overlap": "tab:red",  # S_O = 0
    "unreachable": "tab:gray",  # IK failed / D = 0
}


def _ellipse_xy(mean: np.ndarray, cov: np.ndarray, scale: float, n: int = 72) -> np.ndarray:
    lam, vec = np.linalg.eigh(0.5 * (cov + cov.T))
    lam = np.clip(lam, 0.0, None)
    t = np.linspace(0, 2 * math.pi, n)
    circ = np.stack([np.cos(t), np.sin(t)])
    return (mean[:, None] + scale * vec @ (np.sqrt(lam)[:, None] * circ)).T


def _draw_box(ax, box, colour: str, lw: float = 1.2, ls: str = "-", alpha: float = 1.0) -> None:
    c = np.vstack([box.corners, box.corners[:1]])
    ax.plot(c[:, 0], c[:, 1], color=colour, lw=lw, ls=ls, alpha=alpha)


def _draw_step(ax, step: KStep, f_s: float, faint: bool) -> None:
    for i, box in enumerate(step.boxes):
        if faint:
            _draw_box(ax, box, "0.6", lw=0.7, ls=":", alpha=0.8)
            continue
        ell = _ellipse_xy(step.means[i], step.covariances[i], f_s)
        ax.plot(ell[:, 0], ell[:, 1], color="k", lw=0.6, alpha=0.6)
    if not faint and step.trimmed:  # the Eq. (13) boxes before joint trimming
        for raw in step.raw_boxes:
            _draw_box(ax, raw, "0.35", lw=0.6, ls="-.", alpha=0.8)


def _draw_object(ax, obj: ObjectDetection, f_s: float, history: bool, rank: int | None) -> None:
    if len(obj.xy):
        ax.scatter(obj.xy[:, 0], obj.xy[:, 1], s=1.0, c="0.55", lw=0, rasterized=True)
    kl = obj.kloop
    if kl is not None:
        if history:
            for st in kl.steps:
                if not st.accepted and (kl.step is not None or st is not kl.steps[-1]):
                    _draw_step(ax, st, f_s, faint=True)
        shown = kl.step
        if shown is None:  # ungraspable: show the last K tried in colour
            tried = [st for st in kl.steps if st.error is None]
            shown = tried[-1] if tried else None
        if shown is not None:
            _draw_step(ax, shown, f_s, faint=False)
            for i, box in enumerate(shown.boxes):
                if shown is not kl.step or i not in kl.candidates:
                    overl = any(i in pair for pair in shown.overlaps)
                    col = COLOURS["overlap"] if overl else COLOURS["too_wide"]
                    _draw_box(ax, box, col, ls="--")
    for c in obj.candidates:
        if obj.grasp is not None and c.box == obj.grasp.box:
            continue
        if not c.ik_success or c.d <= 0:
            col = COLOURS["unreachable"]
        elif not c.s_w:
            col = COLOURS["too_wide"]
        elif not c.s_o:
            col = COLOURS["overlap"]
        else:
            col = COLOURS["ok"]
        _draw_box(ax, c.box, col)
        ax.annotate(f"{c.d:.2f}", (c.box.x, c.box.y), fontsize=6, color=col, ha="center")
    if obj.grasp is not None:
        g = obj.grasp
        _draw_box(ax, g.box, COLOURS["chosen"], lw=2.2)
        v = g.box.v_min * 0.5 * g.H
        ax.plot([g.x - v[0], g.x + v[0]], [g.y - v[1], g.y + v[1]], color="tab:purple", lw=1.5)
        label = f"#{rank + 1} " if rank is not None else ""
        ax.annotate(
            f"{label}K={g.K} D={g.d:.3f}",
            (g.x, g.y),
            xytext=(4, 6),
            textcoords="offset points",
            fontsize=7,
            color=COLOURS["chosen"],
        )
    elif len(obj.points):
        c = obj.points[:, :2].mean(axis=0)
        ax.annotate("ungraspable", tuple(c), fontsize=7, color="tab:red", ha="center")


def plot_detection(
    result: DetectionResult | ObjectDetection,
    path: str | Path,
    *,
    f_s: float = 1.25,
    per_object: bool = False,
    history: bool = True,
    title: str | None = None,
    dpi: int = 150,
) -> Path:
    """Draw a detection to a PNG (matplotlib, Agg backend).

    Grey dots: the planar points the GMM saw; black: the f_s-scaled 1-σ ellipses
    of the accepted K; boxes: green = candidate meeting both criteria and
    reachable, orange = W > L_max, red = overlapping, grey = IK failed; thick
    blue = g_opt with its jaw closing axis (purple) and pick rank; dotted: boxes
    of the rejected K values (``history``); thin dash-dot: the Eq. (13) boxes
    before joint trimming (``GraspConfig.joint_trim``), when it was applied.

    Args:
        result: a :class:`DetectionResult` or one :class:`ObjectDetection`.
        path: output PNG file.
        per_object: one zoomed panel per object instead of one scene panel.
    Returns:
        The written path.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    if isinstance(result, ObjectDetection):
        objs, ranks = [result], {0: None}
    else:
        objs = list(result.objects)
        ranks = {i: None for i in range(len(objs))}
        for r, i in enumerate(result.order):
            ranks[i] = r
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if per_object and len(objs) > 1:
        n = len(objs)
        cols = min(n, 3)
        rows = math.ceil(n / cols)
        fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 4 * rows), squeeze=False)
        for k, ax in enumerate(axes.ravel()):
            if k >= n:
                ax.axis("off")
                continue
            o = objs[k]
            _draw_object(ax, o, f_s, history, ranks[k])
            ax.set_title(f"{o.key}: " + ("ok" if o.graspable else (o.reason or "")), fontsize=7)
            ax.set_aspect("equal", adjustable="datalim")
            ax.tick_params(labelsize=6)
    else:
        fig, ax = plt.subplots(figsize=(7, 5.5))
        for k, o in enumerate(objs):
            _draw_object(ax, o, f_s, history, ranks[k])
        from matplotlib.lines import Line2D

        labels = {
            "chosen": "g_opt (max D)",
            "ok": "candidate (S_W = S_O = 1)",
            "too_wide": "W > L_max (S_W = 0)",
            "overlap": "overlapping (S_O = 0)",
            "unreachable": "IK failed (D = 0)",
        }
        handles = [Line2D([], [], color=COLOURS[k], lw=2, label=v) for k, v in labels.items()]
        ax.legend(handles=handles, fontsize=7, loc="best")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x_B (m)")
        ax.set_ylabel("y_B (m)")
        ax.grid(alpha=0.3)
    fig.suptitle(title or "Manipulability–GMM grasp detection", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def plot_on_image(
    result: DetectionResult,
    path: str | Path,
    image: np.ndarray,
    intrinsics,
    T_base_cam: np.ndarray,
    *,
    pixels: list[np.ndarray] | None = None,
    title: str | None = None,
    dpi: int = 100,
) -> Path:
    """Draw a detection on the camera's colour image (registered to the depth) to a PNG.

    Each object's pixels (``pixels``: flat indices v·W + u per object, e.g.
    ``Segmentation.pixels``) are tinted in its own colour; the chosen grasp box
    (thick, at the object's top height) and the jaw closing line are projected
    into the image with the pinhole ``intrinsics`` from ^B T_C ``T_base_cam``
    (4, 4), labelled with the pick rank, K and D; an ungraspable object is
    labelled at its pixels' centre.

    Args:
        result: the :class:`DetectionResult` (objects in the order of ``pixels``).
        image: array, shape (H, W, 3), uint8.
    Returns:
        The written path.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    img = np.asarray(image)
    h, w = img.shape[:2]
    T_cam_base = np.linalg.inv(np.asarray(T_base_cam, dtype=float))
    cmap = plt.get_cmap("tab10")
    ranks = {i: r for r, i in enumerate(result.order)}
    fig = plt.figure(figsize=(w / dpi, h / dpi), dpi=dpi)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.imshow(img)
    if pixels is not None:
        tint = np.zeros((h * w, 4))
        for i, pix in enumerate(pixels):
            tint[np.asarray(pix, dtype=np.int64)] = (*cmap(i % 10)[:3], 0.5)
        ax.imshow(tint.reshape(h, w, 4))

    def project(xyz: np.ndarray) -> np.ndarray:
        p = np.c_[xyz, np.ones(len(xyz))] @ T_cam_base.T
        return intrinsics.project(p[:, :3])

    for i, o in enumerate(result.objects):
        colour = cmap(i % 10)
        if o.grasp is not None:
            g = o.grasp
            c = np.vstack([g.box.corners, g.box.corners[:1]])
            uv = project(np.c_[c, np.full(len(c), g.z_top)])
            ax.plot(uv[:, 0], uv[:, 1], color=colour, lw=2.5)
            ax.plot(uv[:, 0], uv[:, 1], color="white", lw=0.8)
            v = g.box.v_min * 0.5 * g.opening
            jaw = project(
                np.array([[g.x - v[0], g.y - v[1], g.z_top], [g.x + v[0], g.y + v[1], g.z_top]])
            )
            ax.plot(jaw[:, 0], jaw[:, 1], color="magenta", lw=1.5)
            ax.annotate(
                f"#{ranks[i] + 1} K={g.K} D={g.d:.3f}",
                tuple(uv[:-1].mean(axis=0)),
                xytext=(6, -8),
                textcoords="offset points",
                fontsize=9,
                color="white",
                bbox={"boxstyle": "round,pad=0.2", "fc": colour, "ec": "none", "alpha": 0.8},
            )
        elif pixels is not None and i < len(pixels) and len(pixels[i]):
            pix = np.asarray(pixels[i])
            ax.annotate(
                "ungraspable",
                (float(np.mean(pix % w)), float(np.mean(pix // w))),
                fontsize=9,
                color="white",
                ha="center",
                bbox={"boxstyle": "round,pad=0.2", "fc": "tab:red", "ec": "none", "alpha": 0.8},
            )
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.axis("off")
    if title:
        ax.text(8, 20, title, fontsize=10, color="white", bbox={"fc": "black", "alpha": 0.6})
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
