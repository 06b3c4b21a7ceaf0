//! SocketCAN (Linux, feature `socketcan`): a kernel CAN interface such as `can0` or `vcan0`.
//!
//! [`SocketCanBus`] wraps the `socketcan` crate's raw [`CanSocket`] in non-blocking mode and
//! implements [`embedded_can::nb::Can`] with this crate's [`CanFrame`] and
//! [`TransportError`], so drivers see the same bus type as over SLCAN. Frames are converted both
//! ways by [`to_socketcan`] and [`from_socketcan`].
//!
//! - `transmit` writes one frame; a full queue is `WouldBlock`. Linux reports a full
//!   interface queue as `ENOBUFS` rather than `EAGAIN`, even on a non-blocking socket, so both
//!   mean `WouldBlock` here.
//! - `receive` returns the next frame or `WouldBlock`. Error frames (delivered only if an error
//!   filter was set on the socket) are counted in [`SocketCanStats::error_frames`] and skipped,
//!   as the SLCAN bus counts BELLs.
//!
//! Compile-tested only: the CI machines have no `vcan` module.

use std::io;
use std::sync::Arc;

use ::socketcan::{CanSocket, Socket};
use embedded_can::Frame;

use super::{would_block, Cause, IoOp, TransportError};
use crate::protocol::slcan::CanFrame;

/// The `socketcan` crate's classic frame.
pub type SocketFrame = ::socketcan::CanFrame;

/// Counters of a [`SocketCanBus`], since it was made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SocketCanStats {
    /// Frames handed out by `receive`.
    pub frames_rx: u64,
    /// Frames accepted by `transmit`.
    pub frames_tx: u64,
    /// Error frames received and skipped.
    pub error_frames: u64,
}

/// A kernel CAN interface, non-blocking (module docs).
#[derive(Debug)]
pub struct SocketCanBus {
    socket: CanSocket,
    /// `"SocketCAN can0"`, for messages.
    label: Arc<str>,
    stats: SocketCanStats,
}

impl SocketCanBus {
    /// Opens interface `iface` (`"can0"`) and makes the socket non-blocking.
    ///
    /// # Errors
    ///
    /// [`Cause::Io`] with [`IoOp::Open`] (no such interface: kind `Disconnected`) or
    /// [`IoOp::Configure`].
    pub fn open(iface: &str) -> Result<Self, TransportError> {
        let label: Arc<str> = Arc::from(format!("SocketCAN {iface}"));
        let socket = CanSocket::open(iface).map_err(|source| {
            TransportError::new(
                label.clone(),
                Cause::Io {
                    op: IoOp::Open,
                    source,
                },
            )
        })?;
        Self::from_socket(socket, label)
    }

    /// Wraps an open socket (with filters already set, say) and makes it non-blocking.
    ///
    /// # Errors
    ///
    /// [`Cause::Io`] with [`IoOp::Configure`].
    pub fn from_socket(socket: CanSocket, label: Arc<str>) -> Result<Self, TransportError> {
        socket.set_nonblocking(true).map_err(|source| {
            TransportError::new(
                label.clone(),
                Cause::Io {
                    op: IoOp::Configure,
                    source,
                },
            )
        })?;
        Ok(Self {
            socket,
            label,
            stats: SocketCanStats::default(),
        })
    }

    /// The socket, for options (filters, loopback).
    pub fn socket(&self) -> &CanSocket {
        &self.socket
    }

    /// The counters.
    pub fn stats(&self) -> SocketCanStats {
        self.stats
    }

    fn error(&self, op: IoOp, source: io::Error) -> TransportError {
        TransportError::new(self.label.clone(), Cause::Io { op, source })
    }
}

/// `frame` as a `socketcan` frame: data or remote, same id, DLC and data. `None` only for a
/// frame that breaks the classic-CAN limits, which a [`CanFrame`] cannot.
pub fn to_socketcan(frame: &CanFrame) -> Option<SocketFrame> {
    if frame.is_remote_frame() {
        SocketFrame::new_remote(frame.id(), frame.dlc())
    } else {
        SocketFrame::new(frame.id(), frame.data())
    }
}

