//! MIT-mode motors on a CAN bus: [`MitActuators`] implements [`Actuators`] for N of them.
//!
//! # Bus traffic
//!
//! Motor `i` is commanded on CAN id `can_id` with the 8-byte payloads of
//! [`crate::protocol::mit`]; it answers every frame it receives (command or special) with a 6-
//! or 8-byte reply on the *host* id ([`MitConfig::host_id`], Katz's `CAN_MASTER`, 0 by
//! default), carrying its own id in `data[0]`. Replies are therefore matched by `data[0]`, not
//! by the CAN id, and frames on any other id (other nodes, echoes of our own commands) are
//! counted and ignored.
//!
//! # Joint coordinates
//!
//! With `s = direction.sign()` (±1) and `offset = offset_rad`, for each motor:
//!
//! - position: `q = s · p_motor + offset` — `offset` is the joint angle at the motor's encoder
//!   zero (after [`Actuators::set_zero`], the angle of the pose it was called in);
//! - velocity `q̇ = s · v_motor`, torque `τ = s · t_motor`;
//! - commands: `t_motor = s · τ`.
//!
//! # Timing
//!
//! [`Actuators::command_torque`] and [`Actuators::read`] are real-time safe: no allocation,
//! no sleeping; `read` drains at most [`MitConfig::max_frames_per_read`] frames, and a
//! transmit the bus refuses (`WouldBlock`) is retried by spinning for at most
//! [`MitConfig::tx_timeout`]. [`Actuators::enable`], [`Actuators::disable`] and
//! [`Actuators::set_zero`] wait for the motors' replies, polling (and sleeping 200 µs between
//! empty polls) for at most [`MitConfig::reply_timeout`]. Replies consumed while they wait are
//! not lost: the next `read` reports them.
//!
//! # Errors
//!
//! Bus errors are wrapped in [`MitError::Bus`] with the motor concerned and keep their
//! [`ErrorKind`] (a vanished SLCAN port stays `Disconnected`). Malformed replies, unknown motor
//! ids and foreign frames are never errors, only [`DriverStats`] counters: one bad frame must
//! not stop the loop. A fault a motor reports arrives in [`JointReading::fault`] from `read`
//! and as [`MitError::Fault`] from `enable`.

use core::fmt;
use std::sync::Arc;
use std::thread;
use std::time::{Duration, Instant};

use embedded_can::nb::Can;
use embedded_can::{Frame, Id, StandardId};

use crate::motor::{self, Actuators, ErrorKind, ErrorType, Fresh, JointReading, Torque};
use crate::protocol::mit::{MitCommand, MitFault, MitField, MitRanges, MitReply, SpecialCommand};

/// Most motors one driver handles: [`Fresh`] has 32 bits.
pub const MAX_MOTORS: usize = 32;

/// Sleep between empty polls while waiting for replies.
const REPLY_POLL: Duration = Duration::from_micros(200);

/// How long the bus must stay silent after the safe stop's last reply before the driver stops
/// reading: each motor answers every frame (the loop's last command, the zero torque and the
/// exit frame), and the first answer that ends [`Actuators::disable`]'s wait need not be the
/// last one on its way. A reply left unread is a fault left uncounted.
const SETTLE_QUIET: Duration = Duration::from_millis(1);

/// Which way a motor turns relative to its joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Direction {
    /// Motor and joint agree (`+1`).
    #[default]
    Positive,
    /// The motor is mounted the other way round (`-1`).
    Negative,
}

impl Direction {
    /// `+1.0` or `-1.0`.
    pub const fn sign(self) -> f64 {
        match self {
            Self::Positive => 1.0,
            Self::Negative => -1.0,
        }
    }

    /// The direction for `+1` or `-1`; `None` for anything else.
    pub const fn from_sign(sign: i8) -> Option<Self> {
        match sign {
            1 => Some(Self::Positive),
            -1 => Some(Self::Negative),
            _ => None,
        }
    }
}

