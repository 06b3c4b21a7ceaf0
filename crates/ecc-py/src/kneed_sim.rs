//! The kneed biped's simulation and Poincaré analysis (§6, Figs. 11–12): `KneedScenario`,
//! `KneedSimResult`, `KneedEvent`, `KneedStepSummary`, `KneedOutcome`, and the kneed branches of
//! `ecc.simulate` and `ecc.fixed_point` (a `KneedScenario` or a kneed scenario name, `"fig12"`).
//!
//! Every call into ecc-sim's kneed API — and every ecc-sim type this file uses — is in the one
//! module [`ecc_sim_kneed`] at the top: it turns ecc-sim's kneed results into the plain data of
//! this crate ([`ecc_sim_kneed::RunData`], …), so that the rest of the file (the Python classes)
//! depends on ecc-core and pyo3 only. Runs release the GIL and answer Ctrl-C within milliseconds
//! ([`crate::interrupt`]); a run whose records would not fit in memory is refused before it
//! starts, as for the compass ([`crate::sim::check_record_memory`]).
//!
//! Sweeps of the kneed biped are not bound here (a walker-generic continuation is being built in
//! ecc-sim).

use crate::convert::{array1, array2, float, float_or_none, freeze, rows, ArrayIn, IntArg};
use crate::errors::{exc, with_attrs, Error, Result};
use crate::kneed::{arr3, kneed_ecc_repr, PyKneedEcc, PyKneedModel, PyKneedParams, DTHETA3, THETA3};
use crate::sim::{apply_overrides, fspath, PySimConfig};
use ecc_core::model::kneed::KneedState;
use ecc_sim_kneed::{Case, EventData, MapFailure, OutcomeData, RunData, StepData};
use numpy::ndarray::{Array1, Array2};
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString, PyTuple};
use pyo3::IntoPyObjectExt;

// =============================================================================================
// THE ECC-SIM SECTION: every call into `ecc_sim` (its kneed API and the types shared with the
// compass) is in this module. Adapting to a restructured ecc-sim means changing this module only.
// =============================================================================================
pub(crate) mod ecc_sim_kneed {
    use ecc_core::error::ParamError;
    use ecc_core::kneed::KneedEcc;
    use ecc_core::model::kneed::{KneedModel, KneedState};
    use ecc_sim::kneed::{
        self, KneedEvent, KneedMapError, KneedOutcome, KneedScenario, KneedSimResult, KneedStepSummary,
        KneedTimeSeries, SequenceViolation,
    };
    use ecc_sim::record::Outcome;

    pub use ecc_sim::hybrid::SimConfig;
    pub use ecc_sim::poincare::{FixedPoint, PoincareConfig, SectionPoint, MAX_WARMUP_STEPS};
    pub use ecc_sim::scenario::ScenarioError;

    /// A kneed case: `ecc_sim::kneed::KneedScenario` in this crate's terms.
    #[derive(Debug, Clone, PartialEq)]
    pub struct Case {
        /// Name.
        pub name: String,
        /// One line on what it shows.
        pub description: String,
        /// The walker.
        pub model: KneedModel,
        /// The controller.
        pub controller: KneedEcc,
        /// Initial (post-heel-strike, knee straight and released) state.
        pub x0: KneedState,
        /// Integrator settings.
        pub sim: SimConfig,
    }

    impl From<KneedScenario> for Case {
        fn from(s: KneedScenario) -> Self {
            Self {
                name: s.name,
                description: s.description,
                model: s.model,
                controller: s.controller,
                x0: s.x0,
                sim: s.sim,
            }
        }
    }

