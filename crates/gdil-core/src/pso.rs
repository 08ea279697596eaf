//! Adaptive particle-swarm optimisation (A-PSO) and the waypoint pose
//! optimiser (spec §4.8, Eqs. 51–54; ambiguities A23–A28).
//!
//! This module holds the generic, box-constrained A-PSO; [`pose`] builds the
//! Stage-2 objective of Eq. 52 on top of it.
//!
//! The update is the reconstruction of spec §4.8 (Kennedy & Eberhart 1995,
//! Shi & Eberhart 1998):
//!
//! * `v ← ω(t)·v + c₁ r₁ ⊙ (pbest − x) + c₂ r₂ ⊙ (gbest − x)`, `r₁, r₂ ~ U(0,1)ᵈ`;
//! * `|v_j| ≤ v_max,j = v_max_frac · (box width_j)` (0.2, ASSUMED);
//! * `x ← clip(x + v, box)`, and a velocity component whose position was
//!   clipped is zeroed;
//! * inertia: linear `ω(t) = ω_max − (ω_max − ω_min)·t/T_max` (0.3 → 0.1,
//!   default) or the fitness-adaptive rule ([`Inertia::FitnessAdaptive`]);
//!   learning factors constant (1.5) or time-varying ([`Coefficients`]);
//! * stop when the global best improves by less than `δ = 1e-3` over
//!   `N_stall = 10` consecutive iterations, or after `T_max = 100` iterations.
//!
//! **Fitness that depends on the swarm's history.** The pose objective
//! normalises its raw terms with running minima/maxima (spec §4.8 item 4),
//! so a score is only meaningful under the current bounds. The engine
//! therefore works on *raw* evaluations ([`Problem::Raw`]) and asks the
//! problem to [`Problem::score`] them; when [`Problem::rescores`] is true
//! every personal best, the global best and the stall history are re-scored
//! under the current bounds each iteration, so comparisons stay consistent.
//!
//! **Determinism.** Particle `i` draws from its own ChaCha8 stream
//! (`seed`, stream `i`), in a fixed order; evaluations are pure functions of
//! the positions and reductions run in particle order, so the result does
//! not depend on the number of rayon threads.

pub mod pose;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::error::{GdilError, Result};
use crate::interrupt::Interrupt;

/// Inertia-weight schedule (spec §4.8, "Adaptive inertia").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Inertia {
    /// `ω(t) = ω_max − (ω_max − ω_min)·t/T_max` (default, ASSUMED ω_min = 0.1).
    #[default]
    Linear,
    /// Per particle: `ω_p = ω_min + (ω_max − ω_min)(F_p − F_min)/(F_avg − F_min)`
    /// when `F_p ≤ F_avg`, else `ω_max` (F over the current swarm).
    FitnessAdaptive,
}

/// Learning-factor schedule (spec §4.8: "time-varying c₁/c₂ starting from 1.5").
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Coefficients {
    /// `c₁`, `c₂` held at their initial values (default).
    #[default]
    Constant,
    /// Linear from (`c1`, `c2`) at t = 0 to (`c1_final`, `c2_final`) at `T_max`
    /// (Ratnaweera et al. 2004 use 2.5→0.5 and 0.5→2.5).
    TimeVarying { c1_final: f64, c2_final: f64 },
}

