//! The plant: the compass biped of ecc-sim's [`Hybrid`] simulator, with light feet, driven by
//! held motor torques.
//!
//! # Model
//!
//! - **Legs** — the compass-like biped of docs/conventions.md (Eq. 1, point masses, heel-strike map of
//!   Eqs. 4–5), integrated by [`Hybrid`] with events located inside the substep; the slope `phi`
//!   is part of the compass parameters and moves only the heel-strike surface.
//! - **Feet as point masses** — a mass `m_f` at each ankle is folded into the leg it belongs to:
//!   leg mass `m + m_f`, CoM `a' = m a / (m + m_f)` from the foot, `b' = l - a'`
//!   ([`fold_feet`]). This keeps each leg's mass and centre of mass exactly, so the
//!   potential energy, gravity torques, linear momentum and the ground reaction are those of the
//!   legs with feet. What a single point mass per leg cannot carry is the pair's inertia about
//!   its own CoM, `m m_f a² / (m + m_f)` per leg (2.0e-3 kg·m² for `m_f = 0.05` on Table 1, about
//!   2 % of `M22`); the plant lacks it. The default `m_f = 0` (Table 1's masses are taken to include
//!   the feet) makes the plant exactly the paper's machine.
//! - **Feet as rotors** — each foot also has a rotational inertia `I_f` about its ankle, with its
//!   CoM on the ankle axis, so gravity exerts no torque on it and its rotation decouples from the
//!   compass dynamics: the swing foot obeys `I_f psi_ddot = -tau_swing_ankle`, and the reaction
//!   `+tau_swing_ankle` on the swing leg is part of the compass inputs
//!   ([`robot::compass_inputs`]). The stance foot is flat and fixed (`psi = phi`) unless it
//!   rolls (below); the stance ankle's torque goes into the ground.
//! - **Heel strike** — the swing foot lands and becomes the stance foot: it is set flat, and how
//!   far from flat it touched down (`psi - phi`, rad) is recorded; a touch-down more than
//!   [`FootParams::landing_tolerance`] off counts as a bad landing. The old stance foot leaves
//!   the ground at rest relative to it (`psi = phi`, `psi_dot = 0`). The feet are light, so their
//!   rotational inertia is neglected in the impact map: the leg velocities jump as ecc-core's
//!   map says, and the landing foot's spin is simply lost.
//! - **Rolling** — the ZMP, `-tau_stance_ankle / R_n` along the ground from the ankle, is checked
//!   at every substep against the sole `[-heel, toe]`, and the substeps outside (or with
//!   `R_n <= 0`) are counted. Flat contact ends when an edge moment `tau_st + toe R_n` or
//!   `tau_st - heel R_n` changes sign ([`HeldTorques::edge_moments`], located inside the substep
//!   by [`Hybrid`] or found past zero at a sample). What happens then is [`FootContact`]:
//!   `Count` keeps the foot flat (only counted), `Tip` ends the walk as `foot tipped`, and
//!   `Rolling` lets the foot roll about that edge ([`foot_roll`], Lagrange's equations in
//!   `(psi, theta1, theta2)`): the plant integrates the rolling phase itself (RK4 with the same
//!   held torques and the same swing-foot hold, guards located to ecc-sim's event tolerance) until
//!   the foot slaps back flat (a plastic impact, [`foot_roll::slap`]; [`Hybrid`] resumes with
//!   [`Hybrid::restart`]), rotates past [`FootParams::tip_angle`] (`foot tipped`), lifts off,
//!   drops the hip too low or stops (`backward`). A heel strike while the stance foot rolls (the
//!   swing foot landing during toe-off) is not modelled yet and ends the walk as
//!   `strike while rolling`; the walker's sole bound keeps rolling rare, and a toe-off impact map
//!   is future work. While the foot rolls, the accessors read the rolling state (the stance
//!   foot's `psi`, the encoders through it, the ZMP at the edge) and [`Plant::energy`] is the
//!   rolling phase's `E_r`, which changes by [`Plant::rolling_work`] (the motors' work,
//!   [`foot_roll::power`] integrated with the state). Falls of the flat foot (hip too low, backward, lift-off, no lift-off at
//!   impact, optional slip) are [`Hybrid`]'s.
//! - **No joint friction** is modelled: a swing ankle commanded zero torque lets its foot spin
//!   freely — and the MIT torque field has no exact zero (code `0x7FF` is −4.4 mN·m over the Mini
//!   Cheetah's ±18 N·m), so a pure torque-mode controller must hold the swing foot itself.
//! - **Which leg stands** is bookkeeping outside the dynamic state: [`HeldTorques`] swaps it at
//!   every heel strike, and the encoders read [`robot::joints_from_angles`] of the physical legs.
//!
//! # Inputs and time
//!
//! The input is one [`JointLaw`] per motor, the MIT law in joint coordinates, which the plant
//! samples at the start of each substep of length `h` and holds (zero-order hold of the motor
//! torques, set through [`Hybrid::update_controller`]); after an event inside a substep (a heel
//! strike, the foot leaving flat contact, a slap) the laws are sampled again for the rest of it. The hip and stance-ankle torques are sampled
//! explicitly. The swing ankle drives a foot of tiny inertia, where an explicitly held stiff law
//! would diverge at any practical `h` (a real driver closes its loop at ~20 kHz), so its held
//! torque is the law's value at the end of a backward-Euler step of the foot — stable for any
//! gains; gains the substep cannot resolve are damped instead of amplified. The foot and the leg
//! both see that one held torque, so the angular impulse they exchange balances exactly.
//!
//! The plant starts **held**: a person holds the robot in its initial pose ([`Plant::is_released`]
//! is false, velocities read zero, time does not run). [`Plant::release`] lets go, and the legs
//! start with the configured initial velocity, as if launched by hand. After a fall the plant
//! freezes in its state at the fall.

use ecc_core::control::{ControlOutput, Controller, Status, Surfaces, MAX_SURFACES};
use ecc_core::error::ParamError;
use ecc_core::model::compass::{CompassModel, S};
use ecc_core::model::foot_roll::{self, RollState, RollingFoot};
use ecc_core::nalgebra::{SVector, Vector2};
use ecc_core::params::CompassParams;
use ecc_core::state::CompassState;
use ecc_sim::event::{isolate, DEFAULT_TIME_TOL};
use ecc_sim::record::SimErrorKind;
use ecc_sim::{Advance, EventKind, FallConfig, FallReason, Hybrid, Outcome, SimConfig};

use crate::robot::{self, Leg, ANKLE_A, ANKLE_B, HIP, JOINTS};

/// A motor's torque law in joint coordinates ([`robot`]'s `q`, `dq`):
/// `tau = clamp(c - kp q - kd dq, -limit, limit)`.
///
/// The MIT law `Kp (p_des - p) + Kd (v_des - v) + t_ff` in a motor's own frame becomes this once
/// its direction, offset and zero are folded into `c` (see [`super::motor`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLaw {
    /// Torque at `q = dq = 0`, N·m.
    pub c: f64,
    /// Stiffness, N·m/rad.
    pub kp: f64,
    /// Damping, N·m·s/rad.
    pub kd: f64,
    /// Saturation, N·m (`> 0`).
    pub limit: f64,
}

impl JointLaw {
    /// No torque (a disabled motor).
    pub const ZERO: Self = Self {
        c: 0.0,
        kp: 0.0,
        kd: 0.0,
        limit: f64::INFINITY,
    };

    /// A constant torque (no saturation).
    pub const fn constant(tau: f64) -> Self {
        Self {
            c: tau,
            kp: 0.0,
            kd: 0.0,
            limit: f64::INFINITY,
        }
    }

    /// The torque at `(q, dq)`; zero for a non-finite result.
    pub fn torque(&self, q: f64, dq: f64) -> f64 {
        self.saturate(self.c - self.kp * q - self.kd * dq)
    }

    fn saturate(&self, tau: f64) -> f64 {
        if tau.is_finite() {
            tau.max(-self.limit).min(self.limit)
        } else {
            0.0
        }
    }
}

impl Default for JointLaw {
    fn default() -> Self {
        Self::ZERO
    }
}

/// The [`Controller`] the plant drives [`Hybrid`] with: motor torques held constant, mapped to
/// the compass inputs `u` by [`robot::compass_inputs`] for the leg that stands.
///
/// It owns the stance-leg bookkeeping: [`Controller::begin_step`] is called once at the start
/// and after every heel strike, and each call after the first swaps the stance leg, so the held
/// motor torques keep acting on the right physical legs across an impact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldTorques {
    /// Motor torques in joint coordinates, N·m, indexed by [`robot::HIP`] etc.
    pub tau: [f64; JOINTS],
    stance: Leg,
    started: bool,
    /// The sole `[heel, toe]` whose edges the switching surfaces watch; `None` (contact
    /// [`FootContact::Count`]): no surfaces.
    sole: Option<[f64; 2]>,
    /// The edge whose moment changed sign ([`Edge`] as the surface index), once it has.
    departed: Option<usize>,
}