    /// The names of the built-in kneed scenarios.
    pub fn names() -> Vec<&'static str> {
        kneed::NAMED.to_vec()
    }

    /// A built-in kneed scenario.
    pub fn named(name: &str) -> Option<Case> {
        kneed::KneedScenario::named(name).map(Case::from)
    }

    /// The time series of a run (struct of arrays).
    #[derive(Debug, Clone, Default)]
    pub struct Series {
        pub t: Vec<f64>,
        pub theta: Vec<[f64; 3]>,
        pub dtheta: Vec<[f64; 3]>,
        pub u: Vec<[f64; 2]>,
        pub energy: Vec<f64>,
        pub x_g: Vec<f64>,
        pub clearance: Vec<f64>,
        pub r_n: Vec<f64>,
        pub r_t: Vec<f64>,
        pub phase: Vec<u8>,
        pub status: Vec<u8>,
        pub step: Vec<u32>,
        pub stance_foot: Vec<[f64; 2]>,
    }

    /// One transition of Fig. 11.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct EventData {
        pub t: f64,
        pub kind: &'static str,
        pub number: u8,
        pub step: u32,
        pub phase_before: u8,
        pub phase_after: u8,
        pub pre: KneedState,
        pub post: KneedState,
        pub energy_change: f64,
        pub knee_impulse: f64,
        pub impulse: [f64; 2],
    }

    /// One walking step.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct StepData {
        pub index: u32,
        pub t_start: f64,
        pub period: f64,
        pub length: f64,
        pub speed: f64,
        pub energy_input: f64,
        pub actuator_work: f64,
        pub cost_of_transport: f64,
        pub max_abs_u1: f64,
        pub max_abs_u2: f64,
        pub t_transitions: [f64; 3],
        pub lock_knee_angle: f64,
        pub energy_change: [f64; 4],
        pub min_swing_clearance: f64,
        pub post_impact: KneedState,
    }

    /// Why a run ended.
    #[derive(Debug, Clone, PartialEq)]
    pub struct OutcomeData {
        /// `walking`, `fell`, `error`, `out_of_sequence`.
        pub kind: &'static str,
        pub steps: Option<u32>,
        pub t: Option<f64>,
        pub reason: Option<&'static str>,
        /// The Fig. 11 phase an out-of-sequence run was in.
        pub phase: Option<u8>,
        pub description: String,
    }

    /// Everything a run produced.
    #[derive(Debug, Clone)]
    pub struct RunData {
        pub series: Series,
        pub events: Vec<EventData>,
        pub steps: Vec<StepData>,
        pub outcome: OutcomeData,
        pub t_final: f64,
        pub x_final: KneedState,
        pub phase_final: u8,
        pub rk4_steps: u64,
    }

    fn violation_name(v: SequenceViolation) -> &'static str {
        match v {
            SequenceViolation::KneeDoesNotFlex => "knee_does_not_flex",
            SequenceViolation::KneeStrikeBeforeLock => "knee_strike_before_lock",
            SequenceViolation::HeelStrikeOutOfPhase => "heel_strike_out_of_phase",
            SequenceViolation::KneeOutOfRange => "knee_out_of_range",
            SequenceViolation::StepTimeout => "step_timeout",
        }
    }

    fn outcome(o: &KneedOutcome) -> OutcomeData {
        let description = o.to_string();
        match *o {
            KneedOutcome::Walking { steps } => OutcomeData {
                kind: "walking",
                steps: Some(steps),
                t: None,
                reason: None,
                phase: None,
                description,
            },
            // The compass's reason names (`crate::sim::outcome_reason`), shared on purpose.
            KneedOutcome::Fell { t, reason } => OutcomeData {
                kind: "fell",
                steps: None,
                t: Some(t),
                reason: crate::sim::outcome_reason(&Outcome::Fell { t, reason }),
                phase: None,
                description,
            },
            KneedOutcome::Error { t, reason } => OutcomeData {
                kind: "error",
                steps: None,
                t: Some(t),
                reason: crate::sim::outcome_reason(&Outcome::Error { t, reason }),
                phase: None,
                description,
            },
            KneedOutcome::OutOfSequence { t, phase, violation } => OutcomeData {
                kind: "out_of_sequence",
                steps: None,
                t: Some(t),
                reason: Some(violation_name(violation)),
                phase: Some(phase.number()),
                description,
            },
        }
    }

    fn event(e: &KneedEvent) -> EventData {
        EventData {
            t: e.t,
            kind: e.transition.name(),
            number: e.transition.number(),
            step: e.step,
            phase_before: e.phase_before.number(),
            phase_after: e.phase_after.number(),
            pre: e.pre,
            post: e.post,
            energy_change: e.energy_change,
            knee_impulse: e.knee_impulse,
            impulse: e.impulse,
        }
    }

    fn step(s: &KneedStepSummary) -> StepData {
        StepData {
            index: s.index,
            t_start: s.t_start,
            period: s.period,
            length: s.length,
            speed: s.speed,
            energy_input: s.energy_input,
            actuator_work: s.actuator_work,
            cost_of_transport: s.cost_of_transport,
            max_abs_u1: s.max_abs_u1,
            max_abs_u2: s.max_abs_u2,
            t_transitions: s.detail.t_transitions,
            lock_knee_angle: s.detail.lock_knee_angle,
            energy_change: s.detail.energy_change,
            min_swing_clearance: s.detail.min_swing_clearance,
            post_impact: s.post_impact,
        }
    }

    fn run_data(r: KneedSimResult) -> RunData {
        let KneedSimResult {
            series,
            events,
            steps,
            outcome: o,
            t_final,
            x_final,
            mode_final: phase_final,
            rk4_steps,
        } = r;
        let KneedTimeSeries {
            t,
            theta,
            dtheta,
            u,
            energy,
            x_g,
            clearance,
            r_n,
            r_t,
            phase,
            status,
            step: step_col,
            stance_foot,
        } = series;
        RunData {
            series: Series {
                t,
                theta,
                dtheta,
                u,
                energy,
                x_g,
                clearance,
                r_n,
                r_t,
                phase,
                status,
                step: step_col,
                stance_foot,
            },
            events: events.iter().map(event).collect(),
            steps: steps.iter().map(step).collect(),
            outcome: outcome(&o),
            t_final,
            x_final,
            phase_final: phase_final.number(),
            rk4_steps,
        }
    }

    /// The bytes a run of `cfg` reserves for its records before it starts (as
    /// `ecc_sim::kneed::KneedRecorder::for_config` sizes them).
    pub fn record_bytes(cfg: &SimConfig) -> f64 {
        let grid = (cfg.duration / cfg.h).ceil();
        let events = (cfg.duration / 0.075).ceil() + 16.0;
        let samples = if cfg.record_every == 0 {
            0.0
        } else {
            (grid / f64::from(cfg.record_every)).floor() + 2.0 + 2.0 * events
        };
        // One sample: 16 f64 (the triples and pairs counted entry by entry), phase, status, step.
        let per_sample = (16 * 8 + 6) as f64;
        let per_event = std::mem::size_of::<KneedEvent>() as f64;
        let per_step = std::mem::size_of::<KneedStepSummary>() as f64;
        samples * per_sample + events * per_event + (events / 4.0 + 1.0) * per_step
    }

    /// Simulates `case` from `x0`, asking `poll` at bounded intervals of work; `Ok(None)` when it
    /// said stop.
    ///
    /// # Errors
    /// [`ParamError`] for an invalid configuration or initial state.
    pub fn simulate(case: &Case, poll: &mut dyn FnMut() -> bool) -> Result<Option<RunData>, ParamError> {
        let r = kneed::simulate_interruptible(&case.model, &case.sim, case.controller, &case.x0, poll)?;
        Ok(r.map(run_data))
    }

    fn scenario(case: &Case) -> KneedScenario {
        KneedScenario {
            name: case.name.clone(),
            description: case.description.clone(),
            model: case.model,
            controller: case.controller,
            x0: case.x0,
            sim: case.sim,
        }
    }

    /// The Poincaré settings of a kneed scenario (as `ecc-sim fixed-point`).
    pub fn poincare_config(case: &Case) -> PoincareConfig {
        kneed::poincare_config(&scenario(case))
    }

    /// The case with one model parameter or controller gain changed by name, as ecc-sim's
    /// `KneedScenario::with_param` (the parameter and gain tables) does it for scenario files and
    /// `ecc-sim sweep`.
    ///
    /// # Errors
    /// [`ScenarioError`] naming the parameter.
    pub fn with_param(case: &Case, name: &str, value: f64) -> Result<Case, ScenarioError> {
        let s = scenario(case).with_param(name, value)?;
        Ok(Case {
            name: s.name,
            description: s.description,
            model: s.model,
            controller: s.controller,
            x0: s.x0,
            sim: s.sim,
        })
    }

    /// The post-heel-strike state of a section point (knee straight and released).
    pub fn state_from_section(model: &KneedModel, x: &SectionPoint) -> KneedState {
        kneed::state_from_section(model, x)
    }

    /// Newton's first guess as `ecc-sim fixed-point` makes it ([`kneed::warmup_interruptible`],
    /// the compass's warm-up): walk `n` steps from the case's initial state with the settings
    /// `sim` (no recording) and take the last step's post-impact section point, or `x0`'s when no
    /// step completes or the walk cannot start. `None` when `poll` said stop.
    pub fn warmup_guess(
        case: &Case,
        sim: &SimConfig,
        n: u32,
        poll: &mut dyn FnMut() -> bool,
    ) -> Option<SectionPoint> {
        match kneed::warmup_interruptible(&case.model, case.controller, sim, &case.x0, n, poll) {
            Ok(Some(w)) => Some(w.guess),
            Ok(None) => None,
            Err(_) => Some(kneed::section_of(&case.x0)),
        }
    }

    /// Why the kneed fixed point was not found.
    #[derive(Debug, Clone, PartialEq)]
    pub enum MapFailure {
        /// The walker fell, left the sequence or stopped before the next heel strike.
        NoReturn(OutcomeData, String),
        /// No heel strike within the time limit.
        Timeout(String),
        /// Newton did not converge.
        NoConvergence(f64, String),
        /// Bad settings.
        Param(ParamError),
        /// The poll said stop.
        Interrupted,
    }

    /// The fixed point of the kneed return map by damped Newton from `guess`, asking `poll` inside
    /// every return map.
    ///
    /// # Errors
    /// [`MapFailure`].
    pub fn fixed_point(
        case: &Case,
        cfg: &PoincareConfig,
        guess: &SectionPoint,
        poll: &mut dyn FnMut() -> bool,
    ) -> Result<FixedPoint, MapFailure> {
        kneed::fixed_point_interruptible(&case.model, &case.controller, cfg, guess, poll).map_err(|e| {
            let message = e.to_string();
            match e {
                KneedMapError::NoReturn(o) => MapFailure::NoReturn(outcome(&o), message),
                KneedMapError::Timeout => MapFailure::Timeout(message),
                KneedMapError::NoConvergence { residual } => MapFailure::NoConvergence(residual, message),
                KneedMapError::Param(p) => MapFailure::Param(p),
                KneedMapError::Interrupted => MapFailure::Interrupted,
            }
        })
    }

    #[cfg(test)]
    #[allow(clippy::unwrap_used)]
    mod tests {
        use super::*;
        use std::mem::size_of;

        /// The memory guard's estimate is what `KneedRecorder` reserves (if ecc-sim changes its
        /// reservation, this fails instead of the guard silently letting a run abort).
        #[test]
        fn record_bytes_is_what_the_recorder_reserves() {
            for (duration, h, record_every) in
                [(10.0, 1e-3, 1), (1e4, 1e-3, 7), (3.0, 1e-4, 0), (0.5, 3e-3, 2)]
            {
                let cfg = SimConfig {
                    duration,
                    h,
                    record_every,
                    ..SimConfig::default()
                };
                let r = kneed::KneedRecorder::for_config(&cfg);
                let s = &r.series;
                let f = |cap: usize, size: usize| (cap * size) as f64;
                let reserved = f(s.t.capacity(), 8)
                    + f(s.theta.capacity(), 24)
                    + f(s.dtheta.capacity(), 24)
                    + f(s.u.capacity(), 16)
                    + f(s.energy.capacity(), 8)
                    + f(s.x_g.capacity(), 8)
                    + f(s.clearance.capacity(), 8)
                    + f(s.r_n.capacity(), 8)
                    + f(s.r_t.capacity(), 8)
                    + f(s.phase.capacity(), 1)
                    + f(s.status.capacity(), 1)
                    + f(s.step.capacity(), 4)
                    + f(s.stance_foot.capacity(), 16)
                    + f(r.events.capacity(), size_of::<KneedEvent>())
                    + f(r.steps.capacity(), size_of::<KneedStepSummary>());
                let est = record_bytes(&cfg);
                assert!(est >= reserved, "{duration} s: {est} < {reserved}");
                assert!(
                    est <= reserved + 2.0 * size_of::<KneedStepSummary>() as f64,
                    "{duration} s: {est} vs {reserved}"
                );
            }
        }

        #[test]
        fn fig12_is_ecc_sims() {
            let c = named("fig12").unwrap();
            let k = kneed::fig12();
            assert_eq!(
                (c.model, c.controller, c.x0, c.sim),
                (k.model, k.controller, k.x0, k.sim)
            );
            assert_eq!(poincare_config(&c), kneed::poincare_config(&k));
            assert_eq!(names(), ["fig12"]);
            assert!(named("fig7").is_none());
        }
    }
}
// =============================================================================================
// End of the ecc-sim section.
// =============================================================================================

