//! Serial revolute chain: forward kinematics (spec §4.8, Eq. 51), the
//! end-effector Jacobian and the joint-space mass matrix (CRBA) used by the
//! dynamic manipulability D (spec §3.5, Eqs. 16–26).
//!
//! The chain is built once from per-joint data (as extracted from pinocchio:
//! `model.jointPlacements`, the revolute axis, `model.inertias`, limits) plus
//! the fixed end-effector offset relative to the last joint frame:
//!
//! `T_k(q) = T_{k-1}(q) · P_k · Rot(a_k, q_k)`, `T_0 = I`, `T_ee = T_n · E`.
//!
//! Conventions (those of pinocchio):
//! - the Jacobian is 6×n, rows linear then angular velocity, expressed in
//!   world-aligned axes at the end-effector point (`LOCAL_WORLD_ALIGNED`);
//! - each body's inertia is given by its mass, its centre of mass in the joint
//!   frame and its 3×3 rotational inertia about the centre of mass (joint-frame
//!   axes), exactly `pin.Inertia.mass / lever / inertia`;
//! - gravity and velocity terms are not modelled (the spec evaluates D at rest).
//!
//! Internally every joint is re-expressed so that it rotates about its local
//! z axis (`B_kᵀ P_k B_k` with `B_k e_z = a_k`; `B_k = I` for pinocchio's RZ
//! joints, so the Panda needs no change), and the whole evaluation — FK,
//! Jacobian and a world-frame composite-rigid-body pass for `M` — runs on the
//! stack, allocation-free, in [`Chain::evaluate_fixed`] /
//! [`Chain::evaluate_into`]. Batched helpers run in parallel (rayon) above
//! [`PAR_THRESHOLD`] configurations; each item is independent, so results do
//! not depend on the thread count.

use nalgebra::{
    DMatrix, Dim, Dyn, Isometry3, Matrix, Matrix3, MatrixViewMut, Rotation3, SMatrix, StorageMut,
    Translation3, U6, UnitQuaternion, Vector3,
};
use rayon::prelude::*;

use crate::check;
use crate::error::{GdilError, Result};

/// Largest number of joints a [`Chain`] accepts (stack scratch size).
pub const MAX_DOF: usize = 32;

/// Batched calls switch to rayon from this many configurations on.
pub const PAR_THRESHOLD: usize = 64;

/// Tolerance of the orthonormality, unit-axis and symmetry checks.
const GEOM_TOL: f64 = 1e-6;

/// Data of one revolute joint and the rigid body it carries.
#[derive(Debug, Clone, PartialEq)]
pub struct JointSpec {
    /// Rotation of the joint frame in its parent joint frame (at q = 0).
    pub rotation: Matrix3<f64>,
    /// Origin of the joint frame in its parent joint frame.
    pub translation: Vector3<f64>,
    /// Unit rotation axis in the joint frame (pinocchio's RZ joints: e_z).
    pub axis: Vector3<f64>,
    /// Lower position limit (rad); may be `-inf` for a continuous joint.
    pub lower: f64,
    /// Upper position limit (rad); may be `+inf`.
    pub upper: f64,
    /// Velocity limit (rad/s), ≥ 0.
    pub velocity_limit: f64,
    /// Effort limit (N·m), ≥ 0.
    pub effort_limit: f64,
    /// Body mass (kg), ≥ 0.
    pub mass: f64,
    /// Centre of mass in the joint frame (m).
    pub com: Vector3<f64>,
    /// Rotational inertia about the centre of mass, joint-frame axes (kg·m²).
    pub inertia: Matrix3<f64>,
}

/// A joint after re-expression about its local z axis.
#[derive(Debug, Clone)]
struct Link {
    rot: Matrix3<f64>,
    trans: Vector3<f64>,
    mass: f64,
    com: Vector3<f64>,
    inertia: Matrix3<f64>,
}

/// Immutable serial revolute chain (cheap to share across threads).
#[derive(Debug, Clone)]
pub struct Chain {
    specs: Vec<JointSpec>,
    links: Vec<Link>,
    ee_rot: Matrix3<f64>,
    ee_trans: Vector3<f64>,
    ee_rot_in: Matrix3<f64>,
    ee_trans_in: Vector3<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    velocity: Vec<f64>,
    pub(crate) effort: Vec<f64>,
}

/// Pose, Jacobian and mass matrix at one configuration (heap matrices).
#[derive(Debug, Clone, PartialEq)]
pub struct ChainState {
    /// End-effector pose in the base frame.
    pub pose: Isometry3<f64>,
    /// 6×n, rows linear then angular, world-aligned at the end-effector point.
    pub jacobian: DMatrix<f64>,
    /// n×n joint-space inertia matrix (CRBA).
    pub mass: DMatrix<f64>,
}

impl ChainState {
    /// Zeroed buffers for an `n`-joint chain (to reuse with [`Chain::evaluate_into`]).
    pub fn zeros(n: usize) -> Self {
        ChainState {
            pose: Isometry3::identity(),
            jacobian: DMatrix::zeros(6, n),
            mass: DMatrix::zeros(n, n),
        }
    }
}

