//! `ecc-controller`: the paper's experiment as a program (the project's main job).
//!
//! With no arguments it walks the in-process virtual robot (10 % model mismatch) for 20 s, prints
//! a summary and writes `ecc-controller.mcap` in the current directory. With hardware:
//! `--port /dev/ttyACM0` (an SLCAN adapter), `--bus dynamixel --port /dev/ttyUSB0 --baud 4000000`
//! (X-series servos in current mode) or `--can can0` (SocketCAN, feature `socketcan`), motor ids
//! and ranges from `--config file.toml`.
//!
//! Configuration (TOML; every key optional, unknown keys are errors):
//!
//! ```toml
//! duration = 20.0              # s
//! log = "walk.mcap"            # default: ecc-controller.mcap in the current directory
//!
//! [bus]
//! kind = "slcan"               # "virtual" (default), "slcan", "socketcan" or "dynamixel"
//! port = "/dev/ttyACM0"        # slcan
//! serial_baud = 115200         # slcan (USB CDC adapters ignore it)
//! bitrate = 1000000            # CAN bit rate, bit/s
//! interface = "can0"           # socketcan
//! host_id = 0                  # the CAN id the motors reply on
//! baud = 4000000               # dynamixel bus baud
//! return_delay_us = 0          # dynamixel Return Delay Time written at enable
//!
//! [[motors]]                   # one per joint: hip, ankle_a, ankle_b (robot.rs conventions)
//! joint = "hip"
//! id = 1
//! preset = "ak80_6"            # mini_cheetah (default), ak10_9, ak60_6, ak70_10, ak80_6, ak80_9, ak80_64
//! direction = -1               # motor sense relative to the joint
//! offset = 0.0                 # joint angle at the motor's zero, rad
//! # p_max, v_max, t_max, kp_max, kd_max override the preset's ranges (MIT motors);
//! # model = "xm430_w350" | "xm430_w210" and torque_constant (N·m/A) for DYNAMIXEL servos
//!
//! [walker]                     # gains, VIM, heel-strike detection (walker::WalkerConfig)
//! lambda = 0.075
//! [walker.safety]
//! torque_max = [4.0, 2.0, 2.0]
//!
//! [realtime]
//! fifo_priority = 80           # SCHED_FIFO when permitted
//! mlockall = true
//! cpu = 1
//!
//! [virtual_robot]              # only for kind = "virtual" (virtual_robot::VirtualRobotConfig)
//! mismatch = 0.10              # default here 0.10 (the robot's own default is 0)
//! bus = "slcan"                # or "dynamixel": the same plant behind three X-series servos
//! [virtual_robot.faults]       # seeded fault injection (virtual_robot::faults)
//! ```
//!
//! Exit status: 0 after a normal stop (duration, Ctrl-C), 1 after a safety or bus stop, 2 for a
//! bad configuration or a device that cannot be opened — in which case no motor was enabled.

use std::collections::BTreeSet;
use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Duration;

use clap::Parser;
use ecc_core::model::compass::CompassModel;
use ecc_sim::log::LogMeta;

use crate::driver::dynamixel::{DxlServoConfig, DynamixelActuators, DynamixelConfig, XSeriesUnits};
use crate::driver::mit::{Direction, MitActuators, MitConfig, MitMotorConfig};
use crate::hwlog::{report_json, LogStats, LogThread};
use crate::motor::Actuators;
use crate::protocol::mit::{Bounds, MitRanges};
use crate::protocol::slcan::Bitrate;
use crate::robot::{JOINTS, JOINT_NAMES};
use crate::rt::RtOptions;
use crate::runner::{run_with_link, LoopOptions, LoopReport};
use crate::transport::slcan::SlcanBus;
use crate::virtual_robot::{Truth, VirtualBus, VirtualRobot, VirtualRobotConfig};
use crate::walker::{Walker, WalkerConfig};

