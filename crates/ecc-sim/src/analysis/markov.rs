//! The mean first-passage time on rough ground from the discretised step-to-step Markov chain
//! (Byl & Tedrake's metastable walking), to set beside the Monte Carlo estimate of
//! [`super::terrain`].
//!
//! **The chain's state.** With a new slope every step, the post-impact state after a step lies
//! on the heel-strike surface of the slope just walked, so the state is the section point `x`
//! (three coordinates, [`crate::poincare`]) *and* that slope: `(x, phi)`. The slope
//! `phi = phi_0 + sigma z` is discretised by `K`-point Gauss–Hermite quadrature of the standard
//! normal (nodes `z_b`, weights `w_b`, Golub–Welsch; `K` odd, so that `phi_0` itself is a node),
//! the section by a regular mesh of `n_0 × n_1 × n_2` nodes over a box.
//!
//! **The transitions.** From mesh node `x_i` on slope class `a`, for each next slope class `b`:
//! one step on ground of slope `phi_b` from the absolute state of `(x_i, phi_a)`; a fall goes to
//! the absorbing state with probability `w_b`, a return `x'` is spread over the 8 mesh nodes
//! around it by its multilinear interpolation weights (a point outside the box is clamped to it;
//! the mass that lands outside is reported). That is `N = n_0 n_1 n_2 K` states and `N K` steps.
//!
//! **The estimate.** `Q`, the chain without its absorbing state, is substochastic; its largest
//! eigenvalue `lambda_2` (the whole chain's second, after the absorbing state's 1) is the
//! probability of not falling per step once the walk has forgotten its start, so
//! `MFPT = 1 / (1 - lambda_2)` (power iteration on the quasi-stationary distribution, which
//! converges fast because metastable walking has a wide gap below `lambda_2`).

use super::{invalid, step_config, AnalysisError, Control, Study};
use crate::poincare::{self, SectionPoint};
use crate::walker::WalkerModel;
use nalgebra::DMatrix;
use rayon::prelude::*;

/// Settings of the chain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkovConfig {
    /// Slope standard deviation, rad.
    pub sigma: f64,
    /// Gauss–Hermite nodes of the slope (odd, 1 to 15).
    pub slopes: usize,
    /// Mesh nodes per section coordinate (2 to 64 each).
    pub nodes: [usize; 3],
    /// The mesh box's lower corner.
    pub lo: SectionPoint,
    /// The mesh box's upper corner.
    pub hi: SectionPoint,
}

/// The chain's estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkovMfpt {
    /// The largest eigenvalue of `Q`: the per-step probability of not falling, metastably.
    pub lambda2: f64,
    /// `1 / (1 - lambda2)`, steps (`inf` when `lambda2 = 1`).
    pub mfpt: f64,
    /// The largest probability, over the states, of landing outside the mesh box (clamped onto
    /// it): how well the box holds the walk.
    pub outside: f64,
    /// States of the chain (without the absorbing one).
    pub states: usize,
    /// Nonzero transition probabilities.
    pub transitions: usize,
    /// Power iterations used.
    pub iterations: u32,
    /// Whether every transition was computed (false after a stop).
    pub complete: bool,
}

/// Gauss–Hermite nodes and weights of the standard normal (probabilists' Hermite polynomials),
/// by Golub–Welsch: the eigenvalues of the Jacobi matrix with off-diagonal `sqrt(i)`, and the
/// squared first components of its eigenvectors. Sorted by node.
pub fn gauss_hermite(k: usize) -> (Vec<f64>, Vec<f64>) {
    let mut j = DMatrix::<f64>::zeros(k, k);
    for i in 1..k {
        let b = (i as f64).sqrt();
        j[(i, i - 1)] = b;
        j[(i - 1, i)] = b;
    }
    let e = j.symmetric_eigen();
    let mut pairs: Vec<(f64, f64)> = (0..k)
        .map(|i| (e.eigenvalues[i], e.eigenvectors[(0, i)].powi(2)))
        .collect();
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    // The symmetric node pairs and the middle node exactly as the polynomial's roots are.
    let n = pairs.len();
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
    let sum: f64 = pairs.iter().map(|p| p.1).sum();
    (
        pairs.iter().map(|p| p.0).collect(),
        pairs.iter().map(|p| p.1 / sum).collect(),
    )
}

