//! Robot kernels on the built-in Panda chain: single-configuration
//! FK + Jacobian + mass matrix + D (fixed-size and DMatrix paths), and a
//! batched 10,000-configuration evaluation (rayon).

use std::hint::black_box;

use criterion::{BatchSize, Criterion, Throughput};
use gdil_core::ik::{IkOptions, ik_dls};
use gdil_core::kinematics::Chain;
use gdil_core::manipulability::{self, DEFAULT_RCOND, Kind};
use gdil_core::panda;
use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_qs(chain: &Chain, n: usize, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (lo, hi) = (chain.lower(), chain.upper());
    (0..n * 7)
        .map(|i| {
            let u: f64 = rng.random();
            lo[i % 7] + u * (hi[i % 7] - lo[i % 7])
        })
        .collect()
}

pub fn benches(c: &mut Criterion) {
    let Ok(chain) = panda::chain() else { return };
    let qs = random_qs(&chain, 10_000, 1);
    let p = Vector3::new(0.3, -0.2, 0.9);
    let mut g = c.benchmark_group("robot");

    let mut k = 0usize;
    g.bench_function("fk_jac_mass_D_fixed7_single", |b| {
        b.iter(|| {
            k = (k + 1) % 10_000;
            let mut q = [0.0; 7];
            q.copy_from_slice(&qs[k * 7..k * 7 + 7]);
            let st = chain.evaluate_fixed_unchecked(black_box(&q));
            let d = manipulability::dynamic_state(&st, &p, DEFAULT_RCOND);
            black_box((st.translation, d))
        })
    });
    g.bench_function("fk_jac_mass_D_dmatrix_single", |b| {
        b.iter(|| {
            k = (k + 1) % 10_000;
            let q = &qs[k * 7..k * 7 + 7];
            let st = chain.evaluate(black_box(q)).ok();
            let d = st.as_ref().map(|s| {
                manipulability::dynamic(&s.jacobian.rows(0, 3), &s.mass, &p, DEFAULT_RCOND)
            });
            black_box(d)
        })
    });
    g.bench_function("fk_single", |b| {
        b.iter(|| {
            k = (k + 1) % 10_000;
            black_box(chain.fk_parts(black_box(&qs[k * 7..k * 7 + 7])).ok())
        })
    });
    g.throughput(Throughput::Elements(10_000));
    g.bench_function("evaluate_batch_D_10000", |b| {
        b.iter(|| {
            black_box(
                chain
                    .evaluate_batch(
                        &qs,
                        Some(&[0.3, -0.2, 0.9]),
                        Some(Kind::Dynamic),
                        DEFAULT_RCOND,
                    )
                    .ok(),
            )
        })
    });
    g.bench_function("manipulability_batch_10000", |b| {
        b.iter(|| {
            black_box(
                chain
                    .manipulability_batch(
                        &qs,
                        Some(&[0.3, -0.2, 0.9]),
                        Kind::Dynamic,
                        DEFAULT_RCOND,
                    )
                    .ok(),
            )
        })
    });
    g.throughput(Throughput::Elements(1));
    let target = chain.fk(&qs[0..7]).ok();
    let q0: Vec<f64> = qs[0..7].iter().map(|v| v + 0.2).collect();
    g.bench_function("ik_dls_single", |b| {
        b.iter_batched(
            || q0.clone(),
            |q0| {
                target
                    .as_ref()
                    .map(|t| ik_dls(&chain, t, &q0, &IkOptions::default()).ok())
            },
            BatchSize::SmallInput,
        )
    });
    g.finish();
}
