//! Start postures of an arm scored by the nominal tasks that start there (the
//! look posture of the GD-IL loop, issue 23).
//!
//! A start configuration `q_s` is followed through the waypoint poses of each
//! nominal task by the damped-least-squares continuation
//! `q_i = ik_dls(T_i, q_{i−1})`, `q_{−1} = q_s`: exactly the loop of
//! [`crate::ik::ik_dls`] that the no-optimiser ablation executes, each
//! waypoint warm-started from the previous one. A start is **refused** at the
//! first waypoint of any task where
//!
//! - the DLS does not converge within `ik.max_iter` iterations (a continuation
//!   with small steps converges in 2–5; a start that needs many more is
//!   diverging into a joint limit or a singularity), or
//! - the configuration comes closer than `limit_margin` to a joint limit,
//!
//! and its continuation stops there (early exit: the rest of its waypoints
//! and tasks cost nothing). Of a start that passes, D (Eq. 26, or the
//! configured [`Kind`]) is returned at every waypoint of the **first** task,
//! whose mean D ranks the starts; every other task only has to have some
//! D > 0 (its mean D is then > 0), checked waypoint by waypoint up to the
//! first positive one. A start whose first task has D = 0 everywhere is
//! refused too.
//!
//! Every value is the one the per-waypoint batched [`crate::ik::ik_batch`]
//! and [`Chain::manipulability_batch`] give for the same start, bit for bit:
//! the early exit only skips work whose result could not change a score.
//!
//! **Determinism.** Starts are independent (rayon over starts), so the result
//! does not depend on the number of threads.

use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

use crate::check;
use crate::error::{GdilError, Result};
use crate::ik::{IkOptions, parse_targets, solve};
use crate::interrupt::Interrupt;
use crate::kinematics::Chain;
use crate::manipulability::{Kind, unit_direction};

/// One nominal task: its waypoint poses and the directions p of D.
#[derive(Debug, Clone, Copy)]
pub struct TaskPath<'a> {
    /// n × 4 × 4 row-major homogeneous poses (n ≥ 1).
    pub targets: &'a [f64],
    /// n × 3 directions (non-zero) of D at the waypoints.
    pub directions: &'a [f64],
}

/// Settings of [`score_starts`].
#[derive(Debug, Clone, PartialEq)]
pub struct PostureOptions {
    /// DLS options of every waypoint; `max_iter` is the refusal cap.
    pub ik: IkOptions,
    /// A waypoint configuration must keep this far (rad) inside the joint limits.
    pub limit_margin: f64,
    /// Manipulability measure of the score (default D of Eq. 26).
    pub kind: Kind,
    /// Relative singular-value cutoff of the manipulability.
    pub rcond: f64,
}

impl Default for PostureOptions {
    fn default() -> Self {
        PostureOptions {
            ik: IkOptions::default(),
            limit_margin: 0.05,
            kind: Kind::Dynamic,
            rcond: crate::manipulability::DEFAULT_RCOND,
        }
    }
}

/// Why a start was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// The DLS did not converge within `ik.max_iter` iterations.
    NotConverged,
    /// The configuration came closer than `limit_margin` to a joint limit.
    NearLimit,
    /// D = 0 at every waypoint of the task.
    NoManipulability,
}

/// Where and why a start was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Refused {
    pub reason: Refusal,
    /// Index of the task.
    pub task: usize,
    /// Index of the waypoint within the task (its last one for
    /// [`Refusal::NoManipulability`]).
    pub waypoint: usize,
}

/// The score of one start.
#[derive(Debug, Clone, PartialEq)]
pub struct StartScore {
    /// `None` when every task passed.
    pub refused: Option<Refused>,
    /// D at every waypoint of the first task (empty when refused).
    pub manipulability: Vec<f64>,
    /// DLS iterations spent on this start (a solve that does not converge
    /// counts `ik.max_iter`).
    pub iterations: usize,
    /// Waypoint solves run.
    pub solves: usize,
}

/// A task's checked poses and directions.
struct Task {
    poses: Vec<(Matrix3<f64>, Vector3<f64>)>,
    directions: Vec<f64>,
}

