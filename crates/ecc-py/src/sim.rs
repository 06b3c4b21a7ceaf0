//! Simulation: `SimConfig`, `Scenario`, `simulate` and what a run produces (`SimResult`,
//! `StepEvent`, `StepSummary`, `Outcome`). Runs release the GIL.

use crate::control::{controller_object, controller_repr, PyController};
use crate::convert::{
    array1, array2, float, float_or_none, freeze, rows, state, ArrayIn, IntArg, DTHETA, THETA,
};
use crate::errors::{Error, Result};
use crate::model::PyCompassModel;
use crate::params::PyCompassParams;
use ecc_core::control::AnyController;
use ecc_core::model::compass::CompassModel;
use ecc_core::state::CompassState;
use ecc_sim::hybrid::{FallConfig, SimConfig};
use ecc_sim::record::{
    EventKind, FallReason, Outcome, SimErrorKind, SimResult, StepEvent, StepSummary, TimeSeries,
};
use ecc_sim::scenario::{Scenario, ScenarioError, NAMED};
use numpy::ndarray::Array1;
use numpy::{IntoPyArray, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString, PyTuple};

// ---------------------------------------------------------------------------------------------
// SimConfig

/// Integration settings of a run (fixed-step RK4 with events located inside the step), and which
/// falls end it. Validated on construction (`ParamError` naming the field).
///
/// `h`: step, s; `duration`: simulated time, s; `max_steps`: stop after this many heel strikes
/// (`None`: only the duration counts); `record_every`: record every n-th grid sample (0: no time
/// series; events are always recorded); `event_tol`: event isolation tolerance, s;
/// `max_events_per_step`: more events in one grid step is an error (Zeno). Falls:
/// `hip_height_min` (fraction of `l`), `fall_backward` (`dtheta1` reaches 0), `lift_off`
/// (`R_n` reaches 0), `friction` (`|R_t| > friction R_n`; `None`: not checked),
/// `impact_lift_off` (the trailing foot would not lift off at a heel strike).
#[pyclass(name = "SimConfig", module = "ecc", frozen, eq, from_py_object)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PySimConfig {
    /// The wrapped Rust value.
    pub inner: SimConfig,
}

impl PySimConfig {
    /// Validated wrapper.
    pub fn checked(c: SimConfig) -> Result<Self> {
        c.validate()?;
        Ok(Self { inner: c })
    }
}

