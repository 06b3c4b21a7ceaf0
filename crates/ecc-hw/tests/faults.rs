//! Fault injection end to end, on both buses: the 1 ms loop (`runner::run_with_link` over
//! `MitActuators<SlcanBus>` and over `DynamixelActuators`, and once `app::execute` per bus) walks
//! the virtual robot through a real pty while the robot injects one kind of fault
//! ([`ecc_hw::virtual_robot::faults`]). Each test runs on each bus and
//! checks the stop (or survival, for a fault shorter than the watchdog), that the motors end
//! disabled, that every command the robot decoded was finite and inside the torque limit, and
//! that the loop counted what was injected. A run that ends otherwise than expected right
//! after the machine itself stalled is run again (`support::witness`).
//!
//! Faults start at 1 s of plant time after the release, which is ≈ 1 s of loop time: the first
//! command of the loop releases the robot. The walks share two cores with whatever else runs,
//! so they are serialised (`LOCK`), and counts compare with a baseline: a joint's stale ticks
//! minus the stalest healthy joint's, which cancels the staleness scheduling jitter causes.

mod support;

use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

use ecc_core::model::compass::CompassModel;
use ecc_hw::app::{execute, AppConfig};
use ecc_hw::driver::dynamixel::DynamixelActuators;
use ecc_hw::driver::mit::MitActuators;
use ecc_hw::hwlog::{LogStats, LogThread};
use ecc_hw::motor::{Actuators, ErrorKind};
use ecc_hw::protocol::slcan::Bitrate;
use ecc_hw::robot::JOINTS;
use ecc_hw::runner::{run_with_link, LoopOptions, LoopReport, StopReason};
use ecc_hw::transport::slcan::SlcanBus;
use ecc_hw::virtual_robot::{Truth, VirtualRobot};
use ecc_hw::walker::{Fault, Walker, WalkerConfig};
use ecc_sim::log::LogMeta;

static LOCK: Mutex<()> = Mutex::new(());

fn serial() -> MutexGuard<'static, ()> {
    LOCK.lock().unwrap_or_else(PoisonError::into_inner)
}

struct Run {
    report: LoopReport,
    truth: Truth,
    log: Option<LogStats>,
}

/// The two buses of the virtual robot.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Bus {
    /// MIT-mode motors behind an SLCAN adapter.
    Can,
    /// X-series servos on DYNAMIXEL Protocol 2.0.
    Dynamixel,
}

const BUSES: [Bus; 2] = [Bus::Can, Bus::Dynamixel];

impl Bus {
    /// How the driver says a motor did not answer.
    fn no_answer(self) -> &'static str {
        match self {
            Bus::Can => "no reply",
            Bus::Dynamixel => "no status packet",
        }
    }

    /// The fault code a reading carries when the motor reports error `code`: the MIT reply's
    /// error byte itself; on DYNAMIXEL the status packet's error byte, whose alert bit (0x80)
    /// says the code is waiting in Hardware Error Status (70).
    /// The motor error the tests inject: any byte on MIT (code 2), a Hardware Error Status bit
    /// on DYNAMIXEL (0x04, overheating: bit 1 is unused on the X series).
    fn injected_code(self) -> u8 {
        match self {
            Bus::Can => 2,
            Bus::Dynamixel => 0x04,
        }
    }

    fn reported_code(self, code: u8) -> u8 {
        match self {
            Bus::Can => code,
            Bus::Dynamixel => 0x80,
        }
    }
}

/// What a walk must show about its timing: the stop it ends with, the counts that depend on
/// which ticks ran when. `Err` says what was not so.
type Check = Result<(), String>;

/// `Err(format!(...))` unless the condition holds.
macro_rules! ensure {
    ($cond:expr, $($msg:tt)+) => {
        {
            let holds: bool = $cond;
            if !holds {
                return Err(format!($($msg)+));
            }
        }
    };
}