/// The sole's edges, as indices of [`HeldTorques`]'s switching surfaces.
pub const TOE: usize = 0;
/// See [`TOE`].
pub const HEEL: usize = 1;

impl HeldTorques {
    /// Zero torque with `stance` standing.
    pub const fn new(stance: Leg) -> Self {
        Self {
            tau: [0.0; JOINTS],
            stance,
            started: false,
            sole: None,
            departed: None,
        }
    }

    /// The edge moments as surfaces rising through zero when flat contact ends
    /// ([`Controller::switching_surfaces`]): Eq. 14's `-heel <= -tau_st / R_n <= toe` without the
    /// division, `tau_st + toe R_n >= 0` at the toe and `tau_st - heel R_n <= 0` at the heel
    /// (the moment of the ankle torque and the ground's push about that edge: when it changes
    /// sign, the flat foot's only way to stay in equilibrium is a pull the ground cannot give,
    /// and the foot starts to turn about the edge). `R_n` is the flat foot's reaction under the
    /// held torques.
    pub fn edge_moments(&self, model: &CompassModel, x: &CompassState) -> [f64; 2] {
        let Some([heel, toe]) = self.sole else {
            return [f64::NAN; 2];
        };
        let (u, _) = robot::compass_inputs(&self.tau, self.stance);
        let r_n = ecc_core::contact::contact(model, x, &u).reaction.r_n;
        let tau_st = self.tau[self.stance.ankle()];
        [-(tau_st + toe * r_n), tau_st - heel * r_n]
    }

    /// The leg that stands.
    pub const fn stance(&self) -> Leg {
        self.stance
    }
}

impl Controller for HeldTorques {
    fn begin_step(&mut self, _model: &CompassModel, _t: f64, _x: &CompassState) {
        if self.started {
            self.stance = self.stance.other();
        }
        self.started = true;
    }

    fn switching_surfaces(&self, model: &CompassModel, _t: f64, x: &CompassState) -> Surfaces {
        if self.sole.is_none() || self.departed.is_some() {
            return [None; MAX_SURFACES];
        }
        let [toe, heel] = self.edge_moments(model, x);
        let mut s = [None; MAX_SURFACES];
        s[TOE] = Some(toe);
        s[HEEL] = Some(heel);
        s
    }

    fn on_switch(&mut self, _model: &CompassModel, _t: f64, _x: &CompassState, which: usize) {
        self.departed = Some(which);
    }

    fn compute(&self, _model: &CompassModel, _t: f64, _x: &CompassState) -> ControlOutput {
        let (u, _) = robot::compass_inputs(&self.tau, self.stance);
        if u[0].is_finite() && u[1].is_finite() {
            ControlOutput {
                u,
                status: Status::OK,
            }
        } else {
            ControlOutput::zero(Status::NON_FINITE_OUTPUT)
        }
    }

    /// 0 while leg A stands, 1 while leg B does.
    fn mode_index(&self) -> u8 {
        match self.stance {
            Leg::A => 0,
            Leg::B => 1,
        }
    }
}

/// What the stance foot does when the ZMP would leave its sole.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FootContact {
    /// It stays flat whatever the torque (the ground holds it down): the excursions are only
    /// counted. Kinder than any real foot; an explicit option for comparisons.
    Count,
    /// It tips: the walk ends as a `foot tipped` fall at the instant an edge moment changes sign
    /// (located inside the substep as a heel strike is). Never kinder than a real foot, and
    /// harsher than most: a real foot may roll a little and slap back.
    Tip,
    /// It rolls about the edge ([`foot_roll`]): the plant integrates the rolling phase itself
    /// until the foot slaps back flat (the walk goes on), rotates past
    /// [`FootParams::tip_angle`] (`foot tipped`), or another fall; a heel strike while it rolls
    /// ends the walk as `strike while rolling` (the toe-off impact is not modelled yet). The
    /// default: where a real foot would roll, this one rolls.
    #[default]
    Rolling,
}

/// The feet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootParams {
    /// Point mass at each ankle, kg (folded into the legs).
    pub mass: f64,
    /// Rotational inertia about the ankle, kg·m² (`> 0`).
    pub inertia: f64,
    /// Sole behind the ankle, m.
    pub heel: f64,
    /// Sole ahead of the ankle, m.
    pub toe: f64,
    /// Touch-down angle off flat beyond which a landing is bad, rad.
    pub landing_tolerance: f64,
    /// What the stance foot does when the ZMP would leave the sole.
    pub contact: FootContact,
    /// With [`FootContact::Rolling`], the rotation off flat (`|psi - phi|`, rad) at which the
    /// rolling foot counts as tipped over.
    pub tip_angle: f64,
}

/// Everything the plant is built from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantConfig {
    /// The machine with massless feet (mismatch applied, slope set); the feet are folded in.
    pub machine: CompassParams,
    /// The feet.
    pub feet: FootParams,
    /// Substep, s.
    pub h: f64,
    /// Falls.
    pub falls: FallConfig,
    /// Initial state: the held pose and the launch velocity.
    pub x0: CompassState,
    /// The stance leg at the start.
    pub stance: Leg,
}

/// Counters and extremes the plant keeps (ground truth for tests and summaries).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantStats {
    /// Substeps integrated.
    pub substeps: u64,
    /// Heel strikes (foot landings).
    pub landings: u32,
    /// Landings further than the tolerance from flat.
    pub bad_landings: u32,
    /// The last landing's `psi - phi`, rad.
    pub last_landing_error: f64,
    /// The largest `|psi - phi|` at a landing, rad.
    pub max_landing_error: f64,
    /// Substeps with the ZMP outside the sole (or `R_n <= 0`): the stance foot would roll.
    pub zmp_violations: u64,
    /// Times the ZMP left the sole (entries into the violating set).
    pub zmp_excursions: u32,
    /// Whether the ZMP is outside the sole now.
    pub zmp_outside: bool,
    /// Smallest and largest ZMP seen, m (`[inf, -inf]` before any).
    pub zmp_range: [f64; 2],
    /// The smallest distance of the ZMP from the sole's nearer edge after the first heel
    /// strike, m (negative outside; `-inf` once `R_n <= 0`; `inf` before the first strike). The
    /// launch by hand is not the controller's: the first step is left out.
    pub zmp_margin: f64,
    /// Times the stance foot left flat contact (an edge moment changed sign).
    pub departures: u32,
    /// Time spent with the stance foot turned about an edge, s.
    pub roll_time: f64,
    /// The largest `|psi - phi|` of the stance foot while it rolled, rad.
    pub max_roll_angle: f64,
    /// Foot slaps (a rolled foot landing flat again).
    pub slaps: u32,
}

impl Default for PlantStats {
    fn default() -> Self {
        Self {
            substeps: 0,
            landings: 0,
            bad_landings: 0,
            last_landing_error: 0.0,
            max_landing_error: 0.0,
            zmp_violations: 0,
            zmp_excursions: 0,
            zmp_outside: false,
            zmp_range: [f64::INFINITY, f64::NEG_INFINITY],
            zmp_margin: f64::INFINITY,
            departures: 0,
            roll_time: 0.0,
            max_roll_angle: 0.0,
            slaps: 0,
        }
    }
}

/// The stance foot's rolling phase as it started or ended (ground truth for tests).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RollRecord {
    /// Time, s.
    pub t: f64,
    /// The pivot edge, [`TOE`] or [`HEEL`].
    pub edge: usize,
    /// The rolling state then.
    pub state: RollState,
    /// The motors' work over all rolling phases up to `t`, J ([`foot_roll::power`] integrated).
    pub work: f64,
}

/// A foot slap: the rolled stance foot landing flat again (plastic, [`foot_roll::slap`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlapRecord {
    /// The rolling phase's end, just before the slap.
    pub pre: RollRecord,
    /// The legs just after (`theta` unchanged).
    pub post: CompassState,
    /// The kinetic energy change `dK` of [`foot_roll::slap`], J (`<= 0`).
    pub energy_change: f64,
}

/// The integrated state of a rolling phase: `[psi, theta1, theta2, dpsi, dtheta1, dtheta2, W]`,
/// [`RollState::to_vector`] and the motors' work.
type X7 = SVector<f64, 7>;

