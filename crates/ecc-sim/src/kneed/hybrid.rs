//! The kneed biped's hybrid automaton (Fig. 11): its four continuous modes, the transitions
//! between them, and the simulator that integrates them ([`KneedHybrid`], the kneed counterpart
//! of [`crate::hybrid::Hybrid`]).

use crate::event::isolate;
use crate::hybrid::{Advance, SimConfig};
use crate::record::{FallReason, SimErrorKind};
use crate::rk4::rk4_step_with_k1;
use crate::walker::{PointView, Sim, Tag, WalkEvent, WalkOutcome};
use ecc_core::contact::GroundReaction;
use ecc_core::control::ControlOutput;
use ecc_core::error::{check_finite, check_range, ParamError, ParamErrorKind};
use ecc_core::kneed::{heel_strike, knee_strike, KneedController, VirtualCompass};
use ecc_core::model::kneed::{KneedModel, KneedState};
use ecc_core::state::CompassState;
use nalgebra::{SVector, Vector2, Vector3};

/// Augmented 3-link state `[theta1, theta2, theta3, dtheta1, dtheta2, dtheta3, W, W_abs]`.
pub type X8 = SVector<f64, 8>;
/// Augmented locked state `[theta1, theta2, dtheta1, dtheta2, W, W_abs]`.
pub type X6 = SVector<f64, 6>;

/// Longest step accepted by default before the run ends with [`SequenceViolation::StepTimeout`], s.
pub const DEFAULT_MAX_STEP_TIME: f64 = 5.0;

/// A continuous mode of Fig. 11.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Phase {
    /// Phase 2 of Fig. 11, 3-link phase I: knee free, flexing after the release.
    ThreeLinkI,
    /// Phase 4, the virtual compass phase: knee actively locked at its angle at lock-on (2 DoF).
    VirtualCompass,
    /// Phase 6, 3-link phase II: knee free again, extending.
    ThreeLinkII,
    /// Phase 8, the compass phase: knee straight against its stop and locked (2 DoF).
    Compass,
}

impl Phase {
    /// The phase's number in Fig. 11 (2, 4, 6, 8).
    pub fn number(self) -> u8 {
        match self {
            Phase::ThreeLinkI => 2,
            Phase::VirtualCompass => 4,
            Phase::ThreeLinkII => 6,
            Phase::Compass => 8,
        }
    }
    /// Short name for logs.
    pub fn name(self) -> &'static str {
        match self {
            Phase::ThreeLinkI => "3-link phase I",
            Phase::VirtualCompass => "virtual compass phase",
            Phase::ThreeLinkII => "3-link phase II",
            Phase::Compass => "compass phase",
        }
    }
    /// Whether the knee is locked (the mode integrates 2 DoF).
    pub fn knee_locked(self) -> bool {
        matches!(self, Phase::VirtualCompass | Phase::Compass)
    }
}

impl core::fmt::Display for Phase {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{} ({})", self.name(), self.number())
    }
}

/// A transition of Fig. 11.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Transition {
    /// Transition 3 of Fig. 11, the active knee lock-on at `dtheta2 = dtheta3` (no loss).
    LockOn,
    /// Transition 5, the active knee lock-off at `X_g = 0`.
    LockOff,
    /// Transition 7, the passive knee strike at `theta2 = theta3` (loss of Eq. 43).
    KneeStrike,
    /// Transition 9, the heel strike with both knees rigid, relabelling, release of the new swing knee.
    HeelStrike,
}

impl Transition {
    /// The transition's number in Fig. 11 (3, 5, 7, 9).
    pub fn number(self) -> u8 {
        match self {
            Transition::LockOn => 3,
            Transition::LockOff => 5,
            Transition::KneeStrike => 7,
            Transition::HeelStrike => 9,
        }
    }
    /// Index 0–3 in the cycle's order (for per-step arrays).
    pub fn index(self) -> usize {
        match self {
            Transition::LockOn => 0,
            Transition::LockOff => 1,
            Transition::KneeStrike => 2,
            Transition::HeelStrike => 3,
        }
    }
    /// Short name for logs.
    pub fn name(self) -> &'static str {
        match self {
            Transition::LockOn => "knee_lock_on",
            Transition::LockOff => "knee_lock_off",
            Transition::KneeStrike => "knee_strike",
            Transition::HeelStrike => "heel_strike",
        }
    }
}