use ecc_sim_kneed::{FixedPoint, PoincareConfig, ScenarioError, SectionPoint, SimConfig};

// ---------------------------------------------------------------------------------------------
// KneedScenario

/// A complete, validated kneed-walker case: model, `KneedEcc` controller, initial
/// (post-heel-strike, knee straight and released) state and integrator settings.
/// `KneedScenario.named("fig12")` is the paper's Fig. 12 case (Table 2, `lambda_ = 5.0` J/s,
/// `mu = 4.0`, the active knee lock of Fig. 11). `ecc.simulate` and `ecc.fixed_point` take one,
/// or its name.
#[pyclass(name = "KneedScenario", module = "ecc", frozen)]
#[derive(Debug, Clone)]
pub struct PyKneedScenario {
    inner: Case,
}

fn one_row(what: &str, a: &ArrayIn<'_>, names: &[&str; 3]) -> Result<[f64; 3]> {
    let r = rows(what, a, Some(names))?;
    if r.batch {
        return Err(Error::Value(format!(
            "the initial state is one state: `{what}` of shape (3,)"
        )));
    }
    Ok(r.at(0))
}

#[pymethods]
impl PyKneedScenario {
    #[new]
    #[pyo3(signature = (model, controller, theta0, dtheta0, config = None, *, name = "scenario", description = ""))]
    fn new(
        model: PyKneedModel,
        controller: PyKneedEcc,
        theta0: ArrayIn<'_>,
        dtheta0: ArrayIn<'_>,
        config: Option<PySimConfig>,
        name: &str,
        description: &str,
    ) -> Result<Self> {
        let x0 = KneedState::new(
            one_row("theta0", &theta0, &THETA3)?,
            one_row("dtheta0", &dtheta0, &DTHETA3)?,
        );
        Ok(Self {
            inner: Case {
                name: name.into(),
                description: description.into(),
                model: model.inner,
                controller: controller.inner,
                x0,
                sim: config.map(|c| c.inner).unwrap_or_default(),
            },
        })
    }

