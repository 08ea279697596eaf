//! A-PSO and the waypoint pose optimiser (spec §4.8): the objective of one
//! particle, one waypoint (80 particles, ≤ 100 iterations) and a 50-waypoint path.

use std::hint::black_box;

use criterion::Criterion;
use gdil_core::interrupt::Never;
use gdil_core::manipulability::Kind;
use gdil_core::pso::pose::{self, ArmModel, Pose, PoseConfig};
use gdil_core::pso::{self as apso, PsoConfig};
use nalgebra::Vector3;

const Q0: [f64; 7] = [0.1, -0.3, 0.05, -2.2, 0.05, 1.9, 0.7];

pub fn benches(c: &mut Criterion) {
    let Ok(chain) = gdil_core::panda::chain() else {
        return;
    };
    let mut g = c.benchmark_group("pso");
    let dir = Vector3::new(0.0, 0.0, -1.0);

    g.bench_function("objective_eval_panda", |b| {
        b.iter(|| chain.pose_and_manipulability(black_box(&Q0), &dir, Kind::Dynamic, 1e-6))
    });

    let cfg = PsoConfig {
        n_stall: 0,
        ..PsoConfig::default()
    };
    let (lo, hi) = (vec![-5.0; 7], vec![5.0; 7]);
    g.bench_function("minimize_sphere7_80x100", |b| {
        b.iter(|| {
            apso::minimize(
                |x: &[f64]| x.iter().map(|v| v * v).sum(),
                &lo,
                &hi,
                &[],
                &cfg,
                &Never,
            )
        })
    });

    let Ok((r, p)) = chain.fk_parts(&Q0) else {
        return;
    };
    let target = Pose {
        rotation: r,
        translation: p,
    };
    let q_prev: Vec<f64> = Q0
        .iter()
        .enumerate()
        .map(|(i, q)| q + 0.1 * (i as f64).sin())
        .collect();
    let def = PoseConfig::default();
    g.bench_function("waypoint_solve_default", |b| {
        b.iter(|| pose::solve(&chain, &target, &[0.0, 0.0, -1.0], &q_prev, &def, &Never))
    });
    let lit = PoseConfig::paper_literal();
    g.bench_function("waypoint_solve_paper_literal", |b| {
        b.iter(|| pose::solve(&chain, &target, &[0.0, 0.0, -1.0], &q_prev, &lit, &Never))
    });

    let targets: Vec<Pose> = (0..50)
        .map(|k| {
            let s = k as f64 / 49.0;
            Pose {
                rotation: r,
                translation: p + Vector3::new(0.08 * s, 0.06 * s, -0.1 * s),
            }
        })
        .collect();
    let dirs: Vec<f64> = (0..50).flat_map(|_| [0.08, 0.06, -0.1]).collect();
    g.sample_size(10);
    g.bench_function("path_50_default", |b| {
        b.iter(|| pose::solve_path(&chain, &targets, &dirs, &Q0, &def, &Never))
    });
    // The smooth stage 2 (issue 13): dynamic box + continuity term, 0.1 s between waypoints.
    let times: Vec<f64> = (0..50).map(|k| 0.1 * k as f64).collect();
    let smooth = PoseConfig {
        search_box: pose::SearchBox::dynamic(),
        continuity_weight: 1.0,
        velocity_limits: Some(vec![2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]),
        acceleration_limits: Some(vec![15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]),
        ..PoseConfig::default()
    };
    for (name, cfg) in [
        ("path_50_timed_fixed", &def),
        ("path_50_timed_dynamic", &smooth),
    ] {
        g.bench_function(name, |b| {
            b.iter(|| {
                pose::solve_path_timed(&chain, &targets, Some(&times), &dirs, &Q0, cfg, &Never)
            })
        });
    }
    g.finish();
}