#[pymethods]
impl PySimConfig {
    #[new]
    #[pyo3(signature = (
        *, h = 1e-3, duration = 10.0, max_steps = None, record_every = IntArg::of(1),
        event_tol = 1e-13, max_events_per_step = IntArg::of(8),
        hip_height_min = 0.5, fall_backward = true, lift_off = true, friction = None,
        impact_lift_off = true
    ))]
    #[pyo3(
        text_signature = "(*, h=0.001, duration=10.0, max_steps=None, record_every=1, event_tol=1e-13, max_events_per_step=8, hip_height_min=0.5, fall_backward=True, lift_off=True, friction=None, impact_lift_off=True)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn new(
        #[pyo3(from_py_with = float)] h: f64,
        #[pyo3(from_py_with = float)] duration: f64,
        max_steps: Option<IntArg>,
        record_every: IntArg,
        #[pyo3(from_py_with = float)] event_tol: f64,
        max_events_per_step: IntArg,
        #[pyo3(from_py_with = float)] hip_height_min: f64,
        fall_backward: bool,
        lift_off: bool,
        #[pyo3(from_py_with = float_or_none)] friction: Option<f64>,
        impact_lift_off: bool,
    ) -> Result<Self> {
        Self::checked(SimConfig {
            h,
            duration,
            max_steps: max_steps.map(|v| v.to_u32("max_steps")).transpose()?,
            record_every: record_every.to_u32("record_every")?,
            event_tol,
            max_events_per_step: max_events_per_step.to_u32("max_events_per_step")?,
            falls: FallConfig {
                hip_height_min,
                backward: fall_backward,
                lift_off,
                friction,
                impact_lift_off,
            },
        })
    }

    /// A copy with the given fields changed, validated (`None` keeps a field; to clear
    /// `max_steps` or `friction`, build a new `SimConfig(**{**c.to_dict(), "max_steps": None})`).
    #[pyo3(signature = (
        *, h = None, duration = None, max_steps = None, record_every = None, event_tol = None,
        max_events_per_step = None, hip_height_min = None, fall_backward = None, lift_off = None,
        friction = None, impact_lift_off = None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn replace(
        &self,
        #[pyo3(from_py_with = float_or_none)] h: Option<f64>,
        #[pyo3(from_py_with = float_or_none)] duration: Option<f64>,
        max_steps: Option<IntArg>,
        record_every: Option<IntArg>,
        #[pyo3(from_py_with = float_or_none)] event_tol: Option<f64>,
        max_events_per_step: Option<IntArg>,
        #[pyo3(from_py_with = float_or_none)] hip_height_min: Option<f64>,
        fall_backward: Option<bool>,
        lift_off: Option<bool>,
        #[pyo3(from_py_with = float_or_none)] friction: Option<f64>,
        impact_lift_off: Option<bool>,
    ) -> Result<Self> {
        let mut c = self.inner;
        let max_steps = max_steps.map(|v| v.to_u32("max_steps")).transpose()?;
        let record_every = record_every.map(|v| v.to_u32("record_every")).transpose()?;
        let max_events_per_step = max_events_per_step
            .map(|v| v.to_u32("max_events_per_step"))
            .transpose()?;
        c.h = h.unwrap_or(c.h);
        c.duration = duration.unwrap_or(c.duration);
        c.max_steps = max_steps.or(c.max_steps);
        c.record_every = record_every.unwrap_or(c.record_every);
        c.event_tol = event_tol.unwrap_or(c.event_tol);
        c.max_events_per_step = max_events_per_step.unwrap_or(c.max_events_per_step);
        c.falls.hip_height_min = hip_height_min.unwrap_or(c.falls.hip_height_min);
        c.falls.backward = fall_backward.unwrap_or(c.falls.backward);
        c.falls.lift_off = lift_off.unwrap_or(c.falls.lift_off);
        c.falls.friction = friction.or(c.falls.friction);
        c.falls.impact_lift_off = impact_lift_off.unwrap_or(c.falls.impact_lift_off);
        Self::checked(c)
    }

    /// Every field by its constructor name.
    #[allow(clippy::wrong_self_convention)] // Python's name
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = &self.inner;
        let d = PyDict::new(py);
        d.set_item("h", c.h)?;
        d.set_item("duration", c.duration)?;
        d.set_item("max_steps", c.max_steps)?;
        d.set_item("record_every", c.record_every)?;
        d.set_item("event_tol", c.event_tol)?;
        d.set_item("max_events_per_step", c.max_events_per_step)?;
        d.set_item("hip_height_min", c.falls.hip_height_min)?;
        d.set_item("fall_backward", c.falls.backward)?;
        d.set_item("lift_off", c.falls.lift_off)?;
        d.set_item("friction", c.falls.friction)?;
        d.set_item("impact_lift_off", c.falls.impact_lift_off)?;
        Ok(d)
    }

    /// Step size, s.
    #[getter]
    fn h(&self) -> f64 {
        self.inner.h
    }
    /// Simulated time, s.
    #[getter]
    fn duration(&self) -> f64 {
        self.inner.duration
    }
    /// Heel strikes after which the run stops (`None`: no limit).
    #[getter]
    fn max_steps(&self) -> Option<u32> {
        self.inner.max_steps
    }
    /// Record every n-th grid sample (0: no time series).
    #[getter]
    fn record_every(&self) -> u32 {
        self.inner.record_every
    }
    /// Event isolation tolerance on time, s.
    #[getter]
    fn event_tol(&self) -> f64 {
        self.inner.event_tol
    }
    /// More events than this inside one grid step is an error (Zeno).
    #[getter]
    fn max_events_per_step(&self) -> u32 {
        self.inner.max_events_per_step
    }
    /// A fall when the hip's height above the surface drops below this fraction of `l`.
    #[getter]
    fn hip_height_min(&self) -> f64 {
        self.inner.falls.hip_height_min
    }
    /// A fall when `dtheta1` reaches 0.
    #[getter]
    fn fall_backward(&self) -> bool {
        self.inner.falls.backward
    }
    /// A fall when `R_n` reaches 0.
    #[getter]
    fn lift_off(&self) -> bool {
        self.inner.falls.lift_off
    }
    /// Friction coefficient checked (`None`: friction is not checked).
    #[getter]
    fn friction(&self) -> Option<f64> {
        self.inner.falls.friction
    }
    /// A fall when the trailing foot would not lift off at a heel strike.
    #[getter]
    fn impact_lift_off(&self) -> bool {
        self.inner.falls.impact_lift_off
    }

    fn __repr__(&self) -> String {
        let c = &self.inner;
        let opt = |v: Option<String>| v.unwrap_or_else(|| "None".into());
        format!(
            "SimConfig(h={:?}, duration={:?}, max_steps={}, record_every={}, event_tol={:?}, \
             max_events_per_step={}, hip_height_min={:?}, fall_backward={}, lift_off={}, friction={}, \
             impact_lift_off={})",
            c.h,
            c.duration,
            opt(c.max_steps.map(|v| v.to_string())),
            c.record_every,
            c.event_tol,
            c.max_events_per_step,
            c.falls.hip_height_min,
            py_bool(c.falls.backward),
            py_bool(c.falls.lift_off),
            opt(c.falls.friction.map(|v| format!("{v:?}"))),
            py_bool(c.falls.impact_lift_off)
        )
    }
}

fn py_bool(b: bool) -> &'static str {
    if b {
        "True"
    } else {
        "False"
    }
}

// ---------------------------------------------------------------------------------------------
// Scenario

/// A complete, validated simulation case: model, controller with its gains, initial
/// (post-impact) state and integrator settings. `Scenario.named("fig7")` gives the paper's
/// cases, `Scenario.load(path)` and `Scenario.from_toml(text)` read scenario files (see the docs
/// of `ecc_sim::scenario`: unknown keys, wrong types and out-of-range values raise
/// `ScenarioError` naming the field).
#[pyclass(name = "Scenario", module = "ecc", frozen)]
#[derive(Debug, Clone)]
pub struct PyScenario {
    /// The wrapped Rust value.
    pub inner: Scenario,
}

/// Reads one initial state `(theta0, dtheta0)`.
pub fn initial_state(theta0: &ArrayIn<'_>, dtheta0: &ArrayIn<'_>) -> Result<CompassState> {
    let t = rows("theta0", theta0, Some(&THETA))?;
    let d = rows("dtheta0", dtheta0, Some(&DTHETA))?;
    if t.batch || d.batch {
        return Err(Error::Value(
            "the initial state is one state: `theta0` and `dtheta0` of shape (2,)".into(),
        ));
    }
    Ok(state(t.at(0), d.at(0)))
}

#[pymethods]
impl PyScenario {
    #[new]
    #[pyo3(signature = (model, controller, theta0, dtheta0, config = None, *, name = "scenario", description = ""))]
    fn new(
        model: PyCompassModel,
        controller: PyRef<'_, PyController>,
        theta0: ArrayIn<'_>,
        dtheta0: ArrayIn<'_>,
        config: Option<PySimConfig>,
        name: &str,
        description: &str,
    ) -> Result<Self> {
        Ok(Self {
            inner: Scenario {
                name: name.into(),
                description: description.into(),
                model: model.inner,
                controller: controller.inner,
                x0: initial_state(&theta0, &dtheta0)?,
                sim: config.map(|c| c.inner).unwrap_or_default(),
            },
        })
    }

