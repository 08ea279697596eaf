"""Dynamic time warping and multi-demonstration alignment (spec §4.2, Eqs. 28–30).

The kernels run in Rust (:mod:`gdil._core`) with the GIL released.

Conventions (shared with tslearn and dtaidistance):

* ``metric="euclidean"`` accumulates the point-wise Euclidean distance
  ``d(i, j) = ||a_i - b_j||`` (the paper's Eq. 29) and returns the accumulated
  cost (Eq. 30). ``metric="sqeuclidean"`` accumulates squared distances and
  returns the square root of the total, like ``dtaidistance.dtw_ndim.distance``
  and ``tslearn.metrics.dtw_path``.
* ``window=r`` is a Sakoe–Chiba radius in samples: only cells with
  ``|i - j| <= r`` are allowed (tslearn's ``sakoe_chiba_radius=r``;
  dtaidistance's ``window=r + 1``). ``r < |n - m|`` cannot reach the end cell
  and raises. For unequal lengths both peers widen their band by ``|n - m|``
  on one side; gdil keeps the symmetric band.
* The path is backtracked from ``(n - 1, m - 1)`` taking the predecessor with
  the smallest accumulated cost, preferring the diagonal, then ``(i - 1, j)``,
  then ``(i, j - 1)`` on ties: the same path as tslearn and dtaidistance.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np

from .. import _core
from .._validation import as_float_array
from ..errors import InvalidInputError, ShapeError

Metric = Literal["euclidean", "sqeuclidean"]

__all__ = ["align", "dtw", "dtw_distance", "median_reference"]


def _series(name: str, x: object) -> np.ndarray:
    arr = as_float_array(name, x, ndim=(1, 2), min_rows=1)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.shape[1] == 0:
        raise ShapeError(f"{name} must have shape (n, d) with d >= 1, got {arr.shape}")
    return arr


def _pair(a: object, b: object) -> tuple[np.ndarray, np.ndarray]:
    a_ = _series("a", a)
    b_ = _series("b", b)
    if a_.shape[1] != b_.shape[1]:
        raise ShapeError(
            f"b has {b_.shape[1]} dimension(s) per sample but a has {a_.shape[1]}; "
            "both must be (n, d) with the same d"
        )
    return a_, b_


def _window(window: object, n: int, m: int) -> int | None:
    if window is None:
        return None
    if isinstance(window, (bool, np.bool_)) or not isinstance(window, (int, np.integer)):
        raise InvalidInputError(
            f"window: must be None or a non-negative int, got {type(window).__name__}"
        )
    w = int(window)
    if w < 0:
        raise InvalidInputError(f"window: must be None or a non-negative int, got {w}")
    if w < abs(n - m):
        raise InvalidInputError(
            f"window: Sakoe-Chiba radius {w} is smaller than the length difference "
            f"|n - m| = {abs(n - m)}; no warping path can reach the end (use window >= "
            f"{abs(n - m)} or None)"
        )
    return w


def _metric(metric: object) -> str:
    if not isinstance(metric, str) or metric.lower() not in ("euclidean", "sqeuclidean"):
        raise InvalidInputError(f"metric: must be 'euclidean' or 'sqeuclidean', got {metric!r}")
    return metric.lower()


def dtw(
    a: object,
    b: object,
    *,
    window: int | None = None,
    metric: Metric = "euclidean",
) -> tuple[float, np.ndarray]:
    """DTW distance and warping path between two series (spec Eqs. 28–30).

    Parameters
    ----------
    a : array, shape (n, d) or (n,)
        First series (1-D input is one dimension).
    b : array, shape (m, d) or (m,)
        Second series, same ``d``.
    window : int or None
        Sakoe–Chiba radius ``|i - j| <= window``; ``None`` = no band.
    metric : {"euclidean", "sqeuclidean"}
        Local distance; see the module docstring.

    Returns
    -------
    distance : float
    path : int array, shape (k, 2)
        Matched index pairs ``(i, j)`` from ``(0, 0)`` to ``(n - 1, m - 1)``.
    """
    a_, b_ = _pair(a, b)
    w = _window(window, len(a_), len(b_))
    dist, path = _core.dtw(a_, b_, w, _metric(metric))
    return float(dist), path


def dtw_distance(
    a: object,
    b: object,
    *,
    window: int | None = None,
    metric: Metric = "euclidean",
) -> float:
    """DTW distance only, in O(min(n, m)) memory; arguments as :func:`dtw`.

    Returns
    -------
    distance : float
    """
    a_, b_ = _pair(a, b)
    w = _window(window, len(a_), len(b_))
    return float(_core.dtw_distance(a_, b_, w, _metric(metric)))


def _demos(demos: object) -> list[np.ndarray]:
    if isinstance(demos, np.ndarray):
        if demos.ndim not in (2, 3):
            raise ShapeError(
                f"demos must be a list of (n_i, d) arrays or one array (n_demos, n, d), "
                f"got an array of shape {demos.shape}"
            )
        demos = list(demos) if demos.ndim == 3 else [demos]
    if not isinstance(demos, Sequence) or isinstance(demos, (str, bytes)):
        raise InvalidInputError(
            f"demos: must be a list of (n_i, d) arrays, got {type(demos).__name__}"
        )
    if len(demos) == 0:
        raise InvalidInputError("demos: needs at least one demonstration, got an empty list")
    # gdil.demos.Demonstration objects contribute their positions.
    out = [
        _series(f"demos[{k}]", getattr(x, "positions", x) if hasattr(x, "times") else x)
        for k, x in enumerate(demos)
    ]
    d0 = out[0].shape[1]
    for k, x in enumerate(out):
        if x.shape[1] != d0:
            raise ShapeError(
                f"demos[{k}] has {x.shape[1]} dimension(s) per sample but demos[0] has {d0}; "
                "all demonstrations must share d"
            )
    return out


def median_reference(lengths: Sequence[int]) -> int:
    """Index of the default alignment reference: the demonstration of median length.

    Demonstrations are ordered by ``(length, index)`` and the one at position
    ``(k - 1) // 2`` is taken: the lower median for an even count, and the
    earliest demonstration among equally long ones.
    """
    if len(lengths) == 0:
        raise InvalidInputError("demos: needs at least one demonstration, got an empty list")
    order = sorted(range(len(lengths)), key=lambda k: (int(lengths[k]), k))
    return order[(len(order) - 1) // 2]


def align(
    demos: Sequence[object],
    reference: int | None = None,
    *,
    window: int | None = None,
    metric: Metric = "euclidean",
) -> np.ndarray:
    """Warp every demonstration onto the reference's time grid (spec §4.2 steps 1–4).

    Each demonstration is DTW-aligned against the reference and resampled onto
    its ``T`` steps by averaging all samples the warping path maps to one
    reference step. The reference itself is returned unchanged. Demonstrations
    are aligned in parallel (Rust threads); the result does not depend on the
    thread count.

    Parameters
    ----------
    demos : list of arrays, shape (n_i, d) or (n_i,)
        Demonstrations, possibly of different lengths (1-D = one dimension);
        :class:`gdil.demos.Demonstration` objects stand for their positions.
    reference : int or None
        Index of the reference demonstration. ``None`` = the one of median
        length (:func:`median_reference`: lower median, earliest on ties).
    window : int or None
        Sakoe–Chiba radius used for every pair (must be at least every length
        difference to the reference).
    metric : {"euclidean", "sqeuclidean"}
        Local distance of the alignment (default: the paper's Euclidean).

    Returns
    -------
    aligned : array, shape (n_demos, T, d)
        ``T`` is the reference's length.
    """
    arrs = _demos(demos)
    if reference is None:
        ref = median_reference([len(x) for x in arrs])
    else:
        if isinstance(reference, (bool, np.bool_)) or not isinstance(reference, (int, np.integer)):
            raise InvalidInputError(
                f"reference: must be None or an int index, got {type(reference).__name__}"
            )
        ref = int(reference)
        if not -len(arrs) <= ref < len(arrs):
            raise InvalidInputError(
                f"reference: index {ref} out of range for {len(arrs)} demonstrations"
            )
        ref %= len(arrs)
    t_ref = len(arrs[ref])
    if window is not None:
        for k, x in enumerate(arrs):
            try:
                _window(window, t_ref, len(x))
            except InvalidInputError as exc:
                raise InvalidInputError(f"{exc} (demos[{k}] against the reference)") from None
    return _core.align(arrs, ref, window, _metric(metric))
