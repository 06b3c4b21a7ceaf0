//! The command line of `ecc-controller` and how it overrides the configuration file.

use std::path::PathBuf;

use clap::Parser;

use super::config::{AppConfig, BusKind};

/// Command line of `ecc-controller`.
#[derive(Debug, Parser)]
#[command(
    name = "ecc-controller",
    version,
    about = "The 1 ms ECC walking controller (Asano et al. 2007, §5): VIM model following of ECC with ZMP \
             manipulation. Without arguments it walks a virtual robot."
)]
pub struct Cli {
    /// Configuration file (TOML; see the module docs / README).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// SLCAN adapter's serial port (hardware), e.g. /dev/ttyACM0.
    #[arg(long, value_name = "PATH", conflicts_with = "can")]
    pub port: Option<String>,
    /// SocketCAN interface (hardware), e.g. can0.
    #[arg(long, value_name = "IFACE")]
    pub can: Option<String>,
    /// The bus behind `--port`: an SLCAN adapter (default) or DYNAMIXEL servos.
    #[arg(long, value_enum, value_name = "KIND")]
    pub bus: Option<BusKind>,
    /// DYNAMIXEL baud rate.
    #[arg(long, value_name = "BAUD")]
    pub baud: Option<u32>,
    /// How long to walk, s.
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// MCAP log path (default ecc-controller.mcap in the current directory).
    #[arg(long, value_name = "FILE", conflicts_with = "no_log")]
    pub log: Option<PathBuf>,
    /// Write no log.
    #[arg(long)]
    pub no_log: bool,
    /// Virtual robot: model mismatch as a fraction (0.1 = masses +10 %, lengths -10 %).
    #[arg(long, value_name = "P")]
    pub mismatch: Option<f64>,
    /// The loop thread's SCHED_FIFO priority (1-99; default 80, or the configuration's).
    #[arg(long, value_name = "N", conflicts_with = "no_rt")]
    pub rt_priority: Option<i32>,
    /// Pin the loop to this CPU.
    #[arg(long, value_name = "N")]
    pub cpu: Option<usize>,
    /// Lock memory (mlockall; on by default, kept for older command lines).
    #[arg(long, conflicts_with = "no_rt")]
    pub mlockall: bool,
    /// Ask for no real-time scheduling and no locked memory (SCHED_FIFO and mlockall are asked
    /// for by default, and a refusal only warns).
    #[arg(long)]
    pub no_rt: bool,
    /// Print the summary as JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// No live status line on stderr (it is drawn only when stderr is a terminal anyway).
    #[arg(long)]
    pub no_status: bool,
    /// Serve the log's channels live to Foxglove (Open connection -> Foxglove WebSocket) on
    /// ADDR, HOST:PORT (default 127.0.0.1:8765; port 0 picks a free one).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    pub live: Option<String>,
}

impl AppConfig {
    /// Applies the command line over the file.
    pub fn apply(&mut self, cli: &Cli) {
        if let Some(k) = cli.bus {
            self.bus.kind = k;
        }
        if let Some(p) = &cli.port {
            if !matches!(self.bus.kind, BusKind::Slcan | BusKind::Dynamixel) {
                self.bus.kind = BusKind::Slcan;
            }
            self.bus.port = Some(p.clone());
        }
        if let Some(b) = cli.baud {
            self.bus.baud = b;
        }
        if let Some(c) = &cli.can {
            self.bus.kind = BusKind::Socketcan;
            self.bus.interface = Some(c.clone());
        }
        if let Some(d) = cli.duration {
            self.duration = d;
        }
        if let Some(l) = &cli.log {
            self.log = Some(l.clone());
        }
        if cli.mismatch.is_some() {
            self.mismatch = cli.mismatch;
        }
        if let Some(p) = cli.rt_priority {
            self.realtime.fifo_priority = p;
        }
        if cli.cpu.is_some() {
            self.realtime.cpu = cli.cpu;
        }
        self.realtime.mlockall |= cli.mlockall;
        if cli.no_rt {
            self.realtime.enabled = false;
        }
        self.no_log |= cli.no_log;
    }
}
