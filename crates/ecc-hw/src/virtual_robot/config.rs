//! The virtual robot's settings: one struct, read from TOML, checked once before anything runs.
//!
//! Every field has a default, so an empty file (or [`VirtualRobotConfig::default`]) is the
//! paper's machine (Table 1) on level ground, started from the experiment's state, behind three
//! Mini Cheetah–style drivers with ids 1, 2, 3. Unknown keys are refused, so a typo cannot pass
//! silently. A complete file with the defaults:
//!
//! ```toml
//! slope = 0.0            # phi, rad (> 0 downhill)
//! h = 0.0005             # plant substep, s
//! mismatch = 0.0         # fraction p the plant's parameters are off Table 1
//! # mismatch_seed = 7    # set: random per-parameter mismatch instead of the fixed pattern
//! bus = "slcan"          # "slcan": MIT motors behind an SLCAN adapter; "dynamixel": X-series
//!                       # servos, set up in [dynamixel] (see super::dxl_device)
//! output_queue = 1024    # answers waiting for their due time, at most; when full the oldest
//!                       # is dropped and counted (see super::outbox)
//!
//! [feet]
//! mass = 0.0             # m_f at each ankle, kg (Table 1's masses already include the feet)
//! inertia = 0.0005       # I_f about the ankle, kg m^2
//! heel = 0.03            # ankle to heel, m
//! toe = 0.06             # ankle to toe, m
//! landing_tolerance = 0.05   # rad off flat at touch-down that counts as a bad landing
//! contact = "rolling"    # ZMP outside the sole: "rolling" lets the foot roll about the edge
//!                       # until it slaps back flat (or tips past tip_angle, a fall); "tip" ends
//!                       # the walk as a fall (foot tipped) at once; "count" keeps the foot flat
//!                       # and only counts (kinder than any foot)
//! tip_angle = 0.35       # "rolling": rotation off flat that counts as tipped over, rad, (0, 1.2]
//!
//! [initial]
//! theta = [-0.14, 0.14]  # [stance, swing], rad
//! dtheta = [0.68, 0.62]  # launch velocity, rad/s
//! stance = "A"
//!
//! [motors]
//! ids = [1, 2, 3]        # CAN ids of hip, ankle A, ankle B
//! reply_id = 0           # CAN id the drivers answer on (Katz's CAN_MASTER)
//! ranges = "mini_cheetah"
//! torque_limit = 4.0     # N m, saturates the MIT law
//! counts_per_rev = 16384 # output-side encoder resolution (0: exact)
//! velocity_noise = 0.0   # std dev of reported velocity, rad/s
//! seed = 0               # velocity-noise RNG
//! reply_latency_us = 100
//! reply_status = false   # true: 8-byte replies with temperature and error code
//! temperature = 30.0     # reported in 8-byte replies, deg C
//! direction = [1, 1, 1]  # motor sense relative to the joint convention (robot.rs)
//! offset = [0.0, 0.0, 0.0]   # raw encoder reading at joint zero, rad
//! timeout_ms = 0.0       # MIT only: no command for this long zeroes a motor's command, as the
//!                       # firmware's CAN_TIMEOUT (0: off); DYNAMIXEL servos use Bus Watchdog (98)
//!
//! [adapter]
//! tx_ack = true          # answer each t/T frame with z/Z (Lawicel)
//!
//! [falls]
//! hip_height_min = 0.5   # fraction of l
//! # friction = 0.8       # set: slipping is a fall
//! ```
//!
//! # Model mismatch
//!
//! The plant is built from Table 1 with each parameter off by the fraction `p = mismatch`. The
//! fixed pattern (no `mismatch_seed`) makes the machine heavier and shorter than the controller
//! believes: masses `m_h, m` times `1 + p`, lengths `a, b, l` times `1 - p` (so `a + b = l`
//! still holds). With `mismatch_seed = s`, each of `m_h, m, a, b` is instead multiplied by its
//! own `1 + p u`, `u` uniform in `[-1, 1)` from a Xoshiro256++ generator seeded with `s` (drawn in
//! that order), and `l = a + b`. See [`mismatched`].

