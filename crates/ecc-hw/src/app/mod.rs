//! `ecc-controller`: the paper's experiment as a program (the project's main job).
//!
//! With no arguments it walks the in-process virtual robot (10 % model mismatch) for 20 s, prints
//! a summary and writes `ecc-controller.mcap` in the current directory; on a terminal a live
//! status line is redrawn on stderr meanwhile (`status`, off with `--no-status`). With
//! `--live [ADDR]` the log's channels are also served to Foxglove over WebSocket while the run
//! goes on ([`ecc_sim::log::live`], a tee on the log's thread: the loop never waits for a viewer). With hardware:
//! `--port /dev/ttyACM0` (an SLCAN adapter), `--bus dynamixel --port /dev/ttyUSB0 --baud 4000000`
//! (X-series servos in current mode) or `--can can0` (SocketCAN, feature `socketcan`), motor ids
//! and ranges from `--config file.toml`.
//!
//! Configuration (TOML; every key optional, unknown keys are errors):
//!
//! ```toml
//! duration = 20.0              # s
//! log = "walk.mcap"            # default: ecc-controller.mcap in the current directory
//!
//! [bus]
//! kind = "slcan"               # "virtual" (default), "slcan", "socketcan" or "dynamixel"
//! port = "/dev/ttyACM0"        # slcan
//! serial_baud = 115200         # slcan (USB CDC adapters ignore it)
//! bitrate = 1000000            # CAN bit rate, bit/s
//! interface = "can0"           # socketcan
//! host_id = 0                  # the CAN id the motors reply on
//! baud = 4000000               # dynamixel bus baud
//! return_delay_us = 0          # dynamixel Return Delay Time written at enable
//! motor_timeout_ms = 20        # the motors' own command timeout: dynamixel Bus Watchdog (0: off,
//!                              # multiples of 20); the virtual robot's MIT motors too. Set real
//!                              # MIT motors' CAN timeout to match in their firmware's setup menu
//!
//! [[motors]]                   # one per joint: hip, ankle_a, ankle_b (robot.rs conventions)
//! joint = "hip"
//! id = 1
//! preset = "ak80_6"            # mini_cheetah (default), ak10_9, ak60_6, ak70_10, ak80_6, ak80_9, ak80_64
//! direction = -1               # motor sense relative to the joint
//! offset = 0.0                 # joint angle at the motor's zero, rad
//! # p_max, v_max, t_max, kp_max, kd_max override the preset's ranges (MIT motors);
//! # model = "xm430_w350" | "xm430_w210" and torque_constant (N·m/A) for DYNAMIXEL servos
//!
//! [walker]                     # gains, VIM, heel-strike detection (walker::WalkerConfig)
//! lambda = 0.075
//! [walker.follow_theta1]       # the stance leg's model-following PID (soft: the sole pays for it)
//! kp = 32.0
//! kd = 1.0
//! [walker.sole]                # the stance ankle is clamped to what this sole carries
//! heel = 0.03                  # behind the ankle, m; no larger than the real foot's
//! toe = 0.06                   # ahead of the ankle, m
//! margin = 0.005               # kept from each edge, m
//! normal_force_scale = 0.88    # fraction of the model's normal force counted on
//! [walker.safety]
//! torque_max = [4.0, 2.0, 2.0]  # exactly three: hip, ankle_a, ankle_b
//! watchdog_ms = 25.0           # a joint silent this long (loop periods in which it was asked) stops
//!
//! [realtime]                   # the loop thread only; on by default, `--no-rt` = enabled = false
//! enabled = true
//! fifo_priority = 80           # SCHED_FIFO when permitted (a refusal is one warning)
//! mlockall = true
//! cpu = 1                      # default: any
//! cpu_dma_latency_us = 0       # idle CPUs' exit latency held while the loop runs (PM QoS); false: none
//!
//! [virtual_robot]              # only for kind = "virtual" (virtual_robot::VirtualRobotConfig)
//! mismatch = 0.10              # default here 0.10 (the robot's own default is 0)
//! bus = "slcan"                # or "dynamixel": the same plant behind three X-series servos
//! fifo_priority = 90           # its threads: above the loop's when permitted (0: SCHED_OTHER)
//! output_queue = 1024          # answers waiting for their due time; beyond it the oldest is dropped
//! [virtual_robot.feet]         # contact = "rolling" (default), "tip" or "count"; heel, toe, tip_angle
//! [virtual_robot.faults]       # seeded fault injection (virtual_robot::faults)
//! ```
//!
//! Exit status: 0 after a normal stop (duration, Ctrl-C or SIGTERM), 1 after a safety or bus stop
//! or a log that could not be written, 2 for a bad configuration or a device that cannot be
//! opened — in which case no motor was enabled. Every configuration is built and checked
//! ([`AppConfig::plan`]) before any device opens or the virtual robot starts.

