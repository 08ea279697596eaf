"""Automatic segmentation of a teaching recording into the task's segments (issues 17, 22).

A person teaching a pick-and-place moves the hand in strokes: quick, bell-shaped
speed profiles separated by slow-downs or pauses (Flash & Hogan's minimum-jerk model of
reaching), and corrects, blends and hesitates on the way. :func:`segment` finds the
strokes and names the six segments of spec §4.1:

1. **Signals.** TCP positions (from tf or FK) and the gripper width are smoothed with a
   Savitzky–Golay filter (``smooth_window`` s, cubic) and differentiated once.
2. **Gripper events.** Stretches where the width changes faster than ``width_speed``
   (same-direction stretches less than ``event_merge`` s apart are one event: a slow
   close that stalls on the object) and by more than ``event_width`` in all are closing
   or opening events; each runs from where the width leaves its level before to where it
   reaches its level after (a close over 0.5–1 s is one event, whatever the hand does
   meanwhile). An open before the first close (the operator readying the gripper) and a
   close after the last open are set aside (:attr:`Segmentation.ignored_events`); what
   is left must be one close, then one open.
3. **Strokes.** The hand moves where its speed exceeds ``still_speed``; a moving
   stretch is split at deep speed minima (below ``dip_ratio`` times the smaller
   neighbouring peak: a slow-down without a stop) and at changes of direction: where
   the path turns by more than ``corner_angle`` degrees (both sides at least
   ``corner_length`` long, Douglas–Peucker style), split at the instant the velocity
   points half-way between the two directions, so that an approach blended into the
   descent without a pause is still two strokes. Strokes shorter than
   ``min_stroke_time`` or ``min_stroke_length`` are noise. Onsets and ends at the speed
   threshold are extrapolated to zero speed along a minimum-jerk profile through the
   threshold crossing and the movement's speed peak, which removes most of the
   threshold's delay (a slow correction's most of all).
4. **Names.** A stroke is *vertical* when its horizontal travel is at most
   ``vertical_ratio`` times its vertical travel, *over* the grasp (release) point when
   both its ends are within ``over_radius`` of it horizontally, and a *correction* of a
   stroke when it is shorter than ``correction_length`` or than ``correction_fraction``
   of that stroke, whatever its direction. The **grasp descent** is the last vertical
   downward stroke over the grasp point before the close after which the hand makes only
   corrections of it (a 6 mm overshoot and its way back up, say), with the vertical
   downward strokes over the grasp point just before it (a descent in several strokes,
   with corrections between them, but not a much longer one: the vertical end of an
   approach from straight above); everything earlier is the **approach** (small strokes
   before its first real one, a jerk of the operator's hand, are left out). The **lift**
   mirrors the descent after the close (vertical upward, over the grasp point, with any
   corrections before it and after it); the **place** and the **retreat** are the same
   around the open, over the release point, and the **transport** is everything between
   lift and place (with any overshoot and its correction). Pauses between segments
   belong to neither; a hesitation inside a segment stays in it.

Users can pass their own time marks instead (``marks``). A recording that cannot be
segmented raises :class:`SegmentationError` with the reason: no close or no open of the
gripper, two closes, motion too short, gaps in the stamps, non-monotonic time, or a
segment that is not there (no vertical descent before the close, ...), named; its
:attr:`~SegmentationError.partial` holds the strokes and events found and the stretch
of time searched, which ``gdil teach`` plots.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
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


@dataclass(frozen=True)
class SegmentationConfig:
    """Settings of :func:`segment` (defaults suit 30–1000 Hz Panda recordings).

    Attributes:
        smooth_window: Savitzky–Golay window (s) of positions and width.
        still_speed: the hand is still below this TCP speed (m/s).
        dip_ratio: a speed minimum below this fraction of the smaller neighbouring
            peak splits a moving stretch into two strokes.
        corner_angle: a moving stretch whose path turns by more than this (degrees) is
            split at the turn (0 disables the split).
        corner_length: both sides of a turn must be at least this long (m).
        min_stroke_time, min_stroke_length: shorter strokes (s, m) are noise.
        vertical_ratio: a stroke is vertical when horizontal travel ≤ this × vertical.
        over_radius: the vertical strokes of the descent, lift, place and retreat stay
            over the grasp (release) point: both their ends within this horizontal
            distance (m) of the TCP at the gripper event.
        correction_length, correction_fraction: a stroke shorter than this (m), or than
            this fraction of the stroke it follows, is a correction of that stroke.
        leg_length, leg_ratio: a vertical stroke longer than ``leg_length`` (m) and than
            ``leg_ratio`` × the vertical segment next to it (descent, lift, place,
            retreat) is not part of it: the vertical end of an approach from straight
            above, stopped at the pre-grasp point, or a transport that starts straight up.
        width_speed: the fingers move when the width changes faster (m/s).
        event_width: a gripper event changes the width by at least this (m).
        event_merge: width changes in one direction less than this apart (s) are one
            event.
        max_gap: the largest step between stamps (s) before a recording is refused.
        min_duration: the shortest recording (s).
        min_travel: the shortest TCP path over the recording (m).
        onset_extrapolation: extrapolate stroke onsets/ends to zero speed (True) or
            cut at the threshold crossings (False).
    """

    smooth_window: float = 0.1
    still_speed: float = 0.005
    dip_ratio: float = 0.2
    corner_angle: float = 5.0
    corner_length: float = 0.02
    min_stroke_time: float = 0.1
    min_stroke_length: float = 0.002
    vertical_ratio: float = 0.5
    over_radius: float = 0.03
    correction_length: float = 0.02
    correction_fraction: float = 0.25
    leg_length: float = 0.10
    leg_ratio: float = 2.0
    width_speed: float = 0.02
    event_width: float = 0.005
    event_merge: float = 0.3
    max_gap: float = 0.1
    min_duration: float = 1.0
    min_travel: float = 0.1
    onset_extrapolation: bool = True

    def __post_init__(self) -> None:
        for k in (
            "smooth_window",
            "still_speed",
            "corner_length",
            "min_stroke_time",
            "min_stroke_length",
            "vertical_ratio",
            "over_radius",
            "correction_length",
            "leg_length",
            "leg_ratio",
            "width_speed",
            "event_width",
            "event_merge",
            "max_gap",
            "min_duration",
            "min_travel",
        ):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise InvalidInputError(f"SegmentationConfig.{k}: must be > 0, got {v!r}")
        for k, hi in (("dip_ratio", 1.0), ("correction_fraction", 1.0), ("corner_angle", 180.0)):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and 0 <= v < hi):
                raise InvalidInputError(
                    f"SegmentationConfig.{k}: must be in [0, {hi:g}), got {v!r}"
                )


@dataclass(frozen=True)
class Stroke:
    """One stroke of the hand.

    Attributes:
        t0, t1: start and end (s).
        i0, i1: its sample range [i0, i1].
        travel: array, shape (3,): end minus start position (m).
        length: path length (m).
        segment: the segment it was given (one of :data:`SEGMENTS`), ``"ignored"``
            (a jerk before the approach) or ``""`` (none: after the retreat, or not
            reached when a recording is refused).
    """

    t0: float
    t1: float
    i0: int
    i1: int
    travel: np.ndarray
    length: float = 0.0
    segment: str = ""

    def vertical(self, ratio: float) -> int:
        """+1 vertical upward, −1 vertical downward, 0 not vertical."""
        h, v = float(np.hypot(self.travel[0], self.travel[1])), float(self.travel[2])
        if v == 0 or h > ratio * abs(v):
            return 0
        return 1 if v > 0 else -1

    def describe(self) -> str:
        """``"3.91–4.30 s: 6 mm up, 2 mm sideways"``."""
        h, v = float(np.hypot(self.travel[0], self.travel[1])), float(self.travel[2])
        way = "up" if v > 0 else "down"
        return f"{self.t0:.2f}–{self.t1:.2f} s: {_mm(abs(v))} {way}, {_mm(h)} sideways"


def _mm(x: float) -> str:
    return f"{1e3 * x:.0f} mm" if x < 0.1 else f"{1e2 * x:.0f} cm"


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
        boundaries: ``{segment: (start, end)}`` in seconds, in :data:`SEGMENTS` order
            (of a refused recording: the segments found before the refusal).
        events: the close and the open (empty with marks).
        strokes: the strokes found, each with the segment it was given (empty with marks).
        source: ``"detected"`` or ``"marks"``.
        ignored_events: gripper actions set aside (an open before the close, a close
            after the open).
        looked: ``{what: (start, end)}``: where a refused recording's missing segment
            was searched (s).
    """

    boundaries: dict[str, tuple[float, float]]
    events: list[GripperAction] = field(default_factory=list)
    strokes: list[Stroke] = field(default_factory=list)
    source: str = "detected"
    ignored_events: list[GripperAction] = field(default_factory=list)
    looked: dict[str, tuple[float, float]] = field(default_factory=dict)


