//! The kneed biped of §6 (Fig. 10, Table 2): `KneedParams`, `KneedModel` (Eq. 39: `M`, `C`, `g`,
//! energies, kinematics, momenta, ground reaction), its impacts (`KneeStrike`, Eqs. 41–43;
//! `KneedHeelStrike`) and the kneed ECC controller `KneedEcc` (Eq. 40). Numpy in, numpy out, in
//! the shape of the compass bindings ([`crate::model`], [`crate::control`]); every method is the
//! ecc-core function of the same name (`ecc_core::model::kneed`, `ecc_core::kneed`) evaluated row
//! by row. Nothing here calls ecc-sim: the simulator's side is [`crate::kneed_sim`].

use crate::control::{PyControlOutput, PyLimits};
use crate::convert::{
    array1, broadcast, float, float_or_none, out_bool, out_rows, out_scalar, rows, times, ArrayIn, Rows, U,
};
use crate::errors::{Error, Result};
use crate::model::PyGroundReaction;
use ecc_core::control::Limits;
use ecc_core::gains::GainTable;
use ecc_core::kneed::{self as kn, KneedController, KneedEcc};
use ecc_core::model::kneed::{KneedKinematics, KneedModel, KneedParams, KneedState};
use nalgebra::{Matrix3, Vector2, Vector3};
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use pyo3::IntoPyObjectExt;

/// Entry names of the kneed angles.
pub const THETA3: [&str; 3] = ["theta1", "theta2", "theta3"];
/// Entry names of the kneed rates.
pub const DTHETA3: [&str; 3] = ["dtheta1", "dtheta2", "dtheta3"];
/// Entry names of the kneed accelerations.
pub const DDTHETA3: [&str; 3] = ["ddtheta1", "ddtheta2", "ddtheta3"];

/// The nine fields in constructor order (for pickling).
type Fields9 = (f64, f64, f64, f64, f64, f64, f64, f64, f64);

// ---------------------------------------------------------------------------------------------
// KneedParams

/// The kneed biped's parameters (Fig. 10, Table 2), validated on construction.
///
/// Planar, point masses: hip mass `m_h`, thigh mass `m2` and shank mass `m3` (kg) on each leg;
/// the thigh mass sits `a2` (m) above the knee and `b2` below the hip, the shank mass `a3` above
/// the foot and `b3` below the knee. `g` is gravity (m/s²), `phi` the slope (rad, `> 0` downhill
/// toward +x). Every other quantity of Table 2 (`m1`, `a1`, `b1`, `l1`, `l2`, `l3`, `I`) is
/// derived by `KneedModel`. The defaults are the paper's Table 2 machine on level ground.
///
/// Raises `ParamError` (a `ValueError`) naming the first invalid field.
#[pyclass(name = "KneedParams", module = "ecc", frozen, eq, from_py_object)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PyKneedParams {
    /// The wrapped Rust value.
    pub inner: KneedParams,
}

impl PyKneedParams {
    /// Validated wrapper.
    pub fn new_checked(p: KneedParams) -> Result<Self> {
        p.validate()?;
        Ok(Self { inner: p })
    }
}

