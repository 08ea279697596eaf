//! Segment self-motion optimisation of a 7-DoF arm: a Stage-2 alternative to
//! the per-waypoint pose optimiser ([`crate::pso::pose`], spec §4.8) that
//! keeps every waypoint *exactly* on its target and moves the arm only along
//! its one-dimensional self-motion manifold [NEW: not in the paper].
//!
//! Per segment (a path is several segments solved in order; segment `j`
//! starts from `q_s` = `q0` for `j = 0`, else the final configuration of the
//! previous segment's last waypoint):
//!
//! 1. **Nominal path**: DLS continuation `q_nom[i] = ik_dls(T_i, q_nom[i−1])`
//!    (`q_s` for the first waypoint) with [`SelfMotionConfig::nominal_ik`],
//!    exactly a loop of [`crate::ik::ik_dls`] (the no-optimiser ablation path).
//! 2. **Null vector** n(q) of the 6×7 Jacobian: the generalised cross product
//!    `n_k = (−1)^k det(J without column k)`, normalised
//!    ([`null_vector`]); near a singularity `(I − J⁺J) n_prev`. Signs are
//!    continued along every trace and across waypoints.
//! 3. **Grid**: from `q_nom[i]`, `steps` steps of length `step` along ±n,
//!    each projected back onto `T_i` by damping-free DLS (Newton) with the
//!    iterates clamped to the joint limits ([`grid`]). Grid index `J = steps`
//!    is the nominal, `J + σ·j` step `j` in direction σ = ±1. D (Eq. 26, or
//!    the configured [`Kind`]) at every point along the waypoint's direction.
//! 4. **Offset** of waypoint `i` along the manifold, in units of arc length
//!    of the trace: `s_i(c) = Σ_{k=1..K} c_k B_k(u_i)` with the Bernstein
//!    polynomials `B_k(u) = C(K,k) u^k (1−u)^(K−k)` of the waypoint's phase
//!    `u_i` (k ≥ 1, so `s(0) = 0`: a segment starts on its nominal branch).
//! 5. **Interpolation** of the grid at `g = s/step + J` (linear in q and D).
//! 6. **Objective** (minimised by the A-PSO of [`crate::pso`]):
//!    `−(mean_i D_i / D_ref − 1) + w_path (L(c)/L_nom − 1) + w_E (E(c)/E_nom − 1)`
//!    with the joint path length L and energy E = Σ‖Δq‖², or `1e3 + #invalid` when a waypoint leaves the grid.
//! 7. **Final**: the interpolated configurations are projected exactly onto
//!    their targets (c = 0, the nominal path, when no valid c was found).
//!
//! **Determinism.** Waypoints of a grid are traced independently (rayon above
//! [`PAR_THRESHOLD`] grid points) and the particles are evaluated serially, so
//! the result does not depend on the number of threads.

use nalgebra::{Matrix3, SMatrix, Vector3, Vector6};
use rayon::prelude::*;

use crate::check;
use crate::error::{GdilError, Result};
use crate::ik::{IkOptions, ik_dls_parts, log_rotation};
use crate::interrupt::Interrupt;
use crate::kinematics::{Chain, Frames, PAR_THRESHOLD};
use crate::manipulability::{self, Kind};
use crate::pso::pose::{Pose, pose_from_matrix, rotation_angle};
use crate::pso::{self, PsoConfig};

/// Degrees of freedom this module handles: 6 task dimensions + 1 redundant.
pub const DOF: usize = 7;

/// A joint configuration of the 7-DoF arm.
pub type Q = [f64; DOF];

/// Cost of a particle with `k` waypoints off the grid: `INVALID_COST + k`.
pub const INVALID_COST: f64 = 1e3;

/// Largest accepted `steps` (the grid has `2·steps + 1` points per waypoint).
pub const MAX_STEPS: usize = 10_000;

/// Largest accepted Bernstein degree `basis`.
pub const MAX_BASIS: usize = 32;

/// Tolerance of the rigid-transform check on the targets.
const RIGID_TOL: f64 = 1e-6;

/// Largest joint change of one projection iteration (rad, ∞-norm), as [`ik_dls`].
const PROJECT_MAX_STEP: f64 = 0.2;

/// Iterations of the final projection.
const FINAL_ITERS: usize = 50;

/// `‖n‖ / Π‖J rows‖` below which the Jacobian counts as singular.
const SINGULAR_RATIO: f64 = 1e-9;

/// Parameters (defaults are those of `gdil.robot.self_motion.SelfMotionConfig`).
#[derive(Debug, Clone, PartialEq)]
pub struct SelfMotionConfig {
    /// Step length along the unit null vector (rad).
    pub step: f64,
    /// Steps per direction J (the grid has 2J + 1 points per waypoint).
    pub steps: usize,
    /// A grid point is valid only this far (rad) inside the joint limits.
    pub limit_margin: f64,
    /// Number K of Bernstein coefficients.
    pub basis: usize,
    /// The search box of the coefficients is `[−bound, bound]^K` (rad).
    pub coefficient_bound: f64,
    /// Weight of the relative path-length term.
    pub path_weight: f64,
    /// Added to the nominal path length L_nom (rad), so short segments are
    /// not dominated by the path term (its square to E_nom).
    pub path_floor: f64,
    /// Weight of the relative path-energy term `E/E_nom − 1`, `E = Σ‖Δq‖²`:
    /// a glide spread over the segment barely changes E, a jump between two
    /// waypoints (a branch change near a singularity) multiplies it.
    pub energy_weight: f64,
    /// Manipulability measure (default D of Eq. 26).
    pub manipulability: Kind,
    /// Relative singular-value cutoff of the manipulability.
    pub rcond: f64,
    /// A-PSO parameters (the seed of segment j is `seed + j`).
    pub pso: PsoConfig,
    /// DLS options of the nominal path (those of `gdil.Robot.ik`).
    pub nominal_ik: IkOptions,
    /// Iterations of a grid projection.
    pub project_iters: usize,
    /// Position tolerance of a grid projection (m).
    pub project_position_tol: f64,
    /// Orientation tolerance of a grid projection (rad).
    pub project_orientation_tol: f64,
    /// Position tolerance of the final projection (m).
    pub final_position_tol: f64,
    /// Orientation tolerance of the final projection (rad).
    pub final_orientation_tol: f64,
    /// A final waypoint is `converged` below this position error (m)...
    pub position_tol: f64,
    /// ... and this orientation error (rad).
    pub orientation_tol: f64,
}

impl Default for SelfMotionConfig {
    fn default() -> Self {
        SelfMotionConfig {
            step: 0.1,
            steps: 12,
            limit_margin: 0.05,
            basis: 3,
            coefficient_bound: 1.5,
            path_weight: 0.3,
            path_floor: 0.1,
            energy_weight: 0.3,
            manipulability: Kind::Dynamic,
            rcond: manipulability::DEFAULT_RCOND,
            pso: PsoConfig::default(),
            nominal_ik: IkOptions::default(),
            project_iters: 20,
            project_position_tol: 1e-6,
            project_orientation_tol: 1e-5,
            final_position_tol: 1e-7,
            final_orientation_tol: 1e-7,
            position_tol: 1e-3,
            orientation_tol: 1e-2,
        }
    }
}

