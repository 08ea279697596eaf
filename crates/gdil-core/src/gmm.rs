//! Full-covariance Gaussian mixture fitted by EM (spec §3.2, Eqs. 2–12, K = 1
//! special case Eqs. 14–15).
//!
//! The algorithm follows scikit-learn's `GaussianMixture(covariance_type="full")`
//! step for step so that, from the same starting point, both produce the same
//! numbers to rounding:
//!
//! * **Initialisation** (sklearn `_initialize_parameters` / `_initialize`): a
//!   responsibility matrix `resp` is built by the chosen [`Init`] method
//!   (k-means++ → one-hot at the k-means++ indices; random-from-data → one-hot at
//!   random distinct indices; random → uniform random rows normalised to 1;
//!   k-means → one-hot Lloyd labels) and weights, means and covariances are
//!   estimated from it by the M-step formulas (Eqs. 9–12) with
//!   `N_k = Σ_n γ(n,k) + 10·ε`, **weights divided by n** (not renormalised, as in
//!   sklearn). `weights_init`, `means_init`, `precisions_init` then replace the
//!   corresponding estimate. With one-hot `resp` every covariance starts at
//!   `reg_covar·I` (each component holds exactly one point), the means at the
//!   given `means_init` and the weights at `(1 + 10ε)/n`.
//! * **E-step** (Eq. 7) in log space with log-sum-exp; the lower bound is the mean
//!   log-likelihood per point (Eq. 5 / n) of the parameters *entering* the step.
//! * **M-step** (Eqs. 9–12) two-pass (means first, then centred scatter), plus
//!   `reg_covar` on every covariance diagonal; weights renormalised to sum 1.
//! * **Stopping**: `|lb_t − lb_{t−1}| < tol` (with `lb_0 = −∞`) or `max_iter`
//!   iterations; among `n_init` restarts the one with the highest final lower
//!   bound wins (the first on ties).
//!
//! Parallelism: the E- and M-step passes run over fixed chunks of
//! [`CHUNK`] points; every chunk yields its own partial sums and the partials
//! are added in chunk order, so the result is bit-identical for any number of
//! threads. From [`PAR_MIN_POINTS`] points on, the chunks of a pass go to the
//! rayon pool; below, they run in order on the calling thread (a pass over a
//! few thousand points costs less than the hand-off to the pool and back, twice
//! per iteration). For d ≤ 4 the passes run on a column-major copy of X with
//! component-major responsibilities, fixed-lane accumulators, an inlined `exp`
//! and one logarithm per chunk; for K ≤ 16 the E-step (Eq. 7, with the sums of
//! Eqs. 5, 9 and 12) is one pass over blocks of 8 points, as is the scatter of
//! Eq. 10. The kernels are compiled for baseline x86-64, AVX2 and AVX-512F,
//! never with FMA, and all builds round identically, so the CPU does not change
//! the result either.

#![allow(clippy::needless_range_loop)] // index loops mirror the equations

use std::f64::consts::PI;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::check;
use crate::error::{GdilError, Result};
use crate::interrupt::Interrupt;

/// Points per parallel work item (fixed: results do not depend on thread count).
pub const CHUNK: usize = 1024;

/// Fewest points for which one EM pass is split over rayon workers. Below it a
/// pass (a few tens of µs) costs less than handing it to the pool and waiting
/// for it, so the chunks run in order on the calling thread; the partial sums
/// are the same chunks added in the same order, so the result is the same bits.
pub const PAR_MIN_POINTS: usize = 8 * CHUNK;

/// Whether a pass over `n` points runs on the rayon pool.
fn parallel(n: usize) -> bool {
    n >= PAR_MIN_POINTS && rayon::current_num_threads() > 1
}

/// How the starting responsibilities are drawn (sklearn's `init_params`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Init {
    /// One-hot responsibilities at greedy k-means++ seeds (sklearn `"k-means++"`).
    #[default]
    KMeansPlusPlus,
    /// One-hot labels of a Lloyd k-means run seeded by k-means++ (sklearn `"kmeans"`,
    /// but reproducible from the seed).
    KMeans,
    /// Uniform random responsibilities normalised per row (sklearn `"random"`).
    Random,
    /// One-hot responsibilities at random distinct points (sklearn `"random_from_data"`).
    RandomFromData,
}

/// Options of [`fit`], with scikit-learn's names and defaults (except `init`,
/// which defaults to k-means++ so that a fixed `seed` reproduces the fit).
#[derive(Debug, Clone, PartialEq)]
pub struct FitOptions {
    /// Number of mixture components K ≥ 1.
    pub n_components: usize,
    /// Convergence threshold on the change of the lower bound (≥ 0).
    pub tol: f64,
    /// Maximum number of EM iterations per initialisation (0 = initialise only).
    pub max_iter: usize,
    /// Non-negative value added to every covariance diagonal (units of x²).
    pub reg_covar: f64,
    /// Number of initialisations; the best lower bound is kept.
    pub n_init: usize,
    /// Responsibility initialisation.
    pub init: Init,
    /// Optional initial weights (K), non-negative, summing to 1.
    pub weights_init: Option<Vec<f64>>,
    /// Optional initial means (K × d, row-major).
    pub means_init: Option<Vec<f64>>,
    /// Optional initial precision matrices (K × d × d), symmetric positive definite.
    pub precisions_init: Option<Vec<f64>>,
    /// Seed of the ChaCha8 generator used by the initialisation.
    pub seed: u64,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            n_components: 1,
            tol: 1e-3,
            max_iter: 100,
            reg_covar: 1e-6,
            n_init: 1,
            init: Init::KMeansPlusPlus,
            weights_init: None,
            means_init: None,
            precisions_init: None,
            seed: 0,
        }
    }
}

impl FitOptions {
    /// Default options with `n_components` components.
    pub fn new(n_components: usize) -> Self {
        FitOptions {
            n_components,
            ..Default::default()
        }
    }
}

/// A Gaussian mixture with full covariances (Eq. 2).
#[derive(Debug, Clone, PartialEq)]
pub struct Gmm {
    /// Dimension d of the data.
    pub dim: usize,
    /// Mixing weights π_k (K), summing to 1 (Eq. 4).
    pub weights: Vec<f64>,
    /// Means μ_k, row-major K × d.
    pub means: Vec<f64>,
    /// Covariances Σ_k, row-major K × d × d.
    pub covariances: Vec<f64>,
}

/// Outcome of [`fit`].
#[derive(Debug, Clone, PartialEq)]
pub struct FitResult {
    /// The fitted mixture.
    pub model: Gmm,
    /// Whether the best initialisation met the tolerance.
    pub converged: bool,
    /// EM iterations of the best initialisation.
    pub n_iter: usize,
    /// Lower bound (mean log-likelihood per point) of the best initialisation,
    /// as scikit-learn's `lower_bound_` (−∞ when `max_iter = 0`).
    pub lower_bound: f64,
}

// ---------------------------------------------------------------------------
// Dense small-matrix helpers (row-major d × d).

/// Lower Cholesky factor of the symmetric matrix `a` (only its lower triangle is
/// read). `None` if `a` is not positive definite.
pub(crate) fn cholesky(a: &[f64], d: usize) -> Option<Vec<f64>> {
    let mut l = vec![0.0; d * d];
    for j in 0..d {
        let mut s = a[j * d + j];
        for p in 0..j {
            s -= l[j * d + p] * l[j * d + p];
        }
        if s.is_nan() || s <= 0.0 || !s.is_finite() {
            return None;
        }
        let ljj = s.sqrt();
        l[j * d + j] = ljj;
        for i in j + 1..d {
            let mut s = a[i * d + j];
            for p in 0..j {
                s -= l[i * d + p] * l[j * d + p];
            }
            l[i * d + j] = s / ljj;
        }
    }
    Some(l)
}

/// Inverse of a lower-triangular matrix (forward substitution on I).
pub(crate) fn invert_lower(l: &[f64], d: usize) -> Vec<f64> {
    let mut inv = vec![0.0; d * d];
    for c in 0..d {
        for i in c..d {
            let mut s = if i == c { 1.0 } else { 0.0 };
            for p in c..i {
                s -= l[i * d + p] * inv[p * d + c];
            }
            inv[i * d + c] = s / l[i * d + i];
        }
    }
    inv
}

/// `U = L⁻ᵀ` (upper triangular) for `Σ = L Lᵀ`, so that `Σ⁻¹ = U Uᵀ`:
/// scikit-learn's `precisions_cholesky_`. Also returns `Σ_j ln U_jj = −½ ln|Σ|`.
fn precision_cholesky(cov: &[f64], d: usize) -> Option<(Vec<f64>, f64)> {
    let l = cholesky(cov, d)?;
    let li = invert_lower(&l, d);
    let mut u = vec![0.0; d * d];
    let mut log_det = 0.0;
    for i in 0..d {
        for j in 0..d {
            u[i * d + j] = li[j * d + i];
        }
        log_det += u[i * d + i].ln();
    }
    Some((u, log_det))
}

fn ill_defined() -> GdilError {
    GdilError::Numerical(
        "fitting the mixture failed because some components have an ill-defined \
         covariance (singleton or collapsed samples); decrease n_components, increase \
         reg_covar, or scale the input data"
            .into(),
    )
}

// ---------------------------------------------------------------------------
// Working parameters (weights may be unnormalised right after initialisation).

#[derive(Debug, Clone)]
struct Params {
    weights: Vec<f64>,
    means: Vec<f64>,
    covariances: Vec<f64>,
    /// Per component `U` (d × d row-major, upper triangular).
    prec_chol: Vec<f64>,
    /// Per component `Σ_j ln U_jj`.
    log_det: Vec<f64>,
}

