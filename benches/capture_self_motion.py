"""Record the inputs of every ``_core.self_motion_path`` call of a ``gdil bench`` run.

The recorded paths feed ``crates/gdil-core/tests/self_motion_golden.rs``, which
pins ``self_motion::solve_path``'s outputs bit for bit (refactors of stage 2 must
change no plan). Usage (one process, so the patch sees every call)::

    PYTHONPATH=python python benches/capture_self_motion.py OUT.txt \
        bench --trials 1 --first-seed 300 --variants gdil --judge truth --processes 1 --out DIR

File format, per path: ``path <n> <n_segments>``, the segment starts, q0, then n
lines of 16 target values, 3 direction values and the phase (Python ``repr``
floats, which round-trip exactly). The config of every call must be the default
(checked: the golden test uses ``SelfMotionConfig::default()``).
"""

from __future__ import annotations

import sys

import numpy as np
from gdil import _core
from gdil.cli import main
from gdil.robot.self_motion import SelfMotionConfig


def run(out_path: str, argv: list[str]) -> int:
    default = SelfMotionConfig()._as_dict()
    real = _core.self_motion_path
    lines: list[str] = []

    def patched(chain, T, p, q, u, starts, cfg):  # type: ignore[no-untyped-def]
        if cfg != default:
            raise SystemExit(f"non-default SelfMotionConfig: {cfg}")
        T = np.asarray(T, dtype=float).reshape(-1, 16)
        p = np.broadcast_to(np.asarray(p, dtype=float).reshape(-1, 3), (T.shape[0], 3))
        lines.append(f"path {T.shape[0]} {len(starts)}")
        lines.append(" ".join(str(int(s)) for s in starts))
        lines.append(" ".join(repr(float(v)) for v in np.asarray(q, dtype=float)))
        for i in range(T.shape[0]):
            row = [*T[i], *p[i], float(np.asarray(u)[i])]
            lines.append(" ".join(repr(float(v)) for v in row))
        return real(chain, T.reshape(-1, 4, 4), p, q, u, starts, cfg)

    _core.self_motion_path = patched  # type: ignore[attr-defined]
    rc = main(argv)
    with open(out_path, "w") as f:
        f.write("\n".join(lines) + "\n")
    print(f"{sum(1 for s in lines if s.startswith('path '))} paths -> {out_path}")
    return rc


if __name__ == "__main__":
    sys.exit(run(sys.argv[1], sys.argv[2:]))