fn positive(arg: &'static str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(GdilError::invalid(
            arg,
            format!("must be finite and > 0, got {v}"),
        ))
    }
}

fn nonneg(arg: &'static str, v: f64) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(GdilError::invalid(
            arg,
            format!("must be finite and ≥ 0, got {v}"),
        ))
    }
}

impl SelfMotionConfig {
    /// Check every field's domain (errors name the field as in the Python dataclass).
    pub fn validate(&self) -> Result<()> {
        positive("step", self.step)?;
        if self.steps == 0 || self.steps > MAX_STEPS {
            return Err(GdilError::invalid(
                "steps",
                format!("must be in 1..={MAX_STEPS}, got {}", self.steps),
            ));
        }
        nonneg("limit_margin", self.limit_margin)?;
        if self.basis == 0 || self.basis > MAX_BASIS {
            return Err(GdilError::invalid(
                "basis",
                format!("must be in 1..={MAX_BASIS}, got {}", self.basis),
            ));
        }
        positive("coefficient_bound", self.coefficient_bound)?;
        nonneg("path_weight", self.path_weight)?;
        positive("path_floor", self.path_floor)?;
        nonneg("energy_weight", self.energy_weight)?;
        nonneg("rcond", self.rcond)?;
        self.pso.validate()?;
        let ik = &self.nominal_ik;
        nonneg("ik_damping", ik.damping)?;
        positive("ik_pos_tol", ik.pos_tol)?;
        positive("ik_rot_tol", ik.rot_tol)?;
        positive("ik_max_step", ik.max_step)?;
        nonneg("ik_rotation_weight", ik.rotation_weight)?;
        positive("project_position_tol", self.project_position_tol)?;
        positive("project_orientation_tol", self.project_orientation_tol)?;
        positive("final_position_tol", self.final_position_tol)?;
        positive("final_orientation_tol", self.final_orientation_tol)?;
        positive("position_tol", self.position_tol)?;
        positive("orientation_tol", self.orientation_tol)?;
        Ok(())
    }

    /// Grid points per waypoint, 2J + 1.
    pub fn width(&self) -> usize {
        2 * self.steps + 1
    }
}

/// Traces of the self-motion manifold at `m` waypoints ([`grid`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// Steps J per direction.
    pub steps: usize,
    /// m × (2J+1) × 7 configurations, row-major; index J is the nominal.
    pub q: Vec<f64>,
    /// m × (2J+1) manipulability values.
    pub d: Vec<f64>,
    /// m × (2J+1): projection converged, within the limit margin, and no
    /// earlier failure along the trace.
    pub valid: Vec<bool>,
}

impl Grid {
    fn width(&self) -> usize {
        2 * self.steps + 1
    }

    /// Configuration of grid point `j` of waypoint `i`.
    pub fn q_at(&self, i: usize, j: usize) -> Q {
        let k = (i * self.width() + j) * DOF;
        let mut q = [0.0; DOF];
        q.copy_from_slice(&self.q[k..k + DOF]);
        q
    }
}

/// Outcome of [`solve_path`], one entry per waypoint unless noted.
#[derive(Debug, Clone, PartialEq)]
pub struct PathSolution {
    /// n × 7 final configurations, row-major.
    pub q: Vec<f64>,
    /// Manipulability at the final configurations.
    pub manipulability: Vec<f64>,
    /// ‖p* − p‖ (m).
    pub position_error: Vec<f64>,
    /// Angle of R*ᵀR (rad).
    pub orientation_error: Vec<f64>,
    /// Both errors below `position_tol` / `orientation_tol`.
    pub converged: Vec<bool>,
    /// n × 7 nominal (DLS continuation) configurations.
    pub nominal: Vec<f64>,
    /// k × K coefficients used per segment (0 when no valid c was found).
    pub coefficients: Vec<f64>,
    /// Per segment: the objective at the coefficients used.
    pub cost: Vec<f64>,
    /// Per segment: the objective at c = 0 (the nominal branch).
    pub nominal_cost: Vec<f64>,
}

// ------------------------------------------------------------ kinematics

/// Row-major 6×7 Jacobian (linear rows first) and the end-effector pose.
#[inline]
fn jacobian(chain: &Chain, q: &Q) -> (SMatrix<f64, 6, DOF>, Matrix3<f64>, Vector3<f64>) {
    let mut buf = [0.0; 6 * DOF];
    let (r, p) = chain.eval_rows_any(q, Some(&mut buf), None);
    (SMatrix::<f64, 6, DOF>::from_row_slice(&buf), r, p)
}

/// Unit null vector of a 6×7 Jacobian: the generalised cross product of its
/// rows, `n_k = (−1)^k det(J without column k)` (then `J n = 0` by Laplace
/// expansion), normalised and oriented so that `n·prev ≥ 0`. When J is
/// (nearly) singular (`‖n‖ < 1e-9 Π‖rows‖`), `(I − J⁺J) prev` normalised
/// instead (`prev` itself if that vanishes too; e_1 without `prev`).
pub fn null_vector_of(j: &SMatrix<f64, 6, DOF>, prev: Option<&Q>) -> Q {
    let rows: [[f64; DOF]; 6] = std::array::from_fn(|r| std::array::from_fn(|c| j[(r, c)]));
    let dets = minor_dets(&rows);
    let mut n = [0.0; DOF];
    for (k, nk) in n.iter_mut().enumerate() {
        *nk = if k % 2 == 0 { dets[k] } else { -dets[k] };
    }
    let norm = n.iter().map(|v| v * v).sum::<f64>().sqrt();
    let scale: f64 = (0..6).map(|r| j.row(r).norm()).product();
    let mut out = if norm.is_finite() && norm > SINGULAR_RATIO * scale && norm > 0.0 {
        n.map(|v| v / norm)
    } else {
        singular_fallback(j, prev)
    };
    if let Some(p) = prev
        && dot(&out, p) < 0.0
    {
        out = out.map(|v| -v);
    }
    out
}

/// Determinant of a row-major 6×6 matrix, bit for bit `Matrix6::determinant`
/// of nalgebra 0.35 (an LU with partial pivoting, `LU::new` then
/// `LU::determinant`) without its generic views: the pivot is the first
/// largest |a_ri| (r ≥ i), a zero pivot column is skipped, the multipliers
/// are `a_ri · (1/pivot)`, the update `a_rk + (−a_ik)·c_r`, and the result
/// `Π u_ii` in order, negated for an odd number of row swaps. The reference
/// of [`minor_dets`] (tests only).
#[cfg(test)]
fn det6(mut a: [[f64; 6]; 6]) -> f64 {
    let mut odd = false;
    for i in 0..6 {
        let mut piv = i;
        let mut best = a[i][i].abs();
        for (r, row) in a.iter().enumerate().skip(i + 1) {
            let v = row[i].abs();
            if v > best {
                best = v;
                piv = r;
            }
        }
        let diag = a[piv][i];
        if diag == 0.0 {
            continue;
        }
        if piv != i {
            a.swap(i, piv);
            odd = !odd;
        }
        let inv = 1.0 / diag;
        let top = a[i];
        for row in a.iter_mut().skip(i + 1) {
            let c = row[i] * inv;
            for k in i + 1..6 {
                row[k] += -top[k] * c;
            }
        }
    }
    let mut res = 1.0;
    for (i, row) in a.iter().enumerate() {
        res *= row[i];
    }
    if odd { -res } else { res }
}