    /// The names of the built-in scenarios: `fig3`, `fig5`, `fig6`, `fig7`, `fig9`.
    #[staticmethod]
    fn names() -> Vec<&'static str> {
        NAMED.to_vec()
    }

    /// A built-in scenario of the paper (`Scenario.names()`); `ScenarioError` for another name.
    #[staticmethod]
    fn named(name: &str) -> Result<Self> {
        Scenario::named(name)
            .map(|s| Self { inner: s })
            .ok_or_else(|| Error::Scenario(ScenarioError::Unknown(name.into())))
    }

    /// A built-in name, or a path to a TOML scenario file.
    #[staticmethod]
    fn load(name_or_path: &Bound<'_, PyAny>) -> Result<Self> {
        let s = fspath(name_or_path)?;
        Ok(Self {
            inner: Scenario::load(&s)?,
        })
    }

    /// Parses and validates a TOML scenario.
    #[staticmethod]
    #[pyo3(signature = (text, default_name = "scenario"))]
    fn from_toml(text: &str, default_name: &str) -> Result<Self> {
        Ok(Self {
            inner: Scenario::from_toml(text, default_name)?,
        })
    }

    /// The same scenario with one controller gain (`lambda`, `mu`, `zeta`, `e0`, `lambda_etc`,
    /// `e_star`, `u_plus`, `u_minus`, `psi`, `t_switch`, `phi_virtual`) or model parameter
    /// (`m_h`, `m`, `a`, `b`, `l`, `g`, `phi`) changed.
    fn with_param(&self, name: &str, #[pyo3(from_py_with = float)] value: f64) -> Result<Self> {
        Ok(Self {
            inner: self.inner.with_param(name, value)?,
        })
    }

    /// A copy with the given parts replaced.
    #[pyo3(signature = (*, model = None, controller = None, theta0 = None, dtheta0 = None, config = None, name = None, description = None))]
    #[allow(clippy::too_many_arguments)]
    fn replace(
        &self,
        model: Option<PyCompassModel>,
        controller: Option<PyRef<'_, PyController>>,
        theta0: Option<ArrayIn<'_>>,
        dtheta0: Option<ArrayIn<'_>>,
        config: Option<PySimConfig>,
        name: Option<&str>,
        description: Option<&str>,
    ) -> Result<Self> {
        let mut s = self.inner.clone();
        if let Some(m) = model {
            s.model = m.inner;
        }
        if let Some(c) = controller {
            s.controller = c.inner;
        }
        if let Some(t) = theta0 {
            let r = rows("theta0", &t, Some(&THETA))?;
            if r.batch {
                return Err(Error::Value("`theta0` must have shape (2,)".into()));
            }
            let a = r.at(0);
            s.x0.theta = nalgebra::Vector2::new(a[0], a[1]);
        }
        if let Some(d) = dtheta0 {
            let r = rows("dtheta0", &d, Some(&DTHETA))?;
            if r.batch {
                return Err(Error::Value("`dtheta0` must have shape (2,)".into()));
            }
            let a = r.at(0);
            s.x0.dtheta = nalgebra::Vector2::new(a[0], a[1]);
        }
        if let Some(c) = config {
            s.sim = c.inner;
        }
        if let Some(n) = name {
            s.name = n.into();
        }
        if let Some(d) = description {
            s.description = d.into();
        }
        Ok(Self { inner: s })
    }

    /// Name (log files are named after it).
    #[getter]
    fn name(&self) -> &str {
        &self.inner.name
    }
    /// One line on what it shows.
    #[getter]
    fn description(&self) -> &str {
        &self.inner.description
    }
    /// The walker.
    #[getter]
    fn model(&self) -> PyCompassModel {
        PyCompassModel {
            inner: self.inner.model,
        }
    }
    /// The walker's parameters.
    #[getter]
    fn params(&self) -> PyCompassParams {
        PyCompassParams {
            inner: *self.inner.model.params(),
        }
    }
    /// The controller (a new object of its own class on every access).
    #[getter]
    fn controller(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        controller_object(py, self.inner.controller)
    }
    /// Initial angles, rad.
    #[getter]
    fn theta0<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(py, [self.inner.x0.theta[0], self.inner.x0.theta[1]])
    }
    /// Initial rates, rad/s.
    #[getter]
    fn dtheta0<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(py, [self.inner.x0.dtheta[0], self.inner.x0.dtheta[1]])
    }
    /// Integrator settings.
    #[getter]
    fn config(&self) -> PySimConfig {
        PySimConfig {
            inner: self.inner.sim,
        }
    }

    /// Simulates the scenario (`simulate(scenario, ...)`).
    #[pyo3(signature = (*, config = None, duration = None, h = None, max_steps = None, record_every = None))]
    fn simulate(
        &self,
        py: Python<'_>,
        config: Option<PySimConfig>,
        #[pyo3(from_py_with = float_or_none)] duration: Option<f64>,
        #[pyo3(from_py_with = float_or_none)] h: Option<f64>,
        max_steps: Option<IntArg>,
        record_every: Option<IntArg>,
    ) -> Result<PySimResult> {
        let mut sc = self.inner.clone();
        apply_overrides(&mut sc.sim, config, duration, h, max_steps, record_every)?;
        run(py, &sc)
    }

    fn __repr__(&self) -> String {
        let x = &self.inner.x0;
        format!(
            "Scenario(name={:?}, controller={}, theta0=[{:?}, {:?}], dtheta0=[{:?}, {:?}])",
            self.inner.name,
            controller_repr(&self.inner.controller),
            x.theta[0],
            x.theta[1],
            x.dtheta[0],
            x.dtheta[1]
        )
    }
}

