//! `CompassParams` and `ParamSpec`: the compass biped's physical parameters, validated.

use crate::convert::{float, float_or_none};
use crate::errors::Result;
use ecc_core::params::{CompassParams, ParamSpec};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The seven fields in constructor order (for pickling).
type Fields7 = (f64, f64, f64, f64, f64, f64, f64);

/// The compass-like biped's parameters (Fig. 1 right, Table 1), validated on construction.
///
/// Planar, point masses: hip mass `m_h` (kg); each leg a point mass `m` (kg) at distance `a` (m)
/// from its foot and `b` (m) from the hip, `l = a + b` (m, defaults to `a + b`). `g` is gravity
/// (m/s²), `phi` the slope (rad, `> 0` downhill toward +x; it only moves the heel-strike surface).
/// The defaults are the paper's Table 1 machine on level ground.
///
/// Raises `ParamError` (a `ValueError`) naming the first invalid field.
#[pyclass(name = "CompassParams", module = "ecc", frozen, eq, from_py_object)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PyCompassParams {
    /// The wrapped Rust value.
    pub inner: CompassParams,
}

impl PyCompassParams {
    /// Validated wrapper.
    pub fn new_checked(p: CompassParams) -> Result<Self> {
        p.validate()?;
        Ok(Self { inner: p })
    }
}

#[pymethods]
impl PyCompassParams {
    #[new]
    #[pyo3(signature = (m_h = 3.0, m = 0.4, a = 0.215, b = 0.465, l = None, g = 9.81, phi = 0.0))]
    fn new(
        #[pyo3(from_py_with = float)] m_h: f64,
        #[pyo3(from_py_with = float)] m: f64,
        #[pyo3(from_py_with = float)] a: f64,
        #[pyo3(from_py_with = float)] b: f64,
        #[pyo3(from_py_with = float_or_none)] l: Option<f64>,
        #[pyo3(from_py_with = float)] g: f64,
        #[pyo3(from_py_with = float)] phi: f64,
    ) -> Result<Self> {
        Self::new_checked(CompassParams {
            m_h,
            m,
            a,
            b,
            l: l.unwrap_or(a + b),
            g,
            phi,
        })
    }

    /// The paper's experimental machine (Table 1) on level ground: `m_h = 3.0`, `m = 0.4`,
    /// `a = 0.215`, `b = 0.465`, `l = 0.680`, `g = 9.81`.
    #[staticmethod]
    fn table1() -> Self {
        Self {
            inner: CompassParams::table1(),
        }
    }

    /// Goswami et al.'s compass gait: `m_h = 10`, `m = 5`, `a = b = 0.5`, `l = 1`.
    #[staticmethod]
    fn goswami() -> Self {
        Self {
            inner: CompassParams::goswami(),
        }
    }

    /// The specification of every field (name, unit, default, bounds, meaning), in order.
    #[staticmethod]
    fn specs() -> Vec<PyParamSpec> {
        CompassParams::SPECS
            .iter()
            .map(|s| PyParamSpec { inner: *s })
            .collect()
    }

    /// The same machine on a slope `phi` (rad).
    fn with_slope(&self, #[pyo3(from_py_with = float)] phi: f64) -> Result<Self> {
        Self::new_checked(self.inner.with_slope(phi))
    }

    /// A copy with the given fields changed, validated. Changing `a` or `b` without `l` keeps
    /// `l = a + b`.
    #[pyo3(signature = (*, m_h = None, m = None, a = None, b = None, l = None, g = None, phi = None))]
    #[allow(clippy::too_many_arguments)]
    fn replace(
        &self,
        #[pyo3(from_py_with = float_or_none)] m_h: Option<f64>,
        #[pyo3(from_py_with = float_or_none)] m: Option<f64>,
        #[pyo3(from_py_with = float_or_none)] a: Option<f64>,
        #[pyo3(from_py_with = float_or_none)] b: Option<f64>,
        #[pyo3(from_py_with = float_or_none)] l: Option<f64>,
        #[pyo3(from_py_with = float_or_none)] g: Option<f64>,
        #[pyo3(from_py_with = float_or_none)] phi: Option<f64>,
    ) -> Result<Self> {
        let mut p = self.inner;
        for (k, v) in [
            ("m_h", m_h),
            ("m", m),
            ("a", a),
            ("b", b),
            ("l", l),
            ("g", g),
            ("phi", phi),
        ] {
            if let Some(v) = v {
                p.set(k, v);
            }
        }
        if (a.is_some() || b.is_some()) && l.is_none() {
            p.l = p.a + p.b;
        }
        Self::new_checked(p)
    }