#[pymethods]
impl PyKneedParams {
    #[new]
    #[pyo3(signature = (m_h = 10.0, m2 = 3.0, m3 = 2.0, a2 = 0.2, b2 = 0.3, a3 = 0.25, b3 = 0.25, g = 9.81, phi = 0.0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        #[pyo3(from_py_with = float)] m_h: f64,
        #[pyo3(from_py_with = float)] m2: f64,
        #[pyo3(from_py_with = float)] m3: f64,
        #[pyo3(from_py_with = float)] a2: f64,
        #[pyo3(from_py_with = float)] b2: f64,
        #[pyo3(from_py_with = float)] a3: f64,
        #[pyo3(from_py_with = float)] b3: f64,
        #[pyo3(from_py_with = float)] g: f64,
        #[pyo3(from_py_with = float)] phi: f64,
    ) -> Result<Self> {
        Self::new_checked(KneedParams {
            m_h,
            m2,
            m3,
            a2,
            b2,
            a3,
            b3,
            g,
            phi,
        })
    }

    /// The paper's Table 2 machine on level ground: `m_h = 10`, `m2 = 3`, `m3 = 2` kg;
    /// `a2 = 0.20`, `b2 = 0.30`, `a3 = b3 = 0.25` m; `g = 9.81` (derived: `m1 = 5.0`, `l1 = 1.0`,
    /// `a1 = 0.52`, `b1 = 0.48` m, `I = 0.243` kg·m²).
    #[staticmethod]
    fn table2() -> Self {
        Self {
            inner: KneedParams::table2(),
        }
    }

    /// The specification of every field (name, unit, default, bounds, meaning), in order.
    #[staticmethod]
    fn specs() -> Vec<crate::params::PyParamSpec> {
        KneedParams::SPECS
            .iter()
            .map(|s| crate::params::PyParamSpec::from_spec(*s))
            .collect()
    }

    /// The same machine on a slope `phi` (rad).
    fn with_slope(&self, #[pyo3(from_py_with = float)] phi: f64) -> Result<Self> {
        Self::new_checked(self.inner.with_slope(phi))
    }

    /// A copy with the given fields changed, validated.
    #[pyo3(signature = (*, m_h = None, m2 = None, m3 = None, a2 = None, b2 = None, a3 = None, b3 = None, g = None, phi = None))]
    #[allow(clippy::too_many_arguments)]
    fn replace(
        &self,
        #[pyo3(from_py_with = float_or_none)] m_h: Option<f64>,
        #[pyo3(from_py_with = float_or_none)] m2: Option<f64>,
        #[pyo3(from_py_with = float_or_none)] m3: Option<f64>,
        #[pyo3(from_py_with = float_or_none)] a2: Option<f64>,
        #[pyo3(from_py_with = float_or_none)] b2: Option<f64>,
        #[pyo3(from_py_with = float_or_none)] a3: Option<f64>,
        #[pyo3(from_py_with = float_or_none)] b3: Option<f64>,
        #[pyo3(from_py_with = float_or_none)] g: Option<f64>,
        #[pyo3(from_py_with = float_or_none)] phi: Option<f64>,
    ) -> Result<Self> {
        let mut p = self.inner;
        for (k, v) in [
            ("m_h", m_h),
            ("m2", m2),
            ("m3", m3),
            ("a2", a2),
            ("b2", b2),
            ("a3", a3),
            ("b3", b3),
            ("g", g),
            ("phi", phi),
        ] {
            if let Some(v) = v {
                p.set(k, v);
            }
        }
        Self::new_checked(p)
    }

    /// Every field by name.
    #[allow(clippy::wrong_self_convention)] // Python's name
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for s in KneedParams::SPECS.iter() {
            d.set_item(s.name, self.inner.get(s.name).unwrap_or(f64::NAN))?;
        }
        Ok(d)
    }

    /// Hip mass `mH`, kg.
    #[getter]
    fn m_h(&self) -> f64 {
        self.inner.m_h
    }
    /// Thigh mass `m2`, kg.
    #[getter]
    fn m2(&self) -> f64 {
        self.inner.m2
    }
    /// Shank mass `m3`, kg.
    #[getter]
    fn m3(&self) -> f64 {
        self.inner.m3
    }
    /// Knee → thigh mass distance `a2`, m.
    #[getter]
    fn a2(&self) -> f64 {
        self.inner.a2
    }
    /// Thigh mass → hip distance `b2`, m.
    #[getter]
    fn b2(&self) -> f64 {
        self.inner.b2
    }
    /// Foot → shank mass distance `a3`, m.
    #[getter]
    fn a3(&self) -> f64 {
        self.inner.a3
    }
    /// Shank mass → knee distance `b3`, m.
    #[getter]
    fn b3(&self) -> f64 {
        self.inner.b3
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
        params_repr(&self.inner)
    }

    /// Pickling: the constructor and every field.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> (Bound<'py, pyo3::types::PyType>, Fields9) {
        let p = slf.get().inner;
        (
            slf.get_type(),
            (p.m_h, p.m2, p.m3, p.a2, p.b2, p.a3, p.b3, p.g, p.phi),
        )
    }
}

fn params_repr(p: &KneedParams) -> String {
    format!(
        "KneedParams(m_h={:?}, m2={:?}, m3={:?}, a2={:?}, b2={:?}, a3={:?}, b3={:?}, g={:?}, phi={:?})",
        p.m_h, p.m2, p.m3, p.a2, p.b2, p.a3, p.b3, p.g, p.phi
    )
}

// ---------------------------------------------------------------------------------------------
// Rows of kneed states

type Th<'a> = &'a ArrayIn<'a>;

fn th(theta: Th<'_>) -> Result<Rows<3>> {
    rows("theta", theta, Some(&THETA3))
}
fn dth(dtheta: Th<'_>) -> Result<Rows<3>> {
    rows("dtheta", dtheta, Some(&DTHETA3))
}

/// A kneed state from one row of angles and one of rates.
#[inline]
pub fn kstate(theta: [f64; 3], dtheta: [f64; 3]) -> KneedState {
    KneedState::new(theta, dtheta)
}

/// `[v0, v1, v2]`.
#[inline]
pub fn arr3(v: &Vector3<f64>) -> [f64; 3] {
    [v[0], v[1], v[2]]
}

#[inline]
fn arr2(v: &Vector2<f64>) -> [f64; 2] {
    [v[0], v[1]]
}

fn mat3(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ]
}

/// 3×3 matrices out: shape `(3, 3)` or `(n, 3, 3)`.
fn out_mats3(py: Python<'_>, v: Vec<[[f64; 3]; 3]>, batch: bool) -> Result<Py<PyAny>> {
    let n = v.len();
    let flat: Vec<f64> = v.into_iter().flat_map(|m| m.into_iter().flatten()).collect();
    let shape_err = |e: numpy::ndarray::ShapeError| Error::Value(format!("internal shape error: {e}"));
    if batch {
        let a = Array3::from_shape_vec((n, 3, 3), flat).map_err(shape_err)?;
        Ok(a.into_pyarray(py).into_any().unbind())
    } else {
        let a = Array2::from_shape_vec((3, 3), flat.into_iter().take(9).collect()).map_err(shape_err)?;
        Ok(a.into_pyarray(py).into_any().unbind())
    }
}