use std::path::Path;

use ecc_core::params::{CompassParams, MAX_SLOPE};
use ecc_core::state::CompassState;
use ecc_sim::FallConfig;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Deserializer};

use crate::protocol::mit::MitRanges;
use crate::robot::{Leg, JOINTS};

use crate::protocol::dynamixel::{BAUD_RATES, MAX_ID};

pub use super::error::ConfigError;
use super::faults::FaultsConfig;
pub use super::plant::fold_feet;
use super::plant::{FootContact, FootParams, PlantConfig};

/// Everything that can be set on the virtual robot. See the [module docs](self) for the TOML
/// form and the defaults.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VirtualRobotConfig {
    /// Slope `phi`, rad (`> 0` downhill toward +x).
    pub slope: f64,
    /// Plant substep, s: the torques are held constant over each substep.
    pub h: f64,
    /// Model mismatch `p`: how far the plant's parameters are from Table 1 (a fraction).
    pub mismatch: f64,
    /// `None`: the fixed mismatch pattern; `Some(seed)`: a random factor per parameter.
    pub mismatch_seed: Option<u64>,
    /// The feet.
    pub feet: FeetConfig,
    /// Where the person launches the robot from.
    pub initial: InitialConfig,
    /// The three drivers.
    pub motors: MotorsConfig,
    /// The SLCAN adapter.
    pub adapter: AdapterConfig,
    /// What counts as a fall.
    pub falls: FallsConfig,
    /// Injected faults (off by default; see [`super::faults`]).
    pub faults: FaultsConfig,
    /// What the pty speaks: the SLCAN adapter with MIT motors, or a DYNAMIXEL bus.
    pub bus: VirtualBus,
    /// The servos of `bus = "dynamixel"` ([`super::dxl_device`]).
    pub dynamixel: DynamixelServosConfig,
    /// SCHED_FIFO priority of the robot's threads (plant, device, writer) when permitted, 1–99;
    /// 0 runs them on SCHED_OTHER. Hardware is never late, so the robot that stands in for it
    /// runs above the controller (default 90, the loop's default is 80).
    pub fifo_priority: i32,
    /// At most this many answers (SLCAN lines, status packets) wait for their due time; a host
    /// sending faster than the robot answers loses the oldest, counted ([`super::outbox`]).
    pub output_queue: usize,
}

/// The largest `output_queue`: a few MB of answers, far above any honest backlog.
pub const MAX_OUTPUT_QUEUE: usize = 65_536;

impl Default for VirtualRobotConfig {
    fn default() -> Self {
        Self {
            slope: 0.0,
            h: 5e-4,
            mismatch: 0.0,
            mismatch_seed: None,
            feet: FeetConfig::default(),
            initial: InitialConfig::default(),
            motors: MotorsConfig::default(),
            adapter: AdapterConfig::default(),
            falls: FallsConfig::default(),
            faults: FaultsConfig::default(),
            bus: VirtualBus::default(),
            dynamixel: DynamixelServosConfig::default(),
            fifo_priority: 90,
            output_queue: 1024,
        }
    }
}

/// The protocol on the virtual robot's pty.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
pub enum VirtualBus {
    /// An SLCAN adapter with three MIT-mode motors ([`super::device`]).
    #[default]
    #[serde(rename = "slcan")]
    Slcan,
    /// Three X-series servos on DYNAMIXEL Protocol 2.0 ([`super::dxl_device`]).
    #[serde(rename = "dynamixel")]
    Dynamixel,
}

/// The feet: point mass and inertia at each ankle, and the sole's extent for the ZMP check.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FeetConfig {
    /// Mass `m_f` of each foot, at its ankle, kg.
    pub mass: f64,
    /// Rotational inertia `I_f` of each foot about its ankle, kg·m².
    pub inertia: f64,
    /// Sole length behind the ankle, m.
    pub heel: f64,
    /// Sole length ahead of the ankle, m.
    pub toe: f64,
    /// A touch-down further than this from flat (rad) counts as a bad landing.
    pub landing_tolerance: f64,
    /// What the stance foot does when the ZMP would leave the sole: `"tip"` (the walk ends as a
    /// `foot tipped` fall), `"rolling"` (it rolls about the edge, [`FootContact::Rolling`]) or
    /// `"count"` (it stays flat and the substeps are counted, kinder than any real foot).
    pub contact: FootContact,
    /// With `"rolling"`, the rotation off flat (rad) at which the foot counts as tipped over.
    pub tip_angle: f64,
}

