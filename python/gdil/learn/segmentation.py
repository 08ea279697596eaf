"""Automatic segmentation of a teaching recording into the task's segments (issue 17).

A person teaching a pick-and-place moves the hand in strokes: quick, bell-shaped
speed profiles separated by slow-downs or pauses (Flash & Hogan's minimum-jerk model of
reaching). :func:`segment` finds them and names the six segments of spec §4.1:

1. **Signals.** TCP positions (from tf or FK) and the gripper width are smoothed with a
   Savitzky–Golay filter (``smooth_window`` s, cubic) and differentiated once.
2. **Gripper events.** Stretches where the width changes faster than
   ``width_speed`` and by more than ``event_width`` in all are closing or opening
   events. They split the grasp from the place: one close, later one open, exactly.
3. **Strokes.** The hand moves where its speed exceeds ``still_speed``; a moving
   stretch is split again at deep speed minima (below ``dip_ratio`` times the smaller
   neighbouring peak: a slow-down without a stop). Strokes shorter than
   ``min_stroke_time`` or ``min_stroke_length`` are noise. The onset and the end of a
   stroke are extrapolated from the threshold crossing to zero speed along the
   quadratic rise of a minimum-jerk profile (``t₀ = t_c − 2v/|a|``), which removes most
   of the threshold's delay.
4. **Names.** A stroke is *vertical* when its horizontal travel is at most
   ``vertical_ratio`` times its vertical travel. The vertical downward strokes just
   before the close, over the grasp point (within ``over_radius``), are the **grasp
   descent**, everything before them the **approach**; the vertical upward strokes just
   after the close the **lift**; the vertical downward strokes just before the open, over
   the release point, the **place**, and the strokes between lift and place the
   **transport** (with any overshoot and its correction); the vertical upward strokes
   just after the open the **retreat**. Pauses between segments belong to neither; a
   hesitation inside a segment stays in it.

Users can pass their own time marks instead (``marks``). A recording that cannot be
segmented raises :class:`SegmentationError` with the reason: no gripper event, a single
event, motion too short, gaps in the stamps, non-monotonic time, or a segment that is
not there (no vertical descent before the grasp, ...).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import InvalidInputError
from .demos import SEGMENTS
from .recording import Recording

__all__ = [
    "GripperAction",
    "SegmentationConfig",
    "SegmentationError",
    "Segmentation",
    "Stroke",
    "segment",
]


class SegmentationError(InvalidInputError):
    """A recording cannot be segmented; ``reason`` says why (shown to the user)."""

    def __init__(self, recording: str, reason: str) -> None:
        self.recording = recording
        self.reason = reason
        super().__init__(f"recording {recording!r} refused: {reason}")


@dataclass(frozen=True)
class SegmentationConfig:
    """Settings of :func:`segment` (defaults suit 30–1000 Hz Panda recordings).

    Attributes:
        smooth_window: Savitzky–Golay window (s) of positions and width.
        still_speed: the hand is still below this TCP speed (m/s).
        dip_ratio: a speed minimum below this fraction of the smaller neighbouring
            peak splits a moving stretch into two strokes.
        min_stroke_time, min_stroke_length: shorter strokes (s, m) are noise.
        vertical_ratio: a stroke is vertical when horizontal travel ≤ this × vertical.
        over_radius: the vertical strokes of the descent, lift, place and retreat stay
            over the grasp (release) point: both their ends within this horizontal
            distance (m) of the TCP at the gripper event.
        width_speed: the fingers move when the width changes faster (m/s).
        event_width: a gripper event changes the width by at least this (m).
        max_gap: the largest step between stamps (s) before a recording is refused.
        min_duration: the shortest recording (s).
        min_travel: the shortest TCP path over the recording (m).
        onset_extrapolation: extrapolate stroke onsets/ends to zero speed (True) or
            cut at the threshold crossings (False).
    """

    smooth_window: float = 0.1
    still_speed: float = 0.005
    dip_ratio: float = 0.2
    min_stroke_time: float = 0.1
    min_stroke_length: float = 0.005
    vertical_ratio: float = 0.5
    over_radius: float = 0.03
    width_speed: float = 0.02
    event_width: float = 0.005
    max_gap: float = 0.1
    min_duration: float = 1.0
    min_travel: float = 0.1
    onset_extrapolation: bool = True

    def __post_init__(self) -> None:
        for k in (
            "smooth_window",
            "still_speed",
            "min_stroke_time",
            "min_stroke_length",
            "vertical_ratio",
            "over_radius",
            "width_speed",
            "event_width",
            "max_gap",
            "min_duration",
            "min_travel",
        ):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise InvalidInputError(f"SegmentationConfig.{k}: must be > 0, got {v!r}")
        if not 0 <= self.dip_ratio < 1:
            raise InvalidInputError(
                f"SegmentationConfig.dip_ratio: must be in [0, 1), got {self.dip_ratio!r}"
            )


@dataclass(frozen=True)
class Stroke:
    """One stroke of the hand: times (s), sample range [i0, i1] and its travel (3,)."""

    t0: float
    t1: float
    i0: int
    i1: int
    travel: np.ndarray

    def vertical(self, ratio: float) -> int:
        """+1 vertical upward, −1 vertical downward, 0 not vertical."""
        h, v = float(np.hypot(self.travel[0], self.travel[1])), float(self.travel[2])
        if v == 0 or h > ratio * abs(v):
            return 0
        return 1 if v > 0 else -1


@dataclass(frozen=True)
class GripperAction:
    """A closing or opening of the gripper between ``t0`` and ``t1`` (s)."""

    action: str
    t0: float
    t1: float
    width_before: float
    width_after: float


@dataclass(frozen=True)
class Segmentation:
    """Where the segments of one recording are.

    Attributes:
        boundaries: ``{segment: (start, end)}`` in seconds, in :data:`SEGMENTS` order.
        events: the gripper actions found (empty with marks).
        strokes: the strokes found (empty with marks).
        source: ``"detected"`` or ``"marks"``.
    """

    boundaries: dict[str, tuple[float, float]]
    events: list[GripperAction] = field(default_factory=list)
    strokes: list[Stroke] = field(default_factory=list)
    source: str = "detected"


# ------------------------------------------------------------------ checks


def _check_stamps(rec: Recording, cfg: SegmentationConfig) -> None:
    t = rec.t
    if len(t) < 3:
        raise SegmentationError(rec.name, f"motion too short: {len(t)} sample(s)")
    dt = np.diff(t)
    if (dt <= 0).any():
        k = int(np.flatnonzero(dt <= 0)[0])
        raise SegmentationError(
            rec.name,
            f"non-monotonic time: stamp {k + 1} ({t[k + 1]:.3f} s) is not after stamp {k} "
            f"({t[k]:.3f} s); record with monotonic stamps or sort the samples",
        )
    if dt.max() > cfg.max_gap:
        k = int(np.argmax(dt))
        raise SegmentationError(
            rec.name,
            f"gap in the stamps: {dt[k]:.3f} s without samples after {t[k]:.3f} s "
            f"(max_gap {cfg.max_gap} s); samples were lost",
        )
    if rec.duration < cfg.min_duration:
        raise SegmentationError(
            rec.name,
            f"motion too short: {rec.duration:.2f} s (min_duration {cfg.min_duration} s)",
        )


def _savgol(x: np.ndarray, dt: float, window: float, deriv: int) -> np.ndarray:
    """Savitzky–Golay smoothing (deriv 0) or first derivative (deriv 1) along axis 0:
    a cubic least-squares fit over ``window`` seconds around every sample; the first
    and last half-windows use the fit of the first (last) full window."""
    x = np.asarray(x, dtype=np.float64)
    n = max(5, int(round(window / dt)) | 1)
    n = min(n, len(x) if len(x) % 2 else len(x) - 1)
    order = min(3, n - 1)
    half = n // 2
    u = np.arange(-half, half + 1, dtype=np.float64)
    V = u[:, None] ** np.arange(order + 1)[None, :]  # (n, order+1)
    pinv = np.linalg.pinv(V)  # rows: coefficients of the fitted polynomial
    flat = x.reshape(len(x), -1)
    out = np.empty_like(flat)
    coef = pinv[deriv] * (1.0 if deriv == 0 else 1.0 / dt)
    for j in range(flat.shape[1]):
        out[half : len(x) - half, j] = np.convolve(flat[:, j], coef[::-1], mode="valid")
    # Edges: evaluate the end windows' polynomials at the edge samples.
    powers = np.arange(order + 1)
    for sl, uu in ((slice(0, n), u[:half]), (slice(len(x) - n, len(x)), u[half + 1 :])):
        c = pinv @ flat[sl]  # (order+1, k)
        if deriv == 0:
            B = uu[:, None] ** powers[None, :]
        else:
            B = (
                np.where(
                    powers[None, :] > 0,
                    powers[None, :] * uu[:, None] ** np.maximum(powers - 1, 0)[None, :],
                    0.0,
                )
                / dt
            )
        rows = np.arange(half) if sl.start == 0 else np.arange(len(x) - half, len(x))
        out[rows] = B @ c
    return out.reshape(x.shape)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive index ranges where ``mask`` is True."""
    m = np.r_[False, mask, False].astype(np.int8)
    d = np.diff(m)
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), stops.tolist(), strict=True))