/// `f` over the rows of `theta`.
fn over_theta<T>(theta: Th<'_>, f: impl Fn(&Vector3<f64>) -> T) -> Result<(Vec<T>, bool)> {
    let t = th(theta)?;
    Ok((
        t.rows
            .iter()
            .map(|r| f(&Vector3::new(r[0], r[1], r[2])))
            .collect(),
        t.batch,
    ))
}

/// `f` over the states `(theta, dtheta)`.
fn over_state<T>(theta: Th<'_>, dtheta: Th<'_>, f: impl Fn(&KneedState) -> T) -> Result<(Vec<T>, bool)> {
    let (t, d) = (th(theta)?, dth(dtheta)?);
    let (n, batch) = broadcast(&[("theta", t.len(), t.batch), ("dtheta", d.len(), d.batch)])?;
    Ok(((0..n).map(|i| f(&kstate(t.at(i), d.at(i)))).collect(), batch))
}

/// `f` over the states and a third row-wise input `v` of width `W`.
fn over_state_v<T, const W: usize>(
    theta: Th<'_>,
    dtheta: Th<'_>,
    v: Th<'_>,
    v_name: &str,
    v_names: &[&str; W],
    f: impl Fn(&KneedState, &[f64; W]) -> T,
) -> Result<(Vec<T>, bool)> {
    let (t, d, w) = (th(theta)?, dth(dtheta)?, rows(v_name, v, Some(v_names))?);
    let (n, batch) = broadcast(&[
        ("theta", t.len(), t.batch),
        ("dtheta", d.len(), d.batch),
        (v_name, w.len(), w.batch),
    ])?;
    Ok((
        (0..n).map(|i| f(&kstate(t.at(i), d.at(i)), &w.at(i))).collect(),
        batch,
    ))
}

fn v3(a: &[f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}
fn v2(a: &[f64; 2]) -> Vector2<f64> {
    Vector2::new(a[0], a[1])
}

fn kinematics_dict(py: Python<'_>, k: Vec<KneedKinematics>, batch: bool) -> Result<Py<PyAny>> {
    let d = PyDict::new(py);
    let pick = |f: fn(&KneedKinematics) -> Vector2<f64>| k.iter().map(|x| arr2(&f(x))).collect::<Vec<_>>();
    d.set_item("hip", out_rows(py, pick(|x| x.hip), batch)?)?;
    d.set_item(
        "stance_shank_mass",
        out_rows(py, pick(|x| x.stance_shank_mass), batch)?,
    )?;
    d.set_item("stance_knee", out_rows(py, pick(|x| x.stance_knee), batch)?)?;
    d.set_item(
        "stance_thigh_mass",
        out_rows(py, pick(|x| x.stance_thigh_mass), batch)?,
    )?;
    d.set_item(
        "swing_thigh_mass",
        out_rows(py, pick(|x| x.swing_thigh_mass), batch)?,
    )?;
    d.set_item("swing_knee", out_rows(py, pick(|x| x.swing_knee), batch)?)?;
    d.set_item(
        "swing_shank_mass",
        out_rows(py, pick(|x| x.swing_shank_mass), batch)?,
    )?;
    d.set_item("swing_foot", out_rows(py, pick(|x| x.swing_foot), batch)?)?;
    d.set_item("com", out_rows(py, pick(|x| x.com), batch)?)?;
    Ok(d.into_any().unbind())
}

/// The largest `|theta3 - theta2|` (rad) and `|dtheta3 - dtheta2|` (rad/s) a heel strike
/// accepts as a straight, rigid swing knee.
pub const STRAIGHT_KNEE_TOL: f64 = 1e-9;

/// The locked (straight-knee) state `[theta1, theta2]` of a 3-link row, or a `ValueError` when
/// the swing knee is not straight and rigid.
fn straight(x: &KneedState, batch_row: Option<usize>) -> Result<ecc_core::state::CompassState> {
    let at = batch_row.map(|i| format!(" (row {i})")).unwrap_or_default();
    let bent = x.knee_angle();
    let rate = x.knee_rate();
    if bent.abs() > STRAIGHT_KNEE_TOL || rate.abs() > STRAIGHT_KNEE_TOL {
        return Err(Error::Value(format!(
            "a heel strike needs the swing knee straight and rigid (theta3 = theta2, dtheta3 = \
             dtheta2 to {STRAIGHT_KNEE_TOL:e}), not a knee angle of {bent:e} rad moving at {rate:e} \
             rad/s{at}: the knee strike (knee_strike) comes first"
        )));
    }
    Ok(kn::VirtualCompass::reduce(x))
}

// ---------------------------------------------------------------------------------------------
// KneedModel

/// A validated kneed biped (Fig. 10, Table 2) in its 3-link mode (Eq. 39), built once from its
/// parameters. Immutable; share it between threads freely.
///
/// Inputs: `u = [u1 (ankle), u2 (hip)]` with `tau = S u`, `S = [[1, 1], [0, -1], [0, 0]]`
/// (Eq. 39: the knee is passive). States are `theta = [theta1 (stance leg), theta2 (swing
/// thigh), theta3 (swing shank)]` (rad, from the true vertical, positive toward +x; knee flexion
/// is `theta3 > theta2`) and `dtheta` (rad/s): arrays of shape `(3,)` for one state or `(n, 3)`
/// for a batch (a single row broadcasts). A NaN or infinite entry raises `StateError`.
#[pyclass(name = "KneedModel", module = "ecc", frozen, eq, from_py_object)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PyKneedModel {
    /// The wrapped Rust value.
    pub inner: KneedModel,
}

