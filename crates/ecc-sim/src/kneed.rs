//! The kneed biped's walking cycle (§6, Fig. 11) as an explicit hybrid automaton, its run driver,
//! the `fig12` scenario and the Poincaré fixed point on the post-heel-strike section.
//!
//! # The automaton
//!
//! Fig. 11's nine phases are four continuous modes (2, 4, 6, 8) joined by four transitions
//! (3, 5, 7, 9); "1. Start" is [`KneedHybrid::new`]:
//!
//! | mode | DoF | model | leaves by | guard (fires rising through 0) | to |
//! |---|---|---|---|---|---|
//! | 2. 3-link phase I | 3 | [`KneedModel`] | 3. active knee lock-on | `dtheta2 - dtheta3` (the knee turns from flexing to extending) | 4 |
//! | 4. virtual compass | 2 | [`VirtualCompass`] at the lock angle | 5. active lock-off | `X_g` (CoM passes the stance foot) | 6 |
//! | 6. 3-link phase II | 3 | [`KneedModel`] | 7. passive knee strike | `theta2 - theta3` (the knee reaches full extension) | 8 |
//! | 8. compass phase | 2 | straight [`VirtualCompass`] | 9. heel strike | `theta1 + theta2 - 2 phi`, legs crossed | 2 |
//!
//! Reset maps: 3 is the knee-strike map of Eq. 41 applied where `J_I dtheta = 0` (no loss to
//! round-off, Eq. 43); 5 is the identity (the constraint is released; the knee moves on with zero
//! relative velocity); 7 is Eq. 41 with the loss of Eq. 43; 9 is the 2-link heel strike with the
//! legs' inertia, the relabelling, and the release of the new swing knee (straight, no relative
//! velocity: lossless). Every transition is a [`KneedEvent`] with its energy change.
//!
//! The heel-strike surface is watched in every mode: in the compass phase as for the compass walker
//! (the rising crossing of `theta1 + theta2 - 2 phi` once the legs have crossed), in the others as the
//! swing foot's depth below the surface, counted only when the foot is ahead of the stance foot —
//! touching the ground behind or under the stance foot is the mid-stance scuff, not an impact.
//!
//! Out-of-sequence behaviour ends the run with [`KneedOutcome::OutOfSequence`], never a hang:
//! - the knee does not flex when released after a heel strike (it would hyper-extend into the stop);
//! - the knee reaches full extension in phase I (impossible before the lock condition, kept as a
//!   guard for safety);
//! - the swing foot reaches the ground ahead of the stance foot with the knee free or bent (a heel
//!   strike outside the compass phase);
//! - a step lasts longer than [`KneedHybrid::max_step_time`] (e.g. the knee never reaches a lock
//!   condition, or the CoM never passes the stance foot).
//!
//! Sampled rule: if the knee locks when the CoM has already passed the stance foot (`X_g >= 0`), the
//! lock-off fires at once (a virtual compass phase of zero length), as controller switches do.
//! Falls (hip too low, `dtheta1 <= 0`, `R_n <= 0`, optional slip, no lift-off at impact) are those
//! of the compass simulator ([`crate::hybrid`]).
//!
//! # Integration
//!
//! Fixed-step RK4 ([`ecc_core::rk4`], default `h = 1 ms`) on `[theta, dtheta, W, W_abs]` with `W =
//! ∫ dthetaᵀ S u dt` and `W_abs = ∫ |u1 dtheta1| + |u2 (dtheta1 - dtheta2)| dt`: 8 entries in the
//! 3-link modes, 6 in the locked modes (the locked phases integrate the 2-DoF model, not a stiff
//! 3-link one). Events are located inside the step by [`crate::event::isolate`] on the half-open
//! interval `(t0, t1]` to the configured tolerance (default `1e-13 s`), so a state that starts on a
//! surface (a post-impact state) never fires at its own start.
//!
//! ```
//! use ecc_sim::kneed::{fig12, fixed_point, poincare_config, section_of, Transition};
//!
//! let sc = fig12(); // Table 2, ECC lambda = 5.0 J/s, mu = 4.0
//! let r = sc.simulate()?;
//! assert!(r.outcome.is_walking());
//! assert_eq!(r.events[0].transition, Transition::LockOn);
//! let guess = section_of(&r.steps.last().unwrap().post_impact);
//! let fp = fixed_point(&sc.model, &sc.controller, &poincare_config(&sc), &guess)?;
//! assert!(fp.is_stable()); // every multiplier inside the unit circle
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::event::isolate;
use crate::hybrid::SimConfig;
use crate::log::schema::{
    line_type, FgColor, FgEntity, FgLine, FgPose, FgSceneUpdate, FgSphere, FgTime, FgVec3, Topic,
};
use crate::log::{LogError, LogMeta, LogOptions, McapLogger, WORLD_FRAME};
use crate::output::{OutputFile, OutputPath};
use crate::poincare::{spectrum, FixedPoint, PoincareConfig, Return, SectionPoint};
use crate::record::{FallReason, SimErrorKind};
use crate::rk4::rk4_step_with_k1;
use crate::run::{Flow, Progress, PROGRESS_EVERY};
use ecc_core::contact::GroundReaction;
use ecc_core::control::ControlOutput;
use ecc_core::error::{check_finite, check_range, ParamError, ParamErrorKind};
use ecc_core::kneed::{heel_strike, knee_strike, KneedController, KneedEcc, VirtualCompass};
use ecc_core::model::kneed::{KneedModel, KneedParams, KneedState};
use ecc_core::state::CompassState;
use nalgebra::{Matrix3, SVector, Vector2, Vector3};
use serde_json::{json, Value};
use std::collections::VecDeque;
use std::io::{self, Seek, Write};
use std::path::Path;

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

/// What one call of [`KneedHybrid::advance`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum KneedAdvance {
    /// Reached the next grid point with no event.
    Grid,
    /// Stopped at a transition (the state is the post-event state; the grid resumes next call).
    Event(KneedEvent),
    /// The run cannot go on.
    Ended(KneedOutcome),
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
        guards[G_HEEL] = Some(match self.phase {
            Phase::Compass => x.theta[0] + x.theta[1] - 2.0 * m.params().phi,
            _ => -clearance,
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

// ---------------------------------------------------------------------------------------------
// Records and the run driver.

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
    fn of(model: &KneedModel, p: &KneedPoint, phase: Phase, step: u32, foot: Vector2<f64>) -> Self {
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
            phase: phase.number(),
            status: p.out.status.bits(),
            step,
            stance_foot: [foot[0], foot[1]],
        }
    }
}

/// Summary of one walking step, from one heel strike (or the start) to the next.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KneedStepSummary {
    /// Step number, 0-based (step 0 starts at the run's start).
    pub index: u32,
    /// Start time, s.
    pub t_start: f64,
    /// Duration, s.
    pub period: f64,
    /// Distance between the feet at the heel strike, m.
    pub length: f64,
    /// `length / period`, m/s.
    pub speed: f64,
    /// Mechanical work put in, `∫ dthetaᵀ S u dt`, J (`lambda * period` under ECC).
    pub energy_input: f64,
    /// `∫ |u1 dtheta1| + |u2 (dtheta1 - dtheta2)| dt`, J.
    pub actuator_work: f64,
    /// Cost of transport `actuator_work / (m_total g length)`.
    pub cost_of_transport: f64,
    /// Largest `|u1|` on the step's grid and event points, N·m.
    pub max_abs_u1: f64,
    /// Largest `|u2|`, N·m.
    pub max_abs_u2: f64,
    /// Times of lock-on, lock-off and knee strike from the step's start, s (NaN if absent).
    pub t_transitions: [f64; 3],
    /// Knee angle `theta3 - theta2` at lock-on, rad (NaN if absent).
    pub lock_knee_angle: f64,
    /// Energy change at lock-on, lock-off, knee strike, heel strike, J (NaN if absent).
    pub energy_change: [f64; 4],
    /// Smallest swing-foot height between lock-on and the knee strike (the foot passing the stance
    /// leg), m (NaN if absent).
    pub min_swing_clearance: f64,
    /// Post-impact state at the step's end (relabelled, knee released).
    pub post_impact: KneedState,
}

