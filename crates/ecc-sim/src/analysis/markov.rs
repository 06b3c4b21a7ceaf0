//! The mean first-passage time on rough ground from the discretised step-to-step Markov chain
//! (Byl & Tedrake's metastable walking), to set beside the Monte Carlo estimate of
//! [`super::terrain`].
//!
//! **The chain's state.** With a new slope every step, the post-impact state after a step lies
//! on the heel-strike surface of the slope just walked, so the state is the section point `x`
//! (three coordinates, [`crate::poincare`]) *and* that slope: the chain point
//! `y = (x_0, x_1, x_2, phi)`, which is the whole post-impact state (angles from the vertical).
//!
//! **The mesh, where the walk is.** A pilot walk on the same rough ground (from the gait's cycle,
//! restarted there after each fall, in rounds until it has fallen `pilot_falls` times) gives a
//! cloud of chain points. The mesh is a regular grid in the cloud's principal axes (coordinates
//! scaled by their spread first), its box the `quantile .. 1 - quantile` range of the cloud along
//! each axis widened by `margin` of its width on each side, so that nodes are not wasted on corners
//! of an axis-aligned box that the walk never visits. The cloud is nearly flat along its fourth
//! axis (its spread there is a twentieth of the others' on the passive compass gait), but that axis
//! must still be meshed: the chain on the three widest axes alone (nodes on the cloud's mean plane)
//! gives an MFPT 8 % short of Monte Carlo's at every mesh size.
//!
//! **The transitions, exact in the slope.** Whether a step falls is a sharp function of its
//! slope: quadrature of the slope (Gauss–Hermite nodes, say) would place the fall threshold
//! somewhere between two nodes, an error as large as the fall probability itself. So from each
//! node the next slope `phi_0 + sigma z` is scanned over `|z| <= z_max`, every change between
//! falling and not falling is located by bisection on `z` (to `z_tol`), the fall set's probability
//! is integrated exactly (up to the quadrature of the normal density), and the surviving
//! intervals are integrated by Gauss–Legendre (`per_unit` points per unit of `z`). The tails
//! `|z| > z_max` (probability `2 Phi(-z_max)`, 2e-9 at 6) are left out: the slope is a normal
//! truncated there. The nodes go in blocks of 16, and each phase's steps over a block (the
//! scan, one round of every bisection, the quadrature) are walked side by side on the batch
//! path ([`poincare::drive_steps`]), twice as fast as one at a time and the same bit for bit.
//!
//! **The landings, spread without diffusion.** Each landing point is spread over the mesh by
//! tensor-product cubic Lagrange weights (4 nodes per axis, 256 in all; linear along an axis
//! of fewer than 4 nodes; a landing outside the box is clamped onto it and that mass is
//! reported). Cubic weights keep a landing's mean and its second moments, so the chain's walk
//! spreads as the real one does. Multilinear weights (16 nodes, all weights positive) keep only
//! the mean and add up to a quarter of a mesh width squared of variance per axis and step: the
//! chain's quasi-stationary cloud came out two to three times the pilot's variance, reached the
//! fall edge far too often, and the MFPT came out three to six times too short, converging
//! only at first order in the mesh width. The price of the negative weights: `Q` is not
//! nonnegative, so on meshes too coarse for a fall rate `lambda_2` can come out at or above 1
//! (reported as NaN, not as a walker that never falls).
//!
//! **The estimates.** `Q`, the chain without its absorbing fall state, has rows that sum to each
//! node's probability of not falling in its next step. Its largest eigenvalue `lambda_2` (the whole
//! chain's second, after the fall state's 1) is the probability of not falling per step once the
//! walk has forgotten its start: `MFPT = 1 / (1 - lambda_2)` (power iteration on the
//! quasi-stationary distribution). The expected number of steps tried from the gait's cycle, the
//! quantity Monte Carlo estimates, solves `m = 1 + Q m` (iterated, its slowest mode `lambda_2^n`
//! extrapolated away); it is larger than `1 / (1 - lambda_2)` by the transient from the cycle,
//! which matters when the MFPT is short.

use super::terrain::{self, Ground, StepOutcome};
use super::{invalid, step_config, AnalysisError, Control, Study};
use crate::poincare::{self, MapError, SectionPoint};
use crate::walker::WalkerModel;
use nalgebra::{DMatrix, Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// A point of the chain: the section point and the slope it lies on, `(x_0, x_1, x_2, phi)`.
pub type ChainPoint = Vector4<f64>;

/// Settings of the chain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkovConfig {
    /// Slope standard deviation, rad (> 0).
    pub sigma: f64,
    /// Mesh nodes along the principal axes of the pilot cloud, widest first (2 to 64 each, at
    /// most 50 000 in all; cubic weights along an axis of 4 or more, linear along the others).
    pub nodes: [usize; 4],
    /// Steps of the pilot walk that places the mesh, in rounds of this many (at least 100)...
    pub pilot: u32,
    /// ... until it has fallen this many times, so that the mesh's box (the pilot cloud's
    /// range) reaches the states the walk falls from: a landing beyond the box is clamped onto
    /// it, where it need not fall ...
    pub pilot_falls: u32,
    /// ... or has walked this many steps (at least `pilot`).
    pub pilot_max: u32,
    /// Seed of the pilot's slopes.
    pub seed: u64,
    /// The box spans this quantile of the pilot cloud to `1 - quantile` along each axis
    /// (0 to 0.25).
    pub quantile: f64,
    /// ... widened by this fraction of its width on each side (0 to 4).
    pub margin: f64,
    /// The slope is scanned over `|z| <= z_max` (2 to 8).
    pub z_max: f64,
    /// Points of that scan (at least 3): a fall set narrower than their spacing can be missed.
    pub scan: usize,
    /// Bisection tolerance on `z` of a fall threshold.
    pub z_tol: f64,
    /// Gauss–Legendre points per unit of `z` over the surviving slopes (1 to 8).
    pub per_unit: usize,
}

impl Default for MarkovConfig {
    /// The settings measured against Monte Carlo on the passive compass gait (within a few per
    /// cent at sigma = 0.004 to 0.008 rad, docs/analysis.md; some 10 s on two cores per sigma);
    /// `sigma` must be set.
    fn default() -> Self {
        Self {
            sigma: 0.0,
            nodes: [20, 16, 10, 4],
            pilot: 4000,
            pilot_falls: 50,
            pilot_max: 200_000,
            seed: 0,
            quantile: 0.0,
            margin: 0.1,
            z_max: 6.0,
            scan: 13,
            z_tol: 1e-3,
            per_unit: 2,
        }
    }
}

