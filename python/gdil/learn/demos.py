"""Demonstrations: time-stamped end-effector paths (spec §4.1, issue 4).

A :class:`Demonstration` holds times (n,), positions (n, 3) and optional
orientations (n, 4) as unit quaternions in **w, x, y, z** order (hence the
field name ``quat_wxyz``). Several demonstrations of one sub-motion, of
different lengths and speeds, are aligned with DTW (:func:`align_demonstrations`,
built on :func:`gdil.align`) before a DMP learns them.

Files
-----
``.npz`` (``numpy.savez``): keys ``t`` (n,), ``positions`` (n, 3) and
optionally ``quat_wxyz`` (n, 4). Other keys are ignored.

``.csv``: comma-separated with a **required header line** naming the columns
``t,x,y,z`` and optionally all of ``qw,qx,qy,qz`` (any order, case-insensitive,
surrounding spaces ignored; other columns are ignored). Times in seconds,
positions in metres. Example::

    t,x,y,z,qw,qx,qy,qz
    0.00,0.30,0.00,0.50,0,1,0,0
    0.01,0.30,0.00,0.49,0,1,0,0

:func:`load` only reads: it never modifies, renames or locks the user's file.

Synthetic data
--------------
:func:`synthetic` makes reproducible human-like demonstrations of one
sub-motion: a minimum-jerk path through via-points (a piecewise quintic with
continuous derivatives up to the 4th at the via-points and zero velocity and
acceleration at both ends, i.e. the minimum-jerk trajectory with via-point
times spread by chord length), with per-demonstration amplitude variation,
a random smooth monotone time warp, a random duration (so lengths differ) and
Gaussian sensor noise. :func:`segment_demos` and :func:`pick_and_place_demos`
produce the default pick-and-place segments (approach, grasp descent, lift,
transport, place, retreat; spec §4.1) with sensible via-points.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._validation import as_float_array
from ..errors import InvalidInputError, ShapeError
from .dtw import align as _align
from .dtw import median_reference

__all__ = [
    "SEGMENTS",
    "Demonstration",
    "align_demonstrations",
    "load",
    "load_dir",
    "pick_and_place_demos",
    "save",
    "segment_demos",
    "synthetic",
]

#: Default pick-and-place segments, in execution order (spec §4.1, §4.7).
SEGMENTS: tuple[str, ...] = ("approach", "grasp_descent", "lift", "transport", "place", "retreat")

_QUAT_TOL = 1e-3


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64, order="C", copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One demonstrated end-effector path.

    Parameters
    ----------
    times : array, shape (n,)
        Time stamps in seconds, strictly increasing, n >= 2.
    positions : array, shape (n, 3)
        End-effector positions in metres.
    quat_wxyz : array, shape (n, 4), optional
        Orientations as unit quaternions, scalar first (w, x, y, z).
    name : str
        Free label (e.g. the segment or the source file).

    The arrays are validated, copied and made read-only.
    """

    times: np.ndarray
    positions: np.ndarray
    quat_wxyz: np.ndarray | None = None
    name: str = field(default="")

    def __post_init__(self) -> None:
        t = as_float_array("times", self.times, ndim=1, min_rows=2)
        if not np.all(np.diff(t) > 0):
            k = int(np.flatnonzero(np.diff(t) <= 0)[0])
            raise InvalidInputError(
                f"times: must be strictly increasing; times[{k + 1}] = {t[k + 1]!r} <= "
                f"times[{k}] = {t[k]!r} (sort the samples or drop duplicates)"
            )
        p = as_float_array("positions", self.positions, ndim=2)
        if p.shape[1] != 3:
            raise ShapeError(f"positions must have shape (n, 3), got {p.shape}")
        if len(p) != len(t):
            raise ShapeError(
                f"positions has {len(p)} samples but times has {len(t)}; they must match"
            )
        q = self.quat_wxyz
        if q is not None:
            q = as_float_array("quat_wxyz", q, ndim=2)
            if q.shape != (len(t), 4):
                raise ShapeError(f"quat_wxyz must have shape ({len(t)}, 4), got {q.shape}")
            norms = np.linalg.norm(q, axis=1)
            bad = np.flatnonzero(np.abs(norms - 1.0) > _QUAT_TOL)
            if bad.size:
                raise InvalidInputError(
                    f"quat_wxyz: row {int(bad[0])} has norm {norms[bad[0]]:.6g}; orientations "
                    "must be unit quaternions (w, x, y, z); normalise them first"
                )
            q = _readonly(q)
        object.__setattr__(self, "times", _readonly(t))
        object.__setattr__(self, "positions", _readonly(p))
        object.__setattr__(self, "quat_wxyz", q)
        if not isinstance(self.name, str):
            raise InvalidInputError(f"name: must be a str, got {type(self.name).__name__}")

    def __len__(self) -> int:
        return len(self.times)

    @property
    def duration(self) -> float:
        """``times[-1] - times[0]`` in seconds."""
        return float(self.times[-1] - self.times[0])

    @property
    def start(self) -> np.ndarray:
        """First position, shape (3,)."""
        return self.positions[0]

    @property
    def goal(self) -> np.ndarray:
        """Last position, shape (3,)."""
        return self.positions[-1]

    def __repr__(self) -> str:
        q = "" if self.quat_wxyz is None else ", with quat_wxyz"
        nm = f" {self.name!r}" if self.name else ""
        return f"<Demonstration{nm}: {len(self)} samples over {self.duration:.3f} s{q}>"


