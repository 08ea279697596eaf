//! Glue for `gdil_core::gmm`: EM fit and evaluation of a fitted mixture.

use gdil_core::gmm::{self, FitOptions, Gmm, Init};
use numpy::PyArrayDyn;
use pyo3::prelude::*;

use crate::convert::{Owned, extract, run_detached, to_numpy};
use crate::errors::{invalid, shape_err, to_py};

type Arr<'py> = Bound<'py, PyArrayDyn<f64>>;

fn optional(arg: &str, obj: Option<&Bound<'_, PyAny>>) -> PyResult<Option<Owned>> {
    match obj {
        Some(o) if !o.is_none() => Ok(Some(extract(arg, o)?)),
        _ => Ok(None),
    }
}

fn parse_init(s: &str) -> PyResult<Init> {
    match s {
        "k-means++" => Ok(Init::KMeansPlusPlus),
        "kmeans" => Ok(Init::KMeans),
        "random" => Ok(Init::Random),
        "random_from_data" => Ok(Init::RandomFromData),
        other => Err(invalid(
            "init_params",
            format!(
                "must be one of 'k-means++', 'kmeans', 'random', 'random_from_data', got {other:?}"
            ),
        )),
    }
}

/// Build a core mixture from numpy parameters.
pub fn gmm_from_arrays(
    weights: &Bound<'_, PyAny>,
    means: &Bound<'_, PyAny>,
    covariances: &Bound<'_, PyAny>,
) -> PyResult<Gmm> {
    let w = extract("weights", weights)?;
    let m = extract("means", means)?;
    let c = extract("covariances", covariances)?;
    w.require_ndim("weights", 1, "(K,)")?;
    let (k, d) = m.as_matrix("means", "(K, d)")?;
    if m.shape[0] != w.shape[0] {
        return Err(shape_err(
            "means",
            &format!("({}, d)", w.shape[0]),
            &m.shape,
        ));
    }
    if c.shape != [k, d, d] {
        return Err(shape_err(
            "covariances",
            &format!("({k}, {d}, {d})"),
            &c.shape,
        ));
    }
    to_py(Gmm::new(w.data, m.data, c.data, d))
}

/// Fit by EM. Returns `(weights (K,), means (K, d), covariances (K, d, d),
/// precisions_cholesky (K, d, d), converged, n_iter, lower_bound)`.
#[pyfunction]
#[pyo3(signature = (x, n_components, tol, max_iter, reg_covar, n_init, init_params, weights_init, means_init, precisions_init, seed))]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
fn gmm_fit<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    n_components: usize,
    tol: f64,
    max_iter: usize,
    reg_covar: f64,
    n_init: usize,
    init_params: &str,
    weights_init: Option<&Bound<'py, PyAny>>,
    means_init: Option<&Bound<'py, PyAny>>,
    precisions_init: Option<&Bound<'py, PyAny>>,
    seed: u64,
) -> PyResult<(Arr<'py>, Arr<'py>, Arr<'py>, Arr<'py>, bool, usize, f64)> {
    let xo = extract("X", x)?;
    let (n, d) = xo.as_matrix("X", "(n_samples, n_features)")?;
    let init = parse_init(init_params)?;
    let opts = FitOptions {
        n_components,
        tol,
        max_iter,
        reg_covar,
        n_init,
        init,
        weights_init: optional("weights_init", weights_init)?.map(|o| o.data),
        means_init: optional("means_init", means_init)?.map(|o| o.data),
        precisions_init: optional("precisions_init", precisions_init)?.map(|o| o.data),
        seed,
    };
    let data = xo.data;
    let (r, pc) = run_detached(py, move |hook| {
        let r = gmm::fit(&data, n, d, &opts, hook)?;
        let pc = r.model.precisions_cholesky()?;
        Ok((r, pc))
    })?;
    let k = r.model.n_components();
    Ok((
        to_numpy(py, r.model.weights, &[k])?,
        to_numpy(py, r.model.means, &[k, d])?,
        to_numpy(py, r.model.covariances, &[k, d, d])?,
        to_numpy(py, pc, &[k, d, d])?,
        r.converged,
        r.n_iter,
        r.lower_bound,
    ))
}

