//! `ecc-sim run fig12` and `ecc-sim fixed-point fig12`: the kneed biped (paper §6) through the
//! same commands as the compass scenarios. Its phase machine, run driver, reports and log writer
//! live in [`ecc_sim::kneed`]; this module maps the command-line options onto them and streams a
//! run to its outputs as the compass `run` does (bounded memory, interrupts answered within
//! milliseconds, nothing left behind).

use std::io::Write;
use std::path::PathBuf;

use super::limit_cycle::{check_warmup, interrupted, option_error};
use super::output::{
    check_distinct_outputs, check_output, fmt_float, progress_enabled, spinner, SimProgress,
};
use super::run::{interrupted_run, Stopped};
use super::{interrupt, CliError, FixedPointArgs, RunArgs};
use ecc_core::model::kneed::KneedModel;
use ecc_sim::kneed::{
    self, KneedEvent, KneedLog, KneedMapError, KneedSample, KneedScenario, KneedStepSummary,
};
use ecc_sim::log::LogOptions;
use ecc_sim::output::OutputFile;
use ecc_sim::run::{Flow, Progress, RunObserver};

fn configure(sc: &mut KneedScenario, duration: Option<f64>, h: Option<f64>) -> Result<(), CliError> {
    if let Some(d) = duration {
        sc.sim.duration = d;
    }
    if let Some(h) = h {
        sc.sim.h = h;
    }
    sc.sim.validate().map_err(|err| CliError::Param {
        context: "option",
        err,
    })
}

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
    configure(&mut sc, a.duration, a.h)?;
    let log_path = (!a.no_log).then(|| {
        a.out
            .clone()
            .unwrap_or_else(|| PathBuf::from(format!("{}.mcap", sc.name)))
    });
    // Decide the outputs first, so a bad path fails before a long run.
    let log_out = log_path.as_deref().map(check_output).transpose()?;
    let csv_out = a.csv.as_deref().map(check_output).transpose()?;
    check_distinct_outputs(&[(log_out.as_ref(), "--out"), (csv_out.as_ref(), "--csv")])?;

    kneed::write_run_header(w, &sc).map_err(stdout_error)?;
    // Open the outputs (a FIFO waits here for its reader; Ctrl-C ends the wait).
    let opts = LogOptions::default();
    let log = match &log_out {
        Some(o) => {
            let f = o.create_interruptible(&mut interrupt::interrupted)?;
            Some(KneedLog::on_output(f, &sc, opts)?)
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
        writeln!(w, "wrote log {}", o.path().display()).map_err(stdout_error)?;
    }
    if let (Some(f), Some(o)) = (csv, &csv_out) {
        f.commit()?;
        writeln!(w, "wrote {}", o.path().display()).map_err(stdout_error)?;
    }
    Ok(())
}

/// `fixed-point` for a kneed scenario: warm-up from the scenario's start, then Newton on the
/// post-heel-strike return map; both stop on Ctrl-C within about a millisecond of work.
///
/// # Errors
/// Bad options, an interrupt, or [`CliError::KneedNoFixedPoint`] when the map fails or Newton
/// does not converge.
pub fn fixed_point(a: &FixedPointArgs, w: &mut impl Write, mut sc: KneedScenario) -> Result<(), CliError> {
    let p = &a.poincare;
    configure(&mut sc, None, p.h)?;
    check_warmup(p.warmup)?;
    let mut cfg = kneed::poincare_config(&sc);
    if !(p.fd_step.is_finite() && p.fd_step > 0.0 && p.fd_step < 0.1) {
        return Err(option_error(
            "--fd-step",
            format!("{} must lie in (0, 0.1)", fmt_float(p.fd_step)),
        ));
    }
    if !(p.tol.is_finite() && p.tol > 0.0) {
        return Err(option_error(
            "--tol",
            format!("{} must be a positive number", fmt_float(p.tol)),
        ));
    }
    let gait = super::limit_cycle::gait_criteria(p)?;
    cfg.fd_step = p.fd_step;
    cfg.tol = p.tol;
    cfg.max_iter = p.max_iter;
    let pb = spinner(
        progress_enabled(p.quiet),
        format!("Newton on the return map of `{}`", sc.name),
    );
    // The compass's warm-up: bounded memory however many steps are asked for.
    let guess = match kneed::warmup_interruptible(
        &sc.model,
        sc.controller,
        &cfg.sim,
        &sc.x0,
        p.warmup,
        &mut interrupt::interrupted,
    ) {
        Ok(Some(wu)) => wu.guess,
        Ok(None) => {
            pb.finish_and_clear();
            return Err(interrupted("the warm-up walk"));
        }
        Err(_) => kneed::section_of(&sc.x0),
    };
    let fp = kneed::fixed_point_interruptible(
        &sc.model,
        &sc.controller,
        &cfg,
        &guess,
        &mut interrupt::interrupted,
    );
    pb.finish_and_clear();
    if fp == Err(KneedMapError::Interrupted) {
        return Err(interrupted("Newton's iteration"));
    }
    let fp = fp.map_err(|err| CliError::KneedNoFixedPoint {
        scenario: sc.name.clone(),
        err,
    })?;
    kneed::write_fixed_point_report_with(w, &sc, &fp, &gait).map_err(stdout_error)
}
