//! CAN transports and the MIT driver, end to end.
//!
//! - SLCAN over a real pty: an adapter emulator runs on the master side in a thread (answers
//!   `C`, `S`, `O` like a Lawicel adapter, echoes frames or plays MIT motors) and
//!   `SlcanBus::open` drives the slave side like a USB adapter.
//! - `MitActuators` over an in-memory bus that plays the motors, and over SLCAN over a pty.

use std::collections::{BTreeMap, VecDeque};
use std::fmt;
use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::AsFd;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

use ecc_hw::driver::mit::{Direction, MitActuators, MitConfig, MitError, MitMotorConfig};
use ecc_hw::motor::{self, Actuators, ErrorKind, Fresh, JointReading, Torque};
use ecc_hw::protocol::mit::{MitCommand, MitRanges, MitReply, MitRequest, SpecialCommand};
use ecc_hw::protocol::slcan::{self, Bitrate, CanFrame, Command, Event, SlcanCommandParser, BELL};
use ecc_hw::pty::Pty;
use ecc_hw::transport::{SlcanBus, TransportError};
use embedded_can::nb::Can;
use embedded_can::{ExtendedId, Frame, Id, StandardId};
use nix::poll::{poll, PollFd, PollFlags};

const MC: MitRanges = MitRanges::MINI_CHEETAH;
const HOST: u16 = 0;

fn std_frame(id: u16, data: &[u8]) -> CanFrame {
    CanFrame::new(StandardId::new(id).unwrap(), data).unwrap()
}

// ---------------------------------------------------------------------------------------------
// Simulated MIT motors, shared by the in-memory bus and the pty adapter.

#[derive(Debug, Clone, Copy)]
struct SimMotor {
    enabled: bool,
    position: f64,
    velocity: f64,
    /// Last commanded torque (what the motor reports back).
    torque: f64,
    /// `Some` for an 8-byte reply with this error code, `None` for Katz's 6-byte reply.
    error_code: Option<u8>,
}

impl SimMotor {
    fn new(position: f64, velocity: f64) -> Self {
        Self {
            enabled: false,
            position,
            velocity,
            torque: 0.0,
            error_code: Some(0),
        }
    }
}

/// Motors by CAN id; every frame to a motor is answered, as Katz's firmware does.
#[derive(Debug, Default)]
struct SimMotors {
    motors: BTreeMap<u8, SimMotor>,
    /// Requests seen, in order: (motor id, request).
    log: Vec<(u8, MitRequest)>,
}

impl SimMotors {
    fn three() -> Self {
        let mut m = Self::default();
        m.motors.insert(1, SimMotor::new(0.25, 1.5));
        m.motors.insert(2, SimMotor::new(-0.5, -2.0));
        let mut katz = SimMotor::new(1.0, 0.0);
        katz.error_code = None;
        m.motors.insert(3, katz);
        m
    }

    fn handle(&mut self, frame: &CanFrame) -> Option<CanFrame> {
        let Id::Standard(id) = frame.id() else { return None };
        let id = u8::try_from(id.as_raw()).ok()?;
        let motor = self.motors.get_mut(&id)?;
        let request = MitRequest::decode(frame.data(), &MC).ok()?;
        self.log.push((id, request));
        match request {
            MitRequest::Special(SpecialCommand::EnterMotorMode) => motor.enabled = true,
            MitRequest::Special(SpecialCommand::ExitMotorMode) => {
                motor.enabled = false;
                motor.torque = 0.0;
            }
            MitRequest::Special(SpecialCommand::SetZero) => motor.position = 0.0,
            MitRequest::Command(c) => motor.torque = if motor.enabled { c.t_ff } else { 0.0 },
        }
        let reply = MitReply {
            motor_id: id,
            position: motor.position,
            velocity: motor.velocity,
            torque: motor.torque,
            temperature: motor.error_code.map(|_| 30.0 + f64::from(id)),
            error_code: motor.error_code,
        };
        let mut out = [0; 8];
        let n = reply.encode(&MC, &mut out).ok()?;
        Some(std_frame(HOST, &out[..n]))
    }
}

// ---------------------------------------------------------------------------------------------
// An SLCAN adapter emulator on a pty master.

#[derive(Debug, Clone, Copy, PartialEq)]
enum Play {
    /// Send every transmitted frame back.
    Echo,
    /// Answer as three MIT motors.
    Motors,
}