def _gripper_actions(
    t: np.ndarray, w: np.ndarray, dt: float, cfg: SegmentationConfig
) -> list[GripperAction]:
    ws = _savgol(w, dt, cfg.smooth_window, 0)
    wv = _savgol(w, dt, cfg.smooth_window, 1)
    runs = _runs(np.abs(wv) > cfg.width_speed)
    merged: list[list[int]] = []
    for a, b in runs:  # the fingers may stall for a moment on the object
        if merged and t[a] - t[merged[-1][1]] < 0.1:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    out = []
    pad = max(1, int(round(0.05 / dt)))
    for a, b in merged:
        before = float(np.median(ws[max(0, a - pad) : a + 1]))
        after = float(np.median(ws[b : b + pad + 1]))
        if abs(after - before) >= cfg.event_width:
            kind = "close" if after < before else "open"
            out.append(GripperAction(kind, float(t[a]), float(t[b]), before, after))
    return out


def _strokes(
    t: np.ndarray, P: np.ndarray, dt: float, cfg: SegmentationConfig
) -> tuple[list[Stroke], np.ndarray]:
    V = _savgol(P, dt, cfg.smooth_window, 1)
    speed = np.linalg.norm(V, axis=1)
    acc = np.gradient(speed, t)
    pieces: list[tuple[int, int]] = []
    for a, b in _runs(speed > cfg.still_speed):
        cuts = [a]
        if cfg.dip_ratio > 0 and b - a > 4:
            s = speed[a : b + 1]
            mins = np.flatnonzero((s[1:-1] < s[:-2]) & (s[1:-1] <= s[2:])) + 1
            for i in mins:
                left, right = s[cuts[-1] - a : i].max(), s[i:].max()
                if s[i] < cfg.dip_ratio * min(left, right):
                    cuts.append(a + int(i))
        cuts.append(b)
        pieces += list(zip(cuts[:-1], cuts[1:], strict=True))
    kept = []
    for i0, i1 in pieces:
        length = float(np.sum(np.linalg.norm(np.diff(P[i0 : i1 + 1], axis=0), axis=1)))
        if t[i1] - t[i0] >= cfg.min_stroke_time and length >= cfg.min_stroke_length:
            kept.append((i0, i1))

    def rest(a: int, b: int) -> float:
        """Where the hand rests between samples a and b: the speed minimum of a short
        stop (two strokes meeting), the middle of a pause."""
        if t[b] - t[a] < 0.3:
            return float(t[a + int(np.argmin(speed[a : b + 1]))])
        return 0.5 * float(t[a] + t[b])

    strokes = []
    for k, (i0, i1) in enumerate(kept):
        t0, t1 = float(t[i0]), float(t[i1])
        if cfg.onset_extrapolation:
            # Min-jerk speed rises as (t − t₀)²: v/v' = (t − t₀)/2 at the crossing;
            # never back past where the hand rested before (after) the stroke.
            lo = rest(kept[k - 1][1], i0) if k > 0 else float(t[0])
            hi = rest(i1, kept[k + 1][0]) if k + 1 < len(kept) else float(t[-1])
            peak = speed[i0 : i1 + 1].max()
            if acc[i0] > 0 and speed[i0] < 0.5 * peak:
                t0 = max(lo, t0 - min(2 * speed[i0] / acc[i0], 0.2))
            if acc[i1] < 0 and speed[i1] < 0.5 * peak:
                t1 = min(hi, t1 + min(2 * speed[i1] / -acc[i1], 0.2))
        strokes.append(Stroke(float(t0), float(t1), i0, i1, P[i1] - P[i0]))
    return strokes, speed