/// Command line of `ecc-controller`.
#[derive(Debug, Parser)]
#[command(
    name = "ecc-controller",
    version,
    about = "The 1 ms ECC walking controller (Asano et al. 2007, §5): VIM model following of ECC with ZMP \
             manipulation. Without arguments it walks a virtual robot."
)]
pub struct Cli {
    /// Configuration file (TOML; see the module docs / README).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// SLCAN adapter's serial port (hardware), e.g. /dev/ttyACM0.
    #[arg(long, value_name = "PATH", conflicts_with = "can")]
    pub port: Option<String>,
    /// SocketCAN interface (hardware), e.g. can0.
    #[arg(long, value_name = "IFACE")]
    pub can: Option<String>,
    /// The bus behind `--port`: an SLCAN adapter (default) or DYNAMIXEL servos.
    #[arg(long, value_enum, value_name = "KIND")]
    pub bus: Option<BusKind>,
    /// DYNAMIXEL baud rate.
    #[arg(long, value_name = "BAUD")]
    pub baud: Option<u32>,
    /// How long to walk, s.
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// MCAP log path (default ecc-controller.mcap in the current directory).
    #[arg(long, value_name = "FILE", conflicts_with = "no_log")]
    pub log: Option<PathBuf>,
    /// Write no log.
    #[arg(long)]
    pub no_log: bool,
    /// Virtual robot: model mismatch as a fraction (0.1 = masses +10 %, lengths -10 %).
    #[arg(long, value_name = "P")]
    pub mismatch: Option<f64>,
    /// Request SCHED_FIFO at this priority (1-99).
    #[arg(long, value_name = "N")]
    pub rt_priority: Option<i32>,
    /// Pin the loop to this CPU.
    #[arg(long, value_name = "N")]
    pub cpu: Option<usize>,
    /// Lock memory (mlockall).
    #[arg(long)]
    pub mlockall: bool,
    /// Print the summary as JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// The bus to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum BusKind {
    /// The in-process virtual robot on a pseudo-terminal (SLCAN + MIT motors).
    #[default]
    Virtual,
    /// An SLCAN adapter on a serial port.
    Slcan,
    /// A SocketCAN interface.
    Socketcan,
    /// ROBOTIS X-series servos on DYNAMIXEL Protocol 2.0 (U2D2, OpenRB) in current mode.
    Dynamixel,
}

/// `[bus]`.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BusConfig {
    /// Which bus.
    pub kind: BusKind,
    /// Serial port (slcan).
    pub port: Option<String>,
    /// Serial baud (slcan).
    pub serial_baud: u32,
    /// CAN bit rate, bit/s.
    pub bitrate: u32,
    /// SocketCAN interface.
    pub interface: Option<String>,
    /// The CAN id the motors reply on.
    pub host_id: u8,
    /// How long setup commands wait for replies, ms.
    pub reply_timeout_ms: u64,
    /// DYNAMIXEL bus baud (the servos' Baud Rate item must match).
    pub baud: u32,
    /// DYNAMIXEL Return Delay Time written at enable, µs (0..=508).
    pub return_delay_us: u16,
}

impl Default for BusConfig {
    fn default() -> Self {
        Self {
            kind: BusKind::Virtual,
            port: None,
            serial_baud: 115_200,
            bitrate: 1_000_000,
            interface: None,
            host_id: 0,
            reply_timeout_ms: 100,
            baud: 4_000_000,
            return_delay_us: 0,
        }
    }
}

/// One `[[motors]]` entry.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorEntry {
    /// `hip`, `ankle_a` or `ankle_b`.
    pub joint: String,
    /// CAN id.
    pub id: u8,
    /// Range preset.
    #[serde(default)]
    pub preset: Option<String>,
    /// Position range override, ±rad.
    pub p_max: Option<f64>,
    /// Velocity range override, ±rad/s.
    pub v_max: Option<f64>,
    /// Torque range override, ±N·m.
    pub t_max: Option<f64>,
    /// Kp range override, 0..N·m/rad.
    pub kp_max: Option<f64>,
    /// Kd range override, 0..N·m·s/rad.
    pub kd_max: Option<f64>,
    /// +1 or -1.
    #[serde(default = "one")]
    pub direction: i8,
    /// Joint angle at the motor's zero, rad.
    #[serde(default)]
    pub offset: f64,
    /// DYNAMIXEL servo model (`xm430_w350`, the default, or `xm430_w210`).
    #[serde(default)]
    pub model: Option<String>,
    /// DYNAMIXEL torque constant override, N·m/A.
    #[serde(default)]
    pub torque_constant: Option<f64>,
}

/// The virtual robot's default model mismatch under the controller.
pub const DEFAULT_MISMATCH: f64 = 0.10;

fn one() -> i8 {
    1
}

/// `[realtime]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeConfig {
    /// SCHED_FIFO priority.
    pub fifo_priority: Option<i32>,
    /// mlockall.
    pub mlockall: bool,
    /// CPU to pin to.
    pub cpu: Option<usize>,
}

