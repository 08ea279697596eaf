"""Fitted TS-RIL segment DMPs cached by content (issue 17).

A teaching set is fitted once: :func:`fit_cached` hashes the demonstration arrays
(per segment, in the planner's segment order: every demonstration's times and
positions, bytes and shapes) together with the planner's segments and its whole
:class:`~gdil.plan.tsril.TSRILConfig` and gdil's version, and stores the fitted DMPs
and aligned demonstrations under that key. A rerun with the same demonstrations and
settings loads them instead of refitting (bit for bit the same DMPs: the Rust model
pickles its full state); any change to an array or a setting is a new key.

The cache directory is ``cache_dir``, else ``$GDIL_CACHE_DIR``, else
``$XDG_CACHE_HOME/gdil/tsril`` (``~/.cache/gdil/tsril``). Entries are written
atomically (a temporary file renamed into place), so concurrent trials never read a
half-written entry; an unreadable entry is refitted and replaced.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import pickle
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .._core import __version__

__all__ = ["cache_key", "default_cache_dir", "fit_cached"]

_FORMAT = 1


def default_cache_dir() -> Path:
    """``$GDIL_CACHE_DIR``, else ``$XDG_CACHE_HOME/gdil/tsril`` (``~/.cache/gdil/tsril``)."""
    env = os.environ.get("GDIL_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "gdil" / "tsril"


def _arrays(demo: Any) -> tuple[np.ndarray, np.ndarray]:
    if hasattr(demo, "times") and hasattr(demo, "positions"):
        return np.asarray(demo.times, np.float64), np.asarray(demo.positions, np.float64)
    t, p = demo
    return np.asarray(t, np.float64), np.asarray(p, np.float64)


def cache_key(tsril: Any, demos_by_segment: Mapping[str, Any]) -> str:
    """SHA-256 of the demonstration arrays, the segments and the TS-RIL config."""
    h = hashlib.sha256()
    cfg = json.dumps(dataclasses.asdict(tsril.config), sort_keys=True, default=repr)
    segs = [dataclasses.astuple(s) for s in tsril.segments]
    h.update(json.dumps([_FORMAT, __version__, cfg, segs], default=repr).encode())
    for name in sorted(demos_by_segment):
        demos = demos_by_segment[name]
        demos = demos if isinstance(demos, (list, tuple)) else [demos]
        h.update(f"|{name}:{len(demos)}".encode())
        for d in demos:
            for a in _arrays(d):
                a = np.ascontiguousarray(a)
                h.update(repr(a.shape).encode())
                h.update(a.tobytes())
    return h.hexdigest()


def fit_cached(
    tsril: Any, demos_by_segment: Mapping[str, Any], cache_dir: str | Path | None = None
) -> bool:
    """Fit ``tsril`` on ``demos_by_segment``, or load the DMPs of an identical earlier fit.

    Returns True when the fit came from the cache. Fitting errors (too few
    demonstrations, unknown segments) raise as from :meth:`TSRIL.fit` and cache nothing.
    """
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = root / f"{cache_key(tsril, demos_by_segment)}.pkl"
    if path.is_file():
        try:
            with path.open("rb") as fh:
                state = pickle.load(fh)
            tsril.dmps_, tsril.aligned_ = state["dmps_"], state["aligned_"]
            return True
        except (OSError, pickle.UnpicklingError, EOFError, KeyError, TypeError, ValueError):
            pass  # unreadable: refit and replace it
    tsril.fit(demos_by_segment)
    try:
        root.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        with tmp.open("wb") as fh:
            pickle.dump({"dmps_": tsril.dmps_, "aligned_": tsril.aligned_}, fh, protocol=4)
        os.replace(tmp, path)
    except OSError:
        pass  # a read-only cache costs a refit next time, nothing else
    return False
