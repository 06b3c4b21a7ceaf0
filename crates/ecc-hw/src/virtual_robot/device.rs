//! The device side: an SLCAN (Lawicel ASCII) adapter with three MIT-mode drivers on its bus.
//!
//! [`Device::feed`] takes the bytes the host wrote, in chunks of any size, and produces the
//! lines the adapter writes back, each with the wall time it is due ([`Output`]). It is pure
//! bookkeeping — no I/O, no threads, no clock of its own — so it can be tested with a simulated
//! clock; the threads of [`super::VirtualRobot`] move the bytes.
//!
//! # The adapter
//!
//! | host line | channel closed | channel open |
//! |---|---|---|
//! | `O`, `L` (open, listen-only) | CR, opens | CR (as CANable's firmware; Lawicel would BELL) |
//! | `C` | CR | CR, closes |
//! | `Sn`, `sxxyy` | CR (the bit rate is accepted and ignored) | BELL |
//! | `V`, `N` | `V1013`, `NVR01` | same |
//! | `F` | BELL | `F00` |
//! | `Zn`, `Mxxxxxxxx`, `mxxxxxxxx` | CR (no acceptance filtering is done) | CR |
//! | `t`, `T`, `r`, `R` | BELL, frame dropped | `z`/`Z` CR (if `tx_ack`), frame onto the bus |
//! | empty line | nothing (hosts send CRs to flush) | nothing |
//! | anything unparsable | BELL | BELL |
//!
//! Listen-only refuses frames like a closed channel. With timestamps on (`Z1`), reply frames
//! carry the wall-clock milliseconds modulo 60 000.
//!
//! # The bus
//!
//! A data frame with a standard id equal to a motor's id reaches that motor; any other frame
//! (unknown id, extended id) finds no node and is counted. A motor ignores remote frames and
//! payloads that are not 8 bytes long (counted as bad frames); every 8-byte payload is a request
//! ([`MitRequest::decode`]) and is answered, after the reply latency, with a frame on
//! `reply_id` whose payload is the [`MitReply`] of the motor's id, its reported position and
//! velocity and the torque it applies, 6 bytes or 8 with temperature and error code 0.
//!
//! The plant is released (the person lets go) at the first command frame that reaches an enabled
//! motor while all three motors are enabled.

use embedded_can::{Frame, Id, StandardId};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::protocol::mit::{MitRanges, MitReply, MitRequest};
use crate::protocol::slcan::{
    encode, encode_with_timestamp, CanFrame, Command, Event, ParseError, SlcanCommandParser,
};
use crate::robot::JOINTS;

use super::clock::RealTimePlant;
use super::config::VirtualRobotConfig;
use super::faults::{Action, FaultInjector, FaultStats, Wire};
use super::motor::VirtualMotor;
use super::plant::JointLaw;

/// What the adapter's version command answers (hardware 1.0, software 1.3, Lawicel's example).
pub const VERSION: &[u8] = b"V1013";
/// What the serial-number command answers.
pub const SERIAL: &[u8] = b"NVR01";

/// Longest line the device writes: an SLCAN frame line.
const LINE: usize = crate::protocol::slcan::MAX_FRAME_LINE;

/// Bytes for the host, due at a wall time: an SLCAN line here ([`Output`]), a DYNAMIXEL status
/// packet in [`super::dxl_device`]. `N` bounds the message; nothing is allocated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Timed<const N: usize> {
    /// Wall time to write it, µs since spawn (integral, so outputs order exactly).
    pub due_us: u64,
    len: u16,
    buf: [u8; N],
}

impl<const N: usize> Timed<N> {
    /// `bytes` (cut to `N`) due at wall time `due`, s since spawn.
    pub(super) fn new(due: f64, bytes: &[u8]) -> Self {
        let mut buf = [0; N];
        let len = bytes.len().min(N);
        buf[..len].copy_from_slice(&bytes[..len]);
        Self {
            due_us: (due.max(0.0) * 1e6).round() as u64,
            len: len as u16,
            buf,
        }
    }

