//! `ecc-sim run`: simulate a scenario, print the per-step table and the outcome, write the MCAP
//! log and optionally the time series as CSV.

use super::limit_cycle::option_error;
use super::output::{cell, check_distinct_outputs, check_output, fmt_float, progress_enabled, SimProgress};
use super::{interrupt, load_any, out, CliError, RunArgs};
use ecc_core::control::AnyController;
use ecc_core::model::compass::CompassModel;
use ecc_sim::log::live::{LiveRates, LiveServer};
use ecc_sim::log::{ChannelSpec, LogError, LogMeta, LogOptions, McapLogger, SampleRecord};
use ecc_sim::output::{OutputFile, OutputKind, OutputPath};
use ecc_sim::record::{CsvRow, StepEvent, StepSummary};
use ecc_sim::run::{run_observed, Flow, Progress, RunEnd, RunObserver, Sample};
use ecc_sim::scenario::{AnyScenario, Scenario};
use ecc_sim::SimConfig;
use std::io::{self, Cursor, Write};
use std::path::PathBuf;

/// The CSV header of the time series.
pub const CSV_HEADER: &str = <Sample as CsvRow>::CSV_HEADER;

/// The controller and its gains in words (for the header and the log's metadata), from its
/// gain table ([`ecc_sim::scenario::any_controller_text`]).
pub fn controller_text(c: &AnyController) -> String {
    ecc_sim::scenario::any_controller_text(c)
}

/// A file name made from a scenario name: anything but letters, digits, `-`, `_` and `.` becomes
/// `_`.
fn file_stem_of(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() || s.starts_with('.') {
        format!("scenario{s}")
    } else {
        s
    }
}

/// The command-line overrides applied to a scenario's integrator settings (of either walker),
/// and checked.
pub(super) fn configure_sim(a: &RunArgs, sim: &mut SimConfig) -> Result<(), CliError> {
    if let Some(d) = a.duration {
        sim.duration = d;
    }
    if let Some(h) = a.h {
        sim.h = h;
    }
    if sim.record_every == 0 && (!a.no_log || a.csv.is_some() || a.live.is_some()) {
        sim.record_every = 1;
    }
    if a.no_log && a.csv.is_none() && a.live.is_none() {
        // Nothing consumes the time series: the per-step summaries do not need it.
        sim.record_every = 0;
    }
    sim.validate().map_err(|err| {
        let option = match err.field {
            "duration" if a.duration.is_some() => "option `--duration`",
            "h" if a.h.is_some() => "option `--h`",
            _ => "simulation settings",
        };
        CliError::Param { context: option, err }
    })
}

/// What `run` streams to while simulating: the MCAP log, the CSV rows, the per-step table on
/// stdout, the progress bar, and the interrupt poll. Nothing of the run is kept but the last
/// step (for the summary line) and the counts.
struct Streams<'w, W: Write> {
    log: Option<McapLogger<OutputFile>>,
    csv: Option<OutputFile>,
    rows: u64,
    table: &'w mut W,
    model: CompassModel,
    bar: &'w SimProgress,
    last_step: Option<StepSummary>,
    failed: Option<CliError>,
}

impl<W: Write> Streams<'_, W> {
    fn fail(&mut self, e: CliError) -> Flow {
        self.failed.get_or_insert(e);
        Flow::Stop
    }
}

impl<W: Write> RunObserver for Streams<'_, W> {
    fn sample(&mut self, s: &Sample) -> Flow {
        // Writing a sample costs microseconds: 4096 of them between two progress reports would
        // be too long to answer Ctrl-C in; the flag is one relaxed load.
        if interrupt::interrupted() {
            return Flow::Stop;
        }
        if let Some(log) = &mut self.log {
            if let Err(e) = log.stream_sample(&SampleRecord::from(s)) {
                return self.fail(CliError::Log(e));
            }
        }
        if let Some(f) = &mut self.csv {
            if let Err(e) = write_csv_row(f, s) {
                let path = f.path().to_path_buf();
                return self.fail(CliError::Output {
                    path,
                    message: e.to_string(),
                });
            }
            self.rows += 1;
        }
        Flow::Continue
    }
    fn event(&mut self, e: &StepEvent) -> Flow {
        if let Some(log) = &mut self.log {
            log.stream_event(e);
        }
        Flow::Continue
    }
    fn step(&mut self, s: &StepSummary) -> Flow {
        if let Some(log) = &mut self.log {
            log.stream_step(s);
        }
        self.bar.step(s.t_start + s.period, s.length);
        let (table, model) = (&mut *self.table, &self.model);
        self.bar.suspend(|| print_step_row(table, model, s));
        self.last_step = Some(*s);
        Flow::Continue
    }
    fn progress(&mut self, p: &Progress) -> Flow {
        self.bar.update(p);
        if interrupt::interrupted() {
            Flow::Stop
        } else {
            Flow::Continue
        }
    }
}

