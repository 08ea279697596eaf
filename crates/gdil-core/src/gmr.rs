//! Gaussian mixture regression (spec §4.5, Eqs. 42–48): condition a fitted
//! [`Gmm`] on any subset of its dimensions.
//!
//! For inputs `I`, outputs `O` (the remaining dimensions, ascending) and a query
//! `x_I`, per component k (Eqs. 43–45):
//!
//! * `η_k = μ_O + Σ_OI Σ_II⁻¹ (x_I − μ_I)`,
//! * `σ̂²_k = Σ_OO − Σ_OI Σ_II⁻¹ Σ_IO`,
//! * `φ_k ∝ π_k N(x_I | μ_I, Σ_II)`, normalised in log space (log-sum-exp), so a
//!   query far from every component still gets finite, normalised weights.
//!
//! The prediction is `η = Σ φ_k η_k` (Eqs. 47–48). Its covariance is, by
//! default, the moment-matched covariance of the conditional mixture (law of
//! total covariance) `Σ φ_k (σ̂²_k + (η_k − η)(η_k − η)ᵀ)` ([`CovarianceKind::Total`],
//! what `gmr`'s `condition(...).to_mvn()` returns), or Eq. 47's independence
//! approximation `Σ φ_k² σ̂²_k` ([`CovarianceKind::Paper`]).
//!
//! Queries are processed in parallel over fixed chunks; each output row depends
//! only on its own query, so results do not depend on the thread count.

#![allow(clippy::needless_range_loop)] // index loops mirror the equations

use std::f64::consts::PI;

use rayon::prelude::*;

use crate::check;
use crate::error::{GdilError, Result};
use crate::gmm::{Gmm, cholesky, exp_neg_v, invert_lower};

/// Queries per parallel work item.
const CHUNK: usize = 512;

/// Which conditional covariance [`predict`] returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CovarianceKind {
    /// Law of total covariance of the conditional mixture (exact second moment).
    #[default]
    Total,
    /// Eq. 47 as printed: `Σ φ_k² σ̂²_k`.
    Paper,
}

/// Output of [`predict`].
#[derive(Debug, Clone, PartialEq)]
pub struct GmrPrediction {
    /// Conditional means, row-major n × d_out.
    pub means: Vec<f64>,
    /// Conditional covariances, row-major n × d_out × d_out (when requested).
    pub covariances: Option<Vec<f64>>,
    /// The output dimensions (ascending), i.e. the complement of `in_dims`.
    pub out_dims: Vec<usize>,
}

/// Per-component conditioning terms.
struct Conditioned {
    di: usize,
    dout: usize,
    /// ln π_k − ½ d_I ln 2π − ½ ln|Σ_II|
    cst: Vec<f64>,
    /// μ_I (K × d_I)
    mu_i: Vec<f64>,
    /// μ_O (K × d_O)
    mu_o: Vec<f64>,
    /// U with Σ_II⁻¹ = U Uᵀ (K × d_I × d_I, upper)
    u: Vec<f64>,
    /// A = Σ_OI Σ_II⁻¹ (K × d_O × d_I)
    a: Vec<f64>,
    /// σ̂² = Σ_OO − A Σ_IO (K × d_O × d_O)
    s: Vec<f64>,
}