impl Default for FeetConfig {
    fn default() -> Self {
        Self {
            mass: 0.0,
            inertia: 5e-4,
            heel: 0.03,
            toe: 0.06,
            landing_tolerance: 0.05,
            contact: FootContact::Rolling,
            tip_angle: 0.35,
        }
    }
}

/// The pose the robot is held in, and the velocity it is launched with.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InitialConfig {
    /// `[theta1 (stance), theta2 (swing)]`, rad.
    #[serde(deserialize_with = "crate::serde_exact::array")]
    pub theta: [f64; 2],
    /// `[dtheta1, dtheta2]` at release, rad/s.
    #[serde(deserialize_with = "crate::serde_exact::array")]
    pub dtheta: [f64; 2],
    /// The stance leg, `"A"` or `"B"`.
    #[serde(deserialize_with = "de_leg")]
    pub stance: Leg,
}

impl Default for InitialConfig {
    /// The experiment's start (§5): `theta = [-0.14, 0.14]`, `dtheta = [0.68, 0.62]`, leg A.
    fn default() -> Self {
        Self {
            theta: [-0.14, 0.14],
            dtheta: [0.68, 0.62],
            stance: Leg::A,
        }
    }
}

fn de_leg<'de, D: Deserializer<'de>>(d: D) -> Result<Leg, D::Error> {
    let s = String::deserialize(d)?;
    match s.as_str() {
        "A" | "a" => Ok(Leg::A),
        "B" | "b" => Ok(Leg::B),
        other => Err(serde::de::Error::custom(format!(
            "stance must be \"A\" or \"B\", got {other:?}"
        ))),
    }
}

/// A named set of MIT field ranges ([`MitRanges`]'s presets).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
pub enum RangesPreset {
    /// [`MitRanges::MINI_CHEETAH`].
    #[default]
    #[serde(rename = "mini_cheetah")]
    MiniCheetah,
    /// [`MitRanges::AK10_9`].
    #[serde(rename = "ak10_9")]
    Ak10_9,
    /// [`MitRanges::AK60_6`].
    #[serde(rename = "ak60_6")]
    Ak60_6,
    /// [`MitRanges::AK70_10`].
    #[serde(rename = "ak70_10")]
    Ak70_10,
    /// [`MitRanges::AK80_6`].
    #[serde(rename = "ak80_6")]
    Ak80_6,
    /// [`MitRanges::AK80_9`].
    #[serde(rename = "ak80_9")]
    Ak80_9,
    /// [`MitRanges::AK80_64`].
    #[serde(rename = "ak80_64")]
    Ak80_64,
}

impl RangesPreset {
    /// The ranges.
    pub const fn ranges(self) -> MitRanges {
        match self {
            Self::MiniCheetah => MitRanges::MINI_CHEETAH,
            Self::Ak10_9 => MitRanges::AK10_9,
            Self::Ak60_6 => MitRanges::AK60_6,
            Self::Ak70_10 => MitRanges::AK70_10,
            Self::Ak80_6 => MitRanges::AK80_6,
            Self::Ak80_9 => MitRanges::AK80_9,
            Self::Ak80_64 => MitRanges::AK80_64,
        }
    }
}

