//! Second-order discrete DMP with a GMR- or LWR-modelled forcing term
//! (spec §4.3–4.7, Eqs. 31–50).
//!
//! * Transformation system (Eq. 31, standard `g − y` spring, A15; 1/τ
//!   restored, A16): `τ ż = α_z(β_z(g − y) − z) + f`, `τ ẏ = z`.
//! * Canonical system (Eq. 32): `s(t) = exp(−α_s t / τ)`, evaluated in closed
//!   form at every integration (sub)step, so it never drifts.
//! * Forcing term (Eq. 34): `f(s) = Φ(s)·w · s (g − y₀)`, kernels of Eq. 35
//!   (see [`crate::lwr::Basis`]).
//! * Imitation: for every aligned demonstration `n`,
//!   `f_target = τ² ÿ − α_z(β_z(g_n − y) − τ ẏ)` (Eq. 36, τ² per A17), with
//!   velocities and accelerations by central differences on the common grid
//!   (optional Savitzky–Golay smoothing first, spec §4.2 item 6). The
//!   samples of all demonstrations are pooled raw (A18; `normalize_amplitude`
//!   divides each by its own `g_n − y₀,n` instead), then either
//!   - [`ForcingModel::Gmr`] (default): one GMM over `(s, f)` per dimension
//!     (Eqs. 38–41; `K_g` components initialised with Calinon's time-based
//!     scheme, equal slices of the time grid, [`GmmInit`]; EM on at most
//!     `gmm_max_samples` = 200 bin means per demonstration) and GMR at every
//!     grid phase (Eq. 48) gives the smooth `f̂_target`; or
//!   - [`ForcingModel::Lwr`] (ablation): `f̂_target` is the pooled raw target
//!     itself (its mean over demonstrations, which is what a pooled LWR fit
//!     with a common `ξ_t` reduces to).
//!
//!   The kernel weights are then fitted to `f̂_target` by LWR with
//!   `ξ_t = s_t (ḡ − ȳ₀)` (Eqs. 49–50), or by global least squares.
//! * Amplitude guard (spec §4.6 item 2, widened): in a dimension with
//!   `|ḡ − ȳ₀| < ε_amp`, or with `|ḡ − ȳ₀|` below `amp_ratio_min` (0.5) times
//!   the demonstrated extent of that dimension, the fit uses `ξ_t = s_t` and
//!   the rollout uses `f = Φ(s)·w · s` (no spatial scaling there; the
//!   demonstrated excursion is reproduced in absolute terms and the spring
//!   carries the motion to the new goal). This bounds the generalised path:
//!   a scaled dimension's extent is at most `|g − y₀| / amp_ratio_min`.
//! * Rollout duration: `(1 + settle) τ` by default (settle = 0.5); past τ the
//!   forcing term fades out over 0.1 τ and the spring settles on the goal.
//! * Goal at (or within ε of) the start in a non-degenerate dimension: the
//!   forcing term is scaled by the tiny `g − y₀`, so the system simply
//!   converges from `y₀` to `g` as a critically damped spring, with no
//!   division anywhere and no blow-up (documented policy).

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use crate::check;
use crate::error::{GdilError, Result};
#[cfg(test)]
use crate::gmm::Gmm;
use crate::gmm::{self, FitOptions};
use crate::gmr;
use crate::interrupt::Interrupt;
use crate::lwr::{self, Basis};

/// How the target forcing term is modelled before the kernel-weight fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ForcingModel {
    /// GMM over (s, f) per dimension and GMR (Eqs. 38–48), the paper's pipeline.
    Gmr,
    /// Fit the kernel weights directly to the pooled raw target (ablation).
    Lwr,
}

/// How the kernel weights are fitted to `f̂_target` (spec §4.6).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WeightFit {
    /// One closed-form weight per kernel (Eq. 50), the default.
    Lwr,
    /// Global least squares over the normalised basis (nalgebra QR), option.
    LeastSquares,
}

/// Initial parameters of the forcing-term GMM over (s, f) (spec §4.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GmmInit {
    /// Calinon's time-based scheme with `K_g` equal slices of the time grid
    /// (time quantiles: slice weights, means and covariances), the spec's
    /// choice (§4.5 "Assumed settings") and the default.
    TimeSlices,
    /// `K_g` equal-width slices of the phase range (pbdlib's
    /// `init_GMM_timeBased` applied literally to s).
    PhaseSlices,
    /// k-means++ seeds, best of 3 (the grasp GMM's §3.2 scheme).
    KMeansPlusPlus,
}

/// Numerical integrator of Eq. 33.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Integrator {
    /// Explicit Euler (default, spec §4.7).
    Euler,
    /// Classical 4th-order Runge–Kutta.
    Rk4,
}

