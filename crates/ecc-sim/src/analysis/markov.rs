//! The mean first-passage time on rough ground from the discretised step-to-step Markov chain
//! (Byl & Tedrake's metastable walking), to set beside the Monte Carlo estimate of
//! [`super::terrain`].
//!
//! **The chain's state.** With a new slope every step, the post-impact state after a step lies
//! on the heel-strike surface of the slope just walked, so the state is the section point `x`
//! (three coordinates, [`crate::poincare`]) *and* that slope: the chain point
//! `y = (x_0, x_1, x_2, phi)`, which is the whole post-impact state (angles from the vertical).
//!
//! **The mesh, where the walk is.** A pilot walk on the same rough ground (from the gait's
//! cycle, restarted there after each fall) gives a cloud of chain points. The mesh is a regular
//! grid in the cloud's principal axes (coordinates scaled by their spread first), its box the
//! `quantile .. 1 - quantile` range of the cloud along each axis widened by `margin` of its width
//! on each side. The cloud is thin in some directions (the walk forgets its past at the rate of
//! the cycle's multipliers), so a few nodes across those suffice, and nodes are not wasted on
//! corners of an axis-aligned box that the walk never visits (and from which it falls: the
//! first version of this chain, on an axis-aligned box, put probability there by interpolation
//! and under-estimated the MFPT tenfold).
//!
//! **The transitions, exact in the slope.** Whether a step falls is a sharp function of its
//! slope: quadrature of the slope (Gauss–Hermite nodes, say) would place the fall threshold
//! somewhere between two nodes, an error as large as the fall probability itself. So from each
//! node the next slope `phi_0 + sigma z` is scanned over `|z| <= z_max`, every change between
//! falling and not falling is located by bisection on `z` (to `z_tol`), the fall set's probability
//! is integrated exactly (up to the quadrature of the normal density), and the surviving
//! intervals are integrated by Gauss–Legendre (`per_unit` points per unit of `z`); each landing
//! point is spread over the 16 mesh nodes around it by its multilinear weights (a landing
//! outside the box is clamped onto it; that mass is reported). The tails `|z| > z_max`
//! (probability `2 Phi(-z_max)`, 2e-9 at 6) are left out: the slope is a normal truncated there.
//!
//! **The estimates.** `Q`, the chain without its absorbing fall state, is substochastic. Its
//! largest eigenvalue `lambda_2` (the whole chain's second, after the fall state's 1) is the
//! probability of not falling per step once the walk has forgotten its start:
//! `MFPT = 1 / (1 - lambda_2)` (power iteration on the quasi-stationary distribution). The
//! expected number of steps tried from the gait's cycle, the quantity Monte Carlo estimates,
//! solves `m = 1 + Q m` (iterated, its slowest mode `lambda_2^n` extrapolated away); it is
//! larger than `1 / (1 - lambda_2)` by the transient from the cycle, which matters when the MFPT
//! is short.

use super::terrain::{self, Ground, StepOutcome};
use super::{invalid, step_config, AnalysisError, Control, Study};
use crate::poincare::SectionPoint;
use crate::walker::WalkerModel;
use nalgebra::{DMatrix, Matrix4, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

/// A point of the chain: the section point and the slope it lies on, `(x_0, x_1, x_2, phi)`.
pub type ChainPoint = Vector4<f64>;

/// Settings of the chain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkovConfig {
    /// Slope standard deviation, rad (> 0).
    pub sigma: f64,
    /// Mesh nodes along the principal axes of the pilot cloud, widest first (2 to 64 each, at
    /// most 100 000 in all).
    pub nodes: [usize; 4],
    /// Steps of the pilot walk that places the mesh (at least 100).
    pub pilot: u32,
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
    /// The mesh and quadrature settings of the agreement test with Monte Carlo; `sigma` must be
    /// set.
    fn default() -> Self {
        Self {
            sigma: 0.0,
            nodes: [10, 6, 3, 3],
            pilot: 4000,
            seed: 0,
            quantile: 0.0,
            margin: 0.1,
            z_max: 6.0,
            scan: 25,
            z_tol: 1e-4,
            per_unit: 3,
        }
    }
}

/// The chain's estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkovMfpt {
    /// The largest eigenvalue of `Q`: the per-step probability of not falling, metastably.
    pub lambda2: f64,
    /// `1 / (1 - lambda2)`, steps (`inf` when `lambda2 = 1`).
    pub mfpt: f64,
    /// The expected number of steps tried before a fall (the falling step included) from the
    /// gait's cycle: what the Monte Carlo of [`super::terrain`] estimates.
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

