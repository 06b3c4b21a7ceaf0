//! The virtual robot: its plant against ecc-sim, its feet, model mismatch, and the whole device
//! through a real pty with raw SLCAN lines.

use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::os::fd::AsFd;
use std::os::unix::fs::OpenOptionsExt;
use std::path::Path;
use std::time::{Duration, Instant};

use ecc_core::control::{ControlOutput, Controller, Passive, Status};
use ecc_core::model::compass::CompassModel;
use ecc_core::nalgebra::Vector2;
use ecc_core::params::CompassParams;
use ecc_core::state::CompassState;
use ecc_hw::protocol::mit::{MitCommand, MitRanges, MitReply, SpecialCommand};
use ecc_hw::protocol::slcan::{encode, CanFrame, Event, SlcanParser, BELL};
use ecc_hw::robot::{self, Leg, ANKLE_A, ANKLE_B, HIP, JOINTS};
use ecc_hw::virtual_robot::config::{fold_feet, FeetConfig, InitialConfig};
use ecc_hw::virtual_robot::{Plant, Truth, VirtualRobot, VirtualRobotConfig};
use ecc_sim::scenario::Scenario;
use ecc_sim::{Advance, Hybrid, SimConfig};
use embedded_can::{Frame, Id, StandardId};
use nix::poll::{poll, PollFd, PollFlags, PollTimeout};

// ---------------------------------------------------------------------------------------------
// The plant against the simulator.

/// The fig3 scenario (passive walking, phi = 0.01) as a virtual-robot configuration.
fn fig3_config() -> (VirtualRobotConfig, Scenario) {
    let sc = Scenario::named("fig3").expect("fig3 is built in");
    let x0 = sc.x0;
    let cfg = VirtualRobotConfig {
        slope: sc.model.params().phi,
        h: sc.sim.h,
        initial: InitialConfig {
            theta: [x0.theta[0], x0.theta[1]],
            dtheta: [x0.dtheta[0], x0.dtheta[1]],
            stance: Leg::A,
        },
        ..Default::default()
    };
    (cfg, sc)
}

/// Runs the plant with zero motor torque for `duration` and returns it.
fn passive_plant(cfg: &VirtualRobotConfig, duration: f64) -> Plant {
    let mut plant = Plant::new(&cfg.plant_config()).unwrap();
    plant.set_torques([0.0; JOINTS]);
    plant.release();
    plant.advance_to(duration);
    plant
}

#[test]
fn passive_plant_walks_like_the_simulator() {
    let (cfg, sc) = fig3_config();
    let duration = 10.0;
    let plant = passive_plant(&cfg, duration);
    let sim_cfg = SimConfig {
        duration,
        record_every: 0,
        ..sc.sim
    };
    let reference = ecc_sim::simulate(&sc.model, &sim_cfg, Passive, &sc.x0).unwrap();
    assert!(reference.outcome.is_walking(), "{}", reference.outcome);
    assert!(plant.outcome().is_none());
    assert_eq!(plant.steps() as usize, reference.steps.len());
    assert!(plant.steps() >= 10, "{} steps", plant.steps());
    assert_eq!(plant.t(), reference.t_final);
    let x = plant.state();
    let d = (x.theta - reference.x_final.theta)
        .norm()
        .max((x.dtheta - reference.x_final.dtheta).norm());
    // The same integrator on the same grid with the same (zero) inputs.
    eprintln!(
        "fig3, {duration} s: {} steps, final state differs by {d:e}",
        plant.steps()
    );
    assert!(d < 1e-12, "final state differs by {d:e}");
    // Leg bookkeeping: the stance leg alternates, A at even step counts.
    let expected = if plant.steps().is_multiple_of(2) {
        Leg::A
    } else {
        Leg::B
    };
    assert_eq!(plant.stance(), expected);
    // With no torque the swing foot stays parallel to the ground and lands flat, and the ZMP
    // sits on the ankle.
    let s = plant.stats();
    assert_eq!(s.landings, plant.steps());
    assert_eq!((s.bad_landings, s.max_landing_error), (0, 0.0));
    assert_eq!((s.zmp_violations, s.zmp_range), (0, [0.0, 0.0]));
    // The step lengths add up to the distance the stance foot travelled.
    let walked: f64 = reference.steps.iter().map(|st| st.length).sum::<f64>() * sc.model.params().phi.cos();
    let hip_now = sc.model.kinematics(&x.theta).hip[0];
    let hip_start = sc.model.kinematics(&sc.x0.theta).hip[0];
    assert!((plant.distance() - (walked + hip_now - hip_start)).abs() < 1e-9);
}

