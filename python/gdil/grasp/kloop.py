"""The K-increment loop of spec §3.4 (Criteria 1–2, K_max, fallback, three modes).

K = 1 uses the sample mean and covariance (Eqs. 14–15); K ≥ 2 fits a K-component
planar GMM by EM (Eqs. 2–12) through a pluggable *fitter* (by default
:class:`gdil.GaussianMixture`). Every K tried is recorded as a :class:`KStep`
so that the boxes of rejected K values can be plotted too.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from ..errors import InvalidInputError
from .footprint import min_area_rectangle
from .geometry import Criterion1Side, GraspBox, criterion1, criterion2, eig_sym2, trim_joints

Criterion1Mode = Literal["both_all", "literal", "filter"]

#: ``fitter(xy (n, 2), K) -> (weights (K,), means (K, 2), covariances (K, 2, 2))``
GmmFitter = Callable[[np.ndarray, int], tuple[np.ndarray, np.ndarray, np.ndarray]]
#: ``retry_fitter(xy, K, attempt) -> (weights, means, covariances)``: the attempt-th
#: extra EM run (attempt ≥ 1), deterministic in (seed, K, attempt)
RetryFitter = Callable[[np.ndarray, int, int], tuple[np.ndarray, np.ndarray, np.ndarray]]
#: ``fill(box) -> fraction of the box footprint covered by the object``
FillFn = Callable[[GraspBox], float]
#: ``on_object(box) -> whether the box centre lies on the object``
CenterFn = Callable[[GraspBox], bool]


@dataclass(frozen=True)
class KStep:
    """One iteration of the K loop: the K boxes and their criteria flags.

    Attributes:
        K: number of components.
        weights, means, covariances: the fitted mixture, shapes (K,), (K, 2), (K, 2, 2).
        boxes: the K grasp boxes (Eq. 13).
        s_w: Criterion-1 flag per box (W ≤ L_max, and fill ≥ min_fill when the
            footprint-fill check is on).
        s_o: Criterion-2 flag (True when no two boxes overlap; True for K = 1).
        overlaps: index pairs of overlapping boxes.
        accepted: this K ended the loop.
        error: why the fit failed (then ``boxes`` is empty).
        fill: per box, the fraction of its footprint covered by the object (empty
            when the fill check is off).
        trimmed: the boxes were shortened at a joint to clear a small overlap
            (``GraspConfig.joint_trim``); ``raw_boxes`` then holds the Eq. (13) boxes.
        attempt: which EM initialisation produced the fit (0 = the spec's
            n_init k-means++ restarts; i ≥ 1 = the i-th extra restart,
            ``GraspConfig.em_retries``).
    """

    K: int
    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    boxes: tuple[GraspBox, ...]
    s_w: tuple[bool, ...]
    s_o: bool
    overlaps: tuple[tuple[int, int], ...] = ()
    accepted: bool = False
    error: str | None = None
    fill: tuple[float, ...] = ()
    trimmed: bool = False
    raw_boxes: tuple[GraspBox, ...] = ()
    attempt: int = 0


@dataclass(frozen=True)
class KLoopResult:
    """Outcome of the K loop for one object.

    Attributes:
        status: ``"accepted"`` (criteria met), ``"fallback"`` or ``"ungraspable"``.
        K: the K whose boxes are the candidates (0 when ungraspable).
        candidates: indices into ``steps[-1 or fallback].boxes`` of the candidate boxes.
        steps: every K tried, in order.
        reason: set when ungraspable (or why a fallback was taken).
    """

    status: str
    K: int
    step: KStep | None
    candidates: tuple[int, ...]
    steps: tuple[KStep, ...] = field(default_factory=tuple)
    reason: str | None = None

    @property
    def boxes(self) -> list[GraspBox]:
        """The candidate boxes g^c = {g^c_1 … g^c_{N_c}}."""
        if self.step is None:
            return []
        return [self.step.boxes[i] for i in self.candidates]


def sample_gaussian(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sample mean and ML (1/N) covariance, Eqs. (14)–(15)."""
    mu = xy.mean(axis=0)
    d = xy - mu
    return mu, (d.T @ d) / len(xy)


def _flags(
    K: int,
    boxes: tuple[GraspBox, ...],
    *,
    l_max: float,
    side: Criterion1Side,
    fill_fn: FillFn | None,
    min_fill: float,
    fill_all_k: bool,
    center_fn: CenterFn | None,
    min_fill_split: float | None = None,
) -> tuple[tuple[bool, ...], tuple[float, ...]]:
    s_w = tuple(criterion1(b, l_max, side) for b in boxes)
    fill: tuple[float, ...] = ()
    if fill_fn is not None:
        fill = tuple(float(fill_fn(b)) for b in boxes)
        if K == 1 or fill_all_k:
            lo = min_fill if K == 1 or min_fill_split is None else min_fill_split
            s_w = tuple(ok and f >= lo for ok, f in zip(s_w, fill, strict=True))
    if center_fn is not None:
        s_w = tuple(ok and bool(center_fn(b)) for ok, b in zip(s_w, boxes, strict=True))
    return s_w, fill


