//! Design maps: the gait over a grid of two parameters (λ × μ, λ × u⁺, ζ × λ, …).
//!
//! Per cell: the period-1 fixed point by the quasi-Newton method of [`crate::poincare`], started
//! from the fixed point of the previous cell of its row (continuation along x; each row starts
//! from a warm-up walk of the scenario's initial state, so rows are independent and run in
//! parallel), its multipliers, then one step walked on the cycle for the torques, the ZMP range
//! and the cost of transport, and — when asked — the MFPT on rough ground of a given roughness
//! ([`super::terrain`]). Cells without a stable walking gait keep NaN metrics and say why.

use super::terrain::{self, Ground, TerrainConfig};
use super::{invalid, step_config, AnalysisError, Control, Study};
use crate::poincare::{self, GaitCriteria, MapError, PoincareConfig, SectionPoint};
use crate::walker::WalkerModel;
use rayon::prelude::*;

/// The rough-terrain part of a design map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MfptAt {
    /// What changes per step.
    pub ground: Ground,
    /// Standard deviation of the slope (rad) or the foothold height (m).
    pub sigma: f64,
    /// Rollouts per cell.
    pub rollouts: u32,
    /// Steps per rollout at most.
    pub cap: u32,
    /// Seed (each cell uses its own streams of it).
    pub seed: u64,
}

impl MfptAt {
    /// The rough-terrain settings of one cell (one sigma, a 95 % interval).
    pub fn config(&self) -> TerrainConfig {
        TerrainConfig {
            ground: self.ground,
            sigmas: vec![self.sigma],
            rollouts: self.rollouts,
            cap: self.cap,
            seed: self.seed,
            level: 0.95,
        }
    }
}

/// Settings of a design map.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignConfig {
    /// The x parameter's name.
    pub px: String,
    /// Its values.
    pub xs: Vec<f64>,
    /// The y parameter's name.
    pub py: String,
    /// Its values.
    pub ys: Vec<f64>,
    /// Warm-up steps for the first cell of each row (and when continuation fails).
    pub warmup: u32,
    /// Newton and Jacobian settings.
    pub poincare: PoincareConfig,
    /// What counts as a walking gait.
    pub gait: GaitCriteria,
    /// The MFPT per cell, if wanted.
    pub mfpt: Option<MfptAt>,
}

/// What a cell holds.
#[derive(Debug, Clone, PartialEq)]
pub enum CellStatus {
    /// A stable walking gait.
    Gait,
    /// A walking fixed point that is unstable (spectral radius >= 1).
    Unstable,
    /// A stable fixed point that is not a walking gait (why).
    NotWalking(String),
    /// No fixed point found (why).
    NoFixedPoint(String),
    /// The parameter values are invalid (why).
    Invalid(String),
    /// Not computed (stopped first).
    NotComputed,
}

impl CellStatus {
    /// A short name for tables.
    pub fn name(&self) -> &'static str {
        match self {
            CellStatus::Gait => "gait",
            CellStatus::Unstable => "unstable",
            CellStatus::NotWalking(_) => "not_walking",
            CellStatus::NoFixedPoint(_) => "no_fixed_point",
            CellStatus::Invalid(_) => "invalid",
            CellStatus::NotComputed => "not_computed",
        }
    }
    /// Why, for the statuses that say.
    pub fn why(&self) -> &str {
        match self {
            CellStatus::NotWalking(w) | CellStatus::NoFixedPoint(w) | CellStatus::Invalid(w) => w,
            _ => "",
        }
    }
}

/// The metrics of a cell (NaN where not computed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Metrics {
    /// Mean speed, m/s.
    pub speed: f64,
    /// Step period, s.
    pub period: f64,
    /// Step length, m.
    pub length: f64,
    /// Largest multiplier modulus.
    pub spectral_radius: f64,
    /// Largest |u1| over the step, N·m.
    pub max_abs_u1: f64,
    /// Largest |u2| over the step, N·m.
    pub max_abs_u2: f64,
    /// ZMP range over the step, m.
    pub zmp: [f64; 2],
    /// Cost of transport over the step.
    pub cost_of_transport: f64,
    /// MFPT at the configured roughness, steps (`inf`: none fell within the cap).
    pub mfpt: f64,
}