/// Walks for `duration` s over `bus` with `faults` as the body of `[virtual_robot.faults]`, and
/// fails unless `check` passes. A run that fails it right after the machine itself stalled — at
/// any time of a short walk, whose checks count ticks in a fault window; in the last 1.5 s of a
/// long one, whose check is its stop — is run again, up to three times (`support::witness`):
/// a stall the host imposed on every thread says nothing about the loop. `None` when the
/// machine stalled before every attempt failed the check, after what every run must show
/// (`sane`).
fn walk(
    bus: Bus,
    faults: &str,
    duration: f64,
    log: Option<&std::path::Path>,
    check: impl Fn(&Run) -> Check,
) -> Option<Run> {
    let (attempts, window) = if duration > 10.0 {
        (2, support::witness::WINDOW_NS)
    } else {
        (3, u64::MAX)
    };
    let attempted = support::witness::on_time_within(
        &format!("{bus:?} walk of {duration} s"),
        attempts,
        window,
        || walk_once(bus, faults, duration, log),
        |r| check(r).err(),
    );
    match attempted {
        Ok(r) => {
            if let Err(e) = check(&r) {
                panic!("{bus:?}: {e}");
            }
            Some(r)
        }
        Err((r, _)) => {
            sane(&r, faults.contains("disconnect_at"));
            None
        }
    }
}

fn walk_once(bus: Bus, faults: &str, duration: f64, log: Option<&std::path::Path>) -> Run {
    let _one_at_a_time = support::realtime_slot();
    // Sub-tables of the fault section need its full path.
    let body: String = faults
        .lines()
        .map(|l| {
            l.trim_start().replacen(
                '[',
                "[virtual_robot.faults.",
                usize::from(l.trim_start().starts_with('[')),
            )
        })
        .collect::<Vec<_>>()
        .join("\n");
    let kind = match bus {
        Bus::Can => "slcan",
        Bus::Dynamixel => "dynamixel",
    };
    let text =
        format!("duration = {duration}\n[virtual_robot]\nbus = \"{kind}\"\n[virtual_robot.faults]\n{body}\n");
    let cfg: AppConfig = toml::from_str(&text).unwrap();
    let vr = cfg.virtual_robot().unwrap();
    let baud = vr.dynamixel.baud;
    let robot = VirtualRobot::spawn(vr).unwrap();
    let path = robot.path().to_string_lossy().into_owned();
    let (report, log) = match bus {
        Bus::Can => {
            let port = SlcanBus::open(&path, 115_200, Bitrate::M1).unwrap();
            let act = MitActuators::new(port, cfg.mit_config().unwrap()).unwrap();
            // Unreadable frames: replies of a wrong length (driver), lines that do not parse (SLCAN).
            drive(act, &cfg, duration, log, |a| {
                a.stats().malformed + a.bus().stats().parse_errors
            })
        }
        Bus::Dynamixel => {
            let act = DynamixelActuators::open(&path, baud, cfg.dynamixel_config().unwrap()).unwrap();
            // Unreadable packets: CRC failures, impossible lengths and damaged headers.
            drive(act, &cfg, duration, log, |a| {
                let s = a.stats();
                s.crc_errors + s.bad_lengths + s.resyncs
            })
        }
    };
    let truth = robot.stop();
    eprintln!(
        "{bus:?} {}: {} ticks, {} steps, faults {:?}, compute max {:.0} us, period mean {:.0} us, switches {:?}\n{truth}",
        report.stop,
        report.ticks,
        report.steps,
        report.faults,
        report.compute.max_us,
        report.period.mean_us,
        report.switches
    );
    Run { report, truth, log }
}

