//! Segment self-motion optimiser: one 6-segment, 115-waypoint top-down
//! pick-and-place path on the Panda (default config: 80 particles, ≤ 100
//! iterations, a 25-point grid per waypoint), and the grid alone.

use std::hint::black_box;

use criterion::Criterion;
use gdil_core::interrupt::Never;
use gdil_core::kinematics::write_pose;
use gdil_core::self_motion::{self, SelfMotionConfig};
use nalgebra::{Matrix3, Vector3};

/// (targets n×4×4, directions n×3, phase n, segment starts): six straight
/// segments between the corners, top-down gripper.
pub fn pick_place_path() -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<usize>) {
    let corners = [
        [0.45, -0.2, 0.40],
        [0.45, -0.2, 0.20],
        [0.45, -0.2, 0.40],
        [0.50, 0.2, 0.40],
        [0.50, 0.2, 0.20],
        [0.50, 0.2, 0.40],
        [0.40, 0.0, 0.45],
    ];
    let lens = [20usize, 20, 20, 20, 20, 15];
    let r = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
    let (mut t, mut d, mut u, mut starts) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (j, &m) in lens.iter().enumerate() {
        starts.push(u.len());
        let a = Vector3::from(corners[j]);
        let b = Vector3::from(corners[j + 1]);
        let dir = (b - a).normalize();
        for i in 0..m {
            let s = i as f64 / (m - 1) as f64;
            let mut pose = [0.0; 16];
            write_pose(&r, &(a + (b - a) * s), &mut pose);
            t.extend_from_slice(&pose);
            d.extend_from_slice(dir.as_slice());
            u.push(s);
        }
    }
    (t, d, u, starts)
}

pub fn benches(c: &mut Criterion) {
    let Ok(chain) = gdil_core::panda::chain() else {
        return;
    };
    let (t, d, u, starts) = pick_place_path();
    let cfg = SelfMotionConfig::default();
    let q0 = gdil_core::panda::Q_HOME;
    let mut g = c.benchmark_group("self_motion");
    g.sample_size(10);
    g.bench_function("path_115_6seg_default", |b| {
        b.iter(|| {
            self_motion::solve_path(&chain, black_box(&t), &d, &q0, &u, &starts, &cfg, &Never)
        })
    });
    if let Ok(sol) = self_motion::solve_path(&chain, &t, &d, &q0, &u, &starts, &cfg, &Never) {
        g.bench_function("grid_115_default", |b| {
            b.iter(|| self_motion::grid(&chain, black_box(&t), &d, &sol.nominal, &cfg, &Never))
        });
    }
    g.finish();
}
