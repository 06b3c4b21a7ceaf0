//! The hybrid simulator: fixed-step RK4 → detect → isolate → reset, for the compass biped under
//! any [`Controller`].
//!
//! Continuous state integrated: `[theta1, theta2, dtheta1, dtheta2, W, W_abs]`, with the work
//! integrals `W = ∫ dthetaᵀ S u dt` and `W_abs = ∫ |u1 dtheta1| + |u2 (dtheta1 - dtheta2)| dt`
//! carried along so that the per-step energy input and cost of transport are as exact as the
//! angles. Bookkeeping kept out of the dynamic state: the stance foot's world position and the
//! step count.
//!
//! Events (all located inside the step, see [`crate::event`] for the semantics):
//!
//! | guard | value (fires rising through 0) | action |
//! |---|---|---|
//! | heel strike | `theta1 + theta2 - 2 phi`, only if `theta1 - theta2 > 0` at the root | reset map, relabel, `begin_step` |
//! | controller surfaces | [`Controller::switching_surfaces`] | [`Controller::on_switch`] |
//! | hip too low | `h_min - hip height above the surface` | fall |
//! | backward | `-dtheta1` | fall |
//! | lift-off | `-R_n` | fall |
//! | slip (optional) | `|R_t| - mu_f R_n` | fall |
//!
//! The heel-strike guard's condition excludes the mid-stance scuff: before the legs cross the
//! swing foot passes (numerically) through the ground, a falling crossing of the same function at
//! `theta1 - theta2 < 0`; only the rising crossing after the legs have crossed is an impact. The
//! guard is exactly 0 at a post-impact state, and the half-open interval `(t0, t1]` with
//! `G(t0) < 0` keeps it from firing at its own start.

use crate::event::{isolate, DEFAULT_TIME_TOL};
use crate::record::{EventKind, FallReason, Outcome, SimErrorKind, StepEvent};
use ecc_core::contact::{zmp, GroundReaction};
use ecc_core::control::{ControlOutput, Controller};
use ecc_core::error::{check_positive, check_range, ParamError};
use ecc_core::impact::{heel_strike, HeelStrike};
use ecc_core::math::NEAR_MAX;
use ecc_core::model::compass::{CompassModel, CompassTrig};
use ecc_core::state::CompassState;
use nalgebra::{Vector2, Vector6};

/// Augmented state `[theta1, theta2, dtheta1, dtheta2, W, W_abs]`.
pub type X6 = Vector6<f64>;

/// Number of guards.
const NG: usize = 7;
const G_HEEL: usize = 0;
const G_CTRL0: usize = 1; // and G_CTRL0 + 1
const G_HIP: usize = 3;
const G_BACK: usize = 4;
const G_LIFT: usize = 5;
const G_SLIP: usize = 6;
/// The value of a guard that is not armed: NaN fails every comparison, so it never fires and is
/// never a fall, with no test of its own in the per-step loop.
const UNARMED: f64 = f64::NAN;

/// Which falls end a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FallConfig {
    /// A fall when the hip's height above the surface drops below this fraction of `l`.
    pub hip_height_min: f64,
    /// A fall when `dtheta1` reaches 0.
    pub backward: bool,
    /// A fall when `R_n` reaches 0.
    pub lift_off: bool,
    /// A fall when `|R_t| > mu_f R_n` (`None`: friction is not checked).
    pub friction: Option<f64>,
    /// A fall when the trailing foot would not lift off at a heel strike.
    pub impact_lift_off: bool,
}

impl Default for FallConfig {
    fn default() -> Self {
        Self {
            hip_height_min: 0.5,
            backward: true,
            lift_off: true,
            friction: None,
            impact_lift_off: true,
        }
    }
}

/// Integration settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimConfig {
    /// Step size, s (default 1 ms).
    pub h: f64,
    /// Duration, s.
    pub duration: f64,
    /// Stop after this many heel strikes (`None`: only the duration counts).
    pub max_steps: Option<u32>,
    /// Record every n-th grid sample (`0`: no time series). Events are always recorded.
    pub record_every: u32,
    /// Event isolation tolerance on time, s.
    pub event_tol: f64,
    /// More events than this inside one grid step is an error (Zeno).
    pub max_events_per_step: u32,
    /// Falls.
    pub falls: FallConfig,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            h: 1e-3,
            duration: 10.0,
            max_steps: None,
            record_every: 1,
            event_tol: DEFAULT_TIME_TOL,
            max_events_per_step: 8,
            falls: FallConfig::default(),
        }
    }
}

