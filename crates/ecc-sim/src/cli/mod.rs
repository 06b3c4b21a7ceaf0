//! The `ecc-sim` command line: argument definitions, the error type and exit codes, and the
//! helpers shared by the commands.
//!
//! | module | command |
//! |---|---|
//! | [`run`] | `ecc-sim run`: simulate, per-step table, MCAP log, CSV time series |
//! | [`limit_cycle`] | `ecc-sim fixed-point` and `ecc-sim sweep`: Poincaré analysis |
//! | [`analysis`] | `ecc-sim bifurcation`, `basin`, `mfpt`, `design-map`: analyses on every core |
//! | [`output`] | table formatting, output-path checks, atomic CSV files, progress indicators |
//!
//! Exit codes: 0 for a completed command — a fall is a result and is printed, not an error;
//! 1 when `fixed-point` finds no fixed point; 2 for bad input (unknown scenario, invalid TOML
//! file, invalid option value, unwritable output path), with one `error: ...` line on stderr.

mod analysis;
mod interrupt;
mod kneed;
mod limit_cycle;
mod output;
mod run;
mod walker;

use clap::{Args, Parser, Subcommand};
use ecc_core::error::ParamError;
use ecc_sim::log::LogError;
use ecc_sim::scenario::{AnyScenario, Scenario, ScenarioError, NAMED};
use std::fmt;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

const AFTER_HELP: &str = "\
Scenarios: the paper's cases by name (see `ecc-sim list`) or a path to a TOML scenario file.

Exit status:
  0  the command completed. A walker that falls is a result, not an error: `run` prints the
     outcome (`fell at t = ... s: ...`) and still exits 0; `sweep` prints the values without a
     fixed point as rows of their own.
  1  `fixed-point` found no fixed point (Newton did not converge or the walker does not return).
  2  bad input: unknown scenario, invalid scenario file (unknown key, wrong type, value out of
     range), invalid option, or an output path that cannot be written (a directory, a missing
     directory, the same file for two outputs). One line `error: ...` on stderr names the
     problem; no output file is left behind.
  130, 143  stopped by Ctrl-C (SIGINT) or SIGTERM within milliseconds: one line
     `ecc-sim: interrupted by ...` says where and what was kept; temporary files are removed and
     existing files are left as they were.

Output paths (--out, --csv): a new name or a regular file is written atomically (a hidden
temporary file renamed over it when complete); a character device or FIFO (/dev/null, a pipe)
is written through, never replaced.";

/// Simulate the compass-like biped of Asano et al. (2007) under Energy Constraint Control.
#[derive(Debug, Parser)]
#[command(name = "ecc-sim", version, after_help = AFTER_HELP)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Simulate a scenario: per-step table, outcome, MCAP log (and optionally a CSV time series).
    #[command(after_help = AFTER_HELP)]
    Run(RunArgs),
    /// Find the gait's limit cycle (fixed point of the Poincaré map) and its stability.
    #[command(name = "fixed-point", after_help = AFTER_HELP)]
    FixedPoint(FixedPointArgs),
    /// Follow the fixed point while one parameter varies (continuation), with its stability.
    #[command(after_help = AFTER_HELP)]
    Sweep(SweepArgs),
    /// Bifurcation diagram over one parameter: the period of the gait per value, every period
    /// doubling located and confirmed by its multiplier crossing -1 (CSV + PNG).
    #[command(after_help = AFTER_HELP)]
    Bifurcation(analysis::BifurcationArgs),
    /// Basin of attraction of the gait on a grid of post-impact states (CSV + PNG).
    #[command(after_help = AFTER_HELP)]
    Basin(analysis::BasinArgs),
    /// Mean first-passage time (steps to a fall) on rough ground, per slope roughness, for one
    /// or more scenarios side by side (CSV + PNG).
    #[command(after_help = AFTER_HELP)]
    Mfpt(analysis::MfptArgs),
    /// Design map over two parameters: speed, period, stability, torques, ZMP range, cost of
    /// transport, MFPT (CSV + PNG).
    #[command(name = "design-map", after_help = AFTER_HELP)]
    DesignMap(analysis::DesignArgs),
    /// List the named scenarios.
    List,
}

/// `ecc-sim run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// A named scenario (fig3, fig5, fig6, fig7, fig9) or a TOML scenario file.
    pub scenario: String,
    /// Where to write the MCAP log (default: `<scenario>.mcap` in the current directory).
    #[arg(long, value_name = "PATH", conflicts_with = "no_log")]
    pub out: Option<PathBuf>,
    /// Also write the time series as CSV (columns t, theta1, theta2, dtheta1, dtheta2, u1, u2,
    /// E, E_phi, zmp, R_n, R_t, mode, status, step, foot_x, foot_y; SI units, rad).
    #[arg(long, value_name = "PATH")]
    pub csv: Option<PathBuf>,
    /// Simulated time in seconds (overrides the scenario's `sim.duration`).
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Integration step in seconds (overrides the scenario's `sim.h`).
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub h: Option<f64>,
    /// Do not write the MCAP log.
    #[arg(long)]
    pub no_log: bool,
    /// No progress indicator (it is also hidden when stderr is not a terminal).
    #[arg(long, short)]
    pub quiet: bool,
    /// Play the run live to Foxglove (Open connection -> Foxglove WebSocket) on ADDR, HOST:PORT
    /// (default 127.0.0.1:8765; port 0 picks a free one): the log's channels, in real time or
    /// at `--speed`.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    pub live: Option<String>,
    /// With `--live`: simulated seconds per second of wall time (default 1, real time).
    #[arg(
        long,
        value_name = "X",
        default_value_t = 1.0,
        requires = "live",
        allow_negative_numbers = true
    )]
    pub speed: f64,
}