/// How the walk left Fig. 11's sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SequenceViolation {
    /// Released straight after a heel strike (or at the start), the knee would hyper-extend into
    /// its stop instead of flexing: there is no 3-link phase I.
    KneeDoesNotFlex,
    /// The knee reached full extension in 3-link phase I, before any lock condition.
    KneeStrikeBeforeLock,
    /// The swing foot reached the ground ahead of the stance foot outside the compass phase (knee
    /// free, or locked bent).
    HeelStrikeOutOfPhase,
    /// The knee angle at lock-on is outside `[-pi, pi]`.
    KneeOutOfRange,
    /// No heel strike within the step time limit.
    StepTimeout,
}

impl core::fmt::Display for SequenceViolation {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            SequenceViolation::KneeDoesNotFlex => "the released knee does not flex (it would hyper-extend)",
            SequenceViolation::KneeStrikeBeforeLock => "the knee reached full extension before the lock",
            SequenceViolation::HeelStrikeOutOfPhase => {
                "the swing foot reached the ground before the knee strike (knee free or bent)"
            }
            SequenceViolation::KneeOutOfRange => "the knee angle at lock-on is outside [-pi, pi]",
            SequenceViolation::StepTimeout => "no heel strike within the step time limit",
        })
    }
}

/// Why a kneed run ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum KneedOutcome {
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
    /// The walk left Fig. 11's phase sequence.
    OutOfSequence {
        /// Time, s.
        t: f64,
        /// The phase it was in.
        phase: Phase,
        /// What happened.
        violation: SequenceViolation,
    },
}

impl KneedOutcome {
    /// Whether the walker was still walking at the end.
    pub fn is_walking(&self) -> bool {
        matches!(self, KneedOutcome::Walking { .. })
    }
}

impl core::fmt::Display for KneedOutcome {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            KneedOutcome::Walking { steps } => write!(f, "walking ({steps} steps)"),
            KneedOutcome::Fell { t, reason } => write!(f, "fell at t = {t:.4} s: {reason}"),
            KneedOutcome::Error { t, reason } => write!(f, "stopped at t = {t:.4} s: {reason}"),
            KneedOutcome::OutOfSequence { t, phase, violation } => {
                write!(f, "out of sequence at t = {t:.4} s in the {phase}: {violation}")
            }
        }
    }
}

/// One transition, located inside its integration step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KneedEvent {
    /// Event time, s.
    pub t: f64,
    /// Which transition.
    pub transition: Transition,
    /// Heel strikes before this event (a heel strike counts itself).
    pub step: u32,
    /// The mode before.
    pub phase_before: Phase,
    /// The mode after.
    pub phase_after: Phase,
    /// 3-link state just before (embedded when the knee was locked).
    pub pre: KneedState,
    /// 3-link state just after (relabelled, knee released, after a heel strike).
    pub post: KneedState,
    /// Mechanical-energy change `E⁺ - E⁻`, J. Lock-on: the loss of the lock (Eq. 43, ~0); lock-off:
    /// the 3-link energy after minus the virtual compass's before (0 to round-off: the two models
    /// agree); knee strike: Eq. 43; heel strike: the kinetic-energy loss.
    pub energy_change: f64,
    /// Knee impulse `lambda_I` of Eq. 41 at lock-on and knee strike, N·m·s (0 otherwise).
    pub knee_impulse: f64,
    /// Ground impulse at the new stance foot at a heel strike (world frame), N·s (0 otherwise).
    pub impulse: [f64; 2],
}

/// Everything evaluated at one point of the trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KneedPoint {
    /// Time, s.
    pub t: f64,
    /// The 3-link state (embedded, `theta3 = theta2 + delta`, in the locked modes).
    pub x: KneedState,
    /// `[W, W_abs]`: the work integrals, J.
    pub work: [f64; 2],
    /// Accelerations (`ddtheta3 = ddtheta2` in the locked modes), rad/s².
    pub ddtheta: Vector3<f64>,
    /// Controller output.
    pub out: ControlOutput,
    /// Ground reaction on the stance foot.
    pub reaction: GroundReaction,
    /// CoM's horizontal position from the stance foot `X_g`, m.
    pub x_g: f64,
    /// Swing-foot height above the surface, m.
    pub clearance: f64,
    /// Guard values (`None`: not armed in this mode).
    guards: [Option<f64>; NG],
    /// The derivative in the 3-link layout (reused as the next step's first RK4 stage).
    dx: X8,
}

