"""Manipulability–GMM grasp detection (spec §3): points → ranked top-down grasps.

For every object: project its base-frame points onto the table plane, run the
K loop (:func:`gdil.grasp.kloop.run_kloop`), give every candidate box a
top-down grasp pose (tool z along −z_B, jaws closing along the box's minor axis
v_min), solve its arm configuration by DLS IK seeded at the current
configuration (spec A13), score it by the dynamic manipulability D of Eq. (26),
keep g_opt = argmax D (§3.6; optionally the candidate nearest the object's
centroid among those within ``GraspConfig.com_tiebreak`` of D_max), and sort the
objects by descending D_max.
"""

from __future__ import annotations

import inspect
import math
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .._validation import as_float_array
from ..errors import GdilError
from ..geometry import hand_yaw
from ..learn.gmm import GaussianMixture
from .clearance import PANDA_HAND, hand_clearance
from .config import GraspConfig
from .footprint import fill_holes
from .geometry import GraspBox, eig_sym2
from .kloop import GmmFitter, KLoopResult, RetryFitter, run_kloop
from .singulation import singulation_parts

DEFAULT_L_MAX = 0.08

#: How far below the TCP the finger pads reach (m): the Panda hand's (gdil.grasp.clearance).
FINGER_TIP = -min(b.bottom for b in PANDA_HAND.boxes if b.finger)


# ============================================================================ results
@dataclass(frozen=True)
class GraspCandidate:
    """One candidate box of an object, with its grasp pose and score.

    Attributes:
        box: the planar box (x, y, θ_t, W, H).
        K: number of GMM components of the fit it came from.
        index: component index within that fit.
        s_w, s_o: Criterion-1 and Criterion-2 flags.
        z: grasp height of the TCP (m, base frame); ``z_top`` the top surface.
        yaw: hand yaw (angle of the tool x axis in the base XY plane).
        pose: target TCP pose, shape (4, 4).
        q: IK configuration, shape (n,) (the last iterate when IK failed).
        ik_success: IK converged within tolerances and joint limits.
        d: dynamic manipulability D (Eq. 26); 0 when IK failed.
        direction: p_ee used for D, shape (3,).
        fingers_clear: no object point under either finger pad at the pre-shape
            opening (``GraspConfig.finger_check``).
        com_offset: distance (m) from the box centre to the object's planar
            centroid, measured as ``GraspConfig.com_metric`` says (``moment_arm``:
            along the box long axis v_max, the lever of gravity about the jaw
            closing axis); used by the ``com_tiebreak`` rule.
        hand_clear: no fixture point (``fixtures`` of :meth:`GraspDetector.detect`)
            in the way of the hand coming down (:func:`gdil.grasp.clearance.hand_clearance`).
    """

    box: GraspBox
    K: int
    index: int
    s_w: bool
    s_o: bool
    z: float
    z_top: float
    yaw: float
    pose: np.ndarray
    q: np.ndarray
    ik_success: bool
    d: float
    direction: np.ndarray
    fingers_clear: bool = True
    com_offset: float = 0.0
    hand_clear: bool = True


@dataclass(frozen=True)
class Grasp:
    """The optimal grasp g_opt = (x, y, z, θ, W, H) of one object (Eq. 1, §3.6).

    Attributes:
        x, y, z: TCP grasp position (z = z_top − Δz_grasp, clamped above the table).
        theta: box angle θ_t of the long side, (−π/2, π/2].
        W, H: box long and short sides.
        yaw: hand yaw (tool x axis); the jaws close along v_min ⟂ θ_t.
        z_top: top-surface height (median z inside the box footprint).
        opening: closing width command min(H, L_max).
        approach_opening: opening during the approach (estimated width +
            ``preshape_margin``, capped at L_max).
        d: D_max.
        q: arm configuration at the grasp, shape (n,) (seed for Stage 2).
        pose: TCP grasp pose, shape (4, 4); ``pre_grasp_pose`` the same raised by
            the pre-grasp height.
        box, K: the chosen box and its number of components.
    """

    x: float
    y: float
    z: float
    theta: float
    W: float
    H: float
    yaw: float
    z_top: float
    opening: float
    approach_opening: float
    d: float
    q: np.ndarray
    pose: np.ndarray
    pre_grasp_pose: np.ndarray
    box: GraspBox
    K: int

    @property
    def g(self) -> tuple[float, float, float, float, float, float]:
        """g_opt = (x, y, z, θ, W, H)."""
        return (self.x, self.y, self.z, self.theta, self.W, self.H)


@dataclass(frozen=True)
class ObjectDetection:
    """Detection outcome for one object.

    Attributes:
        key: the object's key (dict key or list index of the input).
        status: ``"ok"`` or ``"ungraspable"``.
        reason: ``"ungraspable: ..."`` when not graspable, else ``None``.
        points: the finite input points used, shape (n, 3).
        xy: the planar data the GMM saw, shape (m, 2).
        kloop: record of the K loop (every K tried, its boxes and flags).
        candidates: the scored candidates (fingers clear first, then descending D).
        grasp: g_opt (:meth:`GraspDetector.select`: D_max, or the candidate
            nearest the centroid among those within ``com_tiebreak`` of D_max),
            or ``None``.
        notes: informational messages (e.g. dropped non-finite points, fallback used).
    """

    key: Any
    status: str
    reason: str | None
    points: np.ndarray
    xy: np.ndarray
    kloop: KLoopResult | None = None
    candidates: tuple[GraspCandidate, ...] = ()
    grasp: Grasp | None = None
    notes: tuple[str, ...] = ()
    time_s: float = 0.0

    @property
    def graspable(self) -> bool:
        return self.grasp is not None

    @property
    def d_max(self) -> float:
        """D_max of the object (0 when ungraspable): the largest D among the
        candidates g_opt was chosen from (those with fingers clear, if any), so
        the pick order of §3.6 does not depend on ``com_tiebreak``."""
        if self.grasp is None:
            return 0.0
        clear = [c.d for c in self.candidates if c.fingers_clear]
        return max(clear or [c.d for c in self.candidates] or [self.grasp.d])

    @property
    def K(self) -> int:
        return 0 if self.kloop is None else self.kloop.K


