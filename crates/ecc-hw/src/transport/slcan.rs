//! SLCAN: a CAN bus behind a serial-port adapter speaking the Lawicel ASCII protocol.
//!
//! [`SlcanBus`] wraps any `Read + Write` byte stream — normally a [`serialport::TTYPort`] opened
//! by [`SlcanBus::open`], or the virtual robot's pty — and implements
//! [`embedded_can::nb::Can`] over the line codec and streaming parser of
//! [`crate::protocol::slcan`].
//!
//! # Non-blocking contract
//!
//! The stream must not block: a read with nothing to deliver returns
//! `io::ErrorKind::WouldBlock` or `TimedOut`. serialport 4.x does exactly that with a zero
//! timeout: every `read` and `write` first `ppoll`s the descriptor for the port's timeout and
//! fails with `TimedOut` if it is not ready (so a zero timeout is a readiness check, not
//! "block forever"). [`SlcanBus::open`] sets it.
//!
//! The bytes move through the one buffered port of [`super::serial`], shared with the
//! DYNAMIXEL driver.
//!
//! - `receive` pulls whatever bytes are available (one `read` per 256 bytes) into the parser
//!   and returns the first complete frame, or `WouldBlock`. Acknowledgements (`CR`, `z`), BELLs,
//!   other reply lines and unparseable lines are counted in [`SlcanStats`] and skipped.
//! - `transmit` encodes the frame and writes it; whatever the port does not take at once is
//!   kept (at most one line) and written first on the next `transmit`, `receive` or
//!   [`SlcanBus::flush`]. While such a remainder is pending, `transmit` refuses a new frame with
//!   `WouldBlock`, so lines never interleave.
//!
//! Memory is fixed: a 256-byte read buffer, the parser's 64-byte line buffer and one line of
//! output. Garbage of any length costs counted parse errors, never growth.
//!
//! # Adapter set-up
//!
//! [`SlcanBus::open_channel`] runs the Lawicel sequence: a few bare CRs to end any half-written
//! command a previous client left in the adapter, `C` (close; a BELL here only means "already
//! closed"), `S<n>` (bit rate), `O` (open). Each answer is awaited with a bounded timeout; a
//! BELL to `S` or `O` is an error ([`Cause::Refused`]). [`SlcanBus::close`] sends `C`. The bus
//! does not close the channel on drop: a drop inside a panic must not block on I/O, and the
//! motors' safety belongs to the driver's `disable`.

use std::io::{Read, Write};
use std::sync::Arc;
use std::thread;
use std::time::{Duration, Instant};

use super::serial::{self, SerialPort};
use super::{Cause, TransportError};
use crate::protocol::slcan::{encode, Bitrate, CanFrame, Command, Event, SlcanParser, MAX_FRAME_LINE};

/// How long [`SlcanBus::open`] waits for each acknowledgement.
pub const DEFAULT_ACK_TIMEOUT: Duration = Duration::from_millis(500);

/// Bytes taken from the port per `read` call.
const READ_CHUNK: usize = 256;

/// Sleep between polls while waiting for an acknowledgement: short against a 1 ms adapter
/// round trip, long enough not to spin a core during set-up.
const POLL_INTERVAL: Duration = Duration::from_micros(500);

/// After the flushing CRs, input is discarded until the line has been quiet this long (at most
/// a quarter of the ack timeout), and for at most half the ack timeout (an adapter that is
/// streaming frames is never quiet). Generous, because an answer to a flushing CR that arrived
/// after the discard would be taken for the answer to `C`, and the next one for `S`'s.
const FLUSH_QUIET: Duration = Duration::from_millis(50);

