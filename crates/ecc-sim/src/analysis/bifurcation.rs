//! Bifurcation diagrams over one parameter, period-k orbits and their multipliers, and the
//! period doublings located on the parameter.
//!
//! Per parameter value: `transient` steps, then the post-impact states of `window` more steps
//! (section coordinates and step period), and their [`Regime`]. Each value starts from the last
//! state of the value before it that walked (continuation: the branch followed is kept), the
//! first from the scenario's initial state. For parallelism the values are cut into chunks
//! ([`BifurcationConfig::chunk`], [`Chunking`]): the chunk heads continue one another in
//! sequence, the rest of each chunk continues from its head in parallel ([`rows`]). The chunks
//! depend on the number of values only, not on the number of threads, so the diagram is the
//! same with any number of threads.
//!
//! A period doubling `k → 2k` between two consecutive periodic values `p_a`, `p_b` is located by
//! bisection on the parameter of `g(p) = mu(p) + 1`, `mu` the most negative real multiplier of the
//! period-k orbit (a fixed point of the k-fold map `F^k`, found by Newton and continued from the
//! nearer end of the bracket; unstable beyond the doubling, which is why it is found by Newton and
//! not by walking). It is confirmed when `g` changes sign over the bracket: the multiplier crossed
//! −1 there. The answer is independent of the grid of values (to the bisection tolerance), unlike
//! the first value where the diagram shows period 2k.
//!
//! The algorithm is written over a [`Family`] of step maps, so the same code runs on the
//! walkers ([`WalkerFamily`]) and on maps with known answers (the tests' logistic map, with its
//! doublings at `r = 3` and `r = 1 + √6`).

use super::period::{self, Regime};
use super::{fail_text, invalid, step_config, AnalysisError, Control, Study};
use crate::poincare::{self, MapError, Return, SectionPoint};
use crate::walker::{Sim, SimBatch, Walker, WalkerModel};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

/// How long a thread with nothing to walk sleeps before it asks again (a head takes milliseconds).
const WAIT: std::time::Duration = std::time::Duration::from_micros(200);
use nalgebra::{Complex, Matrix3};
use rayon::prelude::*;

/// Why a step of a family's map did not return.
#[derive(Debug, Clone, PartialEq)]
pub enum StepFail {
    /// The walker fell (or did not come back to the section), in words.
    Fell(String),
    /// Stopped by the caller.
    Interrupted,
}

/// A step-to-step map `x_{n+1} = F(x_n)` on the section: a walker under its controller at one
/// set of parameters.
pub trait StepMap: Sync {
    /// The section point to start from (the scenario's initial state, one step walked so that
    /// it is post-impact whatever it was).
    ///
    /// # Errors
    /// [`StepFail`] when that first step falls.
    fn start(&self, stop: &mut dyn FnMut() -> bool) -> Result<SectionPoint, StepFail>;
    /// One step from `x`.
    ///
    /// # Errors
    /// [`StepFail`] when it does not return.
    fn step(&self, x: &SectionPoint, stop: &mut dyn FnMut() -> bool) -> Result<Return, StepFail>;
    /// How many steps [`Self::drive`] walks at a time (1: one by one).
    const BATCH: usize = 1;
    /// Walks every step `src` hands out, each as [`Self::step`] would, as many at a time as the
    /// map allows (the walkers': [`poincare::drive_steps`], in SIMD lanes); by default one by
    /// one.
    fn drive<Src: MapSource<Self>>(src: &mut Src, stop: &mut dyn FnMut() -> bool)
    where
        Self: Sized,
    {
        loop {
            while let Some((tag, i, x)) = src.next() {
                let r = src.map(i).step(&x, stop);
                src.done(tag, r);
            }
            if !src.waiting() {
                return;
            }
            std::thread::sleep(WAIT);
        }
    }
}

/// Steps of maps to walk, for [`StepMap::drive`]: handed out one at a time (tag, which map, from
/// where), told how each ended. A source that answers a step with the next one of the same walk
/// keeps the batch's lanes full.
pub trait MapSource<Mp> {
    /// What the source knows a step by.
    type Tag: Copy;
    /// The next step to start, `None` when there is none now (more may come once a running step
    /// is done).
    fn next(&mut self) -> Option<(Self::Tag, usize, SectionPoint)>;
    /// Map `i` (as named by [`Self::next`]; valid while that step runs).
    fn map(&self, i: usize) -> &Mp;
    /// Step `tag` ended with `r`.
    fn done(&mut self, tag: Self::Tag, r: Result<Return, StepFail>);
    /// Whether steps will come that another thread's work has yet to make ready (asked when
    /// none runs and [`Self::next`] has none: the driver then waits instead of ending).
    fn waiting(&self) -> bool {
        false
    }
}

/// A one-parameter family of step maps.
pub trait Family: Sync {
    /// The map at one parameter value (built once per value, stepped many times).
    type Member: StepMap + Send + Sync;
    /// The map at `p`.
    ///
    /// # Errors
    /// Why `p` is not a valid value, in words.
    fn member(&self, p: f64) -> Result<Self::Member, String>;
}

fn step_fail<O: core::fmt::Display>(e: &MapError<O>) -> StepFail {
    fail_text(e).map_or(StepFail::Interrupted, StepFail::Fell)
}

/// A walker scenario over one of its parameters (a model parameter such as the slope `phi`, or
/// a controller gain such as `lambda`).
#[derive(Debug, Clone)]
pub struct WalkerFamily<S: Study> {
    base: S,
    param: String,
}

impl<S: Study> WalkerFamily<S> {
    /// The family of `base` over `param`.
    ///
    /// # Errors
    /// [`AnalysisError`] when `param` is not a parameter of the scenario.
    pub fn new(base: S, param: &str) -> Result<Self, AnalysisError> {
        let Some(v) = base.param(param) else {
            // with_param names the parameters the scenario has.
            return Err(base.with_param(param, f64::NAN).err().map_or_else(
                || invalid("param", format!("`{param}` is not a parameter of this scenario")),
                AnalysisError::from,
            ));
        };
        base.with_param(param, v)?;
        Ok(Self {
            base,
            param: param.into(),
        })
    }
    /// The parameter.
    pub fn param(&self) -> &str {
        &self.param
    }
    /// The scenario.
    pub fn base(&self) -> &S {
        &self.base
    }
}

/// A walker scenario as a step map.
#[derive(Debug, Clone)]
pub struct WalkerMap<S: Study> {
    /// The scenario.
    pub scenario: S,
    cfg: crate::SimConfig,
}

impl<S: Study> WalkerMap<S> {
    /// The step map of `scenario` (its step size and falls, at most
    /// [`crate::poincare::RETURN_TIME_LIMIT`] per step).
    ///
    /// # Errors
    /// [`AnalysisError::Param`] for invalid integrator settings.
    pub fn new(scenario: S) -> Result<Self, AnalysisError> {
        let cfg = step_config(scenario.sim());
        cfg.validate()?;
        Ok(Self { scenario, cfg })
    }
    /// The integrator settings of one step.
    pub fn config(&self) -> &crate::SimConfig {
        &self.cfg
    }
}

impl<S: Study> StepMap for WalkerMap<S> {
    fn start(&self, stop: &mut dyn FnMut() -> bool) -> Result<SectionPoint, StepFail> {
        let s = &self.scenario;
        let r = poincare::step_from_state(s.model(), s.controller(), &self.cfg, s.x0(), stop)
            .map_err(|e| step_fail(&e))?;
        Ok(<S::Model as WalkerModel>::section_of(&r.post))
    }
    fn step(&self, x: &SectionPoint, stop: &mut dyn FnMut() -> bool) -> Result<Return, StepFail> {
        let s = &self.scenario;
        poincare::return_map_interruptible(s.model(), s.controller(), &self.cfg, x, stop)
            .map_err(|e| step_fail(&e))
    }
    const BATCH: usize = <<<S::Model as Walker<S::Ctrl>>::Sim as Sim>::Batch as SimBatch>::WIDTH;
    fn drive<Src: MapSource<Self>>(src: &mut Src, stop: &mut dyn FnMut() -> bool) {
        let (tag, i, x) = loop {
            match src.next() {
                Some(first) => break first,
                None if src.waiting() => std::thread::sleep(WAIT),
                None => return,
            }
        };
        // The batch runs on the first map's integrator settings; a map with others (not a member
        // of the same family) is stepped on its own.
        let cfg = src.map(i).cfg;
        let mut walk = Walks {
            src,
            cfg,
            first: Some((tag, i, x)),
        };
        poincare::drive_steps(&mut walk, &cfg, stop);
    }
}