#[pymethods]
impl PyKneedModel {
    /// Validates the parameters (default: Table 2) and precomputes the model's constants.
    #[new]
    #[pyo3(signature = (params = None))]
    fn new(params: Option<PyKneedParams>) -> Result<Self> {
        let p = params.map(|p| p.inner).unwrap_or_default();
        Ok(Self {
            inner: KneedModel::new(p)?,
        })
    }

    /// The Table 2 machine on level ground.
    #[staticmethod]
    fn table2() -> Result<Self> {
        Ok(Self {
            inner: KneedModel::new(KneedParams::table2())?,
        })
    }

    /// The parameters.
    #[getter]
    fn params(&self) -> PyKneedParams {
        PyKneedParams {
            inner: *self.inner.params(),
        }
    }
    /// One leg's mass `m1 = m2 + m3`, kg (Table 2).
    #[getter]
    fn m1(&self) -> f64 {
        self.inner.m1()
    }
    /// Straight-leg length `l1 = l2 + l3`, m.
    #[getter]
    fn l1(&self) -> f64 {
        self.inner.l1()
    }
    /// Thigh length `l2 = a2 + b2`, m.
    #[getter]
    fn l2(&self) -> f64 {
        self.inner.l2()
    }
    /// Shank length `l3 = a3 + b3`, m.
    #[getter]
    fn l3(&self) -> f64 {
        self.inner.l3()
    }
    /// The straight leg's CoM above its foot, `a1 = (m2 (l3 + a2) + m3 a3) / m1`, m.
    #[getter]
    fn a1(&self) -> f64 {
        self.inner.a1()
    }
    /// The straight leg's CoM below the hip, `b1 = l1 - a1`, m.
    #[getter]
    fn b1(&self) -> f64 {
        self.inner.b1()
    }
    /// The straight leg's inertia about its CoM, `I = m2 m3 (a2 + b3)² / m1`, kg·m².
    #[getter]
    fn inertia(&self) -> f64 {
        self.inner.inertia()
    }
    /// `K = m1 a1 + (mH + m1) l1`, kg·m: the coefficient of `cos(theta1)` in the potential.
    #[getter]
    fn k(&self) -> f64 {
        self.inner.k()
    }
    /// `p2 = m2 b2 + m3 l2`, kg·m: the coefficient of `-cos(theta2)` in the potential.
    #[getter]
    fn p2(&self) -> f64 {
        self.inner.p2()
    }
    /// `p3 = m3 b3`, kg·m: the coefficient of `-cos(theta3)` in the potential.
    #[getter]
    fn p3(&self) -> f64 {
        self.inner.p3()
    }
    /// Total mass `mH + 2 m1`, kg.
    #[getter]
    fn total_mass(&self) -> f64 {
        self.inner.total_mass()
    }

    /// Inertia matrix `M(theta)` of Eq. 39, kg·m²: shape `(3, 3)` or `(n, 3, 3)`. Symmetric
    /// positive definite for any valid model.
    fn mass_matrix(&self, py: Python<'_>, theta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_theta(&theta, |t| mat3(&self.inner.mass_matrix(t)))?;
        out_mats3(py, v, b)
    }

    /// Coriolis/centrifugal matrix `C(theta, dtheta)` of Eq. 39 (Christoffel symbols; `dM/dt - 2C`
    /// is skew-symmetric): shape `(3, 3)` or `(n, 3, 3)`.
    fn coriolis(&self, py: Python<'_>, theta: ArrayIn<'_>, dtheta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_state(&theta, &dtheta, |x| {
            mat3(&self.inner.coriolis(&x.theta, &x.dtheta))
        })?;
        out_mats3(py, v, b)
    }

    /// Gravity vector `g(theta) = dP/dtheta` (Eq. 39), N·m.
    fn gravity(&self, py: Python<'_>, theta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_theta(&theta, |t| arr3(&self.inner.gravity(t)))?;
        Ok(out_rows(py, v, b)?)
    }

    /// Bias term `h = C(theta, dtheta) dtheta + g(theta)`, N·m.
    fn bias(&self, py: Python<'_>, theta: ArrayIn<'_>, dtheta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_state(&theta, &dtheta, |x| arr3(&self.inner.bias(x)))?;
        Ok(out_rows(py, v, b)?)
    }

    /// The generalized torque of the inputs, `S u = [u1 + u2, -u2, 0]` (Eq. 39), N·m.
    #[staticmethod]
    fn torque_of_inputs(py: Python<'_>, u: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let r = rows("u", &u, Some(&U))?;
        let v = r
            .rows
            .iter()
            .map(|a| arr3(&KneedModel::torque_of_inputs(&v2(a))))
            .collect();
        Ok(out_rows(py, v, r.batch)?)
    }

    /// Forward dynamics (Eq. 39) with the knee free: `ddtheta = M⁻¹ (S u - C dtheta - g)`,
    /// rad/s².
    fn forward_dynamics(
        &self,
        py: Python<'_>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
        u: ArrayIn<'_>,
    ) -> Result<Py<PyAny>> {
        let (v, b) = over_state_v(&theta, &dtheta, &u, "u", &U, |x, u| {
            arr3(&self.inner.forward_dynamics(x, &v2(u)))
        })?;
        Ok(out_rows(py, v, b)?)
    }

