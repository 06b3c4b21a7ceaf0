//! `ecc-sim fixed-point` and `ecc-sim sweep`: the gait's limit cycle as a fixed point of the
//! Poincaré return map on the heel-strike section (Eqs. 35–38), its multipliers and the largest
//! singular value of the Jacobian, and their continuation in one parameter.
//!
//! Newton's first guess is the post-impact section point after walking `--warmup` steps from the
//! scenario's initial state. A sweep is sequential on purpose: each value starts Newton from the
//! previous value's fixed point (natural continuation), falling back to a fresh warm-up when that
//! fails, so that the branch followed is the one of the first value.

use super::output::{bar, cell, check_output, csv_num, fmt_float, progress_enabled, spinner, write_output};
use super::walker::{CliScenario, StateOf};
use super::{interrupt, load_any, out, CliError, FixedPointArgs, PoincareArgs, SweepArgs};
use ecc_core::error::ParamError;
use ecc_sim::poincare::{
    self, FixedPoint, GaitCriteria, MapError, MapErrorOf, PoincareConfig, SectionPoint, Warmup,
    RETURN_TIME_LIMIT,
};
use ecc_sim::scenario::{AnyScenario, ScenarioError};
use ecc_sim::walker::WalkerModel;
use ecc_sim::SimConfig;
use std::io::Write;

pub(super) fn option_error(option: &'static str, message: impl Into<String>) -> CliError {
    CliError::Option {
        option,
        message: message.into(),
    }
}

/// The Poincaré settings for a scenario: its integrator and fall settings, the options' Newton
/// settings.
fn poincare_config<S: CliScenario>(sc: &S, a: &PoincareArgs) -> Result<PoincareConfig, CliError> {
    let sim = SimConfig {
        h: a.h.unwrap_or(sc.sim().h),
        duration: RETURN_TIME_LIMIT,
        max_steps: None,
        record_every: 0,
        ..*sc.sim()
    };
    sim.validate().map_err(|err| CliError::Param {
        context: if err.field == "h" && a.h.is_some() {
            "option `--h`"
        } else {
            "simulation settings"
        },
        err,
    })?;
    if !(a.fd_step.is_finite() && a.fd_step > 0.0 && a.fd_step < 0.1) {
        return Err(option_error(
            "--fd-step",
            format!("{} must lie in (0, 0.1)", fmt_float(a.fd_step)),
        ));
    }
    if !(a.tol.is_finite() && a.tol > 0.0) {
        return Err(option_error(
            "--tol",
            format!("{} must be a positive number", fmt_float(a.tol)),
        ));
    }
    if a.max_iter == 0 {
        return Err(option_error("--max-iter", "must be at least 1"));
    }
    gait_criteria(a)?;
    Ok(PoincareConfig {
        sim,
        fd_step: a.fd_step,
        tol: a.tol,
        max_iter: a.max_iter,
    })
}

/// The walking-gait criteria of the options.
pub(super) fn gait_criteria(a: &PoincareArgs) -> Result<GaitCriteria, CliError> {
    for (opt, v) in [
        ("--min-step-length", a.min_step_length),
        ("--min-speed", a.min_speed),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(option_error(
                opt,
                format!("{} must be a finite number >= 0", fmt_float(v)),
            ));
        }
    }
    Ok(GaitCriteria {
        min_step_length: a.min_step_length,
        min_speed: a.min_speed,
    })
}

use ecc_sim::poincare::MAX_WARMUP_STEPS as MAX_WARMUP;

/// Checks `--warmup` by its own name (its simulated time would otherwise be blamed on the
/// scenario's `duration`).
pub(super) fn check_warmup(n: u32) -> Result<(), CliError> {
    if n > MAX_WARMUP {
        return Err(option_error(
            "--warmup",
            format!(
                "{n} steps is more than {MAX_WARMUP} (each step may take up to {RETURN_TIME_LIMIT} s of \
                 simulated time, and a run is at most 1e6 s)"
            ),
        ));
    }
    Ok(())
}

/// The error of a command stopped by a signal during the Poincaré analysis (nothing written).
pub(super) fn interrupted(what: &str) -> CliError {
    CliError::Interrupted {
        signal: interrupt::received().unwrap_or(interrupt::Signal::Int),
        message: format!("stopped during {what}; nothing was written"),
    }
}

/// The warm-up as the CLI reports it: [`poincare::warmup_interruptible`] with its error mapped.
fn warmup<S: CliScenario>(
    sc: &S,
    cfg: &PoincareConfig,
    n: u32,
) -> Result<Warmup<<S::Model as WalkerModel>::Outcome>, CliError> {
    check_warmup(n)?;
    poincare::warmup_interruptible(
        sc.model(),
        sc.controller().clone(),
        &cfg.sim,
        sc.x0(),
        n,
        &mut interrupt::interrupted,
    )
    .map_err(|err: ParamError| CliError::Param {
        context: "scenario",
        err,
    })?
    .ok_or_else(|| interrupted("the warm-up walk"))
}