/// The three MIT-mode drivers, indexed as [`crate::robot`]'s motors (hip, ankle A, ankle B).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotorsConfig {
    /// CAN ids (standard, and at most 255: the reply echoes the id in one byte).
    #[serde(deserialize_with = "crate::serde_exact::array")]
    pub ids: [u16; JOINTS],
    /// CAN id the replies are sent with (Katz's firmware: `CAN_MASTER` = 0).
    pub reply_id: u16,
    /// Field ranges of commands and replies.
    pub ranges: RangesPreset,
    /// Torque saturation of the MIT law, N·m.
    pub torque_limit: f64,
    /// Encoder counts per output revolution; 0 reports exact positions.
    pub counts_per_rev: u32,
    /// Standard deviation of the Gaussian noise on reported velocities, rad/s.
    pub velocity_noise: f64,
    /// Seed of the velocity-noise generator.
    pub seed: u64,
    /// Delay from a command's arrival to its reply, µs.
    pub reply_latency_us: u64,
    /// 8-byte replies (CubeMars, with temperature and error code) instead of 6-byte (Katz).
    pub reply_status: bool,
    /// Temperature in 8-byte replies, °C.
    pub temperature: f64,
    /// Each motor's sense relative to its joint (`1` or `-1`).
    #[serde(deserialize_with = "crate::serde_exact::array")]
    pub direction: [i8; JOINTS],
    /// Each motor's raw encoder reading at joint zero, rad (before any set-zero).
    #[serde(deserialize_with = "crate::serde_exact::array")]
    pub offset: [f64; JOINTS],
    /// A motor whose last command is older than this (ms) drops it, as Katz's `CAN_TIMEOUT`;
    /// 0 disables the timeout.
    pub timeout_ms: f64,
}

impl Default for MotorsConfig {
    fn default() -> Self {
        Self {
            ids: [1, 2, 3],
            reply_id: 0,
            ranges: RangesPreset::MiniCheetah,
            torque_limit: 4.0,
            counts_per_rev: 16384,
            velocity_noise: 0.0,
            seed: 0,
            reply_latency_us: 100,
            reply_status: false,
            temperature: 30.0,
            direction: [1; JOINTS],
            offset: [0.0; JOINTS],
            timeout_ms: 0.0,
        }
    }
}

/// The SLCAN adapter.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdapterConfig {
    /// Acknowledge each transmitted `t`/`T` frame with `z`/`Z` CR, as Lawicel adapters do.
    pub tx_ack: bool,
}

impl Default for AdapterConfig {
    fn default() -> Self {
        Self { tx_ack: true }
    }
}

/// Which falls end the walk (passed to ecc-sim's [`FallConfig`]).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FallsConfig {
    /// A fall when the hip is lower than this fraction of `l` above the ground.
    pub hip_height_min: f64,
    /// `Some(mu)`: a fall when the stance foot would slip (`|R_t| > mu R_n`).
    pub friction: Option<f64>,
}

impl Default for FallsConfig {
    fn default() -> Self {
        let f = FallConfig::default();
        Self {
            hip_height_min: f.hip_height_min,
            friction: f.friction,
        }
    }
}

/// The `[dynamixel]` section: the servos of `bus = "dynamixel"`.
///
/// ```toml
/// [dynamixel]
/// ids = [1, 2, 3]            # hip, ankle A, ankle B
/// model_number = 1020        # XM430-W350
/// firmware = 48
/// baud = 4000000             # wire time of the answers
/// return_delay_us = 500      # factory Return Delay Time (250 x 2 us); the driver may change it
/// current_unit_ma = 2.69
/// torque_constant = 1.78     # N m / A
/// current_limit = 1193       # raw units
/// input_voltage = 12.0       # V
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DynamixelServosConfig {
    /// Ids of hip, ankle A, ankle B (0..=252, distinct).
    #[serde(deserialize_with = "crate::serde_exact::array")]
    pub ids: [u8; JOINTS],
    /// Model Number(0).
    pub model_number: u16,
    /// Firmware Version(6).
    pub firmware: u8,
    /// Bus baud rate, bit/s: sets the wire time of every packet.
    pub baud: u32,
    /// Return Delay Time at power-up, µs (0..=508).
    pub return_delay_us: u16,
    /// One unit of Goal/Present Current, mA.
    pub current_unit_ma: f64,
    /// Output torque per ampere, N·m/A.
    pub torque_constant: f64,
    /// Current Limit(38), raw units.
    pub current_limit: u16,
    /// Present Input Voltage, V.
    pub input_voltage: f64,
}

