//! The device side of `bus = "dynamixel"`: three ROBOTIS X-series servos (hip, ankle A, ankle B)
//! on one DYNAMIXEL Protocol 2.0 bus, driving the same [`super::plant::Plant`] on the same real-time
//! clock as the MIT motors of [`super::device`].
//!
//! [`DxlDevice::feed`] takes the bytes the host wrote, in chunks of any size, and produces the
//! status packets the servos send back, each with the wall time its last byte would arrive
//! ([`DxlOutput`]). Pure bookkeeping, no I/O: the runtime's threads move the bytes.
//!
//! # The servos
//!
//! Each servo has an X-series control table (addresses 0–146, XM430-W350 layout and factory
//! values: Operating Mode 3, Return Delay Time 250 = 500 µs, Status Return Level 2, Torque
//! Enable 0). It answers:
//!
//! | instruction | answer |
//! |---|---|
//! | PING (own id or broadcast) | model number, firmware version; broadcast: every servo in id order |
//! | READ | the bytes; Access error beyond the table |
//! | WRITE | applied if every byte belongs to writable items, start and end on item boundaries (else Access / Data Length error); EEPROM items (< 64) only with torque off (Access error); Operating Mode ∈ {0, 1, 3, 4, 5, 16}, Torque Enable ∈ {0, 1} (Data Range error); \|Goal Current\| ≤ Current Limit (Data Limit error). Broadcast: applied, no answer |
//! | SYNC_READ, BULK_READ | one status packet per listed servo, in list order |
//! | SYNC_WRITE | applied per record (errors are silent, as there is no answer) |
//! | anything else | Instruction error |
//!
//! Status Return Level 0 answers only PING, 1 also the reads, 2 everything (the factory value).
//! A packet whose CRC fails is answered with a CRC error if it names one servo.
//!
//! Only current control moves the plant: with torque on in Operating Mode 0 the servo applies
//! `τ_m = k_t · i_goal` (the current loop is taken as ideal; Present Current reads the goal),
//! and the joint feels `direction · τ_m`. In any other mode, or with torque off, the servo is
//! limp. Present Position is `direction · q + offset` in 4096 counts per turn (multi-turn, as
//! X-series report outside position mode), Present Velocity in 0.229 rpm units (plus the
//! configured Gaussian noise). The plant is released at the first Goal Current write while all
//! three servos have torque on in current mode.
//!
//! # Bus Watchdog (98)
//!
//! A servo's only command timeout is its Bus Watchdog, set by the host as on the real servo
//! (X-series e-manual, firmware ≥ 38): `0` off (and clears the error), `1..=127` arms it in units
//! of 20 ms, other values are a Data Range error. While torque is on, a servo that receives no
//! instruction packet (addressed to it or broadcast: SYNC_WRITE and SYNC_READ count) for longer
//! than the set time stops — its goal current becomes 0 — and the item reads `-1` (0xFF). From
//! then on a write that touches a goal item (Goal PWM 100 … Goal Position 116) is refused with a
//! Data Range error (silently inside a SYNC_WRITE), until the host writes 0 to the item. So a
//! host that was late must clear and re-arm the watchdog before its goal currents take effect
//! again; the servos do not forgive it. (`motors.timeout_ms`, the MIT firmware's `CAN_TIMEOUT`,
//! has no meaning on this bus and is refused with it.)
//!
//! # Timing
//!
//! An instruction of `n` bytes arriving at `now` goes on the wire at `now`, or when the host's
//! previous instruction has left it, whichever is later: a host's UART sends packets written back
//! to back one after the other (a SYNC_WRITE, then the SYNC_READ of the same tick), however the
//! pty delivered them (at most a host adapter's transmit buffer, 1 KiB, of its own traffic: a
//! real writer blocks beyond it; the pty does not, and a flood is not queued further). The answer starts after the instruction's own wire time at `baud` plus the
//! servo's return delay, and is due when its last byte is on the wire; several answers
//! (SYNC_READ, broadcast PING) follow each other, each with its own return delay, as on a real
//! bus. A host that speaks while answers are still on the wire collides with them on a real
//! half-duplex bus; here the collision is counted and the new answers are scheduled from the new
//! instruction.
//!
//! Faults of `[faults]` apply to every status packet of a released plant — feedback (READ /
//! SYNC_READ / BULK_READ answers) and acknowledgements alike — as on the MIT bus, where they
//! apply to every reply: a silent servo acknowledges no Torque Enable 0 either.

use core::f64::consts::TAU;

use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::driver::dynamixel::hardware_error;
use crate::protocol::dynamixel::{
    inst, wire_time, ErrorNumber, Instruction, PacketParser, ParseError, Status, StatusError, BROADCAST_ID,
    MAX_ID, STATUS_OVERHEAD,
};
use crate::robot::JOINTS;

use super::clock::RealTimePlant;
pub use super::config::DynamixelServosConfig;
use super::config::VirtualRobotConfig;
use super::device::DeviceCounters;
use super::faults::{Action, FaultInjector, FaultStats, Wire};
use super::plant::JointLaw;
use super::truth::Truth;

/// Control table size: addresses 0..=146 (Present Temperature is the last item modelled).
pub const TABLE_LEN: usize = 147;
/// Largest status packet: the whole table, stuffed.
pub const MAX_STATUS: usize = STATUS_OVERHEAD + TABLE_LEN + TABLE_LEN / 3 + 1;
/// Largest instruction packet accepted (longer ones are refused by the parser).
const MAX_INSTRUCTION: usize = 512;

/// One status packet for the host, due at a wall time.
pub type DxlOutput = super::device::Timed<MAX_STATUS>;

