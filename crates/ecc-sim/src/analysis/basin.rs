//! The basin of attraction of a gait on a grid of post-impact states.
//!
//! Two of the three section coordinates `x = [theta2⁺ - theta1⁺, dtheta1⁺, dtheta2⁺]` span the
//! grid, the third is fixed (by default at the gait's own value). From each cell the step map is
//! iterated until the state comes within `conv_tol` of a point of the attracting cycle (converged,
//! early exit), the walker falls (how many steps, and why), or `max_steps` pass (undecided).

use super::bifurcation::{MapSource, StepFail, StepMap};
use super::period::distance;
use super::{invalid, AnalysisError, Control};
use crate::poincare::{Return, SectionPoint};
use rayon::prelude::*;

/// Settings of a basin map.
#[derive(Debug, Clone, PartialEq)]
pub struct BasinConfig {
    /// The two section coordinates of the grid (0: `theta2⁺ - theta1⁺`, 1: `dtheta1⁺`, 2:
    /// `dtheta2⁺`), x axis first.
    pub axes: [usize; 2],
    /// The x axis values (cell centres).
    pub xs: Vec<f64>,
    /// The y axis values (cell centres).
    pub ys: Vec<f64>,
    /// The third coordinate; `None`: the cycle's own (`cycle.points[0]`).
    pub fixed: Option<f64>,
    /// Steps per cell at most.
    pub max_steps: u32,
    /// Converged when this close to a point of the cycle (max norm, section units).
    pub conv_tol: f64,
}

/// What became of the walk from one cell.
#[derive(Debug, Clone, PartialEq)]
pub enum Fate {
    /// Came within the tolerance of the cycle after this many steps.
    Converged {
        /// Steps walked.
        steps: u32,
    },
    /// Fell in step `steps + 1`.
    Fell {
        /// Steps walked before the fall.
        steps: u32,
        /// Why, in words.
        why: String,
    },
    /// Neither within `max_steps`.
    Undecided,
    /// Not computed (stopped first).
    NotComputed,
}

impl Fate {
    /// A short name for tables: `converged`, `fell`, `undecided`, `not_computed`.
    pub fn name(&self) -> &'static str {
        match self {
            Fate::Converged { .. } => "converged",
            Fate::Fell { .. } => "fell",
            Fate::Undecided => "undecided",
            Fate::NotComputed => "not_computed",
        }
    }
    /// Steps walked (0 when not computed).
    pub fn steps(&self) -> u32 {
        match self {
            Fate::Converged { steps } | Fate::Fell { steps, .. } => *steps,
            Fate::Undecided | Fate::NotComputed => 0,
        }
    }
}

/// A basin map.
#[derive(Debug, Clone, PartialEq)]
pub struct Basin {
    /// The points of the attracting cycle cells are tested against.
    pub cycle: Vec<SectionPoint>,
    /// The third coordinate's index and value.
    pub fixed: (usize, f64),
    /// One fate per cell, row-major with y outer: cell `(i, j)` (x index `i`, y index `j`) is
    /// `cells[j * xs.len() + i]`.
    pub cells: Vec<Fate>,
    /// Whether every cell was computed.
    pub complete: bool,
}

impl Basin {
    /// Share of the computed cells that converged.
    pub fn converged_fraction(&self) -> f64 {
        let done = self.cells.iter().filter(|c| **c != Fate::NotComputed).count();
        let conv = self
            .cells
            .iter()
            .filter(|c| matches!(c, Fate::Converged { .. }))
            .count();
        if done == 0 {
            0.0
        } else {
            conv as f64 / done as f64
        }
    }
}

/// The section point of cell `(i, j)`.
pub fn cell_point(cfg: &BasinConfig, fixed: (usize, f64), i: usize, j: usize) -> SectionPoint {
    let mut x = SectionPoint::zeros();
    x[cfg.axes[0]] = cfg.xs[i];
    x[cfg.axes[1]] = cfg.ys[j];
    x[fixed.0] = fixed.1;
    x
}

/// The walk from one cell, tested against the points of the cycle.
pub fn fate<M: StepMap>(
    m: &M,
    cycle: &[SectionPoint],
    x0: &SectionPoint,
    cfg: &BasinConfig,
    stop: &mut dyn FnMut() -> bool,
) -> Fate {
    fates(m, cycle, &[*x0], cfg, stop)
        .pop()
        .unwrap_or(Fate::NotComputed)
}

/// [`fate`] of several cells at once ([`StepMap::drive`]: the walkers' steps in SIMD lanes, a
/// cell's next step taken as soon as its last one ends). Each fate is what its own [`fate`]
/// gives.
pub fn fates<M: StepMap>(
    m: &M,
    cycle: &[SectionPoint],
    x0s: &[SectionPoint],
    cfg: &BasinConfig,
    stop: &mut dyn FnMut() -> bool,
) -> Vec<Fate> {
    let mut src = Cells {
        m,
        cycle,
        cfg,
        x0s,
        started: 0,
        x: x0s.to_vec(),
        n: vec![0; x0s.len()],
        ready: std::collections::VecDeque::with_capacity(M::BATCH),
        out: vec![Fate::NotComputed; x0s.len()],
    };
    M::drive(&mut src, stop);
    src.out
}

/// The source of [`fates`]: every cell's state and steps, the cells ready for their next step.
struct Cells<'a, M> {
    m: &'a M,
    cycle: &'a [SectionPoint],
    cfg: &'a BasinConfig,
    x0s: &'a [SectionPoint],
    /// Cells begun so far (in order).
    started: usize,
    x: Vec<SectionPoint>,
    n: Vec<u32>,
    ready: std::collections::VecDeque<usize>,
    out: Vec<Fate>,
}

