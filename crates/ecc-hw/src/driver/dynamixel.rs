//! ROBOTIS X-series servos in current (torque) control: [`DynamixelActuators`] implements
//! [`Actuators`] over DYNAMIXEL Protocol 2.0 on any non-blocking `Read + Write` byte port — a
//! serial port (U2D2, OpenRB) opened by [`DynamixelActuators::open`], or the virtual robot's pty.
//!
//! # Bus traffic
//!
//! Control table items used (X-series, e.g. XM430-W350):
//!
//! | item | address | size | |
//! |---|---|---|---|
//! | Return Delay Time | 9 | 1 | EEPROM, unit 2 µs |
//! | Operating Mode | 11 | 1 | EEPROM; 0 = current control |
//! | Torque Enable | 64 | 1 | EEPROM items are writable only with torque off |
//! | Bus Watchdog | 98 | 1 | 0 off / clears its error, 1–127 × 20 ms, −1 tripped (firmware ≥ 38) |
//! | Goal Current | 102 | 2 | signed, [`XSeriesUnits::current_unit_ma`] |
//! | Present Current / Velocity / Position | 126 / 128 / 132 | 2 / 4 / 4 | signed |
//!
//! Every tick [`Actuators::command_torque`] writes one SYNC_WRITE of Goal Current to all servos
//! followed by one SYNC_READ of the 10 bytes at 126 (current, velocity, position) — both in one
//! `write` — and returns without waiting. The servos answer in the order of the id list, each
//! after its return delay; [`Actuators::read`] at the next tick collects whatever status packets
//! have arrived. A servo that did not answer before the next SYNC_READ is counted in
//! [`DxlStats::missing_replies`] — never an error: the loop's watchdog sees the stale joint.
//!
//! [`Actuators::enable`] per servo: PING (model number), Torque Enable 0, Bus Watchdog 0 (clears
//! an error left by an earlier run), Return Delay Time, Operating Mode 0, Goal Current 0, Torque
//! Enable 1; then, once every servo is enabled, Bus Watchdog [`DynamixelConfig::bus_watchdog`]
//! to each — each WRITE waiting for its status packet (Status Return Level 2, the factory
//! default, is assumed). [`Actuators::disable`]: a SYNC_WRITE of zero current, then Torque
//! Enable 0 and Bus Watchdog 0 to each servo. [`Actuators::set_zero`] reads each Present
//! Position and keeps it as the servo's zero in the driver (Homing Offset is EEPROM, writable
//! only with torque off, and would survive a power cycle).
//!
//! # The servos' own timeout
//!
//! The Bus Watchdog makes a servo stop (zero current) when no instruction has reached it for the
//! set time: if the host hangs, crashes or stalls, the motors do not keep its last torques. A
//! tripped watchdog makes the goal items read-only until it is cleared, and a SYNC_WRITE has no
//! answer to say so. The driver therefore keeps each servo's watchdog clock as far as the host
//! can tell (the last instruction addressed to it, or broadcast: every tick's SYNC_WRITE and
//! SYNC_READ), and when any servo's gap comes within [`WATCHDOG_MARGIN`] of the watchdog time —
//! after a stall of the loop, or a setup request to another servo that waited long —
//! `command_torque` first clears and re-arms every servo's watchdog (two SYNC_WRITEs of item
//! 98, counted in [`DxlStats::watchdog_rearms`]), and its goal currents take effect again. A
//! shorter gap leaves the watchdogs armed; the margin covers the port's latency on both sides.
//!
//! # Joint coordinates
//!
//! With `s = direction.sign()`, `offset = offset_rad` and the servo's zero `z` (counts):
//! `q = s · (counts − z) · 2π / counts_per_rev + offset`, `q̇ = s · v_raw · velocity_unit`,
//! `τ = s · i_raw · current_unit · torque_constant`; commands `i_raw = round(s · τ /
//! (current_unit · torque_constant))`, clamped to `±current_limit` and counted.
//!
//! # Timing
//!
//! `command_torque` and `read` are real-time safe: no allocation, no sleeping; `read` takes at
//! most [`DynamixelConfig::max_bytes_per_read`] bytes, and output the port does not take at once
//! is kept and written first next time (retried by spinning for at most
//! [`DynamixelConfig::tx_timeout`]), so packets never interleave. Setup calls wait for each
//! status packet for at most [`DynamixelConfig::reply_timeout`], sleeping 100 µs between empty
//! polls.
//!
//! Whether 1 kHz is possible at all is arithmetic: [`bus_cycle`] adds the wire time of the
//! SYNC_WRITE and SYNC_READ request to, per servo, the return delay plus a 21-byte status
//! packet. At 4 Mbaud with 3 servos and a zero return delay that is ≈ 0.26 ms; at the factory
//! return delay (500 µs) it is ≈ 1.76 ms, and at 1 Mbaud with zero delay ≈ 1.03 ms — both
//! impossible at 1 kHz. [`DynamixelActuators::warnings`] says so (and about a USB serial
//! adapter's latency timer above 1 ms, which batches replies by up to 16 ms).
//!
//! # Errors
//!
//! Port failures are [`DynamixelError::Port`] with the [`ErrorKind`] of
//! [`TransportError`] (a vanished adapter is `Disconnected`). Corrupt bytes, unknown ids and
//! foreign packets are only [`DxlStats`] counters. A servo's status error during setup is
//! [`DynamixelError::Status`]; during the loop its alert bit arrives as
//! [`JointReading::fault`] (the raw error byte).

use core::f64::consts::TAU;
use core::fmt;
use std::io::{Read, Write};
use std::sync::Arc;
use std::thread;
use std::time::{Duration, Instant};

use crate::motor::{Actuators, ErrorKind, ErrorType, Fresh, JointReading, Torque};
use crate::protocol::dynamixel::{
    wire_time, ErrorNumber, Instruction, PacketParser, StatusError, SyncWriteData, BAUD_RATES, BROADCAST_ID,
    INSTRUCTION_OVERHEAD, MAX_ID, STATUS_OVERHEAD,
};
use crate::transport::serial::{self, SerialPort};
use crate::transport::TransportError;

pub use super::mit::Direction;

/// Most servos one driver handles: [`Fresh`] has 32 bits.
pub const MAX_SERVOS: usize = 32;

/// X-series control table addresses.
pub mod addr {
    /// Model Number (2 bytes, R).
    pub const MODEL_NUMBER: u16 = 0;
    /// Return Delay Time (1 byte, EEPROM, 2 µs per unit).
    pub const RETURN_DELAY_TIME: u16 = 9;
    /// Operating Mode (1 byte, EEPROM).
    pub const OPERATING_MODE: u16 = 11;
    /// Current Limit (2 bytes, EEPROM).
    pub const CURRENT_LIMIT: u16 = 38;
    /// Torque Enable (1 byte).
    pub const TORQUE_ENABLE: u16 = 64;
    /// Status Return Level (1 byte).
    pub const STATUS_RETURN_LEVEL: u16 = 68;
    /// Hardware Error Status (1 byte, R).
    pub const HARDWARE_ERROR_STATUS: u16 = 70;
    /// Bus Watchdog (1 byte, 20 ms per unit; -1 once tripped).
    pub const BUS_WATCHDOG: u16 = 98;
    /// Goal Current (2 bytes, signed).
    pub const GOAL_CURRENT: u16 = 102;
    /// Present Current (2 bytes, signed, R).
    pub const PRESENT_CURRENT: u16 = 126;
    /// Present Velocity (4 bytes, signed, R).
    pub const PRESENT_VELOCITY: u16 = 128;
    /// Present Position (4 bytes, signed, R).
    pub const PRESENT_POSITION: u16 = 132;
    /// Present Input Voltage (2 bytes, 0.1 V, R).
    pub const PRESENT_INPUT_VOLTAGE: u16 = 144;
    /// Present Temperature (1 byte, °C, R).
    pub const PRESENT_TEMPERATURE: u16 = 146;
}