    /// The names of the built-in kneed scenarios: `fig12`.
    #[staticmethod]
    fn names() -> Vec<&'static str> {
        ecc_sim_kneed::names()
    }

    /// A built-in kneed scenario (`KneedScenario.names()`); `ScenarioError` for another name.
    #[staticmethod]
    fn named(name: &str) -> Result<Self> {
        ecc_sim_kneed::named(name)
            .map(|c| Self { inner: c })
            .ok_or_else(|| Error::Scenario(ScenarioError::Unknown(name.into())))
    }

    /// The same scenario with one controller gain (`lambda`, `mu`) or model parameter (`m_h`,
    /// `m2`, `m3`, `a2`, `b2`, `a3`, `b3`, `g`, `phi`) changed, validated (`ParamError`).
    fn with_param(&self, name: &str, #[pyo3(from_py_with = float)] value: f64) -> Result<Self> {
        Ok(Self {
            inner: ecc_sim_kneed::with_param(&self.inner, name, value)?,
        })
    }

    /// A copy with the given parts replaced.
    #[pyo3(signature = (*, model = None, controller = None, theta0 = None, dtheta0 = None, config = None, name = None, description = None))]
    #[allow(clippy::too_many_arguments)]
    fn replace(
        &self,
        model: Option<PyKneedModel>,
        controller: Option<PyKneedEcc>,
        theta0: Option<ArrayIn<'_>>,
        dtheta0: Option<ArrayIn<'_>>,
        config: Option<PySimConfig>,
        name: Option<&str>,
        description: Option<&str>,
    ) -> Result<Self> {
        let mut c = self.inner.clone();
        if let Some(m) = model {
            c.model = m.inner;
        }
        if let Some(k) = controller {
            c.controller = k.inner;
        }
        if let Some(t) = theta0 {
            let a = one_row("theta0", &t, &THETA3)?;
            c.x0.theta = nalgebra::Vector3::new(a[0], a[1], a[2]);
        }
        if let Some(d) = dtheta0 {
            let a = one_row("dtheta0", &d, &DTHETA3)?;
            c.x0.dtheta = nalgebra::Vector3::new(a[0], a[1], a[2]);
        }
        if let Some(s) = config {
            c.sim = s.inner;
        }
        if let Some(n) = name {
            c.name = n.into();
        }
        if let Some(d) = description {
            c.description = d.into();
        }
        Ok(Self { inner: c })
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
    ) -> Result<PyKneedSimResult> {
        simulate_case(
            py,
            self.inner.clone(),
            config,
            duration,
            h,
            max_steps,
            record_every,
        )
    }

    /// Name.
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
    fn model(&self) -> PyKneedModel {
        PyKneedModel {
            inner: self.inner.model,
        }
    }
    /// The walker's parameters.
    #[getter]
    fn params(&self) -> PyKneedParams {
        PyKneedParams {
            inner: *self.inner.model.params(),
        }
    }
    /// The controller.
    #[getter]
    fn controller(&self) -> PyKneedEcc {
        PyKneedEcc {
            inner: self.inner.controller,
        }
    }
    /// Initial angles `[theta1, theta2, theta3]`, rad.
    #[getter]
    fn theta0<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(py, arr3(&self.inner.x0.theta))
    }
    /// Initial rates, rad/s.
    #[getter]
    fn dtheta0<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(py, arr3(&self.inner.x0.dtheta))
    }
    /// Integrator settings.
    #[getter]
    fn config(&self) -> PySimConfig {
        PySimConfig {
            inner: self.inner.sim,
        }
    }

    fn __repr__(&self) -> String {
        let x = &self.inner.x0;
        format!(
            "KneedScenario(name={:?}, controller={}, theta0=[{:?}, {:?}, {:?}], dtheta0=[{:?}, {:?}, {:?}])",
            self.inner.name,
            kneed_ecc_repr(&self.inner.controller),
            x.theta[0],
            x.theta[1],
            x.theta[2],
            x.dtheta[0],
            x.dtheta[1],
            x.dtheta[2]
        )
    }
}