/// A [`MapSource`] of walker maps as the [`poincare::StepSource`] of [`poincare::drive_steps`].
struct Walks<'a, S: Study, Src: MapSource<WalkerMap<S>>> {
    src: &'a mut Src,
    cfg: crate::SimConfig,
    /// The step taken from `src` to learn the settings, handed out first.
    first: Option<(Src::Tag, usize, SectionPoint)>,
}

impl<S: Study, Src: MapSource<WalkerMap<S>>> poincare::StepSource<S::Model, S::Ctrl> for Walks<'_, S, Src> {
    type Tag = Src::Tag;
    fn next(&mut self) -> Option<(Self::Tag, S::Model, S::Ctrl, <S::Model as WalkerModel>::State)> {
        loop {
            let (tag, i, x) = match self.first.take() {
                Some(f) => f,
                None => self.src.next()?,
            };
            let m = self.src.map(i);
            if m.cfg == self.cfg {
                let s = &m.scenario;
                return Some((
                    tag,
                    *s.model(),
                    s.controller().clone(),
                    s.model().state_from_section(&x),
                ));
            }
            let r = m.step(&x, &mut || false);
            self.src.done(tag, r);
        }
    }
    fn waiting(&self) -> bool {
        self.src.waiting()
    }
    fn done(
        &mut self,
        tag: Self::Tag,
        r: Result<poincare::StateReturn<<S::Model as WalkerModel>::State>, poincare::MapErrorOf<S::Model>>,
    ) {
        let r = r.map(|r| Return {
            x_next: <S::Model as WalkerModel>::section_of(&r.post),
            period: r.period,
            length: r.length,
        });
        self.src.done(tag, r.map_err(|e| step_fail(&e)));
    }
}

impl<S: Study> Family for WalkerFamily<S> {
    type Member = WalkerMap<S>;
    fn member(&self, p: f64) -> Result<WalkerMap<S>, String> {
        let scenario = self.base.with_param(&self.param, p).map_err(|e| e.to_string())?;
        WalkerMap::new(scenario).map_err(|e| e.to_string())
    }
}

/// Settings of a bifurcation diagram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BifurcationConfig {
    /// Steps walked before the window, per value.
    pub transient: u32,
    /// Steps recorded per value.
    pub window: u32,
    /// Periodicity tolerance on the section (max norm, rad and rad/s).
    pub tol: f64,
    /// The longest period looked for (at most `window / 2`).
    pub max_period: u32,
    /// How the values are cut into chunks: the chunk heads are walked in sequence, the rest of
    /// each chunk in parallel ([`rows`]). A function of the number of values only, so that the
    /// result does not depend on the number of threads.
    pub chunk: Chunking,
    /// Whether to locate the period doublings.
    pub locate: bool,
    /// Settings of the period-k orbits and the bisection.
    pub orbit: OrbitConfig,
}

impl Default for BifurcationConfig {
    fn default() -> Self {
        Self {
            transient: 200,
            window: 64,
            tol: 1e-6,
            max_period: 32,
            chunk: Chunking::Shrinking,
            locate: true,
            orbit: OrbitConfig::default(),
        }
    }
}

/// Settings of a period-k orbit (Newton on `F^k(x) - x`) and of the bisection on the parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbitConfig {
    /// Finite-difference step of the Jacobians.
    pub fd_step: f64,
    /// Newton tolerance on `|F^k(x) - x|`.
    pub tol: f64,
    /// Newton iterations at most.
    pub max_iter: u32,
    /// The bisection stops when the bracket is this narrow (in parameter units).
    pub param_tol: f64,
}

impl Default for OrbitConfig {
    fn default() -> Self {
        Self {
            fd_step: 1e-6,
            tol: 1e-10,
            max_iter: 20,
            param_tol: 1e-7,
        }
    }
}

/// The diagram's record of one parameter value.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// The parameter value.
    pub value: f64,
    /// What happened.
    pub status: RowStatus,
    /// The window's steps (empty unless walking through it).
    pub points: Vec<Return>,
}

/// What happened at one parameter value.
#[derive(Debug, Clone, PartialEq)]
pub enum RowStatus {
    /// Walked through the window.
    Walking(Regime),
    /// Fell in this step (counted from the value's start, transient included).
    Fell {
        /// Steps walked before the fall.
        after: u32,
        /// Why, in words.
        why: String,
    },
    /// The value is not valid for the scenario.
    Invalid(String),
    /// Not computed (stopped by the caller first).
    NotComputed,
}

impl RowStatus {
    /// The regime's period, when periodic.
    pub fn period(&self) -> Option<u32> {
        match self {
            RowStatus::Walking(Regime::Periodic(k)) => Some(*k),
            _ => None,
        }
    }
}

/// A period-k orbit: a fixed point of the k-fold map with its multipliers.
#[derive(Debug, Clone, PartialEq)]
pub struct Orbit {
    /// Steps per period.
    pub k: u32,
    /// Its k post-impact section points, in walking order.
    pub points: Vec<SectionPoint>,
    /// `|F^k(x) - x|_2` at `points[0]`.
    pub residual: f64,
    /// `∇F^k` at `points[0]`, by central differences.
    pub jacobian: Matrix3<f64>,
    /// Its eigenvalues (the orbit's multipliers), by decreasing modulus.
    pub multipliers: [Complex<f64>; 3],
    /// The orbit's duration (k step periods), s.
    pub duration: f64,
}

impl Orbit {
    /// The most negative real multiplier (the one that crosses −1 at a period doubling); `None`
    /// when all are complex.
    pub fn most_negative_real(&self) -> Option<f64> {
        self.multipliers
            .iter()
            .filter(|m| m.im.abs() <= 1e-9 * (1.0 + m.re.abs()))
            .map(|m| m.re)
            .min_by(f64::total_cmp)
    }
    /// Largest multiplier modulus.
    pub fn spectral_radius(&self) -> f64 {
        self.multipliers[0].norm()
    }
}

/// Why no period-k orbit was found.
#[derive(Debug, Clone, PartialEq)]
pub enum OrbitError {
    /// A step of the k-fold map did not return.
    Step(StepFail),
    /// Newton did not converge.
    NoConvergence {
        /// `|F^k(x) - x|` at the last iterate.
        residual: f64,
    },
}

impl core::fmt::Display for OrbitError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            OrbitError::Step(StepFail::Fell(w)) => write!(f, "a step of the orbit did not return: {w}"),
            OrbitError::Step(StepFail::Interrupted) => f.write_str("interrupted"),
            OrbitError::NoConvergence { residual } => {
                write!(f, "Newton did not converge (|F^k(x) - x| = {residual:.3e})")
            }
        }
    }
}

impl From<StepFail> for OrbitError {
    fn from(e: StepFail) -> Self {
        OrbitError::Step(e)
    }
}

/// `F^k(x)`: the k steps and their returns.
fn iterate<M: StepMap + ?Sized>(
    m: &M,
    x: &SectionPoint,
    k: u32,
    stop: &mut dyn FnMut() -> bool,
) -> Result<(SectionPoint, f64, Vec<SectionPoint>), StepFail> {
    let mut y = *x;
    let mut t = 0.0;
    let mut pts = Vec::with_capacity(k as usize);
    for _ in 0..k {
        pts.push(y);
        let r = m.step(&y, stop)?;
        y = r.x_next;
        t += r.period;
    }
    Ok((y, t, pts))
}

fn kfold<M: StepMap + ?Sized>(
    m: &M,
    x: &SectionPoint,
    k: u32,
    stop: &mut dyn FnMut() -> bool,
) -> Result<SectionPoint, StepFail> {
    iterate(m, x, k, stop).map(|r| r.0)
}

