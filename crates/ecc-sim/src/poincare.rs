//! Poincaré analysis on the heel-strike section (Eqs. 35–38), for every walker
//! ([`crate::walker::Walker`]: the compass and the kneed biped alike).
//!
//! Section coordinates `x = [theta2⁺ - theta1⁺, dtheta1⁺, dtheta2⁺]` (Eq. 36): the post-impact
//! state on the surface `theta1 + theta2 = 2 phi`, so that `theta⁺ = [phi - x0/2, phi + x0/2]`.
//! The return map `F` (Eq. 35) runs the hybrid simulator from a post-impact state to the next heel
//! strike. Its fixed point is found by a quasi-Newton method on `F(x) - x`, the Jacobian `∇F`
//! (Eq. 38) by central finite differences with a stated step.
//!
//! Cost, in return maps (each one walking step, ~800 RK4 steps): the central Jacobian takes 6. The
//! fixed point takes 1 + 3 (a forward-difference Jacobian, only when the guess is not converged
//! yet) + 1 per iteration + 6 (the central Jacobian at `x*`): 12 from fig7's 15 s warm-up state
//! (2 iterations), where Newton with a fresh central Jacobian per iteration took 21.
//!
//! Accuracy of the Jacobian at `x*` (fig3–fig9), from the spread over steps: central differences
//! with `d = 1e-6` agree with `d = 3e-7` and `d = 1e-5` to ~1e-7 (the limit is the map's own noise,
//! ~1e-13 from the event isolation, over `2d`; the truncation error is ~1e-9), forward differences
//! only to 1e-6–1e-4: good enough to steer the iteration, not for the multipliers. A Jacobian by
//! the variational equations would need `∂u/∂x` of every controller (the [`Controller`] trait has
//! none) and saltation matrices at every event; by differences of the vector field inside each
//! stage it would cost as much as the six maps.

use crate::hybrid::{Advance, FallConfig, SimConfig};
use crate::record::Outcome;
use crate::walker::{Sim, SimBatch, WalkEvent, WalkOutcome, Walker, WalkerModel};
use ecc_core::error::ParamError;
use ecc_core::model::compass::CompassModel;
use ecc_core::state::CompassState;
use nalgebra::{Complex, Matrix3, Vector3};

/// A point of the section.
pub type SectionPoint = Vector3<f64>;

/// Post-impact state from section coordinates.
pub fn state_from_section(model: &CompassModel, x: &SectionPoint) -> CompassState {
    let phi = model.params().phi;
    CompassState::new([phi - 0.5 * x[0], phi + 0.5 * x[0]], [x[1], x[2]])
}

/// Section coordinates of a (post-impact) state.
pub fn section_of(x: &CompassState) -> SectionPoint {
    Vector3::new(x.theta[1] - x.theta[0], x.dtheta[0], x.dtheta[1])
}

/// Why a return map could not be evaluated (`O`: the walker's outcome, the compass's by
/// default).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MapError<O = Outcome> {
    /// The walker fell (or the run stopped, or left its phase sequence) before the next heel
    /// strike.
    NoReturn(O),
    /// No heel strike within the time limit.
    Timeout,
    /// Newton did not converge.
    NoConvergence {
        /// Residual `|F(x) - x|` at the last iterate.
        residual: f64,
    },
    /// Bad settings.
    Param(ParamError),
    /// The caller's interrupt check said stop (Ctrl-C).
    Interrupted,
}

impl<O: core::fmt::Display> core::fmt::Display for MapError<O> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            MapError::NoReturn(o) => write!(f, "no return to the section: {o}"),
            MapError::Timeout => f.write_str("no heel strike within the time limit"),
            MapError::NoConvergence { residual } => {
                write!(f, "Newton did not converge (|F(x) - x| = {residual:.3e})")
            }
            MapError::Param(e) => write!(f, "{e}"),
            MapError::Interrupted => f.write_str("interrupted"),
        }
    }
}
impl<O: core::fmt::Debug + core::fmt::Display> std::error::Error for MapError<O> {}

