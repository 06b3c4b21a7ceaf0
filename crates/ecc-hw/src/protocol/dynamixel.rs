//! DYNAMIXEL Protocol 2.0, the packet protocol of ROBOTIS X-series servos, both ways.
//!
//! # Sources
//!
//! - ROBOTIS e-manual, "Protocol 2.0": packet layout, instructions, the status error byte, byte
//!   stuffing and the worked examples used as test vectors below (PING, READ, WRITE, SYNC_READ,
//!   SYNC_WRITE, BULK_READ).
//! - ROBOTIS e-manual, "CRC calculation", and the official SDK (`dynamixel_sdk`,
//!   `protocol2_packet_handler.py`: `updateCRC`, `addStuffing`, `removeStuffing`, `rxPacket`):
//!   what hosts actually send and accept.
//!
//! # Packets
//!
//! ```text
//! FF FF FD 00 | ID | LEN_L LEN_H | INST | params … | CRC_L CRC_H
//! ```
//!
//! `LEN` counts INST, the (stuffed) parameters and the CRC. A status packet is an instruction
//! packet with INST = `0x55` whose first parameter is the error byte ([`StatusError`]). The CRC
//! is CRC-16 with polynomial `0x8005`, init 0, no reflection, no final xor — the catalogue's
//! CRC-16/UMTS (alias BUYPASS) — over every byte from the header to the last parameter, *after*
//! stuffing.
//!
//! # Byte stuffing
//!
//! So that a header can never appear inside a packet, the sender inserts `FD` after every
//! `FF FF FD` in the instruction and parameter bytes (`FF FF FD` → `FF FF FD FD`), adjusts `LEN`
//! and computes the CRC over the stuffed bytes. The receiver checks the CRC, then removes the
//! inserted bytes. [`PacketWriter`] stuffs as it writes; [`PacketParser`] unstuffs in place.
//! The receiving side is lenient, as the SDK is: an `FF FF FD` followed by anything but `FD`
//! (a sender that did not stuff) keeps the byte. A whole header `FF FF FD 00` inside the
//! instruction and parameters is another matter: no sender that stuffs can produce it, and it
//! is what a packet cut short looks like when its length field runs on into the next packet.
//! Such a packet is dropped ([`ParseError::RunsIntoHeader`]) before its CRC is looked at, since
//! the CRC of the merged bytes passes once in 65 536 and would hand out a reading made of two
//! packets. The SDK accepts it; a controller must not.
//!
//! # Sides
//!
//! A host builds [`Instruction`]s with [`Instruction::encode`] and reads [`Status`] packets from
//! a [`PacketParser`]; a device — the virtual robot's servos — parses instructions with the same
//! parser ([`Packet::instruction`]) and answers with [`Status::encode`]. Nothing allocates and
//! nothing panics on any input.
//!
//! ```
//! use ecc_hw::protocol::dynamixel::{Instruction, PacketParser, Status, StatusError};
//!
//! let mut buf = [0u8; 32];
//! let n = Instruction::Ping.encode(1, &mut buf).unwrap();
//! assert_eq!(&buf[..n], [0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x03, 0x00, 0x01, 0x19, 0x4E]);
//!
//! // The servo's answer (model 1030, firmware 38), arriving in two pieces after some noise.
//! let status = Status { id: 1, error: StatusError::NONE, data: &[0x06, 0x04, 0x26] };
//! let n = status.encode(&mut buf).unwrap();
//! let mut parser = PacketParser::<64>::new();
//! parser.push(&[0x00, 0x13]);
//! parser.push(&buf[..5]);
//! assert!(parser.next_packet().is_none());
//! parser.push(&buf[5..n]);
//! let packet = parser.next_packet().unwrap().unwrap();
//! assert_eq!(packet.status().unwrap(), status);
//! ```

use core::fmt;

/// The header, reserved byte included: it starts every packet.
pub const HEADER: [u8; 4] = [0xFF, 0xFF, 0xFD, 0x00];
/// The id every device obeys; only PING and the sync/bulk reads are answered when it is used.
pub const BROADCAST_ID: u8 = 0xFE;
/// The largest device id (253 and 255 are never ids, so they cannot mimic a header).
pub const MAX_ID: u8 = 0xFC;
/// Bytes of an instruction packet around its parameters: header 4, id, length 2, INST, CRC 2.
pub const INSTRUCTION_OVERHEAD: usize = 10;
/// Bytes of a status packet around its data: [`INSTRUCTION_OVERHEAD`] plus the error byte.
pub const STATUS_OVERHEAD: usize = 11;

/// Instruction codes.
pub mod inst {
    /// Is a device there; answered with model number and firmware version.
    pub const PING: u8 = 0x01;
    /// Read from the control table.
    pub const READ: u8 = 0x02;
    /// Write to the control table.
    pub const WRITE: u8 = 0x03;
    /// Register a write for a later ACTION.
    pub const REG_WRITE: u8 = 0x04;
    /// Execute registered writes.
    pub const ACTION: u8 = 0x05;
    /// Factory reset.
    pub const FACTORY_RESET: u8 = 0x06;
    /// Reboot.
    pub const REBOOT: u8 = 0x08;
    /// Clear (multi-turn information, errors).
    pub const CLEAR: u8 = 0x10;
    /// A status packet (the devices' answer).
    pub const STATUS: u8 = 0x55;
    /// Read the same item of several devices.
    pub const SYNC_READ: u8 = 0x82;
    /// Write the same item of several devices.
    pub const SYNC_WRITE: u8 = 0x83;
    /// Read different items of several devices.
    pub const BULK_READ: u8 = 0x92;
    /// Write different items of several devices.
    pub const BULK_WRITE: u8 = 0x93;
}

/// CRC-16/UMTS: polynomial `0x8005`, init 0, no reflection, xorout 0 — the ROBOTIS SDK's
/// table-driven `updateCRC` computes exactly this.
const CRC16: crc::Crc<u16> = crc::Crc::<u16>::new(&crc::CRC_16_UMTS);

/// The packet CRC of `bytes` (header to last parameter, stuffed).
pub fn crc16(bytes: &[u8]) -> u16 {
    CRC16.checksum(bytes)
}

