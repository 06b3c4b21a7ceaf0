//! Running a simulation to the end with recording and per-step summaries: one run loop for
//! every walker ([`crate::walker`]).

use crate::hybrid::{Advance, Point, SimConfig};
use crate::record::{SimResult, StepSummary, TimeSeries};
use crate::walker::{PointView, Series, Sim, StepOf, WalkEvent, WalkOutcome, Walker, WalkerModel};
use ecc_core::error::ParamError;
use ecc_core::model::compass::CompassModel;

/// Per-step accumulator: the fields every step summary has, and the walker's own detail.
struct StepAcc<M: WalkerModel> {
    t_start: f64,
    w0: [f64; 2],
    max_u: [f64; 2],
    zmp: [f64; 2],
    detail: M::DetailAcc,
}

impl<M: WalkerModel> StepAcc<M> {
    #[inline(always)]
    fn new(p: &PointView) -> Self {
        let mut s = Self {
            t_start: p.t,
            w0: p.work,
            max_u: [0.0; 2],
            zmp: [f64::INFINITY, f64::NEG_INFINITY],
            detail: M::detail_start(),
        };
        s.add(p);
        s
    }
    #[inline(always)]
    fn add(&mut self, p: &PointView) {
        self.max_u[0] = self.max_u[0].max(p.u[0].abs());
        self.max_u[1] = self.max_u[1].max(p.u[1].abs());
        if let Some(z) = p.zmp {
            self.zmp[0] = self.zmp[0].min(z);
            self.zmp[1] = self.zmp[1].max(z);
        }
        M::detail_add(&mut self.detail, p);
    }
    /// The summary of the step that `ev` (a heel strike) ends, `pre` the point just before it.
    fn finish(&self, model: &M, ev: &M::Event, pre: &PointView) -> StepOf<M> {
        let period = ev.t() - self.t_start;
        let length = model.step_length(ev.pre());
        let work_abs = pre.work[1] - self.w0[1];
        StepSummary {
            index: ev.step() - 1,
            t_start: self.t_start,
            period,
            length,
            speed: if period > 0.0 { length / period } else { 0.0 },
            energy_input: pre.work[0] - self.w0[0],
            actuator_work: work_abs,
            cost_of_transport: if length > 0.0 {
                work_abs / (model.weight() * length)
            } else {
                f64::INFINITY
            },
            max_abs_u1: self.max_u[0],
            max_abs_u2: self.max_u[1],
            zmp_range: self.zmp,
            detail: M::detail_finish(&self.detail),
            post_impact: *ev.post(),
        }
    }
}

/// One recorded sample, as the run driver hands it to a [`RunObserver`] (a row of
/// [`TimeSeries`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    /// Time, s.
    pub t: f64,
    /// `[theta1, theta2]`, rad.
    pub theta: [f64; 2],
    /// `[dtheta1, dtheta2]`, rad/s.
    pub dtheta: [f64; 2],
    /// `[u1, u2]`, N·m.
    pub u: [f64; 2],
    /// Total energy `E` (Eq. 9), J.
    pub energy: f64,
    /// Virtual energy `E_phi` (Eq. 7), J.
    pub virtual_energy: f64,
    /// ZMP from the ankle (Eq. 14), m; NaN when `R_n <= 0`.
    pub zmp: f64,
    /// Normal ground reaction `R_n`, N.
    pub r_n: f64,
    /// Tangential ground reaction `R_t`, N.
    pub r_t: f64,
    /// Controller mode.
    pub mode: u8,
    /// Controller status bits.
    pub status: u8,
    /// Heel strikes before this sample.
    pub step: u32,
    /// World position of the stance foot, m.
    pub stance_foot: [f64; 2],
}

impl Sample {
    pub(crate) fn of(model: &CompassModel, p: &Point, mode: u8, step: u32, foot: [f64; 2]) -> Self {
        let s = p.state();
        Self {
            t: p.t,
            theta: [s.theta[0], s.theta[1]],
            dtheta: [s.dtheta[0], s.dtheta[1]],
            u: [p.out.u[0], p.out.u[1]],
            // From the point's trig: the energies cost a few multiplications instead of seven
            // `libm` calls.
            energy: model.energy_with(p.trig(), &s),
            virtual_energy: model.virtual_energy_with(p.trig(), &s),
            zmp: p.zmp().unwrap_or(f64::NAN),
            r_n: p.reaction.r_n,
            r_t: p.reaction.r_t,
            mode,
            status: p.out.status.bits(),
            step,
            stance_foot: foot,
        }
    }
}