/// DMP settings; `Default` gives the spec's values (§4.3 item 3, §4.5, §4.6, §10).
#[derive(Debug, Clone, PartialEq)]
pub struct DmpConfig {
    /// Number of kernels `N_b` (30).
    pub n_basis: usize,
    /// Spring gain `α_z` (25).
    pub alpha_z: f64,
    /// Damper gain `β_z` (`α_z / 4` = 6.25, critical damping).
    pub beta_z: f64,
    /// Canonical decay `α_s` (ln 100, so that `s(τ) = 0.01`).
    pub alpha_s: f64,
    /// GMR (default) or direct LWR forcing model.
    pub forcing: ForcingModel,
    /// GMM components `K_g` per dimension (8).
    pub n_gmm_components: usize,
    /// EM covariance regularisation, in the standardised (s, f/σ_f) space.
    pub gmm_reg_covar: f64,
    /// EM tolerance and iteration cap (spec §3.2: 1e-4, 200).
    pub gmm_tol: f64,
    pub gmm_max_iter: usize,
    /// Initialisation of the forcing-term GMM (spec §4.5: Calinon's time-based
    /// scheme, equal slices of the time grid; see [`GmmInit`]).
    pub gmm_init: GmmInit,
    /// Cap on the number of `(s, f)` samples per demonstration that EM runs
    /// on (200; 0 = no cap) [ASSUMED, implementation choice, not in the
    /// paper]. Above it each demonstration's time grid is cut into this many
    /// equal consecutive bins and EM sees the bin means of (s, f) (pooled over
    /// demonstrations, so the spread between demonstrations is kept); GMR is
    /// still evaluated at every grid phase. EM's cost is linear in the sample
    /// count while the forcing term is smooth on the scale of a bin (10 ms
    /// for a 2 s segment, ≥ 4 bins per kernel spacing for `N_b ≤ 50`), and
    /// averaging within a bin keeps the noise reduction of the full sample.
    /// Measured effect (printed by `tests/test_dmp.py -s`): reproduction RMSE
    /// of the 1,000-step benchmark reach 0.445 mm with the cap against
    /// 0.448 mm without; six noisy 400-step demonstrations 1.308 against
    /// 1.297 mm (2 % of the path is 9.3 mm). EM cost of the benchmark fit:
    /// 1.5 ms against 3.7 ms for fit + rollout (`benches/bench_dmp.rs`).
    pub gmm_max_samples: usize,
    /// Kernel-weight fit (LWR default, global least squares option).
    pub weight_fit: WeightFit,
    /// Relative ridge of the least-squares weight fit.
    pub lstsq_ridge: f64,
    /// Divide each demonstration's target by its own amplitude before pooling (A18).
    pub normalize_amplitude: bool,
    /// Degenerate-amplitude threshold `ε_amp` (1e-3, in the units of `y`).
    pub eps_amp: f64,
    /// Amplitude-significance threshold ρ of the widened §4.6 guard
    /// [ASSUMED; A18]: a dimension is spatially scaled by `(g − y₀)/(ḡ − ȳ₀)`
    /// (Eq. 34) only if its demonstrated amplitude is at least ρ times its
    /// demonstrated extent (max − min of the mean demonstration); otherwise it
    /// is treated like a degenerate dimension (`ξ = s` at fit, `f = Φ(s)·w·s`
    /// at rollout: the demonstrated excursion is reproduced at its demonstrated
    /// size while the spring carries the motion to the new goal). A
    /// dimension whose motion is mostly shape (a lift arc returning near its
    /// start) would otherwise have that shape multiplied by
    /// `(g − y₀)/(ḡ − ȳ₀)`, which is unbounded as `ḡ − ȳ₀ → ε_amp` (a 2 mm
    /// demonstrated rise generalised to 20 cm multiplies a 3 cm arc by 100).
    /// With the guard the scaled shape's extent is at most `|g − y₀|/ρ`.
    /// Default 0.5; 0 restores the plain `ε_amp` guard of the spec.
    pub amp_ratio_min: f64,
    /// Savitzky–Golay smoothing `(window, order)` of the positions before
    /// differentiation (spec §4.2 item 6; `None` = off). Assumes a uniform grid.
    pub smoothing: Option<(usize, usize)>,
    /// Scale the forcing term by the new `g − y₀` at rollout (Eq. 34). With
    /// `false` the demonstrated amplitude `ḡ − ȳ₀` is used instead, which is
    /// the spec's "refit w online with ξ = s(g_new − y₀,new)" option (A22).
    pub spatial_scaling: bool,
}

impl Default for DmpConfig {
    fn default() -> Self {
        DmpConfig {
            n_basis: 30,
            alpha_z: 25.0,
            beta_z: 25.0 / 4.0,
            alpha_s: 100f64.ln(),
            forcing: ForcingModel::Gmr,
            n_gmm_components: 8,
            gmm_reg_covar: 1e-6,
            gmm_tol: 1e-4,
            gmm_max_iter: 200,
            gmm_init: GmmInit::TimeSlices,
            gmm_max_samples: 200,
            weight_fit: WeightFit::Lwr,
            lstsq_ridge: 1e-10,
            normalize_amplitude: false,
            eps_amp: 1e-3,
            amp_ratio_min: 0.5,
            smoothing: None,
            spatial_scaling: true,
        }
    }
}

impl DmpConfig {
    fn validate(&self) -> Result<()> {
        let positive = |arg: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(GdilError::invalid(
                    arg,
                    format!("must be a finite positive number, got {v}"),
                ))
            }
        };
        positive("alpha_z", self.alpha_z)?;
        positive("beta_z", self.beta_z)?;
        positive("alpha_s", self.alpha_s)?;
        if !(self.eps_amp.is_finite() && self.eps_amp >= 0.0) {
            return Err(GdilError::invalid(
                "eps_amp",
                format!("must be finite and ≥ 0, got {}", self.eps_amp),
            ));
        }
        if !(self.amp_ratio_min.is_finite() && (0.0..=1.0).contains(&self.amp_ratio_min)) {
            return Err(GdilError::invalid(
                "amp_ratio_min",
                format!("must be in [0, 1], got {}", self.amp_ratio_min),
            ));
        }
        if self.n_gmm_components == 0 {
            return Err(GdilError::invalid("n_gmm_components", "must be ≥ 1"));
        }
        if !(self.gmm_reg_covar.is_finite() && self.gmm_reg_covar >= 0.0) {
            return Err(GdilError::invalid(
                "gmm_reg_covar",
                "must be finite and ≥ 0",
            ));
        }
        if let Some((w, p)) = self.smoothing
            && (w % 2 == 0 || w <= p || w < 3)
        {
            return Err(GdilError::invalid(
                "smoothing",
                format!(
                    "Savitzky–Golay window must be odd, ≥ 3 and larger than the order; got window {w}, order {p}"
                ),
            ));
        }
        Ok(())
    }
}

/// A fitted DMP (one per segment), ready to roll out to a new start and goal.
#[derive(Debug, Clone, PartialEq)]
pub struct Dmp {
    /// Settings it was fitted with.
    pub config: DmpConfig,
    /// Number of dimensions `d`.
    pub dim: usize,
    /// Kernel basis.
    pub basis: Basis,
    /// Kernel weights, `d × N_b` row-major.
    pub weights: Vec<f64>,
    /// Temporal scaling `τ` = duration of the demonstration grid.
    pub tau: f64,
    /// Mean demonstrated start `ȳ₀` (length d).
    pub start: Vec<f64>,
    /// Mean demonstrated goal `ḡ` (length d).
    pub goal: Vec<f64>,
    /// Dimensions under the amplitude guard, whose forcing term is not
    /// spatially scaled: `|ḡ − ȳ₀| < ε_amp` (spec §4.6 item 2) or
    /// `|ḡ − ȳ₀| < amp_ratio_min · extent` (see [`DmpConfig::amp_ratio_min`]).
    pub degenerate: Vec<bool>,
    /// `|ḡ − ȳ₀|` over the demonstrated extent (max − min of the mean
    /// demonstration) per dimension, in [0, 1] (1 for a constant dimension).
    pub amplitude_ratio: Vec<f64>,
    /// Times of the demonstration grid, shifted to start at 0 (length T).
    pub times: Vec<f64>,
    /// Phase `s_t` on the grid (length T).
    pub phase: Vec<f64>,
    /// The regressed (GMR) or pooled (LWR) target forcing term `f̂_target`,
    /// `T × d` row-major, in the units of Eq. 36 (per unit amplitude when
    /// `normalize_amplitude`).
    pub forcing_target: Vec<f64>,
    /// Mean (over demonstrations) aligned positions, `T × d` row-major.
    pub mean_demo: Vec<f64>,
    /// EM iterations of each dimension's forcing-term GMM (0 with LWR forcing
    /// or a constant target), a diagnostic.
    pub gmm_n_iter: Vec<usize>,
}

/// A rolled-out trajectory: `n` samples of a `dim`-dimensional motion.
#[derive(Debug, Clone, PartialEq)]
pub struct Rollout {
    pub n: usize,
    pub dim: usize,
    /// Times (length n), from 0 to the rollout duration inclusive.
    pub t: Vec<f64>,
    /// Positions, velocities, accelerations (`n × dim` row-major).
    pub y: Vec<f64>,
    pub yd: Vec<f64>,
    pub ydd: Vec<f64>,
}