/// Counters of an [`SlcanBus`], since it was made. All wrap-free `u64`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SlcanStats {
    /// Frames handed out by `receive`.
    pub frames_rx: u64,
    /// Frames accepted by `transmit`.
    pub frames_tx: u64,
    /// Frames that arrived while a command waited for its answer, and were dropped.
    pub frames_dropped: u64,
    /// Lines that did not parse: garbage, overlong lines, lines cut off by BELL, CAN FD frames.
    pub parse_errors: u64,
    /// BELLs outside a command exchange: the adapter refused something, typically a frame it
    /// could not queue (channel closed, buffer full).
    pub adapter_errors: u64,
    /// Plain `CR` and `z`/`Z` acknowledgements.
    pub acks: u64,
    /// Other reply lines (`V…`, `N…`, `F…`).
    pub responses: u64,
}

/// A CAN bus behind an SLCAN adapter on a byte stream (module docs).
#[derive(Debug)]
pub struct SlcanBus<P> {
    /// The stream, with a read buffer and room for one line of output; errors name it
    /// (`"serial port /dev/ttyACM0"`).
    port: SerialPort<P, READ_CHUNK, MAX_FRAME_LINE>,
    parser: SlcanParser,
    ack_timeout: Duration,
    stats: SlcanStats,
}

/// What one parser event means to the bus.
enum Rx {
    Frame(CanFrame),
    Ack,
    Bell,
    /// Counted already (a response or a parse error).
    Skip,
}

/// An adapter's answer to a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Answer {
    Ack,
    Bell,
}

impl SlcanBus<serialport::TTYPort> {
    /// Opens the serial port at `path` (`serial_baud` matters only for real UARTs; USB CDC
    /// adapters and ptys ignore it), then runs the adapter set-up for `bitrate` with
    /// [`DEFAULT_ACK_TIMEOUT`].
    ///
    /// # Errors
    ///
    /// [`Cause::Open`] naming the path (`serial port /dev/ttyACM9: No such file or directory`,
    /// kind `Disconnected`), and those of [`SlcanBus::open_channel`].
    pub fn open(path: &str, serial_baud: u32, bitrate: Bitrate) -> Result<Self, TransportError> {
        Self::open_with_timeout(path, serial_baud, bitrate, DEFAULT_ACK_TIMEOUT)
    }

    /// As [`SlcanBus::open`], waiting at most `ack_timeout` for each acknowledgement.
    ///
    /// # Errors
    ///
    /// As [`SlcanBus::open`].
    pub fn open_with_timeout(
        path: &str,
        serial_baud: u32,
        bitrate: Bitrate,
        ack_timeout: Duration,
    ) -> Result<Self, TransportError> {
        // Timeout zero: serialport polls for readiness and reports TimedOut at once (module docs).
        let port = serial::open(path, serial_baud)?;
        let mut bus = Self::with_label(port, serial::label(path));
        bus.open_channel(bitrate, ack_timeout)?;
        Ok(bus)
    }
}

impl<P: Read + Write> SlcanBus<P> {
    /// A bus over an already open, non-blocking stream, without any adapter set-up (call
    /// [`SlcanBus::open_channel`] next, unless the channel is known to be open).
    pub fn new(port: P) -> Self {
        Self::with_label(port, Arc::from("SLCAN port"))
    }

    /// As [`SlcanBus::new`], with the name errors give the port.
    pub fn with_label(port: P, label: Arc<str>) -> Self {
        Self {
            port: SerialPort::new(port, label),
            parser: SlcanParser::new(),
            ack_timeout: DEFAULT_ACK_TIMEOUT,
            stats: SlcanStats::default(),
        }
    }

