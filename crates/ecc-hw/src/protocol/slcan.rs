//! SLCAN, the Lawicel ASCII protocol spoken over a serial port by CAN adapters.
//!
//! # Sources
//!
//! - Lawicel CANUSB / CAN232 ASCII command set: `tiiildd…`, `Tiiiiiiiildd…`, `riiil`,
//!   `Riiiiiiiil`, `O`, `L`, `C`, `Sn`, `sxxyy`, `V`, `N`, `F`, `Zn`, `Mxxxxxxxx`, `mxxxxxxxx`;
//!   every line ends in CR, a command is answered with CR (ok) or BELL, `0x07` (error), a queued
//!   `t`/`T` frame with `z`/`Z` CR, and with timestamps on (`Z1`) each received frame carries 4
//!   hex digits of milliseconds after its data.
//! - What hosts actually send and expect: python-can's `can/interfaces/slcan.py` (uppercase hex,
//!   `S0`..`S9` with `S7` = 750 kbit/s and `S9` = 83.3 kbit/s, lines split at CR or BELL), and the
//!   CANable `slcan` firmware (same `S7`/`S9`; its longest line, an extended frame with
//!   timestamp, is 31 bytes with the CR).
//!
//! CAN FD frames (`d`, `D`, `b`, `B` in CANable 2.0 firmware) are recognised and refused.
//!
//! # Sides
//!
//! The host writes [`Command`]s and reads [`Event`]s with an [`SlcanParser`]; an adapter, such as
//! the virtual robot's, reads commands with an [`SlcanCommandParser`] and writes events. Both
//! parsers own a fixed 64-byte line buffer, accept input in chunks of any size, never allocate
//! and never panic: a line that does not fit is dropped with [`ParseError::Overlong`] and parsing
//! resumes after the next CR.
//!
//! ```
//! use ecc_hw::protocol::slcan::{encode, CanFrame, Event, SlcanParser};
//! use embedded_can::{Frame, StandardId};
//!
//! let frame = CanFrame::new(StandardId::new(0x123).unwrap(), &[0x11, 0x22]).unwrap();
//! let mut line = [0; 32];
//! let n = encode(&frame, &mut line).unwrap();
//! assert_eq!(&line[..n], b"t12321122\r");
//!
//! let mut parser = SlcanParser::new();
//! let mut frames = Vec::new();
//! parser.feed(b"\rt1232112", |_| {});
//! parser.feed(b"2\r", |event| {
//!     if let Ok(Event::Frame { frame, .. }) = event {
//!         frames.push(frame);
//!     }
//! });
//! assert_eq!(frames, [frame]);
//! ```

use core::fmt;

use embedded_can::{ExtendedId, Frame, Id, StandardId};

/// Line terminator, and on its own the adapter's "ok".
pub const CR: u8 = b'\r';
/// The adapter's "error".
pub const BELL: u8 = 0x07;
/// The longest frame line [`encode_with_timestamp`] writes: `T` + 8 id + 1 dlc + 16 data +
/// 4 timestamp + CR.
pub const MAX_FRAME_LINE: usize = 31;
/// Capacity of the parsers' line buffer: twice the longest frame line, so that the longer
/// free-text replies of some adapters (CANable 2.0's `V`) still fit.
pub const LINE_CAPACITY: usize = 64;

/// A classic CAN 2.0 frame: identifier, DLC and up to 8 data bytes.
///
/// Bytes past the DLC, and all bytes of a remote frame, are zero, so equality is frame equality.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct CanFrame {
    id: Id,
    remote: bool,
    dlc: u8,
    data: [u8; 8],
}

impl CanFrame {
    /// Most data bytes in a classic CAN frame.
    pub const MAX_DLC: usize = 8;
}

impl Frame for CanFrame {
    /// A data frame; `None` if `data` is longer than 8 bytes.
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        let mut bytes = [0; 8];
        bytes.get_mut(..data.len())?.copy_from_slice(data);
        Some(Self {
            id: id.into(),
            remote: false,
            dlc: data.len() as u8,
            data: bytes,
        })
    }

    /// A remote frame; `None` if `dlc` exceeds 8.
    fn new_remote(id: impl Into<Id>, dlc: usize) -> Option<Self> {
        (dlc <= Self::MAX_DLC).then(|| Self {
            id: id.into(),
            remote: true,
            dlc: dlc as u8,
            data: [0; 8],
        })
    }

    fn is_extended(&self) -> bool {
        matches!(self.id, Id::Extended(_))
    }

    fn is_remote_frame(&self) -> bool {
        self.remote
    }

    fn id(&self) -> Id {
        self.id
    }

    fn dlc(&self) -> usize {
        usize::from(self.dlc)
    }

    fn data(&self) -> &[u8] {
        if self.remote {
            &[]
        } else {
            &self.data[..usize::from(self.dlc)]
        }
    }
}

/// The `Sn` bit rates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Bitrate {
    /// `S0`, 10 kbit/s.
    K10,
    /// `S1`, 20 kbit/s.
    K20,
    /// `S2`, 50 kbit/s.
    K50,
    /// `S3`, 100 kbit/s.
    K100,
    /// `S4`, 125 kbit/s.
    K125,
    /// `S5`, 250 kbit/s.
    K250,
    /// `S6`, 500 kbit/s.
    K500,
    /// `S7`: 750 kbit/s on CANable firmware and in python-can. The original Lawicel table, and
    /// some clones, give 800 kbit/s for the same code.
    K750,
    /// `S8`, 1 Mbit/s.
    M1,
    /// `S9`, 83.3 kbit/s: a CANable / python-can extension, not in Lawicel's table.
    K83_3,
}

impl Bitrate {
    const ALL: [Self; 10] = [
        Self::K10,
        Self::K20,
        Self::K50,
        Self::K100,
        Self::K125,
        Self::K250,
        Self::K500,
        Self::K750,
        Self::M1,
        Self::K83_3,
    ];

    /// The digit after `S`.
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// The bit rate for a code 0..=9.
    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.get(usize::from(code)).copied()
    }

    /// The rate of exactly `bps` bits per second (`S9`'s 83.3 kbit/s as `83_300` or
    /// `83_333`), if SLCAN has one: the check a configuration can make before any port opens.
    pub fn from_bits_per_second(bps: u32) -> Option<Self> {
        match bps {
            83_333 => Some(Self::K83_3),
            _ => Self::ALL.into_iter().find(|b| b.bits_per_second() == bps),
        }
    }

    /// Bits per second (CANable's reading of `S7`).
    pub const fn bits_per_second(self) -> u32 {
        match self {
            Self::K10 => 10_000,
            Self::K20 => 20_000,
            Self::K50 => 50_000,
            Self::K100 => 100_000,
            Self::K125 => 125_000,
            Self::K250 => 250_000,
            Self::K500 => 500_000,
            Self::K750 => 750_000,
            Self::M1 => 1_000_000,
            Self::K83_3 => 83_300,
        }
    }
}

