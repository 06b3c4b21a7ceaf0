//! The main job end to end: `ecc_hw::app::execute` on its defaults drives the in-process virtual
//! robot — VIM model following of ECC with ZMP over MIT-mode motors, SLCAN, a real
//! pseudo-terminal, with 10 % model mismatch — in real time, and writes an MCAP log that the
//! official Python reader opens with CRCs checked.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

mod support;

use ecc_hw::app::{execute, AppConfig};
use ecc_hw::runner::StopReason;
use support::python_on_log;

/// `execute(cfg)`, again while it stops short of its duration right after the machine stalled
/// (`support::witness`); `None` when it stalled before every attempt ended, after the checks
/// every run must pass (the motors disabled, every command finite).
fn walk_on_time(what: &str, cfg: &AppConfig) -> Option<ecc_hw::app::Outcome> {
    let attempted = support::witness::on_time(
        what,
        3,
        || execute(cfg, Arc::new(AtomicBool::new(false))).unwrap(),
        |out| (out.report.stop != StopReason::Duration).then(|| out.report.stop.to_string()),
    );
    match attempted {
        Ok(out) => Some(out),
        Err((out, _)) => {
            let truth = out.truth.unwrap();
            assert_eq!(truth.enabled, [false; 3], "the motors must end disabled: {truth}");
            assert_eq!(truth.faults.non_finite_commands, 0, "{truth}");
            None
        }
    }
}

/// Runs `cfg` (10 s on the in-process virtual robot), prints the summary and checks what every
/// walk must show: the duration reached, ≥ 10 steps counted alike by the controller (from the
/// encoders) and by the robot, the motors disabled at the end, a forward speed, and the stance
/// foot flat with the ZMP 5 mm inside the sole.
/// A walk that stops short right after the machine itself stalled is walked again, up to three
/// times; `None` when the machine stalled every attempt (`walk_on_time`).
fn walk_and_check(cfg: &AppConfig) -> Option<ecc_hw::app::Outcome> {
    let out = walk_on_time("the walk", cfg)?;
    let (r, truth) = (&out.report, out.truth.unwrap());
    eprintln!(
        "{}",
        ecc_hw::app::summary(&ecc_hw::app::Outcome {
            report: r.clone(),
            log: None,
            truth: Some(truth),
            robot_rt_warning: out.robot_rt_warning.clone(),
        })
    );
    assert_eq!(r.stop, StopReason::Duration, "{}", r.stop);
    assert!(r.disable_error.is_none());
    assert!(r.steps >= 10, "{} steps", r.steps);
    assert!(truth.steps >= 10 && truth.outcome.is_none(), "{truth}");
    assert!((r.steps as i64 - truth.steps as i64).abs() <= 1);
    assert_eq!(
        truth.enabled, [false; 3],
        "the motors must be disabled at the end"
    );
    assert!(r.speed() > 0.1, "{} m/s", r.speed());
    // Issue 14: the foot stays flat on the honest plant (its default contact tips the foot
    // the moment the ZMP leaves the sole), with 5 mm of sole to spare at every substep after
    // the first step — measured by the robot, not by the controller's model.
    assert_eq!(truth.plant.departures, 0, "{truth}");
    assert!(
        truth.plant.zmp_margin >= 0.005,
        "ZMP margin {} m: {truth}",
        truth.plant.zmp_margin
    );
    assert!(
        r.ranges.zmp_margin >= 0.005,
        "the walker's ZMP margin {} m",
        r.ranges.zmp_margin
    );
    Some(out)
}

