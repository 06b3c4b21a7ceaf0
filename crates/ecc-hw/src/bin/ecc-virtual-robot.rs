//! `ecc-virtual-robot`: the compass-gait robot in real time behind an SLCAN adapter on a pty.
//!
//! Prints the pty's path as the first line of stdout (flushed at once, so a script can read it
//! and point the controller's `--port` there), runs until Ctrl-C, SIGTERM or `--duration`, then
//! prints the ground-truth summary. Status lines go to stderr.
//!
//! ```text
//! ecc-virtual-robot --mismatch 0.1 --duration 30
//! ecc-virtual-robot --config robot.toml --velocity-noise 0.02 --seed 3
//! ```

use std::error::Error;
use std::io::{self, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Parser;
use ecc_hw::virtual_robot::{VirtualRobot, VirtualRobotConfig};
use nix::sys::signal::{SigSet, Signal};
use nix::sys::signalfd::{SfdFlags, SignalFd};

/// The compass-gait robot of Asano et al. (2007), simulated in real time, answering as three
/// MIT-mode motors (hip, ankle A, ankle B) behind an SLCAN adapter on a pseudo-terminal.
///
/// Options override the configuration file; see `ecc_hw::virtual_robot::config` for every key.
#[derive(Debug, Parser)]
#[command(name = "ecc-virtual-robot", version)]
struct Args {
    /// TOML configuration file.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Model mismatch: the plant's parameters off Table 1 by this fraction.
    #[arg(long, value_name = "P")]
    mismatch: Option<f64>,
    /// Random per-parameter mismatch with this seed (instead of the fixed pattern).
    #[arg(long, value_name = "SEED")]
    mismatch_seed: Option<u64>,
    /// Slope phi, rad (> 0 downhill).
    #[arg(long, value_name = "RAD", allow_negative_numbers = true)]
    slope: Option<f64>,
    /// Plant substep, s.
    #[arg(long, value_name = "S")]
    h: Option<f64>,
    /// Reply latency, µs.
    #[arg(long, value_name = "US")]
    latency_us: Option<u64>,
    /// Std dev of the velocity noise, rad/s.
    #[arg(long, value_name = "RAD_S")]
    velocity_noise: Option<f64>,
    /// Seed of the velocity noise.
    #[arg(long)]
    seed: Option<u64>,
    /// Encoder counts per revolution (0: exact).
    #[arg(long, value_name = "N")]
    counts_per_rev: Option<u32>,
    /// Motor torque limit, N m.
    #[arg(long, value_name = "NM")]
    torque_limit: Option<f64>,
    /// Answers that may wait for their due time at once; beyond it the oldest is dropped and
    /// counted (a host flooding the port costs answers, never memory).
    #[arg(long, value_name = "N")]
    output_queue: Option<usize>,
    /// Stop after this many seconds (default: run until Ctrl-C).
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// Seconds between status lines on stderr (0: none).
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    status_every: f64,
}

impl Args {
    fn config(&self) -> Result<VirtualRobotConfig, Box<dyn Error>> {
        let mut cfg = match &self.config {
            Some(path) => VirtualRobotConfig::from_file(path)?,
            None => VirtualRobotConfig::default(),
        };
        if let Some(p) = self.mismatch {
            cfg.mismatch = p;
        }
        if self.mismatch_seed.is_some() {
            cfg.mismatch_seed = self.mismatch_seed;
        }
        if let Some(phi) = self.slope {
            cfg.slope = phi;
        }
        if let Some(h) = self.h {
            cfg.h = h;
        }
        if let Some(us) = self.latency_us {
            cfg.motors.reply_latency_us = us;
        }
        if let Some(s) = self.velocity_noise {
            cfg.motors.velocity_noise = s;
        }
        if let Some(seed) = self.seed {
            cfg.motors.seed = seed;
        }
        if let Some(n) = self.counts_per_rev {
            cfg.motors.counts_per_rev = n;
        }
        if let Some(t) = self.torque_limit {
            cfg.motors.torque_limit = t;
        }
        if let Some(n) = self.output_queue {
            cfg.output_queue = n;
        }
        cfg.validate()?;
        Ok(cfg)
    }
}

fn run(args: &Args) -> Result<(), Box<dyn Error>> {
    let cfg = args.config()?;
    if let Some(d) = args.duration {
        if !(d.is_finite() && d >= 0.0) {
            return Err(format!("--duration {d}: must be a non-negative number of seconds").into());
        }
    }
    // Ctrl-C and SIGTERM are blocked here, before the robot's threads exist (they inherit the
    // mask), and read from a signalfd: the main thread alone decides to stop, and the handle's
    // stop joins every thread before the summary is printed.
    let mut mask = SigSet::empty();
    mask.add(Signal::SIGINT);
    mask.add(Signal::SIGTERM);
    mask.thread_block()?;
    let signals = SignalFd::with_flags(&mask, SfdFlags::SFD_NONBLOCK)?;

    let robot = VirtualRobot::spawn(cfg)?;
    match robot.realtime() {
        Ok(Some(p)) => eprintln!("ecc-virtual-robot: threads on SCHED_FIFO {p}"),
        Ok(None) => {}
        Err(w) => eprintln!("ecc-virtual-robot: warning: {w}"),
    }
    {
        let mut out = io::stdout().lock();
        writeln!(out, "{}", robot.path().display())?;
        out.flush()?;
    }
    let start = Instant::now();
    let mut next_status = args.status_every;
    let reason = loop {
        std::thread::sleep(Duration::from_millis(20));
        if let Some(sig) = signals.read_signal()? {
            break format!("signal {}", sig.ssi_signo);
        }
        let elapsed = start.elapsed().as_secs_f64();
        if args.duration.is_some_and(|d| elapsed >= d) {
            break "duration reached".to_string();
        }
        if args.status_every > 0.0 && elapsed >= next_status {
            next_status += args.status_every;
            let t = robot.truth();
            let state = match (t.released, t.outcome) {
                (false, _) => "held".to_string(),
                (true, None) => "walking".to_string(),
                (true, Some(o)) => o.to_string(),
            };
            eprintln!(
                "[{elapsed:7.2} s] {state}: t {:.2} s, {} steps, {:.3} m, {} commands, {} replies, {} answers dropped",
                t.t, t.steps, t.distance, t.device.commands, t.device.replies, t.io.queue_dropped
            );
        }
    };
    let truth = robot.stop();
    let mut out = io::stdout().lock();
    writeln!(out, "stopped: {reason}")?;
    writeln!(out, "{truth}")?;
    out.flush()?;
    Ok(())
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("ecc-virtual-robot: {e}");
            ExitCode::FAILURE
        }
    }
}
