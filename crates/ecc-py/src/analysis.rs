//! Poincaré analysis on the heel-strike section (Eqs. 35–38): return map, Jacobian, fixed point
//! with its multipliers and singular values, and sweeps (natural continuation in one parameter).
//! Every computation releases the GIL.

use crate::control::PyController;
use crate::convert::{array1, float, out_rows, rows, ArrayIn, IntArg, DTHETA, THETA};
use crate::errors::{Error, Result};
use crate::interrupt::detach_polling;
use crate::model::PyCompassModel;
use crate::sim::{scenario_arg, PySimConfig};
use ecc_core::control::AnyController;
use ecc_core::error::{ParamError, ParamErrorKind};
use ecc_core::model::compass::CompassModel;
use ecc_sim::hybrid::SimConfig;
use ecc_sim::poincare::{
    self, section_of as section_of_state, state_from_section as state_of_section, FixedPoint, GaitCriteria,
    MapError, PoincareConfig, SectionPoint,
};
use ecc_sim::scenario::Scenario;
use nalgebra::{Complex, Matrix3, Vector3};
use numpy::ndarray::{Array1, Array2};
use numpy::{AllowTypeChange, IntoPyArray, PyArrayLike2};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

/// Settings of the Poincaré analysis: the integrator settings of one return (`sim`; its
/// `duration` is the time limit of one return; default: 1 ms steps, 5 s, no recording), the
/// finite-difference step of the Jacobian `fd_step` (rad, rad/s, in `(0, 0.1)`), the Newton
/// tolerance `tol` on `|F(x) - x|` and at most `max_iter` Newton iterations.
#[pyclass(name = "PoincareConfig", module = "ecc", frozen, eq, from_py_object)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PyPoincareConfig {
    /// The wrapped Rust value.
    pub inner: PoincareConfig,
}

fn bad(field: &'static str, value: f64, range: (f64, f64)) -> Error {
    Error::Param(ParamError {
        field,
        kind: if value.is_finite() {
            ParamErrorKind::OutOfRange
        } else {
            ParamErrorKind::NonFinite
        },
        value,
        range,
        unit: "",
    })
}

pub(crate) fn check_poincare(c: &PoincareConfig) -> Result<()> {
    c.sim.validate()?;
    if !(c.fd_step.is_finite() && c.fd_step > 0.0 && c.fd_step < 0.1) {
        return Err(bad("fd_step", c.fd_step, (0.0, 0.1)));
    }
    if !(c.tol.is_finite() && c.tol > 0.0) {
        return Err(bad("tol", c.tol, (0.0, f64::INFINITY)));
    }
    if c.max_iter == 0 {
        return Err(bad("max_iter", 0.0, (1.0, f64::INFINITY)));
    }
    Ok(())
}

#[pymethods]
impl PyPoincareConfig {
    #[new]
    #[pyo3(signature = (sim = None, *, fd_step = 1e-6, tol = 1e-11, max_iter = IntArg::of(30)))]
    #[pyo3(text_signature = "(sim=None, *, fd_step=1e-06, tol=1e-11, max_iter=30)")]
    fn new(
        sim: Option<PySimConfig>,
        #[pyo3(from_py_with = float)] fd_step: f64,
        #[pyo3(from_py_with = float)] tol: f64,
        max_iter: IntArg,
    ) -> Result<Self> {
        let max_iter = max_iter.to_u32("max_iter")?;
        let c = PoincareConfig {
            sim: sim.map(|s| s.inner).unwrap_or(PoincareConfig::default().sim),
            fd_step,
            tol,
            max_iter,
        };
        check_poincare(&c)?;
        Ok(Self { inner: c })
    }
    /// Integrator settings of one return.
    #[getter]
    fn sim(&self) -> PySimConfig {
        PySimConfig {
            inner: self.inner.sim,
        }
    }
    /// Finite-difference step of the Jacobian.
    #[getter]
    fn fd_step(&self) -> f64 {
        self.inner.fd_step
    }
    /// Newton tolerance on `|F(x) - x|`.
    #[getter]
    fn tol(&self) -> f64 {
        self.inner.tol
    }
    /// Newton iterations at most.
    #[getter]
    fn max_iter(&self) -> u32 {
        self.inner.max_iter
    }
    fn __repr__(&self) -> String {
        format!(
            "PoincareConfig(sim=SimConfig(h={:?}, duration={:?}, ...), fd_step={:?}, tol={:?}, max_iter={})",
            self.inner.sim.h,
            self.inner.sim.duration,
            self.inner.fd_step,
            self.inner.tol,
            self.inner.max_iter
        )
    }
}

