//! Manipulability measures at a configuration (spec §3.5).
//!
//! - [`dynamic`]: the paper's dynamic manipulability along a direction,
//!   `D = [p̂ᵀ (M J⁺)ᵀ (M J⁺) p̂]^(−1/2) = 1/‖M J_v⁺ p̂‖` (Eq. 26, p̂ = p/‖p‖),
//!   with J_v the 3×n translational Jacobian (world axes, end-effector point)
//!   and M the joint-space inertia. D is the largest end-effector
//!   acceleration along p̂ reachable from rest with a unit-norm torque.
//! - [`chiacchio`]: the exact radius of the image of the unit torque ball for
//!   a redundant arm (Chiacchio & Concilio 1998), `[p̂ᵀ (J M⁻² Jᵀ)⁻¹ p̂]^(−1/2)
//!   = 1/‖(J_v M⁻¹)⁺ p̂‖`, always ≥ D.
//! - [`yoshikawa`]: kinematic manipulability `√det(J Jᵀ)` of any m×n Jacobian.
//!
//! **Pseudo-inverse and singularities.** `A⁺ p = Aᵀ (A Aᵀ)⁺ p` is evaluated on
//! the 3×3 Gram matrix `G = A Aᵀ`. A singular value σ_k of A is dropped when
//! σ_k ≤ rcond · σ_max (as `numpy.linalg.pinv(A, rcond)`), i.e. λ_k ≤ rcond²·λ_max
//! for the eigenvalues of G. The direction **excites** a dropped left singular
//! vector u_k when `|u_k · p̂| > rcond` (the same relative cutoff); then the
//! required torque is unbounded and the result is exactly **0**. A component
//! of p̂ below that tolerance is treated as rounding noise and ignored. When G
//! is well conditioned (`4·det G / tr(G)³ > max(rcond², 1e-6)`, a lower bound
//! of λ_min/λ_max) a 3×3 Cholesky solve is used; otherwise a symmetric
//! eigen-decomposition. Results are never NaN or inf.
//!
//! Every function is generic over nalgebra storage, so it accepts `DMatrix`,
//! fixed-size `SMatrix` and views (e.g. `state.jacobian.rows(0, 3)`); nothing
//! allocates for chains of up to [`crate::kinematics::MAX_DOF`] joints.

use std::str::FromStr;

use nalgebra::{
    DMatrix, Dim, Dyn, Matrix, Matrix3, MatrixView, Storage, SymmetricEigen, U3, Vector3,
};
use rayon::prelude::*;

use crate::check;
use crate::error::{GdilError, Result};
use crate::kinematics::{Chain, FixedState, MAX_DOF, PAR_THRESHOLD, write_pose};

/// Default relative singular-value cutoff (spec §10).
pub const DEFAULT_RCOND: f64 = 1e-6;

/// A direction shorter than this is rejected as zero.
pub const MIN_DIRECTION_NORM: f64 = 1e-12;

/// Lower bound of λ_min/λ_max above which the Cholesky fast path is used.
const FAST_PATH_BOUND: f64 = 1e-6;

/// Which manipulability measure to compute.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Kind {
    /// D of Eq. 26 (the paper's form; default).
    #[default]
    Dynamic,
    /// √det(J_v J_vᵀ) on the translational Jacobian (direction ignored).
    Yoshikawa,
    /// Chiacchio & Concilio's exact redundant-arm radius along p.
    Chiacchio,
}

impl FromStr for Kind {
    type Err = GdilError;
    fn from_str(s: &str) -> Result<Kind> {
        match s {
            "dynamic" => Ok(Kind::Dynamic),
            "yoshikawa" => Ok(Kind::Yoshikawa),
            "chiacchio" => Ok(Kind::Chiacchio),
            other => Err(GdilError::invalid(
                "kind",
                format!("must be 'dynamic', 'yoshikawa' or 'chiacchio', got {other:?}"),
            )),
        }
    }
}

/// Unit direction from `p`; zero / non-finite → an error naming `arg`.
/// (The one copy: the pose optimiser's p_ee of Eq. 23 uses it too.)
pub fn unit_direction(arg: &'static str, p: &Vector3<f64>) -> Result<Vector3<f64>> {
    if !p.iter().all(|v| v.is_finite()) {
        return Err(GdilError::NonFinite {
            arg,
            index: p.iter().position(|v| !v.is_finite()).unwrap_or(0),
        });
    }
    // Scale first so that huge components (1e200) do not overflow the norm.
    let s = p.amax();
    let u = if s > 0.0 { p / s } else { *p };
    let n = u.norm() * s;
    if n <= MIN_DIRECTION_NORM {
        return Err(GdilError::invalid(
            arg,
            format!("must be a non-zero vector (norm {n:.3e} ≤ {MIN_DIRECTION_NORM:e})"),
        ));
    }
    Ok(u / u.norm())
}

fn check_rcond(rcond: f64) -> Result<()> {
    if !rcond.is_finite() || rcond < 0.0 {
        return Err(GdilError::invalid(
            "rcond",
            format!("must be finite and ≥ 0, got {rcond}"),
        ));
    }
    Ok(())
}

fn check_finite<R: Dim, C: Dim, S: Storage<f64, R, C>>(
    arg: &'static str,
    m: &Matrix<f64, R, C, S>,
) -> Result<()> {
    // Column-major walk; the index reported is row-major (numpy order).
    let cols = m.ncols();
    for j in 0..cols {
        for i in 0..m.nrows() {
            if !m[(i, j)].is_finite() {
                return Err(GdilError::NonFinite {
                    arg,
                    index: i * cols + j,
                });
            }
        }
    }
    Ok(())
}