/// Why something could not be written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum EncodeError {
    /// `out` is shorter than the line.
    BufferTooSmall {
        /// Bytes the line needs, CR included.
        needed: usize,
    },
    /// A frame whose DLC exceeds 8, or a data frame whose data length differs from its DLC.
    InvalidFrame,
    /// A free-text response that would not read back as one: empty, not printable ASCII, or
    /// starting with a letter that means something else (a frame or a `z` acknowledgement).
    InvalidResponse,
}

impl fmt::Display for EncodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BufferTooSmall { needed } => {
                write!(f, "SLCAN line needs a buffer of {needed} bytes")
            }
            Self::InvalidFrame => {
                f.write_str("not a classic CAN frame (DLC above 8 or data length differs from DLC)")
            }
            Self::InvalidResponse => {
                f.write_str("SLCAN response must be printable ASCII starting with a command letter")
            }
        }
    }
}

impl std::error::Error for EncodeError {}

/// Why a line was not understood. The stream continues after any of them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ParseError {
    /// The line outgrew [`LINE_CAPACITY`]; it was dropped up to the next CR.
    Overlong,
    /// A BELL arrived in the middle of a line; the partial line was dropped.
    Unterminated,
    /// An empty command line (hosts send a few CRs to flush an adapter).
    Empty,
    /// The line starts with a byte that is no command (device side) or reply (host side).
    Unrecognized(u8),
    /// A known but unsupported command: the CAN FD frames `d`, `D`, `b`, `B`.
    Unsupported(u8),
    /// Too few or too many characters for the command.
    InvalidLength,
    /// A character that is not a hex digit where one was expected.
    InvalidHex,
    /// An identifier above `0x7FF` (standard) or `0x1FFF_FFFF` (extended).
    InvalidId,
    /// A DLC character other than `0`..`8`.
    InvalidDlc,
    /// An argument out of its set, such as `S` followed by other than `0`..`9`.
    InvalidArgument,
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Overlong => write!(f, "SLCAN line longer than {LINE_CAPACITY} bytes, dropped"),
            Self::Unterminated => f.write_str("SLCAN line cut off by BELL, dropped"),
            Self::Empty => f.write_str("empty SLCAN command"),
            Self::Unrecognized(b) => write!(f, "unrecognised SLCAN line starting with byte {b:#04x}"),
            Self::Unsupported(b) => write!(f, "unsupported SLCAN command `{}` (CAN FD)", char::from(*b)),
            Self::InvalidLength => f.write_str("SLCAN line has the wrong length for its command"),
            Self::InvalidHex => f.write_str("invalid hex digit in SLCAN line"),
            Self::InvalidId => f.write_str("CAN identifier out of range"),
            Self::InvalidDlc => f.write_str("CAN DLC must be 0 to 8"),
            Self::InvalidArgument => f.write_str("invalid SLCAN command argument"),
        }
    }
}

impl std::error::Error for ParseError {}

/// Writes `frame` as an SLCAN line (`t`, `T`, `r` or `R`, uppercase hex, CR) into `out` and
/// returns its length. Real-time safe.
///
/// The same line serves as a transmit command (host → adapter) and as a received frame
/// (adapter → host, timestamps off).
///
/// # Errors
///
/// [`EncodeError::InvalidFrame`], [`EncodeError::BufferTooSmall`].
pub fn encode<F: Frame>(frame: &F, out: &mut [u8]) -> Result<usize, EncodeError> {
    write_frame(frame, None, out)
}

/// As [`encode`], with the 4-digit millisecond timestamp an adapter appends once `Z1` is set.
/// Lawicel's timestamps wrap at 60 000 ms; this writes any `u16` as given.
///
/// # Errors
///
/// As [`encode`].
pub fn encode_with_timestamp<F: Frame>(
    frame: &F,
    timestamp: u16,
    out: &mut [u8],
) -> Result<usize, EncodeError> {
    write_frame(frame, Some(timestamp), out)
}

fn write_frame<F: Frame>(frame: &F, timestamp: Option<u16>, out: &mut [u8]) -> Result<usize, EncodeError> {
    let dlc = frame.dlc();
    let data = if frame.is_remote_frame() {
        &[][..]
    } else {
        frame.data()
    };
    if dlc > CanFrame::MAX_DLC || (frame.is_data_frame() && data.len() != dlc) {
        return Err(EncodeError::InvalidFrame);
    }
    let (kind, id, id_digits) = match (frame.id(), frame.is_remote_frame()) {
        (Id::Standard(id), false) => (b't', u32::from(id.as_raw()), 3),
        (Id::Standard(id), true) => (b'r', u32::from(id.as_raw()), 3),
        (Id::Extended(id), false) => (b'T', id.as_raw(), 8),
        (Id::Extended(id), true) => (b'R', id.as_raw(), 8),
    };
    let needed = 1 + id_digits + 1 + 2 * data.len() + if timestamp.is_some() { 4 } else { 0 } + 1;
    let mut w = Writer::new(out, needed)?;
    w.byte(kind);
    w.hex(id, id_digits);
    w.byte(b'0' + dlc as u8);
    for &b in data {
        w.hex(u32::from(b), 2);
    }
    if let Some(ts) = timestamp {
        w.hex(u32::from(ts), 4);
    }
    w.byte(CR);
    Ok(w.finish())
}

/// Writes into a slice already checked to hold the whole line, so no write can fail.
struct Writer<'a> {
    out: &'a mut [u8],
    pos: usize,
}

impl<'a> Writer<'a> {
    fn new(out: &'a mut [u8], needed: usize) -> Result<Self, EncodeError> {
        let out = out
            .get_mut(..needed)
            .ok_or(EncodeError::BufferTooSmall { needed })?;
        Ok(Self { out, pos: 0 })
    }

    fn byte(&mut self, b: u8) {
        if let Some(slot) = self.out.get_mut(self.pos) {
            *slot = b;
        }
        self.pos += 1;
    }

    fn bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.byte(b);
        }
    }

    fn hex(&mut self, value: u32, digits: usize) {
        const HEX: &[u8; 16] = b"0123456789ABCDEF";
        for i in (0..digits).rev() {
            self.byte(HEX[(value >> (4 * i) & 0xF) as usize]);
        }
    }

    /// The line length; the round-trip tests check it matches the length computed up front.
    fn finish(self) -> usize {
        self.pos
    }
}

