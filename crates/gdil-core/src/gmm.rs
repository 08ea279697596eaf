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
//! [`CHUNK`] points with rayon; every chunk yields its own partial sums and the
//! partials are added in chunk order, so the result is bit-identical for any
//! number of threads.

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
            let mut sum_lpn = 0.0;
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
                    *r = (*r - mx).exp();
                    s += *r;
                }
                sum_lpn += mx + s.ln();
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
                sum_lpn,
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
    let mut lower_bound = f64::NEG_INFINITY;
    let mut converged = false;
    let mut n_iter = 0;
    for it in 1..=opts.max_iter {
        intr.check()?;
        let prev = lower_bound;
        let m = e_step::<D>(x, d, &p, &mut resp);
        let (nk, means, covs) = estimate_parameters::<D>(x, d, &resp, &m.nk, &m.sx, opts.reg_covar);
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
    for _ in 0..opts.n_init {
        intr.check()?;
        let p0 = initialize::<D>(x, n, d, opts, &mut rng)?;
        let r = run_em::<D>(x, n, d, opts, p0, intr)?;
        let better = match &best {
            None => true,
            Some(b) => r.lower_bound > b.lower_bound || b.lower_bound == f64::NEG_INFINITY,
        };
        if better {
            best = Some(r);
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
        let n = 5000;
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
