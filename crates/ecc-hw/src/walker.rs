//! The controller of the real machine, one 1 ms sample at a time (§5 of the paper, docs/scenarios.md
//! fig8): encoders → pose and filtered velocities → heel-strike detection and stance swap →
//! VIM model following (Eqs. 29–30) of the ECC-with-ZMP controller → swing-ankle PID → motor
//! torques, with the safety checks in front of every output.
//!
//! [`Walker::tick`] is pure computation: no I/O, no allocation, no syscalls, so it runs the same
//! in the hardware loop, in tests and in benches. Its output torques are [`Torque`]s — finite by
//! construction — and inside the configured limits; once it reports a [`Fault`] it keeps
//! returning zero torque.
//!
//! Heel strike is detected from the encoders: the swing foot reaches the ground
//! (`theta1 + theta2 - 2 phi >= 0`, the guard of docs/conventions.md) while the legs are crossed by more than
//! `strike_alpha_min` (which rejects the mid-stance scuff and encoder noise around it) and at
//! least `min_step_time` after the previous strike (debounce). The roles of the legs then swap
//! and the VIM is reset to the machine ([`ModelFollowing::on_heel_strike`]). After a stall of the
//! loop the VIM first catches up alone ([`ModelFollowing::catch_up`]; a strike the stall hid
//! finds it waiting on its own heel-strike surface).

use core::fmt;

use ecc_core::contact::{ankle_torque_bounds, SoleBound};
use ecc_core::control::{AnkleRule, Limits, Status};
use ecc_core::control::{Controller, EccZmp, FollowOutput, ModelFollowing, Pid, PidGains, VelocityFilter};
use ecc_core::error::ParamError;
use ecc_core::model::compass::CompassModel;
use ecc_core::nalgebra::Vector2;
use ecc_core::params::CompassParams;
use ecc_core::state::CompassState;

use crate::motor::{Fresh, JointReading, Torque};
use crate::robot::{compass_inputs, joint_torques, pose_from_joints, Leg, HIP, JOINTS, JOINT_NAMES};

/// Safety limits, checked every tick.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyLimits {
    /// Per-motor torque limit, N·m (hip, ankle A, ankle B). Commands are clamped to it.
    #[serde(deserialize_with = "crate::serde_exact::array")]
    pub torque_max: [f64; JOINTS],
    /// Per-joint position limit `|q| <=`, rad. Beyond it: fault.
    #[serde(deserialize_with = "crate::serde_exact::array")]
    pub joint_max: [f64; JOINTS],
    /// `|theta1|` beyond which the machine is falling, rad.
    pub fall_theta: f64,
    /// Inter-leg angle `|theta1 - theta2|` beyond which the machine is falling (splits), rad.
    pub fall_split: f64,
    /// How long a joint may go without a fresh reading, ms of loop time (the last good one is
    /// held meanwhile). A joint is silent while the requests the loop sends it each tick go
    /// unanswered, so the silence is counted in the loop's periods, one per tick
    /// ([`Walker::set_loop_timing`]; the measured period when the loop does not say): wake-up
    /// jitter cannot move the stop by a tick, and a loop that was itself late (a starved
    /// controller sends no requests) does not make a joint silent — [`Fault::Watchdog`] reports
    /// the real time too, and which of the two it was. The silence is judged to the nearest
    /// tick: the stop comes at the first tick more than half a period past `watchdog_ms` — at
    /// 1 ms and 25 ms, the 26th unanswered tick.
    pub watchdog_ms: f64,
    /// The key of the tick-counting watchdog of earlier versions. It is refused (by
    /// [`Walker::new`], naming `watchdog_ms`) rather than converted: a count of ticks meant a
    /// different time at another period, and a silent conversion would hide that.
    #[serde(rename = "watchdog_ticks", skip_serializing)]
    #[doc(hidden)]
    pub removed_watchdog_ticks: Option<u32>,
    /// Plausibility: the fastest a joint can turn, rad/s. A fresh reading further than
    /// `v_max · Δt + jump_tolerance` from the previous one is an encoder jump, not motion. `Δt`
    /// is the widest interval the two readings can span: from the previous reading's sample
    /// time to the tick that read this one. A reply describes the machine when its command
    /// reached the motor, which after a stall of the host's serial path can be well after the
    /// command left (its stamp), but never after the tick that read it.
    pub v_max: f64,
    /// Slack of the jump check, rad (quantisation, a late reply arriving out of order).
    pub jump_tolerance: f64,
    /// Plausibility: a joint whose reading stays within `stuck_tolerance` rad while the VIM —
    /// which the machine tracks — moves that joint by more than `stuck_travel` rad (the integral
    /// of `|q̇_ref|`) has a frozen encoder. The reference, not the commanded torque, is the
    /// yardstick: ECC's torques are small and a real joint near a velocity reversal legitimately
    /// rests, but then the reference rests too. The swing ankle is not checked (the reference does
    /// not model the swing foot); each ankle is checked while its leg stands.
    pub stuck_travel: f64,
    /// See `stuck_travel`, rad (a few encoder counts).
    pub stuck_tolerance: f64,
}

