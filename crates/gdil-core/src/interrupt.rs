//! Cooperative cancellation for long kernels (EM, PSO paths, alignment).
//!
//! A kernel calls [`Interrupt::check`] every so often; the Python binding
//! passes a hook that re-attaches to the interpreter and polls for Ctrl-C, so
//! a long fit raises `KeyboardInterrupt` instead of hanging the prompt.

use crate::error::{GdilError, Result};

/// Polled by long kernels; returning `true` aborts with [`GdilError::Interrupted`].
pub trait Interrupt: Sync {
    fn should_stop(&self) -> bool;

    /// `Err(Interrupted)` when the hook asks to stop.
    fn check(&self) -> Result<()> {
        if self.should_stop() {
            Err(GdilError::Interrupted)
        } else {
            Ok(())
        }
    }
}

/// Never interrupts (the default for pure-Rust callers).
#[derive(Debug, Clone, Copy, Default)]
pub struct Never;

impl Interrupt for Never {
    fn should_stop(&self) -> bool {
        false
    }
}

impl<F: Fn() -> bool + Sync> Interrupt for F {
    fn should_stop(&self) -> bool {
        self()
    }
}