/// Something the host asks of the adapter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Command {
    /// `O`: open the channel.
    Open,
    /// `L`: open the channel listen-only.
    ListenOnly,
    /// `C`: close the channel.
    Close,
    /// `Sn`: set a standard bit rate (channel closed).
    SetBitrate(Bitrate),
    /// `sxxyy`: set the SJA1000 bit-timing registers BTR0 and BTR1 directly.
    SetBtr {
        /// BTR0.
        btr0: u8,
        /// BTR1.
        btr1: u8,
    },
    /// `t`, `T`, `r`, `R`: transmit a frame.
    Transmit(CanFrame),
    /// `V`: report hardware and software versions.
    Version,
    /// `N`: report the serial number.
    SerialNumber,
    /// `F`: report the status flags.
    StatusFlags,
    /// `Zn`: timestamps on received frames off (`Z0`) or on (`Z1`).
    Timestamps(bool),
    /// `Mxxxxxxxx`: acceptance code register.
    AcceptanceCode(u32),
    /// `mxxxxxxxx`: acceptance mask register.
    AcceptanceMask(u32),
}

impl Command {
    /// Reads one command line, without its CR.
    ///
    /// # Errors
    ///
    /// [`ParseError::Empty`] for an empty line, [`ParseError::Unrecognized`] for an unknown
    /// command letter, and the argument errors.
    pub fn parse(line: &[u8]) -> Result<Self, ParseError> {
        let (&kind, args) = line.split_first().ok_or(ParseError::Empty)?;
        let no_args = |cmd| {
            if args.is_empty() {
                Ok(cmd)
            } else {
                Err(ParseError::InvalidLength)
            }
        };
        match kind {
            b'O' => no_args(Self::Open),
            b'L' => no_args(Self::ListenOnly),
            b'C' => no_args(Self::Close),
            b'V' => no_args(Self::Version),
            b'N' => no_args(Self::SerialNumber),
            b'F' => no_args(Self::StatusFlags),
            b'S' => match args {
                &[d] => d
                    .checked_sub(b'0')
                    .and_then(Bitrate::from_code)
                    .map(Self::SetBitrate)
                    .ok_or(ParseError::InvalidArgument),
                _ => Err(ParseError::InvalidLength),
            },
            b's' => {
                let v = hex_exact(args, 4)?;
                Ok(Self::SetBtr {
                    btr0: (v >> 8) as u8,
                    btr1: v as u8,
                })
            }
            b'Z' => match args {
                b"0" => Ok(Self::Timestamps(false)),
                b"1" => Ok(Self::Timestamps(true)),
                &[_] => Err(ParseError::InvalidArgument),
                _ => Err(ParseError::InvalidLength),
            },
            b'M' => hex_exact(args, 8).map(Self::AcceptanceCode),
            b'm' => hex_exact(args, 8).map(Self::AcceptanceMask),
            b't' | b'T' | b'r' | b'R' => {
                // Hosts never send timestamps, so a trailing one is a length error here.
                let (frame, _) = parse_frame(kind, args, false)?;
                Ok(Self::Transmit(frame))
            }
            b'd' | b'D' | b'b' | b'B' => Err(ParseError::Unsupported(kind)),
            other => Err(ParseError::Unrecognized(other)),
        }
    }

    /// Writes the command line, CR included, into `out` and returns its length.
    ///
    /// # Errors
    ///
    /// [`EncodeError::BufferTooSmall`]; [`EncodeError::InvalidFrame`] cannot occur for a
    /// [`CanFrame`].
    pub fn encode(&self, out: &mut [u8]) -> Result<usize, EncodeError> {
        let (kind, arg, digits) = match *self {
            Self::Transmit(frame) => return encode(&frame, out),
            Self::Open => (b'O', 0, 0),
            Self::ListenOnly => (b'L', 0, 0),
            Self::Close => (b'C', 0, 0),
            Self::Version => (b'V', 0, 0),
            Self::SerialNumber => (b'N', 0, 0),
            Self::StatusFlags => (b'F', 0, 0),
            Self::SetBitrate(rate) => (b'S', u32::from(rate.code()), 1),
            Self::SetBtr { btr0, btr1 } => (b's', u32::from(btr0) << 8 | u32::from(btr1), 4),
            Self::Timestamps(on) => (b'Z', u32::from(on), 1),
            Self::AcceptanceCode(code) => (b'M', code, 8),
            Self::AcceptanceMask(mask) => (b'm', mask, 8),
        };
        let mut w = Writer::new(out, 1 + digits + 1)?;
        w.byte(kind);
        w.hex(arg, digits);
        w.byte(CR);
        Ok(w.finish())
    }
}

/// Something the adapter tells the host.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Event<'a> {
    /// A frame received from the bus.
    Frame {
        /// The frame.
        frame: CanFrame,
        /// Milliseconds, 0..60 000, when timestamps are on.
        timestamp: Option<u16>,
    },
    /// CR alone: the last command succeeded.
    Ack,
    /// `z` or `Z` then CR: a `t` or `T` frame was queued for transmission.
    TxAck {
        /// `Z`, acknowledging an extended frame.
        extended: bool,
    },
    /// BELL: the last command failed.
    Bell,
    /// Any other reply line, without its CR, such as `V1013` to `V`, `NA123` to `N` or `F00`
    /// to `F`; its form varies between adapters.
    Response(&'a [u8]),
}

impl<'a> Event<'a> {
    /// Reads one reply line, without its terminator. A BELL is no line and is reported by the
    /// parser itself.
    ///
    /// # Errors
    ///
    /// [`ParseError::Unrecognized`] for a line that does not start with a letter or is not
    /// printable ASCII, and the frame errors.
    pub fn parse(line: &'a [u8]) -> Result<Self, ParseError> {
        let Some((&kind, rest)) = line.split_first() else {
            return Ok(Self::Ack);
        };
        match kind {
            b't' | b'T' | b'r' | b'R' => {
                let (frame, timestamp) = parse_frame(kind, rest, true)?;
                Ok(Self::Frame { frame, timestamp })
            }
            b'z' | b'Z' if rest.is_empty() => Ok(Self::TxAck {
                extended: kind == b'Z',
            }),
            b'd' | b'D' | b'b' | b'B' => Err(ParseError::Unsupported(kind)),
            _ if is_response(line) => Ok(Self::Response(line)),
            other => Err(ParseError::Unrecognized(other)),
        }
    }