impl Default for SafetyLimits {
    fn default() -> Self {
        Self {
            torque_max: [4.0, 2.0, 2.0],
            joint_max: [1.2, 0.9, 0.9],
            fall_theta: 0.6,
            fall_split: 1.1,
            watchdog_ms: 25.0,
            removed_watchdog_ticks: None,
            v_max: 30.0,
            jump_tolerance: 0.05,
            stuck_travel: 0.1,
            stuck_tolerance: 2e-3,
        }
    }
}

/// A gain set for one PID, as configured (validated into [`PidGains`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct PidConfig {
    /// Proportional gain.
    pub kp: f64,
    /// Derivative gain.
    pub kd: f64,
    /// Integral gain.
    #[serde(default)]
    pub ki: f64,
    /// Bound on the integral term's contribution.
    #[serde(default = "default_i_max")]
    pub i_max: f64,
}

fn default_i_max() -> f64 {
    1.0
}

impl PidConfig {
    fn gains(&self, what: &'static str) -> Result<PidGains, WalkerConfigError> {
        PidGains::new(self.kp, self.kd, self.ki, self.i_max)
            .map_err(|e| WalkerConfigError::Param { what, source: e })
    }
}

/// Everything the walker needs: the VIM (nominal model, controller gains, start), the PIDs,
/// the velocity filter, heel-strike detection and safety. Defaults: the paper's experiment
/// (fig8 in docs/scenarios.md).
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct WalkerConfig {
    /// Nominal model parameters `M̂, Ĉ, ĝ` of the VIM: Table 1 with these overrides by name
    /// (`m_h`, `m`, `a`, `b`, `l`, `g`, `phi`).
    pub model: std::collections::BTreeMap<String, f64>,
    /// ECC-with-ZMP `lambda`, J/s.
    pub lambda: f64,
    /// Ankle torque `u⁺`, N·m.
    pub u_plus: f64,
    /// Ankle torque `u⁻`, N·m.
    pub u_minus: f64,
    /// Switching angle `psi`, rad.
    pub psi: f64,
    /// VIM initial angles `[theta1, theta2]`, rad.
    #[serde(deserialize_with = "crate::serde_exact::array")]
    pub theta0: [f64; 2],
    /// VIM initial velocities, rad/s.
    #[serde(deserialize_with = "crate::serde_exact::array")]
    pub dtheta0: [f64; 2],
    /// The leg standing at the start.
    pub stance0: LegName,
    /// Model-following PID on `theta1` (acceleration units: 1/s², 1/s, 1/s³).
    pub follow_theta1: PidConfig,
    /// Model-following PID on `theta2`.
    pub follow_theta2: PidConfig,
    /// Swing-ankle PID holding the swing foot parallel to the ground (N·m/rad, N·m·s/rad).
    pub swing_ankle: PidConfig,
    /// Cut-off of the velocity filter `omega/(s + omega)`, rad/s.
    pub filter_omega: f64,
    /// Smallest half inter-leg angle at which an encoder heel strike counts, rad.
    pub strike_alpha_min: f64,
    /// Shortest step, s (debounce of the heel-strike detector).
    pub min_step_time: f64,
    /// Safety limits.
    pub safety: SafetyLimits,
    /// The sole the stance ankle's torque must respect (always on: the foot stays flat only while
    /// the ZMP is on it).
    pub sole: SoleConfig,
}

/// The stance foot's sole as the walker bounds the ankle torque by it
/// ([`ecc_core::contact::ankle_torque_bounds`]): the commanded stance-ankle torque is clamped so
/// that the ZMP of the nominal model at the measured state stays `margin` inside the sole, with
/// only `normal_force_scale` of the modelled normal force counted (the machine may be lighter
/// than the model). docs/scenarios.md (fig8) argues the defaults.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SoleConfig {
    /// Sole behind the ankle, m.
    pub heel: f64,
    /// Sole ahead of the ankle, m.
    pub toe: f64,
    /// Distance kept from each edge, m.
    pub margin: f64,
    /// Fraction of the nominal normal force counted on, in (0, 1].
    pub normal_force_scale: f64,
}

impl Default for SoleConfig {
    fn default() -> Self {
        Self {
            heel: 0.03,
            toe: 0.06,
            margin: 0.005,
            normal_force_scale: 0.88,
        }
    }
}