impl Default for DynamixelServosConfig {
    fn default() -> Self {
        Self {
            ids: [1, 2, 3],
            model_number: 1020,
            firmware: 48,
            baud: 4_000_000,
            return_delay_us: 500,
            current_unit_ma: 2.69,
            torque_constant: 4.1 / 2.3,
            current_limit: 1193,
            input_voltage: 12.0,
        }
    }
}

fn invalid(field: &str, message: String) -> ConfigError {
    ConfigError::invalid(format!("dynamixel.{field}"), message)
}

impl DynamixelServosConfig {
    /// Checks every field; the error names it (`dynamixel.ids`, …).
    ///
    /// # Errors
    /// [`ConfigError::Invalid`].
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (i, &id) in self.ids.iter().enumerate() {
            if id > MAX_ID {
                return Err(invalid("ids", format!("id {id} is not a device id (0..=252)")));
            }
            if self.ids[..i].contains(&id) {
                return Err(invalid("ids", format!("id {id} is used twice")));
            }
        }
        if !BAUD_RATES.contains(&self.baud) {
            return Err(invalid(
                "baud",
                format!(
                    "{} is not a DYNAMIXEL baud rate ({})",
                    self.baud,
                    BAUD_RATES.map(|b| b.to_string()).join(", ")
                ),
            ));
        }
        if self.return_delay_us > 508 {
            return Err(invalid(
                "return_delay_us",
                format!("{} must be at most 508", self.return_delay_us),
            ));
        }
        for (field, v) in [
            ("current_unit_ma", self.current_unit_ma),
            ("torque_constant", self.torque_constant),
            ("input_voltage", self.input_voltage),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(field, format!("{v} must be positive")));
            }
        }
        if self.current_limit == 0 || self.current_limit > i16::MAX as u16 {
            return Err(invalid(
                "current_limit",
                format!("{} must lie in [1, 32767]", self.current_limit),
            ));
        }
        Ok(())
    }
}

/// `lo <= value <= hi` and finite, or an error naming `field`.
fn check(field: &str, value: f64, lo: f64, hi: f64, unit: &str) -> Result<(), ConfigError> {
    if !value.is_finite() {
        return Err(ConfigError::invalid(
            field,
            format!("{value} is not a finite number"),
        ));
    }
    if !(lo..=hi).contains(&value) {
        let u = if unit.is_empty() { "" } else { " " };
        return Err(ConfigError::invalid(
            field,
            format!("{value}{u}{unit} must lie in [{lo}, {hi}]"),
        ));
    }
    Ok(())
}

