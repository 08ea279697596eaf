"""Kernel parity smoke test of an installed gdil (run by ``scripts/test_wheel.sh``).

Checks the compiled kernels of the installed wheel against references that
ship with gdil's own dependencies: forward kinematics, the LOCAL_WORLD_ALIGNED
Jacobian and the CRBA mass matrix against pinocchio, and DTW against a
plain numpy dynamic programme (spec Eqs. 28–30). Exits non-zero on a mismatch.
"""

from __future__ import annotations

import sys

import gdil
import numpy as np
import pinocchio as pin


def _dtw_reference(a: np.ndarray, b: np.ndarray) -> float:
    """Euclidean DTW by the textbook recursion (Eq. 29), O(n m) in numpy."""
    cost = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1)
    acc = np.full((len(a) + 1, len(b) + 1), np.inf)
    acc[0, 0] = 0.0
    for i in range(1, len(a) + 1):
        for j in range(1, len(b) + 1):
            acc[i, j] = cost[i - 1, j - 1] + min(acc[i - 1, j], acc[i, j - 1], acc[i - 1, j - 1])
    return float(acc[-1, -1])


def main() -> int:
    robot = gdil.robot.panda()
    model = robot.model
    data = model.createData()
    fid = model.getFrameId(robot.ee_frame)
    worst = {"fk": 0.0, "jacobian": 0.0, "mass_matrix": 0.0}
    for q in robot.random_configurations(16, seed=0):
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        jac = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        mass = pin.crba(model, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        worst["fk"] = max(worst["fk"], np.abs(robot.fk(q) - data.oMf[fid].homogeneous).max())
        worst["jacobian"] = max(worst["jacobian"], np.abs(robot.jacobian(q) - jac).max())
        worst["mass_matrix"] = max(worst["mass_matrix"], np.abs(robot.mass_matrix(q) - mass).max())

    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(40, 3)), rng.normal(size=(33, 3))
    worst["dtw"] = abs(gdil.dtw(a, b)[0] - _dtw_reference(a, b))

    failed = {k: v for k, v in worst.items() if not v < 1e-9}
    for k, v in worst.items():
        print(f"{k:12s} max |gdil - reference| = {v:.2e}")
    print(
        f"gdil {gdil.__version__} ({gdil._core.__file__}): "
        + ("FAILED " + ", ".join(failed) if failed else "kernel parity ok")
    )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
