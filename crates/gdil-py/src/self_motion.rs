//! Glue of the segment self-motion optimiser (`gdil_core::self_motion`):
//! `self_motion_path` and `self_motion_grid` on a `gdil.Robot`'s Rust chain.
//!
//! The config arrives as `dataclasses.asdict(SelfMotionConfig)`; missing keys
//! keep the core defaults, an unknown key is an error naming it.

use gdil_core::ik::IkOptions;
use gdil_core::kinematics::Chain;
use gdil_core::manipulability::Kind;
use gdil_core::self_motion::{self, DOF, SelfMotionConfig};
use numpy::{PyArray1, PyArrayDyn, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{extract, run_detached_watched, to_numpy};
use crate::errors::{invalid, shape_err, to_py};
use crate::pso::{get, pso_config};
use crate::robot::PyChain;

/// The fields of `gdil.robot.self_motion.SelfMotionConfig`.
const KEYS: [&str; 38] = [
    "step",
    "steps",
    "limit_margin",
    "basis",
    "coefficient_bound",
    "path_weight",
    "path_floor",
    "energy_weight",
    "manipulability",
    "rcond",
    "n_particles",
    "omega_max",
    "omega_min",
    "c1",
    "c2",
    "delta",
    "n_stall",
    "max_iter",
    "v_max_frac",
    "v_init_frac",
    "inertia",
    "coefficients",
    "c1_final",
    "c2_final",
    "seed",
    "ik_damping",
    "ik_max_iter",
    "ik_pos_tol",
    "ik_rot_tol",
    "ik_max_step",
    "ik_rotation_weight",
    "project_iters",
    "project_position_tol",
    "project_orientation_tol",
    "final_position_tol",
    "final_orientation_tol",
    "position_tol",
    "orientation_tol",
];

/// Build a [`SelfMotionConfig`] from its dict (unknown keys are errors).
fn parse_config(cfg: &Bound<'_, PyDict>) -> PyResult<SelfMotionConfig> {
    for key in cfg.keys() {
        let k: String = key
            .extract()
            .map_err(|_| invalid("config", format!("keys must be strings, got {key}")))?;
        if !KEYS.contains(&k.as_str()) {
            return Err(invalid(
                "config",
                format!("unknown key {k:?} (not a field of SelfMotionConfig)"),
            ));
        }
    }
    let mut c = SelfMotionConfig {
        pso: pso_config(cfg)?,
        ..SelfMotionConfig::default()
    };
    macro_rules! set {
        ($ty:ty, $key:literal, $slot:expr) => {
            if let Some(v) = get::<$ty>(cfg, $key)? {
                $slot = v;
            }
        };
    }
    set!(f64, "step", c.step);
    set!(usize, "steps", c.steps);
    set!(f64, "limit_margin", c.limit_margin);
    set!(usize, "basis", c.basis);
    set!(f64, "coefficient_bound", c.coefficient_bound);
    set!(f64, "path_weight", c.path_weight);
    set!(f64, "path_floor", c.path_floor);
    set!(f64, "energy_weight", c.energy_weight);
    if let Some(v) = get::<String>(cfg, "manipulability")? {
        c.manipulability = v.parse::<Kind>().map_err(|_| {
            invalid(
                "manipulability",
                format!("must be 'dynamic', 'chiacchio' or 'yoshikawa', got {v:?}"),
            )
        })?;
    }
    set!(f64, "rcond", c.rcond);
    let ik: &mut IkOptions = &mut c.nominal_ik;
    set!(f64, "ik_damping", ik.damping);
    set!(usize, "ik_max_iter", ik.max_iter);
    set!(f64, "ik_pos_tol", ik.pos_tol);
    set!(f64, "ik_rot_tol", ik.rot_tol);
    set!(f64, "ik_max_step", ik.max_step);
    set!(f64, "ik_rotation_weight", ik.rotation_weight);
    set!(usize, "project_iters", c.project_iters);
    set!(f64, "project_position_tol", c.project_position_tol);
    set!(f64, "project_orientation_tol", c.project_orientation_tol);
    set!(f64, "final_position_tol", c.final_position_tol);
    set!(f64, "final_orientation_tol", c.final_orientation_tol);
    set!(f64, "position_tol", c.position_tol);
    set!(f64, "orientation_tol", c.orientation_tol);
    to_py(c.validate())?;
    Ok(c)
}

fn chain_of<'a>(chain: &'a Bound<'_, PyChain>) -> PyResult<&'a Chain> {
    let c: &Chain = chain.get().chain();
    if c.dof() != DOF {
        return Err(invalid(
            "chain",
            format!(
                "self-motion needs one redundant degree of freedom ({DOF} joints), got {}",
                c.dof()
            ),
        ));
    }
    Ok(c)
}

/// Targets (n, 4, 4) and directions (n, 3) → their data and n.
fn waypoints(
    targets: &Bound<'_, PyAny>,
    directions: &Bound<'_, PyAny>,
) -> PyResult<(Vec<f64>, Vec<f64>, usize)> {
    let t = extract("targets", targets)?;
    let n = match t.shape.as_slice() {
        [n, 4, 4] if *n > 0 => *n,
        _ => return Err(shape_err("targets", "(n, 4, 4) with n ≥ 1", &t.shape)),
    };
    let d = extract("directions", directions)?;
    if d.shape != [n, 3] {
        return Err(shape_err("directions", &format!("({n}, 3)"), &d.shape));
    }
    Ok((t.data, d.data, n))
}

/// (q, manipulability, position_error, orientation_error, converged, nominal, coefficients).
type PathArrays<'py> = (
    Bound<'py, PyArrayDyn<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArrayDyn<f64>>,
    Bound<'py, PyArrayDyn<f64>>,
);

