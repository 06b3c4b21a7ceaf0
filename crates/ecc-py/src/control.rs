//! The controllers of ecc-core: one Python class each, all subclasses of `Controller`, which
//! holds the [`AnyController`] and carries the methods of the [`Controller`] trait.

use crate::convert::{broadcast, float, float_or_none, out_rows, rows, state, times, ArrayIn, DTHETA, THETA};
use crate::errors::{Error, Result};
use crate::model::PyCompassModel;
use ecc_core::control::{
    AnkleRule, AnyController, Controller, EccRatio, EccZmp, EccZmpMode, EnergyFeedback, EnergyTracking,
    Limits, Passive, Status, VirtualGravity,
};
use ecc_core::gains::GainTable;
use numpy::ndarray::Array1;
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use pyo3::IntoPyObjectExt;

/// Status bit: a denominator of the law was clamped to `Limits.denom_min`.
pub const STATUS_DENOMINATOR_SATURATED: u8 = Status::DENOMINATOR_SATURATED.bits();
/// Status bit: a torque was clamped to `Limits.u1_max` / `u2_max`.
pub const STATUS_TORQUE_LIMITED: u8 = Status::TORQUE_LIMITED.bits();
/// Status bit: the state had a NaN or infinite entry (zero torque).
pub const STATUS_NON_FINITE_STATE: u8 = Status::NON_FINITE_STATE.bits();
/// Status bit: the law overflowed (zero torque).
pub const STATUS_NON_FINITE_OUTPUT: u8 = Status::NON_FINITE_OUTPUT.bits();

fn status_of(bits: u8) -> Status {
    let mut s = Status::OK;
    for f in [
        Status::DENOMINATOR_SATURATED,
        Status::TORQUE_LIMITED,
        Status::NON_FINITE_STATE,
        Status::NON_FINITE_OUTPUT,
    ] {
        if bits & f.bits() != 0 {
            s |= f;
        }
    }
    s
}

/// The controller status bits (`ControlOutput.status`, `SimResult.status`) in words, e.g.
/// `"ok"` or `"denominator saturated, torque limited"`.
#[pyfunction]
pub fn status_text(bits: u8) -> String {
    status_of(bits).to_string()
}

/// Output saturation shared by every controller: `|u1| <= u1_max`, `|u2| <= u2_max` (N·m), and
/// the smallest magnitude `denom_min` (rad/s) a denominator of a law may take. Defaults: 100 N·m
/// and 1e-6 rad/s.
#[pyclass(name = "Limits", module = "ecc", frozen, eq, from_py_object)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PyLimits {
    /// The wrapped Rust value.
    pub inner: Limits,
}

#[pymethods]
impl PyLimits {
    #[new]
    #[pyo3(signature = (u1_max = 100.0, u2_max = 100.0, denom_min = 1e-6))]
    fn new(
        #[pyo3(from_py_with = float)] u1_max: f64,
        #[pyo3(from_py_with = float)] u2_max: f64,
        #[pyo3(from_py_with = float)] denom_min: f64,
    ) -> Result<Self> {
        Ok(Self {
            inner: Limits::new(u1_max, u2_max, denom_min)?,
        })
    }
    /// Largest `|u1|`, N·m.
    #[getter]
    fn u1_max(&self) -> f64 {
        self.inner.u_max[0]
    }
    /// Largest `|u2|`, N·m.
    #[getter]
    fn u2_max(&self) -> f64 {
        self.inner.u_max[1]
    }
    /// Smallest denominator magnitude, rad/s.
    #[getter]
    fn denom_min(&self) -> f64 {
        self.inner.denom_min
    }
    fn __repr__(&self) -> String {
        format!(
            "Limits(u1_max={:?}, u2_max={:?}, denom_min={:?})",
            self.inner.u_max[0], self.inner.u_max[1], self.inner.denom_min
        )
    }
}

/// A controller's output (`Controller.compute`): the inputs `u = [u1 (ankle), u2 (hip)]` (N·m,
/// always finite) and the status bits saying why `u` differs from the exact law, if it does.
/// Arrays with a leading dimension `n` for a batch.
#[pyclass(name = "ControlOutput", module = "ecc", frozen, get_all)]
pub struct PyControlOutput {
    /// `[u1, u2]`, N·m: shape `(2,)` or `(n, 2)`.
    pub u: Py<PyAny>,
    /// Status bits (0 = exact): an int or a `uint8` array.
    pub status: Py<PyAny>,
}