impl crate::record::CsvRow for Sample {
    const CSV_HEADER: &'static str =
        "t,theta1,theta2,dtheta1,dtheta2,u1,u2,E,E_phi,zmp,R_n,R_t,mode,status,step,foot_x,foot_y";
    fn write_csv_row<W: std::io::Write + ?Sized>(&self, w: &mut W) -> std::io::Result<()> {
        let (th, dth, u) = (self.theta, self.dtheta, self.u);
        crate::record::write_csv_cells(
            w,
            &[
                self.t,
                th[0],
                th[1],
                dth[0],
                dth[1],
                u[0],
                u[1],
                self.energy,
                self.virtual_energy,
                self.zmp,
                self.r_n,
                self.r_t,
            ],
            self.mode,
            self.status,
            self.step,
            self.stance_foot,
        )
    }
}

impl Series for TimeSeries {
    type Sample = Sample;
    fn with_capacity(n: usize) -> Self {
        TimeSeries::with_capacity(n)
    }
    #[inline]
    fn push(&mut self, s: &Sample) {
        self.t.push(s.t);
        self.theta.push(s.theta);
        self.dtheta.push(s.dtheta);
        self.u.push(s.u);
        self.energy.push(s.energy);
        self.virtual_energy.push(s.virtual_energy);
        self.zmp.push(s.zmp);
        self.r_n.push(s.r_n);
        self.r_t.push(s.r_t);
        self.mode.push(s.mode);
        self.status.push(s.status);
        self.step.push(s.step);
        self.stance_foot.push(s.stance_foot);
    }
    fn len(&self) -> usize {
        TimeSeries::len(self)
    }
}

impl TimeSeries {
    /// Appends one sample.
    #[inline]
    pub fn push(&mut self, s: &Sample) {
        Series::push(self, s);
    }
}

/// Whether a run goes on, as a [`RunObserver`] answers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[must_use]
pub enum Flow {
    /// Go on.
    Continue,
    /// Stop the run now (an interrupt, a failed writer); [`RunEnd::stopped`] says so.
    Stop,
}

/// What a run hands out while it runs: the one run loop ([`run_observed`]) feeds the in-memory
/// [`Recorder`] behind [`simulate`], and the streaming writers (MCAP, CSV) of the command line
/// and the bindings, alike — for any walker `M` (the compass by default).
///
/// Calls come in time order. At an event: [`event`](Self::event), then (at a heel strike)
/// [`step`](Self::step), then the samples just before and just after it (both at the event's
/// time). [`progress`](Self::progress) comes every [`PROGRESS_EVERY`] grid steps and once at the
/// end: it is the place to poll for an interrupt.
pub trait RunObserver<M: WalkerModel = CompassModel> {
    /// A recorded sample (decimated by `record_every`; none when it is 0).
    fn sample(&mut self, s: &M::Sample) -> Flow;
    /// An event.
    fn event(&mut self, e: &M::Event) -> Flow;
    /// A completed step, at its heel strike.
    fn step(&mut self, s: &StepOf<M>) -> Flow;
    /// How far the run has got.
    fn progress(&mut self, p: &Progress) -> Flow;
}

/// The in-memory observer: the whole time series, events and step summaries, reserved up front
/// from the duration so that the stepping loop does not allocate (events beyond the estimate of
/// one per [`WalkerModel::EVENT_INTERVAL`] would).
#[derive(Debug, Clone, PartialEq)]
pub struct Recorder<M: WalkerModel = CompassModel> {
    /// The samples.
    pub series: M::Series,
    /// The events.
    pub events: Vec<M::Event>,
    /// The step summaries.
    pub steps: Vec<StepOf<M>>,
}

impl<M: WalkerModel> Default for Recorder<M> {
    fn default() -> Self {
        Self {
            series: M::Series::default(),
            events: Vec::new(),
            steps: Vec::new(),
        }
    }
}