/// Everything a kneed run produced.
#[derive(Debug, Clone, PartialEq)]
pub struct KneedSimResult {
    /// Recorded samples (empty when recording is off).
    pub series: KneedTimeSeries,
    /// Every transition in order.
    pub events: Vec<KneedEvent>,
    /// One per completed step.
    pub steps: Vec<KneedStepSummary>,
    /// Why the run ended.
    pub outcome: KneedOutcome,
    /// Final time, s.
    pub t_final: f64,
    /// Final 3-link state.
    pub x_final: KneedState,
    /// Final mode.
    pub phase_final: Phase,
    /// Integration steps taken.
    pub rk4_steps: u64,
}

struct StepAcc {
    t_start: f64,
    w0: [f64; 2],
    max_u: [f64; 2],
    t_tr: [f64; 3],
    lock_angle: f64,
    de: [f64; 4],
    min_clear: f64,
}

impl StepAcc {
    fn new(p: &KneedPoint) -> Self {
        let mut s = Self {
            t_start: p.t,
            w0: p.work,
            max_u: [0.0; 2],
            t_tr: [f64::NAN; 3],
            lock_angle: f64::NAN,
            de: [f64::NAN; 4],
            min_clear: f64::NAN,
        };
        s.add(p, Phase::ThreeLinkI);
        s
    }
    fn add(&mut self, p: &KneedPoint, phase: Phase) {
        self.max_u[0] = self.max_u[0].max(p.out.u[0].abs());
        self.max_u[1] = self.max_u[1].max(p.out.u[1].abs());
        if matches!(phase, Phase::VirtualCompass | Phase::ThreeLinkII) {
            self.min_clear = if self.min_clear.is_nan() {
                p.clearance
            } else {
                self.min_clear.min(p.clearance)
            };
        }
    }
}

/// What a kneed run hands out while it runs: the one run loop ([`run_observed`]) feeds the
/// in-memory [`KneedRecorder`] behind [`simulate`] and the streaming writers of the command line
/// ([`KneedLog`], the CSV rows) alike, as [`crate::run::RunObserver`] does for the compass walker.
///
/// Calls come in time order. At a transition: [`event`](Self::event), then (at a heel strike)
/// [`step`](Self::step), then the samples just before and just after it (both at the event's
/// time). [`progress`](Self::progress) comes every [`PROGRESS_EVERY`] grid steps and once at the
/// end: it is the place to poll for an interrupt.
pub trait KneedObserver {
    /// A recorded sample (decimated by `record_every`; none when it is 0).
    fn sample(&mut self, s: &KneedSample) -> Flow;
    /// A transition of Fig. 11.
    fn event(&mut self, e: &KneedEvent) -> Flow;
    /// A completed step, at its heel strike.
    fn step(&mut self, s: &KneedStepSummary) -> Flow;
    /// How far the run has got.
    fn progress(&mut self, p: &Progress) -> Flow;
}

/// The in-memory observer: the whole time series, transitions and step summaries, reserved up
/// front from the duration so that the stepping loop does not allocate.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct KneedRecorder {
    /// The samples.
    pub series: KneedTimeSeries,
    /// The transitions.
    pub events: Vec<KneedEvent>,
    /// The step summaries.
    pub steps: Vec<KneedStepSummary>,
}

impl KneedRecorder {
    /// With room for a run of `cfg` (a valid one: [`SimConfig::validate`]; the estimate saturates
    /// for any other).
    pub fn for_config(cfg: &SimConfig) -> Self {
        let n_grid = (cfg.duration / cfg.h).ceil() as usize;
        // Four transitions per step, steps of ~0.3 s at least.
        let est_events = ((cfg.duration / 0.075).ceil() as usize).saturating_add(16);
        let cap = if cfg.record_every == 0 {
            0
        } else {
            (n_grid / cfg.record_every as usize)
                .saturating_add(2)
                .saturating_add(est_events.saturating_mul(2))
        };
        Self {
            series: KneedTimeSeries::with_capacity(cap),
            events: Vec::with_capacity(est_events),
            steps: Vec::with_capacity(est_events / 4 + 1),
        }
    }

    /// The run's result from what was recorded and how it ended.
    pub fn into_result(self, end: KneedRunEnd) -> KneedSimResult {
        KneedSimResult {
            series: self.series,
            events: self.events,
            steps: self.steps,
            outcome: end.outcome,
            t_final: end.t_final,
            x_final: end.x_final,
            phase_final: end.phase_final,
            rk4_steps: end.rk4_steps,
        }
    }
}

impl KneedObserver for KneedRecorder {
    #[inline]
    fn sample(&mut self, s: &KneedSample) -> Flow {
        self.series.push(s);
        Flow::Continue
    }
    #[inline]
    fn event(&mut self, e: &KneedEvent) -> Flow {
        self.events.push(*e);
        Flow::Continue
    }
    #[inline]
    fn step(&mut self, s: &KneedStepSummary) -> Flow {
        self.steps.push(*s);
        Flow::Continue
    }
    #[inline]
    fn progress(&mut self, _p: &Progress) -> Flow {
        Flow::Continue
    }
}

/// A [`KneedRecorder`] whose progress reports ask `interrupted` whether to stop.
struct PolledRecorder<'a> {
    rec: KneedRecorder,
    interrupted: &'a mut dyn FnMut() -> bool,
}

impl KneedObserver for PolledRecorder<'_> {
    #[inline]
    fn sample(&mut self, s: &KneedSample) -> Flow {
        self.rec.sample(s)
    }
    #[inline]
    fn event(&mut self, e: &KneedEvent) -> Flow {
        self.rec.event(e)
    }
    #[inline]
    fn step(&mut self, s: &KneedStepSummary) -> Flow {
        self.rec.step(s)
    }
    fn progress(&mut self, _p: &Progress) -> Flow {
        if (self.interrupted)() {
            Flow::Stop
        } else {
            Flow::Continue
        }
    }
}

/// How a kneed run ended ([`run_observed`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KneedRunEnd {
    /// Why it ended (for a stopped run: still walking, with the steps so far).
    pub outcome: KneedOutcome,
    /// Whether an observer stopped it ([`Flow::Stop`]) before its end.
    pub stopped: bool,
    /// Final time, s.
    pub t_final: f64,
    /// Final 3-link state.
    pub x_final: KneedState,
    /// Final mode.
    pub phase_final: Phase,
    /// Integration steps taken.
    pub rk4_steps: u64,
    /// Heel strikes (completed steps).
    pub heel_strikes: u32,
    /// Transitions.
    pub events: u64,
    /// Samples handed to the observer.
    pub samples: u64,
}

impl KneedSimResult {
    /// How the run ended, in the terms of a streamed run ([`run_observed`]).
    pub fn run_end(&self) -> KneedRunEnd {
        KneedRunEnd {
            outcome: self.outcome,
            stopped: false,
            t_final: self.t_final,
            x_final: self.x_final,
            phase_final: self.phase_final,
            rk4_steps: self.rk4_steps,
            heel_strikes: self.steps.len() as u32,
            events: self.events.len() as u64,
            samples: self.series.len() as u64,
        }
    }
}