#[pymethods]
impl PyControlOutput {
    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "ControlOutput(u={}, status={})",
            self.u.bind(py),
            self.status.bind(py)
        )
    }
}

/// A feedback law `u = k(t, x)` with discrete state (mode, virtual-time origin) changed only at
/// events. The base class of every controller; construct one of the subclasses.
///
/// Between events `compute` is a pure function; `begin_step` (at the start and after every heel
/// strike), `on_switch` and `poll_switches` change the discrete state. `simulate` copies the
/// controller: the object passed in is not changed by a run.
#[pyclass(name = "Controller", module = "ecc", subclass)]
#[derive(Debug, Clone, Copy)]
pub struct PyController {
    /// The wrapped Rust value.
    pub inner: AnyController,
}

/// A new Python object of the controller's own class.
pub fn controller_object(py: Python<'_>, c: AnyController) -> PyResult<Py<PyAny>> {
    let base = PyClassInitializer::from(PyController { inner: c });
    Ok(match c {
        AnyController::Passive(_) => Py::new(py, base.add_subclass(PyPassive))?.into_any(),
        AnyController::VirtualGravity(_) => Py::new(py, base.add_subclass(PyVirtualGravity))?.into_any(),
        AnyController::EccRatio(_) => Py::new(py, base.add_subclass(PyEccRatio))?.into_any(),
        AnyController::EnergyTracking(_) => Py::new(py, base.add_subclass(PyEnergyTracking))?.into_any(),
        AnyController::EnergyFeedback(_) => Py::new(py, base.add_subclass(PyEnergyFeedback))?.into_any(),
        AnyController::EccZmp(_) => Py::new(py, base.add_subclass(PyEccZmp))?.into_any(),
    })
}

fn one_state(theta: &ArrayIn<'_>, dtheta: &ArrayIn<'_>) -> Result<ecc_core::state::CompassState> {
    let t = rows("theta", theta, Some(&THETA))?;
    let d = rows("dtheta", dtheta, Some(&DTHETA))?;
    if t.batch || d.batch {
        return Err(Error::Value(
            "this method takes one state: `theta` and `dtheta` of shape (2,)".into(),
        ));
    }
    Ok(state(t.at(0), d.at(0)))
}

fn finite_t(t: f64) -> Result<f64> {
    if t.is_finite() {
        Ok(t)
    } else {
        Err(Error::State {
            field: "t".into(),
            index: None,
        })
    }
}

