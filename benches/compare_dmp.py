"""DMP fit + rollout against movement_primitives and pydmps (issue 4, spec §4.3–4.7).

Same demonstration for every library: a 1,000-step 3-D minimum-jerk reach
with a lateral arc over 2 s; 50 kernels per dimension; the rollout goes from
the demonstrated start to the demonstrated goal at a 2 ms step over τ (gdil
with ``settle=0``, the peers' span; gdil's default adds a 0.5 τ settling tail,
reported in its own row). Each row
also reports the library's reproduction RMSE (Eq. 55) against the
demonstration. pydmps is a bench-only peer (``pip install pydmps``); it is
skipped when missing.
"""

from __future__ import annotations

import gdil
import numpy as np
from compare import Row, median_time


def _demo(n: int = 1000, duration: float = 2.0):
    t = np.linspace(0.0, duration, n)
    x = t / duration
    s = 10 * x**3 - 15 * x**4 + 6 * x**5
    a = np.array([0.40, -0.20, 0.35])
    b = np.array([0.55, 0.15, 0.12])
    y = a + (b - a) * s[:, None]
    y[:, 2] += 0.04 * np.sin(np.pi * x) ** 2
    return t, y


def _rmse(t_roll, y_roll, t, y) -> float:
    yr = np.stack([np.interp(t, t_roll, y_roll[:, j]) for j in range(y.shape[1])], 1)
    return float(np.sqrt(np.mean(np.sum((yr - y) ** 2, axis=1))))


def run(quick: bool) -> list[Row]:
    n = 1000
    t, y = _demo(n)
    dt = 0.002
    repeat = 3 if quick else 7
    rows: list[Row] = []

    def ours(forcing, settle=0.0):
        dmp = gdil.DMP(n_dims=3, n_basis=50, forcing=forcing, dt=dt).imitate(t, y)
        return dmp.rollout(y[0], y[-1], settle=settle)

    cases = {}
    for forcing in ("lwr", "gmr"):
        try:
            tr, yr, _, _ = ours(forcing)
        except gdil.errors.InvalidInputError:
            continue
        cases[forcing] = (
            median_time(lambda f=forcing: ours(f), repeat=repeat),
            _rmse(tr, yr, t, y),
        )
    base_t, base_err = cases["lwr"]
    for forcing, (tm, err) in cases.items():
        rows.append(
            Row(
                f"dmp fit+rollout {forcing} T=1000 d=3 nb=50",
                tm,
                "gdil (self)",
                None,
                f"RMSE gdil-{forcing} {err * 1e3:.3f} mm",
            )
        )

    if "gmr" in cases:
        tm = median_time(lambda: ours("gmr", settle=0.5), repeat=repeat)
        rows.append(
            Row(
                "dmp fit+rollout gmr T=1000 d=3 nb=50 (default 1.5τ rollout)",
                tm,
                "gdil (self)",
                None,
                "rollout includes the settling tail",
            )
        )

    try:
        from movement_primitives.dmp import DMP as MpDMP
    except ImportError:  # pragma: no cover - optional peer
        MpDMP = None
    if MpDMP is not None:

        def mp():
            d = MpDMP(n_dims=3, execution_time=float(t[-1]), dt=dt, n_weights_per_dim=50)
            d.imitate(t, y)
            d.configure(start_y=y[0], goal_y=y[-1])
            return d.open_loop()

        tr, yr = mp()
        rows.append(
            Row(
                "dmp fit+rollout lwr T=1000 d=3 nb=50",
                base_t,
                "movement_primitives",
                median_time(mp, repeat=repeat),
                f"RMSE gdil {base_err * 1e3:.3f} mm, peer {_rmse(tr, yr, t, y) * 1e3:.3f} mm",
            )
        )

    try:
        from pydmps.dmp_discrete import DMPs_discrete
    except ImportError:
        DMPs_discrete = None
    if DMPs_discrete is None:
        rows.append(
            Row("dmp fit+rollout lwr T=1000 d=3 nb=50", base_t, "pydmps", None, "not installed")
        )
    else:
        # pydmps runs on a unit-time canonical system: dt = 1/n gives n steps.
        def pd():
            d = DMPs_discrete(n_dmps=3, n_bfs=50, dt=1.0 / n)
            d.imitate_path(y_des=y.T.copy())
            return d.rollout()

        yr, _, _ = pd()
        tr = np.linspace(0.0, t[-1], yr.shape[0])
        rows.append(
            Row(
                "dmp fit+rollout lwr T=1000 d=3 nb=50",
                base_t,
                "pydmps",
                median_time(pd, repeat=repeat),
                f"RMSE gdil {base_err * 1e3:.3f} mm, peer {_rmse(tr, yr, t, y) * 1e3:.3f} mm",
            )
        )
    return rows


if __name__ == "__main__":
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    for r in run(quick=True):
        ratio = "n/a" if r.ratio is None else f"{r.ratio:.1f}x"
        print(f"{r.case} | {r.gdil_s * 1e3:.3f} ms | {r.peer} | {ratio} | {r.note}")
