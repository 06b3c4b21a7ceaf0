//! The period of a sequence of section points: the smallest `k` with `x[j + k] ≈ x[j]` over the
//! whole window.

use crate::poincare::SectionPoint;

/// What a window of post-impact states shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Regime {
    /// Periodic with this many steps per period (1: the period-1 gait).
    Periodic(u32),
    /// Not periodic yet but still settling: the step-to-step change shrank over the window (a
    /// slowly converging orbit near a bifurcation, where a multiplier is close to the unit
    /// circle). More transient steps decide it.
    Unsettled,
    /// Bounded and not periodic up to the longest period looked for (chaos, or a period above
    /// that bound).
    Aperiodic,
}

impl core::fmt::Display for Regime {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Regime::Periodic(k) => write!(f, "{k}"),
            Regime::Unsettled => f.write_str("unsettled"),
            Regime::Aperiodic => f.write_str("aperiodic"),
        }
    }
}

/// The largest coordinate difference `|a - b|_inf`.
pub fn distance(a: &SectionPoint, b: &SectionPoint) -> f64 {
    (a - b).amax()
}

/// The regime of `xs` (a window of consecutive post-impact section points): the smallest period
/// `k <= max_period` (and `k <= len / 2`, so that every point is compared at least once) with
/// `|x[j + k] - x[j]|_inf <= tol` for every `j`; otherwise [`Regime::Unsettled`] when the
/// step-to-step changes decay geometrically along the window, else [`Regime::Aperiodic`].
///
/// The max norm in section units (rad, rad/s) is what the tolerance means: `1e-6` rad is far
/// below any difference between the branches of a period-2 gait of these walkers (`1e-3`–`1e-1`)
/// and far above the map's own noise (`1e-13`).
pub fn detect(xs: &[SectionPoint], tol: f64, max_period: u32) -> Regime {
    let n = xs.len();
    let kmax = (max_period as usize).min(n / 2);
    for k in 1..=kmax {
        if (0..n - k).all(|j| distance(&xs[j + k], &xs[j]) <= tol) {
            return Regime::Periodic(k as u32);
        }
    }
    // A slowly converging orbit (period k, a multiplier of the k-fold map close to the unit
    // circle): the changes `|x[j + k] - x[j]|` decay geometrically, so their logarithm falls
    // along a line (its slope is ln |multiplier|); for chaos it scatters about a level.
    if (1..=kmax).any(|k| decays(xs, k)) {
        return Regime::Unsettled;
    }
    Regime::Aperiodic
}

/// Whether `|x[j + k] - x[j]|` decays geometrically along the window: least squares of the
/// logarithm of its envelope (the largest over `k` consecutive `j`, since each of the k
/// interleaved sequences has its own size) on `j` falls, with `R² >= 0.8` (a slow convergence gives a straight line, R² > 0.95).
fn decays(xs: &[SectionPoint], k: usize) -> bool {
    let n = xs.len();
    // At least 16 envelope samples, so that a chance alignment of chaotic changes is no line.
    if n < 2 * k + 15 {
        return false;
    }
    let d: Vec<f64> = (0..n - k).map(|j| distance(&xs[j + k], &xs[j])).collect();
    let c: Vec<f64> = (0..=d.len() - k)
        .map(|j| {
            d[j..j + k]
                .iter()
                .fold(0.0_f64, |a, &b| a.max(b))
                .max(1e-300)
                .ln()
        })
        .collect();
    let m = c.len() as f64;
    let jm = (m - 1.0) / 2.0;
    let cm = c.iter().sum::<f64>() / m;
    let (mut sjc, mut sjj, mut scc) = (0.0, 0.0, 0.0);
    for (j, v) in c.iter().enumerate() {
        let dj = j as f64 - jm;
        sjc += dj * (v - cm);
        sjj += dj * dj;
        scc += (v - cm) * (v - cm);
    }
    scc > 0.0 && sjc < 0.0 && sjc * sjc / (sjj * scc) >= 0.8
}

#[cfg(test)]
mod tests {
    use super::*;

    fn logistic(r: f64, x0: f64, transient: usize, window: usize) -> Vec<SectionPoint> {
        let mut x = x0;
        for _ in 0..transient {
            x = r * x * (1.0 - x);
        }
        (0..window)
            .map(|_| {
                x = r * x * (1.0 - x);
                SectionPoint::new(x, 0.0, 0.0)
            })
            .collect()
    }

    #[test]
    fn logistic_map_periods() {
        // Away from the bifurcations, where 2000 transient steps settle to 1e-9.
        for (r, want) in [
            (2.8, Regime::Periodic(1)),
            (3.2, Regime::Periodic(2)),
            (3.5, Regime::Periodic(4)),
            (3.56, Regime::Periodic(8)),
            (3.83, Regime::Periodic(3)),
            (3.9, Regime::Aperiodic),
        ] {
            assert_eq!(detect(&logistic(r, 0.3, 2000, 64), 1e-9, 32), want, "r = {r}");
        }
    }

    #[test]
    fn slow_convergence_is_unsettled_not_chaos() {
        // Just below r = 3 the multiplier 2 - r is -0.99: after 50 steps the orbit still
        // alternates by ~1e-3, shrinking.
        assert_eq!(detect(&logistic(2.99, 0.3, 50, 64), 1e-9, 32), Regime::Unsettled);
        // Just above 1 + √6 the period-4 orbit is born: the period-2 check fails by a slowly
        // shrinking margin (x[j + 4] - x[j] decays).
        assert_eq!(
            detect(&logistic(3.4495, 0.3, 3000, 64), 1e-9, 32),
            Regime::Unsettled
        );
    }

    #[test]
    fn short_windows_do_not_claim_long_periods() {
        let xs = logistic(3.9, 0.3, 100, 6);
        assert!(matches!(
            detect(&xs, 1e-9, 32),
            Regime::Aperiodic | Regime::Unsettled
        ));
        assert_eq!(detect(&[], 1e-9, 32), Regime::Aperiodic);
    }
}