#[test]
fn walks_the_virtual_robot_ten_steps_with_ten_percent_mismatch() {
    let _one_at_a_time = support::realtime_slot();
    let dir = std::env::temp_dir().join(format!("ecc-controller-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let log = dir.join("walk.mcap");
    let cfg = AppConfig {
        duration: 10.0,
        log: Some(log.clone()),
        ..Default::default()
    };
    assert_eq!(cfg.virtual_robot().unwrap().mismatch, 0.10);
    let Some(out) = walk_and_check(&cfg) else {
        return;
    };
    let r = &out.report;

    let stats = out.log.unwrap().unwrap();
    assert_eq!(stats.path, log);
    // Issue 14, item 5: the robot's truth on /virtual_robot every 10 ms, the stance foot flat
    // in it; the feet in the /walker scene — the controller's (`walker`, the walker's sole) and
    // the robot's (`robot_truth`, its feet's sole) — from heel to toe through each ankle.
    let script = r#"
import sys, json, math
from mcap.reader import make_reader
counts, report, truth, scenes, schemas = {}, None, [], {}, {}
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f, validate_crcs=True)
    meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    for schema, channel, message in reader.iter_messages():
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        schemas[channel.topic] = schema.name
        if channel.topic == "/loop_report":
            report = json.loads(message.data)
        elif channel.topic == "/virtual_robot":
            truth.append(json.loads(message.data))
        elif channel.topic == "/walker":
            for e in json.loads(message.data)["entities"]:
                scenes.setdefault(e["id"], e)
params = meta["ecc.params"]
phi = float(meta["ecc.model"]["phi"])
sole = (float(params["sole.heel"]), float(params["sole.toe"]))
feet = (float(params["feet.heel"]), float(params["feet.toe"]))
assert params["feet.contact"] == "rolling", params
assert json.loads(params["torque_max"])[0] > 0, params
assert schemas["/virtual_robot"] == "ecc.VirtualRobot", schemas
every = float(params["truth_every"])
assert every == 0.01, every
span = truth[-1]["t_plant"] - truth[0]["t_plant"]
expected = span / every + 1
assert abs(len(truth) - expected) <= 0.03 * expected, (len(truth), expected)
duration = float(params["duration"])
assert abs(len(truth) - duration / every) <= 0.05 * duration / every, (len(truth), duration)
gaps = sorted(b["t_plant"] - a["t_plant"] for a, b in zip(truth, truth[1:]))
assert abs(gaps[len(gaps) // 2] - every) < 1.5e-3, gaps[len(gaps) // 2]
# On the log's time base: within a few ms of the walker's clock, in order.
ts = [m["t"] for m in truth]
assert all(b > a for a, b in zip(ts, ts[1:]))
assert 0 < ts[0] < 1.0 and duration - 0.1 < ts[-1] < duration + 0.1, (ts[0], ts[-1])
for m in truth:
    st = m["psi"][0 if m["stance"] == "A" else 1]
    assert st == m["stance_psi"] and abs(st - phi) < 1e-12 and m["stance_flat"], m
    assert m["pivot"] is None, m
assert truth[-1]["steps"] >= 10, truth[-1]

def dist(p, q):
    return math.hypot(p["x"] - q["x"], p["z"] - q["z"])

def check_foot(e, heel, toe, stance_psi=None):
    lines = e["lines"]
    assert len(lines) == 5, len(lines)
    ankle = lines[0]["points"][0]
    h, t = lines[2]["points"]
    assert abs(dist(h, ankle) - heel) < 1e-9 and abs(dist(ankle, t) - toe) < 1e-9, (h, ankle, t)
    assert abs(dist(h, t) - (heel + toe)) < 1e-9
    if stance_psi is not None:
        psi = math.atan2(-(t["z"] - h["z"]), t["x"] - h["x"])
        assert abs(psi - stance_psi) < 1e-9, (psi, stance_psi)
    swing_ankle = lines[1]["points"][0]
    sh, stoe = lines[3]["points"]
    assert abs(dist(sh, swing_ankle) - heel) < 1e-9 and abs(dist(swing_ankle, stoe) - toe) < 1e-9
    g0, g1 = lines[4]["points"]
    assert abs(dist(g0, g1) - (heel + toe)) < 1e-9

check_foot(scenes["walker"], *sole, stance_psi=phi)
check_foot(scenes["robot_truth"], *feet, stance_psi=phi)
print(json.dumps({"counts": counts, "report": report, "truth": len(truth), "expected": expected,
                  "dropped": truth[-1]["dropped"], "seq_last": truth[-1]["seq"],
                  "entities": sorted(scenes)}))
"#;
    let v: serde_json::Value = serde_json::from_slice(&python_on_log(script, &log)).unwrap();
    assert_eq!(v["counts"]["/joint_state"].as_u64().unwrap(), stats.samples);
    assert!(v["counts"]["/walker"].as_u64().unwrap() > 0);
    eprintln!(
        "/virtual_robot: {} samples (expected {:.0}), dropped {}; /walker: {} messages, entities {}",
        v["truth"],
        v["expected"].as_f64().unwrap(),
        v["dropped"],
        v["counts"]["/walker"],
        v["entities"]
    );
    assert_eq!(v["counts"]["/virtual_robot"], v["truth"]);
    assert_eq!(v["report"]["steps"].as_u64().unwrap(), r.steps as u64);
    assert!(v["report"]["period"]["p99_us"].as_f64().unwrap() > 0.0);
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue 14, items 1 and 5: a rolling foot, seen in the log. The robot's feet are a third of
/// the size the walker's sole bound believes (10 mm behind and 20 mm ahead of the ankle against
/// 30/60 mm), so the walker commands ankle torques the real sole cannot carry: the robot's
/// stance foot rolls about its heel or toe and slaps back (and, a few steps later, the walker
/// falls backward: a sole bound larger than the foot is no bound), and `/virtual_robot` and the
/// `robot_truth` figure show it turned about that edge while the controller's own figure keeps
/// it flat.
#[test]
fn a_rolling_foot_is_in_the_log() {
    let _one_at_a_time = support::realtime_slot();
    let dir = std::env::temp_dir().join(format!("ecc-controller-roll-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let log = dir.join("roll.mcap");
    let mut cfg: AppConfig =
        toml::from_str("duration = 6.0\n[virtual_robot.feet]\nheel = 0.01\ntoe = 0.02").unwrap();
    cfg.log = Some(log.clone());
    let out = execute(&cfg, Arc::new(AtomicBool::new(false))).unwrap();
    let truth = out.truth.unwrap();
    eprintln!("{truth}");
    let p = &truth.plant;
    assert!(p.departures > 0 && p.slaps > 0 && p.roll_time > 0.0, "{truth}");
    assert!(p.max_roll_angle > 0.0 && p.max_roll_angle < 0.35, "{truth}");
    let script = r#"
import sys, json, math
from mcap.reader import make_reader
rolled, scenes = [], []
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f, validate_crcs=True)
    meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    for schema, channel, message in reader.iter_messages(topics=["/virtual_robot", "/walker"]):
        m = json.loads(message.data)
        if channel.topic == "/virtual_robot" and not m["stance_flat"]:
            rolled.append(m)
        elif channel.topic == "/walker":
            scenes.append(m)
params = meta["ecc.params"]
phi = float(meta["ecc.model"]["phi"])
heel, toe = float(params["feet.heel"]), float(params["feet.toe"])
assert rolled, "no sample of /virtual_robot shows the foot rolling"
for m in rolled:
    beta = m["stance_psi"] - phi
    # On the toe the heel rises (beta > 0), on the heel the toe does (beta < 0).
    assert m["pivot"] in (toe, -heel), m
    assert (beta > 0) == (m["pivot"] > 0) and beta != 0, m
turned = 0
for sc in scenes:
    for e in sc["entities"]:
        if e["id"] != "robot_truth":
            continue
        h, t = e["lines"][2]["points"]
        psi = math.atan2(-(t["z"] - h["z"]), t["x"] - h["x"])
        if abs(psi - phi) > 1e-6:
            turned += 1
            # The sole's footprint ends at the pivot edge, which the foot's own line touches.
            g0, g1 = e["lines"][4]["points"]
            edge = t if abs(math.hypot(g1["x"] - t["x"], g1["z"] - t["z"])) < 1e-9 else h
            assert min(math.hypot(g["x"] - edge["x"], g["z"] - edge["z"]) for g in (g0, g1)) < 1e-9, e
    for e in sc["entities"]:
        if e["id"] == "walker":
            h, t = e["lines"][2]["points"]
            assert abs(math.atan2(-(t["z"] - h["z"]), t["x"] - h["x"]) - phi) < 1e-9
assert turned > 0, "no robot_truth figure shows the foot turned"
print(json.dumps({"rolled": len(rolled), "turned": turned}))
"#;
    eprintln!("{}", String::from_utf8_lossy(&python_on_log(script, &log)));
    std::fs::remove_dir_all(&dir).ok();
}

/// The same walk over DYNAMIXEL Protocol 2.0: the virtual robot's plant behind three X-series
/// servos in current mode on a pseudo-terminal (SYNC_WRITE goal current, SYNC_READ of present
/// current, velocity and position every tick), the same walker and the same gains.
#[test]
fn walks_the_virtual_robot_over_dynamixel() {
    let _one_at_a_time = support::realtime_slot();
    let mut cfg: AppConfig = toml::from_str("duration = 10.0\n[virtual_robot]\nbus = \"dynamixel\"").unwrap();
    cfg.no_log = true;
    walk_and_check(&cfg);
}

/// Whether this process may put a thread on SCHED_FIFO at `prio` (asked on a throw-away thread,
/// so no test thread changes policy), and why not.
fn fifo_permitted(prio: i32) -> Result<(), String> {
    std::thread::spawn(move || {
        let rep = ecc_hw::rt::setup_realtime(ecc_hw::rt::RtOptions {
            fifo_priority: Some(prio),
            ..ecc_hw::rt::RtOptions::off()
        });
        ecc_hw::rt::leave_realtime(&rep);
        if rep.fifo_priority.is_some() {
            Ok(())
        } else {
            Err(rep.warnings.join("; "))
        }
    })
    .join()
    .unwrap()
}

/// Issue 13, item 5: a busy machine does not stop the walk. One CPU-bound thread at normal
/// priority per core spins beside the 10 s closed-loop walk over the pty, on each bus; with
/// real-time scheduling (the default: the loop at SCHED_FIFO 80, the virtual robot's threads at
/// 90) the walk reaches its duration. Without the permission the test cannot show anything
/// (SCHED_OTHER shares the CPUs with the hogs; that the walk then falls over is the reason for
/// real-time) and is skipped, saying why.
#[test]
fn walks_ten_seconds_beside_a_cpu_hog_on_every_core() {
    let _one_at_a_time = support::realtime_slot();
    let robot_prio = ecc_hw::virtual_robot::VirtualRobotConfig::default().fifo_priority;
    if let Err(why) = fifo_permitted(robot_prio) {
        eprintln!("SKIPPED walks_ten_seconds_beside_a_cpu_hog_on_every_core: real-time scheduling is not granted here ({why})");
        return;
    }
    let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
    let stop = Arc::new(AtomicBool::new(false));
    let hogs: Vec<_> = (0..cores)
        .map(|_| {
            let stop = Arc::clone(&stop);
            std::thread::spawn(move || {
                let mut x = 0u64;
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                }
                // The hogs are ordinary threads: prove it (a thread inherits its creator's policy).
                ecc_hw::rt::current_scheduling()
            })
        })
        .collect();
    let mut results = Vec::new();
    for bus in ["slcan", "dynamixel"] {
        let mut cfg: AppConfig =
            toml::from_str(&format!("duration = 10.0\n[virtual_robot]\nbus = \"{bus}\"")).unwrap();
        cfg.no_log = true;
        results.push((bus, walk_on_time(&format!("{bus} beside the hogs"), &cfg)));
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    for h in hogs {
        assert_eq!(
            h.join().unwrap().0,
            libc::SCHED_OTHER,
            "a hog was not at normal priority"
        );
    }
    for (bus, out) in results {
        let Some(out) = out else {
            continue;
        };
        let r = &out.report;
        let truth = out.truth.unwrap();
        eprintln!(
            "{bus} beside {cores} hogs: {}; {} steps; period {}; wake-up {}",
            r.stop, r.steps, r.period, r.wake
        );
        assert_eq!(r.rt.fifo_priority, Some(80), "{:?}", r.rt);
        assert_eq!(out.robot_rt_warning, None);
        assert_eq!(r.stop, StopReason::Duration, "{bus}: {}", r.stop);
        assert!(
            r.steps >= 10 && truth.outcome.is_none(),
            "{bus}: {} steps, {truth}",
            r.steps
        );
    }
}

#[test]
fn bad_motor_configuration_is_refused_before_anything_opens() {
    let parse = |t: &str| toml::from_str::<AppConfig>(t);
    // Unknown key: the parser names it.
    let e = parse("durration = 3.0").unwrap_err().to_string();
    assert!(e.contains("durration"), "{e}");
    let e = parse("[walker]\nlambda = \"fast\"").unwrap_err().to_string();
    assert!(e.contains("lambda"), "{e}");

    let motors = |extra: &str| {
        format!(
            "[[motors]]\njoint = \"hip\"\nid = 1\n{extra}\n[[motors]]\njoint = \"ankle_a\"\nid = 2\n\
             [[motors]]\njoint = \"ankle_b\"\nid = 3\n"
        )
    };
    let check = |text: &str, needle: &str| {
        let cfg = parse(text).unwrap();
        let e = match execute(&cfg, Arc::new(AtomicBool::new(false))) {
            Err(e) => e.to_string(),
            Ok(_) => panic!("{text} was accepted"),
        };
        assert!(e.contains(needle), "{e:?} does not mention {needle:?}");
    };
    check(&motors("preset = \"ak99\""), "unknown preset \"ak99\"");
    check(&motors("t_max = 1.0"), "cannot hold the commanded torque");
    check(&motors("direction = 2"), "direction must be 1 or -1");
    check(
        &motors("").replace("id = 3", "id = 2"),
        "id 2 is used by another motor",
    );
    check(&motors("").replace("ankle_b", "ankle_a"), "configured twice");
    check(&motors("").replace("ankle_b", "knee"), "unknown joint \"knee\"");
    check("[bus]\nkind = \"slcan\"\nport = \"/dev/ttyACM9\"", "/dev/ttyACM9");
    check("[bus]\nkind = \"slcan\"", "needs a serial port");
    check("[bus]\nbitrate = 42", "bus.bitrate");
    check("duration = -1.0", "duration");
    check("[walker.safety]\nwatchdog_ticks = 0", "watchdog_ticks");
    // The old key is refused by name, with the new one (walker::SafetyLimits::watchdog_ms).
    check(
        "[walker.safety]\nwatchdog_ticks = 25",
        "use walker.safety.watchdog_ms",
    );
    check("[walker.safety]\nwatchdog_ms = 0.0", "watchdog_ms");
    check("[realtime]\nfifo_priority = 100", "realtime.fifo_priority");
    // The idle-latency request: µs, or false for none; nothing else.
    for (text, needle) in [
        ("[realtime]\ncpu_dma_latency_us = -3", "cpu_dma_latency_us = -3"),
        (
            "[realtime]\ncpu_dma_latency_us = true",
            "cpu_dma_latency_us = true",
        ),
        ("[realtime]\ncpu_dma_latency_us = 1e12", "cpu_dma_latency_us"),
    ] {
        let e = parse(text).unwrap_err().to_string();
        assert!(e.contains(needle), "{e:?} does not mention {needle:?}");
    }
    let rt = |text: &str| parse(text).unwrap().realtime.options().cpu_dma_latency_us;
    assert_eq!(rt(""), Some(0));
    assert_eq!(rt("[realtime]\ncpu_dma_latency_us = 50"), Some(50));
    assert_eq!(rt("[realtime]\ncpu_dma_latency_us = false"), None);
    assert_eq!(
        rt("[realtime]\nenabled = false"),
        None,
        "--no-rt asks for nothing"
    );
    check("[virtual_robot]\nfifo_priority = 120", "fifo_priority");
    check("[walker]\nmodel = { m_h = -3.0 }", "m_h");
    check("[virtual_robot]\nfeet = { inertia = 0.0 }", "feet.inertia");
    // The servos' own command timeout: a Bus Watchdog time they can be set to, checked before
    // the virtual robot starts; the MIT firmware's timeout has no meaning on their bus.
    check(
        "[bus]\nmotor_timeout_ms = 30\n[virtual_robot]\nbus = \"dynamixel\"",
        "bus.motor_timeout_ms",
    );
    check(
        "[bus]\nkind = \"dynamixel\"\nport = \"/dev/ttyUSB9\"\nmotor_timeout_ms = 2560",
        "bus.motor_timeout_ms",
    );
    check(
        "[virtual_robot]\nbus = \"dynamixel\"\nmotors = { timeout_ms = 20.0 }",
        "Bus Watchdog",
    );
}

/// The in-process MIT motors are set up with the controller's motor timeout (as real ones must
/// be, in their firmware), unless `[virtual_robot]` says otherwise.
#[test]
fn the_virtual_motors_get_the_motor_timeout() {
    let vr = |t: &str| toml::from_str::<AppConfig>(t).unwrap().virtual_robot().unwrap();
    assert_eq!(vr("").motors.timeout_ms, 20.0);
    assert_eq!(vr("[bus]\nmotor_timeout_ms = 0").motors.timeout_ms, 0.0);
    assert_eq!(vr("[bus]\nmotor_timeout_ms = 7").motors.timeout_ms, 7.0);
    assert_eq!(
        vr("[virtual_robot]\nmotors = { timeout_ms = 3.0 }")
            .motors
            .timeout_ms,
        3.0
    );
    assert_eq!(vr("[virtual_robot]\nbus = \"dynamixel\"").motors.timeout_ms, 0.0);
}
