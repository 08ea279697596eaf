//! `GdilError` → Python exceptions of `gdil.errors` (defined in Python so
//! that they can subclass both `GdilError` and `ValueError`).

use gdil_core::GdilError;
use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;

pyo3::import_exception!(gdil.errors, ShapeError);
pyo3::import_exception!(gdil.errors, NonFiniteError);
pyo3::import_exception!(gdil.errors, InvalidInputError);
pyo3::import_exception!(gdil.errors, NumericalError);

/// Newtype so that `?` converts core errors into `PyErr` (orphan rule).
pub struct PyGdilErr(pub GdilError);

impl From<GdilError> for PyGdilErr {
    fn from(e: GdilError) -> Self {
        PyGdilErr(e)
    }
}

impl From<PyGdilErr> for PyErr {
    fn from(err: PyGdilErr) -> PyErr {
        let msg = err.0.to_string();
        match err.0 {
            GdilError::Shape { .. } => ShapeError::new_err(msg),
            GdilError::NonFinite { .. } => NonFiniteError::new_err(msg),
            GdilError::InvalidInput { .. } => InvalidInputError::new_err(msg),
            GdilError::Numerical(_) => NumericalError::new_err(msg),
            GdilError::Interrupted => PyKeyboardInterrupt::new_err("interrupted by the user"),
        }
    }
}

/// Convert a core result into a `PyResult`.
pub fn to_py<T>(r: gdil_core::Result<T>) -> PyResult<T> {
    r.map_err(|e| PyErr::from(PyGdilErr(e)))
}

/// A `ShapeError` raised from the glue itself (before the core is called).
pub fn shape_err(arg: &str, expected: &str, got: &[usize]) -> PyErr {
    ShapeError::new_err(format!("{arg} must have shape {expected}, got {got:?}"))
}

/// An `InvalidInputError` raised from the glue itself.
pub fn invalid(arg: &str, msg: impl std::fmt::Display) -> PyErr {
    InvalidInputError::new_err(format!("{arg}: {msg}"))
}