struct Adapter {
    pty: Pty,
    stop: Arc<AtomicBool>,
    /// Commands received, in order (parse errors left out).
    commands: Arc<Mutex<Vec<Command>>>,
    motors: Arc<Mutex<SimMotors>>,
    thread: Option<JoinHandle<()>>,
}

impl Adapter {
    /// `refuse`: the command letter answered with BELL.
    fn spawn(play: Play, refuse: Option<u8>) -> Self {
        Self::spawn_late(play, refuse, Duration::ZERO)
    }

    /// As [`Self::spawn`], its first answers held back by `late` (a stalled pty or adapter).
    fn spawn_late(play: Play, refuse: Option<u8>, late: Duration) -> Self {
        let pty = Pty::open().unwrap();
        let master = pty.try_clone_master().unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let commands = Arc::new(Mutex::new(Vec::new()));
        let motors = Arc::new(Mutex::new(SimMotors::three()));
        let thread = {
            let (stop, commands, motors) = (stop.clone(), commands.clone(), motors.clone());
            thread::spawn(move || run_adapter(master, play, refuse, late, &stop, &commands, &motors))
        };
        Self {
            pty,
            stop,
            commands,
            motors,
            thread: Some(thread),
        }
    }

    fn path(&self) -> String {
        self.pty.path().to_str().unwrap().to_owned()
    }

    /// A second master handle, to inject raw bytes toward the host.
    fn injector(&self) -> File {
        self.pty.try_clone_master().unwrap()
    }

    fn commands(&self) -> Vec<Command> {
        self.commands.lock().unwrap().clone()
    }
}

impl Drop for Adapter {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn run_adapter(
    mut master: File,
    play: Play,
    refuse: Option<u8>,
    mut late: Duration,
    stop: &AtomicBool,
    commands: &Mutex<Vec<Command>>,
    motors: &Mutex<SimMotors>,
) {
    let mut parser = SlcanCommandParser::new();
    let mut open = false;
    let mut bitrate = None;
    let mut buf = [0u8; 512];
    while !stop.load(Ordering::Relaxed) {
        let ready = {
            let mut fds = [PollFd::new(master.as_fd(), PollFlags::POLLIN)];
            poll(&mut fds, 5u8).unwrap_or(0)
        };
        if ready == 0 {
            continue;
        }
        let n = match master.read(&mut buf) {
            Ok(n) => n,
            Err(_) => break,
        };
        let mut out = Vec::new();
        parser.feed(&buf[..n], |command| {
            let mut line = [0u8; 64];
            let mut event = |e: Event<'_>| {
                let n = e.encode(&mut line).unwrap();
                out.extend_from_slice(&line[..n]);
            };
            let Ok(command) = command else {
                event(Event::Bell);
                return;
            };
            commands.lock().unwrap().push(command);
            let mut text = [0u8; 32];
            let letter = command.encode(&mut text).map(|_| text[0]).unwrap_or(0);
            if Some(letter) == refuse {
                event(Event::Bell);
                return;
            }
            match command {
                // Lawicel: `C` on a closed channel, `S` or `O` on an open one, are errors.
                Command::Close if open => {
                    open = false;
                    event(Event::Ack);
                }
                Command::SetBitrate(rate) if !open => {
                    bitrate = Some(rate);
                    event(Event::Ack);
                }
                Command::Open if !open && bitrate.is_some() => {
                    open = true;
                    event(Event::Ack);
                }
                Command::Transmit(frame) if open => {
                    event(Event::TxAck {
                        extended: frame.is_extended(),
                    });
                    let answer = match play {
                        Play::Echo => Some(frame),
                        Play::Motors => motors.lock().unwrap().handle(&frame),
                    };
                    if let Some(answer) = answer {
                        event(Event::Frame {
                            frame: answer,
                            timestamp: None,
                        });
                    }
                }
                _ => event(Event::Bell),
            }
        });
        if !out.is_empty() && !late.is_zero() {
            thread::sleep(std::mem::take(&mut late));
        }
        if master.write_all(&out).is_err() {
            break;
        }
    }
}

/// Polls `receive` until a frame arrives or `timeout` passes.
fn receive_within<B: Can>(bus: &mut B, timeout: Duration) -> Option<B::Frame>
where
    B::Error: fmt::Debug,
{
    let deadline = Instant::now() + timeout;
    loop {
        match bus.receive() {
            Ok(frame) => return Some(frame),
            Err(nb::Error::WouldBlock) if Instant::now() < deadline => {
                thread::sleep(Duration::from_micros(200))
            }
            Err(nb::Error::WouldBlock) => return None,
            Err(nb::Error::Other(e)) => panic!("receive failed: {e:?}"),
        }
    }
}