impl SoleConfig {
    fn bound(&self) -> Result<SoleBound, ParamError> {
        SoleBound::new(self.heel, self.toe, self.margin, self.normal_force_scale)
    }
}

/// A leg, as written in configuration files (`"A"` or `"B"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
pub enum LegName {
    /// Leg A.
    A,
    /// Leg B.
    B,
}

impl From<LegName> for Leg {
    fn from(l: LegName) -> Self {
        match l {
            LegName::A => Leg::A,
            LegName::B => Leg::B,
        }
    }
}

impl WalkerConfig {
    /// The VIM's parameters: Table 1 with the overrides of [`Self::model`].
    ///
    /// # Errors
    /// An unknown parameter name, or a value out of its range.
    pub fn params(&self) -> Result<CompassParams, WalkerConfigError> {
        let mut p = CompassParams::table1();
        for (k, &v) in &self.model {
            if !p.set(k, v) {
                return Err(WalkerConfigError::UnknownParam(k.clone()));
            }
        }
        p.validate().map_err(|e| WalkerConfigError::Param {
            what: "model",
            source: e,
        })?;
        Ok(p)
    }
}

impl Default for WalkerConfig {
    fn default() -> Self {
        Self {
            model: Default::default(),
            lambda: 0.075,
            u_plus: 0.15,
            u_minus: -0.05,
            psi: 0.05,
            theta0: [-0.14, 0.14],
            dtheta0: [0.68, 0.62],
            stance0: LegName::A,
            // Soft on theta1: the stance ankle drives it, and the sole carries only -1.7 ... +0.8
            // N·m (docs/scenarios.md, fig8; the sweep in BENCHMARKS.md).
            follow_theta1: PidConfig {
                kp: 32.0,
                kd: 1.0,
                ki: 0.0,
                i_max: 1.0,
            },
            follow_theta2: PidConfig {
                kp: 100.0,
                kd: 10.0,
                ki: 0.0,
                i_max: 1.0,
            },
            swing_ankle: PidConfig {
                kp: 0.5,
                kd: 0.02,
                ki: 0.0,
                i_max: 0.1,
            },
            filter_omega: 70.0,
            strike_alpha_min: 0.05,
            min_step_time: 0.25,
            safety: SafetyLimits::default(),
            sole: SoleConfig::default(),
        }
    }
}

/// An invalid walker configuration.
#[derive(Debug, Clone, PartialEq)]
pub enum WalkerConfigError {
    /// A parameter failed validation.
    Param {
        /// Which part of the configuration.
        what: &'static str,
        /// The failure.
        source: ParamError,
    },
    /// `walker.model` names no parameter of the compass model.
    UnknownParam(String),
    /// A key of an earlier version, which is not converted.
    Renamed {
        /// The old key.
        old: &'static str,
        /// The key that replaced it.
        new: &'static str,
        /// What changed.
        hint: &'static str,
    },
}

impl fmt::Display for WalkerConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Param { what, source } => write!(f, "walker.{what}: {source}"),
            Self::UnknownParam(k) => {
                write!(
                    f,
                    "walker.model.{k}: unknown parameter (expected one of m_h, m, a, b, l, g, phi)"
                )
            }
            Self::Renamed { old, new, hint } => {
                write!(f, "walker.{old} is no longer accepted: use walker.{new} ({hint})")
            }
        }
    }
}

impl std::error::Error for WalkerConfigError {}