/// `os.fspath` of a `str` or path-like, as a `str`.
pub fn fspath(obj: &Bound<'_, PyAny>) -> Result<String> {
    if let Ok(s) = obj.cast::<PyString>() {
        return Ok(s.to_str()?.to_owned());
    }
    let os = obj.py().import("os")?;
    let p = os
        .call_method1("fspath", (obj,))
        .map_err(|_| Error::Type(format!("expected a str or os.PathLike, not {}", type_name(obj))))?;
    match p.cast::<PyString>() {
        Ok(s) => Ok(s.to_str()?.to_owned()),
        Err(_) => Err(Error::Type("the path must be a str path, not bytes".into())),
    }
}

/// The Python type name of an object, for messages.
pub fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".into())
}

/// A scenario from the first argument of `simulate` / `fixed_point`: a `Scenario`, a name or a
/// path; `None` for a `CompassModel`.
pub fn scenario_arg(obj: &Bound<'_, PyAny>) -> Result<Option<Scenario>> {
    if let Ok(s) = obj.cast::<PyScenario>() {
        return Ok(Some(s.get().inner.clone()));
    }
    if obj.cast::<PyCompassModel>().is_ok() {
        return Ok(None);
    }
    let is_path = obj.cast::<PyString>().is_ok() || obj.hasattr("__fspath__")?;
    if !is_path {
        return Err(Error::Type(format!(
            "the first argument must be a Scenario, a scenario name, a path to a TOML file or a \
             CompassModel, not {}",
            type_name(obj)
        )));
    }
    Ok(Some(Scenario::load(&fspath(obj)?)?))
}

pub(crate) fn apply_overrides(
    sim: &mut SimConfig,
    config: Option<PySimConfig>,
    duration: Option<f64>,
    h: Option<f64>,
    max_steps: Option<IntArg>,
    record_every: Option<IntArg>,
) -> Result<()> {
    let max_steps = max_steps.map(|v| v.to_u32("max_steps")).transpose()?;
    let record_every = record_every.map(|v| v.to_u32("record_every")).transpose()?;
    if let Some(c) = config {
        *sim = c.inner;
    }
    if let Some(d) = duration {
        sim.duration = d;
    }
    if let Some(h) = h {
        sim.h = h;
    }
    if let Some(m) = max_steps {
        sim.max_steps = Some(m);
    }
    if let Some(r) = record_every {
        sim.record_every = r;
    }
    sim.validate()?;
    Ok(())
}

/// The most memory a run may reserve for its records before it starts.
pub(crate) const MAX_RECORD_BYTES: f64 = 4.0 * 1024.0 * 1024.0 * 1024.0;

/// Refuses a run whose records would not fit: `ecc_sim::simulate` reserves the time series and
/// the event lists up front (from the duration), and a failed allocation would abort the
/// interpreter instead of raising.
pub fn check_record_memory(cfg: &SimConfig) -> Result<()> {
    let grid = (cfg.duration / cfg.h).ceil();
    let events = (cfg.duration / 0.05).ceil() + 16.0;
    let samples = if cfg.record_every == 0 {
        0.0
    } else {
        grid / f64::from(cfg.record_every) + 2.0 + 2.0 * events
    };
    // One sample: 10 f64 columns (pairs counted twice) plus mode, status and step.
    let per_sample = (14 * 8 + 6) as f64;
    let per_event = (std::mem::size_of::<StepEvent>() + std::mem::size_of::<StepSummary>()) as f64;
    let bytes = samples * per_sample + events * per_event;
    if bytes > MAX_RECORD_BYTES {
        return Err(Error::Py(pyo3::exceptions::PyMemoryError::new_err(format!(
            "a run of {} s with h = {} s and record_every = {} would reserve {:.1} GiB for its records \
             (at most {:.0} GiB): record fewer samples (record_every) or simulate in shorter pieces",
            cfg.duration,
            cfg.h,
            cfg.record_every,
            bytes / 1024f64.powi(3),
            MAX_RECORD_BYTES / 1024f64.powi(3)
        ))));
    }
    Ok(())
}

/// Runs a scenario with the GIL released (Ctrl-C answered within milliseconds, see
/// [`crate::interrupt`]), then converts the result.
fn run(py: Python<'_>, sc: &Scenario) -> Result<PySimResult> {
    let (model, cfg, ctrl, x0) = (sc.model, sc.sim, sc.controller, sc.x0);
    x0.check_finite()?;
    check_record_memory(&cfg)?;
    let r = crate::interrupt::detach_polling(py, move |poll| {
        ecc_sim::run::simulate_interruptible(&model, &cfg, ctrl, &x0, poll)
    })??;
    // `None` only when the poll said stop, and then `detach_polling` returned its exception.
    let r = r.ok_or_else(|| Error::Py(pyo3::exceptions::PyKeyboardInterrupt::new_err("interrupted")))?;
    crate::interrupt::check(py)?;
    PySimResult::build(py, r, sc)
}

