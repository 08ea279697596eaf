//! The joint curve's limit check (issue 23): a 3-piece quintic B-spline curve of
//! a 7-joint arm, 15 s long, checked at 1 kHz (velocity, acceleration, jerk).

use std::hint::black_box;

use criterion::Criterion;
use gdil_core::timing::{self, Curve, Piece};

/// A clamped quintic on [a, b] with `n` coefficients per joint (7 joints).
fn piece(a: f64, b: f64, n: usize, seed: usize) -> (Vec<f64>, Vec<f64>) {
    let k = 5;
    let mut t = vec![a; k + 1];
    for i in 1..n - k {
        t.push(a + (b - a) * i as f64 / (n - k) as f64);
    }
    t.extend(vec![b; k + 1]);
    let c = (0..n * 7)
        .map(|i| (((i + seed) * 37) % 101) as f64 * 0.01 - 0.5)
        .collect();
    (t, c)
}

pub fn benches(c: &mut Criterion) {
    let parts = [
        piece(0.0, 5.0, 40, 1),
        piece(5.0, 11.0, 45, 2),
        piece(11.0, 15.0, 30, 3),
    ];
    let curve = Curve {
        pieces: parts
            .iter()
            .map(|(t, c)| Piece {
                knots: t,
                coefs: c,
                degree: 5,
            })
            .collect(),
        starts: vec![0.0, 5.0, 11.0],
        span: (0.0, 15.0),
        dof: 7,
    };
    let ts: Vec<f64> = (0..=15_000).map(|i| i as f64 / 1000.0).collect();
    let (v, a, j) = ([2.0; 7], [10.0; 7], [5000.0; 7]);
    let mut g = c.benchmark_group("timing");
    g.bench_function("limit_ratios_3x_quintic_7dof_15k", |b| {
        b.iter(|| timing::limit_ratios(&curve, black_box(&ts), [&v, &a, &j]))
    });
    g.finish();
}