    /// Runs the Lawicel set-up: flushing CRs, `C`, `S<n>`, `O`, each answer awaited for at most
    /// `ack_timeout` (which [`SlcanBus::close`] then uses too). Not real-time safe: it sleeps
    /// while it waits.
    ///
    /// # Errors
    ///
    /// [`Cause::NoAck`] (kind `Timeout`) if the adapter stays silent, [`Cause::Refused`] if it
    /// answers `S` or `O` with BELL twice (asked again after a drain), and I/O errors.
    pub fn open_channel(&mut self, bitrate: Bitrate, ack_timeout: Duration) -> Result<(), TransportError> {
        self.ack_timeout = ack_timeout;
        self.port.discard_output();
        // Bare CRs end any half-written command left in the adapter; their answers (CR or
        // BELL, adapters differ) are discarded with everything else still in flight.
        let deadline = Instant::now() + ack_timeout;
        self.write_line(b"\r\r\r", deadline, Command::Close)?;
        self.discard_input(FLUSH_QUIET.min(ack_timeout / 4), Instant::now() + ack_timeout / 2)?;
        // A BELL to `C` means the channel was closed already, which is what we want.
        self.command(Command::Close)?;
        for command in [Command::SetBitrate(bitrate), Command::Open] {
            let mut answer = self.command(command)?;
            if answer == Answer::Bell {
                // Answers carry nothing to tell them apart: a BELL may be a flushing CR's,
                // held up past the quiet window (a loaded host's pty stalled for longer; a USB
                // adapter can be as slow) and read as this command's. Drained again, the
                // question is asked once more; an adapter that means it refuses twice.
                self.discard_input(FLUSH_QUIET.min(ack_timeout / 4), Instant::now() + ack_timeout / 2)?;
                answer = self.command(command)?;
            }
            if answer == Answer::Bell {
                return Err(self.error(Cause::Refused { command }));
            }
        }
        Ok(())
    }

    /// Closes the CAN channel (`C`) and waits for the answer. Not real-time safe.
    ///
    /// # Errors
    ///
    /// [`Cause::NoAck`], [`Cause::Refused`] (the channel was not open), I/O errors.
    pub fn close(&mut self) -> Result<(), TransportError> {
        match self.command(Command::Close)? {
            Answer::Ack => Ok(()),
            Answer::Bell => Err(self.error(Cause::Refused {
                command: Command::Close,
            })),
        }
    }

    /// Writes out the remainder of a partly written line, if any. Real-time safe.
    ///
    /// # Errors
    ///
    /// `WouldBlock` while the port takes no more; I/O errors.
    pub fn flush(&mut self) -> nb::Result<(), TransportError> {
        if self.port.write_pending()? {
            Ok(())
        } else {
            Err(nb::Error::WouldBlock)
        }
    }

    /// The counters.
    pub fn stats(&self) -> SlcanStats {
        self.stats
    }

    /// Bytes held between calls: read but not yet parsed, plus output not yet written.
    /// Bounded by 256 + 31 (plus the parser's fixed 64-byte line), whatever arrives.
    pub fn buffered(&self) -> usize {
        self.port.buffered()
    }

    /// The stream.
    pub fn port(&self) -> &P {
        self.port.get_ref()
    }

    /// The stream, mutably (for port settings; reading from it directly desynchronises the
    /// parser).
    pub fn port_mut(&mut self) -> &mut P {
        self.port.get_mut()
    }

    /// Gives the stream back; unparsed input and unwritten output are dropped.
    pub fn into_port(self) -> P {
        self.port.into_inner()
    }

    fn error(&self, cause: Cause) -> TransportError {
        self.port.error(cause)
    }

    /// The next parser event, reading from the port as needed; `None` when the port has
    /// nothing more right now.
    fn next_rx(&mut self) -> Result<Option<Rx>, TransportError> {
        loop {
            if let Some(event) = self.parser.next_event() {
                let rx = match event {
                    Ok(Event::Frame { frame, .. }) => Rx::Frame(frame),
                    Ok(Event::Ack | Event::TxAck { .. }) => Rx::Ack,
                    Ok(Event::Bell) => Rx::Bell,
                    Ok(Event::Response(_)) => {
                        self.stats.responses += 1;
                        Rx::Skip
                    }
                    Err(_) => {
                        self.stats.parse_errors += 1;
                        Rx::Skip
                    }
                };
                return Ok(Some(rx));
            }
            if !self.port.unread().is_empty() {
                // After the drain above the parser has room, so this takes at least one byte.
                let n = self.parser.push(self.port.unread());
                self.port.consume(n);
                continue;
            }
            if !self.port.fill()? {
                return Ok(None);
            }
        }
    }

