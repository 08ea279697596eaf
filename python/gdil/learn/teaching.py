"""From teaching recordings to per-segment demonstrations (issue 17, ``gdil teach``).

:func:`teach` reads kinesthetic-teaching recordings (bags or CSV,
:mod:`gdil.learn.recording`), segments each one into approach, grasp descent, lift,
transport, place and retreat (:mod:`gdil.learn.segmentation`), and writes

* ``DIR/<segment>/<recording-stem>.npz``: one :class:`gdil.demos.Demonstration` per
  segment and recording (TCP positions and orientations, times from 0), the format
  :func:`gdil.demos.load_dir` reads and :func:`load_demonstration_set` reads back as a
  whole ``{segment: [Demonstration, ...]}`` set for :meth:`gdil.TSRIL.fit` and the
  main job (``gdil demo --demos DIR``);
* ``DIR/plots/<recording-stem>.png``: the TCP path coloured by segment, the gripper
  width, the TCP height and speed with every stroke, event and boundary marked (for a
  refused recording too, with where the missing segment was searched);
* ``DIR/teach.json``: per recording the boundaries, the gripper events (start and end),
  the strokes with the segment each was given, or the reason it was refused. Edited,
  it can be passed back as the marks of a rerun (``gdil teach --marks DIR/teach.json``).

A recording that cannot be segmented is refused with its reason and the others are
still used; a refused recording's demonstrations from an earlier run are removed, so
that the directory always matches the last run.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InvalidInputError
from ..geometry import _quat_from_matrix
from .demos import SEGMENTS, Demonstration, load_dir, save
from .recording import Recording, read_recording
from .segmentation import Segmentation, SegmentationConfig, SegmentationError, segment
from .teaching_plot import plot_recording

__all__ = [
    "TeachResult",
    "demonstrations_from",
    "load_demonstration_set",
    "teach",
]


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z) of rotation matrices (n, 3, 3), sign-continuous."""
    q = np.stack([_quat_from_matrix(r) for r in R])
    flip = np.cumprod(np.r_[1.0, np.sign(np.sum(q[1:] * q[:-1], axis=1) + 1e-300)])
    return q * flip[:, None]


def demonstrations_from(
    recording: Recording,
    segmentation: Segmentation,
    robot: Any,
    *,
    cut_pauses: float | None = 0.1,
) -> dict[str, Demonstration]:
    """One :class:`Demonstration` per segment: the TCP samples inside its (start, end).

    Times start at 0 in every segment; orientations are unit quaternions (w, x, y, z).

    ``cut_pauses``: a pause longer than this (s) *inside* a segment, between two of its
    detected strokes (a hesitation), is cut out and the later samples are moved back in
    time by its length; ``None`` keeps it. A hesitation left in would be learned: DTW
    aligns the other demonstrations onto the reference's time axis (the median-length
    one, which may be the hesitating take), and the DMP then stops halfway every time
    (``benches/teach_eval.py --generalise``). User marks have no strokes: nothing is cut.
    """
    T = recording.tcp_poses(robot)
    t = recording.t
    out = {}
    for name, (a, b) in segmentation.boundaries.items():
        keep = (t >= a - 1e-9) & (t <= b + 1e-9)
        shift = np.zeros(len(t))
        inside = [s for s in segmentation.strokes if s.t0 >= a - 1e-9 and s.t1 <= b + 1e-9]
        if cut_pauses is not None:
            for s0, s1 in zip(inside, inside[1:], strict=False):
                if s1.t0 - s0.t1 > cut_pauses:
                    keep &= ~((t > s0.t1) & (t < s1.t0))
                    shift[t >= s1.t0] += s1.t0 - s0.t1
        idx = np.flatnonzero(keep)
        if len(idx) < 3:
            raise SegmentationError(
                recording.name, f"segment {name!r} ({a:.2f}–{b:.2f} s) holds < 3 samples"
            )
        ti = t[idx] - shift[idx]
        out[name] = Demonstration(
            ti - ti[0],
            T[idx, :3, 3],
            _quat_wxyz(T[idx, :3, :3]),
            name=f"{recording.name}:{name}",
        )
    return out