    /// The bytes (an SLCAN line with its terminator, a whole status packet).
    pub fn bytes(&self) -> &[u8] {
        &self.buf[..usize::from(self.len)]
    }
}

/// One line for the host, due at a wall time.
pub type Output = Timed<LINE>;

/// Counters of the traffic the device saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DeviceCounters {
    /// Complete lines received (empty ones included).
    pub lines: u64,
    /// Command frames taken by an enabled motor.
    pub commands: u64,
    /// Command frames to a disabled motor (ignored, still answered).
    pub ignored_commands: u64,
    /// Special frames (enter, exit, zero).
    pub special: u64,
    /// Replies sent.
    pub replies: u64,
    /// Lines that did not parse (answered with BELL).
    pub bad_lines: u64,
    /// Frames to a motor that it could not read: remote, or not 8 bytes.
    pub bad_frames: u64,
    /// Frames no motor answers to (unknown or extended id).
    pub unknown_id: u64,
    /// Frames refused because the channel was closed or listen-only.
    pub closed_frames: u64,
    /// BELLs written.
    pub bells: u64,
    /// Motor command timeouts.
    pub timeouts: u64,
    /// Replies that could not be encoded (a non-finite state).
    pub reply_errors: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Channel {
    Closed,
    Open,
    ListenOnly,
}

/// The adapter and its motors. See the [module docs](self).
#[derive(Debug, Clone)]
pub struct Device {
    parser: SlcanCommandParser,
    channel: Channel,
    timestamps: bool,
    motors: [VirtualMotor; JOINTS],
    reply_id: StandardId,
    ranges: MitRanges,
    latency: f64,
    tx_ack: bool,
    status: Option<f64>,
    noise: f64,
    rng: Xoshiro256PlusPlus,
    timeout: f64,
    counters: DeviceCounters,
    faults: FaultInjector,
    /// Temperature of an 8-byte reply sent only to carry an injected error code, °C.
    temperature: f64,
}

impl Device {
    /// From a validated configuration (ids out of range are clamped to the largest standard id,
    /// which validation refuses first).
    pub fn new(cfg: &VirtualRobotConfig) -> Self {
        let m = &cfg.motors;
        let motors = core::array::from_fn(|i| {
            VirtualMotor::new(
                m.ids[i],
                m.direction[i],
                m.offset[i],
                m.torque_limit,
                m.counts_per_rev,
            )
        });
        Self {
            parser: SlcanCommandParser::new(),
            channel: Channel::Closed,
            timestamps: false,
            motors,
            reply_id: StandardId::new(m.reply_id).unwrap_or(StandardId::MAX),
            ranges: m.ranges.ranges(),
            latency: m.reply_latency_us as f64 * 1e-6,
            tx_ack: cfg.adapter.tx_ack,
            status: m.reply_status.then_some(m.temperature),
            noise: m.velocity_noise,
            rng: Xoshiro256PlusPlus::seed_from_u64(m.seed),
            timeout: m.timeout_ms * 1e-3,
            counters: DeviceCounters::default(),
            faults: FaultInjector::new(&cfg.faults, Wire::Text),
            temperature: m.temperature,
        }
    }

    /// Traffic counters.
    pub fn counters(&self) -> &DeviceCounters {
        &self.counters
    }

    /// The motors, by [`crate::robot`] index.
    pub fn motors(&self) -> &[VirtualMotor; JOINTS] {
        &self.motors
    }

    /// What the fault injector did so far, and the command audit.
    pub fn fault_stats(&self) -> &FaultStats {
        self.faults.stats()
    }

    /// Whether the injected bus disconnect is due now (true once); the runtime then closes the
    /// pty.
    pub fn disconnect_due(&mut self, rt: &RealTimePlant) -> bool {
        let t = released_time(rt);
        self.faults.disconnect_due(t)
    }

    /// Which motors are in motor mode.
    pub fn enabled(&self) -> [bool; JOINTS] {
        self.motors.map(|m| m.is_enabled())
    }

    /// Whether the CAN channel is open (or listen-only).
    pub fn is_open(&self) -> bool {
        self.channel != Channel::Closed
    }

