"""Instance scores of a segmentation against ground-truth labels (evaluation only).

:func:`score_instances` matches every object of a label image (a simulator's
segmentation render, or a data set's instance mask) with the segments of a
:class:`~gdil.perception.segmentation.Segmentation`:

- an object is **segmented individually** when one segment overlaps it with an
  intersection over union of at least ``iou`` (0.7);
- it is **over-segmented** when no segment holds 70 % of its pixels and two
  or more hold 15 % each (a bottle's cap apart from its shoulder);
- it is **merged** when the segment holding most of its pixels also holds most
  of another object's pixels;
- a segment is a **fixture reported as an object** when most of its pixels are
  a fixture's or the support's (the table, a bin, a wall, a mount), and
  **extra** when most are nothing labelled (background, the robot).

IoU counts only the pixels with depth (``valid``): a segmentation cannot
label a pixel the camera did not measure. Objects with fewer than
``min_pixels`` such pixels (hidden behind others, out of view) are left out
and counted as ``hidden``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InvalidInputError


@dataclass
class InstanceScore:
    """Per-object figures of one segmented image.

    Attributes:
        iou: object name -> IoU with its best-matching segment (0 if none overlaps).
        merged: objects whose main segment also holds most of another object.
        split: objects over-segmented (no segment holds 70 % of their pixels, two
            or more hold 15 % each).
        fixtures: indices of segments that are mostly a fixture or the support.
        extra: indices of segments that are mostly unlabelled pixels.
        hidden: objects with too few visible pixels to score.
        partial: object name -> whether its best segment is flagged partial.
    """

    iou: dict[str, float] = field(default_factory=dict)
    merged: list[str] = field(default_factory=list)
    split: list[str] = field(default_factory=list)
    fixtures: list[int] = field(default_factory=list)
    extra: list[int] = field(default_factory=list)
    hidden: list[str] = field(default_factory=list)
    partial: dict[str, bool] = field(default_factory=dict)

    def individual(self, threshold: float = 0.7) -> list[str]:
        """Objects segmented individually (IoU >= ``threshold``)."""
        return [n for n, v in self.iou.items() if v >= threshold]


def score_instances(
    segments,
    labels: np.ndarray,
    objects: dict[int, str],
    *,
    fixtures: dict[int, str] | None = None,
    valid: np.ndarray | None = None,
    min_pixels: int = 100,
    partial=None,
) -> InstanceScore:
    """Score ``segments`` against the label image ``labels`` (module doc).

    Args:
        segments: a :class:`~gdil.perception.segmentation.Segmentation` (its
            ``pixels``) or a list of flat pixel-index arrays.
        labels: (H, W) int label per pixel (e.g. body ids of
            :func:`gdil.sim.camera.render_segmentation`, or a data set's mask).
        objects: label -> object name, the objects to find.
        fixtures: label -> name of the support and the fixtures (never objects).
        valid: (H, W) bool, the pixels with depth (default: all).
        min_pixels: fewest valid pixels of an object that is scored.
        partial: per segment, its partial flag (default: the segmentation's own).
    """
    lab = np.asarray(labels)
    if lab.ndim != 2:
        raise InvalidInputError(f"labels must be 2-D (H, W), got shape {lab.shape}")
    flat = lab.ravel().astype(np.int64)
    pixels = list(getattr(segments, "pixels", segments))
    if partial is None:
        partial = list(getattr(segments, "partial", [False] * len(pixels)))
    ok = np.ones(flat.size, bool) if valid is None else np.asarray(valid, bool).ravel()
    if ok.size != flat.size:
        raise InvalidInputError(f"valid has {ok.size} pixels, labels {flat.size}")
    fixtures = fixtures or {}
    # one id per segment on a pixel grid (-1: no segment); segments do not overlap
    seg_id = np.full(flat.size, -1, np.int64)
    for i, p in enumerate(pixels):
        seg_id[np.asarray(p, dtype=np.int64)] = i
    n_seg = len(pixels)
    ids = np.array(sorted(objects), dtype=np.int64)
    score = InstanceScore()
    # contingency table objects x segments over valid pixels
    obj_index = np.full(int(max(flat.max(initial=0), ids.max(initial=0))) + 2, -1, np.int64)
    obj_index[ids] = np.arange(len(ids))
    o = np.where(flat >= 0, obj_index[np.maximum(flat, 0)], -1)
    o[~ok] = -1
    both = (o >= 0) & (seg_id >= 0)
    table = np.zeros((len(ids), n_seg), np.int64)
    np.add.at(table, (o[both], seg_id[both]), 1)
    obj_size = np.bincount(o[o >= 0], minlength=len(ids))
    seg_size = np.bincount(seg_id[(seg_id >= 0) & ok], minlength=n_seg)
    main = np.full(len(ids), -1)
    for k, lab_id in enumerate(ids):
        name = objects[int(lab_id)]
        if obj_size[k] < min_pixels:
            score.hidden.append(name)
            continue
        if n_seg == 0 or table[k].max() == 0:
            score.iou[name] = 0.0
            continue
        union = obj_size[k] + seg_size - table[k]
        iou = table[k] / np.maximum(union, 1)
        best = int(np.argmax(iou))
        score.iou[name] = float(iou[best])
        score.partial[name] = bool(partial[best]) if best < len(partial) else False
        j = int(np.argmax(table[k]))
        shares = table[k] / obj_size[k]
        if shares[j] < 0.7 and np.count_nonzero(shares >= 0.15) >= 2:
            score.split.append(name)
        if table[k, j] * 2 > obj_size[k]:
            main[k] = j
    for k, j in enumerate(main):
        if j < 0:
            continue
        others = [m for m in range(len(ids)) if m != k and main[m] == j]
        if others:
            score.merged.append(objects[int(ids[k])])
    # what each segment mostly is
    for i, p in enumerate(pixels):
        p = np.asarray(p, dtype=np.int64)
        p = p[ok[p]]
        if p.size == 0:
            score.extra.append(i)
            continue
        labs, cnt = np.unique(flat[p], return_counts=True)
        top = int(labs[np.argmax(cnt)])
        if top in objects:
            continue
        (score.fixtures if top in fixtures else score.extra).append(i)
    return score


__all__ = ["InstanceScore", "score_instances"]
