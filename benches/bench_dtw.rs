//! DTW kernels (spec §4.2): distance, path, banded path, 6-demo alignment.

use std::hint::black_box;

use criterion::Criterion;
use gdil_core::dtw::{self, Metric};
use gdil_core::interrupt::Never;

/// A smooth deterministic 3-D-like series (n × d) with a phase per seed.
fn series(n: usize, d: usize, seed: u64) -> Vec<f64> {
    let ph = seed as f64 * 0.37;
    (0..n * d)
        .map(|idx| {
            let (i, k) = ((idx / d) as f64, (idx % d) as f64);
            (0.013 * i * (k + 1.0) + ph).sin() + 0.3 * (0.041 * i + k * ph).cos()
        })
        .collect()
}

pub fn benches(c: &mut Criterion) {
    let (n, d) = (1000, 3);
    let a = series(n, d, 1);
    let b = series(n, d, 2);
    let mut g = c.benchmark_group("dtw");
    g.bench_function("distance_1000x1000_d3_sqeuclidean", |bch| {
        bch.iter(|| {
            dtw::dtw_distance(
                black_box(&a),
                n,
                black_box(&b),
                n,
                d,
                None,
                Metric::SqEuclidean,
            )
        })
    });
    g.bench_function("distance_1000x1000_d3_euclidean", |bch| {
        bch.iter(|| {
            dtw::dtw_distance(
                black_box(&a),
                n,
                black_box(&b),
                n,
                d,
                None,
                Metric::Euclidean,
            )
        })
    });
    g.bench_function("path_1000x1000_d3_sqeuclidean", |bch| {
        bch.iter(|| {
            dtw::dtw(
                black_box(&a),
                n,
                black_box(&b),
                n,
                d,
                None,
                Metric::SqEuclidean,
            )
        })
    });
    g.bench_function("path_1000x1000_d3_window100", |bch| {
        bch.iter(|| {
            dtw::dtw(
                black_box(&a),
                n,
                black_box(&b),
                n,
                d,
                Some(100),
                Metric::Euclidean,
            )
        })
    });
    let demos: Vec<Vec<f64>> = (0..6).map(|k| series(n, d, 10 + k)).collect();
    let views: Vec<&[f64]> = demos.iter().map(Vec::as_slice).collect();
    g.bench_function("align_6x1000_d3", |bch| {
        bch.iter(|| {
            dtw::align(
                black_box(&views),
                d,
                Some(0),
                None,
                Metric::Euclidean,
                &Never,
            )
        })
    });
    g.finish();
}
