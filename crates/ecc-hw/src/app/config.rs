//! The configuration file of `ecc-controller` (the format is in the docs of [`crate::app`]):
//! the serde types as written, and their checks into the typed configurations of the drivers,
//! the walker and the virtual robot.

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::time::Duration;

use crate::driver::dynamixel::{DxlServoConfig, DynamixelConfig, XSeriesUnits};
use crate::driver::mit::{Direction, MitConfig, MitMotorConfig};
use crate::protocol::mit::{Bounds, MitRanges};
use crate::protocol::slcan::Bitrate;
use crate::robot::{JOINTS, JOINT_NAMES};
use crate::rt::RtOptions;
use crate::runner::LoopOptions;
use crate::virtual_robot::{VirtualBus, VirtualRobotConfig};
use crate::walker::{Walker, WalkerConfig};
use ecc_core::model::compass::CompassModel;

use super::error::{err, SetupError};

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
    /// DYNAMIXEL Bus Watchdog written at enable, ms: a servo that hears nothing for this long
    /// stops (0: off; a multiple of 20 up to 2540). The in-process virtual robot's MIT motors
    /// get the same command timeout (the firmware's `CAN_TIMEOUT`, which real MIT motors take
    /// from their own setup menu, not over CAN).
    pub motor_timeout_ms: u32,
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
            motor_timeout_ms: 20,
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

/// `[realtime]`: what the loop thread asks for (only it: the log thread, the summary and the
/// rest stay at normal priority). Each request that is refused is one warning at the start and a
/// line of the summary saying how to grant it; the loop runs all the same.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeConfig {
    /// Ask at all (`--no-rt` sets it false).
    pub enabled: bool,
    /// SCHED_FIFO priority, 1–99.
    pub fifo_priority: i32,
    /// mlockall.
    pub mlockall: bool,
    /// CPU to pin to.
    pub cpu: Option<usize>,
    /// The CPUs' idle exit latency held while the loop runs, µs (PM QoS on
    /// `/dev/cpu_dma_latency`, [`RtOptions::cpu_dma_latency_us`]); `false` holds none. Default 0.
    #[serde(deserialize_with = "latency_or_false")]
    pub cpu_dma_latency_us: Option<i32>,
}

/// `cpu_dma_latency_us`: a number of µs (0 or more), or `false` for none.
fn latency_or_false<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<i32>, D::Error> {
    #[derive(serde::Deserialize)]
    #[serde(untagged)]
    enum Latency {
        Us(i64),
        Flag(bool),
    }
    use serde::de::Error;
    match <Latency as serde::Deserialize>::deserialize(d)? {
        Latency::Us(us) => i32::try_from(us)
            .ok()
            .filter(|&us| us >= 0)
            .map(Some)
            .ok_or_else(|| {
                D::Error::custom(format!("cpu_dma_latency_us = {us}: give 0 or more µs, or false"))
            }),
        Latency::Flag(false) => Ok(None),
        Latency::Flag(true) => Err(D::Error::custom(
            "cpu_dma_latency_us = true: give a number of µs (0 keeps the CPUs awake), or false",
        )),
    }
}

impl Default for RealtimeConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            fifo_priority: crate::rt::DEFAULT_FIFO_PRIORITY,
            mlockall: true,
            cpu: None,
            cpu_dma_latency_us: RtOptions::default().cpu_dma_latency_us,
        }
    }
}