/// Counters of the traffic the servos saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DxlCounters {
    /// Instruction packets received (CRC good).
    pub packets: u64,
    /// Goal Current writes taken by a servo in current control with torque on.
    pub commands: u64,
    /// Goal Current writes to a servo that is limp (stored, no effect).
    pub ignored_commands: u64,
    /// Other instructions and writes (PING, READ, mode, torque, …).
    pub setup: u64,
    /// Status packets sent.
    pub replies: u64,
    /// Status packets carrying an error.
    pub error_replies: u64,
    /// Packets dropped for their CRC.
    pub crc_errors: u64,
    /// Headers dropped for their length, and packets whose parameters do not parse.
    pub bad_packets: u64,
    /// Packets for ids no servo has, and status packets (other devices' answers).
    pub unknown_id: u64,
    /// Instructions that arrived while answers were still on the wire.
    pub collisions: u64,
    /// Bus Watchdog errors (a servo stopped: no instruction for longer than its item 98).
    pub timeouts: u64,
}

/// A control table item: `(address, size, writable, eeprom)`.
const ITEMS: &[(u16, u16, bool)] = &[
    (0, 2, false),   // Model Number
    (2, 4, false),   // Model Information
    (6, 1, false),   // Firmware Version
    (7, 1, true),    // ID
    (8, 1, true),    // Baud Rate
    (9, 1, true),    // Return Delay Time
    (10, 1, true),   // Drive Mode
    (11, 1, true),   // Operating Mode
    (12, 1, true),   // Secondary ID
    (13, 1, true),   // Protocol Type
    (20, 4, true),   // Homing Offset
    (24, 4, true),   // Moving Threshold
    (31, 1, true),   // Temperature Limit
    (32, 2, true),   // Max Voltage Limit
    (34, 2, true),   // Min Voltage Limit
    (36, 2, true),   // PWM Limit
    (38, 2, true),   // Current Limit
    (40, 4, true),   // Acceleration Limit
    (44, 4, true),   // Velocity Limit
    (48, 4, true),   // Max Position Limit
    (52, 4, true),   // Min Position Limit
    (63, 1, true),   // Shutdown
    (64, 1, true),   // Torque Enable
    (65, 1, true),   // LED
    (68, 1, true),   // Status Return Level
    (69, 1, false),  // Registered Instruction
    (70, 1, false),  // Hardware Error Status
    (76, 2, true),   // Velocity I Gain
    (78, 2, true),   // Velocity P Gain
    (80, 2, true),   // Position D Gain
    (82, 2, true),   // Position I Gain
    (84, 2, true),   // Position P Gain
    (88, 2, true),   // Feedforward 2nd Gain
    (90, 2, true),   // Feedforward 1st Gain
    (98, 1, true),   // Bus Watchdog
    (100, 2, true),  // Goal PWM
    (102, 2, true),  // Goal Current
    (104, 4, true),  // Goal Velocity
    (108, 4, true),  // Profile Acceleration
    (112, 4, true),  // Profile Velocity
    (116, 4, true),  // Goal Position
    (120, 2, false), // Realtime Tick
    (122, 1, false), // Moving
    (123, 1, false), // Moving Status
    (124, 2, false), // Present PWM
    (126, 2, false), // Present Current
    (128, 4, false), // Present Velocity
    (132, 4, false), // Present Position
    (136, 4, false), // Velocity Trajectory
    (140, 4, false), // Position Trajectory
    (144, 2, false), // Present Input Voltage
    (146, 1, false), // Present Temperature
];

const ID: usize = 7;
const RETURN_DELAY: usize = 9;
const OPERATING_MODE: usize = 11;
const CURRENT_LIMIT: usize = 38;
const TORQUE_ENABLE: usize = 64;
const STATUS_RETURN_LEVEL: usize = 68;
const BUS_WATCHDOG: usize = 98;
/// The goal items (Goal PWM 100 … Goal Position 116), read-only while the Bus Watchdog is in error.
const GOALS: core::ops::Range<usize> = 100..120;
/// One unit of Bus Watchdog, s.
const WATCHDOG_UNIT: f64 = 0.02;
/// Bus Watchdog's error value (`-1`).
const WATCHDOG_ERROR: u8 = 0xFF;
const GOAL_CURRENT: usize = 102;
const EEPROM_END: usize = 64;

/// One virtual servo: its control table and the wall time of the last instruction it received.
#[derive(Debug, Clone)]
struct Servo {
    table: [u8; TABLE_LEN],
    direction: f64,
    /// Raw reading at joint zero, rad.
    offset: f64,
    /// Wall time of the last instruction packet addressed to it (or broadcast), s: the Bus
    /// Watchdog's clock.
    last_instruction: f64,
}

impl Servo {
    fn new(cfg: &DynamixelServosConfig, i: usize, direction: i8, offset: f64) -> Self {
        let mut t = [0u8; TABLE_LEN];
        t[0..2].copy_from_slice(&cfg.model_number.to_le_bytes());
        t[6] = cfg.firmware;
        t[ID] = cfg.ids[i];
        t[8] = 6; // Baud Rate item: 6 = 4 Mbps (informational here)
        t[RETURN_DELAY] = (cfg.return_delay_us / 2).min(254) as u8;
        t[OPERATING_MODE] = 3;
        t[13] = 2;
        t[31] = 80;
        t[32..34].copy_from_slice(&160u16.to_le_bytes());
        t[34..36].copy_from_slice(&95u16.to_le_bytes());
        t[36..38].copy_from_slice(&885u16.to_le_bytes());
        t[CURRENT_LIMIT..CURRENT_LIMIT + 2].copy_from_slice(&cfg.current_limit.to_le_bytes());
        t[44..48].copy_from_slice(&350u32.to_le_bytes());
        t[48..52].copy_from_slice(&4095u32.to_le_bytes());
        t[63] = 52;
        t[STATUS_RETURN_LEVEL] = 2;
        Self {
            table: t,
            direction: if direction < 0 { -1.0 } else { 1.0 },
            offset,
            last_instruction: 0.0,
        }
    }

    fn id(&self) -> u8 {
        self.table[ID]
    }

    fn torque_on(&self) -> bool {
        self.table[TORQUE_ENABLE] == 1
    }

