//! CAN transports: the buses a driver talks through.
//!
//! Every bus implements [`embedded_can::nb::Can`] with `Frame = `[`CanFrame`] and
//! `Error = `[`TransportError`], so a driver written against the trait (such as
//! [`crate::driver::mit::MitActuators`]) runs unchanged over any of them, and over a test bus.
//!
//! - [`serial::SerialPort`]: not a bus but the byte layer under the serial ones — one buffered,
//!   non-blocking port, used by SLCAN here and by the DYNAMIXEL driver.
//! - [`slcan::SlcanBus`]: an SLCAN / Lawicel adapter (CANable, CANtact, …) on a serial port, or
//!   on anything that is `Read + Write` — the virtual robot's pty, a test double.
//! - `socketcan::SocketCanBus` (feature `socketcan`, Linux): a kernel CAN interface (`can0`,
//!   `vcan0`).
//!
//! Both are non-blocking: `receive` returns `nb::Error::WouldBlock` when no complete frame is
//! there, `transmit` when the bus cannot take the frame right now. Neither allocates after
//! construction.
//!
//! # Errors
//!
//! [`TransportError`] names the port and wraps the lower error (a `serialport::Error`, an
//! `io::Error`) instead of flattening it. It implements both [`embedded_can::Error`], for
//! generic CAN code, and [`crate::motor::Error`], so a driver can pass on *what kind* of failure
//! it was (a vanished port is [`ErrorKind::Disconnected`], a silent adapter
//! [`ErrorKind::Timeout`]). Malformed input is never an error: it is counted in the bus's stats
//! and skipped, because one bad byte on a serial line must not stop a walking robot.
#![deny(unsafe_code)]
#![warn(missing_docs)]

use core::fmt;
use std::io;
use std::sync::Arc;
use std::time::Duration;

use crate::motor::{self, ErrorKind};
use crate::protocol::slcan::{Command, CR};

pub use crate::protocol::slcan::CanFrame;

pub mod serial;
pub mod slcan;
#[cfg(feature = "socketcan")]
pub mod socketcan;

pub use slcan::{SlcanBus, SlcanStats};
#[cfg(feature = "socketcan")]
pub use socketcan::{SocketCanBus, SocketCanStats};

/// "Nothing to do right now", whatever the descriptor: `WouldBlock` (`EAGAIN`) from a
/// non-blocking one, `TimedOut` from serialport's zero-timeout poll ([`serial`]), and `ENOBUFS`
/// from a SocketCAN socket whose queue is full (std reports it as `Other`, but it is the same
/// "try again later").
pub fn would_block(e: &io::Error) -> bool {
    matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut)
        || e.raw_os_error() == Some(libc::ENOBUFS)
}

/// A transport failure: which port, and what happened there.
///
/// `Display` reads `"<port>: <cause>"`, e.g. `serial port /dev/ttyACM9: No such file or
/// directory`.
#[derive(Debug)]
pub struct TransportError {
    /// `"serial port /dev/ttyACM0"`, `"SocketCAN can0"`: shared, so an error on the real-time
    /// path costs a reference count, not an allocation.
    port: Arc<str>,
    cause: Cause,
}

/// What went wrong on a port.
#[derive(Debug)]
#[non_exhaustive]
pub enum Cause {
    /// The serial port could not be opened or configured.
    Open(serialport::Error),
    /// An OS call on an open port (or socket) failed.
    Io {
        /// What was being done.
        op: IoOp,
        /// The OS error.
        source: io::Error,
    },
    /// The stream ended (`read` returned 0 or `write` took nothing): the other side is gone.
    EndOfStream,
    /// The adapter did not answer a command with CR or BELL in time.
    NoAck {
        /// The command.
        command: Command,
        /// How long we waited.
        waited: Duration,
    },
    /// The adapter answered a command with BELL.
    Refused {
        /// The command.
        command: Command,
    },
    /// The frame cannot be put on this bus (not a classic CAN frame).
    InvalidFrame,
}

/// The operation an [`Cause::Io`] failed in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum IoOp {
    /// Opening the port or socket.
    Open,
    /// Setting it up after opening (non-blocking mode, say).
    Configure,
    /// Reading.
    Read,
    /// Writing.
    Write,
}

impl IoOp {
    const fn name(self) -> &'static str {
        match self {
            Self::Open => "open",
            Self::Configure => "configure",
            Self::Read => "read",
            Self::Write => "write",
        }
    }
}

impl TransportError {
    /// An error on `port`.
    pub fn new(port: Arc<str>, cause: Cause) -> Self {
        Self { port, cause }
    }

    /// The kind, as the motor layer sees it. (An inherent method, so `e.kind()` is not
    /// ambiguous between the two error traits this type implements.)
    pub fn kind(&self) -> ErrorKind {
        match &self.cause {
            Cause::Open(e) => match e.kind() {
                serialport::ErrorKind::NoDevice => ErrorKind::Disconnected,
                serialport::ErrorKind::InvalidInput => ErrorKind::Config,
                serialport::ErrorKind::Io(kind) => io_kind(kind, None),
                _ => ErrorKind::Other,
            },
            Cause::Io { source, .. } => io_kind(source.kind(), source.raw_os_error()),
            Cause::EndOfStream => ErrorKind::Disconnected,
            Cause::NoAck { .. } => ErrorKind::Timeout,
            Cause::Refused { .. } => ErrorKind::Other,
            Cause::InvalidFrame => ErrorKind::InvalidCommand,
        }
    }