    /// The laws the motors apply now.
    pub fn laws(&self) -> [JointLaw; JOINTS] {
        self.motors.map(|m| m.law())
    }

    /// Takes host bytes received at wall time `now` (s) and hands every line to write to `out`.
    /// Allocation-free; the work is bounded by the input length (plus the plant's catch-up).
    pub fn feed(&mut self, mut input: &[u8], now: f64, rt: &mut RealTimePlant, out: &mut impl FnMut(Output)) {
        loop {
            let used = self.parser.push(input);
            input = &input[used..];
            while let Some(cmd) = self.parser.next_command() {
                self.handle(cmd, now, rt, out);
            }
            if input.is_empty() {
                break;
            }
        }
    }

    /// Periodic work at wall time `now`: motor timeouts, then the plant up to `now`.
    pub fn tick(&mut self, now: f64, rt: &mut RealTimePlant) {
        rt.catch_up(now);
        let mut changed = false;
        for m in &mut self.motors {
            if m.check_timeout(now, self.timeout) {
                self.counters.timeouts += 1;
                changed = true;
            }
        }
        if changed {
            rt.plant_mut().set_laws(self.laws());
        }
    }

    /// Forgets a partial line (the port was reopened).
    pub fn reset_parser(&mut self) {
        self.parser.reset();
    }

    fn event(&mut self, e: Event<'_>, due: f64, out: &mut impl FnMut(Output)) {
        let mut buf = [0u8; LINE];
        if let Ok(n) = e.encode(&mut buf) {
            if e == Event::Bell {
                self.counters.bells += 1;
            }
            out(Output::new(due, &buf[..n]));
        }
    }

    fn handle(
        &mut self,
        cmd: Result<Command, ParseError>,
        now: f64,
        rt: &mut RealTimePlant,
        out: &mut impl FnMut(Output),
    ) {
        self.counters.lines += 1;
        let closed = self.channel == Channel::Closed;
        let reply = match cmd {
            Err(ParseError::Empty) => return,
            Err(_) => {
                self.counters.bad_lines += 1;
                Event::Bell
            }
            Ok(Command::Open) => {
                self.channel = Channel::Open;
                Event::Ack
            }
            Ok(Command::ListenOnly) => {
                self.channel = Channel::ListenOnly;
                Event::Ack
            }
            Ok(Command::Close) => {
                self.channel = Channel::Closed;
                Event::Ack
            }
            Ok(Command::SetBitrate(_) | Command::SetBtr { .. }) if closed => Event::Ack,
            Ok(Command::SetBitrate(_) | Command::SetBtr { .. }) => Event::Bell,
            Ok(Command::Version) => Event::Response(VERSION),
            Ok(Command::SerialNumber) => Event::Response(SERIAL),
            Ok(Command::StatusFlags) if closed => Event::Bell,
            Ok(Command::StatusFlags) => Event::Response(b"F00"),
            Ok(Command::Timestamps(on)) => {
                self.timestamps = on;
                Event::Ack
            }
            Ok(Command::AcceptanceCode(_) | Command::AcceptanceMask(_)) => Event::Ack,
            Ok(Command::Transmit(frame)) => {
                if self.channel != Channel::Open {
                    self.counters.closed_frames += 1;
                    Event::Bell
                } else {
                    if self.tx_ack {
                        let ack = Event::TxAck {
                            extended: frame.is_extended(),
                        };
                        self.event(ack, now, out);
                    }
                    self.bus(&frame, now, rt, out);
                    return;
                }
            }
        };
        self.event(reply, now, out);
    }

