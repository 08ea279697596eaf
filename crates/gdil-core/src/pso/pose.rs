//! Stage-2 waypoint pose optimiser (spec §4.8, Eqs. 51–54; A23–A28).
//!
//! For a target pose `T* = (R*, p*)` and an acceleration direction `p_ee`,
//! each waypoint solves
//!
//! ```text
//! θ* = argmin F(θ),  F = w₁·F̄₁ + w₂·F̄₂                               (52a)
//! F₁ = [p_eeᵀ (M J_v⁺)ᵀ (M J_v⁺) p_ee]^(−1/2) = D                     (52b)
//! F₂ = [Σ_ξ (p_ξ − p*_ξ)² + w_rot·Σ_kj (r_kj − r*_kj)²]^(1/2)           (52c)
//! F̄₁ = (F₁,max − F₁)/(F₁,max − F₁,min)                                (53)
//! F̄₂ = (F₂ − F₂,min)/(F₂,max − F₂,min)   (sign corrected, A24)         (54)
//! ```
//!
//! over the box `[θ_min, θ_max] ∩ [θ_prev − Δ, θ_prev + Δ]` (Δ = 0.3 rad),
//! with the A-PSO of [`crate::pso`] and particle 0 = `θ_prev`.
//!
//! Every RESOLVED/ASSUMED choice is a field of [`PoseConfig`]:
//! normalisation ([`Normalisation`]: running per-waypoint bounds with
//! re-scoring (A25, default) or fixed Monte-Carlo bounds), the printed sign
//! of Eq. 54 (`paper_literal_norm`), the rotation weight (A26), the pose
//! guard ([`PoseGuard`], spec item 7) and the final local refinement.
//!
//! **Accuracy and the defaults.** With w₁ = w₂ = 0.5 and min–max
//! normalisation the paper's objective trades pose accuracy for
//! manipulability (spec item 7): a millimetre of F₂ is worth very little
//! against the normalised D range. On the Panda the paper-literal
//! optimiser's gbest lies a median ~16 cm from random reachable targets
//! (0 % within 1 mm / 0.01 rad). The defaults therefore add documented
//! deviations, all switchable off for the paper-literal behaviour
//! ([`PoseConfig::paper_literal`]):
//! - [`PoseGuard::Constraint`] with ε_pose = [`PoseGuard::DEFAULT_EPS`]
//!   (5 cm; the spec suggests 5 mm "if enabled", which keeps the swarm too
//!   close to the warm start to gain manipulability): during the search a
//!   particle with F₂ > ε_pose ranks below every particle within ε_pose
//!   (Deb's feasibility rule), so the swarm maximises D among near-accurate
//!   poses;
//! - `project_warm_start`: the warm start projected onto the target is a
//!   second seed particle, so a feasible particle exists from iteration 0;
//! - `refine_steps` Levenberg–Marquardt steps from gbest (active set at the
//!   box bounds, 0.2 rad trust region), and `refine_fallback`: when gbest
//!   cannot be refined to the `converged` tolerances, the lowest-F₂ particle
//!   and the projected warm start are refined too and the best is kept;
//! - `null_space_steps` ascent steps on F₁ in the null space of the Jacobian
//!   (kept only while accurate and improving; default 3, see `gdil.pso`:
//!   longer climbs drift whole paths out of reach of the search box);
//! - `posture_weight` (default [`PoseConfig::DEFAULT_POSTURE_WEIGHT`]): F₁ is
//!   scored as `D·exp(−w_post·Σᵢ((θᵢ − θ_rest,ᵢ)/(θ_max,ᵢ − θ_min,ᵢ))²)`, so
//!   along a path the swarm and the null-space ascent do not slide the arm
//!   along its self-motion manifold toward the joint limits just for a
//!   slightly larger D (seen on the Panda: joint 1 drifting 0.24 rad per
//!   waypoint while the hand stands still, until the transport to the
//!   basket hit joint 1's limit). The reported manipulability is always D.
//!
//! Measured on the Panda (200 random reachable targets, q_prev within
//! 0.15 rad): 100 % within 1 mm / 0.01 rad (also over further seeds), mean
//! D ≈ 9 % above DLS IK per waypoint (2 % without the null-space steps), and
//! about twice DLS along a path, where the warm start lets D accumulate
//! (see `tests/test_pso.py`).

use nalgebra::{DMatrix, Isometry3, Matrix3, Matrix6, Vector3, Vector6};

use super::{Problem, PsoConfig, optimize};
use crate::error::{GdilError, Result};
use crate::ik::log_rotation;
use crate::interrupt::Interrupt;
use crate::kinematics::Chain;
use crate::manipulability::{self, Kind};

/// An end-effector pose as rotation matrix + position (base frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
}

impl Pose {
    /// From an isometry.
    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        Pose {
            rotation: iso.rotation.to_rotation_matrix().into_inner(),
            translation: iso.translation.vector,
        }
    }
}

/// What the optimiser needs from a robot model: joint limits, the pose with
/// the manipulability (the hot path), and the pose with the 6×n Jacobian
/// (refinement). Implemented by [`crate::kinematics::Chain`].
pub trait ArmModel: Sync {
    /// Number of joints n.
    fn dof(&self) -> usize;
    /// Lower joint limits (n).
    fn lower(&self) -> &[f64];
    /// Upper joint limits (n).
    fn upper(&self) -> &[f64];
    /// End-effector pose and the manipulability of `kind` along the unit
    /// direction `p` (D of spec Eq. 26 for [`Kind::Dynamic`]). `q` has
    /// `dof()` finite entries (checked by the caller).
    fn pose_and_manipulability(
        &self,
        q: &[f64],
        p: &Vector3<f64>,
        kind: Kind,
        rcond: f64,
    ) -> Result<(Pose, f64)>;
    /// End-effector pose and the 6×n Jacobian (linear rows first, world-aligned).
    fn pose_and_jacobian(&self, q: &[f64]) -> Result<(Pose, DMatrix<f64>)>;
    /// End-effector pose alone (forward kinematics, Eq. 51).
    fn pose(&self, q: &[f64]) -> Result<Pose> {
        self.pose_and_jacobian(q).map(|(p, _)| p)
    }
}

impl ArmModel for Chain {
    fn dof(&self) -> usize {
        Chain::dof(self)
    }
    fn lower(&self) -> &[f64] {
        Chain::lower(self)
    }
    fn upper(&self) -> &[f64] {
        Chain::upper(self)
    }
    fn pose_and_manipulability(
        &self,
        q: &[f64],
        p: &Vector3<f64>,
        kind: Kind,
        rcond: f64,
    ) -> Result<(Pose, f64)> {
        if let Ok(q7) = <&[f64; 7]>::try_from(q)
            && Chain::dof(self) == 7
        {
            // Zero-allocation path of the 7-DoF arm.
            let s = self.evaluate_fixed_unchecked(q7);
            let jv = s.jacobian.fixed_rows::<3>(0);
            let d = match kind {
                Kind::Dynamic => manipulability::dynamic_unchecked(&jv, &s.mass, p, rcond)?,
                Kind::Chiacchio => manipulability::chiacchio_unchecked(&jv, &s.mass, p, rcond)?,
                Kind::Yoshikawa => manipulability::yoshikawa_unchecked(&jv, rcond),
            };
            let pose = Pose {
                rotation: s.rotation,
                translation: s.translation,
            };
            return Ok((pose, d));
        }
        let s = self.evaluate(q)?;
        let d = manipulability::of_state(&s.jacobian, &s.mass, Some(p), kind, rcond)?;
        Ok((Pose::from_isometry(&s.pose), d))
    }
    fn pose(&self, q: &[f64]) -> Result<Pose> {
        let (r, t) = self.fk_parts(q)?;
        Ok(Pose {
            rotation: r,
            translation: t,
        })
    }
    fn pose_and_jacobian(&self, q: &[f64]) -> Result<(Pose, DMatrix<f64>)> {
        let (r, t) = self.fk_parts(q)?;
        Ok((
            Pose {
                rotation: r,
                translation: t,
            },
            self.jacobian(q)?,
        ))
    }
}

/// How F₁ and F₂ are normalised (spec §4.8 item 4, A25).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Normalisation {
    /// Running per-waypoint minima/maxima over every evaluated particle, with
    /// the stored bests re-scored under the current bounds (default).
    #[default]
    Running,
    /// Fixed bounds: F₁,min = F₂,min = 0, maxima from `samples` uniform
    /// Monte-Carlo configurations of the search box (seeded).
    Fixed { samples: usize },
}

/// Pose-accuracy guard (spec §4.8 item 7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PoseGuard {
    /// No guard: the objective of Eq. 52 alone (paper-literal).
    Off,
    /// Spec item 7 as written: if the final gbest has F₂ > `eps`, return the
    /// lowest-F₂ particle evaluated instead.
    Fallback { eps: f64 },
    /// Feasibility rule during the search: particles with F₂ ≤ `eps` rank
    /// first, by F; the others rank after them by F₂ alone (default,
    /// ε_pose = [`PoseGuard::DEFAULT_EPS`]).
    Constraint { eps: f64 },
}

impl Default for PoseGuard {
    fn default() -> Self {
        PoseGuard::Constraint {
            eps: Self::DEFAULT_EPS,
        }
    }
}

impl PoseGuard {
    /// The ε_pose of spec §10 ("5 mm if enabled").
    pub const SPEC_EPS: f64 = 5e-3;
    /// The default ε_pose of this crate (5 cm; see the module docs).
    pub const DEFAULT_EPS: f64 = 5e-2;

    fn constraint_eps(&self) -> Option<f64> {
        match *self {
            PoseGuard::Constraint { eps } => Some(eps),
            _ => None,
        }
    }
}