/// The kneed case named by the first argument of `simulate` / `fixed_point`: a `KneedScenario`,
/// or a `str` / path-like equal to a kneed scenario name (`"fig12"`, as `ecc-sim` resolves its
/// scenario argument). `None` for anything else (the compass path decides). A `KneedModel` is a
/// `TypeError` (the model-controller-state form is the compass's).
pub fn kneed_case_arg(obj: &Bound<'_, PyAny>, call: &str) -> Result<Option<Case>> {
    if let Ok(s) = obj.cast::<PyKneedScenario>() {
        return Ok(Some(s.get().inner.clone()));
    }
    if obj.cast::<PyKneedModel>().is_ok() {
        return Err(Error::Type(format!(
            "{call}(model, controller, ...) is the compass's form: for the kneed biped pass a \
             KneedScenario(model, controller, theta0, dtheta0) or the name \"fig12\""
        )));
    }
    let is_path = obj.cast::<PyString>().is_ok() || obj.hasattr("__fspath__")?;
    if !is_path {
        return Ok(None);
    }
    // An fspath failure is the compass path's to report, with its own message.
    let Ok(s) = fspath(obj) else {
        return Ok(None);
    };
    Ok(ecc_sim_kneed::named(&s))
}

// ---------------------------------------------------------------------------------------------
// Simulation

/// Refuses a run whose records would not fit (the records are reserved up front from the
/// duration; a failed allocation would abort the interpreter instead of raising).
fn check_record_memory(cfg: &SimConfig) -> Result<()> {
    let bytes = ecc_sim_kneed::record_bytes(cfg);
    let max = crate::sim::MAX_RECORD_BYTES;
    if bytes > max {
        return Err(Error::Py(pyo3::exceptions::PyMemoryError::new_err(format!(
            "a run of {} s with h = {} s and record_every = {} would reserve {:.1} GiB for its records \
             (at most {:.0} GiB): record fewer samples (record_every) or simulate in shorter pieces",
            cfg.duration,
            cfg.h,
            cfg.record_every,
            bytes / 1024f64.powi(3),
            max / 1024f64.powi(3)
        ))));
    }
    Ok(())
}

/// `simulate` for a kneed case: the overrides, the checks, the run with the GIL released.
pub fn simulate_case(
    py: Python<'_>,
    mut case: Case,
    config: Option<PySimConfig>,
    duration: Option<f64>,
    h: Option<f64>,
    max_steps: Option<IntArg>,
    record_every: Option<IntArg>,
) -> Result<PyKneedSimResult> {
    apply_overrides(&mut case.sim, config, duration, h, max_steps, record_every)?;
    case.x0.check_finite()?;
    check_record_memory(&case.sim)?;
    let c = case.clone();
    let r = crate::interrupt::detach_polling(py, move |poll| ecc_sim_kneed::simulate(&c, poll))??;
    // `None` only when the poll said stop, and then `detach_polling` returned its exception.
    let r = r.ok_or_else(|| Error::Py(pyo3::exceptions::PyKeyboardInterrupt::new_err("interrupted")))?;
    crate::interrupt::check(py)?;
    PyKneedSimResult::build(py, r, case)
}

// ---------------------------------------------------------------------------------------------
// Results

/// Why a kneed run ended: `kind` is `"walking"` (reached the duration or the step limit),
/// `"fell"`, `"error"` (the run could not continue) or `"out_of_sequence"` (the walk left
/// Fig. 11's phase sequence; `phase` is the phase it was in). `reason`: the compass's fall and
/// error reasons (`"hip_too_low"`, `"backward"`, `"stance_foot_lift_off"`, `"slip"`,
/// `"no_lift_off_at_impact"`, `"too_many_events"`, `"non_finite_state"`) or the sequence
/// violation (`"knee_does_not_flex"`, `"knee_strike_before_lock"`, `"heel_strike_out_of_phase"`,
/// `"knee_out_of_range"`, `"step_timeout"`); `None` when walking.
#[pyclass(name = "KneedOutcome", module = "ecc", frozen, eq)]
#[derive(Debug, Clone, PartialEq)]
pub struct PyKneedOutcome {
    inner: OutcomeData,
}

#[pymethods]
impl PyKneedOutcome {
    /// `"walking"`, `"fell"`, `"error"` or `"out_of_sequence"`.
    #[getter]
    fn kind(&self) -> &'static str {
        self.inner.kind
    }
    /// Whether the walker was still walking at the end.
    #[getter]
    fn is_walking(&self) -> bool {
        self.inner.kind == "walking"
    }
    /// Heel strikes, for `"walking"` (else `None`).
    #[getter]
    fn steps(&self) -> Option<u32> {
        self.inner.steps
    }
    /// Time of the fall, error or violation, s (`None` when walking).
    #[getter]
    fn t(&self) -> Option<f64> {
        self.inner.t
    }
    /// Machine-readable reason, `None` when walking.
    #[getter]
    fn reason(&self) -> Option<&'static str> {
        self.inner.reason
    }
    /// The Fig. 11 phase (2, 4, 6, 8) an out-of-sequence run was in, else `None`.
    #[getter]
    fn phase(&self) -> Option<u8> {
        self.inner.phase
    }
    /// The outcome in words.
    #[getter]
    fn description(&self) -> &str {
        &self.inner.description
    }
    fn __str__(&self) -> &str {
        &self.inner.description
    }
    fn __repr__(&self) -> String {
        format!("<KneedOutcome {}>", self.inner.description)
    }
}

