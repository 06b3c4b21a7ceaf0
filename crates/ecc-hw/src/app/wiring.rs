//! A checked [`Plan`] put to work: the bus it names opened, the log started, the walker driven
//! over the bus until the duration, Ctrl-C or a fault, and everything closed again.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use ecc_sim::log::live::{LiveRates, LiveServer};
use ecc_sim::log::LogMeta;

use crate::driver::dynamixel::DynamixelActuators;
use crate::driver::mit::MitActuators;
use crate::hwlog::{log_channels, LogScene, LogThread, TruthTap};
use crate::runner::run_with_link;
use crate::transport::slcan::SlcanBus;
use crate::virtual_robot::{VirtualRobot, VirtualRobotConfig, TRUTH_EVERY};

use super::config::{BusPlan, Plan, VirtualDrivers};
use super::error::SetupError;
use super::status::{StatusContext, StatusLine};
use super::Outcome;

/// Runs a plan. `signal`, when given, holds the number of the signal that set `stop` (0 for
/// none), so that the report names it. `status`: draw the live status line on stderr. `live`:
/// serve the log's channels to Foxglove on this address (`HOST:PORT`) while the run goes on.
///
/// # Errors
/// A device that cannot be opened or a live-view address that cannot be served; no motor has
/// been enabled then.
pub(super) fn run(
    plan: Plan,
    stop: &AtomicBool,
    signal: Option<&AtomicUsize>,
    status: bool,
    live: Option<&str>,
) -> Result<Outcome, SetupError> {
    let Plan {
        mut walker,
        model,
        loop_options,
        log,
        bus,
        walker_config,
        duration,
    } = plan;
    let w = &walker_config;
    // The live view is bound before any device opens: an address in use stops the run before
    // a motor is enabled. It serves the log's own messages, so it needs a log: without a file,
    // the log is written to /dev/null.
    let mut live = match live {
        Some(addr) => {
            // Every channel of the log declared before a viewer can connect (`live` module
            // docs); the virtual robot's log adds its ground truth.
            let truth = matches!(bus, BusPlan::Virtual { .. });
            let channels = log_channels(&model, truth)?;
            let server = LiveServer::start(addr, "ecc-controller", LiveRates::default(), &channels)?;
            eprintln!(
                "ecc-controller: live view on {} (Foxglove: Open connection -> Foxglove WebSocket)",
                server.url()
            );
            Some(server)
        }
        None => None,
    };
    let log = match (&log, &live) {
        (None, Some(_)) => Some(std::path::PathBuf::from("/dev/null")),
        _ => log,
    };
    // The gains as the walker holds them, under their gain-table names (as in scenario files).
    let ctrl = *walker.controller();
    // The walker's sole and torque limits; on the virtual robot its feet too.
    let meta = |bus: &str, robot: Option<&VirtualRobotConfig>| {
        let t = w.safety.torque_max;
        let meta = LogMeta::new("fig8", "VIM model following of ECC with ZMP (Eqs. 16-25, 29-30)")
            .with_param("bus", bus)
            .with_gains(&ctrl)
            .with_param("duration", duration)
            .with_param("sole.heel", w.sole.heel)
            .with_param("sole.toe", w.sole.toe)
            .with_param("sole.margin", w.sole.margin)
            .with_param("torque_max", format!("[{}, {}, {}]", t[0], t[1], t[2]));
        match robot {
            Some(r) => meta
                .with_param("feet.heel", r.feet.heel)
                .with_param("feet.toe", r.feet.toe)
                .with_param(
                    "feet.contact",
                    serde_json::to_value(r.feet.contact)
                        .ok()
                        .and_then(|v| v.as_str().map(str::to_owned))
                        .unwrap_or_default(),
                )
                .with_param("truth_every", TRUTH_EVERY),
            None => meta,
        }
    };
    let mut drive = |act: Driver,
                     bus: String,
                     truth: Option<(&VirtualRobotConfig, TruthTap)>|
     -> Result<Outcome, SetupError> {
        let meta = meta(&bus, truth.as_ref().map(|(r, _)| *r));
        let scene = LogScene {
            sole: w.sole,
            truth: truth.map(|(_, tap)| tap),
            live: live.as_ref().map(|l| l.tee(None, || false)),
        };
        let log = match &log {
            Some(path) => Some(LogThread::spawn_with(path, meta, model, scene)?),
            None => None,
        };
        // The status line only once the bus is open and the run starts; a thread that cannot
        // start costs the line, not the run.
        let status = if status {
            let ctx = StatusContext {
                model,
                sole: w.sole,
                duration,
            };
            match StatusLine::spawn(ctx, Box::new(std::io::stderr())) {
                Ok(s) => Some(s),
                Err(e) => {
                    eprintln!("ecc-controller: warning: no status line ({e})");
                    None
                }
            }
        } else {
            None
        };
        let mut send = |r: &_| {
            if let Some(l) = &log {
                l.send(r);
            }
            if let Some(s) = &status {
                s.send(r);
            }
        };
        let report = match act {
            Driver::Slcan(mut a) => run_with_link(
                &mut a,
                &mut walker,
                &loop_options,
                stop,
                &mut send,
                &mut slcan_corrupt,
            ),
            Driver::Dynamixel(mut a) => run_with_link(
                &mut a,
                &mut walker,
                &loop_options,
                stop,
                &mut send,
                &mut dxl_corrupt,
            ),
            #[cfg(feature = "socketcan")]
            Driver::Socketcan(mut a) => run_with_link(
                &mut a,
                &mut walker,
                &loop_options,
                stop,
                &mut send,
                &mut |a: &MitActuators<_>| a.stats().malformed,
            ),
        };
        // The line is erased before anything else is printed.
        if let Some(s) = status {
            let dropped = s.finish();
            if dropped > 0 {
                eprintln!(
                    "ecc-controller: the status line missed {dropped} of the loop's records (the terminal \
                     was slow to take its redraws; the loop did not wait)"
                );
            }
        }
        let mut report = report;
        report.stop_signal = signal.and_then(|s| signal_name(s.load(Ordering::SeqCst)));
        let log = log.map(|l| l.finish(&report).map_err(|e| e.to_string()));
        if let Some(l) = live.take() {
            l.stop();
        }
        Ok(Outcome {
            report,
            log,
            truth: None,
            robot_rt_warning: None,
        })
    };

    match bus {
        BusPlan::Virtual { robot, drivers } => {
            let mut robot = VirtualRobot::spawn(*robot)?;
            let cfg = robot.config().clone();
            // The truth tap only when there is a log to write it.
            let tap = if log.is_some() {
                robot.take_truth_tap().map(|rx| TruthTap {
                    rx,
                    heel: cfg.feet.heel,
                    toe: cfg.feet.toe,
                })
            } else {
                None
            };
            let truth = tap.map(|t| (&cfg, t));
            // A sole bound larger than the foot it stands for is no bound: the foot rolls.
            if w.sole.heel > cfg.feet.heel || w.sole.toe > cfg.feet.toe {
                eprintln!(
                    "ecc-controller: warning: the walker's sole ({} mm behind, {} mm ahead of the ankle) is larger \
                     than the virtual robot's feet ({} / {} mm): its stance foot will roll",
                    w.sole.heel * 1e3,
                    w.sole.toe * 1e3,
                    cfg.feet.heel * 1e3,
                    cfg.feet.toe * 1e3
                );
            }
            let robot_rt_warning = robot.realtime().err();
            if let Some(w) = &robot_rt_warning {
                eprintln!("ecc-controller: warning: virtual robot: {w}");
            }
            let path = robot.path().to_string_lossy().into_owned();
            let out = match drivers {
                VirtualDrivers::Mit {
                    serial_baud,
                    bitrate,
                    mit,
                } => open_slcan(&path, serial_baud, bitrate, mit)
                    .and_then(|a| drive(a, format!("virtual robot (SLCAN + MIT motors) on {path}"), truth)),
                VirtualDrivers::Dynamixel { baud, servos } => open_dynamixel(&path, baud, servos)
                    .and_then(|a| drive(a, format!("virtual robot (DYNAMIXEL) on {path}"), truth)),
            };
            // The robot stops (and its threads join) whether or not the run could start.
            let truth = robot.stop();
            let mut out = out?;
            out.truth = Some(truth);
            out.robot_rt_warning = robot_rt_warning;
            Ok(out)
        }
        BusPlan::Slcan {
            port,
            serial_baud,
            bitrate,
            mit,
        } => {
            let act = open_slcan(&port, serial_baud, bitrate, mit)?;
            drive(act, format!("SLCAN on {port}"), None)
        }
        BusPlan::Dynamixel { port, baud, servos } => {
            let act = open_dynamixel(&port, baud, servos)?;
            drive(act, format!("DYNAMIXEL on {port} at {baud} baud"), None)
        }
        BusPlan::Socketcan { interface, mit } => {
            let act = open_socketcan(&interface, mit)?;
            drive(act, format!("SocketCAN on {interface}"), None)
        }
    }
}