fn fmt_vec(x: &SectionPoint) -> String {
    format!("[{:.6}, {:.6}, {:.6}]", x[0], x[1], x[2])
}

/// The scenario's name, description and controller (the first lines of every report).
fn print_identity<S: CliScenario>(w: &mut impl Write, sc: &S) {
    let desc = if sc.description().is_empty() {
        String::new()
    } else {
        format!(" — {}", sc.description())
    };
    out!(w, "scenario:   {}{}", sc.name(), desc);
    out!(w, "controller: {}", sc.controller_line());
}

/// `ecc-sim fixed-point`, for a scenario of either walker.
pub fn fixed_point(a: &FixedPointArgs, w: &mut impl Write) -> Result<(), CliError> {
    match load_any(&a.scenario)? {
        AnyScenario::Compass(sc) => fixed_point_of(a, w, &sc),
        AnyScenario::Kneed(sc) => fixed_point_of(a, w, &sc),
    }
}

fn fixed_point_of<S: CliScenario>(a: &FixedPointArgs, w: &mut impl Write, sc: &S) -> Result<(), CliError> {
    let cfg = poincare_config(sc, &a.poincare)?;
    check_warmup(a.poincare.warmup)?;
    print_identity(w, sc);
    out!(
        w,
        "section:    x = [theta2+ - theta1+, dtheta1+, dtheta2+] just after heel strike (Eq. 36){}",
        sc.section_note()
    );

    let pb = spinner(
        progress_enabled(a.poincare.quiet),
        format!("Newton on the return map of `{}`", sc.name()),
    );
    let wu = warmup(sc, &cfg, a.poincare.warmup)?;
    out!(
        w,
        "guess:      x = {} after {} of {} warm-up steps from x0 ({})",
        fmt_vec(&wu.guess),
        wu.steps,
        a.poincare.warmup,
        wu.outcome
    );
    let fp = poincare::fixed_point_interruptible(
        sc.model(),
        sc.controller(),
        &cfg,
        &wu.guess,
        &mut interrupt::interrupted,
    );
    pb.finish_and_clear();
    let fp = match fp {
        Ok(fp) => fp,
        Err(MapError::Interrupted) => return Err(interrupted("Newton's iteration")),
        Err(err) => {
            return Err(CliError::NoFixedPoint {
                scenario: sc.name().to_owned(),
                err: err.to_string(),
            })
        }
    };
    print_fixed_point(w, sc, &fp, &gait_criteria(&a.poincare)?);
    Ok(())
}

fn print_fixed_point<S: CliScenario>(w: &mut impl Write, sc: &S, fp: &FixedPoint, gait: &GaitCriteria) {
    let x: StateOf<S> = sc.model().state_from_section(&fp.x);
    out!(w, "");
    let note = format!(
        " (--min-step-length {} m, --min-speed {} m/s)",
        gait.min_step_length, gait.min_speed
    );
    let _ = poincare::write_fixed_point(
        w,
        fp,
        &sc.state_line(&x, 0.5 * fp.x[0]),
        sc.energy(&x),
        gait,
        &note,
    );
}

/// One row of a sweep.
struct Row<E> {
    value: f64,
    result: Result<(FixedPoint, f64), E>,
}

/// `ecc-sim sweep`, for a scenario of either walker.
pub fn sweep(a: &SweepArgs, w: &mut impl Write) -> Result<(), CliError> {
    match load_any(&a.scenario)? {
        AnyScenario::Compass(sc) => sweep_of(a, w, &sc),
        AnyScenario::Kneed(sc) => sweep_of(a, w, &sc),
    }
}