/// The Poincaré settings for a scenario: its integrator and fall settings with a 5 s time limit
/// per return and no recording (as `ecc-sim fixed-point`), the default Newton settings.
pub(crate) fn scenario_config(sc: &Scenario) -> PoincareConfig {
    PoincareConfig {
        sim: SimConfig {
            duration: poincare::RETURN_TIME_LIMIT,
            max_steps: None,
            record_every: 0,
            ..sc.sim
        },
        ..PoincareConfig::default()
    }
}

/// Newton's first guess after walking `n` steps from the scenario's initial state (its own
/// section point if no step completes).
/// A warm-up reserves its memory up front; refuse what would not fit before starting it.
fn check_warmup_memory(cfg: &PoincareConfig, n: u32) -> Result<()> {
    if n > poincare::MAX_WARMUP_STEPS {
        return Err(Error::Value(format!(
            "`warmup` = {n} steps is more than {} (each step may take up to {} s of simulated \
             time, and a run is at most 1e6 s)",
            poincare::MAX_WARMUP_STEPS,
            poincare::RETURN_TIME_LIMIT
        )));
    }
    crate::sim::check_record_memory(&SimConfig {
        duration: poincare::RETURN_TIME_LIMIT * f64::from(n),
        max_steps: Some(n),
        record_every: 0,
        ..cfg.sim
    })
}

fn warmup_guess(
    sc: &Scenario,
    cfg: &PoincareConfig,
    n: u32,
    poll: &mut dyn FnMut() -> bool,
) -> Result<SectionPoint> {
    check_warmup_memory(cfg, n)?;
    let w = poincare::warmup_interruptible(&sc.model, sc.controller, &cfg.sim, &sc.x0, n, poll)?;
    Ok(w.ok_or(Error::Map(MapError::Interrupted))?.guess)
}

fn section(what: &str, x: &ArrayIn<'_>) -> Result<SectionPoint> {
    let r = rows("x", x, Some(&["x[0]", "x[1]", "x[2]"]))?;
    if r.batch {
        return Err(Error::Value(format!(
            "`{what}` is one section point of shape (3,)"
        )));
    }
    let a = r.at(0);
    Ok(Vector3::new(a[0], a[1], a[2]))
}

fn complex_array(py: Python<'_>, e: &[Complex<f64>]) -> Py<PyAny> {
    Array1::from(e.to_vec()).into_pyarray(py).into_any().unbind()
}

fn matrix_array(py: Python<'_>, j: &Matrix3<f64>) -> Result<Py<PyAny>> {
    let v: Vec<f64> = (0..3).flat_map(|r| (0..3).map(move |c| j[(r, c)])).collect();
    let a = Array2::from_shape_vec((3, 3), v).map_err(|e| Error::Value(e.to_string()))?;
    Ok(a.into_pyarray(py).into_any().unbind())
}

fn vec3(py: Python<'_>, x: &SectionPoint) -> Py<PyAny> {
    array1(py, [x[0], x[1], x[2]]).into_any().unbind()
}

/// A fixed point `x*` of the return map on the heel-strike section with its stability:
/// section coordinates `x = [theta2⁺ - theta1⁺, dtheta1⁺, dtheta2⁺]` (Eq. 36), the step's
/// period, length and speed, the Jacobian `∇F(x*)` (Eq. 38, central differences with step
/// `fd_step`), its eigenvalues (Floquet multipliers, by decreasing modulus) and singular values.
///
/// The kneed biped's (`fixed_point("fig12")`) is on the same section, just after the heel strike
/// with the new swing knee straight and released: its `theta`, `dtheta` have three entries.
#[pyclass(name = "FixedPoint", module = "ecc", frozen)]
pub struct PyFixedPoint {
    inner: FixedPoint,
    walker: FixedPointWalker,
}