fn open_bus(adapter: &Adapter) -> SlcanBus<serialport::TTYPort> {
    SlcanBus::open(&adapter.path(), 115_200, Bitrate::M1).unwrap()
}

// ---------------------------------------------------------------------------------------------
// SLCAN over a pty.

#[test]
fn slcan_open_sequence_and_close() {
    let adapter = Adapter::spawn(Play::Echo, None);
    let mut bus = open_bus(&adapter);
    assert_eq!(
        adapter.commands(),
        [Command::Close, Command::SetBitrate(Bitrate::M1), Command::Open],
        "the flushing CRs are empty lines, not commands"
    );
    bus.close().unwrap();
    assert_eq!(adapter.commands().last(), Some(&Command::Close));
    // The channel is closed now: a second close is refused, and said so.
    let err = bus.close().unwrap_err();
    assert_eq!(
        err.to_string(),
        format!("serial port {}: SLCAN adapter refused `C` (BELL)", adapter.path())
    );
    // Reopening on the same port runs the whole sequence again.
    bus.open_channel(Bitrate::K500, Duration::from_millis(500))
        .unwrap();
    assert_eq!(adapter.commands().last(), Some(&Command::Open));
}

#[test]
fn slcan_frames_round_trip_both_ways() {
    let adapter = Adapter::spawn(Play::Echo, None);
    let mut bus = open_bus(&adapter);
    let mut frames = Vec::new();
    for i in 0..40u16 {
        let data: Vec<u8> = (0..(i % 9) as u8).map(|b| b.wrapping_mul(37) ^ i as u8).collect();
        frames.push(match i % 4 {
            0 | 1 => std_frame(i * 51 % 0x800, &data),
            2 => CanFrame::new(ExtendedId::new(0x1ABC_0000 + u32::from(i)).unwrap(), &data).unwrap(),
            _ => CanFrame::new_remote(StandardId::new(i).unwrap(), data.len()).unwrap(),
        });
    }
    let mut echoed = Vec::new();
    for frame in &frames {
        // Interleave, so the adapter's answers arrive while we transmit.
        loop {
            match bus.transmit(frame) {
                Ok(_) => break,
                Err(nb::Error::WouldBlock) => thread::yield_now(),
                Err(nb::Error::Other(e)) => panic!("{e}"),
            }
        }
        while let Ok(f) = bus.receive() {
            echoed.push(f);
        }
    }
    while echoed.len() < frames.len() {
        match receive_within(&mut bus, Duration::from_secs(2)) {
            Some(f) => echoed.push(f),
            None => break,
        }
    }
    assert_eq!(echoed, frames);
    let sent: Vec<CanFrame> = adapter
        .commands()
        .into_iter()
        .filter_map(|c| match c {
            Command::Transmit(f) => Some(f),
            _ => None,
        })
        .collect();
    assert_eq!(sent, frames);
    let s = bus.stats();
    assert_eq!(
        (s.frames_tx, s.frames_rx, s.parse_errors, s.adapter_errors),
        (40, 40, 0, 0)
    );
    assert!(s.acks >= 40, "one `z`/`Z` per frame: {s:?}");
}

#[test]
fn slcan_partial_lines_across_reads() {
    let adapter = Adapter::spawn(Play::Echo, None);
    let mut bus = open_bus(&adapter);
    let mut inject = adapter.injector();
    inject.write_all(b"t12").unwrap();
    assert_eq!(receive_within(&mut bus, Duration::from_millis(30)), None);
    inject.write_all(b"3211").unwrap();
    assert_eq!(receive_within(&mut bus, Duration::from_millis(30)), None);
    inject.write_all(b"22\rT0000").unwrap();
    assert_eq!(
        receive_within(&mut bus, Duration::from_secs(1)),
        Some(std_frame(0x123, &[0x11, 0x22]))
    );
    // One byte per write.
    for &b in b"00422AABB\r" {
        inject.write_all(&[b]).unwrap();
        thread::sleep(Duration::from_millis(1));
    }
    let f = receive_within(&mut bus, Duration::from_secs(1)).unwrap();
    assert_eq!(
        f,
        CanFrame::new(ExtendedId::new(0x42).unwrap(), &[0xAA, 0xBB]).unwrap()
    );
    assert_eq!(bus.stats().parse_errors, 0);
}