    /// Writes a whole command line, waiting (sleeping) until `deadline` for the port to take it;
    /// a line the port has not taken by then is abandoned.
    fn write_line(&mut self, line: &[u8], deadline: Instant, command: Command) -> Result<(), TransportError> {
        let no_ack = |bus: &mut Self| {
            bus.port.discard_output();
            Err(bus.error(Cause::NoAck {
                command,
                waited: bus.ack_timeout,
            }))
        };
        // Finish any frame line first, so the command does not land in its middle.
        while !self.port.write_pending()? {
            if Instant::now() >= deadline {
                return no_ack(self);
            }
            thread::sleep(POLL_INTERVAL);
        }
        // Every command is a few bytes, far below the line buffer.
        self.port
            .queue(|out| {
                let out = out.get_mut(..line.len()).ok_or(())?;
                out.copy_from_slice(line);
                Ok(line.len())
            })
            .map_err(|()| self.error(Cause::InvalidFrame))?;
        while !self.port.write_pending()? {
            if Instant::now() >= deadline {
                return no_ack(self);
            }
            thread::sleep(POLL_INTERVAL);
        }
        Ok(())
    }

    /// Drops all input until the line has been quiet for `quiet` or `until` passes.
    fn discard_input(&mut self, quiet: Duration, until: Instant) -> Result<(), TransportError> {
        let mut last_byte = Instant::now();
        loop {
            self.port.discard_input();
            if self.port.fill()? {
                last_byte = Instant::now();
            } else {
                let now = Instant::now();
                if now >= until || now.duration_since(last_byte) >= quiet {
                    break;
                }
                thread::sleep(POLL_INTERVAL);
            }
        }
        self.port.discard_input();
        self.parser.reset();
        Ok(())
    }

    /// Sends `command` and waits for its CR or BELL, dropping frames that arrive meanwhile.
    fn command(&mut self, command: Command) -> Result<Answer, TransportError> {
        let deadline = Instant::now() + self.ack_timeout;
        let mut line = [0u8; MAX_FRAME_LINE];
        // Every command but `Transmit` is a few bytes, far below the buffer.
        let n = command
            .encode(&mut line)
            .map_err(|_| self.error(Cause::InvalidFrame))?;
        self.write_line(line.get(..n).unwrap_or_default(), deadline, command)?;
        loop {
            match self.next_rx()? {
                Some(Rx::Ack) => return Ok(Answer::Ack),
                Some(Rx::Bell) => return Ok(Answer::Bell),
                Some(Rx::Frame(_)) => self.stats.frames_dropped += 1,
                Some(Rx::Skip) => {}
                None => {
                    if Instant::now() >= deadline {
                        return Err(self.error(Cause::NoAck {
                            command,
                            waited: self.ack_timeout,
                        }));
                    }
                    thread::sleep(POLL_INTERVAL);
                }
            }
        }
    }
}

impl<P: Read + Write> embedded_can::nb::Can for SlcanBus<P> {
    type Frame = CanFrame;
    type Error = TransportError;

    /// Queues `frame` (module docs). Never displaces a frame: always `Ok(None)` on success.
    /// Real-time safe: one `write` call, or two when a remainder was pending.
    fn transmit(&mut self, frame: &CanFrame) -> nb::Result<Option<CanFrame>, TransportError> {
        if !self.port.write_pending()? {
            return Err(nb::Error::WouldBlock);
        }
        // Only a frame that breaks the `Frame` contract fails to encode; `CanFrame` cannot.
        self.port
            .queue(|out| encode(frame, out))
            .map_err(|_| self.error(Cause::InvalidFrame))?;
        self.stats.frames_tx += 1;
        // The frame is ours now: a port that is merely full keeps the remainder for later.
        self.port.write_pending()?;
        Ok(None)
    }