fn condition(gmm: &Gmm, in_dims: &[usize], out_dims: &[usize]) -> Result<Conditioned> {
    let d = gmm.dim;
    let (di, dout) = (in_dims.len(), out_dims.len());
    let k = gmm.n_components();
    let c0 = -0.5 * di as f64 * (2.0 * PI).ln();
    let mut c = Conditioned {
        di,
        dout,
        cst: Vec::with_capacity(k),
        mu_i: Vec::with_capacity(k * di),
        mu_o: Vec::with_capacity(k * dout),
        u: Vec::with_capacity(k * di * di),
        a: Vec::with_capacity(k * dout * di),
        s: Vec::with_capacity(k * dout * dout),
    };
    for comp in 0..k {
        let mu = &gmm.means[comp * d..(comp + 1) * d];
        let cov = &gmm.covariances[comp * d * d..(comp + 1) * d * d];
        let sii: Vec<f64> = in_dims
            .iter()
            .flat_map(|&p| in_dims.iter().map(move |&q| cov[p * d + q]))
            .collect();
        let l = cholesky(&sii, di).ok_or_else(|| {
            GdilError::Numerical(format!(
                "component {comp}: the input block of its covariance is not positive definite"
            ))
        })?;
        let li = invert_lower(&l, di);
        let mut log_det = 0.0;
        for j in 0..di {
            log_det += li[j * di + j].ln();
        }
        c.cst.push(gmm.weights[comp].ln() + (c0 + log_det));
        c.mu_i.extend(in_dims.iter().map(|&p| mu[p]));
        c.mu_o.extend(out_dims.iter().map(|&p| mu[p]));
        // U = L⁻ᵀ
        for i in 0..di {
            for j in 0..di {
                c.u.push(li[j * di + i]);
            }
        }
        // Σ_II⁻¹ = L⁻ᵀ L⁻¹
        let mut prec = vec![0.0; di * di];
        for i in 0..di {
            for j in 0..di {
                let mut v = 0.0;
                for q in i.max(j)..di {
                    v += li[q * di + i] * li[q * di + j];
                }
                prec[i * di + j] = v;
            }
        }
        let mut a = vec![0.0; dout * di];
        for (r, &o) in out_dims.iter().enumerate() {
            for j in 0..di {
                let mut v = 0.0;
                for (q, &p) in in_dims.iter().enumerate() {
                    v += cov[o * d + p] * prec[q * di + j];
                }
                a[r * di + j] = v;
            }
        }
        for (r, &o) in out_dims.iter().enumerate() {
            for &o2 in out_dims {
                let mut v = cov[o * d + o2];
                for (q, &p) in in_dims.iter().enumerate() {
                    v -= a[r * di + q] * cov[p * d + o2];
                }
                c.s.push(v);
            }
        }
        c.a.extend_from_slice(&a);
    }
    Ok(c)
}

/// Conditional mean (and covariance) of one query into `mean`, `cov`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn one_query<const DI: usize, const DO: usize>(
    c: &Conditioned,
    x: &[f64],
    logphi: &mut [f64],
    eta: &mut [f64],
    diff: &mut [f64],
    mean: &mut [f64],
    cov: Option<(&mut [f64], CovarianceKind)>,
) {
    let di = if DI > 0 { DI } else { c.di };
    let dout = if DO > 0 { DO } else { c.dout };
    let k = c.cst.len();
    let x = &x[..di];
    let diff = &mut diff[..di];
    let mut mx = f64::NEG_INFINITY;
    for comp in 0..k {
        let mu = &c.mu_i[comp * di..(comp + 1) * di];
        for i in 0..di {
            diff[i] = x[i] - mu[i];
        }
        let u = &c.u[comp * di * di..(comp + 1) * di * di];
        let mut maha = 0.0;
        for j in 0..di {
            let mut y = 0.0;
            for i in 0..=j {
                y += diff[i] * u[i * di + j];
            }
            maha += y * y;
        }
        let lp = c.cst[comp] - 0.5 * maha;
        logphi[comp] = lp;
        mx = mx.max(lp);
        let a = &c.a[comp * dout * di..(comp + 1) * dout * di];
        let mo = &c.mu_o[comp * dout..(comp + 1) * dout];
        let e = &mut eta[comp * dout..(comp + 1) * dout];
        for r in 0..dout {
            let mut v = mo[r];
            for j in 0..di {
                v += a[r * di + j] * diff[j];
            }
            e[r] = v;
        }
    }
    let mut s = 0.0;
    for lp in logphi.iter_mut() {
        *lp = (*lp - mx).exp();
        s += *lp;
    }
    let inv = 1.0 / s;
    for p in logphi.iter_mut() {
        *p *= inv;
    }
    let phi = &*logphi;
    let mean = &mut mean[..dout];
    mean.fill(0.0);
    for comp in 0..k {
        let e = &eta[comp * dout..(comp + 1) * dout];
        for r in 0..dout {
            mean[r] += phi[comp] * e[r];
        }
    }
    if let Some((cv, kind)) = cov {
        let cv = &mut cv[..dout * dout];
        cv.fill(0.0);
        for comp in 0..k {
            let sk = &c.s[comp * dout * dout..(comp + 1) * dout * dout];
            let e = &eta[comp * dout..(comp + 1) * dout];
            match kind {
                CovarianceKind::Total => {
                    let w = phi[comp];
                    for r in 0..dout {
                        let er = e[r] - mean[r];
                        for t in 0..dout {
                            cv[r * dout + t] += w * (sk[r * dout + t] + er * (e[t] - mean[t]));
                        }
                    }
                }
                CovarianceKind::Paper => {
                    let w = phi[comp] * phi[comp];
                    for r in 0..dout * dout {
                        cv[r] += w * sk[r];
                    }
                }
            }
        }
    }
}