/// Hardware Error Status (70) of the X series (ROBOTIS e-manual, control table): one bit per
/// error the servo detected, kept until a REBOOT; an error that the Shutdown item (63, default
/// 0x34: overload, electrical shock, overheating) selects also clears Torque Enable. Bits 1, 6 and
/// 7 are unused and always 0. While any bit is set, every status packet carries the alert bit
/// (0x80) of its error byte.
pub mod hardware_error {
    /// Input voltage outside the configured operating range.
    pub const INPUT_VOLTAGE: u8 = 0x01;
    /// Internal temperature above the configured limit.
    pub const OVERHEATING: u8 = 0x04;
    /// The motor encoder malfunctions.
    pub const MOTOR_ENCODER: u8 = 0x08;
    /// An electrical shock on the circuit, or too little power to drive the motor.
    pub const ELECTRICAL_SHOCK: u8 = 0x10;
    /// A persistent load beyond the maximum output.
    pub const OVERLOAD: u8 = 0x20;
    /// Every bit the register can hold.
    pub const ALL: u8 = INPUT_VOLTAGE | OVERHEATING | MOTOR_ENCODER | ELECTRICAL_SHOCK | OVERLOAD;

    const NAMES: [(u8, &str); 5] = [
        (INPUT_VOLTAGE, "input voltage error"),
        (OVERHEATING, "overheating error"),
        (MOTOR_ENCODER, "motor encoder error"),
        (ELECTRICAL_SHOCK, "electrical shock error"),
        (OVERLOAD, "overload error"),
    ];

    /// The errors `status` names, e.g. `"overheating error + overload error (Hardware Error
    /// Status 0x24)"`; bits the X series does not define are shown as such.
    pub fn describe(status: u8) -> String {
        let mut names: Vec<&str> = NAMES
            .iter()
            .filter(|(bit, _)| status & bit != 0)
            .map(|(_, n)| *n)
            .collect();
        if status & !ALL != 0 {
            names.push("undefined bits");
        }
        if names.is_empty() {
            names.push("no error recorded");
        }
        format!("{} (Hardware Error Status 0x{status:02X})", names.join(" + "))
    }
}

/// Operating Mode value of current (torque) control.
pub const CURRENT_CONTROL_MODE: u8 = 0;
/// Bytes one SYNC_READ reads per servo: Present Current, Velocity, Position.
pub const FEEDBACK_LEN: u16 = 10;

/// Sleep between empty polls while waiting for a status packet.
const REPLY_POLL: Duration = Duration::from_micros(100);
/// Parser buffer: a few status packets (ours are 21 bytes).
const RX_CAPACITY: usize = 256;
/// Bytes per `read` call on the port.
const READ_CHUNK: usize = 256;
/// Output buffer: SYNC_WRITE + SYNC_READ for 32 servos, stuffed, fits easily.
const TX_CAPACITY: usize = 512;

/// A servo model's units: what one raw count of each item is, and its torque constant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct XSeriesUnits {
    /// One unit of Goal/Present Current, mA (2.69 on XM430/XM540, 1.34 on XH430).
    pub current_unit_ma: f64,
    /// Output torque per ampere, N·m/A. Must be positive.
    pub torque_constant: f64,
    /// Largest |Goal Current| the driver sends, raw units (the servo's Current Limit(38)).
    pub current_limit: u16,
    /// One unit of Present Velocity, rpm (0.229 on every X-series).
    pub velocity_unit_rpm: f64,
    /// Present Position counts per output revolution (4096 on every X-series).
    pub counts_per_rev: u32,
}

impl XSeriesUnits {
    /// XM430-W350: 2.69 mA, Current Limit 1193; torque constant 4.1 N·m / 2.3 A = 1.78 N·m/A
    /// from the stall point at 12 V (e-manual specifications).
    pub const XM430_W350: Self = Self {
        current_unit_ma: 2.69,
        torque_constant: 4.1 / 2.3,
        current_limit: 1193,
        velocity_unit_rpm: 0.229,
        counts_per_rev: 4096,
    };
    /// XM430-W210: 2.69 mA, Current Limit 1193; 3.0 N·m / 2.3 A = 1.30 N·m/A at 12 V.
    pub const XM430_W210: Self = Self {
        current_unit_ma: 2.69,
        torque_constant: 3.0 / 2.3,
        current_limit: 1193,
        velocity_unit_rpm: 0.229,
        counts_per_rev: 4096,
    };
}

/// One servo: its id, units and how its readings map to its joint (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct DxlServoConfig {
    /// For messages and logs (`"hip"`, see [`crate::robot::JOINT_NAMES`]).
    pub name: String,
    /// The servo's id, 0..=252.
    pub id: u8,
    /// Units and torque constant.
    pub units: XSeriesUnits,
    /// Servo sense relative to the joint.
    pub direction: Direction,
    /// Joint angle at the servo's zero, rad.
    pub offset_rad: f64,
}

impl DxlServoConfig {
    /// A servo with [`Direction::Positive`] and no offset.
    pub fn new(name: impl Into<String>, id: u8, units: XSeriesUnits) -> Self {
        Self {
            name: name.into(),
            id,
            units,
            direction: Direction::Positive,
            offset_rad: 0.0,
        }
    }
}

/// The driver's configuration: servos in joint order, plus bus settings.
#[derive(Debug, Clone, PartialEq)]
pub struct DynamixelConfig {
    /// Joint `i` is `servos[i]`.
    pub servos: Vec<DxlServoConfig>,
    /// Bus baud rate, bit/s (the servos' Baud Rate item must match). Default 4 000 000.
    pub baud: u32,
    /// Return Delay Time written to every servo by `enable`, µs (0..=508, 2 µs steps, rounded
    /// down). Default 0: the factory 500 µs alone makes 1 kHz impossible with 3 servos.
    pub return_delay_us: u16,
    /// The loop period the timing warning checks against. Default 1 ms.
    pub loop_period: Duration,
    /// How long setup calls wait for each status packet. Default 100 ms.
    pub reply_timeout: Duration,
    /// How long output the port refuses is retried. Default 500 µs.
    pub tx_timeout: Duration,
    /// Most bytes one `read` takes from the port. Default 4096.
    pub max_bytes_per_read: usize,
    /// Bus Watchdog written at enable: the servos stop when no instruction reached them for
    /// this long (module docs). A multiple of 20 ms up to 2 540 ms; zero leaves it off.
    /// Default 20 ms.
    pub bus_watchdog: Duration,
}

/// How close to the Bus Watchdog time a gap in the driver's output may come before
/// `command_torque` clears and re-arms it: the port's latency on both sides, with room.
pub const WATCHDOG_MARGIN: Duration = Duration::from_millis(5);
/// One unit of Bus Watchdog.
const WATCHDOG_UNIT: Duration = Duration::from_millis(20);

impl DynamixelConfig {
    /// The servos with default settings.
    pub fn new(servos: Vec<DxlServoConfig>) -> Self {
        Self {
            servos,
            baud: 4_000_000,
            return_delay_us: 0,
            loop_period: Duration::from_millis(1),
            reply_timeout: Duration::from_millis(100),
            tx_timeout: Duration::from_micros(500),
            max_bytes_per_read: 4096,
            bus_watchdog: WATCHDOG_UNIT,
        }
    }

    /// The bus time of one tick with these settings ([`bus_cycle`]).
    pub fn timing(&self) -> BusTiming {
        bus_cycle(self.baud, self.return_delay_us, self.servos.len())
    }

    /// A warning if one tick's traffic does not fit [`DynamixelConfig::loop_period`].
    pub fn timing_warning(&self) -> Option<TimingWarning> {
        let t = self.timing();
        (t.total > self.loop_period).then_some(TimingWarning::BusTooSlow {
            timing: t,
            period: self.loop_period,
            baud: self.baud,
            return_delay_us: self.return_delay_us,
            servos: self.servos.len(),
        })
    }
}

/// The wire time of one tick: SYNC_WRITE of Goal Current, SYNC_READ request, then per servo its
/// return delay and its status packet (10 data bytes), back to back. Stuffing and the host's
/// own latency are not included.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BusTiming {
    /// The SYNC_WRITE packet (`14 + 3n` bytes).
    pub sync_write: Duration,
    /// The SYNC_READ request (`14 + n` bytes).
    pub sync_read: Duration,
    /// `n` return delays.
    pub return_delays: Duration,
    /// `n` status packets of 21 bytes.
    pub status_packets: Duration,
    /// All of it.
    pub total: Duration,
}