/// The instruction-processing error in a status packet's error byte (bits 0–6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorNumber {
    /// `0x01`: the instruction could not be processed.
    ResultFail,
    /// `0x02`: undefined instruction, or ACTION without REG_WRITE.
    Instruction,
    /// `0x03`: the instruction packet's CRC did not match.
    Crc,
    /// `0x04`: the value is outside the item's range.
    DataRange,
    /// `0x05`: the data is shorter than the item (2 bytes written to a 4-byte item).
    DataLength,
    /// `0x06`: the value is outside a configured limit (goal current beyond Current Limit).
    DataLimit,
    /// `0x07`: the item is read-only, undefined, or EEPROM while torque is on.
    Access,
    /// A code the protocol does not define (`0x08..=0x7F`).
    Unknown(u8),
}

impl ErrorNumber {
    /// The 7-bit code.
    pub const fn code(self) -> u8 {
        match self {
            Self::ResultFail => 1,
            Self::Instruction => 2,
            Self::Crc => 3,
            Self::DataRange => 4,
            Self::DataLength => 5,
            Self::DataLimit => 6,
            Self::Access => 7,
            Self::Unknown(c) => c & 0x7F,
        }
    }

    /// The error for a non-zero 7-bit code; `None` for 0 (no error).
    pub const fn from_code(code: u8) -> Option<Self> {
        Some(match code & 0x7F {
            0 => return None,
            1 => Self::ResultFail,
            2 => Self::Instruction,
            3 => Self::Crc,
            4 => Self::DataRange,
            5 => Self::DataLength,
            6 => Self::DataLimit,
            7 => Self::Access,
            c => Self::Unknown(c),
        })
    }
}

impl fmt::Display for ErrorNumber {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::ResultFail => f.write_str("result fail"),
            Self::Instruction => f.write_str("instruction error"),
            Self::Crc => f.write_str("CRC error"),
            Self::DataRange => f.write_str("data range error"),
            Self::DataLength => f.write_str("data length error"),
            Self::DataLimit => f.write_str("data limit error"),
            Self::Access => f.write_str("access error"),
            Self::Unknown(c) => write!(f, "unknown error {c}"),
        }
    }
}

/// A status packet's error byte: the alert bit (`0x80`, a hardware error — see the servo's
/// Hardware Error Status item) and an [`ErrorNumber`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct StatusError(pub u8);

impl StatusError {
    /// No error, no alert.
    pub const NONE: Self = Self(0);
    /// The alert bit.
    pub const ALERT: u8 = 0x80;

    /// The error byte for `number` (or none), with the alert bit if `alert`.
    pub const fn new(alert: bool, number: Option<ErrorNumber>) -> Self {
        let n = match number {
            Some(n) => n.code(),
            None => 0,
        };
        Self(if alert { n | Self::ALERT } else { n })
    }

    /// Whether the device reports a hardware error.
    pub const fn alert(self) -> bool {
        self.0 & Self::ALERT != 0
    }

    /// The instruction-processing error, if any.
    pub const fn number(self) -> Option<ErrorNumber> {
        ErrorNumber::from_code(self.0)
    }

    /// Whether the byte is all clear.
    pub const fn is_ok(self) -> bool {
        self.0 == 0
    }
}

impl fmt::Display for StatusError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.number(), self.alert()) {
            (None, false) => f.write_str("no error"),
            (Some(n), false) => write!(f, "{n}"),
            (None, true) => f.write_str("hardware alert"),
            (Some(n), true) => write!(f, "{n}, hardware alert"),
        }
    }
}

/// Why a packet could not be written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum EncodeError {
    /// The output buffer is too small for the stuffed packet.
    BufferTooSmall,
    /// Parameters that the instruction cannot carry: a SYNC_WRITE whose data is not a whole
    /// number of `1 + length` records, an id above [`MAX_ID`] where one is required, a length
    /// field that overflows.
    InvalidParameters,
}

impl fmt::Display for EncodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BufferTooSmall => f.write_str("output buffer too small for the packet"),
            Self::InvalidParameters => f.write_str("parameters do not fit the instruction"),
        }
    }
}

impl std::error::Error for EncodeError {}

/// Writes one packet, stuffing as it goes: [`PacketWriter::new`], any number of
/// [`PacketWriter::push`]es of instruction parameters, then [`PacketWriter::finish`], which
/// fills in the length and the CRC. A push that does not fit is remembered and reported by
/// `finish`, so callers need not check every push.
#[derive(Debug)]
pub struct PacketWriter<'a> {
    out: &'a mut [u8],
    pos: usize,
    /// The last two *unstuffed* bytes written after the length field: stuffing looks for the
    /// pattern in the original data, as the SDK's `addStuffing` does.
    prev: [u8; 2],
    overflow: bool,
}

impl<'a> PacketWriter<'a> {
    /// Starts a packet to `id` with instruction code `instruction`.
    ///
    /// # Errors
    /// [`EncodeError::BufferTooSmall`] if not even an empty packet fits.
    pub fn new(out: &'a mut [u8], id: u8, instruction: u8) -> Result<Self, EncodeError> {
        if out.len() < INSTRUCTION_OVERHEAD {
            return Err(EncodeError::BufferTooSmall);
        }
        out[..4].copy_from_slice(&HEADER);
        out[4] = id;
        let mut w = Self {
            out,
            pos: 7,
            // The length bytes never read FF FF (packets are far shorter), so stuffing starts
            // clean at the instruction byte.
            prev: [0, 0],
            overflow: false,
        };
        w.push_byte(instruction);
        Ok(w)
    }

    /// Appends parameter bytes.
    pub fn push(&mut self, bytes: &[u8]) -> &mut Self {
        for &b in bytes {
            self.push_byte(b);
        }
        self
    }

    /// Appends a little-endian u16.
    pub fn push_u16(&mut self, v: u16) -> &mut Self {
        self.push(&v.to_le_bytes())
    }

    fn push_byte(&mut self, b: u8) {
        self.put(b);
        if self.prev == [0xFF, 0xFF] && b == 0xFD {
            self.put(0xFD);
        }
        self.prev = [self.prev[1], b];
    }

    fn put(&mut self, b: u8) {
        match self.out.get_mut(self.pos) {
            Some(slot) => {
                *slot = b;
                self.pos += 1;
            }
            None => self.overflow = true,
        }
    }

