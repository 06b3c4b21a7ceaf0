//! The DYNAMIXEL driver end to end: [`DynamixelActuators`] over a real pty against the virtual
//! robot's three X-series servos (`bus = "dynamixel"`), at 4 Mbaud and zero return delay.

use std::time::{Duration, Instant};

mod support;

use ecc_hw::driver::dynamixel::{DxlServoConfig, DynamixelActuators, DynamixelConfig, XSeriesUnits};
use ecc_hw::motor::{Actuators, Fresh, JointReading, Torque};
use ecc_hw::robot::{JOINTS, JOINT_NAMES};
use ecc_hw::virtual_robot::{VirtualBus, VirtualRobot, VirtualRobotConfig};

fn config(return_delay_us: u16) -> DynamixelConfig {
    let servos = JOINT_NAMES
        .iter()
        .enumerate()
        .map(|(i, n)| DxlServoConfig::new(*n, i as u8 + 1, XSeriesUnits::XM430_W350))
        .collect();
    let mut c = DynamixelConfig::new(servos);
    c.return_delay_us = return_delay_us;
    c
}

fn robot() -> VirtualRobotConfig {
    VirtualRobotConfig {
        bus: VirtualBus::Dynamixel,
        ..Default::default()
    }
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

#[test]
fn driver_walks_the_virtual_servos_over_a_pty() {
    let vr = VirtualRobot::spawn(robot()).unwrap();
    let path = vr.path().to_str().unwrap().to_string();
    let mut act = DynamixelActuators::open(&path, 4_000_000, config(0)).unwrap();
    assert!(act.warnings().is_empty(), "{:?}", act.warnings());
    act.enable().unwrap();
    assert_eq!(
        (0..JOINTS).map(|i| act.model_number(i)).collect::<Vec<_>>(),
        [Some(1020); 3]
    );
    let t = vr.truth();
    assert_eq!(t.enabled, [true; 3]);
    assert!(!t.released, "held until the first goal current");

    // Held: one SYNC_READ reports the initial pose to within an encoder count.
    let unit = XSeriesUnits::XM430_W350.torque_constant * 2.69e-3;
    let tau = [0.05, -0.02, 0.0].map(|x| Torque::new(x).unwrap());
    let mut out = [JointReading::default(); JOINTS];
    // The first tick, without a deadline: its answers report the pose the person let go of
    // (this very command released the plant, so it has not moved by more than a count).
    act.command_torque(&tau).unwrap();
    let t0 = Instant::now();
    let mut fresh = Fresh::default();
    while !fresh.all(JOINTS) && t0.elapsed() < Duration::from_millis(200) {
        fresh.0 |= act.read(&mut out).unwrap().0;
    }
    let truth0 = vr.truth();
    let age = t0.elapsed().as_secs_f64();
    assert!(fresh.all(JOINTS), "first tick incomplete: {:?}", act.stats());
    for (i, r) in out.iter().enumerate() {
        let slack = 2.0 * std::f64::consts::TAU / 4096.0 + age * truth0.joint_velocities[i].abs();
        let err = (r.position - truth0.joints[i]).abs();
        assert!(err <= slack, "{i}: {err} > {slack} ({age} s)");
    }
    let mut rtt = Vec::new();
    let ticks = 400usize;
    let witness = support::witness::Witness::start();
    let loop_start = ecc_hw::rt::now_ns();
    for _ in 0..ticks {
        // The 1 ms loop: read what came, command, and (here) time the round trip of this tick.
        // Late answers of the previous tick are not this tick's round trip.
        act.read(&mut out).unwrap();
        let sent = Instant::now();
        let deadline = sent + Duration::from_millis(1);
        act.command_torque(&tau).unwrap();
        let mut fresh = Fresh::default();
        loop {
            // Each `read` reports what arrived since the last one.
            fresh.0 |= act.read(&mut out).unwrap().0;
            if fresh.all(JOINTS) {
                rtt.push(sent.elapsed().as_secs_f64() * 1e6);
                break;
            }
            if Instant::now() >= deadline {
                break;
            }
            std::thread::yield_now();
        }
        while Instant::now() < deadline {
            std::thread::sleep(Duration::from_micros(100));
        }
    }
    let host = witness.finish();
    let host_stall = host.longest_stall(loop_start, ecc_hw::rt::now_ns());
    // A last tick, awaited, so the readings and the truth are milliseconds apart at most.
    act.read(&mut out).unwrap();
    act.command_torque(&tau).unwrap();
    let t1 = Instant::now();
    let mut fresh = Fresh::default();
    while !fresh.all(JOINTS) && t1.elapsed() < Duration::from_millis(200) {
        fresh.0 |= act.read(&mut out).unwrap().0;
    }
    let truth = vr.truth();
    let age = t1.elapsed().as_secs_f64();
    assert!(truth.released && fresh.all(JOINTS));
    // Torques arrive quantised to one current unit, and the feedback reports them.
    for (i, r) in out.iter().enumerate() {
        assert!(
            (truth.torques[i] - tau[i].get()).abs() <= unit / 2.0 + 1e-12,
            "{i}"
        );
        assert!((r.torque - tau[i].get()).abs() <= unit / 2.0 + 1e-12, "{i}");
        let slack = 2.0 * age * truth.joint_velocities[i].abs() + 2.0 * std::f64::consts::TAU / 4096.0;
        let err = (r.position - truth.joints[i]).abs();
        assert!(err <= slack, "{i}: {err} > {slack}");
    }
    let s = act.stats();
    assert_eq!(
        (s.crc_errors, s.bad_lengths, s.unknown_ids, s.status_errors),
        (0, 0, 0, 0)
    );
    let answered = rtt.len();
    let (p50, p99, max) = (
        percentile(&mut rtt, 0.5),
        percentile(&mut rtt, 0.99),
        percentile(&mut rtt, 1.0),
    );
    eprintln!(
        "SYNC_WRITE + SYNC_READ round trip at 4 Mbaud over the pty ({answered}/{ticks} ticks complete): \
         p50 {p50:.0} us, p99 {p99:.0} us, max {max:.0} us; bus model 258 us; stats {s:?}"
    );
    // The wire model alone is 258 us: no reply may come sooner (the stand-in is never faster
    // than the bus it stands for). The pty and three threads add scheduling latency on top,
    // as much as the machine's load makes it (seen: p50 1.7 ms beside a compile on 2 cores),
    // so only the floor is asserted: this is a faithfulness test, not a benchmark.
    // Most ticks complete within their 1 ms, unless the machine itself stalled meanwhile (seen
    // in CI: 157 of 400 while the host held the highest-priority thread back 5-80 ms many
    // times a second; `support::witness`).
    match host_stall {
        Some(s) if answered * 2 < ticks => eprintln!(
            "INCONCLUSIVE: {answered} of {ticks} ticks complete, while the machine stalled (cpu {} \
             for {:.1} ms; {host})",
            s.cpu,
            s.late_ns as f64 * 1e-6
        ),
        _ => assert!(answered * 2 >= ticks, "{answered} of {ticks}; {host}"),
    }
    assert!(p50 >= 250.0, "{p50}");

    act.disable().unwrap();
    assert_eq!(vr.truth().enabled, [false; 3]);
    let final_truth = vr.stop();
    assert_eq!(final_truth.device.bad_lines, 0);
}

#[test]
fn set_zero_and_a_slow_configuration() {
    let vr = VirtualRobot::spawn(robot()).unwrap();
    let path = vr.path().to_str().unwrap().to_string();
    // The factory return delay: 1.76 ms per tick at 4 Mbaud, so the driver warns.
    let mut act = DynamixelActuators::open(&path, 4_000_000, config(500)).unwrap();
    let w = act.warnings();
    assert_eq!(w.len(), 1);
    assert!(
        w[0].to_string().contains("needs 1758 us at 4000000 baud"),
        "{}",
        w[0]
    );
    act.enable().unwrap();
    act.set_zero().unwrap();
    let mut out = [JointReading::default(); JOINTS];
    act.command_torque(&[Torque::ZERO; JOINTS]).unwrap();
    let t0 = Instant::now();
    let mut fresh = Fresh::default();
    while {
        fresh.0 |= act.read(&mut out).unwrap().0;
        !fresh.all(JOINTS)
    } {
        assert!(
            t0.elapsed() < Duration::from_millis(100),
            "{:?}\n{}",
            act.stats(),
            vr.truth()
        );
    }
    // Three answers, each after a 500 us return delay.
    assert!(t0.elapsed() >= Duration::from_micros(1500), "{:?}", t0.elapsed());
    for r in out {
        assert!(r.position.abs() < 1e-9, "zeroed: {}", r.position);
    }
    act.disable().unwrap();
}

#[test]
fn a_missing_servo_is_named() {
    let vr = VirtualRobot::spawn(robot()).unwrap();
    let path = vr.path().to_str().unwrap().to_string();
    let mut c = config(0);
    c.servos[2].id = 9;
    // The default 100 ms: shorter ones fail the healthy servos too on a loaded machine.
    let mut act = DynamixelActuators::open(&path, 4_000_000, c).unwrap();
    let e = act.enable().unwrap_err();
    assert_eq!(
        e.to_string(),
        "DYNAMIXEL servo `ankle_b`: no status packet to PING within 100 ms"
    );
    // The others were enabled all the same.
    assert_eq!(vr.truth().enabled, [true, true, false]);
    let _ = act.disable();
    assert_eq!(vr.truth().enabled, [false; 3]);
}

/// Issue 13: a host that stalls must not leave the motors pushing. With the Bus Watchdog armed
/// by `enable` (20 ms, the default), the servos stop when no instruction comes for longer; the
/// next tick clears and re-arms it and its goal currents act again. Without it the servos keep
/// the last torque through any silence — what a real X-series servo does too.
#[test]
fn the_bus_watchdog_stops_the_servos_while_the_host_is_silent() {
    let unit = XSeriesUnits::XM430_W350.torque_constant * 2.69e-3;
    let tau = [0.05, -0.02, 0.03].map(|x| Torque::new(x).unwrap());
    let mut out = [JointReading::default(); JOINTS];
    for watchdog_ms in [20u64, 0] {
        let vr = VirtualRobot::spawn(robot()).unwrap();
        let path = vr.path().to_str().unwrap().to_string();
        let mut c = config(0);
        c.bus_watchdog = Duration::from_millis(watchdog_ms);
        let mut act = DynamixelActuators::open(&path, 4_000_000, c).unwrap();
        act.enable().unwrap();
        assert_eq!(vr.truth().device.timeouts, 0);
        let mut tick = |act: &mut DynamixelActuators<_>, n: usize| {
            for _ in 0..n {
                act.read(&mut out).unwrap();
                act.command_torque(&tau).unwrap();
                std::thread::sleep(Duration::from_millis(1));
            }
        };
        tick(&mut act, 30);
        let applied = |t: &ecc_hw::virtual_robot::Truth| {
            (0..JOINTS).all(|i| (t.torques[i] - tau[i].get()).abs() <= unit / 2.0 + 1e-12)
        };
        let before = vr.truth();
        assert!(applied(&before), "{:?}", before.torques);
        // (A loaded machine may have stalled this thread already; only this silence is counted.)
        // The host falls silent for 80 ms (four watchdog periods).
        std::thread::sleep(Duration::from_millis(80));
        let silent = vr.truth();
        if watchdog_ms == 0 {
            assert_eq!(silent.device.timeouts, 0);
            assert!(applied(&silent), "without a watchdog the servos keep pushing");
        } else {
            assert_eq!(
                silent.device.timeouts - before.device.timeouts,
                3,
                "every servo stopped"
            );
            assert_eq!(silent.torques, [0.0; JOINTS]);
        }
        let rearms = act.stats().watchdog_rearms;
        tick(&mut act, 5);
        let back = vr.truth();
        assert!(applied(&back), "the goal currents act again: {:?}", back.torques);
        if watchdog_ms > 0 {
            assert!(act.stats().watchdog_rearms > rearms, "re-armed after the gap");
        } else {
            assert_eq!(act.stats().watchdog_rearms, 0);
        }
        act.disable().unwrap();
        vr.stop();
    }
}