/// The map error of walker `M`.
pub type MapErrorOf<M> = MapError<<M as WalkerModel>::Outcome>;

/// One return of the map: the next post-impact section point and the step's duration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Return {
    /// `F(x)`.
    pub x_next: SectionPoint,
    /// Time to the heel strike, s.
    pub period: f64,
    /// Step length at the strike, m.
    pub length: f64,
}

/// Settings of the Poincaré analysis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoincareConfig {
    /// Integrator settings (its `duration` is the time limit for one return).
    pub sim: SimConfig,
    /// Finite-difference step for the Jacobian (section units: rad, rad/s).
    pub fd_step: f64,
    /// Newton tolerance on `|F(x) - x|`.
    pub tol: f64,
    /// Newton iterations at most.
    pub max_iter: u32,
}

impl Default for PoincareConfig {
    fn default() -> Self {
        Self {
            sim: SimConfig {
                duration: 5.0,
                record_every: 0,
                falls: FallConfig::default(),
                ..SimConfig::default()
            },
            fd_step: 1e-6,
            tol: 1e-11,
            max_iter: 30,
        }
    }
}

/// The return map `F` (Eq. 35) for a controller: one step from the post-impact state `x`.
///
/// # Errors
/// [`MapError`] when the walker does not come back to the section.
pub fn return_map<M: Walker<C>, C: Clone>(
    model: &M,
    ctrl: &C,
    cfg: &SimConfig,
    x: &SectionPoint,
) -> Result<Return, MapErrorOf<M>> {
    return_map_interruptible(model, ctrl, cfg, x, &mut || false)
}

/// [`return_map`] asking `interrupted` every [`crate::run::PROGRESS_EVERY`] grid steps (a few
/// milliseconds of work, whatever the step `h`).
///
/// # Errors
/// As [`return_map`]; [`MapError::Interrupted`] when `interrupted` said yes.
pub fn return_map_interruptible<M: Walker<C>, C: Clone>(
    model: &M,
    ctrl: &C,
    cfg: &SimConfig,
    x: &SectionPoint,
    interrupted: &mut dyn FnMut() -> bool,
) -> Result<Return, MapErrorOf<M>> {
    let x0 = model.state_from_section(x);
    let r = step_from_state(model, ctrl, cfg, &x0, interrupted)?;
    Ok(Return {
        x_next: M::section_of(&r.post),
        period: r.period,
        length: r.length,
    })
}

/// One step of a walker from any state: the post-impact state of the next heel strike (not
/// relabelled onto a section of the model's slope, so that the next step may be walked on other
/// ground: [`crate::analysis::terrain`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateReturn<S> {
    /// The state just after the heel strike (relabelled: the new stance leg first).
    pub post: S,
    /// Time to the heel strike, s.
    pub period: f64,
    /// Step length at the strike, m.
    pub length: f64,
}

/// Walks from `x0` (any state; a post-impact one for a step) to the next heel strike, asking
/// `interrupted` as [`return_map_interruptible`] does: the return map without its section
/// coordinates.
///
/// # Errors
/// As [`return_map_interruptible`].
pub fn step_from_state<M: Walker<C>, C: Clone>(
    model: &M,
    ctrl: &C,
    cfg: &SimConfig,
    x0: &M::State,
    interrupted: &mut dyn FnMut() -> bool,
) -> Result<StateReturn<M::State>, MapErrorOf<M>> {
    // Once per map as well: one map is a step (~800 grid steps), fewer than the interval below,
    // and Newton or a sweep evaluates thousands of them.
    if interrupted() {
        return Err(MapError::Interrupted);
    }
    let mut sim = model.start(cfg, ctrl.clone(), 0.0, x0).map_err(MapError::Param)?;
    let mut n: u64 = 0;
    loop {
        if sim.t() >= cfg.duration {
            return Err(MapError::Timeout);
        }
        let a = sim.advance();
        if matches!(a, Advance::Grid) {
            n += 1;
            if n & (crate::run::PROGRESS_EVERY - 1) == 0 && interrupted() {
                return Err(MapError::Interrupted);
            }
        }
        if let Some(r) = settle(model, sim.ended(), a) {
            return r;
        }
    }
}