/// Simulates from `(t0 = 0, x0)` (3-link phase I) until the duration, the step limit, a fall, a
/// sequence violation or an error, and keeps everything in memory ([`KneedRecorder`], reserved
/// before the loop).
///
/// # Errors
/// [`ParamError`] for an invalid configuration or initial state.
pub fn simulate<C: KneedController>(
    model: &KneedModel,
    cfg: &SimConfig,
    ctrl: C,
    x0: &KneedState,
) -> Result<KneedSimResult, ParamError> {
    cfg.validate()?;
    let mut rec = KneedRecorder::for_config(cfg);
    let end = run_observed(model, cfg, ctrl, x0, &mut rec)?;
    Ok(rec.into_result(end))
}

/// [`simulate`] asking `interrupted` every [`PROGRESS_EVERY`] grid steps (about a millisecond
/// of work) and at the end; `Ok(None)` when it said yes.
///
/// # Errors
/// [`ParamError`] for an invalid configuration or initial state.
pub fn simulate_interruptible<C: KneedController>(
    model: &KneedModel,
    cfg: &SimConfig,
    ctrl: C,
    x0: &KneedState,
    interrupted: &mut dyn FnMut() -> bool,
) -> Result<Option<KneedSimResult>, ParamError> {
    cfg.validate()?;
    let mut obs = PolledRecorder {
        rec: KneedRecorder::for_config(cfg),
        interrupted,
    };
    let end = run_observed(model, cfg, ctrl, x0, &mut obs)?;
    Ok((!end.stopped).then(|| obs.rec.into_result(end)))
}

/// The run loop: simulates from `(t0 = 0, x0)` until the duration, the step limit, a fall, a
/// sequence violation, an error or an observer's [`Flow::Stop`], handing every sample,
/// transition, step summary and progress report to `obs` (see [`KneedObserver`] for the order).
/// Nothing is kept here: memory is the observer's.
///
/// # Errors
/// [`ParamError`] for an invalid configuration or initial state (before any call to `obs`).
pub fn run_observed<C: KneedController, O: KneedObserver + ?Sized>(
    model: &KneedModel,
    cfg: &SimConfig,
    ctrl: C,
    x0: &KneedState,
    obs: &mut O,
) -> Result<KneedRunEnd, ParamError> {
    let mut sim = KneedHybrid::new(*model, *cfg, ctrl, 0.0, *x0)?;
    let record = cfg.record_every > 0;
    let (mut samples, mut events) = (0u64, 0u64);
    let mut stopped = false;
    // `?`-like early exit on an observer's `Stop`.
    macro_rules! feed {
        ($call:expr) => {
            if $call == Flow::Stop {
                stopped = true;
                break KneedOutcome::Walking { steps: sim.steps() };
            }
        };
    }
    let sample_now = |sim: &KneedHybrid<C>| {
        KneedSample::of(model, sim.point(), sim.phase(), sim.steps(), sim.stance_foot())
    };
    let report = |sim: &KneedHybrid<C>| Progress {
        t: sim.t(),
        duration: cfg.duration,
        steps: sim.steps(),
        rk4_steps: sim.rk4_steps(),
    };
    let mut acc = StepAcc::new(sim.point());
    let mut n: u64 = 0;
    // Grid steps until the next recorded sample (a countdown instead of a 64-bit `n % every`).
    let mut to_record = cfg.record_every;
    let weight = model.total_mass() * model.params().g;
    if record {
        samples += 1;
        stopped = obs.sample(&sample_now(&sim)) == Flow::Stop;
    }
    let outcome = if stopped {
        KneedOutcome::Walking { steps: 0 }
    } else {
        loop {
            if let Some(o) = sim.ended() {
                break o;
            }
            if sim.t() >= cfg.duration - 0.5 * cfg.event_tol {
                break KneedOutcome::Walking { steps: sim.steps() };
            }
            let (before_phase, before_step, before_foot) = (sim.phase(), sim.steps(), sim.stance_foot());
            match sim.advance() {
                KneedAdvance::Grid => {
                    n += 1;
                    acc.add(sim.point(), sim.phase());
                    if n & (PROGRESS_EVERY - 1) == 0 {
                        feed!(obs.progress(&report(&sim)));
                    }
                    if record {
                        to_record -= 1;
                        if to_record == 0 {
                            to_record = cfg.record_every;
                            samples += 1;
                            feed!(obs.sample(&sample_now(&sim)));
                        }
                    }
                }
                KneedAdvance::Event(ev) => {
                    let pre = *sim.pre_event_point();
                    acc.add(&pre, before_phase);
                    events += 1;
                    feed!(obs.event(&ev));
                    let k = ev.transition.index();
                    acc.de[k] = ev.energy_change;
                    if k < 3 {
                        acc.t_tr[k] = ev.t - acc.t_start;
                    }
                    if ev.transition == Transition::LockOn {
                        acc.lock_angle = ev.pre.knee_angle();
                    }
                    let mut step_done = false;
                    if ev.transition == Transition::HeelStrike {
                        let period = ev.t - acc.t_start;
                        let length = model.kinematics(&ev.pre.theta).swing_foot.norm();
                        let work_abs = pre.work[1] - acc.w0[1];
                        feed!(obs.step(&KneedStepSummary {
                            index: ev.step - 1,
                            t_start: acc.t_start,
                            period,
                            length,
                            speed: if period > 0.0 { length / period } else { 0.0 },
                            energy_input: pre.work[0] - acc.w0[0],
                            actuator_work: work_abs,
                            cost_of_transport: if length > 0.0 {
                                work_abs / (weight * length)
                            } else {
                                f64::INFINITY
                            },
                            max_abs_u1: acc.max_u[0],
                            max_abs_u2: acc.max_u[1],
                            t_transitions: acc.t_tr,
                            lock_knee_angle: acc.lock_angle,
                            energy_change: acc.de,
                            min_swing_clearance: acc.min_clear,
                            post_impact: ev.post,
                        }));
                        acc = StepAcc::new(sim.point());
                        step_done = true;
                    } else {
                        acc.add(sim.point(), sim.phase());
                    }
                    if record {
                        samples += 2;
                        feed!(obs.sample(&KneedSample::of(
                            model,
                            &pre,
                            before_phase,
                            before_step,
                            before_foot
                        )));
                        feed!(obs.sample(&sample_now(&sim)));
                    }
                    if step_done && cfg.max_steps.is_some_and(|m| sim.steps() >= m) {
                        break KneedOutcome::Walking { steps: sim.steps() };
                    }
                }
                KneedAdvance::Ended(o) => {
                    if record {
                        samples += 1;
                        feed!(obs.sample(&sample_now(&sim)));
                    }
                    break o;
                }
            }
        }
    };
    if !stopped && obs.progress(&report(&sim)) == Flow::Stop {
        stopped = true;
    }
    Ok(KneedRunEnd {
        outcome,
        stopped,
        t_final: sim.t(),
        x_final: sim.point().x,
        phase_final: sim.phase(),
        rk4_steps: sim.rk4_steps(),
        heel_strikes: sim.steps(),
        events,
        samples,
    })
}

// ---------------------------------------------------------------------------------------------
// The scenario.

/// A complete kneed-walker case.
#[derive(Debug, Clone, PartialEq)]
pub struct KneedScenario {
    /// Name (log files are named after it).
    pub name: String,
    /// One line on what it shows.
    pub description: String,
    /// The walker.
    pub model: KneedModel,
    /// The controller.
    pub controller: KneedEcc,
    /// Initial state (post heel strike, knee straight and released).
    pub x0: KneedState,
    /// Integrator settings.
    pub sim: SimConfig,
}