/// Whose fixed point: the compass's post-impact state follows from its model; the kneed biped's
/// is computed when it is found ([`crate::kneed_sim`]).
enum FixedPointWalker {
    Compass(CompassModel),
    Kneed {
        post: ecc_core::model::kneed::KneedState,
        energy: f64,
    },
}

impl PyFixedPoint {
    /// A kneed biped's fixed point with its post-impact state and energy.
    pub(crate) fn kneed(inner: FixedPoint, post: ecc_core::model::kneed::KneedState, energy: f64) -> Self {
        Self {
            inner,
            walker: FixedPointWalker::Kneed { post, energy },
        }
    }
}

#[pymethods]
impl PyFixedPoint {
    /// `x*`, shape `(3,)`.
    #[getter]
    fn x(&self, py: Python<'_>) -> Py<PyAny> {
        vec3(py, &self.inner.x)
    }
    /// The post-impact angles of the limit cycle, rad (three for the kneed biped).
    #[getter]
    fn theta<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        match &self.walker {
            FixedPointWalker::Compass(model) => {
                let s = state_of_section(model, &self.inner.x);
                array1(py, [s.theta[0], s.theta[1]])
            }
            FixedPointWalker::Kneed { post, .. } => array1(py, [post.theta[0], post.theta[1], post.theta[2]]),
        }
    }
    /// The post-impact rates of the limit cycle, rad/s (three for the kneed biped).
    #[getter]
    fn dtheta<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        match &self.walker {
            FixedPointWalker::Compass(model) => {
                let s = state_of_section(model, &self.inner.x);
                array1(py, [s.dtheta[0], s.dtheta[1]])
            }
            FixedPointWalker::Kneed { post, .. } => {
                array1(py, [post.dtheta[0], post.dtheta[1], post.dtheta[2]])
            }
        }
    }
    /// The energy just after impact on the limit cycle, J.
    #[getter]
    fn energy(&self) -> f64 {
        match &self.walker {
            FixedPointWalker::Compass(model) => model.energy(&state_of_section(model, &self.inner.x)),
            FixedPointWalker::Kneed { energy, .. } => *energy,
        }
    }
    /// `|F(x*) - x*|`.
    #[getter]
    fn residual(&self) -> f64 {
        self.inner.residual
    }
    /// Newton iterations used.
    #[getter]
    fn iterations(&self) -> u32 {
        self.inner.iterations
    }
    /// Step period, s.
    #[getter]
    fn period(&self) -> f64 {
        self.inner.period
    }
    /// Step length, m.
    #[getter]
    fn length(&self) -> f64 {
        self.inner.length
    }
    /// Mean speed, m/s.
    #[getter]
    fn speed(&self) -> f64 {
        self.inner.speed
    }
    /// `∇F(x*)`, shape `(3, 3)`.
    #[getter]
    fn jacobian(&self, py: Python<'_>) -> Result<Py<PyAny>> {
        matrix_array(py, &self.inner.jacobian)
    }
    /// Eigenvalues of `∇F(x*)` (complex, by decreasing modulus).
    #[getter]
    fn eigenvalues(&self, py: Python<'_>) -> Py<PyAny> {
        complex_array(py, &self.inner.eigenvalues)
    }
    /// Singular values of `∇F(x*)`, decreasing.
    #[getter]
    fn singular_values<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(py, self.inner.singular_values)
    }
    /// The finite-difference step used.
    #[getter]
    fn fd_step(&self) -> f64 {
        self.inner.fd_step
    }
    /// Largest eigenvalue modulus.
    #[getter]
    fn spectral_radius(&self) -> f64 {
        self.inner.spectral_radius()
    }
    /// Largest singular value.
    #[getter]
    fn max_singular_value(&self) -> f64 {
        self.inner.max_singular_value()
    }
    /// Whether every multiplier lies inside the unit circle.
    #[getter]
    fn is_stable(&self) -> bool {
        self.inner.is_stable()
    }
    /// Whether this fixed point is a walking gait: steps of at least 1 cm at a mean speed of at
    /// least 1 cm/s (`walking_verdict` takes other bounds). A fixed point below them is
    /// degenerate (e.g. the passive walker on level ground creeping to rest, 0.08 mm steps).
    #[getter]
    fn walking(&self) -> bool {
        self.inner.walking(&GaitCriteria::default()).is_ok()
    }
    /// Why this fixed point is not a walking gait by the default bounds (`None` when it is).
    #[getter]
    fn walking_reason(&self) -> Option<String> {
        self.inner.walking(&GaitCriteria::default()).err()
    }
    /// `(walking, reason)` by the given bounds: the shortest step (m) and the slowest mean speed
    /// (m/s) that count as walking; `reason` is `None` when walking.
    // The defaults are `GaitCriteria::default()`'s, as literals so that the signature shows them.
    #[pyo3(signature = (*, min_step_length = 0.01, min_speed = 0.01))]
    fn walking_verdict(
        &self,
        #[pyo3(from_py_with = float)] min_step_length: f64,
        #[pyo3(from_py_with = float)] min_speed: f64,
    ) -> Result<(bool, Option<String>)> {
        for (name, v) in [("min_step_length", min_step_length), ("min_speed", min_speed)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::Value(format!(
                    "`{name}` must be a finite number >= 0, not {v:e}"
                )));
            }
        }
        let r = self.inner.walking(&GaitCriteria {
            min_step_length,
            min_speed,
        });
        Ok((r.is_ok(), r.err()))
    }
    fn __repr__(&self) -> String {
        let x = &self.inner.x;
        format!(
            "<FixedPoint x=[{:.6}, {:.6}, {:.6}], period={:.5} s, spectral_radius={:.6}, {}>",
            x[0],
            x[1],
            x[2],
            self.inner.period,
            self.inner.spectral_radius(),
            match (self.inner.is_stable(), self.walking()) {
                (true, true) => "stable",
                (false, true) => "unstable",
                (true, false) => "stable, not walking",
                (false, false) => "unstable, not walking",
            }
        )
    }
}

