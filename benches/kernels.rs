//! criterion benches of every gdil-core kernel: `cargo bench`.
//! One module per concept (benches/bench_<concept>.rs), each exposing `benches`.

use criterion::{criterion_group, criterion_main};

mod bench_dmp;
mod bench_dtw;
mod bench_gmm;
mod bench_posture;
mod bench_pso;
mod bench_robot;
mod bench_self_motion;
mod bench_timing;

criterion_group! {
    name = kernels;
    config = criterion::Criterion::default().sample_size(20);
    targets = bench_gmm::benches, bench_dtw::benches, bench_dmp::benches, bench_robot::benches,
        bench_pso::benches, bench_self_motion::benches, bench_posture::benches,
        bench_timing::benches
}
criterion_main!(kernels);