/// The gains of a controller by name, from its gain table (`ecc_core::gains`): the names of
/// scenario files, `Scenario.with_param` and the logs. Non-default limits follow, by their
/// table's names.
pub fn gains_of(c: &AnyController) -> Vec<(&'static str, f64)> {
    let mut g: Vec<(&'static str, f64)> = c.gain_values().map(|(s, v)| (s.name, v)).collect();
    if !matches!(c, AnyController::Passive(_)) {
        let l = c.limits();
        if l != Limits::default() {
            g.extend(
                Limits::SPECS
                    .iter()
                    .filter_map(|s| Some((s.name, l.get(s.name)?))),
            );
        }
    }
    g
}

/// A gain's name as a Python keyword argument: `lambda` is a keyword of the language, so the
/// constructors take it as `lambda_` (the only name that differs).
pub fn py_arg(name: &str) -> &str {
    if name == "lambda" {
        "lambda_"
    } else {
        name
    }
}

/// `EccRatio(lambda_=0.34, mu=10.0)`-style text of a controller: its constructor call, the gains
/// from the table.
pub fn controller_repr(c: &AnyController) -> String {
    let class = match c {
        AnyController::Passive(_) => "Passive",
        AnyController::VirtualGravity(_) => "VirtualGravity",
        AnyController::EccRatio(_) => "EccRatio",
        AnyController::EnergyTracking(_) => "EnergyTracking",
        AnyController::EnergyFeedback(_) => "EnergyFeedback",
        AnyController::EccZmp(_) => "EccZmp",
    };
    let mut args: Vec<String> = c
        .gain_values()
        .map(|(s, v)| format!("{}={v:?}", py_arg(s.name)))
        .collect();
    if let AnyController::EccZmp(e) = c {
        if let AnkleRule::VirtualTime { .. } = e.gains().rule {
            args.push(format!("ankle_rule='{}'", e.gains().rule.name()));
        }
    }
    let l = c.limits();
    if l != Limits::default() {
        args.push(format!(
            "limits=Limits(u1_max={:?}, u2_max={:?}, denom_min={:?})",
            l.u_max[0], l.u_max[1], l.denom_min
        ));
    }
    format!("{class}({})", args.join(", "))
}

#[pymethods]
impl PyController {
    /// The law's name as in scenario files: `passive`, `virtual_gravity`, `ecc_ratio`,
    /// `energy_tracking`, `energy_feedback`, `ecc_zmp`.
    #[getter]
    fn law(&self) -> &'static str {
        self.inner.name()
    }

    /// The output limits.
    #[getter]
    fn limits(&self) -> PyLimits {
        PyLimits {
            inner: self.inner.limits(),
        }
    }

    /// The gains by name, from the controller's gain table: the names of scenario files,
    /// `Scenario.with_param` and the logs (`lambda` without the underscore, `phi_virtual`);
    /// non-default limits follow.
    #[getter]
    fn gains<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (k, v) in gains_of(&self.inner) {
            d.set_item(k, v)?;
        }
        Ok(d)
    }

    /// A small number naming the current discrete mode (0 for single-mode laws; `EccZmp`:
    /// 0 = `u⁻`, 1 = `u⁺`, 2 = hip).
    #[getter]
    fn mode(&self) -> u8 {
        self.inner.mode_index()
    }

    /// The inputs at `(t, theta, dtheta)`: a `ControlOutput`. Pure (does not change the
    /// controller). Batches of states (and of times) give arrays.
    #[pyo3(signature = (model, theta, dtheta, t = None))]
    fn compute(
        &self,
        py: Python<'_>,
        model: PyRef<'_, PyCompassModel>,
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
        model: PyRef<'_, PyCompassModel>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
        t: Option<ArrayIn<'_>>,
    ) -> Result<Py<PyAny>> {
        let (u, _, batch) = self.eval(&model, &theta, &dtheta, t.as_ref())?;
        Ok(out_rows(py, u, batch)?)
    }

    /// Starts a step at `(t, theta, dtheta)` (the start of a run, or just after a heel strike
    /// with the relabelled state): resets the virtual time and the mode.
    #[pyo3(signature = (model, theta, dtheta, t = 0.0))]
    fn begin_step(
        &mut self,
        model: PyRef<'_, PyCompassModel>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
        #[pyo3(from_py_with = float)] t: f64,
    ) -> Result<()> {
        let x = one_state(&theta, &dtheta)?;
        self.inner.begin_step(&model.inner, finite_t(t)?, &x);
        Ok(())
    }

    /// Values of the switching surfaces at `(t, theta, dtheta)`, `None` for a surface that is not
    /// armed. A surface fires when its value crosses zero rising.
    #[pyo3(signature = (model, theta, dtheta, t = 0.0))]
    fn switching_surfaces(
        &self,
        model: PyRef<'_, PyCompassModel>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
        #[pyo3(from_py_with = float)] t: f64,
    ) -> Result<Vec<Option<f64>>> {
        let x = one_state(&theta, &dtheta)?;
        Ok(self
            .inner
            .switching_surfaces(&model.inner, finite_t(t)?, &x)
            .to_vec())
    }

    /// Fires surface `which` at the crossing `(t, theta, dtheta)`.
    #[pyo3(signature = (model, theta, dtheta, which, t = 0.0))]
    fn on_switch(
        &mut self,
        model: PyRef<'_, PyCompassModel>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
        which: usize,
        #[pyo3(from_py_with = float)] t: f64,
    ) -> Result<()> {
        let x = one_state(&theta, &dtheta)?;
        if which >= ecc_core::control::MAX_SURFACES {
            return Err(Error::Value(format!(
                "`which` = {which}: a controller has surfaces 0..{}",
                ecc_core::control::MAX_SURFACES
            )));
        }
        self.inner.on_switch(&model.inner, finite_t(t)?, &x, which);
        Ok(())
    }

    /// For sampled-data loops: fires every armed surface whose value is already `>= 0`, in
    /// index order. Returns how many fired.
    #[pyo3(signature = (model, theta, dtheta, t = 0.0))]
    fn poll_switches(
        &mut self,
        model: PyRef<'_, PyCompassModel>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
        #[pyo3(from_py_with = float)] t: f64,
    ) -> Result<usize> {
        let x = one_state(&theta, &dtheta)?;
        Ok(self.inner.poll_switches(&model.inner, finite_t(t)?, &x))
    }

    /// A copy with the same gains and discrete state.
    fn copy(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        controller_object(py, self.inner)
    }

    fn __copy__(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        controller_object(py, self.inner)
    }

    fn __deepcopy__(&self, py: Python<'_>, _memo: &Bound<'_, PyAny>) -> PyResult<Py<PyAny>> {
        controller_object(py, self.inner)
    }

    fn __repr__(&self) -> String {
        controller_repr(&self.inner)
    }
}