/// Rollout settings (spec §4.7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RolloutOptions {
    /// Temporal scaling; `None` = the demonstrated τ.
    pub tau: Option<f64>,
    /// Integration step (2 ms). Shrunk to `τ / ceil(τ/dt)` so that the last
    /// sample falls exactly on `t = τ`.
    pub dt: f64,
    /// Euler (default) or RK4.
    pub integrator: Integrator,
    /// Integrate over `[0, duration]` (`None` = `[0, (1 + settle) τ]`). Past
    /// τ the forcing term fades out linearly over 0.1 τ and the critically
    /// damped spring takes over, so the motion settles on the goal.
    pub duration: Option<f64>,
    /// Settling tail of the default duration, as a fraction of τ (0.5)
    /// [ASSUMED, spec §4.7 gives no duration]. At `t = τ` the phase is
    /// `s = 0.01` and the state is close to, but not on, the goal: the
    /// residual of the forcing-term approximation, multiplied by the spatial
    /// scaling `(g − y₀)/(ḡ − ȳ₀)`, reaches ~1 mm for goals 30 cm away. The
    /// tail lets the spring (time constant `2τ/α_z`) remove it; 0 = stop at τ.
    pub settle: f64,
}

impl Default for RolloutOptions {
    fn default() -> Self {
        RolloutOptions {
            tau: None,
            dt: 0.002,
            integrator: Integrator::Euler,
            duration: None,
            settle: 0.5,
        }
    }
}

/// Past τ the forcing term fades out linearly over this fraction of τ.
const SETTLE_FADE: f64 = 0.1;

/// Hard cap on the number of rollout samples (τ/dt).
const MAX_STEPS: usize = 20_000_000;

/// `np.gradient` (second-order central differences inside, first-order at
/// the two ends) of a strided series: `y[k * stride]`, `k < t.len()`.
fn gradient(t: &[f64], y: &[f64], stride: usize, out: &mut [f64]) {
    let n = t.len();
    let at = |k: usize| y[k * stride];
    out[0] = (at(1) - at(0)) / (t[1] - t[0]);
    out[n - 1] = (at(n - 1) - at(n - 2)) / (t[n - 1] - t[n - 2]);
    for k in 1..n - 1 {
        let hl = t[k] - t[k - 1];
        let hr = t[k + 1] - t[k];
        out[k] = (hl * hl * at(k + 1) - hr * hr * at(k - 1) + (hr * hr - hl * hl) * at(k))
            / (hl * hr * (hl + hr));
    }
}

/// Savitzky–Golay least-squares projector for a window of `w` samples and
/// polynomial order `p`: `(p+1) × w` matrix mapping samples to coefficients
/// (in `x = −m … m`, `m = (w−1)/2`).
fn savgol_projector(w: usize, p: usize) -> Result<DMatrix<f64>> {
    let m = (w / 2) as f64;
    let v = DMatrix::from_fn(w, p + 1, |r, c| (r as f64 - m).powi(c as i32));
    let vtv = v.transpose() * &v;
    let chol = vtv.cholesky().ok_or_else(|| {
        GdilError::Numerical("Savitzky–Golay normal matrix is not positive definite".into())
    })?;
    Ok(chol.solve(&v.transpose()))
}

/// Smooth one series in place with Savitzky–Golay (scipy's `mode="interp"`:
/// the edge samples come from the polynomial fitted to the first/last window).
fn savgol_smooth(y: &mut [f64], proj: &DMatrix<f64>) {
    let w = proj.ncols();
    let n = y.len();
    if n < w {
        return;
    }
    let m = w / 2;
    let src = y.to_vec();
    for k in m..n - m {
        let mut acc = 0.0;
        for i in 0..w {
            acc += proj[(0, i)] * src[k - m + i];
        }
        y[k] = acc;
    }
    let eval = |coef: &DVector<f64>, x: f64| coef.iter().rev().fold(0.0, |a, &c| a * x + c);
    let head = proj * DVector::from_column_slice(&src[..w]);
    let tail = proj * DVector::from_column_slice(&src[n - w..]);
    for k in 0..m {
        y[k] = eval(&head, k as f64 - m as f64);
        y[n - m + k] = eval(&tail, (k + 1) as f64);
    }
}

/// Validate the time grid: finite, strictly increasing, ≥ 3 samples.
fn check_times(t: &[f64]) -> Result<()> {
    check::finite("t", t)?;
    if t.len() < 3 {
        return Err(GdilError::invalid(
            "t",
            format!(
                "a demonstration needs at least 3 samples to differentiate twice, got {}",
                t.len()
            ),
        ));
    }
    if let Some(k) = t.windows(2).position(|w| w[1] <= w[0]) {
        return Err(GdilError::invalid(
            "t",
            format!(
                "time stamps must be strictly increasing; t[{}] = {} is not after t[{}] = {}",
                k + 1,
                t[k + 1],
                k,
                t[k]
            ),
        ));
    }
    Ok(())
}