    /// Device side: writes the event, terminator included, into `out` and returns its length.
    ///
    /// # Errors
    ///
    /// [`EncodeError::BufferTooSmall`], [`EncodeError::InvalidFrame`],
    /// [`EncodeError::InvalidResponse`].
    pub fn encode(&self, out: &mut [u8]) -> Result<usize, EncodeError> {
        match *self {
            Self::Frame { frame, timestamp } => write_frame(&frame, timestamp, out),
            Self::Ack => write_bytes(&[CR], out),
            Self::TxAck { extended } => write_bytes(if extended { b"Z\r" } else { b"z\r" }, out),
            Self::Bell => write_bytes(&[BELL], out),
            Self::Response(text) => {
                if !is_response(text) {
                    return Err(EncodeError::InvalidResponse);
                }
                let mut w = Writer::new(out, text.len() + 1)?;
                w.bytes(text);
                w.byte(CR);
                Ok(w.finish())
            }
        }
    }
}

fn write_bytes(bytes: &[u8], out: &mut [u8]) -> Result<usize, EncodeError> {
    let mut w = Writer::new(out, bytes.len())?;
    w.bytes(bytes);
    Ok(w.finish())
}

/// A line that [`Event::parse`] reads as [`Event::Response`].
fn is_response(line: &[u8]) -> bool {
    match line.split_first() {
        Some((&first, _)) if b"tTrRdDbB".contains(&first) => false,
        Some((&(b'z' | b'Z'), [])) => false,
        Some((first, _)) => first.is_ascii_alphabetic() && line.iter().all(|b| (b' '..=b'~').contains(b)),
        None => false,
    }
}

fn hex_digit(b: u8) -> Option<u32> {
    char::from(b).to_digit(16)
}

/// Exactly `digits` hex digits (at most 8), either case.
fn hex_exact(s: &[u8], digits: usize) -> Result<u32, ParseError> {
    if s.len() != digits {
        return Err(ParseError::InvalidLength);
    }
    s.iter()
        .try_fold(0u32, |acc, &b| Some(acc << 4 | hex_digit(b)?))
        .ok_or(ParseError::InvalidHex)
}

/// A frame line after its kind letter: id, DLC digit, data, and an optional timestamp.
fn parse_frame(
    kind: u8,
    body: &[u8],
    timestamp_allowed: bool,
) -> Result<(CanFrame, Option<u16>), ParseError> {
    let extended = kind.is_ascii_uppercase();
    let remote = kind.eq_ignore_ascii_case(&b'r');
    let id_digits = if extended { 8 } else { 3 };
    let (id, rest) = body
        .split_at_checked(id_digits)
        .ok_or(ParseError::InvalidLength)?;
    let (&dlc, rest) = rest.split_first().ok_or(ParseError::InvalidLength)?;
    let id = hex_exact(id, id_digits)?;
    let id: Id = if extended {
        ExtendedId::new(id).ok_or(ParseError::InvalidId)?.into()
    } else {
        let id = u16::try_from(id).map_err(|_| ParseError::InvalidId)?;
        StandardId::new(id).ok_or(ParseError::InvalidId)?.into()
    };
    let dlc = match dlc {
        b'0'..=b'8' => usize::from(dlc - b'0'),
        _ => return Err(ParseError::InvalidDlc),
    };
    let data_digits = if remote { 0 } else { 2 * dlc };
    let (data, rest) = rest
        .split_at_checked(data_digits)
        .ok_or(ParseError::InvalidLength)?;
    let timestamp = match rest.len() {
        0 => None,
        4 if timestamp_allowed => Some(hex_exact(rest, 4)? as u16),
        _ => return Err(ParseError::InvalidLength),
    };
    let frame = if remote {
        CanFrame::new_remote(id, dlc)
    } else {
        let mut bytes = [0u8; 8];
        for (byte, pair) in bytes.iter_mut().zip(data.chunks_exact(2)) {
            *byte = hex_exact(pair, 2)? as u8;
        }
        CanFrame::new(id, bytes.get(..dlc).unwrap_or_default())
    };
    // Both constructors accept every DLC 0..=8 read above.
    frame.map(|f| (f, timestamp)).ok_or(ParseError::InvalidDlc)
}

/// A line cut from the input stream.
enum Line<'a> {
    /// Text up to, not including, a CR.
    Text(&'a [u8]),
    /// A lone BELL (host side only).
    Bell,
    /// Text cut off by a BELL (host side only); the BELL is still to come.
    Unterminated,
    /// The buffer filled without a terminator; it was cleared.
    Overlong,
}

/// Splits a byte stream into lines with a fixed buffer.
///
/// The line last handed out stays in the buffer, so it can be borrowed, until the next call.
#[derive(Debug, Clone)]
struct LineBuffer {
    buf: [u8; LINE_CAPACITY],
    /// Bytes held.
    len: usize,
    /// Bytes at the front already handed out, dropped at the next call.
    consumed: usize,
    /// Dropping an over-long line until the next CR.
    discarding: bool,
    /// BELL ends a line: true for adapter output, where it is the error reply; false for host
    /// commands, where it is just a bad byte.
    bell_terminates: bool,
}

impl LineBuffer {
    const fn new(bell_terminates: bool) -> Self {
        Self {
            buf: [0; LINE_CAPACITY],
            len: 0,
            consumed: 0,
            discarding: false,
            bell_terminates,
        }
    }

    fn compact(&mut self) {
        if self.consumed > 0 {
            self.buf.copy_within(self.consumed..self.len, 0);
            self.len -= self.consumed;
            self.consumed = 0;
        }
    }

    fn push(&mut self, input: &[u8]) -> usize {
        self.compact();
        let mut used = 0;
        for &b in input {
            if self.discarding {
                if b == CR {
                    self.discarding = false;
                    used += 1;
                    continue;
                }
                if !(b == BELL && self.bell_terminates) {
                    used += 1;
                    continue;
                }
                // A BELL ends the discarded line and is itself news: keep it.
                self.discarding = false;
            }
            let Some(slot) = self.buf.get_mut(self.len) else {
                break;
            };
            *slot = b;
            self.len += 1;
            used += 1;
        }
        used
    }

    fn next_line(&mut self) -> Option<Line<'_>> {
        self.compact();
        // A LF after the CR (hosts and terminals that send CR LF) starts no line of its own.
        let lf = self.buf[..self.len].iter().take_while(|&&b| b == b'\n').count();
        self.consumed = lf;
        self.compact();
        let held = &self.buf[..self.len];
        let end = held
            .iter()
            .position(|&b| b == CR || (b == BELL && self.bell_terminates));
        match end {
            Some(i) if held[i] == CR => {
                self.consumed = i + 1;
                Some(Line::Text(&self.buf[..i]))
            }
            Some(0) => {
                self.consumed = 1;
                Some(Line::Bell)
            }
            Some(i) => {
                // Drop the fragment but keep the BELL for the next call.
                self.consumed = i;
                Some(Line::Unterminated)
            }
            None if self.len == LINE_CAPACITY => {
                self.len = 0;
                self.discarding = true;
                Some(Line::Overlong)
            }
            None => None,
        }
    }

    fn clear(&mut self) {
        *self = Self::new(self.bell_terminates);
    }
}