impl SimConfig {
    /// Checks every field.
    ///
    /// # Errors
    /// [`ParamError`] naming the field.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_range("h", self.h, 1e-7, 0.05, "s")?;
        check_range("duration", self.duration, 0.0, 1e6, "s")?;
        check_range("event_tol", self.event_tol, 1e-16, 1e-6, "s")?;
        check_range("hip_height_min", self.falls.hip_height_min, 0.0, 1.0, "")?;
        if let Some(mu) = self.falls.friction {
            check_positive("friction", mu, "")?;
        }
        if self.max_events_per_step == 0 {
            return Err(ParamError {
                field: "max_events_per_step",
                kind: ecc_core::error::ParamErrorKind::OutOfRange,
                value: 0.0,
                range: (1.0, f64::INFINITY),
                unit: "",
            });
        }
        Ok(())
    }
}

/// Everything evaluated at one point of the trajectory.
#[derive(Debug, Clone, Copy)]
pub struct Point {
    /// Time, s.
    pub t: f64,
    /// Augmented state.
    pub x: X6,
    /// Its derivative (reused as the next step's first RK4 stage).
    pub dx: X6,
    /// Controller output.
    pub out: ControlOutput,
    /// Ground reaction.
    pub reaction: GroundReaction,
    /// Guard values ([`UNARMED`]: not armed). Plain `f64`s keep the point small: it is copied once
    /// per step.
    guards: [f64; NG],
    /// Sines and cosines of `x`'s angles (recording re-uses them for the energies).
    trig: CompassTrig,
    /// Whether `trig` is `libm`'s own ([`CompassTrig::new`]) rather than from the anchor: such a
    /// point becomes the next anchor once accepted.
    exact_trig: bool,
}

impl PartialEq for Point {
    /// Field by field; the guards by their bits, so that unarmed guards (NaN) compare equal.
    fn eq(&self, o: &Self) -> bool {
        self.t == o.t
            && self.x == o.x
            && self.dx == o.dx
            && self.out == o.out
            && self.reaction == o.reaction
            && self
                .guards
                .iter()
                .zip(&o.guards)
                .all(|(a, b)| a.to_bits() == b.to_bits())
            && self.trig == o.trig
            && self.exact_trig == o.exact_trig
    }
}

impl Point {
    /// The controller's two switching surfaces at this point, as evaluated for event location
    /// (NaN while unarmed).
    pub fn switching_surfaces(&self) -> [f64; 2] {
        [self.guards[G_CTRL0], self.guards[G_CTRL0 + 1]]
    }
    /// The compass state.
    pub fn state(&self) -> CompassState {
        state_of(&self.x)
    }
    /// ZMP (Eq. 14), `None` when `R_n <= 0`.
    pub fn zmp(&self) -> Option<f64> {
        zmp(self.out.u[0], self.reaction.r_n)
    }
    /// The trig of the point's angles (for the recorder's energies).
    pub(crate) fn trig(&self) -> &CompassTrig {
        &self.trig
    }
}

/// Whether every entry is finite: `v * 0` is ±0 for a finite `v` and NaN otherwise, so the sum is
/// zero exactly then (one comparison for the whole state, once per step).
#[inline(always)]
fn all_finite(x: &X6) -> bool {
    x.iter().fold(0.0, |acc, v| acc + v * 0.0) == 0.0
}

#[inline(always)]
fn state_of(x: &X6) -> CompassState {
    CompassState {
        theta: Vector2::new(x[0], x[1]),
        dtheta: Vector2::new(x[2], x[3]),
    }
}

/// What one call of [`Hybrid::advance`] (or any walker's [`crate::walker::Sim::advance`]) did:
/// `E` the walker's event, `O` its outcome (the compass's by default).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Advance<E = StepEvent, O = Outcome> {
    /// Reached the next grid point with no event.
    Grid,
    /// Stopped at an event (the state is the post-event state; the grid resumes next call).
    Event(E),
    /// The run cannot go on.
    Ended(O),
}

