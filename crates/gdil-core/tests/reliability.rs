//! Regression tests for hostile inputs found by the property tests and the
//! fuzz targets (issue 7): every case must return `Err`, never panic, and
//! never return non-finite values.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use gdil_core::GdilError;
use gdil_core::dtw::{self, Metric};
use gdil_core::gmm::Gmm;
use gdil_core::gmr;

#[test]
fn dtw_overflowing_cost_is_a_numerical_error() {
    // (0.126 − 1.26e299)² overflows: must not return inf.
    let a = [0.125_730_22];
    let b = [1.257_302_21e299];
    for metric in [Metric::Euclidean, Metric::SqEuclidean] {
        let r = dtw::dtw(&a, 1, &b, 1, 1, None, metric);
        let r2 = dtw::dtw_distance(&a, 1, &b, 1, 1, None, metric);
        match (r, r2) {
            (Ok((d, _)), Ok(d2)) => assert!(d.is_finite() && d2.is_finite()),
            (Err(GdilError::Numerical(_)), Err(GdilError::Numerical(_))) => {}
            other => panic!("unexpected {other:?}"),
        }
    }
}

#[test]
fn gmm_far_query_is_a_numerical_error_not_nan() {
    let g = Gmm::new(vec![1.0], vec![0.0], vec![1.0], 1).unwrap();
    let x = [1e300];
    assert!(matches!(
        g.predict_proba(&x, 1),
        Err(GdilError::Numerical(_))
    ));
    assert!(matches!(
        g.score_samples(&x, 1),
        Err(GdilError::Numerical(_))
    ));
}

#[test]
fn gmr_far_query_is_finite_or_numerical_error() {
    let g = Gmm::new(vec![1.0], vec![0.0, 0.0], vec![1.0, 0.3, 0.3, 1.0], 2).unwrap();
    match gmr::predict(&g, &[1.257_302_21e299], 1, &[0], None) {
        Ok(p) => assert!(p.means.iter().all(|v| v.is_finite())),
        Err(GdilError::Numerical(_)) => {}
        Err(e) => panic!("unexpected {e:?}"),
    }
}

#[test]
fn dmp_tiny_tau_overflowing_acceleration_is_an_error() {
    use gdil_core::dmp::{Dmp, DmpConfig, ForcingModel, RolloutOptions};
    use gdil_core::interrupt::Never;
    let t = [0.0, 0.5, 1.0];
    let y = [0.125_730_22, -0.132_104_86, 0.640_422_65];
    let cfg = DmpConfig {
        n_basis: 2,
        forcing: ForcingModel::Gmr,
        n_gmm_components: 3,
        ..DmpConfig::default()
    };
    let dmp = Dmp::imitate(&t, &y, 1, 1, &cfg, &Never).unwrap();
    let opts = RolloutOptions {
        tau: Some(1e-300),
        dt: 0.002,
        ..RolloutOptions::default()
    };
    match dmp.rollout(&[0.1], &[0.6], &opts) {
        Ok(r) => assert!(r.ydd.iter().all(|v| v.is_finite())),
        Err(GdilError::Numerical(_)) => {}
        Err(e) => panic!("unexpected {e:?}"),
    }
}

#[test]
fn pose_target_far_away_is_rejected_not_inf() {
    // Fuzz crash (pose target): translation 1.36e163 made the position error inf.
    use gdil_core::pso::pose::pose_from_matrix;
    let mut m = [0.0; 16];
    m[0] = 1.0;
    m[5] = 1.0;
    m[10] = 1.0;
    m[15] = 1.0;
    m[3] = 1.359_554_105_909_868_3e163;
    assert!(matches!(
        pose_from_matrix("target", &m, 1e-6),
        Err(GdilError::InvalidInput { .. })
    ));
    m[3] = 0.5;
    assert!(pose_from_matrix("target", &m, 1e-6).is_ok());
}

#[test]
fn huge_direction_components_normalise_without_overflow() {
    use gdil_core::manipulability::unit_direction;
    use gdil_core::pso::pose;
    use nalgebra::Vector3;
    let u = unit_direction("direction", &Vector3::new(1e200, 1e200, 0.0)).unwrap();
    assert!((u.norm() - 1.0).abs() < 1e-12 && u.x > 0.7);
    let v = pose::unit_direction("direction", &[0.0, -1e300, 1e300]).unwrap();
    assert!((v.norm() - 1.0).abs() < 1e-12);
}

#[test]
fn chain_rejects_parameters_that_overflow_or_admit_no_q() {
    // Fuzz crashes (chain target): limits [inf, inf] made IK return q = [inf];
    // mass/com near 1e300 overflowed the mass matrix to inf.
    use gdil_core::kinematics::{Chain, JointSpec};
    use nalgebra::{Matrix3, Vector3};
    let good = JointSpec {
        rotation: Matrix3::identity(),
        translation: Vector3::new(0.0, 0.0, 0.1),
        axis: Vector3::z(),
        lower: -1.0,
        upper: 1.0,
        velocity_limit: 1.0,
        effort_limit: 1.0,
        mass: 1.0,
        com: Vector3::zeros(),
        inertia: Matrix3::identity() * 0.01,
    };
    let mk = |f: &dyn Fn(&mut JointSpec)| {
        let mut s = good.clone();
        f(&mut s);
        Chain::new(vec![s], Matrix3::identity(), Vector3::zeros())
    };
    assert!(mk(&|_| {}).is_ok());
    assert!(
        mk(&|s| {
            s.lower = f64::INFINITY;
            s.upper = f64::INFINITY;
        })
        .is_err()
    );
    assert!(mk(&|s| s.mass = 1e300).is_err());
    assert!(mk(&|s| s.com = Vector3::new(0.0, 0.0, 2.4727e10)).is_err());
    assert!(mk(&|s| s.inertia = Matrix3::identity() * 1e200).is_err());
}