/// The opened drivers, one per bus (the loop is generic over [`crate::motor::Actuators`]; this keeps one
/// `drive` for all of them).
#[allow(clippy::large_enum_variant)] // made and moved once per run; a box would add an indirection to every bus call of the loop
enum Driver {
    Slcan(MitActuators<SlcanBus<serialport::TTYPort>>),
    Dynamixel(DynamixelActuators<serialport::TTYPort>),
    #[cfg(feature = "socketcan")]
    Socketcan(MitActuators<crate::transport::socketcan::SocketCanBus>),
}

fn open_slcan(
    port: &str,
    serial_baud: u32,
    bitrate: crate::protocol::slcan::Bitrate,
    mit: crate::driver::mit::MitConfig,
) -> Result<Driver, SetupError> {
    let bus = SlcanBus::open(port, serial_baud, bitrate)?;
    Ok(Driver::Slcan(MitActuators::new(bus, mit)?))
}

fn open_dynamixel(
    port: &str,
    baud: u32,
    servos: crate::driver::dynamixel::DynamixelConfig,
) -> Result<Driver, SetupError> {
    let act = DynamixelActuators::open(port, baud, servos)?;
    for w in act.warnings() {
        eprintln!("ecc-controller: warning: {w}");
    }
    Ok(Driver::Dynamixel(act))
}