/// The chain's estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkovMfpt {
    /// The largest eigenvalue of `Q`: the per-step probability of not falling, metastably. NaN
    /// when the power iteration has not settled in its 20 000 rounds or its mass went negative
    /// (the interpolation's negative weights): no estimate.
    pub lambda2: f64,
    /// `1 / (1 - lambda2)`, steps; NaN when `lambda2 >= 1`: a fall rate below the mesh's
    /// resolution (the interpolation's error on `lambda2`, a few 1e-4 on the default mesh),
    /// for Monte Carlo to measure; NaN with `lambda2`.
    pub mfpt: f64,
    /// The expected number of steps tried before a fall (the falling step included) from the
    /// gait's cycle: what the Monte Carlo of [`super::terrain`] estimates (NaN as `mfpt`).
    pub mfpt_start: f64,
    /// The largest probability, over the nodes, of landing outside the mesh box (clamped onto
    /// it).
    pub outside_max: f64,
    /// The probability per step of landing outside the box, in the quasi-stationary walk: how
    /// well the box holds it (compare with `1 - lambda2`).
    pub outside: f64,
    /// States of the chain (mesh nodes, without the absorbing one).
    pub states: usize,
    /// Nonzero transition probabilities.
    pub transitions: usize,
    /// Steps walked to build the chain (pilot included).
    pub steps: u64,
    /// Steps of the pilot walk.
    pub pilot_steps: u64,
    /// Its falls: fewer than [`MarkovConfig::pilot_falls`] when it reached `pilot_max` first,
    /// and then the mesh may not reach the states the walk falls from (the estimate is then
    /// likely too long).
    pub pilot_falls: u32,
    /// Power iterations used for `lambda2`.
    pub iterations: u32,
    /// Whether every transition was computed (false after a stop; the estimates are then NaN).
    pub complete: bool,
}

/// Gauss–Legendre nodes and weights on `[-1, 1]`, by Golub–Welsch: the eigenvalues of the
/// Jacobi matrix with off-diagonal `k / sqrt(4k^2 - 1)`, weights `2 v_0^2`. Sorted by node.
pub fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut j = DMatrix::<f64>::zeros(n, n);
    for k in 1..n {
        let kf = k as f64;
        let b = kf / (4.0 * kf * kf - 1.0).sqrt();
        j[(k, k - 1)] = b;
        j[(k - 1, k)] = b;
    }
    let e = j.symmetric_eigen();
    let mut pairs: Vec<(f64, f64)> = (0..n)
        .map(|i| (e.eigenvalues[i], 2.0 * e.eigenvectors[(0, i)].powi(2)))
        .collect();
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Symmetric as the roots are: the eigen-solver's rounding differs on the two sides.
    for i in 0..n / 2 {
        let (zl, zr) = (pairs[i].0, pairs[n - 1 - i].0);
        let z = 0.5 * (zr - zl);
        let w = 0.5 * (pairs[i].1 + pairs[n - 1 - i].1);
        pairs[i] = (-z, w);
        pairs[n - 1 - i] = (z, w);
    }
    if n % 2 == 1 {
        pairs[n / 2].0 = 0.0;
    }
    (
        pairs.iter().map(|p| p.0).collect(),
        pairs.iter().map(|p| p.1).collect(),
    )
}

impl MarkovConfig {
    /// Checks every setting but `sigma` (which [`markov_mfpt`] checks), so that a caller can
    /// refuse bad settings before any walking.
    ///
    /// # Errors
    /// [`AnalysisError::Invalid`] naming the setting.
    pub fn validate(&self) -> Result<(), AnalysisError> {
        check_mesh(self)
    }
}

/// The most transitions a chain may hold (16 bytes each: 1 GiB).
pub const MAX_TRANSITIONS: usize = 1 << 26;

/// The most iterations of the power iteration and of the start's MFPT; past them the estimate
/// is NaN (a chain whose second eigenvalue is that close to its third).
const MAX_ITERATIONS: u32 = 20_000;

fn check(cfg: &MarkovConfig) -> Result<(), AnalysisError> {
    if !(cfg.sigma.is_finite() && cfg.sigma > 0.0) {
        return Err(invalid(
            "sigma",
            "a finite number > 0 (on smooth ground nothing falls: the MFPT is infinite)",
        ));
    }
    check_mesh(cfg)
}

fn check_mesh(cfg: &MarkovConfig) -> Result<(), AnalysisError> {
    // 500 to 700 transitions per node (8 to 12 kB): 50 000 nodes hold about 0.6 GB.
    if cfg.nodes.iter().any(|n| !(2..=64).contains(n)) || cfg.nodes.iter().product::<usize>() > 50_000 {
        return Err(invalid(
            "nodes",
            "2 to 64 mesh nodes per axis, at most 50 000 in all",
        ));
    }
    if cfg.pilot < 100 {
        return Err(invalid("pilot", "at least 100 steps"));
    }
    if cfg.pilot_max < cfg.pilot {
        return Err(invalid("pilot_max", "at least `pilot` steps"));
    }
    if !(0.0..=0.25).contains(&cfg.quantile) {
        return Err(invalid("quantile", "from 0 to 0.25"));
    }
    if !(0.0..=4.0).contains(&cfg.margin) {
        return Err(invalid("margin", "from 0 to 4"));
    }
    if !(2.0..=8.0).contains(&cfg.z_max) {
        return Err(invalid("z_max", "from 2 to 8 standard deviations"));
    }
    if !(3..=1000).contains(&cfg.scan) {
        return Err(invalid("scan", "3 to 1000 points"));
    }
    // Below 1e-9 a bisection on z (|z| <= 8) nears the spacing of doubles, where the midpoint
    // is an end and the interval stops shrinking.
    if !(1e-9..=0.1).contains(&cfg.z_tol) {
        return Err(invalid("z_tol", "from 1e-9 to 0.1"));
    }
    if !(1..=8).contains(&cfg.per_unit) {
        return Err(invalid("per_unit", "1 to 8 points per unit of z"));
    }
    Ok(())
}

/// The principal axes of a cloud: `u = axes^T ((y - mean) / scale)`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Frame {
    mean: ChainPoint,
    scale: ChainPoint,
    axes: Matrix4<f64>,
}

