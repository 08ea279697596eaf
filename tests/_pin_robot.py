"""Test-only stand-in for gdil.Robot (pinocchio + NumPy DLS IK), used until the
robot branch's Rust model is merged; same method names as the HELPERS contract."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from gdil.assets import panda_urdf_path


@dataclass
class IkResult:
    q: np.ndarray
    success: bool
    iterations: int
    error: float


class PinPanda:
    def __init__(self) -> None:
        full = pin.buildModelFromUrdf(str(panda_urdf_path()))
        lock = [full.getJointId(n) for n in ("panda_finger_joint1", "panda_finger_joint2")]
        self.model = pin.buildReducedModel(full, lock, pin.neutral(full))
        self.data = self.model.createData()
        self.fid = self.model.getFrameId("panda_hand_tcp")
        self.lower = self.model.lowerPositionLimit.copy()
        self.upper = self.model.upperPositionLimit.copy()
        self.gripper_max_opening = 0.08
        self.joint_names = [f"panda_joint{i}" for i in range(1, 8)]

    def fk(self, q):
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, float))
        return self.data.oMf[self.fid].homogeneous.copy()

    def jacobian(self, q):
        q = np.asarray(q, float)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.framesForwardKinematics(self.model, self.data, q)
        return pin.getFrameJacobian(self.model, self.data, self.fid, pin.LOCAL_WORLD_ALIGNED)

    def mass_matrix(self, q):
        m = pin.crba(self.model, self.data, np.asarray(q, float))
        return np.triu(m) + np.triu(m, 1).T

    def ik(self, target, q0, *, damping=0.05, max_iter=300, tol_pos=1e-4, tol_rot=1e-3):
        q = np.asarray(q0, float).copy()
        T = pin.SE3(np.asarray(target)[:3, :3], np.asarray(target)[:3, 3])
        for it in range(max_iter):
            pin.framesForwardKinematics(self.model, self.data, q)
            cur = self.data.oMf[self.fid]
            ep = T.translation - cur.translation
            er = pin.log3(T.rotation @ cur.rotation.T)
            if np.linalg.norm(ep) < tol_pos and np.linalg.norm(er) < tol_rot:
                return IkResult(q, True, it, float(np.linalg.norm(ep)))
            J = self.jacobian(q)
            e = np.concatenate([ep, er])
            dq = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(6), e)
            q = np.clip(q + dq, self.lower, self.upper)
        return IkResult(q, False, max_iter, float(np.linalg.norm(ep)))
