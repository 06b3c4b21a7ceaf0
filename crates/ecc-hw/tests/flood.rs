//! A host that floods the virtual robot's pty with valid traffic and never reads the answers,
//! on both buses: the robot's queue of answers stays within its bound (by the counters it
//! exposes), what could not wait is dropped and counted, and the real drivers still find and
//! enable the motors afterwards.
//!
//! Its own test binary, so the flood never shares the CPU with the timing-sensitive pty tests
//! (cargo runs test binaries one after another).

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::os::fd::AsFd;
use std::os::unix::fs::OpenOptionsExt;
use std::path::Path;
use std::time::{Duration, Instant};

use ecc_hw::driver::dynamixel::{DxlServoConfig, DynamixelActuators, DynamixelConfig, XSeriesUnits};
use ecc_hw::driver::mit::{MitActuators, MitConfig, MitMotorConfig};
use ecc_hw::motor::Actuators;
use ecc_hw::protocol::dynamixel::Instruction;
use ecc_hw::protocol::mit::MitRanges;
use ecc_hw::protocol::slcan::Bitrate;
use ecc_hw::robot::JOINT_NAMES;
use ecc_hw::transport::SlcanBus;
use ecc_hw::virtual_robot::config::MotorsConfig;
use ecc_hw::virtual_robot::{Truth, VirtualBus, VirtualRobot, VirtualRobotConfig, VirtualRobotHandle};
use nix::poll::{poll, PollFd, PollFlags, PollTimeout};

/// How long a test may wait for the robot before it is declared hung (a guard, not a claim).
const HANG: Duration = Duration::from_secs(30);

fn open(path: &Path) -> File {
    OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK)
        .open(path)
        .expect("the pty slave opens")
}

/// Writes all of `bytes` as fast as the pty takes them (the port is non-blocking).
fn write_all(port: &mut File, mut bytes: &[u8]) {
    let end = Instant::now() + HANG;
    while !bytes.is_empty() {
        match port.write(bytes) {
            Ok(n) => bytes = &bytes[n..],
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                assert!(Instant::now() < end, "the robot stopped reading");
                let mut fds = [PollFd::new(port.as_fd(), PollFlags::POLLOUT)];
                let _ = poll(&mut fds, PollTimeout::from(10u16));
            }
            Err(e) => panic!("write to the pty: {e}"),
        }
    }
}

/// The truth once `done` holds for it.
fn wait_truth(robot: &VirtualRobotHandle, done: impl Fn(&Truth) -> bool) -> Truth {
    let end = Instant::now() + HANG;
    loop {
        let t = robot.truth();
        if done(&t) {
            return t;
        }
        assert!(Instant::now() < end, "gave up waiting: {t}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// What must hold after a flood of `n` requests against a queue of `cap`.
fn check_bounded(t: &Truth, n: u64, cap: usize) {
    assert_eq!(t.io.queue_capacity, cap as u64);
    assert_eq!(t.io.queue_peak, cap as u64, "the flood fills the queue: {t}");
    assert!(
        t.device.replies >= n,
        "every request was answered into the queue: {t}"
    );
    assert!(t.io.queue_dropped > 0, "what could not wait is counted: {t}");
    assert_eq!(t.io.errors, 0, "{t}");
}

#[test]
fn slcan_flood_stays_within_the_queue_and_the_motors_still_answer() {
    // A reply latency of 0.2 s keeps every reply queued long enough that the flood must meet
    // the bound, however fast or slow this machine is.
    let cap = 64;
    let cfg = VirtualRobotConfig {
        output_queue: cap,
        motors: MotorsConfig {
            reply_latency_us: 200_000,
            ..Default::default()
        },
        ..Default::default()
    };
    let robot = VirtualRobot::spawn(cfg).unwrap();
    let mut port = open(robot.path());
    write_all(&mut port, b"\rO\r");
    // The issue's line: a valid MIT command to motor 1, 20 000 times (440 kB), never read.
    let n = 20_000u64;
    write_all(&mut port, &b"t00187FFF7FF0000007FF\r".repeat(n as usize));
    let t = wait_truth(&robot, |t| t.device.commands + t.device.ignored_commands >= n);
    check_bounded(&t, n, cap);
    assert!(robot.is_running());
    drop(port);

    // The real stack still works: the adapter opens, the motors are found and enabled.
    let path = robot.path().to_str().unwrap().to_string();
    let bus = SlcanBus::open(&path, 115_200, Bitrate::M1).unwrap();
    let motors = JOINT_NAMES
        .iter()
        .enumerate()
        .map(|(i, name)| MitMotorConfig::new(*name, i as u8 + 1, MitRanges::MINI_CHEETAH))
        .collect();
    let mut config = MitConfig::new(motors);
    config.reply_timeout = Duration::from_secs(2);
    let mut act = MitActuators::new(bus, config).unwrap();
    act.enable().unwrap();
    assert_eq!(robot.truth().enabled, [true; 3]);
    act.disable().unwrap();
    let last = robot.stop();
    assert!(last.io.queue_peak <= cap as u64, "{last}");
}

#[test]
fn dynamixel_flood_stays_within_the_queue_and_the_servos_still_answer() {
    // At 9600 baud every answer is due some 25 ms after its PING (wire times and the factory
    // return delay), so the flood must meet a bound of 16, however fast this machine is.
    let cap = 16;
    let mut cfg = VirtualRobotConfig {
        bus: VirtualBus::Dynamixel,
        output_queue: cap,
        ..Default::default()
    };
    cfg.dynamixel.baud = 9_600;
    let robot = VirtualRobot::spawn(cfg).unwrap();
    let mut port = open(robot.path());
    let mut ping = [0u8; 16];
    let len = Instruction::Ping.encode(1, &mut ping).unwrap();
    let n = 20_000u64;
    write_all(&mut port, &ping[..len].repeat(n as usize));
    let t = wait_truth(&robot, |t| t.device.lines >= n);
    check_bounded(&t, n, cap);
    assert!(robot.is_running());
    drop(port);

    // The real driver still finds and enables every servo.
    let path = robot.path().to_str().unwrap().to_string();
    let servos = JOINT_NAMES
        .iter()
        .enumerate()
        .map(|(i, name)| DxlServoConfig::new(*name, i as u8 + 1, XSeriesUnits::XM430_W350))
        .collect();
    let mut config = DynamixelConfig::new(servos);
    config.baud = 9_600;
    config.reply_timeout = Duration::from_secs(2);
    let mut act = DynamixelActuators::open(&path, 9_600, config).unwrap();
    act.enable().unwrap();
    assert_eq!(robot.truth().enabled, [true; 3]);
    act.disable().unwrap();
    let last = robot.stop();
    assert!(last.io.queue_peak <= cap as u64, "{last}");
}