/// `self_motion_path(chain, targets (n, 4, 4), directions (n, 3), q0 (7,),
/// phase (n,), segment_starts (k,), config) -> (q (n, 7), manipulability (n,),
/// position_error (n,), orientation_error (n,), converged (n,), nominal (n, 7),
/// coefficients (k, K))`, with the GIL released.
#[pyfunction]
#[pyo3(signature = (chain, targets, directions, q0, phase, segment_starts, config))]
#[allow(clippy::too_many_arguments)]
fn self_motion_path<'py>(
    py: Python<'py>,
    chain: &Bound<'py, PyChain>,
    targets: &Bound<'py, PyAny>,
    directions: &Bound<'py, PyAny>,
    q0: &Bound<'py, PyAny>,
    phase: &Bound<'py, PyAny>,
    segment_starts: &Bound<'py, PyAny>,
    config: &Bound<'py, PyDict>,
) -> PyResult<PathArrays<'py>> {
    let arm = chain_of(chain)?;
    let (t, d, n) = waypoints(targets, directions)?;
    let q0 = extract("q0", q0)?;
    if q0.shape != [DOF] {
        return Err(shape_err("q0", &format!("({DOF},)"), &q0.shape));
    }
    let u = extract("phase", phase)?;
    if u.shape != [n] {
        return Err(shape_err("phase", &format!("({n},)"), &u.shape));
    }
    let starts: Vec<i64> = segment_starts.extract().map_err(|_| {
        invalid(
            "segment_starts",
            "must be a 1-D sequence of integer waypoint indices",
        )
    })?;
    let starts = starts
        .iter()
        .map(|&s| {
            usize::try_from(s)
                .map_err(|_| invalid("segment_starts", format!("indices must be ≥ 0, got {s}")))
        })
        .collect::<PyResult<Vec<usize>>>()?;
    let cfg = parse_config(config)?;
    let k_deg = cfg.basis;
    let sol = run_detached_watched(py, |hook| {
        self_motion::solve_path(arm, &t, &d, &q0.data, &u.data, &starts, &cfg, hook)
    })?;
    let k = sol.coefficients.len() / k_deg;
    Ok((
        to_numpy(py, sol.q, &[n, DOF])?,
        PyArray1::from_vec(py, sol.manipulability),
        PyArray1::from_vec(py, sol.position_error),
        PyArray1::from_vec(py, sol.orientation_error),
        PyArray1::from_vec(py, sol.converged),
        to_numpy(py, sol.nominal, &[n, DOF])?,
        to_numpy(py, sol.coefficients, &[k, k_deg])?,
    ))
}

/// (grid_q (n, 2J+1, 7), grid_d (n, 2J+1), valid (n, 2J+1)).
type GridArrays<'py> = (
    Bound<'py, PyArrayDyn<f64>>,
    Bound<'py, PyArrayDyn<f64>>,
    Bound<'py, PyArrayDyn<bool>>,
);

/// `self_motion_grid(chain, targets (n, 4, 4), directions (n, 3), q_nominal
/// (n, 7), config) -> (grid_q (n, 2J+1, 7), grid_d (n, 2J+1), valid (n, 2J+1))`:
/// the traces of the self-motion manifold through each nominal configuration.
#[pyfunction]
#[pyo3(signature = (chain, targets, directions, q_nominal, config))]
fn self_motion_grid<'py>(
    py: Python<'py>,
    chain: &Bound<'py, PyChain>,
    targets: &Bound<'py, PyAny>,
    directions: &Bound<'py, PyAny>,
    q_nominal: &Bound<'py, PyAny>,
    config: &Bound<'py, PyDict>,
) -> PyResult<GridArrays<'py>> {
    let arm = chain_of(chain)?;
    let (t, d, n) = waypoints(targets, directions)?;
    let qn = extract("q_nominal", q_nominal)?;
    if qn.shape != [n, DOF] {
        return Err(shape_err("q_nominal", &format!("({n}, {DOF})"), &qn.shape));
    }
    let cfg = parse_config(config)?;
    let w = cfg.width();
    let g = run_detached_watched(py, |hook| {
        self_motion::grid(arm, &t, &d, &qn.data, &cfg, hook)
    })?;
    let valid = PyArray1::from_vec(py, g.valid)
        .reshape(vec![n, w])
        .map_err(|e| invalid("output", e))?;
    Ok((
        to_numpy(py, g.q, &[n, w, DOF])?,
        to_numpy(py, g.d, &[n, w])?,
        valid,
    ))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(self_motion_path, m)?)?;
    m.add_function(wrap_pyfunction!(self_motion_grid, m)?)?;
    Ok(())
}
