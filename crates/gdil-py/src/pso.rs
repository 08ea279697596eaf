//! Glue of the A-PSO (spec §4.8): `pso_minimize` for Python callables and
//! the waypoint pose optimiser on a `gdil.Robot`'s Rust chain.
//!
//! Configurations arrive as plain dicts (`dataclasses.asdict` of the Python
//! config); missing keys keep the core defaults.

use gdil_core::GdilError;
use gdil_core::interrupt::Never;
use gdil_core::kinematics::Chain;
use gdil_core::manipulability::Kind;
use gdil_core::pso::pose::{self, Normalisation, PoseConfig, PoseGuard, PoseSolution};
use gdil_core::pso::{self, Coefficients, Inertia, Problem, PsoConfig};
use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{extract, run_detached, to_numpy};
use crate::errors::{invalid, shape_err, to_py};
use crate::robot::PyChain;

/// Read an optional key of a config dict.
pub(crate) fn get<'py, T: FromPyObjectOwned<'py>>(
    cfg: &Bound<'py, PyDict>,
    key: &str,
) -> PyResult<Option<T>> {
    match cfg.get_item(key)? {
        None => Ok(None),
        Some(v) if v.is_none() => Ok(None),
        Some(v) => v
            .extract::<T>()
            .map(Some)
            .map_err(|_| invalid(key, format!("has the wrong type ({})", v.get_type()))),
    }
}

/// Build a [`PsoConfig`] from a dict with the field names of the core struct
/// (`inertia` = "linear" | "adaptive"; `coefficients` = "constant" | "time_varying").
pub(crate) fn pso_config(cfg: &Bound<'_, PyDict>) -> PyResult<PsoConfig> {
    let mut c = PsoConfig::default();
    if let Some(v) = get::<usize>(cfg, "n_particles")? {
        c.n_particles = v;
    }
    if let Some(v) = get::<usize>(cfg, "max_iter")? {
        c.max_iter = v;
    }
    if let Some(v) = get::<f64>(cfg, "omega_max")? {
        c.omega_max = v;
    }
    if let Some(v) = get::<f64>(cfg, "omega_min")? {
        c.omega_min = v;
    }
    if let Some(v) = get::<String>(cfg, "inertia")? {
        c.inertia = match v.as_str() {
            "linear" => Inertia::Linear,
            "adaptive" | "fitness_adaptive" => Inertia::FitnessAdaptive,
            other => {
                return Err(invalid(
                    "inertia",
                    format!("must be 'linear' or 'adaptive', got {other:?}"),
                ));
            }
        };
    }
    if let Some(v) = get::<f64>(cfg, "c1")? {
        c.c1 = v;
    }
    if let Some(v) = get::<f64>(cfg, "c2")? {
        c.c2 = v;
    }
    if let Some(v) = get::<String>(cfg, "coefficients")? {
        c.coefficients = match v.as_str() {
            "constant" => Coefficients::Constant,
            "time_varying" => Coefficients::TimeVarying {
                c1_final: get::<f64>(cfg, "c1_final")?.unwrap_or(0.5),
                c2_final: get::<f64>(cfg, "c2_final")?.unwrap_or(2.5),
            },
            other => {
                return Err(invalid(
                    "coefficients",
                    format!("must be 'constant' or 'time_varying', got {other:?}"),
                ));
            }
        };
    }
    if let Some(v) = get::<f64>(cfg, "v_max_frac")? {
        c.v_max_frac = v;
    }
    if let Some(v) = get::<f64>(cfg, "v_init_frac")? {
        c.v_init_frac = v;
    }
    if let Some(v) = get::<f64>(cfg, "delta")? {
        c.delta = v;
    }
    if let Some(v) = get::<usize>(cfg, "n_stall")? {
        c.n_stall = v;
    }
    if let Some(v) = get::<u64>(cfg, "seed")? {
        c.seed = v;
    }
    if let Some(v) = get::<usize>(cfg, "parallel_threshold")? {
        c.parallel_threshold = v;
    }
    to_py(c.validate())?;
    Ok(c)
}

/// A Python callable evaluated on the whole swarm: `fn(X (n, d)) -> (n,)`.
struct PyBatch<'py> {
    py: Python<'py>,
    f: Bound<'py, PyAny>,
    dim: usize,
    err: Option<PyErr>,
}

