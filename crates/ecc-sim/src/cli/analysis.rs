//! `ecc-sim bifurcation`, `ecc-sim basin`, `ecc-sim mfpt` and `ecc-sim design-map`: the
//! analyses of [`ecc_sim::analysis`] on every core, each writing a CSV table and a PNG chart.
//!
//! All four: a progress bar on a terminal (hidden otherwise or with `--quiet`), `--threads`
//! (default: every core; the tables do not depend on it), and Ctrl-C stops within milliseconds
//! with the partial table and its chart written (the rows not computed are marked
//! `not_computed`), then exits 130.

use super::output::{bar, check_distinct_outputs, check_output, csv_num, progress_enabled, write_output};
use super::walker::CliScenario;
use super::{interrupt, load_any, out, CliError};
use clap::Args;
use ecc_sim::analysis::basin::{self, BasinConfig, Fate};
use ecc_sim::analysis::bifurcation::{
    self, BifurcationConfig, CycleError, RowStatus, WalkerFamily, WalkerMap,
};
use ecc_sim::analysis::design::{self, CellStatus, DesignConfig, MfptAt};
use ecc_sim::analysis::markov::{self, MarkovConfig, MarkovMfpt};
use ecc_sim::analysis::period::Regime;
use ecc_sim::analysis::terrain::{self, Ground, TerrainConfig};
use ecc_sim::analysis::{linspace, AnalysisError, Control};
use ecc_sim::output::{OutputFile, OutputPath};
use ecc_sim::poincare::{GaitCriteria, PoincareConfig};
use ecc_sim::scenario::AnyScenario;
use ecc_sim::walker::WalkerModel;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// Options every analysis takes.
#[derive(Debug, Args, Clone)]
pub struct CommonArgs {
    /// Worker threads (default: one per core). The results do not depend on it.
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// The table as CSV (default: `<scenario>-<command>.csv` in the current directory).
    #[arg(long, value_name = "PATH")]
    pub csv: Option<PathBuf>,
    /// The chart as PNG (default: `<scenario>-<command>.png` in the current directory).
    #[arg(long, value_name = "PATH", conflicts_with = "no_png")]
    pub png: Option<PathBuf>,
    /// Do not draw the chart.
    #[arg(long)]
    pub no_png: bool,
    /// No progress bar (it is also hidden when stderr is not a terminal).
    #[arg(long, short)]
    pub quiet: bool,
}

/// `ecc-sim bifurcation`.
#[derive(Debug, Args)]
pub struct BifurcationArgs {
    /// A named scenario or a TOML scenario file.
    pub scenario: String,
    /// The parameter to vary (a model parameter such as the slope `phi`, or a controller gain).
    #[arg(long, value_name = "NAME")]
    pub param: String,
    /// First value.
    #[arg(long, value_name = "X", allow_negative_numbers = true)]
    pub from: f64,
    /// Last value.
    #[arg(long, value_name = "X", allow_negative_numbers = true)]
    pub to: f64,
    /// Number of values, evenly spaced from `--from` to `--to` inclusive.
    #[arg(long, value_name = "N", default_value_t = 200)]
    pub steps: usize,
    /// Steps walked per value before the recorded window.
    #[arg(long, value_name = "N", default_value_t = 200)]
    pub transient: u32,
    /// Steps recorded per value.
    #[arg(long, value_name = "N", default_value_t = 64)]
    pub window: u32,
    /// Periodicity tolerance on the section (rad, rad/s).
    #[arg(long, value_name = "TOL", default_value_t = 1e-6)]
    pub tol: f64,
    /// Do not locate the period doublings (only the diagram).
    #[arg(long)]
    pub no_locate: bool,
    /// What the chart plots against the parameter: the step period `period` or a section
    /// coordinate `x0` (theta2+ - theta1+), `x1` (dtheta1+), `x2` (dtheta2+).
    #[arg(long, value_name = "Y", default_value = "period")]
    pub plot: String,
    #[command(flatten)]
    pub common: CommonArgs,
}

/// `ecc-sim basin`.
#[derive(Debug, Args)]
pub struct BasinArgs {
    /// A named scenario or a TOML scenario file.
    pub scenario: String,
    /// The x axis: section coordinate 0 (theta2+ - theta1+), 1 (dtheta1+) or 2 (dtheta2+).
    #[arg(long, value_name = "I", default_value_t = 0)]
    pub x_axis: usize,
    /// The y axis.
    #[arg(long, value_name = "I", default_value_t = 1)]
    pub y_axis: usize,
    /// x range `A:B` (default: the cycle's value ± 50 %).
    #[arg(long, value_name = "A:B", allow_hyphen_values = true)]
    pub x_range: Option<String>,
    /// y range `A:B` (default: the cycle's value ± 50 %).
    #[arg(long, value_name = "A:B", allow_hyphen_values = true)]
    pub y_range: Option<String>,
    /// Cells per axis.
    #[arg(long, value_name = "N", default_value_t = 64)]
    pub cells: usize,
    /// The third coordinate (default: the cycle's own).
    #[arg(long, value_name = "X", allow_negative_numbers = true)]
    pub fixed: Option<f64>,
    /// Steps per cell at most.
    #[arg(long, value_name = "N", default_value_t = 30)]
    pub max_steps: u32,
    /// Converged within this distance of the cycle (max norm, rad and rad/s).
    #[arg(long, value_name = "TOL", default_value_t = 1e-3)]
    pub conv_tol: f64,
    #[command(flatten)]
    pub common: CommonArgs,
}