impl Default for Metrics {
    fn default() -> Self {
        Self {
            speed: f64::NAN,
            period: f64::NAN,
            length: f64::NAN,
            spectral_radius: f64::NAN,
            max_abs_u1: f64::NAN,
            max_abs_u2: f64::NAN,
            zmp: [f64::NAN; 2],
            cost_of_transport: f64::NAN,
            mfpt: f64::NAN,
        }
    }
}

/// One cell.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// The x parameter's value.
    pub x: f64,
    /// The y parameter's value.
    pub y: f64,
    /// What it holds.
    pub status: CellStatus,
    /// The fixed point, when one was found.
    pub fixed_point: Option<SectionPoint>,
    /// Its metrics.
    pub metrics: Metrics,
}

/// A design map.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignMap {
    /// Cells row-major with y outer: `cells[j * xs.len() + i]`.
    pub cells: Vec<Cell>,
    /// Whether every cell was computed.
    pub complete: bool,
}

/// One cell, continued from `prev` (status [`CellStatus::NotComputed`] when stopped).
fn cell<S: Study>(
    base: &S,
    cfg: &DesignConfig,
    idx: usize,
    x: f64,
    y: f64,
    prev: Option<&SectionPoint>,
    ctl: &Control,
) -> Cell {
    let mut out = Cell {
        x,
        y,
        status: CellStatus::NotComputed,
        fixed_point: None,
        metrics: Metrics::default(),
    };
    let s = match base.with_param(&cfg.px, x).and_then(|s| s.with_param(&cfg.py, y)) {
        Ok(s) => s,
        Err(e) => {
            out.status = CellStatus::Invalid(e.to_string());
            return out;
        }
    };
    // The cell's own step size and falls, the analysis' Newton settings.
    let mut pc = cfg.poincare;
    pc.sim = step_config(s.sim());
    let mut stop = ctl.stopper();
    let fp = match poincare::continued_fixed_point_interruptible(
        s.model(),
        s.controller(),
        &pc,
        s.x0(),
        prev,
        cfg.warmup,
        &mut stop,
    ) {
        Err(e) => {
            out.status = CellStatus::Invalid(e.to_string());
            return out;
        }
        Ok(Err(MapError::Interrupted)) => return out,
        Ok(Err(e)) => {
            out.status = CellStatus::NoFixedPoint(e.to_string());
            return out;
        }
        Ok(Ok(fp)) => fp,
    };
    out.fixed_point = Some(fp.x);
    let m = &mut out.metrics;
    m.speed = fp.speed;
    m.period = fp.period;
    m.length = fp.length;
    m.spectral_radius = fp.spectral_radius();
    if let Err(why) = fp.walking(&cfg.gait) {
        out.status = CellStatus::NotWalking(why);
        return out;
    }
    if !fp.is_stable() {
        out.status = CellStatus::Unstable;
        return out;
    }
    // One step on the cycle for what the step summary measures.
    let x_star = s.model().state_from_section(&fp.x);
    let one = crate::SimConfig {
        max_steps: Some(1),
        ..step_config(s.sim())
    };
    match crate::run::simulate_interruptible(s.model(), &one, s.controller().clone(), &x_star, &mut stop) {
        Ok(Some(r)) => {
            if let Some(st) = r.steps.first() {
                m.max_abs_u1 = st.max_abs_u1;
                m.max_abs_u2 = st.max_abs_u2;
                m.zmp = st.zmp_range;
                m.cost_of_transport = st.cost_of_transport;
            }
        }
        Ok(None) => return out,
        Err(e) => {
            out.status = CellStatus::Invalid(e.to_string());
            return out;
        }
    }
    if let Some(t) = &cfg.mfpt {
        // The cell's rollouts side by side on the lanes (the cells are the parallel items), each
        // from its own stream: rollout `i` of cell `idx` is stream `idx << 32 | i`.
        let Some(phi0) = s.param("phi") else {
            out.status = CellStatus::Invalid("the walker has no slope `phi`".into());
            return out;
        };
        let spec = terrain::RolloutSpec {
            ground: t.ground,
            phi0,
            sigma: t.sigma,
            cap: t.cap,
        };
        let mut rngs: Vec<_> = (0..t.rollouts)
            .map(|i| terrain::rollout_rng(t.seed, idx, i))
            .collect();
        let Some(done) = terrain::rollouts_of(&s, &x_star, &spec, &mut rngs, &mut stop)
            .into_iter()
            .collect::<Option<Vec<_>>>()
        else {
            return out; // stopped
        };
        m.mfpt = terrain::row(t.sigma, &done, t.config().level).mfpt.mean;
    }
    out.status = CellStatus::Gait;
    out
}

