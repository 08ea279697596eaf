//! DTW glue: `dtw`, `dtw_distance`, `align` (spec §4.2). The numerical work
//! is `gdil_core::dtw`; this file converts arrays and releases the GIL.

use gdil_core::dtw::{self as core, Metric};
use numpy::{PyArray1, PyArrayDyn, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyList;

use crate::convert::{Owned, extract, run_detached, run_detached_watched, to_numpy};
use crate::errors::{invalid, shape_err, to_py};

/// A series argument as `(data, n, d)`; a 1-D array is `(n, 1)`.
fn series(arg: &str, obj: &Bound<'_, PyAny>) -> PyResult<(Vec<f64>, usize, usize)> {
    let o: Owned = extract(arg, obj)?;
    let (n, d) = match o.shape.as_slice() {
        [n] => (*n, 1),
        [n, d] => (*n, *d),
        _ => return Err(shape_err(arg, "(n, d) or (n,)", &o.shape)),
    };
    if n == 0 {
        return Err(invalid(arg, "needs at least 1 sample, got an empty series"));
    }
    if d == 0 {
        return Err(shape_err(arg, "(n, d) with d >= 1", &o.shape));
    }
    Ok((o.data, n, d))
}

fn same_dim(da: usize, db: usize) -> PyResult<()> {
    if da != db {
        return Err(invalid(
            "b",
            format!("has {db} dimension(s) per sample but a has {da}; both must be (n, d)"),
        ));
    }
    Ok(())
}

fn metric(s: &str) -> PyResult<Metric> {
    to_py(Metric::parse(s))
}

/// DTW distance and warping path between `a` (n, d) and `b` (m, d).
///
/// Returns `(distance, path)` with `path` an int64 array (k, 2) of index pairs.
#[pyfunction]
#[pyo3(signature = (a, b, window=None, metric="euclidean"))]
fn dtw<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    window: Option<usize>,
    metric: &str,
) -> PyResult<(f64, Bound<'py, PyArrayDyn<i64>>)> {
    let (av, n, da) = series("a", a)?;
    let (bv, m, db) = series("b", b)?;
    same_dim(da, db)?;
    let met = self::metric(metric)?;
    let (dist, path) = run_detached(py, move |hook| {
        core::dtw_with(&av, n, &bv, m, da, window, met, hook)
    })?;
    let k = path.len();
    let flat: Vec<i64> = path
        .iter()
        .flat_map(|&(i, j)| [i as i64, j as i64])
        .collect();
    let arr = PyArray1::from_vec(py, flat)
        .reshape(vec![k, 2])
        .map_err(|e| invalid("path", e))?;
    Ok((dist, arr))
}

/// DTW distance only (O(min(n, m)) memory).
#[pyfunction]
#[pyo3(signature = (a, b, window=None, metric="euclidean"))]
fn dtw_distance(
    py: Python<'_>,
    a: &Bound<'_, PyAny>,
    b: &Bound<'_, PyAny>,
    window: Option<usize>,
    metric: &str,
) -> PyResult<f64> {
    let (av, n, da) = series("a", a)?;
    let (bv, m, db) = series("b", b)?;
    same_dim(da, db)?;
    let met = self::metric(metric)?;
    run_detached(py, move |hook| {
        core::dtw_distance_with(&av, n, &bv, m, da, window, met, hook)
    })
}

/// Align a list of (n_i, d) demonstrations onto the reference's grid.
///
/// Returns an array (n_demos, T, d) with T the reference's length.
#[pyfunction]
#[pyo3(signature = (demos, reference=None, window=None, metric="euclidean"))]
fn align<'py>(
    py: Python<'py>,
    demos: &Bound<'py, PyList>,
    reference: Option<usize>,
    window: Option<usize>,
    metric: &str,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let mut data = Vec::with_capacity(demos.len());
    let mut dim = None;
    for (k, item) in demos.iter().enumerate() {
        let (v, _, d) = series("demos", &item)
            .map_err(|e| invalid("demos", format!("demonstration {k}: {e}")))?;
        match dim {
            None => dim = Some(d),
            Some(d0) if d0 != d => {
                return Err(invalid(
                    "demos",
                    format!(
                        "demonstration {k} has {d} dimension(s) per sample, demonstration 0 has \
                         {d0}; all must share d"
                    ),
                ));
            }
            _ => {}
        }
        data.push(v);
    }
    let Some(d) = dim else {
        return Err(invalid("demos", "needs at least one demonstration"));
    };
    let n_demos = data.len();
    let met = self::metric(metric)?;
    // The pairs run on rayon workers: the calling thread watches for Ctrl-C.
    let (out, t) = run_detached_watched(py, move |hook| {
        let views: Vec<&[f64]> = data.iter().map(Vec::as_slice).collect();
        core::align(&views, d, reference, window, met, hook)
    })?;
    to_numpy(py, out, &[n_demos, t, d])
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(dtw, m)?)?;
    m.add_function(wrap_pyfunction!(dtw_distance, m)?)?;
    m.add_function(wrap_pyfunction!(align, m)?)?;
    Ok(())
}