/// The whole configuration file.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AppConfig {
    /// How long to walk, s.
    pub duration: f64,
    /// Log path.
    pub log: Option<PathBuf>,
    /// The bus.
    pub bus: BusConfig,
    /// The motors (default: ids 1, 2, 3 for hip, ankle_a, ankle_b, Mini Cheetah ranges).
    pub motors: Vec<MotorEntry>,
    /// The walker.
    pub walker: WalkerConfig,
    /// Real-time settings.
    pub realtime: RealtimeConfig,
    /// The virtual robot's table, as written (see [`Self::virtual_robot`]).
    #[serde(rename = "virtual_robot")]
    pub virtual_robot_table: toml::Table,
    /// The same table typed, when it was read from a file by [`Self::load`] (so its errors
    /// carried the file's lines); else [`Self::virtual_robot`] types the table itself.
    #[serde(skip)]
    pub virtual_robot_typed: Option<VirtualRobotConfig>,
    /// `--mismatch` (command line only; overrides the table).
    #[serde(skip)]
    pub mismatch: Option<f64>,
    /// `--no-log` (command line only).
    #[serde(skip)]
    pub no_log: bool,
}

impl Default for AppConfig {
    fn default() -> Self {
        Self {
            duration: 20.0,
            log: None,
            bus: BusConfig::default(),
            motors: JOINT_NAMES
                .iter()
                .enumerate()
                .map(|(i, j)| MotorEntry {
                    joint: (*j).to_owned(),
                    id: i as u8 + 1,
                    preset: None,
                    p_max: None,
                    v_max: None,
                    t_max: None,
                    kp_max: None,
                    kd_max: None,
                    direction: 1,
                    offset: 0.0,
                    model: None,
                    torque_constant: None,
                })
                .collect(),
            walker: WalkerConfig::default(),
            realtime: RealtimeConfig::default(),
            virtual_robot_table: toml::Table::new(),
            virtual_robot_typed: None,
            mismatch: None,
            no_log: false,
        }
    }
}