/// One LU step of [`det6`] on the columns `> col` of `a` (the pivot column
/// `col`, rows `i..`): returns whether the rows were swapped.
#[inline(always)]
fn lu_step<const W: usize>(a: &mut [[f64; W]; 6], i: usize, col: usize) -> bool {
    let mut piv = i;
    let mut best = a[i][col].abs();
    for (r, row) in a.iter().enumerate().skip(i + 1) {
        let v = row[col].abs();
        if v > best {
            best = v;
            piv = r;
        }
    }
    let diag = a[piv][col];
    if diag == 0.0 {
        return false;
    }
    let swapped = piv != i;
    if swapped {
        a.swap(i, piv);
    }
    let inv = 1.0 / diag;
    let top = a[i];
    for row in a.iter_mut().skip(i + 1) {
        let c = row[col] * inv;
        for k in col + 1..W {
            row[k] += -top[k] * c;
        }
    }
    swapped
}

/// The 7 determinants `det(J without column k)` of a row-major 6×7 matrix,
/// each bit for bit [`det6`] of its minor, with the elimination shared: the
/// first `k` LU steps of minor `k` pivot on columns `0..k` of J, which every
/// minor `k' ≥ k` shares (the pivots, swaps and multipliers depend only on
/// those columns, and each other column is updated element by element), so
/// they run once on the whole matrix and each minor continues from there.
fn minor_dets(j: &[[f64; DOF]; 6]) -> [f64; DOF] {
    let mut out = [0.0; DOF];
    // Shared prefix: `a` after k steps, its swap parity and Π u_ii so far.
    let mut a = *j;
    let mut odd = false;
    let mut prod = 1.0;
    for (k, o) in out.iter_mut().enumerate() {
        // Minor k: steps k..6 pivot on columns k+1..7.
        let mut b = a;
        let mut odd_b = odd;
        let mut res = prod;
        for i in k..6 {
            odd_b ^= lu_step(&mut b, i, i + 1);
            res *= b[i][i + 1];
        }
        *o = if odd_b { -res } else { res };
        if k < 6 {
            odd ^= lu_step(&mut a, k, k);
            prod *= a[k][k];
        }
    }
    out
}

/// `(I − J⁺J) prev`, normalised, at a singular J.
fn singular_fallback(j: &SMatrix<f64, 6, DOF>, prev: Option<&Q>) -> Q {
    let mut e1 = [0.0; DOF];
    e1[0] = 1.0;
    let Some(p) = prev else { return e1 };
    let pv = SMatrix::<f64, DOF, 1>::from_column_slice(p);
    let eps = 1e-10 * j.amax().max(1e-300);
    let Ok(pinv) = j.pseudo_inverse(eps) else {
        return *p;
    };
    let v = pv - pinv * (j * pv);
    let nv = v.norm();
    if nv.is_finite() && nv > 1e-12 {
        let mut out = [0.0; DOF];
        for (o, x) in out.iter_mut().zip(v.iter()) {
            *o = x / nv;
        }
        out
    } else {
        *p
    }
}

/// The unit null vector n(q) of the chain's Jacobian at `q` (see
/// [`null_vector_of`]). The chain must have 7 joints and `q` be finite.
pub fn null_vector(chain: &Chain, q: &[f64], prev: Option<&[f64]>) -> Result<Q> {
    check_chain(chain)?;
    chain.check_q(q)?;
    let qa = to_q(q);
    let prev = match prev {
        Some(p) => {
            check::finite_matrix("prev", p, 1, DOF)?;
            Some(to_q(p))
        }
        None => None,
    };
    Ok(null_vector_of(&jacobian(chain, &qa).0, prev.as_ref()))
}

#[inline]
fn dot(a: &Q, b: &Q) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn to_q(s: &[f64]) -> Q {
    let mut q = [0.0; DOF];
    for (o, v) in q.iter_mut().zip(s) {
        *o = *v;
    }
    q
}

/// Damping-free DLS (Newton) from `q` onto the target: at most `iters`
/// updates `Δq = Jᵀ(JJᵀ + 1e-12 I)⁻¹ e`, scaled to ‖Δq‖∞ ≤ 0.2, iterates
/// clamped to the joint limits; `q` is left at the best iterate (as
/// [`crate::ik::ik_dls`]). Returns, when both tolerances were met, the joint
/// frames at the final `q` (its last check), else `None`.
fn project(
    chain: &Chain,
    target: &Pose,
    q: &mut Q,
    iters: usize,
    pos_tol: f64,
    rot_tol: f64,
) -> Option<Frames<DOF>> {
    let (lo, hi) = (chain.lower(), chain.upper());
    for k in 0..DOF {
        q[k] = q[k].clamp(lo[k], hi[k]);
    }
    let mut best_q = *q;
    let mut best_score = f64::INFINITY;
    for it in 0..=iters {
        let frames = chain.frames_fixed_unchecked(q);
        let j = frames.jacobian();
        let (r, p) = (frames.rotation, frames.translation);
        let ep = target.translation - p;
        let er = log_rotation(&(target.rotation * r.transpose()));
        let (pe, oe) = (ep.norm(), er.norm());
        let ok = pe < pos_tol && oe < rot_tol;
        if ok {
            // The best iterate (every earlier one failed a tolerance).
            return Some(frames);
        }
        let score = pe + oe;
        if score < best_score {
            best_score = score;
            best_q = *q;
        }
        if it == iters || !score.is_finite() {
            break;
        }
        let e = Vector6::new(ep.x, ep.y, ep.z, er.x, er.y, er.z);
        let mut a = j * j.transpose();
        for i in 0..6 {
            a[(i, i)] += 1e-12;
        }
        let Some(ch) = a.cholesky() else { break };
        let dq = j.transpose() * ch.solve(&e);
        let big = dq.amax();
        let scale = if big > PROJECT_MAX_STEP {
            PROJECT_MAX_STEP / big
        } else {
            1.0
        };
        for k in 0..DOF {
            q[k] = (q[k] + scale * dq[k]).clamp(lo[k], hi[k]);
        }
    }
    *q = best_q;
    None
}

/// Manipulability of `kind` at `q` along the unit direction `dir`.
fn manip_at(chain: &Chain, q: &Q, dir: &Vector3<f64>, cfg: &SelfMotionConfig) -> Result<f64> {
    let st = chain.evaluate_fixed_unchecked::<DOF>(q);
    manipulability::of_state(
        &st.jacobian,
        &st.mass,
        Some(dir),
        cfg.manipulability,
        cfg.rcond,
    )
}

