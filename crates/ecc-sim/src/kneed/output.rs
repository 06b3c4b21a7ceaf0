//! The kneed run's text reports and CSV (for the `ecc-sim` CLI).

use super::poincare::state_from_section;
use super::record::{KneedRunEnd, KneedSample, KneedSimResult, KneedStepSummary, KneedTimeSeries};
use super::scenario::KneedScenario;
use crate::poincare::FixedPoint;
use crate::record::CsvRow;
use ecc_core::kneed::KneedEcc;
use std::io::{self, Write};

/// The kneed controller and its gains in words, from its gain table (the `controller:` line of
/// the reports and the log's controller text): `kneed ECC, ecc_ratio (lambda = 5 J/s, mu = 4),
/// active knee lock (Eq. 40)`, with the limits when they are not the defaults.
pub fn controller_text(c: &KneedEcc) -> String {
    format!(
        "kneed ECC, {}, active knee lock (Eq. 40)",
        crate::scenario::controller_text(c, Some(c.limits()), None)
    )
}

/// The `run` report: the scenario, one row per step (period, length, speed, the four transitions'
/// times and energy changes, the lock angle, the swing clearance, `E⁺`) and the outcome. The
/// parts a streamed run prints as it goes are [`write_run_header`], [`write_run_step`] and
/// [`write_run_end`]: this is those three on the finished run.
///
/// # Errors
/// Those of `w`.
pub fn write_run_report(w: &mut impl Write, sc: &KneedScenario, r: &KneedSimResult) -> io::Result<()> {
    write_run_header(w, sc)?;
    for s in &r.steps {
        write_run_step(w, sc, s)?;
    }
    write_run_end(w, &r.run_end())
}

/// The report's head: the scenario, controller, model, `x0`, the integrator, and the step
/// table's header.
///
/// # Errors
/// Those of `w`.
pub fn write_run_header(w: &mut impl Write, sc: &KneedScenario) -> io::Result<()> {
    let p = sc.model.params();
    writeln!(w, "scenario:   {} — {}", sc.name, sc.description)?;
    writeln!(w, "controller: {}", controller_text(&sc.controller))?;
    writeln!(
        w,
        "model:      m_h = {} kg, m2 = {} kg, m3 = {} kg, a2 = {} m, b2 = {} m, a3 = {} m, b3 = {} m, g = {} \
         m/s^2, phi = {} rad",
        p.m_h, p.m2, p.m3, p.a2, p.b2, p.a3, p.b3, p.g, p.phi
    )?;
    let x = &sc.x0;
    writeln!(
        w,
        "x0:         theta = [{}, {}, {}] rad, dtheta = [{}, {}, {}] rad/s, E = {:.4} J",
        x.theta[0],
        x.theta[1],
        x.theta[2],
        x.dtheta[0],
        x.dtheta[1],
        x.dtheta[2],
        sc.model.energy(x)
    )?;
    writeln!(
        w,
        "sim:        duration {} s, h = {} s",
        sc.sim.duration, sc.sim.h
    )?;
    writeln!(w)?;
    writeln!(
        w,
        "{:>4} {:>8} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>10} {:>10} {:>8} {:>8} {:>7} {:>9}",
        "step",
        "t[s]",
        "period",
        "length",
        "speed",
        "t_lock",
        "t_off",
        "t_ks",
        "knee",
        "dE_lock",
        "dE_off",
        "dE_ks",
        "dE_hs",
        "clear",
        "E+[J]"
    )
}

/// One row of the report's step table.
///
/// # Errors
/// Those of `w`.
pub fn write_run_step(w: &mut impl Write, sc: &KneedScenario, s: &KneedStepSummary) -> io::Result<()> {
    writeln!(
        w,
        "{:>4} {:>8.4} {:>7.4} {:>7.4} {:>7.4} {:>7.4} {:>7.4} {:>7.4} {:>7.4} {:>10.2e} {:>10.2e} {:>8.4} {:>8.4} \
         {:>7.4} {:>9.4}",
        s.index + 1,
        s.t_start + s.period,
        s.period,
        s.length,
        s.speed,
        s.detail.t_transitions[0],
        s.detail.t_transitions[1],
        s.detail.t_transitions[2],
        s.detail.lock_knee_angle,
        s.detail.energy_change[0],
        s.detail.energy_change[1],
        s.detail.energy_change[2],
        s.detail.energy_change[3],
        s.detail.min_swing_clearance,
        sc.model.energy(&s.post_impact)
    )
}