/// Configuration of the waypoint optimiser. Defaults: spec §10 plus the
/// accuracy guard and refinement described in the module docs.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseConfig {
    /// A-PSO parameters (80 particles, ω 0.3 → 0.1, c₁ = c₂ = 1.5, δ = 1e-3, …).
    pub pso: PsoConfig,
    /// w_F1 (PAPER 0.5).
    pub w_manipulability: f64,
    /// w_F2 (PAPER 0.5).
    pub w_pose: f64,
    /// Weight of the rotation-entry sum inside F₂ (A26; default 1).
    pub rotation_weight: f64,
    /// Normalisation bounds (A25).
    pub normalisation: Normalisation,
    /// Use Eq. 54 as printed ((F₂,max − F₂)/range: maximises the error; ablation only).
    pub paper_literal_norm: bool,
    /// Local search half-width Δ (rad, ASSUMED 0.3).
    pub search_halfwidth: f64,
    /// Relative SVD cutoff of the pseudo-inverse in D (1e-6).
    pub rcond: f64,
    /// Manipulability measure used as F₁ (spec §3.5 `dme_form`; default the
    /// paper's D, Chiacchio's exact radius or Yoshikawa's index as options).
    pub manipulability: Kind,
    /// Pose-accuracy guard.
    pub guard: PoseGuard,
    /// With the constraint guard, compute D only for particles within ε_pose
    /// (FK first): an infeasible particle's score does not use D, so the F₁
    /// bounds then run over the feasible particles only. Saves the Jacobian,
    /// CRBA and D of most of the swarm, but the tighter F₁ range keeps the
    /// swarm improving longer (more iterations on the Panda), so it is off
    /// by default (A25 bounds over every particle).
    pub lazy_manipulability: bool,
    /// Damped-least-squares refinement steps after the swarm (0 = off).
    pub refine_steps: usize,
    /// If refining gbest misses the `converged` tolerances, also refine the
    /// lowest-F₂ particle and the projected warm start and keep the best.
    pub refine_fallback: bool,
    /// After the refinement, this many null-space ascent steps on F₁: a step
    /// along the projection of ∇F₁ (forward differences) onto the null space
    /// of the 6×n Jacobian, followed by a refinement back onto the target;
    /// kept only when still within the `converged` tolerances and F₁
    /// increased (0 = off).
    pub null_space_steps: usize,
    /// Largest joint change of one null-space step (rad).
    pub null_space_step: f64,
    /// w_post of the posture factor on F₁ (module docs; 0 = the paper's D).
    pub posture_weight: f64,
    /// θ_rest of the posture factor (n values); `None` = the middle of the
    /// joint range.
    pub posture: Option<Vec<f64>>,
    /// Initial damping λ of the (Levenberg–Marquardt) refinement steps.
    pub refine_damping: f64,
    /// Refinement stops below this position error (m) …
    pub refine_position_tol: f64,
    /// … and this orientation error (rad).
    pub refine_orientation_tol: f64,
    /// `converged` requires a position error below this (m, 1 mm).
    pub position_tol: f64,
    /// `converged` requires an orientation error below this (rad, 0.01).
    pub orientation_tol: f64,
    /// Add the warm start projected onto the target by `refine_steps` DLS
    /// steps as a second seed particle (gives the guard a feasible particle
    /// from iteration 0).
    pub project_warm_start: bool,
    /// In a path, waypoint k uses seed `pso.seed + k` (else the same seed everywhere).
    pub seed_per_waypoint: bool,
    /// In a path, a waypoint whose target moved less than this (m) …
    pub hold_position: f64,
    /// … and this (rad) from the previous waypoint's target, after a
    /// converged waypoint, is solved by the refinement and the null-space
    /// ascent from the previous configuration alone (no swarm; 0 = always
    /// the swarm). With the defaults (1 cm, 0.1 rad) the swarm runs on about
    /// 40 % of a pick-and-place plan's waypoints, where the hand moves fast;
    /// the DMP's slow starts and settling tails are held. Measured on six
    /// seeded trials: CT −25 %, mean D 0.346 → 0.345, none unconverged.
    pub hold_orientation: f64,
    /// A path stops after its first unconverged waypoint (the result is then
    /// shorter than the path): for callers that retry with other settings.
    pub stop_at_unconverged: bool,
    /// How each waypoint's search box is sized ([`SearchBox`]; default the
    /// paper's fixed ±`search_halfwidth` box).
    pub search_box: SearchBox,
    /// w₃ of the continuity term F̄₃ (0 = the paper's F): F₃ = ‖(θ − θ_pred) ⊘ h‖
    /// is the distance from the constant-velocity extrapolation θ_pred of the
    /// two previous waypoints, per joint in units of the box half-width h,
    /// min–max normalised like F₁ and F₂ (running bounds, Eqs. 53–54).
    pub continuity_weight: f64,
    /// Distance (rad) every waypoint keeps from the joint position limits
    /// (0 = the limits themselves, the paper's box). A time-parameterised
    /// curve through waypoints that sit exactly on a limit overshoots it
    /// between them; a real arm refuses that.
    pub limit_margin: f64,
    /// β of the extrapolation θ_pred = θ_{k−1} + β·(θ_{k−1} − θ_{k−2})·Δt_k/Δt_{k−1}
    /// (1 = constant velocity; below 1 the joint velocity decays unless the
    /// target or F keeps it up, which damps slow self-motion swings).
    pub extrapolation_damping: f64,
    /// Joint velocity limits (n, rad/s) for [`SearchBox::Dynamic`].
    pub velocity_limits: Option<Vec<f64>>,
    /// Joint acceleration limits (n, rad/s²) for [`SearchBox::Dynamic`].
    pub acceleration_limits: Option<Vec<f64>>,
}

/// How the per-waypoint search box of the swarm is sized.
///
/// The paper's box `θ_prev ± Δ` (Δ = 0.3 rad) lets every waypoint's swarm
/// pick a point of the self-motion manifold on its own: at 0.1–0.2 s
/// between waypoints that is up to 3 rad/s of joint zigzag. The dynamic box
/// bounds the change of joint velocity instead.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum SearchBox {
    /// `[θ_min, θ_max] ∩ [θ_prev − Δ, θ_prev + Δ]` (the paper's per-waypoint form).
    #[default]
    Fixed,
    /// Centred on θ_pred = θ_{k−1} + (θ_{k−1} − θ_{k−2})·Δt_k/Δt_{k−1} (the
    /// constant-velocity extrapolation; the arm starts at rest), half-width
    /// `h_j = clamp(margin·a_max,j·Δt_k², min_halfwidth, Δ)`, intersected
    /// with `θ_prev ± v_max,j·Δt_k` and the joint limits; the refinement,
    /// the held waypoints and the null-space ascent stay in it. The second
    /// difference of the path is then at most about `margin·a_max·Δt²`, i.e.
    /// the joint acceleration at most ~`margin·a_max` at the planned timing.
    /// A waypoint left unconverged in it is re-solved in the fixed box.
    /// Needs the waypoint times and [`PoseConfig::acceleration_limits`]
    /// (velocity limits optional); without times the fixed box is used.
    Dynamic {
        margin: f64,
        min_halfwidth: f64,
        centre: BoxCentre,
    },
}

/// Where the dynamic box is centred.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BoxCentre {
    /// The constant-velocity extrapolation θ_pred (the box bounds the change
    /// of joint velocity; self-motion keeps its momentum; default).
    #[default]
    Extrapolation,
    /// The damped-least-squares continuation θ_dls: the refinement of
    /// θ_prev onto the target (the box bounds the self-motion per waypoint
    /// to h, so the path is the DLS path plus a bounded drift along the
    /// self-motion manifold). F₃'s reference is θ_dls plus the previous
    /// waypoint's self-motion (θ_{k−1} − θ_dls,k−1), scaled by Δt_k/Δt_{k−1}:
    /// a steady drift. Smoother, but on recorded task plans it kept only
    /// ~5 % of the D gain.
    Projection,
}

impl SearchBox {
    /// Default margin on a_max·Δt² of the dynamic box.
    pub const DEFAULT_MARGIN: f64 = 0.5;
    /// Default smallest half-width of the dynamic box (rad).
    pub const DEFAULT_MIN_HALFWIDTH: f64 = 0.01;
    /// The dynamic box with the default margin and floor.
    pub fn dynamic() -> Self {
        SearchBox::Dynamic {
            margin: Self::DEFAULT_MARGIN,
            min_halfwidth: Self::DEFAULT_MIN_HALFWIDTH,
            centre: BoxCentre::default(),
        }
    }
}

impl Default for PoseConfig {
    fn default() -> Self {
        PoseConfig {
            pso: PsoConfig::default(),
            w_manipulability: 0.5,
            w_pose: 0.5,
            rotation_weight: 1.0,
            normalisation: Normalisation::Running,
            paper_literal_norm: false,
            search_halfwidth: 0.3,
            rcond: 1e-6,
            manipulability: Kind::Dynamic,
            guard: PoseGuard::default(),
            lazy_manipulability: false,
            refine_steps: 30,
            refine_fallback: true,
            null_space_steps: 3,
            null_space_step: 0.05,
            posture_weight: Self::DEFAULT_POSTURE_WEIGHT,
            posture: None,
            refine_damping: 0.05,
            refine_position_tol: 1e-7,
            refine_orientation_tol: 1e-7,
            position_tol: 1e-3,
            orientation_tol: 1e-2,
            project_warm_start: true,
            seed_per_waypoint: true,
            stop_at_unconverged: false,
            hold_position: 1e-2,
            hold_orientation: 0.1,
            search_box: SearchBox::Fixed,
            continuity_weight: 0.0,
            limit_margin: 0.0,
            extrapolation_damping: 1.0,
            velocity_limits: None,
            acceleration_limits: None,
        }
    }
}