/// Fixed-size, stack-allocated result of [`Chain::evaluate_fixed`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedState<const N: usize> {
    /// End-effector rotation (base frame).
    pub rotation: Matrix3<f64>,
    /// End-effector position (base frame).
    pub translation: Vector3<f64>,
    /// 6×N Jacobian, rows linear then angular (world-aligned, at the end effector).
    pub jacobian: SMatrix<f64, 6, N>,
    /// N×N mass matrix.
    pub mass: SMatrix<f64, N, N>,
}

/// Joint frames of one forward pass ([`Chain::frames_fixed_unchecked`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frames<const N: usize> {
    rot: [Matrix3<f64>; N],
    org: [Vector3<f64>; N],
    /// End-effector rotation (base frame).
    pub rotation: Matrix3<f64>,
    /// End-effector position (base frame).
    pub translation: Vector3<f64>,
}

impl<const N: usize> Frames<N> {
    /// The 6×N Jacobian, as [`FixedState::jacobian`].
    #[inline]
    pub fn jacobian(&self) -> SMatrix<f64, 6, N> {
        let mut jac = SMatrix::<f64, 6, N>::zeros();
        Chain::fill_jacobian(&self.rot, &self.org, &self.translation, &mut jac);
        jac
    }

    /// The N×N mass matrix of `chain` (the chain of the forward pass), as
    /// [`FixedState::mass`].
    #[inline]
    pub fn mass(&self, chain: &Chain) -> SMatrix<f64, N, N> {
        let mut mass = SMatrix::<f64, N, N>::zeros();
        if chain.links.len() >= N {
            chain.fill_mass(&self.rot, &self.org, &mut mass);
        }
        mass
    }
}

impl<const N: usize> FixedState<N> {
    /// The end-effector pose as an isometry.
    pub fn pose(&self) -> Isometry3<f64> {
        isometry(&self.rotation, &self.translation)
    }
}

/// Rotation matrix + translation → isometry (closed-form quaternion).
pub fn isometry(r: &Matrix3<f64>, t: &Vector3<f64>) -> Isometry3<f64> {
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    Isometry3::from_parts(Translation3::from(*t), rot)
}

/// Rotation taking e_z onto the unit vector `a` (exact for ±e_x, ±e_y, ±e_z).
fn z_to_axis(a: &Vector3<f64>) -> Matrix3<f64> {
    let exact = |x: f64, y: f64, z: f64| a.x == x && a.y == y && a.z == z;
    if exact(0.0, 0.0, 1.0) {
        Matrix3::identity()
    } else if exact(0.0, 0.0, -1.0) {
        Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0)
    } else if exact(1.0, 0.0, 0.0) {
        Matrix3::new(0.0, 0.0, 1.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0)
    } else if exact(-1.0, 0.0, 0.0) {
        Matrix3::new(0.0, 0.0, -1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0)
    } else if exact(0.0, 1.0, 0.0) {
        Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0)
    } else if exact(0.0, -1.0, 0.0) {
        Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0)
    } else {
        // Minimal rotation about e_z × a (a is not ±e_z here up to rounding).
        let z = Vector3::z();
        let c = z.dot(a);
        if c < -1.0 + 1e-12 {
            return Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        }
        let v = z.cross(a);
        let vx = v.cross_matrix();
        Matrix3::identity() + vx + vx * vx * (1.0 / (1.0 + c))
    }
}

fn check_rotation(arg: &'static str, i: usize, r: &Matrix3<f64>) -> Result<()> {
    let err = (r.transpose() * r - Matrix3::identity()).abs().max();
    if err > GEOM_TOL || r.determinant() <= 0.0 {
        return Err(GdilError::invalid(
            arg,
            format!(
                "joint {i}: not a rotation matrix (‖RᵀR − I‖max = {err:.3e}, det = {:.6})",
                r.determinant()
            ),
        ));
    }
    Ok(())
}

fn finite_vals(arg: &'static str, i: usize, vals: &[f64]) -> Result<()> {
    if vals.iter().any(|v| !v.is_finite()) {
        return Err(GdilError::invalid(
            arg,
            format!("joint {i}: contains NaN or inf"),
        ));
    }
    // Physical parameters beyond ±1e6 (m, kg, kg·m²) are unit mistakes, and
    // near ±1e300 they overflow the CRBA products to inf.
    if let Some(v) = vals.iter().find(|v| v.abs() > MAX_PARAM) {
        return Err(GdilError::invalid(
            arg,
            format!("joint {i}: |{v:e}| exceeds the plausible magnitude {MAX_PARAM:e}"),
        ));
    }
    Ok(())
}

/// Largest accepted magnitude of a chain parameter (translation, com,
/// inertia entry, mass).
pub const MAX_PARAM: f64 = 1e6;

