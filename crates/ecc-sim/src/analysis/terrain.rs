//! Walking on rough ground: the mean first-passage time (MFPT, in steps) until a fall, by Monte
//! Carlo over seeded rollouts (Byl & Tedrake's metastable walking).
//!
//! **The ground** ([`Ground`]), drawn anew each step with `z_n` standard normal:
//! - [`Ground::Slope`]: step `n` is walked on ground of its own slope `phi_n = phi_0 + sigma z_n`
//!   (`phi_0` the scenario's slope, `sigma` in rad): the swing foot strikes the line of slope
//!   `phi_n` through the stance foot.
//! - [`Ground::Height`]: step heights. The next foothold lies `d_n = sigma z_n` metres below the
//!   stance foot's surface (vertically; `d_n < 0` is a step up), on ground of the scenario's
//!   slope: the swing foot strikes the line of slope `phi_0` through `(0, -d_n)`
//!   ([`WalkerModel::with_ground_drop`]); that foothold is the next stance foot, and the step
//!   after it draws its own height from there (the ground's height is a random walk).
//!
//! The angles are measured from the vertical, so the post-impact state carries over unchanged
//! from one step's ground to the next (only the next heel-strike surface moves); the state is
//! therefore stepped as a full state ([`poincare::step_from_state`]), not as a section point of
//! one slope.
//!
//! **The rollouts.** Each starts on the gait's cycle (its post-impact state on the nominal
//! slope) and walks until it falls or reaches `cap` steps. Rollout `i` at the `j`-th `sigma`
//! draws its slopes from its own ChaCha8 stream (`seed`, stream `j << 32 | i`), so a rollout is
//! the same whatever thread runs it and however many rollouts run.
//!
//! **The estimate** ([`super::stats::mfpt`]): `T / k`, `T` the steps tried over all rollouts
//! (a fall counts its step; a capped rollout counts `cap`), `k` the falls, with its exact interval
//! for a geometric (nearly exponential) first-passage time; `+inf` when none fell.

use super::stats::{self, Mfpt};
use super::{invalid, step_config, AnalysisError, Control, Study};
use crate::poincare::{self, MapError};
use crate::walker::WalkerModel;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

/// What changes from one step to the next.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Ground {
    /// The slope of each step (sigma in rad).
    #[default]
    Slope,
    /// The height of each foothold below the one before (sigma in m).
    Height,
}

impl Ground {
    /// `slope` or `height`, as the CLI and the tables write it.
    pub fn name(self) -> &'static str {
        match self {
            Ground::Slope => "slope",
            Ground::Height => "height",
        }
    }
    /// The unit of its sigma.
    pub fn unit(self) -> &'static str {
        match self {
            Ground::Slope => "rad",
            Ground::Height => "m",
        }
    }
    /// The walker of scenario `s` (slope `phi0`) on the ground of one step, `z` standard normal.
    ///
    /// # Errors
    /// [`ParamError`](ecc_core::error::ParamError) for ground the model refuses (a slope or a
    /// drop out of range).
    pub fn model<S: Study>(
        self,
        s: &S,
        phi0: f64,
        sigma: f64,
        z: f64,
    ) -> Result<S::Model, ecc_core::error::ParamError> {
        match self {
            Ground::Slope => s.model_on_slope(phi0 + sigma * z),
            Ground::Height => s.model_on_ground(phi0, sigma * z),
        }
    }
}

impl core::str::FromStr for Ground {
    type Err = String;
    fn from_str(v: &str) -> Result<Self, String> {
        match v {
            "slope" => Ok(Ground::Slope),
            "height" => Ok(Ground::Height),
            other => Err(format!(
                "`{other}` is not a kind of rough ground (slope or height)"
            )),
        }
    }
}

/// Settings of the rough-terrain Monte Carlo.
#[derive(Debug, Clone, PartialEq)]
pub struct TerrainConfig {
    /// What changes per step.
    pub ground: Ground,
    /// Standard deviations of the per-step slope (rad) or foothold height (m).
    pub sigmas: Vec<f64>,
    /// Rollouts per sigma.
    pub rollouts: u32,
    /// Steps per rollout at most.
    pub cap: u32,
    /// Seed of the random slopes.
    pub seed: u64,
    /// Confidence level of the interval (e.g. 0.95).
    pub level: f64,
}