#[test]
fn slcan_garbage_and_overlong_lines_are_counted_not_fatal() {
    let adapter = Adapter::spawn(Play::Echo, None);
    let mut bus = open_bus(&adapter);
    let mut inject = adapter.injector();
    // More than a pty holds, from another thread so this one can keep reading.
    let writer = thread::spawn(move || {
        let mut junk = Vec::new();
        for i in 0..20_000u32 {
            // No CR for long stretches (overlong lines), binary bytes, stray BELLs.
            let b = (i.wrapping_mul(2_654_435_761) >> 24) as u8;
            junk.push(if b == b'\r' || i % 5000 == 4999 { BELL } else { b });
        }
        junk.extend_from_slice(b"\rx?\r\x00\xff\rt7FF0\r");
        inject.write_all(&junk).unwrap();
    });
    let mut max_buffered = 0;
    let deadline = Instant::now() + Duration::from_secs(5);
    let frame = loop {
        max_buffered = max_buffered.max(bus.buffered());
        match bus.receive() {
            Ok(f) => break Some(f),
            Err(nb::Error::WouldBlock) if Instant::now() < deadline => {
                thread::sleep(Duration::from_micros(100))
            }
            Err(nb::Error::WouldBlock) => break None,
            Err(nb::Error::Other(e)) => panic!("{e}"),
        }
    };
    writer.join().unwrap();
    // Random bytes can form a valid frame line by chance; the last one is ours.
    let mut last = frame;
    while let Some(f) = receive_within(&mut bus, Duration::from_millis(50)) {
        last = Some(f);
    }
    assert_eq!(last, Some(std_frame(0x7FF, &[])));
    let s = bus.stats();
    assert!(s.parse_errors >= 3, "{s:?}");
    assert!(s.adapter_errors >= 3, "{s:?}");
    assert!(max_buffered <= 256 + slcan::MAX_FRAME_LINE, "{max_buffered}");
    // Still a working bus.
    let f = std_frame(0x321, &[9]);
    assert!(bus.transmit(&f).is_ok());
    assert_eq!(receive_within(&mut bus, Duration::from_secs(1)), Some(f));
}

#[test]
fn slcan_missing_port_names_the_path() {
    let err = SlcanBus::open("/dev/ttyACM9", 115_200, Bitrate::M1).unwrap_err();
    assert_eq!(
        err.to_string(),
        "serial port /dev/ttyACM9: No such file or directory"
    );
    assert_eq!(err.kind(), ErrorKind::Disconnected);
    assert_eq!(motor::Error::kind(&err), ErrorKind::Disconnected);
    assert!(
        std::error::Error::source(&err).is_some(),
        "the serialport error is wrapped"
    );
}

/// The flushing CRs' answers (this adapter, as many, BELLs an empty line) held up past the
/// quiet window: they then land as the answers to `C` and `S`. The set-up drains and asks once
/// more instead of taking the stale BELL for a refusal (seen in CI: "refused `S8`").
#[test]
fn slcan_late_flush_answers_are_not_a_refusal() {
    let adapter = Adapter::spawn_late(Play::Echo, None, Duration::from_millis(120));
    let mut bus = open_bus(&adapter);
    let c = adapter.commands();
    assert_eq!(c.last(), Some(&Command::Open), "{c:?}");
    assert!(c.contains(&Command::SetBitrate(Bitrate::M1)), "{c:?}");
    // And the channel is open: a frame goes round.
    let frame = std_frame(0x123, &[1, 2, 3]);
    bus.transmit(&frame).unwrap();
    assert_eq!(receive_within(&mut bus, Duration::from_secs(2)), Some(frame));
}

#[test]
fn slcan_bell_ack_is_an_error() {
    for (letter, text) in [(b'S', "S8"), (b'O', "O")] {
        let adapter = Adapter::spawn(Play::Echo, Some(letter));
        let err = SlcanBus::open(&adapter.path(), 115_200, Bitrate::M1).unwrap_err();
        assert_eq!(
            err.to_string(),
            format!(
                "serial port {}: SLCAN adapter refused `{text}` (BELL)",
                adapter.path()
            )
        );
        assert_eq!(err.kind(), ErrorKind::Other);
    }
}

#[test]
fn slcan_silent_adapter_times_out() {
    // A pty nobody answers on.
    let pty = Pty::open().unwrap();
    let path = pty.path().to_str().unwrap().to_owned();
    let start = Instant::now();
    let err =
        SlcanBus::open_with_timeout(&path, 115_200, Bitrate::M1, Duration::from_millis(50)).unwrap_err();
    assert!(start.elapsed() < Duration::from_secs(1));
    assert_eq!(err.kind(), ErrorKind::Timeout);
    assert_eq!(
        err.to_string(),
        format!("serial port {path}: SLCAN adapter did not answer `C` within 50 ms")
    );
}