impl PyController {
    /// `compute` over rows: `(u, status bits, batch)`.
    fn eval(
        &self,
        model: &PyCompassModel,
        theta: &ArrayIn<'_>,
        dtheta: &ArrayIn<'_>,
        t: Option<&ArrayIn<'_>>,
    ) -> Result<(Vec<[f64; 2]>, Vec<u8>, bool)> {
        let th = rows("theta", theta, Some(&THETA))?;
        let d = rows("dtheta", dtheta, Some(&DTHETA))?;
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
                .compute(&model.inner, tt.at(i)[0], &state(th.at(i), d.at(i)));
            u.push([out.u[0], out.u[1]]);
            s.push(out.status.bits());
        }
        Ok((u, s, batch))
    }
}

fn limits_or_default(l: Option<PyLimits>) -> Limits {
    l.map(|l| l.inner).unwrap_or_default()
}

fn sub(c: AnyController) -> PyClassInitializer<PyController> {
    PyClassInitializer::from(PyController { inner: c })
}

/// The law inside a subclass (always the subclass's own law).
macro_rules! law {
    ($slf:expr, $variant:ident) => {
        match $slf.as_super().inner {
            AnyController::$variant(c) => Ok(c),
            _ => Err(Error::Type(
                concat!("not a ", stringify!($variant), " controller").into(),
            )),
        }
    };
}

/// Zero torque. On a slope this is McGeer's passive dynamic walking (Fig. 3).
#[pyclass(name = "Passive", module = "ecc", extends = PyController)]
pub struct PyPassive;

#[pymethods]
impl PyPassive {
    #[new]
    fn new() -> PyClassInitializer<Self> {
        sub(AnyController::Passive(Passive)).add_subclass(PyPassive)
    }
}

/// Virtual gravity (Asano & Yamakita 2001; Fig. 2): on level ground, the torques of a horizontal
/// gravity component, so that the walker moves as the passive walker on the virtual slope
/// `phi_virtual` (rad, `|phi_virtual| <= 0.35`).
///
/// `phi` is the deprecated spelling of `phi_virtual` (keyword argument and property), kept so
/// that code written before the gain table (which named the gain `phi_virtual` everywhere, as
/// scenario files always did: `phi` is the model's real slope) keeps running, with a
/// `DeprecationWarning`. A dict key cannot warn, so `gains` has only `phi_virtual`.
#[pyclass(name = "VirtualGravity", module = "ecc", extends = PyController)]
pub struct PyVirtualGravity;

