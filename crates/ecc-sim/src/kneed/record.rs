//! What a kneed run records: its samples (three angles, the Fig. 11 phase), the knee's part of a
//! step summary ([`KneeCycle`]), and the kneed biped as a [`Walker`] — the records themselves
//! ([`SimResult`], [`StepSummary`], [`Recorder`], [`RunEnd`]) are the compass's, generic over the
//! walker.

use super::hybrid::{KneedEvent, KneedHybrid, KneedPoint, Phase, Transition};
use crate::hybrid::SimConfig;
use crate::poincare::SectionPoint;
use crate::record::{write_csv_cells, CsvRow, SimResult, StepSummary};
use crate::run::{Recorder, RunEnd};
use crate::walker::{PointView, Series, Tag, Walker, WalkerModel};
use ecc_core::error::ParamError;
use ecc_core::kneed::KneedController;
use ecc_core::model::kneed::{KneedModel, KneedState};

/// Time series, one entry per recorded sample (struct of arrays). Every event adds two samples at
/// the same `t` (just before and just after).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct KneedTimeSeries {
    /// Time, s.
    pub t: Vec<f64>,
    /// `[theta1, theta2, theta3]`, rad.
    pub theta: Vec<[f64; 3]>,
    /// `[dtheta1, dtheta2, dtheta3]`, rad/s.
    pub dtheta: Vec<[f64; 3]>,
    /// `[u1, u2]`, N·m.
    pub u: Vec<[f64; 2]>,
    /// Total energy `E` (3-link, zero potential at the stance foot), J.
    pub energy: Vec<f64>,
    /// CoM's horizontal position from the stance foot `X_g`, m.
    pub x_g: Vec<f64>,
    /// Swing-foot height above the surface, m.
    pub clearance: Vec<f64>,
    /// Normal ground reaction `R_n`, N.
    pub r_n: Vec<f64>,
    /// Tangential ground reaction `R_t`, N.
    pub r_t: Vec<f64>,
    /// Fig. 11 phase number (2, 4, 6, 8).
    pub phase: Vec<u8>,
    /// Controller status bits.
    pub status: Vec<u8>,
    /// Heel strikes before this sample.
    pub step: Vec<u32>,
    /// World position of the stance foot `(x, y)`, m.
    pub stance_foot: Vec<[f64; 2]>,
}

impl KneedTimeSeries {
    /// With room for `n` samples.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            t: Vec::with_capacity(n),
            theta: Vec::with_capacity(n),
            dtheta: Vec::with_capacity(n),
            u: Vec::with_capacity(n),
            energy: Vec::with_capacity(n),
            x_g: Vec::with_capacity(n),
            clearance: Vec::with_capacity(n),
            r_n: Vec::with_capacity(n),
            r_t: Vec::with_capacity(n),
            phase: Vec::with_capacity(n),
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
    /// Appends one sample.
    #[inline]
    pub fn push(&mut self, s: &KneedSample) {
        Series::push(self, s);
    }
    fn push_columns(&mut self, s: &KneedSample) {
        self.t.push(s.t);
        self.theta.push(s.theta);
        self.dtheta.push(s.dtheta);
        self.u.push(s.u);
        self.energy.push(s.energy);
        self.x_g.push(s.x_g);
        self.clearance.push(s.clearance);
        self.r_n.push(s.r_n);
        self.r_t.push(s.r_t);
        self.phase.push(s.phase);
        self.status.push(s.status);
        self.step.push(s.step);
        self.stance_foot.push(s.stance_foot);
    }
    /// Sample `i` as a row; `None` when any column is shorter than `i + 1`.
    pub fn get(&self, i: usize) -> Option<KneedSample> {
        Some(KneedSample {
            t: *self.t.get(i)?,
            theta: *self.theta.get(i)?,
            dtheta: *self.dtheta.get(i)?,
            u: *self.u.get(i)?,
            energy: *self.energy.get(i)?,
            x_g: *self.x_g.get(i)?,
            clearance: *self.clearance.get(i)?,
            r_n: *self.r_n.get(i)?,
            r_t: *self.r_t.get(i)?,
            phase: *self.phase.get(i)?,
            status: *self.status.get(i)?,
            step: *self.step.get(i)?,
            stance_foot: *self.stance_foot.get(i)?,
        })
    }
    /// Whether every column has the same length.
    pub fn is_consistent(&self) -> bool {
        let n = self.t.len();
        [
            self.theta.len(),
            self.dtheta.len(),
            self.u.len(),
            self.energy.len(),
            self.x_g.len(),
            self.clearance.len(),
            self.r_n.len(),
            self.r_t.len(),
            self.phase.len(),
            self.status.len(),
            self.step.len(),
            self.stance_foot.len(),
        ]
        .iter()
        .all(|&m| m == n)
    }
}