#[test]
fn feet_mass_is_the_simulator_with_folded_legs() {
    let (mut cfg, sc) = fig3_config();
    cfg.feet.mass = 0.05;
    let plant = passive_plant(&cfg, 3.0);
    let folded = CompassModel::new(fold_feet(*sc.model.params(), 0.05)).unwrap();
    assert_eq!(plant.model(), &folded);
    let sim_cfg = SimConfig {
        duration: 3.0,
        record_every: 0,
        ..sc.sim
    };
    let reference = ecc_sim::simulate(&folded, &sim_cfg, Passive, &sc.x0).unwrap();
    assert_eq!(plant.steps() as usize, reference.steps.len());
    assert!((plant.state().theta - reference.x_final.theta).norm() < 1e-12);
}

/// A constant `u`, for the reference runs.
#[derive(Debug, Clone, Copy)]
struct ConstantU(Vector2<f64>);

impl Controller for ConstantU {
    fn begin_step(&mut self, _: &CompassModel, _: f64, _: &CompassState) {}
    fn compute(&self, _: &CompassModel, _: f64, _: &CompassState) -> ControlOutput {
        ControlOutput {
            u: self.0,
            status: Status::OK,
        }
    }
}

#[test]
fn swing_foot_torque_spins_the_foot_and_reacts_on_the_leg() {
    let cfg = VirtualRobotConfig {
        h: 1e-3,
        feet: FeetConfig {
            inertia: 2e-3,
            ..Default::default()
        },
        ..Default::default()
    };
    let i_f = cfg.feet.inertia;
    let tau = 0.01;
    let mut plant = Plant::new(&cfg.plant_config()).unwrap();
    let mut torques = [0.0; JOINTS];
    torques[ANKLE_B] = tau; // leg A stands: B is the swing ankle
    plant.set_torques(torques);
    plant.release();
    let n = 50;
    plant.advance_to(n as f64 * 1e-3);
    let t = plant.t();
    assert!((t - 0.05).abs() < 1e-12);

    // The foot: I_f psi_ddot = -tau, from rest and flat.
    let (psi, dpsi) = plant.foot_angles();
    assert_eq!((psi[0], dpsi[0]), (0.0, 0.0), "the stance foot is flat and still");
    assert!((dpsi[1] - (-tau / i_f) * t).abs() < 1e-12, "{}", dpsi[1]);
    assert!((psi[1] - 0.5 * (-tau / i_f) * t * t).abs() < 1e-12, "{}", psi[1]);

    // The leg: the reaction +tau on the swing leg is S u = [0, tau], i.e. u = [tau, -tau],
    // which is what robot::compass_inputs gives.
    let (u, foot) = robot::compass_inputs(&torques, Leg::A);
    assert_eq!((u, foot), (Vector2::new(tau, -tau), -tau));
    let x0 = CompassState::new(cfg.initial.theta, cfg.initial.dtheta);
    let sim_cfg = SimConfig {
        h: 1e-3,
        ..SimConfig::default()
    };
    let mut reference = Hybrid::new(*plant.model(), sim_cfg, ConstantU(u), 0.0, x0).unwrap();
    for _ in 0..n {
        assert!(matches!(reference.advance(), Advance::Grid));
    }
    let x = plant.state();
    let r = reference.point().state();
    assert!((x.theta - r.theta).norm() < 1e-14 && (x.dtheta - r.dtheta).norm() < 1e-13);
    // And it is not nothing: the reaction has moved the swing leg against the foot.
    let passive = passive_plant(&cfg, t);
    assert!((x.dtheta[1] - passive.state().dtheta[1]).abs() > 1e-3);
    // The encoder of the swing ankle sees leg minus foot.
    let q = plant.joints();
    assert!((q[ANKLE_B] - (x.theta[1] - psi[1])).abs() < 1e-15);
}