fn check_tasks(tasks: &[TaskPath<'_>], kind: Kind) -> Result<Vec<Task>> {
    if tasks.is_empty() {
        return Err(GdilError::invalid("tasks", "give at least one task"));
    }
    tasks
        .iter()
        .enumerate()
        .map(|(k, t)| {
            let poses = parse_targets(t.targets).map_err(|e| e.within(format_args!("task {k}")))?;
            let n = poses.len();
            if n == 0 {
                return Err(GdilError::invalid(
                    "targets",
                    format!("task {k}: has no waypoint"),
                ));
            }
            if t.directions.len() != 3 * n {
                return Err(GdilError::Shape {
                    arg: "directions",
                    expected: format!("({n}, 3) in task {k}"),
                    got: format!("{} values", t.directions.len()),
                });
            }
            check::finite("directions", t.directions)?;
            if kind != Kind::Yoshikawa {
                for (w, p) in t.directions.chunks(3).enumerate() {
                    unit_direction("directions", &Vector3::new(p[0], p[1], p[2]))
                        .map_err(|e| at(e, k, w))?;
                }
            }
            Ok(Task {
                poses,
                directions: t.directions.to_vec(),
            })
        })
        .collect()
}

/// `e` about waypoint `w` of task `k`.
fn at(e: GdilError, k: usize, w: usize) -> GdilError {
    e.within(format_args!("task {k}, waypoint {w}"))
}

impl PostureOptions {
    fn validate(&self, dof: usize) -> Result<()> {
        self.ik.validate(dof)?;
        for (name, v) in [("limit_margin", self.limit_margin), ("rcond", self.rcond)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(GdilError::invalid(
                    name,
                    format!("must be finite and ≥ 0, got {v}"),
                ));
            }
        }
        Ok(())
    }
}