impl PoseConfig {
    /// Default w_post of the posture factor (module docs).
    pub const DEFAULT_POSTURE_WEIGHT: f64 = 1.0;

    /// The spec's behaviour without this crate's accuracy additions: no
    /// guard, no refinement (normalisation and sign as in §4.8, corrected).
    pub fn paper_literal() -> Self {
        PoseConfig {
            guard: PoseGuard::Off,
            refine_steps: 0,
            refine_fallback: false,
            null_space_steps: 0,
            posture_weight: 0.0,
            hold_position: 0.0,
            hold_orientation: 0.0,
            project_warm_start: false,
            ..PoseConfig::default()
        }
    }

    /// Check every parameter's domain.
    pub fn validate(&self) -> Result<()> {
        self.pso.validate()?;
        let nonneg = |arg: &'static str, v: f64| -> Result<()> {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(GdilError::invalid(
                    arg,
                    format!("must be finite and ≥ 0, got {v}"),
                ))
            }
        };
        nonneg("w_manipulability", self.w_manipulability)?;
        nonneg("w_pose", self.w_pose)?;
        nonneg("rotation_weight", self.rotation_weight)?;
        nonneg("rcond", self.rcond)?;
        nonneg("refine_damping", self.refine_damping)?;
        nonneg("null_space_step", self.null_space_step)?;
        nonneg("posture_weight", self.posture_weight)?;
        nonneg("hold_position", self.hold_position)?;
        nonneg("hold_orientation", self.hold_orientation)?;
        nonneg("continuity_weight", self.continuity_weight)?;
        nonneg("limit_margin", self.limit_margin)?;
        if !(0.0..=1.0).contains(&self.extrapolation_damping) {
            return Err(GdilError::invalid(
                "extrapolation_damping",
                format!("must be in [0, 1], got {}", self.extrapolation_damping),
            ));
        }
        if let SearchBox::Dynamic {
            margin,
            min_halfwidth,
            ..
        } = self.search_box
        {
            if !(margin.is_finite() && margin > 0.0) {
                return Err(GdilError::invalid(
                    "search_box_margin",
                    format!("must be finite and > 0, got {margin}"),
                ));
            }
            if !(min_halfwidth.is_finite() && min_halfwidth > 0.0) {
                return Err(GdilError::invalid(
                    "search_box_min_halfwidth",
                    format!("must be finite and > 0, got {min_halfwidth}"),
                ));
            }
        }
        for (arg, lim) in [
            ("velocity_limits", &self.velocity_limits),
            ("acceleration_limits", &self.acceleration_limits),
        ] {
            if let Some(l) = lim
                && l.iter().any(|v| !(v.is_finite() && *v > 0.0))
            {
                return Err(GdilError::invalid(
                    arg,
                    "every entry must be finite and > 0",
                ));
            }
        }
        if let Some(p) = &self.posture {
            crate::check::finite("posture", p)?;
        }
        nonneg("refine_position_tol", self.refine_position_tol)?;
        nonneg("refine_orientation_tol", self.refine_orientation_tol)?;
        nonneg("position_tol", self.position_tol)?;
        nonneg("orientation_tol", self.orientation_tol)?;
        if !(self.search_halfwidth.is_finite() && self.search_halfwidth > 0.0) {
            return Err(GdilError::invalid(
                "search_halfwidth",
                format!("must be finite and > 0, got {}", self.search_halfwidth),
            ));
        }
        match self.guard {
            PoseGuard::Fallback { eps } | PoseGuard::Constraint { eps } => {
                nonneg("pose_guard", eps)?
            }
            _ => {}
        }
        if let Normalisation::Fixed { samples } = self.normalisation
            && samples == 0
        {
            return Err(GdilError::invalid(
                "normalisation",
                "fixed bounds need at least one Monte-Carlo sample",
            ));
        }
        Ok(())
    }
}

/// Result of one waypoint.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseSolution {
    /// Joint configuration (n).
    pub q: Vec<f64>,
    /// F₁ = D at `q` (Eq. 26).
    pub manipulability: f64,
    /// F₂ at `q` (Eq. 52c, with the configured rotation weight).
    pub pose_error: f64,
    /// ‖p − p*‖ (m).
    pub position_error: f64,
    /// Angle of R*ᵀR (rad).
    pub orientation_error: f64,
    /// A-PSO update iterations.
    pub iterations: usize,
    /// Objective evaluations (swarm + refinement).
    pub evaluations: usize,
    /// Stopped by the stall criterion (δ over N_stall iterations).
    pub stalled: bool,
    /// Position and orientation errors below the `converged` tolerances.
    pub converged: bool,
}

/// Raw evaluation of one configuration.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PoseRaw {
    /// D (NaN when the model failed to evaluate).
    pub f1: f64,
    /// F₂.
    pub f2: f64,
    /// F₃ (continuity; 0 when its weight is 0).
    pub f3: f64,
}

/// F₂ of Eq. 52c: `√(‖p − p*‖² + w_rot·‖R − R*‖_F²)`.
#[inline]
pub fn pose_error(pose: &Pose, target: &Pose, rotation_weight: f64) -> f64 {
    let pos2 = (pose.translation - target.translation).norm_squared();
    let rot2 = (pose.rotation - target.rotation).norm_squared();
    (pos2 + rotation_weight * rot2).sqrt()
}

/// Pose errors of `pose` against `target`: (F₂, position error (m),
/// orientation error = angle of R*ᵀR (rad)).
pub fn pose_errors(pose: &Pose, target: &Pose, rotation_weight: f64) -> (f64, f64, f64) {
    let pe = (pose.translation - target.translation).norm();
    let oe = rotation_angle(&(target.rotation.transpose() * pose.rotation));
    (pose_error(pose, target, rotation_weight), pe, oe)
}

/// Rotation angle of a rotation matrix, accurate near 0 and π.
pub fn rotation_angle(rel: &Matrix3<f64>) -> f64 {
    let s = Vector3::new(
        rel[(2, 1)] - rel[(1, 2)],
        rel[(0, 2)] - rel[(2, 0)],
        rel[(1, 0)] - rel[(0, 1)],
    )
    .norm()
        * 0.5;
    let c = 0.5 * (rel.trace() - 1.0);
    s.atan2(c)
}

/// Build a rigid transform from a row-major 4×4 matrix, rejecting anything
/// that is not a proper rigid motion within `tol` (orthonormality of R,
/// det R = +1, last row `[0 0 0 1]`).
pub fn pose_from_matrix(arg: &'static str, m: &[f64], tol: f64) -> Result<Pose> {
    crate::check::finite_matrix(arg, m, 4, 4)?;
    let bottom = [m[12], m[13], m[14], m[15] - 1.0];
    if bottom.iter().any(|v| v.abs() > tol) {
        return Err(GdilError::invalid(
            arg,
            format!(
                "is not a rigid transform: last row must be [0, 0, 0, 1], got [{}, {}, {}, {}]",
                m[12], m[13], m[14], m[15]
            ),
        ));
    }
    let r = Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
    let ortho = (r.transpose() * r - Matrix3::identity()).amax();
    if ortho > tol || r.determinant() <= 0.0 {
        return Err(GdilError::invalid(
            arg,
            format!(
                "is not a rigid transform: its rotation block is not a proper rotation \
                 (max |RᵀR − I| = {ortho:.3e}, det = {:.6})",
                r.determinant()
            ),
        ));
    }
    let translation = Vector3::new(m[3], m[7], m[11]);
    // Beyond this the squared position error overflows long before a robot
    // could matter; such a target is a unit mistake, not a pose.
    if translation.amax() > MAX_TRANSLATION {
        return Err(GdilError::invalid(
            arg,
            format!(
                "translation {:?} is implausibly far (|t_i| > {MAX_TRANSLATION:e} m)",
                translation.as_slice()
            ),
        ));
    }
    Ok(Pose {
        rotation: r,
        translation,
    })
}

/// Largest accepted |translation component| of a target pose (m).
pub const MAX_TRANSLATION: f64 = 1e6;

/// Unit direction p_ee (Eq. 23) from a 3-slice: [`manipulability::unit_direction`].
pub fn unit_direction(arg: &'static str, p: &[f64]) -> Result<Vector3<f64>> {
    crate::check::finite_matrix(arg, p, 1, 3)?;
    manipulability::unit_direction(arg, &Vector3::new(p[0], p[1], p[2]))
}

/// Running (or fixed) min–max state of Eqs. 53–54.
#[derive(Debug, Clone, Copy)]
struct Bounds {
    f1: (f64, f64),
    f2: (f64, f64),
    f3: (f64, f64),
}

impl Bounds {
    fn empty() -> Self {
        Bounds {
            f1: (f64::INFINITY, f64::NEG_INFINITY),
            f2: (f64::INFINITY, f64::NEG_INFINITY),
            f3: (f64::INFINITY, f64::NEG_INFINITY),
        }
    }
    fn update(&mut self, r: &PoseRaw) {
        // F₁ may be absent (lazy evaluation of an infeasible particle).
        if r.f1.is_finite() {
            self.f1 = (self.f1.0.min(r.f1), self.f1.1.max(r.f1));
        }
        if r.f2.is_finite() {
            self.f2 = (self.f2.0.min(r.f2), self.f2.1.max(r.f2));
        }
        if r.f3.is_finite() {
            self.f3 = (self.f3.0.min(r.f3), self.f3.1.max(r.f3));
        }
    }
}