#[test]
fn mismatch_changes_the_plant_as_documented() {
    let cfg = VirtualRobotConfig {
        mismatch: 0.1,
        ..Default::default()
    };
    let plant = Plant::new(&cfg.plant_config()).unwrap();
    let p = plant.model().params();
    let t1 = CompassParams::table1();
    let rel = |x: f64, x0: f64| x / x0 - 1.0;
    for (x, x0, want) in [
        (p.m_h, t1.m_h, 0.1),
        (p.m, t1.m, 0.1),
        (p.a, t1.a, -0.1),
        (p.b, t1.b, -0.1),
        (p.l, t1.l, -0.1),
        (p.g, t1.g, 0.0),
    ] {
        assert!((rel(x, x0) - want).abs() < 1e-12, "{x} vs {x0}");
    }
    // The seeded variant differs per parameter and stays within the fraction.
    let seeded = VirtualRobotConfig {
        mismatch: 0.1,
        mismatch_seed: Some(11),
        ..Default::default()
    };
    let q = seeded.plant_params();
    let factors = [rel(q.m_h, t1.m_h), rel(q.m, t1.m), rel(q.a, t1.a), rel(q.b, t1.b)];
    assert!(factors.iter().all(|f| f.abs() <= 0.1));
    assert!(factors.windows(2).any(|w| w[0] != w[1]));
    // A mismatched plant walks differently from the nominal one.
    let (mut cfg3, _) = fig3_config();
    let nominal = passive_plant(&cfg3, 1.0).state();
    cfg3.mismatch = 0.1;
    let off = passive_plant(&cfg3, 1.0).state();
    assert!((nominal.theta - off.theta).norm() > 1e-3);
}

// ---------------------------------------------------------------------------------------------
// Through the pty.

const RANGES: MitRanges = MitRanges::MINI_CHEETAH;

/// A raw SLCAN client on the robot's pty.
struct Client {
    port: File,
    parser: SlcanParser,
    /// Events not yet taken, as owned values.
    events: Vec<Owned>,
}

#[derive(Debug, Clone, PartialEq)]
enum Owned {
    Reply(MitReply, Id),
    Ack,
    TxAck,
    Bell,
    Response(Vec<u8>),
    Error,
}