fn check_shapes<R: Dim, C: Dim, S1, R2: Dim, C2: Dim, S2>(
    jv: &Matrix<f64, R, C, S1>,
    mass: &Matrix<f64, R2, C2, S2>,
) -> Result<usize>
where
    S1: Storage<f64, R, C>,
    S2: Storage<f64, R2, C2>,
{
    let n = jv.ncols();
    if jv.nrows() != 3 || n == 0 {
        return Err(GdilError::Shape {
            arg: "jv",
            expected: "(3, n), n ≥ 1".into(),
            got: format!("({}, {})", jv.nrows(), n),
        });
    }
    if mass.shape() != (n, n) {
        return Err(GdilError::Shape {
            arg: "mass",
            expected: format!("({n}, {n})"),
            got: format!("{:?}", mass.shape()),
        });
    }
    check_finite("jv", jv)?;
    check_finite("mass", mass)?;
    Ok(n)
}

/// Gram matrix G = A Aᵀ of a 3×n matrix.
#[inline]
fn gram<C: Dim, R: Dim, S: Storage<f64, R, C>>(a: &Matrix<f64, R, C, S>) -> Matrix3<f64> {
    let mut g = Matrix3::zeros();
    for k in 0..a.ncols() {
        let (x, y, z) = (a[(0, k)], a[(1, k)], a[(2, k)]);
        g[(0, 0)] += x * x;
        g[(0, 1)] += x * y;
        g[(0, 2)] += x * z;
        g[(1, 1)] += y * y;
        g[(1, 2)] += y * z;
        g[(2, 2)] += z * z;
    }
    g[(1, 0)] = g[(0, 1)];
    g[(2, 0)] = g[(0, 2)];
    g[(2, 1)] = g[(1, 2)];
    g
}

/// 3×3 symmetric positive-definite solve by Cholesky; `None` if not PD.
#[inline]
fn chol3_solve(g: &Matrix3<f64>, p: &Vector3<f64>) -> Option<Vector3<f64>> {
    let l00 = g[(0, 0)].sqrt();
    if l00.is_nan() || l00 <= 0.0 {
        return None;
    }
    let l10 = g[(1, 0)] / l00;
    let l20 = g[(2, 0)] / l00;
    let d1 = g[(1, 1)] - l10 * l10;
    if d1.is_nan() || d1 <= 0.0 {
        return None;
    }
    let l11 = d1.sqrt();
    let l21 = (g[(2, 1)] - l20 * l10) / l11;
    let d2 = g[(2, 2)] - l20 * l20 - l21 * l21;
    if d2.is_nan() || d2 <= 0.0 {
        return None;
    }
    let l22 = d2.sqrt();
    let y0 = p[0] / l00;
    let y1 = (p[1] - l10 * y0) / l11;
    let y2 = (p[2] - l20 * y0 - l21 * y1) / l22;
    let x2 = y2 / l22;
    let x1 = (y1 - l21 * x2) / l11;
    let x0 = (y0 - l10 * x1 - l20 * x2) / l00;
    Some(Vector3::new(x0, x1, x2))
}

/// λ_min/λ_max lower bound 4·det/tr³ (0 when G = 0).
#[inline]
fn cond_bound(g: &Matrix3<f64>) -> f64 {
    let tr = g.trace();
    if tr <= 0.0 {
        return 0.0;
    }
    4.0 * g.determinant() / (tr * tr * tr)
}

/// y = G⁺ p with the relative cutoff; `None` when a dropped direction is excited.
#[inline]
fn gram_pinv_apply(g: &Matrix3<f64>, p: &Vector3<f64>, rcond: f64) -> Option<Vector3<f64>> {
    let r2 = rcond * rcond;
    if cond_bound(g) > r2.max(FAST_PATH_BOUND)
        && let Some(y) = chol3_solve(g, p)
    {
        return Some(y);
    }
    let eig = SymmetricEigen::new(*g);
    let lmax = eig.eigenvalues.max();
    let mut y = Vector3::zeros();
    for k in 0..3 {
        let u = eig.eigenvectors.column(k);
        let up = u.dot(p);
        let lk = eig.eigenvalues[k];
        if lmax > 0.0 && lk > r2 * lmax {
            y += u * (up / lk);
        } else if up.abs() > rcond {
            return None;
        }
    }
    Some(y)
}

/// ‖M Aᵀ y‖ with a stack buffer for n ≤ MAX_DOF.
#[inline]
fn norm_m_at_y<R: Dim, C: Dim, S1, R2: Dim, C2: Dim, S2>(
    a: &Matrix<f64, R, C, S1>,
    mass: &Matrix<f64, R2, C2, S2>,
    y: &Vector3<f64>,
    tau: Option<&[f64]>,
) -> f64
where
    S1: Storage<f64, R, C>,
    S2: Storage<f64, R2, C2>,
{
    let n = a.ncols();
    let mut buf = [0.0; MAX_DOF];
    let mut heap = Vec::new();
    let x: &mut [f64] = if n <= MAX_DOF {
        &mut buf[..n]
    } else {
        heap.resize(n, 0.0);
        &mut heap
    };
    for (k, xk) in x.iter_mut().enumerate() {
        *xk = a[(0, k)] * y[0] + a[(1, k)] * y[1] + a[(2, k)] * y[2];
    }
    let mut s = 0.0;
    for i in 0..n {
        let mut t = 0.0;
        for (k, xk) in x.iter().enumerate() {
            t += mass[(i, k)] * xk;
        }
        if let Some(tau) = tau {
            t /= tau[i];
        }
        s += t * t;
    }
    s.sqrt()
}

