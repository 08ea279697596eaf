//! Start-posture scores (the loop's look posture, issue 23): 31 starts along
//! the self-motion manifold of a look-out pose, scored by three 115-waypoint
//! tasks with the early exit and a 30-iteration cap, against the former
//! scheme (one batched IK per waypoint over every start, every start to the
//! end of every task, 300 iterations).

use std::hint::black_box;

use criterion::Criterion;
use gdil_core::ik::{IkOptions, ik_batch};
use gdil_core::interrupt::Never;
use gdil_core::manipulability::Kind;
use gdil_core::posture::{self, PostureOptions, TaskPath};
use gdil_core::self_motion::{self, SelfMotionConfig};

use crate::bench_self_motion::pick_place_path;

/// Every second point of a ±3 rad self-motion trace through the IK solution
/// of `pose` (the candidates of the look-posture search).
fn candidates(chain: &gdil_core::kinematics::Chain, pose: &[f64]) -> Vec<f64> {
    let q0 = gdil_core::panda::Q_HOME;
    let Ok(r) = ik_batch(chain, pose, &q0, &IkOptions::default()) else {
        return Vec::new();
    };
    let cfg = SelfMotionConfig {
        steps: 30,
        ..SelfMotionConfig::default()
    };
    let Ok(g) = self_motion::grid(chain, pose, &[0.0, 0.0, 1.0], &r[0].q, &cfg, &Never) else {
        return Vec::new();
    };
    (0..cfg.width())
        .step_by(2)
        .filter(|&j| g.valid[j])
        .flat_map(|j| g.q[7 * j..7 * j + 7].to_vec())
        .collect()
}

/// The former scheme: per waypoint one batched IK over every start; D of every row.
fn per_waypoint(chain: &gdil_core::kinematics::Chain, t: &[f64], d: &[f64], starts: &[f64]) {
    let c = starts.len() / 7;
    let mut q = starts.to_vec();
    for _task in 0..3 {
        let mut rows = Vec::with_capacity(t.len() / 16 * starts.len());
        for w in 0..t.len() / 16 {
            let tw = &t[16 * w..16 * w + 16];
            let targets: Vec<f64> = (0..c).flat_map(|_| tw.iter().copied()).collect();
            if let Ok(r) = ik_batch(chain, &targets, &q, &IkOptions::default()) {
                q = r.iter().flat_map(|x| x.q.clone()).collect();
                rows.extend_from_slice(&q);
            }
        }
        let dirs: Vec<f64> = (0..c).flat_map(|_| d.iter().copied()).collect();
        let _ = chain.manipulability_batch(&rows, Some(&dirs), Kind::Dynamic, 1e-6);
        q = starts.to_vec();
    }
}

pub fn benches(c: &mut Criterion) {
    let Ok(chain) = gdil_core::panda::chain() else {
        return;
    };
    let (t, d, _, _) = pick_place_path();
    let starts = candidates(&chain, &t[..16]);
    if starts.is_empty() {
        return;
    }
    let task = TaskPath {
        targets: &t,
        directions: &d,
    };
    let tasks = [task, task, task];
    let opts = PostureOptions {
        ik: IkOptions {
            max_iter: 30,
            ..IkOptions::default()
        },
        ..PostureOptions::default()
    };
    let mut g = c.benchmark_group("posture");
    g.sample_size(10);
    let n = starts.len() / 7;
    g.bench_function(format!("score_starts_{n}x3x115"), |b| {
        b.iter(|| posture::score_starts(&chain, &tasks, black_box(&starts), &opts, &Never))
    });
    g.bench_function(format!("per_waypoint_ik_{n}x3x115"), |b| {
        b.iter(|| per_waypoint(&chain, &t, &d, black_box(&starts)))
    });
    g.finish();
}