impl Frame {
    fn of(cloud: &[ChainPoint]) -> Result<Self, AnalysisError> {
        let n = cloud.len() as f64;
        let mean = cloud.iter().sum::<ChainPoint>() / n;
        let mut scale = ChainPoint::zeros();
        for y in cloud {
            scale += (y - mean).map(|v| v * v);
        }
        scale = (scale / n).map(f64::sqrt);
        if scale.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(invalid(
                "pilot",
                format!("the pilot walk does not spread in every coordinate (spread {scale:?})"),
            ));
        }
        let mut cov = Matrix4::zeros();
        for y in cloud {
            let v = (y - mean).component_div(&scale);
            cov += v * v.transpose();
        }
        let e = (cov / n).symmetric_eigen();
        let mut order = [0, 1, 2, 3];
        order.sort_by(|&a, &b| e.eigenvalues[b].total_cmp(&e.eigenvalues[a]));
        let axes = Matrix4::from_columns(&order.map(|i| e.eigenvectors.column(i).into_owned()));
        Ok(Self { mean, scale, axes })
    }
    fn principal(&self, y: &ChainPoint) -> Vector4<f64> {
        self.axes.transpose() * (y - self.mean).component_div(&self.scale)
    }
    fn chain_point(&self, u: &Vector4<f64>) -> ChainPoint {
        self.mean + (self.axes * u).component_mul(&self.scale)
    }
}

/// The mesh (a regular grid in the frame's coordinates) and its interpolation.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Mesh {
    frame: Frame,
    n: [usize; 4],
    lo: [f64; 4],
    step: [f64; 4],
}

impl Mesh {
    fn around(cloud: &[ChainPoint], cfg: &MarkovConfig) -> Result<Self, AnalysisError> {
        let frame = Frame::of(cloud)?;
        let us: Vec<Vector4<f64>> = cloud.iter().map(|y| frame.principal(y)).collect();
        let mut lo = [0.0; 4];
        let mut step = [0.0; 4];
        for d in 0..4 {
            let mut v: Vec<f64> = us.iter().map(|u| u[d]).collect();
            v.sort_by(f64::total_cmp);
            let last = (v.len() - 1) as f64;
            let a = v[(cfg.quantile * last).floor() as usize];
            let b = v[((1.0 - cfg.quantile) * last).ceil() as usize];
            // A direction the cloud does not spread in still needs a box of some width.
            let w = (b - a).max(1e-9);
            lo[d] = a - cfg.margin * w;
            step[d] = w * (1.0 + 2.0 * cfg.margin) / (cfg.nodes[d] - 1) as f64;
        }
        Ok(Self {
            frame,
            n: cfg.nodes,
            lo,
            step,
        })
    }
    fn len(&self) -> usize {
        self.n.iter().product()
    }
    fn point(&self, idx: usize) -> ChainPoint {
        let mut u = Vector4::zeros();
        let mut r = idx;
        for d in 0..4 {
            u[d] = self.lo[d] + self.step[d] * (r % self.n[d]) as f64;
            r /= self.n[d];
        }
        self.frame.chain_point(&u)
    }
    /// The mesh nodes around `y` (clamped into the box) with their interpolation weights, into
    /// `out`; whether `y` lay outside the box.
    ///
    /// Tensor-product Lagrange weights: along an axis of 4 nodes or more the 4 nodes around `y`
    /// (cubic, the stencil shifted inward at the box's faces), along an axis of 2 or 3 the 2
    /// around it (linear). The weights sum to 1 and reproduce every polynomial of degree 3 along
    /// each cubic axis, so a landing's mass keeps its mean *and its spread* on the mesh; some
    /// weights are negative. Multilinear weights keep only the mean: they widen every landing
    /// by up to a quarter of a mesh width squared per axis, a diffusion the walk does not have,
    /// which carries it to the fall edge too often (the first version of this chain, on them,
    /// under-estimated the MFPT three- to sixfold).
    fn stencil(&self, y: &ChainPoint, out: &mut Vec<(usize, f64)>) -> bool {
        let u = self.frame.principal(y);
        let mut base = [0usize; 4];
        let mut w = [[0.0; 4]; 4];
        let mut k = [0usize; 4];
        let mut outside = false;
        for d in 0..4 {
            let s = (u[d] - self.lo[d]) / self.step[d];
            let top = (self.n[d] - 1) as f64;
            // NaN counts as outside and lands on the lower face.
            if !(0.0..=top).contains(&s) {
                outside = true;
            }
            let s = if s.is_nan() { 0.0 } else { s.clamp(0.0, top) };
            if self.n[d] >= 4 {
                // Nodes b - 1 .. b + 2 around s = b + t (t in [-1, 2] at the faces).
                let b = (s.floor() as usize).clamp(1, self.n[d] - 3);
                let t = s - b as f64;
                base[d] = b - 1;
                k[d] = 4;
                w[d] = [
                    -t * (t - 1.0) * (t - 2.0) / 6.0,
                    (t + 1.0) * (t - 1.0) * (t - 2.0) / 2.0,
                    -(t + 1.0) * t * (t - 2.0) / 2.0,
                    (t + 1.0) * t * (t - 1.0) / 6.0,
                ];
            } else {
                let b = (s.floor() as usize).min(self.n[d] - 2);
                let t = s - b as f64;
                base[d] = b;
                k[d] = 2;
                w[d] = [1.0 - t, t, 0.0, 0.0];
            }
        }
        out.clear();
        for i3 in 0..k[3] {
            for i2 in 0..k[2] {
                for i1 in 0..k[1] {
                    for i0 in 0..k[0] {
                        let idx = base[0]
                            + i0
                            + self.n[0]
                                * (base[1] + i1 + self.n[1] * (base[2] + i2 + self.n[2] * (base[3] + i3)));
                        out.push((idx, w[0][i0] * w[1][i1] * w[2][i2] * w[3][i3]));
                    }
                }
            }
        }
        outside
    }
}

/// The standard normal density.
fn density(z: f64) -> f64 {
    (-0.5 * z * z).exp() / (2.0 * core::f64::consts::PI).sqrt()
}

/// Quadrature of the normal density over `[a, b]`: pieces of width at most 1, `gl` on each.
fn normal_rule(a: f64, b: f64, gl: &(Vec<f64>, Vec<f64>), out: &mut Vec<(f64, f64)>) {
    let pieces = ((b - a).ceil() as usize).max(1);
    let h = (b - a) / pieces as f64;
    for p in 0..pieces {
        let c = a + h * (p as f64 + 0.5);
        for (t, w) in gl.0.iter().zip(&gl.1) {
            let z = c + 0.5 * h * t;
            out.push((z, 0.5 * h * w * density(z)));
        }
    }
}

/// Mesh nodes whose transitions are computed together ([`transitions`]): enough steps per phase
/// to keep the lanes full while the nodes' steps end at different times.
const BLOCK: usize = 16;

/// One state's row of the chain ([`chain_rows`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// `(column, probability)` of `Q`, columns increasing: where the state's next step lands
    /// (spread over the mesh nodes), not where it falls.
    pub entries: Vec<(u32, f64)>,
    /// The probability of landing outside the mesh's box (clamped onto it).
    pub outside: f64,
    /// Steps walked for the row.
    pub steps: u64,
}