/// The bus time of one tick for `servos` servos at `baud` with `return_delay_us` (module docs).
pub fn bus_cycle(baud: u32, return_delay_us: u16, servos: usize) -> BusTiming {
    let secs = |s: f64| Duration::try_from_secs_f64(s).unwrap_or(Duration::MAX);
    let sync_write = wire_time(INSTRUCTION_OVERHEAD + 4 + 3 * servos, baud);
    let sync_read = wire_time(INSTRUCTION_OVERHEAD + 4 + servos, baud);
    let status = servos as f64 * wire_time(STATUS_OVERHEAD + usize::from(FEEDBACK_LEN), baud);
    // The servo counts its delay in 2 µs units.
    let delays = servos as f64 * f64::from(return_delay_us / 2 * 2) * 1e-6;
    BusTiming {
        sync_write: secs(sync_write),
        sync_read: secs(sync_read),
        return_delays: secs(delays),
        status_packets: secs(status),
        total: secs(sync_write + sync_read + delays + status),
    }
}

/// Something that will keep the loop from its rate, found when the driver was made.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum TimingWarning {
    /// One tick's bus traffic takes longer than the loop period.
    BusTooSlow {
        /// The arithmetic.
        timing: BusTiming,
        /// The period.
        period: Duration,
        /// Baud rate.
        baud: u32,
        /// Return delay, µs.
        return_delay_us: u16,
        /// Servos.
        servos: usize,
    },
    /// The USB serial adapter batches input for this long (FTDI default 16 ms; U2D2 is FTDI).
    UsbLatencyTimer {
        /// The sysfs file; write 1 to it.
        path: String,
        /// Its value, ms.
        ms: u32,
    },
}

impl fmt::Display for TimingWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BusTooSlow {
                timing,
                period,
                baud,
                return_delay_us,
                servos,
            } => write!(
                f,
                "DYNAMIXEL bus: one tick needs {:.0} us at {baud} baud with {servos} servos and a {return_delay_us} \
                 us return delay (SYNC_WRITE {:.0} + SYNC_READ {:.0} + delays {:.0} + status {:.0} us), more than \
                 the {:.0} us period; raise the baud rate or lower the return delay",
                timing.total.as_secs_f64() * 1e6,
                timing.sync_write.as_secs_f64() * 1e6,
                timing.sync_read.as_secs_f64() * 1e6,
                timing.return_delays.as_secs_f64() * 1e6,
                timing.status_packets.as_secs_f64() * 1e6,
                period.as_secs_f64() * 1e6
            ),
            Self::UsbLatencyTimer { path, ms } => write!(
                f,
                "DYNAMIXEL bus: the USB adapter's latency timer is {ms} ms ({path}); replies will arrive in \
                 {ms} ms batches — `echo 1 > {path}`"
            ),
        }
    }
}

/// The baud rates a servo can be set to, for messages.
fn baud_rates() -> String {
    BAUD_RATES.map(|b| b.to_string()).join(", ")
}

/// Why a [`DynamixelConfig`] was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// A Bus Watchdog time the servos cannot be set to.
    #[error("DYNAMIXEL Bus Watchdog {ms} ms: must be 0 (off) or a multiple of 20 ms up to 2540 ms")]
    BadWatchdog {
        /// The time given, ms.
        ms: u128,
    },
    /// No servos.
    #[error("DYNAMIXEL driver configured without servos")]
    NoServos,
    /// More than [`MAX_SERVOS`].
    #[error("DYNAMIXEL driver configured with {count} servos, at most {MAX_SERVOS}")]
    TooManyServos {
        /// How many were given.
        count: usize,
    },
    /// An id above 252 (253–255 are header, broadcast and reserved).
    #[error("DYNAMIXEL servo `{servo}`: id {id} is not a device id (0..=252)")]
    BadId {
        /// The servo.
        servo: String,
        /// The id.
        id: u8,
    },
    /// Two servos share an id.
    #[error("DYNAMIXEL servo `{servo}`: id {id} is already used by `{other}`")]
    DuplicateId {
        /// The later servo.
        servo: String,
        /// The earlier one.
        other: String,
        /// The id.
        id: u8,
    },
    /// A unit or constant that must be positive and finite is not.
    #[error("DYNAMIXEL servo `{servo}`: {field} {value} must be positive")]
    NotPositive {
        /// The servo.
        servo: String,
        /// The field, e.g. `torque_constant`.
        field: &'static str,
        /// The value given.
        value: f64,
    },
    /// `offset_rad` is NaN or infinite.
    #[error("DYNAMIXEL servo `{servo}`: offset {offset} rad is not finite")]
    NonFiniteOffset {
        /// The servo.
        servo: String,
        /// The offset given.
        offset: f64,
    },
    /// A baud rate no DYNAMIXEL servo can be set to ([`BAUD_RATES`]).
    #[error(
        "DYNAMIXEL bus: baud rate {baud} is not one a servo can be set to ({})",
        baud_rates()
    )]
    UnsupportedBaud {
        /// The rate given, bit/s.
        baud: u32,
    },
    /// Return delay beyond 508 µs (254 units).
    #[error("DYNAMIXEL bus: return delay {us} us exceeds 508 us (254 units of 2 us)")]
    ReturnDelay {
        /// The delay given, µs.
        us: u16,
    },
}

/// A driver error.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DynamixelError {
    /// The configuration is inconsistent (kind `Config`).
    #[error("{0}")]
    Config(#[source] ConfigError),
    /// The port failed; the kind is the port error's.
    #[error("DYNAMIXEL bus: {0}")]
    Port(#[source] TransportError),
    /// A servo did not answer a setup instruction within the reply timeout (kind `Timeout`).
    #[error("DYNAMIXEL servo `{servo}`: no status packet to {what} within {} ms", waited.as_millis())]
    NoReply {
        /// The servo.
        servo: Arc<str>,
        /// What was asked.
        what: &'static str,
        /// How long we waited.
        waited: Duration,
    },
    /// A servo answered a setup instruction with an error (kind from the error byte).
    #[error("DYNAMIXEL servo `{servo}`: {what} answered with {error} (error byte {:#04x})", error.0)]
    Status {
        /// The servo.
        servo: Arc<str>,
        /// What was asked.
        what: &'static str,
        /// Its error byte.
        error: StatusError,
    },
    /// The port kept refusing output for [`DynamixelConfig::tx_timeout`] (kind `Timeout`).
    #[error("DYNAMIXEL bus: the port did not take the output in time")]
    TransmitTimeout,
    /// One torque, or one reading slot, per servo (kind `InvalidCommand`).
    #[error("DYNAMIXEL driver: got {got} values for {expected} servos")]
    WrongLength {
        /// Servos.
        expected: usize,
        /// Length given.
        got: usize,
    },
}

impl DynamixelError {
    /// The kind (inherent, as [`crate::motor::Error::kind`]).
    pub fn kind(&self) -> ErrorKind {
        match self {
            Self::Config(_) => ErrorKind::Config,
            Self::Port(e) => e.kind(),
            Self::NoReply { .. } | Self::TransmitTimeout => ErrorKind::Timeout,
            Self::Status { error, .. } if error.alert() => ErrorKind::MotorFault,
            Self::Status { error, .. } => match error.number() {
                Some(ErrorNumber::Crc) => ErrorKind::Corrupt,
                Some(
                    ErrorNumber::DataRange
                    | ErrorNumber::DataLength
                    | ErrorNumber::DataLimit
                    | ErrorNumber::Access,
                ) => ErrorKind::InvalidCommand,
                _ => ErrorKind::Other,
            },
            Self::WrongLength { .. } => ErrorKind::InvalidCommand,
        }
    }
}

impl crate::motor::Error for DynamixelError {
    fn kind(&self) -> ErrorKind {
        DynamixelError::kind(self)
    }
}

/// Counters of a [`DynamixelActuators`], since it was made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DxlStats {
    /// Instruction packets written (a tick writes two).
    pub packets_tx: u64,
    /// Feedback status packets decoded and matched to a servo.
    pub replies: u64,
    /// Servos whose feedback had not arrived when the next SYNC_READ went out.
    pub missing_replies: u64,
    /// Packets dropped for a bad CRC.
    pub crc_errors: u64,
    /// Headers dropped for an impossible length.
    pub bad_lengths: u64,
    /// Bytes skipped between packets.
    pub garbage_bytes: u64,
    /// Packets lost to a damaged header, and runs of noise (see `ParserStats::resyncs`).
    pub resyncs: u64,
    /// Status packets from ids no servo has.
    pub unknown_ids: u64,
    /// Instruction packets received (an adapter that echoes the bus).
    pub echoes: u64,
    /// Status packets that are no feedback (late setup answers, wrong length).
    pub unexpected: u64,
    /// Status packets carrying an instruction error (no reading taken).
    pub status_errors: u64,
    /// Feedback with the alert bit set.
    pub alerts: u64,
    /// Torque commands beyond the current limit, sent clamped.
    pub current_clamps: u64,
    /// `command_torque` calls refused because earlier output was still pending.
    pub tx_timeouts: u64,
    /// `read` calls that stopped at `max_bytes_per_read` with bytes left.
    pub drain_limit_hits: u64,
    /// Ticks that cleared and re-armed the Bus Watchdog after a gap in the output (module docs).
    pub watchdog_rearms: u64,
}

