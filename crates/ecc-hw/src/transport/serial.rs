//! One buffered, non-blocking serial port: the byte layer under both serial buses — the SLCAN
//! adapter ([`super::slcan::SlcanBus`]) and the DYNAMIXEL bus
//! ([`crate::driver::dynamixel::DynamixelActuators`]).
//!
//! [`SerialPort`] wraps any `Read + Write` stream that does not block — a
//! [`serialport::TTYPort`] opened by [`open`] with a zero timeout (serialport 4.x then `ppoll`s
//! the descriptor and fails with `TimedOut` when it is not ready, so every call is a readiness
//! check), the virtual robot's pty, a test double — with a fixed read buffer of `RX` bytes and
//! a fixed output buffer of `TX` bytes:
//!
//! - [`SerialPort::fill`] reads once into the emptied read buffer; the protocol's parser takes
//!   bytes from [`SerialPort::unread`] and [`SerialPort::consume`]s them.
//! - [`SerialPort::queue`] appends encoded output; [`SerialPort::write_pending`] writes as much
//!   of it as the port takes now and keeps the rest for the next call, so a line or a packet is
//!   never interleaved with another, and never blocks.
//!
//! "Nothing to do now" ([`would_block`]) is `Ok(false)`, never an error; the stream's end is
//! [`Cause::EndOfStream`]; an OS error is [`Cause::Io`] naming the operation. Every error names
//! the port (its label), and a failed write drops the rest of the output, which is worthless
//! once the port has failed. Memory is fixed at construction: nothing here grows.

use std::io::{self, Read, Write};
use std::sync::Arc;
use std::time::Duration;

pub use super::would_block;
use super::{Cause, IoOp, TransportError};

/// The label errors give a serial port at `path`: `serial port /dev/ttyACM0`.
pub fn label(path: &str) -> Arc<str> {
    Arc::from(format!("serial port {path}"))
}

/// Opens the serial port at `path` at `baud` (it matters only for real UARTs; USB CDC adapters
/// ignore it) with a zero timeout, so it never blocks (module docs).
///
/// # Errors
/// [`Cause::Open`] naming the path (`serial port /dev/ttyACM9: No such file or directory`).
pub fn open(path: &str, baud: u32) -> Result<serialport::TTYPort, TransportError> {
    serialport::new(path, baud)
        .timeout(Duration::ZERO)
        .open_native()
        .map_err(|e| TransportError::new(label(path), Cause::Open(e)))
}

/// A non-blocking byte stream with fixed read and write buffers (module docs).
#[derive(Debug)]
pub struct SerialPort<P, const RX: usize, const TX: usize> {
    port: P,
    label: Arc<str>,
    /// `rx[rx_pos..rx_len]` read but not yet consumed.
    rx: [u8; RX],
    rx_pos: usize,
    rx_len: usize,
    /// `tx[tx_pos..tx_len]` queued but not yet taken by the port.
    tx: [u8; TX],
    tx_pos: usize,
    tx_len: usize,
}

impl<P: Read + Write, const RX: usize, const TX: usize> SerialPort<P, RX, TX> {
    /// Wraps `port`; errors name it `label`.
    pub fn new(port: P, label: Arc<str>) -> Self {
        Self {
            port,
            label,
            rx: [0; RX],
            rx_pos: 0,
            rx_len: 0,
            tx: [0; TX],
            tx_pos: 0,
            tx_len: 0,
        }
    }

    /// The name errors give the port.
    pub fn label(&self) -> &Arc<str> {
        &self.label
    }

    /// An error on this port.
    pub fn error(&self, cause: Cause) -> TransportError {
        TransportError::new(self.label.clone(), cause)
    }

    /// The stream.
    pub fn get_ref(&self) -> &P {
        &self.port
    }

    /// The stream, mutably (for port settings; reading or writing it directly desynchronises
    /// the buffers).
    pub fn get_mut(&mut self) -> &mut P {
        &mut self.port
    }

    /// Gives the stream back; unconsumed input and unwritten output are dropped.
    pub fn into_inner(self) -> P {
        self.port
    }