/// The chain point of the post-impact state `x` on the slope `phi` it was struck on.
fn landing<S: Study>(x: &<S::Model as WalkerModel>::State, phi: f64) -> ChainPoint {
    let p = <S::Model as WalkerModel>::section_of(x);
    ChainPoint::new(p[0], p[1], p[2], phi)
}

/// Steps to walk from given states on slopes `phi0 + sigma z`, as a source of
/// [`poincare::drive_steps`]: each request `(z, x)` gets the post-impact state it lands in, or
/// `None` for a fall (as [`terrain::step_on`] says, bit for bit).
struct Steps<'a, S: Study> {
    s: &'a S,
    phi0: f64,
    sigma: f64,
    reqs: &'a [(f64, <S::Model as WalkerModel>::State)],
    started: usize,
    out: Vec<Option<Option<<S::Model as WalkerModel>::State>>>,
    stopped: bool,
}

impl<S: Study> poincare::StepSource<S::Model, S::Ctrl> for Steps<'_, S> {
    type Tag = usize;
    fn next(&mut self) -> Option<(usize, S::Model, S::Ctrl, <S::Model as WalkerModel>::State)> {
        while self.started < self.reqs.len() {
            let i = self.started;
            self.started += 1;
            let (z, x) = self.reqs[i];
            match Ground::Slope.model(self.s, self.phi0, self.sigma, z) {
                Ok(m) => return Some((i, m, self.s.controller().clone(), x)),
                // A slope the walker cannot stand on: a fall (`step_on`).
                Err(_) => self.out[i] = Some(None),
            }
        }
        None
    }
    fn done(
        &mut self,
        i: usize,
        r: Result<poincare::StateReturn<<S::Model as WalkerModel>::State>, poincare::MapErrorOf<S::Model>>,
    ) {
        self.out[i] = match r {
            Ok(r) => Some(Some(r.post)),
            Err(MapError::Interrupted) => {
                self.stopped = true;
                None
            }
            Err(_) => Some(None),
        };
    }
}

/// The requests `reqs` walked side by side: each one's landing (`None`: a fall); `None` when
/// stopped.
fn walk<S: Study>(
    s: &S,
    phi0: f64,
    sigma: f64,
    reqs: &[(f64, <S::Model as WalkerModel>::State)],
    stop: &mut dyn FnMut() -> bool,
) -> Option<Vec<Option<<S::Model as WalkerModel>::State>>> {
    let mut src = Steps {
        s,
        phi0,
        sigma,
        reqs,
        started: 0,
        out: vec![None; reqs.len()],
        stopped: false,
    };
    if !poincare::drive_steps(&mut src, &step_config(s.sim()), stop) || src.stopped {
        return None;
    }
    src.out.into_iter().collect()
}

/// The transitions from each state of `x0s` (`None`: a node the model refuses, which falls):
/// a scan of `z`, the fall thresholds by bisection, the surviving slopes by quadrature. The
/// steps of one phase, over all the states, are walked side by side ([`walk`]); each state's
/// row is what walking its steps one at a time gives. `None` when stopped.
#[allow(clippy::too_many_arguments)]
fn transitions<S: Study>(
    s: &S,
    x0s: &[Option<<S::Model as WalkerModel>::State>],
    phi0: f64,
    cfg: &MarkovConfig,
    mesh: &Mesh,
    gl: &(Vec<f64>, Vec<f64>),
    ctl: &Control,
) -> Option<Vec<Row>> {
    let mut stop = ctl.stopper();
    let sigma = cfg.sigma;
    let zmax = cfg.z_max;
    let scan: Vec<f64> = (0..cfg.scan)
        .map(|j| -zmax + 2.0 * zmax * j as f64 / (cfg.scan - 1) as f64)
        .collect();
    let live: Vec<(usize, <S::Model as WalkerModel>::State)> = x0s
        .iter()
        .enumerate()
        .filter_map(|(i, x)| x.map(|x| (i, x)))
        .collect();
    let mut steps = vec![0u64; x0s.len()];
    // The scan.
    let reqs: Vec<_> = live
        .iter()
        .flat_map(|&(_, x)| scan.iter().map(move |&z| (z, x)))
        .collect();
    let landed = walk(s, phi0, sigma, &reqs, &mut stop)?;
    let alive: Vec<bool> = landed.iter().map(Option::is_some).collect();
    // Every change between falling and not falling, bisected (all of them in step).
    struct Cut {
        node: usize,
        a: f64,
        b: f64,
        left: bool,
        right: bool,
    }
    let mut cuts_of: Vec<Cut> = Vec::new();
    for (k, &(i, _)) in live.iter().enumerate() {
        steps[i] += scan.len() as u64;
        let al = &alive[k * scan.len()..(k + 1) * scan.len()];
        for j in 0..scan.len() - 1 {
            if al[j] != al[j + 1] {
                cuts_of.push(Cut {
                    node: k,
                    a: scan[j],
                    b: scan[j + 1],
                    left: al[j],
                    right: al[j + 1],
                });
            }
        }
    }
    loop {
        let open: Vec<usize> = (0..cuts_of.len())
            .filter(|&c| cuts_of[c].b - cuts_of[c].a > cfg.z_tol)
            .collect();
        if open.is_empty() {
            break;
        }
        let reqs: Vec<_> = open
            .iter()
            .map(|&c| (0.5 * (cuts_of[c].a + cuts_of[c].b), live[cuts_of[c].node].1))
            .collect();
        let landed = walk(s, phi0, sigma, &reqs, &mut stop)?;
        for (&c, l) in open.iter().zip(landed) {
            let cut = &mut cuts_of[c];
            steps[live[cut.node].0] += 1;
            let m = 0.5 * (cut.a + cut.b);
            if l.is_some() == cut.left {
                cut.a = m;
            } else {
                cut.b = m;
            }
        }
    }
    // Per state: the partition of [-z_max, z_max] into surviving and falling intervals, and
    // the quadrature points of the surviving ones.
    let mut reqs = Vec::new();
    let mut owner: Vec<(usize, f64)> = Vec::new();
    let mut totals = vec![0.0; live.len()];
    let mut rule = Vec::new();
    let mut c = 0;
    for (k, &(_, x)) in live.iter().enumerate() {
        let mut cuts = vec![(-zmax, alive[k * scan.len()])];
        while c < cuts_of.len() && cuts_of[c].node == k {
            cuts.push((0.5 * (cuts_of[c].a + cuts_of[c].b), cuts_of[c].right));
            c += 1;
        }
        cuts.push((zmax, false));
        for w in cuts.windows(2) {
            let ((a, survives), (b, _)) = (w[0], w[1]);
            rule.clear();
            normal_rule(a, b, gl, &mut rule);
            for &(z, p) in &rule {
                totals[k] += p;
                // Inside a surviving interval a step may still fall (a fall set narrower than
                // the scan's spacing): then its probability goes to the fall state.
                if survives {
                    reqs.push((z, x));
                    owner.push((k, p));
                }
            }
        }
    }
    let landed = walk(s, phi0, sigma, &reqs, &mut stop)?;
    let mut rows: Vec<Row> = (0..x0s.len())
        .map(|i| Row {
            entries: Vec::new(),
            outside: 0.0,
            steps: steps[i],
        })
        .collect();
    // Each state's landings (contiguous in `owner`) go to one scratch row, merged there and
    // copied out at their size: rows built in place, grown to 256 entries per landing and then
    // shrunk, left the allocator holes it could not reuse (1.7 GB for 35 M entries).
    let mut stencil = Vec::with_capacity(256);
    let mut scratch: Vec<(u32, f64)> = Vec::new();
    let mut j = 0;
    while j < owner.len() {
        let k = owner[j].0;
        let row = &mut rows[live[k].0];
        scratch.clear();
        while j < owner.len() && owner[j].0 == k {
            let ((_, p), (z, _)) = (owner[j], reqs[j]);
            row.steps += 1;
            if let Some(post) = &landed[j] {
                let p = p / totals[k];
                if mesh.stencil(&landing::<S>(post, phi0 + sigma * z), &mut stencil) {
                    row.outside += p;
                }
                for &(c, w) in &stencil {
                    if w != 0.0 {
                        scratch.push((c as u32, p * w));
                    }
                }
            }
            j += 1;
        }
        scratch.sort_by_key(|e| e.0);
        scratch.dedup_by(|later, first| {
            if later.0 == first.0 {
                first.1 += later.1;
                true
            } else {
                false
            }
        });
        row.entries = scratch.clone();
    }
    Some(rows)
}

