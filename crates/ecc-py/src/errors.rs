//! The one place where Rust errors become Python exceptions.
//!
//! | Rust | Python | attributes |
//! |---|---|---|
//! | [`ecc_core::error::ParamError`] | `ecc.ParamError(ValueError)` | `field`, `kind`, `value`, `range`, `unit` |
//! | [`ecc_core::error::StateError`], a non-finite input array | `ecc.StateError(ValueError)` | `field`, `index` |
//! | [`ScenarioError`] `Unknown`, `Parse`, `Invalid` | `ecc.ScenarioError(ValueError)` | `kind`, `field` |
//! | [`ScenarioError::Io`] | `OSError` | |
//! | [`MapError`] `NoReturn`, `Timeout`, `NoConvergence` | `ecc.PoincareError(RuntimeError)` | `kind`, `residual`, `outcome` |
//! | [`MapError::Param`] | `ecc.ParamError` | as above |
//! | [`LogError::Io`] | `FileNotFoundError`, `PermissionError`, … (`OSError` by `io::ErrorKind`) | |
//! | [`LogError::InvalidPath`], [`LogError::InvalidInput`] | `ValueError` | |
//! | other [`LogError`]s, MCAP read errors | `ecc.LogError(OSError)` | |
//! | a wrong shape, a missing argument | `ValueError`, `TypeError` | |
//!
//! Every binding returns [`Result`]`<T>`; `?` converts any of the Rust errors above through
//! [`Error`], and [`From<Error> for PyErr`] builds the exception. Nothing in the bindings panics:
//! a panic would surface as `pyo3_runtime.PanicException`, which is a bug.

use ecc_core::error::{ParamError, ParamErrorKind, StateError};
use ecc_sim::log::LogError;
use ecc_sim::poincare::MapError;
use ecc_sim::record::Outcome;
use ecc_sim::scenario::ScenarioError;
use pyo3::exceptions::{
    PyFileExistsError, PyFileNotFoundError, PyIsADirectoryError, PyOSError, PyPermissionError, PyTypeError,
    PyValueError,
};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use pyo3::IntoPyObjectExt;

/// The exception types (module `ecc`).
pub mod exc {
    use pyo3::exceptions::{PyOSError, PyRuntimeError, PyValueError};

    pyo3::create_exception!(
        ecc,
        ParamError,
        PyValueError,
        "An invalid parameter, gain or setting. `field` names it (`\"m_h\"`, `\"lambda\"`, `\"h\"`), \
         `kind` says what is wrong (`\"non_finite\"`, `\"not_positive\"`, `\"negative\"`, \
         `\"out_of_range\"`, `\"length_mismatch\"`), `value` is the value given, `range` the accepted \
         `(lo, hi)` and `unit` its unit."
    );
    pyo3::create_exception!(
        ecc,
        StateError,
        PyValueError,
        "A state or input array with a NaN or infinite entry. `field` names the entry (`\"theta1\"`, \
         `\"dtheta2\"`, `\"u1\"`, …) and `index` the row of a batch (`None` for a single state)."
    );
    pyo3::create_exception!(
        ecc,
        ScenarioError,
        PyValueError,
        "A scenario that cannot be loaded. `kind` is `\"unknown\"` (no such name or file), `\"parse\"` \
         (TOML syntax, an unknown key or a wrong type) or `\"invalid\"` (a value out of range); \
         `field` is the dotted key (`\"model.m_h\"`) for `\"invalid\"`, else `None`."
    );
    pyo3::create_exception!(
        ecc,
        PoincareError,
        PyRuntimeError,
        "The return map could not be evaluated or Newton did not converge. `kind` is `\"no_return\"` \
         (the walker fell: see `outcome`), `\"timeout\"` (no heel strike in time) or \
         `\"no_convergence\"` (see `residual`)."
    );
    pyo3::create_exception!(
        ecc,
        LogError,
        PyOSError,
        "An MCAP log could not be written or read (the MCAP writer or reader failed, or a message \
         is not what the ecc schema says)."
    );
}

