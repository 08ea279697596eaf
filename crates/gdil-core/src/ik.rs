//! Damped-least-squares inverse kinematics (spec §3.5 "Configuration at a
//! candidate", §10 defaults: λ = 0.05, ≤ 300 iterations, 1e-4 m / 1e-3 rad).
//!
//! Each iteration, with the world-aligned end-effector Jacobian J (linear rows
//! first) and the error e = [p* − p; w·log(R* Rᵀ)]:
//! `Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e` (+ optional null-space pull
//! `(I − J⁺J) k (q_rest − q)` with the damped J⁺), scaled so that
//! max|Δq_i| ≤ `max_step` [ASSUMED], then `q ← clip(q + Δq, lower, upper)`
//! (joint limits enforced by clamping). The best iterate (smallest
//! position + weighted orientation error) is returned; `converged` says
//! whether it meets both tolerances. An unreachable target is not an error.

use nalgebra::{DMatrix, Isometry3, Matrix3, Matrix6, Rotation3, UnitQuaternion, Vector3, Vector6};
use rayon::prelude::*;

use crate::check;
use crate::error::{GdilError, Result};
use crate::interrupt::{Interrupt, Never};
use crate::kinematics::{Chain, PAR_THRESHOLD};

/// DLS options (spec §10 defaults).
#[derive(Debug, Clone, PartialEq)]
pub struct IkOptions {
    /// Damping λ (added as λ² I).
    pub damping: f64,
    /// Maximum number of updates.
    pub max_iter: usize,
    /// Position tolerance (m).
    pub pos_tol: f64,
    /// Orientation tolerance (rad, angle of R* Rᵀ).
    pub rot_tol: f64,
    /// Largest joint change per iteration (rad, infinity norm) [ASSUMED 0.2].
    pub max_step: f64,
    /// Weight of the orientation error (0 = position-only IK; the
    /// orientation tolerance is then ignored).
    pub rotation_weight: f64,
    /// Rest configuration for the null-space pull (`None` = no pull).
    pub rest: Option<Vec<f64>>,
    /// Gain of the null-space pull.
    pub null_gain: f64,
}

impl Default for IkOptions {
    fn default() -> Self {
        IkOptions {
            damping: 0.05,
            max_iter: 300,
            pos_tol: 1e-4,
            rot_tol: 1e-3,
            max_step: 0.2,
            rotation_weight: 1.0,
            rest: None,
            null_gain: 0.0,
        }
    }
}

/// IK outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct IkResult {
    /// Joint configuration (within the limits).
    pub q: Vec<f64>,
    /// Both tolerances met.
    pub converged: bool,
    /// ‖p* − p‖ (m).
    pub position_error: f64,
    /// Angle of R* Rᵀ (rad).
    pub orientation_error: f64,
    /// Updates performed.
    pub iterations: usize,
}

/// Rotation vector (axis·angle, angle in [0, π]) of a rotation matrix,
/// accurate for small angles (atan2 on the quaternion).
pub fn log_rotation(r: &Matrix3<f64>) -> Vector3<f64> {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    let (w, v) = (q.w, q.imag());
    let s = v.norm();
    if s == 0.0 {
        return Vector3::zeros();
    }
    let sign = if w < 0.0 { -1.0 } else { 1.0 };
    let angle = 2.0 * s.atan2(w.abs());
    v * (sign * angle / s)
}

impl IkOptions {
    pub(crate) fn validate(&self, dof: usize) -> Result<()> {
        let pos = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(GdilError::invalid(
                    name,
                    format!("must be finite and > 0, got {v}"),
                ))
            }
        };
        let nonneg = |name: &'static str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(GdilError::invalid(
                    name,
                    format!("must be finite and ≥ 0, got {v}"),
                ))
            }
        };
        nonneg("damping", self.damping)?;
        pos("pos_tol", self.pos_tol)?;
        pos("rot_tol", self.rot_tol)?;
        pos("max_step", self.max_step)?;
        nonneg("rotation_weight", self.rotation_weight)?;
        nonneg("null_gain", self.null_gain)?;
        if let Some(r) = &self.rest {
            if r.len() != dof {
                return Err(GdilError::Shape {
                    arg: "rest",
                    expected: format!("({dof},)"),
                    got: format!("{} values", r.len()),
                });
            }
            check::finite("rest", r)?;
        }
        Ok(())
    }
}

