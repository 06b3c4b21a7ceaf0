//! Small traits for a set of joint actuators, in the embedded-hal / embedded-can style.
//!
//! A driver (`driver::mit::MitActuators` over CAN, later Dynamixel over serial) implements
//! [`Actuators`] for all the joints it owns; the 1 ms loop only ever talks to this trait. Errors
//! carry an [`ErrorKind`] so the loop can react to the *kind* of failure (a timeout is counted and
//! tolerated for a few ticks, a disconnect stops at once) without knowing the driver.
//!
//! Timing model: one tick is `read` (collect what has arrived since the last tick) → compute →
//! `command_torque` (send, do not wait). A driver never blocks inside `read` or
//! `command_torque` longer than it takes to move bytes; setup calls (`enable`, `set_zero`) may
//! wait for acknowledgements with a bounded timeout.

use core::fmt;

/// What went wrong, independent of the driver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorKind {
    /// A reply did not arrive in time.
    Timeout,
    /// The bus or port is gone (adapter unplugged, pty closed).
    Disconnected,
    /// Bytes arrived that do not parse (framing, checksum, length).
    Corrupt,
    /// A motor reported a fault of its own (over-temperature, over-current, ...).
    MotorFault,
    /// The command cannot be represented (non-finite, out of the configured range).
    InvalidCommand,
    /// The configuration is inconsistent (duplicate ids, unknown motor, bad ranges).
    Config,
    /// Anything else (an OS error on the port, say).
    Other,
}

impl ErrorKind {
    /// A short lowercase name, for logs and counters.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Timeout => "timeout",
            Self::Disconnected => "disconnected",
            Self::Corrupt => "corrupt",
            Self::MotorFault => "motor fault",
            Self::InvalidCommand => "invalid command",
            Self::Config => "config",
            Self::Other => "other",
        }
    }
}

impl fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An actuator error: anything with a kind.
pub trait Error: fmt::Debug + fmt::Display {
    /// The kind of the error.
    fn kind(&self) -> ErrorKind;
}

/// Associates an error type with a driver (embedded-hal's `ErrorType` pattern).
pub trait ErrorType {
    /// The driver's error.
    type Error: Error;
}

/// A torque command, N·m: finite by construction, so a NaN or an infinity can never reach a
/// driver, let alone a wire.
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd, Default)]
pub struct Torque(f64);

/// The value given to [`Torque::new`] was NaN or infinite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NonFiniteTorque(pub f64);

impl fmt::Display for NonFiniteTorque {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "torque command is not finite ({})", self.0)
    }
}

impl std::error::Error for NonFiniteTorque {}

impl Torque {
    /// Zero torque (the safe command).
    pub const ZERO: Self = Self(0.0);

    /// A finite torque, N·m.
    ///
    /// # Errors
    /// [`NonFiniteTorque`] for NaN and ±inf.
    pub fn new(nm: f64) -> Result<Self, NonFiniteTorque> {
        if nm.is_finite() {
            Ok(Self(nm))
        } else {
            Err(NonFiniteTorque(nm))
        }
    }

    /// A finite torque clamped to `[-limit, limit]`; NaN becomes zero. For the last line of a
    /// safety path, where an error has nowhere to go.
    pub fn saturating(nm: f64, limit: f64) -> Self {
        if nm.is_nan() {
            Self::ZERO
        } else {
            let limit = if limit.is_finite() { limit.abs() } else { f64::MAX };
            Self(nm.clamp(-limit, limit))
        }
    }

    /// The value, N·m.
    pub const fn get(self) -> f64 {
        self.0
    }
}

/// The newest measurement of one joint, in joint coordinates (after the driver's zero offset
/// and direction): position rad, velocity rad/s, torque N·m.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointReading {
    /// Position, rad.
    pub position: f64,
    /// Velocity, rad/s (as the motor reports it; the loop may prefer its own filtered
    /// difference of positions).
    pub velocity: f64,
    /// Measured (or estimated from current) torque, N·m.
    pub torque: f64,
    /// Driver temperature, °C, when the protocol reports it.
    pub temperature: Option<f64>,
    /// A fault the motor reported with this reading (driver-specific code), if any.
    pub fault: Option<u8>,
}

/// Which joints got a new reading in a [`Actuators::read`] call: bit `i` for joint `i`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Fresh(pub u32);

impl Fresh {
    /// Whether joint `i` got a new reading.
    pub const fn contains(self, i: usize) -> bool {
        i < 32 && self.0 & (1 << i) != 0
    }
    /// Marks joint `i`.
    pub fn insert(&mut self, i: usize) {
        if i < 32 {
            self.0 |= 1 << i;
        }
    }
    /// Whether all of the first `n` joints got a new reading.
    pub const fn all(self, n: usize) -> bool {
        let mask = if n >= 32 { u32::MAX } else { (1u32 << n) - 1 };
        self.0 & mask == mask
    }
    /// Moves each driver's pending reading into `out` (slots without one keep what they hold)
    /// and marks those joints: the end of every driver's [`Actuators::read`].
    pub fn take(pending: &mut [Option<JointReading>], out: &mut [JointReading]) -> Self {
        let mut fresh = Self::default();
        for (i, (slot, p)) in out.iter_mut().zip(pending).enumerate() {
            if let Some(reading) = p.take() {
                *slot = reading;
                fresh.insert(i);
            }
        }
        fresh
    }
}

/// A set of joint actuators addressed by index `0..len()`.
pub trait Actuators: ErrorType {
    /// Number of joints.
    fn len(&self) -> usize;

    /// Whether there are no joints (never, for a configured driver).
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Puts every motor into torque-control mode (MIT: "enter motor mode"). Waits, with a bounded
    /// timeout, for each motor to answer.
    fn enable(&mut self) -> Result<(), Self::Error>;

    /// Commands zero torque and takes every motor out of its control mode. Must be callable at
    /// any time, also after an error, and must try every motor even if one fails.
    fn disable(&mut self) -> Result<(), Self::Error>;

    /// Declares the present positions the zero of each joint.
    fn set_zero(&mut self) -> Result<(), Self::Error>;

    /// Sends one torque command per joint (`tau.len() == len()`), without waiting for replies.
    fn command_torque(&mut self, tau: &[Torque]) -> Result<(), Self::Error>;

    /// Collects what has arrived since the last call without blocking: `out[i]` is updated for
    /// every joint with a new reading, and the returned [`Fresh`] says which. Joints without a
    /// new reading keep their previous value in `out`.
    fn read(&mut self, out: &mut [JointReading]) -> Result<Fresh, Self::Error>;

    /// What the fault code `code` of `joint`'s reading means, when the motor can say more than
    /// the code (a DYNAMIXEL alert: its Hardware Error Status). Called once, after the loop
    /// stopped on that fault; may wait for the bus. `None`: nothing more to say.
    fn fault_detail(&mut self, joint: usize, code: u8) -> Option<String> {
        let _ = (joint, code);
        None
    }
}
