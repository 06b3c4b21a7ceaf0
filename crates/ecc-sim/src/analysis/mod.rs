//! Gait analysis at scale: thousands to millions of walks of either walker, on every core.
//!
//! - [`bifurcation`]: the post-impact states over a window of steps, per value of one
//!   parameter; the period (1, 2, 4, …, aperiodic) of each; every period doubling located on the
//!   parameter and confirmed by a multiplier of the period-k orbit crossing −1.
//! - [`basin`]: the basin of attraction on a grid of post-impact states (two section
//!   coordinates, the third fixed): converged, fell (after how many steps, why) or undecided.
//! - [`terrain`]: walking on rough ground (a new slope per step, drawn from a seeded normal
//!   distribution): the mean first-passage time, in steps, until a fall (Byl & Tedrake's
//!   metastable walking), with its confidence interval.
//! - [`design`]: maps of the gait over two parameters: speed, period, spectral radius, torques,
//!   ZMP range, cost of transport, and the first-passage time at a given roughness.
//!
//! Everything here is written over [`Study`], a scenario of one walker (the compass biped's
//! [`Scenario`], the kneed biped's [`KneedScenario`]), and over the walker traits of
//! [`crate::walker`], so that each analysis works for both walkers.
//!
//! **Parallel and deterministic.** The work is cut into independent items (a cell, a rollout, a
//! chunk of parameter values of a fixed size) that rayon spreads over the threads of the current
//! pool (`ThreadPool::install` chooses it); each item's result depends on its index only (a
//! rollout's random numbers come from its own ChaCha stream), and results are collected in index
//! order, so the table is the same, bit for bit, whatever the number of threads.
//!
//! **Interruptible.** Each analysis takes a [`Control`]: `stop` is asked inside every return map
//! (every few milliseconds of work, [`crate::poincare::return_map_interruptible`]); when it says
//! yes, the items not finished are marked as not computed, the rest is returned, and the table
//! says it is incomplete. `progress` is told each finished item (for a progress bar).

pub mod basin;
pub mod bifurcation;
pub mod design;
pub mod markov;
pub mod period;
pub mod stats;
pub mod terrain;

use crate::hybrid::SimConfig;
use crate::kneed::KneedScenario;
use crate::poincare::{MapError, RETURN_TIME_LIMIT};
use crate::scenario::{Scenario, ScenarioError};
use crate::walker::{Walker, WalkerModel};
use ecc_core::error::ParamError;

/// A scenario of one walker as the analyses see it: a walker, its controller, an initial state,
/// integrator settings, and a copy with one parameter changed.
pub trait Study: Clone + Send + Sync {
    /// The controller.
    type Ctrl: Clone + Send + Sync;
    /// The walker.
    type Model: Walker<Self::Ctrl> + Send + Sync;
    /// The walker.
    fn model(&self) -> &Self::Model;
    /// The controller.
    fn controller(&self) -> &Self::Ctrl;
    /// The initial state.
    fn x0(&self) -> &<Self::Model as WalkerModel>::State;
    /// Integrator settings.
    fn sim(&self) -> &SimConfig;
    /// A copy with one model parameter or controller gain changed, by name.
    ///
    /// # Errors
    /// [`ScenarioError`] for an unknown name or an invalid value.
    fn with_param(&self, name: &str, value: f64) -> Result<Self, ScenarioError>;
    /// The value of a model parameter or controller gain by name.
    fn param(&self, name: &str) -> Option<f64>;
    /// The walker on ground of slope `phi` (rad): the rough-terrain analysis changes it every
    /// step, so this must be cheap (no copy of the scenario).
    ///
    /// # Errors
    /// [`ParamError`] for a slope out of range.
    fn model_on_slope(&self, phi: f64) -> Result<Self::Model, ParamError>;
    /// The walker on ground of slope `phi` whose next foothold lies `drop` m below its stance
    /// foot's surface (vertically).
    ///
    /// # Errors
    /// [`ParamError`] for a slope or drop out of range.
    fn model_on_ground(&self, phi: f64, drop: f64) -> Result<Self::Model, ParamError> {
        self.model_on_slope(phi)?.with_ground_drop(drop)
    }
}

impl Study for Scenario {
    type Ctrl = ecc_core::control::AnyController;
    type Model = ecc_core::model::compass::CompassModel;
    fn model(&self) -> &Self::Model {
        &self.model
    }
    fn controller(&self) -> &Self::Ctrl {
        &self.controller
    }
    fn x0(&self) -> &ecc_core::state::CompassState {
        &self.x0
    }
    fn sim(&self) -> &SimConfig {
        &self.sim
    }
    fn with_param(&self, name: &str, value: f64) -> Result<Self, ScenarioError> {
        Scenario::with_param(self, name, value)
    }
    fn param(&self, name: &str) -> Option<f64> {
        use ecc_core::gains::GainTable;
        self.model
            .params()
            .get(name)
            .or_else(|| self.controller.get(name))
    }
    fn model_on_slope(&self, phi: f64) -> Result<Self::Model, ParamError> {
        ecc_core::model::compass::CompassModel::new(self.model.params().with_slope(phi))
    }
}