/// One motor: how to address it and how its readings map to its joint (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct MitMotorConfig {
    /// For messages and logs (`"hip"`, see [`crate::robot::JOINT_NAMES`]).
    pub name: String,
    /// The driver's CAN id, 1..=255 (0 is the usual host id and never a motor's).
    pub can_id: u8,
    /// The driver firmware's field ranges; they must match the firmware exactly.
    pub ranges: MitRanges,
    /// Motor sense relative to the joint.
    pub direction: Direction,
    /// Joint angle at the motor's encoder zero, rad.
    pub offset_rad: f64,
}

impl MitMotorConfig {
    /// A motor with [`Direction::Positive`] and no offset.
    pub fn new(name: impl Into<String>, can_id: u8, ranges: MitRanges) -> Self {
        Self {
            name: name.into(),
            can_id,
            ranges,
            direction: Direction::Positive,
            offset_rad: 0.0,
        }
    }
}

/// The driver's configuration: the motors in joint order, plus bus-level settings.
#[derive(Debug, Clone, PartialEq)]
pub struct MitConfig {
    /// Joint `i` is `motors[i]`.
    pub motors: Vec<MitMotorConfig>,
    /// The CAN id the motors send their replies on. Default 0.
    pub host_id: u8,
    /// How long `enable`, `disable` and `set_zero` wait for replies. Default 100 ms.
    pub reply_timeout: Duration,
    /// How long a transmit the bus refuses with `WouldBlock` is retried. Default 500 µs.
    pub tx_timeout: Duration,
    /// Most frames one `read` takes off the bus, so a flooded bus cannot stall the loop.
    /// Default 256.
    pub max_frames_per_read: usize,
}

impl MitConfig {
    /// The motors with default settings.
    pub fn new(motors: Vec<MitMotorConfig>) -> Self {
        Self {
            motors,
            host_id: 0,
            reply_timeout: Duration::from_millis(100),
            tx_timeout: Duration::from_micros(500),
            max_frames_per_read: 256,
        }
    }
}

/// Why a [`MitConfig`] was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// No motors.
    #[error("MIT driver configured without motors")]
    NoMotors,
    /// More than [`MAX_MOTORS`].
    #[error("MIT driver configured with {count} motors, at most {MAX_MOTORS}")]
    TooManyMotors {
        /// How many were given.
        count: usize,
    },
    /// CAN id 0.
    #[error("MIT motor `{motor}`: CAN id 0 is not a motor id")]
    ZeroId {
        /// The motor.
        motor: String,
    },
    /// Two motors share a CAN id.
    #[error("MIT motor `{motor}`: CAN id {can_id} is already used by `{other}`")]
    DuplicateId {
        /// The later motor.
        motor: String,
        /// The earlier one with the same id.
        other: String,
        /// The id.
        can_id: u8,
    },
    /// A motor's id equals the host id, so its commands would look like replies.
    #[error("MIT motor `{motor}`: CAN id {can_id} is the host id replies come on")]
    HostIdClash {
        /// The motor.
        motor: String,
        /// The id.
        can_id: u8,
    },
    /// `offset_rad` is NaN or infinite.
    #[error("MIT motor `{motor}`: offset {offset} rad is not finite")]
    NonFiniteOffset {
        /// The motor.
        motor: String,
        /// The offset given.
        offset: f64,
    },
}