// ---------------------------------------------------------------------------------------------
// An in-memory bus that plays the motors.

#[derive(Debug, Clone, Copy, PartialEq)]
struct TestError(ErrorKind);

impl fmt::Display for TestError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "test bus: {}", self.0)
    }
}

impl embedded_can::Error for TestError {
    fn kind(&self) -> embedded_can::ErrorKind {
        embedded_can::ErrorKind::Other
    }
}

impl motor::Error for TestError {
    fn kind(&self) -> ErrorKind {
        self.0
    }
}

#[derive(Debug, Default)]
struct TestBus {
    /// Frames waiting to be received.
    rx: VecDeque<CanFrame>,
    /// Frames transmitted, in order.
    sent: Vec<CanFrame>,
    motors: SimMotors,
    /// Transmits to these CAN ids fail with this kind.
    fail: Option<(u16, ErrorKind)>,
    /// Frames that arrive only after `rx` has been found empty this many times (replies
    /// still on their way).
    trailing: VecDeque<CanFrame>,
    trailing_after: u32,
}

impl TestBus {
    fn three() -> Self {
        Self {
            motors: SimMotors::three(),
            ..Self::default()
        }
    }

    /// The commands sent to motor `id`.
    fn requests(&self, id: u8) -> Vec<MitRequest> {
        self.motors
            .log
            .iter()
            .filter(|(m, _)| *m == id)
            .map(|&(_, r)| r)
            .collect()
    }
}

impl Can for TestBus {
    type Frame = CanFrame;
    type Error = TestError;

    fn transmit(&mut self, frame: &CanFrame) -> nb::Result<Option<CanFrame>, TestError> {
        if let (Some((id, kind)), Id::Standard(sid)) = (self.fail, frame.id()) {
            if sid.as_raw() == id {
                return Err(nb::Error::Other(TestError(kind)));
            }
        }
        self.sent.push(*frame);
        if let Some(reply) = self.motors.handle(frame) {
            self.rx.push_back(reply);
        }
        Ok(None)
    }

    fn receive(&mut self) -> nb::Result<CanFrame, TestError> {
        if let Some(f) = self.rx.pop_front() {
            return Ok(f);
        }
        if !self.trailing.is_empty() {
            if self.trailing_after == 0 {
                return Ok(self.trailing.pop_front().unwrap());
            }
            self.trailing_after -= 1;
        }
        Err(nb::Error::WouldBlock)
    }
}

fn joints() -> MitConfig {
    let mut hip = MitMotorConfig::new("hip", 1, MC);
    hip.offset_rad = 0.1;
    let mut ankle_a = MitMotorConfig::new("ankle_a", 2, MC);
    ankle_a.direction = Direction::Negative;
    ankle_a.offset_rad = -0.2;
    let ankle_b = MitMotorConfig::new("ankle_b", 3, MC);
    let mut config = MitConfig::new(vec![hip, ankle_a, ankle_b]);
    config.reply_timeout = Duration::from_millis(30);
    config
}

fn driver(bus: TestBus) -> MitActuators<TestBus> {
    MitActuators::new(bus, joints()).unwrap()
}

fn torques(values: &[f64]) -> Vec<Torque> {
    values.iter().map(|&t| Torque::new(t).unwrap()).collect()
}

/// One LSB of a 12-bit field plus f32 rounding.
fn lsb12(range: f64) -> f64 {
    range / 4095.0 + 1e-5
}

#[test]
fn mit_enable_zero_disable_send_the_mode_frames() {
    let mut a = driver(TestBus::three());
    assert_eq!(a.len(), 3);
    a.enable().unwrap();
    for id in 1..=3 {
        assert_eq!(
            a.bus().requests(id),
            [MitRequest::Special(SpecialCommand::EnterMotorMode)]
        );
        assert!(a.bus().motors.motors[&id].enabled);
    }
    a.set_zero().unwrap();
    assert!(a.bus().motors.motors.values().all(|m| m.position == 0.0));
    a.command_torque(&torques(&[1.0, 1.0, 1.0])).unwrap();
    a.disable().unwrap();
    for id in 1..=3 {
        let r = a.bus().requests(id);
        let n = r.len();
        assert!(
            matches!(r[n - 2], MitRequest::Command(c) if c.t_ff.abs() < lsb12(36.0) && c.kp == 0.0),
            "zero torque before exit: {r:?}"
        );
        assert_eq!(r[n - 1], MitRequest::Special(SpecialCommand::ExitMotorMode));
        assert!(!a.bus().motors.motors[&id].enabled);
    }
    // The replies to the mode frames are delivered by the next read, already zeroed.
    let mut out = [JointReading::default(); 3];
    let fresh = a.read(&mut out).unwrap();
    assert!(fresh.all(3));
    assert!(
        (out[0].position - 0.1).abs() < 1e-3,
        "hip reads its offset after zeroing"
    );
    assert!((out[1].position + 0.2).abs() < 1e-3);
}