/// Any error of the bindings.
#[derive(Debug)]
pub enum Error {
    /// Already a Python exception.
    Py(PyErr),
    /// An invalid parameter.
    Param(ParamError),
    /// A non-finite state entry; `index` is the batch row.
    State {
        /// The entry.
        field: String,
        /// The row of a batch.
        index: Option<usize>,
    },
    /// A scenario that cannot be loaded.
    Scenario(ScenarioError),
    /// The return map failed.
    Map(MapError),
    /// Writing a log failed.
    Log(LogError),
    /// Reading a log failed (MCAP reader errors, unexpected messages).
    LogRead(String),
    /// An input of the wrong shape or kind (`ValueError`).
    Value(String),
    /// An input of the wrong type or a missing argument (`TypeError`).
    Type(String),
}

/// The result type of every binding.
pub type Result<T> = std::result::Result<T, Error>;

impl From<PyErr> for Error {
    fn from(e: PyErr) -> Self {
        Error::Py(e)
    }
}
impl From<ParamError> for Error {
    fn from(e: ParamError) -> Self {
        Error::Param(e)
    }
}
impl From<StateError> for Error {
    fn from(e: StateError) -> Self {
        Error::State {
            field: e.field.to_string(),
            index: None,
        }
    }
}
impl From<ScenarioError> for Error {
    fn from(e: ScenarioError) -> Self {
        Error::Scenario(e)
    }
}
impl From<MapError> for Error {
    fn from(e: MapError) -> Self {
        match e {
            MapError::Param(p) => Error::Param(p),
            other => Error::Map(other),
        }
    }
}
impl From<LogError> for Error {
    fn from(e: LogError) -> Self {
        Error::Log(e)
    }
}
impl From<mcap::McapError> for Error {
    fn from(e: mcap::McapError) -> Self {
        Error::LogRead(format!("reading MCAP failed: {e}"))
    }
}

/// The name of a [`ParamErrorKind`] as Python sees it.
pub fn param_kind_name(k: ParamErrorKind) -> &'static str {
    match k {
        ParamErrorKind::NonFinite => "non_finite",
        ParamErrorKind::NotPositive => "not_positive",
        ParamErrorKind::Negative => "negative",
        ParamErrorKind::OutOfRange => "out_of_range",
        ParamErrorKind::LengthMismatch => "length_mismatch",
        _ => "invalid",
    }
}

/// An exception instance of type `E` with `message`, then `attrs` set on it.
pub(crate) fn with_attrs<'py, E: pyo3::PyTypeInfo>(
    py: Python<'py>,
    message: String,
    attrs: &[(&str, Bound<'py, PyAny>)],
) -> PyErr {
    let build = || -> PyResult<PyErr> {
        let exc = py.get_type::<E>().call1(PyTuple::new(py, [message.as_str()])?)?;
        for (k, v) in attrs {
            exc.setattr(*k, v)?;
        }
        Ok(PyErr::from_value(exc))
    };
    build().unwrap_or_else(|e| e)
}

fn io_error(kind: std::io::ErrorKind, message: String) -> PyErr {
    use std::io::ErrorKind as K;
    match kind {
        K::NotFound => PyFileNotFoundError::new_err(message),
        K::PermissionDenied => PyPermissionError::new_err(message),
        K::AlreadyExists => PyFileExistsError::new_err(message),
        K::IsADirectory => PyIsADirectoryError::new_err(message),
        K::NotADirectory => pyo3::exceptions::PyNotADirectoryError::new_err(message),
        _ => PyOSError::new_err(message),
    }
}

fn outcome_object<'py>(py: Python<'py>, o: &Outcome) -> Bound<'py, PyAny> {
    match Bound::new(py, crate::sim::PyOutcome::from(*o)) {
        Ok(b) => b.into_any(),
        Err(_) => py.None().into_bound(py),
    }
}

