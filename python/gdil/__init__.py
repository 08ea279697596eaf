"""gdil: GD-IL grasp detection and two-stage imitation learning for 7-DoF arms.

The numerical kernels live in the Rust extension :mod:`gdil._core`; this
package holds the Python front (estimators, robot model, camera, MuJoCo scene).
"""

from __future__ import annotations

from . import demos, errors
from ._core import __version__

# `gdil.dtw` is the function; import the module's other names with
# `from gdil.dtw import median_reference`.
from .dtw import align, dtw, dtw_distance

__all__ = ["__version__", "errors"]
__all__ += ["align", "demos", "dtw", "dtw_distance"]
