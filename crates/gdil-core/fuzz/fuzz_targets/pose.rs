#![no_main]
//! Waypoint pose optimiser (spec §4.8) on the Panda chain with arbitrary
//! targets (sometimes non-rigid), directions, warm starts and weights.
use gdil_core::interrupt::Never;
use gdil_core::panda;
use gdil_core::pso::pose::{PoseConfig, pose_from_matrix, solve_path};
use gdil_core_fuzz::{Bytes, all_finite};
use libfuzzer_sys::fuzz_target;
use nalgebra::Rotation3;

fuzz_target!(|data: &[u8]| {
    let Ok(arm) = panda::chain() else {
        return;
    };
    let mut b = Bytes::new(data);
    let n = b.upto(3);
    let mut mats = Vec::with_capacity(16 * n);
    for _ in 0..n {
        if b.upto(4) == 0 {
            mats.extend(b.vec(16));
        } else {
            let r = Rotation3::from_euler_angles(b.moderate(), b.moderate(), b.moderate());
            let t = [b.f64(), b.f64(), b.f64()];
            for i in 0..3 {
                for j in 0..3 {
                    mats.push(r[(i, j)]);
                }
                mats.push(t[i]);
            }
            mats.extend([0.0, 0.0, 0.0, 1.0]);
        }
    }
    let Ok(poses) = mats
        .chunks_exact(16)
        .map(|m| pose_from_matrix("target", m, 1e-6))
        .collect::<Result<Vec<_>, _>>()
    else {
        return;
    };
    let dirs = b.vec(3 * n);
    let n_q = if b.upto(5) == 0 { b.upto(8) } else { 7 };
    let q0 = b.vec(n_q);
    let mut cfg = PoseConfig::default();
    cfg.pso.n_particles = 1 + b.upto(10);
    cfg.pso.max_iter = b.upto(6);
    cfg.pso.seed = u64::from(b.u16());
    cfg.refine_steps = b.upto(5);
    cfg.null_space_steps = b.upto(3);
    if b.upto(3) == 0 {
        cfg.w_manipulability = b.f64();
        cfg.w_pose = b.f64();
        cfg.rotation_weight = b.f64();
        cfg.search_halfwidth = b.f64();
        cfg.rcond = b.f64();
    }
    if let Ok(sols) = solve_path(&arm, &poses, &dirs, &q0, &cfg, &Never) {
        assert_eq!(sols.len(), n);
        for s in &sols {
            assert!(all_finite(&s.q) && s.q.len() == 7);
            assert!(s.manipulability.is_finite() && s.manipulability >= 0.0);
            assert!(
                s.pose_error.is_finite(),
                "{s:?} poses={poses:?} dirs={dirs:?} q0={q0:?} cfg={cfg:?}"
            );
        }
    }
});
