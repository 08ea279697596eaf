"""DTW against dtaidistance (C) and tslearn (numba), spec §4.2.

Cases (3-D random walks of length 1,000, full window):

* distance: ``gdil.dtw_distance(metric="sqeuclidean")`` vs ``dtaidistance.dtw_ndim.distance_fast``;
* path: ``gdil.dtw(metric="sqeuclidean")`` vs ``tslearn.metrics.dtw_path``;
* alignment of 6 demonstrations: ``gdil.align`` (paths + averaging, Rust threads;
  with the paper's Euclidean metric and with the peer's squared one) vs the 5
  ``dtaidistance.dtw_ndim.warping_path(use_c=True)`` calls it needs.

Each row also reports the median *process CPU time* ratio, which is far less
sensitive than wall time to other jobs on a shared machine.
"""

from __future__ import annotations

import time

import gdil
import numpy as np
from compare import Row, median_time


def _cpu(fn, repeat: int) -> float:
    """Median process CPU time of ``fn()`` (all threads): robust to a busy machine."""
    fn()
    ts = []
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        ts.append(time.process_time() - t0)
    return float(np.median(ts))


def _row(case, g, peer, p, repeat, note=""):
    t_g, t_p = median_time(g, repeat=repeat), median_time(p, repeat=repeat)
    c_g, c_p = _cpu(g, repeat), _cpu(p, repeat)
    cpu = f"CPU time {c_g * 1e3:.2f} vs {c_p * 1e3:.2f} ms = {c_p / c_g:.1f}×"
    return Row(case, t_g, peer, t_p, f"{cpu}; {note}" if note else cpu)


def run(quick: bool) -> list[Row]:
    from dtaidistance import dtw_ndim
    from tslearn.metrics import dtw_path

    n = 300 if quick else 1000
    repeat = 3 if quick else 7
    rng = np.random.default_rng(0)
    a = np.cumsum(rng.standard_normal((n, 3)), axis=0)
    b = np.cumsum(rng.standard_normal((n, 3)), axis=0)
    demos = [np.cumsum(rng.standard_normal((n, 3)), axis=0) for _ in range(6)]

    # Same answers before timing.
    assert np.isclose(gdil.dtw_distance(a, b, metric="sqeuclidean"), dtw_ndim.distance_fast(a, b))
    path, _ = dtw_path(a, b)
    assert np.array_equal(gdil.dtw(a, b, metric="sqeuclidean")[1], np.asarray(path))

    ref = demos[0]
    return [
        _row(
            f"DTW distance {n}x{n} 3-D",
            lambda: gdil.dtw_distance(a, b, metric="sqeuclidean"),
            "dtaidistance dtw_ndim.distance_fast (C)",
            lambda: dtw_ndim.distance_fast(a, b),
            repeat,
        ),
        _row(
            f"DTW path {n}x{n} 3-D",
            lambda: gdil.dtw(a, b, metric="sqeuclidean"),
            "tslearn dtw_path (numba)",
            lambda: dtw_path(a, b),
            repeat,
        ),
        _row(
            f"align 6 demos x {n} 3-D",
            lambda: gdil.align(demos, reference=0),
            "dtaidistance dtw_ndim.warping_path x5 (C)",
            lambda: [dtw_ndim.warping_path(ref, x, use_c=True) for x in demos[1:]],
            repeat,
            "gdil: Euclidean (paper) paths + averaging on rayon threads; peer: squared, paths only",
        ),
        _row(
            f"align 6 demos x {n} 3-D, sqeuclidean",
            lambda: gdil.align(demos, reference=0, metric="sqeuclidean"),
            "dtaidistance dtw_ndim.warping_path x5 (C)",
            lambda: [dtw_ndim.warping_path(ref, x, use_c=True) for x in demos[1:]],
            repeat,
            "same local metric as the peer",
        ),
    ]