/// [`kfold`] from each of `xs`, the walks side by side ([`StepMap::drive`]: a finite-difference
/// Jacobian's columns in the lanes of one batch).
fn kfolds<M: StepMap, const N: usize>(
    m: &M,
    xs: &[SectionPoint; N],
    k: u32,
    stop: &mut dyn FnMut() -> bool,
) -> [Result<SectionPoint, StepFail>; N] {
    let mut src = Chains {
        m,
        x: *xs,
        left: [k; N],
        busy: [false; N],
        fail: core::array::from_fn(|_| None),
    };
    M::drive(&mut src, stop);
    core::array::from_fn(|i| match src.fail[i].take() {
        Some(e) => Err(e),
        None if src.left[i] == 0 => Ok(src.x[i]),
        None => Err(StepFail::Interrupted),
    })
}

/// The source of [`kfolds`]: each walk's state, steps left, and how it failed.
struct Chains<'a, M, const N: usize> {
    m: &'a M,
    x: [SectionPoint; N],
    left: [u32; N],
    busy: [bool; N],
    fail: [Option<StepFail>; N],
}

impl<M: StepMap, const N: usize> MapSource<M> for Chains<'_, M, N> {
    type Tag = usize;
    fn next(&mut self) -> Option<(usize, usize, SectionPoint)> {
        let i = (0..N).find(|&i| !self.busy[i] && self.left[i] > 0 && self.fail[i].is_none())?;
        self.busy[i] = true;
        Some((i, 0, self.x[i]))
    }
    fn map(&self, _: usize) -> &M {
        self.m
    }
    fn done(&mut self, i: usize, r: Result<Return, StepFail>) {
        self.busy[i] = false;
        match r {
            Ok(r) => {
                self.x[i] = r.x_next;
                self.left[i] -= 1;
            }
            Err(e) => self.fail[i] = Some(e),
        }
    }
}

/// The period-k orbit through (near) `guess`: Newton on `F^k(x) - x` with forward-difference
/// Jacobians and halving line search, then `∇F^k` by central differences and its eigenvalues.
/// Unstable orbits are found as well as stable ones.
///
/// # Errors
/// [`OrbitError`] when a step does not return or Newton does not converge.
pub fn periodic_orbit<M: StepMap>(
    m: &M,
    guess: &SectionPoint,
    k: u32,
    cfg: &OrbitConfig,
    stop: &mut dyn FnMut() -> bool,
) -> Result<Orbit, OrbitError> {
    let d = cfg.fd_step;
    let mut x = *guess;
    let mut fx = kfold(m, &x, k, stop)?;
    let mut r = fx - x;
    let mut it = 0;
    while r.norm() >= cfg.tol {
        if it >= cfg.max_iter {
            return Err(OrbitError::NoConvergence { residual: r.norm() });
        }
        it += 1;
        let mut a = Matrix3::zeros();
        let cols = kfolds::<M, 3>(
            m,
            &core::array::from_fn(|c| {
                let mut xp = x;
                xp[c] += d;
                xp
            }),
            k,
            stop,
        );
        for (c, col) in cols.into_iter().enumerate() {
            a.set_column(c, &((col? - fx) / d));
        }
        a -= Matrix3::identity();
        let Some(dx) = a.lu().solve(&(-r)) else {
            return Err(OrbitError::NoConvergence { residual: r.norm() });
        };
        let mut lambda = 1.0;
        let mut accepted = false;
        while lambda >= 1e-3 {
            let xn = x + dx * lambda;
            match kfold(m, &xn, k, stop) {
                Ok(fxn) if (fxn - xn).norm() < r.norm() => {
                    x = xn;
                    fx = fxn;
                    r = fx - x;
                    accepted = true;
                    break;
                }
                Err(StepFail::Interrupted) => return Err(OrbitError::Step(StepFail::Interrupted)),
                _ => lambda *= 0.5,
            }
        }
        if !accepted {
            return Err(OrbitError::NoConvergence { residual: r.norm() });
        }
    }
    let mut j = Matrix3::zeros();
    // Columns in order, each + then -: [x + d e0, x - d e0, x + d e1, ...].
    let cols = kfolds::<M, 6>(
        m,
        &core::array::from_fn(|i| {
            let mut xs = x;
            xs[i / 2] += if i % 2 == 0 { d } else { -d };
            xs
        }),
        k,
        stop,
    );
    let mut cols = cols.into_iter();
    for c in 0..3 {
        let (Some(fp), Some(fm)) = (cols.next(), cols.next()) else {
            unreachable!("six columns")
        };
        j.set_column(c, &((fp? - fm?) / (2.0 * d)));
    }
    let (multipliers, _) = poincare::spectrum(&j);
    let (_, duration, points) = iterate(m, &x, k, stop)?;
    Ok(Orbit {
        k,
        points,
        residual: r.norm(),
        jacobian: j,
        multipliers,
        duration,
    })
}

/// Why [`attractor`] found no cycle.
#[derive(Debug, Clone, PartialEq)]
pub enum CycleError {
    /// Stopped by the caller.
    Interrupted,
    /// The walk fell, is not periodic, or Newton failed, in words.
    NotFound(String),
}

impl core::fmt::Display for CycleError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            CycleError::Interrupted => f.write_str("interrupted"),
            CycleError::NotFound(why) => f.write_str(why),
        }
    }
}

/// The attracting cycle of `m` from its start: `transient` steps, the regime of the next
/// `window`, and (when periodic with period k) the period-k orbit by Newton from the last point.
///
/// # Errors
/// [`CycleError::NotFound`] saying why (the walker fell, the window is not periodic, or Newton
/// failed); [`CycleError::Interrupted`] when `stop` said yes.
pub fn attractor<M: StepMap>(
    m: &M,
    cfg: &BifurcationConfig,
    stop: &mut dyn FnMut() -> bool,
) -> Result<Orbit, CycleError> {
    let fail = |e: StepFail| match e {
        StepFail::Fell(w) => CycleError::NotFound(format!("the walk from the initial state fell: {w}")),
        StepFail::Interrupted => CycleError::Interrupted,
    };
    let mut x = m.start(stop).map_err(fail)?;
    for _ in 0..cfg.transient {
        x = m.step(&x, stop).map_err(fail)?.x_next;
    }
    let mut xs = Vec::with_capacity(cfg.window as usize);
    for _ in 0..cfg.window {
        x = m.step(&x, stop).map_err(fail)?.x_next;
        xs.push(x);
    }
    match period::detect(&xs, cfg.tol, cfg.max_period) {
        Regime::Periodic(k) => periodic_orbit(m, &x, k, &cfg.orbit, stop).map_err(|e| match e {
            OrbitError::Step(StepFail::Interrupted) => CycleError::Interrupted,
            e => CycleError::NotFound(format!("no period-{k} orbit: {e}")),
        }),
        r => Err(CycleError::NotFound(format!(
            "the walk from the initial state is not periodic after {} steps ({r})",
            cfg.transient + cfg.window
        ))),
    }
}

/// A period doubling `k → 2k` found between two values of the diagram.
#[derive(Debug, Clone, PartialEq)]
pub struct Doubling {
    /// The period before (the orbit whose multiplier crosses −1).
    pub k: u32,
    /// Where the multiplier crossed −1: the final bisection bracket when confirmed; otherwise
    /// the two consecutive diagram values with periods `k` and `2k`, or, when the period-k
    /// orbit was followed past them (the walk found period 2k while the period-k orbit was
    /// still stable), the two diagram values it crossed between.
    pub bracket: (f64, f64),
    /// The parameter value located (the middle of the final bisection bracket), when confirmed.
    pub value: Option<f64>,
    /// The most negative real multiplier of the period-k orbit at the two ends of the final
    /// bracket (above and below −1 when confirmed).
    pub multipliers: (f64, f64),
    /// Bisection steps taken.
    pub bisections: u32,
    /// Why not confirmed (empty when confirmed).
    pub note: String,
}

impl Doubling {
    /// Whether the multiplier crossing −1 confirmed it.
    pub fn confirmed(&self) -> bool {
        self.value.is_some()
    }
}