/// 1/‖v‖ → D, with the degenerate cases mapped to errors, never inf/NaN.
fn finish(norm: f64, what: &str) -> Result<f64> {
    if norm > 0.0 && norm.is_finite() {
        let d = 1.0 / norm;
        if d.is_finite() {
            return Ok(d);
        }
    }
    Err(GdilError::Numerical(format!(
        "{what}: the required torque is zero or not finite (‖·‖ = {norm:e}); the mass matrix is singular"
    )))
}

/// D without validation: `jv` 3×n and `mass` n×n finite, `p` unit, rcond ≥ 0.
/// For the pose optimiser's hot loop.
#[inline]
pub fn dynamic_unchecked<R: Dim, C: Dim, S1, R2: Dim, C2: Dim, S2>(
    jv: &Matrix<f64, R, C, S1>,
    mass: &Matrix<f64, R2, C2, S2>,
    p: &Vector3<f64>,
    rcond: f64,
) -> Result<f64>
where
    S1: Storage<f64, R, C>,
    S2: Storage<f64, R2, C2>,
{
    dynamic_core(jv, mass, p, rcond, None)
}

#[inline]
fn dynamic_core<R: Dim, C: Dim, S1, R2: Dim, C2: Dim, S2>(
    jv: &Matrix<f64, R, C, S1>,
    mass: &Matrix<f64, R2, C2, S2>,
    p: &Vector3<f64>,
    rcond: f64,
    tau: Option<&[f64]>,
) -> Result<f64>
where
    S1: Storage<f64, R, C>,
    S2: Storage<f64, R2, C2>,
{
    let g = gram(jv);
    match gram_pinv_apply(&g, p, rcond) {
        None => Ok(0.0),
        Some(y) => finish(norm_m_at_y(jv, mass, &y, tau), "dynamic manipulability"),
    }
}

/// Torque limits τ_max (n values, finite, > 0).
fn check_tau(tau: &[f64], n: usize) -> Result<()> {
    if tau.len() != n {
        return Err(GdilError::Shape {
            arg: "torque_limits",
            expected: format!("({n},)"),
            got: format!("{} values", tau.len()),
        });
    }
    if let Some(i) = tau.iter().position(|t| !(t.is_finite() && *t > 0.0)) {
        return Err(GdilError::invalid(
            "torque_limits",
            format!(
                "joint {i}: must be finite and > 0 for torque scaling, got {}",
                tau[i]
            ),
        ));
    }
    Ok(())
}

/// Torque-scaled D (spec §3.5, option off by default; Azad et al. 2019):
/// the unit ball is taken on `diag(τ_max)⁻¹ τ`, i.e. `M → diag(τ_max)⁻¹ M`:
/// `D_τ = 1/‖diag(τ_max)⁻¹ M J_v⁺ p̂‖`.
pub fn dynamic_torque_scaled<R: Dim, C: Dim, S1, R2: Dim, C2: Dim, S2>(
    jv: &Matrix<f64, R, C, S1>,
    mass: &Matrix<f64, R2, C2, S2>,
    p: &Vector3<f64>,
    rcond: f64,
    torque_limits: &[f64],
) -> Result<f64>
where
    S1: Storage<f64, R, C>,
    S2: Storage<f64, R2, C2>,
{
    let n = check_shapes(jv, mass)?;
    check_rcond(rcond)?;
    check_tau(torque_limits, n)?;
    let p = unit_direction("direction", p)?;
    dynamic_core(jv, mass, &p, rcond, Some(torque_limits))
}

/// Torque-scaled Chiacchio radius: `1/‖(J_v M⁻¹ diag(τ_max))⁺ p̂‖`.
pub fn chiacchio_torque_scaled<R: Dim, C: Dim, S1, R2: Dim, C2: Dim, S2>(
    jv: &Matrix<f64, R, C, S1>,
    mass: &Matrix<f64, R2, C2, S2>,
    p: &Vector3<f64>,
    rcond: f64,
    torque_limits: &[f64],
) -> Result<f64>
where
    S1: Storage<f64, R, C>,
    S2: Storage<f64, R2, C2>,
{
    let n = check_shapes(jv, mass)?;
    check_rcond(rcond)?;
    check_tau(torque_limits, n)?;
    let p = unit_direction("direction", p)?;
    chiacchio_core(jv, mass, &p, rcond, Some(torque_limits))
}

/// Dynamic manipulability D of Eq. 26: `1/‖M J_v⁺ p̂‖` (see the module docs
/// for the cutoff and the zero rule at singularities).
///
/// `jv`: 3×n translational Jacobian; `mass`: n×n; `p`: non-zero direction;
/// `rcond` ≥ 0 (default [`DEFAULT_RCOND`]).
pub fn dynamic<R: Dim, C: Dim, S1, R2: Dim, C2: Dim, S2>(
    jv: &Matrix<f64, R, C, S1>,
    mass: &Matrix<f64, R2, C2, S2>,
    p: &Vector3<f64>,
    rcond: f64,
) -> Result<f64>
where
    S1: Storage<f64, R, C>,
    S2: Storage<f64, R2, C2>,
{
    check_shapes(jv, mass)?;
    check_rcond(rcond)?;
    let p = unit_direction("direction", p)?;
    dynamic_unchecked(jv, mass, &p, rcond)
}