/// Simulates from `(t = 0, x0)` until the duration, the step limit, a fall or an error, with the
/// GIL released (threads simulate in parallel).
///
/// Either `simulate(scenario, ...)` with a `Scenario`, a scenario name (`"fig7"`) or the path to
/// a TOML scenario file; or `simulate(model, controller, theta0, dtheta0, ...)`. The keyword
/// arguments override the integrator settings (`config` replaces them all, then `duration`, `h`,
/// `max_steps`, `record_every` override single fields). The controller is copied: the object
/// passed in is not changed. A fall is a result (`SimResult.outcome`), not an exception.
///
/// The kneed biped (§6): `simulate(kneed_scenario, ...)` with a `KneedScenario` or a kneed
/// scenario name (`"fig12"`) returns a `KneedSimResult` (three angles, the Fig. 11 phases and
/// transitions), with the same keyword arguments.
#[pyfunction]
#[pyo3(signature = (scenario_or_model, controller = None, theta0 = None, dtheta0 = None, /, *, config = None, duration = None, h = None, max_steps = None, record_every = None))]
#[allow(clippy::too_many_arguments)]
pub fn simulate(
    py: Python<'_>,
    scenario_or_model: &Bound<'_, PyAny>,
    controller: Option<PyRef<'_, PyController>>,
    theta0: Option<ArrayIn<'_>>,
    dtheta0: Option<ArrayIn<'_>>,
    config: Option<PySimConfig>,
    #[pyo3(from_py_with = float_or_none)] duration: Option<f64>,
    #[pyo3(from_py_with = float_or_none)] h: Option<f64>,
    max_steps: Option<IntArg>,
    record_every: Option<IntArg>,
) -> Result<Py<PyAny>> {
    // The kneed biped: a `KneedScenario` or a kneed scenario name (`"fig12"`).
    if let Some(case) = crate::kneed_sim::kneed_case_arg(scenario_or_model, "simulate")? {
        if controller.is_some() || theta0.is_some() || dtheta0.is_some() {
            return Err(Error::Type(
                "simulate(scenario, ...) takes no controller or initial state: use \
                 KneedScenario.replace(...) to change them"
                    .into(),
            ));
        }
        let r = crate::kneed_sim::simulate_case(py, case, config, duration, h, max_steps, record_every)?;
        return Ok(Py::new(py, r)?.into_any());
    }
    let mut sc = match scenario_arg(scenario_or_model)? {
        Some(sc) => {
            if controller.is_some() || theta0.is_some() || dtheta0.is_some() {
                return Err(Error::Type(
                    "simulate(scenario, ...) takes no controller or initial state: use \
                     Scenario.replace(...) to change them"
                        .into(),
                ));
            }
            sc
        }
        None => {
            let model = scenario_or_model
                .extract::<PyCompassModel>()
                .map_err(PyErr::from)?;
            let (Some(c), Some(t), Some(d)) = (controller, theta0, dtheta0) else {
                return Err(Error::Type(
                    "simulate(model, controller, theta0, dtheta0): a controller and the initial \
                     state are needed"
                        .into(),
                ));
            };
            Scenario {
                name: "python".into(),
                description: String::new(),
                model: model.inner,
                controller: c.inner,
                x0: initial_state(&t, &d)?,
                sim: SimConfig::default(),
            }
        }
    };
    apply_overrides(&mut sc.sim, config, duration, h, max_steps, record_every)?;
    Ok(Py::new(py, run(py, &sc)?)?.into_any())
}

/// For `bench/overhead.py`: runs `scenario` `repeat` times with `ecc_sim::simulate` entirely in
/// Rust (GIL released; the result is dropped after the clock stops) and returns the wall time of
/// each run in s: the Rust-native time that a `simulate()` call from Python is compared with.
#[pyfunction]
#[pyo3(name = "_native_simulate_times")]
pub fn native_simulate_times(
    py: Python<'_>,
    scenario: PyRef<'_, PyScenario>,
    repeat: u32,
) -> Result<Vec<f64>> {
    let sc = scenario.inner.clone();
    sc.x0.check_finite()?;
    check_record_memory(&sc.sim)?;
    py.detach(move || {
        let mut out = Vec::new();
        for _ in 0..repeat {
            let t0 = std::time::Instant::now();
            let r = std::hint::black_box(ecc_sim::simulate(&sc.model, &sc.sim, sc.controller, &sc.x0)?);
            out.push(t0.elapsed().as_secs_f64());
            drop(r); // not timed, as the Python side keeps its result
        }
        Ok(out)
    })
}

// ---------------------------------------------------------------------------------------------
// Results

/// Why a run ended: `kind` is `"walking"` (reached the duration or the step limit, still
/// walking), `"fell"` or `"error"` (the run could not continue); `reason` the machine-readable
/// reason (`"hip_too_low"`, `"backward"`, `"stance_foot_lift_off"`, `"slip"`,
/// `"no_lift_off_at_impact"`; `"foot_tipped"` and `"strike_while_rolling"` only for a plant with
/// feet, such as ecc-hw's virtual robot; `"too_many_events"`, `"non_finite_state"`), `None` when
/// walking.
#[pyclass(name = "Outcome", module = "ecc", frozen, eq)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PyOutcome {
    /// The wrapped Rust value.
    pub inner: Outcome,
}

impl From<Outcome> for PyOutcome {
    fn from(o: Outcome) -> Self {
        Self { inner: o }
    }
}

/// The machine-readable reason of an outcome (as in the MCAP `/outcome` channel).
pub fn outcome_reason(o: &Outcome) -> Option<&'static str> {
    match o {
        Outcome::Walking { .. } => None,
        Outcome::Fell { reason, .. } => Some(match reason {
            FallReason::HipTooLow => "hip_too_low",
            FallReason::Backward => "backward",
            FallReason::StanceFootLiftOff => "stance_foot_lift_off",
            FallReason::Slip => "slip",
            FallReason::NoLiftOffAtImpact => "no_lift_off_at_impact",
            FallReason::FootTipped => "foot_tipped",
            FallReason::StrikeWhileRolling => "strike_while_rolling",
        }),
        Outcome::Error { reason, .. } => Some(match reason {
            SimErrorKind::TooManyEvents => "too_many_events",
            SimErrorKind::NonFiniteState => "non_finite_state",
        }),
    }
}

#[pymethods]
impl PyOutcome {
    /// `"walking"`, `"fell"` or `"error"`.
    #[getter]
    fn kind(&self) -> &'static str {
        match self.inner {
            Outcome::Walking { .. } => "walking",
            Outcome::Fell { .. } => "fell",
            Outcome::Error { .. } => "error",
        }
    }
    /// Whether the walker was still walking at the end.
    #[getter]
    fn is_walking(&self) -> bool {
        self.inner.is_walking()
    }
    /// Heel strikes, for `"walking"` (else `None`).
    #[getter]
    fn steps(&self) -> Option<u32> {
        match self.inner {
            Outcome::Walking { steps } => Some(steps),
            _ => None,
        }
    }
    /// Time of the fall or error, s (`None` when walking).
    #[getter]
    fn t(&self) -> Option<f64> {
        match self.inner {
            Outcome::Walking { .. } => None,
            Outcome::Fell { t, .. } | Outcome::Error { t, .. } => Some(t),
        }
    }
    /// Machine-readable reason, `None` when walking.
    #[getter]
    fn reason(&self) -> Option<&'static str> {
        outcome_reason(&self.inner)
    }
    /// The outcome in words.
    #[getter]
    fn description(&self) -> String {
        self.inner.to_string()
    }
    fn __str__(&self) -> String {
        self.inner.to_string()
    }
    fn __repr__(&self) -> String {
        format!("<Outcome {}>", self.inner)
    }
}