# --------------------------------------------------------------------------- files


def _as_path(path: object) -> Path:
    try:
        return Path(path)  # type: ignore[arg-type]
    except TypeError as exc:
        raise InvalidInputError(f"path: must be a str or os.PathLike, got {path!r}") from exc


def load(path: str | Path) -> Demonstration:
    """Read one demonstration from ``.npz`` or ``.csv`` (see the module docs).

    The file is only opened for reading.

    Raises
    ------
    FileNotFoundError
        No such file.
    InvalidInputError
        Unknown suffix, missing keys/columns, non-numeric cells, or any
        :class:`Demonstration` validation error (prefixed with the path).
    """
    p = _as_path(path)
    suffix = p.suffix.lower()
    if suffix not in (".npz", ".csv"):
        raise InvalidInputError(f"path: {p} must end in .npz or .csv, got {suffix!r}")
    if not p.is_file():
        raise FileNotFoundError(f"path: no demonstration file at {p}")
    try:
        if suffix == ".npz":
            return _load_npz(p)
        return _load_csv(p)
    except (InvalidInputError, ShapeError) as exc:
        raise type(exc)(f"{p}: {exc}") from None


def _load_npz(p: Path) -> Demonstration:
    try:
        with np.load(p, allow_pickle=False) as z:
            keys = set(z.files)
            missing = [k for k in ("t", "positions") if k not in keys]
            if missing:
                raise InvalidInputError(
                    f"missing key(s) {missing}; an .npz demonstration needs 't' (n,) and "
                    f"'positions' (n, 3), optionally 'quat_wxyz' (n, 4); found {sorted(keys)}"
                )
            t = np.array(z["t"])
            pos = np.array(z["positions"])
            q = np.array(z["quat_wxyz"]) if "quat_wxyz" in keys else None
    except (OSError, ValueError) as exc:
        if isinstance(exc, InvalidInputError):
            raise
        raise InvalidInputError(f"cannot read as .npz ({exc})") from exc
    return Demonstration(t, pos, q, name=p.stem)


_CSV_POS = ("t", "x", "y", "z")
_CSV_QUAT = ("qw", "qx", "qy", "qz")


