"""Synthetic object point clouds for the grasp-detection tests (base frame, table z = 0)."""

from __future__ import annotations

import math

import numpy as np


def _rot(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def box_cloud(
    rng: np.random.Generator,
    center: tuple[float, float],
    size: tuple[float, float, float],
    yaw: float = 0.0,
    spacing: float = 0.002,
    walls: bool = True,
    noise: float = 0.0,
) -> np.ndarray:
    """Points of the top face (and optionally one visible side wall) of a box."""
    lx, ly, lz = size
    nx, ny = max(int(lx / spacing), 2), max(int(ly / spacing), 2)
    u, v = np.meshgrid(np.linspace(-lx / 2, lx / 2, nx), np.linspace(-ly / 2, ly / 2, ny))
    top = np.column_stack([u.ravel(), v.ravel(), np.full(u.size, lz)])
    parts = [top]
    if walls:  # the +x wall, seen obliquely
        nz = max(int(lz / spacing), 2)
        a, h = np.meshgrid(np.linspace(-ly / 2, ly / 2, ny), np.linspace(0, lz, nz))
        parts.append(np.column_stack([np.full(a.size, lx / 2), a.ravel(), h.ravel()]))
    p = np.vstack(parts)
    p[:, :2] = p[:, :2] @ _rot(yaw).T + np.asarray(center)
    if noise:
        p += rng.normal(0, noise, p.shape)
    return p


def disk_cloud(
    rng: np.random.Generator, center: tuple[float, float], radius: float, height: float, n=800
) -> np.ndarray:
    r = radius * np.sqrt(rng.uniform(0, 1, n))
    t = rng.uniform(0, 2 * math.pi, n)
    return np.column_stack(
        [center[0] + r * np.cos(t), center[1] + r * np.sin(t), np.full(n, height)]
    )


def composite_cloud(
    rng: np.random.Generator,
    kind: str,
    center: tuple[float, float],
    yaw: float = 0.0,
    arm: float = 0.14,
    width: float = 0.03,
    height: float = 0.03,
) -> np.ndarray:
    """L-, T- or U-shaped part made of boxes (in the part frame, then rotated)."""
    w, a = width, arm
    if kind == "L":
        rects = [((a / 2, w / 2), (a, w)), ((w / 2, a / 2 + w / 2), (w, a - w))]
    elif kind == "T":
        rects = [((0, 0), (a, w)), ((0, -a / 2), (w, a - w))]
    elif kind == "U":
        rects = [
            ((0, 0), (a, w)),
            ((-a / 2 + w / 2, a / 2), (w, a - w)),
            ((a / 2 - w / 2, a / 2), (w, a - w)),
        ]
    else:
        raise ValueError(kind)
    parts = [box_cloud(rng, c, (sx, sy, height), walls=False) for c, (sx, sy) in rects]
    p = np.vstack(parts)
    p[:, :2] = p[:, :2] @ _rot(yaw).T + np.asarray(center)
    return p


def em_shim(seed: int = 0, n_init: int = 3, max_iter: int = 200, tol: float = 1e-4):
    """A small NumPy k-means++ + EM fitter for 2-D data (test-only stand-in for
    gdil.GaussianMixture while the stats branch is not merged)."""

    def fit(x: np.ndarray, k: int):
        best = None
        rng = np.random.default_rng(seed)
        n = len(x)
        x0, x1 = x[:, 0], x[:, 1]
        for _ in range(n_init):
            # greedy k-means++ (2 + ln K local trials per centre, as scikit-learn)
            centers = [x[rng.integers(n)]]
            closest = ((x - centers[0]) ** 2).sum(1)
            for _j in range(1, k):
                trials = rng.choice(n, size=2 + int(math.log(k)), p=closest / closest.sum())
                d2 = np.minimum(closest[None], ((x[None] - x[trials][:, None]) ** 2).sum(-1))
                j_best = int(np.argmin(d2.sum(1)))
                centers.append(x[trials[j_best]])
                closest = d2[j_best]
            mu = np.array(centers)
            lab = ((x[:, None, :] - mu[None]) ** 2).sum(-1).argmin(1)
            resp = np.eye(k)[lab]
            prev = -np.inf
            for _it in range(max_iter):
                nk = resp.sum(0) + 1e-12
                w = nk / n
                mu = resp.T @ x / nk[:, None]
                d0 = x0[:, None] - mu[None, :, 0]
                d1 = x1[:, None] - mu[None, :, 1]
                a = (resp * d0 * d0).sum(0) / nk + 1e-6
                b = (resp * d0 * d1).sum(0) / nk
                c = (resp * d1 * d1).sum(0) / nk + 1e-6
                det = a * c - b * b
                maha = (c * d0 * d0 - 2 * b * d0 * d1 + a * d1 * d1) / det
                logp = np.log(w) - 0.5 * (maha + np.log(det)) - math.log(2 * math.pi)
                m = logp.max(1, keepdims=True)
                lse = m[:, 0] + np.log(np.exp(logp - m).sum(1))
                resp = np.exp(logp - lse[:, None])
                ll = lse.mean()
                if abs(ll - prev) < tol:
                    break
                prev = ll
            cov = np.stack([np.stack([a, b], -1), np.stack([b, c], -1)], -2)
            if best is None or ll > best[0]:
                best = (ll, w, mu, cov)
        return best[1], best[2], best[3]

    return fit