/// One event, located inside its integration step: a heel strike (impact, relabelling,
/// `begin_step`) or a controller switch (`surface` is the switching surface's index).
#[pyclass(name = "StepEvent", module = "ecc", frozen)]
#[derive(Debug, Clone, Copy)]
pub struct PyStepEvent {
    /// The wrapped Rust value.
    pub inner: StepEvent,
}

#[pymethods]
impl PyStepEvent {
    /// Event time, s.
    #[getter]
    fn t(&self) -> f64 {
        self.inner.t
    }
    /// `"heel_strike"` or `"controller_switch"`.
    #[getter]
    fn kind(&self) -> &'static str {
        self.inner.kind.name()
    }
    /// The switching surface's index for a controller switch, `None` for a heel strike.
    #[getter]
    fn surface(&self) -> Option<u8> {
        match self.inner.kind {
            EventKind::HeelStrike => None,
            EventKind::ControllerSwitch(i) => Some(i),
        }
    }
    /// Heel strikes before this event (including it, for a heel strike).
    #[getter]
    fn step(&self) -> u32 {
        self.inner.step
    }
    /// Angles just before, rad.
    #[getter]
    fn pre_theta<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(py, [self.inner.pre.theta[0], self.inner.pre.theta[1]])
    }
    /// Rates just before, rad/s.
    #[getter]
    fn pre_dtheta<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(py, [self.inner.pre.dtheta[0], self.inner.pre.dtheta[1]])
    }
    /// Angles just after (relabelled after a heel strike), rad.
    #[getter]
    fn post_theta<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(py, [self.inner.post.theta[0], self.inner.post.theta[1]])
    }
    /// Rates just after, rad/s.
    #[getter]
    fn post_dtheta<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(py, [self.inner.post.dtheta[0], self.inner.post.dtheta[1]])
    }
    /// Mechanical-energy change at the event, J (0 for a controller switch).
    #[getter]
    fn energy_change(&self) -> f64 {
        self.inner.energy_change
    }
    /// Ground impulse at the new stance foot `[x, y]`, N·s (zero for a controller switch).
    #[getter]
    fn impulse<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(py, self.inner.impulse)
    }
    fn __repr__(&self) -> String {
        format!(
            "<StepEvent {} at t={:?} (step {})>",
            self.inner.kind.name(),
            self.inner.t,
            self.inner.step
        )
    }
}

/// Summary of one walking step, from one heel strike (or the start) to the next.
#[pyclass(name = "StepSummary", module = "ecc", frozen)]
#[derive(Debug, Clone, Copy)]
pub struct PyStepSummary {
    /// The wrapped Rust value.
    pub inner: StepSummary,
}

#[pymethods]
impl PyStepSummary {
    /// Step number, 0-based.
    #[getter]
    fn index(&self) -> u32 {
        self.inner.index
    }
    /// Start time, s.
    #[getter]
    fn t_start(&self) -> f64 {
        self.inner.t_start
    }
    /// Duration, s.
    #[getter]
    fn period(&self) -> f64 {
        self.inner.period
    }
    /// Distance between the feet at the heel strike, along the ground, m.
    #[getter]
    fn length(&self) -> f64 {
        self.inner.length
    }
    /// `length / period`, m/s.
    #[getter]
    fn speed(&self) -> f64 {
        self.inner.speed
    }
    /// Mechanical work put in, J.
    #[getter]
    fn energy_input(&self) -> f64 {
        self.inner.energy_input
    }
    /// Positive-and-negative actuator work, J.
    #[getter]
    fn actuator_work(&self) -> f64 {
        self.inner.actuator_work
    }
    /// Cost of transport.
    #[getter]
    fn cost_of_transport(&self) -> f64 {
        self.inner.cost_of_transport
    }
    /// Largest `|u1|`, N·m.
    #[getter]
    fn max_abs_u1(&self) -> f64 {
        self.inner.max_abs_u1
    }
    /// Largest `|u2|`, N·m.
    #[getter]
    fn max_abs_u2(&self) -> f64 {
        self.inner.max_abs_u2
    }
    /// ZMP range `(min, max)` over the step, m.
    #[getter]
    fn zmp_range(&self) -> (f64, f64) {
        (self.inner.zmp_range[0], self.inner.zmp_range[1])
    }
    /// Angles just after the step's heel strike (relabelled), rad.
    #[getter]
    fn post_theta<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(
            py,
            [self.inner.post_impact.theta[0], self.inner.post_impact.theta[1]],
        )
    }
    /// Rates just after the step's heel strike, rad/s.
    #[getter]
    fn post_dtheta<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(
            py,
            [self.inner.post_impact.dtheta[0], self.inner.post_impact.dtheta[1]],
        )
    }
    fn __repr__(&self) -> String {
        let s = &self.inner;
        format!(
            "<StepSummary {}: period={:.4} s, length={:.4} m, speed={:.4} m/s>",
            s.index, s.period, s.length, s.speed
        )
    }
}