fn check(cfg: &MarkovConfig) -> Result<(), AnalysisError> {
    if !(cfg.sigma.is_finite() && cfg.sigma >= 0.0) {
        return Err(invalid("sigma", "a finite number >= 0"));
    }
    if cfg.slopes.is_multiple_of(2) || !(1..=15).contains(&cfg.slopes) {
        return Err(invalid(
            "slopes",
            "an odd number of quadrature nodes from 1 to 15",
        ));
    }
    if cfg.nodes.iter().any(|n| !(2..=64).contains(n)) {
        return Err(invalid("nodes", "2 to 64 mesh nodes per section coordinate"));
    }
    for i in 0..3 {
        if !(cfg.lo[i].is_finite() && cfg.hi[i].is_finite() && cfg.lo[i] < cfg.hi[i]) {
            return Err(invalid("box", format!("coordinate {i}: lo < hi, both finite")));
        }
    }
    Ok(())
}

/// One row of `Q`: (column, probability) pairs, and the probability of landing outside the box.
type Row = (Vec<(u32, f64)>, f64);

/// The mesh and its interpolation.
struct Mesh {
    n: [usize; 3],
    lo: SectionPoint,
    step: [f64; 3],
}

impl Mesh {
    fn len(&self) -> usize {
        self.n[0] * self.n[1] * self.n[2]
    }
    fn point(&self, idx: usize) -> SectionPoint {
        let i = idx % self.n[0];
        let j = (idx / self.n[0]) % self.n[1];
        let k = idx / (self.n[0] * self.n[1]);
        SectionPoint::new(
            self.lo[0] + self.step[0] * i as f64,
            self.lo[1] + self.step[1] * j as f64,
            self.lo[2] + self.step[2] * k as f64,
        )
    }
    /// The 8 corners around `x` (clamped into the box) with their multilinear weights, and
    /// whether `x` lay outside the box.
    fn corners(&self, x: &SectionPoint) -> ([(usize, f64); 8], bool) {
        let mut base = [0usize; 3];
        let mut frac = [0.0; 3];
        let mut outside = false;
        for d in 0..3 {
            let u = (x[d] - self.lo[d]) / self.step[d];
            let top = (self.n[d] - 1) as f64;
            if !(0.0..=top).contains(&u) {
                outside = true;
            }
            let u = u.clamp(0.0, top);
            let b = (u.floor() as usize).min(self.n[d] - 2);
            base[d] = b;
            frac[d] = u - b as f64;
        }
        let mut out = [(0usize, 0.0); 8];
        for (c, o) in out.iter_mut().enumerate() {
            let mut idx = [0usize; 3];
            let mut w = 1.0;
            for d in 0..3 {
                let up = (c >> d) & 1 == 1;
                idx[d] = base[d] + usize::from(up);
                w *= if up { frac[d] } else { 1.0 - frac[d] };
            }
            *o = (idx[0] + self.n[0] * (idx[1] + self.n[1] * idx[2]), w);
        }
        (out, outside)
    }
}