@dataclass(frozen=True)
class DetectionResult:
    """Detections of all objects plus the pick sequence.

    Attributes:
        objects: per-object results, in input order.
        order: indices into ``objects`` of the graspable objects by descending D_max.
        q_current: the configuration used as IK seed, shape (n,).
        ee_position: current TCP position, shape (3,).
        time_s: wall time of :meth:`GraspDetector.detect`.
    """

    objects: tuple[ObjectDetection, ...]
    order: tuple[int, ...]
    q_current: np.ndarray
    ee_position: np.ndarray
    time_s: float = 0.0
    extras: dict = field(default_factory=dict)

    @property
    def ranked(self) -> list[ObjectDetection]:
        """Graspable objects in pick order (descending D_max)."""
        return [self.objects[i] for i in self.order]

    @property
    def grasps(self) -> list[Grasp]:
        """g_opt of each graspable object, in pick order."""
        return [o.grasp for o in self.ranked if o.grasp is not None]

    @property
    def ungraspable(self) -> list[ObjectDetection]:
        return [o for o in self.objects if not o.graspable]

    def __len__(self) -> int:
        return len(self.objects)


# ============================================================================ helpers
def dynamic_manipulability(
    jv: np.ndarray,
    mass: np.ndarray,
    direction: np.ndarray,
    *,
    rcond: float = 1e-6,
    form: str = "yoshikawa",
    tau_max: np.ndarray | None = None,
) -> float:
    """D of Eq. (26) from a translational Jacobian and the inertia matrix (NumPy).

    ``D = 1 / ‖M J_v⁺ p‖`` (Yoshikawa) or ``[pᵀ (J M⁻² Jᵀ)⁻¹ p]^{-1/2}`` (Chiacchio);
    0 when the SVD cutoff removes a direction that ``p`` excites. Used when the
    robot object offers no ``manipulability`` method.

    Args:
        jv: array, shape (3, n). mass: array, shape (n, n). direction: array, shape (3,).
    """
    p = np.asarray(direction, float)
    nrm = np.linalg.norm(p)
    if not nrm > 0:
        return 0.0
    p = p / nrm
    m = np.asarray(mass, float)
    if tau_max is not None:
        m = m / np.asarray(tau_max, float)[:, None]
    if form == "chiacchio":
        try:
            minv = np.linalg.inv(m)
        except np.linalg.LinAlgError:
            return 0.0
        a = jv @ minv @ minv @ jv.T
        u, s, vt = np.linalg.svd(a)
        keep = s > rcond * s[0] if s[0] > 0 else np.zeros_like(s, bool)
        c = u.T @ p
        if np.any(np.abs(c[~keep]) > 1e-9):
            return 0.0
        val = float(np.sum(c[keep] ** 2 / s[keep]))
        return 0.0 if not val > 0 else 1.0 / math.sqrt(val)
    u, s, vt = np.linalg.svd(jv, full_matrices=False)
    if s[0] <= 0:
        return 0.0
    keep = s > rcond * s[0]
    c = u.T @ p
    if np.any(np.abs(c[~keep]) > 1e-9):
        return 0.0
    x = vt[keep].T @ (c[keep] / s[keep])
    val = float(np.linalg.norm(m @ x))
    return 0.0 if not (val > 0 and math.isfinite(val)) else 1.0 / val


def _planar(points: object) -> np.ndarray:
    """The finite (x, y) of an object's points, shape (n, 2) (empty if unreadable)."""
    try:
        p = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        return np.zeros((0, 2))
    if p.ndim != 2 or p.shape[1] != 3:
        return np.zeros((0, 2))
    return p[np.isfinite(p).all(axis=1), :2]


def _others(
    planar: list[np.ndarray],
    i: int,
    reach: float,
    bounds: list[tuple[np.ndarray, np.ndarray] | None] | None = None,
) -> np.ndarray:
    """Planar points (m, 2) of every object but the i-th within ``reach`` of its
    bounding box (the only ones a finger of a grasp on it can come down on).

    ``bounds`` (from :func:`_bounds`) lets objects whose bounding box lies
    outside that window be skipped without testing their points (they would
    contribute none).
    """
    own = planar[i]
    if not len(own):
        return np.zeros((0, 2))
    lo, hi = own.min(axis=0) - reach, own.max(axis=0) + reach
    rest = []
    for j, p in enumerate(planar):
        if j == i:
            continue
        if bounds is not None:
            b = bounds[j]
            if b is None or (b[1] < lo).any() or (b[0] > hi).any():
                continue
        p = p[np.all((p >= lo) & (p <= hi), axis=1)]
        if len(p):
            rest.append(p)
    return np.vstack(rest) if rest else np.zeros((0, 2))


def _bounds(planar: list[np.ndarray]) -> list[tuple[np.ndarray, np.ndarray] | None]:
    """Per object the (min, max) corners of its planar points (None when empty)."""
    return [(p.min(axis=0), p.max(axis=0)) if len(p) else None for p in planar]


def _fixture_array(fixtures: object) -> np.ndarray | None:
    """``fixtures`` as finite points (m, 3), or None when there are none."""
    if fixtures is None:
        return None
    f = np.asarray(fixtures, dtype=float).reshape(-1, 3)
    f = f[np.isfinite(f).all(axis=1)]
    return f if len(f) else None