/// Everything a run produced. The time series are read-only numpy arrays, one entry per recorded
/// sample (every event adds two samples at the same `t`, just before and just after):
/// `t` (s), `theta`, `dtheta` (`(n, 2)`), `u` (`(n, 2)`, N·m), `E`, `E_phi` (J), `zmp` (m, NaN
/// where `R_n <= 0`), `R_n`, `R_t` (N), `mode` (controller mode, `uint8`), `status` (controller
/// status bits, `uint8`), `step` (heel strikes before the sample, `uint32`), `stance_foot`
/// (`(n, 2)`, m). Then the events, the per-step summaries and the outcome.
#[pyclass(name = "SimResult", module = "ecc", frozen)]
pub struct PySimResult {
    /// Time, s.
    #[pyo3(get)]
    t: Py<PyAny>,
    /// `[theta1, theta2]`, rad.
    #[pyo3(get)]
    theta: Py<PyAny>,
    /// `[dtheta1, dtheta2]`, rad/s.
    #[pyo3(get)]
    dtheta: Py<PyAny>,
    /// `[u1, u2]`, N·m.
    #[pyo3(get)]
    u: Py<PyAny>,
    /// Total energy `E` (Eq. 9), J.
    #[pyo3(get, name = "E")]
    energy: Py<PyAny>,
    /// Virtual energy `E_phi` (Eq. 7), J.
    #[pyo3(get, name = "E_phi")]
    virtual_energy: Py<PyAny>,
    /// ZMP from the ankle along the ground (Eq. 14), m; NaN when `R_n <= 0`.
    #[pyo3(get)]
    zmp: Py<PyAny>,
    /// Normal ground reaction `R_n`, N.
    #[pyo3(get, name = "R_n")]
    r_n: Py<PyAny>,
    /// Tangential ground reaction `R_t`, N.
    #[pyo3(get, name = "R_t")]
    r_t: Py<PyAny>,
    /// Controller mode (`Controller.mode`).
    #[pyo3(get)]
    mode: Py<PyAny>,
    /// Controller status bits.
    #[pyo3(get)]
    status: Py<PyAny>,
    /// Heel strikes before the sample.
    #[pyo3(get)]
    step: Py<PyAny>,
    /// World position of the stance foot `(x, y)`, m.
    #[pyo3(get)]
    stance_foot: Py<PyAny>,
    /// The events, in order (a tuple of `StepEvent`).
    #[pyo3(get)]
    events: Py<PyTuple>,
    /// The completed steps (a tuple of `StepSummary`).
    #[pyo3(get)]
    steps: Py<PyTuple>,
    /// Why the run ended.
    #[pyo3(get)]
    outcome: Py<PyOutcome>,
    /// Final time, s.
    #[pyo3(get)]
    t_final: f64,
    /// Integration steps taken (grid steps plus event steps).
    #[pyo3(get)]
    rk4_steps: u64,
    // What a log needs.
    x_final: CompassState,
    mode_final: u8,
    step_data: Vec<StepSummary>,
    event_data: Vec<StepEvent>,
    outcome_data: Outcome,
    scenario: Scenario,
}

impl PySimResult {
    fn build(py: Python<'_>, r: SimResult, sc: &Scenario) -> Result<Self> {
        let SimResult {
            series,
            events,
            steps,
            outcome,
            t_final,
            x_final,
            mode_final,
            rk4_steps,
        } = r;
        let TimeSeries {
            t,
            theta,
            dtheta,
            u,
            energy,
            virtual_energy,
            zmp,
            r_n,
            r_t,
            mode,
            status,
            step,
            stance_foot,
        } = series;
        let f1 = |v: Vec<f64>| freeze(Array1::from(v).into_pyarray(py)).map(|b| b.unbind());
        let f2 = |v: Vec<[f64; 2]>| array2(py, v).and_then(freeze).map(|b| b.unbind());
        let ev: Vec<Py<PyStepEvent>> = events
            .iter()
            .map(|e| Py::new(py, PyStepEvent { inner: *e }))
            .collect::<PyResult<_>>()?;
        let st: Vec<Py<PyStepSummary>> = steps
            .iter()
            .map(|s| Py::new(py, PyStepSummary { inner: *s }))
            .collect::<PyResult<_>>()?;
        Ok(Self {
            t: f1(t)?,
            theta: f2(theta)?,
            dtheta: f2(dtheta)?,
            u: f2(u)?,
            energy: f1(energy)?,
            virtual_energy: f1(virtual_energy)?,
            zmp: f1(zmp)?,
            r_n: f1(r_n)?,
            r_t: f1(r_t)?,
            mode: freeze(Array1::from(mode).into_pyarray(py))?.unbind(),
            status: freeze(Array1::from(status).into_pyarray(py))?.unbind(),
            step: freeze(Array1::from(step).into_pyarray(py))?.unbind(),
            stance_foot: f2(stance_foot)?,
            events: PyTuple::new(py, ev)?.unbind(),
            steps: PyTuple::new(py, st)?.unbind(),
            outcome: Py::new(py, PyOutcome { inner: outcome })?,
            t_final,
            rk4_steps,
            x_final,
            mode_final,
            step_data: steps,
            event_data: events,
            outcome_data: outcome,
            scenario: sc.clone(),
        })
    }

    /// The Rust result again, from the (read-only) arrays: for writing logs.
    pub fn to_rust(&self, py: Python<'_>) -> Result<SimResult> {
        let v1 = |o: &Py<PyAny>| -> Result<Vec<f64>> {
            let a: PyReadonlyArray1<'_, f64> = o.bind(py).extract()?;
            Ok(a.as_array().to_vec())
        };
        let v2 = |o: &Py<PyAny>| -> Result<Vec<[f64; 2]>> {
            let a: PyReadonlyArray2<'_, f64> = o.bind(py).extract()?;
            let at =
                |r: &numpy::ndarray::ArrayView1<'_, f64>, i: usize| r.get(i).copied().unwrap_or(f64::NAN);
            Ok(a.as_array()
                .rows()
                .into_iter()
                .map(|r| [at(&r, 0), at(&r, 1)])
                .collect())
        };
        let mode: PyReadonlyArray1<'_, u8> = self.mode.bind(py).extract()?;
        let status: PyReadonlyArray1<'_, u8> = self.status.bind(py).extract()?;
        let step: PyReadonlyArray1<'_, u32> = self.step.bind(py).extract()?;
        let series = TimeSeries {
            t: v1(&self.t)?,
            theta: v2(&self.theta)?,
            dtheta: v2(&self.dtheta)?,
            u: v2(&self.u)?,
            energy: v1(&self.energy)?,
            virtual_energy: v1(&self.virtual_energy)?,
            zmp: v1(&self.zmp)?,
            r_n: v1(&self.r_n)?,
            r_t: v1(&self.r_t)?,
            mode: mode.as_array().to_vec(),
            status: status.as_array().to_vec(),
            step: step.as_array().to_vec(),
            stance_foot: v2(&self.stance_foot)?,
        };
        Ok(SimResult {
            series,
            events: self.event_data.clone(),
            steps: self.step_data.clone(),
            outcome: self.outcome_data,
            t_final: self.t_final,
            x_final: self.x_final,
            mode_final: self.mode_final,
            rk4_steps: self.rk4_steps,
        })
    }

