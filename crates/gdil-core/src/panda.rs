//! A built-in copy of the Franka Panda chain, for Rust tests and benches.
//!
//! The numbers are pinocchio's reduced model of `example-robot-data`'s
//! `panda.urdf` (seven arm joints; hand and both fingers rigidly attached,
//! fingers fully open at 0.04 m each; end effector `panda_hand_tcp`), dumped
//! from `gdil.robots.panda().model`. Python code should use
//! `gdil.robots.panda()`, which reads the installed URDF.

use nalgebra::{Matrix3, Vector3};

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

use crate::error::Result;
use crate::kinematics::{Chain, JointSpec};

/// Panda "ready" pose: [0, -π/4, 0, -3π/4, 0, π/2, π/4], the same values as
/// `gdil.robot.franka.PANDA_Q_HOME` and the MuJoCo scene's home.
pub const Q_HOME: [f64; 7] = [
    0.0,
    -FRAC_PI_4,
    0.0,
    -3.0 * FRAC_PI_4,
    0.0,
    FRAC_PI_2,
    FRAC_PI_4,
];

// (rotation 9, translation 3, lower, upper, velocity, effort, mass, com 3, inertia 9)
#[rustfmt::skip]
const PANDA: [[f64; 29]; 7] = [
    [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.333, -2.8973, 2.8973, 2.175, 87.0, 4.970684, 0.003875, 0.002081, -0.04762, 0.70337, -0.000139, 0.006772, -0.000139, 0.70661, 0.019169, 0.006772, 0.019169, 0.009117],
    [1.0, 0.0, 0.0, 0.0, 2.220446049250313e-16, 1.0, 0.0, -1.0, 2.220446049250313e-16, 0.0, 0.0, 0.0, -1.7628, 1.7628, 2.175, 87.0, 0.646926, -0.003141, -0.02872, 0.003495, 0.007962, -0.003925, 0.010254, -0.003925, 0.02811, 0.000704, 0.010254, 0.000704, 0.025995],
    [1.0, 0.0, 0.0, 0.0, 2.220446049250313e-16, -1.0, 0.0, 1.0, 2.220446049250313e-16, 0.0, -0.316, 0.0, -2.8973, 2.8973, 2.175, 87.0, 3.228604, 0.027518, 0.039252, -0.066502, 0.037242, -0.004761, -0.011396, -0.004761, 0.036155, -0.012805, -0.011396, -0.012805, 0.01083],
    [1.0, 0.0, 0.0, 0.0, 2.220446049250313e-16, -1.0, 0.0, 1.0, 2.220446049250313e-16, 0.0825, 0.0, 0.0, -3.0718, -0.0698, 2.175, 87.0, 3.587895, -0.05316999999999998, 0.10441899999999996, 0.02745399999999999, 0.025853, 0.007796, -0.001332, 0.007796, 0.019552, 0.008641, -0.001332, 0.008641, 0.028323],
    [1.0, 0.0, 0.0, 0.0, 2.220446049250313e-16, 1.0, 0.0, -1.0, 2.220446049250313e-16, -0.0825, 0.384, 0.0, -2.8973, 2.8973, 2.61, 12.0, 1.225946, -0.011953, 0.041065, -0.038437, 0.035549, -0.002117, -0.004037, -0.002117, 0.029474, 0.000229, -0.004037, 0.000229, 0.008627],
    [1.0, 0.0, 0.0, 0.0, 2.220446049250313e-16, -1.0, 0.0, 1.0, 2.220446049250313e-16, 0.0, 0.0, 0.0, -0.0175, 3.7525, 2.61, 12.0, 1.666555, 0.060149, -0.014117, -0.010517, 0.0019640000000000005, 0.000109, -0.001158, 0.000109, 0.004354, 0.000341, -0.001158, 0.000341, 0.005433],
    [1.0, 0.0, 0.0, 0.0, 2.220446049250313e-16, -1.0, 0.0, 1.0, 2.220446049250313e-16, 0.088, 0.0, 0.0, -2.8973, 2.8973, 2.61, 12.0, 1.4955219999999998, 0.0017208742976286579, 0.0013603544171612299, 0.1004852811486558, 0.01655385371263463, 0.00037089229711917773, -0.0007066957106145018, 0.00037089229711917773, 0.014131248642161838, -0.001051105327046708, -0.0007066957106145018, -0.001051105327046708, 0.006724955556640956],
];
#[rustfmt::skip]
#[allow(clippy::approx_constant)] // bit-exact dump of pinocchio's placement
const PANDA_EE: [f64; 12] = [0.7071067811865475, 0.7071067811865476, 0.0, -0.7071067811865476, 0.7071067811865475, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.2104];

/// The Panda chain (7 joints).
pub fn chain() -> Result<Chain> {
    let joints = PANDA
        .iter()
        .map(|r| JointSpec {
            rotation: Matrix3::from_row_slice(&r[0..9]),
            translation: Vector3::new(r[9], r[10], r[11]),
            axis: Vector3::z(),
            lower: r[12],
            upper: r[13],
            velocity_limit: r[14],
            effort_limit: r[15],
            mass: r[16],
            com: Vector3::new(r[17], r[18], r[19]),
            inertia: Matrix3::from_row_slice(&r[20..29]),
        })
        .collect();
    let ee_rot = Matrix3::from_row_slice(&PANDA_EE[0..9]);
    let ee_trans = Vector3::new(PANDA_EE[9], PANDA_EE[10], PANDA_EE[11]);
    Chain::new(joints, ee_rot, ee_trans)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;

    #[test]
    fn panda_is_valid_and_matches_pinocchio_home_pose() {
        let c = chain().unwrap();
        assert_eq!(c.dof(), 7);
        let st = c.evaluate_fixed(&Q_HOME).unwrap();
        // pinocchio: oMf[panda_hand_tcp].translation at q_home.
        assert!((st.translation - Vector3::new(0.306_890_567, 0.0, 0.486_882_052)).norm() < 1e-7);
        assert!(st.mass.cholesky().is_some());
    }
}