#[pymethods]
impl PyVirtualGravity {
    #[new]
    #[pyo3(signature = (phi_virtual = None, *, phi = None, limits = None))]
    fn new(
        py: Python<'_>,
        #[pyo3(from_py_with = float_or_none)] phi_virtual: Option<f64>,
        #[pyo3(from_py_with = float_or_none)] phi: Option<f64>,
        limits: Option<PyLimits>,
    ) -> Result<PyClassInitializer<Self>> {
        let slope = match (phi_virtual, phi) {
            (Some(v), None) => v,
            (None, Some(v)) => {
                deprecated_phi(py)?;
                v
            }
            (Some(_), Some(_)) => {
                return Err(Error::Type(
                    "VirtualGravity takes `phi_virtual` (or the deprecated `phi`), not both".into(),
                ))
            }
            (None, None) => {
                return Err(Error::Type(
                    "VirtualGravity() missing required argument `phi_virtual` (rad)".into(),
                ))
            }
        };
        let c = VirtualGravity::new(slope)?.with_limits(limits_or_default(limits));
        Ok(sub(AnyController::VirtualGravity(c)).add_subclass(PyVirtualGravity))
    }
    /// The virtual slope `phi_virtual`, rad.
    #[getter]
    fn phi_virtual(slf: PyRef<'_, Self>) -> Result<f64> {
        Ok(law!(slf, VirtualGravity)?.phi_virtual())
    }
    /// Deprecated: `phi_virtual`.
    #[getter]
    fn phi(slf: PyRef<'_, Self>) -> Result<f64> {
        deprecated_phi(slf.py())?;
        Ok(law!(slf, VirtualGravity)?.phi_virtual())
    }
}

/// The `DeprecationWarning` of `VirtualGravity`'s `phi`.
fn deprecated_phi(py: Python<'_>) -> PyResult<()> {
    PyErr::warn(
        py,
        py.get_type::<pyo3::exceptions::PyDeprecationWarning>().as_any(),
        c"VirtualGravity: `phi` is deprecated, use `phi_virtual` (the gain's name in scenario files and `gains`)",
        1,
    )
}

/// Energy Constraint Control with a constant torque ratio (Eq. 28): `dE/dt = lambda_` (J/s)
/// solved with `u1 = mu u2` (`mu >= 0`).
#[pyclass(name = "EccRatio", module = "ecc", extends = PyController)]
pub struct PyEccRatio;

#[pymethods]
impl PyEccRatio {
    #[new]
    #[pyo3(signature = (lambda_, mu, *, limits = None))]
    fn new(
        #[pyo3(from_py_with = float)] lambda_: f64,
        #[pyo3(from_py_with = float)] mu: f64,
        limits: Option<PyLimits>,
    ) -> Result<PyClassInitializer<Self>> {
        let c = EccRatio::new(lambda_, mu)?.with_limits(limits_or_default(limits));
        Ok(sub(AnyController::EccRatio(c)).add_subclass(PyEccRatio))
    }
    /// `lambda`, J/s.
    #[getter]
    fn lambda_(slf: PyRef<'_, Self>) -> Result<f64> {
        Ok(law!(slf, EccRatio)?.lambda())
    }
    /// The ankle-to-hip torque ratio `mu`.
    #[getter]
    fn mu(slf: PyRef<'_, Self>) -> Result<f64> {
        Ok(law!(slf, EccRatio)?.mu())
    }
}

/// Goswami et al.'s energy tracking control (Eqs. 26–27): `dE/dt = -lambda_etc (E - e_star)`
/// (`lambda_etc > 0` in 1/s, `e_star` in J), solved with `u1 = mu u2`.
#[pyclass(name = "EnergyTracking", module = "ecc", extends = PyController)]
pub struct PyEnergyTracking;

#[pymethods]
impl PyEnergyTracking {
    #[new]
    #[pyo3(signature = (lambda_etc, mu, e_star, *, limits = None))]
    fn new(
        #[pyo3(from_py_with = float)] lambda_etc: f64,
        #[pyo3(from_py_with = float)] mu: f64,
        #[pyo3(from_py_with = float)] e_star: f64,
        limits: Option<PyLimits>,
    ) -> Result<PyClassInitializer<Self>> {
        let c = EnergyTracking::new(lambda_etc, mu, e_star)?.with_limits(limits_or_default(limits));
        Ok(sub(AnyController::EnergyTracking(c)).add_subclass(PyEnergyTracking))
    }
    /// The gain `lambda_etc`, 1/s.
    #[getter]
    fn lambda_etc(slf: PyRef<'_, Self>) -> Result<f64> {
        Ok(law!(slf, EnergyTracking)?.gains().lambda_etc)
    }
    /// The torque ratio `mu`.
    #[getter]
    fn mu(slf: PyRef<'_, Self>) -> Result<f64> {
        Ok(law!(slf, EnergyTracking)?.gains().mu)
    }
    /// The reference energy `E*`, J.
    #[getter]
    fn e_star(slf: PyRef<'_, Self>) -> Result<f64> {
        Ok(law!(slf, EnergyTracking)?.e_star())
    }
}