/// `ecc-sim mfpt`.
#[derive(Debug, Args)]
pub struct MfptArgs {
    /// Named scenarios or TOML scenario files, side by side (e.g. `fig3 fig6 fig7 fig9`).
    #[arg(required = true)]
    pub scenarios: Vec<String>,
    /// What changes from step to step: `slope` (each step's slope, sigma in rad) or `height`
    /// (each foothold's height below the one before, sigma in m).
    #[arg(long, value_name = "KIND", default_value = "slope")]
    pub ground: Ground,
    /// Standard deviations `A:B` (rad for `--ground slope`, m for `height`), `--sigmas` values
    /// evenly spaced.
    #[arg(
        long,
        value_name = "A:B",
        default_value = "0:0.01",
        allow_hyphen_values = true
    )]
    pub sigma: String,
    /// Number of sigma values.
    #[arg(long, value_name = "N", default_value_t = 6)]
    pub sigmas: usize,
    /// Rollouts per sigma.
    #[arg(long, value_name = "N", default_value_t = 200)]
    pub rollouts: u32,
    /// Steps per rollout at most.
    #[arg(long, value_name = "N", default_value_t = 1000)]
    pub cap: u32,
    /// Seed of the random ground.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub seed: u64,
    /// Also the estimate of the discretised step-to-step Markov chain at every sigma > 0
    /// (`--ground slope` only), beside Monte Carlo: its MFPT from the cycle and its second
    /// eigenvalue (docs/analysis.md).
    #[arg(long)]
    pub markov: bool,
    /// The chain's mesh: nodes along the pilot cloud's four principal axes, widest first.
    #[arg(
        long,
        value_name = "A,B,C,D",
        default_value = "20,16,10,4",
        requires = "markov"
    )]
    pub markov_nodes: String,
    #[command(flatten)]
    pub common: CommonArgs,
}

/// `--markov-nodes A,B,C,D`.
fn parse_nodes(v: &str) -> Result<[usize; 4], CliError> {
    let bad = || {
        option(
            "--markov-nodes",
            format!("`{v}` is not four comma-separated node counts (e.g. 20,16,10,4)"),
        )
    };
    let parts: Vec<usize> = v
        .split(',')
        .map(|p| p.trim().parse::<usize>().map_err(|_| bad()))
        .collect::<Result<_, _>>()?;
    <[usize; 4]>::try_from(parts).map_err(|_| bad())
}

/// `ecc-sim design-map`.
#[derive(Debug, Args)]
pub struct DesignArgs {
    /// A named scenario or a TOML scenario file.
    pub scenario: String,
    /// The x parameter `NAME=A:B` (e.g. `lambda=0.1:0.6`).
    #[arg(long, value_name = "NAME=A:B", allow_hyphen_values = true)]
    pub x: String,
    /// The y parameter `NAME=A:B`.
    #[arg(long, value_name = "NAME=A:B", allow_hyphen_values = true)]
    pub y: String,
    /// Cells per axis.
    #[arg(long, value_name = "N", default_value_t = 16)]
    pub cells: usize,
    /// The metric the chart shows: speed, period, length, spectral_radius, max_abs_u1,
    /// max_abs_u2, zmp_range, cost_of_transport, mfpt.
    #[arg(long, value_name = "NAME", default_value = "speed")]
    pub metric: String,
    /// Also the MFPT of every gait at this roughness (rad for `--mfpt-ground slope`, m for
    /// `height`).
    #[arg(long, value_name = "SIGMA")]
    pub mfpt_sigma: Option<f64>,
    /// What changes from step to step for `--mfpt-sigma`: `slope` or `height`.
    #[arg(long, value_name = "KIND", default_value = "slope")]
    pub mfpt_ground: Ground,
    /// Rollouts per cell for `--mfpt-sigma`.
    #[arg(long, value_name = "N", default_value_t = 50)]
    pub rollouts: u32,
    /// Steps per rollout at most for `--mfpt-sigma`.
    #[arg(long, value_name = "N", default_value_t = 500)]
    pub cap: u32,
    /// Seed of the random ground.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub seed: u64,
    /// Warm-up steps for Newton's first guess in each row.
    #[arg(long, value_name = "N", default_value_t = 20)]
    pub warmup: u32,
    #[command(flatten)]
    pub common: CommonArgs,
}

fn option(option: &'static str, message: impl Into<String>) -> CliError {
    CliError::Option {
        option,
        message: message.into(),
    }
}

fn analysis_error(e: AnalysisError) -> CliError {
    match e {
        AnalysisError::Interrupted => {
            interrupted_error("before anything was computed; nothing was written".into())
        }
        AnalysisError::Param(err) => CliError::Param {
            context: "simulation settings",
            err,
        },
        other => option("analysis", other.to_string()),
    }
}

fn interrupted_error(message: String) -> CliError {
    CliError::Interrupted {
        signal: interrupt::received().unwrap_or(interrupt::Signal::Int),
        message,
    }
}

/// A range `A:B`.
fn parse_range(opt: &'static str, s: &str) -> Result<(f64, f64), CliError> {
    let (a, b) = s
        .split_once(':')
        .ok_or_else(|| option(opt, format!("`{s}` is not a range A:B")))?;
    let num = |t: &str| {
        t.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| option(opt, format!("`{t}` in `{s}` is not a finite number")))
    };
    Ok((num(a)?, num(b)?))
}

/// The checked outputs of a command: the CSV and (unless `--no-png`) the PNG.
struct Outputs {
    csv: OutputPath,
    png: Option<OutputPath>,
}