/// One validated servo.
#[derive(Debug, Clone)]
struct Servo {
    name: Arc<str>,
    id: u8,
    sign: f64,
    offset: f64,
    /// Present Position at the last `set_zero`, counts.
    zero: i64,
    rad_per_count: f64,
    rad_s_per_unit: f64,
    nm_per_unit: f64,
    current_limit: i16,
    model_number: Option<u16>,
}

/// A status packet, copied out of the parser.
#[derive(Debug, Clone, Copy)]
struct Reply {
    id: u8,
    error: StatusError,
    len: usize,
    data: [u8; 16],
}

impl Reply {
    fn data(&self) -> &[u8] {
        self.data.get(..self.len).unwrap_or_default()
    }
}

/// N X-series servos on a DYNAMIXEL bus (module docs).
#[derive(Debug)]
pub struct DynamixelActuators<P> {
    /// The stream with its read buffer and a queue of instruction packets (the serial layer
    /// shared with SLCAN); errors name it (`"serial port /dev/ttyUSB0"`).
    port: SerialPort<P, READ_CHUNK, TX_CAPACITY>,
    servos: Vec<Servo>,
    /// `by_id[id]` is the servo's index + 1, 0 for none.
    by_id: [u8; 256],
    return_delay_units: u8,
    /// Bus Watchdog units (20 ms); 0: off.
    watchdog_units: u8,
    /// When the last instruction packet addressed to servo `i` (or broadcast) was queued: its
    /// Bus Watchdog clock, as far as the host can tell.
    last_instruction: [Option<Instant>; MAX_SERVOS],
    reply_timeout: Duration,
    tx_timeout: Duration,
    max_bytes_per_read: usize,
    parser: PacketParser<RX_CAPACITY>,
    /// Servos asked by the last SYNC_READ that have not answered yet.
    outstanding: u32,
    pending: Vec<Option<JointReading>>,
    stats: DxlStats,
    warnings: Vec<TimingWarning>,
}

impl DynamixelActuators<serialport::TTYPort> {
    /// Opens the serial port at `path` at `baud` (which replaces `config.baud`) with a zero
    /// timeout (serialport then only polls for readiness: a non-blocking port), and makes the
    /// driver. Sends nothing; call [`Actuators::enable`] next.
    ///
    /// # Errors
    /// [`DynamixelError::Config`] as [`DynamixelActuators::new`]; [`DynamixelError::Port`]
    /// naming the path if it cannot be opened.
    pub fn open(path: &str, baud: u32, mut config: DynamixelConfig) -> Result<Self, DynamixelError> {
        config.baud = baud;
        validate(&config).map_err(DynamixelError::Config)?;
        let port = serial::open(path, baud).map_err(DynamixelError::Port)?;
        let mut driver = Self::with_label(port, serial::label(path), config)?;
        if let Some(w) = usb_latency_warning(path) {
            driver.warnings.push(w);
        }
        Ok(driver)
    }
}

/// The FTDI latency timer of a `/dev/ttyUSB*` port, if above 1 ms.
fn usb_latency_warning(path: &str) -> Option<TimingWarning> {
    let real = std::fs::canonicalize(path).ok()?;
    let name = real.file_name()?.to_str()?;
    let sys = format!("/sys/bus/usb-serial/devices/{name}/latency_timer");
    let ms: u32 = std::fs::read_to_string(&sys).ok()?.trim().parse().ok()?;
    (ms > 1).then_some(TimingWarning::UsbLatencyTimer { path: sys, ms })
}

impl<P: Read + Write> DynamixelActuators<P> {
    /// The driver for `config`'s servos on an open, non-blocking `port` (a read with nothing
    /// to deliver returns `WouldBlock` or `TimedOut`). Sends nothing.
    ///
    /// # Errors
    /// [`DynamixelError::Config`] naming the servo: no servos, more than [`MAX_SERVOS`], an id
    /// above 252, a duplicate id, a torque constant or unit that is not positive, a non-finite
    /// offset; baud 0; a return delay above 508 µs.
    pub fn new(port: P, config: DynamixelConfig) -> Result<Self, DynamixelError> {
        Self::with_label(port, Arc::from("DYNAMIXEL port"), config)
    }

    /// As [`DynamixelActuators::new`], with the name errors give the port.
    ///
    /// # Errors
    /// As [`DynamixelActuators::new`].
    pub fn with_label(port: P, label: Arc<str>, config: DynamixelConfig) -> Result<Self, DynamixelError> {
        let servos = validate(&config).map_err(DynamixelError::Config)?;
        let mut by_id = [0u8; 256];
        for (i, s) in servos.iter().enumerate() {
            // At most 32 servos (validated), so `i + 1` fits a u8.
            by_id[usize::from(s.id)] = (i + 1) as u8;
        }
        Ok(Self {
            port: SerialPort::new(port, label),
            pending: vec![None; servos.len()],
            servos,
            by_id,
            return_delay_units: (config.return_delay_us / 2).min(254) as u8,
            // Validated: a whole number of units, at most 127.
            watchdog_units: (config.bus_watchdog.as_millis() / WATCHDOG_UNIT.as_millis()) as u8,
            last_instruction: [None; MAX_SERVOS],
            reply_timeout: config.reply_timeout,
            tx_timeout: config.tx_timeout,
            max_bytes_per_read: config.max_bytes_per_read.max(1),
            parser: PacketParser::new(),
            outstanding: 0,
            stats: DxlStats::default(),
            warnings: config.timing_warning().into_iter().collect(),
        })
    }

    /// The counters (the parser's CRC, length and garbage counts included).
    pub fn stats(&self) -> DxlStats {
        let p = self.parser.stats();
        DxlStats {
            crc_errors: p.crc_errors,
            bad_lengths: p.bad_lengths,
            garbage_bytes: p.garbage_bytes,
            resyncs: p.resyncs,
            ..self.stats
        }
    }

    /// What the configuration makes impossible or slow (empty when 1 kHz fits); print them.
    pub fn warnings(&self) -> &[TimingWarning] {
        &self.warnings
    }

    /// The name of servo `i`.
    pub fn name(&self, i: usize) -> Option<&str> {
        self.servos.get(i).map(|s| &*s.name)
    }

    /// The model number servo `i` answered the PING of `enable` with.
    pub fn model_number(&self, i: usize) -> Option<u16> {
        self.servos.get(i).and_then(|s| s.model_number)
    }

    /// The port.
    pub fn port(&self) -> &P {
        self.port.get_ref()
    }

    /// Gives the port back.
    pub fn into_port(self) -> P {
        self.port.into_inner()
    }

    /// Writes pending output; `Ok(true)` once none is left.
    fn write_pending(&mut self) -> Result<bool, DynamixelError> {
        self.port.write_pending().map_err(DynamixelError::Port)
    }

    /// Waits (spinning) at most `tx_timeout` for pending output to leave.
    fn flush_pending(&mut self) -> Result<(), DynamixelError> {
        let start = Instant::now();
        while !self.write_pending()? {
            if start.elapsed() >= self.tx_timeout {
                self.stats.tx_timeouts += 1;
                return Err(DynamixelError::TransmitTimeout);
            }
            core::hint::spin_loop();
        }
        Ok(())
    }