fn sweep_of<S: CliScenario>(a: &SweepArgs, w: &mut impl Write, base: &S) -> Result<(), CliError> {
    check_warmup(a.poincare.warmup)?;
    let gait = gait_criteria(&a.poincare)?;
    if a.steps == 0 {
        return Err(option_error("--steps", "must be at least 1"));
    }
    for (opt, v) in [("--from", a.from), ("--to", a.to)] {
        if !v.is_finite() {
            return Err(option_error(
                opt,
                format!("{} is not a finite number", fmt_float(v)),
            ));
        }
    }
    let values: Vec<f64> = (0..a.steps)
        .map(|i| {
            if a.steps == 1 {
                a.from
            } else {
                a.from + (a.to - a.from) * f64::from(i) / f64::from(a.steps - 1)
            }
        })
        .collect();
    // Build (and so check) every scenario before computing anything.
    let scenarios = values
        .iter()
        .map(|&v| {
            base.with_param(&a.param, v).map_err(|e| {
                let why = match e {
                    ScenarioError::Invalid { field, message } => format!("`{field}`: {message}"),
                    other => other.to_string(),
                };
                option_error(
                    "--param",
                    format!(
                        "cannot set {} = {}: {}",
                        a.param,
                        fmt_float(v),
                        super::one_line(&why)
                    ),
                )
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let cfgs = scenarios
        .iter()
        .map(|s| poincare_config(s, &a.poincare))
        .collect::<Result<Vec<_>, _>>()?;
    let csv_out = a.csv.as_deref().map(check_output).transpose()?;

    print_identity(w, base);
    out!(
        w,
        "sweep:      {} from {} to {} ({} values); Newton from the previous fixed point",
        a.param,
        fmt_float(a.from),
        fmt_float(a.to),
        a.steps
    );
    out!(w, "");
    out!(
        w,
        "{:>10} {:>10} {:>10} {:>9} {:>9} {:>9} {:>9}  {}",
        a.param,
        "max_sv",
        "spec_rad",
        "period",
        "length",
        "speed",
        "E+",
        "verdict"
    );
    out!(
        w,
        "{:>10} {:>10} {:>10} {:>9} {:>9} {:>9} {:>9}",
        "",
        "",
        "",
        "[s]",
        "[m]",
        "[m/s]",
        "[J]"
    );

    let pb = bar(
        progress_enabled(a.poincare.quiet),
        values.len() as u64,
        format!("sweep {}", a.param),
    );
    let mut rows: Vec<Row<MapErrorOf<S::Model>>> = Vec::with_capacity(values.len());
    let mut prev: Option<SectionPoint> = None;
    for ((&value, sc), cfg) in values.iter().zip(&scenarios).zip(&cfgs) {
        let result = poincare::continued_fixed_point_interruptible(
            sc.model(),
            sc.controller(),
            cfg,
            sc.x0(),
            prev.as_ref(),
            a.poincare.warmup,
            &mut interrupt::interrupted,
        )
        .map_err(|err| CliError::Param {
            context: "scenario",
            err,
        })?;
        if matches!(result, Err(MapError::Interrupted)) {
            pb.finish_and_clear();
            return Err(interrupted(&format!(
                "the sweep, at {} = {} ({} of {} values done)",
                a.param,
                fmt_float(value),
                rows.len(),
                values.len()
            )));
        }
        let result = result.map(|fp| {
            let e = sc.energy(&sc.model().state_from_section(&fp.x));
            (fp, e)
        });
        if let Ok((fp, _)) = &result {
            prev = Some(fp.x);
        }
        let row = Row { value, result };
        pb.suspend(|| print_row(w, &row, &gait));
        pb.inc(1);
        rows.push(row);
    }
    pb.finish_and_clear();
    let found = rows.iter().filter(|r| r.result.is_ok()).count();
    out!(w, "");
    out!(w, "{found} of {} values with a fixed point", rows.len());

    if let Some(o) = &csv_out {
        write_output(o, |f| {
            writeln!(
                f,
                "{},max_singular_value,spectral_radius,period,length,speed,E_post,x1,x2,x3,stable,walking",
                a.param
            )?;
            for r in &rows {
                csv_num(f, r.value)?;
                let (vals, stable, walking) = match &r.result {
                    Ok((fp, e)) => (
                        [
                            fp.max_singular_value(),
                            fp.spectral_radius(),
                            fp.period,
                            fp.length,
                            fp.speed,
                            *e,
                            fp.x[0],
                            fp.x[1],
                            fp.x[2],
                        ],
                        u8::from(fp.is_stable()),
                        u8::from(fp.walking(&gait).is_ok()),
                    ),
                    Err(_) => ([f64::NAN; 9], 0, 0),
                };
                for v in vals {
                    f.write_all(b",")?;
                    csv_num(f, v)?;
                }
                writeln!(f, ",{stable},{walking}")?;
            }
            Ok(())
        })?;
        out!(w, "wrote {}", o.path().display());
    }
    Ok(())
}

fn print_row<E: std::fmt::Display>(w: &mut impl Write, r: &Row<E>, gait: &GaitCriteria) {
    match &r.result {
        Ok((fp, e)) => out!(
            w,
            "{:>10} {:>10} {:>10} {:>9} {:>9} {:>9} {:>9}  {}",
            value_cell(r.value),
            cell(fp.max_singular_value(), 6),
            cell(fp.spectral_radius(), 6),
            cell(fp.period, 5),
            cell(fp.length, 5),
            cell(fp.speed, 5),
            cell(*e, 4),
            match (fp.is_stable(), fp.walking(gait).is_ok()) {
                (true, true) => "stable",
                (false, true) => "unstable",
                (true, false) => "stable, not walking",
                (false, false) => "unstable, not walking",
            }
        ),
        Err(e) => out!(
            w,
            "{:>10}  no fixed point: {}",
            value_cell(r.value),
            super::one_line(&e.to_string())
        ),
    }
}

/// A sweep value in the table: 4 decimals, or exponent form when that would not fit.
fn value_cell(v: f64) -> String {
    let a = v.abs();
    if v != 0.0 && !(1e-3..1e6).contains(&a) {
        format!("{v:.3e}")
    } else {
        format!("{v:.4}")
    }
}