/// The posture factor `exp(−w_post·Σᵢ((θᵢ − θ_rest,ᵢ)/rangeᵢ)²)` on F₁.
struct Posture {
    weight: f64,
    rest: Vec<f64>,
    inv_range2: Vec<f64>,
}

impl Posture {
    fn new<A: ArmModel>(arm: &A, cfg: &PoseConfig) -> Result<Self> {
        let (lo, hi) = (arm.lower(), arm.upper());
        let rest = match &cfg.posture {
            Some(p) if p.len() != lo.len() => {
                return Err(GdilError::Shape {
                    arg: "posture",
                    expected: format!("({},)", lo.len()),
                    got: format!("({},)", p.len()),
                });
            }
            Some(p) => p.clone(),
            None => lo.iter().zip(hi).map(|(l, h)| 0.5 * (l + h)).collect(),
        };
        let inv_range2 = lo
            .iter()
            .zip(hi)
            .map(|(l, h)| {
                let r = h - l;
                if r.is_finite() && r > 1e-12 {
                    1.0 / (r * r)
                } else {
                    0.0
                }
            })
            .collect();
        Ok(Posture {
            weight: cfg.posture_weight,
            rest,
            inv_range2,
        })
    }

    /// F₁ as scored: D times the posture factor.
    #[inline]
    fn score(&self, q: &[f64], d: f64) -> f64 {
        if self.weight == 0.0 {
            return d;
        }
        let dev: f64 = q
            .iter()
            .zip(&self.rest)
            .zip(&self.inv_range2)
            .map(|((x, r), w)| (x - r) * (x - r) * w)
            .sum();
        d * (-self.weight * dev).exp()
    }
}

/// Min–max normalisation with the `range < 1e-12 → 0` rule.
fn norm_term(num: f64, lo: f64, hi: f64) -> f64 {
    let range = hi - lo;
    if range.is_finite() && range >= 1e-12 {
        num / range
    } else {
        0.0
    }
}

/// The Eq. 52 problem of one waypoint.
struct WaypointProblem<'a, A: ArmModel> {
    arm: &'a A,
    target: Pose,
    dir: Vector3<f64>,
    cfg: &'a PoseConfig,
    posture: &'a Posture,
    region: &'a Region,
    bounds: Bounds,
    fixed: bool,
    /// Lowest-F₂ configuration seen (for the fallback guard).
    best_f2: (f64, Vec<f64>),
}

impl<A: ArmModel> WaypointProblem<'_, A> {
    fn eval(&self, q: &[f64]) -> PoseRaw {
        if self.cfg.lazy_manipulability
            && let Some(eps) = self.cfg.guard.constraint_eps()
        {
            // FK first: an infeasible particle's score ignores D.
            let Ok(pose) = self.arm.pose(q) else {
                return PoseRaw {
                    f1: f64::NAN,
                    f2: f64::NAN,
                    f3: f64::NAN,
                };
            };
            let f2 = pose_error(&pose, &self.target, self.cfg.rotation_weight);
            if f2.is_nan() || f2 > eps {
                return PoseRaw {
                    f1: f64::NAN,
                    f2,
                    f3: f64::NAN,
                };
            }
        }
        let f3 = if self.cfg.continuity_weight > 0.0 {
            self.region.continuity(q)
        } else {
            0.0
        };
        match self.arm.pose_and_manipulability(
            q,
            &self.dir,
            self.cfg.manipulability,
            self.cfg.rcond,
        ) {
            Ok((pose, d)) => PoseRaw {
                f1: self.posture.score(q, d),
                f2: pose_error(&pose, &self.target, self.cfg.rotation_weight),
                f3,
            },
            Err(_) => PoseRaw {
                f1: f64::NAN,
                f2: f64::NAN,
                f3: f64::NAN,
            },
        }
    }

    /// F = w₁F̄₁ + w₂F̄₂ (+ w₃F̄₃) under the current bounds (without the guard).
    fn objective(&self, r: &PoseRaw) -> f64 {
        let b = &self.bounds;
        let f1n = norm_term(b.f1.1 - r.f1, b.f1.0, b.f1.1);
        let f2n = if self.cfg.paper_literal_norm {
            norm_term(b.f2.1 - r.f2, b.f2.0, b.f2.1)
        } else {
            norm_term(r.f2 - b.f2.0, b.f2.0, b.f2.1)
        };
        let mut f = self.cfg.w_manipulability * f1n + self.cfg.w_pose * f2n;
        if self.cfg.continuity_weight > 0.0 {
            f += self.cfg.continuity_weight * norm_term(r.f3 - b.f3.0, b.f3.0, b.f3.1);
        }
        f
    }
}

impl<A: ArmModel> Problem for WaypointProblem<'_, A> {
    type Raw = PoseRaw;

    fn dim(&self) -> usize {
        self.arm.dof()
    }

    fn evaluate_batch(&mut self, xs: &[f64], out: &mut Vec<PoseRaw>) -> Result<()> {
        let this = &*self;
        super::evaluate_rows(
            xs,
            this.arm.dof(),
            this.cfg.pso.parallel_threshold,
            |q| this.eval(q),
            out,
        );
        Ok(())
    }

    fn observe(&mut self, xs: &[f64], raws: &[PoseRaw]) {
        let d = self.arm.dof();
        for (i, r) in raws.iter().enumerate() {
            if !self.fixed {
                self.bounds.update(r);
            }
            if r.f2 < self.best_f2.0 {
                self.best_f2 = (r.f2, xs[i * d..(i + 1) * d].to_vec());
            }
        }
    }

    fn score(&self, r: &PoseRaw) -> f64 {
        if !r.f2.is_finite() {
            return f64::INFINITY;
        }
        if let Some(eps) = self.cfg.guard.constraint_eps()
            && r.f2 > eps
        {
            // Infeasible: after every feasible particle (F ≤ w₁ + w₂),
            // ordered by pose error alone.
            let top = self.cfg.w_manipulability + self.cfg.w_pose + self.cfg.continuity_weight;
            return top + 1.0 + r.f2;
        }
        if !r.f1.is_finite() {
            return f64::INFINITY;
        }
        self.objective(r)
    }

    fn rescores(&self) -> bool {
        !self.fixed
    }
}

/// The joint limits moved `margin` inward (`PoseConfig::limit_margin`); a
/// margin that leaves no room in some joint is an error naming it.
fn inner_limits<A: ArmModel>(arm: &A, margin: f64) -> Result<(Vec<f64>, Vec<f64>)> {
    let lower: Vec<f64> = arm.lower().iter().map(|l| l + margin).collect();
    let upper: Vec<f64> = arm.upper().iter().map(|u| u - margin).collect();
    if let Some(j) = lower.iter().zip(&upper).position(|(l, u)| l > u) {
        return Err(GdilError::invalid(
            "limit_margin",
            format!("{margin} rad leaves no range in joint {j}"),
        ));
    }
    Ok((lower, upper))
}

/// The search box `[θ_min, θ_max] ∩ [θ_prev − Δ, θ_prev + Δ]`; `θ_prev` is
/// first clipped into the joint limits. Returns (lower, upper, clipped θ_prev).
pub fn search_box(
    lower: &[f64],
    upper: &[f64],
    q_prev: &[f64],
    halfwidth: f64,
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let qc: Vec<f64> = q_prev
        .iter()
        .zip(lower.iter().zip(upper))
        .map(|(&q, (&lo, &hi))| q.clamp(lo, hi))
        .collect();
    let lo = qc
        .iter()
        .zip(lower)
        .map(|(&q, &l)| (q - halfwidth).max(l))
        .collect();
    let hi = qc
        .iter()
        .zip(upper)
        .map(|(&q, &u)| (q + halfwidth).min(u))
        .collect();
    (lo, hi, qc)
}

/// One waypoint's search region: the box, the start particle and the
/// continuity reference (see [`SearchBox`]).
#[derive(Debug, Clone, PartialEq)]
struct Region {
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// Particle 0, the refinement start of held waypoints (inside the box).
    start: Vec<f64>,
    /// θ_pred clipped into the box (reference of F₃).
    centre: Vec<f64>,
    /// 1/h per joint (F₃'s scale).
    inv_h: Vec<f64>,
}

impl Region {
    /// The paper's box around `q_prev`; F₃'s reference is `pred` (or `q_prev`).
    fn fixed(
        lower: &[f64],
        upper: &[f64],
        q_prev: &[f64],
        pred: Option<&[f64]>,
        cfg: &PoseConfig,
    ) -> Self {
        let (lo, hi, qc) = search_box(lower, upper, q_prev, cfg.search_halfwidth);
        let centre = match pred {
            Some(p) => clamp_into(p, &lo, &hi),
            None => qc.clone(),
        };
        let inv_h = vec![1.0 / cfg.search_halfwidth; lo.len()];
        Region {
            lo,
            hi,
            start: qc,
            centre,
            inv_h,
        }
    }