/// The pilot walk: rounds of `cfg.pilot` steps on rough ground from `start`, restarted there
/// after each fall, each round as 8 independent walks (ChaCha8 streams `u64::MAX - 8 r - c`)
/// run in parallel, until the walk has fallen `cfg.pilot_falls` times or walked
/// `cfg.pilot_max` steps: the cloud and its falls. `None` when stopped.
fn pilot<S: Study>(
    s: &S,
    start: &<S::Model as WalkerModel>::State,
    phi0: f64,
    cfg: &MarkovConfig,
    ctl: &Control,
) -> Option<(Vec<ChainPoint>, u32)> {
    const WALKS: u32 = 8;
    let sim = step_config(s.sim());
    let mut cloud: Vec<ChainPoint> = Vec::with_capacity(cfg.pilot as usize + 1);
    let mut falls = 0u32;
    let mut walked = 0u32;
    let mut round = 0u64;
    while walked < cfg.pilot_max && (round == 0 || falls < cfg.pilot_falls) {
        let steps = cfg.pilot.min(cfg.pilot_max - walked);
        let parts: Vec<Option<(Vec<ChainPoint>, u32)>> = (0..WALKS)
            .into_par_iter()
            .map(|c| {
                let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
                rng.set_stream(u64::MAX - (round * u64::from(WALKS) + u64::from(c)));
                let n = steps / WALKS + u32::from(c < steps % WALKS);
                let mut stop = ctl.stopper();
                let mut x = *start;
                let mut out = Vec::with_capacity(n as usize);
                let mut fell = 0;
                for _ in 0..n {
                    let z: f64 = StandardNormal.sample(&mut rng);
                    match terrain::step_on(s, Ground::Slope, phi0, cfg.sigma, z, &sim, &x, &mut stop) {
                        Ok(post) => {
                            x = post;
                            out.push(landing::<S>(&x, phi0 + cfg.sigma * z));
                        }
                        Err(StepOutcome::Stopped) => return None,
                        Err(StepOutcome::Fell) => {
                            x = *start;
                            fell += 1;
                        }
                    }
                }
                Some((out, fell))
            })
            .collect();
        for p in parts {
            let (out, fell) = p?;
            cloud.extend(out);
            falls += fell;
        }
        walked += steps;
        round += 1;
    }
    Some((cloud, falls))
}

/// What a chain is built on: the mesh that the pilot walk placed, the slope and its spread,
/// and the pilot's steps and falls ([`plan`]). It travels between processes as numbers
/// ([`Self::to_numbers`], [`Self::from_numbers`]), exactly: the cluster path builds the rows of
/// one plan on many workers.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkovPlan {
    mesh: Mesh,
    /// The scenario's own slope, rad (the mean of every step's slope).
    pub phi0: f64,
    /// The slope's standard deviation, rad.
    pub sigma: f64,
    /// Steps of the pilot walk.
    pub pilot_steps: u64,
    /// Its falls (see [`MarkovMfpt::pilot_falls`]).
    pub pilot_falls: u32,
}

/// The length of [`MarkovPlan::to_numbers`]: a version, the slope and its spread, the nodes
/// per axis, the frame's mean, scale and axes, the mesh's corner and spacing, the pilot's
/// steps and falls.
const PLAN_NUMBERS: usize = 1 + 2 + 4 + 4 + 4 + 16 + 4 + 4 + 2;

impl MarkovPlan {
    /// States of the chain (mesh nodes); its rows are these and, last, the start's own.
    #[must_use]
    pub fn states(&self) -> usize {
        self.mesh.len()
    }

    /// Nodes per axis of the mesh.
    #[must_use]
    pub fn nodes(&self) -> [usize; 4] {
        self.mesh.n
    }

    /// The plan as `PLAN_NUMBERS` (41) numbers, exact: [`Self::from_numbers`] gives it back
    /// bit for bit.
    #[must_use]
    pub fn to_numbers(&self) -> Vec<f64> {
        let m = &self.mesh;
        let mut v = Vec::with_capacity(PLAN_NUMBERS);
        v.extend([1.0, self.phi0, self.sigma]);
        v.extend(m.n.map(|n| n as f64));
        v.extend(m.frame.mean.iter());
        v.extend(m.frame.scale.iter());
        v.extend(m.frame.axes.iter());
        v.extend(m.lo);
        v.extend(m.step);
        v.extend([self.pilot_steps as f64, f64::from(self.pilot_falls)]);
        v
    }