/// Builds the Python exception for an [`Error`] (needs the interpreter for the attributes).
fn to_pyerr<'py>(py: Python<'py>, e: Error) -> PyErr {
    let none = || py.None().into_bound(py);
    let obj = |v: PyResult<Bound<'py, PyAny>>| -> Bound<'py, PyAny> {
        v.unwrap_or_else(|_| py.None().into_bound(py))
    };
    match e {
        Error::Py(e) => e,
        Error::Param(p) => with_attrs::<exc::ParamError>(
            py,
            p.to_string(),
            &[
                ("field", obj(p.field.into_bound_py_any(py))),
                ("kind", obj(param_kind_name(p.kind).into_bound_py_any(py))),
                ("value", obj(p.value.into_bound_py_any(py))),
                ("range", obj(p.range.into_bound_py_any(py))),
                ("unit", obj(p.unit.into_bound_py_any(py))),
            ],
        ),
        Error::State { field, index } => {
            let at = index.map(|i| format!(" (row {i})")).unwrap_or_default();
            with_attrs::<exc::StateError>(
                py,
                format!("state entry `{field}` is not a finite number{at}"),
                &[
                    ("field", obj(field.into_bound_py_any(py))),
                    ("index", obj(index.into_bound_py_any(py))),
                ],
            )
        }
        Error::Scenario(ScenarioError::Io { path, message }) => {
            PyOSError::new_err(format!("cannot read scenario `{path}`: {message}"))
        }
        Error::Scenario(s) => {
            let (kind, field) = match &s {
                ScenarioError::Unknown(_) => ("unknown", None),
                ScenarioError::Parse(_) => ("parse", None),
                ScenarioError::Invalid { field, .. } => ("invalid", Some(field.clone())),
                ScenarioError::Io { .. } => ("io", None),
            };
            with_attrs::<exc::ScenarioError>(
                py,
                s.to_string(),
                &[
                    ("kind", obj(kind.into_bound_py_any(py))),
                    ("field", obj(field.into_bound_py_any(py))),
                ],
            )
        }
        Error::Map(MapError::Interrupted) => pyo3::exceptions::PyKeyboardInterrupt::new_err("interrupted"),
        Error::Map(m) => {
            let (kind, residual, outcome) = match &m {
                MapError::NoReturn(o) => ("no_return", None, outcome_object(py, o)),
                MapError::Timeout => ("timeout", None, none()),
                MapError::NoConvergence { residual } => ("no_convergence", Some(*residual), none()),
                MapError::Param(_) => ("param", None, none()),
                MapError::Interrupted => ("interrupted", None, none()),
            };
            with_attrs::<exc::PoincareError>(
                py,
                m.to_string(),
                &[
                    ("kind", obj(kind.into_bound_py_any(py))),
                    ("residual", obj(residual.into_bound_py_any(py))),
                    ("outcome", outcome),
                ],
            )
        }
        Error::Log(l) => match &l {
            LogError::Io { source, .. } => io_error(source.kind(), l.to_string()),
            LogError::InvalidPath { .. } | LogError::InvalidInput(_) | LogError::Output(_) => {
                PyValueError::new_err(l.to_string())
            }
            _ => exc::LogError::new_err(l.to_string()),
        },
        Error::LogRead(m) => exc::LogError::new_err(m),
        Error::Value(m) => PyValueError::new_err(m),
        Error::Type(m) => PyTypeError::new_err(m),
    }
}

impl From<Error> for PyErr {
    fn from(e: Error) -> PyErr {
        match e {
            Error::Py(e) => e,
            other => Python::attach(|py| to_pyerr(py, other)),
        }
    }
}

/// An I/O error while reading a log, with the path, as the right `OSError` subclass.
pub fn read_io_error(path: &str, e: &std::io::Error) -> Error {
    Error::Py(io_error(e.kind(), format!("cannot read `{path}`: {e}")))
}

/// Registers the exception types on the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    for (name, ty) in [
        ("ParamError", py.get_type::<exc::ParamError>()),
        ("StateError", py.get_type::<exc::StateError>()),
        ("ScenarioError", py.get_type::<exc::ScenarioError>()),
        ("PoincareError", py.get_type::<exc::PoincareError>()),
        ("LogError", py.get_type::<exc::LogError>()),
    ] {
        m.add(name, ty)?;
    }
    Ok(())
}