/// What one advance of a step's run means for the step: `None` while it goes on, else its end.
fn settle<M: WalkerModel>(
    model: &M,
    ended: Option<M::Outcome>,
    a: Advance<M::Event, M::Outcome>,
) -> Option<Result<StateReturn<M::State>, MapErrorOf<M>>> {
    match a {
        Advance::Event(ev) if ev.is_heel_strike() => Some(match ended {
            // A fall or a violation that holds right after the reset (the kneed biped's knee
            // that cannot flex) is no return either.
            Some(o) => Err(MapError::NoReturn(o)),
            None => Ok(StateReturn {
                post: *ev.post(),
                period: ev.t(),
                length: model.step_length(ev.pre()),
            }),
        }),
        Advance::Grid | Advance::Event(_) => None,
        Advance::Ended(o) => Some(Err(MapError::NoReturn(o))),
    }
}

/// Steps to walk, handed out one at a time and told how each ended: the work of
/// [`drive_steps`]. A source that answers a finished step with the walker's next step keeps its
/// lanes busy: a walk of many steps, a grid of cells, a set of rollouts are each one source.
pub trait StepSource<M: WalkerModel, C> {
    /// What the source knows a step by (a cell, a rollout, a slot).
    type Tag: Copy;
    /// The next step to start: its tag, the walker and controller, and the state to walk from;
    /// `None` when there is none to start now (more may come once a running step is done).
    fn next(&mut self) -> Option<(Self::Tag, M, C, M::State)>;
    /// Step `tag` ended with `r`: the post-impact state of its heel strike, or why not.
    fn done(&mut self, tag: Self::Tag, r: Result<StateReturn<M::State>, MapErrorOf<M>>);
    /// Whether steps will come that another thread's work has yet to make ready (asked when
    /// none runs and [`Self::next`] has none: [`drive_steps`] then waits instead of ending).
    fn waiting(&self) -> bool {
        false
    }
}

/// Walks every step `src` hands out, each as [`step_from_state`] would (the same results, bit for
/// bit), up to [`SimBatch::WIDTH`] at a time advanced together ([`SimBatch::advance_all`]: the
/// compass biped's in SIMD lanes). A step that ends is told to `src` at once and the free lane
/// takes the next step `src` has, so the lanes stay full for as long as there is work; the batch
/// path of the analyses. `interrupted` is asked first and every [`crate::run::PROGRESS_EVERY`] rounds; a stop
/// ends every running step with [`MapError::Interrupted`] and returns `false`.
pub fn drive_steps<M: Walker<C>, C, Src: StepSource<M, C>>(
    src: &mut Src,
    cfg: &SimConfig,
    interrupted: &mut dyn FnMut() -> bool,
) -> bool {
    if interrupted() {
        return false;
    }
    type Batch<M, C> = <<M as Walker<C>>::Sim as Sim>::Batch;
    let width = <Batch<M, C> as SimBatch>::WIDTH.max(1);
    // The running steps: their simulations, and their tags and models (for the step length).
    let mut sims = Batch::<M, C>::default();
    let mut tags: Vec<(Src::Tag, M)> = Vec::with_capacity(width);
    let mut out: Vec<Advance<M::Event, M::Outcome>> = (0..width).map(|_| Advance::Grid).collect();
    let mut n: u64 = 0;
    loop {
        while sims.len() < width {
            let Some((tag, m, c, x0)) = src.next() else {
                break;
            };
            match m.start(cfg, c, 0.0, &x0) {
                Ok(s) => {
                    sims.push(s);
                    tags.push((tag, m));
                }
                Err(e) => src.done(tag, Err(MapError::Param(e))),
            }
        }
        if sims.is_empty() {
            if !src.waiting() {
                return true;
            }
            if interrupted() {
                return false;
            }
            std::thread::sleep(std::time::Duration::from_micros(200));
            continue;
        }
        for k in (0..sims.len()).rev() {
            if sims.t(k) >= cfg.duration {
                sims.remove(k);
                src.done(tags.swap_remove(k).0, Err(MapError::Timeout));
            }
        }
        sims.advance_all(&mut out);
        n += 1;
        if n & (crate::run::PROGRESS_EVERY - 1) == 0 && interrupted() {
            for (tag, _) in tags {
                src.done(tag, Err(MapError::Interrupted));
            }
            return false;
        }
        for k in (0..sims.len()).rev() {
            if let Some(r) = settle(&tags[k].1, sims.ended(k), out[k]) {
                sims.remove(k);
                src.done(tags.swap_remove(k).0, r);
            }
        }
    }
}

