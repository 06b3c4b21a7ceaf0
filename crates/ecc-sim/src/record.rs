//! What a run produces: the time series, the events, per-step summaries and the outcome.

use ecc_core::state::CompassState;

/// Time series, one entry per recorded sample (struct of arrays, ready for numpy and plots).
/// Grid samples are decimated by [`crate::hybrid::SimConfig::record_every`]; every event adds
/// two samples at the same `t` (just before and just after), so discontinuities are exact.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TimeSeries {
    /// Time, s.
    pub t: Vec<f64>,
    /// `[theta1, theta2]`, rad.
    pub theta: Vec<[f64; 2]>,
    /// `[dtheta1, dtheta2]`, rad/s.
    pub dtheta: Vec<[f64; 2]>,
    /// `[u1, u2]`, N·m.
    pub u: Vec<[f64; 2]>,
    /// Total energy `E` (Eq. 9), J, zero potential at the stance foot.
    pub energy: Vec<f64>,
    /// Virtual energy `E_phi` (Eq. 7), J.
    pub virtual_energy: Vec<f64>,
    /// ZMP from the ankle along the ground (Eq. 14), m; NaN when `R_n <= 0`.
    pub zmp: Vec<f64>,
    /// Normal ground reaction `R_n`, N.
    pub r_n: Vec<f64>,
    /// Tangential ground reaction `R_t`, N.
    pub r_t: Vec<f64>,
    /// Controller mode ([`ecc_core::control::Controller::mode_index`]).
    pub mode: Vec<u8>,
    /// Controller status bits ([`ecc_core::control::Status::bits`]).
    pub status: Vec<u8>,
    /// Number of heel strikes before this sample.
    pub step: Vec<u32>,
    /// World position of the stance foot `(x, y)`, m.
    pub stance_foot: Vec<[f64; 2]>,
}

impl TimeSeries {
    /// With room for `n` samples, so that recording never reallocates within that many.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            t: Vec::with_capacity(n),
            theta: Vec::with_capacity(n),
            dtheta: Vec::with_capacity(n),
            u: Vec::with_capacity(n),
            energy: Vec::with_capacity(n),
            virtual_energy: Vec::with_capacity(n),
            zmp: Vec::with_capacity(n),
            r_n: Vec::with_capacity(n),
            r_t: Vec::with_capacity(n),
            mode: Vec::with_capacity(n),
            status: Vec::with_capacity(n),
            step: Vec::with_capacity(n),
            stance_foot: Vec::with_capacity(n),
        }
    }
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }
    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
}

/// What happened at an event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EventKind {
    /// Heel strike: impact, relabelling, the controller's `begin_step`.
    HeelStrike,
    /// A controller switching surface fired (its index).
    ControllerSwitch(u8),
}

impl EventKind {
    /// Short name for logs.
    pub fn name(&self) -> &'static str {
        match self {
            EventKind::HeelStrike => "heel_strike",
            EventKind::ControllerSwitch(_) => "controller_switch",
        }
    }
}

/// One event, located inside its integration step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepEvent {
    /// Event time, s.
    pub t: f64,
    /// What happened.
    pub kind: EventKind,
    /// Heel strikes before this event.
    pub step: u32,
    /// State just before.
    pub pre: CompassState,
    /// State just after (relabelled after a heel strike).
    pub post: CompassState,
    /// Mechanical-energy change at the event (J; the kinetic-energy loss of a heel strike, 0 for a
    /// controller switch).
    pub energy_change: f64,
    /// Ground impulse at the new stance foot (N·s, world frame); zero for a controller switch.
    pub impulse: [f64; 2],
}

/// Summary of one walking step, from one heel strike (or the start) to the next.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepSummary {
    /// Step number, 0-based (step 0 starts at the run's start).
    pub index: u32,
    /// Start time, s.
    pub t_start: f64,
    /// Duration, s.
    pub period: f64,
    /// Distance between the feet at the heel strike, along the ground, m.
    pub length: f64,
    /// `length / period`, m/s.
    pub speed: f64,
    /// Mechanical work put in, `∫ dthetaᵀ S u dt`, J.
    pub energy_input: f64,
    /// Positive-and-negative actuator work `∫ |u1 dtheta1| + |u2 (dtheta1 - dtheta2)| dt`, J.
    pub actuator_work: f64,
    /// Cost of transport `actuator_work / (m_total g length)`.
    pub cost_of_transport: f64,
    /// Largest `|u1|` on the step's grid and event points, N·m.
    pub max_abs_u1: f64,
    /// Largest `|u2|`, N·m.
    pub max_abs_u2: f64,
    /// ZMP range `[min, max]` over the step, m.
    pub zmp_range: [f64; 2],
    /// Post-impact state at the step's end (after relabelling).
    pub post_impact: CompassState,
}