impl<M: WalkerModel> Recorder<M> {
    /// With room for a run of `cfg` (a valid one: [`SimConfig::validate`]; the estimate
    /// saturates for any other).
    pub fn for_config(cfg: &SimConfig) -> Self {
        let n_grid = (cfg.duration / cfg.h).ceil() as usize;
        let est_events = ((cfg.duration / M::EVENT_INTERVAL).ceil() as usize).saturating_add(16);
        let cap = if cfg.record_every == 0 {
            0
        } else {
            (n_grid / cfg.record_every as usize)
                .saturating_add(2)
                .saturating_add(est_events.saturating_mul(2))
        };
        Self {
            series: M::Series::with_capacity(cap),
            events: Vec::with_capacity(est_events),
            steps: Vec::with_capacity(est_events / M::EVENTS_PER_STEP + usize::from(M::EVENTS_PER_STEP > 1)),
        }
    }

    /// The run's result from what was recorded and how it ended.
    pub fn into_result(self, end: RunEnd<M>) -> SimResult<M> {
        SimResult {
            series: self.series,
            events: self.events,
            steps: self.steps,
            outcome: end.outcome,
            t_final: end.t_final,
            x_final: end.x_final,
            mode_final: end.mode_final,
            rk4_steps: end.rk4_steps,
        }
    }
}

impl<M: WalkerModel> RunObserver<M> for Recorder<M> {
    #[inline]
    fn sample(&mut self, s: &M::Sample) -> Flow {
        self.series.push(s);
        Flow::Continue
    }
    #[inline]
    fn event(&mut self, e: &M::Event) -> Flow {
        self.events.push(*e);
        Flow::Continue
    }
    #[inline]
    fn step(&mut self, s: &StepOf<M>) -> Flow {
        self.steps.push(*s);
        Flow::Continue
    }
    #[inline]
    fn progress(&mut self, _p: &Progress) -> Flow {
        Flow::Continue
    }
}

/// A [`Recorder`] that also reports progress to a closure (which may stop the run).
struct Reporting<'a, M: WalkerModel, F: FnMut(&Progress) -> Flow> {
    rec: &'a mut Recorder<M>,
    report: F,
}

impl<M: WalkerModel, F: FnMut(&Progress) -> Flow> RunObserver<M> for Reporting<'_, M, F> {
    #[inline]
    fn sample(&mut self, s: &M::Sample) -> Flow {
        self.rec.sample(s)
    }
    #[inline]
    fn event(&mut self, e: &M::Event) -> Flow {
        self.rec.event(e)
    }
    #[inline]
    fn step(&mut self, s: &StepOf<M>) -> Flow {
        self.rec.step(s)
    }
    #[inline]
    fn progress(&mut self, p: &Progress) -> Flow {
        (self.report)(p)
    }
}

/// An observer with an interrupt poll: `inner`'s calls, and on each progress report (every
/// [`PROGRESS_EVERY`] grid steps) and each sample (a writer's sample costs microseconds, so
/// 4096 of them would be too long to wait) `interrupted` is asked whether to stop.
pub struct Polled<'a, O: ?Sized> {
    /// The observer.
    pub inner: &'a mut O,
    /// The poll.
    pub interrupted: &'a mut dyn FnMut() -> bool,
}

impl<M: WalkerModel, O: RunObserver<M> + ?Sized> RunObserver<M> for Polled<'_, O> {
    #[inline]
    fn sample(&mut self, s: &M::Sample) -> Flow {
        if self.inner.sample(s) == Flow::Stop || (self.interrupted)() {
            Flow::Stop
        } else {
            Flow::Continue
        }
    }
    #[inline]
    fn event(&mut self, e: &M::Event) -> Flow {
        self.inner.event(e)
    }
    #[inline]
    fn step(&mut self, s: &StepOf<M>) -> Flow {
        self.inner.step(s)
    }
    fn progress(&mut self, p: &Progress) -> Flow {
        if self.inner.progress(p) == Flow::Stop || (self.interrupted)() {
            Flow::Stop
        } else {
            Flow::Continue
        }
    }
}

/// How a run ended ([`run_observed`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunEnd<M: WalkerModel = CompassModel> {
    /// Why it ended (for a stopped run: still walking, with the steps so far).
    pub outcome: M::Outcome,
    /// Whether an observer stopped it ([`Flow::Stop`]) before its end.
    pub stopped: bool,
    /// Final time, s.
    pub t_final: f64,
    /// Final state.
    pub x_final: M::State,
    /// Final mode (the compass: the controller's mode index; the kneed biped: its phase).
    pub mode_final: M::Mode,
    /// Integration steps taken.
    pub rk4_steps: u64,
    /// Heel strikes.
    pub heel_strikes: u32,
    /// Events.
    pub events: u64,
    /// Samples handed to the observer.
    pub samples: u64,
}