impl Params {
    fn from_covariances(
        weights: Vec<f64>,
        means: Vec<f64>,
        covariances: Vec<f64>,
        d: usize,
    ) -> Result<Params> {
        let k = weights.len();
        let mut prec_chol = Vec::with_capacity(k * d * d);
        let mut log_det = Vec::with_capacity(k);
        for c in covariances.chunks_exact(d * d) {
            let (u, ld) = precision_cholesky(c, d).ok_or_else(ill_defined)?;
            prec_chol.extend_from_slice(&u);
            log_det.push(ld);
        }
        Ok(Params {
            weights,
            means,
            covariances,
            prec_chol,
            log_det,
        })
    }

    fn into_gmm(self, d: usize) -> Gmm {
        Gmm {
            dim: d,
            weights: self.weights,
            means: self.means,
            covariances: self.covariances,
        }
    }
}

/// Weighted log-probabilities `ln π_k + ln N(x | μ_k, Σ_k)` of one point into
/// `out`; `cst[k] = ln π_k − ½ d ln 2π + Σ_j ln U_jj` is precomputed by [`log_consts`].
#[inline(always)]
fn weighted_log_prob<const D: usize>(
    x: &[f64],
    dd: usize,
    cst: &[f64],
    p: &Params,
    diff: &mut [f64],
    out: &mut [f64],
) {
    let d = if D > 0 { D } else { dd };
    let x = &x[..d];
    let diff = &mut diff[..d];
    for (k, o) in out.iter_mut().enumerate() {
        let mu = &p.means[k * d..(k + 1) * d];
        let u = &p.prec_chol[k * d * d..(k + 1) * d * d];
        for i in 0..d {
            diff[i] = x[i] - mu[i];
        }
        // y_j = Σ_{i ≤ j} diff_i U_ij ; maha = Σ_j y_j²
        let mut maha = 0.0;
        for j in 0..d {
            let mut y = 0.0;
            for i in 0..=j {
                y += diff[i] * u[i * d + j];
            }
            maha += y * y;
        }
        *o = cst[k] - 0.5 * maha;
    }
}

/// Per-component constants `ln π_k − ½ d ln 2π + Σ_j ln U_jj`.
fn log_consts(p: &Params, d: usize) -> Vec<f64> {
    let c = -0.5 * d as f64 * (2.0 * PI).ln();
    p.weights
        .iter()
        .zip(&p.log_det)
        .map(|(w, ld)| w.ln() + (c + ld))
        .collect()
}

/// log-sum-exp of a small slice (max-shifted).
#[inline(always)]
fn logsumexp(v: &[f64]) -> f64 {
    let m = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !m.is_finite() {
        return m;
    }
    let s: f64 = v.iter().map(|&a| (a - m).exp()).sum();
    m + s.ln()
}

/// Per-chunk partial sums of the E-step + first moments.
struct Moments {
    sum_lpn: f64,
    nk: Vec<f64>,
    sx: Vec<f64>,
}

/// E-step over all points: fills `resp` (n × K) and returns the summed
/// `ln p(x_n)` with `Σ_n γ(n,k)` and `Σ_n γ(n,k) x_n`.
fn e_step<const D: usize>(x: &[f64], d: usize, p: &Params, resp: &mut [f64]) -> Moments {
    if D > 0 {
        return e_step_fixed::<D>(x, p, resp);
    }
    let k = p.weights.len();
    let cst = log_consts(p, d);
    let parts: Vec<Moments> = x
        .par_chunks(CHUNK * d)
        .zip(resp.par_chunks_mut(CHUNK * k))
        .map(|(xc, rc)| {
            let mut m = Moments {
                sum_lpn: 0.0,
                nk: vec![0.0; k],
                sx: vec![0.0; k * d],
            };
            let mut diff = vec![0.0; d];
            for (xi, ri) in xc.chunks_exact(d).zip(rc.chunks_exact_mut(k)) {
                weighted_log_prob::<D>(xi, d, &cst, p, &mut diff, ri);
                let mx = ri.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let mut s = 0.0;
                for r in ri.iter_mut() {
                    *r = (*r - mx).exp();
                    s += *r;
                }
                m.sum_lpn += mx + s.ln();
                let inv = 1.0 / s;
                for (c, r) in ri.iter_mut().enumerate() {
                    let g = *r * inv;
                    *r = g;
                    m.nk[c] += g;
                    let sx = &mut m.sx[c * d..(c + 1) * d];
                    for j in 0..d {
                        sx[j] += g * xi[j];
                    }
                }
            }
            m
        })
        .collect();
    let mut tot = Moments {
        sum_lpn: 0.0,
        nk: vec![0.0; k],
        sx: vec![0.0; k * d],
    };
    for m in parts {
        tot.sum_lpn += m.sum_lpn;
        for (a, b) in tot.nk.iter_mut().zip(&m.nk) {
            *a += b;
        }
        for (a, b) in tot.sx.iter_mut().zip(&m.sx) {
            *a += b;
        }
    }
    tot
}

/// Sum chunk partials in chunk order (deterministic for any thread count).
fn reduce_moments(parts: Vec<Moments>, k: usize, d: usize) -> Moments {
    let mut tot = Moments {
        sum_lpn: 0.0,
        nk: vec![0.0; k],
        sx: vec![0.0; k * d],
    };
    for m in parts {
        tot.sum_lpn += m.sum_lpn;
        for (a, b) in tot.nk.iter_mut().zip(&m.nk) {
            *a += b;
        }
        for (a, b) in tot.sx.iter_mut().zip(&m.sx) {
            *a += b;
        }
    }
    tot
}

/// `eˣ` for `x ≤ 0` (the shifted log-responsibilities), inlined so the
/// per-component loop pipelines: Cody–Waite reduction `x = n ln2 + r`,
/// `|r| ≤ ln2/2`, Taylor polynomial to `r¹³` (truncation < 1e-17) and an exponent
/// shift. Within 2 ulp of `f64::exp`; very negative `x` (results below
/// 2⁻¹⁰²²) fall back to `f64::exp`.
#[inline(always)]
pub(crate) fn exp_neg(x: f64) -> f64 {
    if x.is_nan() || x < -708.0 {
        return x.exp();
    }
    const SHIFT: f64 = 6_755_399_441_055_744.0; // 1.5·2⁵² : round-to-nearest trick
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
    let t = x * std::f64::consts::LOG2_E + SHIFT;
    let n = t - SHIFT;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    // Estrin-style evaluation of Σ_{i=0}^{13} rⁱ/i!
    let r2 = r * r;
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    let c = |a: f64, b: f64| a + b * r;
    let p01 = c(1.0, 1.0);
    let p23 = c(1.0 / 2.0, 1.0 / 6.0);
    let p45 = c(1.0 / 24.0, 1.0 / 120.0);
    let p67 = c(1.0 / 720.0, 1.0 / 5040.0);
    let p89 = c(1.0 / 40320.0, 1.0 / 362_880.0);
    let p1011 = c(1.0 / 3_628_800.0, 1.0 / 39_916_800.0);
    let p1213 = c(1.0 / 479_001_600.0, 1.0 / 6_227_020_800.0);
    let q03 = p01 + p23 * r2;
    let q47 = p45 + p67 * r2;
    let q811 = p89 + p1011 * r2;
    let q07 = q03 + q47 * r4;
    let q813 = q811 + p1213 * r4;
    let p = q07 + q813 * r8;
    let ni = n as i64;
    f64::from_bits((p.to_bits() as i64 + (ni << 52)) as u64)
}

/// Branch-free [`exp_neg`] (results below 2⁻¹⁰²² flush to 0).
#[inline(always)]
pub(crate) fn exp_neg_v(x: f64) -> f64 {
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
    let xc = if x < -708.0 { -708.0 } else { x };
    let t = xc * std::f64::consts::LOG2_E + SHIFT;
    let n = t - SHIFT;
    let r = (xc - n * LN2_HI) - n * LN2_LO;
    let r2 = r * r;
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    let p01 = 1.0 + r;
    let p23 = 1.0 / 2.0 + r * (1.0 / 6.0);
    let p45 = 1.0 / 24.0 + r * (1.0 / 120.0);
    let p67 = 1.0 / 720.0 + r * (1.0 / 5040.0);
    let p89 = 1.0 / 40320.0 + r * (1.0 / 362_880.0);
    let p1011 = 1.0 / 3_628_800.0 + r * (1.0 / 39_916_800.0);
    let p1213 = 1.0 / 479_001_600.0 + r * (1.0 / 6_227_020_800.0);
    let q03 = p01 + p23 * r2;
    let q47 = p45 + p67 * r2;
    let q811 = p89 + p1011 * r2;
    let q07 = q03 + q47 * r4;
    let q813 = q811 + p1213 * r4;
    let p = q07 + q813 * r8;
    let ni = t.to_bits().wrapping_sub(SHIFT.to_bits());
    let v = f64::from_bits(p.to_bits().wrapping_add(ni << 52));
    if x < -708.0 { 0.0 } else { v }
}

/// Accumulates `Σ ln s_i` for `s_i ∈ [1, K]` with one logarithm per chunk: the
/// running product is renormalised to `[1, 2)` after each factor and its binary
/// exponent is summed separately.
struct LogProduct {
    mant: f64,
    exp2: i64,
}

impl LogProduct {
    fn new() -> Self {
        LogProduct { mant: 1.0, exp2: 0 }
    }
    #[inline(always)]
    fn push(&mut self, s: f64) {
        let b = (self.mant * s).to_bits();
        self.exp2 += ((b >> 52) & 0x7ff) as i64 - 1023;
        self.mant = f64::from_bits((b & 0x000f_ffff_ffff_ffff) | 0x3ff0_0000_0000_0000);
    }
    fn ln(&self) -> f64 {
        self.mant.ln() + self.exp2 as f64 * std::f64::consts::LN_2
    }
}