impl Study for KneedScenario {
    type Ctrl = ecc_core::kneed::KneedEcc;
    type Model = ecc_core::model::kneed::KneedModel;
    fn model(&self) -> &Self::Model {
        &self.model
    }
    fn controller(&self) -> &Self::Ctrl {
        &self.controller
    }
    fn x0(&self) -> &ecc_core::model::kneed::KneedState {
        &self.x0
    }
    fn sim(&self) -> &SimConfig {
        &self.sim
    }
    fn with_param(&self, name: &str, value: f64) -> Result<Self, ScenarioError> {
        KneedScenario::with_param(self, name, value)
    }
    fn param(&self, name: &str) -> Option<f64> {
        use ecc_core::gains::GainTable;
        self.model
            .params()
            .get(name)
            .or_else(|| self.controller.get(name))
    }
    fn model_on_slope(&self, phi: f64) -> Result<Self::Model, ParamError> {
        let mut p = *self.model.params();
        p.set("phi", phi);
        ecc_core::model::kneed::KneedModel::new(p)
    }
}

/// What every analysis is given besides its settings: when to stop, and whom to tell progress.
#[derive(Clone, Copy)]
pub struct Control<'a> {
    /// Asked at bounded intervals of work, from any thread: `true` stops the analysis (Ctrl-C).
    pub stop: &'a (dyn Fn() -> bool + Sync),
    /// Told the number of items just finished, from any thread.
    pub progress: &'a (dyn Fn(u64) + Sync),
}

impl Control<'static> {
    /// Never stops, tells no one.
    pub fn none() -> Self {
        Control {
            stop: &|| false,
            progress: &|_| {},
        }
    }
}

impl Control<'_> {
    /// `stop` as the `FnMut` the return maps take.
    pub fn stopper(&self) -> impl FnMut() -> bool + '_ {
        move || (self.stop)()
    }
}

/// Why an analysis could not run at all (bad settings; a fall or Ctrl-C is a result, not this).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AnalysisError {
    /// A setting is out of range.
    #[error("invalid `{what}`: {message}")]
    Invalid {
        /// The setting.
        what: &'static str,
        /// What is wrong.
        message: String,
    },
    /// The scenario refused a parameter value.
    #[error("{0}")]
    Scenario(#[from] ScenarioError),
    /// Invalid integrator settings or initial state.
    #[error("{0}")]
    Param(#[from] ParamError),
    /// Stopped (Ctrl-C) before anything could be computed.
    #[error("interrupted")]
    Interrupted,
}

pub(crate) fn invalid(what: &'static str, message: impl Into<String>) -> AnalysisError {
    AnalysisError::Invalid {
        what,
        message: message.into(),
    }
}

/// `n` evenly spaced values from `a` to `b`, both included (`[a]` for `n = 1`).
///
/// # Errors
/// [`AnalysisError::Invalid`] for `n = 0` or a non-finite end.
pub fn linspace(what: &'static str, a: f64, b: f64, n: usize) -> Result<Vec<f64>, AnalysisError> {
    if !(a.is_finite() && b.is_finite()) {
        return Err(invalid(what, format!("the range {a} .. {b} must be finite")));
    }
    match n {
        0 => Err(invalid(what, "at least one value is needed")),
        1 => Ok(vec![a]),
        _ => Ok((0..n)
            .map(|i| {
                // The last value is `b` itself, not `a + (n-1) * step` rounded.
                if i + 1 == n {
                    b
                } else {
                    a + (b - a) * (i as f64) / ((n - 1) as f64)
                }
            })
            .collect()),
    }
}

/// The integrator settings of one step of the analyses: the scenario's step size and falls, at
/// most [`RETURN_TIME_LIMIT`] per step, nothing recorded.
pub(crate) fn step_config(sim: &SimConfig) -> SimConfig {
    SimConfig {
        duration: RETURN_TIME_LIMIT,
        max_steps: None,
        record_every: 0,
        ..*sim
    }
}

/// Why a step of an analysis did not return, in words for the tables (`None`: interrupted).
pub(crate) fn fail_text<O: core::fmt::Display>(e: &MapError<O>) -> Option<String> {
    match e {
        MapError::Interrupted => None,
        MapError::NoReturn(o) => Some(o.to_string()),
        other => Some(other.to_string()),
    }
}