/// One rollout: the steps it walked and whether it fell (in the next step).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rollout {
    /// Steps completed.
    pub steps: u32,
    /// Whether it fell (in step `steps + 1`) rather than reach the cap.
    pub fell: bool,
}

impl Rollout {
    /// Steps tried: the completed ones, and the one it fell in.
    pub fn tried(&self) -> u64 {
        u64::from(self.steps) + u64::from(self.fell)
    }
}

/// The MFPT at one roughness.
#[derive(Debug, Clone, PartialEq)]
pub struct MfptRow {
    /// Slope standard deviation, rad.
    pub sigma: f64,
    /// Rollouts finished (all of them unless stopped).
    pub rollouts: u32,
    /// Rollouts that fell.
    pub falls: u32,
    /// Steps tried over all rollouts.
    pub steps: u64,
    /// The estimate and its interval.
    pub mfpt: Mfpt,
    /// The longest rollout before its fall (0 when none fell).
    pub max_fall_steps: u32,
}

/// The rough-terrain table.
#[derive(Debug, Clone, PartialEq)]
pub struct Terrain {
    /// The nominal slope `phi_0`, rad.
    pub phi0: f64,
    /// One row per sigma.
    pub rows: Vec<MfptRow>,
    /// Whether every rollout finished.
    pub complete: bool,
}

/// Why [`step_on`] did not walk its step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepOutcome {
    /// The walker fell (or the ground was none it can stand on).
    Fell,
    /// Stopped by the caller.
    Stopped,
}

/// One step from the post-impact state `x` on the ground of draw `z` (`sim`: the return map's
/// settings, [`step_config`]): the next post-impact state. Ground the model refuses (a slope or
/// a step beyond its range) is ground the walker cannot stand on: a fall, not an error of the
/// analysis — for the Monte Carlo and the Markov chain alike.
///
/// # Errors
/// [`StepOutcome`]: a fall, or stopped.
#[allow(clippy::too_many_arguments)]
pub fn step_on<S: Study>(
    s: &S,
    ground: Ground,
    phi0: f64,
    sigma: f64,
    z: f64,
    sim: &crate::hybrid::SimConfig,
    x: &<S::Model as WalkerModel>::State,
    stop: &mut dyn FnMut() -> bool,
) -> Result<<S::Model as WalkerModel>::State, StepOutcome> {
    let Ok(model) = ground.model(s, phi0, sigma, z) else {
        return Err(StepOutcome::Fell);
    };
    match poincare::step_from_state(&model, s.controller(), sim, x, stop) {
        Ok(r) => Ok(r.post),
        Err(MapError::Interrupted) => Err(StepOutcome::Stopped),
        Err(_) => Err(StepOutcome::Fell),
    }
}

/// One rollout from `start` on `ground`: `None` when stopped.
#[allow(clippy::too_many_arguments)]
pub fn rollout<S: Study>(
    s: &S,
    start: &<S::Model as WalkerModel>::State,
    ground: Ground,
    phi0: f64,
    sigma: f64,
    cap: u32,
    rng: &mut ChaCha8Rng,
    stop: &mut dyn FnMut() -> bool,
) -> Option<Rollout> {
    let spec = RolloutSpec {
        ground,
        phi0,
        sigma,
        cap,
    };
    let mut out = rollouts_of(s, start, &spec, core::slice::from_mut(rng), stop);
    out.pop().flatten()
}

/// What every rollout of one batch walks on: the ground, its mean slope `phi0`, its roughness,
/// and the step cap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RolloutSpec {
    /// What changes from step to step.
    pub ground: Ground,
    /// The scenario's slope, rad.
    pub phi0: f64,
    /// The roughness (rad or m).
    pub sigma: f64,
    /// Steps at most.
    pub cap: u32,
}