    /// Writes length and CRC; returns the packet's length in bytes.
    ///
    /// # Errors
    /// [`EncodeError::BufferTooSmall`] if any push or the CRC did not fit;
    /// [`EncodeError::InvalidParameters`] if the length field overflows.
    pub fn finish(self) -> Result<usize, EncodeError> {
        let total = self.pos + 2;
        if self.overflow || total > self.out.len() {
            return Err(EncodeError::BufferTooSmall);
        }
        let len = u16::try_from(total - 7).map_err(|_| EncodeError::InvalidParameters)?;
        self.out[5..7].copy_from_slice(&len.to_le_bytes());
        let crc = crc16(&self.out[..self.pos]);
        self.out[self.pos..total].copy_from_slice(&crc.to_le_bytes());
        Ok(total)
    }
}

/// Stuffs `raw` (instruction and parameter bytes) into `out`; returns the stuffed length.
///
/// # Errors
/// [`EncodeError::BufferTooSmall`].
pub fn stuff(raw: &[u8], out: &mut [u8]) -> Result<usize, EncodeError> {
    let mut prev = [0u8; 2];
    let mut n = 0;
    for &b in raw {
        let extra = prev == [0xFF, 0xFF] && b == 0xFD;
        for byte in core::iter::once(b).chain(extra.then_some(0xFD)) {
            *out.get_mut(n).ok_or(EncodeError::BufferTooSmall)? = byte;
            n += 1;
        }
        prev = [prev[1], b];
    }
    Ok(n)
}

/// Removes stuffing from `buf` in place (the output is never longer than the input, so the
/// write position never passes the read position); returns the unstuffed length.
pub fn unstuff_in_place(buf: &mut [u8]) -> usize {
    let mut prev = [0u8; 2];
    let mut skip_next = false;
    let mut n = 0;
    for i in 0..buf.len() {
        let b = buf[i];
        if skip_next {
            skip_next = false;
            if b == 0xFD {
                continue;
            }
            // Not stuffed by the sender: keep it (the SDK does too).
        }
        buf[n] = b;
        n += 1;
        if prev == [0xFF, 0xFF] && b == 0xFD {
            skip_next = true;
        }
        prev = [prev[1], b];
    }
    n
}

/// Why a packet's parameters do not form the instruction or status its code says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum DecodeError {
    /// Not a status packet (INST is not `0x55`), or one without its error byte.
    NotStatus,
    /// A status packet where an instruction was expected.
    NotInstruction,
    /// The parameters are too short or not a whole number of records for the instruction.
    BadParameters {
        /// The instruction code.
        instruction: u8,
        /// Parameter bytes received.
        len: usize,
    },
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NotStatus => f.write_str("not a status packet"),
            Self::NotInstruction => f.write_str("a status packet, not an instruction"),
            Self::BadParameters { instruction, len } => {
                write!(
                    f,
                    "instruction {instruction:#04x} cannot have {len} parameter bytes"
                )
            }
        }
    }
}

impl std::error::Error for DecodeError {}

/// SYNC_WRITE records: `(id, data)` with `data.len() == length` (validated on construction).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SyncWriteData<'a> {
    length: u16,
    records: &'a [u8],
}

impl<'a> SyncWriteData<'a> {
    /// Records of `1 + length` bytes each, `id` first; `None` unless `records` is a whole
    /// number of them.
    pub fn new(length: u16, records: &'a [u8]) -> Option<Self> {
        let size = usize::from(length) + 1;
        records
            .chunks_exact(size)
            .remainder()
            .is_empty()
            .then_some(Self { length, records })
    }

    /// The data length per device.
    pub fn length(&self) -> u16 {
        self.length
    }

    /// The raw records.
    pub fn as_bytes(&self) -> &'a [u8] {
        self.records
    }

    /// `(id, data)` per device, in packet order.
    pub fn iter(&self) -> impl Iterator<Item = (u8, &'a [u8])> + 'a {
        self.records
            .chunks_exact(usize::from(self.length) + 1)
            .map(|r| (r[0], &r[1..]))
    }
}

/// One BULK_READ entry: read `length` bytes at `address` of device `id`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BulkReadEntry {
    /// Device id.
    pub id: u8,
    /// Start address.
    pub address: u16,
    /// Bytes.
    pub length: u16,
}

/// An instruction packet's meaning. Borrowed data points into the parser's buffer or the
/// caller's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Instruction<'a> {
    /// PING.
    Ping,
    /// READ `length` bytes from `address`.
    Read {
        /// Start address.
        address: u16,
        /// Bytes.
        length: u16,
    },
    /// WRITE `data` at `address`.
    Write {
        /// Start address.
        address: u16,
        /// Bytes, little-endian items.
        data: &'a [u8],
    },
    /// SYNC_READ `length` bytes at `address` of each of `ids`, answered in that order (send to
    /// [`BROADCAST_ID`]).
    SyncRead {
        /// Start address.
        address: u16,
        /// Bytes per device.
        length: u16,
        /// The devices.
        ids: &'a [u8],
    },
    /// SYNC_WRITE the same item of several devices (send to [`BROADCAST_ID`]; no answer).
    SyncWrite {
        /// Start address.
        address: u16,
        /// The records.
        data: SyncWriteData<'a>,
    },
    /// BULK_READ: 5-byte entries `id, address, length` (see [`Instruction::bulk_read_entries`]).
    BulkRead {
        /// The raw entries.
        entries: &'a [u8],
    },
    /// Any other instruction (REG_WRITE, ACTION, REBOOT, …), undecoded.
    Other {
        /// The instruction code.
        code: u8,
        /// Its parameters.
        params: &'a [u8],
    },
}

fn u16_at(p: &[u8], i: usize) -> u16 {
    match p.get(i..i + 2) {
        Some(&[lo, hi]) => u16::from_le_bytes([lo, hi]),
        _ => 0,
    }
}

impl<'a> Instruction<'a> {
    /// The instruction code.
    pub const fn code(&self) -> u8 {
        match self {
            Self::Ping => inst::PING,
            Self::Read { .. } => inst::READ,
            Self::Write { .. } => inst::WRITE,
            Self::SyncRead { .. } => inst::SYNC_READ,
            Self::SyncWrite { .. } => inst::SYNC_WRITE,
            Self::BulkRead { .. } => inst::BULK_READ,
            Self::Other { code, .. } => *code,
        }
    }