    /// Bytes held: read but not consumed, plus queued but not written. At most `RX + TX`.
    pub fn buffered(&self) -> usize {
        (self.rx_len - self.rx_pos) + (self.tx_len - self.tx_pos)
    }

    /// Input read but not yet consumed.
    pub fn unread(&self) -> &[u8] {
        self.rx.get(self.rx_pos..self.rx_len).unwrap_or_default()
    }

    /// Marks `n` bytes of [`Self::unread`] as taken.
    pub fn consume(&mut self, n: usize) {
        self.rx_pos = (self.rx_pos + n).min(self.rx_len);
    }

    /// Drops all unconsumed input.
    pub fn discard_input(&mut self) {
        self.rx_pos = self.rx_len;
    }

    /// Reads once into the read buffer, which must have been consumed (what is left unconsumed
    /// is dropped); `Ok(false)` when the port has nothing now.
    ///
    /// # Errors
    /// [`Cause::EndOfStream`] when the stream ended, [`Cause::Io`] for an OS error.
    pub fn fill(&mut self) -> Result<bool, TransportError> {
        loop {
            match self.port.read(&mut self.rx) {
                Ok(0) => return Err(self.error(Cause::EndOfStream)),
                Ok(n) => {
                    self.rx_pos = 0;
                    self.rx_len = n.min(RX);
                    return Ok(true);
                }
                Err(e) if would_block(&e) => return Ok(false),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => {
                    return Err(self.error(Cause::Io {
                        op: IoOp::Read,
                        source: e,
                    }))
                }
            }
        }
    }

    /// Whether output is queued that the port has not taken yet.
    pub fn has_pending_output(&self) -> bool {
        self.tx_pos < self.tx_len
    }

    /// Appends output made by `encode`, which gets the free part of the output buffer and
    /// returns how many bytes it wrote there, or `None` if they do not fit (nothing is queued
    /// then). Returns the bytes queued.
    pub fn queue<E>(&mut self, encode: impl FnOnce(&mut [u8]) -> Result<usize, E>) -> Result<usize, E> {
        if self.tx_pos == self.tx_len {
            self.tx_pos = 0;
            self.tx_len = 0;
        }
        let free = self.tx.get_mut(self.tx_len..).unwrap_or_default();
        let n = encode(free)?;
        self.tx_len = (self.tx_len + n).min(TX);
        Ok(n)
    }

    /// Drops all queued output.
    pub fn discard_output(&mut self) {
        self.tx_pos = 0;
        self.tx_len = 0;
    }