/// A driver error; `E` is the bus's error.
#[derive(Debug)]
#[non_exhaustive]
pub enum MitError<E> {
    /// The configuration is inconsistent (kind `Config`).
    Config(ConfigError),
    /// The bus failed; the kind is the bus error's.
    Bus {
        /// The motor being addressed, if any (a failed `receive` concerns none).
        motor: Option<Arc<str>>,
        /// The bus error.
        source: E,
    },
    /// The bus kept refusing a frame for [`MitConfig::tx_timeout`] (kind `Timeout`).
    TransmitTimeout {
        /// The motor the frame was for.
        motor: Arc<str>,
    },
    /// Motors did not answer a mode frame within [`MitConfig::reply_timeout`] (kind `Timeout`).
    NoReply {
        /// The frame sent.
        command: SpecialCommand,
        /// The silent motors, in joint order.
        motors: Vec<Arc<str>>,
        /// How long we waited.
        waited: Duration,
    },
    /// A motor reported a fault while being enabled (kind `MotorFault`).
    Fault {
        /// The motor.
        motor: Arc<str>,
        /// Its fault.
        fault: MitFault,
    },
    /// A slice of the wrong length: one torque, or one reading slot, per motor (kind
    /// `InvalidCommand`).
    WrongLength {
        /// Motors.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// The bus's frame type refused a standard 8-byte frame (kind `InvalidCommand`).
    InvalidFrame {
        /// The motor.
        motor: Arc<str>,
    },
}

impl<E: motor::Error> MitError<E> {
    /// The kind (inherent, as [`motor::Error::kind`]).
    pub fn kind(&self) -> ErrorKind {
        match self {
            Self::Config(_) => ErrorKind::Config,
            Self::Bus { source, .. } => source.kind(),
            Self::TransmitTimeout { .. } | Self::NoReply { .. } => ErrorKind::Timeout,
            Self::Fault { .. } => ErrorKind::MotorFault,
            Self::WrongLength { .. } | Self::InvalidFrame { .. } => ErrorKind::InvalidCommand,
        }
    }
}

impl<E: fmt::Display> fmt::Display for MitError<E> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Config(e) => write!(f, "{e}"),
            Self::Bus {
                motor: Some(motor),
                source,
            } => write!(f, "MIT motor `{motor}`: {source}"),
            Self::Bus { motor: None, source } => write!(f, "MIT bus: {source}"),
            Self::TransmitTimeout { motor } => {
                write!(f, "MIT motor `{motor}`: the bus did not take the frame in time")
            }
            Self::NoReply {
                command,
                motors,
                waited,
            } => {
                write!(f, "MIT {command}: no reply from ")?;
                for (i, m) in motors.iter().enumerate() {
                    if i > 0 {
                        f.write_str(", ")?;
                    }
                    write!(f, "`{m}`")?;
                }
                write!(f, " within {} ms", waited.as_millis())
            }
            Self::Fault { motor, fault } => {
                write!(f, "MIT motor `{motor}` reports {fault} (code {})", fault.code())
            }
            Self::WrongLength { expected, got } => {
                write!(f, "MIT driver: got {got} values for {expected} motors")
            }
            Self::InvalidFrame { motor } => {
                write!(
                    f,
                    "MIT motor `{motor}`: the bus's frame type refused an 8-byte frame"
                )
            }
        }
    }
}

impl<E: std::error::Error + 'static> std::error::Error for MitError<E> {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Config(e) => Some(e),
            Self::Bus { source, .. } => Some(source),
            Self::Fault { fault, .. } => Some(fault),
            _ => None,
        }
    }
}

impl<E: motor::Error> motor::Error for MitError<E> {
    fn kind(&self) -> ErrorKind {
        MitError::kind(self)
    }
}

/// Counters of a [`MitActuators`], since it was made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DriverStats {
    /// Frames the bus accepted.
    pub frames_tx: u64,
    /// Replies decoded and matched to a motor.
    pub replies: u64,
    /// Torque commands beyond the motor's range, sent clamped to it.
    pub torque_clamps: u64,
    /// Replies on the host id whose `data[0]` is no configured motor.
    pub unknown_ids: u64,
    /// Frames on the host id that are no reply (empty, or neither 6 nor 8 bytes).
    pub malformed: u64,
    /// Frames on other ids, remote frames: other nodes' traffic, ignored.
    pub other_frames: u64,
    /// Replies carrying a non-zero error code.
    pub faults: u64,
    /// Pending frames the bus displaced to send ours (`transmit` returned `Some`); they are
    /// dropped, since a newer command follows within a tick.
    pub displaced: u64,
    /// `read` calls that stopped at [`MitConfig::max_frames_per_read`] with frames left.
    pub drain_limit_hits: u64,
}