pub(crate) fn check_target(r: &Matrix3<f64>, p: &Vector3<f64>) -> Result<()> {
    if !r.iter().chain(p.iter()).all(|v| v.is_finite()) {
        return Err(GdilError::invalid("target", "contains NaN or inf"));
    }
    let err = (r.transpose() * r - Matrix3::identity()).abs().max();
    if err > 1e-6 || r.determinant() <= 0.0 {
        return Err(GdilError::invalid(
            "target",
            format!("the rotation block is not a rotation matrix (‖RᵀR − I‖max = {err:.3e})"),
        ));
    }
    Ok(())
}

/// DLS IK to the pose `target` from `q0` (clipped into the limits first).
pub fn ik_dls(
    chain: &Chain,
    target: &Isometry3<f64>,
    q0: &[f64],
    opts: &IkOptions,
) -> Result<IkResult> {
    let r = target.rotation.to_rotation_matrix().into_inner();
    ik_dls_parts(chain, &r, &target.translation.vector, q0, opts)
}

/// [`ik_dls`] with the target as rotation matrix + position.
pub fn ik_dls_parts(
    chain: &Chain,
    target_rot: &Matrix3<f64>,
    target_pos: &Vector3<f64>,
    q0: &[f64],
    opts: &IkOptions,
) -> Result<IkResult> {
    chain.check_q(q0)?;
    opts.validate(chain.dof())?;
    check_target(target_rot, target_pos)?;
    Ok(solve(chain, target_rot, target_pos, q0, opts))
}

/// One DLS solve without argument checks (callers validate `chain`, the
/// target and `o` first); shared by [`ik_batch_with`] and the path
/// continuations of [`crate::posture`].
pub(crate) fn solve(
    chain: &Chain,
    rt: &Matrix3<f64>,
    pt: &Vector3<f64>,
    q0: &[f64],
    o: &IkOptions,
) -> IkResult {
    let n = chain.dof();
    let (lo, hi) = (chain.lower(), chain.upper());
    let mut q: Vec<f64> = q0
        .iter()
        .enumerate()
        .map(|(i, &v)| v.clamp(lo[i], hi[i]))
        .collect();
    let mut jac = DMatrix::<f64>::zeros(6, n);
    let w = o.rotation_weight;
    let lam2 = o.damping * o.damping;
    let mut best = IkResult {
        q: q.clone(),
        converged: false,
        position_error: f64::INFINITY,
        orientation_error: f64::INFINITY,
        iterations: 0,
    };
    let mut best_score = f64::INFINITY;
    let mut jw = DMatrix::<f64>::zeros(6, n);
    for it in 0..=o.max_iter {
        // Pose and Jacobian only: the mass matrix is no part of the DLS step.
        let Ok(pose) = chain.pose_jacobian_into(&q, &mut jac) else {
            break;
        };
        let r = pose.rotation.to_rotation_matrix().into_inner();
        let ep = pt - pose.translation.vector;
        let er = log_rotation(&(rt * r.transpose()));
        let (pe, oe) = (ep.norm(), er.norm());
        let ok = pe < o.pos_tol && (w == 0.0 || oe < o.rot_tol);
        let score = pe + w * oe;
        if ok || score < best_score {
            best_score = score;
            best = IkResult {
                q: q.clone(),
                converged: ok,
                position_error: pe,
                orientation_error: oe,
                iterations: it,
            };
        }
        if ok || it == o.max_iter {
            break;
        }
        jw.copy_from(&jac);
        for c in 0..n {
            for rr in 3..6 {
                jw[(rr, c)] *= w;
            }
        }
        let e = Vector6::new(ep.x, ep.y, ep.z, w * er.x, w * er.y, w * er.z);
        let mut a = Matrix6::<f64>::zeros();
        for i in 0..6 {
            for j in 0..=i {
                let mut s = 0.0;
                for k in 0..n {
                    s += jw[(i, k)] * jw[(j, k)];
                }
                a[(i, j)] = s;
                a[(j, i)] = s;
            }
            a[(i, i)] += lam2.max(1e-12);
        }
        let Some(ch) = a.cholesky() else { break };
        let y = ch.solve(&e);
        let mut dq: Vec<f64> = (0..n)
            .map(|k| (0..6).map(|i| jw[(i, k)] * y[i]).sum())
            .collect();
        if let (Some(rest), true) = (&o.rest, o.null_gain > 0.0) {
            let z: Vec<f64> = (0..n).map(|k| o.null_gain * (rest[k] - q[k])).collect();
            let jz = Vector6::from_fn(|i, _| (0..n).map(|k| jw[(i, k)] * z[k]).sum());
            let yz = ch.solve(&jz);
            for k in 0..n {
                dq[k] += z[k] - (0..6).map(|i| jw[(i, k)] * yz[i]).sum::<f64>();
            }
        }
        let big = dq.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let scale = if big > o.max_step {
            o.max_step / big
        } else {
            1.0
        };
        for k in 0..n {
            q[k] = (q[k] + scale * dq[k]).clamp(lo[k], hi[k]);
        }
    }
    best
}