    /// Appends one instruction packet to the output buffer.
    fn queue(&mut self, id: u8, instruction: &Instruction<'_>) -> Result<(), DynamixelError> {
        // Only a packet beyond the buffer fails, and ours are far smaller.
        self.port
            .queue(|out| instruction.encode(id, out))
            .map_err(|_| DynamixelError::TransmitTimeout)?;
        self.stats.packets_tx += 1;
        let now = Some(Instant::now());
        match usize::from(self.by_id[usize::from(id)]).checked_sub(1) {
            _ if id == BROADCAST_ID => self.last_instruction = [now; MAX_SERVOS],
            Some(i) => self.last_instruction[i] = now,
            None => {}
        }
        Ok(())
    }

    /// The next status packet, reading at most `budget` more bytes; `None` when the port has
    /// nothing more now. Feedback is stored in `pending` on the way; other packets are counted.
    fn next_status(&mut self, budget: &mut usize) -> Result<Option<Reply>, DynamixelError> {
        loop {
            if let Some(r) = self.parser.next_packet() {
                let Ok(packet) = r else { continue };
                if !packet.is_status() {
                    self.stats.echoes += 1;
                    continue;
                }
                let Ok(status) = packet.status() else {
                    self.stats.unexpected += 1;
                    continue;
                };
                let mut reply = Reply {
                    id: status.id,
                    error: status.error,
                    len: status.data.len().min(16),
                    data: [0; 16],
                };
                reply.data[..reply.len].copy_from_slice(&status.data[..reply.len]);
                if status.data.len() > 16 {
                    reply.len = status.data.len();
                }
                return Ok(Some(reply));
            }
            if !self.port.unread().is_empty() {
                let n = self.parser.push(self.port.unread());
                self.port.consume(n);
                continue;
            }
            if *budget == 0 {
                self.stats.drain_limit_hits += 1;
                return Ok(None);
            }
            if !self.port.fill().map_err(DynamixelError::Port)? {
                return Ok(None);
            }
            *budget = budget.saturating_sub(self.port.unread().len());
        }
    }

    /// Stores a feedback reply; returns the servo's index if the reply was one.
    fn accept(&mut self, r: &Reply) -> Option<usize> {
        let Some(i) = usize::from(self.by_id[usize::from(r.id)]).checked_sub(1) else {
            self.stats.unknown_ids += 1;
            return None;
        };
        if r.error.number().is_some() {
            self.stats.status_errors += 1;
            return None;
        }
        let d = r.data();
        let (Some(c), Some(v), Some(p)) = (d.get(0..2), d.get(2..6), d.get(6..10)) else {
            self.stats.unexpected += 1;
            return None;
        };
        if d.len() != usize::from(FEEDBACK_LEN) {
            self.stats.unexpected += 1;
            return None;
        }
        let current = i16::from_le_bytes([c[0], c[1]]);
        let velocity = i32::from_le_bytes([v[0], v[1], v[2], v[3]]);
        let position = i32::from_le_bytes([p[0], p[1], p[2], p[3]]);
        let s = &self.servos[i];
        let fault = (!r.error.is_ok()).then_some(r.error.0);
        if fault.is_some() {
            self.stats.alerts += 1;
        }
        self.pending[i] = Some(JointReading {
            position: s.sign * (i64::from(position) - s.zero) as f64 * s.rad_per_count + s.offset,
            velocity: s.sign * f64::from(velocity) * s.rad_s_per_unit,
            torque: s.sign * f64::from(current) * s.nm_per_unit,
            temperature: None,
            fault,
        });
        self.outstanding &= !(1 << i);
        self.stats.replies += 1;
        Some(i)
    }

    /// Takes everything available (at most `max_bytes_per_read`) into `pending`.
    fn drain(&mut self) -> Result<(), DynamixelError> {
        let mut budget = self.max_bytes_per_read;
        while let Some(r) = self.next_status(&mut budget)? {
            self.accept(&r);
        }
        Ok(())
    }

    /// Sends `instruction` to servo `i` and waits for its status packet. Feedback and other
    /// packets that arrive meanwhile are handled as `read` would.
    fn transact(
        &mut self,
        i: usize,
        instruction: &Instruction<'_>,
        what: &'static str,
    ) -> Result<Reply, DynamixelError> {
        self.flush_pending()?;
        let id = self.servos[i].id;
        self.queue(id, instruction)?;
        self.flush_pending()?;
        let start = Instant::now();
        loop {
            let mut budget = usize::MAX;
            match self.next_status(&mut budget)? {
                // A 10-byte answer from this servo is late feedback, unless we asked for 10 bytes.
                Some(r)
                    if r.id == id
                        && (r.len != usize::from(FEEDBACK_LEN) || reads_feedback_len(instruction)) =>
                {
                    return match r.error.number() {
                        None => Ok(r),
                        Some(_) => Err(DynamixelError::Status {
                            servo: self.servos[i].name.clone(),
                            what,
                            error: r.error,
                        }),
                    };
                }
                Some(r) => {
                    self.accept(&r);
                }
                None => {
                    if start.elapsed() >= self.reply_timeout {
                        return Err(DynamixelError::NoReply {
                            servo: self.servos[i].name.clone(),
                            what,
                            waited: self.reply_timeout,
                        });
                    }
                    thread::sleep(REPLY_POLL);
                }
            }
        }
    }

    /// Reads servo `joint`'s Hardware Error Status (70): which errors its alert bit stands for
    /// ([`hardware_error::describe`]). A setup-style request that waits for the reply, not for
    /// the 1 ms loop.
    ///
    /// # Errors
    /// [`DynamixelError::NoReply`], [`DynamixelError::Status`], port errors.
    pub fn hardware_error_status(&mut self, joint: usize) -> Result<u8, DynamixelError> {
        let read = Instruction::Read {
            address: addr::HARDWARE_ERROR_STATUS,
            length: 1,
        };
        let r = self.transact(joint, &read, "READ Hardware Error Status")?;
        Ok(r.data().first().copied().unwrap_or(0))
    }

    fn write_item(
        &mut self,
        i: usize,
        address: u16,
        data: &[u8],
        what: &'static str,
    ) -> Result<(), DynamixelError> {
        self.transact(i, &Instruction::Write { address, data }, what)
            .map(|_| ())
    }

    /// The setup sequence of `enable` for servo `i`.
    fn enable_one(&mut self, i: usize) -> Result<(), DynamixelError> {
        let ping = self.transact(i, &Instruction::Ping, "PING")?;
        if let [lo, hi, ..] = *ping.data() {
            self.servos[i].model_number = Some(u16::from_le_bytes([lo, hi]));
        }
        self.write_item(i, addr::TORQUE_ENABLE, &[0], "Torque Enable 0")?;
        // A watchdog tripped in an earlier run keeps the goal items read-only until cleared.
        self.write_item(i, addr::BUS_WATCHDOG, &[0], "Bus Watchdog 0")?;
        let delay = self.return_delay_units;
        self.write_item(i, addr::RETURN_DELAY_TIME, &[delay], "Return Delay Time")?;
        self.write_item(
            i,
            addr::OPERATING_MODE,
            &[CURRENT_CONTROL_MODE],
            "Operating Mode 0",
        )?;
        self.write_item(i, addr::GOAL_CURRENT, &0i16.to_le_bytes(), "Goal Current 0")?;
        self.write_item(i, addr::TORQUE_ENABLE, &[1], "Torque Enable 1")
    }

    /// Whether the gap since the last instruction may have tripped the servos' Bus Watchdog.
    fn watchdog_may_have_tripped(&self) -> bool {
        if self.watchdog_units == 0 {
            return false;
        }
        let set = WATCHDOG_UNIT * u32::from(self.watchdog_units);
        let margin = WATCHDOG_MARGIN.min(set / 4);
        let now = Instant::now();
        self.last_instruction[..self.servos.len()]
            .iter()
            .any(|t| t.is_none_or(|t| now.saturating_duration_since(t) + margin >= set))
    }

    /// Queues a SYNC_WRITE of one byte at `address` to every servo.
    fn queue_byte_to_all(&mut self, address: u16, value: u8) -> Result<(), DynamixelError> {
        let mut records = [0u8; 2 * MAX_SERVOS];
        let mut n = 0;
        for s in &self.servos {
            records[n..n + 2].copy_from_slice(&[s.id, value]);
            n += 2;
        }
        // Whole 2-byte records by construction.
        let data = SyncWriteData::new(1, &records[..n]).ok_or(DynamixelError::TransmitTimeout)?;
        self.queue(BROADCAST_ID, &Instruction::SyncWrite { address, data })
    }