#[test]
fn mit_torque_encoding_direction_and_clamping() {
    let mut a = driver(TestBus::three());
    a.enable().unwrap();
    a.command_torque(&torques(&[2.5, 2.5, -100.0])).unwrap();
    let frames = &a.bus().sent[a.bus().sent.len() - 3..];
    let decoded: Vec<MitCommand> = frames
        .iter()
        .map(|f| MitCommand::decode(f.data().try_into().unwrap(), &MC))
        .collect();
    assert_eq!(
        frames.iter().map(|f| f.id()).collect::<Vec<_>>(),
        [1u16, 2, 3].map(|id| Id::Standard(StandardId::new(id).unwrap()))
    );
    for c in &decoded {
        assert_eq!((c.kp, c.kd), (0.0, 0.0), "pure torque");
    }
    assert!((decoded[0].t_ff - 2.5).abs() < lsb12(36.0));
    assert!(
        (decoded[1].t_ff + 2.5).abs() < lsb12(36.0),
        "ankle_a is mounted reversed"
    );
    assert_eq!(decoded[2].t_ff, -18.0, "clamped to the range");
    assert_eq!(a.stats().torque_clamps, 1);
    // The exact bytes of the zero-torque command.
    a.command_torque(&torques(&[0.0, 0.0, 0.0])).unwrap();
    let last = a.bus().sent.last().unwrap();
    assert_eq!(last.data(), MitCommand::torque(0.0).encode(&MC).unwrap());
    // Wrong length: an error, nothing sent.
    let before = a.bus().sent.len();
    let err = a.command_torque(&torques(&[1.0])).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::InvalidCommand);
    assert_eq!(a.bus().sent.len(), before);
}

#[test]
fn mit_nan_cannot_reach_the_wire() {
    assert!(Torque::new(f64::NAN).is_err());
    assert!(Torque::new(f64::INFINITY).is_err());
    let mut a = driver(TestBus::three());
    a.enable().unwrap();
    let safe = [
        Torque::saturating(f64::NAN, 5.0),
        Torque::saturating(f64::INFINITY, 5.0),
        Torque::ZERO,
    ];
    a.command_torque(&safe).unwrap();
    let frames = &a.bus().sent[a.bus().sent.len() - 3..];
    let t: Vec<f64> = frames
        .iter()
        .map(|f| MitCommand::decode(f.data().try_into().unwrap(), &MC).t_ff)
        .collect();
    // ankle_a (index 1) is reversed: the saturated +5 N·m goes out as -5 on its wire.
    assert!(t[0].abs() < lsb12(36.0), "{t:?}");
    assert!((t[1] + 5.0).abs() < lsb12(36.0), "{t:?}");
    assert!(t[2].abs() < lsb12(36.0), "{t:?}");
}

#[test]
fn mit_replies_map_through_direction_and_offset() {
    let mut a = driver(TestBus::three());
    a.enable().unwrap();
    let mut out = [JointReading::default(); 3];
    a.read(&mut out).unwrap();
    a.command_torque(&torques(&[3.0, 4.0, -1.0])).unwrap();
    let fresh = a.read(&mut out).unwrap();
    assert_eq!(fresh, Fresh(0b111));
    let p_lsb = 25.0 / 65535.0 + 1e-5;
    // hip: positive, offset 0.1; motor at 0.25 rad, 1.5 rad/s, 8-byte replies (temp 31 °C).
    assert!((out[0].position - 0.35).abs() < p_lsb, "{:?}", out[0]);
    assert!((out[0].velocity - 1.5).abs() < lsb12(130.0));
    assert!((out[0].torque - 3.0).abs() < lsb12(36.0));
    assert_eq!((out[0].temperature, out[0].fault), (Some(31.0), None));
    // ankle_a: reversed, offset -0.2; motor at -0.5 rad, -2 rad/s, torque -4 (the motor's sense).
    assert!((out[1].position - 0.3).abs() < p_lsb, "{:?}", out[1]);
    assert!((out[1].velocity - 2.0).abs() < lsb12(130.0));
    assert!((out[1].torque - 4.0).abs() < lsb12(36.0));
    // ankle_b: Katz 6-byte replies, no temperature.
    assert!((out[2].position - 1.0).abs() < p_lsb);
    assert_eq!((out[2].temperature, out[2].fault), (None, None));
    // Nothing new: nothing fresh, and `out` keeps the last values.
    let before = out;
    assert_eq!(a.read(&mut out).unwrap(), Fresh(0));
    assert_eq!(out, before);
    // A fault code is reported with the reading, not as an error.
    a.bus_mut().motors.motors.get_mut(&1).unwrap().error_code = Some(1);
    a.command_torque(&torques(&[0.0; 3])).unwrap();
    assert_eq!(a.read(&mut out).unwrap(), Fresh(0b111));
    assert_eq!(out[0].fault, Some(1));
    assert_eq!(a.stats().faults, 1);
}