/// Fixed-dimension E-step (d = D known at compile time: stack arrays, unrolled loops).
/// Same operations in the same order as the generic path.
fn e_step_fixed<const D: usize>(x: &[f64], p: &Params, resp: &mut [f64]) -> Moments {
    let k = p.weights.len();
    let cst = log_consts(p, D);
    let mu: Vec<[f64; D]> = p
        .means
        .chunks_exact(D)
        .map(|m| std::array::from_fn(|i| m[i]))
        .collect();
    let u: Vec<[[f64; D]; D]> = p
        .prec_chol
        .chunks_exact(D * D)
        .map(|m| std::array::from_fn(|i| std::array::from_fn(|j| m[i * D + j])))
        .collect();
    let parts: Vec<Moments> = x
        .par_chunks(CHUNK * D)
        .zip(resp.par_chunks_mut(CHUNK * k))
        .map(|(xc, rc)| {
            let mut sum_mx = 0.0;
            let mut prod = LogProduct::new();
            let mut nk = vec![0.0; k];
            let mut sx = vec![[0.0; D]; k];
            for (xi, ri) in xc.chunks_exact(D).zip(rc.chunks_exact_mut(k)) {
                let xa: [f64; D] = std::array::from_fn(|i| xi[i]);
                let mut mx = f64::NEG_INFINITY;
                for ((r, (m, uc)), c) in ri.iter_mut().zip(mu.iter().zip(&u)).zip(&cst) {
                    let diff: [f64; D] = std::array::from_fn(|i| xa[i] - m[i]);
                    let mut maha = 0.0;
                    for j in 0..D {
                        let mut y = 0.0;
                        for i in 0..=j {
                            y += diff[i] * uc[i][j];
                        }
                        maha += y * y;
                    }
                    let v = c - 0.5 * maha;
                    *r = v;
                    mx = mx.max(v);
                }
                let mut s = 0.0;
                for r in ri.iter_mut() {
                    *r = exp_neg(*r - mx);
                    s += *r;
                }
                sum_mx += mx;
                prod.push(s);
                let inv = 1.0 / s;
                for ((r, n), sxc) in ri.iter_mut().zip(nk.iter_mut()).zip(sx.iter_mut()) {
                    let g = *r * inv;
                    *r = g;
                    *n += g;
                    for j in 0..D {
                        sxc[j] += g * xa[j];
                    }
                }
            }
            Moments {
                sum_lpn: sum_mx + prod.ln(),
                nk,
                sx: sx.into_iter().flatten().collect(),
            }
        })
        .collect();
    reduce_moments(parts, k, D)
}

/// Fixed-dimension centred scatter (see [`scatter`]).
fn scatter_fixed<const D: usize>(x: &[f64], k: usize, means: &[f64], resp: &[f64]) -> Vec<f64> {
    let mu: Vec<[f64; D]> = means
        .chunks_exact(D)
        .map(|m| std::array::from_fn(|i| m[i]))
        .collect();
    let parts: Vec<Vec<[[f64; D]; D]>> = x
        .par_chunks(CHUNK * D)
        .zip(resp.par_chunks(CHUNK * k))
        .map(|(xc, rc)| {
            let mut s = vec![[[0.0; D]; D]; k];
            for (xi, ri) in xc.chunks_exact(D).zip(rc.chunks_exact(k)) {
                let xa: [f64; D] = std::array::from_fn(|i| xi[i]);
                for ((g, m), sc) in ri.iter().zip(&mu).zip(s.iter_mut()) {
                    let diff: [f64; D] = std::array::from_fn(|i| xa[i] - m[i]);
                    for i in 0..D {
                        let gi = g * diff[i];
                        for j in 0..=i {
                            sc[i][j] += gi * diff[j];
                        }
                    }
                }
            }
            s
        })
        .collect();
    let mut tot = vec![[[0.0; D]; D]; k];
    for s in parts {
        for (a, b) in tot.iter_mut().zip(&s) {
            for i in 0..D {
                for j in 0..=i {
                    a[i][j] += b[i][j];
                }
            }
        }
    }
    let mut out = vec![0.0; k * D * D];
    for (c, a) in tot.iter().enumerate() {
        for i in 0..D {
            for j in 0..=i {
                out[c * D * D + i * D + j] = a[i][j];
                out[c * D * D + j * D + i] = a[i][j];
            }
        }
    }
    out
}

/// Centred weighted scatter `Σ_n γ(n,k)(x_n − μ_k)(x_n − μ_k)ᵀ` (lower triangle
/// filled, then mirrored) for every component.
fn scatter<const D: usize>(x: &[f64], d: usize, k: usize, means: &[f64], resp: &[f64]) -> Vec<f64> {
    if D > 0 {
        return scatter_fixed::<D>(x, k, means, resp);
    }
    let parts: Vec<Vec<f64>> = x
        .par_chunks(CHUNK * d)
        .zip(resp.par_chunks(CHUNK * k))
        .map(|(xc, rc)| {
            let d = if D > 0 { D } else { d };
            let mut s = vec![0.0; k * d * d];
            let mut diff = vec![0.0; d];
            for (xi, ri) in xc.chunks_exact(d).zip(rc.chunks_exact(k)) {
                for c in 0..k {
                    let g = ri[c];
                    let mu = &means[c * d..(c + 1) * d];
                    for i in 0..d {
                        diff[i] = xi[i] - mu[i];
                    }
                    let sc = &mut s[c * d * d..(c + 1) * d * d];
                    for i in 0..d {
                        let gi = g * diff[i];
                        for j in 0..=i {
                            sc[i * d + j] += gi * diff[j];
                        }
                    }
                }
            }
            s
        })
        .collect();
    let mut tot = vec![0.0; k * d * d];
    for s in parts {
        for (a, b) in tot.iter_mut().zip(&s) {
            *a += b;
        }
    }
    for c in 0..k {
        let sc = &mut tot[c * d * d..(c + 1) * d * d];
        for i in 0..d {
            for j in 0..i {
                sc[j * d + i] = sc[i * d + j];
            }
        }
    }
    tot
}

/// M-step (Eqs. 9–12) from responsibilities and their first moments:
/// `(nk + 10ε, means, covariances + reg·I)`.
fn estimate_parameters<const D: usize>(
    x: &[f64],
    d: usize,
    resp: &[f64],
    nk_raw: &[f64],
    sx: &[f64],
    reg_covar: f64,
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let k = nk_raw.len();
    let nk: Vec<f64> = nk_raw.iter().map(|v| v + 10.0 * f64::EPSILON).collect();
    let mut means = vec![0.0; k * d];
    for c in 0..k {
        for j in 0..d {
            means[c * d + j] = sx[c * d + j] / nk[c];
        }
    }
    let mut cov = scatter::<D>(x, d, k, &means, resp);
    for c in 0..k {
        let sc = &mut cov[c * d * d..(c + 1) * d * d];
        for v in sc.iter_mut() {
            *v /= nk[c];
        }
        for i in 0..d {
            sc[i * d + i] += reg_covar;
        }
    }
    (nk, means, cov)
}

/// `(N_k + 10ε, μ_k)` from the summed responsibilities and first moments.
fn first_moments(nk_raw: &[f64], sx: &[f64], d: usize) -> (Vec<f64>, Vec<f64>) {
    let nk: Vec<f64> = nk_raw.iter().map(|v| v + 10.0 * f64::EPSILON).collect();
    let mut means = vec![0.0; sx.len()];
    for (c, n) in nk.iter().enumerate() {
        for j in 0..d {
            means[c * d + j] = sx[c * d + j] / n;
        }
    }
    (nk, means)
}

/// Scatter → covariance: divide by `N_k`, add `reg_covar` to the diagonal.
fn finish_covariances(cov: &mut [f64], nk: &[f64], d: usize, reg_covar: f64) {
    for (sc, n) in cov.chunks_exact_mut(d * d).zip(nk) {
        for v in sc.iter_mut() {
            *v /= n;
        }
        for i in 0..d {
            sc[i * d + i] += reg_covar;
        }
    }
}

/// Vectorisable fixed-dimension EM passes over a column-major copy of X.
///
/// Within a chunk of `L ≤ CHUNK` points the responsibilities are stored
/// component-major (`resp[chunk_start·K + k·L + i]`), and every reduction over
/// points runs in [`LANES`] interleaved accumulators summed in a fixed order, so
/// the loops vectorise and the result still does not depend on the thread count.
mod soa {
    use super::*;

    /// Interleaved accumulators per reduction.
    pub(super) const LANES: usize = 4;

    /// Largest K that the one-pass E-step [`e_chunk_fused`] handles (its
    /// accumulators live in fixed-size stack arrays); larger K take [`e_chunk`].
    pub(super) const MAX_FUSED_K: usize = 16;

    #[inline(always)]
    fn lane_sum(a: &[f64; LANES]) -> f64 {
        (a[0] + a[1]) + (a[2] + a[3])
    }