/// `--live`: the server, started before the run, so that an address that cannot be served is an
/// error naming `--live` before anything is simulated or written; `channels` gives the log's
/// channels, declared before a viewer can connect (`live` module docs).
pub(super) fn live_server(
    a: &RunArgs,
    channels: impl FnOnce() -> Result<Vec<ChannelSpec>, LogError>,
) -> Result<Option<LiveServer>, CliError> {
    if !(a.speed.is_finite() && a.speed > 0.0) {
        return Err(option_error(
            "--speed",
            "a positive number of simulated seconds per second",
        ));
    }
    let Some(addr) = &a.live else {
        return Ok(None);
    };
    let s = LiveServer::start(addr, "ecc-sim", LiveRates::default(), &channels()?)
        .map_err(|e| option_error("--live", e.to_string()))?;
    eprintln!(
        "ecc-sim: live view on {}, {} s simulated per second (Foxglove: Open connection -> Foxglove WebSocket)",
        s.url(),
        a.speed
    );
    Ok(Some(s))
}

/// The log's path: `--out`, the scenario's name, or with `--no-log --live` the null device (the
/// live view serves the log's messages; nothing is kept).
pub(super) fn log_path(a: &RunArgs, name: &str) -> Option<PathBuf> {
    match (a.no_log, &a.live) {
        (true, None) => None,
        (true, Some(_)) => Some(PathBuf::from("/dev/null")),
        (false, _) => Some(
            a.out
                .clone()
                .unwrap_or_else(|| PathBuf::from(format!("{}.mcap", file_stem_of(name)))),
        ),
    }
}

/// `ecc-sim run`.
pub fn run(a: &RunArgs, w: &mut impl Write) -> Result<(), CliError> {
    let mut sc = match load_any(&a.scenario)? {
        AnyScenario::Kneed(k) => return super::kneed::run(a, w, k),
        AnyScenario::Compass(sc) => sc,
    };
    configure_sim(a, &mut sc.sim)?;
    // Decide the outputs first, so a bad path fails before a long run.
    let log_out = log_path(a, &sc.name).as_deref().map(check_output).transpose()?;
    let csv_out = a.csv.as_deref().map(check_output).transpose()?;
    check_distinct_outputs(&[(log_out.as_ref(), "--out"), (csv_out.as_ref(), "--csv")])?;
    // The channels of the log to come, from the same logger on a buffer.
    let live = live_server(a, || {
        let log = McapLogger::with_options(
            Cursor::new(Vec::new()),
            &log_meta(&sc),
            Some(&sc.model),
            LogOptions::default(),
        )?;
        Ok(log.channels())
    })?;

    print_header(w, &sc);
    print_steps_header(w);
    // Open the outputs (a FIFO waits here for its reader; Ctrl-C ends the wait).
    let log = match &log_out {
        Some(o) => {
            let f = o.create_interruptible(&mut interrupt::interrupted)?;
            let mut log = McapLogger::on_output(f, &log_meta(&sc), Some(&sc.model), LogOptions::default())?;
            if let Some(l) = &live {
                log.set_tee(l.tee(Some(a.speed), interrupt::interrupted));
            }
            Some(log)
        }
        None => None,
    };
    let csv = match &csv_out {
        Some(o) => {
            let mut f = o.create_interruptible(&mut interrupt::interrupted)?;
            writeln!(f, "{CSV_HEADER}").map_err(|e| CliError::Output {
                path: o.path().to_path_buf(),
                message: e.to_string(),
            })?;
            Some(f)
        }
        None => None,
    };

    // A bar of simulated time, drawn only once the run has taken more than a moment.
    let show = progress_enabled(a.quiet);
    let bar = SimProgress::new(show, sc.sim.duration, format!("simulating `{}`", sc.name));
    let started = std::time::Instant::now();
    let mut streams = Streams {
        log,
        csv,
        rows: 0,
        table: w,
        model: sc.model,
        bar: &bar,
        last_step: None,
        failed: None,
    };
    let end = run_observed(&sc.model, &sc.sim, sc.controller, &sc.x0, &mut streams);
    bar.finish();
    let end = end.map_err(|err| CliError::Param {
        context: "scenario",
        err,
    })?;
    let Streams {
        log,
        csv,
        rows,
        table: w,
        last_step,
        failed,
        ..
    } = streams;
    if let Some(e) = failed {
        // Dropping the outputs removes their temporary files.
        return Err(e);
    }
    if end.stopped {
        return Err(interrupted(
            &sc,
            &end,
            log,
            csv,
            log_out.as_ref(),
            csv_out.as_ref(),
        ));
    }
    if last_step.is_none() {
        out!(w, "   (no completed step)");
    }
    let wall = started.elapsed();
    print_summary(w, &sc, &end, last_step.as_ref(), wall);

    if let (Some(mut log), Some(o)) = (log, &log_out) {
        log.stream_end(end.t_final, &end.outcome, &end.x_final, end.rk4_steps)?;
        log.write_metadata("ecc.result", &[("outcome".to_owned(), end.outcome.to_string())])?;
        log.finish()?.commit()?;
        if !a.no_log {
            out!(w, "wrote log {}", o.path().display());
        }
    }
    if let Some(l) = live {
        l.stop();
    }
    if let (Some(f), Some(o)) = (csv, &csv_out) {
        f.commit()?;
        out!(w, "wrote time series {} ({} rows)", o.path().display(), rows);
    }
    Ok(())
}