/// Names of the built-in kneed scenarios.
pub const NAMED: [&str; 1] = ["fig12"];

/// The initial state of `fig12`, on the post-heel-strike section (Eq. 36): `x0 = [theta2⁺ -
/// theta1⁺, dtheta1⁺, dtheta2⁺] = [0.5, 1.0, 0.5]`, i.e. `theta = [-0.25, 0.25, 0.25]` rad,
/// `dtheta = [1.0, 0.5, 0.5]` rad/s (`alpha = 0.25`). The paper gives none; this one lies in the
/// gait's basin, away from the cycle (`alpha* ≈ 0.2526`, `dtheta* ≈ [1.012, 0.614]`), and every
/// step from it follows Fig. 11's sequence.
pub const FIG12_X0: [f64; 3] = [0.5, 1.0, 0.5];

/// `fig12`: the Table 2 machine on level ground under ECC with a torque ratio (Eq. 40, `lambda =
/// 5.0` J/s, `mu = 4.0`) and the active knee lock (Fig. 11), from [`FIG12_X0`], 10 s at 1 ms.
pub fn fig12() -> KneedScenario {
    let model = match KneedModel::new(KneedParams::table2()) {
        Ok(m) => m,
        Err(e) => panic!("Table 2 is invalid: {e}"),
    };
    KneedScenario {
        name: "fig12".into(),
        description: "kneed biped, ECC with torque ratio and active knee lock: lambda = 5.0 J/s, mu = 4.0 \
                      (Table 2)"
            .into(),
        x0: state_from_section(&model, &SectionPoint::from(FIG12_X0)),
        model,
        controller: KneedEcc::fig12(),
        sim: SimConfig {
            duration: 10.0,
            ..SimConfig::default()
        },
    }
}

impl KneedScenario {
    /// A built-in kneed scenario by name (`fig12`).
    pub fn named(name: &str) -> Option<KneedScenario> {
        match name {
            "fig12" => Some(fig12()),
            _ => None,
        }
    }
    /// Runs it.
    ///
    /// # Errors
    /// [`ParamError`] for an invalid configuration or initial state.
    pub fn simulate(&self) -> Result<KneedSimResult, ParamError> {
        simulate(&self.model, &self.sim, self.controller, &self.x0)
    }
}

// ---------------------------------------------------------------------------------------------
// Poincaré analysis on the post-heel-strike section.

/// Section coordinates `[theta2⁺ - theta1⁺, dtheta1⁺, dtheta2⁺]` (Eq. 36) of a post-heel-strike
/// state (knee straight and released, so `theta3 = theta2`, `dtheta3 = dtheta2`).
pub fn section_of(x: &KneedState) -> SectionPoint {
    SectionPoint::new(x.theta[1] - x.theta[0], x.dtheta[0], x.dtheta[1])
}

/// The post-heel-strike state of a section point: on the surface `theta1 + theta2 = 2 phi`, knee
/// straight and at rest relative to the thigh.
pub fn state_from_section(model: &KneedModel, x: &SectionPoint) -> KneedState {
    let phi = model.params().phi;
    KneedState::straight([phi - 0.5 * x[0], phi + 0.5 * x[0]], [x[1], x[2]])
}

/// Why a kneed return map could not be evaluated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum KneedMapError {
    /// The walker fell, left the sequence or the run stopped before the next heel strike.
    NoReturn(KneedOutcome),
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

impl core::fmt::Display for KneedMapError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            KneedMapError::NoReturn(o) => write!(f, "no return to the section: {o}"),
            KneedMapError::Timeout => f.write_str("no heel strike within the time limit"),
            KneedMapError::NoConvergence { residual } => {
                write!(f, "Newton did not converge (|F(x) - x| = {residual:.3e})")
            }
            KneedMapError::Param(e) => write!(f, "{e}"),
            KneedMapError::Interrupted => f.write_str("interrupted"),
        }
    }
}
impl std::error::Error for KneedMapError {}

/// The return map `F` (Eq. 35) of the kneed walker: one full Fig. 11 cycle from the post-heel-strike
/// state of `x` to the next heel strike.
///
/// # Errors
/// [`KneedMapError`] when the walker does not come back to the section.
pub fn return_map<C: KneedController + Clone>(
    model: &KneedModel,
    ctrl: &C,
    cfg: &SimConfig,
    x: &SectionPoint,
) -> Result<Return, KneedMapError> {
    return_map_interruptible(model, ctrl, cfg, x, &mut || false)
}

/// [`return_map`] asking `interrupted` once per map and every [`PROGRESS_EVERY`] grid steps
/// (about a millisecond of work, whatever the step `h`).
///
/// # Errors
/// As [`return_map`]; [`KneedMapError::Interrupted`] when `interrupted` said yes.
pub fn return_map_interruptible<C: KneedController + Clone>(
    model: &KneedModel,
    ctrl: &C,
    cfg: &SimConfig,
    x: &SectionPoint,
    interrupted: &mut dyn FnMut() -> bool,
) -> Result<Return, KneedMapError> {
    // Once per map as well: one map is a step (~810 grid steps), fewer than the interval below,
    // and Newton evaluates dozens of them.
    if interrupted() {
        return Err(KneedMapError::Interrupted);
    }
    let x0 = state_from_section(model, x);
    let mut sim = KneedHybrid::new(*model, *cfg, ctrl.clone(), 0.0, x0).map_err(KneedMapError::Param)?;
    let mut n: u64 = 0;
    loop {
        if sim.t() >= cfg.duration {
            return Err(KneedMapError::Timeout);
        }
        match sim.advance() {
            KneedAdvance::Event(ev) if ev.transition == Transition::HeelStrike => {
                if let Some(o) = sim.ended() {
                    return Err(KneedMapError::NoReturn(o));
                }
                return Ok(Return {
                    x_next: section_of(&ev.post),
                    period: ev.t,
                    length: model.kinematics(&ev.pre.theta).swing_foot.norm(),
                });
            }
            KneedAdvance::Grid => {
                n += 1;
                if n & (PROGRESS_EVERY - 1) == 0 && interrupted() {
                    return Err(KneedMapError::Interrupted);
                }
            }
            KneedAdvance::Event(_) => {}
            KneedAdvance::Ended(o) => return Err(KneedMapError::NoReturn(o)),
        }
    }
}

/// `∇F` at `x` by central differences with step `d` (6 map evaluations).
///
/// # Errors
/// [`KneedMapError`] if any perturbed run does not return.
pub fn jacobian<C: KneedController + Clone>(
    model: &KneedModel,
    ctrl: &C,
    cfg: &SimConfig,
    x: &SectionPoint,
    d: f64,
) -> Result<Matrix3<f64>, KneedMapError> {
    jacobian_interruptible(model, ctrl, cfg, x, d, &mut || false)
}

/// [`jacobian`] asking `interrupted` inside every map ([`return_map_interruptible`]).
///
/// # Errors
/// As [`jacobian`]; [`KneedMapError::Interrupted`] when `interrupted` said yes.
pub fn jacobian_interruptible<C: KneedController + Clone>(
    model: &KneedModel,
    ctrl: &C,
    cfg: &SimConfig,
    x: &SectionPoint,
    d: f64,
    interrupted: &mut dyn FnMut() -> bool,
) -> Result<Matrix3<f64>, KneedMapError> {
    let mut j = Matrix3::zeros();
    for k in 0..3 {
        let (mut xp, mut xm) = (*x, *x);
        xp[k] += d;
        xm[k] -= d;
        let fp = return_map_interruptible(model, ctrl, cfg, &xp, interrupted)?.x_next;
        let fm = return_map_interruptible(model, ctrl, cfg, &xm, interrupted)?.x_next;
        j.set_column(k, &((fp - fm) / (2.0 * d)));
    }
    Ok(j)
}