    /// The port, as in the message.
    pub fn port(&self) -> &str {
        &self.port
    }

    /// What happened.
    pub fn cause(&self) -> &Cause {
        &self.cause
    }
}

/// Maps an OS error onto the motor layer's kinds. A USB adapter pulled out shows up as a hang-up
/// (`BrokenPipe` from serialport's poll) or as `EIO`/`ENXIO`/`ENODEV` from the read itself.
fn io_kind(kind: io::ErrorKind, raw: Option<i32>) -> ErrorKind {
    use io::ErrorKind as K;
    match kind {
        K::NotFound
        | K::BrokenPipe
        | K::ConnectionReset
        | K::ConnectionAborted
        | K::NotConnected
        | K::UnexpectedEof => ErrorKind::Disconnected,
        K::TimedOut | K::WouldBlock => ErrorKind::Timeout,
        K::InvalidData => ErrorKind::Corrupt,
        K::InvalidInput => ErrorKind::Config,
        _ => match raw {
            Some(libc::EIO | libc::ENXIO | libc::ENODEV | libc::ENETDOWN) => ErrorKind::Disconnected,
            _ => ErrorKind::Other,
        },
    }
}

impl fmt::Display for TransportError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.port, self.cause)
    }
}

impl fmt::Display for Cause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Open(e) => write!(f, "{e}"),
            Self::Io { op, source } => write!(f, "{} failed: {source}", op.name()),
            Self::EndOfStream => f.write_str("end of stream (the adapter is gone)"),
            Self::NoAck { command, waited } => write!(
                f,
                "SLCAN adapter did not answer `{}` within {} ms",
                CommandText(*command),
                waited.as_millis()
            ),
            Self::Refused { command } => {
                write!(f, "SLCAN adapter refused `{}` (BELL)", CommandText(*command))
            }
            Self::InvalidFrame => f.write_str("frame cannot be sent (not a classic CAN frame)"),
        }
    }
}

/// A command as the adapter sees it, without its CR.
struct CommandText(Command);

impl fmt::Display for CommandText {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut line = [0u8; crate::protocol::slcan::MAX_FRAME_LINE];
        match self.0.encode(&mut line) {
            Ok(n) => {
                let text = line.get(..n).unwrap_or_default();
                let text = text.strip_suffix(&[CR]).unwrap_or(text);
                f.write_str(core::str::from_utf8(text).unwrap_or("?"))
            }
            Err(_) => write!(f, "{:?}", self.0),
        }
    }
}

impl std::error::Error for TransportError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match &self.cause {
            Cause::Open(e) => Some(e),
            Cause::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

impl motor::Error for TransportError {
    fn kind(&self) -> ErrorKind {
        TransportError::kind(self)
    }
}

impl embedded_can::Error for TransportError {
    /// Always [`embedded_can::ErrorKind::Other`]: none of these are bus-level (bit, stuff,
    /// CRC, …) errors; those stay inside the adapter or the kernel.
    fn kind(&self) -> embedded_can::ErrorKind {
        embedded_can::ErrorKind::Other
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::slcan::Bitrate;

    fn err(cause: Cause) -> TransportError {
        TransportError::new(Arc::from("serial port /dev/x"), cause)
    }

    #[test]
    fn kinds_and_messages() {
        let e = err(Cause::NoAck {
            command: Command::SetBitrate(Bitrate::M1),
            waited: Duration::from_millis(250),
        });
        assert_eq!(e.kind(), ErrorKind::Timeout);
        assert_eq!(
            e.to_string(),
            "serial port /dev/x: SLCAN adapter did not answer `S8` within 250 ms"
        );
        let e = err(Cause::Refused {
            command: Command::Open,
        });
        assert_eq!(
            e.to_string(),
            "serial port /dev/x: SLCAN adapter refused `O` (BELL)"
        );
        assert_eq!(e.kind(), ErrorKind::Other);
        let e = err(Cause::Io {
            op: IoOp::Read,
            source: io::Error::from(io::ErrorKind::BrokenPipe),
        });
        assert_eq!(e.kind(), ErrorKind::Disconnected);
        assert!(std::error::Error::source(&e).is_some());
        let e = err(Cause::Io {
            op: IoOp::Write,
            source: io::Error::from_raw_os_error(libc::EIO),
        });
        assert_eq!(e.kind(), ErrorKind::Disconnected);
        assert!(e.to_string().starts_with("serial port /dev/x: write failed: "));
        assert_eq!(err(Cause::EndOfStream).kind(), ErrorKind::Disconnected);
        assert_eq!(err(Cause::InvalidFrame).kind(), ErrorKind::InvalidCommand);
        let e = err(Cause::Open(serialport::Error::new(
            serialport::ErrorKind::Io(io::ErrorKind::NotFound),
            "No such file or directory",
        )));
        assert_eq!(e.kind(), ErrorKind::Disconnected);
        assert_eq!(e.to_string(), "serial port /dev/x: No such file or directory");
        assert_eq!(embedded_can::Error::kind(&e), embedded_can::ErrorKind::Other);
        assert_eq!(motor::Error::kind(&e), ErrorKind::Disconnected);
    }
}