/// Angles whose trig is `libm`'s own; the trig of every configuration within
/// [`ecc_core::math::NEAR_MAX`] of them follows by the angle-addition formulas
/// ([`CompassTrig::try_near`]) at a third of the cost. Always taken from an exact point, so each
/// trig value is within about an ulp of `libm` at its own angle: nothing accumulates.
///
/// A step's end point further than `NEAR_MAX / 2` from the anchor gets `libm`'s trig and becomes
/// the next anchor, so the next step's stages (within `h |dtheta|` of it, `< NEAR_MAX / 2` up to
/// 7.8 rad/s at 1 ms) still find the anchor in range. On fig7 the anchor moves about every 8 steps.
#[derive(Debug, Clone, Copy, PartialEq)]
struct TrigAnchor {
    theta: Vector2<f64>,
    trig: CompassTrig,
}

impl TrigAnchor {
    /// The trig at an RK4 stage.
    #[inline(always)]
    fn stage_trig(&self, theta: &Vector2<f64>) -> CompassTrig {
        self.trig.near(&self.theta, theta)
    }

    /// The trig at a point, and whether it is `libm`'s own (the point is a new anchor).
    #[inline(always)]
    fn point_trig(&self, theta: &Vector2<f64>) -> (CompassTrig, bool) {
        let d = theta - self.theta;
        if d[0].abs().max(d[1].abs()) <= 0.5 * NEAR_MAX {
            if let Some(t) = self.trig.try_near(&self.theta, theta) {
                return (t, false);
            }
        }
        (CompassTrig::new(theta), true)
    }
}

/// A running hybrid simulation. Allocation-free: [`advance`](Self::advance) integrates one grid
/// step, or up to the next event inside it.
#[derive(Debug, Clone)]
pub struct Hybrid<C: Controller> {
    model: CompassModel,
    cfg: SimConfig,
    ctrl: C,
    t0: f64,
    /// Index of the next grid point `t0 + n h`.
    n_next: u64,
    point: Point,
    /// The point just before the last event, evaluated with the controller as it was.
    pre_point: Point,
    steps: u32,
    stance_foot: Vector2<f64>,
    events_this_step: u32,
    rk4_steps: u64,
    ended: Option<Outcome>,
    /// Where the trig of every evaluation comes from.
    anchor: TrigAnchor,
}

impl<C: Controller> Hybrid<C> {
    /// Starts a simulation at `(t0, x0)`: calls the controller's `begin_step` (and fires any of
    /// its surfaces already `>= 0`), and checks the falls at the initial state.
    ///
    /// # Errors
    /// [`ParamError`] for an invalid configuration or a non-finite initial state (field `x0`).
    pub fn new(
        model: CompassModel,
        cfg: SimConfig,
        mut ctrl: C,
        t0: f64,
        x0: CompassState,
    ) -> Result<Self, ParamError> {
        cfg.validate()?;
        ecc_core::error::check_finite("t0", t0, "s")?;
        if let Err(e) = x0.check_finite() {
            return Err(ParamError {
                field: e.field,
                kind: ecc_core::error::ParamErrorKind::NonFinite,
                value: f64::NAN,
                range: (f64::NEG_INFINITY, f64::INFINITY),
                unit: "",
            });
        }
        ctrl.begin_step(&model, t0, &x0);
        ctrl.poll_switches(&model, t0, &x0);
        let x = X6::new(x0.theta[0], x0.theta[1], x0.dtheta[0], x0.dtheta[1], 0.0, 0.0);
        let blank = Point {
            t: t0,
            x,
            dx: X6::zeros(),
            out: ControlOutput::zero(Default::default()),
            reaction: GroundReaction {
                world: Vector2::zeros(),
                r_t: 0.0,
                r_n: 0.0,
            },
            guards: [UNARMED; NG],
            trig: CompassTrig::new(&x0.theta),
            exact_trig: true,
        };
        let mut sim = Self {
            model,
            cfg,
            ctrl,
            t0,
            n_next: 1,
            point: blank,
            pre_point: blank,
            steps: 0,
            stance_foot: Vector2::zeros(),
            events_this_step: 0,
            rk4_steps: 0,
            ended: None,
            anchor: TrigAnchor {
                theta: x0.theta,
                trig: blank.trig,
            },
        };
        let p = sim.eval_point(t0, &x);
        sim.set_point(p);
        sim.pre_point = sim.point;
        sim.ended = sim.check_falls_now();
        Ok(sim)
    }