    /// Inverse dynamics: `tau = M ddtheta + C dtheta + g` (Eq. 39), N·m; its third entry is the
    /// knee torque the motion needs (zero along the free-knee dynamics).
    fn inverse_dynamics(
        &self,
        py: Python<'_>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
        ddtheta: ArrayIn<'_>,
    ) -> Result<Py<PyAny>> {
        let (v, b) = over_state_v(&theta, &dtheta, &ddtheta, "ddtheta", &DDTHETA3, |x, a| {
            arr3(&self.inner.inverse_dynamics(x, &v3(a)))
        })?;
        Ok(out_rows(py, v, b)?)
    }

    /// Kinetic energy `½ dthetaᵀ M dtheta`, J.
    fn kinetic_energy(&self, py: Python<'_>, theta: ArrayIn<'_>, dtheta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_state(&theta, &dtheta, |x| self.inner.kinetic_energy(x))?;
        Ok(out_scalar(py, v, b)?)
    }

    /// Potential energy `P = g (K cos theta1 - p2 cos theta2 - p3 cos theta3)`, J, zero at the
    /// stance foot.
    fn potential_energy(&self, py: Python<'_>, theta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_theta(&theta, |t| self.inner.potential_energy(t))?;
        Ok(out_scalar(py, v, b)?)
    }

    /// Total mechanical energy `E = ½ dthetaᵀ M dtheta + P`, J.
    fn energy(&self, py: Python<'_>, theta: ArrayIn<'_>, dtheta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_state(&theta, &dtheta, |x| self.inner.energy(x))?;
        Ok(out_scalar(py, v, b)?)
    }

    /// Power input `dE/dt = dthetaᵀ S u = dtheta1 u1 + (dtheta1 - dtheta2) u2` (Eq. 40), W.
    fn power(
        &self,
        py: Python<'_>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
        u: ArrayIn<'_>,
    ) -> Result<Py<PyAny>> {
        let (v, b) = over_state_v(&theta, &dtheta, &u, "u", &U, |x, u| self.inner.power(x, &v2(u)))?;
        Ok(out_scalar(py, v, b)?)
    }

    /// Positions (m) of `hip`, `stance_shank_mass`, `stance_knee`, `stance_thigh_mass`,
    /// `swing_thigh_mass`, `swing_knee`, `swing_shank_mass`, `swing_foot` and `com`, stance foot
    /// at the origin, `y` up: a dict of arrays of shape `(2,)` or `(n, 2)`.
    fn kinematics(&self, py: Python<'_>, theta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_theta(&theta, |t| self.inner.kinematics(t))?;
        kinematics_dict(py, v, b)
    }

    /// Velocities (m/s) of the same points as `kinematics`.
    fn velocities(&self, py: Python<'_>, theta: ArrayIn<'_>, dtheta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_state(&theta, &dtheta, |x| self.inner.velocities(x))?;
        kinematics_dict(py, v, b)
    }

    /// Accelerations (m/s²) of the same points given `ddtheta`.
    fn accelerations(
        &self,
        py: Python<'_>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
        ddtheta: ArrayIn<'_>,
    ) -> Result<Py<PyAny>> {
        let (v, b) = over_state_v(&theta, &dtheta, &ddtheta, "ddtheta", &DDTHETA3, |x, a| {
            self.inner.accelerations(x, &v3(a))
        })?;
        kinematics_dict(py, v, b)
    }

    /// The CoM's horizontal position from the stance foot, `X_g` (m): the lock-off trigger of §6.
    fn x_g(&self, py: Python<'_>, theta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_theta(&theta, |t| self.inner.x_g(t))?;
        Ok(out_scalar(py, v, b)?)
    }

    /// Linear momentum `Σ m_i v_i`, kg·m/s.
    fn linear_momentum(&self, py: Python<'_>, theta: ArrayIn<'_>, dtheta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_state(&theta, &dtheta, |x| arr2(&self.inner.linear_momentum(x)))?;
        Ok(out_rows(py, v, b)?)
    }

    /// Angular momentum about the point `p` (stance-foot frame, default the stance foot),
    /// kg·m²/s, counter-clockwise positive, summed over the five point masses.
    #[pyo3(signature = (theta, dtheta, p = None))]
    fn angular_momentum_about(
        &self,
        py: Python<'_>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
        p: Option<ArrayIn<'_>>,
    ) -> Result<Py<PyAny>> {
        let (v, b) = match &p {
            Some(p) => over_state_v(&theta, &dtheta, p, "p", &["p_x", "p_y"], |x, p| {
                self.inner.angular_momentum_about(x, &v2(p))
            })?,
            None => over_state(&theta, &dtheta, |x| {
                self.inner.angular_momentum_about(x, &Vector2::zeros())
            })?,
        };
        Ok(out_scalar(py, v, b)?)
    }