/// [`rollout`] for each generator of `rngs` (each rollout draws its ground from its own), the
/// rollouts side by side ([`poincare::drive_steps`]: the walkers' steps in SIMD lanes, a
/// rollout's next step taken as soon as its last one ends). Each result is what its own
/// [`rollout`] gives; `None` when stopped.
pub fn rollouts_of<S: Study>(
    s: &S,
    start: &<S::Model as WalkerModel>::State,
    spec: &RolloutSpec,
    rngs: &mut [ChaCha8Rng],
    stop: &mut dyn FnMut() -> bool,
) -> Vec<Option<Rollout>> {
    let mut src = Rollouts {
        s,
        spec,
        rngs,
        x: Vec::new(),
        n: Vec::new(),
        started: 0,
        ready: std::collections::VecDeque::new(),
        out: Vec::new(),
    };
    let k = src.rngs.len();
    (src.x, src.n, src.out) = (vec![*start; k], vec![0; k], vec![None; k]);
    poincare::drive_steps(&mut src, &step_config(s.sim()), stop);
    src.out
}

/// The source of [`rollouts_of`]: each rollout's state, steps so far, and result.
struct Rollouts<'a, S: Study> {
    s: &'a S,
    spec: &'a RolloutSpec,
    rngs: &'a mut [ChaCha8Rng],
    x: Vec<<S::Model as WalkerModel>::State>,
    n: Vec<u32>,
    /// Rollouts begun so far (in order).
    started: usize,
    ready: std::collections::VecDeque<usize>,
    out: Vec<Option<Rollout>>,
}

impl<S: Study> poincare::StepSource<S::Model, S::Ctrl> for Rollouts<'_, S> {
    type Tag = usize;
    fn next(&mut self) -> Option<(usize, S::Model, S::Ctrl, <S::Model as WalkerModel>::State)> {
        loop {
            let i = match self.ready.pop_front() {
                Some(i) => i,
                None if self.started < self.rngs.len() => {
                    self.started += 1;
                    self.started - 1
                }
                None => return None,
            };
            // The ground of step `n`: one draw per step, as it is walked.
            let z: f64 = StandardNormal.sample(&mut self.rngs[i]);
            let sp = self.spec;
            match sp.ground.model(self.s, sp.phi0, sp.sigma, z) {
                Ok(m) => return Some((i, m, self.s.controller().clone(), self.x[i])),
                // Ground the walker cannot stand on: a fall (`step_on`).
                Err(_) => {
                    self.out[i] = Some(Rollout {
                        steps: self.n[i],
                        fell: true,
                    });
                }
            }
        }
    }
    fn done(
        &mut self,
        i: usize,
        r: Result<poincare::StateReturn<<S::Model as WalkerModel>::State>, poincare::MapErrorOf<S::Model>>,
    ) {
        let n = self.n[i];
        self.out[i] = match r {
            Ok(r) => {
                self.x[i] = r.post;
                self.n[i] = n + 1;
                if n + 1 < self.spec.cap {
                    self.ready.push_back(i);
                    return;
                }
                Some(Rollout {
                    steps: self.spec.cap,
                    fell: false,
                })
            }
            Err(MapError::Interrupted) => None,
            Err(_) => Some(Rollout { steps: n, fell: true }),
        };
    }
}

/// Rollouts per block of [`rollouts`]: a few batches' worth, so that the lanes stay full while
/// the rollouts of a block end at different steps.
const BLOCK: usize = 16;

/// The generator of rollout `i` at sigma index `j`.
pub fn rollout_rng(seed: u64, j: usize, i: u32) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(((j as u64) << 32) | u64::from(i));
    rng
}

/// Checks the settings.
pub(crate) fn check(cfg: &TerrainConfig) -> Result<(), AnalysisError> {
    if cfg.sigmas.is_empty() || cfg.sigmas.iter().any(|s| !(s.is_finite() && *s >= 0.0)) {
        return Err(invalid("sigma", "at least one value, all finite and >= 0"));
    }
    if cfg.rollouts == 0 {
        return Err(invalid("rollouts", "at least 1"));
    }
    if cfg.cap == 0 {
        return Err(invalid("cap", "at least 1 step"));
    }
    if !(cfg.level > 0.0 && cfg.level < 1.0) {
        return Err(invalid("level", "a confidence level in (0, 1)"));
    }
    Ok(())
}