/// A bifurcation diagram.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagram {
    /// One row per value, in the order given.
    pub rows: Vec<Row>,
    /// The period doublings seen, in the order of the values.
    pub doublings: Vec<Doubling>,
    /// Whether every row (and doubling) was computed (false after a stop).
    pub complete: bool,
}

/// The walk of one value from `x` (or from the member's start when `None`).
fn walk_value<F: Family>(
    f: &F,
    value: f64,
    from: Option<SectionPoint>,
    cfg: &BifurcationConfig,
    ctl: &Control,
) -> Row {
    let values = [value];
    let chunks = [(from, &values[..])];
    let next = AtomicUsize::new(0);
    walk_chunks(f, &chunks, None, &next, cfg, ctl, 1)
        .pop()
        .and_then(|(_, mut rows)| rows.pop())
        .unwrap_or_else(|| not_computed(value))
}

/// Walks the chunks taken from `chunks` (the next one not yet begun, by `next`, shared by the
/// threads), each value of a chunk in order from the last state that walked before it in the
/// chunk (`chunks[c].0`, or the scenario's start when none), on up to `slots` lanes: the
/// chunks' rows, with their indices.
///
/// With a `spine`, the chunks' starts are the ends of its heads, walked by whichever thread
/// claims the spine first, on one of its lanes beside the chunks: chunk `c` begins once head `c`
/// has ended (the other threads wait for it).
fn walk_chunks<F: Family>(
    f: &F,
    chunks: &[(Option<SectionPoint>, &[f64])],
    spine: Option<&Spine>,
    next: &AtomicUsize,
    cfg: &BifurcationConfig,
    ctl: &Control,
    slots: usize,
) -> Vec<(usize, Vec<Row>)> {
    let mut src = Chunks {
        f,
        chunks,
        spine,
        next,
        cfg,
        ctl,
        slots: (0..slots.max(1)).map(|_| Slot::Idle).collect(),
        done: Vec::new(),
    };
    F::Member::drive(&mut src, &mut ctl.stopper());
    // After a stop: what a slot had yet to walk is not computed (a spine's heads published as
    // such, so that no thread waits for them).
    for k in 0..src.slots.len() {
        match core::mem::replace(&mut src.slots[k], Slot::Retired) {
            Slot::Chunk { c, mut rows, .. } => {
                rows.extend(src.chunks[c].1[rows.len()..].iter().map(|&v| not_computed(v)));
                src.done.push((c, rows));
            }
            Slot::Spine { j, .. } => {
                if let Some(sp) = src.spine {
                    for &v in &sp.heads[j..] {
                        sp.rows
                            .lock()
                            .unwrap_or_else(std::sync::PoisonError::into_inner)
                            .push((not_computed(v), None));
                        sp.ended.fetch_add(1, Ordering::AcqRel);
                    }
                }
            }
            Slot::Idle | Slot::Retired => {}
        }
    }
    src.done
}

/// The rows of every chunk from what the threads walked: a chunk no thread began (after a stop)
/// is not computed.
fn chunk_rows(
    chunks: &[(Option<SectionPoint>, &[f64])],
    mut walked: Vec<(usize, Vec<Row>)>,
) -> Vec<Vec<Row>> {
    walked.sort_by_key(|(c, _)| *c);
    let mut walked = walked.into_iter().peekable();
    (0..chunks.len())
        .map(|c| match walked.next_if(|(w, _)| *w == c) {
            Some((_, rows)) => rows,
            None => chunks[c].1.iter().map(|&v| not_computed(v)).collect(),
        })
        .collect()
}

/// The source of [`walk_chunks`]: per slot, the chunk it walks and the value in it.
struct Chunks<'a, F: Family> {
    f: &'a F,
    chunks: &'a [(Option<SectionPoint>, &'a [f64])],
    spine: Option<&'a Spine<'a>>,
    next: &'a AtomicUsize,
    cfg: &'a BifurcationConfig,
    ctl: &'a Control<'a>,
    slots: Vec<Slot<F::Member>>,
    done: Vec<(usize, Vec<Row>)>,
}

/// The chunk heads of [`rows`], walked in sequence (each from the end of the head before it) on
/// one lane of the thread that claims them, while the other lanes walk the chunks whose heads
/// have ended: [`skeleton`] overlapped with [`fill`].
struct Spine<'a> {
    heads: &'a [f64],
    claimed: AtomicBool,
    /// Heads ended so far (their rows and ends written before this is raised).
    ended: AtomicUsize,
    /// Per ended head: its row, and the state its chunk starts from.
    rows: Mutex<Vec<(Row, Option<SectionPoint>)>>,
}

/// What one lane of [`Chunks`] does.
enum Slot<Mp> {
    /// Nothing yet: takes the next chunk.
    Idle,
    /// Walking the spine's head `j`, from `last` (the previous head's end; retried from the
    /// scenario's start once, `retried`, when that falls).
    Spine {
        j: usize,
        last: Option<SectionPoint>,
        retried: bool,
        walk: Option<Walk<Mp>>,
    },
    /// Walking chunk `c`: its rows so far, the state the next value starts from, and the value
    /// being walked (`None` between values).
    Chunk {
        c: usize,
        rows: Vec<Row>,
        prev: Option<SectionPoint>,
        walk: Option<Walk<Mp>>,
    },
    /// No chunk left.
    Retired,
}

impl<Mp> Slot<Mp> {
    fn walk_slot(&mut self) -> Option<&mut Option<Walk<Mp>>> {
        match self {
            Slot::Chunk { walk, .. } | Slot::Spine { walk, .. } => Some(walk),
            Slot::Idle | Slot::Retired => None,
        }
    }
    fn walk_mut(&mut self) -> Option<&mut Walk<Mp>> {
        match self {
            Slot::Chunk { walk, .. } | Slot::Spine { walk, .. } => walk.as_mut(),
            Slot::Idle | Slot::Retired => None,
        }
    }
}

/// One value's walk: its map, state, steps so far, recorded window, and whether a step runs.
struct Walk<Mp> {
    member: Mp,
    x: SectionPoint,
    n: u32,
    points: Vec<Return>,
    busy: bool,
}