impl PyBatch<'_> {
    fn call(&self, xs: &[f64], out: &mut Vec<f64>) -> PyResult<()> {
        let n = xs.len() / self.dim;
        let arr = PyArray1::from_slice(self.py, xs).reshape([n, self.dim])?;
        let res = self.f.call1((arr,))?;
        let costs: PyReadonlyArray1<'_, f64> = res.extract().map_err(|_| {
            invalid(
                "fn",
                "must return a 1-D float64 array with one cost per particle",
            )
        })?;
        if costs.len() != n {
            return Err(shape_err("fn(X)", &format!("({n},)"), costs.shape()));
        }
        out.clear();
        out.extend(costs.as_array().iter().copied());
        Ok(())
    }
}

impl Problem for PyBatch<'_> {
    type Raw = f64;
    fn dim(&self) -> usize {
        self.dim
    }
    fn evaluate_batch(&mut self, xs: &[f64], out: &mut Vec<f64>) -> gdil_core::Result<()> {
        match self.call(xs, out) {
            Ok(()) => Ok(()),
            Err(e) => {
                self.err = Some(e);
                // Sentinel: the stored Python error is re-raised by the caller.
                Err(GdilError::Interrupted)
            }
        }
    }
    fn score(&self, raw: &f64) -> f64 {
        if raw.is_nan() { f64::INFINITY } else { *raw }
    }
}

/// `pso_minimize(fn, lower (d,), upper (d,), x0 (k, d) | None, config: dict)
/// -> (x (d,), fun, nit, nfev, stalled)`. Runs with the GIL held (the
/// objective is Python); a Python exception inside `fn` propagates unchanged.
#[pyfunction]
#[pyo3(signature = (func, lower, upper, x0, config))]
#[allow(clippy::type_complexity)]
fn pso_minimize<'py>(
    py: Python<'py>,
    func: Bound<'py, PyAny>,
    lower: &Bound<'py, PyAny>,
    upper: &Bound<'py, PyAny>,
    x0: Option<&Bound<'py, PyAny>>,
    config: &Bound<'py, PyDict>,
) -> PyResult<(Bound<'py, PyArray1<f64>>, f64, usize, usize, bool)> {
    let lo = extract("lower", lower)?;
    let hi = extract("upper", upper)?;
    let d = lo.require_ndim("lower", 1, "(d,)")?[0];
    let warm = match x0 {
        None => Vec::new(),
        Some(obj) => {
            let w = extract("x0", obj)?;
            match w.shape.as_slice() {
                [k] if *k == d => w.data,
                [_, k] if *k == d => w.data,
                _ => return Err(shape_err("x0", &format!("({d},) or (k, {d})"), &w.shape)),
            }
        }
    };
    let cfg = pso_config(config)?;
    let mut prob = PyBatch {
        py,
        f: func,
        dim: d,
        err: None,
    };
    // Ctrl-C surfaces as a KeyboardInterrupt raised inside `fn` itself.
    let r = pso::optimize(&mut prob, &lo.data, &hi.data, &warm, &cfg, &Never);
    if let Some(e) = prob.err.take() {
        return Err(e);
    }
    let out = to_py(r)?;
    Ok((
        PyArray1::from_vec(py, out.x),
        out.fitness,
        out.iterations,
        out.evaluations,
        out.stalled,
    ))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(pso_minimize, m)?)?;
    m.add_function(wrap_pyfunction!(pose_solve_path, m)?)?;
    m.add_function(wrap_pyfunction!(pose_errors, m)?)?;
    Ok(())
}