/// Why the walker stopped driving the motors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fault {
    /// A reading was NaN or infinite.
    NonFinite {
        /// Motor index.
        joint: usize,
    },
    /// A joint left its range.
    JointLimit {
        /// Motor index.
        joint: usize,
        /// Its position, rad.
        q: f64,
    },
    /// The machine is falling.
    Fall {
        /// Stance angle, rad.
        theta1: f64,
        /// Swing angle, rad.
        theta2: f64,
    },
    /// A joint went too long without a reading.
    Watchdog {
        /// Motor index.
        joint: usize,
        /// Ticks without a reading.
        ticks: u32,
        /// Time without a reading, ms (the loop's deadlines: its own lateness included).
        silent_ms: f64,
        /// The longest loop period meanwhile, ms: about the period when the loop was on time,
        /// far more when the loop itself was late too (a starved controller sends no requests,
        /// so its lateness is in `silent_ms` but not in `ticks`).
        longest_period_ms: f64,
    },
    /// A motor reported a fault.
    Motor {
        /// Motor index.
        joint: usize,
        /// The motor's code.
        code: u8,
    },
    /// A reading moved faster than the joint can (`SafetyLimits::v_max`).
    EncoderJump {
        /// Motor index.
        joint: usize,
        /// The change from the previous reading, rad.
        delta: f64,
    },
    /// A reading stayed frozen while the joint should have moved (`SafetyLimits::stuck_travel`).
    EncoderStuck {
        /// Motor index.
        joint: usize,
        /// How far the reference moved the joint meanwhile, rad.
        travel: f64,
    },
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::NonFinite { joint } => write!(f, "{} reading is not finite", JOINT_NAMES[joint]),
            Self::JointLimit { joint, q } => {
                write!(f, "{} at {q:.3} rad is beyond its limit", JOINT_NAMES[joint])
            }
            Self::Fall { theta1, theta2 } => {
                write!(f, "falling (theta1 = {theta1:.3} rad, theta2 = {theta2:.3} rad)")
            }
            Self::Watchdog {
                joint,
                ticks,
                silent_ms,
                longest_period_ms,
            } => {
                write!(
                    f,
                    "no reading from {} for {silent_ms:.1} ms ({ticks} ticks); ",
                    JOINT_NAMES[joint]
                )?;
                // Every tick sent the joint a request; a period far above the mean is the loop's
                // own lateness.
                let mean = silent_ms / f64::from(ticks.max(1));
                if longest_period_ms > 2.0 * mean {
                    write!(
                        f,
                        "the loop itself was late too (one period of {longest_period_ms:.1} ms; a \
                         starved controller sends no requests, so only the {ticks} periods it did \
                         send them count): the joint is silent"
                    )
                } else {
                    write!(
                        f,
                        "the loop was on time (longest period {longest_period_ms:.1} ms): the joint \
                         is silent"
                    )
                }
            }
            Self::Motor { joint, code } => write!(f, "{} reported fault code {code}", JOINT_NAMES[joint]),
            Self::EncoderJump { joint, delta } => {
                write!(f, "{} encoder jumped by {delta:.3} rad", JOINT_NAMES[joint])
            }
            Self::EncoderStuck { joint, travel } => write!(
                f,
                "{} encoder frozen while the reference moved it {travel:.3} rad",
                JOINT_NAMES[joint]
            ),
        }
    }
}

/// What one tick computed, for the log and the summary.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WalkerSample {
    /// Time since the start, s.
    pub t: f64,
    /// Measured state (compass coordinates: stance, swing).
    pub x: CompassState,
    /// The VIM's state (the reference).
    pub reference: CompassState,
    /// The swing foot's absolute angle, rad.
    pub swing_foot: f64,
    /// Compass inputs `u` (ankle, hip) of the model-following law, N·m.
    pub u: Vector2<f64>,
    /// The VIM controller's own inputs, N·m.
    pub u_vim: Vector2<f64>,
    /// Commanded motor torques (hip, ankle A, ankle B), N·m.
    pub tau: [f64; JOINTS],
    /// Controller status bits.
    pub status: u8,
    /// ECC-with-ZMP mode index of the VIM's controller.
    pub mode: u8,
    /// The standing leg.
    pub stance: Leg,
    /// Heel strikes so far.
    pub steps: u32,
    /// A heel strike was detected at this tick.
    pub heel_strike: bool,
    /// Any torque was clamped by the safety limits.
    pub clamped: bool,
}

/// The walker's output for one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickOutput {
    /// Torques to command (zero after a fault).
    pub torques: [Torque; JOINTS],
    /// The fault that occurred at this tick, if any (reported once).
    pub fault: Option<Fault>,
    /// What the tick computed.
    pub sample: WalkerSample,
}

/// The machine's controller (module docs).
#[derive(Debug, Clone)]
pub struct Walker {
    cfg: WalkerConfig,
    follow: ModelFollowing<EccZmp>,
    sole: SoleBound,
    stance: Leg,
    filters: [VelocityFilter; JOINTS],
    /// When each joint's last fresh reading was taken (walker clock), for the filter's period.
    t_sample: [f64; JOINTS],
    stale: [u32; JOINTS],
    /// Loop time since each joint's last fresh reading, s, and the longest period meanwhile.
    silent: [f64; JOINTS],
    longest_dt: [f64; JOINTS],
    /// The next tick's (period, distance from the previous tick on the deadline grid), s.
    loop_timing: Option<(f64, f64)>,
    /// Loop periods each joint has been silent for (one per tick), s.
    unanswered: [f64; JOINTS],
    /// The reading each joint's stuck check compares with (the last one that moved).
    anchor: [f64; JOINTS],
    /// How far the reference moved each joint since its anchor, rad.
    travel: [f64; JOINTS],
    ankle: Pid,
    q: [f64; JOINTS],
    dq: [f64; JOINTS],
    t: f64,
    t_last_strike: f64,
    steps: u32,
    /// Which joints have had a reading (the pose is unknown before all have).
    seen: [bool; JOINTS],
    fault: Option<Fault>,
    step_lengths: f64,
}

