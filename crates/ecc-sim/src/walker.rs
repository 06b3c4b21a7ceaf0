//! One abstraction over the walkers: what the run driver ([`crate::run`]), the records
//! ([`crate::record`]) and the Poincaré analysis ([`crate::poincare`]) need to know of a walker,
//! so that each of them is written once for the compass biped and the kneed biped alike.
//!
//! Three traits:
//!
//! - [`WalkerModel`], implemented by the model types ([`CompassModel`], [`KneedModel`](ecc_core::model::kneed::KneedModel)): the
//!   walker's state, its Poincaré section (`section_of` / `state_from_section`, Eq. 36), what
//!   its events, outcomes, samples and step records hold, and the step length of a heel strike.
//! - [`Walker<C>`], the model under a controller `C`: how to start its hybrid simulator.
//! - [`Sim`], the running hybrid simulator ([`crate::hybrid::Hybrid`],
//!   [`crate::kneed::KneedHybrid`]): one [`Sim::advance`] integrates to the next grid point or
//!   event, and the driver reads the point it stopped at.
//!
//! The guards and reset maps stay inside each simulator's `advance` (the compass's table in
//! [`crate::hybrid`], Fig. 11's in [`crate::kneed`]): they are what makes each walker itself, and
//! the compass's stepping loop is tuned instruction by instruction (BENCHMARKS.md), which a
//! generic loop over a mode table would undo. Everything around the stepping — recording, step
//! summaries, interrupts, the return map, Jacobians, fixed points, warm-ups and continuation — is
//! generic over these traits and monomorphised per walker, so it costs what the hand-written
//! copies did.
//!
//! Type inference picks the walker from the model argument:
//! `simulate(&model, &cfg, ctrl, &x0)` and `fixed_point(&model, &ctrl, &pc, &guess)` are the
//! same functions for a [`CompassModel`] and a [`KneedModel`](ecc_core::model::kneed::KneedModel).

use crate::hybrid::{Advance, SimConfig};
use crate::poincare::SectionPoint;
use crate::record::StepSummary;
use core::fmt::{Debug, Display};
use ecc_core::error::ParamError;
use ecc_core::model::compass::CompassModel;

/// The state of the walker at one instant, for the step accumulator: what every walker's point
/// can report cheaply.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointView {
    /// Time, s.
    pub t: f64,
    /// `[W, W_abs]`: the work integrals `∫ dthetaᵀ S u dt` and `∫ |u1 dtheta1| + |u2 (dtheta1 -
    /// dtheta2)| dt`, J.
    pub work: [f64; 2],
    /// `[u1, u2]`, N·m.
    pub u: [f64; 2],
    /// ZMP from the ankle (Eq. 14), m; `None` when `R_n <= 0`.
    pub zmp: Option<f64>,
    /// The walker's mode number ([`Tag::mode`]).
    pub mode: u8,
    /// Swing-foot height above the surface, m (NaN where the walker does not compute it).
    pub clearance: f64,
}

/// The bookkeeping of a sample that changes at an event: taken before [`Sim::advance`] so that
/// the sample just before an event carries the mode, step count and stance foot it had then.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Tag {
    /// The mode: the controller's ([`ecc_core::control::Controller::mode_index`]) for the
    /// compass, the Fig. 11 phase number (2, 4, 6, 8) for the kneed biped.
    pub mode: u8,
    /// Heel strikes so far.
    pub step: u32,
    /// World position of the stance foot, m.
    pub foot: [f64; 2],
}

/// An event of a walker's run.
pub trait WalkEvent: Copy + Debug + PartialEq {
    /// The walker's state.
    type State;
    /// Event time, s.
    fn t(&self) -> f64;
    /// Heel strikes so far (a heel strike counts itself).
    fn step(&self) -> u32;
    /// Whether this is a heel strike (the Poincaré section).
    fn is_heel_strike(&self) -> bool;
    /// State just before.
    fn pre(&self) -> &Self::State;
    /// State just after (relabelled after a heel strike).
    fn post(&self) -> &Self::State;
}

/// How a walker's run ended.
pub trait WalkOutcome: Copy + Debug + PartialEq + Display {
    /// Still walking after `steps` heel strikes (the duration or step limit was reached, or an
    /// observer stopped the run).
    fn walking(steps: u32) -> Self;
    /// Whether the walker was still walking at the end.
    fn is_walking(&self) -> bool;
}