impl<F: Family> Chunks<'_, F> {
    /// Brings slot `k` to a value ready to step (taking values and chunks as they end), or
    /// retires it. Values that need no step (invalid, fell at the start, stopped) get their rows
    /// here.
    fn ready(&mut self, k: usize) -> bool {
        loop {
            match &mut self.slots[k] {
                Slot::Retired => return false,
                Slot::Idle => {
                    if let Some(sp) = self.spine {
                        // A load first: an idle lane asks every round, and a write each time would
                        // bounce the line between the cores.
                        if !sp.claimed.load(Ordering::Acquire) && !sp.claimed.swap(true, Ordering::AcqRel) {
                            self.slots[k] = Slot::Spine {
                                j: 0,
                                last: None,
                                retried: false,
                                walk: None,
                            };
                            continue;
                        }
                    }
                    if self.spine_waits() {
                        return false;
                    }
                    let Some((c, start)) = self.take_chunk() else {
                        return false;
                    };
                    self.slots[k] = match self.chunks.get(c) {
                        Some((_, values)) => Slot::Chunk {
                            c,
                            rows: Vec::with_capacity(values.len()),
                            prev: start,
                            walk: None,
                        },
                        None => Slot::Retired,
                    };
                }
                Slot::Spine {
                    j,
                    last,
                    retried,
                    walk,
                } => {
                    if let Some(w) = walk {
                        return !w.busy;
                    }
                    let sp = self.spine.expect("a spine slot has a spine");
                    let Some(&value) = sp.heads.get(*j) else {
                        self.slots[k] = Slot::Idle;
                        continue;
                    };
                    let from = if *retried { None } else { *last };
                    match self.begin(value, from) {
                        Ok(w) => {
                            if let Some(slot) = self.slots[k].walk_slot() {
                                *slot = Some(w);
                            }
                        }
                        Err(row) => self.end_head(k, row),
                    }
                }
                Slot::Chunk { c, rows, prev, walk } => {
                    if let Some(w) = walk {
                        return !w.busy;
                    }
                    let values = self.chunks[*c].1;
                    let Some(&value) = values.get(rows.len()) else {
                        let (c, rows) = (*c, core::mem::take(rows));
                        self.done.push((c, rows));
                        self.slots[k] = Slot::Idle;
                        continue;
                    };
                    let from = *prev;
                    match self.begin(value, from) {
                        Ok(w) => {
                            if let Some(slot) = self.slots[k].walk_slot() {
                                *slot = Some(w);
                            }
                        }
                        Err(row) => {
                            if let Slot::Chunk { rows, .. } = &mut self.slots[k] {
                                rows.push(row);
                            }
                            (self.ctl.progress)(1);
                        }
                    }
                }
            }
        }
    }

    /// The walk of `value` from `from` (the member's start when `None`), or its row when it
    /// needs no step (stopped, invalid, fell at the start).
    fn begin(&self, value: f64, from: Option<SectionPoint>) -> Result<Walk<F::Member>, Row> {
        let row = |status| Row {
            value,
            status,
            points: Vec::new(),
        };
        if (self.ctl.stop)() {
            return Err(not_computed(value));
        }
        let m = self.f.member(value).map_err(|why| row(RowStatus::Invalid(why)))?;
        let x = match from {
            Some(x) => x,
            None => m.start(&mut self.ctl.stopper()).map_err(|e| row(fell(0, e)))?,
        };
        Ok(Walk {
            member: m,
            x,
            n: 0,
            points: Vec::with_capacity(self.cfg.window as usize),
            busy: false,
        })
    }

    /// Whether this thread's idle lanes leave the chunks to others for now: while it walks the
    /// heads, until enough chunks are ready to fill all of its idle lanes at once. Its heads are
    /// then walked alone, at the speed of a walker on its own (twice a lane's,
    /// [`crate::hybrid::HybridLanes`]), so the heads end, and the chunks open, twice as fast
    /// while the other threads' lanes fill: the start-up of the diagram, when few chunks are
    /// open, is what bounds its scaling over threads. One thread alone gathers its lanes' worth
    /// of chunks the same way before it walks them beside the heads.
    fn spine_waits(&self) -> bool {
        let Some(sp) = self.spine else {
            return false;
        };
        if !self.slots.iter().any(|s| matches!(s, Slot::Spine { .. })) {
            return false;
        }
        let idle = self.slots.iter().filter(|s| matches!(s, Slot::Idle)).count();
        let ready = sp
            .ended
            .load(Ordering::Acquire)
            .min(self.chunks.len())
            .saturating_sub(self.next.load(Ordering::Acquire));
        ready < idle
    }

    /// The next chunk not yet begun whose start is known, and its start (`None` when there is
    /// none now: all begun, or the next one's head has not ended yet).
    fn take_chunk(&self) -> Option<(usize, Option<SectionPoint>)> {
        loop {
            let c = self.next.load(Ordering::Acquire);
            if c >= self.chunks.len() {
                // Past the end: the slot retires.
                return Some((c, None));
            }
            let start = match self.spine {
                None => self.chunks[c].0,
                Some(sp) => {
                    if c >= sp.ended.load(Ordering::Acquire) {
                        return None;
                    }
                    sp.rows.lock().unwrap_or_else(std::sync::PoisonError::into_inner)[c].1
                }
            };
            if self
                .next
                .compare_exchange(c, c + 1, Ordering::AcqRel, Ordering::Acquire)
                .is_ok()
            {
                return Some((c, start));
            }
        }
    }

    /// Head `j` of spine slot `k` ended with `row`: retried from the scenario's start when it fell
    /// from the previous head's end, else published (its chunk may begin) and the next head is
    /// up.
    fn end_head(&mut self, k: usize, row: Row) {
        let Slot::Spine {
            j,
            last,
            retried,
            walk,
        } = &mut self.slots[k]
        else {
            return;
        };
        *walk = None;
        if !*retried && last.is_some() && matches!(row.status, RowStatus::Fell { .. }) {
            *retried = true;
            return;
        }
        let end = row.points.last().map(|p| p.x_next);
        if end.is_some() {
            *last = end;
        }
        (*j, *retried) = (*j + 1, false);
        let sp = self.spine.expect("a spine slot has a spine");
        sp.rows
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .push((row, end));
        sp.ended.fetch_add(1, Ordering::AcqRel);
        (self.ctl.progress)(1);
    }

    /// Ends slot `k`'s value with `status` (its window in `points`).
    fn finish(&mut self, k: usize, status: Option<RowStatus>) {
        let (value, w) = match &mut self.slots[k] {
            Slot::Chunk { c, rows, walk, .. } => match walk.take() {
                Some(w) => (self.chunks[*c].1[rows.len()], w),
                None => return,
            },
            Slot::Spine { j, walk, .. } => match (walk.take(), self.spine) {
                (Some(w), Some(sp)) => (sp.heads[*j], w),
                _ => return,
            },
            Slot::Idle | Slot::Retired => return,
        };
        let row = match status {
            Some(status) => Row {
                value,
                status,
                points: Vec::new(),
            },
            None => {
                let xs: Vec<SectionPoint> = w.points.iter().map(|r| r.x_next).collect();
                Row {
                    value,
                    status: RowStatus::Walking(period::detect(&xs, self.cfg.tol, self.cfg.max_period)),
                    points: w.points,
                }
            }
        };
        match &mut self.slots[k] {
            Slot::Chunk { rows, prev, .. } => {
                if let Some(p) = row.points.last() {
                    *prev = Some(p.x_next);
                }
                rows.push(row);
                (self.ctl.progress)(1);
            }
            _ => self.end_head(k, row),
        }
    }
}

/// The status of a value whose step `after` did not return.
fn fell(after: u32, e: StepFail) -> RowStatus {
    match e {
        StepFail::Fell(why) => RowStatus::Fell { after, why },
        StepFail::Interrupted => RowStatus::NotComputed,
    }
}

impl<F: Family> MapSource<F::Member> for Chunks<'_, F> {
    type Tag = usize;
    fn next(&mut self) -> Option<(usize, usize, SectionPoint)> {
        for k in 0..self.slots.len() {
            if self.ready(k) {
                if let Some(w) = self.slots[k].walk_mut() {
                    w.busy = true;
                    return Some((k, k, w.x));
                }
            }
        }
        None
    }
    fn waiting(&self) -> bool {
        // A chunk whose head another thread has yet to end.
        self.spine.is_some_and(|sp| {
            self.next.load(Ordering::Acquire) < self.chunks.len()
                && sp.ended.load(Ordering::Acquire) < sp.heads.len()
        })
    }
    fn map(&self, i: usize) -> &F::Member {
        match &self.slots[i] {
            Slot::Chunk { walk: Some(w), .. } | Slot::Spine { walk: Some(w), .. } => &w.member,
            _ => unreachable!("map {i} is asked for only while its step runs"),
        }
    }
    fn done(&mut self, k: usize, r: Result<Return, StepFail>) {
        let Some(w) = self.slots[k].walk_mut() else {
            return;
        };
        w.busy = false;
        let n = w.n;
        match r {
            Ok(r) => {
                w.x = r.x_next;
                w.n += 1;
                if n >= self.cfg.transient {
                    w.points.push(r);
                }
                if w.n == self.cfg.transient + self.cfg.window {
                    self.finish(k, None);
                }
            }
            Err(e) => self.finish(k, Some(fell(n, e))),
        }
    }
}

/// How the values of a diagram are cut into chunks of consecutive values ([`rows`]).
///
/// The work has a sequential path: the heads, walked one after the other, and after head `c`
/// the rest of chunk `c`, walked in order. With chunks of `s` values out of `n` that path is
/// about `n / s + s` values long, shortest at `s = √n`; the rest is packed onto the lanes, and
/// chunks of one length pack badly when their number is just above a multiple of the lanes
/// (400 values in 25 chunks of 16 on 8 lanes: 62 value-walks long against an ideal of 50).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Chunking {
    /// Each chunk `⌈√r⌉` values long, `r` the values not yet in a chunk: long chunks first (their
    /// heads end first), short ones last, which fill the lanes the long ones leave idle at the
    /// end, on any number of lanes. 400 values: 35 chunks of 20, 20, 19, … 2, 2; their sequential
    /// path 36 value-walks, and 102 / 55 / 41 / 36 on 4 / 8 / 12 / 16 lanes against 107 / 62 /
    /// 47 / 40 for chunks of 16 (a schedule of unit-cost values, one lane walking the heads).
    Shrinking,
    /// Chunks of this many values (the last one shorter).
    Fixed(usize),
}

