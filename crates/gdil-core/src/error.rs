//! The one error type of the core. The Python binding maps each variant to a
//! class of `gdil.errors` (all of them `ValueError`s except `Interrupted`).

use thiserror::Error;

/// Errors a kernel can return. Messages name the argument and say what to do.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GdilError {
    /// An argument has the wrong shape or length.
    #[error("{arg} must have shape {expected}, got {got}")]
    Shape {
        arg: &'static str,
        expected: String,
        got: String,
    },
    /// An argument holds NaN or ±inf.
    #[error(
        "{arg} contains a non-finite value (NaN or inf) at flat index {index}; clean or drop those samples"
    )]
    NonFinite { arg: &'static str, index: usize },
    /// An argument is out of its documented domain.
    #[error("{arg}: {msg}")]
    InvalidInput { arg: &'static str, msg: String },
    /// The numbers are valid but the problem is degenerate (e.g. a covariance
    /// that is not positive definite even after regularisation).
    #[error("{0}")]
    Numerical(String),
    /// A long kernel was cancelled through its [`crate::Interrupt`] hook.
    #[error("interrupted")]
    Interrupted,
}

impl GdilError {
    /// Shorthand for [`GdilError::InvalidInput`].
    pub fn invalid(arg: &'static str, msg: impl Into<String>) -> Self {
        GdilError::InvalidInput {
            arg,
            msg: msg.into(),
        }
    }

    /// The error with `where_: ` before an [`GdilError::InvalidInput`] message
    /// (which row, pose, waypoint or task of a batch it is about); other
    /// errors unchanged.
    pub fn within(self, where_: impl std::fmt::Display) -> Self {
        match self {
            GdilError::InvalidInput { arg, msg } => GdilError::InvalidInput {
                arg,
                msg: format!("{where_}: {msg}"),
            },
            other => other,
        }
    }
}

/// Result alias used by every kernel.
pub type Result<T> = std::result::Result<T, GdilError>;