/// A time series, one row per recorded sample (struct of arrays).
pub trait Series: Debug + Clone + Default + PartialEq {
    /// One row.
    type Sample;
    /// With room for `n` samples, so that recording never reallocates within that many.
    fn with_capacity(n: usize) -> Self;
    /// Appends one sample.
    fn push(&mut self, s: &Self::Sample);
    /// Number of samples.
    fn len(&self) -> usize;
    /// Whether there are none.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A walker: its state, section, and what its records hold. Implemented by the model types.
pub trait WalkerModel: Copy + Debug + PartialEq {
    /// The configuration and velocities.
    type State: Copy + Debug + PartialEq + Send + Sync;
    /// An event of the hybrid run.
    type Event: WalkEvent<State = Self::State>;
    /// Why a run ended.
    type Outcome: WalkOutcome + Send + Sync;
    /// The mode the run ended in (the compass: the controller's mode index; the kneed biped: its
    /// Fig. 11 phase).
    type Mode: Copy + Debug + PartialEq;
    /// One recorded sample.
    type Sample: Copy + Debug + PartialEq + Default;
    /// The time series of samples.
    type Series: Series<Sample = Self::Sample>;
    /// What a step summary holds beyond the fields every walker has (`()` for the compass; the
    /// kneed cycle's transitions for the kneed biped).
    type StepDetail: Copy + Debug + PartialEq;
    /// The running accumulator of [`Self::StepDetail`] over a step.
    type DetailAcc: Copy;

    /// Mean time between two events of a walking run, s: the recorder reserves room for
    /// `duration / EVENT_INTERVAL` events up front.
    const EVENT_INTERVAL: f64;
    /// Events per walking step (the recorder reserves one step summary per this many events).
    const EVENTS_PER_STEP: usize;

    /// Section coordinates `[theta2⁺ - theta1⁺, dtheta1⁺, dtheta2⁺]` (Eq. 36) of a
    /// post-impact state.
    fn section_of(x: &Self::State) -> SectionPoint;
    /// The post-impact state of a section point, on the heel-strike surface `theta1 + theta2 =
    /// 2 phi`.
    fn state_from_section(&self, x: &SectionPoint) -> Self::State;
    /// Distance between the feet at a heel strike from the state just before it, m.
    fn step_length(&self, pre: &Self::State) -> f64;
    /// `m_total g`, N (the denominator of the cost of transport with the step length).
    fn weight(&self) -> f64;
    /// The same walker with its next foothold `drop` m below the stance foot's surface
    /// (vertically; negative: a step up): rough ground of step heights.
    ///
    /// # Errors
    /// [`ParamError`] for a drop out of range.
    fn with_ground_drop(self, drop: f64) -> Result<Self, ParamError>
    where
        Self: Sized;