fn points(x: &Bound<'_, PyAny>, d: usize) -> PyResult<(Vec<f64>, usize)> {
    let xo = extract("X", x)?;
    let (n, dx) = xo.as_matrix("X", &format!("(n_samples, {d})"))?;
    if dx != d {
        return Err(shape_err("X", &format!("(n_samples, {d})"), &xo.shape));
    }
    Ok((xo.data, n))
}

/// Evaluate a per-point kernel of the mixture given by raw parameters on `x`;
/// `per_component`: K values per point (shape (n, K)) instead of one (shape (n,)).
fn eval_points<'py>(
    py: Python<'py>,
    weights: &Bound<'py, PyAny>,
    means: &Bound<'py, PyAny>,
    covariances: &Bound<'py, PyAny>,
    x: &Bound<'py, PyAny>,
    per_component: bool,
    kernel: fn(&Gmm, &[f64], usize) -> gdil_core::Result<Vec<f64>>,
) -> PyResult<Arr<'py>> {
    let g = gmm_from_arrays(weights, means, covariances)?;
    let (data, n) = points(x, g.dim)?;
    let shape = if per_component {
        vec![n, g.n_components()]
    } else {
        vec![n]
    };
    let out = run_detached(py, move |_| kernel(&g, &data, n))?;
    to_numpy(py, out, &shape)
}

/// `ln π_k + ln N(x | μ_k, Σ_k)`, shape (n, K).
#[pyfunction]
fn gmm_weighted_log_prob<'py>(
    py: Python<'py>,
    weights: &Bound<'py, PyAny>,
    means: &Bound<'py, PyAny>,
    covariances: &Bound<'py, PyAny>,
    x: &Bound<'py, PyAny>,
) -> PyResult<Arr<'py>> {
    eval_points(
        py,
        weights,
        means,
        covariances,
        x,
        true,
        Gmm::weighted_log_prob,
    )
}

/// Log-density of every point, shape (n,).
#[pyfunction]
fn gmm_score_samples<'py>(
    py: Python<'py>,
    weights: &Bound<'py, PyAny>,
    means: &Bound<'py, PyAny>,
    covariances: &Bound<'py, PyAny>,
    x: &Bound<'py, PyAny>,
) -> PyResult<Arr<'py>> {
    eval_points(
        py,
        weights,
        means,
        covariances,
        x,
        false,
        Gmm::score_samples,
    )
}

/// Responsibilities, shape (n, K).
#[pyfunction]
fn gmm_predict_proba<'py>(
    py: Python<'py>,
    weights: &Bound<'py, PyAny>,
    means: &Bound<'py, PyAny>,
    covariances: &Bound<'py, PyAny>,
    x: &Bound<'py, PyAny>,
) -> PyResult<Arr<'py>> {
    eval_points(py, weights, means, covariances, x, true, Gmm::predict_proba)
}

/// Upper-triangular precision Cholesky factors, shape (K, d, d).
#[pyfunction]
fn gmm_precisions_cholesky<'py>(
    py: Python<'py>,
    weights: &Bound<'py, PyAny>,
    means: &Bound<'py, PyAny>,
    covariances: &Bound<'py, PyAny>,
) -> PyResult<Arr<'py>> {
    let g = gmm_from_arrays(weights, means, covariances)?;
    let (k, d) = (g.n_components(), g.dim);
    let out = to_py(g.precisions_cholesky())?;
    to_numpy(py, out, &[k, d, d])
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(gmm_fit, m)?)?;
    m.add_function(wrap_pyfunction!(gmm_weighted_log_prob, m)?)?;
    m.add_function(wrap_pyfunction!(gmm_score_samples, m)?)?;
    m.add_function(wrap_pyfunction!(gmm_predict_proba, m)?)?;
    m.add_function(wrap_pyfunction!(gmm_precisions_cholesky, m)?)?;
    Ok(())
}