/// D on a fixed-size chain state (translational rows of its Jacobian).
#[inline]
pub fn dynamic_state<const N: usize>(
    state: &FixedState<N>,
    p: &Vector3<f64>,
    rcond: f64,
) -> Result<f64> {
    check_rcond(rcond)?;
    let p = unit_direction("direction", p)?;
    dynamic_unchecked(&state.jacobian.fixed_rows::<3>(0), &state.mass, &p, rcond)
}

/// In-place Cholesky of an n×n SPD matrix stored row-major in `a`
/// (lower factor); `false` when not positive definite.
fn cholesky_in_place(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    true
}

/// Chiacchio & Concilio's exact radius `[p̂ᵀ (J M⁻² Jᵀ)⁻¹ p̂]^(−1/2)` =
/// `1/‖(J_v M⁻¹)⁺ p̂‖`, with the same cutoff/zero rule as [`dynamic`].
/// `mass` must be positive definite (`Numerical` error otherwise).
pub fn chiacchio<R: Dim, C: Dim, S1, R2: Dim, C2: Dim, S2>(
    jv: &Matrix<f64, R, C, S1>,
    mass: &Matrix<f64, R2, C2, S2>,
    p: &Vector3<f64>,
    rcond: f64,
) -> Result<f64>
where
    S1: Storage<f64, R, C>,
    S2: Storage<f64, R2, C2>,
{
    check_shapes(jv, mass)?;
    check_rcond(rcond)?;
    let p = unit_direction("direction", p)?;
    chiacchio_unchecked(jv, mass, &p, rcond)
}

/// [`chiacchio`] without validation (see [`dynamic_unchecked`]).
pub fn chiacchio_unchecked<R: Dim, C: Dim, S1, R2: Dim, C2: Dim, S2>(
    jv: &Matrix<f64, R, C, S1>,
    mass: &Matrix<f64, R2, C2, S2>,
    p: &Vector3<f64>,
    rcond: f64,
) -> Result<f64>
where
    S1: Storage<f64, R, C>,
    S2: Storage<f64, R2, C2>,
{
    chiacchio_core(jv, mass, p, rcond, None)
}

fn chiacchio_core<R: Dim, C: Dim, S1, R2: Dim, C2: Dim, S2>(
    jv: &Matrix<f64, R, C, S1>,
    mass: &Matrix<f64, R2, C2, S2>,
    p: &Vector3<f64>,
    rcond: f64,
    tau: Option<&[f64]>,
) -> Result<f64>
where
    S1: Storage<f64, R, C>,
    S2: Storage<f64, R2, C2>,
{
    let n = jv.ncols();
    let mut l = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            l[i * n + j] = 0.5 * (mass[(i, j)] + mass[(j, i)]);
        }
    }
    if !cholesky_in_place(&mut l, n) {
        return Err(GdilError::Numerical(
            "chiacchio manipulability: the mass matrix is not positive definite".into(),
        ));
    }
    // B = J M⁻¹ (3×n): solve M Bᵀ = Jᵀ column by column.
    let mut b = DMatrix::<f64>::zeros(3, n);
    let mut w = vec![0.0; n];
    for r in 0..3 {
        for i in 0..n {
            let mut s = jv[(r, i)];
            for k in 0..i {
                s -= l[i * n + k] * w[k];
            }
            w[i] = s / l[i * n + i];
        }
        for i in (0..n).rev() {
            let mut s = w[i];
            for k in i + 1..n {
                s -= l[k * n + i] * w[k];
            }
            w[i] = s / l[i * n + i];
        }
        for i in 0..n {
            b[(r, i)] = w[i] * tau.map_or(1.0, |t| t[i]);
        }
    }
    let g = gram(&b);
    match gram_pinv_apply(&g, p, rcond) {
        None => Ok(0.0),
        Some(y) => {
            let mut s = 0.0;
            for k in 0..n {
                let v = b[(0, k)] * y[0] + b[(1, k)] * y[1] + b[(2, k)] * y[2];
                s += v * v;
            }
            finish(s.sqrt(), "chiacchio manipulability")
        }
    }
}

/// Kinematic manipulability `√det(J Jᵀ)` of an m×n Jacobian (m ≤ 6 typical:
/// pass `J_v` (3×n) or the full 6×n). Exactly 0 when m > n or when a singular
/// value of J is ≤ rcond·σ_max (a singularity); never NaN.
pub fn yoshikawa<R: Dim, C: Dim, S: Storage<f64, R, C>>(
    j: &Matrix<f64, R, C, S>,
    rcond: f64,
) -> Result<f64> {
    check_rcond(rcond)?;
    check_finite("j", j)?;
    let (m, n) = j.shape();
    if m == 0 || n == 0 {
        return Err(GdilError::Shape {
            arg: "j",
            expected: "(m, n) with m, n ≥ 1".into(),
            got: format!("({m}, {n})"),
        });
    }
    Ok(yoshikawa_unchecked(j, rcond))
}

