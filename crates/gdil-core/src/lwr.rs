//! Kernel basis of the DMP forcing term and its weight fitting (spec §4.3,
//! Eqs. 34–35; §4.6, Eqs. 49–50).
//!
//! The basis is `N_b` Gaussian kernels in the phase `s`,
//! `ψ_i(s) = exp(−h_i (s − c_i)²)` (Eq. 35), with centres evenly spaced in
//! time, `c_i = exp(−α_s (i−1)/(N_b−1))`, and widths
//! `h_i = [0.55 (c_{i+1} − c_i)]⁻²`, `h_{N_b} = h_{N_b−1}` (spec §4.3 item 3).
//! Weights are fitted either kernel by kernel with locally weighted
//! regression (Eq. 50, the default) or globally by least squares over the
//! normalised basis (the spec's option, solved by nalgebra's Householder QR).

use nalgebra::DMatrix;

use crate::error::{GdilError, Result};
use crate::gmm::exp_neg;

/// Below this kernel-activation sum the forcing term is taken as 0 (only far
/// outside the phase range, where `s` is ~0 anyway).
const MIN_ACTIVATION: f64 = 1e-300;

/// Gaussian kernels over the canonical phase `s ∈ (0, 1]` (Eq. 35).
#[derive(Debug, Clone, PartialEq)]
pub struct Basis {
    /// Kernel centres `c_i`, decreasing from 1 to `exp(−α_s)`.
    pub centers: Vec<f64>,
    /// Kernel widths `h_i` (inverse squared widths).
    pub widths: Vec<f64>,
}

impl Basis {
    /// Centres evenly spaced in time over `[0, τ]` for the canonical decay
    /// `α_s`, and Schaal's width heuristic (spec §4.3 item 3).
    pub fn new(n_basis: usize, alpha_s: f64) -> Result<Basis> {
        if n_basis < 2 {
            return Err(GdilError::invalid(
                "n_basis",
                format!("needs at least 2 kernels, got {n_basis}"),
            ));
        }
        if !(alpha_s.is_finite() && alpha_s > 0.0) {
            return Err(GdilError::invalid(
                "alpha_s",
                format!("must be a finite positive number, got {alpha_s}"),
            ));
        }
        let last = (n_basis - 1) as f64;
        let centers: Vec<f64> = (0..n_basis)
            .map(|i| (-alpha_s * i as f64 / last).exp())
            .collect();
        let mut widths = Vec::with_capacity(n_basis);
        for i in 0..n_basis - 1 {
            let dc = 0.55 * (centers[i + 1] - centers[i]);
            widths.push(1.0 / (dc * dc));
        }
        widths.push(widths[n_basis - 2]);
        Ok(Basis { centers, widths })
    }

    /// Number of kernels `N_b`.
    pub fn len(&self) -> usize {
        self.centers.len()
    }

    /// Always false (a basis has ≥ 2 kernels).
    pub fn is_empty(&self) -> bool {
        self.centers.is_empty()
    }

    /// Write `ψ_i(s)` into `out` (length `N_b`) and return `Σ_i ψ_i(s)`.
    #[inline]
    pub fn activations(&self, s: f64, out: &mut [f64]) -> f64 {
        let mut sum = 0.0;
        for ((o, &c), &h) in out.iter_mut().zip(&self.centers).zip(&self.widths) {
            let d = s - c;
            let a = h * d * d;
            // exp(−60) ≈ 1e-26: skip the far kernels (only a few are active at any s).
            let v = if a > 60.0 { 0.0 } else { exp_neg(-a) };
            *o = v;
            sum += v;
        }
        sum
    }

    /// Normalised mixture `Φ(s)·w = Σ ψ_i w_i / Σ ψ_i` for each row of
    /// `weights` (`dim × N_b`, row-major), written into `out` (length `dim`).
    /// `psi` is scratch of length `N_b`.
    #[inline]
    pub fn mixture(&self, s: f64, weights: &[f64], psi: &mut [f64], out: &mut [f64]) {
        let nb = self.len();
        let sum = self.activations(s, psi);
        if sum < MIN_ACTIVATION {
            out.iter_mut().for_each(|o| *o = 0.0);
            return;
        }
        let inv = 1.0 / sum;
        for (j, o) in out.iter_mut().enumerate() {
            let w = &weights[j * nb..(j + 1) * nb];
            let acc: f64 = psi.iter().zip(w).map(|(p, w)| p * w).sum();
            *o = acc * inv;
        }
    }
}