impl VirtualRobotConfig {
    /// Parses and validates a TOML document.
    ///
    /// # Errors
    /// [`ConfigError::Parse`] for TOML errors and unknown keys, then as [`Self::validate`].
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let cfg: Self = toml::from_str(text)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Reads, parses and validates a TOML file.
    ///
    /// # Errors
    /// [`ConfigError::Io`], then as [`Self::from_toml_str`].
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text)
    }

    /// Checks every field; the error names the first offending one by its dotted key.
    ///
    /// # Errors
    /// [`ConfigError::Invalid`].
    pub fn validate(&self) -> Result<(), ConfigError> {
        check("slope", self.slope, -MAX_SLOPE, MAX_SLOPE, "rad")?;
        check("h", self.h, 1e-5, 0.01, "s")?;
        self.faults.validate()?;
        self.dynamixel.validate()?;
        check("mismatch", self.mismatch, 0.0, 0.5, "")?;
        check("fifo_priority", f64::from(self.fifo_priority), 0.0, 99.0, "")?;
        if self.bus == VirtualBus::Dynamixel {
            use crate::driver::dynamixel::hardware_error;
            if self.motors.timeout_ms != 0.0 {
                return Err(ConfigError::invalid(
                    "motors.timeout_ms",
                    "is the MIT firmware's CAN timeout; a DYNAMIXEL servo's command timeout is its \
                     Bus Watchdog (98), which the host sets (ecc-controller's bus.motor_timeout_ms)"
                        .to_string(),
                ));
            }
            let code = self.faults.error.as_ref().map_or(1, |e| e.code.unwrap_or(1));
            if code & !hardware_error::ALL != 0 {
                return Err(ConfigError::invalid(
                    "faults.error.code",
                    format!(
                        "0x{code:02X} is no Hardware Error Status of an X-series servo (bits 0x01 input \
                         voltage, 0x04 overheating, 0x08 motor encoder, 0x10 electrical shock, 0x20 overload)"
                    ),
                ));
            }
        }
        if !(1..=MAX_OUTPUT_QUEUE).contains(&self.output_queue) {
            return Err(ConfigError::invalid(
                "output_queue",
                format!(
                    "{} answers must lie in [1, {MAX_OUTPUT_QUEUE}]",
                    self.output_queue
                ),
            ));
        }

        let f = &self.feet;
        check("feet.mass", f.mass, 0.0, 10.0, "kg")?;
        check("feet.inertia", f.inertia, 1e-7, 1.0, "kg m^2")?;
        check("feet.heel", f.heel, 0.0, 0.5, "m")?;
        check("feet.toe", f.toe, 0.0, 0.5, "m")?;
        if f.heel + f.toe <= 0.0 {
            return Err(ConfigError::invalid("feet.toe", "heel + toe must be positive"));
        }
        check("feet.landing_tolerance", f.landing_tolerance, 0.0, 1.0, "rad")?;
        check("feet.tip_angle", f.tip_angle, 0.0, 1.2, "rad")?;
        if f.tip_angle <= 0.0 {
            return Err(ConfigError::invalid("feet.tip_angle", "must be positive"));
        }

        for (i, name) in ["initial.theta", "initial.dtheta"].iter().enumerate() {
            let (v, lim) = if i == 0 {
                (self.initial.theta, 1.2)
            } else {
                (self.initial.dtheta, 20.0)
            };
            for x in v {
                check(name, x, -lim, lim, if i == 0 { "rad" } else { "rad/s" })?;
            }
        }

        let m = &self.motors;
        for (i, &id) in m.ids.iter().enumerate() {
            if id > 0xFF {
                return Err(ConfigError::invalid(
                    "motors.ids",
                    format!("id {id:#x} must fit the reply's id byte (at most 0xFF)"),
                ));
            }
            if id == m.reply_id {
                return Err(ConfigError::invalid(
                    "motors.ids",
                    format!("id {id} is also motors.reply_id"),
                ));
            }
            if m.ids[..i].contains(&id) {
                return Err(ConfigError::invalid(
                    "motors.ids",
                    format!("id {id} is used twice"),
                ));
            }
        }
        if m.reply_id > 0x7FF {
            return Err(ConfigError::invalid(
                "motors.reply_id",
                format!("{:#x} is not a standard CAN id (at most 0x7FF)", m.reply_id),
            ));
        }
        check("motors.torque_limit", m.torque_limit, 1e-6, 1e4, "N m")?;
        check("motors.velocity_noise", m.velocity_noise, 0.0, 100.0, "rad/s")?;
        if m.reply_latency_us > 1_000_000 {
            return Err(ConfigError::invalid(
                "motors.reply_latency_us",
                format!("{} must be at most 1000000 us", m.reply_latency_us),
            ));
        }
        check("motors.temperature", m.temperature, -128.0, 127.0, "degC")?;
        if let Some(d) = m.direction.iter().find(|d| !matches!(d, 1 | -1)) {
            return Err(ConfigError::invalid(
                "motors.direction",
                format!("{d} must be 1 or -1"),
            ));
        }
        let p_max = m.ranges.ranges().position.max();
        for o in m.offset {
            check("motors.offset", o, -p_max, p_max, "rad")?;
        }
        check("motors.timeout_ms", m.timeout_ms, 0.0, 1e6, "ms")?;

        check("falls.hip_height_min", self.falls.hip_height_min, 0.0, 1.0, "")?;
        if let Some(mu) = self.falls.friction {
            check("falls.friction", mu, 1e-9, 1e3, "")?;
        }

        // The derived plant must itself be a valid compass machine.
        self.plant_params().validate().map_err(ConfigError::plant)?;
        Ok(())
    }

    /// The machine after model mismatch, before the feet are folded in, with the slope.
    pub fn machine_params(&self) -> CompassParams {
        mismatched(CompassParams::table1(), self.mismatch, self.mismatch_seed).with_slope(self.slope)
    }

    /// The compass parameters the plant integrates: [`Self::machine_params`] with the feet's
    /// point masses folded into the legs ([`fold_feet`]).
    pub fn plant_params(&self) -> CompassParams {
        fold_feet(self.machine_params(), self.feet.mass)
    }

    /// The plant's settings.
    pub fn plant_config(&self) -> PlantConfig {
        PlantConfig {
            machine: self.machine_params(),
            feet: FootParams {
                mass: self.feet.mass,
                inertia: self.feet.inertia,
                heel: self.feet.heel,
                toe: self.feet.toe,
                landing_tolerance: self.feet.landing_tolerance,
                contact: self.feet.contact,
                tip_angle: self.feet.tip_angle,
            },
            h: self.h,
            falls: FallConfig {
                hip_height_min: self.falls.hip_height_min,
                friction: self.falls.friction,
                ..FallConfig::default()
            },
            x0: CompassState::new(self.initial.theta, self.initial.dtheta),
            stance: self.initial.stance,
        }
    }
}