/// What one call of [`KneedHybrid::advance`] did: a grid point, a transition, or the end.
pub type KneedAdvance = Advance<KneedEvent, KneedOutcome>;

impl KneedPoint {
    /// ZMP from the stance ankle (Eq. 14, the ankle torque `u1` over `R_n`), `None` when
    /// `R_n <= 0`.
    pub fn zmp(&self) -> Option<f64> {
        ecc_core::contact::zmp(self.out.u[0], self.reaction.r_n)
    }
}

const NG: usize = 8;
const G_HEEL: usize = 0;
const G_LOCK: usize = 1;
const G_UNLOCK: usize = 2;
const G_KNEE: usize = 3;
const G_HIP: usize = 4;
const G_BACK: usize = 5;
const G_LIFT: usize = 6;
const G_SLIP: usize = 7;
const FALL_GUARDS: [usize; 4] = [G_HIP, G_BACK, G_LIFT, G_SLIP];

fn pack8(x: &KneedState, w: [f64; 2]) -> X8 {
    X8::from([
        x.theta[0],
        x.theta[1],
        x.theta[2],
        x.dtheta[0],
        x.dtheta[1],
        x.dtheta[2],
        w[0],
        w[1],
    ])
}
fn pack6(x: &KneedState, w: [f64; 2]) -> X6 {
    X6::new(x.theta[0], x.theta[1], x.dtheta[0], x.dtheta[1], w[0], w[1])
}
#[inline(always)]
fn state8(x: &X8) -> KneedState {
    KneedState::new([x[0], x[1], x[2]], [x[3], x[4], x[5]])
}
#[inline(always)]
fn state6(x: &X6) -> CompassState {
    CompassState::new([x[0], x[1]], [x[2], x[3]])
}
/// Work-integral rates `[dtheta1 u1 + (dtheta1 - dtheta2) u2, |..| + |..|]` (Eq. 40).
#[inline(always)]
fn work_rates(w1: f64, w2: f64, u: &Vector2<f64>) -> (f64, f64) {
    let p1 = u[0] * w1;
    let p2 = u[1] * (w1 - w2);
    (p1 + p2, p1.abs() + p2.abs())
}

/// A running kneed-walker simulation. Allocation-free: [`advance`](Self::advance) integrates one
/// grid step, or up to the next transition inside it.
#[derive(Debug, Clone)]
pub struct KneedHybrid<C: KneedController> {
    model: KneedModel,
    cfg: SimConfig,
    ctrl: C,
    phase: Phase,
    /// The locked model of the current (or last) locked mode.
    vc: VirtualCompass,
    t0: f64,
    /// Index of the next grid point `t0 + n h`.
    n_next: u64,
    point: KneedPoint,
    /// The point just before the last event.
    pre_point: KneedPoint,
    /// The mode `pre_point` was in.
    pre_phase: Phase,
    steps: u32,
    /// Start time of the current step (the last heel strike, or the start), s.
    t_step: f64,
    max_step_time: f64,
    stance_foot: Vector2<f64>,
    events_this_step: u32,
    rk4_steps: u64,
    ended: Option<KneedOutcome>,
}