/// [`manip_at`] from the frames of a forward pass at `q` and their Jacobian
/// `jac` (the same values, bit for bit, without a second forward pass).
fn manip_of(
    chain: &Chain,
    frames: &Frames<DOF>,
    jac: &SMatrix<f64, 6, DOF>,
    dir: &Vector3<f64>,
    cfg: &SelfMotionConfig,
) -> Result<f64> {
    manipulability::of_state(
        jac,
        &frames.mass(chain),
        Some(dir),
        cfg.manipulability,
        cfg.rcond,
    )
}

// ------------------------------------------------------------ validation

fn check_chain(chain: &Chain) -> Result<()> {
    if chain.dof() != DOF {
        return Err(GdilError::invalid(
            "chain",
            format!(
                "self-motion needs one redundant degree of freedom (6 + 1 = {DOF} joints), \
                 got a chain of {} joints",
                chain.dof()
            ),
        ));
    }
    Ok(())
}

/// Targets (n × 4 × 4 rigid) and directions (n × 3, non-zero) → poses and
/// unit directions.
fn check_waypoints(targets: &[f64], directions: &[f64]) -> Result<(Vec<Pose>, Vec<Vector3<f64>>)> {
    if !targets.len().is_multiple_of(16) || targets.is_empty() {
        return Err(GdilError::Shape {
            arg: "targets",
            expected: "(n, 4, 4) with n ≥ 1".into(),
            got: format!("{} values", targets.len()),
        });
    }
    let n = targets.len() / 16;
    check::finite("targets", targets)?;
    let poses = targets
        .chunks_exact(16)
        .enumerate()
        .map(|(i, m)| {
            pose_from_matrix("targets", m, RIGID_TOL)
                .map_err(|e| e.within(format_args!("waypoint {i}")))
        })
        .collect::<Result<Vec<_>>>()?;
    check::finite_matrix("directions", directions, n, 3)?;
    let dirs = directions
        .chunks_exact(3)
        .enumerate()
        .map(|(i, p)| {
            manipulability::unit_direction("directions", &Vector3::new(p[0], p[1], p[2]))
                .map_err(|e| e.within(format_args!("waypoint {i}")))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok((poses, dirs))
}

/// `[lower + margin, upper − margin]`, non-empty in every joint.
fn inner_limits(chain: &Chain, margin: f64) -> Result<(Q, Q)> {
    let mut lo = [0.0; DOF];
    let mut hi = [0.0; DOF];
    for k in 0..DOF {
        lo[k] = chain.lower()[k] + margin;
        hi[k] = chain.upper()[k] - margin;
        if lo[k] > hi[k] {
            return Err(GdilError::invalid(
                "limit_margin",
                format!("{margin} rad leaves no range in joint {k}"),
            ));
        }
    }
    Ok((lo, hi))
}

// ------------------------------------------------------------ grid

/// Unit null vectors at the nominal configurations, sign-continued from
/// `prev` (or, without it, with the first one's largest-magnitude component
/// positive).
fn nominal_null_vectors(chain: &Chain, q_nom: &[Q], prev: Option<Q>) -> Vec<Q> {
    let mut out: Vec<Q> = Vec::with_capacity(q_nom.len());
    let mut last = prev;
    for q in q_nom {
        let mut n = null_vector_of(&jacobian(chain, q).0, last.as_ref());
        if last.is_none() {
            let big = n
                .iter()
                .copied()
                .fold(0.0_f64, |m, v| if v.abs() > m.abs() { v } else { m });
            if big < 0.0 {
                n = n.map(|v| -v);
            }
        }
        last = Some(n);
        out.push(n);
    }
    out
}

/// Trace one waypoint's manifold into its grid rows (`w = 2J+1` points).
#[allow(clippy::too_many_arguments)]
fn trace_waypoint(
    chain: &Chain,
    target: &Pose,
    dir: &Vector3<f64>,
    q_nom: &Q,
    n0: &Q,
    (lo_m, hi_m): (&Q, &Q),
    cfg: &SelfMotionConfig,
    out_q: &mut [f64],
    out_d: &mut [f64],
    out_v: &mut [bool],
) -> Result<()> {
    let jn = cfg.steps;
    let (lo, hi) = (chain.lower(), chain.upper());
    let within = |q: &Q| (0..DOF).all(|k| q[k] >= lo_m[k] && q[k] <= hi_m[k]);
    let mut put = |idx: usize, q: &Q, d: f64, valid: bool| {
        out_q[idx * DOF..(idx + 1) * DOF].copy_from_slice(q);
        out_d[idx] = d;
        out_v[idx] = valid;
    };
    // One forward pass per grid point serves its D and the next null vector:
    // the projection's converged check is at the point itself.
    let f_nom = chain.frames_fixed_unchecked(q_nom);
    let j_nom = f_nom.jacobian();
    put(
        jn,
        q_nom,
        manip_of(chain, &f_nom, &j_nom, dir, cfg)?,
        within(q_nom),
    );
    for sigma in [1.0_f64, -1.0] {
        let mut q = *q_nom;
        let mut jac = j_nom;
        let mut n_prev = n0.map(|v| sigma * v);
        // D of the point where the trace died (its q repeats to the end).
        let mut dead: Option<f64> = None;
        for j in 1..=jn {
            let idx = if sigma > 0.0 { jn + j } else { jn - j };
            if let Some(d) = dead {
                put(idx, &q, d, false);
                continue;
            }
            let n = null_vector_of(&jac, Some(&n_prev));
            for k in 0..DOF {
                q[k] += cfg.step * n[k];
            }
            let frames = project(
                chain,
                target,
                &mut q,
                cfg.project_iters,
                cfg.project_position_tol,
                cfg.project_orientation_tol,
            );
            n_prev = n;
            let clamped = (0..DOF).any(|k| q[k] <= lo[k] || q[k] >= hi[k]);
            match frames {
                Some(f) if !clamped => {
                    jac = f.jacobian();
                    put(idx, &q, manip_of(chain, &f, &jac, dir, cfg)?, within(&q));
                }
                _ => {
                    let d = manip_at(chain, &q, dir, cfg)?;
                    dead = Some(d);
                    put(idx, &q, d, false);
                }
            }
        }
    }
    Ok(())
}

/// Grid of `q_nom.len()` waypoints; rayon over waypoints above
/// [`PAR_THRESHOLD`] grid points (bit-identical either way).
#[allow(clippy::too_many_arguments)]
fn build_grid(
    chain: &Chain,
    poses: &[Pose],
    dirs: &[Vector3<f64>],
    q_nom: &[Q],
    n0: &[Q],
    cfg: &SelfMotionConfig,
    intr: &dyn Interrupt,
) -> Result<Grid> {
    let m = q_nom.len();
    let w = cfg.width();
    let (lo_m, hi_m) = inner_limits(chain, cfg.limit_margin)?;
    let mut g = Grid {
        steps: cfg.steps,
        q: vec![0.0; m * w * DOF],
        d: vec![0.0; m * w],
        valid: vec![false; m * w],
    };
    let run = |i: usize, ((oq, od), ov): ((&mut [f64], &mut [f64]), &mut [bool])| {
        intr.check()?;
        trace_waypoint(
            chain,
            &poses[i],
            &dirs[i],
            &q_nom[i],
            &n0[i],
            (&lo_m, &hi_m),
            cfg,
            oq,
            od,
            ov,
        )
    };
    if m * w >= PAR_THRESHOLD && m > 1 {
        g.q.par_chunks_mut(w * DOF)
            .zip(g.d.par_chunks_mut(w))
            .zip(g.valid.par_chunks_mut(w))
            .enumerate()
            .try_for_each(|(i, x)| run(i, x))?;
    } else {
        for (i, x) in
            g.q.chunks_mut(w * DOF)
                .zip(g.d.chunks_mut(w))
                .zip(g.valid.chunks_mut(w))
                .enumerate()
        {
            run(i, x)?;
        }
    }
    Ok(g)
}

/// The self-motion grid of step 3 alone: for every waypoint, `2J+1`
/// configurations on the manifold of `targets[i]` through `q_nominal[i]`
/// (n × 7), their manipulability along `directions[i]` and validity. The
/// nominal null vectors are sign-continued over the waypoints (the first has
/// its largest component positive). `intr` is polled every waypoint.
pub fn grid(
    chain: &Chain,
    targets: &[f64],
    directions: &[f64],
    q_nominal: &[f64],
    cfg: &SelfMotionConfig,
    intr: &dyn Interrupt,
) -> Result<Grid> {
    check_chain(chain)?;
    cfg.validate()?;
    let (poses, dirs) = check_waypoints(targets, directions)?;
    let n = poses.len();
    check::finite_matrix("q_nominal", q_nominal, n, DOF)?;
    let q_nom: Vec<Q> = q_nominal.chunks_exact(DOF).map(to_q).collect();
    let n0 = nominal_null_vectors(chain, &q_nom, None);
    build_grid(chain, &poses, &dirs, &q_nom, &n0, cfg, intr)
}

// ------------------------------------------------------------ objective

/// Bernstein basis without B_0: row i holds `C(K,k) u_i^k (1−u_i)^(K−k)`, k = 1..K.
fn bernstein(phase: &[f64], k_deg: usize) -> Vec<f64> {
    let mut binom = Vec::with_capacity(k_deg + 1);
    let mut c = 1.0_f64;
    binom.push(c);
    for k in 1..=k_deg {
        c = c * (k_deg + 1 - k) as f64 / k as f64;
        binom.push(c);
    }
    let mut b = Vec::with_capacity(phase.len() * k_deg);
    for &u in phase {
        for (k, c) in binom.iter().enumerate().skip(1) {
            b.push(c * u.powi(k as i32) * (1.0 - u).powi((k_deg - k) as i32));
        }
    }
    b
}

/// One segment's objective (step 6) over its grid.
struct Objective<'a> {
    grid: &'a Grid,
    basis: &'a [f64],
    k_deg: usize,
    q_s: Q,
    step: f64,
    d_ref: f64,
    l_nom: f64,
    path_weight: f64,
    e_nom: f64,
    energy_weight: f64,
}

impl Objective<'_> {
    /// Grid interpolation of waypoint `i` at offset `s` (step 5): (q, D), or
    /// `None` off the grid or next to an invalid point.
    #[inline]
    fn interp(&self, i: usize, s: f64) -> Option<(Q, f64)> {
        let (a, f) = self.locate(i, s)?;
        let (qa, qb) = (
            &self.grid.q[a * DOF..(a + 1) * DOF],
            &self.grid.q[(a + 1) * DOF..(a + 2) * DOF],
        );
        let mut q = [0.0; DOF];
        for k in 0..DOF {
            q[k] = (1.0 - f) * qa[k] + f * qb[k];
        }
        Some((q, (1.0 - f) * self.grid.d[a] + f * self.grid.d[a + 1]))
    }

    /// Grid cell of waypoint `i` at offset `s`: the flat index `a` of its
    /// lower point and the fraction `f` towards `a + 1`, or `None` off the
    /// grid or next to an invalid point.
    #[inline]
    fn locate(&self, i: usize, s: f64) -> Option<(usize, f64)> {
        let jn = self.grid.steps;
        let w = 2 * jn + 1;
        let g = s / self.step + jn as f64;
        if !(g >= 0.0 && g <= (2 * jn) as f64) {
            return None;
        }
        // g ≥ 0, so truncation is the floor.
        let i0 = (g as usize).min(2 * jn - 1);
        let f = g - i0 as f64;
        let a = i * w + i0;
        if !(self.grid.valid[a] && self.grid.valid[a + 1]) {
            return None;
        }
        Some((a, f))
    }

    fn offset(&self, i: usize, c: &[f64]) -> f64 {
        let row = &self.basis[i * self.k_deg..(i + 1) * self.k_deg];
        row.iter().zip(c).map(|(b, x)| b * x).sum()
    }

    fn m(&self) -> usize {
        self.basis.len() / self.k_deg
    }

    /// `−(mean D / D_ref − 1) + w_path (L/L_nom − 1) + w_E (E/E_nom − 1)`,
    /// or `1e3 + #invalid`.
    fn cost(&self, c: &[f64]) -> f64 {
        let m = self.m();
        let mut invalid = 0usize;
        let mut d_sum = 0.0;
        let mut len = 0.0;
        let mut energy = 0.0;
        let mut prev = self.q_s;
        for i in 0..m {
            let s = self.offset(i, c);
            if invalid > 0 {
                // Past the first invalid waypoint only the count matters.
                if self.locate(i, s).is_none() {
                    invalid += 1;
                }
                continue;
            }
            match self.interp(i, s) {
                None => invalid += 1,
                Some((q, d)) => {
                    let l = dist(&q, &prev);
                    d_sum += d;
                    len += l;
                    energy += l * l;
                    prev = q;
                }
            }
        }
        if invalid > 0 {
            return INVALID_COST + invalid as f64;
        }
        -(d_sum / m as f64 / self.d_ref - 1.0)
            + self.path_weight * (len / self.l_nom - 1.0)
            + self.energy_weight * (energy / self.e_nom - 1.0)
    }
}