/// `base` with model mismatch `p` (module docs): the fixed pattern when `seed` is `None`
/// (`m_h, m` × `(1 + p)`, `a, b, l` × `(1 - p)`), else an independent factor `1 + p u`,
/// `u ∈ [-1, 1)`, for each of `m_h, m, a, b` in that order, and `l = a + b`. `g` and `phi` are
/// untouched. `p = 0` returns `base` unchanged.
pub fn mismatched(base: CompassParams, p: f64, seed: Option<u64>) -> CompassParams {
    let mut out = base;
    match seed {
        None => {
            out.m_h *= 1.0 + p;
            out.m *= 1.0 + p;
            out.a *= 1.0 - p;
            out.b *= 1.0 - p;
            out.l *= 1.0 - p;
        }
        Some(seed) => {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
            let mut factor = || 1.0 + p * (2.0 * rng.random::<f64>() - 1.0);
            out.m_h *= factor();
            out.m *= factor();
            out.a *= factor();
            out.b *= factor();
            out.l = out.a + out.b;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_file_is_the_default_and_valid() {
        let cfg = VirtualRobotConfig::from_toml_str("").unwrap();
        assert_eq!(cfg, VirtualRobotConfig::default());
        assert_eq!(cfg.plant_params(), CompassParams::table1());
    }

    #[test]
    fn module_doc_example_parses_to_the_defaults() {
        let doc = include_str!("config.rs");
        let start = doc.find("//! ```toml").unwrap();
        let end = start + doc[start..].find("//! ```\n//!").unwrap();
        let toml: String = doc[start..end]
            .lines()
            .skip(1)
            .map(|l| l.trim_start_matches("//!").trim_start_matches(' '))
            .collect::<Vec<_>>()
            .join("\n");
        assert_eq!(
            VirtualRobotConfig::from_toml_str(&toml).unwrap(),
            VirtualRobotConfig::default()
        );
    }

    #[test]
    fn rolling_feet_are_configured() {
        let c = VirtualRobotConfig::from_toml_str("[feet]\ncontact = \"rolling\"\ntip_angle = 0.5").unwrap();
        let feet = c.plant_config().feet;
        assert_eq!((feet.contact, feet.tip_angle), (FootContact::Rolling, 0.5));
        // Rolling is the default; the other two are explicit choices.
        assert_eq!(VirtualRobotConfig::default().feet.contact, FootContact::Rolling);
        for (name, contact) in [("tip", FootContact::Tip), ("count", FootContact::Count)] {
            let c = VirtualRobotConfig::from_toml_str(&format!("[feet]\ncontact = \"{name}\"")).unwrap();
            assert_eq!(c.plant_config().feet.contact, contact);
        }
        assert!(VirtualRobotConfig::from_toml_str("[feet]\ncontact = \"glue\"").is_err());
    }

    #[test]
    fn errors_name_the_field() {
        let cases = [
            ("h = 0.5", "h"),
            ("mismatch = -0.1", "mismatch"),
            ("[feet]\ninertia = 0.0", "feet.inertia"),
            ("[feet]\ntip_angle = 0.0", "feet.tip_angle"),
            ("[feet]\ntip_angle = 1.3", "feet.tip_angle"),
            ("[feet]\nheel = 0.0\ntoe = 0.0", "feet.toe"),
            ("[initial]\ntheta = [2.0, 0.1]", "initial.theta"),
            ("[motors]\nids = [1, 1, 3]", "motors.ids"),
            ("[motors]\nids = [0, 2, 3]", "motors.ids"),
            ("[motors]\nids = [1, 2, 300]", "motors.ids"),
            ("[motors]\ndirection = [1, 0, 1]", "motors.direction"),
            ("[motors]\ntorque_limit = 0.0", "motors.torque_limit"),
            ("[motors]\nreply_latency_us = 2000000", "motors.reply_latency_us"),
            ("[falls]\nfriction = -1.0", "falls.friction"),
            ("slope = 0.5", "slope"),
            ("fifo_priority = 100", "fifo_priority"),
            // Bit 1 of Hardware Error Status is unused on the X series.
            (
                "bus = \"dynamixel\"\n[faults.error]\ncode = 2",
                "faults.error.code",
            ),
            ("output_queue = 0", "output_queue"),
            ("output_queue = 1000000", "output_queue"),
        ];
        for (text, field) in cases {
            let e = VirtualRobotConfig::from_toml_str(text).unwrap_err();
            assert_eq!(e.field(), Some(field), "{text}: {e}");
            assert!(e.to_string().contains(field));
        }
        let e = VirtualRobotConfig::from_toml_str("[motors]\nidz = [1, 2, 3]").unwrap_err();
        assert!(
            matches!(&e, ConfigError::Parse(m) if m.to_string().contains("idz")),
            "{e}"
        );
        let e = VirtualRobotConfig::from_toml_str("[initial]\nstance = \"C\"").unwrap_err();
        assert!(matches!(e, ConfigError::Parse(_)));
        let e = VirtualRobotConfig::from_file(Path::new("/nonexistent/vr.toml")).unwrap_err();
        assert!(matches!(e, ConfigError::Io { .. }));
    }

    #[test]
    fn mismatch_follows_the_documented_pattern() {
        let t1 = CompassParams::table1();
        let p = mismatched(t1, 0.1, None);
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(close(p.m_h, 3.3) && close(p.m, 0.44));
        assert!(close(p.a, 0.1935) && close(p.b, 0.4185) && close(p.l, 0.612));
        assert!(p.validate().is_ok());
        assert_eq!(mismatched(t1, 0.0, None), t1);

        // Seeded: reproducible, every factor within [1 - p, 1 + p], l = a + b.
        let r = mismatched(t1, 0.1, Some(7));
        assert_eq!(r, mismatched(t1, 0.1, Some(7)));
        assert_ne!(r, mismatched(t1, 0.1, Some(8)));
        for (x, x0) in [(r.m_h, t1.m_h), (r.m, t1.m), (r.a, t1.a), (r.b, t1.b)] {
            assert!((x / x0 - 1.0).abs() <= 0.1 + 1e-15 && x != x0);
        }
        assert!(close(r.l, r.a + r.b) && r.validate().is_ok());

        let cfg = VirtualRobotConfig::from_toml_str("mismatch = 0.1\nslope = 0.02").unwrap();
        assert_eq!(cfg.plant_params(), mismatched(t1, 0.1, None).with_slope(0.02));
    }

    #[test]
    fn feet_fold_preserves_mass_and_com() {
        let t1 = CompassParams::table1();
        let p = fold_feet(t1, 0.1);
        assert!((p.m - 0.5).abs() < 1e-15);
        // Leg CoM above the foot: (m a + m_f 0) / (m + m_f).
        assert!((p.m * p.a - t1.m * t1.a).abs() < 1e-15);
        assert!((p.a + p.b - p.l).abs() < 1e-15 && p.l == t1.l);
        assert_eq!(fold_feet(t1, 0.0), t1);
    }
}