/// The number of row-major 4 × 4 poses in `targets` (n × 16 values).
fn n_targets(targets: &[f64]) -> Result<usize> {
    if !targets.len().is_multiple_of(16) {
        return Err(GdilError::Shape {
            arg: "target",
            expected: "(n, 4, 4)".into(),
            got: format!("{} values", targets.len()),
        });
    }
    Ok(targets.len() / 16)
}

/// Row-major n × 4 × 4 homogeneous poses as (rotation, position) pairs, each
/// checked to be finite and rigid (the error names the pose index).
pub(crate) fn parse_targets(targets: &[f64]) -> Result<Vec<(Matrix3<f64>, Vector3<f64>)>> {
    n_targets(targets)?;
    let parts: Vec<(Matrix3<f64>, Vector3<f64>)> = targets
        .chunks(16)
        .map(|t| {
            (
                Matrix3::new(t[0], t[1], t[2], t[4], t[5], t[6], t[8], t[9], t[10]),
                Vector3::new(t[3], t[7], t[11]),
            )
        })
        .collect();
    for (i, (r, p)) in parts.iter().enumerate() {
        check_target(r, p).map_err(|e| e.within(format_args!("pose {i}")))?;
    }
    Ok(parts)
}

/// Batched IK: `targets` n × 4 × 4 row-major homogeneous poses, `q0` either
/// one configuration (dof values, shared) or n × dof; parallel above
/// [`PAR_THRESHOLD`] targets.
pub fn ik_batch(
    chain: &Chain,
    targets: &[f64],
    q0: &[f64],
    opts: &IkOptions,
) -> Result<Vec<IkResult>> {
    ik_batch_with(chain, targets, q0, opts, &Never)
}