/// Host side: turns the adapter's byte stream into [`Event`]s.
///
/// Push bytes in, then pull events until `None`; repeat while [`SlcanParser::push`] leaves
/// input unconsumed. [`SlcanParser::feed`] does both. Holds at most [`LINE_CAPACITY`] bytes.
/// Real-time safe: no allocation, bounded work per byte.
#[derive(Debug, Clone)]
pub struct SlcanParser {
    lines: LineBuffer,
}

impl SlcanParser {
    /// An empty parser.
    pub const fn new() -> Self {
        Self {
            lines: LineBuffer::new(true),
        }
    }

    /// Takes as many bytes as the buffer has room for and returns how many. Returns less than
    /// `input.len()` only while complete lines wait to be pulled with
    /// [`SlcanParser::next_event`].
    #[must_use = "bytes not taken must be pushed again after pulling events"]
    pub fn push(&mut self, input: &[u8]) -> usize {
        self.lines.push(input)
    }

    /// The next event, `None` once every complete line has been read.
    pub fn next_event(&mut self) -> Option<Result<Event<'_>, ParseError>> {
        Some(match self.lines.next_line()? {
            Line::Text(line) => Event::parse(line),
            Line::Bell => Ok(Event::Bell),
            Line::Unterminated => Err(ParseError::Unterminated),
            Line::Overlong => Err(ParseError::Overlong),
        })
    }

    /// Pushes all of `input`, handing each event to `on_event` as it completes.
    pub fn feed(&mut self, mut input: &[u8], mut on_event: impl FnMut(Result<Event<'_>, ParseError>)) {
        loop {
            let used = self.push(input);
            input = &input[used..];
            while let Some(event) = self.next_event() {
                on_event(event);
            }
            // After the drain the buffer has room, so each round takes at least one byte.
            if input.is_empty() {
                break;
            }
        }
    }

    /// Forgets any partial line, as after reopening the port.
    pub fn reset(&mut self) {
        self.lines.clear();
    }
}

impl Default for SlcanParser {
    fn default() -> Self {
        Self::new()
    }
}

/// Device side: turns the host's byte stream into [`Command`]s, for an emulated adapter.
///
/// Used as [`SlcanParser`]; a malformed line comes out as an error, which an adapter answers
/// with [`Event::Bell`].
#[derive(Debug, Clone)]
pub struct SlcanCommandParser {
    lines: LineBuffer,
}

impl SlcanCommandParser {
    /// An empty parser.
    pub const fn new() -> Self {
        Self {
            lines: LineBuffer::new(false),
        }
    }

    /// As [`SlcanParser::push`].
    #[must_use = "bytes not taken must be pushed again after pulling commands"]
    pub fn push(&mut self, input: &[u8]) -> usize {
        self.lines.push(input)
    }

    /// The next command, `None` once every complete line has been read.
    pub fn next_command(&mut self) -> Option<Result<Command, ParseError>> {
        Some(match self.lines.next_line()? {
            Line::Text(line) => Command::parse(line),
            // BELL does not end host lines, so these two cannot occur; map them all the same.
            Line::Bell | Line::Unterminated => Err(ParseError::Unterminated),
            Line::Overlong => Err(ParseError::Overlong),
        })
    }

    /// Pushes all of `input`, handing each command to `on_command` as it completes.
    pub fn feed(&mut self, mut input: &[u8], mut on_command: impl FnMut(Result<Command, ParseError>)) {
        loop {
            let used = self.push(input);
            input = &input[used..];
            while let Some(command) = self.next_command() {
                on_command(command);
            }
            if input.is_empty() {
                break;
            }
        }
    }

    /// Forgets any partial line.
    pub fn reset(&mut self) {
        self.lines.clear();
    }
}

impl Default for SlcanCommandParser {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn std_id(raw: u16) -> StandardId {
        StandardId::new(raw).unwrap()
    }

    fn ext_id(raw: u32) -> ExtendedId {
        ExtendedId::new(raw).unwrap()
    }

    fn line<F: Frame>(frame: &F) -> Vec<u8> {
        let mut out = [0; MAX_FRAME_LINE];
        let n = encode(frame, &mut out).unwrap();
        out[..n].to_vec()
    }

    /// Owned copy of an event, so tests can collect them.
    #[derive(Debug, PartialEq)]
    enum Owned {
        Frame(CanFrame, Option<u16>),
        Ack,
        TxAck(bool),
        Bell,
        Response(Vec<u8>),
        Error(ParseError),
    }

    fn events(chunks: &[&[u8]]) -> Vec<Owned> {
        let mut parser = SlcanParser::new();
        let mut out = Vec::new();
        for chunk in chunks {
            parser.feed(chunk, |e| {
                out.push(match e {
                    Ok(Event::Frame { frame, timestamp }) => Owned::Frame(frame, timestamp),
                    Ok(Event::Ack) => Owned::Ack,
                    Ok(Event::TxAck { extended }) => Owned::TxAck(extended),
                    Ok(Event::Bell) => Owned::Bell,
                    Ok(Event::Response(r)) => Owned::Response(r.to_vec()),
                    Err(e) => Owned::Error(e),
                })
            });
        }
        out
    }

    fn commands(input: &[u8]) -> Vec<Result<Command, ParseError>> {
        let mut parser = SlcanCommandParser::new();
        let mut out = Vec::new();
        parser.feed(input, |c| out.push(c));
        out
    }

    #[test]
    fn frame_constructors_validate() {
        let f = CanFrame::new(std_id(0x7FF), &[1, 2, 3]).unwrap();
        assert_eq!(
            (f.dlc(), f.data(), f.is_standard(), f.is_data_frame()),
            (3, &[1, 2, 3][..], true, true)
        );
        assert!(CanFrame::new(std_id(1), &[0; 9]).is_none());
        assert!(CanFrame::new(std_id(1), &[0; 8]).is_some());
        let r = CanFrame::new_remote(ext_id(0x1FFF_FFFF), 8).unwrap();
        assert_eq!(
            (r.dlc(), r.data(), r.is_extended(), r.is_remote_frame()),
            (8, &[][..], true, true)
        );
        assert!(CanFrame::new_remote(std_id(1), 9).is_none());
        assert_eq!(CanFrame::new(std_id(5), &[]).unwrap().data(), &[] as &[u8]);
        // Identifier boundaries come from embedded-can's newtypes.
        assert!(StandardId::new(0x800).is_none() && ExtendedId::new(0x2000_0000).is_none());
    }