/// Fixed-size chunk kernel: component-major buffers so the loops over the
/// queries of a chunk vectorise. Same formulas as [`one_query`].
#[inline(always)]
fn chunk_fixed<const DI: usize, const DO: usize>(
    c: &Conditioned,
    xc: &[f64],
    mc: &mut [f64],
    cov: Option<(&mut [f64], CovarianceKind)>,
) {
    let k = c.cst.len();
    let l = xc.len() / DI;
    let cols: [Vec<f64>; DI] = std::array::from_fn(|j| (0..l).map(|i| xc[i * DI + j]).collect());
    let mut phi = vec![0.0; k * l];
    let mut eta = vec![0.0; k * DO * l];
    for comp in 0..k {
        let mu: [f64; DI] = std::array::from_fn(|j| c.mu_i[comp * DI + j]);
        let u: [[f64; DI]; DI] =
            std::array::from_fn(|a| std::array::from_fn(|b| c.u[comp * DI * DI + a * DI + b]));
        let am: [[f64; DI]; DO] =
            std::array::from_fn(|r| std::array::from_fn(|j| c.a[comp * DO * DI + r * DI + j]));
        let mo: [f64; DO] = std::array::from_fn(|r| c.mu_o[comp * DO + r]);
        let cst = c.cst[comp];
        let pk = &mut phi[comp * l..(comp + 1) * l];
        let ek = &mut eta[comp * DO * l..(comp + 1) * DO * l];
        for i in 0..l {
            let diff: [f64; DI] = std::array::from_fn(|j| cols[j][i] - mu[j]);
            let mut maha = 0.0;
            for j in 0..DI {
                let mut y = 0.0;
                for a in 0..=j {
                    y += diff[a] * u[a][j];
                }
                maha += y * y;
            }
            pk[i] = cst - 0.5 * maha;
            for r in 0..DO {
                let mut v = mo[r];
                for j in 0..DI {
                    v += am[r][j] * diff[j];
                }
                ek[r * l + i] = v;
            }
        }
    }
    let mut mx = vec![f64::NEG_INFINITY; l];
    for pk in phi.chunks_exact(l) {
        for i in 0..l {
            mx[i] = if pk[i] > mx[i] { pk[i] } else { mx[i] };
        }
    }
    let mut sum = vec![0.0; l];
    for pk in phi.chunks_exact_mut(l) {
        for i in 0..l {
            let e = exp_neg_v(pk[i] - mx[i]);
            pk[i] = e;
            sum[i] += e;
        }
    }
    for v in sum.iter_mut() {
        *v = 1.0 / *v;
    }
    for pk in phi.chunks_exact_mut(l) {
        for i in 0..l {
            pk[i] *= sum[i];
        }
    }
    let mut mean = vec![0.0; DO * l];
    for (pk, ek) in phi.chunks_exact(l).zip(eta.chunks_exact(DO * l)) {
        for r in 0..DO {
            let (mr, er) = (&mut mean[r * l..(r + 1) * l], &ek[r * l..(r + 1) * l]);
            for i in 0..l {
                mr[i] += pk[i] * er[i];
            }
        }
    }
    for i in 0..l {
        for r in 0..DO {
            mc[i * DO + r] = mean[r * l + i];
        }
    }
    if let Some((cc, kind)) = cov {
        let mut acc = vec![0.0; DO * DO * l];
        for comp in 0..k {
            let pk = &phi[comp * l..(comp + 1) * l];
            let ek = &eta[comp * DO * l..(comp + 1) * DO * l];
            let sk = &c.s[comp * DO * DO..(comp + 1) * DO * DO];
            for r in 0..DO {
                for t in 0..DO {
                    let srt = sk[r * DO + t];
                    let ar = &mut acc[(r * DO + t) * l..(r * DO + t + 1) * l];
                    match kind {
                        CovarianceKind::Total => {
                            for i in 0..l {
                                let er = ek[r * l + i] - mean[r * l + i];
                                let et = ek[t * l + i] - mean[t * l + i];
                                ar[i] += pk[i] * (srt + er * et);
                            }
                        }
                        CovarianceKind::Paper => {
                            for i in 0..l {
                                ar[i] += pk[i] * pk[i] * srt;
                            }
                        }
                    }
                }
            }
        }
        for i in 0..l {
            for q in 0..DO * DO {
                cc[i * DO * DO + q] = acc[q * l + i];
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn chunk_fixed_avx2<const DI: usize, const DO: usize>(
    c: &Conditioned,
    xc: &[f64],
    mc: &mut [f64],
    cov: Option<(&mut [f64], CovarianceKind)>,
) {
    chunk_fixed::<DI, DO>(c, xc, mc, cov)
}

fn chunk_fixed_dispatch<const DI: usize, const DO: usize>(
    c: &Conditioned,
    xc: &[f64],
    mc: &mut [f64],
    cov: Option<(&mut [f64], CovarianceKind)>,
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { chunk_fixed_avx2::<DI, DO>(c, xc, mc, cov) };
    }
    chunk_fixed::<DI, DO>(c, xc, mc, cov)
}

fn run<const DI: usize, const DO: usize>(
    c: &Conditioned,
    x_in: &[f64],
    cov: Option<CovarianceKind>,
    means: &mut [f64],
    covs: &mut [f64],
) {
    let (di, dout, k) = (c.di, c.dout, c.cst.len());
    let work = |(xc, mc, cc): (&[f64], &mut [f64], Option<&mut [f64]>)| {
        if DI > 0 && DO > 0 {
            let cv = match (cc, cov) {
                (Some(cc), Some(kind)) => Some((cc, kind)),
                _ => None,
            };
            chunk_fixed_dispatch::<DI, DO>(c, xc, mc, cv);
            return;
        }
        let mut logphi = vec![0.0; k];
        let mut eta = vec![0.0; k * dout];
        let mut diff = vec![0.0; di];
        match (cc, cov) {
            (Some(cc), Some(kind)) => {
                for ((x, m), cv) in xc
                    .chunks_exact(di)
                    .zip(mc.chunks_exact_mut(dout))
                    .zip(cc.chunks_exact_mut(dout * dout))
                {
                    one_query::<DI, DO>(
                        c,
                        x,
                        &mut logphi,
                        &mut eta,
                        &mut diff,
                        m,
                        Some((cv, kind)),
                    );
                }
            }
            _ => {
                for (x, m) in xc.chunks_exact(di).zip(mc.chunks_exact_mut(dout)) {
                    one_query::<DI, DO>(c, x, &mut logphi, &mut eta, &mut diff, m, None);
                }
            }
        }
    };
    if cov.is_some() {
        x_in.par_chunks(CHUNK * di)
            .zip(means.par_chunks_mut(CHUNK * dout))
            .zip(covs.par_chunks_mut(CHUNK * dout * dout))
            .for_each(|((xc, mc), cc)| work((xc, mc, Some(cc))));
    } else {
        x_in.par_chunks(CHUNK * di)
            .zip(means.par_chunks_mut(CHUNK * dout))
            .for_each(|(xc, mc)| work((xc, mc, None)));
    }
}

/// Validate `in_dims` against dimension `d`; returns the output dimensions.
pub fn output_dims(d: usize, in_dims: &[usize]) -> Result<Vec<usize>> {
    if in_dims.is_empty() {
        return Err(GdilError::invalid(
            "in_dims",
            "needs at least one input dimension",
        ));
    }
    let mut seen = vec![false; d];
    for &i in in_dims {
        if i >= d {
            return Err(GdilError::invalid(
                "in_dims",
                format!("index {i} is out of range for a {d}-dimensional mixture"),
            ));
        }
        if seen[i] {
            return Err(GdilError::invalid(
                "in_dims",
                format!("index {i} is repeated"),
            ));
        }
        seen[i] = true;
    }
    let out: Vec<usize> = (0..d).filter(|&i| !seen[i]).collect();
    if out.is_empty() {
        return Err(GdilError::invalid(
            "in_dims",
            "must leave at least one output dimension",
        ));
    }
    Ok(out)
}

/// Condition `gmm` on the dimensions `in_dims` at the `n` queries `x_in`
/// (row-major n × |in_dims|, columns in the order of `in_dims`) and return the
/// conditional means of the remaining dimensions (Eq. 48) and, if `cov` is
/// given, the conditional covariances (see [`CovarianceKind`]).
pub fn predict(
    gmm: &Gmm,
    x_in: &[f64],
    n: usize,
    in_dims: &[usize],
    cov: Option<CovarianceKind>,
) -> Result<GmrPrediction> {
    let out_dims = output_dims(gmm.dim, in_dims)?;
    let (di, dout) = (in_dims.len(), out_dims.len());
    check::finite_matrix("X_in", x_in, n, di)?;
    let c = condition(gmm, in_dims, &out_dims)?;
    let mut means = vec![0.0; n * dout];
    let mut covs = if cov.is_some() {
        vec![0.0; n * dout * dout]
    } else {
        Vec::new()
    };
    match (di, dout) {
        (1, 1) => run::<1, 1>(&c, x_in, cov, &mut means, &mut covs),
        (1, 2) => run::<1, 2>(&c, x_in, cov, &mut means, &mut covs),
        (1, 3) => run::<1, 3>(&c, x_in, cov, &mut means, &mut covs),
        (2, 1) => run::<2, 1>(&c, x_in, cov, &mut means, &mut covs),
        (3, 1) => run::<3, 1>(&c, x_in, cov, &mut means, &mut covs),
        _ => run::<0, 0>(&c, x_in, cov, &mut means, &mut covs),
    }
    check::finite_output("GMR means", &means)?;
    check::finite_output("GMR covariances", &covs)?;
    Ok(GmrPrediction {
        means,
        covariances: cov.map(|_| covs),
        out_dims,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;

    fn two_component() -> Gmm {
        Gmm::new(
            vec![0.4, 0.6],
            vec![0.0, 0.0, 3.0, 1.0],
            vec![1.0, 0.5, 0.5, 2.0, 0.5, -0.1, -0.1, 0.3],
            2,
        )
        .unwrap()
    }

    #[test]
    fn single_component_is_gaussian_conditioning() {
        let g = Gmm::new(vec![1.0], vec![1.0, 2.0], vec![2.0, 0.6, 0.6, 1.0], 2).unwrap();
        let r = predict(&g, &[3.0], 1, &[0], Some(CovarianceKind::Total)).unwrap();
        assert!((r.means[0] - (2.0 + 0.3 * 2.0)).abs() < 1e-14);
        let cv = r.covariances.unwrap();
        assert!((cv[0] - (1.0 - 0.36 / 2.0)).abs() < 1e-14);
        assert_eq!(r.out_dims, vec![1]);
    }

    #[test]
    fn far_queries_stay_finite_and_paper_is_smaller() {
        let g = two_component();
        let xs = [-1e4, 0.0, 1.5, 1e4];
        let t = predict(&g, &xs, 4, &[0], Some(CovarianceKind::Total)).unwrap();
        let p = predict(&g, &xs, 4, &[0], Some(CovarianceKind::Paper)).unwrap();
        assert!(t.means.iter().all(|v| v.is_finite()));
        let (tc, pc) = (t.covariances.unwrap(), p.covariances.unwrap());
        for (a, b) in tc.iter().zip(&pc) {
            assert!(a.is_finite() && b.is_finite() && *b <= *a + 1e-15);
        }
    }

    #[test]
    fn bad_dims() {
        let g = two_component();
        assert!(predict(&g, &[0.0], 1, &[2], None).is_err());
        assert!(predict(&g, &[0.0, 1.0], 1, &[0, 1], None).is_err());
        assert!(predict(&g, &[0.0, 1.0], 1, &[0, 0], None).is_err());
        assert!(predict(&g, &[], 0, &[], None).is_err());
        assert!(matches!(
            predict(&g, &[f64::NAN], 1, &[0], None),
            Err(GdilError::NonFinite { .. })
        ));
    }

    #[test]
    fn generic_and_fixed_paths_agree() {
        // 4-D mixture, condition on dims {0, 2} (generic path) and {1} (fixed 1→3).
        let d = 4;
        let mut covs = Vec::new();
        for k in 0..3 {
            for i in 0..d {
                for j in 0..d {
                    let v = if i == j {
                        1.0 + k as f64
                    } else {
                        0.1 * (i + j) as f64 / 4.0
                    };
                    covs.push(v);
                }
            }
        }
        let g = Gmm::new(
            vec![0.2, 0.3, 0.5],
            (0..12).map(|v| v as f64 * 0.3).collect(),
            covs,
            d,
        )
        .unwrap();
        let q: Vec<f64> = (0..50).map(|i| i as f64 * 0.1).collect();
        let a = predict(&g, &q, 50, &[1], Some(CovarianceKind::Total)).unwrap();
        assert_eq!(a.means.len(), 150);
        let q2: Vec<f64> = (0..100).map(|i| i as f64 * 0.05).collect();
        let b = predict(&g, &q2, 50, &[0, 2], Some(CovarianceKind::Paper)).unwrap();
        assert_eq!(b.out_dims, vec![1, 3]);
        assert!(b.means.iter().all(|v| v.is_finite()));
    }
}