/// One return of the map (`return_map`): the next post-impact section point `x_next`, the
/// step's duration `period` (s) and length (m).
#[pyclass(name = "MapReturn", module = "ecc", frozen, get_all)]
pub struct PyMapReturn {
    /// `F(x)`, shape `(3,)`.
    pub x_next: Py<PyAny>,
    /// Time to the heel strike, s.
    pub period: f64,
    /// Step length at the strike, m.
    pub length: f64,
}

#[pymethods]
impl PyMapReturn {
    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "MapReturn(x_next={}, period={:?}, length={:?})",
            self.x_next.bind(py),
            self.period,
            self.length
        )
    }
}

/// Model, controller and one-return settings from `(model, controller, config)`.
fn model_args(
    model: &Bound<'_, PyAny>,
    controller: &PyController,
    config: Option<PySimConfig>,
) -> Result<(CompassModel, AnyController, SimConfig)> {
    let model: PyCompassModel = model.extract().map_err(PyErr::from)?;
    let cfg = config.map(|c| c.inner).unwrap_or(PoincareConfig::default().sim);
    Ok((model.inner, controller.inner, cfg))
}

/// The return map `F` (Eq. 35): one step from the post-impact section point `x` to the next heel
/// strike. `config` is the integrator setting of one return (default: `PoincareConfig().sim`).
/// Raises `PoincareError` when the walker does not come back to the section.
#[pyfunction]
#[pyo3(signature = (model, controller, x, /, *, config = None))]
pub fn return_map(
    py: Python<'_>,
    model: &Bound<'_, PyAny>,
    controller: PyRef<'_, PyController>,
    x: ArrayIn<'_>,
    config: Option<PySimConfig>,
) -> Result<PyMapReturn> {
    let (m, c, cfg) = model_args(model, &controller, config)?;
    let x = section("x", &x)?;
    let r = detach_polling(py, move |poll| {
        poincare::return_map_interruptible(&m, &c, &cfg, &x, poll)
    })??;
    Ok(PyMapReturn {
        x_next: vec3(py, &r.x_next),
        period: r.period,
        length: r.length,
    })
}