/// A-PSO parameters. Defaults are spec §10 (PAPER: 80 particles, ω_max = 0.3,
/// c₁ = c₂ = 1.5, δ = 1e-3; ASSUMED: ω_min = 0.1, N_stall = 10, T_max = 100,
/// v_max = 0.2 × box width, initial velocities in ±0.1·v_max).
#[derive(Debug, Clone, PartialEq)]
pub struct PsoConfig {
    /// Swarm size N_p.
    pub n_particles: usize,
    /// Maximum number of update iterations T_max (the initial swarm is iteration 0).
    pub max_iter: usize,
    /// Initial / maximum inertia weight.
    pub omega_max: f64,
    /// Final / minimum inertia weight.
    pub omega_min: f64,
    /// Inertia schedule.
    pub inertia: Inertia,
    /// Cognitive learning factor (initial value).
    pub c1: f64,
    /// Social learning factor (initial value).
    pub c2: f64,
    /// Learning-factor schedule.
    pub coefficients: Coefficients,
    /// Velocity clamp as a fraction of the box width per dimension.
    pub v_max_frac: f64,
    /// Initial velocities are uniform in `±v_init_frac · v_max`.
    pub v_init_frac: f64,
    /// Stall tolerance δ on the global-best fitness.
    pub delta: f64,
    /// Stall window N_stall (iterations); 0 disables the stall stop.
    pub n_stall: usize,
    /// Seed of the per-particle ChaCha8 streams.
    pub seed: u64,
    /// Evaluate the swarm with rayon when it has at least this many particles.
    pub parallel_threshold: usize,
}

impl Default for PsoConfig {
    fn default() -> Self {
        PsoConfig {
            n_particles: 80,
            max_iter: 100,
            omega_max: 0.3,
            omega_min: 0.1,
            inertia: Inertia::Linear,
            c1: 1.5,
            c2: 1.5,
            coefficients: Coefficients::Constant,
            v_max_frac: 0.2,
            v_init_frac: 0.1,
            delta: 1e-3,
            n_stall: 10,
            seed: 0,
            parallel_threshold: 16,
        }
    }
}

fn check_nonneg(arg: &'static str, v: f64) -> Result<()> {
    if !(v.is_finite() && v >= 0.0) {
        return Err(GdilError::invalid(
            arg,
            format!("must be finite and ≥ 0, got {v}"),
        ));
    }
    Ok(())
}

impl PsoConfig {
    /// Check every parameter's domain.
    pub fn validate(&self) -> Result<()> {
        if self.n_particles == 0 {
            return Err(GdilError::invalid("n_particles", "must be at least 1"));
        }
        check_nonneg("omega_max", self.omega_max)?;
        check_nonneg("omega_min", self.omega_min)?;
        if self.omega_min > self.omega_max {
            return Err(GdilError::invalid(
                "omega_min",
                format!(
                    "must not exceed omega_max ({} > {})",
                    self.omega_min, self.omega_max
                ),
            ));
        }
        check_nonneg("c1", self.c1)?;
        check_nonneg("c2", self.c2)?;
        if let Coefficients::TimeVarying { c1_final, c2_final } = self.coefficients {
            check_nonneg("c1_final", c1_final)?;
            check_nonneg("c2_final", c2_final)?;
        }
        if !(self.v_max_frac.is_finite() && self.v_max_frac > 0.0) {
            return Err(GdilError::invalid(
                "v_max_frac",
                format!("must be finite and > 0, got {}", self.v_max_frac),
            ));
        }
        check_nonneg("v_init_frac", self.v_init_frac)?;
        check_nonneg("delta", self.delta)?;
        Ok(())
    }

    /// Inertia weight of the linear schedule at update iteration `t` (0-based).
    pub fn omega_at(&self, t: usize) -> f64 {
        let frac = if self.max_iter == 0 {
            0.0
        } else {
            (t as f64 / self.max_iter as f64).min(1.0)
        };
        self.omega_max - (self.omega_max - self.omega_min) * frac
    }

    /// Learning factors at update iteration `t` (0-based).
    pub fn coefficients_at(&self, t: usize) -> (f64, f64) {
        match self.coefficients {
            Coefficients::Constant => (self.c1, self.c2),
            Coefficients::TimeVarying { c1_final, c2_final } => {
                let frac = if self.max_iter == 0 {
                    0.0
                } else {
                    (t as f64 / self.max_iter as f64).min(1.0)
                };
                (
                    self.c1 + (c1_final - self.c1) * frac,
                    self.c2 + (c2_final - self.c2) * frac,
                )
            }
        }
    }
}

