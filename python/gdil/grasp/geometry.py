"""Planar grasp-box geometry: Eq. (1), Eq. (13) and Criteria 1–2 (spec §3.1, §3.3, §3.4).

A grasp box is the oriented rectangle that circumscribes the f_s-scaled 1-σ
ellipse of one Gaussian component in the table plane. Overlap (Criterion 2) is
tested exactly with the separating-axis theorem; an area threshold ε_A > 0 (or
an IoU threshold) switches to polygon clipping.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from itertools import combinations
from typing import Literal

import numpy as np

from .._validation import as_float_array
from ..errors import InvalidInputError

#: Two boxes whose projections overlap by less than this (metres) only touch.
TOUCH_TOL = 1e-12

Criterion1Side = Literal["W", "H"]


def _ro(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def wrap_half_pi(theta: float) -> float:
    """Wrap an axis angle (defined modulo π) to the interval (−π/2, π/2]."""
    t = math.fmod(float(theta), math.pi)
    if t <= -math.pi / 2:
        t += math.pi
    elif t > math.pi / 2:
        t -= math.pi
    return t


def eig_sym2(cov: np.ndarray) -> tuple[float, float, float]:
    """Closed-form eigen-decomposition of a symmetric 2×2 matrix.

    Returns ``(lam_max, lam_min, theta)`` with ``theta`` the angle of the
    major eigenvector, wrapped to (−π/2, π/2]; ``theta = 0`` for an isotropic
    matrix. Negative round-off eigenvalues are clamped to 0.
    """
    a, b, c = float(cov[0, 0]), 0.5 * (float(cov[0, 1]) + float(cov[1, 0])), float(cov[1, 1])
    mean = 0.5 * (a + c)
    half = 0.5 * (a - c)
    r = math.hypot(half, b)
    lam_max = max(mean + r, 0.0)
    lam_min = max(mean - r, 0.0)
    theta = 0.0 if r == 0.0 else wrap_half_pi(0.5 * math.atan2(2.0 * b, a - c))
    return lam_max, lam_min, theta


@dataclass(frozen=True)
class GraspBox:
    """Oriented planar grasp box g = (x_t, y_t, θ_t, W, H) of Eq. (1).

    Attributes:
        x, y: centre in the table plane (metres, base frame).
        theta: angle between the long side W and the base X axis, in (−π/2, π/2].
        W: long side (along the major axis v_max).
        H: short side (along the minor axis v_min); the jaws close along it.
    """

    x: float
    y: float
    theta: float
    W: float
    H: float

    def __post_init__(self) -> None:
        vals = (self.x, self.y, self.theta, self.W, self.H)
        if not all(math.isfinite(v) for v in vals):
            raise InvalidInputError(f"GraspBox: all fields must be finite, got {vals}")
        if self.W < 0 or self.H < 0:
            raise InvalidInputError(f"GraspBox: W and H must be >= 0, got {self.W}, {self.H}")
        if self.H > self.W:  # keep W the long side
            w, h = self.H, self.W
            object.__setattr__(self, "W", w)
            object.__setattr__(self, "H", h)
            object.__setattr__(self, "theta", self.theta + math.pi / 2)
        object.__setattr__(self, "theta", wrap_half_pi(self.theta))

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_gaussian(cls, mean: object, cov: object, f_s: float = 1.25) -> GraspBox:
        """Grasp box of one Gaussian by Eq. (13) (resolved reading, spec A3).

        ``W = 2 f_s √λ_max``, ``H = √(λ_min/λ_max)·W (= 2 f_s √λ_min)``, centre μ,
        θ_t = angle of the major eigenvector v_max.

        Args:
            mean: array, shape (2,).
            cov: array, shape (2, 2), symmetric positive semi-definite.
            f_s: long-side scale factor (paper: 1.25).
        """
        mu = as_float_array("mean", mean, shape=(2,))
        sig = as_float_array("cov", cov, shape=(2, 2))
        if not (f_s > 0 and math.isfinite(f_s)):
            raise InvalidInputError(f"f_s: must be a positive finite number, got {f_s}")
        lam_max, lam_min, theta = eig_sym2(sig)
        w = 2.0 * f_s * math.sqrt(lam_max)
        h = math.sqrt(lam_min / lam_max) * w if lam_max > 0 else 0.0
        return cls(float(mu[0]), float(mu[1]), theta, w, min(h, w))

    # ------------------------------------------------------------------ derived geometry
    @cached_property
    def center(self) -> np.ndarray:
        """Centre (x, y), shape (2,)."""
        return _ro(np.array([self.x, self.y]))

    @cached_property
    def v_max(self) -> np.ndarray:
        """Unit major axis (along W), shape (2,)."""
        return _ro(np.array([math.cos(self.theta), math.sin(self.theta)]))

    @cached_property
    def v_min(self) -> np.ndarray:
        """Unit minor axis (along H, the jaw closing direction), shape (2,)."""
        return _ro(np.array([-math.sin(self.theta), math.cos(self.theta)]))

    @property
    def area(self) -> float:
        return self.W * self.H

    @cached_property
    def corners(self) -> np.ndarray:
        """Corners μ ± (W/2) v_max ± (H/2) v_min, counter-clockwise, shape (4, 2)."""
        c, u, v = self.center, 0.5 * self.W * self.v_max, 0.5 * self.H * self.v_min
        return _ro(np.array([c - u - v, c + u - v, c + u + v, c - u + v]))

    def contains(self, xy: object, margin: float = 0.0) -> np.ndarray:
        """Boolean mask of the points inside the box (grown by ``margin``).

        Args:
            xy: array, shape (n, 2).
        """
        p = np.asarray(xy, dtype=float).reshape(-1, 2) - self.center
        a = np.abs(p @ self.v_max) <= 0.5 * self.W + margin
        b = np.abs(p @ self.v_min) <= 0.5 * self.H + margin
        return a & b

    def as_tuple(self) -> tuple[float, float, float, float, float]:
        """(x, y, θ, W, H)."""
        return (self.x, self.y, self.theta, self.W, self.H)


# ---------------------------------------------------------------------- Criterion 1
def criterion1(box: GraspBox, l_max: float, side: Criterion1Side = "W") -> bool:
    """Criterion 1, S_W: the box fits the gripper, ``side ∈ [0, L_max]``.

    ``side="W"`` tests the long side (paper); ``side="H"`` the short side.
    """
    if side == "W":
        s = box.W
    elif side == "H":
        s = box.H
    else:
        raise InvalidInputError(f"criterion1_side: must be 'W' or 'H', got {side!r}")
    return 0.0 <= s <= l_max


# ---------------------------------------------------------------------- Criterion 2
def _sat_overlap(a: GraspBox, b: GraspBox, tol: float) -> bool:
    """Separating-axis test on the 4 edge normals; positive-area overlap only."""
    # quick reject: bounding circles apart
    r = 0.5 * (math.hypot(a.W, a.H) + math.hypot(b.W, b.H))
    if math.hypot(a.x - b.x, a.y - b.y) >= r + tol:
        return False
    ca, cb = a.corners, b.corners
    for axis in (a.v_max, a.v_min, b.v_max, b.v_min):
        # the projections as numpy computes them (BLAS matrix-vector products),
        # their extremes by Python's min/max (exact, and cheaper on 4 values)
        pa, pb = (ca @ axis).tolist(), (cb @ axis).tolist()
        lo = max(min(pa), min(pb))
        hi = min(max(pa), max(pb))
        if hi - lo <= tol:  # separated or only touching along this axis
            return False
    return True


def _clip(subject: list[tuple[float, float]], clip: np.ndarray) -> list[tuple[float, float]]:
    """Sutherland–Hodgman clipping of a polygon by a convex CCW polygon."""
    out = subject
    n = len(clip)
    for i in range(n):
        if not out:
            break
        x1, y1 = clip[i]
        x2, y2 = clip[(i + 1) % n]
        ex, ey = x2 - x1, y2 - y1

        def side(p: tuple[float, float], x1=x1, y1=y1, ex=ex, ey=ey) -> float:
            return ex * (p[1] - y1) - ey * (p[0] - x1)

        inp, out = out, []
        for j in range(len(inp)):
            p, q = inp[j], inp[(j + 1) % len(inp)]
            sp, sq = side(p), side(q)
            if sp >= 0:
                out.append(p)
            if (sp >= 0) != (sq >= 0):
                t = sp / (sp - sq)
                out.append((p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])))
    return out


def _polygon_area(poly: list[tuple[float, float]]) -> float:
    if len(poly) < 3:
        return 0.0
    s = 0.0
    for i in range(len(poly)):
        x1, y1 = poly[i]
        x2, y2 = poly[(i + 1) % len(poly)]
        s += x1 * y2 - x2 * y1
    return abs(0.5 * s)


def intersection_area(a: GraspBox, b: GraspBox) -> float:
    """Area of the intersection of two oriented boxes (polygon clipping), m²."""
    if a.area == 0.0 or b.area == 0.0 or not _sat_overlap(a, b, 0.0):
        return 0.0
    poly = _clip([tuple(p) for p in a.corners], b.corners)
    return _polygon_area(poly)


def boxes_overlap(
    a: GraspBox, b: GraspBox, eps_area: float = 0.0, iou: float = 0.0, tol: float = TOUCH_TOL
) -> bool:
    """Whether two boxes overlap in the sense of Criterion 2 (spec A6).

    With the defaults (ε_A = 0, IoU threshold 0) this is the exact positive-area
    test of the separating-axis theorem: boxes that only touch do not overlap.
    With ``eps_area > 0`` or ``iou > 0`` the intersection area is computed by
    polygon clipping and the boxes overlap when it exceeds ``eps_area`` and the
    IoU exceeds ``iou``.
    """
    if eps_area <= 0.0 and iou <= 0.0:
        return _sat_overlap(a, b, tol)
    inter = intersection_area(a, b)
    if inter <= eps_area:
        return False
    if iou > 0.0:
        union = a.area + b.area - inter
        return union > 0 and inter / union > iou
    return True


def criterion2(
    boxes: list[GraspBox],
    eps_area: float = 0.0,
    iou: float = 0.0,
    memo: dict[tuple[GraspBox, GraspBox], bool] | None = None,
) -> tuple[bool, list[tuple[int, int]]]:
    """Criterion 2, S_O: no two boxes overlap. Returns ``(S_O, overlapping pairs)``.

    ``memo`` caches the outcome per pair of boxes (with the same ``eps_area`` and
    ``iou``) across calls, for repeated tests of mostly unchanged boxes
    (:func:`trim_joints`).
    """
    pairs = []
    for (i, a), (j, b) in combinations(enumerate(boxes), 2):
        if memo is None:
            hit = boxes_overlap(a, b, eps_area, iou)
        else:
            hit = memo.get((a, b))
            if hit is None:
                hit = memo[(a, b)] = boxes_overlap(a, b, eps_area, iou)
        if hit:
            pairs.append((i, j))
    return (not pairs), pairs


# ---------------------------------------------------------------------- joint trimming
#: Gap (m) left between two boxes after trimming, so that float rounding cannot
#: turn "touching" back into a positive-area overlap.
TRIM_GAP = 1e-9


def trim_cut(a: GraspBox, b: GraspBox) -> tuple[float, float]:
    """Shortest cut of ``a`` along its long axis that clears its overlap with ``b``.

    The intersection polygon P = a ∩ b is clipped exactly; cutting ``a`` at the
    end nearer ``b`` back to the nearest vertex of P (plus :data:`TRIM_GAP`)
    leaves a and b with a zero-area intersection. Returns ``(cut, sign)``: the
    length (m) removed from W and the end it is removed from (+1 = the +v_max
    end); ``(0, 0)`` when the boxes do not overlap.
    """
    if a.area == 0.0 or b.area == 0.0 or not _sat_overlap(a, b, TOUCH_TOL):
        return 0.0, 0.0
    poly = _clip([tuple(p) for p in a.corners], b.corners)
    if _polygon_area(poly) <= 0.0:
        return 0.0, 0.0
    s = (np.asarray(poly) - a.center) @ a.v_max
    cut_hi = 0.5 * a.W - float(s.min()) + TRIM_GAP  # keep s ≤ min s(P)
    cut_lo = float(s.max()) + 0.5 * a.W + TRIM_GAP  # keep s ≥ max s(P)
    return (cut_hi, 1.0) if cut_hi <= cut_lo else (cut_lo, -1.0)


def shorten(box: GraspBox, cut: float, sign: float) -> GraspBox:
    """``box`` with ``cut`` (m) removed from its long side at the ``sign`` end.

    The centre moves by cut/2 away from that end; θ_t is kept, and H is capped
    at the new W so that W stays the long side.
    """
    w = max(box.W - cut, 0.0)
    shift = -0.5 * sign * (box.W - w)
    return GraspBox(
        box.x + shift * math.cos(box.theta),
        box.y + shift * math.sin(box.theta),
        box.theta,
        w,
        min(box.H, w),
    )


def trim_joints(
    boxes: list[GraspBox],
    max_frac: float,
    eps_area: float = 0.0,
    iou: float = 0.0,
    memo: dict[tuple[GraspBox, GraspBox], bool] | None = None,
) -> tuple[list[GraspBox], bool]:
    """Remove the small overlaps of neighbouring boxes at the joint of two sub-parts.

    Where two components of a composite part meet (the corner of an L, the
    joints of a U), EM's soft assignment lets each Gaussian take a little of the
    other sub-part, so the 1-σ boxes of Eq. (13) can overlap by a thin sliver
    although the components model different sub-parts. For every overlapping
    pair (Criterion 2 with ``eps_area`` / ``iou``) the one box end whose cut
    along its own long axis is the shortest is cut back until the boxes only
    touch (:func:`trim_cut`). A box may lose at most ``max_frac`` of its
    original long side W in total; a larger overlap is a real one and is left
    alone. Boxes only ever get shorter, so Criterion 1 (``W ≤ L_max``) is kept.

    Args:
        boxes: the boxes of one fit.
        max_frac: largest total fraction of a box's W that may be cut, in [0, 1).
        memo: pair outcomes of :func:`criterion2` already known (same
            ``eps_area``, ``iou``), e.g. from the test that found the overlap.

    Returns:
        ``(boxes, ok)``: the trimmed boxes and whether no pair overlaps any more
        (``ok`` False → the input boxes are returned unchanged).
    """
    orig = list(boxes)
    out = list(boxes)
    budget = [max_frac * b.W for b in orig]
    if memo is None:
        memo = {}  # only the cut box changes from one pass to the next
    for _ in range(4 * len(out)):  # each pass clears at least one pair or stops
        ok, pairs = criterion2(out, eps_area, iou, memo)
        if ok:
            return out, True
        i, j = pairs[0]
        best: tuple[float, int, float, float] | None = None  # (fraction, box, cut, sign)
        for k, other in ((i, j), (j, i)):
            cut, sign = trim_cut(out[k], out[other])
            used = orig[k].W - out[k].W
            if cut > 0 and used + cut <= budget[k]:
                frac = cut / orig[k].W
                if best is None or frac < best[0]:
                    best = (frac, k, cut, sign)
        if best is None:
            return orig, False
        _, k, cut, sign = best
        out[k] = shorten(out[k], cut, sign)
    ok, _ = criterion2(out, eps_area, iou, memo)
    return (out, True) if ok else (orig, False)
