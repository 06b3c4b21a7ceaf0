//! Output helpers of the command line: path checks before long computations (by the rule of
//! [`ecc_sim::output`]), whole-file outputs, progress indicators and table cells.

use super::CliError;
use ecc_sim::output::{check_distinct, OutputFile, OutputPath};
use ecc_sim::run::Progress;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressState, ProgressStyle};
use std::io::{self, IsTerminal};
use std::path::Path;
use std::time::{Duration, Instant};

/// An output path checked by the rule of [`ecc_sim::output`] (before any computation).
///
/// # Errors
/// [`CliError::Output`] naming the path and the reason.
pub fn check_output(path: &Path) -> Result<OutputPath, CliError> {
    OutputPath::check(path).map_err(CliError::from)
}

/// Refuses two outputs of one command on the same file.
///
/// # Errors
/// [`CliError::Output`] naming the second path.
pub fn check_distinct_outputs(outputs: &[(Option<&OutputPath>, &str)]) -> Result<(), CliError> {
    let given: Vec<(&OutputPath, &str)> = outputs
        .iter()
        .filter_map(|(o, what)| o.map(|o| (o, *what)))
        .collect();
    check_distinct(&given).map_err(CliError::from)
}

/// Writes a whole (small) file through the rule of [`ecc_sim::output`]: `body` writes into it,
/// then it is committed (renamed over the path, or flushed to a device or FIFO).
///
/// # Errors
/// [`CliError::Output`] naming the path.
pub fn write_output<F>(out: &OutputPath, body: F) -> Result<(), CliError>
where
    F: FnOnce(&mut OutputFile) -> io::Result<()>,
{
    let mut f = out
        .create_interruptible(&mut super::interrupt::interrupted)
        .map_err(CliError::from)?;
    body(&mut f).map_err(|e| CliError::Output {
        path: out.path().to_path_buf(),
        message: e.to_string(),
    })?;
    f.commit().map_err(CliError::from)
}

/// Whether progress indicators may be drawn: not `--quiet` and stderr is a terminal.
pub fn progress_enabled(quiet: bool) -> bool {
    !quiet && io::stderr().is_terminal()
}

/// A spinner with elapsed time on stderr for a computation without intermediate progress, or a
/// hidden one.
pub fn spinner(enabled: bool, message: String) -> ProgressBar {
    if !enabled {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
    let style = ProgressStyle::with_template("{spinner} {msg} [{elapsed}]")
        .unwrap_or_else(|_| ProgressStyle::default_spinner());
    pb.set_style(style);
    pb.set_message(message);
    pb.enable_steady_tick(Duration::from_millis(100));
    pb
}

/// A bar over `len` items on stderr, or a hidden one.
pub fn bar(enabled: bool, len: u64, message: String) -> ProgressBar {
    if !enabled {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr());
    let style = ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} [{elapsed} < {eta}]")
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
    pb.set_style(style);
    pb.set_message(message);
    pb.enable_steady_tick(Duration::from_millis(200));
    pb
}

/// Wall time a run must take before its progress bar appears: shorter runs finish without
/// flashing a bar.
pub const PROGRESS_DELAY: Duration = Duration::from_millis(400);

/// A bar of simulated time against the run's duration on stderr, fed by
/// [`ecc_sim::run::simulate_with_progress`]. It stays hidden until the run has taken
/// [`PROGRESS_DELAY`] of wall time, and for good when `enabled` is false (`--quiet`, or stderr not
/// a terminal).
pub struct SimProgress {
    pb: ProgressBar,
    enabled: bool,
    started: Instant,
    message: String,
    /// Steps completed and their summed length, m (for the message's steps and speed).
    walked: std::cell::Cell<(u32, f64)>,
}

impl SimProgress {
    /// A hidden bar over `duration` simulated seconds (counted in milliseconds).
    pub fn new(enabled: bool, duration: f64, message: String) -> Self {
        let pb = ProgressBar::hidden();
        pb.set_length((duration * 1e3).ceil().max(1.0) as u64);
        let seconds = |state: &ProgressState, w: &mut dyn std::fmt::Write| {
            let total = state.len().unwrap_or(0) as f64 * 1e-3;
            let _ = write!(w, "{:.1}/{:.1} s", state.pos() as f64 * 1e-3, total);
        };
        let style = ProgressStyle::with_template("{msg} [{bar:30}] {simulated} [{elapsed} < {eta}]")
            .map(|s| s.with_key("simulated", seconds))
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> ");
        pb.set_style(style);
        pb.set_message(message.clone());
        Self {
            pb,
            enabled,
            started: Instant::now(),
            message,
            walked: std::cell::Cell::new((0, 0.0)),
        }
    }

    /// A step of `length` m completed at simulated time `t_end`: the message shows the steps so
    /// far and the mean speed.
    pub fn step(&self, t_end: f64, length: f64) {
        let (n, d) = self.walked.get();
        let (n, d) = (n + 1, d + length);
        self.walked.set((n, d));
        if self.enabled {
            let speed = if t_end > 0.0 { d / t_end } else { 0.0 };
            self.pb
                .set_message(format!("{}: {n} steps, {speed:.3} m/s", self.message));
        }
    }

    /// Moves the bar to `p.t`; draws it from the first report after [`PROGRESS_DELAY`].
    pub fn update(&self, p: &Progress) {
        if self.enabled && self.pb.is_hidden() && self.started.elapsed() >= PROGRESS_DELAY {
            self.pb.set_draw_target(ProgressDrawTarget::stderr());
        }
        self.pb.set_position((p.t * 1e3) as u64);
    }

    /// Runs `f` with the bar hidden (to print a line under it).
    pub fn suspend<R>(&self, f: impl FnOnce() -> R) -> R {
        self.pb.suspend(f)
    }

    /// Removes the bar.
    pub fn finish(&self) {
        self.pb.finish_and_clear();
    }
}

/// A table cell: `v` with `prec` decimals (no sign on a value that rounds to zero), `-` when not
/// finite.
pub fn cell(v: f64, prec: usize) -> String {
    if !v.is_finite() {
        return "-".into();
    }
    let s = format!("{v:.prec$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.bytes().all(|b| b == b'0' || b == b'.') => rest.to_string(),
        _ => s,
    }
}

pub use ecc_sim::record::csv_num;

/// A number for messages: as typed for ordinary magnitudes (`3000`, `0.001`), in exponent form
/// for huge or tiny ones (`1e308`, not a 309-digit number; `1e-300`).
pub fn fmt_float(v: f64) -> String {
    ecc_core::error::Num(v).to_string()
}