    /// Writes queued output; `Ok(true)` once none is left, `Ok(false)` if the port takes no
    /// more now (the rest stays queued).
    ///
    /// # Errors
    /// [`Cause::EndOfStream`] when the port takes nothing, [`Cause::Io`] for an OS error; the
    /// queued output is dropped then.
    pub fn write_pending(&mut self) -> Result<bool, TransportError> {
        while self.tx_pos < self.tx_len {
            match self.port.write(&self.tx[self.tx_pos..self.tx_len]) {
                Ok(0) => {
                    self.discard_output();
                    return Err(self.error(Cause::EndOfStream));
                }
                Ok(n) => self.tx_pos += n.min(self.tx_len - self.tx_pos),
                Err(e) if would_block(&e) => return Ok(false),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => {
                    self.discard_output();
                    return Err(self.error(Cause::Io {
                        op: IoOp::Write,
                        source: e,
                    }));
                }
            }
        }
        self.discard_output();
        Ok(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motor::ErrorKind;

    /// A stream that hands out `input` `chunk` bytes per read (then WouldBlock) and takes at
    /// most `budget` bytes in all (then WouldBlock, or 0 if `eof`).
    #[derive(Default)]
    struct Stream {
        input: Vec<u8>,
        chunk: usize,
        output: Vec<u8>,
        budget: usize,
        eof: bool,
        fail_write: bool,
    }

    impl Read for Stream {
        fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
            if self.input.is_empty() {
                return if self.eof {
                    Ok(0)
                } else {
                    Err(io::ErrorKind::TimedOut.into())
                };
            }
            let n = self.chunk.min(buf.len()).min(self.input.len());
            buf[..n].copy_from_slice(&self.input[..n]);
            self.input.drain(..n);
            Ok(n)
        }
    }

    impl Write for Stream {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            if self.fail_write {
                return Err(io::Error::from_raw_os_error(libc::EIO));
            }
            let n = self.budget.min(buf.len());
            if n == 0 {
                return if self.eof {
                    Ok(0)
                } else {
                    Err(io::ErrorKind::WouldBlock.into())
                };
            }
            self.budget -= n;
            self.output.extend_from_slice(&buf[..n]);
            Ok(n)
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    fn port(s: Stream) -> SerialPort<Stream, 8, 16> {
        SerialPort::new(s, Arc::from("serial port /dev/x"))
    }

    fn put(bytes: &'static [u8]) -> impl FnOnce(&mut [u8]) -> Result<usize, ()> {
        move |out| {
            out.get_mut(..bytes.len()).ok_or(())?.copy_from_slice(bytes);
            Ok(bytes.len())
        }
    }

    #[test]
    fn reads_in_bounded_chunks() {
        let mut p = port(Stream {
            input: b"0123456789abc".to_vec(),
            chunk: 100,
            ..Stream::default()
        });
        let mut got = Vec::new();
        while p.fill().unwrap() {
            got.extend_from_slice(p.unread());
            assert!(p.unread().len() <= 8 && p.buffered() <= 8);
            p.consume(3);
            assert_eq!(p.unread().len(), p.buffered());
            p.discard_input();
            assert!(p.unread().is_empty());
        }
        assert_eq!(got, b"0123456789abc");
        p.get_mut().eof = true;
        let e = p.fill().unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Disconnected);
        assert_eq!(
            e.to_string(),
            "serial port /dev/x: end of stream (the adapter is gone)"
        );
    }

    #[test]
    fn output_is_kept_until_the_port_takes_it() {
        let mut p = port(Stream {
            budget: 5,
            ..Stream::default()
        });
        assert_eq!(p.queue(put(b"abcdefgh")), Ok(8));
        assert!(!p.write_pending().unwrap(), "the port took 5 of 8");
        assert!(p.has_pending_output());
        assert_eq!(p.queue(put(b"ijklmnop")), Ok(8), "appended behind the rest");
        assert_eq!(
            p.queue(put(b"q")),
            Err(()),
            "a full buffer refuses, queues nothing"
        );
        p.get_mut().budget = 100;
        assert!(p.write_pending().unwrap());
        assert_eq!(p.get_ref().output, b"abcdefghijklmnop");
        assert!(!p.has_pending_output() && p.buffered() == 0);
        // Emptied: the whole buffer is free again.
        assert_eq!(p.queue(put(b"0123456789abcdef")), Ok(16));
    }

    #[test]
    fn a_failed_port_drops_the_output_and_says_why() {
        let mut p = port(Stream {
            fail_write: true,
            ..Stream::default()
        });
        p.queue(put(b"abc")).unwrap();
        let e = p.write_pending().unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Disconnected);
        assert!(
            e.to_string().starts_with("serial port /dev/x: write failed: "),
            "{e}"
        );
        assert!(!p.has_pending_output());
        let mut p = port(Stream {
            eof: true,
            ..Stream::default()
        });
        p.queue(put(b"abc")).unwrap();
        assert_eq!(p.write_pending().unwrap_err().kind(), ErrorKind::Disconnected);
    }

    #[test]
    fn would_block_is_every_kind_of_not_now() {
        assert!(would_block(&io::ErrorKind::WouldBlock.into()));
        assert!(would_block(&io::ErrorKind::TimedOut.into()));
        assert!(would_block(&io::Error::from_raw_os_error(libc::EAGAIN)));
        assert!(would_block(&io::Error::from_raw_os_error(libc::ENOBUFS)));
        assert!(!would_block(&io::Error::from_raw_os_error(libc::EIO)));
        assert!(!would_block(&io::Error::from_raw_os_error(libc::ENETDOWN)));
    }
}