fn outputs(c: &CommonArgs, name: &str, command: &str) -> Result<Outputs, CliError> {
    let default = |ext: &str| PathBuf::from(format!("{name}-{command}.{ext}"));
    let csv = check_output(c.csv.as_deref().unwrap_or(&default("csv")))?;
    let png = if c.no_png {
        None
    } else {
        Some(check_output(c.png.as_deref().unwrap_or(&default("png")))?)
    };
    check_distinct_outputs(&[(Some(&csv), "--csv"), (png.as_ref(), "--png")])?;
    Ok(Outputs { csv, png })
}

/// Runs `f` on a pool of `threads` threads (default: rayon's, one per core).
fn on_threads<R: Send>(threads: Option<usize>, f: impl FnOnce() -> R + Send) -> Result<R, CliError> {
    match threads {
        None => Ok(f()),
        Some(0) => Err(option("--threads", "must be at least 1")),
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map(|p| p.install(f))
            .map_err(|e| option("--threads", e.to_string())),
    }
}

/// A CSV text field, quoted when it holds a comma, quote or line break.
fn csv_text(w: &mut dyn Write, s: &str) -> io::Result<()> {
    if s.contains([',', '"', '\n', '\r']) {
        write!(w, "\"{}\"", s.replace('"', "\"\""))
    } else {
        w.write_all(s.as_bytes())
    }
}

fn num(w: &mut dyn Write, v: f64) -> io::Result<()> {
    csv_num(w, v)
}

fn write_png(
    out: &Option<OutputPath>,
    png: Result<Vec<u8>, ecc_plot::PlotError>,
) -> Result<Option<String>, CliError> {
    let Some(path) = out else { return Ok(None) };
    let bytes = match png {
        Ok(b) => b,
        // A table without a single point to draw (every value fell, every cell without a gait)
        // is a result: the CSV says it, and no chart is drawn.
        Err(e @ (ecc_plot::PlotError::EmptyData { .. } | ecc_plot::PlotError::NoFiniteData { .. })) => {
            return Ok(Some(format!("{} not drawn: {e}", path.path().display())));
        }
        Err(e) => {
            return Err(CliError::Output {
                path: path.path().to_path_buf(),
                message: format!("cannot draw the chart: {e}"),
            })
        }
    };
    write_output(path, |f: &mut OutputFile| f.write_all(&bytes))?;
    Ok(Some(path.path().display().to_string()))
}

fn finish(
    w: &mut impl Write,
    csv: &Path,
    png: Option<String>,
    rows: usize,
    complete: bool,
    what: &str,
    done: usize,
) -> Result<(), CliError> {
    out!(w, "csv:        {} ({rows} rows)", csv.display());
    if let Some(p) = png {
        out!(w, "png:        {p}");
    }
    if !complete {
        return Err(interrupted_error(format!(
            "stopped after {done} {what}; the partial table (the rest marked not_computed) and its chart were written"
        )));
    }
    Ok(())
}

/// The gait's cycle ([`bifurcation::attractor`] with the default settings), its failure as the
/// command's error.
fn cycle_of<S: CliScenario>(
    s: &S,
    map: &WalkerMap<S>,
    stop: &mut dyn FnMut() -> bool,
) -> Result<bifurcation::Orbit, CliError> {
    bifurcation::attractor(map, &BifurcationConfig::default(), stop).map_err(|e| match e {
        CycleError::Interrupted => {
            interrupted_error("while finding the gait's cycle; nothing was written".into())
        }
        CycleError::NotFound(err) => CliError::NoFixedPoint {
            scenario: s.name().into(),
            err,
        },
    })
}

fn header<S: CliScenario>(w: &mut impl Write, s: &S) {
    out!(w, "scenario:   {} — {}", s.name(), s.description());
    out!(w, "controller: {}", s.controller_line());
}

// ---------------------------------------------------------------------------------------------
// bifurcation

pub(super) fn bifurcation(a: &BifurcationArgs, w: &mut impl Write) -> Result<(), CliError> {
    match load_any(&a.scenario)? {
        AnyScenario::Compass(s) => bifurcation_of(&s, a, w),
        AnyScenario::Kneed(s) => bifurcation_of(&s, a, w),
    }
}