/// `∇F(x)` by central differences with step `d` (6 returns), shape `(3, 3)`.
#[pyfunction]
#[pyo3(signature = (model, controller, x, /, *, d = 1e-6, config = None))]
pub fn jacobian(
    py: Python<'_>,
    model: &Bound<'_, PyAny>,
    controller: PyRef<'_, PyController>,
    x: ArrayIn<'_>,
    #[pyo3(from_py_with = float)] d: f64,
    config: Option<PySimConfig>,
) -> Result<Py<PyAny>> {
    let (m, c, cfg) = model_args(model, &controller, config)?;
    let x = section("x", &x)?;
    if !(d.is_finite() && d > 0.0 && d < 0.1) {
        return Err(bad("d", d, (0.0, 0.1)));
    }
    let j = py.detach(move || poincare::jacobian(&m, &c, &cfg, &x, d))?;
    matrix_array(py, &j)
}

/// The limit cycle as a fixed point of the return map, by damped Newton on `F(x) - x`.
///
/// Either `fixed_point(scenario)` — a `Scenario`, a name or a TOML path: Newton starts from the
/// post-impact state after `warmup` steps from the scenario's initial state (as
/// `ecc-sim fixed-point`), with the scenario's integrator settings unless `config` is given — or
/// `fixed_point(model, controller, guess)` with a section point `guess` of shape `(3,)`.
/// Raises `PoincareError` when Newton does not converge or the walker does not return.
///
/// The kneed biped (§6): `fixed_point(kneed_scenario)` with a `KneedScenario` or a kneed
/// scenario name (`"fig12"`), as `ecc-sim fixed-point fig12`; the `FixedPoint`'s `theta` and
/// `dtheta` then have three entries (the new swing knee straight and released).
#[pyfunction]
#[pyo3(signature = (scenario_or_model, controller = None, guess = None, /, *, warmup = IntArg::of(10), config = None))]
#[pyo3(text_signature = "(scenario_or_model, controller=None, guess=None, /, *, warmup=10, config=None)")]
pub fn fixed_point(
    py: Python<'_>,
    scenario_or_model: &Bound<'_, PyAny>,
    controller: Option<PyRef<'_, PyController>>,
    guess: Option<ArrayIn<'_>>,
    warmup: IntArg,
    config: Option<PyPoincareConfig>,
) -> Result<PyFixedPoint> {
    let warmup = warmup.to_u32("warmup")?;
    let guess = guess.map(|g| section("guess", &g)).transpose()?;
    // The kneed biped: a `KneedScenario` or a kneed scenario name (`"fig12"`).
    if let Some(case) = crate::kneed_sim::kneed_case_arg(scenario_or_model, "fixed_point")? {
        if controller.is_some() {
            return Err(Error::Type(
                "fixed_point(scenario, ...) takes no controller: use KneedScenario.replace(...)".into(),
            ));
        }
        return crate::kneed_sim::fixed_point_case(py, case, guess, warmup, config.map(|c| c.inner));
    }
    match scenario_arg(scenario_or_model)? {
        Some(sc) => {
            if controller.is_some() {
                return Err(Error::Type(
                    "fixed_point(scenario, ...) takes no controller: use Scenario.replace(...)".into(),
                ));
            }
            let cfg = config.map(|c| c.inner).unwrap_or_else(|| scenario_config(&sc));
            check_poincare(&cfg)?;
            let model = sc.model;
            let fp = detach_polling(py, move |poll| -> Result<FixedPoint> {
                let g = match guess {
                    Some(g) => g,
                    None => warmup_guess(&sc, &cfg, warmup, poll)?,
                };
                Ok(poincare::fixed_point_interruptible(
                    &sc.model,
                    &sc.controller,
                    &cfg,
                    &g,
                    poll,
                )?)
            })??;
            Ok(PyFixedPoint {
                inner: fp,
                walker: FixedPointWalker::Compass(model),
            })
        }
        None => {
            let (Some(c), Some(g)) = (controller, guess) else {
                return Err(Error::Type(
                    "fixed_point(model, controller, guess): a controller and a guess are needed".into(),
                ));
            };
            let model: PyCompassModel = scenario_or_model.extract().map_err(PyErr::from)?;
            let (m, ctrl) = (model.inner, c.inner);
            let cfg = config.map(|c| c.inner).unwrap_or_default();
            let fp = detach_polling(py, move |poll| {
                poincare::fixed_point_interruptible(&m, &ctrl, &cfg, &g, poll)
            })??;
            Ok(PyFixedPoint {
                inner: fp,
                walker: FixedPointWalker::Compass(m),
            })
        }
    }
}

