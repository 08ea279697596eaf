//! GMM fit by EM (20,000 3-D points, K = 4, 100 iterations; and the grasp
//! detector's planar fit: 2,300 2-D points, K = 8, 3 inits, tol 1e-4) and GMR
//! predict (100,000 queries, K = 10, 1 → 3 dims).

use std::hint::black_box;

use criterion::Criterion;
use gdil_core::gmm::{self, FitOptions, Gmm};
use gdil_core::gmr::{self, CovarianceKind};
use gdil_core::interrupt::Never;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Roughly normal points around `centres` (sum of 6 uniforms).
fn points(n: usize, d: usize, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut x = Vec::with_capacity(n * d);
    for i in 0..n {
        let c = (i % 4) as f64 * 3.0;
        for j in 0..d {
            let z: f64 = (0..6).map(|_| rng.random::<f64>()).sum::<f64>() - 3.0;
            x.push(c * (j as f64 + 1.0) * 0.5 + z);
        }
    }
    x
}

pub fn benches(c: &mut Criterion) {
    let (n, d) = (20_000, 3);
    let x = points(n, d, 1);
    let opts = FitOptions {
        n_components: 4,
        tol: 0.0,
        max_iter: 100,
        seed: 0,
        ..FitOptions::default()
    };
    c.bench_function("gmm_fit_20k_3d_k4_100it", |b| {
        b.iter(|| gmm::fit(black_box(&x), n, d, &opts, &Never))
    });

    // The K-loop's fit of a large object (issue 24's real frame): the footprint
    // of a 12 x 9 cm box with a notch, one point per 2 mm cell (2,339 points).
    let mut xy = Vec::new();
    for i in 0..60 {
        for j in 0..45 {
            let (u, v) = (i as f64 * 0.002, j as f64 * 0.002);
            if !(i > 40 && j > 25) {
                xy.extend_from_slice(&[0.4 + u + 0.0003 * (j % 3) as f64, -0.05 + v]);
            }
        }
    }
    let n2 = xy.len() / 2;
    let planar = FitOptions {
        n_components: 8,
        tol: 1e-4,
        max_iter: 200,
        n_init: 3,
        seed: 0,
        ..FitOptions::default()
    };
    c.bench_function("gmm_fit_planar_2d_k8_3init", |b| {
        b.iter(|| gmm::fit(black_box(&xy), n2, 2, &planar, &Never))
    });

    // GMR: a 4-D mixture (1 input → 3 outputs), K = 10, 100,000 queries.
    let k = 10;
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let weights = vec![0.1; k];
    let means: Vec<f64> = (0..k * 4).map(|_| rng.random::<f64>() * 4.0).collect();
    let mut covs = Vec::with_capacity(k * 16);
    for _ in 0..k {
        let a: Vec<f64> = (0..16).map(|_| rng.random::<f64>() - 0.5).collect();
        for i in 0..4 {
            for j in 0..4 {
                let mut v = if i == j { 0.1 } else { 0.0 };
                for q in 0..4 {
                    v += a[i * 4 + q] * a[j * 4 + q];
                }
                covs.push(v);
            }
        }
    }
    let g = Gmm::new(weights, means, covs, 4).unwrap_or_else(|e| unreachable!("{e}"));
    let q: Vec<f64> = (0..100_000).map(|i| i as f64 * 4e-5).collect();
    c.bench_function("gmr_predict_100k_k10_1to3", |b| {
        b.iter(|| gmr::predict(&g, black_box(&q), q.len(), &[0], None))
    });
    c.bench_function("gmr_predict_cov_100k_k10_1to3", |b| {
        b.iter(|| {
            gmr::predict(
                &g,
                black_box(&q),
                q.len(),
                &[0],
                Some(CovarianceKind::Total),
            )
        })
    });
}