fn bifurcation_of<S: CliScenario>(s: &S, a: &BifurcationArgs, w: &mut impl Write) -> Result<(), CliError> {
    let plot_y = match a.plot.as_str() {
        "period" => None,
        "x0" => Some(0),
        "x1" => Some(1),
        "x2" => Some(2),
        other => {
            return Err(option(
                "--plot",
                format!("`{other}` is not one of period, x0, x1, x2"),
            ))
        }
    };
    if a.window < 2 {
        return Err(option("--window", "at least 2 recorded steps"));
    }
    if !(a.tol.is_finite() && a.tol > 0.0) {
        return Err(option("--tol", "must be a positive number"));
    }
    let family = WalkerFamily::new(s.clone(), &a.param).map_err(|e| option("--param", e.to_string()))?;
    let values = linspace("--steps", a.from, a.to, a.steps).map_err(|e| option("--steps", e.to_string()))?;
    let outs = outputs(&a.common, s.name(), "bifurcation")?;
    let cfg = BifurcationConfig {
        transient: a.transient,
        window: a.window,
        tol: a.tol,
        max_period: a.window / 2,
        locate: !a.no_locate,
        ..BifurcationConfig::default()
    };
    header(w, s);
    out!(
        w,
        "diagram:    {} from {} to {}, {} values, {} transient + {} recorded steps each",
        a.param,
        a.from,
        a.to,
        values.len(),
        a.transient,
        a.window
    );
    let pb = bar(
        progress_enabled(a.common.quiet),
        values.len() as u64,
        "bifurcation".into(),
    );
    let progress = |n| pb.inc(n);
    let ctl = Control {
        stop: &interrupt::interrupted,
        progress: &progress,
    };
    let d = on_threads(a.common.threads, || {
        bifurcation::diagram(&family, &values, &cfg, &ctl)
    })?
    .map_err(analysis_error)?;
    pb.finish_and_clear();

    // The regimes in words: runs of consecutive values with the same regime.
    let label = |st: &RowStatus| match st {
        RowStatus::Walking(r) => match r {
            Regime::Periodic(k) => format!("period {k}"),
            other => other.to_string(),
        },
        RowStatus::Fell { .. } => "fell".into(),
        RowStatus::Invalid(_) => "invalid".into(),
        RowStatus::NotComputed => "not computed".into(),
    };
    let mut i = 0;
    while i < d.rows.len() {
        let l = label(&d.rows[i].status);
        let mut j = i;
        while j + 1 < d.rows.len() && label(&d.rows[j + 1].status) == l {
            j += 1;
        }
        out!(
            w,
            "  {} {:.7} .. {:.7}: {l} ({} values)",
            a.param,
            d.rows[i].value,
            d.rows[j].value,
            j - i + 1
        );
        i = j + 1;
    }
    for db in &d.doublings {
        match db.value {
            Some(v) => out!(
                w,
                "period doubling {} -> {} at {} = {:.9} (multiplier of the period-{} orbit {:.6} -> {:.6} across [{:.9}, {:.9}], {} bisections)",
                db.k,
                2 * db.k,
                a.param,
                v,
                db.k,
                db.multipliers.0,
                db.multipliers.1,
                db.bracket.0,
                db.bracket.1,
                db.bisections
            ),
            None => out!(
                w,
                "period doubling {} -> {} between {} = {:.7} and {:.7}: not confirmed ({})",
                db.k,
                2 * db.k,
                a.param,
                db.bracket.0,
                db.bracket.1,
                db.note
            ),
        }
    }
    if d.doublings.is_empty() {
        out!(w, "no period doubling between consecutive periodic values");
    }

    let mut n_rows = 0;
    write_output(&outs.csv, |f| {
        writeln!(
            f,
            "{},status,period,fell_after,why,step,step_period,length,x0,x1,x2",
            a.param
        )?;
        for r in &d.rows {
            let (status, period, after, why) = match &r.status {
                RowStatus::Walking(Regime::Periodic(k)) => ("periodic", k.to_string(), String::new(), ""),
                RowStatus::Walking(g) => (
                    if *g == Regime::Unsettled {
                        "unsettled"
                    } else {
                        "aperiodic"
                    },
                    String::new(),
                    String::new(),
                    "",
                ),
                RowStatus::Fell { after, why } => ("fell", String::new(), after.to_string(), why.as_str()),
                RowStatus::Invalid(why) => ("invalid", String::new(), String::new(), why.as_str()),
                RowStatus::NotComputed => ("not_computed", String::new(), String::new(), ""),
            };
            let head = |f: &mut OutputFile| -> io::Result<()> {
                num(f, r.value)?;
                write!(f, ",{status},{period},{after},")?;
                csv_text(f, why)
            };
            if r.points.is_empty() {
                head(f)?;
                writeln!(f, ",,,,,,")?;
                n_rows += 1;
            }
            for (k, p) in r.points.iter().enumerate() {
                head(f)?;
                write!(f, ",{k},")?;
                for (i, v) in [p.period, p.length, p.x_next[0], p.x_next[1], p.x_next[2]]
                    .into_iter()
                    .enumerate()
                {
                    if i > 0 {
                        f.write_all(b",")?;
                    }
                    num(f, v)?;
                }
                writeln!(f)?;
                n_rows += 1;
            }
        }
        Ok(())
    })?;
    let points: Vec<(f64, f64)> = d
        .rows
        .iter()
        .flat_map(|r| {
            r.points
                .iter()
                .map(move |p| (r.value, plot_y.map_or(p.period, |i| p.x_next[i])))
        })
        .collect();
    let marks: Vec<(f64, String)> = d
        .doublings
        .iter()
        .filter_map(|db| db.value.map(|v| (v, format!("{}->{}", db.k, 2 * db.k))))
        .collect();
    let png = outs.png.as_ref().map(|_| {
        ecc_plot::scatter(
            &ecc_plot::Axes::new(
                format!("{}: bifurcation over {}", s.name(), a.param),
                a.param.clone(),
                match plot_y {
                    None => "step period (s)",
                    Some(i) => COORD[i],
                },
            ),
            &points,
            &marks,
        )
    });
    let png_path = match png {
        Some(p) => write_png(&outs.png, p)?,
        None => None,
    };
    let done = d
        .rows
        .iter()
        .filter(|r| r.status != RowStatus::NotComputed)
        .count();
    finish(w, outs.csv.path(), png_path, n_rows, d.complete, "values", done)
}

// ---------------------------------------------------------------------------------------------
// basin

pub(super) fn basin(a: &BasinArgs, w: &mut impl Write) -> Result<(), CliError> {
    match load_any(&a.scenario)? {
        AnyScenario::Compass(s) => basin_of(&s, a, w),
        AnyScenario::Kneed(s) => basin_of(&s, a, w),
    }
}

const COORD: [&str; 3] = ["theta2+ - theta1+ (rad)", "dtheta1+ (rad/s)", "dtheta2+ (rad/s)"];