/// What the engine optimises: a batch evaluator producing raw records and a
/// scorer mapping them to the fitness to *minimise*.
pub trait Problem {
    /// Raw evaluation of one position (e.g. `f64`, or `(F₁, F₂)` for Eq. 52).
    type Raw: Copy + Send + Sync;

    /// Dimension of the decision vector.
    fn dim(&self) -> usize;

    /// Evaluate `xs.len() / dim` positions (row-major) into `out` (cleared
    /// first). Must be a pure function of each row so that results do not
    /// depend on how the batch is split across threads.
    fn evaluate_batch(&mut self, xs: &[f64], out: &mut Vec<Self::Raw>) -> Result<()>;

    /// Called once per evaluated batch, in evaluation order, before scoring
    /// (e.g. to update running normalisation bounds).
    fn observe(&mut self, _xs: &[f64], _raws: &[Self::Raw]) {}

    /// Fitness to minimise; may depend on what has been observed so far.
    fn score(&self, raw: &Self::Raw) -> f64;

    /// True when [`Problem::score`] depends on observed state, so that stored
    /// bests must be re-scored every iteration.
    fn rescores(&self) -> bool {
        false
    }
}

/// Evaluate `f` on every row of `xs` (row-major, `d` columns) into `out`,
/// in parallel with rayon when there are at least `threshold` rows. The
/// output order is the row order whatever the thread count.
pub fn evaluate_rows<R, F>(xs: &[f64], d: usize, threshold: usize, f: F, out: &mut Vec<R>)
where
    R: Send,
    F: Fn(&[f64]) -> R + Sync + Send,
{
    out.clear();
    if d == 0 {
        return;
    }
    let n = xs.len() / d;
    if n >= threshold.max(2) {
        xs.par_chunks_exact(d).map(&f).collect_into_vec(out);
    } else {
        out.extend(xs.chunks_exact(d).map(f));
    }
}

/// A plain scalar objective `f(x) -> f64` (evaluated in parallel over the swarm).
pub struct FnProblem<F> {
    f: F,
    dim: usize,
    threshold: usize,
}

impl<F: Fn(&[f64]) -> f64 + Sync + Send> FnProblem<F> {
    /// Wrap `f` over `dim`-dimensional inputs; rayon from `threshold` rows.
    pub fn new(dim: usize, threshold: usize, f: F) -> Self {
        FnProblem { f, dim, threshold }
    }
}

impl<F: Fn(&[f64]) -> f64 + Sync + Send> Problem for FnProblem<F> {
    type Raw = f64;
    fn dim(&self) -> usize {
        self.dim
    }
    fn evaluate_batch(&mut self, xs: &[f64], out: &mut Vec<f64>) -> Result<()> {
        evaluate_rows(xs, self.dim, self.threshold, &self.f, out);
        Ok(())
    }
    fn score(&self, raw: &f64) -> f64 {
        // NaN never wins a comparison: rank it last.
        if raw.is_nan() { f64::INFINITY } else { *raw }
    }
}

/// Outcome of [`optimize`].
#[derive(Debug, Clone)]
pub struct PsoOutcome<R> {
    /// Global best position.
    pub x: Vec<f64>,
    /// Its raw evaluation.
    pub raw: R,
    /// Its fitness under the final scorer state.
    pub fitness: f64,
    /// Update iterations performed (0 = only the initial swarm).
    pub iterations: usize,
    /// Number of objective evaluations.
    pub evaluations: usize,
    /// True when the stall criterion stopped the run before `max_iter`.
    pub stalled: bool,
}

/// Validate a box: same length `d`, finite, `lower ≤ upper`.
pub fn check_box(lower: &[f64], upper: &[f64], d: usize) -> Result<()> {
    if lower.len() != d {
        return Err(GdilError::Shape {
            arg: "lower",
            expected: format!("({d},)"),
            got: format!("({},)", lower.len()),
        });
    }
    if upper.len() != d {
        return Err(GdilError::Shape {
            arg: "upper",
            expected: format!("({d},)"),
            got: format!("({},)", upper.len()),
        });
    }
    crate::check::finite("lower", lower)?;
    crate::check::finite("upper", upper)?;
    if let Some(j) = (0..d).find(|&j| lower[j] > upper[j]) {
        return Err(GdilError::invalid(
            "bounds",
            format!(
                "lower bound exceeds upper bound in dimension {j} ({} > {})",
                lower[j], upper[j]
            ),
        ));
    }
    Ok(())
}