/// One transition of Fig. 11, located inside its integration step: `kind` is
/// `"knee_lock_on"` (3, at `dtheta2 = dtheta3`, lossless), `"knee_lock_off"` (5, at `X_g = 0`),
/// `"knee_strike"` (7, at `theta2 = theta3`, the loss of Eq. 43) or `"heel_strike"` (9);
/// `number` is its number in Fig. 11.
#[pyclass(name = "KneedEvent", module = "ecc", frozen)]
#[derive(Debug, Clone, Copy)]
pub struct PyKneedEvent {
    inner: EventData,
}

#[pymethods]
impl PyKneedEvent {
    /// Event time, s.
    #[getter]
    fn t(&self) -> f64 {
        self.inner.t
    }
    /// `"knee_lock_on"`, `"knee_lock_off"`, `"knee_strike"` or `"heel_strike"`.
    #[getter]
    fn kind(&self) -> &'static str {
        self.inner.kind
    }
    /// The transition's number in Fig. 11 (3, 5, 7, 9).
    #[getter]
    fn number(&self) -> u8 {
        self.inner.number
    }
    /// Heel strikes before this event (a heel strike counts itself).
    #[getter]
    fn step(&self) -> u32 {
        self.inner.step
    }
    /// The phase before (Fig. 11: 2, 4, 6, 8).
    #[getter]
    fn phase_before(&self) -> u8 {
        self.inner.phase_before
    }
    /// The phase after.
    #[getter]
    fn phase_after(&self) -> u8 {
        self.inner.phase_after
    }
    /// 3-link angles just before (embedded when the knee was locked), rad.
    #[getter]
    fn pre_theta<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(py, arr3(&self.inner.pre.theta))
    }
    /// Rates just before, rad/s.
    #[getter]
    fn pre_dtheta<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(py, arr3(&self.inner.pre.dtheta))
    }
    /// Angles just after (relabelled, new swing knee released, after a heel strike), rad.
    #[getter]
    fn post_theta<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(py, arr3(&self.inner.post.theta))
    }
    /// Rates just after, rad/s.
    #[getter]
    fn post_dtheta<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(py, arr3(&self.inner.post.dtheta))
    }
    /// Mechanical-energy change `E⁺ - E⁻`, J: ~0 at lock-on and lock-off, Eq. 43 at the knee
    /// strike, the kinetic-energy loss at the heel strike.
    #[getter]
    fn energy_change(&self) -> f64 {
        self.inner.energy_change
    }
    /// Knee impulse `lambda_I` of Eq. 41 at lock-on and knee strike, N·m·s (0 otherwise).
    #[getter]
    fn knee_impulse(&self) -> f64 {
        self.inner.knee_impulse
    }
    /// Ground impulse at the new stance foot at a heel strike `[x, y]`, N·s (0 otherwise).
    #[getter]
    fn impulse<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(py, self.inner.impulse)
    }
    fn __repr__(&self) -> String {
        format!(
            "<KneedEvent {} ({}) at t={:?} (step {})>",
            self.inner.kind, self.inner.number, self.inner.t, self.inner.step
        )
    }
}

/// Summary of one walking step of the kneed biped, from one heel strike (or the start) to the
/// next.
#[pyclass(name = "KneedStepSummary", module = "ecc", frozen)]
#[derive(Debug, Clone, Copy)]
pub struct PyKneedStepSummary {
    inner: StepData,
}

#[pymethods]
impl PyKneedStepSummary {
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
    /// Distance between the feet at the heel strike, m.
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
    /// Time of the knee lock-on (transition 3), s (NaN if it did not happen).
    #[getter]
    fn t_lock_on(&self) -> f64 {
        self.inner.t_transitions[0]
    }
    /// Time of the knee lock-off (transition 5), s.
    #[getter]
    fn t_lock_off(&self) -> f64 {
        self.inner.t_transitions[1]
    }
    /// Time of the knee strike (transition 7), s.
    #[getter]
    fn t_knee_strike(&self) -> f64 {
        self.inner.t_transitions[2]
    }
    /// Knee angle `theta3 - theta2` at lock-on, rad.
    #[getter]
    fn lock_knee_angle(&self) -> f64 {
        self.inner.lock_knee_angle
    }
    /// Energy changes of the four transitions in the cycle's order (lock-on, lock-off, knee
    /// strike, heel strike), J, shape `(4,)`.
    #[getter]
    fn energy_change<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(py, self.inner.energy_change)
    }
    /// Lowest swing-foot clearance in the virtual compass phase and 3-link phase II, m.
    #[getter]
    fn min_swing_clearance(&self) -> f64 {
        self.inner.min_swing_clearance
    }
    /// Angles just after the step's heel strike (relabelled), rad.
    #[getter]
    fn post_theta<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(py, arr3(&self.inner.post_impact.theta))
    }
    /// Rates just after the step's heel strike, rad/s.
    #[getter]
    fn post_dtheta<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(py, arr3(&self.inner.post_impact.dtheta))
    }
    fn __repr__(&self) -> String {
        let s = &self.inner;
        format!(
            "<KneedStepSummary {}: period={:.4} s, length={:.4} m, speed={:.4} m/s>",
            s.index, s.period, s.length, s.speed
        )
    }
}