def _run(
    strokes: list[Stroke],
    P: np.ndarray,
    sign: int,
    at: np.ndarray,
    cfg: SegmentationConfig,
    from_end: bool,
) -> list[Stroke]:
    """The consecutive vertical strokes of direction ``sign`` at one end of ``strokes``
    that stay over the point ``at`` (3,) (horizontally within ``cfg.over_radius``)."""
    seq = strokes[::-1] if from_end else strokes
    out = []
    for s in seq:
        far = max(np.hypot(*(P[i, :2] - at[:2])) for i in (s.i0, s.i1))
        if s.vertical(cfg.vertical_ratio) != sign or far > cfg.over_radius:
            break
        out.append(s)
    return out[::-1] if from_end else out


def _detect(rec: Recording, P: np.ndarray, cfg: SegmentationConfig) -> Segmentation:
    t = rec.t
    dt = float(np.median(np.diff(t)))
    travel = float(
        np.sum(np.linalg.norm(np.diff(_savgol(P, dt, cfg.smooth_window, 0), axis=0), axis=1))
    )
    if travel < cfg.min_travel:
        raise SegmentationError(
            rec.name,
            f"motion too short: the TCP travels {travel:.3f} m (min_travel {cfg.min_travel} m)",
        )
    events = _gripper_actions(t, rec.gripper_width, dt, cfg)
    if not events:
        w = rec.gripper_width
        raise SegmentationError(
            rec.name,
            f"no gripper event: the width stays within {w.min():.4f}–{w.max():.4f} m "
            f"(an event changes it by ≥ {cfg.event_width} m); record the gripper, or pass marks",
        )
    kinds = [e.action for e in events]
    if len(events) == 1:
        e = events[0]
        raise SegmentationError(
            rec.name,
            f"a single gripper event ({e.action} at {e.t0:.2f} s): a pick-and-place needs a "
            "close and, later, an open",
        )
    if kinds != ["close", "open"]:
        desc = ", ".join(f"{e.action} at {e.t0:.2f} s" for e in events)
        raise SegmentationError(
            rec.name,
            f"gripper events {desc}: expected one close then one open (one pick-and-place "
            "per recording); split the recording or pass marks",
        )
    close, open_ = events
    strokes, _ = _strokes(t, P, dt, cfg)
    # Strokes are sorted by their midpoints against the events' midpoints: robust to
    # a fraction of a second of disagreement between the two signals' edges.
    mc, mo = 0.5 * (close.t0 + close.t1), 0.5 * (open_.t0 + open_.t1)
    at_grasp = P[min(int(np.searchsorted(t, mc)), len(t) - 1)]
    at_release = P[min(int(np.searchsorted(t, mo)), len(t) - 1)]
    mid = [0.5 * (s.t0 + s.t1) for s in strokes]
    before = [s for s, m in zip(strokes, mid, strict=True) if m < mc]
    between = [s for s, m in zip(strokes, mid, strict=True) if mc <= m < mo]
    after = [s for s, m in zip(strokes, mid, strict=True) if m >= mo]

    def need(run: list[Stroke], what: str) -> list[Stroke]:
        if not run:
            raise SegmentationError(rec.name, what)
        return run

    descent = need(
        _run(before, P, -1, at_grasp, cfg, True),
        f"no vertical descent before the gripper closed at {close.t0:.2f} s",
    )
    approach = need(
        before[: len(before) - len(descent)],
        f"no approach before the descent at {descent[0].t0:.2f} s",
    )
    lift = need(
        _run(between, P, +1, at_grasp, cfg, False),
        f"no vertical lift after the gripper closed at {close.t1:.2f} s",
    )
    place = need(
        _run(between[len(lift) :], P, -1, at_release, cfg, True),
        f"no vertical place descent before the gripper opened at {open_.t0:.2f} s",
    )
    transport = need(
        between[len(lift) : len(between) - len(place)],
        "no transport between the lift and the place descent",
    )
    retreat = need(
        _run(after, P, +1, at_release, cfg, False),
        f"no vertical retreat after the gripper opened at {open_.t1:.2f} s",
    )
    runs = (approach, descent, lift, transport, place, retreat)
    bounds = {name: (run[0].t0, run[-1].t1) for name, run in zip(SEGMENTS, runs, strict=True)}
    return Segmentation(bounds, list(events), strokes, "detected")


