"""The tf tree of a bag: static and time-stamped transforms between named frames.

:class:`TfTree` collects the ``tf2_msgs/TFMessage`` messages of ``/tf`` and
``/tf_static`` and answers ^target T_source between any two connected frames
(the edges are walked in either direction): at one instant from the nearest
sample of every dynamic edge (:meth:`TfTree.lookup`, the camera pose of one frame), or
interpolated along a whole series of stamps (:meth:`TfTree.poses`, the TCP of a teaching
recording: positions linearly, rotations by normalised quaternion interpolation).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from ..geometry import _matrix_from_quat, _quat_from_matrix
from .bag import Message
from .messages import transform_matrix

__all__ = ["TF_MESSAGE", "TfTree"]

#: rosbags' name of the tf message type.
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
NS = 1_000_000_000

Edge = tuple[str, str]


class TfTree:
    """Static edges and time-stamped dynamic edges (parent → child), by frame name."""

    def __init__(self) -> None:
        self.static: dict[Edge, np.ndarray] = {}
        self.dynamic: dict[Edge, tuple[list[int], list[np.ndarray]]] = {}

    def add(self, msg: Message, static: bool) -> None:
        """Add the transforms of one ``TFMessage`` (``static``: it came on ``/tf_static``).

        A transform's time is its ``header.stamp``, else the message's log time."""
        for ts in msg.msg.transforms:
            parent = str(ts.header.frame_id).lstrip("/")
            child = str(ts.child_frame_id).lstrip("/")
            T = transform_matrix(ts.transform)
            if static:
                self.static[(parent, child)] = T
            else:
                st = ts.header.stamp
                t = int(st.sec) * NS + int(st.nanosec) or msg.log_time
                times, mats = self.dynamic.setdefault((parent, child), ([], []))
                times.append(t)
                mats.append(T)

    @property
    def frames(self) -> list[str]:
        """Every frame named by an edge, sorted."""
        return sorted({f for e in [*self.static, *self.dynamic] for f in e})

    def _path(self, a: str, b: str) -> list[tuple[str, str, bool]] | None:
        """Edges (parent, child, forward) from frame a to frame b (BFS, undirected)."""
        adj: dict[str, list[tuple[str, Edge, bool]]] = {}
        for e in [*self.static, *self.dynamic]:
            adj.setdefault(e[0], []).append((e[1], e, True))
            adj.setdefault(e[1], []).append((e[0], e, False))
        prev: dict[str, tuple[str, Edge, bool] | None] = {a: None}
        queue = deque([a])
        while queue:
            f = queue.popleft()
            if f == b:
                break
            for g, e, fwd in adj.get(f, []):
                if g not in prev:
                    prev[g] = (f, e, fwd)
                    queue.append(g)
        if b not in prev:
            return None
        out = []
        f = b
        while prev[f] is not None:
            p, e, fwd = prev[f]  # type: ignore[misc]
            out.append((e[0], e[1], fwd))
            f = p
        return out[::-1]

    def lookup(self, target: str, source: str, t: int) -> tuple[np.ndarray, float] | None:
        """^target T_source at time t (ns) and the largest |Δt| (s) of a dynamic edge used
        (the nearest sample of each); None when tf does not connect the two frames."""
        path = self._path(target, source)
        if path is None:
            return None
        T = np.eye(4)
        worst = 0.0
        for parent, child, fwd in path:
            e = (parent, child)
            if e in self.static:
                E = self.static[e]
            else:
                times, mats = self.dynamic[e]
                i = nearest(np.asarray(times), t)
                E = mats[i]
                worst = max(worst, abs(times[i] - t) / NS)
            T = T @ (E if fwd else np.linalg.inv(E))
        return T, worst

    def poses(self, target: str, source: str, stamps: np.ndarray) -> np.ndarray | None:
        """^target T_source (n, 4, 4) at every stamp (ns, (n,)), each dynamic edge
        interpolated between its samples (held before the first and after the last);
        None when tf does not connect the two frames."""
        path = self._path(target, source)
        if path is None:
            return None
        ns = np.asarray(stamps, dtype=np.int64)
        T = np.repeat(np.eye(4)[None], len(ns), axis=0)
        for parent, child, fwd in path:
            E = self._edge_series((parent, child), ns)
            T = T @ (E if fwd else np.linalg.inv(E))
        return T

    def _edge_series(self, e: Edge, ns: np.ndarray) -> np.ndarray:
        if e in self.static:
            return np.repeat(self.static[e][None], len(ns), axis=0)
        times, mats = self.dynamic[e]
        st = np.asarray(times, dtype=np.int64)
        M = np.asarray(mats)
        if len(st) == 1:
            return np.repeat(M[:1], len(ns), axis=0)
        order = np.argsort(st, kind="stable")
        st, M = st[order], M[order]
        Q = np.stack([_quat_from_matrix(m[:3, :3]) for m in M])
        # continuous sign, so that interpolation takes the short way round
        flip = np.cumprod(np.r_[1.0, np.where(np.sum(Q[1:] * Q[:-1], axis=1) < 0, -1.0, 1.0)])
        Q = Q * flip[:, None]
        x = (st - st[0]).astype(np.float64)
        xi = (ns - st[0]).astype(np.float64)
        P = np.stack([np.interp(xi, x, M[:, k, 3]) for k in range(3)], axis=1)
        Qi = np.stack([np.interp(xi, x, Q[:, k]) for k in range(4)], axis=1)
        out = np.repeat(np.eye(4)[None], len(ns), axis=0)
        for i, q in enumerate(Qi):
            out[i, :3, :3] = _matrix_from_quat(q / np.linalg.norm(q))
        out[:, :3, 3] = P
        return out


def nearest(times: np.ndarray, t: int) -> int:
    """Index of the sample of sorted ``times`` nearest ``t``."""
    i = int(np.searchsorted(times, t))
    if i == 0:
        return 0
    if i >= len(times):
        return len(times) - 1
    return i if times[i] - t < t - times[i - 1] else i - 1