    /// The model.
    pub fn model(&self) -> &CompassModel {
        &self.model
    }
    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }
    /// The controller (with its current discrete state).
    pub fn controller(&self) -> &C {
        &self.ctrl
    }
    /// Changes the controller's parameters or discrete state between steps (a plant driven by
    /// external torques sets its held input this way), then re-evaluates the current point so the
    /// next step starts from the derivative of the changed controller.
    pub fn update_controller(&mut self, f: impl FnOnce(&mut C)) {
        f(&mut self.ctrl);
        let (t, x) = (self.point.t, self.point.x);
        let p = self.eval_point(t, &x);
        self.set_point(p);
    }
    /// Continues the run from `(t, x)`, a state reached outside this simulator (a plant that
    /// integrated a phase of its own, e.g. a stance foot rolling about an edge, and is back on the
    /// flat compass model): the point is set at `(t, x)` with the work integrals `W`, `W_abs`
    /// kept as they were, evaluated with the controller as it is now (its trig `libm`'s own, a new
    /// anchor). The next grid point is the first one after `t`, by the rule of an event: a `t`
    /// within the event tolerance of a grid point counts as that grid point. Then the
    /// controller's surfaces already `>= 0` fire ([`Controller::poll_switches`]) and the falls
    /// are checked at the new point, as after an event. Not a step: `steps`, `stance_foot` and
    /// the controller's stance are unchanged, and `begin_step` is not called.
    pub fn restart(&mut self, t: f64, x: &CompassState) {
        let (w, w_abs) = (self.point.x[4], self.point.x[5]);
        let x6 = X6::new(x.theta[0], x.theta[1], x.dtheta[0], x.dtheta[1], w, w_abs);
        let h = self.cfg.h;
        let k = ((t - self.t0) / h).round();
        self.n_next = if (self.t0 + k * h - t).abs() <= self.cfg.event_tol {
            k.max(0.0) as u64 + 1
        } else {
            ((t - self.t0) / h).floor().max(0.0) as u64 + 1
        };
        self.anchor = TrigAnchor {
            theta: x.theta,
            trig: CompassTrig::new(&x.theta),
        };
        let p = self.eval_point(t, &x6);
        self.set_point(p);
        self.pre_point = self.point;
        let st = self.point.state();
        if self.ctrl.poll_switches(&self.model, t, &st) > 0 {
            let p = self.eval_point(t, &self.point.x);
            self.set_point(p);
        }
        self.ended = self.check_falls_now();
    }
    /// The current point.
    pub fn point(&self) -> &Point {
        &self.point
    }
    /// The point just before the last event (controller as it was then).
    pub fn pre_event_point(&self) -> &Point {
        &self.pre_point
    }
    /// Time, s.
    pub fn t(&self) -> f64 {
        self.point.t
    }
    /// Heel strikes so far.
    pub fn steps(&self) -> u32 {
        self.steps
    }
    /// World position of the stance foot, m.
    pub fn stance_foot(&self) -> Vector2<f64> {
        self.stance_foot
    }
    /// Integration steps taken.
    pub fn rk4_steps(&self) -> u64 {
        self.rk4_steps
    }
    /// The outcome, once the run has ended.
    pub fn ended(&self) -> Option<Outcome> {
        self.ended
    }

    /// The augmented derivative at `(t, x)`: one controller call and Eq. 1 from the trig of `x`'s
    /// angles ([`CompassModel::forward_dynamics_with`]), plus the integrands of `W` and `W_abs`.
    /// This is all an RK4 stage evaluates; guards and the ground reaction wait for the step's end.
    #[inline(always)]
    fn deriv(&self, t: f64, x: &X6, trig: &CompassTrig) -> (X6, ControlOutput, Vector2<f64>) {
        let s = state_of(x);
        let out = self.ctrl.compute(&self.model, t, &s);
        let dd = self.model.forward_dynamics_with(trig, &s, &out.u);
        let p1 = out.u[0] * x[2];
        let p2 = out.u[1] * (x[2] - x[3]);
        (
            X6::new(x[2], x[3], dd[0], dd[1], p1 + p2, p1.abs() + p2.abs()),
            out,
            dd,
        )
    }

    /// Everything at a step's end (or an event): the derivative (the next step's first stage), the
    /// ground reaction and every guard, all from one trig of the angles. Each guard costs a few
    /// operations here, so all are evaluated at every step's end and none in the RK4 stages.
    fn eval_point(&self, t: f64, x: &X6) -> Point {
        self.eval_point_inline(t, x)
    }

    /// [`Self::eval_point`], inlined into the RK4 step (3 % fewer instructions per step than the
    /// call; the other callers are rare and share the out-of-line copy).
    #[inline(always)]
    fn eval_point_inline(&self, t: f64, x: &X6) -> Point {
        let (trig, exact_trig) = self.anchor.point_trig(&Vector2::new(x[0], x[1]));
        let (dx, out, dd) = self.deriv(t, x, &trig);
        let s = state_of(x);
        let reaction = self.model.ground_reaction_with(&trig, &s, &dd);
        self.point_at(t, x, (dx, out, reaction), (trig, exact_trig))
    }

    /// The point at `(t, x)` from its derivative, controller output and ground reaction (and
    /// trig): every guard evaluated. Shared by the scalar and the lanes' evaluation.
    #[inline(always)]
    fn point_at(
        &self,
        t: f64,
        x: &X6,
        (dx, out, reaction): (X6, ControlOutput, GroundReaction),
        (trig, exact_trig): (CompassTrig, bool),
    ) -> Point {
        let guards = self.guards_at(t, &state_of(x), &trig, (reaction.r_t, reaction.r_n));
        Point {
            t,
            x: *x,
            dx,
            out,
            reaction,
            guards,
            trig,
            exact_trig,
        }
    }

    /// Every guard at `(t, s)` from the trig of its angles and the ground reaction `(R_t, R_n)`.
    #[inline(always)]
    fn guards_at(&self, t: f64, s: &CompassState, trig: &CompassTrig, (r_t, r_n): (f64, f64)) -> [f64; NG] {
        let surf = self.ctrl.switching_surfaces(&self.model, t, s);
        let f = &self.cfg.falls;
        let mut guards = [UNARMED; NG];
        guards[G_HEEL] = self.model.heel_strike_guard(&s.theta);
        guards[G_CTRL0] = surf[0].unwrap_or(UNARMED);
        guards[G_CTRL0 + 1] = surf[1].unwrap_or(UNARMED);
        guards[G_HIP] = f.hip_height_min * self.model.params().l - self.model.hip_height_with(trig);
        if f.backward {
            guards[G_BACK] = -s.dtheta[0];
        }
        if f.lift_off {
            guards[G_LIFT] = -r_n;
        }
        if let Some(mu) = f.friction {
            guards[G_SLIP] = r_t.abs() - mu * r_n;
        }
        guards
    }

    /// Makes `p` the current point; a point with `libm`'s own trig becomes the anchor.
    #[inline(always)]
    fn set_point(&mut self, p: Point) {
        if p.exact_trig {
            self.anchor = TrigAnchor {
                theta: Vector2::new(p.x[0], p.x[1]),
                trig: p.trig,
            };
        }
        self.point = p;
    }

    /// RK4 from the current point over `tau`, then evaluated. Every stage takes its trig from the
    /// anchor ([`TrigAnchor`]), so `libm` runs once per 8 steps or so, where each step used to make
    /// 24 `libm` calls (4 per dynamics evaluation, 8 more for the ground reaction and guards).
    ///
    /// The step is [`ecc_core::rk4::rk4_step_with_k1`] written out term for term (bit-identical,
    /// see the test below): passed as a closure to the shared function, the stage evaluation stays
    /// an out-of-line call made three times; written out, the three stages compile into one body
    /// and share their loads, which saves 6 % of the instructions of a step.
    fn integrate_from_point(&self, tau: f64) -> Point {
        let p = &self.point;
        let (t, x, k1, h) = (p.t, &p.x, &p.dx, tau);
        let half = 0.5 * h;
        let k2 = self.stage(t + half, &(x + k1 * half));
        let k3 = self.stage(t + half, &(x + k2 * half));
        let k4 = self.stage(t + h, &(x + k3 * h));
        let x1 = x + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
        self.eval_point_inline(t + h, &x1)
    }

    /// One RK4 stage: the derivative with the trig from the anchor.
    #[inline(always)]
    fn stage(&self, t: f64, x: &X6) -> X6 {
        let trig = self.anchor.stage_trig(&Vector2::new(x[0], x[1]));
        self.deriv(t, x, &trig).0
    }

    /// Whether guard `i` is a controller surface that is not armed at `p`. Only a controller's
    /// surfaces can be armed in some states and not in others, so only they are asked again.
    fn surface_unarmed_at(&self, p: &Point, i: usize) -> bool {
        (G_CTRL0..G_CTRL0 + 2).contains(&i)
            && self.ctrl.switching_surfaces(&self.model, p.t, &p.state())[i - G_CTRL0].is_none()
    }

    fn fall_of_guard(i: usize) -> Option<FallReason> {
        match i {
            G_HIP => Some(FallReason::HipTooLow),
            G_BACK => Some(FallReason::Backward),
            G_LIFT => Some(FallReason::StanceFootLiftOff),
            G_SLIP => Some(FallReason::Slip),
            _ => None,
        }
    }

    /// A fall condition that already holds at the current point (after an event or at the start).
    fn check_falls_now(&self) -> Option<Outcome> {
        if !self.point.x.iter().all(|v| v.is_finite()) {
            return Some(Outcome::Error {
                t: self.point.t,
                reason: SimErrorKind::NonFiniteState,
            });
        }
        for i in [G_HIP, G_BACK, G_LIFT, G_SLIP] {
            if self.point.guards[i] >= 0.0 {
                return Some(Outcome::Fell {
                    t: self.point.t,
                    reason: Self::fall_of_guard(i)?,
                });
            }
        }
        None
    }

    /// Integrates to the next grid point, or to the first event before it.
    pub fn advance(&mut self) -> Advance {
        if let Some(o) = self.ended {
            return Advance::Ended(o);
        }
        let t_grid = self.t0 + self.n_next as f64 * self.cfg.h;
        let tau = t_grid - self.point.t;
        let end = self.integrate_from_point(tau);
        self.rk4_steps += 1;
        if !all_finite(&end.x) {
            let o = Outcome::Error {
                t: self.point.t,
                reason: SimErrorKind::NonFiniteState,
            };
            self.ended = Some(o);
            return Advance::Ended(o);
        }

        // Which guards fire on (t, t + tau]? A mask first, without branches: most steps have none.
        let crossing = (self.point.guards.iter().zip(&end.guards))
            .enumerate()
            .fold(0u32, |m, (i, (&g0, &g1))| {
                m | (u32::from(g0 < 0.0 && g1 >= 0.0) << i)
            });
        if crossing == 0 {
            self.set_point(end);
            self.n_next += 1;
            self.events_this_step = 0;
            return Advance::Grid;
        }
        let mut best: Option<(usize, Point, f64)> = None; // (guard, point at tau_hi, tau_lo)
        let mut fired = [None::<f64>; NG]; // tau_lo of each fired guard
        for i in (0..NG).filter(|i| crossing & (1 << i) != 0) {
            let (g0, g1) = (self.point.guards[i], end.guards[i]);
            // The bracket's upper end is `tau` itself or the last evaluation on the `G >= 0` side
            // (or a non-finite one): keep that point instead of integrating to `tau_hi` again.
            let mut upper: Option<(f64, Point)> = None;
            let root = isolate(
                |s| {
                    let q = self.integrate_from_point(s);
                    let mut g = q.guards[i];
                    if g.is_nan() && self.surface_unarmed_at(&q, i) {
                        g = -1.0; // a surface the controller disarms on the way: not crossed yet
                    }
                    if g >= 0.0 || g.is_nan() {
                        upper = Some((s, q));
                    }
                    g
                },
                tau,
                g0,
                g1,
                self.cfg.event_tol,
                200,
            );
            let p = match upper {
                Some((s, q)) if s == root.tau_hi => q,
                _ if root.tau_hi == tau => end,
                _ => self.integrate_from_point(root.tau_hi),
            };
            if i == G_HEEL && !self.model.is_heel_strike(&p.state()) && p.x[0] - p.x[1] <= 0.0 {
                continue; // the mid-stance scuff, not an impact
            }
            fired[i] = Some(root.tau_lo);
            if best.as_ref().is_none_or(|(_, bp, _)| p.t < bp.t) {
                best = Some((i, p, root.tau_lo));
            }
        }
        let Some((first, p_event, _)) = best else {
            self.set_point(end);
            self.n_next += 1;
            self.events_this_step = 0;
            return Advance::Grid;
        };

        // Guards whose bracket overlaps the first event's time fire together with it.
        let t_ev = p_event.t;
        let t_start = self.point.t;
        let coincident = |i: usize| fired[i].is_some_and(|lo| t_start + lo <= t_ev);
        self.events_this_step += 1;
        if self.events_this_step > self.cfg.max_events_per_step {
            let o = Outcome::Error {
                t: t_ev,
                reason: SimErrorKind::TooManyEvents,
            };
            self.ended = Some(o);
            return Advance::Ended(o);
        }
        self.pre_point = p_event;
        self.set_point(p_event);
        self.rk4_steps += 1;
        if (p_event.t - t_grid).abs() <= self.cfg.event_tol {
            self.n_next += 1; // the event sits on the grid point itself
        }

        // Falls first.
        for i in [G_HIP, G_BACK, G_LIFT, G_SLIP] {
            if i == first || coincident(i) {
                let o = Outcome::Fell {
                    t: t_ev,
                    reason: Self::fall_of_guard(i).unwrap_or(FallReason::HipTooLow),
                };
                self.ended = Some(o);
                return Advance::Ended(o);
            }
        }
        let pre = p_event.state();
        let event = if first == G_HEEL || coincident(G_HEEL) {
            let hs: HeelStrike = heel_strike(&self.model, &pre);
            if self.cfg.falls.impact_lift_off && !hs.trailing_foot_lifts_off() {
                let o = Outcome::Fell {
                    t: t_ev,
                    reason: FallReason::NoLiftOffAtImpact,
                };
                self.ended = Some(o);
                return Advance::Ended(o);
            }
            self.stance_foot += self.model.kinematics(&pre.theta).swing_foot;
            self.steps += 1;
            let post = hs.post;
            self.ctrl.begin_step(&self.model, t_ev, &post);
            let mut x = p_event.x;
            x[0] = post.theta[0];
            x[1] = post.theta[1];
            x[2] = post.dtheta[0];
            x[3] = post.dtheta[1];
            let p = self.eval_point(t_ev, &x);
            self.set_point(p);
            StepEvent {
                t: t_ev,
                kind: EventKind::HeelStrike,
                step: self.steps,
                pre,
                post,
                energy_change: hs.energy_change,
                impulse: [hs.impulse[0], hs.impulse[1]],
            }
        } else {
            let which = if first == G_CTRL0 || coincident(G_CTRL0) {
                0
            } else {
                1
            };
            self.ctrl.on_switch(&self.model, t_ev, &pre, which);
            if which == 0 && coincident(G_CTRL0 + 1) {
                self.ctrl.on_switch(&self.model, t_ev, &pre, 1);
            }
            let p = self.eval_point(t_ev, &p_event.x);
            self.set_point(p);
            StepEvent {
                t: t_ev,
                kind: EventKind::ControllerSwitch(which as u8),
                step: self.steps,
                pre,
                post: pre,
                energy_change: 0.0,
                impulse: [0.0, 0.0],
            }
        };
        // Surfaces already past zero after the reset fire now (sampled rule, same code as hardware).
        let st = self.point.state();
        if self.ctrl.poll_switches(&self.model, t_ev, &st) > 0 {
            let p = self.eval_point(t_ev, &self.point.x);
            self.set_point(p);
        }
        if let Some(o) = self.check_falls_now() {
            self.ended = Some(o);
            return Advance::Ended(o);
        }
        Advance::Event(event)
    }
}