def load_demonstration_set(directory: str | Path) -> dict[str, list[Demonstration]]:
    """Read ``DIR/<segment>/*.npz`` (as written by :func:`teach`) for every segment.

    Raises:
        FileNotFoundError: ``directory`` does not exist.
        InvalidInputError: a segment folder is missing or empty.
    """
    d = Path(directory)
    if not d.is_dir():
        raise FileNotFoundError(f"demos: {d} is not a directory")
    missing = [s for s in SEGMENTS if not (d / s).is_dir()]
    if missing:
        raise InvalidInputError(
            f"demos: {d} has no folder for segment(s) {missing}; it needs one per segment "
            f"({', '.join(SEGMENTS)}) with .npz demonstrations, as gdil teach writes"
        )
    return {s: load_dir(d / s) for s in SEGMENTS}


@dataclass
class TeachResult:
    """What :func:`teach` did.

    Attributes:
        demonstrations: ``{segment: [Demonstration, ...]}`` of the accepted recordings.
        segmentations: ``{recording name: Segmentation}`` of the accepted recordings.
        refused: ``{recording name: reason}``.
        written: the demonstration files written.
        plots: the plots written.
        removed: stale demonstration files of refused recordings that were removed.
        partial: ``{recording name: Segmentation}``: what was found in each recording
            refused by the segmentation (strokes, events, where the missing segment
            was searched).
    """

    demonstrations: dict[str, list[Demonstration]] = field(default_factory=dict)
    segmentations: dict[str, Segmentation] = field(default_factory=dict)
    refused: dict[str, str] = field(default_factory=dict)
    written: list[Path] = field(default_factory=list)
    plots: list[Path] = field(default_factory=list)
    removed: list[Path] = field(default_factory=list)
    partial: dict[str, Segmentation] = field(default_factory=dict)

    @property
    def accepted(self) -> list[str]:
        return list(self.segmentations)

    def report(self) -> str:
        """A Markdown summary: one row per recording."""
        lines = [
            "| recording | result | " + " | ".join(SEGMENTS) + " |",
            "|---|---|" + "---|" * len(SEGMENTS),
        ]
        for name, seg in self.segmentations.items():
            cells = [f"{a:.2f}–{b:.2f}" for a, b in seg.boundaries.values()]
            lines.append(f"| {name} | {seg.source} | " + " | ".join(cells) + " |")
        for name, reason in self.refused.items():
            lines.append(f"| {name} | refused: {reason} |" + " |" * len(SEGMENTS))
        n = len(self.segmentations)
        lines += ["", f"{n} recording(s) accepted, {len(self.refused)} refused (times in s)."]
        if 0 < n < 2:
            lines.append("TS-RIL needs at least 2 demonstrations per segment: record more.")
        return "\n".join(lines)


def _events_json(seg: Segmentation) -> dict[str, Any]:
    """The gripper events (used and set aside) and the named strokes, for teach.json."""

    def ev(es: list[Any]) -> list[dict[str, Any]]:
        return [{"action": e.action, "start": round(e.t0, 4), "end": round(e.t1, 4)} for e in es]

    out: dict[str, Any] = {"gripper_events": ev(seg.events)}
    if seg.ignored_events:
        out["ignored_gripper_events"] = ev(seg.ignored_events)
    if seg.strokes:
        out["strokes"] = [
            {
                "start": round(s.t0, 4),
                "end": round(s.t1, 4),
                "segment": s.segment,
                "length_m": round(s.length, 4),
            }
            for s in seg.strokes
        ]
    return out


def _teach_entry(entry: object) -> bool:
    """``entry`` is a recording's entry of a teach.json."""
    return isinstance(entry, Mapping) and ("boundaries" in entry or "refused" in entry)


def _marks_of(entry: object) -> object:
    """Marks for one recording: as given, or the boundaries of its teach.json entry (so
    that an edited teach.json can be passed back as ``--marks``); None for a refused
    recording's entry."""
    return entry.get("boundaries") if _teach_entry(entry) else entry  # type: ignore[union-attr]


def _atomic_json(path: Path, obj: object) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(obj, indent=2) + "\n")
    os.replace(tmp, path)


