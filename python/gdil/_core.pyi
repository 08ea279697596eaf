# Hand-written stubs of the Rust extension gdil._core (crates/gdil-py).
# Arrays are float64, C order; shapes are given in each docstring.

import numpy as np
import numpy.typing as npt

__version__: str

Array = npt.NDArray[np.float64]

# --- DTW (crates/gdil-py/src/dtw.rs; spec §4.2) ---
def dtw(
    a: Array, b: Array, window: int | None = None, metric: str = "euclidean"
) -> tuple[float, npt.NDArray[np.int64]]:
    """a (n, d), b (m, d) -> (distance, path (k, 2) int64)."""

def dtw_distance(a: Array, b: Array, window: int | None = None, metric: str = "euclidean") -> float:
    """a (n, d), b (m, d) -> distance (O(min(n, m)) memory)."""

def align(
    demos: list[Array],
    reference: int | None = None,
    window: int | None = None,
    metric: str = "euclidean",
) -> Array:
    """demos: list of (n_i, d) -> (n_demos, T, d) on the reference's grid."""
