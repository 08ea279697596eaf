"""Serial-arm robot model: pinocchio reads the URDF once, Rust evaluates.

:class:`Robot` extracts the serial revolute chain from a URDF with pinocchio
(joint placements, axes, limits, link inertias and the end-effector frame
offset) and hands it to the Rust :class:`gdil._core.Chain`, which computes
forward kinematics (spec §4.8, Eq. 51), the end-effector Jacobian, the
joint-space mass matrix (CRBA) and the dynamic manipulability D (spec §3.5,
Eq. 26) for one configuration or a whole batch at once.

Joints that are not part of the chain (e.g. the gripper fingers) are locked
with ``pinocchio.buildReducedModel``: their bodies are rigidly attached to the
chain, so :meth:`Robot.mass_matrix` equals pinocchio's CRBA of the reduced
model (:attr:`Robot.model`). Prismatic joints are locked at the documented
gripper opening (fully open by default), any other locked joint at its
neutral value clipped into its limits.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import _core
from .._validation import KeywordConfig, as_float_array, check_config
from ..errors import InvalidInputError
from .limits import RobotLimits

KINDS = ("dynamic", "yoshikawa", "chiacchio")


class RobotModelError(InvalidInputError):
    """The URDF cannot be turned into a serial revolute chain (unknown frame
    or joint, unsupported joint type, branching chain)."""


@dataclass(frozen=True)
class IkSolution:
    """Result of :meth:`Robot.ik` (arrays stacked for a batch of targets).

    Attributes:
        q: joint configuration(s), shape (dof,) or (n, dof), within the limits.
        converged: both tolerances met (bool or (n,) bool array).
        position_error: ‖p* − p‖ in metres.
        orientation_error: rotation angle of R* Rᵀ in radians.
        iterations: number of DLS updates performed.
    """

    q: np.ndarray
    converged: bool | np.ndarray
    position_error: float | np.ndarray
    orientation_error: float | np.ndarray
    iterations: int | np.ndarray


@dataclass(frozen=True, repr=False)
class IkConfig(KeywordConfig):
    """:meth:`Robot.ik` keyword arguments as a config (e.g. ``TSRILConfig.ik``).

    Every field is a keyword argument of :meth:`Robot.ik`; ``None`` leaves it
    at the method's default. :meth:`kwargs` gives the arguments to pass.
    """

    damping: float | None = None
    max_iter: int | None = None
    pos_tol: float | None = None
    rot_tol: float | None = None
    max_step: float | None = None
    rotation_weight: float | None = None
    rest: tuple[float, ...] | None = None
    null_gain: float | None = None

    def __post_init__(self) -> None:
        if self.rest is not None:
            object.__setattr__(self, "rest", tuple(float(v) for v in self.rest))
        names = ("damping", "pos_tol", "rot_tol", "max_step", "rotation_weight", "null_gain")
        check_config(
            self,
            positive=("pos_tol", "rot_tol", "max_step"),
            nonneg=("damping", "rotation_weight", "null_gain"),
            ints={"max_iter": 0},
            optional=(*names, "max_iter"),
        )


@dataclass(frozen=True)
class RobotState:
    """One-pass evaluation (:meth:`Robot.evaluate`): pose(s) (4, 4)/(n, 4, 4),
    Jacobian(s) (6, dof)/(n, 6, dof), mass matrix(ces) and the manipulability
    (None when ``kind`` is None)."""

    pose: np.ndarray
    jacobian: np.ndarray
    mass: np.ndarray
    manipulability: float | np.ndarray | None


def _revolute_axis(model, jid: int) -> np.ndarray:
    """Unit rotation axis of a 1-DoF revolute joint (motion subspace S)."""
    import pinocchio as pin

    jm = model.joints[jid]
    name = model.names[jid]
    if jm.nq != 1 or jm.nv != 1:
        raise RobotModelError(
            f"joint {name!r} ({jm.shortname()}) has nq={jm.nq}, nv={jm.nv}; only 1-DoF "
            "revolute joints are supported in the chain"
        )
    jd = jm.createData()
    jm.calc(jd, pin.neutral(model))
    s = np.asarray(jd.S, dtype=float).ravel()
    lin, ang = s[:3], s[3:]
    if np.linalg.norm(lin) > 1e-12 or abs(np.linalg.norm(ang) - 1.0) > 1e-9:
        raise RobotModelError(
            f"joint {name!r} ({jm.shortname()}) is not a revolute joint about its frame "
            "origin; only revolute joints are supported in the chain"
        )
    return ang / np.linalg.norm(ang)


class Robot:
    """A serial revolute arm with a fixed end-effector frame.

    Build it with :meth:`from_urdf` (or :func:`gdil.robots.panda`). Every
    kinematic method takes one configuration ``q`` of shape (dof,) or a batch
    of shape (n, dof) and returns the matching stacked result.

    Attributes:
        model: the reduced pinocchio model (chain joints only, other joints
            locked), whose CRBA :meth:`mass_matrix` reproduces.
        joint_names: names of the chain joints, base to tip.
        ee_frame: name of the end-effector frame.
        gripper_max_opening: maximum jaw opening in metres.
        gripper_opening: opening at which the fingers are locked in the model.
        q_home: a ready configuration inside the limits.
    """

    def __init__(
        self,
        chain: _core.Chain,
        *,
        model,
        joint_names: Sequence[str],
        ee_frame: str,
        gripper_max_opening: float,
        gripper_opening: float,
        q_home: np.ndarray,
        limits: RobotLimits | None = None,
    ) -> None:
        self._chain = chain
        self.model = model
        self.joint_names = list(joint_names)
        self.ee_frame = ee_frame
        self.gripper_max_opening = float(gripper_max_opening)
        self.gripper_opening = float(gripper_opening)
        q_home = as_float_array("q_home", q_home, shape=(chain.dof,))
        if np.any(q_home < self.lower) or np.any(q_home > self.upper):
            raise InvalidInputError("q_home: must lie within the joint limits")
        self.q_home = q_home
        if limits is None:
            # The URDF has position and velocity limits only.
            inf = np.full(chain.dof, np.inf)
            limits = RobotLimits(
                chain.lower, chain.upper, chain.velocity_limits, inf, inf, name="urdf"
            )
        elif not isinstance(limits, RobotLimits) or limits.dof != chain.dof:
            raise InvalidInputError(f"limits: must be a RobotLimits with {chain.dof} joints")
        self._limits = limits

    # ------------------------------------------------------------------ build
    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        ee_frame: str,
        joints: Sequence[str] | None = None,
        gripper_opening: float | None = None,
        *,
        gripper_max_opening: float | None = None,
        q_home: Sequence[float] | None = None,
        limits: RobotLimits | None = None,
    ) -> Robot:
        """Read a URDF with pinocchio and extract the chain to ``ee_frame``.

        Args:
            path: URDF file (meshes are not needed for kinematics).
            ee_frame: name of the end-effector frame (a pinocchio frame).
            joints: names of the chain joints; default: every joint on the
                path from the root to ``ee_frame``. All other joints are locked.
            gripper_opening: total jaw opening (m) at which locked prismatic
                joints (the fingers) are fixed, split equally between them and
                clipped to their limits; default None = fully open (each at
                its upper limit).
            gripper_max_opening: the gripper's maximum opening (m); default the
                sum of the locked prismatic joints' upper limits.
            q_home: ready configuration; default the middle of the limits.
            limits: :class:`RobotLimits`; default the URDF's position and
                velocity limits with unlimited acceleration and jerk.

        Raises:
            FileNotFoundError: ``path`` does not exist.
            RobotModelError: unknown frame (the message lists the available
                frames) or joint, a non-revolute chain joint, a branching chain.
        """
        import pinocchio as pin

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"URDF not found: {path}")
        full = pin.buildModelFromUrdf(str(path))
        if not full.existFrame(ee_frame):
            names = [f.name for f in full.frames]
            raise RobotModelError(
                f"ee_frame: no frame named {ee_frame!r} in {path.name}; available frames: "
                + ", ".join(names)
            )
        fid = full.getFrameId(ee_frame)
        support = [int(j) for j in full.supports[full.frames[fid].parentJoint] if j != 0]
        if joints is None:
            keep = support
        else:
            keep = []
            for name in joints:
                if not full.existJointName(name):
                    raise RobotModelError(
                        f"joints: no joint named {name!r}; available joints: "
                        + ", ".join(full.names[1:])
                    )
                jid = int(full.getJointId(name))
                if jid not in support:
                    raise RobotModelError(
                        f"joints: {name!r} is not on the path from the root to {ee_frame!r}"
                    )
                keep.append(jid)
            keep = sorted(set(keep))
        if not keep:
            raise RobotModelError(f"no movable joint between the root and {ee_frame!r}")
        for jid in keep:
            _revolute_axis(full, jid)

        # Lock everything else: prismatic joints at the gripper opening.
        lock = [j for j in range(1, full.njoints) if j not in keep]
        q_ref = pin.neutral(full)
        lo, hi = full.lowerPositionLimit, full.upperPositionLimit
        prismatic = []
        for jid in lock:
            jm = full.joints[jid]
            if jm.nq == 1:
                jd = jm.createData()
                jm.calc(jd, q_ref)
                s = np.asarray(jd.S, dtype=float).ravel()
                if np.linalg.norm(s[3:]) < 1e-12:
                    prismatic.append(jid)
            i = jm.idx_q
            q_ref[i : i + jm.nq] = np.clip(
                q_ref[i : i + jm.nq], lo[i : i + jm.nq], hi[i : i + jm.nq]
            )
        opened = 0.0
        for jid in prismatic:
            i = full.joints[jid].idx_q
            target = hi[i] if gripper_opening is None else float(gripper_opening) / len(prismatic)
            q_ref[i] = float(np.clip(target, lo[i], hi[i]))
            opened += q_ref[i]
        if gripper_opening is not None and not np.isfinite(gripper_opening):
            raise InvalidInputError("gripper_opening: must be finite")
        if gripper_max_opening is None:
            gripper_max_opening = float(sum(hi[full.joints[j].idx_q] for j in prismatic))
        model = pin.buildReducedModel(full, lock, q_ref) if lock else full

        n = model.njoints - 1
        for i in range(1, model.njoints):
            if model.parents[i] != i - 1:
                raise RobotModelError("the chain joints do not form a serial chain")
        rot = np.empty((n, 3, 3))
        tr = np.empty((n, 3))
        axes = np.empty((n, 3))
        masses = np.empty(n)
        coms = np.empty((n, 3))
        inertias = np.empty((n, 3, 3))
        for k in range(n):
            jid = k + 1
            placement = model.jointPlacements[jid]
            rot[k] = placement.rotation
            tr[k] = placement.translation
            axes[k] = _revolute_axis(model, jid)
            inertia = model.inertias[jid]
            masses[k] = inertia.mass
            coms[k] = inertia.lever
            inertias[k] = inertia.inertia
        rfid = model.getFrameId(ee_frame)
        frame = model.frames[rfid]
        if frame.parentJoint != n:
            raise RobotModelError(f"{ee_frame!r} is not attached to the last chain joint")
        chain = _core.Chain(
            rot,
            tr,
            axes,
            np.ascontiguousarray(model.lowerPositionLimit, dtype=float),
            np.ascontiguousarray(model.upperPositionLimit, dtype=float),
            np.ascontiguousarray(model.velocityLimit, dtype=float),
            np.ascontiguousarray(model.effortLimit, dtype=float),
            masses,
            coms,
            inertias,
            np.ascontiguousarray(frame.placement.rotation, dtype=float),
            np.ascontiguousarray(frame.placement.translation, dtype=float),
        )
        lower, upper = chain.lower, chain.upper
        if q_home is None:
            q_home = np.where(np.isfinite(lower) & np.isfinite(upper), 0.5 * (lower + upper), 0.0)
            q_home = np.clip(q_home, lower, upper)
        return cls(
            chain,
            model=model,
            joint_names=[model.names[i] for i in range(1, model.njoints)],
            ee_frame=ee_frame,
            gripper_max_opening=gripper_max_opening,
            gripper_opening=opened,
            q_home=np.asarray(q_home, dtype=float),
            limits=limits,
        )

    # ------------------------------------------------------------- properties
    @property
    def chain(self) -> _core.Chain:
        """The underlying Rust chain."""
        return self._chain

    @property
    def dof(self) -> int:
        """Number of chain joints."""
        return self._chain.dof

    @property
    def lower(self) -> np.ndarray:
        """Lower joint limits (rad), shape (dof,)."""
        return self._chain.lower

    @property
    def upper(self) -> np.ndarray:
        """Upper joint limits (rad), shape (dof,)."""
        return self._chain.upper

    @property
    def limits(self) -> RobotLimits:
        """Position, velocity, acceleration and jerk limits per joint."""
        return self._limits

    @property
    def velocity_limits(self) -> np.ndarray:
        """Joint velocity limits (rad/s), shape (dof,) (``limits.velocity``)."""
        return self._limits.velocity

    @property
    def effort_limits(self) -> np.ndarray:
        """Joint effort limits (N·m), shape (dof,)."""
        return self._chain.effort_limits

    def __repr__(self) -> str:
        return f"Robot(dof={self.dof}, ee_frame={self.ee_frame!r})"

    # ------------------------------------------------------------ validation
    def _q(self, q: object, name: str = "q") -> np.ndarray:
        return as_float_array(name, q, ndim=(1, 2))

    def _dir(self, direction: object) -> np.ndarray | None:
        if direction is None:
            return None
        return as_float_array("direction", direction, ndim=(1, 2))

    # ------------------------------------------------------------- kinematics
    def fk(self, q: object) -> np.ndarray:
        """End-effector pose(s) in the base frame (Eq. 51).

        q : array, shape (dof,) or (n, dof). Returns shape (4, 4) or (n, 4, 4).
        """
        return self._chain.fk(self._q(q))

    def jacobian(self, q: object) -> np.ndarray:
        """End-effector Jacobian(s), shape (6, dof) or (n, 6, dof).

        Rows: linear then angular velocity, world-aligned axes at the
        end-effector point (pinocchio ``LOCAL_WORLD_ALIGNED``).
        """
        return self._chain.jacobian(self._q(q))

    def mass_matrix(self, q: object) -> np.ndarray:
        """Joint-space inertia matrix (CRBA), shape (dof, dof) or (n, dof, dof)."""
        return self._chain.mass_matrix(self._q(q))

    def manipulability(
        self,
        q: object,
        direction: object = None,
        kind: str = "dynamic",
        rcond: float = 1e-6,
        torque_scaled: bool = False,
    ) -> float | np.ndarray:
        """Manipulability at ``q`` (float, or shape (n,) for a batch).

        kind:
            ``"dynamic"`` (default): D of Eq. 26, ``1/‖M J_v⁺ p̂‖`` along
            ``direction`` (3,) or (n, 3), SVD-style pseudo-inverse with relative
            cutoff ``rcond``; exactly 0 when the cutoff drops a direction that
            p̂ excites (|u_k·p̂| > rcond), never NaN/inf.
            ``"chiacchio"``: ``[p̂ᵀ (J_v M⁻² J_vᵀ)⁻¹ p̂]^(−1/2)`` (≥ D).
            ``"yoshikawa"``: ``√det(J_v J_vᵀ)`` on the translational Jacobian;
            ``direction`` is ignored.

        torque_scaled:
            weight torques by the effort limits, ``M → diag(τ_max)⁻¹ M``
            (spec §3.5 [ASSUMED off]; Azad et al. 2019). Ignored for yoshikawa.

        Raises InvalidInputError for a zero direction or an unknown kind.
        """
        if kind not in KINDS:
            raise InvalidInputError(f"kind: must be one of {KINDS}, got {kind!r}")
        d = None if kind == "yoshikawa" else self._dir(direction)
        if d is None and kind != "yoshikawa":
            raise InvalidInputError(f"direction: required for kind={kind!r}")
        return self._chain.manipulability(self._q(q), d, kind, float(rcond), bool(torque_scaled))

    def evaluate(
        self,
        q: object,
        direction: object = None,
        kind: str | None = "dynamic",
        rcond: float = 1e-6,
    ) -> RobotState:
        """Pose, Jacobian, mass matrix and manipulability in one Rust pass.

        With ``direction=None`` and ``kind="dynamic"`` the manipulability is
        skipped (``None``); pass ``kind=None`` to skip it explicitly.
        """
        if kind is not None and kind not in KINDS:
            raise InvalidInputError(f"kind: must be one of {KINDS} or None, got {kind!r}")
        d = self._dir(direction)
        if d is None and kind != "yoshikawa":
            kind = None
        pose, jac, mass, man = self._chain.evaluate(self._q(q), d, kind, float(rcond))
        return RobotState(pose, jac, mass, man)

    def ik(
        self,
        target_pose: object,
        q0: object = None,
        *,
        damping: float = 0.05,
        max_iter: int = 300,
        pos_tol: float = 1e-4,
        rot_tol: float = 1e-3,
        max_step: float = 0.2,
        rotation_weight: float = 1.0,
        rest: object = None,
        null_gain: float = 0.0,
    ) -> IkSolution:
        """Damped-least-squares IK (spec §3.5/§10 defaults).

        target_pose : array, shape (4, 4) or (n, 4, 4), in the base frame.
        q0 : array, shape (dof,) or (n, dof); default :attr:`q_home`. It is
            clipped into the joint limits; every iterate is clamped to them.
        rotation_weight : 0 gives position-only IK.
        rest, null_gain : optional null-space pull towards ``rest``.

        An unreachable target returns the best iterate with ``converged=False``.
        """
        t = as_float_array("target_pose", target_pose, ndim=(2, 3))
        q0 = self.q_home if q0 is None else self._q(q0, "q0")
        r = None if rest is None else as_float_array("rest", rest, shape=(self.dof,))
        if max_iter < 0:
            raise InvalidInputError(f"max_iter: must be ≥ 0, got {max_iter}")
        q, conv, pe, oe, it = self._chain.ik(
            t,
            q0,
            float(damping),
            int(max_iter),
            float(pos_tol),
            float(rot_tol),
            float(max_step),
            float(rotation_weight),
            r,
            float(null_gain),
        )
        return IkSolution(q, conv, pe, oe, it)

    def random_configurations(self, n: int, seed: int | None = 0) -> np.ndarray:
        """``n`` configurations uniform within the joint limits, shape (n, dof)."""
        if not np.all(np.isfinite(self.lower)) or not np.all(np.isfinite(self.upper)):
            raise InvalidInputError("random_configurations needs finite joint limits")
        if int(n) < 0:
            raise InvalidInputError(f"n: must be ≥ 0, got {n}")
        rng = np.random.default_rng(seed)
        return rng.uniform(self.lower, self.upper, size=(int(n), self.dof))