    /// The detail accumulator at a step's start.
    fn detail_start() -> Self::DetailAcc;
    /// Adds a point (grid point, event or the step's start) to the detail.
    fn detail_add(acc: &mut Self::DetailAcc, p: &PointView);
    /// Adds an event to the detail, `t_start` the step's start time.
    fn detail_event(acc: &mut Self::DetailAcc, ev: &Self::Event, t_start: f64);
    /// The detail of a finished step.
    fn detail_finish(acc: &Self::DetailAcc) -> Self::StepDetail;
}

/// The summary of one step of walker `M`.
pub type StepOf<M> = StepSummary<<M as WalkerModel>::State, <M as WalkerModel>::StepDetail>;

/// A running hybrid simulation of a walker.
pub trait Sim {
    /// The walker.
    type Model: WalkerModel;
    /// Integrates to the next grid point, or to the first event before it.
    fn advance(
        &mut self,
    ) -> Advance<<Self::Model as WalkerModel>::Event, <Self::Model as WalkerModel>::Outcome>;
    /// Several of these advanced together: the batch path of the analyses (the compass biped's
    /// in SIMD lanes, [`crate::hybrid::HybridLanes`]; others one by one, [`OneByOne`]).
    type Batch: SimBatch<Sim = Self>;
    /// The model.
    fn model(&self) -> &Self::Model;
    /// Time, s.
    fn t(&self) -> f64;
    /// Heel strikes so far.
    fn steps(&self) -> u32;
    /// Integration steps taken.
    fn rk4_steps(&self) -> u64;
    /// The outcome, once the run has ended.
    fn ended(&self) -> Option<<Self::Model as WalkerModel>::Outcome>;
    /// The current state.
    fn state(&self) -> <Self::Model as WalkerModel>::State;
    /// The current mode.
    fn mode(&self) -> <Self::Model as WalkerModel>::Mode;
    /// The current bookkeeping (for the sample before the next event).
    fn tag(&self) -> Tag;
    /// The current point (`pre_event`: the point just before the last event) for the step
    /// accumulator.
    fn view(&self, pre_event: bool) -> PointView;
    /// The current point (`pre_event`: the point just before the last event) as a sample with
    /// the bookkeeping `tag`.
    fn sample(&self, pre_event: bool, tag: &Tag) -> <Self::Model as WalkerModel>::Sample;
}

/// Simulations advanced together, each exactly as its own [`Sim::advance`] would: what
/// [`crate::poincare::drive_steps`] keeps its running steps in. While a simulation is in the
/// batch the batch may hold its state; [`Self::remove`] gives it back up to date.
pub trait SimBatch: Default {
    /// The simulation.
    type Sim: Sim;
    /// How many it holds at most (its lanes).
    const WIDTH: usize;
    /// How many it holds.
    fn len(&self) -> usize;
    /// Whether it holds none.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Adds a simulation (at most [`Self::WIDTH`]).
    fn push(&mut self, sim: Self::Sim);
    /// Simulation `k`, taken out; the last one takes its place.
    fn remove(&mut self, k: usize) -> Self::Sim;
    /// Time of simulation `k`, s.
    fn t(&self, k: usize) -> f64;
    /// The outcome of simulation `k`, once it has ended.
    fn ended(&self, k: usize) -> Option<<<Self::Sim as Sim>::Model as WalkerModel>::Outcome>;
    /// Advances every simulation once, writing what each did into `out` (at least
    /// [`Self::len`] long).
    fn advance_all(&mut self, out: &mut [AdvanceOf<<Self::Sim as Sim>::Model>]);
}

/// What an advance of a walker's simulation did.
pub type AdvanceOf<M> = Advance<<M as WalkerModel>::Event, <M as WalkerModel>::Outcome>;

/// The batch that advances its simulations one by one (one at a time).
#[derive(Debug, Clone)]
pub struct OneByOne<S>(Option<S>);

impl<S> Default for OneByOne<S> {
    fn default() -> Self {
        Self(None)
    }
}

impl<S: Sim> SimBatch for OneByOne<S> {
    type Sim = S;
    const WIDTH: usize = 1;
    fn len(&self) -> usize {
        usize::from(self.0.is_some())
    }
    fn push(&mut self, sim: S) {
        assert!(self.0.is_none(), "one simulation at a time");
        self.0 = Some(sim);
    }
    fn remove(&mut self, k: usize) -> S {
        assert_eq!(k, 0, "one simulation");
        self.0.take().expect("a simulation")
    }
    fn t(&self, _: usize) -> f64 {
        self.0.as_ref().map_or(f64::NAN, Sim::t)
    }
    fn ended(&self, _: usize) -> Option<<S::Model as WalkerModel>::Outcome> {
        self.0.as_ref().and_then(Sim::ended)
    }
    fn advance_all(&mut self, out: &mut [AdvanceOf<S::Model>]) {
        if let Some(s) = &mut self.0 {
            out[0] = s.advance();
        }
    }
}

impl<C: ecc_core::control::Controller> SimBatch for crate::hybrid::HybridLanes<C> {
    type Sim = crate::hybrid::Hybrid<C>;
    const WIDTH: usize = crate::hybrid::LANES;
    fn len(&self) -> usize {
        crate::hybrid::HybridLanes::len(self)
    }
    fn push(&mut self, sim: Self::Sim) {
        crate::hybrid::HybridLanes::push(self, sim);
    }
    fn remove(&mut self, k: usize) -> Self::Sim {
        crate::hybrid::HybridLanes::remove(self, k)
    }
    fn t(&self, k: usize) -> f64 {
        crate::hybrid::HybridLanes::t(self, k)
    }
    fn ended(&self, k: usize) -> Option<crate::record::Outcome> {
        crate::hybrid::HybridLanes::ended(self, k)
    }
    fn advance_all(&mut self, out: &mut [Advance]) {
        crate::hybrid::HybridLanes::advance_all(self, out);
    }
}

/// A walker under controller `C`: how to start its simulator.
pub trait Walker<C>: WalkerModel {
    /// The running simulation.
    type Sim: Sim<Model = Self>;
    /// Starts a run at `(t0, x0)` (the controller's `begin_step`, the falls checked at once).
    ///
    /// # Errors
    /// [`ParamError`] for an invalid configuration or initial state.
    fn start(&self, cfg: &SimConfig, ctrl: C, t0: f64, x0: &Self::State) -> Result<Self::Sim, ParamError>;
}

// ---------------------------------------------------------------------------------------------
// The compass biped.

impl WalkerModel for CompassModel {
    type State = ecc_core::state::CompassState;
    type Event = crate::record::StepEvent;
    type Outcome = crate::record::Outcome;
    type Mode = u8;
    type Sample = crate::run::Sample;
    type Series = crate::record::TimeSeries;
    type StepDetail = ();
    type DetailAcc = ();