/// Eigenvalues (complex, by decreasing modulus) and singular values (decreasing) of a 3×3
/// matrix.
#[pyfunction]
pub fn spectrum(py: Python<'_>, j: PyArrayLike2<'_, f64, AllowTypeChange>) -> Result<(Py<PyAny>, Py<PyAny>)> {
    let a = j.as_array();
    if a.shape() != [3, 3] {
        return Err(Error::Value(format!(
            "`j` must have shape (3, 3), not {:?}",
            a.shape()
        )));
    }
    let mut m = Matrix3::zeros();
    for ((r, c), v) in a.indexed_iter() {
        if !v.is_finite() {
            return Err(Error::State {
                field: format!("j[{r}, {c}]"),
                index: None,
            });
        }
        m[(r, c)] = *v;
    }
    let (e, s) = poincare::spectrum(&m);
    Ok((complex_array(py, &e), array1(py, s).into_any().unbind()))
}

/// Section coordinates `[theta2 - theta1, dtheta1, dtheta2]` (Eq. 36) of post-impact states:
/// shape `(3,)` or `(n, 3)`.
#[pyfunction]
pub fn section_of(py: Python<'_>, theta: ArrayIn<'_>, dtheta: ArrayIn<'_>) -> Result<Py<PyAny>> {
    let t = rows("theta", &theta, Some(&THETA))?;
    let d = rows("dtheta", &dtheta, Some(&DTHETA))?;
    let (n, batch) = crate::convert::broadcast(&[("theta", t.len(), t.batch), ("dtheta", d.len(), d.batch)])?;
    let v = (0..n)
        .map(|i| {
            let s = section_of_state(&crate::convert::state(t.at(i), d.at(i)));
            [s[0], s[1], s[2]]
        })
        .collect();
    Ok(out_rows(py, v, batch)?)
}

/// The post-impact state `(theta, dtheta)` of section points `x` (on the surface
/// `theta1 + theta2 = 2 phi`).
#[pyfunction]
pub fn state_from_section(
    py: Python<'_>,
    model: PyRef<'_, PyCompassModel>,
    x: ArrayIn<'_>,
) -> Result<(Py<PyAny>, Py<PyAny>)> {
    let r = rows("x", &x, Some(&["x[0]", "x[1]", "x[2]"]))?;
    let (mut th, mut d) = (Vec::with_capacity(r.len()), Vec::with_capacity(r.len()));
    for a in &r.rows {
        let s = state_of_section(&model.inner, &Vector3::new(a[0], a[1], a[2]));
        th.push([s.theta[0], s.theta[1]]);
        d.push([s.dtheta[0], s.dtheta[1]]);
    }
    Ok((out_rows(py, th, r.batch)?, out_rows(py, d, r.batch)?))
}

/// A sweep: the fixed point followed while one parameter varies. Arrays with one entry per value
/// (NaN where no fixed point was found; see `ok` and `errors`).
#[pyclass(name = "Sweep", module = "ecc", frozen, get_all)]
pub struct PySweep {
    /// The parameter swept.
    pub param: String,
    /// Its values.
    pub values: Py<PyAny>,
    /// Whether a fixed point was found.
    pub ok: Py<PyAny>,
    /// The fixed points, `(k, 3)`.
    pub x: Py<PyAny>,
    /// Step periods, s.
    pub period: Py<PyAny>,
    /// Step lengths, m.
    pub length: Py<PyAny>,
    /// Speeds, m/s.
    pub speed: Py<PyAny>,
    /// Energy just after impact, J.
    pub energy: Py<PyAny>,
    /// Spectral radii of `∇F`.
    pub spectral_radius: Py<PyAny>,
    /// Largest singular values of `∇F`.
    pub max_singular_value: Py<PyAny>,
    /// Multipliers, `(k, 3)` complex.
    pub eigenvalues: Py<PyAny>,
    /// Singular values, `(k, 3)`.
    pub singular_values: Py<PyAny>,
    /// Why there is no fixed point (`None` where there is one).
    pub errors: Py<PyTuple>,
}

#[pymethods]
impl PySweep {
    fn __len__(&self, py: Python<'_>) -> PyResult<usize> {
        self.values.bind(py).len()
    }
    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "<Sweep of {} over {} values>",
            self.param,
            self.values.bind(py).len().unwrap_or(0)
        )
    }
}