    fn current_mode(&self) -> bool {
        self.table[OPERATING_MODE] == 0
    }

    fn i16_at(&self, a: usize) -> i16 {
        i16::from_le_bytes([self.table[a], self.table[a + 1]])
    }

    fn goal_current(&self) -> i16 {
        self.i16_at(GOAL_CURRENT)
    }

    fn return_delay(&self) -> f64 {
        f64::from(self.table[RETURN_DELAY]) * 2e-6
    }

    /// The law the servo applies, in joint coordinates.
    fn law(&self, cfg: &DynamixelServosConfig) -> JointLaw {
        if !(self.torque_on() && self.current_mode()) {
            return JointLaw::ZERO;
        }
        let amp = cfg.current_unit_ma * 1e-3;
        let limit = f64::from(self.i16_at(CURRENT_LIMIT).max(1)) * amp * cfg.torque_constant;
        JointLaw {
            c: self.direction * f64::from(self.goal_current()) * amp * cfg.torque_constant,
            kp: 0.0,
            kd: 0.0,
            limit,
        }
    }

    /// Checks and applies a WRITE of `data` at `address`; returns whether Goal Current was
    /// written.
    fn write(&mut self, address: u16, data: &[u8]) -> Result<bool, ErrorNumber> {
        let start = usize::from(address);
        let end = start + data.len();
        if data.is_empty() || end > TABLE_LEN {
            return Err(ErrorNumber::Access);
        }
        // Every byte in writable items, starting and ending on item boundaries.
        let mut a = start;
        while a < end {
            let Some(&(ia, size, writable)) = ITEMS.iter().find(|(ia, size, _)| {
                let (ia, size) = (usize::from(*ia), usize::from(*size));
                (ia..ia + size).contains(&a)
            }) else {
                return Err(ErrorNumber::Access);
            };
            let (ia, size) = (usize::from(ia), usize::from(size));
            if ia != a || ia + size > end {
                return Err(ErrorNumber::DataLength);
            }
            if !writable || (ia < EEPROM_END && self.torque_on()) {
                return Err(ErrorNumber::Access);
            }
            a += size;
        }
        // A Bus Watchdog error makes the goal items read-only until the item is cleared.
        if self.table[BUS_WATCHDOG] == WATCHDOG_ERROR && start < GOALS.end && GOALS.start < end {
            return Err(ErrorNumber::DataRange);
        }
        let mut next = self.table;
        next[start..end].copy_from_slice(data);
        if !matches!(next[OPERATING_MODE], 0 | 1 | 3 | 4 | 5 | 16)
            || next[TORQUE_ENABLE] > 1
            || next[STATUS_RETURN_LEVEL] > 2
            || next[RETURN_DELAY] > 254
            || next[ID] > MAX_ID
            || (next[BUS_WATCHDOG] != self.table[BUS_WATCHDOG] && next[BUS_WATCHDOG] > 127)
        {
            return Err(ErrorNumber::DataRange);
        }
        let limit = i16::from_le_bytes([next[CURRENT_LIMIT], next[CURRENT_LIMIT + 1]]);
        let goal = i16::from_le_bytes([next[GOAL_CURRENT], next[GOAL_CURRENT + 1]]);
        if limit < 0 || goal.unsigned_abs() > limit.unsigned_abs() {
            return Err(ErrorNumber::DataLimit);
        }
        self.table = next;
        Ok(start <= GOAL_CURRENT && GOAL_CURRENT < end)
    }
}

/// Bytes a host's serial adapter holds for transmission before its writer blocks (the order of
/// a USB-serial adapter's transmit buffer, e.g. the FT232H's 1 KiB): the most of the host's own
/// traffic an instruction can wait behind ([`DxlDevice`]'s timing, module docs).
const HOST_TX_BUFFER: usize = 1024;

/// The three servos and the bus. See the [module docs](self).
#[derive(Debug, Clone)]
pub struct DxlDevice {
    parser: PacketParser<MAX_INSTRUCTION>,
    servos: [Servo; JOINTS],
    cfg: DynamixelServosConfig,
    noise: f64,
    rng: Xoshiro256PlusPlus,
    /// Wall time the last scheduled answer ends, s.
    bus_free: f64,
    /// When the host's last instruction has left the wire (wall time, s).
    host_free: f64,
    counters: DxlCounters,
    faults: FaultInjector,
    /// The plant's time since its release when the bytes being handled arrived (`None`: held),
    /// the clock of the fault windows for every answer.
    fault_time: Option<f64>,
    /// A servo turned its torque off (Shutdown) since the plant's laws were last set.
    shut_down: bool,
}

impl DxlDevice {
    /// From a validated configuration.
    pub fn new(cfg: &VirtualRobotConfig) -> Self {
        let d = cfg.dynamixel;
        let m = &cfg.motors;
        Self {
            parser: PacketParser::new(),
            servos: core::array::from_fn(|i| Servo::new(&d, i, m.direction[i], m.offset[i])),
            cfg: d,
            noise: m.velocity_noise,
            rng: Xoshiro256PlusPlus::seed_from_u64(m.seed),
            bus_free: 0.0,
            host_free: 0.0,
            counters: DxlCounters::default(),
            faults: FaultInjector::new(&cfg.faults, Wire::Binary),
            fault_time: None,
            shut_down: false,
        }
    }

    /// Traffic counters.
    pub fn counters(&self) -> &DxlCounters {
        &self.counters
    }

    /// What the fault injector did so far.
    pub fn fault_stats(&self) -> &FaultStats {
        self.faults.stats()
    }

    /// Whether the injected bus disconnect is due now (true once).
    pub fn disconnect_due(&mut self, rt: &RealTimePlant) -> bool {
        self.faults.disconnect_due(released_time(rt))
    }

    /// Which servos have torque on.
    pub fn enabled(&self) -> [bool; JOINTS] {
        core::array::from_fn(|i| self.servos[i].torque_on())
    }