fn check(cfg: &MarkovConfig) -> Result<(), AnalysisError> {
    if !(cfg.sigma.is_finite() && cfg.sigma > 0.0) {
        return Err(invalid(
            "sigma",
            "a finite number > 0 (on smooth ground nothing falls: the MFPT is infinite)",
        ));
    }
    if cfg.nodes.iter().any(|n| !(2..=64).contains(n)) || cfg.nodes.iter().product::<usize>() > 100_000 {
        return Err(invalid(
            "nodes",
            "2 to 64 mesh nodes per axis, at most 100 000 in all",
        ));
    }
    if cfg.pilot < 100 {
        return Err(invalid("pilot", "at least 100 steps"));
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
    if cfg.scan < 3 {
        return Err(invalid("scan", "at least 3 points"));
    }
    if !(cfg.z_tol > 0.0 && cfg.z_tol <= 0.1) {
        return Err(invalid("z_tol", "in (0, 0.1]"));
    }
    if !(1..=8).contains(&cfg.per_unit) {
        return Err(invalid("per_unit", "1 to 8 points per unit of z"));
    }
    Ok(())
}

/// The principal axes of a cloud: `u = axes^T ((y - mean) / scale)`.
#[derive(Debug, Clone, Copy)]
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
#[derive(Debug, Clone, Copy)]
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
    /// The 16 corners around `y` (clamped into the box) with their multilinear weights, and
    /// whether `y` lay outside the box.
    fn corners(&self, y: &ChainPoint) -> ([(usize, f64); 16], bool) {
        let u = self.frame.principal(y);
        let mut base = [0usize; 4];
        let mut frac = [0.0; 4];
        let mut outside = false;
        for d in 0..4 {
            let s = (u[d] - self.lo[d]) / self.step[d];
            let top = (self.n[d] - 1) as f64;
            // NaN counts as outside and lands on the lower corner.
            if !(0.0..=top).contains(&s) {
                outside = true;
            }
            let s = if s.is_nan() { 0.0 } else { s.clamp(0.0, top) };
            let b = (s.floor() as usize).min(self.n[d] - 2);
            base[d] = b;
            frac[d] = s - b as f64;
        }
        let mut out = [(0usize, 0.0); 16];
        for (c, o) in out.iter_mut().enumerate() {
            let mut idx = 0;
            let mut stride = 1;
            let mut w = 1.0;
            for d in 0..4 {
                let up = (c >> d) & 1 == 1;
                idx += (base[d] + usize::from(up)) * stride;
                stride *= self.n[d];
                w *= if up { frac[d] } else { 1.0 - frac[d] };
            }
            *o = (idx, w);
        }
        (out, outside)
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

/// One node's row of `Q`: (column, probability), the probability of landing outside the box,
/// and the steps walked; `None` when stopped.
struct Row {
    entries: Vec<(u32, f64)>,
    outside: f64,
    steps: u64,
}

/// The chain point of the post-impact state `x` on the slope `phi` it was struck on.
fn landing<S: Study>(x: &<S::Model as WalkerModel>::State, phi: f64) -> ChainPoint {
    let p = <S::Model as WalkerModel>::section_of(x);
    ChainPoint::new(p[0], p[1], p[2], phi)
}

/// The transitions from state `x0`: a scan of `z`, the fall thresholds by bisection, the
/// surviving slopes by quadrature. `None` when stopped.
fn transitions<S: Study>(
    s: &S,
    x0: &<S::Model as WalkerModel>::State,
    phi0: f64,
    cfg: &MarkovConfig,
    mesh: &Mesh,
    gl: &(Vec<f64>, Vec<f64>),
    ctl: &Control,
) -> Option<Row> {
    let sim = step_config(s.sim());
    let mut stop = ctl.stopper();
    let mut steps = 0u64;
    // One step on slope phi0 + sigma z: Ok(Some(landing)), Ok(None) for a fall, Err when
    // stopped ([`terrain::step_on`], as in the Monte Carlo).
    let mut step = |z: f64| -> Result<Option<ChainPoint>, ()> {
        steps += 1;
        match terrain::step_on(s, Ground::Slope, phi0, cfg.sigma, z, &sim, x0, &mut stop) {
            Ok(post) => Ok(Some(landing::<S>(&post, phi0 + cfg.sigma * z))),
            Err(StepOutcome::Stopped) => Err(()),
            Err(StepOutcome::Fell) => Ok(None),
        }
    };
    let zmax = cfg.z_max;
    let scan: Vec<f64> = (0..cfg.scan)
        .map(|j| -zmax + 2.0 * zmax * j as f64 / (cfg.scan - 1) as f64)
        .collect();
    let mut alive = Vec::with_capacity(scan.len());
    for &z in &scan {
        alive.push(step(z).ok()?.is_some());
    }
    // The partition of [-z_max, z_max] into surviving and falling intervals.
    let mut cuts = vec![(-zmax, alive[0])];
    for j in 0..scan.len() - 1 {
        if alive[j] != alive[j + 1] {
            let (mut a, mut b) = (scan[j], scan[j + 1]);
            while b - a > cfg.z_tol {
                let m = 0.5 * (a + b);
                if step(m).ok()?.is_some() == alive[j] {
                    a = m;
                } else {
                    b = m;
                }
            }
            cuts.push((0.5 * (a + b), alive[j + 1]));
        }
    }
    cuts.push((zmax, false));
    let mut total = 0.0;
    let mut landings: Vec<(ChainPoint, f64)> = Vec::new();
    let mut rule = Vec::new();
    for w in cuts.windows(2) {
        let ((a, survives), (b, _)) = (w[0], w[1]);
        rule.clear();
        normal_rule(a, b, gl, &mut rule);
        for &(z, p) in &rule {
            total += p;
            if survives {
                // Inside a surviving interval a step may still fall (a fall set narrower than
                // the scan's spacing): then its probability goes to the fall state.
                if let Some(y) = step(z).ok()? {
                    landings.push((y, p));
                }
            }
        }
    }
    let mut entries: Vec<(u32, f64)> = Vec::with_capacity(16 * landings.len());
    let mut outside = 0.0;
    for (y, p) in landings {
        let p = p / total;
        let (cs, out) = mesh.corners(&y);
        if out {
            outside += p;
        }
        for (c, w) in cs {
            if w > 0.0 {
                entries.push((c as u32, p * w));
            }
        }
    }
    entries.sort_by_key(|e| e.0);
    entries.dedup_by(|later, first| {
        if later.0 == first.0 {
            first.1 += later.1;
            true
        } else {
            false
        }
    });
    Some(Row {
        entries,
        outside,
        steps,
    })
}

/// The pilot walk: `cfg.pilot` steps on rough ground from `start`, restarted there after each
/// fall, as 8 independent walks (ChaCha8 streams `u64::MAX - c`) run in parallel. `None` when
/// stopped.
fn pilot<S: Study>(
    s: &S,
    start: &<S::Model as WalkerModel>::State,
    phi0: f64,
    cfg: &MarkovConfig,
    ctl: &Control,
) -> Option<Vec<ChainPoint>> {
    const WALKS: u32 = 8;
    let sim = step_config(s.sim());
    let parts: Vec<Option<Vec<ChainPoint>>> = (0..WALKS)
        .into_par_iter()
        .map(|c| {
            let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
            rng.set_stream(u64::MAX - u64::from(c));
            let n = cfg.pilot / WALKS + u32::from(c < cfg.pilot % WALKS);
            let mut stop = ctl.stopper();
            let mut x = *start;
            let mut out = Vec::with_capacity(n as usize);
            for _ in 0..n {
                let z: f64 = StandardNormal.sample(&mut rng);
                match terrain::step_on(s, Ground::Slope, phi0, cfg.sigma, z, &sim, &x, &mut stop) {
                    Ok(post) => {
                        x = post;
                        out.push(landing::<S>(&x, phi0 + cfg.sigma * z));
                    }
                    Err(StepOutcome::Stopped) => return None,
                    Err(StepOutcome::Fell) => x = *start,
                }
            }
            Some(out)
        })
        .collect();
    let mut cloud: Vec<ChainPoint> = Vec::with_capacity(cfg.pilot as usize + 1);
    for p in parts {
        cloud.extend(p?);
    }
    Some(cloud)
}

/// The chain's estimates of the MFPT of scenario `s` (slope `phi_0` its own) at `cfg.sigma`,
/// from the post-impact state `start` (the gait's cycle), in parallel over the mesh nodes.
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
    check(cfg)?;
    let phi0 = s
        .param("phi")
        .ok_or_else(|| invalid("scenario", "the walker has no slope `phi`"))?;
    step_config(s.sim()).validate()?;
    let incomplete = |steps: u64| MarkovMfpt {
        lambda2: f64::NAN,
        mfpt: f64::NAN,
        mfpt_start: f64::NAN,
        outside_max: f64::NAN,
        outside: f64::NAN,
        states: 0,
        transitions: 0,
        steps,
        iterations: 0,
        complete: false,
    };
    let Some(mut cloud) = pilot(s, start, phi0, cfg, ctl) else {
        return Ok(incomplete(u64::from(cfg.pilot)));
    };
    if cloud.len() < 16 {
        return Err(invalid(
            "pilot",
            format!(
                "only {} of {} pilot steps did not fall: the walk does not hold at this sigma",
                cloud.len(),
                cfg.pilot
            ),
        ));
    }
    cloud.push(landing::<S>(start, phi0));
    let mesh = Mesh::around(&cloud, cfg)?;
    let gl = gauss_legendre(cfg.per_unit);
    let n = mesh.len();
    let rows: Vec<Option<Row>> = (0..=n)
        .into_par_iter()
        .map(|i| {
            if (ctl.stop)() {
                return None;
            }
            // Row n is the start's own (its exact transitions, not its mesh interpolation).
            let r = if i == n {
                transitions(s, start, phi0, cfg, &mesh, &gl, ctl)
            } else {
                let y = mesh.point(i);
                match s.model_on_slope(y[3]) {
                    Ok(model) => {
                        let x = model.state_from_section(&SectionPoint::new(y[0], y[1], y[2]));
                        transitions(s, &x, phi0, cfg, &mesh, &gl, ctl)
                    }
                    // A node on a slope the model refuses: nothing to walk from; it falls.
                    Err(_) => Some(Row {
                        entries: Vec::new(),
                        outside: 0.0,
                        steps: 0,
                    }),
                }
            };
            (ctl.progress)(1);
            r
        })
        .collect();
    let steps = u64::from(cfg.pilot) + rows.iter().flatten().map(|r| r.steps).sum::<u64>();
    if rows.iter().any(Option::is_none) {
        return Ok(incomplete(steps));
    }
    let mut rows: Vec<Row> = rows.into_iter().flatten().collect();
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
    if mass0 > 0.0 {
        pi.iter_mut().for_each(|v| *v /= mass0);
        for it in 1..=1_000_000u32 {
            apply(&pi, &mut next);
            let mass: f64 = next.iter().sum();
            iterations = it;
            if mass <= 0.0 {
                lambda = 0.0;
                break;
            }
            next.iter_mut().for_each(|v| *v /= mass);
            core::mem::swap(&mut pi, &mut next);
            let done = (mass - lambda).abs() <= 1e-14 * mass && it > 10;
            lambda = mass;
            if done || (it % 64 == 0 && (ctl.stop)()) {
                break;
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
    let mfpt_start = if lambda >= 1.0 {
        f64::INFINITY
    } else {
        let mut m = vec![1.0; n];
        let mut prev_est = f64::NAN;
        let mut est = f64::NAN;
        for it in 1..=1_000_000u32 {
            let before = start_of(&m);
            // m <- 1 + Q m (Q acting on the right: row i's entries are its next states).
            let mut m2 = vec![1.0; n];
            for (i, r) in rows.iter().enumerate() {
                m2[i] += r.entries.iter().map(|&(c, q)| q * m[c as usize]).sum::<f64>();
            }
            m = m2;
            let after = start_of(&m);
            est = after + (after - before) * lambda / (1.0 - lambda);
            if it > 10 && (est - prev_est).abs() <= 1e-11 * est.abs() {
                break;
            }
            if it % 64 == 0 && (ctl.stop)() {
                break;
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
            f64::INFINITY
        },
        mfpt_start,
        outside_max,
        outside,
        states: n,
        transitions,
        steps,
        iterations,
        complete: true,
    })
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
    fn interpolation_in_the_principal_frame_reproduces_linear_functions() {
        // A tilted, thin cloud: the frame follows it, the weights sum to one and reproduce
        // any linear function of the chain point inside the box.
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
        let cfg = MarkovConfig {
            nodes: [5, 4, 3, 3],
            margin: 0.2,
            ..MarkovConfig::default()
        };
        let mesh = Mesh::around(&cloud, &cfg).unwrap();
        // Along the cloud's length first.
        let long = mesh.frame.axes.column(0).map(f64::abs);
        assert!(long[0] > 0.3 && long[1] > 0.3, "{long}");
        let f = |y: &ChainPoint| 2.0 * y[0] - y[1] + 3.0 * y[2] + 100.0 * y[3];
        for y in &cloud[10..190] {
            let (cs, out) = mesh.corners(y);
            assert!(!out);
            assert!((cs.iter().map(|c| c.1).sum::<f64>() - 1.0).abs() < 1e-14);
            let interp: f64 = cs.iter().map(|&(i, w)| w * f(&mesh.point(i))).sum();
            assert!((interp - f(y)).abs() < 1e-10, "{interp} vs {}", f(y));
        }
        let far = ChainPoint::new(5.0, 0.0, 0.0, 0.05);
        assert!(mesh.corners(&far).1);
    }
}
