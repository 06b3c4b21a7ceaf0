//! Ctrl-C during long calls. The computations run with the GIL released, where Python cannot
//! run its signal handlers; the Rust loops ask a poll at bounded intervals of work (every
//! `ecc_sim::run::PROGRESS_EVERY` grid steps, a few milliseconds), and the poll re-attaches to
//! the interpreter every [`CHECK_EVERY`] of wall time to run them (`Python::check_signals`). A
//! handler that raises (the default `KeyboardInterrupt`) stops the computation, which unwinds
//! by its normal error path (temporary files removed), and the exception is raised from the
//! call.

use crate::errors::{Error, Result};
use pyo3::marker::Ungil;
use pyo3::prelude::*;
use std::time::{Duration, Instant};

/// Wall time between two signal checks: well inside the 50 ms a Ctrl-C must be answered in,
/// and rare enough that re-attaching costs nothing measurable.
pub const CHECK_EVERY: Duration = Duration::from_millis(20);

/// Runs `f` with the GIL released, handing it a poll that says whether to stop: true once a
/// Python signal handler raised. Then returns that exception instead of `f`'s result.
///
/// # Errors
/// The exception a signal handler raised (`KeyboardInterrupt`), else `f`'s value.
pub fn detach_polling<T, F>(py: Python<'_>, f: F) -> Result<T>
where
    T: Ungil + Send,
    F: Ungil + Send + FnOnce(&mut dyn FnMut() -> bool) -> T,
{
    let mut pending: Option<PyErr> = None;
    let value = {
        let pending = &mut pending;
        py.detach(move || {
            let mut last = Instant::now();
            let mut poll = || {
                if pending.is_some() {
                    return true;
                }
                if last.elapsed() < CHECK_EVERY {
                    return false;
                }
                last = Instant::now();
                if let Err(e) = Python::attach(|py| py.check_signals()) {
                    *pending = Some(e);
                }
                pending.is_some()
            };
            f(&mut poll)
        })
    };
    match pending {
        Some(e) => Err(Error::Py(e)),
        None => Ok(value),
    }
}

/// Runs Python's signal handlers now: before results are converted to numpy arrays, so that a
/// Ctrl-C pressed at the end of a computation is raised as itself, not inside a conversion.
///
/// # Errors
/// The exception a handler raised.
pub fn check(py: Python<'_>) -> Result<()> {
    py.check_signals().map_err(Error::Py)
}