impl Chunking {
    /// The lengths of the chunks of `n` values, in order (empty for none).
    #[must_use]
    pub fn lengths(self, n: usize) -> Vec<usize> {
        let mut out = Vec::new();
        let mut left = n;
        while left > 0 {
            let s = match self {
                Self::Fixed(s) => s.max(1),
                Self::Shrinking => {
                    let r = left.isqrt();
                    if r * r < left {
                        r + 1
                    } else {
                        r
                    }
                }
            }
            .min(left);
            out.push(s);
            left -= s;
        }
        out
    }
}

/// Checks the settings and values.
///
/// # Errors
/// [`AnalysisError::Invalid`] naming the setting.
pub fn check(cfg: &BifurcationConfig, values: &[f64]) -> Result<(), AnalysisError> {
    if values.is_empty() || values.iter().any(|v| !v.is_finite()) {
        return Err(invalid("values", "at least one value, all finite"));
    }
    if cfg.window < 2 {
        return Err(invalid("window", "at least 2 recorded steps"));
    }
    if !(cfg.tol.is_finite() && cfg.tol > 0.0) {
        return Err(invalid("tol", "a positive number"));
    }
    if cfg.chunk == Chunking::Fixed(0) {
        return Err(invalid("chunk", "at least 1 value per chunk"));
    }
    let o = &cfg.orbit;
    if !(o.fd_step > 0.0 && o.fd_step < 0.1 && o.tol > 0.0 && o.param_tol > 0.0) {
        return Err(invalid(
            "orbit",
            "fd_step in (0, 0.1), tol and param_tol positive",
        ));
    }
    Ok(())
}

/// The first value of every chunk (`heads`), walked in sequence: each from the last state of
/// the previous head that walked (a continuation in steps of one chunk), retried from the
/// scenario's initial state when that falls. Sequential: the spine that makes the chunks
/// continue one another, one value per chunk of the diagram's work.
pub fn skeleton<F: Family>(f: &F, heads: &[f64], cfg: &BifurcationConfig, ctl: &Control) -> Vec<Row> {
    let mut last: Option<SectionPoint> = None;
    heads
        .iter()
        .map(|&v| {
            let mut row = if (ctl.stop)() {
                not_computed(v)
            } else {
                walk_value(f, v, last, cfg, ctl)
            };
            if last.is_some() && matches!(row.status, RowStatus::Fell { .. }) {
                row = walk_value(f, v, None, cfg, ctl);
            }
            if let Some(p) = row.points.last() {
                last = Some(p.x_next);
            }
            (ctl.progress)(1);
            row
        })
        .collect()
}

fn not_computed(value: f64) -> Row {
    Row {
        value,
        status: RowStatus::NotComputed,
        points: Vec::new(),
    }
}

/// The rest of each chunk, in parallel over the chunks: chunk `c` walks its values in order,
/// each from the last state that walked before it in the chunk (from `chunks[c].0`, the state
/// its head ended in, at first; the scenario's initial state when there is none).
///
/// Each thread walks [`StepMap::BATCH`] chunks side by side (their steps in the lanes of the
/// batch path, [`StepMap::drive`]), and takes the next chunk not yet begun whenever one of its
/// chunks ends, so the lanes stay full to the end. Which thread and lane
/// walk a chunk changes nothing in its rows: they depend on the chunk's start and values only.
pub fn fill<F: Family>(
    f: &F,
    chunks: &[(Option<SectionPoint>, &[f64])],
    cfg: &BifurcationConfig,
    ctl: &Control,
) -> Vec<Vec<Row>> {
    let (workers, slots) = shares::<F>(chunks.len());
    let next = AtomicUsize::new(0);
    let walked: Vec<(usize, Vec<Row>)> = (0..workers)
        .into_par_iter()
        .flat_map_iter(|_| walk_chunks(f, chunks, None, &next, cfg, ctl, slots))
        .collect();
    chunk_rows(chunks, walked)
}

/// How `walks` sequences are shared: threads (rayon's, one per walk at most) and lanes per
/// thread (the batch's width at most). Cores first: a thread's lanes cost nearly as much half
/// empty as full, so fewer lanes on more threads is the faster share.
fn shares<F: Family>(walks: usize) -> (usize, usize) {
    let workers = rayon::current_num_threads().min(walks).max(1);
    let slots = F::Member::BATCH.max(1).min(walks.div_ceil(workers)).max(1);
    (workers, slots)
}

/// The rows of the diagram of `f` over `values` (no doublings): the chunk heads in sequence
/// ([`skeleton`]'s rows) and the rest of every chunk in parallel ([`fill`]'s), the heads on one
/// lane beside the chunks, a chunk begun as soon as its head has ended. The heads' thread walks
/// them alone until it has chunks for all of its lanes (twice as fast as in company: the
/// chunks open sooner while the other threads fill their lanes). Each value continues
/// from the value before it, but at the chunk heads, which continue from the previous head:
/// the branch followed is kept along the whole diagram, and the rows do not depend on the number
/// of threads (nor on which thread or lane walks what).
///
/// # Errors
/// [`AnalysisError`] for invalid settings only.
pub fn rows<F: Family>(
    f: &F,
    values: &[f64],
    cfg: &BifurcationConfig,
    ctl: &Control,
) -> Result<Vec<Row>, AnalysisError> {
    check(cfg, values)?;
    let mut heads = Vec::new();
    let mut chunks: Vec<(Option<SectionPoint>, &[f64])> = Vec::new();
    let mut left = values;
    for len in cfg.chunk.lengths(values.len()) {
        let (c, r) = left.split_at(len);
        heads.push(c[0]);
        chunks.push((None, &c[1..]));
        left = r;
    }
    let spine = Spine {
        heads: &heads,
        claimed: AtomicBool::new(false),
        ended: AtomicUsize::new(0),
        rows: Mutex::new(Vec::with_capacity(heads.len())),
    };
    // The spine walks on one lane beside the chunks.
    let (workers, slots) = shares::<F>(chunks.len() + 1);
    let next = AtomicUsize::new(0);
    let walked: Vec<(usize, Vec<Row>)> = (0..workers)
        .into_par_iter()
        .flat_map_iter(|_| walk_chunks(f, &chunks, Some(&spine), &next, cfg, ctl, slots))
        .collect();
    let rest = chunk_rows(&chunks, walked);
    let mut sk: Vec<Row> = spine
        .rows
        .into_inner()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
        .into_iter()
        .map(|(h, _)| h)
        .collect();
    sk.extend(heads[sk.len()..].iter().map(|&v| not_computed(v)));
    Ok(sk
        .into_iter()
        .zip(rest)
        .flat_map(|(h, r)| core::iter::once(h).chain(r))
        .collect())
}

/// Every period doubling seen in `rows` (consecutive periodic values with periods `k` and
/// `2k`), located and confirmed (in parallel over the doublings) unless `cfg.locate` is false.
pub fn doublings<F: Family>(f: &F, rows: &[Row], cfg: &BifurcationConfig, ctl: &Control) -> Vec<Doubling> {
    let brackets = brackets(rows);
    if cfg.locate {
        brackets
            .par_iter()
            .map(|&(a, b)| locate(f, rows, a, b, &cfg.orbit, &mut ctl.stopper()))
            .collect()
    } else {
        brackets
            .iter()
            .map(|&(a, b)| Doubling {
                k: rows[a].status.period().unwrap_or(0),
                bracket: (rows[a].value, rows[b].value),
                value: None,
                multipliers: (f64::NAN, f64::NAN),
                bisections: 0,
                note: "not located (locate = false)".into(),
            })
            .collect()
    }
}