impl Dmp {
    /// Learn a DMP from `n_demos` aligned demonstrations sharing the time
    /// grid `t` (length `n_steps`); `y` is `n_demos × n_steps × dim`,
    /// row-major. One demonstration (`n_demos = 1`) is valid.
    pub fn imitate(
        t: &[f64],
        y: &[f64],
        n_demos: usize,
        dim: usize,
        config: &DmpConfig,
        intr: &dyn Interrupt,
    ) -> Result<Dmp> {
        config.validate()?;
        let basis = Basis::new(config.n_basis, config.alpha_s)?;
        if dim == 0 {
            return Err(GdilError::invalid("Y", "needs at least one dimension"));
        }
        if n_demos == 0 {
            return Err(GdilError::invalid("Y", "needs at least one demonstration"));
        }
        check_times(t)?;
        let nt = t.len();
        check::matrix("Y", y, n_demos * nt, dim)?;
        check::finite("Y", y)?;

        let tau = t[nt - 1] - t[0];
        let times: Vec<f64> = t.iter().map(|v| v - t[0]).collect();
        let phase: Vec<f64> = times
            .iter()
            .map(|v| (-config.alpha_s * v / tau).exp())
            .collect();

        // Optional smoothing, on a private copy (the caller's data is never modified).
        let mut pos = y.to_vec();
        if let Some((w, p)) = config.smoothing {
            let proj = savgol_projector(w, p)?;
            let mut series = vec![0.0; nt];
            for n in 0..n_demos {
                for j in 0..dim {
                    let base = n * nt * dim + j;
                    for k in 0..nt {
                        series[k] = pos[base + k * dim];
                    }
                    savgol_smooth(&mut series, &proj);
                    for k in 0..nt {
                        pos[base + k * dim] = series[k];
                    }
                }
            }
        }

        // Mean start, goal, aligned mean; degenerate dimensions.
        let mut start = vec![0.0; dim];
        let mut goal = vec![0.0; dim];
        let mut mean_demo = vec![0.0; nt * dim];
        let inv_n = 1.0 / n_demos as f64;
        for n in 0..n_demos {
            let d = &pos[n * nt * dim..(n + 1) * nt * dim];
            for j in 0..dim {
                start[j] += d[j] * inv_n;
                goal[j] += d[(nt - 1) * dim + j] * inv_n;
            }
            for (m, v) in mean_demo.iter_mut().zip(d) {
                *m += v * inv_n;
            }
        }
        let amp: Vec<f64> = (0..dim).map(|j| goal[j] - start[j]).collect();
        // Demonstrated extent (max − min of the mean demonstration) per dimension
        // and the amplitude guard (spec §4.6 item 2, widened by `amp_ratio_min`).
        let amplitude_ratio: Vec<f64> = (0..dim)
            .map(|j| {
                let col = mean_demo.iter().skip(j).step_by(dim);
                let lo = col.clone().copied().fold(f64::INFINITY, f64::min);
                let hi = col.copied().fold(f64::NEG_INFINITY, f64::max);
                let extent = hi - lo;
                if extent > 0.0 {
                    (amp[j].abs() / extent).min(1.0)
                } else {
                    1.0
                }
            })
            .collect();
        let degenerate: Vec<bool> = amp
            .iter()
            .zip(&amplitude_ratio)
            .map(|(a, r)| a.abs() < config.eps_amp || *r < config.amp_ratio_min)
            .collect();
        let normalized: Vec<bool> = degenerate
            .iter()
            .map(|&dg| config.normalize_amplitude && !dg)
            .collect();

        // Target forcing term per demonstration (Eq. 36), n_demos × T × d.
        let (az, bz) = (config.alpha_z, config.beta_z);
        let mut ftarget = vec![0.0; n_demos * nt * dim];
        let mut yd = vec![0.0; nt];
        let mut ydd = vec![0.0; nt];
        for n in 0..n_demos {
            intr.check()?;
            let d = &pos[n * nt * dim..(n + 1) * nt * dim];
            for j in 0..dim {
                gradient(t, &d[j..], dim, &mut yd);
                gradient(t, &yd, 1, &mut ydd);
                let g = d[(nt - 1) * dim + j];
                let y0 = d[j];
                let scale = if normalized[j] {
                    let a = g - y0;
                    // A demonstration whose own amplitude vanishes is scaled by
                    // the mean amplitude instead (no division by ~0).
                    if a.abs() >= config.eps_amp {
                        1.0 / a
                    } else {
                        1.0 / amp[j]
                    }
                } else {
                    1.0
                };
                for k in 0..nt {
                    let yk = d[k * dim + j];
                    let f = tau * tau * ydd[k] - az * (bz * (g - yk) - tau * yd[k]);
                    ftarget[(n * nt + k) * dim + j] = f * scale;
                }
            }
        }

        // f̂_target (T × d).
        let mut gmm_n_iter = vec![0; dim];
        let forcing_target = match config.forcing {
            ForcingModel::Lwr => {
                let mut mean = vec![0.0; nt * dim];
                for n in 0..n_demos {
                    for (m, v) in mean
                        .iter_mut()
                        .zip(&ftarget[n * nt * dim..(n + 1) * nt * dim])
                    {
                        *m += v * inv_n;
                    }
                }
                mean
            }
            ForcingModel::Gmr => {
                let (f, it) = gmr_forcing(&phase, &ftarget, n_demos, dim, config, intr)?;
                gmm_n_iter = it;
                f
            }
        };

        // Kernel weights against ξ_t = s_t · amp_eff (Eqs. 49–50).
        let amp_eff: Vec<f64> = (0..dim)
            .map(|j| {
                if degenerate[j] || normalized[j] {
                    1.0
                } else {
                    amp[j]
                }
            })
            .collect();
        let weights = match config.weight_fit {
            WeightFit::Lwr => lwr::fit_lwr(&basis, &phase, &forcing_target, &amp_eff),
            WeightFit::LeastSquares => lwr::fit_lstsq(
                &basis,
                &phase,
                &forcing_target,
                &amp_eff,
                config.lstsq_ridge,
            )?,
        };
        Ok(Dmp {
            config: config.clone(),
            dim,
            basis,
            weights,
            tau,
            start,
            goal,
            degenerate,
            amplitude_ratio,
            times,
            phase,
            forcing_target,
            mean_demo,
            gmm_n_iter,
        })
    }

    /// Per-dimension factor multiplying `Φ(s)·w · s` at rollout.
    fn forcing_scale(&self, start: &[f64], goal: &[f64]) -> Vec<f64> {
        (0..self.dim)
            .map(|j| {
                if self.degenerate[j] {
                    1.0
                } else if self.config.spatial_scaling {
                    goal[j] - start[j]
                } else {
                    self.goal[j] - self.start[j]
                }
            })
            .collect()
    }

    /// The forcing term `f(s)` (Eq. 34) for a rollout from `start` to `goal`.
    pub fn forcing(&self, s: f64, start: &[f64], goal: &[f64]) -> Result<Vec<f64>> {
        check::finite_matrix("start", start, 1, self.dim)?;
        check::finite_matrix("goal", goal, 1, self.dim)?;
        let scale = self.forcing_scale(start, goal);
        let mut psi = vec![0.0; self.basis.len()];
        let mut out = vec![0.0; self.dim];
        self.basis.mixture(s, &self.weights, &mut psi, &mut out);
        for (o, k) in out.iter_mut().zip(&scale) {
            *o *= s * k;
        }
        Ok(out)
    }