/// The 1 ms loop over `act` for `duration` s, logging to `log` if given.
fn drive<A: Actuators>(
    mut act: A,
    cfg: &AppConfig,
    duration: f64,
    log: Option<&std::path::Path>,
    mut link: impl FnMut(&A) -> u64,
) -> (LoopReport, Option<LogStats>) {
    let mut walker = Walker::new(cfg.walker.clone()).unwrap();
    let opts = LoopOptions {
        duration: std::time::Duration::from_secs_f64(duration),
        ..Default::default()
    };
    let model = CompassModel::new(cfg.walker.params().unwrap()).unwrap();
    let log = log.map(|p| LogThread::spawn(p, LogMeta::new("faults", "fault injection"), model).unwrap());
    let stop = AtomicBool::new(false);
    let report = match &log {
        Some(l) => run_with_link(&mut act, &mut walker, &opts, &stop, &mut |r| l.send(r), &mut link),
        None => run_with_link(&mut act, &mut walker, &opts, &stop, &mut |_| {}, &mut link),
    };
    let log = log.map(|l| l.finish(&report).unwrap());
    (report, log)
}

/// What every run must show, whatever was injected.
fn sane(r: &Run, disconnected: bool) {
    let f = &r.truth.faults;
    assert!(f.commands > 0);
    assert_eq!(f.non_finite_commands, 0);
    // ±4 N·m hip limit plus one 12-bit step of the ±18 N·m field.
    assert!(
        f.max_abs_t_ff.is_finite() && f.max_abs_t_ff <= 4.0 + 0.01,
        "{}",
        f.max_abs_t_ff
    );
    if !disconnected {
        assert_eq!(r.truth.enabled, [false; 3], "the motors must end disabled");
    }
}

/// When the loop stopped, s of loop time: ticks plus skipped deadlines (`elapsed` also counts
/// the safe stop, which waits for replies).
fn stop_time(r: &LoopReport) -> f64 {
    (r.ticks + r.skipped) as f64 * 1e-3
}

/// The walk reached its duration.
fn reached(r: &Run) -> Check {
    ensure!(r.report.stop == StopReason::Duration, "{}", r.report.stop);
    Ok(())
}

/// The walk stopped on joint `joint`'s watchdog, after 26 stale ticks.
fn stopped_on_watchdog(r: &Run, joint: usize) -> Check {
    ensure!(
        matches!(r.report.stop, StopReason::Fault(Fault::Watchdog { joint: j, ticks: 26, .. }) if j == joint),
        "{}",
        r.report.stop
    );
    Ok(())
}

#[test]
fn dropped_replies_survive_below_the_watchdog_and_stop_above_it() {
    let _g = serial();
    for bus in BUSES {
        let r = walk(
            bus,
            "[drop]\nmotors = [0]\nat = 1.0\nduration = 0.015",
            2.5,
            None,
            |r| {
                reached(r)?;
                let dropped = r.truth.faults.dropped[0] as i64;
                ensure!((12..=18).contains(&dropped), "{dropped} replies dropped in 15 ms");
                // The silence is one run of stale ticks as long as the drops (jitter alone makes
                // runs of a few ticks on every joint, so totals are no measure), or one shorter: the
                // last reply before the window may arrive a tick late, so that the first dropped
                // tick reads it as fresh and a stale tick falls just before the run.
                let run = i64::from(r.report.faults.max_stale_run[0]);
                ensure!(
                    (dropped - 1..=dropped + 2).contains(&run),
                    "{dropped} dropped, {:?}",
                    r.report.faults
                );
                Ok(())
            },
        );
        let Some(r) = r else {
            continue;
        };
        sane(&r, false);

        let r = walk(
            bus,
            "[drop]\nmotors = [0]\nat = 1.0\nduration = 0.2",
            3.0,
            None,
            |r| {
                stopped_on_watchdog(r, 0)?;
                let t = stop_time(&r.report);
                ensure!(t < 1.1, "stopped {t} s into the walk");
                ensure!(r.report.faults.max_stale_run[0] == 26, "{:?}", r.report.faults);
                Ok(())
            },
        );
        let Some(r) = r else {
            continue;
        };
        sane(&r, false);
        // The drops outlast the stop, so the hip never acknowledges the disable; it obeys it.
        let e = r.report.disable_error.as_deref().unwrap_or("");
        assert!(e.contains(bus.no_answer()) && e.contains("hip"), "{e:?}");
    }
}