    /// A frame on the bus at wall time `now`.
    fn bus(&mut self, frame: &CanFrame, now: f64, rt: &mut RealTimePlant, out: &mut impl FnMut(Output)) {
        let Id::Standard(id) = frame.id() else {
            self.counters.unknown_id += 1;
            return;
        };
        let Some(i) = self.motors.iter().position(|m| m.id() == id.as_raw()) else {
            self.counters.unknown_id += 1;
            return;
        };
        if frame.is_remote_frame() {
            self.counters.bad_frames += 1;
            return;
        }
        let Ok(request) = MitRequest::decode(frame.data(), &self.ranges) else {
            self.counters.bad_frames += 1;
            return;
        };
        // The state the request meets, and the reply reports.
        rt.catch_up(now);
        let q = rt.plant().joints();
        match request {
            MitRequest::Special(s) => {
                self.counters.special += 1;
                self.motors[i].special(s, q[i], now);
            }
            MitRequest::Command(c) => {
                let finite = [c.p_des, c.v_des, c.kp, c.kd].iter().all(|x| x.is_finite());
                self.faults.on_command(c.t_ff, finite);
                if self.motors[i].take(c, now) {
                    self.counters.commands += 1;
                    if self.motors.iter().all(VirtualMotor::is_enabled) {
                        rt.release(now);
                    }
                } else {
                    self.counters.ignored_commands += 1;
                }
            }
        }
        rt.plant_mut().set_laws(self.laws());
        self.reply(i, now, rt, out);
    }

