//! numpy in, numpy out: reading array-likes into fixed-width rows (with the NaN check at the API
//! edge) and writing rows back as arrays.
//!
//! An input of shape `(W,)` is one row, an input of shape `(n, W)` a batch of `n` rows; inputs of
//! one call broadcast against each other when one of them is a single row. A function of single
//! rows returns a float or an array of shape `(W,)` / `(2, 2)`; of a batch, arrays with a leading
//! dimension `n`.

use crate::errors::{Error, Result};
use ecc_core::state::CompassState;
use nalgebra::Vector2;
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{AllowTypeChange, IntoPyArray, PyArrayLikeDyn};
use pyo3::prelude::*;
use pyo3::IntoPyObjectExt;

/// Any array-like of floats (lists and integer arrays are converted).
pub type ArrayIn<'py> = PyArrayLikeDyn<'py, f64, AllowTypeChange>;

/// A float argument (`#[pyo3(from_py_with = float)]`): whatever pyo3's `f64` takes (floats,
/// ints, objects with `__float__`), except that an int beyond the float range is ±inf instead of
/// a bare `OverflowError`. The argument's own check then refuses it by name ("`duration` = inf:
/// must be a finite number"), as it refuses `float("inf")`; where inf is meaningful (a limit),
/// such an int means it.
///
/// # Errors
/// pyo3's `TypeError` for what is not a number.
pub fn float(obj: &Bound<'_, PyAny>) -> PyResult<f64> {
    use pyo3::exceptions::PyOverflowError;
    use pyo3::types::PyInt;
    match obj.extract::<f64>() {
        Ok(v) => Ok(v),
        Err(e) if obj.is_instance_of::<PyInt>() && e.is_instance_of::<PyOverflowError>(obj.py()) => {
            Ok(if obj.lt(0)? {
                f64::NEG_INFINITY
            } else {
                f64::INFINITY
            })
        }
        Err(e) => Err(e),
    }
}

/// [`float`] for an optional argument (`None` stays `None`).
///
/// # Errors
/// As [`float`].
pub fn float_or_none(obj: &Bound<'_, PyAny>) -> PyResult<Option<f64>> {
    if obj.is_none() {
        Ok(None)
    } else {
        float(obj).map(Some)
    }
}

/// Rows of width `W` read from an array-like.
#[derive(Debug, Clone)]
pub struct Rows<const W: usize> {
    /// The rows.
    pub rows: Vec<[f64; W]>,
    /// Whether the input had a leading batch dimension.
    pub batch: bool,
}

impl<const W: usize> Rows<W> {
    /// Row `i`, or the single row when not a batch (broadcasting).
    #[inline]
    pub fn at(&self, i: usize) -> [f64; W] {
        let j = if self.rows.len() == 1 { 0 } else { i };
        self.rows.get(j).copied().unwrap_or([f64::NAN; W])
    }
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.rows.len()
    }
    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }
}

/// Reads `a` as rows of width `W`; `names` are the entries' names for the NaN check (`None`: no
/// check).
pub fn rows<const W: usize>(what: &str, a: &ArrayIn<'_>, names: Option<&[&str; W]>) -> Result<Rows<W>> {
    let v = a.as_array();
    let shape = v.shape().to_vec();
    let batch = match shape.as_slice() {
        [w] if *w == W => false,
        [_, w] if *w == W => true,
        _ => {
            return Err(Error::Value(format!(
                "`{what}` must have shape ({W},) or (n, {W}), not {}",
                shape_text(&shape)
            )))
        }
    };
    let flat: Vec<f64> = v.iter().copied().collect();
    let mut rows = Vec::with_capacity(flat.len() / W.max(1));
    for chunk in flat.chunks_exact(W) {
        let mut r = [0.0; W];
        r.copy_from_slice(chunk);
        rows.push(r);
    }
    if batch && rows.is_empty() {
        return Err(Error::Value(format!("`{what}` is an empty batch")));
    }
    let out = Rows { rows, batch };
    if let Some(names) = names {
        check_finite(&out, names)?;
    }
    Ok(out)
}

/// `Ok` when every entry is finite, else the first bad entry by name (and row for a batch).
pub fn check_finite<const W: usize>(r: &Rows<W>, names: &[&str; W]) -> Result<()> {
    for (i, row) in r.rows.iter().enumerate() {
        for (k, v) in row.iter().enumerate() {
            if !v.is_finite() {
                return Err(Error::State {
                    field: names.get(k).copied().unwrap_or("?").to_string(),
                    index: r.batch.then_some(i),
                });
            }
        }
    }
    Ok(())
}