/// One recorded sample, as the run driver hands it to a [`KneedObserver`] (a row of
/// [`KneedTimeSeries`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct KneedSample {
    /// Time, s.
    pub t: f64,
    /// `[theta1, theta2, theta3]`, rad.
    pub theta: [f64; 3],
    /// `[dtheta1, dtheta2, dtheta3]`, rad/s.
    pub dtheta: [f64; 3],
    /// `[u1, u2]`, N·m.
    pub u: [f64; 2],
    /// Total energy `E` (3-link, zero potential at the stance foot), J.
    pub energy: f64,
    /// CoM's horizontal position from the stance foot `X_g`, m.
    pub x_g: f64,
    /// Swing-foot height above the surface, m.
    pub clearance: f64,
    /// Normal ground reaction `R_n`, N.
    pub r_n: f64,
    /// Tangential ground reaction `R_t`, N.
    pub r_t: f64,
    /// Fig. 11 phase number (2, 4, 6, 8).
    pub phase: u8,
    /// Controller status bits.
    pub status: u8,
    /// Heel strikes before this sample.
    pub step: u32,
    /// World position of the stance foot `(x, y)`, m.
    pub stance_foot: [f64; 2],
}

impl KneedSample {
    #[inline]
    pub(crate) fn of(model: &KneedModel, p: &KneedPoint, tag: &Tag) -> Self {
        let x = &p.x;
        Self {
            t: p.t,
            theta: [x.theta[0], x.theta[1], x.theta[2]],
            dtheta: [x.dtheta[0], x.dtheta[1], x.dtheta[2]],
            u: [p.out.u[0], p.out.u[1]],
            energy: model.energy(x),
            x_g: p.x_g,
            clearance: p.clearance,
            r_n: p.reaction.r_n,
            r_t: p.reaction.r_t,
            phase: tag.mode,
            status: p.out.status.bits(),
            step: tag.step,
            stance_foot: tag.foot,
        }
    }
}

impl CsvRow for KneedSample {
    const CSV_HEADER: &'static str =
        "t,theta1,theta2,theta3,dtheta1,dtheta2,dtheta3,u1,u2,E,X_g,clearance,R_n,R_t,phase,\
                                      status,step,foot_x,foot_y";
    fn write_csv_row<W: std::io::Write + ?Sized>(&self, w: &mut W) -> std::io::Result<()> {
        let (th, dth, u) = (self.theta, self.dtheta, self.u);
        write_csv_cells(
            w,
            &[
                self.t,
                th[0],
                th[1],
                th[2],
                dth[0],
                dth[1],
                dth[2],
                u[0],
                u[1],
                self.energy,
                self.x_g,
                self.clearance,
                self.r_n,
                self.r_t,
            ],
            self.phase,
            self.status,
            self.step,
            self.stance_foot,
        )
    }
}

impl Series for KneedTimeSeries {
    type Sample = KneedSample;
    fn with_capacity(n: usize) -> Self {
        KneedTimeSeries::with_capacity(n)
    }
    #[inline]
    fn push(&mut self, s: &KneedSample) {
        self.push_columns(s);
    }
    fn len(&self) -> usize {
        KneedTimeSeries::len(self)
    }
}