def _load_csv(p: Path) -> Demonstration:
    with p.open("r", newline="", encoding="utf-8") as fh:
        rows = [r for r in csv.reader(fh) if r and any(c.strip() for c in r)]
    if not rows:
        raise InvalidInputError("empty file; a .csv demonstration needs a header line t,x,y,z")
    header = [c.strip().lower() for c in rows[0]]
    missing = [c for c in _CSV_POS if c not in header]
    if missing:
        raise InvalidInputError(
            f"header must name the columns t,x,y,z (optionally qw,qx,qy,qz); missing "
            f"{missing} in header {rows[0]} (is the header line absent?)"
        )
    quat_cols = [c for c in _CSV_QUAT if c in header]
    if quat_cols and len(quat_cols) != 4:
        raise InvalidInputError(
            f"orientation columns must be all of qw,qx,qy,qz or none, got {quat_cols}"
        )
    want = list(_CSV_POS) + quat_cols
    idx = [header.index(c) for c in want]
    data = np.empty((len(rows) - 1, len(want)))
    for r, row in enumerate(rows[1:]):
        if len(row) < len(header):
            raise InvalidInputError(
                f"line {r + 2} has {len(row)} field(s), the header has {len(header)}"
            )
        try:
            data[r] = [float(row[i]) for i in idx]
        except ValueError as exc:
            raise InvalidInputError(f"line {r + 2}: non-numeric value ({exc})") from None
    q = data[:, 4:8] if quat_cols else None
    return Demonstration(data[:, 0], data[:, 1:4], q, name=p.stem)


def load_dir(directory: str | Path, pattern: str = "*.npz") -> list[Demonstration]:
    """Load every file matching ``pattern`` in ``directory``, sorted by name."""
    d = _as_path(directory)
    if not d.is_dir():
        raise FileNotFoundError(f"directory: {d} is not a directory")
    files = sorted(f for f in d.glob(pattern) if f.is_file())
    if not files:
        raise InvalidInputError(f"directory: no file matches {pattern!r} in {d}")
    return [load(f) for f in files]


def save(demo: Demonstration, path: str | Path, *, overwrite: bool = False) -> Path:
    """Write ``demo`` as ``.npz`` or ``.csv`` (chosen by the suffix); returns the path.

    Refuses to replace an existing file unless ``overwrite=True``.
    """
    if not isinstance(demo, Demonstration):
        raise InvalidInputError(f"demo: must be a Demonstration, got {type(demo).__name__}")
    p = _as_path(path)
    suffix = p.suffix.lower()
    if suffix not in (".npz", ".csv"):
        raise InvalidInputError(f"path: {p} must end in .npz or .csv, got {suffix!r}")
    if p.exists() and not overwrite:
        raise FileExistsError(f"path: {p} exists; pass overwrite=True to replace it")
    if suffix == ".npz":
        arrays = {"t": demo.times, "positions": demo.positions}
        if demo.quat_wxyz is not None:
            arrays["quat_wxyz"] = demo.quat_wxyz
        with p.open("wb") as fh:
            np.savez(fh, **arrays)
    else:
        cols = [demo.times[:, None], demo.positions]
        header = "t,x,y,z"
        if demo.quat_wxyz is not None:
            cols.append(demo.quat_wxyz)
            header += ",qw,qx,qy,qz"
        # repr-precision floats: a CSV round trip is exact.
        np.savetxt(p, np.hstack(cols), delimiter=",", header=header, comments="", fmt="%.17g")
    return p


# ------------------------------------------------------------------ alignment


