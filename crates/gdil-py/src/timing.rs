//! Glue of the joint curve's limit check (`gdil_core::timing`): the
//! velocity, acceleration and jerk ratios of a piecewise B-spline curve.

use gdil_core::timing::{self, Curve, Piece};
use numpy::PyArray1;
use pyo3::prelude::*;

use crate::convert::{Owned, extract, run_detached};
use crate::errors::{invalid, shape_err};

fn vector(arg: &str, obj: &Bound<'_, PyAny>) -> PyResult<Owned> {
    let o = extract(arg, obj)?;
    if o.shape.len() != 1 {
        return Err(shape_err(arg, "(n,)", &o.shape));
    }
    Ok(o)
}

/// (velocity ratios (m,), acceleration ratios (m,), jerk ratios (m,)).
type Ratios<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
);

/// `curve_limit_ratios(knots [(len_t,)], coefs [(n, dof)], degrees [int], starts
/// (p,), span (t_first, t_last), ts (m,), velocity (dof,), acceleration (dof,),
/// jerk (dof,)) -> (rv, ra, rj)`: per sample time, `max_j |q⁽ᵛ⁾_j| / limit_j` of
/// the curve's ν = 1, 2, 3 derivatives, evaluated as scipy's BSpline does (bit
/// for bit); 0 outside the span.
#[pyfunction]
#[pyo3(signature = (knots, coefs, degrees, starts, span, ts, velocity, acceleration, jerk))]
#[allow(clippy::too_many_arguments)]
fn curve_limit_ratios<'py>(
    py: Python<'py>,
    knots: Vec<Bound<'py, PyAny>>,
    coefs: Vec<Bound<'py, PyAny>>,
    degrees: Vec<usize>,
    starts: &Bound<'py, PyAny>,
    span: (f64, f64),
    ts: &Bound<'py, PyAny>,
    velocity: &Bound<'py, PyAny>,
    acceleration: &Bound<'py, PyAny>,
    jerk: &Bound<'py, PyAny>,
) -> PyResult<Ratios<'py>> {
    if knots.len() != coefs.len() || knots.len() != degrees.len() {
        return Err(invalid(
            "coefs",
            format!(
                "one knot vector, coefficient array and degree per piece: got {}, {} and {}",
                knots.len(),
                coefs.len(),
                degrees.len()
            ),
        ));
    }
    let t: Vec<Owned> = knots
        .iter()
        .map(|k| vector("knots", k))
        .collect::<PyResult<_>>()?;
    let c: Vec<Owned> = coefs
        .iter()
        .map(|c| extract("coefs", c))
        .collect::<PyResult<_>>()?;
    let mut dof = None;
    for o in &c {
        match (o.shape.as_slice(), dof) {
            ([_, d], None) => dof = Some(*d),
            ([_, d], Some(e)) if *d == e => {}
            _ => {
                return Err(shape_err(
                    "coefs",
                    "(n, dof), the same dof in every piece",
                    &o.shape,
                ));
            }
        }
    }
    let starts = vector("starts", starts)?;
    let ts = vector("ts", ts)?;
    let lim = [
        vector("velocity", velocity)?,
        vector("acceleration", acceleration)?,
        vector("jerk", jerk)?,
    ];
    let curve = Curve {
        pieces: t
            .iter()
            .zip(&c)
            .zip(&degrees)
            .map(|((t, c), &degree)| Piece {
                knots: &t.data,
                coefs: &c.data,
                degree,
            })
            .collect(),
        starts: starts.data.clone(),
        span,
        dof: dof.unwrap_or(0),
    };
    let r = run_detached(py, |_| {
        timing::limit_ratios(&curve, &ts.data, [&lim[0].data, &lim[1].data, &lim[2].data])
    })?;
    Ok((
        PyArray1::from_vec(py, r.velocity),
        PyArray1::from_vec(py, r.acceleration),
        PyArray1::from_vec(py, r.jerk),
    ))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(curve_limit_ratios, m)?)?;
    Ok(())
}