    /// The plan of [`Self::to_numbers`].
    ///
    /// # Errors
    /// [`AnalysisError::Invalid`] (`plan`) for numbers that are no plan: another length or
    /// version, a non-finite number, a mesh outside [`MarkovConfig::nodes`]' bounds, a
    /// non-positive spread, scale or spacing.
    pub fn from_numbers(v: &[f64]) -> Result<Self, AnalysisError> {
        let bad = |why: &str| invalid("plan", format!("not a plan of the chain: {why}"));
        if v.len() != PLAN_NUMBERS {
            return Err(bad(&format!("{} numbers, not {PLAN_NUMBERS}", v.len())));
        }
        if v[0] != 1.0 {
            return Err(bad(&format!("version {}, not 1", v[0])));
        }
        if v.iter().any(|x| !x.is_finite()) {
            return Err(bad("a number is not finite"));
        }
        let count = |x: f64, max: f64| (x >= 0.0 && x <= max && x.fract() == 0.0).then_some(x as usize);
        let mut n = [0usize; 4];
        for d in 0..4 {
            n[d] = count(v[3 + d], 64.0)
                .filter(|&k| k >= 2)
                .ok_or_else(|| bad("2 to 64 nodes per axis"))?;
        }
        if n.iter().product::<usize>() > 50_000 {
            return Err(bad("at most 50 000 nodes"));
        }
        let four = |at: usize| ChainPoint::from_column_slice(&v[at..at + 4]);
        let (mean, scale) = (four(7), four(11));
        let axes = Matrix4::from_column_slice(&v[15..31]);
        let lo = [v[31], v[32], v[33], v[34]];
        let step = [v[35], v[36], v[37], v[38]];
        // All finite (checked above), so `<=` catches every bad one.
        if v[2] <= 0.0 || scale.iter().chain(&step).any(|x| *x <= 0.0) {
            return Err(bad("sigma, the scale and the spacing must be positive"));
        }
        let pilot_steps = count(v[39], 2f64.powi(53)).ok_or_else(|| bad("pilot steps"))? as u64;
        let pilot_falls = u32::try_from(count(v[40], f64::from(u32::MAX)).ok_or_else(|| bad("pilot falls"))?)
            .map_err(|_| bad("pilot falls"))?;
        Ok(Self {
            mesh: Mesh {
                frame: Frame { mean, scale, axes },
                n,
                lo,
                step,
            },
            phi0: v[1],
            sigma: v[2],
            pilot_steps,
            pilot_falls,
        })
    }
}

/// The estimates of a chain whose rows were not all computed (a stop): NaN.
fn incomplete(steps: u64, pilot_steps: u64, pilot_falls: u32) -> MarkovMfpt {
    MarkovMfpt {
        lambda2: f64::NAN,
        mfpt: f64::NAN,
        mfpt_start: f64::NAN,
        outside_max: f64::NAN,
        outside: f64::NAN,
        states: 0,
        transitions: 0,
        steps,
        pilot_steps,
        pilot_falls,
        iterations: 0,
        complete: false,
    }
}

/// The slope of scenario `s`, and the settings checked.
fn slope_of<S: Study>(s: &S, cfg: &MarkovConfig) -> Result<f64, AnalysisError> {
    check(cfg)?;
    let phi0 = s
        .param("phi")
        .ok_or_else(|| invalid("scenario", "the walker has no slope `phi`"))?;
    step_config(s.sim()).validate()?;
    Ok(phi0)
}

/// The plan of the chain of scenario `s` (slope `phi_0` its own) at `cfg.sigma` from the
/// post-impact state `start`: the pilot walk and the mesh around its cloud. `None` when
/// stopped.
///
/// # Errors
/// [`AnalysisError`] for invalid settings, a scenario without a slope, or a pilot walk that
/// never leaves its start (every step falls).
pub fn plan<S: Study>(
    s: &S,
    start: &<S::Model as WalkerModel>::State,
    cfg: &MarkovConfig,
    ctl: &Control,
) -> Result<Option<MarkovPlan>, AnalysisError> {
    let phi0 = slope_of(s, cfg)?;
    let Some((mut cloud, pilot_falls)) = pilot(s, start, phi0, cfg, ctl) else {
        return Ok(None);
    };
    let pilot_steps = cloud.len() as u64 + u64::from(pilot_falls);
    if cloud.len() < 16 {
        return Err(invalid(
            "pilot",
            format!(
                "only {} of {} pilot steps did not fall: the walk does not hold at this sigma",
                cloud.len(),
                pilot_steps
            ),
        ));
    }
    cloud.push(landing::<S>(start, phi0));
    Ok(Some(MarkovPlan {
        mesh: Mesh::around(&cloud, cfg)?,
        phi0,
        sigma: cfg.sigma,
        pilot_steps,
        pilot_falls,
    }))
}

/// Rows `range` of the chain of `plan` (row `i < plan.states()` is mesh node `i`'s, row
/// `plan.states()` the start's own: its exact transitions), in parallel over blocks of nodes;
/// each row is the same whatever the range it was computed in. The walk's settings (`z_max`,
/// `scan`, `z_tol`, `per_unit`) are `cfg`'s, the slope, its spread and the mesh the plan's.
/// `None` when stopped.
///
/// # Errors
/// [`AnalysisError`] for invalid settings, a range past the rows, or rows that would pass
/// [`MAX_TRANSITIONS`] (naming `nodes`).
pub fn chain_rows<S: Study>(
    s: &S,
    start: &<S::Model as WalkerModel>::State,
    plan: &MarkovPlan,
    cfg: &MarkovConfig,
    range: core::ops::Range<usize>,
    ctl: &Control,
) -> Result<Option<Vec<Row>>, AnalysisError> {
    let cfg = MarkovConfig {
        sigma: plan.sigma,
        ..*cfg
    };
    slope_of(s, &cfg)?;
    let n = plan.states();
    if range.start > range.end || range.end > n + 1 {
        return Err(invalid(
            "rows",
            format!("a range of the chain's {} rows, not {range:?}", n + 1),
        ));
    }
    let (phi0, mesh) = (plan.phi0, &plan.mesh);
    let gl = gauss_legendre(cfg.per_unit);
    // The nodes' states (None for a slope the model refuses: nothing to walk from, it falls),
    // and last the start's own (its exact transitions, not its mesh interpolation).
    let states: Vec<Option<<S::Model as WalkerModel>::State>> = range
        .clone()
        .map(|i| {
            if i == n {
                return Some(*start);
            }
            let y = mesh.point(i);
            let model = s.model_on_slope(y[3]).ok()?;
            Some(model.state_from_section(&SectionPoint::new(y[0], y[1], y[2])))
        })
        .collect();
    // The rows' entries counted as the blocks end: a mesh whose chain would outgrow
    // MAX_TRANSITIONS stops there with an error, not an exhausted memory.
    let entries = AtomicUsize::new(0);
    let too_big = AtomicBool::new(false);
    let rows: Vec<Option<Vec<Row>>> = states
        .par_chunks(BLOCK)
        .map(|block| {
            if (ctl.stop)() || too_big.load(Ordering::Relaxed) {
                return None;
            }
            let r = transitions(s, block, phi0, &cfg, mesh, &gl, ctl);
            if let Some(rows) = &r {
                let e: usize = rows.iter().map(|r| r.entries.len()).sum();
                if entries.fetch_add(e, Ordering::Relaxed) + e > MAX_TRANSITIONS {
                    too_big.store(true, Ordering::Relaxed);
                }
            }
            (ctl.progress)(block.len() as u64);
            r
        })
        .collect();
    if too_big.load(Ordering::Relaxed) {
        return Err(invalid(
            "nodes",
            format!(
                "a chain of at most {MAX_TRANSITIONS} transitions (16 bytes each); this mesh of {n} states \
                 passed that after {} of them: fewer nodes",
                entries.load(Ordering::Relaxed)
            ),
        ));
    }
    if rows.iter().any(Option::is_none) {
        return Ok(None);
    }
    Ok(Some(rows.into_iter().flatten().flatten().collect()))
}

