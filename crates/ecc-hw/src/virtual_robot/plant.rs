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
//!   ([`robot::compass_inputs`]). The stance foot is flat and fixed (`psi = phi`); the stance
//!   ankle's torque goes into the ground.
//! - **Heel strike** — the swing foot lands and becomes the stance foot: it is set flat, and how
//!   far from flat it touched down (`psi - phi`, rad) is recorded; a touch-down more than
//!   [`FootParams::landing_tolerance`] off counts as a bad landing. The old stance foot leaves
//!   the ground at rest relative to it (`psi = phi`, `psi_dot = 0`). The feet are light, so their
//!   rotational inertia is neglected in the impact map: the leg velocities jump as ecc-core's
//!   map says, and the landing foot's spin is simply lost.
//! - **Rolling** — the stance foot is not allowed to roll; instead the ZMP,
//!   `-tau_stance_ankle / R_n` along the ground from the ankle, is checked at every substep against
//!   the sole `[-heel, toe]`, and the substeps outside (or with `R_n <= 0`) are counted. Falls
//!   (hip too low, backward, lift-off, no lift-off at impact, optional slip) are [`Hybrid`]'s.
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
//! torques, set through [`Hybrid::update_controller`]); after a heel strike inside a substep
//! the laws are sampled again for the rest of it. The hip and stance-ankle torques are sampled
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
use ecc_core::model::compass::CompassModel;
use ecc_core::params::CompassParams;
use ecc_core::state::CompassState;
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
    /// (located inside the substep as a heel strike is). Never kinder than a real foot.
    #[default]
    Tip,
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
        self.sim.t()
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
        while self.released && self.outcome().is_none() && self.sim.t() < t - 1e-9 * self.h {
            self.substep();
            taken += 1;
        }
        taken
    }

    /// One substep `[n h, (n + 1) h]`, with any heel strikes inside it.
    pub fn substep(&mut self) {
        if !self.released || self.outcome().is_some() {
            return;
        }
        let t_end = (self.n + 1) as f64 * self.h;
        // At most a few events fit in one substep (Hybrid stops a Zeno run itself).
        for _ in 0..16 {
            let t0 = self.sim.t();
            let tau_swing = self.hold(t_end - t0);
            if self.end.is_some() {
                return; // the held torques tip the foot at once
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
        self.n = (self.sim.t() / self.h).round() as u64;
        self.stats.substeps += 1;
    }

    /// Samples the laws at the current point and holds them over the next `dt`: sets the held
    /// torques in [`Hybrid`] and checks the ZMP. Returns the swing ankle's held torque.
    fn hold(&mut self, dt: f64) -> f64 {
        let point = *self.sim.point();
        let x = point.state();
        let stance = self.sim.controller().stance();
        let swing = stance.other();
        let q = self.joints();
        let dq = self.joint_velocities();
        let mut tau = [0.0; JOINTS];
        tau[HIP] = self.laws[HIP].torque(q[HIP], dq[HIP]);
        tau[stance.ankle()] = self.laws[stance.ankle()].torque(q[stance.ankle()], dq[stance.ankle()]);

        // Swing ankle: backward Euler on the foot (module docs), with the swing leg's motion
        // over dt predicted from its current acceleration.
        let law = self.laws[swing.ankle()];
        let i_f = self.feet.inertia;
        let (th, dth, ddth) = (x.theta[1], x.dtheta[1], point.dx[3]);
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
        let x = self.sim.point().state();
        let moments = self.sim.controller().edge_moments(self.model(), &x);
        if self.sim.controller().departed.is_none() {
            if let Some(edge) = moments.iter().position(|&m| m >= 0.0) {
                self.sim.update_controller(|c| c.departed = Some(edge));
                self.depart();
            }
        }

        // The stance foot passes the stance ankle's torque to the ground.
        let r_n = self.sim.point().reaction.r_n;
        self.zmp = ecc_core::contact::zmp(tau[stance.ankle()], r_n);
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
    /// [`FootContact::Tip`] the walk ends here as a fall.
    fn depart(&mut self) {
        self.stats.departures += 1;
        if self.feet.contact == FootContact::Tip {
            self.end = Some(Outcome::Fell {
                t: self.sim.t(),
                reason: FallReason::FootTipped,
            });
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
        match self.stance() {
            Leg::A => ([phi, self.swing.psi], [0.0, dpsi]),
            Leg::B => ([self.swing.psi, phi], [dpsi, 0.0]),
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
        let hip = self.model().kinematics(&self.sim.point().state().theta).hip;
        self.sim.stance_foot()[0] + hip[0] - self.hip_x0
    }

    /// Mechanical energy of the legs (Eq. 9, zero potential at the stance foot), J; the feet's
    /// spin is not included.
    pub fn energy(&self) -> f64 {
        self.model().energy(&self.state())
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

    /// The simulator underneath (read-only).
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

    /// With `tip`, the plant watches the edges but its flat path is that of `count`, bit for
    /// bit, as long as the ZMP stays on the sole: the surfaces are compared, never fed back.
    #[test]
    fn watching_the_edges_changes_nothing_while_the_foot_is_flat() {
        let mut plants = [FootContact::Count, FootContact::Tip].map(|contact| {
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
            assert_eq!(a.hybrid().point().x, b.hybrid().point().x, "at {k} ms");
            assert_eq!(a.foot_angles(), b.foot_angles());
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