impl Walker {
    /// A walker from a validated configuration.
    ///
    /// # Errors
    /// [`WalkerConfigError`] naming the offending part.
    pub fn new(cfg: WalkerConfig) -> Result<Self, WalkerConfigError> {
        let p = |what| move |e| WalkerConfigError::Param { what, source: e };
        let params = cfg.params()?;
        let model = CompassModel::new(params).map_err(p("model"))?;
        let ctrl = EccZmp::new(cfg.lambda, cfg.u_plus, cfg.u_minus, cfg.psi, AnkleRule::Power)
            .map_err(p("ecc_zmp"))?;
        let gains = [
            cfg.follow_theta1.gains("follow_theta1")?,
            cfg.follow_theta2.gains("follow_theta2")?,
        ];
        let ankle = Pid::new(cfg.swing_ankle.gains("swing_ankle")?);
        let filter = VelocityFilter::new(cfg.filter_omega).map_err(p("filter_omega"))?;
        let s = &cfg.safety;
        // Checked one by one under the configuration's names: `Limits` would report the
        // stance-ankle and hip limits as its own u1_max and u2_max.
        const TORQUE_MAX: [&str; JOINTS] = ["torque_max[0]", "torque_max[1]", "torque_max[2]"];
        for (name, &t) in TORQUE_MAX.iter().zip(&s.torque_max) {
            ecc_core::error::check_positive(name, t, "N*m").map_err(p("safety"))?;
        }
        let limits = Limits::new(s.torque_max[1].min(s.torque_max[2]), s.torque_max[HIP], 1e-6)
            .map_err(p("safety"))?;
        for (i, &v) in s.joint_max.iter().enumerate() {
            ecc_core::error::check_positive(JOINT_NAMES[i], v, "rad").map_err(p("safety.joint_max"))?;
        }
        ecc_core::error::check_positive("fall_theta", s.fall_theta, "rad").map_err(p("safety"))?;
        ecc_core::error::check_positive("fall_split", s.fall_split, "rad").map_err(p("safety"))?;
        ecc_core::error::check_positive("v_max", s.v_max, "rad/s").map_err(p("safety"))?;
        ecc_core::error::check_non_negative("jump_tolerance", s.jump_tolerance, "rad")
            .map_err(p("safety"))?;
        ecc_core::error::check_positive("stuck_travel", s.stuck_travel, "rad").map_err(p("safety"))?;
        ecc_core::error::check_non_negative("stuck_tolerance", s.stuck_tolerance, "rad")
            .map_err(p("safety"))?;
        ecc_core::error::check_non_negative("strike_alpha_min", cfg.strike_alpha_min, "rad")
            .map_err(p("strike"))?;
        ecc_core::error::check_non_negative("min_step_time", cfg.min_step_time, "s").map_err(p("strike"))?;
        if s.removed_watchdog_ticks.is_some() {
            return Err(WalkerConfigError::Renamed {
                old: "safety.watchdog_ticks",
                new: "safety.watchdog_ms",
                hint:
                    "the watchdog is set in milliseconds now (25 ticks of the 1 ms loop = watchdog_ms = 25.0)",
            });
        }
        ecc_core::error::check_positive("watchdog_ms", s.watchdog_ms, "ms").map_err(p("safety"))?;
        let sole = cfg.sole.bound().map_err(p("sole"))?;
        let x0 = CompassState::new(cfg.theta0, cfg.dtheta0);
        let follow = ModelFollowing::new(model, ctrl, gains, 0.0, x0, limits).map_err(p("initial state"))?;
        Ok(Self {
            stance: cfg.stance0.into(),
            follow,
            sole,
            filters: [filter; JOINTS],
            t_sample: [0.0; JOINTS],
            stale: [0; JOINTS],
            silent: [0.0; JOINTS],
            longest_dt: [0.0; JOINTS],
            loop_timing: None,
            unanswered: [0.0; JOINTS],
            anchor: [0.0; JOINTS],
            travel: [0.0; JOINTS],
            ankle,
            q: [0.0; JOINTS],
            dq: [0.0; JOINTS],
            t: 0.0,
            t_last_strike: 0.0,
            steps: 0,
            seen: [false; JOINTS],
            fault: None,
            step_lengths: 0.0,
            cfg,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &WalkerConfig {
        &self.cfg
    }
    /// Heel strikes detected so far.
    pub fn steps(&self) -> u32 {
        self.steps
    }
    /// Distance walked, m: the sum of the step lengths `2 l sin(alpha)` at the detected strikes.
    pub fn distance(&self) -> f64 {
        self.step_lengths
    }
    /// The fault that stopped the walker, if any.
    pub fn fault(&self) -> Option<Fault> {
        self.fault
    }
    /// The nominal (VIM) model.
    pub fn model(&self) -> &CompassModel {
        self.follow.model()
    }
    /// The controller driving the VIM (ECC with ZMP manipulation), with its gains.
    pub fn controller(&self) -> &EccZmp {
        self.follow.controller()
    }
    /// The standing leg.
    pub fn stance(&self) -> Leg {
        self.stance
    }

    /// Tells the next [`Self::tick`] the loop's `period` and how far its deadline is from the
    /// previous tick's (`period` times one plus the deadlines skipped), s: the watchdog's clock
    /// ([`SafetyLimits::watchdog_ms`]). Without it the watchdog counts the measured period.
    pub fn set_loop_timing(&mut self, period: f64, deadline_dt: f64) {
        let ok = |x: f64| x.is_finite() && x > 0.0;
        self.loop_timing = (ok(period) && ok(deadline_dt)).then_some((period, deadline_dt));
    }

    /// One sample: the newest readings (with which are fresh), the period since the previous
    /// tick and the age of the fresh readings, s. See the module docs.
    ///
    /// `age` is how long ago the readings were taken. Over a request–reply bus (MIT motors
    /// answer each command) the replies read now describe the machine when the previous tick's
    /// commands arrived ([`crate::runner::reply_age`]), so `age` is about `dt` — after a late
    /// wake-up it is the whole stall, after a stall between the previous read and write it is
    /// short although `dt` is long. The walker extrapolates the positions over `age` with the
    /// filtered velocities, and feeds the filter the interval between the samples' own times, so
    /// a late tick does not look like a tracking error or a velocity spike. A wrong `age` is not
    /// harmless: the light swing foot follows its extrapolated angle (see `reply_age`).
    pub fn tick(&mut self, readings: &[JointReading; JOINTS], fresh: Fresh, dt: f64, age: f64) -> TickOutput {
        let dt = if dt.is_finite() && dt > 0.0 { dt } else { 1e-3 };
        let age = if age.is_finite() { age.clamp(0.0, dt) } else { 0.0 };
        self.t += dt;
        let timing = self.loop_timing.take().unwrap_or((dt, dt));
        let fault = self.check_readings(readings, fresh, self.t - age, timing);
        let phi = self.follow.model().params().phi;
        let pose = pose_from_joints(&self.predicted(), self.stance, phi);
        let mut x = CompassState {
            theta: pose.theta,
            dtheta: self.pose_rates(),
        };
        let mut heel_strike = false;
        // Until every joint has answered once the pose is unknown: zero torque, the VIM waits,
        // and only the checks of the readings themselves (watchdog, limits) run.
        if !self.seen.iter().all(|&s| s) {
            return match fault {
                Some(f) => self.stop(f, x, pose.swing_foot),
                None => self.stopped_output(x, pose.swing_foot, None),
            };
        }
        let fault = fault.or_else(|| {
            let s = &self.cfg.safety;
            let (t1, t2) = (x.theta[0], x.theta[1]);
            (t1.abs() > s.fall_theta || (t1 - t2).abs() > s.fall_split).then_some(Fault::Fall {
                theta1: t1,
                theta2: t2,
            })
        });
        if let Some(f) = fault {
            return self.stop(f, x, pose.swing_foot);
        }
        if self.fault.is_some() {
            return self.stopped_output(x, pose.swing_foot, None);
        }

        // After a stall (the period well over the loop's own: a late wake-up, or a late write
        // before it) the VIM first runs alone through all of it but the last period, so that
        // the law compares the machine with the reference of now, as at every other tick; a
        // heel strike the stall hid finds the VIM waiting on its own heel-strike surface
        // (ModelFollowing::catch_up). The model-following integrals see one period: the error
        // of a stall is no error of the tracking.
        let period = timing.0;
        let dt_law = if dt > 1.5 * period {
            self.follow
                .catch_up(dt - period, period, self.cfg.strike_alpha_min);
            period
        } else {
            dt
        };

        // Heel strike from the encoders (module docs).
        let guard = x.theta[0] + x.theta[1] - 2.0 * phi;
        if guard >= 0.0
            && 0.5 * (x.theta[0] - x.theta[1]) > self.cfg.strike_alpha_min
            && self.t - self.t_last_strike >= self.cfg.min_step_time
        {
            heel_strike = true;
            self.follow.on_heel_strike(&x.theta);
            self.steps += 1;
            self.step_lengths +=
                2.0 * self.follow.model().params().l * ecc_core::math::sin(0.5 * (x.theta[0] - x.theta[1]));
            self.t_last_strike = self.t;
            self.stance = self.stance.other();
            self.ankle.reset();
            // The filters still remember the swing; restart them at the post-impact velocities
            // the VIM was reset to (ModelFollowing::on_heel_strike).
            let post = self.follow.reference().dtheta;
            let rates = joint_rates(&post, self.stance);
            for (i, f) in self.filters.iter_mut().enumerate() {
                f.reset(self.q[i], rates[i]);
                self.dq[i] = rates[i];
            }
            let pose = pose_from_joints(&self.predicted(), self.stance, phi);
            x = CompassState {
                theta: pose.theta,
                dtheta: self.pose_rates(),
            };
        }

        let out: FollowOutput = self.follow.update(&x, dt_law);
        // The stuck check's yardstick: how far the reference moves each joint. The reference
        // knows the legs, not the swing foot, so it predicts the hip and the stance ankle only;
        // the swing ankle turns by whatever the foot does (it rests when the foot turns with its
        // leg), so its encoder is checked for being stuck while it stands.
        let rates = joint_rates(&out.reference.dtheta, self.stance);
        let swing_ankle = self.stance.other().ankle();
        for (i, (travel, r)) in self.travel.iter_mut().zip(rates).enumerate() {
            *travel = if i == swing_ankle {
                0.0
            } else {
                *travel + r.abs() * dt
            };
        }
        // Swing foot: torque on the foot is -tau (robot.rs), so tau = +PID(psi - phi) drives it
        // back to parallel with the ground.
        let pose = pose_from_joints(&self.predicted(), self.stance, phi);
        let swing_rate = x.dtheta[1] - self.dq[self.stance.other().ankle()];
        let tau_sw = self.ankle.update(pose.swing_foot - phi, swing_rate, dt);
        // The sole: the stance ankle may push only as hard as the ground can hold the foot flat
        // against (ZMP on the sole, with the margin), given everything else the motors do now.
        // The law's feedback loses what the clamp takes; docs/scenarios.md (fig8) says why that,
        // and not the hip, pays for it.
        let mut u = out.u;
        let mut status = out.status;
        let rest = compass_inputs(
            &joint_torques(&Vector2::new(0.0, u[1]), tau_sw, self.stance),
            self.stance,
        )
        .0;
        let [lo, hi] = ankle_torque_bounds(self.follow.model(), &x, &rest, &self.sole).unwrap_or([0.0, 0.0]);
        if !(lo..=hi).contains(&u[0]) {
            u[0] = u[0].clamp(lo, hi);
            status = status.union(Status::SOLE_LIMITED);
        }
        let raw = joint_torques(&u, tau_sw, self.stance);
        let mut torques = [Torque::ZERO; JOINTS];
        let mut tau = [0.0; JOINTS];
        let mut clamped = false;
        for i in 0..JOINTS {
            let lim = self.cfg.safety.torque_max[i];
            let t = Torque::saturating(raw[i], lim);
            clamped |= t.get() != raw[i];
            torques[i] = t;
            tau[i] = t.get();
        }
        TickOutput {
            torques,
            fault: None,
            sample: WalkerSample {
                t: self.t,
                x,
                reference: out.reference,
                swing_foot: pose.swing_foot,
                u,
                u_vim: out.vim_output.u,
                tau,
                status: status.bits(),
                mode: self.follow.controller().mode_index(),
                stance: self.stance,
                steps: self.steps,
                heel_strike,
                clamped,
            },
        }
    }

    /// Records the fault (the first one wins) and returns zero torque.
    fn stop(&mut self, f: Fault, x: CompassState, swing_foot: f64) -> TickOutput {
        let first = self.fault.is_none();
        if first {
            self.fault = Some(f);
        }
        self.stopped_output(x, swing_foot, first.then_some(f))
    }

    fn stopped_output(&self, x: CompassState, swing_foot: f64, fault: Option<Fault>) -> TickOutput {
        TickOutput {
            torques: [Torque::ZERO; JOINTS],
            fault,
            sample: WalkerSample {
                t: self.t,
                x,
                reference: *self.follow.reference(),
                swing_foot,
                u: Vector2::zeros(),
                u_vim: Vector2::zeros(),
                tau: [0.0; JOINTS],
                status: 0,
                mode: self.follow.controller().mode_index(),
                stance: self.stance,
                steps: self.steps,
                heel_strike: false,
                clamped: false,
            },
        }
    }

    /// Takes the fresh readings in, holds the stale ones, and runs the checks.
    fn check_readings(
        &mut self,
        r: &[JointReading; JOINTS],
        fresh: Fresh,
        t_sample: f64,
        (period, grid_dt): (f64, f64),
    ) -> Option<Fault> {
        let mut fault = None;
        #[allow(clippy::needless_range_loop)] // i indexes five per-joint arrays at once
        for i in 0..JOINTS {
            if fresh.contains(i) {
                self.stale[i] = 0;
                self.silent[i] = 0.0;
                self.unanswered[i] = 0.0;
                self.longest_dt[i] = 0.0;
                let q = r[i].position;
                if !q.is_finite() {
                    fault = fault.or(Some(Fault::NonFinite { joint: i }));
                    continue;
                }
                if let Some(code) = r[i].fault {
                    fault = fault.or(Some(Fault::Motor { joint: i, code }));
                }
                if q.abs() > self.cfg.safety.joint_max[i] {
                    fault = fault.or(Some(Fault::JointLimit { joint: i, q }));
                }
                // A joint's first reading has nothing to be compared with.
                let first = !self.seen[i];
                if first {
                    self.anchor[i] = q;
                } else {
                    fault = fault.or(self.plausibility(i, q));
                }
                self.seen[i] = true;
                self.q[i] = q;
                if first {
                    // The first reading primes the filter at the VIM's start velocity so the
                    // launch does not begin with a velocity transient.
                    self.filters[i].reset(q, self.initial_joint_rate(i));
                    self.dq[i] = self.initial_joint_rate(i);
                } else {
                    self.dq[i] = self.filters[i].update(q, t_sample - self.t_sample[i]);
                }
                self.t_sample[i] = t_sample;
            } else {
                self.stale[i] += 1;
                self.silent[i] += grid_dt;
                self.unanswered[i] += period;
                self.longest_dt[i] = self.longest_dt[i].max(grid_dt);
                // To the nearest tick (SafetyLimits::watchdog_ms).
                if self.unanswered[i] - 0.5 * period > self.cfg.safety.watchdog_ms * 1e-3 {
                    fault = fault.or(Some(Fault::Watchdog {
                        joint: i,
                        ticks: self.stale[i],
                        silent_ms: self.silent[i] * 1e3,
                        longest_period_ms: self.longest_dt[i] * 1e3,
                    }));
                }
            }
        }
        fault
    }

    /// The encoder plausibility checks of a fresh reading `q` of joint `i` (`SafetyLimits`),
    /// read at this tick (`self.t`).
    fn plausibility(&mut self, i: usize, q: f64) -> Option<Fault> {
        let s = &self.cfg.safety;
        let delta = q - self.q[i];
        // Up to the reading tick, not the reply's stamp (`SafetyLimits::v_max`): the main job
        // on a host whose serial path stalled for 13 ms once stopped here on a swing foot
        // turning at 15 rad/s, its reply 0.185 rad on from the last one and stamped 3 ms after
        // it, read 16 ms after it.
        let span = (self.t - self.t_sample[i]).max(0.0);
        if delta.abs() > s.v_max * span + s.jump_tolerance {
            return Some(Fault::EncoderJump { joint: i, delta });
        }
        if (q - self.anchor[i]).abs() > s.stuck_tolerance {
            self.anchor[i] = q;
            self.travel[i] = 0.0;
        } else if self.travel[i] > s.stuck_travel {
            return Some(Fault::EncoderStuck {
                joint: i,
                travel: self.travel[i],
            });
        }
        None
    }

    /// The joint positions now: the last readings carried forward over their age.
    fn predicted(&self) -> [f64; JOINTS] {
        let mut q = self.q;
        for (i, qi) in q.iter_mut().enumerate() {
            *qi += self.dq[i] * (self.t - self.t_sample[i]).max(0.0);
        }
        q
    }

    /// `[dtheta1, dtheta2]` from the filtered joint velocities (the derivative of
    /// [`pose_from_joints`]).
    fn pose_rates(&self) -> Vector2<f64> {
        let d1 = self.dq[self.stance.ankle()];
        let d2 = match self.stance {
            Leg::A => d1 + self.dq[HIP],
            Leg::B => d1 - self.dq[HIP],
        };
        Vector2::new(d1, d2)
    }

    /// Joint velocity of the VIM's initial motion, for priming the filters.
    fn initial_joint_rate(&self, i: usize) -> f64 {
        let d = Vector2::new(self.cfg.dtheta0[0], self.cfg.dtheta0[1]);
        joint_rates(&d, self.cfg.stance0.into())[i]
    }
}

/// Joint velocities for compass velocities `dtheta` with `stance` standing and both feet at
/// rest (`q_X = theta_X - psi_X` with `psi_X` constant: each ankle turns with its leg).
fn joint_rates(dtheta: &Vector2<f64>, stance: Leg) -> [f64; JOINTS] {
    let (da, db) = match stance {
        Leg::A => (dtheta[0], dtheta[1]),
        Leg::B => (dtheta[1], dtheta[0]),
    };
    let mut r = [0.0; JOINTS];
    r[HIP] = db - da;
    r[crate::robot::ANKLE_A] = da;
    r[crate::robot::ANKLE_B] = db;
    r
}