/// The chain's estimates from all of its rows (`plan.states() + 1` of them, [`chain_rows`]):
/// the power iteration for `lambda2` and the start's MFPT. Serial; it answers `ctl`'s stop
/// every iteration (then the estimates are NaN, `complete` false).
///
/// # Errors
/// [`AnalysisError::Invalid`] (`rows`) for another number of rows, a column past the mesh or a
/// non-finite probability, and past [`MAX_TRANSITIONS`].
pub fn estimate(plan: &MarkovPlan, rows: Vec<Row>, ctl: &Control) -> Result<MarkovMfpt, AnalysisError> {
    let n = plan.states();
    let (pilot_steps, pilot_falls) = (plan.pilot_steps, plan.pilot_falls);
    if rows.len() != n + 1 {
        return Err(invalid(
            "rows",
            format!(
                "the chain's {} rows (its {n} states and the start), not {}",
                n + 1,
                rows.len()
            ),
        ));
    }
    let entries: usize = rows.iter().map(|r| r.entries.len()).sum();
    if entries > MAX_TRANSITIONS {
        return Err(invalid(
            "nodes",
            format!("a chain of at most {MAX_TRANSITIONS} transitions, not {entries}: fewer nodes"),
        ));
    }
    if rows
        .iter()
        .any(|r| !r.outside.is_finite() || r.entries.iter().any(|&(c, p)| c as usize >= n || !p.is_finite()))
    {
        return Err(invalid(
            "rows",
            format!("columns below {n} and finite probabilities"),
        ));
    }
    let steps = pilot_steps + rows.iter().map(|r| r.steps).sum::<u64>();
    let mut rows = rows;
    let start_row = rows.pop().expect("the start's row");
    let transitions = rows.iter().map(|r| r.entries.len()).sum();
    let outside_max = rows.iter().map(|r| r.outside).fold(0.0, f64::max);
    // Power iteration on the quasi-stationary distribution, from the start's first step.
    let mut pi = vec![0.0; n];
    for &(c, p) in &start_row.entries {
        pi[c as usize] += p;
    }
    let mut next = vec![0.0; n];
    let apply = |v: &[f64], out: &mut [f64]| {
        out.iter_mut().for_each(|x| *x = 0.0);
        for (r, &p) in rows.iter().zip(v) {
            if p != 0.0 {
                for &(c, q) in &r.entries {
                    out[c as usize] += p * q;
                }
            }
        }
    };
    let mut lambda = 0.0;
    let mut iterations = 0;
    let mass0: f64 = pi.iter().sum();
    // An empty start row: the start falls in one step (lambda 0, MFPT 1). A negative mass
    // (the interpolation's negative weights) is no distribution: no estimate.
    if mass0 < 0.0 {
        lambda = f64::NAN;
    }
    if mass0 > 0.0 {
        pi.iter_mut().for_each(|v| *v /= mass0);
        lambda = f64::NAN;
        for it in 1..=MAX_ITERATIONS {
            apply(&pi, &mut next);
            let mass: f64 = next.iter().sum();
            iterations = it;
            if mass == 0.0 {
                // Everything falls on the next step.
                lambda = 0.0;
                break;
            }
            if mass.is_nan() || mass < 0.0 {
                lambda = f64::NAN;
                break;
            }
            next.iter_mut().for_each(|v| *v /= mass);
            core::mem::swap(&mut pi, &mut next);
            let done = (mass - lambda).abs() <= 1e-13 * mass && it > 10;
            lambda = mass;
            if done {
                break;
            }
            if it == MAX_ITERATIONS {
                // Not settled: a number here would be a guess.
                lambda = f64::NAN;
            }
            // One iteration over the rows takes milliseconds on a large mesh: ask every time,
            // and an iteration stopped short is no estimate.
            if (ctl.stop)() {
                return Ok(incomplete(steps, pilot_steps, pilot_falls));
            }
        }
    }
    let outside = rows.iter().zip(&pi).map(|(r, p)| r.outside * p).sum();
    // m = 1 + Q m by iteration from m = 1; the error decays as lambda^k along the
    // quasi-stationary mode, so m + (m - m_prev) lambda / (1 - lambda) is its limit once the
    // other modes have died out. The start's value: one exact step, then the mesh.
    let start_of = |m: &[f64]| {
        1.0 + start_row
            .entries
            .iter()
            .map(|&(c, p)| p * m[c as usize])
            .sum::<f64>()
    };
    // lambda2 >= 1 says the fall rate is below what the mesh resolves (the interpolation's
    // negative weights let the chain err on either side of 1), not that the walk never falls.
    let mfpt_start = if lambda.is_nan() || lambda >= 1.0 {
        f64::NAN
    } else {
        let mut m = vec![1.0; n];
        let mut prev_est = f64::NAN;
        let mut est = f64::NAN;
        // The extrapolation multiplies the rounding of `after - before` by lambda / (1 - lambda),
        // about the MFPT: the tolerance grows with it, or a long MFPT would never settle.
        let tol = 1e-11_f64.max(64.0 * f64::EPSILON * lambda / (1.0 - lambda));
        for it in 1..=MAX_ITERATIONS {
            let before = start_of(&m);
            // m <- 1 + Q m (Q acting on the right: row i's entries are its next states).
            let mut m2 = vec![1.0; n];
            for (i, r) in rows.iter().enumerate() {
                m2[i] += r.entries.iter().map(|&(c, q)| q * m[c as usize]).sum::<f64>();
            }
            m = m2;
            let after = start_of(&m);
            est = after + (after - before) * lambda / (1.0 - lambda);
            if it > 10 && (est - prev_est).abs() <= tol * est.abs() {
                break;
            }
            if it == MAX_ITERATIONS {
                est = f64::NAN;
                break;
            }
            if (ctl.stop)() {
                return Ok(incomplete(steps, pilot_steps, pilot_falls));
            }
            prev_est = est;
        }
        est
    };
    Ok(MarkovMfpt {
        lambda2: lambda,
        mfpt: if lambda < 1.0 {
            1.0 / (1.0 - lambda)
        } else {
            f64::NAN
        },
        mfpt_start,
        outside_max,
        outside,
        states: n,
        transitions,
        steps,
        pilot_steps,
        pilot_falls,
        iterations,
        complete: true,
    })
}