/// [`ik_batch`] polling `intr` before every target (Ctrl-C on long batches).
pub fn ik_batch_with(
    chain: &Chain,
    targets: &[f64],
    q0: &[f64],
    opts: &IkOptions,
    intr: &dyn Interrupt,
) -> Result<Vec<IkResult>> {
    let d = chain.dof();
    let n = n_targets(targets)?;
    if q0.len() != d && q0.len() != n * d {
        return Err(GdilError::Shape {
            arg: "q0",
            expected: format!("({d},) or ({n}, {d})"),
            got: format!("{} values", q0.len()),
        });
    }
    check::finite("q0", q0)?;
    opts.validate(d)?;
    let parts = parse_targets(targets)?;
    let seed = |i: usize| {
        if q0.len() == d {
            q0
        } else {
            &q0[i * d..(i + 1) * d]
        }
    };
    let run = |(i, (r, p)): (usize, &(Matrix3<f64>, Vector3<f64>))| {
        intr.check()?;
        Ok(solve(chain, r, p, seed(i), opts))
    };
    if n >= PAR_THRESHOLD / 8 {
        parts.par_iter().enumerate().map(run).collect()
    } else {
        parts.iter().enumerate().map(run).collect()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::kinematics::JointSpec;

    fn arm() -> Chain {
        // A 6-DoF spatial arm: z, y, y, z, y, z.
        let axes = [
            Vector3::z(),
            Vector3::y(),
            Vector3::y(),
            Vector3::z(),
            Vector3::y(),
            Vector3::z(),
        ];
        let offs = [0.3, 0.0, 0.4, 0.35, 0.0, 0.1];
        let joints = axes
            .iter()
            .zip(offs)
            .map(|(a, z)| JointSpec {
                rotation: Matrix3::identity(),
                translation: Vector3::new(0.0, 0.0, z),
                axis: *a,
                lower: -2.8,
                upper: 2.8,
                velocity_limit: 2.0,
                effort_limit: 50.0,
                mass: 1.0,
                com: Vector3::new(0.0, 0.0, 0.05),
                inertia: Matrix3::identity() * 0.01,
            })
            .collect();
        Chain::new(joints, Matrix3::identity(), Vector3::new(0.0, 0.0, 0.1)).unwrap()
    }

    #[test]
    fn log_rotation_roundtrip() {
        for v in [
            Vector3::new(0.1, -0.2, 0.3),
            Vector3::new(1e-9, 0.0, 0.0),
            Vector3::new(0.0, 3.0, 0.0),
        ] {
            let r = Rotation3::new(v).into_inner();
            assert!((log_rotation(&r) - v).norm() < 1e-12);
        }
    }

    #[test]
    fn converges_on_reachable_targets_and_respects_limits() {
        let ch = arm();
        let qs = [
            [0.3, 0.5, 0.8, -0.4, 0.7, 0.2],
            [-1.0, -0.3, 1.2, 0.9, -0.5, 1.5],
        ];
        for qt in qs {
            let target = ch.fk(&qt).unwrap();
            let q0: Vec<f64> = qt.iter().map(|v| v + 0.25).collect();
            let r = ik_dls(&ch, &target, &q0, &IkOptions::default()).unwrap();
            assert!(r.converged, "{r:?}");
            assert!(r.position_error < 1e-4 && r.orientation_error < 1e-3);
            let got = ch.fk(&r.q).unwrap();
            assert!((got.translation.vector - target.translation.vector).norm() < 1e-4);
            assert!(r.q.iter().zip(ch.lower()).all(|(q, l)| q >= l));
        }
        // Unreachable: best effort, not an error.
        let far = Isometry3::translation(5.0, 0.0, 0.0);
        let r = ik_dls(&ch, &far, &[0.0; 6], &IkOptions::default()).unwrap();
        assert!(!r.converged);
        assert!(r.q.iter().zip(ch.upper()).all(|(q, u)| q <= u));
        // Batch agrees with single solves.
        let t = ch.fk(&qs[0]).unwrap().to_homogeneous();
        let flat: Vec<f64> = (0..4)
            .flat_map(|i| (0..4).map(move |j| (i, j)))
            .map(|(i, j)| t[(i, j)])
            .collect();
        let b = ik_batch(&ch, &flat, &[0.5; 6], &IkOptions::default()).unwrap();
        let s = ik_dls(
            &ch,
            &ch.fk(&qs[0]).unwrap(),
            &[0.5; 6],
            &IkOptions::default(),
        )
        .unwrap();
        assert!((b[0].position_error - s.position_error).abs() < 1e-12);
    }

    #[test]
    fn bad_inputs() {
        let ch = arm();
        let t = Isometry3::identity();
        assert!(ik_dls(&ch, &t, &[0.0; 5], &IkOptions::default()).is_err());
        let o = IkOptions {
            damping: -1.0,
            ..IkOptions::default()
        };
        assert!(ik_dls(&ch, &t, &[0.0; 6], &o).is_err());
        let o = IkOptions {
            rest: Some(vec![0.0; 3]),
            ..IkOptions::default()
        };
        assert!(ik_dls(&ch, &t, &[0.0; 6], &o).is_err());
        let bad = Matrix3::new(1.0, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(
            ik_dls_parts(
                &ch,
                &bad,
                &Vector3::zeros(),
                &[0.0; 6],
                &IkOptions::default()
            )
            .is_err()
        );
    }
}