    /// Reads instruction `code` with (unstuffed) `params`.
    ///
    /// # Errors
    /// [`DecodeError::NotInstruction`] for a status packet; [`DecodeError::BadParameters`] for
    /// parameters that are too short or not whole records.
    pub fn decode(code: u8, params: &'a [u8]) -> Result<Self, DecodeError> {
        let bad = DecodeError::BadParameters {
            instruction: code,
            len: params.len(),
        };
        Ok(match code {
            inst::STATUS => return Err(DecodeError::NotInstruction),
            inst::PING => Self::Ping,
            inst::READ if params.len() == 4 => Self::Read {
                address: u16_at(params, 0),
                length: u16_at(params, 2),
            },
            inst::WRITE if params.len() >= 2 => Self::Write {
                address: u16_at(params, 0),
                data: &params[2..],
            },
            inst::SYNC_READ if params.len() >= 4 => Self::SyncRead {
                address: u16_at(params, 0),
                length: u16_at(params, 2),
                ids: &params[4..],
            },
            inst::SYNC_WRITE if params.len() >= 4 => Self::SyncWrite {
                address: u16_at(params, 0),
                data: SyncWriteData::new(u16_at(params, 2), &params[4..]).ok_or(bad)?,
            },
            inst::BULK_READ if params.chunks_exact(5).remainder().is_empty() => {
                Self::BulkRead { entries: params }
            }
            inst::READ | inst::WRITE | inst::SYNC_READ | inst::SYNC_WRITE | inst::BULK_READ => {
                return Err(bad)
            }
            code => Self::Other { code, params },
        })
    }

    /// The entries of a [`Instruction::BulkRead`] (nothing for other instructions).
    pub fn bulk_read_entries(&self) -> impl Iterator<Item = BulkReadEntry> + 'a {
        let entries: &'a [u8] = match self {
            Self::BulkRead { entries } => entries,
            _ => &[],
        };
        entries.chunks_exact(5).map(|e| BulkReadEntry {
            id: e[0],
            address: u16_at(e, 1),
            length: u16_at(e, 3),
        })
    }

    /// Writes the instruction packet to `id` into `out`; returns its length.
    ///
    /// # Errors
    /// [`EncodeError::BufferTooSmall`]; [`EncodeError::InvalidParameters`] for an id that is
    /// neither a device id nor [`BROADCAST_ID`].
    pub fn encode(&self, id: u8, out: &mut [u8]) -> Result<usize, EncodeError> {
        if id > MAX_ID && id != BROADCAST_ID {
            return Err(EncodeError::InvalidParameters);
        }
        let mut w = PacketWriter::new(out, id, self.code())?;
        match *self {
            Self::Ping => {}
            Self::Read { address, length } => {
                w.push_u16(address).push_u16(length);
            }
            Self::Write { address, data } => {
                w.push_u16(address).push(data);
            }
            Self::SyncRead { address, length, ids } => {
                w.push_u16(address).push_u16(length).push(ids);
            }
            Self::SyncWrite { address, data } => {
                w.push_u16(address).push_u16(data.length()).push(data.as_bytes());
            }
            Self::BulkRead { entries } => {
                w.push(entries);
            }
            Self::Other { params, .. } => {
                w.push(params);
            }
        }
        w.finish()
    }
}

/// A status packet: a device's answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Status<'a> {
    /// The answering device.
    pub id: u8,
    /// Its error byte.
    pub error: StatusError,
    /// The data (PING: model number LSB, MSB, firmware; READ: the bytes read).
    pub data: &'a [u8],
}

impl Status<'_> {
    /// Writes the status packet into `out`; returns its length.
    ///
    /// # Errors
    /// [`EncodeError::BufferTooSmall`].
    pub fn encode(&self, out: &mut [u8]) -> Result<usize, EncodeError> {
        let mut w = PacketWriter::new(out, self.id, inst::STATUS)?;
        w.push(&[self.error.0]).push(self.data);
        w.finish()
    }
}

/// One packet as received: CRC checked, stuffing removed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Packet<'a> {
    /// The id field.
    pub id: u8,
    /// The instruction code (`0x55` for a status packet).
    pub instruction: u8,
    /// The parameters, unstuffed (for a status packet: error byte, then data).
    pub params: &'a [u8],
}

impl<'a> Packet<'a> {
    /// Whether this is a status packet.
    pub fn is_status(&self) -> bool {
        self.instruction == inst::STATUS
    }

    /// The status packet.
    ///
    /// # Errors
    /// [`DecodeError::NotStatus`] for an instruction packet or one without an error byte.
    pub fn status(&self) -> Result<Status<'a>, DecodeError> {
        match (self.instruction, self.params.split_first()) {
            (inst::STATUS, Some((&error, data))) => Ok(Status {
                id: self.id,
                error: StatusError(error),
                data,
            }),
            _ => Err(DecodeError::NotStatus),
        }
    }

    /// The instruction.
    ///
    /// # Errors
    /// As [`Instruction::decode`].
    pub fn instruction(&self) -> Result<Instruction<'a>, DecodeError> {
        Instruction::decode(self.instruction, self.params)
    }
}

/// Why bytes were dropped by the [`PacketParser`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ParseError {
    /// A complete packet whose CRC did not match.
    Crc {
        /// The id field as received.
        id: u8,
        /// CRC computed over the bytes received.
        computed: u16,
        /// CRC in the packet.
        received: u16,
    },
    /// A header whose length field is impossible (below 3) or exceeds the parser's capacity.
    BadLength {
        /// The length field.
        length: u16,
    },
    /// A packet whose instruction and parameters hold a whole header: it was cut short and its
    /// length field ran on into the next packet (see the module docs).
    RunsIntoHeader {
        /// The id field as received.
        id: u8,
        /// The length field.
        length: u16,
    },
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Crc {
                id,
                computed,
                received,
            } => write!(
                f,
                "packet from id {id}: CRC {received:#06x} received, {computed:#06x} computed"
            ),
            Self::BadLength { length } => write!(f, "packet length {length} is impossible here"),
            Self::RunsIntoHeader { id, length } => write!(
                f,
                "packet from id {id}: its length {length} runs into the next packet's header"
            ),
        }
    }
}

impl std::error::Error for ParseError {}

