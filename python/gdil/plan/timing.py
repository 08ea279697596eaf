"""Time parameterisation: a smooth joint curve through the waypoints, slowed to fit the limits.

The planned waypoints are joined, rest to rest (the start, every gripper
action, the end), by one interpolating spline per joint:

- ``"quintic"`` (default): a degree-5 B-spline through every waypoint with
  zero velocity and acceleration at both rests (scipy's
  ``make_interp_spline(k=5)``). It is C⁴ inside a piece and C² across rests,
  so the jerk is finite everywhere: what libfranka's joint-position
  interface needs (it differentiates the 1 kHz stream three times).
- ``"cubic"``: a clamped cubic spline (``CubicSpline(bc_type="clamped")``):
  C², zero velocity at rests, but its acceleration jumps from 0 at a rest,
  so the 1 kHz stream sees a jerk of ``|q̈|·rate`` there.

:func:`time_scale` then stretches the waypoint times uniformly per TS-RIL
segment, so each segment keeps its demonstrated velocity profile (as the
DMP's τ does): a segment whose curve exceeds ``margin × limits`` is slowed
by ``s = max(r_v, √r_a, ∛r_j)`` (a uniform stretch by s scales v, a and j
by 1/s, 1/s², 1/s³), the curve is rebuilt and the check repeated on the
1 kHz samples until every segment fits (neighbouring segments share the
spline, hence the repeat). If that has not settled after ``max_rounds``,
each rest-to-rest piece is stretched as a whole, which is exact.

Why scipy's splines and not a time-optimal parameterisation (toppra) or an
online jerk-limited generator (ruckig): the issue asks for a uniform stretch
per segment that keeps the demonstrated timing, which is closed-form on an
interpolating spline; toppra would re-time every waypoint (time-optimal, the
demonstrated profile lost), and ruckig's community edition plans between two
states only (intermediate waypoints are in its Pro edition).

The splines are scipy's; their check against the limits, the costly part (every
round evaluates three derivatives at every sample), is Rust
(:meth:`JointCurve.limit_ratios`, ``_core.curve_limit_ratios``), which evaluates
the B-spline pieces exactly as scipy does, so the stretches are bit for bit those
of the numpy evaluation (issue 23).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.interpolate import BSpline, CubicSpline, make_interp_spline

from .. import _core
from ..errors import InvalidInputError, NumericalError
from ..robot.limits import RobotLimits

__all__ = [
    "JointCurve",
    "TimingConfig",
    "keep_inside",
    "peak_ratios",
    "rest_to_rest_duration",
    "time_scale",
]

Curve = Literal["quintic", "cubic"]


@dataclass(frozen=True)
class TimingConfig:
    """How a planned path is turned into a timed joint curve.

    Attributes:
        curve: ``"quintic"`` (C⁴ pieces, zero velocity and acceleration at
            rests; default) or ``"cubic"`` (clamped cubic).
        margin: fraction of the limits the curve may use (0.9).
        rate_hz: rate at which the limits are verified (1 kHz, libfranka's).
        max_rounds: per-segment scaling rounds before the exact per-piece
            fallback.
    """

    curve: Curve = "quintic"
    margin: float = 0.9
    rate_hz: float = 1000.0
    max_rounds: int = 12

    def __post_init__(self) -> None:
        if self.curve not in ("quintic", "cubic"):
            raise InvalidInputError(f"curve: must be 'quintic' or 'cubic', got {self.curve!r}")
        if not (0 < self.margin <= 1):
            raise InvalidInputError(f"margin: must be in (0, 1], got {self.margin!r}")
        if not (np.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise InvalidInputError(f"rate_hz: must be finite and > 0, got {self.rate_hz!r}")
        if not isinstance(self.max_rounds, int) or self.max_rounds < 0:
            raise InvalidInputError(f"max_rounds: must be an int ≥ 0, got {self.max_rounds!r}")


def _piece(t: np.ndarray, q: np.ndarray, curve: Curve):
    """One rest-to-rest spline through (t, q), shape (m,), (m, dof)."""
    zero = np.zeros(q.shape[1])
    if curve == "cubic" or len(t) < 2:
        if len(t) < 2:
            raise InvalidInputError("a curve piece needs at least two waypoints")
        return CubicSpline(t, q, bc_type="clamped", axis=0)
    return make_interp_spline(t, q, k=5, bc_type=([(1, zero), (2, zero)], [(1, zero), (2, zero)]))


class JointCurve:
    """Piecewise spline through timed waypoints, at rest at ``rests``.

    Args:
        times: array, shape (n,), strictly increasing (s).
        q: array, shape (n, dof).
        rests: waypoint indices where the arm stops (0 and n − 1 are added).
        curve: ``"quintic"`` or ``"cubic"`` (see the module docstring).
    """

    def __init__(
        self, times: np.ndarray, q: np.ndarray, rests: Sequence[int] = (), curve: Curve = "quintic"
    ) -> None:
        t = np.asarray(times, dtype=float)
        Q = np.asarray(q, dtype=float)
        n = len(t)
        if n < 2 or Q.shape[0] != n or np.any(np.diff(t) <= 0):
            raise InvalidInputError(
                "times, q: need at least two waypoints with strictly increasing times"
            )
        cuts = sorted({0, n - 1, *(int(i) for i in rests if 0 < int(i) < n - 1)})
        self.times, self.q, self.curve = t, Q, curve
        self.rests = tuple(cuts)
        self.pieces = [
            (t[a], t[b], _piece(t[a : b + 1], Q[a : b + 1], curve))
            for a, b in zip(cuts[:-1], cuts[1:], strict=True)
        ]

    @property
    def dof(self) -> int:
        return int(self.q.shape[1])

    def evaluate(self, ts: np.ndarray, order: int = 2) -> list[np.ndarray]:
        """Derivatives 0..``order`` at ``ts`` (each (m, dof)); before the start
        and after the end the arm is at rest at the first / last waypoint."""
        ts = np.asarray(ts, dtype=float)
        out = [np.zeros((len(ts), self.dof)) for _ in range(order + 1)]
        out[0][:] = self.q[0]
        out[0][ts >= self.times[-1]] = self.q[-1]
        starts = np.array([p[0] for p in self.pieces])
        k = np.clip(np.searchsorted(starts, ts, side="right") - 1, 0, len(self.pieces) - 1)
        inside = (ts >= self.times[0]) & (ts <= self.times[-1])
        for i, (_, _, spl) in enumerate(self.pieces):
            m = inside & (k == i)
            if not m.any():
                continue
            for d in range(order + 1):
                out[d][m] = spl(ts[m], d) if d else spl(ts[m])
        return out

    def limit_ratios(
        self, ts: np.ndarray, limits: RobotLimits
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per sample of ``ts`` (m,): ``max_j |q̇_j|/v_j``, ``max_j |q̈_j|/a_j`` and
        ``max_j |q⃛_j|/j_j`` (each (m,); 0 outside the curve, where the arm rests).

        Quintic pieces (scipy B-splines) are evaluated by the Rust kernel, bit for
        bit as scipy evaluates them; other curves by :meth:`evaluate`.
        """
        ts = np.ascontiguousarray(ts, dtype=float)
        splines = [p[2] for p in self.pieces]
        if not all(
            isinstance(s, BSpline) and s.extrapolate is True and np.ndim(s.c) == 2 for s in splines
        ):
            return self._limit_ratios_numpy(ts, limits)
        return _core.curve_limit_ratios(
            [np.ascontiguousarray(s.t, dtype=float) for s in splines],
            [np.ascontiguousarray(s.c, dtype=float) for s in splines],
            [int(s.k) for s in splines],
            np.array([p[0] for p in self.pieces], dtype=float),
            (float(self.times[0]), float(self.times[-1])),
            ts,
            *(np.ascontiguousarray(x, dtype=float) for x in _vaj(limits)),
        )

    def _limit_ratios_numpy(
        self, ts: np.ndarray, limits: RobotLimits
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`limit_ratios` from :meth:`evaluate` (any curve)."""
        _, qd, qdd, qddd = self.evaluate(ts, order=3)
        v, a, j = _vaj(limits)
        return (
            (np.abs(qd) / v).max(axis=1),
            (np.abs(qdd) / a).max(axis=1),
            (np.abs(qddd) / j).max(axis=1),
        )


def _vaj(limits: RobotLimits) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The velocity, acceleration and jerk limits (each (dof,))."""
    return limits.velocity, limits.acceleration, limits.jerk


def peak_ratios(
    qd: np.ndarray, qdd: np.ndarray, qddd: np.ndarray, limits: RobotLimits
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Peak |q̇|/v_max, |q̈|/a_max, |q⃛|/j_max per joint (each (dof,)) of stacked samples."""

    def peak(x: np.ndarray, lim: np.ndarray) -> np.ndarray:
        if len(x) == 0:
            return np.zeros(len(lim))
        return np.abs(x).max(axis=0) / lim

    return peak(qd, limits.velocity), peak(qdd, limits.acceleration), peak(qddd, limits.jerk)


#: Peaks of the min-jerk profile s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ on τ ∈ [0, 1]:
#: max s′, max |s″|, max |s‴|.
_MIN_JERK_PEAKS = (1.875, 10.0 / np.sqrt(3.0), 60.0)


def rest_to_rest_duration(
    q_from: np.ndarray, q_to: np.ndarray, limits: RobotLimits, config: TimingConfig | None = None
) -> float:
    """Shortest duration (s) of a min-jerk joint move from ``q_from`` to ``q_to``
    (each (dof,)) whose velocity, acceleration and jerk stay within
    ``config.margin`` × ``limits`` (closed form: the profile's peaks are
    1.875·Δ/T, 5.77·Δ/T² and 60·Δ/T³)."""
    m = (config or TimingConfig()).margin
    d = np.abs(np.asarray(q_to, dtype=float) - np.asarray(q_from, dtype=float))
    pv, pa, pj = _MIN_JERK_PEAKS
    t_v = pv * d / (m * limits.velocity)
    t_a = np.sqrt(pa * d / (m * limits.acceleration))
    t_j = np.cbrt(pj * d / (m * limits.jerk))
    return float(np.max(np.concatenate([t_v, t_a, t_j, [0.0]])))


def _stretch(curve: JointCurve, ts: np.ndarray, limits: RobotLimits, margin: float) -> np.ndarray:
    """Per sample, the closed-form stretch max(r_v, √r_a, ∛r_j) / margin-wise (m,)."""
    pv, pa, pj = curve.limit_ratios(ts, limits)
    rv = pv / margin
    ra = np.sqrt(pa / margin)
    rj = np.cbrt(pj / margin)
    return np.maximum(np.maximum(rv, ra), rj)


def _per_segment(
    curve: JointCurve, tt: np.ndarray, owner: np.ndarray, n_seg: int, limits, cfg, rate_hz
) -> np.ndarray:
    """Stretch ≥ 1 each segment needs, sampled at ``rate_hz`` over the whole curve."""
    n = int(np.floor((tt[-1] - tt[0]) * rate_hz)) + 1
    ts = np.append(tt[0] + np.arange(n) / rate_hz, tt[-1])
    s = _stretch(curve, ts, limits, cfg.margin)
    interval = np.clip(np.searchsorted(tt, ts, side="right") - 1, 0, len(tt) - 2)
    # A sample on a waypoint belongs to both intervals around it.
    on_knot = np.isclose(ts, tt[interval], rtol=0, atol=1e-12) & (interval > 0)
    f = np.ones(n_seg)
    for iv, w in ((interval, None), (interval[on_knot] - 1, on_knot)):
        k = owner[iv]
        vals = s if w is None else s[w]
        m = k >= 0
        np.maximum.at(f, k[m], vals[m])
    return f


def time_scale(
    times: np.ndarray,
    q: np.ndarray,
    segments: dict[str, slice],
    limits: RobotLimits,
    rests: Sequence[int] = (),
    config: TimingConfig | None = None,
) -> tuple[np.ndarray, dict[str, float]]:
    """Stretch the waypoint times per segment until the curve fits ``margin × limits``.

    The rounds sample the curve at ``rate_hz / 10``; the result is verified
    (and, where needed, stretched again) at ``rate_hz``.

    Args:
        times: array, shape (n,): planned waypoint times (s), increasing.
        q: array, shape (n, dof): waypoints.
        segments: ``{name: slice}``; a segment owns the intervals that end at
            its waypoints.
        limits: the :class:`RobotLimits` to respect.
        rests: waypoint indices where the arm stops (gripper actions).
        config: :class:`TimingConfig`.

    Returns:
        (new times (n,), ``{segment: total stretch ≥ 1}``).
    """
    cfg = config or TimingConfig()
    t = np.asarray(times, dtype=float)
    dt = np.diff(t)
    owner = np.full(len(dt), -1)
    names = list(segments)
    for k, name in enumerate(names):
        sl = segments[name]
        owner[max(sl.start - 1, 0) : max(sl.stop - 1, 0)] = k
    total = np.ones(len(names))

    def rebuild() -> tuple[np.ndarray, JointCurve]:
        tt = np.concatenate([[t[0]], t[0] + np.cumsum(dt)])
        return tt, JointCurve(tt, q, rests, cfg.curve)

    tt, curve = rebuild()
    settled = False
    for rate in (cfg.rate_hz / 10.0, cfg.rate_hz):  # coarse rounds, then the verification
        for _ in range(cfg.max_rounds):
            f = _per_segment(curve, tt, owner, len(names), limits, cfg, rate)
            if np.all(f <= 1.0):
                settled = True
                break
            # A small overshoot so that a segment fits after its neighbours move.
            f = np.where(f > 1.0, f * 1.02, 1.0)
            dt *= f[owner] if np.all(owner >= 0) else np.where(owner >= 0, f[owner], 1.0)
            total *= f
            tt, curve = rebuild()
        else:
            settled = False
    if not settled:
        # Exact fallback: stretch each rest-to-rest piece as a whole.
        for a, b in zip(curve.rests[:-1], curve.rests[1:], strict=True):
            ts = np.append(
                tt[a] + np.arange(int((tt[b] - tt[a]) * cfg.rate_hz) + 1) / cfg.rate_hz, tt[b]
            )
            s = float(_stretch(curve, ts, limits, cfg.margin).max())
            if s > 1.0:
                dt[a:b] *= s
                for k in set(owner[a:b].tolist()) - {-1}:
                    total[k] *= s
        tt, curve = rebuild()
    return tt, {name: float(total[k]) for k, name in enumerate(names)}


def keep_inside(
    times: np.ndarray,
    q: np.ndarray,
    limits: RobotLimits,
    rests: Sequence[int] = (),
    config: TimingConfig | None = None,
    max_rounds: int = 8,
    band: float = 0.25,
) -> tuple[np.ndarray, bool]:
    """Waypoints whose joint curve stays inside the position limits at ``rate_hz``.

    An interpolating spline overshoots where its waypoints run along a limit
    and leave it (stage 2 holds a joint there when a pose needs more range;
    up to 0.15 rad on the clutter scenes): the waypoints stay inside, the curve
    between them does not, and a controller refuses it (libfranka's position
    limits) or, in simulation, the joint stops at its range and the arm leaves
    its path. Each round, a joint whose curve leaves its limits by ``v`` has its
    waypoints clipped ``v`` (plus 1 mm) further inside, from the original ones,
    so only the waypoints at the limit move, by about what the curve overshot.
    The curve is sampled beside the waypoints within ``band`` (rad) of a limit
    (a curve through waypoints farther in does not overshoot that far), so a
    path clear of its limits costs one comparison.

    Args:
        times: array, shape (n,): waypoint times (s); q: array, shape (n, dof).
        limits: :class:`RobotLimits`; rests, config: as :class:`JointCurve` and
            :func:`time_scale`.

    Returns:
        (waypoints (n, dof), whether any moved): ``q`` itself when the curve
        is already inside.

    Raises:
        NumericalError: still outside after ``max_rounds`` (or pulled in by more
            than a quarter of a joint's range): no curve through these poses fits.
    """
    cfg = config or TimingConfig()
    t = np.asarray(times, dtype=float)
    q0 = np.asarray(q, dtype=float)
    lo, hi = np.asarray(limits.lower, dtype=float), np.asarray(limits.upper, dtype=float)
    # only near a limit can the curve leave it: sample (at rate_hz) the intervals
    # beside the waypoints within ``band`` of one
    close = (np.minimum(q0 - lo, hi - q0) < band).any(axis=1)
    if not close.any():
        return q0, False
    idx = np.flatnonzero(close)
    a = np.clip(idx - 1, 0, len(t) - 1)
    b = np.clip(idx + 1, 0, len(t) - 1)
    step = 1.0 / cfg.rate_hz
    ts = np.unique(
        np.concatenate([np.arange(t[i], t[j] + step, step) for i, j in zip(a, b, strict=True)])
    )
    ts = ts[ts <= t[-1]]
    Q, pull = q0, np.zeros(q0.shape[1])
    for _ in range(max_rounds + 1):
        pos = JointCurve(t, Q, rests, cfg.curve).evaluate(ts, order=0)[0]
        over = np.maximum(pos - hi, lo - pos).max(axis=0)  # per joint, > 0: outside
        bad = over > 0.0
        if not bad.any():
            return Q, Q is not q0
        pull[bad] += over[bad] + 1e-3
        if np.any(pull > 0.25 * (hi - lo)):
            break
        Q = np.clip(q0, lo + pull, hi - pull)
    worst = int(np.argmax(over))
    raise NumericalError(
        f"joint {worst + 1}: the curve through the waypoints leaves its position limits by "
        f"{over[worst]:.3f} rad however they are pulled in (no curve through these poses fits)"
    )
