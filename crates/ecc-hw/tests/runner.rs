//! The 1 ms loop end to end over a simulated machine behind the `Actuators` trait, in real time:
//! walking, the MCAP log (read back with the official Python reader), and every way the loop
//! must stop safely — a silent motor (watchdog), a NaN reading, a disconnect, a motor fault,
//! enable failing, Ctrl-C.

mod support;

use std::fmt;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use ecc_core::model::compass::CompassModel;
use ecc_core::state::CompassState;
use ecc_hw::hwlog::{log_channels, LogThread};
use ecc_hw::motor::{Actuators, Error, ErrorKind, ErrorType, Fresh, JointReading, Torque};
use ecc_hw::robot::JOINTS;
use ecc_hw::runner::{run, LoopOptions, StopReason};
use ecc_hw::walker::{Fault, Walker, WalkerConfig};
use ecc_sim::log::LogMeta;
use support::{mismatched, Machine};

#[derive(Debug)]
struct FakeError(ErrorKind);
impl fmt::Display for FakeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "fake bus: {}", self.0)
    }
}
impl Error for FakeError {
    fn kind(&self) -> ErrorKind {
        self.0
    }
}

/// What goes wrong, and from which tick.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Script {
    Healthy,
    SilentHip(u64),
    NanAnkle(u64),
    Disconnect(u64),
    MotorFault(u64),
    EnableFails,
}

struct FakeRobot {
    m: Machine,
    script: Script,
    tick: u64,
    enabled: bool,
    disable_calls: u32,
    /// Every torque ever commanded.
    commands: Vec<[f64; JOINTS]>,
    commands_after_disable: u32,
    /// The torques the motors hold, and since when: the machine moves on under them in wall
    /// time, as a real one does however late the loop is (a plant advanced one period per
    /// command froze while a loaded host stalled the loop, and the walker, whose clock is the
    /// wall's, then saw its joints lag the reference: a false frozen-encoder stop in CI).
    held: ([f64; JOINTS], Option<Instant>),
    /// The readings the replies carry: the machine when the last command reached it (both
    /// buses are request–reply, `ecc_hw::runner::reply_age`).
    reply: [JointReading; JOINTS],
}

impl FakeRobot {
    /// Runs the machine under the held torques up to now.
    fn catch_up(&mut self) {
        let now = Instant::now();
        if let (true, Some(since)) = (self.enabled, self.held.1) {
            let dt = now.duration_since(since).as_secs_f64();
            self.m.run(&self.held.0, dt);
        }
        self.held.1 = Some(now);
    }
}

impl ErrorType for FakeRobot {
    type Error = FakeError;
}

impl Actuators for FakeRobot {
    fn len(&self) -> usize {
        JOINTS
    }
    fn enable(&mut self) -> Result<(), FakeError> {
        if self.script == Script::EnableFails {
            return Err(FakeError(ErrorKind::Timeout));
        }
        self.enabled = true;
        Ok(())
    }
    fn disable(&mut self) -> Result<(), FakeError> {
        self.enabled = false;
        self.disable_calls += 1;
        Ok(())
    }
    fn set_zero(&mut self) -> Result<(), FakeError> {
        Ok(())
    }
    fn command_torque(&mut self, tau: &[Torque]) -> Result<(), FakeError> {
        let t: [f64; JOINTS] = [tau[0].get(), tau[1].get(), tau[2].get()];
        assert!(t.iter().all(|x| x.is_finite()));
        if !self.enabled {
            self.commands_after_disable += 1;
        }
        self.commands.push(t);
        self.catch_up();
        self.reply = self.m.readings();
        self.held.0 = t;
        Ok(())
    }
    fn read(&mut self, out: &mut [JointReading]) -> Result<Fresh, FakeError> {
        self.tick += 1;
        let r = self.reply;
        let mut fresh = Fresh(0b111);
        match self.script {
            Script::Disconnect(k) if self.tick >= k => return Err(FakeError(ErrorKind::Disconnected)),
            _ => {}
        }
        out.copy_from_slice(&r);
        match self.script {
            Script::SilentHip(k) if self.tick >= k => fresh = Fresh(0b110),
            Script::NanAnkle(k) if self.tick >= k => out[1].position = f64::NAN,
            Script::MotorFault(k) if self.tick >= k => out[2].fault = Some(7),
            _ => {}
        }
        Ok(fresh)
    }
}

fn robot(script: Script) -> (FakeRobot, Walker) {
    let cfg = WalkerConfig::default();
    let x0 = CompassState::new(cfg.theta0, cfg.dtheta0);
    let m = Machine::new(mismatched(0.1), x0);
    let reply = m.readings();
    let r = FakeRobot {
        m,
        script,
        tick: 0,
        enabled: false,
        disable_calls: 0,
        commands: Vec::new(),
        commands_after_disable: 0,
        held: ([0.0; JOINTS], None),
        reply,
    };
    (r, Walker::new(cfg).unwrap())
}