/// Everything a kneed run produced. The time series are read-only numpy arrays, one entry per
/// recorded sample (every transition adds two samples at the same `t`, just before and just
/// after): `t` (s), `theta`, `dtheta` (`(n, 3)`: stance leg, swing thigh, swing shank; embedded
/// when the knee is locked), `u` (`(n, 2)`, N·m), `E` (J), `X_g` (m, the CoM from the stance
/// foot), `clearance` (m, the swing foot above the surface), `R_n`, `R_t` (N), `phase` (Fig. 11:
/// 2, 4, 6, 8; `uint8`), `status` (controller status bits, `uint8`), `step` (heel strikes before
/// the sample, `uint32`), `stance_foot` (`(n, 2)`, m). Then the transitions, the per-step
/// summaries and the outcome.
#[pyclass(name = "KneedSimResult", module = "ecc", frozen)]
pub struct PyKneedSimResult {
    /// Time, s.
    #[pyo3(get)]
    t: Py<PyAny>,
    /// `[theta1, theta2, theta3]`, rad.
    #[pyo3(get)]
    theta: Py<PyAny>,
    /// `[dtheta1, dtheta2, dtheta3]`, rad/s.
    #[pyo3(get)]
    dtheta: Py<PyAny>,
    /// `[u1, u2]`, N·m.
    #[pyo3(get)]
    u: Py<PyAny>,
    /// Total energy `E`, J.
    #[pyo3(get, name = "E")]
    energy: Py<PyAny>,
    /// The CoM's horizontal position from the stance foot `X_g`, m.
    #[pyo3(get, name = "X_g")]
    x_g: Py<PyAny>,
    /// Swing-foot height above the surface, m.
    #[pyo3(get)]
    clearance: Py<PyAny>,
    /// Normal ground reaction `R_n`, N.
    #[pyo3(get, name = "R_n")]
    r_n: Py<PyAny>,
    /// Tangential ground reaction `R_t`, N.
    #[pyo3(get, name = "R_t")]
    r_t: Py<PyAny>,
    /// The Fig. 11 phase of the sample (2, 4, 6, 8).
    #[pyo3(get)]
    phase: Py<PyAny>,
    /// Controller status bits.
    #[pyo3(get)]
    status: Py<PyAny>,
    /// Heel strikes before the sample.
    #[pyo3(get)]
    step: Py<PyAny>,
    /// World position of the stance foot `(x, y)`, m.
    #[pyo3(get)]
    stance_foot: Py<PyAny>,
    /// The transitions, in order (a tuple of `KneedEvent`).
    #[pyo3(get)]
    events: Py<PyTuple>,
    /// The completed steps (a tuple of `KneedStepSummary`).
    #[pyo3(get)]
    steps: Py<PyTuple>,
    /// Why the run ended.
    #[pyo3(get)]
    outcome: Py<PyKneedOutcome>,
    /// Final time, s.
    #[pyo3(get)]
    t_final: f64,
    /// Final phase (Fig. 11).
    #[pyo3(get)]
    phase_final: u8,
    /// Integration steps taken (grid steps plus event steps).
    #[pyo3(get)]
    rk4_steps: u64,
    x_final: KneedState,
    step_data: Vec<StepData>,
    description: String,
    case: Case,
}

impl PyKneedSimResult {
    fn build(py: Python<'_>, r: RunData, case: Case) -> Result<Self> {
        let RunData {
            series: s,
            events,
            steps,
            outcome,
            t_final,
            x_final,
            phase_final,
            rk4_steps,
        } = r;
        let f1 = |v: Vec<f64>| freeze(Array1::from(v).into_pyarray(py)).map(|b| b.unbind());
        let f2 = |v: Vec<[f64; 2]>| array2(py, v).and_then(freeze).map(|b| b.unbind());
        let f3 = |v: Vec<[f64; 3]>| array2(py, v).and_then(freeze).map(|b| b.unbind());
        let ev: Vec<Py<PyKneedEvent>> = events
            .iter()
            .map(|e| Py::new(py, PyKneedEvent { inner: *e }))
            .collect::<PyResult<_>>()?;
        let st: Vec<Py<PyKneedStepSummary>> = steps
            .iter()
            .map(|s| Py::new(py, PyKneedStepSummary { inner: *s }))
            .collect::<PyResult<_>>()?;
        let description = outcome.description.clone();
        Ok(Self {
            t: f1(s.t)?,
            theta: f3(s.theta)?,
            dtheta: f3(s.dtheta)?,
            u: f2(s.u)?,
            energy: f1(s.energy)?,
            x_g: f1(s.x_g)?,
            clearance: f1(s.clearance)?,
            r_n: f1(s.r_n)?,
            r_t: f1(s.r_t)?,
            phase: freeze(Array1::from(s.phase).into_pyarray(py))?.unbind(),
            status: freeze(Array1::from(s.status).into_pyarray(py))?.unbind(),
            step: freeze(Array1::from(s.step).into_pyarray(py))?.unbind(),
            stance_foot: f2(s.stance_foot)?,
            events: PyTuple::new(py, ev)?.unbind(),
            steps: PyTuple::new(py, st)?.unbind(),
            outcome: Py::new(py, PyKneedOutcome { inner: outcome })?,
            t_final,
            phase_final,
            rk4_steps,
            x_final,
            step_data: steps,
            description,
            case,
        })
    }
}

