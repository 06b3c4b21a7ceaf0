//! Bifurcation diagrams over one parameter, period-k orbits and their multipliers, and the
//! period doublings located on the parameter.
//!
//! Per parameter value: `transient` steps, then the post-impact states of `window` more steps
//! (section coordinates and step period), and their [`Regime`]. Each value starts from the last
//! state of the value before it that walked (continuation: the branch followed is kept), the
//! first from the scenario's initial state. For parallelism the values are cut into chunks of
//! [`BifurcationConfig::chunk`]: the chunk heads continue one another in sequence, the rest of
//! each chunk continues from its head in parallel ([`rows`]). The chunk size is fixed, not the
//! thread count's, so the diagram is the same with any number of threads.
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
use crate::walker::WalkerModel;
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
    /// Consecutive values per chunk: the chunk heads are walked in sequence, the rest of each
    /// chunk in parallel ([`rows`]). Fixed, so that the result does not depend on the number of
    /// threads.
    pub chunk: usize,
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
            chunk: 16,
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

/// The period-k orbit through (near) `guess`: Newton on `F^k(x) - x` with forward-difference
/// Jacobians and halving line search, then `∇F^k` by central differences and its eigenvalues.
/// Unstable orbits are found as well as stable ones.
///
/// # Errors
/// [`OrbitError`] when a step does not return or Newton does not converge.
pub fn periodic_orbit<M: StepMap + ?Sized>(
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
        for c in 0..3 {
            let mut xp = x;
            xp[c] += d;
            a.set_column(c, &((kfold(m, &xp, k, stop)? - fx) / d));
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
    for c in 0..3 {
        let mut xp = x;
        let mut xm = x;
        xp[c] += d;
        xm[c] -= d;
        let fp = kfold(m, &xp, k, stop)?;
        let fm = kfold(m, &xm, k, stop)?;
        j.set_column(c, &((fp - fm) / (2.0 * d)));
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
pub fn attractor<M: StepMap + ?Sized>(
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
    stop: &mut dyn FnMut() -> bool,
) -> Row {
    let row = |status| Row {
        value,
        status,
        points: Vec::new(),
    };
    let m = match f.member(value) {
        Ok(m) => m,
        Err(why) => return row(RowStatus::Invalid(why)),
    };
    let fell = |after, e: StepFail| match e {
        StepFail::Fell(why) => RowStatus::Fell { after, why },
        StepFail::Interrupted => RowStatus::NotComputed,
    };
    let mut x = match from {
        Some(x) => x,
        None => match m.start(stop) {
            Ok(x) => x,
            Err(e) => return row(fell(0, e)),
        },
    };
    for n in 0..cfg.transient {
        match m.step(&x, stop) {
            Ok(r) => x = r.x_next,
            Err(e) => return row(fell(n, e)),
        }
    }
    let mut points = Vec::with_capacity(cfg.window as usize);
    for n in 0..cfg.window {
        match m.step(&x, stop) {
            Ok(r) => {
                x = r.x_next;
                points.push(r);
            }
            Err(e) => return row(fell(cfg.transient + n, e)),
        }
    }
    let xs: Vec<SectionPoint> = points.iter().map(|r| r.x_next).collect();
    Row {
        value,
        status: RowStatus::Walking(period::detect(&xs, cfg.tol, cfg.max_period)),
        points,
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
    if cfg.chunk == 0 {
        return Err(invalid("chunk", "at least 1"));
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
/// continue one another, at `1 / chunk` of the diagram's work.
pub fn skeleton<F: Family>(f: &F, heads: &[f64], cfg: &BifurcationConfig, ctl: &Control) -> Vec<Row> {
    let mut stop = ctl.stopper();
    let mut last: Option<SectionPoint> = None;
    heads
        .iter()
        .map(|&v| {
            let mut row = if (ctl.stop)() {
                not_computed(v)
            } else {
                walk_value(f, v, last, cfg, &mut stop)
            };
            if last.is_some() && matches!(row.status, RowStatus::Fell { .. }) {
                row = walk_value(f, v, None, cfg, &mut stop);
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
pub fn fill<F: Family>(
    f: &F,
    chunks: &[(Option<SectionPoint>, &[f64])],
    cfg: &BifurcationConfig,
    ctl: &Control,
) -> Vec<Vec<Row>> {
    chunks
        .par_iter()
        .map(|(start, values)| {
            let mut stop = ctl.stopper();
            let mut prev = *start;
            values
                .iter()
                .map(|&v| {
                    let row = if (ctl.stop)() {
                        not_computed(v)
                    } else {
                        walk_value(f, v, prev, cfg, &mut stop)
                    };
                    if let Some(p) = row.points.last() {
                        prev = Some(p.x_next);
                    }
                    (ctl.progress)(1);
                    row
                })
                .collect()
        })
        .collect()
}

/// The rows of the diagram of `f` over `values` (no doublings): the chunk heads in sequence
/// ([`skeleton`]), then the rest of every chunk in parallel ([`fill`]). Each value continues
/// from the value before it, but at the chunk heads, which continue from the previous head:
/// the branch followed is kept along the whole diagram, and the rows do not depend on the number
/// of threads. With 2 threads the sequential part is `1 / chunk` of the work (chunk 16: a 1.88×
/// speed-up at best).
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
    let heads: Vec<f64> = values.iter().step_by(cfg.chunk).copied().collect();
    let sk = skeleton(f, &heads, cfg, ctl);
    let chunks: Vec<(Option<SectionPoint>, &[f64])> = values
        .chunks(cfg.chunk)
        .zip(&sk)
        .map(|(c, h)| (h.points.last().map(|p| p.x_next), &c[1..]))
        .collect();
    let rest = fill(f, &chunks, cfg, ctl);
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