def _clumped(obj: ObjectDetection) -> bool:
    """Not graspable as a whole: no box fits it (the K loop ran), or its grasp's fingers
    would come down on it or a neighbour."""
    if obj.grasp is None:
        return obj.kloop is not None
    chosen = [c for c in obj.candidates if c.box == obj.grasp.box]
    return bool(chosen) and not chosen[0].fingers_clear


def _attr(obj: Any, name: str, default: Any = None) -> Any:
    v = getattr(obj, name, default)
    return v() if callable(v) else v


def top_down_pose(x: float, y: float, z: float, theta: float, sign: float) -> np.ndarray:
    """TCP pose with the tool z axis along −z_B and the closing (tool y) axis along
    ``sign · v_min`` of a box at angle ``theta``; shape (4, 4)."""
    ya, yb = -sign * math.sin(theta), sign * math.cos(theta)
    # columns: x = y × z, y = ±v_min, z = −z_B
    t = np.array([[-yb, ya, 0.0, 0.0], [ya, yb, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0, 0, 0, 1.0]])
    t[:3, 3] = (x, y, z)
    return t


def _angdiff(a: float, b: float) -> float:
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


def plane_points(points: np.ndarray, grid: float | None, max_points: int) -> np.ndarray:
    """Project base-frame points onto the table plane (x, y) (spec §2.2 step 6).

    With ``grid`` set, the projection is reduced to one averaged point per
    occupied grid cell, i.e. the object's silhouette is sampled uniformly.

    Args:
        points: array, shape (n, 3). Returns array, shape (m, 2).
    """
    xy = points[:, :2]
    if grid is not None and len(xy) > 1:
        cells = np.floor(xy / grid).astype(np.int64)
        cells -= cells.min(axis=0)
        key = cells[:, 0] * (int(cells[:, 1].max()) + 1) + cells[:, 1]
        _, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
        sx = np.bincount(inv, weights=xy[:, 0])
        sy = np.bincount(inv, weights=xy[:, 1])
        xy = np.column_stack([sx / counts, sy / counts])
    if len(xy) > max_points:
        idx = np.linspace(0, len(xy) - 1, max_points).round().astype(int)
        xy = xy[idx]
    return np.ascontiguousarray(xy)


class Occupancy:
    """Occupancy grid of planar points, for the footprint-fill check.

    Args:
        xy: array, shape (n, 2). cell: grid cell size (m).
    """

    def __init__(self, xy: np.ndarray, cell: float) -> None:
        self.cell = float(cell)
        self.origin = xy.min(axis=0) - cell
        idx = np.floor((xy - self.origin) / cell).astype(np.int64)
        shape = idx.max(axis=0) + 3  # ≥ one empty cell on every side
        self.grid = np.zeros((int(shape[0]), int(shape[1])), dtype=bool)
        self.grid[idx[:, 0], idx[:, 1]] = True

    def on_object(self, box: GraspBox) -> bool:
        """Whether the cell under the box centre is occupied."""
        i = int((box.x - self.origin[0]) / self.cell)
        j = int((box.y - self.origin[1]) / self.cell)
        if not (0 <= i < self.grid.shape[0] and 0 <= j < self.grid.shape[1]):
            return False
        return bool(self.grid[i, j])

    def fill(self, box: GraspBox) -> float:
        """Fraction of the box footprint (sampled at half-cell spacing) that is occupied."""
        c = self.cell
        nu = max(int(math.ceil(2.0 * box.W / c)), 3)
        nv = max(int(math.ceil(2.0 * box.H / c)), 3)
        u = ((np.arange(nu) + 0.5) / nu - 0.5) * box.W
        v = ((np.arange(nv) + 0.5) / nv - 0.5) * box.H
        ct, st = math.cos(box.theta), math.sin(box.theta)
        # p = centre + u v_max + v v_min, v_max = (ct, st), v_min = (−st, ct)
        px = (box.x - self.origin[0]) / c + (u[:, None] * ct - v[None, :] * st) / c
        py = (box.y - self.origin[1]) / c + (u[:, None] * st + v[None, :] * ct) / c
        # the grid has an empty one-cell border, so clipping maps outside samples to misses
        ix = np.minimum(np.maximum(px.astype(np.int64), 0), self.grid.shape[0] - 1)
        iy = np.minimum(np.maximum(py.astype(np.int64), 0), self.grid.shape[1] - 1)
        return float(self.grid[ix, iy].mean())