    fn reply(&mut self, i: usize, now: f64, rt: &RealTimePlant, out: &mut impl FnMut(Output)) {
        let plant = rt.plant();
        let m = self.motors[i];
        let noise = if self.noise > 0.0 {
            self.noise * gaussian(&mut self.rng)
        } else {
            0.0
        };
        let t = released_time(rt);
        // An injected error needs the 8-byte reply, the only one with an error code.
        let code = self.faults.error_code(i, t);
        let temperature = self.status.or(code.map(|_| self.temperature));
        let reply = MitReply {
            motor_id: m.id() as u8,
            position: self.faults.encoder(i, t, m.position(plant.joints()[i])),
            velocity: m.velocity(plant.joint_velocities()[i]) + noise,
            torque: m.motor_torque(plant.law_torques()[i]),
            temperature,
            error_code: temperature.map(|_| code.unwrap_or(0)),
        };
        let mut payload = [0u8; 8];
        let Ok((n, _)) = reply.encode_clamped(&self.ranges, &mut payload) else {
            self.counters.reply_errors += 1;
            return;
        };
        let Some(frame) = CanFrame::new(self.reply_id, &payload[..n]) else {
            self.counters.reply_errors += 1;
            return;
        };
        let mut line = [0u8; LINE];
        let written = if self.timestamps {
            let ms = ((now * 1e3) as u64 % 60_000) as u16;
            encode_with_timestamp(&frame, ms, &mut line)
        } else {
            encode(&frame, &mut line)
        };
        if let Ok(len) = written {
            let (len, delay) = match self.faults.on_reply(i, t, &mut line[..len]) {
                Action::Send => (len, 0.0),
                Action::Drop => return,
                Action::Corrupt { len: n } => (n.min(len), 0.0),
                Action::Delay(d) => (len, d),
            };
            self.counters.replies += 1;
            out(Output::new(now + self.latency + delay, &line[..len]));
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
    (-2.0 * u1.ln()).sqrt() * (core::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::mit::{MitCommand, SpecialCommand};
    use crate::protocol::slcan::{SlcanParser, BELL, CR};
    use crate::robot::{ANKLE_A, HIP};
    use crate::virtual_robot::plant::Plant;

    struct Bench {
        dev: Device,
        rt: RealTimePlant,
        out: Vec<Output>,
    }

    impl Bench {
        fn new(cfg: VirtualRobotConfig) -> Self {
            Self {
                dev: Device::new(&cfg),
                rt: RealTimePlant::new(Plant::new(&cfg.plant_config()).unwrap()),
                out: Vec::new(),
            }
        }

        /// Feeds `input` at `now` and returns what was written, concatenated.
        fn send(&mut self, input: &[u8], now: f64) -> Vec<u8> {
            self.out.clear();
            let out = &mut self.out;
            self.dev.feed(input, now, &mut self.rt, &mut |o| out.push(o));
            self.out.iter().flat_map(|o| o.bytes().to_vec()).collect()
        }

        fn frame(&mut self, id: u16, data: &[u8], now: f64) -> Vec<u8> {
            let f = CanFrame::new(StandardId::new(id).unwrap(), data).unwrap();
            let mut line = [0u8; 32];
            let n = encode(&f, &mut line).unwrap();
            self.send(&line[..n], now)
        }
    }

    /// The MIT replies in the adapter's output.
    fn replies(bytes: &[u8], ranges: &MitRanges) -> Vec<MitReply> {
        let mut p = SlcanParser::new();
        let mut got = Vec::new();
        p.feed(bytes, |e| {
            if let Ok(Event::Frame { frame, .. }) = e {
                got.push(MitReply::decode(frame.data(), ranges).unwrap());
            }
        });
        got
    }

    #[test]
    fn adapter_commands() {
        let mut b = Bench::new(VirtualRobotConfig::default());
        assert_eq!(b.send(b"\r\r\rV\rN\r", 0.0), b"V1013\rNVR01\r");
        assert_eq!(b.send(b"F\r", 0.0), [BELL]);
        assert_eq!(b.send(b"S8\rO\r", 0.0), [CR, CR]);
        assert!(b.dev.is_open());
        assert_eq!(b.send(b"S6\rF\rO\r", 0.0), b"\x07F00\r\r");
        assert_eq!(b.send(b"Z1\rM00000000\rmFFFFFFFF\rC\rC\r", 0.0), b"\r\r\r\r\r");
        assert_eq!(b.send(b"xyz\rS\rt12\r", 0.0), [BELL; 3]);
        assert_eq!(b.dev.counters().bad_lines, 3);
        assert_eq!(b.dev.counters().bells, 5);
    }

    #[test]
    fn frames_while_closed_are_refused() {
        let mut b = Bench::new(VirtualRobotConfig::default());
        let enter = SpecialCommand::EnterMotorMode.bytes();
        assert_eq!(b.frame(1, &enter, 0.0), [BELL]);
        b.send(b"L\r", 0.0);
        assert_eq!(b.frame(1, &enter, 0.0), [BELL]);
        assert_eq!(b.dev.counters().closed_frames, 2);
        assert_eq!(b.dev.enabled(), [false; 3]);
    }

    #[test]
    fn motors_answer_and_release_the_plant() {
        let cfg = VirtualRobotConfig::default();
        let ranges = cfg.motors.ranges.ranges();
        let mut b = Bench::new(cfg);
        b.send(b"O\r", 0.0);
        for (k, id) in [1u16, 2, 3].into_iter().enumerate() {
            let out = b.frame(id, &SpecialCommand::EnterMotorMode.bytes(), 0.001 * k as f64);
            assert!(out.starts_with(b"z\r"));
            let r = replies(&out, &ranges);
            assert_eq!(r.len(), 1);
            assert_eq!(u16::from(r[0].motor_id), id);
            assert_eq!(b.out[1].due_us, 1000 * k as u64 + 100, "reply latency");
        }
        assert_eq!(b.dev.enabled(), [true; 3]);
        assert!(!b.rt.plant().is_released());
        // Held: the reply is the initial pose at rest.
        let q0 = b.rt.plant().joints();
        let cmd = MitCommand::torque(0.1).encode(&ranges).unwrap();
        let r = replies(&b.frame(2, &cmd, 0.5), &ranges);
        assert!(b.rt.plant().is_released());
        assert!((r[0].position - q0[ANKLE_A]).abs() <= 2.0 * ranges.position.lsb::<16>() + 4e-4);
        assert!((r[0].torque - 0.1).abs() <= ranges.torque.lsb::<12>());
        // 20 ms later the plant has moved by the wall clock, and the laws are in force.
        let r = replies(&b.frame(1, &cmd, 0.52), &ranges);
        assert!((b.rt.plant().t() - 0.02).abs() < 1e-9);
        let q = b.rt.plant().joints();
        assert!((r[0].position - q[HIP]).abs() <= 2.0 * ranges.position.lsb::<16>() + 4e-4);
        assert!((r[0].velocity - b.rt.plant().joint_velocities()[HIP]).abs() <= ranges.velocity.lsb::<12>());
        assert_eq!(b.rt.plant().laws()[HIP].c, b.dev.laws()[HIP].c);
        assert_eq!(b.dev.counters().commands, 2);
        assert_eq!(b.dev.counters().special, 3);
        assert_eq!(b.dev.counters().replies, 5);
    }

    #[test]
    fn bad_frames_are_counted_never_fatal() {
        let cfg = VirtualRobotConfig {
            adapter: super::super::config::AdapterConfig { tx_ack: false },
            ..Default::default()
        };
        let mut b = Bench::new(cfg);
        b.send(b"O\r", 0.0);
        assert!(b.frame(9, &[0; 8], 0.0).is_empty(), "no node at id 9");
        assert!(b.frame(1, &[0; 6], 0.0).is_empty(), "6-byte request");
        assert!(b.send(b"r0018\r", 0.0).is_empty(), "remote frame");
        assert!(
            b.send(b"T000000018FFFFFFFFFFFFFFFC\r", 0.0).is_empty(),
            "extended id"
        );
        let c = b.dev.counters();
        assert_eq!((c.unknown_id, c.bad_frames, c.replies), (2, 2, 0));
        // A command to a disabled motor is ignored but answered.
        assert_eq!(b.frame(1, &[0x80; 8], 0.0).len(), 18);
        assert_eq!(b.dev.counters().ignored_commands, 1);
        // Garbage of every kind, with the channel closed first so that reopening proves the
        // parser resynchronised.
        b.send(b"C\r", 0.0);
        assert!(!b.dev.is_open());
        let junk: Vec<u8> = (0..=255u8).cycle().take(3000).collect();
        b.send(&junk, 0.0);
        b.send(&[b'A'; 500], 0.0);
        b.send(b"\rO\r", 0.0);
        assert!(b.dev.is_open());
    }

    #[test]
    fn eight_byte_replies_and_timestamps() {
        let mut cfg = VirtualRobotConfig::default();
        cfg.motors.reply_status = true;
        cfg.motors.temperature = 41.0;
        let ranges = cfg.motors.ranges.ranges();
        let mut b = Bench::new(cfg);
        b.send(b"Z1\rO\r", 0.0);
        let out = b.frame(3, &SpecialCommand::EnterMotorMode.bytes(), 12.345);
        let mut p = SlcanParser::new();
        let mut seen = None;
        p.feed(&out, |e| {
            if let Ok(Event::Frame { frame, timestamp }) = e {
                seen = Some((
                    MitReply::decode(frame.data(), &ranges).unwrap(),
                    timestamp,
                    frame.id(),
                ));
            }
        });
        let (r, ts, id) = seen.unwrap();
        assert_eq!(
            (r.motor_id, r.temperature, r.error_code),
            (3, Some(41.0), Some(0))
        );
        assert_eq!(ts, Some(12_345));
        assert_eq!(id, Id::Standard(StandardId::new(0).unwrap()));
    }

    #[test]
    fn timeout_zeroes_the_command() {
        let mut cfg = VirtualRobotConfig::default();
        cfg.motors.timeout_ms = 50.0;
        let ranges = cfg.motors.ranges.ranges();
        let mut b = Bench::new(cfg);
        b.send(b"O\r", 0.0);
        for id in 1..=3 {
            b.frame(id, &SpecialCommand::EnterMotorMode.bytes(), 0.0);
        }
        b.frame(1, &MitCommand::torque(0.5).encode(&ranges).unwrap(), 0.0);
        b.dev.tick(0.03, &mut b.rt);
        assert!((b.rt.plant().laws()[HIP].c - 0.5).abs() <= ranges.torque.lsb::<12>());
        b.dev.tick(0.06, &mut b.rt);
        assert_eq!(b.rt.plant().laws()[HIP].c, 0.0);
        assert_eq!(b.dev.counters().timeouts, 3);
    }

    #[test]
    fn velocity_noise_has_the_configured_spread() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        let n = 20_000;
        let xs: Vec<f64> = (0..n).map(|_| gaussian(&mut rng)).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(
            mean.abs() < 0.03 && (var.sqrt() - 1.0).abs() < 0.03,
            "{mean} {var}"
        );
    }
}