def align_demonstrations(
    demos: Sequence[Demonstration],
    reference: int | None = None,
    *,
    window: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """DTW-align the positions of several demonstrations (spec §4.2 steps 1–4).

    Parameters
    ----------
    demos : list of Demonstration
        At least one; all positions are (n_i, 3).
    reference : int or None
        Reference index; ``None`` = median length (see :func:`gdil.dtw.median_reference`).
    window : int or None
        Optional Sakoe–Chiba radius in samples.

    Returns
    -------
    t : array, shape (T,)
        The common grid ``t_i = i * T_r / (T - 1)`` (spec §4.2 step 4), starting at 0,
        spanning the reference's duration ``T_r``.
    Y : array, shape (n_demos, T, 3)
        Aligned positions.
    """
    if isinstance(demos, Demonstration):
        demos = [demos]
    if not isinstance(demos, Sequence) or len(demos) == 0:
        raise InvalidInputError("demos: needs at least one Demonstration")
    for k, dm in enumerate(demos):
        if not isinstance(dm, Demonstration):
            raise InvalidInputError(f"demos[{k}]: must be a Demonstration, got {type(dm).__name__}")
    ref = median_reference([len(d) for d in demos]) if reference is None else reference
    y = _align([d.positions for d in demos], ref, window=window)
    ref = int(ref) % len(demos)
    t = np.linspace(0.0, demos[ref].duration, y.shape[1])
    return t, y


# ------------------------------------------------------------- synthetic data


def _vec3(name: str, x: object) -> np.ndarray:
    return as_float_array(name, x, shape=(3,))


def _min_jerk_coeffs(points: np.ndarray, knots: np.ndarray) -> np.ndarray:
    """Minimum-jerk trajectory through ``points`` at times ``knots`` (0..1).

    Piecewise quintic, C⁴ at interior knots, zero velocity and acceleration at
    both ends (the Euler–Lagrange solution of ∫ jerk² with via-points).
    Returns coefficients (K, 6, d) of ``sum_p c_p * (t - knots[k])**p``.
    """
    k_seg = len(points) - 1
    d = points.shape[1]
    n = 6 * k_seg
    a = np.zeros((n, n))
    rhs = np.zeros((n, d))
    row = 0

    def deriv_row(h: float, order: int) -> np.ndarray:
        r = np.zeros(6)
        for p in range(order, 6):
            r[p] = math.factorial(p) / math.factorial(p - order) * h ** (p - order)
        return r

    for k in range(k_seg):
        h = knots[k + 1] - knots[k]
        c = slice(6 * k, 6 * k + 6)
        a[row, c] = deriv_row(0.0, 0)
        rhs[row] = points[k]
        row += 1
        a[row, c] = deriv_row(h, 0)
        rhs[row] = points[k + 1]
        row += 1
    for order in (1, 2):  # rest at both ends
        a[row, 0:6] = deriv_row(0.0, order)
        row += 1
        h = knots[-1] - knots[-2]
        a[row, n - 6 : n] = deriv_row(h, order)
        row += 1
    for k in range(k_seg - 1):  # C⁴ continuity at via-points
        h = knots[k + 1] - knots[k]
        for order in (1, 2, 3, 4):
            a[row, 6 * k : 6 * k + 6] = deriv_row(h, order)
            a[row, 6 * k + 6 : 6 * k + 12] = -deriv_row(0.0, order)
            row += 1
    coef = np.linalg.solve(a, rhs)
    return coef.reshape(k_seg, 6, d)


def _eval_pw(coef: np.ndarray, knots: np.ndarray, s: np.ndarray) -> np.ndarray:
    k = np.clip(np.searchsorted(knots, s, side="right") - 1, 0, len(knots) - 2)
    u = s - knots[k]
    powers = u[:, None] ** np.arange(6)[None, :]
    return np.einsum("np,npd->nd", powers, coef[k])


def _slerp(q0: np.ndarray, q1: np.ndarray, s: np.ndarray) -> np.ndarray:
    dot = float(np.dot(q0, q1))
    if dot < 0.0:
        q1, dot = -q1, -dot
    if dot > 0.9995:
        q = q0[None] + s[:, None] * (q1 - q0)[None]
    else:
        th = math.acos(dot)
        q = (np.sin((1 - s) * th)[:, None] * q0 + np.sin(s * th)[:, None] * q1) / math.sin(th)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _time_warp(rng: np.random.Generator, strength: float, u: np.ndarray) -> np.ndarray:
    """Random smooth monotone map of [0, 1] onto itself (φ(0)=0, φ(1)=1, φ' > 0)."""
    if strength == 0.0:
        return u
    kk = np.arange(1, 4)
    c = strength * rng.standard_normal(3) / kk
    total = np.abs(c).sum()
    if total > 0.8:  # keep φ' = 1 + Σ c_k cos(kπu) >= 0.2
        c *= 0.8 / total
    return u + (c[None, :] * np.sin(np.pi * kk[None, :] * u[:, None]) / (np.pi * kk)).sum(axis=1)


def _nonneg(name: str, v: object) -> float:
    try:
        f = float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name}: must be a number, got {v!r}") from None
    if not math.isfinite(f) or f < 0:
        raise InvalidInputError(f"{name}: must be finite and >= 0, got {v!r}")
    return f