/// Guards of the rolling phase (each fires rising through 0).
const R_SLAP: usize = 0;
const R_TIP: usize = 1;
const R_LIFT: usize = 2;
const R_SLIP: usize = 3;
const R_HIP: usize = 4;
const R_BACK: usize = 5;
const R_STRIKE: usize = 6;
const NRG: usize = 7;

/// The stance foot rolling about an edge.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Rolling {
    foot: RollingFoot,
    edge: usize,
    t: f64,
    x: X7,
}

fn roll_state(x: &X7) -> RollState {
    RollState::from_vector(&x.fixed_rows::<6>(0).into_owned())
}

/// What one rolling integration step did.
enum RollAdvance {
    Grid,
    Event,
    Ended,
}

/// The swing foot's rotation (the stance foot is flat by construction).
#[derive(Debug, Clone, Copy, PartialEq)]
struct SwingFoot {
    /// Absolute angle `psi`, rad (`phi` when parallel to the ground).
    psi: f64,
    /// `psi_dot`, rad/s.
    dpsi: f64,
}

/// The virtual robot's plant. See the [module docs](self) for the model.
///
/// Real-time safe after [`Plant::new`]: no allocation, bounded work per substep.
#[derive(Debug, Clone)]
pub struct Plant {
    sim: Hybrid<HeldTorques>,
    feet: FootParams,
    h: f64,
    /// Index of the last grid point reached: the plant's time is `n h` between events.
    n: u64,
    released: bool,
    laws: [JointLaw; JOINTS],
    /// Torques held over the last substep (joint coordinates).
    applied: [f64; JOINTS],
    swing: SwingFoot,
    zmp: Option<f64>,
    stats: PlantStats,
    hip_x0: f64,
    /// The walk's end when the plant, not [`Hybrid`], ended it (a tipped foot).
    end: Option<Outcome>,
    /// The rolling phase, while the stance foot rolls ([`FootContact::Rolling`]).
    roll: Option<Rolling>,
    /// The motors' work over the rolling phases finished so far, J.
    roll_work: f64,
    last_roll_entry: Option<RollRecord>,
    last_slap: Option<SlapRecord>,
}

impl Plant {
    /// A held plant at `cfg.x0`.
    ///
    /// # Errors
    /// [`ParamError`] for invalid parameters (field of [`CompassParams`], after folding the
    /// feet), substep, fall settings or initial state.
    pub fn new(cfg: &PlantConfig) -> Result<Self, ParamError> {
        ecc_core::error::check_range("h", cfg.h, 1e-7, 0.05, "s")?;
        ecc_core::error::check_positive("inertia", cfg.feet.inertia, "kg*m^2")?;
        if cfg.feet.contact == FootContact::Rolling {
            ecc_core::error::check_range("tip_angle", cfg.feet.tip_angle, 1e-9, 1.2, "rad")?;
        }
        let model = CompassModel::new(fold_feet(cfg.machine, cfg.feet.mass))?;
        let sim_cfg = SimConfig {
            h: cfg.h,
            duration: 1e6,
            max_steps: None,
            record_every: 0,
            falls: cfg.falls,
            ..SimConfig::default()
        };
        let mut held = HeldTorques::new(cfg.stance);
        if cfg.feet.contact != FootContact::Count {
            held.sole = Some([cfg.feet.heel, cfg.feet.toe]);
        }
        let sim = Hybrid::new(model, sim_cfg, held, 0.0, cfg.x0)?;
        let phi = model.params().phi;
        let hip_x0 = model.kinematics(&cfg.x0.theta).hip[0];
        Ok(Self {
            sim,
            feet: cfg.feet,
            h: cfg.h,
            n: 0,
            released: false,
            laws: [JointLaw::ZERO; JOINTS],
            applied: [0.0; JOINTS],
            swing: SwingFoot { psi: phi, dpsi: 0.0 },
            zmp: None,
            stats: PlantStats::default(),
            hip_x0,
            end: None,
            roll: None,
            roll_work: 0.0,
            last_roll_entry: None,
            last_slap: None,
        })
    }

    /// The compass model integrated (feet folded in).
    pub fn model(&self) -> &CompassModel {
        self.sim.model()
    }

    /// The feet.
    pub fn feet(&self) -> &FootParams {
        &self.feet
    }

    /// Substep, s.
    pub fn h(&self) -> f64 {
        self.h
    }

    /// Plant time, s (0 until released).
    pub fn t(&self) -> f64 {
        match &self.roll {
            Some(r) => r.t,
            None => self.sim.t(),
        }
    }

    /// Whether the person has let go.
    pub fn is_released(&self) -> bool {
        self.released
    }

    /// Lets go: from now on [`Plant::advance_to`] integrates, starting with the launch velocity.
    pub fn release(&mut self) {
        self.released = true;
    }

    /// The outcome once the walk has ended (a fall, or an integration error); `None` while it
    /// goes on.
    pub fn outcome(&self) -> Option<Outcome> {
        self.end.or(self.sim.ended())
    }

    /// Sets the motors' laws; they are sampled from the next substep on.
    pub fn set_laws(&mut self, laws: [JointLaw; JOINTS]) {
        self.laws = laws;
    }

    /// The laws in force.
    pub fn laws(&self) -> &[JointLaw; JOINTS] {
        &self.laws
    }

    /// Constant motor torques (joint coordinates, N·m), as [`JointLaw::constant`].
    pub fn set_torques(&mut self, tau: [f64; JOINTS]) {
        self.laws = tau.map(JointLaw::constant);
    }

    /// Integrates whole substeps until the plant time reaches `t` (so it ends less than one
    /// substep past `t`), unless held or ended. Returns the number of substeps taken.
    pub fn advance_to(&mut self, t: f64) -> u64 {
        let mut taken = 0;
        // The relative tolerance keeps a target exactly on the grid from costing an extra step.
        while self.released && self.outcome().is_none() && self.t() < t - 1e-9 * self.h {
            self.substep();
            taken += 1;
        }
        taken
    }

    /// One substep `[n h, (n + 1) h]`, with any heel strikes inside it. While the stance foot
    /// rolls, the plant integrates the rolling phase itself ([`FootContact::Rolling`]); at a slap
    /// [`Hybrid`] takes over again inside the substep, and the laws are sampled again after every
    /// event.
    pub fn substep(&mut self) {
        if !self.released || self.outcome().is_some() {
            return;
        }
        let t_end = (self.n + 1) as f64 * self.h;
        // At most a few events fit in one substep (Hybrid stops a Zeno run itself).
        for _ in 0..16 {
            let t0 = self.t();
            let tau_swing = self.hold(t_end - t0);
            if self.end.is_some() {
                return; // the held torques tip the foot at once
            }
            if self.roll.is_some() {
                match self.roll_advance(t_end, tau_swing) {
                    RollAdvance::Grid => break,
                    RollAdvance::Event => {
                        if self.t() >= t_end - 1e-9 * self.h {
                            break;
                        }
                        continue;
                    }
                    RollAdvance::Ended => return,
                }
            }
            let advance = self.sim.advance();
            self.integrate_swing_foot(self.sim.t() - t0, tau_swing);
            match advance {
                Advance::Grid => break,
                Advance::Event(ev) => {
                    if ev.kind == EventKind::HeelStrike {
                        self.land();
                    }
                    if let EventKind::ControllerSwitch(_) = ev.kind {
                        self.depart();
                        if self.end.is_some() {
                            return;
                        }
                    }
                    if self.sim.t() >= t_end - 1e-9 * self.h {
                        break; // the event sat on the grid point
                    }
                }
                Advance::Ended(_) => return,
            }
        }
        self.n = (self.t() / self.h).round() as u64;
        self.stats.substeps += 1;
    }