#[test]
fn corrupted_lines_are_counted_exactly_and_held_over() {
    let _g = serial();
    for bus in BUSES {
        let r = walk(
            bus,
            "seed = 5\n[corrupt]\nmotors = [1]\nat = 1.0\nduration = 0.015",
            2.5,
            None,
            |r| {
                reached(r)?;
                let corrupted = r.truth.faults.corrupted[1];
                ensure!((12..=18).contains(&corrupted), "{corrupted} corrupted in 15 ms");
                let run = u64::from(r.report.faults.max_stale_run[1]);
                ensure!(
                    (corrupted..=corrupted + 2).contains(&run),
                    "{corrupted} corrupted, {:?}",
                    r.report.faults
                );
                Ok(())
            },
        );
        let Some(r) = r else {
            continue;
        };
        sane(&r, false);
        // Whenever they were read: every damaged line is one parse error.
        assert_eq!(r.report.faults.corrupt_frames, r.truth.faults.corrupted[1]);

        let r = walk(bus, "[corrupt]\nmotors = [1]\nat = 1.0", 3.0, None, |r| {
            stopped_on_watchdog(r, 1)
        });
        let Some(r) = r else {
            continue;
        };
        sane(&r, false);
        // Every one of the 26 stale ticks lost its reading to a damaged frame. MIT replies keep
        // coming (damaged) through the safe stop, so all of them are counted; a DYNAMIXEL tick
        // reads the answers to the previous tick's SYNC_READ, so the last two are still on the
        // wire when the loop stops polling.
        let counted = match bus {
            Bus::Can => 26,
            Bus::Dynamixel => 24,
        };
        assert!(r.report.faults.corrupt_frames >= counted, "{:?}", r.report.faults);
    }
}

#[test]
fn late_replies_survive_when_short_and_trip_the_watchdog_when_long() {
    let _g = serial();
    for bus in BUSES {
        let r = walk(
            bus,
            "[late]\nmotors = [2]\nat = 1.0\nduration = 0.05\ndelay_ms = 3.0",
            2.5,
            None,
            |r| {
                reached(r)?;
                // One reply per command in the 50 ms: 50 at 1 kHz, fewer when the loop skips
                // deadlines (41 were seen at a mean period of 1.17 ms).
                let delayed = r.truth.faults.delayed[2];
                ensure!((25..=55).contains(&delayed), "{delayed} replies delayed in 50 ms");
                // Shifting the replies by 3 ms leaves at least 3 ticks in a row without one.
                ensure!(r.report.faults.max_stale_run[2] >= 3, "{:?}", r.report.faults);
                Ok(())
            },
        );
        let Some(r) = r else {
            continue;
        };
        sane(&r, false);

        let r = walk(
            bus,
            "[late]\nmotors = [2]\nat = 1.0\nduration = 0.1\ndelay_ms = 40.0",
            3.0,
            None,
            |r| stopped_on_watchdog(r, 2),
        );
        let Some(r) = r else {
            continue;
        };
        sane(&r, false);
    }
}