/// Follows the fixed point of `scenario` (a `Scenario`, a name or a TOML path) while the
/// parameter `param` (a controller gain or a model parameter, as `Scenario.with_param`) takes
/// `values`, as `ecc-sim sweep`: every value's scenario is built (and checked) first; each value
/// starts Newton from the previous value's fixed point, falling back to a fresh warm-up of
/// `warmup` steps when that fails. Runs with the GIL released.
#[pyfunction]
#[pyo3(signature = (scenario, param, values, /, *, warmup = IntArg::of(10), config = None))]
#[pyo3(text_signature = "(scenario, param, values, /, *, warmup=10, config=None)")]
pub fn sweep(
    py: Python<'_>,
    scenario: &Bound<'_, PyAny>,
    param: &str,
    values: ArrayIn<'_>,
    warmup: IntArg,
    config: Option<PyPoincareConfig>,
) -> Result<PySweep> {
    let warmup = warmup.to_u32("warmup")?;
    let vals: Vec<f64> = values.as_array().iter().copied().collect();
    if values.as_array().ndim() > 1 {
        return Err(Error::Value("`values` must be a 1-D array".into()));
    }
    if let Some(i) = vals.iter().position(|v| !v.is_finite()) {
        return Err(Error::State {
            field: "values".into(),
            index: Some(i),
        });
    }
    let config = config.map(|c| c.inner);
    // The kneed biped through the same continuation (`ecc_sim::poincare`, one for every walker).
    if let Some(case) = crate::kneed_sim::kneed_case_arg(scenario, "sweep")? {
        let cases = vals
            .iter()
            .map(|&v| crate::kneed_sim::ecc_sim_kneed::with_param(&case, param, v))
            .collect::<std::result::Result<Vec<_>, _>>()?;
        let items: Vec<_> = cases.iter().map(|c| (c.model, c.controller, c.x0)).collect();
        let cfgs: Vec<PoincareConfig> = cases
            .iter()
            .map(|c| config.unwrap_or_else(|| crate::kneed_sim::ecc_sim_kneed::poincare_config(c)))
            .collect();
        let energy =
            |m: &ecc_core::model::kneed::KneedModel, x: &ecc_core::model::kneed::KneedState| m.energy(x);
        let results = follow(py, items, cfgs, warmup, energy)?;
        return sweep_table(py, param, vals, &results);
    }
    let Some(base) = scenario_arg(scenario)? else {
        return Err(Error::Type(
            "sweep(scenario, param, values): the first argument must be a scenario".into(),
        ));
    };
    let scenarios: Vec<Scenario> = vals
        .iter()
        .map(|&v| base.with_param(param, v))
        .collect::<std::result::Result<_, _>>()?;
    let cfgs: Vec<PoincareConfig> = scenarios
        .iter()
        .map(|s| config.unwrap_or_else(|| scenario_config(s)))
        .collect();
    let items: Vec<_> = scenarios.iter().map(|s| (s.model, s.controller, s.x0)).collect();
    let energy = |m: &CompassModel, x: &ecc_core::state::CompassState| m.energy(x);
    let results = follow(py, items, cfgs, warmup, energy)?;
    sweep_table(py, param, vals, &results)
}

/// The natural continuation of a sweep, for either walker: each item's fixed point by Newton
/// from the previous item's (a fresh warm-up of `warmup` steps when that fails), with the GIL
/// released and Ctrl-C answered; `energy` gives `E+` of a post-impact state.
#[allow(clippy::type_complexity)]
fn follow<M, C>(
    py: Python<'_>,
    items: Vec<(M, C, M::State)>,
    cfgs: Vec<PoincareConfig>,
    warmup: u32,
    energy: fn(&M, &M::State) -> f64,
) -> Result<Vec<std::result::Result<(FixedPoint, f64), String>>>
where
    M: ecc_sim::walker::Walker<C> + Send,
    M::State: Send,
    C: Clone + Send,
{
    for c in &cfgs {
        check_poincare(c)?;
        check_warmup_memory(c, warmup)?;
    }
    let results = detach_polling(
        py,
        move |poll| -> Result<Vec<std::result::Result<(FixedPoint, f64), String>>> {
            let mut out = Vec::with_capacity(items.len());
            let mut prev: Option<SectionPoint> = None;
            for ((model, ctrl, x0), cfg) in items.iter().zip(&cfgs) {
                let result = poincare::continued_fixed_point_interruptible(
                    model,
                    ctrl,
                    cfg,
                    x0,
                    prev.as_ref(),
                    warmup,
                    poll,
                )?;
                if matches!(result, Err(MapError::Interrupted)) {
                    return Err(Error::Map(MapError::Interrupted));
                }
                let result = result.map(|fp| {
                    let e = energy(model, &model.state_from_section(&fp.x));
                    (fp, e)
                });
                if let Ok((fp, _)) = &result {
                    prev = Some(fp.x);
                }
                out.push(result.map_err(|e| e.to_string()));
            }
            Ok(out)
        },
    )??;
    crate::interrupt::check(py)?;
    Ok(results)
}

