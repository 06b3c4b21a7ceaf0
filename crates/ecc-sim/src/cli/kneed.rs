//! `ecc-sim run` for a kneed scenario (`fig12` or a kneed scenario file): the kneed biped (paper
//! §6) streamed to its outputs as the compass `run` does (bounded memory, interrupts answered
//! within milliseconds, nothing left behind), with its own step table and log channels.
//! `fixed-point` and `sweep` are the compass's commands ([`super::limit_cycle`], over
//! [`super::walker::CliScenario`]).

use std::io::{Cursor, Write};
use std::path::PathBuf;

use super::output::{check_distinct_outputs, check_output, progress_enabled, SimProgress};
use super::run::{interrupted_run, Stopped};
use super::{interrupt, CliError, RunArgs};
use ecc_core::model::kneed::KneedModel;
use ecc_sim::kneed::{self, KneedEvent, KneedLog, KneedSample, KneedScenario, KneedStepSummary};
use ecc_sim::log::{LogOptions, McapLogger};
use ecc_sim::output::OutputFile;
use ecc_sim::run::{Flow, Progress, RunObserver};

fn stdout_error(e: std::io::Error) -> CliError {
    CliError::Output {
        path: PathBuf::from("<stdout>"),
        message: e.to_string(),
    }
}

/// What a kneed `run` streams to while simulating: the MCAP log, the CSV rows, the step table on
/// stdout, the progress bar, and the interrupt poll. Nothing of the run is kept.
struct Streams<'a, W: Write> {
    log: Option<KneedLog<OutputFile>>,
    csv: Option<OutputFile>,
    table: &'a mut W,
    sc: &'a KneedScenario,
    bar: &'a SimProgress,
    failed: Option<CliError>,
}

impl<W: Write> Streams<'_, W> {
    fn fail(&mut self, e: CliError) -> Flow {
        self.failed.get_or_insert(e);
        Flow::Stop
    }
}

impl<W: Write> RunObserver<KneedModel> for Streams<'_, W> {
    fn sample(&mut self, s: &KneedSample) -> Flow {
        // Writing a sample costs microseconds: 4096 of them between two progress reports would
        // be too long to answer Ctrl-C in; the flag is one relaxed load.
        if interrupt::interrupted() {
            return Flow::Stop;
        }
        if let Some(log) = &mut self.log {
            if let Err(e) = log.sample(s) {
                return self.fail(CliError::Log(e));
            }
        }
        if let Some(f) = &mut self.csv {
            if let Err(e) = kneed::write_csv_row(f, s) {
                let path = f.path().to_path_buf();
                return self.fail(CliError::Output {
                    path,
                    message: e.to_string(),
                });
            }
        }
        Flow::Continue
    }
    fn event(&mut self, e: &KneedEvent) -> Flow {
        if let Some(log) = &mut self.log {
            log.event(e);
        }
        Flow::Continue
    }
    fn step(&mut self, s: &KneedStepSummary) -> Flow {
        if let Some(log) = &mut self.log {
            log.step(s);
        }
        self.bar.step(s.t_start + s.period, s.length);
        let (table, sc) = (&mut *self.table, self.sc);
        match self.bar.suspend(|| kneed::write_run_step(table, sc, s)) {
            Ok(()) => Flow::Continue,
            Err(e) => self.fail(stdout_error(e)),
        }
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

/// `run` for a kneed scenario: the report's head, then each step's row as the step completes, the
/// MCAP log and the CSV written as the run goes ([`kneed::run_observed`]), then the outcome.
///
/// # Errors
/// Bad options or outputs, an invalid configuration, a failed write, an interrupt.
pub fn run(a: &RunArgs, w: &mut impl Write, mut sc: KneedScenario) -> Result<(), CliError> {
    super::run::configure_sim(a, &mut sc.sim)?;
    // Decide the outputs first, so a bad path fails before a long run.
    let log_out = super::run::log_path(a, &sc.name)
        .as_deref()
        .map(check_output)
        .transpose()?;
    let csv_out = a.csv.as_deref().map(check_output).transpose()?;
    check_distinct_outputs(&[(log_out.as_ref(), "--out"), (csv_out.as_ref(), "--csv")])?;
    let opts = LogOptions::default();
    // The channels of the log to come, from the same logger on a buffer.
    let live = super::run::live_server(a, || {
        let log = McapLogger::with_options(Cursor::new(Vec::new()), &kneed::log_meta(&sc), None, opts)?;
        Ok(KneedLog::new(log, &sc, opts)?.channels())
    })?;

    kneed::write_run_header(w, &sc).map_err(stdout_error)?;
    // Open the outputs (a FIFO waits here for its reader; Ctrl-C ends the wait).
    let log = match &log_out {
        Some(o) => {
            let f = o.create_interruptible(&mut interrupt::interrupted)?;
            let mut log = KneedLog::on_output(f, &sc, opts)?;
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
            writeln!(f, "{}", kneed::CSV_HEADER).map_err(|e| CliError::Output {
                path: o.path().to_path_buf(),
                message: e.to_string(),
            })?;
            Some(f)
        }
        None => None,
    };

    // A bar of simulated time, drawn only once the run has taken more than a moment.
    let bar = SimProgress::new(
        progress_enabled(a.quiet),
        sc.sim.duration,
        format!("simulating `{}`", sc.name),
    );
    let mut streams = Streams {
        log,
        csv,
        table: w,
        sc: &sc,
        bar: &bar,
        failed: None,
    };
    let end = kneed::run_observed(&sc.model, &sc.sim, sc.controller, &sc.x0, &mut streams);
    bar.finish();
    let end = end.map_err(|err| CliError::Param {
        context: "scenario",
        err,
    })?;
    let Streams {
        log,
        csv,
        table: w,
        failed,
        ..
    } = streams;
    if let Some(e) = failed {
        // Dropping the outputs removes their temporary files.
        return Err(e);
    }
    if end.stopped {
        return Err(interrupted_run(
            Stopped {
                t_final: end.t_final,
                duration: sc.sim.duration,
                steps: end.heel_strikes,
            },
            (log, log_out.as_ref()),
            (csv, csv_out.as_ref()),
            |mut log: KneedLog<OutputFile>, reason, desc| {
                let _ = log
                    .interrupted(&end, reason, desc)
                    .and_then(|()| log.finish())
                    .map(|f| f.commit());
            },
        ));
    }
    kneed::write_run_end(w, &end).map_err(stdout_error)?;
    if let (Some(mut log), Some(o)) = (log, &log_out) {
        log.end(&end)?;
        log.finish()?.commit()?;
        if !a.no_log {
            writeln!(w, "wrote log {}", o.path().display()).map_err(stdout_error)?;
        }
    }
    if let Some(l) = live {
        l.stop();
    }
    if let (Some(f), Some(o)) = (csv, &csv_out) {
        f.commit()?;
        writeln!(w, "wrote {}", o.path().display()).map_err(stdout_error)?;
    }
    Ok(())
}