impl<C: KneedController> KneedHybrid<C> {
    /// "1. Start" of Fig. 11: begins in 3-link phase I at `(t0, x0)` with the knee free. `x0` is
    /// typically a post-heel-strike state (knee straight and at rest relative to the thigh, see
    /// [`state_from_section`]). Calls the controller's `begin_step`, and checks the falls and that the
    /// knee can flex at the initial state.
    ///
    /// # Errors
    /// [`ParamError`] for an invalid configuration, a non-finite initial state, or a hyper-extended
    /// initial knee (`theta3 < theta2`, field `theta3`).
    pub fn new(
        model: KneedModel,
        cfg: SimConfig,
        mut ctrl: C,
        t0: f64,
        x0: KneedState,
    ) -> Result<Self, ParamError> {
        cfg.validate()?;
        check_finite("t0", t0, "s")?;
        if let Err(e) = x0.check_finite() {
            return Err(ParamError {
                field: e.field,
                kind: ParamErrorKind::NonFinite,
                value: f64::NAN,
                range: (f64::NEG_INFINITY, f64::INFINITY),
                unit: "rad",
            });
        }
        if x0.knee_angle() < 0.0 {
            return Err(ParamError {
                field: "theta3",
                kind: ParamErrorKind::OutOfRange,
                value: x0.theta[2],
                range: (x0.theta[1], x0.theta[1] + core::f64::consts::PI),
                unit: "rad",
            });
        }
        ctrl.begin_step(&model, t0, &x0);
        let vc = VirtualCompass::straight(&model);
        let blank = KneedPoint {
            t: t0,
            x: x0,
            work: [0.0; 2],
            ddtheta: Vector3::zeros(),
            out: ControlOutput::zero(Default::default()),
            reaction: GroundReaction {
                world: Vector2::zeros(),
                r_t: 0.0,
                r_n: 0.0,
            },
            x_g: 0.0,
            clearance: 0.0,
            guards: [None; NG],
            dx: X8::zeros(),
        };
        let mut sim = Self {
            model,
            cfg,
            ctrl,
            phase: Phase::ThreeLinkI,
            vc,
            t0,
            n_next: 1,
            point: blank,
            pre_point: blank,
            pre_phase: Phase::ThreeLinkI,
            steps: 0,
            t_step: t0,
            max_step_time: DEFAULT_MAX_STEP_TIME,
            stance_foot: Vector2::zeros(),
            events_this_step: 0,
            rk4_steps: 0,
            ended: None,
        };
        sim.point = sim.eval3(t0, &pack8(&x0, [0.0; 2]));
        sim.pre_point = sim.point;
        sim.ended = sim.check_falls_now().or_else(|| sim.check_knee_flexes());
        Ok(sim)
    }