impl RealtimeConfig {
    /// The loop's requests.
    pub fn options(&self) -> RtOptions {
        if self.enabled {
            RtOptions {
                fifo_priority: Some(self.fifo_priority),
                mlockall: self.mlockall,
                cpu: self.cpu,
                cpu_dma_latency_us: self.cpu_dma_latency_us,
            }
        } else {
            RtOptions::off()
        }
    }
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
        let ms = self.bus.motor_timeout_ms;
        if !ms.is_multiple_of(20) || ms > 2540 {
            return Err(err(format!(
                "bus.motor_timeout_ms: {ms} ms is no DYNAMIXEL Bus Watchdog time (0 = off, or a multiple \
                 of 20 up to 2540)"
            )));
        }
        c.bus_watchdog = Duration::from_millis(ms.into());
        Ok(c)
    }

    /// The virtual robot's configuration: the `[virtual_robot]` table over the robot's defaults,
    /// except that the mismatch defaults to 10 % here (the controller's job is to cope with it),
    /// and `--mismatch` wins over both. Its threads' priority is kept above the loop's (it
    /// stands in for hardware, which is never late): a loop priority at or above the robot's
    /// raises the robot's to one more (at most 99); with real-time off (`--no-rt`) the robot
    /// asks for nothing either.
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
        // The robot's MIT motors are set up with the controller's command timeout, as the
        // README asks of real ones (their firmware's CAN_TIMEOUT), unless the table says.
        let timeout_set = self
            .virtual_robot_table
            .get("motors")
            .and_then(|m| m.get("timeout_ms"))
            .is_some();
        if vr.bus == VirtualBus::Slcan && !timeout_set {
            vr.motors.timeout_ms = f64::from(self.bus.motor_timeout_ms);
        }
        match self.realtime.options().fifo_priority {
            Some(p) if vr.fifo_priority != 0 && vr.fifo_priority <= p => vr.fifo_priority = (p + 1).min(99),
            Some(_) => {}
            // `--no-rt` asks for nothing in this process, the robot's threads included.
            None => vr.fifo_priority = 0,
        }
        vr.validate()?;
        Ok(vr)
    }

    fn check(&self) -> Result<(), SetupError> {
        if !(self.duration.is_finite() && self.duration > 0.0 && self.duration <= 86_400.0) {
            return Err(err(format!("duration: {} s is not in (0, 86400]", self.duration)));
        }
        if !(1..=99).contains(&self.realtime.fifo_priority) {
            return Err(err(format!(
                "realtime.fifo_priority: {} is not a SCHED_FIFO priority (1..=99)",
                self.realtime.fifo_priority
            )));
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

pub(crate) fn bitrate(b: u32) -> Result<Bitrate, SetupError> {
    Bitrate::from_bits_per_second(b)
        .ok_or_else(|| err(format!("bus.bitrate: {b} bit/s is not an SLCAN rate (10k … 1M)")))
}

/// Every typed configuration of a run, built and checked from an [`AppConfig`] by
/// [`AppConfig::plan`] before any device opens, so that a bad configuration is always an error
/// with no motor enabled and nothing started (not the virtual robot either).
pub struct Plan {
    /// The walker, built from `[walker]`.
    pub walker: Walker,
    /// The walker's nominal model (for the log's energies and ZMP).
    pub model: CompassModel,
    /// The loop's period, duration and real-time requests.
    pub loop_options: LoopOptions,
    /// The log file (already checked by [`crate::hwlog::check_path`]), or none.
    pub log: Option<PathBuf>,
    /// The bus and its drivers' configurations.
    pub bus: BusPlan,
    /// The walker's configuration and the duration, for the log's metadata.
    pub(crate) walker_config: WalkerConfig,
    pub(crate) duration: f64,
}

/// The bus of a [`Plan`], with each driver's configuration checked.
pub enum BusPlan {
    /// The in-process virtual robot, and the driver that speaks its bus.
    Virtual {
        /// The robot (boxed: it is far larger than the other plans).
        robot: Box<VirtualRobotConfig>,
        /// Its bus's driver.
        drivers: VirtualDrivers,
    },
    /// MIT motors behind an SLCAN adapter.
    Slcan {
        /// The serial port.
        port: String,
        /// Its baud rate (USB CDC adapters ignore it).
        serial_baud: u32,
        /// The CAN bit rate.
        bitrate: Bitrate,
        /// The motors.
        mit: MitConfig,
    },
    /// DYNAMIXEL X-series servos.
    Dynamixel {
        /// The serial port.
        port: String,
        /// The bus baud rate.
        baud: u32,
        /// The servos.
        servos: DynamixelConfig,
    },
    /// MIT motors on a SocketCAN interface.
    Socketcan {
        /// The interface, e.g. `can0`.
        interface: String,
        /// The motors.
        mit: MitConfig,
    },
}

/// The driver that speaks the virtual robot's bus.
pub enum VirtualDrivers {
    /// MIT motors behind the robot's SLCAN adapter.
    Mit {
        /// The pty's baud rate.
        serial_baud: u32,
        /// The CAN bit rate.
        bitrate: Bitrate,
        /// The motors.
        mit: MitConfig,
    },
    /// The robot's DYNAMIXEL servos.
    Dynamixel {
        /// The bus baud rate (the robot's).
        baud: u32,
        /// The servos.
        servos: DynamixelConfig,
    },
}

impl AppConfig {
    /// Builds and checks every typed configuration of the run: duration and real-time settings,
    /// every motor entry (whichever bus is used), the walker and its model, the log path, the bus
    /// and its drivers, and the virtual robot.
    ///
    /// # Errors
    /// The first problem found, naming the key; nothing has been opened or started.
    pub fn plan(&self) -> Result<Plan, SetupError> {
        self.check()?;
        self.motor_slots()?;
        let walker = Walker::new(self.walker.clone())?;
        let model = CompassModel::new(self.walker.params()?).map_err(SetupError::Model)?;
        let loop_options = LoopOptions {
            duration: Duration::from_secs_f64(self.duration),
            rt: self.realtime.options(),
            warn: |w| eprintln!("ecc-controller: warning: {w}"),
            ..Default::default()
        };
        let log = if self.no_log {
            None
        } else {
            let path = self
                .log
                .clone()
                .unwrap_or_else(|| PathBuf::from("ecc-controller.mcap"));
            crate::hwlog::check_path(&path).map_err(|e| err(format!("log: {e}")))?;
            Some(path)
        };
        let port = |what: &str| {
            self.bus
                .port
                .clone()
                .ok_or_else(|| err(format!("bus.port: {what}")))
        };
        let bus = match self.bus.kind {
            BusKind::Virtual => {
                let robot = self.virtual_robot()?;
                let drivers = match robot.bus {
                    VirtualBus::Dynamixel => VirtualDrivers::Dynamixel {
                        baud: robot.dynamixel.baud,
                        servos: self.dynamixel_config()?,
                    },
                    VirtualBus::Slcan => VirtualDrivers::Mit {
                        serial_baud: self.bus.serial_baud,
                        bitrate: bitrate(self.bus.bitrate)?,
                        mit: self.mit_config()?,
                    },
                };
                BusPlan::Virtual {
                    robot: Box::new(robot),
                    drivers,
                }
            }
            BusKind::Slcan => BusPlan::Slcan {
                port: port("an SLCAN bus needs a serial port (--port /dev/ttyACM0)")?,
                serial_baud: self.bus.serial_baud,
                bitrate: bitrate(self.bus.bitrate)?,
                mit: self.mit_config()?,
            },
            BusKind::Dynamixel => BusPlan::Dynamixel {
                port: port("a DYNAMIXEL bus needs a serial port (--port /dev/ttyUSB0)")?,
                baud: self.bus.baud,
                servos: self.dynamixel_config()?,
            },
            BusKind::Socketcan => {
                if !cfg!(feature = "socketcan") {
                    return Err(err(
                        "bus.kind = \"socketcan\": this build has no SocketCAN support; rebuild with \
                         `--features ecc-hw/socketcan`",
                    ));
                }
                BusPlan::Socketcan {
                    interface: self.bus.interface.clone().ok_or_else(|| {
                        err("bus.interface: a SocketCAN bus needs an interface (--can can0)")
                    })?,
                    mit: self.mit_config()?,
                }
            }
        };
        Ok(Plan {
            walker,
            model,
            loop_options,
            log,
            bus,
            walker_config: self.walker.clone(),
            duration: self.duration,
        })
    }
}
