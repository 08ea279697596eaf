"""Configuration of the manipulability–GMM grasp detector (spec §3, §10 defaults)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from ..errors import InvalidInputError

DirectionPolicy = Literal["toward_candidate", "fixed"]
YawPolicy = Literal["closest", "best_d"]
NanPolicy = Literal["drop", "reject"]
DmeForm = Literal["yoshikawa", "chiacchio"]


@dataclass(frozen=True)
class GraspConfig:
    """Every parameter of grasp detection; defaults are spec §10.

    Box and criteria (spec §3.3–3.4):
        f_s: long-side scale factor of Eq. (13) [PAPER 1.25].
        k_max: largest number of GMM components tried [ASSUMED 8].
        l_max: gripper maximum opening L_max (m); ``None`` takes
            ``robot.gripper_max_opening`` (0.08 m for the Panda, the spec's stand-in).
        criterion1_mode: ``both_all`` (default), ``literal`` or ``filter`` (spec A5).
        criterion1_side: ``W`` (paper) or ``H``: which side Criterion 1 tests.
        overlap_eps: ε_A, intersection area (m²) above which two boxes overlap;
            0 = exact positive-area separating-axis test (spec A6).
        overlap_iou: optional IoU threshold (0 = off).
        min_fill: [ADDED] footprint-fill check joined to Criterion 1: the box also
            needs at least this fraction of its footprint covered by the object's
            points (occupancy grid of ``fill_grid`` cells). The 1-σ box of a convex,
            uniformly filled part lies inside the part (fill ≈ 1), while the single
            K = 1 box of an L/T/U part straddles empty space: a T-shape's box often
            passes W ≤ L_max although its jaws would close across the stem. With the
            check the loop goes on to K ≥ 2 for such parts. ``None`` gives the
            paper's Criterion 1 exactly. On 200 random scenes (issue-5 checks), T
            parts pass 100 % with the check and 4 % without.
        fill_all_k: apply the fill check to the boxes of every K (default True).
            With False it only decides whether one Gaussian models the part (K = 1)
            and for K ≥ 2 the paper's criteria apply unchanged; then a U-shaped part
            is mostly accepted at K = 2 with each box covering one diagonal half of
            the U (an arm plus half the base, fill ≈ 0.6–0.9): the box centre lies
            off the sub-parts or at their joint and the grasp yaw is 20–45° off
            every sub-part (200 scenes, seeds 1000–1199: U median yaw error 19°,
            2 U parts failing "centre within the chosen sub-part").
        min_fill_split: [ADDED] the fill threshold for the boxes of K ≥ 2 fits
            (``None``: ``min_fill``). At K = 1 the check only decides whether one
            Gaussian models the part, and a lenient 0.9 keeps rounded silhouettes
            and depth dropout from splitting convex parts. The 1-σ box of a
            rectangular sub-part lies well inside it (fill ≈ 1), while a K = 2 box
            of a U with wide arms that covers one arm plus half the base misses
            only the inner corner (fill 0.90–0.96): with 0.9 such boxes were
            accepted for 54 of 99 U parts, their grasp centre at the arm/base
            joint (jaw line across the joint in 42); with 0.97 the loop goes on
            to base + arm boxes (jaw line across a joint in 2 of 99; pass rates
            of every kind unchanged, also with D435-like depth noise).
        joint_trim: [ADDED] largest fraction of a box's long side W that may be
            cut to clear a small Criterion-2 overlap between two boxes of one fit
            (``None``/0 = off, the paper's strict Criterion 2). Where two sub-parts
            of a composite part meet (the corner of an L, the joints of a U), EM's
            soft assignment lets each Gaussian reach a little into its neighbour,
            so their 1-σ boxes overlap by a sliver although they model different
            sub-parts. For some parts the likelihood optimum does so at every K
            (200 scenes, seeds 1000–1199: 3 L parts ungraspable, 1 U reduced to a
            single fallback box); with ``min_fill_split`` most U parts need their
            K = 3 base + arm fit, whose arm boxes reach into the base box. The
            overlapping box end is cut back along the box's own long axis until
            the two boxes only touch (:func:`gdil.grasp.geometry.trim_joints`);
            the box keeps θ_t and H, its centre moves away from the joint, W only
            shrinks (Criterion 1 still holds), and Criterion 2 is then met exactly
            (spec §3.4's positive-area test, ε_A = 0, on the returned boxes). An
            overlap that needs a longer cut is a real one (the loop goes on to
            K + 1). On the 200 scenes: trimmed fits for 46 L, 88 U, 3 bar and 2 T
            parts; cut median / max 2 % / 9 % of W (L), 4 % / 17 % (U), ≤ 4 %
            (bars, T). 0.2 leaves headroom (0.1 loses one U to the K = 2 fallback).
            ``KStep.trimmed`` / ``raw_boxes`` record it.
        use_criteria: False gives the "no GMM criteria" ablation (issue 6): one
            box from the principal axis of the whole object (K = 1, Eqs. 14–15),
            accepted whatever its size; the closing width stays min(H, L_max).
        finger_check: [ADDED] reject a candidate when object points lie where a
            finger comes down: two finger_width × finger_thickness pads beside
            the box along its short axis, at the pre-shape opening (a T-shape's
            cross bar grasped at its centre puts a finger on the stem).
            Candidates with clear fingers are preferred; if none is clear the
            best blocked one is kept (noted).
        preshape_margin: the approach opening is the part's width plus this
            margin, capped at L_max, instead of fully open: open fingers reach
            neighbouring objects. The width is the larger of the box's estimate
            (1-σ side H × √12/(2 f_s), spec §3.3) and the object's whole extent
            across the jaw line at the grasp
            (:meth:`GraspDetector.jaw_extent`), so that the fingers come down
            outside the object even when its box is thinner than the object.
        grasp_depth: ``"offset"`` (spec §3.6: z_top − grasp_depth_offset) or
            ``"mid"`` (halfway down the part, at least grasp_depth_offset and at
            most max_grasp_depth below the top: spheres hold at their equator).
        center_on_object: [ADDED] Criterion 1 also requires every box centre (the
            grasp point) to lie on the object (occupied cell of the fill grid); a
            GMM component of a U-shaped part can be centred in the empty corner.
        fill_grid: cell size (m) of the occupancy grid used by these checks.
        fixture_margin, fixture_depth: [ADDED] the hand clearance against fixtures
            (``fixtures`` of :meth:`GraspDetector.detect`, issue 24;
            :mod:`gdil.grasp.clearance`): the hand's parts are grown by
            ``fixture_margin`` (m); a grasp whose hand would stop on a fixture
            above the grasp height is raised to where it stops, and kept when its
            TCP is still at least ``fixture_depth`` below the top (the 18 mm pads
            then hold at least 12 mm of the object), else its hand is blocked.

    EM (spec §3.2, ASSUMED): em_tol 1e-4 (mean log-likelihood change per point),
        em_max_iter 200, em_reg_covar 1e-6 m², em_n_init 3 with k-means++ and the
        fixed ``seed``.
        em_retries: [ADDED, default 0 = off] when the best of the em_n_init fits of
            some K ≥ 2 does not end the loop, up to this many further single
            k-means++ EM runs, seeded from ``SeedSequence([seed, K, attempt])``,
            are tried in order and the first one meeting the criteria is taken
            (deterministic). The K = 3 fits of the L parts that overlapped at
            the corner have non-overlapping alternatives within 0.1 % of the best
            log-likelihood, so retries alone also fix those L parts, but not the
            U parts whose K = 3 optimum is unique (all restarts converge to the
            same slightly overlapping fit: U 95/99 with 4 retries and no
            ``joint_trim``). With ``joint_trim`` the pass rates on the 200 scenes
            are the same with or without retries, while retries also run at K
            values that fail for structural reasons (K = 2 of a U) and made the
            slowest object take ~0.3 s instead of ~0.04 s; without trimming they
            once took a poor local optimum of a bar (yaw 10.6° off). Hence off.

    Near-square footprints and hollow outlines:
        square_ratio: [ADDED] when λ_max/λ_min of the K = 1 footprint covariance is
            at most this, θ_t is taken from the footprint's minimum-area rectangle
            (:func:`gdil.grasp.footprint.min_area_rectangle`) instead of the major
            eigenvector, which is ill-defined for near-square parts (on cubes with
            sides 40–44 mm the eigenvector's yaw was 9–27° off the faces, median).
            A rectangle whose sides differ by 22 % has λ_max/λ_min = 1.5; for such
            and longer rectangles both give the same axis. ``None`` = the paper's
            eigenvector always.
        fill_holes: [ADDED] close the holes of the planar footprint before the K
            loop (:func:`gdil.grasp.footprint.fill_holes`): a thin-walled open
            carton shows only its rim (its floor goes with the table), which
            the K loop would split into wall-thin boxes; the outline is what a
            top-down grasp straddles. Open shapes (L, T, U) are unchanged.

    Point preparation (spec §2.2):
        plane_grid: cell size (m) of the table-plane occupancy grid the projected
            points are reduced to (one averaged point per cell), so that side walls
            seen obliquely do not bias the planar density; ``None`` keeps every point.
        max_points: cap on the planar points (evenly strided subsample).
        min_points: fewer finite points than this → ``ungraspable``.
        min_extent: if the planar spread along the minor axis (√λ_min of the
            sample covariance) is below this (m) the points are collinear → ``ungraspable``.
        nan_policy: ``drop`` non-finite points (noted), or ``reject`` the object.
        workspace: ``(x_min, x_max, y_min, y_max)`` in the base frame; an object
            whose planar centroid lies outside is ``ungraspable``; ``None`` disables.
            Default: the 0.9 m × 0.6 m table of :mod:`gdil.scene`.

    Grasp pose and depth (spec §3.5–3.6):
        table_z: table-top height z_table in the base frame (m); ``None`` (default)
            takes the height passed to :meth:`GraspDetector.detect` (``table_z=``,
            which :func:`gdil.sim.camera.detect_from_camera` fills with the
            perception's estimate), else 0. An explicit value wins.
        grasp_depth_offset: Δz_grasp below the top surface [ASSUMED 0.01 m].
        min_finger_clearance: the TCP stays at least this far above the table (m).
        pre_grasp_height: approach offset above the grasp [ASSUMED 0.10 m].
        yaw_policy: ``closest`` (the hand yaw branch closest to the current one,
            the other branch only if IK fails) or ``best_d`` (solve both, keep the larger D).

    Scoring (spec §3.5):
        direction_policy: ``toward_candidate`` (p_ee = unit vector from the current EE
            to the grasp point, −z_B if zero) or ``fixed`` (``fixed_direction``).
        dme_form: ``yoshikawa`` (paper: Yoshikawa's dynamic manipulability, Eq. 26;
            ``Robot.manipulability(kind="dynamic")``) or ``chiacchio`` (exact form for
            redundant arms, ≥ D).
        rcond: relative SVD cutoff of the pseudo-inverse.
        torque_scaling: weight torques by their limits, M → diag(τ_max)⁻¹ M (off,
            faithful to the paper); uses ``robot.effort_limits``.
        com_tiebreak: [ADDED] relative D tolerance t of a tie-break toward the
            object's centre of mass (``None``/0 = the paper's argmax D). Among the
            candidates (with fingers clear) whose D ≥ (1 − t)·D_max, the one whose
            box centre is nearest the planar centroid of the object's silhouette
            (the centre of mass of a uniform part) is g_opt. A composite or split
            part held far from its centre of mass pivots about the jaw axis and
            slips (issue 6). Default 0.05: the D of one box already varies by up
            to ~3 % (p90) between the two equivalent hand-yaw branches, so D
            values 5 % apart do not rank grasps meaningfully. On the 200 scenes
            (seeds 1000–1199) the median lever of gravity about the jaw axis
            drops from 10.1 to 0.8 mm for U parts (the base box is taken instead
            of an arm), 23.3 → 22.2 mm (L), 28.6 → 27.3 mm (T), 38.9 → 34.8 mm
            (bars); the chosen D is at most 6 % below D_max (median 0, U 2 %).
        com_metric: ``moment_arm`` (default: |(c − p)·v_max|, the distance from
            the centroid c to the jaw closing line through the box centre p, i.e.
            the lever of gravity about the jaw axis, which only the pads'
            torsional friction resists) or ``euclidean`` (‖c − p‖).
        too_wide: [ADDED] when no candidate leaves both fingers clear and, at
            every candidate, the part reaches across the jaw line further than
            this (m; twice :meth:`GraspDetector.jaw_extent`: a book lying flat, a
            tray), the object is ``ungraspable``: the fingers would come down on
            it and close on nothing. Default 0.10: L_max (8 cm) plus 2 cm for the
            side faces a camera sees in perspective and the noise at edges.
            None keeps the best blocked candidate, as for a finger blocked by a
            neighbour.
        com_slide: [ADDED, off] move the grasp point of g_opt along its box's
            long axis toward the object's centroid, keeping the finger pads over
            the box (shift ≤ W/2 − finger_width/2), re-solving IK and D there
            (:meth:`GraspDetector.slide_to_centroid`); ``Grasp.box`` stays the
            GMM box, ``Grasp.x, y, pose, q, d`` are those of the moved point. The
            paper grasps at the box centre; W ≤ L_max only bounds the box, so the
            jaw line may sit anywhere along it.
        ik_damping, ik_max_iter, ik_tol_pos, ik_tol_rot: DLS IK (spec A13).
        singulate: [ADDED, on] an object no grasp box fits whole (a clump the
            segmentation could not split) is not given up: its part on top is
            detected instead, the rest of the clump an obstacle for the fingers
            (:mod:`gdil.grasp.singulation`); the loop picks it and looks again.
            Objects that are graspable are detected exactly as without it.
        singulation_layer: the first peeling depth below a clump's top (m).
    """

    # box and criteria
    f_s: float = 1.25
    k_max: int = 8
    l_max: float | None = None
    criterion1_mode: str = "both_all"
    criterion1_side: str = "W"
    overlap_eps: float = 0.0
    overlap_iou: float = 0.0
    min_fill: float | None = 0.9
    fill_all_k: bool = True
    min_fill_split: float | None = 0.97
    joint_trim: float | None = 0.2
    center_on_object: bool = True
    use_criteria: bool = True
    finger_check: bool = True
    finger_width: float = 0.02
    finger_thickness: float = 0.012
    preshape_margin: float = 0.025
    grasp_depth: str = "offset"
    max_grasp_depth: float = 0.03
    fixture_depth: float = 0.003
    fixture_margin: float = 0.005
    fill_grid: float = 0.004
    square_ratio: float | None = 1.5
    fill_holes: bool = True
    # EM
    em_tol: float = 1e-4
    em_max_iter: int = 200
    em_reg_covar: float = 1e-6
    em_n_init: int = 3
    em_init: str = "k-means++"
    em_retries: int = 0
    seed: int = 0
    # points
    plane_grid: float | None = 0.002
    max_points: int = 5000
    min_points: int = 10
    min_extent: float = 1e-3
    nan_policy: str = "drop"
    workspace: tuple[float, float, float, float] | None = (0.1, 1.0, -0.3, 0.3)
    # pose and depth
    table_z: float | None = None
    grasp_depth_offset: float = 0.01
    min_finger_clearance: float = 0.01
    pre_grasp_height: float = 0.10
    yaw_policy: str = "closest"
    # scoring
    direction_policy: str = "toward_candidate"
    fixed_direction: tuple[float, float, float] = (0.0, 0.0, -1.0)
    dme_form: str = "yoshikawa"
    com_tiebreak: float | None = 0.05
    com_metric: str = "moment_arm"
    too_wide: float | None = 0.10
    com_slide: bool = False
    rcond: float = 1e-6
    torque_scaling: bool = False
    ik_damping: float = 0.05
    ik_max_iter: int = 300
    ik_tol_pos: float = 1e-4
    ik_tol_rot: float = 1e-3
    # clutter
    singulate: bool = True
    singulation_layer: float = 0.015

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise :class:`gdil.errors.InvalidInputError` on an out-of-domain field."""
        choices = {
            "criterion1_mode": ("both_all", "literal", "filter"),
            "criterion1_side": ("W", "H"),
            "nan_policy": ("drop", "reject"),
            "yaw_policy": ("closest", "best_d"),
            "direction_policy": ("toward_candidate", "fixed"),
            "dme_form": ("yoshikawa", "chiacchio"),
            "grasp_depth": ("offset", "mid"),
            "com_metric": ("moment_arm", "euclidean"),
        }
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise InvalidInputError(
                    f"GraspConfig.{name}: must be one of {allowed}, got {getattr(self, name)!r}"
                )
        positive = ("f_s", "em_tol", "rcond", "ik_damping", "singulation_layer")
        for name in positive:
            if not getattr(self, name) > 0:
                raise InvalidInputError(f"GraspConfig.{name}: must be > 0")
        nonneg = (
            "overlap_eps",
            "overlap_iou",
            "em_reg_covar",
            "min_extent",
            "grasp_depth_offset",
            "min_finger_clearance",
            "pre_grasp_height",
            "finger_width",
            "finger_thickness",
            "preshape_margin",
            "max_grasp_depth",
            "fixture_depth",
            "fixture_margin",
        )
        for name in nonneg:
            if not getattr(self, name) >= 0:
                raise InvalidInputError(f"GraspConfig.{name}: must be >= 0")
        for name in ("k_max", "em_max_iter", "em_n_init", "max_points", "ik_max_iter"):
            if int(getattr(self, name)) < 1:
                raise InvalidInputError(f"GraspConfig.{name}: must be >= 1")
        if self.l_max is not None and not self.l_max > 0:
            raise InvalidInputError("GraspConfig.l_max: must be > 0 (or None)")
        if self.joint_trim is not None and not 0.0 <= self.joint_trim < 1.0:
            raise InvalidInputError("GraspConfig.joint_trim: must be in [0, 1) (or None)")
        if self.com_tiebreak is not None and not 0.0 <= self.com_tiebreak < 1.0:
            raise InvalidInputError("GraspConfig.com_tiebreak: must be in [0, 1) (or None)")
        if int(self.em_retries) < 0:
            raise InvalidInputError("GraspConfig.em_retries: must be >= 0")
        for name in ("min_fill", "min_fill_split"):
            v = getattr(self, name)
            if v is not None and not 0.0 <= v <= 1.0:
                raise InvalidInputError(f"GraspConfig.{name}: must be in [0, 1] (or None)")
        if self.too_wide is not None and not self.too_wide > 0:
            raise InvalidInputError("GraspConfig.too_wide: must be > 0 (or None)")
        if self.square_ratio is not None and not self.square_ratio >= 1.0:
            raise InvalidInputError("GraspConfig.square_ratio: must be >= 1 (or None)")
        if self.table_z is not None and not math.isfinite(self.table_z):
            raise InvalidInputError("GraspConfig.table_z: must be finite (or None)")
        if not self.fill_grid > 0:
            raise InvalidInputError("GraspConfig.fill_grid: must be > 0")
        if self.plane_grid is not None and not self.plane_grid > 0:
            raise InvalidInputError("GraspConfig.plane_grid: must be > 0 (or None)")