impl Client {
    fn open(path: &Path) -> Self {
        let port = OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK)
            .open(path)
            .expect("the pty slave opens");
        Self {
            port,
            parser: SlcanParser::new(),
            events: Vec::new(),
        }
    }

    /// Writes all of `bytes`, waiting while the pty is full (the port is non-blocking).
    fn send(&mut self, mut bytes: &[u8]) {
        let end = Instant::now() + Duration::from_secs(5);
        while !bytes.is_empty() {
            match self.port.write(bytes) {
                Ok(n) => bytes = &bytes[n..],
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    assert!(Instant::now() < end, "the robot stopped reading");
                    let mut fds = [PollFd::new(self.port.as_fd(), PollFlags::POLLOUT)];
                    let _ = poll(&mut fds, PollTimeout::from(10u16));
                }
                Err(e) => panic!("write to the pty: {e}"),
            }
        }
    }

    fn send_frame(&mut self, id: u16, data: &[u8]) {
        let f = CanFrame::new(StandardId::new(id).unwrap(), data).unwrap();
        let mut line = [0u8; 32];
        let n = encode(&f, &mut line).unwrap();
        self.send(&line[..n]);
    }

    /// Reads whatever arrives within `dt`.
    fn pump(&mut self, dt: Duration) {
        let end = Instant::now() + dt;
        let mut buf = [0u8; 4096];
        loop {
            let left = end.saturating_duration_since(Instant::now());
            let ms = u16::try_from(left.as_millis()).unwrap_or(u16::MAX);
            let mut fds = [PollFd::new(self.port.as_fd(), PollFlags::POLLIN)];
            if poll(&mut fds, PollTimeout::from(ms)).unwrap_or(0) > 0 {
                if let Ok(n) = self.port.read(&mut buf) {
                    let events = &mut self.events;
                    self.parser.feed(&buf[..n], |e| {
                        events.push(match e {
                            Ok(Event::Frame { frame, .. }) => match MitReply::decode(frame.data(), &RANGES) {
                                Ok(r) => Owned::Reply(r, frame.id()),
                                Err(_) => Owned::Error,
                            },
                            Ok(Event::Ack) => Owned::Ack,
                            Ok(Event::TxAck { .. }) => Owned::TxAck,
                            Ok(Event::Bell) => Owned::Bell,
                            Ok(Event::Response(r)) => Owned::Response(r.to_vec()),
                            Ok(_) | Err(_) => Owned::Error,
                        });
                    });
                }
            }
            if left.is_zero() {
                return;
            }
        }
    }

    /// Waits up to 2 s for an event matching `want`, dropping the ones before it.
    fn expect(&mut self, want: impl Fn(&Owned) -> bool) -> Owned {
        let end = Instant::now() + Duration::from_secs(2);
        loop {
            if let Some(i) = self.events.iter().position(&want) {
                let e = self.events.remove(i);
                self.events.drain(..i);
                return e;
            }
            assert!(Instant::now() < end, "timed out; events: {:?}", self.events);
            self.pump(Duration::from_millis(5));
        }
    }

    fn reply_from(&mut self, id: u8) -> MitReply {
        match self.expect(|e| matches!(e, Owned::Reply(r, _) if r.motor_id == id)) {
            Owned::Reply(r, reply_id) => {
                assert_eq!(reply_id, Id::Standard(StandardId::ZERO));
                r
            }
            _ => unreachable!(),
        }
    }
}

/// Largest difference between a reported and a true position: half an encoder count plus one
/// 16-bit LSB of the MIT position field.
fn position_tolerance(cfg: &VirtualRobotConfig) -> f64 {
    let count = std::f64::consts::TAU / f64::from(cfg.motors.counts_per_rev);
    0.5 * count + RANGES.position.lsb::<16>() + 1e-9
}

/// `q` lies between the truths before and after the exchange, within `tol`.
fn bracketed(q: f64, before: &Truth, after: &Truth, i: usize, tol: f64) -> bool {
    let (a, b) = (before.joints[i], after.joints[i]);
    a.min(b) - tol <= q && q <= a.max(b) + tol
}