/// The bifurcation diagram of `f` over `values`: [`rows`], then [`doublings`].
///
/// # Errors
/// [`AnalysisError`] for invalid settings only: falls, invalid values and a stop are in the
/// diagram.
pub fn diagram<F: Family>(
    f: &F,
    values: &[f64],
    cfg: &BifurcationConfig,
    ctl: &Control,
) -> Result<Diagram, AnalysisError> {
    let rows = rows(f, values, cfg, ctl)?;
    let mut complete = rows.iter().all(|r| r.status != RowStatus::NotComputed);
    let doublings = doublings(f, &rows, cfg, ctl);
    if doublings.iter().any(|d| d.note == "interrupted") {
        complete = false;
    }
    Ok(Diagram {
        rows,
        doublings,
        complete,
    })
}

/// Index pairs of consecutive periodic rows with periods `k` and `2k` (unsettled or aperiodic
/// rows between them are passed over: the slow convergence near the doubling itself).
fn brackets(rows: &[Row]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut last: Option<usize> = None;
    for (i, r) in rows.iter().enumerate() {
        match &r.status {
            RowStatus::Walking(Regime::Periodic(k)) => {
                if let Some(a) = last {
                    if rows[a].status.period().map(|ka| 2 * ka) == Some(*k) {
                        out.push((a, i));
                    }
                }
                last = Some(i);
            }
            // Near a doubling the window may not have settled, or look aperiodic for a value or
            // two: pass over them (the multiplier decides).
            RowStatus::Walking(Regime::Unsettled | Regime::Aperiodic) => {}
            _ => last = None,
        }
    }
    out
}

/// Locates the doubling between rows `a` (period k) and `b` (period 2k).
/// Rows past a bracket that [`locate`] follows the period-k orbit through, at most, when its
/// multiplier has not crossed −1 yet at the bracket's end.
const MAX_SCAN: usize = 64;