    /// The next received frame, or `WouldBlock`. Real-time safe: reads only what is there.
    fn receive(&mut self) -> nb::Result<CanFrame, TransportError> {
        // Output first, so a remainder does not wait for the next transmit.
        self.port.write_pending()?;
        loop {
            match self.next_rx()? {
                Some(Rx::Frame(frame)) => {
                    self.stats.frames_rx += 1;
                    return Ok(frame);
                }
                Some(Rx::Ack) => self.stats.acks += 1,
                Some(Rx::Bell) => self.stats.adapter_errors += 1,
                Some(Rx::Skip) => {}
                None => return Err(nb::Error::WouldBlock),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motor::ErrorKind;
    use crate::protocol::slcan::BELL;
    use embedded_can::nb::Can;
    use embedded_can::{Frame, StandardId};
    use std::collections::VecDeque;
    use std::io;

    /// A stream scripted by the test: `input` chunks are handed out one per `read` (an empty
    /// chunk reads as WouldBlock); `write` takes at most `write_budget` bytes in all, then
    /// reports WouldBlock.
    /// An adapter's answer to one line written (without its CR).
    type Responder = fn(&[u8]) -> Vec<u8>;

    /// `respond`, if set, plays the adapter: it is called with each complete line written
    /// (without its CR) and its answer becomes input.
    #[derive(Default)]
    struct Script {
        input: VecDeque<Vec<u8>>,
        output: Vec<u8>,
        write_budget: Option<usize>,
        eof: bool,
        respond: Option<Responder>,
        line: Vec<u8>,
    }

    impl Read for Script {
        fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
            match self.input.front_mut() {
                Some(chunk) if !chunk.is_empty() => {
                    let n = chunk.len().min(buf.len());
                    buf[..n].copy_from_slice(&chunk[..n]);
                    chunk.drain(..n);
                    if chunk.is_empty() {
                        self.input.pop_front();
                    }
                    Ok(n)
                }
                Some(_) => {
                    self.input.pop_front();
                    Err(io::ErrorKind::WouldBlock.into())
                }
                None if self.eof => Ok(0),
                None => Err(io::ErrorKind::TimedOut.into()),
            }
        }
    }

    impl Write for Script {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            let n = self.write_budget.unwrap_or(usize::MAX).min(buf.len());
            if n == 0 && !buf.is_empty() {
                return Err(io::ErrorKind::WouldBlock.into());
            }
            if let Some(budget) = &mut self.write_budget {
                *budget -= n;
            }
            self.output.extend_from_slice(&buf[..n]);
            if let Some(respond) = self.respond {
                for &b in &buf[..n] {
                    if b == b'\r' {
                        let answer = respond(&self.line);
                        self.input.push_back(answer);
                        self.line.clear();
                    } else {
                        self.line.push(b);
                    }
                }
            }
            Ok(n)
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    /// `Some` on success, `None` for WouldBlock; panics on errors.
    fn poll<T>(r: nb::Result<T, TransportError>) -> Option<T> {
        match r {
            Ok(t) => Some(t),
            Err(nb::Error::WouldBlock) => None,
            Err(nb::Error::Other(e)) => panic!("{e}"),
        }
    }

    fn frame(id: u16, data: &[u8]) -> CanFrame {
        CanFrame::new(StandardId::new(id).unwrap(), data).unwrap()
    }

    fn bus(chunks: &[&[u8]]) -> SlcanBus<Script> {
        SlcanBus::new(Script {
            input: chunks.iter().map(|c| c.to_vec()).collect(),
            ..Script::default()
        })
    }

    #[test]
    fn receives_frames_split_anywhere_and_counts_the_rest() {
        let mut b = bus(&[b"t12", b"", b"30\rz\r\x07V1013\r\x00x\rt7FF1AB", b"\r"]);
        // The first chunk is half a line: nothing yet.
        assert_eq!(poll(b.receive()), None);
        assert_eq!(poll(b.receive()), Some(frame(0x123, &[])));
        assert_eq!(poll(b.receive()), Some(frame(0x7FF, &[0xAB])));
        assert_eq!(poll(b.receive()), None);
        let s = b.stats();
        assert_eq!(
            (s.frames_rx, s.acks, s.adapter_errors, s.responses, s.parse_errors),
            (2, 1, 1, 1, 1)
        );
    }

    #[test]
    fn garbage_never_grows_the_buffers() {
        let garbage = vec![b'A'; 10_000];
        let mut b = bus(&[&garbage, &[0xFF; 300], b"\rt1230\r"]);
        assert_eq!(poll(b.receive()), Some(frame(0x123, &[])));
        assert!(b.buffered() <= READ_CHUNK + MAX_FRAME_LINE);
        assert!(b.stats().parse_errors >= 1);
    }

    #[test]
    fn end_of_stream_is_a_disconnect() {
        let mut b = bus(&[]);
        b.port_mut().eof = true;
        match b.receive() {
            Err(nb::Error::Other(e)) => assert_eq!(e.kind(), ErrorKind::Disconnected),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn transmit_keeps_a_partial_line_and_never_interleaves() {
        let mut b = bus(&[]);
        b.port_mut().write_budget = Some(4);
        let f = frame(0x123, &[1, 2, 3]);
        assert_eq!(poll(b.transmit(&f)), Some(None));
        assert_eq!(b.port().output, b"t123");
        // The remainder cannot go out, so a second frame is refused, not interleaved.
        assert_eq!(poll(b.transmit(&f)), None);
        assert_eq!(poll(b.flush()), None);
        b.port_mut().write_budget = None;
        assert_eq!(poll(b.flush()), Some(()));
        assert_eq!(poll(b.transmit(&f)), Some(None));
        assert_eq!(b.port().output, b"t1233010203\rt1233010203\r");
        assert_eq!(b.stats().frames_tx, 2);
    }

    /// A Lawicel adapter whose channel starts closed: BELL to empty lines and to `C`.
    fn lawicel(line: &[u8]) -> Vec<u8> {
        match line {
            b"S8" | b"O" => b"\r".to_vec(),
            _ => vec![BELL],
        }
    }

    fn refuses_open(line: &[u8]) -> Vec<u8> {
        match line {
            b"S8" => b"\rt1230\r".to_vec(),
            _ => vec![BELL],
        }
    }

    #[test]
    fn open_sequence_and_refusals() {
        let mut b = bus(&[]);
        b.port_mut().respond = Some(lawicel);
        b.open_channel(Bitrate::M1, Duration::from_millis(200)).unwrap();
        assert_eq!(b.port().output, b"\r\r\rC\rS8\rO\r");
        assert_eq!(
            b.stats().adapter_errors,
            0,
            "expected BELLs are not adapter errors"
        );
        b.port_mut().respond = Some(|_| b"\r".to_vec());
        b.close().unwrap();

        let mut b = bus(&[]);
        b.port_mut().respond = Some(refuses_open);
        let err = b
            .open_channel(Bitrate::M1, Duration::from_millis(200))
            .unwrap_err();
        assert_eq!(err.kind(), ErrorKind::Other);
        assert_eq!(err.to_string(), "SLCAN port: SLCAN adapter refused `O` (BELL)");
        // The frame that came with the answer to S was dropped, and counted.
        assert_eq!(b.stats().frames_dropped, 1);

        let mut b = bus(&[]);
        let err = b
            .open_channel(Bitrate::K500, Duration::from_millis(30))
            .unwrap_err();
        assert_eq!(err.kind(), ErrorKind::Timeout);
        assert_eq!(
            err.to_string(),
            "SLCAN port: SLCAN adapter did not answer `C` within 30 ms"
        );
    }
}