impl Chain {
    /// Build and validate a chain from its joints (base to tip) and the fixed
    /// end-effector offset `(ee_rotation, ee_translation)` in the last joint frame.
    ///
    /// Errors (`InvalidInput`): no joint or more than [`MAX_DOF`]; non-finite
    /// data; a placement that is not a rotation; an axis that is not unit
    /// (|‖a‖ − 1| > 1e-6; it is then renormalised); a NaN limit or
    /// `lower > upper`; negative velocity/effort limits or mass; an inertia
    /// that is not symmetric or has a clearly negative eigenvalue.
    pub fn new(
        joints: Vec<JointSpec>,
        ee_rotation: Matrix3<f64>,
        ee_translation: Vector3<f64>,
    ) -> Result<Chain> {
        let n = joints.len();
        if n == 0 || n > MAX_DOF {
            return Err(GdilError::invalid(
                "joints",
                format!("a chain needs 1 to {MAX_DOF} joints, got {n}"),
            ));
        }
        let mut specs = joints;
        let mut bases = Vec::with_capacity(n);
        for (i, s) in specs.iter_mut().enumerate() {
            finite_vals("rotation", i, s.rotation.as_slice())?;
            finite_vals("translation", i, s.translation.as_slice())?;
            finite_vals("axis", i, s.axis.as_slice())?;
            finite_vals("com", i, s.com.as_slice())?;
            finite_vals("inertia", i, s.inertia.as_slice())?;
            check_rotation("rotation", i, &s.rotation)?;
            let na = s.axis.norm();
            if (na - 1.0).abs() > GEOM_TOL {
                return Err(GdilError::invalid(
                    "axis",
                    format!("joint {i}: the axis must be a unit vector, got norm {na}"),
                ));
            }
            if na != 1.0 {
                s.axis /= na;
            }
            // ±inf are allowed only as "unbounded" (lower = −inf, upper = +inf):
            // a lower limit of +inf (or upper of −inf) admits no finite q.
            if s.lower.is_nan()
                || s.upper.is_nan()
                || s.lower > s.upper
                || s.lower == f64::INFINITY
                || s.upper == f64::NEG_INFINITY
            {
                return Err(GdilError::invalid(
                    "limits",
                    format!(
                        "joint {i}: need lower ≤ upper, got [{}, {}]",
                        s.lower, s.upper
                    ),
                ));
            }
            if s.velocity_limit.is_nan() || s.velocity_limit < 0.0 {
                return Err(GdilError::invalid(
                    "velocity_limits",
                    format!("joint {i}: must be ≥ 0, got {}", s.velocity_limit),
                ));
            }
            if s.effort_limit.is_nan() || s.effort_limit < 0.0 {
                return Err(GdilError::invalid(
                    "effort_limits",
                    format!("joint {i}: must be ≥ 0, got {}", s.effort_limit),
                ));
            }
            if !s.mass.is_finite() || s.mass < 0.0 || s.mass > MAX_PARAM {
                return Err(GdilError::invalid(
                    "masses",
                    format!("joint {i}: the mass must be finite and ≥ 0, got {}", s.mass),
                ));
            }
            let scale = s.inertia.abs().max().max(1e-12);
            let asym = (s.inertia - s.inertia.transpose()).abs().max();
            if asym > GEOM_TOL * scale {
                return Err(GdilError::invalid(
                    "inertias",
                    format!("joint {i}: the inertia is not symmetric (max |I − Iᵀ| = {asym:.3e})"),
                ));
            }
            s.inertia = (s.inertia + s.inertia.transpose()) * 0.5;
            let min_eig = s.inertia.symmetric_eigenvalues().min();
            if min_eig < -GEOM_TOL * scale {
                return Err(GdilError::invalid(
                    "inertias",
                    format!(
                        "joint {i}: the inertia is not positive semi-definite (eigenvalue {min_eig:.3e})"
                    ),
                ));
            }
            bases.push(z_to_axis(&s.axis));
        }
        finite_vals("ee_rotation", n, ee_rotation.as_slice())?;
        finite_vals("ee_translation", n, ee_translation.as_slice())?;
        check_rotation("ee_rotation", n, &ee_rotation)?;

        let mut links = Vec::with_capacity(n);
        let mut prev_b = Matrix3::identity();
        for (s, b) in specs.iter().zip(&bases) {
            let bt_prev = prev_b.transpose();
            let bt = b.transpose();
            links.push(Link {
                rot: bt_prev * s.rotation * b,
                trans: bt_prev * s.translation,
                mass: s.mass,
                com: bt * s.com,
                inertia: bt * s.inertia * b,
            });
            prev_b = *b;
        }
        let bt_last = prev_b.transpose();
        Ok(Chain {
            lower: specs.iter().map(|s| s.lower).collect(),
            upper: specs.iter().map(|s| s.upper).collect(),
            velocity: specs.iter().map(|s| s.velocity_limit).collect(),
            effort: specs.iter().map(|s| s.effort_limit).collect(),
            specs,
            links,
            ee_rot: ee_rotation,
            ee_trans: ee_translation,
            ee_rot_in: bt_last * ee_rotation,
            ee_trans_in: bt_last * ee_translation,
        })
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.links.len()
    }

    /// Lower position limits.
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    /// Upper position limits.
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    /// Velocity limits.
    pub fn velocity_limits(&self) -> &[f64] {
        &self.velocity
    }

    /// Effort limits.
    pub fn effort_limits(&self) -> &[f64] {
        &self.effort
    }

    /// The (validated) joint data the chain was built from.
    pub fn joints(&self) -> &[JointSpec] {
        &self.specs
    }