/// Energy feedback control (Eqs. 31–34): track `E_d(s) = e0 + lambda_ s` (Eq. 33), `s` the
/// virtual time reset at every heel strike, with `dE/dt = lambda_ - zeta (E - E_d)`, solved with
/// the torque ratio `mu`. `zeta = 0` is `EccRatio`.
#[pyclass(name = "EnergyFeedback", module = "ecc", extends = PyController)]
pub struct PyEnergyFeedback;

#[pymethods]
impl PyEnergyFeedback {
    #[new]
    #[pyo3(signature = (lambda_, mu, zeta, e0, *, limits = None))]
    fn new(
        #[pyo3(from_py_with = float)] lambda_: f64,
        #[pyo3(from_py_with = float)] mu: f64,
        #[pyo3(from_py_with = float)] zeta: f64,
        #[pyo3(from_py_with = float)] e0: f64,
        limits: Option<PyLimits>,
    ) -> Result<PyClassInitializer<Self>> {
        let c = EnergyFeedback::new(lambda_, mu, zeta, e0)?.with_limits(limits_or_default(limits));
        Ok(sub(AnyController::EnergyFeedback(c)).add_subclass(PyEnergyFeedback))
    }
    /// `lambda`, J/s.
    #[getter]
    fn lambda_(slf: PyRef<'_, Self>) -> Result<f64> {
        Ok(law!(slf, EnergyFeedback)?.gains().lambda)
    }
    /// The torque ratio `mu`.
    #[getter]
    fn mu(slf: PyRef<'_, Self>) -> Result<f64> {
        Ok(law!(slf, EnergyFeedback)?.gains().mu)
    }
    /// The feedback gain `zeta`, 1/s.
    #[getter]
    fn zeta(slf: PyRef<'_, Self>) -> Result<f64> {
        Ok(law!(slf, EnergyFeedback)?.zeta())
    }
    /// `E_d(0)`, J.
    #[getter]
    fn e0(slf: PyRef<'_, Self>) -> Result<f64> {
        Ok(law!(slf, EnergyFeedback)?.gains().e0)
    }
    /// The reference energy `E_d` at time `t` (Eq. 33), J, from the current step's start.
    fn reference_energy(slf: PyRef<'_, Self>, #[pyo3(from_py_with = float)] t: f64) -> Result<f64> {
        Ok(law!(slf, EnergyFeedback)?.reference_energy(finite_t(t)?))
    }
}

/// ECC with ZMP manipulation (§4.3–4.5): `u1 = u_minus < 0`, then `u_plus > 0` (Eqs. 16–20),
/// with the hip torque keeping `dE/dt = lambda_`; from `theta1 = psi` on, principal hip-joint
/// torque control (Eqs. 21–25). `ankle_rule` is `"power"` (Eq. 20) or `"virtual_time"` (Eq. 16,
/// switch at the virtual time `t_switch`, s).
#[pyclass(name = "EccZmp", module = "ecc", extends = PyController)]
pub struct PyEccZmp;

#[pymethods]
impl PyEccZmp {
    #[new]
    #[pyo3(signature = (lambda_, u_plus, u_minus, psi, *, ankle_rule = "power", t_switch = None, limits = None))]
    fn new(
        #[pyo3(from_py_with = float)] lambda_: f64,
        #[pyo3(from_py_with = float)] u_plus: f64,
        #[pyo3(from_py_with = float)] u_minus: f64,
        #[pyo3(from_py_with = float)] psi: f64,
        ankle_rule: &str,
        #[pyo3(from_py_with = float_or_none)] t_switch: Option<f64>,
        limits: Option<PyLimits>,
    ) -> Result<PyClassInitializer<Self>> {
        let rule = match (ankle_rule, t_switch) {
            ("power", None) => AnkleRule::Power,
            ("power", Some(_)) => {
                return Err(Error::Value(
                    "`t_switch` is only used with ankle_rule=\"virtual_time\"".into(),
                ))
            }
            ("virtual_time", Some(t_switch)) => AnkleRule::VirtualTime { t_switch },
            ("virtual_time", None) => {
                return Err(Error::Value(
                    "ankle_rule=\"virtual_time\" needs `t_switch` (s)".into(),
                ))
            }
            (other, _) => {
                return Err(Error::Value(format!(
                    "`ankle_rule` = {other:?}: must be \"power\" or \"virtual_time\""
                )))
            }
        };
        let c = EccZmp::new(lambda_, u_plus, u_minus, psi, rule)?.with_limits(limits_or_default(limits));
        Ok(sub(AnyController::EccZmp(c)).add_subclass(PyEccZmp))
    }

