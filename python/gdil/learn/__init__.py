"""Learning from demonstrations (spec §3.2, §4.2–4.7): GMM/EM, GMR, DTW, DMP, demonstrations."""

from __future__ import annotations

from . import demos
from .dmp import DMP, DMPConfig
from .dtw import align, dtw, dtw_distance
from .gmm import GaussianMixture
from .gmr import GMR

__all__ = ["DMP", "DMPConfig", "GMR", "GaussianMixture", "align", "demos", "dtw", "dtw_distance"]