    /// The laws the servos apply now.
    pub fn laws(&self) -> [JointLaw; JOINTS] {
        core::array::from_fn(|i| self.servos[i].law(&self.cfg))
    }

    /// Servo `i`'s control table.
    pub fn table(&self, i: usize) -> Option<&[u8; TABLE_LEN]> {
        self.servos.get(i).map(|s| &s.table)
    }

    /// Writes the servos' state into a [`Truth`] captured from the (idle) SLCAN device: which
    /// servos are enabled, the fault stats, and the counters in the CAN line's terms (packets
    /// as lines, Goal Current writes as commands, setup instructions as special frames, CRC and
    /// malformed packets as bad lines, error answers as bad frames).
    pub fn amend(&self, truth: &mut Truth) {
        let c = &self.counters;
        truth.enabled = self.enabled();
        truth.channel_open = true;
        truth.dynamixel = true;
        truth.faults = *self.faults.stats();
        truth.device = DeviceCounters {
            lines: c.packets,
            commands: c.commands,
            ignored_commands: c.ignored_commands,
            special: c.setup,
            replies: c.replies,
            bad_lines: c.crc_errors + c.bad_packets,
            bad_frames: c.error_replies,
            unknown_id: c.unknown_id,
            timeouts: c.timeouts,
            ..DeviceCounters::default()
        };
    }

    /// Periodic work at wall time `now`: Bus Watchdogs (module docs), then the plant up to `now`.
    pub fn tick(&mut self, now: f64, rt: &mut RealTimePlant) {
        rt.catch_up(now);
        let mut changed = false;
        for s in &mut self.servos {
            let set = s.table[BUS_WATCHDOG];
            if s.torque_on()
                && (1..=127).contains(&set)
                && now - s.last_instruction > f64::from(set) * WATCHDOG_UNIT
            {
                s.table[BUS_WATCHDOG] = WATCHDOG_ERROR;
                s.table[GOAL_CURRENT..GOAL_CURRENT + 2].copy_from_slice(&[0, 0]);
                self.counters.timeouts += 1;
                changed = true;
            }
        }
        if changed {
            rt.plant_mut().set_laws(self.laws());
        }
    }

    /// Forgets a partial packet (the port was reopened).
    pub fn reset_parser(&mut self) {
        self.parser.reset();
    }

    /// Takes host bytes received at wall time `now` (s) and hands every status packet to `out`.
    /// Allocation-free; the work is bounded by the input length (plus the plant's catch-up).
    pub fn feed(
        &mut self,
        mut input: &[u8],
        now: f64,
        rt: &mut RealTimePlant,
        out: &mut impl FnMut(DxlOutput),
    ) {
        self.fault_time = released_time(rt);
        loop {
            let used = self.parser.push(input);
            input = &input[used..];
            // The packet borrows the parser, so it is copied out before it is handled.
            let mut packet = [0u8; MAX_INSTRUCTION];
            while let Some(r) = self.parser.next_packet() {
                match r {
                    Ok(p) => {
                        let n = p.params.len().min(MAX_INSTRUCTION);
                        packet[..n].copy_from_slice(&p.params[..n]);
                        let (id, code) = (p.id, p.instruction);
                        self.handle(id, code, &packet[..n], now, rt, out);
                    }
                    Err(ParseError::Crc { id, .. }) => {
                        self.counters.crc_errors += 1;
                        if let Some(i) = self.index(id) {
                            let mut sched = self.schedule(now, 10);
                            self.answer(
                                i,
                                StatusError::new(false, Some(ErrorNumber::Crc)),
                                &[],
                                &mut sched,
                                out,
                            );
                        }
                    }
                    Err(_) => self.counters.bad_packets += 1,
                }
            }
            if input.is_empty() {
                break;
            }
        }
    }

    fn index(&self, id: u8) -> Option<usize> {
        self.servos.iter().position(|s| s.id() == id)
    }

    /// Where the answers to an instruction of `len` bytes arriving at `now` start (module docs):
    /// the end of the instruction on the wire, which it cannot enter before the host's previous
    /// instruction has left it.
    fn schedule(&mut self, now: f64, len: usize) -> f64 {
        if now < self.bus_free {
            self.counters.collisions += 1;
        }
        // The host's backlog is bounded by its adapter's transmit buffer: beyond that a real
        // write() blocks. The pty never blocks, so a flood would otherwise push every later
        // answer into the far future.
        let backlog = wire_time(HOST_TX_BUFFER, self.cfg.baud);
        let start = now.max(self.host_free.min(now + backlog));
        let end = start + wire_time(len, self.cfg.baud);
        self.host_free = end;
        end
    }

    /// Sends servo `i`'s status packet after its return delay from `*at`, and moves `*at` to its
    /// end. Every answer of a released plant goes through the fault injector: a silent servo
    /// acknowledges nothing, a dropped or damaged acknowledgement is lost like feedback.
    fn answer(
        &mut self,
        i: usize,
        error: StatusError,
        data: &[u8],
        at: &mut f64,
        out: &mut impl FnMut(DxlOutput),
    ) {
        self.send(i, error, data, at, Some(self.fault_time), out);
    }

    fn send(
        &mut self,
        i: usize,
        error: StatusError,
        data: &[u8],
        at: &mut f64,
        fault_time: Option<Option<f64>>,
        out: &mut impl FnMut(DxlOutput),
    ) {
        let mut buf = [0u8; MAX_STATUS];
        let status = Status {
            id: self.servos[i].id(),
            error,
            data,
        };
        let Ok(mut n) = status.encode(&mut buf) else {
            return;
        };
        let end = *at + self.servos[i].return_delay() + wire_time(n, self.cfg.baud);
        *at = end;
        self.bus_free = self.bus_free.max(end);
        let mut delay = 0.0;
        if let Some(t) = fault_time {
            match self.faults.on_reply(i, t, &mut buf[..n]) {
                Action::Send => {}
                Action::Drop => return,
                Action::Corrupt { len } => n = len.min(n),
                Action::Delay(d) => delay = d,
            }
        }
        self.counters.replies += 1;
        if !error.is_ok() {
            self.counters.error_replies += 1;
        }
        out(DxlOutput::new(end + delay, &buf[..n]));
    }