/// Score every start of `starts` (c × dof, row-major) by `tasks` (module docs).
///
/// Errors: shapes, non-finite values, a non-rigid target or a zero direction
/// (naming the task and the waypoint), invalid options; `Interrupted` when
/// `intr` asks to stop.
pub fn score_starts(
    chain: &Chain,
    tasks: &[TaskPath<'_>],
    starts: &[f64],
    opts: &PostureOptions,
    intr: &dyn Interrupt,
) -> Result<Vec<StartScore>> {
    let d = chain.dof();
    opts.validate(d)?;
    let tasks = check_tasks(tasks, opts.kind)?;
    let c = chain.check_batch(starts).map_err(|e| match e {
        GdilError::Shape { expected, got, .. } => GdilError::Shape {
            arg: "starts",
            expected,
            got,
        },
        GdilError::NonFinite { index, .. } => GdilError::NonFinite {
            arg: "starts",
            index,
        },
        other => other,
    })?;
    (0..c)
        .into_par_iter()
        .map(|i| score_one(chain, &tasks, &starts[i * d..(i + 1) * d], opts, intr))
        .collect()
}

/// The DLS continuation of one task from `q0` (module docs): the
/// configurations, or where it was refused; adds to `iterations`/`solves`.
fn follow(
    chain: &Chain,
    task: &Task,
    q0: &[f64],
    opts: &PostureOptions,
    tally: &mut (usize, usize),
) -> std::result::Result<Vec<f64>, (Refusal, usize)> {
    let (lo, hi) = (chain.lower(), chain.upper());
    let m = opts.limit_margin;
    let d = chain.dof();
    let mut path = Vec::with_capacity(task.poses.len() * d);
    let mut q = q0.to_vec();
    for (w, (r, p)) in task.poses.iter().enumerate() {
        let sol = solve(chain, r, p, &q, &opts.ik);
        tally.0 += if sol.converged {
            sol.iterations
        } else {
            opts.ik.max_iter
        };
        tally.1 += 1;
        if !sol.converged {
            return Err((Refusal::NotConverged, w));
        }
        // The same comparison as the Python `_clean` (and its 1e-9 slack).
        let inside = sol
            .q
            .iter()
            .enumerate()
            .all(|(k, &v)| v >= lo[k] + m - 1e-9 && v <= hi[k] - m + 1e-9);
        if !inside {
            return Err((Refusal::NearLimit, w));
        }
        path.extend_from_slice(&sol.q);
        q = sol.q;
    }
    Ok(path)
}

fn score_one(
    chain: &Chain,
    tasks: &[Task],
    q0: &[f64],
    opts: &PostureOptions,
    intr: &dyn Interrupt,
) -> Result<StartScore> {
    let d = chain.dof();
    let mut tally = (0, 0);
    let mut first = Vec::new();
    let refuse = |reason, task, waypoint, tally: (usize, usize)| StartScore {
        refused: Some(Refused {
            reason,
            task,
            waypoint,
        }),
        manipulability: Vec::new(),
        iterations: tally.0,
        solves: tally.1,
    };
    for (k, task) in tasks.iter().enumerate() {
        intr.check()?;
        let path = match follow(chain, task, q0, opts, &mut tally) {
            Ok(path) => path,
            Err((reason, w)) => return Ok(refuse(reason, k, w, tally)),
        };
        if k == 0 {
            first = path;
            continue;
        }
        // Only the sign of this task's mean D matters: stop at the first D > 0.
        let mut positive = false;
        for (w, q) in path.chunks(d).enumerate() {
            let p = &task.directions[3 * w..3 * w + 3];
            let v = chain
                .manipulability_batch(q, Some(p), opts.kind, opts.rcond)
                .map_err(|e| at(e, k, w))?;
            if v.first().is_some_and(|&v| v > 0.0) {
                positive = true;
                break;
            }
        }
        if !positive {
            let last = task.poses.len() - 1;
            return Ok(refuse(Refusal::NoManipulability, k, last, tally));
        }
    }
    let dm = chain
        .manipulability_batch(&first, Some(&tasks[0].directions), opts.kind, opts.rcond)
        .map_err(|e| at(e, 0, 0))?;
    if !dm.iter().any(|&v| v > 0.0) {
        let last = tasks[0].poses.len() - 1;
        return Ok(refuse(Refusal::NoManipulability, 0, last, tally));
    }
    Ok(StartScore {
        refused: None,
        manipulability: dm,
        iterations: tally.0,
        solves: tally.1,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::ik::ik_batch;
    use crate::interrupt::Never;
    use crate::kinematics::write_pose;
    use crate::panda;

    /// A top-down line of `n` poses from the TCP of q_home, and its directions.
    fn line(chain: &Chain, to: [f64; 3], n: usize) -> (Vec<f64>, Vec<f64>) {
        let st = chain.fk(&panda::Q_HOME).unwrap();
        let r = st.rotation.to_rotation_matrix().into_inner();
        let a = st.translation.vector;
        let b = Vector3::from(to);
        let (mut t, mut dirs) = (Vec::new(), Vec::new());
        for i in 0..n {
            let s = i as f64 / (n - 1) as f64;
            let mut pose = [0.0; 16];
            write_pose(&r, &(a + (b - a) * s), &mut pose);
            t.extend_from_slice(&pose);
            dirs.extend_from_slice((b - a).normalize().as_slice());
        }
        (t, dirs)
    }

    /// Starts along the self-motion of q_home (joint 1 and 3 turned against each other).
    fn starts() -> Vec<f64> {
        let mut s = Vec::new();
        for k in [-0.3, 0.0, 0.3] {
            let mut q = panda::Q_HOME;
            q[0] += k;
            q[2] -= k;
            s.extend_from_slice(&q);
        }
        s
    }

    #[test]
    fn matches_the_per_waypoint_batched_ik_bit_for_bit() {
        let ch = panda::chain().unwrap();
        let (t, dirs) = line(&ch, [0.45, 0.15, 0.25], 25);
        let s = starts();
        let opts = PostureOptions::default();
        let task = TaskPath {
            targets: &t,
            directions: &dirs,
        };
        let got = score_starts(&ch, &[task], &s, &opts, &Never).unwrap();
        // Reference: one batched IK per waypoint over all starts, then D.
        let mut q = s.clone();
        let mut path = vec![Vec::new(); 3];
        for w in 0..25 {
            let tw = &t[16 * w..16 * w + 16];
            let targets: Vec<f64> = (0..3).flat_map(|_| tw.iter().copied()).collect();
            let r = ik_batch(&ch, &targets, &q, &opts.ik).unwrap();
            q = r.iter().flat_map(|x| x.q.clone()).collect();
            for (i, x) in r.iter().enumerate() {
                path[i].extend_from_slice(&x.q);
            }
        }
        for (i, sc) in got.iter().enumerate() {
            if sc.refused.is_none() {
                let dm = ch
                    .manipulability_batch(&path[i], Some(&dirs), Kind::Dynamic, opts.rcond)
                    .unwrap();
                assert_eq!(sc.manipulability, dm);
                assert_eq!(sc.solves, 25);
            }
        }
        assert!(got.iter().any(|s| s.refused.is_none()));
    }

    #[test]
    fn unreachable_tasks_refuse_early_and_name_the_waypoint() {
        let ch = panda::chain().unwrap();
        let (t0, d0) = line(&ch, [0.45, 0.1, 0.3], 10);
        // The second task leaves the workspace at its end.
        let (t1, d1) = line(&ch, [1.6, 0.0, 0.3], 30);
        let opts = PostureOptions {
            ik: IkOptions {
                max_iter: 20,
                ..IkOptions::default()
            },
            ..PostureOptions::default()
        };
        let tasks = [
            TaskPath {
                targets: &t0,
                directions: &d0,
            },
            TaskPath {
                targets: &t1,
                directions: &d1,
            },
        ];
        let got = score_starts(&ch, &tasks, &starts(), &opts, &Never).unwrap();
        for sc in &got {
            let r = sc.refused.expect("refused");
            assert_eq!(r.task, 1);
            assert!(r.waypoint < 29, "{r:?}");
            assert!(sc.manipulability.is_empty());
            // early exit: the solves stop at the refusing waypoint
            assert_eq!(sc.solves, 10 + r.waypoint + 1);
        }
        // A margin wider than the limits refuses at the first waypoint.
        let wide = PostureOptions {
            limit_margin: 2.0,
            ..PostureOptions::default()
        };
        let got = score_starts(&ch, &tasks[..1], &starts(), &wide, &Never).unwrap();
        for sc in &got {
            let r = sc.refused.unwrap();
            assert_eq!((r.reason, r.task, r.waypoint), (Refusal::NearLimit, 0, 0));
        }
    }

    #[test]
    fn bad_inputs_are_errors_not_panics() {
        let ch = panda::chain().unwrap();
        let (t, dirs) = line(&ch, [0.45, 0.1, 0.3], 5);
        let ok = TaskPath {
            targets: &t,
            directions: &dirs,
        };
        let o = PostureOptions::default();
        let q = panda::Q_HOME.to_vec();
        assert!(score_starts(&ch, &[], &q, &o, &Never).is_err());
        assert!(score_starts(&ch, &[ok], &q[..6], &o, &Never).is_err());
        let mut nan = q.clone();
        nan[2] = f64::NAN;
        assert!(matches!(
            score_starts(&ch, &[ok], &nan, &o, &Never),
            Err(GdilError::NonFinite { arg: "starts", .. })
        ));
        let short = TaskPath {
            targets: &t,
            directions: &dirs[..6],
        };
        assert!(score_starts(&ch, &[short], &q, &o, &Never).is_err());
        let empty = TaskPath {
            targets: &[],
            directions: &[],
        };
        assert!(score_starts(&ch, &[empty], &q, &o, &Never).is_err());
        let mut skew = t.clone();
        skew[1] = 0.5;
        let bad = TaskPath {
            targets: &skew,
            directions: &dirs,
        };
        let e = score_starts(&ch, &[bad], &q, &o, &Never).unwrap_err();
        assert!(e.to_string().contains("task 0"), "{e}");
        let zero = vec![0.0; 15];
        let zd = TaskPath {
            targets: &t,
            directions: &zero,
        };
        assert!(score_starts(&ch, &[zd], &q, &o, &Never).is_err());
        let neg = PostureOptions {
            limit_margin: -1.0,
            ..PostureOptions::default()
        };
        assert!(score_starts(&ch, &[ok], &q, &neg, &Never).is_err());
        // No start: no score.
        assert!(
            score_starts(&ch, &[ok], &[], &o, &Never)
                .unwrap()
                .is_empty()
        );
        // Interrupted.
        let stop = || true;
        assert_eq!(
            score_starts(&ch, &[ok], &q, &o, &stop),
            Err(GdilError::Interrupted)
        );
    }
}