/// One validated motor.
#[derive(Debug, Clone)]
struct Motor {
    name: Arc<str>,
    id: StandardId,
    ranges: MitRanges,
    sign: f64,
    offset: f64,
}

/// N MIT-mode motors over a CAN bus `B` (module docs).
#[derive(Debug)]
pub struct MitActuators<B> {
    bus: B,
    motors: Vec<Motor>,
    /// `by_id[can_id]` is the motor's index + 1, 0 for none.
    by_id: [u8; 256],
    host_id: StandardId,
    reply_timeout: Duration,
    tx_timeout: Duration,
    max_frames_per_read: usize,
    /// Readings received but not yet handed out by `read`, per motor.
    pending: Vec<Option<JointReading>>,
    stats: DriverStats,
}

impl<B> MitActuators<B>
where
    B: Can,
    B::Error: motor::Error,
{
    /// The driver for `config`'s motors on `bus`. Sends nothing; call
    /// [`Actuators::enable`] next.
    ///
    /// # Errors
    ///
    /// [`MitError::Config`] naming the motor: no motors, more than [`MAX_MOTORS`], id 0, a
    /// duplicate id, an id equal to the host id, a non-finite offset.
    pub fn new(bus: B, config: MitConfig) -> Result<Self, MitError<B::Error>> {
        let motors = validate(&config).map_err(MitError::Config)?;
        let mut by_id = [0u8; 256];
        for (i, m) in config.motors.iter().enumerate() {
            // `validate` capped the count at 32, so `i + 1` fits a u8.
            by_id[usize::from(m.can_id)] = (i + 1) as u8;
        }
        Ok(Self {
            bus,
            pending: vec![None; motors.len()],
            motors,
            by_id,
            host_id: StandardId::new(u16::from(config.host_id)).unwrap_or(StandardId::ZERO),
            reply_timeout: config.reply_timeout,
            tx_timeout: config.tx_timeout,
            max_frames_per_read: config.max_frames_per_read.max(1),
            stats: DriverStats::default(),
        })
    }

    /// The counters.
    pub fn stats(&self) -> DriverStats {
        self.stats
    }

    /// The name of motor `i`.
    pub fn name(&self, i: usize) -> Option<&str> {
        self.motors.get(i).map(|m| &*m.name)
    }

    /// The bus.
    pub fn bus(&self) -> &B {
        &self.bus
    }

    /// The bus, mutably (frames taken from it directly are not seen by the driver).
    pub fn bus_mut(&mut self) -> &mut B {
        &mut self.bus
    }

    /// Gives the bus back.
    pub fn into_bus(self) -> B {
        self.bus
    }

    /// Sends `data` to motor `i`, retrying a `WouldBlock` for at most `tx_timeout`.
    fn send(&mut self, i: usize, data: &[u8; 8]) -> Result<(), MitError<B::Error>> {
        let motor = &self.motors[i];
        let frame = B::Frame::new(motor.id, data).ok_or_else(|| MitError::InvalidFrame {
            motor: motor.name.clone(),
        })?;
        // The clock is read only once the bus has refused, keeping the common path cheap.
        let mut deadline = None;
        loop {
            match self.bus.transmit(&frame) {
                Ok(displaced) => {
                    self.stats.frames_tx += 1;
                    if displaced.is_some() {
                        self.stats.displaced += 1;
                    }
                    return Ok(());
                }
                Err(nb::Error::WouldBlock) => {
                    let now = Instant::now();
                    let deadline = *deadline.get_or_insert(now + self.tx_timeout);
                    if now >= deadline {
                        return Err(MitError::TransmitTimeout {
                            motor: self.motors[i].name.clone(),
                        });
                    }
                    std::hint::spin_loop();
                }
                Err(nb::Error::Other(source)) => {
                    return Err(MitError::Bus {
                        motor: Some(self.motors[i].name.clone()),
                        source,
                    })
                }
            }
        }
    }

    /// Sends `special` to every motor in `targets` (a bit mask), then waits for a reply from each
    /// motor it reached. Tries every motor; returns the first error.
    fn special(&mut self, special: SpecialCommand, targets: u32) -> Result<u32, MitError<B::Error>> {
        let mut first_error = None;
        let mut waiting = 0u32;
        for i in 0..self.motors.len() {
            if targets & (1 << i) == 0 {
                continue;
            }
            match self.send(i, &special.bytes()) {
                Ok(()) => waiting |= 1 << i,
                Err(e) => {
                    first_error.get_or_insert(e);
                }
            }
        }
        let answered = self.await_replies(waiting, special);
        match (first_error, answered) {
            (Some(e), _) | (None, Err(e)) => Err(e),
            (None, Ok(answered)) => Ok(answered),
        }
    }

    /// Polls the bus until every motor in `waiting` has replied, or the reply timeout.
    /// Returns the motors that replied.
    fn await_replies(
        &mut self,
        mut waiting: u32,
        command: SpecialCommand,
    ) -> Result<u32, MitError<B::Error>> {
        let start = Instant::now();
        let asked = waiting;
        while waiting != 0 {
            match self.bus.receive() {
                Ok(frame) => {
                    if let Some(i) = self.accept(&frame) {
                        waiting &= !(1 << i);
                    }
                }
                Err(nb::Error::WouldBlock) => {
                    if start.elapsed() >= self.reply_timeout {
                        let motors = (0..self.motors.len())
                            .filter(|i| waiting & (1 << i) != 0)
                            .map(|i| self.motors[i].name.clone())
                            .collect();
                        return Err(MitError::NoReply {
                            command,
                            motors,
                            waited: self.reply_timeout,
                        });
                    }
                    thread::sleep(REPLY_POLL);
                }
                Err(nb::Error::Other(source)) => return Err(MitError::Bus { motor: None, source }),
            }
        }
        Ok(asked)
    }

    /// Reads until the bus has been silent for [`SETTLE_QUIET`], for at most
    /// [`MitConfig::reply_timeout`]: the replies still on their way after a wait ended on the
    /// first answer of each motor.
    fn settle(&mut self) -> Result<(), MitError<B::Error>> {
        let start = Instant::now();
        let mut last = start;
        loop {
            match self.bus.receive() {
                Ok(frame) => {
                    self.accept(&frame);
                    last = Instant::now();
                }
                Err(nb::Error::WouldBlock) => {
                    let now = Instant::now();
                    if now - last >= SETTLE_QUIET || now - start >= self.reply_timeout {
                        return Ok(());
                    }
                    thread::sleep(REPLY_POLL);
                }
                Err(nb::Error::Other(source)) => return Err(MitError::Bus { motor: None, source }),
            }
        }
    }

    /// Takes every frame now on the bus (at most `max_frames_per_read`) into `pending`.
    fn drain(&mut self) -> Result<(), MitError<B::Error>> {
        for _ in 0..self.max_frames_per_read {
            match self.bus.receive() {
                Ok(frame) => {
                    self.accept(&frame);
                }
                Err(nb::Error::WouldBlock) => return Ok(()),
                Err(nb::Error::Other(source)) => return Err(MitError::Bus { motor: None, source }),
            }
        }
        self.stats.drain_limit_hits += 1;
        Ok(())
    }

    /// Reads a frame as a reply; stores the reading and returns the motor's index if it is one.
    fn accept(&mut self, frame: &B::Frame) -> Option<usize> {
        if frame.is_remote_frame() || frame.id() != Id::Standard(self.host_id) {
            self.stats.other_frames += 1;
            return None;
        }
        let data = frame.data();
        let Some(&motor_id) = data.first() else {
            self.stats.malformed += 1;
            return None;
        };
        let Some(i) = usize::from(self.by_id[usize::from(motor_id)]).checked_sub(1) else {
            self.stats.unknown_ids += 1;
            return None;
        };
        let motor = &self.motors[i];
        let Ok(reply) = MitReply::decode(data, &motor.ranges) else {
            self.stats.malformed += 1;
            return None;
        };
        let fault = reply.error_code.filter(|&code| code != 0);
        if fault.is_some() {
            self.stats.faults += 1;
        }
        self.pending[i] = Some(JointReading {
            position: motor.sign * reply.position + motor.offset,
            velocity: motor.sign * reply.velocity,
            torque: motor.sign * reply.torque,
            temperature: reply.temperature,
            fault,
        });
        self.stats.replies += 1;
        Some(i)
    }

    fn all(&self) -> u32 {
        // At most 32 motors (validated).
        u32::MAX >> (32 - self.motors.len() as u32)
    }
}