    /// Brings servo `i`'s present items up to the plant at `now`.
    fn refresh(&mut self, i: usize, rt: &RealTimePlant, now: f64) {
        let p = rt.plant();
        let t = released_time(rt);
        let (q, dq) = (p.joints()[i], p.joint_velocities()[i]);
        let noise = if self.noise > 0.0 {
            self.noise * gaussian(&mut self.rng)
        } else {
            0.0
        };
        let s = &self.servos[i];
        let raw = self.faults.encoder(i, t, s.direction * q + s.offset);
        let counts = (raw * 4096.0 / TAU)
            .round()
            .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
        let rpm = (s.direction * dq + noise) * 60.0 / TAU;
        let vel = (rpm / 0.229)
            .round()
            .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
        let current = if s.torque_on() && s.current_mode() {
            s.goal_current()
        } else {
            0
        };
        let volts = (self.cfg.input_voltage * 10.0).round().clamp(0.0, 65535.0) as u16;
        let tick = ((now * 1e3) as u64 % 32768) as u16;
        let moving = u8::from(vel.unsigned_abs() > 10);
        let code = self.faults.error_code(i, t);
        let s = &mut self.servos[i];
        let t = &mut s.table;
        // Hardware Error Status (70) as on an X-series servo (driver::dynamixel::hardware_error):
        // an error stays recorded until a REBOOT (which these servos do not implement: until the
        // robot restarts), and one the Shutdown item (63) selects turns the torque off.
        if let Some(c) = code {
            t[70] |= c & hardware_error::ALL;
            if c & t[63] != 0 && t[TORQUE_ENABLE] == 1 {
                t[TORQUE_ENABLE] = 0;
                self.shut_down = true;
            }
        }
        t[120..122].copy_from_slice(&tick.to_le_bytes());
        t[122] = moving;
        t[126..128].copy_from_slice(&current.to_le_bytes());
        t[128..132].copy_from_slice(&vel.to_le_bytes());
        t[132..136].copy_from_slice(&counts.to_le_bytes());
        t[144..146].copy_from_slice(&volts.to_le_bytes());
        t[146] = 30;
    }

    /// Servo `i`'s answer to a read of `length` bytes at `address`, sent after `*at`.
    fn read(
        &mut self,
        i: usize,
        (address, length): (u16, u16),
        rt: &RealTimePlant,
        now: f64,
        at: &mut f64,
        out: &mut impl FnMut(DxlOutput),
    ) {
        let (a, n) = (usize::from(address), usize::from(length));
        if n == 0 || a + n > TABLE_LEN {
            self.answer(
                i,
                StatusError::new(false, Some(ErrorNumber::Access)),
                &[],
                at,
                out,
            );
            return;
        }
        self.refresh(i, rt, now);
        let data = self.servos[i].table;
        // The alert bit mirrors Hardware Error Status, as on the real servo.
        let error = StatusError::new(data[70] != 0, None);
        self.send(i, error, &data[a..a + n], at, Some(released_time(rt)), out);
    }

    /// Applies a write to servo `i`; returns the error to answer with.
    fn write(
        &mut self,
        i: usize,
        address: u16,
        data: &[u8],
        now: f64,
        rt: &mut RealTimePlant,
    ) -> Option<ErrorNumber> {
        match self.servos[i].write(address, data) {
            Ok(goal) => {
                if goal {
                    let s = &mut self.servos[i];
                    let tau = f64::from(s.goal_current())
                        * self.cfg.current_unit_ma
                        * 1e-3
                        * self.cfg.torque_constant;
                    self.faults.on_command(tau, true);
                    if s.torque_on() && s.current_mode() {
                        self.counters.commands += 1;
                        if self.servos.iter().all(|s| s.torque_on() && s.current_mode()) {
                            rt.release(now);
                        }
                    } else {
                        self.counters.ignored_commands += 1;
                    }
                } else {
                    self.counters.setup += 1;
                }
                rt.plant_mut().set_laws(self.laws());
                None
            }
            Err(e) => Some(e),
        }
    }

    fn level(&self, i: usize) -> u8 {
        self.servos[i].table[STATUS_RETURN_LEVEL]
    }