    pub(super) fn e_step<const D: usize>(
        xt: &[f64],
        n: usize,
        p: &Params,
        resp: &mut [f64],
    ) -> Moments {
        let k = p.weights.len();
        let cst = log_consts(p, D);
        let mu: Vec<[f64; D]> = p
            .means
            .chunks_exact(D)
            .map(|m| std::array::from_fn(|i| m[i]))
            .collect();
        let u: Vec<[[f64; D]; D]> = p
            .prec_chol
            .chunks_exact(D * D)
            .map(|m| std::array::from_fn(|i| std::array::from_fn(|j| m[i * D + j])))
            .collect();
        let f =
            |(ci, rc): (usize, &mut [f64])| e_chunk_dispatch::<D>(ci, rc, xt, n, k, &cst, &mu, &u);
        let parts: Vec<Moments> = if parallel(n) {
            resp.par_chunks_mut(CHUNK * k).enumerate().map(f).collect()
        } else {
            resp.chunks_mut(CHUNK * k).enumerate().map(f).collect()
        };
        reduce_moments(parts, k, D)
    }

    /// Points per block of the one-pass E-step: two groups of [`LANES`].
    const BLOCK: usize = 2 * LANES;

    /// The E-step (Eq. 7: responsibilities by log-sum-exp; Eq. 5: the summed
    /// log-likelihood; Eqs. 12 and 9: N_k and Σ_n γ(n,k) x_n) of one chunk in one
    /// pass over its points (see [`e_chunk`]):
    /// per block of [`BLOCK`] points, the weighted log-probabilities of all
    /// K ≤ [`MAX_FUSED_K`] components, their maximum, the shifted exponentials
    /// and their sum, the responsibilities and the first moments stay in
    /// registers and stack arrays, and only the responsibilities are stored.
    /// Every value is computed by the same operations in the same order as in
    /// [`e_chunk`] (per point: components in order; per reduction: point i into
    /// lane i mod [`LANES`], points in order), so both give the same bits.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn e_chunk_fused<const D: usize>(
        ci: usize,
        rc: &mut [f64],
        xt: &[f64],
        n: usize,
        k: usize,
        cst: &[f64],
        mu: &[[f64; D]],
        u: &[[[f64; D]; D]],
    ) -> Moments {
        let start = ci * CHUNK;
        let l = rc.len() / k;
        let cols: [&[f64]; D] = std::array::from_fn(|j| &xt[j * n + start..j * n + start + l]);
        let mut prod = LogProduct::new();
        let mut mx_acc = [0.0; LANES];
        let mut acc_n = [[0.0; LANES]; MAX_FUSED_K];
        let mut acc_x = [[[0.0; LANES]; D]; MAX_FUSED_K];
        let mut v = [[0.0; BLOCK]; MAX_FUSED_K];
        let whole = l / BLOCK * BLOCK;
        let mut i0 = 0;
        while i0 < l {
            // the slots of this block that hold points (all but in the last block)
            let w = if i0 < whole { BLOCK } else { l - i0 };
            let xb: [[f64; BLOCK]; D] = std::array::from_fn(|j| {
                std::array::from_fn(|t| if t < w { cols[j][i0 + t] } else { 0.0 })
            });
            let mut mx = [f64::NEG_INFINITY; BLOCK];
            for c in 0..k {
                let (m, uc, cc) = (&mu[c], &u[c], cst[c]);
                for t in 0..BLOCK {
                    let diff: [f64; D] = std::array::from_fn(|j| xb[j][t] - m[j]);
                    let mut maha = 0.0;
                    for j in 0..D {
                        let mut y = 0.0;
                        for a in 0..=j {
                            y += diff[a] * uc[a][j];
                        }
                        maha += y * y;
                    }
                    let vt = cc - 0.5 * maha;
                    v[c][t] = vt;
                    mx[t] = if vt > mx[t] { vt } else { mx[t] };
                }
            }
            let mut sum = [0.0; BLOCK];
            for c in 0..k {
                for t in 0..BLOCK {
                    let e = exp_neg_v(v[c][t] - mx[t]);
                    v[c][t] = e;
                    sum[t] += e;
                }
            }
            for t in 0..w {
                prod.push(sum[t]);
                mx_acc[t % LANES] += mx[t];
            }
            let inv: [f64; BLOCK] = std::array::from_fn(|t| 1.0 / sum[t]);
            if w == BLOCK {
                for c in 0..k {
                    let g: [f64; BLOCK] = std::array::from_fn(|t| v[c][t] * inv[t]);
                    rc[c * l + i0..c * l + i0 + BLOCK].copy_from_slice(&g);
                    // lane t takes point t, then point t + LANES (the points' order)
                    for h in 0..BLOCK / LANES {
                        for t in 0..LANES {
                            acc_n[c][t] += g[h * LANES + t];
                        }
                        for j in 0..D {
                            for t in 0..LANES {
                                acc_x[c][j][t] += g[h * LANES + t] * xb[j][h * LANES + t];
                            }
                        }
                    }
                }
            } else {
                for c in 0..k {
                    for t in 0..w {
                        let g = v[c][t] * inv[t];
                        rc[c * l + i0 + t] = g;
                        acc_n[c][t % LANES] += g;
                        for j in 0..D {
                            acc_x[c][j][t % LANES] += g * xb[j][t];
                        }
                    }
                }
            }
            i0 += BLOCK;
        }
        let mut nk = vec![0.0; k];
        let mut sx = vec![0.0; k * D];
        for c in 0..k {
            nk[c] = lane_sum(&acc_n[c]);
            for j in 0..D {
                sx[c * D + j] = lane_sum(&acc_x[c][j]);
            }
        }
        Moments {
            sum_lpn: lane_sum(&mx_acc) + prod.ln(),
            nk,
            sx,
        }
    }

    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn e_chunk<const D: usize>(
        ci: usize,
        rc: &mut [f64],
        xt: &[f64],
        n: usize,
        k: usize,
        cst: &[f64],
        mu: &[[f64; D]],
        u: &[[[f64; D]; D]],
    ) -> Moments {
        let start = ci * CHUNK;
        let l = rc.len() / k;
        let cols: [&[f64]; D] = std::array::from_fn(|j| &xt[j * n + start..j * n + start + l]);
        // weighted log-probabilities, component-major
        for (c, rk) in rc.chunks_exact_mut(l).enumerate() {
            let (m, uc, cc) = (&mu[c], &u[c], cst[c]);
            for i in 0..l {
                let diff: [f64; D] = std::array::from_fn(|j| cols[j][i] - m[j]);
                let mut maha = 0.0;
                for j in 0..D {
                    let mut y = 0.0;
                    for a in 0..=j {
                        y += diff[a] * uc[a][j];
                    }
                    maha += y * y;
                }
                rk[i] = cc - 0.5 * maha;
            }
        }
        let mut mx = vec![f64::NEG_INFINITY; l];
        for rk in rc.chunks_exact(l) {
            for i in 0..l {
                mx[i] = if rk[i] > mx[i] { rk[i] } else { mx[i] };
            }
        }
        let mut sum = vec![0.0; l];
        for rk in rc.chunks_exact_mut(l) {
            for i in 0..l {
                let e = exp_neg_v(rk[i] - mx[i]);
                rk[i] = e;
                sum[i] += e;
            }
        }
        let mut prod = LogProduct::new();
        let mut mx_acc = [0.0; LANES];
        for i in 0..l {
            prod.push(sum[i]);
            mx_acc[i % LANES] += mx[i];
            sum[i] = 1.0 / sum[i];
        }
        let inv = sum;
        let mut nk = vec![0.0; k];
        let mut sx = vec![0.0; k * D];
        for (c, rk) in rc.chunks_exact_mut(l).enumerate() {
            let mut acc_n = [0.0; LANES];
            let mut acc_x = [[0.0; LANES]; D];
            let blocks = l / LANES * LANES;
            for i0 in (0..blocks).step_by(LANES) {
                for t in 0..LANES {
                    let i = i0 + t;
                    let g = rk[i] * inv[i];
                    rk[i] = g;
                    acc_n[t] += g;
                    for j in 0..D {
                        acc_x[j][t] += g * cols[j][i];
                    }
                }
            }
            for i in blocks..l {
                let g = rk[i] * inv[i];
                rk[i] = g;
                acc_n[i % LANES] += g;
                for j in 0..D {
                    acc_x[j][i % LANES] += g * cols[j][i];
                }
            }
            nk[c] = lane_sum(&acc_n);
            for j in 0..D {
                sx[c * D + j] = lane_sum(&acc_x[j]);
            }
        }
        Moments {
            sum_lpn: lane_sum(&mx_acc) + prod.ln(),
            nk,
            sx,
        }
    }

    /// Defines `$name`, `$kernel` compiled with the target feature `$feat` (never with
    /// FMA: Rust does not contract a separate `*` and `+`, so every lane rounds
    /// like the scalar SSE2 code and results do not depend on the CPU).
    macro_rules! e_kernel_with {
        ($name:ident, $kernel:ident, $feat:literal) => {
            #[cfg(target_arch = "x86_64")]
            #[allow(clippy::too_many_arguments)]
            #[target_feature(enable = $feat)]
            fn $name<const D: usize>(
                ci: usize,
                rc: &mut [f64],
                xt: &[f64],
                n: usize,
                k: usize,
                cst: &[f64],
                mu: &[[f64; D]],
                u: &[[[f64; D]; D]],
            ) -> Moments {
                $kernel::<D>(ci, rc, xt, n, k, cst, mu, u)
            }
        };
    }
    e_kernel_with!(e_chunk_avx2, e_chunk, "avx2");
    e_kernel_with!(e_chunk_fused_avx2, e_chunk_fused, "avx2");
    e_kernel_with!(e_chunk_fused_avx512, e_chunk_fused, "avx512f");

    #[allow(clippy::too_many_arguments)]
    fn e_chunk_dispatch<const D: usize>(
        ci: usize,
        rc: &mut [f64],
        xt: &[f64],
        n: usize,
        k: usize,
        cst: &[f64],
        mu: &[[f64; D]],
        u: &[[[f64; D]; D]],
    ) -> Moments {
        let fused = k <= MAX_FUSED_K;
        #[cfg(target_arch = "x86_64")]
        if fused && std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports AVX-512F (checked just above).
            return unsafe { e_chunk_fused_avx512::<D>(ci, rc, xt, n, k, cst, mu, u) };
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe {
                if fused {
                    e_chunk_fused_avx2::<D>(ci, rc, xt, n, k, cst, mu, u)
                } else {
                    e_chunk_avx2::<D>(ci, rc, xt, n, k, cst, mu, u)
                }
            };
        }
        if fused {
            return e_chunk_fused::<D>(ci, rc, xt, n, k, cst, mu, u);
        }
        e_chunk::<D>(ci, rc, xt, n, k, cst, mu, u)
    }

    pub(super) fn scatter<const D: usize>(
        xt: &[f64],
        n: usize,
        k: usize,
        means: &[f64],
        resp: &[f64],
    ) -> Vec<f64> {
        let f = |(ci, rc): (usize, &[f64])| s_chunk_dispatch::<D>(ci, rc, xt, n, k, means);
        let parts: Vec<Vec<f64>> = if parallel(n) {
            resp.par_chunks(CHUNK * k).enumerate().map(f).collect()
        } else {
            resp.chunks(CHUNK * k).enumerate().map(f).collect()
        };
        let mut tot = vec![0.0; k * D * D];
        for s in parts {
            for (a, b) in tot.iter_mut().zip(&s) {
                *a += b;
            }
        }
        tot
    }

    #[inline(always)]
    fn s_chunk<const D: usize>(
        ci: usize,
        rc: &[f64],
        xt: &[f64],
        n: usize,
        k: usize,
        means: &[f64],
    ) -> Vec<f64> {
        let start = ci * CHUNK;
        let l = rc.len() / k;
        let cols: [&[f64]; D] = std::array::from_fn(|j| &xt[j * n + start..j * n + start + l]);
        let mut out = vec![0.0; k * D * D];
        for (c, rk) in rc.chunks_exact(l).enumerate() {
            let m = &means[c * D..(c + 1) * D];
            let mut acc = [[[0.0; LANES]; D]; D];
            let blocks = l / BLOCK * BLOCK;
            // whole blocks: BLOCK points side by side (one vector per term); lane t
            // takes point t, then point t + LANES (the points' order)
            for i0 in (0..blocks).step_by(BLOCK) {
                let g: [f64; BLOCK] = std::array::from_fn(|t| rk[i0 + t]);
                let diff: [[f64; BLOCK]; D] =
                    std::array::from_fn(|j| std::array::from_fn(|t| cols[j][i0 + t] - m[j]));
                for a in 0..D {
                    let ga: [f64; BLOCK] = std::array::from_fn(|t| g[t] * diff[a][t]);
                    for b in 0..=a {
                        let p: [f64; BLOCK] = std::array::from_fn(|t| ga[t] * diff[b][t]);
                        for h in 0..BLOCK / LANES {
                            for t in 0..LANES {
                                acc[a][b][t] += p[h * LANES + t];
                            }
                        }
                    }
                }
            }
            for i in blocks..l {
                let t = i % LANES;
                let g = rk[i];
                let diff: [f64; D] = std::array::from_fn(|j| cols[j][i] - m[j]);
                for a in 0..D {
                    let ga = g * diff[a];
                    for b in 0..=a {
                        acc[a][b][t] += ga * diff[b];
                    }
                }
            }
            for a in 0..D {
                for b in 0..=a {
                    let v = lane_sum(&acc[a][b]);
                    out[c * D * D + a * D + b] = v;
                    out[c * D * D + b * D + a] = v;
                }
            }
        }
        out
    }

    /// [`s_chunk`] (the scatter of Eq. 10) compiled for AVX-512F (no FMA for
    /// separate `*` and `+`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    fn s_chunk_avx512<const D: usize>(
        ci: usize,
        rc: &[f64],
        xt: &[f64],
        n: usize,
        k: usize,
        means: &[f64],
    ) -> Vec<f64> {
        s_chunk::<D>(ci, rc, xt, n, k, means)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn s_chunk_avx2<const D: usize>(
        ci: usize,
        rc: &[f64],
        xt: &[f64],
        n: usize,
        k: usize,
        means: &[f64],
    ) -> Vec<f64> {
        s_chunk::<D>(ci, rc, xt, n, k, means)
    }

    fn s_chunk_dispatch<const D: usize>(
        ci: usize,
        rc: &[f64],
        xt: &[f64],
        n: usize,
        k: usize,
        means: &[f64],
    ) -> Vec<f64> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports AVX-512F (checked just above).
            return unsafe { s_chunk_avx512::<D>(ci, rc, xt, n, k, means) };
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { s_chunk_avx2::<D>(ci, rc, xt, n, k, means) };
        }
        s_chunk::<D>(ci, rc, xt, n, k, means)
    }

    #[cfg(all(test, target_arch = "x86_64"))]
    #[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    mod tests {
        use super::*;

        #[test]
        fn avx2_kernels_are_bit_identical_to_scalar() {
            if !std::arch::is_x86_feature_detected!("avx2") {
                return;
            }
            let n = 1000;
            let xt: Vec<f64> = (0..3 * n)
                .map(|i| ((i * 7919) % 1013) as f64 / 97.0)
                .collect();
            let p = Params::from_covariances(
                vec![0.5, 0.3, 0.2],
                vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0],
                [[2.0, 0.3, 0.1, 0.3, 1.0, 0.2, 0.1, 0.2, 0.5]; 3].concat(),
                3,
            )
            .unwrap();
            let cst = log_consts(&p, 3);
            let mu: Vec<[f64; 3]> = p.means.chunks(3).map(|m| [m[0], m[1], m[2]]).collect();
            let u: Vec<[[f64; 3]; 3]> = p
                .prec_chol
                .chunks(9)
                .map(|m| std::array::from_fn(|i| std::array::from_fn(|j| m[i * 3 + j])))
                .collect();
            let mut r1 = vec![0.0; n * 3];
            let mut r2 = vec![0.0; n * 3];
            let a = e_chunk::<3>(0, &mut r1, &xt, n, 3, &cst, &mu, &u);
            let b = unsafe { e_chunk_avx2::<3>(0, &mut r2, &xt, n, 3, &cst, &mu, &u) };
            assert_eq!(r1, r2);
            assert_eq!(a.sum_lpn.to_bits(), b.sum_lpn.to_bits());
            assert_eq!(a.sx, b.sx);
            let s1 = s_chunk::<3>(0, &r1, &xt, n, 3, &p.means);
            let s2 = unsafe { s_chunk_avx2::<3>(0, &r1, &xt, n, 3, &p.means) };
            assert_eq!(s1, s2);
        }

        /// Points on a 2-D or 3-D grid-like pattern, column-major, and a K-component
        /// mixture spread over them (some components far from most points).
        fn case<const D: usize>(n: usize, k: usize) -> (Vec<f64>, Params) {
            let xt: Vec<f64> = (0..D * n)
                .map(|i| ((i * 7919) % 1013) as f64 / 9700.0)
                .collect();
            let w: Vec<f64> = (0..k).map(|c| (c + 1) as f64).collect();
            let tot: f64 = w.iter().sum();
            let w = w.into_iter().map(|v| v / tot).collect();
            let means: Vec<f64> = (0..k * D).map(|i| ((i * 31) % 17) as f64 / 170.0).collect();
            let mut covs = Vec::new();
            for c in 0..k {
                let s = 1e-4 * (1.0 + c as f64);
                for a in 0..D {
                    for b in 0..D {
                        covs.push(if a == b { s } else { 0.3 * s / D as f64 });
                    }
                }
            }
            (xt, Params::from_covariances(w, means, covs, D).unwrap())
        }

        #[allow(clippy::type_complexity)]
        fn consts<const D: usize>(p: &Params) -> (Vec<f64>, Vec<[f64; D]>, Vec<[[f64; D]; D]>) {
            let mu = p
                .means
                .chunks_exact(D)
                .map(|m| std::array::from_fn(|i| m[i]))
                .collect();
            let u = p
                .prec_chol
                .chunks_exact(D * D)
                .map(|m| std::array::from_fn(|i| std::array::from_fn(|j| m[i * D + j])))
                .collect();
            (log_consts(p, D), mu, u)
        }

        fn same(a: &Moments, b: &Moments) {
            assert_eq!(a.sum_lpn.to_bits(), b.sum_lpn.to_bits());
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a.nk), bits(&b.nk));
            assert_eq!(bits(&a.sx), bits(&b.sx));
        }

        fn fused_matches<const D: usize>() {
            // whole blocks, a ragged last block, a chunk shorter than one block
            for &(n, k) in &[(1024, 8), (1021, 3), (5, 2), (1000, 1), (777, MAX_FUSED_K)] {
                let (xt, p) = case::<D>(n, k);
                let (cst, mu, u) = consts::<D>(&p);
                let mut r0 = vec![0.0; n * k];
                let m0 = e_chunk::<D>(0, &mut r0, &xt, n, k, &cst, &mu, &u);
                let mut r1 = vec![0.0; n * k];
                let m1 = e_chunk_fused::<D>(0, &mut r1, &xt, n, k, &cst, &mu, &u);
                assert_eq!(r0, r1, "D = {D}, n = {n}, k = {k}");
                same(&m0, &m1);
                let mut r2 = vec![0.0; n * k];
                let m2 = e_chunk_dispatch::<D>(0, &mut r2, &xt, n, k, &cst, &mu, &u);
                assert_eq!(r0, r2);
                same(&m0, &m2);
                if std::arch::is_x86_feature_detected!("avx512f") {
                    let mut r3 = vec![0.0; n * k];
                    let m3 =
                        unsafe { e_chunk_fused_avx512::<D>(0, &mut r3, &xt, n, k, &cst, &mu, &u) };
                    assert_eq!(r0, r3);
                    same(&m0, &m3);
                }
                // the vectorised scatter adds the same terms into the same lanes
                let s = s_chunk::<D>(0, &r0, &xt, n, k, &p.means);
                let mut want = vec![0.0; k * D * D];
                for c in 0..k {
                    let m = &p.means[c * D..(c + 1) * D];
                    let mut acc = [[[0.0; LANES]; D]; D];
                    for i in 0..n {
                        let g = r0[c * n + i];
                        let diff: [f64; D] = std::array::from_fn(|j| xt[j * n + i] - m[j]);
                        for a in 0..D {
                            let ga = g * diff[a];
                            for b in 0..=a {
                                acc[a][b][i % LANES] += ga * diff[b];
                            }
                        }
                    }
                    for a in 0..D {
                        for b in 0..=a {
                            let v = lane_sum(&acc[a][b]);
                            want[c * D * D + a * D + b] = v;
                            want[c * D * D + b * D + a] = v;
                        }
                    }
                }
                assert_eq!(s, want);
                assert_eq!(s, s_chunk_dispatch::<D>(0, &r0, &xt, n, k, &p.means));
                assert_eq!(s, unsafe { s_chunk_avx2::<D>(0, &r0, &xt, n, k, &p.means) });
            }
        }

        #[test]
        fn one_pass_e_step_is_bit_identical_to_the_multi_pass_one() {
            fused_matches::<1>();
            fused_matches::<2>();
            fused_matches::<3>();
            fused_matches::<4>();
        }
    }
}