/// Settings of the Poincaré analysis shared by `fixed-point` and `sweep`.
#[derive(Debug, Args, Clone)]
pub struct PoincareArgs {
    /// Integration step in seconds (overrides the scenario's `sim.h`).
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub h: Option<f64>,
    /// Steps walked from the scenario's initial state to make Newton's first guess.
    #[arg(long, value_name = "N", default_value_t = 10)]
    pub warmup: u32,
    /// Finite-difference step of the Jacobian (rad, rad/s).
    #[arg(long, value_name = "D", default_value_t = 1e-6, allow_negative_numbers = true)]
    pub fd_step: f64,
    /// Newton tolerance on |F(x) - x|.
    #[arg(
        long,
        value_name = "TOL",
        default_value_t = 1e-11,
        allow_negative_numbers = true
    )]
    pub tol: f64,
    /// Newton iterations at most.
    #[arg(long, value_name = "N", default_value_t = 30)]
    pub max_iter: u32,
    /// Shortest step (m) for a fixed point to count as a walking gait in the verdict (shorter:
    /// a degenerate fixed point, e.g. a walker creeping to rest).
    #[arg(long, value_name = "M", default_value_t = ecc_sim::poincare::GaitCriteria::MIN_STEP_LENGTH, allow_negative_numbers = true)]
    pub min_step_length: f64,
    /// Slowest mean speed (m/s) for a fixed point to count as a walking gait in the verdict.
    #[arg(long, value_name = "V", default_value_t = ecc_sim::poincare::GaitCriteria::MIN_SPEED, allow_negative_numbers = true)]
    pub min_speed: f64,
    /// No progress indicator (it is also hidden when stderr is not a terminal).
    #[arg(long, short)]
    pub quiet: bool,
}

/// `ecc-sim fixed-point`.
#[derive(Debug, Args)]
pub struct FixedPointArgs {
    /// A named scenario or a TOML scenario file.
    pub scenario: String,
    #[command(flatten)]
    pub poincare: PoincareArgs,
}

/// `ecc-sim sweep`.
#[derive(Debug, Args)]
pub struct SweepArgs {
    /// A named scenario or a TOML scenario file.
    pub scenario: String,
    /// The parameter to vary: a controller gain (lambda, mu, zeta, e0, lambda_etc, e_star,
    /// u_plus, u_minus, psi, t_switch, phi_virtual) or a model parameter (m_h, m, a, b, l, g, phi).
    #[arg(long, value_name = "NAME")]
    pub param: String,
    /// First value.
    #[arg(long, value_name = "X", allow_negative_numbers = true)]
    pub from: f64,
    /// Last value.
    #[arg(long, value_name = "X", allow_negative_numbers = true)]
    pub to: f64,
    /// Number of values, evenly spaced from `--from` to `--to` inclusive.
    #[arg(long, value_name = "N", default_value_t = 11)]
    pub steps: u32,
    /// Also write the table as CSV.
    #[arg(long, value_name = "PATH")]
    pub csv: Option<PathBuf>,
    #[command(flatten)]
    pub poincare: PoincareArgs,
}

/// Why a command failed. Every variant prints as one line.
#[derive(Debug)]
pub enum CliError {
    /// The scenario could not be loaded.
    Scenario {
        /// The name or path given.
        arg: String,
        /// Why.
        err: ScenarioError,
    },
    /// An option's value is invalid.
    Option {
        /// The option, as typed (`--duration`).
        option: &'static str,
        /// What is wrong.
        message: String,
    },
    /// An option value rejected by the simulator's checks.
    Param {
        /// Where the value came from (`--duration` or the scenario's `sim.h`).
        context: &'static str,
        /// The error.
        err: ParamError,
    },
    /// An output file cannot be written.
    Output {
        /// The path.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// The MCAP log could not be written.
    Log(LogError),
    /// A signal stopped the command (exit status 130 for SIGINT, 143 for SIGTERM).
    Interrupted {
        /// Which.
        signal: interrupt::Signal,
        /// Where it stopped and what was kept, in words.
        message: String,
    },
    /// No fixed point was found (exit code 1).
    NoFixedPoint {
        /// The scenario.
        scenario: String,
        /// Why, in words (the walker's [`ecc_sim::poincare::MapError`]).
        err: String,
    },
}

impl CliError {
    /// The process exit code for this error.
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::NoFixedPoint { .. } => 1,
            CliError::Interrupted { signal, .. } => signal.exit_code(),
            _ => 2,
        }
    }
}

