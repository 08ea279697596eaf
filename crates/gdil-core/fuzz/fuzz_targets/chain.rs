#![no_main]
//! Serial chain from arbitrary joint parameters: FK, Jacobian, CRBA,
//! manipulability and DLS IK.
use gdil_core::ik::{IkOptions, ik_dls};
use gdil_core::kinematics::{Chain, JointSpec};
use gdil_core::manipulability::Kind;
use gdil_core_fuzz::{Bytes, all_finite};
use libfuzzer_sys::fuzz_target;
use nalgebra::{Matrix3, Rotation3, Vector3};

fn rot(b: &mut Bytes) -> Matrix3<f64> {
    if b.upto(5) == 0 {
        Matrix3::from_iterator(b.vec(9))
    } else {
        Rotation3::from_euler_angles(b.moderate(), b.moderate(), b.moderate()).into_inner()
    }
}

fn vec3(b: &mut Bytes) -> Vector3<f64> {
    Vector3::new(b.f64(), b.f64(), b.f64())
}

fuzz_target!(|data: &[u8]| {
    let mut b = Bytes::new(data);
    let n = b.upto(9);
    let joints: Vec<JointSpec> = (0..n)
        .map(|_| {
            let axis = if b.bool() {
                vec3(&mut b)
            } else {
                [Vector3::x(), Vector3::y(), Vector3::z()][b.upto(2)]
            };
            let lower = b.f64();
            let upper = if b.bool() { b.f64() } else { lower.abs() + 1.0 };
            let a = Matrix3::from_iterator(b.vec(9));
            JointSpec {
                rotation: rot(&mut b),
                translation: vec3(&mut b),
                axis,
                lower,
                upper,
                velocity_limit: b.f64(),
                effort_limit: b.f64(),
                mass: b.f64(),
                com: vec3(&mut b),
                inertia: if b.bool() { a } else { a * a.transpose() },
            }
        })
        .collect();
    let ee_r = rot(&mut b);
    let ee_t = vec3(&mut b);
    let Ok(chain) = Chain::new(joints, ee_r, ee_t) else {
        return;
    };
    let dof = chain.dof();
    let batch = b.upto(3);
    let n_q = batch * dof + usize::from(b.upto(4) == 0);
    let qs = b.vec(n_q);
    if let Ok(v) = chain.fk_batch(&qs) {
        assert!(all_finite(&v));
    }
    if let Ok(v) = chain.jacobian_batch(&qs) {
        assert!(all_finite(&v));
    }
    if let Ok(v) = chain.mass_matrix_batch(&qs) {
        assert!(all_finite(&v));
    }
    let dirs = if b.bool() {
        Some(b.vec(batch * 3))
    } else {
        None
    };
    let kind = [Kind::Dynamic, Kind::Yoshikawa, Kind::Chiacchio][b.upto(2)];
    let rcond = if b.bool() { 1e-10 } else { b.f64() };
    if let Ok(v) = chain.manipulability_batch(&qs, dirs.as_deref(), kind, rcond) {
        assert!(v.iter().all(|x| x.is_finite() && *x >= 0.0), "{v:?}");
    }
    let q1 = b.vec(dof);
    if let Ok(s) = chain.evaluate(&q1) {
        assert!(s.jacobian.iter().all(|x| x.is_finite()));
        assert!(s.mass.iter().all(|x| x.is_finite()));
        let target = s.pose;
        let opts = IkOptions {
            max_iter: b.upto(30),
            damping: if b.bool() { 0.05 } else { b.f64() },
            ..IkOptions::default()
        };
        let q0 = b.vec(dof);
        if let Ok(r) = ik_dls(&chain, &target, &q0, &opts) {
            assert!(
                all_finite(&r.q),
                "{r:?} q0={q0:?} q1={q1:?} opts={opts:?} chain={chain:?}"
            );
        }
    }
});
