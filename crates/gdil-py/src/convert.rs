//! numpy ↔ Rust conversion and the detached-run helper.
//!
//! Inputs are **copied** into owned `Vec`s before the GIL is released:
//! reading a numpy buffer while detached is not proven sound
//! (rust-numpy#497) and the inputs are small compared to the work.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::ThreadId;
use std::time::{Duration, Instant};

use gdil_core::Interrupt;
use numpy::{PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;

use crate::errors::{invalid, shape_err, to_py};

/// A float64 array copied out of numpy: row-major data plus its shape.
pub struct Owned {
    pub data: Vec<f64>,
    pub shape: Vec<usize>,
}

impl Owned {
    /// Copy any float64 numpy array (any layout; strided views included).
    pub fn from_array(arr: &PyReadonlyArrayDyn<'_, f64>) -> Self {
        let shape = arr.shape().to_vec();
        // `as_slice` also succeeds for Fortran-ordered arrays (in memory
        // order), so take the fast path only for C order.
        let data = match arr.as_slice() {
            Ok(s) if arr.is_c_contiguous() => s.to_vec(),
            // Fortran order or a strided view: iterate in logical (C) order.
            _ => arr.as_array().iter().copied().collect(),
        };
        Owned { data, shape }
    }

    /// Require `ndim` dimensions; returns the shape.
    pub fn require_ndim(&self, arg: &str, ndim: usize, expected: &str) -> PyResult<&[usize]> {
        if self.shape.len() != ndim {
            return Err(shape_err(arg, expected, &self.shape));
        }
        Ok(&self.shape)
    }

    /// View as `(rows, cols)`; a 1-D array is one row when `allow_1d`.
    pub fn as_matrix(&self, arg: &str, expected: &str) -> PyResult<(usize, usize)> {
        match self.shape.as_slice() {
            [r, c] => Ok((*r, *c)),
            _ => Err(shape_err(arg, expected, &self.shape)),
        }
    }
}

/// Extract a float64 array argument, rejecting other dtypes with a
/// `ValueError` that names the argument (the Python layer converts
/// int/float32 input before calling in).
pub fn extract(arg: &str, obj: &Bound<'_, PyAny>) -> PyResult<Owned> {
    match obj.extract::<PyReadonlyArrayDyn<'_, f64>>() {
        Ok(a) => Ok(Owned::from_array(&a)),
        Err(_) => Err(invalid(
            arg,
            "must be a float64 numpy array (use np.asarray(x, dtype=float))",
        )),
    }
}

/// Row-major `Vec` + shape → a new numpy array (no copy of the buffer).
pub fn to_numpy<'py>(
    py: Python<'py>,
    data: Vec<f64>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let arr = numpy::PyArray1::from_vec(py, data);
    arr.reshape(shape.to_vec())
        .map_err(|e| invalid("output", e))
}

/// Ctrl-C hook handed to a detached kernel.
///
/// Signals are only delivered to Python's main thread, so only the thread
/// that created the hook polls (`Python::attach` + `check_signals`, at most
/// every 50 ms); once a signal is seen the shared `stop` flag makes every
/// thread — rayon workers included — stop at its next [`Interrupt::check`].
/// Kernels that do their work on rayon workers while the calling thread only
/// waits go through [`run_detached_watched`], where the calling thread polls
/// in a loop instead.
pub struct SignalHook {
    start: Instant,
    last_ms: AtomicU64,
    owner: ThreadId,
    poll_here: bool,
    stop: AtomicBool,
}

impl SignalHook {
    pub fn new() -> Self {
        SignalHook {
            start: Instant::now(),
            last_ms: AtomicU64::new(0),
            owner: std::thread::current().id(),
            poll_here: true,
            stop: AtomicBool::new(false),
        }
    }

    /// A hook that only reads the flag (a watcher thread polls for it).
    fn watched() -> Self {
        SignalHook {
            poll_here: false,
            ..SignalHook::new()
        }
    }
}

impl Interrupt for SignalHook {
    fn should_stop(&self) -> bool {
        if self.stop.load(Ordering::Relaxed) {
            return true;
        }
        if !self.poll_here || std::thread::current().id() != self.owner {
            return false;
        }
        let now = self.start.elapsed().as_millis() as u64;
        let last = self.last_ms.load(Ordering::Relaxed);
        if now < last + 50 {
            return false;
        }
        self.last_ms.store(now, Ordering::Relaxed);
        // Off the main thread `check_signals` is a no-op.
        let hit = Python::attach(|py| py.check_signals().is_err());
        if hit {
            self.stop.store(true, Ordering::Relaxed);
        }
        hit
    }
}

/// Run a core kernel with the GIL released and Ctrl-C polling, mapping its
/// error to the `gdil.errors` hierarchy.
pub fn run_detached<T, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    T: Send,
    F: Send + FnOnce(&SignalHook) -> gdil_core::Result<T>,
{
    let hook = SignalHook::new();
    let r = py.detach(|| f(&hook));
    finish(&hook, r)
}

/// Polling consumes Python's pending KeyboardInterrupt: when a kernel
/// finished anyway after the hook fired, raise it here so it is never lost.
fn finish<T>(hook: &SignalHook, r: gdil_core::Result<T>) -> PyResult<T> {
    if hook.stop.load(Ordering::Relaxed) {
        return Err(PyKeyboardInterrupt::new_err("interrupted by the user"));
    }
    to_py(r)
}

/// [`run_detached`] for kernels that run on rayon workers while the calling
/// thread waits (e.g. `align`): the kernel runs on a scoped thread and the
/// calling thread polls for Ctrl-C every 20 ms, raising the stop flag that
/// the workers check.
pub fn run_detached_watched<T, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    T: Send,
    F: Send + FnOnce(&SignalHook) -> gdil_core::Result<T>,
{
    let hook = SignalHook::watched();
    let r = py.detach(|| {
        let watcher = std::thread::current();
        // Set before the unpark: `is_finished` turns true only once the thread
        // has exited, after the wake-up token was consumed, which cost a full
        // 20 ms tick on about half of the short calls.
        let done = AtomicBool::new(false);
        std::thread::scope(|s| {
            let h = s.spawn(|| {
                let r = f(&hook);
                done.store(true, Ordering::Release);
                watcher.unpark(); // wake the watcher at once, not at its next tick
                r
            });
            while !done.load(Ordering::Acquire) && !h.is_finished() {
                std::thread::park_timeout(Duration::from_millis(20));
                if Python::attach(|py| py.check_signals().is_err()) {
                    hook.stop.store(true, Ordering::Relaxed);
                }
            }
            match h.join() {
                Ok(r) => r,
                Err(payload) => std::panic::resume_unwind(payload),
            }
        })
    });
    finish(&hook, r)
}