/// The table of one sigma from its rollouts.
pub fn row(sigma: f64, rollouts: &[Rollout], level: f64) -> MfptRow {
    let falls = rollouts.iter().filter(|r| r.fell).count() as u64;
    let steps: u64 = rollouts.iter().map(Rollout::tried).sum();
    MfptRow {
        sigma,
        rollouts: rollouts.len() as u32,
        falls: falls as u32,
        steps,
        mfpt: stats::mfpt(falls, steps, level),
        max_fall_steps: rollouts
            .iter()
            .filter(|r| r.fell)
            .map(|r| r.steps)
            .max()
            .unwrap_or(0),
    }
}

/// The rollouts `range` (indices) of every sigma of `cfg`, in parallel: a part of [`mfpt`]'s
/// rollouts, the same rollout for rollout (for a cluster that runs them in chunks). Outer index:
/// the sigma; `None`: not run (stopped first).
///
/// # Errors
/// As [`mfpt`].
pub fn rollouts<S: Study>(
    s: &S,
    start: &<S::Model as WalkerModel>::State,
    cfg: &TerrainConfig,
    range: core::ops::Range<u32>,
    ctl: &Control,
) -> Result<Vec<Vec<Option<Rollout>>>, AnalysisError> {
    check(cfg)?;
    let phi0 = s
        .param("phi")
        .ok_or_else(|| invalid("scenario", "the walker has no slope `phi`"))?;
    step_config(s.sim()).validate()?;
    if range.start > range.end || range.end > cfg.rollouts {
        return Err(invalid(
            "rollouts",
            format!("{range:?} is not within the {} rollouts", cfg.rollouts),
        ));
    }
    let n = (range.end - range.start) as usize;
    // Blocks of rollouts of one sigma, each walked on the batch's lanes ([`rollouts_of`]);
    // rollouts of one sigma only, so that a block shares its ground.
    let blocks: Vec<(usize, core::ops::Range<u32>)> = (0..cfg.sigmas.len())
        .flat_map(|j| {
            (range.start..range.end)
                .step_by(BLOCK)
                .map(move |a| (j, a..(a + BLOCK as u32).min(range.end)))
        })
        .collect();
    let flat: Vec<Option<Rollout>> = blocks
        .par_iter()
        .with_max_len(1)
        .flat_map_iter(|(j, block)| {
            if (ctl.stop)() {
                return vec![None; block.len()];
            }
            let spec = RolloutSpec {
                ground: cfg.ground,
                phi0,
                sigma: cfg.sigmas[*j],
                cap: cfg.cap,
            };
            let mut rngs: Vec<ChaCha8Rng> = block.clone().map(|i| rollout_rng(cfg.seed, *j, i)).collect();
            let r = rollouts_of(s, start, &spec, &mut rngs, &mut ctl.stopper());
            (ctl.progress)(block.len() as u64);
            r
        })
        .collect();
    Ok(if n == 0 {
        vec![Vec::new(); cfg.sigmas.len()]
    } else {
        flat.chunks(n).map(<[_]>::to_vec).collect()
    })
}

/// The MFPT over `cfg.sigmas` of the scenario `s` from the post-impact state `start` (the
/// gait's cycle), in parallel over all rollouts of all sigmas.
///
/// # Errors
/// [`AnalysisError`] for invalid settings or a scenario without a slope.
pub fn mfpt<S: Study>(
    s: &S,
    start: &<S::Model as WalkerModel>::State,
    cfg: &TerrainConfig,
    ctl: &Control,
) -> Result<Terrain, AnalysisError> {
    let all = rollouts(s, start, cfg, 0..cfg.rollouts, ctl)?;
    let phi0 = s.param("phi").unwrap_or(f64::NAN);
    let complete = all.iter().flatten().all(Option::is_some);
    let rows = cfg
        .sigmas
        .iter()
        .zip(&all)
        .map(|(&sigma, rs)| {
            let done: Vec<Rollout> = rs.iter().flatten().copied().collect();
            row(sigma, &done, cfg.level)
        })
        .collect();
    Ok(Terrain { phi0, rows, complete })
}