/// `∇F` at `x` by central differences with step `d` (6 map evaluations).
///
/// # Errors
/// [`MapError`] if any perturbed run does not return.
pub fn jacobian<M: Walker<C>, C: Clone>(
    model: &M,
    ctrl: &C,
    cfg: &SimConfig,
    x: &SectionPoint,
    d: f64,
) -> Result<Matrix3<f64>, MapErrorOf<M>> {
    central_jacobian(model, ctrl, cfg, x, d, &mut || false)
}

/// [`jacobian`] asking `interrupted` inside every map ([`return_map_interruptible`]).
///
/// # Errors
/// As [`jacobian`]; [`MapError::Interrupted`] when `interrupted` said yes.
pub fn jacobian_interruptible<M: Walker<C>, C: Clone>(
    model: &M,
    ctrl: &C,
    cfg: &SimConfig,
    x: &SectionPoint,
    d: f64,
    interrupted: &mut dyn FnMut() -> bool,
) -> Result<Matrix3<f64>, MapErrorOf<M>> {
    central_jacobian(model, ctrl, cfg, x, d, interrupted)
}

fn central_jacobian<M: Walker<C>, C: Clone>(
    model: &M,
    ctrl: &C,
    cfg: &SimConfig,
    x: &SectionPoint,
    d: f64,
    intr: &mut dyn FnMut() -> bool,
) -> Result<Matrix3<f64>, MapErrorOf<M>> {
    let mut j = Matrix3::zeros();
    for k in 0..3 {
        let mut xp = *x;
        let mut xm = *x;
        xp[k] += d;
        xm[k] -= d;
        let fp = return_map_interruptible(model, ctrl, cfg, &xp, intr)?.x_next;
        let fm = return_map_interruptible(model, ctrl, cfg, &xm, intr)?.x_next;
        j.set_column(k, &((fp - fm) / (2.0 * d)));
    }
    Ok(j)
}

/// A fixed point of the return map with its stability.
#[derive(Debug, Clone, PartialEq)]
pub struct FixedPoint {
    /// `x*` with `F(x*) = x*`.
    pub x: SectionPoint,
    /// `|F(x*) - x*|`.
    pub residual: f64,
    /// Quasi-Newton iterations used (steps taken, plus retries with a fresh Jacobian).
    pub iterations: u32,
    /// Step period, s.
    pub period: f64,
    /// Step length, m.
    pub length: f64,
    /// Mean speed, m/s.
    pub speed: f64,
    /// `∇F(x*)`.
    pub jacobian: Matrix3<f64>,
    /// Its eigenvalues (Floquet multipliers), sorted by decreasing modulus.
    pub eigenvalues: [Complex<f64>; 3],
    /// Its singular values, decreasing.
    pub singular_values: [f64; 3],
    /// The finite-difference step used for `∇F`.
    pub fd_step: f64,
}

impl FixedPoint {
    /// Largest eigenvalue modulus (spectral radius).
    pub fn spectral_radius(&self) -> f64 {
        self.eigenvalues[0].norm()
    }
    /// Whether every multiplier lies inside the unit circle.
    pub fn is_stable(&self) -> bool {
        self.spectral_radius() < 1.0
    }
    /// Largest singular value of `∇F`.
    pub fn max_singular_value(&self) -> f64 {
        self.singular_values[0]
    }
}