#[pymethods]
impl PyKneedSimResult {
    /// Number of recorded samples.
    fn __len__(&self, py: Python<'_>) -> PyResult<usize> {
        self.t.bind(py).len()
    }
    /// Final angles, rad.
    #[getter]
    fn theta_final<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(py, arr3(&self.x_final.theta))
    }
    /// Final rates, rad/s.
    #[getter]
    fn dtheta_final<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<f64>> {
        array1(py, arr3(&self.x_final.dtheta))
    }
    /// The scenario that was run (integrator overrides applied).
    #[getter]
    fn scenario(&self) -> PyKneedScenario {
        PyKneedScenario {
            inner: self.case.clone(),
        }
    }

    /// The step summaries as arrays (one entry per completed step): `index`, `t_start`, `t_end`,
    /// `period`, `length`, `speed`, `energy_input`, `actuator_work`, `cost_of_transport`,
    /// `max_abs_u1`, `max_abs_u2`, `t_lock_on`, `t_lock_off`, `t_knee_strike`,
    /// `lock_knee_angle`, `min_swing_clearance`, `energy_change` (`(k, 4)`), `post_theta`,
    /// `post_dtheta` (`(k, 3)`) and `E_post`, the energy just after each heel strike (J).
    fn step_table<'py>(&self, py: Python<'py>) -> Result<Bound<'py, PyDict>> {
        let s = &self.step_data;
        let d = PyDict::new(py);
        let col =
            |f: fn(&StepData) -> f64| Array1::from(s.iter().map(f).collect::<Vec<_>>()).into_pyarray(py);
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
        d.set_item("t_lock_on", col(|x| x.t_transitions[0]))?;
        d.set_item("t_lock_off", col(|x| x.t_transitions[1]))?;
        d.set_item("t_knee_strike", col(|x| x.t_transitions[2]))?;
        d.set_item("lock_knee_angle", col(|x| x.lock_knee_angle))?;
        d.set_item("min_swing_clearance", col(|x| x.min_swing_clearance))?;
        let de: Vec<f64> = s.iter().flat_map(|x| x.energy_change).collect();
        let de = Array2::from_shape_vec((s.len(), 4), de).map_err(|e| Error::Value(e.to_string()))?;
        d.set_item("energy_change", de.into_pyarray(py))?;
        d.set_item(
            "post_theta",
            array2(py, s.iter().map(|x| arr3(&x.post_impact.theta)).collect())?,
        )?;
        d.set_item(
            "post_dtheta",
            array2(py, s.iter().map(|x| arr3(&x.post_impact.dtheta)).collect())?,
        )?;
        let model = self.case.model;
        let e: Vec<f64> = s.iter().map(|x| model.energy(&x.post_impact)).collect();
        d.set_item("E_post", Array1::from(e).into_pyarray(py))?;
        Ok(d)
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        let n = self.t.bind(py).len().unwrap_or(0);
        format!(
            "<KneedSimResult {}: {} samples, {} steps, t_final={:.4} s>",
            self.description,
            n,
            self.step_data.len(),
            self.t_final
        )
    }
}

// ---------------------------------------------------------------------------------------------
// Poincaré analysis

/// The Python exception of a failed kneed fixed point (`PoincareError` with `kind`, `residual`
/// and `outcome` — a `KneedOutcome` — as for the compass; `KeyboardInterrupt`; `ParamError`).
fn map_failure<'py>(py: Python<'py>, f: MapFailure) -> Error {
    let obj = |v: PyResult<Bound<'py, PyAny>>| -> Bound<'py, PyAny> {
        v.unwrap_or_else(|_| py.None().into_bound(py))
    };
    let (kind, residual, outcome, message) = match f {
        MapFailure::Param(p) => return Error::Param(p),
        MapFailure::Interrupted => {
            return Error::Py(pyo3::exceptions::PyKeyboardInterrupt::new_err("interrupted"))
        }
        MapFailure::NoReturn(o, m) => (
            "no_return",
            None,
            obj(Bound::new(py, PyKneedOutcome { inner: o }).map(|b| b.into_any())),
            m,
        ),
        MapFailure::Timeout(m) => ("timeout", None, py.None().into_bound(py), m),
        MapFailure::NoConvergence(r, m) => ("no_convergence", Some(r), py.None().into_bound(py), m),
    };
    Error::Py(with_attrs::<exc::PoincareError>(
        py,
        message,
        &[
            ("kind", obj(kind.into_bound_py_any(py))),
            ("residual", obj(residual.into_bound_py_any(py))),
            ("outcome", outcome),
        ],
    ))
}

/// `fixed_point` for a kneed case: Newton on the post-heel-strike return map from `guess`, or
/// from the post-impact state after `warmup` steps from the case's initial state (as
/// `ecc-sim fixed-point fig12`), with `config` or the case's Poincaré settings. The result is a
/// `FixedPoint` whose `theta`, `dtheta` have three entries (the knee straight and released).
pub fn fixed_point_case(
    py: Python<'_>,
    case: Case,
    guess: Option<SectionPoint>,
    warmup: u32,
    config: Option<PoincareConfig>,
) -> Result<crate::analysis::PyFixedPoint> {
    if warmup > ecc_sim_kneed::MAX_WARMUP_STEPS {
        return Err(Error::Value(format!(
            "`warmup` = {warmup} steps is more than {} (a run is at most 1e6 s)",
            ecc_sim_kneed::MAX_WARMUP_STEPS
        )));
    }
    let cfg = config.unwrap_or_else(|| ecc_sim_kneed::poincare_config(&case));
    crate::analysis::check_poincare(&cfg)?;
    case.x0.check_finite()?;
    let c = case.clone();
    let fp =
        crate::interrupt::detach_polling(py, move |poll| -> std::result::Result<FixedPoint, MapFailure> {
            let g = match guess {
                Some(g) => g,
                None => {
                    ecc_sim_kneed::warmup_guess(&c, &cfg.sim, warmup, poll).ok_or(MapFailure::Interrupted)?
                }
            };
            ecc_sim_kneed::fixed_point(&c, &cfg, &g, poll)
        })?
        .map_err(|f| map_failure(py, f))?;
    let post = ecc_sim_kneed::state_from_section(&case.model, &fp.x);
    let energy = case.model.energy(&post);
    Ok(crate::analysis::PyFixedPoint::kneed(fp, post, energy))
}

/// Registers the kneed simulation classes.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyKneedScenario>()?;
    m.add_class::<PyKneedOutcome>()?;
    m.add_class::<PyKneedEvent>()?;
    m.add_class::<PyKneedStepSummary>()?;
    m.add_class::<PyKneedSimResult>()?;
    m.add("KNEED_NAMED", PyTuple::new(m.py(), ecc_sim_kneed::names())?)?;
    Ok(())
}