impl<M: WalkerModel> SimResult<M> {
    /// How the run ended, in the terms of a streamed run ([`run_observed`]).
    pub fn run_end(&self) -> RunEnd<M> {
        RunEnd {
            outcome: self.outcome,
            stopped: false,
            t_final: self.t_final,
            x_final: self.x_final,
            mode_final: self.mode_final,
            rk4_steps: self.rk4_steps,
            heel_strikes: self.steps.len() as u32,
            events: self.events.len() as u64,
            samples: self.series.len() as u64,
        }
    }
}

/// How far a run has got, as [`simulate_with_progress`] reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Simulated time so far, s.
    pub t: f64,
    /// The run's configured duration, s.
    pub duration: f64,
    /// Heel strikes so far.
    pub steps: u32,
    /// Integration steps so far.
    pub rk4_steps: u64,
}

impl Progress {
    /// Simulated time over duration, in `[0, 1]` (`1` for a zero duration).
    pub fn fraction(&self) -> f64 {
        if self.duration > 0.0 {
            (self.t / self.duration).clamp(0.0, 1.0)
        } else {
            1.0
        }
    }
}

/// Grid steps between two progress reports (a power of two): about half a millisecond of wall time
/// at 1 ms steps, so that a progress bar moves smoothly while the report itself (one indirect call
/// per 4096 steps) costs nothing measurable.
pub const PROGRESS_EVERY: u64 = 4096;

/// Simulates from `(t0 = 0, x0)` until the duration, the step limit, a fall or an error, and
/// keeps everything in memory ([`Recorder`]).
///
/// # Errors
/// [`ParamError`] for an invalid configuration or initial state.
pub fn simulate<M: Walker<C>, C>(
    model: &M,
    cfg: &SimConfig,
    ctrl: C,
    x0: &M::State,
) -> Result<SimResult<M>, ParamError> {
    cfg.validate()?;
    let mut rec = Recorder::for_config(cfg);
    let end = run_observed(model, cfg, ctrl, x0, &mut rec)?;
    Ok(rec.into_result(end))
}

/// [`simulate`], calling `progress` every [`PROGRESS_EVERY`] grid steps and once at the end (the
/// same result, bit for bit: the callback only observes).
///
/// # Errors
/// [`ParamError`] for an invalid configuration or initial state (before any report).
pub fn simulate_with_progress<M: Walker<C>, C>(
    model: &M,
    cfg: &SimConfig,
    ctrl: C,
    x0: &M::State,
    progress: &mut dyn FnMut(Progress),
) -> Result<SimResult<M>, ParamError> {
    let (rec, end) = record_reporting(model, cfg, ctrl, x0, |p: &Progress| {
        progress(*p);
        Flow::Continue
    })?;
    Ok(rec.into_result(end))
}

/// [`simulate`] that `interrupted` may stop: it is asked every [`PROGRESS_EVERY`] grid steps
/// (a few milliseconds of work) and at the end; `Ok(None)` when it said yes.
///
/// # Errors
/// [`ParamError`] for an invalid configuration or initial state.
pub fn simulate_interruptible<M: Walker<C>, C>(
    model: &M,
    cfg: &SimConfig,
    ctrl: C,
    x0: &M::State,
    interrupted: &mut dyn FnMut() -> bool,
) -> Result<Option<SimResult<M>>, ParamError> {
    let (rec, end) = record_reporting(model, cfg, ctrl, x0, |_: &Progress| {
        if interrupted() {
            Flow::Stop
        } else {
            Flow::Continue
        }
    })?;
    Ok((!end.stopped).then(|| rec.into_result(end)))
}

/// The run with everything kept in a [`Recorder`] and each progress report handed to `report`,
/// which may stop it: what [`simulate_with_progress`] and [`simulate_interruptible`] share.
fn record_reporting<M: Walker<C>, C>(
    model: &M,
    cfg: &SimConfig,
    ctrl: C,
    x0: &M::State,
    report: impl FnMut(&Progress) -> Flow,
) -> Result<(Recorder<M>, RunEnd<M>), ParamError> {
    cfg.validate()?;
    let mut rec = Recorder::for_config(cfg);
    let end = run_observed(
        model,
        cfg,
        ctrl,
        x0,
        &mut Reporting {
            rec: &mut rec,
            report,
        },
    )?;
    Ok((rec, end))
}