/// Checks `config` and builds the motors.
fn validate(config: &MitConfig) -> Result<Vec<Motor>, ConfigError> {
    let n = config.motors.len();
    if n == 0 {
        return Err(ConfigError::NoMotors);
    }
    if n > MAX_MOTORS {
        return Err(ConfigError::TooManyMotors { count: n });
    }
    let mut motors = Vec::with_capacity(n);
    for (i, m) in config.motors.iter().enumerate() {
        if m.can_id == 0 {
            return Err(ConfigError::ZeroId {
                motor: m.name.clone(),
            });
        }
        if m.can_id == config.host_id {
            return Err(ConfigError::HostIdClash {
                motor: m.name.clone(),
                can_id: m.can_id,
            });
        }
        if let Some(other) = config.motors[..i].iter().find(|o| o.can_id == m.can_id) {
            return Err(ConfigError::DuplicateId {
                motor: m.name.clone(),
                other: other.name.clone(),
                can_id: m.can_id,
            });
        }
        if !m.offset_rad.is_finite() {
            return Err(ConfigError::NonFiniteOffset {
                motor: m.name.clone(),
                offset: m.offset_rad,
            });
        }
        motors.push(Motor {
            name: Arc::from(m.name.as_str()),
            // Any u8 is a valid 11-bit identifier.
            id: StandardId::new(u16::from(m.can_id)).unwrap_or(StandardId::ZERO),
            ranges: m.ranges,
            sign: m.direction.sign(),
            offset: m.offset_rad,
        });
    }
    Ok(motors)
}