fn basin_of<S: CliScenario>(s: &S, a: &BasinArgs, w: &mut impl Write) -> Result<(), CliError> {
    if a.x_axis > 2 || a.y_axis > 2 || a.x_axis == a.y_axis {
        return Err(option(
            "--x-axis",
            "--x-axis and --y-axis are two different section coordinates out of 0, 1, 2",
        ));
    }
    if a.cells == 0 || a.cells > 4096 {
        return Err(option("--cells", "between 1 and 4096 per axis"));
    }
    if !(a.conv_tol.is_finite() && a.conv_tol > 0.0) {
        return Err(option("--conv-tol", "must be a positive number"));
    }
    let xr = a
        .x_range
        .as_deref()
        .map(|r| parse_range("--x-range", r))
        .transpose()?;
    let yr = a
        .y_range
        .as_deref()
        .map(|r| parse_range("--y-range", r))
        .transpose()?;
    let outs = outputs(&a.common, s.name(), "basin")?;
    let map = WalkerMap::new(s.clone()).map_err(analysis_error)?;
    header(w, s);
    let cycle = cycle_of(s, &map, &mut interrupt::interrupted)?;
    let c = cycle.points[0];
    out!(
        w,
        "cycle:      period {} , x* = [{:.6}, {:.6}, {:.6}], spectral radius {:.4}",
        cycle.k,
        c[0],
        c[1],
        c[2],
        cycle.spectral_radius()
    );
    let around = |v: f64| (v - 0.5 * v.abs().max(0.1), v + 0.5 * v.abs().max(0.1));
    let (x0, x1) = xr.unwrap_or_else(|| around(c[a.x_axis]));
    let (y0, y1) = yr.unwrap_or_else(|| around(c[a.y_axis]));
    let cfg = BasinConfig {
        axes: [a.x_axis, a.y_axis],
        xs: linspace("--x-range", x0, x1, a.cells).map_err(analysis_error)?,
        ys: linspace("--y-range", y0, y1, a.cells).map_err(analysis_error)?,
        fixed: a.fixed,
        max_steps: a.max_steps,
        conv_tol: a.conv_tol,
    };
    let n = a.cells * a.cells;
    let pb = bar(progress_enabled(a.common.quiet), n as u64, "basin".into());
    let progress = |k| pb.inc(k);
    let ctl = Control {
        stop: &interrupt::interrupted,
        progress: &progress,
    };
    let b = on_threads(a.common.threads, || basin::basin(&map, &cycle.points, &cfg, &ctl))?
        .map_err(analysis_error)?;
    pb.finish_and_clear();
    let count = |name: &str| b.cells.iter().filter(|c| c.name() == name).count();
    out!(
        w,
        "grid:       {} x {} cells, x = {} in [{x0}, {x1}], y = {} in [{y0}, {y1}], {} = {} fixed, <= {} steps",
        a.cells,
        a.cells,
        COORD[a.x_axis],
        COORD[a.y_axis],
        COORD[b.fixed.0],
        b.fixed.1,
        a.max_steps
    );
    out!(
        w,
        "cells:      converged {}, fell {}, undecided {}, not computed {} (basin fraction {:.4})",
        count("converged"),
        count("fell"),
        count("undecided"),
        count("not_computed"),
        b.converged_fraction()
    );
    write_output(&outs.csv, |f| {
        writeln!(f, "i,j,x,y,fixed,fate,steps,why")?;
        for (k, fate) in b.cells.iter().enumerate() {
            let (i, j) = (k % a.cells, k / a.cells);
            write!(f, "{i},{j},")?;
            num(f, cfg.xs[i])?;
            f.write_all(b",")?;
            num(f, cfg.ys[j])?;
            f.write_all(b",")?;
            num(f, b.fixed.1)?;
            write!(f, ",{},{},", fate.name(), fate.steps())?;
            if let Fate::Fell { why, .. } = fate {
                csv_text(f, why)?;
            }
            writeln!(f)?;
        }
        Ok(())
    })?;
    // Categories: converged, fell in the first step, in 2-5 steps, later, undecided.
    let legend: Vec<String> = [
        "converged",
        "fell in step 1",
        "fell in steps 2-5",
        "fell later",
        "undecided",
    ]
    .map(String::from)
    .to_vec();
    let cats: Vec<u16> = b
        .cells
        .iter()
        .map(|f| match f {
            Fate::Converged { .. } => 0,
            Fate::Fell { steps: 0, .. } => 1,
            Fate::Fell { steps: 1..=4, .. } => 2,
            Fate::Fell { .. } => 3,
            Fate::Undecided => 4,
            Fate::NotComputed => u16::MAX,
        })
        .collect();
    let png = match &outs.png {
        Some(_) => write_png(
            &outs.png,
            ecc_plot::category_map(
                &ecc_plot::Axes::new(
                    format!("{}: basin of attraction (<= {} steps)", s.name(), a.max_steps),
                    COORD[a.x_axis],
                    COORD[a.y_axis],
                ),
                a.cells,
                a.cells,
                (x0, x1),
                (y0, y1),
                &cats,
                &legend,
            ),
        )?,
        None => None,
    };
    let done = n - count("not_computed");
    finish(w, outs.csv.path(), png, n, b.complete, "cells", done)
}

// ---------------------------------------------------------------------------------------------
// mfpt

