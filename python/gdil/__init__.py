"""gdil: GD-IL grasp detection and two-stage imitation learning for 7-DoF arms.

The numerical kernels live in the Rust extension :mod:`gdil._core`; this
package holds the Python front (estimators, robot model, camera, MuJoCo scene).
"""

from __future__ import annotations

from . import errors
from ._core import __version__

__all__ = ["__version__", "errors"]
from .gmm import GaussianMixture  # noqa: E402

__all__ += ["GaussianMixture"]
from .gmr import GMR  # noqa: E402

__all__ += ["GMR"]