#[cfg(feature = "socketcan")]
fn open_socketcan(interface: &str, mit: crate::driver::mit::MitConfig) -> Result<Driver, SetupError> {
    let bus = crate::transport::socketcan::SocketCanBus::open(interface)?;
    Ok(Driver::Socketcan(MitActuators::new(bus, mit)?))
}

#[cfg(not(feature = "socketcan"))]
fn open_socketcan(_: &str, _: crate::driver::mit::MitConfig) -> Result<Driver, SetupError> {
    // `AppConfig::plan` refuses a SocketCAN bus in a build without it.
    unreachable!("a SocketCAN plan in a build without SocketCAN support")
}

/// Frames the MIT driver over SLCAN could not use: malformed payloads and unparsable lines.
fn slcan_corrupt<P: std::io::Read + std::io::Write>(a: &MitActuators<SlcanBus<P>>) -> u64 {
    a.stats().malformed + a.bus().stats().parse_errors
}

/// Status packets the DYNAMIXEL driver rejected.
fn dxl_corrupt<P: std::io::Read + std::io::Write>(a: &DynamixelActuators<P>) -> u64 {
    let s = a.stats();
    s.crc_errors + s.bad_lengths + s.resyncs
}

/// The name of a stop signal `ecc-controller` handles.
fn signal_name(sig: usize) -> Option<&'static str> {
    match i32::try_from(sig).ok()? {
        signal_hook::consts::SIGINT => Some("SIGINT"),
        signal_hook::consts::SIGTERM => Some("SIGTERM"),
        _ => None,
    }
}