/// Build a [`PoseConfig`] from the dict of `gdil.PoseOptimizerConfig`.
pub(crate) fn pose_config(cfg: &Bound<'_, PyDict>) -> PyResult<PoseConfig> {
    let mut c = PoseConfig {
        pso: pso_config(cfg)?,
        ..PoseConfig::default()
    };
    if let Some(v) = get::<f64>(cfg, "w_manipulability")? {
        c.w_manipulability = v;
    }
    if let Some(v) = get::<f64>(cfg, "w_pose")? {
        c.w_pose = v;
    }
    if let Some(v) = get::<f64>(cfg, "rotation_weight")? {
        c.rotation_weight = v;
    }
    if let Some(v) = get::<String>(cfg, "normalisation")? {
        c.normalisation = match v.as_str() {
            "running" => Normalisation::Running,
            "fixed" => Normalisation::Fixed {
                samples: get::<usize>(cfg, "fixed_samples")?.unwrap_or(256),
            },
            other => {
                return Err(invalid(
                    "normalisation",
                    format!("must be 'running' or 'fixed', got {other:?}"),
                ));
            }
        };
    }
    if let Some(v) = get::<bool>(cfg, "paper_literal_norm")? {
        c.paper_literal_norm = v;
    }
    if let Some(v) = get::<f64>(cfg, "search_halfwidth")? {
        c.search_halfwidth = v;
    }
    if let Some(v) = get::<f64>(cfg, "rcond")? {
        c.rcond = v;
    }
    if let Some(v) = get::<String>(cfg, "manipulability")? {
        c.manipulability = to_py(v.parse::<Kind>())?;
    }
    // pose_guard: None = off; a float = ε_pose with `pose_guard_mode`.
    match cfg.get_item("pose_guard")? {
        Some(v) if v.is_none() => c.guard = PoseGuard::Off,
        None => {}
        Some(v) => {
            let eps: f64 = v
                .extract()
                .map_err(|_| invalid("pose_guard", "must be None or a float (m)"))?;
            let mode = get::<String>(cfg, "pose_guard_mode")?.unwrap_or("constraint".into());
            c.guard = match mode.as_str() {
                "constraint" => PoseGuard::Constraint { eps },
                "fallback" => PoseGuard::Fallback { eps },
                other => {
                    return Err(invalid(
                        "pose_guard_mode",
                        format!("must be 'constraint' or 'fallback', got {other:?}"),
                    ));
                }
            };
        }
    }
    if let Some(v) = get::<bool>(cfg, "lazy_manipulability")? {
        c.lazy_manipulability = v;
    }
    if let Some(v) = get::<usize>(cfg, "refine_steps")? {
        c.refine_steps = v;
    }
    if let Some(v) = get::<bool>(cfg, "refine_fallback")? {
        c.refine_fallback = v;
    }
    if let Some(v) = get::<usize>(cfg, "null_space_steps")? {
        c.null_space_steps = v;
    }
    if let Some(v) = get::<f64>(cfg, "null_space_step")? {
        c.null_space_step = v;
    }
    if let Some(v) = get::<f64>(cfg, "posture_weight")? {
        c.posture_weight = v;
    }
    // posture: None = mid-range; else a sequence of dof floats.
    match cfg.get_item("posture")? {
        Some(v) if !v.is_none() => {
            c.posture = Some(
                v.extract::<Vec<f64>>()
                    .map_err(|_| invalid("posture", "must be None or a sequence of floats"))?,
            );
        }
        _ => {}
    }
    if let Some(v) = get::<f64>(cfg, "refine_damping")? {
        c.refine_damping = v;
    }
    if let Some(v) = get::<f64>(cfg, "refine_position_tol")? {
        c.refine_position_tol = v;
    }
    if let Some(v) = get::<f64>(cfg, "refine_orientation_tol")? {
        c.refine_orientation_tol = v;
    }
    if let Some(v) = get::<bool>(cfg, "project_warm_start")? {
        c.project_warm_start = v;
    }
    if let Some(v) = get::<f64>(cfg, "position_tol")? {
        c.position_tol = v;
    }
    if let Some(v) = get::<f64>(cfg, "orientation_tol")? {
        c.orientation_tol = v;
    }
    if let Some(v) = get::<bool>(cfg, "seed_per_waypoint")? {
        c.seed_per_waypoint = v;
    }
    if let Some(v) = get::<f64>(cfg, "hold_position")? {
        c.hold_position = v;
    }
    if let Some(v) = get::<f64>(cfg, "hold_orientation")? {
        c.hold_orientation = v;
    }
    if let Some(v) = get::<bool>(cfg, "stop_at_unconverged")? {
        c.stop_at_unconverged = v;
    }
    to_py(c.validate())?;
    Ok(c)
}

/// Stacked per-waypoint results of `pose_solve_path`.
type PathArrays<'py> = (
    Bound<'py, PyArrayDyn<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
);