/// [`yoshikawa`] without validation.
pub fn yoshikawa_unchecked<R: Dim, C: Dim, S: Storage<f64, R, C>>(
    j: &Matrix<f64, R, C, S>,
    rcond: f64,
) -> f64 {
    let (m, n) = j.shape();
    if m > n {
        return 0.0;
    }
    let r2 = rcond * rcond;
    if m == 3 {
        let g = gram(j);
        if cond_bound(&g) > r2.max(FAST_PATH_BOUND) {
            return g.determinant().max(0.0).sqrt();
        }
        let e = g.symmetric_eigenvalues();
        return prod_or_zero(e.as_slice(), r2);
    }
    let mut g = DMatrix::<f64>::zeros(m, m);
    for a in 0..m {
        for b in 0..=a {
            let mut s = 0.0;
            for k in 0..n {
                s += j[(a, k)] * j[(b, k)];
            }
            g[(a, b)] = s;
            g[(b, a)] = s;
        }
    }
    let e = g.symmetric_eigenvalues();
    prod_or_zero(e.as_slice(), r2)
}

fn prod_or_zero(e: &[f64], r2: f64) -> f64 {
    let lmax = e.iter().copied().fold(0.0, f64::max);
    if lmax <= 0.0 || e.iter().any(|&l| l <= r2 * lmax) {
        return 0.0;
    }
    e.iter().product::<f64>().sqrt()
}

/// [`of_state`] with optional torque scaling by `torque_limits` (ignored
/// for [`Kind::Yoshikawa`]).
pub fn of_state_scaled<R: Dim, C: Dim, S1, R2: Dim, C2: Dim, S2>(
    jacobian: &Matrix<f64, R, C, S1>,
    mass: &Matrix<f64, R2, C2, S2>,
    p: Option<&Vector3<f64>>,
    kind: Kind,
    rcond: f64,
    torque_limits: Option<&[f64]>,
) -> Result<f64>
where
    S1: Storage<f64, R, C>,
    S2: Storage<f64, R2, C2>,
{
    let Some(tau) = torque_limits else {
        return of_state(jacobian, mass, p, kind, rcond);
    };
    if jacobian.nrows() < 3 {
        return Err(GdilError::Shape {
            arg: "jacobian",
            expected: "(6, n)".into(),
            got: format!("{:?}", jacobian.shape()),
        });
    }
    let jv = jacobian.rows(0, 3);
    let need = || {
        GdilError::invalid(
            "direction",
            format!("{kind:?} manipulability needs a direction"),
        )
    };
    match kind {
        Kind::Dynamic => dynamic_torque_scaled(&jv, mass, p.ok_or_else(need)?, rcond, tau),
        Kind::Chiacchio => chiacchio_torque_scaled(&jv, mass, p.ok_or_else(need)?, rcond, tau),
        Kind::Yoshikawa => yoshikawa(&jv, rcond),
    }
}

/// Hot-path variant for chain batches: `jv` is 3×n and `mass` n×n, both
/// finite by construction; only `p` (non-zero) and `rcond` are checked.
pub(crate) fn of_rows_unchecked<R: Dim, C: Dim, S1, R2: Dim, C2: Dim, S2>(
    jv: &Matrix<f64, R, C, S1>,
    mass: &Matrix<f64, R2, C2, S2>,
    p: Option<&Vector3<f64>>,
    kind: Kind,
    rcond: f64,
    tau: Option<&[f64]>,
) -> Result<f64>
where
    S1: Storage<f64, R, C>,
    S2: Storage<f64, R2, C2>,
{
    check_rcond(rcond)?;
    if let Some(t) = tau {
        check_tau(t, jv.ncols())?;
    }
    let need = || {
        GdilError::invalid(
            "direction",
            format!("{kind:?} manipulability needs a direction"),
        )
    };
    match kind {
        Kind::Dynamic => dynamic_core(
            jv,
            mass,
            &unit_direction("direction", p.ok_or_else(need)?)?,
            rcond,
            tau,
        ),
        Kind::Chiacchio => chiacchio_core(
            jv,
            mass,
            &unit_direction("direction", p.ok_or_else(need)?)?,
            rcond,
            tau,
        ),
        Kind::Yoshikawa => Ok(yoshikawa_unchecked(jv, rcond)),
    }
}

/// The manipulability of `kind` from a 6×n Jacobian (linear rows first) and
/// the n×n mass matrix; `p` is required except for [`Kind::Yoshikawa`]
/// (which is evaluated on the translational rows J_v).
pub fn of_state<R: Dim, C: Dim, S1, R2: Dim, C2: Dim, S2>(
    jacobian: &Matrix<f64, R, C, S1>,
    mass: &Matrix<f64, R2, C2, S2>,
    p: Option<&Vector3<f64>>,
    kind: Kind,
    rcond: f64,
) -> Result<f64>
where
    S1: Storage<f64, R, C>,
    S2: Storage<f64, R2, C2>,
{
    if jacobian.nrows() < 3 {
        return Err(GdilError::Shape {
            arg: "jacobian",
            expected: "(6, n)".into(),
            got: format!("{:?}", jacobian.shape()),
        });
    }
    let jv = jacobian.rows(0, 3);
    let need = || {
        GdilError::invalid(
            "direction",
            format!("{kind:?} manipulability needs a direction"),
        )
    };
    match kind {
        Kind::Dynamic => dynamic(&jv, mass, p.ok_or_else(need)?, rcond),
        Kind::Chiacchio => chiacchio(&jv, mass, p.ok_or_else(need)?, rcond),
        Kind::Yoshikawa => yoshikawa(&jv, rcond),
    }
}