    fn handle(
        &mut self,
        id: u8,
        code: u8,
        params: &[u8],
        now: f64,
        rt: &mut RealTimePlant,
        out: &mut impl FnMut(DxlOutput),
    ) {
        if code == inst::STATUS {
            self.counters.unknown_id += 1;
            return;
        }
        let target = self.index(id);
        if target.is_none() && id != BROADCAST_ID {
            self.counters.unknown_id += 1;
            return;
        }
        self.counters.packets += 1;
        // Every instruction addressed to a servo (or to all) feeds its Bus Watchdog.
        for (i, s) in self.servos.iter_mut().enumerate() {
            if target.is_none_or(|t| t == i) {
                s.last_instruction = now;
            }
        }
        // The state every answer to this packet reports.
        rt.catch_up(now);
        let len = params.len() + 10;
        let mut at = self.schedule(now, len);
        let fail = |e| StatusError::new(false, Some(e));
        let instruction = match Instruction::decode(code, params) {
            Ok(i) => i,
            Err(_) => {
                self.counters.bad_packets += 1;
                if let Some(i) = target {
                    self.answer(i, fail(ErrorNumber::ResultFail), &[], &mut at, out);
                }
                return;
            }
        };
        match (instruction, target) {
            (Instruction::Ping, _) => {
                self.counters.setup += 1;
                for i in 0..JOINTS {
                    if target.is_none_or(|t| t == i) {
                        let t = self.servos[i].table;
                        self.answer(i, StatusError::NONE, &[t[0], t[1], t[6]], &mut at, out);
                    }
                }
            }
            (Instruction::Read { address, length }, Some(i)) => {
                self.counters.setup += 1;
                if self.level(i) >= 1 {
                    self.read(i, (address, length), rt, now, &mut at, out);
                }
            }
            (Instruction::Write { address, data }, _) => {
                for i in 0..JOINTS {
                    if target.is_none_or(|t| t == i) {
                        // The level in force when the instruction arrived decides the answer.
                        let answer = target.is_some() && self.level(i) >= 2;
                        let e = self.write(i, address, data, now, rt);
                        if answer {
                            self.answer(i, e.map_or(StatusError::NONE, fail), &[], &mut at, out);
                        }
                    }
                }
            }
            (Instruction::SyncRead { address, length, ids }, None) => {
                for &sid in ids {
                    if let Some(i) = self.index(sid) {
                        if self.level(i) >= 1 {
                            self.read(i, (address, length), rt, now, &mut at, out);
                        }
                    }
                }
            }
            (Instruction::SyncWrite { address, data }, None) => {
                for (sid, bytes) in data.iter() {
                    if let Some(i) = self.index(sid) {
                        // No answer to carry an error: a refused record is simply not applied.
                        let _ = self.write(i, address, bytes, now, rt);
                    }
                }
            }
            (b @ Instruction::BulkRead { .. }, None) => {
                for e in b.bulk_read_entries() {
                    if let Some(i) = self.index(e.id) {
                        if self.level(i) >= 1 {
                            self.read(i, (e.address, e.length), rt, now, &mut at, out);
                        }
                    }
                }
            }
            (_, Some(i)) => {
                if self.level(i) >= 2 {
                    self.answer(i, fail(ErrorNumber::Instruction), &[], &mut at, out);
                }
            }
            (_, None) => {}
        }
        if std::mem::take(&mut self.shut_down) {
            rt.plant_mut().set_laws(self.laws());
        }
    }
}

/// Plant time since the release, the fault injector's clock; `None` while held.
fn released_time(rt: &RealTimePlant) -> Option<f64> {
    let p = rt.plant();
    p.is_released().then(|| p.t())
}