    /// End-effector offset in the last joint frame.
    pub fn ee_offset(&self) -> (Matrix3<f64>, Vector3<f64>) {
        (self.ee_rot, self.ee_trans)
    }

    /// `q` must have `dof` finite entries.
    pub fn check_q(&self, q: &[f64]) -> Result<()> {
        if q.len() != self.dof() {
            return Err(GdilError::Shape {
                arg: "q",
                expected: format!("({},)", self.dof()),
                got: format!("{} values", q.len()),
            });
        }
        check::finite("q", q)
    }

    /// Forward pass: world rotation/origin of every joint frame (after the
    /// joint rotation) into the scratch arrays; returns the end-effector pose.
    #[inline]
    fn forward<const CAP: usize>(
        &self,
        q: &[f64],
        rot: &mut [Matrix3<f64>; CAP],
        org: &mut [Vector3<f64>; CAP],
    ) -> (Matrix3<f64>, Vector3<f64>) {
        let mut r = Matrix3::identity();
        let mut t = Vector3::zeros();
        for (k, (l, &qk)) in self.links.iter().zip(q).enumerate() {
            t += r * l.trans;
            let a = r * l.rot;
            let (s, c) = qk.sin_cos();
            let c0 = a.column(0).into_owned();
            let c1 = a.column(1).into_owned();
            r.set_column(0, &(c0 * c + c1 * s));
            r.set_column(1, &(c1 * c - c0 * s));
            r.set_column(2, &a.column(2));
            rot[k] = r;
            org[k] = t;
        }
        let p = t + r * self.ee_trans_in;
        (r * self.ee_rot_in, p)
    }

    /// Jacobian columns: linear z_i × (p − o_i), angular z_i.
    #[inline]
    fn fill_jacobian<C: Dim, S: StorageMut<f64, U6, C>>(
        rot: &[Matrix3<f64>],
        org: &[Vector3<f64>],
        p: &Vector3<f64>,
        jac: &mut Matrix<f64, U6, C, S>,
    ) {
        for (i, (r, o)) in rot.iter().zip(org).enumerate() {
            let z = r.column(2);
            let lin = z.cross(&(p - o));
            jac[(0, i)] = lin.x;
            jac[(1, i)] = lin.y;
            jac[(2, i)] = lin.z;
            jac[(3, i)] = z[0];
            jac[(4, i)] = z[1];
            jac[(5, i)] = z[2];
        }
    }

    /// World-frame composite rigid body algorithm.
    ///
    /// With composite (mass m, first moment h, inertia I_O about the world
    /// origin) of bodies j…n−1, a unit rate of joint j (axis z_j through o_j)
    /// gives linear momentum f = z_j × (h − m o_j) and angular momentum about
    /// the origin n_O = I_O z_j − h × (z_j × o_j); then
    /// M_ij = z_i · n_O + (o_i × z_i) · f for i ≤ j.
    #[inline]
    fn fill_mass<C: Dim, S: StorageMut<f64, C, C>>(
        &self,
        rot: &[Matrix3<f64>],
        org: &[Vector3<f64>],
        mass: &mut Matrix<f64, C, C, S>,
    ) {
        let n = self.links.len().min(rot.len()).min(org.len());
        // Plücker linear parts v_i = o_i × z_i (≤ MAX_DOF joints).
        let mut v = [Vector3::zeros(); MAX_DOF];
        for i in 0..n.min(MAX_DOF) {
            v[i] = org[i].cross(&rot[i].column(2));
        }
        let mut m_c = 0.0;
        let mut h_c = Vector3::zeros();
        let mut i_c = Matrix3::zeros();
        for j in (0..n).rev() {
            let l = &self.links[j];
            let r = &rot[j];
            let c = org[j] + r * l.com;
            let iw = r * l.inertia * r.transpose();
            let cc = c.norm_squared();
            let mut io = iw - (c * c.transpose()) * l.mass;
            io[(0, 0)] += l.mass * cc;
            io[(1, 1)] += l.mass * cc;
            io[(2, 2)] += l.mass * cc;
            m_c += l.mass;
            h_c += c * l.mass;
            i_c += io;
            let z = r.column(2).into_owned();
            let o = &org[j];
            let f = z.cross(&(h_c - o * m_c));
            let n_o = i_c * z - h_c.cross(&z.cross(o));
            for i in 0..=j {
                let m_ij = rot[i].column(2).dot(&n_o) + v[i].dot(&f);
                mass[(i, j)] = m_ij;
                mass[(j, i)] = m_ij;
            }
        }
    }

    /// Allocation-free evaluation for a chain of exactly `N` joints.
    pub fn evaluate_fixed<const N: usize>(&self, q: &[f64; N]) -> Result<FixedState<N>> {
        self.check_q(q)?;
        Ok(self.evaluate_fixed_unchecked(q))
    }