    /// The dynamic box of [`SearchBox::Dynamic`] for a waypoint `dt` after `q_prev`.
    #[allow(clippy::too_many_arguments)]
    fn dynamic(
        lower: &[f64],
        upper: &[f64],
        q_prev: &[f64],
        pred: &[f64],
        reference: &[f64],
        dt: f64,
        accel: &[f64],
        vel: Option<&[f64]>,
        margin: f64,
        min_halfwidth: f64,
        cfg: &PoseConfig,
    ) -> Self {
        let n = lower.len();
        let (mut vlo, mut vhi) = (lower.to_vec(), upper.to_vec());
        if let Some(v) = vel {
            for j in 0..n {
                let qp = q_prev[j].clamp(lower[j], upper[j]);
                vlo[j] = (qp - v[j] * dt).max(lower[j]);
                vhi[j] = (qp + v[j] * dt).min(upper[j]);
            }
        }
        let centre = clamp_into(pred, &vlo, &vhi);
        let cap = cfg.search_halfwidth.max(min_halfwidth);
        let h: Vec<f64> = accel
            .iter()
            .map(|a| (margin * a * dt * dt).clamp(min_halfwidth, cap))
            .collect();
        let lo: Vec<f64> = (0..n).map(|j| (centre[j] - h[j]).max(vlo[j])).collect();
        let hi: Vec<f64> = (0..n).map(|j| (centre[j] + h[j]).min(vhi[j])).collect();
        Region {
            centre: clamp_into(reference, &lo, &hi),
            lo,
            hi,
            start: centre,
            inv_h: h.iter().map(|h| 1.0 / h).collect(),
        }
    }

    /// F₃ = ‖(θ − θ_pred) ⊘ h‖.
    #[inline]
    fn continuity(&self, q: &[f64]) -> f64 {
        q.iter()
            .zip(&self.centre)
            .zip(&self.inv_h)
            .map(|((x, c), w)| ((x - c) * w).powi(2))
            .sum::<f64>()
            .sqrt()
    }
}

fn clamp_into(q: &[f64], lo: &[f64], hi: &[f64]) -> Vec<f64> {
    q.iter()
        .zip(lo.iter().zip(hi))
        .map(|(&q, (&l, &h))| q.clamp(l, h))
        .collect()
}

/// 6-D task error `[p* − p; log(R* Rᵀ)]` (world frame).
fn task_error(pose: &Pose, target: &Pose) -> Vector6<f64> {
    let dp = target.translation - pose.translation;
    let dr = log_rotation(&(target.rotation * pose.rotation.transpose()));
    Vector6::new(dp[0], dp[1], dp[2], dr[0], dr[1], dr[2])
}

/// Damped-least-squares steps from `q`, projected into `[lo, hi]` with an
/// active set: a joint at a bound whose step points outwards is frozen and
/// the step re-solved with the other joints (a plain clipped step stalls
/// there). Returns the refined configuration and the number of model
/// evaluations.
/// Largest joint change of one refinement step (rad, like the DLS IK).
const REFINE_MAX_STEP: f64 = 0.2;