    /// Sets the step time limit (s, in `(0, 1e6]`).
    ///
    /// # Errors
    /// [`ParamError`] for `max_step_time`.
    pub fn set_max_step_time(&mut self, s: f64) -> Result<(), ParamError> {
        self.max_step_time = check_range("max_step_time", s, 0.0, 1e6, "s")?;
        Ok(())
    }
    /// The step time limit, s.
    pub fn max_step_time(&self) -> f64 {
        self.max_step_time
    }
    /// The 3-link model.
    pub fn model(&self) -> &KneedModel {
        &self.model
    }
    /// The locked model of the current (or last) locked mode.
    pub fn locked_model(&self) -> &VirtualCompass {
        &self.vc
    }
    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }
    /// The controller.
    pub fn controller(&self) -> &C {
        &self.ctrl
    }
    /// The current mode.
    pub fn phase(&self) -> Phase {
        self.phase
    }
    /// The current point.
    pub fn point(&self) -> &KneedPoint {
        &self.point
    }
    /// The point just before the last event.
    pub fn pre_event_point(&self) -> &KneedPoint {
        &self.pre_point
    }
    /// The mode of [`pre_event_point`](Self::pre_event_point).
    pub fn pre_event_phase(&self) -> Phase {
        self.pre_phase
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
    pub fn ended(&self) -> Option<KneedOutcome> {
        self.ended
    }

    #[inline]
    fn deriv3(&self, t: f64, x: &X8) -> (X8, ControlOutput, Vector3<f64>) {
        let s = state8(x);
        let out = self.ctrl.compute(&self.model, t, &s);
        let dd = self.model.forward_dynamics(&s, &out.u);
        let (p, pa) = work_rates(x[3], x[4], &out.u);
        (X8::from([x[3], x[4], x[5], dd[0], dd[1], dd[2], p, pa]), out, dd)
    }

    #[inline]
    fn deriv2(&self, t: f64, x: &X6) -> (X6, ControlOutput, Vector2<f64>) {
        let s = state6(x);
        let out = self.ctrl.compute(&self.model, t, &self.vc.embed(&s));
        let dd = self.vc.forward_dynamics(&s, &out.u);
        let (p, pa) = work_rates(x[2], x[3], &out.u);
        (X6::new(x[2], x[3], dd[0], dd[1], p, pa), out, dd)
    }

    fn eval3(&self, t: f64, x: &X8) -> KneedPoint {
        let (dx, out, dd) = self.deriv3(t, x);
        self.finish_point(t, state8(x), [x[6], x[7]], dd, out, dx)
    }

    fn eval2(&self, t: f64, x: &X6) -> KneedPoint {
        let (d6, out, dd) = self.deriv2(t, x);
        let s = self.vc.embed(&state6(x));
        let dx = X8::from([d6[0], d6[1], d6[1], d6[2], d6[3], d6[3], d6[4], d6[5]]);
        self.finish_point(
            t,
            s,
            [x[4], x[5]],
            VirtualCompass::embed_acceleration(&dd),
            out,
            dx,
        )
    }

    fn finish_point(
        &self,
        t: f64,
        x: KneedState,
        work: [f64; 2],
        dd: Vector3<f64>,
        out: ControlOutput,
        dx: X8,
    ) -> KneedPoint {
        let m = &self.model;
        let k = m.kinematics(&x.theta);
        let reaction = m.ground_reaction(&x, &dd);
        let (sp, cp) = ecc_core::math::sin_cos(m.params().phi);
        let clearance = k.swing_foot[0] * sp + k.swing_foot[1] * cp;
        let x_g = k.com[0];
        let mut guards = [None; NG];
        // The straight leg's angle form holds only on the stance foot's surface; with a ground
        // drop every phase uses the swing foot's depth below the next foothold.
        guards[G_HEEL] = Some(match self.phase {
            Phase::Compass if m.ground_drop() == 0.0 => x.theta[0] + x.theta[1] - 2.0 * m.params().phi,
            _ => m.heel_strike_depth(clearance),
        });
        match self.phase {
            Phase::ThreeLinkI => {
                guards[G_LOCK] = Some(x.dtheta[1] - x.dtheta[2]);
                guards[G_KNEE] = Some(x.theta[1] - x.theta[2]);
            }
            Phase::VirtualCompass => guards[G_UNLOCK] = Some(x_g),
            Phase::ThreeLinkII => guards[G_KNEE] = Some(x.theta[1] - x.theta[2]),
            Phase::Compass => {}
        }
        let f = &self.cfg.falls;
        let hip_height = k.hip[0] * sp + k.hip[1] * cp;
        guards[G_HIP] = Some(f.hip_height_min * m.l1() - hip_height);
        if f.backward {
            guards[G_BACK] = Some(-x.dtheta[0]);
        }
        if f.lift_off {
            guards[G_LIFT] = Some(-reaction.r_n);
        }
        if let Some(mu) = f.friction {
            guards[G_SLIP] = Some(reaction.r_t.abs() - mu * reaction.r_n);
        }
        KneedPoint {
            t,
            x,
            work,
            ddtheta: dd,
            out,
            reaction,
            x_g,
            clearance,
            guards,
            dx,
        }
    }

    /// RK4 from the current point over `tau` in the current mode's coordinates, then evaluated.
    fn integrate_from_point(&self, tau: f64) -> KneedPoint {
        let p = &self.point;
        if self.phase.knee_locked() {
            let x = pack6(&p.x, p.work);
            let k1 = X6::new(p.dx[0], p.dx[1], p.dx[3], p.dx[4], p.dx[6], p.dx[7]);
            let mut f = |t: f64, x: &X6| self.deriv2(t, x).0;
            let x1 = rk4_step_with_k1(&mut f, p.t, &x, &k1, tau);
            self.eval2(p.t + tau, &x1)
        } else {
            let x = pack8(&p.x, p.work);
            let mut f = |t: f64, x: &X8| self.deriv3(t, x).0;
            let x1 = rk4_step_with_k1(&mut f, p.t, &x, &p.dx, tau);
            self.eval3(p.t + tau, &x1)
        }
    }

    /// Re-evaluates a point's state in the (new) current mode.
    fn reevaluate(&self, t: f64, x: &KneedState, work: [f64; 2]) -> KneedPoint {
        if self.phase.knee_locked() {
            self.eval2(t, &pack6(x, work))
        } else {
            self.eval3(t, &pack8(x, work))
        }
    }

    fn fall_of_guard(i: usize) -> FallReason {
        match i {
            G_BACK => FallReason::Backward,
            G_LIFT => FallReason::StanceFootLiftOff,
            G_SLIP => FallReason::Slip,
            _ => FallReason::HipTooLow,
        }
    }

    /// A fall that already holds at the current point (after an event or at the start).
    fn check_falls_now(&self) -> Option<KneedOutcome> {
        let p = &self.point;
        if !(p.x.is_finite() && p.work.iter().all(|v| v.is_finite())) {
            return Some(KneedOutcome::Error {
                t: p.t,
                reason: SimErrorKind::NonFiniteState,
            });
        }
        for i in FALL_GUARDS {
            if p.guards[i].is_some_and(|g| g >= 0.0) {
                return Some(KneedOutcome::Fell {
                    t: p.t,
                    reason: Self::fall_of_guard(i),
                });
            }
        }
        None
    }

    /// In phase I with the knee straight, the knee must start to flex: a positive flexion rate, or
    /// a zero rate and a positive flexion acceleration. Otherwise the stop would be loaded in
    /// hyper-extension, which the free-knee mode cannot represent.
    fn check_knee_flexes(&self) -> Option<KneedOutcome> {
        let p = &self.point;
        if self.phase != Phase::ThreeLinkI || p.x.knee_angle() > 0.0 {
            return None;
        }
        let rate = p.x.knee_rate();
        let acc = p.ddtheta[2] - p.ddtheta[1];
        if rate > 0.0 || (rate == 0.0 && acc > 0.0) {
            None
        } else {
            Some(KneedOutcome::OutOfSequence {
                t: p.t,
                phase: self.phase,
                violation: SequenceViolation::KneeDoesNotFlex,
            })
        }
    }

    fn end(&mut self, o: KneedOutcome) -> KneedAdvance {
        self.ended = Some(o);
        KneedAdvance::Ended(o)
    }

    fn violation(&self, t: f64, v: SequenceViolation) -> KneedOutcome {
        KneedOutcome::OutOfSequence {
            t,
            phase: self.phase,
            violation: v,
        }
    }

    /// Integrates to the next grid point, or to the first transition before it.
    pub fn advance(&mut self) -> KneedAdvance {
        if let Some(o) = self.ended {
            return KneedAdvance::Ended(o);
        }
        if self.point.t - self.t_step > self.max_step_time {
            let o = self.violation(self.point.t, SequenceViolation::StepTimeout);
            return self.end(o);
        }
        // Sampled lock-off: the knee locked after the CoM had already passed the stance foot.
        if self.phase == Phase::VirtualCompass && self.point.x_g >= 0.0 {
            self.events_this_step += 1;
            self.pre_point = self.point;
            self.pre_phase = self.phase;
            let ev = self.lock_off();
            return self.after_event(ev);
        }
        let t_grid = self.t0 + self.n_next as f64 * self.cfg.h;
        let tau = t_grid - self.point.t;
        let end = self.integrate_from_point(tau);
        self.rk4_steps += 1;
        if !(end.x.is_finite() && end.work.iter().all(|v| v.is_finite())) {
            let o = KneedOutcome::Error {
                t: self.point.t,
                reason: SimErrorKind::NonFiniteState,
            };
            return self.end(o);
        }

        // Which guards fire on (t, t + tau]?
        let mut best: Option<(usize, KneedPoint)> = None;
        let mut fired = [None::<f64>; NG]; // tau_lo of each fired guard
        for (i, fired_at) in fired.iter_mut().enumerate() {
            let (Some(g0), Some(g1)) = (self.point.guards[i], end.guards[i]) else {
                continue;
            };
            if !(g0 < 0.0 && g1 >= 0.0) {
                continue;
            }
            let root = isolate(
                |s| self.integrate_from_point(s).guards[i].unwrap_or(-1.0),
                tau,
                g0,
                g1,
                self.cfg.event_tol,
                200,
            );
            let p = self.integrate_from_point(root.tau_hi);
            if i == G_HEEL {
                // The foot touching the ground behind (or, for the straight leg, before the legs
                // cross) is the mid-stance scuff, not an impact.
                let real = match self.phase {
                    Phase::Compass => p.x.theta[0] - p.x.theta[1] > 0.0,
                    _ => self.model.swing_foot_ahead(&p.x.theta) > 0.0,
                };
                if !real {
                    continue;
                }
            }
            *fired_at = Some(root.tau_lo);
            if best.as_ref().is_none_or(|(_, bp)| p.t < bp.t) {
                best = Some((i, p));
            }
        }
        let Some((first, p_event)) = best else {
            self.point = end;
            self.n_next += 1;
            self.events_this_step = 0;
            return KneedAdvance::Grid;
        };

        let t_ev = p_event.t;
        let t_start = self.point.t;
        let coincident = |i: usize| i == first || fired[i].is_some_and(|lo| t_start + lo <= t_ev);
        self.events_this_step += 1;
        if self.events_this_step > self.cfg.max_events_per_step {
            let o = KneedOutcome::Error {
                t: t_ev,
                reason: SimErrorKind::TooManyEvents,
            };
            return self.end(o);
        }
        self.pre_point = p_event;
        self.pre_phase = self.phase;
        self.point = p_event;
        self.rk4_steps += 1;
        if (t_ev - t_grid).abs() <= self.cfg.event_tol {
            self.n_next += 1; // the event sits on the grid point itself
        }
        // Falls first.
        for i in FALL_GUARDS {
            if coincident(i) {
                let o = KneedOutcome::Fell {
                    t: t_ev,
                    reason: Self::fall_of_guard(i),
                };
                return self.end(o);
            }
        }
        let ev = if coincident(G_HEEL) {
            if self.phase != Phase::Compass {
                let o = self.violation(t_ev, SequenceViolation::HeelStrikeOutOfPhase);
                return self.end(o);
            }
            match self.heel_strike() {
                Ok(ev) => ev,
                Err(o) => return self.end(o),
            }
        } else if coincident(G_KNEE) {
            if self.phase != Phase::ThreeLinkII {
                let o = self.violation(t_ev, SequenceViolation::KneeStrikeBeforeLock);
                return self.end(o);
            }
            self.knee_strike()
        } else if coincident(G_LOCK) {
            match self.lock_on() {
                Ok(ev) => ev,
                Err(o) => return self.end(o),
            }
        } else {
            self.lock_off()
        };
        self.after_event(ev)
    }

    /// Post-event checks: a violation or fall that holds right after the reset ends the run at the
    /// next call, so the event itself is still reported.
    fn after_event(&mut self, ev: KneedEvent) -> KneedAdvance {
        let late_heel = self.phase == Phase::Compass
            && self.point.guards[G_HEEL].is_some_and(|g| g >= 0.0)
            && self.point.x.theta[0] - self.point.x.theta[1] > 0.0;
        self.ended = self
            .check_falls_now()
            .or_else(|| self.check_knee_flexes())
            .or_else(|| {
                late_heel.then(|| self.violation(self.point.t, SequenceViolation::HeelStrikeOutOfPhase))
            });
        KneedAdvance::Event(ev)
    }

    fn event(
        &self,
        transition: Transition,
        before: Phase,
        pre: KneedState,
        energy_change: f64,
    ) -> KneedEvent {
        KneedEvent {
            t: self.point.t,
            transition,
            step: self.steps,
            phase_before: before,
            phase_after: self.phase,
            pre,
            post: self.point.x,
            energy_change,
            knee_impulse: 0.0,
            impulse: [0.0; 2],
        }
    }

    /// Transition 3, the active knee lock-on: Eq. 41's map where `J_I dtheta = 0` → virtual compass at the
    /// knee's current angle.
    fn lock_on(&mut self) -> Result<KneedEvent, KneedOutcome> {
        let (t, pre, work) = (self.point.t, self.point.x, self.point.work);
        let ks = knee_strike(&self.model, &pre);
        self.vc = VirtualCompass::new(&self.model, pre.knee_angle())
            .map_err(|_| self.violation(t, SequenceViolation::KneeOutOfRange))?;
        let before = self.phase;
        self.phase = Phase::VirtualCompass;
        self.point = self.reevaluate(t, &ks.post, work);
        let mut ev = self.event(Transition::LockOn, before, pre, ks.energy_change);
        ev.knee_impulse = ks.impulse;
        Ok(ev)
    }

    /// Transition 5, the active knee lock-off: the identity on the state, 3-link phase II.
    fn lock_off(&mut self) -> KneedEvent {
        let (t, pre, work) = (self.point.t, self.point.x, self.point.work);
        let e_pre = self.vc.energy(&VirtualCompass::reduce(&pre));
        let before = self.phase;
        self.phase = Phase::ThreeLinkII;
        self.point = self.reevaluate(t, &pre, work);
        let de = self.model.energy(&self.point.x) - e_pre;
        self.event(Transition::LockOff, before, pre, de)
    }

    /// Transition 7, the passive knee strike (Eqs. 41–43) → compass phase.
    fn knee_strike(&mut self) -> KneedEvent {
        let (t, pre, work) = (self.point.t, self.point.x, self.point.work);
        let ks = knee_strike(&self.model, &pre);
        let before = self.phase;
        self.phase = Phase::Compass;
        self.vc = VirtualCompass::straight(&self.model);
        // The knee is exactly straight from here on: the stop is the lock.
        let mut post = ks.post;
        post.theta[2] = post.theta[1];
        self.point = self.reevaluate(t, &post, work);
        let mut ev = self.event(Transition::KneeStrike, before, pre, ks.energy_change);
        ev.knee_impulse = ks.impulse;
        ev
    }

    /// Transition 9, the heel strike with both knees straight, relabelling, release of the new swing knee.
    fn heel_strike(&mut self) -> Result<KneedEvent, KneedOutcome> {
        let (t, pre, work) = (self.point.t, self.point.x, self.point.work);
        let hs = heel_strike(&self.model, &VirtualCompass::reduce(&pre));
        if self.cfg.falls.impact_lift_off && !hs.trailing_foot_lifts_off() {
            return Err(KneedOutcome::Fell {
                t,
                reason: FallReason::NoLiftOffAtImpact,
            });
        }
        self.stance_foot += self.model.kinematics(&pre.theta).swing_foot;
        self.steps += 1;
        self.t_step = t;
        self.ctrl.begin_step(&self.model, t, &hs.post);
        let before = self.phase;
        self.phase = Phase::ThreeLinkI;
        self.vc = VirtualCompass::straight(&self.model);
        self.point = self.reevaluate(t, &hs.post, work);
        let mut ev = self.event(Transition::HeelStrike, before, pre, hs.energy_change);
        ev.impulse = [hs.impulse[0], hs.impulse[1]];
        Ok(ev)
    }
}