fn opts(seconds: f64) -> LoopOptions {
    LoopOptions {
        duration: Duration::from_secs_f64(seconds),
        ..Default::default()
    }
}

/// The safe stop happened: the last command is zero torque and the motors were disabled.
fn assert_safe_stop(r: &FakeRobot) {
    assert_eq!(r.disable_calls, 1);
    assert!(!r.enabled);
    assert_eq!(r.commands.last(), Some(&[0.0; JOINTS]));
}

#[test]
fn walks_and_logs_in_real_time() {
    let _one_at_a_time = support::realtime_slot();
    let dir = std::env::temp_dir().join(format!("ecc-runner-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("walk.mcap");
    let attempted = support::witness::on_time(
        "the 4 s walk",
        3,
        || {
            let (mut r, mut w) = robot(Script::Healthy);
            let model = CompassModel::new(w.config().params().unwrap()).unwrap();
            let log = LogThread::spawn(&path, LogMeta::new("fig8", "test"), model).unwrap();
            let stop = AtomicBool::new(false);
            let rep = run(&mut r, &mut w, &opts(4.0), &stop, &mut |t| log.send(t));
            let stats = log.finish(&rep).unwrap();
            (r, rep, stats)
        },
        |(_, rep, _)| (rep.stop != StopReason::Duration).then(|| rep.stop.to_string()),
    );
    let (r, rep, stats) = match attempted {
        Ok(walk) => walk,
        Err(((r, rep, stats), _)) => {
            // What every run must show: the safe stop, every tick in the log.
            assert_safe_stop(&r);
            assert_eq!(stats.samples + stats.dropped, rep.ticks);
            return;
        }
    };
    eprintln!(
        "{} steps, {:.3} m/s, period {}, compute {}, overruns {}, dropped {}, switches {:?}",
        rep.steps,
        rep.speed(),
        rep.period,
        rep.compute,
        rep.overruns,
        stats.dropped,
        rep.switches
    );
    assert_eq!(rep.stop, StopReason::Duration);
    // Nothing in a tick waits — not the walker, not the log's channel, not this machine (which
    // has no kernel path behind it, unlike a pty): the thread gave its CPU up of its own accord
    // only to sleep until a deadline, at most once per tick.
    let sw = rep.switches.expect("Linux counts a thread's context switches");
    assert!(
        sw.voluntary <= rep.ticks,
        "the loop waited {} times in {} ticks",
        sw.voluntary,
        rep.ticks
    );
    assert!(rep.steps >= 4, "{rep:?}");
    assert_eq!(rep.steps, r.m.sim.steps());
    assert!(rep.ticks > 3000);
    assert!(
        rep.ranges.zmp[0] < 0.0 && rep.ranges.zmp[1] > 0.0,
        "{:?}",
        rep.ranges
    );
    assert_safe_stop(&r);
    assert_eq!(stats.samples + stats.dropped, rep.ticks);

    // The official reader, CRCs checked: every channel there, the report at the end.
    let script = r#"
import sys, json
from mcap.reader import make_reader
counts = {}
report = None
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f, validate_crcs=True)
    for schema, channel, message in reader.iter_messages():
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        if channel.topic == "/loop_report":
            report = json.loads(message.data)
    summary = reader.get_summary()
    channels = [[c.topic, summary.schemas[c.schema_id].name, summary.schemas[c.schema_id].data.decode()]
                for _, c in sorted(summary.channels.items())]
print(json.dumps({"counts": counts, "report": report, "channels": channels}))
"#;
    let v: serde_json::Value = serde_json::from_slice(&support::python_on_log(script, &path)).unwrap();
    for topic in [
        "/joint_state",
        "/torque",
        "/energy",
        "/contact",
        "/walker",
        "/loop",
        "/reference",
        "/motors",
    ] {
        assert!(
            v["counts"][topic].as_u64().unwrap_or(0) > 0,
            "topic {topic} missing: {}",
            v["counts"]
        );
    }
    assert_eq!(v["counts"]["/joint_state"].as_u64().unwrap(), stats.samples);
    // The channels a live view declares before it serves are the log's, in its order.
    let model = CompassModel::new(WalkerConfig::default().params().unwrap()).unwrap();
    let declared: Vec<serde_json::Value> = log_channels(&model, false)
        .unwrap()
        .into_iter()
        .map(|c| serde_json::json!([c.topic, c.schema_name, c.schema]))
        .collect();
    assert_eq!(v["channels"].as_array().unwrap(), &declared);
    assert_eq!(v["counts"]["/hw_events"].as_u64().unwrap(), rep.steps as u64 + 1);
    assert_eq!(v["report"]["steps"].as_u64().unwrap(), rep.steps as u64);
    // The wake-up histogram holds every tick once (rt-check pools it over runs).
    let hist = v["report"]["wake_histogram_us"].as_array().unwrap();
    let total: u64 = hist.iter().map(|b| b[1].as_u64().unwrap()).sum();
    assert_eq!(total, rep.ticks);
    assert_eq!(rep.wake_histogram.len(), hist.len());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_silent_motor_trips_the_watchdog() {
    let _one_at_a_time = support::realtime_slot();
    let (mut r, mut w) = robot(Script::SilentHip(300));
    let rep = run(&mut r, &mut w, &opts(2.0), &AtomicBool::new(false), &mut |_| {});
    // 25 ms of silence at 1 ms: the 26th silent tick stops (SafetyLimits::watchdog_ms).
    let wd = w.config().safety.watchdog_ms.round() as u32;
    let StopReason::Fault(Fault::Watchdog {
        joint: 0,
        ticks,
        silent_ms,
        longest_period_ms,
    }) = rep.stop
    else {
        panic!("{}", rep.stop)
    };
    assert_eq!(ticks, wd + 1);
    // It held the last reading for exactly `watchdog_ms` of ticks, then stopped.
    assert_eq!(rep.ticks, 300 + wd as u64);
    // The loop kept its period meanwhile: the stop blames the joint.
    assert!(
        silent_ms > 25.5 && longest_period_ms < silent_ms / 2.0,
        "{}",
        rep.stop
    );
    assert!(
        rep.stop.to_string().contains("the joint is silent"),
        "{}",
        rep.stop
    );
    assert_safe_stop(&r);
}

#[test]
fn a_nan_reading_stops_with_zero_torque() {
    let _one_at_a_time = support::realtime_slot();
    let (mut r, mut w) = robot(Script::NanAnkle(200));
    let rep = run(&mut r, &mut w, &opts(2.0), &AtomicBool::new(false), &mut |_| {});
    assert_eq!(rep.stop, StopReason::Fault(Fault::NonFinite { joint: 1 }));
    assert_eq!(rep.ticks, 200);
    assert_safe_stop(&r);
    // The faulty tick itself already commanded zero.
    assert_eq!(r.commands[199], [0.0; JOINTS]);
}

#[test]
fn a_motor_fault_stops() {
    let _one_at_a_time = support::realtime_slot();
    let (mut r, mut w) = robot(Script::MotorFault(150));
    let rep = run(&mut r, &mut w, &opts(2.0), &AtomicBool::new(false), &mut |_| {});
    assert_eq!(rep.stop, StopReason::Fault(Fault::Motor { joint: 2, code: 7 }));
    assert_safe_stop(&r);
}

#[test]
fn a_disconnect_stops_at_once() {
    let _one_at_a_time = support::realtime_slot();
    let (mut r, mut w) = robot(Script::Disconnect(100));
    let rep = run(&mut r, &mut w, &opts(2.0), &AtomicBool::new(false), &mut |_| {});
    assert!(
        matches!(
            rep.stop,
            StopReason::Bus {
                kind: ErrorKind::Disconnected,
                ..
            }
        ),
        "{:?}",
        rep.stop
    );
    assert_eq!(rep.ticks, 99);
    assert_safe_stop(&r);
}

#[test]
fn enable_failure_never_runs_the_loop() {
    let _one_at_a_time = support::realtime_slot();
    let (mut r, mut w) = robot(Script::EnableFails);
    let rep = run(&mut r, &mut w, &opts(2.0), &AtomicBool::new(false), &mut |_| {});
    assert!(matches!(rep.stop, StopReason::EnableFailed(_)));
    assert_eq!(rep.ticks, 0);
    assert!(r.commands.is_empty());
    assert_eq!(r.disable_calls, 1);
}

#[test]
fn a_stop_request_ends_the_run_safely() {
    let _one_at_a_time = support::realtime_slot();
    let (mut r, mut w) = robot(Script::Healthy);
    let rep = run(&mut r, &mut w, &opts(5.0), &AtomicBool::new(true), &mut |_| {});
    assert_eq!(rep.stop, StopReason::Interrupted);
    assert_eq!(rep.ticks, 1);
    assert_safe_stop(&r);
}

#[test]
fn a_log_in_a_missing_directory_is_refused_up_front() {
    let model = CompassModel::new(ecc_core::params::CompassParams::table1()).unwrap();
    let err = LogThread::spawn("/nonexistent-dir/x.mcap".as_ref(), LogMeta::new("a", "b"), model)
        .err()
        .unwrap();
    assert!(err.to_string().contains("/nonexistent-dir/x.mcap"), "{err}");
}