/// Reads a scalar or a 1-D array of times (`t`), checked finite.
pub fn times(what: &str, a: Option<&ArrayIn<'_>>) -> Result<Rows<1>> {
    let Some(a) = a else {
        return Ok(Rows {
            rows: vec![[0.0]],
            batch: false,
        });
    };
    let v = a.as_array();
    let batch = match v.ndim() {
        0 => false,
        1 => true,
        _ => {
            return Err(Error::Value(format!(
                "`{what}` must be a number or a 1-D array, not of shape {}",
                shape_text(v.shape())
            )))
        }
    };
    let rows: Vec<[f64; 1]> = v.iter().map(|&x| [x]).collect();
    let out = Rows { rows, batch };
    check_finite(&out, &[what])?;
    Ok(out)
}

/// The number of rows of a call from its inputs' row counts; an input with one row broadcasts.
pub fn broadcast(inputs: &[(&str, usize, bool)]) -> Result<(usize, bool)> {
    let batch = inputs.iter().any(|i| i.2);
    let n = inputs.iter().map(|i| i.1).max().unwrap_or(1);
    for (name, len, _) in inputs {
        if *len != n && *len != 1 {
            let all: Vec<String> = inputs.iter().map(|(k, l, _)| format!("{k}: {l}")).collect();
            return Err(Error::Value(format!(
                "inputs have different numbers of rows ({}); `{name}` must have {n} rows or 1",
                all.join(", ")
            )));
        }
    }
    Ok((n, batch))
}

fn shape_text(shape: &[usize]) -> String {
    match shape {
        [] => "()".into(),
        [a] => format!("({a},)"),
        _ => format!(
            "({})",
            shape.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", ")
        ),
    }
}

/// A state from one row of angles and one of rates.
#[inline]
pub fn state(theta: [f64; 2], dtheta: [f64; 2]) -> CompassState {
    CompassState::new(theta, dtheta)
}

/// `[v0, v1]`.
#[inline]
pub fn arr2(v: &Vector2<f64>) -> [f64; 2] {
    [v[0], v[1]]
}

/// Entry names of the angles.
pub const THETA: [&str; 2] = ["theta1", "theta2"];
/// Entry names of the rates.
pub const DTHETA: [&str; 2] = ["dtheta1", "dtheta2"];
/// Entry names of the accelerations.
pub const DDTHETA: [&str; 2] = ["ddtheta1", "ddtheta2"];
/// Entry names of the inputs.
pub const U: [&str; 2] = ["u1", "u2"];

/// Floats out: a float for a single row, a 1-D array for a batch.
pub fn out_scalar(py: Python<'_>, v: Vec<f64>, batch: bool) -> PyResult<Py<PyAny>> {
    if batch {
        Ok(Array1::from(v).into_pyarray(py).into_any().unbind())
    } else {
        v.first().copied().unwrap_or(f64::NAN).into_py_any(py)
    }
}

/// Booleans out: a bool for a single row, a 1-D array for a batch.
pub fn out_bool(py: Python<'_>, v: Vec<bool>, batch: bool) -> PyResult<Py<PyAny>> {
    if batch {
        Ok(Array1::from(v).into_pyarray(py).into_any().unbind())
    } else {
        v.first().copied().unwrap_or(false).into_py_any(py)
    }
}

/// Vectors out: shape `(W,)` or `(n, W)`.
pub fn out_rows<const W: usize>(py: Python<'_>, v: Vec<[f64; W]>, batch: bool) -> PyResult<Py<PyAny>> {
    if batch {
        Ok(array2(py, v)?.into_any().unbind())
    } else {
        let row = v.first().copied().unwrap_or([f64::NAN; W]);
        Ok(Array1::from(row.to_vec()).into_pyarray(py).into_any().unbind())
    }
}

/// 2×2 matrices out: shape `(2, 2)` or `(n, 2, 2)`.
pub fn out_mats(py: Python<'_>, v: Vec<[[f64; 2]; 2]>, batch: bool) -> PyResult<Py<PyAny>> {
    let n = v.len();
    let flat: Vec<f64> = v.into_iter().flat_map(|m| m.into_iter().flatten()).collect();
    if batch {
        let a = Array3::from_shape_vec((n, 2, 2), flat).map_err(shape_err)?;
        Ok(a.into_pyarray(py).into_any().unbind())
    } else {
        let a = Array2::from_shape_vec((2, 2), flat.into_iter().take(4).collect()).map_err(shape_err)?;
        Ok(a.into_pyarray(py).into_any().unbind())
    }
}