    /// Ground reaction on the stance foot for known accelerations `ddtheta` (massless flat foot):
    /// a `GroundReaction` (`ddtheta` and `zmp` are `None`).
    fn ground_reaction(
        &self,
        py: Python<'_>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
        ddtheta: ArrayIn<'_>,
    ) -> Result<PyGroundReaction> {
        let (v, b) = over_state_v(&theta, &dtheta, &ddtheta, "ddtheta", &DDTHETA3, |x, a| {
            self.inner.ground_reaction(x, &v3(a))
        })?;
        Ok(PyGroundReaction {
            world: out_rows(py, v.iter().map(|g| arr2(&g.world)).collect(), b)?,
            r_t: out_scalar(py, v.iter().map(|g| g.r_t).collect(), b)?,
            r_n: out_scalar(py, v.iter().map(|g| g.r_n).collect(), b)?,
            ddtheta: py.None(),
            zmp: py.None(),
        })
    }

    /// Signed height of the swing foot above the walking surface, m.
    fn swing_foot_clearance(&self, py: Python<'_>, theta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_theta(&theta, |t| self.inner.swing_foot_clearance(t))?;
        Ok(out_scalar(py, v, b)?)
    }

    /// Position of the swing foot along the surface from the stance foot, m (`> 0` ahead).
    fn swing_foot_ahead(&self, py: Python<'_>, theta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_theta(&theta, |t| self.inner.swing_foot_ahead(t))?;
        Ok(out_scalar(py, v, b)?)
    }

    /// Height of the hip above the walking surface, m.
    fn hip_height(&self, py: Python<'_>, theta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_theta(&theta, |t| self.inner.hip_height(t))?;
        Ok(out_scalar(py, v, b)?)
    }

    /// Knee-strike reset map (Eq. 41) by momentum conservation in the locked coordinates, also
    /// the reset map of the active knee lock: a `KneeStrike` (angles unchanged,
    /// `dtheta2⁺ = dtheta3⁺`; arrays with a leading `n` for a batch).
    fn knee_strike(&self, py: Python<'_>, theta: ArrayIn<'_>, dtheta: ArrayIn<'_>) -> Result<PyKneeStrike> {
        let (v, b) = over_state(&theta, &dtheta, |x| kn::knee_strike(&self.inner, x))?;
        PyKneeStrike::build(py, &v, b)
    }

    /// Knee strike by the impulse form of Eq. 41, `lambda_I = (J_I M⁻¹ J_Iᵀ)⁻¹ J_I dtheta⁻` (the
    /// oracle for `knee_strike`).
    fn knee_strike_impulse(
        &self,
        py: Python<'_>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
    ) -> Result<PyKneeStrike> {
        let (v, b) = over_state(&theta, &dtheta, |x| kn::knee_strike_impulse(&self.inner, x))?;
        PyKneeStrike::build(py, &v, b)
    }

    /// The energy a knee strike dissipates, Eq. 43:
    /// `ΔE_ks = -(dtheta2⁻ - dtheta3⁻)² / (2 J_I M⁻¹ J_Iᵀ) <= 0`, J.
    fn knee_strike_energy_change(
        &self,
        py: Python<'_>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
    ) -> Result<Py<PyAny>> {
        let (v, b) = over_state(&theta, &dtheta, |x| kn::knee_strike_energy_change(&self.inner, x))?;
        Ok(out_scalar(py, v, b)?)
    }

    /// Heel-strike reset map with both knees locked straight: the 2-link impact
    /// `dtheta⁺ = Q⁺(alpha)⁻¹ Q⁻(alpha) dtheta⁻` (Eqs. 4–6 with the legs' inertia), relabelling
    /// `theta⁺ = [theta2⁻, theta1⁻, theta1⁻]` and the release of the new swing knee. The swing knee
    /// must be straight and rigid (`theta3 = theta2`, `dtheta3 = dtheta2`), else `ValueError`.
    /// A `KneedHeelStrike`.
    fn heel_strike(
        &self,
        py: Python<'_>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
    ) -> Result<PyKneedHeelStrike> {
        let (xs, b) = over_state(&theta, &dtheta, |x| *x)?;
        let v = xs
            .iter()
            .enumerate()
            .map(|(i, x)| Ok(kn::heel_strike(&self.inner, &straight(x, b.then_some(i))?)))
            .collect::<Result<Vec<_>>>()?;
        PyKneedHeelStrike::build(py, &v, b)
    }

    /// Heel-strike reset map by a floating-base impulse balance on the five point masses, the swing
    /// knee held by its own impulse (the oracle for `heel_strike`). Same precondition.
    fn heel_strike_impulse(
        &self,
        py: Python<'_>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
    ) -> Result<PyKneedHeelStrike> {
        let (xs, b) = over_state(&theta, &dtheta, |x| *x)?;
        let v = xs
            .iter()
            .enumerate()
            .map(|(i, x)| {
                straight(x, b.then_some(i))?;
                kn::heel_strike_impulse(&self.inner, x)
                    .ok_or_else(|| Error::Value("the impulse balance is singular".into()))
            })
            .collect::<Result<Vec<_>>>()?;
        PyKneedHeelStrike::build(py, &v, b)
    }

    fn __repr__(&self) -> String {
        format!("KneedModel({})", params_repr(self.inner.params()))
    }
}

// ---------------------------------------------------------------------------------------------
// Impacts