/// A configuration or set-up error: always before any motor is enabled. Each variant keeps the
/// typed error it came from ([`std::error::Error::source`]); `Display` is the one line printed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SetupError {
    /// A check of this program's own configuration (motor entries, duration, bus keys).
    #[error("{0}")]
    Config(String),
    /// The configuration file could not be read.
    #[error("{}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The configuration file is not valid TOML of this format (the message has the line).
    #[error("{}: {source}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's error.
        #[source]
        source: toml::de::Error,
    },
    /// The `[walker]` section.
    #[error(transparent)]
    Walker(#[from] crate::walker::WalkerConfigError),
    /// The walker's model parameters.
    #[error("walker.model: {0}")]
    Model(#[source] ecc_core::error::ParamError),
    /// The `[virtual_robot]` section.
    #[error("virtual_robot: {0}")]
    VirtualRobotConfig(#[from] crate::virtual_robot::ConfigError),
    /// The virtual robot could not start.
    #[error("virtual robot: {0}")]
    VirtualRobot(#[from] crate::virtual_robot::VirtualRobotError),
    /// The CAN bus could not be opened.
    #[error(transparent)]
    Transport(#[from] crate::transport::TransportError),
    /// The MIT-mode motors' driver.
    #[error(transparent)]
    Mit(#[from] crate::driver::mit::MitError<crate::transport::TransportError>),
    /// The DYNAMIXEL driver.
    #[error(transparent)]
    Dynamixel(#[from] crate::driver::dynamixel::DynamixelError),
    /// The log could not be started.
    #[error("log: {0}")]
    Log(#[from] ecc_sim::log::LogError),
}

fn err(msg: impl Into<String>) -> SetupError {
    SetupError::Config(msg.into())
}

impl AppConfig {
    /// Reads a configuration file.
    ///
    /// # Errors
    /// The file cannot be read or parsed (the message names the key and the line).
    pub fn load(path: &std::path::Path) -> Result<Self, SetupError> {
        let text = std::fs::read_to_string(path).map_err(|source| SetupError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let parse = |source| SetupError::Parse {
            path: path.to_path_buf(),
            source,
        };
        let mut cfg: Self = toml::from_str(&text).map_err(parse)?;
        // `[virtual_robot]` typed from the file's own text, so an error in it names its line.
        #[derive(serde::Deserialize)]
        struct Section {
            virtual_robot: Option<VirtualRobotConfig>,
        }
        let section: Section = toml::from_str(&text).map_err(parse)?;
        cfg.virtual_robot_typed = section.virtual_robot;
        Ok(cfg)
    }

    /// Applies the command line over the file.
    pub fn apply(&mut self, cli: &Cli) {
        if let Some(k) = cli.bus {
            self.bus.kind = k;
        }
        if let Some(p) = &cli.port {
            if !matches!(self.bus.kind, BusKind::Slcan | BusKind::Dynamixel) {
                self.bus.kind = BusKind::Slcan;
            }
            self.bus.port = Some(p.clone());
        }
        if let Some(b) = cli.baud {
            self.bus.baud = b;
        }
        if let Some(c) = &cli.can {
            self.bus.kind = BusKind::Socketcan;
            self.bus.interface = Some(c.clone());
        }
        if let Some(d) = cli.duration {
            self.duration = d;
        }
        if let Some(l) = &cli.log {
            self.log = Some(l.clone());
        }
        if cli.mismatch.is_some() {
            self.mismatch = cli.mismatch;
        }
        if cli.rt_priority.is_some() {
            self.realtime.fifo_priority = cli.rt_priority;
        }
        if cli.cpu.is_some() {
            self.realtime.cpu = cli.cpu;
        }
        self.realtime.mlockall |= cli.mlockall;
        self.no_log |= cli.no_log;
    }

    /// The `[[motors]]` entries in joint order, checked: each joint exactly once, ids unique,
    /// directions ±1, finite offsets.
    ///
    /// # Errors
    /// A message naming the motor and the problem.
    fn motor_slots(&self) -> Result<[(&MotorEntry, Direction); JOINTS], SetupError> {
        let mut slots: [Option<(&MotorEntry, Direction)>; JOINTS] = [None; JOINTS];
        let mut ids = BTreeSet::new();
        for m in &self.motors {
            let Some(j) = JOINT_NAMES.iter().position(|n| *n == m.joint) else {
                return Err(err(format!(
                    "motors: unknown joint {:?} (expected one of {})",
                    m.joint,
                    JOINT_NAMES.join(", ")
                )));
            };
            if slots[j].is_some() {
                return Err(err(format!("motors: joint {:?} is configured twice", m.joint)));
            }
            if !ids.insert(m.id) {
                return Err(err(format!(
                    "motors.{}: id {} is used by another motor",
                    m.joint, m.id
                )));
            }
            let direction = match m.direction {
                1 => Direction::Positive,
                -1 => Direction::Negative,
                d => {
                    return Err(err(format!(
                        "motors.{}: direction must be 1 or -1, not {d}",
                        m.joint
                    )))
                }
            };
            if !m.offset.is_finite() {
                return Err(err(format!("motors.{}: offset is not finite", m.joint)));
            }
            slots[j] = Some((m, direction));
        }
        let mut out = Vec::with_capacity(JOINTS);
        for (j, s) in slots.into_iter().enumerate() {
            out.push(s.ok_or_else(|| {
                err(format!(
                    "motors: no motor configured for joint {:?}",
                    JOINT_NAMES[j]
                ))
            })?);
        }
        out.try_into().map_err(|_| err("motors: internal error"))
    }

    /// The MIT-mode motor configuration in joint order: [`Self::motor_slots`] plus known
    /// presets and ranges that can carry the torques the safety limits allow.
    ///
    /// # Errors
    /// A message naming the motor and the problem.
    pub fn mit_config(&self) -> Result<MitConfig, SetupError> {
        let mut motors = Vec::with_capacity(JOINTS);
        for (j, (m, direction)) in self.motor_slots()?.into_iter().enumerate() {
            let ranges = ranges_of(m)?;
            let t_need = self.walker.safety.torque_max[j];
            if ranges.torque.max() < t_need || -ranges.torque.min() < t_need {
                return Err(err(format!(
                    "motors.{}: torque range ±{} N·m cannot hold the commanded torque limit {} N·m \
                     (walker.safety.torque_max[{j}])",
                    m.joint,
                    ranges.torque.max(),
                    t_need
                )));
            }
            motors.push(MitMotorConfig {
                name: m.joint.clone(),
                can_id: m.id,
                ranges,
                direction,
                offset_rad: m.offset,
            });
        }
        let mut cfg = MitConfig::new(motors);
        cfg.host_id = self.bus.host_id;
        cfg.reply_timeout = Duration::from_millis(self.bus.reply_timeout_ms.max(1));
        Ok(cfg)
    }

    /// The DYNAMIXEL servo configuration in joint order: [`Self::motor_slots`] plus the servo
    /// model's units and torque constant, and a current limit that can carry the torques the
    /// safety limits allow.
    ///
    /// # Errors
    /// A message naming the servo and the problem.
    pub fn dynamixel_config(&self) -> Result<DynamixelConfig, SetupError> {
        let mut servos = Vec::with_capacity(JOINTS);
        for (j, (m, direction)) in self.motor_slots()?.into_iter().enumerate() {
            let mut units = match m.model.as_deref().unwrap_or("xm430_w350") {
                "xm430_w350" => XSeriesUnits::XM430_W350,
                "xm430_w210" => XSeriesUnits::XM430_W210,
                other => {
                    return Err(err(format!(
                        "motors.{}: unknown DYNAMIXEL model {other:?} (xm430_w350, xm430_w210)",
                        m.joint
                    )))
                }
            };
            if let Some(k) = m.torque_constant {
                if !(k.is_finite() && k > 0.0) {
                    return Err(err(format!(
                        "motors.{}.torque_constant: {k} N·m/A must be positive and finite",
                        m.joint
                    )));
                }
                units.torque_constant = k;
            }
            let t_max = units.torque_constant * units.current_limit as f64 * units.current_unit_ma * 1e-3;
            let t_need = self.walker.safety.torque_max[j];
            if t_max < t_need {
                return Err(err(format!(
                    "motors.{}: the current limit gives at most {t_max:.3} N·m, less than the commanded \
                     torque limit {t_need} N·m (walker.safety.torque_max[{j}])",
                    m.joint
                )));
            }
            let mut s = DxlServoConfig::new(m.joint.clone(), m.id, units);
            s.direction = direction;
            s.offset_rad = m.offset;
            servos.push(s);
        }
        let mut c = DynamixelConfig::new(servos);
        c.baud = self.bus.baud;
        c.return_delay_us = self.bus.return_delay_us;
        c.reply_timeout = Duration::from_millis(self.bus.reply_timeout_ms.max(1));
        Ok(c)
    }

    /// The virtual robot's configuration: the `[virtual_robot]` table over the robot's defaults,
    /// except that the mismatch defaults to 10 % here (the controller's job is to cope with it),
    /// and `--mismatch` wins over both.
    ///
    /// # Errors
    /// The robot's validation error, naming the key.
    pub fn virtual_robot(&self) -> Result<VirtualRobotConfig, SetupError> {
        let mut vr = match &self.virtual_robot_typed {
            Some(vr) => vr.clone(),
            None => toml::Value::Table(self.virtual_robot_table.clone())
                .try_into()
                .map_err(crate::virtual_robot::ConfigError::from)?,
        };
        if !self.virtual_robot_table.contains_key("mismatch") {
            vr.mismatch = DEFAULT_MISMATCH;
        }
        if let Some(m) = self.mismatch {
            vr.mismatch = m;
        }
        vr.validate()?;
        Ok(vr)
    }

    /// The SLCAN bit rate `bus.bitrate` names, checked without opening anything (so it can be
    /// refused before the virtual robot spawns or a port opens).
    ///
    /// # Errors
    /// A rate SLCAN has no `S` command for.
    pub fn slcan_bitrate(&self) -> Result<Bitrate, SetupError> {
        bitrate(self.bus.bitrate)
    }

    fn check(&self) -> Result<(), SetupError> {
        if !(self.duration.is_finite() && self.duration > 0.0 && self.duration <= 86_400.0) {
            return Err(err(format!("duration: {} s is not in (0, 86400]", self.duration)));
        }
        Ok(())
    }
}

fn ranges_of(m: &MotorEntry) -> Result<MitRanges, SetupError> {
    let mut r = match m.preset.as_deref().unwrap_or("mini_cheetah") {
        "mini_cheetah" => MitRanges::MINI_CHEETAH,
        "ak10_9" => MitRanges::AK10_9,
        "ak60_6" => MitRanges::AK60_6,
        "ak70_10" => MitRanges::AK70_10,
        "ak80_6" => MitRanges::AK80_6,
        "ak80_9" => MitRanges::AK80_9,
        "ak80_64" => MitRanges::AK80_64,
        other => {
            return Err(err(format!(
                "motors.{}: unknown preset {other:?} (mini_cheetah, ak10_9, ak60_6, ak70_10, ak80_6, ak80_9, ak80_64)",
                m.joint
            )))
        }
    };
    let sym =
        |what: &str, v: f64| Bounds::symmetric(v).map_err(|e| err(format!("motors.{}.{what}: {e}", m.joint)));
    let up =
        |what: &str, v: f64| Bounds::new(0.0, v).map_err(|e| err(format!("motors.{}.{what}: {e}", m.joint)));
    if let Some(v) = m.p_max {
        r.position = sym("p_max", v)?;
    }
    if let Some(v) = m.v_max {
        r.velocity = sym("v_max", v)?;
    }
    if let Some(v) = m.t_max {
        r.torque = sym("t_max", v)?;
    }
    if let Some(v) = m.kp_max {
        r.kp = up("kp_max", v)?;
    }
    if let Some(v) = m.kd_max {
        r.kd = up("kd_max", v)?;
    }
    Ok(r)
}

fn bitrate(b: u32) -> Result<Bitrate, SetupError> {
    Bitrate::from_bits_per_second(b)
        .ok_or_else(|| err(format!("bus.bitrate: {b} bit/s is not an SLCAN rate (10k … 1M)")))
}

/// Everything a finished run produced.
pub struct Outcome {
    /// The loop's report.
    pub report: LoopReport,
    /// The log, if one was written (or its error).
    pub log: Option<Result<LogStats, String>>,
    /// The virtual robot's ground truth at the end, when it was the robot.
    pub truth: Option<Truth>,
}

/// Runs the controller as configured, until the duration, Ctrl-C (`stop`) or a fault.
///
/// # Errors
/// [`SetupError`] for a bad configuration or a device that cannot be opened; no motor has been
/// enabled then.
pub fn execute(cfg: &AppConfig, stop: Arc<AtomicBool>) -> Result<Outcome, SetupError> {
    cfg.check()?;
    // Every motor entry is checked before anything opens, whichever bus is used.
    cfg.motor_slots()?;
    let mut walker = Walker::new(cfg.walker.clone())?;
    let model = CompassModel::new(cfg.walker.params()?).map_err(SetupError::Model)?;
    let opts = LoopOptions {
        duration: Duration::from_secs_f64(cfg.duration),
        rt: RtOptions {
            fifo_priority: cfg.realtime.fifo_priority,
            mlockall: cfg.realtime.mlockall,
            cpu: cfg.realtime.cpu,
        },
        ..Default::default()
    };
    let log_path = cfg
        .log
        .clone()
        .unwrap_or_else(|| PathBuf::from("ecc-controller.mcap"));
    let log = LogTarget {
        enabled: !cfg.no_log,
        path: &log_path,
    };

    match cfg.bus.kind {
        BusKind::Virtual => {
            let vr = cfg.virtual_robot()?;
            let dxl_baud = vr.dynamixel.baud;
            // Both configurations are checked before the robot starts.
            let drivers = match vr.bus {
                VirtualBus::Dynamixel => Err(cfg.dynamixel_config()?),
                VirtualBus::Slcan => Ok(cfg.mit_config()?),
            };
            let rate = cfg.slcan_bitrate()?;
            let robot = VirtualRobot::spawn(vr)?;
            let path = robot.path().to_string_lossy().into_owned();
            let out = match drivers {
                Ok(mit) => SlcanBus::open(&path, cfg.bus.serial_baud, rate)
                    .map_err(SetupError::from)
                    .and_then(|bus| Ok(MitActuators::new(bus, mit)?))
                    .and_then(|act| {
                        let meta = meta(cfg, &format!("virtual robot (SLCAN + MIT motors) on {path}"));
                        drive(act, &mut walker, &opts, &stop, meta, model, log, slcan_corrupt)
                    }),
                Err(dxl) => DynamixelActuators::open(&path, dxl_baud, dxl)
                    .map_err(SetupError::from)
                    .and_then(|act| {
                        let meta = meta(cfg, &format!("virtual robot (DYNAMIXEL) on {path}"));
                        drive(act, &mut walker, &opts, &stop, meta, model, log, dxl_corrupt)
                    }),
            };
            // The robot stops (and its threads join) whether or not the run could start.
            let truth = robot.stop();
            let mut out = out?;
            out.truth = Some(truth);
            Ok(out)
        }
        BusKind::Slcan => {
            let Some(port) = cfg.bus.port.as_deref() else {
                return Err(err(
                    "bus.port: an SLCAN bus needs a serial port (--port /dev/ttyACM0)",
                ));
            };
            let mit = cfg.mit_config()?;
            let bus = SlcanBus::open(port, cfg.bus.serial_baud, bitrate(cfg.bus.bitrate)?)?;
            let act = MitActuators::new(bus, mit)?;
            let meta = meta(cfg, &format!("SLCAN on {port}"));
            drive(act, &mut walker, &opts, &stop, meta, model, log, slcan_corrupt)
        }
        BusKind::Dynamixel => {
            let Some(port) = cfg.bus.port.as_deref() else {
                return Err(err(
                    "bus.port: a DYNAMIXEL bus needs a serial port (--port /dev/ttyUSB0)",
                ));
            };
            let act = DynamixelActuators::open(port, cfg.bus.baud, cfg.dynamixel_config()?)?;
            for w in act.warnings() {
                eprintln!("ecc-controller: warning: {w}");
            }
            let meta = meta(cfg, &format!("DYNAMIXEL on {port} at {} baud", cfg.bus.baud));
            drive(act, &mut walker, &opts, &stop, meta, model, log, dxl_corrupt)
        }
        BusKind::Socketcan => socketcan(cfg, &mut walker, &opts, &stop, model, log),
    }
}

#[cfg(feature = "socketcan")]
fn socketcan(
    cfg: &AppConfig,
    walker: &mut Walker,
    opts: &LoopOptions,
    stop: &AtomicBool,
    model: CompassModel,
    log: LogTarget<'_>,
) -> Result<Outcome, SetupError> {
    let Some(iface) = cfg.bus.interface.as_deref() else {
        return Err(err(
            "bus.interface: a SocketCAN bus needs an interface (--can can0)",
        ));
    };
    let mit = cfg.mit_config()?;
    let bus = crate::transport::socketcan::SocketCanBus::open(iface)?;
    let act = MitActuators::new(bus, mit)?;
    let meta = meta(cfg, &format!("SocketCAN on {iface}"));
    drive(
        act,
        walker,
        opts,
        stop,
        meta,
        model,
        log,
        |a: &MitActuators<_>| a.stats().malformed,
    )
}

#[cfg(not(feature = "socketcan"))]
fn socketcan(
    _: &AppConfig,
    _: &mut Walker,
    _: &LoopOptions,
    _: &AtomicBool,
    _: CompassModel,
    _: LogTarget<'_>,
) -> Result<Outcome, SetupError> {
    Err(err(
        "bus.kind = \"socketcan\": this build has no SocketCAN support; rebuild with `--features ecc-hw/socketcan`",
    ))
}

fn meta(cfg: &AppConfig, bus: &str) -> LogMeta {
    let w = &cfg.walker;
    LogMeta::new("fig8", "VIM model following of ECC with ZMP (Eqs. 16-25, 29-30)")
        .with_param("bus", bus)
        .with_param("lambda", w.lambda)
        .with_param("u_plus", w.u_plus)
        .with_param("u_minus", w.u_minus)
        .with_param("psi", w.psi)
        .with_param("duration", cfg.duration)
}

/// Where the log goes.
#[derive(Clone, Copy)]
struct LogTarget<'a> {
    enabled: bool,
    path: &'a std::path::Path,
}

/// Frames the MIT driver over SLCAN could not use: malformed payloads and unparsable lines.
fn slcan_corrupt<P: std::io::Read + std::io::Write>(a: &MitActuators<SlcanBus<P>>) -> u64 {
    a.stats().malformed + a.bus().stats().parse_errors
}

/// Status packets the DYNAMIXEL driver rejected.
fn dxl_corrupt<P: std::io::Read + std::io::Write>(a: &DynamixelActuators<P>) -> u64 {
    let s = a.stats();
    s.crc_errors + s.bad_lengths + s.resyncs
}

#[allow(clippy::too_many_arguments)]
fn drive<A: Actuators>(
    mut act: A,
    walker: &mut Walker,
    opts: &LoopOptions,
    stop: &AtomicBool,
    meta: LogMeta,
    model: CompassModel,
    target: LogTarget<'_>,
    mut corrupt: impl FnMut(&A) -> u64,
) -> Result<Outcome, SetupError> {
    let log = if target.enabled {
        Some(LogThread::spawn(target.path, meta, model)?)
    } else {
        None
    };
    let report = match &log {
        Some(l) => run_with_link(&mut act, walker, opts, stop, &mut |r| l.send(r), &mut corrupt),
        None => run_with_link(&mut act, walker, opts, stop, &mut |_| {}, &mut corrupt),
    };
    let log = log.map(|l| l.finish(&report).map_err(|e| e.to_string()));
    Ok(Outcome {
        report,
        log,
        truth: None,
    })
}

/// The summary, as printed at the end of a run.
pub fn summary(out: &Outcome) -> String {
    let r = &out.report;
    let mut s = String::new();
    let mut line = |k: &str, v: String| s.push_str(&format!("{k:<14}{v}\n"));
    line("stopped", r.stop.to_string());
    line(
        "walked",
        format!(
            "{} steps, {:.3} m in {:.2} s ({:.3} m/s)",
            r.steps,
            r.distance,
            r.elapsed,
            r.speed()
        ),
    );
    let g = &r.ranges;
    if g.energy[0].is_finite() {
        line(
            "energy",
            format!(
                "{:.4} … {:.4} J (nominal model, measured state)",
                g.energy[0], g.energy[1]
            ),
        );
    }
    if g.zmp[0].is_finite() {
        line(
            "ZMP",
            format!(
                "{:+.1} … {:+.1} mm from the stance ankle",
                g.zmp[0] * 1e3,
                g.zmp[1] * 1e3
            ),
        );
    }
    line(
        "max torque",
        format!(
            "hip {:.3}, ankle A {:.3}, ankle B {:.3} N·m",
            g.max_torque[0], g.max_torque[1], g.max_torque[2]
        ),
    );
    line("period", r.period.to_string());
    line("compute", r.compute.to_string());
    line(
        "loop",
        format!(
            "{} ticks, {} overruns ({} deadlines skipped), {} ticks with a stale joint, {} bus errors, {} clamped",
            r.ticks, r.overruns, r.skipped, r.stale_ticks, r.bus_errors, r.clamped_ticks
        ),
    );
    let rt = &r.rt;
    line(
        "realtime",
        format!(
            "SCHED_FIFO {}, mlockall {}, cpu {}",
            rt.fifo_priority.map_or("no".into(), |p| p.to_string()),
            if rt.mlocked { "yes" } else { "no" },
            rt.cpu.map_or("any".into(), |c| c.to_string())
        ),
    );
    if let Some(e) = &r.disable_error {
        line(
            "WARNING",
            format!("disabling the motors failed: {e} — check the robot"),
        );
    }
    match &out.log {
        Some(Ok(l)) => line(
            "log",
            format!(
                "{} ({} ticks, {} dropped)",
                l.path.display(),
                l.samples,
                l.dropped
            ),
        ),
        Some(Err(e)) => line("log", format!("FAILED: {e}")),
        None => line("log", "off".into()),
    }
    if let Some(t) = &out.truth {
        line("robot truth", t.to_string());
    }
    s
}

/// `ecc-controller`'s `main`.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let mut cfg = match &cli.config {
        Some(p) => match AppConfig::load(p) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("ecc-controller: {e}");
                eprintln!("ecc-controller: no motor was enabled");
                return ExitCode::from(2);
            }
        },
        None => AppConfig::default(),
    };
    cfg.apply(&cli);
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        if let Err(e) = signal_hook::flag::register(sig, Arc::clone(&stop)) {
            eprintln!("ecc-controller: cannot install the Ctrl-C handler ({e}); refusing to drive motors");
            return ExitCode::from(2);
        }
    }
    let out = match execute(&cfg, stop) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("ecc-controller: {e}");
            eprintln!("ecc-controller: no motor was enabled");
            return ExitCode::from(2);
        }
    };
    for w in &out.report.rt.warnings {
        eprintln!("ecc-controller: warning: {w}");
    }
    if cli.json {
        let dropped = match &out.log {
            Some(Ok(l)) => l.dropped,
            _ => 0,
        };
        println!("{}", report_json(&out.report, dropped));
    } else {
        print!("{}", summary(&out));
    }
    let _ = std::io::stdout().flush();
    if out.report.stop.is_normal() && out.report.disable_error.is_none() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}