/// What a fixed point must be to count as a walking gait. A fixed point of the return map is
/// any periodic motion through the heel-strike section, including degenerate ones: the passive
/// walker on level ground has a "stable" fixed point with steps of a tenth of a millimetre (it
/// comes to rest, scuffing its feet). The defaults — 1 cm steps and 1 cm/s — are far below every
/// gait of the paper (steps of 0.2–0.4 m at 0.3–0.6 m/s) and far above such creeping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaitCriteria {
    /// Shortest step that counts, m (default [`GaitCriteria::MIN_STEP_LENGTH`]).
    pub min_step_length: f64,
    /// Slowest mean speed that counts, m/s (default [`GaitCriteria::MIN_SPEED`]).
    pub min_speed: f64,
}

impl GaitCriteria {
    /// Default shortest step, m.
    pub const MIN_STEP_LENGTH: f64 = 0.01;
    /// Default slowest speed, m/s.
    pub const MIN_SPEED: f64 = 0.01;
}

impl Default for GaitCriteria {
    fn default() -> Self {
        Self {
            min_step_length: Self::MIN_STEP_LENGTH,
            min_speed: Self::MIN_SPEED,
        }
    }
}

impl FixedPoint {
    /// Whether this fixed point is a walking gait by `c`: `Ok(())`, or why not in words.
    ///
    /// # Errors
    /// The reason, e.g. "step length 8.4e-5 m is below 0.01 m".
    pub fn walking(&self, c: &GaitCriteria) -> Result<(), String> {
        // A NaN length or speed is not walking either.
        if self.length.is_nan() || self.length < c.min_step_length {
            return Err(format!(
                "step length {:.3e} m is below {} m",
                self.length, c.min_step_length
            ));
        }
        if self.speed.is_nan() || self.speed < c.min_speed {
            return Err(format!(
                "mean speed {:.3e} m/s is below {} m/s",
                self.speed, c.min_speed
            ));
        }
        Ok(())
    }
}

/// Eigenvalues (by decreasing modulus) and singular values (decreasing) of a 3×3 matrix.
pub fn spectrum(j: &Matrix3<f64>) -> ([Complex<f64>; 3], [f64; 3]) {
    let ev = j.complex_eigenvalues();
    let mut e = [ev[0], ev[1], ev[2]];
    e.sort_by(|a, b| b.norm().total_cmp(&a.norm()));
    let sv = j.singular_values();
    let mut s = [sv[0], sv[1], sv[2]];
    s.sort_by(|a, b| b.total_cmp(a));
    (e, s)
}

/// `∇F` at `x` by forward differences with step `d`, given `f = F(x)` (3 map evaluations). Its
/// error is `O(d)` (1e-6–1e-4 at `d = 1e-6`): for steering the quasi-Newton iteration only.
fn forward_jacobian<M: Walker<C>, C: Clone>(
    model: &M,
    ctrl: &C,
    cfg: &SimConfig,
    x: &SectionPoint,
    f: &SectionPoint,
    d: f64,
    intr: &mut dyn FnMut() -> bool,
) -> Result<Matrix3<f64>, MapErrorOf<M>> {
    let mut j = Matrix3::zeros();
    for k in 0..3 {
        let mut xp = *x;
        xp[k] += d;
        let fp = return_map_interruptible(model, ctrl, cfg, &xp, intr)?.x_next;
        j.set_column(k, &((fp - f) / d));
    }
    Ok(j)
}

/// Which approximation of `∇F - I` the iteration is using.
#[derive(Clone, Copy)]
enum Matrix {
    /// Forward differences, or Broyden updates of any matrix.
    Approximate(Matrix3<f64>),
    /// Central differences, just computed.
    Central(Matrix3<f64>),
}