/// Joins a multi-line message (TOML errors quote the offending line with a caret) into one line,
/// dropping the quoted source snippet.
pub fn one_line(s: &str) -> String {
    let is_snippet = |l: &str| {
        let t = l.trim_start();
        t.starts_with('|')
            || t.split_once(" |")
                .is_some_and(|(n, _)| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
    };
    s.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !is_snippet(l))
        .collect::<Vec<_>>()
        .join(": ")
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CliError::Scenario { arg, err } => match err {
                ScenarioError::Parse(m) => {
                    write!(f, "invalid scenario file `{arg}`: {}", one_line(m))
                }
                ScenarioError::Invalid { field, message } if Scenario::named(arg).is_none() => {
                    write!(
                        f,
                        "invalid scenario file `{arg}`: `{field}`: {}",
                        one_line(message)
                    )
                }
                other => f.write_str(&one_line(&other.to_string())),
            },
            CliError::Option { option, message } => write!(f, "invalid `{option}`: {message}"),
            CliError::Param { context, err } => write!(f, "invalid {context}: {err}"),
            CliError::Output { path, message } => {
                write!(f, "cannot write `{}`: {}", path.display(), one_line(message))
            }
            CliError::Log(e) => f.write_str(&one_line(&e.to_string())),
            CliError::Interrupted { signal, message } => {
                write!(f, "interrupted by {}: {message}", signal.describe())
            }
            CliError::NoFixedPoint { scenario, err } => {
                write!(f, "no fixed point for `{scenario}`: {}", one_line(err))
            }
        }
    }
}

impl From<ecc_sim::output::OutputError> for CliError {
    fn from(e: ecc_sim::output::OutputError) -> Self {
        use ecc_sim::output::OutputError as O;
        let path = e.path().to_path_buf();
        let message = match e {
            O::NoFileName { .. } => "it does not end in a file name".to_owned(),
            O::Refused { reason, .. } => reason,
            O::SameFile { first, second, .. } => {
                format!("it is given for both {first} and {second}; each output needs its own file")
            }
            O::Io { op, source, .. } => format!("cannot {op} it: {source}"),
        };
        CliError::Output { path, message }
    }
}

impl From<LogError> for CliError {
    fn from(e: LogError) -> Self {
        CliError::Log(e)
    }
}

/// A built-in scenario of either walker or a scenario file of either walker
/// ([`AnyScenario::load`]).
pub fn load_any(name_or_path: &str) -> Result<AnyScenario, CliError> {
    AnyScenario::load(name_or_path).map_err(|err| CliError::Scenario {
        arg: name_or_path.into(),
        err,
    })
}

/// Parses the arguments, runs the command and maps errors to `error: ...` and the exit code.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    // Every long computation polls the flag the handlers set.
    interrupt::install();
    let mut stdout = std::io::stdout().lock();
    let result = match cli.command {
        Command::Run(a) => run::run(&a, &mut stdout),
        Command::FixedPoint(a) => limit_cycle::fixed_point(&a, &mut stdout),
        Command::Sweep(a) => limit_cycle::sweep(&a, &mut stdout),
        Command::Bifurcation(a) => analysis::bifurcation(&a, &mut stdout),
        Command::Basin(a) => analysis::basin(&a, &mut stdout),
        Command::Mfpt(a) => analysis::mfpt(&a, &mut stdout),
        Command::DesignMap(a) => analysis::design_map(&a, &mut stdout),
        Command::List => list(&mut stdout),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let _ = stdout.flush();
            match e {
                // Not an error of the input: the user asked to stop.
                CliError::Interrupted { .. } => eprintln!("ecc-sim: {e}"),
                _ => eprintln!("error: {e}"),
            }
            ExitCode::from(e.exit_code())
        }
    }
}

/// Writes to stdout, ignoring a closed pipe (`ecc-sim run fig7 | head`).
macro_rules! out {
    ($w:expr, $($arg:tt)*) => {
        { let _ = writeln!($w, $($arg)*); }
    };
}
pub(crate) use out;

fn list(w: &mut impl Write) -> Result<(), CliError> {
    out!(w, "Named scenarios (Table 1 machine unless said otherwise):");
    for name in NAMED {
        if let Some(s) = Scenario::named(name) {
            out!(w, "  {name:<6} {:<16} {}", s.controller.name(), s.description);
        }
    }
    for name in ecc_sim::kneed::NAMED {
        if let Some(s) = ecc_sim::kneed::KneedScenario::named(name) {
            out!(w, "  {name:<6} {:<16} {}", "KneedEcc", s.description);
        }
    }
    out!(w, "");
    out!(
        w,
        "Or pass a TOML scenario file of either walker (format: docs/scenarios.md, Scenario files)."
    );
    Ok(())
}