    fn all(&self) -> u32 {
        // At most 32 servos (validated).
        u32::MAX >> (32 - self.servos.len() as u32)
    }

    /// Queues a SYNC_WRITE of Goal Current; `raw[i]` for servo `i`.
    fn queue_goal_currents(&mut self, raw: impl Iterator<Item = i16>) -> Result<(), DynamixelError> {
        let mut records = [0u8; 3 * MAX_SERVOS];
        let mut n = 0;
        for (s, r) in self.servos.iter().zip(raw) {
            let [lo, hi] = r.to_le_bytes();
            records[n..n + 3].copy_from_slice(&[s.id, lo, hi]);
            n += 3;
        }
        // Whole 3-byte records by construction.
        let data = SyncWriteData::new(2, &records[..n]).ok_or(DynamixelError::TransmitTimeout)?;
        self.queue(
            BROADCAST_ID,
            &Instruction::SyncWrite {
                address: addr::GOAL_CURRENT,
                data,
            },
        )
    }
}

/// Whether `instruction` is a READ whose answer has the size of feedback.
fn reads_feedback_len(instruction: &Instruction<'_>) -> bool {
    matches!(instruction, Instruction::Read { length, .. } if *length == FEEDBACK_LEN)
}

/// Checks `config` and builds the servos.
fn validate(config: &DynamixelConfig) -> Result<Vec<Servo>, ConfigError> {
    let n = config.servos.len();
    if n == 0 {
        return Err(ConfigError::NoServos);
    }
    if n > MAX_SERVOS {
        return Err(ConfigError::TooManyServos { count: n });
    }
    let w = config.bus_watchdog;
    if !w.as_nanos().is_multiple_of(WATCHDOG_UNIT.as_nanos()) || w > WATCHDOG_UNIT * 127 {
        return Err(ConfigError::BadWatchdog { ms: w.as_millis() });
    }
    if !BAUD_RATES.contains(&config.baud) {
        return Err(ConfigError::UnsupportedBaud { baud: config.baud });
    }
    if config.return_delay_us > 508 {
        return Err(ConfigError::ReturnDelay {
            us: config.return_delay_us,
        });
    }
    let mut servos = Vec::with_capacity(n);
    for (i, s) in config.servos.iter().enumerate() {
        if s.id > MAX_ID {
            return Err(ConfigError::BadId {
                servo: s.name.clone(),
                id: s.id,
            });
        }
        if let Some(other) = config.servos[..i].iter().find(|o| o.id == s.id) {
            return Err(ConfigError::DuplicateId {
                servo: s.name.clone(),
                other: other.name.clone(),
                id: s.id,
            });
        }
        let u = &s.units;
        for (field, value) in [
            ("torque_constant", u.torque_constant),
            ("current_unit_ma", u.current_unit_ma),
            ("velocity_unit_rpm", u.velocity_unit_rpm),
            ("counts_per_rev", f64::from(u.counts_per_rev)),
            ("current_limit", f64::from(u.current_limit)),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ConfigError::NotPositive {
                    servo: s.name.clone(),
                    field,
                    value,
                });
            }
        }
        if !s.offset_rad.is_finite() {
            return Err(ConfigError::NonFiniteOffset {
                servo: s.name.clone(),
                offset: s.offset_rad,
            });
        }
        servos.push(Servo {
            name: Arc::from(s.name.as_str()),
            id: s.id,
            sign: s.direction.sign(),
            offset: s.offset_rad,
            zero: 0,
            rad_per_count: TAU / f64::from(u.counts_per_rev),
            rad_s_per_unit: u.velocity_unit_rpm * TAU / 60.0,
            nm_per_unit: u.current_unit_ma * 1e-3 * u.torque_constant,
            // The register is a signed 16-bit item.
            current_limit: i16::try_from(u.current_limit).unwrap_or(i16::MAX),
            model_number: None,
        });
    }
    Ok(servos)
}

impl<P: Read + Write> ErrorType for DynamixelActuators<P> {
    type Error = DynamixelError;
}

impl<P: Read + Write> Actuators for DynamixelActuators<P> {
    fn len(&self) -> usize {
        self.servos.len()
    }

    /// The setup sequence (module docs) for every servo; stale input is collected first (the
    /// next `read` reports feedback in it).
    ///
    /// # Errors
    /// [`DynamixelError::NoReply`], [`DynamixelError::Status`] naming the servo and the step;
    /// port errors. Every servo is tried before the first error is returned; call `disable`
    /// after an error.
    fn enable(&mut self) -> Result<(), Self::Error> {
        let mut first = self.drain().err();
        for i in 0..self.servos.len() {
            if let Err(e) = self.enable_one(i) {
                first.get_or_insert(e);
            }
        }
        // Armed once all are enabled, so that none trips while the next ones are set up.
        if self.watchdog_units > 0 && first.is_none() {
            let units = self.watchdog_units;
            for i in 0..self.servos.len() {
                if let Err(e) = self.write_item(i, addr::BUS_WATCHDOG, &[units], "Bus Watchdog") {
                    first.get_or_insert(e);
                }
            }
        }
        self.outstanding = 0;
        first.map_or(Ok(()), Err)
    }

    /// Zero current to all (SYNC_WRITE), then Torque Enable 0 to each, whatever fails.
    ///
    /// # Errors
    /// The first error met, after every servo was tried.
    fn disable(&mut self) -> Result<(), Self::Error> {
        let mut first = None;
        let zero = self.flush_pending().and_then(|()| {
            self.queue_goal_currents(core::iter::repeat(0))?;
            self.flush_pending()
        });
        if let Err(e) = zero {
            first.get_or_insert(e);
        }
        for i in 0..self.servos.len() {
            if let Err(e) = self.write_item(i, addr::TORQUE_ENABLE, &[0], "Torque Enable 0") {
                first.get_or_insert(e);
            }
            if self.watchdog_units > 0 {
                if let Err(e) = self.write_item(i, addr::BUS_WATCHDOG, &[0], "Bus Watchdog 0") {
                    first.get_or_insert(e);
                }
            }
        }
        first.map_or(Ok(()), Err)
    }

    /// Reads each Present Position and makes it the servo's zero: the joint then reads
    /// `offset_rad` in this pose.
    ///
    /// # Errors
    /// As [`Actuators::enable`].
    fn set_zero(&mut self) -> Result<(), Self::Error> {
        let mut first = self.drain().err();
        for i in 0..self.servos.len() {
            let read = Instruction::Read {
                address: addr::PRESENT_POSITION,
                length: 4,
            };
            match self.transact(i, &read, "READ Present Position") {
                Ok(r) => {
                    if let [a, b, c, d] = *r.data() {
                        self.servos[i].zero = i64::from(i32::from_le_bytes([a, b, c, d]));
                    }
                }
                Err(e) => {
                    first.get_or_insert(e);
                }
            }
        }
        first.map_or(Ok(()), Err)
    }

    /// One SYNC_WRITE of Goal Current (`i = s · τ / (unit · k_t)`, clamped to the current
    /// limit and counted), then one SYNC_READ request of the feedback. Real-time safe.
    ///
    /// # Errors
    /// [`DynamixelError::WrongLength`] (nothing sent); [`DynamixelError::TransmitTimeout`] if
    /// the previous output is still pending after `tx_timeout` (it stays queued, nothing new
    /// is sent); port errors.
    fn command_torque(&mut self, tau: &[Torque]) -> Result<(), Self::Error> {
        if tau.len() != self.servos.len() {
            return Err(DynamixelError::WrongLength {
                expected: self.servos.len(),
                got: tau.len(),
            });
        }
        self.flush_pending()?;
        let mut raw = [0i16; MAX_SERVOS];
        for ((r, s), t) in raw.iter_mut().zip(&self.servos).zip(tau) {
            let want = (s.sign * t.get() / s.nm_per_unit).round();
            let limit = f64::from(s.current_limit);
            if want.abs() > limit {
                self.stats.current_clamps += 1;
            }
            // Finite (Torque is) and clamped into the i16 range.
            *r = want.clamp(-limit, limit) as i16;
        }
        if self.watchdog_may_have_tripped() {
            // Clear (0), then arm again: the goal currents that follow are taken.
            let units = self.watchdog_units;
            self.queue_byte_to_all(addr::BUS_WATCHDOG, 0)?;
            self.queue_byte_to_all(addr::BUS_WATCHDOG, units)?;
            self.stats.watchdog_rearms += 1;
        }
        self.queue_goal_currents(raw.into_iter())?;
        let mut ids = [0u8; MAX_SERVOS];
        for (slot, s) in ids.iter_mut().zip(&self.servos) {
            *slot = s.id;
        }
        let n = self.servos.len();
        self.queue(
            BROADCAST_ID,
            &Instruction::SyncRead {
                address: addr::PRESENT_CURRENT,
                length: FEEDBACK_LEN,
                ids: &ids[..n],
            },
        )?;
        self.stats.missing_replies += u64::from(self.outstanding.count_ones());
        self.outstanding = self.all();
        // The output is ours now: a port that is merely full keeps the rest for next time.
        self.write_pending()?;
        Ok(())
    }