_FLAG_KEYS = ("l_max", "side", "fill_fn", "min_fill", "fill_all_k", "center_fn", "min_fill_split")


def _step(
    K: int,
    weights: np.ndarray,
    means: np.ndarray,
    covs: np.ndarray,
    *,
    f_s: float,
    l_max: float,
    side: Criterion1Side,
    eps_area: float,
    iou: float,
    fill_fn: FillFn | None,
    min_fill: float,
    fill_all_k: bool,
    center_fn: CenterFn | None,
    min_fill_split: float | None = None,
    joint_trim: float | None = None,
    attempt: int = 0,
) -> KStep:
    boxes = tuple(GraspBox.from_gaussian(m, c, f_s) for m, c in zip(means, covs, strict=True))
    fl = dict(
        l_max=l_max,
        side=side,
        fill_fn=fill_fn,
        min_fill=min_fill,
        fill_all_k=fill_all_k,
        center_fn=center_fn,
        min_fill_split=min_fill_split,
    )
    s_w, fill = _flags(K, boxes, **fl)
    if K == 1:
        return KStep(K, weights, means, covs, boxes, s_w, True, (), fill=fill, attempt=attempt)
    memo: dict[tuple[GraspBox, GraspBox], bool] = {}
    s_o, pairs = criterion2(list(boxes), eps_area, iou, memo)
    if not s_o and joint_trim is not None and joint_trim > 0:
        trimmed, ok = trim_joints(list(boxes), joint_trim, eps_area, iou, memo)
        if ok:
            new = tuple(trimmed)
            s_w2, fill2 = _flags(K, new, **fl)
            return KStep(
                K,
                weights,
                means,
                covs,
                new,
                s_w2,
                True,
                (),
                fill=fill2,
                trimmed=True,
                raw_boxes=boxes,
                attempt=attempt,
            )
    return KStep(K, weights, means, covs, boxes, s_w, s_o, tuple(pairs), fill=fill, attempt=attempt)


def _keep(st: KStep, mode: str) -> tuple[int, ...]:
    """Candidate indices if ``st`` ends the loop under ``mode``, else ``()``."""
    if st.error is not None or not st.s_o:
        return ()
    if mode == "both_all" and all(st.s_w):
        return tuple(range(st.K))
    if mode == "literal":
        return tuple(range(st.K))
    if mode == "filter" and any(st.s_w):
        return tuple(i for i, ok in enumerate(st.s_w) if ok)
    return ()