/// The run loop: simulates from `(t0 = 0, x0)` until the duration, the step limit, a fall, an
/// error or an observer's [`Flow::Stop`], handing every sample, event, step and progress report
/// to `obs` (see [`RunObserver`] for the order). Nothing is kept here: memory is the observer's.
///
/// # Errors
/// [`ParamError`] for an invalid configuration or initial state (before any call to `obs`).
pub fn run_observed<M: Walker<C>, C, O: RunObserver<M> + ?Sized>(
    model: &M,
    cfg: &SimConfig,
    ctrl: C,
    x0: &M::State,
    obs: &mut O,
) -> Result<RunEnd<M>, ParamError> {
    let sim = model.start(cfg, ctrl, 0.0, x0)?;
    Ok(run(sim, cfg, obs))
}

fn run<S: Sim, O: RunObserver<S::Model> + ?Sized>(
    mut sim: S,
    cfg: &SimConfig,
    obs: &mut O,
) -> RunEnd<S::Model> {
    let model = *sim.model();
    let record = cfg.record_every > 0;
    let (mut samples, mut events) = (0u64, 0u64);
    let mut stopped = false;
    let walking = |sim: &S| <<S::Model as WalkerModel>::Outcome as WalkOutcome>::walking(sim.steps());
    // `?`-like early exit on an observer's `Stop`.
    macro_rules! feed {
        ($call:expr) => {
            if $call == Flow::Stop {
                stopped = true;
                break walking(&sim);
            }
        };
    }

    let mut acc = StepAcc::<S::Model>::new(&sim.view(false));
    let mut n: u64 = 0;
    // Grid steps until the next recorded sample (a countdown instead of a 64-bit `n % every`).
    let mut to_record = cfg.record_every;
    let report = |sim: &S| Progress {
        t: sim.t(),
        duration: cfg.duration,
        steps: sim.steps(),
        rk4_steps: sim.rk4_steps(),
    };
    let t_end = cfg.duration;
    if record {
        samples += 1;
        stopped = obs.sample(&sim.sample(false, &sim.tag())) == Flow::Stop;
    }
    let outcome = if stopped {
        walking(&sim)
    } else {
        loop {
            if let Some(o) = sim.ended() {
                break o;
            }
            if sim.t() >= t_end - 0.5 * cfg.event_tol {
                break walking(&sim);
            }
            // Only the pre-event sample needs these.
            let before = if record { sim.tag() } else { Default::default() };
            match sim.advance() {
                Advance::Grid => {
                    n += 1;
                    acc.add(&sim.view(false));
                    if n & (PROGRESS_EVERY - 1) == 0 {
                        feed!(obs.progress(&report(&sim)));
                    }
                    if record {
                        to_record -= 1;
                        if to_record == 0 {
                            to_record = cfg.record_every;
                            samples += 1;
                            feed!(obs.sample(&sim.sample(false, &sim.tag())));
                        }
                    }
                }
                Advance::Event(ev) => {
                    let pre = sim.view(true);
                    acc.add(&pre);
                    events += 1;
                    feed!(obs.event(&ev));
                    <S::Model as WalkerModel>::detail_event(&mut acc.detail, &ev, acc.t_start);
                    let mut step_done = false;
                    if ev.is_heel_strike() {
                        feed!(obs.step(&acc.finish(&model, &ev, &pre)));
                        acc = StepAcc::new(&sim.view(false));
                        step_done = true;
                    } else {
                        acc.add(&sim.view(false));
                    }
                    if record {
                        samples += 2;
                        feed!(obs.sample(&sim.sample(true, &before)));
                        feed!(obs.sample(&sim.sample(false, &sim.tag())));
                    }
                    if step_done && cfg.max_steps.is_some_and(|m| sim.steps() >= m) {
                        break walking(&sim);
                    }
                }
                Advance::Ended(o) => {
                    if record {
                        samples += 1;
                        feed!(obs.sample(&sim.sample(false, &sim.tag())));
                    }
                    break o;
                }
            }
        }
    };
    if !stopped && obs.progress(&report(&sim)) == Flow::Stop {
        stopped = true;
    }
    RunEnd {
        outcome,
        stopped,
        t_final: sim.t(),
        x_final: sim.state(),
        mode_final: sim.mode(),
        rk4_steps: sim.rk4_steps(),
        heel_strikes: sim.steps(),
        events,
        samples,
    }
}