/// Locally weighted regression, one weight per kernel (Eq. 50):
/// `w_i = Σ_t ψ_i(s_t) ξ_t f_t / Σ_t ψ_i(s_t) ξ_t²`, with `ξ_t = s_t · amp_j`.
///
/// `phase` has length `T`; `targets` is `T × dim` (row-major, the forcing
/// term to reproduce); `amp[j]` is the spatial scale of dimension `j`
/// (`ḡ − ȳ₀`, or 1 for a degenerate dimension). Returns `dim × N_b`.
/// A kernel with no support in the data gets weight 0.
pub fn fit_lwr(basis: &Basis, phase: &[f64], targets: &[f64], amp: &[f64]) -> Vec<f64> {
    let nb = basis.len();
    let dim = amp.len();
    // Σ ψ_i s f_j and Σ ψ_i s² (the amplitude factors out of both sums).
    let mut num = vec![0.0; dim * nb];
    let mut den = vec![0.0; nb];
    let mut psi = vec![0.0; nb];
    for (t, &s) in phase.iter().enumerate() {
        basis.activations(s, &mut psi);
        let row = &targets[t * dim..(t + 1) * dim];
        for (i, &p) in psi.iter().enumerate() {
            let ps = p * s;
            den[i] += ps * s;
            for (j, &f) in row.iter().enumerate() {
                num[j * nb + i] += ps * f;
            }
        }
    }
    let mut w = vec![0.0; dim * nb];
    for j in 0..dim {
        for i in 0..nb {
            let d = den[i] * amp[j];
            if den[i] > 1e-300 && d.abs() > 0.0 {
                w[j * nb + i] = num[j * nb + i] / d;
            }
        }
    }
    w
}