fn locate<F: Family>(
    f: &F,
    rows: &[Row],
    ia: usize,
    ib: usize,
    cfg: &OrbitConfig,
    stop: &mut dyn FnMut() -> bool,
) -> Doubling {
    let (a, b) = (&rows[ia], &rows[ib]);
    let k = a.status.period().unwrap_or(1);
    let mut d = Doubling {
        k,
        bracket: (a.value, b.value),
        value: None,
        multipliers: (f64::NAN, f64::NAN),
        bisections: 0,
        note: String::new(),
    };
    let fail = |mut d: Doubling, why: String| {
        d.note = why;
        d
    };
    // g(p) = mu(p) + 1 of the period-k orbit continued from `guess`.
    let eval = |p: f64,
                guess: &SectionPoint,
                stop: &mut dyn FnMut() -> bool|
     -> Result<(f64, SectionPoint), String> {
        let m = f.member(p)?;
        let o = periodic_orbit(&m, guess, k, cfg, stop).map_err(|e| match e {
            OrbitError::Step(StepFail::Interrupted) => "interrupted".to_string(),
            e => format!("no period-{k} orbit at {p}: {e}"),
        })?;
        let mu = o
            .most_negative_real()
            .ok_or_else(|| format!("the period-{k} orbit at {p} has no real multiplier"))?;
        Ok((mu, o.points[0]))
    };
    let Some(start) = a.points.last().map(|r| r.x_next) else {
        return fail(d, "no points at the lower value".into());
    };
    let (mut pa, mut pb) = (a.value, b.value);
    let (mu_a, mut xa) = match eval(pa, &start, stop) {
        Ok(v) => v,
        Err(e) => return fail(d, e),
    };
    let (mut mu_b, mut xb) = match eval(pb, &xa, stop) {
        Ok(v) => v,
        Err(e) => return fail(d, e),
    };
    // The walk may find the period-2k orbit before the period-k one loses its stability (both
    // stable over a range: the walk's start decides which it settles on). Then follow the
    // period-k orbit along the next values the walk saw period 2k (or not settled) at, until its
    // multiplier crosses -1.
    let (mut ra, mut mu_ra, mut x_ra) = (pa, mu_a, xa);
    let mut r = ib;
    while mu_a > -1.0 && mu_b >= -1.0 && r + 1 < rows.len() && r < ib + MAX_SCAN {
        let next = &rows[r + 1];
        let along = match next.status {
            RowStatus::Walking(Regime::Periodic(p)) => p == 2 * k,
            RowStatus::Walking(_) => true,
            _ => false,
        };
        if !along {
            break;
        }
        (ra, mu_ra, x_ra) = (pb, mu_b, xb);
        r += 1;
        pb = next.value;
        (mu_b, xb) = match eval(pb, &x_ra, stop) {
            Ok(v) => v,
            Err(e) => return fail(d, e),
        };
    }
    // Followed past the bracket to a crossing: bisect between the last two values followed.
    let mu_a = if r != ib && mu_b < -1.0 {
        pa = ra;
        xa = x_ra;
        d.bracket = (pa, pb);
        mu_ra
    } else {
        mu_a
    };
    d.multipliers = (mu_a, mu_b);
    if !(mu_a > -1.0 && mu_b < -1.0) {
        return fail(
            d,
            format!("the period-{k} orbit's multiplier does not cross -1 over the bracket ({mu_a:.6} -> {mu_b:.6})"),
        );
    }
    let (mut ma, mut mb) = (mu_a, mu_b);
    while (pb - pa).abs() > cfg.param_tol {
        let pm = 0.5 * (pa + pb);
        // Continue from the stable end's orbit: Newton's start is then on the branch whatever
        // side of the doubling `pm` lies on.
        match eval(pm, &xa, stop) {
            Ok((mu, x)) if mu > -1.0 => {
                pa = pm;
                ma = mu;
                xa = x;
            }
            Ok((mu, _)) => {
                pb = pm;
                mb = mu;
            }
            Err(e) => return fail(d, e),
        }
        d.bisections += 1;
    }
    d.bracket = (pa, pb);
    d.multipliers = (ma, mb);
    d.value = Some(0.5 * (pa + pb));
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The logistic map `x -> r x (1 - x)` in the first section coordinate (the others map to 0,
    /// multipliers 0), leaving [0, 1] as a fall.
    struct Logistic;
    struct LogisticAt(f64);
    impl Family for Logistic {
        type Member = LogisticAt;
        fn member(&self, r: f64) -> Result<LogisticAt, String> {
            if (0.0..=4.0).contains(&r) {
                Ok(LogisticAt(r))
            } else {
                Err(format!("r = {r} outside [0, 4]"))
            }
        }
    }
    impl StepMap for LogisticAt {
        fn start(&self, _: &mut dyn FnMut() -> bool) -> Result<SectionPoint, StepFail> {
            Ok(SectionPoint::new(0.3, 0.0, 0.0))
        }
        fn step(&self, x: &SectionPoint, _: &mut dyn FnMut() -> bool) -> Result<Return, StepFail> {
            let r = self.0;
            let y = r * x[0] * (1.0 - x[0]);
            if !(0.0..=1.0).contains(&y) {
                return Err(StepFail::Fell("left [0, 1]".into()));
            }
            Ok(Return {
                x_next: SectionPoint::new(y, 0.0, 0.0),
                period: 1.0,
                length: 0.0,
            })
        }
    }

    #[test]
    fn logistic_doublings_at_3_and_1_plus_sqrt6() {
        let values = super::super::linspace("r", 2.8, 3.56, 153).unwrap();
        let cfg = BifurcationConfig {
            transient: 3000,
            window: 64,
            tol: 1e-7,
            ..Default::default()
        };
        let d = diagram(&Logistic, &values, &cfg, &Control::none()).unwrap();
        assert!(d.complete);
        let found: Vec<(u32, f64)> = d
            .doublings
            .iter()
            .map(|x| (x.k, x.value.expect("confirmed")))
            .collect();
        assert_eq!(found.len(), 3, "{found:?}");
        assert_eq!(found[0].0, 1);
        assert!((found[0].1 - 3.0).abs() < 1e-6, "{found:?}");
        assert_eq!(found[1].0, 2);
        assert!((found[1].1 - (1.0 + 6f64.sqrt())).abs() < 1e-6, "{found:?}");
        // The third (period 4 -> 8) at r = 3.544090359...
        assert_eq!(found[2].0, 4);
        assert!((found[2].1 - 3.544_090_359).abs() < 1e-5, "{found:?}");
        for x in &d.doublings {
            assert!(x.multipliers.0 > -1.0 && x.multipliers.1 < -1.0);
        }
    }

    #[test]
    fn logistic_period2_orbit_is_a_fixed_point_of_the_twice_iterated_map() {
        let r = 3.3;
        let o = periodic_orbit(
            &LogisticAt(r),
            &SectionPoint::new(0.5, 0.0, 0.0),
            2,
            &OrbitConfig::default(),
            &mut || false,
        )
        .unwrap();
        // The period-2 points of the logistic map: (r + 1 ± sqrt((r - 3)(r + 1))) / (2 r).
        let s = ((r - 3.0) * (r + 1.0)).sqrt();
        let mut want = [(r + 1.0 - s) / (2.0 * r), (r + 1.0 + s) / (2.0 * r)];
        let mut got = [o.points[0][0], o.points[1][0]];
        want.sort_by(f64::total_cmp);
        got.sort_by(f64::total_cmp);
        assert!(
            (got[0] - want[0]).abs() < 1e-9 && (got[1] - want[1]).abs() < 1e-9,
            "{got:?} vs {want:?}"
        );
        // Its multiplier -r^2 + 2 r + 4.
        let mu = o.most_negative_real().unwrap();
        assert!((mu - (-r * r + 2.0 * r + 4.0)).abs() < 1e-6, "{mu}");
    }

    /// The lengths of a unit-cost schedule of the chunks on `lanes` lanes, one of them walking
    /// the heads in sequence first (head `c` ends at time `c + 1`), each chunk's rest taken by
    /// the lane free first once its head has ended: the model behind [`Chunking`]'s numbers.
    fn makespan(lengths: &[usize], lanes: usize) -> usize {
        let mut free = vec![0; lanes];
        free[lanes - 1] = lengths.len();
        for (c, &len) in lengths.iter().enumerate() {
            let k = (0..lanes).min_by_key(|&k| free[k]).unwrap();
            free[k] = free[k].max(c + 1) + len - 1;
        }
        free.into_iter().max().unwrap()
    }

    /// The length, in half units, of [`rows`]' schedule of unit-cost values on `threads`
    /// threads of `lanes` lanes: thread 0 walks the heads on one of its lanes, the others take
    /// each chunk once its head has ended, a value takes a unit on a lane in company and half a
    /// unit on a thread's only busy lane (a walker alone, [`crate::hybrid::HybridLanes`]). With
    /// `gather`, the heads' thread leaves the chunks to the others until enough are ready to
    /// fill its idle lanes ([`Chunks::spine_waits`]); without, it takes them as they come.
    fn schedule(lengths: &[usize], threads: usize, lanes: usize, gather: bool) -> usize {
        // Per lane: `None` idle, or (chunk, values left after the one walked, half units left of
        // it); the heads' lane is chunk `usize::MAX`.
        let mut lane: Vec<Vec<Option<(usize, usize, usize)>>> = vec![vec![None; lanes]; threads];
        lane[0][0] = Some((usize::MAX, lengths.len() - 1, 2));
        let (mut ended, mut next, mut ticks) = (0, 0, 0);
        loop {
            for th in &mut lane {
                let heads = th.iter().any(|l| matches!(l, Some((usize::MAX, ..))));
                for k in 0..lanes {
                    let idle = th.iter().filter(|l| l.is_none()).count();
                    if th[k].is_some() || (gather && heads && ended - next < idle) {
                        continue;
                    }
                    // A chunk's rest, once its head has ended (a chunk of one value has none).
                    while next < ended && lengths[next] == 1 {
                        next += 1;
                    }
                    if next < ended {
                        th[k] = Some((next, lengths[next] - 2, 2));
                        next += 1;
                    }
                }
            }
            if next == lengths.len() && lane.iter().flatten().all(Option::is_none) {
                return ticks;
            }
            ticks += 1;
            for th in &mut lane {
                let speed = if th.iter().flatten().count() == 1 { 2 } else { 1 };
                for l in th.iter_mut() {
                    let Some((c, left, work)) = l else { continue };
                    *work = work.saturating_sub(speed);
                    if *work == 0 {
                        if *c == usize::MAX {
                            ended += 1;
                        }
                        *l = if *left == 0 {
                            None
                        } else {
                            Some((*c, *left - 1, 2))
                        };
                    }
                }
            }
        }
    }

    /// Walking the heads alone while the other threads fill their lanes shortens the schedule
    /// on any number of threads; on 1 and 2 threads of 4 lanes (this host) from 102 and 55 units
    /// (1.85x) to 101 and 52.5 (1.92x).
    #[test]
    fn heads_walked_alone_shorten_the_schedule() {
        let l = Chunking::Shrinking.lengths(400);
        // Before: every value a unit, the chunks taken as they come (`makespan`).
        assert_eq!(makespan(&l, 4), 102);
        assert_eq!(makespan(&l, 8), 55);
        let got: Vec<_> = (1..=2).map(|t| schedule(&l, t, 4, true)).collect();
        assert_eq!(got, [202, 105]);
        for threads in 1..=16 {
            for n in [50, 400, 3000] {
                let l = Chunking::Shrinking.lengths(n);
                let (gather, greedy) = (schedule(&l, threads, 4, true), schedule(&l, threads, 4, false));
                assert!(
                    gather <= greedy,
                    "{threads} threads, {n} values: {gather} > {greedy}"
                );
                // Never below the work's bound: a thread walks at most four half units a tick
                // (four lanes in company, or two alone).
                assert!(gather * threads * 4 >= 2 * n, "{threads} threads, {n} values");
            }
        }
    }

    #[test]
    fn shrinking_chunks_are_the_ceiling_root_of_what_is_left_and_cover_the_values() {
        for n in 0..3000 {
            let l = Chunking::Shrinking.lengths(n);
            assert_eq!(l.iter().sum::<usize>(), n);
            let mut left = n;
            for &s in &l {
                // The least s with s^2 >= left.
                assert!(s * s >= left && (s - 1) * (s - 1) < left, "n {n}: {s} of {left}");
                left -= s;
            }
            assert!(l.windows(2).all(|w| w[0] >= w[1]), "n {n}: {l:?}");
            let f = Chunking::Fixed(16).lengths(n);
            assert_eq!(f.len(), n.div_ceil(16));
            assert!(f.iter().rev().skip(1).all(|&s| s == 16) && f.iter().sum::<usize>() == n);
        }
        assert_eq!(Chunking::Shrinking.lengths(400)[..4], [20, 20, 19, 19]);
        assert_eq!(Chunking::Shrinking.lengths(400).len(), 35);
        // The numbers of the doc: shorter schedules than chunks of 16 on any number of lanes.
        let shrinking = Chunking::Shrinking.lengths(400);
        let fixed = Chunking::Fixed(16).lengths(400);
        let got: Vec<_> = [4, 8, 12, 16]
            .map(|l| (makespan(&shrinking, l), makespan(&fixed, l)))
            .into();
        assert_eq!(got, [(102, 107), (55, 62), (41, 47), (36, 40)]);
        for lanes in 2..64 {
            assert!(
                makespan(&shrinking, lanes) <= makespan(&fixed, lanes),
                "{lanes} lanes"
            );
        }
    }

    #[test]
    fn the_diagram_does_not_depend_on_the_threads() {
        let values = super::super::linspace("r", 2.9, 3.6, 40).unwrap();
        let cfg = BifurcationConfig {
            transient: 500,
            ..Default::default()
        };
        let run = |n| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .unwrap()
                .install(|| diagram(&Logistic, &values, &cfg, &Control::none()).unwrap())
        };
        assert_eq!(run(1), run(3));
    }

    #[test]
    fn a_stop_leaves_rows_not_computed_and_says_incomplete() {
        let values = super::super::linspace("r", 2.9, 3.6, 40).unwrap();
        let ctl = Control {
            stop: &|| true,
            progress: &|_| {},
        };
        let d = diagram(&Logistic, &values, &BifurcationConfig::default(), &ctl).unwrap();
        assert!(!d.complete);
        assert!(d.rows.iter().all(|r| r.status == RowStatus::NotComputed));
    }
}