pub(super) fn mfpt(a: &MfptArgs, w: &mut impl Write) -> Result<(), CliError> {
    let (s0, s1) = parse_range("--sigma", &a.sigma)?;
    let sigmas = linspace("--sigmas", s0, s1, a.sigmas).map_err(|e| option("--sigmas", e.to_string()))?;
    if sigmas.iter().any(|s| *s < 0.0) {
        return Err(option("--sigma", "standard deviations must be >= 0"));
    }
    let scenarios: Vec<AnyScenario> = a
        .scenarios
        .iter()
        .map(|n| load_any(n))
        .collect::<Result<_, _>>()?;
    let name = if scenarios.len() == 1 {
        scenarios[0].name().to_string()
    } else {
        "compare".to_string()
    };
    let markov = if a.markov {
        if a.ground != Ground::Slope {
            return Err(option(
                "--markov",
                "the chain is built for rough slopes (--ground slope): with step heights the \
                 post-impact state is not the section point and its slope",
            ));
        }
        let m = MarkovConfig {
            nodes: parse_nodes(&a.markov_nodes)?,
            seed: a.seed,
            ..MarkovConfig::default()
        };
        m.validate()
            .map_err(|e| option("--markov-nodes", e.to_string()))?;
        Some(m)
    } else {
        None
    };
    let outs = outputs(&a.common, &name, "mfpt")?;
    let cfg = TerrainConfig {
        ground: a.ground,
        sigmas,
        rollouts: a.rollouts,
        cap: a.cap,
        seed: a.seed,
        level: 0.95,
    };
    // The chain reports one unit per mesh node (and one for the cycle's own row).
    let chain_nodes = markov.map_or(0, |m| m.nodes.iter().product::<usize>() as u64 + 1);
    let chain_sigmas = cfg.sigmas.iter().filter(|s| **s > 0.0).count() as u64;
    let total = scenarios.len() as u64
        * (cfg.sigmas.len() as u64 * u64::from(a.rollouts) + chain_sigmas * chain_nodes);
    let what = if markov.is_some() {
        "rollouts and chain nodes"
    } else {
        "rollouts"
    };
    let pb = bar(progress_enabled(a.common.quiet), total, what.into());
    let progress = |k| pb.inc(k);
    let ctl = Control {
        stop: &interrupt::interrupted,
        progress: &progress,
    };
    let mut tables = Vec::new();
    let mut complete = true;
    for sc in &scenarios {
        if !complete {
            break;
        }
        let t = match sc {
            AnyScenario::Compass(s) => mfpt_of(s, &cfg, markov.as_ref(), a, &ctl, &pb, w)?,
            AnyScenario::Kneed(s) => mfpt_of(s, &cfg, markov.as_ref(), a, &ctl, &pb, w)?,
        };
        // A chain skipped for a stop between two sigmas has no row to say so: the flag does.
        complete &= t.1.complete && t.2.iter().flatten().all(|c| c.complete) && !(ctl.stop)();
        tables.push(t);
    }
    pb.finish_and_clear();
    let mut n_rows = 0;
    write_output(&outs.csv, |f| {
        write!(
            f,
            "scenario,ground,sigma,rollouts,falls,steps,mfpt,mfpt_lo,mfpt_hi,max_fall_steps,cap,seed"
        )?;
        if markov.is_some() {
            f.write_all(b",markov_mfpt,markov_lambda2,markov_states,markov_outside,markov_pilot_falls")?;
        }
        writeln!(f)?;
        for (sc, t, chain) in &tables {
            for (i, r) in t.rows.iter().enumerate() {
                csv_text(f, sc)?;
                write!(f, ",{},", a.ground.name())?;
                num(f, r.sigma)?;
                write!(f, ",{},{},{},", r.rollouts, r.falls, r.steps)?;
                num(f, r.mfpt.mean)?;
                f.write_all(b",")?;
                num(f, r.mfpt.lo)?;
                f.write_all(b",")?;
                num(f, r.mfpt.hi)?;
                write!(f, ",{},{},{}", r.max_fall_steps, a.cap, a.seed)?;
                if markov.is_some() {
                    // NaN where the chain was not built (sigma 0, a walk that does not hold)
                    // or was stopped.
                    let c = chain.get(i).and_then(Option::as_ref).filter(|c| c.complete);
                    for v in [
                        c.map_or(f64::NAN, |c| c.mfpt_start),
                        c.map_or(f64::NAN, |c| c.lambda2),
                    ] {
                        f.write_all(b",")?;
                        num(f, v)?;
                    }
                    write!(f, ",{},", c.map_or(0, |c| c.states))?;
                    num(f, c.map_or(f64::NAN, |c| c.outside))?;
                    write!(f, ",{}", c.map_or(0, |c| c.pilot_falls))?;
                }
                writeln!(f)?;
                n_rows += 1;
            }
        }
        Ok(())
    })?;
    let mut series: Vec<ecc_plot::Series> = tables
        .iter()
        .map(|(sc, t, _)| ecc_plot::Series {
            name: if markov.is_some() {
                format!("{sc} (Monte Carlo)")
            } else {
                sc.clone()
            },
            points: t
                .rows
                .iter()
                .map(|r| (r.sigma, r.mfpt.mean, r.mfpt.lo, r.mfpt.hi))
                .collect(),
        })
        .collect();
    if markov.is_some() {
        for (sc, t, chain) in &tables {
            let points = t
                .rows
                .iter()
                .zip(chain)
                .filter_map(|(r, c)| {
                    let c = c.as_ref().filter(|c| c.complete && c.mfpt_start.is_finite())?;
                    Some((r.sigma, c.mfpt_start, f64::NAN, f64::NAN))
                })
                .collect();
            series.push(ecc_plot::Series {
                name: format!("{sc} (Markov chain)"),
                points,
            });
        }
    }
    let png = match &outs.png {
        Some(_) => write_png(
            &outs.png,
            ecc_plot::lines(
                &ecc_plot::Axes::new(
                    format!(
                        "mean first-passage time on rough ground ({} rollouts, cap {})",
                        a.rollouts, a.cap
                    ),
                    match a.ground {
                        Ground::Slope => "slope standard deviation sigma (rad)",
                        Ground::Height => "step-height standard deviation sigma (m)",
                    },
                    "MFPT (steps)",
                ),
                &series,
                true,
            ),
        )?,
        None => None,
    };
    let done: u64 = tables
        .iter()
        .flat_map(|(_, t, _)| t.rows.iter())
        .map(|r| u64::from(r.rollouts))
        .sum();
    finish(
        w,
        outs.csv.path(),
        png,
        n_rows,
        complete,
        "rollouts",
        done as usize,
    )
}