/// Global least squares over the normalised basis (spec §4.6, option):
/// `min_w Σ_t (f_t − Φ(s_t)·w · ξ_t)²`, with a tiny ridge `λ = ridge ·
/// mean(diag AᵀA)` so that kernels with little support stay bounded.
/// Same arguments and output layout as [`fit_lwr`].
///
/// Solved as the stacked system `[A; √λ I] w = [f; 0]` by Householder QR
/// (`w = R⁻¹ Qᵀ b`): the ridge rows give `A` full column rank, so no
/// pivoting is needed; a kernel without support and no ridge leaves `R`
/// singular, which is an error.
pub fn fit_lstsq(
    basis: &Basis,
    phase: &[f64],
    targets: &[f64],
    amp: &[f64],
    ridge: f64,
) -> Result<Vec<f64>> {
    let nb = basis.len();
    let dim = amp.len();
    let n = phase.len();
    // Design matrix A_ti = Φ_i(s_t) s_t (the amplitude is a per-column-block
    // scale, so one factorisation serves every dimension), plus ridge rows.
    let mut psi = vec![0.0; nb];
    let mut design = vec![0.0; n * nb];
    let mut diag = 0.0;
    for (t, &s) in phase.iter().enumerate() {
        let sum = basis.activations(s, &mut psi);
        if sum < MIN_ACTIVATION {
            continue;
        }
        let k = s / sum;
        for i in 0..nb {
            let v = psi[i] * k;
            design[t * nb + i] = v;
            diag += v * v;
        }
    }
    let lambda = ridge.max(0.0) * diag / nb as f64;
    let sq = lambda.sqrt();
    let rows = n + nb;
    let a = DMatrix::<f64>::from_fn(rows, nb, |r, c| {
        if r < n {
            design[r * nb + c]
        } else if r - n == c {
            sq
        } else {
            0.0
        }
    });
    let mut b = DMatrix::<f64>::from_fn(
        rows,
        dim,
        |r, j| if r < n { targets[r * dim + j] } else { 0.0 },
    );
    let singular = || {
        GdilError::Numerical(
            "least-squares DMP weight fit: the kernel design is rank deficient (a kernel \
             without support); use lstsq_ridge > 0, weight_fit=\"lwr\" or more samples"
                .into(),
        )
    };
    let qr = a.qr();
    qr.q_tr_mul(&mut b);
    let x = qr
        .r()
        .solve_upper_triangular(&b.rows(0, nb))
        .ok_or_else(singular)?;
    let mut w = vec![0.0; dim * nb];
    for j in 0..dim {
        for i in 0..nb {
            let v = x[(i, j)] / amp[j];
            if !v.is_finite() {
                return Err(GdilError::Numerical(
                    "least-squares DMP weight fit produced a non-finite weight; \
                     use weight_fit=\"lwr\" or more samples"
                        .into(),
                ));
            }
            w[j * nb + i] = v;
        }
    }
    Ok(w)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;

    #[test]
    fn centres_and_widths_follow_the_spec() {
        let b = Basis::new(5, 100f64.ln()).unwrap();
        assert!((b.centers[0] - 1.0).abs() < 1e-15);
        assert!((b.centers[4] - 0.01).abs() < 1e-12);
        let dc = 0.55 * (b.centers[1] - b.centers[0]);
        assert!((b.widths[0] - 1.0 / (dc * dc)).abs() < 1e-9);
        assert_eq!(b.widths[4], b.widths[3]);
        assert!(Basis::new(1, 1.0).is_err());
        assert!(Basis::new(3, -1.0).is_err());
    }

    #[test]
    fn lstsq_matches_the_normal_equations() {
        // A reference by another route: (AᵀA + λI) w = Aᵀ f, solved by LU.
        let b = Basis::new(12, 100f64.ln()).unwrap();
        let n = 300;
        let phase: Vec<f64> = (0..n)
            .map(|k| (-4.6 * k as f64 / (n - 1) as f64).exp())
            .collect();
        let amp = [1.0, 0.5];
        let targets: Vec<f64> = (0..n)
            .flat_map(|t| {
                let x = t as f64 / n as f64;
                [(7.0 * x).sin() * phase[t], (3.0 * x).cos() * x]
            })
            .collect();
        let ridge = 1e-3;
        let w = fit_lstsq(&b, &phase, &targets, &amp, ridge).unwrap();
        let nb = b.len();
        let mut psi = vec![0.0; nb];
        let a = DMatrix::<f64>::from_fn(n, nb, |t, i| {
            let sum = b.activations(phase[t], &mut psi);
            psi[i] * phase[t] / sum
        });
        let lambda = ridge * a.map(|v| v * v).row_sum().sum() / nb as f64;
        let normal = a.transpose() * &a + DMatrix::<f64>::identity(nb, nb) * lambda;
        let lu = normal.lu();
        for j in 0..2 {
            let f = nalgebra::DVector::from_fn(n, |t, _| targets[t * 2 + j]);
            let x = lu.solve(&(a.transpose() * f)).unwrap();
            for i in 0..nb {
                let (got, want) = (w[j * nb + i], x[i] / amp[j]);
                assert!(
                    (got - want).abs() < 1e-8 * (1.0 + want.abs()),
                    "{got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn lstsq_without_ridge_refuses_a_kernel_without_support() {
        let b = Basis::new(30, 100f64.ln()).unwrap();
        // All samples at the start of the phase: the late kernels see nothing.
        let phase = vec![1.0; 50];
        let targets = vec![0.5; 50];
        assert!(fit_lstsq(&b, &phase, &targets, &[1.0], 0.0).is_err());
        assert!(fit_lstsq(&b, &phase, &targets, &[1.0], 1e-10).is_ok());
    }

    #[test]
    fn lwr_and_lstsq_recover_a_constant_weight() {
        let b = Basis::new(20, 100f64.ln()).unwrap();
        let phase: Vec<f64> = (0..500).map(|k| (-4.6 * k as f64 / 499.0).exp()).collect();
        // f = 3 · s · amp  ⇒  every weight = 3.
        let amp = [2.0, -0.5];
        let targets: Vec<f64> = phase
            .iter()
            .flat_map(|&s| [3.0 * s * amp[0], 3.0 * s * amp[1]])
            .collect();
        for w in [
            fit_lwr(&b, &phase, &targets, &amp),
            fit_lstsq(&b, &phase, &targets, &amp, 1e-10).unwrap(),
        ] {
            for v in w {
                assert!((v - 3.0).abs() < 1e-6, "{v}");
            }
        }
    }
}
