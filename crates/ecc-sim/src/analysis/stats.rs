//! The statistics of first-passage times: the mean of a geometric (metastable) first-passage
//! time from censored rollouts, with an exact confidence interval.
//!
//! A metastable walker falls with a nearly constant probability per step once its transient has
//! died out, so its first-passage time is nearly geometric (exponential in steps). With `k` falls
//! seen in `T` steps walked in all (rollouts that reached the step cap included: they are
//! censored, not thrown away), the maximum-likelihood mean is `T / k`, and the exact interval of
//! the exponential's mean under time censoring is `[2T / χ²(1 - α/2; 2k + 2), 2T / χ²(α/2; 2k)]`
//! (Epstein 1954). With no fall at all the mean is unbounded above and at least
//! `2T / χ²(1 - α; 2)` = `T / ln(1/α)` at level `1 - α`.

/// `P(χ²_{2n} <= x)` for even degrees of freedom `2n`: `1 - Σ_{i<n} e^{-x/2} (x/2)^i / i!` (the
/// Poisson tail), summed in logs so that it holds for thousands of falls.
fn chi2_even_cdf(n: u64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let h = 0.5 * x;
    // Σ_{i<n} exp(-h + i ln h - ln i!) is the upper tail; the terms peak near i = h.
    let mut log_term = -h; // i = 0
    let mut sum = 0.0;
    let mut max_log = f64::NEG_INFINITY;
    let mut logs = Vec::with_capacity(n as usize);
    for i in 0..n {
        if i > 0 {
            log_term += h.ln() - (i as f64).ln();
        }
        logs.push(log_term);
        max_log = max_log.max(log_term);
    }
    for l in &logs {
        sum += (l - max_log).exp();
    }
    let upper = (max_log + sum.ln()).exp();
    (1.0 - upper).clamp(0.0, 1.0)
}

/// The `p` quantile of `χ²` with `2n` degrees of freedom (`n >= 1`), by bisection on the CDF.
pub fn chi2_even_quantile(n: u64, p: f64) -> f64 {
    let n = n.max(1);
    let (mut lo, mut hi) = (0.0, 2.0 * n as f64 + 20.0 * (2.0 * n as f64).sqrt() + 50.0);
    while chi2_even_cdf(n, hi) < p {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if chi2_even_cdf(n, mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-12 * hi {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// A mean first-passage time (in steps) with its confidence interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mfpt {
    /// `T / k`; `+inf` when no rollout fell.
    pub mean: f64,
    /// Lower end of the interval.
    pub lo: f64,
    /// Upper end (`+inf` when no rollout fell).
    pub hi: f64,
}

/// The MFPT from `falls` falls in `total_steps` steps walked over all rollouts, with a
/// `level` (e.g. 0.95) confidence interval.
pub fn mfpt(falls: u64, total_steps: u64, level: f64) -> Mfpt {
    let t = total_steps as f64;
    let alpha = 1.0 - level;
    if falls == 0 {
        return Mfpt {
            mean: f64::INFINITY,
            lo: 2.0 * t / chi2_even_quantile(1, 1.0 - alpha),
            hi: f64::INFINITY,
        };
    }
    Mfpt {
        mean: t / falls as f64,
        lo: 2.0 * t / chi2_even_quantile(falls + 1, 1.0 - 0.5 * alpha),
        hi: 2.0 * t / chi2_even_quantile(falls, 0.5 * alpha),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chi2_quantiles_match_tables() {
        // χ²(0.95; 2) = -2 ln 0.05; tables: χ²(0.025; 10) = 3.247, χ²(0.975; 10) = 20.483,
        // χ²(0.5; 200) = 199.33.
        assert!((chi2_even_quantile(1, 0.95) - (-2.0 * 0.05f64.ln())).abs() < 1e-9);
        assert!((chi2_even_quantile(5, 0.025) - 3.247).abs() < 1e-3);
        assert!((chi2_even_quantile(5, 0.975) - 20.483).abs() < 1e-3);
        assert!((chi2_even_quantile(100, 0.5) - 199.334).abs() < 1e-2);
        // Thousands of falls: the Wilson–Hilferty value for 2n = 20000, p = 0.975.
        let nu = 20000.0_f64;
        let wh = nu * (1.0 - 2.0 / (9.0 * nu) + 1.959964 * (2.0 / (9.0 * nu)).sqrt()).powi(3);
        assert!((chi2_even_quantile(10000, 0.975) - wh).abs() / wh < 1e-5);
    }

    #[test]
    fn the_interval_covers_the_mean_and_narrows_with_falls() {
        let a = mfpt(10, 1000, 0.95);
        let b = mfpt(1000, 100_000, 0.95);
        assert_eq!(a.mean, 100.0);
        assert_eq!(b.mean, 100.0);
        assert!(a.lo < 100.0 && a.hi > 100.0);
        assert!(b.lo > a.lo && b.hi < a.hi);
        let none = mfpt(0, 3000, 0.95);
        assert!(none.mean.is_infinite() && none.hi.is_infinite());
        assert!((none.lo - 3000.0 / 20f64.ln()).abs() < 1e-6);
    }

    #[test]
    fn the_interval_has_its_coverage_on_geometric_samples() {
        // 400 experiments of 20 geometric first passages with mean 50 (p = 0.02), from a fixed
        // LCG: the 95 % interval must contain 50 in 93–97 % of them.
        let mut s: u64 = 12345;
        let mut uniform = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let mut covered = 0;
        for _ in 0..400 {
            let mut total = 0u64;
            for _ in 0..20 {
                // Steps until the first fall, the fall's step included.
                total += (uniform().ln() / (1.0f64 - 0.02).ln()).ceil() as u64;
            }
            let m = mfpt(20, total, 0.95);
            if m.lo <= 50.0 && 50.0 <= m.hi {
                covered += 1;
            }
        }
        assert!((372..=388).contains(&covered), "{covered} of 400");
    }
}