/// A `socketcan` frame as a [`CanFrame`]; `None` for error frames, which carry bus status, not
/// traffic.
pub fn from_socketcan(frame: &SocketFrame) -> Option<CanFrame> {
    match frame {
        SocketFrame::Data(_) => CanFrame::new(frame.id(), frame.data()),
        SocketFrame::Remote(_) => CanFrame::new_remote(frame.id(), frame.dlc()),
        SocketFrame::Error(_) => None,
    }
}

impl embedded_can::nb::Can for SocketCanBus {
    type Frame = CanFrame;
    type Error = TransportError;

    /// One `write`; never displaces a frame. Real-time safe.
    fn transmit(&mut self, frame: &CanFrame) -> nb::Result<Option<CanFrame>, TransportError> {
        let out = to_socketcan(frame)
            .ok_or_else(|| TransportError::new(self.label.clone(), Cause::InvalidFrame))?;
        loop {
            match self.socket.write_frame(&out) {
                Ok(()) => {
                    self.stats.frames_tx += 1;
                    return Ok(None);
                }
                Err(e) if would_block(&e) => return Err(nb::Error::WouldBlock),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(nb::Error::Other(self.error(IoOp::Write, e))),
            }
        }
    }

    /// The next data or remote frame, or `WouldBlock`. Real-time safe.
    fn receive(&mut self) -> nb::Result<CanFrame, TransportError> {
        loop {
            match self.socket.read_frame() {
                Ok(frame) => match from_socketcan(&frame) {
                    Some(frame) => {
                        self.stats.frames_rx += 1;
                        return Ok(frame);
                    }
                    None => self.stats.error_frames += 1,
                },
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Err(nb::Error::WouldBlock),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(nb::Error::Other(self.error(IoOp::Read, e))),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motor::ErrorKind;
    use embedded_can::{ExtendedId, Id, StandardId};

    fn ids() -> [Id; 4] {
        [
            StandardId::ZERO.into(),
            StandardId::MAX.into(),
            ExtendedId::new(0x1234_5678).unwrap().into(),
            ExtendedId::MAX.into(),
        ]
    }

    #[test]
    fn frames_convert_both_ways_unchanged() {
        let data = [0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88];
        for id in ids() {
            for dlc in 0..=8 {
                for ours in [
                    CanFrame::new(id, &data[..dlc]).unwrap(),
                    CanFrame::new_remote(id, dlc).unwrap(),
                ] {
                    let theirs = to_socketcan(&ours).unwrap();
                    assert_eq!(theirs.id(), ours.id());
                    assert_eq!(theirs.dlc(), ours.dlc());
                    assert_eq!(theirs.data(), ours.data());
                    assert_eq!(theirs.is_remote_frame(), ours.is_remote_frame());
                    assert_eq!(theirs.is_extended(), ours.is_extended());
                    assert_eq!(from_socketcan(&theirs), Some(ours));
                }
            }
        }
    }

    #[test]
    fn error_frames_are_not_traffic() {
        let err = ::socketcan::CanErrorFrame::new_error(0x040, &[0; 8]).unwrap();
        assert_eq!(from_socketcan(&SocketFrame::Error(err)), None);
    }

    #[test]
    fn full_queue_is_would_block() {
        assert!(would_block(&io::Error::from_raw_os_error(libc::ENOBUFS)));
        assert!(would_block(&io::Error::from_raw_os_error(libc::EAGAIN)));
        assert!(!would_block(&io::Error::from_raw_os_error(libc::ENETDOWN)));
        let e = TransportError::new(
            Arc::from("SocketCAN can0"),
            Cause::Io {
                op: IoOp::Read,
                source: io::Error::from_raw_os_error(libc::ENETDOWN),
            },
        );
        assert_eq!(e.kind(), ErrorKind::Disconnected);
        assert!(e.to_string().starts_with("SocketCAN can0: read failed: "), "{e}");
    }

    #[test]
    fn missing_interface_is_an_error_naming_it() {
        // No such interface here (nor anywhere, with this name): an error, not a panic.
        match SocketCanBus::open("ecc-nope0") {
            Ok(_) => panic!("interface ecc-nope0 should not exist"),
            Err(e) => assert!(
                e.to_string().starts_with("SocketCAN ecc-nope0: open failed: "),
                "{e}"
            ),
        }
    }
}