#[test]
fn a_motor_error_stops_at_once_through_the_program() {
    let _g = serial();
    for bus in BUSES {
        let dir = std::env::temp_dir().join(format!("ecc-faults-error-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let text = format!(
            "duration = 3.0\nlog = {:?}\n[virtual_robot]\nbus = \"{}\"\n\
             [virtual_robot.faults.error]\nmotors = [1]\nat = 1.0\ncode = {}\n",
            dir.join("error.mcap"),
            if bus == Bus::Can { "slcan" } else { "dynamixel" },
            bus.injected_code(),
        );
        let cfg: AppConfig = toml::from_str(&text).unwrap();
        let expected = StopReason::Fault(Fault::Motor {
            joint: 1,
            code: bus.reported_code(bus.injected_code()),
        });
        let out = support::witness::on_time(
            &format!("{bus:?} walk into a motor error"),
            3,
            || {
                let _one_at_a_time = support::realtime_slot();
                execute(&cfg, Arc::new(AtomicBool::new(false))).unwrap()
            },
            |out| (out.report.stop != expected).then(|| out.report.stop.to_string()),
        );
        let run = |out: ecc_hw::app::Outcome| Run {
            report: out.report,
            truth: out.truth.unwrap(),
            log: out.log.map(|l| l.unwrap()),
        };
        let r = match out {
            Ok(out) => run(out),
            Err((out, _)) => {
                sane(&run(out), false);
                continue;
            }
        };
        sane(&r, false);
        assert_eq!(r.report.stop, expected);
        // The stop names the error: on DYNAMIXEL read back from the servo's Hardware Error
        // Status (70), whose 0x04 is an overheating error; an MIT motor has only its code.
        let msg = r.report.stop_message();
        match bus {
            Bus::Can => assert_eq!(msg, "safety stop: ankle_a reported fault code 2"),
            Bus::Dynamixel => assert_eq!(
                msg,
                "safety stop: ankle_a reported a hardware error: overheating error (Hardware Error Status 0x04)"
            ),
        }
        assert!(stop_time(&r.report) < 1.05, "{}", stop_time(&r.report));
        assert_eq!(
            r.report.faults.motor_faults[1], 1,
            "the first faulty reading stops the loop"
        );
        assert!(r.truth.faults.errors[1] >= 1);
        // Every tick up to the stop is in the log (about 1000; fewer when a loaded host made the
        // loop skip deadlines, which CI once saw fall below 900).
        let log = r.log.unwrap();
        assert!(
            log.samples + log.dropped == r.report.ticks && log.samples > 500,
            "{log:?} of {} ticks",
            r.report.ticks
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[test]
fn a_stuck_encoder_is_caught_by_the_plausibility_check() {
    let _g = serial();
    for bus in BUSES {
        let r = walk(bus, "[stuck]\nmotors = [0]\nat = 1.0", 3.0, None, |r| {
            ensure!(
                matches!(
                    r.report.stop,
                    StopReason::Fault(Fault::EncoderStuck { joint: 0, .. })
                ),
                "{}",
                r.report.stop
            );
            let t = stop_time(&r.report);
            ensure!(t < 1.3, "stopped {t} s into the walk");
            Ok(())
        });
        let Some(r) = r else {
            continue;
        };
        sane(&r, false);
        assert!(r.truth.faults.stuck[0] > 0);
    }
}

#[test]
fn an_encoder_jump_is_caught_at_the_next_reading() {
    let _g = serial();
    for bus in BUSES {
        let r = walk(
            bus,
            "[jump]\nmotors = [2]\nat = 1.0\noffset = 0.3",
            3.0,
            None,
            |r| {
                match r.report.stop {
                    StopReason::Fault(Fault::EncoderJump { joint: 2, delta }) => {
                        ensure!((delta - 0.3).abs() < 0.05, "a jump of {delta} rad")
                    }
                    ref s => return Err(s.to_string()),
                }
                let t = stop_time(&r.report);
                ensure!(t < 1.05, "stopped {t} s into the walk");
                Ok(())
            },
        );
        let Some(r) = r else {
            continue;
        };
        sane(&r, false);
    }
}

#[test]
fn a_silent_motor_trips_the_watchdog_and_is_still_disabled() {
    let _g = serial();
    for bus in BUSES {
        let r = walk(bus, "[silent]\nmotors = [1]\nat = 1.0", 3.0, None, |r| {
            stopped_on_watchdog(r, 1)?;
            let t = stop_time(&r.report);
            ensure!(t < 1.1, "stopped {t} s into the walk");
            Ok(())
        });
        let Some(r) = r else {
            continue;
        };
        sane(&r, false);
        // It never acknowledges the disable, which the report says; it obeyed it all the same.
        let e = r.report.disable_error.as_deref().unwrap_or("");
        assert!(e.contains(bus.no_answer()) && e.contains("ankle_a"), "{e:?}");
    }
}

#[test]
fn a_bus_disconnect_stops_the_loop_promptly() {
    let _g = serial();
    for bus in BUSES {
        let r = walk(bus, "disconnect_at = 1.0", 3.0, None, |r| {
            ensure!(
                matches!(
                    r.report.stop,
                    StopReason::Bus {
                        kind: ErrorKind::Disconnected,
                        ..
                    }
                ),
                "{}",
                r.report.stop
            );
            let at = r
                .truth
                .faults
                .disconnected_at
                .ok_or("the robot did not disconnect")?;
            let t = stop_time(&r.report);
            ensure!(
                at >= 1.0 && t < at + 0.05,
                "stopped at {t} s, disconnected at {at} s"
            );
            Ok(())
        });
        let Some(r) = r else {
            continue;
        };
        sane(&r, true);
        assert!(r.report.faults.bus.disconnected >= 1);
        assert!(r.report.disable_error.is_some(), "nothing left to disable");
    }
}

/// Why a run's watchdog stop is the stand-in's failure, not the controller's, if it is. While
/// the loop ran on time, just before the stop, either the virtual robot's own threads did not
/// run for longer than the watchdog (its clock shows it: it slips after 50 ms without running,
/// `MAX_BACKLOG`), or the host's bytes, written every 1 ms, did not reach it for more than
/// 20 ms (held up in the pty's kernel path — a hop from a slave's write to the master's reader
/// that a USB adapter's write does not have — or in its reader thread). Beside `stress-ng` on a
/// 2-vCPU VM each was seen once in 20 soak runs. Stopping on a silent joint is then exactly
/// right — a stand-in that stalls is less reliable than hardware — but such a run says nothing
/// about the controller, so the soak runs once more, and that run must pass.
fn stand_in_stalled(r: &Run) -> Option<String> {
    let StopReason::Fault(Fault::Watchdog {
        longest_period_ms, ..
    }) = r.report.stop
    else {
        return None;
    };
    if longest_period_ms >= 2.0 {
        return None;
    }
    // The truth is taken after the safe stop (at most the reply timeout, 100 ms, of waiting).
    let recent = |at: f64| r.truth.wall_time - at < 0.5;
    let watchdog_s = WalkerConfig::default().safety.watchdog_ms * 1e-3;
    if let Some((at, stalled)) = r.truth.last_slip.filter(|&(at, s)| recent(at) && s > watchdog_s) {
        return Some(format!(
            "{}; the virtual robot's threads had not run for {:.0} ms at {at:.3} s (its clock \
             slipped) while the loop was on time: the stand-in stalled",
            r.report.stop,
            stalled * 1e3
        ));
    }
    let (at, gap) = r.truth.io.last_long_input_gap.filter(|&(at, _)| recent(at))?;
    Some(format!(
        "{}; the loop wrote every 1 ms, but the virtual robot heard nothing for {:.0} ms until \
         {at:.3} s (the pty's kernel path or the robot's reader held them up, a hop real hardware \
         does not have): the stand-in stalled",
        r.report.stop,
        gap * 1e3
    ))
}

/// 1 % of replies dropped, 1 % late, 1 % corrupted, on every motor, for a minute of walking.
#[test]
fn soak_one_percent_random_faults_for_a_minute_on_can() {
    soak(Bus::Can);
}

#[test]
fn soak_one_percent_random_faults_for_a_minute_on_dynamixel() {
    soak(Bus::Dynamixel);
}

/// The 60 s soak on one bus (one test per bus, so that each can be run on its own).
fn soak(bus: Bus) {
    let _g = serial();
    {
        let dir = std::env::temp_dir().join(format!("ecc-faults-soak-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let log = dir.join("soak.mcap");
        let faults = "seed = 42\n[drop]\nprobability = 0.01\n[late]\nprobability = 0.01\ndelay_ms = 3.0\n\
                      [corrupt]\nprobability = 0.01";
        // The stand-in's own stalls are told apart first (`stand_in_stalled`): such a run is
        // walked once more, and the check applies to that one.
        let soak_check = |r: &Run| match stand_in_stalled(r) {
            Some(_) => Ok(()),
            None => reached(r),
        };
        let Some(mut r) = walk(bus, faults, 60.0, Some(&log), soak_check) else {
            return;
        };
        if let Some(why) = stand_in_stalled(&r) {
            eprintln!("SOAK RUN AGAIN ({bus:?}): {why}");
            let Some(again) = walk(bus, faults, 60.0, Some(&log), reached) else {
                return;
            };
            r = again;
        }
        sane(&r, false);
        assert!(r.report.steps >= 60, "{} steps", r.report.steps);
        let t = &r.truth.faults;
        // About 60 000 replies per motor: 600 ± 25 (sd) of each kind.
        for (what, n) in [
            ("dropped", t.dropped),
            ("late", t.delayed),
            ("corrupted", t.corrupted),
        ] {
            for k in n {
                assert!((450..=750).contains(&k), "{what}: {n:?}");
            }
        }
        let f = &r.report.faults;
        let corrupted = t.corrupted.iter().sum::<u64>();
        // The robot also damages replies the loop reads only during its safe stop.
        let counted = f.corrupt_frames + f.corrupt_frames_after_stop;
        match bus {
            // An SLCAN line keeps its terminator: one damaged line, one parse error.
            Bus::Can => assert_eq!(counted, corrupted),
            // A damaged DYNAMIXEL packet is one CRC error, bad length or resync, except when two
            // damaged packets touch (one run of skipped bytes) or a length field is shortened
            // (its packet counts twice): a few in ~1800.
            Bus::Dynamixel => assert!(
                counted.abs_diff(corrupted) <= corrupted / 200,
                "{counted} counted, {corrupted} injected"
            ),
        }
        for i in 0..JOINTS {
            // Each drop or corruption costs the loop one reading; jitter may add stale ticks.
            assert!(f.stale[i] + 30 >= t.dropped[i] + t.corrupted[i], "{f:?}");
            assert!(f.max_stale_run[i] <= 25);
        }

        // The log holds every fault tick: the stale bits and corrupt frames on /faults add up to the
        // report's totals.
        let stats = r.log.unwrap();
        assert_eq!(stats.dropped, 0, "the log thread kept up");
        let script = r#"
import sys, json
from mcap.reader import make_reader
stale, corrupt, n, report = [0, 0, 0], 0, 0, None
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f, validate_crcs=True).iter_messages():
        if channel.topic == "/faults":
            m = json.loads(message.data)
            n += 1
            for i in range(3):
                stale[i] += (m["stale"] >> i) & 1
            corrupt += m["corrupt_frames"]
        elif channel.topic == "/loop_report":
            report = json.loads(message.data)
print(json.dumps({"stale": stale, "corrupt": corrupt, "n": n, "report": report["faults"]}))
"#;
        let v: serde_json::Value = serde_json::from_slice(&support::python_on_log(script, &log)).unwrap();
        for i in 0..JOINTS {
            assert_eq!(v["stale"][i].as_u64().unwrap(), f.stale[i]);
            assert_eq!(v["report"]["stale"][i].as_u64().unwrap(), f.stale[i]);
        }
        assert_eq!(v["corrupt"].as_u64().unwrap(), f.corrupt_frames);
        assert!(v["n"].as_u64().unwrap() > 0);
        std::fs::remove_dir_all(&dir).ok();
    }
}