    /// A status error byte with the alert bit: reads Hardware Error Status (70) and names the
    /// errors.
    fn fault_detail(&mut self, joint: usize, code: u8) -> Option<String> {
        if code & 0x80 == 0 || joint >= self.servos.len() {
            return None;
        }
        self.outstanding = 0;
        Some(match self.hardware_error_status(joint) {
            Ok(status) => format!("a hardware error: {}", hardware_error::describe(status)),
            Err(e) => format!("a hardware error (alert bit), Hardware Error Status unreadable: {e}"),
        })
    }

    /// Takes the status packets that have arrived (at most `max_bytes_per_read` bytes) and
    /// reports the newest feedback of each servo. Real-time safe.
    ///
    /// # Errors
    /// [`DynamixelError::WrongLength`]; port errors (what was collected is kept).
    fn read(&mut self, out: &mut [JointReading]) -> Result<Fresh, Self::Error> {
        if out.len() != self.servos.len() {
            return Err(DynamixelError::WrongLength {
                expected: self.servos.len(),
                got: out.len(),
            });
        }
        self.write_pending()?;
        self.drain()?;
        Ok(Fresh::take(&mut self.pending, out))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hardware_error_status_is_named_bit_by_bit() {
        use hardware_error::*;
        assert_eq!(
            describe(OVERHEATING | OVERLOAD),
            "overheating error + overload error (Hardware Error Status 0x24)"
        );
        assert_eq!(
            describe(INPUT_VOLTAGE),
            "input voltage error (Hardware Error Status 0x01)"
        );
        assert_eq!(describe(0x02), "undefined bits (Hardware Error Status 0x02)");
        assert_eq!(describe(0), "no error recorded (Hardware Error Status 0x00)");
        // The e-manual's five bits, and no other.
        assert_eq!(ALL, 0b0011_1101);
    }
    use crate::protocol::dynamixel::{inst, PacketWriter, Status};
    use std::collections::VecDeque;
    use std::io;

    /// A packet built by hand (an instruction where a status is expected).
    fn raw_packet(out: &mut [u8], id: u8, code: u8, params: &[u8]) -> usize {
        let mut w = PacketWriter::new(out, id, code).unwrap();
        w.push(params);
        w.finish().unwrap()
    }

    /// A scripted port: `input` is handed out one chunk per read; writes are recorded.
    #[derive(Debug, Default)]
    struct Script {
        input: VecDeque<Vec<u8>>,
        output: Vec<u8>,
    }

    impl Read for Script {
        fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
            match self.input.pop_front() {
                Some(mut c) => {
                    let n = c.len().min(buf.len());
                    buf[..n].copy_from_slice(&c[..n]);
                    if n < c.len() {
                        c.drain(..n);
                        self.input.push_front(c);
                    }
                    Ok(n)
                }
                None => Err(io::ErrorKind::TimedOut.into()),
            }
        }
    }

    impl Write for Script {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            self.output.extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    fn config(ids: &[u8]) -> DynamixelConfig {
        DynamixelConfig::new(
            ids.iter()
                .enumerate()
                .map(|(i, &id)| DxlServoConfig::new(format!("s{i}"), id, XSeriesUnits::XM430_W350))
                .collect(),
        )
    }

    fn feedback(id: u8, err: u8, current: i16, velocity: i32, position: i32) -> Vec<u8> {
        let mut d = Vec::new();
        d.extend(current.to_le_bytes());
        d.extend(velocity.to_le_bytes());
        d.extend(position.to_le_bytes());
        let mut buf = [0u8; 64];
        let n = Status {
            id,
            error: StatusError(err),
            data: &d,
        }
        .encode(&mut buf)
        .unwrap();
        buf[..n].to_vec()
    }

    #[test]
    fn validation_names_the_servo() {
        assert!(validate(&config(&[1, 2, 3])).is_ok());
        assert_eq!(validate(&config(&[])).unwrap_err(), ConfigError::NoServos);
        let e = validate(&config(&[1, 2, 1])).unwrap_err();
        assert_eq!(
            e.to_string(),
            "DYNAMIXEL servo `s2`: id 1 is already used by `s0`"
        );
        let e = validate(&config(&[1, 253])).unwrap_err();
        assert_eq!(
            e,
            ConfigError::BadId {
                servo: "s1".into(),
                id: 253
            }
        );
        for kt in [0.0, -1.0, f64::NAN] {
            let mut c = config(&[1, 2]);
            c.servos[1].units.torque_constant = kt;
            let e = validate(&c).unwrap_err();
            assert!(
                e.to_string().starts_with("DYNAMIXEL servo `s1`: torque_constant"),
                "{e}"
            );
        }
        let mut c = config(&[1]);
        c.servos[0].offset_rad = f64::INFINITY;
        assert!(matches!(validate(&c), Err(ConfigError::NonFiniteOffset { .. })));
        let mut c = config(&[1]);
        c.return_delay_us = 510;
        assert_eq!(validate(&c).unwrap_err(), ConfigError::ReturnDelay { us: 510 });
        c.return_delay_us = 508;
        for baud in [0, 400_000, 4_000_001] {
            c.baud = baud;
            assert_eq!(validate(&c).unwrap_err(), ConfigError::UnsupportedBaud { baud });
        }
        c.baud = 1_000_000;
        assert!(validate(&c).is_ok());
        let many: Vec<u8> = (1..=33).collect();
        assert!(matches!(
            validate(&config(&many)),
            Err(ConfigError::TooManyServos { count: 33 })
        ));
        let e = DynamixelActuators::new(Script::default(), config(&[])).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Config);
    }

    #[test]
    fn bus_timing_arithmetic() {
        // 4 Mbaud: 2.5 us per byte. SYNC_WRITE 23 B, SYNC_READ 17 B, 3 x 21 B of status.
        let t = bus_cycle(4_000_000, 0, 3);
        assert_eq!(t.sync_write, Duration::from_nanos(57_500));
        assert_eq!(t.sync_read, Duration::from_nanos(42_500));
        assert_eq!(t.status_packets, Duration::from_nanos(157_500));
        assert_eq!(t.total, Duration::from_nanos(257_500));
        let t = bus_cycle(4_000_000, 500, 3);
        assert_eq!(t.total, Duration::from_nanos(1_757_500));
        let t = bus_cycle(1_000_000, 0, 3);
        assert_eq!(t.total, Duration::from_micros(1030));
        let mut c = config(&[1, 2, 3]);
        assert!(c.timing_warning().is_none());
        c.baud = 1_000_000;
        let w = c.timing_warning().unwrap();
        assert!(w.to_string().contains("needs 1030 us at 1000000 baud"), "{w}");
        c.baud = 3_000_000;
        c.return_delay_us = 250;
        assert!(c.timing_warning().is_some());
        let d = DynamixelActuators::new(Script::default(), c).unwrap();
        assert_eq!(d.warnings().len(), 1);
    }

    /// The instructions one `command_torque` wrote, as (instruction, address, records).
    fn ticks_packets(d: &mut DynamixelActuators<Script>) -> Vec<(u8, Vec<u8>)> {
        let mut p = PacketParser::<256>::new();
        p.push(&std::mem::take(&mut d.port.get_mut().output));
        let mut got = Vec::new();
        while let Some(Ok(pk)) = p.next_packet() {
            got.push((pk.instruction, pk.params.to_vec()));
        }
        got
    }