/// The chain's estimate at each sigma of a table: `None` where it was not built (sigma 0, or
/// stopped before it).
type ChainColumn = Vec<Option<MarkovMfpt>>;

fn mfpt_of<S: CliScenario>(
    s: &S,
    cfg: &TerrainConfig,
    markov: Option<&MarkovConfig>,
    a: &MfptArgs,
    ctl: &Control,
    pb: &indicatif::ProgressBar,
    w: &mut impl Write,
) -> Result<(String, terrain::Terrain, ChainColumn), CliError> {
    let map = WalkerMap::new(s.clone()).map_err(analysis_error)?;
    pb.suspend(|| header(w, s));
    let cycle = cycle_of(s, &map, &mut || (ctl.stop)())?;
    let start = s.model().state_from_section(&cycle.points[0]);
    let t = on_threads(a.common.threads, || terrain::mfpt(s, &start, cfg, ctl))?.map_err(analysis_error)?;
    // The chain at each sigma > 0, after the Monte Carlo (whose table is kept if stopped here).
    let mut chain: ChainColumn = Vec::new();
    let mut chain_notes: Vec<Option<String>> = Vec::new();
    if let Some(m) = markov.filter(|_| t.complete) {
        for r in &t.rows {
            if r.sigma <= 0.0 || (ctl.stop)() {
                chain.push(None);
                chain_notes.push(None);
                continue;
            }
            let c = MarkovConfig { sigma: r.sigma, ..*m };
            match on_threads(a.common.threads, || markov::markov_mfpt(s, &start, &c, ctl))? {
                Ok(e) => {
                    chain_notes.push(None);
                    chain.push(Some(e));
                }
                // A walk that does not hold at this sigma has no chain to build: a result, said
                // on its row, not an error of the command.
                Err(e) => {
                    chain_notes.push(Some(e.to_string()));
                    chain.push(None);
                }
            }
        }
    }
    pb.suspend(|| {
        out!(
            w,
            "  slope phi0 = {} rad, cycle of period {}; rough {}: sigma ({}), falls/rollouts, MFPT (steps) [95 % interval]:",
            t.phi0,
            cycle.k,
            a.ground.name(),
            a.ground.unit()
        );
        for (i, r) in t.rows.iter().enumerate() {
            let fmt = |v: f64| if v.is_finite() { format!("{v:.1}") } else { "inf".into() };
            let chain_says = match (chain.get(i).and_then(Option::as_ref), chain_notes.get(i)) {
                (Some(c), _) if c.complete && c.lambda2 >= 1.0 => format!(
                    "   chain: a fall rate below its mesh's resolution (lambda2 {:.5})",
                    c.lambda2
                ),
                (Some(c), _) if c.complete && c.mfpt_start.is_nan() => format!(
                    "   chain: no estimate (lambda2 {:.5}): its iterations did not settle, or its \
                     distribution's mass went negative",
                    c.lambda2
                ),
                (Some(c), _) if c.complete => format!(
                    "   chain {} (lambda2 {:.5}, {} states){}",
                    fmt(c.mfpt_start),
                    c.lambda2,
                    c.states,
                    if markov.is_some_and(|m| c.pilot_falls < m.pilot_falls) {
                        format!(
                            "; its pilot fell only {} times in {} steps: the mesh may not reach \
                             the states the walk falls from (likely too long)",
                            c.pilot_falls, c.pilot_steps
                        )
                    } else {
                        String::new()
                    }
                ),
                (Some(_), _) => "   chain: stopped".into(),
                (None, Some(Some(why))) => format!("   chain: not built ({why})"),
                _ => String::new(),
            };
            out!(
                w,
                "  {:>9.5}  {:>5}/{:<5}  {:>10} [{}, {}]{}",
                r.sigma,
                r.falls,
                r.rollouts,
                fmt(r.mfpt.mean),
                fmt(r.mfpt.lo),
                fmt(r.mfpt.hi),
                chain_says
            );
        }
    });
    Ok((s.name().to_string(), t, chain))
}

// ---------------------------------------------------------------------------------------------
// design-map

pub(super) fn design_map(a: &DesignArgs, w: &mut impl Write) -> Result<(), CliError> {
    match load_any(&a.scenario)? {
        AnyScenario::Compass(s) => design_of(&s, a, w),
        AnyScenario::Kneed(s) => design_of(&s, a, w),
    }
}

const METRICS: [&str; 9] = [
    "speed",
    "period",
    "length",
    "spectral_radius",
    "max_abs_u1",
    "max_abs_u2",
    "zmp_range",
    "cost_of_transport",
    "mfpt",
];

fn metric_of(m: &design::Metrics, name: &str) -> f64 {
    match name {
        "speed" => m.speed,
        "period" => m.period,
        "length" => m.length,
        "spectral_radius" => m.spectral_radius,
        "max_abs_u1" => m.max_abs_u1,
        "max_abs_u2" => m.max_abs_u2,
        "zmp_range" => m.zmp[1] - m.zmp[0],
        "cost_of_transport" => m.cost_of_transport,
        _ => m.mfpt,
    }
}

