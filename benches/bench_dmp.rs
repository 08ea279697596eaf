//! DMP fit + rollout (spec §4.3–4.7): a 1,000-step 3-D segment, 50 kernels.
//! Target (issue 4): under 2 ms for fit + rollout with the paper's GMR forcing
//! path. The rollout covers the 1,000 steps of τ (`settle = 0`, the same span
//! as the peers in `compare_dmp.py`); `gmr-allsamples` runs EM on every
//! sample (`gmm_max_samples = 0`, the pre-cap behaviour) for comparison.

use std::hint::black_box;

use criterion::Criterion;
use gdil_core::dmp::{Dmp, DmpConfig, ForcingModel, RolloutOptions};
use gdil_core::interrupt::Never;
use gdil_core::lwr::{Basis, fit_lstsq, fit_lwr};

/// One minimum-jerk reach with a lateral arc: t (1000,), y (1000 × 3), 2 s.
pub fn demo(n: usize) -> (Vec<f64>, Vec<f64>) {
    let dur = 2.0;
    let t: Vec<f64> = (0..n).map(|k| dur * k as f64 / (n - 1) as f64).collect();
    let (a, b) = ([0.4, -0.2, 0.35], [0.55, 0.15, 0.12]);
    let mut y = Vec::with_capacity(n * 3);
    for &tk in &t {
        let x = tk / dur;
        let s = 10.0 * x.powi(3) - 15.0 * x.powi(4) + 6.0 * x.powi(5);
        let arc = 0.04 * (std::f64::consts::PI * x).sin().powi(2);
        for j in 0..3 {
            y.push(a[j] + (b[j] - a[j]) * s + if j == 2 { arc } else { 0.0 });
        }
    }
    (t, y)
}

pub fn benches(c: &mut Criterion) {
    let (t, y) = demo(1000);
    let start = [y[0], y[1], y[2]];
    let goal = [y[2997], y[2998], y[2999]];
    // dt = 2 ms ⇒ 1,001 samples over τ = 2 s (no settling tail).
    let opts = RolloutOptions {
        settle: 0.0,
        ..RolloutOptions::default()
    };
    let cap = DmpConfig::default().gmm_max_samples;
    for (name, forcing, max_samples) in [
        ("lwr", ForcingModel::Lwr, cap),
        ("gmr", ForcingModel::Gmr, cap),
        ("gmr-allsamples", ForcingModel::Gmr, 0),
    ] {
        let cfg = DmpConfig {
            n_basis: 50,
            forcing,
            gmm_max_samples: max_samples,
            ..DmpConfig::default()
        };
        if Dmp::imitate(&t, &y, 1, 3, &cfg, &Never).is_err() {
            continue; // GMR forcing not built in
        }
        c.bench_function(&format!("dmp/fit+rollout/{name}/T1000_d3_nb50"), |b| {
            b.iter(|| {
                let dmp = Dmp::imitate(black_box(&t), black_box(&y), 1, 3, &cfg, &Never);
                dmp.and_then(|d| d.rollout(&start, &goal, &opts))
            })
        });
    }
    let cfg = DmpConfig {
        n_basis: 50,
        forcing: ForcingModel::Lwr,
        ..DmpConfig::default()
    };
    if let Ok(dmp) = Dmp::imitate(&t, &y, 1, 3, &cfg, &Never) {
        c.bench_function("dmp/rollout/T1000_d3_nb50", |b| {
            b.iter(|| dmp.rollout(black_box(&start), black_box(&goal), &opts))
        });
    }
    // The two weight fits alone (Eq. 50 and the least-squares option, the
    // core's one QR): 1,000 phase samples, 50 kernels, 3 dimensions.
    let Ok(basis) = Basis::new(50, 100f64.ln()) else {
        return;
    };
    let phase: Vec<f64> = (0..1000).map(|k| (-4.6 * k as f64 / 999.0).exp()).collect();
    let amp = [0.15, 0.35, -0.23];
    let f: Vec<f64> = y.iter().map(|v| 40.0 * v).collect();
    c.bench_function("lwr/fit_lwr/T1000_d3_nb50", |b| {
        b.iter(|| fit_lwr(&basis, black_box(&phase), black_box(&f), &amp))
    });
    c.bench_function("lwr/fit_lstsq/T1000_d3_nb50", |b| {
        b.iter(|| fit_lstsq(&basis, black_box(&phase), black_box(&f), &amp, 1e-10))
    });
}