/// Newton's method on `F(x) - x` from `guess` (damped, as [`crate::poincare::fixed_point`]), then
/// `∇F`, its multipliers and singular values.
///
/// # Errors
/// [`KneedMapError`] when a return fails or Newton does not converge.
pub fn fixed_point<C: KneedController + Clone>(
    model: &KneedModel,
    ctrl: &C,
    cfg: &PoincareConfig,
    guess: &SectionPoint,
) -> Result<FixedPoint, KneedMapError> {
    fixed_point_interruptible(model, ctrl, cfg, guess, &mut || false)
}

/// [`fixed_point`] asking `interrupted` at bounded intervals of work (inside every return map,
/// see [`return_map_interruptible`]).
///
/// # Errors
/// As [`fixed_point`]; [`KneedMapError::Interrupted`] when `interrupted` said yes.
pub fn fixed_point_interruptible<C: KneedController + Clone>(
    model: &KneedModel,
    ctrl: &C,
    cfg: &PoincareConfig,
    guess: &SectionPoint,
    interrupted: &mut dyn FnMut() -> bool,
) -> Result<FixedPoint, KneedMapError> {
    let mut x = *guess;
    let mut residual = f64::INFINITY;
    let mut iterations = 0;
    let mut ret = return_map_interruptible(model, ctrl, &cfg.sim, &x, interrupted)?;
    for _ in 0..cfg.max_iter {
        let r = ret.x_next - x;
        residual = r.norm();
        if residual < cfg.tol {
            break;
        }
        iterations += 1;
        let j = jacobian_interruptible(model, ctrl, &cfg.sim, &x, cfg.fd_step, interrupted)?;
        let dx = (j - Matrix3::identity())
            .lu()
            .solve(&(-r))
            .ok_or(KneedMapError::NoConvergence { residual })?;
        // Damped step: halve until the residual decreases (keeps Newton inside the basin).
        let mut damping = 1.0;
        loop {
            let xn = x + dx * damping;
            match return_map_interruptible(model, ctrl, &cfg.sim, &xn, interrupted) {
                Ok(rn) if (rn.x_next - xn).norm() < residual => {
                    x = xn;
                    ret = rn;
                    break;
                }
                Err(KneedMapError::Interrupted) => return Err(KneedMapError::Interrupted),
                // No decrease, or a trial step outside the basin of return: damp it.
                Ok(_) | Err(_) => {}
            }
            damping *= 0.5;
            if damping < 1e-3 {
                return Err(KneedMapError::NoConvergence { residual });
            }
        }
    }
    if residual >= cfg.tol {
        let r = (ret.x_next - x).norm();
        if r >= cfg.tol {
            return Err(KneedMapError::NoConvergence { residual: r });
        }
        residual = r;
    }
    let jacobian = jacobian_interruptible(model, ctrl, &cfg.sim, &x, cfg.fd_step, interrupted)?;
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

/// Poincaré settings for a kneed scenario: [`PoincareConfig::default`]'s Newton and
/// finite-difference settings with the scenario's integrator and falls, no recording, and a time
/// limit of one return of [`DEFAULT_MAX_STEP_TIME`].
pub fn poincare_config(sc: &KneedScenario) -> PoincareConfig {
    PoincareConfig {
        sim: SimConfig {
            duration: DEFAULT_MAX_STEP_TIME,
            record_every: 0,
            ..sc.sim
        },
        ..PoincareConfig::default()
    }
}

// ---------------------------------------------------------------------------------------------
// Text reports (for the `ecc-sim` CLI).

/// The `run` report: the scenario, one row per step (period, length, speed, the four transitions'
/// times and energy changes, the lock angle, the swing clearance, `E⁺`) and the outcome. The
/// parts a streamed run prints as it goes are [`write_run_header`], [`write_run_step`] and
/// [`write_run_end`]: this is those three on the finished run.
///
/// # Errors
/// Those of `w`.
pub fn write_run_report(w: &mut impl Write, sc: &KneedScenario, r: &KneedSimResult) -> io::Result<()> {
    write_run_header(w, sc)?;
    for s in &r.steps {
        write_run_step(w, sc, s)?;
    }
    write_run_end(w, &r.run_end())
}

/// The report's head: the scenario, controller, model, `x0`, the integrator, and the step
/// table's header.
///
/// # Errors
/// Those of `w`.
pub fn write_run_header(w: &mut impl Write, sc: &KneedScenario) -> io::Result<()> {
    let p = sc.model.params();
    writeln!(w, "scenario:   {} — {}", sc.name, sc.description)?;
    writeln!(
        w,
        "controller: ECC with torque ratio (Eq. 40), lambda = {} J/s, mu = {}",
        sc.controller.lambda(),
        sc.controller.mu()
    )?;
    writeln!(
        w,
        "model:      m_h = {} kg, m2 = {} kg, m3 = {} kg, a2 = {} m, b2 = {} m, a3 = {} m, b3 = {} m, g = {} \
         m/s^2, phi = {} rad",
        p.m_h, p.m2, p.m3, p.a2, p.b2, p.a3, p.b3, p.g, p.phi
    )?;
    let x = &sc.x0;
    writeln!(
        w,
        "x0:         theta = [{}, {}, {}] rad, dtheta = [{}, {}, {}] rad/s, E = {:.4} J",
        x.theta[0],
        x.theta[1],
        x.theta[2],
        x.dtheta[0],
        x.dtheta[1],
        x.dtheta[2],
        sc.model.energy(x)
    )?;
    writeln!(
        w,
        "sim:        duration {} s, h = {} s",
        sc.sim.duration, sc.sim.h
    )?;
    writeln!(w)?;
    writeln!(
        w,
        "{:>4} {:>8} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>10} {:>10} {:>8} {:>8} {:>7} {:>9}",
        "step",
        "t[s]",
        "period",
        "length",
        "speed",
        "t_lock",
        "t_off",
        "t_ks",
        "knee",
        "dE_lock",
        "dE_off",
        "dE_ks",
        "dE_hs",
        "clear",
        "E+[J]"
    )
}

/// One row of the report's step table.
///
/// # Errors
/// Those of `w`.
pub fn write_run_step(w: &mut impl Write, sc: &KneedScenario, s: &KneedStepSummary) -> io::Result<()> {
    writeln!(
        w,
        "{:>4} {:>8.4} {:>7.4} {:>7.4} {:>7.4} {:>7.4} {:>7.4} {:>7.4} {:>7.4} {:>10.2e} {:>10.2e} {:>8.4} {:>8.4} \
         {:>7.4} {:>9.4}",
        s.index + 1,
        s.t_start + s.period,
        s.period,
        s.length,
        s.speed,
        s.t_transitions[0],
        s.t_transitions[1],
        s.t_transitions[2],
        s.lock_knee_angle,
        s.energy_change[0],
        s.energy_change[1],
        s.energy_change[2],
        s.energy_change[3],
        s.min_swing_clearance,
        sc.model.energy(&s.post_impact)
    )
}

/// The report's tail: the outcome and the counts.
///
/// # Errors
/// Those of `w`.
pub fn write_run_end(w: &mut impl Write, end: &KneedRunEnd) -> io::Result<()> {
    if end.heel_strikes == 0 {
        writeln!(w, "   (no completed step)")?;
    }
    writeln!(w)?;
    writeln!(w, "outcome: {}", end.outcome)?;
    writeln!(
        w,
        "simulated {:.3} s ({} RK4 steps, {} transitions, {} samples recorded)",
        end.t_final, end.rk4_steps, end.events, end.samples
    )
}

/// Header of [`write_csv`]: SI units, rad; `phase` is the Fig. 11 number.
pub const CSV_HEADER: &str =
    "t,theta1,theta2,theta3,dtheta1,dtheta2,dtheta3,u1,u2,E,X_g,clearance,R_n,R_t,phase,\
                              status,step,foot_x,foot_y";

/// Writes the time series as CSV with [`CSV_HEADER`] (`NaN`, `inf` spelled out): the header line,
/// then [`write_csv_row`] for each sample, as a streamed run writes it.
///
/// # Errors
/// Those of `w`.
pub fn write_csv(w: &mut impl Write, ts: &KneedTimeSeries) -> io::Result<()> {
    writeln!(w, "{CSV_HEADER}")?;
    for i in 0..ts.len() {
        let s = ts.get(i).ok_or_else(|| {
            io::Error::new(
                io::ErrorKind::InvalidInput,
                "time-series columns differ in length",
            )
        })?;
        write_csv_row(w, &s)?;
    }
    Ok(())
}

/// One CSV row of a sample (the columns of [`CSV_HEADER`]).
///
/// # Errors
/// Those of `w`.
pub fn write_csv_row(w: &mut impl Write, s: &KneedSample) -> io::Result<()> {
    let num = |w: &mut dyn Write, v: f64| -> io::Result<()> {
        if v.is_nan() {
            w.write_all(b"NaN")
        } else if v.is_infinite() {
            w.write_all(if v > 0.0 { b"inf" } else { b"-inf" })
        } else {
            write!(w, "{v}")
        }
    };
    let (th, dth, u) = (s.theta, s.dtheta, s.u);
    for v in [
        s.t,
        th[0],
        th[1],
        th[2],
        dth[0],
        dth[1],
        dth[2],
        u[0],
        u[1],
        s.energy,
        s.x_g,
        s.clearance,
        s.r_n,
        s.r_t,
    ] {
        num(w, v)?;
        w.write_all(b",")?;
    }
    write!(w, "{},{},{},", s.phase, s.status, s.step)?;
    num(w, s.stance_foot[0])?;
    w.write_all(b",")?;
    num(w, s.stance_foot[1])?;
    w.write_all(b"\n")
}

/// The `fixed-point` report: `x*`, the cycle's period, length and speed, `∇F`, the multipliers and
/// the verdict.
///
/// # Errors
/// Those of `w`.
pub fn write_fixed_point_report(w: &mut impl Write, sc: &KneedScenario, fp: &FixedPoint) -> io::Result<()> {
    write_fixed_point_report_with(w, sc, fp, &crate::poincare::GaitCriteria::default())
}

/// [`write_fixed_point_report`] judging the walking gait by `gait`.
///
/// # Errors
/// Whatever writing to `w` returns.
pub fn write_fixed_point_report_with(
    w: &mut impl Write,
    sc: &KneedScenario,
    fp: &FixedPoint,
    gait: &crate::poincare::GaitCriteria,
) -> io::Result<()> {
    let x = state_from_section(&sc.model, &fp.x);
    writeln!(w, "scenario:   {} — {}", sc.name, sc.description)?;
    writeln!(
        w,
        "section:    x = [theta2+ - theta1+, dtheta1+, dtheta2+] just after heel strike (Eq. 36), knee released"
    )?;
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
    writeln!(w, "  alpha     = {:.6} rad", 0.5 * fp.x[0])?;
    writeln!(w, "  period    = {:.6} s", fp.period)?;
    writeln!(w, "  length    = {:.6} m", fp.length)?;
    writeln!(w, "  speed     = {:.6} m/s", fp.speed)?;
    writeln!(
        w,
        "  E+        = {:.6} J (just after impact)",
        sc.model.energy(&x)
    )?;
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
    for (i, e) in fp.eigenvalues.iter().enumerate() {
        writeln!(
            w,
            "  lambda{} = {:>10.6} {} {:.6}i   |lambda{}| = {:.6}",
            i + 1,
            e.re,
            if e.im < 0.0 { '-' } else { '+' },
            e.im.abs(),
            i + 1,
            e.norm()
        )?;
    }
    writeln!(
        w,
        "verdict: {} (spectral radius {:.4}), {}",
        if fp.is_stable() { "stable" } else { "unstable" },
        fp.spectral_radius(),
        match fp.walking(gait) {
            Ok(()) => "a walking gait".to_owned(),
            Err(why) => format!("but NOT a walking gait: {why}: a degenerate fixed point"),
        }
    )
}

// ---------------------------------------------------------------------------------------------
// MCAP log with the kneed stick figure.

/// Topic of the kneed stick figure (`foxglove.SceneUpdate`).
pub const WALKER_TOPIC: &str = "/kneed/walker";

const STANCE_COLOR: FgColor = FgColor::rgb(0.12, 0.47, 0.71);
const SWING_COLOR: FgColor = FgColor::rgb(1.0, 0.50, 0.05);
const HIP_COLOR: FgColor = FgColor::rgb(0.20, 0.20, 0.20);
const LOCK_COLOR: FgColor = FgColor::rgb(0.84, 0.15, 0.16);
const GROUND_COLOR: FgColor = FgColor::rgb(0.55, 0.55, 0.55);

/// The stick figure of a sample: stance leg (blue, foot → knee → hip), swing leg (orange,
/// hip → knee → foot), the five masses, the swing knee red while it is locked, and the ground.
fn scene(model: &KneedModel, s: &KneedSample, ns: u64) -> Result<Value, serde_json::Error> {
    let l = model.l1();
    let [fx, fy] = s.stance_foot;
    let k = model.kinematics(&Vector3::from(s.theta));
    let at = |v: Vector2<f64>| FgVec3::planar(fx + v[0], fy + v[1]);
    let foot = FgVec3::planar(fx, fy);
    let stance = [foot, at(k.stance_knee), at(k.hip)];
    let swing = [at(k.hip), at(k.swing_knee), at(k.swing_foot)];
    let (sp, cp) = ecc_core::math::sin_cos(model.params().phi);
    let ground = [
        FgVec3::planar(fx - 4.0 * l * cp, fy + 4.0 * l * sp),
        FgVec3::planar(fx + 4.0 * l * cp, fy - 4.0 * l * sp),
    ];
    let line = |points, thickness, color| FgLine {
        kind: line_type::LINE_STRIP,
        pose: FgPose::IDENTITY,
        thickness,
        scale_invariant: false,
        points,
        color,
        colors: [],
        indices: [],
    };
    let lines = [
        line(&stance[..], 0.03 * l, STANCE_COLOR),
        line(&swing[..], 0.03 * l, SWING_COLOR),
    ];
    let ground_lines = [line(&ground[..], 0.015 * l, GROUND_COLOR)];
    let sphere = |c: FgVec3, d: f64, color: FgColor| FgSphere {
        pose: FgPose::at(c),
        size: FgVec3::splat(d),
        color,
    };
    let locked = matches!(s.phase, 4 | 8);
    let spheres = [
        sphere(at(k.hip), 0.12 * l, HIP_COLOR),
        sphere(at(k.stance_thigh_mass), 0.08 * l, STANCE_COLOR),
        sphere(at(k.stance_shank_mass), 0.07 * l, STANCE_COLOR),
        sphere(at(k.swing_thigh_mass), 0.08 * l, SWING_COLOR),
        sphere(at(k.swing_shank_mass), 0.07 * l, SWING_COLOR),
        sphere(
            at(k.swing_knee),
            0.05 * l,
            if locked { LOCK_COLOR } else { SWING_COLOR },
        ),
    ];
    let stamp = FgTime::from_nanos(ns);
    let entity = |id, spheres, lines| FgEntity {
        timestamp: stamp,
        frame_id: WORLD_FRAME,
        id,
        lifetime: FgTime::ZERO,
        frame_locked: false,
        metadata: [],
        arrows: [],
        cubes: [],
        spheres,
        cylinders: [],
        lines,
        triangles: [],
        texts: [],
        models: [],
    };
    let entities = [
        entity("walker", &spheres[..], &lines[..]),
        entity("ground", &[][..], &ground_lines[..]),
    ];
    serde_json::to_value(FgSceneUpdate {
        deletions: [],
        entities: &entities,
    })
}

/// JSON of a state (`theta`, `dtheta`).
fn state_json(x: &KneedState) -> Value {
    json!({
        "theta": [x.theta[0], x.theta[1], x.theta[2]],
        "dtheta": [x.dtheta[0], x.dtheta[1], x.dtheta[2]],
    })
}

/// The metadata of a kneed run's log: the scenario, the controller, every Table 2 parameter, the
/// duration and step. The outcome is not known before the run: [`KneedLog::end`] writes it (the
/// `/kneed/outcome` message and an `ecc.result` metadata record).
pub fn log_meta(sc: &KneedScenario) -> LogMeta {
    let p = sc.model.params();
    LogMeta::new(
        sc.name.clone(),
        format!(
            "ECC with torque ratio (Eq. 40), lambda = {} J/s, mu = {}, active knee lock",
            sc.controller.lambda(),
            sc.controller.mu()
        ),
    )
    .with_param("description", &sc.description)
    .with_param("model", "kneed (Table 2)")
    .with_param("m_h", p.m_h)
    .with_param("m2", p.m2)
    .with_param("m3", p.m3)
    .with_param("a2", p.a2)
    .with_param("b2", p.b2)
    .with_param("a3", p.a3)
    .with_param("b3", p.b3)
    .with_param("g", p.g)
    .with_param("phi", p.phi)
    .with_param("duration_s", sc.sim.duration)
    .with_param("h_s", sc.sim.h)
}

/// The machine-readable kind of an outcome, for `/kneed/outcome`.
fn outcome_kind(o: &KneedOutcome) -> &'static str {
    match o {
        KneedOutcome::Walking { .. } => "walking",
        KneedOutcome::Fell { .. } => "fell",
        KneedOutcome::Error { .. } => "error",
        KneedOutcome::OutOfSequence { .. } => "out_of_sequence",
    }
}