/// The chain's estimate of the MFPT of scenario `s` (slope `phi_0` its own) at `cfg.sigma`, in
/// parallel over the chain's states.
///
/// # Errors
/// [`AnalysisError`] for invalid settings or a scenario without a slope.
pub fn markov_mfpt<S: Study>(s: &S, cfg: &MarkovConfig, ctl: &Control) -> Result<MarkovMfpt, AnalysisError> {
    check(cfg)?;
    let phi0 = s
        .param("phi")
        .ok_or_else(|| invalid("scenario", "the walker has no slope `phi`"))?;
    let sim = step_config(s.sim());
    sim.validate()?;
    let (z, w) = gauss_hermite(cfg.slopes);
    let k = z.len();
    let models: Vec<S::Model> = z
        .iter()
        .map(|zb| s.model_on_slope(phi0 + cfg.sigma * zb))
        .collect::<Result<_, _>>()?;
    let mesh = Mesh {
        n: cfg.nodes,
        lo: cfg.lo,
        step: [0, 1, 2].map(|d| (cfg.hi[d] - cfg.lo[d]) / (cfg.nodes[d] - 1) as f64),
    };
    let m = mesh.len();
    let n_states = m * k;
    // Row of state (node i, class a): sparse (column, probability), plus the mass outside the
    // box; None when stopped.
    let rows: Vec<Option<Row>> = (0..n_states)
        .into_par_iter()
        .map(|st| {
            if (ctl.stop)() {
                return None;
            }
            let (node, a) = (st % m, st / m);
            let x0 = models[a].state_from_section(&mesh.point(node));
            let mut row: Vec<(u32, f64)> = Vec::with_capacity(8 * k);
            let mut outside = 0.0;
            let mut stop = ctl.stopper();
            for b in 0..k {
                match poincare::step_from_state(&models[b], s.controller(), &sim, &x0, &mut stop) {
                    Ok(r) => {
                        let x = <S::Model as WalkerModel>::section_of(&r.post);
                        let (cs, out) = mesh.corners(&x);
                        if out {
                            outside += w[b];
                        }
                        for (c, lw) in cs {
                            if lw > 0.0 {
                                row.push(((c + m * b) as u32, w[b] * lw));
                            }
                        }
                    }
                    Err(poincare::MapError::Interrupted) => return None,
                    // A fall: the absorbing state takes w[b].
                    Err(_) => {}
                }
            }
            (ctl.progress)(1);
            Some((row, outside))
        })
        .collect();
    let complete = rows.iter().all(Option::is_some);
    let transitions = rows.iter().flatten().map(|r| r.0.len()).sum();
    let outside = rows.iter().flatten().map(|r| r.1).fold(0.0, f64::max);
    // Power iteration on the quasi-stationary distribution: pi <- pi Q / |pi Q|_1, from the
    // uniform distribution over the nominal slope's class.
    let mid = k / 2;
    let mut pi = vec![0.0; n_states];
    for v in &mut pi[mid * m..(mid + 1) * m] {
        *v = 1.0 / m as f64;
    }
    let mut lambda = 0.0;
    let mut iterations = 0;
    if complete {
        let mut next = vec![0.0; n_states];
        for it in 1..=100_000u32 {
            next.iter_mut().for_each(|v| *v = 0.0);
            for (i, r) in rows.iter().enumerate() {
                let p = pi[i];
                if p == 0.0 {
                    continue;
                }
                if let Some((row, _)) = r {
                    for &(c, q) in row {
                        next[c as usize] += p * q;
                    }
                }
            }
            let mass: f64 = next.iter().sum();
            iterations = it;
            if mass <= 0.0 {
                lambda = 0.0;
                break;
            }
            next.iter_mut().for_each(|v| *v /= mass);
            core::mem::swap(&mut pi, &mut next);
            let done = (mass - lambda).abs() <= 1e-13 * mass;
            lambda = mass;
            if done || (ctl.stop)() {
                break;
            }
        }
    }
    Ok(MarkovMfpt {
        lambda2: lambda,
        mfpt: if lambda < 1.0 {
            1.0 / (1.0 - lambda)
        } else {
            f64::INFINITY
        },
        outside,
        states: n_states,
        transitions,
        iterations,
        complete,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_hermite_integrates_the_normal_moments() {
        for k in [1, 3, 5, 7, 9] {
            let (z, w) = gauss_hermite(k);
            let moment = |p: i32| z.iter().zip(&w).map(|(z, w)| w * z.powi(p)).sum::<f64>();
            assert!((moment(0) - 1.0).abs() < 1e-14);
            // Exact for polynomials up to degree 2k - 1: E z^2 = 1, E z^4 = 3, E z^6 = 15.
            for (p, want) in [(1, 0.0), (2, 1.0), (3, 0.0), (4, 3.0), (6, 15.0)] {
                if p < 2 * k as i32 {
                    assert!(
                        (moment(p) - want).abs() < 1e-10,
                        "k = {k}, E z^{p} = {}",
                        moment(p)
                    );
                }
            }
            if k % 2 == 1 {
                assert_eq!(z[k / 2], 0.0);
            }
        }
        // The classical 3-point rule: nodes 0, ±√3, weights 2/3, 1/6.
        let (z, w) = gauss_hermite(3);
        assert!((z[2] - 3f64.sqrt()).abs() < 1e-14 && (w[1] - 2.0 / 3.0).abs() < 1e-14);
    }

    #[test]
    fn interpolation_weights_sum_to_one_and_reproduce_linear_functions() {
        let mesh = Mesh {
            n: [4, 3, 5],
            lo: SectionPoint::new(0.0, -1.0, 2.0),
            step: [0.5, 1.0, 0.25],
        };
        let x = SectionPoint::new(0.7, 0.2, 2.6);
        let (cs, out) = mesh.corners(&x);
        assert!(!out);
        assert!((cs.iter().map(|c| c.1).sum::<f64>() - 1.0).abs() < 1e-15);
        let f = |p: SectionPoint| 2.0 * p[0] - p[1] + 3.0 * p[2];
        let interp: f64 = cs.iter().map(|&(i, w)| w * f(mesh.point(i))).sum();
        assert!((interp - f(x)).abs() < 1e-12);
        let (_, out) = mesh.corners(&SectionPoint::new(9.0, 0.0, 2.5));
        assert!(out);
    }
}