/// The safe stop's wait ends on each motor's first answer; the replies still on their way (a
/// damaged one here, arriving after two empty polls) are read too, so that none is left
/// uncounted when the program ends.
#[test]
fn mit_disable_reads_the_replies_still_on_their_way() {
    let mut a = driver(TestBus::three());
    a.enable().unwrap();
    a.bus_mut()
        .trailing
        .extend([std_frame(HOST, &[1, 2, 3]), std_frame(HOST, &[])]);
    a.bus_mut().trailing_after = 2;
    a.disable().unwrap();
    assert_eq!(a.stats().malformed, 2, "{:?}", a.stats());
    assert!(a.bus().trailing.is_empty());
}

#[test]
fn mit_unknown_ids_and_malformed_frames_are_counted() {
    let mut a = driver(TestBus::three());
    let mut reply = [0u8; 8];
    let n = MitReply {
        motor_id: 2,
        position: 0.0,
        velocity: 0.0,
        torque: 0.0,
        temperature: None,
        error_code: None,
    }
    .encode(&MC, &mut reply)
    .unwrap();
    a.bus_mut().rx.extend([
        std_frame(HOST, &[99, 0, 0, 0, 0, 0]), // unknown motor
        std_frame(HOST, &[1, 2, 3]),           // wrong length
        std_frame(HOST, &[]),                  // empty
        std_frame(0x55, &[1, 0, 0, 0, 0, 0]),  // another node
        CanFrame::new_remote(StandardId::new(HOST).unwrap(), 6).unwrap(), // remote
        CanFrame::new(ExtendedId::new(0).unwrap(), &reply[..n]).unwrap(), // extended id
        std_frame(HOST, &reply[..n]),          // a real one
    ]);
    let mut out = [JointReading::default(); 3];
    assert_eq!(a.read(&mut out).unwrap(), Fresh(0b010));
    let s = a.stats();
    assert_eq!(
        (s.unknown_ids, s.malformed, s.other_frames, s.replies),
        (1, 2, 3, 1),
        "{s:?}"
    );
}

#[test]
fn mit_config_errors_name_the_motor() {
    let mut config = joints();
    config.motors[2].can_id = 1;
    let err = MitActuators::new(TestBus::three(), config).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::Config);
    assert_eq!(
        err.to_string(),
        "MIT motor `ankle_b`: CAN id 1 is already used by `hip`"
    );
    let mut config = joints();
    config.motors[1].can_id = 0;
    let err = MitActuators::new(TestBus::three(), config).unwrap_err();
    assert!(err.to_string().contains("`ankle_a`"), "{err}");
    let mut config = joints();
    config.motors[0].offset_rad = f64::INFINITY;
    let err = MitActuators::new(TestBus::three(), config).unwrap_err();
    assert!(
        matches!(err, MitError::Config(_)) && err.to_string().contains("`hip`"),
        "{err}"
    );
    let err = MitActuators::new(TestBus::three(), MitConfig::new(vec![])).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::Config);
}

#[test]
fn mit_enable_timeout_names_the_silent_motor() {
    let mut bus = TestBus::three();
    bus.motors.motors.remove(&2);
    let mut a = driver(bus);
    let start = Instant::now();
    let err = a.enable().unwrap_err();
    assert!(start.elapsed() < Duration::from_secs(1));
    assert_eq!(err.kind(), ErrorKind::Timeout);
    assert_eq!(
        err.to_string(),
        "MIT enter motor mode: no reply from `ankle_a` within 30 ms"
    );
}