/// Counters of a [`PacketParser`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ParserStats {
    /// Packets handed out.
    pub packets: u64,
    /// Packets dropped for their CRC.
    pub crc_errors: u64,
    /// Headers dropped for their length field: impossible, or running into the next packet
    /// ([`ParseError::RunsIntoHeader`]).
    pub bad_lengths: u64,
    /// Bytes skipped while looking for a header (between packets, inside dropped ones).
    pub garbage_bytes: u64,
    /// Runs of skipped bytes that were not part of a dropped packet: a packet whose header was
    /// damaged (it cannot be found, so its bytes are skipped up to the next header), or noise.
    /// With `crc_errors` and `bad_lengths` this counts every packet lost on the wire once.
    pub resyncs: u64,
}

/// A streaming packet parser over a fixed buffer of `N` bytes (packets of more than `N` bytes
/// are refused as [`ParseError::BadLength`]).
///
/// [`PacketParser::push`] takes what fits; [`PacketParser::next_packet`] returns the next
/// complete packet (borrowed from the buffer until the next call), an error for a dropped
/// one, or `None` when it needs more bytes. Garbage is skipped up to the next header; after a
/// CRC or length error the parser steps one byte past the false header and searches again, so a
/// corrupted length cannot swallow the packets behind it.
#[derive(Debug, Clone)]
pub struct PacketParser<const N: usize> {
    buf: [u8; N],
    len: usize,
    /// Bytes at the front that belong to the packet last handed out.
    consumed: usize,
    stats: ParserStats,
    /// Whether the bytes skipped last were garbage (a run of them counts once), and whether
    /// that run began where a dropped packet's header was (it is that packet's, not a new loss).
    in_garbage: bool,
    after_drop: bool,
}

impl<const N: usize> Default for PacketParser<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> PacketParser<N> {
    /// An empty parser.
    pub const fn new() -> Self {
        Self {
            buf: [0; N],
            len: 0,
            consumed: 0,
            stats: ParserStats {
                packets: 0,
                crc_errors: 0,
                bad_lengths: 0,
                garbage_bytes: 0,
                resyncs: 0,
            },
            in_garbage: false,
            after_drop: false,
        }
    }

    /// The buffer's size.
    pub const fn capacity(&self) -> usize {
        N
    }

    /// Bytes held (never more than `N`).
    pub fn buffered(&self) -> usize {
        self.len - self.consumed
    }

    /// Room for [`PacketParser::push`].
    pub fn free(&self) -> usize {
        N - self.buffered()
    }

    /// The counters.
    pub fn stats(&self) -> ParserStats {
        self.stats
    }

    /// Forgets everything buffered.
    pub fn reset(&mut self) {
        self.len = 0;
        self.consumed = 0;
        self.end_run(false);
    }

    /// Takes as many of `bytes` as fit; returns how many.
    pub fn push(&mut self, bytes: &[u8]) -> usize {
        self.compact();
        let n = bytes.len().min(N - self.len);
        self.buf[self.len..self.len + n].copy_from_slice(&bytes[..n]);
        self.len += n;
        n
    }

    fn compact(&mut self) {
        if self.consumed > 0 {
            self.buf.copy_within(self.consumed..self.len, 0);
            self.len -= self.consumed;
            self.consumed = 0;
        }
    }

    fn skip(&mut self, n: usize, garbage: bool) {
        let n = n.min(self.len);
        self.buf.copy_within(n..self.len, 0);
        self.len -= n;
        if garbage && n > 0 {
            self.stats.garbage_bytes += n as u64;
            if !self.in_garbage && !self.after_drop {
                self.stats.resyncs += 1;
            }
            self.in_garbage = true;
        }
    }

    /// A packet came out, or was dropped (`dropped`): the next skipped bytes start a new run,
    /// which after a drop is the rest of the dropped packet.
    fn end_run(&mut self, dropped: bool) {
        self.in_garbage = false;
        self.after_drop = dropped;
    }

    /// The next packet, a dropped one's error, or `None` until more bytes arrive.
    pub fn next_packet(&mut self) -> Option<Result<Packet<'_>, ParseError>> {
        self.compact();
        // Find a header; keep a tail that may be the start of one.
        let start = self.buf[..self.len].windows(4).position(|w| w == HEADER);
        let Some(start) = start else {
            let keep = (1..=3.min(self.len))
                .rev()
                .find(|&k| self.buf[self.len - k..self.len] == HEADER[..k])
                .unwrap_or(0);
            self.skip(self.len - keep, true);
            return None;
        };
        self.skip(start, true);
        if self.len < 7 {
            return None;
        }
        let length = u16::from_le_bytes([self.buf[5], self.buf[6]]);
        let total = 7 + usize::from(length);
        if length < 3 || total > N {
            self.stats.bad_lengths += 1;
            self.end_run(true);
            self.skip(1, true);
            return Some(Err(ParseError::BadLength { length }));
        }
        if self.len < total {
            return None;
        }
        // A stuffed body never holds a whole header; one that does is two packets.
        if self.buf[7..total - 2].windows(4).any(|w| w == HEADER) {
            let id = self.buf[4];
            self.stats.bad_lengths += 1;
            self.end_run(true);
            self.skip(1, true);
            return Some(Err(ParseError::RunsIntoHeader { id, length }));
        }
        let computed = crc16(&self.buf[..total - 2]);
        let received = u16::from_le_bytes([self.buf[total - 2], self.buf[total - 1]]);
        if computed != received {
            let id = self.buf[4];
            self.stats.crc_errors += 1;
            self.end_run(true);
            self.skip(1, true);
            return Some(Err(ParseError::Crc {
                id,
                computed,
                received,
            }));
        }
        // Unstuff instruction + parameters in place; the CRC bytes are left behind.
        let body = unstuff_in_place(&mut self.buf[7..total - 2]);
        self.consumed = total;
        self.stats.packets += 1;
        self.end_run(false);
        let (id, instruction) = (self.buf[4], self.buf[7]);
        let params = self.buf.get(8..7 + body).unwrap_or_default();
        Some(Ok(Packet {
            id,
            instruction,
            params,
        }))
    }
}

/// The bus speeds a Protocol 2.0 servo can be set to, bit/s: the X series' Baud Rate(8) values
/// 0–7 (9600 … 4.5 M) and the P series' 10.5 M. Any other rate cannot talk to a servo.
pub const BAUD_RATES: [u32; 9] = [
    9_600, 57_600, 115_200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000, 10_500_000,
];

/// Bits on the wire per byte: start, 8 data, stop (8N1, as every DYNAMIXEL bus).
pub const BITS_PER_BYTE: u32 = 10;

