//! Glue for `gdil_core::gmr`: conditional means / covariances of a mixture.

use gdil_core::gmr::{self, CovarianceKind};
use numpy::PyArrayDyn;
use pyo3::prelude::*;

use crate::convert::{extract, run_detached, to_numpy};
use crate::errors::{invalid, shape_err};
use crate::gmm::gmm_from_arrays;

type Arr<'py> = Bound<'py, PyArrayDyn<f64>>;

/// `(means (n, d_out), covariances (n, d_out, d_out) or None)`.
/// `covariance` is None (means only), "total" or "paper".
#[pyfunction]
#[pyo3(signature = (weights, means, covariances, x_in, in_dims, covariance=None))]
#[allow(clippy::type_complexity)]
fn gmr_predict<'py>(
    py: Python<'py>,
    weights: &Bound<'py, PyAny>,
    means: &Bound<'py, PyAny>,
    covariances: &Bound<'py, PyAny>,
    x_in: &Bound<'py, PyAny>,
    in_dims: Vec<usize>,
    covariance: Option<&str>,
) -> PyResult<(Arr<'py>, Option<Arr<'py>>)> {
    let g = gmm_from_arrays(weights, means, covariances)?;
    let kind = match covariance {
        None => None,
        Some("total") => Some(CovarianceKind::Total),
        Some("paper") => Some(CovarianceKind::Paper),
        Some(o) => {
            return Err(invalid(
                "covariance",
                format!("must be 'total' or 'paper', got {o:?}"),
            ));
        }
    };
    let xo = extract("X_in", x_in)?;
    let expected = format!("(n, {})", in_dims.len());
    let (n, di) = xo.as_matrix("X_in", &expected)?;
    if di != in_dims.len() {
        return Err(shape_err("X_in", &expected, &xo.shape));
    }
    let data = xo.data;
    let r = run_detached(py, move |_| gmr::predict(&g, &data, n, &in_dims, kind))?;
    let dout = r.out_dims.len();
    let m = to_numpy(py, r.means, &[n, dout])?;
    let c = match r.covariances {
        Some(c) => Some(to_numpy(py, c, &[n, dout, dout])?),
        None => None,
    };
    Ok((m, c))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(gmr_predict, m)?)?;
    Ok(())
}