    /// Samples the laws at the current point and holds them over the next `dt`: sets the held
    /// torques in [`Hybrid`] and checks the ZMP. Returns the swing ankle's held torque.
    fn hold(&mut self, dt: f64) -> f64 {
        let point = *self.sim.point();
        let stance = self.sim.controller().stance();
        let swing = stance.other();
        // The legs and the swing leg's acceleration (under the torques held so far).
        let (x, ddth_swing) = match &self.roll {
            None => (point.state(), point.dx[3]),
            Some(r) => {
                let rs = roll_state(&r.x);
                let (tau_st, q_theta) = self.roll_inputs(&self.applied);
                let (_, dd) = foot_roll::forward_dynamics(self.model(), &r.foot, &rs, tau_st, &q_theta);
                (rs.to_flat(), dd[1])
            }
        };
        let q = self.joints();
        let dq = self.joint_velocities();
        let mut tau = [0.0; JOINTS];
        tau[HIP] = self.laws[HIP].torque(q[HIP], dq[HIP]);
        tau[stance.ankle()] = self.laws[stance.ankle()].torque(q[stance.ankle()], dq[stance.ankle()]);

        // Swing ankle: backward Euler on the foot (module docs), with the swing leg's motion
        // over dt predicted from its current acceleration.
        let law = self.laws[swing.ankle()];
        let i_f = self.feet.inertia;
        let (th, dth, ddth) = (x.theta[1], x.dtheta[1], ddth_swing);
        tau[swing.ankle()] = if dt > 0.0 {
            let th1 = th + dt * dth + 0.5 * dt * dt * ddth;
            let dth1 = dth + dt * ddth;
            // tau1 = c - kp (th1 - psi1) - kd (dth1 - dpsi1), psi1 = psi0 + dt dpsi1,
            // dpsi1 = dpsi0 - dt tau1 / I_f  =>  tau1 = b + g dpsi1.
            let b = law.c - law.kp * th1 + law.kp * self.swing.psi - law.kd * dth1;
            let g = law.kp * dt + law.kd;
            let dpsi1 = (self.swing.dpsi - dt / i_f * b) / (1.0 + dt / i_f * g);
            law.saturate(b + g * dpsi1)
        } else {
            law.torque(q[swing.ankle()], dq[swing.ankle()])
        };

        self.applied = tau;
        self.sim.update_controller(|c| c.tau = tau);
        // A torque that jumps at a sample can put an edge moment past zero at once, which no
        // crossing inside the substep would show.
        // The point re-evaluated for the new torques already holds the edge moments as its
        // switching surfaces (unarmed, NaN, for `count` and once the foot has departed).
        if self.roll.is_none() {
            let moments = self.sim.point().switching_surfaces();
            if let Some(edge) = moments.iter().position(|&m| m >= 0.0) {
                self.sim.update_controller(|c| c.departed = Some(edge));
                self.depart();
            }
        }

        // The stance foot passes the stance ankle's torque to the ground; a rolling foot stands
        // on its edge.
        if let Some(r) = &self.roll {
            self.zmp = Some(r.foot.c());
        } else {
            let r_n = self.sim.point().reaction.r_n;
            self.zmp = ecc_core::contact::zmp(tau[stance.ankle()], r_n);
        }
        let inside = self
            .zmp
            .is_some_and(|z| -self.feet.heel <= z && z <= self.feet.toe);
        if let Some(z) = self.zmp {
            self.stats.zmp_range[0] = self.stats.zmp_range[0].min(z);
            self.stats.zmp_range[1] = self.stats.zmp_range[1].max(z);
        }
        if self.stats.landings > 0 {
            let margin = self
                .zmp
                .map_or(f64::NEG_INFINITY, |z| (self.feet.toe - z).min(z + self.feet.heel));
            self.stats.zmp_margin = self.stats.zmp_margin.min(margin);
        }
        if !inside {
            self.stats.zmp_violations += 1;
            if !self.stats.zmp_outside {
                self.stats.zmp_excursions += 1;
            }
        }
        self.stats.zmp_outside = !inside;
        tau[swing.ankle()]
    }

    /// The stance foot leaves flat contact ([`HeldTorques`] knows over which edge): with
    /// [`FootContact::Tip`] the walk ends here as a fall, with [`FootContact::Rolling`] the
    /// rolling phase starts.
    fn depart(&mut self) {
        self.stats.departures += 1;
        match self.feet.contact {
            FootContact::Count => {}
            FootContact::Tip => self.tipped(),
            FootContact::Rolling => self.enter_roll(),
        }
    }

    fn tipped(&mut self) {
        self.end = Some(Outcome::Fell {
            t: self.t(),
            reason: FallReason::FootTipped,
        });
    }

    /// The rolling phase starts at the current flat state: the foot still flat and at rest on the
    /// edge [`HeldTorques`] departed over, the legs unchanged ([`RollState::enter`]). A sole of
    /// zero length on that side has no edge to roll about: the foot tips over its ankle.
    fn enter_roll(&mut self) {
        let edge = self.sim.controller().departed.unwrap_or(TOE);
        let foot = if edge == TOE {
            RollingFoot::toe(self.feet.toe, self.feet.inertia)
        } else {
            RollingFoot::heel(self.feet.heel, self.feet.inertia)
        };
        let Ok(foot) = foot else {
            self.tipped();
            return;
        };
        let t = self.sim.t();
        let rs = RollState::enter(&self.sim.point().state(), self.model().params().phi);
        let v = rs.to_vector();
        let x = X7::from_fn(|i, _| if i < 6 { v[i] } else { self.roll_work });
        self.roll = Some(Rolling { foot, edge, t, x });
        self.last_roll_entry = Some(RollRecord {
            t,
            edge,
            state: rs,
            work: self.roll_work,
        });
    }

    /// The stance ankle's torque and the generalized force `S u` on `theta` of held torques.
    fn roll_inputs(&self, tau: &[f64; JOINTS]) -> (f64, Vector2<f64>) {
        let stance = self.sim.controller().stance();
        let (u, _) = robot::compass_inputs(tau, stance);
        (tau[stance.ankle()], S * u)
    }

    /// The rolling phase's derivative under held inputs.
    fn roll_deriv(
        model: &CompassModel,
        foot: &RollingFoot,
        x: &X7,
        tau_st: f64,
        q_theta: &Vector2<f64>,
    ) -> X7 {
        let rs = roll_state(x);
        let (ddpsi, dd) = foot_roll::forward_dynamics(model, foot, &rs, tau_st, q_theta);
        let w = foot_roll::power(&rs, tau_st, q_theta);
        X7::from_column_slice(&[rs.dpsi, rs.dtheta[0], rs.dtheta[1], ddpsi, dd[0], dd[1], w])
    }

    /// The rolling phase's guards at `x` under held inputs ([`ecc_sim::FallConfig`] as
    /// [`Hybrid`] applies it; NaN: not armed).
    fn roll_guards(&self, foot: &RollingFoot, x: &X7, tau_st: f64, q_theta: &Vector2<f64>) -> [f64; NRG] {
        let model = self.model();
        let rs = roll_state(x);
        let phi = model.params().phi;
        let sb = foot.sign() * rs.beta(phi);
        let falls = self.sim.config().falls;
        let mut g = [f64::NAN; NRG];
        g[R_SLAP] = -sb;
        g[R_TIP] = sb - self.feet.tip_angle;
        let f = foot_roll::pivot_force(model, foot, &rs, tau_st, q_theta);
        if falls.lift_off {
            g[R_LIFT] = -f.r_n;
        }
        if let Some(mu) = falls.friction {
            g[R_SLIP] = f.r_t.abs() - mu * f.r_n;
        }
        g[R_HIP] = falls.hip_height_min * model.params().l - foot_roll::hip_height(model, foot, &rs);
        if falls.backward {
            g[R_BACK] = -rs.dtheta[0];
        }
        g[R_STRIKE] = -foot_roll::swing_foot_clearance(model, foot, &rs);
        g
    }