    /// Every field by name.
    #[allow(clippy::wrong_self_convention)] // Python's name
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for s in CompassParams::SPECS.iter() {
            d.set_item(s.name, self.inner.get(s.name).unwrap_or(f64::NAN))?;
        }
        Ok(d)
    }

    /// Hip mass, kg.
    #[getter]
    fn m_h(&self) -> f64 {
        self.inner.m_h
    }
    /// Leg mass, kg.
    #[getter]
    fn m(&self) -> f64 {
        self.inner.m
    }
    /// Foot → leg mass distance, m.
    #[getter]
    fn a(&self) -> f64 {
        self.inner.a
    }
    /// Leg mass → hip distance, m.
    #[getter]
    fn b(&self) -> f64 {
        self.inner.b
    }
    /// Leg length `a + b`, m.
    #[getter]
    fn l(&self) -> f64 {
        self.inner.l
    }
    /// Gravity, m/s².
    #[getter]
    fn g(&self) -> f64 {
        self.inner.g
    }
    /// Slope, rad (`> 0`: downhill toward +x).
    #[getter]
    fn phi(&self) -> f64 {
        self.inner.phi
    }

    fn __repr__(&self) -> String {
        let p = &self.inner;
        format!(
            "CompassParams(m_h={:?}, m={:?}, a={:?}, b={:?}, l={:?}, g={:?}, phi={:?})",
            p.m_h, p.m, p.a, p.b, p.l, p.g, p.phi
        )
    }

    /// Pickling: the constructor and every field.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> (Bound<'py, pyo3::types::PyType>, Fields7) {
        let p = slf.get().inner;
        (slf.get_type(), (p.m_h, p.m, p.a, p.b, p.l, p.g, p.phi))
    }
}

/// Name, unit, default and accepted range of one parameter (`CompassParams.specs()`).
#[pyclass(name = "ParamSpec", module = "ecc", frozen)]
#[derive(Debug, Clone, Copy)]
pub struct PyParamSpec {
    inner: ParamSpec,
}

impl PyParamSpec {
    /// Wraps a spec (also the kneed biped's, `KneedParams.specs()`).
    pub fn from_spec(s: ParamSpec) -> Self {
        Self { inner: s }
    }
}

#[pymethods]
impl PyParamSpec {
    /// Field name.
    #[getter]
    fn name(&self) -> &'static str {
        self.inner.name
    }
    /// SI unit.
    #[getter]
    fn unit(&self) -> &'static str {
        self.inner.unit
    }
    /// Value in the paper's Table 1 machine.
    #[getter]
    fn default(&self) -> f64 {
        self.inner.default
    }
    /// Smallest accepted value (exclusive when it is 0, for masses and lengths).
    #[getter]
    fn min(&self) -> f64 {
        self.inner.min
    }
    /// Largest accepted value.
    #[getter]
    fn max(&self) -> f64 {
        self.inner.max
    }
    /// What it is.
    #[getter]
    fn doc(&self) -> &'static str {
        self.inner.doc
    }
    fn __repr__(&self) -> String {
        let s = &self.inner;
        format!(
            "ParamSpec(name={:?}, unit={:?}, default={:?}, min={:?}, max={:?}, doc={:?})",
            s.name, s.unit, s.default, s.min, s.max, s.doc
        )
    }
}