mod lanes;
pub use lanes::{HybridLanes, LANES};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rk4::rk4_step_with_k1;
    use crate::scenario::Scenario;

    /// The RK4 step written out in `integrate_from_point` is the shared
    /// `ecc_core::rk4::rk4_step_with_k1`, bit for bit, at full and shortened steps.
    #[test]
    fn written_out_rk4_is_the_shared_step() {
        for name in crate::scenario::NAMED {
            let s = Scenario::named(name).unwrap();
            let mut sim = Hybrid::new(s.model, s.sim, s.controller, 0.0, s.x0).unwrap();
            for k in 0..300 {
                if k % 100 == 0 {
                    for tau in [sim.cfg.h, 0.37 * sim.cfg.h, 1e-9] {
                        let p = sim.point;
                        let mut f = |t: f64, x: &X6| sim.stage(t, x);
                        let shared = rk4_step_with_k1(&mut f, p.t, &p.x, &p.dx, tau);
                        let own = sim.integrate_from_point(tau).x;
                        assert_eq!(own, shared, "{name} at step {k}, tau = {tau}");
                    }
                }
                if let Advance::Ended(o) = sim.advance() {
                    panic!("{name}: {o}");
                }
            }
        }
    }

    /// `restart` puts the run at the given time and state, keeps the work integrals, and
    /// continues on the grid: to the next grid point after an off-grid time, and past a time on
    /// the grid (within the event tolerance) to the one after it; the falls are checked at once.
    #[test]
    fn restart_continues_from_a_state_set_from_outside() {
        let s = Scenario::named("fig7").unwrap();
        let mut sim = Hybrid::new(s.model, s.sim, s.controller, 0.0, s.x0).unwrap();
        for _ in 0..10 {
            assert_eq!(sim.advance(), Advance::Grid);
        }
        let h = sim.cfg.h;
        let w = (sim.point().x[4], sim.point().x[5]);
        assert!(w.0 != 0.0, "fig7 should do work in 10 steps");
        let mut x = sim.point().state();
        x.dtheta[0] *= 1.01;
        let t = 10.4 * h;
        sim.restart(t, &x);
        assert_eq!(sim.point().state(), x);
        assert_eq!((sim.point().x[4], sim.point().x[5]), w);
        assert_eq!(sim.t(), t);
        assert_eq!(sim.ended(), None);
        // The point is evaluated as a fresh start would: the same derivative.
        let fresh = Hybrid::new(s.model, s.sim, s.controller, t, x).unwrap();
        assert_eq!(
            sim.point().dx.fixed_rows::<4>(0),
            fresh.point().dx.fixed_rows::<4>(0)
        );
        assert_eq!(sim.advance(), Advance::Grid);
        assert!((sim.t() - 11.0 * h).abs() < 1e-15, "{}", sim.t());
        // On the grid (to within the event tolerance): the next point is one substep on.
        sim.restart(11.0 * h + 0.5e-13, &sim.point().state());
        assert_eq!(sim.advance(), Advance::Grid);
        assert!((sim.t() - 12.0 * h).abs() < 1e-15, "{}", sim.t());
        // A state below the minimum hip height is a fall at once.
        let mut low = sim.point().state();
        low.theta = Vector2::new(1.2, -1.2);
        sim.restart(sim.t(), &low);
        assert!(matches!(
            sim.ended(),
            Some(Outcome::Fell {
                reason: FallReason::HipTooLow,
                ..
            })
        ));
    }

    /// A point compares equal to itself although unarmed guards are NaN.
    #[test]
    fn points_compare_equal_to_themselves() {
        let s = Scenario::named("fig7").unwrap();
        let sim = Hybrid::new(s.model, s.sim, s.controller, 0.0, s.x0).unwrap();
        assert!(sim.point().guards.iter().any(|g| g.is_nan()));
        assert_eq!(sim.point(), &sim.point().clone());
    }
}