/// `pose_solve_path(chain, targets (n, 4, 4), directions (n, 3), q0 (dof,), config)
/// -> (q (n, dof), manipulability, pose_error, position_error, orientation_error,
/// iterations, evaluations, stalled, converged)`: spec §4.8 waypoint after
/// waypoint, each warm-started from the previous, with the GIL released (a
/// shorter result with `stop_at_unconverged`).
#[pyfunction]
#[pyo3(signature = (chain, targets, directions, q0, config))]
fn pose_solve_path<'py>(
    py: Python<'py>,
    chain: &Bound<'py, PyChain>,
    targets: &Bound<'py, PyAny>,
    directions: &Bound<'py, PyAny>,
    q0: &Bound<'py, PyAny>,
    config: &Bound<'py, PyDict>,
) -> PyResult<PathArrays<'py>> {
    let t = extract("target_poses", targets)?;
    let n = match t.shape.as_slice() {
        [n, 4, 4] => *n,
        _ => return Err(shape_err("target_poses", "(n, 4, 4)", &t.shape)),
    };
    let dirs = extract("directions", directions)?;
    if dirs.shape != [n, 3] {
        return Err(shape_err("directions", &format!("({n}, 3)"), &dirs.shape));
    }
    let q0 = extract("q0", q0)?;
    let cfg = pose_config(config)?;
    let poses = t
        .data
        .chunks_exact(16)
        .enumerate()
        .map(|(k, m)| {
            to_py(
                pose::pose_from_matrix("target_poses", m, RIGID_TOL).map_err(|e| match e {
                    GdilError::InvalidInput { arg, msg } if n > 1 => GdilError::InvalidInput {
                        arg,
                        msg: format!("waypoint {k}: {msg}"),
                    },
                    other => other,
                }),
            )
        })
        .collect::<PyResult<Vec<_>>>()?;
    let arm: &Chain = chain.get().chain();
    let dof = arm.dof();
    let sols = run_detached(py, |hook| {
        pose::solve_path(arm, &poses, &dirs.data, &q0.data, &cfg, hook)
    })?;
    let f = |g: fn(&PoseSolution) -> f64| PyArray1::from_iter(py, sols.iter().map(g));
    let i =
        |g: fn(&PoseSolution) -> usize| PyArray1::from_iter(py, sols.iter().map(|s| g(s) as i64));
    let b = |g: fn(&PoseSolution) -> bool| PyArray1::from_iter(py, sols.iter().map(g));
    let q: Vec<f64> = sols.iter().flat_map(|s| s.q.iter().copied()).collect();
    let n = sols.len(); // shorter than the path with `stop_at_unconverged`
    Ok((
        to_numpy(py, q, &[n, dof])?,
        f(|s| s.manipulability),
        f(|s| s.pose_error),
        f(|s| s.position_error),
        f(|s| s.orientation_error),
        i(|s| s.iterations),
        i(|s| s.evaluations),
        b(|s| s.stalled),
        b(|s| s.converged),
    ))
}

/// (F₂, position error, orientation error), one value per configuration.
type PoseErrors<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
);

/// F₂ (Eq. 52c), position and orientation errors of configurations `q`
/// (n, dof) against rigid `targets` (n, 4, 4): the pose optimiser's own
/// measures, for paths solved by other means (the DLS ablation).
#[pyfunction]
#[pyo3(signature = (chain, q, targets, rotation_weight=1.0))]
fn pose_errors<'py>(
    py: Python<'py>,
    chain: &Bound<'py, PyChain>,
    q: &Bound<'py, PyAny>,
    targets: &Bound<'py, PyAny>,
    rotation_weight: f64,
) -> PyResult<PoseErrors<'py>> {
    if !rotation_weight.is_finite() || rotation_weight < 0.0 {
        return Err(invalid(
            "rotation_weight",
            format!("must be finite and ≥ 0, got {rotation_weight}"),
        ));
    }
    let arm: &Chain = chain.get().chain();
    let dof = arm.dof();
    let t = extract("targets", targets)?;
    let n = match t.shape.as_slice() {
        [n, 4, 4] => *n,
        _ => return Err(shape_err("targets", "(n, 4, 4)", &t.shape)),
    };
    let q = extract("q", q)?;
    if q.shape != [n, dof] {
        return Err(shape_err("q", &format!("({n}, {dof})"), &q.shape));
    }
    let mut out = (
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    for (m, qi) in t.data.chunks_exact(16).zip(q.data.chunks_exact(dof)) {
        let target = to_py(pose::pose_from_matrix("targets", m, RIGID_TOL))?;
        let (r, p) = to_py(arm.fk_parts(qi))?;
        let at = pose::Pose {
            rotation: r,
            translation: p,
        };
        let (f2, pe, oe) = pose::pose_errors(&at, &target, rotation_weight);
        out.0.push(f2);
        out.1.push(pe);
        out.2.push(oe);
    }
    Ok((
        PyArray1::from_vec(py, out.0),
        PyArray1::from_vec(py, out.1),
        PyArray1::from_vec(py, out.2),
    ))
}

/// Tolerance of the rigid-transform check on target poses.
const RIGID_TOL: f64 = 1e-6;