/// A quasi-Newton iteration on `F(x) - x` from `guess`, then `∇F` at the fixed point by central
/// differences, its multipliers and singular values.
///
/// The iteration matrix `A ≈ ∇F - I` comes from forward differences at the first iterate and is
/// then kept up to date by Broyden's rank-one update `A += (Δr - A s) sᵀ / (sᵀ s)` (`s` the step,
/// `Δr` the change of the residual `F(x) - x`), so that each iteration costs one return map
/// instead of the seven of Newton with a fresh central Jacobian. Steps are damped (halved until the
/// residual decreases, which keeps the iterates inside the basin of return); if that fails, the
/// matrix is replaced by a central-difference Jacobian at the current iterate and the step retried,
/// and only a failure with that one is an error.
///
/// # Errors
/// [`MapError`] when a return fails or the iteration does not converge.
pub fn fixed_point<M: Walker<C>, C: Clone>(
    model: &M,
    ctrl: &C,
    cfg: &PoincareConfig,
    guess: &SectionPoint,
) -> Result<FixedPoint, MapErrorOf<M>> {
    fixed_point_interruptible(model, ctrl, cfg, guess, &mut || false)
}

/// [`fixed_point`] asking `interrupted` at bounded intervals of work (inside every return map,
/// see [`return_map_interruptible`]).
///
/// # Errors
/// As [`fixed_point`]; [`MapError::Interrupted`] when `interrupted` said yes.
pub fn fixed_point_interruptible<M: Walker<C>, C: Clone>(
    model: &M,
    ctrl: &C,
    cfg: &PoincareConfig,
    guess: &SectionPoint,
    intr: &mut dyn FnMut() -> bool,
) -> Result<FixedPoint, MapErrorOf<M>> {
    let sim = &cfg.sim;
    let mut x = *guess;
    let mut iterations = 0;
    let mut ret = return_map_interruptible(model, ctrl, sim, &x, intr)?;
    let mut r = ret.x_next - x;
    let mut residual = r.norm();
    let mut a: Option<Matrix> = None;
    while residual >= cfg.tol && iterations < cfg.max_iter {
        iterations += 1;
        let m = match a {
            Some(m) => m,
            None => Matrix::Approximate(
                forward_jacobian(model, ctrl, sim, &x, &ret.x_next, cfg.fd_step, intr)? - Matrix3::identity(),
            ),
        };
        let (Matrix::Approximate(ak) | Matrix::Central(ak)) = m;
        let dx = ak.lu().solve(&(-r));
        let mut accepted = None;
        if let Some(dx) = dx {
            let mut lambda = 1.0;
            while lambda >= 1e-3 {
                let xn = x + dx * lambda;
                match return_map_interruptible(model, ctrl, sim, &xn, intr) {
                    Ok(rn) => {
                        let rr = rn.x_next - xn;
                        if rr.norm() < residual {
                            accepted = Some((xn, rn, rr));
                            break;
                        }
                    }
                    Err(MapError::Interrupted) => return Err(MapError::Interrupted),
                    // A trial step outside the basin of return: damp it.
                    Err(_) => {}
                }
                lambda *= 0.5;
            }
        }
        match accepted {
            Some((xn, rn, rr)) => {
                // Broyden's ("good") update with the step actually taken.
                let s = xn - x;
                let ss = s.norm_squared();
                if ss > 0.0 {
                    a = Some(Matrix::Approximate(ak + (rr - r - ak * s) * (s.transpose() / ss)));
                }
                x = xn;
                ret = rn;
                r = rr;
                residual = r.norm();
            }
            None if !matches!(m, Matrix::Central(_)) => {
                let j = central_jacobian(model, ctrl, sim, &x, cfg.fd_step, intr)?;
                a = Some(Matrix::Central(j - Matrix3::identity()));
            }
            None => return Err(MapError::NoConvergence { residual }),
        }
    }
    if residual >= cfg.tol {
        return Err(MapError::NoConvergence { residual });
    }
    let jacobian = central_jacobian(model, ctrl, sim, &x, cfg.fd_step, intr)?;
    let (eigenvalues, singular_values) = spectrum(&jacobian);
    Ok(FixedPoint {
        x,
        residual,
        iterations,
        period: ret.period,
        length: ret.length,
        speed: ret.length / ret.period,
        jacobian,
        eigenvalues,
        singular_values,
        fd_step: cfg.fd_step,
    })
}