def _from_marks(rec: Recording, marks: object) -> Segmentation:
    t = rec.t
    if isinstance(marks, Mapping):
        missing = [s for s in SEGMENTS if s not in marks]
        if missing:
            raise InvalidInputError(
                f"marks: missing segment(s) {missing}; give (start, end) for each of {SEGMENTS}"
            )
        pairs = [tuple(map(float, marks[s])) for s in SEGMENTS]
    elif isinstance(marks, Sequence) and len(marks) == len(SEGMENTS) + 1:
        b = [float(x) for x in marks]
        pairs = list(zip(b[:-1], b[1:], strict=True))
    else:
        raise InvalidInputError(
            f"marks: give {{segment: (start, end)}} for {SEGMENTS} or {len(SEGMENTS) + 1} "
            f"increasing boundary times, got {marks!r}"
        )
    prev = -np.inf
    for name, (a, b) in zip(SEGMENTS, pairs, strict=True):
        if not (t[0] <= a < b <= t[-1] + 1e-9) or a < prev - 1e-9:
            raise InvalidInputError(
                f"marks: segment {name!r} ({a}, {b}) must be increasing, after the previous "
                f"segment and inside the recording [{t[0]:.3f}, {t[-1]:.3f}] s"
            )
        if np.count_nonzero((t >= a) & (t <= b)) < 3:
            raise InvalidInputError(f"marks: segment {name!r} ({a}, {b}) holds < 3 samples")
        prev = b
    return Segmentation(dict(zip(SEGMENTS, pairs, strict=True)), source="marks")