class SegmentationError(InvalidInputError):
    """A recording cannot be segmented; ``reason`` says why (shown to the user), and
    ``partial`` (a :class:`Segmentation` or None) what was found before the refusal."""

    def __init__(self, recording: str, reason: str, partial: Segmentation | None = None) -> None:
        self.recording = recording
        self.reason = reason
        self.partial = partial
        super().__init__(f"recording {recording!r} refused: {reason}")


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


# ------------------------------------------------------------ gripper events


def _gripper_actions(
    t: np.ndarray, w: np.ndarray, dt: float, cfg: SegmentationConfig
) -> list[GripperAction]:
    ws = _savgol(w, dt, cfg.smooth_window, 0)
    wv = _savgol(w, dt, cfg.smooth_window, 1)
    merged: list[list[int]] = []
    for a, b in _runs(np.abs(wv) > cfg.width_speed):
        sign = 1 if wv[a : b + 1].sum() > 0 else -1
        # one event: the fingers stall for a moment on the object, a slow ramp dips
        if merged and merged[-1][2] == sign and t[a] - t[merged[-1][1]] < cfg.event_merge:
            merged[-1][1] = b
        else:
            merged.append([a, b, sign])
    out = []
    pad = max(1, int(round(0.1 / dt)))
    for k, (a, b, _) in enumerate(merged):
        lo = merged[k - 1][1] if k > 0 else 0
        hi = merged[k + 1][0] if k + 1 < len(merged) else len(t) - 1
        # the levels on either side, past the slow tails of the ramp
        before = float(np.median(ws[max(lo, a - 2 * pad) : max(lo, a - pad // 2) + 1]))
        after = float(np.median(ws[min(hi, b + pad // 2) : min(hi, b + 2 * pad) + 1]))
        change = after - before
        if abs(change) < cfg.event_width:
            continue
        # the event runs from where the width leaves the level before to where it
        # reaches the level after (5 % of the change, 0.5 mm at least)
        tol = max(0.05 * abs(change), 5e-4)
        i0, i1 = a, b
        while i0 > lo and abs(ws[i0 - 1] - before) > tol:
            i0 -= 1
        while i1 < hi and abs(ws[i1 + 1] - after) > tol:
            i1 += 1
        kind = "close" if change < 0 else "open"
        out.append(GripperAction(kind, float(t[i0]), float(t[i1]), before, after))
    return out


def _pick_events(
    name: str, events: list[GripperAction], w: np.ndarray, cfg: SegmentationConfig
) -> tuple[GripperAction, GripperAction, list[GripperAction]]:
    """The close and the open of the pick-and-place, and the actions set aside.

    An open before the first close readies the gripper; a close after the last open
    is the operator tidying up. Neither is part of the task."""
    kinds = [e.action for e in events]
    first_close = kinds.index("close") if "close" in kinds else len(kinds)
    last_open = len(kinds) - 1 - kinds[::-1].index("open") if "open" in kinds else -1
    ignored = [e for k, e in enumerate(events) if k < first_close or k > last_open]
    task = [e for k, e in enumerate(events) if first_close <= k <= last_open]
    partial = Segmentation({}, task, ignored_events=ignored)

    def at(es: list[GripperAction]) -> str:
        return ", ".join(f"{e.action} at {e.t0:.2f} s" for e in es)

    if not events:
        raise SegmentationError(
            name,
            f"no gripper event: the width stays within {w.min():.4f}–{w.max():.4f} m (an "
            f"event changes it by ≥ {cfg.event_width} m), so the grasp descent, lift, "
            "transport and place cannot be told apart; record the gripper, or pass marks",
            partial,
        )
    if "close" not in kinds:
        raise SegmentationError(
            name,
            f"no close: the gripper only opens ({at(events)}), so the take has no grasp: "
            "no grasp descent, lift or transport; record the whole pick, or pass marks",
            partial,
        )
    if last_open < first_close:
        c = events[first_close]
        raise SegmentationError(
            name,
            f"no open after the close at {c.t0:.2f} s: the object is never released, so the "
            "take has no place or retreat; record until the gripper opens, or pass marks",
            partial,
        )
    closes = [e for e in task if e.action == "close"]
    if len(task) != 2:
        raise SegmentationError(
            name,
            f"{len(closes)} closes and {len(task) - len(closes)} opens ({at(task)}): one "
            "take teaches one pick-and-place (one close, then one open), so which lift and "
            "transport belong to the grasp is ambiguous; split the recording or pass marks",
            partial,
        )
    return task[0], task[1], ignored


# ------------------------------------------------------------------ strokes


def _dips(s: np.ndarray, ratio: float) -> list[int]:
    """Indices of deep speed minima of one moving stretch (speeds ``s``)."""
    if ratio <= 0 or len(s) < 5:
        return []
    mins = np.flatnonzero((s[1:-1] < s[:-2]) & (s[1:-1] <= s[2:])) + 1
    right_max = np.maximum.accumulate(s[::-1])[::-1]
    cuts, last = [], 0
    for i in mins:
        if s[i] < ratio * min(s[last:i].max(), right_max[i]):
            cuts.append(int(i))
            last = int(i)
    return cuts


def _corners(Ps: np.ndarray, U: np.ndarray, i0: int, i1: int, cfg: SegmentationConfig) -> list[int]:
    """Indices in (i0, i1) where the path turns by more than ``corner_angle``.

    The candidate is the sample farthest from the chord (Douglas–Peucker); a turn is
    kept when both sides are ``corner_length`` long and their chords differ by more than
    the angle, and is moved to where the unit velocity ``U`` points half-way between
    the two chords (the middle of a blend). Both sides are searched again."""
    if cfg.corner_angle <= 0 or i1 - i0 < 4:
        return []
    seg = Ps[i0 : i1 + 1]
    a, b = seg[0], seg[-1]
    d = b - a
    dd = float(d @ d)
    u = np.clip((seg - a) @ d / dd, 0.0, 1.0) if dd > 1e-12 else np.zeros(len(seg))
    dist = np.linalg.norm(seg - (a + u[:, None] * d), axis=1)
    m = i0 + int(np.argmax(dist))
    c1, c2 = Ps[m] - a, b - Ps[m]
    n1, n2 = float(np.linalg.norm(c1)), float(np.linalg.norm(c2))
    if min(n1, n2) < cfg.corner_length or dist[m - i0] < 0.003:  # 3 mm: above noise
        return []
    cos = float(c1 @ c2) / (n1 * n2)
    if np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))) < cfg.corner_angle:
        return []
    score = U[i0 + 1 : i1] @ (c1 / n1) - U[i0 + 1 : i1] @ (c2 / n2)  # > 0 along the first
    cross = np.flatnonzero((score[:-1] > 0) & (score[1:] <= 0))
    if len(cross):
        k = cross[np.argmin(np.abs(cross + i0 + 1 - m))]
        k = k if abs(score[k]) <= abs(score[k + 1]) else k + 1
        m = i0 + 1 + int(k)
    if m - i0 < 2 or i1 - m < 2:
        return []
    return [*_corners(Ps, U, i0, m, cfg), m, *_corners(Ps, U, m, i1, cfg)]


def _strokes(t: np.ndarray, Ps: np.ndarray, V: np.ndarray, cfg: SegmentationConfig) -> list[Stroke]:
    speed = np.linalg.norm(V, axis=1)
    U = V / np.maximum(speed, 1e-12)[:, None]
    step = np.r_[0.0, np.linalg.norm(np.diff(Ps, axis=0), axis=1)]
    path = np.cumsum(step)
    # pieces: (i0, i1, start at a threshold crossing?, end at one?)
    pieces: list[tuple[int, int, bool, bool]] = []
    for a, b in _runs(speed > cfg.still_speed):
        cuts = [a, *(a + i for i in _dips(speed[a : b + 1], cfg.dip_ratio)), b]
        for k, (c0, c1) in enumerate(zip(cuts[:-1], cuts[1:], strict=True)):
            long_enough = t[c1] - t[c0] >= cfg.min_stroke_time
            if long_enough and path[c1] - path[c0] >= cfg.min_stroke_length:
                edges = [c0, *_corners(Ps, U, c0, c1, cfg), c1]
                for j, (e0, e1) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
                    first = k == 0 and j == 0
                    last = k == len(cuts) - 2 and j == len(edges) - 2
                    pieces.append((e0, e1, first, last))

    def onset(idx: np.ndarray) -> float | None:
        """Where the movement starting at ``idx[0]`` (the first sample above the
        threshold, ``idx`` running into the stroke) left zero speed, on a minimum-jerk
        profile through the threshold crossing and the movement's speed peak:
        v/v_peak = 16 x²(1 − x)² at x = (t − t₀)/T, the peak at x = ½."""
        j0 = int(idx[0])
        run = speed[idx]
        # the movement: up to where the speed falls below half its running peak
        stop = np.flatnonzero(run < 0.5 * np.maximum.accumulate(run))
        top = int(np.argmax(run[: stop[0] if len(stop) else len(run)]))
        v_pk, v0 = float(run[top]), float(run[0])
        step = int(idx[1] - idx[0]) if len(idx) > 1 else 1
        jp = j0 - step  # the sample before the crossing, still below the threshold
        if not (0 <= jp < len(t)) or v_pk <= cfg.still_speed or v0 <= speed[jp]:
            return None
        tc = t[jp] + (cfg.still_speed - speed[jp]) / (v0 - speed[jp]) * (t[j0] - t[jp])
        x = 0.5 * (1.0 - np.sqrt(1.0 - np.sqrt(cfg.still_speed / v_pk)))
        T = abs(float(t[int(idx[top])]) - tc) / (0.5 - x)
        return float(tc - np.sign(t[j0] - t[jp]) * x * T)

    t0s = [float(t[p[0]]) for p in pieces]
    t1s = [float(t[p[1]]) for p in pieces]
    if cfg.onset_extrapolation:
        for k, (i0, i1, at_rise, at_fall) in enumerate(pieces):
            if at_rise:
                z = onset(np.arange(i0, i1 + 1))
                if z is not None:
                    t0s[k] = min(t0s[k], max(z, t0s[k] - 0.2))
            if at_fall:
                z = onset(np.arange(i1, i0 - 1, -1))
                if z is not None:
                    t1s[k] = max(t1s[k], min(z, t1s[k] + 0.2))
        # never back past where the neighbour was still moving; strokes meeting in a
        # short stop meet half-way between their extrapolated ends
        for k in range(len(pieces) - 1):
            t1s[k] = min(t1s[k], float(t[pieces[k + 1][0]]))
            t0s[k + 1] = max(t0s[k + 1], float(t[pieces[k][1]]))
            if t1s[k] > t0s[k + 1]:
                t1s[k] = t0s[k + 1] = 0.5 * (t1s[k] + t0s[k + 1])
        t0s[0], t1s[-1] = max(t0s[0], float(t[0])), min(t1s[-1], float(t[-1]))
    return [
        Stroke(t0s[k], t1s[k], i0, i1, Ps[i1] - Ps[i0], float(path[i1] - path[i0]))
        for k, (i0, i1, _, _) in enumerate(pieces)
    ]


# ------------------------------------------------------------------- names


class _Namer:
    """Names the strokes between the events (step 4 of the module docs)."""

    def __init__(self, Ps: np.ndarray, cfg: SegmentationConfig) -> None:
        self.Ps, self.cfg = Ps, cfg

    def over(self, s: Stroke, at: np.ndarray) -> bool:
        r = self.cfg.over_radius
        return all(np.hypot(*(self.Ps[i, :2] - at[:2])) <= r for i in (s.i0, s.i1))

    def small(self, s: Stroke, ref: Stroke) -> bool:
        """``s`` is a correction of ``ref``."""
        cfg = self.cfg
        return s.length < max(cfg.correction_length, cfg.correction_fraction * ref.length)

    def vertical_run(
        self, strokes: list[Stroke], sign: int, at: np.ndarray, at_end: bool
    ) -> list[Stroke]:
        """The vertical segment (direction ``sign``, over ``at``) at the event end of
        ``strokes``: the end (``at_end``: descent, place) or the start (lift, retreat).

        Walking away from the event: the main stroke is the first vertical one over
        ``at`` before which (nearer the event) there are only corrections of it; the
        vertical strokes over ``at`` beyond it, and corrections between two of them,
        join it (a long one only if it is not much longer than the segment so far).
        After the segment in time (lift, retreat), its corrections join it too.
        """
        seq = strokes[::-1] if at_end else strokes

        def ok(s: Stroke) -> bool:
            return s.vertical(self.cfg.vertical_ratio) == sign and self.over(s, at)

        main = next(
            (k for k, s in enumerate(seq) if ok(s) and all(self.small(x, s) for x in seq[:k])),
            None,
        )
        if main is None:
            return []
        ref, j = seq[main], main + 1

        def joins(s: Stroke) -> bool:
            """A vertical stroke over ``at`` joins the segment unless it is the vertical
            end of an approach from above (or the start of a transport straight up):
            longer than ``leg_length`` and ``leg_ratio`` × the segment so far."""
            so_far = sum(x.length for x in seq[:j])
            return ok(s) and s.length <= max(self.cfg.leg_length, self.cfg.leg_ratio * so_far)

        while j < len(seq):
            if joins(seq[j]):
                j += 1
            elif self.small(seq[j], ref) and j + 1 < len(seq) and joins(seq[j + 1]):
                j += 2
            elif not at_end and self.small(seq[j], ref):
                j += 1  # a correction after the lift (retreat) is the lift's
            else:
                break
        run = seq[:j]
        return run[::-1] if at_end else run


def _uniform(t: np.ndarray, *xs: np.ndarray) -> tuple[np.ndarray, ...]:
    """Samples at irregular stamps (ROS messages published with jitter, a few dropped)
    interpolated onto a regular grid at the median step, where the Savitzky–Golay
    filter applies; regular stamps are returned as they are."""
    steps = np.diff(t)
    dt = float(np.median(steps))
    if steps.max() - steps.min() <= 0.25 * dt:
        return (t, *xs)
    grid = t[0] + dt * np.arange(int(np.floor((t[-1] - t[0]) / dt + 1e-9)) + 1)
    out = [
        np.interp(grid, t, x)
        if x.ndim == 1
        else np.stack([np.interp(grid, t, c) for c in x.T], axis=1)
        for x in xs
    ]
    return (grid, *out)


def _detect(rec: Recording, P_rec: np.ndarray, cfg: SegmentationConfig) -> Segmentation:
    t, P, width = _uniform(rec.t, P_rec, rec.gripper_width)
    dt = float(np.median(np.diff(t)))
    Ps = _savgol(P, dt, cfg.smooth_window, 0)
    travel = float(np.sum(np.linalg.norm(np.diff(Ps, axis=0), axis=1)))
    if travel < cfg.min_travel:
        raise SegmentationError(
            rec.name,
            f"motion too short: the TCP travels {travel:.3f} m (min_travel {cfg.min_travel} m)",
        )
    events = _gripper_actions(t, width, dt, cfg)
    V = _savgol(P, dt, cfg.smooth_window, 1)
    strokes = _strokes(t, Ps, V, cfg)
    sample = np.clip(np.searchsorted(rec.t, t - 1e-9), 0, len(rec.t) - 1)

    def out(s: Stroke, segment: str) -> Stroke:
        """A stroke as the user sees it: named, its indices the recording's samples."""
        return replace(s, i0=int(sample[s.i0]), i1=int(sample[s.i1]), segment=segment)

    namer = _Namer(Ps, cfg)
    try:
        close, open_, ignored = _pick_events(rec.name, events, width, cfg)
    except SegmentationError as exc:
        raise SegmentationError(
            rec.name,
            exc.reason,
            replace(exc.partial or Segmentation({}), strokes=[out(s, "") for s in strokes]),
        ) from None
    # Strokes are sorted by their midpoints against the events' midpoints: robust to
    # a fraction of a second of disagreement between the two signals' edges.
    mc, mo = 0.5 * (close.t0 + close.t1), 0.5 * (open_.t0 + open_.t1)
    at_grasp = Ps[min(int(np.searchsorted(t, close.t0)), len(t) - 1)]
    at_release = Ps[min(int(np.searchsorted(t, open_.t0)), len(t) - 1)]
    mid = [0.5 * (s.t0 + s.t1) for s in strokes]
    before = [s for s, m in zip(strokes, mid, strict=True) if m < mc]
    between = [s for s, m in zip(strokes, mid, strict=True) if mc <= m < mo]
    after = [s for s, m in zip(strokes, mid, strict=True) if m >= mo]
    runs: dict[str, list[Stroke]] = {}
    span = (float(t[0]), float(t[-1]))

    def refuse(what: str, reason: str, window: tuple[float, float]) -> SegmentationError:
        label = {id(s): name for name, run in runs.items() for s in run}
        partial = Segmentation(
            {n: (r[0].t0, r[-1].t1) for n, r in runs.items()},
            [close, open_],
            [out(s, label.get(id(s), "")) for s in strokes],
            ignored_events=ignored,
            looked={what: window},
        )
        return SegmentationError(rec.name, reason, partial)

    def vertical(
        name: str,
        strokes: list[Stroke],
        sign: int,
        at: np.ndarray,
        event: GripperAction,
        window: tuple[float, float],
    ) -> list[Stroke]:
        """The vertical segment ``name`` next to ``event`` (the descent and the place end
        at their event, the lift and the retreat start at theirs), or the refusal."""
        at_end = name in ("grasp_descent", "place")
        run = namer.vertical_run(strokes, sign, at, at_end=at_end)
        if run:
            return run
        what = {"grasp_descent": "grasp descent", "place": "place descent"}.get(name, name)
        verb = "closed" if event.action == "close" else "opened"
        seen = strokes[-2:][::-1] if at_end else strokes[:2]
        near = "; ".join(s.describe() for s in seen) or "none"
        point = "grasp" if event.action == "close" else "release"
        rule = (
            f"a vertical stroke (sideways ≤ {cfg.vertical_ratio:g} × "
            f"{'down' if sign < 0 else 'up'}) within {_mm(cfg.over_radius)} of the {point} point"
        )
        if at_end:
            reason = (
                f"no {what} before the gripper {verb} at {event.t0:.2f} s: the last strokes "
                f"before it ({near}) are not {rule} followed only by corrections of it"
            )
        else:
            reason = (
                f"no {what} after the gripper {verb} at {event.t1:.2f} s: the first strokes "
                f"after it ({near}) are not {rule}"
            )
        raise refuse(name, reason, window)

    runs["grasp_descent"] = descent = vertical(
        "grasp_descent",
        before,
        -1,
        at_grasp,
        close,
        (before[0].t0 if before else span[0], close.t0),
    )
    approach = before[: len(before) - len(descent)]
    k0 = next((k for k, s in enumerate(approach) if s.length >= cfg.correction_length), None)
    if k0 is None:
        raise refuse(
            "approach",
            f"no approach before the grasp descent at {descent[0].t0:.2f} s: the hand makes no "
            f"stroke of {_mm(cfg.correction_length)} or more before it",
            (span[0], descent[0].t0),
        )
    jerks, approach = approach[:k0], approach[k0:]
    runs = {"approach": approach, **runs}
    runs["lift"] = lift = vertical("lift", between, +1, at_grasp, close, (close.t1, open_.t0))
    rest = between[len(lift) :]
    place = vertical("place", rest, -1, at_release, open_, (lift[-1].t1, open_.t0))
    transport = rest[: len(rest) - len(place)]
    if not transport:
        raise refuse(
            "transport",
            f"no transport between the lift (ends {lift[-1].t1:.2f} s) and the place descent "
            f"(starts {place[0].t0:.2f} s): the object is put down where it was picked",
            (lift[-1].t1, place[0].t0),
        )
    runs["transport"] = transport
    runs["place"] = place
    retreat = vertical("retreat", after, +1, at_release, open_, (open_.t1, span[1]))
    runs["retreat"] = retreat
    label = {id(s): name for name, run in runs.items() for s in run}
    label.update({id(s): "ignored" for s in jerks})
    named = [out(s, label.get(id(s), "")) for s in strokes]
    bounds = {name: (runs[name][0].t0, runs[name][-1].t1) for name in SEGMENTS}
    return Segmentation(bounds, [close, open_], named, "detected", ignored)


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