    #[test]
    fn encodes_known_lines() {
        let data = [0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88];
        assert_eq!(
            line(&CanFrame::new(std_id(0x123), &data).unwrap()),
            b"t12381122334455667788\r"
        );
        assert_eq!(
            line(&CanFrame::new(ext_id(0x1FFF_FFFF), &[]).unwrap()),
            b"T1FFFFFFF0\r"
        );
        assert_eq!(
            line(&CanFrame::new(std_id(0x0AB), &[0xFE, 0x0C]).unwrap()),
            b"t0AB2FE0C\r"
        );
        assert_eq!(line(&CanFrame::new_remote(std_id(0x123), 0).unwrap()), b"r1230\r");
        assert_eq!(
            line(&CanFrame::new_remote(ext_id(1), 4).unwrap()),
            b"R000000014\r"
        );
        let mut out = [0; MAX_FRAME_LINE];
        let f = CanFrame::new(ext_id(0x1FFF_FFFF), &[0xFF; 8]).unwrap();
        assert_eq!(encode_with_timestamp(&f, 0xEA5F, &mut out), Ok(MAX_FRAME_LINE));
        assert_eq!(&out[..], b"T1FFFFFFF8FFFFFFFFFFFFFFFFEA5F\r");
    }

    #[test]
    fn encode_checks_the_buffer() {
        let f = CanFrame::new(std_id(0x123), &[1, 2]).unwrap();
        let mut out = [0; 9];
        assert_eq!(
            encode(&f, &mut out),
            Err(EncodeError::BufferTooSmall { needed: 10 })
        );
        assert_eq!(out, [0; 9], "nothing written on error");
        let mut out = [0; 10];
        assert_eq!(encode(&f, &mut out), Ok(10));
        assert_eq!(
            Command::Open.encode(&mut [0; 1]),
            Err(EncodeError::BufferTooSmall { needed: 2 })
        );
    }

    /// A foreign `Frame` implementation that breaks the trait's contract.
    struct Liar {
        dlc: usize,
        data: [u8; 9],
    }

    impl Frame for Liar {
        fn new(_: impl Into<Id>, _: &[u8]) -> Option<Self> {
            None
        }
        fn new_remote(_: impl Into<Id>, _: usize) -> Option<Self> {
            None
        }
        fn is_extended(&self) -> bool {
            false
        }
        fn is_remote_frame(&self) -> bool {
            false
        }
        fn id(&self) -> Id {
            StandardId::ZERO.into()
        }
        fn dlc(&self) -> usize {
            self.dlc
        }
        fn data(&self) -> &[u8] {
            &self.data
        }
    }

    #[test]
    fn encode_refuses_invalid_foreign_frames() {
        let mut out = [0; 64];
        assert_eq!(
            encode(&Liar { dlc: 9, data: [0; 9] }, &mut out),
            Err(EncodeError::InvalidFrame)
        );
        assert_eq!(
            encode(&Liar { dlc: 2, data: [0; 9] }, &mut out),
            Err(EncodeError::InvalidFrame)
        );
    }

    #[test]
    fn parses_known_lines() {
        let data = [0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88];
        assert_eq!(
            events(&[b"t12381122334455667788\r"]),
            [Owned::Frame(CanFrame::new(std_id(0x123), &data).unwrap(), None)]
        );
        assert_eq!(
            events(&[b"t7ff2abCD\rR1FFFFFFF8\r"]),
            [
                Owned::Frame(CanFrame::new(std_id(0x7FF), &[0xAB, 0xCD]).unwrap(), None),
                Owned::Frame(CanFrame::new_remote(ext_id(0x1FFF_FFFF), 8).unwrap(), None),
            ]
        );
        assert_eq!(
            events(&[b"\rz\rZ\r\x07V1013\rF00\r"]),
            [
                Owned::Ack,
                Owned::TxAck(false),
                Owned::TxAck(true),
                Owned::Bell,
                Owned::Response(b"V1013".to_vec()),
                Owned::Response(b"F00".to_vec()),
            ]
        );
    }

    #[test]
    fn tolerates_timestamps_on_receive_only() {
        let f = CanFrame::new(std_id(0x123), &[0xAA]).unwrap();
        assert_eq!(events(&[b"t1231AAEA5F\r"]), [Owned::Frame(f, Some(0xEA5F))]);
        let r = CanFrame::new_remote(std_id(0x123), 2).unwrap();
        assert_eq!(events(&[b"r12320001\r"]), [Owned::Frame(r, Some(1))]);
        assert_eq!(
            events(&[b"t1231AAEA5\r"]),
            [Owned::Error(ParseError::InvalidLength)]
        );
        assert_eq!(
            events(&[b"t1231AAEA5G\r"]),
            [Owned::Error(ParseError::InvalidHex)]
        );
        assert_eq!(commands(b"t1231AAEA5F\r"), [Err(ParseError::InvalidLength)]);
    }

    #[test]
    fn refuses_bad_frames() {
        let cases: [(&[u8], ParseError); 10] = [
            (b"t8000\r", ParseError::InvalidId),
            (b"tFFF0\r", ParseError::InvalidId),
            (b"T200000000\r", ParseError::InvalidId),
            (b"t1239001122334455667788\r", ParseError::InvalidDlc),
            (b"t123x\r", ParseError::InvalidDlc),
            (b"t12\r", ParseError::InvalidLength),
            (b"t1232AA\r", ParseError::InvalidLength),
            (b"t1G30\r", ParseError::InvalidHex),
            (b"t1231zz\r", ParseError::InvalidHex),
            (b"d1230\r", ParseError::Unsupported(b'd')),
        ];
        for (input, err) in cases {
            assert_eq!(
                events(&[input]),
                [Owned::Error(err)],
                "{:?}",
                String::from_utf8_lossy(input)
            );
        }
        assert_eq!(
            events(&[b"\x00\xff\r"]),
            [Owned::Error(ParseError::Unrecognized(0))]
        );
        assert_eq!(events(&[b"zz\r"]), [Owned::Response(b"zz".to_vec())]);
    }