def segment(
    recording: Recording,
    config: SegmentationConfig | None = None,
    *,
    robot: Any = None,
    marks: object = None,
) -> Segmentation:
    """Find the six segments of a teaching recording (see the module docs).

    Args:
        recording: a :class:`~gdil.learn.recording.Recording`.
        config: :class:`SegmentationConfig`.
        robot: the robot model for the TCP when the recording has no tf (e.g.
            :func:`gdil.robot.franka.panda`).
        marks: the user's own segment times instead of detection: ``{segment:
            (start, end)}`` or the 7 boundaries of contiguous segments (s).

    Raises:
        SegmentationError: the recording is refused; ``.reason`` says why.
    """
    if not isinstance(recording, Recording):
        raise InvalidInputError(f"recording: must be a Recording, got {type(recording).__name__}")
    cfg = config or SegmentationConfig()
    _check_stamps(recording, cfg)
    if marks is not None:
        return _from_marks(recording, marks)
    if robot is None and recording.tcp is None:
        raise InvalidInputError(
            f"robot: recording {recording.name!r} has no tool-frame poses; pass the robot "
            "model (e.g. gdil.robot.franka.panda()) for the TCP by forward kinematics"
        )
    P = recording.tcp_poses(robot)[:, :3, 3]
    return _detect(recording, P, cfg)