    // A step of ~0.5 s with a controller switch or two: one event per 50 ms is generous.
    const EVENT_INTERVAL: f64 = 0.05;
    const EVENTS_PER_STEP: usize = 1;

    fn section_of(x: &Self::State) -> SectionPoint {
        crate::poincare::section_of(x)
    }
    fn state_from_section(&self, x: &SectionPoint) -> Self::State {
        crate::poincare::state_from_section(self, x)
    }
    /// `2 l |sin alpha|` with `alpha` the half inter-leg angle just before the strike.
    fn step_length(&self, pre: &Self::State) -> f64 {
        2.0 * self.params().l * ecc_core::math::sin(pre.alpha()).abs()
    }
    fn weight(&self) -> f64 {
        self.total_mass() * self.params().g
    }
    fn with_ground_drop(self, drop: f64) -> Result<Self, ParamError> {
        CompassModel::with_ground_drop(self, drop)
    }
    #[inline(always)]
    fn detail_start() {}
    #[inline(always)]
    fn detail_add(_: &mut (), _: &PointView) {}
    #[inline(always)]
    fn detail_event(_: &mut (), _: &Self::Event, _: f64) {}
    #[inline(always)]
    fn detail_finish(_: &()) {}
}

impl WalkEvent for crate::record::StepEvent {
    type State = ecc_core::state::CompassState;
    fn t(&self) -> f64 {
        self.t
    }
    fn step(&self) -> u32 {
        self.step
    }
    fn is_heel_strike(&self) -> bool {
        self.kind == crate::record::EventKind::HeelStrike
    }
    fn pre(&self) -> &Self::State {
        &self.pre
    }
    fn post(&self) -> &Self::State {
        &self.post
    }
}

impl WalkOutcome for crate::record::Outcome {
    fn walking(steps: u32) -> Self {
        crate::record::Outcome::Walking { steps }
    }
    fn is_walking(&self) -> bool {
        crate::record::Outcome::is_walking(self)
    }
}

impl<C: ecc_core::control::Controller> Walker<C> for CompassModel {
    type Sim = crate::hybrid::Hybrid<C>;
    fn start(&self, cfg: &SimConfig, ctrl: C, t0: f64, x0: &Self::State) -> Result<Self::Sim, ParamError> {
        crate::hybrid::Hybrid::new(*self, *cfg, ctrl, t0, *x0)
    }
}

impl<C: ecc_core::control::Controller> Sim for crate::hybrid::Hybrid<C> {
    type Model = CompassModel;
    #[inline(always)]
    fn advance(&mut self) -> Advance {
        crate::hybrid::Hybrid::advance(self)
    }
    type Batch = crate::hybrid::HybridLanes<C>;
    fn model(&self) -> &CompassModel {
        crate::hybrid::Hybrid::model(self)
    }
    #[inline(always)]
    fn t(&self) -> f64 {
        crate::hybrid::Hybrid::t(self)
    }
    #[inline(always)]
    fn steps(&self) -> u32 {
        crate::hybrid::Hybrid::steps(self)
    }
    #[inline(always)]
    fn rk4_steps(&self) -> u64 {
        crate::hybrid::Hybrid::rk4_steps(self)
    }
    #[inline(always)]
    fn ended(&self) -> Option<crate::record::Outcome> {
        crate::hybrid::Hybrid::ended(self)
    }
    fn state(&self) -> ecc_core::state::CompassState {
        self.point().state()
    }
    fn mode(&self) -> u8 {
        self.controller().mode_index()
    }
    #[inline(always)]
    fn tag(&self) -> Tag {
        let f = self.stance_foot();
        Tag {
            mode: self.controller().mode_index(),
            step: crate::hybrid::Hybrid::steps(self),
            foot: [f[0], f[1]],
        }
    }
    #[inline(always)]
    fn view(&self, pre_event: bool) -> PointView {
        let p = if pre_event {
            self.pre_event_point()
        } else {
            self.point()
        };
        PointView {
            t: p.t,
            work: [p.x[4], p.x[5]],
            u: [p.out.u[0], p.out.u[1]],
            zmp: p.zmp(),
            mode: self.controller().mode_index(),
            clearance: f64::NAN,
        }
    }
    #[inline]
    fn sample(&self, pre_event: bool, tag: &Tag) -> crate::run::Sample {
        let p = if pre_event {
            self.pre_event_point()
        } else {
            self.point()
        };
        crate::run::Sample::of(self.model(), p, tag.mode, tag.step, tag.foot)
    }
}