    /// After a gap within `WATCHDOG_MARGIN` of the Bus Watchdog time (the servos may have
    /// stopped, their goal items read-only), the tick clears and re-arms the watchdog before its
    /// goal currents; on time it sends only the goal currents and the feedback request.
    #[test]
    fn a_gap_in_the_output_rearms_the_bus_watchdog() {
        let tau = [Torque::ZERO; 3];
        let rearm = |units: u8| {
            vec![
                (inst::SYNC_WRITE, vec![98, 0, 1, 0, 1, 0, 2, 0, 3, 0]),
                (inst::SYNC_WRITE, vec![98, 0, 1, 0, 1, units, 2, units, 3, units]),
            ]
        };
        // 2540 ms (127 units): no gap between two calls comes near it.
        let mut c = config(&[1, 2, 3]);
        c.bus_watchdog = Duration::from_millis(2540);
        let mut d = DynamixelActuators::new(Script::default(), c).unwrap();
        d.command_torque(&tau).unwrap();
        let first = ticks_packets(&mut d);
        assert_eq!(first.len(), 4, "nothing sent yet: the first tick arms it");
        assert_eq!(first[..2], rearm(127)[..]);
        assert_eq!(first[2].0, inst::SYNC_WRITE);
        assert_eq!(first[2].1[..2], [102, 0]);
        assert_eq!(first[3].0, inst::SYNC_READ);
        d.command_torque(&tau).unwrap();
        let next = ticks_packets(&mut d);
        assert_eq!(
            next.len(),
            2,
            "on time: goal currents and the feedback request only"
        );
        assert_eq!(d.stats().watchdog_rearms, 1);
        // 20 ms: a gap of 16 ms is within the 5 ms margin.
        let mut c = config(&[1, 2, 3]);
        c.bus_watchdog = Duration::from_millis(20);
        let mut d = DynamixelActuators::new(Script::default(), c).unwrap();
        d.command_torque(&tau).unwrap();
        ticks_packets(&mut d);
        std::thread::sleep(Duration::from_millis(16));
        d.command_torque(&tau).unwrap();
        let late = ticks_packets(&mut d);
        assert_eq!(late.len(), 4);
        assert_eq!(late[..2], rearm(1)[..]);
        assert_eq!(d.stats().watchdog_rearms, 2);
        // Each servo has its own clock: a request to servo 1 alone, 16 ms after the last tick,
        // feeds its watchdog only; the next tick re-arms for the other two.
        let mut c = config(&[1, 2, 3]);
        c.bus_watchdog = Duration::from_millis(20);
        c.reply_timeout = Duration::from_millis(1);
        let mut d = DynamixelActuators::new(Script::default(), c).unwrap();
        d.command_torque(&tau).unwrap();
        ticks_packets(&mut d);
        std::thread::sleep(Duration::from_millis(16));
        assert!(d.hardware_error_status(0).is_err(), "nothing answers the script");
        ticks_packets(&mut d);
        d.command_torque(&tau).unwrap();
        assert_eq!(ticks_packets(&mut d)[..2], rearm(1)[..]);
        // Times the servos cannot be set to are refused by name.
        for ms in [10, 30, 2560] {
            let mut c = config(&[1]);
            c.bus_watchdog = Duration::from_millis(ms);
            let e = DynamixelActuators::new(Script::default(), c).unwrap_err();
            assert!(e.to_string().contains("Bus Watchdog"), "{e}");
        }
    }

    #[test]
    fn a_tick_on_the_wire_and_its_feedback() {
        let mut c = config(&[1, 2, 3]);
        c.servos[1].direction = Direction::Negative;
        c.servos[2].offset_rad = 0.5;
        // The plain tick; the Bus Watchdog's part is `a_gap_in_the_output_rearms_the_bus_watchdog`.
        c.bus_watchdog = Duration::ZERO;
        let mut d = DynamixelActuators::new(Script::default(), c).unwrap();
        let kt_unit = XSeriesUnits::XM430_W350.torque_constant * 2.69e-3;
        let tau = [
            Torque::new(100.0 * kt_unit).unwrap(),
            Torque::new(-0.5).unwrap(),
            Torque::new(100.0).unwrap(),
        ];
        d.command_torque(&tau).unwrap();
        let (ok, bad) = {
            let mut p = PacketParser::<256>::new();
            p.push(&d.port().output);
            let mut ok = Vec::new();
            while let Some(Ok(pk)) = p.next_packet() {
                ok.push((pk.id, pk.instruction, pk.params.to_vec()));
            }
            (ok, p.stats().crc_errors)
        };
        assert_eq!(bad, 0);
        assert_eq!(ok.len(), 2);
        let i2 = (0.5 / kt_unit).round() as i16;
        let mut sw = vec![102, 0, 2, 0, 1, 100, 0, 2];
        sw.extend(i2.to_le_bytes());
        sw.push(3);
        sw.extend(1193i16.to_le_bytes());
        assert_eq!(ok[0], (BROADCAST_ID, inst::SYNC_WRITE, sw));
        assert_eq!(
            ok[1],
            (BROADCAST_ID, inst::SYNC_READ, vec![126, 0, 10, 0, 1, 2, 3])
        );
        assert_eq!(d.stats().current_clamps, 1);

        // Feedback: split, with garbage and a corrupted packet between.
        let mut bad = feedback(2, 0, -5, 10, 1024);
        bad[12] ^= 1;
        let mut port = Script::default();
        let a = feedback(1, 0, 100, 437, 2048);
        port.input.push_back(a[..7].to_vec());
        port.input.push_back([&a[7..], &[0x13, 0x37][..], &bad].concat());
        port.input.push_back(feedback(3, 0x80, 0, 0, -4096));
        port.input.push_back(feedback(9, 0, 0, 0, 0));
        *d.port.get_mut() = port;
        let mut out = [JointReading::default(); 3];
        let fresh = d.read(&mut out).unwrap();
        assert!(fresh.contains(0) && !fresh.contains(1) && fresh.contains(2));
        assert!((out[0].position - TAU * 0.5).abs() < 1e-12);
        assert!((out[0].velocity - 437.0 * 0.229 * TAU / 60.0).abs() < 1e-12);
        assert!((out[0].torque - 100.0 * kt_unit).abs() < 1e-12);
        assert!((out[2].position - (-TAU + 0.5)).abs() < 1e-12);
        assert_eq!(out[2].fault, Some(0x80));
        let s = d.stats();
        assert_eq!((s.replies, s.crc_errors, s.unknown_ids, s.alerts), (2, 1, 1, 1));
        assert!(s.garbage_bytes >= 2);
        // The next tick notices servo 2 never answered.
        d.command_torque(&[Torque::ZERO; 3]).unwrap();
        assert_eq!(d.stats().missing_replies, 1);
        assert!(matches!(
            d.command_torque(&[Torque::ZERO; 2]),
            Err(DynamixelError::WrongLength { expected: 3, got: 2 })
        ));
    }

    #[test]
    fn echoes_and_errors_are_counted() {
        let mut d = DynamixelActuators::new(Script::default(), config(&[1])).unwrap();
        let mut buf = [0u8; 64];
        let n = raw_packet(&mut buf, 1, inst::PING, &[]);
        d.port.get_mut().input.push_back(buf[..n].to_vec());
        d.port.get_mut().input.push_back(feedback(1, 0x07, 0, 0, 0));
        let mut out = [JointReading::default(); 1];
        assert_eq!(d.read(&mut out).unwrap(), Fresh(0));
        let s = d.stats();
        assert_eq!((s.echoes, s.status_errors), (1, 1));
        // Setup without an answer names the servo and the step.
        let mut c = config(&[7]);
        c.reply_timeout = Duration::from_millis(5);
        let mut d = DynamixelActuators::new(Script::default(), c).unwrap();
        let e = d.enable().unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Timeout);
        assert_eq!(
            e.to_string(),
            "DYNAMIXEL servo `s0`: no status packet to PING within 5 ms"
        );
        let e = DynamixelError::Status {
            servo: Arc::from("hip"),
            what: "Operating Mode 0",
            error: StatusError(0x07),
        };
        assert_eq!(e.kind(), ErrorKind::InvalidCommand);
        assert_eq!(
            e.to_string(),
            "DYNAMIXEL servo `hip`: Operating Mode 0 answered with access error (error byte 0x07)"
        );
    }
}
