//! Input validation shared by every kernel: shapes and finiteness.

use crate::error::{GdilError, Result};

/// `data` must hold `rows × cols` values (row-major).
pub fn matrix(arg: &'static str, data: &[f64], rows: usize, cols: usize) -> Result<()> {
    if rows.checked_mul(cols) != Some(data.len()) {
        return Err(GdilError::Shape {
            arg,
            expected: format!("({rows}, {cols}) = {} values", rows.saturating_mul(cols)),
            got: format!("{} values", data.len()),
        });
    }
    Ok(())
}

/// Every value must be finite.
pub fn finite(arg: &'static str, data: &[f64]) -> Result<()> {
    match data.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(GdilError::NonFinite { arg, index }),
        None => Ok(()),
    }
}

/// At least `min` rows.
pub fn min_rows(arg: &'static str, rows: usize, min: usize) -> Result<()> {
    if rows < min {
        return Err(GdilError::invalid(
            arg,
            format!("needs at least {min} sample(s), got {rows}"),
        ));
    }
    Ok(())
}

/// Shape and finiteness of a row-major matrix in one call.
pub fn finite_matrix(arg: &'static str, data: &[f64], rows: usize, cols: usize) -> Result<()> {
    matrix(arg, data, rows, cols)?;
    finite(arg, data)
}

/// Every computed value must be finite: a kernel whose result over- or
/// underflowed (e.g. inputs near ±1e300) reports [`GdilError::Numerical`]
/// instead of returning NaN/inf silently.
pub fn finite_output(what: &str, data: &[f64]) -> Result<()> {
    match data.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(GdilError::Numerical(format!(
            "{what}: non-finite result at flat index {i} (over/underflow; rescale the inputs)"
        ))),
        None => Ok(()),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;

    #[test]
    fn finite_output_flags_overflow() {
        assert!(finite_output("x", &[1.0, -2.0]).is_ok());
        assert!(matches!(
            finite_output("x", &[1.0, f64::INFINITY]),
            Err(GdilError::Numerical(_))
        ));
        assert!(finite_output("x", &[f64::NAN]).is_err());
    }
}