    /// The scenario that was run (with the overrides applied).
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The model of the run.
    pub fn model(&self) -> CompassModel {
        self.scenario.model
    }

    /// The initial controller of the run.
    pub fn controller(&self) -> AnyController {
        self.scenario.controller
    }
}

#[pymethods]
impl PySimResult {
    /// Number of recorded samples.
    fn __len__(&self, py: Python<'_>) -> PyResult<usize> {
        self.t.bind(py).len()
    }

    /// Final angles, rad.
    #[getter]
    fn theta_final<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(py, [self.x_final.theta[0], self.x_final.theta[1]])
    }
    /// Final rates, rad/s.
    #[getter]
    fn dtheta_final<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(py, [self.x_final.dtheta[0], self.x_final.dtheta[1]])
    }
    /// The scenario that was run (integrator overrides applied).
    #[getter(scenario)]
    fn py_scenario(&self) -> PyScenario {
        PyScenario {
            inner: self.scenario.clone(),
        }
    }

    /// The step summaries as arrays (one entry per completed step): `index`, `t_start`, `t_end`,
    /// `period`, `length`, `speed`, `energy_input`, `actuator_work`, `cost_of_transport`,
    /// `max_abs_u1`, `max_abs_u2`, `zmp_min`, `zmp_max`, `post_theta`, `post_dtheta` (`(k, 2)`)
    /// and `E_post`, the energy just after each heel strike (J).
    fn step_table<'py>(&self, py: Python<'py>) -> Result<Bound<'py, PyDict>> {
        let s = &self.step_data;
        let d = PyDict::new(py);
        let col =
            |f: fn(&StepSummary) -> f64| Array1::from(s.iter().map(f).collect::<Vec<_>>()).into_pyarray(py);
        d.set_item(
            "index",
            Array1::from(s.iter().map(|x| x.index).collect::<Vec<_>>()).into_pyarray(py),
        )?;
        d.set_item("t_start", col(|x| x.t_start))?;
        d.set_item("t_end", col(|x| x.t_start + x.period))?;
        d.set_item("period", col(|x| x.period))?;
        d.set_item("length", col(|x| x.length))?;
        d.set_item("speed", col(|x| x.speed))?;
        d.set_item("energy_input", col(|x| x.energy_input))?;
        d.set_item("actuator_work", col(|x| x.actuator_work))?;
        d.set_item("cost_of_transport", col(|x| x.cost_of_transport))?;
        d.set_item("max_abs_u1", col(|x| x.max_abs_u1))?;
        d.set_item("max_abs_u2", col(|x| x.max_abs_u2))?;
        d.set_item("zmp_min", col(|x| x.zmp_range[0]))?;
        d.set_item("zmp_max", col(|x| x.zmp_range[1]))?;
        let pt: Vec<[f64; 2]> = s
            .iter()
            .map(|x| [x.post_impact.theta[0], x.post_impact.theta[1]])
            .collect();
        let pd: Vec<[f64; 2]> = s
            .iter()
            .map(|x| [x.post_impact.dtheta[0], x.post_impact.dtheta[1]])
            .collect();
        d.set_item("post_theta", array2(py, pt)?)?;
        d.set_item("post_dtheta", array2(py, pd)?)?;
        let model = self.scenario.model;
        let e: Vec<f64> = s.iter().map(|x| model.energy(&x.post_impact)).collect();
        d.set_item("E_post", Array1::from(e).into_pyarray(py))?;
        Ok(d)
    }

    /// Writes the run as an MCAP log (see `write_mcap`).
    #[pyo3(signature = (path, *, name = None, params = None, scene_every = IntArg::of(10), compress = true))]
    #[pyo3(text_signature = "($self, path, *, name=None, params=None, scene_every=10, compress=True)")]
    fn write_mcap(
        slf: &Bound<'_, Self>,
        path: &Bound<'_, PyAny>,
        name: Option<&str>,
        params: Option<Bound<'_, PyDict>>,
        scene_every: IntArg,
        compress: bool,
    ) -> Result<()> {
        crate::mcap_io::write_result(
            slf,
            path,
            name,
            params,
            scene_every.to_u32("scene_every")?,
            compress,
        )
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        let n = self.t.bind(py).len().unwrap_or(0);
        format!(
            "<SimResult {}: {} samples, {} steps, t_final={:.4} s>",
            self.outcome_data,
            n,
            self.step_data.len(),
            self.t_final
        )
    }
}

/// Registers the simulation classes and functions.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PySimConfig>()?;
    m.add_class::<PyScenario>()?;
    m.add_class::<PyOutcome>()?;
    m.add_class::<PyStepEvent>()?;
    m.add_class::<PyStepSummary>()?;
    m.add_class::<PySimResult>()?;
    m.add_function(pyo3::wrap_pyfunction!(simulate, m)?)?;
    m.add_function(pyo3::wrap_pyfunction!(native_simulate_times, m)?)?;
    m.add("NAMED", PyTuple::new(m.py(), NAMED)?)?;
    Ok(())
}