mod cli;
mod config;
mod error;
mod status;
mod summary;
mod wiring;

use std::io::{IsTerminal as _, Write as _};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicUsize};
use std::sync::Arc;

use clap::Parser;

use crate::hwlog::{report_json, LogStats};
use crate::runner::LoopReport;
use crate::virtual_robot::Truth;

pub use cli::Cli;
pub use config::{
    AppConfig, BusConfig, BusKind, BusPlan, MotorEntry, Plan, RealtimeConfig, VirtualDrivers,
    DEFAULT_MISMATCH,
};
pub use error::SetupError;
pub use summary::summary;

/// Everything a finished run produced.
pub struct Outcome {
    /// The loop's report.
    pub report: LoopReport,
    /// The log, if one was written (or its error).
    pub log: Option<Result<LogStats, String>>,
    /// The virtual robot's ground truth at the end, when it was the robot.
    pub truth: Option<Truth>,
    /// The virtual robot's threads were refused their real-time priority (it can then be
    /// starved like the loop; the message says so).
    pub robot_rt_warning: Option<String>,
}

/// Runs the controller as configured, until the duration, Ctrl-C (`stop`) or a fault.
///
/// # Errors
/// [`SetupError`] for a bad configuration or a device that cannot be opened; no motor has been
/// enabled then.
pub fn execute(cfg: &AppConfig, stop: Arc<AtomicBool>) -> Result<Outcome, SetupError> {
    wiring::run(cfg.plan()?, &stop, None, false, None)
}

/// `ecc-controller`'s `main`.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let mut cfg = match &cli.config {
        Some(p) => match AppConfig::load(p) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("ecc-controller: {e}");
                eprintln!("ecc-controller: no motor was enabled");
                return ExitCode::from(2);
            }
        },
        None => AppConfig::default(),
    };
    cfg.apply(&cli);
    // The live status line on a terminal only: a log file or a pipe gets the summary alone.
    let status = !cli.no_status && std::io::stderr().is_terminal();
    let stop = Arc::new(AtomicBool::new(false));
    // Which signal it was, so that SIGTERM is not reported as Ctrl-C.
    let signal = Arc::new(AtomicUsize::new(0));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        let registered = signal_hook::flag::register_usize(sig, Arc::clone(&signal), sig as usize)
            .and_then(|_| signal_hook::flag::register(sig, Arc::clone(&stop)));
        if let Err(e) = registered {
            eprintln!("ecc-controller: cannot install the Ctrl-C handler ({e}); refusing to drive motors");
            return ExitCode::from(2);
        }
    }
    let out = match cfg
        .plan()
        .and_then(|plan| wiring::run(plan, &stop, Some(&signal), status, cli.live.as_deref()))
    {
        Ok(o) => o,
        Err(e) => {
            eprintln!("ecc-controller: {e}");
            eprintln!("ecc-controller: no motor was enabled");
            return ExitCode::from(2);
        }
    };
    if cli.json {
        let dropped = match &out.log {
            Some(Ok(l)) => l.dropped,
            _ => 0,
        };
        println!("{}", report_json(&out.report, dropped));
    } else {
        print!("{}", summary(&out));
    }
    let _ = std::io::stdout().flush();
    // A log that could not be written is a failure too.
    if out.report.stop.is_normal() && out.report.disable_error.is_none() && !matches!(out.log, Some(Err(_))) {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}