/// Result of a knee strike or of the active knee lock (Eq. 41; `KneedModel.knee_strike`). Every
/// field is an array with a leading dimension `n` for a batch.
#[pyclass(name = "KneeStrike", module = "ecc", frozen, get_all)]
pub struct PyKneeStrike {
    /// Angles just after (unchanged by the impact), rad.
    pub theta: Py<PyAny>,
    /// Rates just after, `dtheta2⁺ = dtheta3⁺`, rad/s.
    pub dtheta: Py<PyAny>,
    /// The impulse `lambda_I` of Eq. 41, N·m·s (`> 0` when the knee was extending into the stop).
    pub impulse: Py<PyAny>,
    /// Kinetic-energy change `K⁺ - K⁻`, J (`<= 0`; Eq. 43).
    pub energy_change: Py<PyAny>,
}

impl PyKneeStrike {
    fn build(py: Python<'_>, v: &[kn::KneeStrike], b: bool) -> Result<Self> {
        Ok(Self {
            theta: out_rows(py, v.iter().map(|k| arr3(&k.post.theta)).collect(), b)?,
            dtheta: out_rows(py, v.iter().map(|k| arr3(&k.post.dtheta)).collect(), b)?,
            impulse: out_scalar(py, v.iter().map(|k| k.impulse).collect(), b)?,
            energy_change: out_scalar(py, v.iter().map(|k| k.energy_change).collect(), b)?,
        })
    }
}

#[pymethods]
impl PyKneeStrike {
    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "KneeStrike(dtheta={}, impulse={}, energy_change={})",
            self.dtheta.bind(py),
            self.impulse.bind(py),
            self.energy_change.bind(py)
        )
    }
}

/// Result of a heel strike of the kneed biped (`KneedModel.heel_strike`). Every field is an array
/// with a leading dimension `n` for a batch.
#[pyclass(name = "KneedHeelStrike", module = "ecc", frozen, get_all)]
pub struct PyKneedHeelStrike {
    /// Angles just after, legs relabelled: `theta⁺ = [theta2⁻, theta1⁻, theta1⁻]`, rad.
    pub theta: Py<PyAny>,
    /// Rates just after (the new swing knee released straight: `dtheta3⁺ = dtheta2⁺`), rad/s.
    pub dtheta: Py<PyAny>,
    /// Impulse of the ground at the new stance foot, world frame `(x, y)`, N·s.
    pub impulse: Py<PyAny>,
    /// Kinetic-energy change `K⁺ - K⁻`, J (`<= 0`).
    pub energy_change: Py<PyAny>,
    /// Velocity of the trailing (old stance) foot just after impact, m/s.
    pub trailing_foot_velocity: Py<PyAny>,
    /// Whether the trailing foot leaves the ground (the single-impact model holds).
    pub trailing_foot_lifts_off: Py<PyAny>,
}

impl PyKneedHeelStrike {
    fn build(py: Python<'_>, v: &[kn::KneedHeelStrike], b: bool) -> Result<Self> {
        Ok(Self {
            theta: out_rows(py, v.iter().map(|h| arr3(&h.post.theta)).collect(), b)?,
            dtheta: out_rows(py, v.iter().map(|h| arr3(&h.post.dtheta)).collect(), b)?,
            impulse: out_rows(py, v.iter().map(|h| arr2(&h.impulse)).collect(), b)?,
            energy_change: out_scalar(py, v.iter().map(|h| h.energy_change).collect(), b)?,
            trailing_foot_velocity: out_rows(
                py,
                v.iter().map(|h| arr2(&h.trailing_foot_velocity)).collect(),
                b,
            )?,
            trailing_foot_lifts_off: out_bool(
                py,
                v.iter().map(|h| h.trailing_foot_lifts_off()).collect(),
                b,
            )?,
        })
    }
}

#[pymethods]
impl PyKneedHeelStrike {
    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "KneedHeelStrike(theta={}, dtheta={}, energy_change={})",
            self.theta.bind(py),
            self.dtheta.bind(py),
            self.energy_change.bind(py)
        )
    }
}

// ---------------------------------------------------------------------------------------------
// KneedEcc

/// Energy Constraint Control of the kneed biped with a constant torque ratio `u1 = mu u2`
/// (Eq. 40): `S u = lambda_ / ((mu + 1) dtheta1 - dtheta2) [mu + 1, -1, 0]ᵀ`, so that
/// `dE/dt = lambda_` (J/s) in every phase of Fig. 11, knee free or locked. `mu >= 0`. The output
/// saturates by `limits` (default `Limits()`), setting the status bits.
///
/// Raises `ParamError` naming `lambda` or `mu`.
#[pyclass(name = "KneedEcc", module = "ecc", frozen, eq, from_py_object)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PyKneedEcc {
    /// The wrapped Rust value.
    pub inner: KneedEcc,
}

/// `KneedEcc(lambda_=5.0, mu=4.0)`-style text.
pub fn kneed_ecc_repr(c: &KneedEcc) -> String {
    let l = c.limits();
    let lim = if l != Limits::default() {
        format!(
            ", limits=Limits(u1_max={:?}, u2_max={:?}, denom_min={:?})",
            l.u_max[0], l.u_max[1], l.denom_min
        )
    } else {
        String::new()
    };
    // The gains from the controller's table, as the compass controllers' `repr`.
    let args: Vec<String> = c
        .gain_values()
        .map(|(s, v)| format!("{}={v:?}", crate::control::py_arg(s.name)))
        .collect();
    format!("KneedEcc({}{lim})", args.join(", "))
}