def synthetic(
    start: object,
    goal: object,
    n_demos: int = 6,
    *,
    via_points: object | None = None,
    duration: float = 2.0,
    rate_hz: float = 100.0,
    seed: int = 0,
    time_warp: float = 0.3,
    amplitude: float = 0.1,
    duration_jitter: float = 0.15,
    noise: float = 5e-4,
    orientations: tuple[object, object] | None = None,
    name: str = "",
) -> list[Demonstration]:
    """Reproducible human-like demonstrations of one sub-motion.

    Every demonstration follows the minimum-jerk path through
    ``start → via_points → goal`` (via-point times spread by chord length)
    with its own variations:

    * amplitude: the path's deviation from the straight start–goal line is
      scaled by ``1 + amplitude·z`` (z ~ N(0, 1), clipped to ±2), and a smooth
      bump ``sin(πs)·w`` with ``w ~ N(0, (0.05·amplitude·L)² I)`` is added
      (L = start–goal distance; zero at both ends, so start and goal are kept);
    * duration: ``duration · exp(duration_jitter·z)``, so lengths differ;
    * time warping: a random smooth monotone warp of strength ``time_warp``
      (``φ(u) = u + Σ_k c_k sin(kπu)/(kπ)``, ``Σ|c_k| <= 0.8``);
    * sensor noise: i.i.d. Gaussian, std ``noise`` metres, on every sample.

    Demonstration ``k`` depends only on ``(seed, k)`` and the shape arguments,
    not on ``n_demos``.

    Parameters
    ----------
    start, goal : array, shape (3,)
        Nominal start and goal positions (m).
    n_demos : int
        Number of demonstrations (>= 1).
    via_points : array, shape (k, 3), optional
        Intermediate points the nominal path passes through.
    duration : float
        Nominal duration (s), > 0.
    rate_hz : float
        Sampling rate (Hz), > 0; times are ``i / rate_hz``.
    seed : int
        Seed of the variations.
    time_warp, amplitude, duration_jitter, noise : float
        Variation strengths, >= 0 (0 switches the variation off).
    orientations : (quat_wxyz_start, quat_wxyz_goal), optional
        If given, each demonstration carries slerped unit quaternions (w, x, y, z)
        following the same warped phase.
    name : str
        Label stored on every demonstration (suffixed with ``#k``).

    Returns
    -------
    list of Demonstration
    """
    p0 = _vec3("start", start)
    p1 = _vec3("goal", goal)
    if isinstance(n_demos, (bool, np.bool_)) or not isinstance(n_demos, (int, np.integer)):
        raise InvalidInputError(f"n_demos: must be an int >= 1, got {n_demos!r}")
    if n_demos < 1:
        raise InvalidInputError(f"n_demos: must be >= 1, got {n_demos}")
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise InvalidInputError(f"seed: must be an int, got {seed!r}")
    dur = _nonneg("duration", duration)
    rate = _nonneg("rate_hz", rate_hz)
    if dur == 0 or rate == 0:
        raise InvalidInputError("duration and rate_hz must be > 0")
    tw = _nonneg("time_warp", time_warp)
    amp = _nonneg("amplitude", amplitude)
    djit = _nonneg("duration_jitter", duration_jitter)
    sig = _nonneg("noise", noise)
    if via_points is None:
        via = np.zeros((0, 3))
    else:
        via = as_float_array("via_points", via_points, ndim=(1, 2))
        via = via.reshape(-1, 3) if via.ndim == 1 and via.size == 3 else via
        if via.ndim != 2 or via.shape[1] != 3:
            raise ShapeError(f"via_points must have shape (k, 3), got {np.shape(via_points)}")
    q_pair = None
    if orientations is not None:
        if not isinstance(orientations, (tuple, list)) or len(orientations) != 2:
            raise InvalidInputError(
                "orientations: must be a pair (quat_wxyz_start, quat_wxyz_goal)"
            )
        q_pair = []
        for nm, q in zip(("orientations[0]", "orientations[1]"), orientations, strict=True):
            qa = as_float_array(nm, q, shape=(4,))
            nq = np.linalg.norm(qa)
            if nq == 0:
                raise InvalidInputError(f"{nm}: zero quaternion")
            q_pair.append(qa / nq)

    points = np.vstack([p0, via, p1])
    chords = np.linalg.norm(np.diff(points, axis=0), axis=1)
    if chords.sum() == 0:
        knots = np.linspace(0.0, 1.0, len(points))
    else:
        # Chord-length knots, with a floor so coincident points keep a time slot.
        chords = np.maximum(chords, 1e-3 * chords.sum() + 1e-12)
        knots = np.concatenate([[0.0], np.cumsum(chords) / chords.sum()])
    coef = _min_jerk_coeffs(points, knots)
    length = float(np.linalg.norm(p1 - p0))

    seqs = np.random.SeedSequence(int(seed) & 0xFFFF_FFFF_FFFF_FFFF).spawn(n_demos)
    out = []
    for k in range(n_demos):
        rng = np.random.default_rng(seqs[k])
        z_amp = float(np.clip(rng.standard_normal(), -2.0, 2.0))
        bump = rng.standard_normal(3) * 0.05 * amp * length
        z_dur = float(np.clip(rng.standard_normal(), -2.5, 2.5))
        t_k = dur * math.exp(djit * z_dur)
        n = max(2, int(round(t_k * rate)) + 1)
        times = np.arange(n) / rate
        u = np.linspace(0.0, 1.0, n)
        s = np.clip(_time_warp(rng, tw, u), 0.0, 1.0)
        nominal = _eval_pw(coef, knots, s)
        line = p0[None] + s[:, None] * (p1 - p0)[None]
        pos = line + (1.0 + amp * z_amp) * (nominal - line)
        pos = pos + np.sin(np.pi * s)[:, None] * bump[None]
        if sig > 0:
            pos = pos + rng.normal(0.0, sig, size=pos.shape)
        quat = None if q_pair is None else _slerp(q_pair[0], q_pair[1], s)
        label = f"{name}#{k}" if name else f"demo#{k}"
        out.append(Demonstration(times, pos, quat, name=label))
    return out