/// The report's tail: the outcome and the counts.
///
/// # Errors
/// Those of `w`.
pub fn write_run_end(w: &mut impl Write, end: &KneedRunEnd) -> io::Result<()> {
    if end.heel_strikes == 0 {
        writeln!(w, "   (no completed step)")?;
    }
    writeln!(w)?;
    writeln!(w, "outcome: {}", end.outcome)?;
    writeln!(
        w,
        "simulated {:.3} s ({} RK4 steps, {} transitions, {} samples recorded)",
        end.t_final, end.rk4_steps, end.events, end.samples
    )
}

/// Header of [`write_csv`]: SI units, rad; `phase` is the Fig. 11 number.
pub const CSV_HEADER: &str = <KneedSample as CsvRow>::CSV_HEADER;

/// Writes the time series as CSV with [`CSV_HEADER`] (`NaN`, `inf` spelled out): the header line,
/// then [`write_csv_row`] for each sample, as a streamed run writes it.
///
/// # Errors
/// Those of `w`.
pub fn write_csv(w: &mut impl Write, ts: &KneedTimeSeries) -> io::Result<()> {
    writeln!(w, "{CSV_HEADER}")?;
    for i in 0..ts.len() {
        let s = ts.get(i).ok_or_else(|| {
            io::Error::new(
                io::ErrorKind::InvalidInput,
                "time-series columns differ in length",
            )
        })?;
        write_csv_row(w, &s)?;
    }
    Ok(())
}

/// One CSV row of a sample (the columns of [`CSV_HEADER`]).
///
/// # Errors
/// Those of `w`.
pub fn write_csv_row(w: &mut impl Write, s: &KneedSample) -> io::Result<()> {
    s.write_csv_row(w)
}

/// The `fixed-point` report: `x*`, the cycle's period, length and speed, `∇F`, the multipliers and
/// the verdict.
///
/// # Errors
/// Those of `w`.
pub fn write_fixed_point_report(w: &mut impl Write, sc: &KneedScenario, fp: &FixedPoint) -> io::Result<()> {
    write_fixed_point_report_with(w, sc, fp, &crate::poincare::GaitCriteria::default())
}

/// [`write_fixed_point_report`] judging the walking gait by `gait`.
///
/// # Errors
/// Whatever writing to `w` returns.
pub fn write_fixed_point_report_with(
    w: &mut impl Write,
    sc: &KneedScenario,
    fp: &FixedPoint,
    gait: &crate::poincare::GaitCriteria,
) -> io::Result<()> {
    let x = state_from_section(&sc.model, &fp.x);
    writeln!(w, "scenario:   {} — {}", sc.name, sc.description)?;
    writeln!(w, "controller: {}", controller_text(&sc.controller))?;
    writeln!(
        w,
        "section:    x = [theta2+ - theta1+, dtheta1+, dtheta2+] just after heel strike (Eq. 36), the new \
         swing knee straight and released"
    )?;
    writeln!(w)?;
    let state = post_impact_line(&x, 0.5 * fp.x[0]);
    crate::poincare::write_fixed_point(w, fp, &state, sc.model.energy(&x), gait, "")
}

/// A post-impact state in the fixed-point report's words: `theta+ = [..] rad, dtheta+ = [..]
/// rad/s, alpha = .. rad`, three angles each, `alpha` the half inter-leg angle of its section point.
pub fn post_impact_line(x: &ecc_core::model::kneed::KneedState, alpha: f64) -> String {
    format!(
        "theta+    = [{:.6}, {:.6}, {:.6}] rad, dtheta+ = [{:.6}, {:.6}, {:.6}] rad/s, alpha = {:.6} rad",
        x.theta[0], x.theta[1], x.theta[2], x.dtheta[0], x.dtheta[1], x.dtheta[2], alpha
    )
}