    /// Integrates the rolling phase to `t_end` (RK4 on [`X7`] with the held torques), or to its
    /// first event before: a slap (back to [`Hybrid`]), or a fall.
    fn roll_advance(&mut self, t_end: f64, tau_swing: f64) -> RollAdvance {
        let Some(r) = self.roll else {
            return RollAdvance::Ended;
        };
        let model = *self.model();
        let (tau_st, q_theta) = self.roll_inputs(&self.applied);
        let foot = r.foot;
        let rk4 = |s: f64| {
            let mut f = |_t: f64, x: &X7| Self::roll_deriv(&model, &foot, x, tau_st, &q_theta);
            ecc_core::rk4::rk4_step(&mut f, 0.0, &r.x, s)
        };
        let span = t_end - r.t;
        let x1 = rk4(span);
        if !x1.iter().all(|v| v.is_finite()) {
            self.end = Some(Outcome::Error {
                t: r.t,
                reason: SimErrorKind::NonFiniteState,
            });
            return RollAdvance::Ended;
        }
        let g0 = self.roll_guards(&foot, &r.x, tau_st, &q_theta);
        let g1 = self.roll_guards(&foot, &x1, tau_st, &q_theta);
        // (guard, tau_lo, tau_hi) of the first event.
        let mut fired: [Option<(f64, f64)>; NRG] = [None; NRG];
        for i in 0..NRG {
            if i == R_SLAP && g0[i] >= 0.0 && g1[i] > 0.0 {
                // A grazing entry whose first step already points back to flat: the foot
                // slaps at the step's end (its `dpsi` of the order of the integration error).
                fired[i] = Some((span, span));
                continue;
            }
            if !(g0[i] < 0.0 && g1[i] >= 0.0) {
                continue;
            }
            let root = isolate(
                |s| self.roll_guards(&foot, &rk4(s), tau_st, &q_theta)[i],
                span,
                g0[i],
                g1[i],
                DEFAULT_TIME_TOL,
                200,
            );
            if i == R_STRIKE {
                let x = rk4(root.tau_hi);
                if x[1] - x[2] <= 0.0 {
                    continue; // the mid-stance scuff, not an impact
                }
            }
            fired[i] = Some((root.tau_lo, root.tau_hi));
        }
        let first = (0..NRG)
            .filter_map(|i| fired[i].map(|(_, hi)| (i, hi)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        let Some((first, s_ev)) = first else {
            self.roll_to(t_end, x1, span, tau_swing);
            return RollAdvance::Grid;
        };
        let x_ev = if s_ev == span { x1 } else { rk4(s_ev) };
        let t_ev = r.t + s_ev;
        self.roll_to(t_ev, x_ev, s_ev, tau_swing);
        // Guards whose bracket reaches the first event's time fire with it; falls first.
        let coincident = |i: usize| i == first || fired[i].is_some_and(|(lo, _)| lo <= s_ev);
        let fall = [
            (R_TIP, FallReason::FootTipped),
            (R_LIFT, FallReason::StanceFootLiftOff),
            (R_SLIP, FallReason::Slip),
            (R_HIP, FallReason::HipTooLow),
            (R_BACK, FallReason::Backward),
            (R_STRIKE, FallReason::StrikeWhileRolling),
        ]
        .into_iter()
        .find(|&(i, _)| coincident(i));
        if let Some((_, reason)) = fall {
            self.end = Some(Outcome::Fell { t: t_ev, reason });
            return RollAdvance::Ended;
        }
        self.slap();
        if self.outcome().is_some() {
            RollAdvance::Ended
        } else {
            RollAdvance::Event
        }
    }

    /// Moves the rolling phase to `(t, x)`, `dt` after where it was, with the swing foot and the
    /// rolling statistics.
    fn roll_to(&mut self, t: f64, x: X7, dt: f64, tau_swing: f64) {
        let phi = self.model().params().phi;
        if let Some(r) = &mut self.roll {
            r.t = t;
            r.x = x;
            self.stats.roll_time += dt;
            let beta = roll_state(&x).beta(phi).abs();
            self.stats.max_roll_angle = self.stats.max_roll_angle.max(beta);
        }
        self.integrate_swing_foot(dt, tau_swing);
    }

    /// The foot slaps back flat ([`foot_roll::slap`]) and [`Hybrid`] takes over at that time and
    /// state; the edges are watched again, and a foot whose edge moment is already past zero
    /// starts to roll again at once, from rest.
    fn slap(&mut self) {
        let Some(r) = self.roll.take() else {
            return;
        };
        let pre = roll_state(&r.x);
        let (post, dk) = foot_roll::slap(self.model(), &r.foot, &pre);
        self.roll_work = r.x[6];
        self.stats.slaps += 1;
        self.last_slap = Some(SlapRecord {
            pre: RollRecord {
                t: r.t,
                edge: r.edge,
                state: pre,
                work: self.roll_work,
            },
            post,
            energy_change: dk,
        });
        self.sim.update_controller(|c| c.departed = None);
        self.sim.restart(r.t, &post);
        if self.sim.ended().is_none() && self.sim.controller().departed.is_some() {
            self.depart();
        }
    }

    /// The swing foot under a constant torque `tau` (swing ankle, acting `-tau` on the foot).
    fn integrate_swing_foot(&mut self, dt: f64, tau: f64) {
        let acc = -tau / self.feet.inertia;
        self.swing.psi += dt * self.swing.dpsi + 0.5 * dt * dt * acc;
        self.swing.dpsi += dt * acc;
    }

    /// Bookkeeping of a heel strike (the stance leg has already been swapped by
    /// [`HeldTorques::begin_step`]): the landed foot is set flat, the lifted one is at rest.
    fn land(&mut self) {
        let phi = self.model().params().phi;
        let err = self.swing.psi - phi;
        self.stats.landings += 1;
        self.stats.last_landing_error = err;
        self.stats.max_landing_error = self.stats.max_landing_error.max(err.abs());
        // False for a NaN error too (impossible with finite torques), which then counts as bad.
        let on_target = err.abs() <= self.feet.landing_tolerance;
        if !on_target {
            self.stats.bad_landings += 1;
        }
        self.swing = SwingFoot { psi: phi, dpsi: 0.0 };
    }

    /// The compass state `[stance, swing]` (velocities zero while held).
    pub fn state(&self) -> CompassState {
        if let Some(r) = &self.roll {
            return roll_state(&r.x).to_flat();
        }
        let mut x = self.sim.point().state();
        if !self.released {
            x.dtheta = ecc_core::nalgebra::Vector2::zeros();
        }
        x
    }

    /// The leg that stands.
    pub fn stance(&self) -> Leg {
        self.sim.controller().stance()
    }

    /// `[theta_A, theta_B]` and their rates.
    pub fn leg_angles(&self) -> ([f64; 2], [f64; 2]) {
        let x = self.state();
        match self.stance() {
            Leg::A => ([x.theta[0], x.theta[1]], [x.dtheta[0], x.dtheta[1]]),
            Leg::B => ([x.theta[1], x.theta[0]], [x.dtheta[1], x.dtheta[0]]),
        }
    }

    /// `[psi_A, psi_B]` and their rates.
    pub fn foot_angles(&self) -> ([f64; 2], [f64; 2]) {
        let phi = self.model().params().phi;
        let dpsi = if self.released { self.swing.dpsi } else { 0.0 };
        let (st, dst) = match &self.roll {
            Some(r) => (r.x[0], r.x[3]),
            None => (phi, 0.0),
        };
        match self.stance() {
            Leg::A => ([st, self.swing.psi], [dst, dpsi]),
            Leg::B => ([self.swing.psi, st], [dpsi, dst]),
        }
    }

    /// Joint positions, what ideal encoders read ([`robot::joints_from_angles`]).
    pub fn joints(&self) -> [f64; JOINTS] {
        let (theta, _) = self.leg_angles();
        let (psi, _) = self.foot_angles();
        robot::joints_from_angles(theta[0], theta[1], psi[0], psi[1])
    }

    /// Joint velocities (the same linear map on the rates).
    pub fn joint_velocities(&self) -> [f64; JOINTS] {
        let (_, dtheta) = self.leg_angles();
        let (_, dpsi) = self.foot_angles();
        robot::joints_from_angles(dtheta[0], dtheta[1], dpsi[0], dpsi[1])
    }

    /// Torques held over the last substep, joint coordinates, N·m.
    pub fn applied_torques(&self) -> [f64; JOINTS] {
        self.applied
    }

    /// The laws evaluated at the current state: the torque each motor applies right now.
    pub fn law_torques(&self) -> [f64; JOINTS] {
        let (q, dq) = (self.joints(), self.joint_velocities());
        [HIP, ANKLE_A, ANKLE_B].map(|i| self.laws[i].torque(q[i], dq[i]))
    }

    /// Heel strikes so far.
    pub fn steps(&self) -> u32 {
        self.sim.steps()
    }

    /// How far the hip has moved along +x since the start, m.
    pub fn distance(&self) -> f64 {
        if let Some(r) = &self.roll {
            // The ankle: the pivot (`c` along the flat sole from the flat ankle) plus its offset.
            let rs = roll_state(&r.x);
            let phi = self.model().params().phi;
            let c = r.foot.c();
            let ankle = self.sim.stance_foot()[0] + c * phi.cos() + foot_roll::ankle_offset(&r.foot, &rs)[0];
            let hip = self.model().kinematics(&rs.theta).hip;
            return ankle + hip[0] - self.hip_x0;
        }
        let hip = self.model().kinematics(&self.sim.point().state().theta).hip;
        self.sim.stance_foot()[0] + hip[0] - self.hip_x0
    }

    /// Mechanical energy of the legs (Eq. 9, zero potential at the stance foot), J; the feet's
    /// spin is not included. While the stance foot rolls: `E_r` of [`foot_roll::energy`] (the
    /// potential zero at the flat foot's ankle, the stance foot's spin included).
    pub fn energy(&self) -> f64 {
        if let Some(r) = &self.roll {
            return foot_roll::energy(self.model(), &r.foot, &roll_state(&r.x));
        }
        self.model().energy(&self.state())
    }

    /// The rolling state and its pivot edge ([`TOE`] or [`HEEL`]) while the stance foot rolls.
    pub fn rolling(&self) -> Option<(usize, RollState)> {
        self.roll.map(|r| (r.edge, roll_state(&r.x)))
    }

    /// The motors' work over the rolling phases so far (the current one included), J: with
    /// [`Self::energy`] while rolling, `E_r` changes by exactly this (to the integration error).
    pub fn rolling_work(&self) -> f64 {
        self.roll.map_or(self.roll_work, |r| r.x[6])
    }

    /// The last rolling phase's start.
    pub fn last_roll_entry(&self) -> Option<&RollRecord> {
        self.last_roll_entry.as_ref()
    }

    /// The last foot slap.
    pub fn last_slap(&self) -> Option<&SlapRecord> {
        self.last_slap.as_ref()
    }

    /// The ZMP at the last sample, m from the stance ankle along the ground (`None` when
    /// `R_n <= 0` or before the first substep).
    pub fn zmp(&self) -> Option<f64> {
        self.zmp
    }

    /// Counters and extremes.
    pub fn stats(&self) -> &PlantStats {
        &self.stats
    }

    /// The simulator underneath (read-only). While the stance foot rolls, its point stays where
    /// the rolling phase started ([`Self::rolling`] has the state).
    pub fn hybrid(&self) -> &Hybrid<HeldTorques> {
        &self.sim
    }
}

/// Folds a point mass `m_f` at each ankle into the compass legs: leg mass `m + m_f`, its CoM at
/// `a' = m a / (m + m_f)` from the foot, `b' = l - a'`. Mass and centre of mass of each leg are
/// preserved (so gravity, the ground reaction and linear momentum are exact); the plant module
/// docs say what is not. `m_f = 0` returns `p` bit for bit.
pub fn fold_feet(p: CompassParams, m_f: f64) -> CompassParams {
    if m_f == 0.0 {
        return p;
    }
    let mut out = p;
    let m = p.m + m_f;
    out.m = m;
    out.a = p.m * p.a / m;
    out.b = p.l - out.a;
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(phi: f64) -> PlantConfig {
        PlantConfig {
            machine: CompassParams::table1().with_slope(phi),
            feet: FootParams {
                mass: 0.0,
                inertia: 1e-3,
                heel: 0.03,
                toe: 0.06,
                landing_tolerance: 0.05,
                contact: FootContact::Tip,
                tip_angle: 0.35,
            },
            h: 1e-3,
            falls: FallConfig::default(),
            x0: CompassState::new([-0.14, 0.14], [0.68, 0.62]),
            stance: Leg::A,
        }
    }

    #[test]
    fn held_until_released() {
        let mut p = Plant::new(&cfg(0.0)).unwrap();
        p.set_torques([1.0, 1.0, 1.0]);
        assert_eq!(p.advance_to(1.0), 0);
        assert_eq!(p.t(), 0.0);
        assert_eq!(p.joint_velocities(), [0.0; 3]);
        assert_eq!(p.joints(), robot::joints_from_angles(-0.14, 0.14, 0.0, 0.0));
        p.release();
        p.set_torques([0.0; 3]);
        assert_eq!(p.advance_to(0.0105), 11);
        assert!((p.t() - 0.011).abs() < 1e-15);
        assert!(p.joint_velocities()[ANKLE_A] > 0.5);
    }

    #[test]
    fn held_torques_swap_legs_at_each_step() {
        let model = CompassModel::new(CompassParams::table1()).unwrap();
        let x = CompassState::default();
        let mut c = HeldTorques::new(Leg::B);
        c.begin_step(&model, 0.0, &x);
        assert_eq!(c.stance(), Leg::B);
        c.begin_step(&model, 0.1, &x);
        assert_eq!((c.stance(), c.mode_index()), (Leg::A, 0));
        c.tau = [0.3, 0.2, -0.1];
        let out = c.compute(&model, 0.0, &x);
        assert_eq!(out.u, robot::compass_inputs(&c.tau, Leg::A).0);
        c.tau[0] = f64::NAN;
        assert_eq!(c.compute(&model, 0.0, &x).status, Status::NON_FINITE_OUTPUT);
    }

    #[test]
    fn joint_law_saturates_and_never_returns_nan() {
        let law = JointLaw {
            c: 1.0,
            kp: 10.0,
            kd: 1.0,
            limit: 2.0,
        };
        assert_eq!(law.torque(0.05, 0.1), 1.0 - 0.5 - 0.1);
        assert_eq!(law.torque(-1.0, 0.0), 2.0);
        assert_eq!(law.torque(1.0, 0.0), -2.0);
        assert_eq!(law.torque(f64::NAN, 0.0), 0.0);
        assert_eq!(JointLaw::ZERO.torque(1.0, 1.0), 0.0);
    }

    #[test]
    fn stiff_swing_ankle_gains_stay_stable() {
        // The largest gains the Mini Cheetah ranges allow, on a light foot at h = 1 ms: an
        // explicit hold would diverge (kd h / I_f = 5), the backward-Euler hold settles.
        let mut c = cfg(0.0);
        c.feet.inertia = 1e-3;
        let mut p = Plant::new(&c).unwrap();
        let mut laws = [JointLaw::ZERO; 3];
        laws[ANKLE_B] = JointLaw {
            c: 500.0 * 0.14,
            kp: 500.0,
            kd: 5.0,
            limit: 100.0,
        };
        p.set_laws(laws);
        p.release();
        p.advance_to(0.2);
        let q = p.joints();
        let (_, dpsi) = p.foot_angles();
        assert!(dpsi[1].abs() < 10.0, "{dpsi:?}");
        assert!((q[ANKLE_B] - 0.14).abs() < 0.05, "{q:?}");
    }

    #[test]
    fn zmp_is_checked_against_the_sole() {
        let mut c = cfg(0.0);
        c.feet.contact = FootContact::Count;
        let mut p = Plant::new(&c).unwrap();
        p.release();
        p.advance_to(0.005);
        assert_eq!(p.stats().zmp_violations, 0);
        assert_eq!(p.zmp(), Some(0.0));
        // -u1 / R_n with R_n ~ 37 N: 3 N m on the stance ankle puts the ZMP 8 cm behind it.
        let mut tau = [0.0; 3];
        tau[ANKLE_A] = 3.0;
        p.set_torques(tau);
        p.advance_to(0.008);
        assert_eq!(p.stats().zmp_violations, 3);
        assert_eq!(p.stats().zmp_excursions, 1);
        assert!(p.stats().zmp_outside && p.zmp().unwrap() < -0.03);
        assert!(p.stats().zmp_range[0] < -0.03 && p.stats().zmp_range[1] == 0.0);
    }

    /// A torque past what the sole carries at a sample tips the foot there and then.
    #[test]
    fn a_foot_tips_at_once_under_a_torque_the_sole_cannot_carry() {
        let mut p = Plant::new(&cfg(0.0)).unwrap();
        p.release();
        p.advance_to(0.005);
        let mut tau = [0.0; 3];
        tau[ANKLE_A] = 3.0; // the ZMP 8 cm behind the ankle, 5 cm past the heel
        p.set_torques(tau);
        p.advance_to(0.008);
        assert_eq!(
            p.outcome(),
            Some(Outcome::Fell {
                t: 0.005,
                reason: FallReason::FootTipped
            })
        );
        assert_eq!((p.stats().departures, p.t()), (1, 0.005));
        // Frozen: nothing runs after the fall.
        assert_eq!(p.advance_to(1.0), 0);
    }

    /// A held torque the sole carries at first, until the swing changes `R_n`: the foot tips
    /// inside a substep, at the instant the heel's moment `tau_st - heel R_n` crosses zero,
    /// located to the event tolerance — off the substep grid, with the moment zero there.
    #[test]
    fn a_foot_tips_at_the_located_instant_the_edge_moment_changes_sign() {
        let base = Plant::new(&cfg(0.0)).unwrap();
        let r_n = base.hybrid().point().reaction.r_n;
        let mut found = 0;
        for frac in [0.90, 0.95, 0.98, 0.99] {
            for hip in [-3.0, -2.0] {
                let mut p = Plant::new(&cfg(0.0)).unwrap();
                let mut tau = [0.0; 3];
                tau[ANKLE_A] = frac * 0.03 * r_n; // inside the heel at the start
                tau[HIP] = hip; // swings the legs, so R_n changes
                p.set_torques(tau);
                p.release();
                p.advance_to(0.5);
                // A strong hip torque may throw the walker backward first, or change R_n so much
                // that the foot tips at once (the case above).
                let Some(Outcome::Fell {
                    t,
                    reason: FallReason::FootTipped,
                }) = p.outcome()
                else {
                    continue;
                };
                if t == 0.0 {
                    continue;
                }
                let off_grid = (t / p.h() - (t / p.h()).round()).abs() * p.h();
                assert!(
                    off_grid > 1e-9,
                    "t = {t}: the crossing should lie inside a substep"
                );
                let x = p.hybrid().point().state();
                let m = p.hybrid().controller().edge_moments(p.model(), &x)[HEEL];
                // The event's upper bracket end: at most the moment's rate times the tolerance past 0.
                assert!((0.0..1e-9).contains(&m), "heel moment {m} at the fall");
                found += 1;
            }
        }
        assert!(found >= 2, "too few of the torques tipped the foot ({found})");
    }

    /// With `tip` and with `rolling`, the plant watches the edges but its flat path is that of
    /// `count`, bit for bit, as long as the ZMP stays on the sole: the surfaces are compared,
    /// never fed back.
    #[test]
    fn watching_the_edges_changes_nothing_while_the_foot_is_flat() {
        for watching in [FootContact::Tip, FootContact::Rolling] {
            let mut plants = [FootContact::Count, watching].map(|contact| {
                let mut c = cfg(0.0);
                c.feet.contact = contact;
                let mut p = Plant::new(&c).unwrap();
                p.release();
                p
            });
            for k in 0..3000 {
                // Small torques that keep the ZMP inside: a gentle hip swing, a stance ankle push.
                let tau = [0.3 * (k as f64 * 0.01).sin(), 0.2, -0.1];
                for p in &mut plants {
                    p.set_torques(tau);
                    p.advance_to((k + 1) as f64 * 1e-3);
                }
                let [a, b] = &plants;
                assert_eq!(
                    a.hybrid().point().x,
                    b.hybrid().point().x,
                    "{watching:?} at {k} ms"
                );
                assert_eq!(a.foot_angles(), b.foot_angles());
                assert_eq!(a.energy(), b.energy());
                if a.outcome().is_some() {
                    break;
                }
            }
            assert_eq!(plants[0].stats().zmp_violations, 0);
            assert_eq!(plants[1].stats().departures, 0);
            assert!(
                plants[0].steps() >= 1,
                "the test should walk through a heel strike"
            );
        }
    }

    fn rolling_cfg() -> PlantConfig {
        let mut c = cfg(0.0);
        c.feet.contact = FootContact::Rolling;
        c
    }

    /// Substeps until `done` holds (or 1 s passes, or the walk ends); returns whether it held.
    fn run_until(p: &mut Plant, mut done: impl FnMut(&Plant) -> bool) -> bool {
        for _ in 0..1000 {
            if done(p) {
                return true;
            }
            if p.outcome().is_some() {
                return false;
            }
            p.substep();
        }
        done(p)
    }

    /// A stance-ankle torque of 1.5 N m (the sole carries 0.03 R_n ~ 1.1 N m behind the ankle)
    /// for 6 ms from t = 5 ms, then none: the foot rolls onto its heel, stops, falls back and
    /// slaps. Returns the plant just after the substep of the slap.
    fn heel_roll_and_slap() -> Plant {
        heel_roll_and_slap_at(1e-3)
    }

    fn heel_roll_and_slap_at(h: f64) -> Plant {
        let mut c = rolling_cfg();
        c.h = h;
        let mut p = Plant::new(&c).unwrap();
        p.release();
        p.advance_to(0.005);
        let mut tau = [0.0; 3];
        tau[ANKLE_A] = 1.5;
        p.set_torques(tau);
        p.advance_to(0.011);
        assert_eq!(p.rolling().map(|(e, _)| e), Some(HEEL), "{:?}", p.outcome());
        p.set_torques([0.0; 3]);
        assert!(run_until(&mut p, |p| p.stats().slaps > 0), "{:?}", p.outcome());
        p
    }

    /// Over a rolling phase inside the plant `E_r` changes by the motors' work, and the slap
    /// loses exactly the kinetic energy `dK` of `foot_roll::slap` (the Hybrid run resumes from
    /// that state).
    #[test]
    fn rolling_phase_balances_energy_and_the_slap_loses_dk() {
        let p = heel_roll_and_slap();
        let model = *p.model();
        let foot = RollingFoot::heel(0.03, 1e-3).unwrap();
        let entry = *p.last_roll_entry().unwrap();
        let slap = *p.last_slap().unwrap();
        let de = foot_roll::energy(&model, &foot, &slap.pre.state)
            - foot_roll::energy(&model, &foot, &entry.state);
        let w = slap.pre.work - entry.work;
        println!(
            "rolled {:.4} s, max |beta| {:.4e} rad, dE_r {de:.6e} J, W {w:.6e} J, error {:.3e} J",
            slap.pre.t - entry.t,
            p.stats().max_roll_angle,
            de - w
        );
        assert!(w.abs() > 1e-3, "the motor should work on the rolling foot ({w})");
        assert!((de - w).abs() <= 1e-9, "dE_r {de} vs W {w}");
        // The slap: Hybrid resumed at the slap's time from the post-slap state.
        let resumed = p.hybrid().pre_event_point();
        assert_eq!(resumed.t, slap.pre.t);
        let post = resumed.state();
        let k_pre = foot_roll::kinetic_energy(&model, &foot, &slap.pre.state);
        let dk = model.kinetic_energy(&post) - k_pre;
        println!(
            "slap: dpsi {:.4e} rad/s, dK {:.6e} J, plant {dk:.6e} J",
            slap.pre.state.dpsi, slap.energy_change
        );
        assert!(slap.energy_change < -1e-6, "{}", slap.energy_change);
        assert!((dk - slap.energy_change).abs() <= 1e-12 * slap.energy_change.abs());
        // And the whole energy jump: dK, and the potential of the ankle's height `c sin beta`
        // (the located slap's `beta` is within the event tolerance of 0).
        let jump = model.energy(&post) - foot_roll::energy(&model, &foot, &slap.pre.state);
        let m_t = model.params().m_h + 2.0 * model.params().m;
        let bound = 1e-12 * slap.energy_change.abs() + m_t * 9.81 * 0.03 * slap.pre.state.beta(0.0).abs();
        assert!(
            (jump - slap.energy_change).abs() <= bound,
            "{jump} vs {}",
            slap.energy_change
        );
        assert_eq!((p.stats().slaps, p.stats().departures), (1, 1));
    }

    /// The slap is located inside the substep: `beta` is zero to the event tolerance there, and
    /// the time is off the grid.
    #[test]
    fn the_slap_is_located_inside_the_substep() {
        let p = heel_roll_and_slap();
        let slap = *p.last_slap().unwrap();
        let x = slap.pre.state;
        let beta = x.beta(0.0);
        println!("slap at t = {}, beta {beta:e}, dpsi {:e}", slap.pre.t, x.dpsi);
        assert!(x.dpsi > 0.1, "falling back onto the sole, {}", x.dpsi);
        // Just past the surface (slap guard -sign(c) beta = beta >= 0), within the tolerance.
        assert!(beta >= 0.0 && beta <= x.dpsi * 1e-12, "beta {beta:e}");
        let t = slap.pre.t;
        let off_grid = (t / p.h() - (t / p.h()).round()).abs() * p.h();
        assert!(off_grid > 1e-9, "t = {t}");
        assert!(p.rolling().is_none());
        assert!(p.stats().roll_time > 0.005 && (p.stats().roll_time - (t - 0.005)).abs() < 1e-12);
    }

    /// Entering the rolling phase changes nothing of the legs: the rolling state at a located
    /// entry (inside a substep) is the flat state there, the foot flat and at rest, and the
    /// energy and joints read on.
    #[test]
    fn theta_and_dtheta_are_continuous_at_entry() {
        let base = Plant::new(&cfg(0.0)).unwrap();
        let r_n = base.hybrid().point().reaction.r_n;
        let mut found = 0;
        for frac in [0.90, 0.95, 0.98] {
            let mut p = Plant::new(&rolling_cfg()).unwrap();
            let mut tau = [0.0; 3];
            tau[ANKLE_A] = frac * 0.03 * r_n;
            tau[HIP] = -3.0;
            p.set_torques(tau);
            p.release();
            if !run_until(&mut p, |p| p.rolling().is_some()) {
                continue;
            }
            let entry = *p.last_roll_entry().unwrap();
            if entry.t == 0.0 {
                continue;
            }
            // Hybrid stopped at the located departure.
            let flat = p.hybrid().point();
            assert_eq!(flat.t, entry.t);
            assert_eq!(entry.state.to_flat(), flat.state());
            assert_eq!((entry.state.psi, entry.state.dpsi), (0.0, 0.0));
            assert_eq!(entry.edge, HEEL);
            let off_grid = (entry.t / p.h() - (entry.t / p.h()).round()).abs() * p.h();
            assert!(off_grid > 1e-9);
            let foot = RollingFoot::heel(0.03, 1e-3).unwrap();
            let (e_r, e_flat) = (
                foot_roll::energy(p.model(), &foot, &entry.state),
                p.model().energy(&flat.state()),
            );
            assert!((e_r - e_flat).abs() <= 1e-12 * e_flat.abs(), "{e_r} vs {e_flat}");
            found += 1;
        }
        assert!(found >= 1, "no located entry");
    }

    /// A torque beyond the heel rolls the foot onto its heel (`beta < 0`), one beyond the toe
    /// onto its toe (`beta > 0`); the accessors read the rolling foot.
    #[test]
    fn toe_and_heel_both_roll() {
        for (t_st, edge) in [(1.5, HEEL), (-3.0, TOE)] {
            let mut p = Plant::new(&rolling_cfg()).unwrap();
            p.release();
            p.advance_to(0.005);
            let mut tau = [0.0; 3];
            tau[ANKLE_A] = t_st;
            p.set_torques(tau);
            p.advance_to(0.015);
            let (e, x) = p.rolling().unwrap_or_else(|| panic!("{t_st}: {:?}", p.outcome()));
            assert_eq!(e, edge);
            let sign = if edge == TOE { 1.0 } else { -1.0 };
            assert!(sign * x.psi > 1e-3 && sign * x.dpsi > 0.0, "{t_st}: {x:?}");
            let c = if edge == TOE { 0.06 } else { -0.03 };
            assert_eq!(p.zmp(), Some(c));
            assert_eq!(p.foot_angles().0[0], x.psi);
            assert_eq!(p.foot_angles().1[0], x.dpsi);
            assert_eq!(p.state(), x.to_flat());
            assert_eq!(
                p.joints(),
                robot::joints_from_angles(x.theta[0], x.theta[1], x.psi, p.foot_angles().0[1])
            );
            assert!((p.t() - 0.015).abs() < 1e-12);
            assert!(p.stats().roll_time > 0.0095);
        }
    }

    /// A torque held beyond the sole turns the foot until it tips past `tip_angle`: a
    /// `foot tipped` fall at the located instant.
    #[test]
    fn a_torque_held_beyond_the_sole_tips_the_rolling_foot() {
        for (t_st, tip) in [(3.0, 0.35), (-4.0, 0.2)] {
            let mut c = rolling_cfg();
            c.feet.tip_angle = tip;
            let mut p = Plant::new(&c).unwrap();
            p.release();
            p.advance_to(0.005);
            let mut tau = [0.0; 3];
            tau[ANKLE_A] = t_st;
            p.set_torques(tau);
            p.advance_to(1.0);
            let Some(Outcome::Fell { t, reason }) = p.outcome() else {
                panic!("{:?}", p.outcome());
            };
            println!(
                "{t_st}: {reason:?} at {t}, max roll {:.6}",
                p.stats().max_roll_angle
            );
            assert_eq!(reason, FallReason::FootTipped, "{t_st}");
            let (_, x) = p.rolling().unwrap();
            let over = x.beta(0.0).abs() - tip;
            assert!((0.0..1e-9).contains(&over), "{over:e}");
            assert!((p.stats().max_roll_angle - tip).abs() < 1e-9);
            assert_eq!(p.t(), t);
        }
    }

    /// A swing foot that lands while the stance foot rolls on its toe ends the walk as
    /// `strike while rolling` (not modelled), at the located instant the swing foot reaches the
    /// ground with the legs crossed.
    #[test]
    fn a_heel_strike_while_rolling_ends_the_walk() {
        // The walk of the fingerprint test above, up to its first heel strike.
        let walk = |k: u32| [0.3 * (f64::from(k) * 0.01).sin(), 0.2, -0.1];
        let mut reference = Plant::new(&rolling_cfg()).unwrap();
        reference.release();
        let mut k = 0;
        while reference.steps() == 0 && reference.outcome().is_none() && k < 3000 {
            reference.set_torques(walk(k));
            k += 1;
            reference.advance_to(f64::from(k) * 1e-3);
        }
        assert_eq!(reference.steps(), 1, "{:?}", reference.outcome());
        let k_hs = k;
        let mut found = 0;
        for lead in [10, 20, 40, 80] {
            let mut p = Plant::new(&rolling_cfg()).unwrap();
            p.release();
            for k in 0..k_hs + 200 {
                let mut tau = walk(k);
                if k + lead >= k_hs {
                    tau[ANKLE_A] = -3.0; // beyond the toe: the foot rolls onto it
                }
                p.set_torques(tau);
                p.advance_to(f64::from(k + 1) * 1e-3);
            }
            let outcome = p.outcome();
            println!(
                "lead {lead}: {outcome:?}, max roll {:.4}",
                p.stats().max_roll_angle
            );
            let Some(Outcome::Fell {
                t,
                reason: FallReason::StrikeWhileRolling,
            }) = outcome
            else {
                continue;
            };
            let (edge, x) = p.rolling().unwrap();
            assert_eq!(edge, TOE);
            assert!(x.theta[0] - x.theta[1] > 0.0);
            let foot = RollingFoot::toe(0.06, 1e-3).unwrap();
            let clearance = foot_roll::swing_foot_clearance(p.model(), &foot, &x);
            assert!((-1e-9..=0.0).contains(&clearance), "{clearance:e}");
            assert_eq!(p.t(), t);
            assert_eq!(p.steps(), 0);
            found += 1;
        }
        assert!(found >= 2, "too few strikes while rolling ({found})");
    }

    /// The energy balance's error is RK4's: halving the substep divides it by about 16.
    #[test]
    fn the_rolling_energy_error_converges_at_fourth_order() {
        let err = |h: f64| {
            let p = heel_roll_and_slap_at(h);
            let model = *p.model();
            let foot = RollingFoot::heel(0.03, 1e-3).unwrap();
            let (entry, slap) = (*p.last_roll_entry().unwrap(), *p.last_slap().unwrap());
            let de = foot_roll::energy(&model, &foot, &slap.pre.state)
                - foot_roll::energy(&model, &foot, &entry.state);
            de - (slap.pre.work - entry.work)
        };
        let (e1, e2) = (err(1e-3), err(5e-4));
        println!(
            "energy error: h = 1 ms {e1:.3e} J, 0.5 ms {e2:.3e} J, ratio {:.1}",
            e1 / e2
        );
        assert!((8.0..32.0).contains(&(e1 / e2)), "{e1:e} {e2:e}");
    }

    /// The flat path with `contact = "count"` is the plant of before the rolling foot, bit for
    /// bit: FNV-1a over every substep's state, foot angles, ZMP and counters, for a walk with
    /// excursions, a heel strike and a fall, recorded on the commit before the change (3d3970f).
    #[test]
    fn count_is_the_plant_of_before_bit_for_bit() {
        let mut c = cfg(0.0);
        c.feet = FootParams {
            inertia: 5e-4,
            contact: FootContact::Count,
            ..c.feet
        };
        c.h = 5e-4;
        let mut p = Plant::new(&c).unwrap();
        p.release();
        let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |v: f64| {
            for b in v.to_bits().to_le_bytes() {
                hash ^= u64::from(b);
                hash = hash.wrapping_mul(0x0100_0000_01b3);
            }
        };
        for k in 0..3000 {
            // A walk's torques, and excursions: 3 N·m on the stance ankle now and then.
            let mut tau = [0.3 * (k as f64 * 0.01).sin(), 0.2, -0.1];
            if k % 700 > 690 {
                tau[ANKLE_A] = 3.0;
                tau[ANKLE_B] = -3.0;
            }
            p.set_torques(tau);
            p.advance_to((k + 1) as f64 * 1e-3);
            for v in p.hybrid().point().x.iter() {
                eat(*v);
            }
            let (psi, dpsi) = p.foot_angles();
            for v in psi.iter().chain(dpsi.iter()) {
                eat(*v);
            }
            let s = p.stats();
            eat(s.zmp_violations as f64);
            eat(s.zmp_excursions as f64);
            eat(s.landings as f64);
            eat(p.zmp().unwrap_or(f64::NAN));
            if p.outcome().is_some() {
                break;
            }
        }
        assert_eq!((p.steps(), p.stats().zmp_violations), (1, 18));
        assert_eq!(hash, 0x2b2e_2977_2b75_fe78, "t {}", p.t());
    }
}
