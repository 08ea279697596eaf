//! Glue of the start-posture scores (`gdil_core::posture`): `score_starts`
//! on a `gdil.Robot`'s Rust chain, the GIL released.

use gdil_core::manipulability::Kind;
use gdil_core::posture::{self, PostureOptions, Refusal, TaskPath};
use numpy::PyArray1;
use pyo3::prelude::*;

use crate::convert::{Owned, extract, run_detached_watched, to_numpy};
use crate::errors::{invalid, shape_err, to_py};
use crate::robot::{PyChain, ik_options};

/// Refusal codes of the `refused` output (0 = scored).
fn code(r: Refusal) -> i64 {
    match r {
        Refusal::NotConverged => 1,
        Refusal::NearLimit => 2,
        Refusal::NoManipulability => 3,
    }
}

/// (manipulability (c, n₀), refused (c,), task (c,), waypoint (c,), iterations (c,), solves (c,)).
type ScoreArrays<'py> = (
    Bound<'py, numpy::PyArrayDyn<f64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<i64>>,
);

fn task_arrays(
    targets: &[Bound<'_, PyAny>],
    directions: &[Bound<'_, PyAny>],
) -> PyResult<Vec<(Owned, Owned)>> {
    if targets.len() != directions.len() {
        return Err(invalid(
            "directions",
            format!(
                "one array per task: {} target arrays, {} direction arrays",
                targets.len(),
                directions.len()
            ),
        ));
    }
    targets
        .iter()
        .zip(directions)
        .map(|(t, d)| {
            let t = extract("targets", t)?;
            let n = match t.shape.as_slice() {
                [n, 4, 4] => *n,
                _ => return Err(shape_err("targets", "(n, 4, 4)", &t.shape)),
            };
            let d = extract("directions", d)?;
            if d.shape != [n, 3] {
                return Err(shape_err("directions", &format!("({n}, 3)"), &d.shape));
            }
            Ok((t, d))
        })
        .collect()
}

/// `score_starts(chain, targets [(n_k, 4, 4)], directions [(n_k, 3)], starts
/// (c, dof), ...) -> (manipulability (c, n₀), refused, task, waypoint,
/// iterations, solves)`: the DLS continuation of every task from every start
/// with its early exit (see `gdil_core::posture`). `refused`: 0 scored, 1 not
/// converged within `max_iter`, 2 near a joint limit, 3 D = 0 along a task;
/// `task`/`waypoint` say where (-1 when scored); rows of refused starts are NaN.
#[pyfunction]
#[pyo3(signature = (chain, targets, directions, starts, *, limit_margin=0.05, kind="dynamic", rcond=1e-6, damping=0.05, max_iter=300, pos_tol=1e-4, rot_tol=1e-3, max_step=0.2, rotation_weight=1.0, rest=None, null_gain=0.0))]
#[allow(clippy::too_many_arguments)]
fn score_starts<'py>(
    py: Python<'py>,
    chain: &Bound<'py, PyChain>,
    targets: Vec<Bound<'py, PyAny>>,
    directions: Vec<Bound<'py, PyAny>>,
    starts: &Bound<'py, PyAny>,
    limit_margin: f64,
    kind: &str,
    rcond: f64,
    damping: f64,
    max_iter: usize,
    pos_tol: f64,
    rot_tol: f64,
    max_step: f64,
    rotation_weight: f64,
    rest: Option<&Bound<'py, PyAny>>,
    null_gain: f64,
) -> PyResult<ScoreArrays<'py>> {
    let c = chain.get().chain();
    let dof = c.dof();
    let tasks = task_arrays(&targets, &directions)?;
    let s = extract("starts", starts)?;
    let n_starts = match s.shape.as_slice() {
        [n, d] if *d == dof => *n,
        _ => return Err(shape_err("starts", &format!("(c, {dof})"), &s.shape)),
    };
    let kind: Kind = to_py(kind.parse())?;
    let opts = PostureOptions {
        ik: ik_options(
            dof,
            damping,
            max_iter,
            pos_tol,
            rot_tol,
            max_step,
            rotation_weight,
            rest,
            null_gain,
        )?,
        limit_margin,
        kind,
        rcond,
    };
    let paths: Vec<TaskPath<'_>> = tasks
        .iter()
        .map(|(t, d)| TaskPath {
            targets: &t.data,
            directions: &d.data,
        })
        .collect();
    let n0 = tasks.first().map_or(0, |(t, _)| t.shape[0]);
    let scores = run_detached_watched(py, |hook| {
        posture::score_starts(c, &paths, &s.data, &opts, hook)
    })?;
    let mut d = Vec::with_capacity(n_starts * n0);
    let (mut refused, mut task, mut waypoint) = (vec![], vec![], vec![]);
    let (mut iterations, mut solves) = (vec![], vec![]);
    for sc in &scores {
        match sc.refused {
            None => {
                d.extend_from_slice(&sc.manipulability);
                refused.push(0);
                task.push(-1);
                waypoint.push(-1);
            }
            Some(r) => {
                d.extend(std::iter::repeat_n(f64::NAN, n0));
                refused.push(code(r.reason));
                task.push(r.task as i64);
                waypoint.push(r.waypoint as i64);
            }
        }
        iterations.push(sc.iterations as i64);
        solves.push(sc.solves as i64);
    }
    Ok((
        to_numpy(py, d, &[n_starts, n0])?,
        PyArray1::from_vec(py, refused),
        PyArray1::from_vec(py, task),
        PyArray1::from_vec(py, waypoint),
        PyArray1::from_vec(py, iterations),
        PyArray1::from_vec(py, solves),
    ))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(score_starts, m)?)?;
    Ok(())
}