/// A standard normal sample (Box–Muller; `1 - u` keeps the logarithm finite).
fn gaussian(rng: &mut Xoshiro256PlusPlus) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::dynamixel::SyncWriteData;
    use crate::robot::HIP;
    use crate::virtual_robot::plant::Plant;

    struct Bench {
        dev: DxlDevice,
        rt: RealTimePlant,
        out: Vec<DxlOutput>,
    }

    impl Bench {
        fn new(cfg: VirtualRobotConfig) -> Self {
            Self {
                dev: DxlDevice::new(&cfg),
                rt: RealTimePlant::new(Plant::new(&cfg.plant_config()).unwrap()),
                out: Vec::new(),
            }
        }

        /// Sends `i` to `id` at `now`; returns the answers as (id, error, data).
        fn send(&mut self, id: u8, i: Instruction<'_>, now: f64) -> Vec<(u8, u8, Vec<u8>)> {
            let mut buf = [0u8; 256];
            let n = i.encode(id, &mut buf).unwrap();
            self.out.clear();
            let out = &mut self.out;
            self.dev.feed(&buf[..n], now, &mut self.rt, &mut |o| out.push(o));
            let mut p = PacketParser::<512>::new();
            let mut got = Vec::new();
            for o in &self.out {
                p.push(o.bytes());
                while let Some(Ok(pk)) = p.next_packet() {
                    let s = pk.status().unwrap();
                    got.push((s.id, s.error.0, s.data.to_vec()));
                }
            }
            got
        }

        fn write(&mut self, id: u8, address: u16, data: &[u8]) -> u8 {
            let r = self.send(id, Instruction::Write { address, data }, 0.0);
            assert!(
                !r.is_empty(),
                "no answer: {:?} {:?}",
                self.dev.counters(),
                self.out.len()
            );
            r[0].1
        }
    }

    #[test]
    fn ping_read_and_the_factory_table() {
        let mut b = Bench::new(VirtualRobotConfig::default());
        assert_eq!(b.send(1, Instruction::Ping, 0.0), [(1, 0, vec![0xFC, 0x03, 48])]);
        // 10 ms later: the first ping and its answer have left the wire.
        let all = b.send(BROADCAST_ID, Instruction::Ping, 0.01);
        assert_eq!(all.iter().map(|a| a.0).collect::<Vec<_>>(), [1, 2, 3]);
        // Each answer waits its return delay (500 us) after the previous one.
        let due: Vec<u64> = b.out.iter().map(|o| o.due_us).collect();
        assert_eq!(due[0], 10_000 + (2.5 * 10.0 + 500.0 + 2.5 * 14.0) as u64);
        assert_eq!(due[1] - due[0], 500 + 35);
        assert!(b.send(9, Instruction::Ping, 0.0).is_empty());
        let r = b.send(
            2,
            Instruction::Read {
                address: 11,
                length: 1,
            },
            0.0,
        );
        assert_eq!(r, [(2, 0, vec![3])]);
        let r = b.send(
            2,
            Instruction::Read {
                address: 140,
                length: 10,
            },
            0.0,
        );
        assert_eq!(r, [(2, 7, vec![])]);
        assert!(b
            .send(
                BROADCAST_ID,
                Instruction::Read {
                    address: 0,
                    length: 2
                },
                0.0
            )
            .is_empty());
        let r = b.send(
            3,
            Instruction::Read {
                address: 0,
                length: TABLE_LEN as u16,
            },
            0.0,
        );
        assert_eq!(r[0].2.len(), TABLE_LEN);
    }

    #[test]
    fn write_rules() {
        let mut b = Bench::new(VirtualRobotConfig::default());
        assert_eq!(b.write(1, 11, &[0]), 0, "mode with torque off");
        assert_eq!(b.write(1, 11, &[2]), 4, "no such mode");
        assert_eq!(b.write(1, 64, &[1]), 0);
        assert_eq!(b.write(1, 11, &[3]), 7, "EEPROM with torque on");
        assert_eq!(b.write(1, 102, &[0x10]), 5, "half an item");
        assert_eq!(b.write(1, 101, &[0, 0]), 5, "starts inside Goal PWM");
        assert_eq!(b.write(1, 94, &[0, 0]), 7, "no item at 94");
        assert_eq!(b.write(1, 126, &[0, 0]), 7, "read-only");
        assert_eq!(b.write(1, 102, &2000i16.to_le_bytes()), 6, "beyond Current Limit");
        assert_eq!(b.write(1, 102, &(-1193i16).to_le_bytes()), 0);
        assert_eq!(b.write(1, 64, &[2]), 4);
        let code = inst::REBOOT;
        let r = b.send(1, Instruction::Other { code, params: &[] }, 0.0);
        assert_eq!(r[0].1, 2);
        // Status Return Level 1: writes go unanswered, reads still answer.
        assert_eq!(b.write(2, 68, &[1]), 0);
        assert!(b
            .send(
                2,
                Instruction::Write {
                    address: 65,
                    data: &[1]
                },
                0.0
            )
            .is_empty());
        assert_eq!(
            b.send(
                2,
                Instruction::Read {
                    address: 65,
                    length: 1
                },
                0.0
            )[0]
            .2,
            [1]
        );
    }

    /// A SYNC_WRITE and the SYNC_READ written right after it, delivered in one chunk: the read
    /// goes on the wire only after the write has left it, so its answers are due the write's wire
    /// time later than they would be alone — never sooner than a real bus allows.
    #[test]
    fn back_to_back_instructions_share_the_wire() {
        let mut cfg = VirtualRobotConfig::default();
        cfg.dynamixel.baud = 4_000_000;
        cfg.dynamixel.return_delay_us = 0;
        let mut b = Bench::new(cfg);
        for id in 1..=3 {
            b.write(id, 11, &[0]);
            b.write(id, 64, &[1]);
        }
        let recs = [1, 0, 0, 2, 0, 0, 3, 0, 0];
        let sw = Instruction::SyncWrite {
            address: 102,
            data: SyncWriteData::new(2, &recs).unwrap(),
        };
        let sr = Instruction::SyncRead {
            address: 126,
            length: 10,
            ids: &[1, 2, 3],
        };
        let mut buf = [0u8; 128];
        let n_w = sw.encode(BROADCAST_ID, &mut buf).unwrap();
        let n_r = sr.encode(BROADCAST_ID, &mut buf[n_w..]).unwrap();
        let (now, us) = (0.5, |bytes: usize| wire_time(bytes, 4_000_000) * 1e6);
        let collisions = b.dev.counters().collisions;
        b.out.clear();
        let out = &mut b.out;
        b.dev
            .feed(&buf[..n_w + n_r], now, &mut b.rt, &mut |o| out.push(o));
        assert_eq!(b.out.len(), 3);
        let first = b.out[0].due_us as f64 - now * 1e6;
        // Write, then read, then the first 21-byte answer, each at its wire time.
        let want = us(n_w) + us(n_r) + us(21);
        assert!((first - want).abs() <= 1.0, "{first} us, want {want} us");
        assert_eq!(
            b.dev.counters().collisions,
            collisions,
            "the host's own packets do not collide"
        );
    }

    /// Bus Watchdog (98) as the e-manual has it: armed in 20 ms units while torque is on, fed by
    /// every instruction addressed to the servo (broadcast SYNC_WRITEs included); once tripped
    /// the goal current is 0, the item reads -1 and goal writes are refused — silently inside a
    /// SYNC_WRITE — until the host writes 0.
    #[test]
    fn bus_watchdog_stops_a_forgotten_servo_until_cleared() {
        let mut b = Bench::new(VirtualRobotConfig::default());
        let at = |b: &mut Bench, id: u8, address: u16, data: &[u8], now: f64| {
            b.send(id, Instruction::Write { address, data }, now)[0].1
        };
        for id in 1..=3 {
            assert_eq!(at(&mut b, id, 11, &[0], 0.0), 0);
            assert_eq!(at(&mut b, id, 64, &[1], 0.0), 0);
        }
        assert_eq!(at(&mut b, 1, 98, &[128], 0.0), 4, "beyond 127 units");
        assert_eq!(
            at(&mut b, 1, 98, &[0xFF], 0.0),
            4,
            "-1 is the error, not a setting"
        );
        let goal = |current: i16| {
            let [lo, hi] = current.to_le_bytes();
            [1, lo, hi, 2, lo, hi, 3, lo, hi]
        };
        let sync_goal = |b: &mut Bench, current: i16, now: f64| {
            let recs = goal(current);
            let data = SyncWriteData::new(2, &recs).unwrap();
            b.send(BROADCAST_ID, Instruction::SyncWrite { address: 102, data }, now);
        };
        for id in 1..=3 {
            assert_eq!(at(&mut b, id, 98, &[1], 1.0), 0, "20 ms");
        }
        sync_goal(&mut b, 300, 1.0);
        // Fed every 15 ms by the SYNC_WRITEs: never trips.
        for k in 1..=10 {
            let now = 1.0 + 0.015 * f64::from(k);
            b.dev.tick(now, &mut b.rt);
            sync_goal(&mut b, 300, now);
        }
        assert_eq!(b.dev.counters().timeouts, 0);
        assert!(b.dev.laws()[HIP].c != 0.0);
        // Silent for 25 ms: every servo stops.
        let quiet = 1.15 + 0.025;
        b.dev.tick(quiet, &mut b.rt);
        assert_eq!(b.dev.counters().timeouts, 3);
        for i in 0..JOINTS {
            let t = b.dev.table(i).unwrap();
            assert_eq!(t[98], 0xFF, "servo {i} reads -1");
            assert_eq!(i16::from_le_bytes([t[102], t[103]]), 0);
            assert_eq!(b.dev.laws()[i].c, 0.0);
        }
        // Goal writes are refused: a WRITE says so, a SYNC_WRITE is silently not applied.
        assert_eq!(
            at(&mut b, 1, 102, &300i16.to_le_bytes(), quiet),
            4,
            "Data Range error"
        );
        sync_goal(&mut b, 300, quiet);
        assert_eq!(b.dev.laws()[HIP].c, 0.0, "a tripped servo ignores the SYNC_WRITE");
        b.dev.tick(quiet + 0.001, &mut b.rt);
        assert_eq!(b.dev.counters().timeouts, 3, "tripped once");
        // Clear (0) and arm again, as the driver does: the next goal is taken.
        let data = SyncWriteData::new(1, &[1, 0, 2, 0, 3, 0]).unwrap();
        b.send(
            BROADCAST_ID,
            Instruction::SyncWrite { address: 98, data },
            quiet + 0.002,
        );
        let data = SyncWriteData::new(1, &[1, 1, 2, 1, 3, 1]).unwrap();
        b.send(
            BROADCAST_ID,
            Instruction::SyncWrite { address: 98, data },
            quiet + 0.002,
        );
        sync_goal(&mut b, 300, quiet + 0.002);
        assert!(b.dev.laws().iter().all(|l| l.c != 0.0));
        assert_eq!(b.dev.table(0).unwrap()[98], 1);
        // With torque off the watchdog does not watch.
        for id in 1..=3 {
            assert_eq!(at(&mut b, id, 64, &[0], quiet + 0.003), 0);
        }
        b.dev.tick(quiet + 1.0, &mut b.rt);
        assert_eq!(b.dev.counters().timeouts, 3);
    }

    #[test]
    fn current_control_moves_the_plant_and_sync_read_reports_it() {
        let mut cfg = VirtualRobotConfig::default();
        cfg.motors.direction = [1, -1, 1];
        let mut b = Bench::new(cfg);
        for id in 1..=3 {
            b.write(id, 11, &[0]);
            b.write(id, 9, &[0]);
            b.write(id, 64, &[1]);
        }
        assert_eq!(b.dev.enabled(), [true; 3]);
        assert!(!b.rt.plant().is_released());
        let recs = [1, 100, 0, 2, 0x9C, 0xFF, 3, 0, 0];
        let sw = Instruction::SyncWrite {
            address: 102,
            data: SyncWriteData::new(2, &recs).unwrap(),
        };
        assert!(b.send(BROADCAST_ID, sw, 0.1).is_empty());
        assert!(b.rt.plant().is_released());
        let kt = 4.1 / 2.3 * 2.69e-3;
        let laws = b.rt.plant().laws();
        assert!((laws[HIP].c - 100.0 * kt).abs() < 1e-12);
        assert!(
            (laws[1].c - 100.0 * kt).abs() < 1e-12,
            "direction -1 and -100 units"
        );
        let sr = Instruction::SyncRead {
            address: 126,
            length: 10,
            ids: &[1, 2, 3],
        };
        let r = b.send(BROADCAST_ID, sr, 0.12);
        assert_eq!(r.len(), 3);
        let q = b.rt.plant().joints();
        for (i, (id, err, d)) in r.iter().enumerate() {
            assert_eq!((*id, *err), (i as u8 + 1, 0));
            let counts = i32::from_le_bytes([d[6], d[7], d[8], d[9]]);
            let sign = if i == 1 { -1.0 } else { 1.0 };
            assert!((f64::from(counts) * TAU / 4096.0 - sign * q[i]).abs() <= TAU / 8192.0 + 1e-12);
        }
        assert_eq!(i16::from_le_bytes([r[0].2[0], r[0].2[1]]), 100);
        // 4 Mbaud, zero return delay: request 17 B, then 21 B per answer.
        for (o, want) in b.out.iter().zip([95.0, 147.5, 200.0]) {
            assert!((o.due_us as f64 - 120_000.0 - want).abs() <= 1.0, "{}", o.due_us);
        }
        assert_eq!(b.dev.counters().commands, 3);
    }

    #[test]
    fn garbage_and_bad_crc() {
        let mut b = Bench::new(VirtualRobotConfig::default());
        let mut buf = [0u8; 32];
        let n = Instruction::Ping.encode(2, &mut buf).unwrap();
        buf[n - 1] ^= 0xFF;
        let mut input: Vec<u8> = (0..=255u8).cycle().take(2000).collect();
        input.extend(&buf[..n]);
        let out = &mut b.out;
        b.dev.feed(&input, 0.0, &mut b.rt, &mut |o| out.push(o));
        assert_eq!(b.dev.counters().crc_errors, 1);
        assert_eq!(b.out.len(), 1, "a CRC error answer");
        assert_eq!(b.send(2, Instruction::Ping, 0.0).len(), 1, "resynchronised");
    }

    #[test]
    fn config_errors_name_the_field() {
        let cases = [
            ("[dynamixel]\nids = [1, 1, 3]", "dynamixel.ids"),
            ("[dynamixel]\nids = [1, 2, 253]", "dynamixel.ids"),
            ("[dynamixel]\ntorque_constant = 0.0", "dynamixel.torque_constant"),
            ("[dynamixel]\nreturn_delay_us = 600", "dynamixel.return_delay_us"),
            ("[dynamixel]\ncurrent_limit = 0", "dynamixel.current_limit"),
            ("[dynamixel]\nbaud = 400000", "dynamixel.baud"),
        ];
        for (text, field) in cases {
            let e = VirtualRobotConfig::from_toml_str(text).unwrap_err();
            assert_eq!(e.field(), Some(field), "{text}: {e}");
        }
        let c =
            VirtualRobotConfig::from_toml_str("bus = \"dynamixel\"\n[dynamixel]\nbaud = 1000000").unwrap();
        assert_eq!(c.dynamixel.baud, 1_000_000);
    }
}