/// Checks the settings.
fn check<S: Study>(base: &S, cfg: &DesignConfig) -> Result<(), AnalysisError> {
    for (what, name) in [("x parameter", &cfg.px), ("y parameter", &cfg.py)] {
        if base.param(name).is_none() {
            base.with_param(name, f64::NAN)?;
            return Err(invalid(
                what,
                format!("`{name}` is not a parameter of this scenario"),
            ));
        }
    }
    if cfg.px == cfg.py {
        return Err(invalid("y parameter", "must differ from the x parameter"));
    }
    if cfg.xs.is_empty() || cfg.ys.is_empty() || cfg.xs.iter().chain(&cfg.ys).any(|v| !v.is_finite()) {
        return Err(invalid("grid", "at least one value per axis, all finite"));
    }
    if let Some(t) = &cfg.mfpt {
        terrain::check(&t.config())?;
    }
    Ok(())
}

/// The cells of the rows `rows` (y indices) of the design map, in parallel over rows: a part of
/// [`design_map`]'s table, the same cell for cell (for a cluster that computes the map in
/// chunks of rows).
///
/// # Errors
/// As [`design_map`]; [`AnalysisError::Invalid`] for rows beyond the grid.
pub fn rows<S: Study>(
    base: &S,
    cfg: &DesignConfig,
    rows: core::ops::Range<usize>,
    ctl: &Control,
) -> Result<Vec<Cell>, AnalysisError> {
    check(base, cfg)?;
    if rows.start > rows.end || rows.end > cfg.ys.len() {
        return Err(invalid(
            "rows",
            format!("{rows:?} is not within the {} rows", cfg.ys.len()),
        ));
    }
    let nx = cfg.xs.len();
    let out: Vec<Vec<Cell>> = rows
        .into_par_iter()
        .map(|j| {
            let y = cfg.ys[j];
            let mut prev: Option<SectionPoint> = None;
            let mut row = Vec::with_capacity(nx);
            for (i, &x) in cfg.xs.iter().enumerate() {
                let c = if (ctl.stop)() {
                    Cell {
                        x,
                        y,
                        status: CellStatus::NotComputed,
                        fixed_point: None,
                        metrics: Metrics::default(),
                    }
                } else {
                    cell(base, cfg, j * nx + i, x, y, prev.as_ref(), ctl)
                };
                // Continue from the last fixed point found in the row (a hole in the row does
                // not lose the branch).
                if c.fixed_point.is_some() {
                    prev = c.fixed_point;
                }
                (ctl.progress)(1);
                row.push(c);
            }
            row
        })
        .collect();
    Ok(out.into_iter().flatten().collect())
}

/// The design map of `base` over `cfg`'s grid, in parallel over rows.
///
/// # Errors
/// [`AnalysisError`] for an unknown parameter, empty grids or invalid MFPT settings.
pub fn design_map<S: Study>(base: &S, cfg: &DesignConfig, ctl: &Control) -> Result<DesignMap, AnalysisError> {
    let cells = rows(base, cfg, 0..cfg.ys.len(), ctl)?;
    let complete = cells.iter().all(|c| c.status != CellStatus::NotComputed);
    Ok(DesignMap { cells, complete })
}
