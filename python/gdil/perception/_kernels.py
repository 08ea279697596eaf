"""The Rust fast paths of the organised segmentation (``gdil._core``'s image and
region kernels, ``crates/gdil-core/src/image.rs`` and ``regions.rs``).

Each kernel gives bit for bit what the numpy/scipy code it replaces gives (the
same float32 operations in the same order, scipy's box filter with its float64
running sums), so the segmentation's labels do not depend on which one runs.
They apply where that is guaranteed: float32 images, bool masks, int32 labels,
and scalars that numpy would also use in float32 (Python numbers: NEP 50's weak
scalars); anything else runs the numpy code. :data:`ENABLED` = False runs the
numpy code everywhere (the tests compare the two).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .. import _core

#: Use the Rust kernels where they apply (False: the numpy reference everywhere).
ENABLED = True


def weak(*values) -> bool:
    """Whether numpy treats every value as a weak scalar (a Python int or float),
    which takes the array's float32 rather than promoting it."""
    return all(type(v) in (int, float) for v in values)


def scale_f32(c) -> float | None:
    """The factor ``c`` as numpy applies it to a float32 array, for a kernel that
    multiplies in f64 and rounds to f32: ``c`` rounded to float32 when numpy casts it
    (a weak scalar), ``c`` itself when it promotes to float64; None otherwise."""
    dt = np.result_type(np.float32, c)
    if dt == np.float32:
        return float(np.float32(c))
    if dt == np.float64:
        return float(c)
    return None


def applies(*arrays: tuple[object, type]) -> bool:
    """Whether the Rust kernels apply to these (array, dtype) pairs: enabled, and each
    array a numpy array of its dtype."""
    return ENABLED and all(isinstance(a, np.ndarray) and a.dtype == dt for a, dt in arrays)


def find_objects(labels: np.ndarray) -> list:
    """``scipy.ndimage.find_objects(labels)`` (the bounding box slices of labels 1..max,
    None for a label without pixels), by one pass in Rust for (H, W) int32 labels."""
    if not (ENABLED and labels.ndim == 2 and labels.dtype == np.int32):
        return ndimage.find_objects(labels)
    return [
        None if r0 < 0 else (slice(r0, r1), slice(c0, c1))
        for r0, r1, c0, c1 in _core.label_boxes(labels).tolist()
    ]


__all__ = ["ENABLED", "find_objects", "applies", "scale_f32", "weak"]