# ----------------------------------------------------- pick-and-place segments

#: Nominal durations (s) of the default segments.
SEGMENT_DURATIONS: Mapping[str, float] = {
    "approach": 2.0,
    "grasp_descent": 1.0,
    "lift": 1.0,
    "transport": 2.5,
    "place": 1.0,
    "retreat": 1.0,
}


def _segment_via(kind: str, p0: np.ndarray, p1: np.ndarray, arc_height: float | None) -> np.ndarray:
    horiz = float(np.linalg.norm((p1 - p0)[:2]))
    if kind in ("approach", "transport"):
        if arc_height is None:
            arc_height = max(0.05, 0.3 * horiz) if kind == "transport" else 0.15 * horiz
        if arc_height == 0:
            return np.zeros((0, 3))
        mid = 0.5 * (p0 + p1)
        if kind == "transport":
            # Over the basket rim: above the higher end point.
            mid[2] = max(p0[2], p1[2]) + arc_height
        else:
            # The approach comes down from the look-out pose: a bulge over the
            # chord, not a climb above the (already high) start, which would
            # leave the arm's top-down workspace.
            mid[2] += arc_height
        return mid[None]
    # Vertical motions (descent, lift, place, retreat): straight, no via-point;
    # the minimum-jerk profile already slows down near the end.
    return np.zeros((0, 3))