// ------------------------------------------------------------ batched D
//
// Batched evaluation lives here, not in `kinematics`: it is the chain plus
// Eq. 26, and keeping it here lets the dependency run one way
// (manipulability → kinematics).

/// Stacked results of [`Chain::evaluate_batch`], row-major (numpy order).
#[derive(Debug, Clone, PartialEq)]
pub struct BatchState {
    /// n × 4 × 4 homogeneous end-effector poses.
    pub poses: Vec<f64>,
    /// n × 6 × dof Jacobians.
    pub jacobians: Vec<f64>,
    /// n × dof × dof mass matrices.
    pub masses: Vec<f64>,
    /// n manipulability values (empty when no kind was requested).
    pub manipulability: Vec<f64>,
}

impl Chain {
    /// Batched manipulability of `kind` (see [`of_state`]).
    /// `directions` is n × 3 (one per configuration) or 3 values (shared);
    /// it may be `None` only for [`Kind::Yoshikawa`].
    pub fn manipulability_batch(
        &self,
        qs: &[f64],
        directions: Option<&[f64]>,
        kind: Kind,
        rcond: f64,
    ) -> Result<Vec<f64>> {
        self.manipulability_batch_scaled(qs, directions, kind, rcond, false)
    }

    /// [`Chain::manipulability_batch`], optionally torque-scaled by the
    /// chain's effort limits (`M → diag(τ_max)⁻¹ M`, spec §3.5, off by default).
    pub fn manipulability_batch_scaled(
        &self,
        qs: &[f64],
        directions: Option<&[f64]>,
        kind: Kind,
        rcond: f64,
        torque_scaled: bool,
    ) -> Result<Vec<f64>> {
        let tau = if torque_scaled {
            Some(self.effort.as_slice())
        } else {
            None
        };
        let n = self.check_batch(qs)?;
        let dirs = check_directions(directions, n, kind)?;
        let d = self.dof();
        self.map_rows(qs, 1, |i, q, o| {
            let mut jbuf = [0.0; 6 * 8];
            let mut mbuf = [0.0; 8 * 8];
            let mut heap = Vec::new();
            let (jb, mb): (&mut [f64], &mut [f64]) = if d <= 8 {
                (&mut jbuf[..6 * d], &mut mbuf[..d * d])
            } else {
                heap.resize(6 * d + d * d, 0.0);
                heap.split_at_mut(6 * d)
            };
            self.eval_rows_any(q, Some(&mut *jb), Some(&mut *mb));
            o[0] = self
                .row_manip(jb, mb, dir_at(dirs, i).as_ref(), kind, rcond, tau)
                .map_err(|e| e.within(format_args!("row {i}")))?;
            Ok(())
        })
    }

    /// Poses, Jacobians, mass matrices (and optionally manipulability) of a
    /// batch in one call; all outputs row-major.
    pub fn evaluate_batch(
        &self,
        qs: &[f64],
        directions: Option<&[f64]>,
        kind: Option<Kind>,
        rcond: f64,
    ) -> Result<BatchState> {
        let n = self.check_batch(qs)?;
        let d = self.dof();
        let dirs = match kind {
            Some(k) => check_directions(directions, n, k)?,
            None => None,
        };
        let mut out = BatchState {
            poses: vec![0.0; 16 * n],
            jacobians: vec![0.0; 6 * d * n],
            masses: vec![0.0; d * d * n],
            manipulability: vec![0.0; n],
        };
        let row = |i: usize, ((pose, jo), (mo, man)): RowOut<'_>| -> Result<()> {
            let q = &qs[i * d..(i + 1) * d];
            let (r, p) = self.eval_rows_any(q, Some(&mut *jo), Some(&mut *mo));
            write_pose(&r, &p, pose);
            if let Some(k) = kind {
                man[0] = self
                    .row_manip(jo, mo, dir_at(dirs, i).as_ref(), k, rcond, None)
                    .map_err(|e| e.within(format_args!("row {i}")))?;
            }
            Ok(())
        };
        if n >= PAR_THRESHOLD {
            out.poses
                .par_chunks_mut(16)
                .zip(out.jacobians.par_chunks_mut(6 * d))
                .zip(
                    out.masses
                        .par_chunks_mut(d * d)
                        .zip(out.manipulability.par_chunks_mut(1)),
                )
                .enumerate()
                .try_for_each(|(i, x)| row(i, x))?;
        } else {
            for (i, x) in out
                .poses
                .chunks_mut(16)
                .zip(out.jacobians.chunks_mut(6 * d))
                .zip(
                    out.masses
                        .chunks_mut(d * d)
                        .zip(out.manipulability.chunks_mut(1)),
                )
                .enumerate()
            {
                row(i, x)?;
            }
        }
        if kind.is_none() {
            out.manipulability.clear();
        }
        Ok(out)
    }

    /// Manipulability of one row from row-major J (6×n) and M (n×n) slices.
    fn row_manip(
        &self,
        jac: &[f64],
        mass: &[f64],
        p: Option<&Vector3<f64>>,
        kind: Kind,
        rcond: f64,
        tau: Option<&[f64]>,
    ) -> Result<f64> {
        let n = self.dof();
        let jv = MatrixView::<f64, U3, Dyn, Dyn, Dyn>::from_slice_with_strides_generic(
            &jac[..3 * n],
            U3,
            Dyn(n),
            Dyn(n),
            Dyn(1),
        );
        let m = MatrixView::<f64, Dyn, Dyn, Dyn, Dyn>::from_slice_with_strides_generic(
            mass,
            Dyn(n),
            Dyn(n),
            Dyn(n),
            Dyn(1),
        );
        of_rows_unchecked(&jv, &m, p, kind, rcond, tau)
    }
}