#[test]
fn slcan_session_over_the_pty() {
    let cfg = VirtualRobotConfig {
        motors: ecc_hw::virtual_robot::config::MotorsConfig {
            reply_latency_us: 200,
            ..Default::default()
        },
        ..Default::default()
    };
    let tol = position_tolerance(&cfg);
    let ids = cfg.motors.ids;
    let robot = VirtualRobot::spawn(cfg.clone()).unwrap();
    assert!(robot.path().exists());
    let mut c = Client::open(robot.path());

    // Flush, version, frames refused while closed, open.
    c.send(b"\r\r\rV\r");
    assert_eq!(
        c.expect(|e| matches!(e, Owned::Response(_))),
        Owned::Response(b"V1013".to_vec())
    );
    c.send_frame(ids[HIP], &SpecialCommand::EnterMotorMode.bytes());
    c.expect(|e| *e == Owned::Bell);
    c.send(b"S8\rO\r");
    c.expect(|e| *e == Owned::Ack);
    c.expect(|e| *e == Owned::Ack);

    // Enable the motors: each answers with the held pose.
    let held = robot.truth();
    assert!(!held.released && held.channel_open);
    for (i, &id) in ids.iter().enumerate() {
        c.send_frame(id, &SpecialCommand::EnterMotorMode.bytes());
        c.expect(|e| *e == Owned::TxAck);
        let r = c.reply_from(id as u8);
        assert!(
            (r.position - held.joints[i]).abs() <= tol,
            "motor {id}: {r:?} vs {:?}",
            held.joints
        );
        assert!(r.velocity.abs() <= RANGES.velocity.lsb::<12>(), "held: at rest");
    }
    let t = robot.truth();
    assert_eq!(t.enabled, [true; 3]);
    assert!(!t.released, "enabled but not yet commanded: still held");

    // Torque commands release the robot; every reply matches the truth around it. Exchanges 2
    // ms apart at least, for 0.4 s of the robot's own time (its plant falls over soon after,
    // and a falling plant moves faster than the truth's snapshots bracket), at most 150 rounds.
    // How many fit is the host's speed, not the robot's (a loaded CI host managed 10 rounds).
    const ROUNDS: u64 = 150;
    let mut checked = 0u64;
    let mut rounds = 0u64;
    while rounds < ROUNDS && !(robot.truth().released && robot.truth().t >= 0.4) {
        rounds += 1;
        for (i, &id) in ids.iter().enumerate() {
            let cmd = MitCommand::torque(0.0).encode(&RANGES).unwrap();
            let before = robot.truth();
            c.send_frame(id, &cmd);
            let r = c.reply_from(id as u8);
            let after = robot.truth();
            assert!(
                bracketed(r.position, &before, &after, i, tol),
                "motor {id}: reply {} outside [{}, {}]",
                r.position,
                before.joints[i],
                after.joints[i]
            );
            // Velocities: same bracket, with the 12-bit LSB and the plant's motion in the gap.
            let (va, vb) = (before.joint_velocities[i], after.joint_velocities[i]);
            let vtol = RANGES.velocity.lsb::<12>() + 0.05;
            assert!(va.min(vb) - vtol <= r.velocity && r.velocity <= va.max(vb) + vtol);
            checked += 1;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let t = robot.truth();
    // The robot's clock ran through the sleeps at least, unless a loaded machine stalled the
    // robot's threads (clock slips).
    assert!(
        t.released && (t.t >= rounds as f64 * 2e-3 - 0.01 || t.time_slips > 0),
        "{t}"
    );
    assert!(rounds >= 3, "{rounds} rounds in 0.4 s of the robot's time");
    // Every exchange was decoded by the robot and answered.
    assert_eq!(t.device.commands, checked);
    assert!(t.device.replies >= 3 + checked);
    // The robot moved: the stance ankle turned forward.
    assert!(t.joints[ANKLE_A] != held.joints[ANKLE_A] || t.stance == Leg::B);

    // Garbage, unknown ids, wrong lengths: BELL or silence, never a crash.
    let bells_before = t.device.bells;
    c.send(b"hello\r");
    c.expect(|e| *e == Owned::Bell);
    c.send(b"t12\r");
    c.expect(|e| *e == Owned::Bell);
    c.send(&[0x00, 0xFF, 0x13, 0x07, b'\r']);
    c.expect(|e| *e == Owned::Bell);
    let junk: Vec<u8> = (0..2000u32).map(|k| (k * 37 % 251) as u8).collect();
    c.send(&junk);
    c.send(b"\r");
    c.send_frame(0x55, &[0; 8]);
    c.send_frame(ids[ANKLE_B], &[1, 2, 3]);
    c.pump(Duration::from_millis(100));
    let t = robot.truth();
    assert!(t.device.bells > bells_before + 2);
    assert_eq!(t.device.unknown_id, 1);
    assert_eq!(t.device.bad_frames, 1);
    assert!(robot.is_running());
    // Still answering.
    c.events.clear();
    c.send(b"\rF\r");
    assert_eq!(
        c.expect(|e| matches!(e, Owned::Response(_))),
        Owned::Response(b"F00".to_vec())
    );
    c.send_frame(ids[HIP], &MitCommand::torque(0.0).encode(&RANGES).unwrap());
    c.reply_from(ids[HIP] as u8);

    // Close the port and reopen it: the robot carries on.
    c.send(b"C\r");
    c.pump(Duration::from_millis(20));
    drop(c);
    let t_closed = robot.truth();
    std::thread::sleep(Duration::from_millis(100));
    let mut c = Client::open(robot.path());
    c.send(b"\r\rO\r");
    c.expect(|e| *e == Owned::Ack);
    let before = robot.truth();
    assert!(
        before.t > t_closed.t + 0.05 || before.outcome.is_some(),
        "the plant kept running"
    );
    c.send_frame(ids[ANKLE_A], &MitCommand::torque(0.0).encode(&RANGES).unwrap());
    let r = c.reply_from(ids[ANKLE_A] as u8);
    let after = robot.truth();
    assert!(bracketed(r.position, &before, &after, ANKLE_A, tol));
    drop(c);

    let last = robot.stop();
    assert_eq!(last.io.errors, 0, "{last}");
    assert!(last.device.replies > checked);
    assert_eq!(last.plant.landings, last.steps);
}

#[test]
fn port_left_unread_does_not_stall_the_robot() {
    let robot = VirtualRobot::spawn(VirtualRobotConfig::default()).unwrap();
    let mut c = Client::open(robot.path());
    c.send(b"O\r");
    // Thousands of frames whose replies nobody reads: more than the pty buffer holds.
    let enter = SpecialCommand::EnterMotorMode.bytes();
    for _ in 0..4000 {
        c.send_frame(1, &enter);
    }
    std::thread::sleep(Duration::from_millis(300));
    let t = robot.truth();
    assert!(t.io.overflows > 0, "{t}");
    assert_eq!(t.device.special, 4000);
    // The backlog was discarded, so a fresh exchange is answered at once.
    c.pump(Duration::from_millis(50));
    c.events.clear();
    c.send(b"V\r");
    assert_eq!(
        c.expect(|e| matches!(e, Owned::Response(_))),
        Owned::Response(b"V1013".to_vec())
    );
    let start = Instant::now();
    drop(robot);
    assert!(start.elapsed() < Duration::from_secs(1), "stop joins promptly");
}

#[test]
fn bell_byte_in_garbage_and_spawn_errors() {
    let bad = VirtualRobotConfig {
        h: -1.0,
        ..Default::default()
    };
    let e = VirtualRobot::spawn(bad).unwrap_err();
    assert!(e.to_string().contains("`h`"), "{e}");
    let robot = VirtualRobot::spawn(VirtualRobotConfig::default()).unwrap();
    let mut c = Client::open(robot.path());
    c.send(&[BELL, b'O', b'\r']);
    c.expect(|e| *e == Owned::Bell);
    assert!(!robot.truth().channel_open);
}

#[test]
fn binary_prints_the_path_first_and_a_summary_last() {
    use std::io::BufRead;
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_ecc-virtual-robot"))
        .args([
            "--duration",
            "0.6",
            "--status-every",
            "0",
            "--mismatch",
            "0.05",
            "--output-queue",
            "64",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = std::io::BufReader::new(child.stdout.take().unwrap());
    let mut first = String::new();
    out.read_line(&mut first).unwrap();
    let path = first.trim_end();
    assert!(path.starts_with("/dev/"), "{first:?}");
    let mut c = Client::open(Path::new(path));
    c.send(b"V\r");
    assert_eq!(
        c.expect(|e| matches!(e, Owned::Response(_))),
        Owned::Response(b"V1013".to_vec())
    );
    drop(c);
    let mut rest = String::new();
    out.read_to_string(&mut rest).unwrap();
    let status = child.wait().unwrap();
    assert!(status.success());
    assert!(rest.contains("stopped: duration reached"), "{rest}");
    assert!(rest.contains("status: held"), "{rest}");

    let bad = Command::new(env!("CARGO_BIN_EXE_ecc-virtual-robot"))
        .args(["--mismatch", "0.9"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("mismatch"));
    // The summary reports the queue of answers and its bound.
    assert!(rest.contains("queue peak") && rest.contains("of 64,"), "{rest}");
    let bad = Command::new(env!("CARGO_BIN_EXE_ecc-virtual-robot"))
        .args(["--output-queue", "0"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("`output_queue`"));
}