#[inline]
fn dist(a: &Q, b: &Q) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

// ------------------------------------------------------------ path

/// Validated segment boundaries: `[start, end)` per segment.
fn segments(segment_starts: &[usize], n: usize) -> Result<Vec<(usize, usize)>> {
    if segment_starts.first() != Some(&0) {
        return Err(GdilError::invalid(
            "segment_starts",
            format!("must be non-empty and start at 0, got {segment_starts:?}"),
        ));
    }
    if let Some(w) = segment_starts.windows(2).find(|w| w[1] <= w[0]) {
        return Err(GdilError::invalid(
            "segment_starts",
            format!("must be strictly increasing, got {} then {}", w[0], w[1]),
        ));
    }
    if let Some(&last) = segment_starts.last()
        && last >= n
    {
        return Err(GdilError::invalid(
            "segment_starts",
            format!("every start must be < the number of waypoints {n}, got {last}"),
        ));
    }
    Ok(segment_starts
        .iter()
        .enumerate()
        .map(|(j, &s)| (s, segment_starts.get(j + 1).copied().unwrap_or(n)))
        .collect())
}

/// Solve a path of `n` waypoints segment after segment (module docs, steps
/// 1–8): `targets` n × 4 × 4 rigid poses, `directions` n × 3 non-zero (p_ee
/// of D, Eq. 26), `q0` (7,), `phase` n values in [0, 1], `segment_starts`
/// strictly increasing from 0. `intr` is polled every waypoint of a grid and
/// every A-PSO iteration.
#[allow(clippy::too_many_arguments)]
pub fn solve_path(
    chain: &Chain,
    targets: &[f64],
    directions: &[f64],
    q0: &[f64],
    phase: &[f64],
    segment_starts: &[usize],
    cfg: &SelfMotionConfig,
    intr: &dyn Interrupt,
) -> Result<PathSolution> {
    check_chain(chain)?;
    cfg.validate()?;
    let (poses, dirs) = check_waypoints(targets, directions)?;
    let n = poses.len();
    check::finite_matrix("q0", q0, 1, DOF)?;
    check::finite_matrix("phase", phase, n, 1)?;
    if let Some(i) = phase.iter().position(|u| !(0.0..=1.0).contains(u)) {
        return Err(GdilError::invalid(
            "phase",
            format!("must lie in [0, 1], got {} at waypoint {i}", phase[i]),
        ));
    }
    let segs = segments(segment_starts, n)?;
    inner_limits(chain, cfg.limit_margin)?;
    let k_deg = cfg.basis;

    let mut out = PathSolution {
        q: Vec::with_capacity(n * DOF),
        manipulability: Vec::with_capacity(n),
        position_error: Vec::with_capacity(n),
        orientation_error: Vec::with_capacity(n),
        converged: Vec::with_capacity(n),
        nominal: Vec::with_capacity(n * DOF),
        coefficients: Vec::with_capacity(segs.len() * k_deg),
        cost: Vec::with_capacity(segs.len()),
        nominal_cost: Vec::with_capacity(segs.len()),
    };
    let mut q_s = to_q(q0);
    let mut n_last: Option<Q> = None;
    for (j, &(a, b)) in segs.iter().enumerate() {
        // 1. Nominal path: DLS continuation.
        let mut q_nom: Vec<Q> = Vec::with_capacity(b - a);
        let mut warm = q_s;
        for pose in &poses[a..b] {
            intr.check()?;
            let r = ik_dls_parts(
                chain,
                &pose.rotation,
                &pose.translation,
                &warm,
                &cfg.nominal_ik,
            )?;
            warm = to_q(&r.q);
            q_nom.push(warm);
        }
        // 2–3. Null vectors and grid.
        let n0 = nominal_null_vectors(chain, &q_nom, n_last);
        n_last = n0.last().copied();
        let grid = build_grid(chain, &poses[a..b], &dirs[a..b], &q_nom, &n0, cfg, intr)?;
        // 4–6. Objective.
        let w = cfg.width();
        let m = b - a;
        let d_nom: f64 = (0..m).map(|i| grid.d[i * w + cfg.steps]).sum::<f64>() / m as f64;
        let (mut l_nom, mut e_nom) = (0.0, 0.0);
        let mut prev = q_s;
        for q in &q_nom {
            let l = dist(q, &prev);
            l_nom += l;
            e_nom += l * l;
            prev = *q;
        }
        let basis = bernstein(&phase[a..b], k_deg);
        let obj = Objective {
            grid: &grid,
            basis: &basis,
            k_deg,
            q_s,
            step: cfg.step,
            d_ref: if d_nom > 0.0 { d_nom } else { 1.0 },
            l_nom: l_nom + cfg.path_floor,
            path_weight: cfg.path_weight,
            e_nom: e_nom + cfg.path_floor * cfg.path_floor,
            energy_weight: cfg.energy_weight,
        };
        // 7. A-PSO, particles evaluated serially.
        let pso_cfg = PsoConfig {
            seed: cfg.pso.seed.wrapping_add(j as u64),
            parallel_threshold: usize::MAX,
            ..cfg.pso.clone()
        };
        let lower = vec![-cfg.coefficient_bound; k_deg];
        let upper = vec![cfg.coefficient_bound; k_deg];
        let zero = vec![0.0; k_deg];
        let best = pso::minimize(|c| obj.cost(c), &lower, &upper, &zero, &pso_cfg, intr)?;
        let c0_cost = obj.cost(&zero);
        let use_best = best.fitness < INVALID_COST;
        let c = if use_best { best.x } else { zero };
        out.cost.push(if use_best { best.fitness } else { c0_cost });
        out.nominal_cost.push(c0_cost);
        // 8. Final projection.
        for (i, pose) in poses[a..b].iter().enumerate() {
            let mut q = if use_best {
                obj.interp(i, obj.offset(i, &c))
                    .map_or(q_nom[i], |(q, _)| q)
            } else {
                q_nom[i]
            };
            let frames = project(
                chain,
                pose,
                &mut q,
                FINAL_ITERS,
                cfg.final_position_tol,
                cfg.final_orientation_tol,
            );
            let (r, p, d) = match frames {
                Some(f) => (
                    f.rotation,
                    f.translation,
                    manip_of(chain, &f, &f.jacobian(), &dirs[a + i], cfg)?,
                ),
                None => {
                    let (r, p) = chain.fk_parts(&q)?;
                    (r, p, manip_at(chain, &q, &dirs[a + i], cfg)?)
                }
            };
            let pe = (pose.translation - p).norm();
            let oe = rotation_angle(&(pose.rotation.transpose() * r));
            out.q.extend_from_slice(&q);
            out.manipulability.push(d);
            out.position_error.push(pe);
            out.orientation_error.push(oe);
            out.converged
                .push(pe < cfg.position_tol && oe < cfg.orientation_tol);
            q_s = q;
        }
        for q in &q_nom {
            out.nominal.extend_from_slice(q);
        }
        out.coefficients.extend_from_slice(&c);
    }
    Ok(out)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::interrupt::Never;
    use crate::kinematics::write_pose;
    use crate::panda;
    use nalgebra::Rotation3;

    /// A straight top-down line of `n` waypoints around (0.5, 0, 0.3).
    fn line(n: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let r = *Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI).matrix();
        let mut t = vec![0.0; 16 * n];
        let mut d = Vec::new();
        let mut u = Vec::new();
        for i in 0..n {
            let s = i as f64 / (n - 1).max(1) as f64;
            let p = Vector3::new(0.45 + 0.1 * s, -0.15 + 0.3 * s, 0.3 + 0.05 * s);
            write_pose(&r, &p, &mut t[16 * i..16 * (i + 1)]);
            d.extend_from_slice(&[0.0, 1.0, 0.0]);
            u.push(s);
        }
        (t, d, u)
    }

    fn q0() -> Vec<f64> {
        vec![0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785]
    }

    #[test]
    fn null_vector_is_unit_and_in_the_kernel() {
        let ch = panda::chain().unwrap();
        for q in [
            panda::Q_HOME.to_vec(),
            q0(),
            vec![0.3, 0.2, -0.4, -1.5, 0.6, 1.2, -0.3],
        ] {
            let n = null_vector(&ch, &q, None).unwrap();
            let j = ch.jacobian(&q).unwrap();
            let nn = (0..7).map(|k| n[k] * n[k]).sum::<f64>().sqrt();
            assert!((nn - 1.0).abs() < 1e-12);
            for r in 0..6 {
                let v: f64 = (0..7).map(|k| j[(r, k)] * n[k]).sum();
                assert!(v.abs() < 1e-10, "row {r}: {v}");
            }
            let neg = n.map(|v| -v);
            let m = null_vector(&ch, &q, Some(&neg)).unwrap();
            assert!(dot(&m, &neg) > 0.0);
        }
        // Fallback at a singular Jacobian (two equal columns, rank 5).
        let mut j = SMatrix::<f64, 6, 7>::from_fn(|r, c| ((r * 7 + c) as f64 * 0.37).sin());
        for r in 0..6 {
            j[(r, 1)] = j[(r, 0)];
        }
        let prev = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let n = null_vector_of(&j, Some(&prev));
        let jn = j * SMatrix::<f64, 7, 1>::from_column_slice(&n);
        assert!(jn.norm() < 1e-8);
        assert!((dot(&n, &n) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn grid_points_reach_their_targets() {
        let ch = panda::chain().unwrap();
        let (t, d, _) = line(5);
        let cfg = SelfMotionConfig::default();
        let mut qn = Vec::new();
        let mut w = q0();
        for i in 0..5 {
            let tgt = pose_from_matrix("t", &t[16 * i..16 * (i + 1)], 1e-6).unwrap();
            let r =
                ik_dls_parts(&ch, &tgt.rotation, &tgt.translation, &w, &cfg.nominal_ik).unwrap();
            w = r.q.clone();
            qn.extend_from_slice(&r.q);
        }
        let g = grid(&ch, &t, &d, &qn, &cfg, &Never).unwrap();
        let wd = cfg.width();
        assert_eq!(g.q.len(), 5 * wd * 7);
        let mut n_valid = 0;
        for i in 0..5 {
            let tgt = pose_from_matrix("t", &t[16 * i..16 * (i + 1)], 1e-6).unwrap();
            assert_eq!(g.q_at(i, cfg.steps).as_slice(), &qn[7 * i..7 * (i + 1)]);
            for j in 0..wd {
                if !g.valid[i * wd + j] || j == cfg.steps {
                    continue;
                }
                n_valid += 1;
                let q = g.q_at(i, j);
                let (r, p) = ch.fk_parts(&q).unwrap();
                assert!((p - tgt.translation).norm() < 1e-5);
                assert!(rotation_angle(&(tgt.rotation.transpose() * r)) < 1e-4);
                for (k, v) in q.iter().enumerate() {
                    assert!(*v >= ch.lower()[k] + 0.05 && *v <= ch.upper()[k] - 0.05);
                }
                assert!(g.d[i * wd + j] > 0.0);
            }
            // Once a trace has failed, everything beyond it is invalid or
            // merely outside the margin; consecutive points are one step apart.
            for j in cfg.steps + 1..wd {
                if g.valid[i * wd + j] && g.valid[i * wd + j - 1] {
                    let dq = dist(&g.q_at(i, j), &g.q_at(i, j - 1));
                    assert!(dq < 2.0 * cfg.step, "{dq}");
                }
            }
        }
        assert!(n_valid > 20, "{n_valid}");
    }

    fn small_cfg() -> SelfMotionConfig {
        SelfMotionConfig {
            pso: PsoConfig {
                n_particles: 30,
                max_iter: 40,
                ..PsoConfig::default()
            },
            ..SelfMotionConfig::default()
        }
    }

    #[test]
    fn path_nominal_matches_ik_and_optimum_not_worse() {
        let ch = panda::chain().unwrap();
        let n = 20;
        let (t, d, u) = line(n);
        let cfg = small_cfg();
        let sol = solve_path(&ch, &t, &d, &q0(), &u, &[0], &cfg, &Never).unwrap();
        // Nominal = sequential ik_dls.
        let mut w = q0();
        for i in 0..n {
            let tgt = pose_from_matrix("t", &t[16 * i..16 * (i + 1)], 1e-6).unwrap();
            let r =
                ik_dls_parts(&ch, &tgt.rotation, &tgt.translation, &w, &cfg.nominal_ik).unwrap();
            assert_eq!(&sol.nominal[7 * i..7 * (i + 1)], r.q.as_slice());
            w = r.q;
        }
        assert!(sol.cost[0] <= sol.nominal_cost[0]);
        for i in 0..n {
            assert!(sol.converged[i]);
            assert!(sol.position_error[i] < 1e-6, "{}", sol.position_error[i]);
            for k in 0..7 {
                let q = sol.q[7 * i + k];
                assert!(q >= ch.lower()[k] && q <= ch.upper()[k]);
            }
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let d_nom = ch
            .manipulability_batch(&sol.nominal, Some(&d), Kind::Dynamic, 1e-6)
            .unwrap();
        assert!(mean(&sol.manipulability) >= mean(&d_nom) - 1e-9);
    }

    #[test]
    fn multi_segment_is_deterministic_across_thread_counts() {
        let ch = panda::chain().unwrap();
        let n = 24;
        let (t, d, _) = line(n);
        let starts = [0usize, 8, 16];
        let mut u = vec![0.0; n];
        for (j, &s) in starts.iter().enumerate() {
            let e = starts.get(j + 1).copied().unwrap_or(n);
            for (i, ui) in u.iter_mut().enumerate().take(e).skip(s) {
                *ui = (i - s) as f64 / (e - s - 1) as f64;
            }
        }
        let cfg = small_cfg();
        let a = solve_path(&ch, &t, &d, &q0(), &u, &starts, &cfg, &Never).unwrap();
        let b = solve_path(&ch, &t, &d, &q0(), &u, &starts, &cfg, &Never).unwrap();
        assert_eq!(a, b);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let c = pool
            .install(|| solve_path(&ch, &t, &d, &q0(), &u, &starts, &cfg, &Never))
            .unwrap();
        assert_eq!(a, c);
        assert_eq!(a.coefficients.len(), 3 * cfg.basis);
        for s in 0..3 {
            assert!(a.cost[s] <= a.nominal_cost[s]);
        }
        // Segment 1 starts from segment 0's final configuration.
        let q_s = &a.q[7 * 7..8 * 7];
        let tgt = pose_from_matrix("t", &t[16 * 8..16 * 9], 1e-6).unwrap();
        let r = ik_dls_parts(&ch, &tgt.rotation, &tgt.translation, q_s, &cfg.nominal_ik).unwrap();
        assert_eq!(&a.nominal[8 * 7..9 * 7], r.q.as_slice());
        // Grid on the parallel path vs a 1-thread pool.
        let g1 = grid(&ch, &t, &d, &a.nominal, &cfg, &Never).unwrap();
        let g2 = pool
            .install(|| grid(&ch, &t, &d, &a.nominal, &cfg, &Never))
            .unwrap();
        assert_eq!(g1, g2);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let ch = panda::chain().unwrap();
        let (t, d, u) = line(4);
        let cfg = small_cfg();
        let run =
            |t: &[f64], d: &[f64], q: &[f64], u: &[f64], s: &[usize], c: &SelfMotionConfig| {
                solve_path(&ch, t, d, q, u, s, c, &Never)
            };
        let inv = |r: Result<PathSolution>, field: &str| match r {
            Err(GdilError::InvalidInput { arg, .. }) => assert_eq!(arg, field),
            other => panic!("{field}: {other:?}"),
        };
        inv(run(&t, &d, &q0(), &u, &[1], &cfg), "segment_starts");
        inv(run(&t, &d, &q0(), &u, &[], &cfg), "segment_starts");
        inv(run(&t, &d, &q0(), &u, &[0, 2, 2], &cfg), "segment_starts");
        inv(run(&t, &d, &q0(), &u, &[0, 4], &cfg), "segment_starts");
        let mut bu = u.clone();
        bu[1] = 1.5;
        inv(run(&t, &d, &q0(), &bu, &[0], &cfg), "phase");
        let mut bd = d.clone();
        bd[3..6].copy_from_slice(&[0.0, 0.0, 0.0]);
        inv(run(&t, &bd, &q0(), &u, &[0], &cfg), "directions");
        let mut bt = t.clone();
        bt[1] = 0.5;
        inv(run(&bt, &d, &q0(), &u, &[0], &cfg), "targets");
        let mut nt = t.clone();
        nt[5] = f64::NAN;
        assert!(matches!(
            run(&nt, &d, &q0(), &u, &[0], &cfg),
            Err(GdilError::NonFinite { .. })
        ));
        let mut nq = q0();
        nq[2] = f64::NAN;
        assert!(matches!(
            run(&t, &d, &nq, &u, &[0], &cfg),
            Err(GdilError::NonFinite { .. })
        ));
        assert!(matches!(
            run(&t, &d, &q0()[..6], &u, &[0], &cfg),
            Err(GdilError::Shape { .. })
        ));
        assert!(matches!(
            run(&t, &d[..9], &q0(), &u, &[0], &cfg),
            Err(GdilError::Shape { .. })
        ));
        for (field, c) in [
            (
                "step",
                SelfMotionConfig {
                    step: 0.0,
                    ..cfg.clone()
                },
            ),
            (
                "steps",
                SelfMotionConfig {
                    steps: 0,
                    ..cfg.clone()
                },
            ),
            (
                "basis",
                SelfMotionConfig {
                    basis: 0,
                    ..cfg.clone()
                },
            ),
            (
                "path_floor",
                SelfMotionConfig {
                    path_floor: -1.0,
                    ..cfg.clone()
                },
            ),
            (
                "limit_margin",
                SelfMotionConfig {
                    limit_margin: 2.0,
                    ..cfg.clone()
                },
            ),
        ] {
            inv(run(&t, &d, &q0(), &u, &[0], &c), field);
        }
        // Wrong dof.
        let mut joints = ch.joints().to_vec();
        joints.pop();
        let (er, et) = ch.ee_offset();
        let ch6 = Chain::new(joints, er, et).unwrap();
        match solve_path(&ch6, &t, &d, &q0()[..6], &u, &[0], &cfg, &Never) {
            Err(GdilError::InvalidInput { arg, msg }) => {
                assert_eq!(arg, "chain");
                assert!(msg.contains("redundant"));
            }
            other => panic!("{other:?}"),
        }
        assert!(grid(&ch6, &t, &d, &[0.0; 24], &cfg, &Never).is_err());
        assert!(matches!(
            grid(&ch, &t, &d, &[0.0; 27], &cfg, &Never),
            Err(GdilError::Shape { .. })
        ));
        // Interrupt.
        let stop = || true;
        assert!(matches!(
            solve_path(&ch, &t, &d, &q0(), &u, &[0], &cfg, &stop),
            Err(GdilError::Interrupted)
        ));
    }

    #[test]
    fn det6_is_nalgebras_determinant_bit_for_bit() {
        use nalgebra::Matrix6;
        let mut x = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for t in 0..2000 {
            let mut m = Matrix6::from_fn(|_, _| next());
            match t % 5 {
                // Ties of |pivot|, a zero column, a zero row, rank deficiency.
                1 => m[(3, 0)] = -m[(0, 0)],
                2 => m.column_mut(2).fill(0.0),
                3 => m.row_mut(4).fill(0.0),
                4 => {
                    let c = m.column(1).into_owned();
                    m.set_column(5, &(c * 3.0));
                }
                _ => {}
            }
            let a: [[f64; 6]; 6] = std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]));
            assert_eq!(det6(a).to_bits(), m.determinant().to_bits(), "case {t}");
        }
    }

    #[test]
    fn minor_dets_are_det6_of_each_minor_bit_for_bit() {
        let mut x = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for t in 0..3000 {
            let mut j: [[f64; 7]; 6] = std::array::from_fn(|_| std::array::from_fn(|_| next()));
            let c = t % 7;
            match (t / 7) % 6 {
                // Ties of |pivot|, a zero column, a zero row, dependent
                // columns, small integers (exact cancellations, signed zeros).
                1 => j[3][c] = -j[0][c],
                2 => (0..6).for_each(|r| j[r][c] = 0.0),
                3 => j[t % 6] = [0.0; 7],
                4 => (0..6).for_each(|r| j[r][(c + 1) % 7] = 2.0 * j[r][c]),
                5 => j.iter_mut().flatten().for_each(|v| *v = (*v * 3.0).round()),
                _ => {}
            }
            let dets = minor_dets(&j);
            for (k, d) in dets.iter().enumerate() {
                let m: [[f64; 6]; 6] = std::array::from_fn(|r| {
                    std::array::from_fn(|cc| j[r][if cc < k { cc } else { cc + 1 }])
                });
                assert_eq!(d.to_bits(), det6(m).to_bits(), "case {t}, minor {k}");
            }
        }
    }

    #[test]
    fn bernstein_rows_vanish_at_zero() {
        let b = bernstein(&[0.0, 0.5, 1.0], 3);
        assert_eq!(&b[0..3], &[0.0, 0.0, 0.0]);
        assert!((b[3..6].iter().sum::<f64>() - (1.0 - 0.125)).abs() < 1e-15);
        assert_eq!(&b[6..9], &[0.0, 0.0, 1.0]);
    }
}