    /// Integrate Eq. 33 from `start` (at rest) towards `goal` over
    /// `[0, duration]` (default `[0, (1 + settle) τ]`, see [`RolloutOptions`]).
    pub fn rollout(&self, start: &[f64], goal: &[f64], opts: &RolloutOptions) -> Result<Rollout> {
        check::finite_matrix("start", start, 1, self.dim)?;
        check::finite_matrix("goal", goal, 1, self.dim)?;
        let tau = opts.tau.unwrap_or(self.tau);
        if !(tau.is_finite() && tau > 0.0) {
            return Err(GdilError::invalid(
                "tau",
                format!("must be a finite positive duration, got {tau}"),
            ));
        }
        if !(opts.dt.is_finite() && opts.dt > 0.0) {
            return Err(GdilError::invalid(
                "dt",
                format!("must be a finite positive step, got {}", opts.dt),
            ));
        }
        if !(opts.settle.is_finite() && opts.settle >= 0.0) {
            return Err(GdilError::invalid(
                "settle",
                format!("must be finite and ≥ 0, got {}", opts.settle),
            ));
        }
        let span = opts.duration.unwrap_or((1.0 + opts.settle) * tau);
        if !(span.is_finite() && span > 0.0) {
            return Err(GdilError::invalid(
                "duration",
                format!("must be a finite positive duration, got {span}"),
            ));
        }
        let steps_f = (span / opts.dt - 1e-9).ceil().max(1.0);
        if steps_f > MAX_STEPS as f64 {
            return Err(GdilError::invalid(
                "dt",
                format!(
                    "duration / dt = {:.3e} steps exceeds the cap of {MAX_STEPS}; use a larger dt",
                    span / opts.dt
                ),
            ));
        }
        let steps = steps_f as usize;
        let dt = span / steps as f64;
        let d = self.dim;
        let n = steps + 1;
        let (az, bz) = (self.config.alpha_z, self.config.beta_z);
        let alpha_s = self.config.alpha_s;
        let scale = self.forcing_scale(start, goal);
        let nb = self.basis.len();
        let mut psi = vec![0.0; nb];
        let mut mix = vec![0.0; d];
        // f at time `time`, written into `out`. Past τ (only with
        // `duration > τ`) the forcing term fades out linearly over 0.1 τ, so
        // the settling phase is the pure critically damped spring on g.
        let fade_len = SETTLE_FADE * tau;
        let mut force = |time: f64, out: &mut [f64]| {
            let s = (-alpha_s * time / tau).exp();
            let fade = if time <= tau {
                1.0
            } else {
                (1.0 - (time - tau) / fade_len).max(0.0)
            };
            if fade == 0.0 {
                out.iter_mut().for_each(|o| *o = 0.0);
                return;
            }
            self.basis.mixture(s, &self.weights, &mut psi, &mut mix);
            for j in 0..d {
                out[j] = mix[j] * s * scale[j] * fade;
            }
        };

        let mut t_out = Vec::with_capacity(n);
        let mut y_out = vec![0.0; n * d];
        let mut yd_out = vec![0.0; n * d];
        let mut ydd_out = vec![0.0; n * d];
        let mut y = start.to_vec();
        let mut v = vec![0.0; d]; // v = τ ẏ
        let mut f = vec![0.0; d];
        let inv_tau = 1.0 / tau;
        let accel = |g: f64, y: f64, v: f64, f: f64| az * (bz * (g - y) - v) + f; // = τ v̇

        match opts.integrator {
            Integrator::Euler => {
                for k in 0..n {
                    let time = k as f64 * dt;
                    t_out.push(time);
                    force(time, &mut f);
                    for j in 0..d {
                        let a = accel(goal[j], y[j], v[j], f[j]);
                        y_out[k * d + j] = y[j];
                        yd_out[k * d + j] = v[j] * inv_tau;
                        ydd_out[k * d + j] = a * inv_tau * inv_tau;
                        if k + 1 < n {
                            y[j] += dt * v[j] * inv_tau;
                            v[j] += dt * a * inv_tau;
                        }
                    }
                }
            }
            Integrator::Rk4 => {
                let mut f_mid = vec![0.0; d];
                let mut f_end = vec![0.0; d];
                force(0.0, &mut f);
                for k in 0..n {
                    let time = k as f64 * dt;
                    t_out.push(time);
                    for j in 0..d {
                        y_out[k * d + j] = y[j];
                        yd_out[k * d + j] = v[j] * inv_tau;
                        ydd_out[k * d + j] = accel(goal[j], y[j], v[j], f[j]) * inv_tau * inv_tau;
                    }
                    if k + 1 == n {
                        break;
                    }
                    force(time + 0.5 * dt, &mut f_mid);
                    force(time + dt, &mut f_end);
                    let h = dt * inv_tau;
                    for j in 0..d {
                        let g = goal[j];
                        let (y0, v0) = (y[j], v[j]);
                        let k1y = v0;
                        let k1v = accel(g, y0, v0, f[j]);
                        let k2y = v0 + 0.5 * h * k1v;
                        let k2v = accel(g, y0 + 0.5 * h * k1y, k2y, f_mid[j]);
                        let k3y = v0 + 0.5 * h * k2v;
                        let k3v = accel(g, y0 + 0.5 * h * k2y, k3y, f_mid[j]);
                        let k4y = v0 + h * k3v;
                        let k4v = accel(g, y0 + h * k3y, k4y, f_end[j]);
                        y[j] = y0 + h / 6.0 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y);
                        v[j] = v0 + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
                    }
                    std::mem::swap(&mut f, &mut f_end);
                }
            }
        }
        // Check every output, not only the final state: a tiny τ can overflow
        // the acceleration (÷τ²) while the positions stay finite.
        if y.iter()
            .chain(&v)
            .chain(&y_out)
            .chain(&yd_out)
            .chain(&ydd_out)
            .any(|x| !x.is_finite())
        {
            return Err(GdilError::Numerical(
                "DMP rollout diverged (non-finite state); reduce dt or check the weights".into(),
            ));
        }
        Ok(Rollout {
            n,
            dim: d,
            t: t_out,
            y: y_out,
            yd: yd_out,
            ydd: ydd_out,
        })
    }
}