/// What an interrupted compass run keeps ([`interrupted_run`]).
fn interrupted(
    sc: &Scenario,
    end: &RunEnd,
    log: Option<McapLogger<OutputFile>>,
    csv: Option<OutputFile>,
    log_out: Option<&OutputPath>,
    csv_out: Option<&OutputPath>,
) -> CliError {
    interrupted_run(
        Stopped {
            t_final: end.t_final,
            duration: sc.sim.duration,
            steps: end.heel_strikes,
        },
        (log, log_out),
        (csv, csv_out),
        |mut log, reason, desc| {
            let _ = log
                .stream_interrupted(end.t_final, reason, desc, &end.x_final, end.rk4_steps)
                .and_then(|()| log.finish())
                .map(|f| f.commit());
        },
    )
}

/// Where a streamed run stopped.
pub(super) struct Stopped {
    /// Simulated time at the stop, s.
    pub t_final: f64,
    /// The run's duration, s.
    pub duration: f64,
    /// Completed steps.
    pub steps: u32,
}

/// What an interrupted streaming run keeps, for every walker's `run`: a temporary file is
/// removed (the path keeps what it had); a device or FIFO has had the run so far, so its log
/// `L` is ended properly by `end_log(log, reason, description)` (an `interrupted` outcome, the
/// signal's code as the reason) and its CSV is flushed through. The error names the signal, where
/// the run stopped and what each output kept, in one line.
pub(super) fn interrupted_run<L>(
    at: Stopped,
    (log, log_out): (Option<L>, Option<&OutputPath>),
    (csv, csv_out): (Option<OutputFile>, Option<&OutputPath>),
    end_log: impl FnOnce(L, &'static str, &str),
) -> CliError {
    let signal = interrupt::received().unwrap_or(interrupt::Signal::Int);
    let where_ = format!(
        "stopped at t = {} s of {} s ({} steps)",
        fmt_float(at.t_final),
        fmt_float(at.duration),
        at.steps
    );
    let mut kept = Vec::new();
    for (out, what) in [(log_out, "log"), (csv_out, "time series")] {
        let Some(o) = out else { continue };
        let p = o.path().display();
        kept.push(match (o.kind(), o.path().exists()) {
            (OutputKind::WriteThrough, _) => format!("{what} `{p}` received the run up to the stop"),
            (OutputKind::Atomic, true) => format!("{what} `{p}` left as it was"),
            (OutputKind::Atomic, false) => format!("{what} `{p}` not created"),
        });
    }
    if let Some(log) = log {
        if log_out.is_some_and(|o| o.kind() == OutputKind::WriteThrough) {
            let desc = format!(
                "interrupted by {} at t = {} s",
                signal.describe(),
                fmt_float(at.t_final)
            );
            end_log(log, signal.code(), &desc);
        }
        // Otherwise dropped: the temporary file goes with it.
    }
    if let Some(f) = csv {
        if f.is_write_through() {
            let _ = f.commit();
        }
    }
    let message = if kept.is_empty() {
        format!("{where_}; nothing was written")
    } else {
        format!("{where_}; no temporary file left: {}", kept.join(", "))
    };
    CliError::Interrupted { signal, message }
}

fn print_summary(
    w: &mut impl Write,
    sc: &Scenario,
    end: &RunEnd,
    last: Option<&StepSummary>,
    wall: std::time::Duration,
) {
    out!(w, "");
    out!(w, "outcome: {}", end.outcome);
    out!(
        w,
        "simulated {:.3} s in {:.3} s ({} RK4 steps, {} events, {} samples recorded)",
        end.t_final,
        wall.as_secs_f64(),
        end.rk4_steps,
        end.events,
        end.samples
    );
    if let Some(last) = last {
        out!(
            w,
            "last step: period {:.4} s, length {:.4} m, speed {:.4} m/s, E just after impact {:.4} J",
            last.period,
            last.length,
            last.speed,
            sc.model.energy(&last.post_impact)
        );
    }
}

fn log_meta(sc: &Scenario) -> LogMeta {
    let x = &sc.x0;
    LogMeta::new(sc.name.clone(), controller_text(&sc.controller))
        .with_param("description", &sc.description)
        .with_param("law", sc.controller.name())
        .with_controller(&sc.controller)
        .with_param("duration_s", sc.sim.duration)
        .with_param("h_s", sc.sim.h)
        .with_param("record_every", sc.sim.record_every)
        .with_param("x0.theta", format!("[{}, {}]", x.theta[0], x.theta[1]))
        .with_param("x0.dtheta", format!("[{}, {}]", x.dtheta[0], x.dtheta[1]))
        .with_param("tool", concat!("ecc-sim ", env!("CARGO_PKG_VERSION")))
}

/// The scenario and controller lines every command's header starts with.
pub(crate) fn print_identity(w: &mut impl Write, sc: &Scenario) {
    let desc = if sc.description.is_empty() {
        String::new()
    } else {
        format!(" — {}", sc.description)
    };
    out!(w, "scenario:   {}{}", sc.name, desc);
    out!(w, "controller: {}", controller_text(&sc.controller));
}

fn print_header(w: &mut impl Write, sc: &Scenario) {
    let p = sc.model.params();
    print_identity(w, sc);
    out!(
        w,
        "model:      m_h = {} kg, m = {} kg, a = {} m, b = {} m, l = {} m, g = {} m/s^2, phi = {} rad",
        p.m_h,
        p.m,
        p.a,
        p.b,
        p.l,
        p.g,
        p.phi
    );
    out!(
        w,
        "x0:         theta = [{}, {}] rad, dtheta = [{}, {}] rad/s, E = {:.4} J",
        sc.x0.theta[0],
        sc.x0.theta[1],
        sc.x0.dtheta[0],
        sc.x0.dtheta[1],
        sc.model.energy(&sc.x0)
    );
    out!(
        w,
        "sim:        duration {} s, h = {} s{}",
        sc.sim.duration,
        sc.sim.h,
        sc.sim
            .max_steps
            .map(|m| format!(", at most {m} steps"))
            .unwrap_or_default()
    );
    out!(w, "");
}

/// The per-step table's header. Rows ([`print_step_row`]) come as the steps complete: `t` is
/// the time of the step's heel strike, `E_in` the work the actuators put in, `CoT` the cost of
/// transport, `E+` the energy just after the heel strike.
fn print_steps_header(w: &mut impl Write) {
    out!(
        w,
        "{:>4} {:>8} {:>8} {:>8} {:>8} {:>8} {:>7} {:>8} {:>8} {:>8} {:>8} {:>8}",
        "step",
        "t[s]",
        "period",
        "length",
        "speed",
        "E_in[J]",
        "CoT",
        "max|u1|",
        "max|u2|",
        "ZMP_min",
        "ZMP_max",
        "E+[J]"
    );
    out!(
        w,
        "{:>4} {:>8} {:>8} {:>8} {:>8} {:>8} {:>7} {:>8} {:>8} {:>8} {:>8} {:>8}",
        "",
        "",
        "[s]",
        "[m]",
        "[m/s]",
        "",
        "",
        "[N m]",
        "[N m]",
        "[m]",
        "[m]",
        ""
    );
}

/// One row of the per-step table.
fn print_step_row(w: &mut impl Write, model: &CompassModel, s: &StepSummary) {
    out!(
        w,
        "{:>4} {:>8} {:>8} {:>8} {:>8} {:>8} {:>7} {:>8} {:>8} {:>8} {:>8} {:>8}",
        s.index + 1,
        cell(s.t_start + s.period, 4),
        cell(s.period, 4),
        cell(s.length, 4),
        cell(s.speed, 4),
        cell(s.energy_input, 4),
        cell(s.cost_of_transport, 4),
        cell(s.max_abs_u1, 4),
        cell(s.max_abs_u2, 4),
        cell(s.zmp_range[0], 4),
        cell(s.zmp_range[1], 4),
        cell(model.energy(&s.post_impact), 4)
    );
}

/// Writes one CSV row of the time series (columns of [`CSV_HEADER`]).
fn write_csv_row(w: &mut impl Write, s: &Sample) -> io::Result<()> {
    s.write_csv_row(w)
}