def run_kloop(
    xy: np.ndarray,
    fitter: GmmFitter,
    *,
    l_max: float,
    f_s: float = 1.25,
    k_max: int = 8,
    mode: Criterion1Mode = "both_all",
    side: Criterion1Side = "W",
    eps_area: float = 0.0,
    iou: float = 0.0,
    fill_fn: FillFn | None = None,
    min_fill: float = 0.0,
    fill_all_k: bool = False,
    center_fn: CenterFn | None = None,
    min_fill_split: float | None = None,
    joint_trim: float | None = None,
    retry_fitter: RetryFitter | None = None,
    retries: int = 0,
    square_ratio: float | None = None,
) -> KLoopResult:
    """Run the K-increment loop of spec §3.4 on planar points.

    Args:
        xy: array, shape (n, 2), finite table-plane coordinates.
        fitter: EM fitter used for K ≥ 2.
        l_max: gripper maximum opening L_max (m), Criterion 1.
        f_s: Eq. (13) scale factor.
        k_max: largest K tried (spec A7, default 8).
        mode: ``both_all`` (every box meets Criterion 1 and no overlap; default),
            ``literal`` (for K ≥ 2 only Criterion 2), ``filter`` (no overlap, keep the
            boxes meeting Criterion 1 if any remain).
        side: which box side Criterion 1 tests (``W`` paper, ``H`` option).
        eps_area, iou: Criterion-2 thresholds (0 = exact positive-area test).
        fill_fn, min_fill: optional footprint-fill check added to Criterion 1: a
            box also needs ``fill_fn(box) >= min_fill`` (see ``GraspConfig.min_fill``);
            applied to the K = 1 box only unless ``fill_all_k``.
        min_fill_split: the fill threshold for the boxes of K ≥ 2 fits (with
            ``fill_all_k``); ``None`` = ``min_fill``.
        center_fn: optional check joined to Criterion 1 for every box: its centre
            (the grasp point) must lie on the object.
        joint_trim: when set, a fit whose boxes overlap only by a sliver at a
            joint is made to meet Criterion 2 by shortening boxes along their
            long axes, each by at most this fraction of its W
            (:func:`gdil.grasp.geometry.trim_joints`; ``GraspConfig.joint_trim``).
        retry_fitter, retries: when the fit of some K ≥ 2 does not end the loop,
            up to ``retries`` further EM runs ``retry_fitter(xy, K, attempt)``
            (attempt = 1, 2, …; deterministic seeds) are tried in order and the
            first one that ends the loop is taken (``GraspConfig.em_retries``).
        square_ratio: when λ_max/λ_min of the K = 1 covariance is at most this,
            the K = 1 box takes its angle from the minimum-area rectangle of
            ``xy`` (same centre, W and H; ``GraspConfig.square_ratio``).

    Returns:
        The candidates and the record of every K tried (for a K with retries,
        the fit that was kept: the accepted one, else the spec's fit). When no K
        meets the criteria, the fallback of §3.4 keeps, among the K values with
        S_O = 1, the one with most boxes meeting Criterion 1 (those boxes are
        the candidates); if there is none the object is ungraspable.
    """
    if mode not in ("both_all", "literal", "filter"):
        raise InvalidInputError(
            f"criterion1_mode: must be 'both_all', 'literal' or 'filter', got {mode!r}"
        )
    if k_max < 1:
        raise InvalidInputError(f"k_max: must be >= 1, got {k_max}")
    opts = dict(
        f_s=f_s,
        l_max=l_max,
        side=side,
        eps_area=eps_area,
        iou=iou,
        fill_fn=fill_fn,
        min_fill=min_fill,
        fill_all_k=fill_all_k,
        center_fn=center_fn,
        min_fill_split=min_fill_split,
        joint_trim=joint_trim,
    )
    mu, cov = sample_gaussian(xy)
    first = _step(1, np.ones(1), mu[None], cov[None], **opts)
    lam_max, lam_min, _ = eig_sym2(cov)
    if square_ratio is not None and lam_max <= square_ratio * lam_min:
        b = first.boxes[0]
        theta = min_area_rectangle(xy)[0]
        boxes = (GraspBox(b.x, b.y, theta, b.W, b.H),)
        s_w, fill = _flags(1, boxes, **{k: opts[k] for k in _FLAG_KEYS})
        first = replace(first, boxes=boxes, s_w=s_w, fill=fill)
    steps: list[KStep] = [first]
    if first.s_w[0]:
        first = _accept(first)
        return KLoopResult("accepted", 1, first, (0,), (first,))
    n = len(xy)

    def attempt_fit(K: int, attempt: int) -> KStep:
        try:
            if attempt == 0:
                w, m, c = fitter(xy, K)
            else:
                assert retry_fitter is not None
                w, m, c = retry_fitter(xy, K, attempt)
            return _step(K, np.asarray(w), np.asarray(m), np.asarray(c), attempt=attempt, **opts)
        except Exception as exc:  # noqa: BLE001 - a failed fit only rejects this K
            e2, e3 = np.zeros((0, 2)), np.zeros((0, 2, 2))
            return KStep(
                K, np.zeros(0), e2, e3, (), (), False, (), False, str(exc), attempt=attempt
            )

    n_retries = retries if retry_fitter is not None else 0
    for K in range(2, k_max + 1):
        if n < K:
            break
        st = attempt_fit(K, 0)
        keep = _keep(st, mode)
        for attempt in range(1, n_retries + 1):
            if keep:
                break
            alt = attempt_fit(K, attempt)
            alt_keep = _keep(alt, mode)
            if alt_keep:
                st, keep = alt, alt_keep
        if keep:
            st = _accept(st)
            steps.append(st)
            return KLoopResult("accepted", K, st, keep, tuple(steps))
        steps.append(st)
    # fallback: among the K tried with S_O = 1, the one with the most S_W = 1 boxes
    best: KStep | None = None
    for st in steps:
        if st.error is None and st.s_o and sum(st.s_w) > 0:
            if best is None or sum(st.s_w) > sum(best.s_w):
                best = st
    if best is None and fill_fn is not None:
        # last resort: the paper's own Criterion 1 on the single K = 1 box (the
        # fill check is an addition; it must not make a part ungraspable that
        # the paper's loop would grasp)
        b0 = steps[0].boxes[0]
        if criterion1(b0, l_max, side) and (center_fn is None or center_fn(b0)):
            steps[0] = _accept(steps[0])
            return KLoopResult(
                "fallback",
                1,
                steps[0],
                (0,),
                tuple(steps),
                "fill check relaxed: K = 1 box (paper's Criterion 1)",
            )
    if best is None:
        tried = steps[-1].K
        return KLoopResult(
            "ungraspable",
            0,
            None,
            (),
            tuple(steps),
            f"no K in 1..{tried} gives a non-overlapping box that fits the gripper "
            f"(L_max = {l_max:.3f} m)",
        )
    idx = steps.index(best)
    best = _accept(best)
    steps[idx] = best
    keep = tuple(i for i, ok in enumerate(best.s_w) if ok)
    return KLoopResult("fallback", best.K, best, keep, tuple(steps))


def _accept(st: KStep) -> KStep:
    return replace(st, accepted=True)