/// Why a run ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// Reached the requested duration or number of steps, still walking.
    Walking {
        /// Heel strikes.
        steps: u32,
    },
    /// Fell at `t`.
    Fell {
        /// Time, s.
        t: f64,
        /// Why.
        reason: FallReason,
    },
    /// The run could not continue (not a fall of the walker).
    Error {
        /// Time, s.
        t: f64,
        /// What went wrong.
        reason: SimErrorKind,
    },
}

impl Outcome {
    /// Whether the walker was still walking at the end.
    pub fn is_walking(&self) -> bool {
        matches!(self, Outcome::Walking { .. })
    }
}

impl core::fmt::Display for Outcome {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Outcome::Walking { steps } => write!(f, "walking ({steps} steps)"),
            Outcome::Fell { t, reason } => write!(f, "fell at t = {t:.4} s: {reason}"),
            Outcome::Error { t, reason } => write!(f, "stopped at t = {t:.4} s: {reason}"),
        }
    }
}

/// How the walker fell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FallReason {
    /// The hip dropped below the configured height.
    HipTooLow,
    /// `dtheta1` reached zero: the walker stopped and falls backward (CH2 violated).
    Backward,
    /// `R_n` reached zero: the stance foot lifts off the ground.
    StanceFootLiftOff,
    /// The ground reaction left the friction cone: the stance foot slips.
    Slip,
    /// At a heel strike the trailing foot would not leave the ground (or the ground would pull).
    NoLiftOffAtImpact,
    /// The stance foot tipped over an edge of its sole: the ankle torque put the ZMP outside it
    /// (a plant with feet, such as ecc-hw's virtual robot; the compass's point foot cannot).
    FootTipped,
    /// The swing foot struck the ground while the stance foot rolled about an edge of its sole:
    /// an impact from a rolling foot (toe-off) is not modelled yet, so the walk ends here.
    StrikeWhileRolling,
}

impl core::fmt::Display for FallReason {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            FallReason::HipTooLow => "the hip dropped below the minimum height",
            FallReason::Backward => "dtheta1 reached 0 (the walker falls backward)",
            FallReason::StanceFootLiftOff => "R_n reached 0 (the stance foot lifts off)",
            FallReason::Slip => "the ground reaction left the friction cone (the stance foot slips)",
            FallReason::NoLiftOffAtImpact => "the trailing foot does not lift off at heel strike",
            FallReason::FootTipped => {
                "the stance foot tipped over an edge of its sole (ZMP outside the sole)"
            }
            FallReason::StrikeWhileRolling => {
                "the swing foot struck while the stance foot rolled (not modelled)"
            }
        })
    }
}

/// A run that could not continue.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimErrorKind {
    /// More events in one step than allowed (Zeno behaviour).
    TooManyEvents,
    /// The state became NaN or infinite.
    NonFiniteState,
}

impl core::fmt::Display for SimErrorKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            SimErrorKind::TooManyEvents => "too many events inside one integration step (Zeno)",
            SimErrorKind::NonFiniteState => "the state became non-finite",
        })
    }
}

/// Everything a run produced.
#[derive(Debug, Clone, PartialEq)]
pub struct SimResult {
    /// Recorded samples (empty when recording is off).
    pub series: TimeSeries,
    /// Every event in order.
    pub events: Vec<StepEvent>,
    /// One per completed step.
    pub steps: Vec<StepSummary>,
    /// Why the run ended.
    pub outcome: Outcome,
    /// Final time, s.
    pub t_final: f64,
    /// Final state.
    pub x_final: CompassState,
    /// Integration steps taken (grid steps plus partial steps after events).
    pub rk4_steps: u64,
}