    /// [`Chain::evaluate_fixed`] without validation: `q` must be finite and
    /// `N == dof()` (otherwise the result is meaningless, never a panic).
    #[inline]
    pub fn evaluate_fixed_unchecked<const N: usize>(&self, q: &[f64; N]) -> FixedState<N> {
        let mut rot = [Matrix3::zeros(); N];
        let mut org = [Vector3::zeros(); N];
        let (r, p) = self.forward::<N>(q, &mut rot, &mut org);
        let k = self.links.len().min(N);
        let mut jac = SMatrix::<f64, 6, N>::zeros();
        let mut mass = SMatrix::<f64, N, N>::zeros();
        Self::fill_jacobian(&rot[..k], &org[..k], &p, &mut jac);
        if k == N {
            self.fill_mass(&rot, &org, &mut mass);
        }
        FixedState {
            rotation: r,
            translation: p,
            jacobian: jac,
            mass,
        }
    }

    /// The forward pass alone for a chain of exactly `N` joints: every joint
    /// frame and the end-effector pose, from which [`Frames::jacobian`] and
    /// [`Frames::mass`] give the same values, bit for bit, as
    /// [`Chain::evaluate_fixed_unchecked`] at the same `q` (one forward pass
    /// serves both, and the mass matrix only when it is needed). `q` must be
    /// finite and `N == dof()`.
    #[inline]
    pub fn frames_fixed_unchecked<const N: usize>(&self, q: &[f64; N]) -> Frames<N> {
        let mut rot = [Matrix3::zeros(); N];
        let mut org = [Vector3::zeros(); N];
        let (r, p) = self.forward::<N>(q, &mut rot, &mut org);
        Frames {
            rot,
            org,
            rotation: r,
            translation: p,
        }
    }

    fn eval_dyn<const CAP: usize>(
        &self,
        q: &[f64],
        jac: Option<&mut DMatrix<f64>>,
        mass: Option<&mut DMatrix<f64>>,
    ) -> (Matrix3<f64>, Vector3<f64>) {
        let n = self.dof();
        let mut rot = [Matrix3::zeros(); CAP];
        let mut org = [Vector3::zeros(); CAP];
        let (r, p) = self.forward::<CAP>(q, &mut rot, &mut org);
        if let Some(j) = jac {
            let mut view = j.fixed_rows_mut::<6>(0);
            Self::fill_jacobian(&rot[..n], &org[..n], &p, &mut view);
        }
        if let Some(m) = mass {
            self.fill_mass(&rot[..n], &org[..n], m);
        }
        (r, p)
    }

    fn eval_any(
        &self,
        q: &[f64],
        jac: Option<&mut DMatrix<f64>>,
        mass: Option<&mut DMatrix<f64>>,
    ) -> (Matrix3<f64>, Vector3<f64>) {
        if self.dof() <= 8 {
            self.eval_dyn::<8>(q, jac, mass)
        } else {
            self.eval_dyn::<MAX_DOF>(q, jac, mass)
        }
    }

    /// Evaluate into row-major output slices (6×n Jacobian, n×n mass);
    /// a `None` output is skipped. No allocation.
    fn eval_rows<const CAP: usize>(
        &self,
        q: &[f64],
        jac: Option<&mut [f64]>,
        mass: Option<&mut [f64]>,
    ) -> (Matrix3<f64>, Vector3<f64>) {
        let n = self.dof();
        let mut rot = [Matrix3::zeros(); CAP];
        let mut org = [Vector3::zeros(); CAP];
        let (r, p) = self.forward::<CAP>(q, &mut rot, &mut org);
        if let Some(j) = jac {
            let mut v = MatrixViewMut::<f64, U6, Dyn, Dyn, Dyn>::from_slice_with_strides_generic(
                j,
                U6,
                Dyn(n),
                Dyn(n),
                Dyn(1),
            );
            Self::fill_jacobian(&rot[..n], &org[..n], &p, &mut v);
        }
        if let Some(m) = mass {
            let mut v = MatrixViewMut::<f64, Dyn, Dyn, Dyn, Dyn>::from_slice_with_strides_generic(
                m,
                Dyn(n),
                Dyn(n),
                Dyn(n),
                Dyn(1),
            );
            self.fill_mass(&rot[..n], &org[..n], &mut v);
        }
        (r, p)
    }

    pub(crate) fn eval_rows_any(
        &self,
        q: &[f64],
        jac: Option<&mut [f64]>,
        mass: Option<&mut [f64]>,
    ) -> (Matrix3<f64>, Vector3<f64>) {
        if self.dof() <= 8 {
            self.eval_rows::<8>(q, jac, mass)
        } else {
            self.eval_rows::<MAX_DOF>(q, jac, mass)
        }
    }

    /// End-effector rotation and position (no allocation).
    pub fn fk_parts(&self, q: &[f64]) -> Result<(Matrix3<f64>, Vector3<f64>)> {
        self.check_q(q)?;
        Ok(self.eval_any(q, None, None))
    }

    /// End-effector pose in the base frame (Eq. 51).
    pub fn fk(&self, q: &[f64]) -> Result<Isometry3<f64>> {
        let (r, p) = self.fk_parts(q)?;
        Ok(isometry(&r, &p))
    }

    /// 6×n Jacobian (linear rows first, world-aligned axes at the end effector).
    pub fn jacobian(&self, q: &[f64]) -> Result<DMatrix<f64>> {
        self.check_q(q)?;
        let mut j = DMatrix::zeros(6, self.dof());
        self.eval_any(q, Some(&mut j), None);
        Ok(j)
    }