impl<B> ErrorType for MitActuators<B>
where
    B: Can,
    B::Error: motor::Error,
{
    type Error = MitError<B::Error>;
}

impl<B> Actuators for MitActuators<B>
where
    B: Can,
    B::Error: motor::Error,
{
    fn len(&self) -> usize {
        self.motors.len()
    }

    /// Sends enter-motor-mode to every motor and waits for each to reply. Stale replies are
    /// collected first (the next `read` reports them).
    ///
    /// # Errors
    ///
    /// [`MitError::NoReply`] naming the silent motors; [`MitError::Fault`] if a motor replies
    /// with a fault; bus errors. Every motor is tried before the first error is returned; call
    /// `disable` after an error.
    fn enable(&mut self) -> Result<(), Self::Error> {
        self.drain()?;
        let answered = self.special(SpecialCommand::EnterMotorMode, self.all())?;
        for i in 0..self.motors.len() {
            if answered & (1 << i) == 0 {
                continue;
            }
            if let Some(code) = self.pending[i].and_then(|r| r.fault) {
                if let Some(fault) = MitFault::from_code(code) {
                    return Err(MitError::Fault {
                        motor: self.motors[i].name.clone(),
                        fault,
                    });
                }
            }
        }
        Ok(())
    }

    /// Sends zero torque to every motor, then exit-motor-mode to every motor, whatever fails
    /// on the way, waits for every motor to have replied (to either frame), then reads on until
    /// the bus is silent (1 ms), so that no reply of the stop is left unread and uncounted.
    ///
    /// # Errors
    ///
    /// The first error met, after every motor was tried: bus errors, [`MitError::NoReply`].
    fn disable(&mut self) -> Result<(), Self::Error> {
        let mut first_error = self.drain().err();
        let mut reached = 0u32;
        // Zero torque first: the frame that matters most if the exit frame is lost.
        for i in 0..self.motors.len() {
            // Saturating, for a range that excludes zero; it cannot fail (finite, Kp = 0).
            let bytes = match MitCommand::torque(0.0).encode_clamped(&self.motors[i].ranges) {
                Ok((bytes, _)) => bytes,
                Err(_) => {
                    first_error.get_or_insert(MitError::InvalidFrame {
                        motor: self.motors[i].name.clone(),
                    });
                    continue;
                }
            };
            match self.send(i, &bytes) {
                Ok(()) => reached |= 1 << i,
                Err(e) => {
                    first_error.get_or_insert(e);
                }
            }
        }
        for i in 0..self.motors.len() {
            match self.send(i, &SpecialCommand::ExitMotorMode.bytes()) {
                Ok(()) => reached |= 1 << i,
                Err(e) => {
                    first_error.get_or_insert(e);
                }
            }
        }
        let waited = self.await_replies(reached, SpecialCommand::ExitMotorMode);
        if let Err(e) = self.settle() {
            first_error.get_or_insert(e);
        }
        match (first_error, waited) {
            (Some(e), _) | (None, Err(e)) => Err(e),
            (None, Ok(_)) => Ok(()),
        }
    }

    /// Sends set-zero to every motor and waits for each reply (which then reads ≈ `offset`).
    /// Some firmware accepts it only outside motor mode.
    ///
    /// # Errors
    ///
    /// As [`Actuators::enable`], without the fault check.
    fn set_zero(&mut self) -> Result<(), Self::Error> {
        self.drain()?;
        self.special(SpecialCommand::SetZero, self.all()).map(|_| ())
    }

    /// One pure-torque command (Kp = Kd = 0) per motor, `t_motor = direction · τ`. A torque
    /// beyond the motor's range is sent **clamped** to it — as the firmware would do itself —
    /// and counted in [`DriverStats::torque_clamps`]; a NaN cannot occur, since [`Torque`] is
    /// finite. Real-time safe; does not wait for replies.
    ///
    /// # Errors
    ///
    /// [`MitError::WrongLength`] unless `tau.len() == len()` (nothing sent); else the first
    /// bus error or [`MitError::TransmitTimeout`], after every motor was tried.
    fn command_torque(&mut self, tau: &[Torque]) -> Result<(), Self::Error> {
        if tau.len() != self.motors.len() {
            return Err(MitError::WrongLength {
                expected: self.motors.len(),
                got: tau.len(),
            });
        }
        let mut first_error = None;
        for (i, t) in tau.iter().enumerate() {
            let motor = &self.motors[i];
            let command = MitCommand::torque(motor.sign * t.get());
            // Finite by construction, and Kp = 0 keeps it off the special frames, so only a
            // clamp can happen; the fallback is the zero-torque frame.
            let bytes = match command.encode_clamped(&motor.ranges) {
                Ok((bytes, clamped)) => {
                    if clamped.contains(MitField::Torque) {
                        self.stats.torque_clamps += 1;
                    }
                    bytes
                }
                Err(_) => {
                    first_error.get_or_insert(MitError::InvalidFrame {
                        motor: motor.name.clone(),
                    });
                    continue;
                }
            };
            if let Err(e) = self.send(i, &bytes) {
                first_error.get_or_insert(e);
            }
        }
        first_error.map_or(Ok(()), Err)
    }

    /// Takes every frame now on the bus (at most `max_frames_per_read`) and reports the newest
    /// reading of each motor that replied. Real-time safe.
    ///
    /// # Errors
    ///
    /// [`MitError::WrongLength`] unless `out.len() == len()`; bus errors (the readings
    /// collected so far are kept for the next call).
    fn read(&mut self, out: &mut [JointReading]) -> Result<Fresh, Self::Error> {
        if out.len() != self.motors.len() {
            return Err(MitError::WrongLength {
                expected: self.motors.len(),
                got: out.len(),
            });
        }
        self.drain()?;
        Ok(Fresh::take(&mut self.pending, out))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug)]
    struct NoError;

    impl fmt::Display for NoError {
        fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            f.write_str("no error")
        }
    }

    impl motor::Error for NoError {
        fn kind(&self) -> ErrorKind {
            ErrorKind::Other
        }
    }

    fn config(ids: &[u8]) -> MitConfig {
        MitConfig::new(
            ids.iter()
                .enumerate()
                .map(|(i, &id)| MitMotorConfig::new(format!("m{i}"), id, MitRanges::MINI_CHEETAH))
                .collect(),
        )
    }

    #[test]
    fn validation_names_the_motor() {
        assert!(validate(&config(&[1, 2, 3])).is_ok());
        assert_eq!(validate(&config(&[])).unwrap_err(), ConfigError::NoMotors);
        let e = validate(&config(&[1, 2, 1])).unwrap_err();
        assert_eq!(e.to_string(), "MIT motor `m2`: CAN id 1 is already used by `m0`");
        let e = validate(&config(&[1, 0])).unwrap_err();
        assert_eq!(e, ConfigError::ZeroId { motor: "m1".into() });
        let mut c = config(&[1, 2]);
        c.host_id = 2;
        assert!(matches!(
            validate(&c),
            Err(ConfigError::HostIdClash { can_id: 2, .. })
        ));
        let mut c = config(&[1, 2]);
        c.motors[1].offset_rad = f64::NAN;
        let e = validate(&c).unwrap_err();
        assert!(e.to_string().starts_with("MIT motor `m1`: offset NaN"), "{e}");
        let many: Vec<u8> = (1..=33).collect();
        assert_eq!(
            validate(&config(&many)).unwrap_err(),
            ConfigError::TooManyMotors { count: 33 }
        );
        assert!(validate(&config(&many[..32])).is_ok());
        let e: MitError<NoError> = MitError::Config(ConfigError::NoMotors);
        assert_eq!(e.kind(), ErrorKind::Config);
    }

    #[test]
    fn directions() {
        assert_eq!(Direction::from_sign(1), Some(Direction::Positive));
        assert_eq!(Direction::from_sign(-1), Some(Direction::Negative));
        assert_eq!(Direction::from_sign(0), None);
        assert_eq!(Direction::Negative.sign(), -1.0);
        assert_eq!(Direction::default(), Direction::Positive);
    }

    #[test]
    fn error_messages() {
        let e: MitError<NoError> = MitError::NoReply {
            command: SpecialCommand::EnterMotorMode,
            motors: vec![Arc::from("hip"), Arc::from("ankle_b")],
            waited: Duration::from_millis(100),
        };
        assert_eq!(
            e.to_string(),
            "MIT enter motor mode: no reply from `hip`, `ankle_b` within 100 ms"
        );
        assert_eq!(e.kind(), ErrorKind::Timeout);
        let e: MitError<NoError> = MitError::Fault {
            motor: Arc::from("hip"),
            fault: MitFault::OverCurrent,
        };
        assert_eq!(
            e.to_string(),
            "MIT motor `hip` reports driver over-current (code 2)"
        );
        assert_eq!(e.kind(), ErrorKind::MotorFault);
        let e: MitError<NoError> = MitError::Bus {
            motor: Some(Arc::from("hip")),
            source: NoError,
        };
        assert_eq!(
            (e.to_string().as_str(), e.kind()),
            ("MIT motor `hip`: no error", ErrorKind::Other)
        );
    }
}