def teach(
    recordings: Sequence[str | Path | Recording],
    out_dir: str | Path | None = None,
    *,
    robot: Any,
    config: SegmentationConfig | None = None,
    marks: Mapping[str, object] | None = None,
    plots: bool = True,
    read_options: Mapping[str, Any] | None = None,
    cut_pauses: float | None = 0.1,
) -> TeachResult:
    """Segment teaching recordings into demonstrations, and write them to ``out_dir``.

    Args:
        recordings: file paths (bags, ROS 2 bag directories, CSV) or Recordings.
        out_dir: where to write (see the module docs); ``None`` = only return them.
        config: :class:`SegmentationConfig`.
        robot: the robot model for FK (e.g. :func:`gdil.robot.franka.panda`).
        marks: ``{recording name (file stem): marks}``: the user's own segment times
            for those recordings (see :func:`gdil.learn.segmentation.segment`); an
            entry may also be the recording's entry of a ``teach.json`` (its
            ``boundaries`` are used, a refused entry is detected again).
        plots: write one PNG per recording.
        read_options: keyword arguments of :func:`read_recording` (topics, joint names).
        cut_pauses: hesitations inside a segment longer than this (s) are cut out of
            its demonstration (see :func:`demonstrations_from`); None keeps them.

    Returns:
        :class:`TeachResult`. Unreadable or unsegmentable recordings are in
        ``refused`` with the reason; nothing raises for one bad recording.
    """
    if robot is None or not hasattr(robot, "fk"):
        raise InvalidInputError("robot: needs the robot model (e.g. gdil.robot.franka.panda())")
    cfg = config or SegmentationConfig()
    marks = dict(marks or {})
    res = TeachResult()
    recs: list[tuple[str, Recording | None, str | None]] = []
    for r in recordings:
        if isinstance(r, Recording):
            recs.append((r.name, r, None))
            continue
        p = Path(r)
        try:
            recs.append((p.stem, read_recording(p, **dict(read_options or {})), None))
        except (InvalidInputError, FileNotFoundError) as exc:
            recs.append((p.stem, None, str(exc)))
    names = [n for n, _, _ in recs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InvalidInputError(
            f"recordings: several recordings are named {dup}; the demonstrations are named "
            "after the file stem, so rename the files"
        )
    # teach.json entries of recordings not given this time are left alone
    unknown = sorted(k for k in set(marks) - set(names) if not _teach_entry(marks[k]))
    if unknown:
        raise InvalidInputError(f"marks: no recording named {unknown}; recordings: {names}")
    out = None if out_dir is None else Path(out_dir)
    if out is not None:
        for s in SEGMENTS:
            (out / s).mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {}
    for name, rec, read_error in recs:
        seg = partial = None
        if rec is None:
            res.refused[name] = read_error or "unreadable"
        else:
            try:
                seg = segment(rec, cfg, robot=robot, marks=_marks_of(marks.get(name)))
                demos = demonstrations_from(rec, seg, robot, cut_pauses=cut_pauses)
            except SegmentationError as exc:
                res.refused[name] = exc.reason
                seg, partial = None, exc.partial
            except InvalidInputError as exc:  # bad marks
                res.refused[name] = str(exc)
                seg = None
        if seg is None:
            summary[name] = {"refused": res.refused[name]}
            if partial is not None:
                res.partial[name] = partial
                summary[name].update(_events_json(partial))
                summary[name]["searched"] = {
                    k: [round(a, 4), round(b, 4)] for k, (a, b) in partial.looked.items()
                }
            if out is not None:
                for s in SEGMENTS:
                    stale = out / s / f"{name}.npz"
                    if stale.exists():
                        stale.unlink()
                        res.removed.append(stale)
        else:
            res.segmentations[name] = seg
            for s, dm in demos.items():
                res.demonstrations.setdefault(s, []).append(dm)
                if out is not None:
                    res.written.append(save(dm, out / s / f"{name}.npz", overwrite=True))
            summary[name] = {
                "source": seg.source,
                "boundaries": {
                    k: [round(a, 4), round(b, 4)] for k, (a, b) in seg.boundaries.items()
                },
                **_events_json(seg),
            }
        if out is not None and plots and rec is not None:
            (out / "plots").mkdir(exist_ok=True)
            res.plots.append(
                plot_recording(
                    rec,
                    seg or partial,
                    robot,
                    out / "plots" / f"{name}.png",
                    res.refused.get(name),
                    config=cfg,
                )
            )
    if out is not None:
        _atomic_json(out / "teach.json", summary)
    return res