/// Time limit for one return of the map, s (a step of these walkers takes well under 2 s).
pub const RETURN_TIME_LIMIT: f64 = 5.0;

/// The most warm-up steps [`warmup`] takes: each may use up to [`RETURN_TIME_LIMIT`] of
/// simulated time, and a run is at most 1e6 s (`SimConfig::validate`). Callers check the count
/// by its own name, so that too many steps are not blamed on a `duration`.
pub const MAX_WARMUP_STEPS: u32 = (1e6 / RETURN_TIME_LIMIT) as u32;

/// A start for Newton: the post-impact section point after a warm-up walk (`O`: the walker's
/// outcome, the compass's by default).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Warmup<O = Outcome> {
    /// The last post-impact section point (the initial state's when no step was taken).
    pub guess: SectionPoint,
    /// Heel strikes walked.
    pub steps: u32,
    /// How the warm-up ended.
    pub outcome: O,
}

/// Walks `n` steps from `x0` with `sim`'s integrator and falls (no recording, at most
/// [`RETURN_TIME_LIMIT`] per step) and returns the last post-impact section point.
///
/// # Errors
/// [`ParamError`] for an invalid configuration or initial state.
pub fn warmup<M: Walker<C>, C>(
    model: &M,
    ctrl: C,
    sim: &SimConfig,
    x0: &M::State,
    n: u32,
) -> Result<Warmup<M::Outcome>, ParamError> {
    warmup_interruptible(model, ctrl, sim, x0, n, &mut || false).map(|w| {
        w.unwrap_or(Warmup {
            guess: M::section_of(x0),
            steps: 0,
            outcome: <M::Outcome as WalkOutcome>::walking(0),
        })
    })
}

/// [`warmup`] asking `interrupted` every [`crate::run::PROGRESS_EVERY`] grid steps; `Ok(None)`
/// when it said yes.
///
/// # Errors
/// [`ParamError`] for an invalid configuration or initial state.
pub fn warmup_interruptible<M: Walker<C>, C>(
    model: &M,
    ctrl: C,
    sim: &SimConfig,
    x0: &M::State,
    n: u32,
    interrupted: &mut dyn FnMut() -> bool,
) -> Result<Option<Warmup<M::Outcome>>, ParamError> {
    if n == 0 {
        return Ok(Some(Warmup {
            guess: M::section_of(x0),
            steps: 0,
            outcome: <M::Outcome as WalkOutcome>::walking(0),
        }));
    }
    let sim = SimConfig {
        duration: RETURN_TIME_LIMIT * f64::from(n),
        max_steps: Some(n),
        record_every: 0,
        ..*sim
    };
    let Some(r) = crate::run::simulate_interruptible(model, &sim, ctrl, x0, interrupted)? else {
        return Ok(None);
    };
    Ok(Some(Warmup {
        guess: r
            .steps
            .last()
            .map_or_else(|| M::section_of(x0), |s| M::section_of(&s.post_impact)),
        steps: r.steps.len() as u32,
        outcome: r.outcome,
    }))
}

/// One point of a parameter continuation (a sweep): Newton from `prev`, the previous value's
/// fixed point, when given and it converges; otherwise from a warm-up of `warmup_steps` from
/// `x0`.
///
/// # Errors
/// The outer [`ParamError`] for an invalid configuration; the inner [`MapError`] when no fixed
/// point was found from either start.
pub fn continued_fixed_point<M: Walker<C>, C: Clone>(
    model: &M,
    ctrl: &C,
    cfg: &PoincareConfig,
    x0: &M::State,
    prev: Option<&SectionPoint>,
    warmup_steps: u32,
) -> Result<Result<FixedPoint, MapErrorOf<M>>, ParamError> {
    continued_fixed_point_interruptible(model, ctrl, cfg, x0, prev, warmup_steps, &mut || false)
}