    #[test]
    fn any_chunking_gives_the_same_events() {
        let stream: &[u8] = b"t12381122334455667788\r\x07T1FFFFFFF0\rV1013\r\r";
        let whole = events(&[stream]);
        assert_eq!(whole.len(), 5);
        for split in 0..=stream.len() {
            let (a, b) = stream.split_at(split);
            assert_eq!(events(&[a, b]), whole, "split at {split}");
        }
        let bytes: Vec<&[u8]> = stream.chunks(1).collect();
        assert_eq!(events(&bytes), whole);
    }

    #[test]
    fn resyncs_after_garbage_and_overlong_lines() {
        let f = CanFrame::new(std_id(0x123), &[]).unwrap();
        assert_eq!(
            events(&[b"\x00\x13garbage\rt1230\r"]),
            [Owned::Error(ParseError::Unrecognized(0)), Owned::Frame(f, None)]
        );
        // A line far longer than the buffer is reported once, then dropped up to its CR.
        let mut long = vec![b'A'; 500];
        long.extend_from_slice(b"\rt1230\r");
        assert_eq!(
            events(&[&long]),
            [Owned::Error(ParseError::Overlong), Owned::Frame(f, None)]
        );
        let chunks: Vec<&[u8]> = long.chunks(7).collect();
        assert_eq!(
            events(&chunks),
            [Owned::Error(ParseError::Overlong), Owned::Frame(f, None)]
        );
        // Exactly one byte too many for the buffer.
        let mut edge = vec![b'V'; LINE_CAPACITY];
        edge.extend_from_slice(b"\rt1230\r");
        assert_eq!(
            events(&[&edge]),
            [Owned::Error(ParseError::Overlong), Owned::Frame(f, None)]
        );
        // The longest line that fits.
        let mut fits = vec![b'V'; LINE_CAPACITY - 1];
        fits.push(CR);
        assert_eq!(
            events(&[&fits]),
            [Owned::Response(fits[..LINE_CAPACITY - 1].to_vec())]
        );
    }

    #[test]
    fn bell_cuts_lines_and_ends_discarding() {
        assert_eq!(
            events(&[b"t12\x07"]),
            [Owned::Error(ParseError::Unterminated), Owned::Bell]
        );
        let mut long = vec![b'A'; 100];
        long.push(BELL);
        assert_eq!(
            events(&[&long]),
            [Owned::Error(ParseError::Overlong), Owned::Bell]
        );
    }

    #[test]
    fn crlf_is_tolerated() {
        let f = CanFrame::new(std_id(0x123), &[]).unwrap();
        assert_eq!(
            events(&[b"t1230\r\n", b"\n\x07"]),
            [Owned::Frame(f, None), Owned::Bell]
        );
        assert_eq!(commands(b"O\r\nC\r\n"), [Ok(Command::Open), Ok(Command::Close)]);
    }

    #[test]
    fn push_stops_when_full_and_resumes() {
        let mut p = SlcanParser::new();
        let acks = [CR; 100];
        let used = p.push(&acks);
        assert_eq!(used, LINE_CAPACITY);
        let mut n = 0;
        while let Some(e) = p.next_event() {
            assert_eq!(e, Ok(Event::Ack));
            n += 1;
        }
        assert_eq!(n, LINE_CAPACITY);
        assert_eq!(p.push(&acks[used..]), 100 - LINE_CAPACITY);
        p.reset();
        assert!(p.next_event().is_none());
    }

    #[test]
    fn parses_the_command_set() {
        let f = CanFrame::new(std_id(0x123), &[0x11, 0x22]).unwrap();
        let input =
            b"\rO\rL\rC\rS8\rS0\rS9\rs031C\rt12321122\rr1230\rV\rN\rF\rZ1\rZ0\rM00000000\rmFFFFFFFF\r";
        assert_eq!(
            commands(input),
            [
                Err(ParseError::Empty),
                Ok(Command::Open),
                Ok(Command::ListenOnly),
                Ok(Command::Close),
                Ok(Command::SetBitrate(Bitrate::M1)),
                Ok(Command::SetBitrate(Bitrate::K10)),
                Ok(Command::SetBitrate(Bitrate::K83_3)),
                Ok(Command::SetBtr {
                    btr0: 0x03,
                    btr1: 0x1C
                }),
                Ok(Command::Transmit(f)),
                Ok(Command::Transmit(CanFrame::new_remote(std_id(0x123), 0).unwrap())),
                Ok(Command::Version),
                Ok(Command::SerialNumber),
                Ok(Command::StatusFlags),
                Ok(Command::Timestamps(true)),
                Ok(Command::Timestamps(false)),
                Ok(Command::AcceptanceCode(0)),
                Ok(Command::AcceptanceMask(0xFFFF_FFFF)),
            ]
        );
        assert_eq!(Bitrate::M1.bits_per_second(), 1_000_000);
        assert_eq!(Bitrate::from_code(7), Some(Bitrate::K750));
        assert_eq!(Bitrate::from_code(10), None);
        for b in Bitrate::ALL {
            assert_eq!(Bitrate::from_bits_per_second(b.bits_per_second()), Some(b));
        }
        assert_eq!(Bitrate::from_bits_per_second(83_333), Some(Bitrate::K83_3));
        assert_eq!(Bitrate::from_bits_per_second(800_000), None);
        assert_eq!(Bitrate::from_bits_per_second(0), None);
    }

    #[test]
    fn refuses_bad_commands() {
        let cases: [(&[u8], ParseError); 10] = [
            (b"SA", ParseError::InvalidArgument),
            (b"S", ParseError::InvalidLength),
            (b"S88", ParseError::InvalidLength),
            (b"OO", ParseError::InvalidLength),
            (b"s031", ParseError::InvalidLength),
            (b"s03XC", ParseError::InvalidHex),
            (b"Z2", ParseError::InvalidArgument),
            (b"M0000", ParseError::InvalidLength),
            (b"x", ParseError::Unrecognized(b'x')),
            (b"B1230", ParseError::Unsupported(b'B')),
        ];
        for (input, err) in cases {
            assert_eq!(
                Command::parse(input),
                Err(err),
                "{:?}",
                String::from_utf8_lossy(input)
            );
        }
        // BELL is an ordinary bad byte in host input, not a terminator.
        assert_eq!(
            commands(b"O\x07\rC\r"),
            [Err(ParseError::InvalidLength), Ok(Command::Close)]
        );
        let mut long = vec![b'O'; 200];
        long.extend_from_slice(b"\rC\r");
        assert_eq!(commands(&long), [Err(ParseError::Overlong), Ok(Command::Close)]);
    }