/// Index of the smallest score (first on ties), `None` when empty.
fn argmin(scores: &[f64]) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (i, &s) in scores.iter().enumerate() {
        match best {
            None => best = Some(i),
            Some(b) if s < scores[b] => best = Some(i),
            _ => {}
        }
    }
    best
}

/// The per-particle random stream: ChaCha8 seeded with `seed`, stream `i`.
pub fn particle_rng(seed: u64, i: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(i as u64);
    rng
}

/// Evaluate the `n` particles of `x`, check the objective returned one value
/// per particle, and let the problem observe them (running bounds).
fn evaluate_swarm<P: Problem>(
    problem: &mut P,
    x: &[f64],
    n: usize,
    raws: &mut Vec<P::Raw>,
) -> Result<()> {
    problem.evaluate_batch(x, raws)?;
    if raws.len() != n {
        return Err(GdilError::Numerical(format!(
            "objective returned {} values for {n} particles",
            raws.len()
        )));
    }
    problem.observe(x, raws);
    Ok(())
}

/// Minimise `problem` over the box `[lower, upper]` with the A-PSO of spec §4.8.
///
/// `warm` holds `k × d` warm-start positions (row-major, clipped into the
/// box) used as particles `0..k`; the rest start uniformly in the box.
/// `intr` is polled once per iteration.
pub fn optimize<P: Problem>(
    problem: &mut P,
    lower: &[f64],
    upper: &[f64],
    warm: &[f64],
    cfg: &PsoConfig,
    intr: &dyn Interrupt,
) -> Result<PsoOutcome<P::Raw>> {
    cfg.validate()?;
    let d = problem.dim();
    if d == 0 {
        return Err(GdilError::invalid("dim", "the decision vector is empty"));
    }
    check_box(lower, upper, d)?;
    if !warm.len().is_multiple_of(d) {
        return Err(GdilError::Shape {
            arg: "warm",
            expected: format!("(k, {d})"),
            got: format!("{} values", warm.len()),
        });
    }
    crate::check::finite("warm", warm)?;
    let n = cfg.n_particles;
    let n_warm = (warm.len() / d).min(n);

    let vmax: Vec<f64> = (0..d)
        .map(|j| cfg.v_max_frac * (upper[j] - lower[j]))
        .collect();
    let mut rngs: Vec<ChaCha8Rng> = (0..n).map(|i| particle_rng(cfg.seed, i)).collect();

    // Initial swarm: warm starts first, the rest uniform in the box.
    let mut x = vec![0.0; n * d];
    let mut v = vec![0.0; n * d];
    for (i, rng) in rngs.iter_mut().enumerate() {
        for j in 0..d {
            let (lo, hi) = (lower[j], upper[j]);
            x[i * d + j] = if i < n_warm {
                warm[i * d + j].clamp(lo, hi)
            } else {
                lo + (hi - lo) * rng.random::<f64>()
            };
        }
        for j in 0..d {
            let u: f64 = rng.random();
            v[i * d + j] = (2.0 * u - 1.0) * cfg.v_init_frac * vmax[j];
        }
    }

    let mut raws: Vec<P::Raw> = Vec::with_capacity(n);
    evaluate_swarm(problem, &x, n, &mut raws)?;
    let mut evaluations = n;

    let mut cur_scores: Vec<f64> = raws.iter().map(|r| problem.score(r)).collect();
    let mut pbest = x.clone();
    let mut pbest_raw = raws.clone();
    let mut pbest_score = cur_scores.clone();
    let mut g = argmin(&pbest_score).unwrap_or(0);
    // History of the global best's raw value, one entry per iteration.
    let mut history: Vec<P::Raw> = vec![pbest_raw[g]];
    let mut iterations = 0;
    let mut stalled = false;

    for t in 0..cfg.max_iter {
        intr.check()?;
        let omega_lin = cfg.omega_at(t);
        let (c1, c2) = cfg.coefficients_at(t);
        let (f_min, f_avg) = if cfg.inertia == Inertia::FitnessAdaptive {
            let finite: Vec<f64> = cur_scores
                .iter()
                .copied()
                .filter(|s| s.is_finite())
                .collect();
            let mn = finite.iter().copied().fold(f64::INFINITY, f64::min);
            let avg = if finite.is_empty() {
                f64::INFINITY
            } else {
                finite.iter().sum::<f64>() / finite.len() as f64
            };
            (mn, avg)
        } else {
            (0.0, 0.0)
        };
        let gbest: Vec<f64> = pbest[g * d..(g + 1) * d].to_vec();
        for (i, rng) in rngs.iter_mut().enumerate() {
            let omega = match cfg.inertia {
                Inertia::Linear => omega_lin,
                Inertia::FitnessAdaptive => {
                    let fp = cur_scores[i];
                    if fp <= f_avg && f_avg > f_min {
                        cfg.omega_min
                            + (cfg.omega_max - cfg.omega_min) * (fp - f_min) / (f_avg - f_min)
                    } else if fp <= f_avg {
                        cfg.omega_min
                    } else {
                        cfg.omega_max
                    }
                }
            };
            let row = i * d..(i + 1) * d;
            let (xi, vi, pi) = (&mut x[row.clone()], &mut v[row.clone()], &pbest[row]);
            for j in 0..d {
                let r1: f64 = rng.random();
                let r2: f64 = rng.random();
                let mut vj =
                    omega * vi[j] + c1 * r1 * (pi[j] - xi[j]) + c2 * r2 * (gbest[j] - xi[j]);
                vj = vj.clamp(-vmax[j], vmax[j]);
                let mut xj = xi[j] + vj;
                if xj < lower[j] {
                    xj = lower[j];
                    vj = 0.0;
                } else if xj > upper[j] {
                    xj = upper[j];
                    vj = 0.0;
                }
                xi[j] = xj;
                vi[j] = vj;
            }
        }
        evaluate_swarm(problem, &x, n, &mut raws)?;
        evaluations += n;
        iterations = t + 1;

        if problem.rescores() {
            for (s, r) in pbest_score.iter_mut().zip(&pbest_raw) {
                *s = problem.score(r);
            }
        }
        for i in 0..n {
            let s = problem.score(&raws[i]);
            cur_scores[i] = s;
            if s < pbest_score[i] {
                pbest_score[i] = s;
                pbest_raw[i] = raws[i];
                pbest[i * d..(i + 1) * d].copy_from_slice(&x[i * d..(i + 1) * d]);
            }
        }
        g = argmin(&pbest_score).unwrap_or(0);
        history.push(pbest_raw[g]);

        if cfg.n_stall > 0 && history.len() > cfg.n_stall {
            let old = problem.score(&history[history.len() - 1 - cfg.n_stall]);
            let improvement = old - pbest_score[g];
            // NaN-safe: an undefined improvement counts as a stall.
            if improvement.is_nan() || improvement < cfg.delta {
                stalled = true;
                break;
            }
        }
    }

    Ok(PsoOutcome {
        x: pbest[g * d..(g + 1) * d].to_vec(),
        raw: pbest_raw[g],
        fitness: pbest_score[g],
        iterations,
        evaluations,
        stalled,
    })
}