/// The sweep's table from its results, one row per value.
fn sweep_table(
    py: Python<'_>,
    param: &str,
    vals: Vec<f64>,
    results: &[std::result::Result<(FixedPoint, f64), String>],
) -> Result<PySweep> {
    let nan3 = [Complex::new(f64::NAN, f64::NAN); 3];
    let col = |f: &dyn Fn(&FixedPoint, f64) -> f64| -> Py<PyAny> {
        let v: Vec<f64> = results
            .iter()
            .map(|r| r.as_ref().map_or(f64::NAN, |(fp, e)| f(fp, *e)))
            .collect();
        Array1::from(v).into_pyarray(py).into_any().unbind()
    };
    let x: Vec<[f64; 3]> = results
        .iter()
        .map(|r| {
            r.as_ref()
                .map_or([f64::NAN; 3], |(fp, _)| [fp.x[0], fp.x[1], fp.x[2]])
        })
        .collect();
    let sv: Vec<[f64; 3]> = results
        .iter()
        .map(|r| r.as_ref().map_or([f64::NAN; 3], |(fp, _)| fp.singular_values))
        .collect();
    let ev: Vec<Complex<f64>> = results
        .iter()
        .flat_map(|r| r.as_ref().map_or(nan3, |(fp, _)| fp.eigenvalues))
        .collect();
    let ev = Array2::from_shape_vec((results.len(), 3), ev).map_err(|e| Error::Value(e.to_string()))?;
    let errors: Vec<Option<String>> = results.iter().map(|r| r.as_ref().err().cloned()).collect();
    let ok: Vec<bool> = results.iter().map(|r| r.is_ok()).collect();
    Ok(PySweep {
        param: param.to_string(),
        values: Array1::from(vals).into_pyarray(py).into_any().unbind(),
        ok: Array1::from(ok).into_pyarray(py).into_any().unbind(),
        x: crate::convert::array2(py, x)?.into_any().unbind(),
        period: col(&|fp, _| fp.period),
        length: col(&|fp, _| fp.length),
        speed: col(&|fp, _| fp.speed),
        energy: col(&|_, e| e),
        spectral_radius: col(&|fp, _| fp.spectral_radius()),
        max_singular_value: col(&|fp, _| fp.max_singular_value()),
        eigenvalues: ev.into_pyarray(py).into_any().unbind(),
        singular_values: crate::convert::array2(py, sv)?.into_any().unbind(),
        errors: PyTuple::new(py, errors)?.unbind(),
    })
}

/// Registers the analysis classes and functions.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyPoincareConfig>()?;
    m.add_class::<PyFixedPoint>()?;
    m.add_class::<PyMapReturn>()?;
    m.add_class::<PySweep>()?;
    m.add_function(pyo3::wrap_pyfunction!(return_map, m)?)?;
    m.add_function(pyo3::wrap_pyfunction!(jacobian, m)?)?;
    m.add_function(pyo3::wrap_pyfunction!(fixed_point, m)?)?;
    m.add_function(pyo3::wrap_pyfunction!(spectrum, m)?)?;
    m.add_function(pyo3::wrap_pyfunction!(section_of, m)?)?;
    m.add_function(pyo3::wrap_pyfunction!(state_from_section, m)?)?;
    m.add_function(pyo3::wrap_pyfunction!(sweep, m)?)?;
    Ok(())
}