    #[test]
    fn encodes_commands() {
        let mut out = [0; 32];
        let mut enc = |c: Command| {
            let n = c.encode(&mut out).unwrap();
            out[..n].to_vec()
        };
        assert_eq!(enc(Command::Open), b"O\r");
        assert_eq!(enc(Command::Close), b"C\r");
        assert_eq!(enc(Command::SetBitrate(Bitrate::M1)), b"S8\r");
        assert_eq!(
            enc(Command::SetBtr {
                btr0: 0x03,
                btr1: 0x1C
            }),
            b"s031C\r"
        );
        assert_eq!(enc(Command::Timestamps(true)), b"Z1\r");
        assert_eq!(enc(Command::AcceptanceMask(0xDEAD_BEEF)), b"mDEADBEEF\r");
        assert_eq!(enc(Command::Version), b"V\r");
    }

    #[test]
    fn encodes_events() {
        let mut out = [0; 64];
        let mut enc = |e: Event<'_>| e.encode(&mut out).map(|n| out[..n].to_vec());
        assert_eq!(enc(Event::Ack), Ok(b"\r".to_vec()));
        assert_eq!(enc(Event::Bell), Ok(vec![BELL]));
        assert_eq!(enc(Event::TxAck { extended: true }), Ok(b"Z\r".to_vec()));
        assert_eq!(enc(Event::Response(b"V1013")), Ok(b"V1013\r".to_vec()));
        for bad in [&b""[..], b"t123", b"z", b"V1\r", b"1abc", b"V\x07"] {
            assert_eq!(enc(Event::Response(bad)), Err(EncodeError::InvalidResponse));
        }
    }

    fn arb_frame() -> impl Strategy<Value = CanFrame> {
        let id = prop_oneof![
            (0..=0x7FFu16).prop_map(|raw| Id::from(std_id(raw))),
            (0..=0x1FFF_FFFFu32).prop_map(|raw| Id::from(ext_id(raw))),
        ];
        (id, any::<bool>(), proptest::collection::vec(any::<u8>(), 0..=8)).prop_map(|(id, remote, data)| {
            if remote {
                CanFrame::new_remote(id, data.len()).unwrap()
            } else {
                CanFrame::new(id, &data).unwrap()
            }
        })
    }

    fn arb_command() -> impl Strategy<Value = Command> {
        prop_oneof![
            Just(Command::Open),
            Just(Command::ListenOnly),
            Just(Command::Close),
            Just(Command::Version),
            Just(Command::SerialNumber),
            Just(Command::StatusFlags),
            (0..10u8).prop_map(|c| Command::SetBitrate(Bitrate::from_code(c).unwrap())),
            any::<(u8, u8)>().prop_map(|(btr0, btr1)| Command::SetBtr { btr0, btr1 }),
            any::<bool>().prop_map(Command::Timestamps),
            any::<u32>().prop_map(Command::AcceptanceCode),
            any::<u32>().prop_map(Command::AcceptanceMask),
            arb_frame().prop_map(Command::Transmit),
        ]
    }

    /// Splits `bytes` at the given fractions.
    fn chunked(bytes: &[u8], cuts: &[usize]) -> Vec<Vec<u8>> {
        let mut points: Vec<usize> = cuts.iter().map(|c| c % (bytes.len() + 1)).collect();
        points.sort_unstable();
        let mut out = Vec::new();
        let mut start = 0;
        for p in points.into_iter().chain([bytes.len()]) {
            out.push(bytes[start..p].to_vec());
            start = p;
        }
        out
    }

    proptest! {
        #[test]
        fn parsers_never_panic(
            input in proptest::collection::vec(
                prop_oneof![any::<u8>(), Just(CR), Just(BELL), Just(b't'), Just(b'0')], 0..400),
            cuts in proptest::collection::vec(any::<usize>(), 0..8),
        ) {
            let chunks = chunked(&input, &cuts);
            let mut host = SlcanParser::new();
            let mut device = SlcanCommandParser::new();
            let (mut n_events, mut n_commands) = (0, 0);
            for chunk in &chunks {
                host.feed(chunk, |_| n_events += 1);
                device.feed(chunk, |_| n_commands += 1);
            }
            // At most one event per terminator, plus one per overflow and per cut-off line.
            let terminators = input.iter().filter(|&&b| b == CR || b == BELL).count();
            prop_assert!(n_events <= 2 * terminators + input.len() / LINE_CAPACITY);
            prop_assert!(n_commands <= terminators + input.len() / LINE_CAPACITY);
        }

        #[test]
        fn frames_round_trip_through_the_stream(
            frames in proptest::collection::vec((arb_frame(), proptest::option::of(any::<u16>())), 0..12),
            cuts in proptest::collection::vec(any::<usize>(), 0..8),
        ) {
            let mut stream = Vec::new();
            for (frame, ts) in &frames {
                let mut out = [0; MAX_FRAME_LINE];
                let n = Event::Frame { frame: *frame, timestamp: *ts }.encode(&mut out).unwrap();
                stream.extend_from_slice(&out[..n]);
            }
            let chunks = chunked(&stream, &cuts);
            let chunks: Vec<&[u8]> = chunks.iter().map(Vec::as_slice).collect();
            let expected: Vec<Owned> = frames.iter().map(|&(f, ts)| Owned::Frame(f, ts)).collect();
            prop_assert_eq!(events(&chunks), expected);
        }

        #[test]
        fn commands_round_trip_through_the_stream(
            cmds in proptest::collection::vec(arb_command(), 0..12),
            cuts in proptest::collection::vec(any::<usize>(), 0..8),
        ) {
            let mut stream = Vec::new();
            for cmd in &cmds {
                let mut out = [0; MAX_FRAME_LINE];
                let n = cmd.encode(&mut out).unwrap();
                stream.extend_from_slice(&out[..n]);
            }
            let mut parser = SlcanCommandParser::new();
            let mut got = Vec::new();
            for chunk in chunked(&stream, &cuts) {
                parser.feed(&chunk, |c| got.push(c));
            }
            let expected: Vec<_> = cmds.iter().copied().map(Ok).collect();
            prop_assert_eq!(got, expected);
        }

        #[test]
        fn responses_round_trip(text in "[A-Za-z][ -~]{0,40}") {
            let mut out = [0; 64];
            match Event::Response(text.as_bytes()).encode(&mut out) {
                Ok(n) => {
                    let events = events(&[&out[..n]]);
                    prop_assert_eq!(events, [Owned::Response(text.into_bytes())]);
                }
                Err(e) => {
                    prop_assert_eq!(e, EncodeError::InvalidResponse);
                    let first = text.as_bytes()[0];
                    prop_assert!(b"tTrRdDbB".contains(&first) || text == "z" || text == "Z");
                }
            }
        }
    }
}