# ============================================================================ detector
class GraspDetector:
    """Manipulability–GMM grasp detector (spec §3).

    Args:
        robot: a :class:`gdil.Robot` (FK, Jacobian, mass matrix, manipulability,
            DLS IK); ``gdil.robots.panda()`` for the Franka Panda.
        config: :class:`GraspConfig`; defaults are spec §10.
        fitter: optional EM fitter ``(xy, K) -> (weights, means, covariances)``
            for K ≥ 2; default :class:`gdil.GaussianMixture` with the config's EM options.
        retry_fitter: optional ``(xy, K, attempt) -> (weights, means, covariances)``
            for the extra restarts of ``GraspConfig.em_retries``; default: single
            k-means++ runs of :class:`gdil.GaussianMixture` seeded from
            ``(seed, K, attempt)``. With a custom ``fitter`` and no ``retry_fitter``
            there are no extra restarts.
    """

    def __init__(
        self,
        robot: Any,
        config: GraspConfig | None = None,
        fitter: GmmFitter | None = None,
        retry_fitter: RetryFitter | None = None,
    ) -> None:
        self.robot = robot
        self.config = config if config is not None else GraspConfig()
        self.config.validate()
        lm = self.config.l_max
        if lm is None:
            lm = _attr(robot, "gripper_max_opening", None)
        self.l_max = float(lm) if lm is not None else DEFAULT_L_MAX
        self.fitter = fitter if fitter is not None else self._default_fitter()
        # extra EM restarts (GraspConfig.em_retries) only with the built-in fitter,
        # unless one is given explicitly
        if retry_fitter is None and fitter is None:
            retry_fitter = self._default_retry_fitter()
        self.retry_fitter = retry_fitter
        self._ik_kw: dict[str, Any] | None = None
        self._tau_max = None
        if self.config.torque_scaling:
            tm = _attr(robot, "effort_limits", None)
            self._tau_max = None if tm is None else np.asarray(tm, float)

    # ------------------------------------------------------------------ public API
    def detect(
        self,
        points_by_object: Mapping[Any, object] | Sequence[object],
        q_current: object,
        *,
        table_z: float | None = None,
        fixtures: object = None,
    ) -> DetectionResult:
        """Detect the optimal grasp of every object and the pick sequence.

        Args:
            points_by_object: per-object point sets in the robot base frame, each
                array-like of shape (n_i, 3); a mapping (keys kept) or a sequence.
            q_current: current arm configuration, shape (n,) (IK seed, p_ee origin).
            table_z: the table top's height in the base frame (m), e.g. the
                perception's estimate (``Segmentation.table_height``);
                ``GraspConfig.table_z``, when set, wins (:meth:`table_height`).
            fixtures: points (m, 3), base frame, of what is not an object but
                stands in the hand's way (bin walls, a wall, a mount:
                ``Observation.fixture_points``); a candidate whose hand would come
                down on one is only taken when no other is left, and an object
                whose every candidate would is ``ungraspable``. None: no check.

        Returns:
            :class:`DetectionResult`. Bad objects (empty, one point, collinear, all
            NaN, outside the workspace, unreachable) are reported with a reason
            ``"ungraspable: ..."``; the others are still detected.
        """
        t0 = time.perf_counter()
        q0 = as_float_array("q_current", q_current, ndim=1)
        ee = np.asarray(self._fk(q0), float)
        if isinstance(points_by_object, Mapping):
            items = list(points_by_object.items())
        else:
            items = list(enumerate(points_by_object))
        planar = [_planar(pts) for _, pts in items]
        cfg = self.config
        reach = 0.5 * self.l_max + cfg.finger_thickness + cfg.finger_width
        bounds = _bounds(planar)
        others = [_others(planar, i, reach, bounds) for i in range(len(items))]
        objs = tuple(
            self.detect_object(
                pts,
                q0,
                key=key,
                ee_pose=ee,
                table_z=table_z,
                obstacles=others[i],
                fixtures=fixtures,
            )
            for i, (key, pts) in enumerate(items)
        )
        if cfg.singulate:  # a clump not graspable whole: its part on top (grasp.singulation)
            objs = tuple(
                self.singulate(o, q0, ee, table_z, others[i], fixtures) if _clumped(o) else o
                for i, o in enumerate(objs)
            )
        order = sorted(
            (i for i, o in enumerate(objs) if o.graspable), key=lambda i: (-objs[i].d_max, i)
        )
        return DetectionResult(objs, tuple(order), q0, ee[:3, 3].copy(), time.perf_counter() - t0)

    def detect_object(
        self,
        points: object,
        q_current: object,
        *,
        key: Any = 0,
        ee_pose: np.ndarray | None = None,
        table_z: float | None = None,
        obstacles: np.ndarray | None = None,
        fixtures: object = None,
    ) -> ObjectDetection:
        """Detect the grasp candidates and g_opt of one object (never raises on bad points).

        Args:
            points: array-like, shape (n, 3), base frame.
            q_current: shape (n_dof,).
            table_z: the table height (see :meth:`detect`).
            obstacles: planar points (m, 2) of the other objects: a finger must not
                come down on them either (:meth:`detect` passes its other objects).
            fixtures: points (m, 3) the hand must not come down on (see :meth:`detect`).
        """
        t0 = time.perf_counter()
        cfg = self.config
        q0 = as_float_array("q_current", q_current, ndim=1)
        ee = np.asarray(self._fk(q0), float) if ee_pose is None else ee_pose
        empty3, empty2 = np.zeros((0, 3)), np.zeros((0, 2))
        notes: list[str] = []
        tz = self.table_height(table_z)
        if cfg.table_z is None and table_z is None:
            notes.append(
                "table height unknown: z = 0 of the base frame assumed (pass table_z= or "
                "set GraspConfig.table_z; detect_from_camera passes the perception's estimate)"
            )

        def bad(reason: str, pts=empty3, xy=empty2, kl=None, cands=()) -> ObjectDetection:
            return ObjectDetection(
                key,
                "ungraspable",
                "ungraspable: " + reason,
                pts,
                xy,
                kl,
                tuple(cands),
                None,
                tuple(notes),
                time.perf_counter() - t0,
            )

        try:
            pts = np.asarray(points, dtype=float)
        except (TypeError, ValueError) as exc:
            return bad(f"points cannot be read as a float array ({exc})")
        if pts.size == 0:
            return bad("empty point cloud")
        if pts.ndim != 2 or pts.shape[1] != 3:
            return bad(f"points must have shape (n, 3), got {pts.shape}")
        finite = np.isfinite(pts).all(axis=1)
        if not finite.all():
            n_bad = int((~finite).sum())
            if cfg.nan_policy == "reject":
                return bad(f"{n_bad} non-finite (NaN/inf) point(s)", pts)
            if not finite.any():
                return bad("all points are non-finite (NaN/inf)")
            notes.append(f"dropped {n_bad} non-finite point(s)")
            pts = pts[finite]
        pts = np.ascontiguousarray(pts)
        if len(pts) < cfg.min_points:
            return bad(f"only {len(pts)} point(s); at least {cfg.min_points} needed", pts)
        cx, cy = pts[:, 0].mean(), pts[:, 1].mean()
        if cfg.workspace is not None:
            x0, x1, y0, y1 = cfg.workspace
            if not (x0 <= cx <= x1 and y0 <= cy <= y1):
                return bad(
                    f"outside the workspace (centroid at x={cx:.3f}, y={cy:.3f} m; "
                    f"workspace x∈[{x0}, {x1}], y∈[{y0}, {y1}])",
                    pts,
                )
        xy = plane_points(pts, cfg.plane_grid, cfg.max_points)
        if cfg.fill_holes:
            # holes are found on the coarser fill grid (a thin rim sampled with gaps
            # still encloses) and filled at the planar points' spacing
            cell = max(cfg.fill_grid, cfg.plane_grid or 0.0)
            xy = fill_holes(xy, cell, cfg.plane_grid, close=1)
        d = xy - xy.mean(axis=0)
        _, lam_min, _ = eig_sym2((d.T @ d) / len(xy))
        if len(xy) < 3 or math.sqrt(lam_min) < cfg.min_extent:
            return bad(
                f"collinear points (minor-axis spread {math.sqrt(lam_min):.2e} m < "
                f"min_extent {cfg.min_extent:.1e} m)",
                pts,
                xy,
            )
        fill_fn = center_fn = None
        if cfg.use_criteria and (cfg.min_fill is not None or cfg.center_on_object):
            occ = Occupancy(xy, cfg.fill_grid)
            fill_fn = occ.fill if cfg.min_fill is not None else None
            center_fn = occ.on_object if cfg.center_on_object else None
        try:
            kl = run_kloop(
                xy,
                self.fitter,
                # The ablation accepts the single K = 1 box whatever its size.
                l_max=self.l_max if cfg.use_criteria else math.inf,
                f_s=cfg.f_s,
                k_max=cfg.k_max if cfg.use_criteria else 1,
                mode=cfg.criterion1_mode,
                side=cfg.criterion1_side,
                eps_area=cfg.overlap_eps,
                iou=cfg.overlap_iou,
                fill_fn=fill_fn,
                min_fill=0.0 if cfg.min_fill is None else cfg.min_fill,
                fill_all_k=cfg.fill_all_k,
                center_fn=center_fn,
                min_fill_split=cfg.min_fill_split,
                joint_trim=cfg.joint_trim if cfg.use_criteria else None,
                retry_fitter=self.retry_fitter,
                retries=int(cfg.em_retries) if cfg.use_criteria else 0,
                square_ratio=cfg.square_ratio,
            )
        except GdilError as exc:
            return bad(f"grasp-box fitting failed ({exc})", pts, xy)
        if kl.status == "ungraspable":
            return bad(kl.reason or "no acceptable box", pts, xy, kl)
        if kl.status == "fallback" and kl.reason:
            notes.append(kl.reason)
        elif kl.status == "fallback":
            notes.append(
                f"K loop reached K_max={cfg.k_max} without meeting both criteria; "
                f"fallback to K={kl.K} ({len(kl.candidates)} box(es) fit the gripper)"
            )
        step = kl.step
        assert step is not None
        fix = _fixture_array(fixtures)
        cands = [
            self._score(
                box, step.K, i, bool(step.s_w[i]), step.s_o, pts, q0, ee, tz, xy, obstacles, fix
            )
            for i, box in ((i, step.boxes[i]) for i in kl.candidates)
        ]
        if kl.K == 1 and cands and not any(c.fingers_clear and c.hand_clear for c in cands):
            b0 = step.boxes[0]
            if cfg.square_ratio is not None and b0.W**2 <= cfg.square_ratio * b0.H**2:
                # a near-square part closes as well across its other pair of faces
                turned = GraspBox(b0.x, b0.y, b0.theta + math.pi / 2, b0.W, b0.H)
                cands.append(
                    self._score(
                        turned, 1, 0, cands[0].s_w, True, pts, q0, ee, tz, xy, obstacles, fix
                    )
                )
        cands.sort(key=lambda c: (not c.hand_clear, not c.fingers_clear, -c.d))
        cands = self._with_com_offset(cands, xy)
        best = self.select(cands)
        if best is not None and not best.hand_clear:
            return bad(
                f"the hand would come down on a fixture at all {len(cands)} candidate(s)",
                pts,
                xy,
                kl,
                cands,
            )
        if best is not None and not best.fingers_clear and cfg.too_wide is not None:
            # what the fingers come down on: the points above their tips (a mug's
            # inside, far below its rim, leaves room for a finger)
            widths = [
                2.0 * self.jaw_extent(c.box, pts[pts[:, 2] > c.z - FINGER_TIP, :2]) for c in cands
            ]
            if min(widths) > cfg.too_wide:
                return bad(
                    f"wider than the gripper opens: {1e2 * min(widths):.1f} cm across the "
                    f"jaws at the narrowest of {len(cands)} candidate(s) (too_wide "
                    f"{1e2 * cfg.too_wide:.1f} cm, L_max {1e2 * self.l_max:.1f} cm)",
                    pts,
                    xy,
                    kl,
                    cands,
                )
        if best is not None and not best.fingers_clear:
            notes.append("no candidate leaves both fingers clear; best blocked one kept")
        if best is None or not best.ik_success or not best.d > 0:
            return bad(
                f"unreachable (IK failed or D = 0 for all {len(cands)} candidate(s))",
                pts,
                xy,
                kl,
                cands,
            )
        at = best
        if cfg.com_slide:
            at = self.slide_to_centroid(best, pts, xy, q0, ee, tz, obstacles)
            if at is not best:
                shift = float(np.hypot(at.box.x - best.box.x, at.box.y - best.box.y))
                notes.append(f"grasp point slid {shift * 1e3:.1f} mm toward the centroid")
        pre = at.pose.copy()
        pre[2, 3] += cfg.pre_grasp_height
        b = best.box
        grasp = Grasp(
            x=at.box.x,
            y=at.box.y,
            z=at.z,
            theta=b.theta,
            W=b.W,
            H=b.H,
            yaw=at.yaw,
            z_top=at.z_top,
            opening=min(b.H, self.l_max),
            approach_opening=self.approach_opening(b, xy),
            d=at.d,
            q=at.q,
            pose=at.pose,
            pre_grasp_pose=pre,
            box=b,
            K=best.K,
        )
        dt = time.perf_counter() - t0
        return ObjectDetection(key, "ok", None, pts, xy, kl, tuple(cands), grasp, tuple(notes), dt)

    def singulate(
        self,
        clump: ObjectDetection,
        q_current: np.ndarray,
        ee_pose: np.ndarray,
        table_z: float | None,
        obstacles: np.ndarray,
        fixtures: object = None,
    ) -> ObjectDetection:
        """The detection of the first graspable part of ``clump``, a detection not
        graspable as a whole (ungraspable, or only with a finger on it or a neighbour):
        the parts of :func:`gdil.grasp.singulation.singulation_parts`, the one on top
        first, each with the rest of the clump an obstacle for the fingers. A part
        counts when a candidate leaves both fingers clear; ``clump`` itself when none does."""
        cfg = self.config
        pts = clump.points
        parts = singulation_parts(
            pts, layer=cfg.singulation_layer, min_points=max(cfg.min_points, 30)
        )
        # the fingers go down to the grasp height at most this far below a part's top
        reach = max(cfg.grasp_depth_offset, cfg.max_grasp_depth) + 0.005
        for k, part in enumerate(parts):
            rest = np.ones(len(pts), dtype=bool)
            rest[part] = False
            # the rest of the clump is in the fingers' way where it rises to their height
            rest &= pts[:, 2] > np.percentile(pts[part, 2], 99.0) - reach
            obst = np.vstack([obstacles.reshape(-1, 2), pts[rest, :2]])
            det = self.detect_object(
                pts[part],
                q_current,
                key=clump.key,
                ee_pose=ee_pose,
                table_z=table_z,
                obstacles=obst,
                fixtures=fixtures,
            )
            if det.graspable and det.candidates and any(c.fingers_clear for c in det.candidates):
                why = clump.reason or "graspable only with a finger blocked"
                note = (
                    f"singulation: the clump is {why}; its part {k + 1} of {len(parts)} "
                    f"on top ({len(part)} of {len(pts)} points) is picked first"
                )
                return replace(det, notes=(*det.notes, note), time_s=det.time_s + clump.time_s)
        return clump

    def select(self, cands: Sequence[GraspCandidate]) -> GraspCandidate | None:
        """g_opt among scored candidates (spec §3.6, with the tie-break options).

        Candidates with both fingers clear come first (``finger_check``); among
        those the largest D wins (D_max). With ``GraspConfig.com_tiebreak = t``
        every candidate of that group whose D is within ``(1 − t)·D_max`` of the
        best counts as tied, and the tied one nearest the object's centroid
        (``com_offset``) is taken instead (ties again: larger D).
        """
        if not cands:
            return None
        first = min(cands, key=lambda c: (not c.hand_clear, not c.fingers_clear, -c.d))
        t = self.config.com_tiebreak
        if t is None or t <= 0 or not first.d > 0:
            return first
        tied = [
            c
            for c in cands
            if c.fingers_clear == first.fingers_clear
            and c.hand_clear == first.hand_clear
            and c.ik_success
            and c.d >= (1.0 - t) * first.d
        ]
        return min(tied, key=lambda c: (c.com_offset, -c.d))

    def slide_to_centroid(
        self,
        cand: GraspCandidate,
        points: np.ndarray,
        xy: np.ndarray,
        q0: np.ndarray,
        ee: np.ndarray,
        table_z: float = 0.0,
        obstacles: np.ndarray | None = None,
    ) -> GraspCandidate:
        """``cand`` with its grasp point moved along the box long axis toward the
        object's centroid (``GraspConfig.com_slide``).

        The jaw line stays inside the box: the shift is at most W/2 − finger_width/2
        and stops where the centroid's projection on v_max lies. The moved point
        is scored like any candidate (grasp height, IK, D, finger check); it
        replaces ``cand`` only if its IK succeeds with D > 0 and its fingers are
        clear (or ``cand``'s were not), else half the shift is tried, then none.
        """
        b = cand.box
        c0 = xy.mean(axis=0)
        lim = max(0.5 * b.W - 0.5 * self.config.finger_width, 0.0)
        t = float(np.clip((c0 - b.center) @ b.v_max, -lim, lim))
        if abs(t) < 1e-4:
            return cand
        for frac in (1.0, 0.5):
            s = frac * t
            moved = GraspBox(b.x + s * b.v_max[0], b.y + s * b.v_max[1], b.theta, b.W, b.H)
            alt = self._score(
                moved,
                cand.K,
                cand.index,
                cand.s_w,
                cand.s_o,
                points,
                q0,
                ee,
                table_z,
                xy,
                obstacles,
            )
            if alt.ik_success and alt.d > 0 and (alt.fingers_clear or not cand.fingers_clear):
                off = abs(float((c0 - moved.center) @ b.v_max))
                return replace(alt, com_offset=off)
        return cand

    def _with_com_offset(self, cands: list[GraspCandidate], xy: np.ndarray) -> list[GraspCandidate]:
        c0 = xy.mean(axis=0)  # the silhouette is grid-sampled: its area centroid
        out = []
        for c in cands:
            d = c0 - c.box.center
            if self.config.com_metric == "moment_arm":
                off = abs(float(d @ c.box.v_max))
            else:
                off = float(np.hypot(d[0], d[1]))
            out.append(replace(c, com_offset=off))
        return out

    # ------------------------------------------------------------------ internals
    def table_height(self, table_z: float | None = None) -> float:
        """The table height used for grasp heights: ``GraspConfig.table_z`` when set
        (an explicit value wins), else ``table_z`` (the perception's estimate), else 0."""
        if self.config.table_z is not None:
            return float(self.config.table_z)
        return 0.0 if table_z is None else float(table_z)

    def grasp_height(
        self, box: GraspBox, points: np.ndarray, table_z: float | None = None
    ) -> tuple[float, float]:
        """(z_grasp, z_top): median z inside the box footprint minus Δz_grasp, clamped (§3.6).

        ``table_z``: see :meth:`table_height`.
        """
        cfg = self.config
        tz = self.table_height(table_z)
        inside = box.contains(points[:, :2])
        if not inside.any():
            inside = box.contains(points[:, :2], margin=0.005)
        z = points[inside, 2] if inside.any() else points[:, 2]
        z_top = float(np.median(z))
        depth = cfg.grasp_depth_offset
        if cfg.grasp_depth == "mid":
            depth = min(max(depth, 0.5 * (z_top - tz)), cfg.max_grasp_depth)
        z_grasp = max(z_top - depth, tz + cfg.min_finger_clearance)
        return z_grasp, z_top

    def jaw_extent(self, box: GraspBox, footprint: np.ndarray) -> float:
        """Half-width (m) of the object across the jaw line at the box centre.

        Footprint points (m, 2) within half a finger width of the jaw line (the
        box's minor axis through its centre) are followed outward from the centre
        on each side until a gap wider than a finger (``finger_thickness``: a
        finger could go down there); the larger of the two reaches is returned.
        """
        cfg = self.config
        u = np.array([math.cos(box.theta), math.sin(box.theta)])
        d = footprint - np.array([box.x, box.y])
        band = np.abs(d @ u) <= 0.5 * cfg.finger_width
        across = d[band] @ np.array([-u[1], u[0]])
        reach = 0.0
        for side in (across[across >= 0], -across[across < 0]):
            v = np.sort(side)
            if not len(v) or v[0] > cfg.finger_thickness:
                continue
            gaps = np.flatnonzero(np.diff(v) > cfg.finger_thickness)
            reach = max(reach, float(v[gaps[0]] if len(gaps) else v[-1]))
        return reach

    def approach_opening(self, box: GraspBox, footprint: np.ndarray | None = None) -> float:
        """Pre-shape opening (m): the part's width + margin, capped at L_max.

        The width is the larger of the box's estimate (1-σ side H × √12/(2 f_s))
        and, given the object's planar ``footprint`` (m, 2), twice its reach
        across the jaw line (:meth:`jaw_extent`): a part split into thin boxes
        (the walls of a carton) must still be straddled whole.
        """
        width = box.H * math.sqrt(12.0) / (2.0 * self.config.f_s)
        if footprint is not None and len(footprint):
            width = max(width, 2.0 * self.jaw_extent(box, footprint))
        return min(self.l_max, width + self.config.preshape_margin)

    def fingers_clear(
        self,
        box: GraspBox,
        xy: np.ndarray,
        footprint: np.ndarray | None = None,
        obstacles: np.ndarray | None = None,
    ) -> bool:
        """No planar point of the object (``xy``) or of its neighbours (``obstacles``)
        under either finger pad at the pre-shape opening (:meth:`approach_opening`
        of ``footprint``, default ``xy``)."""
        cfg = self.config
        c = np.array([box.x, box.y])
        u = np.array([math.cos(box.theta), math.sin(box.theta)])  # long side (v_max)
        v = np.array([-u[1], u[0]])  # jaw closing axis (v_min)
        half_open = 0.5 * self.approach_opening(box, xy if footprint is None else footprint)
        if obstacles is not None and len(obstacles):
            xy = np.vstack([xy, obstacles])
        d = xy - c
        along, across = d @ u, d @ v
        in_pad_band = np.abs(along) <= 0.5 * cfg.finger_width
        for side in (1.0, -1.0):
            off = side * across - half_open
            if np.count_nonzero(in_pad_band & (off >= 0) & (off <= cfg.finger_thickness)) > 2:
                return False
        return True

    def _score(
        self,
        box: GraspBox,
        K: int,
        index: int,
        s_w: bool,
        s_o: bool,
        points: np.ndarray,
        q0: np.ndarray,
        ee: np.ndarray,
        table_z: float = 0.0,
        footprint: np.ndarray | None = None,
        obstacles: np.ndarray | None = None,
        fixtures: np.ndarray | None = None,
    ) -> GraspCandidate:
        cfg = self.config
        z, z_top = self.grasp_height(box, points, table_z)
        target = np.array([box.x, box.y, z])
        if cfg.direction_policy == "fixed":
            p = np.asarray(cfg.fixed_direction, float)
        else:
            p = target - ee[:3, 3]
        n = np.linalg.norm(p)
        p = p / n if n > 1e-9 else np.array([0.0, 0.0, -1.0])
        cur_yaw = hand_yaw(ee[:3, :3])
        fingers = not cfg.finger_check or self.fingers_clear(
            box, points[:, :2], footprint, obstacles
        )
        branches = []
        for sign in (1.0, -1.0):
            pose = top_down_pose(box.x, box.y, z, box.theta, sign)
            branches.append((_angdiff(hand_yaw(pose[:3, :3]), cur_yaw), sign, pose))
        branches.sort(key=lambda b: b[0])
        best: GraspCandidate | None = None
        opening = self.approach_opening(box, footprint) if fixtures is not None else 0.0
        for _, _sign, pose in branches:
            clear, z_at = True, z
            if fixtures is not None:  # the hand stops on a fixture: grasp there, if deep enough
                _, lift = hand_clearance(pose, opening, fixtures, margin=cfg.fixture_margin)
                clear = z + lift <= z_top - cfg.fixture_depth
                if clear and lift > 0:
                    pose = pose.copy()
                    pose[2, 3] = z_at = z + lift
            q, ok = self._ik(pose, q0)
            d = self._manipulability(q, p) if ok else 0.0
            cand = GraspCandidate(
                box,
                K,
                index,
                s_w,
                s_o,
                z_at,
                z_top,
                hand_yaw(pose[:3, :3]),
                pose,
                q,
                ok,
                d,
                p,
                fingers,
                hand_clear=clear,
            )
            if best is None or (cand.hand_clear, cand.d) > (best.hand_clear, best.d):
                best = cand
            if ok and cand.hand_clear and cfg.yaw_policy == "closest":
                break
        assert best is not None
        return best

    # ---- robot adapters (gdil.Robot API, tolerant of small signature differences)
    def _fk(self, q: np.ndarray) -> np.ndarray:
        t = self.robot.fk(q)
        return np.asarray(getattr(t, "homogeneous", t), float)

    def _ik_options(self) -> dict[str, Any]:
        """The IK options of the config, under the names ``robot.ik`` accepts."""
        cfg = self.config
        synonyms = {
            ("damping", "lam", "lambda_"): cfg.ik_damping,
            ("max_iter", "max_iters", "max_iterations", "iterations"): cfg.ik_max_iter,
            ("tol_pos", "pos_tol", "position_tol", "tol_position"): cfg.ik_tol_pos,
            ("tol_rot", "rot_tol", "rotation_tol", "tol_rotation"): cfg.ik_tol_rot,
        }
        try:
            params = inspect.signature(self.robot.ik).parameters
        except (TypeError, ValueError):  # builtins without a signature
            return {}
        out = {}
        for names, value in synonyms.items():
            for n in names:
                if n in params:
                    out[n] = value
                    break
        return out

    def _ik(self, pose: np.ndarray, q0: np.ndarray) -> tuple[np.ndarray, bool]:
        if self._ik_kw is None:
            self._ik_kw = self._ik_options()
        try:
            res = self.robot.ik(pose, q0, **self._ik_kw)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            return q0.copy(), False
        if isinstance(res, tuple):
            q, ok = res[0], bool(res[1])
        else:
            q = res.q
            ok = bool(getattr(res, "success", getattr(res, "converged", False)))
        q = np.asarray(q, float)
        lo, hi = _attr(self.robot, "lower", None), _attr(self.robot, "upper", None)
        if ok and lo is not None and hi is not None:
            ok = bool(np.all(q >= np.asarray(lo) - 1e-9) and np.all(q <= np.asarray(hi) + 1e-9))
        return q, ok and bool(np.isfinite(q).all())

    def _manipulability(self, q: np.ndarray, p: np.ndarray) -> float:
        """D of Eq. (26) at ``q`` along ``p`` (``dme_form``, ``rcond``, torque scaling)."""
        cfg = self.config
        fn = getattr(self.robot, "manipulability", None)
        if fn is not None and self._tau_max is None:
            kind = "dynamic" if cfg.dme_form == "yoshikawa" else "chiacchio"
            try:
                d = float(fn(q, p, kind=kind, rcond=cfg.rcond))
            except TypeError:  # a robot with the plain (q, direction) signature
                d = float(fn(q, p))
        else:  # NumPy path (also used for torque-limit scaling)
            jv = np.asarray(self.robot.jacobian(q), float)[:3]
            m = np.asarray(self.robot.mass_matrix(q), float)
            d = dynamic_manipulability(
                jv, m, p, rcond=cfg.rcond, form=cfg.dme_form, tau_max=self._tau_max
            )
        return d if math.isfinite(d) and d > 0 else 0.0

    def _default_fitter(self) -> GmmFitter:
        cfg = self.config

        def fit(xy: np.ndarray, k: int):
            with warnings.catch_warnings():
                # a non-converged fit is still a valid candidate set (spec: max_iter cap)
                warnings.simplefilter("ignore", UserWarning)
                gm = GaussianMixture(
                    n_components=k,
                    tol=cfg.em_tol,
                    max_iter=cfg.em_max_iter,
                    reg_covar=cfg.em_reg_covar,
                    n_init=cfg.em_n_init,
                    init_params=cfg.em_init,
                    random_state=cfg.seed,
                ).fit(xy)
            return gm.weights_, gm.means_, gm.covariances_

        return fit

    def _default_retry_fitter(self) -> RetryFitter:
        """The extra EM restarts of ``GraspConfig.em_retries``: one k-means++ run each,
        seeded from ``SeedSequence([seed, K, attempt])`` (deterministic)."""
        cfg = self.config

        def fit(xy: np.ndarray, k: int, attempt: int):
            seed = int(np.random.SeedSequence([cfg.seed, k, attempt]).generate_state(1)[0])
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                gm = GaussianMixture(
                    n_components=k,
                    tol=cfg.em_tol,
                    max_iter=cfg.em_max_iter,
                    reg_covar=cfg.em_reg_covar,
                    n_init=1,
                    init_params=cfg.em_init,
                    random_state=seed,
                ).fit(xy)
            return gm.weights_, gm.means_, gm.covariances_

        return fit