/// Writes a kneed run as MCAP while it runs, or a finished one ([`write_mcap`] replays it through
/// here: one writer, the same bytes either way). Topics (JSON, schemas inferred from the first
/// message except the stick figure):
///
/// | topic | content | when |
/// |---|---|---|
/// | `/kneed/joint_state` | `t`, `theta[3]`, `dtheta[3]`, `knee_angle`, `phase` (Fig. 11 number), `step` | every sample |
/// | `/kneed/torque` | `t`, `u[2]`, `status` (bits) | every sample |
/// | `/kneed/energy` | `t`, `E`, `X_g`, `clearance` | every sample |
/// | `/kneed/contact` | `t`, `r_n`, `r_t`, `stance_foot[2]` | every sample |
/// | `/kneed/events` | `t`, `transition`, `number`, `step`, phases, `pre`, `post`, `energy_change`, impulses | each transition |
/// | `/kneed/steps` | every [`KneedStepSummary`] field | each step |
/// | `/kneed/outcome` | `t`, `kind`, `walking`, `steps`, `description`, `x_final`, `phase_final`, `rk4_steps` (and `reason` when interrupted) | at the end |
/// | [`WALKER_TOPIC`] | `foxglove.SceneUpdate`: both legs with their knees, the masses, the ground | every 10th sample and the last |
///
/// The compass logger's fixed channels (`/joint_state`, …) exist in the file but stay empty: their
/// schemas are 2-link.
///
/// Memory is bounded whatever the run's length: the latest sample is held (the run's last sample
/// always gets a stick figure, and only the end says which is last), and each transition or
/// step summary waits only for the first sample not earlier than it (a handful at most), so that
/// every message is written in time order. As an observer ([`KneedObserver`]) the first write
/// error stops the run and is kept for [`take_error`](Self::take_error).
pub struct KneedLog<W: Write + Seek> {
    log: McapLogger<W>,
    model: KneedModel,
    opts: LogOptions,
    pending: Option<KneedSample>,
    events: VecDeque<KneedEvent>,
    steps: VecDeque<KneedStepSummary>,
    /// Samples written so far (the stick figure is drawn on every `scene_every`-th).
    written: u64,
    /// Step summaries received.
    n_steps: u64,
    error: Option<LogError>,
}