    /// n×n joint-space mass matrix (composite rigid body algorithm).
    pub fn mass_matrix(&self, q: &[f64]) -> Result<DMatrix<f64>> {
        self.check_q(q)?;
        let mut m = DMatrix::zeros(self.dof(), self.dof());
        self.eval_any(q, None, Some(&mut m));
        Ok(m)
    }

    /// Pose, Jacobian and mass matrix in one pass.
    pub fn evaluate(&self, q: &[f64]) -> Result<ChainState> {
        let mut out = ChainState::zeros(self.dof());
        self.evaluate_into(q, &mut out)?;
        Ok(out)
    }

    /// [`Chain::evaluate`] into reused buffers (resized if needed).
    pub fn evaluate_into(&self, q: &[f64], out: &mut ChainState) -> Result<()> {
        self.check_q(q)?;
        let n = self.dof();
        if out.jacobian.shape() != (6, n) {
            out.jacobian = DMatrix::zeros(6, n);
        }
        if out.mass.shape() != (n, n) {
            out.mass = DMatrix::zeros(n, n);
        }
        let (r, p) = self.eval_any(q, Some(&mut out.jacobian), Some(&mut out.mass));
        out.pose = isometry(&r, &p);
        Ok(())
    }

    /// The pose and the Jacobian of [`Chain::evaluate_into`] without the mass
    /// matrix (the inner loop of the DLS IK), the Jacobian into a reused 6×n
    /// buffer (resized if needed).
    pub(crate) fn pose_jacobian_into(
        &self,
        q: &[f64],
        jac: &mut DMatrix<f64>,
    ) -> Result<Isometry3<f64>> {
        self.check_q(q)?;
        let n = self.dof();
        if jac.shape() != (6, n) {
            *jac = DMatrix::zeros(6, n);
        }
        let (r, p) = self.eval_any(q, Some(jac), None);
        Ok(isometry(&r, &p))
    }

    /// Row-major (n × dof) batch → validated count.
    pub(crate) fn check_batch(&self, qs: &[f64]) -> Result<usize> {
        let d = self.dof();
        if !qs.len().is_multiple_of(d) {
            return Err(GdilError::Shape {
                arg: "q",
                expected: format!("(n, {d})"),
                got: format!("{} values", qs.len()),
            });
        }
        check::finite("q", qs)?;
        Ok(qs.len() / d)
    }

    /// Apply `f(q_row, out_row)` to every row, in parallel above [`PAR_THRESHOLD`].
    pub(crate) fn map_rows<F>(&self, qs: &[f64], width: usize, f: F) -> Result<Vec<f64>>
    where
        F: Fn(usize, &[f64], &mut [f64]) -> Result<()> + Sync,
    {
        let n = self.check_batch(qs)?;
        let d = self.dof();
        let mut out = vec![0.0; n * width];
        if width == 0 {
            return Ok(out);
        }
        if n >= PAR_THRESHOLD {
            out.par_chunks_mut(width)
                .enumerate()
                .try_for_each(|(i, o)| f(i, &qs[i * d..(i + 1) * d], o))?;
        } else {
            for (i, o) in out.chunks_mut(width).enumerate() {
                f(i, &qs[i * d..(i + 1) * d], o)?;
            }
        }
        Ok(out)
    }

    /// Batched FK: `qs` row-major n × dof → n × 4 × 4 homogeneous poses.
    pub fn fk_batch(&self, qs: &[f64]) -> Result<Vec<f64>> {
        self.map_rows(qs, 16, |_, q, o| {
            let (r, p) = self.eval_any(q, None, None);
            write_pose(&r, &p, o);
            Ok(())
        })
    }

    /// Batched Jacobians: n × 6 × dof, row-major.
    pub fn jacobian_batch(&self, qs: &[f64]) -> Result<Vec<f64>> {
        let d = self.dof();
        self.map_rows(qs, 6 * d, |_, q, o| {
            self.eval_rows_any(q, Some(o), None);
            Ok(())
        })
    }

    /// Batched mass matrices: n × dof × dof, row-major.
    pub fn mass_matrix_batch(&self, qs: &[f64]) -> Result<Vec<f64>> {
        let d = self.dof();
        self.map_rows(qs, d * d, |_, q, o| {
            self.eval_rows_any(q, None, Some(o));
            Ok(())
        })
    }
}