    /// The paper's Fig. 5 gains: `lambda_ = 0.07`, `u_plus = 0.15`, `u_minus = -0.05`,
    /// `psi = 0.05`, with the power rule (Eq. 20).
    #[staticmethod]
    fn fig5(py: Python<'_>) -> PyResult<Py<PyEccZmp>> {
        Py::new(
            py,
            sub(AnyController::EccZmp(EccZmp::fig5())).add_subclass(PyEccZmp),
        )
    }

    /// `lambda`, J/s.
    #[getter]
    fn lambda_(slf: PyRef<'_, Self>) -> Result<f64> {
        Ok(law!(slf, EccZmp)?.gains().lambda)
    }
    /// `u⁺`, N·m.
    #[getter]
    fn u_plus(slf: PyRef<'_, Self>) -> Result<f64> {
        Ok(law!(slf, EccZmp)?.gains().u_plus)
    }
    /// `u⁻`, N·m.
    #[getter]
    fn u_minus(slf: PyRef<'_, Self>) -> Result<f64> {
        Ok(law!(slf, EccZmp)?.gains().u_minus)
    }
    /// The switching angle `psi`, rad.
    #[getter]
    fn psi(slf: PyRef<'_, Self>) -> Result<f64> {
        Ok(law!(slf, EccZmp)?.gains().psi)
    }
    /// `"power"` or `"virtual_time"`.
    #[getter]
    fn ankle_rule(slf: PyRef<'_, Self>) -> Result<&'static str> {
        Ok(match law!(slf, EccZmp)?.gains().rule {
            AnkleRule::Power => "power",
            AnkleRule::VirtualTime { .. } => "virtual_time",
        })
    }
    /// `T` of the virtual-time rule, s (`None` for the power rule).
    #[getter]
    fn t_switch(slf: PyRef<'_, Self>) -> Result<Option<f64>> {
        Ok(match law!(slf, EccZmp)?.gains().rule {
            AnkleRule::Power => None,
            AnkleRule::VirtualTime { t_switch } => Some(t_switch),
        })
    }
    /// `eta` of Eq. 25, N·m·s/rad (meaningful in the hip mode).
    #[getter]
    fn eta(slf: PyRef<'_, Self>) -> Result<f64> {
        Ok(law!(slf, EccZmp)?.eta())
    }
    /// The current mode: `"ankle_negative"`, `"ankle_positive"` or `"hip"`.
    #[getter]
    fn mode_name(slf: PyRef<'_, Self>) -> Result<&'static str> {
        Ok(match law!(slf, EccZmp)?.mode() {
            EccZmpMode::AnkleNegative => "ankle_negative",
            EccZmpMode::AnklePositive => "ankle_positive",
            EccZmpMode::Hip => "hip",
        })
    }
}

/// Registers the controller classes and status constants.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyLimits>()?;
    m.add_class::<PyControlOutput>()?;
    m.add_class::<PyController>()?;
    m.add_class::<PyPassive>()?;
    m.add_class::<PyVirtualGravity>()?;
    m.add_class::<PyEccRatio>()?;
    m.add_class::<PyEnergyTracking>()?;
    m.add_class::<PyEnergyFeedback>()?;
    m.add_class::<PyEccZmp>()?;
    m.add_function(pyo3::wrap_pyfunction!(status_text, m)?)?;
    m.add("STATUS_DENOMINATOR_SATURATED", STATUS_DENOMINATOR_SATURATED)?;
    m.add("STATUS_TORQUE_LIMITED", STATUS_TORQUE_LIMITED)?;
    m.add("STATUS_NON_FINITE_STATE", STATUS_NON_FINITE_STATE)?;
    m.add("STATUS_NON_FINITE_OUTPUT", STATUS_NON_FINITE_OUTPUT)?;
    Ok(())
}