impl KneedLog<OutputFile> {
    /// On an output file ([`crate::output::OutputPath::create`]): the header and metadata of
    /// [`log_meta`], seeking only when the file can (not on a device or FIFO).
    ///
    /// # Errors
    /// [`LogError`] when the header or a channel cannot be written.
    pub fn on_output(file: OutputFile, sc: &KneedScenario, opts: LogOptions) -> Result<Self, LogError> {
        Self::new(McapLogger::on_output(file, &log_meta(sc), None, opts)?, sc, opts)
    }
}

impl<W: Write + Seek> KneedLog<W> {
    /// Streams a run of `sc` into `log` (made with [`log_meta`], no compass model, the same
    /// `opts`): registers the stick figure's channel.
    ///
    /// # Errors
    /// [`LogError`] when the channel cannot be written.
    pub fn new(mut log: McapLogger<W>, sc: &KneedScenario, opts: LogOptions) -> Result<Self, LogError> {
        log.register_json(WALKER_TOPIC, Topic::Walker.schema_name(), &Topic::Walker.schema())?;
        Ok(Self {
            log,
            model: sc.model,
            opts,
            pending: None,
            events: VecDeque::new(),
            steps: VecDeque::new(),
            written: 0,
            n_steps: 0,
            error: None,
        })
    }

    /// Writes the MCAP summary and returns the underlying writer (after [`end`](Self::end) or
    /// [`interrupted`](Self::interrupted)).
    ///
    /// # Errors
    /// [`LogError`] when the last chunk or the summary cannot be written.
    pub fn finish(self) -> Result<W, LogError> {
        self.log.finish()
    }

    /// The first write error met as an observer, if any.
    pub fn take_error(&mut self) -> Option<LogError> {
        self.error.take()
    }

    /// Holds a transition until the first sample not earlier than it.
    pub fn event(&mut self, e: &KneedEvent) {
        self.events.push_back(*e);
    }

    /// Holds a step summary until the first sample not earlier than its end.
    pub fn step(&mut self, s: &KneedStepSummary) {
        self.n_steps += 1;
        self.steps.push_back(*s);
    }

    /// Takes one sample; the previous one is written (with the transitions and steps due before
    /// it).
    ///
    /// # Errors
    /// [`LogError`] when the writer fails.
    pub fn sample(&mut self, s: &KneedSample) -> Result<(), LogError> {
        if let Some(p) = self.pending.replace(*s) {
            self.write_sample(&p, false)?;
        }
        Ok(())
    }

    /// Ends the run: the held sample (with a stick figure), the transitions and steps still held,
    /// the outcome, and an `ecc.result` metadata record with the outcome in words. Call
    /// [`finish`](Self::finish) after.
    ///
    /// # Errors
    /// [`LogError`] when the writer fails.
    pub fn end(&mut self, end: &KneedRunEnd) -> Result<(), LogError> {
        self.end_with(end, outcome_kind(&end.outcome), None, &end.outcome.to_string())?;
        self.log
            .write_metadata("ecc.result", &[("outcome".to_owned(), end.outcome.to_string())])
    }