fn refine<A: ArmModel>(
    arm: &A,
    target: &Pose,
    q: &[f64],
    lo: &[f64],
    hi: &[f64],
    cfg: &PoseConfig,
) -> (Vec<f64>, usize) {
    let n = q.len();
    let mut q = q.to_vec();
    let Ok((pose, mut j)) = arm.pose_and_jacobian(&q) else {
        return (q, 0);
    };
    let mut evals = 1;
    let mut e = task_error(&pose, target);
    // Levenberg–Marquardt damping: shrink on success, grow on failure.
    let mut lambda = cfg.refine_damping.max(1e-9);
    let mut free = vec![true; n];
    let mut q_new = q.clone();
    for _ in 0..cfg.refine_steps {
        let (ep, er) = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
        if ep < cfg.refine_position_tol && er < cfg.refine_orientation_tol {
            break;
        }
        free.iter_mut().for_each(|f| *f = true);
        let mut dq = DMatrix::zeros(n, 1);
        for _pass in 0..n {
            let mut jf = j.clone();
            for (k, &f) in free.iter().enumerate() {
                if !f {
                    jf.column_mut(k).fill(0.0);
                }
            }
            let jjt: Matrix6<f64> = Matrix6::from_iterator((&jf * jf.transpose()).iter().copied())
                + Matrix6::identity() * (lambda * lambda);
            let Some(y) = jjt.cholesky().map(|c| c.solve(&e)) else {
                return (q, evals);
            };
            dq = jf.transpose() * DMatrix::from_column_slice(6, 1, y.as_slice());
            let mut changed = false;
            for k in 0..n {
                let at_lo = q[k] <= lo[k] && dq[k] < 0.0;
                let at_hi = q[k] >= hi[k] && dq[k] > 0.0;
                if free[k] && (at_lo || at_hi) {
                    free[k] = false;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        // Trust region: at most REFINE_MAX_STEP rad per joint and step.
        let big = dq.amax();
        let scale = if big > REFINE_MAX_STEP {
            REFINE_MAX_STEP / big
        } else {
            1.0
        };
        for k in 0..n {
            q_new[k] = (q[k] + scale * dq[k]).clamp(lo[k], hi[k]);
        }
        let Ok((pose_n, j_n)) = arm.pose_and_jacobian(&q_new) else {
            break;
        };
        evals += 1;
        let e_n = task_error(&pose_n, target);
        if e_n.norm() < e.norm() {
            q.clone_from(&q_new);
            j = j_n;
            e = e_n;
            lambda = (lambda * 0.3).max(1e-9);
        } else {
            lambda *= 10.0;
            if lambda > 10.0 {
                break;
            }
        }
    }
    (q, evals)
}

/// Null-space ascent on F₁ from an accurate `q` (see
/// [`PoseConfig::null_space_steps`]). Returns the configuration and the
/// number of model evaluations.
#[allow(clippy::too_many_arguments)]
fn ascend<A: ArmModel>(
    arm: &A,
    target: &Pose,
    dir: &Vector3<f64>,
    q: &[f64],
    lo: &[f64],
    hi: &[f64],
    cfg: &PoseConfig,
    posture: &Posture,
) -> (Vec<f64>, usize) {
    let n = q.len();
    let mut q = q.to_vec();
    let mut evals = 0;
    let f1 = |q: &[f64]| {
        arm.pose_and_manipulability(q, dir, cfg.manipulability, cfg.rcond)
            .ok()
            .map(|(pose, d)| (pose, posture.score(q, d)))
    };
    let Some((_, mut d0)) = f1(&q) else {
        return (q, evals);
    };
    evals += 1;
    let mut alpha = cfg.null_space_step;
    let h = 1e-6;
    let mut qh = q.clone();
    for _ in 0..cfg.null_space_steps {
        if alpha < 1e-4 {
            break;
        }
        let mut g = DMatrix::zeros(n, 1);
        for k in 0..n {
            qh.clone_from(&q);
            let step = if q[k] + h <= hi[k] { h } else { -h };
            qh[k] += step;
            let Some((_, dk)) = f1(&qh) else {
                return (q, evals);
            };
            g[k] = (dk - d0) / step;
        }
        evals += n;
        let Ok((_, j)) = arm.pose_and_jacobian(&q) else {
            break;
        };
        evals += 1;
        // N g = g − J⁺ J g with J⁺ = Jᵀ (J Jᵀ + μ² I)⁻¹.
        let jjt: Matrix6<f64> = Matrix6::from_iterator((&j * j.transpose()).iter().copied())
            + Matrix6::identity() * 1e-12;
        let jg = &j * &g;
        let Some(y) = jjt
            .cholesky()
            .map(|c| c.solve(&Vector6::from_iterator(jg.iter().copied())))
        else {
            break;
        };
        let mut dq = &g - j.transpose() * DMatrix::from_column_slice(6, 1, y.as_slice());
        for k in 0..n {
            if (q[k] >= hi[k] && dq[k] > 0.0) || (q[k] <= lo[k] && dq[k] < 0.0) {
                dq[k] = 0.0;
            }
        }
        let big = dq.amax();
        if big.is_nan() || big <= 0.0 {
            break;
        }
        let q_try: Vec<f64> = (0..n)
            .map(|k| (q[k] + alpha / big * dq[k]).clamp(lo[k], hi[k]))
            .collect();
        let (q_try, ev) = refine(arm, target, &q_try, lo, hi, cfg);
        evals += ev + 1;
        match f1(&q_try) {
            Some((pose, d)) if d > d0 => {
                let (_, pe, oe) = pose_errors(&pose, target, cfg.rotation_weight);
                if pe < cfg.position_tol && oe < cfg.orientation_tol {
                    q = q_try;
                    d0 = d;
                    alpha *= 1.5;
                    alpha = alpha.min(cfg.null_space_step * 4.0);
                } else {
                    alpha *= 0.5;
                }
            }
            _ => alpha *= 0.5,
        }
    }
    (q, evals)
}

/// Solve one waypoint (spec §4.8): target pose, acceleration direction
/// (any non-zero 3-vector, normalised here) and the previous configuration.
/// An unreachable target returns the best configuration found with
/// `converged = false`.
pub fn solve<A: ArmModel>(
    arm: &A,
    target: &Pose,
    direction: &[f64],
    q_prev: &[f64],
    cfg: &PoseConfig,
    intr: &dyn Interrupt,
) -> Result<PoseSolution> {
    cfg.validate()?;
    let dir = unit_direction("direction", direction)?;
    check_q(arm, "q_prev", q_prev)?;
    let posture = Posture::new(arm, cfg)?;
    let (lower, upper) = inner_limits(arm, cfg.limit_margin)?;
    let region = Region::fixed(&lower, &upper, q_prev, None, cfg);
    solve_unchecked(
        arm,
        target,
        &dir,
        &region,
        cfg,
        cfg.pso.seed,
        &posture,
        intr,
    )
}

fn check_q<A: ArmModel>(arm: &A, arg: &'static str, q: &[f64]) -> Result<()> {
    if q.len() != arm.dof() {
        return Err(GdilError::Shape {
            arg,
            expected: format!("({},)", arm.dof()),
            got: format!("({},)", q.len()),
        });
    }
    crate::check::finite(arg, q)
}

#[allow(clippy::too_many_arguments)]
fn solve_unchecked<A: ArmModel>(
    arm: &A,
    target: &Pose,
    dir: &Vector3<f64>,
    region: &Region,
    cfg: &PoseConfig,
    seed: u64,
    posture: &Posture,
    intr: &dyn Interrupt,
) -> Result<PoseSolution> {
    let (lo, hi, qc) = (&region.lo, &region.hi, &region.start);
    let mut prob = WaypointProblem {
        arm,
        target: *target,
        dir: *dir,
        cfg,
        posture,
        region,
        bounds: Bounds::empty(),
        fixed: false,
        best_f2: (f64::INFINITY, qc.clone()),
    };
    let pso_cfg = PsoConfig {
        seed,
        ..cfg.pso.clone()
    };
    let mut extra_evals = 0;
    if let Normalisation::Fixed { samples } = cfg.normalisation {
        let d = lo.len();
        let mut rng = super::particle_rng(seed ^ 0x9E37_79B9_7F4A_7C15, 0);
        let mut xs = Vec::with_capacity(samples * d);
        for _ in 0..samples {
            for j in 0..d {
                let u: f64 = rand::RngExt::random(&mut rng);
                xs.push(lo[j] + (hi[j] - lo[j]) * u);
            }
        }
        let mut raws = Vec::new();
        prob.evaluate_batch(&xs, &mut raws)?;
        let mut b = Bounds::empty();
        raws.iter().for_each(|r| b.update(r));
        prob.bounds = Bounds {
            f1: (0.0, b.f1.1),
            f2: (0.0, b.f2.1),
            f3: (0.0, b.f3.1),
        };
        prob.fixed = true;
        extra_evals += samples;
    }
    let mut warm = qc.clone();
    if cfg.project_warm_start && cfg.refine_steps > 0 {
        let (qp, ev) = refine(arm, target, qc, lo, hi, cfg);
        extra_evals += ev;
        warm.extend_from_slice(&qp);
    }
    let out = optimize(&mut prob, lo, hi, &warm, &pso_cfg, intr)?;
    let mut q = out.x;
    if let PoseGuard::Fallback { eps } = cfg.guard
        && out.raw.f2 > eps
        && prob.best_f2.0 < out.raw.f2
    {
        q = prob.best_f2.1.clone();
    }
    if cfg.refine_steps > 0 {
        // Refine gbest; if that does not reach the `converged` tolerances,
        // also refine the lowest-F₂ particle and the projected warm start,
        // and keep the best: accurate first, then the largest F₁.
        let accurate = |q: &[f64]| -> Option<(bool, f64, f64)> {
            let (pose, d) = arm
                .pose_and_manipulability(q, dir, cfg.manipulability, cfg.rcond)
                .ok()?;
            let (f2, pe, oe) = pose_errors(&pose, target, cfg.rotation_weight);
            Some((pe < cfg.position_tol && oe < cfg.orientation_tol, d, f2))
        };
        let mut best: Option<(Vec<f64>, (bool, f64, f64))> = accurate(&q).map(|a| (q.clone(), a));
        let mut starts = vec![q.clone()];
        if cfg.refine_fallback {
            starts.push(prob.best_f2.1.clone());
            if warm.len() > lo.len() {
                starts.push(warm[lo.len()..2 * lo.len()].to_vec());
            }
        }
        for start in &starts {
            if best.as_ref().is_some_and(|b| b.1.0) {
                break;
            }
            let (qr, ev) = refine(arm, target, start, lo, hi, cfg);
            extra_evals += ev + 1;
            if let Some(a) = accurate(&qr) {
                let better = match &best {
                    None => true,
                    Some((_, b)) => (a.0 && !b.0) || (a.0 == b.0 && a.2 < b.2),
                };
                if better {
                    best = Some((qr, a));
                }
            }
        }
        if let Some((qb, (ok, _, _))) = best {
            q = qb;
            if ok && cfg.null_space_steps > 0 {
                let (qa, ev) = ascend(arm, target, dir, &q, lo, hi, cfg, posture);
                extra_evals += ev;
                q = qa;
            }
        }
    }
    let mut sol = PoseSolution::at(arm, target, dir, q, cfg)?;
    sol.iterations = out.iterations;
    sol.evaluations += out.evaluations + extra_evals;
    sol.stalled = out.stalled;
    Ok(sol)
}

impl PoseSolution {
    /// The errors, D and `converged` flag of `q` for `target` (one model
    /// evaluation; no iterations).
    fn at<A: ArmModel>(
        arm: &A,
        target: &Pose,
        dir: &Vector3<f64>,
        q: Vec<f64>,
        cfg: &PoseConfig,
    ) -> Result<Self> {
        let (pose, d) = arm.pose_and_manipulability(&q, dir, cfg.manipulability, cfg.rcond)?;
        let (f2, pe, oe) = pose_errors(&pose, target, cfg.rotation_weight);
        Ok(PoseSolution {
            converged: pe < cfg.position_tol && oe < cfg.orientation_tol,
            q,
            manipulability: d,
            pose_error: f2,
            position_error: pe,
            orientation_error: oe,
            iterations: 0,
            evaluations: 1,
            stalled: false,
        })
    }
}

/// A near-still waypoint: the refinement from `q_prev` within the search
/// box, then the null-space ascent; `None` when the refinement does not
/// reach the `converged` tolerances (the caller then runs the swarm).
fn hold<A: ArmModel>(
    arm: &A,
    target: &Pose,
    dir: &Vector3<f64>,
    region: &Region,
    cfg: &PoseConfig,
    posture: &Posture,
) -> Result<Option<PoseSolution>> {
    let (lo, hi) = (&region.lo, &region.hi);
    let (mut q, mut ev) = refine(arm, target, &region.start, lo, hi, cfg);
    let (_, pe, oe) = pose_errors(&arm.pose(&q)?, target, cfg.rotation_weight);
    if !(pe < cfg.position_tol && oe < cfg.orientation_tol) {
        return Ok(None);
    }
    if cfg.null_space_steps > 0 {
        let (qa, ea) = ascend(arm, target, dir, &q, lo, hi, cfg, posture);
        q = qa;
        ev += ea;
    }
    let mut sol = PoseSolution::at(arm, target, dir, q, cfg)?;
    sol.evaluations += ev;
    Ok(sol.converged.then_some(sol))
}

/// Solve a discretised trajectory waypoint after waypoint, each warm-started
/// from the previous solution (`q0` for the first). `directions` holds one
/// 3-vector per target (row-major). `intr` is polled every waypoint and
/// every A-PSO iteration. Without waypoint times the box is always the
/// fixed one (see [`solve_path_timed`]).
pub fn solve_path<A: ArmModel>(
    arm: &A,
    targets: &[Pose],
    directions: &[f64],
    q0: &[f64],
    cfg: &PoseConfig,
    intr: &dyn Interrupt,
) -> Result<Vec<PoseSolution>> {
    solve_path_timed(arm, targets, None, directions, q0, cfg, intr)
}

/// [`solve_path`] with the waypoint times (n, strictly increasing, s): they
/// size [`SearchBox::Dynamic`] and give the extrapolation θ_pred of the
/// continuity term (the arm is at rest at `q0`, before the first waypoint).
pub fn solve_path_timed<A: ArmModel>(
    arm: &A,
    targets: &[Pose],
    times: Option<&[f64]>,
    directions: &[f64],
    q0: &[f64],
    cfg: &PoseConfig,
    intr: &dyn Interrupt,
) -> Result<Vec<PoseSolution>> {
    cfg.validate()?;
    check_q(arm, "q0", q0)?;
    crate::check::matrix("directions", directions, targets.len(), 3)?;
    if let Some(t) = times {
        crate::check::matrix("times", t, targets.len(), 1)?;
        if t.windows(2).any(|w| w[1] <= w[0]) {
            return Err(GdilError::invalid("times", "must be strictly increasing"));
        }
    }
    let n = arm.dof();
    for (arg, lim) in [
        ("velocity_limits", &cfg.velocity_limits),
        ("acceleration_limits", &cfg.acceleration_limits),
    ] {
        if let Some(l) = lim
            && l.len() != n
        {
            return Err(GdilError::Shape {
                arg,
                expected: format!("({n},)"),
                got: format!("({},)", l.len()),
            });
        }
    }
    let dynamic = match (cfg.search_box, times, &cfg.acceleration_limits) {
        (
            SearchBox::Dynamic {
                margin,
                min_halfwidth,
                centre,
            },
            Some(_),
            Some(a),
        ) => Some((margin, min_halfwidth, centre, a.as_slice())),
        (SearchBox::Dynamic { .. }, Some(_), None) => {
            return Err(GdilError::invalid(
                "acceleration_limits",
                "the dynamic search box needs the joint acceleration limits",
            ));
        }
        _ => None,
    };
    let dirs = directions
        .chunks_exact(3)
        .map(|p| unit_direction("directions", p))
        .collect::<Result<Vec<_>>>()?;
    let posture = Posture::new(arm, cfg)?;
    let (lower, upper) = inner_limits(arm, cfg.limit_margin)?;
    let (lower, upper) = (lower.as_slice(), upper.as_slice());
    let mut out: Vec<PoseSolution> = Vec::with_capacity(targets.len());
    let mut q_prev = q0.to_vec();
    let mut pred = q0.to_vec();
    // θ_dls of the previous waypoint and its Δt (BoxCentre::Projection).
    let mut prev_dls: Option<(Vec<f64>, f64)> = None;
    for (k, (target, dir)) in targets.iter().zip(&dirs).enumerate() {
        intr.check()?;
        let seed = if cfg.seed_per_waypoint {
            cfg.pso.seed.wrapping_add(k as u64)
        } else {
            cfg.pso.seed
        };
        // θ_pred: constant velocity from the two previous waypoints (at rest before the second).
        if let (Some(t), true) = (times, k >= 2) {
            let r = cfg.extrapolation_damping * (t[k] - t[k - 1]) / (t[k - 1] - t[k - 2]);
            let (a, b) = (&out[k - 1].q, &out[k - 2].q);
            pred.iter_mut()
                .zip(a.iter().zip(b))
                .for_each(|(p, (a, b))| *p = a + (a - b) * r);
        } else {
            pred.clone_from(&q_prev);
        }
        let fixed = Region::fixed(lower, upper, &q_prev, times.map(|_| pred.as_slice()), cfg);
        let region = match (dynamic, times) {
            (Some((margin, min_h, centre, accel)), Some(t)) => {
                let dt = if k > 0 {
                    t[k] - t[k - 1]
                } else {
                    t.get(1).map_or(0.1, |t1| t1 - t[0])
                };
                let (box_centre, reference) = match centre {
                    BoxCentre::Extrapolation => (pred.clone(), pred.clone()),
                    BoxCentre::Projection => {
                        let (q_dls, _) =
                            refine(arm, target, &fixed.start, &fixed.lo, &fixed.hi, cfg);
                        let mut reference = q_dls.clone();
                        if let (Some((d, dt_prev)), Some(last)) = (&prev_dls, out.last()) {
                            let r = dt / dt_prev;
                            for j in 0..n {
                                reference[j] += r * (last.q[j] - d[j]);
                            }
                        }
                        prev_dls = Some((q_dls.clone(), dt));
                        (q_dls, reference)
                    }
                };
                Region::dynamic(
                    lower,
                    upper,
                    &q_prev,
                    &box_centre,
                    &reference,
                    dt,
                    accel,
                    cfg.velocity_limits.as_deref(),
                    margin,
                    min_h,
                    cfg,
                )
            }
            _ => fixed.clone(),
        };
        let still = k > 0
            && out.last().is_some_and(|s: &PoseSolution| s.converged)
            && (target.translation - targets[k - 1].translation).norm() < cfg.hold_position
            && rotation_angle(&(targets[k - 1].rotation.transpose() * target.rotation))
                < cfg.hold_orientation;
        let held = if still {
            hold(arm, target, dir, &region, cfg, &posture)?
        } else {
            None
        };
        let mut sol = match held {
            Some(sol) => sol,
            None => solve_unchecked(arm, target, dir, &region, cfg, seed, &posture, intr)?,
        };
        if !sol.converged && region != fixed {
            // Out of reach of the dynamic box: the paper's box instead.
            let again = solve_unchecked(arm, target, dir, &fixed, cfg, seed, &posture, intr)?;
            let evals = sol.evaluations;
            sol = again;
            sol.evaluations += evals;
        }
        q_prev.clone_from(&sol.q);
        let stop = cfg.stop_at_unconverged && !sol.converged;
        out.push(sol);
        if stop {
            break;
        }
    }
    Ok(out)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
pub(crate) mod tests {
    use super::*;
    use crate::interrupt::Never;
    use rand::{RngExt, SeedableRng};
    use std::f64::consts::FRAC_PI_2;

    /// Test double: the Franka Panda by its published modified-DH table
    /// (Craig convention) with a configuration-dependent diagonal "mass
    /// matrix", enough to exercise the optimiser without the robot module.
    pub(crate) struct DhPanda {
        lower: Vec<f64>,
        upper: Vec<f64>,
    }

    const DH: [(f64, f64, f64); 7] = [
        (0.0, 0.333, 0.0),
        (0.0, 0.0, -FRAC_PI_2),
        (0.0, 0.316, FRAC_PI_2),
        (0.0825, 0.0, FRAC_PI_2),
        (-0.0825, 0.384, -FRAC_PI_2),
        (0.0, 0.0, FRAC_PI_2),
        (0.088, 0.0, FRAC_PI_2),
    ];

    impl DhPanda {
        pub(crate) fn new() -> Self {
            DhPanda {
                lower: vec![
                    -2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973,
                ],
                upper: vec![2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973],
            }
        }

        fn frames(&self, q: &[f64]) -> (Vec<Isometry3<f64>>, Pose) {
            let mut t = Isometry3::identity();
            let mut frames = Vec::with_capacity(7);
            for (i, &(a, d, alpha)) in DH.iter().enumerate() {
                t = t
                    * Isometry3::rotation(Vector3::x() * alpha)
                    * Isometry3::translation(a, 0.0, d)
                    * Isometry3::rotation(Vector3::z() * q[i]);
                frames.push(t);
            }
            let ee = t * Isometry3::translation(0.0, 0.0, 0.107 + 0.1034);
            (frames, Pose::from_isometry(&ee))
        }
    }

    impl ArmModel for DhPanda {
        fn dof(&self) -> usize {
            7
        }
        fn lower(&self) -> &[f64] {
            &self.lower
        }
        fn upper(&self) -> &[f64] {
            &self.upper
        }
        fn pose_and_manipulability(
            &self,
            q: &[f64],
            p: &Vector3<f64>,
            _kind: Kind,
            rcond: f64,
        ) -> Result<(Pose, f64)> {
            let (pose, j) = self.pose_and_jacobian(q)?;
            let jv = nalgebra::SMatrix::<f64, 3, 7>::from_fn(|r, c| j[(r, c)]);
            let g = jv * jv.transpose();
            let _ = rcond;
            let Some(ginv) = g.try_inverse() else {
                return Ok((pose, 0.0));
            };
            let y = jv.transpose() * (ginv * p);
            let m =
                nalgebra::SVector::<f64, 7>::from_fn(|i, _| 1.0 + 0.3 * (q[i] + i as f64).cos());
            let v = m.component_mul(&y);
            Ok((pose, 1.0 / v.norm()))
        }
        fn pose_and_jacobian(&self, q: &[f64]) -> Result<(Pose, DMatrix<f64>)> {
            let (frames, ee) = self.frames(q);
            let pe = ee.translation;
            let mut j = DMatrix::zeros(6, 7);
            for (i, f) in frames.iter().enumerate() {
                let z = f.rotation * Vector3::z();
                let lin = z.cross(&(pe - f.translation.vector));
                for r in 0..3 {
                    j[(r, i)] = lin[r];
                    j[(r + 3, i)] = z[r];
                }
            }
            Ok((ee, j))
        }
    }

    fn random_q(arm: &DhPanda, rng: &mut rand_chacha::ChaCha8Rng) -> Vec<f64> {
        (0..7)
            .map(|k| {
                let (lo, hi) = (arm.lower[k] + 0.2, arm.upper[k] - 0.2);
                lo + (hi - lo) * rng.random::<f64>()
            })
            .collect()
    }

    #[test]
    fn pose_error_definitions() {
        let a = Pose::from_isometry(&Isometry3::new(
            Vector3::new(0.1, 0.2, 0.3),
            Vector3::new(0.0, 0.0, 0.2),
        ));
        let b = Pose::from_isometry(&Isometry3::translation(0.1, 0.2, 0.4));
        let (f2, pe, oe) = pose_errors(&a, &b, 1.0);
        assert!((pe - 0.1).abs() < 1e-12);
        assert!((oe - 0.2).abs() < 1e-12);
        // ‖R − R*‖_F² = 8 sin²(θ/2).
        let fro2 = 8.0 * (0.1f64).sin().powi(2);
        assert!((f2 - (0.01 + fro2).sqrt()).abs() < 1e-12);
        assert!(rotation_angle(&Matrix3::identity()).abs() < 1e-15);
    }

    #[test]
    fn matrix_and_direction_checks() {
        let mut m = [
            1.0, 0.0, 0.0, 0.1, 0.0, 1.0, 0.0, 0.2, 0.0, 0.0, 1.0, 0.3, 0.0, 0.0, 0.0, 1.0,
        ];
        let iso = pose_from_matrix("t", &m, 1e-6).unwrap();
        assert_eq!(iso.translation, Vector3::new(0.1, 0.2, 0.3));
        m[0] = 2.0;
        assert!(pose_from_matrix("t", &m, 1e-6).is_err());
        m[0] = -1.0; // reflection
        assert!(pose_from_matrix("t", &m, 1e-6).is_err());
        m[0] = 1.0;
        m[14] = 0.5;
        assert!(pose_from_matrix("t", &m, 1e-6).is_err());
        assert!(pose_from_matrix("t", &m[..15], 1e-6).is_err());
        assert!(unit_direction("d", &[0.0, 0.0, 0.0]).is_err());
        assert!(unit_direction("d", &[f64::NAN, 0.0, 1.0]).is_err());
        assert!((unit_direction("d", &[0.0, 3.0, 4.0]).unwrap().norm() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn reaches_targets_within_box_and_raises_d() {
        let arm = DhPanda::new();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let dir = [0.0, 0.0, -1.0];
        let mut ok = 0;
        let n = 20;
        for _ in 0..n {
            let qs = random_q(&arm, &mut rng);
            let target = arm.frames(&qs).1;
            let q_prev: Vec<f64> = qs
                .iter()
                .map(|v| v + 0.15 * (2.0 * rng.random::<f64>() - 1.0))
                .collect();
            let sol = solve(&arm, &target, &dir, &q_prev, &PoseConfig::default(), &Never).unwrap();
            let (lo, hi, _) = search_box(&arm.lower, &arm.upper, &q_prev, 0.3);
            for k in 0..7 {
                assert!(sol.q[k] >= lo[k] && sol.q[k] <= hi[k]);
            }
            if sol.converged {
                ok += 1;
            }
        }
        assert!(ok >= n - 1, "{ok}/{n} converged");
    }

    #[test]
    fn unreachable_target_is_not_an_error() {
        let arm = DhPanda::new();
        let target = Pose::from_isometry(&Isometry3::translation(3.0, 0.0, 0.5));
        let q0 = [0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.8];
        let sol = solve(
            &arm,
            &target,
            &[1.0, 0.0, 0.0],
            &q0,
            &PoseConfig::default(),
            &Never,
        )
        .unwrap();
        assert!(!sol.converged);
        assert!(sol.position_error > 1.0);
        assert!(sol.manipulability.is_finite());
    }

    #[test]
    fn path_is_deterministic_and_continuous() {
        let arm = DhPanda::new();
        let q0 = vec![0.0, -0.4, 0.0, -2.2, 0.0, 1.8, 0.8];
        let start = arm.frames(&q0).1;
        let targets: Vec<Pose> = (0..8)
            .map(|k| {
                let mut t = start;
                t.translation += Vector3::new(0.01 * k as f64, 0.005 * k as f64, -0.01 * k as f64);
                t
            })
            .collect();
        let dirs: Vec<f64> = (0..8).flat_map(|_| [0.0, 0.0, -1.0]).collect();
        let cfg = PoseConfig::default();
        let a = solve_path(&arm, &targets, &dirs, &q0, &cfg, &Never).unwrap();
        let b = solve_path(&arm, &targets, &dirs, &q0, &cfg, &Never).unwrap();
        assert_eq!(a, b);
        let mut prev = q0.clone();
        for s in &a {
            assert!(s.converged);
            for (a, b) in s.q.iter().zip(&prev) {
                assert!((a - b).abs() <= 0.3 + 1e-12);
            }
            prev.clone_from(&s.q);
        }
        // Paper-literal variants run too.
        for cfg in [
            PoseConfig::paper_literal(),
            PoseConfig {
                paper_literal_norm: true,
                ..PoseConfig::paper_literal()
            },
            PoseConfig {
                lazy_manipulability: true,
                ..PoseConfig::default()
            },
            PoseConfig {
                normalisation: Normalisation::Fixed { samples: 64 },
                guard: PoseGuard::Fallback { eps: 5e-3 },
                ..PoseConfig::default()
            },
        ] {
            let r = solve_path(&arm, &targets[..2], &dirs[..6], &q0, &cfg, &Never).unwrap();
            assert_eq!(r.len(), 2);
        }
    }

    #[test]
    fn dynamic_box_bounds_the_second_difference() {
        let arm = DhPanda::new();
        let q0 = vec![0.0, -0.4, 0.0, -2.2, 0.0, 1.8, 0.8];
        let start = arm.frames(&q0).1;
        let n = 12;
        let targets: Vec<Pose> = (0..n)
            .map(|k| {
                let mut t = start;
                t.translation += Vector3::new(0.02 * k as f64, 0.0, -0.01 * k as f64);
                t
            })
            .collect();
        let dirs: Vec<f64> = (0..n).flat_map(|_| [0.0, 0.0, -1.0]).collect();
        let times: Vec<f64> = (0..n).map(|k| 0.1 * k as f64).collect();
        let accel = vec![15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0];
        let cfg = PoseConfig {
            search_box: SearchBox::dynamic(),
            continuity_weight: 1.0,
            acceleration_limits: Some(accel.clone()),
            velocity_limits: Some(vec![2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]),
            ..PoseConfig::default()
        };
        let sols =
            solve_path_timed(&arm, &targets, Some(&times), &dirs, &q0, &cfg, &Never).unwrap();
        assert!(sols.iter().all(|s| s.converged));
        // Second differences within the box: margin·a·Δt² (the floor is 0.01 rad).
        for k in 2..n {
            for (j, a) in accel.iter().enumerate() {
                let d2 = sols[k].q[j] - 2.0 * sols[k - 1].q[j] + sols[k - 2].q[j];
                let h = (0.5 * a * 0.01f64).max(0.01);
                assert!(d2.abs() <= h + 1e-9, "k {k} joint {j}: {d2} > {h}");
            }
        }
        let again =
            solve_path_timed(&arm, &targets, Some(&times), &dirs, &q0, &cfg, &Never).unwrap();
        assert_eq!(sols, again);
        // Without times: the fixed box, identical to the paper's form.
        let fixed = PoseConfig {
            search_box: SearchBox::Fixed,
            ..cfg.clone()
        };
        assert_eq!(
            solve_path(&arm, &targets[..3], &dirs[..9], &q0, &cfg, &Never).unwrap(),
            solve_path(&arm, &targets[..3], &dirs[..9], &q0, &fixed, &Never).unwrap()
        );
        // The dynamic box needs acceleration limits when times are given.
        let no_limits = PoseConfig {
            acceleration_limits: None,
            ..cfg.clone()
        };
        assert!(
            solve_path_timed(&arm, &targets, Some(&times), &dirs, &q0, &no_limits, &Never).is_err()
        );
        let short = PoseConfig {
            acceleration_limits: Some(vec![1.0; 6]),
            ..cfg.clone()
        };
        assert!(
            solve_path_timed(&arm, &targets, Some(&times), &dirs, &q0, &short, &Never).is_err()
        );
        assert!(
            solve_path_timed(&arm, &targets, Some(&times[..3]), &dirs, &q0, &cfg, &Never).is_err()
        );
        let mut rev = times.clone();
        rev[3] = rev[2];
        assert!(solve_path_timed(&arm, &targets, Some(&rev), &dirs, &q0, &cfg, &Never).is_err());
    }

    #[test]
    fn bad_inputs() {
        let arm = DhPanda::new();
        let t = Pose::from_isometry(&Isometry3::identity());
        let cfg = PoseConfig::default();
        assert!(solve(&arm, &t, &[0.0; 3], &[0.0; 7], &cfg, &Never).is_err());
        assert!(solve(&arm, &t, &[0.0, 0.0, 1.0], &[0.0; 6], &cfg, &Never).is_err());
        assert!(solve(&arm, &t, &[0.0, 0.0, 1.0], &[f64::NAN; 7], &cfg, &Never).is_err());
        let stop = || true;
        assert_eq!(
            solve_path(&arm, &[t], &[0.0, 0.0, 1.0], &[0.0; 7], &cfg, &stop).unwrap_err(),
            GdilError::Interrupted
        );
        assert!(solve_path(&arm, &[t], &[0.0, 0.0], &[0.0; 7], &cfg, &Never).is_err());
        let bad = PoseConfig {
            search_halfwidth: 0.0,
            ..PoseConfig::default()
        };
        assert!(solve(&arm, &t, &[0.0, 0.0, 1.0], &[0.0; 7], &bad, &Never).is_err());
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod experiments {
    use super::tests::DhPanda;
    use super::*;
    use crate::interrupt::Never;
    use rand::{RngExt, SeedableRng};

    #[test]
    #[ignore]
    fn accuracy_study() {
        let arm = DhPanda::new();
        let mut configs = vec![("default".to_string(), PoseConfig::default())];
        for eps in [0.01, 0.02, 0.05, 0.1] {
            for steps in [10, 20] {
                configs.push((
                    format!("eps{eps}-r{steps}"),
                    PoseConfig {
                        guard: PoseGuard::Constraint { eps },
                        refine_steps: steps,
                        ..PoseConfig::default()
                    },
                ));
            }
        }
        configs.push((
            "refine20".into(),
            PoseConfig {
                guard: PoseGuard::Off,
                refine_steps: 20,
                ..PoseConfig::default()
            },
        ));

        for (name, cfg) in configs {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
            let n = 200;
            let (mut ok, mut sd, mut it, mut pe_sum) = (0, 0.0, 0, 0.0);
            let (mut dls_ok, mut dls_d) = (0, 0.0);
            let t0 = std::time::Instant::now();
            for _ in 0..n {
                let qs: Vec<f64> = (0..7)
                    .map(|k| {
                        let (lo, hi) = (arm.lower()[k], arm.upper()[k]);
                        lo + (hi - lo) * rng.random::<f64>()
                    })
                    .collect();
                let target = arm.pose_and_jacobian(&qs).unwrap().0;
                let q_prev: Vec<f64> = qs
                    .iter()
                    .map(|v| v + 0.15 * (2.0 * rng.random::<f64>() - 1.0))
                    .collect();
                let s = solve(&arm, &target, &[0.0, 0.0, -1.0], &q_prev, &cfg, &Never).unwrap();
                let dls_cfg = PoseConfig {
                    refine_steps: 100,
                    refine_damping: 0.05,
                    ..PoseConfig::default()
                };
                let (qd, _) = refine(&arm, &target, &q_prev, arm.lower(), arm.upper(), &dls_cfg);
                let (pd, dd) = arm
                    .pose_and_manipulability(
                        &qd,
                        &Vector3::new(0.0, 0.0, -1.0),
                        Kind::Dynamic,
                        1e-6,
                    )
                    .unwrap();
                let (_, pe, oe) = pose_errors(&pd, &target, 1.0);
                dls_ok += (pe < 1e-3 && oe < 1e-2) as usize;
                dls_d += dd;
                ok += s.converged as usize;
                sd += s.manipulability;
                it += s.iterations;
                pe_sum += s.position_error;
            }
            println!(
                "{name:12} ok {ok}/{n}  mean D {:.4}  mean iters {:.1}  mean pos err {:.2e}  {:.2} ms/solve",
                sd / n as f64,
                it as f64 / n as f64,
                pe_sum / n as f64,
                t0.elapsed().as_secs_f64() * 1e3 / n as f64
            );
            println!("    dls ok {dls_ok}/{n} mean D {:.4}", dls_d / n as f64);
        }
    }
}