def segment_demos(
    kind: str,
    start: object,
    goal: object,
    n_demos: int = 6,
    *,
    seed: int = 0,
    arc_height: float | None = None,
    **kwargs: object,
) -> list[Demonstration]:
    """Synthetic demonstrations of one default pick-and-place segment.

    ``kind`` is one of :data:`SEGMENTS`. ``approach`` and ``transport`` arc
    upwards through a via-point above the midpoint: the transport
    ``arc_height`` above the higher end point (default max(0.05 m,
    0.3·horizontal distance), over the basket rim), the approach
    ``arc_height`` above the chord's midpoint (default 0.15·horizontal
    distance);
    the vertical segments (grasp descent, lift, place, retreat) are straight.
    The nominal duration is :data:`SEGMENT_DURATIONS` [kind] unless
    ``duration`` is passed. Other keyword arguments go to :func:`synthetic`.
    """
    if kind not in SEGMENTS:
        raise InvalidInputError(f"kind: must be one of {SEGMENTS}, got {kind!r}")
    p0 = _vec3("start", start)
    p1 = _vec3("goal", goal)
    if arc_height is not None:
        arc_height = _nonneg("arc_height", arc_height)
    via = _segment_via(kind, p0, p1, arc_height)
    kwargs.setdefault("duration", SEGMENT_DURATIONS[kind])
    kwargs.setdefault("name", kind)
    # Each segment kind gets its own stream of variations for a given seed.
    sub_seed = (int(seed) * 1_000_003 + SEGMENTS.index(kind) + 1) & 0xFFFF_FFFF_FFFF_FFFF
    return synthetic(p0, p1, n_demos, via_points=via if len(via) else None, seed=sub_seed, **kwargs)  # type: ignore[arg-type]


def pick_and_place_demos(
    start: object,
    grasp: object,
    place: object,
    n_demos: int = 6,
    *,
    pregrasp_height: float = 0.10,
    lift_height: float = 0.10,
    above_place_height: float = 0.15,
    retreat_height: float = 0.10,
    seed: int = 0,
    **kwargs: object,
) -> dict[str, list[Demonstration]]:
    """Demonstrations of every default segment of one pick-and-place task.

    Nominal way-points: ``start`` → pre-grasp (``grasp`` + ``pregrasp_height``
    up; spec §4.1: 0.10 m) → ``grasp`` → lifted (``grasp`` + ``lift_height``) →
    above the place point (``place`` + ``above_place_height``) → ``place`` →
    retreat (``place`` + ``retreat_height``). Each segment starts where the
    previous one nominally ends. Returns ``{segment: demos}`` in
    :data:`SEGMENTS` order; keyword arguments go to :func:`segment_demos`.
    """
    s = _vec3("start", start)
    g = _vec3("grasp", grasp)
    pl = _vec3("place", place)
    up = np.array([0.0, 0.0, 1.0])
    heights = {
        "pregrasp_height": pregrasp_height,
        "lift_height": lift_height,
        "above_place_height": above_place_height,
        "retreat_height": retreat_height,
    }
    h = {k: _nonneg(k, v) for k, v in heights.items()}
    pts = [
        s,
        g + h["pregrasp_height"] * up,
        g,
        g + h["lift_height"] * up,
        pl + h["above_place_height"] * up,
        pl,
        pl + h["retreat_height"] * up,
    ]
    return {
        kind: segment_demos(kind, pts[i], pts[i + 1], n_demos, seed=seed, **kwargs)
        for i, kind in enumerate(SEGMENTS)
    }