#[test]
fn mit_enable_reports_a_motor_fault() {
    let mut bus = TestBus::three();
    bus.motors.motors.get_mut(&1).unwrap().error_code = Some(2);
    let mut a = driver(bus);
    let err = a.enable().unwrap_err();
    assert_eq!(err.kind(), ErrorKind::MotorFault);
    assert_eq!(
        err.to_string(),
        "MIT motor `hip` reports driver over-current (code 2)"
    );
}

#[test]
fn mit_disable_tries_every_motor_and_returns_the_first_error() {
    let mut a = driver(TestBus::three());
    a.enable().unwrap();
    a.bus_mut().fail = Some((1, ErrorKind::Disconnected));
    let err = a.disable().unwrap_err();
    assert_eq!(err.kind(), ErrorKind::Disconnected, "the bus's kind is kept");
    assert_eq!(err.to_string(), "MIT motor `hip`: test bus: disconnected");
    for id in [2, 3] {
        let r = a.bus().requests(id);
        assert_eq!(
            r.last(),
            Some(&MitRequest::Special(SpecialCommand::ExitMotorMode))
        );
        assert!(!a.bus().motors.motors[&id].enabled);
    }
    // command_torque too sends to the others before reporting.
    let before = a.bus().sent.len();
    assert!(a.command_torque(&torques(&[0.5; 3])).is_err());
    assert_eq!(a.bus().sent.len(), before + 2);
}

// ---------------------------------------------------------------------------------------------
// MIT over SLCAN over a pty.

#[test]
fn mit_over_slcan_over_pty_end_to_end() {
    let adapter = Adapter::spawn(Play::Motors, None);
    let bus = open_bus(&adapter);
    let mut config = joints();
    config.reply_timeout = Duration::from_millis(500);
    let mut a = MitActuators::new(bus, config).unwrap();
    a.enable().unwrap();
    a.set_zero().unwrap();
    let mut out = [JointReading::default(); 3];
    let mut fresh = a.read(&mut out).unwrap();
    for tick in 0..20 {
        let tau = torques(&[0.5 + 0.01 * f64::from(tick), -1.0, 2.0]);
        a.command_torque(&tau).unwrap();
        // Gather the three replies of this tick.
        let deadline = Instant::now() + Duration::from_secs(1);
        fresh = Fresh(0);
        while !fresh.all(3) && Instant::now() < deadline {
            let f = a.read(&mut out).unwrap();
            fresh.0 |= f.0;
            thread::sleep(Duration::from_micros(200));
        }
        assert!(fresh.all(3), "tick {tick}: {fresh:?}");
    }
    assert!(fresh.all(3));
    // The motors report the commanded torque; joint sense restored by the driver.
    assert!((out[0].torque - 0.69).abs() < lsb12(36.0), "{:?}", out[0]);
    assert!((out[1].torque + 1.0).abs() < lsb12(36.0), "{:?}", out[1]);
    assert!((out[2].torque - 2.0).abs() < lsb12(36.0), "{:?}", out[2]);
    // Zeroed: each joint reads its offset.
    assert!((out[0].position - 0.1).abs() < 1e-3 && (out[1].position + 0.2).abs() < 1e-3);
    a.disable().unwrap();
    // `disable` waits for one reply per motor; collect the rest.
    let deadline = Instant::now() + Duration::from_secs(1);
    while a.stats().replies < 3 * 24 && Instant::now() < deadline {
        a.read(&mut out).unwrap();
        thread::sleep(Duration::from_micros(200));
    }
    let motors = adapter.motors.lock().unwrap();
    assert!(motors.motors.values().all(|m| !m.enabled && m.torque == 0.0));
    drop(motors);
    let stats = a.stats();
    assert_eq!(stats.frames_tx, 3 * (1 + 1 + 20 + 2));
    assert_eq!((stats.unknown_ids, stats.malformed), (0, 0));
    let bus = a.into_bus();
    let s = bus.stats();
    assert_eq!((s.parse_errors, s.adapter_errors), (0, 0), "{s:?}");
    assert_eq!(s.frames_tx, 3 * 24);
    assert_eq!(s.frames_rx, 3 * 24, "every frame answered: {s:?}");
}

/// `TransportError` is the bus error the driver wraps: kinds pass through.
#[test]
fn transport_error_kinds_reach_the_driver() {
    fn assert_motor_error<E: motor::Error>() {}
    assert_motor_error::<TransportError>();
    assert_motor_error::<MitError<TransportError>>();
}