/// One row of [`Chain::evaluate_batch`]: ((pose, jacobian), (mass, manipulability)).
type RowOut<'a> = (
    (&'a mut [f64], &'a mut [f64]),
    (&'a mut [f64], &'a mut [f64]),
);

/// Validate `directions` (n × 3 or 3 values, finite, non-zero rows).
fn check_directions(directions: Option<&[f64]>, n: usize, kind: Kind) -> Result<Option<&[f64]>> {
    match directions {
        None => {
            if kind == Kind::Yoshikawa {
                Ok(None)
            } else {
                Err(GdilError::invalid(
                    "direction",
                    format!("{kind:?} manipulability needs a direction (3,) or (n, 3)"),
                ))
            }
        }
        Some(d) => {
            if d.len() != 3 && d.len() != 3 * n {
                return Err(GdilError::Shape {
                    arg: "direction",
                    expected: format!("(3,) or ({n}, 3)"),
                    got: format!("{} values", d.len()),
                });
            }
            check::finite("direction", d)?;
            Ok(Some(d))
        }
    }
}

fn dir_at(dirs: Option<&[f64]>, i: usize) -> Option<Vector3<f64>> {
    dirs.map(|d| {
        let k = if d.len() == 3 { 0 } else { 3 * i };
        Vector3::new(d[k], d[k + 1], d[k + 2])
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::{DVector, SMatrix};

    fn pinv_ref(j: &DMatrix<f64>, rcond: f64) -> DMatrix<f64> {
        j.clone()
            .pseudo_inverse(rcond * j.singular_values().max())
            .unwrap()
    }

    fn sample() -> (DMatrix<f64>, DMatrix<f64>) {
        let j = DMatrix::from_row_slice(
            3,
            4,
            &[
                0.3, -0.2, 0.5, 0.1, 0.0, 0.4, -0.1, 0.2, 0.6, 0.1, 0.2, -0.3,
            ],
        );
        let a = DMatrix::from_row_slice(
            4,
            4,
            &[
                1.0, 0.2, 0.0, 0.1, 0.3, 0.8, 0.1, 0.0, 0.0, 0.2, 0.5, 0.1, 0.1, 0.0, 0.2, 0.4,
            ],
        );
        let m = &a * a.transpose() + DMatrix::identity(4, 4) * 0.1;
        (j, m)
    }

    #[test]
    fn dynamic_matches_svd_pinv() {
        let (j, m) = sample();
        let p = Vector3::new(1.0, -2.0, 0.5);
        let ph = p.normalize();
        let d = dynamic(&j, &m, &p, DEFAULT_RCOND).unwrap();
        let x = &m * pinv_ref(&j, 1e-6) * DVector::from_column_slice(ph.as_slice());
        assert_relative_eq!(d, 1.0 / x.norm(), max_relative = 1e-12);
        // Fixed-size storage gives the same number.
        let js = SMatrix::<f64, 3, 4>::from_iterator(j.iter().copied());
        let ms = SMatrix::<f64, 4, 4>::from_iterator(m.iter().copied());
        assert_relative_eq!(
            dynamic(&js, &ms, &p, 1e-6).unwrap(),
            d,
            max_relative = 1e-14
        );
    }

    #[test]
    fn chiacchio_matches_formula_and_bounds_dynamic() {
        let (j, m) = sample();
        let p = Vector3::new(0.2, 0.3, -1.0);
        let ph = DVector::from_column_slice(p.normalize().as_slice());
        let minv = m.clone().try_inverse().unwrap();
        let a = &j * &minv * &minv * j.transpose();
        let expect = 1.0 / (ph.transpose() * a.try_inverse().unwrap() * &ph)[(0, 0)].sqrt();
        let c = chiacchio(&j, &m, &p, 1e-6).unwrap();
        assert_relative_eq!(c, expect, max_relative = 1e-10);
        assert!(c >= dynamic(&j, &m, &p, 1e-6).unwrap() - 1e-12);
    }

    #[test]
    fn torque_scaling_matches_scaled_mass() {
        let (j, m) = sample();
        let tau = [87.0, 87.0, 12.0, 12.0];
        let w = DMatrix::from_diagonal(&DVector::from_iterator(4, tau.iter().map(|t| 1.0 / t)));
        let p = Vector3::new(0.4, 0.1, -0.7);
        let ph = DVector::from_column_slice(p.normalize().as_slice());
        let x = &w * &m * pinv_ref(&j, 1e-6) * &ph;
        let d = dynamic_torque_scaled(&j, &m, &p, 1e-6, &tau).unwrap();
        assert_relative_eq!(d, 1.0 / x.norm(), max_relative = 1e-12);
        // Chiacchio: B = J M⁻¹ diag(τ).
        let winv = w.clone().try_inverse().unwrap();
        let b = &j * m.clone().try_inverse().unwrap() * winv;
        let bp = b.clone().pseudo_inverse(1e-12).unwrap() * &ph;
        let c = chiacchio_torque_scaled(&j, &m, &p, 1e-6, &tau).unwrap();
        assert_relative_eq!(c, 1.0 / bp.norm(), max_relative = 1e-9);
        assert!(dynamic_torque_scaled(&j, &m, &p, 1e-6, &[1.0, 0.0, 1.0, 1.0]).is_err());
        assert!(dynamic_torque_scaled(&j, &m, &p, 1e-6, &[1.0]).is_err());
    }

    #[test]
    fn yoshikawa_matches_det() {
        let (j, _) = sample();
        let det = (&j * j.transpose()).determinant();
        assert_relative_eq!(
            yoshikawa(&j, 1e-6).unwrap(),
            det.sqrt(),
            max_relative = 1e-12
        );
        let j6 = DMatrix::from_fn(6, 7, |r, c| {
            (((r * 7 + c) * (r * 7 + c) + 3 * r) as f64 * 0.37).sin()
        });
        let det6 = (&j6 * j6.transpose()).determinant();
        assert_relative_eq!(
            yoshikawa(&j6, 1e-6).unwrap(),
            det6.sqrt(),
            max_relative = 1e-9
        );
        assert_eq!(yoshikawa(&DMatrix::<f64>::zeros(6, 3), 1e-6).unwrap(), 0.0);
    }

    #[test]
    fn singular_gives_zero_only_when_excited() {
        // Rank-2: the third row is a combination of the first two → no
        // motion along u = (1, 1, -1)/√3.
        let mut j = DMatrix::from_row_slice(3, 3, &[1.0, 0.5, 0.0, 0.0, 1.0, 0.3, 0.0, 0.0, 0.0]);
        for c in 0..3 {
            j[(2, c)] = j[(0, c)] + j[(1, c)];
        }
        let m = DMatrix::identity(3, 3) * 2.0;
        let u = Vector3::new(1.0, 1.0, -1.0);
        assert_eq!(dynamic(&j, &m, &u, 1e-6).unwrap(), 0.0);
        assert_eq!(chiacchio(&j, &m, &u, 1e-6).unwrap(), 0.0);
        assert_eq!(yoshikawa(&j, 1e-6).unwrap(), 0.0);
        // A direction inside the reachable plane: finite, equals the SVD pinv.
        let inplane = Vector3::new(1.0, 0.0, 1.0);
        let d = dynamic(&j, &m, &inplane, 1e-6).unwrap();
        let x =
            &m * pinv_ref(&j, 1e-6) * DVector::from_column_slice(inplane.normalize().as_slice());
        assert_relative_eq!(d, 1.0 / x.norm(), max_relative = 1e-9);
        // Zero Jacobian: everything dropped.
        let z = DMatrix::<f64>::zeros(3, 3);
        assert_eq!(dynamic(&z, &m, &u, 1e-6).unwrap(), 0.0);
        assert_eq!(yoshikawa(&z, 1e-6).unwrap(), 0.0);
    }

    #[test]
    fn bad_inputs() {
        let (j, m) = sample();
        assert!(matches!(
            dynamic(&j, &m, &Vector3::zeros(), 1e-6),
            Err(GdilError::InvalidInput { .. })
        ));
        assert!(dynamic(&j, &m, &Vector3::new(f64::NAN, 0.0, 1.0), 1e-6).is_err());
        assert!(dynamic(&j, &m, &Vector3::z(), -1.0).is_err());
        assert!(dynamic(&m, &m, &Vector3::z(), 1e-6).is_err());
        let mut jn = j.clone();
        jn[(1, 2)] = f64::INFINITY;
        assert!(matches!(
            dynamic(&jn, &m, &Vector3::z(), 1e-6),
            Err(GdilError::NonFinite { index: 6, .. })
        ));
        let neg = -m.clone();
        assert!(matches!(
            chiacchio(&j, &neg, &Vector3::z(), 1e-6),
            Err(GdilError::Numerical(_))
        ));
        assert!(matches!(
            dynamic(&j, &DMatrix::zeros(4, 4), &Vector3::z(), 1e-6),
            Err(GdilError::Numerical(_))
        ));
        assert!("foo".parse::<Kind>().is_err());
        assert_eq!("chiacchio".parse::<Kind>().unwrap(), Kind::Chiacchio);
    }

    #[test]
    fn evaluate_batch_matches_single_evaluations() {
        let ch = crate::panda::chain().unwrap();
        let n = 100; // above PAR_THRESHOLD: the parallel path
        let qs: Vec<f64> = (0..n * 7)
            .map(|i| ((i * 37 % 101) as f64 / 101.0 - 0.5) * 1.5)
            .collect();
        let poses = ch.fk_batch(&qs).unwrap();
        let ev = ch
            .evaluate_batch(&qs, Some(&[0.0, 0.0, 1.0]), Some(Kind::Dynamic), 1e-6)
            .unwrap();
        let batch = ch
            .manipulability_batch(&qs, Some(&[0.0, 0.0, 1.0]), Kind::Dynamic, 1e-6)
            .unwrap();
        for i in [0, 17, 99] {
            let st = ch.evaluate(&qs[i * 7..(i + 1) * 7]).unwrap();
            assert_eq!(
                &ev.poses[i * 16..(i + 1) * 16],
                &poses[i * 16..(i + 1) * 16]
            );
            let d = dynamic(&st.jacobian.rows(0, 3), &st.mass, &Vector3::z(), 1e-6).unwrap();
            assert_eq!(ev.manipulability[i], d);
            assert_eq!(batch[i], d);
        }
    }
}