/// GMR-smoothed forcing term (Eqs. 38–48), one GMM over `(s, f)` per dimension.
///
/// `ftarget` is `n_demos × T × dim`; returns `f̂` at the grid phases, `T × dim`.
/// The forcing values are standardised (divided by their standard deviation)
/// before EM so that `gmm_reg_covar` has the same meaning for every
/// dimension. EM runs on the pooled `(s, f)` samples of every demonstration,
/// or, with more than `gmm_max_samples` grid steps, on the means of that many
/// equal consecutive bins of each demonstration (see
/// [`DmpConfig::gmm_max_samples`]). The GMM is initialised by
/// [`DmpConfig::gmm_init`] (Calinon's time-based scheme by default), refined
/// by EM (`gdil_core::gmm::fit`) and conditioned on s at every grid phase by
/// `gdil_core::gmr::predict` (Eq. 48). A dimension whose target is constant
/// is returned as that constant (no mixture to fit).
fn gmr_forcing(
    phase: &[f64],
    ftarget: &[f64],
    n_demos: usize,
    dim: usize,
    config: &DmpConfig,
    intr: &dyn Interrupt,
) -> Result<(Vec<f64>, Vec<usize>)> {
    let nt = phase.len();
    let n = n_demos * nt;
    // EM samples: every grid sample, or (above the cap) the means of
    // `per_demo` equal consecutive bins of the time grid in every demonstration.
    let per_demo = if config.gmm_max_samples == 0 {
        nt
    } else {
        config.gmm_max_samples.clamp(2, nt)
    };
    let bins: Vec<(usize, usize)> = (0..per_demo)
        .map(|b| {
            (
                b * nt / per_demo,
                ((b + 1) * nt / per_demo).max(b * nt / per_demo + 1),
            )
        })
        .collect();
    let nsub = bins.len();
    let m = n_demos * nsub;
    let k = config.n_gmm_components.min(m);
    // One independent GMM per dimension (spec §4.5 default), fitted in
    // parallel; each result depends only on its own dimension's data.
    let fit_dim = |j: usize| -> Result<(Vec<f64>, usize)> {
        intr.check()?;
        let mut x = vec![0.0; m * 2];
        // Standardise f (statistics over every sample).
        let (mut mean, mut m2) = (0.0, 0.0);
        for (c, v) in ftarget.iter().skip(j).step_by(dim).enumerate() {
            let delta = v - mean;
            mean += delta / (c + 1) as f64;
            m2 += delta * (v - mean);
        }
        let sd = (m2 / n as f64).sqrt();
        let constant = sd.is_nan() || sd <= 1e-12 * (1.0 + mean.abs());
        if constant {
            return Ok((vec![mean; nt], 0));
        }
        for dmo in 0..n_demos {
            for (i, &(lo, hi)) in bins.iter().enumerate() {
                let r = dmo * nsub + i;
                let inv = 1.0 / (hi - lo) as f64;
                let (mut ss, mut ff) = (0.0, 0.0);
                for t in lo..hi {
                    ss += phase[t];
                    ff += ftarget[(dmo * nt + t) * dim + j];
                }
                x[2 * r] = ss * inv;
                x[2 * r + 1] = (ff * inv - mean) / sd;
            }
        }
        let numerical = |e: GdilError| match e {
            GdilError::Numerical(m) => GdilError::Numerical(format!(
                "forcing-term GMM of dimension {j}: {m}; try fewer n_gmm_components or a larger \
                 gmm_reg_covar"
            )),
            other => other,
        };
        let mut opts = FitOptions {
            n_components: k,
            tol: config.gmm_tol,
            max_iter: config.gmm_max_iter,
            reg_covar: config.gmm_reg_covar,
            n_init: 1,
            seed: 0,
            ..FitOptions::default()
        };
        if config.gmm_init == GmmInit::KMeansPlusPlus {
            opts.init = gmm::Init::KMeansPlusPlus;
            opts.n_init = 3;
        } else {
            let by_phase = config.gmm_init == GmmInit::PhaseSlices;
            let (w0, mu0, prec0) =
                time_slices(&x, nsub, n_demos, k, config.gmm_reg_covar, by_phase)?;
            opts.weights_init = Some(w0);
            opts.means_init = Some(mu0);
            opts.precisions_init = Some(prec0);
        }
        let fit = gmm::fit(&x, m, 2, &opts, intr).map_err(numerical)?;
        let fhat = gmr::predict(&fit.model, phase, nt, &[0], None)?.means;
        Ok((fhat.iter().map(|v| mean + sd * v).collect(), fit.n_iter))
    };
    let cols: Vec<Result<(Vec<f64>, usize)>> = (0..dim).into_par_iter().map(fit_dim).collect();
    let mut out = vec![0.0; nt * dim];
    let mut iters = vec![0; dim];
    // First error in dimension order (deterministic whatever the scheduling).
    for (j, col) in cols.into_iter().enumerate() {
        let (col, it) = col?;
        iters[j] = it;
        for (t, v) in col.into_iter().enumerate() {
            out[t * dim + j] = v;
        }
    }
    Ok((out, iters))
}

/// Calinon's time-based initialisation: `k` slices of the samples, either
/// equal slices of the time grid (time quantiles, `by_phase = false`) or
/// equal-width slices of the phase range `[min s, max s]` (pbdlib's
/// `init_GMM_timeBased` applied to s, `by_phase = true`; an empty slice takes
/// the nearest grid sample). Pooled over demonstrations. Returns (weights,
/// means k×2, precisions k×2×2). `x` is `(n_demos · T) × 2`,
/// demonstration-major, with s decreasing along each demonstration.
fn time_slices(
    x: &[f64],
    nt: usize,
    n_demos: usize,
    k: usize,
    reg: f64,
    by_phase: bool,
) -> Result<(Vec<f64>, Vec<f64>, Vec<f64>)> {
    let mut w = Vec::with_capacity(k);
    let mut mu = Vec::with_capacity(2 * k);
    let mut prec = Vec::with_capacity(4 * k);
    // Slice boundaries as grid index ranges [lo, hi) (s is decreasing in t).
    let bounds: Vec<(usize, usize)> = if by_phase {
        let (s_hi, s_lo) = (x[0], x[2 * (nt - 1)]);
        let mut b = Vec::with_capacity(k);
        let mut lo = 0;
        for c in 0..k {
            // slice c covers s ∈ (s_hi − (c+1)Δ, s_hi − cΔ]
            let edge = s_hi - (c + 1) as f64 * (s_hi - s_lo) / k as f64;
            let mut hi = lo;
            while hi < nt && (c + 1 == k || x[2 * hi] > edge) {
                hi += 1;
            }
            if hi == lo {
                // empty slice: borrow the nearest sample
                let at = lo.min(nt - 1);
                b.push((at, at + 1));
            } else {
                b.push((lo, hi));
                lo = hi;
            }
        }
        b
    } else {
        (0..k)
            .map(|c| {
                let lo = c * nt / k;
                (lo, ((c + 1) * nt / k).max(lo + 1).min(nt))
            })
            .collect()
    };
    for &(lo, hi) in &bounds {
        let cnt = ((hi - lo) * n_demos) as f64;
        let (mut ms, mut mf) = (0.0, 0.0);
        for dmo in 0..n_demos {
            for t in lo..hi {
                let r = dmo * nt + t;
                ms += x[2 * r];
                mf += x[2 * r + 1];
            }
        }
        ms /= cnt;
        mf /= cnt;
        let (mut css, mut csf, mut cff) = (0.0, 0.0, 0.0);
        for dmo in 0..n_demos {
            for t in lo..hi {
                let r = dmo * nt + t;
                let (a, b) = (x[2 * r] - ms, x[2 * r + 1] - mf);
                css += a * a;
                csf += a * b;
                cff += b * b;
            }
        }
        // Slice covariance, regularised (and floored so a 1-sample slice is fine).
        let floor = reg.max(1e-9);
        css = css / cnt + floor;
        cff = cff / cnt + floor;
        csf /= cnt;
        let det = css * cff - csf * csf;
        if !(det > 0.0 && det.is_finite()) {
            return Err(GdilError::Numerical(
                "time-slice covariance of the forcing-term GMM is singular".into(),
            ));
        }
        w.push(cnt);
        mu.extend_from_slice(&[ms, mf]);
        prec.extend_from_slice(&[cff / det, -csf / det, -csf / det, css / det]);
    }
    // Borrowed samples can make the counts exceed the total: normalise.
    let sum: f64 = w.iter().sum();
    for v in &mut w {
        *v /= sum;
    }
    Ok((w, mu, prec))
}