/// [`continued_fixed_point`] asking `interrupted` at bounded intervals of work.
///
/// # Errors
/// As [`continued_fixed_point`]; the inner error is [`MapError::Interrupted`] when
/// `interrupted` said yes.
pub fn continued_fixed_point_interruptible<M: Walker<C>, C: Clone>(
    model: &M,
    ctrl: &C,
    cfg: &PoincareConfig,
    x0: &M::State,
    prev: Option<&SectionPoint>,
    warmup_steps: u32,
    intr: &mut dyn FnMut() -> bool,
) -> Result<Result<FixedPoint, MapErrorOf<M>>, ParamError> {
    match prev.map(|g| fixed_point_interruptible(model, ctrl, cfg, g, intr)) {
        Some(Ok(fp)) => return Ok(Ok(fp)),
        Some(Err(MapError::Interrupted)) => return Ok(Err(MapError::Interrupted)),
        _ => {}
    }
    let Some(wu) = warmup_interruptible(model, ctrl.clone(), &cfg.sim, x0, warmup_steps, intr)? else {
        return Ok(Err(MapError::Interrupted));
    };
    Ok(fixed_point_interruptible(model, ctrl, cfg, &wu.guess, intr))
}

/// The fixed-point report (the `ecc-sim fixed-point` command's, for every walker): `x*`, the
/// post-impact state in words (`state_line`), period, length, speed, `E+` (`e_plus`, J), `∇F`,
/// its multipliers, spectral radius and largest singular value, and the verdict by `gait`
/// (`gait_note` follows the criteria in a not-walking verdict).
///
/// # Errors
/// Those of `w`.
pub fn write_fixed_point(
    w: &mut impl std::io::Write,
    fp: &FixedPoint,
    state_line: &str,
    e_plus: f64,
    gait: &GaitCriteria,
    gait_note: &str,
) -> std::io::Result<()> {
    writeln!(
        w,
        "fixed point (Newton: {} iterations, |F(x*) - x*| = {:.2e}):",
        fp.iterations, fp.residual
    )?;
    writeln!(
        w,
        "  x*        = [{:.6}, {:.6}, {:.6}]",
        fp.x[0], fp.x[1], fp.x[2]
    )?;
    writeln!(w, "  {state_line}")?;
    writeln!(w, "  period    = {:.6} s", fp.period)?;
    writeln!(w, "  length    = {:.6} m", fp.length)?;
    writeln!(w, "  speed     = {:.6} m/s", fp.speed)?;
    writeln!(w, "  E+        = {e_plus:.6} J (just after impact)")?;
    writeln!(w)?;
    writeln!(
        w,
        "Jacobian of the return map (central differences, step {:e}):",
        fp.fd_step
    )?;
    for r in 0..3 {
        writeln!(
            w,
            "  [{:>10.6} {:>10.6} {:>10.6}]",
            fp.jacobian[(r, 0)],
            fp.jacobian[(r, 1)],
            fp.jacobian[(r, 2)]
        )?;
    }
    writeln!(w, "eigenvalues (Floquet multipliers):")?;
    for (i, e) in fp.eigenvalues.iter().enumerate() {
        let sign = if e.im < 0.0 { '-' } else { '+' };
        writeln!(
            w,
            "  lambda{} = {:>10.6} {sign} {:.6}i   |lambda{}| = {:.6}",
            i + 1,
            e.re,
            e.im.abs(),
            i + 1,
            e.norm()
        )?;
    }
    writeln!(w, "spectral radius:      {:.6}", fp.spectral_radius())?;
    writeln!(w, "max singular value:   {:.6}", fp.max_singular_value())?;
    writeln!(w, "finite-difference step: {:e}", fp.fd_step)?;
    let stability = if fp.is_stable() {
        format!(
            "stable (all multipliers inside the unit circle, spectral radius {:.4} < 1)",
            fp.spectral_radius()
        )
    } else {
        format!("unstable (spectral radius {:.4} >= 1)", fp.spectral_radius())
    };
    match fp.walking(gait) {
        Ok(()) => writeln!(w, "verdict: {stability}, a walking gait"),
        Err(why) => writeln!(
            w,
            "verdict: {stability}, but NOT a walking gait: {why}{gait_note}: a degenerate fixed point"
        ),
    }
}
