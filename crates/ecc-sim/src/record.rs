//! What a run produces: the time series, the events, per-step summaries and the outcome.

use crate::walker::{StepOf, WalkerModel};
use ecc_core::model::compass::CompassModel;
use ecc_core::state::CompassState;
use std::io::{self, Write};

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

/// Summary of one walking step, from one heel strike (or the start) to the next: one type for
/// every walker, `S` its state and `D` what its steps hold beyond these fields (`()` for the
/// compass; [`crate::kneed::KneeCycle`], the knee's transitions, for the kneed biped).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepSummary<S = CompassState, D = ()> {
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
    /// ZMP range `[min, max]` over the step, m (`[inf, -inf]` when the ZMP was never defined).
    pub zmp_range: [f64; 2],
    /// What the walker's steps hold beyond the fields above.
    pub detail: D,
    /// Post-impact state at the step's end (after relabelling).
    pub post_impact: S,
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

/// Everything a run of walker `M` produced (the compass by default).
#[derive(Debug, Clone, PartialEq)]
pub struct SimResult<M: WalkerModel = CompassModel> {
    /// Recorded samples (empty when recording is off).
    pub series: M::Series,
    /// Every event in order.
    pub events: Vec<M::Event>,
    /// One per completed step.
    pub steps: Vec<StepOf<M>>,
    /// Why the run ended.
    pub outcome: M::Outcome,
    /// Final time, s.
    pub t_final: f64,
    /// Final state.
    pub x_final: M::State,
    /// Final mode (the compass: the controller's mode index; the kneed biped: its phase).
    pub mode_final: M::Mode,
    /// Integration steps taken (grid steps plus partial steps after events).
    pub rk4_steps: u64,
}

/// A recorded sample as one CSV row: its float columns, then the mode, the status bits, the step
/// and the stance foot's `(x, y)` — one writer for every walker's samples.
pub trait CsvRow {
    /// The header line: SI units, rad.
    const CSV_HEADER: &'static str;
    /// Writes the row and its newline (`NaN`, `inf` spelled out).
    ///
    /// # Errors
    /// Those of `w`.
    fn write_csv_row<W: Write + ?Sized>(&self, w: &mut W) -> io::Result<()>;
}

/// A CSV field: shortest round-trip decimal, `NaN`/`inf` spelled as numpy and pandas read them.
///
/// # Errors
/// Those of `w`.
pub fn csv_num<W: Write + ?Sized>(w: &mut W, v: f64) -> io::Result<()> {
    if v.is_nan() {
        w.write_all(b"NaN")
    } else if v.is_infinite() {
        w.write_all(if v > 0.0 { b"inf" } else { b"-inf" })
    } else {
        write!(w, "{v}")
    }
}

/// The row layout every [`CsvRow`] shares: `floats`, then `mode,status,step,foot_x,foot_y`.
pub(crate) fn write_csv_cells<W: Write + ?Sized>(
    w: &mut W,
    floats: &[f64],
    mode: u8,
    status: u8,
    step: u32,
    foot: [f64; 2],
) -> io::Result<()> {
    for &v in floats {
        csv_num(w, v)?;
        w.write_all(b",")?;
    }
    write!(w, "{mode},{status},{step},")?;
    csv_num(w, foot[0])?;
    w.write_all(b",")?;
    csv_num(w, foot[1])?;
    w.write_all(b"\n")
}