/// GMR of f given s for a 2-D (s, f) mixture (Eqs. 43, 45, 48): the
/// conditional mean `Σ φ_n(s) [μ_f,n + Σ_fs,n Σ_s,n⁻¹ (s − μ_s,n)]`, with the
/// responsibilities φ computed in log space (test reference for `gmr::predict`).
#[cfg(test)]
fn gmr_1d(model: &Gmm, s: &[f64]) -> Result<Vec<f64>> {
    let k = model.weights.len();
    let mut out = Vec::with_capacity(s.len());
    let mut logp = vec![0.0; k];
    for &si in s {
        let mut mx = f64::NEG_INFINITY;
        for (c, lp_out) in logp.iter_mut().enumerate() {
            let var = model.covariances[4 * c];
            let d = si - model.means[2 * c];
            let lp = model.weights[c].ln() - 0.5 * (d * d / var + var.ln());
            *lp_out = lp;
            mx = mx.max(lp);
        }
        let (mut num, mut den) = (0.0, 0.0);
        for (c, &lp) in logp.iter().enumerate() {
            let phi = (lp - mx).exp();
            let var = model.covariances[4 * c];
            let cov_fs = model.covariances[4 * c + 2];
            let eta = model.means[2 * c + 1] + cov_fs / var * (si - model.means[2 * c]);
            num += phi * eta;
            den += phi;
        }
        let v = num / den;
        if !v.is_finite() {
            return Err(GdilError::Numerical(
                "GMR of the forcing term produced a non-finite value".into(),
            ));
        }
        out.push(v);
    }
    Ok(out)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::interrupt::Never;

    /// Minimum-jerk demo from a to b over [0, T], n samples, 3-D.
    fn minjerk(a: [f64; 3], b: [f64; 3], n: usize, dur: f64) -> (Vec<f64>, Vec<f64>) {
        let t: Vec<f64> = (0..n).map(|k| dur * k as f64 / (n - 1) as f64).collect();
        let mut y = Vec::with_capacity(n * 3);
        for &tk in &t {
            let x = tk / dur;
            let s = 10.0 * x.powi(3) - 15.0 * x.powi(4) + 6.0 * x.powi(5);
            for j in 0..3 {
                // a little bump so the forcing term has work to do
                y.push(a[j] + (b[j] - a[j]) * s + 0.05 * (std::f64::consts::PI * x).sin());
            }
        }
        (t, y)
    }

    fn lwr_cfg() -> DmpConfig {
        DmpConfig {
            forcing: ForcingModel::Lwr,
            ..DmpConfig::default()
        }
    }

    fn rmse(a: &[f64], b: &[f64], d: usize) -> f64 {
        let n = a.len() / d;
        let s: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
        (s / n as f64).sqrt()
    }

    #[test]
    fn reproduces_the_demonstration() {
        let (t, y) = minjerk([0.3, 0.0, 0.5], [0.5, 0.2, 0.2], 1001, 2.0);
        for integ in [Integrator::Euler, Integrator::Rk4] {
            for wf in [WeightFit::Lwr, WeightFit::LeastSquares] {
                let cfg = DmpConfig {
                    weight_fit: wf,
                    ..lwr_cfg()
                };
                let dmp = Dmp::imitate(&t, &y, 1, 3, &cfg, &Never).unwrap();
                let opts = RolloutOptions {
                    integrator: integ,
                    ..Default::default()
                };
                let r = dmp.rollout(&y[..3], &y[y.len() - 3..], &opts).unwrap();
                assert_eq!(r.n, 1501); // τ = 2 s plus the 0.5 τ settling tail
                let e = rmse(&r.y, &y, 3);
                eprintln!("{integ:?} {wf:?} rmse {e}");
                assert!(e < 5e-3, "{integ:?} {wf:?} rmse {e}");
            }
        }
    }

    #[test]
    fn gmr_forcing_reproduces_pooled_demonstrations() {
        let (t, y1) = minjerk([0.3, 0.0, 0.5], [0.5, 0.2, 0.2], 400, 2.0);
        let (_, y2) = minjerk([0.31, 0.01, 0.49], [0.49, 0.21, 0.21], 400, 2.0);
        let y: Vec<f64> = y1.iter().chain(&y2).copied().collect();
        let mean: Vec<f64> = y1.iter().zip(&y2).map(|(a, b)| 0.5 * (a + b)).collect();
        let cfg = DmpConfig::default();
        let dmp = Dmp::imitate(&t, &y, 2, 3, &cfg, &Never).unwrap();
        assert_eq!(dmp.forcing_target.len(), 400 * 3);
        let opts = RolloutOptions {
            dt: 0.005,
            ..Default::default()
        };
        let r = dmp
            .rollout(&dmp.start.clone(), &dmp.goal.clone(), &opts)
            .unwrap();
        assert_eq!(r.n, 601);
        // Compare on the demonstration grid (rollout every 5 ms vs 400 grid points).
        let mut err = 0.0;
        for (k, &tk) in t.iter().enumerate() {
            let i = ((tk / 0.005).round() as usize).min(r.n - 1);
            for j in 0..3 {
                let d = r.y[i * 3 + j] - mean[k * 3 + j];
                err += d * d;
            }
        }
        let e = (err / 400.0).sqrt();
        assert!(e < 5e-3, "gmr rmse {e}");
    }

    #[test]
    fn gmr_predict_matches_the_eq48_specialisation() {
        let model = Gmm::new(
            vec![0.3, 0.7],
            vec![0.2, 1.0, 0.7, -2.0],
            vec![0.01, 0.02, 0.02, 0.5, 0.02, -0.01, -0.01, 0.3],
            2,
        )
        .unwrap();
        let s: Vec<f64> = (0..50).map(|k| k as f64 / 49.0).collect();
        let a = gmr::predict(&model, &s, 50, &[0], None).unwrap().means;
        let b = gmr_1d(&model, &s).unwrap();
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() < 1e-10, "{x} {y}");
        }
    }

    #[test]
    fn goal_equal_start_stays_finite() {
        let (t, y) = minjerk([0.3, 0.0, 0.5], [0.5, 0.2, 0.2], 200, 1.0);
        let dmp = Dmp::imitate(&t, &y, 1, 3, &lwr_cfg(), &Never).unwrap();
        let p = [0.4, 0.1, 0.3];
        let r = dmp.rollout(&p, &p, &RolloutOptions::default()).unwrap();
        assert!(r.y.iter().all(|v| v.is_finite()));
        for row in r.y.chunks(3) {
            for (a, b) in row.iter().zip(&p) {
                assert!((a - b).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn degenerate_dimension_reproduces_absolute_motion() {
        // x returns to its start (a loop): amplitude 0 ⇒ guard.
        let n = 500;
        let t: Vec<f64> = (0..n).map(|k| k as f64 / (n - 1) as f64).collect();
        let y: Vec<f64> = t
            .iter()
            .map(|&x| 0.1 * (std::f64::consts::PI * x).sin().powi(2))
            .collect();
        let dmp = Dmp::imitate(&t, &y, 1, 1, &lwr_cfg(), &Never).unwrap();
        assert!(dmp.degenerate[0]);
        let r = dmp
            .rollout(&[0.0], &[0.0], &RolloutOptions::default())
            .unwrap();
        let peak = r.y.iter().cloned().fold(f64::MIN, f64::max);
        assert!((peak - 0.1).abs() < 0.01, "{peak}");
    }

    #[test]
    fn bad_input_is_rejected() {
        let (t, y) = minjerk([0.0; 3], [1.0; 3], 50, 1.0);
        let c = lwr_cfg();
        let mut tb = t.clone();
        tb[10] = tb[9];
        assert!(Dmp::imitate(&tb, &y, 1, 3, &c, &Never).is_err());
        let mut yb = y.clone();
        yb[7] = f64::NAN;
        assert!(matches!(
            Dmp::imitate(&t, &yb, 1, 3, &c, &Never),
            Err(GdilError::NonFinite { .. })
        ));
        assert!(Dmp::imitate(&t, &y, 2, 3, &c, &Never).is_err());
        assert!(Dmp::imitate(&t[..2], &y[..6], 1, 3, &c, &Never).is_err());
        let dmp = Dmp::imitate(&t, &y, 1, 3, &c, &Never).unwrap();
        let o = RolloutOptions {
            dt: 0.0,
            ..Default::default()
        };
        assert!(dmp.rollout(&[0.0; 3], &[1.0; 3], &o).is_err());
        assert!(
            dmp.rollout(&[0.0; 2], &[1.0; 3], &RolloutOptions::default())
                .is_err()
        );
    }

    #[test]
    fn settling_tail_reaches_new_goals_within_a_millimetre() {
        // A reach that ends at rest (min-jerk plus a sin² arc), as demonstrations do.
        let n = 500;
        let t: Vec<f64> = (0..n).map(|k| 2.0 * k as f64 / (n - 1) as f64).collect();
        let mut y = Vec::with_capacity(n * 3);
        for &tk in &t {
            let x = tk / 2.0;
            let m = 10.0 * x.powi(3) - 15.0 * x.powi(4) + 6.0 * x.powi(5);
            let arc = 0.04 * (std::f64::consts::PI * x).sin().powi(2);
            y.extend([0.3 + 0.2 * m - 0.5 * arc, 0.2 * m, 0.5 - 0.3 * m + arc]);
        }
        for forcing in [ForcingModel::Gmr, ForcingModel::Lwr] {
            let cfg = DmpConfig {
                forcing,
                ..DmpConfig::default()
            };
            let dmp = Dmp::imitate(&t, &y, 1, 3, &cfg, &Never).unwrap();
            for off in [[0.05, 0.0, 0.0], [0.3, 0.0, 0.0], [0.1, -0.2, 0.15]] {
                let goal: Vec<f64> = dmp.goal.iter().zip(off).map(|(g, o)| g + o).collect();
                let r = dmp
                    .rollout(&dmp.start.clone(), &goal, &RolloutOptions::default())
                    .unwrap();
                assert!((r.t[r.n - 1] - 3.0).abs() < 1e-12); // (1 + 0.5) τ
                let last = &r.y[(r.n - 1) * 3..];
                let err: f64 = last
                    .iter()
                    .zip(&goal)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f64>()
                    .sqrt();
                assert!(err < 1e-3, "{forcing:?} {off:?}: {err}");
            }
        }
    }

    #[test]
    fn shape_dominated_dimension_is_not_amplitude_scaled() {
        // z rises 2 mm net under a 3 cm arc; generalise to a 20 cm rise.
        let n = 400;
        let t: Vec<f64> = (0..n).map(|k| 2.0 * k as f64 / (n - 1) as f64).collect();
        let mut y = Vec::with_capacity(n * 3);
        for &tk in &t {
            let x = tk / 2.0;
            let m = 10.0 * x.powi(3) - 15.0 * x.powi(4) + 6.0 * x.powi(5);
            let arc = 0.03 * (std::f64::consts::PI * x).sin().powi(2);
            y.extend([0.4 + 0.2 * m, -0.1 + 0.2 * m, 0.2 + 0.002 * m + arc]);
        }
        let start = [y[0], y[1], y[2]];
        let goal = [y[3 * n - 3], y[3 * n - 2], y[3 * n - 1] + 0.198];
        let zmax = |cfg: &DmpConfig| {
            let dmp = Dmp::imitate(&t, &y, 1, 3, cfg, &Never).unwrap();
            let r = dmp
                .rollout(&start, &goal, &RolloutOptions::default())
                .unwrap();
            let z: Vec<f64> = r.y.iter().skip(2).step_by(3).copied().collect();
            (dmp, z)
        };
        let plain = DmpConfig {
            amp_ratio_min: 0.0,
            ..DmpConfig::default()
        };
        let (dmp, z) = zmax(&plain);
        assert!(!dmp.degenerate[2]);
        assert!(z.iter().any(|v| (v - start[2]).abs() > 1.0), "no blow-up?");
        let (dmp, z) = zmax(&DmpConfig::default());
        assert_eq!(dmp.degenerate, vec![false, false, true]);
        assert!(dmp.amplitude_ratio[2] < 0.1);
        let hi = z.iter().copied().fold(f64::MIN, f64::max);
        let lo = z.iter().copied().fold(f64::MAX, f64::min);
        assert!(hi < goal[2] + 0.035 && lo > start[2] - 0.005, "{lo} {hi}");
        assert!((z[z.len() - 1] - goal[2]).abs() < 1e-3);
        let bad = DmpConfig {
            amp_ratio_min: 1.5,
            ..DmpConfig::default()
        };
        assert!(Dmp::imitate(&t, &y, 1, 3, &bad, &Never).is_err());
        let o = RolloutOptions {
            settle: -1.0,
            ..Default::default()
        };
        assert!(dmp.rollout(&start, &goal, &o).is_err());
    }

    #[test]
    fn em_on_bin_means_matches_em_on_every_sample() {
        let (t, y) = minjerk([0.3, 0.0, 0.5], [0.5, 0.2, 0.2], 1000, 2.0);
        let fit = |cap| {
            let cfg = DmpConfig {
                gmm_max_samples: cap,
                ..DmpConfig::default()
            };
            Dmp::imitate(&t, &y, 1, 3, &cfg, &Never).unwrap()
        };
        let (all, binned) = (fit(0), fit(200));
        let scale = all
            .forcing_target
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        let worst = all
            .forcing_target
            .iter()
            .zip(&binned.forcing_target)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(worst < 0.05 * scale, "{worst} vs {scale}");
        assert!(binned.gmm_n_iter.iter().all(|&k| k >= 1));
    }

    #[test]
    fn savgol_keeps_a_cubic() {
        let proj = savgol_projector(11, 3).unwrap();
        let mut y: Vec<f64> = (0..40)
            .map(|k| (k as f64 * 0.1).powi(3) - k as f64)
            .collect();
        let orig = y.clone();
        savgol_smooth(&mut y, &proj);
        for (a, b) in y.iter().zip(&orig) {
            assert!((a - b).abs() < 1e-9);
        }
    }
}
