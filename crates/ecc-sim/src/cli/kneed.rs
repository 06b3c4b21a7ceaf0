//! `ecc-sim run fig12` and `ecc-sim fixed-point fig12`: the kneed biped (paper §6) through the
//! same commands as the compass scenarios. Its phase machine, reports and log writer live in
//! [`ecc_sim::kneed`]; this module only maps the command-line options onto them.

use std::io::Write;
use std::path::PathBuf;

use super::limit_cycle::option_error;
use super::output::{
    check_distinct_outputs, check_output, fmt_float, progress_enabled, spinner, write_output,
};
use super::{interrupt, CliError, FixedPointArgs, RunArgs};
use ecc_sim::kneed::{self, KneedScenario};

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

/// `run` for a kneed scenario.
///
/// # Errors
/// Bad options or outputs, an invalid configuration, a failed write.
pub fn run(a: &RunArgs, w: &mut impl Write, mut sc: KneedScenario) -> Result<(), CliError> {
    configure(&mut sc, a.duration, a.h)?;
    let log_path = (!a.no_log).then(|| {
        a.out
            .clone()
            .unwrap_or_else(|| PathBuf::from(format!("{}.mcap", sc.name)))
    });
    let log_out = log_path.as_deref().map(check_output).transpose()?;
    let csv_out = a.csv.as_deref().map(check_output).transpose()?;
    check_distinct_outputs(&[(log_out.as_ref(), "--out"), (csv_out.as_ref(), "--csv")])?;
    let pb = spinner(progress_enabled(a.quiet), format!("simulating `{}`", sc.name));
    let r = kneed::simulate_interruptible(
        &sc.model,
        &sc.sim,
        sc.controller,
        &sc.x0,
        &mut interrupt::interrupted,
    );
    pb.finish_and_clear();
    let r = r.map_err(|err| CliError::Param {
        context: "scenario",
        err,
    })?;
    let Some(r) = r else {
        // Files are written after the run: nothing was opened yet.
        return Err(CliError::Interrupted {
            signal: interrupt::received().unwrap_or(interrupt::Signal::Int),
            message: format!(
                "stopped before t = {} s; nothing was written",
                fmt_float(sc.sim.duration)
            ),
        });
    };
    let io = |e: std::io::Error| CliError::Output {
        path: PathBuf::from("<stdout>"),
        message: e.to_string(),
    };
    kneed::write_run_report(w, &sc, &r).map_err(io)?;
    if let Some(o) = &log_out {
        kneed::write_mcap(o.path(), &sc, &r)?;
        writeln!(w, "wrote log {}", o.path().display()).map_err(io)?;
    }
    if let Some(o) = &csv_out {
        write_output(o, |f| kneed::write_csv(f, &r.series))?;
        writeln!(w, "wrote {}", o.path().display()).map_err(io)?;
    }
    Ok(())
}

/// `fixed-point` for a kneed scenario: warm-up from the scenario's start, then Newton on the
/// post-heel-strike return map.
///
/// # Errors
/// Bad options, or [`CliError::KneedNoFixedPoint`] when the map fails or Newton does not converge.
pub fn fixed_point(a: &FixedPointArgs, w: &mut impl Write, mut sc: KneedScenario) -> Result<(), CliError> {
    let p = &a.poincare;
    configure(&mut sc, None, p.h)?;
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
    let mut warm = sc.clone();
    warm.sim.max_steps = Some(p.warmup);
    warm.sim.record_every = 0;
    warm.sim.duration = warm.sim.duration.max(p.warmup as f64 * 2.0);
    let guess = match warm.simulate() {
        Ok(r) => r.steps.last().map(|s| kneed::section_of(&s.post_impact)),
        Err(_) => None,
    }
    .unwrap_or_else(|| kneed::section_of(&sc.x0));
    let fp = kneed::fixed_point(&sc.model, &sc.controller, &cfg, &guess);
    pb.finish_and_clear();
    let fp = fp.map_err(|err| CliError::KneedNoFixedPoint {
        scenario: sc.name.clone(),
        err,
    })?;
    kneed::write_fixed_point_report_with(w, &sc, &fp, &gait).map_err(|e| CliError::Output {
        path: PathBuf::from("<stdout>"),
        message: e.to_string(),
    })
}