// ---------------------------------------------------------------------------
// Initialisation.

/// Greedy k-means++ seeding (Arthur & Vassilvitskii 2007, with
/// `2 + ⌊ln K⌋` local trials per centre as in scikit-learn). Returns the
/// indices of the chosen points.
pub fn kmeans_plusplus(
    x: &[f64],
    n: usize,
    d: usize,
    k: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<usize> {
    let sq =
        |a: &[f64], b: &[f64]| -> f64 { a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum() };
    let row = |i: usize| &x[i * d..(i + 1) * d];
    let n_trials = 2 + (k as f64).ln().floor() as usize;
    let mut idx = Vec::with_capacity(k);
    let first = rng.random_range(0..n);
    idx.push(first);
    let mut closest: Vec<f64> = (0..n).map(|i| sq(row(i), row(first))).collect();
    let mut pot: f64 = closest.iter().sum();
    let mut cand_d = vec![0.0; n];
    let mut best_d = vec![0.0; n];
    for _ in 1..k {
        let mut best: Option<(usize, f64)> = None;
        // cumulative sums for inverse-CDF sampling
        let mut cum = Vec::with_capacity(n);
        let mut acc = 0.0;
        for v in &closest {
            acc += v;
            cum.push(acc);
        }
        for _ in 0..n_trials {
            let cand = if pot > 0.0 {
                let r = rng.random::<f64>() * acc;
                cum.partition_point(|&c| c < r).min(n - 1)
            } else {
                rng.random_range(0..n)
            };
            let mut p = 0.0;
            for i in 0..n {
                let v = closest[i].min(sq(row(i), row(cand)));
                cand_d[i] = v;
                p += v;
            }
            if best.is_none_or(|(_, bp)| p < bp) {
                best = Some((cand, p));
                std::mem::swap(&mut best_d, &mut cand_d);
            }
        }
        if let Some((c, p)) = best {
            idx.push(c);
            pot = p;
            std::mem::swap(&mut closest, &mut best_d);
        }
    }
    idx
}

/// Lloyd's k-means from k-means++ seeds; returns the labels.
fn kmeans_labels(x: &[f64], n: usize, d: usize, k: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
    let seeds = kmeans_plusplus(x, n, d, k, rng);
    let mut centers: Vec<f64> = seeds
        .iter()
        .flat_map(|&i| x[i * d..(i + 1) * d].iter().copied())
        .collect();
    // sklearn's tolerance: 1e-4 × mean per-feature variance, on the centre shift.
    let mut var = 0.0;
    for j in 0..d {
        let m = (0..n).map(|i| x[i * d + j]).sum::<f64>() / n as f64;
        var += (0..n).map(|i| (x[i * d + j] - m).powi(2)).sum::<f64>() / n as f64;
    }
    let tol = 1e-4 * var / d as f64;
    let mut labels = vec![0usize; n];
    for _ in 0..300 {
        for i in 0..n {
            let xi = &x[i * d..(i + 1) * d];
            let mut bl = 0;
            let mut bd = f64::INFINITY;
            for c in 0..k {
                let dist: f64 = xi
                    .iter()
                    .zip(&centers[c * d..(c + 1) * d])
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum();
                if dist < bd {
                    bd = dist;
                    bl = c;
                }
            }
            labels[i] = bl;
        }
        let mut new_c = vec![0.0; k * d];
        let mut cnt = vec![0usize; k];
        for i in 0..n {
            cnt[labels[i]] += 1;
            for j in 0..d {
                new_c[labels[i] * d + j] += x[i * d + j];
            }
        }
        let mut shift = 0.0;
        for c in 0..k {
            for j in 0..d {
                let v = if cnt[c] > 0 {
                    new_c[c * d + j] / cnt[c] as f64
                } else {
                    centers[c * d + j]
                };
                shift += (v - centers[c * d + j]).powi(2);
                centers[c * d + j] = v;
            }
        }
        if shift <= tol {
            break;
        }
    }
    labels
}

/// Validate `weights_init`, `means_init`, `precisions_init` (sklearn's checks).
fn check_inits(opts: &FitOptions, d: usize) -> Result<()> {
    let k = opts.n_components;
    if let Some(w) = &opts.weights_init {
        check::finite_matrix("weights_init", w, k, 1)?;
        if w.iter().any(|&v| !(0.0..=1.0).contains(&v)) {
            return Err(GdilError::invalid(
                "weights_init",
                "values must lie in [0, 1]",
            ));
        }
        let s: f64 = w.iter().sum();
        if (s - 1.0).abs() > 1e-8 {
            return Err(GdilError::invalid(
                "weights_init",
                format!("must sum to 1, got {s}"),
            ));
        }
    }
    if let Some(m) = &opts.means_init {
        check::finite_matrix("means_init", m, k, d)?;
    }
    if let Some(p) = &opts.precisions_init {
        check::finite_matrix("precisions_init", p, k, d * d)?;
        for pk in p.chunks_exact(d * d) {
            let sym = (0..d).all(|i| {
                (0..d).all(|j| {
                    let (a, b) = (pk[i * d + j], pk[j * d + i]);
                    (a - b).abs() <= 1e-8 + 1e-5 * b.abs()
                })
            });
            if !sym || cholesky(pk, d).is_none() {
                return Err(GdilError::invalid(
                    "precisions_init",
                    "every precision matrix must be symmetric positive definite",
                ));
            }
        }
    }
    Ok(())
}

/// Covariances from precision matrices (inverse through the Cholesky factor).
fn covariances_from_precisions(p: &[f64], d: usize) -> Result<Vec<f64>> {
    let mut out = Vec::with_capacity(p.len());
    for pk in p.chunks_exact(d * d) {
        let l = cholesky(pk, d).ok_or_else(|| {
            GdilError::invalid("precisions_init", "must be symmetric positive definite")
        })?;
        let li = invert_lower(&l, d);
        // Σ = P⁻¹ = L⁻ᵀ L⁻¹
        for i in 0..d {
            for j in 0..d {
                let mut s = 0.0;
                for q in i.max(j)..d {
                    s += li[q * d + i] * li[q * d + j];
                }
                out.push(s);
            }
        }
    }
    Ok(out)
}

/// Initial parameters, following sklearn's `_initialize_parameters`.
fn initialize<const D: usize>(
    x: &[f64],
    n: usize,
    d: usize,
    opts: &FitOptions,
    rng: &mut ChaCha8Rng,
) -> Result<Params> {
    let k = opts.n_components;
    let all_given =
        opts.weights_init.is_some() && opts.means_init.is_some() && opts.precisions_init.is_some();
    let (mut weights, mut means, mut covs) = (Vec::new(), Vec::new(), Vec::new());
    if !all_given {
        let mut resp = vec![0.0; n * k];
        match opts.init {
            Init::KMeansPlusPlus => {
                for (c, i) in kmeans_plusplus(x, n, d, k, rng).into_iter().enumerate() {
                    resp[i * k + c] = 1.0;
                }
            }
            Init::KMeans => {
                for (i, l) in kmeans_labels(x, n, d, k, rng).into_iter().enumerate() {
                    resp[i * k + l] = 1.0;
                }
            }
            Init::Random => {
                for r in resp.chunks_exact_mut(k) {
                    for v in r.iter_mut() {
                        *v = rng.random::<f64>();
                    }
                    let s: f64 = r.iter().sum();
                    for v in r.iter_mut() {
                        *v /= s;
                    }
                }
            }
            Init::RandomFromData => {
                // partial Fisher–Yates: K distinct indices
                let mut perm: Vec<usize> = (0..n).collect();
                for c in 0..k {
                    let j = rng.random_range(c..n);
                    perm.swap(c, j);
                    resp[perm[c] * k + c] = 1.0;
                }
            }
        }
        let mut nk = vec![0.0; k];
        let mut sx = vec![0.0; k * d];
        for (xi, ri) in x.chunks_exact(d).zip(resp.chunks_exact(k)) {
            for c in 0..k {
                nk[c] += ri[c];
                for j in 0..d {
                    sx[c * d + j] += ri[c] * xi[j];
                }
            }
        }
        let (nk, m, cv) = estimate_parameters::<D>(x, d, &resp, &nk, &sx, opts.reg_covar);
        weights = nk.iter().map(|v| v / n as f64).collect();
        means = m;
        covs = cv;
    }
    if let Some(w) = &opts.weights_init {
        weights = w.clone();
    }
    if let Some(m) = &opts.means_init {
        means = m.clone();
    }
    if let Some(p) = &opts.precisions_init {
        covs = covariances_from_precisions(p, d)?;
    }
    Params::from_covariances(weights, means, covs, d)
}

struct RunResult {
    params: Params,
    converged: bool,
    n_iter: usize,
    lower_bound: f64,
}

fn run_em<const D: usize>(
    x: &[f64],
    n: usize,
    d: usize,
    opts: &FitOptions,
    mut p: Params,
    intr: &dyn Interrupt,
) -> Result<RunResult> {
    let k = opts.n_components;
    let mut resp = vec![0.0; n * k];
    // column-major copy of X for the vectorised fixed-dimension passes
    let xt: Vec<f64> = if D > 0 {
        (0..d)
            .flat_map(|j| (0..n).map(move |i| x[i * d + j]))
            .collect()
    } else {
        Vec::new()
    };
    let mut lower_bound = f64::NEG_INFINITY;
    let mut converged = false;
    let mut n_iter = 0;
    for it in 1..=opts.max_iter {
        intr.check()?;
        let prev = lower_bound;
        let (m, nk, means, covs) = if D > 0 {
            let m = soa::e_step::<D>(&xt, n, &p, &mut resp);
            let (nk, means) = first_moments(&m.nk, &m.sx, d);
            let mut covs = soa::scatter::<D>(&xt, n, k, &means, &resp);
            finish_covariances(&mut covs, &nk, d, opts.reg_covar);
            (m, nk, means, covs)
        } else {
            let m = e_step::<D>(x, d, &p, &mut resp);
            let (nk, means, covs) =
                estimate_parameters::<D>(x, d, &resp, &m.nk, &m.sx, opts.reg_covar);
            (m, nk, means, covs)
        };
        let total: f64 = nk.iter().sum();
        let weights: Vec<f64> = nk.iter().map(|v| v / total).collect();
        p = Params::from_covariances(weights, means, covs, d)?;
        lower_bound = m.sum_lpn / n as f64;
        if !lower_bound.is_finite() {
            return Err(GdilError::Numerical(
                "EM produced a non-finite log-likelihood; scale the input data".into(),
            ));
        }
        n_iter = it;
        if (lower_bound - prev).abs() < opts.tol {
            converged = true;
            break;
        }
    }
    Ok(RunResult {
        params: p,
        converged,
        n_iter,
        lower_bound,
    })
}

fn fit_impl<const D: usize>(
    x: &[f64],
    n: usize,
    d: usize,
    opts: &FitOptions,
    intr: &dyn Interrupt,
) -> Result<FitResult> {
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let mut best: Option<RunResult> = None;
    let mut keep = |r: RunResult| {
        let better = match &best {
            None => true,
            Some(b) => r.lower_bound > b.lower_bound || b.lower_bound == f64::NEG_INFINITY,
        };
        if better {
            best = Some(r);
        }
    };
    if opts.n_init > 1 && !parallel(n) && rayon::current_num_threads() > 1 {
        // Restarts side by side: the generator is used by the initialisations
        // only, so they are drawn first, in order; the EM runs (whose passes
        // stay on their thread below PAR_MIN_POINTS) are then independent, and
        // their results are taken in order, so the fit and the error reported
        // (the first in the serial order) are the serial ones.
        let mut starts = Vec::with_capacity(opts.n_init);
        let mut init_err = None;
        for _ in 0..opts.n_init {
            intr.check()?;
            match initialize::<D>(x, n, d, opts, &mut rng) {
                Ok(p0) => starts.push(p0),
                Err(e) => {
                    init_err = Some(e);
                    break;
                }
            }
        }
        let runs: Vec<Result<RunResult>> = starts
            .into_par_iter()
            .map(|p0| run_em::<D>(x, n, d, opts, p0, intr))
            .collect();
        for r in runs {
            keep(r?);
        }
        if let Some(e) = init_err {
            return Err(e);
        }
    } else {
        for _ in 0..opts.n_init {
            intr.check()?;
            let p0 = initialize::<D>(x, n, d, opts, &mut rng)?;
            keep(run_em::<D>(x, n, d, opts, p0, intr)?);
        }
    }
    let b = best.ok_or_else(|| GdilError::invalid("n_init", "must be at least 1"))?;
    Ok(FitResult {
        model: b.params.into_gmm(d),
        converged: b.converged,
        n_iter: b.n_iter,
        lower_bound: b.lower_bound,
    })
}

/// Fit a full-covariance GMM to the rows of `x` (n × d, row-major) by EM.
///
/// Errors: shape/finiteness of `x`, `n < n_components` or `n < 2` (sklearn's
/// minimum), invalid options or initial parameters (`InvalidInput`), a
/// covariance that is not positive definite even after `reg_covar`
/// (`Numerical`), or [`GdilError::Interrupted`] from `intr` (checked every
/// iteration).
pub fn fit(
    x: &[f64],
    n: usize,
    d: usize,
    opts: &FitOptions,
    intr: &dyn Interrupt,
) -> Result<FitResult> {
    if d == 0 {
        return Err(GdilError::invalid(
            "X",
            "needs at least one feature (d ≥ 1)",
        ));
    }
    check::finite_matrix("X", x, n, d)?;
    if opts.n_components == 0 {
        return Err(GdilError::invalid("n_components", "must be at least 1"));
    }
    check::min_rows("X", n, 2)?;
    if n < opts.n_components {
        return Err(GdilError::invalid(
            "X",
            format!(
                "needs n_samples >= n_components, got n_samples = {n}, n_components = {}",
                opts.n_components
            ),
        ));
    }
    if opts.tol.is_nan() || opts.tol < 0.0 {
        return Err(GdilError::invalid("tol", "must be a non-negative number"));
    }
    if opts.reg_covar.is_nan() || opts.reg_covar < 0.0 || !opts.reg_covar.is_finite() {
        return Err(GdilError::invalid(
            "reg_covar",
            "must be a finite non-negative number",
        ));
    }
    if opts.n_init == 0 {
        return Err(GdilError::invalid("n_init", "must be at least 1"));
    }
    check_inits(opts, d)?;
    match d {
        1 => fit_impl::<1>(x, n, d, opts, intr),
        2 => fit_impl::<2>(x, n, d, opts, intr),
        3 => fit_impl::<3>(x, n, d, opts, intr),
        4 => fit_impl::<4>(x, n, d, opts, intr),
        _ => fit_impl::<0>(x, n, d, opts, intr),
    }
}

// ---------------------------------------------------------------------------
// Evaluation of a fitted mixture.

impl Gmm {
    /// Build a mixture after checking shapes, finiteness, weights (≥ 0, sum 1 within
    /// 1e-6) and positive definiteness of every covariance.
    pub fn new(
        weights: Vec<f64>,
        means: Vec<f64>,
        covariances: Vec<f64>,
        dim: usize,
    ) -> Result<Gmm> {
        let k = weights.len();
        if k == 0 {
            return Err(GdilError::invalid(
                "weights",
                "needs at least one component",
            ));
        }
        if dim == 0 {
            return Err(GdilError::invalid("means", "needs at least one dimension"));
        }
        check::finite_matrix("weights", &weights, k, 1)?;
        check::finite_matrix("means", &means, k, dim)?;
        check::finite_matrix("covariances", &covariances, k, dim * dim)?;
        if weights.iter().any(|&w| w < 0.0) {
            return Err(GdilError::invalid("weights", "must be non-negative"));
        }
        let s: f64 = weights.iter().sum();
        if (s - 1.0).abs() > 1e-6 {
            return Err(GdilError::invalid(
                "weights",
                format!("must sum to 1, got {s}"),
            ));
        }
        let g = Gmm {
            dim,
            weights,
            means,
            covariances,
        };
        g.params()?;
        Ok(g)
    }

    /// Number of components K.
    pub fn n_components(&self) -> usize {
        self.weights.len()
    }

    fn params(&self) -> Result<Params> {
        let d = self.dim;
        for c in self.covariances.chunks_exact(d * d) {
            for i in 0..d {
                for j in 0..i {
                    let (a, b) = (c[i * d + j], c[j * d + i]);
                    if (a - b).abs() > 1e-8 * (1.0 + a.abs().max(b.abs())) {
                        return Err(GdilError::invalid(
                            "covariances",
                            "every covariance must be symmetric",
                        ));
                    }
                }
            }
        }
        Params::from_covariances(
            self.weights.clone(),
            self.means.clone(),
            self.covariances.clone(),
            d,
        )
        .map_err(|_| {
            GdilError::invalid("covariances", "every covariance must be positive definite")
        })
    }

    /// Upper-triangular `U_k = L_k⁻ᵀ` with `Σ_k⁻¹ = U_k U_kᵀ` (K × d × d),
    /// scikit-learn's `precisions_cholesky_`.
    pub fn precisions_cholesky(&self) -> Result<Vec<f64>> {
        Ok(self.params()?.prec_chol)
    }

    /// `ln π_k + ln N(x_n | μ_k, Σ_k)` for all points (n × K).
    pub fn weighted_log_prob(&self, x: &[f64], n: usize) -> Result<Vec<f64>> {
        let d = self.dim;
        check::finite_matrix("X", x, n, d)?;
        let p = self.params()?;
        let k = self.n_components();
        let cst = log_consts(&p, d);
        let mut out = vec![0.0; n * k];
        x.par_chunks(CHUNK * d)
            .zip(out.par_chunks_mut(CHUNK * k))
            .for_each(|(xc, oc)| {
                let mut diff = vec![0.0; d];
                for (xi, oi) in xc.chunks_exact(d).zip(oc.chunks_exact_mut(k)) {
                    match d {
                        2 => weighted_log_prob::<2>(xi, d, &cst, &p, &mut diff, oi),
                        3 => weighted_log_prob::<3>(xi, d, &cst, &p, &mut diff, oi),
                        _ => weighted_log_prob::<0>(xi, d, &cst, &p, &mut diff, oi),
                    }
                }
            });
        check::finite_output("weighted_log_prob", &out)?;
        Ok(out)
    }

    /// Log-density `ln p(x_n)` of every point (Eq. 2 in log space), length n.
    pub fn score_samples(&self, x: &[f64], n: usize) -> Result<Vec<f64>> {
        let k = self.n_components();
        let w = self.weighted_log_prob(x, n)?;
        let s: Vec<f64> = w.chunks_exact(k).map(logsumexp).collect();
        check::finite_output("score_samples", &s)?;
        Ok(s)
    }

    /// Mean log-likelihood per point.
    pub fn score(&self, x: &[f64], n: usize) -> Result<f64> {
        check::min_rows("X", n, 1)?;
        let s = self.score_samples(x, n)?;
        Ok(s.iter().sum::<f64>() / n as f64)
    }

    /// Responsibilities γ(n, k) (Eq. 7), n × K, rows summing to 1.
    pub fn predict_proba(&self, x: &[f64], n: usize) -> Result<Vec<f64>> {
        let k = self.n_components();
        let mut w = self.weighted_log_prob(x, n)?;
        for r in w.chunks_exact_mut(k) {
            let l = logsumexp(r);
            for v in r.iter_mut() {
                *v = (*v - l).exp();
            }
        }
        check::finite_output("predict_proba", &w)?;
        Ok(w)
    }

    /// Most responsible component of every point.
    pub fn predict(&self, x: &[f64], n: usize) -> Result<Vec<usize>> {
        let k = self.n_components();
        let w = self.weighted_log_prob(x, n)?;
        Ok(w.chunks_exact(k)
            .map(|r| {
                let mut b = 0;
                for (c, v) in r.iter().enumerate() {
                    if *v > r[b] {
                        b = c;
                    }
                }
                b
            })
            .collect())
    }

    /// Number of free parameters: `K·d(d+1)/2 + K·d + K − 1`.
    pub fn n_parameters(&self) -> usize {
        let (k, d) = (self.n_components(), self.dim);
        k * d * (d + 1) / 2 + k * d + k - 1
    }

    /// Bayesian information criterion `−2·n·score + p·ln n`.
    pub fn bic(&self, x: &[f64], n: usize) -> Result<f64> {
        Ok(-2.0 * self.score(x, n)? * n as f64 + self.n_parameters() as f64 * (n as f64).ln())
    }

    /// Akaike information criterion `−2·n·score + 2p`.
    pub fn aic(&self, x: &[f64], n: usize) -> Result<f64> {
        Ok(-2.0 * self.score(x, n)? * n as f64 + 2.0 * self.n_parameters() as f64)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::interrupt::Never;

    fn blobs(n: usize, d: usize, seed: u64) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut x = Vec::with_capacity(n * d);
        for i in 0..n {
            let c = (i % 3) as f64 * 5.0;
            for _ in 0..d {
                // sum of uniforms ≈ normal
                let z: f64 = (0..6).map(|_| rng.random::<f64>()).sum::<f64>() - 3.0;
                x.push(c + z);
            }
        }
        x
    }

    #[test]
    fn single_component_is_sample_statistics() {
        let x = blobs(300, 3, 1);
        let o = FitOptions::new(1);
        let r = fit(&x, 300, 3, &o, &Never).unwrap();
        for j in 0..3 {
            let m: f64 = (0..300).map(|i| x[i * 3 + j]).sum::<f64>() / 300.0;
            assert!((r.model.means[j] - m).abs() < 1e-12);
        }
        let m0 = r.model.means[0];
        let v: f64 = (0..300).map(|i| (x[i * 3] - m0).powi(2)).sum::<f64>() / 300.0;
        assert!((r.model.covariances[0] - v - 1e-6).abs() < 1e-10);
        assert!((r.model.weights[0] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn fit_is_deterministic_and_separates_blobs() {
        let x = blobs(900, 2, 7);
        let mut o = FitOptions::new(3);
        o.seed = 42;
        o.n_init = 2;
        let a = fit(&x, 900, 2, &o, &Never).unwrap();
        let b = fit(&x, 900, 2, &o, &Never).unwrap();
        assert_eq!(a, b);
        let mut w = a.model.weights.clone();
        w.sort_by(f64::total_cmp);
        for v in w {
            assert!((v - 1.0 / 3.0).abs() < 0.05);
        }
        assert!(a.converged);
        let s = a.model.score(&x, 900).unwrap();
        assert!(s.is_finite());
        let p = a.model.predict_proba(&x, 900).unwrap();
        for r in p.chunks(3) {
            assert!((r.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn degenerate_data_stays_finite() {
        // all points equal
        let x = vec![1.5; 20 * 3];
        let r = fit(&x, 20, 3, &FitOptions::new(3), &Never).unwrap();
        assert!(r.model.covariances.iter().all(|v| v.is_finite()));
        assert!(r.lower_bound.is_finite());
        // collinear
        let x: Vec<f64> = (0..50).flat_map(|i| [i as f64, 2.0 * i as f64]).collect();
        let r = fit(&x, 50, 2, &FitOptions::new(2), &Never).unwrap();
        assert!(r.model.means.iter().all(|v| v.is_finite()));
        // fewer distinct points than components
        let x: Vec<f64> = (0..30).flat_map(|i| [(i % 2) as f64, 0.0]).collect();
        let r = fit(&x, 30, 2, &FitOptions::new(4), &Never).unwrap();
        assert!(r.model.weights.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn bad_input() {
        let x = blobs(10, 2, 3);
        assert!(matches!(
            fit(&x, 10, 2, &FitOptions::new(11), &Never),
            Err(GdilError::InvalidInput { .. })
        ));
        let mut y = x.clone();
        y[3] = f64::NAN;
        assert!(matches!(
            fit(&y, 10, 2, &FitOptions::new(2), &Never),
            Err(GdilError::NonFinite { .. })
        ));
        assert!(matches!(
            fit(&x, 9, 2, &FitOptions::new(2), &Never),
            Err(GdilError::Shape { .. })
        ));
        let stop = || true;
        assert!(matches!(
            fit(&x, 10, 2, &FitOptions::new(2), &stop),
            Err(GdilError::Interrupted)
        ));
    }

    #[test]
    fn thread_count_does_not_change_result() {
        // above PAR_MIN_POINTS: with two threads the passes run on the pool
        let n = PAR_MIN_POINTS + 1500;
        let x = blobs(n, 3, 11);
        let mut o = FitOptions::new(4);
        o.tol = 0.0;
        o.max_iter = 20;
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let two = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let a = one.install(|| fit(&x, n, 3, &o, &Never).unwrap());
        let b = two.install(|| fit(&x, n, 3, &o, &Never).unwrap());
        assert_eq!(a, b);
    }

    #[test]
    fn parallel_restarts_give_the_serial_fit() {
        // below PAR_MIN_POINTS with two threads the n_init restarts run side by side
        let n = 2300;
        let x = blobs(n, 2, 7);
        let mut o = FitOptions::new(5);
        o.n_init = 3;
        o.tol = 1e-4;
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let two = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let a = one.install(|| fit(&x, n, 2, &o, &Never).unwrap());
        let b = two.install(|| fit(&x, n, 2, &o, &Never).unwrap());
        assert_eq!(a, b);
        // an error is the serial one too (a restart that cannot start: n = K, all one point)
        let same = vec![1.0; 2 * 6];
        let mut o = FitOptions::new(6);
        o.n_init = 3;
        o.reg_covar = 0.0;
        let ea = one.install(|| fit(&same, 6, 2, &o, &Never)).unwrap_err();
        let eb = two.install(|| fit(&same, 6, 2, &o, &Never)).unwrap_err();
        assert_eq!(ea.to_string(), eb.to_string());
    }

    #[test]
    fn fast_exp_matches_std() {
        let mut worst = 0u64;
        let mut x = 0.0f64;
        while x > -745.0 {
            let (a, b) = (exp_neg(x), x.exp());
            worst = worst.max((a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs());
            x -= 0.000_731;
        }
        assert!(worst <= 2, "worst ulp error {worst}");
        assert_eq!(exp_neg(f64::NEG_INFINITY), 0.0);
        let mut p = LogProduct::new();
        let mut want = 0.0;
        for i in 0..5000 {
            let s = 1.0 + (i % 7) as f64 * 0.37;
            p.push(s);
            want += s.ln();
        }
        assert!((p.ln() - want).abs() < 1e-9);
    }

    #[test]
    fn high_dimension_generic_path() {
        let x = blobs(400, 6, 5);
        let r = fit(&x, 400, 6, &FitOptions::new(3), &Never).unwrap();
        assert!(r.lower_bound.is_finite());
        let g = Gmm::new(
            r.model.weights.clone(),
            r.model.means.clone(),
            r.model.covariances.clone(),
            6,
        )
        .unwrap();
        assert!(g.score(&x, 400).unwrap().is_finite());
    }
}