impl<M> Cells<'_, M> {
    fn near(&self, x: &SectionPoint) -> bool {
        self.cycle.iter().any(|c| distance(x, c) <= self.cfg.conv_tol)
    }
}

impl<M: StepMap> MapSource<M> for Cells<'_, M> {
    type Tag = usize;
    fn next(&mut self) -> Option<(usize, usize, SectionPoint)> {
        loop {
            if let Some(i) = self.ready.pop_front() {
                return Some((i, 0, self.x[i]));
            }
            let i = self.started;
            if i == self.x0s.len() {
                return None;
            }
            self.started += 1;
            if self.near(&self.x0s[i]) {
                self.out[i] = Fate::Converged { steps: 0 };
            } else if self.cfg.max_steps == 0 {
                self.out[i] = Fate::Undecided;
            } else {
                self.ready.push_back(i);
            }
        }
    }
    fn map(&self, _: usize) -> &M {
        self.m
    }
    fn done(&mut self, i: usize, r: Result<Return, StepFail>) {
        let n = self.n[i];
        self.out[i] = match r {
            Ok(r) => {
                self.x[i] = r.x_next;
                self.n[i] = n + 1;
                if self.near(&r.x_next) {
                    Fate::Converged { steps: n + 1 }
                } else if n + 1 == self.cfg.max_steps {
                    Fate::Undecided
                } else {
                    self.ready.push_back(i);
                    return;
                }
            }
            Err(StepFail::Fell(why)) => Fate::Fell { steps: n, why },
            Err(StepFail::Interrupted) => Fate::NotComputed,
        };
    }
}

/// Cells per block of [`cells`] (a thread's share at a time, walked on the batch's lanes).
const BLOCK: usize = 64;

/// Checks the settings; returns the third coordinate's index and value.
fn check(cycle: &[SectionPoint], cfg: &BasinConfig) -> Result<(usize, f64), AnalysisError> {
    let [a, b] = cfg.axes;
    if a > 2 || b > 2 || a == b {
        return Err(invalid(
            "axes",
            "two different section coordinates out of 0, 1, 2",
        ));
    }
    if cfg.xs.is_empty() || cfg.ys.is_empty() || cfg.xs.iter().chain(&cfg.ys).any(|v| !v.is_finite()) {
        return Err(invalid("grid", "at least one value per axis, all finite"));
    }
    if !(cfg.conv_tol.is_finite() && cfg.conv_tol > 0.0) {
        return Err(invalid("conv_tol", "a positive number"));
    }
    if cycle.is_empty() || cycle.iter().any(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(invalid("cycle", "at least one point, all finite"));
    }
    let third = 3 - a - b;
    let fixed = (third, cfg.fixed.unwrap_or(cycle[0][third]));
    if !fixed.1.is_finite() {
        return Err(invalid("fixed", "a finite value"));
    }
    Ok(fixed)
}

/// The fates of the cells `range` (flat indices, y outer) of the basin map of `cycle` under
/// `m`, in parallel: a part of [`basin`]'s table, the same cell for cell (for a cluster that
/// computes the map in chunks).
///
/// # Errors
/// As [`basin`]; [`AnalysisError::Invalid`] for a range beyond the grid.
pub fn cells<M: StepMap>(
    m: &M,
    cycle: &[SectionPoint],
    cfg: &BasinConfig,
    range: core::ops::Range<usize>,
    ctl: &Control,
) -> Result<Vec<Fate>, AnalysisError> {
    let fixed = check(cycle, cfg)?;
    let nx = cfg.xs.len();
    if range.start > range.end || range.end > nx * cfg.ys.len() {
        return Err(invalid(
            "cells",
            format!("{range:?} is not within the {} cells", nx * cfg.ys.len()),
        ));
    }
    let cells: Vec<usize> = range.collect();
    Ok(cells
        // Neighbouring cells cost alike (a fall region, the basin's interior): small blocks keep
        // the threads' shares even, and each block walks on the batch's lanes ([`fates`]).
        .par_chunks(BLOCK)
        .flat_map_iter(|block| {
            if (ctl.stop)() {
                return vec![Fate::NotComputed; block.len()];
            }
            let x0s: Vec<SectionPoint> = block
                .iter()
                .map(|&c| cell_point(cfg, fixed, c % nx, c / nx))
                .collect();
            let f = fates(m, cycle, &x0s, cfg, &mut ctl.stopper());
            (ctl.progress)(block.len() as u64);
            f
        })
        .collect())
}

/// The basin map of `cycle` (the points of the attracting orbit) under `m`, in parallel over
/// the cells.
///
/// # Errors
/// [`AnalysisError::Invalid`] for bad axes, empty or non-finite grids, or a bad tolerance.
pub fn basin<M: StepMap>(
    m: &M,
    cycle: &[SectionPoint],
    cfg: &BasinConfig,
    ctl: &Control,
) -> Result<Basin, AnalysisError> {
    let fixed = check(cycle, cfg)?;
    let cells = cells(m, cycle, cfg, 0..cfg.xs.len() * cfg.ys.len(), ctl)?;
    let complete = !cells.contains(&Fate::NotComputed);
    Ok(Basin {
        cycle: cycle.to_vec(),
        fixed,
        cells,
        complete,
    })
}