/// The chain's estimates of the MFPT of scenario `s` (slope `phi_0` its own) at `cfg.sigma`,
/// from the post-impact state `start` (the gait's cycle), in parallel over the mesh nodes:
/// [`plan`], [`chain_rows`] of every row, [`estimate`].
///
/// # Errors
/// [`AnalysisError`] for invalid settings, a scenario without a slope, or a pilot walk that
/// never leaves its start (every step falls).
pub fn markov_mfpt<S: Study>(
    s: &S,
    start: &<S::Model as WalkerModel>::State,
    cfg: &MarkovConfig,
    ctl: &Control,
) -> Result<MarkovMfpt, AnalysisError> {
    let Some(plan) = plan(s, start, cfg, ctl)? else {
        return Ok(incomplete(0, 0, 0));
    };
    let Some(rows) = chain_rows(s, start, &plan, cfg, 0..plan.states() + 1, ctl)? else {
        return Ok(incomplete(plan.pilot_steps, plan.pilot_steps, plan.pilot_falls));
    };
    estimate(&plan, rows, ctl)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_legendre_integrates_polynomials_to_degree_2n_minus_1() {
        for n in 1..=8 {
            let (t, w) = gauss_legendre(n);
            for p in 0..2 * n as i32 {
                let got: f64 = t.iter().zip(&w).map(|(t, w)| w * t.powi(p)).sum();
                let want = if p % 2 == 1 { 0.0 } else { 2.0 / f64::from(p + 1) };
                assert!((got - want).abs() < 1e-13, "n = {n}, p = {p}: {got}");
            }
        }
        // The classical 2-point rule: nodes ±1/√3, weights 1.
        let (t, w) = gauss_legendre(2);
        assert!((t[1] - 1.0 / 3f64.sqrt()).abs() < 1e-15 && (w[0] - 1.0).abs() < 1e-14);
    }

    #[test]
    fn the_normal_rule_integrates_the_density_and_its_moments() {
        let gl = gauss_legendre(3);
        let mut rule = Vec::new();
        normal_rule(-6.0, 6.0, &gl, &mut rule);
        let moment = |p: i32| rule.iter().map(|(z, w)| w * z.powi(p)).sum::<f64>();
        assert!((moment(0) - 1.0).abs() < 1e-6, "{}", moment(0));
        assert!((moment(2) - 1.0).abs() < 1e-5 && (moment(4) - 3.0).abs() < 1e-4);
        // Phi(1) - Phi(-1) = 0.682689492...
        rule.clear();
        normal_rule(-1.0, 1.0, &gauss_legendre(6), &mut rule);
        assert!((rule.iter().map(|r| r.1).sum::<f64>() - 0.682_689_492_137_086).abs() < 1e-9);
    }

    #[test]
    fn interpolation_in_the_principal_frame_keeps_a_landings_mean_and_spread() {
        // A tilted, thin cloud: the frame follows it, and the weights sum to one.
        let cloud: Vec<ChainPoint> = (0..200)
            .map(|i| {
                let t = f64::from(i) / 199.0 - 0.5;
                let e = (f64::from(i) * 0.7).sin() * 0.01;
                ChainPoint::new(
                    t,
                    2.0 * t + e,
                    -t + 0.5 * e,
                    0.05 + 0.001 * t + 0.002 * (f64::from(i) * 1.3).cos(),
                )
            })
            .collect();
        let mesh_of = |nodes| {
            let cfg = MarkovConfig {
                nodes,
                margin: 0.2,
                ..MarkovConfig::default()
            };
            Mesh::around(&cloud, &cfg).unwrap()
        };
        let interp = |mesh: &Mesh, y: &ChainPoint, f: &dyn Fn(&Vector4<f64>) -> f64| {
            let mut st = Vec::new();
            assert!(!mesh.stencil(y, &mut st), "{y} outside");
            assert!((st.iter().map(|c| c.1).sum::<f64>() - 1.0).abs() < 1e-13);
            let at = |i: usize| f(&mesh.frame.principal(&mesh.point(i)));
            (st.iter().map(|&(i, w)| w * at(i)).sum::<f64>(), st.len())
        };
        // Cubic along every axis: every polynomial of degree 3 per axis (so the second moments
        // about any point: no spread added) is reproduced.
        let cubic = mesh_of([5, 4, 4, 4]);
        let long = cubic.frame.axes.column(0).map(f64::abs);
        assert!(
            long[0] > 0.3 && long[1] > 0.3,
            "along the cloud's length first: {long}"
        );
        let f = |u: &Vector4<f64>| {
            u[0].powi(3) - 2.0 * u[1] * u[1] * u[2] + u[0] * u[1] * u[2] * u[3] + 0.5 * u[3].powi(3) - u[2]
        };
        for y in &cloud[10..190] {
            let (got, len) = interp(&cubic, y, &f);
            let want = f(&cubic.frame.principal(y));
            assert!(
                len == 256 && (got - want).abs() < 1e-9 * (1.0 + want.abs()),
                "{got} vs {want}"
            );
        }
        // Linear along the axes of 2 or 3 nodes: exact for functions linear along them.
        let mixed = mesh_of([5, 4, 3, 2]);
        let g = |u: &Vector4<f64>| u[0].powi(3) + u[1] * u[1] * u[2] - 4.0 * u[3] + u[2] * u[3];
        for y in &cloud[10..190] {
            let (got, len) = interp(&mixed, y, &g);
            let want = g(&mixed.frame.principal(y));
            assert!(
                len == 64 && (got - want).abs() < 1e-9 * (1.0 + want.abs()),
                "{got} vs {want}"
            );
        }
        let far = ChainPoint::new(5.0, 0.0, 0.0, 0.05);
        assert!(cubic.stencil(&far, &mut Vec::new()));
    }
}