#[pymethods]
impl PyKneedEcc {
    #[new]
    #[pyo3(signature = (lambda_, mu, *, limits = None))]
    fn new(
        #[pyo3(from_py_with = float)] lambda_: f64,
        #[pyo3(from_py_with = float)] mu: f64,
        limits: Option<PyLimits>,
    ) -> Result<Self> {
        let c = KneedEcc::new(lambda_, mu)?.with_limits(limits.map(|l| l.inner).unwrap_or_default());
        Ok(Self { inner: c })
    }

    /// The paper's Fig. 12 gains: `lambda_ = 5.0` J/s, `mu = 4.0`.
    #[staticmethod]
    fn fig12() -> Self {
        Self {
            inner: KneedEcc::fig12(),
        }
    }

    /// The law's name, `"kneed_ecc"`.
    #[getter]
    fn law(&self) -> &'static str {
        "kneed_ecc"
    }
    /// `lambda`, J/s: the energy rate `dE/dt`.
    #[getter]
    fn lambda_(&self) -> f64 {
        self.inner.lambda()
    }
    /// `mu`: the ankle-to-hip torque ratio `u1 / u2`.
    #[getter]
    fn mu(&self) -> f64 {
        self.inner.mu()
    }
    /// The output limits.
    #[getter]
    fn limits(&self) -> PyLimits {
        PyLimits {
            inner: self.inner.limits(),
        }
    }
    /// The gains by name (`lambda` without the underscore, as in the compass's `gains`).
    #[getter]
    fn gains<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        // The gain table's names (`lambda`, `mu`), then the limits when they are not the
        // defaults, as `Controller.gains`.
        let d = PyDict::new(py);
        for (s, v) in self.inner.gain_values() {
            d.set_item(s.name, v)?;
        }
        let l = self.inner.limits();
        if l != Limits::default() {
            for s in Limits::SPECS.iter() {
                if let Some(v) = l.get(s.name) {
                    d.set_item(s.name, v)?;
                }
            }
        }
        Ok(d)
    }
    /// The discrete mode (always 0: a single-mode law).
    #[getter]
    fn mode(&self) -> u8 {
        self.inner.mode_index()
    }

    /// The inputs at `(t, theta, dtheta)` (the 3-link state; in the locked phases the embedded one):
    /// a `ControlOutput`. Batches of states (and of times) give arrays.
    #[pyo3(signature = (model, theta, dtheta, t = None))]
    fn compute(
        &self,
        py: Python<'_>,
        model: PyRef<'_, PyKneedModel>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
        t: Option<ArrayIn<'_>>,
    ) -> Result<PyControlOutput> {
        let (u, status, batch) = self.eval(&model, &theta, &dtheta, t.as_ref())?;
        let status = if batch {
            Array1::from(status).into_pyarray(py).into_any().unbind()
        } else {
            status.first().copied().unwrap_or(0).into_py_any(py)?
        };
        Ok(PyControlOutput {
            u: out_rows(py, u, batch)?,
            status,
        })
    }

    /// `compute(...).u`: the inputs `[u1, u2]` (N·m) at `(t, theta, dtheta)`.
    #[pyo3(signature = (model, theta, dtheta, t = None))]
    fn __call__(
        &self,
        py: Python<'_>,
        model: PyRef<'_, PyKneedModel>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
        t: Option<ArrayIn<'_>>,
    ) -> Result<Py<PyAny>> {
        let (u, _, batch) = self.eval(&model, &theta, &dtheta, t.as_ref())?;
        Ok(out_rows(py, u, batch)?)
    }

    fn __repr__(&self) -> String {
        kneed_ecc_repr(&self.inner)
    }
}

impl PyKneedEcc {
    /// `compute` over rows: `(u, status bits, batch)`.
    fn eval(
        &self,
        model: &PyKneedModel,
        theta: &ArrayIn<'_>,
        dtheta: &ArrayIn<'_>,
        t: Option<&ArrayIn<'_>>,
    ) -> Result<(Vec<[f64; 2]>, Vec<u8>, bool)> {
        let th = th(theta)?;
        let d = dth(dtheta)?;
        let tt = times("t", t)?;
        let (n, batch) = broadcast(&[
            ("theta", th.len(), th.batch),
            ("dtheta", d.len(), d.batch),
            ("t", tt.len(), tt.batch),
        ])?;
        let mut u = Vec::with_capacity(n);
        let mut s = Vec::with_capacity(n);
        for i in 0..n {
            let out = self
                .inner
                .compute(&model.inner, tt.at(i)[0], &kstate(th.at(i), d.at(i)));
            u.push([out.u[0], out.u[1]]);
            s.push(out.status.bits());
        }
        Ok((u, s, batch))
    }
}

/// A `(3,)` array.
pub fn array3<'py>(py: Python<'py>, v: &Vector3<f64>) -> Bound<'py, numpy::PyArray1<f64>> {
    array1(py, arr3(v))
}

/// Registers the kneed model classes.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyKneedParams>()?;
    m.add_class::<PyKneedModel>()?;
    m.add_class::<PyKneeStrike>()?;
    m.add_class::<PyKneedHeelStrike>()?;
    m.add_class::<PyKneedEcc>()?;
    Ok(())
}