/// `(n, W)` array from rows, moving the data (no copy).
pub fn array2<const W: usize>(py: Python<'_>, v: Vec<[f64; W]>) -> PyResult<Bound<'_, numpy::PyArray2<f64>>> {
    let n = v.len();
    let a = Array2::from_shape_vec((n, W), v.into_flattened()).map_err(shape_err)?;
    Ok(a.into_pyarray(py))
}

/// `(W,)` array.
pub fn array1<const W: usize>(py: Python<'_>, v: [f64; W]) -> Bound<'_, numpy::PyArray1<f64>> {
    Array1::from(v.to_vec()).into_pyarray(py)
}

/// A 2×2 matrix as rows.
#[inline]
pub fn mat2(m: &nalgebra::Matrix2<f64>) -> [[f64; 2]; 2] {
    [[m[(0, 0)], m[(0, 1)]], [m[(1, 0)], m[(1, 1)]]]
}

fn shape_err(e: numpy::ndarray::ShapeError) -> PyErr {
    pyo3::exceptions::PyValueError::new_err(format!("internal shape error: {e}"))
}

/// Makes a numpy array read-only (results are immutable records).
pub fn freeze<'py, T>(a: Bound<'py, T>) -> PyResult<Bound<'py, PyAny>> {
    let a = a.into_any();
    let kw = pyo3::types::PyDict::new(a.py());
    kw.set_item("write", false)?;
    a.call_method("setflags", (), Some(&kw))?;
    Ok(a)
}

/// A Python `int` argument of any size, converted to a Rust integer by name: `-1` or `10**30`
/// for a count is a `ValueError` naming the argument and its range, not pyo3's bare
/// `OverflowError` ("out of range integral type conversion attempted"). A non-int is a
/// `TypeError` (bools and floats included, as for pyo3's own integer arguments).
#[derive(Debug, Clone)]
pub struct IntArg(std::result::Result<i128, String>);

impl<'a, 'py> FromPyObject<'a, 'py> for IntArg {
    type Error = PyErr;

    fn extract(obj: pyo3::Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        use pyo3::types::{PyBool, PyInt};
        if obj.is_instance_of::<PyBool>() || !obj.is_instance_of::<PyInt>() {
            return Err(pyo3::exceptions::PyTypeError::new_err(format!(
                "expected an int, not {}",
                obj.get_type().name()?
            )));
        }
        Ok(IntArg(match obj.extract::<i128>() {
            Ok(v) => Ok(v),
            // Larger than 128 bits: only its size is worth printing.
            Err(_) => {
                let digits = obj.str()?.to_string().trim_start_matches('-').len();
                let sign = if obj.lt(0)? { "-" } else { "" };
                Err(format!("{sign}an integer of {digits} digits"))
            }
        }))
    }
}

impl IntArg {
    /// A default value.
    pub const fn of(v: i128) -> Self {
        IntArg(Ok(v))
    }

    /// The value as `T`, or a `ValueError` naming `name` and the accepted range.
    ///
    /// # Errors
    /// [`Error::Value`] when the value does not fit.
    pub fn to<T>(&self, name: &str) -> Result<T>
    where
        T: TryFrom<i128> + num_bounds::Bounded,
    {
        let range = || format!("from {} to {}", T::MIN_TEXT, T::MAX_TEXT);
        match &self.0 {
            Ok(v) => T::try_from(*v)
                .map_err(|_| Error::Value(format!("`{name}` must be an integer {}, not {v}", range()))),
            Err(what) => Err(Error::Value(format!(
                "`{name}` must be an integer {}, not {what}",
                range()
            ))),
        }
    }

    /// [`to`](Self::to) for `u32` (counts: steps, samples, iterations).
    ///
    /// # Errors
    /// As [`to`](Self::to).
    pub fn to_u32(&self, name: &str) -> Result<u32> {
        self.to::<u32>(name)
    }
}

/// The printed bounds of the integer types [`IntArg`] converts to.
pub mod num_bounds {
    /// An integer type's bounds as text.
    pub trait Bounded {
        /// The smallest value.
        const MIN_TEXT: &'static str;
        /// The largest value.
        const MAX_TEXT: &'static str;
    }
    impl Bounded for u32 {
        const MIN_TEXT: &'static str = "0";
        const MAX_TEXT: &'static str = "4294967295";
    }
    impl Bounded for u64 {
        const MIN_TEXT: &'static str = "0";
        const MAX_TEXT: &'static str = "2**64 - 1";
    }
    impl Bounded for u8 {
        const MIN_TEXT: &'static str = "0";
        const MAX_TEXT: &'static str = "255";
    }
    impl Bounded for usize {
        const MIN_TEXT: &'static str = "0";
        const MAX_TEXT: &'static str = "18446744073709551615";
    }
}