/// What a kneed step holds beyond the fields of every [`StepSummary`]: the times and energy
/// changes of Fig. 11's transitions, the lock angle and the swing foot's clearance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KneeCycle {
    /// Times of lock-on, lock-off and knee strike from the step's start, s (NaN if absent).
    pub t_transitions: [f64; 3],
    /// Knee angle `theta3 - theta2` at lock-on, rad (NaN if absent).
    pub lock_knee_angle: f64,
    /// Energy change at lock-on, lock-off, knee strike, heel strike, J (NaN if absent).
    pub energy_change: [f64; 4],
    /// Smallest swing-foot height between lock-on and the knee strike (the foot passing the stance
    /// leg), m (NaN if absent).
    pub min_swing_clearance: f64,
}

impl KneeCycle {
    /// Nothing yet: every entry NaN.
    pub const EMPTY: KneeCycle = KneeCycle {
        t_transitions: [f64::NAN; 3],
        lock_knee_angle: f64::NAN,
        energy_change: [f64::NAN; 4],
        min_swing_clearance: f64::NAN,
    };
}

/// Summary of one kneed walking step (the knee's transitions in [`StepSummary::detail`]).
pub type KneedStepSummary = StepSummary<KneedState, KneeCycle>;
/// Everything a kneed run produced.
pub type KneedSimResult = SimResult<KneedModel>;
/// The in-memory observer of a kneed run.
pub type KneedRecorder = Recorder<KneedModel>;
/// How a kneed run ended.
pub type KneedRunEnd = RunEnd<KneedModel>;

impl WalkerModel for KneedModel {
    type State = KneedState;
    type Event = KneedEvent;
    type Outcome = super::hybrid::KneedOutcome;
    type Mode = Phase;
    type Sample = KneedSample;
    type Series = KneedTimeSeries;
    type StepDetail = KneeCycle;
    type DetailAcc = KneeCycle;

    // Four transitions per step, steps of ~0.3 s at least.
    const EVENT_INTERVAL: f64 = 0.075;
    const EVENTS_PER_STEP: usize = 4;

    fn section_of(x: &KneedState) -> SectionPoint {
        super::poincare::section_of(x)
    }
    fn state_from_section(&self, x: &SectionPoint) -> KneedState {
        super::poincare::state_from_section(self, x)
    }
    /// The distance from the stance foot to the swing foot just before the strike.
    fn step_length(&self, pre: &KneedState) -> f64 {
        self.kinematics(&pre.theta).swing_foot.norm()
    }
    fn weight(&self) -> f64 {
        self.total_mass() * self.params().g
    }
    fn with_ground_drop(self, drop: f64) -> Result<Self, ecc_core::error::ParamError> {
        KneedModel::with_ground_drop(self, drop)
    }
    fn detail_start() -> KneeCycle {
        KneeCycle::EMPTY
    }
    /// The swing clearance while the foot passes the stance leg: in the virtual compass phase
    /// (4) and 3-link phase II (6).
    fn detail_add(acc: &mut KneeCycle, p: &PointView) {
        if matches!(p.mode, 4 | 6) {
            acc.min_swing_clearance = if acc.min_swing_clearance.is_nan() {
                p.clearance
            } else {
                acc.min_swing_clearance.min(p.clearance)
            };
        }
    }
    fn detail_event(acc: &mut KneeCycle, ev: &KneedEvent, t_start: f64) {
        let k = ev.transition.index();
        acc.energy_change[k] = ev.energy_change;
        if k < 3 {
            acc.t_transitions[k] = ev.t - t_start;
        }
        if ev.transition == Transition::LockOn {
            acc.lock_knee_angle = ev.pre.knee_angle();
        }
    }
    fn detail_finish(acc: &KneeCycle) -> KneeCycle {
        *acc
    }
}

impl<C: KneedController> Walker<C> for KneedModel {
    type Sim = KneedHybrid<C>;
    fn start(
        &self,
        cfg: &SimConfig,
        ctrl: C,
        t0: f64,
        x0: &KneedState,
    ) -> Result<KneedHybrid<C>, ParamError> {
        KneedHybrid::new(*self, *cfg, ctrl, t0, *x0)
    }
}