fn param_range(opt: &'static str, s: &str) -> Result<(String, f64, f64), CliError> {
    let (name, r) = s
        .split_once('=')
        .ok_or_else(|| option(opt, format!("`{s}` is not NAME=A:B")))?;
    let (a, b) = parse_range(opt, r)?;
    Ok((name.trim().to_string(), a, b))
}

fn design_of<S: CliScenario>(s: &S, a: &DesignArgs, w: &mut impl Write) -> Result<(), CliError> {
    if !METRICS.contains(&a.metric.as_str()) {
        return Err(option(
            "--metric",
            format!("`{}` is not one of {}", a.metric, METRICS.join(", ")),
        ));
    }
    if a.metric == "mfpt" && a.mfpt_sigma.is_none() {
        return Err(option("--metric", "`mfpt` needs --mfpt-sigma"));
    }
    if a.cells == 0 || a.cells > 1024 {
        return Err(option("--cells", "between 1 and 1024 per axis"));
    }
    let (px, x0, x1) = param_range("--x", &a.x)?;
    let (py, y0, y1) = param_range("--y", &a.y)?;
    super::limit_cycle::check_warmup(a.warmup)?;
    let outs = outputs(&a.common, s.name(), "design")?;
    let cfg = DesignConfig {
        px: px.clone(),
        xs: linspace("--x", x0, x1, a.cells).map_err(analysis_error)?,
        py: py.clone(),
        ys: linspace("--y", y0, y1, a.cells).map_err(analysis_error)?,
        warmup: a.warmup,
        poincare: PoincareConfig::default(),
        gait: GaitCriteria::default(),
        mfpt: a.mfpt_sigma.map(|sigma| MfptAt {
            ground: a.mfpt_ground,
            sigma,
            rollouts: a.rollouts,
            cap: a.cap,
            seed: a.seed,
        }),
    };
    header(w, s);
    let n = a.cells * a.cells;
    let pb = bar(progress_enabled(a.common.quiet), n as u64, "design map".into());
    let progress = |k| pb.inc(k);
    let ctl = Control {
        stop: &interrupt::interrupted,
        progress: &progress,
    };
    let d = on_threads(a.common.threads, || design::design_map(s, &cfg, &ctl))?.map_err(analysis_error)?;
    pb.finish_and_clear();
    let count = |name: &str| d.cells.iter().filter(|c| c.status.name() == name).count();
    out!(
        w,
        "grid:       {} = {x0} .. {x1} x {} = {y0} .. {y1}, {} x {} cells",
        px,
        py,
        a.cells,
        a.cells
    );
    if let Some(t) = &cfg.mfpt {
        // The CSV's `mfpt` column does not say on what ground: the run's summary does.
        out!(
            w,
            "mfpt:       rough {} sigma = {} {}, {} rollouts of at most {} steps per gait, seed {}",
            t.ground.name(),
            t.sigma,
            t.ground.unit(),
            t.rollouts,
            t.cap,
            t.seed
        );
    }
    out!(
        w,
        "cells:      stable gait {}, unstable {}, not walking {}, no fixed point {}, invalid {}, not computed {}",
        count("gait"),
        count("unstable"),
        count("not_walking"),
        count("no_fixed_point"),
        count("invalid"),
        count("not_computed")
    );
    if let Some(best) = d
        .cells
        .iter()
        .filter(|c| c.status == CellStatus::Gait)
        .max_by(|p, q| p.metrics.speed.total_cmp(&q.metrics.speed))
    {
        out!(
            w,
            "fastest:    {px} = {:.6}, {py} = {:.6}: {:.4} m/s, spectral radius {:.4}",
            best.x,
            best.y,
            best.metrics.speed,
            best.metrics.spectral_radius
        );
    }
    write_output(&outs.csv, |f| {
        writeln!(
            f,
            "{px},{py},status,speed,period,length,spectral_radius,max_abs_u1,max_abs_u2,zmp_min,zmp_max,cost_of_transport,mfpt,why"
        )?;
        for c in &d.cells {
            num(f, c.x)?;
            f.write_all(b",")?;
            num(f, c.y)?;
            write!(f, ",{}", c.status.name())?;
            let m = &c.metrics;
            for v in [
                m.speed,
                m.period,
                m.length,
                m.spectral_radius,
                m.max_abs_u1,
                m.max_abs_u2,
                m.zmp[0],
                m.zmp[1],
                m.cost_of_transport,
                m.mfpt,
            ] {
                f.write_all(b",")?;
                num(f, v)?;
            }
            f.write_all(b",")?;
            csv_text(f, c.status.why())?;
            writeln!(f)?;
        }
        Ok(())
    })?;
    // The chart shows stable gaits only: the rest (falls, unstable, no gait) is "no gait".
    let values: Vec<f64> = d
        .cells
        .iter()
        .map(|c| {
            if c.status == CellStatus::Gait {
                metric_of(&c.metrics, &a.metric)
            } else {
                f64::NAN
            }
        })
        .collect();
    let png = match &outs.png {
        Some(_) => write_png(
            &outs.png,
            ecc_plot::heat_map(
                &ecc_plot::Axes::new(
                    format!("{}: {} over {} x {}", s.name(), a.metric, px, py),
                    px.clone(),
                    py.clone(),
                ),
                a.cells,
                a.cells,
                (x0, x1),
                (y0, y1),
                &values,
                &a.metric,
            ),
        )?,
        None => None,
    };
    let done = n - count("not_computed");
    finish(w, outs.csv.path(), png, n, d.complete, "cells", done)
}