/// Homogeneous 4×4 row-major.
pub fn write_pose(r: &Matrix3<f64>, p: &Vector3<f64>, out: &mut [f64]) {
    for i in 0..3 {
        for j in 0..3 {
            out[4 * i + j] = r[(i, j)];
        }
        out[4 * i + 3] = p[i];
    }
    out[12] = 0.0;
    out[13] = 0.0;
    out[14] = 0.0;
    out[15] = 1.0;
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// Planar 2-link arm in the x-y plane, joints about z, point masses at
    /// the link tips (com on the link), plus a rod inertia.
    fn planar(l1: f64, l2: f64, m1: f64, m2: f64, izz: f64) -> Chain {
        let j = |t: Vector3<f64>, m: f64, c: Vector3<f64>| JointSpec {
            rotation: Matrix3::identity(),
            translation: t,
            axis: Vector3::z(),
            lower: -3.0,
            upper: 3.0,
            velocity_limit: 1.0,
            effort_limit: 1.0,
            mass: m,
            com: c,
            inertia: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, izz),
        };
        Chain::new(
            vec![
                j(Vector3::zeros(), m1, Vector3::new(l1, 0.0, 0.0)),
                j(Vector3::new(l1, 0.0, 0.0), m2, Vector3::new(l2, 0.0, 0.0)),
            ],
            Matrix3::identity(),
            Vector3::new(l2, 0.0, 0.0),
        )
        .unwrap()
    }

    #[test]
    fn planar_two_link_fk_jacobian_mass() {
        let (l1, l2, m1, m2, izz) = (0.7, 0.4, 2.0, 1.5, 0.03);
        let ch = planar(l1, l2, m1, m2, izz);
        for &(a, b) in &[(0.3, -0.8), (1.2, 0.5), (-2.0, 2.5), (0.0, 0.0)] {
            let q = [a, b];
            let pose = ch.fk(&q).unwrap();
            let x = l1 * a.cos() + l2 * (a + b).cos();
            let y = l1 * a.sin() + l2 * (a + b).sin();
            assert_relative_eq!(
                pose.translation.vector,
                Vector3::new(x, y, 0.0),
                epsilon = 1e-12
            );
            assert_relative_eq!(
                pose.rotation.angle(),
                (a + b)
                    .abs()
                    .rem_euclid(std::f64::consts::TAU)
                    .min(std::f64::consts::TAU - (a + b).abs().rem_euclid(std::f64::consts::TAU)),
                epsilon = 1e-9
            );
            let j = ch.jacobian(&q).unwrap();
            let expect = DMatrix::from_row_slice(
                6,
                2,
                &[
                    -y,
                    -l2 * (a + b).sin(),
                    x,
                    l2 * (a + b).cos(),
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    1.0,
                    1.0,
                ],
            );
            assert_relative_eq!(j, expect, epsilon = 1e-12);
            // Point masses at the tips + izz per link.
            let m11 = m1 * l1 * l1 + m2 * (l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * b.cos()) + 2.0 * izz;
            let m12 = m2 * (l2 * l2 + l1 * l2 * b.cos()) + izz;
            let m22 = m2 * l2 * l2 + izz;
            let m = ch.mass_matrix(&q).unwrap();
            assert_relative_eq!(
                m,
                DMatrix::from_row_slice(2, 2, &[m11, m12, m12, m22]),
                epsilon = 1e-12
            );
            let st = ch.evaluate(&q).unwrap();
            assert_relative_eq!(st.mass, m, epsilon = 1e-15);
            assert_relative_eq!(st.jacobian, j, epsilon = 1e-15);
            let fx = ch.evaluate_fixed(&q).unwrap();
            assert_relative_eq!(
                fx.mass,
                SMatrix::<f64, 2, 2>::new(m11, m12, m12, m22),
                epsilon = 1e-12
            );
        }
    }

    /// Random spatial chain with general axes: Jacobian vs finite differences
    /// and M vs Σ_k (m_k J_vkᵀ J_vk + J_ωkᵀ I_k J_ωk).
    fn spatial() -> Chain {
        let mut joints = Vec::new();
        let axes = [
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(1.0, 2.0, -0.5).normalize(),
            Vector3::new(-1.0, 0.0, 0.0),
            Vector3::new(0.0, 0.0, -1.0),
        ];
        for (i, a) in axes.iter().enumerate() {
            let f = i as f64;
            let rot = *Rotation3::from_euler_angles(0.3 * f, -0.2 + 0.1 * f, 0.5).matrix();
            let lsq = Matrix3::new(
                0.02,
                0.001,
                0.0,
                0.001,
                0.03,
                0.002,
                0.0,
                0.002,
                0.01 + 0.001 * f,
            );
            joints.push(JointSpec {
                rotation: rot,
                translation: Vector3::new(0.1 * f, 0.2, 0.15 - 0.03 * f),
                axis: *a,
                lower: -2.0,
                upper: 2.0,
                velocity_limit: 2.0,
                effort_limit: 50.0,
                mass: 1.0 + 0.3 * f,
                com: Vector3::new(0.05, -0.02 * f, 0.1),
                inertia: lsq,
            });
        }
        Chain::new(
            joints,
            *Rotation3::from_euler_angles(0.1, 0.2, 0.3).matrix(),
            Vector3::new(0.0, 0.05, 0.12),
        )
        .unwrap()
    }

    #[test]
    fn spatial_jacobian_matches_finite_differences() {
        let ch = spatial();
        let q = [0.3, -0.7, 1.1, 0.4, -1.5];
        let j = ch.jacobian(&q).unwrap();
        let h = 1e-6;
        let p0 = ch.fk(&q).unwrap();
        for i in 0..5 {
            let mut qp = q;
            let mut qm = q;
            qp[i] += h;
            qm[i] -= h;
            let pp = ch.fk(&qp).unwrap();
            let pm = ch.fk(&qm).unwrap();
            let dv = (pp.translation.vector - pm.translation.vector) / (2.0 * h);
            let dw = (pp.rotation * pm.rotation.inverse()).scaled_axis() / (2.0 * h);
            for r in 0..3 {
                assert!((j[(r, i)] - dv[r]).abs() < 1e-8, "lin {r},{i}");
                assert!((j[(3 + r, i)] - dw[r]).abs() < 1e-8, "ang {r},{i}");
            }
        }
        let _ = p0;
    }

    #[test]
    fn spatial_mass_matches_jacobian_sum() {
        let ch = spatial();
        let q = [0.3, -0.7, 1.1, 0.4, -1.5];
        let m = ch.mass_matrix(&q).unwrap();
        // Build each body's com Jacobian from prefix chains.
        let n = ch.dof();
        let mut expect = DMatrix::zeros(n, n);
        for k in 0..n {
            let specs = ch.joints()[..=k].to_vec();
            let s = &ch.joints()[k];
            let sub = Chain::new(specs, Matrix3::identity(), s.com).unwrap();
            let st = sub.evaluate(&q[..=k]).unwrap();
            let mut jv = DMatrix::zeros(3, n);
            let mut jw = DMatrix::zeros(3, n);
            jv.view_mut((0, 0), (3, k + 1))
                .copy_from(&st.jacobian.rows(0, 3));
            jw.view_mut((0, 0), (3, k + 1))
                .copy_from(&st.jacobian.rows(3, 3));
            let r = st.pose.rotation.to_rotation_matrix().into_inner();
            let iw = r * s.inertia * r.transpose();
            let iw = DMatrix::from_iterator(3, 3, iw.iter().copied());
            expect += jv.transpose() * &jv * s.mass + jw.transpose() * iw * &jw;
        }
        assert_relative_eq!(m, expect, epsilon = 1e-12);
        // Symmetric positive definite.
        assert!(m.clone().cholesky().is_some());
    }

    #[test]
    fn batch_matches_single_and_threshold() {
        let ch = spatial();
        let n = 100;
        let qs: Vec<f64> = (0..n * 5)
            .map(|i| ((i * 37 % 101) as f64 / 101.0 - 0.5) * 3.0)
            .collect();
        let poses = ch.fk_batch(&qs).unwrap();
        let jacs = ch.jacobian_batch(&qs).unwrap();
        let ms = ch.mass_matrix_batch(&qs).unwrap();
        for i in [0, 17, 99] {
            let q = &qs[i * 5..(i + 1) * 5];
            let st = ch.evaluate(q).unwrap();
            let h = st.pose.to_homogeneous();
            for r in 0..4 {
                for c in 0..4 {
                    assert!((poses[i * 16 + r * 4 + c] - h[(r, c)]).abs() < 1e-12);
                }
            }
            for r in 0..6 {
                for c in 0..5 {
                    assert_eq!(jacs[i * 30 + r * 5 + c], st.jacobian[(r, c)]);
                }
            }
            for r in 0..5 {
                for c in 0..5 {
                    assert_eq!(ms[i * 25 + r * 5 + c], st.mass[(r, c)]);
                }
            }
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        let ch = planar(1.0, 1.0, 1.0, 1.0, 0.0);
        assert!(matches!(ch.fk(&[0.0]), Err(GdilError::Shape { .. })));
        assert!(matches!(
            ch.fk(&[0.0, f64::NAN]),
            Err(GdilError::NonFinite { .. })
        ));
        assert!(ch.fk_batch(&[0.0, 1.0, 2.0]).is_err());
        let good = ch.joints()[0].clone();
        let mk = |f: &dyn Fn(&mut JointSpec)| {
            let mut s = good.clone();
            f(&mut s);
            Chain::new(vec![s], Matrix3::identity(), Vector3::zeros())
        };
        assert!(mk(&|s| s.axis = Vector3::new(0.0, 0.0, 2.0)).is_err());
        assert!(mk(&|s| s.mass = -1.0).is_err());
        assert!(mk(&|s| s.lower = 5.0).is_err());
        assert!(mk(&|s| s.com.x = f64::NAN).is_err());
        assert!(mk(&|s| s.rotation[(0, 1)] = 0.5).is_err());
        assert!(mk(&|s| s.inertia[(0, 1)] = 0.5).is_err());
        assert!(mk(&|s| s.inertia[(0, 0)] = -1.0).is_err());
        assert!(mk(&|s| s.velocity_limit = -1.0).is_err());
        assert!(Chain::new(vec![], Matrix3::identity(), Vector3::zeros()).is_err());
        assert!(mk(&|s| s.lower = f64::NEG_INFINITY).is_ok());
        // fuzz regression (chain target): huge mass/com overflowed the CRBA to inf
        assert!(mk(&|s| s.mass = 1e300).is_err());
        assert!(mk(&|s| s.com.x = -1e300).is_err());
        assert!(mk(&|s| s.translation.y = 1e7).is_err());
        // fuzz regression (chain target): limits [inf, inf] made IK return q = [inf]
        assert!(
            mk(&|s| {
                s.lower = f64::INFINITY;
                s.upper = f64::INFINITY;
            })
            .is_err()
        );
        assert!(
            mk(&|s| {
                s.lower = f64::NEG_INFINITY;
                s.upper = f64::NEG_INFINITY;
            })
            .is_err()
        );
    }
}