/// Seconds that `bytes` take on the wire at `baud`.
pub fn wire_time(bytes: usize, baud: u32) -> f64 {
    if baud == 0 {
        return f64::INFINITY;
    }
    bytes as f64 * f64::from(BITS_PER_BYTE) / f64::from(baud)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn hex(s: &str) -> Vec<u8> {
        s.split_whitespace()
            .map(|b| u8::from_str_radix(b, 16).unwrap())
            .collect()
    }

    fn enc(i: Instruction<'_>, id: u8) -> Vec<u8> {
        let mut buf = [0u8; 600];
        let n = i.encode(id, &mut buf).unwrap();
        buf[..n].to_vec()
    }

    fn status(id: u8, err: u8, data: &[u8]) -> Vec<u8> {
        let mut buf = [0u8; 600];
        let n = Status {
            id,
            error: StatusError(err),
            data,
        }
        .encode(&mut buf)
        .unwrap();
        buf[..n].to_vec()
    }

    /// A packet as (id, instruction, params).
    type Owned = (u8, u8, Vec<u8>);

    /// Every packet the parser returns, plus errors.
    fn parse_all(bytes: &[u8]) -> (Vec<Owned>, Vec<ParseError>) {
        let mut p = PacketParser::<256>::new();
        let (mut ok, mut bad) = (Vec::new(), Vec::new());
        let mut rest = bytes;
        loop {
            let n = p.push(rest);
            rest = &rest[n..];
            while let Some(r) = p.next_packet() {
                match r {
                    Ok(pk) => ok.push((pk.id, pk.instruction, pk.params.to_vec())),
                    Err(e) => bad.push(e),
                }
            }
            assert!(p.buffered() <= 256);
            if rest.is_empty() {
                break;
            }
        }
        (ok, bad)
    }

    #[test]
    fn crc_is_the_robotis_crc() {
        // The catalogue check value of CRC-16/UMTS.
        assert_eq!(crc16(b"123456789"), 0xFEE8);
        // e-manual PING example: CRC over FF FF FD 00 01 03 00 01 is 0x4E19, sent 19 4E.
        assert_eq!(crc16(&hex("FF FF FD 00 01 03 00 01")), 0x4E19);
    }

    #[test]
    fn e_manual_examples() {
        assert_eq!(enc(Instruction::Ping, 1), hex("FF FF FD 00 01 03 00 01 19 4E"));
        assert_eq!(
            enc(Instruction::Ping, BROADCAST_ID),
            hex("FF FF FD 00 FE 03 00 01 31 42")
        );
        assert_eq!(
            status(1, 0, &[0x06, 0x04, 0x26]),
            hex("FF FF FD 00 01 07 00 55 00 06 04 26 65 5D")
        );
        assert_eq!(
            status(2, 0, &[0x06, 0x04, 0x26]),
            hex("FF FF FD 00 02 07 00 55 00 06 04 26 6F 6D")
        );
        assert_eq!(
            enc(
                Instruction::Read {
                    address: 132,
                    length: 4
                },
                1
            ),
            hex("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15")
        );
        assert_eq!(
            status(1, 0, &[0xA6, 0, 0, 0]),
            hex("FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0")
        );
        assert_eq!(
            enc(
                Instruction::Write {
                    address: 116,
                    data: &[0x00, 0x02, 0x00, 0x00]
                },
                1
            ),
            hex("FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89")
        );
        assert_eq!(status(1, 0, &[]), hex("FF FF FD 00 01 04 00 55 00 A1 0C"));
        assert_eq!(
            enc(
                Instruction::SyncRead {
                    address: 132,
                    length: 4,
                    ids: &[1, 2]
                },
                BROADCAST_ID
            ),
            hex("FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA")
        );
        assert_eq!(
            status(2, 0, &[0x1F, 0x08, 0, 0]),
            hex("FF FF FD 00 02 08 00 55 00 1F 08 00 00 BA BE")
        );
        let records = [1, 0x96, 0, 0, 0, 2, 0xAA, 0, 0, 0];
        assert_eq!(
            enc(
                Instruction::SyncWrite {
                    address: 116,
                    data: SyncWriteData::new(4, &records).unwrap()
                },
                BROADCAST_ID
            ),
            hex("FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87")
        );
        let bulk = [1, 0x90, 0, 2, 0, 2, 0x92, 0, 1, 0];
        let b = Instruction::BulkRead { entries: &bulk };
        assert_eq!(
            enc(b, BROADCAST_ID),
            hex("FF FF FD 00 FE 0D 00 92 01 90 00 02 00 02 92 00 01 00 1A 05")
        );
        let e: Vec<_> = b.bulk_read_entries().collect();
        assert_eq!(
            e[1],
            BulkReadEntry {
                id: 2,
                address: 146,
                length: 1
            }
        );
        assert_eq!(status(2, 0, &[0x24]), hex("FF FF FD 00 02 05 00 55 00 24 8B A9"));
    }

    #[test]
    fn decodes_what_it_encodes() {
        let records = [1u8, 0x10, 0x00, 2, 0xF0, 0xFF, 3, 0, 0];
        let cases = [
            Instruction::Ping,
            Instruction::Read {
                address: 126,
                length: 10,
            },
            Instruction::Write {
                address: 64,
                data: &[1],
            },
            Instruction::SyncRead {
                address: 126,
                length: 10,
                ids: &[1, 2, 3],
            },
            Instruction::SyncWrite {
                address: 102,
                data: SyncWriteData::new(2, &records).unwrap(),
            },
            Instruction::Other {
                code: inst::REBOOT,
                params: &[],
            },
        ];
        for i in cases {
            let (ok, bad) = parse_all(&enc(i, BROADCAST_ID));
            assert!(bad.is_empty());
            let (id, code, params) = &ok[0];
            assert_eq!(*id, BROADCAST_ID);
            assert_eq!(Instruction::decode(*code, params).unwrap(), i);
        }
        let sw = SyncWriteData::new(2, &records).unwrap();
        let got: Vec<_> = sw.iter().collect();
        assert_eq!(
            got,
            [(1, &[0x10, 0][..]), (2, &[0xF0, 0xFF][..]), (3, &[0, 0][..])]
        );
        assert!(SyncWriteData::new(2, &records[..8]).is_none());
        assert!(matches!(
            Instruction::decode(inst::READ, &[1, 2, 3]),
            Err(DecodeError::BadParameters { len: 3, .. })
        ));
        assert!(matches!(
            Instruction::decode(inst::SYNC_WRITE, &[102, 0, 2, 0, 1, 2]),
            Err(DecodeError::BadParameters { .. })
        ));
        assert_eq!(
            Instruction::decode(inst::STATUS, &[0]),
            Err(DecodeError::NotInstruction)
        );
        let mut buf = [0u8; 32];
        assert_eq!(
            Instruction::Ping.encode(0xFD, &mut buf),
            Err(EncodeError::InvalidParameters)
        );
        assert_eq!(
            Instruction::Ping.encode(1, &mut buf[..9]),
            Err(EncodeError::BufferTooSmall)
        );
        assert_eq!(
            Instruction::Write {
                address: 0,
                data: &[0; 30]
            }
            .encode(1, &mut buf),
            Err(EncodeError::BufferTooSmall)
        );
    }

    #[test]
    fn error_byte() {
        let e = StatusError(0x87);
        assert!(e.alert() && e.number() == Some(ErrorNumber::Access));
        assert_eq!(e.to_string(), "access error, hardware alert");
        assert_eq!(StatusError(0x80).to_string(), "hardware alert");
        assert_eq!(StatusError::NONE.number(), None);
        for c in 1..=0x7Fu8 {
            let n = ErrorNumber::from_code(c).unwrap();
            assert_eq!(n.code(), c);
            assert_eq!(StatusError::new(true, Some(n)).0, c | 0x80);
        }
        assert_eq!(ErrorNumber::from_code(3), Some(ErrorNumber::Crc));
        assert_eq!(ErrorNumber::from_code(6), Some(ErrorNumber::DataLimit));
        assert_eq!(ErrorNumber::from_code(9), Some(ErrorNumber::Unknown(9)));
    }

    #[test]
    fn stuffing_edge_cases() {
        let cases: &[(&str, &str)] = &[
            ("FF FF FD", "FF FF FD FD"),
            ("FF FF FD FD", "FF FF FD FD FD"),
            ("FF FF FF FD", "FF FF FF FD FD"),
            ("FF FD FF FF FD", "FF FD FF FF FD FD"),
            ("FF FF FD FF FF FD", "FF FF FD FD FF FF FD FD"),
            ("FF FF FC", "FF FF FC"),
            ("FD FF FF", "FD FF FF"),
        ];
        for (raw, stuffed) in cases {
            let (raw, stuffed) = (hex(raw), hex(stuffed));
            let mut out = [0u8; 16];
            let n = stuff(&raw, &mut out).unwrap();
            assert_eq!(out[..n], stuffed[..]);
            let mut back = stuffed.clone();
            let m = unstuff_in_place(&mut back);
            assert_eq!(back[..m], raw[..]);
        }
        // A sender that did not stuff: the byte after FF FF FD is kept.
        let mut lax = hex("FF FF FD 07");
        assert_eq!(unstuff_in_place(&mut lax), 4);
        // A packet whose parameters end in FF FF FD: LEN counts the stuffed byte, the CRC
        // covers it, and the parser returns the original parameters.
        let p = enc(
            Instruction::Write {
                address: 0xFFFF,
                data: &[0xFD, 0xFF, 0xFF, 0xFD],
            },
            1,
        );
        assert_eq!(
            p[..16],
            hex("FF FF FD 00 01 0B 00 03 FF FF FD FD FF FF FD FD")[..]
        );
        assert_eq!(p.len(), 18);
        let (ok, _) = parse_all(&p);
        assert_eq!(ok[0].2, [0xFF, 0xFF, 0xFD, 0xFF, 0xFF, 0xFD]);
        // The header never appears inside a stuffed packet body.
        assert!(p[4..].windows(4).all(|w| w != HEADER));
    }

    /// Every packet lost on the wire is counted once: a damaged header as one resync (its bytes
    /// are skipped up to the next header), a damaged body as one CRC error (the rest of it is
    /// that drop's, not another resync), a run of noise as one resync.
    #[test]
    fn every_lost_packet_counts_once() {
        let good = |id| status(id, 0, &[1, 2, 3, 4, 5, 6, 7, 8, 9, 10]);
        for header_byte in 1..4 {
            let mut broken_header = good(2);
            broken_header[header_byte] ^= 0x21;
            let mut broken_body = good(3);
            broken_body[10] ^= 0x04;
            let mut stream = good(1);
            stream.extend(&broken_header);
            stream.extend(good(1));
            stream.extend(&broken_body);
            stream.extend(good(1));
            stream.extend([0x13, 0x37, 0xFF, 0x00]);
            stream.extend(good(1));
            let mut p = PacketParser::<256>::new();
            let mut ok = 0;
            for chunk in stream.chunks(5) {
                p.push(chunk);
                while let Some(r) = p.next_packet() {
                    ok += usize::from(r.is_ok());
                }
            }
            let st = p.stats();
            assert_eq!(
                (ok, st.crc_errors, st.resyncs),
                (4, 1, 2),
                "header byte {header_byte}: {st:?}"
            );
        }
    }

    #[test]
    fn parser_recovers_from_corruption() {
        let a = status(1, 0, &[1, 2, 3, 4]);
        let b = status(2, 0, &[5, 6, 7, 8]);
        let mut bad = a.clone();
        bad[9] ^= 0x40;
        let mut stream = vec![0xFF, 0x00, 0xFF, 0xFF, 0xFD];
        stream.extend(&bad);
        stream.extend(&b);
        let (ok, errors) = parse_all(&stream);
        assert_eq!(ok.len(), 1);
        assert_eq!(ok[0].0, 2);
        assert!(matches!(errors[..], [ParseError::Crc { id: 1, .. }]));
        // A header claiming more than the buffer holds is refused at once.
        let mut huge = HEADER.to_vec();
        huge.extend([1, 0xFF, 0x7F, 0x55]);
        huge.extend(&a);
        let (ok, errors) = parse_all(&huge);
        assert_eq!(ok.len(), 1);
        assert_eq!(errors, [ParseError::BadLength { length: 0x7FFF }]);
        // A length that is wrong but plausible is undone by the CRC: the next packet survives.
        let mut short = a.clone();
        short[5] = 30;
        let crc = crc16(&short[..short.len() - 2]).to_le_bytes();
        let n = short.len();
        short[n - 2..].copy_from_slice(&crc);
        let mut s = short;
        s.extend(&b);
        s.extend([0u8; 40]);
        let (ok, errors) = parse_all(&s);
        assert_eq!(ok.iter().map(|p| p.0).collect::<Vec<_>>(), [2]);
        assert_eq!(errors.len(), 1);
    }

    /// A packet cut short whose length field runs on into the next packet, with the next
    /// packet's bytes chosen so that the merged bytes pass the CRC (what happens by chance once
    /// in 65 536): it is refused for the header inside it, and the next packet survives.
    #[test]
    fn a_cut_packet_running_into_the_next_is_refused_even_when_its_crc_passes() {
        let a = status(1, 0, &[7; 20]);
        let n = a.len();
        let cut = 10;
        let mut data_b = [9u8; 20];
        // The merged packet's CRC bytes are B's bytes at n - 2 - cut and n - 1 - cut, which lie
        // in B's data (9 bytes of header, id, length, instruction and error come first), and
        // the CRC is over bytes that come before them.
        let at = n - 2 - cut - 9;
        let probe = {
            let mut m = a[..cut].to_vec();
            m.extend(&status(2, 0, &data_b));
            m
        };
        let crc = crc16(&probe[..n - 2]).to_le_bytes();
        data_b[at..at + 2].copy_from_slice(&crc);
        let b = status(2, 0, &data_b);
        let mut stream = a[..cut].to_vec();
        stream.extend(&b);
        assert_eq!(
            crc16(&stream[..n - 2]).to_le_bytes(),
            [stream[n - 2], stream[n - 1]],
            "the merged bytes pass the CRC"
        );
        let mut p = PacketParser::<256>::new();
        p.push(&stream);
        let mut got = Vec::new();
        while let Some(r) = p.next_packet() {
            got.push(r.map(|pk| (pk.id, pk.params.to_vec())));
        }
        assert_eq!(
            got,
            [
                Err(ParseError::RunsIntoHeader {
                    id: 1,
                    length: u16::from_le_bytes([a[5], a[6]])
                }),
                Ok((2, [&[0u8][..], &data_b[..]].concat())),
            ]
        );
        // The cut packet is one loss on the counters, as a CRC error would be.
        let st = p.stats();
        assert_eq!(
            (st.packets, st.bad_lengths, st.crc_errors, st.resyncs),
            (1, 1, 0, 0)
        );
        // A stuffed header-like run in the data is not a header: the packet is kept.
        let c = status(3, 0, &[0xFF, 0xFF, 0xFD, 0x00, 1]);
        let mut q = PacketParser::<64>::new();
        q.push(&c);
        let pk = q.next_packet().unwrap().unwrap();
        assert_eq!(pk.params, [0, 0xFF, 0xFF, 0xFD, 0x00, 1]);
    }

    #[test]
    fn parser_is_bounded_and_counts_garbage() {
        let mut p = PacketParser::<64>::new();
        for _ in 0..100 {
            p.push(&[0xFF; 50]);
            while p.next_packet().is_some() {}
            assert!(p.buffered() <= 3, "only a header prefix is kept");
        }
        assert!(p.stats().garbage_bytes >= 4900);
        let free = p.free();
        assert_eq!(p.push(&[0u8; 100]), free);
        assert_eq!(p.buffered(), 64);
    }

    fn arb_packet() -> impl Strategy<Value = Vec<u8>> {
        prop_oneof![
            (
                0u8..=0xFC,
                any::<u8>(),
                proptest::collection::vec(any::<u8>(), 0..40)
            )
                .prop_map(|(id, e, d)| status(id, e, &d)),
            (
                0u8..=0xFC,
                proptest::collection::vec(prop_oneof![Just(0xFFu8), Just(0xFD), any::<u8>()], 0..40)
            )
                .prop_map(|(id, d)| enc(
                    Instruction::Write {
                        address: 0x1FF,
                        data: &d
                    },
                    id
                )),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(100_000))]
        #[test]
        fn any_bytes_never_panic_nor_grow(
            input in proptest::collection::vec(
                prop_oneof![any::<u8>(), Just(0xFF), Just(0xFD), Just(0x00)], 0..300),
            cut in any::<usize>(),
        ) {
            let mut p = PacketParser::<64>::new();
            let cut = cut % (input.len() + 1);
            for chunk in [&input[..cut], &input[cut..]] {
                let mut rest = chunk;
                while !rest.is_empty() {
                    let n = p.push(rest);
                    rest = &rest[n..];
                    while let Some(r) = p.next_packet() {
                        if let Ok(pk) = r {
                            prop_assert!(pk.params.len() <= 64);
                            let _ = pk.status();
                            let _ = pk.instruction();
                        }
                        prop_assert!(p.buffered() <= 64);
                    }
                    prop_assert!(p.buffered() <= 64);
                }
            }
            let mut copy = input.clone();
            prop_assert!(unstuff_in_place(&mut copy) <= input.len());
            let _ = Instruction::decode(input.first().copied().unwrap_or(0), &input);
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(3_000))]
        #[test]
        fn stuffing_round_trips(raw in proptest::collection::vec(
            prop_oneof![Just(0xFFu8), Just(0xFD), any::<u8>()], 0..64)) {
            let mut out = [0u8; 128];
            let n = stuff(&raw, &mut out).unwrap();
            prop_assert!(out[..n].windows(4).all(|w| w != HEADER));
            prop_assert!(n <= raw.len() + raw.len() / 3);
            let m = unstuff_in_place(&mut out[..n]);
            prop_assert_eq!(&out[..m], &raw[..]);
        }

        #[test]
        fn packets_survive_garbage_and_splitting(
            garbage in proptest::collection::vec(any::<u8>(), 0..80),
            packets in proptest::collection::vec(arb_packet(), 1..6),
        ) {
            let mut stream = garbage.clone();
            for p in &packets {
                stream.extend(p);
            }
            // Padding completes any false header the garbage started.
            stream.extend([0u8; 256]);
            let (ok, _) = parse_all(&stream);
            let want: Vec<_> = packets.iter().map(|p| {
                let (ok, bad) = parse_all(p);
                prop_assert!(bad.is_empty());
                Ok(ok[0].clone())
            }).collect::<Result<_, TestCaseError>>()?;
            // The wanted packets come out, in order, at the end (garbage may add its own).
            prop_assert!(ok.len() >= want.len());
            prop_assert_eq!(&ok[ok.len() - want.len()..], &want[..]);
        }
    }
}