/// Convenience: minimise a scalar function `f` over `[lower, upper]`.
pub fn minimize<F>(
    f: F,
    lower: &[f64],
    upper: &[f64],
    warm: &[f64],
    cfg: &PsoConfig,
    intr: &dyn Interrupt,
) -> Result<PsoOutcome<f64>>
where
    F: Fn(&[f64]) -> f64 + Sync + Send,
{
    let mut p = FnProblem::new(lower.len(), cfg.parallel_threshold, f);
    optimize(&mut p, lower, upper, warm, cfg, intr)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::interrupt::Never;

    fn sphere(x: &[f64]) -> f64 {
        x.iter().map(|v| (v - 0.3) * (v - 0.3)).sum()
    }

    fn rosenbrock(x: &[f64]) -> f64 {
        x.windows(2)
            .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
            .sum()
    }

    #[test]
    fn sphere_converges() {
        let cfg = PsoConfig {
            delta: 1e-12,
            n_stall: 20,
            max_iter: 300,
            ..PsoConfig::default()
        };
        let lo = vec![-5.0; 5];
        let hi = vec![5.0; 5];
        let r = minimize(sphere, &lo, &hi, &[], &cfg, &Never).unwrap();
        assert!(r.fitness < 1e-6, "fitness {}", r.fitness);
        for v in &r.x {
            assert!((v - 0.3).abs() < 1e-3);
        }
        assert_eq!(r.evaluations, cfg.n_particles * (r.iterations + 1));
    }

    #[test]
    fn rosenbrock_2d_close() {
        let cfg = PsoConfig {
            omega_max: 0.9,
            omega_min: 0.4,
            delta: 0.0,
            n_stall: 0,
            max_iter: 400,
            ..PsoConfig::default()
        };
        let lo = vec![-2.0; 2];
        let hi = vec![2.0; 2];
        let r = minimize(rosenbrock, &lo, &hi, &[], &cfg, &Never).unwrap();
        assert!(r.fitness < 1e-4, "fitness {}", r.fitness);
        assert!((r.x[0] - 1.0).abs() < 0.05 && (r.x[1] - 1.0).abs() < 0.1);
    }

    #[test]
    fn adaptive_inertia_and_tvac_work() {
        for (inertia, coef) in [
            (Inertia::FitnessAdaptive, Coefficients::Constant),
            (
                Inertia::Linear,
                Coefficients::TimeVarying {
                    c1_final: 0.5,
                    c2_final: 2.5,
                },
            ),
        ] {
            let cfg = PsoConfig {
                inertia,
                coefficients: coef,
                delta: 1e-10,
                max_iter: 200,
                ..PsoConfig::default()
            };
            let lo = vec![-5.0; 4];
            let hi = vec![5.0; 4];
            let r = minimize(sphere, &lo, &hi, &[], &cfg, &Never).unwrap();
            assert!(r.fitness < 1e-4, "{inertia:?} {coef:?}: {}", r.fitness);
        }
    }

    #[test]
    fn stays_in_box_and_respects_minimum_on_boundary() {
        // Minimum at 0.3 lies outside [1, 2]: the optimum is the lower bound.
        let lo = vec![1.0; 3];
        let hi = vec![2.0; 3];
        let seen = std::sync::Mutex::new(Vec::new());
        let f = |x: &[f64]| {
            seen.lock().unwrap().extend_from_slice(x);
            sphere(x)
        };
        let r = minimize(f, &lo, &hi, &[], &PsoConfig::default(), &Never).unwrap();
        for v in seen.lock().unwrap().iter() {
            assert!((1.0..=2.0).contains(v));
        }
        for v in &r.x {
            assert!((v - 1.0).abs() < 1e-2, "{v}");
        }
    }

    #[test]
    fn warm_start_is_particle_zero() {
        let lo = vec![-1.0; 2];
        let hi = vec![1.0; 2];
        let cfg = PsoConfig {
            max_iter: 0,
            ..PsoConfig::default()
        };
        // The warm start sits at the optimum: with no iterations it must win.
        let r = minimize(sphere, &lo, &hi, &[0.3, 0.3], &cfg, &Never).unwrap();
        assert_eq!(r.x, vec![0.3, 0.3]);
        assert_eq!(r.iterations, 0);
        // Out-of-box warm starts are clipped.
        let r = minimize(
            |x: &[f64]| x[0] + x[1],
            &lo,
            &hi,
            &[-5.0, -5.0],
            &cfg,
            &Never,
        )
        .unwrap();
        assert_eq!(r.x, vec![-1.0, -1.0]);
    }

    #[test]
    fn deterministic_and_thread_independent() {
        let lo = vec![-2.0; 4];
        let hi = vec![2.0; 4];
        let cfg = PsoConfig::default();
        let a = minimize(rosenbrock, &lo, &hi, &[], &cfg, &Never).unwrap();
        let serial = PsoConfig {
            parallel_threshold: usize::MAX,
            ..cfg.clone()
        };
        let b = minimize(rosenbrock, &lo, &hi, &[], &serial, &Never).unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap();
        let c = pool
            .install(|| minimize(rosenbrock, &lo, &hi, &[], &cfg, &Never))
            .unwrap();
        assert_eq!(a.x, b.x);
        assert_eq!(a.x, c.x);
        assert_eq!(a.iterations, c.iterations);
        let other = PsoConfig {
            seed: 7,
            ..cfg.clone()
        };
        let d = minimize(rosenbrock, &lo, &hi, &[], &other, &Never).unwrap();
        assert_ne!(a.x, d.x);
    }

    #[test]
    fn stall_stops_early() {
        let lo = vec![-1.0; 2];
        let hi = vec![1.0; 2];
        let cfg = PsoConfig::default();
        // A constant function never improves: stop after exactly N_stall iterations.
        let r = minimize(|_x: &[f64]| 1.0, &lo, &hi, &[], &cfg, &Never).unwrap();
        assert!(r.stalled);
        assert_eq!(r.iterations, cfg.n_stall);
    }

    #[test]
    fn schedules() {
        let cfg = PsoConfig::default();
        assert!((cfg.omega_at(0) - 0.3).abs() < 1e-15);
        assert!((cfg.omega_at(50) - 0.2).abs() < 1e-15);
        assert!((cfg.omega_at(100) - 0.1).abs() < 1e-15);
        let tv = PsoConfig {
            coefficients: Coefficients::TimeVarying {
                c1_final: 0.5,
                c2_final: 2.5,
            },
            ..cfg
        };
        let (c1, c2) = tv.coefficients_at(50);
        assert!((c1 - 1.0).abs() < 1e-15 && (c2 - 2.0).abs() < 1e-15);
    }

    #[test]
    fn interrupt_and_bad_input() {
        let lo = vec![-1.0; 2];
        let hi = vec![1.0; 2];
        let stop = || true;
        let e = minimize(sphere, &lo, &hi, &[], &PsoConfig::default(), &stop).unwrap_err();
        assert_eq!(e, GdilError::Interrupted);
        assert!(minimize(sphere, &hi, &lo, &[], &PsoConfig::default(), &Never).is_err());
        assert!(minimize(sphere, &lo, &[1.0], &[], &PsoConfig::default(), &Never).is_err());
        assert!(
            minimize(
                sphere,
                &lo,
                &hi,
                &[f64::NAN, 0.0],
                &PsoConfig::default(),
                &Never
            )
            .is_err()
        );
        assert!(minimize(sphere, &lo, &hi, &[0.0], &PsoConfig::default(), &Never).is_err());
        let bad = PsoConfig {
            n_particles: 0,
            ..PsoConfig::default()
        };
        assert!(minimize(sphere, &lo, &hi, &[], &bad, &Never).is_err());
        let bad = PsoConfig {
            omega_min: 0.5,
            ..PsoConfig::default()
        };
        assert!(minimize(sphere, &lo, &hi, &[], &bad, &Never).is_err());
        // NaN objective values never become the global best.
        let r = minimize(
            |x: &[f64]| if x[0] > 0.0 { f64::NAN } else { sphere(x) },
            &lo,
            &hi,
            &[],
            &PsoConfig::default(),
            &Never,
        )
        .unwrap();
        assert!(r.fitness.is_finite());
    }
}