impl WalkEvent for KneedEvent {
    type State = KneedState;
    fn t(&self) -> f64 {
        self.t
    }
    fn step(&self) -> u32 {
        self.step
    }
    fn is_heel_strike(&self) -> bool {
        self.transition == Transition::HeelStrike
    }
    fn pre(&self) -> &KneedState {
        &self.pre
    }
    fn post(&self) -> &KneedState {
        &self.post
    }
}

impl WalkOutcome for KneedOutcome {
    fn walking(steps: u32) -> Self {
        KneedOutcome::Walking { steps }
    }
    fn is_walking(&self) -> bool {
        KneedOutcome::is_walking(self)
    }
}

impl<C: KneedController> Sim for KneedHybrid<C> {
    type Batch = crate::walker::OneByOne<Self>;
    type Model = KneedModel;
    fn advance(&mut self) -> KneedAdvance {
        KneedHybrid::advance(self)
    }
    fn model(&self) -> &KneedModel {
        &self.model
    }
    fn t(&self) -> f64 {
        self.point.t
    }
    fn steps(&self) -> u32 {
        self.steps
    }
    fn rk4_steps(&self) -> u64 {
        self.rk4_steps
    }
    fn ended(&self) -> Option<KneedOutcome> {
        self.ended
    }
    fn state(&self) -> KneedState {
        self.point.x
    }
    fn mode(&self) -> Phase {
        self.phase
    }
    fn tag(&self) -> Tag {
        Tag {
            mode: self.phase.number(),
            step: self.steps,
            foot: [self.stance_foot[0], self.stance_foot[1]],
        }
    }
    fn view(&self, pre_event: bool) -> PointView {
        let (p, phase) = if pre_event {
            (&self.pre_point, self.pre_phase)
        } else {
            (&self.point, self.phase)
        };
        PointView {
            t: p.t,
            work: p.work,
            u: [p.out.u[0], p.out.u[1]],
            zmp: p.zmp(),
            mode: phase.number(),
            clearance: p.clearance,
        }
    }
    fn sample(&self, pre_event: bool, tag: &Tag) -> crate::kneed::KneedSample {
        let p = if pre_event { &self.pre_point } else { &self.point };
        crate::kneed::KneedSample::of(&self.model, p, tag)
    }
}