    /// [`end`](Self::end) for a run stopped by a signal: the outcome's `kind` is `"interrupted"`,
    /// `walking` false, `reason` and `description` as given (`"sigint"`, `"interrupted by Ctrl-C
    /// (SIGINT) at t = 12.3 s"`); no `ecc.result` record.
    ///
    /// # Errors
    /// [`LogError`] when the writer fails.
    pub fn interrupted(
        &mut self,
        end: &KneedRunEnd,
        reason: &str,
        description: &str,
    ) -> Result<(), LogError> {
        self.end_with(end, "interrupted", Some(reason), description)
    }

    fn end_with(
        &mut self,
        end: &KneedRunEnd,
        kind: &str,
        reason: Option<&str>,
        description: &str,
    ) -> Result<(), LogError> {
        if let Some(p) = self.pending.take() {
            self.write_sample(&p, true)?;
        }
        while let Some(e) = self.events.pop_front() {
            self.write_event(&e)?;
        }
        while let Some(s) = self.steps.pop_front() {
            self.write_step(&s)?;
        }
        let mut v = json!({
            "t": end.t_final,
            "kind": kind,
            "walking": kind == "walking",
            "steps": self.n_steps,
            "description": description,
            "x_final": state_json(&end.x_final),
            "phase_final": end.phase_final.number(),
            "rk4_steps": end.rk4_steps,
        });
        if let (Some(r), Some(m)) = (reason, v.as_object_mut()) {
            m.insert("reason".to_owned(), Value::from(r));
        }
        self.log.log_json("/kneed/outcome", end.t_final, &v)
    }

    /// Writes `s` after the transitions and steps not later than it (a NaN time counts as not
    /// later: written now rather than never).
    fn write_sample(&mut self, s: &KneedSample, last: bool) -> Result<(), LogError> {
        let t = s.t;
        let not_later = |x: f64| x.partial_cmp(&t) != Some(core::cmp::Ordering::Greater);
        while let Some(e) = self.events.front().copied() {
            if !not_later(e.t) {
                break;
            }
            self.events.pop_front();
            self.write_event(&e)?;
        }
        while let Some(st) = self.steps.front().copied() {
            if !not_later(st.t_start + st.period) {
                break;
            }
            self.steps.pop_front();
            self.write_step(&st)?;
        }
        let log = &mut self.log;
        let (th, w) = (s.theta, s.dtheta);
        log.log_json(
            "/kneed/joint_state",
            t,
            &json!({"t": t, "theta": th, "dtheta": w, "knee_angle": th[2] - th[1],
                    "phase": s.phase, "step": s.step}),
        )?;
        log.log_json("/kneed/torque", t, &json!({"t": t, "u": s.u, "status": s.status}))?;
        log.log_json(
            "/kneed/energy",
            t,
            &json!({"t": t, "E": s.energy, "X_g": s.x_g, "clearance": s.clearance}),
        )?;
        log.log_json(
            "/kneed/contact",
            t,
            &json!({"t": t, "r_n": s.r_n, "r_t": s.r_t, "stance_foot": s.stance_foot}),
        )?;
        let scene_every = u64::from(self.opts.scene_every.max(1));
        // `is_multiple_of` needs Rust 1.87; the workspace supports 1.85.
        #[allow(clippy::manual_is_multiple_of)]
        let due = last || self.written % scene_every == 0;
        if due {
            let ns = self
                .opts
                .start_time_ns
                .saturating_add((t.max(0.0) * 1e9).round() as u64);
            let v = scene(&self.model, s, ns).map_err(|source| LogError::Json {
                topic: WALKER_TOPIC.to_owned(),
                source,
            })?;
            log.log_json(WALKER_TOPIC, t, &v)?;
        }
        self.written += 1;
        Ok(())
    }

    fn write_event(&mut self, e: &KneedEvent) -> Result<(), LogError> {
        let v = json!({
            "t": e.t,
            "transition": e.transition.name(),
            "number": e.transition.number(),
            "step": e.step,
            "phase_before": e.phase_before.number(),
            "phase_after": e.phase_after.number(),
            "pre": state_json(&e.pre),
            "post": state_json(&e.post),
            "energy_change": e.energy_change,
            "knee_impulse": e.knee_impulse,
            "impulse": e.impulse,
        });
        self.log.log_json("/kneed/events", e.t, &v)
    }

    fn write_step(&mut self, s: &KneedStepSummary) -> Result<(), LogError> {
        let v = json!({
            "index": s.index,
            "t_start": s.t_start,
            "period": s.period,
            "length": s.length,
            "speed": s.speed,
            "energy_input": s.energy_input,
            "actuator_work": s.actuator_work,
            "cost_of_transport": s.cost_of_transport,
            "max_abs_u1": s.max_abs_u1,
            "max_abs_u2": s.max_abs_u2,
            "t_lock_on": s.t_transitions[0],
            "t_lock_off": s.t_transitions[1],
            "t_knee_strike": s.t_transitions[2],
            "lock_knee_angle": s.lock_knee_angle,
            "energy_change": s.energy_change,
            "min_swing_clearance": s.min_swing_clearance,
            "post_impact": state_json(&s.post_impact),
        });
        self.log.log_json("/kneed/steps", s.t_start + s.period, &v)
    }

    /// Replays a finished run: the same calls, in the same order of messages, as streaming it.
    ///
    /// # Errors
    /// [`LogError::InvalidInput`] when the time-series columns differ in length (nothing is
    /// written then); [`LogError`] when the writer fails.
    pub fn replay(&mut self, r: &KneedSimResult) -> Result<(), LogError> {
        if !r.series.is_consistent() {
            return Err(LogError::InvalidInput("time-series columns differ in length"));
        }
        for e in &r.events {
            self.event(e);
        }
        for s in &r.steps {
            self.step(s);
        }
        for s in (0..r.series.len()).filter_map(|i| r.series.get(i)) {
            self.sample(&s)?;
        }
        self.end(&r.run_end())
    }
}

impl<W: Write + Seek> KneedObserver for KneedLog<W> {
    fn sample(&mut self, s: &KneedSample) -> Flow {
        match KneedLog::sample(self, s) {
            Ok(()) => Flow::Continue,
            Err(e) => {
                self.error.get_or_insert(e);
                Flow::Stop
            }
        }
    }
    fn event(&mut self, e: &KneedEvent) -> Flow {
        KneedLog::event(self, e);
        Flow::Continue
    }
    fn step(&mut self, s: &KneedStepSummary) -> Flow {
        KneedLog::step(self, s);
        Flow::Continue
    }
    fn progress(&mut self, _p: &Progress) -> Flow {
        Flow::Continue
    }
}

/// Writes a finished kneed run to `path` as MCAP by the rule of [`crate::output`] (atomically over
/// a new name or a regular file, through to a device or FIFO, never over a directory): a replay of
/// `r` through [`KneedLog`], so the bytes are those of the run streamed as it ran.
///
/// # Errors
/// [`LogError`] when the path is refused or the file cannot be written.
pub fn write_mcap(path: &Path, sc: &KneedScenario, r: &KneedSimResult) -> Result<(), LogError> {
    let opts = LogOptions::default();
    let out = OutputPath::check(path)?;
    let with_path = |e: LogError| e.with_path(path);
    // On any error the output file is dropped unfinished: a temporary file goes with it.
    let mut log = KneedLog::on_output(out.create()?, sc, opts).map_err(with_path)?;
    log.replay(r).map_err(with_path)?;
    log.finish().map_err(with_path)?.commit()?;
    Ok(())
}
